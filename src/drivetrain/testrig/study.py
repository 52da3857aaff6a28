"""The ``rig`` study: analysis of a folder of test-rig acquisitions of the magnetic gearbox (thesis ch. 8).

run_rig(config, runner) -> xarray.Dataset, per acquisition (dimension ``step``): decoded speeds and
decoding errors (§8.2.2), the mean torque loss of the powered side and its low-speed-side equivalent
(§8.4, Fig. 8.22-8.24), the torque waveform over one sun revolution (Fig. 8.25), its spectrum in the
band and highest lines (Fig. 8.26-8.27), the order-tracked spectrum (an rpm-order map over the steps),
the transmission ratio and its Eq. 8.2 ripple (Fig. 8.29-8.30; of the ring-synchronous orders up to
``ratio_max_order``, :func:`~drivetrain.testrig.analysis.synchronous_ratio`), the coil voltages, fluxes (Eq. 7.24)
and inductions over the sun revolution (Fig. 8.15-8.20) with the analytical model's at the same rotor
angles, the flux over the ring angle; across steps, the line families (orders vs constant-frequency
lines), the ring-magnet check (§8.3.1) and, with ``[fem]``, the FEM probe fluxes (§7.6).
summary_rig(ds) -> the headline numbers.

With ``[simulate]`` the acquisitions are first simulated (:mod:`drivetrain.testrig.simulate`) into a
temporary folder and the truth is kept beside the results (``truth_*`` variables).
"""
from __future__ import annotations

import math
import shutil
import tempfile
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from .. import results
from ..errors import InputError
from ..io.rig import read_acquisition, unwrap_counter
from ..runner import Runner, default_runner
from . import analysis as an
from .config import COILS, RigStudy  # noqa: F401  (RigStudy: the registry's config model)
from .encoders import Decoded, counts_to_angle, decode_quadrature

TWO_PI = 2 * math.pi
SUN_BINS = 360          # torque, voltage, flux over one sun revolution: 1 degree bins
TRACE_POINTS = 600      # ratio and speed traces kept per step (for the figures)


def _coil_names(cfg: RigStudy) -> list[str]:
    return [f"pole{k}_{c}" for k in range(1, len(cfg.gear.coil_poles) + 1) for c in COILS]


def _encoder(cfg: RigStudy, ch: dict, shaft: str, field: str) -> tuple[np.ndarray, np.ndarray, Decoded]:
    """(t, counts, decoding report) of one shaft from its counter or its A/B/Z lines."""
    enc = cfg.encoders.in_ if shaft == "in" else cfg.encoders.out
    if f"{shaft}_count" in ch:
        c = ch[f"{shaft}_count"]
        counts = unwrap_counter(c.values, enc.counter_bits)
        return c.t, counts, Decoded(counts)
    lines = {x: ch.get(f"{shaft}_{x}") for x in ("A", "B", "Z", "A_n", "B_n", "Z_n")}
    if lines["A"] is None or lines["B"] is None:
        raise InputError(f"{field}.{shaft}_count", f"neither a counter channel nor the {shaft}_A/{shaft}_B lines found")
    t = lines["A"].t
    for x, c in lines.items():
        if c is not None and c.t.size != t.size:
            raise InputError(f"{field}.{shaft}_{x}", f"has {c.t.size} samples, {shaft}_A has {t.size}")
    val = {x: (None if c is None else c.values) for x, c in lines.items()}
    dec = decode_quadrature(val["A"], val["B"], val["Z"], enc.n_div, A_n=val["A_n"], B_n=val["B_n"],
                            Z_n=val["Z_n"], prefix=f"{shaft}_")
    return t, dec.counts, dec


def _binned(angle: np.ndarray, x: np.ndarray, nbins: int) -> np.ndarray:
    """Mean of x per bin of angle mod 2 pi (NaN where no sample fell)."""
    k = np.floor(np.mod(angle, TWO_PI) / TWO_PI * nbins).astype(int) % nbins
    c = np.bincount(k, None, nbins)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(c > 0, np.bincount(k, x, nbins) / c, np.nan)


