"""Labelled results: xarray Dataset helpers (units, inputs, seed, version) and safe NetCDF I/O.

NetCDF has no complex type, so complex variables are stored as ``<name>_re`` / ``<name>_im``.
Files are written to a temporary name in the same folder and renamed into place, so an interrupted
run never leaves a truncated file over a result the user saved earlier.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from . import __version__
from .errors import InputError, SolverError


def inputs_json(inputs: dict[str, Any]) -> str:
    """A configuration as the ``inputs`` a result carries (JSON, keys sorted)."""
    return json.dumps(inputs, sort_keys=True, default=str)


def variant_inputs(inputs: list[str]) -> tuple:
    """The ``variant_inputs`` variable of a result with a ``variant`` dimension: each variant's
    configuration, as :func:`inputs_json` writes it."""
    return ("variant",), np.array(inputs, dtype=str), {"long_name": "each variant's configuration (JSON)"}


def stamp(ds: xr.Dataset, *, study: str, inputs: dict[str, Any], seed: int | None = None) -> xr.Dataset:
    """Attach the provenance attributes every result carries."""
    ds.attrs.update(
        study=study,
        drivetrain_version=__version__,
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        inputs=inputs_json(inputs),
    )
    if seed is not None:
        ds.attrs["seed"] = int(seed)
    return ds


def inputs_of(ds: xr.Dataset) -> dict[str, Any]:
    """The configuration echoed in a result's attributes."""
    return json.loads(ds.attrs["inputs"])


def _check_units(ds: xr.Dataset) -> None:
    missing = [name for name in list(ds.data_vars) + list(ds.coords)
               if np.issubdtype(ds[name].dtype, np.number) and "units" not in ds[name].attrs]
    if missing:
        raise ValueError(f"variables without a 'units' attribute: {missing}")


def _temp_beside(path: Path) -> tuple[str, int]:
    """An empty temporary file beside ``path`` (same file system, so it can be renamed or linked into
    place) and the process's umask (read by setting it and back: there is no getter)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    return tmp, umask


def atomic_write(path: str | Path, write) -> Path:
    """Call ``write(tmp_path)`` then move the file over ``path`` in one rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp, umask = _temp_beside(path)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_create(path: str | Path, write, mode: int = 0o666) -> bool:
    """Create ``path`` whole or not at all, never replacing it: ``write(tmp_path)`` builds the file
    under a temporary name beside it, which is then hard-linked into place. A process that creates the
    same path at the same moment wins or loses the link, so nobody ever opens a half-made file. True
    when this call made the file. Without hard links (some file systems) the file is renamed into
    place if it is still absent. ``mode`` is masked by the umask."""
    path = Path(path)
    tmp, umask = _temp_beside(path)
    try:
        write(Path(tmp))
        os.chmod(tmp, mode & ~umask)
        try:
            os.link(tmp, path)
            return True
        except FileExistsError:
            return False
        except OSError:
            if os.path.lexists(path):
                return False
            os.replace(tmp, path)
            return True
    finally:
        Path(tmp).unlink(missing_ok=True)


def save(ds: xr.Dataset, path: str | Path) -> Path:
    """Save a Dataset as NetCDF4 (h5netcdf), complex variables split into real and imaginary parts."""
    _check_units(ds)
    out = ds.copy()
    for name in list(out.data_vars):
        if np.iscomplexobj(out[name]):
            var = out[name]
            out[f"{name}_re"] = var.real.assign_attrs(var.attrs, complex_part="real")
            out[f"{name}_im"] = var.imag.assign_attrs(var.attrs, complex_part="imag")
            out = out.drop_vars(name)
    encoding = {v: {"zlib": True, "complevel": 4} for v in out.data_vars if out[v].size > 1000}
    return atomic_write(path, lambda tmp: out.to_netcdf(tmp, engine="h5netcdf", encoding=encoding))


#: bytes a result file may declare: loading reads every variable into memory
MAX_LOAD_BYTES = 8 * 2 ** 30


