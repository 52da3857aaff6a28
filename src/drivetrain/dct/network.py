"""The DCT as one network of components: state layout, assembly, compiled kernels, integration.

A :class:`Network` is a list of bodies (generalised coordinates with their inertias), first-order
states, energy accumulators, input channels (time tables), discrete states and one table per
component type (:mod:`drivetrain.dct.components`). :func:`network_eval` assembles the right-hand
side from the component kernels, :func:`JACOBIAN` its Jacobian from the kernels' derivatives that
:mod:`drivetrain.autodiff` generates from their sources, :func:`network_guards` the event functions.
The kernels are written once and run

* compiled (numba, the default): called from the compiled BDF integrator of
  :mod:`drivetrain.mechanics.bdf`, which returns to Python only at events and to report progress;
* as the NumPy reference (``solver.kernel = "reference"``): vectorised over the instances of each
  component type, integrated by SciPy's ``solve_ivp(method="BDF")``;
* vectorised over time samples, for the derived outputs (mesh forces, contact forces, clutch
  torques, elastic energies) of a whole run at once.

Events switch discrete states through the state machines of :mod:`drivetrain.dct.synchroniser` and
:mod:`drivetrain.dct.control`; the integrator restarts after each.
"""
from __future__ import annotations

import mmap
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..jit import each, irow, jitable, njit, prow, rows, sel
from ..mechanics import bdf
from . import components as C
from .declaration import ACC, BODY, CHANNEL, GUARD, REC, STATE, ZSLOT

# the component types and their table widths, from their declarations (dct.components.COMPONENTS)
TYPES = tuple(C.COMPONENTS)
N_PCOLS = {k: c.n_params for k, c in C.COMPONENTS.items()}
N_ICOLS = {k: c.n_index for k, c in C.COMPONENTS.items()}
#: component types whose rows carry a table after their fixed columns (a torque map, an engine map):
#: rows of one type are padded to the longest
TABLE_TYPES = tuple(k for k, c in C.COMPONENTS.items() if c.table)
#: the DCT's energy accumulators (a network declares its own: Network.acc_names)
ACC_NAMES = ("engine_work", "clutch_loss", "damper_loss", "bearing_loss", "sync_loss", "tyre_loss", "road_loss",
             "brake_loss", "fork_work", "sleeve_loss")
#: accumulators of work put in (the others count losses): the engine's, the shift forks', the work a
#: moving carrier does on a magnetic coupling's field
INPUT_ACCS = ("engine_work", "fork_work", "field_work")
# slots of the model tuple (Network.model): nq, 1/inertia, input times, input table, then the
# parameter and index table of every type in TYPES order, the output record
# (numba indexes a tuple of mixed arrays only by a constant: a name, not an expression)
(M_SPRING, M_SPRING_I, M_LOSS, M_LOSS_I, M_ENGINE, M_ENGINE_I, M_TYRE, M_TYRE_I, M_ROAD, M_ROAD_I, M_FORK, M_FORK_I,
 M_SYNC, M_SYNC_I, M_CLUTCH, M_CLUTCH_I, M_PMG, M_PMG_I, M_DRIVE, M_DRIVE_I) = range(4, 4 + 2 * len(TYPES))
M_REC = 4 + 2 * len(TYPES)
M_LIM = M_REC + 1           # 2 nq + n_s: the first accumulator's row


@jitable
def interp(t, tt, tab):
    """Input channels at t (linear between samples, held outside the record) and their slopes."""
    n = tt.size
    k = np.searchsorted(tt, t, side="right") - 1
    k = np.minimum(np.maximum(k, 0), n - 2)
    t0 = tt[k]
    t1 = tt[k + 1]
    w = np.minimum(np.maximum((t - t0) / (t1 - t0), 0.0), 1.0)
    a = tab[:, k]
    b = tab[:, k + 1]
    inside = (t >= tt[0]) & (t <= tt[n - 1])
    return a + (b - a) * w, (b - a) / (t1 - t0) * sel(inside, 1.0, 0.0)


