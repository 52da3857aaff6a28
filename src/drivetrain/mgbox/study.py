"""The ``mgbox`` study: PMG driveline simulations (§5.3), the analytic upshift (§7.2) and the
magnetic gearbox gearshift tests #1-#3 (§7.4) with P, PI and PID control.

run_mgbox(config) -> xarray.Dataset; summary_mgbox(ds) -> headline scalars. The ``[variants]`` of a
config (drivetrain.variants; for the tests of §7.4 the P, PI and PID controllers, ``controller.gains``)
run as independent tasks on the runner into one Dataset with a ``variant`` dimension.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Literal

import numpy as np
import xarray as xr
from pydantic import Field, field_validator, model_validator

from .. import results
from ..runner import Runner, default_runner
from ..config import InputPath, StrictModel
from ..dct.synchroniser import warm_up
from ..planetary import PoleCounts
from ..errors import InputError
from ..mechanics.blocks import BearingLoss, ElectricMotor, EngineMap, PMGCoupling, TorqueMap, VehicleLoad
from . import upshift
from .control import PID, ShiftSchedule, speed_loop_poles, warn_if_unstable
from .simulate import SHIFT_METRIC_UNITS, W_IN, W_OUT, Driveline, energy_balance_error, shift_metrics, simulate


# ------------------------------------------------------------------ configuration
class MotorConfig(StrictModel):
    kind: Literal["electric", "engine"] = "electric"
    T0: float = Field(300.0, gt=0, le=1e5, description="N m at standstill (electric, Eq. 7.5)")
    k: float = Field(0.398, ge=0, le=1e3, description="N m s/rad (Table 7.1)")
    bearing_torque: float = Field(15.0, ge=0, le=1e4, description="T_BM, N m (Table 7.1)")
    inertia: float = Field(0.025, ge=1e-6, le=1e4, description="J_M, kg m^2 (Table 5.4, 7.1)")


class LoadConfig(StrictModel):
    inertia: float = Field(130.0, ge=1e-6, le=1e6, description="J_R = M R^2, kg m^2")
    f0: float = Field(10.0, ge=0, le=1e5, description="N m")
    f2: float = Field(0.0123, ge=0, le=1e3, description="N m s^2/rad^2")
    bearing_torque: float = Field(5.0, ge=0, le=1e4, description="T_BR, N m")
    wheel_radius: float = Field(0.3, ge=0.01, le=5, description="m, for vehicle speed and jerk")


class GearConfig(PoleCounts):
    """One PMG of the gearbox (pole counts from planetary.PoleCounts)."""

    T_max: float = Field(ge=0.01, le=1e5, description="sun pull-out torque, N m (finite: a rigid coupling "
                         "would make the coupling mode infinitely fast)")
    end_effect_factor: float = Field(1.0, gt=0, le=1, description="T_max and the map times this factor: the 3D "
                                     "pull-out torque of a short gear (drivetrain pmg's end_effect_factor, "
                                     "end_effects = 'factor' or 'fem3d'; 1: the 2D torque as given)")
    phase_deg: float = Field(0.0, ge=-360, le=360)
    damping_ratio: float = Field(0.05, ge=0, lt=1, description="of the coupling mode on the sun side")
    map: InputPath | None = Field(None, description="NetCDF torque map torque_sun/ring(theta_s, theta_r)")

    @model_validator(mode="after")
    def _map(self):
        if self.map:
            TorqueMap.from_netcdf(self.map, "map")       # the map file is checked when loading
        return self


class DriverConfig(StrictModel):
    tvo: list[tuple[float, float]] = Field(default_factory=lambda: [(0.0, 1.0)],
                                           description="(time s, TVO) points, linear in between")

    @field_validator("tvo")
    @classmethod
    def _tvo(cls, v):
        if not v:
            raise ValueError("at least one (time, TVO) point is required")
        t = [p[0] for p in v]
        if any(b <= a for a, b in zip(t, t[1:])):
            raise ValueError("times must be strictly increasing")
        for tt, x in v:
            if not 0.0 <= x <= 1.0:
                raise ValueError(f"TVO {x} at t = {tt} s is outside [0, 1]")
        return v

    def profile(self) -> tuple[np.ndarray, np.ndarray]:
        """(times s, TVO): linear in between, held outside."""
        return np.array([p[0] for p in self.tvo], float), np.array([p[1] for p in self.tvo], float)


class ShiftConfig(StrictModel):
    start: float = Field(15.0, ge=0, le=3600, description="s")
    disengage: float = Field(0.5, gt=0, le=100, description="s")
    neutral: float = Field(0.2, ge=0, le=100, description="s")
    control: float = Field(0.8, gt=0, le=100, description="s")
    engage: float = Field(0.5, gt=0, le=100, description="s")
    overlap_control_with_neutral: bool = False
    tvo_modulation: Literal["linear", "tanh"] = "linear"
    carrier_profile: Literal["linear", "tanh"] = "linear"

    def schedule(self) -> ShiftSchedule:
        return ShiftSchedule(self.start, self.disengage, self.neutral, self.control, self.engage,
                             self.overlap_control_with_neutral, self.tvo_modulation, self.carrier_profile)


class ControllerConfig(StrictModel):
    base_gain: Annotated[float, Field(gt=0, le=1e6)] | Literal["eq_7_23"] = "eq_7_23"
    gains: tuple[float, float, float] = Field((1.0, 0.0, 0.0), description="multipliers of the base gain for "
                                              "(Kp, Ki, Kd) as in §7.4 (P: 1, 0, 0; PI: 5, 2, 0; PID: 5, 2, 0.1)")
    derivative_filter: float = Field(0.01, ge=1e-5, le=10, description="s")

    @field_validator("gains")
    @classmethod
    def _gains(cls, g):
        if any(abs(x) > 1e4 for x in g):   # negative gains are allowed: the run warns with the poles
            raise ValueError(f"gain multipliers must be within +-1e4, got {list(g)}")
        return g


class SimulationConfig(StrictModel):
    t_end: float = Field(20.0, gt=0, le=3600, description="s")
    initial_motor_speed: float = Field(350.0, ge=0, le=2000, description="rad/s at the sun")
    dt_out: float = Field(2e-3, ge=1e-5, le=1, description="s")
    rtol: float = Field(1e-6, ge=1e-10, le=1e-2)
    max_wall_s: float = Field(120.0, gt=0, le=86400, description="s, wall-clock budget of one run's "
                              "integration; past it a SolverError")
    max_speed_rad_s: float = Field(5000.0, gt=0, le=1e5, description="rad/s, a shaft faster than this "
                                   "stops the run (a pole-slipping coupling lets its shaft run away)")

    @model_validator(mode="after")
    def _samples(self):
        if self.t_end / self.dt_out > 2e6:
            raise InputError("dt_out", f"{self.t_end / self.dt_out:.3g} output samples; at most 2e6 (raise dt_out)")
        return self


class AnalyticConfig(StrictModel):
    """[analytic]: what only the rigid five-phase upshift of §7.2 takes; the driveline is the study's
    [motor], [load], [[gears]] (tau = n_r / n_s) and [shift] (t_CM = disengage + engage)."""

    eta: float = Field(0.97, gt=0, le=1, description="PMG efficiency (not given in the thesis)")
    omega0: float = Field(100.0, ge=0, le=2000, description="rad/s, motor speed at the start (§7.2.2)")
    steady_tol: float = Field(1e-3, gt=0, le=1e3, description="rad/s^2: a phase is steady below this acceleration")


#: the config field each parameter of the analytic upshift comes from (for its errors)
UPSHIFT_FIELDS = dict(J_M="motor.inertia", J_R="load.inertia", T_BM="motor.bearing_torque",
                      T_BR="load.bearing_torque", f0="load.f0", f2="load.f2", tau1="gears", tau2="gears",
                      k_M="motor.k", t_CM="shift.disengage", T_M0="motor.T0", eta="analytic.eta",
                      omega0="analytic.omega0", steady_tol="analytic.steady_tol")


class MgboxStudy(StrictModel):
    study: Literal["mgbox"] = "mgbox"
    title: str = ""
    case: Literal["gearshift", "analytic_upshift", "pmg_driveline"]
    motor: MotorConfig = MotorConfig()
    load: LoadConfig = LoadConfig()
    gears: list[GearConfig] = Field(default_factory=list)
    driver: DriverConfig = DriverConfig()
    shift: ShiftConfig = ShiftConfig()
    controller: ControllerConfig = ControllerConfig()
    simulation: SimulationConfig = SimulationConfig()
    analytic: AnalyticConfig = AnalyticConfig()

    @model_validator(mode="after")
    def _check(self):
        if self.case == "gearshift":
            if len(self.gears) != 2:
                raise InputError("gears", "a gearshift test needs exactly two gears")
            self.shift.schedule()
            if self.shift.schedule().times["done"] >= self.simulation.t_end:
                raise InputError("shift", "the gearshift must end before simulation.t_end")
        if self.case == "pmg_driveline" and len(self.gears) != 1:
            raise InputError("gears", "a PMG driveline simulation takes exactly one gear")
        if self.case != "analytic_upshift":
            build(self)        # torque maps too coarse to interpolate are refused when loading
        else:
            self.upshift_parameters()
        return self

    def upshift_parameters(self) -> upshift.UpshiftParameters:
        """The analytic upshift (§7.2) of this driveline: an electric motor, gear 1 -> gear 2, the
        carrier moving over t_CM / 2 out of gear 1 and t_CM / 2 into gear 2; its steady speeds exist
        (a motor that overcomes the load, a speed limit). Errors name the field they come from."""
        if self.motor.kind != "electric":
            raise InputError("motor.kind", "the analytic upshift (§7.2) takes the electric motor of Eq. 7.5")
        if len(self.gears) != 2:
            raise InputError("gears", "the analytic upshift needs exactly two gears (from gear 1 to gear 2)")
        if self.shift.engage != self.shift.disengage:
            raise InputError("shift.engage", f"the analytic upshift disengages and engages over t_CM / 2 each "
                             f"(Eq. 7.8-7.11): must equal shift.disengage = {self.shift.disengage} s")
        m, ld, (g1, g2), a = self.motor, self.load, self.gears, self.analytic
        try:
            p = upshift.UpshiftParameters(
                J_M=m.inertia, J_R=ld.inertia, T_BM=m.bearing_torque, T_BR=ld.bearing_torque, f0=ld.f0, f2=ld.f2,
                tau1=g1.n_r / g1.n_s, tau2=g2.n_r / g2.n_s, k_M=m.k, t_CM=self.shift.disengage + self.shift.engage,
                T_M0=m.T0, eta=a.eta, omega0=a.omega0, steady_tol=a.steady_tol)
            upshift.steady_speed(p, p.tau1), upshift.steady_speed(p, p.tau2)
            return p
        except InputError as exc:
            raise InputError(UPSHIFT_FIELDS.get(exc.field.removeprefix("analytic."), exc.field), exc.message) from None


# ------------------------------------------------------------------ building the model
MAP_POINTS_PER_PERIOD = 12


def coupling(g: GearConfig, J_sun: float) -> PMGCoupling:
    """PMG block with the pull-out torque T_max (and the map) times the end-effect factor; the
    Rayleigh damping D gives the coupling mode (stiffness n_s T_max on the sun side, inertia J_sun)
    the configured damping ratio: D = 2 zeta sqrt(n_s T_max J_sun) / n_s^2."""
    k = g.end_effect_factor
    T_max = k * g.T_max
    D = 2 * g.damping_ratio * math.sqrt(g.n_s * T_max * J_sun) / g.n_s ** 2
    tmap = TorqueMap.from_netcdf(g.map, "gears.map") if g.map else None
    if tmap is not None:
        tmap = dataclasses.replace(tmap, torque_sun=k * tmap.torque_sun, torque_ring=k * tmap.torque_ring)
        # bilinear interpolation of a sine sampled n times a period errs by up to (2 pi / n)^2 / 8 of
        # its amplitude (3.4 % at n = 12), and a coarser map has kinks far sharper than the gear's
        # own stiffness n_s T_max, which the integrator must step through
        for ax, n_pole, per in (("theta_s", g.n_s, tmap.period_s), ("theta_r", g.n_r, tmap.period_r)):
            n = getattr(tmap, ax).size * (2 * math.pi / n_pole) / per
            if n < MAP_POINTS_PER_PERIOD:
                raise InputError("gears.map", f"{ax} has {n:.3g} points per period of the {n_pole}-pole-pair field; "
                                 f"give at least {MAP_POINTS_PER_PERIOD}")
    return PMGCoupling(g.n_s, g.n_r, g.q, T_max, math.radians(g.phase_deg), D, tmap)


def base_gain(cfg: MgboxStudy) -> float:
    """Eq. (7.23): Kp = T_M(w_sync,2) / (w_M - w_sync,2), at the start of the shift, estimated from
    the gear-1 steady state of the same motor and load (Fig. 7.8 intersection)."""
    if cfg.controller.base_gain != "eq_7_23":
        return float(cfg.controller.base_gain)
    g1, g2 = cfg.gears
    p = upshift.UpshiftParameters(J_M=cfg.motor.inertia, J_R=cfg.load.inertia, T_BM=cfg.motor.bearing_torque,
                                   T_BR=cfg.load.bearing_torque, f0=cfg.load.f0, f2=cfg.load.f2,
                                   tau1=g1.n_r / g1.n_s, tau2=g2.n_r / g2.n_s, k_M=cfg.motor.k, T_M0=cfg.motor.T0,
                                   eta=1.0)
    w1 = upshift.steady_speed(p, p.tau1)
    w_sync = w1 * p.tau2 / p.tau1
    return float(p.motor_torque(w_sync) / (w1 - w_sync))


def build(cfg: MgboxStudy, pid: PID | None = None) -> Driveline:
    J_M = cfg.motor.inertia
    source = ElectricMotor(cfg.motor.T0, cfg.motor.k) if cfg.motor.kind == "electric" else EngineMap()
    return Driveline(
        J_in=J_M, J_out=cfg.load.inertia, source=source, bearing_in=BearingLoss(cfg.motor.bearing_torque),
        load=VehicleLoad(cfg.load.f0, cfg.load.f2, cfg.load.bearing_torque), gears=[coupling(g, J_M) for g in cfg.gears],
        driver_tvo=cfg.driver.profile(), schedule=cfg.shift.schedule() if cfg.case == "gearshift" else None,
        pid=pid, wheel_radius=cfg.load.wheel_radius)


# ------------------------------------------------------------------ runs
_SIGNALS = {  # name -> (units, long name)
    "tvo": ("1", "throttle command"), "tvo_driver": ("1", "driver throttle"), "u": ("N m", "controller output"),
    "T_source": ("N m", "motor/engine torque"), "T_mag_sun": ("N m", "magnetic torque on the sun"),
    "T_mag_ring": ("N m", "magnetic torque on the ring"), "T_mag_carrier": ("N m", "carrier reaction torque"),
    "T_load": ("N m", "road load on the ring shaft"), "c1": ("1", "PMG 1 modulation coefficient"),
    "c2": ("1", "PMG 2 modulation coefficient"), "alpha_out": ("rad/s^2", "ring acceleration"),
}


def _run_variant(task: dict) -> dict:
    """One variant: metrics from the run at its internal sample step (<= METRIC_DT), the stored output
    every ``run.stride``-th sample (dt_out), within the run's wall budget."""
    cfg: MgboxStudy = task["cfg"]
    pid = task["pid"]
    model = build(cfg, pid)
    sim = cfg.simulation
    run = simulate(model, sim.t_end, sim.initial_motor_speed, dt_out=sim.dt_out, rtol=sim.rtol,
                   max_wall_s=sim.max_wall_s, max_speed=sim.max_speed_rad_s)
    wall = run.stats["wall_s"]
    k = slice(None, None, run.stride)
    out = dict(t=run.t[k], omega_in=run.y[W_IN, k], omega_out=run.y[W_OUT, k],
               energy=np.stack([run.work_in[k], run.work_lost[k], run.work_carrier[k], run.signals["kinetic_energy"][k],
                                run.signals["coupling_energy"][k]]),
               signals={name: run.signals[name][k] for name in _SIGNALS},
               psi=np.stack([run.signals[f"psi{i + 1}"][k] for i in range(len(model.gears))]),
               energy_error=energy_balance_error(run), nfev=run.nfev, wall_s=wall)
    if model.schedule is not None:
        out["metrics"] = shift_metrics(run)
        out["sync2"] = model.sync_speed(run.y[W_OUT, k], 1)
        # +1 on gear 1, 0 in neutral, -1 on gear 2 (Fig. 7.27): the engagements the network recorded
        out["carrier_position"] = run.signals["c1"][k] - run.signals["c2"][k]
    out["sync1"] = model.sync_speed(run.y[W_OUT, k], 0)
    return out


