import numpy as np
import pytest

from drivetrain.uncertainty import poles


def test_single_dof_poles_eq_2_49():
    m, k, c = 1.5, 6e3, 9.0
    M, C, K = (np.array([[v]]) for v in (m, c, k))
    S = poles.poles(M, C, K)
    wn = np.sqrt(k / m)
    zeta = c / (2 * np.sqrt(k * m))
    np.testing.assert_allclose(S[0], -zeta * wn + 1j * wn * np.sqrt(1 - zeta ** 2), rtol=1e-12)
    np.testing.assert_allclose(poles.natural_frequency(S), wn, rtol=1e-12)     # Eq. 2.52
    np.testing.assert_allclose(poles.damping_ratio(S), zeta, rtol=1e-12)       # Eq. 2.53


def test_duncan_poles_match_characteristic_polynomial(model2):
    """Independent check: roots of det(K + s C + s^2 M) = 0 for the 2-DOF system."""
    M, C, K = model2.matrices()
    p11 = np.array([M[0, 0], C[0, 0], K[0, 0]])
    p22 = np.array([M[1, 1], C[1, 1], K[1, 1]])
    p12 = np.array([M[0, 1], C[0, 1], K[0, 1]])
    char = np.polysub(np.polymul(p11, p22), np.polymul(p12, p12))
    roots = np.roots(char)
    upper = np.sort_complex(roots[roots.imag > 0])
    S = poles.poles(M, C, K)
    np.testing.assert_allclose(np.sort_complex(S), upper, rtol=1e-10)
    # Eq. 2.50-2.51 for every pair
    np.testing.assert_allclose(S + S.conj(), -2 * poles.damping_ratio(S) * np.abs(S), rtol=1e-12)
    np.testing.assert_allclose(S * S.conj(), np.abs(S) ** 2, rtol=1e-12)


def test_sensitivities_match_finite_differences(model2):
    s0, dS = poles.pole_sensitivities(model2)
    h = 1e-6
    for e in range(len(model2.values)):
        v = model2.values.copy()
        v[e] *= 1 + h
        M, C, K = model2.matrices(v)
        fd = (poles.poles(M, C, K) - s0) / (h * model2.values[e])
        np.testing.assert_allclose(dS[:, e], fd, rtol=2e-4, atol=1e-9)


def test_overdamped_is_reported():
    from drivetrain.errors import SolverError
    M, C, K = (np.array([[v]]) for v in (1.0, 500.0, 100.0))
    with pytest.raises(SolverError, match="over-damped"):
        poles.poles(M, C, K)
