"""The ``dct`` study: a sequence of gearshifts of a 7-speed dry DCT in a mid-size sedan (thesis §3.5).

run_dct(config, runner) -> xarray.Dataset with a ``variant`` dimension (one per entry of the
config's ``[variants]`` table, drivetrain.variants; "nominal" without one): shaft speeds, gear engaged, clutch slips, torques and
capacities, sleeve positions and synchroniser phases, backlash indices, mesh torques, synchroniser
axial forces, cone and dog torques, bearing forces, vehicle speed, the energy account, events; the
layout as variables indexed by ``gear``. summary_dct(ds) -> the headline numbers. Every default
below is the value of examples/dct_sedan.toml, where each one carries its source or rationale.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import Field, field_validator, model_validator

from .. import results
from ..config import InputPath, StrictModel, dataclass_model
from ..errors import InputError
from ..runner import Runner, default_runner
from . import bearings as brg
from . import components as C
from .control import ControlParams, plan_shifts
from .driveline import (BODY_NAMES, D, DIFF, E, G0, GEARS, K1, K2, NB, P1, P2, SI, SLEEVE0, SS, VEHICLE, WHEEL, Layout,
                        Params, build, initial_state)
from .inputs import clutch_of, read_inputs, thesis_manoeuvre
from .network import ACC_NAMES, INPUT_ACCS, outputs_over_time, simulate
from .synchroniser import SynchroniserParams, warm_up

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


# ---------------------------------------------------------------------------------------------------
def build_layout(L: LayoutConfig) -> Layout:
    gs = [L.gears[g] for g in GEARS]
    return Layout(
        r_pinion=np.array([g.r_pinion_mm for g in gs]) * 1e-3, r_wheel=np.array([g.r_wheel_mm for g in gs]) * 1e-3,
        primary=np.array([P1 if clutch_of(name) == 0 else P2 for name in GEARS]),
        secondary=np.array([SS if g.shaft == "SS" else SI for g in gs]),
        sync=np.array([g.sync - 1 for g in gs]), side=np.array([g.side for g in gs]),
        direction=np.array([1.0] * 7 + [-1.0]),
        r_fd_pinion=(L.final_drive_pinion_SS_mm * 1e-3, L.final_drive_pinion_SI_mm * 1e-3), r_crown=L.crown_mm * 1e-3)


def build_params(cfg: DCTStudy) -> Params:
    I, S, V, T = cfg.inertia, cfg.stiffness, cfg.vehicle, cfg.tyre
    J = np.zeros(NB)
    J[:6] = [I.engine, I.drum, I.disc_K1, I.disc_K2, I.PS1, I.PS2]
    J[G0:G0 + 8] = [getattr(I, f"gear_{g}") for g in GEARS]
    J[SS], J[SI], J[DIFF], J[WHEEL] = I.SS, I.SI, I.differential, I.wheels
    loss = np.zeros(NB)
    loss[[P1, P2, SS, SI, DIFF]] = cfg.losses.bearing_torque
    Fz = V.front_load_share * V.mass * 9.81           # two driven wheels
    fz = Fz / 2 / 1000.0                               # kN per wheel (Pacejka '89 units)
    mu = T.D[0] + T.D[1] * fz
    D2 = mu * Fz
    BCD = 2 * 1000.0 * (T.BCD[0] * fz + T.BCD[1] * fz ** 2) * math.exp(-T.BCD[2] * fz)
    E_ = T.E[0] + T.E[1] * fz + T.E[2] * fz ** 2
    if not (D2 > 0 and BCD > 0):
        raise InputError("tyre", f"the Pacejka coefficients give a non-positive peak force or slip stiffness "
                         f"at the wheel load ({D2:.4g} N, {BCD:.4g} N)")
    B = cfg.brakes
    return Params(
        J=J, layout=build_layout(cfg.layout), dmf_k0=math.degrees(S.dmf_Nm_per_deg), dmf_k_speed=S.dmf_speed_stiffening,
        dmf_c=S.dmf_damping, clutch_w_tol=cfg.solver.clutch_w_tol, spline_k=S.spline, spline_c=S.spline_damping,
        spline_clearance=math.radians(S.spline_clearance_deg) / 2, mesh_k=S.mesh, mesh_c=S.mesh_damping,
        mesh_backlash=S.mesh_backlash_mm * 1e-3 / 2, fd_k=S.final_drive, fd_c=S.final_drive_damping,
        fd_backlash=S.final_drive_backlash_mm * 1e-3 / 2, hs_k=S.half_shafts, hs_c=S.half_shaft_damping,
        bearing_loss=loss, gear_drag=cfg.losses.gear_drag, gear_drag_torque=cfg.losses.gear_drag_torque,
        sync=cfg.synchroniser.build(), dog_k=S.dog, dog_c=S.dog_damping, mass=V.mass, wheel_radius=V.wheel_radius,
        Fz_driven=Fz, tyre_B=BCD / (T.C * D2), tyre_C=T.C, tyre_D=D2, tyre_E=E_, relaxation_length=T.relaxation_length,
        rolling_resistance=V.rolling_resistance, rho_air=V.rho_air, frontal_area=V.frontal_area, cx=V.cx,
        viscous=V.viscous, slope_percent=V.slope_percent, brake_gain=B.gain,
        brake_k_front=2 * B.mu * B.surfaces * B.piston_area_front_m2 * B.radius_front,
        brake_k_rear=2 * B.mu * B.surfaces * B.piston_area_rear_m2 * B.radius_rear, brake_w_tol=cfg.solver.clutch_w_tol,
        idle_speed=cfg.engine.idle_rpm * math.pi / 30, idle_gain=cfg.engine.idle_gain,
        idle_torque_max=cfg.engine.idle_torque_max, control=cfg.control.params())


def bearing_geometry(L: LayoutConfig) -> brg.GearboxGeometry:
    """Shaft centres from the centre distances and angles (Fig. 3.6), the differential where both
    final-drive meshes fit; one mesh per gear (the reverse idler is folded into a direct PS-SS mesh)."""
    def at(a_mm, ang):
        return np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))]) * a_mm * 1e-3

    c_ss, c_si = at(L.centre_distance_SS_mm, L.angle_SS_deg), at(L.centre_distance_SI_mm, L.angle_SI_deg)
    R1 = (L.final_drive_pinion_SS_mm + L.crown_mm) * 1e-3
    R2 = (L.final_drive_pinion_SI_mm + L.crown_mm) * 1e-3
    d = float(np.hypot(*(c_si - c_ss)))
    a = (R1 ** 2 - R2 ** 2 + d ** 2) / (2 * d)
    if R1 ** 2 - a ** 2 <= 0:
        raise InputError("layout.crown_mm", "the crown cannot mesh with both final-drive pinions at these centre distances")
    h = math.sqrt(R1 ** 2 - a ** 2)
    u = (c_si - c_ss) / d
    c_d = c_ss + a * u - h * np.array([u[1], -u[0]])
    sp = {k: v * 1e-3 for k, v in L.spans_mm.items()}
    shafts = {"PS": brg.Shaft("PS", ("E", "F"), sp["PS"], (0.0, 0.0)), "SS": brg.Shaft("SS", ("A", "B"), sp["SS"], tuple(c_ss)),
              "SI": brg.Shaft("SI", ("C", "D"), sp["SI"], tuple(c_si)), "D": brg.Shaft("D", ("G", "H"), sp["D"], tuple(c_d))}
    pa, ha = math.radians(L.pressure_angle_deg), math.radians(L.helix_angle_deg)
    meshes = [brg.Mesh(g, "PS", L.gears[g].shaft, L.gears[g].r_pinion_mm * 1e-3, L.gears[g].r_wheel_mm * 1e-3,
                       L.gears[g].x_mm * 1e-3, L.gears[g].x_mm * 1e-3, pa, ha) for g in GEARS]
    meshes += [brg.Mesh("fd_SS", "SS", "D", L.final_drive_pinion_SS_mm * 1e-3, L.crown_mm * 1e-3,
                        L.final_drive_x_mm[0] * 1e-3, L.differential_x_mm[0] * 1e-3, pa, ha, hand_b=-1),
               brg.Mesh("fd_SI", "SI", "D", L.final_drive_pinion_SI_mm * 1e-3, L.crown_mm * 1e-3,
                        L.final_drive_x_mm[1] * 1e-3, L.differential_x_mm[1] * 1e-3, pa, ha, hand_b=-1)]
    return brg.GearboxGeometry(shafts, meshes, differential="D",
                               bevel=brg.Bevel(L.bevel_pitch_radius_mm * 1e-3, pa, math.radians(L.bevel_cone_angle_deg)),
                               centre_tolerance=5e-4)


def sample_grid(t_end: float, sample_ms: float, windows: list[tuple[float, float]], outside_ms: float):
    """Output times: every sample_ms, or sample_ms inside the windows and outside_ms elsewhere; and
    the window index of each sample (-1 outside)."""
    def grid(a, b, dt):
        k = np.arange(math.ceil(a / dt - 1e-9), math.floor(b / dt + 1e-9) + 1)
        return k * dt

    dt = sample_ms * 1e-3
    if not windows:
        t = grid(0.0, t_end, dt)
        return t, np.full(t.size, -1, np.int16)
    parts, idx = [], []
    outside = grid(0.0, t_end, outside_ms * 1e-3)
    keep = np.ones(outside.size, bool)
    for i, (a, b) in enumerate(windows):
        b = min(b, t_end)
        w = grid(a, b, dt)
        parts.append(w)
        idx.append(np.full(w.size, i, np.int16))
        keep &= ~((outside >= a) & (outside <= b))
    parts.append(outside[keep])
    idx.append(np.full(int(keep.sum()), -1, np.int16))
    t = np.concatenate(parts)
    k = np.concatenate(idx)
    order = np.argsort(t, kind="stable")
    t, k = t[order], k[order]
    uniq = np.concatenate(([True], np.diff(t) > 1e-12))
    return t[uniq], k[uniq]


def manoeuvre_of(cfg: DCTStudy, p: Params):
    """Inputs and, for the generated run under closed-loop control, the clutch plan."""
    m = cfg.manoeuvre
    if m.inputs:
        return read_inputs(Path(m.inputs)), None, None, None
    man = thesis_manoeuvre(pedal=m.pedal, engine_torque_max=cfg.engine.torque_max,
                           stroke_mm=(p.sync.x_end + 0.4e-3) * 1e3, brake_bar=m.brake_bar, t_end=m.t_end,
                           t_launch=p.control.launch_time)
    if cfg.control.mode == "open_loop":
        return man.inputs, None, None, man.sequence
    eng = man.inputs.values["engine_torque"]
    actions, c_lock = plan_shifts(man.shifts, {g: clutch_of(g) for g in GEARS},
                                  lambda t: float(np.interp(t, man.inputs.t, eng)),
                                  max(man.T_drive, 0.05 * cfg.engine.torque_max), p.control)
    return man.inputs, actions, c_lock, man.sequence


def run_variant(task: dict) -> dict:
    """One manoeuvre of one configuration, sampled and post-processed (a task of the batch)."""
    cfg: DCTStudy = task["cfg"]
    p = build_params(cfg)
    inputs, actions, c_lock, commanded = manoeuvre_of(cfg, p)
    t_end = min(cfg.manoeuvre.t_end, float(inputs.t[-1]))
    dct = build(p, inputs, actions, c_lock)
    dct.compiled = cfg.solver.kernel == "compiled"
    y0 = initial_state(dct)
    ts, win = sample_grid(t_end, cfg.solver.sample_ms, cfg.output.windows, cfg.output.outside_sample_ms)
    bar = task.get("bar")
    run = simulate(dct.net, y0, t_end, ts, dct.on_event, rtol=cfg.solver.rtol, max_step=cfg.solver.max_step_ms * 1e-3,
                   kernel=cfg.solver.kernel, progress=bar, max_steps=cfg.solver.max_steps,
                   max_wall_s=cfg.solver.max_wall_s)
    t_post = time.perf_counter()
    out = outputs(cfg, dct, run)
    out.update(window=win, commanded=commanded or [], post_wall_s=time.perf_counter() - t_post)
    return out


def _task(task: dict) -> dict:
    return run_variant(task)


def outputs(cfg: DCTStudy, dct, run) -> dict:
    """Derived outputs of a run, vectorised over all samples (NumPy path of the component kernels)."""
    net, p = dct.net, dct.params
    lay = p.layout
    model = net.model()
    rec = outputs_over_time(net, model, run.t, run.y, run.z_log, compiled=cfg.solver.kernel == "compiled")
    R = {name: rec[i] for i, name in enumerate(net.rec_names)}
    Y, nq = run.y, net.nq
    th, w = Y[:nq], Y[nq:2 * nq]
    zs = [u.zo for u in dct.syncs]
    zc = [c.zo for c in dct.clutches]
    mode = run.z([o + C.Z_MODE for o in zs], np.int8)
    side = run.z([o + C.Z_SIDE for o in zs], np.int8)
    gap = run.z([o + C.Z_GAP for o in zs])
    # backlash index of the engaged dogs (Fig. 3.13): -1..1 across the play, beyond: contact deflection
    idx = np.zeros((4, run.t.size))
    for s, u in enumerate(dct.syncs):
        for sd in (-1, 1):
            on = (mode[s] == C.DOG) & (side[s] == sd)
            rel = th[u.gear(sd)] - th[u.hub] - gap[s]
            idx[s] = np.where(on, rel / p.sync.dog_half, idx[s])
    T_gear = np.stack([R[f"F_mesh_{g}"] * lay.direction[i] * lay.r_wheel[i] for i, g in enumerate(GEARS)])
    T_fd = np.stack([R["F_fd_SS"], R["F_fd_SI"]]) * lay.r_crown
    torques_b = {g: T_gear[i] for i, g in enumerate(GEARS)}
    torques_b["fd_SS"], torques_b["fd_SI"] = T_fd[0], T_fd[1]
    F_ax = np.stack([R[f"F_axial_{s + 1}"] for s in range(4)])
    axial = {"SS": sum(F_ax[s] for s, u in enumerate(dct.syncs) if u.hub == SS),
             "SI": sum(F_ax[s] for s, u in enumerate(dct.syncs) if u.hub == SI)}
    Fb = brg.bearing_forces(bearing_geometry(cfg.layout), torques_b, half_shaft_torque=R["T_half_shaft"] / 2,
                            axial_loads=axial)
    bearings = sorted(Fb)
    acc = Y[2 * nq + net.ns:]
    m = np.array(net.inertia)
    kinetic = 0.5 * np.sum(m[:, None] * w ** 2, axis=0)
    pe = sum(R[k] for k in net.rec_names if k.startswith("pe_"))
    E_st = kinetic + pe
    W_in = sum(acc[i] for i, k in enumerate(net.acc_names) if k in INPUT_ACCS)
    losses = sum(acc[i] for i, k in enumerate(net.acc_names) if k not in INPUT_ACCS)
    err = (E_st[-1] - E_st[0]) - (W_in[-1] - losses[-1])
    T_cl = np.stack([R["T_K1"], R["T_K2"]])
    C_cl = np.stack([R["C_K1"], R["C_K2"]])
    gear = engaged_gear(lay, mode, side, C_cl)
    change = np.flatnonzero(np.concatenate(([True], gear[1:] != gear[:-1])))
    seq = [str(g) for g in gear[change] if g]
    seq = [g for i, g in enumerate(seq) if i == 0 or g != seq[i - 1]]
    sim = float(run.t[-1] - run.t[0])
    return dict(
        t=run.t, speed=w[:NB], vehicle_speed=w[VEHICLE], sleeve=th[SLEEVE0:SLEEVE0 + 4] * 1e3, mode=mode, side=side,
        backlash_index=idx, clutch_slip=np.stack([w[D] - w[K1], w[D] - w[K2]]), clutch_torque=T_cl,
        clutch_capacity=C_cl,
        clutch_phase=run.z([o + C.ZC_PHASE for o in zc], np.int8),
        mesh_torque=T_gear, final_drive_torque=T_fd, engine_torque=R["T_engine"], half_shaft_torque=R["T_half_shaft"],
        tyre_force=R["F_tyre"], sync_axial_force=F_ax, cone_torque=np.stack([R[f"T_cone_{s + 1}"] for s in range(4)]),
        dog_torque=np.stack([R[f"T_dog_{s + 1}"] for s in range(4)]),
        fork_force=np.stack([R[f"F_fork_{s + 1}"] for s in range(4)]),
        bearing_names=bearings, bearing_force=np.stack([Fb[b] for b in bearings]), acc=acc, stored=E_st - E_st[0],
        energy_error=float(100 * abs(err) / max(abs(W_in[-1]), 1e-9)), events=run.events, stats=run.stats,
        gear=gear, sequence=seq, simulated_s=sim, wall_s=run.stats["wall_s"],
        engine_speed_max_rpm=float(np.max(w[E]) * 30 / math.pi))


def engaged_gear(lay: Layout, mode, side, capacity) -> np.ndarray:
    """The gear that carries the drive at each sample: its dogs engaged and its clutch the one with the
    larger transmissible torque (at least 1 N m); '' when none."""
    code = np.zeros(mode.shape[1], np.int8)
    a1, a2 = capacity[0], capacity[1]
    for g in range(len(GEARS)):
        s, sd = int(lay.sync[g]), int(lay.side[g])
        on = (mode[s] == C.DOG) & (side[s] == sd)
        carries = (a1 > a2) & (a1 > 1.0) if lay.primary[g] == P1 else (a2 > a1) & (a2 > 1.0)
        code[on & carries] = g + 1
    return np.array(("",) + GEARS)[code]


def run_dct(cfg: DCTStudy, runner: Runner | None = None) -> xr.Dataset:
    """One manoeuvre of one configuration (a Dataset with one ``variant``, "nominal")."""
    return run_dct_variants([("nominal", cfg)], runner)


def run_dct_variants(named: list[tuple[str, DCTStudy]], runner: Runner | None = None) -> xr.Dataset:
    """The ``[variants]`` of a dct config (drivetrain.variants): one task per variant on the runner's
    pool or Dask, the kernels compiled once before, every variant on the first one's time grid."""
    runner = default_runner(runner)
    cfg0 = named[0][1]
    grid = lambda c: (c.manoeuvre.t_end, c.solver.sample_ms, c.output.windows, c.output.outside_sample_ms)  # noqa: E731
    for name, c in named[1:]:
        if grid(c) != grid(cfg0):
            raise InputError(f"variants.{name}", "changes the output time grid (manoeuvre.t_end, solver.sample_ms, "
                             "output.windows or outside_sample_ms): dct variants share one")
    jit_s = warm_up() if any(c.solver.kernel == "compiled" for _, c in named) else 0.0
    if len(named) == 1:
        from ..parallel import progress_bar

        bar = progress_bar(disable=not runner.progress)
        with bar:
            task_id = bar.add_task("dct manoeuvre (simulated s)", total=cfg0.manoeuvre.t_end)
            outs = [run_variant(dict(cfg=cfg0, bar=lambda t: bar.update(task_id, completed=t)))]
    else:
        outs = runner.map(_task, [dict(cfg=c) for _, c in named], "dct variants")
    return to_dataset([c for _, c in named], [n for n, _ in named], outs, jit_s)