@jitable(inline=True)
def tables(model):
    """The parameter and index table of every component type, in TYPES order."""
    return (model[M_SPRING], model[M_SPRING_I], model[M_LOSS], model[M_LOSS_I], model[M_ENGINE], model[M_ENGINE_I],
            model[M_TYRE], model[M_TYRE_I], model[M_ROAD], model[M_ROAD_I], model[M_FORK], model[M_FORK_I],
            model[M_SYNC], model[M_SYNC_I], model[M_CLUTCH], model[M_CLUTCH_I], model[M_PMG], model[M_PMG_I],
            model[M_DRIVE], model[M_DRIVE_I])


@jitable(inline=True)
def network_eval(t, y, model, z, f, rec, over_time=False):
    """f = dy/dt of the network; component outputs into ``rec``."""
    nq = model[0]
    minv = model[1]
    u, du = interp(t, model[2], model[3])
    (P_sp, I_sp, P_lo, I_lo, P_en, I_en, P_ty, I_ty, P_ro, I_ro, P_fo, I_fo, P_sy, I_sy, P_cl, I_cl, P_pm, I_pm, P_dr,
     I_dr) = tables(model)
    if not over_time:
        f[:] = 0.0
    for r in rows(P_sp, over_time):
        C.k_spring(prow(P_sp, r), irow(I_sp, r), nq, y, f, rec)
    for r in rows(P_lo, over_time):
        C.k_loss(prow(P_lo, r), irow(I_lo, r), nq, y, u, f, rec)
    for r in rows(P_en, over_time):
        C.k_engine(prow(P_en, r), irow(I_en, r), nq, y, u, f, rec)
    for r in rows(P_ty, over_time):
        C.k_tyre(prow(P_ty, r), irow(I_ty, r), nq, y, f, rec)
    for r in rows(P_ro, over_time):
        C.k_road(prow(P_ro, r), irow(I_ro, r), nq, y, f, rec)
    for r in rows(P_fo, over_time):
        C.k_fork(prow(P_fo, r), irow(I_fo, r), nq, y, u, du, f, rec)
    for r in rows(P_sy, over_time):
        C.k_sync(prow(P_sy, r), irow(I_sy, r), nq, y, z, f, rec)
    for r in rows(P_cl, over_time):
        C.k_clutch(prow(P_cl, r), irow(I_cl, r), nq, t, y, u, z, f, rec)
    for r in each(P_pm, over_time):
        C.k_pmg(prow(P_pm, r), irow(I_pm, r), nq, t, y, f, rec)
    for r in each(P_dr, over_time):
        C.k_drive(prow(P_dr, r), irow(I_dr, r), nq, t, y, u, f, rec)
    if not over_time:
        # kinematics q' = v; forces divided by the inertias
        for i in range(nq):
            f[i] = y[nq + i]
            f[nq + i] *= minv[i]


@jitable(inline=True)
def network_guards(t, y, model, z, g):
    """Event functions of every synchroniser and clutch control (each fires crossing zero upwards)."""
    nq = model[0]
    P_sy, I_sy, P_cl, I_cl = model[M_SYNC], model[M_SYNC_I], model[M_CLUTCH], model[M_CLUTCH_I]
    for r in rows(P_sy):
        C.g_sync(prow(P_sy, r), irow(I_sy, r), nq, y, z, g)
    for r in rows(P_cl):
        C.g_clutch(prow(P_cl, r), irow(I_cl, r), nq, t, y, z, g)


@njit
def EVAL(t, y, model, z, f):
    """f = dy/dt (the outputs into the model's record) for the compiled integrator
    (:mod:`drivetrain.mechanics.bdf`)."""
    network_eval(t, y, model, z, f, model[M_REC])


