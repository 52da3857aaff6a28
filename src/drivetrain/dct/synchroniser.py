"""Cone synchroniser: parameters, the one state machine of its phases, and a standalone engagement
(thesis §3.3.2, Fig. 3.3-3.5, Eq. 3.4).

The forces of each phase are the ``sync`` component of :mod:`drivetrain.dct.components` (penalty
contacts of the sleeve chamfers on the blocker ring and on the gear dogs, cone torque, dog backlash,
end stop, detent). This module owns what switches between them: :class:`SyncUnit.on_event` turns
a guard crossing into the next mode, with the geometry references the new contact needs. The same
component and the same state machine run inside the DCT driveline and in :func:`engage`, which
builds a three-body network (idle gear, hub, sleeve) around one synchroniser.

Phases (``SYNC_MODES``):

free        presync: the fork pushes the sleeve out of the detent groove towards the blocker ring;
            where the cone cannot block (the index torque of the chamfers exceeds the cone torque,
            T_i > T_s for every force) the sleeve passes it ("block_through");
blocked     the cone torque of Eq. 3.4 brings the idle gear to the hub speed;
ring_index  the chamfer cam turns ring and gear back through the ring play psi_r over the sleeve
            travel r_c psi_r / tan(theta);
free_fly    the sleeve travels to the dogs; the gear drifts under its drag and meets them at the
            angular offset the drift left: inside the dog backlash the teeth pass, else the dog
            chamfers meet (the second bump);
dog_index   the cam turns the gear to the nearest gap over r_c (|offset| - backlash/2) / tan(theta);
engaged     dogs in, torsional dog backlash (the "index" of Fig. 3.13) up to the end stop at x_end
            (lock-up complete).

The transitions, from the one table :data:`drivetrain.dct.components.SYNC_TABLE` (which the compiled
guards read too):

"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ..errors import InputError, SolverError
from ..mechanics import bdf
from . import components as C
from .network import EVAL, GUARDS, JACOBIAN, OUTPUTS, Network, bdf_advance, bdf_start, outputs_over_time, simulate
from .components import BLOCKED, DOG, DOGCAM, FLY, FREE, INDEX, SYNC_MODES

PHASES = SYNC_MODES


def transition_table() -> str:
    """:data:`components.SYNC_TABLE` as text: mode, guard (what crosses zero), transition, target modes."""
    lines = []
    for mode, guards in C.SYNC_TABLE.items():
        for q, transition, targets in guards:
            if transition:
                lines.append(f"    {SYNC_MODES[mode]:<11} {C.GUARD_QUANTITIES[q]}\n"
                             f"    {'':<11}   -> {transition} -> {' / '.join(SYNC_MODES[m] for m in targets)}")
    return "\n".join(lines) + "\n"


if __doc__ is not None:          # python -OO strips docstrings
    __doc__ += transition_table()
MESH_RAMP = 1e-7          # m: contact damping of the gear meshes fades in over 0.1 um of deflection
ANGLE_RAMP = 1e-5         # rad: the same for splines and dogs (contact deflections are ~1e-3 rad)
FORK_RAMP = 1e-5          # m: and for the shift finger in the fork gate
SYNC_W_TOL = 1e-3         # rad/s: a gear within this of the hub speed is already synchronous


@dataclass(frozen=True)
class SynchroniserParams:
    """Defaults: the open Modelica synchroniser (Modelica_TDL Synchronizer3: cone half angle 4.4381 deg, cone mu 0.3, mean friction radius 22 mm, roof angle 56 deg,
    27 dog teeth at 28 mm, sleeve-ring gap 3 mm, sleeve-gear gap 6.12 mm, ring indexing 7 deg, sleeve
    50 g, detent 3.3e4 N/m, 10 N preload, friction 0.2, contact stiffness 1e7 to 1e8 N/m); the rest are
    estimates, marked (est.)."""

    # largest accepted values (lower bounds: __post_init__): a passenger-car synchroniser has a cone
    # radius of 20-60 mm, a 5-12 mm sleeve travel, a 30-200 g sleeve; the contact, fork and detent
    # stiffnesses at most ~100x the Modelica TDL values (a stiffer contact only adds a mode the
    # integrator must resolve), friction coefficients of lubricated steel and brass below 0.5
    UPPER: ClassVar[dict[str, float]] = dict(
        cone_mu=0.5, cone_mean_radius=0.2, chamfer_mu=0.5, teeth=200, tooth_radius=0.2, x_ring=0.05, x_dog=0.05,
        dog_overlap=0.05, ring_play_deg=30.0, dog_backlash_deg=30.0, sleeve_mass=5.0, detent_stiffness=1e7,
        detent_preload=1e3, detent_mu=0.8, detent_flank_deg=89.0, detent_depth=0.01, sleeve_damping=1e4,
        fork_stiffness=1e8, fork_damping=1e4, finger_clearance=0.01, contact_stiffness=1e10, contact_damping=1e5,
        contact_ramp=1e-3, dog_friction=0.5, ring_hysteresis=0.01, dog_hysteresis=0.01, cone_half_angle_deg=45.0,
        roof_angle_deg=90.0)

    cone_half_angle_deg: float = 4.4381
    cone_mu: float = 0.3
    cone_mean_radius: float = 0.022          # m, d_r / 2
    roof_angle_deg: float = 56.0             # chamfer face vs the shaft axis (theta)
    chamfer_mu: float = 0.1                  # (est.) steel on steel, lubricated (blocking check)
    teeth: int = 27
    tooth_radius: float = 0.028              # m, r_c
    x_ring: float = 3.0e-3                   # m, sleeve travel to the ring chamfers
    x_dog: float = 6.12e-3                   # m, sleeve travel to the gear dog chamfers
    dog_overlap: float = 3.0e-3              # m, engagement length of the dogs (Simscape dog clutch: 3 mm)
    ring_play_deg: float = 3.5               # half the 7 deg ring indexing play: the ring sits at one stop
    dog_backlash_deg: float = 1.0            # (est.) circumferential play of sleeve teeth in the dog gaps
    sleeve_mass: float = 0.05                # kg
    detent_stiffness: float = 3.3e4          # N/m
    detent_preload: float = 10.0             # N
    detent_mu: float = 0.2
    detent_flank_deg: float = 45.0           # (est.) V-groove flank angle
    detent_depth: float = 1.0e-3             # (est.) radial depth of the groove: the ball is out beyond x_pop
    sleeve_damping: float = 20.0             # N s/m (est.) oil film
    fork_stiffness: float = 2.0e5            # N/m (est.) fork bending stiffness
    fork_damping: float = 50.0               # N s/m (est.)
    finger_clearance: float = 0.2e-3         # m (est.) shift finger in the fork gate, each side
    contact_stiffness: float = 5.0e7         # N/m, chamfer and end-stop contacts (Modelica TDL: 1e7-1e8)
    contact_damping: float = 600.0           # N s/m (est.) about 0.2 of critical for the sleeve mass
    contact_ramp: float = 1.0e-6             # m (est.) contact damping fades in over 1 um of penetration
    dog_friction: float = 0.1                # (est.) mu of the dog flanks: axial hold under torque (back taper)
    ring_hysteresis: float = 0.5e-3          # m, a sleeve pulled this far back from the ring is released
    dog_hysteresis: float = 0.2e-3           # m, the same for the dogs

    def __post_init__(self):
        for name in ("cone_mu", "cone_mean_radius", "tooth_radius", "x_ring", "sleeve_mass", "fork_stiffness",
                     "dog_overlap", "contact_stiffness", "detent_depth", "ring_hysteresis", "dog_hysteresis"):
            if not getattr(self, name) > 0:
                raise InputError(f"synchroniser.{name}", f"must be > 0, got {getattr(self, name)}")
        for name in ("contact_damping", "sleeve_damping", "fork_damping", "dog_friction", "chamfer_mu", "detent_mu",
                     "detent_stiffness", "detent_preload", "finger_clearance", "dog_backlash_deg", "ring_play_deg"):
            if not getattr(self, name) >= 0:
                raise InputError(f"synchroniser.{name}", f"must be >= 0, got {getattr(self, name)}")
        if not 0 < self.cone_half_angle_deg < 45:
            raise InputError("synchroniser.cone_half_angle_deg", f"must be in (0, 45) deg, got {self.cone_half_angle_deg}")
        if not 0 < self.roof_angle_deg < 90:
            raise InputError("synchroniser.roof_angle_deg", f"must be in (0, 90) deg, got {self.roof_angle_deg}")
        if not 0 < self.detent_flank_deg < 90:
            raise InputError("synchroniser.detent_flank_deg", f"must be in (0, 90) deg, got {self.detent_flank_deg}")
        if not self.x_ring + self.ring_index_travel < self.x_dog:
            raise InputError("synchroniser.x_dog", f"must exceed x_ring + ring indexing travel = "
                             f"{(self.x_ring + self.ring_index_travel) * 1e3:.3f} mm, got {self.x_dog * 1e3:.3f} mm")
        if self.teeth < 1:
            raise InputError("synchroniser.teeth", f"must be >= 1, got {self.teeth}")
        if not math.radians(self.dog_backlash_deg) < 2 * math.pi / self.teeth:
            raise InputError("synchroniser.dog_backlash_deg", f"must be smaller than the dog pitch {360 / self.teeth:.3f} deg")
        if self.detent_mu * math.tan(math.radians(self.detent_flank_deg)) > 0.8:
            # the wedge law of detent_force divides by 1 - mu tan(flank): at 0.8 the groove already
            # holds the sleeve with (tan + mu) / 0.2 times the ball force, at 1 it self-locks
            raise InputError("synchroniser.detent_mu", "mu tan(detent_flank_deg) must be <= 0.8 (the ball would "
                             f"self-lock in its groove), got {self.detent_mu * math.tan(math.radians(self.detent_flank_deg)):.3g}")
        if self.chamfer_mu * math.tan(self.theta) >= 1:
            raise InputError("synchroniser.chamfer_mu", "mu tan(roof angle) must be < 1 (the chamfers would jam)")

    # ------------------------------------------------------------------ derived quantities
    @property
    def theta(self) -> float:
        return math.radians(self.roof_angle_deg)

    @property
    def x_pop(self) -> float:
        """Sleeve travel at which the plunger ball leaves the groove."""
        return self.detent_depth / math.tan(math.radians(self.detent_flank_deg))

    @property
    def ring_index_travel(self) -> float:
        """Sleeve travel (m) along the chamfers while they turn the ring back through its play:
        r_c psi_r / tan(theta)."""
        return self.tooth_radius * math.radians(self.ring_play_deg) / math.tan(self.theta)

    @property
    def x_end(self) -> float:
        return self.x_dog + self.dog_overlap

    @property
    def pitch(self) -> float:
        return 2 * math.pi / self.teeth

    @property
    def dog_half(self) -> float:
        return 0.5 * math.radians(self.dog_backlash_deg)

    @property
    def cone_factor(self) -> float:
        """T_s / F of Eq. 3.4: d_r mu / (2 sin alpha_r) (m)."""
        return 2 * self.cone_mean_radius * self.cone_mu / (2 * math.sin(math.radians(self.cone_half_angle_deg)))

    def cone_torque(self, F):
        """Eq. 3.4: T_s = F d_r mu / (2 sin alpha_r) (N m) for the axial force F (N)."""
        return np.asarray(F) * self.cone_factor

    def index_torque(self, F):
        """Torque (N m) the chamfers exert to turn the ring back under the axial force F:
        T_i = F r_c (1 - mu_c tan theta) / (tan theta + mu_c) (friction on the faces opposes the turn)."""
        t = math.tan(self.theta)
        return np.asarray(F) * self.tooth_radius * (1 - self.chamfer_mu * t) / (t + self.chamfer_mu)

    @property
    def blocks(self) -> bool:
        """The cone holds the ring against the chamfers (T_s > T_i for every force): no block-through."""
        return float(self.cone_torque(1.0)) > float(self.index_torque(1.0))

    def detent_force(self, x):
        """Axial force (N) of the plunger ball on the sleeve while it climbs the V flank (|x| < x_pop):
        N = preload + k |x| tan(flank), F = -N (tan(flank) + mu)/(1 - mu tan(flank)) tanh(x / x_r), the
        groove bottom rounded over x_r = 0.1 mm (est.; a sharp V would make the force jump at x = 0);
        zero beyond x_pop."""
        tf = math.tan(math.radians(self.detent_flank_deg))
        x = np.asarray(x, float)
        N = self.detent_preload + self.detent_stiffness * np.abs(x) * tf
        F = -np.tanh(x / 1e-4) * N * (tf + self.detent_mu) / (1 - self.detent_mu * tf)
        return np.where(np.abs(x) < self.x_pop, F, 0.0)

    def kernel_row(self, dog_k: float, dog_c: float) -> list[float]:
        """Parameter row of the ``sync`` component (column order of components.SY_*)."""
        tf = math.tan(math.radians(self.detent_flank_deg))
        p = [0.0] * C.NP_SYNC
        p[C.SY_XRING], p[C.SY_XDOG], p[C.SY_XEND] = self.x_ring, self.x_dog, self.x_end
        p[C.SY_TRAVEL] = self.ring_index_travel
        p[C.SY_SIN], p[C.SY_COS] = math.sin(self.theta), math.cos(self.theta)
        p[C.SY_RC] = self.tooth_radius
        p[C.SY_KC], p[C.SY_CC], p[C.SY_RAMPC] = self.contact_stiffness, self.contact_damping, self.contact_ramp
        p[C.SY_CONE] = self.cone_factor
        p[C.SY_DOGK], p[C.SY_DOGC], p[C.SY_DOGHALF], p[C.SY_DOGRAMP] = dog_k, dog_c, self.dog_half, ANGLE_RAMP
        p[C.SY_DETF0] = self.detent_preload
        p[C.SY_DETKT] = self.detent_stiffness * tf
        p[C.SY_DETF] = (tf + self.detent_mu) / (1 - self.detent_mu * tf)
        p[C.SY_XPOP], p[C.SY_XR] = self.x_pop, 1e-4
        p[C.SY_CS] = self.sleeve_damping
        p[C.SY_MUDOG], p[C.SY_VEPS] = self.dog_friction, 1e-3
        p[C.SY_HRING], p[C.SY_HDOG] = self.ring_hysteresis, self.dog_hysteresis
        return p


def wrap_to_pitch(phi: float, pitch: float) -> float:
    """Angle to the nearest multiple of the dog pitch, in [-pitch/2, pitch/2)."""
    return float((phi + pitch / 2) % pitch - pitch / 2)


def sync_z(mode: int = FREE, side: float = 0.0, gap: float = 0.0, engaged: bool = False, x_base: float = 0.0) -> list[float]:
    z = [0.0] * C.NZ_SYNC
    z[C.Z_MODE], z[C.Z_SIDE], z[C.Z_SLIP], z[C.Z_SIGMA] = mode, side, 1.0, 1.0
    z[C.Z_GAP], z[C.Z_ENGAGED], z[C.Z_XBASE] = gap, float(engaged), x_base
    return z


@dataclass
class SyncUnit:
    """One synchroniser in a network: its bodies (q indices), z offset, guard slot and parameters;
    ``on_event`` is the state machine."""

    name: str                      # e.g. "sync 1"
    number: int
    p: SynchroniserParams
    sleeve: int
    hub: int
    gear_minus: int
    gear_plus: int
    zo: int
    guard: int
    nq: int
    gear_names: tuple[str, str] = ("", "")     # gears on side -1, +1

    def gear(self, side: float) -> int:
        return self.gear_plus if side > 0 else self.gear_minus

    def on_event(self, kind: int, t: float, y: np.ndarray, z: np.ndarray) -> dict:
        """Fire the transition :data:`components.SYNC_TABLE` names for guard ``kind`` (0 or 1) of the
        current mode at (t, y); returns the event record."""
        mode = int(z[self.zo + C.Z_MODE])
        _, transition, targets = C.SYNC_TABLE[mode][kind]
        side = float(z[self.zo + C.Z_SIDE])
        extra: dict = {}
        name = getattr(self, "_" + transition)(side, y, z, extra)
        new = int(z[self.zo + C.Z_MODE])
        if new not in targets:        # the table and the transitions disagree: a defect, never user input
            raise AssertionError(f"{transition} led from {SYNC_MODES[mode]} to {SYNC_MODES[new]}")
        side_now = float(z[self.zo + C.Z_SIDE]) or side
        return dict(t=t, kind="sync", unit=self.number, name=name, mode=SYNC_MODES[new],
                    side=int(side_now), gear=self.gear_names[1 if side_now > 0 else 0], **extra)

    # the transitions of SYNC_TABLE: each sets the new mode with the references its contacts need and
    # returns the event's name
    def _rel(self, side: float, y: np.ndarray) -> tuple[float, float]:
        """Angle and speed of the gear on ``side`` relative to the hub (rad, rad/s)."""
        g = self.gear(side)
        return float(y[g] - y[self.hub]), float(y[self.nq + g] - y[self.nq + self.hub])

    def _set(self, z: np.ndarray, mode: int, **kw) -> None:
        z[self.zo + C.Z_MODE] = mode
        for k, v in kw.items():
            z[self.zo + getattr(C, k)] = v

    def _reach_ring(self, side, y, z, extra):
        p = self.p
        side = 1.0 if y[self.sleeve] > 0 else -1.0
        phi, slip = self._rel(side, y)
        self._set(z, FREE, Z_SIDE=side, Z_ENGAGED=0.0, Z_BT=0.0, Z_XBASE=p.x_ring, Z_TRAVEL=math.radians(p.ring_play_deg))
        extra["slip_rad_s"] = slip
        if not p.blocks:
            self._set(z, INDEX, Z_BT=1.0, Z_PHIREF=phi, Z_SIGMA=1.0)
            return "block_through"
        if abs(slip) <= SYNC_W_TOL:
            self._set(z, INDEX, Z_PHIREF=phi, Z_SIGMA=-math.copysign(1.0, slip) if slip else 1.0)
            return "ring_index"
        self._set(z, BLOCKED, Z_SLIP=math.copysign(1.0, slip))
        return "ring_contact"

    def _synchronised(self, side, y, z, extra):
        phi, _ = self._rel(side, y)
        self._set(z, INDEX, Z_PHIREF=phi, Z_SIGMA=-z[self.zo + C.Z_SLIP], Z_XBASE=self.p.x_ring,
                  Z_TRAVEL=math.radians(self.p.ring_play_deg))
        return "synchronised"

    def _retract(self, side, y, z, extra):
        self._set(z, FREE, Z_SIDE=0.0)
        return "retract"

    def _ring_passed(self, side, y, z, extra):
        self._set(z, FLY)
        return "ring_passed"

    def _reach_dogs(self, side, y, z, extra):
        p = self.p
        phi, _ = self._rel(side, y)
        off = wrap_to_pitch(phi, p.pitch)
        extra["offset"] = off
        if abs(off) <= p.dog_half:
            self._set(z, DOG, Z_GAP=phi - off, Z_ENGAGED=0.0, Z_XBASE=p.x_end)
            return "dog_pass"
        self._set(z, DOGCAM, Z_PHIREF=phi, Z_SIGMA=-math.copysign(1.0, off), Z_XBASE=p.x_dog,
                  Z_TRAVEL=abs(off) - p.dog_half)
        return "dog_contact"

    def _released(self, side, y, z, extra):
        self._set(z, FREE, Z_SIDE=0.0)
        return "released"

    def _dogs_indexed(self, side, y, z, extra):
        phi, _ = self._rel(side, y)
        off = wrap_to_pitch(phi, self.p.pitch)
        extra["offset"] = off
        # the gear reached the edge of the gap: the teeth enter, gap centre at phi - off
        self._set(z, DOG, Z_GAP=phi - off, Z_ENGAGED=0.0, Z_XBASE=self.p.x_end)
        return "dogs_indexed"

    def _dogs_rejected(self, side, y, z, extra):
        self._set(z, FLY)
        return "dogs_rejected"

    def _end_stop(self, side, y, z, extra):
        self._set(z, DOG, Z_ENGAGED=1.0)
        return "end_stop"

    def _dogs_released(self, side, y, z, extra):
        self._set(z, FLY, Z_ENGAGED=0.0)
        return "dogs_released"


# --------------------------------------------------------------------------- standalone engagement
@dataclass
class Engagement:
    """Time histories and events of one engagement (SI units)."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    omega_gear: np.ndarray
    omega_hub: np.ndarray
    phase: np.ndarray
    cone_torque: np.ndarray
    fork_force: np.ndarray
    axial_force: np.ndarray
    events: list[dict] = field(default_factory=list)
    block_through: bool = False
    dog_index: float = 0.0                  # final angular position of the gear within the dog backlash (rad)
    stats: dict = field(default_factory=dict)

    def phase_start(self, name: str) -> float | None:
        k = PHASES.index(name)
        hit = np.flatnonzero(self.phase == k)
        return float(self.t[hit[0]]) if hit.size else None


