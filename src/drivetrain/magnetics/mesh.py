"""Meshes of a coaxial PMG: polar layered triangulations, turned without remeshing (thesis §5.1.1).

Every region of the gear is an annular sector, so the gear is meshed as rings of nodes ("circles")
at radii chosen layer by layer, each circle carrying its own sorted node angles, and the strip
between two neighbouring circles triangulated by merging their angle lists (:func:`strip`). A
material edge along a ray (a magnet or pole side) is a node angle of every circle of its layer, so
the merge puts an edge on it and no triangle straddles two materials. Element sizes follow the
level (:class:`MeshLevel`): ``h_gap`` in the air gaps, growing by half the distance from the gaps
up to ``h_max``; the angular count of a circle is the band count halved as often as the size there
allows (2:1 transitions), so most strips are structured.

The gear is meshed once as three bodies in their own frames: the sun (r < ra1), the carrier
(rb1 < r < ra2) and the ring with the outer air (r > rb2, A = 0 at 1.2 R_ext). The band ra < r < rb
in the middle third of each gap has N equally spaced nodes on both circles; for rotor angles
(theta_s, theta_c, theta_r) the bodies turn rigidly and only the bands are triangulated anew by the
same merge, at any angle (FEMM's sliding band and GetDP's moving band, written here because
scikit-fem has none).

Topology and morphing. The connectivity depends only on integer counts (circles per layer, nodes
per circle, :class:`Topology`), which are a deterministic function of the design and the level: two
designs with the same counts have the same triangles, their nodes moved radially (the mesh of one
is the radial morph of the other), so a solver keeps its sparsity pattern, ordering and last
solution from one design to the next. A count changes (a "remesh") only when a layer's radial or
angular element size would leave (h/2, h] of its target.

gmsh is not used here: it needed about 1 s per design for these meshes (bench/bench_pmg.py), the
layered mesh takes a few milliseconds and keeps the connectivity across designs, which an
unstructured mesher cannot. gmsh meshes the independent GetDP reference of the tests.
"""
from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .geometry import PMGDesign, Sector

AIR, STEEL, PM = 0, 1, 2
BODIES = ("sun", "carrier", "ring")
OUTER_AIR_FACTOR = 1.2      # outer air to 1.2 R_ext, A = 0 there (as the GetDP reference)
GRADING = 0.5               # element size grows by this much per unit distance from the nearest gap
MIN_CIRCLE_NODES = 6


@dataclass(frozen=True)
class MeshLevel:
    """Element sizes: ``level`` 1 (coarse) .. 6 (fine); h_gap is the size in the air gaps (m)."""

    level: int = 3

    def sizes(self, d: PMGDesign) -> tuple[float, float]:
        if not 1 <= self.level <= 6:
            raise InputError("mesh.level", f"must be 1..6, got {self.level}")
        gap = min(d.gap_inner, d.gap_outer)
        layers = {1: 2, 2: 3, 3: 4, 4: 6, 5: 8, 6: 12}[self.level]
        h_gap = gap / layers
        h_max = max(6 * h_gap, d.R_ext / (10 + 5 * self.level))
        return h_gap, h_max


def band_radii(d: PMGDesign) -> dict[str, float]:
    """Band circles in the middle third of each gap, and the gap boundaries R2..R5."""
    R = d.R
    return {"ra1": R[2] + d.gap_inner / 3, "rb1": R[2] + 2 * d.gap_inner / 3,
            "ra2": R[4] + d.gap_outer / 3, "rb2": R[4] + 2 * d.gap_outer / 3,
            "R2": R[2], "R3": R[3], "R4": R[4], "R5": R[5], "R7": R[7], "R_out": OUTER_AIR_FACTOR * R[7]}


def ring_nodes(d: PMGDesign, level: MeshLevel) -> tuple[int, int]:
    """Nodes on the band circles of the inner and outer gap (multiples of 4 q for symmetry)."""
    h_gap, _ = level.sizes(d)
    br = band_radii(d)
    return tuple(int(math.ceil(2 * math.pi * br[r] / h_gap / (4 * d.q))) * 4 * d.q for r in ("ra1", "ra2"))


