"""DCT driveline (§3.3, §3.5): locked-gear ratios, the default manoeuvre end to end with its energy
balance, the friction regularisation's convergence, bad configurations."""
import json
import tomllib

import numpy as np
import pytest

from conftest import EXAMPLES
from drivetrain.config import validate
from drivetrain.dct import study as S
from drivetrain.dct.driveline import D, GEARS, NB, WHEEL, DCTModel, simulate
from drivetrain.dct.inputs import ManoeuvreInputs
from drivetrain.errors import InputError
from drivetrain.runner import Runner

BASE = tomllib.loads((EXAMPLES / "dct_sedan.toml").read_text())


def cfg(**sections):
    import copy
    d = copy.deepcopy(BASE)
    for sec, vals in sections.items():
        d.setdefault(sec, {}).update(vals)
    return validate(S.DCTStudy, d)


def constant_inputs(gear: str, t_end: float, engine=40.0, plan=None):
    from drivetrain.dct.inputs import ShiftPlan
    t = np.linspace(0.0, t_end, 11)
    fork, side = (plan or ShiftPlan()).of(gear)
    odd = gear in "1357R"
    vals = {"engine_torque": np.full_like(t, engine), "clutch1_torque": np.full_like(t, 600.0 if odd else 0.0),
            "clutch2_torque": np.full_like(t, 0.0 if odd else 600.0), "brake_pressure": np.zeros_like(t)}
    for i in (1, 2, 3, 4):
        vals[f"actuator{i}"] = np.full_like(t, side * 9.52e-3 if i == fork else 0.0)
    return ManoeuvreInputs(t, vals)


@pytest.mark.parametrize("gear", ["2", "5", "R"])
def test_locked_clutch_and_gear_give_the_gear_ratio(gear):
    """Done-when: all clutches locked, one gear engaged: engine/wheel speed = the overall ratio
    (the turned angles over the last second, so the elastic deflections cancel to their drift)."""
    c = cfg()
    p = S.build_params(c)
    model = DCTModel(p, constant_inputs(gear, 2.0))
    V0 = 8.0 if gear != "R" else -3.0
    y0 = S.initial_state(model, gear, vehicle_speed=V0)
    res = simulate(model, y0, 2.0)
    sel = res.t >= 1.0
    th_e, th_w = res.y[0, sel], res.y[WHEEL, sel]
    ratio = (th_e[-1] - th_e[0]) / (th_w[-1] - th_w[0])
    expected = c.layout.overall_ratio(gear) * (-1 if gear == "R" else 1)
    assert ratio == pytest.approx(expected, rel=2e-4)
    # and the configured ratio is the kinematic one of the layout's pitch radii
    assert p.layout.ratios[GEARS.index(gear)] == pytest.approx(expected, rel=1e-3)
    assert np.max(np.abs(res.y[NB + D, sel] - res.y[NB + 0, sel])) < 1.0      # DMF: no slip, small twist


@pytest.fixture(scope="module")
def manoeuvre(tmp_path_factory):
    from drivetrain.studies import run_to_files
    out = tmp_path_factory.mktemp("dct")
    run = run_to_files(EXAMPLES / "dct_sedan.toml", out, runner=Runner(progress=False))
    return run, out


