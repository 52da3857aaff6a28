"""TOML configuration -> validated pydantic models, with one error formatter for every study.

Every study config is a TOML file with a top-level ``study = "<name>"`` key. Validation errors are
turned into :class:`drivetrain.errors.InputError` naming the dotted field path, so the CLI can print
``error: <field>: <message>`` and exit 2.
"""
from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, ValidationInfo

from .errors import InputError

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """Base of all config models: unknown keys are errors (a typo must not be silently ignored); types
    are strict (no text-to-number coercion, booleans are not numbers, an integer field takes an
    integer, a float field an integer or a float); every float is finite (pydantic's
    ``allow_inf_nan=False``). Configs are validated from their JSON form (:func:`validate`), in which
    TOML arrays are valid tuples."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


# limits of what any config value may be, before the models' own bounds (hostile or broken input)
MAX_DEPTH = 16
MAX_ITEMS = 100_000
MAX_TEXT = 4_096
MAX_MAGNITUDE = 1e15
MAX_INT = 2 ** 53
MIN_MAGNITUDE = 1e-15    # no SI quantity of a drivetrain config is smaller (a 1e-308 is a typo or an attack)


def dataclass_model(name: str, dc: type, prefix: str, module: str) -> type[StrictModel]:
    """A config model with the fields and defaults of a parameter dataclass; loading runs the
    dataclass's own checks (its ``__post_init__``, and the upper bounds of its ``UPPER`` table), and
    ``.build()`` returns the dataclass. Its errors
    name fields as ``<prefix>.<field>``; the prefix is taken off (the config path is added by pydantic).
    ``module``: the module that binds the model to ``name`` (so that it pickles to pool workers)."""
    import dataclasses

    from pydantic import create_model, model_validator

    class Base(StrictModel):
        def build(self):
            try:
                return dc(**self.model_dump())
            except InputError as exc:
                raise InputError(exc.field.removeprefix(f"{prefix}."), exc.message) from None

        @model_validator(mode="after")
        def _check(self):
            self.build()
            return self

    types = {"float": float, "int": int, "bool": bool, "str": str, float: float, int: int, bool: bool, str: str}
    upper = getattr(dc, "UPPER", {})        # {field: largest accepted value}, with its rationale in dc
    fields = {f.name: (types[f.type], Field(f.default, le=upper.get(f.name))) for f in dataclasses.fields(dc)}
    model = create_model(name, __base__=Base, __module__=module, **fields)
    model.__dataclass_source__ = dc           # where the checks live (tests/field_bounds.py lists them)
    return model


def _screen(value: Any, field: str = "config", depth: int = 0) -> None:
    """Refuse values no config may hold, naming the field: nesting deeper than MAX_DEPTH, arrays longer
    than MAX_ITEMS, text longer than MAX_TEXT, NaN or infinite numbers, magnitudes beyond
    MAX_MAGNITUDE (integers beyond 2**53) or non-zero below MIN_MAGNITUDE, TOML dates and times,
    control characters in text."""
    import datetime as _dt
    import math

    if depth > MAX_DEPTH:
        raise InputError(field, f"nested more than {MAX_DEPTH} levels deep")
    if isinstance(value, dict):
        for k, v in value.items():
            _screen(v, f"{field}.{k}" if field != "config" else str(k), depth + 1)
    elif isinstance(value, list):
        if len(value) > MAX_ITEMS:
            raise InputError(field, f"has {len(value)} items, at most {MAX_ITEMS}")
        for i, v in enumerate(value):
            _screen(v, f"{field}[{i}]", depth + 1)
    elif isinstance(value, bool):
        return
    elif isinstance(value, int):
        if abs(value) > MAX_INT:
            raise InputError(field, f"integer {str(value)[:24]}... is out of range (|n| <= 2**53)")
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(field, f"must be a finite number, got {value}")
        if abs(value) > MAX_MAGNITUDE:
            raise InputError(field, f"{value:.3g} is out of range (|x| <= {MAX_MAGNITUDE:g})")
        if 0 < abs(value) < MIN_MAGNITUDE:
            raise InputError(field, f"{value:.3g} is below the smallest meaningful magnitude {MIN_MAGNITUDE:g}")
    elif isinstance(value, str):
        if len(value) > MAX_TEXT:
            raise InputError(field, f"text of {len(value)} characters, at most {MAX_TEXT}")
        bad = next((c for c in value if (ord(c) < 32 and c not in "\t") or 0x202a <= ord(c) <= 0x202e
                    or ord(c) == 0x7f), None)
        if bad is not None:
            raise InputError(field, f"contains the control character U+{ord(bad):04X}")
    elif isinstance(value, (_dt.date, _dt.time)):
        raise InputError(field, "dates and times are not config values here (quote it if it is text)")


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax problems into :class:`InputError`."""
    p = Path(path)
    if not p.is_file():
        raise InputError("config", f"file '{p}' does not exist")
    try:
        with p.open("rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise InputError("config", f"cannot read '{p}': {exc.strerror or exc}") from None
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]                                  # a UTF-8 byte-order mark, as Windows editors write
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError("config", f"'{p}' is not UTF-8 text (byte {exc.start}); save it as UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError("config", f"'{p}' is not valid TOML: {str(exc)[:200]}") from None
    except RecursionError:
        raise InputError("config", f"'{p}' nests arrays or tables too deeply") from None


def _loc_to_field(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts[-1:] = [f"{parts[-1]}[{item}]"] if parts else [f"[{item}]"]
        else:
            parts.append(str(item))
    return ".".join(parts) or "config"


# fields that were replaced, by their old name or dotted path: what a config that still has one is told
_VARIANTS = ("[variants]: named overrides of dotted config paths, e.g. [variants.heavy] scale = "
             "{ \"layout.gears.2.inertia\" = 1.07 } (docs/variants.md)")
RENAMED = {
    "ratio_cutoff_Hz": "ratio_max_order (ring orders, default 72): the rig ratio's low-pass now follows the speed",
    "batch": _VARIANTS,
    "sensitivity": _VARIANTS.replace("layout.gears.2.inertia", "forces.dct.layout.gears.2.inertia"),
    "controller.variants": "controller.gains (one controller) and " + _VARIANTS.replace(
        "scale = { \"layout.gears.2.inertia\" = 1.07 }", "set = { \"controller.gains\" = [5.0, 2.0, 0.0] }"),
}


def format_validation_error(exc: ValidationError) -> InputError:
    """First error of a pydantic ValidationError as an InputError(field, message)."""
    errors = exc.errors(include_url=False)
    err = errors[0]

    def plain(loc):     # without pydantic's tags of union branches and validators
        return tuple(x for x in loc if not (isinstance(x, str) and (x.startswith(("function-", "literal[", "constrained-"))
                                                                    or x in ("float", "int", "str", "bool", "list",
                                                                             "tuple", "dict", "none", "json-or-python[json=float,python=float]"))))

    loc = plain(err.get("loc", ()))
    alternatives = [e for e in errors if plain(e.get("loc", ())) == loc and e is not err]
    if alternatives and not isinstance((err.get("ctx") or {}).get("error"), InputError):
        # a union (e.g. '1010' or a permeability): every branch's complaint, in one line
        msgs = list(dict.fromkeys(str(e.get("msg", "")) for e in [err, *alternatives]))
        return InputError(_loc_to_field(loc), " or ".join(m[0].lower() + m[1:] if i else m for i, m in enumerate(msgs)))
    inner = (err.get("ctx") or {}).get("error")
    if isinstance(inner, InputError):  # raised by a model validator: it already names its field
        field = inner.field if not loc else f"{_loc_to_field(loc)}.{inner.field}"
        return InputError(field, inner.message)
    msg = str(err.get("msg", "invalid value"))
    # pydantic prefixes messages of custom validators with "Value error, "
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
    if err.get("type") == "extra_forbidden":
        name = ".".join(str(x) for x in loc[-2:]) if len(loc) > 1 and ".".join(str(x) for x in loc[-2:]) in RENAMED \
            else (loc[-1] if loc else "")
        msg = f"was replaced by {RENAMED[name]}" if name in RENAMED else "unknown field (check the spelling)"
    if err.get("type") == "missing":
        msg = "required field is missing"
    return InputError(_loc_to_field(loc), msg)


def _resolve_path(value: str, info: ValidationInfo) -> str:
    base = (info.context or {}).get("base_dir")
    p = Path(value).expanduser()
    return str(p if p.is_absolute() or base is None else Path(base) / p)


ConfigPath = Annotated[str, AfterValidator(_resolve_path)]
"""A file path in a config: relative paths are read from the config file's folder."""


def _existing_file(value: str) -> str:
    if not Path(value).is_file():
        raise InputError("file", f"not found: {value[-200:]}")
    return value


InputPath = Annotated[str, AfterValidator(_resolve_path), AfterValidator(_existing_file)]
"""A file the run reads: as ConfigPath, and it must exist when the config is loaded."""


def _output_name(value: str) -> str:
    """A file a run writes: a relative path that stays inside the output folder (no absolute path, no
    '..', no drive, no home, no empty part), kept as given (the run joins it to its output folder)."""
    from pathlib import PurePosixPath, PureWindowsPath

    v = value.replace("\\", "/")
    p = PurePosixPath(v)
    if (not v.strip() or p.is_absolute() or PureWindowsPath(value).drive or v.startswith("~")
            or any(part in ("..", "") for part in v.split("/")) or "\x00" in v):
        raise InputError("file", f"must be a file name or a relative path inside the output folder (--out), "
                         f"got {value[-120:]!r}")
    return str(p)


OutputName = Annotated[str, AfterValidator(_output_name)]
"""A file the run writes: a name or relative path inside --out (nothing is ever written outside it)."""


def validate(model: type[M], data: dict[str, Any], base_dir: str | Path | None = None) -> M:
    """Validate a mapping against a model; raise InputError with the dotted field path on failure.
    ``base_dir``: the folder relative paths in the config are read from (the config file's). A study
    config's ``[variants]`` are all validated too; the config as written is returned
    (:func:`load_variants` returns every variant)."""
    if not isinstance(data, dict):
        raise InputError("config", f"expected a table of settings, got {type(data).__name__}")
    if "variants" in data and "study" in model.model_fields:
        # a study config with [variants]: every variant is checked now; the config as written is
        # returned (expand_variants gives them all)
        return _expand(model, data, base_dir)[0]
    _screen(data)
    try:
        return model.model_validate_json(json.dumps(data),
                                         context={"base_dir": None if base_dir is None else str(base_dir)})
    except ValidationError as exc:
        raise format_validation_error(exc) from None


def load_config(path: str | Path, model: type[M]) -> M:
    """Read and validate a TOML config file (relative paths in it are taken from its folder); of a
    config with ``[variants]`` the config as written, every variant checked
    (:func:`load_variants` returns them all)."""
    return validate(model, read_toml(path), base_dir=Path(path).resolve().parent)


def dumps_toml(data: dict[str, Any]) -> str:
    """A mapping of TOML-representable values as TOML text (tomli-w): the inverse of
    :func:`read_toml` for configs the code writes. None values (unset optional fields) are left out."""
    import tomli_w

    def drop_none(v):
        if isinstance(v, dict):
            return {k: drop_none(x) for k, x in v.items() if x is not None}
        if isinstance(v, (list, tuple)):
            return [drop_none(x) for x in v]
        return v

    return tomli_w.dumps(drop_none(data))


# --------------------------------------------------------------------------- [variants]
# A study config's [variants] table: named overrides of dotted config paths, each variant the whole
# config with its overrides applied, validated like any config (docs/variants.md); drivetrain.variants
# runs them and joins their results.
Value = float | int | bool | str | list[float] | list[list[float]] | list[str]


class VariantOverride(StrictModel):
    """One variant: ``scale`` multiplies numbers, ``set`` replaces values, each at a dotted config
    path (``layout.gears.2.inertia``, ``design.th_pm_s_mm``, ``forces.dct.layout.gears.2.inertia``)."""

    scale: dict[str, float] = Field(default_factory=dict, max_length=100)
    set: dict[str, Value] = Field(default_factory=dict, max_length=100)


MAX_VARIANTS = 200


def parse_variants(table: Any) -> dict[str, "VariantOverride"]:
    """The ``[variants]`` table as {name: Override}, refusing what is not one."""
    if not isinstance(table, dict) or not table:
        raise InputError("variants", "must be a table of named variants, e.g. [variants.heavy] "
                         "scale = { \"layout.gears.2.inertia\" = 1.07 }")
    if len(table) > MAX_VARIANTS:
        raise InputError("variants", f"{len(table)} variants, at most {MAX_VARIANTS}")
    out = {}
    for name, entry in table.items():
        if not 1 <= len(name) <= 80:
            raise InputError("variants", f"a variant name has 1-80 characters, got {name[:40]!r}")
        if not isinstance(entry, dict):
            raise InputError(f"variants.{name}", "must be a table with scale and/or set, e.g. "
                             f"[variants.{name}] scale = {{ \"path.to.value\" = 1.1 }}")
        try:
            out[name] = validate(VariantOverride, entry)
        except InputError as exc:
            raise InputError(f"variants.{name}.{exc.field}", exc.message) from None
    return out


def _apply_override(d: dict, path: str, how: str, value, field: str) -> None:
    """Scale (``how`` = "scale") or set the value at a dotted path of a config dict, in place; a number
    in the path indexes an array of tables (``model.elements.2.value``)."""
    keys = path.split(".")
    node: Any = d
    for i, k in enumerate(keys):
        if isinstance(node, list) and k.isdigit() and int(k) < len(node):
            key: Any = int(k)
        elif isinstance(node, dict) and k in node:
            key = k
        else:
            raise InputError(field, f"'{path}' is not a config value (no '{k}')")
        if i < len(keys) - 1:
            node = node[key]
            if node is None:
                raise InputError(field, f"'{path}' is not a config value ('{k}' is not set in this config)")
    old = node[key]
    if how == "scale":
        if isinstance(old, bool) or not isinstance(old, (int, float)):
            raise InputError(field, f"'{path}' is not a number (scale multiplies numbers; use set)")
        new = old * value
        node[key] = int(round(new)) if isinstance(old, int) and float(new).is_integer() else new
    else:
        if isinstance(old, dict):
            raise InputError(field, f"'{path}' is a table; set its values one by one")
        node[key] = value


def load_variants(path, model) -> list[tuple[str, Any]]:
    """[(name, validated config)] of a TOML config file, one per variant (("nominal", config) without
    a ``[variants]`` table); relative paths are read from the file's folder."""
    return expand_variants(model, read_toml(path), base_dir=Path(path).resolve().parent)


def expand_variants(model, data: dict[str, Any], base_dir=None) -> list[tuple[str, Any]]:
    """[(name, validated config)] of a config dict: one ("nominal", config) without ``[variants]``.
    Each variant starts from the base config with every default filled in (``variant_base()`` when the
    model defines one, else its JSON dump), so any field can be overridden, given or not."""
    return _expand(model, data, base_dir)[1]


def _expand(model, data: dict[str, Any], base_dir) -> tuple[Any, list[tuple[str, Any]]]:
    """(the config as written, its variants) of :func:`expand_variants`."""
    data = dict(data)
    table = data.pop("variants", None)
    base = validate(model, data, base_dir=base_dir)
    if table is None:
        return base, [("nominal", base)]
    full = base.variant_base() if hasattr(base, "variant_base") else base.model_dump(mode="json")
    out = []
    for name, ov in parse_variants(table).items():
        d = json.loads(json.dumps(full))
        for how in ("scale", "set"):
            for path, value in getattr(ov, how).items():
                _apply_override(d, path, how, value, f"variants.{name}.{how}")
        try:
            out.append((name, validate(model, d, base_dir=base_dir)))
        except InputError as exc:
            raise InputError(f"variants.{name}: {exc.field}", exc.message) from None
    return base, out
