"""Runs are atomic and interruptible: outputs appear all at once beside a checked --out, a failed,
interrupted or killed run leaves the previous results byte-identical, Ctrl-C ends in one line, and a
worker that dies is replaced without losing finished work."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drivetrain import parallel, results, studies
from drivetrain.errors import InputError
from drivetrain.runner import Runner

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
CFG = EXAMPLES / "uncertain_2dof.toml"
ENV = {**os.environ, "DRIVETRAIN_WORKERS": "2"}


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def previous(tmp_path_factory):
    out = tmp_path_factory.mktemp("atomic") / "out"
    r = subprocess.run([sys.executable, "-m", "drivetrain", "uncertainty", str(CFG), "--out", str(out)],
                       capture_output=True, text=True, env=ENV)
    assert r.returncode == 0, r.stderr
    (out / "my_notes.txt").write_text("the user's own file\n")
    return out, snapshot(out)


@pytest.mark.parametrize("delay", [0.3, 1.5, 3.0, 4.5, 5.5])
def test_killed_run_leaves_previous_results_whole(previous, delay):
    """SIGKILL at several moments of a rerun (start-up, computing, plotting, writing): the folder holds
    either exactly the previous files (byte-identical) or, if the run had finished, a complete new set
    with the user's file kept; never a mix and never a .part file."""
    out, before = previous
    p = subprocess.Popen([sys.executable, "-m", "drivetrain", "uncertainty", str(CFG), "--out", str(out)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV, start_new_session=True)
    time.sleep(delay)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    now = snapshot(out)
    assert not [k for k in now if k.endswith(".part")]
    if now != before:
        assert set(now) == set(before), "a mix of old and new files"
        assert now["my_notes.txt"] == before["my_notes.txt"]
        # a finished rerun: results equal up to their creation stamps (summary.json is deterministic)
        assert now["summary.json"] == before["summary.json"]


def test_failure_while_writing_keeps_previous_results(tmp_path, monkeypatch):
    """A run that fails in the middle of writing its figures (here: the plot function raises after the
    NetCDF was written) leaves the previous results byte-identical and no staging folder."""
    out = tmp_path / "out"
    studies.run_to_files(CFG, out, runner=Runner(progress=False, cache_path=None))
    before = snapshot(out)
    study = studies.STUDIES["uncertainty"]
    Model, run, summarise, plot = study.load()

    def broken_plot(ds, folder):
        plot(ds, folder)
        raise KeyboardInterrupt

    monkeypatch.setattr(studies.Study, "load", lambda self: (Model, run, summarise, broken_plot))
    with pytest.raises(KeyboardInterrupt):
        studies.run_to_files(CFG, out, runner=Runner(progress=False, cache_path=None))
    assert snapshot(out) == before
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_death_between_the_two_renames_is_recovered(tmp_path, monkeypatch):
    """Without an atomic exchange, publishing moves the old folder aside and then the new one in; a
    process dying in between leaves no results folder; the next run puts the previous one back."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("old")
    stage = results.staging_dir(out)
    (stage / "a.txt").write_text("new")
    monkeypatch.setattr(results, "_exchange", lambda a, b: False)
    real = os.replace
    calls = []

    def dying_replace(a, b):
        calls.append((a, b))
        if len(calls) == 2:
            raise SystemExit("killed")        # stands for the process dying between the renames
        return real(a, b)

    monkeypatch.setattr(os, "replace", dying_replace)
    with pytest.raises(SystemExit):
        results.publish(stage, out)
    monkeypatch.setattr(os, "replace", real)
    assert not out.exists()
    monkeypatch.setattr(results, "_alive", lambda pid: False)     # the publishing process is gone
    results.recover_out_dir(out)
    assert (out / "a.txt").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_out_is_checked_before_computing(tmp_path):
    """--out that is a file, or below a file: refused before the run (nothing computed, nothing made)."""
    f = tmp_path / "file.txt"
    f.write_text("x")
    for out, msg in ((f, "is a file"), (f / "sub", "cannot be created")):
        with pytest.raises(InputError, match=msg):
            results.check_out_dir(out)
    r = subprocess.run([sys.executable, "-m", "drivetrain", "uncertainty", str(CFG), "--out", str(f / "sub")],
                       capture_output=True, text=True, env=ENV, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "error: out:" in r.stderr


def test_ctrl_c_ends_in_one_line(tmp_path):
    """SIGINT to the process group during a pool computation (what Ctrl-C does): exit 130, the promised
    one-line message, no traceback from the main process or the workers, nothing written."""
    from drivetrain.config import dumps_toml, read_toml

    data = read_toml(EXAMPLES / "pmg_prototype.toml")
    # a run far longer than the 6 s before the signal: 16 s on a machine where 400 points at level 3 took 5.8
    data["analysis"].update(ripple_points=1000, mesh_level=5)
    cfg = tmp_path / "pmg.toml"
    cfg.write_text(dumps_toml(data))
    env = {**ENV, "DRIVETRAIN_CACHE": str(tmp_path / "cache.sqlite")}
    p = subprocess.Popen([sys.executable, "-m", "drivetrain", "pmg", str(cfg), "--out", str(tmp_path / "o")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)
    time.sleep(6.0)
    os.killpg(p.pid, signal.SIGINT)
    t0 = time.monotonic()
    _, err = p.communicate(timeout=60)
    assert time.monotonic() - t0 < 30
    assert p.returncode == 130, err[-2000:]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-2000:]
    assert err.strip().splitlines()[-1].startswith("interrupted:")
    assert not (tmp_path / "o").exists()


def _dies_once(args):
    marker, x = args
    if x == 3 and not Path(marker).exists():
        Path(marker).touch()
        os.kill(os.getpid(), signal.SIGKILL)       # a worker lost mid-study (OOM killer, kill -9)
    return x * x


def test_a_killed_worker_is_replaced_and_nothing_is_lost(tmp_path):
    """A pool worker killed while running a task: the unfinished tasks are retried in a new pool, the
    results are complete and in order (x^2), with a warning."""
    marker = tmp_path / "died"
    with pytest.warns(UserWarning, match="worker process died"):
        out = parallel.map(_dies_once, [(str(marker), x) for x in range(8)], workers=2, progress=False)
    assert out == [x * x for x in range(8)] and marker.exists()
