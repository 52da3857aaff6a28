"""``drivetrain demo``: run every shipped example study and write an HTML report of the results."""
from __future__ import annotations

from pathlib import Path

from jinja2 import Environment, FileSystemLoader

from .. import __version__
from ..errors import DrivetrainError, InputError
from ..results import atomic_write
from ..runner import Runner


def examples_dir() -> Path:
    """The shipped examples: inside the installed package, or the source tree's ``examples/``."""
    here = Path(__file__).resolve().parent.parent
    for cand in (here / "examples", here.parent.parent / "examples"):
        if cand.is_dir() and any(cand.glob("*.toml")):
            return cand
    raise InputError("examples", "no shipped examples found; pass --examples DIR")


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list):
        if len(v) > 12:      # long series (a Pareto front): the ends and the count, the rest is in summary.json
            return "[" + ", ".join(_fmt(x) for x in v[:4]) + f", ... ({len(v)} items) ..., " + _fmt(v[-1]) + "]"
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, dict):
        return "; ".join(f"{k}: {_fmt(x)}" for k, x in v.items())
    return str(v)


# the quick settings (the demo's default, and --all): coarse meshes, short manoeuvres, few samples: the
# same code paths in well under 90 s per study
QUICK: dict[str, dict] = {
    "pmg": {"analysis": {"mesh_level": 1, "peak_points": 4, "ripple_points": 3, "probe_positions": 4,
                         "map_points_s": 0, "map_points_r": 0}},
    "mgbox": {"analysis": {"mesh_level": 1}},
    "dct": {"manoeuvre": {"t_end": 6.0}},
    "nvh": {"forces": {"t_end": 5.0, "windows": [[2.95, 3.30], [3.95, 4.70]]},
            "variants": {"nominal": {}, "gear 2 inertia +7 %": {"scale": {"forces.dct.layout.gears.2.inertia": 1.07}}},
            "frf": {"df_Hz": 2.0},
            "events": {"phases": {"upshift": [2.9, 5.0]}}},
    "optimize": {"scans": {"points": 5}, "weighted_sum": {"alphas": [0.5], "starts": 1, "max_evals": 12},
                 "nsga2": {"population": 8, "generations": 2},
                 "verify": {"fem_level": 1, "alphas": [0.5], "front_points": 1}, "robust": {"samples": 8}},
    "uncertainty": {"uncertainty": {"samples": 100}},
    "rig": {"simulate": {"duration_s": 2.0}, "fem": {"points": 6}},
    "tolerance": {"propagation": {"samples": 200, "fem_check": 1, "fem_mesh_level": 1}, "analysis": {"positions": 18}},
}


def _merge(data: dict, over: dict) -> dict:
    """``data`` with ``over`` merged into the tables it already has (a quick override never adds a table
    the example does not use); a ``variants`` table is replaced whole."""
    out = dict(data)
    for k, v in over.items():
        if k not in out:
            continue
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out[k], dict) and k != "variants" else v
    return out


def quick_config(cfg: Path, dest: Path) -> Path:
    """Write the quick variant of an example config into ``dest`` (paths in it still read from the
    example's folder) and return its path."""
    from ..config import dumps_toml, read_toml

    data = read_toml(cfg)
    data = _merge(data, QUICK.get(data.get("study", ""), {}))
    if data.get("study") == "rig":                       # every third speed step of each test
        data["acquisitions"] = data["acquisitions"][::3]
    base = cfg.resolve().parent

    def absolute(d):     # relative paths -> absolute, as the example's folder reads them
        for k, v in d.items():
            if isinstance(v, dict):
                absolute(v)
            elif isinstance(v, str) and v.endswith((".toml", ".csv", ".tdms", ".uff", ".unv", ".nc")) and not Path(v).is_absolute():
                d[k] = str(base / v)
        return d

    if data.get("study") != "rig":      # rig acquisitions are written by its simulator, not read
        absolute(data)
    path = dest / cfg.name
    atomic_write(path, lambda tmp: tmp.write_text(dumps_toml(data)))
    return path


# the default demo (the Quick start's first command): one shipped example per capability, quick settings
QUICK_SET = ("dct_sedan", "nvh_sedan", "mgbox_test1", "pmg_prototype", "pmg_optimisation", "rig", "uncertain_2dof",
             "tolerance_prototype")
# studies that run the DCT network's compiled kernels: one after another in one worker, so a cold
# machine compiles them once (measured cold: 75-83 s) while the other studies run beside them
_COMPILED = ("dct", "nvh")
_PRIORITY = {"dct": 0, "nvh": 1, "optimize": 2, "rig": 3, "tolerance": 4, "uncertainty": 5, "mgbox": 6, "pmg": 7}


def _study_name(cfg: Path) -> str:
    from ..config import read_toml

    return str(read_toml(cfg).get("study", ""))


def _demo_chain(jobs: list) -> list[dict]:
    """Example studies one after another (a demo pool task): their report sections."""
    return [_demo_one(j) for j in jobs]