def _decimate(t: np.ndarray, x: np.ndarray, n: int) -> np.ndarray:
    return np.interp(np.linspace(t[0], t[-1], n), t, x)


def _analyse_one(task) -> dict:
    """Everything of one acquisition (a pool task): reads, decodes, analyses."""
    cfg, i, path, flux_model = task
    acq, gear, A = cfg.acquisitions[i], cfg.gear, cfg.analysis
    field = f"acquisitions[{i}]"
    names = ["in_count", "out_count", "in_torque", "out_torque"] + _coil_names(cfg) + \
        [f"{s}_{x}{n}" for s in ("in", "out") for x in "ABZ" for n in ("", "_n")]
    optional = tuple(n for n in names if n != f"{cfg.encoders.of(acq.powered)[0]}_torque")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ch = read_acquisition(path, {n: cfg.channel(n) for n in names}, field, optional=optional)
        enc = {}
        for shaft in ("in", "out"):
            t, c, dec = _encoder(cfg, ch, shaft, field)
            rotor = (cfg.encoders.in_ if shaft == "in" else cfg.encoders.out).rotor
            n_div = (cfg.encoders.in_ if shaft == "in" else cfg.encoders.out).n_div
            enc[rotor] = (t, c, dec, n_div)
    ts, cs, ds_, nds = enc["sun"]
    tr, cr, dr, ndr = enc["ring"]
    if ts.size != tr.size or abs(ts[1] - ts[0] - (tr[1] - tr[0])) > 1e-12:
        raise InputError(f"{field}.encoders", "the two encoders must share one time base")
    th_s, th_r = counts_to_angle(cs, nds), counts_to_angle(cr, ndr)
    dur = ts[-1] - ts[0]
    w_s_mean, w_r_mean = (th_s[-1] - th_s[0]) / dur, (th_r[-1] - th_r[0]) / dur
    powered_w = w_r_mean if acq.powered == "ring" else w_s_mean
    if abs(powered_w) < 1e-6:
        raise InputError(f"{field}", f"the {acq.powered} (powered) does not turn in {Path(path).name}")
    # count-difference speeds per window (the decoding check)
    from .encoders import window_speed

    tw, ws_win = window_speed(ts, cs, nds, A.speed_window_s)
    _, wr_win = window_speed(tr, cr, ndr, A.speed_window_s)
    # ---- torque
    pshaft = cfg.encoders.of(acq.powered)[0]
    tq = ch[f"{pshaft}_torque"]
    oshaft = "out" if pshaft == "in" else "in"
    other = ch.get(f"{oshaft}_torque")
    loss = float(np.mean(tq.values))
    tau_abs = abs(gear.ratio)
    loss_low = loss if acq.powered == "ring" else loss * tau_abs     # ring (low-speed) side equivalent
    # staircase-free angles (zero-phase low-pass of the counts at ratio_max_order ring orders) for
    # everything resampled in angle
    cut = an.order_cutoff_Hz(A.ratio_max_order, w_r_mean)
    sm_s, _ = an.smooth_angle(ts, cs, nds, cut)
    sm_r, _ = an.smooth_angle(tr, cr, ndr, cut)
    th_at_tq = {"sun": np.interp(tq.t, ts, sm_s), "ring": np.interp(tq.t, tr, sm_r)}
    f, amp = an.amplitude_spectrum(tq.t, tq.values, A.band_Hz)
    lf, la = an.highest_lines(f, amp, A.n_lines, A.min_line_Hz)
    orders, oamp = an.order_spectrum(tq.t, th_at_tq[acq.powered], tq.t, tq.values, A.samples_per_rev, A.max_order)
    # ---- ratio (Eq. 8.2)
    tt, ws, wr, tau = an.transmission_ratio(ts, cs, cr, nds, ndr, cut)
    profile, kept, ratio_orders = an.synchronous_ratio(tau, np.interp(tt, tr, sm_r), A.ratio_max_order,
                                                       A.ratio_noise_factor)
    # ---- coils
    coils = {}
    for name in _coil_names(cfg):
        if name not in ch:
            continue
        c = ch[name]
        thr_c = np.interp(c.t, tr, sm_r)
        ths_c = np.interp(c.t, ts, sm_s)
        phi = an.flux_from_emf(c.t, c.values, gear.coil_turns, thr_c)
        k = int(name[4]) if name[4].isdigit() else 1
        kind = name.split("_")[1]
        coil_angle = gear.coil_angle(k)
        model = None
        if flux_model is not None:
            alpha = coil_angle - math.radians(gear.coil_angle_deg)
            # model frame: ring encoder frame turned by the coil angle (magnet 1 at the ring index)
            model = flux_model.flux(kind, ths_c - math.radians(gear.coil_angle_deg + gear.sun_magnet_deg) - alpha,
                                    thr_c - math.radians(gear.coil_angle_deg) - alpha)
        coils[name] = dict(
            flux_max=float(np.max(np.abs(phi))),
            induction_max=float(np.max(np.abs(phi)) / gear.coil_area(kind)),
            emf_sun=_binned(ths_c, c.values, SUN_BINS),
            flux_sun=_binned(ths_c, phi, SUN_BINS),
            model_sun=None if model is None else _binned(ths_c, model, SUN_BINS),
            ring_profile=an.ring_profile(coil_angle - thr_c, phi, gear.n_r, A.flux_bins_per_magnet))
        if i == 0 and cfg.fem is not None:        # the FEM overlay's positions come from the first step
            coils[name].update(phi=phi, ths=ths_c, thr=thr_c)
    return dict(
        index=i, warnings=[str(w.message) for w in caught],
        w_sun=w_s_mean, w_ring=w_r_mean, duration=dur,
        speed_window_t=tw, speed_window_sun=ws_win, speed_window_ring=wr_win,
        errors={"sun": ds_.errors, "ring": dr.errors}, broken=ds_.broken_lines + dr.broken_lines,
        indexed={"sun": ds_.indexed, "ring": dr.indexed},
        loss=loss, loss_low=loss_low, other_mean=float(np.mean(other.values)) if other is not None else math.nan,
        torque_sun=_binned(th_at_tq["sun"], tq.values, SUN_BINS),
        f=f, amp=amp, lines_f=lf, lines_a=la, orders=orders, order_amp=oamp,
        ratio_t=_decimate(tt, tt, TRACE_POINTS), ratio=_decimate(tt, tau, TRACE_POINTS),
        w_sun_trace=_decimate(tt, ws, TRACE_POINTS), w_ring_trace=_decimate(tt, wr, TRACE_POINTS),
        ratio_mean=float(np.mean(tau)), ripple=an.ratio_ripple(profile), ratio_band_Hz=cut,
        ratio_orders=ratio_orders, ratio_orders_kept=kept, coils=coils)


