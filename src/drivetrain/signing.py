"""Keyed signatures of what drivetrain writes and later reads back as trusted (cache rows, optimisation
checkpoints): HMAC-SHA256 with a per-user secret key.

A checksum can be recomputed by anyone who edits a file; a keyed MAC only by whoever holds the key. The
key is 32 random bytes in ``$DRIVETRAIN_KEY`` or ``~/.cache/drivetrain/key``, created on first use with
mode 0600 (readable by its owner only). A key file that others may read or write, that belongs to
another user, or that cannot be created is not used: whatever would need it (the cache, resuming a
checkpoint) is then switched off for the run with one line on stderr, never trusted without it.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import stat
import sys
from pathlib import Path

_KEY: dict[str, bytes | None] = {}
_REPORTED: set[str] = set()


def key_path() -> Path:
    env = os.environ.get("DRIVETRAIN_KEY")
    return Path(env) if env else Path.home() / ".cache" / "drivetrain" / "key"


def _report(message: str) -> None:
    if message not in _REPORTED:
        _REPORTED.add(message)
        print(f"warning: {message}", file=sys.stderr, flush=True)


def user_key() -> bytes | None:
    """The per-user secret (created on first use), or None (reported once) when it cannot be used."""
    path = key_path()
    if str(path) in _KEY:
        return _KEY[str(path)]
    key = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if not os.path.lexists(path):
            # written whole, then linked into place: a process starting at the same moment finds
            # either no key or the complete one (never an empty file)
            from .results import atomic_create

            atomic_create(path, lambda tmp: tmp.write_bytes(os.urandom(32)), mode=0o600)
        st = os.lstat(path)
        if not stat.S_ISREG(st.st_mode):
            _report(f"key {path}: not a regular file; the cache and checkpoints are off for this run")
        elif st.st_mode & 0o077 or (hasattr(os, "getuid") and st.st_uid != os.getuid()):
            _report(f"key {path}: readable or writable by others (mode {stat.S_IMODE(st.st_mode):o}) or "
                    "owned by another user; the cache and checkpoints are off for this run (chmod 600 it)")
        else:
            data = path.read_bytes()
            if len(data) < 16:
                _report(f"key {path}: shorter than 16 bytes; the cache and checkpoints are off for this run")
            else:
                key = data
    except OSError as exc:
        _report(f"key {path}: cannot be created or read ({exc.strerror or exc}); the cache and checkpoints "
                "are off for this run")
    _KEY[str(path)] = key
    return key


def mac(*parts: str) -> str | None:
    """HMAC-SHA256 (hex) of the parts, or None without a usable key."""
    key = user_key()
    if key is None:
        return None
    return hmac.new(key, "\x00".join(parts).encode(), hashlib.sha256).hexdigest()


def verify(tag: str | None, *parts: str) -> bool:
    """True when ``tag`` is the MAC of the parts under this user's key."""
    expected = mac(*parts)
    return expected is not None and isinstance(tag, str) and hmac.compare_digest(tag, expected)