# ------------------------------------------------------------------ triangulation primitives
def strip(inner: np.ndarray, ang_in: np.ndarray, outer: np.ndarray, ang_out: np.ndarray) -> np.ndarray:
    """Triangulate the strip between two circles of nodes by merging their edges in angle order.

    ``inner``/``outer``: node indices in angle order round the circle, ``ang_in``/``ang_out``: their
    angles (any real values, increasing by less than 2 pi in all). Walking round both circles, each
    edge is passed once, in the order of its mid-angle: passing inner edge a_{k-1} a_k adds
    (a_{k-1}, b, a_k) with b the current outer node, passing outer edge b_{k-1} b_k adds
    (a, b_{k-1}, b_k). Every edge that ends at an angle is passed before any that starts there, so
    two nodes at one angle (a material ray) are joined by an edge; a 2:1 transition fans
    symmetrically. Ties (two circles with the same angles: a sliding band at a whole node step)
    alternate with the node's parity, so the diagonals zigzag instead of all leaning one way. n + m triangles, conforming,
    valid for any rotation of either circle. Returns (3, n + m) node indices (orientation not fixed)."""
    def mids(a):
        return np.mod(a - 0.5 * np.mod(a - np.roll(a, 1), 2 * np.pi), 2 * np.pi)

    n, m = len(inner), len(outer)
    key = np.concatenate([mids(np.asarray(ang_in, float)), mids(np.asarray(ang_out, float))])
    tag = np.concatenate([np.zeros(n, np.int8), np.ones(m, np.int8)])
    par = np.concatenate([np.arange(n), np.arange(m)]) % 2
    tie = np.where(tag == 0, par, 1 - par)
    node = np.concatenate([inner, outer])
    order = np.lexsort((tie, np.round(key, 12)))
    is_in = tag[order] == 0
    node_s = node[order]
    a_seq, b_seq = node_s[is_in], node_s[~is_in]
    pa = np.cumsum(is_in) - 1                # rank of the last inner node reached at or before each event
    pb = np.cumsum(~is_in) - 1
    ka, kb = pa[is_in], pb[is_in]            # events reaching an inner node
    t_in = np.stack([a_seq[ka - 1], b_seq[kb], a_seq[ka]])           # index -1 wraps round
    la, lb = pa[~is_in], pb[~is_in]
    t_out = np.stack([a_seq[la], b_seq[lb - 1], b_seq[lb]])
    return np.concatenate([t_in, t_out], axis=1)


def _circle_angles(n: int, breakpoints: np.ndarray, stagger: bool = False) -> np.ndarray:
    """About n angles round a circle (rad, sorted, in [0, 2 pi)). Without breakpoints n equal steps
    from 0, or from half a step when ``stagger``. With breakpoints each interval between two of
    them (width w) gets m = max(1, round(w n / 2 pi)) equal steps s = w/m: nodes at b + j s, or, when
    staggered, at b and b + (j + 1/2) s (m + 1 nodes, half steps at both ends, symmetric). Every
    other circle is staggered, so neighbouring circles interleave like a triangular lattice: the
    strips have no diagonal to choose and the mesh no handedness."""
    if len(breakpoints) == 0:
        return (np.arange(n) + 0.5 * stagger) * (2 * math.pi / n)
    bp = np.sort(np.mod(breakpoints, 2 * np.pi))
    bp[bp > 2 * np.pi - 1e-12] = 0.0                       # 2 pi - eps and 0 are one ray
    bp = np.unique(bp)
    bp = bp[np.concatenate([[True], np.diff(bp) > 1e-12])]
    w = np.diff(np.concatenate([bp, [bp[0] + 2 * np.pi]]))
    m = np.maximum(1, np.rint(w * n / (2 * np.pi)).astype(np.int64))
    per = m + 1 if stagger else m
    start = np.repeat(bp, per)
    step = np.repeat(w / m, per)
    k = np.arange(per.sum()) - np.repeat(np.cumsum(per) - per, per)
    frac = np.where(k == 0, 0.0, k - 0.5) if stagger else k.astype(float)
    return np.sort(np.mod(start + frac * step, 2 * np.pi))


