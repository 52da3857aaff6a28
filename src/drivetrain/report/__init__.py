"""``drivetrain demo``: run every shipped example study and write an HTML report of the results."""
from __future__ import annotations

from pathlib import Path

from jinja2 import Environment, FileSystemLoader, select_autoescape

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


def build_demo(out: str | Path, examples: str | Path | None = None, scheduler: str | None = None) -> Path:
    """Run each ``*.toml`` of ``examples`` into ``out/<name>/`` and write ``out/index.html``."""
    from ..studies import run_to_files

    src = Path(examples) if examples is not None else examples_dir()
    configs = sorted(src.glob("*.toml"))
    if not configs:
        raise InputError("examples", f"no *.toml configs in '{src}'")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sections, failures = [], []
    for cfg in configs:
        try:
            run = run_to_files(cfg, out / cfg.stem, runner=Runner(scheduler=scheduler))
        except DrivetrainError as exc:
            failures.append(f"{cfg.name}: {exc}")
            sections.append(dict(name=cfg.stem, title=cfg.name, error=str(exc), figures=[], summary=[],
                                 dataset=None, wall=0.0))
            continue
        sections.append(dict(
            name=cfg.stem, title=run.title, error=None, wall=run.wall_time_s,
            dataset=run.dataset.relative_to(out).as_posix(), config=cfg.name,
            figures=[p.relative_to(out).as_posix() for p in run.figures],
            summary=[(k, _fmt(v)) for k, v in run.summary.items()]))
    env = Environment(loader=FileSystemLoader(Path(__file__).parent), autoescape=select_autoescape())
    page = env.get_template("index.html.j2").render(sections=sections, version=__version__)
    index = atomic_write(out / "index.html", lambda tmp: tmp.write_text(page))
    if failures:
        raise InputError("demo", "; ".join(failures))
    return index
