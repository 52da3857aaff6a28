"""Block-oriented driveline with one or two PMGs: motor/engine -> sun shaft, ring shaft -> vehicle
(thesis Fig. 5.26 and 7.18), integrated with scipy ``solve_ivp`` phase by phase.

States: sun-shaft angle and speed (input), ring-shaft angle and speed (output), the PID integral and
filtered error, and three energy accumulators (input work, dissipated work, work done by the moving
carrier on the coupling field), so that every run carries its own energy balance. The carrier does
not rotate (§7.1.5: it only translates axially); its reaction torque is reported.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

from ..errors import InputError, SolverError
from ..mechanics.blocks import BearingLoss, PMGCoupling, VehicleLoad
from .control import PID, ShiftSchedule

N_STATES = 9
(TH_IN, TH_OUT, W_IN, W_OUT, PID_I, PID_EF, E_IN, E_LOSS, E_MOD) = range(N_STATES)


@dataclass
class Driveline:
    """The plant: inertias (kg m^2), torque source, losses, couplings, and the control logic."""

    J_in: float
    J_out: float
    source: Callable            # T(omega_in, tvo), N m (ElectricMotor or EngineMap)
    bearing_in: BearingLoss
    load: VehicleLoad
    gears: list[PMGCoupling]
    driver_tvo: Callable        # t -> TVO in [0, 1]
    schedule: ShiftSchedule | None = None
    pid: PID | None = None
    wheel_radius: float = 0.3   # m, for vehicle speed and jerk

    def __post_init__(self):
        if self.J_in <= 0 or self.J_out <= 0:
            raise InputError("driveline.inertia", "inertias must be > 0 kg m^2")
        if self.schedule is not None and len(self.gears) != 2:
            raise InputError("gears", "a gearshift needs exactly two gears (PMGs)")
        if not self.gears:
            raise InputError("gears", "at least one PMG is required")

    # -------------------------------------------------------------- algebraic part
    def coefficients(self, t: float) -> tuple[float, ...]:
        if self.schedule is None:
            return (1.0,) * len(self.gears)
        return self.schedule.coefficients(t)

    def sync_speed(self, w_out: float, gear: int) -> float:
        """Input speed synchronous with the output on ``gear`` (Eq. 4.6, carrier fixed)."""
        g = self.gears[gear]
        return -(g.n_r / g.n_s) * w_out

    def signals(self, t: float, y: np.ndarray) -> dict[str, float]:
        th_in, th_out, w_in, w_out, I, ef = y[:6].tolist()
        t = float(t)
        c = self.coefficients(t)
        d = float(self.driver_tvo(t))
        tvo, u, e = d, 0.0, 0.0
        if self.schedule is not None:
            wd, wc = self.schedule.throttle_weights(t)
            ctrl = 0.0
            if self.pid is not None:
                e = self.sync_speed(w_out, 1) - w_in
                u, _, _ = self.pid.output(e, I, ef)
                avail = float(getattr(self.source, "available", lambda w: 1.0)(w_in))
                ctrl = min(max(u / avail, 0.0), 1.0) if avail > 0 else 0.0
            tvo = wd * d + wc * ctrl
        T_src = float(self.source(w_in, tvo))
        T_b = float(self.bearing_in(w_in))
        T_load = float(self.load(w_out))
        T_s = T_c = T_r = P_d = 0.0
        T_ring_gear = []
        for g, ci in zip(self.gears, c):
            if ci <= 0.0:
                T_ring_gear.append(0.0)
                continue
            s, cc, r, pd = g.torques(th_in, 0.0, th_out, w_in, 0.0, w_out, ci)
            T_s, T_c, T_r, P_d = T_s + float(s), T_c + float(cc), T_r + float(r), P_d + float(pd)
            T_ring_gear.append(float(r))
        return dict(tvo=tvo, tvo_driver=d, u=u, error=e, T_source=T_src, T_bearing=T_b, T_load=T_load,
                    T_mag_sun=T_s, T_mag_carrier=T_c, T_mag_ring=T_r, P_damping=P_d,
                    c1=c[0], c2=c[1] if len(c) > 1 else 0.0,
                    alpha_in=(T_src + T_b + T_s) / self.J_in, alpha_out=(T_load + T_r) / self.J_out)

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        sg = self.signals(t, y)
        w_in, w_out = y[W_IN], y[W_OUT]
        dy = np.zeros(N_STATES)
        dy[TH_IN], dy[TH_OUT] = w_in, w_out
        dy[W_IN], dy[W_OUT] = sg["alpha_in"], sg["alpha_out"]
        if self.pid is not None and self.schedule is not None:
            ph = self.schedule.phase(t)
            dI, def_ = self.pid.state_derivatives(sg["error"], y[PID_I], y[PID_EF])
            dy[PID_I] = dI if ph in ("control", "engaging") else 0.0
            dy[PID_EF] = def_
        dy[E_IN] = sg["T_source"] * w_in
        dy[E_LOSS] = -sg["T_bearing"] * w_in - sg["T_load"] * w_out + sg["P_damping"]
        dy[E_MOD] = self._modulation_power(t, y)
        return dy

    def _modulation_power(self, t: float, y: np.ndarray) -> float:
        """dU/dt at fixed angles: -c_i' E_i cos(psi_i), the work of the axially moving carrier."""
        if self.schedule is None:
            return 0.0
        h = 1e-6
        ca, cb = self.schedule.coefficients(t - h), self.schedule.coefficients(t + h)
        p = 0.0
        for g, a, b in zip(self.gears, ca, cb):
            if a != b:
                p += -(b - a) / (2 * h) * g.energy * math.cos(g.psi(y[TH_IN], 0.0, y[TH_OUT]))
        return p

    def energy(self, t: float, y: np.ndarray) -> tuple[float, float]:
        """Kinetic energy and coupling (potential) energy (J)."""
        ke = 0.5 * self.J_in * y[W_IN] ** 2 + 0.5 * self.J_out * y[W_OUT] ** 2
        c = self.coefficients(t)
        pe = sum(float(g.potential(y[TH_IN], 0.0, y[TH_OUT], ci)) for g, ci in zip(self.gears, c)
                 if g.map is None)
        return ke, pe

    # -------------------------------------------------------------- initial state
    def initial_state(self, w_in0: float) -> np.ndarray:
        """Sun speed w_in0 on gear 1 with the ring synchronous and the load angle that carries the
        quasi-static torque, so the run starts without an artificial transient."""
        y = np.zeros(N_STATES)
        g = self.gears[0]
        w_out = -(g.n_s / g.n_r) * w_in0
        d = float(self.driver_tvo(0.0))
        T_in = float(self.source(w_in0, d)) + float(self.bearing_in(w_in0))
        T_load = float(self.load(w_out))
        # rigid quasi-static motion: J_in a = T_in - T_c, J_out (-(n_s/n_r) a) = T_load - (n_r/n_s) T_c
        rho = g.n_s / g.n_r
        alpha_in = (T_in - rho * T_load) / (self.J_in + self.J_out * rho ** 2)
        T_sun_coupling = T_in - self.J_in * alpha_in
        psi = g.equilibrium_angle(float(np.clip(T_sun_coupling, -0.999 * g.T_max, 0.999 * g.T_max)))
        y[TH_OUT] = (psi - g.phi) / g.n_r           # th_in = 0
        y[W_IN], y[W_OUT] = w_in0, w_out
        return y


