"""drivetrain.autodiff: the Jacobian written from a kernel's source equals the derivatives worked out by
hand for a kernel that uses every rule (an inlined law returning a tuple, tanh, abs, minimum, a
quotient, exp, arctan, sin, cos, sel, a branch on a parameter, two reads of one state, an output
row beyond ``lim``), compiled and in Python; and what it cannot differentiate it refuses by name."""
import numpy as np
import pytest
from numba import njit

from drivetrain.autodiff import DifferentiationError, jacobian_kernel, jacobian_source
from drivetrain.jit import add_at, jitable, sel


@jitable
def toy_law(x, k):
    """A law returning a tuple: k tanh(x) and |x| x."""
    return k * np.tanh(x), np.abs(x) * x


def k_toy(p, ix, y, f, rec):
    a = y[ix[0]]
    b = y[ix[1]]
    F, G = toy_law(a - b, p[0])
    H = sel(p[1] > 0.0, np.minimum(a, 2.0) / (1.0 + b * b), np.exp(b))
    if p[2] > 0.5:
        H = H + np.arctan(a) * np.sin(b)
    add_at(f, ix[2], F + H)
    add_at(f, ix[3], G * np.cos(a))
    add_at(f, ix[4], F * F)              # an accumulator: at or beyond lim, left out
    rec[0] = F


def by_hand(p, a, b):
    """d(row 2)/d(a, b) and d(row 3)/d(a, b) of k_toy, worked out on paper."""
    k, x = p[0], a - b
    sech2 = 1.0 / np.cosh(x) ** 2
    dF = np.array([k * sech2, -k * sech2])
    if p[1] > 0.0:
        dH = np.array([(1.0 if a <= 2.0 else 0.0) / (1.0 + b * b), -min(a, 2.0) * 2.0 * b / (1.0 + b * b) ** 2])
    else:
        dH = np.array([0.0, np.exp(b)])
    if p[2] > 0.5:
        dH = dH + np.array([np.sin(b) / (1.0 + a * a), np.arctan(a) * np.cos(b)])
    G, dG = abs(x) * x, 2.0 * abs(x)
    d3 = np.array([dG * np.cos(a) - G * np.sin(a), -dG * np.cos(a)])
    return dF + dH, d3


JAC_PY = jacobian_kernel(k_toy, globals(), lambda fn: fn, "jac_toy_py")
JAC_NB = jacobian_kernel(k_toy, globals(), jitable(inline=True), "jac_toy")


@njit
def _compiled(p, ix, y, J, lim):
    JAC_NB(p, ix, y, J, lim)


@pytest.mark.parametrize("p", [(1.3, 1.0, 1.0), (0.7, -1.0, 0.0), (2.0, 1.0, 0.0), (0.4, -1.0, 1.0)])
@pytest.mark.parametrize("a, b", [(0.3, -0.8), (2.5, 0.4), (-1.1, -0.2)])
def test_jacobian_equals_the_derivatives_by_hand(p, a, b):
    p = np.array(p)
    ix = np.array([0, 1, 2, 3, 5])
    y = np.array([a, b, 0.0, 0.0, 0.0, 0.0])
    d2, d3 = by_hand(p, a, b)
    for run in (JAC_PY, _compiled):
        J = np.zeros((6, 6))
        run(p, ix, y, J, 4)
        np.testing.assert_allclose(J[2, :2], d2, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(J[3, :2], d3, rtol=1e-13, atol=1e-15)
        assert not J[4:].any()                       # rows from lim on are not written
        assert not J[:, 2:].any()                    # nothing depends on what the kernel does not read


def test_two_reads_of_one_state_add_up():
    """ix[0] = ix[1]: a = b = y[0], so d/dy0 is the sum of the two columns of the hand result."""
    p, ix = np.array([1.3, 1.0, 1.0]), np.array([0, 0, 2, 3, 5])
    y = np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0])
    J = np.zeros((6, 6))
    _compiled(p, ix, y, J, 4)
    d2, d3 = by_hand(p, 0.6, 0.6)
    assert J[2, 0] == pytest.approx(d2.sum(), rel=1e-13)
    assert J[3, 0] == pytest.approx(d3.sum(), abs=1e-15)


def test_tanh_derivative_keeps_its_digits_far_out():
    """At x = 30, 1 - tanh^2 is exactly 0 in floating point; the derivative is 4 e / (1 + e)^2 with
    e = exp(-60), 3.5e-26, to full relative precision."""
    p, ix = np.array([1.0, -1.0, 0.0]), np.array([0, 1, 2, 3, 5])
    y = np.array([30.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    J = np.zeros((6, 6))
    _compiled(p, ix, y, J, 4)
    e = np.exp(-60.0)
    assert 1.0 - np.tanh(30.0) ** 2 == 0.0
    assert J[2, 0] == pytest.approx(4.0 * e / (1.0 + e) ** 2, rel=1e-12)


def k_chained(p, ix, y, f, rec):
    a = b = y[0]
    add_at(f, 0, a * b)


def k_loop(p, ix, y, f, rec):
    for i in range(2):
        add_at(f, i, y[i])


def k_power_of_state(p, ix, y, f, rec):
    add_at(f, 0, y[0] ** y[1])


@pytest.mark.parametrize("kernel, what", [(k_chained, "chained assignment"), (k_loop, "the statement for"),
                                          (k_power_of_state, "an exponent depending on y")])
def test_what_it_cannot_differentiate_is_refused_by_name(kernel, what):
    with pytest.raises(DifferentiationError, match=what):
        jacobian_source(kernel, globals())
