"""Field probes, coil flux and EMF (thesis §7.6, Eq. 7.24).

B at points: the gradient of the second-order potential (linear in each element); with first-order
elements, whose field is constant per element and alternates between neighbouring triangles of a
structured mesh, the recovered nodal field (area-weighted mean of the element fields round each
node, over the elements of the same material as the one containing the point, so that the jump of
B_t at a steel surface is kept), interpolated linearly. Split into normal (radial) and tangential parts; the flux per unit length through a line between two points is the difference of
the vector potential at its ends (FEMM's "circuitry of the magnetic potential"): for a coil with its
two sides at p1 and p2 and axial length L, Phi = L (A(p2) - A(p1)); EMF = -N dPhi/dt (Eq. 7.24).
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .fem import Solution


def _barycentric(p: np.ndarray, t: np.ndarray, cand: np.ndarray, x: np.ndarray, y: np.ndarray):
    """Barycentric coordinates (3, n, k) of points (x, y) in candidate triangles cand (n, k)."""
    X, Y = p[0][t[:, cand]], p[1][t[:, cand]]                  # (3, n, k)
    det = (X[1] - X[0]) * (Y[2] - Y[0]) - (X[2] - X[0]) * (Y[1] - Y[0])
    l1 = ((X[2] - X[0]) * (Y[0] - y[:, None]) - (X[0] - x[:, None]) * (Y[2] - Y[0])) / det
    l2 = ((X[0] - x[:, None]) * (Y[1] - Y[0]) - (X[1] - X[0]) * (Y[0] - y[:, None])) / det
    return np.stack([1 - l1 - l2, l1, l2])


def _find(p, t, tree, x, y, k=12):
    """Index of the triangle containing each point (-1: none) and its barycentric coordinates:
    the k triangles with the nearest centroids are tested (scipy cKDTree)."""
    k = min(k, t.shape[1])
    _, cand = tree.query(np.stack([x, y], 1), k=k)
    cand = cand.reshape(len(x), k)
    lam = _barycentric(p, t, cand, x, y)
    inside = np.all(lam >= -1e-9, axis=0)
    hit = inside.any(axis=1)
    j = np.argmax(inside, axis=1)
    rows = np.arange(len(x))
    return np.where(hit, cand[rows, j], -1), lam[:, rows, j]


def locate(sol: Solution, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Element of ``sol.assembled.t`` containing each point (global coordinates, m) and the
    barycentric coordinates there. The bodies are searched in their own frames (a centroid tree per
    body, built once per system: the bodies turn rigidly), the two sliding bands at the position."""
    x, y = np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(y, float))
    S = sol.system
    trees = S.__dict__.setdefault("_probe_trees", {})
    elem = np.full(len(x), -1)
    lam = np.zeros((3, len(x)))
    for bi, th in enumerate(sol.angles):
        sel = np.flatnonzero(S.body_of_element == bi)
        if bi not in trees:
            from scipy.spatial import cKDTree
            c = S.p_body[:, S.t_body[:, sel]].mean(1)
            trees[bi] = cKDTree(c.T)
        todo = np.flatnonzero(elem < 0)
        if not len(todo):
            break
        cs, sn = np.cos(-th), np.sin(-th)
        xb, yb = cs * x[todo] - sn * y[todo], sn * x[todo] + cs * y[todo]
        e, l = _find(S.p_body, S.t_body[:, sel], trees[bi], xb, yb)
        ok = e >= 0
        elem[todo[ok]], lam[:, todo[ok]] = sel[e[ok]], l[:, ok]
    todo = np.flatnonzero(elem < 0)
    if len(todo):                                   # the sliding bands
        from scipy.spatial import cKDTree
        a = sol.assembled
        nb = S.t_body.shape[1]
        tb = a.t[:, nb:]
        e, l = _find(a.p, tb, cKDTree(a.p[:, tb].mean(1).T), x[todo], y[todo])
        ok = e >= 0
        elem[todo[ok]], lam[:, todo[ok]] = nb + e[ok], l[:, ok]
    if np.any(elem < 0):
        raise InputError("probes", "a probe point lies outside the meshed domain")
    return elem, lam


def flux_density(sol: Solution, x, y) -> tuple[np.ndarray, np.ndarray]:
    """(Bx, By) in T at points (m), global frame: the gradient of the finite-element potential at the
    point (second-order elements: linear in each element), or for first-order elements the recovered
    nodal field of the material of the containing element, interpolated linearly there."""
    e, lam = locate(sol, x, y)
    if sol.system.order == 2:
        return sol.flux_density(e, lam)
    field = _nodal_field(sol)
    mat = sol.assembled.material[e]
    nodes = sol.assembled.t[:, e]
    out = np.zeros((2, len(e)))
    for m in np.unique(mat):
        sel = mat == m
        for k, B in enumerate(field[int(m)]):
            out[k, sel] = np.sum(lam[:, sel] * B[nodes[:, sel]], axis=0)
    return out[0], out[1]


def _nodal_field(sol: Solution) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Recovered nodal (Bx, By) per material (first-order elements): area-weighted means of the
    element fields round each node."""
    cache = sol.__dict__.setdefault("_nodal_B", {})
    if not cache:
        a = sol.assembled
        x, y = a.p[0][a.t], a.p[1][a.t]
        area = 0.5 * np.abs((x[1] - x[0]) * (y[2] - y[0]) - (x[2] - x[0]) * (y[1] - y[0]))
        n = a.p.shape[1]
        for mat in np.unique(a.material):
            sel = a.material == mat
            nodes = a.t[:, sel].ravel()
            w = np.tile(area[sel], 3)
            wsum = np.bincount(nodes, weights=w, minlength=n)
            wsum[wsum == 0] = 1.0
            cache[int(mat)] = tuple(np.bincount(nodes, weights=w * np.tile(B[sel], 3), minlength=n) / wsum
                                    for B in (sol.Bx, sol.By))
    return cache


def normal_tangential(Bx, By, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Radial (normal) and tangential components at points (x, y): B_n = B.e_r, B_t = B.e_theta."""
    phi = np.arctan2(y, x)
    c, s = np.cos(phi), np.sin(phi)
    return Bx * c + By * s, -Bx * s + By * c


def vector_potential(sol: Solution, x, y) -> np.ndarray:
    """A_z (Wb/m) at points, interpolated in their elements."""
    e, lam = locate(sol, x, y)
    return sol.potential(e, lam)


def coil_flux(sol: Solution, p1, p2, L: float) -> float:
    """Flux (Wb) linked by one turn with its sides at p1 and p2 (axial length L), L (A(p2) - A(p1)):
    the flux crossing the segment p1 -> p2 towards its right-hand side (radially outwards when p1 -> p2
    runs counter-clockwise around the axis)."""
    A = vector_potential(sol, [p1[0], p2[0]], [p1[1], p2[1]])
    return float(L * (A[1] - A[0]))


def emf(flux: np.ndarray, theta_s: np.ndarray, omega_s: float, turns: int = 1) -> np.ndarray:
    """EMF (V) = -N dPhi/dt = -N (dPhi/dtheta_s) omega_s along a sweep in theta_s (Eq. 7.24)."""
    if turns < 1:
        raise InputError("probes.turns", f"must be >= 1, got {turns}")
    return -turns * np.gradient(flux, theta_s) * omega_s
