"""Writes the checked-in corpus of malformed data files (tests/data/malformed) and its manifest:
``python tests/data/make_malformed.py``. Each entry: file, reader, expected words of the error."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from nptdms import ChannelObject, TdmsWriter

HERE = Path(__file__).parent / "malformed"
DCT_COLS = ["engine_torque_Nm", "clutch1_torque_Nm", "clutch2_torque_Nm", "actuator1_mm", "actuator2_mm",
            "actuator3_mm", "actuator4_mm", "brake_pressure_bar"]
FORCES = [f"{b}_{d}" for b in "ABCDEFGH" for d in "xyz"]


def csv(cols, rows, sep=","):
    return (sep.join(cols) + "\n" + "\n".join(sep.join(str(v) for v in r) for r in rows) + "\n")


def main() -> None:
    HERE.mkdir(exist_ok=True)
    manifest = []

    def add(name, reader, expect, data):
        p = HERE / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        manifest.append(dict(file=name, reader=reader, expect=expect))

    n = 40
    t = [round(0.001 * k, 6) for k in range(n)]
    good_dct = [[tt] + [1.0] * 8 for tt in t]
    head = ["time_s"] + DCT_COLS
    add("dct_utf16.csv", "dct_inputs", "not UTF-8", csv(head, good_dct).encode("utf-16"))
    add("dct_semicolons.csv", "dct_inputs", "missing column", csv(head, good_dct, sep=";"))
    rows = [r[:] for r in good_dct]
    rows[5][3] = "n/a"
    add("dct_text_cell.csv", "dct_inputs", "not finite", csv(head, rows))
    add("dct_duplicate.csv", "dct_inputs", "duplicate columns", csv(head[:-1] + ["actuator1_mm"], good_dct))
    rows = [[tt + 2.0] + r[1:] for tt, r in zip(t, good_dct)]
    add("dct_late_start.csv", "dct_inputs", "must start where the run starts", csv(head, rows))
    rows = [r[:] for r in good_dct]
    rows[9][0] = rows[7][0]
    add("dct_time_back.csv", "dct_inputs", "increase strictly", csv(head, rows))
    rows = [r[:] for r in good_dct]
    rows[3][8] = "inf"
    add("dct_inf.csv", "dct_inputs", "not finite", csv(head, rows))
    add("dct_header_only.csv", "dct_inputs", "at least 4 samples", csv(head, []))
    add("dct_empty.csv", "dct_inputs", "cannot read CSV", "")
    add("dct_binary.tdms", "dct_inputs", "cannot read TDMS", bytes(range(256)) * 4)
    add("dct_ragged.csv", "dct_inputs", "cannot read CSV", csv(head, good_dct) + "0.5,1,2,3,4,5,6,7,8,9,10,11\n")
    # nvh force files
    fh = ["time_s"] + FORCES
    good_f = [[tt] + [0.0] * 24 for tt in t]
    rows = [r[:] for r in good_f]
    rows[4][0] = 0.0045
    add("forces_nonuniform.csv", "forces", "uniform", csv(fh, rows))
    add("forces_missing.csv", "forces", "missing column", csv(fh[:-1], [r[:-1] for r in good_f]))
    rows = [r[:] for r in good_f]
    rows[2][5] = "nan"
    add("forces_nan.csv", "forces", "not finite", csv(fh, rows))
    # rig acquisitions
    p = HERE / "rig_rate_mismatch.tdms"
    with TdmsWriter(str(p)) as w:
        w.write_segment([ChannelObject("Torque", "out_torque", np.zeros(64), properties={"wf_increment": 1e-3, "unit_string": "N m"}),
                         ChannelObject("Torque", "in_torque", np.zeros(64), properties={"wf_increment": 2e-3, "unit_string": "N m"}),
                         ChannelObject("Encoders", "in_count", np.arange(64, dtype=np.uint32), properties={"wf_increment": 1e-3, "unit_string": "counts"}),
                         ChannelObject("Encoders", "out_count", np.arange(64, dtype=np.uint32), properties={"wf_increment": 1e-3, "unit_string": "counts"})])
    manifest.append(dict(file=p.name, reader="rig", expect="sample rate"))
    p = HERE / "rig_no_units.tdms"
    with TdmsWriter(str(p)) as w:
        w.write_segment([ChannelObject("Torque", "out_torque", np.zeros(64), properties={"wf_increment": 1e-3, "unit_string": "kgf"}),
                         ChannelObject("Encoders", "in_count", np.arange(64, dtype=np.uint32), properties={"wf_increment": 1e-3, "unit_string": "counts"}),
                         ChannelObject("Encoders", "out_count", np.arange(64, dtype=np.uint32), properties={"wf_increment": 1e-3, "unit_string": "counts"})])
    manifest.append(dict(file=p.name, reader="rig", expect="unit_string"))
    add("rig_latin1.csv", "rig", "not UTF-8", ("time_s,in_count,out_count,out_torque,note\n" +
                                            "".join(f"{0.001 * k},{k},{k},1.0,\xe9\n" for k in range(64))).encode("latin-1"))
    # torque maps (NetCDF)
    import xarray as xr

    th = np.linspace(0, 2 * np.pi / 5, 8, endpoint=False)
    tr = np.linspace(0, 2 * np.pi / 13, 6, endpoint=False)
    T = np.zeros((8, 6))
    ok = dict(torque_sun=(("theta_s", "theta_r"), T, {"units": "N m"}), torque_ring=(("theta_s", "theta_r"), T, {"units": "N m"}))
    co = dict(theta_s=("theta_s", th, {"units": "rad"}), theta_r=("theta_r", tr, {"units": "rad"}))
    bad = dict(ok, torque_sun=(("theta_s", "theta_r"), np.full((8, 6), np.nan), {"units": "N m"}))
    xr.Dataset(bad, coords=co).to_netcdf(HERE / "map_nan.nc", engine="h5netcdf")
    manifest.append(dict(file="map_nan.nc", reader="torque_map", expect="NaN"))
    xr.Dataset(ok, coords=dict(co, theta_s=("theta_s", th[::-1], {"units": "rad"}))).to_netcdf(HERE / "map_descending.nc", engine="h5netcdf")
    manifest.append(dict(file="map_descending.nc", reader="torque_map", expect="strictly increasing"))
    xr.Dataset(dict(torque_sun=ok["torque_sun"]), coords=co).to_netcdf(HERE / "map_no_ring.nc", engine="h5netcdf")
    manifest.append(dict(file="map_no_ring.nc", reader="torque_map", expect="torque_ring"))
    add("map_text.nc", "torque_map", "cannot read torque map", "CDF\x01 this is not netcdf4\n")
    # FRF sets
    add("frf_bad.csv", "frf", "", csv(["frequency_Hz", "ax_FAx_re"], [[0.0, 1.0], [1.0, "x"]]))
    add("frf_garbage.uff", "frf", "", bytes((7 * i) % 256 for i in range(3000)))
    (HERE / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    print(f"{len(manifest)} files in {HERE}")


if __name__ == "__main__":
    main()
