"""Hypothesis mutates every example config (types, NaN/inf, bounds, missing and unknown keys, nesting,
encodings, garbage): each mutation ends in a one-line error (exit 2, no traceback, nothing written)
or in a correct run (exit 0, every output written, strict JSON summary). Mutations are drawn
deterministically (derandomize) so CI sees the same ones; ``python tests/mutations.py`` runs the
whole campaign at load level."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivetrain.config import read_toml, validate
from drivetrain.errors import InputError
from drivetrain.report import quick_config
from drivetrain.studies import study_of

sys.path.insert(0, str(Path(__file__).parent))
from mutations import FILE_MUTATIONS, VALUE_MUTATIONS, examples, leaves, mutate, mutate_file  # noqa: E402

KINDS = list(VALUE_MUTATIONS) + ["remove", "unknown_key"]
EXAMPLE_DATA = {p: read_toml(p) for p in examples()}


def _one_line(exc: InputError) -> None:
    text = str(exc)
    assert "\n" not in text and len(text) <= 400, text[:500]
    assert exc.field and exc.message


@settings(max_examples=400, derandomize=True, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_mutated_configs_are_refused_in_one_line_or_accepted(data):
    """Load level, every example: validating a mutated config either raises a one-line InputError
    naming a field or returns a model; nothing else may escape (no traceback)."""
    cfg = data.draw(st.sampled_from(sorted(EXAMPLE_DATA)), label="example")
    base = EXAMPLE_DATA[cfg]
    path = data.draw(st.sampled_from(leaves(base)), label="path")
    kind = data.draw(st.sampled_from(KINDS), label="mutation")
    Model = study_of(base).load()[0]
    try:
        validate(Model, mutate(base, path, kind), base_dir=cfg.parent)
    except InputError as exc:
        _one_line(exc)


@pytest.mark.parametrize("kind", FILE_MUTATIONS)
def test_mutated_files_are_refused_in_one_line_or_read_alike(tmp_path, kind):
    """Whole-file mutations of every example: other encodings, garbage, empty, truncated, NUL bytes are
    one-line errors; a UTF-8 byte-order mark and CRLF line ends read as the original."""
    for cfg in examples():
        p = tmp_path / cfg.name
        p.write_bytes(mutate_file(cfg.read_text(), kind))
        try:
            data = read_toml(p)
            Model = study_of(data).load()[0]
            model = validate(Model, data, base_dir=cfg.parent)
        except InputError as exc:
            _one_line(exc)
            assert kind not in ("bom", "crlf"), (cfg.name, str(exc))
            continue
        if kind in ("bom", "crlf"):
            assert model == validate(Model, EXAMPLE_DATA[cfg], base_dir=cfg.parent)
        else:
            assert kind == "truncated", (cfg.name, kind)          # half a file may still be a valid config


RUN_EXAMPLES = ["mgbox_analytic.toml", "uncertain_2dof.toml", "pmg_prototype.toml", "rig.toml", "mgbox_test1.toml"]


@pytest.fixture(scope="module")
def quick_bases(tmp_path_factory):
    d = tmp_path_factory.mktemp("quick")
    return {name: read_toml(quick_config(Path(__file__).resolve().parents[1] / "examples" / name, d))
            for name in RUN_EXAMPLES}


@settings(max_examples=25, derandomize=True, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.data())
def test_mutated_runs_end_in_one_line_or_complete_outputs(quick_bases, tmp_path_factory, data):
    """Run level, through the CLI, on the quick variants of five cheap examples: exit 2 with one line
    on stderr, no traceback and no output folder; or exit 0 with the NetCDF, the figures and a strict
    JSON summary (no NaN); never another exit code and never longer than 120 s (a hang)."""
    name = data.draw(st.sampled_from(RUN_EXAMPLES), label="example")
    base = quick_bases[name]
    path = data.draw(st.sampled_from(leaves(base)), label="path")
    kind = data.draw(st.sampled_from(KINDS), label="mutation")
    root = tmp_path_factory.mktemp("run")
    cfg = root / name
    from drivetrain.config import dumps_toml

    try:
        text = dumps_toml(mutate(base, path, kind))
    except TypeError:                      # a value TOML cannot hold: nothing to run
        return
    cfg.write_text(text)
    out = root / "out"
    env = {**os.environ, "DRIVETRAIN_WORKERS": "1", "DRIVETRAIN_CACHE": str(root / "cache.sqlite")}
    r = subprocess.run([sys.executable, "-m", "drivetrain", base["study"], str(cfg), "--out", str(out)],
                       capture_output=True, text=True, env=env, timeout=120)
    assert "Traceback" not in r.stderr, r.stderr[-3000:]
    if r.returncode == 2:
        lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("warning:")]
        assert len(lines) == 1 and lines[0].startswith(("error: ", "solver error: ")), r.stderr[-2000:]
        assert not out.exists()
    else:
        assert r.returncode == 0, (path, kind, r.stderr[-2000:])
        summary = json.loads((out / "summary.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in summary"))
        assert summary
        assert (out / f"{base['study']}.nc").is_file() and list(out.glob("*.png"))
