"""Content-addressed cache of expensive evaluations (SQLite in WAL mode, safe across processes).

A key is the SHA-256 of a canonical JSON encoding of ``(namespace, payload, version)``; NumPy arrays
in the payload are hashed by dtype, shape and bytes. Namespaces carry the fingerprint of the source
files that compute the value (:func:`code_fingerprint`), so edited code never reuses old values.

Values are stored as plain JSON (numbers, strings, lists, mappings; numeric NumPy arrays as dtype, shape
and base64 bytes), never pickled: reading the cache cannot run code. Each row carries a keyed MAC
(HMAC-SHA256 with the per-user key of :mod:`drivetrain.signing`) of its key, namespace and value, so a
row edited or forged by another tool, even with a recomputed hash, is reported and recomputed; a row of
the wrong structure for its use (the caller's ``check``) is recomputed too.

Only a drivetrain cache (the ``meta`` table with its schema marker) or a path that does not exist yet is
opened. Anything else (another program's database, a text file, an empty file, a file that is not a
database at all) is reported in one line on stderr and left byte for byte as it was: the cache is off
for that run. An older drivetrain schema is emptied and upgraded; a read-only or vanished file is
bypassed. The cache can make a run slower, never wrong and never failed. WAL mode lets several worker
processes read while one writes; writes retry while the database is busy.
"""
from __future__ import annotations

import base64
import hashlib
import json
import os
import sqlite3
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__, signing

SCHEMA = "drivetrain-cache/3"          # 3: rows carry a keyed MAC (2: an unkeyed SHA-256)
_OLDER = ("drivetrain-cache/2",)
_TABLES = ("CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT)",
           "CREATE TABLE IF NOT EXISTS rows (key TEXT PRIMARY KEY, namespace TEXT, value TEXT, checksum TEXT, "
           "created REAL DEFAULT (julianday('now')))")
_REPORTED: set[tuple[str, str]] = set()


