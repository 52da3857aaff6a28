"""Mutations of the example configs and of data files for the fault campaign (tests/test_mutations.py,
and ``python tests/mutations.py`` for the campaign's table).

A config mutation takes one leaf (or table) of an example and changes its type, makes it NaN, infinite
or absurdly large, negative, empty, removes it, adds an unknown key, nests it deeply, or replaces the
whole file by other encodings or garbage. The expected outcome is a one-line error (exit 2, nothing
written) or a run that succeeds with complete, finite outputs.
"""
from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

VALUE_MUTATIONS = {
    "text": "abc",
    "numeric_text": "1.5",
    "true": True,
    "false": False,
    "empty_list": [],
    "empty_table": {},
    "nan": math.nan,
    "inf": math.inf,
    "minus_inf": -math.inf,
    "huge": 1e308,
    "tiny": 1e-308,
    "big_int": 2 ** 70,
    "negative": -1,
    "negative_float": -1.0e3,
    "zero": 0,
    "zero_float": 0.0,
    "deep": None,          # built below: nested 40 levels
    "long_list": None,     # 200 000 items
    "long_text": "x" * 100_000,
    "control_text": "a\x00b\u202e",
}


def leaves(d: Any, path: tuple = ()) -> list[tuple]:
    """Paths to every value of a parsed TOML document (tables, arrays and scalars)."""
    out = []
    if isinstance(d, dict):
        for k, v in d.items():
            out.append(path + (k,))
            out += leaves(v, path + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d[:3]):          # the first few items of an array
            out.append(path + (i,))
            out += leaves(v, path + (i,))
    return out


def _parent(d, path):
    for k in path[:-1]:
        d = d[k]
    return d


def mutate(data: dict, path: tuple, kind: str) -> dict:
    """A deep copy of ``data`` with the value at ``path`` changed by ``kind`` (a VALUE_MUTATIONS key,
    'remove' or 'unknown_key')."""
    d = copy.deepcopy(data)
    parent = _parent(d, path)
    key = path[-1]
    if kind == "remove":
        if isinstance(parent, dict):
            del parent[key]
        else:
            parent.pop(key)
        return d
    if kind == "unknown_key":
        target = parent[key] if isinstance(parent[key], dict) else parent
        if isinstance(target, dict):
            target["tpyo_field"] = 1.0
        else:
            d["tpyo_field"] = 1.0
        return d
    if kind == "deep":
        v: Any = 1.0
        for _ in range(40):
            v = [v]
        parent[key] = v
    elif kind == "long_list":
        parent[key] = [1.0] * 200_000
    else:
        parent[key] = VALUE_MUTATIONS[kind]
    return d


FILE_MUTATIONS = ("utf16", "latin1", "garbage", "empty", "bom", "truncated", "crlf", "nul_bytes")


