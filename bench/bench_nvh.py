"""Speed of the MISO housing response (thesis Eq. 3.10-3.11): 24 bearing-force inputs to 3
accelerations over 30 s at 25.6 kHz on the synthetic housing, the first record (the impulse
responses' spectra computed) and a further one (spectra kept), each also as a multiple of one real
FFT of the whole record timed in the same run.

    python bench/bench_nvh.py [--seconds 30] [--repeat 3]

Targets: the MISO under 2 s on this machine; a further record at most 40 FFT-equivalents.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from rich.console import Console
from rich.table import Table
from scipy import fft as sfft


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from drivetrain.nvh.housing import Housing
    from drivetrain.nvh.miso import impulse_responses, miso

    fs = 25600.0
    t0 = time.perf_counter()
    frf = Housing().frf(f_max_Hz=fs / 2, df_Hz=0.5)
    t_frf = time.perf_counter() - t0
    t0 = time.perf_counter()
    ir = impulse_responses(frf, 1 / fs)
    t_ir = time.perf_counter() - t0
    N = int(args.seconds * fs)
    F = np.random.default_rng(0).normal(0, 100.0, (24, N))
    from drivetrain.nvh.miso import block_length

    L = ir.h.shape[-1]
    n_fft = sfft.next_fast_len(N + 2 * L + ir.lead - 1, real=True)      # one transform of the whole record
    nb = block_length(L, N + L)
    cold, warm, fft1 = [], [], []
    for _ in range(args.repeat):
        spectra: dict = {}
        t0 = time.perf_counter()
        miso(ir, F, spectra=spectra)              # the impulse responses' spectra computed
        cold.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        miso(ir, F, spectra=spectra)              # kept: a second window or variant of a study
        warm.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        sfft.rfft(F[0], n=n_fft)
        fft1.append(time.perf_counter() - t0)
    f1 = min(fft1)
    blocks = -(-(N + L) // (nb - L + 1))
    tab = Table(title=f"nvh MISO: 24 inputs -> 3 outputs, {args.seconds:g} s at 25.6 kHz ({N} samples)")
    for c in ("step", "s", "FFT-equivalents"):
        tab.add_column(c, justify="right")
    tab.add_row("synthetic housing FRF set (306 modes, 72 pairs, 25 601 lines)", f"{t_frf:.2f}", "")
    tab.add_row(f"impulse responses (72 x {L} samples)", f"{t_ir:.2f}", "")
    tab.add_row(f"MISO, first record (best of {args.repeat}; {blocks} blocks of {nb}: 72 spectra + "
                f"{blocks} x (24 + 3) FFTs)", f"{min(cold):.2f}", f"{min(cold) / f1:.0f}")
    tab.add_row("MISO, a further record (spectra kept), target <= 40 FFT-equivalents", f"{min(warm):.2f}",
                f"{min(warm) / f1:.0f}")
    tab.add_row(f"one real FFT of the whole record ({n_fft})", f"{f1:.4f}", "1")
    Console(width=150).print(tab)


if __name__ == "__main__":
    main()
