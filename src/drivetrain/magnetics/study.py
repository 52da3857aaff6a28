"""The ``pmg`` study: torques of a coaxial magnetic gear by 2D nonlinear FEM (thesis §5.1.4, ch. 6).

Analyses: the pull-out (maximum) sun torque and its angle (a scan of the ring over one electrical
period at theta_s = 0, refined by a sine fit of the fundamental and solved at the peak), and the
torque ripple along the gear ratio (theta_s swept, theta_r = theta_r,peak - (n_s/n_r) theta_s);
optionally the torque-map tile (Fig. 5.7) and field probes, coil flux and EMF (§7.6).
Positions are solved through drivetrain.parallel (local pool or Dask) and drivetrain.cache.
"""
from __future__ import annotations

import math
import time
import warnings
from typing import Annotated, ClassVar, Literal

import numpy as np
import xarray as xr
from pydantic import Field, model_validator

from .. import cache as cache_mod
from .. import planetary, results
from ..errors import InputError
from ..parallel import progress_bar
from ..runner import Runner, default_runner
from ..config import StrictModel
from . import end_effects
from .fem import Sweep, system_for
from .linalg import SPDFactor
from .geometry import LengthMm, MagneticGearConfig, PMGDesign, RadiusMm, ThicknessesConfig, design_from_mm
from .materials import Steel


class DesignConfig(MagneticGearConfig, ThicknessesConfig):
    """A coaxial magnetic gear's geometry and magnets (lengths mm, Br T)."""

    # pole counts, gaps, pole arc and magnets from MagneticGearConfig, the stack from ThicknessesConfig;
    # a gear whose q is not n_s + n_r is solved, with a warning (PMGDesign checks)
    POLES_STRICT: ClassVar[bool] = False

    R_ext_mm: RadiusMm
    L_mm: LengthMm
    variant: Literal["standard", "gap", "split_gap", "split_nogap"] = "standard"
    magnet_gap_mm: float = Field(1.0, ge=0, le=100)
    segment_gap_mm: float = Field(0.3, ge=0, le=100)

    def design(self) -> PMGDesign:
        return design_from_mm(**self.model_dump(), field_name="design")

    @model_validator(mode="after")
    def _check(self):
        try:
            self.design()            # the geometry checks of PMGDesign run when the config is loaded
        except InputError as exc:    # pydantic adds the path of this table
            raise InputError(exc.field.removeprefix("design."), exc.message) from None
        return self


class MaterialsConfig(StrictModel):
    steel: Literal["1010"] | Annotated[float, Field(ge=1, le=1e6)] = Field("1010", description="'1010' (FEMM curve) or a linear mu_r (1..1e6)")


class AnalysisConfig(StrictModel):
    mesh_level: int = Field(3, ge=1, le=6)
    element_order: Literal[1, 2] = Field(1, description="1: linear triangles (fast, ~0.5 % at level 3); 2: quadratic "
                                         "(~0.1 % at level 1, 2-3x the cost per position)")
    peak_points: int = Field(12, ge=4, le=360, description="ring positions over one electrical period")
    ripple_points: int = Field(19, ge=0, le=1000, description="positions along the ratio (0: skip)")
    ripple_span_deg: float | None = Field(None, gt=0, le=360, description="sun travel; default one cogging period")
    map_points_s: int = Field(0, ge=0, le=720, description="torque map: sun positions over one pole-pair pitch (0: no map)")
    map_points_r: int = Field(0, ge=0, le=720, description="torque map: ring positions over one pole-pair pitch")
    probe_positions: int = Field(0, ge=0, le=2000, description="field probes along the ratio over one sun pole-pair pitch (0: none)")
    ring_speed_rpm: float = Field(600.0, gt=0, le=1e5, description="low-speed (ring) speed for the EMF (§7.6.3)")
    coil_turns: int = Field(100, ge=1, le=100_000)
    end_effects: Literal["none", "factor", "fem3d"] = Field(
        "none", description="'factor': the 2D torques times the quasi-3D end-effect factor k(L) "
                            "(magnetics.end_effects, < 1 ms); 'fem3d': the peak position solved again by the 3D FEM "
                            "over the gear's length L (NGSolve: the 'fem3d' extra); both report T_*_max_3d and "
                            "end_effect_factor = T_3d / T_2d")
    mesh3d_level: int = Field(1, ge=1, le=4, description="3D mesh: 1, 1.5, 2 or 3 elements across the thinner gap")
    cache: bool = True


#: nodes on one sliding-band circle above which a mesh is refused at load (a level-6 mesh of the
#: 125 mm thesis design has ~5 300; memory and time grow with the square of this count)
MAX_BAND_NODES = 20_000


