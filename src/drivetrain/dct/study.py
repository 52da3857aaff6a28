"""The ``dct`` study: a sequence of gearshifts of a 7-speed dry DCT in a mid-size sedan (thesis §3.5).

run_dct(config) -> xarray.Dataset (shaft speeds, gear engaged, clutch slips, sleeve positions and
synchroniser phases, backlash indices, mesh torques, bearing forces, vehicle speed, energy account);
summary_dct(ds) -> the headline numbers. Every default below is the value of examples/dct_sedan.toml,
where each one carries its source or rationale.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import Field, model_validator

from .. import results
from ..config import StrictModel
from ..errors import InputError
from . import bearings as brg
from .driveline import (BODY_NAMES, D, DIFF, DOG, END, G0, GEARS, K1, K2, NB, P1, P2, SI, SS, SYNC_MODES, WHEEL, DCTModel,
                        Layout, Params, SyncState, simulate)
from .inputs import ManoeuvreInputs, read_inputs, thesis_manoeuvre
from .synchroniser import SynchroniserParams


class GearConfig(StrictModel):
    ratio: float = Field(gt=0, description="wheel/pinion teeth ratio of the gear pair")
    r_pinion_mm: float = Field(gt=0)
    r_wheel_mm: float = Field(gt=0)
    shaft: Literal["SS", "SI"]
    sync: int = Field(ge=1, le=4, description="synchroniser (fork) 1..4")
    side: Literal[1, -1]
    inertia: float = Field(0.001, gt=0, description="idle gear, kg m^2")
    x_mm: float = Field(ge=0, description="axial position on both shafts from their left bearings")


class LayoutConfig(StrictModel):
    centre_distance_SS_mm: float = Field(gt=0, description="PS to upper secondary shaft")
    centre_distance_SI_mm: float = Field(gt=0, description="PS to lower secondary shaft")
    angle_SS_deg: float = Field(100.0, description="direction of the SS centre from the PS centre, from +Y")
    angle_SI_deg: float = Field(-20.0)
    final_drive_pinion_SS_mm: float = Field(gt=0)
    final_drive_pinion_SI_mm: float = Field(gt=0)
    crown_mm: float = Field(gt=0)
    final_drive_x_mm: tuple[float, float] = (20.0, 20.0)
    differential_x_mm: tuple[float, float] = (40.0, 120.0)
    spans_mm: dict[str, float] = Field(default_factory=lambda: {"PS": 220.0, "SS": 200.0, "SI": 200.0, "D": 160.0})
    pressure_angle_deg: float = Field(20.0, gt=0, lt=45)
    helix_angle_deg: float = Field(25.0, ge=0, lt=45)
    bevel_pitch_radius_mm: float = Field(30.0, gt=0)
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
        return self

    def final_drive(self, shaft: str) -> float:
        r = self.final_drive_pinion_SS_mm if shaft == "SS" else self.final_drive_pinion_SI_mm
        return self.crown_mm / r

    def overall_ratio(self, name: str) -> float:
        g = self.gears[name]
        return g.ratio * self.final_drive(g.shaft)


class InertiaConfig(StrictModel):
    engine: float = Field(0.13, gt=0, description="engine + DMF primary mass, kg m^2")
    drum: float = Field(0.07, gt=0, description="DMF secondary mass + clutch drum")
    disc_K1: float = Field(0.005, gt=0)
    disc_K2: float = Field(0.005, gt=0)
    PS1: float = Field(0.0023, gt=0)
    PS2: float = Field(0.0009, gt=0)
    SS: float = Field(0.004, gt=0)
    SI: float = Field(0.004, gt=0)
    differential: float = Field(0.02, gt=0)
    wheels: float = Field(1.02, gt=0, description="both driven wheels with the half-shaft ends")


class StiffnessConfig(StrictModel):
    dmf_Nm_per_deg: float = Field(15.0, gt=0)
    dmf_speed_stiffening: float = Field(2e-6, ge=0, description="k = k0 (1 + a w^2), a in (rad/s)^-2")
    dmf_damping: float = Field(2.0, ge=0, description="N m s/rad")
    spline: float = Field(1.0e4, gt=0, description="N m/rad")
    spline_damping: float = Field(1.0, ge=0)
    spline_clearance_deg: float = Field(0.5, ge=0, description="total angular play")
    mesh: float = Field(2.0e8, gt=0, description="N/m along the line of action")
    mesh_damping: float = Field(700.0, ge=0, description="N s/m")
    mesh_backlash_mm: float = Field(0.1, ge=0, description="total play along the line of action")
    final_drive: float = Field(3.0e8, gt=0)
    final_drive_damping: float = Field(1000.0, ge=0)
    final_drive_backlash_mm: float = Field(0.14, ge=0)
    half_shafts: float = Field(1.6e4, gt=0, description="both in parallel, N m/rad")
    half_shaft_damping: float = Field(20.0, ge=0)
    dog: float = Field(5.0e4, gt=0, description="sleeve-gear dogs, N m/rad")
    dog_damping: float = Field(20.0, ge=0)


class LossConfig(StrictModel):
    bearing_torque: float = Field(0.2, ge=0, description="constant loss per shaft (absolute bearings), N m")
    gear_drag: float = Field(1e-4, ge=0, description="idle-gear churning, N m s/rad")
    gear_drag_torque: float = Field(0.1, ge=0, description="idle-gear needle bearing, N m")


class VehicleConfig(StrictModel):
    mass: float = Field(1600.0, gt=0)
    wheel_radius: float = Field(0.312, gt=0)
    frontal_area: float = Field(2.2, gt=0)
    cx: float = Field(0.30, ge=0)
    rho_air: float = Field(1.2, gt=0)
    viscous: float = Field(2.0, ge=0, description="c of Eq. 3.1, N s/m")
    rolling_resistance: float = Field(0.012, ge=0)
    slope_percent: float = Field(0.0, ge=-30, le=30)
    front_load_share: float = Field(0.6, gt=0, lt=1)


class TyreConfig(StrictModel):
    C: float = Field(1.685, gt=0)
    D: tuple[float, float] = (1.21, -0.037)
    BCD: tuple[float, float, float] = (21.51, -0.163, 0.245)
    E: tuple[float, float, float] = (0.344, 0.095, -0.02)
    relaxation_length: float = Field(0.2, gt=0, description="m")


class BrakeConfig(StrictModel):
    gain: float = Field(1.0, gt=0, description="g of Eq. 3.12")
    mu: float = Field(0.4, gt=0)
    surfaces: int = Field(2, ge=1)
    piston_area_front_m2: float = Field(1.96e-3, gt=0)
    radius_front: float = Field(0.11, gt=0)
    piston_area_rear_m2: float = Field(1.1e-3, ge=0)
    radius_rear: float = Field(0.09, gt=0)


class EngineConfig(StrictModel):
    idle_rpm: float = Field(800.0, gt=0)
    idle_gain: float = Field(5.0, ge=0, description="N m s/rad, idle governor")
    torque_max: float = Field(250.0, gt=0, description="N m, for the generated manoeuvre")


class ManoeuvreConfig(StrictModel):
    inputs: str | None = Field(None, description="CSV/TDMS time histories; none: the §3.5 run is generated")
    pedal: float = Field(0.2, gt=0, le=1)
    brake_bar: float = Field(8.0, ge=0)
    t_end: float = Field(28.0, gt=0, description="s")


class SolverConfig(StrictModel):
    rtol: float = Field(1e-4, gt=0, lt=1e-2)
    max_step_ms: float = Field(2.0, gt=0)
    clutch_w_tol: float = Field(0.05, gt=0, description="rad/s, friction regularisation of clutches and bearings")
    cone_w_tol: float = Field(0.05, gt=0)
    sample_ms: float = Field(2.0, gt=0)


class DCTStudy(StrictModel):
    study: Literal["dct"] = "dct"
    title: str = ""
    layout: LayoutConfig
    inertia: InertiaConfig = InertiaConfig()
    stiffness: StiffnessConfig = StiffnessConfig()
    losses: LossConfig = LossConfig()
    vehicle: VehicleConfig = VehicleConfig()
    tyre: TyreConfig = TyreConfig()
    brakes: BrakeConfig = BrakeConfig()
    engine: EngineConfig = EngineConfig()
    synchroniser: dict = Field(default_factory=dict, description="fields of SynchroniserParams")
    manoeuvre: ManoeuvreConfig = ManoeuvreConfig()
    solver: SolverConfig = SolverConfig()


# ---------------------------------------------------------------------------------------------------
def build_layout(L: LayoutConfig) -> Layout:
    gs = [L.gears[g] for g in GEARS]
    return Layout(
        r_pinion=np.array([g.r_pinion_mm for g in gs]) * 1e-3, r_wheel=np.array([g.r_wheel_mm for g in gs]) * 1e-3,
        primary=np.array([P1 if name in "1357" else P2 for name in GEARS[:7]] + [P1]),
        secondary=np.array([SS if g.shaft == "SS" else SI for g in gs]),
        sync=np.array([g.sync - 1 for g in gs]), side=np.array([g.side for g in gs]),
        direction=np.array([1.0] * 7 + [-1.0]),
        r_fd_pinion=(L.final_drive_pinion_SS_mm * 1e-3, L.final_drive_pinion_SI_mm * 1e-3), r_crown=L.crown_mm * 1e-3)


def build_params(cfg: DCTStudy) -> Params:
    I, S, V, T = cfg.inertia, cfg.stiffness, cfg.vehicle, cfg.tyre
    try:
        sp = SynchroniserParams(**cfg.synchroniser)
    except TypeError as exc:
        raise InputError("synchroniser", str(exc).replace("__init__() ", "")) from None
    J = np.zeros(NB)
    J[:6] = [I.engine, I.drum, I.disc_K1, I.disc_K2, I.PS1, I.PS2]
    J[G0:G0 + 8] = [cfg.layout.gears[g].inertia for g in GEARS]
    J[SS], J[SI], J[DIFF], J[WHEEL] = I.SS, I.SI, I.differential, I.wheels
    loss = np.zeros(NB)
    loss[[P1, P2, SS, SI, DIFF]] = cfg.losses.bearing_torque
    Fz = V.front_load_share * V.mass * 9.81           # two driven wheels
    fz = Fz / 2 / 1000.0                               # kN per wheel (Pacejka '89 units)
    mu = T.D[0] + T.D[1] * fz
    D2 = mu * Fz
    BCD = 2 * 1000.0 * (T.BCD[0] * fz + T.BCD[1] * fz ** 2) * math.exp(-T.BCD[2] * fz)
    E_ = T.E[0] + T.E[1] * fz + T.E[2] * fz ** 2
    B = cfg.brakes
    return Params(
        J=J, layout=build_layout(cfg.layout), dmf_k0=math.degrees(S.dmf_Nm_per_deg), dmf_k_speed=S.dmf_speed_stiffening,
        dmf_c=S.dmf_damping, clutch_w_tol=cfg.solver.clutch_w_tol, spline_k=S.spline, spline_c=S.spline_damping,
        spline_clearance=math.radians(S.spline_clearance_deg) / 2, mesh_k=S.mesh, mesh_c=S.mesh_damping,
        mesh_backlash=S.mesh_backlash_mm * 1e-3 / 2, fd_k=S.final_drive, fd_c=S.final_drive_damping,
        fd_backlash=S.final_drive_backlash_mm * 1e-3 / 2, hs_k=S.half_shafts, hs_c=S.half_shaft_damping,
        bearing_loss=loss, gear_drag=cfg.losses.gear_drag, gear_drag_torque=cfg.losses.gear_drag_torque, sync=sp, dog_k=S.dog, dog_c=S.dog_damping,
        cone_stick_w_tol=cfg.solver.cone_w_tol, mass=V.mass, wheel_radius=V.wheel_radius, Fz_driven=Fz,
        tyre_B=BCD / (T.C * D2), tyre_C=T.C, tyre_D=D2, tyre_E=E_, relaxation_length=T.relaxation_length,
        rolling_resistance=V.rolling_resistance, rho_air=V.rho_air, frontal_area=V.frontal_area, cx=V.cx,
        viscous=V.viscous, slope_percent=V.slope_percent, brake_gain=B.gain,
        brake_k_front=2 * B.mu * B.surfaces * B.piston_area_front_m2 * B.radius_front,
        brake_k_rear=2 * B.mu * B.surfaces * B.piston_area_rear_m2 * B.radius_rear, brake_w_tol=cfg.solver.clutch_w_tol,
        idle_speed=cfg.engine.idle_rpm * math.pi / 30, idle_gain=cfg.engine.idle_gain)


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


def initial_state(model: DCTModel, first_gear: str = "1", vehicle_speed: float = 0.0) -> np.ndarray:
    """First gear engaged (its sleeve at the end stop), both clutches open, the engine at idle, the
    vehicle at rest (§3.5: "starts with the first gear engaged and both clutches open"). With a
    ``vehicle_speed`` (m/s) the driveline turns with it through the engaged gear, and the engine, drum
    and the engaged side's disc turn with its primary shaft (a locked clutch)."""
    p = model.p
    y = np.zeros(model.n)
    y[NB + 0] = y[NB + D] = p.idle_speed
    if vehicle_speed:
        lay = p.layout
        g = GEARS.index(first_gear)
        w = np.zeros(NB)
        w[WHEEL] = w[DIFF] = vehicle_speed / p.wheel_radius
        for shaft, r in zip((SS, SI), lay.r_fd_pinion):
            w[shaft] = w[DIFF] * lay.r_crown / r
        w[G0 + g] = w[lay.secondary[g]]
        prim = lay.primary[g]
        w[prim] = w[G0 + g] * lay.direction[g] * lay.r_wheel[g] / lay.r_pinion[g]
        for i in range(8):
            if i != g:
                w[G0 + i] = w[lay.primary[i]] * lay.r_pinion[i] / (lay.direction[i] * lay.r_wheel[i])
        disc = K1 if prim == P1 else K2
        w[disc] = w[prim]
        w[0] = w[D] = w[prim]
        y[NB:2 * NB] = w
        y[2 * NB + 8] = vehicle_speed
    g = GEARS.index(first_gear)
    s, side = int(p.layout.sync[g]), int(p.layout.side[g])
    # every clearance on its drive flank, as the drag torques leave a gearbox at rest (no start-up rattle)
    lay = p.layout
    th = np.zeros(NB)
    th[P1] = th[K1] - p.spline_clearance
    th[P2] = th[K2] - p.spline_clearance
    for i in range(8):
        th[G0 + i] = (lay.r_pinion[i] * th[lay.primary[i]] - p.mesh_backlash) / (lay.direction[i] * lay.r_wheel[i])
    hub = model.hub[s]
    th[hub] = th[G0 + g] - model.dog_half
    other = SI if hub == SS else SS
    r_fd = dict(zip((SS, SI), lay.r_fd_pinion))
    th[DIFF] = (r_fd[hub] * th[hub] - p.fd_backlash) / lay.r_crown
    th[other] = (lay.r_crown * th[DIFF] - p.fd_backlash) / r_fd[other]
    th[WHEEL] = th[DIFF]
    y[:NB] = th
    model.syncs[s] = SyncState(mode=END, side=side, gap_centre=0.0)
    y[2 * NB + s] = side * p.sync.x_end
    return y


