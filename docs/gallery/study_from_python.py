"""A study from Python instead of the CLI: the uncertain two-degree-of-freedom system of thesis ch. 2
(interval, affine and Monte Carlo bounds of its FRF), its config built as a dict, validated, run and
plotted; the result is an xarray Dataset with units on every variable.

    python docs/gallery/study_from_python.py [OUT_DIR]
"""
import sys
import tomllib
from pathlib import Path

from drivetrain.config import validate
from drivetrain.runner import Runner
from drivetrain.uncertainty.plots import plot_uncertainty
from drivetrain.uncertainty.study import UncertaintyStudy, run_uncertainty, summary_uncertainty

example = Path(__file__).resolve().parents[2] / "examples" / "uncertain_2dof.toml"
data = tomllib.loads(example.read_text())
data["uncertainty"]["samples"] = 200                   # a quick Monte Carlo
cfg = validate(UncertaintyStudy, data, base_dir=example.parent)
ds = run_uncertainty(cfg, Runner(workers=1, progress=False, cache_path=None))
out = Path(sys.argv[1] if len(sys.argv) > 1 else "gallery_out")
out.mkdir(parents=True, exist_ok=True)
figures = plot_uncertainty(ds, out)
print("variables:", ", ".join(f"{k} [{ds[k].attrs.get('units', '?')}]" for k in list(ds.data_vars)[:6]), "...")
print("seed recorded:", ds.attrs.get("seed"))
print("summary:", {k: v for k, v in list(summary_uncertainty(ds).items())[:4]})
print("figures:", ", ".join(p.name for p in figures))
