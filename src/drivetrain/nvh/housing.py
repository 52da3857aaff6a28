"""A synthetic gearbox housing: a seeded modal model that stands in for the manufacturer's FE model
(thesis §3.4.1), so the gearshift-noise method runs without proprietary data.

The thesis' Nastran model of engine and transmission, free-free, has about 300 modes in 0-4 kHz, 50 of
them below 1 kHz. This model has, on the bearings of the DCT layout (the sedan's eight A-H by default)
and the measurement point P, three directions each:

* six suspension modes of the powertrain as a rigid body on its engine mounts (6-16 Hz, damping
  ratio 0.15): the rigid-body shapes of a body of ``mass_kg`` and radius of gyration ``gyration_m``
  about the centroid of the nodes, mass-normalised. A free-free model would put them at 0 Hz; the
  mounts keep the static bearing loads from producing a rigid-body acceleration (inertance -> 0 at
  0 Hz), as on the car;
* ``n_modes`` flexible modes with ``n_below_1k`` of them below 1 kHz: counts growing as f^alpha
  (alpha from the two counts), frequencies jittered, damping ratios uniform in ``zeta_range``; shapes
  smooth random fields over the node positions (three plane waves with random directions and
  phases, wavelength shrinking as 1/sqrt(f)), scaled by modal masses log-uniform in
  ``modal_mass_kg``.

Inertance (Eq. 3.8) of the response direction j of P to the force direction k on bearing b:
A(w) = sum_r phi_Pj,r phi_bk,r (-w^2) / (w_r^2 - w^2 + 2 i zeta_r w_r w): it tends to the mass line
sum_r phi phi (no decay at high frequency) and to 0 at 0 Hz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..io.frf import FRFSet

DEFAULT_NODES = {  # m, global frame of Fig. 3.6 (X along the shafts): the sedan's bearings, for forces
    # from a file; with the forces of a DCT run its layout's bearing positions replace them
    "A": (0.0, -0.014, 0.079), "B": (0.2, -0.014, 0.079), "C": (0.0, 0.070, -0.026), "D": (0.2, 0.070, -0.026),
    "E": (0.0, 0.0, 0.0), "F": (0.22, 0.0, 0.0), "G": (0.04, 0.09, 0.08), "H": (0.2, 0.09, 0.08),
}
DEFAULT_POINT = (0.12, 0.16, 0.14)


@dataclass(frozen=True)
class Housing:
    seed: int = 2021
    n_modes: int = 300
    n_below_1k: int = 50
    f_first_Hz: float = 180.0
    f_top_Hz: float = 4000.0
    zeta_range: tuple[float, float] = (0.01, 0.03)
    mount_Hz: tuple[float, ...] = (6.0, 8.0, 10.0, 12.0, 14.0, 16.0)
    mount_zeta: float = 0.15
    mass_kg: float = 120.0
    gyration_m: float = 0.18
    modal_mass_kg: tuple[float, float] = (30.0, 400.0)
    nodes: dict = field(default_factory=lambda: dict(DEFAULT_NODES))
    point: tuple[float, float, float] = DEFAULT_POINT

    def __post_init__(self):
        if not 0 < self.n_below_1k < self.n_modes:
            raise InputError("frf.housing.n_below_1k", f"must be in (0, n_modes = {self.n_modes}), got {self.n_below_1k}")
        if not 0 < self.f_first_Hz < 1000.0 < self.f_top_Hz:
            raise InputError("frf.housing", "needs f_first_Hz < 1000 Hz < f_top_Hz")
        if not 0 < self.zeta_range[0] <= self.zeta_range[1] < 1:
            raise InputError("frf.housing.zeta_range", f"must satisfy 0 < low <= high < 1, got {self.zeta_range}")
        if not self.nodes:
            raise InputError("frf.housing.nodes", "needs the position of at least one bearing")
        for b, x in self.nodes.items():
            if len(x) != 3 or not all(math.isfinite(v) and abs(v) < 10.0 for v in x):
                raise InputError(f"frf.housing.nodes.{b}", f"must be a position (x, y, z) in m inside 10 m, got {x}")

    def modes(self):
        """(omega (n,) rad/s, zeta (n,), Phi_P (3, n), Phi_B (n_bearings, 3, n)) in SI (mass-normalised,
        1/sqrt(kg)); the bearings in the order of ``nodes``."""
        rng = np.random.default_rng(self.seed)
        X = np.array(list(self.nodes.values()) + [self.point], float)                # (n_b + 1, 3)
        nn = X.shape[0]
        # suspension modes: rigid-body shapes about the centroid
        c = X.mean(axis=0)
        rel = X - c
        shapes = []
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            shapes.append(np.tile(e, (nn, 1)) / math.sqrt(self.mass_kg))
        J = self.mass_kg * self.gyration_m ** 2
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            shapes.append(np.cross(e, rel) / math.sqrt(J))
        rigid = np.stack(shapes, axis=-1)                                           # (nn, 3, 6)
        w_mount = 2 * np.pi * np.asarray(self.mount_Hz, float)
        # flexible modes: N(f) = n_below_1k (f / 1 kHz)^alpha, alpha from N(f_top) = n_modes
        alpha = math.log(self.n_modes / self.n_below_1k) / math.log(self.f_top_Hz / 1000.0)
        r = np.arange(1, self.n_modes + 1)
        f_nom = 1000.0 * (r / self.n_below_1k) ** (1.0 / alpha)
        lo = self.f_first_Hz
        f_nom = np.where(r <= self.n_below_1k, lo + (1000.0 - lo) * (r - 0.5) / self.n_below_1k, f_nom)
        jitter = rng.uniform(-0.35, 0.35, r.size) * np.gradient(f_nom)
        f = np.sort(np.clip(f_nom + jitter, lo, self.f_top_Hz))
        zeta = rng.uniform(*self.zeta_range, r.size)
        lam = 1.2 * np.sqrt(self.f_first_Hz / f)                                    # wavelength, m
        flex = np.empty((nn, 3, r.size))
        for m in range(r.size):
            n = rng.normal(size=(3, 3))
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            ph = rng.uniform(0, 2 * np.pi, 3)
            amp = rng.normal(size=(3, 3))                                           # (wave, direction)
            wave = np.cos(2 * np.pi / lam[m] * (X @ n.T) + ph)                      # (nn, 3 waves)
            psi = wave @ amp                                                         # (nn nodes, 3 dirs)
            m_r = math.exp(rng.uniform(*np.log(self.modal_mass_kg)))
            flex[:, :, m] = psi / np.max(np.abs(psi)) / math.sqrt(m_r)
        Phi = np.concatenate([rigid, flex], axis=-1)
        omega = np.concatenate([w_mount, 2 * np.pi * f])
        zeta_all = np.concatenate([np.full(w_mount.size, self.mount_zeta), zeta])
        return omega, zeta_all, Phi[-1], Phi[:-1]

    def frf(self, f_max_Hz: float = 12800.0, df_Hz: float = 0.5) -> FRFSet:
        """The inertance set on 0..f_max_Hz every df_Hz (a consistent FRF set, writable as UFF58)."""
        if not (df_Hz > 0 and f_max_Hz > 10 * df_Hz):
            raise InputError("frf.f_max_Hz", f"needs f_max_Hz > 10 df_Hz > 0, got {f_max_Hz}, {df_Hz}")
        n = int(round(f_max_Hz / df_Hz))
        freq = np.arange(n + 1) * df_Hz
        omega, zeta, PP, PB = self.modes()
        return FRFSet(freq, inertance(omega, zeta, PP, PB, 2 * np.pi * freq), tuple(self.nodes),
                      source=f"synthetic housing (seed {self.seed}, {omega.size} modes)")


def inertance(omega, zeta, PP, PB, w) -> np.ndarray:
    """A[j, b, k, f] = sum_r PP[j, r] PB[b, k, r] (-w^2) / (w_r^2 - w^2 + 2 i zeta_r w_r w)."""
    w = np.asarray(w, float)
    G = (-w[None, :] ** 2) / (omega[:, None] ** 2 - w[None, :] ** 2 + 2j * zeta[:, None] * omega[:, None] * w[None, :])
    W = np.einsum("jr,bkr->jbkr", PP, PB).reshape(-1, omega.size)                    # (9 n_b, n_modes)
    return (W @ G).reshape(3, PB.shape[0], 3, w.size)


def node_positions(geo, point=DEFAULT_POINT) -> dict[str, tuple[float, float, float]]:
    """Bearing positions (x, y, z) in m from the DCT's bearing geometry (shaft centres and spans)."""
    out = {}
    for shaft in geo.shafts.values():
        y, z = shaft.centre
        out[shaft.bearings[0]] = (0.0, float(y), float(z))
        out[shaft.bearings[1]] = (float(shaft.span), float(y), float(z))
    return out


