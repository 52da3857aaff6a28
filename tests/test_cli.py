"""Done-when (e): the CLI run and `drivetrain demo` produce their files; bad input is one line, exit 2."""
import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from drivetrain import results
from drivetrain.cli import main
from drivetrain.config import dumps_toml

from conftest import EXAMPLES, small_study


def _write_toml(path, data):
    path.write_text(dumps_toml(data))
    assert tomllib.loads(path.read_text()) == data
    return path


def test_cli_uncertainty_writes_files(tmp_path):
    cfg = _write_toml(tmp_path / "u.toml", small_study(samples=200))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["uncertainty", str(cfg), "--out", str(out)])
    assert exc.value.code in (0, None)
    summary = json.loads((out / "summary.json").read_text())
    for key in ("natural_frequency_rad_s", "damping_ratio", "pole_variance_real", "pole_variance_imag",
                "samples", "seed"):
        assert key in summary
    ds = results.load(out / "uncertainty.nc")
    np.testing.assert_allclose(summary["natural_frequency_rad_s"], ds["natural_frequency"].values)
    np.testing.assert_allclose(summary["pole_variance_imag"]["1.0"], ds["pole_variance_imag"].sel(level=1.0).values)
    assert summary["samples"] == 200 and summary["seed"] == ds.attrs["seed"]
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "frf_mode1_u0.5.png" in pngs and "omega_plane.png" in pngs and "poles_mode2.png" in pngs
    assert all((out / p).stat().st_size > 10_000 for p in pngs)


@pytest.mark.parametrize("edit, expected", [
    (lambda d: d["model"]["elements"][0].update(value=0.0), "error: model.elements[0].value: mass must be > 0"),
    (lambda d: d["uncertainty"].update(levels_percent=[60.0]), "error: uncertainty.levels_percent:"),
    (lambda d: d["frequency"].update(omega_rad_s=[3.0, 2.0, 1.0]), "error: frequency.omega_rad_s: frequency grid must be strictly increasing"),
])
def test_cli_bad_input_one_line_exit_2(tmp_path, edit, expected):
    d = small_study()
    edit(d)
    cfg = _write_toml(tmp_path / "bad.toml", d)
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("earlier result")
    p = subprocess.run([sys.executable, "-m", "drivetrain", "uncertainty", str(cfg), "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith(expected), p.stderr
    assert (out / "summary.json").read_text() == "earlier result"      # nothing saved is lost


def test_cli_missing_file_and_wrong_study(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["uncertainty", str(tmp_path / "nope.toml")])
    assert exc.value.code == 2 and "does not exist" in capsys.readouterr().err
    other = tmp_path / "other.toml"
    other.write_text('study = "dct"\n')
    with pytest.raises(SystemExit) as exc:
        main(["uncertainty", str(other)])
    assert exc.value.code == 2 and "error: study:" in capsys.readouterr().err


def test_cli_mgbox_writes_files_and_warns(tmp_path):
    d = tomllib.loads((EXAMPLES / "mgbox_test2.toml").read_text())
    d["shift"]["start"] = 2.0
    d["simulation"]["t_end"] = 4.5
    d["variants"] = {"P": {}, "unstable": {"set": {"controller.gains": [-1.0, 0.0, 0.0]}}}
    cfg = _write_toml(tmp_path / "m.toml", d)
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "drivetrain", "mgbox", str(cfg), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "warning: variants.unstable: controller.gains: the closed loop is unstable, poles" in p.stderr
    s = json.loads((out / "summary.json").read_text())
    for key in ("shift_duration_s", "speed_error_at_engagement_rad_s", "speed_oscillation_pp_rad_s", "peak_jerk",
                "pole_slip", "steady_speed_gear1_rad_s", "steady_speed_gear2_rad_s"):
        assert key in s
    assert s["shift_duration_s"] == pytest.approx(0.5 + 0.0 + 0.8 + 0.5)      # Table 7.4 timing
    ds = results.load(out / "mgbox.nc")
    assert float(ds.speed_error_at_engagement_rad_s.sel(variant="P")) == pytest.approx(s["speed_error_at_engagement_rad_s"])
    assert {"speeds_shift.png", "torque_tvo.png", "modulation.png"} <= {f.name for f in out.glob("*.png")}


@pytest.mark.parametrize("flag", [pytest.param("--all", id="all"), pytest.param("--full", id="full", marks=pytest.mark.slow)])
def test_demo_builds_report(tmp_path, flag):
    """Every shipped example in the report with its dataset, summary and figures. The default run takes
    ``demo --all`` (every example through the same code paths on coarse meshes and short runs; the
    plain ``demo`` runs a subset of these, tested below); the full demo (17 min of one core here, 8
    of them the FEM optimisation) is the slow variant."""
    out = tmp_path / "demo"
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--out", str(out), flag])
    assert exc.value.code in (0, None)
    index = (out / "index.html").read_text()
    for cfg in EXAMPLES.glob("*.toml"):
        study = tomllib.loads(cfg.read_text())["study"]
        summary = json.loads((out / cfg.stem / "summary.json").read_text())
        # every headline number has its declared unit (the report's unit column, summary.json's units)
        assert set(summary) - {"units", "variant", "variants"} == set(summary["units"]), cfg.name
        assert (out / cfg.stem / f"{study}.nc").is_file()
        figs = list((out / cfg.stem).glob("*.png"))
        assert figs
        for f in figs:
            assert f"{cfg.stem}/{f.name}" in index


def test_default_demo_is_one_example_per_capability():
    """The Quick start's ``drivetrain demo`` runs report.QUICK_SET: shipped examples (a renamed
    example would drop out silently) that between them cover every study the examples use."""
    from drivetrain.report import QUICK_SET

    stems = {c.stem: tomllib.loads(c.read_text())["study"] for c in EXAMPLES.glob("*.toml")}
    assert set(QUICK_SET) <= set(stems)
    assert {stems[n] for n in QUICK_SET} == set(stems.values())
