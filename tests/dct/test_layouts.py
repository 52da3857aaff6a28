"""Layouts as data (§3.2): the 6-speed wet DCT with one output shaft (examples/dct_wet6.toml) runs the
§3.5 manoeuvre and the NVH chain on the same network as the 7-speed sedan; its one-gear sleeves, the
wet clutch's drag and the bearing positions it implies, each against a closed form."""
import math

import numpy as np
import pytest
from conftest import EXAMPLES

from drivetrain.config import load_config
from drivetrain.dct.config import DCTStudy
from drivetrain.dct.driveline import D, E, P2, build, initial_state
from drivetrain.dct.inputs import ManoeuvreInputs
from drivetrain.dct.model import build_params
from drivetrain.dct.network import simulate
from drivetrain.dct.study import run_dct
from drivetrain.errors import InputError
from drivetrain.runner import Runner

WET6 = EXAMPLES / "dct_wet6.toml"
RPM = 30 / math.pi


def held_inputs(plan, gear: str, t_end: float, *, engine=0.0, clutch=0.0, brake_bar=0.0, moved=None):
    """Constant inputs: ``gear``'s sleeve at its end stop, the engine torque ``engine`` and both clutch
    capacities ``clutch`` (N m), the brake at ``brake_bar``; ``moved`` = (sleeve, position m) moves one
    more actuator."""
    t = np.linspace(0.0, t_end, 11)
    fork, side = plan.of(gear)
    vals = {"engine_torque": np.full_like(t, engine), "clutch1_torque": np.full_like(t, clutch),
            "clutch2_torque": np.full_like(t, clutch), "brake_pressure": np.full_like(t, brake_bar * 1e5)}
    for i in range(1, plan.n_sleeves + 1):
        vals[f"actuator{i}"] = np.full_like(t, side * 9.52e-3 if i == fork else 0.0)
    if moved:
        vals[f"actuator{moved[0]}"] = np.full_like(t, moved[1])
    return ManoeuvreInputs(t, vals, plan.n_sleeves)


@pytest.fixture(scope="module")
def wet6():
    cfg = load_config(WET6, DCTStudy)
    return cfg, run_dct(cfg, Runner(progress=False)).isel(variant=0)


def test_wet6_runs_the_manoeuvre_with_its_ratios_and_energy_balance(wet6):
    """The §3.5 manoeuvre on the one-output-shaft layout: the commanded gear sequence is the one that
    carries the drive, the energy account closes within 1e-4 %, and wherever a gear carries the drive
    with its clutch locked, engine / wheel speed is that gear's overall ratio from the pitch radii
    (r_w / r_p) (r_crown / r_fd) of the config."""
    cfg, ds = wet6
    assert [g for g in ds.gear_sequence.values if g] == ["1", "2", "3", "4", "3", "2", "1"]
    assert float(ds.energy_balance_error_percent) < 1e-4
    assert list(ds.body.values)[-3:] == ["OUT", "differential", "wheels"] and ds.sizes["sync"] == 4
    we, ww = ds.speed.sel(body="engine").values, ds.speed.sel(body="wheels").values
    slip = np.abs(ds.clutch_slip.values).min(axis=0)
    L = cfg.layout
    for g in ("1", "2", "3", "4"):
        on = (ds.gear_engaged.values == g) & (slip < 0.05) & (ww > 2.0)
        assert on.sum() > 100, g
        expected = (L.gears[g].r_wheel_mm / L.gears[g].r_pinion_mm) * (L.differential.crown_mm /
                                                                     L.shafts["OUT"].final_drive_pinion_mm)
        assert np.median(we[on] / ww[on]) == pytest.approx(expected, rel=2e-3)
    # the wet clutches' drag is in the clutch account: it dissipates c (slip_1^2 + slip_2^2) beside the
    # friction torque's T slip (trapezoid of the 2 ms samples against the integrated account)
    t = ds.time.values
    c = cfg.losses.clutch_drag
    s1, s2 = ds.clutch_slip.values
    T1, T2 = ds.clutch_torque.values
    power = T1 * s1 + T2 * s2 + c * (s1 ** 2 + s2 ** 2)
    expected = float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))
    assert float(ds.energy.sel(energy_term="clutch_loss")[-1]) == pytest.approx(expected, rel=5e-3)


@pytest.mark.parametrize("gear", ["5", "6"])
def test_one_gear_sleeves_engage_their_gear(gear):
    """5th and 6th have a sleeve each (6th on side -1): the clutch locked, the gear engaged, engine /
    wheel speed over the last second is the overall ratio."""
    cfg = load_config(WET6, DCTStudy)
    p = build_params(cfg)
    plan = p.layout.plan()
    dct = build(p, held_inputs(plan, gear, 2.0, engine=40.0, clutch=600.0))
    y0 = initial_state(dct, gear, vehicle_speed=25.0)
    run = simulate(dct.net, y0, 2.0, np.linspace(0.0, 2.0, 501), dct.on_event)
    sel = run.t >= 1.0
    th_e, th_w = run.y[E, sel], run.y[p.layout.WHEEL, sel]
    assert (th_e[-1] - th_e[0]) / (th_w[-1] - th_w[0]) == pytest.approx(cfg.layout.overall_ratio(gear), rel=2e-4)


