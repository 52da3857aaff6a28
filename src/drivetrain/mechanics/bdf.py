"""Compiled variable-order BDF integrator with event location and dense sampling, for driveline networks.

The algorithm is SciPy's ``solve_ivp(method="BDF")`` (scipy/integrate/_ivp/bdf.py, BSD-3: quasi-
constant step size, orders 1-5 with the NDF modification of Shampine and Reichelt, "The MATLAB ODE
suite", SIAM J. Sci. Comput. 18, 1997; modified Newton with the Jacobian and its LU kept across
steps) with SciPy's event handling (terminal events located by Brent's method on the dense output),
ported to numba so that a whole manoeuvre runs without returning to Python at every step. Written by
hand because no maintained library integrates a numba-compiled system with events inside compiled
code (SciPy's integrators call Python at every step; the drivetrain network then spends most of its
time in that overhead). The SciPy solver stays the reference: the tests integrate the same NumPy
network with ``solve_ivp`` and compare.

Two changes: the error scale takes a relative tolerance per state (``rtols``: angles, which grow
without bound, are controlled absolutely so that relative angles stay accurate; the Newton tolerance
follows the scalar ``rtol`` as in SciPy), and the linear algebra: driveline states come as positions q, velocities
v = dq/dt, first-order states s and quadratures a (energy accumulators, which feed nothing back), so
the Newton matrix I - c J is reduced exactly to the (n_q + n_s) system of v and s:

    dq = r_q + c dv
    (I - c A_v - c^2 A_q) dv - c A_s ds = r_v + c A_q r_q
    (-c S_v - c^2 S_q) dv + (I - c S_s) ds = r_s + c S_q r_q
    da = r_a

with A = dv'/d(q, v, s), S = ds'/d(q, v, s). The system supplies ``EVAL(t, y, model, z, f)``
(right-hand side into f), ``JAC(t, y, model, z, J)`` (its Jacobian into J) and ``GUARDS(t, y, model, z, g)`` (event
functions); :func:`make_integrator` binds them (:func:`drivetrain.jit.specialise`).

State vectors: ``sf = [t, h_abs, newton_tol, c_lu]`` and ``si = [order, n_equal_steps, lu_valid,
nfev, njev, nlu, nsteps, k_out, n_q, n_s, n_fail]``.
"""
from __future__ import annotations

import numpy as np

from ..jit import njit, specialise

MAX_ORDER = 5
NEWTON_MAXITER = 4
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
EPS = np.finfo(float).eps

# indices into sf / si
T_, H_, NTOL_, CLU_ = 0, 1, 2, 3
ORDER_, NEQ_, LUOK_, NFEV_, NJEV_, NLU_, NSTEP_, KOUT_, NQ_, NS_, NFAIL_ = range(11)
N_SF, N_SI = 4, 11

# status codes of advance()
DONE, EVENT, PAUSE, TOO_SMALL, BUDGET = 0, 1, 2, -1, -2

KAPPA = np.array([0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0])
GAMMA = np.concatenate(([0.0], np.cumsum(1.0 / np.arange(1, MAX_ORDER + 1))))
ALPHA = (1.0 - KAPPA) * GAMMA
ERROR_CONST = KAPPA * GAMMA + 1.0 / np.arange(1, MAX_ORDER + 2)


@njit
def rms_scaled(x, scale):
    s = 0.0
    for i in range(x.size):
        v = x[i] / scale[i]
        s += v * v
    return np.sqrt(s / x.size)