def to_dataset(cfgs: list[DCTStudy], names: list[str], outs: list[dict], jit_s: float) -> xr.Dataset:
    """The runs of the variants ``names`` (configs ``cfgs``) as one Dataset; the layout and the
    provenance are the first variant's, each variant's config in ``variant_inputs``."""
    cfg = cfgs[0]
    o0 = outs[0]
    t = o0["t"]
    st = lambda key: np.stack([o[key] for o in outs])  # noqa: E731
    coords = {"variant": ("variant", names), "time": ("time", t, {"units": "s"}), "body": ("body", list(BODY_NAMES)),
              "sync": ("sync", [1, 2, 3, 4], {"units": "1"}), "gear": ("gear", list(GEARS)),
              "clutch": ("clutch", ["K1", "K2"]), "shaft": ("shaft", ["SS", "SI"]),
              "bearing": ("bearing", o0["bearing_names"]), "axis": ("axis", ["x", "y", "z"]),
              "energy_term": ("energy_term", list(ACC_NAMES))}
    V, VT = ("variant",), ("variant", "time")
    ds = xr.Dataset(coords=coords)
    ds["window"] = (("time",), o0["window"], {"units": "1", "long_name": "output window index (-1: outside)"})
    ds["speed"] = (("variant", "body", "time"), st("speed"), {"units": "rad/s", "long_name": "body speeds (secondary side in its drive sense)"})
    ds["vehicle_speed"] = (VT, st("vehicle_speed"), {"units": "m/s"})
    ds["sleeve_position"] = (("variant", "sync", "time"), st("sleeve"), {"units": "mm"})
    ds["sync_phase"] = (("variant", "sync", "time"), st("mode"),
                        {"units": "1", "long_name": ", ".join(f"{i} {n}" for i, n in enumerate(C.SYNC_MODES)),
                         "flag_values": np.arange(len(C.SYNC_MODES), dtype=np.int8),
                         "flag_meanings": " ".join(C.SYNC_MODES)})
    ds["sync_side"] = (("variant", "sync", "time"), st("side"), {"units": "1", "long_name": "gear side engaged (+1/-1, 0 none)"})
    ds["backlash_index"] = (("variant", "sync", "time"), st("backlash_index"),
                            {"units": "1", "long_name": "dog position in the backlash: -1..1 across the play, beyond: contact deflection (Fig. 3.13)"})
    ds["clutch_slip"] = (("variant", "clutch", "time"), st("clutch_slip"), {"units": "rad/s"})
    ds["clutch_torque"] = (("variant", "clutch", "time"), st("clutch_torque"), {"units": "N m"})
    ds["clutch_capacity"] = (("variant", "clutch", "time"), st("clutch_capacity"), {"units": "N m", "long_name": "transmissible torque"})
    ds["clutch_phase"] = (("variant", "clutch", "time"), st("clutch_phase"),
                          {"units": "1", "flag_values": np.arange(len(C.CLUTCH_PHASES), dtype=np.int8),
                           "flag_meanings": " ".join(C.CLUTCH_PHASES)})
    ds["mesh_torque"] = (("variant", "gear", "time"), st("mesh_torque"), {"units": "N m", "long_name": "torque on each idle gear from its pinion"})
    ds["final_drive_torque"] = (("variant", "shaft", "time"), st("final_drive_torque"), {"units": "N m"})
    ds["engine_torque"] = (VT, st("engine_torque"), {"units": "N m"})
    ds["half_shaft_torque"] = (VT, st("half_shaft_torque"), {"units": "N m"})
    ds["tyre_force"] = (VT, st("tyre_force"), {"units": "N"})
    ds["sync_axial_force"] = (("variant", "sync", "time"), st("sync_axial_force"), {"units": "N", "long_name": "axial force of the synchroniser on its shaft (+x)"})
    ds["cone_torque"] = (("variant", "sync", "time"), st("cone_torque"), {"units": "N m", "long_name": "cone torque on the gear being synchronised (Eq. 3.4)"})
    ds["dog_torque"] = (("variant", "sync", "time"), st("dog_torque"), {"units": "N m"})
    ds["fork_force"] = (("variant", "sync", "time"), st("fork_force"), {"units": "N"})
    ds["bearing_force"] = (("variant", "bearing", "axis", "time"), st("bearing_force"), {"units": "N"})
    ds["energy"] = (("variant", "energy_term", "time"), st("acc"), {"units": "J", "long_name": "energy supplied (engine, fork) or dissipated"})
    ds["stored_energy"] = (VT, st("stored"), {"units": "J", "long_name": "kinetic + elastic, change from t = 0"})
    ds["energy_balance_error_percent"] = (V, np.array([o["energy_error"] for o in outs]), {"units": "%"})
    ds["gear_engaged"] = (VT, st("gear"), {"long_name": "gear carrying the drive ('' none)"})
    ds["engine_speed_max_rpm"] = (V, np.array([o["engine_speed_max_rpm"] for o in outs]), {"units": "rpm"})
    ds["simulated_time"] = (V, np.array([o["simulated_s"] for o in outs]), {"units": "s"})
    ds["wall_time"] = (V, np.array([o["wall_s"] for o in outs]), {"units": "s", "long_name": "integration wall time"})
    ds["real_time_factor"] = (V, ds.wall_time.values / ds.simulated_time.values, {"units": "1"})
    for key in ("nfev", "njev", "nlu", "steps", "restarts"):
        ds[f"solver_{key}"] = (V, np.array([o["stats"].get(key, 0) for o in outs], np.int64), {"units": "1"})
    # events, padded to the longest list
    n_ev = max(len(o["events"]) for o in outs)
    ev_t = np.full((len(outs), n_ev), np.nan)
    ev_kind = np.full((len(outs), n_ev), "", dtype=object)
    ev_name = np.full((len(outs), n_ev), "", dtype=object)
    ev_gear = np.full((len(outs), n_ev), "", dtype=object)
    ev_unit = np.zeros((len(outs), n_ev), np.int8)
    ev_off = np.full((len(outs), n_ev), np.nan)
    for i, o in enumerate(outs):
        for k, e in enumerate(o["events"]):
            ev_t[i, k], ev_kind[i, k], ev_name[i, k], ev_unit[i, k] = e["t"], e["kind"], e["name"], e["unit"]
            ev_gear[i, k] = e.get("gear", "")
            ev_off[i, k] = e.get("offset", np.nan)
    ds = ds.assign_coords(event=("event", np.arange(n_ev), {"units": "1"}))
    ds["event_time"] = (("variant", "event"), ev_t, {"units": "s"})
    ds["event_kind"] = (("variant", "event"), ev_kind.astype(str), {"long_name": "sync or clutch"})
    ds["event_unit"] = (("variant", "event"), ev_unit, {"units": "1", "long_name": "synchroniser 1-4 or clutch 1-2"})
    ds["event_name"] = (("variant", "event"), ev_name.astype(str))
    ds["event_gear"] = (("variant", "event"), ev_gear.astype(str))
    ds["event_offset"] = (("variant", "event"), ev_off, {"units": "rad", "long_name": "dog offset at contact (second bump)"})
    # layout, indexed by variant and gear (a variant may change a ratio or where a gear sits)
    Ls = [c.layout for c in cfgs]
    VG = ("variant", "gear")
    ds["gear_ratio"] = (VG, np.array([[L.gears[g].ratio for g in GEARS] for L in Ls]), {"units": "1"})
    ds["overall_ratio"] = (VG, np.array([build_layout(L).ratios for L in Ls]), {"units": "1", "long_name": "engine / wheel speed"})
    ds["gear_shaft"] = (VG, np.array([[L.gears[g].shaft for g in GEARS] for L in Ls]))
    ds["gear_sync"] = (VG, np.array([[L.gears[g].sync for g in GEARS] for L in Ls], np.int8), {"units": "1"})
    ds["gear_side"] = (VG, np.array([[L.gears[g].side for g in GEARS] for L in Ls], np.int8), {"units": "1"})
    ds["gear_clutch"] = (VG, np.array([["K1" if clutch_of(g) == 0 else "K2" for g in GEARS] for _ in Ls]))
    n_shift = max([len(o["sequence"]) for o in outs] + [len(o0["commanded"]), 1])
    ds["gear_sequence"] = (("variant", "shift"), _pad([o["sequence"] for o in outs], n_shift),
                           {"long_name": "gears in the order they carried the drive ('' pads)"})
    ds["commanded_sequence"] = (("shift",), _pad([o0["commanded"]], n_shift)[0])
    ds["variant_inputs"] = results.variant_inputs([results.inputs_json(c.model_dump(mode="json")) for c in cfgs])
    ds.attrs.update(title=cfg.title, jit_compile_s=float(jit_s), samples=int(t.size), kernel=cfg.solver.kernel)
    return results.stamp(ds, study="dct", inputs=cfg.model_dump(mode="json"))


