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
from drivetrain.mgbox.simulate import W_IN, energy_balance_error, simulate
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
    assert np.allclose(run.work_in, w_in, rtol=1e-3, atol=1e-3 * np.max(w_in))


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
        u = pid.output(e, I, ef)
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


@pytest.mark.parametrize("edits, field", [
    ({"shift.engage": 0.5}, "shift.engage"),                  # t_CM / 2 each way (Eq. 7.8-7.11)
    ({"motor.kind": "engine"}, "motor.kind"),
    ({"motor.T0": 10.0}, "motor.T0"),                         # 10 N m < T_BM + (f0 + T_BR) / (tau eta)
    ({"gears.1.n_s": 3, "gears.1.n_r": 15}, "gears"),         # tau2 = 5 > tau1 = 2.6: not an upshift
    ({"analytic.eta": 1.5}, "analytic.eta"),
])
def test_the_analytic_upshift_refuses_at_load_naming_the_driveline_field(edits, field):
    """The analytic upshift reads the gearbox's own [motor], [load], [[gears]] and [shift] tables: what
    it cannot run is refused when loading, naming the field of those tables."""
    with pytest.raises(InputError) as exc:
        cfg_of("mgbox_analytic.toml", **edits)
    assert exc.value.field == field, str(exc.value)


def test_schedule_tables_7_3_and_7_6():
    t = ShiftSchedule(15.0, 0.5, 0.2, 0.8, 0.5).times            # Table 7.3
    assert (t["disengage"], t["neutral"], t["control"], t["engage"], t["done"]) == pytest.approx((15, 15.5, 15.7, 16.5, 17))
    t = ShiftSchedule(15.0, 0.3, 0.4, 0.4, 0.3, overlap=True, modulation="tanh").times   # Tables 7.5-7.6
    assert (t["neutral"], t["control"], t["engage"], t["done"]) == pytest.approx((15.3, 15.3, 15.7, 16.0))
    assert ramp(0.0, "tanh") == pytest.approx(0.0) and ramp(1.0, "tanh") == pytest.approx(1.0)
    s = ShiftSchedule(15.0, 0.5, 0.2, 0.8, 0.5)
    assert s.coefficients(15.25) == pytest.approx((0.5, 0.0)) and s.coefficients(16.75) == pytest.approx((0.0, 0.5))
    # the network's PMGs engage by the same schedule (tanh carrier: the ramp is not its own inverse)
    from drivetrain.dct.network import M_REC, rhs

    model, net = network_of("mgbox_test3.toml", **{"shift.carrier_profile": "tanh"})
    m = net.model()
    sch = model.schedule
    for t in np.linspace(sch.times["disengage"] - 0.1, sch.times["done"] + 0.1, 41):
        rhs(m, t, model.initial_state(300.0, net.n), net.z0)
        c = [m[M_REC][net.rec_names.index(f"pmg{k}_c")] for k in (1, 2)]
        assert c == pytest.approx(sch.coefficients(t), abs=1e-12)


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


def test_a_stiff_coupling_runs_and_a_budget_stops_a_run():
    """The implicit integrator takes a stiff coupling in its stride: a pull-out torque of 1e5 N m (a
    coupling mode at 1.8 kHz, which the explicit RK45 of earlier versions could not finish) runs the
    20 s of test #1 within 60 s of wall time and stays synchronous (the load angle moves < pi); and a
    budget of 1 ms stops a run with a SolverError naming the time reached."""
    import time

    from drivetrain.errors import SolverError

    stiff = {"gears.0.T_max": 1e5, "gears.1.T_max": 1e5}
    cfg = cfg_of("mgbox_test1.toml", **stiff)
    t0 = time.perf_counter()
    ds = run_mgbox(cfg, Runner(workers=1, progress=False)).isel(variant=0)
    assert time.perf_counter() - t0 < 60
    assert not bool(ds.pole_slip)
    assert np.ptp(ds.load_angle.sel(gear=1).values[ds.time.values < 15.0]) < np.pi
    with pytest.raises(SolverError, match="budget"):
        run_mgbox(cfg_of("mgbox_test1.toml", **stiff, **{"simulation.max_wall_s": 1e-3}),
                  Runner(workers=1, progress=False))


def network_of(name, **edits):
    cfg = cfg_of(name, **edits)
    from drivetrain.mgbox.study import controller

    model = build(cfg, controller(cfg)[0] if cfg.case == "gearshift" else None)
    return model, model.network(cfg.simulation.t_end)


@pytest.mark.parametrize("name, edits", [("mgbox_test1.toml", {}),
                                         ("mgbox_test3.toml", {"controller.gains": [5.0, 2.0, 0.1],
                                                               "shift.carrier_profile": "tanh",
                                                               "shift.tvo_modulation": "tanh"}),
                                         ("pmg_driveline_generic.toml", {})])
