import numpy as np
import pytest

from drivetrain.errors import InputError
from drivetrain.uncertainty import frf, sampling


def test_lhs_is_stratified():
    n, d = 200, 5
    xi = sampling.unit_samples("lhs", d, n, 7)
    bins = np.floor((xi + 1) / 2 * n).astype(int)
    for j in range(d):   # exactly one sample in each of the n equal strata, in every dimension
        assert sorted(bins[:, j]) == list(range(n))


def test_factorial_corners():
    xi = sampling.unit_samples("factorial", 4, 0, 0)
    assert xi.shape == (16, 4) and len({tuple(r) for r in xi}) == 16 and set(np.unique(xi)) == {-1.0, 1.0}
    with pytest.raises(InputError, match="factorial"):
        sampling.unit_samples("factorial", 30, 0, 0)


def test_distributions_and_seed():
    u = sampling.unit_samples("montecarlo", 3, 100_000, 1)
    assert u.min() >= -1 and u.max() <= 1 and abs(u.var() - 1 / 3) < 0.01
    g = sampling.unit_samples("montecarlo", 3, 100_000, 1, "normal")
    assert abs(g.std() - 1 / 3) < 0.005                          # sigma = u/3 (§2.2.3)
    assert np.mean(np.abs(g) <= 1) > 0.99                        # "99 % of values inside the range"
    np.testing.assert_array_equal(sampling.unit_samples("lhs", 3, 50, 9), sampling.unit_samples("lhs", 3, 50, 9))
    assert not np.array_equal(sampling.unit_samples("lhs", 3, 50, 9), sampling.unit_samples("lhs", 3, 50, 10))


def test_envelope_matches_brute_force(model2, chain10):
    for model in (model2, chain10):
        w = np.linspace(20, 400, 257)
        vals = sampling.sample_values(model, sampling.unit_samples("montecarlo", len(model.values), 300, 3), 1.0)
        env = sampling.sampled_envelope(model, w, 0, 0, vals, block=37)
        H = np.stack([frf.receptance_direct(model.with_values(v), w, 0, 0) for v in vals[:300]])
        nominal = frf.receptance_direct(model, w, 0, 0)
        np.testing.assert_allclose(env["re_lo"], H.real.min(0), rtol=1e-9)
        np.testing.assert_allclose(env["im_hi"], H.imag.max(0), rtol=1e-9)
        np.testing.assert_allclose(env["mod_hi"], np.abs(H).max(0), rtol=1e-9)
        rel = np.angle(H * np.conj(nominal))
        np.testing.assert_allclose(env["ph_lo"], rel.min(0), atol=1e-12)
        np.testing.assert_allclose(env["ph_hi"], rel.max(0), atol=1e-12)


def test_sample_values_respects_mask(model2):
    xi = np.ones((2, 3))
    mask = np.array([True, False, True, False, False, True, False, False])
    v = sampling.sample_values(model2, xi, 10.0, mask)
    np.testing.assert_allclose(v[0], model2.values * np.where(mask, 1.1, 1.0))
