"""The one variants mechanism (drivetrain.variants): a [variants] table of named overrides of dotted
config paths, checked at load time, run through the runner into one Dataset with a variant dimension."""
from __future__ import annotations

import json

import numpy as np
import pytest
import xarray as xr

from conftest import EXAMPLES
from drivetrain import results, studies, variants
from drivetrain.config import dumps_toml, read_toml
from drivetrain.errors import InputError
from drivetrain.runner import Runner
from drivetrain.uncertainty.study import UncertaintyStudy, run_uncertainty, summary_uncertainty


def two_dof(**top):
    d = read_toml(EXAMPLES / "uncertain_2dof.toml")
    d["uncertainty"]["samples"] = 50
    d["frequency"]["points"] = 200
    d.update(top)
    return d


def test_overrides_reach_the_config_defaults_included():
    """scale multiplies, set replaces, at any dotted path, including array indices and fields the TOML
    leaves at their default; the variants are the table's entries in order."""
    from drivetrain.dct.config import DCTStudy, InertiaConfig

    d = read_toml(EXAMPLES / "dct_sedan.toml")
    d.pop("inertia", None)                                      # the default inertias only
    d["variants"] = {"nominal": {}, "heavy": {"scale": {"inertia.PS2": 1.07, "layout.gears.2.inertia": 2.0}},
                     "short": {"set": {"manoeuvre.t_end": 3.0, "title": "short"}}}
    named = variants.expand(DCTStudy, d)
    assert [n for n, _ in named] == ["nominal", "heavy", "short"]
    j = InertiaConfig().PS2
    assert named[0][1].inertia.PS2 == j
    assert named[1][1].inertia.PS2 == pytest.approx(1.07 * j, rel=1e-15)
    g2 = d["layout"]["gears"]["2"]["inertia"]                  # a table keyed by a number-like name
    assert named[1][1].layout.gears["2"].inertia == pytest.approx(2.0 * g2, rel=1e-15)
    assert named[2][1].manoeuvre.t_end == 3.0 and named[2][1].title == "short"
    # an array of tables is indexed by number
    u = variants.expand(UncertaintyStudy, two_dof(variants={"soft": {"scale": {"model.elements.2.value": 0.5}}}))
    assert u[0][1].model.elements[2].value == pytest.approx(5000.0)        # k1 of Table 2.1 halved


@pytest.mark.parametrize("table, field, message", [
    ({"a": {"scale": {"model.elements.9.value": 2.0}}}, "variants.a.scale", "not a config value"),
    ({"a": {"scale": {"frequency.nope": 2.0}}}, "variants.a.scale", "no 'nope'"),
    ({"a": {"scale": {"title": 2.0}}}, "variants.a.scale", "not a number"),
    ({"a": {"set": {"frequency": 2.0}}}, "variants.a.set", "is a table"),
    ({"a": {"set": {"frequency.points": -5}}}, "variants.a: frequency.points", "greater than"),
    ({"a": {"scael": {}}}, "variants.a.scael", "unknown field"),
    ({"a": 3.0}, "variants.a", "must be a table"),
    ({}, "variants", "table of named variants"),
])
def test_bad_variants_are_refused_at_load_in_one_line(table, field, message):
    with pytest.raises(InputError, match=message) as exc:
        variants.expand(UncertaintyStudy, two_dof(variants=table))
    assert exc.value.field == field


@pytest.mark.parametrize("example, edit, where", [
    ("dct_sedan.toml", {"batch": {"parameter": "layout.gears.2.inertia", "scale_percent": [7.0]}}, "batch"),
    ("nvh_sedan.toml", {"sensitivity": {"parameter": "layout.gears.2.inertia", "scale_percent": [7.0]}}, "sensitivity"),
    ("mgbox_test1.toml", {"controller": {"variants": {"P": [1.0, 0.0, 0.0]}}}, "controller.variants"),
])
def test_the_old_variant_tables_name_the_new_form(example, edit, where, tmp_path):
    """dct [batch], nvh [sensitivity] and mgbox controller.variants give one error naming [variants]."""
    d = read_toml(EXAMPLES / example)
    d.pop("variants", None)
    d.update(edit)
    path = tmp_path / example
    path.write_text(dumps_toml(d).replace('dct = "dct_sedan.toml"', f'dct = "{EXAMPLES / "dct_sedan.toml"}"'))
    with pytest.raises(InputError, match=r"was replaced by .*\[variants\]") as exc:
        studies.run_to_files(path, tmp_path / "out", runner=Runner(workers=1, progress=False))
    assert exc.value.field == where
    assert not (tmp_path / "out").exists()                     # refused before anything is written