@dataclass(frozen=True)
class Layer:
    """An annulus r_lo..r_hi of a body: its material breakpoints (ray angles in the body frame,
    rad) and whether its outer/inner circle is a band circle (uniform, ``band`` nodes)."""

    r_lo: float
    r_hi: float
    breakpoints: tuple[float, ...] = ()


@dataclass(frozen=True)
class Topology:
    """The integer counts that fix the connectivity of a body: circles per layer (``radial``) and the
    angular count of every circle (``angular``, before the breakpoints are inserted). Two designs
    with equal topologies and breakpoints in the same order get identical triangles."""

    radial: tuple[int, ...]
    angular: tuple[int, ...]
    center: bool


def _size(d: PMGDesign, level: MeshLevel, r: np.ndarray) -> np.ndarray:
    """Target element size (m) at radius r: h_gap inside the gaps, + GRADING x distance outside."""
    h_gap, h_max = level.sizes(d)
    R = d.R
    dist = np.minimum(np.clip(np.maximum(R[2] - r, r - R[3]), 0, None), np.clip(np.maximum(R[4] - r, r - R[5]), 0, None))
    return np.minimum(h_max, h_gap + GRADING * dist)


def _body_layers(d: PMGDesign, body: str, rotation: float = 0.0) -> tuple[list[Layer], dict[str, float]]:
    """Layers of a body from the bore (or its inner band circle) outwards and its band circles."""
    R, br = d.R, band_radii(d)

    def edges(sectors: list[Sector]) -> tuple[float, ...]:
        return tuple(sorted({float(np.mod(a + rotation, 2 * np.pi)) for s in sectors for a in (s.a0, s.a1)}))

    if body == "sun":
        return [Layer(0.0, R[0]), Layer(R[0], R[1]), Layer(R[1], R[2], edges(d.magnet_sectors("sun"))),
                Layer(R[2], br["ra1"])], {"outer": br["ra1"]}
    if body == "carrier":
        return [Layer(br["rb1"], R[3]), Layer(R[3], R[4], edges(d.pole_sectors())), Layer(R[4], br["ra2"])], \
            {"inner": br["rb1"], "outer": br["ra2"]}
    if body == "ring":
        return [Layer(br["rb2"], R[5]), Layer(R[5], R[6], edges(d.magnet_sectors("ring"))), Layer(R[6], R[7]),
                Layer(R[7], br["R_out"])], {"inner": br["rb2"]}
    raise ValueError(body)


def _layer_radii(d: PMGDesign, level: MeshLevel, lay: Layer) -> tuple[int, np.ndarray]:
    """Circle radii inside a layer (its two boundary circles included) spaced by the target size:
    n = ceil(int dr/h(r)) sub-layers, equidistant in int dr/h(r)."""
    r = np.linspace(lay.r_lo, lay.r_hi, 65)
    inv = 1.0 / _size(d, level, r)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (inv[1:] + inv[:-1]) * np.diff(r))])
    n = max(1, int(math.ceil(cum[-1] - 1e-9)))
    return n, np.interp(np.linspace(0, cum[-1], n + 1), cum, r)


def _angular_count(d: PMGDesign, level: MeshLevel, r: float, n_band: int) -> int:
    """The band count halved (rounded up) while the angular spacing stays within the target size."""
    h = float(_size(d, level, np.array([r]))[0])
    n = n_band
    while (n + 1) // 2 >= MIN_CIRCLE_NODES and 2 * math.pi * r / ((n + 1) // 2) <= h:
        n = (n + 1) // 2
    return n


@dataclass(frozen=True)
class _Plan:
    """Circles of a body: radii, angular counts, breakpoints per circle; and the topology."""

    radii: np.ndarray
    breakpoints: list
    topology: Topology
    bands: dict


