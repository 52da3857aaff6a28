"""Components of the DCT network (thesis §3.3, Fig. 3.2-3.5): each owns a slice of the state, returns
its generalised forces, its dissipated or supplied power and the outputs it reports. One source
serves the compiled right-hand side, the NumPy reference path and the derived outputs (see
:mod:`drivetrain.jit`), and, differentiated by :mod:`drivetrain.autodiff`, the Jacobian: no
derivative is written by hand.

State vector of a network: positions q (n_q bodies: rotations in rad, translations in m), velocities
v, first-order states s (tyre slip, controller integrals), energy accumulators a (J). A kernel gets
one row of its component table: ``p`` (parameters, floats) and ``ix`` (indices: bodies, inputs,
first-order states, discrete-state offset, output slots, accumulators), adds forces to f[n_q + body]
(the network divides by the inertias afterwards), rates to f[2 n_q + s] and powers to f[acc]. Its
Jacobian ``jac_<type>`` (generated below) adds d(f)/d(y) to J instead (rows in y indexing, forces
before the division).

Discrete states z (floats) hold what events switch: the synchroniser mode and its geometry references,
the clutch-control phase and its targets. The modes themselves are switched by the state machines of
:mod:`drivetrain.dct.synchroniser` and :mod:`drivetrain.dct.control`.
"""
from __future__ import annotations

import numpy as np

from ..autodiff import jacobian_kernel
from ..jit import add_at, entry, jitable, pick, sel
from .declaration import ACC, BODY, CHANNEL, GUARD, REC, STATE, ZSLOT, Component, Index, Param
from ..mechanics.laws import (bilinear, coulomb_viscous, magic_formula, motor_torque, penalty_contact, pid_law, pmg_sine,
                              regularised_friction, road_load, shaped_ramp, spring_damper, throttle_weights)

# synchroniser modes (z[off + 0])
FREE, BLOCKED, INDEX, FLY, DOGCAM, DOG = 0, 1, 2, 3, 4, 5
SYNC_MODES = ("free", "blocked", "ring_index", "free_fly", "dog_index", "engaged")
# synchroniser discrete state layout
Z_MODE, Z_SIDE, Z_SLIP, Z_PHIREF, Z_TRAVEL, Z_SIGMA, Z_GAP, Z_ENGAGED, Z_BT, Z_XBASE = range(10)
NZ_SYNC = 10
# clutch-control phases (z[off + 0])
OPEN, INPUT, RAMP, SPEED, HANDOVER = 0, 1, 2, 3, 4
CLUTCH_PHASES = ("open", "input", "ramp", "speed_control", "hand_over")
ZC_PHASE, ZC_T0, ZC_T1, ZC_C0, ZC_C1, ZC_S0, ZC_A, ZC_B, ZC_SG, ZC_TNEXT, ZC_FLOOR = range(11)
NZ_CLUTCH = 11
NO_TIME = 1e30          # "no scheduled event"


@jitable(inline=True)
def pair(f, nq, a, b, ra, rb, F):
    """A connection with force F(d, d') of d = ra q_a - rb q_b: -ra F on a, +rb F on b."""
    add_at(f, nq + a, -ra * F)
    add_at(f, nq + b, rb * F)


# --------------------------------------------------------------------------- springs
SPRING = Component(
    "spring", "A connection of d = ra q_a - rb q_b with clearance, stiffness and damping: the DMF arc "
    "spring (stiffening with speed), splined hubs, gear meshes and final drives along the line of action, "
    "half shafts.",
    source="§3.3.1, Fig. 3.2",
    params=(Param("ra", "m or 1", "lever of body a: the pinion's pitch radius (a mesh) or 1 (a shaft)"),
            Param("rb", "m or 1", "lever of body b (negative through a reverse idler)"),
            Param("k", "N/m or N m/rad", "stiffness", ge=0.0),
            Param("c", "N s/m or N m s/rad", "damping", ge=0.0),
            Param("clearance", "m or rad", "half of the total play (0: none, the damper always acts)", ge=0.0),
            Param("ramp", "m or rad", "contact-damping ramp length", ge=0.0),
            Param("stiffening", "(rad/s)^-2", "a of k (1 + a w^2), w the speed of body 'stiff'", ge=0.0)),
    index=(Index("a", BODY), Index("b", BODY), Index("stiff", BODY, "the body whose speed stiffens the spring"),
           Index("force", REC, "F along d"), Index("energy", REC, "elastic energy"),
           Index("loss", ACC, "damping loss")))
SP_RA, SP_RB, SP_K, SP_C, SP_CLR, SP_RAMP, SP_A = SPRING.p_cols("ra", "rb", "k", "c", "clearance", "ramp", "stiffening")
SI_A, SI_B, SI_STIFF, SI_REC, SI_PE, SI_ACC = SPRING.i_cols("a", "b", "stiff", "force", "energy", "loss")


@jitable(inline=True)
def k_spring(p, ix, nq, y, f, rec):
    """DMF arc spring (stiffness k0 (1 + a w^2) rising with the engine speed), splined hubs with
    clearance, gear meshes and final drives with backlash along the line of action (d = r_p th_p -
    r_g th_g, r_g negative through the reverse idler), half shafts: :func:`laws.spring_damper`."""
    a, b, s = ix[SI_A], ix[SI_B], ix[SI_STIFF]
    ra, rb = p[SP_RA], p[SP_RB]
    d = ra * y[a] - rb * y[b]
    dd = ra * y[nq + a] - rb * y[nq + b]
    ws = y[nq + s]
    stiff = 1.0 + p[SP_A] * ws * ws
    F, P, pe = spring_damper(d, dd, p[SP_K] * stiff, p[SP_C], p[SP_CLR], p[SP_RAMP])
    pair(f, nq, a, b, ra, rb, F)
    rec[ix[SI_REC]] = F
    rec[ix[SI_PE]] = pe
    add_at(f, ix[SI_ACC], P)


