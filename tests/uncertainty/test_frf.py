import numpy as np
import pytest

from drivetrain.errors import InputError
from drivetrain.mechanics.lumped import Element, LumpedModel
from drivetrain.uncertainty import frf

W = np.linspace(1.0, 700.0, 3001)


def _rel(a, b):
    return np.max(np.abs(a - b) / np.abs(b))


def test_single_dof_analytic():
    m, k, c = 2.0, 8e3, 12.0
    model = LumpedModel(["x"], [Element("m", "mass", ("x",), m), Element("k", "spring", ("x",), k),
                                Element("c", "damper", ("x",), c)])
    exact = 1.0 / (k - W ** 2 * m + 1j * W * c)
    for fn in (frf.receptance_direct, frf.receptance_modal):
        assert _rel(fn(model, W, 0, 0), exact) < 1e-12
    assert _rel(frf.receptance_modal_real(model, W, 0, 0), exact) < 1e-12


@pytest.mark.parametrize("j,k", [(0, 0), (0, 1), (1, 1)])
def test_direct_modal_agree_2dof(model2, j, k):
    """Done-when (c): direct solve and modal superposition agree to 1e-9 relative."""
    d = frf.receptance_direct(model2, W, j, k)
    assert _rel(frf.receptance_modal(model2, W, j, k), d) < 1e-9
    assert _rel(frf.receptance_modal_real(model2, W, j, k), d) < 1e-9       # Eq. (2.3)
    assert _rel(frf.receptance_2dof(model2, W, j, k), d) < 1e-12            # Eq. (2.5)


@pytest.mark.parametrize("j,k", [(0, 0), (0, 9), (4, 6)])
def test_direct_modal_agree_chain(chain10, j, k):
    d = frf.receptance_direct(chain10, W, j, k)
    assert _rel(frf.receptance_modal(chain10, W, j, k), d) < 1e-9
    assert _rel(frf.receptance_modal_real(chain10, W, j, k), d) < 1e-9


def test_non_proportional_damping(model2):
    els = list(model2.elements)
    els[5] = Element("c1", "damper", ("x1",), 300.0)     # breaks C = beta K
    m = LumpedModel(["x1", "x2"], els)
    d = frf.receptance_direct(m, W, 0, 1)
    assert _rel(frf.receptance_modal(m, W, 0, 1), d) < 1e-9  # complex modes stay exact
    with pytest.raises(InputError, match="proportional"):
        frf.receptance_modal_real(m, W, 0, 1)


def test_reciprocity_and_batched_samples(model2, rng):
    assert _rel(frf.receptance_direct(model2, W, 0, 1), frf.receptance_direct(model2, W, 1, 0)) < 1e-14
    vals = model2.values * (1 + 0.02 * rng.uniform(-1, 1, (5, 8)))
    batch = frf.receptance_samples(model2, W, 0, 0, vals)
    for s in range(5):
        one = frf.receptance_direct(model2.with_values(vals[s]), W, 0, 0)
        assert _rel(batch[s], one) < 1e-12


def test_mobility_inertance(model2):
    a = frf.receptance_direct(model2, W, 0, 0)
    np.testing.assert_allclose(frf.convert(a, W, "mobility"), 1j * W * a)
    np.testing.assert_allclose(frf.convert(a, W, "inertance"), -(W ** 2) * a)
    # static limit: receptance at w -> 0 equals K^-1
    _, _, K = model2.matrices()
    np.testing.assert_allclose(frf.receptance_direct(model2, [0.0], 0, 0)[0], np.linalg.inv(K)[0, 0])


@pytest.mark.parametrize("grid, text", [([], "empty"), ([1.0, 3.0, 2.0], "strictly increasing"),
                                        ([1.0, 1.0], "strictly increasing"), ([-1.0, 2.0], ">= 0"),
                                        ([1.0, np.nan], "non-finite")])
def test_bad_grids(model2, grid, text):
    with pytest.raises(InputError, match=text):
        frf.receptance_direct(model2, grid, 0, 0)
