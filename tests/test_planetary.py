import math

import pytest

from drivetrain import planetary as pl
from drivetrain.config import validate
from drivetrain.errors import InputError


@pytest.mark.parametrize("zs, zr", [(30, 78), (20, 70), (17, 55)])
def test_table_4_1_satisfies_willis(zs, zr):
    tau = pl.basic_ratio(zs, zr)
    assert tau == -zr / zs and tau < -1                          # Eq. 4.2, 4.4
    assert pl.planet_teeth(zs, zr) * 2 + zs == zr                # Eq. 4.3
    for row in pl.mechanical_configurations(zs, zr):
        w = {row["input"]: row["ratio"], row["output"]: 1.0, row["fixed"]: 0.0}   # w_in/w_out = ratio
        assert pl.willis_ratio(w["sun"], w["ring"], w["carrier"]) == pytest.approx(tau, rel=1e-12)
        assert row["ratio"] == pytest.approx(pl.configuration_ratio(tau, row["input"], row["output"], row["fixed"]))


@pytest.mark.parametrize("ns, nr", [(5, 13), (7, 11), (4, 23), (2, 7)])
def test_table_4_2_satisfies_eq_4_6(ns, nr):
    q = ns + nr
    G = pl.magnetic_ratio(ns, nr, q)
    assert G == -nr / ns
    rows = pl.magnetic_configurations(ns, nr, q)
    assert len(rows) == 6 and len({(r["input"], r["output"]) for r in rows}) == 6
    for row in rows:
        w = {row["input"]: row["ratio"], row["output"]: 1.0, row["fixed"]: 0.0}
        # Eq. 4.6 written as the invariant of the modulated field: n_s w_s + n_r w_r = q w_c
        assert ns * w["sun"] + nr * w["ring"] == pytest.approx(q * w["carrier"], abs=1e-12)
        assert pl.willis_ratio(w["sun"], w["ring"], w["carrier"]) == pytest.approx(G)
        assert row["ratio"] == pytest.approx(row["willis"])
    by = {(r["input"], r["output"]): r["ratio"] for r in rows}
    assert by["sun", "carrier"] == pytest.approx(q / ns) and by["carrier", "ring"] == pytest.approx(nr / q)


def test_bad_poles_and_teeth():
    with pytest.raises(InputError, match="Eq. 4.5"):
        pl.magnetic_ratio(5, 13, 17)
    with pytest.warns(UserWarning, match="Eq. 4.5"):
        pl.check_poles(5, 13, 17, strict=False)
    with pytest.raises(InputError, match="even"):
        pl.planet_teeth(30, 77)
    with pytest.raises(InputError, match="positive integer"):
        pl.magnetic_ratio(0, 13, 13)


def test_harmonics_and_cogging():
    rows = pl.modulated_pole_pairs(5, 18)
    # the sun field modulated by 18 poles has a 13 pole-pair harmonic (m=1, k=-1) coupling the ring
    assert any(r["m"] == 1 and r["k"] == -1 and r["pole_pairs"] == 13 for r in rows)
    assert all(r["pole_pairs"] == abs(r["m"] * 5 + r["k"] * 18) for r in rows)
    assert pl.cogging_factor(5, 18) == 2 * 5 * 18 // math.lcm(10, 18) == 2   # even q: >= 2
    assert pl.cogging_factor(4, 23) == 1                                      # odd q can reach 1
    assert pl.cogging_factor(13, 18) == 2


@pytest.mark.parametrize("mode, kw", [
    ("full_electric", dict(vehicle_ring_speed=60.0, mg2_torque=150.0)),
    ("full_ice", dict(ice_speed=2500 * pl.RPM, ice_torque=100.0)),
    ("battery_recharge", dict(ice_speed=1200 * pl.RPM, ice_torque=40.0)),
    ("hybrid", dict(vehicle_ring_speed=200.0, ice_speed=2000 * pl.RPM, ice_torque=90.0, mg2_torque=80.0)),
    ("regeneration", dict(vehicle_ring_speed=200.0, mg2_torque=-120.0)),
    ("startup", dict(ice_speed=300 * pl.RPM, ice_torque=-20.0)),
])
def test_psd_modes_balance_power(mode, kw):
    psd = pl.PowerSplitDevice()
    assert psd.tau == pytest.approx(-2.6)
    op = psd.mode(mode, **kw)
    P = op["power"]
    assert P["carrier"] + P["ring"] + P["sun"] == pytest.approx(op["wheel_power"], abs=1e-9)  # Eq. 4.8
    assert pl.matches_table_4_4(op), pl.sign_pattern(op)
    w = op["speed"]
    if w["ring"] != w["carrier"]:
        assert pl.willis_ratio(w["sun"], w["ring"], w["carrier"]) == pytest.approx(-78 / 30)