def _fem_overlay(cfg: RigStudy, res: dict, runner: Runner) -> dict | None:
    """FEM probe fluxes of coil 1 (§7.6: the probes of ``drivetrain pmg``) at ``points`` instants of
    the first acquisition spanning one sun pole-pair pitch, at the measured rotor angles."""
    from ..config import read_toml, validate
    from ..magnetics.fem3d import DEFAULT_LEVEL
    from ..magnetics.study import PMGStudy, PositionSolver, coil_flux_factors, end_effect_solve, probe_points

    fem, gear = cfg.fem, cfg.gear
    if fem.pmg:
        pcfg = validate(PMGStudy, read_toml(fem.pmg), base_dir=Path(fem.pmg).parent)
        design_cfg, steel = pcfg.design, pcfg.materials.steel
    else:
        design_cfg, steel = gear.design_config(), fem.steel
    for k in ("n_s", "n_r", "q"):
        if getattr(design_cfg, k) != getattr(gear, k):
            raise InputError(f"fem.pmg.design.{k}", f"{getattr(design_cfg, k)} differs from gear.{k} = {getattr(gear, k)}")
    name = next((n for n in res["coils"] if n.startswith("pole1_")), None)
    if name is None:
        return None
    c = res["coils"][name]
    ths, thr = c["ths"], c["thr"]
    span = TWO_PI / gear.n_s
    rel = np.abs(ths - ths[0])
    if rel[-1] < span:
        raise InputError("fem", "the first acquisition covers less than one sun pole-pair pitch")
    idx = np.searchsorted(rel, np.arange(fem.points) * span / fem.points)
    off_r = math.radians(gear.coil_angle_deg)
    off_s = math.radians(gear.coil_angle_deg + gear.sun_magnet_deg)
    alpha = gear.coil_angle(1) - off_r
    angles = [(float(ths[j] - off_s - alpha), 0.0, float(thr[j] - off_r - alpha)) for j in idx]
    solver = PositionSolver(design_cfg, steel, fem.mesh_level, runner)
    rows = solver(angles, "FEM coil probes", probes=probe_points(design_cfg.design()))
    out = {kind: np.array([r[f"flux_{kind}"] for r in rows]) for kind in COILS}
    meas = {kind: res["coils"][f"pole1_{kind}"]["phi"][idx] for kind in COILS if f"pole1_{kind}" in res["coils"]}
    factors = None
    if fem.end_effects == "fem3d":      # the 3D coil-flux ratio of one 3D solve (the ideal peak position)
        th_r = math.pi / (2 * design_cfg.design().n_r)
        factors = coil_flux_factors(end_effect_solve(design_cfg, steel, th_r, DEFAULT_LEVEL, runner))
    return dict(theta_s=np.mod(ths[idx], TWO_PI), fem=out, measured=meas, mesh_level=fem.mesh_level, factors=factors)


