"""FRF bounds of uncertain lumped systems: explicit 2-DOF formulas and general N-DOF solves.

Every uncertain element value is v_e (1 + u eps_e), eps_e in [-1, 1] (Eq. 2.16-2.18, 2.27-2.29), so the
parameter radius is r_e = u v_e. Two families of enclosures are provided:

* explicit formulas for 2 DOFs, alpha = adj(Z)/det(Z) evaluated in complex interval arithmetic
  (Eq. 2.13-2.15) or complex affine arithmetic (Eq. 2.24-2.26);
* a general N-DOF solve of Z(w) x = e_k with Z = Z0 + sum_e eps_e r_e z_e(w) w_e w_e^T, in either
  arithmetic, preconditioned by the nominal inverse R = Z0^-1 (Krawczyk-type residual iteration):
  x = x0 + d, d = -R dZ x0 - R dZ d. The interval version wraps the whole interval matrix [Z]
  entry by entry; the affine version keeps each parameter's rank-one contribution as a shared noise
  symbol, d = sum_e eps_e x_e + (remainder in the error terms). Both close the fixed point
  |d| <= z + G |d| by the non-negative solve (I - G)^-1 z, valid when the spectral radius of G is < 1
  (checked: y > 0 and G y < y); frequencies where it fails get infinite bounds and valid = False.
The cost is O(F N^3) instead of the explicit formulas' combinatorial growth, so N = 10, 50 are routine.
"""
from __future__ import annotations

import numpy as np

from ..mechanics.lumped import LumpedModel
from .affine import CAffine
from .interval import CInterval

_BLOCK = 256  # frequencies per block in the N-DOF solves (bounds the memory of (F, N, N) arrays)


def parameter_radii(model: LumpedModel, level_percent: float, uncertain: np.ndarray | None = None) -> np.ndarray:
    """r_e = u v_e for uncertain elements, 0 otherwise."""
    mask = np.ones(len(model.values), bool) if uncertain is None else np.asarray(uncertain, bool)
    return level_percent / 100.0 * model.values * mask


# ------------------------------------------------------------------ explicit 2-DOF formulas
def _entries_2dof(model: LumpedModel, omega: np.ndarray, params):
    """z_ab(w) = sum_e W_ae W_be z_e(w) p_e for (a, b) in (0,0), (0,1), (1,1), in the arithmetic of
    ``params`` (a list of per-element uncertain numbers), as in the brackets of Eq. (2.13)."""
    coef = model.element_coefficients(omega)   # (F, ne)
    W = model.W
    out = {}
    for a, b in ((0, 0), (0, 1), (1, 1)):
        acc = None
        for e, p in enumerate(params):
            s = W[a, e] * W[b, e]
            if s == 0:
                continue
            term = p * (s * coef[:, e])
            acc = term if acc is None else acc + term
        out[a, b] = acc if acc is not None else 0.0 * params[0] * coef[:, 0]
    return out


def _explicit(z, j, k, sqr):
    D = z[0, 0] * z[1, 1] - sqr(z[0, 1])
    num = z[1, 1] if (j, k) == (0, 0) else z[0, 0] if (j, k) == (1, 1) else -z[0, 1]
    return num / D


def explicit_interval(model: LumpedModel, omega, j: int, k: int, radii: np.ndarray) -> CInterval:
    """Receptance alpha_jk of a 2-DOF system by Eq. (2.13)-(2.15) in complex interval arithmetic."""
    params = [CInterval.real(v - r, v + r) for v, r in zip(model.values, radii)]
    z = _entries_2dof(model, np.asarray(omega, float), params)
    return _explicit(z, j, k, lambda x: x.sqr())


def explicit_affine(model: LumpedModel, omega, j: int, k: int, radii: np.ndarray) -> CAffine:
    """Receptance alpha_jk of a 2-DOF system by Eq. (2.24)-(2.26) in complex affine arithmetic."""
    ne = len(model.values)
    params = [CAffine(v, np.eye(ne)[:, e] * r) for e, (v, r) in enumerate(zip(model.values, radii))]
    z = _entries_2dof(model, np.asarray(omega, float), params)
    return _explicit(z, j, k, lambda x: x * x)