@njit
def JACOBIAN(t, y, model, z, J):
    """J = df/dy of the network, rows and columns in y indexing, from the kernels' Jacobians that
    :mod:`drivetrain.autodiff` generates (forward-mode automatic differentiation of their sources);
    the accumulators' rows are left 0 (quadratures: nothing depends on them)."""
    nq = model[0]
    minv = model[1]
    u, du = interp(t, model[2], model[3])
    (P_sp, I_sp, P_lo, I_lo, P_en, I_en, P_ty, I_ty, P_ro, I_ro, P_fo, I_fo, P_sy, I_sy, P_cl, I_cl, P_pm, I_pm, P_dr,
     I_dr) = tables(model)
    lim = model[M_LIM]
    J[:] = 0.0
    for r in range(P_sp.shape[0]):
        C.jac_spring(P_sp[r], I_sp[r], nq, y, J, lim)
    for r in range(P_lo.shape[0]):
        C.jac_loss(P_lo[r], I_lo[r], nq, y, u, J, lim)
    for r in range(P_en.shape[0]):
        C.jac_engine(P_en[r], I_en[r], nq, y, u, J, lim)
    for r in range(P_ty.shape[0]):
        C.jac_tyre(P_ty[r], I_ty[r], nq, y, J, lim)
    for r in range(P_ro.shape[0]):
        C.jac_road(P_ro[r], I_ro[r], nq, y, J, lim)
    for r in range(P_fo.shape[0]):
        C.jac_fork(P_fo[r], I_fo[r], nq, y, u, du, J, lim)
    for r in range(P_sy.shape[0]):
        C.jac_sync(P_sy[r], I_sy[r], nq, y, z, J, lim)
    for r in range(P_cl.shape[0]):
        C.jac_clutch(P_cl[r], I_cl[r], nq, t, y, u, z, J, lim)
    for r in range(P_pm.shape[0]):
        C.jac_pmg(P_pm[r], I_pm[r], nq, t, y, J, lim)
    for r in range(P_dr.shape[0]):
        C.jac_drive(P_dr[r], I_dr[r], nq, t, y, u, J, lim)
    for i in range(nq):
        J[i, nq + i] = 1.0
        for j in range(y.size):
            J[nq + i, j] *= minv[i]


@njit
def GUARDS(t, y, model, z, g):
    network_guards(t, y, model, z, g)


@njit
def OUTPUTS(ts, Y, a, b, z, model, REC):
    """Component outputs REC[:, k] at the samples a <= k < b (columns of Y) of one segment with the
    discrete states z: the compiled twin of the NumPy pass over time in :func:`outputs_over_time`."""
    n, nr = Y.shape[0], REC.shape[0]
    f = np.empty(n)
    rec = model[M_REC]
    B = 256                        # blocks of samples transposed through the cache
    Yb = np.empty((B, n))
    Rb = np.empty((B, nr))
    for k0 in range(a, b, B):
        m = min(B, b - k0)
        for j in range(n):
            for i in range(m):
                Yb[i, j] = Y[j, k0 + i]
        for i in range(m):
            network_eval(ts[k0 + i], Yb[i], model, z, f, rec)
            Rb[i, :] = rec
        for j in range(nr):
            for i in range(m):
                REC[j, k0 + i] = Rb[i, j]


bdf_start, bdf_advance = bdf.make_integrator("dct", __name__, EVAL, JACOBIAN, GUARDS)


