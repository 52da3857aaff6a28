"""Deterministic FRFs of lumped MDOF systems (thesis Eq. 2.3-2.6), vectorised over frequency.

receptance alpha_jk = x_j / F_k, mobility Y_jk = i w alpha_jk, inertance A_jk = -w^2 alpha_jk
(units m/N, m/(N s), m/(N s^2) for translational systems).
"""
from __future__ import annotations

from typing import Literal

import numpy as np

from ..errors import InputError, SolverError
from ..mechanics.lumped import LumpedModel
from .poles import complex_modes

FrfKind = Literal["receptance", "mobility", "inertance"]
UNITS = {"receptance": "m/N", "mobility": "m/(N s)", "inertance": "m/(N s^2)"}


def check_grid(omega, field: str = "frequency.omega_rad_s") -> np.ndarray:
    """A frequency grid must be a non-empty, finite, strictly increasing array of w >= 0 rad/s."""
    w = np.asarray(omega, dtype=float)
    if w.ndim != 1 or w.size == 0:
        raise InputError(field, "frequency grid is empty")
    if not np.all(np.isfinite(w)):
        raise InputError(field, "frequency grid contains non-finite values")
    if np.any(np.diff(w) <= 0):
        raise InputError(field, "frequency grid must be strictly increasing")
    if w[0] < 0:
        raise InputError(field, f"frequencies must be >= 0 rad/s, got {w[0]}")
    return w


def convert(alpha: np.ndarray, omega: np.ndarray, kind: FrfKind) -> np.ndarray:
    """Receptance -> receptance | mobility (x i w) | inertance (x -w^2); omega on the last axis."""
    if kind == "receptance":
        return alpha
    if kind == "mobility":
        return alpha * (1j * omega)
    if kind == "inertance":
        return alpha * (-(omega ** 2))
    raise InputError("frf.kind", f"expected receptance, mobility or inertance, got '{kind}'")


def receptance_direct(model: LumpedModel, omega, j: int, k: int, values=None) -> np.ndarray:
    """alpha_jk(w) by solving Z(w) x = e_k at every frequency (Eq. 2.4), shape (..., F)."""
    w = check_grid(omega)
    Z = model.dynamic_stiffness(w, values)
    rhs = np.zeros(Z.shape[:-1] + (1,), dtype=complex)
    rhs[..., k, 0] = 1.0
    try:
        x = np.linalg.solve(Z, rhs)
    except np.linalg.LinAlgError:
        raise SolverError("frequency", "the dynamic stiffness is singular at a grid frequency "
                          "(undamped resonance on the grid)") from None
    return x[..., j, 0]


def receptance_2dof(model: LumpedModel, omega, j: int, k: int, values=None) -> np.ndarray:
    """Closed form of Eq. (2.5)-(2.6) for a 2-DOF system, batched over parameter samples.

    With Z = [[z11, z12], [z12, z22]]: alpha = adj(Z)/D, D = z11 z22 - z12^2."""
    if model.n != 2:
        raise InputError("model.dofs", "the explicit formulas of Eq. (2.5) need exactly 2 DOFs")
    w = check_grid(omega)
    v = model.values if values is None else np.asarray(values, float)
    return _cramer_2dof(model, v, w, j, k)


def _cramer_2dof(model: LumpedModel, v: np.ndarray, w: np.ndarray, j: int, k: int) -> np.ndarray:
    """Eq. (2.5) for parameter samples v (..., ne) on w (F,), shape (..., F).

    Each entry z_ab(w) = sum_e W_ae W_be v_e z_e(w) is one complex matrix product (S, ne) x (ne, F):
    BLAS does it several times faster than the equivalent broadcast arithmetic."""
    coef_T = model.element_coefficients(w).T                   # (ne, F)
    W = model.W

    def entry(a, b):
        return (v * (W[a] * W[b])).astype(complex) @ coef_T

    z11, z12, z22 = entry(0, 0), entry(0, 1), entry(1, 1)
    D = z11 * z22
    D -= z12 * z12
    num = {(0, 0): z22, (1, 1): z11}.get((j, k))
    num = -z12 if num is None else num
    return num / D


