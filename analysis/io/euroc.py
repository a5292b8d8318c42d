"""EuRoC MAV / ASL dataset IMU files (``mav0/imu0/data.csv``; TUM-VI uses the same layout).

One header line
``#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]``
then integer nanosecond timestamps, gyro (rad/s) *before* accel (m/s^2), comma-separated
(Burri et al., "The EuRoC micro aerial vehicle datasets", IJRR 2016; see
``../shared/reference/formats.md`` section 14).

``path`` may be the ``data.csv`` file, its ``imu0`` folder, the ``mav0`` folder or the dataset
root. Timestamps are read as int64 and returned relative to the first one (``t[0] = 0``, exact to
the nanosecond; a float64 of 1.4e18 ns would keep only 256 ns steps); the first timestamp is kept
in ``meta["t0_ns"]``. A ``sensor.yaml`` beside the file is parsed into ``meta["sensor_yaml"]``.
The writer writes the same layout (and a minimal ``sensor.yaml``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.io import _common
from imunoise.analysis.io._fastcsv import Group, data_lines, read_numeric
from imunoise.analysis.types import CHANNELS, Recording

NAME = "euroc"
HEADER = ("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
          "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]")
EPOCH_NS = 1403636579758555392  # the first IMU timestamp of EuRoC MH_01_easy, used by the writer


def data_file(path) -> Path:
    """The ``data.csv`` of a path that may be the file or a folder of the dataset."""
    p = Path(path)
    if p.is_dir():
        for sub in ("data.csv", "imu0/data.csv", "mav0/imu0/data.csv"):
            if (p / sub).is_file():
                return p / sub
        raise InputError(path, "no EuRoC IMU file here (expected mav0/imu0/data.csv)")
    return p


def sniff(path) -> bool:
    try:
        p = data_file(path)
    except InputError:
        return False
    line = _common.first_text_line(p)
    if line is None:
        return False
    h = line.strip().lower().replace(" ", "")
    return h.startswith("#timestamp") and "w_rs_s_x" in h or h.startswith("#timestamp") and h.count(",") == 6


def read(path, *, progress=None, **_) -> Recording:
    """Read a EuRoC IMU file (see the module docstring)."""
    p, header, header_line = _common.text_header(data_file(path), "a EuRoC data.csv file")
    if header is None or not header.lstrip("\ufeff").startswith("#"):
        raise InputError(p, f"expected the EuRoC header {HEADER}", line=1)
    names = _common.split_header(header)
    if len(names) < 7:
        raise InputError(p, f"{len(names)} columns in the header: found {', '.join(names)}; expected {HEADER}",
                         line=1)
    low = [n.lower().replace(" ", "") for n in names]
    want = ["w_rs_s_x", "w_rs_s_y", "w_rs_s_z", "a_rs_s_x", "a_rs_s_y", "a_rs_s_z"]
    cols = []
    for w, default in zip(want, names[1:7]):
        hit = [names[i] for i, nm in enumerate(low) if nm.startswith(w)]
        cols.append(hit[0] if hit else default)
    names = _uniq(names)
    arrays = read_numeric(p, names, [Group("t", [names[0]], dtype="i8", flat=True), Group("data", cols)],
                          skip_lines=header_line, progress=progress)
    ns = arrays["t"]
    if len(ns) == 0:
        raise InputError(p, "header only: no samples")
    _common.check_time(p, ns, first_line=header_line + 1, column=names[0], lines=data_lines(p, header_line))
    t0 = int(ns[0])
    t = (ns - t0).astype(np.float64)
    del ns
    t *= 1e-9
    meta = {"t0_ns": t0}
    y = p.parent / "sensor.yaml"
    if y.is_file():
        try:
            import yaml

            meta["sensor_yaml"] = yaml.safe_load(y.read_text())
        except Exception:  # a broken side file must not stop the samples being read
            meta["sensor_yaml_error"] = "unreadable sensor.yaml"
    return _common.recording(p, NAME, t, arrays["data"], CHANNELS, None, **meta)


def _uniq(names):
    out = []
    for n in names:
        while n in out:
            n += "_"
        out.append(n)
    return out


def write(rec: Recording, path, *, t0_ns: int | None = None, digits: int | None = None, **_) -> Path:
    """Write ``mav0/imu0/data.csv`` under a directory ``path`` (or the file ``path`` if it ends in .csv).

    Needs the six channels. Timestamps: ``t0_ns`` (default ``rec.meta["t0_ns"]`` or EuRoC's first
    stamp) plus ``round(t * 1e9)``. Values are written exactly by default (``digits=None``).
    Returns the path of ``data.csv``.
    """
    from imunoise.analysis.io.imucsv import round_significant, write_table

    p = Path(path)
    f = p if p.suffix.lower() == ".csv" else p / "mav0" / "imu0" / "data.csv"
    f.parent.mkdir(parents=True, exist_ok=True)
    missing = [c for c in CHANNELS if c not in rec.channels]
    if missing:
        raise InputError(f, f"EuRoC needs all six channels; missing {', '.join(missing)}")
    if t0_ns is None:
        t0_ns = int(rec.meta.get("t0_ns", EPOCH_NS))
    t = np.asarray(rec.t, dtype=np.float64)
    ns = np.round((t - t[0]) * 1e9).astype(np.int64) + np.int64(t0_ns) if len(t) else np.zeros(0, np.int64)
    cols = [ns] + [round_significant(rec.channel(c), digits) for c in CHANNELS]
    write_table(f, cols, [], header_line=HEADER)
    y = f.parent / "sensor.yaml"
    if not y.exists():
        rate = rec.rate_hz
        y.write_text("sensor_type: imu\ncomment: written by imunoise\n"
                     f"rate_hz: {int(round(rate)) if np.isfinite(rate) else 0}\n")
    return f
