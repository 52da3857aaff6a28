"""The fault and misuse campaign, one test per class (each failed on the code before the safety
work): writes only inside --out, nothing of the user's touched, no code from files (the planted
pickle and forged checkpoints: tests/optimize/test_optimize.py; the cache: tests/test_cache_safety.py),
no hangs on extreme inputs, one line for every error, no nonsense accepted, no orphaned workers."""
from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

from drivetrain import results, studies
from drivetrain.config import dumps_toml, validate
from drivetrain.errors import InputError, SolverError
from drivetrain.runner import Runner

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
QUICK = EXAMPLES / "uncertain_2dof.toml"
ENV = {**os.environ, "DRIVETRAIN_WORKERS": "2"}


def cli(*args, timeout=120, env=None):
    return subprocess.run([sys.executable, "-m", "drivetrain", *map(str, args)], capture_output=True, text=True,
                          env=env or ENV, timeout=timeout)


def one_line_exit_2(r):
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("warning:")]
    return r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr


def example(name, **edits):
    d = tomllib.loads((EXAMPLES / name).read_text())
    for dotted, v in edits.items():
        t = d
        *head, last = dotted.split(".")
        for k in head:
            t = t.setdefault(k, {})
        t[last] = v
    return d


def written(tmp, name, d):
    p = Path(tmp) / name
    p.write_text(dumps_toml(d))
    return p


# ------------------------------------------------------------------ 2. writes only inside --out
@pytest.mark.parametrize("name", ["../../../x.uff", "/tmp/x.uff", "sub/../../x.uff", "..", "a/\x00b.uff"])
def test_output_names_from_a_config_stay_inside_out(name):
    """nvh [frf] write_uff: a name that would leave --out (parent steps, absolute, NUL) is refused
    when the config is loaded."""
    from drivetrain.nvh.study import NVHStudy

    with pytest.raises(InputError, match="write_uff"):
        validate(NVHStudy, example("nvh_sedan.toml", **{"frf.write_uff": name}), base_dir=EXAMPLES)


def test_figure_names_built_from_config_keys_are_sanitised():
    """Keys of nvh [events.phases] name figures: a key with separators or parent steps gives a plain
    file name inside --out."""
    from drivetrain.plotting import file_stems

    stems = list(file_stems(["x/../../../y", "..", "ok name", "a\\b", "x_______y"]).values())
    for s in stems:
        assert "/" not in s and "\\" not in s and s not in ("", ".", "..") and not s.startswith(".")
    assert len(set(stems)) == len(stems)


# ------------------------------------------------------------------ 3. the user's folders are never touched
def test_user_folders_beside_out_and_glob_characters_survive(tmp_path):
    """Folders beside --out that look like drivetrain's staging (`.res.backup-4000000`, a dead pid)
    and a --out with glob characters: the run recovers only what it marked, and --out is literal."""
    precious = tmp_path / ".res.backup-4000000" / "precious.txt"
    precious.parent.mkdir()
    precious.write_text("mine")
    thesis = tmp_path / ".thesis.v2-4000002" / "chapter.tex"
    thesis.parent.mkdir()
    thesis.write_text("mine too")
    staging_like = tmp_path / ".res.staging-4000001"          # the right name, but no marker of ours
    staging_like.mkdir()
    (staging_like / "draft.txt").write_text("also mine")
    r = cli("uncertainty", QUICK, "--out", tmp_path / "res")
    assert r.returncode == 0, r.stderr
    r = cli("uncertainty", QUICK, "--out", tmp_path / "*")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "*" / "summary.json").is_file()                       # a folder literally named *
    assert precious.read_text() == "mine" and thesis.read_text() == "mine too"
    assert (staging_like / "draft.txt").read_text() == "also mine"