# --------------------------------------------------------------------------- the network container
@dataclass
class Network:
    """Bodies, states, inputs and component tables of one driveline (all SI)."""

    body_names: list[str] = field(default_factory=list)
    inertia: list[float] = field(default_factory=list)
    state_names: list[str] = field(default_factory=list)
    rec_names: list[str] = field(default_factory=list)
    tables: dict[str, list[tuple[list[float], list[int]]]] = field(default_factory=lambda: {k: [] for k in TYPES})
    z0: list[float] = field(default_factory=list)
    guard_names: list[str] = field(default_factory=list)
    tt: np.ndarray | None = None
    tab: np.ndarray | None = None
    channels: tuple[str, ...] = ()
    position_atol: dict = field(default_factory=dict)   # body -> absolute tolerance of its position (default 1e-6)
    # its energy accumulators, after the bodies and states in y (each is a state: the error norm sees them)
    acc_names: tuple[str, ...] = ACC_NAMES

    # ---- building
    def body(self, name: str, inertia: float) -> int:
        if not inertia > 0:
            raise ValueError(f"body {name}: inertia must be > 0")
        self.body_names.append(name)
        self.inertia.append(float(inertia))
        return len(self.body_names) - 1

    def state(self, name: str) -> int:
        self.state_names.append(name)
        return len(self.state_names) - 1

    def out(self, name: str) -> int:
        self.rec_names.append(name)
        return len(self.rec_names) - 1

    def zslots(self, values) -> int:
        off = len(self.z0)
        self.z0.extend(float(v) for v in values)
        return off

    def guards(self, *names: str) -> int:
        off = len(self.guard_names)
        self.guard_names.extend(names)
        return off

    def add(self, kind: str, p, ix) -> None:
        """A component of type ``kind`` (dct.components.COMPONENTS): its parameter row and index row in
        the columns its declaration names (checked against it when the model is built)."""
        if kind not in C.COMPONENTS:
            raise ValueError(f"unknown component type {kind!r} (have {', '.join(C.COMPONENTS)})")
        self.tables[kind].append(([float(v) for v in p], [int(v) for v in ix]))

    def set_inputs(self, t: np.ndarray, table: np.ndarray, channels: tuple[str, ...]) -> None:
        """Input time tables (n_channels, n_t); a constant-zero channel is appended: index -1 means none."""
        self.tt = np.ascontiguousarray(t, float)
        self.tab = np.ascontiguousarray(np.vstack([table, np.zeros((1, len(t)))]), float)
        self.channels = tuple(channels)

    def channel(self, name: str) -> int:
        return self.channels.index(name)

    # ---- layout of y
    @property
    def nq(self) -> int:
        return len(self.body_names)

    @property
    def ns(self) -> int:
        return len(self.state_names)

    @property
    def n(self) -> int:
        return 2 * self.nq + self.ns + len(self.acc_names)

    def acc(self, name: str) -> int:
        """y index of an energy accumulator (valid once every body and state is declared)."""
        if name not in self.acc_names:
            raise ValueError(f"accumulator '{name}' is not one of this network's ({', '.join(self.acc_names)})")
        return 2 * self.nq + self.ns + self.acc_names.index(name)

    def model(self) -> tuple:
        """The tuple of arrays the kernels read (slots M_*: see network_eval), every row checked against
        its type's declaration (counts, each index inside the range of its kind, each parameter inside
        its declared range)."""
        sizes = {BODY: self.nq, STATE: self.ns, CHANNEL: len(self.channels) + 1, ZSLOT: len(self.z0),
                 ACC: len(self.acc_names), REC: len(self.rec_names), GUARD: len(self.guard_names)}
        offsets = {ACC: 2 * self.nq + self.ns}
        arrays = []
        for kind in TYPES:
            rows_ = self.tables[kind]
            for p, ix in rows_:
                C.COMPONENTS[kind].check_row(p, ix, sizes, offsets)
            width = max([N_PCOLS[kind]] + [len(r[0]) for r in rows_])
            P = np.zeros((len(rows_), width))
            for k, r in enumerate(rows_):
                P[k, :len(r[0])] = r[0]
            I = np.array([r[1] for r in rows_], np.int64).reshape(len(rows_), N_ICOLS[kind])
            arrays += [np.ascontiguousarray(P), np.ascontiguousarray(I)]
        minv = 1.0 / np.array(self.inertia, float)
        return (np.int64(self.nq), minv, self.tt, self.tab, *arrays, np.zeros(max(1, len(self.rec_names))),
                np.int64(2 * self.nq + self.ns))

    def tolerances(self, rtol: float) -> tuple[np.ndarray, np.ndarray]:
        """(rtol, atol) per state. Positions are controlled absolutely (rtol 0): angles grow without
        bound (a shaft at 300 rad/s turns 8000 rad in a manoeuvre), and a relative tolerance on them
        would let the relative angles that decide a backlash or a dog engagement drift by 1e-2 rad;
        1 urad for rotations (backlashes are ~1e-3 rad), 10 nm for translations (sleeve contacts
        deflect ~10 um), 1 mm for the vehicle travel. Speeds, first-order states and energies get the
        relative tolerance with atol 1e-6 rad/s, 1e-6 and 1e-3 J."""
        nq, ns = self.nq, self.ns
        rt, at = np.full(self.n, rtol), np.empty(self.n)
        rt[:nq] = 0.0
        at[:nq] = [self.position_atol.get(b, 1e-6) for b in self.body_names]
        at[nq:2 * nq] = 1e-6
        at[2 * nq:2 * nq + ns] = 1e-6
        at[2 * nq + ns:] = 1e-3
        return rt, at


