"""Field probes, coil flux and EMF (thesis §7.6, Eq. 7.24).

B at points (P1: constant in the element that contains the point), split into normal (radial) and
tangential parts; the flux per unit length through a line between two points is the difference of
the vector potential at its ends (FEMM's "circuitry of the magnetic potential"): for a coil with its
two sides at p1 and p2 and axial length L, Phi = L (A(p2) - A(p1)); EMF = -N dPhi/dt (Eq. 7.24).
"""
from __future__ import annotations

import numpy as np

from ..errors import InputError
from .fem import Solution


def _elements_of(sol: Solution, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    finder = sol.mesh.element_finder()
    try:
        return np.asarray(finder(np.asarray(x, float), np.asarray(y, float)))
    except ValueError:
        raise InputError("probes", "a probe point lies outside the meshed domain") from None


def flux_density(sol: Solution, x, y) -> tuple[np.ndarray, np.ndarray]:
    """(Bx, By) in T at points (m)."""
    e = _elements_of(sol, np.atleast_1d(x), np.atleast_1d(y))
    return sol.Bx[e], sol.By[e]


def normal_tangential(Bx, By, x, y) -> tuple[np.ndarray, np.ndarray]:
    """Radial (normal) and tangential components at points (x, y): B_n = B.e_r, B_t = B.e_theta."""
    phi = np.arctan2(y, x)
    c, s = np.cos(phi), np.sin(phi)
    return Bx * c + By * s, -Bx * s + By * c


def vector_potential(sol: Solution, x, y) -> np.ndarray:
    """A_z (Wb/m) at points, interpolated in the P1 elements (scikit-fem probes)."""
    P = sol.basis.probes(np.vstack([np.atleast_1d(x), np.atleast_1d(y)]).astype(float))
    return P @ sol.A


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
