"""Gearshift noise (thesis §3.4-3.6): impulse responses and MISO against the modal model's exact time
integration, UFF58 and CSV round trips and errors, event detection (planted impacts, the DCT's own
event times), clunk metrics, the nvh study end to end."""
import copy
import json
import math
import tomllib

import numpy as np
import pytest
from scipy import signal

from conftest import EXAMPLES
from drivetrain.config import validate
from drivetrain.errors import InputError
from drivetrain.io import frf as F
from drivetrain.io.tables import write_time_table
from drivetrain.nvh import events as ev
from drivetrain.nvh.housing import Housing
from drivetrain.nvh.miso import impulse_responses, miso, siso
from drivetrain.nvh.study import FORCE_COLUMNS, NVHStudy, run_nvh, run_nvh_variants, summary_nvh
from drivetrain.variants import expand
from drivetrain.runner import Runner

FS = 8192.0                                     # Hz: a sampling rate that keeps the tests small


@pytest.fixture(scope="module")
def housing():
    return Housing(n_modes=120, n_below_1k=30, f_top_Hz=3000.0)


@pytest.fixture(scope="module")
def frf(housing):
    return housing.frf(f_max_Hz=FS / 2, df_Hz=0.5)


@pytest.fixture(scope="module")
def ir(frf):
    return impulse_responses(frf, 1 / FS)


def band_limited(rng, n, f_hi, fs=FS, n_ch=24, scale=100.0):
    """Random forces low-passed below f_hi (8th-order Butterworth, applied forward and backward),
    starting and ending at rest (a Hann taper)."""
    b, a = signal.butter(8, f_hi / (fs / 2))
    x = signal.filtfilt(b, a, rng.normal(size=(n_ch, n)), axis=-1) * np.hanning(n)
    return scale * x / np.std(x)


def test_unit_impulse_returns_the_impulse_response(ir):
    """Done-when: the convolution of a unit impulse returns the impulse response (at its lags: from
    ``lead`` samples before the impulse, where the band-edge taper spreads the mass line's jump)."""
    h, lead = ir.h, ir.lead
    N, n0 = 3000, 100
    for k in (0, 5, 23):
        f = np.zeros((24, N))
        f[k, n0] = 1.0
        a = miso(ir, f, hold=False)
        L = min(N - n0 + lead, h.shape[-1])
        np.testing.assert_allclose(a[:, n0 - lead:n0 - lead + L], h[:, k, :L], atol=1e-12 * np.max(np.abs(h)))
        assert np.max(np.abs(a[:, :n0 - lead])) < 1e-12 * np.max(np.abs(h))
    # a band-limited response spreads its jump at t = 0 over a few samples on both sides: by ``lead``
    # samples before the impulse it has died out
    assert np.max(np.abs(h[..., :8])) < 1e-4 * np.max(np.abs(h))


def test_miso_equals_the_sum_of_the_24_siso(ir):
    """Done-when: MISO equals the sum of the 24 single-input responses."""
    rng = np.random.default_rng(1)
    f = band_limited(rng, 4000, 1500.0)
    a = miso(ir, f)
    for j in range(3):
        s = sum(siso(ir, j, k, f[k]) for k in range(24))
        np.testing.assert_allclose(a[j], s, rtol=1e-10, atol=1e-10 * np.max(np.abs(a[j])))


def test_overlap_add_blocks_equal_one_linear_convolution(ir):
    """A record of five impulse-response lengths goes through several overlap-add blocks (and the
    held first value through the first): the same accelerations as one direct linear convolution of
    the held input with each impulse response (scipy.signal.fftconvolve, summed over the inputs),
    and a kept spectra dict gives the same result on the next record."""
    from drivetrain.nvh.miso import block_length

    L, lead = ir.h.shape[-1], ir.lead
    N = 5 * L
    assert block_length(L, N + L) < N + 2 * L            # more than one block
    rng = np.random.default_rng(4)
    f = band_limited(rng, N, 1500.0, n_ch=24) + 50.0     # a static load as well: the hold matters
    X = np.concatenate([np.repeat(f[:, :1], L, axis=1), f], axis=1)
    ref = np.array([sum(signal.fftconvolve(X[k], ir.h[j, k])[L + lead:L + lead + N] for k in range(24)) for j in range(3)])
    spectra: dict = {}
    for _ in range(2):
        a = miso(ir, f, spectra=spectra)
        np.testing.assert_allclose(a, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)))
    assert len(spectra) == 1