def test_a_symlinked_out_keeps_its_link_and_dot_is_refused_before_computing(tmp_path):
    target = tmp_path / "real"
    target.mkdir()
    (target / "old.txt").write_text("old")
    link = tmp_path / "link"
    link.symlink_to(target)
    r = cli("uncertainty", QUICK, "--out", link)
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and (target / "summary.json").is_file()
    assert not list(tmp_path.glob(".link.*")) and not list(tmp_path.glob(".real.*"))     # nothing dangling
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "drivetrain", "uncertainty", str(QUICK), "--out", "."],
                       capture_output=True, text=True, env=ENV, cwd=tmp_path, timeout=60)
    assert one_line_exit_2(r) and "current folder" in r.stderr
    assert time.perf_counter() - t0 < 30
    mount = next(m for m in ("/proc", "/sys", "/dev") if os.path.ismount(m))
    with pytest.raises(InputError, match="mount point"):
        results.check_out_dir(mount)


# ------------------------------------------------------------------ 7. every error path one line
def test_a_full_disk_ends_in_one_line_and_keeps_the_previous_results(tmp_path, monkeypatch):
    """ENOSPC while the results are written (injected in the atomic writer): one-line InputError
    naming the disk, the previous results byte-identical, no staging left behind."""
    out = tmp_path / "out"
    studies.run_to_files(QUICK, out, runner=Runner(workers=1, progress=False))
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(results, "atomic_write", full)
    with pytest.raises((InputError, SolverError)) as exc:
        studies.run_to_files(QUICK, out, runner=Runner(workers=1, progress=False))
    assert "\n" not in str(exc.value) and "space" in str(exc.value).lower()
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_too_few_samples_and_non_finite_headlines_are_one_line():
    """dct t_end = 0.5 s with sample_ms = 1000 (one sample: a real-time factor of inf went into the
    JSON as a traceback) is refused at load; a non-finite headline is a one-line SolverError."""
    from drivetrain.dct.config import DCTStudy

    with pytest.raises(InputError, match="solver.sample_ms"):
        validate(DCTStudy, example("dct_sedan.toml", **{"manoeuvre.t_end": 0.5, "solver.sample_ms": 1000.0}))
    with pytest.raises(SolverError, match=r"summary\.a\.b"):
        results.write_summary({"a": {"b": float("inf")}}, "/nonexistent/never-written.json")


def test_absurd_frf_values_are_refused_before_the_forces(tmp_path):
    """An FRF of 1e300 (m/s^2)/N is finite but a unit or file error: refused in one line."""
    from drivetrain.io.frf import BEARINGS, FRFSet

    f = np.arange(5) * 10.0
    with pytest.raises(InputError, match="inertance"):
        FRFSet(f, np.full((3, len(BEARINGS), 3, 5), 1e300 + 0j), list(BEARINGS))


# ------------------------------------------------------------------ 6. no hangs
@pytest.mark.parametrize("name, edits, field", [
    ("dct_sedan.toml", {"synchroniser.detent_mu": 2.0}, "synchroniser.detent_mu"),
    ("dct_sedan.toml", {"stiffness.mesh": 1e15}, "stiffness.mesh"),
    ("dct_sedan.toml", {"stiffness.final_drive": 1e15}, "stiffness.final_drive"),
    ("dct_sedan.toml", {"vehicle.mass": 0.001}, "vehicle.mass"),
    ("pmg_prototype.toml", {"design.gap_inner_mm": 1e-12}, "design.gap_inner_mm"),
])
def test_inputs_that_hung_are_refused_at_load(name, edits, field):
    """Each of these ran for over 180 s (or, for the 1 g vehicle, gave 11 054 rpm): now a one-line
    refusal naming the field, within seconds. (A magnetic gearbox with a stiff coupling, once refused
    here, now runs on the implicit BDF: tests/mgbox/test_mgbox.py.)"""
    d = example(name, **edits)
    Model = studies.study_of(d).load()[0]
    t0 = time.perf_counter()
    with pytest.raises(InputError) as exc:
        validate(Model, d, base_dir=EXAMPLES)
    assert exc.value.field.startswith(field), exc.value
    assert time.perf_counter() - t0 < 20


