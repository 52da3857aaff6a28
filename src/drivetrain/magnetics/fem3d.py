"""3D nonlinear magnetostatics of the coaxial magnetic gear: end effects of a short gear (issue 19;
the 2D problem of thesis Eq. 5.6-5.9 without the infinite-length assumption). Needs the optional
extra ``fem3d`` (NGSolve, which brings its mesher Netgen).

Formulation: the total magnetic scalar potential phi, H = -grad phi (no currents anywhere in the gear,
so H is curl-free and phi single-valued), with

    div B = 0,   B = mu0 mu_r H + Br (magnets, radial Br),   B = mu(|H|^2) H (steel),   B = mu0 H (air),

weak form  int mu grad phi . grad v = int Br . grad v  (divided by mu0 inside the code). Second-order
Lagrange elements on curved tetrahedra (NGSolve ``H1(order=2)``, Netgen's mesh of the exact OCC
geometry) give B piecewise linear, as the 2D FEM's second-order A_z elements do; one unknown per
node and edge, a third of the H(curl) vector potential's, and no gauge. Newton's method on the
nonlinear steel law, the Jacobian by NGSolve's automatic linearisation of the same form (no
derivative written by hand), each step by conjugate gradients preconditioned with BDDC.

The steel law is the 2D FEM's one (:class:`~drivetrain.magnetics.materials.Steel`, nu piecewise
linear in b^2 through the B-H points) inverted exactly at 4000 points (``Steel.h_form_table``) and
interpolated linearly in h^2: the same B-H curve to 1e-4 (tested).

Half the length, the mid-plane z = 0 a symmetry plane. The gear (magnets radial and uniform along z,
every region a prism) is mirror-symmetric about its mid-plane, so phi is even in z and H_z = B_z = 0
there: the natural condition of this formulation (B . n = 0), nothing to impose. The outer
boundary (a cylinder of radius ``r_air`` closed at z = ``L/2 + z_air``) carries phi = 0 (H
tangential zero); it is far enough when moving it no longer changes the torque
(:func:`air_convergence`, in the tests and the docs).

Torques: the Maxwell stress averaged over the volume of a cylindrical shell in each air gap (the 3D
form of Arkkio's method, as the 2D FEM): T = (1/(r_o - r_i)) int_shell r B_r B_theta / mu0 dV, the
shell taken over the whole height of the model, the end air included, so that the shell closes on
its two caps, where the torque density r B_theta B_z / mu0 vanishes: B_theta = 0 on the outer
boundary (phi = 0 there), B_z = 0 on the mid-plane. T_sun = T(inner gap), T_sun + T_carrier = T(outer gap), the total T(shell outside the
ring yoke) = T_sun + T_carrier + T_ring must vanish for an isolated gear: ``total``, the check.

The 2D limit: with ``infinite=True`` the gear fills a slab between two symmetry planes (no end
air): the field of an infinitely long gear, whose torque per unit length the tests compare with the
2D FEM.
"""
from __future__ import annotations

import contextlib
import math
import os
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, SolverError
from .geometry import PMGDesign
from .materials import MU0, Steel

PM_REGIONS = ("pm_sun_out", "pm_sun_in", "pm_ring_out", "pm_ring_in")
LAYERS_ACROSS_GAP = {1: 1.0, 2: 1.5, 3: 2.0, 4: 3.0}    # mesh level -> elements across the thinner gap
DEFAULT_LEVEL = 1


MISSING = "'fem3d' needs NGSolve: pip install 'drivetrain[fem3d]'"


def available() -> bool:
    """Whether NGSolve (the ``fem3d`` extra) is installed."""
    import importlib.util

    return importlib.util.find_spec("ngsolve") is not None and importlib.util.find_spec("netgen") is not None


def require(field_name: str) -> None:
    """Refuse, in one line naming the config field, a 3D option when NGSolve is not installed (at load)."""
    if not available():
        raise InputError(field_name, MISSING)


def _ngsolve():
    try:
        import ngsolve  # noqa: F401
        from netgen import occ  # noqa: F401
    except ImportError as e:  # pragma: no cover - the extra is installed in CI
        raise InputError("analysis.end_effects", f"{MISSING} ({e})") from None
    import ngsolve
    from netgen import occ
    return ngsolve, occ