def test_frf_route_equals_the_modal_time_integration(housing, ir):
    """Done-when: the FRF route (inverse FFT of the inertances, FFT convolution) equals a direct time
    integration of the modal model - each mode q'' + 2 zeta w q' + w^2 q = phi^T F discretised exactly
    for forces linear between samples (first-order hold), the acceleration phi (phi^T F - 2 zeta w q'
    - w^2 q) with its mass line (the direct phi phi^T F term) - within 1 % RMS, on a band-limited force
    history."""
    rng = np.random.default_rng(2)
    N = int(2.5 * FS)
    # band-limited to 10 % of the sampling rate; the modal filters run at 8 x the rate on the force
    # resampled band-limited, so a force linear between their samples is the same force
    f = band_limited(rng, N, 800.0)
    a_frf = miso(ir, f, hold=False)
    up = 8
    omega, zeta, PP, PB = housing.modes()
    PB = PB.reshape(-1, omega.size)                       # (24, n_modes), input index b*3 + d
    p = PB.T @ signal.resample_poly(f, up, 1, axis=-1)   # modal forces (n_modes, up N)
    a_ref = np.zeros((3, up * N))
    dt = 1 / FS / up
    for r in range(omega.size):
        w, z = omega[r], zeta[r]
        A = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
        sysd = signal.cont2discrete((A, np.array([[0.0], [1.0]]), np.array([[-w * w, -2 * z * w]]), np.array([[1.0]])),
                                    dt, method="foh")
        b, a = signal.ss2tf(*sysd[:4])
        y = signal.lfilter(b[0], a, p[r])
        a_ref += PP[:, r, None] * y[None, :]
    a_ref = a_ref[:, ::up]
    for j in range(3):
        err = np.sqrt(np.mean((a_frf[j] - a_ref[j]) ** 2)) / np.sqrt(np.mean(a_ref[j] ** 2))
        assert err < 0.01, (j, err)


def test_frf_must_reach_the_nyquist_frequency(housing):
    narrow = housing.frf(f_max_Hz=2000.0, df_Hz=0.5)
    with pytest.raises(InputError, match="need it to 4096 Hz"):
        impulse_responses(narrow, 1 / FS)


@pytest.fixture(scope="module")
def small_frf(housing):
    """A short set whose values have 12 significant digits (what ASCII UFF58 keeps)."""
    s = housing.frf(f_max_Hz=100.0, df_Hz=0.5)
    s.A = np.array([float(f"{x:.11e}") for x in s.A.real.ravel()]).reshape(s.A.shape) + \
        1j * np.array([float(f"{x:.11e}") for x in s.A.imag.ravel()]).reshape(s.A.shape)
    return s


@pytest.mark.parametrize("binary", [False, True])
def test_uff58_round_trip_is_lossless(tmp_path, small_frf, binary):
    """Done-when: a UFF58 round trip (ASCII and binary) is lossless (ASCII keeps 12 significant
    digits: values with 12 come back bit for bit; binary keeps every bit)."""
    path = F.write_uff(tmp_path / "housing.uff", small_frf, binary=binary)
    back = F.read_uff(path, small_frf.nodes, small_frf.response_node)
    np.testing.assert_array_equal(back.frequency, small_frf.frequency)
    np.testing.assert_array_equal(back.A, small_frf.A)
    # the records carry what the issue asks: function type 4, acceleration over force, nodes/directions
    import pyuff
    rec = pyuff.UFF(str(path)).read_sets(0)
    assert rec["func_type"] == 4 and rec["ordinate_spec_data_type"] == 12 and rec["orddenom_spec_data_type"] == 13
    assert (rec["rsp_node"], rec["rsp_dir"], rec["ref_node"], rec["ref_dir"]) == (1, 1, 11, 1)


def test_csv_round_trip_and_sign_of_negative_directions(tmp_path, small_frf):
    back = F.read_csv(F.write_csv(tmp_path / "housing.csv", small_frf))
    np.testing.assert_array_equal(back.A, small_frf.A)


