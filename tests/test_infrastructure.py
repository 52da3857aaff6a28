"""config, results, cache and parallel: the foundation every study relies on."""
import multiprocessing as mp
import sqlite3

import numpy as np
import pytest
import xarray as xr
from pydantic import Field

from drivetrain import cache, parallel, results
from drivetrain.config import StrictModel, load_config, validate
from drivetrain.errors import InputError


class Inner(StrictModel):
    value: float = Field(gt=0)


class Outer(StrictModel):
    items: list[Inner]


def test_validation_error_names_nested_field():
    with pytest.raises(InputError) as exc:
        validate(Outer, {"items": [{"value": 1.0}, {"value": -1.0}]})
    assert exc.value.field == "items[1].value" and "greater than 0" in exc.value.message
    with pytest.raises(InputError) as exc:
        validate(Outer, {"items": [{"value": 1.0, "valu": 2}]})
    assert exc.value.field == "items[0].valu" and "unknown field" in exc.value.message


def test_toml_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("a = [1, 2\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_config(bad, Outer)
    with pytest.raises(InputError, match="does not exist"):
        load_config(tmp_path / "missing.toml", Outer)


def _ds():
    return xr.Dataset({"h": (("f",), np.array([1 + 2j, 3 - 1j]), {"units": "m/N"})},
                      coords={"f": ("f", [1.0, 2.0], {"units": "Hz"})})


def test_results_roundtrip_complex_and_provenance(tmp_path):
    ds = results.stamp(_ds(), study="t", inputs={"a": 1}, seed=5)
    back = results.load(results.save(ds, tmp_path / "r.nc"))
    np.testing.assert_array_equal(back["h"].values, ds["h"].values)
    assert back["h"].attrs["units"] == "m/N" and back.attrs["seed"] == 5
    assert results.inputs_of(back) == {"a": 1}


def test_results_require_units(tmp_path):
    ds = _ds()
    ds["x"] = ("f", [1.0, 2.0])
    with pytest.raises(ValueError, match="units"):
        results.save(ds, tmp_path / "r.nc")


def test_failed_write_keeps_previous_file(tmp_path):
    target = tmp_path / "keep.txt"
    target.write_text("saved by the user")

    def broken(tmp):
        tmp.write_text("half")
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        results.atomic_write(target, broken)
    assert target.read_text() == "saved by the user"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]   # no partial file left behind


def test_summary_json_rejects_nan(tmp_path):
    """JSON has no NaN: a headline that is not finite is a one-line error naming it, nothing written."""
    from drivetrain.errors import SolverError

    with pytest.raises(SolverError, match=r"summary\.x\.y: is nan"):
        results.write_summary({"x": {"y": [1.0, float("nan")]}}, tmp_path / "s.json")
    assert not (tmp_path / "s.json").exists()


# ------------------------------------------------------------------ cache
def test_cache_hits_and_keys(tmp_path):
    c = cache.Cache(tmp_path / "c.sqlite")
    calls = []

    def f():
        calls.append(1)
        return {"torque": np.arange(3.0)}

    a = c.get_or_compute("ns", {"x": 0.1, "arr": np.ones(3)}, f)
    b = c.get_or_compute("ns", {"arr": np.ones(3), "x": 0.1}, f)        # same payload, other key order
    assert len(calls) == 1 and np.array_equal(a["torque"], b["torque"]) and c.hits == 1
    c.get_or_compute("ns", {"x": 0.1 + 1e-16, "arr": np.ones(3)}, f)    # another float -> new entry
    c.get_or_compute("ns", {"x": 0.1, "arr": np.ones(3) * 2}, f)        # other array bytes
    c.get_or_compute("other", {"x": 0.1, "arr": np.ones(3)}, f)         # other namespace
    assert len(calls) == 4 and len(c) == 4
    assert cache.make_key("ns", {"x": 1}) != cache.make_key("ns", {"x": 1}, version="9.9")
    mode = sqlite3.connect(tmp_path / "c.sqlite").execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"


def _writer(args):
    path, i = args
    c = cache.Cache(path)
    for k in range(20):
        c.put(cache.make_key("w", [i, k]), i * 100 + k)
    return i


def test_cache_concurrent_processes(tmp_path):
    path = tmp_path / "c.sqlite"
    with mp.get_context("spawn").Pool(2) as pool:
        pool.map(_writer, [(path, i) for i in range(4)])
    c = cache.Cache(path)
    assert len(c) == 80 and c.get(cache.make_key("w", [3, 19])) == 319


# ------------------------------------------------------------------ parallel
def _square(x):
    return x * x


def test_parallel_map_local_pool_order():
    assert parallel.map(_square, range(7), workers=2, progress=False) == [x * x for x in range(7)]
    assert parallel.map(_square, [], progress=False) == []
    assert parallel.map(_square, [3], workers=1, progress=False) == [9]


def _raise_input(x):
    raise InputError("field.x", f"bad {x}")


def test_parallel_errors_keep_their_field():
    with pytest.raises(InputError) as exc:
        parallel.map(_raise_input, [1, 2], workers=2, progress=False)
    assert exc.value.field == "field.x"


def test_parallel_bad_scheduler_and_workers(monkeypatch):
    monkeypatch.setenv("DRIVETRAIN_DASK_TIMEOUT", "1")
    with pytest.raises(InputError, match="tcp://"):
        parallel.map(_square, [1], scheduler="localhost:1", progress=False)
    with pytest.raises(InputError, match="no dask scheduler answered"):
        parallel.map(_square, [1], scheduler="tcp://127.0.0.1:9", progress=False)
    monkeypatch.setenv("DRIVETRAIN_WORKERS", "zero")
    with pytest.raises(InputError, match="DRIVETRAIN_WORKERS"):
        parallel.default_workers()
