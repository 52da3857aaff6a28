"""Block-oriented driveline with one or two PMGs: motor/engine -> sun shaft, ring shaft -> vehicle
(thesis Fig. 5.26 and 7.18), built as a network of components (:mod:`drivetrain.dct.network`) and
integrated by the compiled BDF of the DCT: the same engine, laws and energy account.

Bodies: the sun (input) shaft and the ring (output) shaft; first-order states: the PID integral and
filtered error; accumulators: the input work, the bearing, road and coupling-damping losses, and the
work the moving carrier does on the coupling field. The carrier does not rotate (§7.1.5: it only
translates axially); its reaction torque is reported.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..dct.network import Network, outputs_over_time
from ..dct.network import simulate as integrate
from ..errors import InputError, SolverError
from ..mechanics.blocks import BearingLoss, ElectricMotor, EngineMap, PMGCoupling, VehicleLoad
from .control import PID, SHAPES, ShiftSchedule

#: rows of the state: sun and ring angle and speed, PID integral and filtered error
(TH_IN, TH_OUT, W_IN, W_OUT, PID_I, PID_EF) = range(6)
LOSSES = ("bearing_loss", "road_loss", "damper_loss")
#: the energy accounts: the drive's work, the losses, the carrier's work on the coupling field
ACCS = ("engine_work", *LOSSES, "field_work")
NO_TIME = 1e30          # a schedule phase that never comes


@dataclass
class Driveline:
    """The plant: inertias (kg m^2), torque source, losses, couplings, and the control logic."""

    J_in: float
    J_out: float
    source: ElectricMotor | EngineMap      # T(omega_in, tvo), N m
    bearing_in: BearingLoss
    load: VehicleLoad
    gears: list[PMGCoupling]
    driver_tvo: tuple[np.ndarray, np.ndarray]   # (times s, TVO in [0, 1]), linear in between, held outside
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

    def driver(self, t):
        """The driver's TVO at t (s)."""
        return np.interp(t, *self.driver_tvo)

    def sync_speed(self, w_out, gear: int):
        """Input speed synchronous with the output on ``gear`` (Eq. 4.6, carrier fixed)."""
        g = self.gears[gear]
        return -(g.n_r / g.n_s) * w_out

    # -------------------------------------------------------------- the network
    def network(self, t_end: float) -> Network:
        """The components: the drive (source, throttle, PID) on the sun shaft, its bearing loss, the
        PMGs between sun and ring and the road load on the ring (outputs named in ``rec_names``).
        ``t_end`` (s): the driver's table is held to it."""
        net = Network(acc_names=ACCS)
        a = net.body("sun", self.J_in)
        b = net.body("ring", self.J_out)
        si, sf = net.state("pid_integral"), net.state("pid_filter")
        tt, dd = self.driver_tvo
        if tt.size == 1:
            tt, dd = np.array([0.0, max(t_end, 1.0)]), np.repeat(dd, 2)
        net.set_inputs(tt, dd[None, :], ("driver_tvo",))
        acc = net.acc
        sch, pid = self.schedule, self.pid
        times = sch.phase_times if sch is not None else (NO_TIME, 2 * NO_TIME, NO_TIME, NO_TIME, NO_TIME, 2 * NO_TIME)
        mod = SHAPES.index(sch.modulation) if sch is not None else 0
        gains = (pid.kp, pid.ki, pid.kd, pid.tf, pid.t_aw) if pid is not None and sch is not None else (0, 0, 0, 1, 1)
        ratio = -self.gears[1].n_r / self.gears[1].n_s if sch is not None else 0.0
        if isinstance(self.source, ElectricMotor):
            src, table = [0.0, self.source.T0, self.source.k], []
            sizes = [0.0, 0.0]
        else:
            gw, gv, T = self.source.grids()
            src, table, sizes = [1.0, 0.0, 0.0], [*gw, *gv, *T], [gw.size, gv.size]
        net.add("drive", [*src, ratio, *gains, *times, mod, *sizes, *table],
                [a, b, si, sf, net.channel("driver_tvo"), acc("engine_work"),
                 *[net.out(n) for n in ("T_source", "tvo", "tvo_driver", "u", "error")]])
        bl = self.bearing_in
        net.add("loss", [bl.coulomb, bl.viscous, bl.w_eps, 0.0], [a, -1, acc("bearing_loss"), net.out("T_bearing")])
        ld = self.load
        net.add("road", [0.0, ld.f0 + ld.bearing, 0.0, ld.f2, ld.w_eps], [b, acc("road_loss"), net.out("T_load")])
        carrier = SHAPES.index(sch.carrier_profile) if sch is not None else 0
        for k, g in enumerate(self.gears):
            T = sch.times if sch is not None else None
            if T is None:
                ramp_ = [1.0, 1.0, NO_TIME, 2 * NO_TIME]
            elif k == 0:
                ramp_ = [1.0, 0.0, T["disengage"], T["neutral"]]
            else:
                ramp_ = [0.0, 1.0, T["engage"], T["done"]]
            pm = [g.n_s, g.n_r, g.T_max, g.phi, g.damping, *ramp_, carrier]
            if g.map is None:
                pm += [0.0, 0.0, 0.0, 0.0, 0.0]
            else:
                gs, gr, Ts, Tr = g.map.extended()
                pm += [1.0, gs.size, gr.size, g.map.period_s, g.map.period_r, *gs, *gr, *Ts, *Tr]
            names = [net.out(f"pmg{k + 1}_{n}") for n in ("sun", "ring", "c", "psi")] + [net.out(f"pe_pmg{k + 1}")]
            net.add("pmg", pm, [a, b, acc("damper_loss"), acc("field_work"), *names])
        return net

    # -------------------------------------------------------------- initial state
    def initial_state(self, w_in0: float, n: int) -> np.ndarray:
        """Sun speed w_in0 on gear 1 with the ring synchronous and the load angle that carries the
        quasi-static torque, so the run starts without an artificial transient (``n`` states)."""
        y = np.zeros(n)
        g = self.gears[0]
        w_out = -(g.n_s / g.n_r) * w_in0
        d = float(self.driver(0.0))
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
    y: np.ndarray                       # (n, T): the network's states (rows TH_IN ... PID_EF, accumulators)
    signals: dict[str, np.ndarray]
    model: Driveline
    net: Network
    stats: dict = field(default_factory=dict)
    stride: int = 1                     # every stride-th sample is an output sample (dt_out)

    @property
    def nfev(self) -> int:
        return int(self.stats.get("nfev", 0))

    def acc(self, name: str) -> np.ndarray:
        """An energy accumulator (J) over time."""
        return self.y[self.net.acc(name)]

    @property
    def work_in(self) -> np.ndarray:
        return self.acc("engine_work")

    @property
    def work_lost(self) -> np.ndarray:
        return sum(self.acc(k) for k in LOSSES)

    @property
    def work_carrier(self) -> np.ndarray:
        return self.acc("field_work")


