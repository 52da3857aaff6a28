"""What loading accepts, the build accepts: every numeric field of a dct config, set in turn to each of
its declared bounds (ge/le, or just inside gt/lt), either is refused at load or builds a network whose
every row lies inside the ranges its component declares (dct.declaration: Component.check_row). A
config field whose bounds are looser than the law it feeds fails here, naming the field."""
import copy
import types
import typing
from pathlib import Path

import pytest
from pydantic import BaseModel

from drivetrain.config import read_toml, validate
from drivetrain.dct.config import DCTStudy
from drivetrain.dct.driveline import build
from drivetrain.dct.model import build_params, manoeuvre_of
from drivetrain.errors import InputError

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def numeric_fields(model: type[BaseModel], data, path=()):
    """(path, type, bounds) of every float or int field of ``model``, through nested models and the
    entries of dict tables present in ``data`` (the example's layout gears and shafts)."""
    for name, f in model.model_fields.items():
        ann = f.annotation
        sub = data.get(name, {}) if isinstance(data, dict) else {}
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from numeric_fields(ann, sub, path + (name,))
            continue
        if typing.get_origin(ann) is dict:
            value = typing.get_args(ann)[1]
            if isinstance(value, type) and issubclass(value, BaseModel):
                for key in sub:
                    yield from numeric_fields(value, sub[key], path + (name, key))
            continue
        if typing.get_origin(ann) in (typing.Union, types.UnionType):
            args = [a for a in typing.get_args(ann) if a is not type(None)]
            ann = args[0] if len(args) == 1 else None
        if ann in (float, int):
            bounds = {type(m).__name__.lower(): getattr(m, type(m).__name__.lower()) for m in f.metadata
                      if type(m).__name__ in ("Ge", "Gt", "Le", "Lt")}
            yield path + (name,), ann, bounds


def at_bounds(kind, b: dict) -> list:
    step = (lambda x: 1) if kind is int else (lambda x: max(1e-9, abs(x) * 1e-6))
    return ([b["ge"]] if "ge" in b else []) + ([b["gt"] + step(b["gt"])] if "gt" in b else []) + \
           ([b["le"]] if "le" in b else []) + ([b["lt"] - step(b["lt"])] if "lt" in b else [])


@pytest.mark.parametrize("example", ["dct_sedan.toml", "dct_wet6.toml"])
def test_every_config_bound_that_loads_also_builds(example):
    base = read_toml(EXAMPLES / example)
    fields = list(numeric_fields(DCTStudy, base))
    assert len(fields) > 120                     # the walk reaches the nested tables and the layout's gears
    built, bad = 0, []
    for path, kind, b in fields:
        for v in at_bounds(kind, b):
            d = copy.deepcopy(base)
            node = d
            for k in path[:-1]:
                node = node.setdefault(k, {})
            node[path[-1]] = kind(v)
            try:
                cfg = validate(DCTStudy, d)
            except InputError:
                continue                             # refused at load: fine
            try:
                p = build_params(cfg)
                inputs, actions, c_lock, _ = manoeuvre_of(cfg, p)
                build(p, inputs, actions, c_lock).net.model()
                built += 1
            except Exception as e:                   # noqa: BLE001 - any failure after a clean load is the defect
                bad.append(f"{'.'.join(path)} = {v:g}: {type(e).__name__}: {e}")
    assert not bad, "\n".join(bad)
    assert built > 150
