"""Command line: ``drivetrain <study> CONFIG.toml [--out DIR] [--scheduler ADDR]`` and ``drivetrain demo``.

Bad input never shows a traceback: it prints ``error: <field>: <message>`` and exits with status 2.
"""
from __future__ import annotations

import signal
import sys
import warnings
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

from . import __version__
from .errors import DrivetrainError, SolverError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="drivetrain: power-transmission design and analysis studies.")
err = Console(stderr=True)
out_console = Console()

ConfigArg = typer.Argument(..., help="Study configuration (TOML).", show_default=False)
SchedulerOpt = typer.Option(None, "--scheduler", help="dask.distributed scheduler address, e.g. tcp://127.0.0.1:8786 "
                            "(default: a local process pool).")


def _print_summary(run) -> None:
    out_console.print(f"[bold]{run.name}[/bold]: wrote {run.dataset}, {len(run.figures)} figures and "
                      f"{run.out / 'summary.json'} in {run.wall_time_s:.1f} s")


_STUDY_HELP = {
    "uncertainty": "Uncertain MDOF dynamics (thesis ch. 2): FRF bounds, sampling envelopes, pole statistics.",
    "mgbox": "Magnetic gearbox driveline (thesis §5.3, ch. 7): PMG driveline, analytic upshift, gearshift tests.",
    "pmg": "Coaxial magnetic gear by 2D nonlinear FEM (thesis §5.1, ch. 6): peak torques, ripple, masses.",
    "dct": "Dual clutch transmission (thesis ch. 3): gearshift manoeuvre, synchronisers, bearing forces.",
    "nvh": "Gearshift noise (thesis §3.4-3.6): housing acceleration, shift events, clunk metrics, sensitivity.",
    "optimize": "Magnetic-gear design optimisation (thesis §5.2): analytical model, weighted sums, NSGA-II front, FEM check.",
    "rig": "Test-rig data of the magnetic gearbox (thesis ch. 8): speeds, torque loss, orders, ratio ripple, flux, magnets.",
    "tolerance": "Manufacturing tolerances of a magnetic gear (ch. 2 on ch. 5-6): torque, ripple, bearing pull, coil flux.",
}


def _study_command(name: str, help_text: str) -> None:
    """Register ``drivetrain <name> CONFIG --out DIR [--scheduler ADDR]`` for one study."""

    def command(config: Path = ConfigArg,
                out: Path = typer.Option(Path(f"out/{name}"), "--out", help="Output folder."),
                scheduler: Optional[str] = SchedulerOpt) -> None:
        from .studies import run_to_files

        from .runner import Runner

        _print_summary(run_to_files(config, out, expect=name, runner=Runner(scheduler=scheduler)))

    command.__doc__ = help_text
    app.command(name=name)(command)


for _name, _help in _STUDY_HELP.items():
    _study_command(_name, _help)


@app.command("rig-simulate")
def rig_simulate(config: Path = ConfigArg,
                 out: Path = typer.Option(Path("out/rig-data"), "--out", help="Folder for the acquisitions."),
                 scheduler: Optional[str] = SchedulerOpt) -> None:
    """Write simulated rig acquisitions (TDMS/CSV in the data contract) for a rig config's [simulate]
    table, truth.json beside them, and a rig.toml that analyses them."""
    from .runner import Runner
    from .testrig.simulate import simulate_to_folder

    cfg_path = simulate_to_folder(config, out, Runner(scheduler=scheduler))
    out_console.print(f"[bold]rig-simulate[/bold]: wrote the acquisitions, truth.json and {cfg_path}")


@app.command()
def demo(out: Path = typer.Option(Path("demo"), "--out", help="Output folder for the report."),
         examples: Optional[Path] = typer.Option(None, "--examples", help="Folder of example configs "
                                                 "(default: the shipped examples)."),
         scheduler: Optional[str] = SchedulerOpt,
         every: bool = typer.Option(False, "--all", help="Every shipped example (default: one per capability), "
                                    "on the quick settings."),
         full: bool = typer.Option(False, "--full", help="Every shipped example on its full settings (fine meshes, "
                                   "long manoeuvres, the FEM-driven optimisation).")) -> None:
    """Run shipped example studies and write their figures and an index.html report. By default one
    example per capability on coarse meshes and short manoeuvres (the same code paths, about a
    minute and a half on two cores); --all runs every example so, --full every example in full."""
    from .report import build_demo

    index = build_demo(out, examples, scheduler=scheduler, quick=not full, every=every or full)
    out_console.print(f"report: {index}")


@app.command()
def version() -> None:
    """Print the drivetrain version."""
    out_console.print(__version__)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    err.print(f"warning: {message}", markup=False, highlight=False, soft_wrap=True)


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the Typer app, turning DrivetrainError into a one-line error and exit 2;
    warnings are printed as ``warning: <message>`` lines."""
    warnings.showwarning = _show_warning
    # Ctrl-C raises Interrupted, not KeyboardInterrupt: Typer would turn the latter into a silent exit
    previous = signal.signal(signal.SIGINT, _interrupt)
    try:
        app(args=argv)
    except DrivetrainError as exc:
        kind = "solver error" if isinstance(exc, SolverError) else "error"
        err.print(f"{kind}: {exc}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)
    except (Interrupted, KeyboardInterrupt):
        err.print("interrupted: results written before the interruption are intact", markup=False)
        sys.exit(130)
    finally:
        signal.signal(signal.SIGINT, previous)


class Interrupted(BaseException):
    """Ctrl-C (SIGINT) during a command."""


def _interrupt(signum, frame):
    raise Interrupted()


if __name__ == "__main__":
    main()