def controller(cfg: MgboxStudy, field: str = "controller.gains") -> tuple[PID, float]:
    """The PID of a gearshift test, (Kp, Ki, Kd) = controller.gains x the base gain (Eq. 7.23), and
    that base gain; a closed loop that is unstable is warned about with its poles."""
    K0 = base_gain(cfg)
    a, b, c = cfg.controller.gains
    pid = PID(a * K0, b * K0, c * K0, tf=cfg.controller.derivative_filter)
    warn_if_unstable(speed_loop_poles(cfg.motor.inertia, 0.0, pid), field)
    return pid, K0


def run_mgbox(cfg: MgboxStudy, runner: Runner | None = None) -> xr.Dataset:
    """One simulation (a Dataset with one ``variant``, "nominal", except the analytic upshift)."""
    return run_mgbox_variants([("nominal", cfg)], runner)


def run_mgbox_variants(named: list[tuple[str, MgboxStudy]], runner: Runner | None = None) -> xr.Dataset:
    """The ``[variants]`` of an mgbox config: one task each on the runner, on one time grid."""
    from .. import variants

    runner = default_runner(runner)
    cfg = named[0][1]
    if cfg.case == "analytic_upshift":      # tasks on the runner like every study (--scheduler honoured)
        dss = runner.map(_run_analytic, [c for _, c in named], "analytic upshift")
        return dss[0] if len(named) == 1 and named[0][0] == "nominal" else variants.stack([n for n, _ in named], dss)
    same = lambda c: (c.case, len(c.gears), c.simulation.t_end, c.simulation.dt_out)  # noqa: E731
    for name, c in named[1:]:
        if same(c) != same(cfg):
            raise InputError(f"variants.{name}", "changes the case, the number of gears, simulation.t_end or dt_out: "
                             "mgbox variants share one time grid")
    pids, K0 = [], []
    for name, c in named:
        pid, k0 = controller(c, f"variants.{name}: controller.gains" if len(named) > 1 else "controller.gains") \
            if c.case == "gearshift" else (None, None)
        pids.append(pid)
        K0.append(k0)
    # the network's kernels compiled (or loaded from the disk cache) once here, not by every worker
    jit_s = warm_up()
    outs = runner.map(_run_variant, [dict(cfg=c, pid=p) for (_, c), p in zip(named, pids)], "mgbox runs")
    ds = _assemble([c for _, c in named], [n for n, _ in named], pids, outs, K0)
    ds.attrs["jit_compile_s"] = float(jit_s)
    return ds


