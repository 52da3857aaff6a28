"""The cache can make a run slower, never wrong, never failed, never runs code and never touches a file
that is not its own: a corpus of bad cache files (malicious pickles, edited and forged rows, garbage,
truncation, foreign schemas, somebody else's files, unwritable and vanished files) each ends in the
correct value and at most one warning line, and every file that is not a drivetrain cache is left byte
for byte as it was."""
from __future__ import annotations

import pickle
import shutil
import sqlite3
import time
from pathlib import Path

import numpy as np
import pytest

from drivetrain import cache

CORPUS = Path(__file__).parent / "data" / "cache_corpus"


def value():
    """The value every case must end with (computed here, a plain dict with an array)."""
    return {"torque": np.array([1.5, -2.25, 3.0]), "n": 7, "name": "pos"}


def check(path, capsys, expect_warning: bool):
    """get_or_compute on the bad file: the right value, computed when the file could not supply it;
    at most one line per problem on stderr, no traceback."""
    c = cache.Cache(path)
    calls = []

    def f():
        calls.append(1)
        return value()

    v = c.get_or_compute("ns", {"x": 1}, f)
    np.testing.assert_array_equal(v["torque"], value()["torque"])
    assert v["n"] == 7 and v["name"] == "pos"
    v2 = c.get_or_compute("ns", {"x": 1}, f)        # second time: from a working cache, or computed again
    np.testing.assert_array_equal(v2["torque"], value()["torque"])
    c.close()
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert all(ln.startswith(("warning: cache ", "warning: key ")) for ln in lines), err
    if expect_warning:
        assert lines, "the problem must be reported"
    return calls, lines