class PMGStudy(StrictModel):
    study: Literal["pmg"] = "pmg"
    title: str = ""
    design: DesignConfig
    materials: MaterialsConfig = MaterialsConfig()
    analysis: AnalysisConfig = AnalysisConfig()

    @model_validator(mode="after")
    def _fem3d_installed(self):
        """The 3D FEM needs its extra: refused at load, not after the 2D solves."""
        if self.analysis.end_effects == "fem3d":
            from .fem3d import require

            require("analysis.end_effects")
        return self

    @model_validator(mode="after")
    def _mesh_size(self):
        """The mesh is sized by the air gaps (h = gap / layers): a gap tiny against the radius asks for
        a mesh no machine holds. Refused from the band-circle node count, before any meshing."""
        from .mesh import MeshLevel, ring_nodes

        n = max(ring_nodes(self.design.design(), MeshLevel(self.analysis.mesh_level)))
        if n > MAX_BAND_NODES:
            which = "gap_inner_mm" if self.design.gap_inner_mm <= self.design.gap_outer_mm else "gap_outer_mm"
            raise InputError(f"design.{which}", f"gaps of {self.design.gap_inner_mm:g} / {self.design.gap_outer_mm:g} mm "
                             f"at R_ext {self.design.R_ext_mm:g} mm need {n:.3g} nodes on a band circle at mesh_level "
                             f"{self.analysis.mesh_level} (at most {MAX_BAND_NODES}): larger gaps or a lower mesh_level")
        return self


def steel_of(key: str | float) -> Steel:
    """'1010' (FEMM's B-H curve) or a linear relative permeability."""
    return Steel() if key == "1010" else Steel(mu_r=float(key))


# every module whose code computes a cached position (editing any of them invalidates the rows)
_CODE = cache_mod.code_fingerprint("magnetics/fem.py", "magnetics/linalg.py", "magnetics/mesh.py", "magnetics/geometry.py",
                                   "magnetics/materials.py", "magnetics/probes.py", "magnetics/study.py")
_CODE_3D = cache_mod.code_fingerprint("magnetics/fem3d.py", "magnetics/geometry.py", "magnetics/materials.py")


def _solve_task(task: dict) -> list[dict]:
    """A chunk of neighbouring positions: torques and wall time of each, through the cache (a solved
    design+position is reused). Every position has the same nodes (the bodies turn rigidly), so each
    solve starts from the previous positions' potential (extrapolated along a line of positions) and
    is preconditioned by the Cholesky factor carried along (:class:`fem.Sweep`)."""
    from ..parallel import one_blas_thread

    store = cache_mod.Cache(task["cache_path"]) if task["cache_path"] else None
    probes = task.get("probes")
    probe_key = {k: np.asarray(v).tolist() for k, v in probes.items()} if probes else None
    # a fresh sweep per chunk: a position's result depends only on its chunk, never on which worker
    # ran what before (the local pool and Dask give identical numbers)
    sweep = Sweep(system_for(task["design"], task["level"], order=task["order"]), task["steel"])
    probe_names = [f"flux_{c}" for c in ("radial", "tangential")] if probes else []
    out = []
    with one_blas_thread():   # sparse Cholesky: one BLAS thread is faster here
        for angles in task["angles"]:
            key_payload = dict(design=task["design_key"], level=task["level"], order=task["order"],
                               steel=task["steel_key"], angles=[float(a) for a in angles])
            if probes:
                key_payload["probes"] = probe_key

            cold = sweep.factor.numeric == 0           # nothing solved yet in this chunk

            def compute():
                sol = sweep.solve(angles)
                res = dict(sol.torques, iterations=sol.iterations)
                if probes:
                    res.update(_probe_values(sol, probes, angles, task["L"]))
                return res

            t0 = time.perf_counter()       # timings are measured, never cached
            res, cached = (compute(), False) if store is None else \
                store.get_or_compute_status(f"pmg.position.{_CODE}", key_payload, compute,
                                            check=cache_mod.has_numbers("sun", "carrier", "ring", *probe_names))
            out.append(dict(res, seconds=time.perf_counter() - t0, cached=cached, cold=cold and not cached))
    if store is not None:
        store.close()
    return out


def _solve_seconds(rows: list[dict], warm_only: bool = False) -> float:
    """Mean wall time (s) of the positions solved (not cached); ``warm_only``: only those solved after
    another in the same chunk (warm start and factor carried along). NaN when there are none."""
    solved = [r["seconds"] for r in rows if not r["cached"] and not (warm_only and r.get("cold"))]
    return float(np.mean(solved)) if solved else math.nan


