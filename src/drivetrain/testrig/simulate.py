"""Rig simulator: acquisitions in the data contract (README "Rig data") from the gearbox model, for
tests and the demo (thesis ch. 8 test campaign, gear 1, carrier held).

Per acquisition (one speed step of one test):

- kinematics: the powered rotor at its set point with a once-per-revolution speed ripple; the other
  rotor through the magnetic coupling, theta_s = -tau0 [theta_r + (m/k) sin(k theta_r)] + delta,
  i.e. a planted ratio tau = omega_s/omega_r = -tau0 (1 + m cos(k theta_r)) whose Eq. 8.2 ripple is
  m/(1 + m); delta is the load angle at which the analytical model's coupling torque carries the
  driven rotor's bearing loss (:mod:`drivetrain.magnetics.analytic`);
- encoders: finite resolution (counts = floor(theta/(2 pi/4 n_div))), as wrapping hardware counters
  or as sampled A/B/Z lines with complements, a broken wire as an option;
- torque: the powered side's sensor reads the bearing losses of both shafts referred to it
  (Coulomb + viscous, scaled by a warming factor per test: the bearings' oil thins, §8.4), ripple
  at orders of the powered rotor, a torsional resonance excited by broadband noise (white noise
  through a resonator of the given frequency and damping) and sensor noise; the other sensor reads
  noise only (no load there, §8.4);
- coils: the pole-coil fluxes of the analytical model on a (sun, ring) angle grid (a reversed ring
  magnet as an option), interpolated along the trajectory; V = -N dPhi/dt (Eq. 7.24) from the exact
  derivative of the interpolant, plus an amplifier offset and noise.

``simulate(cfg, out_dir)`` writes the files and returns the truth (what the analysis must recover).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.rig import write_acquisition
from .config import RigStudy

TWO_PI = 2 * math.pi


_FLUX_MODELS: dict = {}


@dataclass
class FluxModel:
    """Pole-0 coil fluxes Phi(theta_s, theta_r) (Wb per turn; carrier held at 0, model frame: pole 0
    on theta = 0, magnet 1 of each rotor starting at its angle 0) as periodic bicubic splines over one
    sun pole-pair pitch x one ring revolution. Pole p's flux is pole 0's with both rotors turned back by
    2 pi p/q (turning the whole gear)."""
    n_s: int
    splines: dict

    @classmethod
    def build(cls, design, reversed_magnet: int | None, grid: tuple[int, int]) -> "FluxModel":
        """The splines of one design (kept for the process: the analysis and the simulator of one run,
        and the tests, ask for the same one)."""
        key = (repr(design), reversed_magnet, tuple(grid))
        if key not in _FLUX_MODELS:
            _FLUX_MODELS[key] = cls._build(design, reversed_magnet, grid)
        return _FLUX_MODELS[key]

    @classmethod
    def _build(cls, design, reversed_magnet: int | None, grid: tuple[int, int]) -> "FluxModel":
        from scipy.interpolate import RectBivariateSpline

        from ..magnetics.analytic import SubdomainModel

        m = SubdomainModel(design, reversed_ring_magnets=(reversed_magnet,) if reversed_magnet else ())
        ps = TWO_PI / design.n_s
        ns, nr = grid[0], grid[1] * 2 * design.n_r
        ts = np.arange(ns) * ps / ns
        tr = np.arange(nr) * TWO_PI / nr
        rad = np.empty((ns, nr))
        tan = np.empty((ns, nr))
        for i in range(ns):        # one batched solve per sun angle (all ring angles as columns)
            rad[i], tan[i] = m.pole_flux(ts[i], 0.0, tr)
        pad = 4
        xs = np.arange(-pad, ns + pad) * ps / ns
        xr = np.arange(-pad, nr + pad) * TWO_PI / nr
        splines = {}
        for kind, F in (("radial", rad), ("tangential", tan)):
            Fp = np.pad(F, pad, mode="wrap")
            splines[kind] = RectBivariateSpline(xs, xr, Fp, kx=3, ky=3, s=0)
        return cls(design.n_s, splines)

    def flux(self, kind: str, theta_s, theta_r, dtheta_s=None, dtheta_r=None):
        """Phi (Wb per turn) and, given the rotor speeds, dPhi/dt (Wb/s)."""
        s = np.mod(theta_s, TWO_PI / self.n_s)
        r = np.mod(theta_r, TWO_PI)
        sp = self.splines[kind]
        phi = sp(s, r, grid=False)
        if dtheta_s is None:
            return phi
        return phi, sp(s, r, dx=1, grid=False) * dtheta_s + sp(s, r, dy=1, grid=False) * dtheta_r


def load_angle(design, target: float, on: str) -> float:
    """Sun angle offset delta (rad, model frame, theta_r = 0) at which the analytical coupling torque on
    ``on`` ('sun' or 'ring') equals ``target`` (N m), on the stable branch nearest the no-load one."""
    from ..magnetics.analytic import SubdomainModel

    m = SubdomainModel(design)
    n = 64
    th = np.arange(n) * (TWO_PI / design.n_s) / n
    T = m.torques(th, 0.0, 0.0, carrier=False)[on]
    c1 = np.sum(T * np.exp(-1j * design.n_s * th)) * 2 / n         # T ~ |c1| cos(n_s th + arg c1)
    amp, ph = abs(c1), np.angle(c1)
    if abs(target) >= amp:
        raise InputError("simulate", f"the bearing loss {target:.3g} N m exceeds the coupling's pull-out torque {amp:.3g} N m")
    # |c1| cos(x + ph) = target with x = n_s th; the driven rotor is stable where dT_on/dtheta_on < 0:
    # for the sun dT/dth = -n_s |c1| sin(x + ph) < 0 -> sin > 0; for the ring (driven by the sun's
    # position) the torque on the ring falls as the sun lags, dT/dth > 0 -> sin < 0
    base = math.acos(target / amp)
    x = base if on == "sun" else -base
    return float(np.mod((x - ph) / design.n_s, TWO_PI / design.n_s))


def _resonance(rng, n: int, fs: float, f0: float, zeta: float, rms: float) -> np.ndarray:
    """White noise through a second-order resonator (peak at f0, half-power bandwidth 2 zeta f0),
    scaled to ``rms``; the first 10 time constants are discarded so the process is stationary."""
    from scipy.signal import iirpeak, lfilter

    if f0 >= 0.5 * fs:
        raise InputError("simulate.resonance.frequency_Hz", f"must be below half the sample rate ({0.5 * fs:g} Hz)")
    b, a = iirpeak(f0, 1 / (2 * zeta), fs=fs)
    lead = int(10 / (zeta * TWO_PI * f0) * fs) + 1
    y = lfilter(b, a, rng.standard_normal(n + lead))[lead:]
    return y * (rms / (np.std(y) or 1.0))


def _quadrature(counts: np.ndarray, n_div: int) -> dict[str, np.ndarray]:
    p = np.mod(counts, 4)
    A = ((p == 1) | (p == 2)).astype(np.uint8)
    B = ((p == 2) | (p == 3)).astype(np.uint8)
    Z = (np.mod(counts, 4 * n_div) == 0).astype(np.uint8)
    return {"A": A, "B": B, "Z": Z}


def simulate_acquisition(cfg: RigStudy, index: int, flux: FluxModel | None = None, rng=None,
                         test_index: int = 0, sources: bool = False) -> tuple[dict, dict]:
    """One acquisition: ({group: (dt, {channel: (values, unit)})}, truth). ``sources``: the truth also
    holds the coil fluxes (Wb, ``flux_source``) and the rotor angles in the encoder frames
    (``theta_sun``, ``theta_ring``, rad) at the sample times."""
    sim, gear, acq = cfg.simulate, cfg.gear, cfg.acquisitions[index]
    d = gear.pmg_design()
    rng = np.random.default_rng([sim.seed, index]) if rng is None else rng
    tau0 = -gear.ratio                               # 2.6: |omega_s/omega_r|
    fs = sim.sample_rate_Hz
    n = int(round(sim.duration_s * fs))
    t = np.arange(n) / fs
    w_set = acq.speed_rpm * TWO_PI / 60
    # ---- kinematics (encoder frames); u = ring angle
    s_amp = sim.speed_ripple_percent / 100
    phase = rng.uniform(0, TWO_PI, 8)

    def powered_angle(tt):
        th = w_set * tt - s_amp * np.cos(w_set * tt + phase[0]) + s_amp * math.cos(phase[0])
        dth = w_set * (1 + s_amp * np.sin(w_set * tt + phase[0]))
        return th, dth

    mod = sim.ratio_modulation
    m = 0.0 if mod is None else (mod.ripple_percent / 100) / (1 - mod.ripple_percent / 100)
    k = 1.0 if mod is None else mod.order
    warm = sim.warming[min(test_index, len(sim.warming) - 1)]
    th0_r = rng.uniform(-math.pi, math.pi)

    def bearing(c, w):
        return warm * (c.T0_Nm + c.c_Nms * abs(w))

    # the powered rotor turns forwards, the other one backwards (tau < 0)
    w_r_nom, w_s_nom = (w_set, -tau0 * w_set) if acq.powered == "ring" else (-w_set / tau0, w_set)
    T_bs, T_br = bearing(sim.sun_bearings, w_s_nom), bearing(sim.ring_bearings, w_r_nom)
    if acq.powered == "ring":        # the coupling drives the sun against its bearings
        delta = load_angle(d, T_bs * math.copysign(1, w_s_nom), "sun")
        loss = T_br + tau0 * T_bs
    else:
        delta = load_angle(d, T_br * math.copysign(1, w_r_nom), "ring")
        loss = T_bs + T_br / tau0

    def rotor_angles(tt):
        th, dth = powered_angle(tt)
        if acq.powered == "ring":       # the motor holds the ring; the sun follows with the modulation
            u, du = th0_r + th, dth
            ths = -tau0 * (u + (m / k) * np.sin(k * u)) + delta
            dths = -tau0 * (1 + m * np.cos(k * u)) * du
            return ths, dths, u, du
        # the motor holds the sun: the ring angle u solves theta_s = -tau0 (u + (m/k) sin(k u)) + delta
        ths = -tau0 * th0_r + delta + th
        target = -(ths - delta) / tau0
        u = target.copy()
        for _ in range(30):            # Newton; the map is monotonic (m < 1), converges in a few steps
            step = (u + (m / k) * np.sin(k * u) - target) / (1 + m * np.cos(k * u))
            u -= step
            if np.max(np.abs(step)) < 1e-13:
                break
        return ths, dth, u, dth / (-tau0 * (1 + m * np.cos(k * u)))

    ths, dths, thr, dthr = rotor_angles(t)
    theta_coil = math.radians(gear.coil_angle_deg)
    sun_off = math.radians(gear.sun_magnet_deg)
    # encoder angles: model frame + coil angle (+ the sun's magnet offset)
    enc_angle = {"sun": ths + theta_coil + sun_off, "ring": thr + theta_coil}
    groups: dict = {}
    truth = dict(file=Path(acq.file).name, test=acq.test, powered=acq.powered, speed_rpm=acq.speed_rpm,
                 torque_loss_Nm=loss, ratio=-tau0,
                 ratio_ripple_percent=100 * m / (1 + m), ratio_order=k,
                 reversed_magnet=sim.reversed_magnet, load_angle_rad=delta)
    # ---- encoders
    enc = {}
    if sim.encoder_output == "counts":
        for shaft, e in (("in", cfg.encoders.in_), ("out", cfg.encoders.out)):
            c = np.floor(enc_angle[e.rotor] / (TWO_PI / (4 * e.n_div))).astype(np.int64)
            dtype = np.uint32 if e.counter_bits == 32 else np.uint64 if e.counter_bits > 32 else np.uint16
            enc[f"{shaft}_count"] = ((c % (1 << e.counter_bits)).astype(dtype), "counts")
        groups["Encoders"] = (1 / fs, enc)
    else:
        fq = sim.quadrature_rate_Hz
        tq = np.arange(int(round(sim.duration_s * fq))) / fq
        a_s, _, a_r, _ = rotor_angles(tq)
        ang = {"sun": a_s + theta_coil + sun_off, "ring": a_r + theta_coil}
        for shaft, e in (("in", cfg.encoders.in_), ("out", cfg.encoders.out)):
            edges_per_s = abs(w_s_nom if e.rotor == "sun" else w_r_nom) / TWO_PI * 4 * e.n_div
            if edges_per_s > 0.5 * fq:
                raise InputError("simulate.quadrature_rate_Hz", f"{shaft} encoder gives {edges_per_s:.3g} edges/s at "
                                 f"{acq.speed_rpm} rpm: sample the lines at more than {2 * edges_per_s:.3g} Hz")
            c = np.floor(ang[e.rotor] / (TWO_PI / (4 * e.n_div))).astype(np.int64)
            for line, v in _quadrature(c, e.n_div).items():
                enc[f"{shaft}_{line}"] = (v, "")
                if sim.complements:
                    enc[f"{shaft}_{line}_n"] = ((1 - v).astype(np.uint8), "")
        if sim.broken_line:
            if sim.broken_line not in enc:
                raise InputError("simulate.broken_line", f"{sim.broken_line} is not written (complements = false?)")
            enc[sim.broken_line] = (np.zeros_like(enc[sim.broken_line][0]), "")
        groups["Encoders"] = (1 / fq, enc)
    # ---- torque
    th_p = thr if acq.powered == "ring" else ths
    ripple = np.zeros(n)
    for order, amp in sim.ripple:
        ripple += amp * np.cos(order * (th_p - th_p[0]) + rng.uniform(0, TWO_PI))
    reson = np.zeros(n) if sim.resonance is None else _resonance(rng, n, fs, sim.resonance.frequency_Hz,
                                                                 sim.resonance.zeta, sim.resonance.rms_Nm)
    powered_shaft, _ = cfg.encoders.of(acq.powered)
    other_shaft = "out" if powered_shaft == "in" else "in"
    groups["Torque"] = (1 / fs, {
        f"{powered_shaft}_torque": (loss + ripple + reson + sim.torque_noise_Nm * rng.standard_normal(n), "N m"),
        f"{other_shaft}_torque": (sim.torque_noise_Nm * rng.standard_normal(n), "N m"),
    })
    truth["resonance_Hz"] = None if sim.resonance is None else sim.resonance.frequency_Hz
    truth["ripple_orders"] = [o for o, _ in sim.ripple]
    # ---- coils
    if flux is None:
        flux = FluxModel.build(d, sim.reversed_magnet, sim.flux_grid)
    coils = {}
    truth["flux_max_Wb"] = {}
    for kk in range(1, len(gear.coil_poles) + 1):
        alpha = (gear.coil_poles[kk - 1] - 1) * TWO_PI / gear.q
        for kind in ("radial", "tangential"):
            phi, dphi = flux.flux(kind, ths - alpha, thr - alpha, dths, dthr)
            V = -gear.coil_turns * dphi + sim.coil_offset_V + sim.coil_noise_V * rng.standard_normal(n)
            coils[f"pole{kk}_{kind}"] = (V, "V")
            truth["flux_max_Wb"][f"pole{kk}_{kind}"] = float(np.max(np.abs(phi)))
            if sources:
                truth.setdefault("flux_source", {})[f"pole{kk}_{kind}"] = phi
    if sources:
        truth.update(theta_sun=enc_angle["sun"], theta_ring=enc_angle["ring"], t=t)
    groups["Coils"] = (1 / fs, coils)
    return groups, truth


def _write_one(task) -> dict:
    cfg, i, flux, test_index, path = task
    groups, truth = simulate_acquisition(cfg, i, flux, test_index=test_index)
    write_acquisition(path, groups)
    return truth


def simulate(cfg: RigStudy, out_dir: str | Path, runner=None) -> dict:
    """Write every acquisition of ``cfg`` (file names from [[acquisitions]]) into ``out_dir`` (in
    parallel on the runner) and ``truth.json`` beside them; returns the truth."""
    from ..results import atomic_write
    from ..runner import default_runner

    if cfg.simulate is None:
        raise InputError("simulate", "the config has no [simulate] table")
    runner = default_runner(runner)
    out_dir = Path(out_dir)
    flux = FluxModel.build(cfg.gear.pmg_design(), cfg.simulate.reversed_magnet, cfg.simulate.flux_grid)
    tests = list(dict.fromkeys(a.test for a in cfg.acquisitions))
    tasks = [(cfg, i, flux, tests.index(a.test), out_dir / Path(a.file).name) for i, a in enumerate(cfg.acquisitions)]
    truths = runner.map(_write_one, tasks, "simulating acquisitions")
    truth = dict(seed=cfg.simulate.seed, acquisitions=truths, reversed_magnet=cfg.simulate.reversed_magnet)
    atomic_write(out_dir / "truth.json", lambda tmp: tmp.write_text(json.dumps(truth, indent=1)))
    return truth


def simulate_to_folder(config_path: str | Path, out: str | Path, runner=None) -> Path:
    """``drivetrain rig-simulate``: validate a rig config with a [simulate] table, write its
    acquisitions into ``out/data``, ``out/data/truth.json``, and ``out/rig.toml``: the same config
    without [simulate], reading those files (paths relative to it)."""
    from ..config import dumps_toml, read_toml, validate
    from ..results import atomic_write

    data = read_toml(config_path)
    if data.get("study", "rig") != "rig":
        raise InputError("study", f"rig-simulate needs a rig config, the file says {data.get('study')!r}")
    data.setdefault("study", "rig")
    cfg = validate(RigStudy, data, base_dir=Path(config_path).resolve().parent)
    if cfg.simulate is None:
        raise InputError("simulate", "the config has no [simulate] table: nothing to simulate")
    from ..results import check_out_dir, recover_out_dir, staged

    out = check_out_dir(out)                # as every study: checked first, written whole or not at all
    recover_out_dir(out)
    with staged(out, "acquisitions") as stage:
        simulate(cfg, stage / "data", runner)
        analysed = cfg.model_dump(mode="json", by_alias=True, exclude={"simulate"}, exclude_none=True)
        analysed["acquisitions"] = [dict(a, file=f"data/{Path(a['file']).name}") for a in analysed["acquisitions"]]
        if cfg.fem is not None and cfg.fem.pmg:
            analysed["fem"]["pmg"] = str(Path(cfg.fem.pmg).resolve())
        atomic_write(stage / "rig.toml", lambda tmp: tmp.write_text(dumps_toml(analysed)))
    return out / "rig.toml"