def test_default_manoeuvre_end_to_end(manoeuvre):
    """Done-when: the default manoeuvre runs with the gear sequence 1,2,3,4,3,2,1, a plausible vehicle
    speed, and an energy balance closed within 1 %; the files of the CLI are written."""
    run, out = manoeuvre
    s = json.loads((out / "summary.json").read_text())
    assert s["gear_sequence"] == ["1", "2", "3", "4", "3", "2", "1"]
    assert s["energy_balance_error_percent"] < 1.0
    assert 20.0 < s["max_vehicle_speed_kmh"] < 80.0            # 20 % pedal in 1st-4th
    assert s["simulated_time_s"] == pytest.approx(28.0, abs=1e-6)
    for k in ("wall_time_s", "real_time_factor"):
        assert s[k] > 0
    from drivetrain import results
    ds = results.load(out / "dct.nc")
    assert float(ds.vehicle_speed[-1]) > 0.5                    # still rolling at the end
    # every synchronisation ends with equal speeds of idle gear and hub (the phase event is located)
    assert list(ds.event_name.values).count("synchronised") >= 5
    assert {"gear_vehicle_speed.png", "synchronisation.png", "bearing_forces.png", "shaft_speeds.png",
            "sync_backlash.png"} <= {f.name for f in out.glob("*.png")}
    # bearing forces exist for the eight bearings and follow the drive: the secondary shaft that
    # carries 1st gear is loaded in 1st, the other in 2nd (Fig. 3.15)
    Fr = np.hypot(ds.bearing_force.sel(axis="y"), ds.bearing_force.sel(axis="z"))
    assert set(ds.bearing.values) == set("ABCDEFGH")
    first = ds.gear_engaged.values == "1"
    second = ds.gear_engaged.values == "2"
    ss = (Fr.sel(bearing="A") + Fr.sel(bearing="B")).values
    si = (Fr.sel(bearing="C") + Fr.sel(bearing="D")).values
    assert np.median(ss[first]) > 3 * np.median(si[first])
    assert np.median(si[second]) > 3 * np.median(ss[second])


def test_friction_regularisation_converges():
    """The clutch friction is tanh(slip / w_tol): the launch converges as w_tol shrinks (the lock-up
    time of K1 changes by less between 0.05 and 0.0125 rad/s than between 0.2 and 0.05)."""
    from drivetrain.dct.inputs import thesis_manoeuvre
    lock = {}
    for tol in (0.2, 0.05, 0.0125):
        c = cfg(solver={"clutch_w_tol": tol})
        p = S.build_params(c)
        inp, _ = thesis_manoeuvre(stroke_mm=9.52, t_end=3.2)
        model = DCTModel(p, inp)
        res = simulate(model, S.initial_state(model), 3.2)
        slip = res.y[NB + D] - res.y[NB + 2]
        lock[tol] = float(res.t[np.argmax(np.abs(slip) < 1.0)])
    assert abs(lock[0.05] - lock[0.0125]) < abs(lock[0.2] - lock[0.05]) + 1e-3
    assert abs(lock[0.05] - lock[0.0125]) < 0.01


@pytest.mark.parametrize("section, values, field", [
    ("inertia", {"PS1": -0.001}, "inertia.PS1"),
    ("stiffness", {"mesh": 0.0}, "stiffness.mesh"),
])
def test_bad_parameters(section, values, field):
    with pytest.raises(InputError) as exc:
        cfg(**{section: values})
    assert exc.value.field == field


def test_ratio_table_must_match_the_layout():
    import copy
    d = copy.deepcopy(BASE)
    d["layout"]["gears"]["3"]["ratio"] = 1.6
    with pytest.raises(InputError, match="does not match") as exc:
        validate(S.DCTStudy, d)
    assert exc.value.field == "layout.gears.3.ratio"
    d = copy.deepcopy(BASE)
    d["layout"]["gears"]["6"]["sync"] = 2        # 6 would share synchroniser 2's left side with 7
    with pytest.raises(InputError, match="already engages"):
        validate(S.DCTStudy, d)
    d = copy.deepcopy(BASE)
    del d["layout"]["gears"]["R"]
    with pytest.raises(InputError, match="missing R"):
        validate(S.DCTStudy, d)


def test_inputs_from_a_csv_file(tmp_path):
    """The manoeuvre can come from recorded time histories (CSV here; TDMS reads the same way)."""
    from drivetrain.dct.inputs import thesis_manoeuvre, write_inputs
    inp, _ = thesis_manoeuvre(stroke_mm=9.52, t_end=3.0)
    path = write_inputs(tmp_path / "run.csv", inp)
    ds = S.run_dct(cfg(manoeuvre={"inputs": str(path), "t_end": 3.0}), Runner(progress=False))
    assert ds.attrs["gear_sequence"] == "1"
    assert float(ds.vehicle_speed[-1]) > 1.0
    with pytest.raises(InputError, match="file not found"):
        S.run_dct(cfg(manoeuvre={"inputs": str(tmp_path / "none.csv")}), Runner(progress=False))