def test_frf_file_errors_name_the_record(tmp_path, small_frf):
    import pyuff
    path = F.write_uff(tmp_path / "ok.uff", small_frf)
    sets = pyuff.UFF(str(path)).read_sets()

    def write(name, recs):
        p = tmp_path / name
        pyuff.UFF(str(p)).write_sets(recs, mode="add")
        return p
    nodes, rn = small_frf.nodes, small_frf.response_node
    with pytest.raises(InputError, match="pairs missing"):
        F.read_uff(write("missing.uff", sets[:-1]), nodes, rn)
    bad = copy.deepcopy(sets)
    bad[3]["func_type"] = 1
    with pytest.raises(InputError, match="record 4 .*function type 1"):
        F.read_uff(write("type.uff", bad), nodes, rn)
    bad = copy.deepcopy(sets)
    bad[5]["x"] = bad[5]["x"] * 2
    with pytest.raises(InputError, match="record 6 .*frequency axis"):
        F.read_uff(write("axis.uff", bad), nodes, rn)
    bad = copy.deepcopy(sets)
    bad[7]["ordinate_spec_data_type"] = 11
    with pytest.raises(InputError, match="record 8 .*12/13"):
        F.read_uff(write("units.uff", bad), nodes, rn)
    with pytest.raises(InputError, match="two bearings share"):
        F.read_uff(path, {**nodes, "B": nodes["A"]}, rn)


def test_planted_engagement_in_a_force_history_is_found(tmp_path):
    """Done-when: an engagement planted in a synthetic force history (a 0.3 ms, 2 kN axial impact on
    bearing C over slowly varying loads) is found within 1 ms by the nvh study on a force file."""
    fs = 25600.0
    t = np.arange(int(1.0 * fs)) / fs
    rng = np.random.default_rng(3)
    cols = {c: 500 * np.sin(2 * np.pi * (3 + i % 5) * t + i) + rng.normal(0, 2.0, t.size) for i, c in enumerate(FORCE_COLUMNS)}
    t0 = 0.6173
    pulse = np.where((t >= t0) & (t < t0 + 3e-4), 2000 * np.sin(np.pi * (t - t0) / 3e-4), 0.0)
    cols["C_x"] = cols["C_x"] + pulse
    write_time_table(tmp_path / "forces.csv", t, cols)
    cfg = validate(NVHStudy, {"study": "nvh", "forces": {"file": "forces.csv"},
                              "frf": {"f_max_Hz": 12800.0, "df_Hz": 1.0, "housing": {"n_modes": 80, "n_below_1k": 20}}},
                   base_dir=tmp_path)
    ds = run_nvh(cfg, Runner(progress=False))
    times = ds.event_time.values[0]
    found = times[np.isfinite(times)]
    assert found.size == 1 and abs(found[0] - t0) < 1e-3
    # the largest acceleration peak is attributed to it
    k = int(np.nanargmax(ds.peak_value.values[0]))
    assert int(ds.peak_event.values[0, k]) == 0


@pytest.fixture(scope="module")
def dct_windows():
    """The default manoeuvre's first upshift and the first downshift at 25.6 kHz."""
    from drivetrain.dct.config import DCTStudy
    from drivetrain.dct.study import run_dct
    d = tomllib.loads((EXAMPLES / "dct_sedan.toml").read_text())
    d["solver"]["sample_ms"] = 1 / 25.6
    d["output"] = {"windows": [[2.95, 3.30], [3.95, 4.70], [17.45, 17.80], [18.45, 19.20]]}
    d["manoeuvre"]["t_end"] = 19.3
    return run_dct(validate(DCTStudy, d), Runner(progress=False))


def test_the_five_event_kinds_at_the_dcts_own_times(dct_windows):
    """Done-when: the five event kinds are found in the default manoeuvre at the DCT's own event
    times: engagements at the first dog meeting after the ring, disengagements, clutch starts and ends
    at the control's events (within one output sample where the run is sampled at 25.6 kHz), backlash
    recoveries where the dogs' torque has changed sign shortly before."""
    d = dct_windows.isel(variant=0)
    found = ev.from_dct(d, x_end=9.12e-3)
    kinds = {e.kind for e in found}
    assert {"engagement", "disengagement", "on_coming_start", "off_going_end", "zero_crossing"} <= kinds
    names, times = d.event_name.values, d.event_time.values
    t = d.time.values
    win = d.window.values

    def in_window(x):
        k = np.searchsorted(t, x)
        return 0 < k < t.size and win[k] >= 0 and win[k - 1] >= 0

    own = {"engagement": [times[i] for i in range(len(names)) if names[i] in ("dog_pass", "dog_contact")
                          and names[i - 1] == "ring_passed"],
           "disengagement": [times[i] for i in range(len(names)) if names[i] == "dogs_released"],
           "on_coming_start": [times[i] for i in range(len(names)) if names[i] == "on_coming_start"],
           "off_going_end": [times[i] for i in range(len(names)) if names[i] == "off_going_end"]}
    for kind, ref in own.items():
        ref = [x for x in ref if in_window(x)]
        got = [e.time for e in found if e.kind == kind and in_window(e.time)]
        assert len(got) == len(ref) and len(ref) >= 1, kind
        np.testing.assert_allclose(got, ref, atol=1.01 / 25600, err_msg=kind)
    T = d.dog_torque.values
    for e in found:
        if e.kind != "zero_crossing" or not in_window(e.time):
            continue
        s = e.unit - 1
        m = (t <= e.time) & (t >= e.time - 0.05)
        assert np.any(np.diff(np.sign(T[s][m])) != 0), e


