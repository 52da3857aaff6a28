"""2D nonlinear magnetostatics in the A_z formulation (thesis Eq. 5.6-5.9) on Lagrange triangles of
order 1 or 2, solved by Newton's method with a line search, a sparse Cholesky and preconditioned
conjugate gradients.

    div( nu(|grad A|^2) grad A ) = -curl(nu Br)   in the gear,   A = 0 on the outer air boundary,

with B = curl(A e_z) = (dA/dy, -dA/dx). Magnets enter as an equivalent magnetisation: the weak
form  int nu grad A . grad v = int nu (Br_x dv/dy - Br_y dv/dx)  (H = nu (B - Br), radial Br).
Newton: J = int nu grad du . grad v + 2 nu'(b^2) (grad A . grad du)(grad A . grad v) over steel,
symmetric positive definite for a B-H curve with dH/dB > 0.

Where the time goes, and what is done about it (bench/bench_pmg.py measures each part):

- Everything that does not change when the rotors turn is computed once per design
  (:class:`GearSystem`): the bodies turn rigidly, and the element matrices, the magnet source and
  the torque integrands are invariant under a rotation of the element, so they are formed in the
  body frames. Per position only the two sliding bands (2 N1 + 2 N2 air triangles) are new.
- The element matrices are products of shape-function gradients at the quadrature points (the
  centroid for order 1, three points for order 2) with the reluctivity there, gathered into fixed
  CSR patterns by ``np.bincount``; the linear (air, magnet) part of the bodies is one fixed matrix.
  (Written by hand: scikit-fem's generic assembly re-runs its quadrature kernels at every Newton
  step and costs more than the solve; the tests check these matrices against scikit-fem's ``asm``.)
- The Newton systems are solved by conjugate gradients preconditioned with a Cholesky factor of an
  earlier Jacobian of the same gear (the same unknowns at every position and, for designs of one
  topology, every design): a few triangular solves per step instead of a factorisation. The factor
  is renewed (numeric phase only while the pattern is unchanged) when the preconditioned CG stops
  converging fast. Warm starts from the previous position (:class:`Sweep`) do the rest.
- Second-order elements (``order=2``) reach 0.1 % of the converged torque on the coarsest mesh,
  which first-order ones do not reach on a mesh three times finer (bench/bench_p2.py); they cost
  2-3x more per position than first-order elements on the default level.
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError, SolverError
from .linalg import SPDFactor
from .materials import MU0, NU0, Magnet, Steel
from .mesh import AIR, BODIES, PM, STEEL, Assembled, GearMesh, band_radii

CG_MAX = 25            # preconditioned CG iterations before a step is solved directly
REFACTOR_CG = 5        # a CG step that needed more iterations renews the factor for the next step
DIRECT_ABOVE = 1e-2    # far from the solution (|r|/|f| above this) the Jacobian changes too much: direct steps
ETA_MAX, ETA_C = 0.1, 10.0   # inexact Newton: CG to min(ETA_MAX, ETA_C |r|/|f|) of |r|


def p1_gradients(p: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradients of the three barycentric coordinates of each triangle, (3, 2, Ne) in 1/m, and the
    signed areas (m^2; positive for counter-clockwise triangles)."""
    x, y = p[0, t], p[1, t]
    det = (x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0])
    G = np.stack([np.stack([y[1] - y[2], x[2] - x[1]]), np.stack([y[2] - y[0], x[0] - x[2]]),
                  np.stack([y[0] - y[1], x[1] - x[0]])]) / det
    return G, 0.5 * det


# quadrature on the triangle in barycentric coordinates: (points (nq, 3), weights (nq,) summing to 1).
# Order 1: the centroid (exact for the constant P1 gradients); order 2: the three-point rule of degree
# two (exact for the products of P2 gradients with a constant reluctivity; Strang and Fix)
QUADRATURE = {1: (np.array([[1 / 3, 1 / 3, 1 / 3]]), np.array([1.0])),
              2: (np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]]), np.full(3, 1 / 3))}
EDGES = ((0, 1), (1, 2), (2, 0))       # local edges of a triangle: P2 degrees of freedom 3, 4, 5


def shape_values(order: int, lam: np.ndarray) -> np.ndarray:
    """Lagrange shape functions at barycentric points lam (3, ...): (3, ...) for P1, (6, ...) for P2
    (vertices lam_i (2 lam_i - 1), edge midpoints 4 lam_i lam_j)."""
    if order == 1:
        return lam
    return np.stack([lam[0] * (2 * lam[0] - 1), lam[1] * (2 * lam[1] - 1), lam[2] * (2 * lam[2] - 1),
                     4 * lam[0] * lam[1], 4 * lam[1] * lam[2], 4 * lam[2] * lam[0]])