def _demo_one(job) -> dict:
    """One example study to its folder: its report section, or its one-line error."""
    import shutil

    from ..studies import run_to_files

    cfg, run_cfg, folder, scheduler, workers = job
    try:
        run = run_to_files(run_cfg, folder, runner=Runner(scheduler=scheduler, workers=workers, progress=False))
    except DrivetrainError as exc:
        return dict(name=cfg.stem, title=cfg.name, error=str(exc), figures=[], summary=[], dataset=None,
                    wall=0.0, config=None)
    shutil.copyfile(run_cfg, folder / cfg.name)      # the config beside its results
    return dict(name=cfg.stem, title=run.title, error=None, wall=run.wall_time_s, dataset=str(run.dataset),
                config=f"{cfg.stem}/{cfg.name}", figures=[str(p) for p in run.figures],
                summary=[(k, run.summary["units"].get(k, ""), _fmt(v)) for k, v in run.summary.items() if k != "units"])


def _with_extras(configs: list[Path]) -> list[Path]:
    """The configs whose optional extras are installed; the others named on stderr (a 3D end-effects
    example needs NGSolve, the ``fem3d`` extra)."""
    import sys

    from ..config import read_toml
    from ..magnetics.fem3d import available

    if available():
        return configs
    keep = []
    for c in configs:
        if (read_toml(c).get("analysis") or {}).get("end_effects") == "fem3d":
            print(f"demo: skipped {c.name}: it needs the 3D FEM (pip install 'drivetrain[fem3d]')", file=sys.stderr)
        else:
            keep.append(c)
    return keep


def build_demo(out: str | Path, examples: str | Path | None = None, scheduler: str | None = None,
               quick: bool = True, every: bool = False) -> Path:
    """Run the ``*.toml`` of ``examples`` into ``out/<name>/`` and write ``out/index.html``: per study
    its headline numbers, figures, config, wall time and data; one overall progress bar. Of the
    shipped examples (``examples`` None) the :data:`QUICK_SET` unless ``every``; a folder given: all of
    it. ``quick``: the :data:`QUICK` variants (coarse meshes, short manoeuvres), the studies side by
    side on one core each (those of :data:`_COMPILED` one after another); else one after the other,
    each on all cores."""
    import multiprocessing as mp
    import tempfile
    import time
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from ..parallel import default_workers, progress_bar
    from ..results import check_out_dir

    src = Path(examples) if examples is not None else examples_dir()
    configs = sorted(src.glob("*.toml"))
    if examples is None and not every:
        configs = [c for c in configs if c.stem in QUICK_SET]
    configs = _with_extras(configs)
    if not configs:
        raise InputError("examples", f"no *.toml configs in '{src}'")
    out = check_out_dir(out)
    t_start = time.perf_counter()
    sections: dict[str, dict] = {}
    failures = []
    # quick: the small studies run side by side, one per core, each on one worker; full: one after the
    # other, each on all cores (a long study alone on one core would make the critical path)
    studies = {c: _study_name(c) for c in configs}
    order = sorted(configs, key=lambda c: (_PRIORITY.get(studies[c], 9), c.name))
    n = default_workers() if quick and not scheduler else 1
    with tempfile.TemporaryDirectory(prefix="drivetrain-quick-") as tmp, progress_bar() as bar:
        task = bar.add_task("demo studies", total=len(configs))
        jobs = {cfg: (cfg, quick_config(cfg, Path(tmp)) if quick else cfg, out / cfg.stem, scheduler, 1 if n > 1 else None)
                for cfg in order}
        outcomes = []
        if n == 1:
            for cfg in order:
                outcomes.append(_demo_one(jobs[cfg]))
                bar.advance(task)
        else:
            chains = [[jobs[c] for c in order if studies[c] in _COMPILED]] + [[jobs[c]] for c in order
                                                                               if studies[c] not in _COMPILED]
            ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
            from ..parallel import die_with_parent

            with ProcessPoolExecutor(max_workers=min(n, len(chains)), mp_context=ctx, initializer=die_with_parent) as pool:
                futs = [pool.submit(_demo_chain, ch) for ch in chains if ch]
                for f in as_completed(futs):
                    outcomes.extend(f.result())
                    bar.advance(task, len(f.result()))
    for cfg in configs:
        sec = next(o for o in outcomes if o["name"] == cfg.stem)
        if sec["error"]:
            failures.append(f"{cfg.name}: {sec['error']}")
        else:
            sec["dataset"] = Path(sec["dataset"]).relative_to(out).as_posix()
            sec["figures"] = [Path(p).relative_to(out).as_posix() for p in sec["figures"]]
        sections[cfg.stem] = sec
    sections = [sections[c.stem] for c in configs]
    env = Environment(loader=FileSystemLoader(Path(__file__).parent), autoescape=True)   # every value is text
    page = env.get_template("index.html.j2").render(sections=sections, version=__version__, quick=quick,
                                                    subset=examples is None and not every,
                                                    wall=time.perf_counter() - t_start)
    index = atomic_write(out / "index.html", lambda tmp: tmp.write_text(page))
    if failures:
        raise InputError("demo", "; ".join(failures))
    return index