def _pad(seqs: list[list[str]], n: int) -> np.ndarray:
    return np.array([list(s) + [""] * (n - len(s)) for s in seqs], dtype=str)


#: the unit of each headline number of summary_dct ("" text, "1" a pure number; nested entries: the
#: unit of their values); the report's unit column and summary.json's "units"
SUMMARY_UNITS = {"simulated_time_s": "s", "wall_time_s": "s", "real_time_factor": "1", "gear_sequence": "",
                 "energy_balance_error_percent": "%", "max_vehicle_speed_kmh": "km/h", "engine_speed_max_rpm": "rpm",
                 "jit_compile_s": "s", "samples": "1"}


def summary_dct(ds: xr.Dataset) -> dict:
    """Headline numbers of the first variant (the nominal one), and of every variant of a batch."""
    def one(v) -> dict:
        d = ds.sel(variant=v)
        return dict(simulated_time_s=float(d.simulated_time), wall_time_s=float(d.wall_time),
                    real_time_factor=float(d.real_time_factor),
                    gear_sequence=[g for g in d.gear_sequence.values.tolist() if g],
                    energy_balance_error_percent=float(d.energy_balance_error_percent),
                    max_vehicle_speed_kmh=float(d.vehicle_speed.max()) * 3.6,
                    engine_speed_max_rpm=float(d.engine_speed_max_rpm))
    names = [str(v) for v in ds.variant.values]
    out = one(names[0])
    out.update(jit_compile_s=float(ds.attrs["jit_compile_s"]), samples=int(ds.attrs["samples"]))
    if len(names) > 1:
        out["variants"] = {v: one(v) for v in names}
    return out
