"""Configuration of the ``dct`` study (pydantic models, every default the value of
examples/dct_sedan.toml, where each one carries its source or rationale)."""
from __future__ import annotations

import math
import re
from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from ..config import InputPath, StrictModel, dataclass_model
from ..errors import InputError
from . import bearings as brg
from .control import ControlParams
from .driveline import RESERVED_NAMES
from .synchroniser import SynchroniserParams

SAMPLE_MS_MIN = 1.0 / 25.6     # 25.6 kHz


NAME = r"^[A-Za-z][A-Za-z0-9_]{0,15}$"
BEARING_NAME = r"^[A-Za-z][A-Za-z0-9]{0,7}$"


class GearConfig(StrictModel):
    """One gear pair: a pinion fixed on a primary shaft, an idle gear on an output shaft that a
    synchroniser sleeve couples to its hub."""

    ratio: float = Field(ge=0.1, le=20, description="wheel/pinion teeth ratio of the gear pair")
    r_pinion_mm: float = Field(gt=0, le=500)
    r_wheel_mm: float = Field(gt=0, le=500)
    input: Literal["PS1", "PS2"] | None = Field(None, description="primary shaft (PS1 on clutch K1, PS2 on K2); "
                                                "default: odd gears and R on PS1, even gears on PS2 (§3.2)")
    shaft: str = Field(description="the output shaft (a name of layout.shafts) that carries the idle gear")
    sync: int = Field(ge=1, le=8, description="synchroniser sleeve (and its fork and actuator) 1..N")
    side: Literal[1, -1]
    x_mm: float = Field(ge=0, le=1000, description="axial position on both shafts from their left bearings")
    reverse: bool | None = Field(None, description="an idler reverses the sense of turning; default: gear R")
    inertia: float = Field(0.001, gt=0, le=100, description="idle gear with its blocker ring, kg m^2")


class OutputShaftConfig(StrictModel):
    """An output (secondary) shaft: the idle gears and synchroniser hubs on it, a final-drive pinion
    meshing with the differential's crown, two bearings."""

    centre_distance_mm: float = Field(gt=0, le=1000, description="from the primary shafts' centre")
    angle_deg: float = Field(0.0, ge=-360, le=360, description="direction of its centre from the primary shafts' "
                             "centre, from +Y (Fig. 3.6)")
    final_drive_pinion_mm: float = Field(gt=0, le=1000, description="pitch radius")
    final_drive_x_mm: float = Field(20.0, ge=0, le=1000, description="final-drive pinion from its left bearing")
    crown_x_mm: float = Field(40.0, ge=0, le=1000, description="that mesh on the crown, from the differential's left bearing")
    span_mm: float = Field(200.0, gt=0, le=2000, description="between its two bearings")
    bearings: tuple[str, str] = Field(description="names of its left (x = 0) and right bearing")
    inertia: float = Field(gt=0, le=100, description="shaft with hubs, sleeves' rotating part and final-drive pinion, kg m^2")


class InputShaftConfig(StrictModel):
    """The two coaxial primary shafts, carried by one pair of bearings."""

    span_mm: float = Field(220.0, gt=0, le=2000)
    bearings: tuple[str, str] = ("E", "F")


class DifferentialConfig(StrictModel):
    crown_mm: float = Field(gt=0, le=1000, description="pitch radius of the crown")
    span_mm: float = Field(160.0, gt=0, le=2000)
    bearings: tuple[str, str] = ("G", "H")
    angle_deg: float | None = Field(None, ge=-360, le=360, description="with one output shaft: direction of the "
                                    "differential centre from that shaft's centre, from +Y; with two it sits where "
                                    "the crown meshes with both final-drive pinions")
    bevel_pitch_radius_mm: float = Field(30.0, gt=0, le=1000)
    bevel_cone_angle_deg: float = Field(30.0, gt=0, lt=90)


