"""Magnetic materials: sintered NdFeB, electrical steel with a nonlinear B-H curve, air (thesis §5.1.1,
§7.6.4; docs/architecture.md). Reluctivities in m/H; the steel curve is handled as nu(b^2) so that Newton
iterations get d nu / d(b^2) directly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MU0 = 4e-7 * np.pi
NU0 = 1.0 / MU0

# FEMM material library "1010 Steel" (the curve the shared GetDP reference uses): B in T, H in A/m.
STEEL_1010_B = np.array([0, 0.2402, 0.8654, 1.1106, 1.2458, 1.331, 1.3895, 1.4446, 1.5187, 1.5851, 1.6671, 1.7061,
                         1.7842, 1.8631, 1.9008, 1.9493, 2.0125, 2.1012, 2.1439, 2.1869])
STEEL_1010_H = np.array([0, 238.73, 795.77, 1591.5, 3183.1, 4774.6, 6366.2, 7957.7, 11937, 15915, 23873, 31831,
                         55704, 79577, 103450, 127320, 159150, 206900, 254650, 318310])


@dataclass(frozen=True)
class Steel:
    """Electrical steel: nonlinear (piecewise-linear nu over b^2 through the B-H points, as GetDP's
    InterpolationLinear; beyond the last point H grows with slope 1/mu0) or linear with mu_r."""

    B: tuple[float, ...] = tuple(STEEL_1010_B)
    H: tuple[float, ...] = tuple(STEEL_1010_H)
    mu_r: float | None = None      # linear steel when set
    name: str = "1010 steel (FEMM library)"

    def __post_init__(self):
        B, H = np.asarray(self.B), np.asarray(self.H)
        if self.mu_r is None and (len(B) != len(H) or len(B) < 3 or np.any(np.diff(B) <= 0) or np.any(np.diff(H) <= 0)):
            from ..errors import InputError
            raise InputError("materials.steel", "the B-H curve needs >= 3 strictly increasing (B, H) points")
        nu = np.where(B > 0, H / np.where(B > 0, B, 1.0), 0.0)
        nu[0] = nu[1]
        b2 = B ** 2
        slope = np.diff(nu) / np.diff(b2)                # nu = c0 + c1 b^2 on each segment
        object.__setattr__(self, "_b2", b2)
        object.__setattr__(self, "_c1", slope)
        object.__setattr__(self, "_c0", nu[:-1] - slope * b2[:-1])

    @property
    def linear(self) -> bool:
        return self.mu_r is not None

    def nu(self, b2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(nu, d nu / d(b^2)) at squared flux densities b2 (T^2)."""
        b2 = np.asarray(b2, float)
        if self.linear:
            return np.full_like(b2, NU0 / self.mu_r), np.zeros_like(b2)
        xb, shape = self._b2, b2.shape
        b2 = b2.ravel()
        # segment index (b2 >= 0 = xb[0]; beyond the table: the last segment, replaced below)
        idx = np.minimum(np.searchsorted(xb, b2, side="right") - 1, len(xb) - 2)
        slope = self._c1[idx]
        nu = self._c0[idx] + slope * b2
        # saturation beyond the table: H = H_n + (b - B_n)/mu0, nu = H/b
        if b2.size and b2.max() > xb[-1]:
            big = b2 > xb[-1]
            b = np.sqrt(b2[big])
            Bn, Hn = self.B[-1], self.H[-1]
            nu_s = (Hn + (b - Bn) * NU0) / b
            dnu_db = (NU0 * b - (Hn + (b - Bn) * NU0)) / b ** 2
            nu[big] = nu_s
            slope[big] = dnu_db / (2 * b)
        return nu.reshape(shape), slope.reshape(shape)

    def h_form_table(self, points: int = 4000, b_max: float = 20.0) -> tuple[np.ndarray, np.ndarray]:
        """The same law in the H form the 3D FEM needs (B = mu0 mu_r(h^2) H): (h^2 in (A/m)^2, mu_r),
        the exact inverse of H = nu(b^2) b at ``points`` flux densities from 0 to ``b_max`` T (dense
        where the curve bends: uniform in b up to the table's end, geometric beyond). Interpolated
        linearly in h^2 it reproduces B(H) of this law to 1e-4 (tests/magnetics/test_fem3d.py)."""
        b_end = float(self.B[-1])
        n1 = int(0.8 * points)
        b = np.concatenate([np.linspace(0.0, b_end, n1)[1:], np.geomspace(b_end, b_max, points - n1 + 1)[1:]])
        nu, _ = self.nu(b ** 2)
        h = nu * b
        return np.concatenate([[0.0], h ** 2]), np.concatenate([[b[0] / h[0]], b / h]) / MU0


@dataclass(frozen=True)
class Magnet:
    """Sintered NdFeB: B = mu0 mu_r H + Br along the magnetisation (Br 1.28 T, mu_r 1.05, §7.6.4)."""

    Br: float = 1.28
    mu_r: float = 1.05

    @property
    def nu(self) -> float:
        return NU0 / self.mu_r
