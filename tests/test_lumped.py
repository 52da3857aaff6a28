import numpy as np
import pytest

from drivetrain.errors import InputError
from drivetrain.mechanics.lumped import Element, LumpedModel, chain

from conftest import table21


def test_matrices_equal_eq_2_2():
    M, C, K = table21().matrices()
    np.testing.assert_array_equal(M, [[1, 0], [0, 2]])
    np.testing.assert_array_equal(C, [[30, -20], [-20, 50]])          # c1+c2, -c2; c2+c3
    np.testing.assert_array_equal(K, [[3e4, -2e4], [-2e4, 5e4]])


def test_batched_matrices_match_single():
    m = table21()
    vals = m.values * np.array([[1.0] * 8, [1.1] * 8])
    M, C, K = m.matrices(vals)
    M1, C1, K1 = m.with_values(vals[1]).matrices()
    np.testing.assert_allclose(K[1], K1), np.testing.assert_allclose(M[1], M1), np.testing.assert_allclose(C[1], C1)


def test_dynamic_stiffness_definition():
    m = table21()
    w = np.array([0.0, 50.0, 300.0])
    M, C, K = m.matrices()
    Z = m.dynamic_stiffness(w)
    for i, wi in enumerate(w):
        np.testing.assert_allclose(Z[i], K - wi ** 2 * M + 1j * wi * C)


def test_proportional_damping_detection():
    assert table21().is_proportionally_damped()          # C = 1e-3 K for Table 2.1
    els = list(table21().elements)
    els[5] = Element("c1", "damper", ("x1",), 55.0)
    assert not LumpedModel(["x1", "x2"], els).is_proportionally_damped()


@pytest.mark.parametrize("change, field, text", [
    (lambda e: e.__setitem__(0, Element("m1", "mass", ("x1",), 0.0)), "elements[0].value", "mass must be > 0"),
    (lambda e: e.__setitem__(1, Element("m2", "mass", ("x2",), -2.0)), "elements[1].value", "mass must be > 0"),
    (lambda e: e.__setitem__(2, Element("k1", "spring", ("x9",), 1.0)), "elements[2].dofs", "'x9' does not exist"),
    (lambda e: e.__setitem__(3, Element("k2", "spring", ("x1", "x2"), -5.0)), "elements[3].value", ">= 0"),
])
def test_bad_elements(change, field, text):
    els = list(table21().elements)
    change(els)
    with pytest.raises(InputError) as exc:
        LumpedModel(["x1", "x2"], els)
    assert field in exc.value.field and text in exc.value.message


def test_singular_system_is_refused():
    # free-free: two masses joined by a spring, nothing to ground -> rigid-body mode, K singular
    els = [Element("m1", "mass", ("a",), 1.0), Element("m2", "mass", ("b",), 1.0),
           Element("k", "spring", ("a", "b"), 1e3)]
    with pytest.raises(InputError, match="singular"):
        LumpedModel(["a", "b"], els)
    # a DOF without mass -> M singular
    els = [Element("m1", "mass", ("a",), 1.0), Element("k1", "spring", ("a",), 1.0), Element("k2", "spring", ("b",), 1.0)]
    with pytest.raises(InputError, match="carry no mass"):
        LumpedModel(["a", "b"], els)


def test_chain_helper_structure():
    m = chain(4)
    M, C, K = m.matrices()
    assert np.allclose(np.diag(K), 2e4) and np.allclose(np.diag(K, 1), -1e4)
    assert np.allclose(M, np.eye(4))
