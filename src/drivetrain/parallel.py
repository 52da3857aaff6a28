"""Run independent tasks: a local process pool by default, a dask.distributed cluster on request.

``map(fn, tasks)`` returns ``[fn(t) for t in tasks]`` in task order, with a rich progress bar. With
``scheduler="tcp://HOST:PORT"`` the same tasks are submitted to a running dask.distributed scheduler
(``pip install drivetrain[dist]``); results are identical because every task is a pure function of
its arguments (random tasks carry their own seed).
"""
from __future__ import annotations

import functools
import multiprocessing as mp
import os
import signal
import time
import warnings
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import CancelledError, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from .errors import InputError, SolverError

T = TypeVar("T")
R = TypeVar("R")


def default_workers() -> int:
    """Worker processes of the local pool: ``DRIVETRAIN_WORKERS`` or the number of usable cores."""
    env = os.environ.get("DRIVETRAIN_WORKERS")
    if env:
        try:
            n = int(env)
        except ValueError:
            raise InputError("DRIVETRAIN_WORKERS", f"must be a positive integer, got '{env}'") from None
        if n < 1:
            raise InputError("DRIVETRAIN_WORKERS", f"must be a positive integer, got {n}")
        return n
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def progress_bar(disable: bool = False) -> Progress:
    """The shared progress-bar layout for long loops (written to stderr)."""
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TimeRemainingColumn(), transient=False, disable=disable,
        redirect_stdout=False, redirect_stderr=False,
    )


def _check_scheduler(address: str) -> None:
    if not address.startswith(("tcp://", "tls://", "inproc://", "ucx://")):
        raise InputError("scheduler", f"expected an address like tcp://HOST:PORT, got '{address}'")


_LIMITS: list = []


def die_with_parent() -> None:
    """Make this (worker) process end when the process that started it dies, however it dies (a SIGKILL
    leaves no chance to stop a pool): Linux's PR_SET_PDEATHSIG, and a watchdog thread on the parent's
    pid for systems without it. No worker of a killed run stays behind."""
    import threading

    parent = os.getppid()
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:          # the parent died before the call took effect
        os._exit(1)

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="drivetrain-parent-watchdog").start()


@functools.lru_cache(maxsize=1)
def _blas_controller():
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def one_blas_thread():
    """BLAS/LAPACK on one thread from here (kept), or within a ``with`` block: small dense products
    and factorisations (the saturating magnetic-gear model's, 145 unknowns) and sparse Cholesky
    solves are faster without the thread pool (measured: a 145 x 145 solve 0.17 ms on one thread,
    0.39 ms on two), and worker processes or threads must not each start one. About 20 us (the
    library scan is done once per process)."""
    return _blas_controller().limit(limits=1, user_api="blas")