def test_a_runaway_and_a_coarse_map_end_quickly(tmp_path):
    """mgbox motor k = 0, T0 = 1e5 N m against a 400 N m gear: the sun runs away behind the slipping
    coupling; stopped at simulation.max_speed_rad_s within seconds. A 36 x 36 torque map over 2 pi
    (2.8 points per ring period) is refused at load."""
    from drivetrain.mgbox.study import MgboxStudy, run_mgbox

    cfg = validate(MgboxStudy, example("mgbox_test1.toml", **{"motor.k": 0.0, "motor.T0": 1e5}))
    t0 = time.perf_counter()
    with pytest.raises(SolverError, match="max_speed_rad_s"):
        run_mgbox(cfg, Runner(workers=1, progress=False))
    assert time.perf_counter() - t0 < 60
    import xarray as xr

    th = np.linspace(0, 2 * np.pi, 37)[:-1]
    S, R = np.meshgrid(th, th, indexing="ij")
    T = 100 * np.sin(5 * S + 13 * R)
    path = tmp_path / "map.nc"
    xr.Dataset({"torque_sun": (("theta_s", "theta_r"), T, {"units": "N m"}),
                "torque_ring": (("theta_s", "theta_r"), 13 / 5 * T, {"units": "N m"})},
               coords={"theta_s": ("theta_s", th, {"units": "rad"}), "theta_r": ("theta_r", th, {"units": "rad"})}
               ).to_netcdf(path, engine="h5netcdf")
    d = example("pmg_driveline_generic.toml")
    d["gears"][0]["map"] = str(path)
    with pytest.raises(InputError, match="points per period"):
        validate(MgboxStudy, d)


# ------------------------------------------------------------------ 9. no nonsense accepted silently
def test_shift_metrics_do_not_depend_on_the_output_step():
    """mgbox dt_out = 1 s gave peak_jerk 1.07 instead of 17.2 m/s^3 (the metrics were taken from the
    output samples): now from the internal <= 2 ms samples, so dt_out = 0.1 s gives the metrics of
    the default 2 ms output (to the interpolation of the sample times)."""
    from drivetrain.mgbox.study import MgboxStudy, run_mgbox, summary_mgbox

    def peak(dt_out):
        d = example("mgbox_test1.toml", **{"shift.start": 2.0, "simulation.t_end": 5.0, "simulation.dt_out": dt_out})
        d["controller"]["gains"] = [5.0, 2.0, 0.0]
        d.pop("variants", None)
        ds = run_mgbox(validate(MgboxStudy, d), Runner(workers=1, progress=False))
        return summary_mgbox(ds), ds

    fine, ds_f = peak(2e-3)
    coarse, ds_c = peak(0.1)
    assert ds_c.sizes["time"] == 51 and ds_f.sizes["time"] == 2501          # the output follows dt_out
    for k in ("peak_jerk", "speed_oscillation_pp_rad_s", "speed_error_at_engagement_rad_s"):
        assert coarse[k] == pytest.approx(fine[k], rel=1e-3), k


def test_forces_too_coarse_for_the_housing_are_refused(tmp_path):
    """Forces sampled at 10 Hz gave an acceleration RMS of 2e-17 m/s^2: a force file whose Nyquist
    frequency is below 1 kHz is refused in one line, before any response is computed."""
    from drivetrain.nvh.study import NVHStudy, run_nvh

    t = np.arange(0, 10, 0.1)
    from drivetrain.nvh.study import FORCE_COLUMNS

    cols = ["time_s"] + FORCE_COLUMNS
    rows = np.column_stack([t] + [np.sin(t + k) for k in range(len(FORCE_COLUMNS))])
    path = tmp_path / "forces.csv"
    np.savetxt(path, rows, delimiter=",", header=",".join(cols), comments="")
    d = example("nvh_sedan.toml")
    d["forces"] = {"file": str(path)}
    d.pop("variants", None)
    cfg = validate(NVHStudy, d, base_dir=EXAMPLES)
    with pytest.raises(InputError, match="Nyquist"):
        run_nvh(cfg, Runner(workers=1, progress=False))


