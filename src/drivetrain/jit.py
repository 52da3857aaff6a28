"""Compiled kernels with one source: numba for speed, plain NumPy for the reference path.

Component laws and their assembly are written once, in "ufunc style": arithmetic, ``np.tanh``,
``np.abs``, ``np.minimum`` ... and the four helpers below instead of ``if``/``np.where`` and fancy
scatters. Called from Python with arrays they run vectorised over all instances of a component type
(and over time samples, for derived outputs): the NumPy reference path. Compiled by numba they run
as scalar code inside a loop over the instances: the fast path. The helpers have a NumPy meaning in
Python and a scalar meaning under numba (``numba.extending.overload``):

    sel(c, a, b)          np.where(c, a, b)       |  a if c else b
    add_at(f, i, v)       np.add.at(f, i, v)      |  f[i] += v
    pick(y, i)            y[i] (per sample over time) | y[i]
    rows(P, vt)           one vectorised pass     |  range(P.shape[0])
    each(P, vt)           a pass per instance     |  range(P.shape[0])
    prow(P, r) / irow(I, r)  P.T (P.T[..., None] over time) | P[r]
    entry(T, i, j)        T[i.astype(int), j]     |  T[int(i), j]

Compiled functions are cached on disk (``cache=True``) so a machine compiles once; the cache lives
in ``$DRIVETRAIN_NUMBA_CACHE`` (default ``~/.cache/drivetrain/numba``) under a hash of every module
listed in :data:`JIT_MODULES`. numba checks only the timestamp of the file that holds a cached
function, not of the files of the functions it calls; keying the folder by the sources of all of them
means an edit anywhere in the compiled chain can never load stale machine code.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import types
from pathlib import Path

import numpy as np

# every module whose functions are compiled (directly or through calls): their sources key the cache
JIT_MODULES = ("drivetrain.jit", "drivetrain.autodiff", "drivetrain.mechanics.laws", "drivetrain.mechanics.bdf",
               "drivetrain.dct.components", "drivetrain.dct.network")


def _source_hash() -> str:
    h = hashlib.sha256()
    for name in JIT_MODULES:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.origin and os.path.isfile(spec.origin):
            h.update(Path(spec.origin).read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    base = os.environ.get("DRIVETRAIN_NUMBA_CACHE")
    root = Path(base) if base else Path.home() / ".cache" / "drivetrain" / "numba"
    return root / _source_hash()


import numba  # noqa: E402
from numba import types as nbtypes  # noqa: E402
from numba.extending import overload, register_jitable  # noqa: E402

try:
    _dir = cache_dir()
    _dir.mkdir(parents=True, exist_ok=True)
    if os.access(_dir, os.W_OK):
        numba.config.CACHE_DIR = str(_dir)
except OSError:  # an unwritable home: numba falls back to its own locators (or compiles each time)
    pass

JIT_OPTIONS = dict(cache=True, error_model="numpy", fastmath=False, nogil=True)


def njit(fn=None, *, inline: bool = False):
    """numba.njit with the package's options (disk cache, NumPy error model: 1/0 -> inf, no exception);
    ``inline``: inlined into compiled callers (no call boundary, no reference counting of arguments)."""
    opts = dict(JIT_OPTIONS, inline="always") if inline else JIT_OPTIONS
    if fn is None:
        return lambda f: numba.njit(**opts)(f)
    return numba.njit(**opts)(fn)


def jitable(fn=None, *, inline: bool = False):
    """A law or kernel of one source: a plain Python (NumPy) function when called from Python, compiled
    into its caller under numba (``numba.extending.register_jitable``). ``inline``: inlined at the IR
    level, which removes the reference counting of the array arguments at every call (measured: a
    component kernel call cost ~100 ns that way, for ~5 ns of arithmetic)."""
    opts = {k: v for k, v in JIT_OPTIONS.items() if k not in ("cache", "nogil")}
    if inline:
        opts["inline"] = "always"
    if fn is None:
        return lambda f: register_jitable(**opts)(f)
    return register_jitable(**opts)(fn)


def specialise(template, name: str, module: str, **globals_):
    """A compiled copy of ``template`` whose global names ``globals_`` are bound to other (compiled)
    functions: a generic algorithm (the BDF integrator) calling one model's kernels without passing
    functions as arguments (numba cannot cache those). ``name`` must be unique: it keys the cache."""
    g = dict(template.__globals__)
    g.update(globals_)
    fn = types.FunctionType(template.__code__, g, name, template.__defaults__, template.__closure__)
    fn.__qualname__ = name
    fn.__module__ = module
    fn.__doc__ = template.__doc__
    return njit(fn)


# --------------------------------------------------------------------------- one-source helpers
class _Vec:
    """Marker row of a vectorised pass: over instances (``over_time`` False) or instances x time."""

    def __init__(self, over_time: bool):
        self.over_time = over_time


_VEC = (_Vec(False),)
_VEC_T = (_Vec(True),)


class _Row:
    """Marker of one instance's pass in Python (:func:`each`): its parameters and indices as scalars."""

    def __init__(self, r: int, over_time: bool):
        self.r, self.over_time = r, over_time