# --------------------------------------------------------------------------- losses and brakes
LOSS = Component(
    "loss", "A dissipative torque or force on one body, T = -(T_c tanh(w / w_eps) + c w) with T_c = T_0 + "
    "g u(t): bearings, idle-gear churning, brakes (the input a pressure).",
    source="§3.3.1; Eq. 3.12 (brakes); Eq. 7.5-7.6 (T_B)",
    params=(Param("T_c", "N m or N", "constant (Coulomb) part", ge=0.0),
            Param("c", "N m s/rad or N s/m", "viscous part", ge=0.0),
            Param("w_eps", "rad/s or m/s", "regularisation of the Coulomb sign", gt=0.0),
            Param("gain", "N m per input unit", "g: the input's share of T_c")),
    index=(Index("body", BODY), Index("input", CHANNEL, "-1: none"), Index("loss", ACC), Index("torque", REC)))
LO_TC, LO_C, LO_EPS, LO_GAIN = LOSS.p_cols("T_c", "c", "w_eps", "gain")
LI_Q, LI_U, LI_ACC, LI_REC = LOSS.i_cols("body", "input", "loss", "torque")


@jitable(inline=True)
def k_loss(p, ix, nq, y, u, f, rec):
    """Bearing losses (constant torque, §3.3.1), idle-gear churning and needle bearings, the front
    brakes on the wheels and the rear brakes on the vehicle (Eq. 3.12: T_c = g k p with the pressure
    an input): :func:`laws.coulomb_viscous`, the law of the magnetic-gearbox BearingLoss."""
    q = ix[LI_Q]
    Tc = p[LO_TC] + p[LO_GAIN] * u[ix[LI_U]]
    w = y[nq + q]
    T = coulomb_viscous(w, Tc, p[LO_C], p[LO_EPS])
    add_at(f, nq + q, T)
    add_at(f, ix[LI_ACC], -T * w)
    rec[ix[LI_REC]] = T


# --------------------------------------------------------------------------- engine
ENGINE = Component(
    "engine", "The engine torque input on the DMF primary mass plus an idle governor.",
    source="§3.5",
    params=(Param("idle_speed", "rad/s", "governor target", ge=0.0),
            Param("idle_gain", "N m s/rad", "governor gain", ge=0.0),
            Param("idle_torque_max", "N m", "governor limit", ge=0.0)),
    index=(Index("body", BODY), Index("torque", CHANNEL, "engine torque channel"), Index("work", ACC),
           Index("torque_out", REC)))
EN_IDLE, EN_GAIN, EN_TMAX = ENGINE.p_cols("idle_speed", "idle_gain", "idle_torque_max")
EI_Q, EI_U, EI_ACC, EI_REC = ENGINE.i_cols("body", "torque", "work", "torque_out")


@jitable(inline=True)
def k_engine(p, ix, nq, y, u, f, rec):
    """Engine torque on the DMF primary mass: the input channel plus an idle governor
    min(max(0, g (w_idle - w)), T_gov) that keeps a declutched engine running (limited: it cannot
    drive the car against its brakes)."""
    q = ix[EI_Q]
    w = y[nq + q]
    e = p[EN_IDLE] - w
    gov = sel(e > 0.0, np.minimum(p[EN_GAIN] * e, p[EN_TMAX]), 0.0)
    T = u[ix[EI_U]] + gov
    add_at(f, nq + q, T)
    add_at(f, ix[EI_ACC], T * w)
    rec[ix[EI_REC]] = T


# --------------------------------------------------------------------------- tyre and road
TYRE = Component(
    "tyre", "The driven wheels on the road: Pacejka's magic formula at the transient slip (a first-order "
    "state with relaxation length).",
    source="Pacejka's magic formula with a relaxation length (§3.3)",
    params=(Param("B", "1", "stiffness factor", gt=0.0),
            Param("C", "1", "shape factor", gt=0.0),
            Param("D", "N", "peak force", gt=0.0),
            Param("E", "1", "curvature factor", le=1.0),
            Param("radius", "m", "wheel radius", gt=0.0),
            Param("relaxation", "m", "relaxation length", gt=0.0),
            Param("v_min", "m/s", "floor speed of the slip", gt=0.0)),
    index=(Index("wheel", BODY), Index("vehicle", BODY), Index("slip", STATE), Index("loss", ACC),
           Index("force", REC)))
TY_B, TY_C, TY_D, TY_E, TY_R, TY_SIGMA, TY_VMIN = TYRE.p_cols("B", "C", "D", "E", "radius", "relaxation", "v_min")
TI_W, TI_V, TI_K, TI_ACC, TI_REC = TYRE.i_cols("wheel", "vehicle", "slip", "loss", "force")


@jitable(inline=True)
def k_tyre(p, ix, nq, y, f, rec):
    """Driven wheels on the road: Pacejka longitudinal force at the transient slip kappa (a state):
    sigma dkappa/dt = (w r - V) - max(|V|, V_min) kappa (relaxation length sigma; the floor speed
    keeps the slip finite at standstill). -F_x r on the wheels, +F_x on the vehicle."""
    w, V, ks = ix[TI_W], ix[TI_V], 2 * nq + ix[TI_K]
    kappa = y[ks]
    r, sig = p[TY_R], p[TY_SIGMA]
    Fx = magic_formula(kappa, p[TY_B], p[TY_C], p[TY_D], p[TY_E])
    ww, VV = y[nq + w], y[nq + V]
    slip_v = ww * r - VV
    fast = np.abs(VV) > p[TY_VMIN]
    Vf = sel(fast, np.abs(VV), p[TY_VMIN])
    add_at(f, nq + w, -Fx * r)
    add_at(f, nq + V, Fx)
    add_at(f, ks, (slip_v - Vf * kappa) / sig)
    add_at(f, ix[TI_ACC], Fx * slip_v)
    rec[ix[TI_REC]] = Fx


