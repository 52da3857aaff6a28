"""Meshes of a coaxial PMG with gmsh, rotated without remeshing the gear (thesis §5.1.1).

The gear is meshed once as three bodies in their own frames: the sun (r < ra1), the carrier
(rb1 < r < ra2) and the ring with the outer air (r > rb2). Each air gap keeps a thin band
ra < r < rb in its middle third whose two circles carry the same number N of equally spaced nodes.
For rotor angles (theta_s, theta_c, theta_r) the bodies are rotated rigidly and only the two bands
are re-triangulated, by zipping the two node rings together: 2 N triangles per band, conforming,
at any angle (not only whole node steps). This is the "band re-meshed alone" variant of FEMM's
sliding band and GetDP's moving band, written here because scikit-fem has no moving band.
``full_mesh`` meshes the whole rotated geometry with gmsh: the baseline and check.
"""
from __future__ import annotations

import math
import signal
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .geometry import PMGDesign, Sector

AIR, STEEL, PM = 0, 1, 2
BODIES = ("sun", "carrier", "ring")
OUTER_AIR_FACTOR = 1.2      # outer air to 1.2 R_ext, A = 0 there (as the GetDP reference)


@dataclass(frozen=True)
class MeshLevel:
    """Element sizes: ``level`` 1 (coarse) .. 5 (fine); h_gap is the size in the air gaps."""

    level: int = 3

    def sizes(self, d: PMGDesign) -> tuple[float, float]:
        if not 1 <= self.level <= 6:
            raise InputError("mesh.level", f"must be 1..6, got {self.level}")
        gap = min(d.gap_inner, d.gap_outer)
        layers = {1: 2, 2: 3, 3: 4, 4: 6, 5: 8, 6: 12}[self.level]
        h_gap = gap / layers
        h_max = max(6 * h_gap, d.R_ext / (10 + 5 * self.level))
        return h_gap, h_max


@dataclass
class BodyMesh:
    body: str
    p: np.ndarray            # (2, Np) in the body frame
    t: np.ndarray            # (3, Ne)
    material: np.ndarray     # (Ne,) AIR/STEEL/PM
    magnet: np.ndarray       # (Ne,) +1/-1 radial magnetisation, 0 elsewhere
    rings: dict[str, np.ndarray]   # band circle name -> node indices at angles 2 pi i / N, i = 0..N-1
    outer: np.ndarray        # node indices on the outer boundary (ring body only)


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
    out = []
    for r in (br["ra1"], br["ra2"]):
        n = int(math.ceil(2 * math.pi * r / h_gap / (4 * d.q))) * 4 * d.q
        out.append(n)
    return tuple(out)


def _classify(d: PMGDesign, body: str, x: np.ndarray, y: np.ndarray):
    """Material and magnetisation of points (element centroids) in a body frame."""
    r = np.hypot(x, y)
    a = np.mod(np.arctan2(y, x), 2 * np.pi)
    R = d.R
    mat = np.full(r.shape, AIR)
    mag = np.zeros(r.shape, int)

    def in_sectors(sectors: list[Sector], rr, aa):
        hit = np.zeros(rr.shape, bool)
        sign = np.zeros(rr.shape, int)
        for s in sectors:
            a0, a1 = s.a0, s.a1
            rel = np.mod(aa - a0, 2 * np.pi)
            m = (rr > s.r_in) & (rr < s.r_out) & (rel < (a1 - a0))
            hit |= m
            sign[m] = s.magnetisation
        return hit, sign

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