# ------------------------------------------------------------------ general N-DOF solves
def _fixed_point(G: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least y >= 0 with y = z + G y, for G >= 0, batched (B, n, n), z (B, n). Returns (y, valid).

    Validity (spectral radius of G < 1) is certified by Collatz-Wielandt: a vector p > 0 with G p < p,
    here p = (I - G)^-1 (z + tau) for a strictly positive right-hand side."""
    n = G.shape[-1]
    IG = np.eye(n) - G
    tau = 1e-6 * np.maximum(z.max(axis=-1, keepdims=True), 1e-300)
    rhs = np.stack([z, z + tau], axis=-1)                         # (B, n, 2)
    try:
        sol = np.linalg.solve(IG, rhs)
    except np.linalg.LinAlgError:
        sol = np.full_like(rhs, np.nan)
    y, p = sol[..., 0], sol[..., 1]
    Gp = np.einsum("bij,bj->bi", G, p)
    valid = np.all(p > 0, axis=-1) & np.all(Gp < p, axis=-1) & np.all(y >= 0, axis=-1)
    y = np.where(valid[:, None], y * (1 + 1e-12), np.inf)       # 1e-12: slack for rounding in the solve
    return y, valid


def interval_solve(model: LumpedModel, omega, j: int, k: int, radii: np.ndarray) -> tuple[CInterval, np.ndarray]:
    """Receptance alpha_jk bounds for any N by a Krawczyk-type solve of [Z] x = e_k in complex
    interval arithmetic (interval matrix [Z] = Z0 + [-1,1] (Rr + i Ri) entry by entry)."""
    w = np.asarray(omega, float)
    absW = np.abs(model.W)
    lo_re, hi_re, lo_im, hi_im, ok = [], [], [], [], []
    for sl in _blocks(len(w)):
        wb = w[sl]
        Z0 = model.dynamic_stiffness(wb)
        s = radii[None, :] * model.element_coefficients(wb)          # (B, ne)
        RZr = np.einsum("ie,be,je->bij", absW, np.abs(s.real), absW)  # radius of Re [Z]
        RZi = np.einsum("ie,be,je->bij", absW, np.abs(s.imag), absW)  # radius of Im [Z]
        R = np.linalg.inv(Z0)
        x0 = R[:, :, k]
        aRr, aRi = np.abs(R.real), np.abs(R.imag)
        ax0r, ax0i = np.abs(x0.real), np.abs(x0.imag)
        # b = -[dZ] x0 (centred), z = R b (point x interval), C = -R [dZ]
        br = np.einsum("bij,bj->bi", RZr, ax0r) + np.einsum("bij,bj->bi", RZi, ax0i)
        bi = np.einsum("bij,bj->bi", RZr, ax0i) + np.einsum("bij,bj->bi", RZi, ax0r)
        zr = np.einsum("bij,bj->bi", aRr, br) + np.einsum("bij,bj->bi", aRi, bi)
        zi = np.einsum("bij,bj->bi", aRr, bi) + np.einsum("bij,bj->bi", aRi, br)
        Cr = aRr @ RZr + aRi @ RZi
        Ci = aRr @ RZi + aRi @ RZr
        G = np.block([[Cr, Ci], [Ci, Cr]])
        y, valid = _fixed_point(G, np.concatenate([zr, zi], axis=-1))
        n = model.n
        dr, di = y[:, j], y[:, n + j]
        # floating-point slack of the point computations (residual of the nominal solve)
        slack = 1e-13 * np.abs(x0[:, j])
        c = x0[:, j]
        lo_re.append(c.real - dr - slack), hi_re.append(c.real + dr + slack)
        lo_im.append(c.imag - di - slack), hi_im.append(c.imag + di + slack)
        ok.append(valid)
    cat = np.concatenate
    return CInterval(cat(lo_re), cat(hi_re), cat(lo_im), cat(hi_im)), cat(ok)


def affine_solve(model: LumpedModel, omega, j: int, k: int, radii: np.ndarray) -> tuple[CAffine, np.ndarray]:
    """Receptance alpha_jk for any N by solving Z(eps) x = e_k in complex affine arithmetic.

    The first-order part is exact: x_e = -R (r_e z_e w_e w_e^T) x0 for every parameter symbol eps_e;
    the remainder -R dZ d is bounded with its real and imaginary parts apart, by G y with
    G = [[Gr, Gi], [Gi, Gr]], Gr = |Re(R W diag(r_e z_e))| |W|^T, Gi likewise, y >= (|Re d|, |Im d|),
    and put in the real and imaginary error terms. G is entry-wise <= the interval solve's matrix, so
    these bounds are never wider than :func:`interval_solve`'s."""
    w = np.asarray(omega, float)
    absW = np.abs(model.W)
    cs, coefs, err_re, err_im, ok = [], [], [], [], []
    for sl in _blocks(len(w)):
        wb = w[sl]
        Z0 = model.dynamic_stiffness(wb)
        s = radii[None, :] * model.element_coefficients(wb)          # (B, ne)
        R = np.linalg.inv(Z0)
        x0 = R[:, :, k]
        RW = R @ model.W                                             # (B, N, ne)
        t = x0 @ model.W                                             # (B, ne): w_e^T x0
        P = RW * s[:, None, :]                                       # R w_e r_e z_e(w)
        xe = -P * t[:, None, :]                                      # (B, N, ne)
        # remainder -sum_e eps_e P_e (w_e^T d), real and imaginary parts bounded separately
        Gr = np.abs(P.real) @ absW.T
        Gi = np.abs(P.imag) @ absW.T
        G = np.block([[Gr, Gi], [Gi, Gr]])
        y, valid = _fixed_point(G, np.concatenate([np.abs(xe.real).sum(-1), np.abs(xe.imag).sum(-1)], -1))
        rem = np.einsum("bij,bj->bi", G, y)
        n = model.n
        slack = 1e-13 * np.abs(x0[:, j])
        cs.append(x0[:, j]), coefs.append(xe[:, j, :].T), ok.append(valid)
        err_re.append(rem[:, j] + slack), err_im.append(rem[:, n + j] + slack)
    cat = np.concatenate
    return CAffine(cat(cs), cat(coefs, axis=1), cat(err_re), cat(err_im)), cat(ok)


def _blocks(n: int):
    for start in range(0, n, _BLOCK):
        yield slice(start, min(start + _BLOCK, n))


# ------------------------------------------------------------------ rectangle post-processing
def convert_box(box: CInterval, omega, kind: str) -> CInterval:
    """Receptance box -> mobility (x i w: a quarter turn) or inertance (x -w^2), exactly."""
    w = np.asarray(omega, float)
    if kind == "receptance":
        return box
    if kind == "mobility":
        return CInterval(-w * box.im_hi, -w * box.im_lo, w * box.re_lo, w * box.re_hi)
    if kind == "inertance":
        w2 = w * w
        return CInterval(-w2 * box.re_hi, -w2 * box.re_lo, -w2 * box.im_hi, -w2 * box.im_lo)
    raise ValueError(f"unknown FRF kind '{kind}'")


def modulus_bounds_eq231(re_lo, re_hi, im_lo, im_hi):
    """Eq. (2.31)-(2.32): min/max |alpha| from the real and imaginary bounds (the lower one may
    exclude the nominal when a bound straddles zero, as the thesis notes)."""
    are = np.abs(re_lo), np.abs(re_hi)
    aim = np.abs(im_lo), np.abs(im_hi)
    lo = np.hypot(np.minimum(*are), np.minimum(*aim))
    hi = np.hypot(np.maximum(*are), np.maximum(*aim))
    return lo, hi


def modulus_lower_enclosing(re_lo, re_hi, im_lo, im_hi):
    """Lower modulus bound of the MATLAB snippet of §2.2.4: a part whose bounds straddle zero
    contributes 0 (|Re_max - Re_min| > ||Re_max| - |Re_min|| iff the bounds have opposite signs)."""
    with np.errstate(invalid="ignore"):
        return _modulus_lower_enclosing(re_lo, re_hi, im_lo, im_hi)


def _modulus_lower_enclosing(re_lo, re_hi, im_lo, im_hi):
    straddle_re = np.abs(re_hi - re_lo) > np.abs(np.abs(re_hi) - np.abs(re_lo))
    straddle_im = np.abs(im_hi - im_lo) > np.abs(np.abs(im_hi) - np.abs(im_lo))
    mre = np.where(straddle_re, 0.0, np.minimum(np.abs(re_lo), np.abs(re_hi)))
    mim = np.where(straddle_im, 0.0, np.minimum(np.abs(im_lo), np.abs(im_hi)))
    return np.hypot(mre, mim)


def phase_bounds(re_lo, re_hi, im_lo, im_hi, nominal, nominal_phase):
    """Phase range of a rectangle, unwrapped around the nominal phase (rad). The extreme arguments of
    a rectangle that excludes the origin are at its corners; one containing it spans [-pi, pi]."""
    with np.errstate(invalid="ignore"):
        corners = np.stack([re_lo + 1j * im_lo, re_lo + 1j * im_hi, re_hi + 1j * im_lo, re_hi + 1j * im_hi])
        rel = np.angle(corners * np.conj(nominal))
    lo = nominal_phase + rel.min(axis=0)
    hi = nominal_phase + rel.max(axis=0)
    inside = (re_lo <= 0) & (re_hi >= 0) & (im_lo <= 0) & (im_hi >= 0)
    finite = np.isfinite(re_lo) & np.isfinite(re_hi) & np.isfinite(im_lo) & np.isfinite(im_hi)
    lo = np.where(inside | ~finite, nominal_phase - np.pi, lo)
    hi = np.where(inside | ~finite, nominal_phase + np.pi, hi)
    return lo, hi