def run_dct(cfg: DCTStudy, runner=None) -> xr.Dataset:
    progress = runner.progress if runner is not None else True
    p = build_params(cfg)
    geo = bearing_geometry(cfg.layout)
    m = cfg.manoeuvre
    if m.inputs:
        inputs = read_inputs(Path(m.inputs))
        commanded = None
    else:
        inputs, commanded = thesis_manoeuvre(pedal=m.pedal, engine_torque_max=cfg.engine.torque_max,
                                             stroke_mm=(p.sync.x_end + 0.4e-3) * 1e3, brake_bar=m.brake_bar, t_end=m.t_end)
    t_end = min(m.t_end, float(inputs.t[-1]))
    model = DCTModel(p, inputs)
    y0 = initial_state(model)
    t0 = time.perf_counter()
    res = simulate(model, y0, t_end, rtol=cfg.solver.rtol, max_step=cfg.solver.max_step_ms * 1e-3,
                   sample_dt=cfg.solver.sample_ms * 1e-3, progress=progress)
    wall = time.perf_counter() - t0
    return to_dataset(cfg, model, res, geo, inputs, wall, commanded)


def engaged_gear(model: DCTModel, res) -> np.ndarray:
    """The gear that carries the drive at each sample: engaged in its synchroniser (dogs/end stop) and
    on the clutch that transmits the larger torque; '' when none."""
    lay = model.p.layout
    u = np.array([model.u(t)[0] for t in res.t])
    k1, k2 = u[:, 1], u[:, 2]
    out = np.full(res.t.size, "", dtype=object)
    for g, name in enumerate(GEARS):
        s, side = int(lay.sync[g]), int(lay.side[g])
        on = (res.sync_side[s] == side) & ((res.sync_mode[s] == END) | (res.sync_mode[s] == DOG))
        odd = lay.primary[g] == P1
        carries = (k1 > k2) if odd else (k2 > k1)
        out[on & carries & (np.maximum(k1, k2) > 0)] = name
    return out.astype(str)