ROAD = Component(
    "road", "The road load F = -(f_const + f0 tanh(v / v_eps) + f1 v + f2 v |v|) (Eq. 3.1-3.3, 5.16, 7.6).",
    source="Eq. 3.1-3.3, 5.16, 7.6",
    params=(Param("f_const", "N", "slope"),
            Param("f0", "N", "rolling resistance", ge=0.0),
            Param("f1", "N s/m", "viscous", ge=0.0),
            Param("f2", "N s^2/m^2", "aerodynamic", ge=0.0),
            Param("v_eps", "m/s", "regularisation of the sign", gt=0.0)),
    index=(Index("body", BODY), Index("loss", ACC), Index("force", REC)))
RO_FC, RO_F0, RO_F1, RO_F2, RO_EPS = ROAD.p_cols("f_const", "f0", "f1", "f2", "v_eps")
RI_Q, RI_ACC, RI_REC = ROAD.i_cols("body", "loss", "force")


@jitable(inline=True)
def k_road(p, ix, nq, y, f, rec):
    """Vehicle road load, Eq. 3.1-3.3: slope, rolling resistance, viscous and aerodynamic drag
    (:func:`laws.road_load`, the law of the magnetic-gearbox VehicleLoad)."""
    q = ix[RI_Q]
    V = y[nq + q]
    F = road_load(V, p[RO_FC], p[RO_F0], p[RO_F1], p[RO_F2], p[RO_EPS])
    add_at(f, nq + q, F)
    add_at(f, ix[RI_ACC], -F * V)
    rec[ix[RI_REC]] = F


# --------------------------------------------------------------------------- fork and shift finger
FORK = Component(
    "fork", "A shift fork on a synchroniser sleeve, driven by the actuator's piston displacement through the "
    "shift finger's clearance.",
    source="§3.3.2",
    params=(Param("k", "N/m", "bending stiffness of the fork", gt=0.0),
            Param("c", "N s/m", "damping", ge=0.0),
            Param("clearance", "m", "shift-finger clearance (each side)", ge=0.0),
            Param("ramp", "m", "contact-damping ramp", ge=0.0)),
    index=(Index("sleeve", BODY), Index("actuator", CHANNEL, "piston displacement channel"), Index("work", ACC),
           Index("force", REC)))
FO_K, FO_C, FO_CLR, FO_RAMP = FORK.p_cols("k", "c", "clearance", "ramp")
FI_Q, FI_U, FI_ACC, FI_REC = FORK.i_cols("sleeve", "actuator", "work", "force")


@jitable(inline=True)
def k_fork(p, ix, nq, y, u, du, f, rec):
    """Shift fork driven by the actuator piston displacement u(t) through the bending stiffness of its
    arms and the clearance of the shift finger in the fork gate: F = k dz + c r(dz) (u' - v) with dz the
    deadzone of u - x. Its work on the sleeve enters the energy account as input."""
    q = ix[FI_Q]
    x, v = y[q], y[nq + q]
    F, P, pe = spring_damper(u[ix[FI_U]] - x, du[ix[FI_U]] - v, p[FO_K], p[FO_C], p[FO_CLR], p[FO_RAMP])
    add_at(f, nq + q, F)
    add_at(f, ix[FI_ACC], F * v)
    rec[ix[FI_REC]] = F


# --------------------------------------------------------------------------- synchroniser
SYNC = Component(
    "sync", "A cone synchroniser (§3.3.2, Eq. 3.4) on the hub of an output shaft between two idle gears "
    "(dct.synchroniser.SynchroniserParams.kernel_row fills the row); its mode and references are discrete "
    "states, switched by the state machine of SYNC_TABLE.",
    source="§3.3.2, Fig. 3.3-3.5, Eq. 3.4",
    params=(Param("x_ring", "m", "sleeve travel to the blocker ring", gt=0.0),
            Param("x_dog", "m", "travel to the dogs", gt=0.0),
            Param("x_end", "m", "travel to the end stop", gt=0.0),
            Param("ring_travel", "m", "axial travel of the ring chamfers", ge=0.0),
            Param("sin_roof", "1", "sin of the chamfer roof angle", ge=0.0, le=1.0),
            Param("cos_roof", "1", "cos of the roof angle", ge=0.0, le=1.0),
            Param("r_teeth", "m", "tooth radius", gt=0.0),
            Param("k_contact", "N/m", "chamfer and end-stop contact stiffness", gt=0.0),
            Param("c_contact", "N s/m", "contact damping", ge=0.0),
            Param("ramp_contact", "m", "contact-damping ramp", gt=0.0),
            Param("cone", "m", "cone torque per axial force, d_r mu / (2 sin alpha_r) (Eq. 3.4)", ge=0.0),
            Param("k_dog", "N m/rad", "dog contact stiffness", gt=0.0),
            Param("c_dog", "N m s/rad", "dog contact damping", ge=0.0),
            Param("dog_half", "rad", "half of the dog backlash", ge=0.0),
            Param("ramp_dog", "rad", "dog damping ramp", gt=0.0),
            Param("detent_preload", "N", "detent ball preload", ge=0.0),
            Param("detent_k_tan", "N/m", "detent stiffness times the flank's tangent", ge=0.0),
            Param("detent_factor", "1", "(tan + mu) / (1 - mu tan) of the detent flank", ge=0.0),
            Param("x_pop", "m", "travel at which the detent ball pops out", gt=0.0),
            Param("x_reg", "m", "regularisation of the detent's sign", gt=0.0),
            Param("c_sleeve", "N s/m", "oil-film damping", ge=0.0),
            Param("mu_dog", "1", "friction hold of engaged dogs (back taper)", ge=0.0),
            Param("v_eps", "m/s", "regularisation of the hold's sign", gt=0.0),
            Param("h_ring", "m", "hysteresis of the pull-back behind the ring", ge=0.0),
            Param("h_dog", "m", "hysteresis of the pull-back behind the dogs", ge=0.0)),
    index=(Index("sleeve", BODY, "axial position of the sleeve"), Index("hub", BODY, "the output shaft"),
           Index("gear_minus", BODY, "idle gear on side -1 (the hub: an end stop)"),
           Index("gear_plus", BODY, "idle gear on side +1"), Index("z", ZSLOT, "first of its NZ_SYNC discrete states"),
           Index("loss", ACC, "contact, cone and dog losses"), Index("sleeve_loss", ACC, "detent and oil film"),
           Index("axial_force", REC, "on the shaft (to the bearings)"), Index("cone_torque", REC),
           Index("dog_torque", REC), Index("contact_force", REC), Index("energy", REC),
           Index("guards", GUARD, "first of its two guards")))
