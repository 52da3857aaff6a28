"""Manoeuvre inputs of the DCT model as time histories (thesis §3.3, §3.5): read, check, interpolate,
write, and generate the thesis run (upshifts 1->4, downshifts 4->1 at 20 % gas pedal).

Channels (file column names carry their unit; inside the code everything is SI):

    time_s                      s, strictly increasing
    engine_torque_Nm            engine torque on the DMF primary mass
    clutch1_torque_Nm           transmissible torque (capacity) of K1, odd gears, >= 0
    clutch2_torque_Nm           transmissible torque of K2, even gears, >= 0
    actuator1_mm .. actuatorN_mm  piston displacements of the N shift forks, one per synchroniser sleeve
                                of the layout (+: gear on the +1 side); the 7-speed sedan has four
    brake_pressure_bar          master-cylinder pressure (Eq. 3.12), >= 0

CSV (one column per channel) or LabVIEW TDMS (npTDMS; one group, channels named as above, the time
either as a ``time_s`` channel or from the waveform properties ``wf_start_offset``/``wf_increment``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..results import atomic_write

MAX_SLEEVES = 8


def channels(n_sleeves: int) -> dict[str, tuple[str, float, bool]]:
    """The input channels of a DCT with ``n_sleeves`` synchroniser sleeves (one actuator each):
    name in files -> (internal name, factor to SI, must be >= 0), in the order of the input table."""
    if not 1 <= n_sleeves <= MAX_SLEEVES:
        raise InputError("layout.gears", f"needs 1..{MAX_SLEEVES} synchroniser sleeves, got {n_sleeves}")
    return {"engine_torque_Nm": ("engine_torque", 1.0, False),
            "clutch1_torque_Nm": ("clutch1_torque", 1.0, True),
            "clutch2_torque_Nm": ("clutch2_torque", 1.0, True),
            **{f"actuator{i}_mm": (f"actuator{i}", 1e-3, False) for i in range(1, n_sleeves + 1)},
            "brake_pressure_bar": ("brake_pressure", 1e5, True)}


@dataclass
class ManoeuvreInputs:
    """Checked time histories in SI units: ``t`` (s) and ``values[name]`` on the same samples, for a
    layout with ``n_sleeves`` synchroniser sleeves (actuator1 .. actuatorN)."""

    t: np.ndarray
    values: dict[str, np.ndarray]
    n_sleeves: int = 4

    @property
    def channels(self) -> dict[str, tuple[str, float, bool]]:
        return channels(self.n_sleeves)

    def __post_init__(self):
        self.t = np.asarray(self.t, float)
        if self.t.ndim != 1 or self.t.size < 2:
            raise InputError("inputs.time_s", "needs at least two samples")
        bad = np.flatnonzero(~(np.diff(self.t) > 0))
        if bad.size:
            k = int(bad[0])
            raise InputError("inputs.time_s", f"must increase strictly: row {k + 2} has {self.t[k + 1]} after {self.t[k]}")
        if not np.all(np.isfinite(self.t)):
            raise InputError("inputs.time_s", "contains NaN or infinite values")
        if abs(self.t[0]) > 1e-9:
            raise InputError("inputs.time_s", f"must start where the run starts, at 0 s; starts at {self.t[0]:.6g} s")
        extra = sorted(set(self.values) - {v[0] for v in self.channels.values()})
        if extra:
            raise InputError(f"inputs.{extra[0]}", f"is not a channel of a DCT with {self.n_sleeves} "
                             f"synchroniser sleeves (actuator1 .. actuator{self.n_sleeves})")
        for file_name, (name, _, nonneg) in self.channels.items():
            if name not in self.values:
                raise InputError(f"inputs.{file_name}", "missing channel")
            v = np.asarray(self.values[name], float)
            if v.shape != self.t.shape:
                raise InputError(f"inputs.{file_name}", f"has {v.size} samples, time has {self.t.size}")
            if not np.all(np.isfinite(v)):
                raise InputError(f"inputs.{file_name}", "contains NaN or infinite values")
            if nonneg and np.any(v < 0):
                raise InputError(f"inputs.{file_name}", f"must be >= 0, minimum is {v.min() / self.channels[file_name][1]:g}")
            self.values[name] = v

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def at(self, t: float | np.ndarray) -> dict[str, np.ndarray]:
        """Linear interpolation of every channel at ``t`` (held constant outside the record)."""
        return {k: np.interp(t, self.t, v) for k, v in self.values.items()}

    def table(self) -> np.ndarray:
        """(n_channels, n_t) array in the order of :func:`channels`, for fast interpolation in a solver."""
        return np.stack([self.values[v[0]] for v in self.channels.values()])


def read_inputs(path: str | Path, n_sleeves: int = 4) -> ManoeuvreInputs:
    """Read a CSV or TDMS file of manoeuvre inputs for a layout with ``n_sleeves`` synchroniser
    sleeves (columns/channels as in the module docstring)."""
    from ..io.tables import read_time_table

    chans = channels(n_sleeves)
    t, cols = read_time_table(path, list(chans), "inputs", uniform=False)
    cols["time_s"] = t
    values = {}
    for file_name, (name, factor, _) in chans.items():
        if file_name not in cols:
            raise InputError(f"inputs.{file_name}", f"missing channel in {path.name}")
        values[name] = cols[file_name] * factor
    return ManoeuvreInputs(cols["time_s"], values, n_sleeves)


def write_inputs(path: str | Path, inputs: ManoeuvreInputs) -> Path:
    """Write the inputs as CSV or TDMS (atomically: an interrupted write leaves no partial file)."""
    path = Path(path)
    data = {"time_s": inputs.t}
    for file_name, (name, factor, _) in inputs.channels.items():
        data[file_name] = inputs.values[name] / factor
    if path.suffix.lower() == ".csv":
        import pandas as pd

        return atomic_write(path, lambda tmp: pd.DataFrame(data).to_csv(tmp, index=False, float_format="%.9g"))
    if path.suffix.lower() == ".tdms":
        from nptdms import ChannelObject, TdmsWriter

        def write(tmp):
            with TdmsWriter(str(tmp)) as w:
                w.write_segment([ChannelObject("inputs", k, np.asarray(v, float)) for k, v in data.items()])
        return atomic_write(path, write)
    raise InputError("inputs", f"expected a .csv or .tdms file, got '{path.suffix}'")


# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ShiftPlan:
    """What the driver's commands reach in a layout: gear -> (fork 1..N, side +1/-1, clutch 0 = K1 /
    1 = K2), from :meth:`drivetrain.dct.driveline.Layout.plan`; ``n_sleeves`` forks in all."""

    gears: tuple[tuple[str, int, int, int], ...]
    n_sleeves: int

    def _entry(self, gear: str) -> tuple[str, int, int, int]:
        for e in self.gears:
            if e[0] == gear:
                return e
        raise InputError("manoeuvre.gear", f"gear '{gear}' is not in the layout (has {', '.join(g[0] for g in self.gears)})")

    def of(self, gear: str) -> tuple[int, int]:
        """(fork, side) that engage ``gear``."""
        return self._entry(gear)[1:3]

    def clutch(self, gear: str) -> int:
        """0 (K1) or 1 (K2): the clutch of the primary shaft ``gear`` sits on."""
        return self._entry(gear)[3]


@dataclass
class Manoeuvre:
    """A generated manoeuvre: the input time histories (the clutch channels hold the open-loop ramps),
    the gear sequence they command, the cross-shifts (time, from gear, to gear) for the clutch
    control, and the drive torque of the pedal (N m)."""

    inputs: ManoeuvreInputs
    sequence: list[str]
    shifts: list[tuple[float, str, str]]
    T_drive: float


def thesis_manoeuvre(plan: ShiftPlan, *, pedal: float = 0.2, engine_torque_max: float = 250.0, stroke_mm: float = 9.5,
                     clutch_margin: float = 1.6, shift_times: tuple[float, ...] = (4.0, 8.0, 12.0, 18.5, 20.7, 22.7),
                     brake_start: float = 16.0, brake_bar: float = 12.0, t_end: float = 28.0, dt: float = 1e-3,
                     cross_shift: float = 0.3, t_launch: float = 0.5) -> Manoeuvre:
    """The manoeuvre of §3.5 in the layout of ``plan``: first gear engaged and both clutches open, a
    launch on the clutch of 1st gear, clutch-to-clutch
    cross-shifts 1->2->3->4 with the next gear pre-selected on the idle primary shaft, then braking
    with downshifts 4->3->2->1 (timed for the default 8 bar so that the engine stays near idle or above
    until the car is slow). The engine torque is ``pedal`` x ``engine_torque_max`` while driving
    from ``t_launch`` (reached over 0.3 s; idle before) and a drag torque (-5 % of the maximum) from
    ``brake_start``. For open-loop use the clutch channels
    carry time ramps (the on-coming capacity to ``clutch_margin`` x the engine torque over
    ``cross_shift`` s while the off-going one ramps down); the closed-loop clutch control
    (:mod:`drivetrain.dct.control`) replaces them. The off-going gear is disengaged
    ``cross_shift + 0.2`` s after the shift starts, the next one pre-selected 1 s before."""
    if not 0 < pedal <= 1:
        raise InputError("manoeuvre.pedal", f"must be in (0, 1], got {pedal}")
    if len(shift_times) != 6 or np.any(np.diff(shift_times) <= cross_shift + 0.6):
        raise InputError("manoeuvre.shift_times", "needs 6 increasing times, each > cross_shift + 0.6 s after the previous")
    t = np.arange(0.0, t_end + dt / 2, dt)
    sequence = ["1", "2", "3", "4", "3", "2", "1"]
    T_drive = pedal * engine_torque_max
    # the driver presses the pedal over 0.3 s when the launch starts (t_launch); idle before
    eng = np.where(t < brake_start, T_drive * np.clip((t - t_launch) / 0.3, 0.0, 1.0), -0.05 * engine_torque_max)
    cap = clutch_margin * max(T_drive, 0.05 * engine_torque_max)
    k = [np.zeros_like(t), np.zeros_like(t)]                            # K1, K2 capacities
    forks = {i: np.zeros_like(t) for i in range(1, plan.n_sleeves + 1)}

    def ramp(t0, t1):
        return np.clip((t - t0) / (t1 - t0), 0.0, 1.0)

    # launch on the clutch of 1st gear over 1.5 s from t_launch (open loop)
    k[plan.clutch("1")] += cap * ramp(t_launch, t_launch + 1.5)
    fork, side = plan.of("1")
    forks[fork] += side * stroke_mm                                     # first gear engaged at t = 0
    shifts = []
    preselect_lead = 1.0
    times = [0.0] + list(shift_times)
    for i in range(1, len(sequence)):
        g_from, g_to, ts = sequence[i - 1], sequence[i], times[i]
        # pre-select the on-coming gear on the idle primary shaft, then cross-shift the clutches
        f_to, s_to = plan.of(g_to)
        forks[f_to] += s_to * stroke_mm * ramp(ts - preselect_lead, ts - preselect_lead + 0.15)
        # (consecutive gears are on different clutches and sleeves: LayoutConfig refuses any other layout)
        c_from, c_to = plan.clutch(g_from), plan.clutch(g_to)
        k[c_to] += cap * ramp(ts, ts + cross_shift)
        k[c_from] -= cap * ramp(ts, ts + cross_shift)
        # disengage the off-going gear after the cross-shift
        f_from, s_from = plan.of(g_from)
        forks[f_from] -= s_from * stroke_mm * ramp(ts + cross_shift + 0.2, ts + cross_shift + 0.35)
        if ts < t_end:
            shifts.append((float(ts), g_from, g_to))
    k = [np.maximum(v, 0.0) for v in k]
    brake = brake_bar * 1e5 * ramp(brake_start, brake_start + 0.5)
    values = {"engine_torque": eng, "clutch1_torque": k[0], "clutch2_torque": k[1],
              "brake_pressure": brake, **{f"actuator{i}": forks[i] * 1e-3 for i in forks}}
    return Manoeuvre(ManoeuvreInputs(t, values, plan.n_sleeves), sequence, shifts, float(T_drive))
