"""Rig analysis (thesis ch. 8) against the rig simulator's known truth and closed forms.

The simulator plants what the analysis must recover (speeds, a ratio modulation, orders, a
resonance, coil fluxes, a reversed magnet); each test states where its expected value comes from.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from drivetrain.config import dumps_toml, validate
from drivetrain.errors import InputError
from drivetrain.io.rig import read_acquisition, unwrap_counter, write_acquisition
from drivetrain.runner import Runner
from drivetrain.testrig import analysis as an
from drivetrain.testrig.config import DEFAULT_CHANNELS, RigStudy
from drivetrain.testrig.encoders import counts_to_angle, decode_quadrature, window_speed
from drivetrain.testrig.simulate import FluxModel, simulate_acquisition
from drivetrain.testrig.study import run_rig, summary_rig

TWO_PI = 2 * math.pi
RUNNER = Runner(cache_path=None, progress=False, workers=2)


def config(speeds, powered="ring", test="test1", **sim):
    acqs = [dict(file=f"{test}_{powered}_{s}.tdms", test=test, powered=powered, speed_rpm=s) for s in speeds]
    return validate(RigStudy, dict(study="rig", acquisitions=acqs, simulate={"duration_s": 2.0, **sim}))


def one(cfg, i=0, **kw):
    fl = FluxModel.build(cfg.gear.pmg_design(), cfg.simulate.reversed_magnet, cfg.simulate.flux_grid)
    return simulate_acquisition(cfg, i, fl, sources=True, **kw)


# --------------------------------------------------------------------------- encoders
@pytest.mark.parametrize("bits", [32, 16])
def test_counter_unwrap_restores_negative_and_wrapped_counts(bits):
    """A counter zeroed at the index and turned backwards reads 2**bits - k; many wraps of a 16-bit
    counter. Expected: the integer counts the counter was fed (exact)."""
    true = np.concatenate([np.arange(5, -20, -1), np.arange(-20, 3 * 2 ** 16, 997)])
    raw = (true % (1 << bits)).astype(np.uint64)
    np.testing.assert_array_equal(unwrap_counter(raw, bits), true)


@pytest.mark.parametrize("mode", ["counts", "quadrature"])
def test_decoded_speed_within_one_count_per_window(mode):
    """Done-when: the decoded speed equals the simulated one within one count per window. Truth: the
    simulator's rotor angles (continuous); per window the mean speed is (theta_end - theta_start)/T."""
    cfg = config([120.0], encoder_output=mode, quadrature_rate_Hz=100_000.0, duration_s=1.0)
    groups, truth = one(cfg)
    dt, enc = groups["Encoders"]
    if mode == "counts":
        c = unwrap_counter(enc["out_count"][0])
        t = np.arange(c.size) * dt
    else:
        dec = decode_quadrature(enc["out_A"][0], enc["out_B"][0], enc["out_Z"][0], 2048,
                                A_n=enc["out_A_n"][0], B_n=enc["out_B_n"][0], Z_n=enc["out_Z_n"][0])
        assert dec.errors == 0 and dec.indexed
        c = dec.counts
        t = np.arange(c.size) * dt
    window = 0.01
    tw, w = window_speed(t, c, 2048, window)
    # truth at the window ends: the simulator's ring angle (analytic, on the 10 kHz grid; the lines'
    # 100 kHz grid contains it, and between its points the angle is interpolated: the speed ripple
    # is smooth at this scale)
    n = int(round(window / dt))
    i0 = np.arange(0, t.size - n, n)
    th_true = np.interp(t, truth["t"], truth["theta_ring"])
    w_true = (th_true[i0 + n] - th_true[i0]) / (t[i0 + n] - t[i0])
    one_count = TWO_PI / (4 * 2048) / (n * dt)
    assert np.max(np.abs(w - w_true)) <= one_count * (1 + 1e-9)
    assert np.mean(w) == pytest.approx(TWO_PI * 2, rel=5e-3)      # 120 rpm set point


