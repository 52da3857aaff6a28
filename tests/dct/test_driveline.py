"""DCT driveline (§3.3, §3.5): locked-gear ratios, the default manoeuvre end to end with its energy
balance and bearing loads, the clutch control's targets, the friction regularisation's convergence,
recorded inputs, bad configurations."""
import copy
import json
import math
import tomllib

import numpy as np
import pytest
from conftest import EXAMPLES, dct_layout

from drivetrain.config import validate
from drivetrain.dct import study as S
from drivetrain.dct.config import DCTStudy
from drivetrain.dct.driveline import D, E, build, initial_state
from drivetrain.dct.inputs import ManoeuvreInputs
from drivetrain.dct.model import build_params
from drivetrain.dct.network import simulate
from drivetrain.errors import InputError
from drivetrain.runner import Runner

BASE = tomllib.loads((EXAMPLES / "dct_sedan.toml").read_text())
RPM = 30 / math.pi


def cfg(**sections):
    d = copy.deepcopy(BASE)
    for sec, vals in sections.items():
        d.setdefault(sec, {}).update(vals)
    return validate(DCTStudy, d)


def constant_inputs(gear: str, t_end: float, engine=40.0, plan=None):
    plan = plan or dct_layout().plan()
    t = np.linspace(0.0, t_end, 11)
    fork, side = plan.of(gear)
    k1 = plan.clutch(gear) == 0
    vals = {"engine_torque": np.full_like(t, engine), "clutch1_torque": np.full_like(t, 600.0 if k1 else 0.0),
            "clutch2_torque": np.full_like(t, 0.0 if k1 else 600.0), "brake_pressure": np.zeros_like(t)}
    for i in range(1, plan.n_sleeves + 1):
        vals[f"actuator{i}"] = np.full_like(t, side * 9.52e-3 if i == fork else 0.0)
    return ManoeuvreInputs(t, vals, plan.n_sleeves)


@pytest.mark.parametrize("gear", ["2", "5", "R"])
def test_locked_clutch_and_gear_give_the_gear_ratio(gear):
    """Done-when: the clutch locked, one gear engaged: engine/wheel speed = the overall ratio
    (the turned angles over the last second, so the elastic deflections cancel to their drift)."""
    c = cfg()
    p = build_params(c)
    dct = build(p, constant_inputs(gear, 2.0))            # recorded inputs: the clutches open loop
    V0 = 8.0 if gear != "R" else -3.0
    y0 = initial_state(dct, gear, vehicle_speed=V0)
    ts = np.linspace(0.0, 2.0, 1001)
    run = simulate(dct.net, y0, 2.0, ts, dct.on_event)
    sel = run.t >= 1.0
    th_e, th_w = run.y[E, sel], run.y[p.layout.WHEEL, sel]
    ratio = (th_e[-1] - th_e[0]) / (th_w[-1] - th_w[0])
    expected = c.layout.overall_ratio(gear) * (-1 if gear == "R" else 1)
    assert ratio == pytest.approx(expected, rel=2e-4)
    # and the configured ratio is the kinematic one of the layout's pitch radii
    assert p.layout.ratios[p.layout.gears.index(gear)] == pytest.approx(expected, rel=1e-3)
    nq = dct.net.nq
    assert np.max(np.abs(run.y[nq + D, sel] - run.y[nq + E, sel])) < 1.0      # DMF: no slip, small twist


@pytest.fixture(scope="module")
def manoeuvre(tmp_path_factory):
    from drivetrain.studies import run_to_files
    out = tmp_path_factory.mktemp("dct")
    run = run_to_files(EXAMPLES / "dct_sedan.toml", out, runner=Runner(progress=False))
    from drivetrain import results
    return run, out, results.load(out / "dct.nc").isel(variant=0)