def load(path: str | Path, field: str = "result") -> xr.Dataset:
    """Load a Dataset saved by :func:`save`, re-joining complex variables. The sizes the file declares
    are checked before anything is read (a header can declare 1e11 samples): over MAX_LOAD_BYTES an
    InputError naming ``field``."""
    with xr.open_dataset(path, engine="h5netcdf") as lazy:
        need = sum(v.size * v.dtype.itemsize for v in lazy.variables.values())
        if need > MAX_LOAD_BYTES:
            raise InputError(field, f"'{Path(path).name}' declares {need / 2 ** 30:.3g} GiB of data; at most "
                             f"{MAX_LOAD_BYTES / 2 ** 30:g} GiB can be loaded")
        ds = lazy.load()
    for name in list(ds.data_vars):
        if name.endswith("_re") and ds[name].attrs.get("complex_part") == "real":
            base = name[:-3]
            im = f"{base}_im"
            if im in ds:
                attrs = {k: v for k, v in ds[name].attrs.items() if k != "complex_part"}
                ds[base] = (ds[name] + 1j * ds[im]).assign_attrs(attrs)
                ds = ds.drop_vars([name, im])
    return ds


def write_summary(summary: dict[str, Any], path: str | Path) -> Path:
    """Write the headline scalars of a study as JSON (NumPy scalars and arrays converted)."""
    def conv(o):                     # NumPy scalars (arrays are lists after finite())
        if isinstance(o, np.generic):
            return o.item()
        raise TypeError(f"not JSON serialisable: {type(o)}")

    def finite(o, key):
        """JSON has no inf or NaN: a headline that is not finite is a defect of the run, named."""
        if isinstance(o, dict):
            return {k: finite(v, f"{key}.{k}" if key else str(k)) for k, v in o.items()}
        if isinstance(o, (list, tuple, np.ndarray)):
            return [finite(v, key) for v in (o.tolist() if isinstance(o, np.ndarray) else o)]
        if isinstance(o, (float, np.floating)) and not math.isfinite(float(o)):
            raise SolverError(f"summary.{key}", f"is {float(o)}: the run gave no finite value for it "
                              "(too few output samples, or a quantity that diverged)")
        return o

    text = json.dumps(finite(summary, ""), indent=2, default=conv, allow_nan=False)
    return atomic_write(path, lambda tmp: tmp.write_text(text + "\n"))


# ------------------------------------------------------------------ whole output folders, atomically
_STAGE = ".{name}.staging-{pid}"
_OLD = ".{name}.previous-{pid}"
MARKER = ".drivetrain-run"     # inside every folder a run makes beside --out: who made it, for what


def out_path(out: str | Path) -> Path:
    """``--out`` as the literal, absolute path it names (``..`` folded; nothing expanded, no glob)."""
    return Path(os.path.abspath(os.fsdecode(out)))