def _assemble(cfgs, names, pids, outs, K0) -> xr.Dataset:
    cfg = cfgs[0]
    t = outs[0]["t"]
    dims = ("variant", "time")
    st = lambda key: np.stack([o[key] for o in outs])  # noqa: E731
    R = np.array([c.load.wheel_radius for c in cfgs])[:, None]
    data = {
        "omega_in": (dims, st("omega_in"), {"units": "rad/s", "long_name": "sun-shaft (motor) speed"}),
        "omega_out": (dims, st("omega_out"), {"units": "rad/s", "long_name": "ring-shaft (vehicle) speed"}),
        "omega_sync1": (dims, st("sync1"), {"units": "rad/s", "long_name": "ring speed reported to the sun, gear 1"}),
        "vehicle_speed": (dims, np.abs(st("omega_out")) * R * 3.6, {"units": "km/h"}),
        "load_angle": (("variant", "gear", "time"), st("psi"), {"units": "rad", "long_name": "PMG load angle psi"}),
        "energy_balance_error": (("variant",), np.array([o["energy_error"] for o in outs]), {"units": "%"}),
        "wall_time": (("variant",), np.array([o["wall_s"] for o in outs]), {"units": "s", "long_name": "integration wall time"}),
        "real_time_factor": (("variant",), np.array([o["wall_s"] for o in outs]) / cfg.simulation.t_end,
                             {"units": "1", "long_name": "integration wall time / simulated time"}),
        "variant_inputs": results.variant_inputs([results.inputs_json(c.model_dump(mode="json")) for c in cfgs]),
    }
    for k, (u, ln) in _SIGNALS.items():
        data[k] = (dims, np.stack([o["signals"][k] for o in outs]), {"units": u, "long_name": ln})
    en = st("energy")
    for i, k in enumerate(("work_in", "work_lost", "work_carrier", "kinetic_energy", "coupling_energy")):
        data[k] = (dims, en[:, i], {"units": "J"})
    coords = {"variant": ("variant", np.array(names)), "time": ("time", t, {"units": "s"}),
              "gear": ("gear", np.arange(1, len(cfg.gears) + 1), {"units": "1"})}
    if cfg.case == "gearshift":
        data["omega_sync2"] = (dims, st("sync2"), {"units": "rad/s", "long_name": "ring speed reported to the sun, gear 2"})
        data["carrier_position"] = (dims, st("carrier_position"), {"units": "1", "long_name": "+1 gear 1, 0 neutral, -1 gear 2"})
        for key in outs[0]["metrics"]:
            vals = np.array([o["metrics"][key] for o in outs])
            data[key] = (("variant",), vals.astype(float) if vals.dtype == bool else vals,
                         {"units": SHIFT_METRIC_UNITS[key]})
        data["kp"] = (("variant",), np.array([p.kp for p in pids]), {"units": "N m s/rad"})
        data["ki"] = (("variant",), np.array([p.ki for p in pids]), {"units": "N m/rad"})
        data["kd"] = (("variant",), np.array([p.kd for p in pids]), {"units": "N m s^2/rad"})
        data["base_gain_eq_7_23"] = (("variant",), np.array(K0, float), {"units": "N m s/rad", "long_name": "Kp of Eq. 7.23"})
    ds = xr.Dataset({k: xr.Variable(*v) for k, v in data.items()},
                    coords={k: xr.Variable(*v) for k, v in coords.items()})
    ds.attrs.update(title=cfg.title, case=cfg.case)
    if cfg.case == "gearshift":
        events = list(cfg.shift.schedule().times)
        ds = ds.assign_coords(shift_event=("shift_event", np.array(events), {"units": "1"}))
        ds["shift_time"] = (("variant", "shift_event"), np.array([[float(c.shift.schedule().times[e]) for e in events]
                                                                   for c in cfgs]), {"units": "s"})
    return results.stamp(ds, study="mgbox", inputs=cfg.model_dump(mode="json"))