def modal_residues(model: LumpedModel, j: int, k: int, values=None) -> tuple[np.ndarray, np.ndarray]:
    """Poles S_r and residues psi_jr psi_kr / a_r of the 2n complex modes (Duncan form), batched."""
    M, C, K = model.matrices(values)
    S, psi, a = complex_modes(M, C, K)
    return S, psi[..., j, :] * psi[..., k, :] / a


def modal_sum(S: np.ndarray, R: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """sum_r R_r / (i w - S_r), shape (..., F). When every pole has its conjugate (real M, C, K and
    no over-damped mode) each pair is summed as one fraction,
    [2 Re(R) i w - 2 Re(R conj(S))] / (|S|^2 - w^2 - 2 i w Re(S)), halving the divisions."""
    w = np.asarray(omega, float)
    n2 = S.shape[-1]
    order = np.argsort(-np.imag(S), axis=-1, kind="stable")
    S = np.take_along_axis(S, order, -1)
    R = np.take_along_axis(R, order, -1)
    Su, Ru = S[..., : n2 // 2], R[..., : n2 // 2]
    if n2 % 2 == 0 and np.all(np.imag(Su) > 0):
        iw = 1j * w[:, None]
        num = 2 * Ru.real[..., None, :] * iw - 2 * (Ru * np.conj(Su)).real[..., None, :]
        den = (np.abs(Su) ** 2)[..., None, :] - (w ** 2)[:, None] - 2 * iw * Su.real[..., None, :]
        return (num / den).sum(-1)
    return (R[..., None, :] / (1j * w[:, None] - S[..., None, :])).sum(-1)


def receptance_modal(model: LumpedModel, omega, j: int, k: int, values=None) -> np.ndarray:
    """alpha_jk(w) by modal superposition of the 2n complex modes of the Duncan form.

    alpha_jk = sum_r psi_jr psi_kr / (a_r (i w - S_r)), exact for any viscous damping; batched over
    parameter samples (..., F)."""
    w = check_grid(omega)
    S, R = modal_residues(model, j, k, values)
    return modal_sum(S, R, w)


def receptance_modal_real(model: LumpedModel, omega, j: int, k: int) -> np.ndarray:
    """Eq. (2.3): superposition of real, mass-normalised modes for proportional viscous damping.

    alpha_jk = sum_r Phi_jr Phi_kr / (w_r^2 + 2 i zeta_r w_r w - w^2). Refuses non-proportional
    damping, for which real modes do not diagonalise C and Eq. (2.3) would be silently wrong."""
    w = check_grid(omega)
    if not model.is_proportionally_damped():
        raise InputError("model.elements", "Eq. (2.3) needs proportional damping (C M^-1 K = K M^-1 C); "
                         "use the complex-mode superposition")
    import scipy.linalg

    M, C, K = model.matrices()
    lam, Phi = scipy.linalg.eigh(K, M)            # Phi^T M Phi = I
    wr = np.sqrt(lam)
    zeta = np.einsum("ir,ij,jr->r", Phi, C, Phi) / (2 * wr)
    R = Phi[j] * Phi[k]
    return (R[None, :] / (wr ** 2 + 2j * zeta * wr * w[:, None] - w[:, None] ** 2)).sum(-1)


def sample_evaluator(model: LumpedModel, j: int, k: int, values: np.ndarray):
    """``f(omega) -> alpha_jk`` of shape (S, F) for parameter samples (S, ne), with the per-sample
    work (matrices, or the eigen-solve of the complex modes) done once: closed form (Eq. 2.5) for
    2 DOFs, complex-mode superposition otherwise (O(S F n) instead of S F dense solves)."""
    if model.n == 2:
        return lambda omega: _cramer_2dof(model, values, np.asarray(omega, float), j, k)
    S, R = modal_residues(model, j, k, values)
    return lambda omega: modal_sum(S, R, np.asarray(omega, float))


def receptance_samples(model: LumpedModel, omega, j: int, k: int, values: np.ndarray) -> np.ndarray:
    """alpha_jk for a batch of parameter samples (S, ne) -> (S, F)."""
    return sample_evaluator(model, j, k, values)(check_grid(omega))
