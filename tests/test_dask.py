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
    """Done-when: a DCT batch over Dask equals the local pool (every variant, every variable)."""
    import tomllib

    from conftest import EXAMPLES
    from drivetrain.dct.study import DCTStudy, run_dct
    d = tomllib.loads((EXAMPLES / "dct_sedan.toml").read_text())
    d["manoeuvre"]["t_end"] = 1.5
    d["batch"] = {"parameter": "inertia.gear_2", "scale_percent": [-7.0, 7.0]}
    cfg = validate(DCTStudy, d)
    local = run_dct(cfg, Runner(workers=2, progress=False))
    remote = run_dct(cfg, Runner(scheduler=cluster.scheduler_address, progress=False))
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