# --------------------------------------------------------------------------- evaluation helpers
def big_empty(shape, dtype=np.float64) -> np.ndarray:
    """An uninitialised array; above 32 MB in memory advised for transparent huge pages, so the first
    touch costs a few hundred page faults instead of ~80 000 (measured on this machine: 1.0 s -> 0.04 s
    for the 340 MB of a whole manoeuvre sampled at 25.6 kHz)."""
    nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if nbytes < 32 << 20 or not hasattr(mmap, "MADV_HUGEPAGE"):
        return np.empty(shape, dtype)
    m = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS)
    try:
        m.madvise(mmap.MADV_HUGEPAGE)
    except OSError:
        pass
    return np.frombuffer(m, dtype=dtype).reshape(shape)



def rhs(net_model: tuple, t: float, y: np.ndarray, z: np.ndarray, jac: bool = False, compiled: bool = True):
    """f (and J) at one state, by the compiled or the NumPy path. The Jacobian is always the compiled
    one (:func:`JACOBIAN`): in the NumPy reference it is only the Newton matrix of SciPy's BDF."""
    n = y.size
    f = np.zeros(n)
    if compiled:
        EVAL(float(t), np.ascontiguousarray(y, float), net_model, np.asarray(z, float), f)
    else:
        with np.errstate(all="ignore"):
            network_eval(float(t), np.asarray(y, float), net_model, np.asarray(z, float), f, net_model[M_REC])
    if not jac:
        return f
    J = np.zeros((n, n))
    JACOBIAN(float(t), np.ascontiguousarray(y, float), net_model, np.asarray(z, float), J)
    return f, J


def guards(net_model: tuple, n_guards: int, t: float, y: np.ndarray, z: np.ndarray, compiled: bool = True) -> np.ndarray:
    g = np.full(n_guards, -1.0)
    if compiled:
        GUARDS(float(t), np.ascontiguousarray(y, float), net_model, np.asarray(z, float), g)
    else:
        with np.errstate(all="ignore"):
            network_guards(float(t), np.asarray(y, float), net_model, np.asarray(z, float), g)
    return g


def outputs_over_time(net: Network, net_model: tuple, t: np.ndarray, Y: np.ndarray, z_log,
                      compiled: bool = True, chunk: int = 50_000) -> np.ndarray:
    """Component outputs (n_rec, n_t) of every sample (Y: (n, n_t)), segment by segment of constant
    discrete states (``z_log``: the (time, z) of every event): compiled, a loop over the samples; or the
    NumPy kernels vectorised over the samples of each segment in chunks (the reference)."""
    rec = big_empty((len(net.rec_names), t.size))
    ts = np.ascontiguousarray(t, float)
    for a, b, z in segments(z_log, ts):
        if compiled:
            OUTPUTS(ts, Y, a, b, np.ascontiguousarray(z, float), net_model, rec)
            continue
        with np.errstate(all="ignore"):
            for c in range(a, b, chunk):
                d = min(b, c + chunk)
                network_eval(ts[c:d], Y[:, c:d], net_model, z[:, None], None, rec[:, c:d], True)
    return rec


