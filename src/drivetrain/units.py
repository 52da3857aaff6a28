"""Unit strings read from data files (rig acquisitions, FRF files, torque maps), parsed by pint: a
declared unit of the right dimension is converted to SI, anything pint does not know or of another
dimension is refused in one line. The code itself works in SI and declares its outputs' units.
"""
from __future__ import annotations

import functools
import re

from .errors import InputError

# the SI unit of each kind of quantity a data file may carry
SI = {"torque": "N m", "voltage": "V", "acceleration": "m/s^2", "force": "N", "angle": "rad", "count": "counts"}

# engineering spellings pint reads otherwise ("Nm" would be a nanometre-like unit, "s2" undefined)
_SPELLINGS = [(re.compile(r"(?<![A-Za-z])([kmM]?)Nm(?![A-Za-z])"), r"\1N m"),
              (re.compile(r"(?<=/)s2(?![0-9])"), "s^2"), (re.compile(r"s-2(?![0-9])"), "s^-2")]


@functools.lru_cache(maxsize=1)
def _registry():
    import pint

    return pint.UnitRegistry()


@functools.lru_cache(maxsize=256)
def _factor(unit: str, kind: str) -> float | str:
    """Factor to SI, or the reason the unit is refused (cached: a file repeats its units)."""
    import pint

    text = unit.strip()
    for pat, rep in _SPELLINGS:
        text = pat.sub(rep, text)
    ureg = _registry()
    try:
        q = ureg.Quantity(1.0, text) if text not in ("", "-") else ureg.Quantity(1.0)
        return float(q.to(SI[kind]).magnitude)
    except pint.DimensionalityError:
        return f"which is not a unit of {kind}"
    except (pint.UndefinedUnitError, pint.errors.DefinitionSyntaxError, AttributeError, TypeError, ValueError,
            AssertionError):
        return "which is not a unit pint knows"


def si_factor(unit: str, kind: str, field: str, where: str) -> float:
    """The factor that turns values in ``unit`` (as a data file declares it) into the SI unit of
    ``kind`` (:data:`SI`); an unknown unit or one of another dimension raises InputError(field):
    "<where> '<unit>', which is not a unit of <kind> (expected ...)", ``where`` naming the file, the
    channel and the property (e.g. "a.tdms: channel 'in_torque' has unit_string")."""
    if kind not in SI:
        raise ValueError(f"unknown kind {kind!r}")
    got = _factor(str(unit), kind)
    if isinstance(got, str):
        raise InputError(field, f"{where} '{str(unit)[:20]}', {got} (expected {SI[kind]} or a multiple of it)")
    return got
