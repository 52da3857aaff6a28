"""Inclusion properties of complex interval (Boche) and complex affine arithmetic.

Each operation's result must contain the exact result for every point drawn from the operands; the
real interval product is checked against mpmath.iv as an independent implementation."""
import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivetrain.uncertainty.affine import CAffine
from drivetrain.uncertainty.interval import CInterval, rmul

finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)
radius = st.floats(0.0, 50.0, allow_nan=False)


def _box(c, rr, ri):
    return CInterval.from_mid_rad(c, rr, ri)


def _points(box: CInterval, rng, n=400):
    return rng.uniform(box.re_lo, box.re_hi, n) + 1j * rng.uniform(box.im_lo, box.im_hi, n)


@settings(max_examples=200, deadline=None)
@given(a=finite, b=finite, c=finite, d=finite)
def test_real_product_matches_mpmath(a, b, c, d):
    lo1, hi1 = sorted((a, b))
    lo2, hi2 = sorted((c, d))
    lo, hi = rmul(np.float64(lo1), np.float64(hi1), np.float64(lo2), np.float64(hi2))
    ref = mpmath.iv.mpf([lo1, hi1]) * mpmath.iv.mpf([lo2, hi2])
    assert lo <= float(ref.a) and hi >= float(ref.b)
    assert np.isclose(lo, float(ref.a), rtol=1e-14, atol=1e-300)
    assert np.isclose(hi, float(ref.b), rtol=1e-14, atol=1e-300)


@settings(max_examples=150, deadline=None)
@given(xr=finite, xi=finite, yr=finite, yi=finite, a=radius, b=radius, c=radius, d=radius,
       op=st.sampled_from(["add", "sub", "mul", "div", "sqr"]))
def test_complex_interval_inclusion(xr, xi, yr, yi, a, b, c, d, op):
    rng = np.random.default_rng(0)
    X, Y = _box(xr + 1j * xi, a, b), _box(yr + 1j * yi, c, d)
    if op == "div" and np.hypot(max(abs(yr) - c, 0.0), max(abs(yi) - d, 0.0)) < 1e-3:
        return  # a divisor box at (or next to) the origin: covered by test_division_by_zero_box
    x, y = _points(X, rng), _points(Y, rng)
    ops = {"add": lambda: (X + Y, x + y), "sub": lambda: (X - Y, x - y), "mul": lambda: (X * Y, x * y),
           "div": lambda: (X / Y, x / y), "sqr": lambda: (X.sqr(), x * x)}
    res, exact = ops[op]()
    assert np.all(res.contains(exact))


def test_division_by_zero_box():
    R = CInterval(1.0, 2.0, 0.0, 0.0) / CInterval(-1.0, 1.0, -1.0, 1.0)
    assert np.isinf(R.re_lo) and np.isinf(R.re_hi)


def test_boche_product_is_exact_hull_for_points():
    # point x interval: Eq. (2.11) gives the exact rectangle of the product set
    Y = CInterval(1.0, 2.0, -1.0, 3.0)
    R = Y * (2.0 + 0.0j)
    assert (R.re_lo, R.re_hi, R.im_lo, R.im_hi) == pytest.approx((2.0, 4.0, -2.0, 6.0))


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 10_000), op=st.sampled_from(["mul", "div", "recip", "lin"]),
       scale=st.floats(0.001, 0.3))
def test_complex_affine_inclusion(seed, op, scale):
    rng = np.random.default_rng(seed)
    n = 4
    cx, cy = rng.normal(size=2) + 1j * rng.normal(size=2)
    cy = cy + 3.0 * np.sign(cy.real or 1.0)           # keep y away from 0 for the reciprocal
    ax = scale * (rng.normal(size=n) + 1j * rng.normal(size=n))
    ay = scale * (rng.normal(size=n) + 1j * rng.normal(size=n))
    X = CAffine(cx, ax, scale * 0.1, scale * 0.2)
    Y = CAffine(cy, ay, scale * 0.05, 0.0)
    eps = rng.uniform(-1, 1, (2000, n))
    er = rng.uniform(-1, 1, (2000, 4))
    x = X.evaluate(eps) + X.er * er[:, 0] + 1j * X.ei * er[:, 1]
    y = Y.evaluate(eps) + Y.er * er[:, 2] + 1j * Y.ei * er[:, 3]
    res, exact = {"mul": (X * Y, x * y), "div": (X / Y, x / y), "recip": (Y.reciprocal(), 1 / y),
                  "lin": (X.scale(2 - 1j) + Y - 3.0, (2 - 1j) * x + y - 3.0)}[op]
    assert np.all(res.to_interval().contains(exact))


def test_affine_linear_operations_are_exact():
    X = CAffine.parameters([1.0, 2.0], [0.1, 0.2])
    x1, x2 = X[0], X[1]
    s = (x1 + x2).scale(1j) - x1.scale(1j)       # = i x2 exactly: no error terms
    assert float(s.er) == 0.0 and float(s.ei) == 0.0
    iv = s.to_interval()
    assert (iv.im_lo, iv.im_hi) == pytest.approx((1.8, 2.2))


def test_affine_beats_interval_on_dependency():
    # x - x is exactly 0 in affine arithmetic but [-2r, 2r] in interval arithmetic
    X = CAffine(1.0 + 1.0j, np.array([0.1 + 0.05j]))
    I = X.to_interval()
    assert float((X - X).to_interval().rad_re) < 1e-300   # outward rounding adds one subnormal ulp
    assert float((I - I).rad_re) == pytest.approx(0.2)