def _plan(d: PMGDesign, body: str, level: MeshLevel, rotation: float = 0.0) -> _Plan:
    n1, n2 = ring_nodes(d, level)
    layers, bands = _body_layers(d, body, rotation)
    radii, bps, radial = [], [], []
    for li, lay in enumerate(layers):
        if lay.r_lo == 0.0:                                   # the bore disk: circles at i h, i = 1..n
            h = float(_size(d, level, np.array([lay.r_hi]))[0])
            n = max(1, int(round(lay.r_hi / h)))
            rr = lay.r_hi * np.arange(1, n + 1) / n
        else:
            n, rr = _layer_radii(d, level, lay)
        radial.append(n)
        start = 0 if (li == 0 or lay.r_lo == 0.0) else 1     # the inner circle belongs to the layer below
        for k in range(start, len(rr)):
            bp = set(lay.breakpoints)
            if k == len(rr) - 1 and li + 1 < len(layers):   # the layer above shares this circle
                bp |= set(layers[li + 1].breakpoints)
            radii.append(float(rr[k]))
            bps.append(np.array(sorted(bp)))
    radii = np.array(radii)
    center = layers[0].r_lo == 0.0
    n_in, n_out = {"sun": (n1, n1), "carrier": (n1, n2), "ring": (n2, n2)}[body]
    split = 0.5 * (d.R[3] + d.R[4])
    angular = [_angular_count(d, level, r, n_in if (body != "carrier" or r < split) else n_out) for r in radii]
    if "inner" in bands:
        angular[0] = n_in
    if "outer" in bands:
        angular[-1] = n_out
    return _Plan(radii, bps, Topology(tuple(radial), tuple(angular), center), bands)


@dataclass
class BodyMesh:
    body: str
    p: np.ndarray            # (2, Np) in the body frame
    t: np.ndarray            # (3, Ne), counter-clockwise
    material: np.ndarray     # (Ne,) AIR/STEEL/PM
    magnet: np.ndarray       # (Ne,) radial remanence over Br (+-1, +-(1 + error)), 0 elsewhere
    rings: dict[str, np.ndarray]   # band circle name -> node indices in angle order (N equal steps)
    ring_offset: dict[str, float]  # band circle name -> angle of its first node in the body frame (rad)
    outer: np.ndarray        # node indices on the outer boundary (ring body only)
    topology: Topology


def _classify(d: PMGDesign, body: str, x: np.ndarray, y: np.ndarray):
    """Material and magnetisation of points (element centroids) in a body frame."""
    r = np.hypot(x, y)
    a = np.mod(np.arctan2(y, x), 2 * np.pi)
    R = d.R
    mat = np.full(r.shape, AIR)
    mag = np.zeros(r.shape)

    def in_sectors(sectors: list[Sector], rr, aa):
        """Inside which (non-overlapping) sector each point lies: the last sector starting at or
        before its angle (cyclically), if the point is within that sector's span and radii."""
        a0 = np.mod([s.a0 for s in sectors], 2 * np.pi)
        order = np.argsort(a0)
        a0 = a0[order]
        span = np.array([s.a1 - s.a0 for s in sectors])[order]
        r_in = np.array([s.r_in for s in sectors])[order]
        r_out = np.array([s.r_out for s in sectors])[order]
        sgn = np.array([s.magnetisation for s in sectors])[order]
        k = np.searchsorted(a0, aa, side="right") - 1            # -1: before the first, i.e. the last
        hit = (np.mod(aa - a0[k], 2 * np.pi) < span[k]) & (rr > r_in[k]) & (rr < r_out[k])
        return hit, np.where(hit, sgn[k], 0)

    if body == "sun":
        mat[(r > R[0]) & (r < R[1])] = STEEL
        hit, sign = in_sectors(d.magnet_sectors("sun"), r, a)
    elif body == "carrier":
        hit, sign = in_sectors(d.pole_sectors(), r, a)
        mat[hit] = STEEL
        return mat, mag
    else:
        mat[(r > R[6]) & (r < R[7])] = STEEL
        hit, sign = in_sectors(d.magnet_sectors("ring"), r, a)
    mat[hit] = PM
    mag[hit] = sign[hit]
    return mat, mag


# triangles, materials and magnetisations of recent meshes by (body, topology, node angles): a design
# with the same counts and angles as one meshed before has the same triangles (only the radii of its
# circles differ), so its mesh is that mesh morphed radially and costs only the node coordinates
_TRIANGLES: OrderedDict = OrderedDict()


