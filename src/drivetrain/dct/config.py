"""Configuration of the ``dct`` study (pydantic models, every default the value of
examples/dct_sedan.toml, where each one carries its source or rationale)."""
from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..config import InputPath, StrictModel, dataclass_model
from ..errors import InputError
from .control import ControlParams
from .driveline import GEARS
from .synchroniser import SynchroniserParams

SAMPLE_MS_MIN = 1.0 / 25.6     # 25.6 kHz


class GearConfig(StrictModel):
    ratio: float = Field(ge=0.1, le=20, description="wheel/pinion teeth ratio of the gear pair")
    r_pinion_mm: float = Field(gt=0, le=500)
    r_wheel_mm: float = Field(gt=0, le=500)
    shaft: Literal["SS", "SI"]
    sync: int = Field(ge=1, le=4, description="synchroniser (fork) 1..4")
    side: Literal[1, -1]
    x_mm: float = Field(ge=0, le=1000, description="axial position on both shafts from their left bearings")


class LayoutConfig(StrictModel):
    centre_distance_SS_mm: float = Field(gt=0, le=1000, description="PS to upper secondary shaft")
    centre_distance_SI_mm: float = Field(gt=0, le=1000, description="PS to lower secondary shaft")
    angle_SS_deg: float = Field(100.0, ge=-360, le=360, description="direction of the SS centre from the PS centre, from +Y")
    angle_SI_deg: float = Field(-20.0, ge=-360, le=360)
    final_drive_pinion_SS_mm: float = Field(gt=0, le=1000)
    final_drive_pinion_SI_mm: float = Field(gt=0, le=1000)
    crown_mm: float = Field(gt=0, le=1000)
    final_drive_x_mm: tuple[float, float] = (20.0, 20.0)
    differential_x_mm: tuple[float, float] = (40.0, 120.0)
    spans_mm: dict[str, float] = Field(default_factory=lambda: {"PS": 220.0, "SS": 200.0, "SI": 200.0, "D": 160.0})
    pressure_angle_deg: float = Field(20.0, gt=0, lt=45)
    helix_angle_deg: float = Field(25.0, ge=0, lt=45)
    bevel_pitch_radius_mm: float = Field(30.0, gt=0, le=1000)
    bevel_cone_angle_deg: float = Field(30.0, gt=0, lt=90)
    gears: dict[str, GearConfig]

    @model_validator(mode="after")
    def _check(self):
        if set(self.gears) != set(GEARS):
            missing = sorted(set(GEARS) - set(self.gears))
            extra = sorted(set(self.gears) - set(GEARS))
            raise InputError("gears", f"needs exactly the gears {', '.join(GEARS)}"
                             + (f"; missing {', '.join(missing)}" if missing else "")
                             + (f"; unknown {', '.join(extra)}" if extra else ""))
        seen = {}
        for name, g in self.gears.items():
            if abs(g.r_wheel_mm / g.r_pinion_mm - g.ratio) > 5e-3 * g.ratio:
                raise InputError(f"gears.{name}.ratio", f"{g.ratio} does not match r_wheel/r_pinion = "
                                                               f"{g.r_wheel_mm / g.r_pinion_mm:.4f}")
            a = self.centre_distance_SS_mm if g.shaft == "SS" else self.centre_distance_SI_mm
            if abs(g.r_pinion_mm + g.r_wheel_mm - a) > 0.05:
                raise InputError(f"gears.{name}", f"r_pinion + r_wheel = {g.r_pinion_mm + g.r_wheel_mm:.2f} mm "
                                                         f"must equal the {g.shaft} centre distance {a} mm")
            key = (g.sync, g.side)
            if key in seen:
                raise InputError(f"gears.{name}.side", f"synchroniser {g.sync} side {g.side} already engages gear {seen[key]}")
            seen[key] = name
        for s in range(1, 5):
            shafts = {g.shaft for g in self.gears.values() if g.sync == s}
            if len(shafts) > 1:
                raise InputError("gears", f"synchroniser {s} has gears on both secondary shafts")
        fwd = [self.overall_ratio(g) for g in GEARS[:7]]
        if np.any(np.diff(fwd) >= 0):
            raise InputError("gears", "overall ratios must fall from 1st to 7th gear, got "
                             + ", ".join(f"{r:.3f}" for r in fwd))
        for k in ("PS", "SS", "SI", "D"):
            if k not in self.spans_mm or not self.spans_mm[k] > 0:
                raise InputError(f"spans_mm.{k}", "every shaft (PS, SS, SI, D) needs a bearing span > 0 mm")
        return self

    def final_drive(self, shaft: str) -> float:
        r = self.final_drive_pinion_SS_mm if shaft == "SS" else self.final_drive_pinion_SI_mm
        return self.crown_mm / r

    def overall_ratio(self, name: str) -> float:
        g = self.gears[name]
        return g.ratio * self.final_drive(g.shaft)