def test_counts_and_quadrature_give_the_same_angle():
    """Done-when: the counter channel and the decoded A/B/Z lines of the same motion give the same angle.
    The quadrature decoder knows the absolute angle only from the first index pulse on, so the two
    may differ by whole revolutions and by nothing else."""
    cfg_c = config([90.0], duration_s=1.5, sample_rate_Hz=10_000.0)
    cfg_q = config([90.0], duration_s=1.5, sample_rate_Hz=10_000.0, encoder_output="quadrature",
                   quadrature_rate_Hz=100_000.0)
    gc, _ = one(cfg_c)
    gq, _ = one(cfg_q)
    for shaft, n_div in (("in", 2048), ("out", 2048)):
        counts = unwrap_counter(gc["Encoders"][1][f"{shaft}_count"][0])
        e = gq["Encoders"][1]
        dec = decode_quadrature(e[f"{shaft}_A"][0], e[f"{shaft}_B"][0], e[f"{shaft}_Z"][0], n_div)
        q_at_c = dec.counts[::10]                  # 100 kHz lines, 10 kHz counter: same instants
        diff = q_at_c - counts
        first_z = np.flatnonzero(e[f"{shaft}_Z"][0])[0] // 10 + 1
        assert np.all(diff[first_z:] == diff[first_z])
        assert diff[first_z] % (4 * n_div) == 0
        assert dec.quadrature_errors == 0
        np.testing.assert_allclose(counts_to_angle(q_at_c[first_z:] - diff[first_z], n_div),
                                   counts_to_angle(counts[first_z:], n_div), atol=0)


def test_broken_line_is_flagged_and_decoding_survives_on_its_complement():
    """A stuck A wire with its complement present: flagged, and the counts equal the healthy decode
    (exact: the complement carries the same edges). Without the complement: a one-line error."""
    healthy = config([60.0], duration_s=1.0, encoder_output="quadrature", quadrature_rate_Hz=50_000.0)
    broken = config([60.0], duration_s=1.0, encoder_output="quadrature", quadrature_rate_Hz=50_000.0,
                    broken_line="in_A")
    eh, eb = one(healthy)[0]["Encoders"][1], one(broken)[0]["Encoders"][1]
    ref = decode_quadrature(eh["in_A"][0], eh["in_B"][0], eh["in_Z"][0], 2048)
    dec = decode_quadrature(eb["in_A"][0], eb["in_B"][0], eb["in_Z"][0], 2048, A_n=eb["in_A_n"][0],
                            B_n=eb["in_B_n"][0], Z_n=eb["in_Z_n"][0], prefix="in_")
    assert dec.broken_lines == ["in_A"]
    np.testing.assert_array_equal(dec.counts, ref.counts)
    with pytest.raises(InputError, match="line A never switches"):
        decode_quadrature(eb["in_A"][0], eb["in_B"][0], eb["in_Z"][0], 2048, prefix="in_")


def test_index_resynchronises_after_missed_edges():
    """Lines frozen for 40 samples (the decoder misses the edges in between, as after noise on the
    cable): the count slips; at the next index pulse it is corrected and the slip counted, after
    which the counts equal the undisturbed decode again (exact)."""
    cfg = config([60.0], duration_s=2.0, encoder_output="quadrature", quadrature_rate_Hz=50_000.0)
    e = one(cfg)[0]["Encoders"][1]
    A, B, Z = (e[f"out_{x}"][0].astype(float) for x in "ABZ")
    ref = decode_quadrature(A, B, Z, 2048)
    z = np.flatnonzero(Z)
    i = z[0] + 5000                                  # after the first index, well before the next
    A2, B2 = A.copy(), B.copy()
    A2[i:i + 40], B2[i:i + 40] = A[i], B[i]        # frozen
    # the unfreeze may look like a double step (both lines change): make it a clean miss of whole
    # quadrature cycles by unfreezing at a sample with the same state as the frozen one
    j = i + 40
    while (A[j], B[j]) != (A[i], B[i]):
        j += 1
    A2[i:j], B2[i:j] = A[i], B[i]
    dec = decode_quadrature(A2, B2, Z, 2048)
    nxt = z[z > j][0]
    assert dec.index_resyncs == 1
    assert dec.index_slip == abs(int(ref.counts[j] - ref.counts[i]))
    np.testing.assert_array_equal(dec.counts[nxt:], ref.counts[nxt:])