def body_mesh(d: PMGDesign, body: str, level: MeshLevel, rotation: float = 0.0) -> BodyMesh:
    """The layered mesh of one body, its sectors turned by ``rotation`` (rad) inside the body frame."""
    plan = _plan(d, body, level, rotation)
    radii, angular, bps, center = plan.radii, plan.topology.angular, plan.breakpoints, plan.topology.center
    pts, circles, circle_angles = [], [], []
    offset = 0
    if center:
        pts.append(np.zeros((2, 1)))
        offset = 1
    for k, (r, n, bp) in enumerate(zip(radii, angular, bps)):
        ang = _circle_angles(int(n), bp, stagger=bool(k % 2))
        idx = np.arange(offset, offset + len(ang))
        pts.append(np.stack([r * np.cos(ang), r * np.sin(ang)]))
        circles.append(idx), circle_angles.append(ang)
        offset += len(ang)
    p = np.concatenate(pts, axis=1)
    key = (body, plan.topology, hashlib.sha1(np.round(np.concatenate(circle_angles), 12).tobytes()).hexdigest(),
           tuple(np.round(d.R, 12) > 0), d.n_s, d.n_r, d.q, d.magnet_Br_scale_sun, d.magnet_Br_scale_ring)
    if key in _TRIANGLES:          # the same counts and angles: the radial morph of a mesh made before
        t, mat, mag = _TRIANGLES[key]
        _TRIANGLES.move_to_end(key)
        return _body_mesh(body, p, t, mat, mag, circles, circle_angles, plan)
    tris = []
    if center:
        c0 = circles[0]
        tris.append(np.stack([np.zeros(len(c0), np.int64), c0, np.roll(c0, -1)]))
    for k in range(len(circles) - 1):
        tris.append(strip(circles[k], circle_angles[k], circles[k + 1], circle_angles[k + 1]))
    t = np.concatenate(tris, axis=1).astype(np.int64)
    x, y = p[0, t], p[1, t]
    det = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
    t[[1, 2]] = np.where(det < 0, t[[2, 1]], t[[1, 2]])
    cx, cy = p[0, t].mean(0), p[1, t].mean(0)
    c, s = math.cos(-rotation), math.sin(-rotation)
    mat, mag = _classify(d, body, c * cx - s * cy, s * cx + c * cy)
    _TRIANGLES[key] = (t, mat, mag)
    while len(_TRIANGLES) > 24:
        _TRIANGLES.popitem(last=False)
    return _body_mesh(body, p, t, mat, mag, circles, circle_angles, plan)


def _body_mesh(body, p, t, mat, mag, circles, circle_angles, plan) -> BodyMesh:
    rings, ring_offset = {}, {}
    names = {"sun": {"outer": "ra1"}, "carrier": {"inner": "rb1", "outer": "ra2"}, "ring": {"inner": "rb2"}}[body]
    for side, name in names.items():
        k = 0 if side == "inner" else -1
        rings[name], ring_offset[name] = circles[k], float(circle_angles[k][0])
    outer = circles[-1] if body == "ring" else np.array([], np.int64)
    return BodyMesh(body, p, t, mat, mag, rings, ring_offset, outer, plan.topology)