class InertiaConfig(StrictModel):
    """Inertias (kg m^2), each at most 100 (ten times a heavy-truck flywheel; the wheels 1000)."""
    engine: float = Field(0.13, gt=0, le=100, description="engine + DMF primary mass, kg m^2")
    drum: float = Field(0.07, gt=0, le=100, description="DMF secondary mass + clutch drum")
    disc_K1: float = Field(0.005, gt=0, le=100)
    disc_K2: float = Field(0.005, gt=0, le=100)
    PS1: float = Field(0.0023, gt=0, le=100)
    PS2: float = Field(0.0009, gt=0, le=100)
    gear_1: float = Field(0.001, gt=0, le=100, description="idle gears with their blocker rings, kg m^2")
    gear_2: float = Field(0.001, gt=0, le=100)
    gear_3: float = Field(0.001, gt=0, le=100)
    gear_4: float = Field(0.001, gt=0, le=100)
    gear_5: float = Field(0.001, gt=0, le=100)
    gear_6: float = Field(0.001, gt=0, le=100)
    gear_7: float = Field(0.001, gt=0, le=100)
    gear_R: float = Field(0.001, gt=0, le=100)
    SS: float = Field(0.004, gt=0, le=100)
    SI: float = Field(0.004, gt=0, le=100)
    differential: float = Field(0.02, gt=0, le=100)
    wheels: float = Field(1.02, gt=0, le=1000, description="both driven wheels with the half-shaft ends")


class StiffnessConfig(StrictModel):
    """Shaft, joint and mesh stiffnesses. Upper bounds: well above the stiffest automotive part of
    each kind (ISO 6336-1 mesh stiffness c_gamma ~ 20 N/(mm um) of face width: a 30 mm face is
    6e8 N/m, 5e9 N/m is a 250 mm face; a solid 50 mm steel half shaft of 0.5 m is GJ/L ~ 1e5 N m/rad).
    A stiffer joint adds nothing but a mode the integrator must resolve: the default manoeuvre takes
    11 s at the default mesh stiffness, 20 s at 5e9 N/m, 175 s at 2e10 and hours at 1e15 (measured)."""
    dmf_Nm_per_deg: float = Field(15.0, gt=0, le=1e4)
    dmf_speed_stiffening: float = Field(2e-6, ge=0, le=1e-3, description="k = k0 (1 + a w^2), a in (rad/s)^-2")
    dmf_damping: float = Field(2.0, ge=0, le=1e4, description="N m s/rad")
    spline: float = Field(1.0e4, gt=0, le=1e8, description="N m/rad")
    spline_damping: float = Field(1.0, ge=0, le=1e4)
    spline_clearance_deg: float = Field(0.5, ge=0, le=10, description="total angular play")
    mesh: float = Field(2.0e8, gt=0, le=5e9, description="N/m along the line of action")
    mesh_damping: float = Field(700.0, ge=0, le=1e6, description="N s/m")
    mesh_backlash_mm: float = Field(0.1, ge=0, le=2, description="total play along the line of action")
    final_drive: float = Field(3.0e8, gt=0, le=5e9)
    final_drive_damping: float = Field(1000.0, ge=0, le=1e6)
    final_drive_backlash_mm: float = Field(0.14, ge=0, le=2)
    half_shafts: float = Field(1.6e4, gt=0, le=1e7, description="both in parallel, N m/rad")
    half_shaft_damping: float = Field(20.0, ge=0, le=1e4)
    dog: float = Field(5.0e4, gt=0, le=1e8, description="sleeve-gear dogs, N m/rad")
    dog_damping: float = Field(20.0, ge=0, le=1e4)