# --------------------------------------------------------------------------- ratio, orders
@pytest.mark.parametrize("rpm", [60.0, 240.0, 660.0])
def test_order_18_ratio_modulation_keeps_its_amplitude_at_every_speed(rpm):
    """The ratio in the order domain: a planted modulation at ring order 18 (the carrier-pole passing
    order), tau = -tau0 (1 + m cos(18 theta_r)), Eq. 8.2 ripple m/(1 + m) = 1.96 % (closed form),
    recovered within 5 % at 60, 240 and 660 rpm (the thesis' campaign range) by the counts' low-pass at
    72 ring orders and the ring-synchronous average (analysis.synchronous_ratio), which keeps order 18
    and no other. The fixed 40 Hz low-pass it replaces loses the modulation above 133 rpm (18 x the
    ring frequency beyond 40 Hz): checked here too, so the test would catch a return to it."""
    cfg = config([rpm], ratio_modulation=dict(ripple_percent=1.96, order=18.0), duration_s=3.0)
    g, truth = one(cfg)
    dt, enc = g["Encoders"]
    cs, cr = unwrap_counter(enc["in_count"][0]), unwrap_counter(enc["out_count"][0])
    t = np.arange(cs.size) * dt
    w_ring = rpm * TWO_PI / 60
    cut = an.order_cutoff_Hz(72.0, w_ring)
    tt, _, _, tau = an.transmission_ratio(t, cs, cr, 2048, 2048, cut)
    theta_r, _ = an.smooth_angle(t, cr, 2048, cut)
    profile, kept, amp = an.synchronous_ratio(tau, np.interp(tt, t, theta_r), 72.0, 4.0)
    assert truth["ratio_ripple_percent"] == pytest.approx(1.96)
    assert an.ratio_ripple(profile) == pytest.approx(1.96, rel=0.05)
    assert 18 in kept and amp[18] / abs(amp[0]) == pytest.approx(0.02, rel=0.05)     # m = 2 %
    if rpm > 133:
        _, _, _, tau40 = an.transmission_ratio(t, cs, cr, 2048, 2048, 40.0)
        assert an.ratio_ripple(tau40) < 0.5 * 1.96


def test_synchronous_ratio_keeps_the_ring_orders_and_drops_what_does_not_repeat():
    """Synthetic ratio over 20 ring revolutions: tau = -2.6 (1 + 0.02 cos(18 theta) + 0.01 sin(5
    theta)) plus a beat at the non-integer order 40.37 (amplitude 0.5 %) and white noise: orders 5
    and 18 come back with their amplitudes (1 % and 2 % of tau0 within 1e-3), the beat averaged down
    by more than 10 (over N revolutions by |sin(pi N d)/(N sin(pi d))| = 0.05, d = 0.37), and the
    ripple is the synchronous part's (Eq. 8.2 of it on a fine grid) within 2 %; under one
    revolution the ratio itself comes back, warned."""
    th = np.linspace(0, 20 * TWO_PI, 200_001)
    rng = np.random.default_rng(3)
    tau = -2.6 * (1 + 0.02 * np.cos(18 * th) + 0.01 * np.sin(5 * th) + 0.005 * np.sin(40.37 * th)
                  + 1e-4 * rng.standard_normal(th.size))
    profile, kept, amp = an.synchronous_ratio(tau, th, 72.0, 4.0)
    assert {5, 18} <= set(kept)
    assert amp[18] / 2.6 == pytest.approx(0.02, abs=1e-3) and amp[5] / 2.6 == pytest.approx(0.01, abs=1e-3)
    assert amp[39:42].max() < 0.1 * 0.005 * 2.6
    x = np.linspace(0, TWO_PI, 100_000)
    assert an.ratio_ripple(profile) == pytest.approx(an.ratio_ripple(1 + 0.02 * np.cos(18 * x) + 0.01 * np.sin(5 * x)), rel=0.02)
    with pytest.warns(UserWarning, match="less than one"):
        p2, k2, _ = an.synchronous_ratio(tau[:5000], th[:5000], 72.0, 4.0)
    assert k2.size == 0 and np.array_equal(p2, tau[:5000])


def test_renamed_ratio_cutoff_is_refused_with_the_new_name():
    """A config of the fixed-Hz filter gets one line naming its replacement."""
    with pytest.raises(InputError, match="ratio_max_order"):
        validate(RigStudy, dict(study="rig", acquisitions=[dict(file="a.tdms", test="test1", powered="ring",
                                                                speed_rpm=60.0)], analysis=dict(ratio_cutoff_Hz=40.0)))


@pytest.mark.parametrize("rpm", [300.0, 600.0])
def test_ratio_ripple_of_planted_modulation_within_5_percent(rpm):
    """Done-when: the planted ratio modulation tau = -tau0 (1 + m cos(k theta_r)) has the Eq. 8.2 ripple
    m/(1 + m) (closed form, 1.5 % planted); recovered from the two encoders within 5 %, the mean
    ratio -n_r/n_s = -2.6 within 0.05 %."""
    cfg = config([rpm], ratio_modulation=dict(ripple_percent=1.5, order=2.0), duration_s=3.0)
    g, truth = one(cfg)
    dt, enc = g["Encoders"]
    cs, cr = unwrap_counter(enc["in_count"][0]), unwrap_counter(enc["out_count"][0])
    t = np.arange(cs.size) * dt
    _, _, _, tau = an.transmission_ratio(t, cs, cr, 2048, 2048, 40.0)
    assert truth["ratio_ripple_percent"] == pytest.approx(1.5)
    assert an.ratio_ripple(tau) == pytest.approx(1.5, rel=0.05)
    assert np.mean(tau) == pytest.approx(-2.6, rel=5e-4)


