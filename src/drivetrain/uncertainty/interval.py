"""Complex interval arithmetic in Cartesian (rectangular) form after Boche (thesis Eq. 2.7-2.12).

Written here because no maintained Python library offers vectorised complex intervals. A
``CInterval`` holds four NumPy arrays (lower/upper bounds of the real and imaginary parts) that
broadcast like ordinary arrays, so one object carries a whole frequency axis. Every operation rounds
its bounds outwards by one ulp, so results enclose the exact set despite floating-point rounding.
"""
from __future__ import annotations

import numpy as np

_INF = np.inf


def _down(x):
    return np.nextafter(x, -_INF)


def _up(x):
    return np.nextafter(x, _INF)


# ------------------------------------------------------------------ real intervals (lo, hi) pairs
def rmul(alo, ahi, blo, bhi):
    """[a] * [b] = [min, max] of the four end-point products (0 * inf = 0, the interval convention)."""
    with np.errstate(invalid="ignore"):
        p = tuple(np.nan_to_num(x, nan=0.0, posinf=_INF, neginf=-_INF)
                  for x in (alo * blo, alo * bhi, ahi * blo, ahi * bhi))
    lo = np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3]))
    hi = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))
    return _down(lo), _up(hi)


def rsqr(alo, ahi):
    """[a]^2: tighter than [a]*[a] because both factors are the same number."""
    l2, h2 = alo * alo, ahi * ahi
    lo = np.where((alo <= 0) & (ahi >= 0), 0.0, np.minimum(l2, h2))
    return _down(lo) * (lo > 0), _up(np.maximum(l2, h2))