def default_path() -> Path:
    """``$DRIVETRAIN_CACHE`` or ``~/.cache/drivetrain/cache.sqlite``."""
    env = os.environ.get("DRIVETRAIN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "drivetrain" / "cache.sqlite"


def code_fingerprint(*files: str | Path) -> str:
    """Hash of source files (paths, or paths relative to the package): cached values are reused only by
    the code that made them."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in files:
        p = Path(f)
        h.update((p if p.is_absolute() else root / p).read_bytes())
    return h.hexdigest()[:16]


def _canonical(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        return {"__ndarray__": [str(a.dtype), list(a.shape), hashlib.sha256(a.tobytes()).hexdigest()]}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in sorted(obj.items(), key=lambda kv: str(kv[0]))}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v) for v in obj]
    if isinstance(obj, float):
        return float.hex(obj)  # exact: 0.1 and 0.1000000000000001 are different inputs
    if isinstance(obj, (str, int, bool)) or obj is None:
        return obj
    if hasattr(obj, "model_dump"):  # pydantic models
        return _canonical(obj.model_dump(mode="python"))
    raise TypeError(f"cannot build a cache key from {type(obj).__name__}")


def make_key(namespace: str, payload: Any, version: str = __version__) -> str:
    """SHA-256 key of a namespace, a JSON-like payload (arrays allowed) and the code version."""
    text = json.dumps([namespace, version, _canonical(payload)], separators=(",", ":"), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# ------------------------------------------------------------------ plain encoding of values
_ARRAY_KINDS = "biufc"      # bool, integers, floats, complex: nothing that could hold objects


def _enc(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        if v.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"cannot cache an array of dtype {v.dtype}")
        a = np.ascontiguousarray(v)
        return {"__nd__": [a.dtype.str, list(a.shape), base64.b64encode(a.tobytes()).decode()]}
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, dict):
        if not all(isinstance(k, str) for k in v):
            raise TypeError("cached mappings need string keys")
        if "__nd__" in v:
            raise TypeError("'__nd__' is reserved in cached mappings")
        return {k: _enc(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_enc(x) for x in v]
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    raise TypeError(f"cannot cache a {type(v).__name__}")


def _dec(v: Any) -> Any:
    if isinstance(v, dict):
        if "__nd__" in v:
            dtype, shape, data = v["__nd__"]
            dt = np.dtype(dtype)
            if dt.kind not in _ARRAY_KINDS:
                raise ValueError(f"array dtype {dtype} is not allowed")
            return np.frombuffer(base64.b64decode(data), dtype=dt).reshape(shape).copy()
        return {k: _dec(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_dec(x) for x in v]
    return v


def encode_value(value: Any) -> str:
    """The plain (JSON) text of a cacheable value."""
    return json.dumps(_enc(value), separators=(",", ":"))


def decode_value(text: str) -> Any:
    return _dec(json.loads(text))


def _checksum(key: str, namespace: str, text: str) -> str | None:
    """The keyed MAC of a row (None without a usable key)."""
    return signing.mac(key, namespace, text)


def _report(path: Path, kind: str, message: str) -> None:
    """One line on stderr, once per cache file and kind of problem per process (also from pool workers)."""
    if (str(path), kind) in _REPORTED:
        return
    _REPORTED.add((str(path), kind))
    print(f"warning: cache {path}: {message}", file=sys.stderr, flush=True)


class Cache:
    """A persistent key -> value store. ``Cache(None)`` uses :func:`default_path`. Every failure of the
    cache file makes it slower (bypassed or rebuilt), never wrong: see the module docstring."""

    def __init__(self, path: str | Path | None = None):
        self.path = Path(path) if path is not None else default_path()
        self._conn: sqlite3.Connection | None = None
        self._off = False          # bypassed: every get misses, every put is dropped
        self._readonly = False
        self.hits = 0
        self.misses = 0
        self.rejected = 0          # rows that failed their checksum or did not decode

    # -------------------------------------------------------------- opening
    def _create(self) -> None:
        """A new cache file appears complete (schema marker in place) or not at all
        (:func:`results.atomic_create`), so a concurrent opener never takes a half-made file for
        somebody else's."""
        from .results import atomic_create

        def build(tmp: Path) -> None:
            conn = sqlite3.connect(tmp, isolation_level=None)
            try:
                # born in WAL mode (kept in the file): openers never switch the journal mode, which
                # needs an exclusive lock that concurrent openers can deadlock on (SQLite then
                # answers "database is locked" at once, whatever the busy timeout)
                conn.execute("PRAGMA journal_mode=WAL")
                for sql in _TABLES:
                    conn.execute(sql)
                conn.execute("INSERT OR IGNORE INTO meta (name, value) VALUES ('schema', ?)", (SCHEMA,))
            finally:
                conn.close()

        atomic_create(self.path, build)

    def _open(self) -> sqlite3.Connection:
        if signing.user_key() is None:
            raise _NoKey()
        if not self.path.exists():
            self._create()
        if self.path.is_file() and self.path.stat().st_size == 0 \
                and not Path(f"{self.path}-wal").exists():
            raise _Foreign("an empty file that drivetrain did not make")
        if not self.path.is_file():
            raise _Foreign("not a regular file")
        conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
        try:
            # look before touching: somebody else's file must be left byte for byte as it was
            try:
                tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            except sqlite3.DatabaseError as exc:
                if "not a database" in str(exc) or "malformed" in str(exc) or "file is encrypted" in str(exc):
                    raise _Foreign(f"not an SQLite database ({exc})") from None
                raise
            if "meta" in tables:
                row = conn.execute("SELECT value FROM meta WHERE name = 'schema'").fetchone()
                if row is not None and row[0] in _OLDER:
                    _report(self.path, "old", f"a drivetrain cache of schema {row[0]}; its rows are discarded")
                    conn.execute("DELETE FROM rows")
                    conn.execute("UPDATE meta SET value = ? WHERE name = 'schema'", (SCHEMA,))
                elif row is None or row[0] != SCHEMA:
                    raise _Foreign(f"schema {row[0] if row else 'unknown'!r}, expected {SCHEMA!r}")
            else:
                raise _Foreign(f"tables {', '.join(sorted(tables))[:80]}" if tables else "a database without tables")
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            for sql in _TABLES:
                conn.execute(sql)
            conn.execute("INSERT OR IGNORE INTO meta (name, value) VALUES ('schema', ?)", (SCHEMA,))
        except BaseException:
            conn.close()
            raise
        return conn

    def _open_retrying(self, attempts: int = 8) -> sqlite3.Connection:
        """:meth:`_open`, again after a short wait while the file is locked by another opener (SQLite
        returns a lock conflict it judges a deadlock at once, without its busy timeout)."""
        import random
        import time

        for k in range(attempts):
            try:
                return self._open()
            except sqlite3.OperationalError as exc:
                if k == attempts - 1 or not ("locked" in str(exc) or "busy" in str(exc)):
                    raise
                time.sleep(random.uniform(0.02, 0.1) * 2 ** k)
        raise AssertionError("unreachable")

    def _connect(self) -> sqlite3.Connection | None:
        if self._off:
            return None
        if self._conn is not None:
            return self._conn
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._conn = self._open_retrying()
        except _NoKey:
            _report(self.path, "key", "caching is off for this run (no usable signing key, see the line above)")
            self._off = True
        except _Foreign as exc:
            _report(self.path, "foreign", f"not a drivetrain cache ({exc}); left as it is, caching is off for "
                    "this run (point $DRIVETRAIN_CACHE at a new file)")
            self._off = True
        except sqlite3.DatabaseError as exc:
            kind = "readonly" if ("readonly" in str(exc) or "read-only" in str(exc) or "unable to open" in str(exc)) else "failed"
            _report(self.path, kind, f"cannot be used ({exc}); left as it is, caching is off for this run")
            self._off = True
        except OSError as exc:
            _report(self.path, "os", f"cannot be opened ({exc.strerror or exc}); caching is off for this run")
            self._off = True
        return self._conn

    def __getstate__(self):  # a connection cannot cross a process boundary; reopen lazily
        state = self.__dict__.copy()
        state["_conn"] = None
        return state

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def _run(self, what: str, fn, default):
        """Run a database operation; a failing file is reported and bypassed."""
        conn = self._connect()
        if conn is None:
            return default
        try:
            return fn(conn)
        except sqlite3.DatabaseError as exc:
            if what == "write" and ("readonly" in str(exc) or "read-only" in str(exc)):
                _report(self.path, "readonly", f"cannot be written ({exc}); results are not cached this run")
                self._readonly = True
                return default
            _report(self.path, "failed", f"{what} failed ({exc}); caching is off for this run")
            self.close()
            self._off = True
            return default

    # -------------------------------------------------------------- rows
    def _decode_row(self, key: str, namespace: str, text: str, checksum: str) -> tuple[bool, Any]:
        if not signing.verify(checksum, key, namespace, text):
            self.rejected += 1
            _report(self.path, f"checksum-{key}", f"row {key[:12]} failed its signature (edited, forged or "
                    "corrupt); recomputed")
            return False, None
        try:
            return True, decode_value(text)
        except (ValueError, TypeError, KeyError) as exc:
            self.rejected += 1
            _report(self.path, f"decode-{key}", f"row {key[:12]} does not decode ({str(exc)[:60]}); recomputed")
            return False, None

    def _fetch(self, keys: list[str]) -> dict[str, Any]:
        def q(conn):
            found = {}
            for i in range(0, len(keys), 500):
                chunk = keys[i:i + 500]
                marks = ",".join("?" * len(chunk))
                for k, ns, text, cs in conn.execute(
                        f"SELECT key, namespace, value, checksum FROM rows WHERE key IN ({marks})", chunk):
                    ok, v = self._decode_row(k, ns, text, cs)
                    if ok:
                        found[k] = v
            return found
        return self._run("read", q, {})

    def get(self, key: str) -> Any | None:
        return self._fetch([key]).get(key)

    def __contains__(self, key: str) -> bool:
        return key in self._fetch([key])

    def put(self, key: str, value: Any, namespace: str = "") -> None:
        self.put_many([(key, value)], namespace)

    def get_or_compute(self, namespace: str, payload: Any, fn: Callable[[], Any],
                       check: Callable[[Any], bool] | None = None) -> Any:
        """Return the cached value for (namespace, payload), computing and storing it on a miss."""
        return self.get_or_compute_status(namespace, payload, fn, check)[0]

    def get_or_compute_status(self, namespace: str, payload: Any, fn: Callable[[], Any],
                              check: Callable[[Any], bool] | None = None) -> tuple[Any, bool]:
        """(value, came from the cache) for (namespace, payload). ``check(value)``: whether a cached
        value has the structure its use needs; one that has not is reported and recomputed."""
        key = make_key(namespace, payload)
        found = self._fetch([key])
        if key in found and check is not None and not _checked(check, found[key]):
            self.rejected += 1
            _report(self.path, f"structure-{key}", f"row {key[:12]} has the wrong structure; recomputed")
            del found[key]
        if key in found:
            self.hits += 1
            return found[key], True
        self.misses += 1
        value = fn()
        self.put(key, value, namespace)
        return value, False

    def get_many(self, namespace: str, payloads: list[Any],
                 check: Callable[[Any], bool] | None = None) -> tuple[list[str], list[Any | None]]:
        """Keys of many payloads and their cached values (None on a miss or a value failing ``check``),
        in one query per 500."""
        keys = [make_key(namespace, p) for p in payloads]
        found = self._fetch(keys)
        values = [found.get(k) for k in keys]
        if check is not None:
            bad = [i for i, v in enumerate(values) if v is not None and not _checked(check, v)]
            for i in bad:
                _report(self.path, f"structure-{keys[i]}", f"row {keys[i][:12]} has the wrong structure; recomputed")
                values[i] = None
            self.rejected += len(bad)
        self.hits += sum(v is not None for v in values)
        self.misses += sum(v is None for v in values)
        return keys, values

    def put_many(self, items: list[tuple[str, Any]], namespace: str = "") -> None:
        """Store many (key, value) pairs in one transaction."""
        if not items or self._readonly:
            return
        rows = []
        for k, v in items:
            text = encode_value(v)
            tag = _checksum(k, namespace, text)
            if tag is None:            # no usable key: nothing is stored that could not be trusted later
                return
            rows.append((k, namespace, text, tag))

        def w(conn):
            conn.execute("BEGIN")
            try:
                conn.executemany("INSERT OR REPLACE INTO rows (key, namespace, value, checksum) VALUES (?, ?, ?, ?)", rows)
                conn.execute("COMMIT")
            except BaseException:
                conn.execute("ROLLBACK")
                raise
        self._run("write", w, None)

    def __len__(self) -> int:
        return self._run("read", lambda conn: conn.execute("SELECT COUNT(*) FROM rows").fetchone()[0], 0)


def _checked(check: Callable[[Any], bool], value: Any) -> bool:
    try:
        return bool(check(value))
    except (KeyError, TypeError, ValueError, IndexError, AttributeError):
        return False


def has_numbers(*names: str) -> Callable[[Any], bool]:
    """A ``check``: the value is a mapping with a finite number under each name."""
    def check(v: Any) -> bool:
        return isinstance(v, dict) and all(isinstance(v.get(n), (int, float)) and not isinstance(v.get(n), bool)
                                           and np.isfinite(v[n]) for n in names)
    return check


class _NoKey(Exception):
    """No usable signing key (:func:`drivetrain.signing.user_key` reported why)."""


class _Foreign(Exception):
    """The file is an SQLite database that is not (this version of) ours."""
