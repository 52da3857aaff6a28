"""Unit strings of data files (drivetrain.units, pint): converted where the dimension is right,
refused in one line where it is not; through the FRF reader and the torque-map reader."""
import math

import numpy as np
import pytest
import xarray as xr

from drivetrain.errors import InputError
from drivetrain.io.frf import _to_si
from drivetrain.mechanics.blocks import TorqueMap
from drivetrain.units import si_factor


@pytest.mark.parametrize("unit, kind, factor", [("N m", "torque", 1.0), ("kNm", "torque", 1e3), ("mN m", "torque", 1e-3),
                                                 ("mV", "voltage", 1e-3), ("mm/s^2", "acceleration", 1e-3),
                                                 ("m/s2", "acceleration", 1.0), ("kN", "force", 1e3),
                                                 ("deg", "angle", math.pi / 180), ("", "count", 1.0)])
def test_factors_are_the_si_conversions(unit, kind, factor):
    """The factors are the definitions of the units (1 kN = 1000 N, 1 deg = pi/180 rad, ...)."""
    assert si_factor(unit, kind, "f", "x has") == pytest.approx(factor, rel=1e-12)


@pytest.mark.parametrize("unit, kind", [("V", "torque"), ("g", "acceleration"), ("parsec-ish", "force")])
def test_wrong_dimension_or_unknown_is_one_line(unit, kind):
    """'g' is the gram to pint, so an acceleration in g is refused rather than taken as 9.81 m/s^2."""
    with pytest.raises(InputError) as exc:
        si_factor(unit, kind, "frf.file", "a.uff: record 3 has")
    assert exc.value.field == "frf.file" and "\n" not in str(exc.value) and "a.uff: record 3" in str(exc.value)


def test_frf_record_units_scale_the_inertance():
    """An inertance declared in mm/s^2 over kN is 1e-6 of the same numbers in (m/s^2)/N."""
    rec = dict(ordinate_spec_data_type=12, orddenom_spec_data_type=13, ordinate_axis_units_lab="mm/s^2",
               orddenom_axis_units_lab="kN")
    assert _to_si(rec, "r1", "frf") == pytest.approx(1e-6)
    assert _to_si(dict(rec, ordinate_axis_units_lab="NONE", orddenom_axis_units_lab="N"), "r1", "frf") == 1.0


def test_torque_map_in_kN_m_and_degrees_equals_the_si_map(tmp_path):
    """The same map written in kN m over degrees and in N m over rad interpolates to the same torques."""
    ts, tr = np.linspace(0, 2 * np.pi, 12, endpoint=False), np.linspace(0, 2 * np.pi, 10, endpoint=False)
    T = 100 * np.sin(ts[:, None] + 2 * tr[None, :])

    def write(path, f_T, f_a, T_unit, a_unit):
        xr.Dataset({"torque_sun": (("theta_s", "theta_r"), T / f_T, {"units": T_unit}),
                    "torque_ring": (("theta_s", "theta_r"), -2.6 * T / f_T, {"units": T_unit})},
                   coords={"theta_s": ("theta_s", ts / f_a, {"units": a_unit}),
                           "theta_r": ("theta_r", tr / f_a, {"units": a_unit})}).to_netcdf(path, engine="h5netcdf")
        return TorqueMap.from_netcdf(path)

    si = write(tmp_path / "si.nc", 1.0, 1.0, "N m", "rad")
    eng = write(tmp_path / "eng.nc", 1e3, math.pi / 180, "kN m", "deg")
    q = (np.array([0.3, 2.0]), np.array([1.1, 5.0]))
    np.testing.assert_allclose(eng(*q), si(*q), rtol=1e-12)
    with pytest.raises(InputError, match="torque_sun has units 'V'"):
        write(tmp_path / "bad.nc", 1.0, 1.0, "V", "rad")


def test_declared_summary_units_are_units():
    """Every study's SUMMARY_UNITS (the report's unit column) is a unit pint reads, '1' or '' (text or
    a record whose keys name their units); a typo like 'N m/s^' would fail here."""
    import pint

    from drivetrain.studies import STUDIES

    ureg = pint.UnitRegistry()
    for name, study in STUDIES.items():
        units = study.summary_units()
        assert units, name
        for key, u in units.items():
            if u not in ("", "1"):
                ureg.Unit(u)           # raises on a unit pint does not know