@njit
def lu_factor(A, piv):
    """In-place LU with partial pivoting (rows swapped whole, LAPACK getrf convention); False if singular."""
    n = A.shape[0]
    for k in range(n):
        p = k
        amax = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > amax:
                amax = abs(A[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        if A[k, k] == 0.0:
            return False
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            A[i, k] *= inv
            lik = A[i, k]
            if lik != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= lik * A[k, j]
    return True


@njit
def lu_solve(A, piv, b):
    """Solve with the factors of :func:`lu_factor`, in place in b."""
    n = A.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= A[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]


@njit
def compute_R(order, factor):
    """Matrix for changing the differences array (SciPy bdf.compute_R)."""
    M = np.zeros((order + 1, order + 1))
    for i in range(1, order + 1):
        for j in range(1, order + 1):
            M[i, j] = (i - 1 - factor * j) / i
    for j in range(order + 1):
        M[0, j] = 1.0
    for i in range(1, order + 1):          # cumulative product down the columns
        for j in range(order + 1):
            M[i, j] *= M[i - 1, j]
    return M


@njit
def change_D(D, order, factor):
    """Rescale the differences array in place for a step-size change by ``factor``."""
    RU = compute_R(order, factor) @ compute_R(order, 1.0)
    n = D.shape[1]
    tmp = np.zeros((order + 1, n))
    for i in range(order + 1):
        for k in range(order + 1):
            c = RU[k, i]
            if c != 0.0:
                for j in range(n):
                    tmp[i, j] += c * D[k, j]
    D[:order + 1] = tmp


@njit
def build_reduced(J, c, nq, ns, R):
    """R = the reduced Newton matrix of the module docstring for the current c."""
    c2 = c * c
    for i in range(nq):
        for j in range(nq):
            R[i, j] = -c * J[nq + i, nq + j] - c2 * J[nq + i, j]
        R[i, i] += 1.0
        for j in range(ns):
            R[i, nq + j] = -c * J[nq + i, 2 * nq + j]
    for i in range(ns):
        for j in range(nq):
            R[nq + i, j] = -c * J[2 * nq + i, nq + j] - c2 * J[2 * nq + i, j]
        for j in range(ns):
            R[nq + i, nq + j] = -c * J[2 * nq + i, 2 * nq + j]
        R[nq + i, nq + i] += 1.0


@njit
def reduced_solve(J, R, piv, c, nq, ns, r, out, b):
    """out = (I - c J)^-1 r through the reduced system (R factored)."""
    for i in range(nq):
        s = r[nq + i]
        for j in range(nq):
            s += c * J[nq + i, j] * r[j]
        b[i] = s
    for i in range(ns):
        s = r[2 * nq + i]
        for j in range(nq):
            s += c * J[2 * nq + i, j] * r[j]
        b[nq + i] = s
    lu_solve(R, piv, b)
    for i in range(nq):
        out[nq + i] = b[i]
        out[i] = r[i] + c * b[i]
    for i in range(ns):
        out[2 * nq + i] = b[nq + i]
    for i in range(2 * nq + ns, r.size):
        out[i] = r[i]


@njit
def dense_eval(t, t_cur, h, order, D, out):
    """SciPy BdfDenseOutput: the interpolating polynomial of the last step at t."""
    n = D.shape[1]
    for j in range(n):
        out[j] = D[0, j]
    p = 1.0
    for k in range(order):
        p *= (t - (t_cur - h * k)) / (h * (1 + k))
        for j in range(n):
            out[j] += D[k + 1, j] * p


# --------------------------------------------------------------------------- templates
def _start_template(t, y, D, J, R, piv, sf, si, model, z, rtol, rtols, atol, max_step, t_bound, f, g_old):
    """(Re)start at (t, y): order 1, SciPy's initial step (Hairer-Norsett-Wanner II.4), the Jacobian.
    ``rtol`` sets the Newton tolerance, ``rtols`` (per state) and ``atol`` the error scale."""
    n = y.size
    EVAL(t, y, model, z, f)  # noqa: F821
    JAC(t, y, model, z, J)  # noqa: F821
    si[NFEV_] += 1
    si[NJEV_] += 1
    scale = atol + np.abs(y) * rtols
    d0 = rms_scaled(y, scale)
    d1 = rms_scaled(f, scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, abs(t_bound - t))
    y1 = y + h0 * f
    f1 = np.empty(n)
    EVAL(t + h0, y1, model, z, f1)  # noqa: F821
    si[NFEV_] += 1
    d2 = rms_scaled(f1 - f, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** 0.5
    sf[T_] = t
    sf[H_] = min(100 * h0, h1, abs(t_bound - t), max_step)
    sf[NTOL_] = max(10 * EPS / rtol, min(0.03, rtol ** 0.5))
    D[:] = 0.0
    D[0] = y
    D[1] = f * sf[H_]
    si[ORDER_] = 1
    si[NEQ_] = 0
    si[LUOK_] = 0
    GUARDS(t, y, model, z, g_old)  # noqa: F821


def _advance_template(t_bound, y, D, J, R, piv, sf, si, model, z, rtol, rtols, atol, max_step, max_steps,
                      ts_out, Y_out, g_old, dirs, ev):
    """Step until t_bound, a terminal event (ev = [index, t]), or ``max_steps`` steps (pause).
    Samples ts_out[k_out:] <= t are filled from the dense output of every accepted step into the
    columns of Y_out (n, n_samples)."""
    n = y.size
    nq = si[NQ_]
    ns = si[NS_]
    f = np.empty(n)
    dy = np.empty(n)
    b = np.empty(nq + ns)
    d = np.empty(n)
    y_new = np.empty(n)
    y_pred = np.empty(n)
    psi = np.empty(n)
    scale = np.empty(n)
    res = np.empty(n)
    g_new = np.empty(g_old.size)
    gtmp = np.empty(g_old.size)
    ytmp = np.empty(n)
    Yb = np.empty((64, n))
    steps = 0
    n_out = ts_out.size
    while True:
        t = sf[T_]
        if t >= t_bound:
            return DONE
        if steps >= max_steps:
            return PAUSE
        order = si[ORDER_]
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        h_abs = sf[H_]
        if h_abs > max_step:
            change_D(D, order, max_step / h_abs)
            h_abs = max_step
            si[NEQ_] = 0
        elif h_abs < min_step:
            change_D(D, order, min_step / h_abs)
            h_abs = min_step
            si[NEQ_] = 0
        current_jac = False
        accepted = False
        n_iter = 0
        safety = 0.0
        error_norm = 0.0
        t_new = t
        while not accepted:
            if not h_abs >= min_step:        # also a NaN step (never loop on one)
                sf[H_] = h_abs
                return TOO_SMALL
            t_new = t + h_abs
            if t_new - t_bound > 0:
                t_new = t_bound
                change_D(D, order, abs(t_new - t) / h_abs)
                si[NEQ_] = 0
                si[LUOK_] = 0
            h = t_new - t
            h_abs = abs(h)
            for j in range(n):
                s = 0.0
                for k in range(order + 1):
                    s += D[k, j]
                y_pred[j] = s
                scale[j] = atol[j] + rtols[j] * abs(s)
                p = 0.0
                for k in range(1, order + 1):
                    p += D[k, j] * GAMMA[k]
                psi[j] = p / ALPHA[order]
            c = h / ALPHA[order]
            converged = False
            while not converged:
                if si[LUOK_] == 0:           # SciPy keeps an LU across a rejected step (its c then lags)
                    build_reduced(J, c, nq, ns, R)
                    lu_factor(R, piv)
                    si[NLU_] += 1
                    si[LUOK_] = 1
                    sf[CLU_] = c
                # Newton iterations (SciPy solve_bdf_system)
                for j in range(n):
                    y_new[j] = y_pred[j]
                    d[j] = 0.0
                dy_norm_old = -1.0
                converged = False
                n_iter = 0
                for k in range(NEWTON_MAXITER):
                    n_iter = k + 1
                    EVAL(t_new, y_new, model, z, f)  # noqa: F821
                    si[NFEV_] += 1
                    finite = True
                    for j in range(n):
                        if not np.isfinite(f[j]):
                            finite = False
                            break
                    if not finite:
                        break
                    for j in range(n):
                        res[j] = c * f[j] - psi[j] - d[j]
                    reduced_solve(J, R, piv, sf[CLU_], nq, ns, res, dy, b)
                    dy_norm = rms_scaled(dy, scale)
                    rate = -1.0
                    if dy_norm_old >= 0.0:
                        rate = dy_norm / dy_norm_old
                    if rate >= 0.0 and (rate >= 1.0 or rate ** (NEWTON_MAXITER - k) / (1 - rate) * dy_norm > sf[NTOL_]):
                        break
                    for j in range(n):
                        y_new[j] += dy[j]
                        d[j] += dy[j]
                    if dy_norm == 0.0 or (rate >= 0.0 and rate / (1 - rate) * dy_norm < sf[NTOL_]):
                        converged = True
                        break
                    dy_norm_old = dy_norm
                if not converged:
                    if current_jac:
                        break
                    JAC(t_new, y_pred, model, z, J)  # noqa: F821
                    si[NJEV_] += 1
                    si[LUOK_] = 0
                    current_jac = True
            if not converged:
                h_abs *= 0.5
                change_D(D, order, 0.5)
                si[NEQ_] = 0
                si[LUOK_] = 0
                si[NFAIL_] += 1
                continue
            safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
            for j in range(n):
                scale[j] = atol[j] + rtols[j] * abs(y_new[j])
                res[j] = ERROR_CONST[order] * d[j]
            error_norm = rms_scaled(res, scale)
            if not error_norm <= 1:          # also a NaN error (a law that is not finite): reject
                factor = MIN_FACTOR
                if error_norm < np.inf:
                    factor = max(MIN_FACTOR, safety * error_norm ** (-1.0 / (order + 1)))
                h_abs *= factor
                change_D(D, order, factor)
                si[NEQ_] = 0
                si[NFAIL_] += 1
            else:
                accepted = True
        steps += 1
        si[NSTEP_] += 1
        si[NEQ_] += 1
        t_old = t
        sf[T_] = t_new
        sf[H_] = h_abs
        for j in range(n):
            y[j] = y_new[j]
            D[order + 2, j] = d[j] - D[order + 1, j]
            D[order + 1, j] = d[j]
        for i in range(order, -1, -1):
            for j in range(n):
                D[i, j] += D[i + 1, j]
        if si[NEQ_] >= order + 1:
            error_m_norm = np.inf
            if order > 1:
                for j in range(n):
                    res[j] = ERROR_CONST[order - 1] * D[order, j]
                error_m_norm = rms_scaled(res, scale)
            error_p_norm = np.inf
            if order < MAX_ORDER:
                for j in range(n):
                    res[j] = ERROR_CONST[order + 1] * D[order + 2, j]
                error_p_norm = rms_scaled(res, scale)
            fm = error_m_norm ** (-1.0 / order) if error_m_norm > 0 else np.inf
            f0 = error_norm ** (-1.0 / (order + 1)) if error_norm > 0 else np.inf
            fp = error_p_norm ** (-1.0 / (order + 2)) if error_p_norm > 0 else np.inf
            delta = -1
            best = fm
            if f0 > best:
                delta, best = 0, f0
            if fp > best:
                delta, best = 1, fp
            order += delta
            si[ORDER_] = order
            factor = min(MAX_FACTOR, safety * best)
            sf[H_] *= factor
            change_D(D, order, factor)
            si[NEQ_] = 0
            si[LUOK_] = 0
        # events: sign changes of the guards over the step, roots by Brent on the dense output
        t_cur, h_cur, ord_cur = sf[T_], sf[H_], si[ORDER_]
        GUARDS(t_cur, y, model, z, g_new)  # noqa: F821
        t_ev = np.inf
        k_ev = -1
        for k in range(g_new.size):
            up = g_old[k] <= 0 and g_new[k] >= 0
            down = g_old[k] >= 0 and g_new[k] <= 0
            if (dirs[k] > 0 and up) or (dirs[k] < 0 and down) or (dirs[k] == 0 and (up or down)):
                # Brent's method (scipy.optimize.brentq, xtol = rtol = 4 EPS) on g_k(t, y(t))
                a_, b_ = t_old, t_cur
                fa, fb = g_old[k], g_new[k]
                c_, fc = a_, fa
                e_ = b_ - a_
                d_ = e_
                for _ in range(200):
                    if fb * fc > 0:
                        c_, fc = a_, fa
                        e_ = b_ - a_
                        d_ = e_
                    if abs(fc) < abs(fb):
                        a_, fa = b_, fb
                        b_, fb = c_, fc
                        c_, fc = a_, fa
                    tol1 = 2 * EPS * abs(b_) + 0.5 * 4 * EPS
                    xm = 0.5 * (c_ - b_)
                    if abs(xm) <= tol1 or fb == 0:
                        break
                    if abs(e_) >= tol1 and abs(fa) > abs(fb):
                        s_ = fb / fa
                        if a_ == c_:
                            p_ = 2 * xm * s_
                            q_ = 1 - s_
                        else:
                            q_ = fa / fc
                            r_ = fb / fc
                            p_ = s_ * (2 * xm * q_ * (q_ - r_) - (b_ - a_) * (r_ - 1))
                            q_ = (q_ - 1) * (r_ - 1) * (s_ - 1)
                        if p_ > 0:
                            q_ = -q_
                        p_ = abs(p_)
                        if 2 * p_ < min(3 * xm * q_ - abs(tol1 * q_), abs(e_ * q_)):
                            e_ = d_
                            d_ = p_ / q_
                        else:
                            d_ = xm
                            e_ = d_
                    else:
                        d_ = xm
                        e_ = d_
                    a_, fa = b_, fb
                    if abs(d_) > tol1:
                        b_ += d_
                    else:
                        b_ += tol1 if xm > 0 else -tol1
                    dense_eval(b_, t_cur, h_cur, ord_cur, D, ytmp)
                    GUARDS(b_, ytmp, model, z, gtmp)  # noqa: F821
                    fb = gtmp[k]
                if b_ < t_ev:
                    t_ev = b_
                    k_ev = k
        t_fill = t_cur if k_ev < 0 else t_ev
        kk = si[KOUT_]
        while kk < n_out and ts_out[kk] <= t_fill:
            # the samples of this step, through a small row buffer: each state's row is then written
            # in runs of consecutive samples (Y_out is (n, n_samples))
            m = 0
            while kk + m < n_out and ts_out[kk + m] <= t_fill and m < Yb.shape[0]:
                dense_eval(ts_out[kk + m], t_cur, h_cur, ord_cur, D, Yb[m])
                m += 1
            for j in range(n):
                for i in range(m):
                    Y_out[j, kk + i] = Yb[i, j]
            kk += m
        si[KOUT_] = kk
        if k_ev >= 0:
            dense_eval(t_ev, t_cur, h_cur, ord_cur, D, ytmp)
            for j in range(n):
                y[j] = ytmp[j]
            sf[T_] = t_ev
            ev[0] = k_ev
            ev[1] = t_ev
            return EVENT
        for k in range(g_new.size):
            g_old[k] = g_new[k]


def make_integrator(name: str, module: str, eval_fn, jac_fn, guards_fn):
    """Compiled (start, advance) of the BDF integrator bound to one system's EVAL, JAC and GUARDS."""
    start = specialise(_start_template, f"bdf_start_{name}", module, EVAL=eval_fn, JAC=jac_fn, GUARDS=guards_fn)
    advance = specialise(_advance_template, f"bdf_advance_{name}", module, EVAL=eval_fn, JAC=jac_fn, GUARDS=guards_fn)
    return start, advance


def new_state(n: int, nq: int, ns: int, n_guards: int):
    """Work arrays of one integration: D, J, R, piv, sf, si, g_old."""
    si = np.zeros(N_SI, np.int64)
    si[NQ_], si[NS_] = nq, ns
    return (np.zeros((MAX_ORDER + 3, n)), np.zeros((n, n)), np.zeros((nq + ns, nq + ns)),
            np.zeros(nq + ns, np.int64), np.zeros(N_SF), si, np.zeros(n_guards))