def rdiv(alo, ahi, blo, bhi):
    """[a] / [b]; an interval [b] containing 0 gives (-inf, inf)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lo, hi = rmul(alo, ahi, 1.0 / bhi, 1.0 / blo)
    bad = (blo <= 0) & (bhi >= 0)
    return np.where(bad, -_INF, _down(lo)), np.where(bad, _INF, _up(hi))


class CInterval:
    """x = [re_lo, re_hi] + i [im_lo, im_hi] (Eq. 2.7-2.8), element-wise over NumPy arrays."""

    __slots__ = ("re_lo", "re_hi", "im_lo", "im_hi")
    __array_ufunc__ = None  # ndarray (op) CInterval defers to the reflected operators below

    def __init__(self, re_lo, re_hi, im_lo=0.0, im_hi=0.0):
        self.re_lo, self.re_hi = np.asarray(re_lo, float), np.asarray(re_hi, float)
        self.im_lo, self.im_hi = np.asarray(im_lo, float), np.asarray(im_hi, float)

    # -------------------------------------------------------------- constructors
    @classmethod
    def point(cls, z) -> "CInterval":
        z = np.asarray(z, complex)
        return cls(z.real, z.real, z.imag, z.imag)

    @classmethod
    def from_mid_rad(cls, mid, rad_re, rad_im=0.0) -> "CInterval":
        mid = np.asarray(mid, complex)
        return cls(_down(mid.real - rad_re), _up(mid.real + rad_re), _down(mid.imag - rad_im), _up(mid.imag + rad_im))

    @classmethod
    def real(cls, lo, hi) -> "CInterval":
        return cls(lo, hi, 0.0, 0.0)

    @staticmethod
    def _wrap(y) -> "CInterval":
        return y if isinstance(y, CInterval) else CInterval.point(y)

    # -------------------------------------------------------------- properties
    @property
    def shape(self):
        return np.broadcast_shapes(self.re_lo.shape, self.re_hi.shape, self.im_lo.shape, self.im_hi.shape)

    @property
    def mid(self) -> np.ndarray:
        return 0.5 * (self.re_lo + self.re_hi) + 0.5j * (self.im_lo + self.im_hi)

    @property
    def rad_re(self) -> np.ndarray:
        return 0.5 * (self.re_hi - self.re_lo)

    @property
    def rad_im(self) -> np.ndarray:
        return 0.5 * (self.im_hi - self.im_lo)

    def contains(self, z) -> np.ndarray:
        z = np.asarray(z)
        return (self.re_lo <= z.real) & (z.real <= self.re_hi) & (self.im_lo <= z.imag) & (z.imag <= self.im_hi)

    def __getitem__(self, idx) -> "CInterval":
        b = np.broadcast_arrays(self.re_lo, self.re_hi, self.im_lo, self.im_hi)
        return CInterval(*(x[idx] for x in b))

    def __repr__(self) -> str:
        return f"CInterval(re=[{self.re_lo}, {self.re_hi}], im=[{self.im_lo}, {self.im_hi}])"

    # -------------------------------------------------------------- arithmetic (Eq. 2.9-2.12)
    def __add__(self, y) -> "CInterval":   # Eq. (2.9)
        y = self._wrap(y)
        return CInterval(_down(self.re_lo + y.re_lo), _up(self.re_hi + y.re_hi),
                         _down(self.im_lo + y.im_lo), _up(self.im_hi + y.im_hi))

    __radd__ = __add__

    def __neg__(self) -> "CInterval":
        return CInterval(-self.re_hi, -self.re_lo, -self.im_hi, -self.im_lo)

    def __sub__(self, y) -> "CInterval":   # Eq. (2.10)
        y = self._wrap(y)
        return CInterval(_down(self.re_lo - y.re_hi), _up(self.re_hi - y.re_lo),
                         _down(self.im_lo - y.im_hi), _up(self.im_hi - y.im_lo))

    def __rsub__(self, y) -> "CInterval":
        return self._wrap(y) - self

    def __mul__(self, y) -> "CInterval":   # Eq. (2.11), imaginary part x_r y_i + x_i y_r
        y = self._wrap(y)
        rr = rmul(self.re_lo, self.re_hi, y.re_lo, y.re_hi)
        ii = rmul(self.im_lo, self.im_hi, y.im_lo, y.im_hi)
        ri = rmul(self.re_lo, self.re_hi, y.im_lo, y.im_hi)
        ir = rmul(self.im_lo, self.im_hi, y.re_lo, y.re_hi)
        return CInterval(_down(rr[0] - ii[1]), _up(rr[1] - ii[0]), _down(ri[0] + ir[0]), _up(ri[1] + ir[1]))

    __rmul__ = __mul__

    def sqr(self) -> "CInterval":
        """x^2 = (x_r^2 - x_i^2) + 2 i x_r x_i, using the dependency-aware real square."""
        r2, i2 = rsqr(self.re_lo, self.re_hi), rsqr(self.im_lo, self.im_hi)
        ri = rmul(self.re_lo, self.re_hi, self.im_lo, self.im_hi)
        return CInterval(_down(r2[0] - i2[1]), _up(r2[1] - i2[0]), _down(2 * ri[0]), _up(2 * ri[1]))

    def abs2(self) -> tuple[np.ndarray, np.ndarray]:
        """|x|^2 = x_r^2 + x_i^2 as a real interval (lo, hi)."""
        r2, i2 = rsqr(self.re_lo, self.re_hi), rsqr(self.im_lo, self.im_hi)
        return _down(r2[0] + i2[0]), _up(r2[1] + i2[1])

    def __truediv__(self, y) -> "CInterval":   # Eq. (2.12): x y* / (y_r^2 + y_i^2)
        y = self._wrap(y)
        rr = rmul(self.re_lo, self.re_hi, y.re_lo, y.re_hi)
        ii = rmul(self.im_lo, self.im_hi, y.im_lo, y.im_hi)
        ir = rmul(self.im_lo, self.im_hi, y.re_lo, y.re_hi)
        ri = rmul(self.re_lo, self.re_hi, y.im_lo, y.im_hi)
        den = y.abs2()
        nr = (_down(rr[0] + ii[0]), _up(rr[1] + ii[1]))
        ni = (_down(ir[0] - ri[1]), _up(ir[1] - ri[0]))
        return CInterval(*rdiv(*nr, *den), *rdiv(*ni, *den))

    def __rtruediv__(self, y) -> "CInterval":
        return self._wrap(y) / self
