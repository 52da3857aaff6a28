"""Manoeuvre inputs: CSV/TDMS round trips, the thesis manoeuvre's commanded gears, bad files."""
import numpy as np
import pytest

from conftest import dct_layout

from drivetrain.dct.inputs import ManoeuvreInputs, ShiftPlan, channels, read_inputs, thesis_manoeuvre, write_inputs
from drivetrain.errors import InputError

SEDAN = dct_layout().plan()


@pytest.fixture(scope="module")
def manoeuvre():
    m = thesis_manoeuvre(SEDAN)
    return m.inputs, m.sequence


@pytest.mark.parametrize("suffix", [".csv", ".tdms"])
def test_round_trip(tmp_path, manoeuvre, suffix):
    inp, _ = manoeuvre
    path = write_inputs(tmp_path / f"run{suffix}", inp)
    back = read_inputs(path)
    np.testing.assert_allclose(back.t, inp.t, rtol=1e-8)
    for k, v in inp.values.items():
        np.testing.assert_allclose(back.values[k], v, rtol=1e-8, atol=1e-12)


def test_tdms_time_from_waveform_properties(tmp_path, manoeuvre):
    from nptdms import ChannelObject, TdmsWriter

    inp, _ = manoeuvre
    dt = float(inp.t[1] - inp.t[0])
    with TdmsWriter(str(tmp_path / "wf.tdms")) as w:
        w.write_segment([ChannelObject("rig", name, inp.values[internal] / f,
                                       properties={"wf_increment": dt, "wf_start_offset": 0.0})
                         for name, (internal, f, _) in channels(4).items()])
    back = read_inputs(tmp_path / "wf.tdms")
    np.testing.assert_allclose(back.t, inp.t, atol=1e-9)


def commanded_gears(inp: ManoeuvreInputs, plan: ShiftPlan, stroke: float):
    """Independent reading of the inputs: the gear whose fork is fully out and whose clutch carries
    the larger capacity, sample by sample, with repeats removed."""
    seq = []
    for i in range(inp.t.size):
        k1, k2 = inp.values["clutch1_torque"][i], inp.values["clutch2_torque"][i]
        if max(k1, k2) <= 0:
            continue
        on = 0 if k1 >= k2 else 1
        for g, fork, side, clutch in plan.gears:
            if clutch == on and g != "R" and side * inp.values[f"actuator{fork}"][i] >= 0.999 * stroke:
                if not seq or seq[-1] != g:
                    seq.append(g)
    return seq


def test_thesis_manoeuvre_commands_the_gear_sequence(manoeuvre):
    inp, seq = manoeuvre
    assert seq == ["1", "2", "3", "4", "3", "2", "1"]
    assert commanded_gears(inp, SEDAN, 9.5e-3) == seq
    # pre-selection: two forks out at once around every cross-shift, never three
    out = np.stack([np.abs(inp.values[f"actuator{i}"]) > 1e-6 for i in (1, 2, 3, 4)]).sum(0)
    assert out.max() == 2 and out.min() >= 1
    # K1 and K2 never both at full capacity (the ETCU forbids a double lock, §3.2)
    full = max(inp.values["clutch1_torque"].max(), inp.values["clutch2_torque"].max())
    assert np.all(np.minimum(inp.values["clutch1_torque"], inp.values["clutch2_torque"]) < 0.51 * full)
    assert inp.values["brake_pressure"].max() == pytest.approx(12e5)
    # the engine idles until the launch, then carries the pedal torque
    t, Te = inp.t, inp.values["engine_torque"]
    assert np.all(Te[t < 0.5] == 0.0) and Te[(t > 0.8) & (t < 16.0)].min() == pytest.approx(50.0)


def test_thesis_manoeuvre_lists_the_shifts_for_the_clutch_control():
    m = thesis_manoeuvre(SEDAN, t_end=20.0)
    assert [(g0, g1) for _, g0, g1 in m.shifts] == [("1", "2"), ("2", "3"), ("3", "4"), ("4", "3")]
    assert [t for t, _, _ in m.shifts] == [4.0, 8.0, 12.0, 18.5]
    assert m.T_drive == pytest.approx(0.2 * 250.0)


def test_bad_inputs(tmp_path, manoeuvre):
    inp, _ = manoeuvre
    import pandas as pd

    df = pd.read_csv(write_inputs(tmp_path / "ok.csv", inp))
    df.drop(columns=["actuator3_mm"]).to_csv(tmp_path / "missing.csv", index=False)
    with pytest.raises(InputError, match="actuator3_mm") as exc:
        read_inputs(tmp_path / "missing.csv")
    assert exc.value.field == "inputs.actuator3_mm"
    t = df["time_s"].to_numpy().copy()
    t[10] = t[8]
    df.assign(time_s=t).to_csv(tmp_path / "time.csv", index=False)
    with pytest.raises(InputError, match="must increase strictly: row 12"):   # data row 10 is file row 12
        read_inputs(tmp_path / "time.csv")
    df.assign(brake_pressure_bar=-1.0).to_csv(tmp_path / "neg.csv", index=False)
    with pytest.raises(InputError, match="brake_pressure_bar"):
        read_inputs(tmp_path / "neg.csv")
    (tmp_path / "run.txt").write_text("time_s\n0\n")
    with pytest.raises(InputError, match=".csv or .tdms"):
        read_inputs(tmp_path / "run.txt")
    with pytest.raises(InputError, match="manoeuvre.pedal"):
        thesis_manoeuvre(SEDAN, pedal=1.5)
    # (a layout whose consecutive gears share a clutch or a sleeve, which could not run the
    # cross-shifts, is refused at load: tests/dct/test_driveline.py::test_bad_layouts)
    # a file's actuator channels must be those of the layout's sleeves
    with pytest.raises(InputError, match="actuator5") as exc:
        ManoeuvreInputs(inp.t, {**inp.values, "actuator5": inp.values["actuator1"]}, 4)
    assert exc.value.field == "inputs.actuator5"
