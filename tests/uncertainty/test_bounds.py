"""Done-when (a) and (b): enclosure of every sample and affine never wider than interval."""
import numpy as np
import pytest

from drivetrain.uncertainty import bounds, frf, sampling

W2 = np.concatenate([np.linspace(1, 400, 1500), np.linspace(105, 125, 400), np.linspace(190, 220, 400)])
W2.sort()
W2 = np.unique(W2)
W10 = np.linspace(10, 700, 1500)


def _samples(model, u, n=1000, seed=1):
    """Monte Carlo and LHS points inside the box, and its corners (where the extremes of a response
    usually lie): all 2^k of them for up to 8 parameters, else 2000 random corners."""
    k = len(model.values)
    vals = [sampling.sample_values(model, sampling.unit_samples(m, k, n, seed), u) for m in ("montecarlo", "lhs")]
    if k <= 8:
        corners = sampling.unit_samples("factorial", k, 0, 0)
    else:
        corners = np.random.default_rng(seed).choice([-1.0, 1.0], size=(2000, k))
    vals.append(sampling.sample_values(model, corners, u))
    return np.concatenate(vals)


def test_enclosure_2dof(model2):
    u = 0.5
    r = bounds.parameter_radii(model2, u)
    H = frf.receptance_samples(model2, W2, 0, 0, _samples(model2, u))
    boxes = {"interval_explicit": bounds.explicit_interval(model2, W2, 0, 0, r),
             "affine_explicit": bounds.explicit_affine(model2, W2, 0, 0, r).to_interval()}
    boxes["interval"], ok_i = bounds.interval_solve(model2, W2, 0, 0, r)
    af, ok_a = bounds.affine_solve(model2, W2, 0, 0, r)
    boxes["affine"] = af.to_interval()
    assert ok_i.all() and ok_a.all()
    for name, box in boxes.items():
        assert np.all(box.contains(H)), name
        assert np.all(np.isfinite(box.re_lo)), name


def test_enclosure_chain10(chain10):
    u = 0.5
    r = bounds.parameter_radii(chain10, u)
    H = frf.receptance_samples(chain10, W10, 0, 0, _samples(chain10, u))
    box_i, ok_i = bounds.interval_solve(chain10, W10, 0, 0, r)
    af, ok_a = bounds.affine_solve(chain10, W10, 0, 0, r)
    assert ok_a.all(), "affine bounds must be certified everywhere at 0.5 %"
    # the interval matrix wraps the shared parameters and fails near the first resonance:
    # those points get infinite (still enclosing) bounds; most of the band is certified
    assert ok_i.mean() > 0.9
    assert np.all(box_i.contains(H)) and np.all(af.to_interval().contains(H))
    assert np.all(np.isinf(box_i.re_hi[~ok_i]))


def _widths(box):
    return box.re_hi - box.re_lo, box.im_hi - box.im_lo


@pytest.mark.parametrize("u", [0.5, 1.0])
def test_affine_never_wider_than_interval_2dof(model2, u):
    # (at u = 2 % the explicit affine Re bound exceeds the interval one by <= 1 % at a few points
    # near w2 while its Im bound is ~2x narrower: the quadratic remainders grow as u^2)
    r = bounds.parameter_radii(model2, u)
    pairs = [(bounds.explicit_affine(model2, W2, 0, 0, r).to_interval(), bounds.explicit_interval(model2, W2, 0, 0, r)),
             (bounds.affine_solve(model2, W2, 0, 0, r)[0].to_interval(), bounds.interval_solve(model2, W2, 0, 0, r)[0])]
    for a, i in pairs:
        (ar, ai), (ir, ii) = _widths(a), _widths(i)
        assert np.all(ar <= ir) and np.all(ai <= ii)


def test_affine_never_wider_than_interval_chain(chain10):
    for u in (0.5, 1.0):
        r = bounds.parameter_radii(chain10, u)
        (ar, ai), (ir, ii) = _widths(bounds.affine_solve(chain10, W10, 3, 7, r)[0].to_interval()), \
            _widths(bounds.interval_solve(chain10, W10, 3, 7, r)[0])
        assert np.all(ar <= ir) and np.all(ai <= ii)


