"""Analysis of rig acquisitions (thesis ch. 8): spectra and orders of the torque (Fig. 8.25-8.28),
order tracking, transmission ratio and its ripple (Eq. 8.2, Fig. 8.29-8.30), coil flux from the
EMF (Eq. 7.24) with drift removal, induction, and the check of the ring magnets (§8.3.1).

All functions take SI arrays and are vectorised over samples. Written here because no maintained,
permissively licensed package does order tracking (rota-order is GPL) or the magnet check.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

TWO_PI = 2 * math.pi


# ----------------------------------------------------------------------------- spectra and orders
def amplitude_spectrum(t: np.ndarray, x: np.ndarray, band: tuple[float, float] = (0.0, np.inf)
                       ) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum (same unit as x: a sine of amplitude a reads a at its line) with a
    Hann window (amplitude-corrected, 2 |X_k| / sum w), lines within ``band`` (Hz), the mean removed."""
    x = np.asarray(x, float)
    dt = float(t[1] - t[0])
    w = np.hanning(x.size)
    X = np.fft.rfft((x - x.mean()) * w)
    f = np.fft.rfftfreq(x.size, dt)
    a = 2 * np.abs(X) / w.sum()
    keep = (f >= band[0]) & (f <= band[1])
    return f[keep], a[keep]