#: metrics (jerk, speed oscillation, pole slips) are taken from states sampled at most this far apart
#: (s), whatever the output step: a coarse dt_out thins the stored output, never the metrics
METRIC_DT = 2e-3


def coupling_mode_rad_s(g: PMGCoupling, J_in: float, J_out: float) -> float:
    """Angular frequency (rad/s) of the small-oscillation coupling mode of one PMG between the input
    and output inertias (kg m^2): with U = -(T_max/n_s) cos(psi), psi = n_s th_s + n_r th_r,
    psi'' = -(T_max/n_s)(n_s^2/J_in + n_r^2/J_out) sin(psi), so w^2 = (T_max/n_s)(n_s^2/J_in + n_r^2/J_out)."""
    return math.sqrt(g.T_max / g.n_s * (g.n_s ** 2 / J_in + g.n_r ** 2 / J_out))


def sample_grid(breaks: list[float], dt_out: float) -> tuple[np.ndarray, int]:
    """Sample times through every break (phase boundary) at dt_out / stride, the stride the whole
    number that keeps the step at most :data:`METRIC_DT`."""
    stride = max(1, math.ceil(dt_out / METRIC_DT - 1e-9))
    ts = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        n = max(2, int(round((b - a) / dt_out)) + 1)
        ts.append(np.linspace(a, b, (n - 1) * stride + 1)[:-1])
    ts.append(np.array([breaks[-1]]))
    return np.concatenate(ts), stride