(SY_XRING, SY_XDOG, SY_XEND, SY_TRAVEL, SY_SIN, SY_COS, SY_RC, SY_KC, SY_CC, SY_RAMPC, SY_CONE, SY_DOGK, SY_DOGC,
 SY_DOGHALF, SY_DOGRAMP, SY_DETF0, SY_DETKT, SY_DETF, SY_XPOP, SY_XR, SY_CS, SY_MUDOG, SY_VEPS, SY_HRING,
 SY_HDOG) = SYNC.p_cols(*(p.name for p in SYNC.params))
NP_SYNC = SYNC.n_params
(YI_X, YI_HUB, YI_GM, YI_GP, YI_Z, YI_ACC, YI_ACCS, YI_RAX, YI_RCONE, YI_RDOG, YI_RN, YI_PE, YI_G) = SYNC.i_cols(
    "sleeve", "hub", "gear_minus", "gear_plus", "z", "loss", "sleeve_loss", "axial_force", "cone_torque", "dog_torque",
    "contact_force", "energy", "guards")


@jitable(inline=True)
def k_sync(p, ix, nq, y, z, f, rec):
    """Cone synchroniser (§3.3.2, Fig. 3.3-3.5, Eq. 3.4) on the hub of a secondary shaft, between two
    idle gears; sleeve axial position x (+ towards the gear on side +1). In every mode the plunger ball
    detent and the oil film act on the sleeve; the mode (a discrete state) says which contact is live:

    blocked     the sleeve chamfers press on the blocker ring (held at its index stop): a penalty
                contact of normal penetration (s x - x_ring) sin(theta) (s the side, theta the roof
                angle); the axial part of the normal force presses the cone, T_s = F d_r mu /
                (2 sin alpha_r) (Eq. 3.4), sliding against the slip (its sign fixed at ring contact);
    ring_index  after synchronism the chamfer cam turns ring and gear (stuck on the cone) back through
                the ring play: penetration (s x - x_ring) sin(theta) - sigma r_c (phi - phi_ref) cos(theta)
                with phi = theta_gear - theta_hub, so the sleeve pushes the gear round and the gear
                pushes the sleeve back (the index torque of the chamfers);
    free_fly    free travel to the gear's dog teeth;
    dog_index   the sleeve teeth met the dog chamfers off the gaps: the same cam with x_dog, turning the
                gear alone to the nearest gap (the second bump of the "double bump");
    engaged     the dogs are in: torsional contact with the dog backlash around the gap centre, axial
                end stop at x_end, and a friction hold mu_dog |T_dog| / r_c against pulling out under
                load (the back taper of the dog teeth).
    Contacts are penalty springs with damping faded in over a ramp (continuous forces: the bumps and
    the dog impacts are force histories for the bearings). Reported: the axial force on the shaft (all
    forces of the shaft-side parts on the sleeve, reversed: goes to the bearings), cone torque, dog
    torque, contact normal force, elastic energy."""
    xq, hub, zo = ix[YI_X], ix[YI_HUB], ix[YI_Z]
    mode = z[zo + Z_MODE]
    side = z[zo + Z_SIDE]
    slip_sign = z[zo + Z_SLIP]
    g = sel(side > 0.0, ix[YI_GP], ix[YI_GM])
    x, v = y[xq], y[nq + xq]
    phi = pick(y, g) - y[hub]
    dphi = pick(y, nq + g) - y[nq + hub]
    # plunger ball detent (laws of SynchroniserParams.detent_force) and oil film
    ax = np.abs(x)
    F_det = sel(ax < p[SY_XPOP], -np.tanh(x / p[SY_XR]) * (p[SY_DETF0] + p[SY_DETKT] * ax) * p[SY_DETF], 0.0)
    F_oil = -p[SY_CS] * v
    # axial contact of the live mode: penetration d = a_x x + a_phi phi + const
    blocked = mode == BLOCKED
    cam = ((mode == INDEX) & (z[zo + Z_BT] == 0.0)) | (mode == DOGCAM)
    engaged = mode == DOG
    live = blocked | cam | engaged
    base = z[zo + Z_XBASE]
    sx = sel(engaged, 1.0, p[SY_SIN])
    a_x = side * sx
    a_phi = sel(cam, -z[zo + Z_SIGMA] * p[SY_RC] * p[SY_COS], 0.0)
    d = sel(live, (side * x - base) * sx + a_phi * (phi - z[zo + Z_PHIREF]), -1.0)
    dd = a_x * v + a_phi * dphi
    N, P_c, pe_c = penalty_contact(d, dd, p[SY_KC], p[SY_CC], p[SY_RAMPC])
    # cone torque while blocked (Eq. 3.4): on the gear -slip_sign T_s, on the hub +slip_sign T_s
    kc = sel(blocked, p[SY_CONE] * p[SY_SIN], 0.0)
    Ts = kc * N
    # dogs: torsional backlash contact around the gap centre, and the friction hold
    mdog = sel(engaged, 1.0, 0.0)
    Td, P_d, pe_d = spring_damper(phi - z[zo + Z_GAP], dphi, p[SY_DOGK] * mdog, p[SY_DOGC] * mdog,
                                             p[SY_DOGHALF], p[SY_DOGRAMP])
    F_fr = -p[SY_MUDOG] / p[SY_RC] * mdog * np.abs(Td) * np.tanh(v / p[SY_VEPS])
    # forces
    Tg = -slip_sign * Ts - Td - N * a_phi
    add_at(f, nq + xq, F_det + F_oil + F_fr - N * a_x)
    add_at(f, nq + g, Tg)
    add_at(f, nq + hub, -Tg)
    add_at(f, ix[YI_ACC], P_c + P_d + slip_sign * Ts * dphi - F_fr * v)
    add_at(f, ix[YI_ACCS], -(F_det + F_oil) * v)
    rec[ix[YI_RAX]] = N * a_x - F_det - F_oil - F_fr
    rec[ix[YI_RCONE]] = -slip_sign * Ts
    rec[ix[YI_RDOG]] = Td
    rec[ix[YI_RN]] = N
    rec[ix[YI_PE]] = pe_c + pe_d