class Evil:
    """Unpickling this creates a marker file (stands for arbitrary code)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (Path(self.marker),))


def test_old_pickle_cache_with_a_malicious_row_runs_nothing(tmp_path, capsys):
    """A database with a table ``entries`` (drivetrain's first schema, pickled values, or another
    program's table of that name) whose row is a malicious pickle: opening and reading it runs nothing
    (the marker file is never created), the file is not touched, the cache is off and the value computed."""
    marker = tmp_path / "pwned"
    path = tmp_path / "c.sqlite"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE entries (key TEXT PRIMARY KEY, namespace TEXT, value BLOB, created REAL)")
    conn.execute("INSERT INTO entries VALUES (?, 'ns', ?, 0)", (cache.make_key("ns", {"x": 1}), pickle.dumps(Evil(marker))))
    conn.commit()
    conn.close()
    before = path.read_bytes()
    calls, lines = check(path, capsys, expect_warning=True)
    assert not marker.exists()
    assert path.read_bytes() == before and len(calls) == 2 and "not a drivetrain cache" in lines[0]


def test_pickle_in_a_new_row_with_a_valid_checksum_runs_nothing(tmp_path, capsys):
    """Even a row signed with the user's own key (so its MAC is right) cannot run code: a pickle stored
    as the value runs nothing, because values are read as JSON only; the row is rejected and recomputed."""
    marker = tmp_path / "pwned"
    path = tmp_path / "c.sqlite"
    c = cache.Cache(path)
    key = cache.make_key("ns", {"x": 1})
    c.put(key, {"placeholder": 1}, "ns")
    c.close()
    blob = pickle.dumps(Evil(marker)).decode("latin-1")
    conn = sqlite3.connect(path)
    conn.execute("UPDATE rows SET value = ?, checksum = ? WHERE key = ?", (blob, cache._checksum(key, "ns", blob), key))
    conn.commit()
    conn.close()
    calls, _ = check(path, capsys, expect_warning=True)
    assert not marker.exists() and len(calls) == 1


def test_edited_row_fails_its_checksum_and_is_recomputed(tmp_path, capsys):
    """A row whose value was edited (a torque changed, checksum left): rejected, the true value returned."""
    path = tmp_path / "c.sqlite"
    c = cache.Cache(path)
    key = cache.make_key("ns", {"x": 1})
    c.put(key, value(), "ns")
    c.close()
    conn = sqlite3.connect(path)
    text = conn.execute("SELECT value FROM rows").fetchone()[0]
    forged = cache.encode_value(dict(value(), torque=np.array([9.0, 9.0, 9.0])))
    assert forged != text
    conn.execute("UPDATE rows SET value = ?", (forged,))
    conn.commit()
    conn.close()
    calls, lines = check(path, capsys, expect_warning=True)
    assert len(calls) == 1 and "signature" in lines[0]


def test_row_forged_with_a_recomputed_hash_is_not_trusted(tmp_path, capsys):
    """The attack that defeated an unkeyed checksum: a torque edited and the row's SHA-256 recomputed
    (as anyone can) is rejected, because the row's tag is a MAC under the user's secret key."""
    import hashlib

    path = tmp_path / "c.sqlite"
    c = cache.Cache(path)
    key = cache.make_key("ns", {"x": 1})
    c.put(key, value(), "ns")
    c.close()
    forged = cache.encode_value(dict(value(), torque=np.array([36.23, 0.0, 0.0])))
    sha = hashlib.sha256(f"{key}\x00ns\x00{forged}".encode()).hexdigest()
    conn = sqlite3.connect(path)
    conn.execute("UPDATE rows SET value = ?, checksum = ?", (forged, sha))
    conn.commit()
    conn.close()
    calls, lines = check(path, capsys, expect_warning=True)
    assert len(calls) == 1 and "signature" in lines[0]


def test_row_of_the_wrong_structure_is_recomputed(tmp_path, capsys):
    """A valid row that lacks what its user reads (here 'sun', as a pmg position needs): recomputed
    with one line, never a KeyError."""
    path = tmp_path / "c.sqlite"
    c = cache.Cache(path)
    c.put(cache.make_key("ns", {"x": 1}), {"ring": 1.0}, "ns")
    calls = []

    def f():
        calls.append(1)
        return {"sun": 2.0, "ring": 1.0}

    v = c.get_or_compute("ns", {"x": 1}, f, check=cache.has_numbers("sun", "ring"))
    c.close()
    assert v["sun"] == 2.0 and len(calls) == 1
    assert "wrong structure" in capsys.readouterr().err


@pytest.mark.parametrize("content", [b"meeting notes\n", b"", None])
def test_somebody_elses_file_as_the_cache_is_left_alone(tmp_path, capsys, content):
    """$DRIVETRAIN_CACHE pointing at a text file, an empty file, or another program's SQLite database
    with a table 'entries': the file is never dropped, renamed or rewritten (no '.corrupt' copy
    appears); the cache is off with one line."""
    path = tmp_path / ("notes.txt" if content is not None else "other_app.db")
    if content is None:
        conn = sqlite3.connect(path)
        conn.execute("CREATE TABLE entries (id INTEGER, what TEXT)")
        conn.execute("INSERT INTO entries VALUES (1, 'precious')")
        conn.commit()
        conn.close()
    else:
        path.write_bytes(content)
    before = path.read_bytes()
    calls, lines = check(path, capsys, expect_warning=True)
    assert path.read_bytes() == before and len(calls) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_a_key_others_can_read_switches_the_cache_off(tmp_path, monkeypatch, capsys):
    """A signing key readable by the group or others is not trusted: the cache is off (one line each)."""
    from drivetrain import signing

    key = tmp_path / "key"
    key.write_bytes(b"k" * 32)
    key.chmod(0o644)
    monkeypatch.setenv("DRIVETRAIN_KEY", str(key))
    monkeypatch.setattr(signing, "_KEY", {})
    calls, lines = check(tmp_path / "c.sqlite", capsys, expect_warning=True)
    assert len(calls) == 2 and lines[0].startswith("warning: key") and "mode 644" in lines[0]
    assert not (tmp_path / "c.sqlite").exists()                  # nothing stored that could not be trusted


@pytest.mark.parametrize("name", sorted(p.name for p in CORPUS.glob("*")) if CORPUS.is_dir() else [])
def test_checked_in_corpus_of_bad_cache_files(tmp_path, capsys, name):
    """Each file of tests/data/cache_corpus (garbage, an empty file, a truncated database, a foreign
    database, a future schema, an HTML page saved under the cache's name): the right value, reported,
    and the file left as it was (whatever it is, drivetrain did not make it as it is now)."""
    path = tmp_path / "c.sqlite"
    shutil.copy(CORPUS / name, path)
    before = path.read_bytes()
    calls, lines = check(path, capsys, expect_warning=True)
    assert any("not a drivetrain cache" in ln or "cannot be used" in ln for ln in lines)
    assert path.read_bytes() == before and len(calls) == 2       # bypassed: computed every time
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.sqlite"]


def test_unwritable_location_is_bypassed(tmp_path, capsys):
    """A cache path below a regular file cannot be created (even by root): bypassed, computed each time."""
    (tmp_path / "file").write_text("x")
    calls, lines = check(tmp_path / "file" / "c.sqlite", capsys, expect_warning=True)
    assert len(calls) == 2 and "caching is off" in lines[0]


def test_old_drivetrain_schema_is_upgraded(tmp_path, capsys):
    """A drivetrain cache of the unkeyed schema 2 is ours: emptied (its rows cannot be trusted) and
    upgraded in place, then used."""
    path = tmp_path / "c.sqlite"
    conn = sqlite3.connect(path)
    conn.execute("CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT)")
    conn.execute("INSERT INTO meta VALUES ('schema', 'drivetrain-cache/2')")
    conn.execute("CREATE TABLE rows (key TEXT PRIMARY KEY, namespace TEXT, value TEXT, checksum TEXT, created REAL)")
    conn.execute("INSERT INTO rows VALUES ('k', 'ns', '1', 'x', 0)")
    conn.commit()
    conn.close()
    calls, lines = check(path, capsys, expect_warning=True)
    assert len(calls) == 1 and "schema" in lines[0]


def test_vanished_cache_file(tmp_path, capsys):
    """The file deleted while in use and between uses: values stay right, the cache is rebuilt."""
    path = tmp_path / "c.sqlite"
    c = cache.Cache(path)
    c.get_or_compute("ns", {"x": 1}, value)
    for p in tmp_path.glob("c.sqlite*"):
        p.unlink()
    v = c.get_or_compute("ns", {"x": 2}, value)       # open connection on an unlinked file: still works
    np.testing.assert_array_equal(v["torque"], value()["torque"])
    c.close()
    calls, _ = check(path, capsys, expect_warning=False)
    assert len(calls) == 1


def test_plain_encoding_round_trips_and_refuses_objects():
    """Arrays of every numeric kind, nested lists and mappings, NaN and infinities round-trip exactly;
    object arrays and arbitrary objects are refused when storing and when reading."""
    v = {"a": np.arange(6, dtype=np.int16).reshape(2, 3), "c": np.array([1 + 2j, np.nan]), "b": [True, None, 1.5e-300],
         "f": float("inf"), "nested": {"z": np.zeros((0, 2))}}
    back = cache.decode_value(cache.encode_value(v))
    np.testing.assert_array_equal(back["a"], v["a"])
    assert back["a"].dtype == np.int16 and back["nested"]["z"].shape == (0, 2)
    np.testing.assert_array_equal(back["c"], v["c"])
    assert back["b"] == [True, None, 1.5e-300] and back["f"] == float("inf")
    with pytest.raises(TypeError):
        cache.encode_value({"o": np.array([object()])})
    with pytest.raises(TypeError):
        cache.encode_value({"o": Evil("x")})
    with pytest.raises(ValueError):
        cache.decode_value('{"__nd__": ["|O", [1], "AAAA"]}')


def _first_opener(args):
    path, i, t0 = args
    while time.time() < t0:         # all open the not-yet-existing file at the same moment
        pass
    c = cache.Cache(path)
    c.put_many([(cache.make_key("race", [i, j]), i * 100 + j) for j in range(5)], "race")


def test_processes_that_create_the_cache_at_once_lose_nothing(tmp_path, monkeypatch):
    """Eight processes opening a cache file, and a key, that do not exist yet: before both were built
    under a temporary name and linked into place, the others met them half made (took the file for
    somebody else's, the key for a short one) and cached nothing (rows lost in 15 of 15 trials); now
    all 8 x 5 rows are there, under one key, and no temporary file is left."""
    import multiprocessing as mp

    for trial in range(3):
        keys = tmp_path / f"keys{trial}"
        monkeypatch.setenv("DRIVETRAIN_KEY", str(keys / "key"))
        path = tmp_path / f"c{trial}.sqlite"
        t0 = time.time() + 0.5
        with mp.get_context("fork").Pool(8) as pool:
            pool.map(_first_opener, [(path, i, t0) for i in range(8)])
        c = cache.Cache(path)
        assert len(c) == 40
        assert all(c.get(cache.make_key("race", [i, j])) == i * 100 + j for i in range(8) for j in range(5))
        assert c.rejected == 0                                  # every row under the one key
        leftovers = [p.name for d in (tmp_path, keys) for p in d.iterdir() if p.name.startswith(".")]
        assert leftovers == []