def tiny_network(p: SynchroniserParams, actuator=None, *, J_gear: float = 0.01, J_hub: float = 1.0,
                 omega_gear0: float = 200.0, omega_hub0: float = 150.0, drag: tuple[float, float] = (0.0, 0.0),
                 phi0: float = 0.0, x0: float = 0.0, t_end: float = 0.5, dt_input: float = 1e-4, dog_k: float = 5e4,
                 dog_c: float = 20.0):
    """The network of one engagement: idle gear (side +1), hub, sleeve, the fork on an actuator
    table, a drag torque (constant N m, viscous N m s/rad) on the gear; returns (network, y0)."""
    net = Network()
    g = net.body("gear", J_gear)
    h = net.body("hub", J_hub)
    s = net.body("sleeve", p.sleeve_mass)
    net.position_atol = {"sleeve": 1e-8}
    tt = np.arange(0.0, t_end + dt_input, dt_input)
    act = np.array([actuator(t) for t in tt]) if callable(actuator) else np.full(tt.size, p.x_end + 1e-3)
    net.set_inputs(tt, act[None, :], ("actuator",))
    acc = net.acc
    zo = net.zslots(sync_z())
    go = net.guards("sync 1 a", "sync 1 b")
    net.add("sync", p.kernel_row(dog_k, dog_c),
            [s, h, g, g, zo, acc("sync_loss"), acc("sleeve_loss"), net.out("axial"), net.out("cone"), net.out("dog"),
             net.out("contact"), net.out("pe_sync"), go])
    net.add("fork", [p.fork_stiffness, p.fork_damping, p.finger_clearance, FORK_RAMP],
            [s, net.channel("actuator"), acc("fork_work"), net.out("fork")])
    net.add("loss", [drag[0], drag[1], 0.05, 0.0], [g, -1, acc("bearing_loss"), net.out("drag")])
    y0 = np.zeros(net.n)
    y0[g], y0[net.nq + g], y0[net.nq + h], y0[s] = phi0, omega_gear0, omega_hub0, x0
    unit = SyncUnit("sync 1", 1, p, s, h, g, g, zo, go, net.nq, ("", "gear"))
    return net, y0, unit