def sel(c, a, b):
    """np.where(c, a, b); under numba, for scalars, ``a if c else b``. Arrays are aligned on their
    leading (instance) axis: over time, a per-instance value (n,) meets a per-sample condition (n, n_t)."""
    # getattr, not np.ndim: this runs ~50 times per right-hand side of the NumPy reference
    nc, na, nb = getattr(c, "ndim", 0), getattr(a, "ndim", 0), getattr(b, "ndim", 0)
    if nc == 2 and (na == 1 or nb == 1):
        a = a[:, None] if na == 1 else a
        b = b[:, None] if nb == 1 else b
    elif nc == 1 and (na == 2 or nb == 2):
        c = c[:, None]
    return np.where(c, a, b)


@overload(sel)
def _sel(c, a, b):
    if isinstance(c, nbtypes.Boolean):
        def impl(c, a, b):
            return a if c else b
        return impl

    def impl_arr(c, a, b):
        return np.where(c, a, b)
    return impl_arr


def add_at(f, i, v):
    """f[i] += v with repeated indices accumulated (np.add.at); over time with a per-sample index
    (i of shape (n, n_t), a body chosen by a discrete state), f[i[k, t], t] += v[k, t]."""
    if f is None:                      # outputs-only pass over time: the rates are not wanted
        return
    i = np.asarray(i)
    if f.ndim == 2 and i.ndim == 2:
        np.add.at(f, (i, np.arange(f.shape[1])[None, :]), v)
    else:
        np.add.at(f, i, v)


@overload(add_at)
def _add_at(f, i, v):
    def impl(f, i, v):
        f[i] += v
    return impl


def rows(P, over_time=False):
    """The passes over a component table: one vectorised pass in Python (none if the table is empty)."""
    if P.shape[0] == 0:
        return ()
    return _VEC_T if over_time else _VEC


@overload(rows)
def _rows(P, over_time=False):
    def impl(P, over_time=False):
        return range(P.shape[0])
    return impl


def each(P, over_time=False):
    """The passes over a component table one instance at a time, in Python too: for kernels that read
    a table of their own from their parameter row (a torque map, an engine map), which a pass
    vectorised over instances cannot slice."""
    return tuple(_Row(r, over_time) for r in range(P.shape[0]))


@overload(each)
def _each(P, over_time=False):
    def impl(P, over_time=False):
        return range(P.shape[0])
    return impl


def prow(P, r):
    """Parameters of a pass: P.T (a column per instance; over time, broadcastable against (n, n_t));
    of an :func:`each` pass, the instance's row."""
    if isinstance(r, _Row):
        return P[r.r]
    return P.T[:, :, None] if r.over_time else P.T


@overload(prow)
def _prow(P, r):
    def impl(P, r):
        return P[r]
    return impl


def irow(I, r):
    """Indices of a pass: I.T (index arrays per instance); of an :func:`each` pass, the instance's row."""
    if isinstance(r, _Row):
        return I[r.r]
    return I.T


@overload(irow)
def _irow(I, r):
    def impl(I, r):
        return I[r]
    return impl


def ival(x):
    """An index read from a float state (a mode code, a body number) as an integer."""
    return np.asarray(x).astype(np.int64)


@overload(ival)
def _ival(x):
    def impl(x):
        return np.int64(x)
    return impl


def entry(T, i, j):
    """T[i, j] of a constant integer table for a row index held as a float (a discrete state in z)."""
    return T[np.asarray(i).astype(np.int64), j]


@overload(entry)
def _entry(T, i, j):
    def impl(T, i, j):
        return T[int(i), j]
    return impl


def pick(y, i):
    """y[i]; over time (y of shape (n, n_t)) with a per-sample index i of shape (..., n_t), the entry of
    each sample: y[i, t] (a body index chosen by a discrete state that changes along the run)."""
    i = np.asarray(i)
    if y.ndim == 2 and i.ndim == 2:
        return y[i, np.arange(y.shape[1])[None, :]]
    return y[i]


@overload(pick)
def _pick(y, i):
    def impl(y, i):
        return y[i]
    return impl