def test_default_manoeuvre_end_to_end(manoeuvre):
    """Done-when: the default manoeuvre runs with the gear sequence 1,2,3,4,3,2,1, a plausible vehicle
    speed and an energy balance closed within 0.01 %; the files of the CLI are written."""
    run, out, ds = manoeuvre
    s = json.loads((out / "summary.json").read_text())
    assert s["gear_sequence"] == ["1", "2", "3", "4", "3", "2", "1"]
    assert s["energy_balance_error_percent"] < 0.01
    assert 20.0 < s["max_vehicle_speed_kmh"] < 80.0            # 20 % pedal in 1st-4th
    assert s["simulated_time_s"] == pytest.approx(28.0, abs=1e-6)
    assert s["samples"] == ds.sizes["time"] and s["jit_compile_s"] >= 0
    assert s["engine_speed_max_rpm"] == pytest.approx(float(ds.speed.sel(body="engine").max()) * RPM)
    # braked to a stop with the engine idling, not stalled: the anti-stall opened the last clutch
    assert abs(float(ds.vehicle_speed[-1])) < 0.05
    assert float(ds.speed.sel(body="engine")[-1]) * RPM == pytest.approx(BASE["engine"]["idle_rpm"], abs=100.0)
    assert "anti_stall" in list(ds.event_name.values)
    # every synchronisation ends with equal speeds of idle gear and hub (the phase event is located)
    assert list(ds.event_name.values).count("synchronised") >= 6
    assert {"gear_vehicle_speed.png", "synchronisation.png", "bearing_forces.png", "shaft_speeds.png",
            "sync_backlash.png", "energy.png", "clutch_control.png"} <= {f.name for f in out.glob("*.png")}
    # bearing forces follow the drive: the secondary shaft that carries 1st gear is loaded in 1st,
    # the other in 2nd (Fig. 3.15)
    Fr = np.hypot(ds.bearing_force.sel(axis="y"), ds.bearing_force.sel(axis="z"))
    assert set(ds.bearing.values) == set("ABCDEFGH")
    first = ds.gear_engaged.values == "1"
    second = ds.gear_engaged.values == "2"
    ss = (Fr.sel(bearing="A") + Fr.sel(bearing="B")).values
    si = (Fr.sel(bearing="C") + Fr.sel(bearing="D")).values
    assert np.median(ss[first]) > 3 * np.median(si[first])
    assert np.median(si[second]) > 3 * np.median(ss[second])
    # layout data are variables indexed by gear, not strings
    assert ds.gear_shaft.sel(gear="1").item() == "SS" and int(ds.gear_sync.sel(gear="2")) == 3
    assert float(ds.overall_ratio.sel(gear="1")) == pytest.approx(3.78 * 74 / 20, rel=1e-3)


def test_clutch_control_meets_its_targets(manoeuvre):
    """The targets documented in drivetrain.dct.control: no flare during the launch (engine within
    150 rpm above launch_rpm while K1 slips), every inertia phase locks within inertia_phase_s + 0.25 s,
    and in an upshift the engine never runs more than 100 rpm above the off-going primary shaft."""
    _, _, ds = manoeuvre
    c = cfg()
    t = ds.time.values
    we = ds.speed.sel(body="engine").values * RPM
    names, times = ds.event_name.values, ds.event_time.values
    lock = [times[i] for i in range(len(names)) if names[i] == "lock_up"]
    launch_lock = lock[0]
    slipping = (t > c.control.launch_time_s) & (t < launch_lock)
    assert we[slipping].max() < c.control.launch_rpm + 150.0
    inertia = [times[i] for i in range(len(names)) if names[i] == "inertia_phase"]
    assert len(inertia) == 6
    for t0 in inertia:
        after = [x for x in lock if x > t0]
        assert after and after[0] - t0 < c.control.inertia_phase_s + 0.25
    for ts, off in ((4.0, "PS1"), (8.0, "PS2"), (12.0, "PS1")):
        m = (t >= ts) & (t <= ts + 1.0)
        flare = we[m] - ds.speed.sel(body=off).values[m] * RPM
        assert flare.max() < 100.0


def test_friction_regularisation_converges():
    """The clutch friction is tanh(slip / w_tol): the open-loop launch converges as w_tol shrinks (the
    lock-up time of K1 changes by less between 0.05 and 0.0125 rad/s than between 0.2 and 0.05)."""
    lock = {}
    for tol in (0.2, 0.05, 0.0125):
        c = cfg(solver={"clutch_w_tol": tol}, control={"mode": "open_loop"}, manoeuvre={"t_end": 3.2})
        out = S.run_variant(dict(cfg=c))
        slip = out["clutch_slip"][0]
        t = out["t"]
        lock[tol] = float(t[np.argmax((np.abs(slip) < 1.0) & (t > 0.6))])
    assert abs(lock[0.05] - lock[0.0125]) < abs(lock[0.2] - lock[0.05]) + 1e-3
    assert abs(lock[0.05] - lock[0.0125]) < 0.01