def to_dataset(cfg, model: DCTModel, res, geo, inputs: ManoeuvreInputs, wall: float, commanded) -> xr.Dataset:
    p = model.p
    t = res.t
    Y = res.y
    th, w = Y[:NB], Y[NB:2 * NB]
    ds = xr.Dataset(coords={"time": ("time", t, {"units": "s"}), "body": ("body", list(BODY_NAMES)),
                            "sync": ("sync", [1, 2, 3, 4], {"units": "1"}), "gear": ("gear", list(GEARS))})
    ds["speed"] = (("body", "time"), w, {"units": "rad/s", "long_name": "body speeds (secondary side in its drive sense)"})
    ds["vehicle_speed"] = (("time",), Y[2 * NB + 8], {"units": "m/s"})
    ds["sleeve_position"] = (("sync", "time"), Y[2 * NB:2 * NB + 4] * 1e3, {"units": "mm"})
    ds["sync_phase"] = (("sync", "time"), res.sync_mode.astype(np.int8),
                        {"units": "1", "long_name": "0 " + ", ".join(f"{i} {n}" for i, n in enumerate(SYNC_MODES))})
    ds["sync_side"] = (("sync", "time"), res.sync_side.astype(np.int8), {"units": "1"})
    half = model.dog_half
    idx = np.zeros((4, t.size))
    for s in range(4):
        for side in (-1, 1):
            g = p.layout.gear_on(s, side)
            if g < 0:
                continue
            on = (res.sync_side[s] == side) & ((res.sync_mode[s] == END) | (res.sync_mode[s] == DOG))
            rel = th[G0 + g] - th[model.hub[s]] - res.sync_gap[s]
            idx[s] = np.where(on, rel / half, idx[s])
    ds["backlash_index"] = (("sync", "time"), idx, {"units": "1", "long_name": "dog position in the backlash: -1..1 across the play, beyond: contact deflection (Fig. 3.13)"})
    ds["clutch_slip"] = (("clutch", "time"), np.stack([w[D] - w[K1], w[D] - w[K2]]), {"units": "rad/s"})
    ds = ds.assign_coords(clutch=("clutch", ["K1", "K2"]))
    # mesh torques on the idle gears and crown from the mesh forces
    Fm = np.empty((10, t.size))
    extra = {k: np.empty(t.size) for k in ("T_k1", "T_k2", "T_hs", "Fx", "Te")}
    for i in range(t.size):
        _, det = model.rhs(t[i], Y[:, i], detail=True)
        Fm[:, i] = det["Fm"]
        for k in extra:
            extra[k][i] = det[k]
    T_gear = Fm[:8] * model.mesh_rg[:8, None] * model.mesh_s[:8, None]
    ds["mesh_torque"] = (("gear", "time"), T_gear, {"units": "N m", "long_name": "torque on each idle gear from its pinion"})
    ds["final_drive_torque"] = (("shaft", "time"), Fm[8:] * model.mesh_rg[8:, None], {"units": "N m"})
    ds = ds.assign_coords(shaft=("shaft", ["SS", "SI"]))
    ds["clutch_torque"] = (("clutch", "time"), np.stack([extra["T_k1"], extra["T_k2"]]), {"units": "N m"})
    ds["engine_torque"] = (("time",), extra["Te"], {"units": "N m"})
    ds["half_shaft_torque"] = (("time",), extra["T_hs"], {"units": "N m"})
    ds["tyre_force"] = (("time",), extra["Fx"], {"units": "N"})
    # bearing forces (§3.3.3) from the mesh torques on the driven members
    torques_b = {g: T_gear[i] for i, g in enumerate(GEARS)}
    torques_b["fd_SS"], torques_b["fd_SI"] = Fm[8] * model.mesh_rg[8], Fm[9] * model.mesh_rg[9]
    F = brg.bearing_forces(geo, torques_b, half_shaft_torque=extra["T_hs"] / 2)
    names = sorted(F)
    ds = ds.assign_coords(bearing=("bearing", names), axis=("axis", ["x", "y", "z"]))
    ds["bearing_force"] = (("bearing", "axis", "time"), np.stack([F[n] for n in names]), {"units": "N"})
    # energy account
    acc = Y[-model.N_ACC:]
    for k, name in enumerate(model.ACC_NAMES):
        ds[name] = (("time",), acc[k], {"units": "J"})
    E = model.stored_energy(Y, res.sync_mode, res.sync_side, res.sync_gap)
    ds["stored_energy"] = (("time",), E - E[0], {"units": "J", "long_name": "kinetic + elastic, change from t = 0"})
    W_in = acc[0] + acc[8]
    losses = acc[1:8].sum(0) + acc[9]
    err = (E[-1] - E[0]) - (W_in[-1] - losses[-1] - res.impact_loss)
    ds["energy_balance_error_percent"] = ((), float(100 * abs(err) / max(abs(W_in[-1]), 1e-9)), {"units": "%"})
    ev = res.events
    ds = ds.assign_coords(event=("event", np.arange(len(ev)), {"units": "1"}))
    ds["event_time"] = (("event",), np.array([e["t"] for e in ev], float), {"units": "s"})
    ds["event_sync"] = (("event",), np.array([e["sync"] + 1 for e in ev], np.int8), {"units": "1"})
    ds["event_name"] = (("event",), np.array([e["name"] for e in ev], dtype=str), {"units": "1"})
    ds["event_offset"] = (("event",), np.array([e.get("offset", np.nan) for e in ev], float),
                          {"units": "rad", "long_name": "dog offset at contact (second bump)"})
    gear = engaged_gear(model, res)
    ds["gear_engaged"] = (("time",), gear, {"units": "1", "long_name": "gear carrying the drive ('' none)"})
    seq = [g for i, g in enumerate(gear) if g and (i == 0 or g != gear[i - 1])]
    seq = [g for i, g in enumerate(seq) if i == 0 or g != seq[i - 1]]
    ds.attrs.update(title=cfg.title, simulated_time_s=float(t[-1] - t[0]), wall_time_s=wall,
                    real_time_factor=wall / float(t[-1] - t[0]), gear_sequence=",".join(seq),
                    commanded_sequence=",".join(commanded) if commanded else "", solver_rhs_calls=int(res.rhs_calls),
                    sync_events=len(res.events), impact_loss_J=res.impact_loss,
                    overall_ratios=",".join(f"{r:.4f}" for r in p.layout.ratios),
                    gear_ratios=",".join(f"{cfg.layout.gears[g].ratio:.6g}" for g in GEARS),
                    gear_shafts=",".join(cfg.layout.gears[g].shaft for g in GEARS),
                    gears_on_SS=",".join(g for g in GEARS if cfg.layout.gears[g].shaft == "SS"),
                    sync_gears=",".join(f"{cfg.layout.gears[g].sync}{'+' if cfg.layout.gears[g].side > 0 else '-'}:{g}"
                                        for g in GEARS))
    return results.stamp(ds, study="dct", inputs=cfg.model_dump(mode="json"))


def summary_dct(ds: xr.Dataset) -> dict:
    return dict(simulated_time_s=float(ds.attrs["simulated_time_s"]), wall_time_s=float(ds.attrs["wall_time_s"]),
                real_time_factor=float(ds.attrs["real_time_factor"]),
                gear_sequence=[g for g in ds.attrs["gear_sequence"].split(",") if g],
                energy_balance_error_percent=float(ds.energy_balance_error_percent),
                max_vehicle_speed_kmh=float(ds.vehicle_speed.max()) * 3.6)