# --------------------------------------------------------------------------- simulation driver
@dataclass
class Run:
    """Samples, events and solver statistics of one integration."""

    t: np.ndarray
    y: np.ndarray                     # (n, n_t)
    events: list[dict]
    stats: dict
    z_log: list[tuple[float, np.ndarray]]   # discrete states from each event time on

    def z(self, rows, dtype=float) -> np.ndarray:
        """Discrete states ``rows`` at the samples, (len(rows), n_t)."""
        return z_rows(self.z_log, self.t, rows, dtype)


def _reference_bdf():
    from scipy.integrate import BDF
    from scipy.integrate._ivp.common import select_initial_step

    class ReferenceBDF(BDF):
        """SciPy's BDF with a relative tolerance per state in the error scale (``rtols``), as the
        compiled integrator: the Newton tolerance stays that of the scalar rtol; the initial step is
        chosen again with the per-state scale."""

        def __init__(self, fun, t0, y0, t_bound, rtols=None, **kw):
            super().__init__(fun, t0, y0, t_bound, **kw)
            if rtols is not None:
                self.rtol = np.asarray(rtols, float)
                f = self.fun(self.t, self.y)
                self.h_abs = select_initial_step(self.fun, self.t, self.y, t_bound, self.max_step, f,
                                                 self.direction, 1, self.rtol, self.atol)
                self.D[1] = f * self.h_abs * self.direction
    return ReferenceBDF


