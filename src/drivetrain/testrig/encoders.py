"""Incremental encoders (thesis §8.2.2, Eq. 8.1, Fig. 8.13): x4 quadrature decoding of the A/B/Z lines
(with their complements), index re-synchronisation, angle and speed.

Conventions (README "Rig data"): one revolution is 4 n_div counts (every edge of A and B counts);
turning in the encoder's positive direction A leads B by a quarter period, so the phase
p = count mod 4 gives (A, B) = (0, 0), (1, 0), (1, 1), (0, 1) for p = 0..3; Z is high over count
0 of each revolution (the index). Written by hand: the decoding a cRIO's counter does in FPGA has no
maintained Python package.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

_PHASE_OF_AB = np.array([0, 3, 1, 2])      # index 2A + B -> phase p


@dataclass
class Decoded:
    """Counts (int64, 4 n_div per revolution, zero at the index), the quadrature errors (a sample
    where both A and B changed: an edge was missed), the index re-synchronisations (the count at an
    index pulse was not a whole number of revolutions, by ``index_slip`` counts in total), and the
    lines found broken (a complement pair that stopped being complementary)."""
    counts: np.ndarray
    quadrature_errors: int = 0
    index_resyncs: int = 0
    index_slip: int = 0
    indexed: bool = True
    broken_lines: list[str] = field(default_factory=list)

    @property
    def errors(self) -> int:
        return self.quadrature_errors + self.index_resyncs


def _pair(true: np.ndarray, comp: np.ndarray | None, name: str, glitch_fraction: float) -> tuple[np.ndarray, list[str], int]:
    """The logic level of one line from the line and its complement: where they agree (both high or
    both low) the pair is faulty at that sample. A pair faulty at more than ``glitch_fraction`` of the
    samples is broken: the wire that stopped switching is flagged and the other one is used."""
    if comp is None:
        return true, [], 0
    bad = true == comp
    n_bad = int(bad.sum())
    if n_bad <= glitch_fraction * true.size:
        return true, [], n_bad
    edges_t = int(np.count_nonzero(np.diff(true)))
    edges_c = int(np.count_nonzero(np.diff(comp)))
    if edges_t >= edges_c:
        return true, [f"{name}_n"], 0
    return 1.0 - comp, [name], 0


def decode_quadrature(A: np.ndarray, B: np.ndarray, Z: np.ndarray | None, n_div: int, *,
                      A_n: np.ndarray | None = None, B_n: np.ndarray | None = None, Z_n: np.ndarray | None = None,
                      prefix: str = "", glitch_fraction: float = 0.01) -> Decoded:
    """x4 decoding of sampled A/B(/Z) lines (0/1) into counts referenced to the index.

    Between two samples the phase may move by -1, 0, +1 (an edge of A or B); a move by 2 means both
    lines changed (the encoder outran the sampling): it is counted as a quadrature error and taken
    as two counts in the direction of the last motion. The first index pulse sets the count to 0;
    at every later pulse a count that is not a whole number of revolutions is a slip: it is
    corrected (re-synchronised) and counted. With complements, a broken wire is flagged and the
    healthy wire of its pair is used."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    broken = []
    A, br, gA = _pair(A, A_n, f"{prefix}A", glitch_fraction)
    broken += br
    B, br, gB = _pair(B, B_n, f"{prefix}B", glitch_fraction)
    broken += br
    if Z is not None:
        Z, br, _ = _pair(np.asarray(Z, float), Z_n, f"{prefix}Z", glitch_fraction)
        broken += br
    eA, eB = int(np.count_nonzero(np.diff(A))), int(np.count_nonzero(np.diff(B)))
    if min(eA, eB) == 0 and max(eA, eB) > 8:
        dead = "A" if eA == 0 else "B"
        raise InputError(f"{prefix}{dead}", f"line {dead} never switches while the other has {max(eA, eB)} edges "
                         "(broken line? give its complement channel to decode from it)")
    p = _PHASE_OF_AB[(2 * A + B).astype(int)]
    dp = np.diff(p) % 4
    step = np.where(dp == 1, 1, np.where(dp == 3, -1, 0)).astype(np.int64)
    jump = dp == 2
    n_jump = int(jump.sum())
    if n_jump:
        # direction of the last motion before each double step
        last = np.maximum.accumulate(np.where(step != 0, np.arange(step.size), -1))
        direction = np.where(last >= 0, step[np.maximum(last, 0)], 1)
        step = np.where(jump, 2 * direction, step)
    counts = np.concatenate([[0], np.cumsum(step)]).astype(np.int64)
    rev = 4 * int(n_div)
    resyncs = slip = 0
    indexed = False
    if Z is not None:
        Zb = np.asarray(Z) > 0.5
        rises = np.flatnonzero(Zb & ~np.concatenate([[False], Zb[:-1]]))
        if rises.size:
            indexed = True
            counts = counts - counts[rises[0]]          # Z is high over count 0
            corr = np.zeros(counts.size, np.int64)
            total = 0
            for i in rises[1:]:                       # one pulse per revolution: a short loop
                c = int(counts[i]) - total
                e = c - rev * int(round(c / rev))
                if e:
                    resyncs += 1
                    slip += abs(e)
                    total += e
                    corr[i:] = total
            counts = counts - corr
    if not indexed:
        warnings.warn(f"encoder {prefix.rstrip('_') or 'lines'}: no index pulse, angles are relative to the first sample")
    return Decoded(counts, n_jump + gA + gB, resyncs, slip, indexed, broken)


def counts_to_angle(counts: np.ndarray, n_div: int) -> np.ndarray:
    """Angle (rad) of 4 n_div counts per revolution."""
    return np.asarray(counts, float) * (2 * math.pi / (4 * n_div))


def window_speed(t: np.ndarray, counts: np.ndarray, n_div: int, window_s: float,
                 hop_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(window centre times, speed in rad/s) from count differences over windows of ``window_s``
    (every ``hop_s``, default non-overlapping): omega = 2 pi (c_end - c_start)/(4 n_div (t_end - t_start)).
    The quantisation error is at most one count per window."""
    t = np.asarray(t, float)
    dt = t[1] - t[0]
    n = max(1, int(round(window_s / dt)))
    h = n if hop_s is None else max(1, int(round(hop_s / dt)))
    if n >= t.size:
        raise InputError("window_s", f"speed window {window_s} s is longer than the acquisition ({t[-1] - t[0]:.3g} s)")
    i0 = np.arange(0, t.size - n, h)
    i1 = i0 + n
    w = (counts[i1] - counts[i0]).astype(float) * (2 * math.pi / (4 * n_div)) / (t[i1] - t[i0])
    return 0.5 * (t[i0] + t[i1]), w
