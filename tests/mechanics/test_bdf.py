"""The compiled BDF integrator (drivetrain.mechanics.bdf): the same method as SciPy's BDF step for
step, events located on the dense output, the dense samples, the reduced Newton solve."""
import math

import numpy as np
import pytest
from scipy.integrate import BDF

from drivetrain.jit import jitable, njit
from drivetrain.mechanics import bdf

# test system: two masses on springs with a damper (q, v), a first-order lag s' = (v1 - s)/tau and a
# quadrature a' = c v1^2 (the structure of a driveline network: positions, velocities, states, energies)
K1, K2, C1, M1, M2, TAU = 400.0, 900.0, 0.8, 1.0, 2.0, 0.05


@jitable
def _eval(t, y, model, z, f):
    x1, x2, v1, v2, s = y[0], y[1], y[2], y[3], y[4]
    F1 = -K1 * x1 - K2 * (x1 - x2) - C1 * v1 + math.sin(3.0 * t)
    F2 = -K2 * (x2 - x1) + 0.5 * s
    f[0], f[1], f[2], f[3] = v1, v2, F1 / M1, F2 / M2
    f[4] = (v1 - s) / TAU
    f[5] = C1 * v1 * v1


@jitable
def _jac(t, y, model, z, J):
    J[:] = 0.0
    J[0, 2], J[1, 3] = 1.0, 1.0
    J[2, 0], J[2, 1], J[2, 2] = -(K1 + K2) / M1, K2 / M1, -C1 / M1
    J[3, 0], J[3, 1], J[3, 4] = K2 / M2, -K2 / M2, 0.5 / M2
    J[4, 2], J[4, 4] = 1.0 / TAU, -1.0 / TAU


@jitable
def _guards(t, y, model, z, g):
    g[0] = y[0] - z[0]          # x1 crossing a level upwards


EVAL = njit(_eval)
JAC = njit(_jac)
GUARDS = njit(_guards)
start, advance = bdf.make_integrator("testsys", "drivetrain.mechanics.bdf", EVAL, JAC, GUARDS)
N, NQ, NS = 6, 2, 1
MODEL = (np.zeros(1),)


def fun(t, y):
    f = np.zeros(N)
    _eval(t, y, MODEL, None, f)
    return f


def jac(t, y):
    J = np.zeros((N, N))
    _jac(t, y, MODEL, None, J)
    return J


def state(y0, rtol, atol, t_bound, level=1e9):
    D, J, R, piv, sf, si, g_old = bdf.new_state(N, NQ, NS, 1)
    y = np.array(y0, float)
    z = np.array([level])
    start(0.0, y, D, J, R, piv, sf, si, MODEL, z, rtol, np.full(N, rtol), atol, np.inf, t_bound, np.zeros(N), g_old)
    return y, D, J, R, piv, sf, si, g_old, z


def test_same_method_as_scipy_bdf_step_for_step():
    """The port takes SciPy's steps: same times, orders and counters for the first 60 steps (to
    rounding: the step sizes agree within 1e-9 relative), and the same states."""
    y0 = np.array([0.01, -0.02, 0.0, 0.1, 0.0, 0.0])
    rtol, atol = 1e-6, np.full(N, 1e-9)
    ref = BDF(fun, 0.0, y0, 2.0, rtol=rtol, atol=atol, jac=jac)
    y, D, J, R, piv, sf, si, g_old, z = state(y0, rtol, atol, 2.0)
    ev = np.zeros(2)
    for k in range(60):
        ref.step()
        advance(2.0, y, D, J, R, piv, sf, si, MODEL, z, rtol, np.full(N, rtol), atol, np.inf, 1, np.zeros(0),
                np.zeros((N, 0)), g_old, np.ones(1, np.int64), ev)
        assert sf[bdf.T_] == pytest.approx(ref.t, rel=1e-9, abs=1e-15), k
        assert si[bdf.ORDER_] == ref.order, k
        np.testing.assert_allclose(y, ref.y, rtol=1e-7, atol=1e-12)
    assert si[bdf.NJEV_] == ref.njev and si[bdf.NLU_] == ref.nlu


def test_event_located_and_dense_samples_match_an_independent_solve():
    """The guard x1 = x* (upwards) fires where an independent tight solve (SciPy Radau, rtol 1e-12,
    its own event location) finds the crossing, the state is on the level there, and the samples
    from the dense output follow that solution up to the event and not beyond."""
    y0 = np.array([0.0, 0.0, 1.0, 1.0, 0.0, 0.0])
    level = 0.02
    rtol, atol = 1e-9, np.full(N, 1e-12)
    ts = np.linspace(0.0, 0.3, 301)
    Y = np.zeros((N, ts.size))
    y, D, J, R, piv, sf, si, g_old, z = state(y0, rtol, atol, 0.3, level)
    Y[:, 0] = y0
    si[bdf.KOUT_] = 1
    ev = np.zeros(2)
    status = advance(0.3, y, D, J, R, piv, sf, si, MODEL, z, rtol, np.full(N, rtol), atol, np.inf, 10 ** 6, ts, Y,
                     g_old, np.ones(1, np.int64), ev)
    assert status == bdf.EVENT and int(ev[0]) == 0
    from scipy.integrate import solve_ivp

    def g(t, yy):
        return yy[0] - level
    g.terminal, g.direction = True, 1
    ref = solve_ivp(fun, (0.0, 0.3), y0, method="Radau", jac=jac, rtol=1e-12, atol=1e-14, events=g,
                    dense_output=True)
    t_ev = float(ref.t_events[0][0])
    assert ev[1] == pytest.approx(t_ev, abs=1e-9)
    assert y[0] == pytest.approx(level, abs=1e-10)
    filled = si[bdf.KOUT_]
    assert ts[filled - 1] <= ev[1] < ts[filled]          # samples up to the event, none after
    np.testing.assert_allclose(Y[:4, :filled], ref.sol(ts[:filled])[:4], rtol=1e-6, atol=1e-9)


def test_reduced_newton_solve_equals_the_full_solve():
    """The (n_q + n_s) reduction of I - c J gives the solution of the full system."""
    rng = np.random.default_rng(3)
    Jm = np.zeros((N, N))
    _jac(0.1, rng.normal(size=N), MODEL, None, Jm)
    c = 0.003
    R = np.zeros((NQ + NS, NQ + NS))
    piv = np.zeros(NQ + NS, np.int64)
    bdf.build_reduced(Jm, c, NQ, NS, R)
    bdf.lu_factor(R, piv)
    r = rng.normal(size=N)
    out, b = np.zeros(N), np.zeros(NQ + NS)
    bdf.reduced_solve(Jm, R, piv, c, NQ, NS, r, out, b)
    np.testing.assert_allclose(out, np.linalg.solve(np.eye(N) - c * Jm, r), rtol=1e-12, atol=1e-14)