@dataclass
class Run:
    t: np.ndarray
    y: np.ndarray                       # (N_STATES, T)
    signals: dict[str, np.ndarray]
    model: Driveline
    nfev: int = 0
    breaks: list[float] = field(default_factory=list)
    stride: int = 1                     # every stride-th sample is an output sample (dt_out)


#: metrics (jerk, speed oscillation, pole slips) are taken from states sampled at most this far apart
#: (s), whatever the output step: a coarse dt_out thins the stored output, never the metrics
METRIC_DT = 2e-3
#: the explicit integrator is refused when it would need more right-hand sides than this (each one a
#: Python evaluation of the driveline: bench/bench_mgbox.py prints their count and the wall time)
MAX_EXPLICIT_EVALS = 2e6


def coupling_mode_rad_s(g: PMGCoupling, J_in: float, J_out: float) -> float:
    """Angular frequency (rad/s) of the small-oscillation coupling mode of one PMG between the input
    and output inertias (kg m^2): with U = -(T_max/n_s) cos(psi), psi = n_s th_s + n_r th_r,
    psi'' = -(T_max/n_s)(n_s^2/J_in + n_r^2/J_out) sin(psi), so w^2 = (T_max/n_s)(n_s^2/J_in + n_r^2/J_out)."""
    return math.sqrt(g.T_max / g.n_s * (g.n_s ** 2 / J_in + g.n_r ** 2 / J_out))


