"""Subdomain (Fourier series) model of the coaxial magnetic gear (thesis §5.1, in the spirit of Lubin,
Mezani and Rezzoug, IEEE Trans. Magn. 46(7), 2010), with linear materials (:class:`SubdomainModel`,
below) and with saturating poles and yokes (:class:`SaturatingModel`: the iron's magnetic-potential
drops as sources of the linear solution, Newton's method on them; its docstring gives the method).
No public implementation exists; the derivation is written out here and checked against the FEM and
GetDP (tests/magnetics, docs/magnetics-saturation.md).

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

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgetrf, dgetrs

from ..errors import InputError, SolverError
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


_GAUSS_48 = np.polynomial.legendre.leggauss(48)


def _two_port(lam: np.ndarray, Ra: float, Rb: float) -> tuple[np.ndarray, ...]:
    """(T11, T12, T21, T22) per mode of an annular sector Ra < r < Rb with Neumann side walls and
    A = R(r) cos(lam phi): R = E (r/Rb)^lam + F (Ra/r)^lam (lam > 0), E + F ln(r/Ra) (lam = 0), through
    its values u = R(Ra), v = R(Rb): dR/dr(Ra) = T11 u + T12 v, dR/dr(Rb) = T21 u + T22 v (1/m)."""
    ell, eps = math.log(Rb / Ra), (Ra / Rb) ** lam
    with np.errstate(divide="ignore", invalid="ignore"):
        den = 1 - eps ** 2
        T11 = np.where(lam == 0, -1 / (Ra * ell), -(lam / Ra) * (1 + eps ** 2) / den)
        T12 = np.where(lam == 0, 1 / (Ra * ell), (lam / Ra) * 2 * eps / den)
        T21 = np.where(lam == 0, -1 / (Rb * ell), -(lam / Rb) * 2 * eps / den)
        T22 = np.where(lam == 0, 1 / (Rb * ell), (lam / Rb) * (1 + eps ** 2) / den)
    return T11, T12, T21, T22


def _sinc_int(x: np.ndarray, w: float) -> np.ndarray:
    """sin(x w)/x, finite at x = 0 (= w)."""
    return w * np.sinc(x * w / np.pi)


def _cosc_int(x: np.ndarray, w: float) -> np.ndarray:
    """(1 - cos(x w))/x = 2 sin^2(x w/2)/x, finite at x = 0 (= 0)."""
    return 0.5 * x * w * w * np.sinc(x * w / (2 * np.pi)) ** 2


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
    cw: tuple[np.ndarray, np.ndarray]
    wprime: np.ndarray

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
        # w: the response to a source g in the far-face condition, a' - rho a = g (w(R_n) = 0)
        cw = (m22 / det, -m21 / det)
        wprime = (cw[0] * d1(Rn) + cw[1] * d2(Rn)) / mu
        return cls(n, Ra, Rb, mu, ch, cp, kappa, pprime, cw, wprime)

    @staticmethod
    def _f(n, r):
        one = n == 1
        return np.where(one, r * math.log(r), r), np.where(one, math.log(r) + 1.0, 1.0)

    def at(self, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h(r), p(r), w(r)) per harmonic."""
        n = self.n
        phi1, phi2 = (r / self.Rb) ** n, (self.Ra / r) ** n
        f, _ = self._f(n, r)
        return (self.ch[0] * phi1 + self.ch[1] * phi2, f + self.cp[0] * phi1 + self.cp[1] * phi2,
                self.cw[0] * phi1 + self.cw[1] * phi2)

    def radial_integrals(self) -> tuple[np.ndarray, np.ndarray]:
        """(int h dr, int p dr) over Ra..Rb, closed form."""
        n, Ra, Rb = self.n, self.Ra, self.Rb
        I1 = Rb / (n + 1) * (1 - (Ra / Rb) ** (n + 1))
        with np.errstate(divide="ignore", invalid="ignore"):
            I2 = np.where(n == 1, Ra * math.log(Rb / Ra), Ra / (n - 1) * (1 - (Ra / Rb) ** (n - 1)))
        If = np.where(n == 1, (Rb ** 2 * (math.log(Rb) / 2 - 0.25)) - (Ra ** 2 * (math.log(Ra) / 2 - 0.25)),
                      0.5 * (Rb ** 2 - Ra ** 2))
        return self.ch[0] * I1 + self.ch[1] * I2, If + self.cp[0] * I1 + self.cp[1] * I2


def _readonly(*arrays: np.ndarray) -> None:
    """Make cached arrays read-only: every model that uses them shares them."""
    for a in arrays:
        a.setflags(write=False)


def _frozen(**values) -> dict:
    """A cached pattern's values, its arrays read-only."""
    _readonly(*(v for v in values.values() if isinstance(v, np.ndarray)))
    return values


