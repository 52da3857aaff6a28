"""Variants from Python: the Table 6.1 designs of thesis §6.1 as the variants of one config
(examples/pmg_table61.toml), loaded, narrowed to the four standard-magnet designs, run on the coarse
mesh and compared: one Dataset with a ``variant`` dimension, one variant back as its own run.

    python docs/gallery/variants_from_python.py
"""
import json
from pathlib import Path

from drivetrain import variants
from drivetrain.config import read_toml
from drivetrain.magnetics.study import PMGStudy, run_pmg
from drivetrain.runner import Runner

example = Path(__file__).resolve().parents[2] / "examples" / "pmg_table61.toml"
data = read_toml(example)
data["analysis"].update(mesh_level=1, peak_points=4)          # coarse: the same code paths, quickly
data["variants"] = {k: v for k, v in data["variants"].items() if k in ("a05", "a05_thick", "a09", "a09_thick")}
named = variants.expand(PMGStudy, data, base_dir=example.parent)
print("variants:", ", ".join(n for n, _ in named))
ds = variants.run("pmg", run_pmg, named, Runner(workers=2, progress=False, cache_path=None))
for name in ds.variant.values:
    print(f"{name:>10}: T_sun_max {float(ds.T_sun_max.sel(variant=name)):6.2f} N m, "
          f"T_ring_max {float(ds.T_ring_max.sel(variant=name)):6.2f} N m, mass {float(ds.mass_kg.sel(variant=name)):.2f} kg")
a09 = variants.select(ds, "a09")          # one variant, as run_pmg returned it (its own mesh, its inputs)
print("a09:", a09.sizes["element"], "elements, th_pm_s_mm =", json.loads(a09.attrs["inputs"])["design"]["th_pm_s_mm"])