# The synchroniser's state machine, written once: for each mode its two guards, each the quantity
# that fires crossing zero upwards (g_sync computes them), the transition it fires (a method of
# dct.synchroniser.SyncUnit that sets the new mode and the references its contacts need) and the modes
# that transition may lead to. Hysteresis (h_ring, h_dog) keeps a bouncing sleeve from switching back.
(Q_NEVER, Q_RING, Q_SYNC, Q_RING_CAM, Q_DOGS, Q_DOG_CAM, Q_END, Q_BACK_RING, Q_BACK_DOG) = range(9)
GUARD_QUANTITIES = {
    Q_NEVER: "never fires",
    Q_RING: "|x| - x_ring: the chamfers reach the blocker ring",
    Q_SYNC: "-sign(slip0) slip: the cone brought the gear to the hub speed",
    Q_RING_CAM: "the gear turned through the ring play (block-through: the sleeve passed the chamfers)",
    Q_DOGS: "side x - x_dog: the sleeve teeth reach the gear dogs",
    Q_DOG_CAM: "the gear turned to the edge of a dog gap",
    Q_END: "side x - x_end: the sleeve on its end stop (once)",
    Q_BACK_RING: "x_ring - h_ring - side x: pulled back behind the ring",
    Q_BACK_DOG: "x_dog - h_dog - side x: pulled back behind the dogs",
}
#: mode: ((guard 0 quantity, transition, its target modes), (guard 1 ...))
SYNC_TABLE = {
    FREE: ((Q_RING, "reach_ring", (BLOCKED, INDEX)), (Q_NEVER, "", ())),
    BLOCKED: ((Q_SYNC, "synchronised", (INDEX,)), (Q_BACK_RING, "retract", (FREE,))),
    INDEX: ((Q_RING_CAM, "ring_passed", (FLY,)), (Q_BACK_RING, "retract", (FREE,))),
    FLY: ((Q_DOGS, "reach_dogs", (DOG, DOGCAM)), (Q_BACK_RING, "released", (FREE,))),
    DOGCAM: ((Q_DOG_CAM, "dogs_indexed", (DOG,)), (Q_BACK_DOG, "dogs_rejected", (FLY,))),
    DOG: ((Q_END, "end_stop", (DOG,)), (Q_BACK_DOG, "dogs_released", (FLY,))),
}
#: (mode, guard) -> quantity: the table as the compiled guards read it
SYNC_GUARDS = np.array([[SYNC_TABLE[m][k][0] for k in range(2)] for m in range(len(SYNC_MODES))], np.int64)


@jitable
def g_sync(p, ix, nq, y, z, g):
    """Guards of one synchroniser: the two quantities :data:`SYNC_TABLE` names for its mode."""
    zo = ix[YI_Z]
    mode = z[zo + Z_MODE]
    side = z[zo + Z_SIDE]
    gq = sel(side > 0.0, ix[YI_GP], ix[YI_GM])
    x = y[ix[YI_X]]
    sx = side * x
    slip = pick(y, nq + gq) - y[nq + ix[YI_HUB]]
    # the cams end when the gear has turned through the angle they must turn it (Z_TRAVEL, rad): the
    # ring aligned with the sleeve teeth, the dogs at the edge of a gap; a block-through passes the
    # ring by the axial travel of its chamfers
    turned = z[zo + Z_SIGMA] * (pick(y, gq) - y[ix[YI_HUB]] - z[zo + Z_PHIREF]) - z[zo + Z_TRAVEL]
    passed = sx - z[zo + Z_XBASE] - p[SY_TRAVEL]
    ring, sync = np.abs(x) - p[SY_XRING], -z[zo + Z_SLIP] * slip
    ring_cam, dogs = sel(z[zo + Z_BT] > 0.0, passed, turned), sx - p[SY_XDOG]
    end = sel(z[zo + Z_ENGAGED] > 0.0, -1.0, sx - p[SY_XEND])
    back_ring, back_dog = p[SY_XRING] - p[SY_HRING] - sx, p[SY_XDOG] - p[SY_HDOG] - sx
    for k in range(2):
        q = entry(SYNC_GUARDS, mode, k)
        g[ix[YI_G] + k] = sel(q == Q_RING, ring, sel(q == Q_SYNC, sync, sel(q == Q_RING_CAM, ring_cam, sel(
            q == Q_DOGS, dogs, sel(q == Q_DOG_CAM, turned, sel(q == Q_END, end, sel(
                q == Q_BACK_RING, back_ring, sel(q == Q_BACK_DOG, back_dog, -1.0))))))))


