"""Poles by complex modal analysis in Duncan form (thesis §2.2.5, Eq. 2.37-2.54).

A y' + B y = f~ with y = [x, x'], A = [[C, M], [M, 0]], B = [[K, 0], [0, -M]] (Eq. 2.39-2.40).
The poles S_r solve det(B + S A) = 0 (Eq. 2.47), i.e. they are the eigenvalues of -A^-1 B.
"""
from __future__ import annotations

import numpy as np

from ..errors import SolverError


def duncan_matrices(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A and B of the Duncan form (Eq. 2.39-2.40), batched over leading axes."""
    Z = np.zeros_like(M)
    A = np.block([[C, M], [M, Z]]) if M.ndim == 2 else np.concatenate(
        [np.concatenate([C, M], -1), np.concatenate([M, Z], -1)], -2)
    B = np.block([[K, Z], [Z, -M]]) if M.ndim == 2 else np.concatenate(
        [np.concatenate([K, Z], -1), np.concatenate([Z, -M], -1)], -2)
    return A, B


def complex_modes(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poles S_r (..., 2n), eigenvectors psi_r (..., 2n, 2n) and modal constants a_r = psi_r^T A psi_r.

    Eigenvectors satisfy (B + S_r A) psi_r = 0 (Eq. 2.48); with them the receptance matrix is
    H(w) = sum_r psi_r,x psi_r,x^T / (a_r (i w - S_r)) (modal superposition with complex modes).
    """
    A, B = duncan_matrices(M, C, K)
    S, psi = np.linalg.eig(-np.linalg.solve(A, B))
    a = np.einsum("...ir,...ij,...jr->...r", psi, A, psi)
    if np.any(np.abs(a) < 1e-300):
        raise SolverError("model", "defective eigenproblem: repeated poles without independent modes")
    return S, psi, a


def underdamped_pairs(S: np.ndarray) -> np.ndarray:
    """The n poles with positive imaginary part, sorted by natural frequency |S_r| (..., n).

    Raises SolverError when a mode is critically or over-damped (real pole pair)."""
    n = S.shape[-1] // 2
    pos = np.imag(S) > 0
    if not np.all(pos.sum(axis=-1) == n):
        raise SolverError("model", "some modes are over-damped (real poles); pole statistics need "
                          "under-damped modes")
    upper = np.take_along_axis(S, np.argsort(~pos, axis=-1, kind="stable")[..., :n], axis=-1)
    order = np.argsort(np.abs(upper), axis=-1)
    return np.take_along_axis(upper, order, axis=-1)


def poles(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Under-damped poles S_r (upper half plane), ascending natural frequency, batched."""
    A, B = duncan_matrices(M, C, K)
    S = np.linalg.eigvals(-np.linalg.solve(A, B))
    return underdamped_pairs(S)


def natural_frequency(S: np.ndarray) -> np.ndarray:
    """w_r = |S_r| (Eq. 2.52), rad/s."""
    return np.abs(S)


def damping_ratio(S: np.ndarray) -> np.ndarray:
    """zeta_r = -Re(S_r)/|S_r| (Eq. 2.53), dimensionless."""
    return -np.real(S) / np.abs(S)


def pole_variance(S: np.ndarray, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Unbiased variances of real and imaginary parts over the samples (Eq. 2.54), (rad/s)^2."""
    return np.var(np.real(S), axis=axis, ddof=1), np.var(np.imag(S), axis=axis, ddof=1)


def pole_sensitivities(model, values: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """First-order derivatives dS_r/dv_e of the upper poles w.r.t. every element value.

    From (B + S A) psi = 0 with psi = [phi; S phi]: dS/dv_e = -phi^T (S^2 M_e + S C_e + K_e) phi /
    phi^T (2 S M + C) phi, where X_e = w_e w_e^T is the unit contribution of element e.
    Returns (S of shape (n,), dS of shape (n, ne)).
    """
    v = model.values if values is None else np.asarray(values, float)
    M, C, K = model.matrices(v)
    S_all, psi, _ = complex_modes(M, C, K)
    n = model.n
    S = underdamped_pairs(S_all)
    idx = [int(np.argmin(np.abs(S_all - s))) for s in S]
    phi = psi[:n, idx]                       # (n_dof, n_modes)
    s = S_all[idx]
    denom = 2 * s * np.einsum("ir,ij,jr->r", phi, M, phi) + np.einsum("ir,ij,jr->r", phi, C, phi)
    proj = (model.W.T @ phi) ** 2            # (ne, n_modes): (w_e^T phi_r)^2
    coef = np.where(model.masks["mass"][:, None], s[None, :] ** 2,
                    np.where(model.masks["damper"][:, None], s[None, :], 1.0))
    dS = -(coef * proj / denom[None, :]).T   # (n_modes, ne)
    return s, dS
