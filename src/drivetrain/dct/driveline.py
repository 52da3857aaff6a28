"""A DCT in a vehicle as a network of components (thesis §3.1-3.3, Fig. 3.1-3.5), for any layout of
``[layout]`` (dct.config.LayoutConfig): the 7-speed dry sedan of examples/dct_sedan.toml, the 6-speed
wet DCT with one output shaft of examples/dct_wet6.toml, or a user's own.

Bodies (rotations in rad, translations in m): engine + DMF primary mass, DMF secondary mass + clutch
drum, the K1 and K2 driven discs, the primary shafts PS1 and PS2, the idle gears (forward 1..N, then
R), the output shafts with their synchroniser hubs and final-drive pinions, the differential with its
crown, the driven wheels, the synchroniser sleeves (axial) and the vehicle (longitudinal). Angles of
the output side are counted in their own sense of drive (an external mesh turns them the other way):
every speed is positive in forward drive. First-order states: the transient tyre slip and the
integrators of the two clutch controllers.

Components (:mod:`drivetrain.dct.components`): DMF arc spring (stiffness rising with speed) and damper;
the two clutches with their control (:mod:`drivetrain.dct.control`), a wet clutch with the viscous drag
of its open plates; splined hubs with angular clearance; one mesh per gear and one final drive per
output shaft with backlash, mesh stiffness and damping along the line of action; half shafts (two in
parallel); bearing losses and idle-gear drag; front and rear brakes (Eq. 3.12); the Pacejka tyre with
relaxation length; the road load (Eq. 3.1-3.3, aero ~ V^2); one fork with shift-finger clearance and
one synchroniser per sleeve (:mod:`drivetrain.dct.synchroniser`); a sleeve with one gear has an end
stop on its other side.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import InputError
from . import components as C
from .control import ClutchUnit, ControlParams, clutch_z
from .inputs import ManoeuvreInputs, ShiftPlan
from .network import M_REC, Network
from .synchroniser import ANGLE_RAMP, FORK_RAMP, MESH_RAMP, SyncUnit, SynchroniserParams, sync_z

# bodies every DCT has, in this order; then the idle gears, the output shafts, the differential,
# the wheels (rotations), the synchroniser sleeves (axial) and the vehicle (longitudinal)
E, D, K1, K2, P1, P2 = 0, 1, 2, 3, 4, 5
G0 = 6                        # the first idle gear
FIXED_NAMES = ("engine", "drum", "disc_K1", "disc_K2", "PS1", "PS2")
END_NAMES = ("differential", "wheels")      # after the output shafts
#: the body names a layout's gears ("gear_<name>"), output shafts and sleeves may not take
RESERVED_NAMES = FIXED_NAMES + END_NAMES + ("vehicle",)


@dataclass
class Layout:
    """A DCT's gears and shafts as the network sees them (from ``[layout]``, dct.model.build_layout):
    per gear (in the order of ``gears``: forward 1..N, then R) the pinion and idle-gear pitch radii (m),
    the primary shaft (P1/P2), the output shaft (0..n_out-1), the sleeve (0..n_sleeves-1) and side
    (+1/-1) that engage it, the sense (+1 forward, -1 through a reverse idler); per output shaft its
    name and final-drive pinion radius (m); the crown radius (m). The body indices follow from it."""

    gears: tuple[str, ...]
    r_pinion: np.ndarray
    r_wheel: np.ndarray
    primary: np.ndarray               # body index P1/P2
    output: np.ndarray                # output shaft 0..n_out-1
    sync: np.ndarray                  # sleeve 0..n_sleeves-1
    side: np.ndarray                  # +1 / -1
    direction: np.ndarray             # +1 forward, -1 reverse (idler)
    outputs: tuple[str, ...]
    r_fd_pinion: np.ndarray           # (n_out,)
    r_crown: float
    n_sleeves: int

    # body indices
    @property
    def n_gears(self) -> int:
        return len(self.gears)

    @property
    def OUT0(self) -> int:
        return G0 + self.n_gears

    @property
    def DIFF(self) -> int:
        return self.OUT0 + len(self.outputs)

    @property
    def WHEEL(self) -> int:
        return self.DIFF + 1

    @property
    def NB(self) -> int:
        """Number of rotational bodies."""
        return self.WHEEL + 1

    @property
    def SLEEVE0(self) -> int:
        return self.NB

    @property
    def VEHICLE(self) -> int:
        return self.NB + self.n_sleeves

    @property
    def secondary(self) -> np.ndarray:
        """Body index of each gear's output shaft."""
        return self.OUT0 + self.output

    @property
    def body_names(self) -> tuple[str, ...]:
        """Names of the rotational bodies, in index order."""
        return FIXED_NAMES + tuple(f"gear_{g}" for g in self.gears) + self.outputs + END_NAMES

    @property
    def ratios(self) -> np.ndarray:
        """Overall ratios engine/wheel of each gear: (r_wheel/r_pinion) (r_crown/r_fd_pinion)."""
        return self.direction * self.r_wheel / self.r_pinion * self.r_crown / self.r_fd_pinion[self.output]

    def plan(self) -> ShiftPlan:
        """Which fork, side and clutch engage each gear (the manoeuvre's view of the layout)."""
        return ShiftPlan(tuple((g, int(self.sync[i]) + 1, int(self.side[i]), 0 if self.primary[i] == P1 else 1)
                               for i, g in enumerate(self.gears)), self.n_sleeves)

    @cached_property
    def _lookup(self) -> dict:
        return {(int(self.sync[g]), int(self.side[g])): g for g in range(len(self.sync))}

    def gear_on(self, sync: int, side: int) -> int:
        """Index of the gear that sleeve ``sync`` (0..n-1) engages on ``side`` (+1/-1), or -1 (a
        sleeve with one gear: the other side is an end stop)."""
        return self._lookup.get((sync, side), -1)

    def hub(self, sync: int) -> int:
        """Body index of the output shaft that carries sleeve ``sync``'s hub."""
        return int(self.secondary[np.flatnonzero(self.sync == sync)[0]])