@functools.lru_cache(maxsize=32)
def _grouping(q: int, N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The gap harmonics -N..N grouped by kappa = n mod q: (n, valid, |n|), arrays (q, J) padded
    with n = 0 (valid False)."""
    npos = np.arange(1, N + 1)
    n_all = np.concatenate([-npos[::-1], npos])
    kap = np.mod(n_all, q)
    J = int(max(np.bincount(kap, minlength=q)))
    idx = np.zeros((q, J), int)
    valid = np.zeros((q, J), bool)
    for k in range(q):
        members = n_all[kap == k]
        idx[k, :len(members)] = members
        valid[k, :len(members)] = True
    out = (idx.astype(float), valid, np.abs(idx))
    _readonly(*out)
    return out


@functools.lru_cache(maxsize=32)
def _slot_pattern(q: int, N: int, M: int, w: float) -> dict:
    """What the subdomain model's angles alone fix, shared by every design of the same pole counts,
    series lengths and slot opening w (rad): the grouping of :func:`_grouping`; the slot modes lambda_m = m pi/w and their
    projections W_nm = e^{i n theta_0} (1/N_m) int_0^w e^{i n phi} cos(lambda_m phi) dphi (theta_0 =
    pi/q - w/2, the left wall of slot 0), Wb = conj(W) N_m/(2 pi) (beta_n = sum_m Wb_nm D_hat_m),
    WWb = q W Wb^T; the slot-mode coefficients of cos(phi) and sin(phi) on the opening (the wall
    sources); kdiv = 1 - n^2 (2 for |n| = 1) of the magnets' particular solution."""
    n, valid, absn = _grouping(q, N)
    theta0 = math.pi / q - w / 2
    m = np.arange(M + 1, dtype=float)
    lam = m * math.pi / w
    Nm = np.where(m == 0, w, w / 2)
    nn = n[:, :, None]
    Ew = lambda x: _sinc_int(x, w) + 1j * _cosc_int(x, w)    # noqa: E731  int_0^w e^{i x phi} dphi
    W = np.where(valid[:, :, None], np.exp(1j * nn * theta0) * (Ew(nn + lam) + Ew(nn - lam)) / (2 * Nm), 0.0)
    Wb = np.conj(W) * Nm / (2 * math.pi)
    return _frozen(w=w, lam=lam, n=n, valid=valid, absn=absn, Wt=np.ascontiguousarray(W.transpose(0, 2, 1)),
                   Wb=Wb, WWb=q * W[:, :, :, None] * Wb[:, :, None, :],
                   wall_c=0.5 * (_sinc_int(1 + lam, w) + _sinc_int(1 - lam, w)) / Nm,
                   wall_s=0.5 * (_cosc_int(1 + lam, w) + _cosc_int(1 - lam, w)) / Nm,
                   kdiv=np.where(absn == 1, 2.0, 1.0 - absn ** 2.0))


@functools.lru_cache(maxsize=64)
def _face_integrals(q: int, N: int, M: int, w: float, n_face: int) -> np.ndarray:
    """(q, J, n_face): int P_l(2 phi/beta) e^{-i n phi} dphi over the arc of pole 0 (centred on
    theta = 0, beta = 2 pi/q - w the pole angle) for every harmonic of :func:`_slot_pattern`'s
    grouping (Gauss-Legendre, 48 points); pole k's is this times e^{-2 pi i n k/q}."""
    pat = _slot_pattern(q, N, M, w)
    beta = 2 * np.pi / q - w
    x, wx = _GAUSS_48
    P = np.polynomial.legendre.legvander(x, n_face - 1)                        # (48, n_face)
    ph = np.exp(-1j * pat["n"][:, :, None] * (0.5 * beta * x)[None, None, :])  # (q, J, 48)
    out = np.where(pat["valid"][:, :, None], 0.5 * beta * np.matmul(ph, wx[:, None] * P), 0.0)
    _readonly(out)
    return out


def _magnet_pattern(d: PMGDesign, body: str, reversed_magnets: tuple[int, ...]) -> tuple:
    """The magnetisation pattern m(theta) of the sun's or ring's magnets in the rotor's own frame
    (+-1 on the magnet arcs, 0 in gaps), as a hashable key: (a0, a1, sign) per sector.
    ``reversed_magnets``: numbers (1..2 n_p, magnet 1 starting at angle 0) of magnets mounted the
    wrong way round (the defect of thesis §8.3.1)."""
    sec = d.magnet_sectors(body)
    n_mag = 2 * (d.n_s if body == "sun" else d.n_r)
    per = len(sec) // n_mag                        # sectors (segments) per magnet, in magnet order
    for m in reversed_magnets:
        if not 1 <= m <= n_mag:
            raise InputError("reversed_magnets", f"{body} magnets are numbered 1..{n_mag}, got {m}")
    flip = np.ones(len(sec))
    for m in reversed_magnets:
        flip[(m - 1) * per:m * per] = -1.0
    return tuple((s.a0, s.a1, s.magnetisation * f) for s, f in zip(sec, flip))


@functools.lru_cache(maxsize=64)
def _grouped_magnet_fourier(q: int, N: int, pattern: tuple) -> np.ndarray:
    """Complex Fourier coefficients mu_n = (1/2 pi) int m(theta) e^{-i n theta} dtheta of a
    :func:`_magnet_pattern`, in the grouping of :func:`_grouping` (0 on the padding)."""
    n, valid, _ = _grouping(q, N)
    a0, a1, sign = (np.array(c, float)[:, None] for c in zip(*pattern))
    nn = np.where(valid, n, 1.0).ravel()
    mu = sign[:, 0] @ ((np.exp(-1j * nn * a0) - np.exp(-1j * nn * a1)) / (2j * np.pi * nn))
    out = np.where(valid, mu.reshape(n.shape), 0.0)
    _readonly(out)
    return out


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
        self._npos = np.arange(1, N + 1, dtype=float)
        pat = _slot_pattern(q, N, M, 2 * math.pi / q * (1 - d.pole_arc_ratio))
        self.w, self.lam = pat["w"], pat["lam"]
        self._n, self._valid, self._absn = pat["n"], pat["valid"], pat["absn"]
        self._Wt, self._Wb, self._WWb = pat["Wt"], pat["Wb"], pat["WWb"]
        self._wall_c, self._wall_s, self._kdiv = pat["wall_c"], pat["wall_s"], pat["kdiv"]
        lam = self.lam
        # ---- slot two-port per mode: dA/dr at R3 = T11 u + T12 v, at R4 = T21 u + T22 v
        self._ell = math.log(R[4] / R[3])
        self._eps = (R[3] / R[4]) ** lam
        self.T = _two_port(lam, R[3], R[4])
        self._mu = tuple(_grouped_magnet_fourier(q, N, _magnet_pattern(d, body, rev))
                         for body, rev in (("sun", self.reversed_sun_magnets), ("ring", self.reversed_ring_magnets)))
        self.set_yokes(self.yoke_mu_r if self.yoke_mu_r is not None else (self.steel_mu_r, self.steel_mu_r))

    def with_magnets(self, design: PMGDesign) -> "SubdomainModel":
        """This model for a gear that differs only in its magnets' errors (remanence scales and
        position errors, :class:`PMGDesign`): the matrices depend on the geometry alone, so only the
        magnets' Fourier coefficients are new (a copy; this model is unchanged)."""
        import copy
        import dataclasses

        strip = dict(magnet_Br_scale_sun=(), magnet_Br_scale_ring=(), magnet_shift_sun=(), magnet_shift_ring=())
        if dataclasses.replace(design, **strip) != dataclasses.replace(self.design, **strip):
            raise InputError("design", "with_magnets: the gears differ in more than their magnets' errors")
        m = copy.copy(self)
        m.design, m._cols = design, None
        m._mu = tuple(_grouped_magnet_fourier(design.q, self.N, _magnet_pattern(design, body, rev))
                      for body, rev in (("sun", self.reversed_sun_magnets), ("ring", self.reversed_ring_magnets)))
        return m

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
        self._wp = (take(self._mag[0].wprime), take(self._mag[1].wprime))
        # ---- blocks: G_kappa = q sum_{n in kappa} Z_n W_n Wb_n^T
        G3 = np.einsum("kj,kjml->kml", self._Z3, self._WWb)
        G4 = np.einsum("kj,kjml->kml", self._Z4, self._WWb)
        self._G3, self._G4 = G3, G4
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
        self._Ainv = np.linalg.inv(A)       # blocks of 2 (M + 1) + 1: one product per solve, any columns
        self._cols = None                   # the magnets' columns (:meth:`_columns`) follow the matrices
        return self

    # ---------------------------------------------------------------- sources and solve
    def _particular(self, which: int, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotated magnetisation coefficients mu_n e^{-i n theta} and the particular coefficients
        K_n = Br i n mu_n/(1 - n^2) (2 for |n| = 1) for rotor angles theta; each (q, J, n_angles)."""
        mu = self._mu[which][:, :, None] * np.exp(-1j * self._n[:, :, None] * theta[None, None, :])
        K = self.design.Br * 1j * self._n[:, :, None] * mu / self._kdiv[:, :, None]
        return mu, K

    def solve(self, theta_s, theta_c, theta_r, fields: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """Field coefficients for arrays of rotor angles (rad, broadcast together, flattened to
        n_angles): alpha, beta (harmonics of A and dA/dr) at R3 and R4, the slot-mode transforms
        u_hat, v_hat, the magnets' coefficients; harmonic arrays are (q, J, n_angles) in the
        grouping of ``self._n``.

        Many angles: the field is linear in the magnets' harmonics and a rotor's angle only turns
        its harmonic n by e^{-i n theta}, so the field of each harmonic of each rotor is solved once
        (:meth:`_columns`, 2 J columns per block) and every angle is their combination, one batched
        product per quantity instead of a solve per angle (the same numbers to round-off, tested).
        ``fields``: only these quantities (by the columns; None: all, and the magnets' mu_s, K_s,
        mu_r, K_r)."""
        ts, tc, tr = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, float)) for x in (theta_s, theta_c, theta_r)))
        ts, tr = (ts - tc).ravel(), (tr - tc).ravel()
        if ts.size <= 2 * self._n.shape[1]:
            mu_s, K_s = self._particular(0, ts)
            mu_r, K_r = self._particular(1, tr)
            f = self._field(K_s * self._p[0][:, :, None], K_r * self._p[1][:, :, None])
            return f | dict(mu_s=mu_s, K_s=K_s, mu_r=mu_r, K_r=K_r)
        (Cs, Cr), slices, (c0s, c0r) = self._columns()
        Es, Er = self._phases(ts), self._phases(tr)
        F = np.matmul(Cs, Es) + np.matmul(Cr, Er)           # every quantity stacked: one product per rotor
        f = {k: F[:, sl] for k, sl in slices.items() if fields is None or k in fields}
        if fields is None or "c0_outer" in fields:
            f["c0_outer"] = c0s @ Es[0] + c0r @ Er[0]
        if fields is None:
            f.update(zip(("mu_s", "K_s"), self._particular(0, ts)))
            f.update(zip(("mu_r", "K_r"), self._particular(1, tr)))
        return f

    def _columns(self) -> tuple:
        """The field of every magnet harmonic at angle 0, sun and ring apart, built once per model:
        per rotor the quantities stacked, (q, rows, J) with column j the response to harmonic j of
        the block; the rows of each quantity (slices); c0_outer (J,) of block 0's harmonics."""
        if getattr(self, "_cols", None) is None:
            q, J = self._n.shape
            eye = np.eye(J)[None, :, :]
            zero = np.zeros((q, J, J), complex)
            cols = []
            for which in (0, 1):
                K0 = self._particular(which, np.zeros(1))[1][:, :, 0]          # (q, J)
                src = (K0 * self._p[which])[:, :, None] * eye
                cols.append(self._field(src, zero) if which == 0 else self._field(zero, src))
            keys = [k for k in cols[0] if k != "c0_outer"]
            sizes = np.cumsum([0] + [cols[0][k].shape[1] for k in keys])
            slices = {k: slice(int(a), int(b)) for k, a, b in zip(keys, sizes[:-1], sizes[1:])}
            stacks = tuple(np.ascontiguousarray(np.concatenate([c[k] for k in keys], axis=1)) for c in cols)
            self._cols = (stacks, slices, (cols[0]["c0_outer"], cols[1]["c0_outer"]))
        return self._cols

    def _phases(self, t: np.ndarray) -> np.ndarray:
        """e^{-i n t} (q, J, n_angles) of the grouped harmonics: n = kappa + q m in block kappa, so
        the product of e^{-i kappa t} and e^{-i q m t} (q + the number of distinct m exponentials
        per angle instead of q J; padding entries get some finite phase, their columns are zero)."""
        q, J = self._n.shape
        if getattr(self, "_m_index", None) is None:
            m = np.rint((self._n - np.arange(q)[:, None]) / q).astype(int)
            self._m_values, inv = np.unique(m, return_inverse=True)
            self._m_index = inv.reshape(q, J)
        Eb = np.exp(-1j * np.arange(q)[:, None] * t[None, :])
        Em = np.exp(-1j * q * self._m_values[:, None] * t[None, :])
        return Eb[:, None, :] * Em[self._m_index]

    def block_response(self, blocks: np.ndarray, g_sun: np.ndarray, g_ring: np.ndarray,
                       wall_hat: np.ndarray | None = None, face_hat: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The field (magnets off) of the iron's magnetic-potential drops, in the harmonic blocks
        ``blocks`` (kappa values) only, for the saturating model (:class:`SaturatingModel`); arrays
        (n_blocks, J, n_cols), the columns independent sources:

        g_sun, g_ring: harmonics of dA/dr on the magnets' side of the yoke faces R1 and R6
        (= -mu0 mu_pm H_theta there; 0 for ideal iron), entering the far-face condition of the
        magnet regions as a' - rho a = g;
        wall_hat: (n_blocks, 2, n_cols) the transform over the poles, sum_k x_k e^{-2 pi i kappa k/q},
        of H_r (A/m) on the left and right side face of pole k, each uniform along the face: slot k
        (between poles k and k+1) then carries, besides its modes, the particular solution A_p =
        r (a cos phi + b sin phi) with dA_p/dphi = mu0 r H_r on both walls (b = mu0 H_r(pole k,
        right), a = (b cos w - mu0 H_r(pole k+1, left))/sin w; the shift by one pole is the factor
        e^{2 pi i kappa/q}). A_p's value and slope on the slot openings enter the couplings at R3 and
        R4: u = P alpha - R3 d, beta = Q (T11 u + T12 v + d) (d the slot-mode coefficients of
        a cos phi + b sin phi), alike at R4. Its circulation round the carrier sums to zero over the
        slots (the a, b telescope), so the closing condition F_hat_00 = 0 stands;
        face_hat: (n_blocks, 2, n_face, n_cols) the same transform of the Legendre coefficients (in
        the local angle, -1..1 across the arc) of H_theta on the inner and outer face of pole k:
        dA/dr = -mu0 H_theta on the pole arcs at R3 and R4 instead of 0, its harmonics b_n added to
        beta there (and Z b_n to the gap maps' sources)."""
        B = np.asarray(blocks)
        dhat = face = None
        if wall_hat is not None:
            bh = MU0 * wall_hat[:, 1]
            ah = (bh * math.cos(self.w) - MU0 * np.exp(2j * np.pi * B / self.design.q)[:, None] * wall_hat[:, 0]) / math.sin(self.w)
            dhat = ah[:, None, :] * self._wall_c[None, :, None] + bh[:, None, :] * self._wall_s[None, :, None]
        if face_hat is not None:
            I = self.face_integrals(face_hat.shape[2])[B]
            face = tuple(-MU0 / (2 * np.pi) * np.matmul(I, np.ascontiguousarray(face_hat[:, i])) for i in (0, 1))
        return self._field(g_sun * self._wp[0][B][:, :, None], g_ring * self._wp[1][B][:, :, None], dhat, face, B)

    def face_integrals(self, n_face: int) -> np.ndarray:
        """:func:`_face_integrals` of this model's grouping and pole angle."""
        return _face_integrals(self.design.q, self.N, self.M, self.w, n_face)

    def _field(self, s3: np.ndarray, s4: np.ndarray, dhat: np.ndarray | None = None,
               face: tuple | None = None, blocks: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """The linear solve: s3, s4 the sources of the gap-side conditions a_g' = kappa a + s at R2
        and R5, dhat and face the transformed slot-wall and pole-face sources of
        :meth:`block_response` (or None); in the harmonic blocks ``blocks`` (all: None)."""
        B = slice(None) if blocks is None else np.asarray(blocks)
        S3 = self._Zs3[B][:, :, None] * s3
        S4 = self._Zs4[B][:, :, None] * s4
        R3, R4 = S3, S4                       # the gap maps' sources seen by the slot couplings
        if face is not None:
            R3, R4 = S3 + self._Z3[B][:, :, None] * face[0], S4 + self._Z4[B][:, :, None] * face[1]
        q, M1 = self.design.q, self.M + 1
        Wt = self._Wt[B]
        rhs = np.zeros((Wt.shape[0], 2 * M1 + 1, s3.shape[-1]), complex)
        rhs[:, :M1] = q * np.matmul(Wt, R3)     # (contiguous operands: batched BLAS products)
        rhs[:, M1:2 * M1] = q * np.matmul(Wt, R4)
        if dhat is not None:
            rhs[:, :M1] += np.matmul(self._G3[B], dhat) - self.R[3] * dhat
            rhs[:, M1:2 * M1] += np.matmul(self._G4[B], dhat) - self.R[4] * dhat
        x = np.matmul(self._Ainv[B], rhs)
        u, v = x[:, :M1], x[:, M1:2 * M1]
        T11, T12, T21, T22 = (t[None, :, None] for t in self.T)
        D3, D4 = T11 * u + T12 * v, T21 * u + T22 * v
        if dhat is not None:
            D3, D4 = D3 + dhat, D4 + dhat
        Wb = self._Wb[B]
        beta3 = np.matmul(Wb, D3)
        beta4 = np.matmul(Wb, D4)
        if face is not None:
            beta3, beta4 = beta3 + face[0], beta4 + face[1]
        alpha3 = self._Z3[B][:, :, None] * beta3 + S3
        alpha4 = self._Z4[B][:, :, None] * beta4 + S4
        a2 = self._X2[B][:, :, None] * beta3 + self._Y2[B][:, :, None] * s3
        a5 = self._X5[B][:, :, None] * beta4 + self._Y5[B][:, :, None] * s4
        kap = np.arange(q)[B]
        c0 = x[int(np.flatnonzero(kap == 0)[0]), 2 * M1] if np.any(kap == 0) else np.zeros(s3.shape[-1], complex)
        return dict(alpha3=alpha3, beta3=beta3, alpha4=alpha4, beta4=beta4, u_hat=u, v_hat=v,
                    c0_outer=c0, a2=a2, a5=a5)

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
        T_sun, T_ring = self._stress_torques(self.solve(ts, tc, tr, fields=("alpha3", "beta3", "alpha4", "beta4")))
        if carrier:
            W = self.coenergy(np.concatenate([ts, ts]), np.concatenate([tc + h, tc - h]), np.concatenate([tr, tr]))
            T_car = (W[:ts.size] - W[ts.size:]) / (2 * h)
        else:
            T_car = np.full(ts.size, np.nan)
        return {"sun": T_sun.reshape(shape), "carrier": T_car.reshape(shape), "ring": T_ring.reshape(shape)}

    def _stress_torques(self, f: dict) -> tuple[np.ndarray, np.ndarray]:
        """Sun and ring torques (N m, (n_angles,)) of a :meth:`solve` result by the Maxwell stress."""
        L, R = self.design.L, self.R
        pos = self._positive()
        nn = self._n[:, :, None]
        t3 = np.sum(np.where(pos, nn * np.imag(f["alpha3"] * np.conj(f["beta3"])), 0.0), axis=(0, 1))
        t4 = np.sum(np.where(pos, nn * np.imag(f["alpha4"] * np.conj(f["beta4"])), 0.0), axis=(0, 1))
        return 4 * math.pi * L * R[3] / MU0 * t3, -4 * math.pi * L * R[4] / MU0 * t4

    def along(self, theta_s, theta_c, theta_r, pole: int = 0) -> dict[str, np.ndarray]:
        """Everything the tolerance study reads at a list of positions (1-D arrays of rotor angles,
        rad), from one solve: the torques on sun and ring (N m), the net forces on them (complex N,
        :meth:`forces`) and the two coil fluxes of steel pole ``pole`` (Wb, :meth:`pole_flux`)."""
        ts, tc, tr = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, float)) for x in (theta_s, theta_c, theta_r)))
        f = self.solve(ts, tc, tr, fields=("alpha3", "beta3", "alpha4", "beta4", "u_hat", "v_hat", "c0_outer"))
        T_sun, T_ring = self._stress_torques(f)
        F = self._forces(f, tc.ravel())
        radial, tangential = self._pole_flux(f, pole)
        return dict(sun=T_sun, ring=T_ring, F_sun=F["sun"], F_ring=F["ring"], flux_radial=radial,
                    flux_tangential=tangential)

    # ---------------------------------------------------------------- fields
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
        shape = np.broadcast_shapes(*(np.shape(x) for x in (theta_s, theta_c, theta_r)))
        radial, tangential = self._pole_flux(self.solve(theta_s, theta_c, theta_r), pole)
        return radial.reshape(shape), tangential.reshape(shape)

    def _pole_flux(self, f: dict, pole: int) -> tuple[np.ndarray, np.ndarray]:
        d, R, q = self.design, self.R, self.design.q
        rm = 0.5 * (R[3] + R[4])
        left_slot, right_slot = (pole - 1) % q, pole % q                 # slot k lies between poles k and k+1
        A_left_face = self.slot_potential(f, np.array([left_slot]), rm, np.array([self.w]))[0, :, 0]
        A_right_face = self.slot_potential(f, np.array([right_slot]), rm, np.array([0.0]))[0, :, 0]
        radial = d.L * (A_right_face - A_left_face)
        axis = 2 * np.pi * pole / q
        e = np.exp(1j * self._n[:, :, None] * axis)
        A3 = np.real(np.sum(f["alpha3"] * e, axis=(0, 1)))
        A4 = np.real(np.sum(f["alpha4"] * e, axis=(0, 1)) + f["c0_outer"])
        return radial, d.L * (A4 - A3)

    def _gap_coefficients(self, f: dict, gap: int, r: float) -> tuple[np.ndarray, np.ndarray]:
        """Harmonics a_n(r) and a_n'(r) (q, J, n_angles) of A on a circle of radius r in the inner
        (gap=1) or outer (gap=2) air gap, from a :meth:`solve` result: a_n = c (r/Rb)^n + d (Ra/r)^n
        through the known value and slope at R3 (gap 1) or R4 (gap 2), i.e. a linear combination of
        them with weights of the radii alone (:meth:`_gap_weights`)."""
        wa, wb, wc, wd = self._gap_weights(gap, r)
        al, be = (f["alpha3"], f["beta3"]) if gap == 1 else (f["alpha4"], f["beta4"])
        return wa * al + wb * be, wc * al + wd * be

    def _gap_weights(self, gap: int, r: float) -> tuple[np.ndarray, ...]:
        """(q, J, 1) weights of a_n(r) = wa alpha + wb beta, a_n'(r) = wc alpha + wd beta."""
        R = self.R
        if gap == 1:
            Ra, Rb, R0 = R[2], R[3], R[3]
        elif gap == 2:
            Ra, Rb, R0 = R[4], R[5], R[4]
        else:
            raise InputError("gap", f"expected 1 (inner) or 2 (outer), got {gap}")
        if not Ra <= r <= Rb:
            raise InputError("r", f"{r} m is outside air gap {gap} ({Ra}..{Rb} m)")
        valid = self._valid[:, :, None]
        n = np.where(self._valid, np.abs(self._n), 1.0)[:, :, None]
        g1, g2 = (R0 / Rb) ** n, (Ra / R0) ** n
        s1, s2 = n / R0 * g1, -n / R0 * g2
        det = g1 * s2 - g2 * s1
        pa, pd = (r / Rb) ** n, (Ra / r) ** n
        # c = (alpha s2 - g2 beta)/det, d = (g1 beta - s1 alpha)/det; a = c pa + d pd, a' = (n/r)(c pa - d pd)
        wa, wb = (s2 * pa - s1 * pd) / det, (-g2 * pa + g1 * pd) / det
        wc, wd = n / r * (s2 * pa + s1 * pd) / det, n / r * (-g2 * pa - g1 * pd) / det
        return tuple(np.where(valid, w, 0.0) for w in (wa, wb, wc, wd))

    def gap_field(self, gap: int, r: float, theta: np.ndarray, theta_s=0.0, theta_c=0.0, theta_r=0.0):
        """(B_r, B_theta) in T on a circle of radius r in the inner (gap=1) or outer (gap=2) air gap,
        at angles theta (carrier frame), for one set of rotor angles."""
        a, da = (x[..., 0].ravel() for x in self._gap_coefficients(self.solve(theta_s, theta_c, theta_r), gap, r))
        ns = self._n.ravel()
        ph = np.exp(1j * np.outer(np.asarray(theta, float), ns))
        B_r = np.real(ph @ (1j * ns * a)) / r
        B_t = -np.real(ph @ da)
        return B_r, B_t

    def forces(self, theta_s, theta_c, theta_r) -> dict[str, np.ndarray]:
        """Net radial (unbalanced) magnetic forces (N) on the sun and the ring, complex F_x + i F_y
        in the carrier frame, at arrays of rotor angles (broadcast together): the Maxwell stress on a
        circle of radius r in the middle of a gap, F = (L r/mu0) int (B_r B - |B|^2 e_r/2) dtheta =
        (L r/(2 mu0)) int (B_r + i B_theta)^2 e^{i theta} dtheta = (pi L r/mu0) sum_n b_n b_{-1-n},
        b_n = i (n a_n/r - a_n') the harmonics of B_r + i B_theta. The inner gap's circle encloses
        the sun; the outer one sun and carrier, whose force is minus the ring's (the gear's
        total is zero). Only harmonics n and -1-n pair up, so a gear whose field has only odd (or
        only even) harmonics, as every concentric gear with like magnets and odd n_s, n_r and even
        q, pulls on no bearing; individual magnet errors add the missing harmonics."""
        shape = np.broadcast_shapes(*(np.shape(x) for x in (theta_s, theta_c, theta_r)))
        ts, tc, tr = (np.broadcast_to(np.asarray(x, float), shape).ravel() for x in (theta_s, theta_c, theta_r))
        return {k: v.reshape(shape) for k, v in self._forces(self.solve(ts, tc, tr), tc).items()}

    def _forces(self, f: dict, tc: np.ndarray) -> dict[str, np.ndarray]:
        N, R, L = self.N, self.R, self.design.L
        n = self._n[self._valid].astype(int)
        out = {}
        for gap, body, sign in ((1, "sun", 1.0), (2, "ring", -1.0)):
            r = 0.5 * (R[2] + R[3]) if gap == 1 else 0.5 * (R[4] + R[5])
            a, da = self._gap_coefficients(f, gap, r)
            b = np.zeros((2 * N + 1, tc.size), complex)
            b[n + N] = 1j * (n[:, None] * a[self._valid] / r - da[self._valid])
            # sum_n b_n b_{-1-n}: n = -N..N-1 pairs with -1-n = N-1..-N
            F = np.sum(b[:-1] * b[-2::-1], axis=0) * (math.pi * L * r / MU0)
            out[body] = sign * F * np.exp(1j * tc)
        return out


@functools.lru_cache(maxsize=32)
def _saturation_pattern(q: int, N: int, M: int, w: float, antiperiodic: bool, Nh: int, nf: int, Pp: int) -> dict:
    """What the saturating model's angles alone fix (:class:`SaturatingModel`), shared by every
    design of the same pole counts and series: the blocks and harmonics that are unknowns, the
    unit sources block by block and how they combine into the unknowns, the yoke grid and its
    projection, the poles' points and their modal operators."""
    n, valid, absn = _grouping(q, N)
    Bk = np.arange(1, q, 2) if antiperiodic else np.arange(q)
    harm = np.arange(1, Nh + 1, 2 if antiperiodic else 1)
    nh, npl, per = len(harm), (q // 2 if antiperiodic else q), 2 * nf + 1
    # unknowns z: [Re, Im of the harmonics ``harm`` of H_t: sun yoke, ring yoke], then per
    # independent pole the Legendre coefficients of H_theta on its inner face and on its outer
    # face, and its mean H_r
    nz = 4 * nh + per * npl
    nB, vB = n[Bk], valid[Bk]
    nb, J = nB.shape
    # ---- the sources, block by block: the yoke harmonics +-j of ``harm`` as columns where they
    # fall (sun, then ring), then the pole sources of the block's pattern (a unit transform in
    # block kappa is the pattern e^{2 pi i kappa k/q}/q over the poles)
    yoke = [np.flatnonzero(vB[b] & np.isin(absn[Bk][b], harm)) for b in range(nb)]
    Cy = max(len(y) for y in yoke)
    nc = 2 * Cy + per
    H_sun, H_ring = np.zeros((nb, J, nc)), np.zeros((nb, J, nc))
    Wc = np.zeros((nb, nc, nz), complex)                # block column -> unknowns (its weight in each)
    S_re, S_im = np.zeros((nb, 2 * Cy, 4 * nh)), np.zeros((nb, 2 * Cy, 4 * nh))
    hidx = {j: i for i, j in enumerate(harm)}
    for b in range(nb):
        for c, jpos in enumerate(yoke[b]):
            nn = int(nB[b, jpos])
            i, s = hidx[abs(nn)], (1.0 if nn > 0 else -1.0)
            H_sun[b, jpos, c] = H_ring[b, jpos, Cy + c] = 1.0
            for col, u in ((c, i), (Cy + c, 2 * nh + i)):            # Re, Im of H_|n|: weights 1, +-i
                Wc[b, col, u], Wc[b, col, u + nh] = 1.0, 1j * s
                S_re[b, col, u], S_im[b, col, u + nh] = 1.0, -s        # Re(x i s) = -s Im x
    kp = np.arange(npl)
    wk = np.exp(-2j * np.pi * np.outer(Bk, kp) / q) * (2.0 if antiperiodic else 1.0)   # (nb, npl)
    for t in range(per):
        Wc[:, 2 * Cy + t, 4 * nh + per * kp + t] = wk
    face_hat, wall_hat = np.zeros((nb, 2, nf, nc)), np.zeros((nb, 2, nc))
    for l in range(nf):
        face_hat[:, 0, l, 2 * Cy + l] = face_hat[:, 1, l, 2 * Cy + nf + l] = 1.0
    wall_hat[:, :, 2 * Cy + 2 * nf] = 1.0                  # the mean H_r on both side faces
    # ---- the yoke samples: 4 Nh angles round the circle (half of them when antiperiodic: B and
    # nu B turn sign under a half turn, |B| does not); fields are real, sum_n c_n e^{i n theta} =
    # 2 Re sum_{n > 0}; harmonics from 2 Nh up are left out of the samples (not aliased into the
    # unknowns)
    Ng = 2 * Nh if antiperiodic else 4 * Nh
    thg = (np.pi if antiperiodic else 2 * np.pi) * np.arange(Ng) / Ng
    keep = vB & (nB > 0)
    Eb = np.where((keep & (nB < 2 * Nh))[:, None, :], 2 * np.exp(1j * thg[None, :, None] * nB[:, None, :]), 0.0)
    jj = harm[:, None] * thg[None, :]
    P = np.vstack([np.cos(jj), -np.sin(jj)]) / Ng             # yoke samples -> (Re, Im) of ``harm``
    # ---- the poles' points (Pp per pole pitch, those on the arc) and the modal operators
    beta = 2 * np.pi / q - w
    phi = (np.arange(Pp) - Pp / 2 + 0.5) * 2 * np.pi / (q * Pp)
    inside = np.abs(phi) < beta / 2
    if inside.sum() < 2:
        raise InputError("saturation.points_per_pitch", f"{Pp} points per pole pitch leave fewer than 2 on a pole")
    phi = phi[inside]
    npt = len(phi)
    ph = np.exp(2j * np.pi * np.outer(kp, Bk) / q)                    # (npl, nb): pole k's phase
    V = np.where(keep[:, None, :], np.exp(1j * phi[None, :, None] * nB[:, None, :]), 0.0)     # (nb, npt, J)
    Vb = (2 * ph.T[:, :, None, None] * V[:, None]).reshape(nb, npl * npt, J)             # rows pole by pole
    dphi = 2 * np.pi / (q * Pp)
    Vl = np.polynomial.legendre.legvander(2 * phi / beta, nf - 1)                        # (npt, nf)
    php = phi + beta / 2                                  # from the pole's left face
    lam = np.arange(npt) * np.pi / beta
    C = np.cos(np.outer(php, lam))
    mean = np.full(npt, 1.0 / npt)                        # B_n at the side faces: the arc's mean
    return _frozen(Bk=Bk, nh=nh, npl=npl, nz=nz, Cy=Cy, nB=nB, H_sun=H_sun, H_ring=H_ring, Wc=Wc,
                   S_re=S_re.reshape(nb * 2 * Cy, 4 * nh), S_im=S_im.reshape(nb * 2 * Cy, 4 * nh), wk=wk,
                   face_hat=face_hat, wall_hat=wall_hat, Ng=Ng, Eb=Eb, P=P, npt=npt, Vb=Vb,
                   b0=(int(np.flatnonzero(Bk == 0)[0]) if np.any(Bk == 0) else None),
                   face_proj=(Vl * (2 * dphi / beta) * (2 * np.arange(nf) + 1) / 2).T,      # points -> Legendre
                   pole_lam=lam, pole_C=C, pole_Pm=(C * dphi / np.where(lam == 0, beta, beta / 2)).T,
                   pole_trig=np.outer(np.cos(php) * (math.cos(beta) - 1) / math.sin(beta) + np.sin(php), mean))


@dataclass
class SaturatingModel:
    """The subdomain model with saturating steel: poles and both yokes follow the B-H curve of
    ``steel`` (a :class:`~drivetrain.magnetics.materials.Steel`, FEMM's 1010 by default). Written
    here: no public model couples a subdomain solution to saturating poles and yokes.

    Method. The air gaps, magnets and slots stay the linear subdomain solution of
    :class:`SubdomainModel` with ideal iron, and the iron's magnetic-potential drops enter it as
    sources (:meth:`SubdomainModel.block_response`): the field is affine in those drops, the drops
    are nonlinear functions of the field the iron carries, and Newton's method solves for them.

    - Yokes, as thin shells: flux density uniform across the thickness th, tangential B_t =
      (A(R0) - A(R1))/th (sun; (A(R6) - A(R7))/th ring), radial B_n = dA_m/dtheta/r_m (A_m the mean
      of the faces' A, r_m the mid radius), H_t = nu(B_t^2 + B_n^2) B_t on both faces: on the
      magnets' side dA/dr = -mu0 mu_pm H_t, and the air beyond (the bore to r = 0; outside to 1.2
      R_ext, A = 0 there, as the FEM) fixes the other face per harmonic: a(R0) = -mu0 R0 H_n/|n|,
      a(R7) = mu0 R7 H_n/|n| (1 - t^2)/(1 + t^2), t = (R7/R_out)^|n|. Unknowns: harmonics 1 ..
      ``n_yoke_harmonics`` (default q + max(n_s, n_r) + 1, so that the ring's modulated harmonic
      q + n_r is in) of H_t on each yoke, residual by projection of nu B_t sampled on
      4 n_yoke_harmonics angles (the field's harmonics from 2 n_yoke_harmonics up left out).
      (Against the exact linear-yoke model: 0.2 % at mu_r 100, tested.)
    - Poles, each a region of uniform reluctivity nu_k, the secant nu(B_t^2 + B_n^2) (thin-shell
      estimates from the faces' A) averaged over its arc: inside, A = A_p + sum_m R_m(r)
      cos(lambda_m phi'), phi' from its left face, lambda_m = m pi/beta (beta the pole angle), R_m
      through its values on the two faces (the slot's two-port T11..T22 over beta), A_p = r (a cos
      phi' + b sin phi') carrying the arc's mean radial flux density at its side faces; the faces'
      H_theta = -nu_k dA/dr (inside) is the source dA/dr = -mu0 H_theta on the pole arcs at R3 and
      R4 (a Legendre series of ``n_face`` terms across each arc, projected from the arc's points
      of ``points_per_pitch`` per pole pitch), and the mean H_r = nu B_n the slots' wall source on
      both side faces. The side faces see the arc's mean, not its end points: the ideal-iron
      field is singular at the pole corners, and point values there would saturate the corners
      more the finer the points (measured: the error then grew under refinement; with the means
      the worst of 24 designs stays at 1.6-2.3 % from the FEM from 12 to 36 points per pitch,
      4 to 8 Legendre terms and 108 to 216 gap harmonics). For linear poles this is the subdomain
      solution of a finite-permeability pole, up to the side faces' uniform H_r (against the FEM
      with mu_r 100 and 10 everywhere: within 0.5 %, tested). ``poles=False`` keeps the poles
      ideal (the yokes' share of the saturation).

    Odd n_s and n_r with an even q make the field antiperiodic (a half turn changes its sign):
    then only the odd harmonics and half the poles are unknowns. The unknowns' responses are
    computed block by block (:meth:`SubdomainModel.block_response`: a harmonic source and a
    pole pattern e^{2 pi i kappa k/q} each excite one block kappa) and combined into per-pole
    responses. Ideal iron is the limit nu -> 0 (all drops vanish: the ideal-iron model exactly).
    Torques as :meth:`SubdomainModel.torques` (Maxwell stress at R3 and R4); the carrier's is
    their balance, -(T_sun + T_ring) (in 2D the two stress circles enclose it). Each solve is
    Newton's method with the exact Jacobian and a backtracking line search, to a relative step of
    ``tol``: the converged result is a smooth function of the design and the angles (up to the
    kinks of the piecewise-linear nu(B^2) the FEM uses too).

    Speed: what the angles alone fix is shared by every design of the same pole counts and series
    (:func:`_saturation_pattern`, :func:`_slot_pattern`); the magnets' field is one column per
    harmonic they excite, rotated by e^{-i n theta} at any angle (:meth:`_magnets`), so a solve
    needs no field solve (docs/magnetics-saturation.md, "Speed")."""

    design: PMGDesign
    steel: object = None
    n_yoke_harmonics: int | None = None
    n_face: int = 4
    points_per_pitch: int = 12
    poles: bool = True
    n_harmonics: int | None = None
    tol: float = 1e-6
    max_iter: int = 60

    def __post_init__(self):
        from .materials import Steel
        from .mesh import OUTER_AIR_FACTOR

        self.steel = self.steel if self.steel is not None else Steel()
        m = self.base = SubdomainModel(self.design, n_harmonics=self.n_harmonics)
        d, R, q = self.design, m.R, self.design.q
        if self.n_yoke_harmonics is None:          # up to the ring's first modulated harmonic q + n_r
            self.n_yoke_harmonics = q + max(d.n_s, d.n_r) + 1
        if not (1 <= self.n_yoke_harmonics <= 512 and 1 <= self.n_face <= 16 and 4 <= self.points_per_pitch <= 256):
            raise InputError("saturation", "n_yoke_harmonics 1..512, n_face 1..16 and points_per_pitch 4..256 expected")
        # odd n_s and n_r with an even q: the field turns sign under a half turn (every magnet meets
        # one of the other polarity, every pole another pole): only odd harmonics (the odd blocks
        # kappa) and half the poles are unknowns
        self.antiperiodic = d.n_s % 2 == 1 and d.n_r % 2 == 1 and q % 2 == 0 and d.magnets_alike
        pat = self._pat = _saturation_pattern(q, m.N, m.M, m.w, self.antiperiodic, min(int(self.n_yoke_harmonics), m.N),
                                              self.n_face, self.points_per_pitch)
        Bk = self._blocks = pat["Bk"]
        self._nh, self._npl, self.nz, self.Ng, self._npt = pat["nh"], pat["npl"], pat["nz"], pat["Ng"], pat["npt"]
        # ---- the field of each unit source, block by block (columns: sun yoke, ring yoke, pole)
        g = -MU0 * d.mu_r_pm
        f = m.block_response(Bk, g * pat["H_sun"], g * pat["H_ring"], pat["wall_hat"], pat["face_hat"])
        f = f | dict(g_sun=g * pat["H_sun"], g_ring=g * pat["H_ring"], K_s=0.0, K_r=0.0, H_sun=pat["H_sun"], H_ring=pat["H_ring"])
        self._fb = {k: f[k] for k in ("alpha3", "beta3", "alpha4", "beta4")}
        # ---- observation operators of this design's radii
        valid, absn = m._valid, np.where(m._valid, m._absn, 1)
        take = lambda arr: np.where(valid, arr[absn - 1], 0.0)[Bk]        # noqa: E731
        self._face = [tuple(take(x) for x in m._mag[0].at(R[1])), tuple(take(x) for x in m._mag[1].at(R[6]))]
        t2 = (R[7] / (OUTER_AIR_FACTOR * R[7])) ** (2 * absn)
        self._far = (np.where(valid, -MU0 * R[0] / absn, 0.0)[Bk], np.where(valid, MU0 * R[7] / absn * (1 - t2) / (1 + t2), 0.0)[Bk])
        # the modal pole: P dA/dr at R3 and R4 from [A(R3), A(R4), B_n] on its points (the pole's
        # two-port over its angle; the particular solution's slope carries the side faces' B_n)
        C, Pm, Pl, trig = pat["pole_C"], pat["pole_Pm"], pat["face_proj"], pat["pole_trig"]
        T11, T12, T21, T22 = _two_port(pat["pole_lam"], R[3], R[4])
        self._PG = np.vstack([Pl @ np.hstack([ua, ub, trig - R[3] * ua @ trig - R[4] * ub @ trig])
                              for ua, ub in ((C @ (Ta[:, None] * Pm), C @ (Tb[:, None] * Pm))
                                             for Ta, Tb in ((T11, T12), (T21, T22)))])         # (2 nf, 3 npt): R3, then R4
        # ---- the magnets: in each block a column per harmonic they excite there (sun, then ring)
        # at angle 0; at other angles the field is these columns times e^{-i n theta} (the model
        # is linear in them)
        K = [m._particular(i, np.zeros(1))[1][Bk][:, :, 0] for i in (0, 1)]
        on = [np.abs(k) > 1e-12 * np.abs(k).max() for k in K]
        nb, J, nc = f["alpha3"].shape
        nm = int(max(on[0].sum(axis=1) + on[1].sum(axis=1)))      # a harmonic both excite: two columns
        Km = np.zeros((2, nb, J, nm), complex)
        self._mag_n, self._mag_sun = np.zeros((nb, nm)), np.zeros((nb, nm), bool)   # padding: n = 0, K = 0
        for b in range(nb):
            js, jr = np.flatnonzero(on[0][b]), np.flatnonzero(on[1][b])
            c = np.arange(len(js) + len(jr))
            Km[0, b, js, c[:len(js)]], Km[1, b, jr, c[len(js):]] = K[0][b, js], K[1][b, jr]
            self._mag_n[b, c], self._mag_sun[b, c[:len(js)]] = pat["nB"][b, np.concatenate([js, jr])], True
        fm = m._field(Km[0] * m._p[0][Bk][:, :, None], Km[1] * m._p[1][Bk][:, :, None], blocks=Bk)
        self._fm = {k: fm[k] for k in self._fb}
        # ---- what the iron carries: per unit unknown (Y, real) and per magnet column (complex)
        zi, zm = np.zeros((nb, J, nc)), np.zeros((nb, J, nm))
        fa = {k: np.concatenate([f[k], fm[k]], axis=2) for k in ("a2", "a5", "alpha3", "alpha4")}
        fa |= {k: np.concatenate([f[k], zm], axis=2) for k in ("g_sun", "g_ring", "H_sun", "H_ring")}
        fa |= dict(K_s=np.concatenate([zi, Km[0]], axis=2), K_r=np.concatenate([zi, Km[1]], axis=2),
                   c0_outer=np.concatenate([f["c0_outer"], fm["c0_outer"]]))
        O = self._observe(fa)
        self.Y = self._combine(O[:, :, :nc])
        self._Ym = O[:, :, nc:].transpose(1, 0, 2).reshape(O.shape[1], nb * nm)
        self._Yviews = self._pole_views(self.Y)
        self._Yyoke = np.ascontiguousarray(self.Y[:4 * self.Ng].reshape(self.Ng, 2, 2, self.nz).transpose(1, 2, 0, 3)
                                           ).reshape(2, 2 * self.Ng, self.nz)      # per yoke: [B_t; B_n] rows
        self._z, self._J = np.zeros(self.nz), np.empty((self.nz, self.nz))

    # ------------------------------------------------------------ field -> what the iron carries
    def _observe(self, f: dict) -> np.ndarray:
        """What the iron carries, from a field in the blocks of the model (arrays (n_blocks, J,
        n_cols), the columns independent sources: the field's a2, a5, alpha3, alpha4, c0_outer and
        its sources K_s, K_r (magnets), g_sun, g_ring (yoke faces), H_sun, H_ring), per block: complex (n_blocks, n_rows, n_cols),
        the real field the sum over the blocks' real parts (or their combination by
        :meth:`_combine`). Rows: per sample of the yoke grid, B_t, B_n (T) of the sun yoke, B_t,
        B_n of the ring yoke; then per point of the independent poles (pole by pole): A at R3
        and at R4 (Wb/m), B_n at R3 and at R4 (T)."""
        pat, d, R = self._pat, self.design, self.base.R
        nB = pat["nB"][:, :, None]
        parts = []
        for (h, p, w), key, K, g, H, far, th, sign, rm in (
                (self._face[0], "a2", "K_s", "g_sun", "H_sun", self._far[0], d.th_yoke_s, 1.0, 0.5 * (R[0] + R[1])),
                (self._face[1], "a5", "K_r", "g_ring", "H_ring", self._far[1], d.th_yoke_r, -1.0, 0.5 * (R[6] + R[7]))):
            a_face = f[key] * h[:, :, None] + f[K] * p[:, :, None] + f[g] * w[:, :, None]
            a_far = far[:, :, None] * f[H]
            parts += [sign * (a_far - a_face) / th, 1j * nB * 0.5 * (a_far + a_face) / rm]
        nb, _, nc = parts[0].shape
        yoke = np.matmul(pat["Eb"], np.concatenate(parts, axis=2))                # (nb, Ng, 4 nc)
        a3, a4 = f["alpha3"], f["alpha4"]
        poles = np.matmul(pat["Vb"], np.concatenate([a3, a4, (1j / R[3]) * nB * a3, (1j / R[4]) * nB * a4], axis=2))
        if pat["b0"] is not None:                      # the outer gap's constant (block 0 only): in A at R4
            poles[pat["b0"], :, nc:2 * nc] += f["c0_outer"]
        return np.concatenate([yoke.reshape(nb, -1, nc), poles.reshape(nb, -1, nc)], axis=1)

    def _combine(self, O: np.ndarray) -> np.ndarray:
        """The real responses (n_rows, nz) to the unknowns from :meth:`_observe` of the unit
        sources: a yoke harmonic's Re and Im part are two block columns (harmonics +-j, in two
        blocks) with weights 1 and +-i; a pole source is the pattern over the poles, the inverse
        transform sum_kappa e^{-2 pi i kappa k/q} of the blocks' pole columns."""
        pat = self._pat
        nb, rows, _ = O.shape
        cy = 2 * pat["Cy"]
        Oy = O[:, :, :cy].transpose(1, 0, 2).reshape(rows, nb * cy)
        Yy = Oy.real @ pat["S_re"] + Oy.imag @ pat["S_im"]
        Op = O[:, :, cy:].transpose(1, 2, 0).reshape(-1, nb)
        Yp = np.real(Op @ pat["wk"]).reshape(rows, -1, self._npl).transpose(0, 2, 1).reshape(rows, -1)
        return np.concatenate([Yy, Yp], axis=1)

    def _pole_views(self, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Of observations V (n_rows, k) (rows of :meth:`_observe`): per pole [B_t; B_n] on its
        points (npl, 2 npt, k), B_t = (A(R3) - A(R4))/th_poles and B_n the faces' mean, and the
        modal pole's P dA/dr at R3 then R4 (npl, 2 n_face, k)."""
        Vp = V[4 * self.Ng:].reshape(self._npl, self._npt, 4, -1)
        A3, A4, Bn = Vp[:, :, 0], Vp[:, :, 1], 0.5 * (Vp[:, :, 2] + Vp[:, :, 3])
        tn = np.concatenate([(A3 - A4) * (1.0 / self.design.th_poles), Bn], axis=1)
        return tn, np.matmul(self._PG, np.concatenate([A3, A4, Bn], axis=1))

    # ------------------------------------------------------------ the nonlinear solve
    def _residual(self, z: np.ndarray, y0: np.ndarray) -> tuple[np.ndarray, tuple]:
        """The residual (the drops from the field they make, minus z) and what
        :meth:`_jacobian` needs of this evaluation."""
        Ng, npl, nf, npt, nh = self.Ng, self._npl, self.n_face, self._npt, self._nh
        y = y0 + self.Y @ z
        tn, d34 = self._pole_views(y[:, None])
        Bt, Bn, d34 = tn[:, :npt, 0], tn[:, npt:, 0], d34[:, :, 0]
        yk = y[:4 * Ng].reshape(Ng, 2, 2).transpose(1, 2, 0)  # yoke (sun, ring), (B_t, B_n), samples
        # one B-H evaluation for all iron: yoke samples (sun, ring), then the poles' points
        nu_all, dnu_all = self.steel.nu(np.concatenate([(yk * yk).sum(axis=1).ravel(), (Bt * Bt + Bn * Bn).ravel()]))
        r = np.empty(self.nz)
        r[:4 * nh] = (self._pat["P"] @ (nu_all[:2 * Ng].reshape(2, Ng) * yk[:, 0]).T).T.ravel()
        nu, dnu = nu_all[2 * Ng:].reshape(npl, npt), dnu_all[2 * Ng:].reshape(npl, npt)
        nuk = nu.sum(axis=1) * (1.0 / npt)
        rp = r[4 * nh:].reshape(npl, 2 * nf + 1)
        if self.poles:
            rp[:, :2 * nf] = -nuk[:, None] * d34
            rp[:, 2 * nf] = (nu * Bn).sum(axis=1) * (1.0 / npt)
        else:                                                # ideal poles: their drops are zero
            rp[:] = 0.0
        return r - z, (yk, nu_all, dnu_all, nu, dnu, nuk, d34, Bt, Bn)

    def _jacobian(self, state: tuple) -> np.ndarray:
        """d residual/dz at a :meth:`_residual` state (exact: the chain rule through nu(B^2) and
        each pole's secant nu)."""
        yk, nu_all, dnu_all, nu, dnu, nuk, d34, Bt, Bn = state
        Ng, npl, nf, npt, nh, nz, P = self.Ng, self._npl, self.n_face, self._npt, self._nh, self.nz, self._pat["P"]
        S = self._J          # one buffer per model: the factorisation overwrites it, the next Jacobian refills it
        # the yokes: P nu(B^2) B_t, on [B_t; B_n] of each yoke's samples
        nuy, dnuy = nu_all[:2 * Ng].reshape(2, 1, Ng), dnu_all[:2 * Ng].reshape(2, 1, Ng)
        Bty, Bny = yk[:, None, 0], yk[:, None, 1]
        w = np.concatenate([P * (nuy + 2 * dnuy * Bty * Bty), P * (2 * dnuy * Bty * Bny)], axis=2)    # (2, 2nh, 2Ng)
        np.matmul(w, self._Yyoke, out=S[:4 * nh].reshape(2, 2 * nh, nz))
        Sp = S[4 * nh:].reshape(npl, 2 * nf + 1, nz)
        if self.poles:
            wts = np.empty((npl, 2, 2 * npt))
            wts[:, 0, :npt], wts[:, 0, npt:] = 2 * dnu * Bt / npt, 2 * dnu * Bn / npt               # d nu_k
            wts[:, 1, :npt], wts[:, 1, npt:] = 2 * dnu * Bn * Bt / npt, (nu + 2 * dnu * Bn ** 2) / npt   # d H_r
            G = np.matmul(wts, self._Yviews[0])                                                     # (npl, 2, nz)
            Sp[:, :2 * nf] = -nuk[:, None, None] * self._Yviews[1] - d34[:, :, None] * G[:, None, 0]
            Sp[:, 2 * nf] = G[:, 1]
        else:
            Sp[:] = 0.0
        S.reshape(-1)[::nz + 1] -= 1.0
        return S

    def _magnets(self, theta_s: float, theta_c: float, theta_r: float) -> tuple[dict, np.ndarray]:
        """The magnets' field at these angles (the gap coefficients alpha3, beta3, alpha4, beta4 in
        the model's blocks) and what the iron carries of it, y0 (n_rows,)."""
        ph = np.exp(-1j * self._mag_n * np.where(self._mag_sun, float(theta_s) - float(theta_c),
                                                 float(theta_r) - float(theta_c)))[:, :, None]
        return {k: np.matmul(v, ph)[:, :, 0] for k, v in self._fm.items()}, np.real(self._Ym @ ph.ravel())

    def solve(self, theta_r: float, theta_s: float = 0.0, theta_c: float = 0.0, tol: float | None = None,
              z0: np.ndarray | None = None) -> dict:
        """Newton solve at one set of rotor angles (rad) with a backtracking line search, from z0
        (default: the previous solve's result), until a step is below ``tol`` relative (default
        ``self.tol``; the convergence is quadratic, so the result is then good to about tol^2).
        The last, small step reuses the last Newton step's factorisation. Returns the unknowns z,
        the magnets' field f0, the relative residual and the iterations (Newton steps, each a
        Jacobian)."""
        tol = self.tol if tol is None else tol
        f0, y0 = self._magnets(theta_s, theta_c, theta_r)
        z = (self._z if z0 is None else z0).copy()
        r, state = self._residual(z, y0)
        rel = np.inf
        for it in range(1, self.max_iter + 1):
            # J is C-ordered: LAPACK factorises its transpose in place and solves with trans=1
            lu, piv, _ = dgetrf(self._jacobian(state).T, overwrite_a=True)
            dz = dgetrs(lu, piv, -r, trans=1)[0]
            t, n0 = 1.0, np.linalg.norm(r)
            while True:
                r_t, state = self._residual(z + t * dz, y0)
                if t <= 1e-3 or np.linalg.norm(r_t) <= (1 - 1e-4 * t) * n0:
                    break
                t *= 0.5
            z, r = z + t * dz, r_t
            # the next step with this factorisation: when small, take it and stop (near the
            # solution it is the Newton step up to the Jacobian's change over the last step)
            dc = dgetrs(lu, piv, -r, trans=1)[0]
            rel = float(np.max(np.abs(dc)) / max(np.max(np.abs(z + dc)), 1e-30))
            if rel < tol:
                z = z + dc
                r, _ = self._residual(z, y0)
                break
        else:
            raise SolverError("saturation", f"saturating subdomain model: no convergence in {self.max_iter} Newton "
                              f"steps (last relative step {rel:.1e})")
        self._z = z
        return dict(z=z, f0=f0, residual=float(np.linalg.norm(r) / max(np.linalg.norm(z), 1e-30)), iterations=it)

    def torques(self, sol: dict) -> dict[str, float]:
        """Torques (N m) of a :meth:`solve` result (z and f0): sun and ring by the Maxwell stress in
        their gaps, the carrier their balance (the model's blocks: the others carry no field)."""
        m, L, R, z, Bk = self.base, self.design.L, self.base.R, sol["z"], self._blocks
        coef = np.matmul(self._pat["Wc"], z)[:, :, None]                 # (nb, n_cols, 1): the sources of z
        tot = {k: sol["f0"][k] + np.matmul(self._fb[k], coef)[:, :, 0] for k in self._fb}
        n = m._n[Bk]
        t3 = np.sum(np.where(n > 0, n * np.imag(tot["alpha3"] * np.conj(tot["beta3"])), 0.0))
        t4 = np.sum(np.where(n > 0, n * np.imag(tot["alpha4"] * np.conj(tot["beta4"])), 0.0))
        T_sun = 4 * math.pi * L * R[3] / MU0 * t3
        T_ring = -4 * math.pi * L * R[4] / MU0 * t4
        return {"sun": float(T_sun), "carrier": float(-(T_sun + T_ring)), "ring": float(T_ring)}

    @property
    def z(self) -> np.ndarray:
        """The unknowns (the iron's potential drops) of the last solve: a start for a neighbouring
        design of the same pole counts and series."""
        return self._z.copy()

    def peak(self, theta_r0: float, z0: np.ndarray | None = None) -> dict:
        """Torques at the ring angle of maximum sun torque (theta_s = theta_c = 0). The sun torque's
        fundamental in the ring angle, A cos y + B sin y, y = n_r (theta - theta_r0), has no
        constant term at this sun and carrier position (the mirror theta -> -theta turns the
        magnets' pattern into its negative and keeps the poles, so the sun-carrier cogging torque
        vanishes there): solved at theta_r0 (the ideal-iron peak pi/(2 n_r)) and theta_r0 - pi/(4
        n_r) (saturation moves the peak that way),
        A = T(theta_r0), B from the second, the peak at theta_r0 + atan2(B, A)/n_r solved from the
        two solutions' linear extrapolation (a negative sun torque at theta_r0 moves everything by
        half a period first). Fixed angles keep the result a continuous function of the design
        (the torque's derivative in the angle is not: the piecewise-linear nu(B^2) puts kinks in
        it, and a peak search on it jumps). Adds theta_r_peak, residual and the Newton iterations
        (total). ``z0``: the first solve's start (default zero: the ideal-iron field), e.g. the
        result of a neighbouring design (:attr:`z`); the converged result does not depend on it."""
        n_r = self.design.n_r
        dx = np.pi / 4 / n_r
        s0 = self.solve(theta_r0, z0=np.zeros(self.nz) if z0 is None else z0)
        its = s0["iterations"]
        if self.torques(s0)["sun"] < 0:                    # the other half period
            theta_r0 += np.pi / n_r
            s0 = self.solve(theta_r0)
            its += s0["iterations"]
        sm = self.solve(theta_r0 - dx, z0=s0["z"])
        A, Tm = self.torques(s0)["sun"], self.torques(sm)["sun"]
        B = (A * math.cos(n_r * dx) - Tm) / math.sin(n_r * dx)
        th = float(theta_r0 + np.arctan2(B, A) / n_r)
        u = (th - theta_r0) / dx
        s = self.solve(th, z0=s0["z"] + u * (s0["z"] - sm["z"]))
        its += sm["iterations"] + s["iterations"]
        return self.torques(s) | dict(theta_r_peak=th, residual=s["residual"], iterations=its)


def peak_torques(design: PMGDesign, steel_mu_r: float | None = None, *, scan_points: int = 12,
                 model: SubdomainModel | None = None, saturation=None) -> dict[str, float]:
    """Torques (N m) on sun, carrier and ring at the ring angle of maximum sun torque, theta_s =
    theta_c = 0 (§5.1.4), and that angle, ``theta_r_peak`` (rad).

    saturation None: the linear model (ideal iron, or linear yokes of ``steel_mu_r``); the ring over
    one electrical period 2 pi/n_r in ``scan_points`` steps, the fundamental's peak from its
    Fourier coefficient (as the FEM study does), torques solved there.

    saturation a :class:`~drivetrain.magnetics.materials.Steel`: poles and yokes saturate
    (:class:`SaturatingModel`), the peak found by :meth:`SaturatingModel.peak` from the ideal-iron
    fundamental's peak, pi/(2 n_r) (the torque's fundamental vanishes at theta_r = 0 by the mirror
    symmetry of the magnet patterns and poles there), or the next half period if the torque there
    is negative; adds ``residual`` (relative, of the last Newton solve) and ``iterations``. Runs
    on one BLAS thread (its products and factorisations are small) and, once per process, lets
    malloc keep freed memory (:func:`~drivetrain.parallel.keep_freed_memory`)."""
    d = design
    if saturation is not None:
        from ..parallel import keep_freed_memory, one_blas_thread

        keep_freed_memory()
        with one_blas_thread():
            return SaturatingModel(d, saturation).peak(np.pi / (2 * d.n_r))
    m = model or SubdomainModel(design, steel_mu_r)
    th = np.arange(scan_points) * (2 * np.pi / d.n_r) / scan_points
    Ts = m.torques(0.0, 0.0, th, carrier=False)["sun"]
    c1 = np.sum(Ts * np.exp(-1j * d.n_r * th)) * 2 / scan_points
    th_peak = float(np.mod(-np.angle(c1) / d.n_r, 2 * np.pi / d.n_r))
    T = m.torques(0.0, 0.0, np.array([th_peak]))
    return {k: float(v[0]) for k, v in T.items()} | {"theta_r_peak": th_peak}