def _run_analytic(cfg: MgboxStudy) -> xr.Dataset:
    p = cfg.upshift_parameters()
    r = upshift.upshift(p)
    w1, w2 = upshift.steady_speed(p, p.tau1), upshift.steady_speed(p, p.tau2)
    wgrid = np.linspace(0.0, 1.2 * max(w1, w2), 400) if p.k_M == 0 else np.linspace(0.0, p.T_M0 / p.k_M, 400)
    ds = xr.Dataset(
        {"omega_motor": ("time", r["omega_motor"], {"units": "rad/s"}),
         "omega_ring": ("time", r["omega_ring"], {"units": "rad/s"}),
         "omega_ring_at_motor_gear1": ("time", r["omega_ring"] * p.tau1, {"units": "rad/s"}),
         "omega_ring_at_motor_gear2": ("time", r["omega_ring"] * p.tau2, {"units": "rad/s"}),
         "motor_torque": ("time", r["motor_torque"], {"units": "N m"}),
         "phase": ("time", r["phase"], {"units": "1"}),
         "characteristic_motor": ("omega", p.motor_torque(wgrid) - p.motor_bearing(wgrid), {"units": "N m"}),
         "characteristic_load_gear1": ("omega", p.resistive_torque(wgrid, p.tau1), {"units": "N m"}),
         "characteristic_load_gear2": ("omega", p.resistive_torque(wgrid, p.tau2), {"units": "N m"})},
        coords={"time": ("time", r["t"], {"units": "s"}), "omega": ("omega", wgrid, {"units": "rad/s"})})
    ds.attrs.update(title=cfg.title, case=cfg.case)
    ds = ds.assign_coords(phase_event=("phase_event", np.array(list(r["times"])), {"units": "1"}))
    ds["phase_time"] = (("phase_event",), np.array([float(v) for v in r["times"].values()]), {"units": "s"})
    for key, v in (("steady_speed_gear1", r["steady_gear1"]), ("steady_speed_gear2", r["steady_gear2"]),
                   ("intersection_gear1", w1), ("intersection_gear2", w2)):
        ds[key] = ((), float(v), {"units": "rad/s"})
    ds["shift_duration"] = ((), float(r["times"]["t4"] - r["times"]["t1"]), {"units": "s"})
    return results.stamp(ds, study="mgbox", inputs=cfg.model_dump(mode="json"))


