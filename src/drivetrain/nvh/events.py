"""Gearshift events (thesis §3.5.1, Fig. 3.12-3.13, 3.16-3.17), acceleration peaks and clunk metrics (§3.6).

The five inner events that make the acceleration peaks of a shift, detected from the time histories of
a DCT run (so they also work on results of recorded manoeuvres):

engagement        gear engagement: the sleeve teeth meet the gear's dogs (the first entry into dog
                  indexing or engaged after the free flight) and, as ``lockup_s``, the sleeve on its
                  end stop;
disengagement     the sleeve pulls its teeth out of the dogs;
on_coming_start   the capacity of a clutch rises from zero while the other clutch holds (cross-shift):
                  its crossing of ``capacity_threshold``, traced back to the foot of the ramp;
off_going_end     the capacity of a clutch falls to zero while the other one holds (the same, forward);
zero_crossing     the torque through the dogs of an engaged, loaded path changes sign (backlash
                  recovery): the time the teeth meet the other flank (the dog backlash index of
                  Fig. 3.13/3.17 passes from beyond -1 to beyond +1 or back).

From a force history alone (no states), events are the impacts: bursts of the load rate sum_k |dF_k|
over ``threshold`` robust standard deviations (median + k 1.4826 MAD) of its own distribution.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

KINDS = ("engagement", "disengagement", "on_coming_start", "off_going_end", "zero_crossing", "impact")
LABELS = {"engagement": "gear engagement", "disengagement": "gear disengagement",
          "on_coming_start": "on-coming clutch start", "off_going_end": "off-going clutch end",
          "zero_crossing": "torque zero crossing", "impact": "impact"}
FLY, DOG_INDEX, ENGAGED, RING_INDEX = 3, 4, 5, 2


@dataclass
class Event:
    time: float
    kind: str
    gear: str = ""
    unit: int = 0
    lockup_s: float = math.nan
    label: str = ""
    extra: dict = field(default_factory=dict)


def gear_of(gear_sync, gear_side, gears, sync: int, side: int) -> str:
    hit = np.flatnonzero((gear_sync == sync) & (gear_side == side))
    return str(gears[hit[0]]) if hit.size else ""


def from_dct(d, x_end: float, capacity_threshold: float = 0.5) -> list[Event]:
    """Events of one variant of a DCT result (xarray Dataset without the variant dimension)."""
    t = d.time.values
    gears = d.gear.values
    g_sync, g_side, g_clutch = d.gear_sync.values, d.gear_side.values, d.gear_clutch.values
    phase = d.sync_phase.values.astype(int)
    side = d.sync_side.values.astype(int)
    sleeve = np.abs(d.sleeve_position.values) * 1e-3
    out: list[Event] = []
    for i, s in enumerate(d.sync.values.astype(int)):
        ph = phase[i]
        armed = True
        for k in np.flatnonzero(ph[1:] != ph[:-1]) + 1:          # the phase changes only
            p, k_prev = ph[k], ph[k - 1]
            if p == FLY and k_prev == RING_INDEX:
                armed = True
            if p in (DOG_INDEX, ENGAGED) and k_prev == FLY and armed:
                armed = False
                g = gear_of(g_sync, g_side, gears, s, side[i, k])
                after = np.flatnonzero((ph[k:] == ENGAGED) & (sleeve[i, k:] >= x_end - 1e-4))
                lock = float(t[k + after[0]]) if after.size else math.nan
                out.append(Event(float(t[k]), "engagement", g, int(s), lock))
            if k_prev == ENGAGED and p != ENGAGED:
                out.append(Event(float(t[k]), "disengagement", gear_of(g_sync, g_side, gears, s, side[i, k - 1]), int(s)))
                armed = True
    C = d.clutch_capacity.values
    clutches = [str(c) for c in d.clutch.values]
    thr = capacity_threshold
    for c in range(2):
        other = C[1 - c]
        up = np.flatnonzero((C[c][:-1] <= thr) & (C[c][1:] > thr) & (other[1:] > thr)) + 1
        down = np.flatnonzero((C[c][:-1] > thr) & (C[c][1:] <= thr) & (other[1:] > thr)) + 1
        foot = C[c] <= 1e-6 * thr                      # the capacity has not started / has ended
        for k in up:                                  # back to the foot of the ramp: where it started
            j = k
            while j > 0 and not foot[j]:
                j -= 1
            out.append(Event(float(t[j]), "on_coming_start", _path_gear(d, clutches[c], k), c + 1))
        for k in down:                                # on to the foot: where it ended
            j = k
            while j < t.size - 1 and not foot[j]:
                j += 1
            out.append(Event(float(t[j]), "off_going_end", _path_gear(d, clutches[c], k - 1), c + 1))
    # backlash recovery in the dogs of an engaged, loaded path: the flank the teeth bear on (+1 beyond
    # index +1, -1 beyond -1, held while they cross the play) changes within a stretch of loaded engagement
    index = d.backlash_index.values
    for i, s in enumerate(d.sync.values.astype(int)):
        for sd in (-1, 1):
            g = gear_of(g_sync, g_side, gears, s, sd)
            if not g:
                continue
            c = clutches.index(str(g_clutch[list(gears).index(g)]))
            loaded = (phase[i] == ENGAGED) & (side[i] == sd) & (C[c] > thr)
            sign = np.where(index[i] > 1.0, 1, np.where(index[i] < -1.0, -1, 0)) * loaded
            starts = np.concatenate(([True], loaded[1:] != loaded[:-1]))
            held = _held_within(sign, starts)
            flip = np.flatnonzero((held[1:] * held[:-1] < 0) & ~starts[1:] & loaded[1:]) + 1
            for k in flip:
                out.append(Event(float(t[k]), "zero_crossing", g, int(s)))
    out.sort(key=lambda e: e.time)
    return out


def _held_within(x: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Each zero of x replaced by the last non-zero value before it in the same stretch (stretches
    begin where ``starts``), 0 before the first one of its stretch."""
    n = np.arange(x.size)
    last = np.maximum.accumulate(np.where(x != 0, n, -1))
    first = np.maximum.accumulate(np.where(starts, n, 0))
    return np.where(last >= first, x[np.maximum(last, 0)], 0)


