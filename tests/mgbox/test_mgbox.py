"""Issue 3 done-when: steady speeds vs Fig. 7.8 intersections, P vs PI steady-state error, pole slip
with bounded torque, energy conservation, PID closed loop (Eq. 7.22), bad input."""
import copy
import math

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_ivp

from drivetrain.config import read_toml, validate
from drivetrain.errors import InputError
from drivetrain.mechanics.blocks import EngineMap, PMGCoupling, TorqueMap
from drivetrain.mgbox import upshift
from drivetrain.mgbox.control import PID, ShiftSchedule, pid_poles_eq_7_22, pid_transfer_eq_7_22, ramp
from drivetrain.mgbox.simulate import E_IN, W_IN, energy_balance_error, simulate
from drivetrain.mgbox.study import MgboxStudy, build, run_mgbox, run_mgbox_variants, summary_mgbox
from drivetrain.runner import Runner

from conftest import EXAMPLES


def data_of(name, **edits):
    d = copy.deepcopy(read_toml(EXAMPLES / name))
    for path, value in edits.items():
        node = d
        *head, last = path.split(".")
        for h in head:
            node = node[int(h)] if h.isdigit() else node.setdefault(h, {})
        node[last] = value
    return d


def cfg_of(name, **edits):
    """One config of an example (its [variants] left out)."""
    d = data_of(name, **edits)
    d.pop("variants", None)
    return validate(MgboxStudy, d)


def run_controllers(name, gains: dict, workers=1, **edits):
    """The example with one variant per controller {name: (Kp, Ki, Kd) multipliers}, run as the CLI does."""
    from drivetrain.variants import expand

    d = data_of(name, **edits)
    d["variants"] = {k: {"set": {"controller.gains": list(g)}} for k, g in gains.items()}
    return run_mgbox_variants(expand(MgboxStudy, d), Runner(workers=workers, progress=False))


def test_analytic_steady_speeds_equal_fig_7_8_intersections():
    p = upshift.UpshiftParameters()
    r = upshift.upshift(p)
    for tau, w_sim in ((p.tau1, r["steady_gear1"]), (p.tau2, r["steady_gear2"])):
        # independent: the quadratic T_M0 - k w - T_BM = (f0 + T_BR)/(tau eta) + f2 w^2/(tau^3 eta)
        a, b, c = p.f2 / (tau ** 3 * p.eta), p.k_M, p.T_BM + (p.f0 + p.T_BR) / (tau * p.eta) - p.T_M0
        w_exact = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
        assert w_sim == pytest.approx(w_exact, rel=2e-4)
        assert upshift.steady_speed(p, tau) == pytest.approx(w_exact, rel=1e-10)
    T = r["times"]
    assert T["t2"] - T["t1"] == pytest.approx(p.t_CM / 2) and T["t4"] - T["t3"] == pytest.approx(p.t_CM / 2)
    # phase 3 ends exactly at synchronism: w_M = tau2 w_R
    wm = np.interp(T["t3"], r["t"], r["omega_motor"])
    wr = np.interp(T["t3"], r["t"], r["omega_ring"])
    assert wm == pytest.approx(p.tau2 * wr, rel=1e-3)


def test_p_leaves_error_pi_removes_it():
    """Test #1 with a long control phase: P settles at e = T_BM / Kp, PI drives e to zero."""
    edits = {"shift.start": 3.0, "shift.control": 6.0, "simulation.t_end": 11.0}
    cfg = cfg_of("mgbox_test1.toml", **edits)
    ds = run_controllers("mgbox_test1.toml", {"P": (1.0, 0.0, 0.0), "PI": (5.0, 2.0, 0.0)}, **edits)
    T = cfg.shift.schedule().times
    at = lambda c: ds.sel(variant=c).sel(time=T["control_end"] - 0.01, method="nearest")  # noqa: E731
    e = {c: float(at(c).omega_sync2 - at(c).omega_in) for c in ("P", "PI")}
    kp = float(ds.kp.sel(variant="P"))
    assert e["P"] == pytest.approx(cfg.motor.bearing_torque / kp, rel=0.1)   # P: the bearing torque needs e != 0
    assert abs(e["PI"]) < 0.02 * abs(e["P"])


