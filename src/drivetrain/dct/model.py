"""The DCT model of a ``dct`` config: the layout, the parameters of the network and the manoeuvre's
inputs (thesis §3.5); the bearing geometry (Fig. 3.6) is ``LayoutConfig.geometry()``."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .config import DCTStudy, LayoutConfig
from .control import plan_shifts
from .driveline import G0, P1, P2, Layout, Params
from .inputs import read_inputs, thesis_manoeuvre


def build_layout(L: LayoutConfig) -> Layout:
    """The network's view of ``[layout]``: radii in m, body and sleeve indices (dct.driveline.Layout)."""
    names = L.gear_names
    gs = [L.gears[g] for g in names]
    outputs = tuple(L.shafts)
    return Layout(
        gears=names, r_pinion=np.array([g.r_pinion_mm for g in gs]) * 1e-3,
        r_wheel=np.array([g.r_wheel_mm for g in gs]) * 1e-3,
        primary=np.array([P1 if L.primary(n) == "PS1" else P2 for n in names]),
        output=np.array([outputs.index(g.shaft) for g in gs]),
        sync=np.array([g.sync - 1 for g in gs]), side=np.array([g.side for g in gs]),
        direction=np.array([-1.0 if L.is_reverse(n) else 1.0 for n in names]), outputs=outputs,
        r_fd_pinion=np.array([L.shafts[o].final_drive_pinion_mm for o in outputs]) * 1e-3,
        r_crown=L.differential.crown_mm * 1e-3, n_sleeves=L.n_sleeves)


def build_params(cfg: DCTStudy) -> Params:
    I, S, V, T = cfg.inertia, cfg.stiffness, cfg.vehicle, cfg.tyre
    lay = build_layout(cfg.layout)
    J = np.zeros(lay.NB)
    J[:G0] = [I.engine, I.drum, I.disc_K1, I.disc_K2, I.PS1, I.PS2]
    J[G0:lay.OUT0] = [cfg.layout.gears[g].inertia for g in lay.gears]
    J[lay.OUT0:lay.DIFF] = [cfg.layout.shafts[o].inertia for o in lay.outputs]
    J[lay.DIFF], J[lay.WHEEL] = I.differential, I.wheels
    loss = np.zeros(lay.NB)
    loss[[P1, P2, *range(lay.OUT0, lay.DIFF + 1)]] = cfg.losses.bearing_torque
    Fz = V.driven_load
    tB, tC, tD, tE = T.coefficients(Fz)
    B = cfg.brakes
    return Params(
        J=J, layout=lay, dmf_k0=math.degrees(S.dmf_Nm_per_deg), dmf_k_speed=S.dmf_speed_stiffening,
        dmf_c=S.dmf_damping, clutch_w_tol=cfg.solver.clutch_w_tol, spline_k=S.spline, spline_c=S.spline_damping,
        spline_clearance=math.radians(S.spline_clearance_deg) / 2, mesh_k=S.mesh, mesh_c=S.mesh_damping,
        mesh_backlash=S.mesh_backlash_mm * 1e-3 / 2, fd_k=S.final_drive, fd_c=S.final_drive_damping,
        fd_backlash=S.final_drive_backlash_mm * 1e-3 / 2, hs_k=S.half_shafts, hs_c=S.half_shaft_damping,
        bearing_loss=loss, gear_drag=cfg.losses.gear_drag, gear_drag_torque=cfg.losses.gear_drag_torque,
        clutch_drag=cfg.losses.clutch_drag,
        sync=cfg.synchroniser.build(), dog_k=S.dog, dog_c=S.dog_damping, mass=V.mass, wheel_radius=V.wheel_radius,
        Fz_driven=Fz, tyre_B=tB, tyre_C=tC, tyre_D=tD, tyre_E=tE, relaxation_length=T.relaxation_length,
        rolling_resistance=V.rolling_resistance, rho_air=V.rho_air, frontal_area=V.frontal_area, cx=V.cx,
        viscous=V.viscous, slope_percent=V.slope_percent, brake_gain=B.gain,
        brake_k_front=2 * B.mu * B.surfaces * B.piston_area_front_m2 * B.radius_front,
        brake_k_rear=2 * B.mu * B.surfaces * B.piston_area_rear_m2 * B.radius_rear, brake_w_tol=cfg.solver.clutch_w_tol,
        idle_speed=cfg.engine.idle_rpm * math.pi / 30, idle_gain=cfg.engine.idle_gain,
        idle_torque_max=cfg.engine.idle_torque_max, control=cfg.control.params())


def manoeuvre_of(cfg: DCTStudy, p: Params):
    """Inputs and, for the generated run under closed-loop control, the clutch plan."""
    m = cfg.manoeuvre
    plan = p.layout.plan()
    if m.inputs:
        return read_inputs(Path(m.inputs), plan.n_sleeves), None, None, None
    man = thesis_manoeuvre(plan, pedal=m.pedal, engine_torque_max=cfg.engine.torque_max,
                           stroke_mm=(p.sync.x_end + 0.4e-3) * 1e3, brake_bar=m.brake_bar, t_end=m.t_end,
                           t_launch=p.control.launch_time)
    if cfg.control.mode == "open_loop":
        return man.inputs, None, None, man.sequence
    eng = man.inputs.values["engine_torque"]
    actions, c_lock = plan_shifts(man.shifts, {g: plan.clutch(g) for g in p.layout.gears},
                                  lambda t: float(np.interp(t, man.inputs.t, eng)),
                                  max(man.T_drive, 0.05 * cfg.engine.torque_max), p.control)
    return man.inputs, actions, c_lock, man.sequence
