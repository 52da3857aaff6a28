"""Shared matplotlib style and figure helpers (Agg backend: figures are files, never windows)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .results import atomic_write  # noqa: E402

STYLE = {
    "figure.figsize": (8.0, 5.0),
    "figure.dpi": 110,
    "savefig.dpi": 130,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "font.size": 9,
    "axes.titlesize": 10,
    "legend.fontsize": 8,
    "legend.frameon": False,
    "lines.linewidth": 1.2,
}

# one colour per method/series, used consistently across studies
COLORS = {
    "nominal": "black",
    "interval": "tab:red",
    "interval_explicit": "tab:pink",
    "affine": "tab:blue",
    "affine_explicit": "tab:cyan",
    "montecarlo": "tab:gray",
    "lhs": "tab:green",
    "factorial": "tab:orange",
}


def figure(nrows: int = 1, ncols: int = 1, **kw):
    """A new figure in the shared style."""
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(nrows, ncols, **kw)
    fig.set_layout_engine("constrained")
    return fig, axes


def file_stems(names) -> dict[str, str]:
    """A safe, distinct file-name part for each name taken from a config (a key of a table): letters,
    digits, '-' and '_' kept, everything else (path separators, dots, spaces) turned into '_', cut to 40
    characters; a clash gets a number. A figure named after a config key never leaves its folder."""
    import re

    out, used = {}, set()
    for n in names:
        stem = re.sub(r"[^A-Za-z0-9_-]", "_", str(n))[:40] or "unnamed"
        base, k = stem, 2
        while stem in used:
            stem, k = f"{base}_{k}", k + 1
        used.add(stem)
        out[n] = stem
    return out


def save(fig, path: str | Path) -> Path:
    """Save a figure (format from the suffix) atomically and close it."""
    path = Path(path)
    with plt.rc_context(STYLE):
        atomic_write(path, lambda tmp: fig.savefig(tmp, format=path.suffix.lstrip(".") or "png"))
    plt.close(fig)
    return path