def explicit_evals_estimate(w_max: float, t_end: float) -> float:
    """Lower bound of the right-hand sides RK45 needs for t_end seconds of a mode at w_max rad/s: its
    stability region reaches |h w| ~ 3 on the imaginary axis, six evaluations a step."""
    return 6.0 * t_end * w_max / 3.0


def simulate(model: Driveline, t_end: float, w_in0: float, *, dt_out: float = 2e-3, rtol: float = 1e-6,
             atol: float = 1e-8, max_step: float = 1e-2, method: str = "RK45", max_fev: int = 20_000_000,
             max_wall_s: float = 120.0, max_speed: float = 5000.0) -> Run:
    """Integrate from 0 to t_end, restarting at every phase boundary of the schedule (kinks in the
    inputs are never stepped over), and sample the states and signals every ``dt_out`` s, or a whole
    fraction of it no coarser than :data:`METRIC_DT` (``Run.stride``: every stride-th sample is an
    output sample).

    Budgets: at most ``max_fev`` right-hand-side evaluations and ``max_wall_s`` seconds, and shaft
    speeds below ``max_speed`` rad/s (a coupling that slips poles under a torque it cannot carry lets
    its shaft run away, and the integrator follows the ever faster slip); past any of them a
    :class:`SolverError` names where the integration was."""
    import time

    wall0 = time.perf_counter()
    calls = [0]

    def rhs(t, y):
        calls[0] += 1
        if calls[0] % 500 == 0:
            if calls[0] > max_fev:
                raise SolverError("simulation", f"more than {max_fev} evaluations by t = {t:.4f} s: the model is too "
                                  "stiff for the explicit integrator (a very large T_max or gain?)")
            if time.perf_counter() - wall0 > max_wall_s:
                raise SolverError("simulation.max_wall_s", f"over the {max_wall_s:g} s budget at t = {t:.4f} s of "
                                  f"{t_end:g} s (raise it for a long run)")
            w = max(abs(y[W_IN]), abs(y[W_OUT]))
            if w > max_speed:
                raise SolverError("simulation.max_speed_rad_s", f"a shaft reached {w:.0f} rad/s at t = {t:.4f} s: "
                                  "the PMG slips poles under a torque it cannot carry (motor torque above T_max?)")
        return model.rhs(t, y)

    if not (t_end > 0):
        raise InputError("simulation.t_end", f"must be > 0 s, got {t_end}")
    breaks = [0.0, t_end]
    if model.schedule is not None:
        T = model.schedule.times
        if T["done"] >= t_end:
            raise InputError("simulation.t_end", f"the gearshift ends at {T['done']:.3f} s, after t_end = {t_end} s")
        breaks += [v for v in T.values() if 0 < v < t_end]
    breaks = sorted(set(breaks))
    y = model.initial_state(w_in0)
    ts, ys, nfev = [], [], 0
    stride = max(1, math.ceil(dt_out / METRIC_DT - 1e-9))
    for a, b in zip(breaks[:-1], breaks[1:]):
        n = max(2, int(round((b - a) / dt_out)) + 1)
        te = np.linspace(a, b, (n - 1) * stride + 1)
        sol = solve_ivp(rhs, (a, b), y, method=method, t_eval=te, rtol=rtol, atol=atol, max_step=max_step)
        if not sol.success:
            raise SolverError("simulation", f"integration failed at t = {sol.t[-1]:.4f} s: {sol.message}")
        nfev += sol.nfev
        ts.append(sol.t[:-1]), ys.append(sol.y[:, :-1])
        y = sol.y[:, -1]
    ts.append(np.array([breaks[-1]])), ys.append(y[:, None])
    t = np.concatenate(ts)
    Y = np.concatenate(ys, axis=1)
    sig = [model.signals(ti, Y[:, i]) for i, ti in enumerate(t)]
    signals = {k: np.array([s[k] for s in sig]) for k in sig[0]}
    ke_pe = np.array([model.energy(ti, Y[:, i]) for i, ti in enumerate(t)])
    signals["kinetic_energy"], signals["coupling_energy"] = ke_pe[:, 0], ke_pe[:, 1]
    for i, g in enumerate(model.gears, 1):
        signals[f"psi{i}"] = g.psi(Y[TH_IN], 0.0, Y[TH_OUT])
    return Run(t, Y, signals, model, nfev, breaks, stride)