def simulate(net: Network, y0: np.ndarray, t_end: float, sample_times: np.ndarray, on_event, *, rtol: float = 1e-4,
             max_step: float = 2e-3, kernel: str = "compiled", progress=None, max_steps: int = 5_000_000,
             max_events: int = 5000, max_wall_s: float = 120.0, stops=(), monitor=None) -> Run:
    """Integrate the network from t = 0 to ``t_end`` and sample it at ``sample_times`` (sorted, within
    [0, t_end]). ``on_event(k, t, y, z)`` is the state machine: it switches z (and may reset y) for
    guard k and returns the event record (or None). ``stops``: times in (0, t_end) where the
    integrator stops and restarts (the kinks of time laws, a schedule's phase boundaries: never
    stepped over, and no guard to find them). ``progress(t)`` and ``monitor(t, y)`` (which may raise
    to end the run, e.g. at a speed limit) are called now and then: at every event and stop, and at
    least every 20 000 steps. Past ``max_steps`` steps or ``max_wall_s`` seconds a
    :class:`SolverError` says where it was."""
    model = net.model()
    z = np.array(net.z0, float)
    y = np.array(y0, float)
    n, ng = net.n, len(net.guard_names)
    rtols, atol = net.tolerances(rtol)
    pe_slots = np.array([i for i, r in enumerate(net.rec_names) if r.startswith("pe_")], int)
    acc_switch = net.acc("sync_loss") if "sync_loss" in net.acc_names else None

    def switch(k, t, y, z):
        """Apply the state machine; a contact that a new mode no longer has gives up its elastic
        energy (a sleeve that overran a chamfer): it is counted as dissipated, so the balance closes."""
        rhs(model, t, y, z, compiled=kernel == "compiled")
        pe0 = float(model[M_REC][pe_slots].sum())
        rec = on_event(k, t, y, z)
        rhs(model, t, y, z, compiled=kernel == "compiled")
        drop = pe0 - float(model[M_REC][pe_slots].sum())
        if acc_switch is not None:
            y[acc_switch] += drop
        if rec is not None:
            rec["contact_energy_J"] = drop
        return rec

    ts = np.ascontiguousarray(sample_times, float)
    if ts.size and (ts[0] < 0 or ts[-1] > t_end or np.any(np.diff(ts) <= 0)):
        raise ValueError("sample times must increase strictly within [0, t_end]")
    Y = big_empty((n, ts.size))                # a column per sample: rows of a state are contiguous
    k0 = int(np.searchsorted(ts, 0.0, side="right"))
    Y[:, :k0] = y[:, None]
    events: list[dict] = []
    z_log = [(0.0, z.copy())]
    stats = dict(nfev=0, njev=0, nlu=0, steps=0, rejected=0, restarts=0)
    t = 0.0
    stops = sorted(float(b) for b in stops if 0.0 < b < t_end)

    def bound(t_now):
        """The end of the segment the integration is in: the next stop, or t_end."""
        return next((b for b in stops if b > t_now), t_end)

    def report(t_now, y_now):
        if progress is not None:
            progress(t_now)
        if monitor is not None:
            monitor(t_now, y_now)
    wall0 = time.perf_counter()
    budget0 = [wall0]          # the budget counts integration, not the first compilation of the kernels

    def over_budget(t_now):
        if time.perf_counter() - budget0[0] > max_wall_s:
            raise SolverError("solver.max_wall_s", f"over the {max_wall_s:g} s budget at t = {t_now:.4f} s of "
                              f"{t_end:g} s (the driveline keeps the step size tiny, or raise the budget)")

    if kernel == "compiled":
        D, J, R, piv, sf, si, g_old = bdf.new_state(n, net.nq, net.ns, ng)
        si[bdf.KOUT_] = k0
        f = np.zeros(n)
        ev = np.zeros(2)
        dirs = np.ones(ng, np.int64)
        cold = not getattr(bdf_advance, "signatures", ())   # compiled (or loaded from numba's disk cache) by the first call
        t_b = bound(t)
        bdf_start(t, y, D, J, R, piv, sf, si, model, z, rtol, rtols, atol, max_step, t_b, f, g_old)
        while True:
            status = bdf_advance(t_b, y, D, J, R, piv, sf, si, model, z, rtol, rtols, atol, max_step, 20_000, ts,
                                 Y, g_old, dirs, ev)
            if cold:                            # a cold compile (~100 s on a slow machine) is not the run's
                budget0[0], cold = time.perf_counter(), False
            t = float(sf[bdf.T_])
            report(t, y)
            over_budget(t)
            if status == bdf.PAUSE:
                if si[bdf.NSTEP_] > max_steps:
                    raise SolverError("solver.max_steps", f"more than {max_steps} steps by t = {t:.4f} s "
                                      "(the driveline keeps the step size tiny: check contact stiffness and damping)")
                continue
            if status == bdf.TOO_SMALL:
                raise SolverError("solver", f"step size too small at t = {t:.6f} s: the driveline equations "
                                  "cannot be integrated further (check the parameters near this time)")
            if status == bdf.DONE:
                if t_b >= t_end:
                    break
            else:
                rec = switch(int(ev[0]), t, y, z)
                _log_event(rec, events, z_log, t, z, max_events)
            stats["restarts"] += 1
            t_b = bound(t)
            bdf_start(t, y, D, J, R, piv, sf, si, model, z, rtol, rtols, atol, max_step, t_b, f, g_old)
        stats.update(nfev=int(si[bdf.NFEV_]), njev=int(si[bdf.NJEV_]), nlu=int(si[bdf.NLU_]), steps=int(si[bdf.NSTEP_]),
                     rejected=int(si[bdf.NFAIL_]))
    elif kernel == "reference":
        from scipy.integrate import solve_ivp

        _ReferenceBDF = _reference_bdf()

        k_out = k0
        while t < t_end:
            zc = z.copy()

            calls = [0]

            def fun(tt, yy, zc=zc, calls=calls):
                calls[0] += 1
                if calls[0] % 200 == 0:
                    over_budget(tt)
                return rhs(model, tt, yy, zc, compiled=False)

            def jac(tt, yy, zc=zc):
                return rhs(model, tt, yy, zc, jac=True, compiled=False)[1]

            last: dict = {}

            def all_guards(tt, yy, zc=zc, last=last):
                """solve_ivp asks each event function in turn at the same point: evaluate once."""
                key = (tt, yy.tobytes())
                if last.get("key") != key:
                    last["key"], last["g"] = key, guards(model, ng, tt, yy, zc, compiled=False)
                return last["g"]

            evs = []
            for k in range(ng):
                def e(tt, yy, k=k):
                    return all_guards(tt, yy)[k]
                e.terminal, e.direction = True, 1
                evs.append(e)
            t_b = bound(t)
            te = ts[k_out:][ts[k_out:] <= t_b]
            # the segment's end joins the evaluation times (its state starts the next segment)
            end_extra = t_b < t_end and (te.size == 0 or te[-1] < t_b)
            sol = solve_ivp(fun, (t, t_b), y, method=_ReferenceBDF, jac=jac, rtol=rtol, atol=atol, rtols=rtols,
                            max_step=max_step, events=evs, t_eval=np.append(te, t_b) if end_extra else te,
                            dense_output=False)
            if sol.status < 0:
                raise SolverError("solver", f"integration failed at t = {sol.t[-1] if sol.t.size else t:.6f} s: {sol.message}")
            sol_t = np.asarray(sol.t, float)
            sol_y = np.asarray(sol.y, float).reshape(n, sol_t.size)
            m = sol_t.size - (1 if end_extra and sol.status == 0 else 0)
            Y[:, k_out:k_out + m] = sol_y[:, :m]
            k_out += m
            stats["nfev"] += sol.nfev
            stats["njev"] += sol.njev
            stats["nlu"] += sol.nlu
            if sol.status == 0:
                report(t_b, sol_y[:, -1] if sol_t.size else y)
                if t_b >= t_end:
                    break
                t, y = t_b, sol_y[:, -1].copy()
                stats["restarts"] += 1
                continue
            report(float(sol_t[-1]) if sol_t.size else t, sol_y[:, -1] if sol_t.size else y)
            k = next(i for i, te in enumerate(sol.t_events) if te.size)
            t = float(sol.t_events[k][0])
            y = np.array(sol.y_events[k][0], float)
            rec = switch(k, t, y, z)
            _log_event(rec, events, z_log, t, z, max_events)
            stats["restarts"] += 1
        t = t_end
    else:
        raise ValueError(f"kernel must be 'compiled' or 'reference', got {kernel!r}")
    stats["wall_s"] = time.perf_counter() - wall0
    return Run(ts, Y, events, stats, z_log)