class LossConfig(StrictModel):
    bearing_torque: float = Field(0.2, ge=0, le=100, description="constant loss per shaft (absolute bearings), N m")
    gear_drag: float = Field(1e-4, ge=0, le=1, description="idle-gear churning, N m s/rad")
    gear_drag_torque: float = Field(0.1, ge=0, le=100, description="idle-gear needle bearing, N m")


class VehicleConfig(StrictModel):
    mass: float = Field(1600.0, ge=300, le=5e4, description="kg: a 300 kg quadricycle to a 50 t truck")
    wheel_radius: float = Field(0.312, ge=0.1, le=1.0, description="m")
    frontal_area: float = Field(2.2, gt=0, le=15, description="m^2")
    cx: float = Field(0.30, ge=0, le=2)
    rho_air: float = Field(1.2, ge=0.5, le=1.5, description="kg/m^3, sea level to 5 km")
    viscous: float = Field(2.0, ge=0, le=1e4, description="c of Eq. 3.1, N s/m")
    rolling_resistance: float = Field(0.012, ge=0, le=0.3)
    slope_percent: float = Field(0.0, ge=-30, le=30)
    front_load_share: float = Field(0.6, gt=0, lt=1)


class TyreConfig(StrictModel):
    C: float = Field(1.685, gt=0, le=3, description="Pacejka shape factor (about 1.3-1.9)")
    D: tuple[float, float] = (1.21, -0.037)
    BCD: tuple[float, float, float] = (21.51, -0.163, 0.245)
    E: tuple[float, float, float] = (0.344, 0.095, -0.02)
    relaxation_length: float = Field(0.2, ge=0.01, le=5, description="m")


class BrakeConfig(StrictModel):
    gain: float = Field(1.0, gt=0, le=100, description="g of Eq. 3.12")
    mu: float = Field(0.4, gt=0, le=1.5)
    surfaces: int = Field(2, ge=1, le=20)
    piston_area_front_m2: float = Field(1.96e-3, gt=0, le=0.1)
    radius_front: float = Field(0.11, gt=0, le=1)
    piston_area_rear_m2: float = Field(1.1e-3, ge=0, le=0.1)
    radius_rear: float = Field(0.09, gt=0, le=1)


class EngineConfig(StrictModel):
    idle_rpm: float = Field(800.0, ge=300, le=3000)
    idle_gain: float = Field(5.0, ge=0, le=1e3, description="N m s/rad, idle governor")
    idle_torque_max: float = Field(20.0, ge=0, le=1e3, description="N m, idle governor limit")
    torque_max: float = Field(250.0, gt=0, le=5000, description="N m, for the generated manoeuvre")


SynchroniserConfig = dataclass_model("SynchroniserConfig", SynchroniserParams, "synchroniser", __name__)


class ControlConfig(StrictModel):
    """Clutch control of the generated manoeuvre (drivetrain.dct.control; targets in its docstring)."""

    mode: Literal["closed_loop", "open_loop"] = "closed_loop"
    launch_rpm: float = Field(1300.0, gt=0, le=8000)
    kp: float = Field(6.0, ge=0, le=1e4, description="N m s/rad")
    ki: float = Field(30.0, gt=0, le=1e5, description="N m/rad")
    anti_windup_s: float = Field(0.1, gt=0, le=10)
    torque_phase_s: float = Field(0.25, gt=0, le=2)
    inertia_phase_s: float = Field(0.35, gt=0, le=3)
    lock_slip_rad_s: float = Field(2.0, gt=0, le=100)
    lock_ramp_s: float = Field(0.2, gt=0, le=10)
    margin: float = Field(0.6, ge=0, le=5)
    capacity_max_Nm: float = Field(400.0, gt=0, le=2e4)
    launch_time_s: float = Field(0.5, ge=0, le=60, description="the driver presses the pedal, K1 starts to close")
    stall_rpm: float = Field(650.0, ge=0, le=5000, description="a holding clutch opens below this engine speed")

    def params(self) -> ControlParams:
        return ControlParams(launch_rpm=self.launch_rpm, kp=self.kp, ki=self.ki, anti_windup_s=self.anti_windup_s,
                             torque_phase_s=self.torque_phase_s, inertia_phase_s=self.inertia_phase_s,
                             lock_slip_rad_s=self.lock_slip_rad_s, lock_ramp_s=self.lock_ramp_s, margin=self.margin,
                             capacity_max=self.capacity_max_Nm, launch_time=self.launch_time_s,
                             stall_rpm=self.stall_rpm)