# --------------------------------------------------------------------------- clutch with its control
CLUTCH = Component(
    "clutch", "A clutch between the drum and a driven disc with its control (§3.4): open, the recorded "
    "capacity, a ramp, the hand-over, or the engine-speed PI; the phase and its targets are discrete states.",
    source="§3.4",
    params=(Param("w_tol", "rad/s", "friction regularisation", gt=0.0),
            Param("kp", "N m s/rad", "PI gain", ge=0.0),
            Param("ki", "N m/rad", "PI integral gain", ge=0.0),
            Param("t_aw", "s", "anti-windup time", gt=0.0),
            Param("J_engine", "kg m^2", "inertia of the engine side (feed-forward)", gt=0.0),
            Param("capacity_max", "N m", "largest transmissible torque", gt=0.0),
            Param("margin", "1", "hand-over margin on the engine torque", ge=0.0),
            Param("w_lock", "rad/s", "slip at which the speed control locks up", gt=0.0)),
    index=(Index("drum", BODY), Index("disc", BODY), Index("engine", BODY), Index("capacity", CHANNEL,
           "recorded capacity channel"), Index("engine_torque", CHANNEL), Index("integral", STATE, "PI integral"),
           Index("z", ZSLOT, "first of its NZ_CLUTCH discrete states"), Index("torque", REC),
           Index("capacity_out", REC), Index("loss", ACC), Index("guards", GUARD, "first of its two guards")))
CL_WTOL, CL_KP, CL_KI, CL_TAW, CL_JE, CL_CMAX, CL_MARGIN, CL_WLOCK = CLUTCH.p_cols(
    "w_tol", "kp", "ki", "t_aw", "J_engine", "capacity_max", "margin", "w_lock")
(CI_D, CI_K, CI_E, CI_U, CI_UE, CI_S, CI_Z, CI_REC, CI_RECC, CI_ACC, CI_G) = CLUTCH.i_cols(
    "drum", "disc", "engine", "capacity", "engine_torque", "integral", "z", "torque", "capacity_out", "loss", "guards")


@jitable
def ramp01(t, t0, t1):
    """0 before t0, 1 after t1, linear between."""
    return np.minimum(np.maximum((t - t0) / (t1 - t0), 0.0), 1.0)


@jitable(inline=True)
def k_clutch(p, ix, nq, t, y, u, z, f, rec):
    """Dry clutch between the drum and a driven disc: T = C tanh(slip / w_tol) (bounded by the
    transmissible torque C, zero when open, no chattering), C from the clutch-control phase:

    open 0; input: the recorded channel (open loop); ramp: C0 -> C1 over [t0, t1] (torque phase of the
    on-coming clutch, lock-up); hand-over: the off-going clutch keeps (1 + m) (|T_e| - C_on)+ so the
    engine torque is always carried while the on-coming ramp C_on takes it over; speed control: the
    engine-speed controller of launch and inertia phase, the PI of :func:`laws.pid_law`,
        C = sg (T_e + J_e s0 / (t1 - t0) [t < t1] + Kp e + Ki I),  e = w_e - w_target,
        w_target = A + B w_disc + s0 (1 - ramp(t; t0, t1)),
    clipped to [0, C_max] with back-calculation anti-windup dI/dt = e + (C - sg u) / (sg Ki T_aw)
    (sg = +1 when the engine must be held down or pulled down, -1 when the clutch must pull it up)."""
    dq, kq, eq, zo, si = ix[CI_D], ix[CI_K], ix[CI_E], ix[CI_Z], 2 * nq + ix[CI_S]
    ph = z[zo + ZC_PHASE]
    t0, t1 = z[zo + ZC_T0], z[zo + ZC_T1]
    C0, C1, s0, sg = z[zo + ZC_C0], z[zo + ZC_C1], z[zo + ZC_S0], z[zo + ZC_SG]
    Te = u[ix[CI_UE]]
    rr = ramp01(t, t0, t1)
    C_ramp = C0 + (C1 - C0) * rr
    C_hand = (1.0 + p[CL_MARGIN]) * np.maximum(np.abs(Te) - C_ramp, 0.0)
    # speed control: the PI of laws.pid_law, its gains signed by sg (the same law as the magnetic
    # gearbox's speed controller)
    we, wk = y[nq + eq], y[nq + kq]
    Ii = y[si]
    e = we - (z[zo + ZC_A] + z[zo + ZC_B] * wk + s0 * (1.0 - rr))
    ff = sel(t < t1, p[CL_JE] * s0 / (t1 - t0), 0.0)
    Csp, rate_i, _ = pid_law(e, Ii, e, sg * p[CL_KP], sg * p[CL_KI], 0.0, 1.0, sg * (Te + ff), 0.0, p[CL_CMAX],
                             p[CL_TAW])
    speed = ph == SPEED
    C = sel(ph == INPUT, u[ix[CI_U]], sel(ph == RAMP, C_ramp, sel(ph == HANDOVER, C_hand, sel(speed, Csp, 0.0))))
    slip = y[nq + dq] - wk
    T = regularised_friction(C, slip, p[CL_WTOL])
    add_at(f, nq + dq, -T)
    add_at(f, nq + kq, T)
    add_at(f, si, sel(speed, rate_i, 0.0))
    add_at(f, ix[CI_ACC], T * slip)
    rec[ix[CI_REC]] = T
    rec[ix[CI_RECC]] = C


@jitable(inline=True)
def g_clutch(p, ix, nq, t, y, z, g):
    """Guards of one clutch control: its next scheduled time; in speed control the slip falling below
    w_lock (the clutch has caught the engine: lock-up); while it holds the engine, the engine speed
    falling below the stall floor (anti-stall: the clutch lets go)."""
    zo = ix[CI_Z]
    slip = y[nq + ix[CI_D]] - y[nq + ix[CI_K]]
    floor = z[zo + ZC_FLOOR]
    g[ix[CI_G]] = t - z[zo + ZC_TNEXT]
    g[ix[CI_G] + 1] = sel(z[zo + ZC_PHASE] == SPEED, p[CL_WLOCK] - np.abs(slip),
                          sel((z[zo + ZC_PHASE] == RAMP) & (floor > 0.0), floor - y[nq + ix[CI_E]], -1.0))


