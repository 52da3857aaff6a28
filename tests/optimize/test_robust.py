"""The robust front of the optimisation: the torque density at a tolerance quantile."""
from pathlib import Path

import numpy as np
import pytest

from drivetrain.config import read_toml, validate
from drivetrain.errors import InputError
from drivetrain.optimize.objectives import Evaluator
from drivetrain.optimize.stages import robust_evaluator
from drivetrain.optimize.study import OptimizeStudy, run_optimize, summary_optimize
from drivetrain.runner import Runner

EXAMPLE = Path(__file__).parents[2] / "examples" / "pmg_optimisation_robust.toml"
X = np.array([[8.0, 8.0, 8.0, 6.0, 6.0], [6.5, 13.5, 11.5, 2.5, 11.5]])


def _cfg(**robust):
    data = read_toml(EXAMPLE)
    data["fixed"]["R_ext_mm"] = 62.5
    data["nsga2"] = dict(population=8, generations=2, seed=1)
    data["verify"] = dict(fem_level=1, alphas=[], front_points=0)
    if robust:
        data["robust"] = dict(data["robust"], **robust)
    return validate(OptimizeStudy, data)


def test_common_remanence_quantile_is_the_br_squared_law():
    """Only a common Br (+-5 %), linear evaluator: T_sun ~ Br^2 exactly, so the robust T_rho is the
    nominal one times the q-th percentile of (1 + dBr/Br)^2 over the samples, for any design."""
    cfg = _cfg(parameters=[dict(name="Br", target="Br", distribution="uniform", half_width_percent=5.0)],
               quantile_percent=10.0, samples=40)
    ev = Evaluator(cfg.fixed.design_kwargs(), runner=Runner(workers=1, progress=False, cache_path=None))
    rev = robust_evaluator(cfg, ev)
    q, _ = rev(X)
    expected = np.percentile((1 + rev.dev[:, 0] / 1.28) ** 2, 10.0)
    assert np.allclose(q["T_rho"] / q["T_rho_nominal"], expected, rtol=1e-9)
    assert 0.9 < expected < 0.97


def test_robust_front_beside_the_nominal_one(tmp_path):
    """A short NSGA-II: the robust front's torque densities lie below their nominal values (the P5 of
    tolerances centred on the nominal gear, which all lower or raise the torque by a few per cent),
    and the nominal front re-evaluated at the P5 is reported beside it."""
    cfg = _cfg()
    ds = run_optimize(cfg, Runner(workers=1, progress=False, cache_path=str(tmp_path / "c.sqlite")))
    assert ds.sizes["robust_front"] >= 1
    r = ds.robust_front_T_rho.values / ds.robust_front_T_rho_nominal.values
    assert np.all((r > 0.85) & (r < 1.0))
    assert np.all(ds.front_T_rho_robust.values < ds.front_T_rho.values)
    s = summary_optimize(ds)
    assert s["robust_T_rho_best"] == pytest.approx(float(ds.robust_front_T_rho.max()))
    assert s["robust_quantile_percent"] == 5.0


@pytest.mark.parametrize("robust, match", [
    (dict(parameters=[dict(name="e", target="eccentricity_sun_mm", distribution="uniform", half_width=0.01)]), "eccentricity"),
    (dict(parameters=[dict(name="a", target="angle_sun_magnets_deg", distribution="uniform", half_width_percent=1.0)]),
     "not a percentage"),
])
def test_robust_table_refusals(robust, match):
    with pytest.raises(InputError, match=match):
        _cfg(**robust)


def test_robust_needs_nsga2():
    data = read_toml(EXAMPLE)
    data["nsga2"]["generations"] = 0
    with pytest.raises(InputError, match="NSGA-II"):
        validate(OptimizeStudy, data)
