"""Bearing forces of a DCT from the mesh torques (thesis §3.3.3, Eq. 3.5-3.7, Fig. 3.6-3.7).

Global frame: X along the shafts, Y and Z radial (Fig. 3.6). Every shaft has its centre (y, z) in the
YZ plane, from configurable centre distances and angles, and two bearings at x = 0 (the "left"
bearing, A in Fig. 3.7) and x = l. For a mesh between gear a (shaft a) and gear b (shaft b) the local
frame has the axial unit e_x, the radial unit e_r from centre a to centre b and the tangential unit
e_t = e_x x e_r (right-handed, Fig. 3.6). With the torque T_b that gear a applies to gear b about
+x, Eq. 3.5 gives the tangential force T_b / r_b, the separating radial force T tan(alpha)/cos(beta)
and the axial force T tan(beta); the forces on gear a are equal and opposite (action and reaction).

Shaft equilibrium (Eq. 3.6, rigid shafts and housing, no shaft bending): the gear forces F_i act at
the pitch point (x_i, c + r_i e_r); the moments about bearing A give the radial reaction of B and the
force balance gives A, in both radial directions; the axial load is shared by an X-mounted pair by the
SKF rule for single-row tapered roller bearings (induced thrust 0.5 F_r / Y). Differential: the
bevel side gears add A_hs = 2 T_hs tan(alpha_c) cos(gamma) on the bearing of each side (Eq. 3.7).
Everything is vectorised over time: torques of shape (n_mesh, n_t).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError


@dataclass(frozen=True)
class Shaft:
    """A shaft with two bearings: ``bearings`` names (left at x = 0, right at x = span, m); centre in
    the global YZ plane (m); ``Y`` the axial load factors of the two tapered roller bearings."""

    name: str
    bearings: tuple[str, str]
    span: float
    centre: tuple[float, float]
    Y: tuple[float, float] = (1.6, 1.6)

    def __post_init__(self):
        if not self.span > 0:
            raise InputError(f"shafts.{self.name}.span", f"must be > 0 m, got {self.span}")
        if min(self.Y) <= 0:
            raise InputError(f"shafts.{self.name}.Y", f"axial load factors must be > 0, got {self.Y}")


@dataclass(frozen=True)
class Mesh:
    """A gear pair: gear a on ``shaft_a`` meshing with gear b on ``shaft_b``; pitch radii (m), normal
    pressure angle and helix angle (rad), axial positions from each shaft's left bearing (m) and the
    helix hand of gear b (+1: a positive tangential force on b pushes it towards +x)."""

    name: str
    shaft_a: str
    shaft_b: str
    r_a: float
    r_b: float
    x_a: float
    x_b: float
    pressure_angle: float = np.radians(20.0)
    helix_angle: float = np.radians(25.0)
    hand_b: int = 1


@dataclass(frozen=True)
class Bevel:
    """Differential side gears (Eq. 3.7): pitch radius (m), pressure angle and semi-pitch cone angle (rad)."""

    r_p: float
    pressure_angle: float = np.radians(22.5)
    cone_angle: float = np.radians(30.0)


@dataclass
class GearboxGeometry:
    shafts: dict[str, Shaft]
    meshes: list[Mesh]
    differential: str | None = None          # name of the differential shaft (bevel axial loads)
    bevel: Bevel | None = None
    centre_tolerance: float = 2e-4           # m: |c_a - c_b| must equal r_a + r_b within this
    _frames: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        for m in self.meshes:
            for s, x in ((m.shaft_a, m.x_a), (m.shaft_b, m.x_b)):
                if s not in self.shafts:
                    raise InputError(f"meshes.{m.name}", f"unknown shaft '{s}' (have {', '.join(self.shafts)})")
                if not 0.0 <= x <= self.shafts[s].span:
                    raise InputError(f"meshes.{m.name}", f"gear position {x} m lies outside the bearings of {s} "
                                                         f"(0..{self.shafts[s].span} m)")
            ca, cb = np.asarray(self.shafts[m.shaft_a].centre), np.asarray(self.shafts[m.shaft_b].centre)
            dist = float(np.hypot(*(cb - ca)))
            if abs(dist - (m.r_a + m.r_b)) > self.centre_tolerance:
                raise InputError(f"meshes.{m.name}", f"centre distance {dist * 1e3:.2f} mm of {m.shaft_a}-{m.shaft_b} "
                                                     f"does not equal r_a + r_b = {(m.r_a + m.r_b) * 1e3:.2f} mm")
            e_r = (cb - ca) / dist
            self._frames[m.name] = (e_r, np.array([-e_r[1], e_r[0]]))   # e_t = e_x x e_r in (y, z)

    def frame(self, mesh: str) -> tuple[np.ndarray, np.ndarray]:
        """(e_r, e_t) of a mesh's local frame as (y, z) components in the global frame."""
        return self._frames[mesh]