# --------------------------------------------------------------------------- magnetic gear coupling
PMG = Component(
    "pmg", "A coaxial magnetic gear between a sun and a ring shaft, carrier held (Eq. 5.11-5.12) or a FEM "
    "torque map, engaged by an axially moving carrier (§7.4). With a map, the row continues with the grid "
    "theta_s (n_x values), the grid theta_r (n_y), T_sun and T_ring (n_x n_y each, row-major): each grid "
    "one period longer than the map, its first row and column repeated.",
    source="Eq. 5.11-5.12, §7.4",
    params=(Param("n_s", "1", "sun pole pairs", ge=1.0),
            Param("n_r", "1", "ring pole pairs", ge=1.0),
            Param("T_max", "N m", "pull-out torque of the sun", ge=0.0),
            Param("phi", "rad", "phase of the load angle"),
            Param("damping", "N m s/rad", "Rayleigh damping D", ge=0.0),
            Param("c_a", "1", "engagement before the shift", ge=0.0, le=1.0),
            Param("c_b", "1", "engagement after it", ge=0.0, le=1.0),
            Param("t0", "s", "start of the carrier's travel"),
            Param("t1", "s", "its end"),
            Param("shape", "1", "0 linear, 1 tanh", ge=0.0, le=1.0),
            Param("mapped", "1", "1: a torque map follows", ge=0.0, le=1.0),
            Param("n_x", "1", "map grid points in theta_s", ge=0.0),
            Param("n_y", "1", "in theta_r", ge=0.0),
            Param("period_x", "rad", "map period in theta_s", ge=0.0),
            Param("period_y", "rad", "in theta_r", ge=0.0)),
    index=(Index("sun", BODY), Index("ring", BODY), Index("loss", ACC, "damping"),
           Index("field_work", ACC, "the carrier's work on the field"), Index("T_sun", REC), Index("T_ring", REC),
           Index("engagement", REC), Index("load_angle", REC), Index("energy", REC)),
    table=True)
(PM_NS, PM_NR, PM_TMAX, PM_PHI, PM_D, PM_CA, PM_CB, PM_T0, PM_T1, PM_SHAPE, PM_MAP, PM_NX, PM_NY, PM_PX,
 PM_PY) = PMG.p_cols(*(p.name for p in PMG.params))
NP_PMG = PMG.n_params
(MI_S, MI_R, MI_ACC, MI_ACCW, MI_RS, MI_RR, MI_RC, MI_PSI, MI_PE) = PMG.i_cols(
    "sun", "ring", "loss", "field_work", "T_sun", "T_ring", "engagement", "load_angle", "energy")


@jitable(inline=True)
def k_pmg(p, ix, nq, t, y, f, rec):
    """Coaxial magnetic gear between a sun shaft and a ring shaft, carrier held (thesis Eq. 5.11-5.12,
    :func:`laws.pmg_sine`), or a FEM torque map T_sun, T_ring(theta_s, theta_r) interpolated
    bilinearly over one period in each angle. Its engagement c(t) follows the axially moving carrier
    of §7.4 (:func:`laws.shaped_ramp` from c_a to c_b over [t0, t1]). The carrier's work on the
    field, -c' U_max cos(psi) (the coupling energy changes at fixed angles), enters the energy
    account as input; a map stores no energy, so all its work on the shafts is counted there."""
    a, b = ix[MI_S], ix[MI_R]
    ns, nr = p[PM_NS], p[PM_NR]
    x, dx = shaped_ramp((t - p[PM_T0]) / (p[PM_T1] - p[PM_T0]), p[PM_SHAPE])
    c = p[PM_CA] + (p[PM_CB] - p[PM_CA]) * x
    dc = (p[PM_CB] - p[PM_CA]) * dx / (p[PM_T1] - p[PM_T0])
    psi = ns * y[a] + nr * y[b] + p[PM_PHI]
    psid = ns * y[nq + a] + nr * y[nq + b]
    Ms, Mr, Pd, U = pmg_sine(psi, psid, c, p[PM_TMAX], ns, nr, p[PM_D])
    mapped = p[PM_MAP] > 0.5
    if mapped:
        nx, ny = int(p[PM_NX]), int(p[PM_NY])
        o = NP_PMG
        gx, gy = p[o:o + nx], p[o + nx:o + nx + ny]
        o2 = o + nx + ny
        Tsm, Trm = p[o2:o2 + nx * ny], p[o2 + nx * ny:o2 + 2 * nx * ny]
        # the map's angles within its first period (its grid is one period long plus the repeat)
        xs = gx[0] + np.mod(y[a] - gx[0], p[PM_PX])
        xr = gy[0] + np.mod(y[b] - gy[0], p[PM_PY])
        dmp = c * p[PM_D] * psid
        Ms = c * bilinear(xs, xr, gx, gy, Tsm) - ns * dmp
        Mr = c * bilinear(xs, xr, gx, gy, Trm) - nr * dmp
        U = 0.0 * U
    add_at(f, nq + a, Ms)
    add_at(f, nq + b, Mr)
    add_at(f, ix[MI_ACC], Pd)
    # the field's work: -c' U_max cos(psi) = (c' / c) U ... written without the division by c
    add_at(f, ix[MI_ACCW], sel(mapped, Ms * y[nq + a] + Mr * y[nq + b] + Pd, -dc * p[PM_TMAX] / ns * np.cos(psi)))
    rec[ix[MI_RS]] = Ms
    rec[ix[MI_RR]] = Mr
    rec[ix[MI_RC]] = c
    rec[ix[MI_PSI]] = psi
    rec[ix[MI_PE]] = U