@dataclass(frozen=True)
class Mesh3D:
    """Element sizes of the 3D mesh: ``level`` 1 (coarse) .. 4; in each air gap ``h_gap`` = the
    thinner gap / LAYERS_ACROSS_GAP[level], in the magnets and poles 2 h_gap, elsewhere up to
    ``h_max`` (m, default a tenth of R_ext). ``z_air``: air beyond the gear's end (m; default
    ``default_z_air``), ``r_air``: radius of the outer boundary (m; default R_ext + z_air)."""

    level: int = DEFAULT_LEVEL
    z_air: float | None = None
    r_air: float | None = None
    h_max: float | None = None

    def __post_init__(self):
        if self.level not in LAYERS_ACROSS_GAP:
            raise InputError("mesh3d.level", f"must be one of {sorted(LAYERS_ACROSS_GAP)}, got {self.level}")
        for name in ("z_air", "r_air", "h_max"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise InputError(f"mesh3d.{name}", f"must be a positive length (m), got {v}")

    def max_size(self, d: PMGDesign) -> float:
        return self.h_max or 0.1 * d.R_ext

    def h_gap(self, d: PMGDesign) -> float:
        return min(d.gap_inner, d.gap_outer) / LAYERS_ACROSS_GAP[self.level]

    def air(self, d: PMGDesign) -> tuple[float, float]:
        z = self.z_air if self.z_air is not None else default_z_air(d)
        r = self.r_air if self.r_air is not None else d.R_ext + z
        if r <= d.R_ext * (1 + 1e-9):
            raise InputError("mesh3d.r_air", f"must exceed R_ext = {1e3 * d.R_ext:.2f} mm, got {1e3 * r:.2f} mm")
        return z, r


def default_z_air(d: PMGDesign) -> float:
    """Air beyond the gear's end (m): the radial extent of the magnets-to-magnets stack (R6 - R1),
    at least 10 mm: the torque changes by less than 0.1 % when it is doubled (measured on the
    Table 6.5 and 7.7 gears, tests/magnetics/test_fem3d.py)."""
    return max(d.R[6] - d.R[1], 10e-3)


# ---------------------------------------------------------------------------------------- geometry
def _geometry(d: PMGDesign, angles, mesh: Mesh3D, infinite: bool):
    """The OCC geometry of half the gear (z from the mid-plane 0 to L/2) with its end air, every
    region named by material; angles (theta_s, theta_c, theta_r) in rad."""
    if d.magnet_Br_scale_sun or d.magnet_Br_scale_ring:
        raise InputError("design", "the 3D FEM takes one remanence for all magnets; individual magnet errors are "
                         "modelled in 2D (the tolerance study)")
    _, occ = _ngsolve()
    th_s, th_c, th_r = (float(a) for a in angles)
    R = d.R
    hz = 0.5 * d.L
    z_air, r_air = mesh.air(d)
    z_top = hz if infinite else hz + z_air
    r_out = R[7] + (R[5] - R[4])      # the shell outside the ring yoke where the total torque is read
    if not infinite:
        r_out = min(r_out, 0.5 * (R[7] + r_air))
    h_gap = mesh.h_gap(d)
    h_max = mesh.max_size(d)

    def annulus(r0, r1, z1):
        c = occ.Cylinder(occ.Pnt(0, 0, 0), occ.Z, r1, z1)
        return c - occ.Cylinder(occ.Pnt(0, 0, 0), occ.Z, r0, z1) if r0 > 0 else c

    def sector(r0, r1, a0, a1):
        # the annulus cut by a wedge (the sectors span less than pi)
        rb = 2 * r1 / math.cos(0.5 * (a1 - a0))
        wp = occ.WorkPlane(occ.Axes((0, 0, 0), n=occ.Z, h=occ.X))
        wp.MoveTo(0, 0).LineTo(rb * math.cos(a0), rb * math.sin(a0)).LineTo(rb * math.cos(a1), rb * math.sin(a1)).Close()
        return wp.Face().Extrude(hz) * annulus(r0, r1, hz)

    solids = []

    def add(solid, material, maxh):
        solid.mat(material)
        solid.maxh = maxh
        solids.append(solid)

    add(annulus(R[0], R[1], hz), "steel", 4 * h_gap)
    add(annulus(R[6], R[7], hz), "steel", 4 * h_gap)
    for n, r0, r1, th, body in ((d.n_s, R[1], R[2], th_s, "sun"), (d.n_r, R[5], R[6], th_r, "ring")):
        for s in d.magnet_sectors(body):
            add(sector(r0, r1, th + s.a0, th + s.a1), f"pm_{body}_{'out' if s.magnetisation > 0 else 'in'}", 2 * h_gap)
    for s in d.pole_sectors():
        add(sector(R[3], R[4], th_c + s.a0, th_c + s.a1), "steel", 2 * h_gap)
    # the poles' band and the gaps are air shells over the whole height (the Arkkio volumes)
    poles_band = annulus(R[3], R[4], hz)
    for s in solids[-d.q:]:
        poles_band = poles_band - s
    add(poles_band, "air_poles", 2 * h_gap)
    add(annulus(R[2], R[3], z_top), "gap_inner", h_gap)
    add(annulus(R[4], R[5], z_top), "gap_outer", h_gap)
    add(annulus(R[7], r_out, z_top), "air_outside", 2 * h_gap)
    box = occ.Cylinder(occ.Pnt(0, 0, 0), occ.Z, r_out if infinite else r_air, z_top)
    box.faces.name = "outer"
    for s in solids:
        box = box - s
    box.mat("air")
    box.maxh = h_max
    shape = occ.Glue([box] + solids)
    for f in shape.faces:
        c = f.center
        if abs(c.z) < 1e-9 * d.L or (infinite and abs(c.z - z_top) < 1e-9 * d.L):
            f.name = "mid"
    return occ.OCCGeometry(shape), dict(z_top=z_top, r_out=r_out, r_air=r_air, h_gap=h_gap)


# ---------------------------------------------------------------------------------------- solution
@dataclass
class Solution3D:
    """One solved position: torques (N m, the whole gear: twice the half model), the mesh and solver
    figures, and the NGSolve mesh and flux-density function (``mesh``, ``B``) for sampling fields."""

    torques: dict[str, float]
    angles: tuple[float, float, float]
    elements: int
    ndof: int
    newton_iterations: int
    cg_iterations: int
    residual: float
    mesh_seconds: float
    solve_seconds: float
    extent: dict[str, float]
    mesh: object = field(repr=False, default=None)
    B: object = field(repr=False, default=None)

    def flux_density(self, points: np.ndarray) -> np.ndarray:
        """B (T) at points (3, n) in m inside the half model (0 <= z <= its top): (3, n)."""
        pts = np.asarray(points, float)
        mp = self.mesh(pts[0], pts[1], pts[2])
        return np.asarray(self.B(mp), float).reshape(-1, 3).T

    def polar_field(self, r: np.ndarray, theta: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(B_r, B_theta, B_z) in T on the grid r x theta x z (m, rad, m): (3, nr, ntheta, nz)."""
        R, TH, Z = np.meshgrid(np.asarray(r, float), np.asarray(theta, float), np.asarray(z, float), indexing="ij")
        B = self.flux_density(np.stack([(R * np.cos(TH)).ravel(), (R * np.sin(TH)).ravel(), Z.ravel()]))
        c, s_ = np.cos(TH).ravel(), np.sin(TH).ravel()
        out = np.stack([B[0] * c + B[1] * s_, -B[0] * s_ + B[1] * c, B[2]])
        return out.reshape((3,) + R.shape)


def gap_profile(sol: Solution3D, d: PMGDesign, nz: int = 41, ntheta: int = 720) -> tuple[np.ndarray, np.ndarray]:
    """The axial decay of the air-gap field: the RMS over a revolution of B_r at the middle of each
    gap (T), against z from the mid-plane to the top of the model: (z (nz,), rms (2, nz); row 0 the
    inner gap, row 1 the outer)."""
    R = d.R
    z = np.linspace(0.0, sol.extent["z_top"] * (1 - 1e-6), nz)
    th = np.arange(ntheta) * (2 * np.pi / ntheta)
    rms = [np.sqrt(np.mean(sol.polar_field([0.5 * (a + b)], th, z)[0, 0] ** 2, axis=0))
           for a, b in ((R[2], R[3]), (R[4], R[5]))]
    return z, np.array(rms)


def solve(d: PMGDesign, angles=(0.0, 0.0, None), steel: Steel = Steel(), *, mesh: Mesh3D = Mesh3D(),
          order: int = 2, infinite: bool = False, tol: float = 1e-8, max_iter: int = 40,
          threads: int | None = None) -> Solution3D:
    """Solve the 3D gear at rotor angles (theta_s, theta_c, theta_r) in rad (theta_r None: the ideal
    fundamental's peak pi/(2 n_r), as the 2D peak search starts). Newton converged when the residual
    (A/m, the equation divided by mu0) is below ``tol`` of the magnet source; torques in N m for
    the whole length L (``infinite``: of a length L of an infinitely long gear)."""
    ngs, _ = _ngsolve()
    if order not in (1, 2, 3):
        raise InputError("fem3d.order", f"must be 1, 2 or 3, got {order}")
    th = tuple(float(a) if a is not None else math.pi / (2 * d.n_r) for a in angles)
    t0 = time.perf_counter()
    geo, extent = _geometry(d, th, mesh, infinite)
    n_threads = threads or _threads()
    ngs.SetNumThreads(n_threads)
    # NGSolve's task manager keeps its threads spinning while open: only with more than one thread
    with ngs.TaskManager() if n_threads > 1 else contextlib.nullcontext():
        m = ngs.Mesh(geo.GenerateMesh(maxh=mesh.max_size(d), grading=0.4))
        m.Curve(max(order, 2))
        t1 = time.perf_counter()
        out = _solve_mesh(ngs, m, d, steel, order, tol, max_iter, extent["r_out"])
    t2 = time.perf_counter()
    return Solution3D(angles=th, elements=m.ne, mesh_seconds=t1 - t0, solve_seconds=t2 - t1, extent=extent,
                      mesh=m, **out)


def _threads() -> int:
    """Threads of one 3D solve: ``$DRIVETRAIN_FEM3D_THREADS``; else one inside a worker process (a pool
    or pytest-xdist worker shares the cores with its siblings, and NGSolve's spinning threads slowed
    two such solves side by side 10-20 times, measured), else the usable cores, at most two."""
    import multiprocessing

    env = os.environ.get("DRIVETRAIN_FEM3D_THREADS")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise InputError("DRIVETRAIN_FEM3D_THREADS", f"must be a positive integer, got '{env}'") from None
    if os.environ.get("PYTEST_XDIST_WORKER") or multiprocessing.parent_process() is not None:
        return 1
    return max(1, min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))


def _solve_mesh(ngs, m, d: PMGDesign, steel: Steel, order: int, tol: float, max_iter: int, r_out: float) -> dict:
    from ngsolve.krylovspace import CGSolver

    x, y = ngs.x, ngs.y
    fes = ngs.H1(m, order=order, dirichlet="outer")
    u, v = fes.TnT()
    mu_r = _permeability(ngs, m, d, steel)
    rr = ngs.sqrt(x * x + y * y)
    er = ngs.CF((x / rr, y / rr, 0))
    sign = m.MaterialCF({"pm_sun_out": 1, "pm_ring_out": 1, "pm_sun_in": -1, "pm_ring_in": -1}, default=0)
    M = (d.Br / MU0) * sign * er                       # Br / mu0 (A/m)
    a = ngs.BilinearForm(fes, symmetric=True)
    a += mu_r(ngs.grad(u)) * ngs.grad(u) * ngs.grad(v) * ngs.dx
    f = ngs.LinearForm(fes)
    f += M * ngs.grad(v) * ngs.dx(definedon=m.Materials("pm_.*"))
    f.Assemble()
    gfu = ngs.GridFunction(fes)
    free = fes.FreeDofs()
    res = gfu.vec.CreateVector()
    du = gfu.vec.CreateVector()
    fnorm = _norm(f.vec, free)

    def residual(vec):
        a.Apply(vec, res)
        res.data -= f.vec
        return _norm(res, free)

    r = residual(gfu.vec)
    it = cg_total = 0
    while r > tol * fnorm:
        if it >= max_iter:
            raise SolverError("fem3d", f"Newton did not converge in {max_iter} steps (residual {r / fnorm:.1e})")
        # Jacobi: no set-up, ~800 CG steps on the Table 6.5 gear (BDDC: 2 steps after a 17 s set-up,
        # AMG 75 after 6 s; measured on 145 000 tetrahedra, bench/bench_fem3d.py)
        pre = ngs.Preconditioner(a, "local")
        a.AssembleLinearization(gfu.vec)
        # inexact Newton: CG to a fraction eta of the residual, tighter as it falls (quadratic
        # convergence), no tighter than the final tolerance needs; a linear gear in one step
        eta = 0.1 * tol if steel.linear else max(min(0.1, r / fnorm), 0.1 * tol * fnorm / r)
        cg = CGSolver(a.mat, pre.mat, tol=min(eta, 0.1), maxiter=20000)
        du.data = cg * res
        cg_total += cg.iterations
        # backtracking line search on the residual norm (the steel law is monotone: a step of the
        # full Newton direction is accepted near the solution)
        step, base = 1.0, gfu.vec.CreateVector()
        base.data = gfu.vec
        while True:
            gfu.vec.data = base - step * du
            r_new = residual(gfu.vec)
            if r_new < r or step < 1 / 64:
                break
            step /= 2
        if r_new >= r:
            raise SolverError("fem3d", f"the Newton line search failed at step {it + 1} (residual {r / fnorm:.1e})")
        r = r_new
        it += 1
    B = MU0 * (-mu_r(ngs.grad(gfu)) * ngs.grad(gfu) + M)
    return dict(torques=_torques(ngs, m, d, B, order, r_out), ndof=fes.ndof, newton_iterations=it, cg_iterations=cg_total,
                residual=r / fnorm, B=B)


def _norm(vec, free) -> float:
    a = vec.FV().NumPy()
    return float(np.linalg.norm(a[np.asarray(free, bool)]))


def _permeability(ngs, m, d: PMGDesign, steel: Steel):
    """mu_r of every region as a function of the potential's gradient (-H): the magnets' mu_r_pm, air
    1, the steel's law at |H|^2 (piecewise linear in h^2, :meth:`Steel.h_form_table`) or its linear
    mu_r. One function for the Newton form and for B afterwards."""
    mats = set(m.GetMaterials())
    magnets = {k: d.mu_r_pm for k in PM_REGIONS if k in mats}
    if steel.linear:
        law = None
    else:
        h2, mu_table = steel.h_form_table()
        law = ngs.BSpline(2, [0.0] + list(h2), list(mu_table))

    def mu_r(grad):
        mu_steel = steel.mu_r if law is None else law(grad * grad)
        return m.MaterialCF(dict(magnets, steel=mu_steel), default=1.0)

    return mu_r


def _torques(ngs, m, d: PMGDesign, B, order: int, r_out: float) -> dict[str, float]:
    """Arkkio torques (N m) of the whole gear from the half model: T(shell) = 2/(r_o - r_i) int r B_r
    B_theta / mu0 dV over the shell's part of the half model."""
    x, y = ngs.x, ngs.y
    rr = ngs.sqrt(x * x + y * y)
    density = (x * B[0] + y * B[1]) * (-y * B[0] + x * B[1]) / rr / MU0     # r B_r B_theta / mu0
    R = d.R
    shells = {"gap_inner": (R[2], R[3]), "gap_outer": (R[4], R[5]), "air_outside": (R[7], r_out)}
    T = {}
    for name, (r0, r1) in shells.items():
        T[name] = 2.0 * ngs.Integrate(density, m, definedon=m.Materials(name), order=2 * order) / (r1 - r0)
    return {"sun": T["gap_inner"], "carrier": T["gap_outer"] - T["gap_inner"], "ring": T["air_outside"] - T["gap_outer"],
            "total": T["air_outside"]}


def plane_field(sol: Solution3D, d: PMGDesign, z: float, nr: int = 48, ntheta: int = 360) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """|B| (T) on the cross-section at height z (m) over the gear (bore to R_ext): (r (nr,), theta
    (ntheta,), |B| (nr, ntheta))."""
    R = d.R
    r = np.linspace(R[0], R[7], nr + 2)[1:-1]
    th = np.arange(ntheta) * (2 * np.pi / ntheta)
    B = sol.polar_field(r, th, [z])[..., 0]
    return r, th, np.sqrt(np.sum(B ** 2, axis=0))


def pole_coil_fluxes(sol: Solution3D, d: PMGDesign, n_quad: int = 12) -> dict[str, np.ndarray]:
    """Flux (Wb, one turn, the whole length L) of the two coils of every steel pole (q,), pole p at
    theta_c + 2 pi p / q, as the 2D probes define them (:func:`drivetrain.magnetics.study.probe_points`)
    over the length: the radial coil Phi = int_{-L/2}^{L/2} int B_r r_m dtheta dz over the pole's arc
    at mid-radius r_m, the tangential coil Phi = -int int B_theta dr dz over the pole's radial extent
    on its axis (the 2D L (A(p2) - A(p1)) for a field constant in z). Gauss-Legendre with
    ``n_quad`` points per direction on the half model, doubled (phi even in z)."""
    R = d.R
    half = d.pole_arc_ratio * np.pi / d.q
    rm = 0.5 * (R[3] + R[4])
    x, w = np.polynomial.legendre.leggauss(n_quad)
    z, wz = 0.25 * d.L * (x + 1), 0.25 * d.L * w                      # [0, L/2]
    poles = sol.angles[1] + 2 * np.pi * np.arange(d.q) / d.q
    th = (poles[:, None] + half * x[None, :]).ravel()                   # (q n,) arc points of every pole
    Br = sol.polar_field([rm], th, z)[0, 0].reshape(d.q, n_quad, n_quad)  # (pole, arc point, z)
    radial = 2 * rm * half * np.einsum("pjk,j,k->p", Br, w, wz)
    r, wr = rm + 0.5 * (R[4] - R[3]) * x, 0.5 * (R[4] - R[3]) * w
    Bt = sol.polar_field(r, poles, z)[1]                                # (r, pole, z)
    tangential = -2 * np.einsum("ipk,i,k->p", Bt, wr, wz)
    return {"radial": radial, "tangential": tangential}


def end_effect_fields(d: PMGDesign, angles, steel: Steel = Steel(), mesh: Mesh3D = Mesh3D()) -> dict:
    """What the pmg study reports of one 3D solve, as plain numbers and lists (cacheable): the
    torques (N m), the solver figures, the axial decay of the gap field (:func:`gap_profile`),
    |B| on the mid-plane and near the end, at 90 % of the half-length (:func:`plane_field`), and the
    pole-coil fluxes (:func:`pole_coil_fluxes`) of the gear and of the same position infinitely
    long (a second, smaller solve: the reference of the coil-flux ratio).

    Solved in a freshly spawned process: OpenCascade (Netgen's geometry kernel) keeps a thread pool
    that a forked process inherits without its threads, so a process forked after any 3D solve
    deadlocks in its next one (seen in CI: a demo worker forked from a test process hung in
    BRepMesh's parallel loop). A spawned process starts clean whatever its parent did; it costs
    about 2 s of imports beside a solve of 45 s. The thread count is decided here, in the caller."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from ..parallel import die_with_parent

    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn"),
                             initializer=die_with_parent) as pool:
        return pool.submit(_end_effect_fields, d, tuple(angles), steel, mesh, _threads()).result()


def _end_effect_fields(d: PMGDesign, angles, steel: Steel, mesh: Mesh3D, threads: int) -> dict:
    sol = solve(d, angles, steel, mesh=mesh, threads=threads)
    z, rms = gap_profile(sol, d)
    planes = [0.0, 0.45 * d.L]
    fields = [plane_field(sol, d, zp) for zp in planes]
    coils = pole_coil_fluxes(sol, d)
    # the same position infinitely long on the same mesh settings: the reference of the coil-flux
    # ratio. The flux through a coarse saturating pole is off by up to 4 % (level 1, radial coil)
    # against the 2D FEM's; the ratio to the infinite gear cancels that (level 1 and 2 ratios within
    # 0.3 %, measured on the prototype), the torques need no such care (0.1 %)
    inf = pole_coil_fluxes(solve(d, angles, steel, mesh=mesh, infinite=True, threads=threads), d)
    return dict(torques=sol.torques, elements=sol.elements, ndof=sol.ndof, newton_iterations=sol.newton_iterations,
                coil_flux={k: v.tolist() for k, v in coils.items()},
                coil_flux_infinite={k: v.tolist() for k, v in inf.items()}, residual=sol.residual, mesh_seconds=sol.mesh_seconds, solve_seconds=sol.solve_seconds,
                z=z.tolist(), gap_rms=rms.tolist(), plane_z=planes, r=fields[0][0].tolist(),
                theta=fields[0][1].tolist(), B_plane=[f[2].tolist() for f in fields], extent=sol.extent)
