"""Housing acceleration from bearing forces: impulse responses from inertances (thesis Eq. 3.9) and the
multiple-input response (Eq. 3.10-3.11) by FFT convolution.

Impulse responses. The forces are sampled at dt, so the housing is needed on [0, f_N], f_N = 1 / (2 dt):
the FRF must reach f_N (else the run stops: an inertance does not decay at high frequency, its mass
line, so the band above the FRF cannot be taken as zero). The lines are put on the grid k f_N / M,
M = round(f_N / df) (spacing ~ the FRF's; linear interpolation of the complex lines, exact where the
grids coincide), and h = irfft(A) over L = 2 M samples is the discrete impulse response, whose DTFT
passes through every line. Three things make it a good one:

* DC: the DC line is made real (a real impulse response has a real spectrum there);
* mass line and Nyquist: a discrete system's spectrum is periodic, and the inertance is neither zero
  nor real at f_N (the mass line D, the high-frequency asymptote, plus the tails of the modes), so
  the periodic spectrum would jump at f_N and h would ring as (-1)^n / n, never decaying: the line
  values stay right but between the lines, where the DTFT of the truncated h is read by the
  convolution of a long record, errors of several per cent appear (measured: 2-6 % RMS against the
  exact modal response). So the dynamic part A - D is tapered to zero over the top ``taper`` of the
  band (a raised cosine; default from 0.8 f_N) while D is kept: the spectrum reaches f_N real and
  smooth, D stays in h[0] (a constant inertance is D delta[n]: the force's instantaneous effect) and
  the band below 0.8 f_N is untouched. D is fitted as Re A = D + E / f^2 over the top 20 % of the
  FRF band (the upper residual of modal analysis). The taper spreads the jump of h at t = 0 over a
  few samples on both sides: h is kept from ``lead`` samples before t = 0 (the convolution is shifted
  back by as much), so nothing acausal wraps onto the end;
* causality: the rest of h is the causal decay over L dt = 1 / df seconds; if it has not decayed
  (an FRF too coarse for its damping) it wraps onto the start: the energy of the last tenth is
  reported and a warning given above 1e-3 of the total.

MISO. a_j[n] = sum_k sum_m h_jk[m] F_k[n - m] for the 3 accelerations and the 24 forces, by
overlap-add FFT convolution (linear, not circular) over blocks of about 4 L samples: per block one FFT
per force and one inverse per output; the 72 impulse responses' spectra at the block length are
computed once and kept for every record of the study. Before the record, each force is taken as
held at its first value for L samples: the housing has then settled under the static load (no
start-up transient from a step that never happened); the response to a held load is zero since the
inertance is zero at 0 Hz.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import fft as sfft

from ..errors import InputError
from ..io.frf import FRFSet


def mass_line(frequency: np.ndarray, A: np.ndarray) -> np.ndarray:
    """The mass line D of each inertance (..., n_f): least squares Re A = D + E / f^2 over the top 20 %
    of the band (the upper residual of modal analysis)."""
    f = np.asarray(frequency, float)
    m = f >= 0.8 * f[-1]
    X = np.stack([np.ones(m.sum()), 1.0 / f[m] ** 2], axis=1)
    coef, *_ = np.linalg.lstsq(X, A[..., m].real.reshape(-1, m.sum()).T, rcond=None)
    return coef[0].reshape(A.shape[:-1])


@dataclass
class ImpulseResponses:
    """h[j, k, n]: response of acceleration j to a unit force sample on input k, at lag (n - lead) dt
    ((m/s^2)/N per sample); ``tail``: the energy fraction in the last tenth (wrap-around)."""

    h: np.ndarray
    dt: float
    lead: int
    tail: float

    @property
    def lags(self) -> np.ndarray:
        return (np.arange(self.h.shape[-1]) - self.lead) * self.dt


def impulse_responses(frf: FRFSet, dt: float, field: str = "frf", taper: float = 0.2,
                      lead: int = 64) -> ImpulseResponses:
    """Discrete impulse responses of the 3 x n_inputs pairs for forces sampled at dt (s)."""
    if not dt > 0:
        raise InputError("forces.dt", f"the time step must be > 0 s, got {dt}")
    f_n = 0.5 / dt
    if frf.f_max < f_n * (1 - 1e-9):
        raise InputError(field, f"the FRF reaches {frf.f_max:g} Hz but forces sampled at {1 / dt:g} Hz need it to "
                         f"{f_n:g} Hz (their Nyquist frequency): resample the forces to <= {2 * frf.f_max:g} Hz "
                         "or give an FRF to a higher frequency")
    M = max(2, int(round(f_n / frf.df)))
    grid = np.arange(M + 1) * (f_n / M)
    A = frf.A.reshape(-1, frf.frequency.size)
    if frf.frequency.size > M and np.allclose(grid, frf.frequency[:M + 1], rtol=0, atol=1e-9 * frf.df):
        Ag = A[:, :M + 1].copy()                  # the force's grid falls on the FRF lines
    else:
        Ag = np.array([np.interp(grid, frf.frequency, a.real) + 1j * np.interp(grid, frf.frequency, a.imag) for a in A])
    D = mass_line(grid, Ag)
    x = np.clip((grid - (1 - taper) * f_n) / (taper * f_n), 0.0, 1.0)
    w = 0.5 * (1 + np.cos(np.pi * x))             # 1 below (1 - taper) f_N, 0 at f_N
    Ag = D[:, None] + (Ag - D[:, None]) * w[None, :]
    Ag[:, 0] = Ag[:, 0].real
    Ag[:, -1] = Ag[:, -1].real
    h = np.roll(sfft.irfft(Ag, n=2 * M, axis=-1), lead, axis=-1)
    e = np.sum(h ** 2, axis=-1)
    tail = float(np.max(np.sum(h[:, -max(1, h.shape[-1] // 10):] ** 2, axis=-1) / np.maximum(e, 1e-300)))
    if tail > 1e-3:
        warnings.warn(f"the impulse responses have not decayed within 1/df = {1 / frf.df:g} s (last tenth holds "
                      f"{100 * tail:.2g} % of the energy): a finer FRF resolution would avoid the wrap-around")
    return ImpulseResponses(h.reshape(3, -1, 2 * M), dt, lead, tail)


def block_length(L: int, P: int) -> int:
    """The FFT length of the overlap-add convolution of a record of P samples with impulse responses
    of L samples: one block (the whole record) when that is no longer than a block of about 4 L,
    else the fast length >= 4 L. With 4 L the impulse responses' spectra are small enough to keep for
    every record (3 x 24 of them: 118 MB at 0.5 Hz lines and 25.6 kHz), and the forward and inverse
    transforms over the blocks cost about as much as over the whole record."""
    full = sfft.next_fast_len(P + L - 1, real=True)
    nb = sfft.next_fast_len(4 * L, real=True)
    return full if full <= nb else nb


def miso(ir: ImpulseResponses, forces: np.ndarray, hold: bool = True, workers: int | None = None,
         spectra: dict | None = None) -> np.ndarray:
    """Accelerations (3, N) of the forces (n_in, N) through the impulse responses, by overlap-add
    over blocks of :func:`block_length` (exact: a linear convolution, block by block).
    ``spectra``: a dict that keeps the impulse responses' FFTs per block length, for several records
    (windows, variants): a record then costs its forces' and outputs' transforms only (kept while
    they take less than 256 MB)."""
    h, lead = ir.h, ir.lead
    F = np.asarray(forces, float)
    n_in, N = F.shape
    if h.shape[:2] != (3, n_in):
        raise InputError("forces", f"{n_in} force channels for impulse responses of {h.shape[1]} inputs")
    L = h.shape[-1]
    pre = L if hold else 0
    P = pre + N                                   # the input: the held first value, then the record
    nb = block_length(L, P)
    B = nb - L + 1                                # input samples per block
    H = spectra.get(nb) if spectra is not None else None
    if H is None:
        H = sfft.rfft(h, n=nb, axis=-1, workers=workers)
        if spectra is not None and H.nbytes < 256 << 20:
            spectra[nb] = H
    y = np.zeros((3, P + L - 1))
    X = np.zeros((n_in, nb))
    for s0 in range(0, P, B):
        s1 = min(s0 + B, P)
        X[:] = 0.0
        held = max(0, min(s1, pre) - s0)          # samples of this block before the record
        if held:
            X[:, :held] = F[:, :1]
        if s1 > pre:
            X[:, held:s1 - s0] = F[:, max(s0, pre) - pre:s1 - pre]
        Fk = sfft.rfft(X, axis=-1, workers=workers)
        acc = np.zeros((3, nb // 2 + 1), complex)
        for j in range(3):
            for k in range(n_in):
                acc[j] += H[j, k] * Fk[k]
        n_out = min(nb, y.shape[1] - s0)
        y[:, s0:s0 + n_out] += sfft.irfft(acc, n=nb, axis=-1, workers=workers)[:, :n_out]
    return y[:, pre + lead:pre + lead + N]


def siso(ir: ImpulseResponses, j: int, k: int, force: np.ndarray, hold: bool = True) -> np.ndarray:
    """Input k to output j alone, for checks: the same convolution with a single impulse response."""
    one = ImpulseResponses(np.broadcast_to(ir.h[j, k], (3, 1, ir.h.shape[-1])).copy(), ir.dt, ir.lead, ir.tail)
    return miso(one, force[None, :], hold)[0]