# ------------------------------------------------------------------ the gear
@dataclass
class GearMesh:
    """The three body meshes of a design; ``at(theta_s, theta_c, theta_r)`` assembles the rotated gear."""

    design: PMGDesign
    level: MeshLevel
    bodies: dict[str, BodyMesh]

    @classmethod
    def build(cls, design: PMGDesign, level: int = 3) -> "GearMesh":
        lv = MeshLevel(level)
        return cls(design, lv, {b: body_mesh(design, b, lv) for b in BODIES})

    @property
    def topology(self) -> tuple[Topology, ...]:
        """Counts of the three bodies: equal topologies (and breakpoints in the same order) mean
        equal triangles, i.e. one mesh is the radial morph of the other."""
        return tuple(self.bodies[b].topology for b in BODIES)

    @property
    def n_elements(self) -> int:
        n1, n2 = ring_nodes(self.design, self.level)
        return sum(b.t.shape[1] for b in self.bodies.values()) + 2 * (n1 + n2)

    @property
    def n_nodes(self) -> int:
        return sum(b.p.shape[1] for b in self.bodies.values())

    def offsets(self) -> dict[str, int]:
        out, k = {}, 0
        for name in BODIES:
            out[name] = k
            k += self.bodies[name].p.shape[1]
        return out

    def band_triangles(self, theta_s: float, theta_c: float, theta_r: float) -> tuple[np.ndarray, np.ndarray]:
        """Global node indices (3, 2 N1) and (3, 2 N2) of the inner and outer band at the angles."""
        off = self.offsets()
        sun, car, ring = (self.bodies[n] for n in BODIES)
        n1, n2 = len(sun.rings["ra1"]), len(ring.rings["rb2"])
        g1 = 2 * np.pi * np.arange(n1) / n1
        g2 = 2 * np.pi * np.arange(n2) / n2
        b1 = strip(sun.rings["ra1"] + off["sun"], g1 + sun.ring_offset["ra1"] + theta_s,
                   car.rings["rb1"] + off["carrier"], g1 + car.ring_offset["rb1"] + theta_c)
        b2 = strip(car.rings["ra2"] + off["carrier"], g2 + car.ring_offset["ra2"] + theta_c,
                   ring.rings["rb2"] + off["ring"], g2 + ring.ring_offset["rb2"] + theta_r)
        return b1, b2

    def at(self, theta_s: float, theta_c: float, theta_r: float) -> "Assembled":
        angles = {"sun": theta_s, "carrier": theta_c, "ring": theta_r}
        off = self.offsets()
        ps, ts, mats, mags, body_id = [], [], [], [], []
        for bi, name in enumerate(BODIES):
            b = self.bodies[name]
            c, s = math.cos(angles[name]), math.sin(angles[name])
            ps.append(np.array([[c, -s], [s, c]]) @ b.p)
            ts.append(b.t + off[name])
            mats.append(b.material), mags.append(b.magnet), body_id.append(np.full(b.t.shape[1], bi))
        p = np.concatenate(ps, axis=1)
        band1, band2 = self.band_triangles(theta_s, theta_c, theta_r)
        bands = []
        for bt in (band1, band2):
            x, y = p[0, bt], p[1, bt]
            det = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
            bt = bt.copy()
            bt[[1, 2]] = np.where(det < 0, bt[[2, 1]], bt[[1, 2]])
            bands.append(bt)
        t = np.concatenate(ts + bands, axis=1)
        ne_b1, ne_b2 = band1.shape[1], band2.shape[1]
        material = np.concatenate(mats + [np.full(ne_b1 + ne_b2, AIR)])
        magnet = np.concatenate(mags + [np.zeros(ne_b1 + ne_b2, int)])
        band = np.concatenate([np.zeros(sum(x.shape[1] for x in ts), int), np.full(ne_b1, 1), np.full(ne_b2, 2)])
        body = np.concatenate(body_id + [np.full(ne_b1 + ne_b2, -1)])
        outer = self.bodies["ring"].outer + off["ring"]
        return Assembled(p, t, material, magnet, band, body, outer, band_radii(self.design), (theta_s, theta_c, theta_r))


@dataclass
class Assembled:
    p: np.ndarray
    t: np.ndarray
    material: np.ndarray
    magnet: np.ndarray
    band: np.ndarray        # 0, or 1/2 for the inner/outer gap band elements
    body: np.ndarray        # 0 sun, 1 carrier, 2 ring, -1 band
    dirichlet: np.ndarray   # A = 0 nodes (outer boundary)
    radii: dict[str, float]
    angles: tuple[float, float, float] = (0.0, 0.0, 0.0)


def full_mesh(design: PMGDesign, theta_s: float, theta_c: float, theta_r: float, level: int = 3) -> GearMesh:
    """Baseline: the gear meshed anew for the given rotor angles, every body with its sectors already
    turned inside its frame (the band circles keep their nodes), to be solved at angles (0, 0, 0): nothing
    is reused from another position. Used to check the turned-body meshes of :class:`GearMesh`."""
    lv = MeshLevel(level)
    rot = {"sun": theta_s, "carrier": theta_c, "ring": theta_r}
    return GearMesh(design, lv, {b: body_mesh(design, b, lv, rot[b]) for b in BODIES})