def test_pmg_and_drive_jacobians_match_central_differences_at_every_point(name, edits):
    """The partial derivatives of the PMG coupling, the drive (motor or engine map, throttle blending,
    PID) and the losses (generated from their kernels by drivetrain.autodiff) agree with central
    differences of the compiled and of the NumPy right-hand side at every one of 40 random states and
    times through the gearshift, none skipped."""
    from drivetrain.dct.network import rhs

    model, net = network_of(name, **edits)
    m = net.model()
    rng = np.random.default_rng(3)
    nq, n = net.nq, net.n
    T = model.schedule.times if model.schedule is not None else {"disengage": 0.0, "done": 10.0}
    h = np.array([1e-7, 1e-7, 1e-6, 1e-6, 1e-7, 1e-7] + [1.0] * (n - 6))
    cols = np.arange(2 * nq + net.ns)
    for trial in range(40):
        t = rng.uniform(T["disengage"] - 0.2, T["done"] + 0.2)
        y = np.zeros(n)
        y[:2] = rng.uniform(-3, 3, 2)
        y[2] = rng.uniform(50, 450)
        y[3] = -y[2] * rng.uniform(0.3, 0.5)
        y[4:6] = rng.normal(0, 20, 2)
        for compiled in (True, False):
            f, J = rhs(m, t, y, net.z0, jac=True, compiled=compiled)
            Jfd = np.zeros_like(J)
            for j in cols:
                e = np.zeros(n)
                e[j] = h[j]
                Jfd[:, j] = (rhs(m, t, y + e, net.z0, compiled=compiled)
                             - rhs(m, t, y - e, net.z0, compiled=compiled)) / (2 * h[j])
            A, B = J[nq:2 * nq + net.ns][:, cols], Jfd[nq:2 * nq + net.ns][:, cols]
            scale = np.max(np.abs(A), axis=1, keepdims=True) + 1e-9
            assert np.all(np.abs(A - B) <= 1e-5 * scale + 1e-6 * np.abs(A)), (trial, compiled, np.abs(A - B).max())


def test_free_coupling_oscillates_at_its_small_signal_frequency():
    """Loss-free, no drive torque: a load angle of 0.05 rad released from rest oscillates at
    w^2 = (T_max / n_s)(n_s^2 / J_in + n_r^2 / J_out) (the linearised Eq. 5.11); the period from the
    zero crossings of the simulated psi within 0.1 %."""
    from drivetrain.mgbox.simulate import coupling_mode_rad_s

    cfg = cfg_of("pmg_driveline_generic.toml", **{"load.f0": 0.0, "load.f2": 0.0, "load.bearing_torque": 0.0,
                                                  "motor.bearing_torque": 0.0, "gears.0.damping_ratio": 0.0,
                                                  "motor.kind": "electric", "motor.T0": 1e-9, "motor.k": 0.0})
    model = build(cfg)
    g = model.gears[0]
    net = model.network(1.0)
    from drivetrain.dct.network import simulate as integrate

    y0 = np.zeros(net.n)
    y0[1] = 0.05 / g.n_r
    out = integrate(net, y0, 1.0, np.linspace(0, 1.0, 20001), lambda *a: None, rtol=1e-9, max_step=1e-3)
    psi = g.n_s * out.y[0] + g.n_r * out.y[1]
    k = np.flatnonzero(np.diff(np.sign(psi)) != 0)
    tz = out.t[k] - psi[k] * (out.t[k + 1] - out.t[k]) / (psi[k + 1] - psi[k])
    period = 2 * np.mean(np.diff(tz))
    w = coupling_mode_rad_s(g, model.J_in, model.J_out)
    # amplitude 0.05 rad: the pendulum's period is longer by psi0^2 / 16 = 1.6e-4
    assert period == pytest.approx(2 * np.pi / w * (1 + 0.05 ** 2 / 16), rel=1e-3)


def test_network_run_up_follows_the_analytic_upshift_in_the_stiff_limit():
    """The analytic upshift of §7.2 (Eq. 7.7: a rigid gear, on the same block laws) is the network's
    stiff-coupling limit: test #1's driveline (Table 7.1, the defaults of UpshiftParameters) on gear 1
    alone, full throttle from 100 rad/s, against phase 1 of upshift() with eta = 1 (the network's PMG
    dissipates only in relative motion, none in a rigid run-up). The gap is the coupling's compliance:
    measured 3e-5 of the speed at the example's 400 N m pull-out torque and 7e-7 at 1e4 N m; it must
    shrink with the stiffness (eta = 0.97, the example's, would put the reference 1.6 % off)."""
    d = data_of("mgbox_test1.toml", **{"case": "pmg_driveline", "simulation.t_end": 14.0,
                                       "simulation.initial_motor_speed": 100.0})
    d["gears"] = d["gears"][:1]
    for k in ("shift", "controller", "variants"):
        d.pop(k)
    r = upshift.upshift(upshift.UpshiftParameters(eta=1.0, omega0=100.0))
    k = r["phase"] == 1
    assert r["t"][k][-1] > 14.0                      # still accelerating in gear 1 at the end of the run
    gap = {}
    for T_max in (400.0, 1e4):
        d["gears"][0]["T_max"] = T_max
        run = simulate(build(validate(MgboxStudy, d)), 14.0, 100.0)
        w_ref = np.interp(run.t, r["t"][k], r["omega_motor"][k])
        gap[T_max] = np.max(np.abs(run.y[W_IN] - w_ref)) / w_ref.max()
        assert run.y[W_IN][-1] > 2.0 * 100.0         # it did accelerate (the comparison is not trivial)
    assert gap[1e4] < 5e-6 and gap[400.0] < 1e-4
    assert gap[1e4] < 0.1 * gap[400.0]