@pytest.mark.parametrize("section, values, field", [
    ("inertia", {"PS1": -0.001}, "inertia.PS1"),
    ("stiffness", {"mesh": 0.0}, "stiffness.mesh"),
    ("synchroniser", {"x_dog": 2e-3}, "synchroniser.x_dog"),
    ("solver", {"sample_ms": 0.01}, "solver.sample_ms"),
    ("tyre", {"E": [1.5, 0.0, 0.0]}, "tyre.E"),           # Pacejka's E <= 1: refused at load, not at the build
    ("tyre", {"D": [-1.0, 0.0]}, "tyre"),
    ("output", {"windows": [[2.0, 1.0]]}, "output.windows"),
])
def test_bad_parameters(section, values, field):
    with pytest.raises(InputError) as exc:
        cfg(**{section: values})
    assert exc.value.field == field


def test_ratio_table_must_match_the_layout():
    d = copy.deepcopy(BASE)
    d["layout"]["gears"]["3"]["ratio"] = 1.6
    with pytest.raises(InputError, match="does not match") as exc:
        validate(DCTStudy, d)
    assert exc.value.field == "layout.gears.3.ratio"
    d = copy.deepcopy(BASE)
    d["layout"]["gears"]["6"]["sync"] = 2        # 6 would share synchroniser 2's left side with 7
    with pytest.raises(InputError, match="already engages"):
        validate(DCTStudy, d)
    d = copy.deepcopy(BASE)
    del d["layout"]["gears"]["3"]
    with pytest.raises(InputError, match="forward gears named 1, 2, .. N") as exc:
        validate(DCTStudy, d)
    assert exc.value.field == "layout.gears"


@pytest.mark.parametrize("change, field, match", [
    (lambda L: L["gears"]["3"].update(input="PS2"), "layout.gears.3.input", "both on PS2"),
    (lambda L: L["gears"]["3"].update(shaft="SX"), "layout.gears.3.shaft", "not an output shaft"),
    (lambda L: L["gears"]["6"].update(shaft="SS", r_pinion_mm=43.4783, r_wheel_mm=36.5217),
     "layout.gears", "synchroniser 3 has gears on two output shafts"),
    (lambda L: L["shafts"]["SI"].update(bearings=["A", "X"]), "layout.bearings", "bearing A is named twice"),
    (lambda L: L["gears"]["7"].update(x_mm=250.0), "layout.gears.7", "outside the bearings"),
    (lambda L: L["gears"]["7"].update(sync=6), "layout.gears", "no gear on sleeve 5"),
    (lambda L: (L["gears"]["3"].update(sync=3, side=-1), L["gears"]["6"].update(sync=2, side=1)),
     "layout.gears.3.sync", "gears 2 and 3 are both on sleeve 3"),
    (lambda L: L["differential"].update(angle_deg=30.0), "layout.differential.angle_deg", "leave angle_deg out"),
    (lambda L: L["shafts"].pop("SI") and [g.update(shaft="SS") for g in L["gears"].values()],
     "layout.differential.angle_deg", "give the direction"),
    (lambda L: (L["shafts"].pop("SI"), L["differential"].update(angle_deg=0.0),
                [g.update(shaft="SS") for g in L["gears"].values()]), "layout.gears.2", "must equal the SS centre distance"),
])
def test_bad_layouts(change, field, match):
    """A layout the network could not build, or builds wrong, is refused at load naming its field."""
    d = copy.deepcopy(BASE)
    change(d["layout"])
    with pytest.raises(InputError, match=match) as exc:
        validate(DCTStudy, d)
    assert exc.value.field.startswith(field)


def test_inputs_from_a_csv_file_relative_to_the_config(tmp_path):
    """The manoeuvre can come from recorded time histories (CSV here; TDMS reads the same way); a
    relative path in the config is read from the config file's folder, not the working directory."""
    from drivetrain.dct.inputs import thesis_manoeuvre, write_inputs
    from drivetrain.studies import run_to_files
    inp = thesis_manoeuvre(dct_layout().plan(), stroke_mm=9.52, t_end=3.0).inputs
    (tmp_path / "data").mkdir()
    write_inputs(tmp_path / "data" / "run.csv", inp)
    text = (EXAMPLES / "dct_sedan.toml").read_text()
    assert "\nt_end = 28.0\n" in text
    (tmp_path / "cfg.toml").write_text(text.replace("\nt_end = 28.0\n", '\ninputs = "data/run.csv"\nt_end = 3.0\n'))
    run = run_to_files(tmp_path / "cfg.toml", tmp_path / "out", runner=Runner(progress=False))
    assert run.summary["gear_sequence"] == ["1"]
    assert run.summary["max_vehicle_speed_kmh"] > 3.6
    with pytest.raises(InputError, match="manoeuvre.inputs.file: not found"):
        S.run_dct(cfg(manoeuvre={"inputs": str(tmp_path / "none.csv")}), Runner(progress=False))
