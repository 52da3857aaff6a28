"""Complex affine arithmetic (thesis Eq. 2.20-2.23, after Manson's complex affine analysis).

Written here because no maintained Python library offers it. A form is

    x^ = x0 + sum_i x_i eps_i + x_real eps_real + i x_imag eps_imag             (Eq. 2.20)

with complex x0, x_i, one eps_i in [-1, 1] per independent uncertain input, and non-negative real
error amplitudes x_real, x_imag. Affine operations (sum, difference, scaling by a point) are exact.
A non-affine operation (product, reciprocal) keeps the first-order part and bounds the rest by a new
noise symbol; as in Manson's formulation these new symbols are independent of every other symbol, so
they are accumulated into the form's own real and imaginary error terms (the number of shared
symbols stays that of the uncertain inputs). Arrays broadcast over trailing axes (e.g. frequency);
the coefficient array has the symbols on its first axis.
"""
from __future__ import annotations

import numpy as np

from .interval import CInterval


def _scale_err(lam, er, ei):
    """Error amplitudes of lam * (er eps_r + i ei eps_i) for a complex point lam, bounded in a box."""
    lr, li = np.abs(np.real(lam)), np.abs(np.imag(lam))
    return lr * er + li * ei, li * er + lr * ei


class CAffine:
    """A vectorised complex affine form: centre ``c``, coefficients ``a`` (n_symbols, ...), errors."""

    __slots__ = ("c", "a", "er", "ei")
    __array_ufunc__ = None  # ndarray (op) CAffine defers to the reflected operators below

    def __init__(self, c, a, er=0.0, ei=0.0):
        self.c = np.asarray(c, complex)
        self.a = np.asarray(a, complex)
        self.er = np.asarray(er, float)
        self.ei = np.asarray(ei, float)

    # -------------------------------------------------------------- constructors
    @classmethod
    def point(cls, z, n_symbols: int = 0) -> "CAffine":
        z = np.asarray(z, complex)
        return cls(z, np.zeros((n_symbols,) + z.shape, complex))

    @classmethod
    def parameters(cls, nominal, radius) -> "CAffine":
        """Independent real inputs x_e = v_e + r_e eps_e (Eq. 2.27-2.29); one symbol each."""
        v = np.asarray(nominal, float)
        return cls(v, np.diag(np.asarray(radius, float)).astype(complex))

    @classmethod
    def from_interval(cls, x: CInterval, n_symbols: int = 0) -> "CAffine":
        """Eq. (2.23): centre at the midpoint, half-widths as new (independent) real/imag symbols."""
        return cls(x.mid, np.zeros((n_symbols,) + np.shape(x.mid), complex), x.rad_re, x.rad_im)

    # -------------------------------------------------------------- properties
    @property
    def n_symbols(self) -> int:
        return self.a.shape[0]

    def rad_re(self) -> np.ndarray:
        """sum |Re x_i| + x_real (Eq. 2.21)."""
        return np.abs(self.a.real).sum(axis=0) + self.er

    def rad_im(self) -> np.ndarray:
        """sum |Im x_i| + x_imag (Eq. 2.22)."""
        return np.abs(self.a.imag).sum(axis=0) + self.ei

    def to_interval(self) -> CInterval:
        """Enclosing complex interval (Eq. 2.21-2.22)."""
        return CInterval.from_mid_rad(self.c, self.rad_re(), self.rad_im())

    def evaluate(self, eps: np.ndarray) -> np.ndarray:
        """Linear part at symbol values eps of shape (..., n_symbols) (error terms excluded)."""
        return self.c + np.tensordot(np.asarray(eps, float), self.a, axes=([-1], [0]))

    def __getitem__(self, idx) -> "CAffine":
        idx_t = idx if isinstance(idx, tuple) else (idx,)
        c, er, ei = np.broadcast_arrays(self.c, self.er, self.ei)
        a = np.broadcast_to(self.a, (self.n_symbols,) + c.shape)
        return CAffine(c[idx], a[(slice(None),) + idx_t], er[idx], ei[idx])

    # -------------------------------------------------------------- helpers
    @staticmethod
    def _lift(a: np.ndarray, ndim: int) -> np.ndarray:
        """Insert unit axes after the symbol axis so ``a`` broadcasts like a centre of ``ndim`` axes."""
        extra = ndim - (a.ndim - 1)
        return a.reshape((a.shape[0],) + (1,) * extra + a.shape[1:]) if extra > 0 else a

    @classmethod
    def _align(cls, a1: np.ndarray, a2: np.ndarray, ndim: int):
        a1, a2 = cls._lift(a1, ndim), cls._lift(a2, ndim)
        n1, n2 = a1.shape[0], a2.shape[0]
        if n1 != n2:
            n = max(n1, n2)
            pad = lambda a: np.concatenate([a, np.zeros((n - a.shape[0],) + a.shape[1:], complex)])  # noqa: E731
            a1, a2 = pad(a1), pad(a2)
        return a1, a2

    # -------------------------------------------------------------- affine operations (exact)
    def __add__(self, y) -> "CAffine":
        if not isinstance(y, CAffine):
            c = self.c + y
            return CAffine(c, self._lift(self.a, c.ndim), self.er, self.ei)
        a1, a2 = self._align(self.a, y.a, max(self.c.ndim, y.c.ndim))
        return CAffine(self.c + y.c, a1 + a2, self.er + y.er, self.ei + y.ei)

    __radd__ = __add__

    def __neg__(self) -> "CAffine":
        return CAffine(-self.c, -self.a, self.er, self.ei)

    def __sub__(self, y) -> "CAffine":
        return self + (-y)

    def __rsub__(self, y) -> "CAffine":
        return (-self) + y

    def scale(self, lam) -> "CAffine":
        """lam * x for a complex point lam (exact for the shared symbols)."""
        lam = np.asarray(lam)
        er, ei = _scale_err(lam, self.er, self.ei)
        c = self.c * lam
        return CAffine(c, self._lift(self.a, c.ndim) * lam, er, ei)

    # -------------------------------------------------------------- non-affine operations
    def __mul__(self, y) -> "CAffine":
        if not isinstance(y, CAffine):
            return self.scale(y)
        a1, a2 = self._align(self.a, y.a, max(self.c.ndim, y.c.ndim))
        er1, ei1 = _scale_err(y.c, self.er, self.ei)
        er2, ei2 = _scale_err(self.c, y.er, y.ei)
        # quadratic remainder dx*dy, bounded in a box: a new noise symbol (Manson)
        xr, xi, yr, yi = self.rad_re(), self.rad_im(), y.rad_re(), y.rad_im()
        qr = xr * yr + xi * yi
        qi = xr * yi + xi * yr
        return CAffine(self.c * y.c, self.c * a2 + y.c * a1, er1 + er2 + qr, ei1 + ei2 + qi)

    __rmul__ = __mul__

    def reciprocal(self) -> "CAffine":
        """1/x = 1/x0 - dx/x0^2 + dx^2/(x0^2 x): linear part plus a new symbol bounding the rest.

        The remainder is enclosed in complex interval arithmetic, [dx]^2 (1/x0^2) / [x] with [dx] and
        [x] the boxes of the deviation and of x, so that its real and imaginary parts are bounded
        apart (a small imaginary part is not swamped by the real spread). A box [x] containing 0
        gives an unbounded (infinite) error."""
        rr, ri = self.rad_re(), self.rad_im()
        c2 = self.c * self.c
        dev = CInterval.from_mid_rad(0.0, rr, ri)
        rem = dev.sqr() * (1.0 / c2) / CInterval.from_mid_rad(self.c, rr, ri)
        rem_re = np.maximum(np.abs(rem.re_lo), np.abs(rem.re_hi))
        rem_im = np.maximum(np.abs(rem.im_lo), np.abs(rem.im_hi))
        lin = -1.0 / c2
        er, ei = _scale_err(lin, self.er, self.ei)
        return CAffine(1.0 / self.c, self._lift(self.a, self.c.ndim) * lin, er + rem_re, ei + rem_im)

    def __truediv__(self, y) -> "CAffine":
        if not isinstance(y, CAffine):
            return self.scale(1.0 / np.asarray(y))
        return self * y.reciprocal()

    def __rtruediv__(self, y) -> "CAffine":
        return self.reciprocal() * y