class LayoutConfig(StrictModel):
    """The gearbox as data (§3.2, Fig. 3.1 and 3.6): forward gears "1".."N" (2..10) and optionally
    "R", one or two output shafts, synchroniser sleeves 1..M with one or two gears each, named bearings."""

    input: InputShaftConfig = InputShaftConfig()
    shafts: dict[str, OutputShaftConfig] = Field(min_length=1, max_length=2)
    differential: DifferentialConfig
    pressure_angle_deg: float = Field(20.0, gt=0, lt=45)
    helix_angle_deg: float = Field(25.0, ge=0, lt=45)
    gears: dict[str, GearConfig]

    @property
    def gear_names(self) -> tuple[str, ...]:
        """Forward gears in order, then R."""
        fwd = sorted((g for g in self.gears if g != "R"), key=int)
        return tuple(fwd) + (("R",) if "R" in self.gears else ())

    @property
    def n_sleeves(self) -> int:
        return max(g.sync for g in self.gears.values())

    def primary(self, name: str) -> str:
        g = self.gears[name]
        return g.input or ("PS1" if name == "R" or int(name) % 2 else "PS2")

    def is_reverse(self, name: str) -> bool:
        g = self.gears[name]
        return name == "R" if g.reverse is None else g.reverse

    def bearing_names(self) -> list[str]:
        names = list(self.input.bearings) + [b for s in self.shafts.values() for b in s.bearings]
        return names + list(self.differential.bearings)

    @model_validator(mode="after")
    def _check(self):
        for name in self.shafts:
            if not re.match(NAME, name) or name in RESERVED_NAMES or name.startswith(("gear_", "sleeve_")):
                raise InputError(f"shafts.{name}", "an output shaft's name must be a letter and up to 15 letters, "
                                 f"digits or _, not gear_... or sleeve_..., and not one of {', '.join(RESERVED_NAMES)}")
        bearings = self.bearing_names()
        for b in bearings:
            if not re.match(BEARING_NAME, b):
                raise InputError("bearings", f"bearing name '{b}' must be a letter and up to 7 letters or digits")
        dup = sorted({b for b in bearings if bearings.count(b) > 1})
        if dup:
            raise InputError("bearings", f"bearing {dup[0]} is named twice")
        fwd = [g for g in self.gears if g != "R"]
        if not all(g.isdigit() for g in fwd) or sorted(map(int, fwd)) != list(range(1, len(fwd) + 1)) \
                or not 2 <= len(fwd) <= 10:
            raise InputError("gears", "needs forward gears named 1, 2, .. N (N from 2 to 10) and optionally R, "
                             f"got {', '.join(self.gears)}")
        if len(self.shafts) == 1 and self.differential.angle_deg is None:
            raise InputError("differential.angle_deg", "with one output shaft, give the direction of the "
                             "differential from it (deg from +Y)")
        if len(self.shafts) == 2 and self.differential.angle_deg is not None:
            raise InputError("differential.angle_deg", "with two output shafts the differential sits where the crown "
                             "meshes with both final-drive pinions: leave angle_deg out")
        seen = {}
        for name, g in self.gears.items():
            if g.shaft not in self.shafts:
                raise InputError(f"gears.{name}.shaft", f"'{g.shaft}' is not an output shaft (have {', '.join(self.shafts)})")
            if abs(g.r_wheel_mm / g.r_pinion_mm - g.ratio) > 5e-3 * g.ratio:
                raise InputError(f"gears.{name}.ratio", f"{g.ratio} does not match r_wheel/r_pinion = "
                                                               f"{g.r_wheel_mm / g.r_pinion_mm:.4f}")
            a = self.shafts[g.shaft].centre_distance_mm
            if abs(g.r_pinion_mm + g.r_wheel_mm - a) > 0.05:
                raise InputError(f"gears.{name}", f"r_pinion + r_wheel = {g.r_pinion_mm + g.r_wheel_mm:.2f} mm "
                                                         f"must equal the {g.shaft} centre distance {a} mm")
            key = (g.sync, g.side)
            if key in seen:
                raise InputError(f"gears.{name}.side", f"synchroniser {g.sync} side {g.side} already engages gear {seen[key]}")
            seen[key] = name
        for s in range(1, self.n_sleeves + 1):
            on = [n for n, g in self.gears.items() if g.sync == s]
            if not on:
                raise InputError("gears", f"synchroniser sleeves must be numbered 1..{self.n_sleeves}: no gear "
                                 f"on sleeve {s}")
            if len({self.gears[n].shaft for n in on}) > 1:
                raise InputError("gears", f"synchroniser {s} has gears on two output shafts ({', '.join(on)})")
        names = self.gear_names
        fwd = [self.overall_ratio(g) for g in names if g != "R"]
        if np.any(np.diff(fwd) >= 0):
            raise InputError("gears", "overall ratios must fall from 1st to the top gear, got "
                             + ", ".join(f"{r:.3f}" for r in fwd))
        for a, b in zip(names[:len(fwd) - 1], names[1:len(fwd)]):
            if self.primary(a) == self.primary(b):
                raise InputError(f"gears.{b}.input", f"gears {a} and {b} are both on {self.primary(a)}: a DCT "
                                 "puts consecutive gears on different clutches (§3.2)")
            if self.gears[a].sync == self.gears[b].sync:
                raise InputError(f"gears.{b}.sync", f"gears {a} and {b} are both on sleeve {self.gears[a].sync}: "
                                 "the next gear is pre-selected while the last one still carries the drive (§3.2)")
        self.geometry()               # the bearing geometry's checks (gears inside the bearings, the crown fits)
        return self

    def final_drive(self, shaft: str) -> float:
        return self.differential.crown_mm / self.shafts[shaft].final_drive_pinion_mm

    def geometry(self) -> brg.GearboxGeometry:
        """The bearing geometry (Fig. 3.6): the primary shafts' centre at the origin, each output shaft
        at its centre distance and angle, the differential where its crown meshes with the final-drive
        pinions (with one output shaft: at ``differential.angle_deg`` from it); one mesh per gear (a
        reverse idler is folded into a direct primary-output mesh) and one per final drive."""
        def at(a_mm, ang, origin=(0.0, 0.0)):
            return np.asarray(origin) + np.array([math.cos(math.radians(ang)), math.sin(math.radians(ang))]) * a_mm * 1e-3

        D = self.differential
        centres = {n: at(s.centre_distance_mm, s.angle_deg) for n, s in self.shafts.items()}
        R = {n: (s.final_drive_pinion_mm + D.crown_mm) * 1e-3 for n, s in self.shafts.items()}
        names = list(self.shafts)
        if len(names) == 1:
            c_d = at(R[names[0]] * 1e3, D.angle_deg, centres[names[0]])
        else:
            c1, c2 = centres[names[0]], centres[names[1]]
            d = float(np.hypot(*(c2 - c1)))
            a = (R[names[0]] ** 2 - R[names[1]] ** 2 + d ** 2) / (2 * d)
            if R[names[0]] ** 2 - a ** 2 <= 0:
                raise InputError("differential.crown_mm", "the crown cannot mesh with both final-drive pinions "
                                 "at these centre distances")
            h = math.sqrt(R[names[0]] ** 2 - a ** 2)
            u = (c2 - c1) / d
            c_d = c1 + a * u - h * np.array([u[1], -u[0]])
        shafts = {"PS": brg.Shaft("PS", tuple(self.input.bearings), self.input.span_mm * 1e-3, (0.0, 0.0))}
        for n, s in self.shafts.items():
            shafts[n] = brg.Shaft(n, tuple(s.bearings), s.span_mm * 1e-3, tuple(centres[n]))
        shafts["differential"] = brg.Shaft("differential", tuple(D.bearings), D.span_mm * 1e-3, tuple(c_d))
        pa, ha = math.radians(self.pressure_angle_deg), math.radians(self.helix_angle_deg)
        meshes = [brg.Mesh(g, "PS", self.gears[g].shaft, self.gears[g].r_pinion_mm * 1e-3, self.gears[g].r_wheel_mm * 1e-3,
                           self.gears[g].x_mm * 1e-3, self.gears[g].x_mm * 1e-3, pa, ha) for g in self.gear_names]
        meshes += [brg.Mesh(f"fd_{n}", n, "differential", s.final_drive_pinion_mm * 1e-3, D.crown_mm * 1e-3,
                            s.final_drive_x_mm * 1e-3, s.crown_x_mm * 1e-3, pa, ha, hand_b=-1)
                   for n, s in self.shafts.items()]
        try:
            return brg.GearboxGeometry(shafts, meshes, differential="differential",
                                       bevel=brg.Bevel(D.bevel_pitch_radius_mm * 1e-3, pa,
                                                       math.radians(D.bevel_cone_angle_deg)),
                                       centre_tolerance=5e-4)
        except InputError as exc:     # name the config table of the mesh
            mesh = exc.field.removeprefix("meshes.")
            where = f"shafts.{mesh[3:]}" if mesh.startswith("fd_") else f"gears.{mesh}"
            raise InputError(where, exc.message) from None

    def overall_ratio(self, name: str) -> float:
        """Engine / wheel speed in gear ``name`` (positive; the reverse gear turns the wheels backwards)."""
        g = self.gears[name]
        return g.ratio * self.final_drive(g.shaft)


