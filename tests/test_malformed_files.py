"""The checked-in corpus of malformed data files (tests/data/malformed, written by
tests/data/make_malformed.py): every one is refused by its reader with a one-line InputError that names
the field and says what is wrong; none is accepted, none raises anything else."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from drivetrain.errors import InputError

CORPUS = Path(__file__).parent / "data" / "malformed"
MANIFEST = json.loads((CORPUS / "manifest.json").read_text())


def read(reader: str, path: Path):
    if reader == "dct_inputs":
        from drivetrain.dct.inputs import read_inputs

        return read_inputs(path)
    if reader == "forces":
        from drivetrain.io.tables import read_time_table
        from drivetrain.nvh.study import FORCE_COLUMNS

        return read_time_table(path, FORCE_COLUMNS, "forces.file")
    if reader == "rig":
        from drivetrain.io.rig import read_acquisition
        from drivetrain.testrig.config import DEFAULT_CHANNELS

        names = ("in_count", "out_count", "out_torque")
        return read_acquisition(path, {k: DEFAULT_CHANNELS[k] for k in names}, "acquisitions[0]")
    if reader == "torque_map":
        from drivetrain.mechanics.blocks import TorqueMap

        return TorqueMap.from_netcdf(path, "gears[0].map")
    if reader == "frf":
        from drivetrain.io.frf import BEARINGS, read_frf

        return read_frf(path, {b: 11 + i for i, b in enumerate(BEARINGS)}, 1)
    raise ValueError(reader)


@pytest.mark.parametrize("case", MANIFEST, ids=[c["file"] for c in MANIFEST])
def test_malformed_file_is_refused_in_one_line(case):
    with pytest.raises(InputError) as exc:
        read(case["reader"], CORPUS / case["file"])
    text = str(exc.value)
    assert "\n" not in text and len(text) <= 400, text
    assert case["expect"] in text, text
