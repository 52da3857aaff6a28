"""The DCT model of a ``dct`` config: the layout, the parameters of the network, the bearing
geometry (Fig. 3.6) and the manoeuvre's inputs (thesis §3.5)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from . import bearings as brg
from .config import DCTStudy, LayoutConfig
from .control import plan_shifts
from .driveline import DIFF, G0, GEARS, NB, P1, P2, SI, SS, WHEEL, Layout, Params
from .inputs import clutch_of, read_inputs, thesis_manoeuvre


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