class InertiaConfig(StrictModel):
    """Inertias (kg m^2), each at most 100 (ten times a heavy-truck flywheel; the wheels 1000); the
    idle gears' and output shafts' are in their layout tables."""
    engine: float = Field(0.13, gt=0, le=100, description="engine + DMF primary mass, kg m^2")
    drum: float = Field(0.07, gt=0, le=100, description="DMF secondary mass + clutch drum")
    disc_K1: float = Field(0.005, gt=0, le=100)
    disc_K2: float = Field(0.005, gt=0, le=100)
    PS1: float = Field(0.0023, gt=0, le=100)
    PS2: float = Field(0.0009, gt=0, le=100)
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
    clutch_drag: float = Field(0.0, ge=0, le=10, description="N m s/rad: viscous drag of an open wet clutch "
                               "(oil shear between its plates, drum to disc); 0 for a dry clutch")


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

    @property
    def driven_load(self) -> float:
        """N, the load on the two driven (front) wheels together."""
        return self.front_load_share * self.mass * 9.81


class TyreConfig(StrictModel):
    C: float = Field(1.685, gt=0, le=3, description="Pacejka shape factor (about 1.3-1.9)")
    D: tuple[float, float] = (1.21, -0.037)
    BCD: tuple[float, float, float] = (21.51, -0.163, 0.245)
    E: tuple[float, float, float] = (0.344, 0.095, -0.02)
    relaxation_length: float = Field(0.2, ge=0.01, le=5, description="m")

    def coefficients(self, Fz: float) -> tuple[float, float, float, float]:
        """Pacejka's B, C, D (N) and E of the driven axle at its load Fz (N, two wheels): the '89 forms
        mu = D1 + D2 fz, BCD = 2 (B1 fz + B2 fz^2) exp(-B3 fz) kN, E = E1 + E2 fz + E3 fz^2 (fz in kN per
        wheel). Refused (at load: DCTStudy checks it) unless D > 0, BCD > 0 and E <= 1 (above 1 the
        force would turn back before its peak)."""
        fz = Fz / 2 / 1000.0
        D = (self.D[0] + self.D[1] * fz) * Fz
        BCD = 2 * 1000.0 * (self.BCD[0] * fz + self.BCD[1] * fz ** 2) * math.exp(-self.BCD[2] * fz)
        E = self.E[0] + self.E[1] * fz + self.E[2] * fz ** 2
        if not (D > 0 and BCD > 0):
            raise InputError("tyre", f"the Pacejka coefficients give a non-positive peak force or slip stiffness "
                             f"at the wheel load ({D:.4g} N, {BCD:.4g} N)")
        if E > 1.0:
            raise InputError("tyre.E", f"gives a curvature factor E = {E:.4g} at the wheel load; Pacejka's E must "
                             "be at most 1")
        return BCD / (self.C * D), self.C, D, E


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
        self.tyre.coefficients(self.vehicle.driven_load)
        if self.manoeuvre.inputs is None:
            missing = [g for g in ("1", "2", "3", "4") if g not in self.layout.gears]
            if missing:
                raise InputError("layout.gears", f"the generated manoeuvre (§3.5: 1-2-3-4-3-2-1) needs gears 1 to 4; "
                                 f"missing {', '.join(missing)} (or give manoeuvre.inputs)")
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