# --------------------------------------------------------------------------- drive with speed control
DRIVE = Component(
    "drive", "The torque source of a magnetic gearbox (Fig. 7.18) with its throttle: an electric motor "
    "T = TVO (T_M0 - k_M w)+ (Eq. 7.5) or an engine map (Eq. 5.15), the driver's TVO blended with a PID on "
    "the speed error to the on-coming gear's synchronous speed (§7.3-7.4). With an engine map, the row "
    "continues with the speed grid (rad/s, n_w values), the TVO grid (n_v) and the torque (n_w n_v, row-major).",
    source="Eq. 5.15, 7.5, 7.14; §7.3-7.4",
    params=(Param("source", "1", "0 electric motor, 1 engine map", ge=0.0, le=1.0),
            Param("T_M0", "N m", "motor stall torque", ge=0.0),
            Param("k_M", "N m s/rad", "motor torque slope", ge=0.0),
            Param("ratio", "1", "synchronous speed over the output speed"),
            Param("kp", "1/(rad/s)", "PID gain"),
            Param("ki", "1/rad", "integral gain"),
            Param("kd", "s/rad", "derivative gain"),
            Param("t_f", "s", "derivative filter", gt=0.0),
            Param("t_aw", "s", "anti-windup time", ge=0.0),
            Param("t1", "s", "start of disengaging"),
            Param("t2", "s", "neutral"),
            Param("c0", "s", "control start"),
            Param("c1", "s", "control end"),
            Param("t4", "s", "start of engaging"),
            Param("t5", "s", "engaged"),
            Param("shape", "1", "blending: 0 linear, 1 tanh", ge=0.0, le=1.0),
            Param("n_w", "1", "engine map speed points", ge=0.0),
            Param("n_v", "1", "engine map TVO points", ge=0.0)),
    index=(Index("input", BODY, "the driven shaft"), Index("output", BODY, "the shaft whose speed is the target"),
           Index("integral", STATE), Index("filtered_error", STATE), Index("driver", CHANNEL, "the driver's TVO"),
           Index("work", ACC), Index("torque", REC), Index("tvo", REC), Index("driver_tvo", REC),
           Index("control", REC, "the PID's output"), Index("speed_error", REC)),
    table=True)
(DR_KIND, DR_T0, DR_K, DR_RATIO, DR_KP, DR_KI, DR_KD, DR_TF, DR_TAW, DR_T1, DR_T2, DR_C0, DR_C1, DR_T4, DR_T5,
 DR_SHAPE, DR_NW, DR_NV) = DRIVE.p_cols(*(p.name for p in DRIVE.params))
NP_DRIVE = DRIVE.n_params
(DI_IN, DI_OUT, DI_I, DI_EF, DI_U, DI_ACC, DI_RT, DI_RTVO, DI_RD, DI_RU, DI_RE) = DRIVE.i_cols(
    "input", "output", "integral", "filtered_error", "driver", "work", "torque", "tvo", "driver_tvo", "control",
    "speed_error")


@jitable(inline=True)
def k_drive(p, ix, nq, t, y, u, f, rec):
    """Torque source of a magnetic gearbox (Fig. 7.18) with its throttle: an electric motor
    T = TVO (T_M0 - k_M w)+ (Eq. 7.5) or an engine map T(n, TVO) (Eq. 5.15, :func:`laws.bilinear`),
    TVO = w_d d(t) + w_c clip(u / T_avail, 0, 1) blended by :func:`throttle_weights`: the driver's d
    and the PID u (:func:`laws.pid_law`) on the speed error e = ratio w_out - w_in to the synchronous
    speed of the on-coming gear (T_avail the full-throttle torque of a motor, 1 for an engine map).
    Its work T w enters the energy account as input."""
    qi, qo = ix[DI_IN], ix[DI_OUT]
    si, sf = 2 * nq + ix[DI_I], 2 * nq + ix[DI_EF]
    w = y[nq + qi]
    e = p[DR_RATIO] * y[nq + qo] - w
    uu, rate_i, rate_f = pid_law(
        e, y[si], y[sf], p[DR_KP], p[DR_KI], p[DR_KD], p[DR_TF], 0.0, -np.inf, np.inf, p[DR_TAW])
    wd, wc, gate = throttle_weights(t, p[DR_T1], p[DR_T2], p[DR_C0], p[DR_C1], p[DR_T4], p[DR_T5], p[DR_SHAPE])
    electric = p[DR_KIND] < 0.5
    d = u[ix[DI_U]]
    # the controller's throttle is its torque demand over the full-throttle torque (1 for a map)
    avail = sel(electric, motor_torque(w, 1.0, p[DR_T0], p[DR_K])[1], 1.0)
    ok = avail > 0.0
    q = uu / sel(ok, avail, 1.0)
    ctrl = sel(ok, np.minimum(np.maximum(q, 0.0), 1.0), 0.0)
    tvo = wd * d + wc * ctrl
    T = motor_torque(w, tvo, p[DR_T0], p[DR_K])[0]
    if not electric:
        nw, nv = int(p[DR_NW]), int(p[DR_NV])
        o = NP_DRIVE
        T = bilinear(w, tvo, p[o:o + nw], p[o + nw:o + nw + nv], p[o + nw + nv:o + nw + nv + nw * nv])
    add_at(f, nq + qi, T)
    add_at(f, si, gate * rate_i)
    add_at(f, sf, rate_f)
    add_at(f, ix[DI_ACC], T * w)
    rec[ix[DI_RT]] = T
    rec[ix[DI_RTVO]] = tvo
    rec[ix[DI_RD]] = d
    rec[ix[DI_RU]] = uu
    rec[ix[DI_RE]] = e


#: every component type, in the order of the network's tables (dct.network.TYPES)
COMPONENTS = {c.kind: c for c in (SPRING, LOSS, ENGINE, TYRE, ROAD, FORK, SYNC, CLUTCH, PMG, DRIVE)}

# the Jacobian of every kernel, generated from its source by forward-mode automatic differentiation
# (drivetrain.autodiff): jac_<type>(the kernel's arguments, f -> J, rec -> lim) adds d(f)/d(y) to J
(jac_spring, jac_loss, jac_engine, jac_tyre, jac_road, jac_fork, jac_sync, jac_clutch, jac_pmg, jac_drive) = (
    jacobian_kernel(globals()[f"k_{kind}"], globals(), jitable(inline=True), f"jac_{kind}") for kind in COMPONENTS)


if __name__ == "__main__":      # python -m drivetrain.dct.components: write docs/components.md
    from pathlib import Path

    from .declaration import markdown

    target = Path(__file__).resolve().parents[3] / "docs" / "components.md"
    target.write_text(markdown(COMPONENTS))
    print(f"wrote {target}")
