"""Registry of the studies the CLI and the report can run, and the one way to run a study to files.

Each entry names the config model, ``run_<study>``, ``plot_<study>`` and ``summary_<study>``; they are
imported lazily so ``drivetrain --help`` stays fast and a study's heavy imports load only when used.
"""
from __future__ import annotations

import importlib
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from . import results, variants
from .config import read_toml
from .errors import InputError
from .runner import Runner, default_runner


@dataclass(frozen=True)
class Study:
    name: str
    module: str          # module with the config model, run_, summary_
    config: str          # name of the pydantic model in that module
    plots: str           # module with plot_<name>

    def load(self):
        mod = importlib.import_module(self.module)
        return (getattr(mod, self.config), getattr(mod, f"run_{self.name}"), getattr(mod, f"summary_{self.name}"),
                getattr(importlib.import_module(self.plots), f"plot_{self.name}"))

    def summary_units(self) -> dict[str, str]:
        """The declared unit of each headline number (``SUMMARY_UNITS`` beside ``summary_<study>``)."""
        return dict(getattr(importlib.import_module(self.module), "SUMMARY_UNITS", {}))


STUDIES: dict[str, Study] = {
    "uncertainty": Study("uncertainty", "drivetrain.uncertainty.study", "UncertaintyStudy",
                         "drivetrain.uncertainty.plots"),
    "mgbox": Study("mgbox", "drivetrain.mgbox.study", "MgboxStudy", "drivetrain.mgbox.plots"),
    "pmg": Study("pmg", "drivetrain.magnetics.study", "PMGStudy", "drivetrain.magnetics.plots"),
    "dct": Study("dct", "drivetrain.dct.study", "DCTStudy", "drivetrain.dct.plots"),
    "nvh": Study("nvh", "drivetrain.nvh.study", "NVHStudy", "drivetrain.nvh.plots"),
    "optimize": Study("optimize", "drivetrain.optimize.study", "OptimizeStudy", "drivetrain.optimize.plots"),
    "rig": Study("rig", "drivetrain.testrig.study", "RigStudy", "drivetrain.testrig.plots"),
    "tolerance": Study("tolerance", "drivetrain.tolerance.study", "ToleranceStudy", "drivetrain.tolerance.plots"),
}


def study_of(data: dict[str, Any]) -> Study:
    name = data.get("study")
    if name not in STUDIES:
        raise InputError("study", f"expected one of {', '.join(STUDIES)}, got {name!r}")
    return STUDIES[name]


@dataclass
class StudyRun:
    name: str
    config_path: Path
    out: Path
    dataset: Path
    figures: list[Path]
    summary: dict[str, Any]
    title: str
    wall_time_s: float


def run_to_files(config_path: str | Path, out: str | Path, *, expect: str | None = None,
                 runner: Runner | None = None) -> StudyRun:
    """Validate a config (and every one of its ``[variants]``, drivetrain.variants), run its study, and
    write ``<study>.nc``, the figures and ``summary.json``.

    Everything is validated before any output is written, and every file is written atomically, so a
    failed or interrupted run never damages results already in ``out``."""
    t0 = time.perf_counter()
    data = read_toml(config_path)
    if expect is not None and data.get("study", expect) != expect:
        raise InputError("study", f"this command runs '{expect}' configs, the file says {data.get('study')!r}")
    data.setdefault("study", expect)
    study = study_of(data)
    Model, run, summarise, plot = study.load()
    named = variants.expand(Model, data, base_dir=Path(config_path).resolve().parent)   # every variant checked
    cfg = named[0][1]
    out = results.check_out_dir(out)
    results.recover_out_dir(out)
    runner = default_runner(runner)
    if runner.state_dir is None:      # checkpoints of long studies live beside their results
        runner = replace(runner, state_dir=str(out / "checkpoints"))
    # every output is written into a staging folder beside out, which replaces out in one step only
    # when all is written: a failed, interrupted or killed run leaves the previous results whole; files
    # a study writes itself (runner.out_dir) go there too, so nothing lands outside --out
    with results.staged(out) as stage:
        try:
            ds = variants.run(study.name, run, named, replace(runner, out_dir=str(stage)))
        except OSError as exc:       # a file the study reads or writes failed: one line
            where = f" ({exc.filename})" if exc.filename else ""
            raise InputError("run", f"{exc.strerror or exc}{where}; the previous results are intact") from None
        if "variants" in data:        # the table that made the variant dimension, beside the inputs
            ds.attrs["variants"] = json.dumps(data["variants"], sort_keys=True)
        results.save(ds, stage / f"{study.name}.nc")
        figures, summary = variants.outputs(plot, summarise, ds, stage)
        declared = study.summary_units()           # the unit of each headline number, for other tools
        summary["units"] = {k: declared[k] for k in summary if k in declared}
        results.write_summary(summary, stage / "summary.json")
    figures = [out / Path(f).relative_to(stage) for f in figures]
    return StudyRun(study.name, Path(config_path), out, out / f"{study.name}.nc", figures, summary,
                    getattr(cfg, "title", "") or study.name, time.perf_counter() - t0)