def test_default_test1_keeps_synchronism_with_every_controller():
    ds = run_controllers("mgbox_test1.toml", {"P": (1.0, 0.0, 0.0), "PI": (5.0, 2.0, 0.0), "PID": (5.0, 2.0, 0.1)},
                         workers=2)
    assert not ds.pole_slip.any()
    # the P controller leaves the error T_BM / Kp at the engagement; PI and PID reduce it
    e = {str(c): abs(float(ds.speed_error_at_engagement_rad_s.sel(variant=c))) for c in ds.variant.values}
    assert e["P"] == pytest.approx(15.0 / float(ds.kp.sel(variant="P")), rel=0.1)
    assert e["PI"] < 0.25 * e["P"] and e["PID"] < 0.25 * e["P"]


def test_overload_slips_and_torque_stays_bounded():
    # the engine (no rev limiter in the model) runs away behind the slipping gear: past the default
    # speed limit of 5000 rad/s within 1.4 s, allowed here up to 2e4 rad/s
    cfg = cfg_of("pmg_driveline_full_throttle.toml", **{"gears.0.T_max": 40.0, "gears.0.damping_ratio": 0.0,
                                                        "simulation.t_end": 3.0, "simulation.max_speed_rad_s": 2e4})
    ds = run_mgbox(cfg, Runner(workers=1, progress=False)).isel(variant=0)
    psi = ds.load_angle.sel(gear=1).values
    assert np.ptp(psi) > 10 * 2 * np.pi                       # many poles slipped: torque limiter
    assert np.max(np.abs(ds.T_mag_ring)) <= 13 / 5 * 40.0 * (1 + 1e-9)
    assert np.max(np.abs(ds.T_mag_sun)) <= 40.0 * (1 + 1e-9)
    # the ring no longer follows the ratio: it is far below the synchronous speed
    assert float(ds.omega_sync1[-1]) < 0.5 * float(ds.omega_in[-1])
    # within bounds and without slip at the nominal pull-out torque
    ok = run_mgbox(cfg_of("pmg_driveline_full_throttle.toml", **{"simulation.t_end": 3.0}), Runner(workers=1,
                   progress=False)).isel(variant=0)
    assert np.ptp(ok.load_angle.sel(gear=1).values) < np.pi


def test_loss_free_run_conserves_energy():
    # electric motor: the engine map's rising full-load torque at low speed is a negative damping that
    # makes the undamped coupling mode grow until the gear slips (a real effect, kept out of this test)
    cfg = cfg_of("pmg_driveline_generic.toml", **{"load.f0": 0.0, "load.f2": 0.0, "gears.0.damping_ratio": 0.0,
                                                  "motor.kind": "electric", "motor.T0": 100.0, "motor.k": 0.1,
                                                  "simulation.t_end": 6.0})
    model = build(cfg)
    run = simulate(model, 6.0, 73.3, dt_out=1e-3)
    s = run.signals
    # input work integrated independently from the sampled torque and speed (trapezoid)
    w_in = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(run.t) * (s["T_source"][1:] * run.y[W_IN][1:] +
                                                                     s["T_source"][:-1] * run.y[W_IN][:-1]))])
    stored = s["kinetic_energy"] + s["coupling_energy"] - (s["kinetic_energy"][0] + s["coupling_energy"][0])
    err = np.max(np.abs(stored - w_in)) / np.max(np.abs(w_in)) * 100
    assert err < 0.1
    assert energy_balance_error(run) < 0.1
    assert np.allclose(run.y[E_IN], w_in, rtol=1e-3, atol=1e-3 * np.max(w_in))


