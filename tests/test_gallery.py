"""The Python-API gallery (docs/gallery/*.py): every script runs as a user would run it, and what
it computes is checked against an independent value (a closed form, the FEM, an enclosure)."""
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

GALLERY = Path(__file__).resolve().parents[1] / "docs" / "gallery"


def run(name, *argv):
    old = sys.argv
    sys.argv = [str(GALLERY / name), *argv]
    try:
        return runpy.run_path(str(GALLERY / name), run_name="__main__")
    finally:
        sys.argv = old


def test_every_gallery_script_is_tested():
    tested = {"magnetic_gear_saturation.py", "planetary_ratios.py", "study_from_python.py", "variants_from_python.py"}
    assert {p.name for p in GALLERY.glob("*.py")} == tested


def test_magnetic_gear_saturation():
    """The saturating model within 3 % of the nonlinear FEM the script also runs, and below ideal iron
    (saturation only takes torque away)."""
    g = run("magnetic_gear_saturation.py")
    for k in ("sun", "ring"):
        assert g["sat"][k] == pytest.approx(g["fem"][k], rel=0.03)
        assert g["sat"][k] < g["ideal"][k]


def test_planetary_ratios():
    """Ring held: w_c = w_s/(1 - tau) from the Willis relation (Eq. 4.1), tau = -78/30."""
    g = run("planetary_ratios.py")
    assert g["tau"] == pytest.approx(-2.6)
    assert g["speeds"]["carrier"] == pytest.approx(3000.0 / 3.6)


def test_study_from_python(tmp_path):
    """The interval bounds the script's study computes enclose the nominal FRF at every frequency
    (their defining property), and the Dataset carries units and the seed."""
    g = run("study_from_python.py", str(tmp_path))
    ds = g["ds"]
    nom = ds.nominal.values
    assert np.all(ds.re_lower.values <= nom.real + 1e-12 * np.abs(nom).max())
    assert np.all(nom.real <= ds.re_upper.values + 1e-12 * np.abs(nom).max())
    assert ds.nominal.attrs["units"] == "m/N" and ds.attrs["seed"] == 2021
    assert len(g["figures"]) >= 5


def test_variants_from_python():
    """The four Table 6.1 designs run as variants of one config: each variant's peak torques within 2 %
    of the independent GetDP solve of that design (tests/reference/getdp_pmg.py, recorded: nonlinear
    1010 steel, L = 100 mm, at 90 electrical degrees of the ring, where the fundamental peaks; the
    script's coarse mesh errs by up to 1 %), and select() gives back the variant's own design."""
    import json
    import sys

    sys.path.insert(0, str(GALLERY.parents[1] / "tests" / "reference"))
    from getdp_pmg import RECORDED_TABLE_6_1

    g = run("variants_from_python.py")
    ds = g["ds"]
    assert list(ds.variant.values) == ["a05", "a05_thick", "a09", "a09_thick"]
    for name, (T_sun, T_ring) in RECORDED_TABLE_6_1.items():
        assert float(ds.T_sun_max.sel(variant=name)) == pytest.approx(T_sun, rel=0.02), name
        assert float(ds.T_ring_max.sel(variant=name)) == pytest.approx(T_ring, rel=0.02), name
    assert json.loads(g["a09"].attrs["inputs"])["design"]["th_pm_s_mm"] == 6.65     # Table 6.1, alpha 0.9