def _gmsh_body(d: PMGDesign, body: str, level: MeshLevel, rotation: float = 0.0):
    """Mesh one body with gmsh, its sectors turned by ``rotation`` (rad) inside the body frame."""
    import gmsh

    R = d.R
    br = band_radii(d)
    n1, n2 = ring_nodes(d, level)
    h_gap, h_max = level.sizes(d)
    R_out = OUTER_AIR_FACTOR * R[7]
    gmsh.initialize(interruptible=False)
    try:
        gmsh.option.setNumber("General.Verbosity", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add(body)
        occ = gmsh.model.occ
        if body == "sun":
            radii, r_min, rays = [R[0], R[1], R[2], br["ra1"]], 0.0, [(s, R[1], R[2]) for s in d.magnet_sectors("sun")]
        elif body == "carrier":
            radii, r_min, rays = [br["rb1"], R[3], R[4], br["ra2"]], br["rb1"], [(s, R[3], R[4]) for s in d.pole_sectors()]
        elif body == "ring":
            radii, r_min, rays = [br["rb2"], R[5], R[6], R[7], R_out], br["rb2"], [(s, R[5], R[6]) for s in d.magnet_sectors("ring")]
        else:
            raise ValueError(body)
        disks = [occ.addDisk(0, 0, 0, r, r) for r in radii]
        lines = []
        for s, a, b in rays:
            for ang in (s.a0 + rotation, s.a1 + rotation):
                p1 = occ.addPoint(a * math.cos(ang), a * math.sin(ang), 0)
                p2 = occ.addPoint(b * math.cos(ang), b * math.sin(ang), 0)
                lines.append(occ.addLine(p1, p2))
        occ.fragment([(2, t) for t in disks], [(1, t) for t in lines])
        occ.removeAllDuplicates()
        occ.synchronize()
        if r_min > 0:   # drop the disk inside the body's inner band circle (centred, area pi r_min^2)
            inner = [(dim, tag) for dim, tag in occ.getEntities(2)
                     if abs(occ.getMass(dim, tag) - math.pi * r_min ** 2) < 1e-6 * math.pi * r_min ** 2
                     and math.hypot(*occ.getCenterOfMass(dim, tag)[:2]) < 1e-6 * r_min]
            if len(inner) != 1:
                raise InputError("mesh", f"{body}: could not isolate the inner disk of radius {r_min}")
            occ.remove(inner, recursive=True)
            occ.synchronize()
        # equally spaced nodes on the band circles
        ring_curves = {}
        for dim, tag in gmsh.model.getEntities(1):
            cx, cy, _ = occ.getCenterOfMass(dim, tag)
            rr = occ.getMass(dim, tag) / (2 * math.pi)      # a full circle centred on the axis
            for name, rad, n in (("ra1", br["ra1"], n1), ("rb1", br["rb1"], n1), ("ra2", br["ra2"], n2), ("rb2", br["rb2"], n2)):
                if abs(rr - rad) < 1e-6 * rad and math.hypot(cx, cy) < 1e-6 * rad:
                    gmsh.model.mesh.setTransfiniteCurve(tag, n + 1)
                    ring_curves[name] = tag
        f = gmsh.model.mesh.field
        fid = f.add("MathEval")
        g1, g2 = 0.5 * (R[2] + R[3]), 0.5 * (R[4] + R[5])
        f.setString(fid, "F", f"Min({h_max}, {h_gap} + 0.5*Max(0, Min(Abs(Sqrt(x*x+y*y)-{g1}), "
                              f"Abs(Sqrt(x*x+y*y)-{g2})) - {0.5 * max(d.gap_inner, d.gap_outer)}))")
        f.setAsBackgroundMesh(fid)
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.Algorithm", 6)
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        p = coords.reshape(-1, 3)[:, :2].T.copy()
        index = {int(t): i for i, t in enumerate(tags)}
        etypes, _, enodes = gmsh.model.mesh.getElements(2)
        tri = None
        for et, en in zip(etypes, enodes):
            if et == 2:
                tri = np.array([index[int(v)] for v in en], dtype=np.int64).reshape(-1, 3).T
        rings = {}
        for name, tag in ring_curves.items():
            ntags, _, _ = gmsh.model.mesh.getNodes(1, tag, includeBoundary=True)
            idx = np.unique([index[int(v)] for v in ntags])
            ang = np.mod(np.arctan2(p[1, idx], p[0, idx]), 2 * np.pi)
            n = n1 if name.endswith("1") else n2
            k = np.rint(ang / (2 * np.pi / n)).astype(int) % n
            if len(idx) != n or len(set(k)) != n:
                raise InputError("mesh", f"band circle {name}: expected {n} equally spaced nodes, got {len(idx)}")
            order = np.empty(n, dtype=np.int64)
            order[k] = idx
            rings[name] = order
    finally:
        gmsh.finalize()
        # the gmsh library resets SIGPIPE to its default (terminate) in C; Python ignores it so that a
        # write to a closed pipe raises instead (a pool stopped on Ctrl-C would otherwise kill us)
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    # orient every triangle counter-clockwise
    x, y = p[0, tri], p[1, tri]
    det = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
    tri[[1, 2]] = np.where(det < 0, tri[[2, 1]], tri[[1, 2]])
    cx, cy = p[0, tri].mean(0), p[1, tri].mean(0)
    c, sn = math.cos(-rotation), math.sin(-rotation)
    mat, mag = _classify(d, body, c * cx - sn * cy, sn * cx + c * cy)
    outer = np.flatnonzero(np.abs(np.hypot(p[0], p[1]) - R_out) < 1e-9 * R_out) if body == "ring" else np.array([], int)
    return BodyMesh(body, p, tri, mat, mag, rings, outer)


def zipper(inner: np.ndarray, outer: np.ndarray, shift_angle: float) -> np.ndarray:
    """Triangulate the band between two rings of N equally spaced nodes; ``shift_angle`` is the angle
    of the outer ring's node 0 minus that of the inner ring's node 0. Returns (3, 2N) CCW triangles."""
    n = len(inner)
    if len(outer) != n:
        raise ValueError("both band circles need the same number of nodes")
    step = 2 * np.pi / n
    k = int(np.floor(shift_angle / step))          # outer node j sits at inner angle (j + k) step + delta
    i = np.arange(n)
    b = outer[(i - k) % n]                          # outer node just after inner node i
    a0, a1 = inner, inner[(i + 1) % n]
    b1 = np.roll(b, -1)
    t1 = np.stack([a0, b, a1])                      # inner edge + the outer node between (CCW)
    t2 = np.stack([a1, b, b1])
    return np.concatenate([t1, t2], axis=1)


@dataclass
class GearMesh:
    """The three body meshes of a design; ``at(theta_s, theta_c, theta_r)`` assembles the rotated gear."""

    design: PMGDesign
    level: MeshLevel
    bodies: dict[str, BodyMesh]

    @classmethod
    def build(cls, design: PMGDesign, level: int = 3) -> "GearMesh":
        lv = MeshLevel(level)
        return cls(design, lv, {b: _gmsh_body(design, b, lv) for b in BODIES})

    @property
    def n_elements(self) -> int:
        n1, n2 = ring_nodes(self.design, self.level)
        return sum(b.t.shape[1] for b in self.bodies.values()) + 2 * (n1 + n2)

    def at(self, theta_s: float, theta_c: float, theta_r: float) -> "Assembled":
        angles = {"sun": theta_s, "carrier": theta_c, "ring": theta_r}
        ps, ts, mats, mags, body_id = [], [], [], [], []
        offset, offsets = 0, {}
        for bi, name in enumerate(BODIES):
            b = self.bodies[name]
            c, s = math.cos(angles[name]), math.sin(angles[name])
            ps.append(np.array([[c, -s], [s, c]]) @ b.p)
            ts.append(b.t + offset)
            mats.append(b.material), mags.append(b.magnet), body_id.append(np.full(b.t.shape[1], bi))
            offsets[name] = offset
            offset += b.p.shape[1]
        sun, car, ring = (self.bodies[n] for n in BODIES)
        band1 = zipper(sun.rings["ra1"] + offsets["sun"], car.rings["rb1"] + offsets["carrier"],
                       np.mod(theta_c - theta_s, 2 * np.pi))
        band2 = zipper(car.rings["ra2"] + offsets["carrier"], ring.rings["rb2"] + offsets["ring"],
                       np.mod(theta_r - theta_c, 2 * np.pi))
        t = np.concatenate(ts + [band1, band2], axis=1)
        ne_b1, ne_b2 = band1.shape[1], band2.shape[1]
        material = np.concatenate(mats + [np.full(ne_b1 + ne_b2, AIR)])
        magnet = np.concatenate(mags + [np.zeros(ne_b1 + ne_b2, int)])
        band = np.concatenate([np.zeros(sum(x.shape[1] for x in ts), int), np.full(ne_b1, 1), np.full(ne_b2, 2)])
        body = np.concatenate(body_id + [np.full(ne_b1 + ne_b2, -1)])
        p = np.concatenate(ps, axis=1)
        outer = ring.outer + offsets["ring"]
        return Assembled(p, t, material, magnet, band, body, outer, band_radii(self.design))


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


def full_mesh(design: PMGDesign, theta_s: float, theta_c: float, theta_r: float, level: int = 3) -> Assembled:
    """Baseline: mesh the whole gear anew at the given rotor angles (every body meshed by gmsh with
    its sectors already rotated; the band circles keep their nodes at 2 pi i / N), so nothing is
    reused from another position. Used to check the rotated-body meshes of :class:`GearMesh`."""
    lv = MeshLevel(level)
    rot = {"sun": theta_s, "carrier": theta_c, "ring": theta_r}
    gm = GearMesh(design, lv, {b: _gmsh_body(design, b, lv, rot[b]) for b in BODIES})
    return gm.at(0.0, 0.0, 0.0)
