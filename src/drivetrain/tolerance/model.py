"""One tolerance sample: the perturbed gear and its outputs by the fast models or the 2D FEM.

A sample is a row of parameter values (:func:`columns`: one column per scalar quantity, an
every-magnet target one column per magnet). :func:`perturbed` turns it into a
:class:`~drivetrain.magnetics.geometry.PMGDesign` (design fields, per-magnet remanence and position
errors, the magnets' temperature) and the rotors' eccentricities. Outputs per sample (``OUTPUTS``):

- the pull-out torques of sun and ring at theta_s = theta_c = 0 (§5.1.4): the linear (ideal-iron)
  subdomain model with the saturation correction of :class:`SaturationCorrection` (``analytic``), the
  saturating model at every sample (``saturating``, :func:`saturated_peak`), the linear model alone
  (``linear``) or the FEM's three-point peak (``fem``);
- along the gear ratio at ``positions`` sun angles over ``span`` (theta_r = theta_r,peak - (n_s/n_r)
  theta_s): the sun torque's ripple (peak to peak over the mean), the cogging (peak to peak of the
  sun torque at no load, theta_r shifted a quarter electrical period), the net radial forces on the
  sun's and the ring's bearings (their largest magnitude over the positions: the unbalanced magnetic
  pull) and the radial coil flux of one steel pole (its largest magnitude); by the linear subdomain
  model (:meth:`SubdomainModel.forces`, :meth:`SubdomainModel.pole_flux`) or the FEM;
- eccentricity in the fast models to first order: F = F(e = 0) + sum_b (K_b e_b + K'_b conj(e_b))
  (complex F_x + i F_y, e_b = e_static + e_dynamic e^{i theta_b} of rotor b), the stiffnesses K, K'
  of every position from the FEM of the nominal gear with each rotor displaced along x and y
  (:func:`eccentricity_stiffness`). The product of an eccentricity with another tolerance is
  second order and left out. In the FEM every sample's rotors are displaced as they are.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError
from ..magnetics.geometry import PMGDesign, design_from_mm

#: output -> unit
OUTPUTS = {"T_sun_max_Nm": "N m", "T_ring_max_Nm": "N m", "torque_ripple_percent": "%", "cogging_sun_Nm": "N m",
           "ump_sun_N": "N", "ump_ring_N": "N", "coil_flux_max_Wb": "Wb"}
#: eccentricity over the inner air gap below which the stiffness is read (linear, measured: the force at
#: 25, 50 and 100 um of a 1.5 mm gap is proportional within 0.5 %)
E_REF_OVER_GAP = 1.0 / 50


@dataclass(frozen=True)
class Column:
    """One sampled scalar: parameter ``index`` (into the parsed list) and magnet (0-based) of an
    every-magnet target (None otherwise); ``label`` e.g. ``Br_mags[3]``."""

    index: int
    magnet: int | None
    label: str


def columns(params) -> list[Column]:
    out = []
    for i, p in enumerate(params):
        if p.width == 1:
            out.append(Column(i, None, p.name))
        else:
            out.extend(Column(i, k, f"{p.name}[{k + 1}]") for k in range(p.width))
    return out


def perturbed(cfg, params, cols: list[Column], row: np.ndarray, nominal: PMGDesign | None = None
              ) -> tuple[PMGDesign, np.ndarray]:
    """The gear of one sample row (values in the targets' units) and its eccentricities (m),
    ((static, dynamic) of sun, (static, dynamic) of ring), shape (2, 2). ``nominal``: the config's
    gear when the caller has it already (a chunk of samples builds it once)."""
    x0 = np.array([params[c.index].target.nominal for c in cols])
    d0 = design_from_mm(**cfg.design.model_dump(), field_name="design") if nominal is None else nominal
    return apply(d0, params, cols, np.asarray(row) - x0, cfg.magnets)


def apply(d: PMGDesign, params, cols: list[Column], dev: np.ndarray, magnets) -> tuple[PMGDesign, np.ndarray]:
    """A gear ``d`` with the deviations ``dev`` (n_cols,) from the nominal values, in the targets'
    units; a parameter given in percent deviates by the same fraction of ``d``'s own value (so one
    table of tolerances applies to any candidate design, as the robust optimisation does). Returns
    the gear and its eccentricities (m), ((static, dynamic) of sun, (static, dynamic) of ring)."""
    n_mag = {"sun": 2 * d.n_s, "ring": 2 * d.n_r}
    scale = {b: np.asarray(getattr(d, f"magnet_Br_scale_{b}") or (1.0,) * n, float).copy() for b, n in n_mag.items()}
    shift = {b: np.asarray(getattr(d, f"magnet_shift_{b}") or (0.0,) * n, float).copy() for b, n in n_mag.items()}
    ecc = np.zeros((2, 2))
    kw, dT = {}, 0.0
    for c, v in zip(cols, dev):
        p = params[c.index]
        t, v = p.target, float(v)
        rel = v / t.nominal if t.nominal else 0.0            # the deviation as a fraction of the nominal value
        if t.kind == "design":
            name = t.key.removesuffix("_mm")
            base = kw.get(name, getattr(d, name))
            kw[name] = base * (1 + rel) if p.in_percent else base + (1e-3 * v if t.key.endswith("_mm") else v)
        elif t.kind == "Br_body":
            scale[t.body] *= 1 + rel
        elif t.kind == "Br_magnet":
            scale[t.body][c.magnet if c.magnet is not None else t.magnet - 1] *= 1 + rel
        elif t.kind == "angle":
            shift[t.body][c.magnet if c.magnet is not None else t.magnet - 1] += math.radians(v)
        elif t.kind == "temperature":
            dT = v
        elif t.kind == "eccentricity":
            ecc[0 if t.body == "sun" else 1, int(t.dynamic)] = 1e-3 * v
    if dT:
        fb, fmu = magnets.factors(magnets.reference_temperature_C + dT)
        kw["Br"], kw["mu_r_pm"] = kw.get("Br", d.Br) * float(fb), kw.get("mu_r_pm", d.mu_r_pm) * float(fmu)
    for b in ("sun", "ring"):
        kw[f"magnet_Br_scale_{b}"] = tuple(scale[b].tolist()) if np.any(scale[b] != 1.0) else ()
        kw[f"magnet_shift_{b}"] = tuple(shift[b].tolist()) if np.any(shift[b] != 0.0) else ()
    return replace(d, **kw), ecc


def check_ranges(cfg, params) -> None:
    """Refuse at load a table whose draws could leave no valid gear: every parameter at both ends of
    its range with the others nominal, all design thicknesses at their largest with R_ext at its
    smallest, the magnets' temperature range (mu_r >= 1), and eccentricities the FEM's sliding band
    can take."""
    cols = columns(params)
    nominal = np.array([params[c.index].target.nominal for c in cols])
    for j, c in enumerate(cols):
        p = params[c.index]
        for v in p.range():
            row = nominal.copy()
            row[j] = v
            field = f"parameters.{c.index}"
            if p.target.kind == "temperature":
                fb, fmu = cfg.magnets.factors(v)
                if fb <= 0 or cfg.design.mu_r_pm * fmu < 1:
                    raise InputError(field, f"at {v:g} degC the magnets' Br factor is {fb:.3g} and mu_r "
                                     f"{cfg.design.mu_r_pm * fmu:.3g} (need Br > 0, mu_r >= 1): a narrower range")
            if p.target.kind == "eccentricity":
                continue          # checked together below
            try:
                perturbed(cfg, params, cols, row)
            except InputError as exc:
                raise InputError(field, f"at {v:g} {p.target.unit} ({p.target.key}) the gear is invalid: "
                                 f"{exc.field}: {exc.message}") from None
    for body, gap in (("sun", cfg.design.gap_inner_mm), ("ring", cfg.design.gap_outer_mm)):
        e = sum(max(abs(v) for v in p.range()) for p in params if p.target.kind == "eccentricity" and p.target.body == body)
        if e > gap / 6:
            raise InputError("parameters", f"the {body}'s eccentricities reach {e:g} mm (static plus dynamic): at most a "
                             f"sixth of its air gap ({gap / 6:.3g} mm), which the FEM's sliding band takes")
    thick = [j for j, c in enumerate(cols) if params[c.index].target.kind == "design"
             and params[c.index].target.key.endswith("_mm")]
    if thick:
        row = nominal.copy()
        for j in thick:
            lo, hi = params[cols[j].index].range()
            row[j] = lo if params[cols[j].index].target.key == "R_ext_mm" else hi
        try:
            perturbed(cfg, params, cols, row)
        except InputError as exc:
            raise InputError("parameters", f"with every dimension at the end of its range the gear is invalid: "
                             f"{exc.field}: {exc.message}") from None


# ------------------------------------------------------------------------------ the fast models
def positions(d: PMGDesign, theta_r_peak: float, n: int, span: float) -> tuple[np.ndarray, np.ndarray]:
    """Sun and ring angles (rad) along the gear ratio from the pull-out position."""
    ths = np.arange(n) * span / n
    return ths, theta_r_peak - d.n_s / d.n_r * ths


def eccentric_force(F0: np.ndarray, K: np.ndarray | None, ecc: np.ndarray, ths: np.ndarray, thr: np.ndarray) -> np.ndarray:
    """Forces (2 bodies (sun, ring), n positions; complex N) with the eccentricities ``ecc`` (2, 2)
    to first order: F0 + sum_b K[0, :, b] e_b + K[1, :, b] conj(e_b), K (2, 2 forces, 2 displacements,
    n) complex N/m; e_b = static + dynamic e^{i theta_b}."""
    if K is None or not np.any(ecc):
        return F0
    e = np.stack([ecc[0, 0] + ecc[0, 1] * np.exp(1j * ths), ecc[1, 0] + ecc[1, 1] * np.exp(1j * thr)])   # (2, n)
    return F0 + np.einsum("fbn,bn->fn", K[0], e) + np.einsum("fbn,bn->fn", K[1], np.conj(e))


def summarise(T_peak: dict, T_pos: np.ndarray, T_cog: np.ndarray, F: np.ndarray, flux: np.ndarray, k_end: float) -> dict:
    """The scalar outputs of one sample from its pull-out torques, the sun torque along the ratio
    at the pull-out and at no load, the forces (2, n) and the coil flux (n,); torques times the
    end-effect factor ``k_end``."""
    return {"T_sun_max_Nm": k_end * T_peak["sun"], "T_ring_max_Nm": k_end * T_peak["ring"],
            "torque_ripple_percent": float(np.ptp(T_pos) / abs(np.mean(T_pos)) * 100),
            "cogging_sun_Nm": k_end * float(np.ptp(T_cog)), "ump_sun_N": float(np.max(np.abs(F[0]))),
            "ump_ring_N": float(np.max(np.abs(F[1]))), "coil_flux_max_Wb": float(np.max(np.abs(flux))),
            "theta_r_peak": T_peak["theta_r_peak"]}


#: fields of the gear with like magnets (:meth:`PMGDesign.alike`) the saturation correction depends on
ALIKE_FIELDS = ("th_yoke_s", "th_pm_s", "gap_inner", "th_poles", "gap_outer", "th_pm_r", "th_yoke_r", "R_ext", "L",
                "pole_arc_ratio", "Br", "mu_r_pm")


def alike_features(d: PMGDesign) -> np.ndarray:
    """The numbers that fix the gear with like magnets: ALIKE_FIELDS and each rotor's mean
    remanence scale."""
    return np.array([float(getattr(d, k)) for k in ALIKE_FIELDS]
                    + [float(np.mean(getattr(d, f"magnet_Br_scale_{b}") or (1.0,))) for b in ("sun", "ring")])


def from_features(d: PMGDesign, x: np.ndarray) -> PMGDesign:
    """The gear with like magnets at features x (:func:`alike_features`), the rest as in ``d``."""
    kw = dict(zip(ALIKE_FIELDS, (float(v) for v in x[:len(ALIKE_FIELDS)])))
    for b, v, n in (("sun", x[-2], d.n_s), ("ring", x[-1], d.n_r)):
        kw[f"magnet_Br_scale_{b}"] = () if v == 1.0 else (float(v),) * (2 * n)
        kw[f"magnet_shift_{b}"] = ()
    return replace(d, **kw)


def saturated_peak(d: PMGDesign, steel, z0: np.ndarray | None = None) -> tuple[dict, object]:
    """Pull-out torques by the saturating subdomain model (:class:`SaturatingModel`) and the model.
    A gear with individual magnet errors: the saturating model of its gear with like magnets
    (:meth:`PMGDesign.alike`: the mean remanence, no position errors; it keeps the gear's
    symmetries and costs a quarter of the full solve) plus what the errors change in the linear
    model at that peak, T_lin(gear) - T_lin(alike gear): first order in the errors, their product
    with the saturation left out (against the full saturating model: tests/tolerance)."""
    from ..magnetics.analytic import SaturatingModel

    alike = d.alike()
    sm = SaturatingModel(alike, steel)
    peak = sm.peak(np.pi / (2 * d.n_r), z0=z0 if z0 is not None and len(z0) == sm.nz else None)
    if alike is not d:
        th = np.array([peak["theta_r_peak"]])
        T_full = sm.base.with_magnets(d).torques(0.0, 0.0, th, carrier=False)
        T_alike = sm.base.torques(0.0, 0.0, th, carrier=False)
        peak = dict(peak, sun=peak["sun"] + float(T_full["sun"][0] - T_alike["sun"][0]),
                    ring=peak["ring"] + float(T_full["ring"][0] - T_alike["ring"][0]))
    return peak, sm


@dataclass(frozen=True)
class SaturationCorrection:
    """What saturation takes off the linear (ideal-iron) model's pull-out torques, c = T_sat,max -
    T_lin,max (sun, ring), to first order in the tolerances about the nominal gear:
    c(x) = c0 + G (x - x0) over the features x of the gear with like magnets (:func:`alike_features`),
    G by central differences of the saturating model over +-h, h the samples' standard deviation of
    each feature that varies (a secant over the sampled range, not a derivative: the piecewise-linear
    B-H curve puts kinks in the saturating model). Individual magnet errors and eccentricity do
    not change c to first order. The correction is a few per cent of the torque and its change over
    a tolerance range a small fraction of that: the error left is second order in both (against the
    saturating model at every sample: tests/tolerance)."""

    x0: np.ndarray
    c0: np.ndarray
    G: np.ndarray

    @classmethod
    def fit(cls, d0: PMGDesign, X: np.ndarray, steel) -> "SaturationCorrection":
        """``d0`` the nominal gear, X (S, n_features) the samples' features, ``steel`` the B-H law
        (a linear steel: the linear model's yokes of the same mu_r)."""
        from ..magnetics.analytic import peak_torques

        def c(x):
            d = from_features(d0, x)
            sat, _ = saturated_peak(d, steel)
            lin = peak_torques(d, steel.mu_r)
            return np.array([sat["sun"] - lin["sun"], sat["ring"] - lin["ring"]])

        x0 = alike_features(d0)
        h = X.std(axis=0) if len(X) > 1 else np.zeros(len(x0))
        G = np.zeros((2, len(x0)))
        for j in np.flatnonzero(h > 1e-9 * np.maximum(np.abs(x0), 1e-12)):
            e = np.zeros(len(x0))
            e[j] = h[j]
            G[:, j] = (c(x0 + e) - c(x0 - e)) / (2 * h[j])
        return cls(x0, c(x0), G)

    def __call__(self, d: PMGDesign) -> np.ndarray:
        return self.c0 + self.G @ (alike_features(d) - self.x0)


def evaluate_fast(d: PMGDesign, ecc: np.ndarray, steel, model: str, n_pos: int, span: float, coil_pole: int,
                  K: np.ndarray | None, end_effects: bool, correction: SaturationCorrection | None = None,
                  z0: np.ndarray | None = None) -> tuple[dict, dict]:
    """Outputs of one gear by the subdomain models (module docstring); returns the scalars and the
    profiles along the ratio (sun torque, forces (2, n) complex, coil flux) and ``z``, the
    saturating model's solution to start the next sample from. Pull-out torques: ``linear`` the
    ideal-iron (or linear-steel) model; ``analytic`` the same plus ``correction``
    (:class:`SaturationCorrection`); ``saturating`` :func:`saturated_peak` at every sample."""
    from ..magnetics import end_effects as ee
    from ..magnetics.analytic import SubdomainModel, peak_torques

    sm = None
    if model == "saturating":
        peak, sm = saturated_peak(d, steel, z0)
        lin = sm.base if sm.design is d else sm.base.with_magnets(d)
    else:
        lin = SubdomainModel(d, None if steel.mu_r is None else steel.mu_r)
        peak = peak_torques(d, model=lin)
        if model == "analytic" and correction is not None:
            c = correction(d)
            peak = dict(peak, sun=peak["sun"] + float(c[0]), ring=peak["ring"] + float(c[1]))
    ths, thr = positions(d, peak["theta_r_peak"], n_pos, span)
    at = lin.along(ths, 0.0, thr, pole=coil_pole - 1)
    T_cog = lin.torques(ths, 0.0, thr - np.pi / (2 * d.n_r), carrier=False)["sun"]
    F = eccentric_force(np.stack([at["F_sun"], at["F_ring"]]), K, ecc, ths, thr)
    k_end = ee.factor(d) if end_effects else 1.0
    out = summarise(peak, at["sun"], T_cog, F, at["flux_radial"], k_end)
    return out, dict(T_sun=at["sun"], F=F, flux=at["flux_radial"], z=None if sm is None else sm.z)


def evaluate_fem(d: PMGDesign, ecc: np.ndarray, steel_key, level: int, n_pos: int, span: float, coil_pole: int,
                 end_effects: bool, theta_r0: float | None = None) -> tuple[dict, dict]:
    """The same outputs by the 2D FEM: the pull-out torques by the three-point peak fit
    (:func:`~drivetrain.magnetics.fem.fem_torques`), then every position solved with the
    rotors displaced by their eccentricities (:meth:`GearSystem.solve` ``shifts``), the forces by
    the weighted Maxwell stress (:meth:`GearSystem.forces`), the coil flux from A at the coil's
    sides (:func:`~drivetrain.magnetics.study.pole_coil_fluxes_2d`)."""
    from ..magnetics import end_effects as ee
    from ..magnetics.fem import Sweep, fem_torques, system_for
    from ..magnetics.study import pole_coil_fluxes_2d, steel_of
    from ..parallel import one_blas_thread

    steel = steel_of(steel_key)
    linear_mu = steel.mu_r if steel.linear else 1e4
    peak = fem_torques(d, level, np.pi / (2 * d.n_r) if theta_r0 is None else theta_r0, nonlinear=not steel.linear,
                       linear_mu_r=linear_mu)
    ths, thr = positions(d, peak["theta_r_peak"], n_pos, span)
    sweep = Sweep(system_for(d, level), steel)
    T, Tc, F, flux = [], [], [], []
    with one_blas_thread():
        for ts, tr in zip(ths, thr):
            e_s = ecc[0, 0] + ecc[0, 1] * np.exp(1j * ts)
            e_r = ecc[1, 0] + ecc[1, 1] * np.exp(1j * tr)
            shifts = ((e_s.real, e_s.imag), (0.0, 0.0), (e_r.real, e_r.imag)) if np.any(ecc) else None
            sol = sweep.solve((ts, 0.0, tr), shifts=shifts)
            T.append(sol.torques["sun"])
            f = sol.forces
            F.append([complex(*f["sun"]), complex(*f["ring"])])
            flux.append(pole_coil_fluxes_2d(sol, d)["radial"][coil_pole - 1])
        for ts, tr in zip(ths, thr - np.pi / (2 * d.n_r)):
            Tc.append(sweep.solve((ts, 0.0, tr)).torques["sun"])
    F = np.array(F).T
    k_end = ee.factor(d) if end_effects else 1.0
    out = summarise(peak, np.array(T), np.array(Tc), F, np.array(flux), k_end)
    return out, dict(T_sun=np.array(T), F=F, flux=np.array(flux))


def eccentricity_stiffness(d: PMGDesign, steel_key, level: int, ths: np.ndarray, thr: np.ndarray) -> np.ndarray:
    """K and K' (2, 2 forces (sun, ring), 2 displaced rotors (sun, ring), n) complex N/m at the
    positions: the FEM forces with each rotor displaced by e_ref = gap/50 along x and along y,
    less the concentric gear's (its mesh noise), F = K e + K' conj(e) solved from the two
    directions: K = (F_x - i F_y)/(2 e), K' = (F_x + i F_y)/(2 e)."""
    from ..magnetics.fem import Sweep, system_for
    from ..magnetics.study import steel_of
    from ..parallel import one_blas_thread

    sweep = Sweep(system_for(d, level), steel_of(steel_key))
    out = np.zeros((2, 2, 2, len(ths)), complex)
    e = {0: E_REF_OVER_GAP * d.gap_inner, 1: E_REF_OVER_GAP * d.gap_outer}
    with one_blas_thread():
        for k, (ts, tr) in enumerate(zip(ths, thr)):
            f0 = sweep.solve((ts, 0.0, tr)).forces
            base = np.array([complex(*f0["sun"]), complex(*f0["ring"])])
            for b in (0, 1):
                Fd = []
                for dx, dy in ((e[b], 0.0), (0.0, e[b])):
                    shifts = [(0.0, 0.0)] * 3
                    shifts[2 * b] = (dx, dy)
                    f = sweep.solve((ts, 0.0, tr), shifts=shifts).forces
                    Fd.append(np.array([complex(*f["sun"]), complex(*f["ring"])]) - base)
                out[0, :, b, k] = (Fd[0] - 1j * Fd[1]) / (2 * e[b])
                out[1, :, b, k] = (Fd[0] + 1j * Fd[1]) / (2 * e[b])
    return out

