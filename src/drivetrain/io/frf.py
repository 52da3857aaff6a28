"""FRF sets: inertances between bearing forces and the acceleration of a point of the gearbox housing
(thesis §3.4.1, Eq. 3.8: A_jk(w) = a_j(w) / F_k(w)), read and written as UFF data-set 58 or CSV.

A set holds A[r, b, d, f]: the acceleration of the measurement point in direction r (x, y, z) per unit
force on bearing b (A..H) in direction d (x, y, z), at the frequencies f (Hz, uniform from 0 Hz), in
(m/s^2)/N.

UFF58 (pyuff; ASCII or binary, double precision): one record per pair, function type 4 (FRF),
``rsp_node``/``rsp_dir`` the measurement point and the acceleration direction (1, 2, 3 = +X, +Y, +Z;
a negative direction flips the sign), ``ref_node``/``ref_dir`` the bearing's node and the force
direction, ordinate acceleration (specific data type 12, m/s^2) over excitation force (13, N), an
even abscissa from 0 Hz. The bearing nodes come from the config (``nodes = {A = 11, ..., H = 18}``).
The UFF header keeps the frequency increment to 6 significant digits: use increments like 0.5 Hz.

CSV: a column ``frequency_Hz`` and, per pair, ``a<r>_F<b><d>_re`` and ``a<r>_F<b><d>_im`` (for example
``ax_FAx_re``): 72 pairs, 144 columns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..units import si_factor
from ..results import atomic_write

DIRS = ("x", "y", "z")
BEARINGS = tuple("ABCDEFGH")
FUNC_FRF = 4
SPEC_ACCELERATION, SPEC_FORCE, SPEC_FREQUENCY = 12, 13, 18


#: (m/s^2)/N: |A| = 1/m for a free mass m, so 1e6 is a 1 mg structure; a housing is far below it
MAX_INERTANCE = 1e6


@dataclass
class FRFSet:
    """Inertances A (3, n_bearings, 3, n_f) complex, (m/s^2)/N, at ``frequency`` (Hz, uniform from 0)."""

    frequency: np.ndarray
    A: np.ndarray
    bearings: tuple[str, ...] = BEARINGS
    response_node: int = 1
    nodes: dict[str, int] | None = None
    source: str = ""

    def __post_init__(self):
        f = np.asarray(self.frequency, float)
        self.frequency = f
        self.A = np.asarray(self.A, complex)
        if f.ndim != 1 or f.size < 3:
            raise InputError("frf.frequency", "needs at least 3 frequency lines")
        if f[0] != 0.0:
            raise InputError("frf.frequency", f"must start at 0 Hz, starts at {f[0]:g} Hz")
        df = np.diff(f)
        if not np.all(np.isfinite(f)) or df[0] <= 0 or np.max(np.abs(df - df[0])) > 1e-6 * df[0] + 1e-9:
            raise InputError("frf.frequency", "must be uniformly spaced and increasing")
        if self.A.shape != (3, len(self.bearings), 3, f.size):
            raise InputError("frf", f"expected inertances of shape (3, {len(self.bearings)}, 3, {f.size}), "
                             f"got {self.A.shape}")
        if not np.all(np.isfinite(self.A)):
            raise InputError("frf", "inertances contain NaN or infinite values")
        peak = float(np.max(np.abs(self.A)))
        if peak > MAX_INERTANCE:
            raise InputError("frf", f"an inertance of {peak:.3g} (m/s^2)/N: at most {MAX_INERTANCE:.0e} (a free 1 g mass "
                             "has 1e3; larger values are a unit or file error)")
        if self.nodes is None:
            self.nodes = {b: 11 + i for i, b in enumerate(self.bearings)}

    @property
    def df(self) -> float:
        return float(self.frequency[1] - self.frequency[0])

    @property
    def f_max(self) -> float:
        return float(self.frequency[-1])

    def pair(self, r: str, b: str, d: str) -> np.ndarray:
        return self.A[DIRS.index(r), self.bearings.index(b), DIRS.index(d)]


# --------------------------------------------------------------------------- UFF58
def write_uff(path: str | Path, frf: FRFSet, binary: bool = False) -> Path:
    """Write the 72 inertances as UFF58 records (atomically: an interrupted write leaves no file)."""
    import pyuff

    path = Path(path)
    sets = []
    for ir, r in enumerate(DIRS):
        for ib, b in enumerate(frf.bearings):
            for idr, d in enumerate(DIRS):
                sets.append(pyuff.prepare_58(
                    binary=int(binary), func_type=FUNC_FRF, rsp_node=frf.response_node, rsp_dir=ir + 1,
                    ref_node=frf.nodes[b], ref_dir=idr + 1, data=frf.A[ir, ib, idr], x=frf.frequency,
                    id1=f"inertance a{r}/F{b}{d}", id2=frf.source[:80] or "drivetrain", rsp_ent_name="point",
                    ref_ent_name=f"bearing{b}", abscissa_spacing=1, abscissa_spec_data_type=SPEC_FREQUENCY,
                    ordinate_spec_data_type=SPEC_ACCELERATION, orddenom_spec_data_type=SPEC_FORCE,
                    abscissa_axis_units_lab="Hz", ordinate_axis_units_lab="m/s^2", orddenom_axis_units_lab="N"))

    def write(tmp):
        Path(tmp).unlink(missing_ok=True)
        # pyuff 2.5's "overwrite" mode puts a stray delimiter before a binary first record: append to
        # the new empty file instead
        pyuff.UFF(str(tmp)).write_sets(sets, mode="add")
    return atomic_write(path, write)


def read_uff(path: str | Path, nodes: dict[str, int], response_node: int, field: str = "frf.file") -> FRFSet:
    """Read an FRF set from UFF58 records (ASCII or binary): every pair must be present once, with
    function type 4, acceleration over force in m/s^2/N and the same uniform frequency axis from 0 Hz."""
    import pyuff

    path = Path(path)
    if not path.is_file():
        raise InputError(field, f"file not found: {path}")
    try:
        uf = pyuff.UFF(str(path))
        types = list(uf.get_set_types())
        idx = [i for i, t in enumerate(types) if int(t) == 58]
        records = uf.read_sets(idx) if idx else []
    except Exception as exc:   # pyuff raises many types on malformed files
        raise InputError(field, f"cannot read UFF file {path.name}: {str(exc)[:160]}") from None
    if isinstance(records, dict):
        records = [records]
    if not records:
        raise InputError(field, f"{path.name} holds no data-set 58 (found types {sorted(set(int(t) for t in types))})")
    by_node = {n: b for b, n in nodes.items()}
    if len(by_node) != len(nodes):
        raise InputError("frf.nodes", "two bearings share a node number")
    A = None
    freq = None
    seen: dict[tuple[int, int, int], int] = {}
    for k, rec in enumerate(records):
        name = f"{path.name} record {k + 1} (rsp {rec.get('rsp_node')}:{rec.get('rsp_dir')}, " \
               f"ref {rec.get('ref_node')}:{rec.get('ref_dir')})"
        if int(rec.get("func_type", -1)) != FUNC_FRF:
            raise InputError(field, f"{name}: function type {rec.get('func_type')}, expected 4 (FRF)")
        if int(rec.get("rsp_node", -1)) != response_node:
            continue                                          # another response point: not ours
        ref = int(rec.get("ref_node", -1))
        if ref not in by_node:
            continue                                          # a node that is not one of our bearings
        rdir, fdir = int(rec.get("rsp_dir", 0)), int(rec.get("ref_dir", 0))
        if abs(rdir) not in (1, 2, 3) or abs(fdir) not in (1, 2, 3):
            raise InputError(field, f"{name}: directions must be 1, 2, 3 (+X, +Y, +Z) or their negatives")
        scale = _to_si(rec, name, field)
        x = np.asarray(rec["x"], float)
        data = np.asarray(rec["data"])
        if not np.iscomplexobj(data):
            raise InputError(field, f"{name}: FRF data must be complex")
        if freq is None:
            freq = x
            A = np.full((3, len(nodes), 3, x.size), np.nan, complex)
        elif x.size != freq.size or np.max(np.abs(x - freq)) > 1e-6 * max(freq[-1], 1.0):
            raise InputError(field, f"{name}: its frequency axis ({x.size} lines to {x[-1]:g} Hz) differs from "
                             f"the first record's ({freq.size} lines to {freq[-1]:g} Hz)")
        key = (abs(rdir), ref, abs(fdir))
        if key in seen:
            raise InputError(field, f"{name}: the pair is given twice (also record {seen[key] + 1})")
        seen[key] = k
        b = list(nodes).index(by_node[ref])
        A[abs(rdir) - 1, b, abs(fdir) - 1] = data * (scale * math.copysign(1.0, rdir) * math.copysign(1.0, fdir))
    if A is None:
        raise InputError(field, f"{path.name}: no record for response node {response_node} and bearing nodes "
                         f"{sorted(nodes.values())}")
    missing = [f"a{DIRS[r]}/F{b}{DIRS[d]}" for r in range(3) for i, b in enumerate(nodes) for d in range(3)
               if np.isnan(A[r, i, d, 0].real)]
    if missing:
        raise InputError(field, f"{path.name}: {len(missing)} pairs missing, e.g. {', '.join(missing[:4])}")
    return FRFSet(freq, A, tuple(nodes), response_node, dict(nodes), source=str(path))


def _to_si(rec: dict, name: str, field: str) -> float:
    """The record must be an inertance (data types 12/13: acceleration over force); its declared axis
    units (pint, :mod:`drivetrain.units`; none or 'NONE': SI) give the factor to (m/s^2)/N."""
    o, d = int(rec.get("ordinate_spec_data_type", 0)), int(rec.get("orddenom_spec_data_type", 0))
    if (o, d) != (SPEC_ACCELERATION, SPEC_FORCE):
        raise InputError(field, f"{name}: ordinate/denominator data types {o}/{d}, expected 12/13 "
                         "(acceleration over excitation force: an inertance)")
    scale = 1.0
    for key, kind, power in (("ordinate_axis_units_lab", "acceleration", 1), ("orddenom_axis_units_lab", "force", -1)):
        lab = str(rec.get(key, "NONE")).strip()
        if lab and lab.upper() != "NONE":
            scale *= si_factor(lab, kind, field, f"{name}: {key} is") ** power
    return scale


# --------------------------------------------------------------------------- CSV
def column(r: str, b: str, d: str) -> str:
    return f"a{r}_F{b}{d}"


def write_csv(path: str | Path, frf: FRFSet) -> Path:
    import pandas as pd

    data = {"frequency_Hz": frf.frequency}
    for ir, r in enumerate(DIRS):
        for ib, b in enumerate(frf.bearings):
            for idr, d in enumerate(DIRS):
                data[f"{column(r, b, d)}_re"] = frf.A[ir, ib, idr].real
                data[f"{column(r, b, d)}_im"] = frf.A[ir, ib, idr].imag
    df = pd.DataFrame(data)
    return atomic_write(path, lambda tmp: df.to_csv(tmp, index=False, float_format="%.17g"))


def read_csv(path: str | Path, bearings: tuple[str, ...] = BEARINGS, field: str = "frf.file") -> FRFSet:
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise InputError(field, f"file not found: {path}")
    try:
        df = pd.read_csv(path)
    except Exception as exc:
        raise InputError(field, f"cannot read CSV {path.name}: {str(exc)[:160]}") from None
    cols = {c.strip(): c for c in df.columns}
    if "frequency_Hz" not in cols:
        raise InputError(field, f"{path.name}: no frequency_Hz column")
    f = pd.to_numeric(df[cols["frequency_Hz"]], errors="coerce").to_numpy(float)
    A = np.empty((3, len(bearings), 3, f.size), complex)
    for ir, r in enumerate(DIRS):
        for ib, b in enumerate(bearings):
            for idr, d in enumerate(DIRS):
                c = column(r, b, d)
                for part in ("re", "im"):
                    if f"{c}_{part}" not in cols:
                        raise InputError(field, f"{path.name}: missing column {c}_{part}")
                re = pd.to_numeric(df[cols[f"{c}_re"]], errors="coerce").to_numpy(float)
                im = pd.to_numeric(df[cols[f"{c}_im"]], errors="coerce").to_numpy(float)
                if not (np.all(np.isfinite(re)) and np.all(np.isfinite(im))):
                    raise InputError(field, f"{path.name}: column {c} has empty, text or non-finite cells")
                A[ir, ib, idr] = re + 1j * im
    return FRFSet(f, A, tuple(bearings), source=str(path))


def read_frf(path: str | Path, nodes: dict[str, int], response_node: int, field: str = "frf.file") -> FRFSet:
    """UFF (.uff, .unv) or CSV by the file suffix."""
    p = Path(path)
    if p.suffix.lower() in (".uff", ".unv"):
        return read_uff(p, nodes, response_node, field)
    if p.suffix.lower() == ".csv":
        return read_csv(p, tuple(nodes), field)
    raise InputError(field, f"expected a .uff, .unv or .csv file, got '{p.suffix}'")