# ------------------------------------------------------------------ 10. no orphaned workers
def test_sigkill_of_a_run_leaves_no_worker_alive(tmp_path):
    """SIGKILL of the main process during a pool computation: every worker ends within 5 s (they
    carry PR_SET_PDEATHSIG and watch their parent)."""
    env = {**ENV, "DRIVETRAIN_CACHE": str(tmp_path / "c.sqlite")}
    p = subprocess.Popen([sys.executable, "-m", "drivetrain", "pmg", str(EXAMPLES / "pmg_prototype.toml"), "--out",
                          str(tmp_path / "o")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    def children(pid):
        """Processes whose parent is pid (from /proc/*/stat: the field after the command in brackets)."""
        out = set()
        for st in Path("/proc").glob("[0-9]*/stat"):
            try:
                if int(st.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.add(int(st.parent.name))
            except (OSError, IndexError, ValueError):
                pass
        return out

    kids: set[int] = set()
    t0 = time.monotonic()
    while time.monotonic() - t0 < 60 and len(kids) < 2:
        time.sleep(0.5)
        kids = children(p.pid)
    assert kids, "the run started no workers"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    def running(k):
        try:
            return Path(f"/proc/{k}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
        except (OSError, IndexError):
            return False

    t1 = time.monotonic()
    while time.monotonic() - t1 < 5 and any(running(k) for k in kids):
        time.sleep(0.1)
    alive = [k for k in kids if running(k)]
    assert not alive, f"workers {alive} outlived their killed parent by 5 s"


# ------------------------------------------------------------------ the audit of the numeric fields
def test_every_numeric_field_has_both_bounds_and_the_list_is_current():
    """tests/field_bounds.md (the audit beside tests/mutations.py) is what the models enforce: every
    numeric field of every study has a lower and an upper bound, and the checked-in list matches."""
    import field_bounds

    rows = field_bounds.rows()
    unbounded = [f for f, lo, hi, _ in rows if not (lo and hi)]
    assert not unbounded, f"numeric fields without both bounds: {unbounded}"
    assert field_bounds.LIST.read_text() == field_bounds.render(), "run `python tests/field_bounds.py`"


def test_bounds_of_the_dataclass_tables_are_enforced_at_load():
    """The synchroniser's UPPER table reaches the config model: 1e15 N/m of contact stiffness (which
    would need millions of steps per second) is refused when the config is loaded."""
    from drivetrain.dct.config import DCTStudy

    with pytest.raises(InputError, match="synchroniser.contact_stiffness"):
        validate(DCTStudy, example("dct_sedan.toml", **{"synchroniser.contact_stiffness": 1e15}))


def test_memory_is_estimated_before_allocating(tmp_path):
    """A saved dct result whose header declares 1e11 samples (17.5 TiB when loaded: ArrayMemoryError)
    and a rig simulation at 1 MHz for 60 s (16 channels x 6e7 samples x 8 B = 7.2 GiB per acquisition):
    one-line refusals before anything is allocated."""
    import h5netcdf

    from drivetrain.testrig.config import RigStudy

    path = tmp_path / "huge.nc"
    with h5netcdf.File(path, "w") as f:
        f.dimensions = {"time": 10 ** 11}
        f.create_variable("bearing_force", ("time",), float, chunks=(10 ** 6,))    # declared, never written
    assert path.stat().st_size < 1e6
    with pytest.raises(InputError, match="forces.dct_result.*GiB"):
        results.load(path, "forces.dct_result")
    d = example("rig.toml")
    d.setdefault("simulate", {}).update(sample_rate_Hz=1e6, duration_s=60.0)
    with pytest.raises(InputError, match="GiB per acquisition"):
        validate(RigStudy, d, base_dir=EXAMPLES)