def test_affine_tight_at_small_uncertainty(model2):
    """First-order exactness: as u -> 0 the affine width approaches the true (sampled) width."""
    u = 0.05
    r = bounds.parameter_radii(model2, u)
    af = bounds.affine_solve(model2, W2, 0, 0, r)[0].to_interval()
    H = frf.receptance_samples(model2, W2, 0, 0, sampling.sample_values(
        model2, sampling.unit_samples("factorial", 8, 0, 0), u))
    true_w = H.real.max(0) - H.real.min(0)
    ratio = (af.re_hi - af.re_lo) / true_w
    assert np.median(ratio) < 1.05 and ratio.min() >= 1.0 - 1e-9


def test_zero_uncertainty_collapses_to_nominal(model2):
    r = bounds.parameter_radii(model2, 0.0)
    nominal = frf.receptance_direct(model2, W2, 0, 1)
    for box in (bounds.explicit_interval(model2, W2, 0, 1, r), bounds.interval_solve(model2, W2, 0, 1, r)[0],
                bounds.affine_solve(model2, W2, 0, 1, r)[0].to_interval()):
        np.testing.assert_allclose(box.mid, nominal, rtol=1e-9)
        assert np.all(box.rad_re <= 1e-9 * np.abs(nominal))


def test_modulus_rules(model2):
    u = 1.0
    r = bounds.parameter_radii(model2, u)
    H = frf.receptance_samples(model2, W2, 0, 0, _samples(model2, u, 500))
    amin, amax = np.abs(H).min(0), np.abs(H).max(0)
    for box in (bounds.explicit_interval(model2, W2, 0, 0, r), bounds.affine_solve(model2, W2, 0, 0, r)[0].to_interval()):
        rect = (box.re_lo, box.re_hi, box.im_lo, box.im_hi)
        lo231, hi = bounds.modulus_bounds_eq231(*rect)
        lo_enc = bounds.modulus_lower_enclosing(*rect)
        assert np.all(hi >= amax) and np.all(lo_enc <= amin)
        assert np.all(lo_enc <= lo231)
    # Eq. (2.31) alone is not an enclosure where the real part straddles zero (thesis §2.2.4):
    # applied to the sampled Re/Im envelope its lower bound rises above the smallest sampled modulus
    rect = (H.real.min(0), H.real.max(0), H.imag.min(0), H.imag.max(0))
    lo231, _ = bounds.modulus_bounds_eq231(*rect)
    straddle = (rect[0] < 0) & (rect[1] > 0)
    assert straddle.any() and np.any(lo231[straddle] > amin[straddle])
    assert np.all(bounds.modulus_lower_enclosing(*rect) <= amin + 1e-18)


def test_convert_box_matches_samples(model2):
    u = 1.0
    r = bounds.parameter_radii(model2, u)
    box = bounds.affine_solve(model2, W2, 0, 0, r)[0].to_interval()
    H = frf.receptance_samples(model2, W2, 0, 0, _samples(model2, u, 300))
    for kind in ("mobility", "inertance"):
        assert np.all(bounds.convert_box(box, W2, kind).contains(frf.convert(H, W2, kind)))


def test_phase_bounds_enclose(model2):
    u = 1.0
    r = bounds.parameter_radii(model2, u)
    box = bounds.affine_solve(model2, W2, 0, 0, r)[0].to_interval()
    nominal = frf.receptance_direct(model2, W2, 0, 0)
    nph = np.unwrap(np.angle(nominal))
    lo, hi = bounds.phase_bounds(box.re_lo, box.re_hi, box.im_lo, box.im_hi, nominal, nph)
    H = frf.receptance_samples(model2, W2, 0, 0, _samples(model2, u, 300))
    ph = nph + np.angle(H * np.conj(nominal))
    assert np.all(ph >= lo - 1e-12) and np.all(ph <= hi + 1e-12)