def mesh_forces(m: Mesh, torque_b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 3.5 on gear b (N): the signed tangential force along e_t, F_t = -T_b / r_b (the pitch point
    is at -r_b e_r from b's centre and (-r_b e_r) x (F_t e_t) = -r_b F_t e_x), the separating radial
    force along e_r, R = |F_t| tan(alpha) / cos(beta), and the axial force A = hand_b F_t tan(beta)."""
    F_t = -np.asarray(torque_b, float) / m.r_b          # (-r_b e_r) x (F_t e_t) = -r_b F_t e_x
    R = np.abs(F_t) * np.tan(m.pressure_angle) / np.cos(m.helix_angle)
    A = m.hand_b * F_t * np.tan(m.helix_angle)
    return F_t, R, A


def gear_loads(geo: GearboxGeometry, torques_b: dict[str, np.ndarray]) -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    """Global force vectors (3, n_t) on every gear and their points of application (3,) relative to
    the left bearing of its shaft, grouped by shaft. ``torques_b``: torque on gear b of each mesh."""
    out: dict[str, list] = {s: [] for s in geo.shafts}
    for m in geo.meshes:
        if m.name not in torques_b:
            raise InputError(f"mesh_torques.{m.name}", "missing (every mesh needs its torque time history)")
        F_t, R, A = mesh_forces(m, torques_b[m.name])
        e_r, e_t = geo.frame(m.name)
        # force on gear b: F_t e_t + R e_r + A e_x ; on gear a: the opposite
        Fb = np.stack([A, F_t * e_t[0] + R * e_r[0], F_t * e_t[1] + R * e_r[1]])
        pb = np.array([m.x_b, -m.r_b * e_r[0], -m.r_b * e_r[1]])     # pitch point seen from shaft b
        pa = np.array([m.x_a, m.r_a * e_r[0], m.r_a * e_r[1]])
        out[m.shaft_b].append((Fb, pb))
        out[m.shaft_a].append((-Fb, pa))
    return out


def split_axial_x_mounted(Fr_left, Fr_right, K, Y_left: float = 1.6, Y_right: float = 1.6):
    """Axial loads (N, >= 0) of two tapered roller bearings in X arrangement under the external axial
    load K (N, + towards the right bearing), SKF rolling bearings catalogue, "Axial load of bearing
    pairs": induced thrusts F_i = 0.5 F_r / Y; the bearing that takes K carries max(F_i,own, F_i,other + K),
    the other max(F_i,own, F_i,other - K) (the three load cases of the catalogue in one form). The net
    axial reaction F_a,right - F_a,left always equals K."""
    Fl = 0.5 * np.abs(Fr_left) / Y_left
    Fr = 0.5 * np.abs(Fr_right) / Y_right
    K = np.asarray(K, float)
    right = np.maximum(Fr, Fl + K)
    left = np.maximum(Fl, Fr - K)
    return left, right


def bearing_forces(geo: GearboxGeometry, torques_b: dict[str, np.ndarray],
                   half_shaft_torque: np.ndarray | None = None,
                   axial_loads: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Reaction forces of every bearing on its shaft, (3, n_t) as (F_x, F_y, F_z) in N (Eq. 3.6).
    F_x is the signed axial reaction (the X-mounted pair's split, :func:`split_axial_x_mounted`,
    with the sign of the direction it pushes the shaft); F_y, F_z balance the gear forces and moments.
    With ``half_shaft_torque`` (N m) the differential bearings also take A_hs of Eq. 3.7 each.
    ``axial_loads`` (N, +x, by shaft) are further axial forces on a shaft that act all round its axis
    (a synchroniser sleeve pressing on a ring or a gear: no moment): they join the axial load K."""
    # Every gear force is linear in (F_t, R, A) of its mesh (Eq. 3.5), so the force and moment sums of
    # each shaft are one matrix product over all meshes and samples (the same sums as gear_loads).
    for m in geo.meshes:
        if m.name not in torques_b:
            raise InputError(f"mesh_torques.{m.name}", "missing (every mesh needs its torque time history)")
    n_t = np.size(torques_b[geo.meshes[0].name]) if geo.meshes else \
        (0 if half_shaft_torque is None else np.size(half_shaft_torque))
    G = np.empty((3 * len(geo.meshes), n_t))
    for i, m in enumerate(geo.meshes):
        G[3 * i], G[3 * i + 1], G[3 * i + 2] = mesh_forces(m, torques_b[m.name])
    out = {}
    for name, shaft in geo.shafts.items():
        Cm = np.zeros((6, G.shape[0]))
        for i, m in enumerate(geo.meshes):
            if name not in (m.shaft_a, m.shaft_b):
                continue
            e_r, e_t = geo.frame(m.name)
            # force on gear b per unit F_t, R, A (global x, y, z); gear a carries the opposite
            unit = np.array([[0.0, e_t[0], e_t[1]], [0.0, e_r[0], e_r[1]], [1.0, 0.0, 0.0]])
            for sign, shaft_of, p in ((1.0, m.shaft_b, np.array([m.x_b, -m.r_b * e_r[0], -m.r_b * e_r[1]])),
                                      (-1.0, m.shaft_a, np.array([m.x_a, m.r_a * e_r[0], m.r_a * e_r[1]]))):
                if shaft_of != name:
                    continue
                for k in range(3):
                    f = sign * unit[k]
                    Cm[:3, 3 * i + k] += f
                    Cm[3:, 3 * i + k] += np.cross(p, f)
        FM = Cm @ G
        F, M = FM[:3], FM[3:]
        l = shaft.span
        # moment about the left bearing: M + (l e_x) x F_B = 0 -> F_B,y = -M_z / l, F_B,z = M_y / l
        FBy, FBz = -M[2] / l, M[1] / l
        FAy, FAz = -F[1] - FBy, -F[2] - FBz
        K = F[0]                                        # external axial load on the shaft (+x)
        if axial_loads and name in axial_loads:
            K = K + np.asarray(axial_loads[name], float)
        Fr_A, Fr_B = np.hypot(FAy, FAz), np.hypot(FBy, FBz)
        aA, aB = split_axial_x_mounted(Fr_A, Fr_B, K, *shaft.Y)
        if name == geo.differential and half_shaft_torque is not None and geo.bevel is not None:
            A_hs = bevel_axial_load(geo.bevel, half_shaft_torque)
            aA, aB = aA + A_hs, aB + A_hs
        # the right bearing pushes the shaft towards -x, the left towards +x
        out[shaft.bearings[0]] = np.stack([aA, FAy, FAz])
        out[shaft.bearings[1]] = np.stack([-aB, FBy, FBz])
    return out


def bevel_axial_load(bevel: Bevel, half_shaft_torque) -> np.ndarray:
    """Eq. 3.7: T_hs = |T_mesh,hs| / r_p,hs, A_hs = 2 T_hs tan(alpha_c) cos(gamma) (N)."""
    T_hs = np.abs(np.asarray(half_shaft_torque, float)) / bevel.r_p
    return 2.0 * T_hs * np.tan(bevel.pressure_angle) * np.cos(bevel.cone_angle)