def engage(p: SynchroniserParams, actuator: Callable[[float], float], *, J_gear: float, J_hub: float,
           omega_gear0: float, omega_hub0: float, drag: tuple[float, float] = (0.0, 0.0), phi0: float = 0.0,
           x0: float = 0.0, t_end: float = 0.5, sample_dt: float = 2e-5, rtol: float = 1e-6,
           kernel: str = "compiled") -> Engagement:
    """Simulate one engagement with the synchroniser component and state machine of the driveline.
    ``actuator(t)``: piston displacement (m) at the fork; J_gear: inertia on the idle-gear side (kg m^2,
    the gear, its ring and what its mesh reflects), J_hub: hub side; ``drag`` = (T_c N m, c N m s/rad)
    on the gear; ``phi0`` the initial angle of the gear dogs relative to the sleeve teeth (rad, 0:
    sleeve teeth centred in the dog gaps), ``x0`` the initial sleeve position (m, at rest). Raises
    SolverError if the sleeve has not engaged by t_end."""
    if J_gear <= 0 or J_hub <= 0:
        raise InputError("synchroniser.inertia", f"J_gear and J_hub must be > 0 kg m^2, got {J_gear}, {J_hub}")
    net, y0, unit = tiny_network(p, actuator, J_gear=J_gear, J_hub=J_hub, omega_gear0=omega_gear0,
                                 omega_hub0=omega_hub0, drag=drag, phi0=phi0, x0=x0, t_end=t_end)
    ts = np.linspace(0.0, t_end, int(round(t_end / sample_dt)) + 1)

    def on_event(k, t, y, z):
        return unit.on_event(k - unit.guard, t, y, z)

    run = simulate(net, y0, t_end, ts, on_event, rtol=rtol, max_step=1e-3, kernel=kernel)
    names = [e["name"] for e in run.events]
    if "end_stop" not in names:
        mode = SYNC_MODES[int(run.z_log[-1][1][C.Z_MODE])]
        raise SolverError("synchroniser", f"not engaged after {t_end} s (stuck in phase '{mode}'): "
                                          "check the actuator travel (needs > x_end) and the fork force")
    rec = outputs_over_time(net, net.model(), run.t, run.y, run.z_log, compiled=kernel == "compiled")
    out = {n: rec[i] for i, n in enumerate(net.rec_names)}
    g, h, s = 0, 1, 2
    nq = net.nq
    off = wrap_to_pitch(float(run.y[g, -1] - run.y[h, -1]), p.pitch)
    return Engagement(run.t, run.y[s], run.y[nq + s], run.y[nq + g], run.y[nq + h], run.z([C.Z_MODE], int)[0],
                      out["cone"], out["fork"], out["axial"], run.events, "block_through" in names, off, run.stats)