def simulate(model: Driveline, t_end: float, w_in0: float, *, dt_out: float = 2e-3, rtol: float = 1e-6,
             max_step: float = 1e-2, max_wall_s: float = 120.0, max_speed: float = 5000.0,
             kernel: str = "compiled") -> Run:
    """Integrate from 0 to t_end with the compiled BDF, restarting at every phase boundary of the
    schedule (kinks in the inputs are never stepped over), and sample the states and signals every
    ``dt_out`` s, or a whole fraction of it no coarser than :data:`METRIC_DT` (``Run.stride``: every
    stride-th sample is an output sample).

    Budgets: at most ``max_wall_s`` seconds of integration, and shaft speeds below ``max_speed``
    rad/s (a coupling that slips poles under a torque it cannot carry lets its shaft run away); past
    either a :class:`SolverError` names where the integration was."""
    if not (t_end > 0):
        raise InputError("simulation.t_end", f"must be > 0 s, got {t_end}")
    breaks = [0.0, t_end]
    if model.schedule is not None:
        T = model.schedule.times
        if T["done"] >= t_end:
            raise InputError("simulation.t_end", f"the gearshift ends at {T['done']:.3f} s, after t_end = {t_end} s")
        breaks += [v for v in T.values() if 0 < v < t_end]
    breaks = sorted(set(breaks))
    net = model.network(t_end)
    ts, stride = sample_grid(breaks, dt_out)
    y0 = model.initial_state(w_in0, net.n)

    def speed_limit(t, y):
        w = max(abs(y[W_IN]), abs(y[W_OUT]))
        if w > max_speed:
            raise SolverError("simulation.max_speed_rad_s", f"a shaft reached {w:.0f} rad/s by t = {t:.4f} s: "
                              "the PMG slips poles under a torque it cannot carry (motor torque above T_max?)")

    run = integrate(net, y0, t_end, ts, lambda *_: None, rtol=rtol, max_step=max_step, kernel=kernel,
                    max_wall_s=max_wall_s, stops=breaks[1:-1], monitor=speed_limit)
    rec = outputs_over_time(net, net.model(), run.t, run.y, run.z_log, compiled=kernel == "compiled")
    out = {n: rec[i] for i, n in enumerate(net.rec_names)}
    Y = run.y
    n_g = len(model.gears)
    sig = dict(tvo=out["tvo"], tvo_driver=out["tvo_driver"], u=out["u"], error=out["error"],
               T_source=out["T_source"], T_bearing=out["T_bearing"], T_load=out["T_load"])
    sig["T_mag_sun"] = sum(out[f"pmg{k + 1}_sun"] for k in range(n_g))
    sig["T_mag_ring"] = sum(out[f"pmg{k + 1}_ring"] for k in range(n_g))
    sig["T_mag_carrier"] = -(sig["T_mag_sun"] + sig["T_mag_ring"])
    sig["c1"] = out["pmg1_c"]
    sig["c2"] = out["pmg2_c"] if n_g > 1 else np.zeros_like(run.t)
    sig["alpha_in"] = (sig["T_source"] + sig["T_bearing"] + sig["T_mag_sun"]) / model.J_in
    sig["alpha_out"] = (sig["T_load"] + sig["T_mag_ring"]) / model.J_out
    sig["kinetic_energy"] = 0.5 * model.J_in * Y[W_IN] ** 2 + 0.5 * model.J_out * Y[W_OUT] ** 2
    sig["coupling_energy"] = sum(out[f"pe_pmg{k + 1}"] for k in range(n_g))
    for k in range(n_g):
        sig[f"psi{k + 1}"] = out[f"pmg{k + 1}_psi"]
    return Run(run.t, Y, sig, model, net, run.stats, stride)


# ------------------------------------------------------------------ metrics
def energy_balance_error(run: Run) -> float:
    """|dKE + dU - (W_in - W_loss + W_carrier)| as a percentage of the largest energy involved."""
    s = run.signals
    lhs = (s["kinetic_energy"] + s["coupling_energy"]) - (s["kinetic_energy"][0] + s["coupling_energy"][0])
    rhs = run.work_in - run.work_lost + run.work_carrier
    scale = max(np.max(np.abs(run.work_in)), np.max(np.abs(lhs)), np.max(np.abs(run.work_lost)), 1e-12)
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
