"""One variants mechanism for every study: a ``[variants]`` table of named overrides of dotted config
paths, run through the runner into one Dataset with a ``variant`` dimension.

    [variants.nominal]                                   # the config as written
    [variants."gear_2 +7 %"]
    scale = { "layout.gears.2.inertia" = 1.07 }                  # multiply a number
    [variants.PI]
    set = { "controller.gains" = [5.0, 2.0, 0.0] }       # replace a value (number, text, list)

A variant is the study's config with its overrides applied to every field (defaults included), then
validated like any config: every variant is checked when the config is loaded, before anything runs,
and an error names the variant and the field (``variants.PI.set: 'controller.gain' is not a config
value``). The variants are exactly the entries of the table, in their order; the first is the one the
headline numbers and the study's own figures show.

How the variants run:

- a study module that defines ``run_<study>_variants(named, runner)`` runs them itself (dct, nvh and
  mgbox share one compiled network, one housing or one time grid across variants) and its plots and
  summary read the ``variant`` dimension;
- any other study runs each variant as one task of ``runner.map`` (the local pool or Dask, each
  variant's own work on one worker) and :func:`stack` joins the Datasets along ``variant``; the
  summary is the first variant's headline numbers with every variant's under ``variants``; the
  figures are the first variant's and ``variants.png``, the per-variant scalars side by side.
"""
from __future__ import annotations

import importlib
import json
from typing import Any

import numpy as np
import xarray as xr

from . import results
from .config import expand_variants, load_variants

# the table's expansion into validated configs is configuration machinery (drivetrain.config, which
# checks every variant whenever a config is loaded); here under its short names
expand = expand_variants
load = load_variants

STACKED = "stacked"       # ds.attrs["variant_layout"] of a Dataset joined by :func:`stack`


def _study_module(cfg):
    return importlib.import_module(type(cfg).__module__)


def native(study_name: str, cfg) -> Any:
    """The study's own ``run_<study>_variants`` or None."""
    return getattr(_study_module(cfg), f"run_{study_name}_variants", None)


def _run_one(task: dict) -> xr.Dataset:
    """A pool task: one variant through its study's ``run_<study>`` (on a serial, quiet runner)."""
    return task["run"](task["cfg"], task["runner"])


def run(study_name: str, run_fn, named: list[tuple[str, Any]], runner) -> xr.Dataset:
    """Run the variants of a study: one config as the study runs it; several through the study's
    ``run_<study>_variants``, or one pool task each, joined by :func:`stack`."""
    hook = native(study_name, named[0][1])
    if hook is not None:
        return hook(named, runner)
    if len(named) == 1 and named[0][0] == "nominal":
        return run_fn(named[0][1], runner)
    from dataclasses import replace
    from pathlib import Path

    from .plotting import file_stems

    inner = runner.serial().quiet()
    stems = file_stems([n for n, _ in named])          # files a variant writes itself: its own folder
    tasks = [dict(run=run_fn, cfg=c, runner=inner if runner.out_dir is None else
                  replace(inner, out_dir=str(Path(runner.out_dir) / "variants" / stems[n]))) for n, c in named]
    dss = runner.map(_run_one, tasks, f"{study_name} variants")
    return stack([n for n, _ in named], dss)


