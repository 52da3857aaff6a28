"""The one study protocol: every ``run_<study>(config, runner)`` receives a :class:`Runner`.

A runner carries what is not physics: where independent tasks run (the local process pool or a
dask.distributed scheduler), how many local workers, where the content-addressed cache lives,
whether progress bars are shown, and where a long study keeps the checkpoints it resumes from.
The CLI, the report and the tests build one and pass it on, so a study never reads these from
anywhere else (docs/architecture.md, the study protocol).
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from . import parallel


@dataclass(frozen=True)
class Runner:
    scheduler: str | None = None        # dask.distributed address, or None for the local pool
    workers: int | None = None          # local pool size (None: DRIVETRAIN_WORKERS or all cores)
    cache_path: str | None = "default"  # SQLite cache file; "default": drivetrain.cache.default_path(); None: off
    progress: bool = True
    state_dir: str | None = None        # where long studies keep checkpoints to resume from (None: none)
    out_dir: str | None = None          # where a study may write files of its own (the staging folder of --out)

    def map(self, fn: Callable[[Any], Any], tasks: Iterable[Any], description: str = "tasks",
            on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
        """``[fn(t) for t in tasks]`` on the local pool or the Dask cluster, with one progress bar;
        ``on_result(i, result)`` runs here as each task finishes."""
        return parallel.map(fn, tasks, scheduler=self.scheduler, workers=self.workers,
                            description=description, progress=self.progress, on_result=on_result)

    def n_workers(self) -> int:
        """Workers the local pool would use (the Dask cluster decides its own)."""
        return parallel.default_workers() if self.workers is None else self.workers

    def cache_file(self) -> str | None:
        """The cache file to use, or None when caching is switched off."""
        if self.cache_path is None:
            return None
        if self.cache_path == "default":
            from .cache import default_path

            return str(default_path())
        return str(Path(self.cache_path))

    def quiet(self) -> "Runner":
        """The same runner without progress bars (for work nested inside another bar)."""
        return replace(self, progress=False)

    def serial(self) -> "Runner":
        """The same runner on one local worker (for tasks already running inside a pool worker)."""
        return replace(self, scheduler=None, workers=1)


def default_runner(runner: Runner | None) -> Runner:
    return Runner() if runner is None else runner