def test_gearshift_energy_balance_with_losses_and_moving_carrier():
    cfg = cfg_of("mgbox_test3.toml", **{"shift.start": 2.0, "simulation.t_end": 4.0,
                                       "controller.gains": [5.0, 2.0, 0.1]})
    ds = run_mgbox(cfg, Runner(workers=1, progress=False))
    assert float(ds.energy_balance_error.max()) < 0.1
    assert float(np.abs(ds.work_carrier).max()) > 0          # the moving carrier does work on the field


def test_pid_closed_loop_matches_eq_7_22():
    m, c, k = 1.0, 10.0, 20.0
    pid = PID(350.0, 300.0, 50.0, tf=1e-4)
    num, den = pid_transfer_eq_7_22(m, c, k, pid)
    t = np.linspace(0, 2.0, 2001)
    _, y_tf = signal.step((num, den), T=t)

    def rhs(_t, s):
        x, v, I, ef = s
        e = 1.0 - x
        u, _, _ = pid.output(e, I, ef)
        dI, def_ = pid.state_derivatives(e, I, ef)
        return [v, (u - c * v - k * x) / m, dI, def_]

    # start the derivative filter at the initial error so the ideal derivative's impulse is not kept
    # (Eq. 7.22 puts Kd s in the numerator: an impulse of Kd at t = 0, i.e. an initial velocity Kd/m)
    sol = solve_ivp(rhs, (0, 2.0), [0.0, pid.kd / m, 0.0, 1.0], t_eval=t, rtol=1e-9, atol=1e-11, method="LSODA")
    assert np.max(np.abs(sol.y[0] - y_tf)) < 0.01
    assert np.all(np.real(pid_poles_eq_7_22(m, c, k, pid)) < 0)
    assert num[-1] / den[-1] == pytest.approx(1.0)                   # Ki != 0: T(0) = 1, no steady-state error


def test_unstable_gains_are_warned_with_poles():
    cfg = cfg_of("mgbox_test2.toml", **{"shift.start": 2.0, "simulation.t_end": 4.5,
                                       "controller.gains": [-1.0, 0.0, 0.0]})
    with pytest.warns(UserWarning, match="controller.gains: the closed loop is unstable, poles"):
        run_mgbox(cfg, Runner(workers=1, progress=False))


@pytest.mark.parametrize("edits, field", [
    ({"gears.0.q": 17}, "gears[0].q"),
    ({"shift.control": -0.1}, "shift.control"),
    ({"shift.neutral": 0.1}, "shift.control"),                 # test 3: control overlapped with a shorter neutral
    ({"driver.tvo": [[0.0, 1.2]]}, "driver.tvo"),
    ({"driver.tvo": [[0.0, 0.5], [0.0, 0.6]]}, "driver.tvo"),
    ({"simulation.t_end": 15.5}, "shift"),
])
def test_bad_input(edits, field):
    with pytest.raises(InputError) as exc:
        cfg_of("mgbox_test3.toml", **edits)
    assert exc.value.field == field, str(exc.value)


def test_schedule_tables_7_3_and_7_6():
    t = ShiftSchedule(15.0, 0.5, 0.2, 0.8, 0.5).times            # Table 7.3
    assert (t["disengage"], t["neutral"], t["control"], t["engage"], t["done"]) == pytest.approx((15, 15.5, 15.7, 16.5, 17))
    t = ShiftSchedule(15.0, 0.3, 0.4, 0.4, 0.3, overlap=True, modulation="tanh").times   # Tables 7.5-7.6
    assert (t["neutral"], t["control"], t["engage"], t["done"]) == pytest.approx((15.3, 15.3, 15.7, 16.0))
    assert ramp(0.0, "tanh") == pytest.approx(0.0) and ramp(1.0, "tanh") == pytest.approx(1.0)
    s = ShiftSchedule(15.0, 0.5, 0.2, 0.8, 0.5)
    assert s.coefficients(15.25) == pytest.approx((0.5, 0.0)) and s.coefficients(16.75) == pytest.approx((0.0, 0.5))