def run_rig(cfg: RigStudy, runner: Runner | None = None) -> xr.Dataset:
    runner = default_runner(runner)
    tmp = None
    truth = None
    try:
        if cfg.simulate is not None:
            from .simulate import simulate

            tmp = Path(tempfile.mkdtemp(prefix="drivetrain-rig-"))
            truth = simulate(cfg, tmp, runner)
            paths = [tmp / Path(a.file).name for a in cfg.acquisitions]
        else:
            paths = [Path(a.file) for a in cfg.acquisitions]
        from .simulate import FluxModel

        model = FluxModel.build(cfg.gear.pmg_design(), None, (48, 24))
        res = runner.map(_analyse_one, [(cfg, i, p, model) for i, p in enumerate(paths)], "rig acquisitions")
        fem = _fem_overlay(cfg, res[0], runner) if cfg.fem is not None else None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    for r in res:
        for w in dict.fromkeys(r["warnings"]):
            warnings.warn(f"{cfg.acquisitions[r['index']].file}: {w}", stacklevel=2)
    return _dataset(cfg, res, fem, truth)


def _dataset(cfg: RigStudy, res: list[dict], fem: dict | None, truth: dict | None) -> xr.Dataset:
    A, gear = cfg.analysis, cfg.gear
    n = len(res)
    acqs = cfg.acquisitions
    coords = dict(
        step=("step", np.arange(n), {"units": "1"}),
        test=("step", np.array([a.test for a in acqs]), {"units": "1"}),
        order=("step", np.array([a.order for a in acqs]), {"units": "1"}),
        powered=("step", np.array([a.powered for a in acqs]), {"units": "1"}),
        speed_set_rpm=("step", np.array([a.speed_rpm for a in acqs]), {"units": "rpm"}),
        file=("step", np.array([Path(a.file).name for a in acqs]), {"units": "1"}),
        sun_angle=("sun_angle", (np.arange(SUN_BINS) + 0.5) * 360 / SUN_BINS, {"units": "deg"}),
        trace=("trace", np.arange(TRACE_POINTS), {"units": "1"}),
        line=("line", np.arange(A.n_lines), {"units": "1"}),
        ratio_order=("ratio_order", np.arange(int(A.ratio_max_order) + 1), {"units": "1", "long_name": "ring order"}),
    )
    # common frequency grid: the finest resolution; spectra on it by linear interpolation
    f_grid = max((r["f"] for r in res), key=len)
    amp = np.array([np.interp(f_grid, r["f"], r["amp"], left=np.nan, right=np.nan) for r in res])
    # orders: bins of 1/8 order, the largest line in each bin (keeps peak heights)
    o_step = 1 / 8
    o_grid = np.arange(0, A.max_order + o_step / 2, o_step)
    omap = np.zeros((n, o_grid.size))
    for j, r in enumerate(res):
        k = np.minimum(np.round(r["orders"] / o_step).astype(int), o_grid.size - 1)
        np.maximum.at(omap[j], k, r["order_amp"])
    coords.update(frequency=("frequency", f_grid, {"units": "Hz"}), order_axis=("order_axis", o_grid, {"units": "1"}))

    def lines_of(key, width):
        out = np.full((n, width), np.nan)
        for j, r in enumerate(res):
            out[j, :r[key].size] = r[key]
        return out

    def lines(key):
        return lines_of(key, A.n_lines)

    n_win = max(r["speed_window_t"].size for r in res)
    coords["window"] = ("window", np.arange(n_win), {"units": "1"})

    rpm = 60 / TWO_PI
    data = {
        "speed_sun_rpm": (("step",), np.array([r["w_sun"] for r in res]) * rpm, {"units": "rpm"}),
        "speed_ring_rpm": (("step",), np.array([r["w_ring"] for r in res]) * rpm, {"units": "rpm"}),
        "decoding_errors_sun": (("step",), np.array([r["errors"]["sun"] for r in res]), {"units": "1"}),
        "decoding_errors_ring": (("step",), np.array([r["errors"]["ring"] for r in res]), {"units": "1"}),
        "torque_loss": (("step",), np.array([r["loss"] for r in res]), {"units": "N m",
                        "long_name": "mean torque of the powered side's sensor (§8.4)"}),
        "torque_loss_low_side": (("step",), np.array([r["loss_low"] for r in res]), {"units": "N m",
                                 "long_name": "torque loss referred to the ring (low-speed) side: x |tau|"}),
        "torque_other_side": (("step",), np.array([r["other_mean"] for r in res]), {"units": "N m"}),
        "torque_vs_sun_angle": (("step", "sun_angle"), np.array([r["torque_sun"] for r in res]), {"units": "N m"}),
        "torque_spectrum": (("step", "frequency"), amp, {"units": "N m", "long_name": "amplitude, Hann window"}),
        "line_frequency": (("step", "line"), lines("lines_f"), {"units": "Hz"}),
        "line_amplitude": (("step", "line"), lines("lines_a"), {"units": "N m"}),
        "order_spectrum": (("step", "order_axis"), omap, {"units": "N m", "long_name": "order-tracked amplitude "
                           "(orders of the powered rotor)"}),
        "ratio_time": (("step", "trace"), np.array([r["ratio_t"] for r in res]), {"units": "s"}),
        "ratio": (("step", "trace"), np.array([r["ratio"] for r in res]), {"units": "1",
                  "long_name": "tau = omega_sun/omega_ring"}),
        "speed_sun_trace": (("step", "trace"), np.array([r["w_sun_trace"] for r in res]) * rpm, {"units": "rpm"}),
        "speed_ring_trace": (("step", "trace"), np.array([r["w_ring_trace"] for r in res]) * rpm, {"units": "rpm"}),
        "window_time": (("step", "window"), lines_of("speed_window_t", n_win), {"units": "s"}),
        "speed_sun_window": (("step", "window"), lines_of("speed_window_sun", n_win) * rpm, {"units": "rpm",
                             "long_name": "count differences per speed window (within one count)"}),
        "speed_ring_window": (("step", "window"), lines_of("speed_window_ring", n_win) * rpm, {"units": "rpm"}),
        "ratio_mean": (("step",), np.array([r["ratio_mean"] for r in res]), {"units": "1"}),
        "ratio_ripple": (("step",), np.array([r["ripple"] for r in res]), {"units": "%", "long_name": "Eq. 8.2, "
                         "of the ring-synchronous orders up to ratio_max_order (see ratio_band_Hz)"}),
        "ratio_band_Hz": (("step",), np.array([r["ratio_band_Hz"] for r in res]), {"units": "Hz", "long_name":
                          "the counts' low-pass: ratio_max_order ring orders at this step's ring speed"}),
        "ratio_order_amplitude": (("step", "ratio_order"), np.array([r["ratio_orders"] for r in res]),
                                  {"units": "1", "long_name": "ring-synchronous amplitude of tau per ring order"}),
        "ratio_order_in_ripple": (("step", "ratio_order"), np.array([np.isin(np.arange(int(A.ratio_max_order) + 1),
                                                                             r["ratio_orders_kept"]) for r in res]),
                                  {"units": "1", "long_name": "the order stands above the quantisation floor "
                                   "(ratio_noise_factor) and is in the Eq. 8.2 ripple"}),
    }
    coil_names = [c for c in _coil_names(cfg) if any(c in r["coils"] for r in res)]
    if coil_names:
        coords["coil"] = ("coil", np.array(coil_names), {"units": "1"})
        nb = 2 * gear.n_r * A.flux_bins_per_magnet
        coords["ring_angle"] = ("ring_angle", (np.arange(nb) + 0.5) * 360 / nb, {"units": "deg"})

        def coil_arr(key, shape):
            out = np.full((n, len(coil_names)) + shape, np.nan)
            for j, r in enumerate(res):
                for k, c in enumerate(coil_names):
                    if c in r["coils"] and r["coils"][c][key] is not None:
                        out[j, k] = r["coils"][c][key]
            return out

        data.update({
            "flux_max": (("step", "coil"), coil_arr("flux_max", ()), {"units": "Wb"}),
            "induction_max": (("step", "coil"), coil_arr("induction_max", ()), {"units": "T"}),
            "emf_vs_sun_angle": (("step", "coil", "sun_angle"), coil_arr("emf_sun", (SUN_BINS,)), {"units": "V"}),
            "flux_vs_sun_angle": (("step", "coil", "sun_angle"), coil_arr("flux_sun", (SUN_BINS,)), {"units": "Wb"}),
            "model_flux_vs_sun_angle": (("step", "coil", "sun_angle"), coil_arr("model_sun", (SUN_BINS,)),
                                        {"units": "Wb", "long_name": "analytical model at the measured angles"}),
            "flux_vs_ring_angle": (("step", "coil", "ring_angle"), coil_arr("ring_profile", (nb,)), {"units": "Wb",
                                   "long_name": "flux against the ring angle facing the coil"}),
        })
        profiles = [r["coils"][c]["ring_profile"] for r in res for c in coil_names if c in r["coils"]]
        mc = an.magnet_check(profiles, gear.n_r, A.flux_bins_per_magnet, A.magnet_threshold)
        coords["magnet"] = ("magnet", np.arange(1, 2 * gear.n_r + 1), {"units": "1"})
        data.update({
            "magnet_residual_energy": (("magnet",), mc.energy, {"units": "1"}),
            "reversed_magnet": ((), mc.suspect if mc.suspect is not None else 0, {"units": "1",
                                "long_name": "suspect ring magnet (0: none)"}),
            "reversed_magnet_angle": ((), mc.angle_deg, {"units": "deg"}),
            "reversed_magnet_score": ((), mc.score, {"units": "1", "long_name": "robust z-score"}),
            "reversed_magnet_confidence": ((), mc.confidence, {"units": "1"}),
        })
    # ---- line families per powered side
    fam_rows = []
    for side in ("ring", "sun"):
        sel = [j for j, a in enumerate(acqs) if a.powered == side]
        if len(sel) < 2:
            continue
        f_rot = np.array([abs(res[j]["w_ring" if side == "ring" else "w_sun"]) / TWO_PI for j in sel])
        df = float(res[sel[0]]["f"][1] - res[sel[0]]["f"][0])
        orders, const, _ = an.classify_lines(f_rot, [(res[j]["lines_f"], res[j]["lines_a"]) for j in sel],
                                             A.order_tolerance, A.min_speeds, df)
        fam_rows += [(side, fam.kind, fam.value, fam.speeds) for fam in orders + const]
    coords["family"] = ("family", np.arange(len(fam_rows)), {"units": "1"})
    data.update({
        "family_side": (("family",), np.array([r[0] for r in fam_rows], dtype=str), {"units": "1"}),
        "family_kind": (("family",), np.array([r[1] for r in fam_rows], dtype=str), {"units": "1"}),
        "family_value": (("family",), np.array([r[2] for r in fam_rows], float), {"units": "1",
                         "long_name": "order (kind 'order') or frequency in Hz (kind 'constant')"}),
        "family_speeds": (("family",), np.array([r[3] for r in fam_rows], int), {"units": "1"}),
    })
    if fem is not None:
        coords["fem_point"] = ("fem_point", np.arange(fem["theta_s"].size), {"units": "1"})
        data["fem_theta_s"] = (("fem_point",), np.degrees(fem["theta_s"]), {"units": "deg"})
        for kind in COILS:
            data[f"fem_flux_{kind}"] = (("fem_point",), fem["fem"][kind], {"units": "Wb",
                                        "long_name": f"FEM probe flux of coil 1, mesh level {fem['mesh_level']}"})
            if kind in fem["measured"]:
                data[f"fem_measured_flux_{kind}"] = (("fem_point",), fem["measured"][kind], {"units": "Wb"})
            if fem["factors"] is not None:
                f = fem["factors"][kind]
                data[f"fem_flux_3d_{kind}"] = (("fem_point",), f * fem["fem"][kind], {"units": "Wb", "long_name":
                                               "FEM probe flux of coil 1 times the 3D coil-flux factor"})
                data[f"coil_flux_factor_{kind}"] = ((), f, {"units": "1", "long_name":
                                                    "pole-coil flux of the gear / of the infinitely long gear (3D, least squares over the poles)"})
    if truth is not None:
        tr = truth["acquisitions"]
        data.update({
            "truth_torque_loss": (("step",), np.array([x["torque_loss_Nm"] for x in tr]), {"units": "N m"}),
            "truth_ratio_ripple": (("step",), np.array([x["ratio_ripple_percent"] for x in tr]), {"units": "%"}),
            "truth_reversed_magnet": ((), truth["reversed_magnet"] or 0, {"units": "1"}),
            "truth_resonance": ((), tr[0]["resonance_Hz"] or math.nan, {"units": "Hz"}),
        })
        if coil_names:
            data["truth_flux_max"] = (("step", "coil"), np.array([[x["flux_max_Wb"].get(c, math.nan) for c in coil_names]
                                                                  for x in tr]), {"units": "Wb"})
    ds = xr.Dataset(data, coords=coords)
    ds.attrs.update(title=cfg.title, n_s=gear.n_s, n_r=gear.n_r, q=gear.q, ratio=gear.ratio,
                    broken_lines=", ".join(sorted({b for r in res for b in r["broken"]})),
                    simulated=int(truth is not None))
    seed = cfg.simulate.seed if cfg.simulate is not None else None
    return results.stamp(ds, study="rig", inputs=cfg.model_dump(mode="json", by_alias=True), seed=seed)


