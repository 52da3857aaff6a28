"""Subdomain (Fourier series) model of the coaxial magnetic gear with linear materials (thesis §5.1,
in the spirit of Lubin, Mezani and Rezzoug, IEEE Trans. Magn. 46(7), 2010). No public implementation
exists; the derivation is written out here and checked against the FEM (tests/magnetics).

Geometry (carrier frame, pole 0 centred on theta = 0; radii R0..R7 of :class:`PMGDesign`):

    region 1  sun magnets     R1 < r < R2   mu_r = mu_pm, radial magnetisation Br m_s(theta - theta_s)
    region 2  inner air gap   R2 < r < R3
    slots k   between poles   R3 < r < R4   theta_k < theta < theta_k + w, k = 0..q-1 (air)
    region 3  outer air gap   R4 < r < R5
    region 4  ring magnets    R5 < r < R6   mu_r = mu_pm, Br m_r(theta - theta_r)

Steel poles are infinitely permeable (H_tangential = 0 on their surfaces). The yokes are infinitely
permeable (``steel_mu_r=None``: dA/dr = 0 at R1 and R6) or linear with mu_r = ``steel_mu_r``
(then the yoke annulus and the air of the bore / outside enter as a per-harmonic Robin condition).
Magnet gaps and segments (the variants of Fig. 6.2) enter through the Fourier coefficients of the
magnetisation pattern m(theta) (+1, -1, 0 in gaps); the magnet annulus keeps mu_pm throughout.

Equations (A = A_z, B_r = (1/r) dA/dtheta, B_theta = -dA/dr, B = mu0 mu_r H + Br):

    magnets:  lap A = (Br / r) dm/dtheta           (curl H = 0 with uniform mu_r)
    air:      lap A = 0
    interfaces: A and (1/mu_r) dA/dr continuous (H_theta = -(1/(mu0 mu_r)) dA/dr)

Per harmonic n (cos and sin alike) an annulus Ra < r < Rb carries c (r/Rb)^n + d (Ra/r)^n, plus in
the magnets the particular K f(r), f = r (n != 1) or r ln r (n = 1), K = Br n b_n/(1 - n^2) for the
cos part and -Br n a_n/(1 - n^2) for the sin part (m = sum a_n cos n theta + b_n sin n theta;
for n = 1 the denominator is 2). Eliminating the magnets and the yoke condition analytically
leaves, per harmonic, the relation a'(R2) = kappa a(R2) + s at the gap side of R2 (s from the
magnets), and with it the gap's Neumann-to-Dirichlet map at R3:  alpha_n = Z_n beta_n + S_n, where
alpha, beta are the harmonics of A and dA/dr at R3. The same at R4/R5 for the ring side.

In slot k (Neumann walls dA/dtheta = 0): A = sum_m R_km(r) cos(lambda_m (theta - theta_k)),
lambda_m = m pi / w, R_km = E (r/R4)^lambda + F (R3/r)^lambda (m >= 1), E + F ln(r/R3) (m = 0),
written through its values u_km = R_km(R3), v_km = R_km(R4); its radial derivatives at R3 and R4 are
a 2x2 map (T11 u + T12 v, T21 u + T22 v) per mode.

Coupling at R3 (and alike at R4): A continuous on each slot opening, projected on the slot modes,
u = P alpha (+ the gap's constant for m = 0); dA/dr of the gap equals the slot's on the openings
and zero on the pole faces, projected on the gap harmonics, beta = Q (T11 u + T12 v). With the gap
maps this gives one linear system in (u, v, c0) of size 2 q (M + 1) + 1, the last unknown the
constant of A in the outer gap and the last equation sum_k F_k0 = 0 (no net MMF round the carrier).
The matrix depends on the design only; the rotor angles enter the right-hand side, so one LU
factorisation serves every angle (vectorised over angles as columns).

Torques (N m) by the Maxwell stress on a circle in each gap, T = (L r^2/mu0) int B_r B_theta dtheta:
    T_sun  = -(pi L R3 / mu0) sum_n n (alpha_s beta_c - alpha_c beta_s)        at R3 (gap 2)
    T_ring = +(pi L R4 / mu0) sum_n n (alpha'_s beta'_c - alpha'_c beta'_s)    at R4 (gap 3)
and on the carrier independently, from the magnetic pressure B_theta^2/(2 mu0) on the slot walls
(the field at an infinitely permeable wall is normal to it; the pole faces are arcs and take no
torque): T_carrier = L sum_k int r (B_theta(r, left wall)^2 - B_theta(r, right wall)^2)/(2 mu0) dr.
The three sum to zero up to the series truncation (tested).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .geometry import PMGDesign
from .materials import MU0


def _harmonic_defaults(d: PMGDesign) -> tuple[int, int]:
    """Harmonics N of the gap series and modes M of each slot series: the gap series must resolve
    the slot openings (M ~ N w / pi), N a few times q. Within 0.2 % of the converged peak torque
    (N = 432, M = 32) for the thesis designs (tests)."""
    N = max(6 * d.q, 4 * max(d.n_s, d.n_r) + d.q, 60)
    w = 2 * math.pi / d.q * (1 - d.pole_arc_ratio)
    M = max(4, int(math.ceil(N * w / math.pi)) + 2)
    return N, M


def _sinc_int(x: np.ndarray, w: float) -> np.ndarray:
    """sin(x w)/x, finite at x = 0 (= w)."""
    return w * np.sinc(x * w / np.pi)


def _cosc_int(x: np.ndarray, w: float) -> np.ndarray:
    """(1 - cos(x w))/x = 2 sin^2(x w/2)/x, finite at x = 0 (= 0)."""
    return 0.5 * x * w * w * np.sinc(x * w / (2 * np.pi)) ** 2


def magnet_fourier(d: PMGDesign, body: str, n: np.ndarray, reversed_magnets: tuple[int, ...] = ()) -> np.ndarray:
    """Complex Fourier coefficients mu_n = (1/2 pi) int m(theta) e^{-i n theta} dtheta of the
    magnetisation pattern in the rotor's own frame (m = +-1 on the magnet arcs, 0 in gaps), n != 0.
    ``reversed_magnets``: numbers (1..2 n_p, magnet 1 starting at angle 0) of magnets mounted the wrong
    way round (the defect of thesis §8.3.1)."""
    sec = d.magnet_sectors(body)
    n_mag = 2 * (d.n_s if body == "sun" else d.n_r)
    per = len(sec) // n_mag                        # sectors (segments) per magnet, in magnet order
    for m in reversed_magnets:
        if not 1 <= m <= n_mag:
            raise InputError("reversed_magnets", f"{body} magnets are numbered 1..{n_mag}, got {m}")
    flip = np.ones(len(sec))
    for m in reversed_magnets:
        flip[(m - 1) * per:m * per] = -1.0
    a0 = np.array([s.a0 for s in sec])[:, None]
    a1 = np.array([s.a1 for s in sec])[:, None]
    sign = np.array([s.magnetisation for s in sec], float) * flip
    n = np.asarray(n, float)
    return sign @ ((np.exp(-1j * n * a0) - np.exp(-1j * n * a1)) / (2j * np.pi * n))


def _robin(n: np.ndarray, r_yoke_in: float, r_yoke_out: float, mu_region: float, mu_yoke: float | None,
           inner: bool) -> np.ndarray:
    """rho_n of the condition a'(R) = rho_n a(R) that a linear yoke (mu_yoke) backed by air puts on
    the magnet region at its face R (R = r_yoke_out for the sun yoke, r_yoke_in for the ring yoke).
    Derived by matching the yoke's r^n, r^-n with the bore's r^n (sun) or the outside's r^-n (ring):
    delta = (1 - mu_y)/(1 + mu_y), rho = +-(mu_region/mu_y)(n/R)(1 - delta t^2n)/(1 + delta t^2n),
    t = R0/R1 or R6/R7. mu_yoke None: infinitely permeable, rho = 0 (Neumann)."""
    if mu_yoke is None:
        return np.zeros(len(n))
    delta = (1 - mu_yoke) / (1 + mu_yoke)
    t2n = (r_yoke_in / r_yoke_out) ** (2 * n)
    g = (1 - delta * t2n) / (1 + delta * t2n)
    R = r_yoke_out if inner else r_yoke_in
    return (1 if inner else -1) * (mu_region / mu_yoke) * (n / R) * g


@dataclass(frozen=True)
class _MagnetRegion:
    """A magnet annulus Ra..Rb eliminated with the Robin condition a' = rho a at its far face.

    Per harmonic its potential is a(r) = t h(r) + K p(r), with t the value at the near face R_n
    (Rb for the sun magnets, Ra for the ring's), h = ch1 phi1 + ch2 phi2 homogeneous (Robin at the
    far face, h(R_n) = 1), p = f + cp1 phi1 + cp2 phi2 particular (Robin, p(R_n) = 0), phi1 =
    (r/Rb)^n, phi2 = (Ra/r)^n, f = r (n != 1) or r ln r (n = 1); K the particular coefficient. The
    adjacent air then sees a_g'(R_n) = kappa a(R_n) + K pprime (H_theta continuous, a continuous)."""

    n: np.ndarray
    Ra: float
    Rb: float
    mu: float
    ch: tuple[np.ndarray, np.ndarray]
    cp: tuple[np.ndarray, np.ndarray]
    kappa: np.ndarray
    pprime: np.ndarray

    @classmethod
    def build(cls, n: np.ndarray, Ra: float, Rb: float, mu: float, rho: np.ndarray, near_outer: bool):
        Rn, Rf = (Rb, Ra) if near_outer else (Ra, Rb)
        phi1 = lambda r: (r / Rb) ** n                      # noqa: E731
        phi2 = lambda r: (Ra / r) ** n                      # noqa: E731
        d1 = lambda r: n / r * phi1(r)                      # noqa: E731
        d2 = lambda r: -n / r * phi2(r)                     # noqa: E731
        f, fp = cls._f(n, Rn)
        ff, ffp = cls._f(n, Rf)
        # rows: Robin at the far face, value at the near face
        m11, m12 = d1(Rf) - rho * phi1(Rf), d2(Rf) - rho * phi2(Rf)
        m21, m22 = phi1(Rn), phi2(Rn)
        det = m11 * m22 - m12 * m21
        ch = (-m12 / det, m11 / det)
        kappa = (ch[0] * d1(Rn) + ch[1] * d2(Rn)) / mu
        r1, r2 = -(ffp - rho * ff), -f
        cp = ((r1 * m22 - m12 * r2) / det, (m11 * r2 - m21 * r1) / det)
        pprime = (fp + cp[0] * d1(Rn) + cp[1] * d2(Rn)) / mu
        return cls(n, Ra, Rb, mu, ch, cp, kappa, pprime)

    @staticmethod
    def _f(n, r):
        one = n == 1
        return np.where(one, r * math.log(r), r), np.where(one, math.log(r) + 1.0, 1.0)

    def at(self, r: float) -> tuple[np.ndarray, np.ndarray]:
        """(h(r), p(r)) per harmonic."""
        n = self.n
        phi1, phi2 = (r / self.Rb) ** n, (self.Ra / r) ** n
        f, _ = self._f(n, r)
        return self.ch[0] * phi1 + self.ch[1] * phi2, f + self.cp[0] * phi1 + self.cp[1] * phi2

    def radial_integrals(self) -> tuple[np.ndarray, np.ndarray]:
        """(int h dr, int p dr) over Ra..Rb, closed form."""
        n, Ra, Rb = self.n, self.Ra, self.Rb
        I1 = Rb / (n + 1) * (1 - (Ra / Rb) ** (n + 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            I2 = np.where(n == 1, Ra * math.log(Rb / Ra), Ra / (n - 1) * (1 - (Ra / Rb) ** (n - 1)))
        If = np.where(n == 1, (Rb ** 2 * (math.log(Rb) / 2 - 0.25)) - (Ra ** 2 * (math.log(Ra) / 2 - 0.25)),
                      0.5 * (Rb ** 2 - Ra ** 2))
        return self.ch[0] * I1 + self.ch[1] * I2, If + self.cp[0] * I1 + self.cp[1] * I2


@dataclass
class SubdomainModel:
    """The factorised subdomain model of one design (see the module docstring).

    Complex form: A = sum_n a_n(r) e^{i n theta}, n = -N..N (a_-n = conj a_n). The slots are
    q copies of one slot turned by 2 pi/q, so a discrete Fourier transform over the slot index k
    (u_hat_kappa = sum_k u_k e^{-2 pi i kappa k/q}) splits the coupled system into q independent
    blocks: block kappa couples the slot modes' transforms only with the gap harmonics n = kappa
    (mod q). Each block has 2 (M + 1) unknowns (+1 for kappa = 0: the outer gap's constant, with
    the condition that no net MMF circles the carrier, F_hat_00 = 0); they are solved together as
    one batched dense solve. n_harmonics, n_slot_modes: N and M (defaults :func:`_harmonic_defaults`)."""

    design: PMGDesign
    steel_mu_r: float | None = None
    n_harmonics: int | None = None
    n_slot_modes: int | None = None
    yoke_mu_r: tuple[float | None, float | None] | None = None   # (sun, ring): overrides steel_mu_r per yoke
    reversed_ring_magnets: tuple[int, ...] = ()                  # magnets mounted the wrong way (§8.3.1)
    reversed_sun_magnets: tuple[int, ...] = ()

    def __post_init__(self):
        d = self.design
        N0, M0 = _harmonic_defaults(d)
        N = self.n_harmonics or N0
        M = self.n_slot_modes or M0
        if not (1 <= N <= 20000 and 1 <= M <= 500):
            raise InputError("n_harmonics", f"series lengths must be 1..20000 (gap) and 1..500 (slot), got {N}, {M}")
        self.N, self.M = N, M
        R = self.R = d.R
        q = d.q
        npos = self._npos = np.arange(1, N + 1, dtype=float)
        # ---- harmonics grouped by kappa = n mod q: arrays (q, J), padded with n = 0 (weight 0)
        n_all = np.concatenate([-npos[::-1], npos]).astype(int)
        kap = np.mod(n_all, q)
        J = max(np.bincount(kap, minlength=q))
        idx = np.zeros((q, J), int)
        valid = np.zeros((q, J), bool)
        for k in range(q):
            members = n_all[kap == k]
            idx[k, :len(members)] = members
            valid[k, :len(members)] = True
        self._n = idx.astype(float)                    # signed harmonic of each slot in the grouping
        self._valid = valid
        self._absn = np.abs(idx)
        # ---- slot modes and their projections W_nm = e^{i n theta_0} (1/N_m) int_0^w e^{i n phi} cos(lam phi)
        w = self.w = 2 * math.pi / q * (1 - d.pole_arc_ratio)
        theta0 = math.pi / q - w / 2                  # left wall of slot 0 (pole 0 centred on theta = 0)
        m = np.arange(M + 1, dtype=float)
        lam = self.lam = m * math.pi / w
        Nm = np.where(m == 0, w, w / 2)
        nn = self._n[:, :, None]
        Ew = lambda x: _sinc_int(x, w) + 1j * _cosc_int(x, w)    # noqa: E731  int_0^w e^{i x phi} dphi
        W = np.exp(1j * nn * theta0) * (Ew(nn + lam) + Ew(nn - lam)) / (2 * Nm)
        W = np.where(valid[:, :, None], W, 0.0)
        self._W = W                                    # (q, J, M+1)
        self._Wb = np.conj(W) * Nm / (2 * math.pi)     # beta_n = sum_m Wb_nm D_hat_m
        self._WWb = q * W[:, :, :, None] * self._Wb[:, :, None, :]    # (q, J, M+1, M+1)
        # ---- slot two-port per mode: dA/dr at R3 = T11 u + T12 v, at R4 = T21 u + T22 v
        ell = self._ell = math.log(R[4] / R[3])
        eps = self._eps = (R[3] / R[4]) ** lam
        with np.errstate(divide="ignore", invalid="ignore"):
            den = 1 - eps ** 2
            T11 = np.where(m == 0, -1 / (R[3] * ell), -(lam / R[3]) * (1 + eps ** 2) / den)
            T12 = np.where(m == 0, 1 / (R[3] * ell), (lam / R[3]) * 2 * eps / den)
            T21 = np.where(m == 0, -1 / (R[4] * ell), -(lam / R[4]) * 2 * eps / den)
            T22 = np.where(m == 0, 1 / (R[4] * ell), (lam / R[4]) * (1 + eps ** 2) / den)
        self.T = (T11, T12, T21, T22)
        n_safe = np.where(valid, self._n, 1.0).ravel()
        self._mu = tuple(np.where(valid, magnet_fourier(d, body, n_safe, rev).reshape(q, J), 0.0)
                         for body, rev in (("sun", self.reversed_sun_magnets), ("ring", self.reversed_ring_magnets)))
        self._kdiv = np.where(self._absn == 1, 2.0, 1.0 - self._absn ** 2)
        self.set_yokes(self.yoke_mu_r if self.yoke_mu_r is not None else (self.steel_mu_r, self.steel_mu_r))

    def set_yokes(self, mus: tuple[float | None, float | None]) -> "SubdomainModel":
        """(Re)build the parts that depend on the yokes' permeability (sun, ring; None: ideal iron):
        the magnets' elimination, the gap maps and the block matrices. Returns self."""
        for name, v in zip(("steel_mu_r (sun yoke)", "steel_mu_r (ring yoke)"), mus):
            if v is not None and not (np.isfinite(v) and v >= 1):
                raise InputError(name, f"must be >= 1 (or None for infinitely permeable steel), got {v}")
        self._yoke_mu = tuple(mus)
        R, q, M, npos, mu = self.R, self.design.q, self.M, self._npos, self.design.mu_r_pm
        # ---- per |n|: magnets + yokes eliminated, gap maps (module docstring)
        rho1 = _robin(npos, R[0], R[1], mu, mus[0], inner=True)
        rho4 = _robin(npos, R[6], R[7], mu, mus[1], inner=False)
        self._mag = (_MagnetRegion.build(npos, R[1], R[2], mu, rho1, near_outer=True),
                     _MagnetRegion.build(npos, R[5], R[6], mu, rho4, near_outer=False))
        k1, k4 = self._mag[0].kappa, self._mag[1].kappa
        e = (R[2] / R[3]) ** npos                      # inner gap R2..R3, maps at R3 and R2
        det = (npos / R[3]) * ((npos / R[2] + k1) - e ** 2 * (npos / R[2] - k1))
        Z3 = ((npos / R[2] + k1) + e ** 2 * (npos / R[2] - k1)) / det
        Zs3 = -2 * npos * e / (R[3] * det)
        X2, Y2 = 2 * e * npos / (R[2] * det), -(npos / R[3]) * (1 + e ** 2) / det
        e = (R[4] / R[5]) ** npos                      # outer gap R4..R5, maps at R4 and R5
        det = -(npos / R[4]) * ((npos / R[5] - k4) - e ** 2 * (npos / R[5] + k4))
        Z4 = (e ** 2 * (npos / R[5] + k4) + (npos / R[5] - k4)) / det
        Zs4 = -2 * npos * e / (R[4] * det)
        X5, Y5 = 2 * e * npos / (R[5] * det), -(npos / R[4]) * (1 + e ** 2) / det
        valid, absn = self._valid, self._absn
        take = lambda arr: np.where(valid, arr[np.maximum(absn, 1) - 1], 0.0)   # noqa: E731
        self._Z3, self._Zs3, self._X2, self._Y2 = take(Z3), take(Zs3), take(X2), take(Y2)
        self._Z4, self._Zs4, self._X5, self._Y5 = take(Z4), take(Zs4), take(X5), take(Y5)
        self._p = (take(self._mag[0].pprime), take(self._mag[1].pprime))
        # ---- blocks: G_kappa = q sum_{n in kappa} Z_n W_n Wb_n^T
        G3 = np.einsum("kj,kjml->kml", self._Z3, self._WWb)
        G4 = np.einsum("kj,kjml->kml", self._Z4, self._WWb)
        T11, T12, T21, T22 = self.T
        M1 = M + 1
        A = np.zeros((q, 2 * M1 + 1, 2 * M1 + 1), complex)
        eye = np.eye(M1)
        A[:, :M1, :M1] = eye - G3 * T11
        A[:, :M1, M1:2 * M1] = -G3 * T12
        A[:, M1:2 * M1, :M1] = -G4 * T21
        A[:, M1:2 * M1, M1:2 * M1] = eye - G4 * T22
        A[:, 2 * M1, 2 * M1] = 1.0                    # kappa != 0: the extra unknown is zero
        A[0, 2 * M1, 2 * M1] = 0.0
        A[0, M1, 2 * M1] = -q                          # kappa = 0: q c0 in v_hat_00
        A[0, 2 * M1, 0], A[0, 2 * M1, M1] = -1.0, 1.0  # F_hat_00 = 0
        self._A = A
        return self

    # ---------------------------------------------------------------- sources and solve
    def _particular(self, which: int, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotated magnetisation coefficients mu_n e^{-i n theta} and the particular coefficients
        K_n = Br i n mu_n/(1 - n^2) (2 for |n| = 1) for rotor angles theta; each (q, J, n_angles)."""
        mu = self._mu[which][:, :, None] * np.exp(-1j * self._n[:, :, None] * theta[None, None, :])
        K = self.design.Br * 1j * self._n[:, :, None] * mu / self._kdiv[:, :, None]
        return mu, K

    def solve(self, theta_s, theta_c, theta_r) -> dict[str, np.ndarray]:
        """Field coefficients for arrays of rotor angles (rad, broadcast together, flattened to
        n_angles): alpha, beta (harmonics of A and dA/dr) at R3 and R4, the slot-mode transforms
        u_hat, v_hat, the magnets' coefficients; harmonic arrays are (q, J, n_angles) in the
        grouping of ``self._n``."""
        ts, tc, tr = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, float)) for x in (theta_s, theta_c, theta_r)))
        ts, tr = (ts - tc).ravel(), (tr - tc).ravel()
        mu_s, K_s = self._particular(0, ts)
        mu_r, K_r = self._particular(1, tr)
        s3 = K_s * self._p[0][:, :, None]             # a_g'(R2) = kappa a(R2) + s3
        s4 = K_r * self._p[1][:, :, None]             # a_g'(R5) = kappa a(R5) + s4
        S3 = self._Zs3[:, :, None] * s3
        S4 = self._Zs4[:, :, None] * s4
        q, M1 = self.design.q, self.M + 1
        rhs = np.zeros((q, 2 * M1 + 1, ts.size), complex)
        rhs[:, :M1] = q * np.einsum("kjm,kja->kma", self._W, S3)
        rhs[:, M1:2 * M1] = q * np.einsum("kjm,kja->kma", self._W, S4)
        x = np.linalg.solve(self._A, rhs)
        u, v = x[:, :M1], x[:, M1:2 * M1]
        T11, T12, T21, T22 = (t[None, :, None] for t in self.T)
        beta3 = np.einsum("kjm,kma->kja", self._Wb, T11 * u + T12 * v)
        beta4 = np.einsum("kjm,kma->kja", self._Wb, T21 * u + T22 * v)
        alpha3 = self._Z3[:, :, None] * beta3 + S3
        alpha4 = self._Z4[:, :, None] * beta4 + S4
        a2 = self._X2[:, :, None] * beta3 + self._Y2[:, :, None] * s3
        a5 = self._X5[:, :, None] * beta4 + self._Y5[:, :, None] * s4
        return dict(alpha3=alpha3, beta3=beta3, alpha4=alpha4, beta4=beta4, u_hat=u, v_hat=v,
                    c0_outer=x[0, 2 * M1].real, mu_s=mu_s, K_s=K_s, a2=a2, mu_r=mu_r, K_r=K_r, a5=a5)

    def _positive(self):
        """Mask of the n > 0 entries in the grouping (each real field counted once)."""
        return (self._n > 0)[:, :, None]

    def coenergy(self, theta_s, theta_c, theta_r) -> np.ndarray:
        """Magnetic coenergy (J, up to a constant): W' = 1/2 int Br . H dV for linear materials
        (H = 0 in ideal iron and int B . H dV = 0 over all space), = L Br/(2 mu0 mu_pm) int_magnets
        m dA/dtheta dr dtheta + const = (2 pi L Br/(mu0 mu_pm)) sum_{n>0} n Im(mu_n conj(int a_n dr))
        per magnet ring, with a_n(r) = a_n(R_face) h(r) + K_n p(r) in the magnets."""
        shape = np.broadcast_shapes(*(np.shape(x) for x in (theta_s, theta_c, theta_r)))
        f = self.solve(theta_s, theta_c, theta_r)
        pos = self._positive()
        W = 0.0
        for reg, mu, K, face in ((self._mag[0], f["mu_s"], f["K_s"], f["a2"]), (self._mag[1], f["mu_r"], f["K_r"], f["a5"])):
            Ih, Ip = reg.radial_integrals()
            Ih = np.where(self._valid, Ih[np.maximum(self._absn, 1) - 1], 0.0)[:, :, None]
            Ip = np.where(self._valid, Ip[np.maximum(self._absn, 1) - 1], 0.0)[:, :, None]
            Ia = face * Ih + K * Ip
            W = W + np.sum(np.where(pos, self._n[:, :, None] * np.imag(mu * np.conj(Ia)), 0.0), axis=(0, 1))
        d = self.design
        return (2 * math.pi * d.L * d.Br / (MU0 * d.mu_r_pm) * W).reshape(shape)

    # ---------------------------------------------------------------- torques
    def torques(self, theta_s, theta_c, theta_r, carrier: bool = True, h: float = 1e-4) -> dict[str, np.ndarray]:
        """Torques (N m) on sun, carrier and ring at the given angles (arrays broadcast together).
        Sun and ring by the Maxwell stress in their air gaps, T = (4 pi L r/mu0) sum_{n>0} n
        Im(a_n conj(a_n')) on the inside; the carrier independently by virtual work, T_c =
        dW'/dtheta_c (central difference, step h rad), so that the sum of the three checks the
        solution rather than restating it. ``carrier=False`` skips it (NaN)."""
        shape = np.broadcast_shapes(*(np.shape(x) for x in (theta_s, theta_c, theta_r)))
        ts, tc, tr = (np.broadcast_to(np.asarray(x, float), shape).ravel() for x in (theta_s, theta_c, theta_r))
        f = self.solve(ts, tc, tr)
        L, R = self.design.L, self.R
        pos = self._positive()
        nn = self._n[:, :, None]
        t3 = np.sum(np.where(pos, nn * np.imag(f["alpha3"] * np.conj(f["beta3"])), 0.0), axis=(0, 1))
        t4 = np.sum(np.where(pos, nn * np.imag(f["alpha4"] * np.conj(f["beta4"])), 0.0), axis=(0, 1))
        T_sun = 4 * math.pi * L * R[3] / MU0 * t3
        T_ring = -4 * math.pi * L * R[4] / MU0 * t4
        if carrier:
            W = self.coenergy(np.concatenate([ts, ts]), np.concatenate([tc + h, tc - h]), np.concatenate([tr, tr]))
            T_car = (W[:ts.size] - W[ts.size:]) / (2 * h)
        else:
            T_car = np.full(ts.size, np.nan)
        return {"sun": T_sun.reshape(shape), "carrier": T_car.reshape(shape), "ring": T_ring.reshape(shape)}

    # ---------------------------------------------------------------- fields
    def yoke_flux_density(self, theta_s, theta_c, theta_r) -> np.ndarray:
        """Peak flux density (T) carried round each yoke, (2, n_angles) for (sun, ring): the flux
        crossing a radial line through the yoke is the difference of A between its two faces (R1 -
        R0, R6 - R7), so B_yoke = (max - min over theta of that difference)/2 / yoke thickness. A on
        the far face follows from the yoke's harmonic, a(R0)/a(R1) = t^n (1 + delta)/(1 + delta t^2n)
        (t = R0/R1 or R6/R7, delta of :func:`_robin`; 0 for ideal iron, which carries all the flux)."""
        f = self.solve(theta_s, theta_c, theta_r)
        n_fft = 1 << int(np.ceil(np.log2(8 * self.N + 1)))      # A sampled on n_fft angles by one FFT
        bins = np.mod(self._n.ravel().astype(int), n_fft)
        idx = np.maximum(self._absn, 1) - 1
        R = self.R
        out = []
        for reg, face, K, R_face, t, mu, ratio in (
                (self._mag[0], f["a2"], f["K_s"], R[1], self.design.th_yoke_s, self._yoke_mu[0], R[0] / R[1]),
                (self._mag[1], f["a5"], f["K_r"], R[6], self.design.th_yoke_r, self._yoke_mu[1], R[6] / R[7])):
            h, p = reg.at(R_face)
            a = face * np.where(self._valid, h[idx], 0.0)[:, :, None] + K * np.where(self._valid, p[idx], 0.0)[:, :, None]
            if mu is not None:
                delta = (1 - mu) / (1 + mu)
                n = np.where(self._valid, self._absn, 1.0)
                a = a * (1 - (ratio ** n * (1 + delta) / (1 + delta * ratio ** (2 * n))))[:, :, None]
            spec = np.zeros((n_fft, a.shape[-1]), complex)
            np.add.at(spec, bins, np.where(self._valid[:, :, None], a, 0.0).reshape(-1, a.shape[-1]))
            A = np.real(np.fft.ifft(spec, axis=0)) * n_fft          # sum_n a_n e^{i n theta_j}
            out.append((A.max(axis=0) - A.min(axis=0)) / (2 * t))
        return np.array(out)

    def slot_potential(self, f: dict, slots: np.ndarray, r: float, phi: np.ndarray) -> np.ndarray:
        """A (Wb/m) in slots ``slots`` (indices 0..q-1) at radius r and local angles phi from each
        slot's left wall, from a :meth:`solve` result; shape (len(slots), n_angles)."""
        q, R = self.design.q, self.R
        k = np.asarray(slots)[:, None]
        kap = np.arange(q)[None, :]
        ph = np.exp(2j * np.pi * kap * k / q) / q                       # inverse DFT over the slot index
        u = np.real(np.einsum("sk,kma->sma", ph, f["u_hat"]))            # (slots, M+1, n_angles)
        v = np.real(np.einsum("sk,kma->sma", ph, f["v_hat"]))
        lam = self.lam[None, :, None]
        eps = self._eps[None, :, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            E = np.where(lam > 0, (v - eps * u) / (1 - eps ** 2), u)
            F = np.where(lam > 0, (u - eps * v) / (1 - eps ** 2), (v - u) / self._ell)
            Rm = np.where(lam > 0, E * (r / R[4]) ** lam + F * (R[3] / r) ** lam, E + F * math.log(r / R[3]))
        c = np.cos(self.lam[None, :, None] * np.asarray(phi, float)[None, None, :])     # (1, M+1, n_phi)
        return np.einsum("sma,smp->sap", Rm, np.broadcast_to(c, (len(k), self.M + 1, c.shape[-1])))

    def pole_flux(self, theta_s, theta_c, theta_r, pole: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Flux (Wb, one turn, axial length L) of the two coils on steel pole ``pole`` (§7.6, Fig.
        8.21), as the FEM study's probes define them, L (A(p2) - A(p1)): radial coil, p1 and p2 the
        pole's two side faces at mid-radius (A there from the slots on either side); tangential coil,
        p1 and p2 the inner and outer faces on the pole axis (A from the inner and outer gap series).
        Vectorised over angles (broadcast together)."""
        d, R, q = self.design, self.R, self.design.q
        shape = np.broadcast_shapes(*(np.shape(x) for x in (theta_s, theta_c, theta_r)))
        f = self.solve(theta_s, theta_c, theta_r)
        rm = 0.5 * (R[3] + R[4])
        left_slot, right_slot = (pole - 1) % q, pole % q                 # slot k lies between poles k and k+1
        A_left_face = self.slot_potential(f, np.array([left_slot]), rm, np.array([self.w]))[0, :, 0]
        A_right_face = self.slot_potential(f, np.array([right_slot]), rm, np.array([0.0]))[0, :, 0]
        radial = d.L * (A_right_face - A_left_face)
        axis = 2 * np.pi * pole / q
        e = np.exp(1j * self._n[:, :, None] * axis)
        A3 = np.real(np.sum(f["alpha3"] * e, axis=(0, 1)))
        A4 = np.real(np.sum(f["alpha4"] * e, axis=(0, 1))) + f["c0_outer"]
        tangential = d.L * (A4 - A3)
        return radial.reshape(shape), tangential.reshape(shape)

    def gap_field(self, gap: int, r: float, theta: np.ndarray, theta_s=0.0, theta_c=0.0, theta_r=0.0):
        """(B_r, B_theta) in T on a circle of radius r in the inner (gap=1) or outer (gap=2) air gap,
        at angles theta (carrier frame), for one set of rotor angles."""
        f = self.solve(theta_s, theta_c, theta_r)
        R = self.R
        if gap == 1:
            Ra, Rb, al, be, R0 = R[2], R[3], f["alpha3"][..., 0], f["beta3"][..., 0], R[3]
        elif gap == 2:
            Ra, Rb, al, be, R0 = R[4], R[5], f["alpha4"][..., 0], f["beta4"][..., 0], R[4]
        else:
            raise InputError("gap", f"expected 1 (inner) or 2 (outer), got {gap}")
        if not Ra <= r <= Rb:
            raise InputError("r", f"{r} m is outside air gap {gap} ({Ra}..{Rb} m)")
        n = np.where(self._valid, np.abs(self._n), 1.0)
        # a_n = c (r/Rb)^n + d (Ra/r)^n through the known value al and slope be at R0
        g1, g2 = (R0 / Rb) ** n, (Ra / R0) ** n
        s1, s2 = n / R0 * g1, -n / R0 * g2
        det = g1 * s2 - g2 * s1
        c = (al * s2 - g2 * be) / det
        dd = (g1 * be - s1 * al) / det
        a = c * (r / Rb) ** n + dd * (Ra / r) ** n
        da = c * n / r * (r / Rb) ** n - dd * n / r * (Ra / r) ** n
        a, da = np.where(self._valid, a, 0.0).ravel(), np.where(self._valid, da, 0.0).ravel()
        ns = self._n.ravel()
        ph = np.exp(1j * np.outer(np.asarray(theta, float), ns))
        B_r = np.real(ph @ (1j * ns * a)) / r
        B_t = -np.real(ph @ da)
        return B_r, B_t


def yoke_permeability(steel, B_peak: np.ndarray) -> np.ndarray:
    """Effective relative permeability of a yoke whose flux density varies as B_peak sin(phi) round
    it: mu_eq = B_peak/(mu0 H_1), H_1 the fundamental of H(B_peak sin phi) over the steel's B-H
    curve (a describing function: the reluctance the fundamental flux sees). Beyond the curve's
    last point H grows with slope 1/mu0, as in the FEM."""
    B_tab, H_tab = np.asarray(steel.B, float), np.asarray(steel.H, float)
    phi = (np.arange(64) + 0.5) / 64 * np.pi
    Bp = np.maximum(np.atleast_1d(np.asarray(B_peak, float)), 1e-6)
    B = Bp[:, None] * np.sin(phi)[None, :]
    H = np.where(B > B_tab[-1], H_tab[-1] + (B - B_tab[-1]) / MU0, np.interp(B, B_tab, H_tab))
    H1 = 2 / 64 * np.sum(H * np.sin(phi), axis=1)
    return np.maximum(Bp / (MU0 * H1), 1.0)


def peak_torques(design: PMGDesign, steel_mu_r: float | None = None, *, scan_points: int = 12,
                 model: SubdomainModel | None = None, saturation=None, iterations: int = 8) -> dict[str, float]:
    """Torques (N m) on sun, carrier and ring at the ring angle of maximum sun torque, theta_s =
    theta_c = 0 (§5.1.4): the ring over one electrical period 2 pi/n_r in ``scan_points`` steps, the
    fundamental's peak from its Fourier coefficient (as the FEM study does), torques solved there.
    Also returns ``theta_r_peak`` (rad).

    saturation: a :class:`~drivetrain.magnetics.materials.Steel` to correct for yoke saturation
    (beyond the linear model): each yoke's permeability is set from the B-H curve at the flux
    density it carries (:func:`yoke_permeability`, :meth:`SubdomainModel.yoke_flux_density`) and
    the model re-solved at the peak angle, ``iterations`` times (damped fixed point in log mu from
    the ideal-iron start; a fixed count keeps the result a smooth function of the design, which
    gradient-based searches need). The poles stay ideal. Returns ``yoke_mu_r_sun``/``_ring`` and
    ``yoke_mu_residual`` (relative change of mu in the last iteration)."""
    d = design
    m = model or SubdomainModel(design, steel_mu_r)
    th = np.arange(scan_points) * (2 * np.pi / d.n_r) / scan_points
    Ts = m.torques(0.0, 0.0, th, carrier=False)["sun"]
    c1 = np.sum(Ts * np.exp(-1j * d.n_r * th)) * 2 / scan_points
    th_peak = float(np.mod(-np.angle(c1) / d.n_r, 2 * np.pi / d.n_r))
    extra = {}
    if saturation is not None:
        at = np.array([th_peak])
        log_mu, step = None, np.inf
        for _ in range(iterations):
            new = np.log(yoke_permeability(saturation, m.yoke_flux_density(0.0, 0.0, at)[:, 0]))
            step = np.inf if log_mu is None else float(np.max(np.abs(new - log_mu)))
            log_mu = new if log_mu is None else 0.5 * (log_mu + new)
            m.set_yokes(tuple(np.exp(log_mu)))
        extra = dict(yoke_mu_r_sun=float(m._yoke_mu[0]), yoke_mu_r_ring=float(m._yoke_mu[1]),
                     yoke_mu_residual=float(np.expm1(0.5 * step)))
    T = m.torques(0.0, 0.0, np.array([th_peak]))
    return {k: float(v[0]) for k, v in T.items()} | {"theta_r_peak": th_peak} | extra
