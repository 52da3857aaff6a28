"""Rig acquisitions (thesis ch. 8): one file per speed step, TDMS as LabVIEW writes it or CSV with a
``time_s`` column, checked before any analysis.

Data contract (README "Rig data"): TDMS channels carry ``wf_increment`` (s), optionally
``wf_start_offset`` (s), and ``unit_string``; the channels of one group share one time base
(same length and increment), groups may differ (encoders counted faster than the torque is
sampled). A CSV file has one time base for all columns; its column names are the channel names and
their units are the contract's. Channels are asked for by logical name (``in_count``, ``out_torque``,
``pole1_radial`` ...) mapped to ``"Group/channel"`` (TDMS) or ``"column"``.

Counter channels are unsigned hardware counters: a position below zero or past 2**bits - 1 wraps
round; :func:`unwrap_counter` restores the continuous count.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..units import si_factor

# logic lines carry levels, not a physical quantity: the unit strings their files use
LOGIC_UNITS = ("", "-", "V", "logic", "bool")
# the quantity of the other channels (their units read by drivetrain.units, converted to SI)
QUANTITY = {"counts": "count", "torque": "torque", "voltage": "voltage"}


@dataclass
class Channel:
    """One channel on its own time base: t (s), values in SI (counts for counters, 0/1 for logic)."""
    name: str
    t: np.ndarray
    values: np.ndarray
    unit: str

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])


def _kind(logical: str) -> str:
    if logical.endswith("_count"):
        return "counts"
    if logical.endswith("_torque"):
        return "torque"
    if logical.startswith("pole"):
        return "voltage"
    return "logic"


def _read_csv(path: Path, field: str) -> dict[str, tuple[np.ndarray, np.ndarray, str | None]]:
    from .tables import read_csv_columns

    cols = read_csv_columns(path, field)
    if "time_s" not in cols:
        raise InputError(f"{field}.time_s", f"{path.name}: missing column")
    t = cols.pop("time_s")
    return {n: (t, v, None) for n, v in cols.items()}


def _read_tdms(path: Path, field: str) -> dict[str, tuple[np.ndarray, np.ndarray, str | None]]:
    from .tables import read_tdms_file

    f = read_tdms_file(path, field)
    out = {}
    for g in f.groups():
        base = None
        for ch in g.channels():
            key = f"{g.name}/{ch.name}"
            n = len(ch)
            inc = ch.properties.get("wf_increment")
            if inc is None:
                raise InputError(f"{field}.{key}", f"{path.name}: no wf_increment property (the sample interval, s)")
            inc = float(inc)
            if not (np.isfinite(inc) and inc > 0):
                raise InputError(f"{field}.{key}", f"{path.name}: wf_increment must be a positive time step, got {inc}")
            t0 = float(ch.properties.get("wf_start_offset", 0.0))
            if base is None:
                base = (ch.name, n, inc, t0)
            elif n != base[1]:
                raise InputError(f"{field}.{key}", f"{path.name}: has {n} samples, {g.name}/{base[0]} has {base[1]}")
            elif abs(inc - base[2]) > 1e-9 * base[2] or abs(t0 - base[3]) > 0.5 * inc:
                raise InputError(f"{field}.{key}", f"{path.name}: sample rate {1 / inc:.6g} Hz or start differs from "
                                 f"{g.name}/{base[0]} ({1 / base[2]:.6g} Hz)")
            unit = ch.properties.get("unit_string")
            t = t0 + inc * np.arange(n)
            out[key] = (t, np.asarray(ch[:]), None if unit is None else str(unit).strip())
    return out


def read_acquisition(path: str | Path, channels: dict[str, str], field: str,
                     optional: tuple[str, ...] = ()) -> dict[str, Channel]:
    """The channels ``{logical: "Group/name" or "name"}`` of one acquisition, checked: present (unless
    listed in ``optional``), numeric, finite, at least 16 samples, time strictly increasing and uniform,
    units declared (TDMS) and of the right kind, converted to SI. Raises :class:`InputError` naming
    the acquisition field and the channel."""
    from .tables import table_suffix

    path = Path(path)
    suffix = table_suffix(path, field)
    raw = _read_csv(path, field) if suffix == ".csv" else _read_tdms(path, field)
    by_name: dict[str, list[str]] = {}
    for key in raw:
        by_name.setdefault(key.split("/")[-1], []).append(key)
    out = {}
    for logical, name in channels.items():
        if suffix == ".csv" and "/" in name:      # a CSV file has no groups: its columns are channel names
            name = name.split("/")[-1]
        if name in raw:
            key = name
        elif "/" not in name and len(by_name.get(name, [])) == 1:
            key = by_name[name][0]
        elif "/" not in name and len(by_name.get(name, [])) > 1:
            raise InputError(f"{field}.{logical}", f"{path.name}: channel '{name}' is in several groups "
                             f"({', '.join(by_name[name])}); name it as 'Group/{name}'")
        else:
            tail = name.split("/")[-1]
            if logical in optional:
                continue
            hint = f" (found in {by_name[tail][0]})" if by_name.get(tail) else ""
            raise InputError(f"{field}.{logical}", f"{path.name}: missing channel '{name}'{hint}")
        t, v, unit = raw[key]
        fname = f"{field}.{logical}"
        try:
            v = np.asarray(v, float)
        except (TypeError, ValueError):
            raise InputError(fname, f"{path.name}: channel '{key}' is not numeric") from None
        if v.ndim != 1 or v.size < 16:
            raise InputError(fname, f"{path.name}: channel '{key}' needs at least 16 samples, has {v.size}")
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise InputError(fname, f"{path.name}: channel '{key}' sample {int(bad[0])} is empty, text or not finite "
                             f"({bad.size} such samples)")
        if not np.all(np.isfinite(t)):
            raise InputError(f"{field}.time_s", f"{path.name}: time has empty or non-finite entries")
        dt = np.diff(t)
        if np.any(dt <= 0):
            k = int(np.flatnonzero(dt <= 0)[0])
            raise InputError(f"{field}.time_s", f"{path.name}: time must increase strictly: sample {k + 1} has "
                             f"{t[k + 1]:.9g} s after {t[k]:.9g} s")
        if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean() + 1e-12:
            raise InputError(f"{field}.time_s", f"{path.name}: the time step must be uniform (from {dt.min():.6g} "
                             f"to {dt.max():.6g} s)")
        kind = _kind(logical)
        if unit is None:        # CSV: the contract's units
            scale = 1.0
            unit = {"counts": "counts", "logic": "", "torque": "N m", "voltage": "V"}[kind]
        elif kind == "logic":
            if unit not in LOGIC_UNITS:
                raise InputError(fname, f"{path.name}: logic channel '{key}' has unit_string '{unit[:20]}', expected "
                                 f"one of {', '.join(repr(u) for u in LOGIC_UNITS if u)} or none")
            scale = 1.0
        else:
            scale = si_factor(unit, QUANTITY[kind], fname, f"{path.name}: channel '{key}' has unit_string")
        if kind == "logic" and not np.all((v == 0) | (v == 1)):
            lo, hi = float(v.min()), float(v.max())
            if lo < -0.5 or hi > 30:
                raise InputError(fname, f"{path.name}: channel '{key}' must be logic levels 0/1 (or 0..5 V), "
                                 f"got {lo:.3g}..{hi:.3g}")
            v = (v > 0.5 * (lo + hi)).astype(float)     # analogue TTL levels -> 0/1 at mid-swing
        if kind == "counts" and np.any(v != np.round(v)):
            raise InputError(fname, f"{path.name}: counter channel '{key}' has non-integer values")
        out[logical] = Channel(key, np.asarray(t, float), v * scale, unit)
    return out


def unwrap_counter(c: np.ndarray, bits: int = 32) -> np.ndarray:
    """Continuous counts (int64) from a ``bits``-wide hardware counter that wraps modulo 2**bits:
    steps are taken as the signed difference modulo 2**bits (an encoder never moves half the counter
    range between two samples); the first value is read as signed (a counter zeroed at the index
    and turned backwards reads 2**bits - k for -k)."""
    m = 1 << bits
    c = np.asarray(c).astype(np.int64) % m
    c0 = int(c[0])
    c0 = c0 - m if c0 >= m // 2 else c0
    d = np.diff(c)
    d = (d + m // 2) % m - m // 2
    return np.concatenate([[c0], c0 + np.cumsum(d)])


def write_acquisition(path: str | Path, groups: dict[str, tuple[float, dict[str, tuple[np.ndarray, str]]]]) -> Path:
    """Write a TDMS acquisition as LabVIEW would: ``{group: (dt, {channel: (values, unit)})}``, each
    channel with wf_increment, wf_start_offset, wf_samples and unit_string; integer arrays keep their
    type (counters as uint32). CSV when the suffix is .csv (one common time base required)."""
    from ..results import atomic_write

    path = Path(path)
    if path.suffix.lower() == ".csv":
        import pandas as pd

        dts = {g: (dt, len(next(iter(chs.values()))[0])) for g, (dt, chs) in groups.items()}
        if len(set(dts.values())) != 1:
            raise InputError("file", "a CSV acquisition needs one time base for all groups")
        dt, n = next(iter(dts.values()))
        data = {"time_s": dt * np.arange(n)}
        for _, chs in groups.values():
            data.update({k: v for k, (v, _) in chs.items()})
        return atomic_write(path, lambda tmp: pd.DataFrame(data).to_csv(tmp, index=False, float_format="%.10g"))
    from nptdms import ChannelObject, GroupObject, RootObject, TdmsWriter

    def write(tmp):
        with TdmsWriter(str(tmp)) as w:
            objs = [RootObject(properties={"name": path.stem})]
            for g, (dt, chs) in groups.items():
                objs.append(GroupObject(g))
                for name, (values, unit) in chs.items():
                    objs.append(ChannelObject(g, name, np.asarray(values), properties={
                        "wf_increment": float(dt), "wf_start_offset": 0.0, "wf_samples": len(values),
                        "unit_string": unit}))
            w.write_segment(objs)
    return atomic_write(path, write)