def test_orders_and_a_planted_resonance_are_told_apart():
    """Done-when: lines that move with speed (the planted ripple orders of the powered rotor) and the
    planted torsional resonance (47 Hz, constant) are reported separately, at four ring speeds."""
    speeds = [120.0, 240.0, 360.0, 480.0]
    cfg = config(speeds, duration_s=4.0)
    lines, f_rot = [], []
    for i, s in enumerate(speeds):
        g, truth = one(cfg, i)
        dt, tq = g["Torque"]
        x = tq["out_torque"][0]
        f, a = an.amplitude_spectrum(np.arange(x.size) * dt, x, (0.0, 400.0))
        lines.append(an.highest_lines(f, a, 11))
        f_rot.append(s / 60)
    orders, const, _ = an.classify_lines(np.array(f_rot), lines, 0.02, 3, f[1] - f[0])
    found = sorted(round(o.value, 2) for o in orders)
    assert found == [1.0, 2.0, 3.0, 13.0, 18.0, 26.0]          # cfg.simulate.ripple (default orders)
    assert len(const) == 1 and const[0].value == pytest.approx(47.0, rel=0.01)
    assert const[0].speeds == 4


def test_order_spectrum_of_a_known_angle_signal():
    """Order tracking: x = cos(7 theta) on a rotor whose speed varies by 20 % (so the time spectrum
    smears) is one line of amplitude 1 at order 7 (closed form)."""
    t = np.linspace(0, 4, 40001)
    theta = TWO_PI * (2 * t + 0.2 / (TWO_PI * 0.5) * np.sin(TWO_PI * 0.5 * t) * 2)
    x = np.cos(7 * theta)
    o, a = an.order_spectrum(t, theta, t, x, 128, 20.0)
    k = int(np.argmax(a))
    assert o[k] == pytest.approx(7.0)
    assert a[k] == pytest.approx(1.0, rel=0.01)


# --------------------------------------------------------------------------- electromagnetics
@pytest.mark.parametrize("rpm", [60.0, 600.0])
def test_flux_from_emf_matches_the_source_within_1_percent(rpm):
    """Done-when: flux integrated from the simulated EMF (with its amplifier offset and noise) matches
    the simulator's source flux (the analytical model along the trajectory) within 1 % of its
    amplitude. The EMF fixes the flux up to a constant: compared with the source minus its mean."""
    cfg = config([rpm], duration_s=3.0 if rpm < 100 else 2.0)
    g, truth = one(cfg)
    dt, coils = g["Coils"]
    t = np.arange(coils["pole1_radial"][0].size) * dt
    cr = unwrap_counter(g["Encoders"][1]["out_count"][0])
    th_r, _ = an.smooth_angle(t, cr, 2048, 40.0)
    for name, (V, _) in coils.items():
        phi = an.flux_from_emf(t, V, 100, th_r)
        src = truth["flux_source"][name]
        err = np.max(np.abs(phi - (src - src.mean()))) / np.max(np.abs(src))
        assert err < 0.01, name


def test_ring_profile_and_magnet_check_on_a_synthetic_waveform():
    """A waveform repeating every pole pair with one magnet window altered: the check names that
    magnet; the unaltered waveform gives no suspect."""
    n_r, nb = 13, 24
    phi = np.linspace(0, TWO_PI, 2 * n_r * nb, endpoint=False) + 1e-9
    base = np.sin(n_r * phi) + 0.3 * np.sin(3 * n_r * phi)
    rng = np.random.default_rng(1)
    healthy = base + 1e-3 * rng.standard_normal(phi.size)
    bad = healthy.copy()
    m = 17                                     # magnet 17 spans (16, 17) x 180/13 deg
    sel = (phi >= (m - 1) * math.pi / n_r) & (phi < m * math.pi / n_r)
    bad[sel] *= 0.6
    assert an.magnet_check([an.ring_profile(phi, healthy, n_r, nb)], n_r, nb, 6.0).suspect is None
    res = an.magnet_check([an.ring_profile(phi, bad, n_r, nb)], n_r, nb, 6.0)
    assert res.suspect == m
    assert (m - 1) * 180 / n_r <= res.angle_deg <= m * 180 / n_r


