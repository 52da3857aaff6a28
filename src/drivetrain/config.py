"""TOML configuration -> validated pydantic models, with one error formatter for every study.

Every study config is a TOML file with a top-level ``study = "<name>"`` key. Validation errors are
turned into :class:`drivetrain.errors.InputError` naming the dotted field path, so the CLI can print
``error: <field>: <message>`` and exit 2.
"""
from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError, ValidationInfo

from .errors import InputError

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """Base of all config models: unknown keys are errors (a typo must not be silently ignored)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax problems into :class:`InputError`."""
    p = Path(path)
    if not p.is_file():
        raise InputError("config", f"file '{p}' does not exist")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputError("config", f"'{p}' is not valid TOML: {exc}") from None


def _loc_to_field(loc: tuple[Any, ...]) -> str:
    parts: list[str] = []
    for item in loc:
        if isinstance(item, int):
            parts[-1:] = [f"{parts[-1]}[{item}]"] if parts else [f"[{item}]"]
        else:
            parts.append(str(item))
    return ".".join(parts) or "config"


def format_validation_error(exc: ValidationError) -> InputError:
    """First error of a pydantic ValidationError as an InputError(field, message)."""
    err = exc.errors(include_url=False)[0]
    loc = tuple(x for x in err.get("loc", ()) if not (isinstance(x, str) and x.startswith("function-")))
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
        msg = "unknown field (check the spelling)"
    if err.get("type") == "missing":
        msg = "required field is missing"
    return InputError(_loc_to_field(loc), msg)


def _resolve_path(value: str, info: ValidationInfo) -> str:
    base = (info.context or {}).get("base_dir")
    p = Path(value).expanduser()
    return str(p if p.is_absolute() or base is None else Path(base) / p)


ConfigPath = Annotated[str, AfterValidator(_resolve_path)]
"""A file path in a config: relative paths are read from the config file's folder."""


def validate(model: type[M], data: dict[str, Any], base_dir: str | Path | None = None) -> M:
    """Validate a mapping against a model; raise InputError with the dotted field path on failure.
    ``base_dir``: the folder relative paths in the config are read from (the config file's)."""
    try:
        return model.model_validate(data, context={"base_dir": None if base_dir is None else str(base_dir)})
    except ValidationError as exc:
        raise format_validation_error(exc) from None


def load_config(path: str | Path, model: type[M]) -> M:
    """Read and validate a TOML config file (relative paths in it are taken from its folder)."""
    return validate(model, read_toml(path), base_dir=Path(path).resolve().parent)


def dumps_toml(data: dict[str, Any]) -> str:
    """A mapping of TOML-representable values (str, bool, int, float, lists, nested mappings, lists of
    mappings) as TOML text: the inverse of :func:`read_toml` for configs the code writes (no
    maintained writer is among our dependencies; tomllib only reads). None values are left out."""
    import json
    import math

    import re

    def key(k: str) -> str:
        return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else json.dumps(k)

    def value(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            return ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")) if not math.isfinite(v) else repr(v)
        if isinstance(v, str):
            return json.dumps(v, ensure_ascii=False)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items() if x is not None) + " }"
        raise TypeError(f"cannot write {type(v).__name__} to TOML")

    def table(d: dict, prefix: str, out: list[str]) -> None:
        scalars = {k: v for k, v in d.items() if v is not None and not isinstance(v, dict)
                   and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
        for k, v in scalars.items():
            out.append(f"{key(k)} = {value(v)}")
        for k, v in d.items():
            name = f"{prefix}{key(k)}"
            if isinstance(v, dict):
                out.append(f"\n[{name}]")
                table(v, f"{name}.", out)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for x in v:
                    out.append(f"\n[[{name}]]")
                    table(x, f"{name}.", out)

    lines: list[str] = []
    table(data, "", lines)
    return "\n".join(lines) + "\n"