def test_coupling_torques_balance_and_ratio():
    g = PMGCoupling(5, 13, 18, 100.0, damping=0.3)
    Ts, Tc, Tr, _ = g.torques(0.1, 0.02, -0.3, 10.0, 0.0, -3.0)
    assert Ts + Tc + Tr == pytest.approx(0.0, abs=1e-12)       # Eq. 5.11 with q = n_s + n_r
    Ts, Tc, Tr, _ = PMGCoupling(5, 13, 18, 100.0).torques(0.0, 0.0, math.pi / 2 / 13, 0.0, 0.0, 0.0)
    assert Tr / Ts == pytest.approx(13 / 5) and Ts == pytest.approx(-100.0)   # peak: T_ring/T_sun = n_r/n_s


def test_netcdf_torque_map_reproduces_sine_law(tmp_path):
    import xarray as xr
    g = PMGCoupling(5, 13, 18, 100.0)
    ths = np.linspace(0, 2 * np.pi, 181)[:-1]
    thr = np.linspace(0, 2 * np.pi, 469)[:-1]
    S, R = np.meshgrid(ths, thr, indexing="ij")
    Ts, _, Tr, _ = g.torques(S, 0.0, R, 0.0, 0.0, 0.0)
    path = tmp_path / "map.nc"
    xr.Dataset({"torque_sun": (("theta_s", "theta_r"), Ts, {"units": "N m"}),
                "torque_ring": (("theta_s", "theta_r"), Tr, {"units": "N m"})},
               coords={"theta_s": ("theta_s", ths, {"units": "rad"}), "theta_r": ("theta_r", thr, {"units": "rad"})}
               ).to_netcdf(path, engine="h5netcdf")
    m = TorqueMap.from_netcdf(path)
    pts_s, pts_r = np.array([0.37, 4.1, 7.0]), np.array([1.3, -0.4, 2.2])
    ms, mr = m(pts_s, pts_r)
    es, _, er, _ = g.torques(pts_s, 0.0, pts_r, 0.0, 0.0, 0.0)
    assert np.allclose(ms, es, atol=1.0) and np.allclose(mr, er, atol=2.6)


def test_engine_map_table_4_3():
    e = EngineMap()
    assert e(4200 * 2 * np.pi / 60, 1.0) == pytest.approx(115.0)
    assert e(5000 * 2 * np.pi / 60, 1.0) * 5000 * 2 * np.pi / 60 == pytest.approx(57e3)
    assert e(2000 * 2 * np.pi / 60, 0.0) < 0                    # engine braking at closed throttle


def test_summary_keys_and_three_tests():
    for name in ("mgbox_test1.toml", "mgbox_test2.toml", "mgbox_test3.toml"):
        s = summary_mgbox(run_controllers(name, {"P": (1.0, 0.0, 0.0), "PI": (5.0, 2.0, 0.0), "PID": (5.0, 2.0, 0.1)},
                                          **{"shift.start": 2.0, "simulation.t_end": 4.5}))
        for key in ("shift_duration_s", "speed_error_at_engagement_rad_s", "speed_oscillation_pp_rad_s",
                    "peak_jerk", "pole_slip", "steady_speed_gear1_rad_s", "steady_speed_gear2_rad_s"):
            assert key in s
        assert set(s["variants"]) == {"P", "PI", "PID"} and s["variant"] == "P"
        assert s["steady_speed_gear2_rad_s"] < s["steady_speed_gear1_rad_s"]       # upshift


def test_a_stiff_model_ends_in_a_solver_error_within_its_budget():
    """No hangs: a pull-out torque of 1e5 N m makes the coupling mode so fast that the explicit
    integrator crawls; with a 2 s budget the run stops with a SolverError naming the time reached."""
    import time

    from drivetrain.errors import SolverError

    cfg = cfg_of("mgbox_test1.toml", **{"gears.0.T_max": 1e5, "gears.1.T_max": 1e5, "simulation.max_wall_s": 2.0})
    t0 = time.perf_counter()
    with pytest.raises(SolverError, match="budget"):
        run_mgbox(cfg, Runner(workers=1, progress=False))
    assert time.perf_counter() - t0 < 15