def test_clunk_metrics_by_hand():
    """Peak-to-peak and RMS in the event window, computed for a known signal; NaN outside the data:
    two periods of a 250 Hz sine sampled at 10 kHz (40 samples a period, the crests on samples) give a
    peak-to-peak of 2 and, over the 551 samples of [t - 5 ms, t + 50 ms], an RMS of sqrt(40 / 551)
    (the sum of sin^2 over a sampled period is half its 40 samples)."""
    t = np.arange(10000) / 10000.0
    a = np.zeros((3, t.size))
    two = (t >= 0.5) & (t < 0.508)
    a[0, two] = np.sin(2 * np.pi * 250 * (t[two] - 0.5))
    events = [ev.Event(0.5, "impact"), ev.Event(0.99, "impact")]
    ptp, rms = ev.clunk_metrics(t, a, np.zeros(t.size, np.int16), events, 5e-3, 50e-3)
    assert ptp[0, 0] == pytest.approx(2.0, abs=1e-9)
    assert rms[0, 0] == pytest.approx(math.sqrt(40 / 551), rel=2e-3)
    assert ptp[0, 1] == 0.0
    assert np.all(np.isnan(ptp[1]))                      # its window runs past the record


def test_nvh_study_with_variants_and_measured_data(tmp_path):
    """A short nvh run of the default DCT with two [variants] of the 2nd idle gear inertia: the files of the CLI, the
    summary keys with consistent values, and measured accelerations (the simulation plus noise) that
    give the simulated clunk metrics back within 5 %."""
    d = tomllib.loads((EXAMPLES / "nvh_sedan.toml").read_text())
    d["forces"].update(dct=str(EXAMPLES / "dct_sedan.toml"), t_end=4.8, windows=[[2.95, 3.3], [3.95, 4.7]])
    d["variants"] = {"nominal": {}, "gear 2 inertia -7 %": {"scale": {"forces.dct.layout.gears.2.inertia": 0.93}}}
    d["events"]["phases"] = {"upshift": [2.9, 4.8]}
    text = json.dumps(d)
    ds = run_nvh_variants(expand(NVHStudy, json.loads(text)), Runner(progress=False))
    s = summary_nvh(ds)
    for k in ("miso_wall_s", "samples", "inputs", "acceleration_rms_m_s2", "acceleration_peak_m_s2", "events",
              "sensitivity"):
        assert k in s
    assert s["inputs"] == 24
    for c in "xyz":
        assert 0 < s["acceleration_rms_m_s2"][c] < s["acceleration_peak_m_s2"][c]
    kinds = {e["kind"] for e in s["events"]}
    assert {"engagement", "on_coming_start", "off_going_end"} <= kinds
    assert set(s["sensitivity"]) == {"nominal", "gear 2 inertia -7 %"}
    # measured = simulated nominal acceleration + 2 % noise
    nom = ds.sel(variant="nominal")
    ok = np.isfinite(nom.acceleration.values[0])
    tm, am = ds.time.values[ok], nom.acceleration.values[:, ok]
    rng = np.random.default_rng(4)
    write_time_table(tmp_path / "meas.csv", tm, {f"a_{c}": am[i] + 0.02 * np.std(am[i]) * rng.normal(size=tm.size)
                                                  for i, c in enumerate("xyz")})
    d2 = json.loads(text)
    d2["measured"] = [{"file": str(tmp_path / "meas.csv"), "variant": "nominal"}]
    ds2 = run_nvh_variants(expand(NVHStudy, d2), Runner(progress=False))
    sim = ds2.peak_to_peak.sel(variant="nominal").values
    mea = ds2.measured_peak_to_peak.sel(measured="nominal").values
    both = np.isfinite(sim) & np.isfinite(mea)
    assert both.sum() > 6
    np.testing.assert_allclose(mea[both], sim[both], rtol=0.05)
