"""The uncertainty study end to end (in-process): pole variances, first-order agreement, dataset."""
import numpy as np
import pytest

from drivetrain import results
from drivetrain.config import validate
from drivetrain.errors import InputError
from drivetrain.uncertainty.study import UncertaintyStudy, run_uncertainty, summary_uncertainty
from drivetrain.runner import Runner

from conftest import small_study


@pytest.fixture(scope="module")
def ds2():
    cfg = validate(UncertaintyStudy, small_study(samples=1000))
    return run_uncertainty(cfg, Runner(workers=1, progress=False))


def _mc_tolerance(ds, part, n_sigma=4.0):
    """Relative standard error of a sample variance, from the sample kurtosis: sqrt((k - 1 + 2/(n-1))/n)."""
    x = ds[f"pole_{part}"]
    n = x.sizes["sample"]
    z = x - x.mean("sample")
    kurt = (z ** 4).mean("sample") / ((z ** 2).mean("sample") ** 2)
    return n_sigma * np.sqrt((kurt - 1 + 2 / (n - 1)) / n)


def test_pole_variance_scales_with_u_squared(ds2):
    """Done-when (d): var(Re S), var(Im S) proportional to u^2 within Monte Carlo error."""
    u = ds2.level.values
    for part in ("real", "imag"):
        var = ds2[f"pole_variance_{part}"]              # (level, mode)
        ratio = var / xr_u2(ds2)
        tol = _mc_tolerance(ds2, part)
        ref = ratio.isel(level=0)
        # each level is an independent MC estimate: the ratio to the 0.5 % level must agree within the
        # combined errors (plus the O(u) nonlinearity, a few % at 2 %)
        comb = np.sqrt(tol ** 2 + tol.isel(level=0) ** 2) + 0.03 * u[:, None] / 2.0
        assert np.all(np.abs(ratio / ref - 1) <= comb), (part, (ratio / ref).values)
    assert len(u) == 4


def xr_u2(ds):
    return (ds.level / 100.0) ** 2


def test_mc_variance_matches_first_order(ds2):
    for part in ("real", "imag"):
        mc = ds2[f"pole_variance_{part}"].sel(level=0.5)
        fo = ds2[f"pole_variance_{part}_first_order"].sel(level=0.5)
        tol = _mc_tolerance(ds2, part).sel(level=0.5)
        assert np.all(np.abs(mc / fo - 1) <= tol), (part, (mc / fo).values, tol.values)


def test_dataset_contents_and_roundtrip(ds2, tmp_path):
    assert set(ds2.technique.values) == {"interval_explicit", "affine_explicit", "interval", "affine",
                                         "montecarlo", "lhs", "factorial"}
    assert ds2.attrs["seed"] == 2021 and "inputs" in ds2.attrs
    assert ds2["re_lower"].attrs["units"] == "m/N"
    # bounds contain the nominal for every certified enclosure
    for t in ("interval_explicit", "affine_explicit", "interval", "affine"):
        s = ds2.sel(technique=t, level=0.5)
        nom = ds2["nominal"]
        assert np.all((s.re_lower <= nom.real) & (nom.real <= s.re_upper))
    p = results.save(ds2, tmp_path / "u.nc")
    back = results.load(p)
    np.testing.assert_array_equal(back["nominal"].values, ds2["nominal"].values)
    assert results.inputs_of(back)["uncertainty"]["seed"] == 2021
    s = summary_uncertainty(ds2)
    assert sorted(s["natural_frequency_rad_s"]) == s["natural_frequency_rad_s"]
    assert list(s["pole_variance_real"]) == ["0.5", "1.0", "1.5", "2.0"]
    assert s["samples"] == 1000 and s["seed"] == 2021


def test_same_seed_same_result_different_seed_differs():
    d = small_study(samples=100, levels_percent=[1.0])
    a = run_uncertainty(validate(UncertaintyStudy, d), Runner(workers=1, progress=False))
    b = run_uncertainty(validate(UncertaintyStudy, d), Runner(workers=1, progress=False))
    d["uncertainty"]["seed"] = 7
    c = run_uncertainty(validate(UncertaintyStudy, d), Runner(workers=1, progress=False))
    np.testing.assert_array_equal(a.pole_real.values, b.pole_real.values)
    assert not np.array_equal(a.pole_real.values, c.pole_real.values)


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["uncertainty"].update(levels_percent=[50.0]), "uncertainty.levels_percent"),
    (lambda d: d["uncertainty"].update(levels_percent=[-1.0]), "uncertainty.levels_percent"),
    (lambda d: d["model"]["elements"][0].update(value=0.0), "model.elements[0].value"),
    (lambda d: d["model"]["elements"][1].update(value=-2.0), "model.elements[1].value"),
    (lambda d: d["model"]["elements"][2].update(dofs=["x7"]), "model.elements[2].dofs"),
    (lambda d: d["frf"].update(response="x3"), "frf.response"),
    (lambda d: d.update(frequency={"omega_rad_s": []}), "frequency.omega_rad_s"),
    (lambda d: d.update(frequency={"omega_rad_s": [1.0, 5.0, 3.0]}), "frequency.omega_rad_s"),
    (lambda d: d.update(frequency={"omega_min_rad_s": 10.0, "omega_max_rad_s": 5.0}), "frequency.omega_max_rad_s"),
    (lambda d: d["model"].update(elements=[e for e in d["model"]["elements"] if e["name"] not in ("k1", "k3")]),
     "model.elements"),
    (lambda d: d["uncertainty"].update(sampels=10), "uncertainty.sampels"),
])
def test_bad_input_names_the_field(edit, field):
    d = small_study()
    edit(d)
    with pytest.raises(InputError) as exc:
        cfg = validate(UncertaintyStudy, d)
        run_uncertainty(cfg, Runner(workers=1, progress=False))
    assert exc.value.field == field, str(exc.value)


def test_inertance_study_units_and_values():
    d = small_study(samples=50, levels_percent=[1.0])
    d["frf"].update(kind="inertance", response="x2", excitation="x1")
    ds = run_uncertainty(validate(UncertaintyStudy, d), Runner(workers=1, progress=False))
    assert ds["nominal"].attrs["units"] == "m/(N s^2)"
    from drivetrain.uncertainty import frf
    from drivetrain.uncertainty.study import build_model
    w = ds.omega.values
    alpha = frf.receptance_direct(build_model(validate(UncertaintyStudy, d)), w, 1, 0)
    np.testing.assert_allclose(ds["nominal"].values, -(w ** 2) * alpha, rtol=1e-12)
    s = ds.sel(level=1.0, technique="affine")
    mc = ds.sel(level=1.0, technique="montecarlo")
    assert np.all(s.re_lower <= mc.re_lower) and np.all(s.re_upper >= mc.re_upper)
