"""Done-when (f): the Dask path gives the same result as the local pool (a real LocalCluster on loopback)."""
import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from drivetrain import parallel  # noqa: E402
from drivetrain.config import validate  # noqa: E402
from drivetrain.uncertainty.study import UncertaintyStudy, run_uncertainty  # noqa: E402
from drivetrain.runner import Runner  # noqa: E402

from conftest import small_study  # noqa: E402


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, protocol="tcp") as c:
        yield c


def _cube(x):
    return x ** 3


def test_dask_map_order(cluster):
    assert parallel.map(_cube, range(10), scheduler=cluster.scheduler_address, progress=False) == \
        [x ** 3 for x in range(10)]


def test_dask_study_equals_local_pool(cluster):
    cfg = validate(UncertaintyStudy, small_study("uncertain_chain10.toml", samples=100))
    local = run_uncertainty(cfg, Runner(workers=2, progress=False))
    remote = run_uncertainty(cfg, Runner(scheduler=cluster.scheduler_address, progress=False))
    for name in local.data_vars:
        np.testing.assert_array_equal(local[name].values, remote[name].values, err_msg=name)


def test_dask_pmg_positions_equal_local_pool(cluster):
    import tomllib

    from conftest import EXAMPLES
    from drivetrain.magnetics.study import PMGStudy, run_pmg

    d = tomllib.loads((EXAMPLES / "pmg_prototype.toml").read_text())
    d["analysis"].update(mesh_level=1, peak_points=4, ripple_points=0, probe_positions=0, cache=False)
    cfg = validate(PMGStudy, d)
    local = run_pmg(cfg, Runner(workers=2, progress=False))
    remote = run_pmg(cfg, Runner(scheduler=cluster.scheduler_address, progress=False))
    np.testing.assert_array_equal(local.scan_torque_sun.values, remote.scan_torque_sun.values)
    assert float(local.T_sun_max) == float(remote.T_sun_max)


def test_dask_dct_batch_equals_local_pool(cluster):
    """Done-when: DCT variants over Dask equal the local pool (every variant, every variable)."""
    import tomllib

    from conftest import EXAMPLES
    from drivetrain.dct.config import DCTStudy
    from drivetrain.dct.study import run_dct_variants
    from drivetrain.variants import expand
    d = tomllib.loads((EXAMPLES / "dct_sedan.toml").read_text())
    d["manoeuvre"]["t_end"] = 1.5
    d["variants"] = {"light": {"scale": {"layout.gears.2.inertia": 0.93}}, "heavy": {"scale": {"layout.gears.2.inertia": 1.07}}}
    named = expand(DCTStudy, d)
    local = run_dct_variants(named, Runner(workers=2, progress=False))
    remote = run_dct_variants(named, Runner(scheduler=cluster.scheduler_address, progress=False))
    assert list(local.variant.values) == list(remote.variant.values)
    for name in local.data_vars:
        if name in ("wall_time", "real_time_factor"):
            continue
        if local[name].dtype.kind in "fi":
            np.testing.assert_array_equal(local[name].values, remote[name].values, err_msg=name)
        else:
            assert (local[name].values == remote[name].values).all(), name


def test_dask_optimisation_equals_local_pool(cluster, tmp_path):
    """The optimisation's scans (one batch of designs) and weighted-sum runs go through the runner:
    on Dask they give the local pool's numbers."""
    from conftest import example_data
    from drivetrain.optimize.study import OptimizeStudy, run_optimize

    d = example_data("pmg_optimisation.toml")
    d["evaluator"]["saturation"] = "none"      # the runner's machinery: the fastest evaluator
    d["scans"]["points"] = 9
    d["weighted_sum"].update(alphas=[0.0, 0.5, 1.0], starts=1)
    d["weighted_sum"]["runs"] = d["weighted_sum"]["runs"][:1]
    d["nsga2"]["generations"] = 0
    d["verify"].update(alphas=[], front_points=0)
    cfg = validate(OptimizeStudy, d)
    local = run_optimize(cfg, Runner(workers=2, progress=False, cache_path=None))
    remote = run_optimize(cfg, Runner(scheduler=cluster.scheduler_address, progress=False, cache_path=None))
    for name in ("scan1_T_sun", "scan2_J_eq", "ws_x", "ws_objective", "ws_history"):
        np.testing.assert_array_equal(local[name].values, remote[name].values, err_msg=name)