def mutate_file(text: str, kind: str) -> bytes:
    """Whole-file mutations of a config's text."""
    if kind == "utf16":
        return text.encode("utf-16")
    if kind == "latin1":
        return (text + '\n# \xe9t\xe9 \xb0C\n').encode("latin-1")
    if kind == "garbage":
        return bytes((i * 37 + 11) % 256 for i in range(2000))
    if kind == "empty":
        return b""
    if kind == "bom":
        return b"\xef\xbb\xbf" + text.encode()
    if kind == "truncated":
        return text.encode()[: len(text) // 2]
    if kind == "crlf":
        return text.replace("\n", "\r\n").encode()
    if kind == "nul_bytes":
        return text.encode().replace(b"\n", b"\n\x00", 3)
    raise ValueError(kind)


def examples() -> list[Path]:
    return sorted(EXAMPLES.glob("*.toml"))


if __name__ == "__main__":       # the campaign: every example x every leaf x every mutation, validation only
    import collections
    import sys
    import time

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from drivetrain.config import read_toml, validate
    from drivetrain.errors import InputError
    from drivetrain.studies import study_of

    tally: collections.Counter = collections.Counter()
    bad = []
    t0 = time.perf_counter()
    for cfg in examples():
        data = read_toml(cfg)
        Model = study_of(data).load()[0]
        for path in leaves(data):
            for kind in list(VALUE_MUTATIONS) + ["remove", "unknown_key"]:
                m = mutate(data, path, kind)
                try:
                    validate(Model, m, base_dir=cfg.parent)
                    tally["accepted"] += 1
                except InputError as exc:
                    one = "\n" not in str(exc) and len(str(exc)) <= 400
                    tally["one-line error" if one else "long error"] += 1
                    if not one:
                        bad.append((cfg.name, path, kind, str(exc)[:200]))
                except Exception as exc:        # noqa: BLE001  (the campaign counts what escapes)
                    tally["traceback"] += 1
                    bad.append((cfg.name, path, kind, f"{type(exc).__name__}: {str(exc)[:200]}"))
    print(f"{sum(tally.values())} config mutations in {time.perf_counter() - t0:.0f} s: {dict(tally)}")
    for b in bad[:40]:
        print(*b)
    # whole files
    ftally: collections.Counter = collections.Counter()
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        for cfg in examples():
            for kind in FILE_MUTATIONS:
                p = Path(tmp) / cfg.name
                p.write_bytes(mutate_file(cfg.read_text(), kind))
                try:
                    d = read_toml(p)
                    validate(study_of(d).load()[0], d, base_dir=cfg.parent)
                    ftally[f"{kind}: accepted"] += 1
                except InputError:
                    ftally[f"{kind}: one-line error"] += 1
                except Exception as exc:        # noqa: BLE001
                    ftally[f"{kind}: traceback"] += 1
                    print(cfg.name, kind, type(exc).__name__, str(exc)[:120])
    print(f"{sum(ftally.values())} file mutations: {dict(sorted(ftally.items()))}")
    # runs through the CLI on the quick variants of cheap examples
    if "--runs" in sys.argv:
        import os
        import random
        import subprocess

        from drivetrain.config import dumps_toml
        from drivetrain.report import quick_config

        n_runs = int(sys.argv[sys.argv.index("--runs") + 1])
        rng = random.Random(int(sys.argv[sys.argv.index("--seed") + 1]) if "--seed" in sys.argv else 2026)
        names = ["mgbox_analytic.toml", "uncertain_2dof.toml", "pmg_prototype.toml", "rig.toml", "mgbox_test1.toml",
                 "pmg_driveline_generic.toml", "dct_sedan.toml"]
        rtally: collections.Counter = collections.Counter()
        with tempfile.TemporaryDirectory() as tmp:
            bases = {n: read_toml(quick_config(EXAMPLES / n, Path(tmp))) for n in names}
            for k in range(n_runs):
                n = rng.choice(names)
                base = bases[n]
                path = rng.choice(leaves(base))
                kind = rng.choice(list(VALUE_MUTATIONS) + ["remove", "unknown_key"])
                m = mutate(base, path, kind)
                if "--accepted-only" in sys.argv:     # run only what loading accepts: run-time robustness
                    try:
                        validate(study_of(m).load()[0], m, base_dir=EXAMPLES)
                    except InputError:
                        continue
                    except Exception:              # noqa: BLE001  (a study key itself mutated)
                        continue
                try:
                    text = dumps_toml(m)
                except TypeError:
                    rtally["not writable as TOML"] += 1
                    continue
                cfg = Path(tmp) / f"m{k}.toml"
                cfg.write_text(text)
                out = Path(tmp) / f"out{k}"
                env = {**os.environ, "DRIVETRAIN_WORKERS": "2", "DRIVETRAIN_CACHE": str(Path(tmp) / "c.sqlite")}
                try:
                    r = subprocess.run([sys.executable, "-m", "drivetrain", base["study"], str(cfg), "--out", str(out)],
                                       capture_output=True, text=True, env=env, timeout=300)
                except subprocess.TimeoutExpired:
                    rtally["hang (> 300 s)"] += 1
                    print("HANG", n, path, kind)
                    continue
                lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("warning:")]
                if "Traceback" in r.stderr:
                    rtally["traceback"] += 1
                    print("TRACEBACK", n, path, kind, r.stderr[-600:])
                elif r.returncode == 2 and len(lines) == 1 and not out.exists():
                    rtally["exit 2, one line, nothing written"] += 1
                elif r.returncode == 0 and (out / "summary.json").is_file():
                    rtally["exit 0, complete outputs"] += 1
                else:
                    rtally[f"other (exit {r.returncode})"] += 1
                    print("OTHER", n, path, kind, r.returncode, r.stderr[-400:])
        print(f"{n_runs} CLI runs of mutated quick configs: {dict(rtally)}")