#: the unit of each headline number of summary_mgbox ("" text, "1" a pure number)
SUMMARY_UNITS = {"shift_duration_s": "s", "speed_error_at_engagement_rad_s": "rad/s",
                 "speed_oscillation_pp_rad_s": "rad/s", "peak_jerk": "m/s^3", "pole_slip": "",
                 "steady_speed_gear1_rad_s": "rad/s", "steady_speed_gear2_rad_s": "rad/s",
                 "intersection_gear1_rad_s": "rad/s", "intersection_gear2_rad_s": "rad/s",
                 "energy_balance_error_percent": "%", "real_time_factor": "1", "base_gain_eq_7_23": "N m s/rad",
                 "final_motor_speed_rad_s": "rad/s", "final_vehicle_speed_kmh": "km/h", "ratio_sun_over_ring": "1",
                 "max_load_angle_deg": "deg"}


def summary_mgbox(ds: xr.Dataset) -> dict:
    """Headline scalars: of the first variant, and of every variant under ``variants`` (gearshift tests)."""
    case = ds.attrs["case"]
    if case == "analytic_upshift":
        T = {str(k): float(v) for k, v in zip(ds.phase_event.values, ds.phase_time.values)}
        t = ds.time.values
        err = (ds.omega_motor - ds.omega_ring_at_motor_gear2).values
        eng = (t >= T["t3"]) & (t <= T["t4"] + 1.0)
        R = float(results.inputs_of(ds).get("load", {}).get("wheel_radius", 0.3))
        jerk = R * np.gradient(np.gradient(ds.omega_ring.values, t), t)
        shift = (t >= T["t1"]) & (t <= T["t4"] + 1.0)
        # the rigid model of §7.2 keeps the ratio by construction: no slip is possible
        return dict(shift_duration_s=float(ds.shift_duration),
                    speed_error_at_engagement_rad_s=float(np.interp(T["t3"], t, err)),
                    speed_oscillation_pp_rad_s=float(np.ptp(err[eng])), peak_jerk=float(np.max(np.abs(jerk[shift]))),
                    pole_slip=False,
                    steady_speed_gear1_rad_s=float(ds.steady_speed_gear1),
                    steady_speed_gear2_rad_s=float(ds.steady_speed_gear2),
                    intersection_gear1_rad_s=float(ds.intersection_gear1),
                    intersection_gear2_rad_s=float(ds.intersection_gear2))
    if case == "pmg_driveline":
        s = ds.isel(variant=0)
        ratio = float(np.median((s.omega_in / s.omega_out).values[len(s.time) // 2:]))
        return dict(final_motor_speed_rad_s=float(s.omega_in[-1]), final_vehicle_speed_kmh=float(s.vehicle_speed[-1]),
                    ratio_sun_over_ring=ratio, max_load_angle_deg=float(np.degrees(np.abs(s.load_angle).max())),
                    energy_balance_error_percent=float(s.energy_balance_error),
                    real_time_factor=float(s.real_time_factor))
    keys = ("shift_duration_s", "speed_error_at_engagement_rad_s", "speed_oscillation_pp_rad_s", "peak_jerk",
            "pole_slip", "steady_speed_gear1_rad_s", "steady_speed_gear2_rad_s")
    by = {}
    for v in ds.variant.values:
        s = ds.sel(variant=v)
        by[str(v)] = {k: (bool(s[k]) if k == "pole_slip" else float(s[k])) for k in keys}
        by[str(v)].update(energy_balance_error_percent=float(s.energy_balance_error),
                          real_time_factor=float(s.real_time_factor), base_gain_eq_7_23=float(s.base_gain_eq_7_23))
    first = str(ds.variant.values[0])
    out = {**by[first], "variant": first}
    if len(by) > 1:
        out["variants"] = by
    return out