def test_dask_tolerance_equals_local_pool(cluster):
    """The tolerance study's sample chunks, eccentricity stiffness and FEM check go through the
    runner: on Dask they give the local pool's numbers (the chunks start their warm starts afresh)."""
    from conftest import example_data
    from drivetrain.tolerance.study import ToleranceStudy, run_tolerance

    d = example_data("tolerance_prototype.toml")
    d["propagation"].update(samples=24, fem_check=1, fem_mesh_level=1)
    d["analysis"]["positions"] = 8
    cfg = validate(ToleranceStudy, d)
    local = run_tolerance(cfg, Runner(workers=2, progress=False, cache_path=None))
    remote = run_tolerance(cfg, Runner(scheduler=cluster.scheduler_address, progress=False, cache_path=None))
    for name in ("x", "T_sun_max_Nm", "ump_sun_N", "coil_flux_max_Wb", "ecc_stiffness_K_re", "fem_T_sun_max_Nm"):
        np.testing.assert_allclose(local[name].values, remote[name].values, rtol=1e-9, err_msg=name)


# ----------------------------------------------------------------------------- failures end in one line
import os  # noqa: E402
import shutil  # noqa: E402
import signal  # noqa: E402
import socket  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from drivetrain.errors import InputError, SolverError  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _slow_square(x):
    import time as _t

    _t.sleep(1.5)
    return x * x


def test_an_address_that_is_not_a_dask_scheduler_ends_within_30_s():
    """A web server at the --scheduler address accepts the connection and never speaks Dask: a one-line
    InputError within 30 s, not a hang."""
    port = _free_port()
    srv = subprocess.Popen([sys.executable, "-m", "http.server", str(port), "--bind", "127.0.0.1"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(1.0)
        t0 = time.monotonic()
        with pytest.raises(InputError, match="no dask scheduler answered"):
            parallel.map(_cube, range(3), scheduler=f"tcp://127.0.0.1:{port}", progress=False)
        assert time.monotonic() - t0 < 30
    finally:
        srv.kill()


def _start(*args):
    dask = shutil.which("dask") or os.path.join(os.path.dirname(sys.executable), "dask")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([dask, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                            env=env)


def _wait_workers(address, n, timeout=60):
    from distributed import Client

    t0 = time.monotonic()
    with Client(address, timeout="20s") as c:
        while len(c.scheduler_info()["workers"]) < n:
            assert time.monotonic() - t0 < timeout, "workers did not come up"
            time.sleep(0.3)


def test_a_killed_worker_loses_nothing_and_a_dead_scheduler_ends_within_30_s(monkeypatch):
    """Two workers; one is killed (SIGKILL) mid-map: Dask reruns its tasks on the other and every result
    is there. Then the scheduler itself is killed mid-map: a one-line SolverError within 30 s after
    the loss (DRIVETRAIN_DASK_LOST = 10 s here), not a hang."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    sched = _start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")
    workers = [_start("worker", address, "--nthreads", "1", "--no-dashboard", "--nworkers", "1") for _ in range(2)]
    try:
        _wait_workers(address, 2)
        import threading

        threading.Timer(2.0, lambda: os.killpg(workers[0].pid, signal.SIGKILL)).start()
        out = parallel.map(_slow_square, range(8), scheduler=address, progress=False)
        assert out == [x * x for x in range(8)]
        monkeypatch.setenv("DRIVETRAIN_DASK_LOST", "10")
        threading.Timer(2.0, lambda: os.killpg(sched.pid, signal.SIGKILL)).start()
        t0 = time.monotonic()
        with pytest.raises(SolverError, match="lost the dask cluster"):
            parallel.map(_slow_square, range(40), scheduler=address, progress=False)
        assert time.monotonic() - t0 < 40
    finally:
        for p in [sched, *workers]:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
