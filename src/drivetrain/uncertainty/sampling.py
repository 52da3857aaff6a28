"""Sampling of uncertain parameters (thesis §2.2.3) and FRF envelopes over the samples.

Unit samples xi in [-1, 1] scale the parameters as v_e (1 + u xi_e):
* ``montecarlo``: uniform on [-1, 1], or normal with sigma = 1/3 (so sigma = u/3, §2.2.3);
* ``lhs``: Latin hypercube from ``scipy.stats.qmc.LatinHypercube`` (uniform, or mapped through the
  normal quantile with sigma = 1/3);
* ``factorial``: the 2^k full factorial design at the corners +-1.
"""
from __future__ import annotations

import itertools
import multiprocessing as mp
import os
from concurrent.futures import ThreadPoolExecutor
from typing import Literal

import numpy as np
from scipy.stats import norm, qmc

from ..errors import InputError
from ..mechanics.lumped import LumpedModel
from ..parallel import one_blas_thread
from .frf import FrfKind, convert, receptance_direct, sample_evaluator

Method = Literal["montecarlo", "lhs", "factorial"]
Distribution = Literal["uniform", "normal"]
MAX_FACTORIAL_FACTORS = 16


def unit_samples(method: Method, n_params: int, n: int, seed: int | np.random.SeedSequence,
                 distribution: Distribution = "uniform") -> np.ndarray:
    """Unit samples of shape (n, n_params) (2^n_params rows for ``factorial``)."""
    if method == "factorial":
        if n_params > MAX_FACTORIAL_FACTORS:
            raise InputError("uncertainty.methods", f"a 2^k full factorial with k = {n_params} uncertain "
                             f"parameters needs {2 ** n_params} runs; at most k = {MAX_FACTORIAL_FACTORS}")
        return np.array(list(itertools.product((-1.0, 1.0), repeat=n_params)))
    rng = np.random.default_rng(seed)
    if method == "montecarlo":
        if distribution == "uniform":
            return rng.uniform(-1.0, 1.0, size=(n, n_params))
        return rng.normal(0.0, 1.0 / 3.0, size=(n, n_params))
    if method == "lhs":
        u01 = qmc.LatinHypercube(d=n_params, seed=rng).random(n)
        if distribution == "uniform":
            return 2.0 * u01 - 1.0
        return norm.ppf(u01, scale=1.0 / 3.0)
    raise InputError("uncertainty.methods", f"unknown sampling method '{method}'")


def sample_values(model: LumpedModel, xi: np.ndarray, level_percent: float,
                  uncertain: np.ndarray | None = None) -> np.ndarray:
    """Parameter samples v_e (1 + u xi_e) for the uncertain elements; (S, ne)."""
    mask = np.ones(len(model.values), bool) if uncertain is None else np.asarray(uncertain, bool)
    full = np.zeros((xi.shape[0], len(model.values)))
    full[:, mask] = xi
    return model.values * (1.0 + level_percent / 100.0 * full)


def envelope(H: np.ndarray, nominal: np.ndarray) -> dict[str, np.ndarray]:
    """Envelopes over the sample axis 0 of H (S, F): real, imaginary, modulus and phase relative to
    the nominal (rad, to be added to the nominal phase). Vectorised; phase extremes via the monotone
    tan of the relative angle where every sample lies in the nominal's half plane."""
    re, im = H.real, H.imag
    out = {"re_lo": re.min(0), "re_hi": re.max(0), "im_lo": im.min(0), "im_hi": im.max(0)}
    a2 = re * re + im * im
    out["mod_lo"], out["mod_hi"] = np.sqrt(a2.min(0)), np.sqrt(a2.max(0))
    rel = H * np.conj(nominal)
    rr, ri = rel.real, rel.imag
    half = np.all(rr > 0, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = ri / rr
    ph_lo, ph_hi = np.arctan(q.min(0)), np.arctan(q.max(0))
    if not np.all(half):
        ang = np.angle(rel[:, ~half])
        ph_lo[~half], ph_hi[~half] = ang.min(0), ang.max(0)
    out["ph_lo"], out["ph_hi"] = ph_lo, ph_hi
    return out


def _default_threads() -> int:
    """All usable cores in the main process; 1 inside a worker process (the pool is parallel already)."""
    if mp.parent_process() is not None:
        return 1
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def sampled_envelope(model: LumpedModel, omega: np.ndarray, j: int, k: int, values: np.ndarray,
                     kind: FrfKind = "receptance", nominal: np.ndarray | None = None,
                     block: int | None = None, threads: int | None = None) -> dict[str, np.ndarray]:
    """FRF envelope of parameter samples ``values`` (S, ne) on ``omega`` (F,), in blocks of
    frequencies sized to stay in cache (a loop over blocks, not over frequencies or samples). Blocks
    run on ``threads`` threads: NumPy releases the GIL inside its array operations."""
    omega = np.asarray(omega, float)
    if nominal is None:
        nominal = convert(receptance_direct(model, omega, j, k), omega, kind)
    S = values.shape[0]
    evaluate = sample_evaluator(model, j, k, values)
    block = block or max(16, int(2 ** 17 // max(S * max(1, model.n // 2), 1)))
    slices = [slice(start, start + block) for start in range(0, len(omega), block)]

    def one(sl: slice) -> dict[str, np.ndarray]:
        H = convert(evaluate(omega[sl]), omega[sl], kind)
        return envelope(H, nominal[sl])

    n_threads = min(len(slices), threads or _default_threads())
    if n_threads > 1:
        # one BLAS thread per worker thread: nested BLAS threads would oversubscribe the cores
        with one_blas_thread(), ThreadPoolExecutor(n_threads) as pool:
            parts = list(pool.map(one, slices))
    else:
        parts = [one(sl) for sl in slices]
    return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