def check_out_dir(out: str | Path) -> Path:
    """Refuse an output folder that cannot work before any computation, and return the folder the run
    publishes into: ``out`` itself, or for a symbolic link the folder it points to (the link is kept).
    Refused: an existing file, a dangling link, the current folder or one of its ancestors, the home
    folder, a mount point (none of them can be exchanged for a new folder in one step), and a place
    where nothing can be created (probed with a temporary folder in its nearest existing ancestor)."""


    given = out
    out = out_path(out)
    if out.is_symlink():
        target = Path(os.path.realpath(out))
        if not target.is_dir():
            raise InputError("out", f"'{given}' is a link to '{target}', which is not a folder")
        out = target
    if out.exists() and not out.is_dir():
        raise InputError("out", f"'{given}' is a file, not a folder")
    cwd = Path(os.path.realpath(os.getcwd()))
    real = Path(os.path.realpath(out))
    if real == cwd or real in cwd.parents:
        raise InputError("out", f"'{given}' is the current folder or contains it; give a folder for the results "
                         "inside it (e.g. --out ./results)")
    if real == Path(os.path.realpath(Path.home())) or (out.exists() and os.path.ismount(out)):
        raise InputError("out", f"'{given}' is the home folder or a mount point; give a folder inside it")
    anc = out.parent
    while not anc.exists() and anc != anc.parent:
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise InputError("out", f"'{anc}' is a file, so '{given}' cannot be created")
    try:
        probe = tempfile.mkdtemp(prefix=".drivetrain-probe-", dir=anc)
        os.rmdir(probe)
    except OSError as exc:
        raise InputError("out", f"cannot create '{given}': {exc.strerror or exc} in '{anc}'") from None
    if out.is_dir() and not os.access(out, os.W_OK | os.X_OK):
        raise InputError("out", f"'{given}' is not writable")
    return out


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one atomic step (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    return fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0


def _start_time(pid: int) -> str | None:
    """When process ``pid`` started (clock ticks since boot, /proc), None if there is no such process:
    a pid alone can be reused by another process after the run died."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None if not _alive(pid) else "?"


def _mark(folder: Path, out: Path, kind: str) -> None:
    pid = os.getpid()
    (folder / MARKER).write_text(json.dumps(dict(pid=pid, start=_start_time(pid), out=str(out), kind=kind)))


def _marked(folder: Path, out: Path) -> dict | None:
    """The marker of a folder a drivetrain run made beside ``out`` (None: not one of ours for ``out``)."""
    try:
        m = json.loads((folder / MARKER).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(m, dict) or m.get("out") != str(out) or m.get("kind") not in ("staging", "previous"):
        return None
    return m


def recover_out_dir(out: str | Path) -> None:
    """Undo what a run killed while publishing may have left beside ``out`` (a folder resolved by
    :func:`check_out_dir`): previous results moved aside with the new ones not yet in place go back;
    staging folders of dead runs are removed. Only folders carrying a marker written by drivetrain for
    this very ``out``, by a process that no longer runs (pid and start time), are touched; the
    candidates are found by exact name, never by a pattern."""
    import shutil

    out = out_path(out)
    parent = out.parent
    if not parent.is_dir():
        return
    prefix = f".{out.name}."
    for p in parent.iterdir():
        name = p.name
        if not name.startswith(prefix) or p.is_symlink() or not p.is_dir():
            continue
        kind, _, pid = name[len(prefix):].rpartition("-")
        if kind not in ("staging", "previous") or not pid.isdigit():
            continue
        m = _marked(p, out)
        if m is None or m.get("kind") != kind or m.get("pid") != int(pid):
            continue
        if _alive(int(pid)) and _start_time(int(pid)) == m.get("start"):
            continue
        if kind == "previous":
            if not out.exists():
                os.replace(p, out)
                (out / MARKER).unlink(missing_ok=True)
        else:
            shutil.rmtree(p, ignore_errors=True)


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def staging_dir(out: str | Path) -> Path:
    """A fresh folder beside ``out`` to write a run's outputs into before :func:`publish`, marked as
    this run's."""
    import shutil

    out = out_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = out.parent / _STAGE.format(name=out.name, pid=os.getpid())
    if stage.exists() and _marked(stage, out) is not None:
        shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir()
    _mark(stage, out, "staging")
    return stage


@contextlib.contextmanager
def staged(out: Path, what: str = "results"):
    """The one transaction of every run's outputs: yields a fresh :func:`staging_dir` beside ``out``
    and :func:`publish`-es it when the block ends normally. A block that fails removes the stage (the
    previous contents of ``out`` stay as they were); a write that fails (disk full, read-only, busy)
    becomes one line, InputError("out")."""
    import shutil

    stage = staging_dir(out)
    try:
        yield stage
        publish(stage, out)
    except OSError as exc:
        shutil.rmtree(stage, ignore_errors=True)
        raise InputError("out", f"cannot write the {what} into '{out}': {exc.strerror or exc}; the previous "
                         f"{what} are intact") from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def publish(stage: Path, out: str | Path) -> Path:
    """Put a complete staging folder in the place of ``out`` in one atomic step: everything in ``out``
    the run did not write (other files, folders) is carried over by hard links first, then the two
    folders are exchanged (renameat2) and the old one removed. Without an atomic exchange the old folder
    is moved aside first (marked) and :func:`recover_out_dir` puts it back if the process dies in between.
    The staging folder keeps its marker until it is in place (a stage left by a death is recognised)."""
    import shutil

    out = out_path(out)
    if out.is_dir():
        for item in out.iterdir():
            target = stage / item.name
            if target.exists() or target.is_symlink() or item.name.endswith(".part") or item.name == MARKER:
                continue
            try:
                if item.is_dir() and not item.is_symlink():
                    shutil.copytree(item, target, copy_function=os.link, symlinks=True)
                else:
                    os.link(item, target, follow_symlinks=False)
            except OSError:      # another file system or no hard links: copy
                if item.is_dir() and not item.is_symlink():
                    shutil.copytree(item, target, symlinks=True)
                else:
                    shutil.copy2(item, target, follow_symlinks=False)
        if _exchange(stage, out):
            (out / MARKER).unlink(missing_ok=True)
            shutil.rmtree(stage, ignore_errors=True)
            return out
        old = out.parent / _OLD.format(name=out.name, pid=os.getpid())
        _mark(out, out, "previous")
        os.replace(out, old)
        os.replace(stage, out)
        (out / MARKER).unlink(missing_ok=True)
        shutil.rmtree(old, ignore_errors=True)
        return out
    os.replace(stage, out)
    (out / MARKER).unlink(missing_ok=True)
    return out
