"""Declarations of the network's component types: each type names its parameter columns (with unit,
meaning, range and source) and its index columns (with their kind: a body, a first-order state, an input channel,
a discrete-state slot, an energy accumulator, an output record, a guard slot) once, in
:mod:`drivetrain.dct.components` beside its kernel. The column constants the kernels read
(``SP_K``, ``SI_A``, ...) are taken from the declaration by name (:meth:`Component.p_cols`), the
table widths of :mod:`drivetrain.dct.network` come from it, every row a network is built with is
checked against it (:meth:`Component.check_row`: the counts, every index inside its kind's range,
every parameter inside its declared range), and the reference table of docs/components.md is
generated from it (``python -m drivetrain.dct.components``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# kinds of index columns
BODY, STATE, CHANNEL, ZSLOT, ACC, REC, GUARD = "body", "state", "input", "z", "acc", "rec", "guard"
KINDS = (BODY, STATE, CHANNEL, ZSLOT, ACC, REC, GUARD)


@dataclass(frozen=True)
class Param:
    """A parameter column: its name, unit (SI; "1" for a pure number), meaning, the range the kernel's
    law holds in (``ge``/``gt`` lower, ``le``/``lt`` upper bounds; None: unbounded) and the source of the
    law it enters (a thesis equation or section)."""

    name: str
    unit: str
    meaning: str
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    source: str = ""

    def admits(self, v: float) -> bool:
        """Is v inside the declared range?"""
        return bool(np.isfinite(v) and (self.ge is None or v >= self.ge) and (self.gt is None or v > self.gt)
                    and (self.le is None or v <= self.le) and (self.lt is None or v < self.lt))

    @property
    def range(self) -> str:
        """The range as text ("> 0", "[0, 1]", "any")."""
        lo = f">= {self.ge:g}" if self.ge is not None else f"> {self.gt:g}" if self.gt is not None else ""
        hi = f"<= {self.le:g}" if self.le is not None else f"< {self.lt:g}" if self.lt is not None else ""
        return ", ".join(x for x in (lo, hi) if x) or "any"


@dataclass(frozen=True)
class Index:
    """An index column: its name, kind (one of KINDS) and meaning."""

    name: str
    kind: str
    meaning: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"index {self.name}: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")


@dataclass(frozen=True)
class Component:
    """A component type of the network: its kernel's parameter and index columns; ``table``: its rows
    carry a table (a torque map, an engine map) after the declared parameters; ``source``: where its
    laws come from (a parameter's own ``source`` where it differs)."""

    kind: str
    summary: str
    params: tuple[Param, ...]
    index: tuple[Index, ...]
    table: bool = False
    source: str = ""              # the thesis sections and equations of its laws

    @property
    def n_params(self) -> int:
        return len(self.params)

    @property
    def n_index(self) -> int:
        return len(self.index)

    def p_cols(self, *names: str) -> range:
        """The parameter columns, named in their declared order (a mismatch is a defect)."""
        if names != tuple(p.name for p in self.params):
            raise AssertionError(f"{self.kind}: parameter columns {names} are not the declared "
                                 f"{tuple(p.name for p in self.params)}")
        return range(len(names))

    def i_cols(self, *names: str) -> range:
        """The index columns, named in their declared order."""
        if names != tuple(i.name for i in self.index):
            raise AssertionError(f"{self.kind}: index columns {names} are not the declared "
                                 f"{tuple(i.name for i in self.index)}")
        return range(len(names))

    def check_row(self, p, ix, sizes: dict[str, int], offsets: dict[str, int]) -> None:
        """A row of this type against the declaration and the network it is in: the number of
        parameters (at least, for a table type) and of indices, and every index inside its kind's
        range (``sizes``: bodies, states, input channels, z slots, accumulators, records, guards;
        ``offsets``: the first y index of the accumulators). A failure is a defect of the code that
        built the network, reported with the column's name."""
        if len(p) < self.n_params or (len(p) != self.n_params and not self.table):
            raise ValueError(f"{self.kind}: expected {'at least ' if self.table else ''}{self.n_params} "
                             f"parameters ({', '.join(q.name for q in self.params)}), got {len(p)}")
        if len(ix) != self.n_index:
            raise ValueError(f"{self.kind}: expected {self.n_index} indices "
                             f"({', '.join(i.name for i in self.index)}), got {len(ix)}")
        for col, v in zip(self.params, p):
            if not col.admits(float(v)):
                raise ValueError(f"{self.kind}: parameter '{col.name}' is {float(v):g}, outside its range {col.range}"
                                 f" ({col.meaning})")
        for col, v in zip(self.index, ix):
            lo, n = (-1, sizes[CHANNEL]) if col.kind == CHANNEL else (0, sizes[col.kind])
            v = int(v) - offsets.get(col.kind, 0)
            if not lo <= v < n:
                raise ValueError(f"{self.kind}: index '{col.name}' ({col.kind}) is {v}, outside 0..{n - 1}")


def markdown(components: dict[str, Component]) -> str:
    """The reference table of every component type (docs/components.md)."""
    out = ["# Network components", "",
           "The component types of the driveline network (`drivetrain.dct.components`), as each declares",
           "its columns. Generated by `python -m drivetrain.dct.components` (checked by the tests): do not",
           "edit by hand. How to add a type: [extending.md](extending.md).", ""]
    for c in components.values():
        out += [f"## {c.kind}", "", c.summary + (" Its rows carry a table after these parameters." if c.table else ""),
                "", f"Source: {c.source}.", "", "| parameter | unit | range | meaning |", "|---|---|---|---|"]
        out += [f"| `{p.name}` | {p.unit} | {p.range} | {p.meaning}{f' ({p.source})' if p.source else ''} |"
                for p in c.params]
        out += ["", "| index | kind | meaning |", "|---|---|---|"]
        out += [f"| `{i.name}` | {i.kind} | {i.meaning} |" for i in c.index]
        out.append("")
    return "\n".join(out)
