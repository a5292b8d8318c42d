"""analysis.io.describe: a large file validated and summarised from its parts, the same answers
(and the same errors, at the same lines) as reading it whole."""

import numpy as np
import pytest

from imunoise.analysis import io
from imunoise.analysis.errors import InputError
from imunoise.analysis.simulate import static_recording


@pytest.fixture(scope="module")
def rec():
    return static_recording(1200, 100.0, seed=11)  # 120 000 rows


def both(path, fmt=None, **opts):
    whole = io.describe(path, fmt, **opts)
    parts = io.describe(path, fmt, full_read_bytes=0, **opts)
    return whole, parts


def test_parquet_from_footer_and_row_groups(tmp_path, rec):
    p = tmp_path / "r.parquet"
    from imunoise.analysis.io import parquet

    parquet.write(rec, p, row_group_size=30_000)
    whole, parts = both(p)
    assert whole["validated"] == "all" and parts["validated"].startswith("footer")
    assert parts["samples"] == whole["samples"] == len(rec.t)
    assert parts["channels"] == whole["channels"] == list(rec.channels)
    assert parts["rate_hz"] == pytest.approx(whole["rate_hz"], rel=1e-9)
    assert parts["duration_s"] == pytest.approx(whole["duration_s"], rel=1e-6)


@pytest.mark.parametrize("trailing", ["", "\n", "\n\n"])
def test_csv_from_head_and_tail(tmp_path, rec, trailing, monkeypatch):
    from imunoise.analysis.io import _describe

    monkeypatch.setattr(_describe, "PART_BYTES", 64 << 10)  # head and tail much smaller than the file
    p = tmp_path / "r.csv"
    io.write(rec, p)
    p.write_text(p.read_text().rstrip("\n") + "\n" + trailing.lstrip("\n") if trailing else p.read_text())
    whole, parts = both(p)
    assert parts["validated"] == "head and tail"
    assert parts["samples"] == whole["samples"] == len(rec.t)
    assert parts["rate_hz"] == pytest.approx(whole["rate_hz"], rel=1e-9)
    assert parts["duration_s"] == pytest.approx(whole["duration_s"], rel=1e-6)


@pytest.mark.parametrize("where", ["start", "end"])
def test_csv_bad_line_named_as_reading_whole_would(tmp_path, rec, where, monkeypatch):
    from imunoise.analysis.io import _describe

    monkeypatch.setattr(_describe, "PART_BYTES", 64 << 10)
    p = tmp_path / "bad.csv"
    io.write(rec, p)
    lines = p.read_text().splitlines()
    k = 5 if where == "start" else len(lines) - 3
    cells = lines[k].split(",")
    cells[2] = "oops"
    lines[k] = ",".join(cells)
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as whole:
        io.read(p)
    with pytest.raises(InputError) as parts:
        io.describe(p, full_read_bytes=0)
    assert whole.value.line == k + 1
    assert str(parts.value) == str(whole.value)


def test_generic_csv_options_reach_both_parts(tmp_path, rec, monkeypatch):
    from imunoise.analysis.io import _describe

    monkeypatch.setattr(_describe, "PART_BYTES", 64 << 10)
    p = tmp_path / "g.csv"
    io.write(rec, p, format="generic-csv", columns="t=time,gx=wx,gy=wy,gz=wz,ax=fx,ay=fy,az=fz",
             gyro_unit="deg/s", accel_unit="g")
    opts = dict(columns="t=time,gx=wx,gy=wy,gz=wz,ax=fx,ay=fy,az=fz", gyro_unit="deg/s", accel_unit="g")
    whole, parts = both(p, "generic-csv", **opts)
    assert parts["samples"] == whole["samples"] == len(rec.t)
    with pytest.raises(InputError, match="no option gyro_units"):
        io.describe(p, "generic-csv", full_read_bytes=0, gyro_units="deg/s")


@pytest.mark.parametrize("dtype", ["float64", "float32", "structured"])
def test_npy_in_blocks_says_what_the_whole_read_says(tmp_path, rec, monkeypatch, dtype):
    """Every time checked a block at a time, the same summary; a float32 file in ms and deg/s
    converted a block at a time, not copied whole; a time going back found in any block. A
    structured array (float32 fields by name) too."""
    from imunoise.analysis.io import chunks

    monkeypatch.setattr(chunks, "NPY_BLOCK_ROWS", 1 << 14)  # several blocks
    p = tmp_path / f"r-{dtype}.npy"
    arr = np.column_stack([rec.t * 1e3, np.degrees(rec.data[:, :3]), rec.data[:, 3:]])
    if dtype == "structured":
        fields = np.empty(len(arr), dtype=[(k, "f4") for k in ("t", "gx", "gy", "gz", "ax", "ay", "az")])
        for j, k in enumerate(fields.dtype.names):
            fields[k] = arr[:, j]
        arr = fields
    else:
        arr = arr.astype(dtype)
    np.save(p, arr)
    opts = {"time_unit": "ms", "gyro_unit": "deg/s"}
    whole, parts = both(p, **opts)
    assert whole["validated"] == "all" and parts["validated"] == "all times, in blocks"
    assert {k: v for k, v in parts.items() if k != "validated"} == {k: v for k, v in whole.items() if k != "validated"}
    if dtype == "structured":  # a time going back, far into the file
        arr["t"][100_000] = arr["t"][99_998]
    else:
        arr[100_000, 0] = arr[99_998, 0]
    np.save(p, arr)
    with pytest.raises(InputError) as w:
        io.describe(p, **opts)
    with pytest.raises(InputError) as b:
        io.describe(p, full_read_bytes=0, **opts)
    assert str(b.value) == str(w.value) and "sample 100000" in str(w.value)


def test_small_or_other_formats_are_read_whole(tmp_path, rec):
    from imunoise.analysis.io import npz

    p = tmp_path / "r.npz"
    npz.write(rec, p)
    d = io.describe(p, full_read_bytes=0)
    assert d["validated"] == "all" and d["samples"] == len(rec.t)
    assert np.isfinite(d["rate_hz"])
