"""The pmg study end to end on a coarse mesh: summary keys, ratio, cache reuse, CLI errors."""
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from drivetrain import cache
from drivetrain.config import validate
from drivetrain.magnetics.study import PMGStudy, run_pmg, summary_pmg
from drivetrain.runner import Runner

from conftest import EXAMPLES


def small(**analysis):
    d = tomllib.loads((EXAMPLES / "pmg_prototype.toml").read_text())
    d["analysis"].update(dict(mesh_level=1, peak_points=6, ripple_points=3), **analysis)
    return validate(PMGStudy, d)


def test_pmg_study_summary_and_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("DRIVETRAIN_CACHE", str(tmp_path / "cache.sqlite"))
    cfg = small()
    ds = run_pmg(cfg, Runner(workers=1, progress=False))
    s = summary_pmg(ds)
    for key in ("T_sun_max_Nm", "T_carrier_max_Nm", "T_ring_max_Nm", "mass_kg", "J_sun_kgm2", "J_ring_kgm2",
                "J_carrier_kgm2", "J_eq_kgm2", "torque_density_Nm_per_kg", "ratio_ring_over_sun",
                "torque_ripple_percent", "cogging_factor", "elements", "seconds_per_position"):
        assert key in s
    assert s["T_sun_max_Nm"] > 0
    assert s["ratio_ring_over_sun"] == pytest.approx(13 / 5, rel=0.02)
    # the sine fit's peak is the maximum of the scan, within the scan resolution
    assert s["T_sun_max_Nm"] >= 0.98 * float(ds.scan_torque_sun.max())
    assert s["cogging_factor"] == 2 and s["mass_kg"] == pytest.approx(0.7372, abs=1e-4)
    n_before = len(cache.Cache(tmp_path / "cache.sqlite"))
    again = run_pmg(cfg, Runner(workers=1, progress=False))          # every position comes from the cache
    assert len(cache.Cache(tmp_path / "cache.sqlite")) == n_before
    np.testing.assert_array_equal(again.scan_torque_sun.values, ds.scan_torque_sun.values)
    # timings are measured, never cached: the second run solved no position of the study and reports
    # no solve time per position; the figures' field (one position from nothing) is timed every run
    total = ds.sizes["theta_r_scan"] + ds.sizes.get("theta_s_ripple", 0) + 1 + ds.sizes.get("theta_s_probe", 0)
    assert int(again.cached_positions) == total
    assert int(ds.cached_positions) <= 1 and float(ds.seconds_per_position) > 0   # the first ripple point is the peak
    assert summary_pmg(again)["seconds_per_position"] is None
    assert summary_pmg(again)["seconds_first_position"] > 0


def test_pmg_cli_bad_geometry(tmp_path):
    text = (EXAMPLES / "pmg_prototype.toml").read_text().replace("th_yoke_s_mm = 13.0", "th_yoke_s_mm = 45.0")
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    p = subprocess.run([sys.executable, "-m", "drivetrain", "pmg", str(cfg), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().startswith("error: design.R_ext: the stack")


def test_torque_map_periodicity_and_use_as_coupling_map(tmp_path, monkeypatch):
    monkeypatch.setenv("DRIVETRAIN_CACHE", str(tmp_path / "cache.sqlite"))
    from drivetrain import results
    from drivetrain.magnetics.fem import solve
    from drivetrain.magnetics.materials import Steel
    from drivetrain.magnetics.mesh import GearMesh
    from drivetrain.mechanics.blocks import TorqueMap

    cfg = small(peak_points=4, ripple_points=0, map_points_s=18, map_points_r=18)
    ds = run_pmg(cfg, Runner(workers=1, progress=False))
    assert ds.torque_sun.shape == (18, 18)
    # carrier pitch and half pole-pair shifts: a group of order 18, so 324 points need 18 solves
    assert ds.attrs["map_symmetry_order"] == 18 and ds.attrs["map_solved_positions"] == 18
    # the symmetries the map relies on, checked by solving points that were filled in from their
    # representatives directly (and one the sun turned by a whole pole-pair pitch further on)
    d = cfg.design.design()
    gm = GearMesh.build(d, 1)
    for i, j, extra in ((1, 2, 2 * np.pi / 5), (7, 11, 0.0), (13, 5, 0.0)):
        th_s, th_r = float(ds.theta_s[i]), float(ds.theta_r[j])
        direct = solve(gm, (th_s + extra, 0.0, th_r), Steel()).torques
        assert direct["sun"] == pytest.approx(float(ds.torque_sun[i, j]), rel=0.01, abs=0.02)
        assert direct["ring"] == pytest.approx(float(ds.torque_ring[i, j]), rel=0.01, abs=0.05)
    # the fundamental: T_sun follows sin(n_s th_s + n_r th_r + phi) over the tile
    S, R = np.meshgrid(ds.theta_s.values, ds.theta_r.values, indexing="ij")
    basis = np.stack([np.sin(5 * S + 13 * R).ravel(), np.cos(5 * S + 13 * R).ravel()], 1)
    coef, *_ = np.linalg.lstsq(basis, ds.torque_sun.values.ravel(), rcond=None)
    fit = basis @ coef
    assert np.corrcoef(fit, ds.torque_sun.values.ravel())[0, 1] > 0.99
    # the saved study file is a coupling map for the mgbox PMG block
    path = results.save(ds, tmp_path / "pmg.nc")
    m = TorqueMap.from_netcdf(path)
    ts, tr = m(ds.theta_s.values[1] + 2 * np.pi / 5, ds.theta_r.values[2] - 2 * np.pi / 13)
    assert float(ts) == pytest.approx(float(ds.torque_sun[1, 2]), rel=1e-9)
    assert float(tr) == pytest.approx(float(ds.torque_ring[1, 2]), rel=1e-9)


def test_field_probes_flux_and_emf(tmp_path, monkeypatch):
    monkeypatch.setenv("DRIVETRAIN_CACHE", str(tmp_path / "cache.sqlite"))
    cfg = small(peak_points=4, ripple_points=0, probe_positions=12)
    ds = run_pmg(cfg, Runner(workers=1, progress=False))
    assert ds.Bn_pole.shape == (12, 5) and ds.Bn_yoke_sun_rotating.shape == (12, 3)
    # the EMF differentiates the sweep as a periodic signal: check that periodicity with an independent
    # solve one sun pole-pair pitch later (same ring offset along the ratio)
    from drivetrain.magnetics import probes
    from drivetrain.magnetics.fem import solve
    from drivetrain.magnetics.materials import Steel
    from drivetrain.magnetics.mesh import GearMesh
    from drivetrain.magnetics.study import probe_points
    d = cfg.design.design()
    pitch = 2 * np.pi / 5
    sol = solve(GearMesh.build(d, 1), (pitch, 0.0, float(ds.theta_r_peak) - 5 / 13 * pitch), Steel())
    P = probe_points(d)["coil_radial"]
    later = probes.coil_flux(sol, P[:, 0], P[:, 1], d.L)
    assert later == pytest.approx(float(ds.flux_radial[0]), rel=0.02, abs=0.02 * float(np.abs(ds.flux_radial).max()))
    # the poles carry a flux that alternates with the sun: its swing dominates its mean
    flux = ds.flux_radial.values
    assert np.ptp(flux) > 0.5 * np.max(np.abs(flux))
    assert float(np.max(np.abs(ds.Bn_pole))) > 0.3      # tesla-level fields in the steel pole
    from drivetrain.magnetics.plots import plot_pmg
    names = {p.name for p in plot_pmg(ds, tmp_path)}
    assert {"field_probes.png", "flux_emf.png"} <= names