@pytest.mark.parametrize("magnet,coil_deg", [(5, 0.0), (22, 37.0)])
def test_reversed_magnet_found_and_healthy_gear_reports_none(magnet, coil_deg):
    """Done-when: the planted reversed ring magnet is found at its number (and its angle within its
    span), from the whole study run on simulated files, with the coils at an arbitrary angle to the
    ring index; the same campaign with a healthy ring reports none."""
    acqs = [dict(file=f"a{s}.tdms", test="t", powered="ring", speed_rpm=s) for s in (120.0, 360.0)]
    base = dict(study="rig", acquisitions=acqs, gear=dict(coil_angle_deg=coil_deg))
    bad = validate(RigStudy, dict(base, simulate=dict(duration_s=2.0, reversed_magnet=magnet)))
    s = summary_rig(run_rig(bad, RUNNER))
    assert s["reversed_magnet"] == magnet
    assert (magnet - 1) * 180 / 13 <= s["reversed_magnet_angle_deg"] <= magnet * 180 / 13
    if magnet == 5:
        good = validate(RigStudy, dict(base, simulate=dict(duration_s=2.0)))
        sg = summary_rig(run_rig(good, RUNNER))
        assert sg["reversed_magnet"] is None
        assert sg["reversed_magnet_score"] < 6.0 < s["reversed_magnet_score"]


# --------------------------------------------------------------------------- the study end to end
@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """A small campaign on files: ring powered at 3 speeds (two tests, the bearings warmer in the
    second), sun powered at 2.6 x the same ring speeds, written by ``drivetrain rig-simulate`` and
    analysed by ``drivetrain rig`` (the CLI as a user runs it)."""
    root = tmp_path_factory.mktemp("rig")
    acqs = []
    for test, order, sp in (("test1", "incremental", [120, 300, 480]), ("test2", "decremental", [480, 300, 120])):
        acqs += [dict(file=f"data/{test}_{s}.tdms", test=test, order=order, powered="ring", speed_rpm=s) for s in sp]
    acqs += [dict(file=f"data/test3_{s}.tdms", test="test3", powered="sun", speed_rpm=2.6 * s) for s in (120, 300, 480)]
    cfg = dict(study="rig", title="campaign <b>", acquisitions=acqs,
               simulate=dict(duration_s=2.0, seed=7, warming=[1.0, 0.8, 1.0]))
    (root / "sim.toml").write_text(dumps_toml(cfg))
    for args in (["rig-simulate", str(root / "sim.toml"), "--out", str(root / "rigdata")],
                 ["rig", str(root / "rigdata" / "rig.toml"), "--out", str(root / "out")]):
        r = subprocess.run([sys.executable, "-m", "drivetrain", *args], capture_output=True, text=True,
                           env={"DRIVETRAIN_WORKERS": "2", "PATH": "/usr/bin:/bin", "HOME": str(root)})
        assert r.returncode == 0, r.stderr[-2000:]
    return root


def test_campaign_torque_losses_and_side_conversion(campaign):
    """Torque loss per step equals the simulator's bearing model (truth.json) within 0.01 N m (sensor
    noise 0.02 N m averaged over 20 000 samples, ripple over a non-integer number of periods); the
    second test's warmer bearings lose 20 % less; the sun-powered loss x 2.6 equals the ring-powered
    loss at the same ring speed (both are T_ring_bearings + 2.6 T_sun_bearings: power balance)."""
    s = json.loads((campaign / "out" / "summary.json").read_text())
    truth = json.loads((campaign / "rigdata" / "data" / "truth.json").read_text())
    for a in truth["acquisitions"]:
        assert s["torque_loss_Nm"][a["test"]][f"{a['speed_rpm']:g}"] == pytest.approx(a["torque_loss_Nm"], abs=0.01)
    for rpm in ("120", "300", "480"):
        t1, t2 = s["torque_loss_Nm"]["test1"][rpm], s["torque_loss_Nm"]["test2"][rpm]
        assert t2 / t1 == pytest.approx(0.8, abs=0.01)
        sun = s["torque_loss_low_side_Nm"]["test3"][f"{2.6 * float(rpm):g}"]
        assert sun == pytest.approx(t1, abs=0.02)
    assert s["speed_steps_rpm"]["test2"] == [480.0, 300.0, 120.0]
    assert s["decoding_errors"] == {"sun": 0, "ring": 0}
    assert s["reversed_magnet"] is None