def test_a_sleeve_is_never_moved_to_its_empty_side():
    """Sleeve 2 carries 5th only (side +1): inputs that push it the other way are refused, naming the
    actuator channel."""
    cfg = load_config(WET6, DCTStudy)
    p = build_params(cfg)
    with pytest.raises(InputError, match="no gear") as exc:
        build(p, held_inputs(p.layout.plan(), "1", 1.0, moved=(2, -9.52e-3)))
    assert exc.value.field == "inputs.actuator2_mm"
    two = ManoeuvreInputs(np.linspace(0, 1, 3), {k: np.zeros(3) for k in (
        "engine_torque", "clutch1_torque", "clutch2_torque", "brake_pressure", "actuator1", "actuator2")}, 2)
    with pytest.raises(InputError, match="has 2 actuator channels; the layout has 4"):
        build(p, two)


def test_open_wet_clutch_drags_the_idle_primary_shaft_to_its_closed_form_speed():
    """Both clutches open, 1st gear engaged, the car braked, the engine idling: the drum drags the open
    K2 disc and PS2 (with the idle gears 2, 4, 6 it drives) through the oil film, c (w_D - w), against
    the bearing loss T_b of PS2 and each idle gear's drag T_g + c_g w_g reflected by k = r_p / r_w. In
    steady state c (w_D - w) = T_b + sum k (T_g + c_g k w), so w = (c w_D - T_b - T_g sum k) /
    (c + c_g sum k^2). Without drag (a dry clutch) PS2 stays at rest."""
    cfg = load_config(WET6, DCTStudy)
    p = build_params(cfg)
    lay = p.layout
    dct = build(p, held_inputs(lay.plan(), "1", 10.0, brake_bar=20.0))
    y0 = initial_state(dct, "1")
    run = simulate(dct.net, y0, 10.0, np.linspace(0.0, 10.0, 201), dct.on_event)
    nq = dct.net.nq
    w_d, w_2 = run.y[nq + D, -1], run.y[nq + P2, -1]
    k = np.array([lay.r_pinion[i] / lay.r_wheel[i] for i, g in enumerate(lay.gears) if lay.primary[i] == P2])
    c, L = cfg.losses.clutch_drag, cfg.losses
    expected = (c * w_d - L.bearing_torque - L.gear_drag_torque * k.sum()) / (c + L.gear_drag * np.sum(k ** 2))
    assert expected > 10.0                          # the drag overcomes the losses: a real test
    assert w_2 == pytest.approx(expected, rel=5e-3)
    assert abs(run.y[nq + E, -1] * RPM - cfg.engine.idle_rpm) < 100.0


def test_the_nvh_chain_follows_the_bearings_the_layout_names(tmp_path):
    """The gearshift-noise chain on the 6-speed layout: its six bearings (not the sedan's A-H) are the
    18 force inputs, and the synthetic housing puts them where the layout does: the differential
    centre at (r_fd + r_crown) from the output shaft in the direction differential.angle_deg (closed
    form), so the housing's inertances equal a Housing built on those hand-placed nodes."""
    from drivetrain.config import read_toml, validate
    from drivetrain.nvh.housing import Housing
    from drivetrain.nvh.study import NVHStudy, run_nvh

    d = read_toml(EXAMPLES / "nvh_wet6.toml")
    d["forces"].update(dct=str(WET6), windows=[[3.95, 4.70]], t_end=5.0)
    cfg = validate(NVHStudy, d, base_dir=EXAMPLES)
    ds = run_nvh(cfg, Runner(progress=False))
    names = ["DIF1", "DIF2", "IN1", "IN2", "OUT1", "OUT2"]
    assert list(ds.bearing.values) == names and ds.sizes["input"] == 18
    acc = ds.acceleration.isel(variant=0).values
    assert np.all(np.isfinite(acc)) and np.abs(acc).max() > 1.0
    assert "engagement" in list(ds.event_kind.values[0]) or "on_coming_start" in list(ds.event_kind.values[0])
    L = load_config(WET6, DCTStudy).layout
    c_out = 0.085 * np.array([math.cos(math.radians(90.0)), math.sin(math.radians(90.0))])
    c_d = c_out + 0.094 * np.array([math.cos(math.radians(-60.0)), math.sin(math.radians(-60.0))])
    nodes = {"DIF1": (0.0, *c_d), "DIF2": (0.170, *c_d), "IN1": (0.0, 0.0, 0.0), "IN2": (0.250, 0.0, 0.0),
             "OUT1": (0.0, *c_out), "OUT2": (0.240, *c_out)}
    assert L.differential.crown_mm + L.shafts["OUT"].final_drive_pinion_mm == pytest.approx(94.0)
    H = cfg.frf.housing
    frf = Housing(seed=H.seed, n_modes=H.n_modes, n_below_1k=H.n_below_1k, nodes=nodes).frf(2000.0, cfg.frf.df_Hz)
    f = ds.frequency.values
    k = int(np.searchsorted(f, 1000.0))
    for b in names:
        for j, axis in enumerate("xyz"):
            np.testing.assert_allclose(ds.auto_inertance.sel(bearing=b, direction=axis).values[k],
                                       frf.A[j, frf.bearings.index(b), j, k], rtol=1e-9)