# ------------------------------------------------------------------ metrics
def energy_balance_error(run: Run) -> float:
    """|dKE + dU - (W_in - W_loss + W_carrier)| as a percentage of the largest energy involved."""
    s, Y = run.signals, run.y
    lhs = (s["kinetic_energy"] + s["coupling_energy"]) - (s["kinetic_energy"][0] + s["coupling_energy"][0])
    rhs = Y[E_IN] - Y[E_LOSS] + Y[E_MOD]
    scale = max(np.max(np.abs(Y[E_IN])), np.max(np.abs(lhs)), np.max(np.abs(Y[E_LOSS])), 1e-12)
    return float(np.max(np.abs(lhs - rhs)) / scale * 100.0)


# units of the shift metrics, declared (never read from the names)
SHIFT_METRIC_UNITS = {"shift_duration_s": "s", "speed_error_at_engagement_rad_s": "rad/s",
                      "speed_oscillation_pp_rad_s": "rad/s", "peak_jerk": "m/s^3", "pole_slip": "1",
                      "pole_slips": "1", "steady_speed_gear1_rad_s": "rad/s", "steady_speed_gear2_rad_s": "rad/s"}


def shift_metrics(run: Run, settle: float = 1.0) -> dict[str, float | bool]:
    """Shift duration, speed error at engagement, peak-to-peak speed oscillation after engagement,
    peak vehicle jerk, pole slip, steady speeds (motor side) before and after the shift."""
    m = run.model
    t, Y, s = run.t, run.y, run.signals
    T = m.schedule.times
    sync2 = m.sync_speed(1.0, 1) * Y[W_OUT]
    err = Y[W_IN] - sync2
    i_eng = int(np.searchsorted(t, T["engage"]))
    win = (t >= T["engage"]) & (t <= T["done"] + settle)
    after = t >= T["done"]
    psi2 = s["psi2"]
    eng = (t >= T["engage"]) & (t <= T["done"])
    slips_engaging = np.ptp(psi2[eng]) / (2 * np.pi) if eng.any() else 0.0
    slips_after = np.ptp(psi2[after]) / (2 * np.pi) if after.any() else 0.0
    jerk = m.wheel_radius * np.gradient(s["alpha_out"], t)
    shift = (t >= T["disengage"]) & (t <= T["done"] + settle)
    return dict(
        shift_duration_s=float(T["done"] - T["disengage"]),
        speed_error_at_engagement_rad_s=float(err[i_eng]),
        speed_oscillation_pp_rad_s=float(np.ptp(err[win])),
        peak_jerk=float(np.max(np.abs(jerk[shift]))),
        pole_slip=bool(slips_engaging > 1.0 or slips_after > 0.5),
        pole_slips=int(np.floor(max(slips_engaging, 2 * slips_after))),
        steady_speed_gear1_rad_s=float(np.interp(T["disengage"], t, Y[W_IN])),
        steady_speed_gear2_rad_s=float(Y[W_IN][-1]),
    )