def test_campaign_outputs_are_labelled_and_consistent(campaign):
    """The Dataset: every variable has units; the induction is the flux over the coil area (§8.3.3:
    radial the pole arc at mid radius x L, 0.5 x 2 pi x 42.875 mm / 18 x 10 mm for Table 7.7 (see
    test_coil_areas_follow_the_gear_design_unless_given), tangential 8.25 x 10 mm^2); the measured
    flux amplitude matches the simulator's source within 1 % (truth.json); the ratio mean is -n_r/n_s."""
    import xarray as xr

    ds = xr.open_dataset(campaign / "out" / "rig.nc")
    for v in list(ds.data_vars) + list(ds.coords):
        assert "units" in ds[v].attrs, v
    s = json.loads((campaign / "out" / "summary.json").read_text())
    truth = json.loads((campaign / "rigdata" / "data" / "truth.json").read_text())
    for name, phi in s["flux_max_Wb"].items():
        area = (0.5 * 2 * math.pi * 42.875 / 18 if name.endswith("radial") else 8.25) * 10 * 1e-6
        assert s["induction_max_T"][name] == pytest.approx(phi / area, rel=1e-12)
        src = max(a["flux_max_Wb"][name] for a in truth["acquisitions"])
        assert phi == pytest.approx(src, rel=0.01)
    for test in s["ratio_mean"].values():
        for v in test.values():
            assert v == pytest.approx(-2.6, rel=1e-3)
    assert len(list((campaign / "out").glob("*.png"))) >= 12


# --------------------------------------------------------------------------- malformed files
def _tdms(path, n=64, **over):
    groups = {"Encoders": (1e-3, {"in_count": (np.arange(n, dtype=np.uint32), "counts"),
                                  "out_count": (np.arange(n, dtype=np.uint32), "counts")}),
              "Torque": (1e-3, {"in_torque": (np.zeros(n), "N m"), "out_torque": (np.ones(n), "N m")})}
    for key, val in over.items():
        g, c = key.split("__")
        if val is None:
            del groups[g][1][c]
        else:
            groups[g][1][c] = val
    return write_acquisition(path, groups)


CH = {k: DEFAULT_CHANNELS[k] for k in ("in_count", "out_count", "in_torque", "out_torque")}


def _malformed(tmp_path):
    from nptdms import ChannelObject, TdmsWriter

    cases = {}
    cases["missing channel"] = (_tdms(tmp_path / "a.tdms", Torque__out_torque=None), "missing channel")
    p = tmp_path / "b.tdms"
    _tdms(p, Torque__out_torque=(np.ones(50), "N m"))
    cases["length mismatch"] = (p, "has 50 samples")
    p = tmp_path / "c.tdms"
    with TdmsWriter(str(p)) as w:
        w.write_segment([ChannelObject("Torque", "in_torque", np.zeros(64), properties={"wf_increment": 1e-3, "unit_string": "N m"}),
                         ChannelObject("Torque", "out_torque", np.zeros(64), properties={"wf_increment": 2e-3, "unit_string": "N m"}),
                         ChannelObject("Encoders", "in_count", np.arange(64.0), properties={"wf_increment": 1e-3, "unit_string": "counts"}),
                         ChannelObject("Encoders", "out_count", np.arange(64.0), properties={"wf_increment": 1e-3, "unit_string": "counts"})])
    cases["rate mismatch"] = (p, "sample rate")
    x = np.ones(64)
    x[10] = np.nan
    cases["NaN"] = (_tdms(tmp_path / "d.tdms", Torque__out_torque=(x, "N m")), "not finite")
    cases["unit"] = (_tdms(tmp_path / "e.tdms", Torque__out_torque=(np.ones(64), "N")), "not a unit of torque")
    cases["unknown unit"] = (_tdms(tmp_path / "e2.tdms", Torque__out_torque=(np.ones(64), "furlongs")), "unit_string")
    cases["non-integer counts"] = (_tdms(tmp_path / "f.tdms", Encoders__in_count=(np.arange(64) + 0.5, "counts")),
                                   "non-integer")
    p = tmp_path / "g.tdms"
    with TdmsWriter(str(p)) as w:
        w.write_segment([ChannelObject("Torque", "out_torque", np.zeros(64))])
    cases["no wf_increment"] = (p, "wf_increment")
    p = tmp_path / "h.tdms"
    p.write_bytes(b"not a tdms file at all" * 10)
    cases["garbage"] = (p, "cannot read TDMS")
    p = tmp_path / "i.csv"
    t = np.arange(64) * 1e-3
    t[20] = t[19]
    lines = ["time_s,in_count,out_count,in_torque,out_torque"] + [f"{a},{k},{k},0,1" for k, a in enumerate(t)]
    p.write_text("\n".join(lines))
    cases["non-monotonic time"] = (p, "increase strictly")
    p = tmp_path / "j.csv"
    p.write_text("\n".join(["time_s,in_count,out_count,in_torque,out_torque"] +
                           [f"{k * 1e-3},{k},{k},0,{'x' if k == 7 else 1}" for k in range(64)]))
    cases["text cell"] = (p, "not finite")
    p = tmp_path / "k.csv"
    p.write_text("\n".join(["time_s,in_count,in_count,in_torque,out_torque"] + [f"{k * 1e-3},{k},{k},0,1" for k in range(64)]))
    cases["duplicate column"] = (p, "duplicate")
    p = tmp_path / "l.txt"
    p.write_text("x")
    cases["suffix"] = (p, "expected a .csv or .tdms")
    cases["short"] = (_tdms(tmp_path / "m.tdms", n=8), "at least 16 samples")
    return cases


