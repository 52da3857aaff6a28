"""Checkpoints of a long optimisation: plain JSON, signed, in a folder the run owns.

A killed study restarted with the same command resumes from its checkpoints. They are data, never code
(no pickles: a planted file cannot run anything), and each carries the run's signature (a digest of the
config and of the code that computes it) and a keyed MAC (:mod:`drivetrain.signing`) over signature,
name and content. A checkpoint that is unreadable, of another run or version, or edited or forged by
another tool is ignored with one warning line and that part of the run starts afresh (evaluations are
cached, so little is lost); a run without a usable key keeps no checkpoints.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from .. import results, signing


class Checkpoints:
    def __init__(self, folder: Path, signature: str):
        self.folder, self.signature = Path(folder), signature
        self._warned: set[str] = set()

    def _warn(self, name: str, why: str) -> None:
        if name not in self._warned:
            self._warned.add(name)
            print(f"warning: checkpoint {self.folder / name}: {why}; ignored, that part starts afresh",
                  file=sys.stderr, flush=True)

    def save(self, name: str, data: Any) -> None:
        text = json.dumps(data, sort_keys=True, allow_nan=True)
        tag = signing.mac(self.signature, name, text)
        if tag is None:
            return
        doc = json.dumps({"run": self.signature, "name": name, "mac": tag, "data": text})
        results.atomic_write(self.folder / name, lambda p: p.write_text(doc))

    def load(self, name: str) -> Any | None:
        """The data saved under ``name`` by this run, or None (absent, or not trustworthy: reported)."""
        path = self.folder / name
        if not path.is_file():
            return None
        try:
            doc = json.loads(path.read_text())
            ok = (isinstance(doc, dict) and doc.get("run") == self.signature and doc.get("name") == name
                  and isinstance(doc.get("data"), str))
        except (OSError, ValueError, UnicodeDecodeError):
            self._warn(name, "unreadable")
            return None
        if not ok:
            self._warn(name, "not written by this run (its signature differs)")
            return None
        if not signing.verify(doc.get("mac"), self.signature, name, doc["data"]):
            self._warn(name, "its MAC does not match (edited or forged)")
            return None
        try:
            return json.loads(doc["data"])
        except ValueError:
            self._warn(name, "unreadable")
            return None