def stack(names: list[str], dss: list[xr.Dataset]) -> xr.Dataset:
    """Datasets of one study's variants joined along a new ``variant`` dimension. Indexed coordinates
    are joined (outer: a value one variant lacks is NaN, -1 for integers, '' for text); a dimension
    without a coordinate whose length differs between variants (a mesh's elements) is padded the same
    way and its length in each variant kept in ``n_<dim>`` (:func:`select` trims it again). Each
    variant's inputs are kept in ``variant_inputs`` (JSON, as the ``inputs`` attribute)."""
    dims = {d for ds in dss for d in ds.dims if d not in ds.indexes}
    ragged = sorted(d for d in dims if len({ds.sizes.get(d, 0) for ds in dss}) > 1)
    prepared = []
    for ds in dss:
        ds = ds.assign_coords({d: np.arange(ds.sizes[d]) for d in ragged if d in ds.dims})
        prepared.append(ds)
    fill = {}
    for ds in dss:
        for k, v in ds.data_vars.items():
            fill.setdefault(k, -1 if np.issubdtype(v.dtype, np.integer) else
                            "" if v.dtype.kind in "USO" else False if v.dtype == bool else np.nan)
    out = xr.concat(prepared, dim="variant", data_vars="all", coords="different", compat="equals", join="outer",
                    fill_value=fill, combine_attrs="override")
    out = out.assign_coords(variant=("variant", np.array(names, dtype=str)))
    for d in ragged:
        out[f"n_{d}"] = (("variant",), np.array([ds.sizes.get(d, 0) for ds in dss]),
                         {"units": "1", "long_name": f"length of {d} in each variant (the rest is padding)"})
    out = out.drop_vars(ragged)
    out["variant_inputs"] = results.variant_inputs([ds.attrs.get("inputs", "{}") for ds in dss])
    out["variant_attrs"] = (("variant",), np.array([json.dumps({k: v for k, v in ds.attrs.items() if k != "inputs"},
                                                               default=_plain) for ds in dss], dtype=str),
                            {"long_name": "each variant's other attributes (JSON)"})
    out.attrs["variant_layout"] = STACKED
    return out


def _plain(o):
    """NumPy scalars and arrays of Dataset attributes as JSON values."""
    return o.tolist() if hasattr(o, "tolist") else str(o)


def is_stacked(ds: xr.Dataset) -> bool:
    return ds.attrs.get("variant_layout") == STACKED


def select(ds: xr.Dataset, name: str) -> xr.Dataset:
    """One variant of a :func:`stack`-ed Dataset, as its study's ``run_<study>`` returned it (padding
    trimmed, its own inputs)."""
    one = ds.sel(variant=name)
    trim = {k[2:]: int(one[k]) for k in ds.data_vars if k.startswith("n_") and k[2:] in ds.dims}
    one = one.isel({d: slice(0, n) for d, n in trim.items()})
    attrs = json.loads(str(one.variant_attrs.values))
    attrs["inputs"] = str(one.variant_inputs.values)
    one = one.drop_vars(["variant", "variant_inputs", "variant_attrs", *(f"n_{d}" for d in trim)])
    one.attrs = attrs
    return one


def outputs(plot_fn, summarise, ds: xr.Dataset, out) -> tuple[list, dict]:
    """(figures, summary) of a study's result. Of a stacked Dataset: the first variant's figures and
    ``variants.png``; the first variant's headline numbers with every variant's under ``variants``."""
    if not is_stacked(ds):
        return list(plot_fn(ds, out)), summarise(ds)
    from pathlib import Path

    names = [str(v) for v in ds.variant.values]
    per = {n: summarise(select(ds, n)) for n in names}
    figs = list(plot_fn(select(ds, names[0]), out)) + [compare(per, Path(out) / "variants.png")]
    return figs, {**per[names[0]], "variant": names[0], "variants": per}


# summary entries that describe the run, not the design: left out of the comparison figure
_RUN_KEYS = ("seconds", "wall", "jit", "cached", "samples", "elements", "evaluations")


def compare(per: dict[str, dict], path) -> str:
    """Bar charts of the numeric headline numbers of every variant (one panel per summary entry, the
    entry's name carrying its unit, e.g. T_sun_max_Nm); timings and counts of the run left out."""
    from .plotting import figure, save

    names = list(per)
    first = per[names[0]]
    keys = [k for k, v in first.items() if isinstance(v, (int, float)) and not isinstance(v, bool)
            and not any(r in k for r in _RUN_KEYS)
            and all(isinstance(per[n].get(k), (int, float)) and np.isfinite(per[n][k]) for n in names)][:12]
    n = max(len(keys), 1)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = figure(rows, cols, figsize=(4.2 * cols, 0.6 + (0.9 + 0.25 * len(names)) * rows), squeeze=False)
    for ax, k in zip(axes.flat, keys):
        ax.barh(names, [per[v][k] for v in names], color="C0")
        ax.invert_yaxis()
        ax.set_title(k, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    if not keys:
        axes.flat[0].text(0.5, 0.5, "no numeric headline numbers", ha="center", va="center")
    fig.suptitle(f"{len(names)} variants side by side (summary.json: variants)", fontsize=10)
    return str(save(fig, path))