def test_declared_units_are_converted_to_si(tmp_path):
    """Units are read by pint (drivetrain.units): a torque channel in kN m, mN m or the engineering
    'Nm' comes back in N m (x1000, x0.001, x1), its values otherwise untouched."""
    for unit, f in (("kN m", 1e3), ("mNm", 1e-3), ("Nm", 1.0), ("N·m", 1.0)):
        p = _tdms(tmp_path / f"u{f:g}.tdms", Torque__out_torque=(np.full(64, 2.5), unit))
        ch = read_acquisition(p, CH, "acquisitions[0]")
        np.testing.assert_allclose(ch["out_torque"].values, 2.5 * f, rtol=1e-12)


def test_a_stuck_ring_encoder_is_one_line(tmp_path):
    """A ring encoder that reads no motion (a stuck counter) while the sun turns: the order-domain
    low-pass has no ring speed to follow; one line, not a filter error."""
    cfg = config([120.0], powered="sun", duration_s=1.0)
    g, _ = one(cfg)
    dt, enc = g["Encoders"]
    cs = unwrap_counter(enc["in_count"][0])
    stuck = np.full(cs.size, 12345)                       # the ring counter as a stuck encoder gives it
    th_r = counts_to_angle(stuck, 2048)
    w_ring = (th_r[-1] - th_r[0]) / (cs.size * dt)         # the mean speed the study computes
    assert np.ptp(counts_to_angle(cs, 2048)) > 1.0         # while the sun turns
    with pytest.raises(InputError, match="ring stands still"):
        an.order_cutoff_Hz(72.0, w_ring)


def test_every_malformed_file_gives_a_one_line_error(tmp_path):
    """Done-when: each malformed acquisition is refused with an InputError naming the acquisition and
    the channel, one line."""
    for name, (path, msg) in _malformed(tmp_path).items():
        with pytest.raises(InputError) as exc:
            read_acquisition(path, CH, "acquisitions[0]")
        text = str(exc.value)
        assert msg in text, (name, text)
        assert "\n" not in text and text.startswith("acquisitions[0]"), (name, text)


