"""Labelled results: xarray Dataset helpers (units, inputs, seed, version) and safe NetCDF I/O.

NetCDF has no complex type, so complex variables are stored as ``<name>_re`` / ``<name>_im``.
Files are written to a temporary name in the same folder and renamed into place, so an interrupted
run never leaves a truncated file over a result the user saved earlier.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from . import __version__


def stamp(ds: xr.Dataset, *, study: str, inputs: dict[str, Any], seed: int | None = None) -> xr.Dataset:
    """Attach the provenance attributes every result carries."""
    ds.attrs.update(
        study=study,
        drivetrain_version=__version__,
        created_utc=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        inputs=json.dumps(inputs, sort_keys=True, default=str),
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


def atomic_write(path: str | Path, write) -> Path:
    """Call ``write(tmp_path)`` then move the file over ``path`` in one rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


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


def load(path: str | Path) -> xr.Dataset:
    """Load a Dataset saved by :func:`save`, re-joining complex variables."""
    ds = xr.load_dataset(path, engine="h5netcdf")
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
    def conv(o):
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(f"not JSON serialisable: {type(o)}")

    text = json.dumps(summary, indent=2, default=conv, allow_nan=False)
    return atomic_write(path, lambda tmp: tmp.write_text(text + "\n"))