def test_generic_variants_equal_their_own_runs_and_follow_the_physics(tmp_path):
    """A study without its own variants code (uncertainty): each variant of the stacked Dataset equals
    the run of that variant's config alone (same seed: identical numbers), and the override reached
    the model: every stiffness x4 doubles the natural frequencies (w = sqrt(k/m))."""
    stiff = {f"model.elements.{i}.value": 4.0 for i in (2, 3, 4)}
    d = two_dof(variants={"nominal": {}, "stiff": {"scale": stiff}})
    cfg_path = tmp_path / "u.toml"
    cfg_path.write_text(dumps_toml(d))
    run = studies.run_to_files(cfg_path, tmp_path / "out", runner=Runner(workers=2, progress=False))
    ds = results.load(run.dataset)                              # as saved (complex variables rejoined)
    assert list(ds.variant.values) == ["nominal", "stiff"]
    named = dict(variants.expand(UncertaintyStudy, d))
    for name in ("nominal", "stiff"):
        alone = run_uncertainty(named[name], Runner(workers=1, progress=False))
        mine = variants.select(ds, name)
        for k in alone.data_vars:
            np.testing.assert_array_equal(mine[k].values, alone[k].values, err_msg=f"{name}: {k}")
        assert json.loads(mine.attrs["inputs"]) == json.loads(alone.attrs["inputs"])
        assert run.summary["variants"][name] == json.loads(json.dumps(summary_uncertainty(alone)))
    w = ds.natural_frequency
    np.testing.assert_allclose(w.sel(variant="stiff"), 2 * w.sel(variant="nominal"), rtol=1e-9)
    assert run.summary["variant"] == "nominal"
    assert (tmp_path / "out" / "variants.png").is_file()
    assert json.loads(ds.attrs["variants"]) == d["variants"]   # the table that made the dimension


def test_stack_pads_ragged_dimensions_and_select_restores_each_variant():
    """Variants with meshes of different sizes (no coordinate on the element dimension): stacking pads
    them (-1 in integer arrays, NaN in floats) and select() gives back each Dataset exactly."""
    def mesh(n, shift):
        ds = xr.Dataset({"triangles": (("element", "vertex"), np.arange(3 * n, dtype=np.int32).reshape(n, 3)),
                         "B": (("element",), np.linspace(0, 1, n) + shift, {"units": "T"}),
                         "T_max": ((), 3.0 + shift, {"units": "N m"}),
                         "scan": (("angle",), np.array([1.0, 2.0]) * shift, {"units": "N m"})},
                        coords={"angle": ("angle", [0.0, 0.1], {"units": "rad"})})
        ds.attrs.update(inputs=json.dumps({"n": n}), elements=n)
        return ds

    a, b = mesh(5, 1.0), mesh(8, 2.0)
    st = variants.stack(["a", "b"], [a, b])
    assert st.sizes["element"] == 8
    assert int(st.triangles.sel(variant="a").values[-1, 0]) == -1 and np.isnan(st.B.sel(variant="a").values[-1])
    for name, orig in (("a", a), ("b", b)):
        xr.testing.assert_identical(variants.select(st, name), orig)
        assert variants.select(st, name).attrs == orig.attrs


def test_table_6_1_variants_are_the_thesis_designs():
    """The one pmg config of Table 6.1 x Fig. 6.2: 16 variants whose thicknesses are the table's columns
    (thesis Table 6.1, mm) and whose magnets are the four Fig. 6.2 variants."""
    from drivetrain.magnetics.study import PMGStudy

    named = dict(variants.expand(PMGStudy, read_toml(EXAMPLES / "pmg_table61.toml")))
    assert len(named) == 16
    table = {"a05": (4.55, 3.95, 4.45, 1.80, 1.75), "a05_thick": (4.55, 3.95, 4.45, 10, 10),
             "a09": (6.65, 4.85, 3.95, 2.8, 1.75), "a09_thick": (6.65, 4.85, 3.95, 10, 10)}
    for col, th in table.items():
        for mag in ("standard", "gap", "split_gap", "split_nogap"):
            d = named[col if mag == "standard" else f"{col}_{mag}"].design
            assert (d.th_pm_s_mm, d.th_pm_r_mm, d.th_poles_mm, d.th_yoke_s_mm, d.th_yoke_r_mm) == th
            assert d.variant == mag and d.gap_inner_mm == d.gap_outer_mm == 1.5 and (d.n_s, d.n_r, d.q) == (5, 13, 18)


def test_nvh_variants_reach_its_dct_run_and_only_one_table_is_allowed(tmp_path):
    """The nvh example's variants scale forces.dct.layout.gears.2.inertia: the DCT config each variant runs has
    the example's 2nd idle gear inertia x 0.93 .. 1.07 (-7 .. +7 %, Fig. 3.18); a DCT file that has
    its own [variants] is refused (one variants table per study)."""
    from drivetrain.dct.config import DCTStudy
    from drivetrain.nvh.study import NVHStudy, dct_config

    named = variants.load(EXAMPLES / "nvh_sedan.toml", NVHStudy)
    g2 = {n: dct_config(c).layout.gears["2"].inertia for n, c in named}
    base = variants.load(EXAMPLES / "dct_sedan.toml", DCTStudy)[0][1].layout.gears["2"].inertia
    assert g2["nominal"] == base
    assert g2["gear 2 inertia -7 %"] == pytest.approx(0.93 * base, rel=1e-14)
    assert g2["gear 2 inertia +7 %"] == pytest.approx(1.07 * base, rel=1e-14)
    # the windows and the rate of the nvh config reached the DCT run of every variant
    assert all(dct_config(c).solver.sample_ms == pytest.approx(1 / 25.6) for _, c in named)
    d = read_toml(EXAMPLES / "dct_sedan.toml")
    d["variants"] = {"nominal": {}}
    (tmp_path / "dct_v.toml").write_text(dumps_toml(d))
    n = read_toml(EXAMPLES / "nvh_sedan.toml")
    n["forces"]["dct"] = str(tmp_path / "dct_v.toml")
    with pytest.raises(InputError, match="has \\[variants\\]") as exc:
        variants.expand(NVHStudy, n)
    assert exc.value.field.startswith("forces.dct")