def test_malformed_file_through_the_cli_exits_2_with_one_line(tmp_path):
    """The same through ``drivetrain rig``: exit 2, one line on stderr, no traceback, nothing written."""
    p = tmp_path / "bad.tdms"
    x = np.ones(64)
    x[3] = np.inf
    _tdms(p, Torque__out_torque=(x, "N m"))
    (tmp_path / "rig.toml").write_text('study = "rig"\n[[acquisitions]]\nfile = "bad.tdms"\ntest = "t"\nspeed_rpm = 60\n')
    r = subprocess.run([sys.executable, "-m", "drivetrain", "rig", str(tmp_path / "rig.toml"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert "acquisitions[0].out_torque" in r.stderr
    assert not (tmp_path / "o").exists()


def test_config_refuses_at_load_time(tmp_path):
    """What a run would refuse, loading refuses: a missing file, q != n_s + n_r, a coil pole out of
    range, the same encoder twice, an unknown logical channel."""
    base = dict(study="rig", acquisitions=[dict(file=str(tmp_path / "none.tdms"), test="t", speed_rpm=60)])
    with pytest.raises(InputError, match="not found"):
        validate(RigStudy, base)
    ok = dict(base, simulate={})
    for over, msg in ((dict(gear=dict(q=17)), "differs from n_s \\+ n_r"), (dict(gear=dict(coil_poles=[0])), "numbered 1..18"),
                      (dict(encoders={"in": {"rotor": "ring"}}), "different rotors"),
                      (dict(channels={"speed": "x"}), "unknown logical channel")):
        with pytest.raises(InputError, match=msg):
            validate(RigStudy, dict(ok, **over))


def test_dumps_toml_round_trips_a_config():
    """The TOML writer of rig-simulate: read_toml(dumps_toml(d)) == d for a dumped study config."""
    cfg = config([60.0, 120.0])
    d = cfg.model_dump(mode="json", by_alias=True, exclude_none=True)
    import tomllib

    assert tomllib.loads(dumps_toml(d)) == d
    assert validate(RigStudy, tomllib.loads(dumps_toml(d))) == cfg


def test_fem_overlay_agrees_with_the_measured_flux():
    """With [fem] the study solves our FEM (linear steel mu_r 1e4, mesh level 2) at the measured rotor
    angles of coil 1 (the pmg study's probes, §7.6): its coil fluxes agree with the flux recovered from
    the simulated EMF (the analytical model, an independent method) within 3 % of the amplitude, at
    six positions over a sun pole-pair pitch (the analytical model was checked against the FEM probes
    to 3 % at level 3; measured here: 0.3 % radial, 1.2 % tangential)."""
    acqs = [dict(file="a.tdms", test="t", powered="ring", speed_rpm=120.0)]
    cfg = validate(RigStudy, dict(study="rig", acquisitions=acqs, simulate=dict(duration_s=2.0),
                                  fem=dict(mesh_level=2, points=6, steel=1e4)))
    ds = run_rig(cfg, RUNNER)
    for kind in ("radial", "tangential"):
        fem, meas = ds[f"fem_flux_{kind}"].values, ds[f"fem_measured_flux_{kind}"].values
        assert fem.size == 6
        assert np.max(np.abs(fem - meas)) < 0.03 * np.max(np.abs(meas)), kind


@pytest.mark.skipif(not __import__("drivetrain.magnetics.fem3d", fromlist=["available"]).available(),
                    reason="the fem3d extra (NGSolve) is not installed")
def test_fem_overlay_with_the_3d_coil_flux():
    """[fem] end_effects = "fem3d": one 3D solve of the gear over its length (and of it infinitely
    long) gives the pole-coil flux ratio, and the overlay carries the FEM fluxes times it. The 10 mm gear's coils
    link less than the 2D flux, but a larger share than the torque keeps (the torque is a product of
    two leaking fields, the flux one of them): k_torque (the quasi-3D factor) < ratio < 1."""
    from drivetrain.magnetics import end_effects

    acqs = [dict(file="a.tdms", test="t", powered="ring", speed_rpm=120.0)]
    cfg = validate(RigStudy, dict(study="rig", acquisitions=acqs, simulate=dict(duration_s=2.0),
                                  fem=dict(mesh_level=1, points=4, steel=1e4, end_effects="fem3d")))
    ds = run_rig(cfg, RUNNER)
    k = end_effects.factor(cfg.gear.pmg_design())
    for kind in ("radial", "tangential"):
        f = float(ds[f"coil_flux_factor_{kind}"])
        assert k < f < 1.0, kind
        np.testing.assert_allclose(ds[f"fem_flux_3d_{kind}"].values, f * ds[f"fem_flux_{kind}"].values)


def test_coil_areas_follow_the_gear_design_unless_given():
    """The rig's coils are on the carrier poles of its one gear design: by default the radial coil
    spans the pole arc at mid radius, pole_arc_ratio 2 pi r_m / q x L, and the tangential coil the pole
    thickness x L. Table 7.7: R_ext 62.5 mm, stack 6 + 6.75 + 2 + 8.25 + 2 + 5 + 8.5 = 38.5 mm, so the
    poles span r = 38.75..47 mm, r_m = 42.875 mm; with L = 10 mm the radial area is
    0.5 x 2 pi x 42.875 / 18 x 10 mm^2 = 74.83 mm^2 and the tangential 82.5 mm^2 (by hand)."""
    from drivetrain.testrig.config import GearConfig

    g = GearConfig()
    assert g.coil_area("radial") == pytest.approx(0.5 * 2 * math.pi * 42.875 / 18 * 10 * 1e-6, rel=1e-12)
    assert g.coil_area("tangential") == pytest.approx(8.25 * 10 * 1e-6, rel=1e-12)
    g2 = GearConfig(pole_width_mm=7.0, pole_thickness_mm=9.0, L_mm=12.0)
    assert g2.coil_area("radial") == pytest.approx(7.0 * 12.0 * 1e-6, rel=1e-12)
    assert g2.coil_area("tangential") == pytest.approx(9.0 * 12.0 * 1e-6, rel=1e-12)
    with pytest.raises(Exception, match="pole_width_mm"):
        GearConfig(pole_width_mm=-1.0)
