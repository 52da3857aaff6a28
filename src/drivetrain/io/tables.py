"""Time histories from CSV or TDMS files (a ``time_s`` column, or the waveform properties of LabVIEW's
TDMS channels), checked before a run: required columns present once, numeric, finite, the time
strictly increasing and, where asked, uniform."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError


def table_suffix(path: Path, field: str) -> str:
    """'.csv' or '.tdms' of an existing data file; otherwise a one-line InputError."""
    if not path.is_file():
        raise InputError(field, f"file not found: {path}")
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".tdms"):
        raise InputError(field, f"expected a .csv or .tdms file, got '{path.suffix}'")
    return suffix


def read_tdms_file(path: Path, field: str):
    """The npTDMS file object, or a one-line InputError for a file that is not TDMS."""
    from nptdms import TdmsFile

    try:
        return TdmsFile.read(path)
    except Exception as exc:       # npTDMS raises many types for a malformed file
        raise InputError(field, f"cannot read TDMS {path.name}: {str(exc)[:160]}") from None


def read_csv_columns(path: Path, field: str) -> dict[str, np.ndarray]:
    """{column name: values as floats (NaN where a cell is empty or text)} of a CSV file with a header
    row; a duplicate column name is an error (pandas would silently rename it 'name.1')."""
    import csv

    import pandas as pd

    try:
        with open(path, newline="", encoding="utf-8") as fh:
            header = next(csv.reader(fh), [])
        df = pd.read_csv(path)
    except (UnicodeDecodeError, StopIteration) as exc:
        raise InputError(field, f"cannot read CSV {path.name}: not UTF-8 text ({str(exc)[:80]})") from None
    except Exception as exc:   # pandas raises many types for malformed text
        raise InputError(field, f"cannot read CSV {path.name}: {str(exc)[:160]}") from None
    names = [str(c).strip() for c in header]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(field, f"{path.name}: duplicate columns {', '.join(dup[:4])}")
    if len(names) != len(df.columns):
        raise InputError(field, f"{path.name}: the header has {len(names)} columns, the data {len(df.columns)}")
    return {n: pd.to_numeric(df[c], errors="coerce").to_numpy(float) for n, c in zip(names, df.columns)}


def read_time_table(path: str | Path, columns: list[str], field: str, uniform: bool = True,
                    rtol_step: float = 1e-6) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(time_s, {column: values}) of the required ``columns`` (names as in the file)."""
    path = Path(path)
    suffix = table_suffix(path, field)
    if suffix == ".csv":
        cols = read_csv_columns(path, field)
    else:
        f = read_tdms_file(path, field)
        cols = {}
        for g in f.groups():
            for ch in g.channels():
                if ch.name in cols:
                    raise InputError(field, f"{path.name}: channel '{ch.name}' appears in two groups")
                cols[ch.name] = np.asarray(ch[:], float)
        if "time_s" not in cols and cols:
            ch = next(ch for g in f.groups() for ch in g.channels())
            inc = ch.properties.get("wf_increment")
            if inc is None:
                raise InputError(f"{field}.time_s", f"{path.name}: no time_s channel and no wf_increment property")
            cols["time_s"] = float(ch.properties.get("wf_start_offset", 0.0)) + float(inc) * np.arange(len(ch))
    if "time_s" not in cols:
        raise InputError(f"{field}.time_s", f"{path.name}: missing column")
    t = cols["time_s"]
    if t.size < 4:
        raise InputError(f"{field}.time_s", f"{path.name}: needs at least 4 samples")
    out = {}
    for c in ["time_s"] + list(columns):
        if c not in cols:
            raise InputError(f"{field}.{c}", f"missing column in {path.name}")
        v = cols[c]
        if v.shape != t.shape:
            raise InputError(f"{field}.{c}", f"has {v.size} samples, time_s has {t.size}")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise InputError(f"{field}.{c}", f"{path.name}: row {int(bad[0]) + 2} is empty, text or not finite")
        out[c] = v
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.flatnonzero(dt <= 0)[0])
        raise InputError(f"{field}.time_s", f"must increase strictly: row {k + 3} has {t[k + 1]} after {t[k]}")
    if uniform and np.max(np.abs(dt - dt.mean())) > rtol_step * dt.mean():
        raise InputError(f"{field}.time_s", f"{path.name}: the time step must be uniform "
                         f"(from {dt.min():.6g} to {dt.max():.6g} s)")
    return out.pop("time_s"), out


def write_time_table(path: str | Path, t: np.ndarray, columns: dict[str, np.ndarray]) -> Path:
    """CSV or TDMS (one group ``data``), written atomically."""
    from ..results import atomic_write

    path = Path(path)
    data = {"time_s": np.asarray(t, float), **{k: np.asarray(v, float) for k, v in columns.items()}}
    if path.suffix.lower() == ".csv":
        import pandas as pd

        return atomic_write(path, lambda tmp: pd.DataFrame(data).to_csv(tmp, index=False, float_format="%.12g"))
    if path.suffix.lower() == ".tdms":
        from nptdms import ChannelObject, TdmsWriter

        def write(tmp):
            with TdmsWriter(str(tmp)) as w:
                w.write_segment([ChannelObject("data", k, v) for k, v in data.items()])
        return atomic_write(path, write)
    raise InputError("file", f"expected a .csv or .tdms file, got '{path.suffix}'")