def shape_gradients(order: int, G: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Gradients of the shape functions, (nb, 2, Ne, nq), from the barycentric gradients G (3, 2, Ne)
    at barycentric points lam (nq, 3) (the same for every element) or (3, Ne, nq) (one per element)."""
    L = lam.T[:, None, :] if lam.ndim == 2 else lam[:, None, :, :]            # (3, 1|Ne, nq)
    Gq = G[:, :, :, None]                                                     # (3, 2, Ne, 1)
    if order == 1:
        return np.broadcast_to(Gq, G.shape + (L.shape[-1],))
    L = L[:, None]                                                            # (3, 1, 1|Ne, nq)
    out = [(4 * L[i] - 1) * Gq[i] for i in range(3)]
    out += [4 * (L[i] * Gq[j] + L[j] * Gq[i]) for i, j in EDGES]
    return np.stack(out)


class _Scatter:
    """The nb x nb entries of each element matrix mapped to the slots of one CSR pattern on the free
    unknowns (rows or columns of Dirichlet unknowns dropped)."""

    def __init__(self, t_red: np.ndarray, m: int):
        nb, ne = t_red.shape
        rows = np.broadcast_to(t_red[:, None, :], (nb, nb, ne))
        cols = np.broadcast_to(t_red[None, :, :], (nb, nb, ne))
        self.keep = ((rows >= 0) & (cols >= 0)).ravel()
        key = rows.ravel()[self.keep] * m + cols.ravel()[self.keep]
        uniq, self.slot = np.unique(key, return_inverse=True)
        self.nnz = len(uniq)
        r, c = np.divmod(uniq, m)
        self.indptr = np.searchsorted(r, np.arange(m + 1)).astype(np.int32)
        self.indices = c.astype(np.int32)
        self.m = m

    def csr(self, vals: np.ndarray) -> sp.csr_matrix:
        """vals: (nb, nb, Ne), vals[i, j, e] the entry (row dof i, column dof j) of element e."""
        data = np.bincount(self.slot, weights=vals.ravel()[self.keep], minlength=self.nnz)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.m, self.m))


@dataclass
class Solution:
    """A solved position: ``A`` the potential (Wb/m) at every degree of freedom of the system (the
    nodes in the order of :meth:`GearMesh.at` first: ``A_nodes``), ``dofs`` the degrees of freedom of
    each element of ``assembled.t`` (bodies, then bands), the torques (N m), and the Newton
    iterations, residual, CG iterations and factorisations it took. The rotated mesh (``assembled``)
    and the flux density at the element centroids (``Bx``, ``By``, T) are formed when first asked for."""

    A: np.ndarray
    system: "GearSystem"
    angles: tuple[float, float, float]
    dofs: np.ndarray
    iterations: int
    residual: float
    torques: dict = field(default_factory=dict)
    cg_iterations: int = 0
    factorisations: int = 0
    shifts: tuple | None = None     # ((dx, dy) per body, m) of an eccentric solve, None: concentric

    @property
    def A_nodes(self) -> np.ndarray:
        return self.A[:self.system.n_nodes]

    @cached_property
    def assembled(self) -> Assembled:
        a = self.system.gm.at(*self.angles)
        if self.shifts is not None:          # eccentric bodies: their nodes moved with them
            off = np.asarray(self.shifts, float)[self.system.body_of_node]      # (n_nodes, 2)
            a.p = a.p + off.T
        return a

    @cached_property
    def forces(self) -> dict[str, np.ndarray]:
        """Net magnetic forces (N, (Fx, Fy) in the fixed frame) on sun, carrier and ring:
        :meth:`GearSystem.forces`."""
        return self.system.forces(self.A, self.angles)

    def potential(self, elem: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """A (Wb/m) at barycentric points lam (3, n) of elements elem (n,)."""
        return np.sum(shape_values(self.system.order, lam) * self.A[self.dofs[:, elem]], axis=0)

    def flux_density(self, elem: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Bx, By) (T, global frame) at barycentric points lam (3, n) of elements elem (n,)."""
        a = self.assembled
        G, _ = p1_gradients(a.p, a.t[:, elem])
        Gq = shape_gradients(self.system.order, G, lam[:, :, None])[..., 0]      # (nb, 2, n)
        g = np.einsum("ie,ike->ke", self.A[self.dofs[:, elem]], Gq)
        return g[1], -g[0]

    @cached_property
    def _B(self) -> tuple[np.ndarray, np.ndarray]:
        ne = self.dofs.shape[1]
        return self.flux_density(np.arange(ne), np.full((3, ne), 1 / 3))

    @property
    def Bx(self) -> np.ndarray:
        return self._B[0]

    @property
    def By(self) -> np.ndarray:
        return self._B[1]


class GearSystem:
    """The system of one meshed design in Lagrange elements of order 1 or 2, assembled once, solved at
    any rotor angles.

    Degrees of freedom: the nodes of the three bodies (:meth:`GearMesh.at` order), then (order 2) the
    midpoints of the body edges, then the midpoints of the edges across the two sliding bands (their
    number is fixed, 2 N1 + 2 N2, the edges they sit on change with the angles); unknowns: all but
    those on the outer boundary. ``solve`` returns the :class:`Solution` with the torques on sun,
    carrier and ring."""

    mesh_seconds = math.nan        # set by system_for: wall time of the mesh and of this assembly
    assembly_seconds = math.nan

    def __init__(self, gm: GearMesh, magnet: Magnet = Magnet(), like: "GearSystem | None" = None,
                 order: int = 1):
        """``like``: the system of an earlier design. When both meshes have the same triangles (one is
        the radial morph of the other, :attr:`GearMesh.topology`) and the same order, its numbering,
        sparsity patterns and slot maps are reused, and :meth:`same_topology` tells a caller that
        factors and potentials carry over degree of freedom for degree of freedom."""
        if order not in (1, 2):
            raise InputError("element_order", f"must be 1 or 2, got {order}")
        self.gm, self.magnet, self.order = gm, magnet, order
        off = gm.offsets()
        bodies = [gm.bodies[b] for b in BODIES]
        self.p_body = np.concatenate([b.p for b in bodies], axis=1)
        self.t_body = np.concatenate([b.t + off[b.body] for b in bodies], axis=1)
        material = np.concatenate([b.material for b in bodies])
        sign = np.concatenate([b.magnet for b in bodies]).astype(float)
        self.material = material
        if like is not None and like.order == order and like._same_mesh(self.t_body, material):
            for k in ("body_of_element", "body_of_node", "n_nodes", "n_edges", "edge_keys", "edge_nodes", "e_body",
                      "n", "free", "red", "m", "lin", "is_steel", "lin_scatter", "s_e", "s_red", "s_scatter",
                      "s_keep", "ring_pairs"):
                setattr(self, k, getattr(like, k))
        else:
            self._numbering(gm, bodies, off, material)
        lam, wq = QUADRATURE[order]
        G, area = p1_gradients(self.p_body, self.t_body)
        Gq = shape_gradients(order, G, lam)                                # (nb, 2, Ne, nq)
        w = area[:, None] * wq[None, :]                                    # (Ne, nq) quadrature weights, m^2
        is_pm = material == PM
        nu = np.where(is_pm, magnet.nu, NU0)
        # linear part of the bodies (air, magnets): one fixed matrix
        lin = self.lin
        unit_lin = np.einsum("ikeq,jkeq,eq->ije", Gq[:, :, lin], Gq[:, :, lin], w[lin])
        self.K_body = self.lin_scatter.csr(unit_lin * nu[lin])
        # steel: nonlinear, reassembled at every Newton step through a fixed pattern
        st = self.is_steel
        self.s_G = np.ascontiguousarray(Gq[:, :, st])                      # (nb, 2, Ns, nq)
        self.s_w = w[st]
        self.s_unit = np.einsum("ikeq,jkeq->ijeq", self.s_G, self.s_G) * self.s_w   # (nb, nb, Ns, nq)
        # magnet source f_i = int nu_pm (Br_x dphi_i/dy - Br_y dphi_i/dx), Br radial at the quadrature points
        X = np.einsum("qa,iae->ieq", lam, self.p_body[:, self.t_body])    # (2, Ne, nq) points, body frames
        pmi = np.flatnonzero(is_pm)
        rq = np.hypot(X[0, pmi], X[1, pmi])
        brx = sign[pmi, None] * magnet.Br * X[0, pmi] / rq
        bry = sign[pmi, None] * magnet.Br * X[1, pmi] / rq
        fe = magnet.nu * np.sum(w[pmi] * (brx * Gq[:, 1, pmi] - bry * Gq[:, 0, pmi]), axis=-1)   # (nb, npm)
        f = np.bincount(self.e_body[:, pmi].ravel(), weights=fe.ravel(), minlength=self.n)
        self.f = f[self.free]
        self.fnorm = float(np.linalg.norm(self.f)) or 1.0
        self.G, self.Gq, self.w, self.X = G, Gq, w, X
        self._torque_weights()

    def _numbering(self, gm: GearMesh, bodies, off, material):
        """Degrees of freedom, the free ones, and the fixed patterns of the bodies."""
        self.body_of_element = np.concatenate([np.full(b.t.shape[1], i) for i, b in enumerate(bodies)])
        self.body_of_node = np.concatenate([np.full(b.p.shape[1], i) for i, b in enumerate(bodies)])
        nv = self.n_nodes = self.p_body.shape[1]
        t = self.t_body
        dirichlet = gm.bodies["ring"].outer + off["ring"]
        # the band circles: consecutive nodes, whose edges the bands share with the bodies
        rings = [gm.bodies["sun"].rings["ra1"] + off["sun"], gm.bodies["carrier"].rings["rb1"] + off["carrier"],
                 gm.bodies["carrier"].rings["ra2"] + off["carrier"], gm.bodies["ring"].rings["rb2"] + off["ring"]]
        self.ring_pairs = np.concatenate([np.stack([r, np.roll(r, -1)]) for r in rings], axis=1)
        if self.order == 1:
            self.n_edges = 0
            self.edge_keys = np.zeros(0, np.int64)
            self.edge_nodes = np.zeros((2, 0), np.int64)
            self.e_body = t
            n_band = 0
        else:
            a = np.concatenate([t[i] for i, _ in EDGES])
            b = np.concatenate([t[j] for _, j in EDGES])
            key = np.minimum(a, b) * nv + np.maximum(a, b)
            self.edge_keys, inv = np.unique(key, return_inverse=True)
            self.n_edges = len(self.edge_keys)
            self.edge_nodes = np.stack(np.divmod(self.edge_keys, nv))
            self.e_body = np.concatenate([t, nv + inv.reshape(3, -1)])
            n1, n2 = (len(r) for r in rings[::2])
            n_band = 2 * n1 + 2 * n2                     # cross edges of the two bands
            on_outer = np.isin(self.edge_nodes, dirichlet).all(axis=0)
            dirichlet = np.concatenate([dirichlet, nv + np.flatnonzero(on_outer)])
        self.n = nv + self.n_edges + n_band
        self.free = np.setdiff1d(np.arange(self.n), dirichlet)
        self.red = np.full(self.n, -1, dtype=np.int64)
        self.red[self.free] = np.arange(len(self.free))
        self.m = len(self.free)
        self.is_steel = material == STEEL
        self.lin = ~self.is_steel
        self.lin_scatter = _Scatter(self.red[self.e_body[:, self.lin]], self.m)
        self.s_e = self.e_body[:, self.is_steel]
        self.s_red = self.red[self.s_e]
        self.s_scatter = _Scatter(self.s_red, self.m)
        self.s_keep = (self.s_red >= 0).ravel()

    def _same_mesh(self, t_body: np.ndarray, material: np.ndarray) -> bool:
        return (t_body.shape == self.t_body.shape and np.array_equal(t_body, self.t_body)
                and np.array_equal(material, self.material))

    def same_topology(self, other: "GearSystem | None") -> bool:
        """True when ``other`` has the same unknowns and patterns (its factor and potentials fit)."""
        return (other is not None and other.order == self.order and other.m == self.m
                and other._same_mesh(self.t_body, self.material))

    # ------------------------------------------------------------------ torques
    def _torque_weights(self):
        """Arkkio's torque (N m) on everything inside air gap 1 (inner), 2 (outer), 3 (the outer air),
        T = L/(mu0 sum dr) int r B_r B_theta dS over the rigid air layers of the gap on either side of
        the sliding band, r_i < r < r_a and r_b < r < r_o (§5.1.4: the average of the Maxwell stress
        over many circles of the gap; every circle carries the same torque, and the band's own
        triangles, whose shape depends on how far its two rings are offset, would bias the average
        off the node steps). Integrated at the quadrature points in the body frames: B_r B_theta does
        not change when an element turns."""
        R = band_radii(self.gm.design)
        L = self.gm.design.L
        layers = {1: [(R["R2"], R["ra1"]), (R["rb1"], R["R3"])], 2: [(R["R4"], R["ra2"]), (R["rb2"], R["R5"])],
                  3: [(R["R7"], R["R_out"])]}
        cx, cy = self.p_body[0, self.t_body].mean(0), self.p_body[1, self.t_body].mean(0)
        rc = np.hypot(cx, cy)
        air = self.material == AIR
        self._tq = {}
        for gap, lay in layers.items():
            sel = np.zeros(rc.shape, bool)
            for r_i, r_o in lay:
                sel |= (rc > r_i) & (rc < r_o)
            idx = np.flatnonzero(sel & air)
            dr = sum(r_o - r_i for r_i, r_o in lay)
            X = self.X[:, idx]
            r = np.hypot(X[0], X[1])
            self._tq[gap] = (idx, X[0] / r, X[1] / r, L / (MU0 * dr) * r * self.w[idx])

    def forces(self, A: np.ndarray, angles) -> dict[str, np.ndarray]:
        """Net forces (N, (Fx, Fy) in the fixed frame) on sun, carrier and ring of a potential at
        rotor angles (rad): the Maxwell stress averaged over the same air layers as the torque
        (:meth:`_torque_weights`), F = L/(mu0 sum dr) int (B_r B - |B|^2 e_r / 2) dS, i.e. the
        weighted-stress form -int T . grad w dS with w falling linearly across the layers from 1 on
        the inner side to 0 on the outer (exact for any such w in the exact field; the band, where
        w is constant, takes no part). Formed in each element's body frame (turned back by that
        body's angle): F(gap 1) on the sun, F(gap 2) on sun + carrier, F(outer air) on the whole gear
        (zero for an isolated gear). Eccentric bodies (:meth:`solve` ``shifts``) keep their layers
        in their own frames: the weighting stays a valid w. This is the unbalanced magnetic pull on
        the bearings."""
        F = {}
        for gap, (idx, c, s, w) in self._tq.items():
            g = np.einsum("ie,ikeq->keq", A[self.e_body[:, idx]], self.Gq[:, :, idx])
            Bx, By = g[1], -g[0]
            Br = Bx * c + By * s
            B2 = 0.5 * (Bx * Bx + By * By)
            ww = w / np.hypot(self.X[0, idx], self.X[1, idx])        # L/(mu0 sum dr) dS: the torque weight over r
            fx, fy = np.sum(ww * (Br * Bx - B2 * c), axis=-1), np.sum(ww * (Br * By - B2 * s), axis=-1)   # (n_idx,)
            th = np.asarray(angles, float)[self.body_of_element[idx]]
            F[gap] = np.array([np.sum(np.cos(th) * fx - np.sin(th) * fy), np.sum(np.sin(th) * fx + np.cos(th) * fy)])
        return {"sun": F[1], "carrier": F[2] - F[1], "ring": F[3] - F[2], "total": F[3]}

    def torques(self, A: np.ndarray) -> dict[str, float]:
        """Torques on sun, carrier and ring (N m) of a potential (all degrees of freedom): T_sun =
        T(gap 1), T_sun + T_carrier = T(gap 2), T_ring = T(outer air) - T(gap 2), with T(outer air)
        the Maxwell torque on the whole gear from the air outside the ring yoke (zero for an isolated
        gear: ``total``, a check)."""
        T = {}
        for gap, (idx, c, s, w) in self._tq.items():
            g = np.einsum("ie,ikeq->keq", A[self.e_body[:, idx]], self.Gq[:, :, idx])
            Bx, By = g[1], -g[0]
            T[gap] = float(np.sum(w * (Bx * c + By * s) * (-Bx * s + By * c)))
        return {"sun": T[1], "carrier": T[2] - T[1], "ring": T[3] - T[2], "total": T[3]}

    # ------------------------------------------------------------------ positions
    def band_dofs(self, angles) -> tuple[np.ndarray, np.ndarray]:
        """Triangles of the two sliding bands at rotor angles (theta_s, theta_c, theta_r) (rad) as
        node indices (3, Nb), and their degrees of freedom (3 or 6, Nb): the band circles' edges are
        body edges, the edges across a band get the band's own midpoint unknowns, numbered in the
        order of their node pairs."""
        tb = np.concatenate(self.gm.band_triangles(*angles), axis=1)
        if self.order == 1:
            return tb, tb
        nv = self.n_nodes
        a = np.stack([tb[i] for i, _ in EDGES])
        b = np.stack([tb[j] for _, j in EDGES])
        key = np.minimum(a, b) * nv + np.maximum(a, b)
        pos = np.minimum(np.searchsorted(self.edge_keys, key), len(self.edge_keys) - 1)
        on_body = self.edge_keys[pos] == key
        cross, inv = np.unique(key[~on_body], return_inverse=True)
        dofs = np.empty_like(key)
        dofs[on_body] = nv + pos[on_body]
        dofs[~on_body] = nv + self.n_edges + inv
        return tb, np.concatenate([tb, dofs])

    def band_matrix(self, angles, shifts=None):
        """The air of the two sliding bands at the rotor angles on the free unknowns, the bands'
        triangles (nodes) and degrees of freedom; ``shifts``: see :meth:`solve`."""
        tb, eb = self.band_dofs(angles)
        lam, wq = QUADRATURE[self.order]
        G, area = p1_gradients(self._rotated(angles, np.unique(tb), shifts), tb)
        if shifts is not None and np.any(area <= 0):
            raise InputError("eccentricity", "a rotor displaced this far folds the sliding band's triangles: at most "
                             "about a sixth of the air gap")
        Gq = shape_gradients(self.order, G, lam)
        unit = np.einsum("ikeq,jkeq,eq->ije", Gq, Gq, np.abs(area)[:, None] * wq * NU0)   # either orientation
        tr = self.red[eb]
        rows = np.broadcast_to(tr[:, None, :], unit.shape).ravel()
        cols = np.broadcast_to(tr[None, :, :], unit.shape).ravel()
        ok = (rows >= 0) & (cols >= 0)
        K = sp.csr_matrix((unit.ravel()[ok], (rows[ok], cols[ok])), shape=(self.m, self.m))
        return K, tb, eb

    def _rotated(self, angles, nodes=None, shifts=None) -> np.ndarray:
        """Global coordinates of all nodes (or only of ``nodes``; others left at the body frame),
        each body turned by its angle and then moved by its shift (m; None: none)."""
        p = self.p_body.copy()
        idx = np.arange(self.n_nodes) if nodes is None else nodes
        for bi, th in enumerate(angles):
            k = idx[self.body_of_node[idx] == bi]
            c, s = math.cos(th), math.sin(th)
            x, y = self.p_body[0, k], self.p_body[1, k]
            dx, dy = (0.0, 0.0) if shifts is None else (float(v) for v in shifts[bi])
            p[0, k], p[1, k] = c * x - s * y + dx, s * x + c * y + dy
        return p

    def _band_start(self, A: np.ndarray, tb: np.ndarray, eb: np.ndarray) -> np.ndarray:
        """A start whose band midpoint unknowns are the means of their edges' end values (the linear
        interpolant across the band; the midpoints of another position belong to other edges)."""
        if self.order == 1:
            return A
        A = A.copy()
        first = self.n_nodes + self.n_edges
        for k, (i, j) in enumerate(EDGES):
            d = eb[3 + k]
            sel = d >= first
            A[d[sel]] = 0.5 * (A[tb[i, sel]] + A[tb[j, sel]])
        return A

    # ------------------------------------------------------------------ Newton
    def _residual(self, x, K, steel):
        """K_lin x + steel part - f on the free unknowns, and the steel state (at the quadrature points)."""
        xf = np.zeros(self.n)
        xf[self.free] = x
        g = np.einsum("ie,ikeq->keq", xf[self.s_e], self.s_G)          # grad A, (2, Ns, nq)
        nu, dnu = steel.nu(g[0] * g[0] + g[1] * g[1])
        gi = np.einsum("keq,ikeq->ieq", g, self.s_G)                    # grad A . grad phi_i
        re = np.einsum("ieq,eq->ie", gi, nu * self.s_w)
        rs = np.bincount(self.s_red.ravel()[self.s_keep], weights=re.ravel()[self.s_keep], minlength=self.m)
        return K @ x + rs - self.f, (nu, dnu, gi)

    def _jacobian_steel(self, state) -> sp.csr_matrix:
        nu, dnu, gi = state
        vals = np.einsum("ijeq,eq->ije", self.s_unit, nu)
        vals += np.einsum("ieq,jeq,eq->ije", gi, gi, 2.0 * dnu * self.s_w)
        return self.s_scatter.csr(vals)

    def solve(self, angles, steel: Steel = Steel(), *, A0: np.ndarray | None = None,
              factor: SPDFactor | None = None, tol: float = 1e-5, max_iter: int = 60, shifts=None) -> Solution:
        """Solve at rotor angles (theta_s, theta_c, theta_r) (rad); ``shifts``: an eccentric gear,
        ((dx, dy) of the sun, carrier and ring, m, fixed frame), each body moved rigidly off the axis
        after its rotation (the bodies' element matrices and sources do not change under a rigid
        motion, only the sliding bands do); None: concentric.

        Newton with a backtracking line search on the residual norm. Each step is solved by CG
        preconditioned with ``factor``, a Cholesky factor of an earlier Jacobian of this gear (passed
        from position to position and from design to design of one topology), to a relative
        residual of min(ETA_MAX, ETA_C |r|/|f|) (inexact Newton); the factor is renewed, and the step
        solved directly, when there is none yet, the last CG needed more than REFACTOR_CG iterations,
        or the residual is above DIRECT_ABOVE (constants tuned on bench/bench_pmg.py). ``A0``: a
        starting potential (all degrees of freedom, as ``Solution.A``). Converged when the residual
        is below ``tol`` of the magnet source (1e-5: torques to a few 1e-6, measured). A failed line
        search or too many iterations raise SolverError."""
        angles = tuple(float(a) for a in angles)
        if shifts is not None:
            shifts = tuple((float(a), float(b)) for a, b in shifts)
        Kb, tb, eb = self.band_matrix(angles, shifts)
        K = self.K_body + Kb
        factor = SPDFactor() if factor is None else factor
        x = np.zeros(self.m) if A0 is None else self._band_start(np.asarray(A0, float), tb, eb)[self.free]
        n_cg, n_fact0 = 0, factor.numeric
        if steel.linear:
            J = K + self.s_scatter.csr(np.sum(self.s_unit, axis=-1) * (NU0 / steel.mu_r))
            factor.factor(J)
            x = factor.solve(self.f)
            return self._solution(x, angles, eb, 1, 0.0, n_cg, factor.numeric - n_fact0, shifts)
        r, state = self._residual(x, K, steel)
        res = np.linalg.norm(r) / self.fnorm
        last_cg = factor.last_cg if (factor.ready and factor.n == self.m) else REFACTOR_CG + 1
        for it in range(1, max_iter + 1):
            if res < tol:
                return self._solution(x, angles, eb, it - 1, res, n_cg, factor.numeric - n_fact0, shifts)
            J = K + self._jacobian_steel(state)
            dx = None
            if last_cg <= REFACTOR_CG and res < DIRECT_ABOVE:
                dx, last_cg = _pcg(J, -r, factor, rtol=min(ETA_MAX, ETA_C * res))
                n_cg += last_cg
            if dx is None:
                try:
                    factor.factor(J)
                except np.linalg.LinAlgError:
                    raise SolverError("solver", "the Newton Jacobian is not positive definite (B-H curve not monotone?)") from None
                dx, last_cg = factor.solve(-r), 0
            lam = 1.0
            for _ in range(12):          # backtracking line search on the residual norm
                xn = x + lam * dx
                rn, staten = self._residual(xn, K, steel)
                resn = np.linalg.norm(rn) / self.fnorm
                if resn < res:
                    break
                lam *= 0.5
            else:
                if last_cg:              # an inexact direction: solve this step exactly before giving up
                    last_cg = REFACTOR_CG + 1
                    continue
                raise SolverError("solver", f"Newton line search failed at iteration {it} (residual {res:.2e})")
            x, r, state, res = xn, rn, staten, resn
            factor.last_cg = last_cg
        raise SolverError("solver", f"Newton did not converge in {max_iter} iterations (residual {res:.2e})")

    def _solution(self, x, angles, eb, it, res, n_cg, n_fact, shifts=None) -> Solution:
        A = np.zeros(self.n)
        A[self.free] = x
        return Solution(A, self, angles, np.concatenate([self.e_body, eb], axis=1), it, res, self.torques(A),
                        n_cg, n_fact, shifts)


class Sweep:
    """Positions (and designs of one topology) solved one after another: each starts from the last
    solution, extrapolated linearly when the last two positions and the new one lie on a line in
    (theta_s, theta_c, theta_r) (a scan, a ripple sweep, a map row), and is preconditioned by the
    Cholesky factor carried along."""

    def __init__(self, system: GearSystem, steel: Steel = Steel(), factor: SPDFactor | None = None):
        self.system, self.steel = system, steel
        self.factor = factor or SPDFactor()
        self._hist: list[tuple[np.ndarray, np.ndarray]] = []

    def start(self, angles) -> np.ndarray | None:
        """The starting potential for ``angles`` from the positions solved so far."""
        if not self._hist:
            return None
        th = np.asarray(angles, float)
        (t1, A1) = self._hist[-1]
        if len(self._hist) == 1:
            return A1
        (t0, A0) = self._hist[-2]
        d1, d2 = t1 - t0, th - t1
        n1 = float(d1 @ d1)
        if n1 == 0.0:
            return A1
        s = float(d2 @ d1) / n1
        if 0.0 < s <= 2.0 and np.linalg.norm(d2 - s * d1) <= 1e-9 + 1e-6 * np.linalg.norm(d2):
            return A1 + s * (A1 - A0)
        return A1

    def solve(self, angles, shifts=None) -> Solution:
        sol = self.system.solve(angles, self.steel, A0=self.start(angles), factor=self.factor, shifts=shifts)
        self._hist = (self._hist + [(np.asarray(angles, float), sol.A)])[-2:]
        return sol

    def adopt(self, system: GearSystem) -> bool:
        """Move on to another design: keep the factor and the last potential when ``system`` has the
        same topology (a radial morph: same nodes, same patterns), else start afresh. True if kept."""
        keep = system.same_topology(self.system)
        self.system = system
        if keep:
            self._hist = self._hist[-1:]
        else:
            self._hist, self.factor = [], SPDFactor(self.factor.backend)
        return keep


_SYSTEMS: "OrderedDict[tuple, GearSystem]" = OrderedDict()


def system_for(design, level: int, magnet: Magnet | None = None, order: int = 1) -> GearSystem:
    """The :class:`GearSystem` of a design at a mesh level and element order, built once per process
    (the last four kept). A pool worker forked after the parent built it finds it here."""
    magnet = magnet or Magnet(design.Br, design.mu_r_pm)
    key = (design, int(level), magnet, int(order))
    if key in _SYSTEMS:
        _SYSTEMS.move_to_end(key)
        return _SYSTEMS[key]
    like = next(reversed(_SYSTEMS.values())) if _SYSTEMS else None
    t0 = time.perf_counter()
    gm = GearMesh.build(design, level)
    t1 = time.perf_counter()
    sysm = GearSystem(gm, magnet, like=like, order=order)
    sysm.mesh_seconds, sysm.assembly_seconds = t1 - t0, time.perf_counter() - t1
    _SYSTEMS[key] = sysm
    while len(_SYSTEMS) > 4:
        _SYSTEMS.popitem(last=False)
    return sysm


def _pcg(J: sp.csr_matrix, b: np.ndarray, factor: SPDFactor, rtol: float):
    """Conjugate gradients on J x = b preconditioned by ``factor`` (SciPy's ``cg``); (x, iterations),
    or (None, iterations) when CG_MAX iterations did not reach ``rtol``."""
    count = [0]

    def cb(_):
        count[0] += 1

    M = spla.LinearOperator(J.shape, matvec=factor.solve, dtype=float)
    x, info = spla.cg(J, b, rtol=rtol, maxiter=CG_MAX, M=M, callback=cb)
    return (x if info == 0 else None), count[0]


def solve(gm: GearMesh, angles, steel: Steel = Steel(), magnet: Magnet = Magnet(), order: int = 1, **kw) -> Solution:
    """One position of a mesh: ``GearSystem(gm, magnet, order=order).solve(angles, steel, **kw)``."""
    return GearSystem(gm, magnet, order=order).solve(angles, steel, **kw)


def fem_torques(d, level: int, theta_r: float, nonlinear: bool = True, fit: bool = True,
                linear_mu_r: float = 1e4, sweep=None, with_sweep: bool = False, order: int = 1):
    """Torques (N m) of a design by the 2D FEM at theta_s = theta_c = 0 near the ring angle theta_r.

    fit=False: one solve at theta_r. fit=True: the peak located by the fundamental through three
    solves at theta_r and theta_r +- pi/(4 n_r) (T = c + A cos y + B sin y, y = n_r (x - theta_r):
    B = (f+ - f-)/(2 sin phi), A = (f0 - (f+ + f-)/2)/(1 - cos phi), peak at y* = atan2(B, A)), then
    solved there; warm starts between the solves (the mesh turns rigidly). ``sweep``: the
    :class:`~drivetrain.magnetics.fem.Sweep` of the design before (kept when the topology is the
    same); ``with_sweep=True`` returns (torques, sweep) to pass on. ``order``: element order."""
    from ..parallel import one_blas_thread

    if not 1 <= level <= 6:
        raise InputError("fem_level", f"must be 1..6, got {level}")
    steel = Steel() if nonlinear else Steel(mu_r=linear_mu_r)
    system = system_for(d, level, order=order)
    if sweep is None or sweep.steel != steel:
        sweep = Sweep(system, steel)
    else:
        sweep.adopt(system)

    def at(th):
        return sweep.solve((0.0, 0.0, th)).torques

    with one_blas_thread():
        if not fit:
            out = dict(at(theta_r), theta_r_peak=theta_r)
        else:
            phi = np.pi / 4
            dx = phi / d.n_r
            f0 = at(theta_r)["sun"]
            fp = at(theta_r + dx)["sun"]
            fm = at(theta_r - dx)["sun"]
            B = (fp - fm) / (2 * np.sin(phi))
            A = (f0 - 0.5 * (fp + fm)) / (1 - np.cos(phi))
            th = theta_r + np.arctan2(B, A) / d.n_r
            out = dict(at(th), theta_r_peak=float(th))
    return (out, sweep) if with_sweep else out
