"""Content-addressed cache of expensive evaluations (SQLite in WAL mode, safe across processes).

A key is the SHA-256 of a canonical JSON encoding of ``(namespace, payload, version)``; NumPy arrays
in the payload are hashed by dtype, shape and bytes. Values are pickled. WAL mode lets several worker
processes read while one writes; writes retry while the database is busy.
"""
from __future__ import annotations

import hashlib
import json
import os
import pickle
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__

_SCHEMA = "CREATE TABLE IF NOT EXISTS entries (key TEXT PRIMARY KEY, namespace TEXT, value BLOB, created REAL DEFAULT (julianday('now')))"


def default_path() -> Path:
    """``$DRIVETRAIN_CACHE`` or ``~/.cache/drivetrain/cache.sqlite``."""
    env = os.environ.get("DRIVETRAIN_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "drivetrain" / "cache.sqlite"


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


class Cache:
    """A persistent key -> value store. ``Cache(None)`` uses :func:`default_path`."""

    def __init__(self, path: str | Path | None = None):
        self.path = Path(path) if path is not None else default_path()
        self._conn: sqlite3.Connection | None = None
        self.hits = 0
        self.misses = 0

    def _connect(self) -> sqlite3.Connection:
        if self._conn is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            conn = sqlite3.connect(self.path, timeout=30.0, isolation_level=None)
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=NORMAL")
            conn.execute(_SCHEMA)
            self._conn = conn
        return self._conn

    def __getstate__(self):  # a connection cannot cross a process boundary; reopen lazily
        state = self.__dict__.copy()
        state["_conn"] = None
        return state

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def get(self, key: str) -> Any | None:
        row = self._connect().execute("SELECT value FROM entries WHERE key = ?", (key,)).fetchone()
        return None if row is None else pickle.loads(row[0])

    def __contains__(self, key: str) -> bool:
        return self._connect().execute("SELECT 1 FROM entries WHERE key = ?", (key,)).fetchone() is not None

    def put(self, key: str, value: Any, namespace: str = "") -> None:
        blob = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        self._connect().execute("INSERT OR REPLACE INTO entries (key, namespace, value) VALUES (?, ?, ?)",
                                (key, namespace, blob))

    def get_or_compute(self, namespace: str, payload: Any, fn: Callable[[], Any]) -> Any:
        """Return the cached value for (namespace, payload), computing and storing it on a miss."""
        key = make_key(namespace, payload)
        row = self._connect().execute("SELECT value FROM entries WHERE key = ?", (key,)).fetchone()
        if row is not None:
            self.hits += 1
            return pickle.loads(row[0])
        self.misses += 1
        value = fn()
        self.put(key, value, namespace)
        return value

    def get_many(self, namespace: str, payloads: list[Any]) -> tuple[list[str], list[Any | None]]:
        """Keys of many payloads and their cached values (None on a miss), in one query per 500."""
        keys = [make_key(namespace, p) for p in payloads]
        found: dict[str, Any] = {}
        conn = self._connect()
        for i in range(0, len(keys), 500):
            chunk = keys[i:i + 500]
            marks = ",".join("?" * len(chunk))
            for k, v in conn.execute(f"SELECT key, value FROM entries WHERE key IN ({marks})", chunk):
                found[k] = pickle.loads(v)
        values = [found.get(k) for k in keys]
        self.hits += sum(v is not None for v in values)
        self.misses += sum(v is None for v in values)
        return keys, values

    def put_many(self, items: list[tuple[str, Any]], namespace: str = "") -> None:
        """Store many (key, value) pairs in one transaction."""
        if not items:
            return
        rows = [(k, namespace, pickle.dumps(v, protocol=pickle.HIGHEST_PROTOCOL)) for k, v in items]
        conn = self._connect()
        conn.execute("BEGIN")
        try:
            conn.executemany("INSERT OR REPLACE INTO entries (key, namespace, value) VALUES (?, ?, ?)", rows)
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise

    def __len__(self) -> int:
        return self._connect().execute("SELECT COUNT(*) FROM entries").fetchone()[0]