def _path_gear(d, clutch: str, k: int) -> str:
    """The gear engaged (dogs in) on the primary shaft of ``clutch`` at sample k."""
    for g, s, sd, c in zip(d.gear.values, d.gear_sync.values, d.gear_side.values, d.gear_clutch.values):
        if str(c) == clutch and int(d.sync_phase.values[list(d.sync.values).index(s), k]) == ENGAGED \
                and int(d.sync_side.values[list(d.sync.values).index(s), k]) == int(sd):
            return str(g)
    return ""


def impacts(t: np.ndarray, F: np.ndarray, threshold: float = 8.0, separation: float = 0.02) -> list[Event]:
    """Impacts in a force history (n_inputs, N): onsets of sum_k |dF_k| above median + threshold x
    1.4826 MAD, at least ``separation`` s apart."""
    r = np.sum(np.abs(np.diff(F, axis=1)), axis=0)
    med = np.median(r)
    mad = 1.4826 * np.median(np.abs(r - med)) + 1e-12 * max(1.0, float(np.max(r)))
    hot = np.flatnonzero(r > med + threshold * mad)
    out, last = [], -np.inf
    for k in hot:
        if t[k] - last >= separation:
            out.append(Event(float(t[k]), "impact"))
        last = t[k]
    return out


def label_events(events: list[Event], phases: dict[str, tuple[float, float]]) -> None:
    """Names that identify an event across the variants of a batch: kind, gear, the phase of the
    manoeuvre it falls in, and a count when the same kind and gear repeat in that phase."""
    seen: dict[str, int] = {}
    for e in events:
        ph = next((n for n, (a, b) in phases.items() if a <= e.time <= b), "")
        base = f"{LABELS[e.kind]} {e.gear}".strip() + (f" ({ph})" if ph else "")
        seen[base] = seen.get(base, 0) + 1
        e.label = base if seen[base] == 1 else f"{base} #{seen[base]}"


def clunk_metrics(t: np.ndarray, a: np.ndarray, window: np.ndarray, events: list[Event],
                  before: float = 5e-3, after: float = 50e-3) -> tuple[np.ndarray, np.ndarray]:
    """Peak-to-peak and RMS (n_events, 3) of each acceleration component in [t_e - before, t_e + after]
    (NaN where that interval is not inside one output window of uniform samples)."""
    ptp = np.full((len(events), 3), np.nan)
    rms = np.full((len(events), 3), np.nan)
    for i, e in enumerate(events):
        m = (t >= e.time - before) & (t <= e.time + after)
        if m.sum() < 4 or np.unique(window[m]).size != 1 or window[m][0] < 0:
            continue
        w = window[m][0]
        inside = t[window == w]
        if inside[0] > e.time - before + 1e-9 or inside[-1] < e.time + after - 1e-9:
            continue
        seg = a[:, m]
        ptp[i] = seg.max(axis=1) - seg.min(axis=1)
        rms[i] = np.sqrt(np.mean(seg ** 2, axis=1))
    return ptp, rms


def peaks(t: np.ndarray, a: np.ndarray, window: np.ndarray, events: list[Event], threshold: float = 4.0,
          separation: float = 0.01, reach: float = 0.06) -> list[tuple[float, float, int]]:
    """Acceleration peaks (time, |a| m/s^2, index of the nearest event within ``reach`` s or -1):
    maxima of |a| above ``threshold`` x its RMS in each window, at least ``separation`` s apart."""
    from scipy.signal import find_peaks

    out = []
    times = np.array([e.time for e in events])
    for w in np.unique(window[window >= 0]):
        m = window == w
        tw, mag = t[m], np.sqrt(np.sum(a[:, m] ** 2, axis=0))
        if tw.size < 3:
            continue
        dt = float(np.median(np.diff(tw)))
        thr = threshold * np.sqrt(np.mean(mag ** 2))
        idx, _ = find_peaks(mag, height=thr, distance=max(1, int(separation / dt)))
        for k in idx:
            j = int(np.argmin(np.abs(times - tw[k]))) if times.size else -1
            near = j if j >= 0 and abs(times[j] - tw[k]) <= reach else -1
            out.append((float(tw[k]), float(mag[k]), near))
    return out
