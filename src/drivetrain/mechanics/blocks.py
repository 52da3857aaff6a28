"""Reusable driveline blocks (the Simulink blocks of thesis Fig. 5.26 and 7.18), in SI units.

Each block is a small pure object: given speeds (and for couplings, angles) it returns torques, and
it says which part of its power is input work or dissipation, so the integrator can keep an energy
account. Signs: a torque is positive when it drives its shaft in the positive direction.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..units import si_factor
from . import laws

RPM = 2.0 * np.pi / 60.0


@dataclass(frozen=True)
class EngineMap:
    """Engine torque T(n, TVO) (Eq. 5.15), bilinear in a table of speed (rpm) x throttle opening.

    The default map is a representative 1.5 l gasoline engine built to the 2004 Prius data of
    Table 4.3 (115 N m at 4200 rpm, 57 kW at 5000 rpm): full-load torque through those points, a
    motoring (closed-throttle) torque of -(6 + 2.5e-3 n) N m from friction and pumping, and part load
    interpolated linearly in TVO between the two. It replaces the thesis' experimental map."""

    speed_rpm: tuple[float, ...] = (600.0, 1000.0, 1500.0, 2000.0, 3000.0, 4200.0, 5000.0, 5600.0)
    tvo: tuple[float, ...] = (0.0, 1.0)
    torque: tuple[tuple[float, ...], ...] | None = None   # (n_speed, n_tvo) N m

    def table(self) -> np.ndarray:
        if self.torque is not None:
            return np.asarray(self.torque, float)
        n = np.asarray(self.speed_rpm)
        full = np.interp(n, [600, 1000, 1500, 2000, 3000, 4200, 5000, 5600],
                         [78.0, 90.0, 98.0, 104.0, 110.0, 115.0, 57e3 / (5000 * RPM), 90.0])
        motoring = -(6.0 + 2.5e-3 * n)
        t = np.asarray(self.tvo)
        return motoring[:, None] + (full - motoring)[:, None] * t[None, :]

    def __post_init__(self):
        if len(self.speed_rpm) < 2 or np.any(np.diff(self.speed_rpm) <= 0):
            raise InputError("engine.speed_rpm", "must be at least 2 strictly increasing speeds")
        if len(self.tvo) < 2 or np.any(np.diff(self.tvo) <= 0) or self.tvo[0] < 0 or self.tvo[-1] > 1:
            raise InputError("engine.tvo", "must be strictly increasing values within [0, 1]")
        if self.torque is not None and np.shape(self.torque) != (len(self.speed_rpm), len(self.tvo)):
            raise InputError("engine.torque", f"expected a {len(self.speed_rpm)} x {len(self.tvo)} table")
        object.__setattr__(self, "_table", self.table())   # built once, with the (frozen) map

    def __call__(self, omega, tvo):
        """Torque (N m) at shaft speed omega (rad/s) and throttle tvo in [0, 1], bilinear in the table and
        held at its edges (:func:`laws.bilinear`, the law of the magnetic-gearbox drive component)."""
        v = laws.bilinear(np.asarray(omega, float), np.asarray(tvo, float), *self.grids())
        return float(v) if np.ndim(v) == 0 else v

    def grids(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(speed grid rad/s, TVO grid, torque table flattened row-major, N m)."""
        return np.asarray(self.speed_rpm, float) * RPM, np.asarray(self.tvo, float), self._table.ravel()


@dataclass(frozen=True)
class ElectricMotor:
    """Linear motor characteristic scaled by the throttle: T = TVO (T_M0 - k_M w) (Eq. 7.5), never
    negative (the drive does not brake); the bearing term T_BM of Eq. 7.5 is a separate BearingLoss."""

    T0: float          # N m, torque at standstill
    k: float           # N m s/rad, slope of the characteristic

    def __call__(self, omega, tvo):
        """:func:`laws.motor_torque`, the law of the magnetic-gearbox drive component."""
        v = laws.motor_torque(np.asarray(omega, float), np.asarray(tvo, float), self.T0, self.k)[0]
        return float(v) if np.ndim(v) == 0 else v


@dataclass(frozen=True)
class BearingLoss:
    """Dissipative torque -T_c sign(w) - c w (N m); T_B of Eq. 7.5/7.6, sign regularised: the law of
    the DCT network's bearing losses (:func:`drivetrain.mechanics.laws.coulomb_viscous`)."""

    coulomb: float = 0.0     # N m
    viscous: float = 0.0     # N m s/rad
    w_eps: float = 0.05      # rad/s

    def __call__(self, omega):
        T = laws.coulomb_viscous(omega, self.coulomb, self.viscous, self.w_eps)
        return float(T) if isinstance(omega, float) else T


@dataclass(frozen=True)
class VehicleLoad:
    """Road load at the wheel shaft T_R = f0 + f2 w^2 + T_BR (Eq. 5.16, 7.6), opposing motion:
    returns -(f0 + T_BR) sign(w) - f2 w |w| (N m). f2 = 0.5 rho C_d A_f R^3."""

    f0: float = 0.0
    f2: float = 0.0
    bearing: float = 0.0
    w_eps: float = 0.05

    def __call__(self, omega):
        """The law of the DCT vehicle's road load (:func:`drivetrain.mechanics.laws.road_load`) in the
        wheel-speed coordinate."""
        T = laws.road_load(omega, 0.0, self.f0 + self.bearing, 0.0, self.f2, self.w_eps)
        return float(T) if isinstance(omega, float) else T


@dataclass(frozen=True)
class TorqueMap:
    """A PMG torque map T_s(theta_s, theta_r), T_r(theta_s, theta_r) at a fixed carrier, periodic in
    both angles (e.g. written by the magnetic-gear FEM). Angles in rad; bilinear interpolation."""

    theta_s: np.ndarray
    theta_r: np.ndarray
    torque_sun: np.ndarray
    torque_ring: np.ndarray
    period_s: float = field(default=2 * np.pi)
    period_r: float = field(default=2 * np.pi)

    @classmethod
    def from_netcdf(cls, path, field_name: str = "coupling.map") -> "TorqueMap":
        import xarray as xr

        name = Path(path).name
        try:
            ds = xr.load_dataset(path, engine="h5netcdf")
        except Exception as exc:     # h5py/xarray raise many types for a file that is not NetCDF4
            raise InputError(field_name, f"cannot read torque map '{name}': {str(exc)[:120]}") from None
        torques = []
        for v in ("torque_sun", "torque_ring"):
            if v not in ds or ds[v].dims != ("theta_s", "theta_r"):
                raise InputError(field_name, f"'{name}' needs {v}(theta_s, theta_r) in N m")
            if "units" not in ds[v].attrs:
                raise InputError(field_name, f"'{name}': {v} must declare its units (e.g. 'N m')")
            T = np.asarray(ds[v].values, float) * si_factor(ds[v].attrs["units"], "torque", field_name, f"'{name}': {v} has units")
            if not np.all(np.isfinite(T)):
                raise InputError(field_name, f"'{name}': {v} has NaN or infinite values")
            torques.append(T)
        periods, axes = [], []
        for ax, key in (("theta_s", "period_s"), ("theta_r", "period_r")):
            if "units" not in ds[ax].attrs:
                raise InputError(field_name, f"'{name}': {ax} must declare its units (e.g. 'rad')")
            f = si_factor(ds[ax].attrs["units"], "angle", field_name, f"'{name}': {ax} has units")
            a = np.asarray(ds[ax].values, float) * f
            per = float(ds.attrs.get(key, 2 * np.pi / f)) * f        # the period in the axis' units
            if a.size < 2 or not np.all(np.isfinite(a)) or np.any(np.diff(a) <= 0):
                raise InputError(field_name, f"'{name}': {ax} must be finite and strictly increasing ({a.size} points)")
            if not (np.isfinite(per) and 0 < per <= 2 * np.pi + 1e-9 and a[-1] - a[0] < per):
                raise InputError(field_name, f"'{name}': {ax} must lie within one period {key} (0 < period <= 2 pi)")
            periods.append(per)
            axes.append(a)
        return cls(axes[0], axes[1], torques[0], torques[1], *periods)

    def __post_init__(self):
        # the grids with the first point repeated one period on, the tables with their first row and
        # column repeated (flattened row-major): a bilinear interpolation over them wraps around
        gs = np.append(self.theta_s, self.theta_s[0] + self.period_s)
        gr = np.append(self.theta_r, self.theta_r[0] + self.period_r)
        Ts, Tr = (np.pad(np.asarray(T, float), ((0, 1), (0, 1)), mode="wrap").ravel()
                  for T in (self.torque_sun, self.torque_ring))
        object.__setattr__(self, "_extended", (gs, gr, Ts, Tr))     # built once, with the (frozen) map

    def extended(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(grid theta_s, grid theta_r, T_sun, T_ring flattened), each grid one period long plus the
        repeat of its first point: what :func:`laws.bilinear` wraps around."""
        return self._extended

    def __call__(self, th_s, th_r):
        """(T_sun, T_ring) (N m) at the angles (rad): :func:`laws.bilinear` within one period, the law
        of the network's PMG component."""
        gs, gr, Ts, Tr = self.extended()
        s = gs[0] + np.mod(np.asarray(th_s, float) - gs[0], self.period_s)
        r = gr[0] + np.mod(np.asarray(th_r, float) - gr[0], self.period_r)
        s, r = np.broadcast_arrays(s, r)
        out = tuple(laws.bilinear(s, r, gs, gr, T) for T in (Ts, Tr))
        return tuple(float(o) if np.ndim(o) == 0 else o for o in out)


@dataclass(frozen=True)
class PMGCoupling:
    """Magnetic coupling of a coaxial PMG (Eq. 5.11-5.12), carrier angle included.

    With the load angle psi = n_s th_s + n_r th_r - q th_c + phi and the coupling energy
    U = -c E cos(psi), E = T_max/n_s, the magnetic torques are
        on the sun     -T_MG,sc = -c T_max sin(psi)
        on the ring    -T_MG,cr = -c (n_r/n_s) T_max sin(psi)
        on the carrier  T_MG,sc + T_MG,cr = c (q/n_s) T_max sin(psi)
    (Eq. 5.11), summing to zero when q = n_s + n_r, steady only when n_s w_s + n_r w_r = q w_c, i.e.
    at the ratio of Eq. 4.6. T_max is the sun pull-out torque; past it the gear slips poles, which is
    its torque-limiter function. c in [0, 1] is the engagement coefficient of an axially moving
    carrier (Fig. 7.22, 7.30). A Rayleigh damping D psi'^2/2 distributes -D psi' the same way."""

    n_s: int
    n_r: int
    q: int
    T_max: float
    phi: float = 0.0
    damping: float = 0.0          # D, N m s/rad per unit of psi'
    map: TorqueMap | None = None  # replaces the sine law when given

    @property
    def energy(self) -> float:
        return self.T_max / self.n_s

    def psi(self, th_s, th_c, th_r):
        return self.n_s * th_s + self.n_r * th_r - self.q * th_c + self.phi

    def torques(self, th_s, th_c, th_r, w_s, w_c, w_r, c=1.0):
        """(T_sun, T_carrier, T_ring, dissipated power) acting on the three rotors: :func:`laws.pmg_sine`
        (the law of the network's PMG component) in the angles relative to the carrier."""
        psi_dot = self.n_s * w_s + self.n_r * w_r - self.q * w_c
        T_s, T_r, P_d, _ = laws.pmg_sine(self.psi(th_s, th_c, th_r), psi_dot, c, self.T_max, self.n_s, self.n_r,
                                               self.damping)
        if self.map is not None:
            ms, mr = self.map(th_s - th_c, th_r - th_c)
            d = c * self.damping * psi_dot
            T_s, T_r = c * ms - self.n_s * d, c * mr - self.n_r * d
        return T_s, -(T_s + T_r), T_r, P_d

    def potential(self, th_s, th_c, th_r, c=1.0):
        """U = -c E cos(psi) (J), the stored coupling energy of the sine law."""
        return -c * self.energy * np.cos(self.psi(th_s, th_c, th_r))

    def equilibrium_angle(self, T_sun: float) -> float:
        """Load angle psi in (-pi/2, pi/2) at which the coupling holds a sun torque T_sun (N m)."""
        if abs(T_sun) > self.T_max:
            raise InputError("coupling.T_max", f"the PMG cannot hold {T_sun:.1f} N m: its pull-out "
                             f"torque is {self.T_max:.1f} N m")
        return float(np.arcsin(T_sun / self.T_max))