def _log_event(rec, events, z_log, t, z, max_events):
    if rec is not None:
        events.append(rec)
    z_log.append((t, z.copy()))
    if len(z_log) > max_events:
        last = "; ".join(f"{e['t']:.4f} s {e.get('unit', '')} {e['name']}" for e in events[-4:])
        raise SolverError("solver.max_events", f"more than {max_events} events: the state machines keep switching "
                          f"(last: {last})")


def segments(z_log: list[tuple[float, np.ndarray]], ts: np.ndarray):
    """(first sample, end sample, z) of every stretch of samples between events: a sample at an event
    time belongs to the state before it, as the integrator fills it."""
    times = np.array([t for t, _ in z_log])
    bounds = np.searchsorted(ts, times, side="right")
    bounds[0] = 0
    for k, (_, z) in enumerate(z_log):
        a, b = int(bounds[k]), int(bounds[k + 1]) if k + 1 < len(z_log) else ts.size
        if b > a:
            yield a, b, z


def z_rows(z_log: list[tuple[float, np.ndarray]], ts: np.ndarray, rows, dtype=float) -> np.ndarray:
    """Selected discrete states at the sample times, (len(rows), n_t)."""
    rows = np.asarray(rows, int)
    Z = np.empty((rows.size, ts.size), dtype)
    for a, b, z in segments(z_log, ts):
        Z[:, a:b] = z[rows][:, None]
    return Z