class ManoeuvreConfig(StrictModel):
    inputs: InputPath | None = Field(None, description="CSV/TDMS time histories; none: the §3.5 run is generated")
    pedal: float = Field(0.2, gt=0, le=1)
    brake_bar: float = Field(8.0, ge=0, le=200)
    t_end: float = Field(28.0, gt=0, le=3600, description="s")


class SolverConfig(StrictModel):
    kernel: Literal["compiled", "reference"] = Field("compiled", description="numba kernels + compiled BDF, "
                                                      "or the NumPy network + SciPy's BDF")
    rtol: float = Field(1e-4, gt=1e-10, lt=1e-2)
    max_step_ms: float = Field(2.0, gt=0, le=100)
    clutch_w_tol: float = Field(0.05, gt=0, le=10, description="rad/s, friction regularisation of clutches and bearings")
    sample_ms: float = Field(2.0, ge=SAMPLE_MS_MIN * (1 - 1e-12), le=1000, description="output step (ms), "
                             "down to 1/25.6 ms; inside output.windows when they are given")
    max_steps: int = Field(5_000_000, ge=1000, le=10 ** 9)
    max_wall_s: float = Field(120.0, gt=0, le=86400, description="s, wall-clock budget of one run's integration "
                              "(the reference kernel integrates ~30x slower than real time: raise it for long runs)")


class OutputConfig(StrictModel):
    windows: list[tuple[float, float]] = Field(default_factory=list, max_length=100,
                                               description="[[t0, t1], ...] s: sample at solver.sample_ms only here")
    outside_sample_ms: float = Field(2.0, gt=0, le=1000, description="output step outside the windows")

    @field_validator("windows")
    @classmethod
    def _windows(cls, w):
        for i, (a, b) in enumerate(w):
            if not (math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
                raise ValueError(f"window {i} must be [t0, t1] with 0 <= t0 < t1, got [{a}, {b}]")
        return sorted(w)


class DCTStudy(StrictModel):
    study: Literal["dct"] = "dct"
    title: str = Field("", max_length=300)
    layout: LayoutConfig
    inertia: InertiaConfig = InertiaConfig()
    stiffness: StiffnessConfig = StiffnessConfig()
    losses: LossConfig = LossConfig()
    vehicle: VehicleConfig = VehicleConfig()
    tyre: TyreConfig = TyreConfig()
    brakes: BrakeConfig = BrakeConfig()
    engine: EngineConfig = EngineConfig()
    synchroniser: SynchroniserConfig = SynchroniserConfig()
    control: ControlConfig = ControlConfig()
    manoeuvre: ManoeuvreConfig = ManoeuvreConfig()
    solver: SolverConfig = SolverConfig()
    output: OutputConfig = OutputConfig()

    @model_validator(mode="after")
    def _variants(self):
        t_ms = 1e3 * self.manoeuvre.t_end
        for name, step in (("solver.sample_ms", self.solver.sample_ms),
                           ("output.outside_sample_ms", self.output.outside_sample_ms)):
            if step > t_ms / 10:
                raise InputError(name, f"{step:g} ms gives fewer than 10 samples over manoeuvre.t_end = "
                                 f"{self.manoeuvre.t_end:g} s; give at most {t_ms / 10:g} ms")
        for w in self.output.windows:
            if w[0] >= self.manoeuvre.t_end:
                raise InputError("output.windows", f"window [{w[0]}, {w[1]}] starts after the end of the run "
                                 f"({self.manoeuvre.t_end} s)")
        return self