def warm_up() -> float:
    """Compile (or load from the disk cache) the network kernels and the integrator of
    :mod:`drivetrain.dct.network` on the smallest network that has every kind of call (one
    synchroniser engagement); seconds taken."""
    t0 = time.perf_counter()
    net, y0, _ = tiny_network(SynchroniserParams())
    m = net.model()
    D, J, R, piv, sf, si, g_old = bdf.new_state(net.n, net.nq, net.ns, len(net.guard_names))
    z = np.array(net.z0)
    f = np.zeros(net.n)
    y = y0.copy()
    rt, at = net.tolerances(1e-4)
    bdf_start(0.0, y, D, J, R, piv, sf, si, m, z, 1e-4, rt, at, 1e-3, 1e-3, f, g_old)
    bdf_advance(1e-3, y, D, J, R, piv, sf, si, m, z, 1e-4, rt, at, 1e-3, 5, np.zeros(0), np.zeros((net.n, 0)),
                g_old, np.ones(len(net.guard_names), np.int64), np.zeros(2))
    GUARDS(0.0, y, m, z, np.zeros(len(net.guard_names)))
    OUTPUTS(np.zeros(1), y[:, None].copy(), 0, 1, z, m, np.zeros((max(1, len(net.rec_names)), 1)))
    EVAL(0.0, y, m, z, f)
    JACOBIAN(0.0, y, m, z, np.zeros((net.n, net.n)))
    return time.perf_counter() - t0