def test_psd_limits():
    psd = pl.PowerSplitDevice()
    op = psd.mode("full_electric", vehicle_ring_speed=300.0, mg2_torque=100.0)   # MG1 spun to -7448 rpm
    assert any("MG1" in v for v in op["violations"])
    op = psd.mode("hybrid", vehicle_ring_speed=100.0, ice_speed=800 * pl.RPM, ice_torque=50.0, mg2_torque=10.0)
    assert any("ICE at 800 rpm" in v for v in op["violations"])
    ok = psd.mode("hybrid", vehicle_ring_speed=200.0, ice_speed=2000 * pl.RPM, ice_torque=90.0, mg2_torque=80.0)
    assert ok["violations"] == []


def test_gearbox_layouts():
    gears = [dict(n_s=5, n_r=13, q=18), dict(n_s=7, n_r=11, q=18)]      # Table 7.7
    rows = pl.gearbox_ratios("moving_carrier", gears)
    assert [r["ratio"] for r in rows] == pytest.approx([-13 / 5, -11 / 7]) and rows[0]["direction"] == "opposite"
    rows = pl.gearbox_ratios("moving_carrier", gears, input="sun", output="carrier", fixed="ring")
    assert [r["ratio"] for r in rows] == pytest.approx([18 / 5, 18 / 7]) and rows[0]["direction"] == "same"
    with pytest.raises(InputError, match="shares q"):
        pl.gearbox_ratios("moving_carrier", [dict(n_s=5, n_r=13, q=18), dict(n_s=7, n_r=13, q=20)])
    ring = pl.gearbox_ratios("moving_ring", [dict(n_s=5, n_r=13, q=18), dict(n_s=7, n_r=13, q=20)])
    assert [r["ratio"] for r in ring] == pytest.approx([-13 / 5, -13 / 7])
    two = pl.gearbox_ratios("two_stage", [dict(n_s=5, n_r=13, q=18), dict(n_s=7, n_r=11, q=18), dict(n_s=4, n_r=14, q=18)],
                            stage2=[dict(n_s=3, n_r=9, q=12), dict(n_s=5, n_r=7, q=12), dict(n_s=4, n_r=8, q=12)])
    assert len(two) == 9                                                  # n_MG^n_stage = 3^2
    assert two[0]["ratio"] == pytest.approx((-13 / 5) * (-9 / 3)) and two[0]["direction"] == "same"


def test_every_gear_config_takes_its_pole_counts_from_one_schema():
    """pmg, optimize, mgbox and rig name a gear's poles through planetary.PoleCounts, and pmg and
    optimize its gaps, pole arc and magnets through magnetics.geometry.MagneticGearConfig: the same bounds
    everywhere, and q != n_s + n_r (Eq. 4.5) refused at load by the studies that need the coupling
    (optimisation, gearbox, rig) while a field solve only warns."""
    import warnings

    from drivetrain.magnetics.study import DesignConfig
    from drivetrain.mgbox.study import GearConfig as MgboxGear
    from drivetrain.optimize.config import FixedConfig
    from drivetrain.planetary import PoleCounts
    from drivetrain.testrig.config import GearConfig as RigGear

    ref = {k: PoleCounts.model_fields[k].metadata for k in ("n_s", "n_r", "q")}
    for cls in (DesignConfig, FixedConfig, MgboxGear, RigGear):
        assert issubclass(cls, PoleCounts)
        assert {k: cls.model_fields[k].metadata for k in ref} == ref, cls
    from drivetrain.magnetics.geometry import MagneticGearConfig

    shared = [k for k in MagneticGearConfig.model_fields if k not in ref]     # gaps, pole arc, magnets
    assert {"gap_inner_mm", "gap_outer_mm", "pole_arc_ratio", "Br", "mu_r_pm"} <= set(shared)
    for cls in (DesignConfig, FixedConfig):
        assert issubclass(cls, MagneticGearConfig)
        for k in shared:
            assert cls.model_fields[k].metadata == MagneticGearConfig.model_fields[k].metadata, (cls, k)
    bad = dict(n_s=5, n_r=13, q=17)
    for cls, extra in ((FixedConfig, {}), (MgboxGear, {"T_max": 10.0}), (RigGear, {})):
        with pytest.raises(InputError, match="Eq. 4.5"):
            validate(cls, {**bad, **extra})
    dims = dict(th_yoke_s_mm=5, th_pm_s_mm=5, th_poles_mm=5, th_pm_r_mm=5, th_yoke_r_mm=5, R_ext_mm=60, L_mm=10)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        validate(DesignConfig, {**bad, **dims})
    assert any("Eq. 4.5" in str(x.message) for x in w)