def _per_step(ds: xr.Dataset, var: str) -> dict:
    out: dict = {}
    for j in range(ds.sizes["step"]):
        test = str(ds.test.values[j])
        key = f"{float(ds.speed_set_rpm.values[j]):g}"
        out.setdefault(test, {})[key] = float(ds[var].values[j])
    return out


#: the unit of each headline number of summary_rig ("" text or a record of mixed entries, whose keys
#: name their units; "1" a pure number)
SUMMARY_UNITS = {"speed_steps_rpm": "rpm", "powered": "", "torque_loss_Nm": "N m", "torque_loss_low_side_Nm": "N m",
                 "ratio_mean": "1", "ratio_ripple_percent": "%", "ratio_ripple_band": "", "orders": "",
                 "constant_frequency_lines_Hz": "Hz", "decoding_errors": "1", "broken_lines": "",
                 "flux_max_Wb": "Wb", "induction_max_T": "T", "reversed_magnet": "", "reversed_magnet_angle_deg": "deg",
                 "reversed_magnet_score": "1", "reversed_magnet_confidence": "1", "fem_flux_max_Wb": "Wb", "fem_flux_3d_max_Wb": "Wb", "truth": ""}


def summary_rig(ds: xr.Dataset) -> dict:
    steps: dict = {}
    for j in range(ds.sizes["step"]):
        steps.setdefault(str(ds.test.values[j]), []).append(float(ds.speed_set_rpm.values[j]))
    fam = {"order": {}, "constant": {}}
    for j in range(ds.sizes["family"]):
        kind, side = str(ds.family_kind.values[j]), str(ds.family_side.values[j])
        fam[kind].setdefault(side, []).append(round(float(ds.family_value.values[j]), 3))
    out = dict(
        speed_steps_rpm=steps,
        powered={t: sorted({str(p) for p, tt in zip(ds.powered.values, ds.test.values) if tt == t}) for t in steps},
        torque_loss_Nm=_per_step(ds, "torque_loss"),
        torque_loss_low_side_Nm=_per_step(ds, "torque_loss_low_side"),
        ratio_mean=_per_step(ds, "ratio_mean"),
        ratio_ripple_percent=_per_step(ds, "ratio_ripple"),
        ratio_ripple_band=dict(ring_orders=[1, int(ds.ratio_order.values[-1])], Hz=_per_step(ds, "ratio_band_Hz"),
                               orders_in_ripple=[int(o) for o in ds.ratio_order.values[ds.ratio_order_in_ripple.any("step").values]]),
        orders=fam["order"],
        constant_frequency_lines_Hz=fam["constant"],
        decoding_errors={"sun": int(ds.decoding_errors_sun.sum()), "ring": int(ds.decoding_errors_ring.sum())},
        broken_lines=[b for b in ds.attrs.get("broken_lines", "").split(", ") if b],
    )
    if "coil" in ds.coords:
        coils = [str(c) for c in ds.coil.values]
        out["flux_max_Wb"] = {c: float(np.nanmax(ds.flux_max.values[:, k])) for k, c in enumerate(coils)}
        out["induction_max_T"] = {c: float(np.nanmax(ds.induction_max.values[:, k])) for k, c in enumerate(coils)}
        m = int(ds.reversed_magnet)
        out["reversed_magnet"] = m or None
        out["reversed_magnet_angle_deg"] = float(ds.reversed_magnet_angle) if m else None
        out["reversed_magnet_score"] = float(ds.reversed_magnet_score)
        out["reversed_magnet_confidence"] = float(ds.reversed_magnet_confidence)
    if "fem_point" in ds.coords:
        out["fem_flux_max_Wb"] = {f"pole1_{k}": float(np.max(np.abs(ds[f"fem_flux_{k}"].values))) for k in COILS}
        if "fem_flux_3d_radial" in ds:
            out["fem_flux_3d_max_Wb"] = {f"pole1_{k}": float(np.max(np.abs(ds[f"fem_flux_3d_{k}"].values))) for k in COILS}
    if "truth_torque_loss" in ds:
        out["truth"] = dict(torque_loss_Nm=_per_step(ds, "truth_torque_loss"),
                            ratio_ripple_percent=_per_step(ds, "truth_ratio_ripple"),
                            reversed_magnet=int(ds.truth_reversed_magnet) or None,
                            resonance_Hz=float(ds.truth_resonance))
    return out