def map_orbits(d: PMGDesign, ms: int, mr: int) -> tuple[np.ndarray, int]:
    """Representatives of the torque-map grid under the gear's symmetries at theta_c = 0 (§5.1.4).

    The grid is theta_s = i 2 pi/(n_s ms), theta_r = j 2 pi/(n_r mr) over one pole-pair pitch of
    each rotor. Two more exact symmetries map grid points onto grid points when the counts allow:
    turning the whole gear by one carrier pitch 2 pi/q (the carrier comes back onto itself, so
    T(theta_s, theta_r) = T(theta_s + 2 pi/q, theta_r + 2 pi/q); a grid shift when n_s ms/q and
    n_r mr/q are whole numbers), and turning sun and ring by half a pole-pair pitch each (every
    magnet reversed: A -> -A, torques unchanged; when ms and mr are even). Returns the flat index
    of each point's representative (the smallest index in its orbit), shape (ms, mr), and the
    order of the symmetry group used (18 for 5/13/18 with ms = 72, mr = 36: 144 solves for 2592
    points)."""
    gens = []
    if (d.n_s * ms) % d.q == 0 and (d.n_r * mr) % d.q == 0:
        gens.append(((d.n_s * ms) // d.q, (d.n_r * mr) // d.q))
    if ms % 2 == 0 and mr % 2 == 0:
        gens.append((ms // 2, mr // 2))
    shifts = {(0, 0)}
    for g in gens:     # close the (abelian, finite) group generated by the shifts
        while True:
            new = {((a + g[0]) % ms, (b + g[1]) % mr) for a, b in shifts} | shifts
            if new == shifts:
                break
            shifts = new
    i, j = np.meshgrid(np.arange(ms), np.arange(mr), indexing="ij")
    rep = np.full((ms, mr), ms * mr)
    for a, b in shifts:
        rep = np.minimum(rep, ((i + a) % ms) * mr + (j + b) % mr)
    return rep, len(shifts)


PROBE_SETS = ("pole", "gap_inner", "gap_outer", "yoke_sun", "yoke_ring")


def probe_points(d: PMGDesign) -> dict[str, np.ndarray]:
    """Probe points (2, n) in each rotor's frame (§7.6.1): 5 through the middle of steel pole 0 from
    its inner to its outer radius, the middles of both gaps on pole 0's axis, 3 across each yoke.
    The coil points: the lateral edges of pole 0 at mid-radius (radial flux) and its inner and outer
    faces on the pole axis (tangential flux)."""
    R = d.R
    half = d.pole_arc_ratio * np.pi / d.q          # half the pole's angular width (pole arc = ratio x pitch)
    rm = 0.5 * (R[3] + R[4])
    eps = 1e-3 * (R[4] - R[3])
    pol = lambda r, a=0.0: np.array([np.asarray(r) * np.cos(a), np.asarray(r) * np.sin(a)])  # noqa: E731
    return {
        "pole": pol(np.linspace(R[3] + eps, R[4] - eps, 5)),
        "gap_inner": pol(np.array([0.5 * (R[2] + R[3])])),
        "gap_outer": pol(np.array([0.5 * (R[4] + R[5])])),
        "yoke_sun": pol(np.linspace(R[0], R[1], 5)[1:-1]),
        "yoke_ring": pol(np.linspace(R[6], R[7], 5)[1:-1]),
        "coil_radial": np.stack([pol(rm, -half + eps / rm), pol(rm, half - eps / rm)], 1),
        "coil_tangential": np.stack([pol(R[3] + eps), pol(R[4] - eps)], 1),
    }


def _probe_values(sol, pts: dict, angles, L: float) -> dict:
    """B_n, B_t at fixed points (carrier frame) and at points turning with their yoke; coil fluxes."""
    from . import probes

    th_s, th_c, th_r = angles
    out = {}

    def at(name, P, turn):
        c, s = np.cos(turn), np.sin(turn)
        x, y = c * P[0] - s * P[1], s * P[0] + c * P[1]
        Bx, By = probes.flux_density(sol, x, y)
        out[f"Bn_{name}"], out[f"Bt_{name}"] = probes.normal_tangential(Bx, By, x, y)

    for name in PROBE_SETS:
        at(name, np.asarray(pts[name]), th_c)
    at("yoke_sun_rotating", np.asarray(pts["yoke_sun"]), th_s)
    at("yoke_ring_rotating", np.asarray(pts["yoke_ring"]), th_r)
    for coil in ("coil_radial", "coil_tangential"):
        P = np.asarray(pts[coil])
        out[f"flux_{coil[5:]}"] = probes.coil_flux(sol, P[:, 0], P[:, 1], L)
    return out


class PositionSolver:
    """Nonlinear FEM solves of one design at lists of rotor positions (theta_s, theta_c, theta_r),
    through the cache and the runner: contiguous chunks (warm starts inside a chunk), several chunks
    per worker so the progress bar moves and the load balances. The mesh and its assembled system
    are built here once (forked pool workers inherit them; Dask workers build their own). Shared by
    the ``pmg`` study and the rig study's FEM overlay."""

    def __init__(self, design_cfg: DesignConfig, steel_key: str | float, mesh_level: int, runner: Runner,
                 cache: bool = True, order: int = 1):
        d = design_cfg.design()
        self.system = system_for(d, mesh_level, order=order)
        self.mesh = self.system.gm
        self.mesh_seconds = self.system.mesh_seconds
        self.assembly_seconds = self.system.assembly_seconds
        self.system_backend = SPDFactor().backend
        self.runner = runner
        self.steel = steel = steel_of(steel_key)
        self.base = dict(design=d, steel=steel, level=mesh_level, order=order, L=d.L, design_key=design_cfg.model_dump(),
                         steel_key=str(steel_key), cache_path=runner.cache_file() if cache else None)

    def __call__(self, angles, what: str, **extra) -> list[dict]:
        angles = list(angles)
        # one contiguous chunk per worker (each chunk starts cold), more only for long lists (progress)
        n_chunks = min(len(angles), max(self.runner.n_workers(), len(angles) // 32))
        bounds = np.linspace(0, len(angles), n_chunks + 1).astype(int)
        tasks = [dict(self.base, angles=angles[a:b], **extra) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        chunks = self.runner.map(_solve_task, tasks, what)
        return [r for c in chunks for r in c]


def run_pmg(cfg: PMGStudy, runner: Runner | None = None) -> xr.Dataset:
    runner = default_runner(runner)
    d = cfg.design.design()
    run = PositionSolver(cfg.design, cfg.materials.steel, cfg.analysis.mesh_level, runner, cfg.analysis.cache,
                         cfg.analysis.element_order)
    steel, gm = run.steel, run.mesh

    # 1. peak: ring over one electrical period at theta_s = theta_c = 0, sine fit of the fundamental
    n = cfg.analysis.peak_points
    th_r = np.arange(n) * (2 * np.pi / d.n_r) / n
    scan = run([(0.0, 0.0, t) for t in th_r], "peak scan")
    Ts = np.array([s["sun"] for s in scan])
    c1 = np.sum(Ts * np.exp(-1j * d.n_r * th_r)) * 2 / n
    # T_sun ~ Re(c1 exp(i n_r th_r)) = |c1| cos(n_r th_r + arg c1): peaks at n_r th_r = -arg c1
    th_peak = float(np.mod(-np.angle(c1) / d.n_r, 2 * np.pi / d.n_r))
    peak = run([(0.0, 0.0, th_peak)], "peak")[0]
    t0 = time.perf_counter()                # the field of the figures, solved here from nothing
    sol_peak = run.system.solve((0.0, 0.0, th_peak), steel)
    t_peak = time.perf_counter() - t0
    a_peak = sol_peak.assembled
    # 2. ripple along the ratio
    rows = []
    if cfg.analysis.ripple_points:
        # default: one period of the sun-carrier cogging, 2 pi / LCM(2 n_s, q) (Eq. 5.10)
        span = math.radians(cfg.analysis.ripple_span_deg) if cfg.analysis.ripple_span_deg else 2 * np.pi / math.lcm(2 * d.n_s, d.q)
        th_s = np.linspace(0.0, span, cfg.analysis.ripple_points)
        rows = run([(t, 0.0, th_peak - d.n_s / d.n_r * t) for t in th_s], "ripple")
    # 3. torque maps T_s(theta_s, theta_r), T_r(theta_s, theta_r) at theta_c = 0 over one pole-pair
    # pitch of each rotor: turning the sun by 2 pi/n_s or the ring by 2 pi/n_r reproduces the same
    # gear (§5.1.4, Fig. 5.8), so the whole map of Fig. 5.7 is this tile repeated
    grid = None
    if cfg.analysis.map_points_s and cfg.analysis.map_points_r:
        ms, mr = cfg.analysis.map_points_s, cfg.analysis.map_points_r
        gs = np.arange(ms) * (2 * np.pi / d.n_s) / ms
        gr = np.arange(mr) * (2 * np.pi / d.n_r) / mr
        rep, group_order = map_orbits(d, ms, mr)
        ks, kr = d.q // math.gcd(d.n_s, d.q), d.q // math.gcd(d.n_r, d.q)
        if (ms % ks or mr % kr) and group_order < 2 * d.q:
            warnings.warn(f"analysis.map_points_s/_r: with multiples of {ks} and {kr} (even) the carrier symmetry "
                          f"would cut the map's solves by {2 * d.q // group_order} more", stacklevel=2)
        unique = np.unique(rep)
        t_map = time.perf_counter()
        sols = run([(gs[k // mr], 0.0, gr[k % mr]) for k in unique], f"torque map ({len(unique)} of {ms * mr})")
        by_rep = dict(zip(unique.tolist(), sols))
        grid = (gs, gr, [by_rep[k] for k in rep.ravel().tolist()], len(unique), group_order, time.perf_counter() - t_map, sols)
    # 4. field probes, coil fluxes and EMF along the ratio over one sun pole-pair pitch (§7.6)
    probe_rows = []
    if cfg.analysis.probe_positions:
        pts = probe_points(d)
        th_sp = np.arange(cfg.analysis.probe_positions) * (2 * np.pi / d.n_s) / cfg.analysis.probe_positions
        probe_rows = run([(t, 0.0, th_peak - d.n_s / d.n_r * t) for t in th_sp], "field probes", probes=pts)
    # 5. end effects: the peak position in 3D over the length L
    end3d = end_effect_solve(cfg.design, cfg.materials.steel, th_peak, cfg.analysis.mesh3d_level, runner,
                             cfg.analysis.cache) if cfg.analysis.end_effects == "fem3d" else None
    if end3d is not None:
        end3d["coil_flux_2d"] = pole_coil_fluxes_2d(sol_peak, d)
    mp = d.mass_properties()
    every = scan + [peak] + rows + (grid[6] if grid else []) + probe_rows
    ds = xr.Dataset(
        {"scan_torque_sun": (("theta_r_scan",), Ts, {"units": "N m"}),
         "scan_torque_ring": (("theta_r_scan",), np.array([s["ring"] for s in scan]), {"units": "N m"}),
         "scan_torque_carrier": (("theta_r_scan",), np.array([s["carrier"] for s in scan]), {"units": "N m"}),
         "seconds_per_position": ((), _solve_seconds(every), {"units": "s",
                                  "long_name": "mean wall time of the positions solved in this run (NaN: all cached)"}),
         "seconds_per_warm_position": ((), _solve_seconds(every, warm_only=True), {"units": "s",
                                       "long_name": "mean wall time of the positions solved after another of their chunk"}),
         "seconds_first_position": ((), run.mesh_seconds + run.assembly_seconds + t_peak, {"units": "s",
                                    "long_name": "mesh, assembly, Newton and torques of one position from nothing"}),
         "cached_positions": ((), sum(bool(s["cached"]) for s in every), {"units": "1"})},
        coords={"theta_r_scan": ("theta_r_scan", th_r, {"units": "rad"})})
    if rows:
        ds = ds.assign_coords(theta_s_ripple=("theta_s_ripple", th_s, {"units": "rad"}))
        for k in ("sun", "carrier", "ring"):
            ds[f"ripple_torque_{k}"] = (("theta_s_ripple",), np.array([r[k] for r in rows]), {"units": "N m"})
        Tr = ds["ripple_torque_sun"].values
        ds["torque_ripple_percent"] = ((), float(np.ptp(Tr) / abs(np.mean(Tr)) * 100), {"units": "%"})
    if grid is not None:
        gs, gr, sols, n_unique, group_order, map_wall, _ = grid
        ds = ds.assign_coords(theta_s=("theta_s", gs, {"units": "rad"}), theta_r=("theta_r", gr, {"units": "rad"}))
        shape = (len(gs), len(gr))
        # names and attributes as drivetrain.mechanics.blocks.TorqueMap reads them (mgbox coupling maps)
        ds["torque_sun"] = (("theta_s", "theta_r"), np.array([x["sun"] for x in sols]).reshape(shape), {"units": "N m"})
        ds["torque_ring"] = (("theta_s", "theta_r"), np.array([x["ring"] for x in sols]).reshape(shape), {"units": "N m"})
        ds["torque_carrier"] = (("theta_s", "theta_r"), np.array([x["carrier"] for x in sols]).reshape(shape), {"units": "N m"})
        ds.attrs.update(period_s=2 * np.pi / d.n_s, period_r=2 * np.pi / d.n_r, map_solved_positions=n_unique,
                        map_symmetry_order=group_order)
        ds["map_wall_s"] = ((), map_wall, {"units": "s", "long_name": "wall time of the torque map (solves through the runner)"})
    if probe_rows:
        ds = ds.assign_coords(theta_s_probe=("theta_s_probe", th_sp, {"units": "rad"}))
        for key in probe_rows[0]:
            if key.startswith(("Bn_", "Bt_")):
                arr = np.array([r[key] for r in probe_rows])
                dim = f"point_{key[3:]}"
                ds[key] = (("theta_s_probe", dim), arr, {"units": "T"})
        w_s = cfg.analysis.ring_speed_rpm * np.pi / 30 * d.n_r / d.n_s     # sun speed for that ring speed
        for kind in ("radial", "tangential"):
            flux = np.array([r[f"flux_{kind}"] for r in probe_rows])
            ds[f"flux_{kind}"] = (("theta_s_probe",), flux, {"units": "Wb"})
            # periodic derivative: the sweep covers exactly one period of the sun
            dphi = (np.roll(flux, -1) - np.roll(flux, 1)) / (2 * (th_sp[1] - th_sp[0]))
            ds[f"emf_{kind}"] = (("theta_s_probe",), -cfg.analysis.coil_turns * dphi * w_s, {"units": "V"})
        ds.attrs.update(ring_speed_rpm=cfg.analysis.ring_speed_rpm, coil_turns=cfg.analysis.coil_turns)
    for k in ("sun", "carrier", "ring"):
        ds[f"T_{k}_max"] = ((), float(peak[k]), {"units": "N m", "long_name": f"torque on the {k} at the sun's peak"})
    ds["theta_r_peak"] = ((), th_peak, {"units": "rad"})
    if cfg.analysis.end_effects != "none":
        ds = _with_end_effects(ds, d, end3d)
    for k, v in mp.items():
        ds[k] = ((), v, {"units": "kg" if k.startswith("mass") else "kg m^2"})
    ds["node_x"] = (("node",), a_peak.p[0], {"units": "m"})
    ds["node_y"] = (("node",), a_peak.p[1], {"units": "m"})
    ds["triangles"] = (("element", "vertex"), a_peak.t.T.astype(np.int32), {"units": "1"})
    ds["material"] = (("element",), a_peak.material.astype(np.int8), {"units": "1", "long_name": "0 air, 1 steel, 2 PM"})
    ds["magnetisation"] = (("element",), a_peak.magnet.astype(np.float32), {"units": "1", "description": "radial remanence over Br"})
    ds["A_peak"] = (("node",), sol_peak.A_nodes, {"units": "Wb/m", "long_name": "vector potential at the peak"})
    ds["Bx_peak"] = (("element",), sol_peak.Bx, {"units": "T"})
    ds["By_peak"] = (("element",), sol_peak.By, {"units": "T"})
    ds.attrs.update(title=cfg.title, elements=int(gm.n_elements), unknowns=int(run.system.m),
                    element_order=int(run.system.order), mesh_seconds=run.mesh_seconds,
                    assembly_seconds=run.assembly_seconds, linear_backend=run.system_backend,
                    cogging_factor=int(planetary.cogging_factor(d.n_s, d.q)), n_s=d.n_s, n_r=d.n_r, q=d.q, L_m=d.L)
    return results.stamp(ds, study="pmg", inputs=cfg.model_dump(mode="json"))


def end_effect_solve(design_cfg: DesignConfig, steel_key: str | float, th_r: float, level: int, runner: Runner,
                     cache: bool = True) -> dict:
    """The 3D solve of the position (0, 0, th_r) (:func:`drivetrain.magnetics.fem3d.end_effect_fields`),
    through the result cache; run in this process (NGSolve uses both cores itself)."""
    from .fem3d import Mesh3D, end_effect_fields

    path = runner.cache_file() if cache else None
    store = cache_mod.Cache(path) if path else None
    payload = dict(design=design_cfg.model_dump(), steel=str(steel_key), level=level, angles=[0.0, 0.0, th_r])

    def compute():
        return end_effect_fields(design_cfg.design(), (0.0, 0.0, th_r), steel_of(steel_key), Mesh3D(level=level))

    with progress_bar(disable=not runner.progress) as bar:
        task = bar.add_task("3D end effects (mesh and one nonlinear solve)", total=1)
        if store is None:
            res, cached = compute(), False
        else:
            res, cached = store.get_or_compute_status(f"pmg.fem3d.{_CODE_3D}", payload, compute)
            store.close()
        bar.advance(task)
    return dict(res, cached=cached)


def coil_flux_factors(e: dict) -> dict[str, float]:
    """Pole-coil flux of the short gear over that of the infinitely long one, both from the 3D
    solve ``e`` (:func:`drivetrain.magnetics.fem3d.end_effect_fields`, the same position and mesh
    settings, so that the discretisation error of the flux in coarse saturating poles cancels):
    the q poles sample q relative positions of the flux waveform, so the least-squares ratio over
    them, sum Phi_L Phi_inf / sum Phi_inf^2. The factor the 2D coil flux is multiplied by."""
    out = {}
    for kind in ("radial", "tangential"):
        f3, fi = np.asarray(e["coil_flux"][kind]), np.asarray(e["coil_flux_infinite"][kind])
        out[kind] = float(f3 @ fi / (fi @ fi))
    return out


def pole_coil_fluxes_2d(sol, d: PMGDesign) -> dict[str, np.ndarray]:
    """The 2D coil fluxes (Wb, one turn, length L) of every steel pole (q,) at a solved position:
    pole 0's coil points (:func:`probe_points`) turned to each pole, L (A(p2) - A(p1))."""
    from . import probes

    pts = probe_points(d)
    kinds = ("radial", "tangential")
    P = np.stack([np.asarray(pts[f"coil_{k}"]) for k in kinds], 1)      # (xy, kind, side)
    a = sol.angles[1] + 2 * np.pi * np.arange(d.q) / d.q
    c, s_ = np.cos(a)[:, None, None], np.sin(a)[:, None, None]
    x, y = c * P[0] - s_ * P[1], s_ * P[0] + c * P[1]                    # (pole, kind, side)
    A = probes.vector_potential(sol, x.ravel(), y.ravel()).reshape(d.q, len(kinds), 2)   # one search
    out = {k: d.L * (A[:, i, 1] - A[:, i, 0]) for i, k in enumerate(kinds)}
    return out


def _with_end_effects(ds: xr.Dataset, d: PMGDesign, e: dict | None) -> xr.Dataset:
    """The end effects beside the 2D results: the quasi-3D factor k(L) of
    :mod:`drivetrain.magnetics.end_effects` and its curve over L/R_ext; with the 3D solve ``e``
    ('fem3d') the 3D torques, end_effect_factor = T_sun,3d / T_sun,2d (the same position, steel and
    magnets), the pole-coil flux factors, the axial decay of the gap field and |B| on two
    cross-sections; without it ('factor') T_*_max_3d = k T_*_max."""
    k_model = float(end_effects.factor(d))
    lr = np.geomspace(0.05, 4.0, 60)
    ds = ds.assign_coords(L_over_R=("L_over_R", lr, {"units": "1", "long_name": "gear length / external radius"}))
    ds["k_model"] = (("L_over_R",), end_effects.factor(d, lr * d.R_ext), {"units": "1", "long_name":
                     "quasi-3D end-effect factor of this cross-section against its length (magnetics.end_effects)"})
    ds["end_effect_factor_model"] = ((), k_model, {"units": "1", "long_name": "quasi-3D end-effect factor at L"})
    ds["L_over_R_design"] = ((), d.L / d.R_ext, {"units": "1", "long_name": "this gear's L / R_ext"})
    inside = end_effects.in_validity_range(d)
    ds.attrs.update(end_effects_in_fit_range=int(inside))
    if not inside:
        warnings.warn("the design lies outside the proportions the end-effect factor was fitted to "
                      "(docs/magnetics-fem3d.md): k is extrapolated", stacklevel=2)
    if e is None:
        for k in ("sun", "carrier", "ring"):
            ds[f"T_{k}_max_3d"] = ((), k_model * float(ds[f"T_{k}_max"]), {"units": "N m", "long_name":
                                   f"torque on the {k} at the 2D peak position times the quasi-3D end-effect factor"})
        ds["end_effect_factor"] = ((), k_model, {"units": "1", "long_name": "T_sun 3D / T_sun 2D: the quasi-3D factor"})
        return ds
    ds = ds.assign_coords(gap=("gap", ["inner", "outer"]), z3d=("z3d", np.asarray(e["z"]), {"units": "m"}),
                          plane_z=("plane_z", np.asarray(e["plane_z"]), {"units": "m"}),
                          r3d=("r3d", np.asarray(e["r"]), {"units": "m"}),
                          theta3d=("theta3d", np.asarray(e["theta"]), {"units": "rad"}))
    for k in ("sun", "carrier", "ring"):
        ds[f"T_{k}_max_3d"] = ((), float(e["torques"][k]), {"units": "N m",
                               "long_name": f"torque on the {k} at the 2D peak position, 3D FEM over the length L"})
    ds["T_total_3d"] = ((), float(e["torques"]["total"]), {"units": "N m",
                        "long_name": "3D Maxwell torque on the whole gear (zero for an isolated gear: a check)"})
    ds["end_effect_factor"] = ((), float(e["torques"]["sun"]) / float(ds.T_sun_max), {"units": "1",
                               "long_name": "T_sun 3D / T_sun 2D at the peak position"})
    ds["gap_rms_3d"] = (("gap", "z3d"), np.asarray(e["gap_rms"]), {"units": "T",
                        "long_name": "RMS over a revolution of B_r at the middle of each gap (3D)"})
    ds["B_plane_3d"] = (("plane_z", "r3d", "theta3d"), np.asarray(e["B_plane"]), {"units": "T",
                        "long_name": "|B| on cross-sections of the 3D solution"})
    ds = ds.assign_coords(pole=("pole", np.arange(d.q), {"units": "1", "long_name": "steel pole (carrier frame)"}))
    for kind, f in coil_flux_factors(e).items():
        ds[f"coil_flux_3d_{kind}"] = (("pole",), np.asarray(e["coil_flux"][kind]), {"units": "Wb", "long_name":
                                      f"{kind} coil flux of each pole, 3D"})
        ds[f"coil_flux_2d_{kind}"] = (("pole",), np.asarray(e["coil_flux_2d"][kind]), {"units": "Wb", "long_name":
                                      f"{kind} coil flux of each pole, 2D x L"})
        ds[f"coil_flux_factor_{kind}"] = ((), f, {"units": "1", "long_name":
                                          f"{kind} pole-coil flux of the gear / of the infinitely long gear, 3D "
                                          "(least squares over the q poles)"})
    ds["seconds_3d"] = ((), float(e["mesh_seconds"] + e["solve_seconds"]), {"units": "s",
                        "long_name": "mesh and nonlinear solve of the 3D position when it was solved"})
    ds.attrs.update(elements_3d=int(e["elements"]), unknowns_3d=int(e["ndof"]),
                    newton_iterations_3d=int(e["newton_iterations"]), cached_3d=int(bool(e["cached"])),
                    z_top_3d=float(e["extent"]["z_top"]), r_air_3d=float(e["extent"]["r_air"]))
    return ds


def _finite(v) -> float | None:
    v = float(v)
    return None if math.isnan(v) else v


#: the unit of each headline number of summary_pmg ("" text, "1" a pure number)
SUMMARY_UNITS = {"T_sun_max_Nm": "N m", "T_carrier_max_Nm": "N m", "T_ring_max_Nm": "N m", "mass_kg": "kg",
                 "J_sun_kgm2": "kg m^2", "J_ring_kgm2": "kg m^2", "J_carrier_kgm2": "kg m^2", "J_eq_kgm2": "kg m^2",
                 "torque_density_Nm_per_kg": "N m/kg", "ratio_ring_over_sun": "1", "torque_ripple_percent": "%",
                 "cogging_factor": "1", "elements": "1", "seconds_per_position": "s",
                 "seconds_per_warm_position": "s", "seconds_first_position": "s", "map_wall_s": "s",
                 "cached_positions": "1", "T_sun_max_3d_Nm": "N m", "T_ring_max_3d_Nm": "N m",
                 "end_effect_factor": "1", "end_effect_factor_model": "1", "coil_flux_factor_radial": "1",
                 "coil_flux_factor_tangential": "1", "elements_3d": "1", "seconds_3d": "s"}


def summary_pmg(ds: xr.Dataset) -> dict:
    T_sun = float(ds.T_sun_max)
    mass = float(ds.mass_kg)
    return dict(T_sun_max_Nm=T_sun, T_carrier_max_Nm=float(ds.T_carrier_max), T_ring_max_Nm=float(ds.T_ring_max),
                mass_kg=mass, J_sun_kgm2=float(ds.J_sun_kgm2), J_ring_kgm2=float(ds.J_ring_kgm2),
                J_carrier_kgm2=float(ds.J_carrier_kgm2), J_eq_kgm2=float(ds.J_eq_kgm2),
                torque_density_Nm_per_kg=abs(T_sun) / mass, ratio_ring_over_sun=float(ds.T_ring_max) / T_sun,
                torque_ripple_percent=float(ds.torque_ripple_percent) if "torque_ripple_percent" in ds else None,
                cogging_factor=int(ds.attrs["cogging_factor"]), elements=int(ds.attrs["elements"]),
                seconds_per_position=_finite(ds.seconds_per_position),
                seconds_per_warm_position=_finite(ds.seconds_per_warm_position),
                seconds_first_position=_finite(ds.seconds_first_position),
                map_wall_s=_finite(ds.map_wall_s) if "map_wall_s" in ds else None,
                cached_positions=int(ds.cached_positions),
                **({} if "end_effect_factor" not in ds else dict(
                    T_sun_max_3d_Nm=float(ds.T_sun_max_3d), T_ring_max_3d_Nm=float(ds.T_ring_max_3d),
                    end_effect_factor=float(ds.end_effect_factor),
                    end_effect_factor_model=float(ds.end_effect_factor_model))),
                **({} if "seconds_3d" not in ds else dict(
                    coil_flux_factor_radial=float(ds.coil_flux_factor_radial),
                    coil_flux_factor_tangential=float(ds.coil_flux_factor_tangential),
                    elements_3d=int(ds.attrs["elements_3d"]), seconds_3d=float(ds.seconds_3d))))