def highest_lines(f: np.ndarray, a: np.ndarray, n: int, min_f: float = 0.5, snr: float = 5.0,
                  floor_Hz: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """The ``n`` highest lines of a spectrum above ``min_f`` (Hz), highest first (Fig. 8.27: "the
    frequency of the first eleven highest peaks"): local maxima at least ``snr`` times the local floor
    (running median over ``floor_Hz``), so the random maxima on the skirt of a resonance or in broadband
    noise are not taken for lines. Returns (frequencies, amplitudes)."""
    from scipy.ndimage import median_filter
    from scipy.signal import find_peaks

    df = float(f[1] - f[0]) if f.size > 1 else 1.0
    floor = median_filter(a, size=max(3, int(round(floor_Hz / df)) | 1), mode="reflect")
    idx, _ = find_peaks(a)         # the band's end bins are never lines: the peak may lie outside
    idx = idx[(f[idx] >= min_f) & (a[idx] >= snr * floor[idx])]
    top = idx[np.argsort(a[idx])[::-1][:n]]
    # frequency between the bins: vertex of the parabola through the log amplitudes of the peak bin
    # and its neighbours (Gaussian interpolation; a Hann-windowed sine lands within ~2 % of a bin)
    lo, hi = np.maximum(top - 1, 0), np.minimum(top + 1, a.size - 1)
    la, lb, lc = (np.log(np.maximum(a[k], 1e-300)) for k in (lo, top, hi))
    den = la - 2 * lb + lc
    with np.errstate(invalid="ignore", divide="ignore"):
        shift = np.where((den < 0) & (lo < top) & (hi > top), 0.5 * (la - lc) / den, 0.0)
    return f[top] + np.clip(shift, -0.5, 0.5) * df, a[top]


@dataclass
class LineFamily:
    """Lines found across speeds: an order (f = order x rotor frequency) or a constant frequency."""
    kind: str                 # "order" or "constant"
    value: float              # order (-) or frequency (Hz)
    speeds: int               # distinct speed steps it appears at
    members: list[tuple[int, float, float]]   # (step index, frequency Hz, amplitude)


def classify_lines(f_rot: np.ndarray, lines: list[tuple[np.ndarray, np.ndarray]], tol: float,
                   min_speeds: int, df: float) -> tuple[list[LineFamily], list[LineFamily], list[tuple[int, float]]]:
    """Tell lines that move with speed from lines at a constant frequency (Fig. 8.27, §8.4).

    Each line (step j, frequency f) is a candidate order f/f_rot_j and a candidate constant frequency
    f. Both candidates are clustered across steps (single linkage: neighbours closer than ``tol``
    relative, or 1.5 frequency bins ``df`` for constant lines and 1.5 df/f_rot for orders); a cluster is
    a family when it holds lines from at least ``min_speeds`` distinct steps. A line is given to the
    family type that explains it with more distinct speeds (an order seen at 5 speeds beats a
    "constant" coincidence at 2); ties and lines in no family are returned as unexplained.
    Returns (orders, constant-frequency lines, unexplained (step, f))."""
    pts = [(j, float(fj), float(aj)) for j, (fs, As) in enumerate(lines) for fj, aj in zip(fs, As)]
    if not pts:
        return [], [], []

    def cluster(values: np.ndarray, abs_tol: np.ndarray) -> np.ndarray:
        """Single linkage on the sorted values: a new cluster where the gap exceeds the tolerance
        (so a resonance whose peak wanders over its bandwidth from step to step stays one line)."""
        order = np.argsort(values)
        v = values[order]
        gap = np.diff(v) > np.maximum(tol * v[1:], abs_tol[order][1:])
        labels = np.empty(values.size, int)
        labels[order] = np.concatenate([[0], np.cumsum(gap)])
        return labels

    step = np.array([p[0] for p in pts])
    f = np.array([p[1] for p in pts])
    o = f / f_rot[step]
    lab_o = cluster(o, 1.5 * df / f_rot[step])
    lab_f = cluster(f, np.full(f.size, 1.5 * df))

    def support(labels):
        return {lab: len(set(step[labels == lab])) for lab in set(labels)}

    so, sf = support(lab_o), support(lab_f)
    best_o = np.array([so[lab] for lab in lab_o])
    best_f = np.array([sf[lab] for lab in lab_f])
    is_o = (best_o >= min_speeds) & (best_o > best_f)
    is_f = (best_f >= min_speeds) & (best_f > best_o)

    def families(kind, labels, mask, vals):
        out = []
        for lab in sorted(set(labels[mask])):
            sel = mask & (labels == lab)
            members = [(int(step[i]), float(f[i]), pts[i][2]) for i in np.flatnonzero(sel)]
            n_sp = len({m[0] for m in members})
            if n_sp >= min_speeds:
                w = np.array([m[2] for m in members])
                out.append(LineFamily(kind, float(np.sum(vals[sel] * w) / np.sum(w)), n_sp, members))
        return sorted(out, key=lambda fam: fam.value)

    orders = families("order", lab_o, is_o, o)
    const = families("constant", lab_f, is_f, f)
    placed = {(m[0], m[1]) for fam in orders + const for m in fam.members}
    rest = [(int(s), float(v)) for s, v in zip(step, f) if (int(s), float(v)) not in placed]
    return orders, const, rest


def order_spectrum(t_angle: np.ndarray, theta: np.ndarray, t_x: np.ndarray, x: np.ndarray,
                   samples_per_rev: int, max_order: float) -> tuple[np.ndarray, np.ndarray]:
    """Order-tracked amplitude spectrum: x resampled at uniform angle steps of the rotor (theta(t)
    from its encoder, interpolated to x's sample times), over the largest whole number of revolutions,
    Hann window, FFT: lines at orders k / n_rev (cycles per revolution). Returns (orders, amplitude)."""
    th = np.interp(t_x, t_angle, theta)
    if np.any(np.diff(th) <= 0):
        # the rotor must turn one way; flip a backwards rotor, refuse a standstill or a reversal
        if np.all(np.diff(th) < 0):
            th = -th
        else:
            raise InputError("order_tracking", "the rotor reverses or stands still: no angle domain to resample to")
    n_rev = int(math.floor((th[-1] - th[0]) / TWO_PI))
    if n_rev < 1:
        raise InputError("order_tracking", f"the acquisition covers {(th[-1] - th[0]) / TWO_PI:.2f} revolutions, needs one")
    grid = th[0] + np.arange(n_rev * samples_per_rev) * (TWO_PI / samples_per_rev)
    xs = np.interp(grid, th, x)
    w = np.hanning(xs.size)
    X = np.fft.rfft((xs - xs.mean()) * w)
    orders = np.arange(X.size) / n_rev
    a = 2 * np.abs(X) / w.sum()
    keep = orders <= max_order
    return orders[keep], a[keep]


# ----------------------------------------------------------------------------- ratio
def ratio_ripple(tau: np.ndarray) -> float:
    """Eq. 8.2: ripple [%] = (max tau - min tau)/(2 max tau) x 100, of |tau| (the thesis' tau_1 = 2.6 is
    the magnitude of omega_s/omega_r). The thesis calls it the semi-amplitude w.r.t. the mean value;
    the equation divides by the maximum, as implemented."""
    a = np.abs(tau)
    return float((a.max() - a.min()) / (2 * a.max()) * 100)


def smooth_angle(t: np.ndarray, counts: np.ndarray, n_div: int, cutoff_Hz: float) -> tuple[np.ndarray, float]:
    """Encoder angle (rad) without its count staircase: the counts through a zero-phase 4th-order
    Butterworth low-pass at ``cutoff_Hz`` (the linear trend taken out first so the ends do not ring).
    The pass band is flat, so a modulation below the cut-off keeps its amplitude (a count-difference
    window would attenuate it by sinc(f T)). Returns (angle, mean speed rad/s)."""
    from scipy.signal import butter, sosfiltfilt

    theta = np.asarray(counts, float) * (TWO_PI / (4 * n_div))
    fs = 1.0 / float(t[1] - t[0])
    if cutoff_Hz >= 0.5 * fs:
        raise InputError("ratio_max_order", f"the low-pass at {cutoff_Hz:g} Hz must be below half the encoder "
                         f"sample rate ({0.5 * fs:g} Hz): lower ratio_max_order")
    trend = np.polyfit(t - t[0], theta, 1)
    sos = butter(4, cutoff_Hz, fs=fs, output="sos")
    return sosfiltfilt(sos, theta - np.polyval(trend, t - t[0])) + np.polyval(trend, t - t[0]), float(trend[0])


def smooth_speed(t: np.ndarray, counts: np.ndarray, n_div: int, cutoff_Hz: float) -> np.ndarray:
    """Speed (rad/s) at every sample: the derivative of :func:`smooth_angle`."""
    theta, _ = smooth_angle(t, counts, n_div, cutoff_Hz)
    return np.gradient(theta, t)


def transmission_ratio(t: np.ndarray, counts_sun: np.ndarray, counts_ring: np.ndarray, n_div_sun: int,
                       n_div_ring: int, cutoff_Hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """tau(t) = omega_sun/omega_ring (signed: -n_r/n_s for gear 1) from both encoders' speeds
    (:func:`smooth_speed`); the ends (three settling times of the filter) are dropped. Returns
    (t, omega_sun, omega_ring, tau)."""
    ws = smooth_speed(t, counts_sun, n_div_sun, cutoff_Hz)
    wr = smooth_speed(t, counts_ring, n_div_ring, cutoff_Hz)
    edge = min(int(math.ceil(3 / (cutoff_Hz * float(t[1] - t[0])))), t.size // 4)
    sl = slice(edge, t.size - edge)
    if np.any(np.abs(wr[sl]) < 1e-9):
        raise InputError("ratio", "the ring stands still during the acquisition: no transmission ratio")
    return t[sl], ws[sl], wr[sl], ws[sl] / wr[sl]


def order_cutoff_Hz(max_order: float, omega_ring: float) -> float:
    """The counts' low-pass (Hz) that keeps ring orders up to ``max_order`` at the ring's mean speed
    ``omega_ring`` (rad/s): a cut-off in orders, not in Hz, so a modulation of the ratio at a ring
    order keeps its amplitude at every speed (a fixed 40 Hz removed order 18 above 133 rpm)."""
    if not abs(omega_ring) > 1e-6:
        raise InputError("ratio", "the ring stands still during the acquisition (its encoder reads no motion): "
                         "no ring orders, no transmission ratio")
    return float(max_order * abs(omega_ring) / TWO_PI)


def synchronous_ratio(tau: np.ndarray, theta_ring: np.ndarray, max_order: float,
                      noise_factor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ratio as a function of the ring angle over one revolution: tau(t) resampled on the ring
    angle (8 max_order points per revolution), averaged over the whole revolutions of the record
    (time-synchronous averaging: what repeats with the ring, such as a modulation at a ring order,
    stays; the encoders' quantisation beats, at no fixed order, average out), its ring orders above
    ``max_order`` dropped, and of those below only the orders whose amplitude exceeds
    ``noise_factor`` times the band's median (the quantisation floor left after averaging) kept
    (less than one revolution: tau itself, warned).
    Returns (profile, kept orders, amplitude per order 0..max_order in units of tau). The Eq. 8.2
    ripple of the profile is the ripple of the ratio's ring-synchronous orders up to max_order."""
    th = np.abs(np.asarray(theta_ring, float) - theta_ring[0])
    n_rev = int(th[-1] // TWO_PI)
    K = int(max_order)
    if n_rev < 1:
        warnings.warn(f"ratio: the record covers {th[-1] / TWO_PI:.2f} ring revolutions, less than one: the ripple "
                      "is of the filtered ratio over time, not of its ring-synchronous orders")
        return np.asarray(tau, float), np.zeros(0, int), np.full(K + 1, np.nan)
    nb = 8 * max(K, 1)
    grid = np.arange(n_rev * nb) * (TWO_PI / nb)
    X = np.fft.rfft(np.interp(grid, th, tau).reshape(n_rev, nb).mean(axis=0))
    amp = 2 * np.abs(X[:K + 1]) / nb
    amp[0] /= 2
    keep = np.zeros(X.size, bool)
    keep[0] = True
    keep[1:K + 1] = amp[1:] > noise_factor * np.median(amp[1:])
    return np.fft.irfft(np.where(keep, X, 0.0), nb), np.flatnonzero(keep[1:K + 1]) + 1, amp


# ----------------------------------------------------------------------------- electromagnetics
def flux_from_emf(t: np.ndarray, V: np.ndarray, turns: int, theta_ring: np.ndarray) -> np.ndarray:
    """Coil flux (Wb) from its voltage by Eq. 7.24, V = -N dPhi/dt, integrated (trapezoid) with drift
    removal. The flux is periodic in the ring revolution (the gear returns to the same position), so
    over whole ring revolutions the voltage has zero mean and the flux its own mean: the amplifier
    offset (the voltage's mean there) is taken out before integrating and the flux's mean after.
    The whole revolutions [t_a, t_b] are taken inside the record (5 % margins, where a zero-phase
    filtered angle is exact) and their ends fall between samples: they are found on ``theta_ring``
    (the ring angle at the coil's sample times, smooth: :func:`smooth_angle`) and the integrals are
    interpolated to them, so the drift left is second order in the time step. With less than a
    revolution a least-squares line is taken out instead (less exact: warned)."""
    from scipy.integrate import cumulative_trapezoid

    V = np.asarray(V, float)
    th = np.asarray(theta_ring, float)
    th = np.maximum.accumulate(th if th[-1] >= th[0] else -th)
    T = t[-1] - t[0]
    t_a = t[0] + 0.05 * T
    th_a = float(np.interp(t_a, t, th))
    n_rev = math.floor((float(np.interp(t[-1] - 0.05 * T, t, th)) - th_a) / TWO_PI)
    psi = cumulative_trapezoid(V, t, initial=0.0)
    if n_rev < 1:
        warnings.warn("flux: the acquisition covers less than one ring revolution, drift removed by a linear fit")
        phi = -psi / turns
        return phi - np.polyval(np.polyfit(t, phi, 1), t)
    t_b = float(np.interp(th_a + n_rev * TWO_PI, th, t))
    offset = (np.interp(t_b, t, psi) - np.interp(t_a, t, psi)) / (t_b - t_a)
    phi = -(psi - offset * (t - t[0])) / turns
    chi = cumulative_trapezoid(phi, t, initial=0.0)
    return phi - (np.interp(t_b, t, chi) - np.interp(t_a, t, chi)) / (t_b - t_a)


@dataclass
class MagnetCheck:
    """Result of the ring-magnet check: ``suspect`` (magnet number 1..2 n_r, None when healthy), its
    ``angle_deg`` (ring frame, from the index), ``score`` (robust z-score of its residual energy),
    ``confidence`` (share of the residual energy within one magnet of the suspect), and the residual
    energy per magnet."""
    suspect: int | None
    angle_deg: float
    score: float
    confidence: float
    energy: np.ndarray


def ring_profile(phi_ring: np.ndarray, flux: np.ndarray, n_r: int, bins_per_magnet: int) -> np.ndarray:
    """Mean flux per ring-angle bin (2 n_r x bins_per_magnet bins over a revolution), the coil's ring
    frame angle ``phi_ring`` = coil angle - ring angle (which part of the ring faces the coil).
    Empty bins are filled by periodic interpolation."""
    nb = 2 * n_r * bins_per_magnet
    k = np.floor(np.mod(phi_ring, TWO_PI) / TWO_PI * nb).astype(int) % nb
    s = np.bincount(k, flux, nb)
    c = np.bincount(k, None, nb)
    prof = np.full(nb, np.nan)
    prof[c > 0] = s[c > 0] / c[c > 0]
    if np.any(c == 0):
        good = np.flatnonzero(c > 0)
        if good.size < nb // 2:
            raise InputError("magnet_check", "the acquisitions cover less than half a ring revolution")
        x = np.arange(nb)
        prof = np.interp(x, good, prof[good], period=nb)
    return prof


def magnet_check(profiles: list[np.ndarray], n_r: int, bins_per_magnet: int, threshold: float) -> MagnetCheck:
    """Find a wrongly magnetised ring magnet (§8.3.1) from flux profiles over the ring angle (one per
    coil, :func:`ring_profile`, each scaled to unit RMS). A healthy ring repeats every pole pair, so
    the median over the n_r pole pairs is the template; the residual energy of each magnet window,
    summed over the coils, is scored by its robust z-score against the other windows (median and
    MAD). The window with the largest energy is the suspect when its score exceeds ``threshold``."""
    nb = bins_per_magnet
    energy = np.zeros(2 * n_r)
    for p in profiles:
        p = (p - p.mean()) / (np.sqrt(np.mean((p - p.mean()) ** 2)) or 1.0)
        pairs = p.reshape(n_r, 2 * nb)
        res = pairs - np.median(pairs, axis=0)
        energy += np.sum(res.reshape(2 * n_r, nb) ** 2, axis=1)
    j = int(np.argmax(energy))
    others = np.delete(energy, [(j - 1) % (2 * n_r), j, (j + 1) % (2 * n_r)])
    med = float(np.median(others))
    mad = float(1.4826 * np.median(np.abs(others - med))) or 1e-30
    score = (energy[j] - med) / mad
    near = energy[[(j - 1) % (2 * n_r), j, (j + 1) % (2 * n_r)]]
    confidence = float(near.sum() / energy.sum()) if energy.sum() > 0 else 0.0
    # angle: energy-weighted centre of the three windows around the suspect
    w = np.maximum(near - med, 0.0)
    offs = np.array([-1.0, 0.0, 1.0])
    centre = j + 0.5 + (float(np.sum(w * offs) / w.sum()) if w.sum() > 0 else 0.0)
    angle = float(np.mod(centre * 180.0 / n_r, 360.0))
    suspect = j + 1 if score > threshold else None
    return MagnetCheck(suspect, angle, float(score), confidence, energy)