@dataclass
class Params:
    """All parameters in SI units (built from the study config, where each value has its source)."""

    J: np.ndarray                      # (NB,) inertias, kg m^2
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
    bearing_loss: np.ndarray           # (NB,) constant loss torques, N m
    gear_drag: float                   # N m s/rad on each idle gear (churning)
    gear_drag_torque: float            # N m, constant part (needle bearing, seals)
    clutch_drag: float                 # N m s/rad, open wet clutch (drum to disc)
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
    lay = p.layout
    if inputs.n_sleeves != lay.n_sleeves:
        raise InputError("manoeuvre.inputs", f"has {inputs.n_sleeves} actuator channels; the layout has "
                         f"{lay.n_sleeves} synchroniser sleeves (actuator1_mm .. actuator{lay.n_sleeves}_mm)")
    for s in range(lay.n_sleeves):
        for side in (-1, 1):
            u = inputs.values[f"actuator{s + 1}"]
            if lay.gear_on(s, side) < 0 and np.any(side * u > p.sync.finger_clearance):
                raise InputError(f"inputs.actuator{s + 1}_mm", f"moves sleeve {s + 1} to side {side:+d}, where it "
                                 f"has no gear (at most {p.sync.finger_clearance * 1e3:g} mm that way)")
    net = Network()
    for i, name in enumerate(lay.body_names):
        net.body(name, p.J[i])
    for s in range(lay.n_sleeves):
        net.body(f"sleeve_{s + 1}", p.sync.sleeve_mass)
    net.body("vehicle", p.mass)
    net.position_atol = {**{f"sleeve_{s + 1}": 1e-8 for s in range(lay.n_sleeves)}, "vehicle": 1e-3}
    kappa = net.state("tyre_slip")
    integ = [net.state("control_K1"), net.state("control_K2")]
    names = list(inputs.channels)
    net.set_inputs(inputs.t, inputs.table(), tuple(names))      # SI values, rows in channel order
    u_eng, u_brake = names.index("engine_torque_Nm"), names.index("brake_pressure_bar")
    acc = net.acc
    DIFF, WHEEL, VEHICLE = lay.DIFF, lay.WHEEL, lay.VEHICLE
    # DMF arc spring, stiffening with the engine speed
    net.add("spring", [1.0, 1.0, p.dmf_k0, p.dmf_c, 0.0, ANGLE_RAMP, p.dmf_k_speed],
            [E, D, E, net.out("T_dmf"), net.out("pe_dmf"), acc("damper_loss")])
    for disc, prim, k in ((K1, P1, "K1"), (K2, P2, "K2")):
        net.add("spring", [1.0, 1.0, p.spline_k, p.spline_c, p.spline_clearance, ANGLE_RAMP, 0.0],
                [disc, prim, disc, net.out(f"T_spline_{k}"), net.out(f"pe_spline_{k}"), acc("damper_loss")])
    if p.clutch_drag > 0:       # wet clutch: oil shear between the open plates, a damper drum - disc
        for disc, k in ((K1, "K1"), (K2, "K2")):
            net.add("spring", [1.0, 1.0, 0.0, p.clutch_drag, 0.0, ANGLE_RAMP, 0.0],
                    [D, disc, D, net.out(f"T_drag_{k}"), net.out(f"pe_drag_{k}"), acc("clutch_loss")])
    for g, name in enumerate(lay.gears):
        net.add("spring", [lay.r_pinion[g], lay.direction[g] * lay.r_wheel[g], p.mesh_k, p.mesh_c, p.mesh_backlash,
                           MESH_RAMP, 0.0],
                [int(lay.primary[g]), G0 + g, G0 + g, net.out(f"F_mesh_{name}"), net.out(f"pe_mesh_{name}"),
                 acc("damper_loss")])
    for o, tag in enumerate(lay.outputs):
        net.add("spring", [lay.r_fd_pinion[o], lay.r_crown, p.fd_k, p.fd_c, p.fd_backlash, MESH_RAMP, 0.0],
                [lay.OUT0 + o, DIFF, DIFF, net.out(f"F_fd_{tag}"), net.out(f"pe_fd_{tag}"), acc("damper_loss")])
    net.add("spring", [1.0, 1.0, p.hs_k, p.hs_c, 0.0, ANGLE_RAMP, 0.0],
            [DIFF, WHEEL, DIFF, net.out("T_half_shaft"), net.out("pe_half_shaft"), acc("damper_loss")])
    # losses: absolute bearings (constant torque, §3.3.1), idle-gear churning and needle bearings, brakes
    for b in range(lay.NB):
        if p.bearing_loss[b] > 0:
            net.add("loss", [p.bearing_loss[b], 0.0, p.clutch_w_tol, 0.0], [b, -1, acc("bearing_loss"),
                                                                             net.out(f"T_bearing_{lay.body_names[b]}")])
    for g, name in enumerate(lay.gears):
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
    for s in range(lay.n_sleeves):
        hub = lay.hub(s)
        gm, gp = lay.gear_on(s, -1), lay.gear_on(s, 1)
        # a sleeve with one gear: its other side is an end stop, the hub itself (the inputs never
        # move the sleeve there, checked above)
        b_m, b_p = (G0 + gm if gm >= 0 else hub), (G0 + gp if gp >= 0 else hub)
        net.add("fork", [sp.fork_stiffness, sp.fork_damping, sp.finger_clearance, FORK_RAMP],
                [lay.SLEEVE0 + s, names.index(f"actuator{s + 1}_mm"), acc("fork_work"), net.out(f"F_fork_{s + 1}")])
        zo = net.zslots(sync_z())
        go = net.guards(f"sync {s + 1} a", f"sync {s + 1} b")
        net.add("sync", sp.kernel_row(p.dog_k, p.dog_c),
                [lay.SLEEVE0 + s, hub, b_m, b_p, zo, acc("sync_loss"), acc("sleeve_loss"),
                 net.out(f"F_axial_{s + 1}"), net.out(f"T_cone_{s + 1}"), net.out(f"T_dog_{s + 1}"),
                 net.out(f"N_contact_{s + 1}"), net.out(f"pe_sync_{s + 1}"), go])
        syncs.append(SyncUnit(f"sync {s + 1}", s + 1, sp, lay.SLEEVE0 + s, hub, b_m, b_p, zo, go, 0,
                              (lay.gears[gm] if gm >= 0 else "", lay.gears[gp] if gp >= 0 else "")))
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
    DIFF, WHEEL = lay.DIFF, lay.WHEEL
    outs = lay.OUT0 + np.arange(len(lay.outputs))
    y = np.zeros(net.n)
    w = np.zeros(nq)
    w[E] = w[D] = p.idle_speed
    g = lay.gears.index(first_gear)
    if vehicle_speed:
        w[WHEEL] = w[DIFF] = vehicle_speed / p.wheel_radius
        w[outs] = w[DIFF] * lay.r_crown / lay.r_fd_pinion
        w[G0 + g] = w[lay.secondary[g]]
        prim = lay.primary[g]
        w[prim] = w[G0 + g] * lay.direction[g] * lay.r_wheel[g] / lay.r_pinion[g]
        other = P2 if prim == P1 else P1
        w[other] = 0.0
        for i in range(lay.n_gears):
            if i != g:
                w[G0 + i] = w[lay.primary[i]] * lay.r_pinion[i] / (lay.direction[i] * lay.r_wheel[i])
        disc = K1 if prim == P1 else K2
        w[disc] = w[prim]
        w[E] = w[D] = w[prim]
        w[lay.VEHICLE] = vehicle_speed
    th = np.zeros(nq)
    th[P1] = th[K1] - p.spline_clearance
    th[P2] = th[K2] - p.spline_clearance
    for i in range(lay.n_gears):
        th[G0 + i] = (lay.r_pinion[i] * th[lay.primary[i]] - p.mesh_backlash) / (lay.direction[i] * lay.r_wheel[i])
    s, side = int(lay.sync[g]), int(lay.side[g])
    unit = dct.syncs[s]
    hub = unit.hub
    th[hub] = th[G0 + g] - p.sync.dog_half
    o_hub = hub - lay.OUT0
    th[DIFF] = (lay.r_fd_pinion[o_hub] * th[hub] - p.fd_backlash) / lay.r_crown
    for o in range(len(lay.outputs)):
        if o != o_hub:
            th[lay.OUT0 + o] = (lay.r_crown * th[DIFF] - p.fd_backlash) / lay.r_fd_pinion[o]
    th[WHEEL] = th[DIFF]
    th[lay.SLEEVE0 + s] = side * p.sync.x_end
    y[:nq] = th
    y[nq:2 * nq] = w
    net.z0[unit.zo:unit.zo + C.NZ_SYNC] = sync_z(C.DOG, side, gap=0.0, engaged=True, x_base=p.sync.x_end)
    return y