@functools.lru_cache(maxsize=1)
def keep_freed_memory() -> bool:
    """Let glibc's malloc keep freed memory for reuse (M_MMAP_THRESHOLD 32 MB, M_TRIM_THRESHOLD
    128 MB) instead of mapping every array above 128 kB afresh and returning it to the system when
    freed: each fresh page then costs a fault. Measured on the saturating magnetic-gear model
    (dozens of 0.1-2 MB temporaries per design): 10-13 ms per design instead of 13-21 ms. Once per
    process; the process keeps up to 128 MB of freed heap. Returns whether it applied (False off
    glibc)."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
        return bool(libc.mallopt(M_MMAP_THRESHOLD, 32 << 20)) and bool(libc.mallopt(M_TRIM_THRESHOLD, 128 << 20))
    except (OSError, AttributeError):
        return False


def _one_blas_thread() -> None:
    """Pool initializer: the worker ends with its parent (:func:`die_with_parent`), one BLAS thread per
    worker process. The pool already has a process per core, and OpenBLAS thread pools inherited
    through fork oversubscribe the cores (measured: the 2-worker pmg torque map took 54 s with
    inherited BLAS threads, 26 s with one per worker)."""
    die_with_parent()
    _LIMITS.append(one_blas_thread())       # a limiter applies when made; kept for the worker's life
    # Ctrl-C is the main process's to handle (it stops the pool): workers must not print tracebacks
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: queued tasks cancelled, running workers terminated (a long solve must not keep
    an interrupted or failed run waiting)."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)


def map(fn: Callable[[T], R], tasks: Iterable[T], *, scheduler: str | None = None,
        workers: int | None = None, description: str = "tasks", progress: bool = True,
        on_result: Callable[[int, Any], None] | None = None) -> list[R]:
    """Evaluate ``fn`` on every task; results in task order.

    scheduler: None for the local pool, or the address of a dask.distributed scheduler.
    workers: local pool size (default :func:`default_workers`); 1 runs in this process.
    on_result: called in this process as ``on_result(index, result)`` as each task finishes (for
    example to checkpoint it, so an interrupted map loses no finished work).
    """
    done = on_result or (lambda i, r: None)
    tasks = list(tasks)
    if not tasks:
        return []
    if scheduler:
        _check_scheduler(scheduler)
        return _map_dask(fn, tasks, scheduler, description, progress, done)
    n = default_workers() if workers is None else workers
    if n < 1:
        raise InputError("workers", f"must be >= 1, got {n}")
    n = min(n, len(tasks))
    results: list[Any] = [None] * len(tasks)
    with progress_bar(disable=not progress) as bar:
        tid = bar.add_task(description, total=len(tasks))
        if n == 1:
            for i, t in enumerate(tasks):
                results[i] = fn(t)
                done(i, results[i])
                bar.advance(tid)
            return results
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        pending = list(range(len(tasks)))
        for attempt in range(3):        # a worker that dies (killed, out of memory) loses nothing finished
            pool = ProcessPoolExecutor(max_workers=min(n, len(pending)), mp_context=ctx, initializer=_one_blas_thread)
            try:
                futures = {pool.submit(fn, tasks[i]): i for i in pending}
                for fut in as_completed(futures):
                    i = futures[fut]
                    results[i] = fut.result()
                    pending.remove(i)
                    done(i, results[i])
                    bar.advance(tid)
                pool.shutdown(wait=True)
                return results
            except BrokenProcessPool:
                _stop(pool)
                if attempt == 2:
                    raise SolverError(f"{description}: a worker process died three times (killed, or out of memory?); "
                                      f"{len(tasks) - len(pending)} of {len(tasks)} tasks finished") from None
                warnings.warn(f"{description}: a worker process died; retrying its {len(pending)} unfinished tasks")
            except BaseException:
                _stop(pool)
                raise
    return results


def _connect(address: str):
    """A dask Client for ``address``, or a one-line InputError within the connect timeout: something
    that is not a Dask scheduler (a web server) can accept the TCP connection and never answer, so
    the connection runs in a helper thread that is abandoned when it overruns."""
    import threading

    from distributed import Client

    timeout = float(os.environ.get("DRIVETRAIN_DASK_TIMEOUT", "10"))
    box: dict = {}

    def attempt():
        try:
            box["client"] = Client(address, timeout=f"{timeout}s")
        except BaseException as exc:       # noqa: BLE001  (reported below)
            box["error"] = exc

    th = threading.Thread(target=attempt, daemon=True)
    th.start()
    th.join(timeout + 5)
    if th.is_alive() or "client" not in box:
        why = "no answer" if th.is_alive() else f"{type(box['error']).__name__}: {str(box['error'])[:120]}"
        raise InputError("scheduler", f"no dask scheduler answered at '{address}' within {timeout:g} s ({why})")
    return box["client"]


def _map_dask(fn: Callable[[T], R], tasks: Sequence[T], address: str, description: str,
              progress: bool, done: Callable[[int, Any], None]) -> list[R]:
    """Tasks on a dask.distributed cluster. A worker lost mid-task is handled by Dask (its tasks are
    rerun on the others); a scheduler that stops answering, or a cluster left without workers, ends
    the map within ``$DRIVETRAIN_DASK_LOST`` s (default 30) with a one-line SolverError."""
    try:
        import distributed
    except ImportError:
        raise InputError("scheduler", "dask.distributed is not installed: pip install 'drivetrain[dist]'") from None
    import time

    lost_after = float(os.environ.get("DRIVETRAIN_DASK_LOST", "30"))
    client = _connect(address)
    try:
        futures = client.map(fn, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(tasks)
        pending = set(futures)
        healthy_at = time.monotonic()
        with progress_bar(disable=not progress) as bar:
            tid = bar.add_task(f"{description} (dask)", total=len(tasks))
            while pending:
                try:
                    finished, pending = distributed.wait(pending, timeout=2, return_when="FIRST_COMPLETED")
                except (TimeoutError, distributed.TimeoutError):
                    finished = set()
                except CancelledError:
                    raise SolverError("scheduler", f"lost the dask cluster at '{address}' (its futures were cancelled); "
                                      f"{len(tasks) - len(pending)} of {len(tasks)} tasks finished") from None
                for fut in finished:
                    i = index[fut.key]
                    try:
                        results[i] = fut.result()
                    except (CancelledError, OSError, distributed.comm.CommClosedError) as exc:
                        if isinstance(exc, OSError) and fut.status == "error":
                            raise                      # the task's own error
                        raise SolverError("scheduler", f"lost the dask cluster at '{address}' "
                                          f"({type(exc).__name__}); {len(tasks) - len(pending) - len(finished)} of "
                                          f"{len(tasks)} tasks finished") from None
                    done(i, results[i])
                    bar.advance(tid)
                if finished or _cluster_ok(client):
                    healthy_at = time.monotonic()
                elif time.monotonic() - healthy_at > lost_after:
                    raise SolverError("scheduler", f"lost the dask cluster at '{address}' (scheduler gone or no "
                                      f"workers for {lost_after:g} s); {len(tasks) - len(pending)} of {len(tasks)} "
                                      "tasks finished")
        return results
    finally:
        try:
            client.close(timeout=5)
        except Exception:      # noqa: BLE001  (a dead scheduler cannot be closed cleanly)
            pass


def _n_workers(dask_scheduler=None) -> int:
    return len(dask_scheduler.workers)


def _cluster_ok(client) -> bool:
    """The scheduler answers within 3 s and has at least one worker."""
    import threading

    if client.status != "running":
        return False
    box: dict = {}

    def ask():
        try:
            box["n"] = client.run_on_scheduler(_n_workers)
        except Exception:      # noqa: BLE001  (any failure to reach it counts as not healthy)
            box["n"] = 0

    th = threading.Thread(target=ask, daemon=True)
    th.start()
    th.join(3.0)
    return bool(box.get("n", 0))
