"""The 7-speed dry DCT in a vehicle as a network of components (thesis §3.1-3.3, Fig. 3.1-3.5).

Bodies (rotations in rad, translations in m): engine + DMF primary mass, DMF secondary mass + clutch
drum, the K1 and K2 driven discs, the primary shafts PS1 (odd pinions) and PS2 (even pinions), the
eight idle gears (1-7, R), the upper (SS) and lower (SI) secondary shafts with their synchroniser hubs
and final-drive pinions, the differential with its crown, the driven wheels, the four synchroniser
sleeves (axial) and the vehicle (longitudinal). Angles of the secondary side are counted in their own
sense of drive (an external mesh turns them the other way): every speed is positive in forward drive.
First-order states: the transient tyre slip and the integrators of the two clutch controllers.

Components (:mod:`drivetrain.dct.components`): DMF arc spring (stiffness rising with speed) and damper;
the two dry clutches with their control (:mod:`drivetrain.dct.control`); splined hubs with angular
clearance; eight meshes (7 + R) and two final drives with backlash, mesh stiffness and damping along
the line of action; half shafts (two in parallel); bearing losses and idle-gear drag; front and rear
brakes (Eq. 3.12); the Pacejka tyre with relaxation length; the road load (Eq. 3.1-3.3, aero ~ V^2);
four forks with shift-finger clearance; four synchronisers (:mod:`drivetrain.dct.synchroniser`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import InputError
from . import components as C
from .control import ClutchUnit, ControlParams, clutch_z
from .inputs import CHANNELS, ManoeuvreInputs
from .network import M_REC, Network
from .synchroniser import ANGLE_RAMP, FORK_RAMP, MESH_RAMP, SyncUnit, SynchroniserParams, sync_z

GEARS = ("1", "2", "3", "4", "5", "6", "7", "R")
# body indices
E, D, K1, K2, P1, P2 = 0, 1, 2, 3, 4, 5
G0 = 6                        # idle gears 6..13 in the order of GEARS
SS, SI, DIFF, WHEEL = 14, 15, 16, 17
NB = 18                       # rotational bodies
SLEEVE0 = 18                  # sleeves 18..21
VEHICLE = 22
BODY_NAMES = ("engine", "drum", "disc_K1", "disc_K2", "PS1", "PS2") + tuple(f"gear_{g}" for g in GEARS) + \
    ("SS", "SI", "differential", "wheels")


@dataclass
class Layout:
    """Gear geometry: pinion/wheel pitch radii (m), the primary shaft (P1/P2) and the secondary shaft
    (SS/SI) of each gear, the synchroniser (0..3) and side (+1/-1) that engages it; final drives."""

    r_pinion: np.ndarray                # (8,) on the primary shafts
    r_wheel: np.ndarray                 # (8,) idle gears
    primary: np.ndarray                 # (8,) body index P1/P2
    secondary: np.ndarray               # (8,) body index SS/SI
    sync: np.ndarray                    # (8,) synchroniser 0..3
    side: np.ndarray                    # (8,) +1 / -1
    direction: np.ndarray               # (8,) +1 forward, -1 reverse (idler)
    r_fd_pinion: tuple[float, float]    # final-drive pinions on SS, SI
    r_crown: float

    @property
    def ratios(self) -> np.ndarray:
        """Overall ratios engine/wheel of each gear: (r_wheel/r_pinion) (r_crown/r_fd_pinion)."""
        fd = np.where(self.secondary == SS, self.r_crown / self.r_fd_pinion[0], self.r_crown / self.r_fd_pinion[1])
        return self.direction * self.r_wheel / self.r_pinion * fd

    @cached_property
    def _lookup(self) -> dict:
        return {(int(self.sync[g]), int(self.side[g])): g for g in range(len(self.sync))}

    def gear_on(self, sync: int, side: int) -> int:
        """Index of the gear that synchroniser ``sync`` (0..3) engages on ``side`` (+1/-1), or -1."""
        return self._lookup.get((sync, side), -1)

    def hub(self, sync: int) -> int:
        g = np.flatnonzero(self.sync == sync)
        return int(self.secondary[g[0]]) if g.size else SS


@dataclass
class Params:
    """All parameters in SI units (built from the study config, where each value has its source)."""

    J: np.ndarray                      # (18,) inertias, kg m^2
    layout: Layout
    dmf_k0: float                      # N m/rad at rest
    dmf_k_speed: float                 # relative stiffening per (rad/s)^2
    dmf_c: float
    clutch_w_tol: float                # rad/s, friction regularisation
    spline_k: float
    spline_c: float
    spline_clearance: float            # rad, half of the total play
    mesh_k: float                      # N/m along the line of action
    mesh_c: float
    mesh_backlash: float               # m, half of the total play along the line of action
    fd_k: float
    fd_c: float
    fd_backlash: float
    hs_k: float                        # both half shafts together, N m/rad
    hs_c: float
    bearing_loss: np.ndarray           # (18,) constant loss torques, N m
    gear_drag: float                   # N m s/rad on each idle gear (churning)
    gear_drag_torque: float            # N m, constant part (needle bearing, seals)
    sync: SynchroniserParams
    dog_k: float                       # N m/rad
    dog_c: float
    mass: float
    wheel_radius: float
    Fz_driven: float                   # N, load on the two driven wheels together
    tyre_B: float
    tyre_C: float
    tyre_D: float                      # N, peak force of the two driven wheels
    tyre_E: float
    relaxation_length: float
    rolling_resistance: float          # coefficient f_r (non-driven and driven wheels)
    rho_air: float
    frontal_area: float
    cx: float
    viscous: float
    slope_percent: float
    brake_gain: float                  # g
    brake_k_front: float               # 2 mu N A_f r_f, m^3
    brake_k_rear: float
    brake_w_tol: float
    idle_speed: float                  # rad/s, idle governor target
    idle_gain: float                   # N m s/rad
    idle_torque_max: float = 20.0      # N m, idle governor limit
    control: ControlParams = field(default_factory=ControlParams)


@dataclass
class DCT:
    """The built network with its state machines."""

    net: Network
    params: Params
    syncs: list[SyncUnit]
    clutches: list[ClutchUnit]
    compiled: bool = True              # which path the state machines evaluate the network with

    def on_event(self, k: int, t: float, y: np.ndarray, z: np.ndarray) -> dict:
        """Dispatch guard k to its synchroniser or clutch state machine."""
        for u in self.syncs:
            if u.guard <= k < u.guard + 2:
                return u.on_event(k - u.guard, t, y, z)
        for c in self.clutches:
            if c.guard <= k < c.guard + 2:
                from .network import rhs

                model = self._model
                rhs(model, t, y, z, compiled=self.compiled)
                cap = float(model[M_REC][c.rec_capacity])
                slip = float(y[self.net.nq + c.engine] - y[self.net.nq + c.disc])
                return c.on_event(k - c.guard, t, y, z, cap, slip)
        raise IndexError(f"no state machine owns guard {k}")

    @cached_property
    def _model(self):
        return self.net.model()


def build(p: Params, inputs: ManoeuvreInputs, clutch_actions: list[list] | None = None,
          c_lock: list[float] | None = None) -> DCT:
    """The DCT network for the parameters and inputs; ``clutch_actions`` the control plan of each
    clutch (closed loop), or None: the clutch capacities are the recorded channels (open loop)."""
    net = Network()
    for i, name in enumerate(BODY_NAMES):
        net.body(name, p.J[i])
    for s in range(4):
        net.body(f"sleeve_{s + 1}", p.sync.sleeve_mass)
    net.body("vehicle", p.mass)
    net.position_atol = {**{f"sleeve_{s + 1}": 1e-8 for s in range(4)}, "vehicle": 1e-3}
    kappa = net.state("tyre_slip")
    integ = [net.state("control_K1"), net.state("control_K2")]
    names = list(CHANNELS)
    net.set_inputs(inputs.t, inputs.table(), tuple(CHANNELS))      # SI values, rows in CHANNELS order
    u_eng, u_brake = names.index("engine_torque_Nm"), names.index("brake_pressure_bar")
    acc = net.acc
    lay = p.layout
    # DMF arc spring, stiffening with the engine speed
    net.add("spring", [1.0, 1.0, p.dmf_k0, p.dmf_c, 0.0, ANGLE_RAMP, p.dmf_k_speed],
            [E, D, E, net.out("T_dmf"), net.out("pe_dmf"), acc("damper_loss")])
    for disc, prim, k in ((K1, P1, "K1"), (K2, P2, "K2")):
        net.add("spring", [1.0, 1.0, p.spline_k, p.spline_c, p.spline_clearance, ANGLE_RAMP, 0.0],
                [disc, prim, disc, net.out(f"T_spline_{k}"), net.out(f"pe_spline_{k}"), acc("damper_loss")])
    for g, name in enumerate(GEARS):
        net.add("spring", [lay.r_pinion[g], lay.direction[g] * lay.r_wheel[g], p.mesh_k, p.mesh_c, p.mesh_backlash,
                           MESH_RAMP, 0.0],
                [int(lay.primary[g]), G0 + g, G0 + g, net.out(f"F_mesh_{name}"), net.out(f"pe_mesh_{name}"),
                 acc("damper_loss")])
    for shaft, r, tag in ((SS, lay.r_fd_pinion[0], "SS"), (SI, lay.r_fd_pinion[1], "SI")):
        net.add("spring", [r, lay.r_crown, p.fd_k, p.fd_c, p.fd_backlash, MESH_RAMP, 0.0],
                [shaft, DIFF, DIFF, net.out(f"F_fd_{tag}"), net.out(f"pe_fd_{tag}"), acc("damper_loss")])
    net.add("spring", [1.0, 1.0, p.hs_k, p.hs_c, 0.0, ANGLE_RAMP, 0.0],
            [DIFF, WHEEL, DIFF, net.out("T_half_shaft"), net.out("pe_half_shaft"), acc("damper_loss")])
    # losses: absolute bearings (constant torque, §3.3.1), idle-gear churning and needle bearings, brakes
    for b in range(NB):
        if p.bearing_loss[b] > 0:
            net.add("loss", [p.bearing_loss[b], 0.0, p.clutch_w_tol, 0.0], [b, -1, acc("bearing_loss"),
                                                                             net.out(f"T_bearing_{BODY_NAMES[b]}")])
    for g, name in enumerate(GEARS):
        net.add("loss", [p.gear_drag_torque, p.gear_drag, p.clutch_w_tol, 0.0],
                [G0 + g, -1, acc("bearing_loss"), net.out(f"T_drag_{name}")])
    net.add("loss", [0.0, 0.0, p.brake_w_tol, p.brake_gain * p.brake_k_front],
            [WHEEL, u_brake, acc("brake_loss"), net.out("T_brake_front")])
    net.add("loss", [0.0, 0.0, p.brake_w_tol * p.wheel_radius, p.brake_gain * p.brake_k_rear / p.wheel_radius],
            [VEHICLE, u_brake, acc("brake_loss"), net.out("F_brake_rear")])
    net.add("engine", [p.idle_speed, p.idle_gain, p.idle_torque_max], [E, u_eng, acc("engine_work"), net.out("T_engine")])
    net.add("tyre", [p.tyre_B, p.tyre_C, p.tyre_D, p.tyre_E, p.wheel_radius, p.relaxation_length, 0.5],
            [WHEEL, VEHICLE, kappa, acc("tyre_loss"), net.out("F_tyre")])
    g0 = 9.81
    net.add("road", [p.mass * g0 * math.sin(math.atan(p.slope_percent / 100.0)), p.rolling_resistance * p.mass * g0,
                     p.viscous, 0.5 * p.rho_air * p.frontal_area * p.cx, 0.05],
            [VEHICLE, acc("road_loss"), net.out("F_road")])
    sp = p.sync
    syncs = []
    for s in range(4):
        gm, gp = lay.gear_on(s, -1), lay.gear_on(s, 1)
        if gm < 0 or gp < 0:
            raise InputError("layout.gears", f"synchroniser {s + 1} needs a gear on both sides")
        net.add("fork", [sp.fork_stiffness, sp.fork_damping, sp.finger_clearance, FORK_RAMP],
                [SLEEVE0 + s, names.index(f"actuator{s + 1}_mm"), acc("fork_work"), net.out(f"F_fork_{s + 1}")])
        zo = net.zslots(sync_z())
        go = net.guards(f"sync {s + 1} a", f"sync {s + 1} b")
        hub = lay.hub(s)
        net.add("sync", sp.kernel_row(p.dog_k, p.dog_c),
                [SLEEVE0 + s, hub, G0 + gm, G0 + gp, zo, acc("sync_loss"), acc("sleeve_loss"),
                 net.out(f"F_axial_{s + 1}"), net.out(f"T_cone_{s + 1}"), net.out(f"T_dog_{s + 1}"),
                 net.out(f"N_contact_{s + 1}"), net.out(f"pe_sync_{s + 1}"), go])
        syncs.append(SyncUnit(f"sync {s + 1}", s + 1, sp, SLEEVE0 + s, hub, G0 + gm, G0 + gp, zo, go, 0,
                              (GEARS[gm], GEARS[gp])))
    cp = p.control
    clutches = []
    for c, (disc, tag) in enumerate(((K1, "K1"), (K2, "K2"))):
        zo = net.zslots(clutch_z(C.INPUT if clutch_actions is None else C.OPEN))
        go = net.guards(f"{tag} time", f"{tag} lock")
        rc = net.out(f"C_{tag}")
        net.add("clutch", [p.clutch_w_tol, cp.kp, cp.ki, cp.anti_windup_s, p.J[E] + p.J[D], cp.capacity_max, cp.margin,
                           cp.lock_slip_rad_s],
                [D, disc, E, names.index(f"clutch{c + 1}_torque_Nm"), u_eng, integ[c], zo, net.out(f"T_{tag}"), rc,
                 acc("clutch_loss"), go])
        unit = ClutchUnit(tag, c + 1, zo, go, D, disc, E, 0, rc, 0, cp=cp)
        if clutch_actions is not None:
            unit.actions = list(clutch_actions[c])
            unit.c_lock = c_lock[c]
            net.z0[zo + C.ZC_TNEXT] = unit.first_time()
        clutches.append(unit)
    for u in syncs:
        u.nq = net.nq
    for c, u in enumerate(clutches):
        u.nq = net.nq
        u.s_index = 2 * net.nq + integ[c]
    return DCT(net, p, syncs, clutches)



def initial_state(dct: DCT, first_gear: str = "1", vehicle_speed: float = 0.0) -> np.ndarray:
    """First gear engaged (its sleeve at the end stop), both clutches open, the engine at idle, the
    vehicle at rest (§3.5: "starts with the first gear engaged and both clutches open"); every
    clearance on its drive flank, as the drag torques leave a gearbox at rest (no start-up rattle).
    With a ``vehicle_speed`` (m/s) the driveline turns with it through the engaged gear, and the
    engine, drum and the engaged side's disc turn with its primary shaft (a locked clutch).
    Sets the synchroniser of the first gear engaged in ``dct.net.z0``."""
    net, p = dct.net, dct.params
    lay = p.layout
    nq = net.nq
    y = np.zeros(net.n)
    w = np.zeros(nq)
    w[E] = w[D] = p.idle_speed
    g = GEARS.index(first_gear)
    if vehicle_speed:
        w[WHEEL] = w[DIFF] = vehicle_speed / p.wheel_radius
        for shaft, r in zip((SS, SI), lay.r_fd_pinion):
            w[shaft] = w[DIFF] * lay.r_crown / r
        w[G0 + g] = w[lay.secondary[g]]
        prim = lay.primary[g]
        w[prim] = w[G0 + g] * lay.direction[g] * lay.r_wheel[g] / lay.r_pinion[g]
        other = P2 if prim == P1 else P1
        w[other] = 0.0
        for i in range(8):
            if i != g:
                w[G0 + i] = w[lay.primary[i]] * lay.r_pinion[i] / (lay.direction[i] * lay.r_wheel[i])
        disc = K1 if prim == P1 else K2
        w[disc] = w[prim]
        w[E] = w[D] = w[prim]
        w[VEHICLE] = vehicle_speed
    th = np.zeros(nq)
    th[P1] = th[K1] - p.spline_clearance
    th[P2] = th[K2] - p.spline_clearance
    for i in range(8):
        th[G0 + i] = (lay.r_pinion[i] * th[lay.primary[i]] - p.mesh_backlash) / (lay.direction[i] * lay.r_wheel[i])
    s, side = int(lay.sync[g]), int(lay.side[g])
    unit = dct.syncs[s]
    hub = unit.hub
    th[hub] = th[G0 + g] - p.sync.dog_half
    other = SI if hub == SS else SS
    r_fd = dict(zip((SS, SI), lay.r_fd_pinion))
    th[DIFF] = (r_fd[hub] * th[hub] - p.fd_backlash) / lay.r_crown
    th[other] = (lay.r_crown * th[DIFF] - p.fd_backlash) / r_fd[other]
    th[WHEEL] = th[DIFF]
    th[SLEEVE0 + s] = side * p.sync.x_end
    y[:nq] = th
    y[nq:2 * nq] = w
    net.z0[unit.zo:unit.zo + C.NZ_SYNC] = sync_z(C.DOG, side, gap=0.0, engaged=True, x_base=p.sync.x_end)
    return y
