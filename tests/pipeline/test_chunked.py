"""The bounded-memory path (issue #23) equals the in-memory one.

The data checks of a recording read in blocks (analysis/noise/chunked.py) against
``checks.prepare`` of the whole recording, finding for finding, on recordings with every kind of
trouble the checks look for (gaps filled and not, duplicates, repeated times, backward steps, NaN,
rails, a full scale, warm-up, spectral lines, quantisation), block sizes that split the 1 s
windows, and both memory layouts; then whole documents of ``analyze_path`` forced down both
paths by the memory limit, on each format the chunked reader reads.
"""

from __future__ import annotations

import numpy as np
import pytest

from imunoise.analysis.errors import ImunoiseError
from imunoise.analysis.io.chunks import Chunked
from imunoise.analysis.noise import checks as C
from imunoise.analysis.noise.chunked import prepare_chunked
from imunoise.analysis.types import Recording

SIX = ("gx", "gy", "gz", "ax", "ay", "az")


def _chunked(rec: Recording, rows: int) -> Chunked:
    n = len(rec)

    def blocks():
        for a in range(0, n, rows):
            b = min(n, a + rows)
            yield Recording(rec.t[a:b], rec.data[a:b], rec.channels, None if rec.temp is None else rec.temp[a:b],
                            rec.source, dict(rec.meta))

    return Chunked("mem", "mem", rec.channels, n, blocks)


def _same(rec: Recording, rows: int, **kw) -> None:
    """Both paths find the same, or refuse with the same message."""
    try:
        p = C.prepare(rec, **kw)
    except ImunoiseError as e:
        with pytest.raises(ImunoiseError) as got:
            prepare_chunked(_chunked(rec, rows), **kw)
        assert str(got.value) == str(e)
        return
    q = prepare_chunked(_chunked(rec, rows), **kw)
    q.finish()
    assert [c.as_dict() for c in q.checks] == [c.as_dict() for c in p.checks]
    assert {c: [x.as_dict() for x in v] for c, v in q.channel_checks.items()} == \
        {c: [x.as_dict() for x in v] for c, v in p.channel_checks.items()}
    assert (q.stretch, q.n, q.interpolated, q.rate_hz) == (p.stretch, len(p.recording), p.interpolated, p.rate_hz)
    assert q.quant_step == p.quant_step and q.lines == p.lines and q.warmup_s == p.warmup_s
    assert q.t0 == float(p.recording.t[0])
    blocks = list(q.rows(size=50_000))
    got = np.concatenate([b[1] for b in blocks])
    np.testing.assert_array_equal(got, p.recording.data)
    np.testing.assert_array_equal(np.concatenate([b[0] for b in blocks]), p.recording.t)
    if p.recording.temp is not None:
        np.testing.assert_array_equal(np.concatenate([b[2] for b in blocks]), p.recording.temp)


def _base(n: int, rate: float, seed: int, *, quant=None, line=None, warm=False, layout="F", temp=True):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate + 1000.0
    x = rng.normal(size=(n, 6)) * np.array([2e-3, 2e-3, 2e-3, 5e-3, 5e-3, 5e-3])
    x += np.cumsum(rng.normal(size=(n, 6)), axis=0) * 1e-6
    x[:, 5] += 9.81
    if warm:
        x[:, :3] += 0.05 * np.exp(-(t - t[0]) / 30.0)[:, None]
    if line is not None:
        x += 3e-3 * np.sin(2 * np.pi * line * t)[:, None]
    if quant is not None:
        x = np.round(x / quant) * quant
    data = np.asfortranarray(x) if layout == "F" else np.ascontiguousarray(x)
    tp = 25.0 + 2.5 * (t - t[0]) / (t[-1] - t[0]) if temp else None
    return t, data, tp


def _messy(t, data, tp, rng, *, gaps=5, big_gap=False, dups=2, conflicts=1, nans=2, back=False, rail=None):
    n = len(t)
    keep = np.ones(n, dtype=bool)
    for a in rng.choice(np.arange(1000, n - 1000), size=gaps, replace=False):
        keep[a:a + int(rng.integers(1, 6))] = False
    if big_gap:
        keep[n // 3:n // 3 + 4000] = False
    t, data = t[keep], data[keep]
    tp = None if tp is None else tp[keep]
    for _ in range(dups):
        i = int(rng.integers(10, len(t) - 10))
        t, data = np.insert(t, i, t[i - 1]), np.insert(data, i, data[i - 1], axis=0)
        tp = None if tp is None else np.insert(tp, i, tp[i - 1])
    for _ in range(conflicts):
        i = int(rng.integers(10, len(t) - 10))
        t, data = np.insert(t, i, t[i - 1]), np.insert(data, i, data[i - 1] + 1e-3, axis=0)
        tp = None if tp is None else np.insert(tp, i, tp[i - 1])
    data = np.asfortranarray(data)
    for _ in range(nans):
        data[int(rng.integers(0, len(t))), int(rng.integers(0, 6))] = np.nan
    if back:
        i = int(rng.integers(len(t) // 2, len(t) - 10))
        t = t.copy()
        t[i] = t[i - 2]
    if rail is not None:
        j, i = rail
        data[i:i + 4, j] = np.nanmax(data[:, j])
    return t, data, tp


@pytest.mark.parametrize("seed", range(12))
def test_the_chunked_checks_find_what_prepare_finds(seed):
    rng = np.random.default_rng(100 + seed)
    rate = [100.0, 200.0, 400.0, 1000.0][seed % 4]
    n = int(rng.integers(60_000, 160_000))
    t, data, tp = _base(n, rate, seed, quant=2e-3 if seed % 3 == 0 else None, line=37.0 if seed % 2 else None,
                        warm=seed % 4 == 1, layout="F" if seed % 5 else "C", temp=seed % 6 != 5)
    t, data, tp = _messy(t, data, tp, rng, gaps=int(rng.integers(0, 8)), big_gap=seed % 4 == 2,
                         dups=int(rng.integers(0, 3)), conflicts=int(seed % 3 == 1), nans=int(rng.integers(0, 3)),
                         back=seed % 7 == 3, rail=(1, n // 2) if seed % 3 == 0 else None)
    if seed % 5 == 0:
        data = np.ascontiguousarray(data)
    rec = Recording(t, data, SIX, tp, "s", {})
    rows = int(rng.integers(7_000, 70_000))  # never a whole number of 1 s windows
    _same(rec, rows, trim_warmup=bool(seed % 2))
    if seed % 3 == 0:
        _same(rec, rows, channels="gy,az", full_scale={"gy": 4e-3})


def test_many_gaps_are_not_filled_and_few_samples_are_refused_alike():
    t, data, tp = _base(40_000, 200.0, 3)
    keep = np.ones(len(t), dtype=bool)
    keep[np.arange(100, 39_000, 40)] = False  # 2.5 % lost one by one: over FILL_FRACTION? no: 975 of 40000
    keep[np.arange(120, 39_000, 41)] = False  # now about 5 %: not filled, split at every gap
    _same(Recording(t[keep], data[keep], SIX, tp[keep], "s", {}), 5_000)
    _same(Recording(t[:200], data[:200], SIX, None, "s", {}), 64)
    tn = t.copy()
    tn[7] = np.nan
    _same(Recording(tn, data, SIX, None, "s", {}), 5_000)
    _same(Recording(np.full(3000, 5.0), data[:3000], SIX, None, "s", {}), 1000)


def test_one_channel_float32_and_the_stretch_in_input_rows():
    t, data, _ = _base(30_000, 100.0, 5)
    x = data[:, :1].astype(np.float32)
    _same(Recording(t, x, ("gx",), None, "s", {}), 4_321)
    rng = np.random.default_rng(9)
    t2, d2, tp2 = _messy(t, data, None, rng, gaps=3, dups=2, conflicts=0, nans=1)
    q = prepare_chunked(_chunked(Recording(t2, d2, SIX, None, "s", {}), 3_000))
    p = C.prepare(Recording(t2, d2, SIX, None, "s", {}))
    assert q.stretch == p.stretch and q.interpolated == p.interpolated > 0


# --------------------------------------------------------------------------- whole documents


def _strip(doc):
    doc = dict(doc)
    for k in ("created", "engine"):
        doc.pop(k, None)
    return doc


def _close(a, b, path=""):
    """Equal, floats within 1e-12 relative (the sums of squares add in another order)."""
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _close(a[k], b[k], f"{path}/{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert a == b or abs(a - b) <= 1e-12 * max(abs(a), abs(b)), (path, a, b)
    else:
        assert a == b, (path, a, b)


@pytest.fixture(scope="module")
def messy_recording():
    rng = np.random.default_rng(77)
    t, data, tp = _base(300_000, 200.0, 77, line=23.0, warm=True)
    t, data, tp = _messy(t, data, tp, rng, gaps=6, dups=1, conflicts=0, nans=0)
    data[len(t) - 5000, 2] = np.nan  # near the end: the stretch keeps the warm-up at its start
    return Recording(t, data, SIX, tp, "", {})


@pytest.mark.parametrize("how", ["imunoise-parquet", "pandas-parquet", "npy", "npy-float32-units", "npy-structured",
                                 "npy-structured-ns", "csv", "generic-csv", "generic-csv-options"])
def test_analyze_path_gives_the_same_document_down_both_paths(messy_recording, tmp_path, monkeypatch, how):
    from imunoise.analysis import io
    from imunoise.analysis.io import chunks
    from imunoise.analysis.pipeline import analyze_path

    monkeypatch.setattr(chunks, "NPY_BLOCK_ROWS", 1 << 16)  # several blocks of a .npy (each converted alone)

    rec = messy_recording
    ropts, fmt = None, None
    if how == "generic-csv":  # ns integers, the unit from the median step; deg/s and g from the names; ";"
        from imunoise.analysis.io import genericcsv

        path = tmp_path / "g.csv"
        genericcsv.write(rec, path, columns={"t": "timestamp"}, time_unit="ns", gyro_unit="deg/s",
                         accel_unit="g", delimiter=";")
    elif how == "generic-csv-options":  # names the reader does not know, a column map and units as options
        from imunoise.analysis.io import genericcsv

        path = tmp_path / "o.csv"
        names = {"t": "clock", "gx": "W1", "gy": "W2", "gz": "W3", "ax": "F1", "ay": "F2", "az": "F3",
                 "temp": "board"}
        genericcsv.write(rec, path, columns=names, time_unit="ms", gyro_unit="deg/s", accel_unit="mg")
        ropts = {"columns": ",".join(f"{k}={v}" for k, v in names.items()), "time_unit": "ms",
                 "gyro_unit": "deg/s", "accel_unit": "mg"}
        fmt = "generic-csv"  # (its names are no reader's: detection takes it for imunoise CSV)
    elif how == "npy-float32-units":  # converted a block at a time: float32, deg/s, g, ms (times from 5e5 ms)
        path = tmp_path / "f.npy"
        arr = np.column_stack([(rec.t - rec.t[0]) * 1e3 + 5e5, np.degrees(rec.data[:, :3]), rec.data[:, 3:] / 9.80665,
                               rec.temp])
        np.save(path, arr.astype(np.float32))
        ropts = {"gyro_unit": "deg/s", "accel_unit": "g", "time_unit": "ms"}
    elif how == "npy-structured":  # fields by name, a block at a time: units in two names, float32, t in ms
        path = tmp_path / "s.npy"
        arr = np.empty(len(rec), dtype=[("t", "f8"), ("gyro_dps", "f4", (3,)), ("accel_g", "f4", (3,)), ("temp", "f4")])
        arr["t"] = (rec.t - rec.t[0]) * 1e3 + 5e5
        arr["gyro_dps"] = np.degrees(rec.data[:, :3])
        arr["accel_g"] = rec.data[:, 3:] / 9.80665
        arr["temp"] = rec.temp
        np.save(path, arr)
        ropts = {"time_unit": "ms"}
    elif how == "npy-structured-ns":  # integer ns since an epoch: seconds from the file's first time
        path = tmp_path / "ns.npy"
        arr = np.empty(len(rec), dtype=[("t_ns", "i8")] + [(c, "f8") for c in SIX] + [("temp", "f8")])
        arr["t_ns"] = 1_700_000_000_000_000_000 + np.round((rec.t - rec.t[0]) * 1e9).astype(np.int64)
        for j, c in enumerate(SIX):
            arr[c] = rec.data[:, j]
        arr["temp"] = rec.temp
        np.save(path, arr)
    elif how == "imunoise-parquet":
        from imunoise.analysis.io import parquet

        path = tmp_path / "r.parquet"
        parquet.write(rec, path, row_group_size=70_001)
    elif how == "pandas-parquet":
        import pandas as pd

        path = tmp_path / "p.parquet"
        pd.DataFrame({"t": rec.t, **{c: rec.data[:, j] for j, c in enumerate(SIX)}, "temp": rec.temp}).to_parquet(
            path, row_group_size=65_536)
    else:
        path = tmp_path / f"r.{how}"
        io.write(rec, path, how)
    text = how.startswith(("csv", "generic"))
    if text:  # pieces of 1 MiB of text, so that there are several
        import imunoise.analysis.io._fastcsv as fc

        old, fc.PIECE_BYTES = fc.PIECE_BYTES, 1 << 20
    try:
        mem = analyze_path(str(path), fmt, trim_warmup=True, memory_limit="64G", read_options=ropts)
        blk = analyze_path(str(path), fmt, trim_warmup=True, memory_limit=1, read_options=ropts)
    finally:
        if text:
            fc.PIECE_BYTES = old
    assert mem["engine"]["path"] == "in_memory" and blk["engine"]["path"] == "chunked"
    assert "over the limit" in blk["engine"]["reason"]
    codes = {c["code"] for c in mem["checks"]} | {c["code"] for ch in mem["channels"].values() for c in ch["checks"]}
    assert {"gaps_filled", "duplicates", "nan", "warmup", "warmup_trimmed", "periodic", "temperature"} <= codes
    _close(_strip(blk), _strip(mem))


@pytest.mark.parametrize("fmt", ["parquet", "npy", "npy-float32", "npy-structured", "csv"])
def test_a_recording_over_the_limit_runs_in_bounded_memory(tmp_path, fmt):
    """Peak RSS of the chunked path does not grow with the recording: six times the rows (240 MB
    more samples; for CSV four times, 300 MB more text), the same peak within 50 MB (the
    allocator's own scatter, ~20 MB, measured from 1e6 to 1.2e7 rows), where the in-memory
    analysis's grows by the samples' size. The peak is VmHWM, which counts the pages of a mapped
    file once read: the .npy and CSV readers map their file, and a map read block by block would
    end with the whole file resident unless its pages are dropped as it goes."""
    import json
    import subprocess
    import sys

    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.analysis import io

    rng = np.random.default_rng(1)
    paths = {}
    big = 4_000_000 if fmt == "csv" else 6_000_000
    for n in (1_000_000, big):
        cols = {"t": np.arange(n) / 1000.0}
        for j, c in enumerate(SIX):
            cols[c] = rng.normal(size=n) * 1e-3 + (9.81 if c == "az" else 0.0)
        paths[n] = tmp_path / f"r{n}.{fmt.split('-')[0]}"
        if fmt == "parquet":
            pq.write_table(pa.table(cols), paths[n], row_group_size=1 << 18)
        elif fmt == "npy-float32":  # converted to float64 a block at a time, not as a copy of the file
            np.save(paths[n], np.column_stack([cols["t"]] + [cols[c] for c in SIX]).astype(np.float32))
        elif fmt == "npy-structured":  # fields by name, each block's made a recording alone
            arr = np.empty(n, dtype=[(k, "f8") for k in cols])
            for k, v in cols.items():
                arr[k] = v
            np.save(paths[n], arr)
        else:
            io.write(Recording(cols["t"], np.column_stack([cols[c] for c in SIX]), SIX), paths[n], fmt)
    # VmHWM, this process image's own peak (ru_maxrss keeps the forking parent's across exec)
    code = ("import json, sys\n"
            "def peak():\n"
            "    for line in open('/proc/self/status'):\n"
            "        if line.startswith('VmHWM:'):\n"
            "            return int(line.split()[1]) * 1024\n"
            "from imunoise.analysis.pipeline import analyze_path\n"
            "from imunoise.analysis.deviation import stream\n"
            "from imunoise.analysis.noise import chunked\n"
            # the engine's buffers (fixed, ~0.4 GB at their defaults, reached from 5e6 rows up) made
            # small, so that recordings of a test's size are past them
            "stream.WINDOW, stream.LONG_WINDOW, chunked.BLOCK_ROWS = 1 << 16, 1 << 16, 1 << 16\n"
            "from imunoise.analysis.io import chunks\n"  # and the readers' blocks
            "chunks.NPY_BLOCK_ROWS, chunks.CSV_PIECE_BYTES = 1 << 16, 4 << 20\n"
            "d = analyze_path(sys.argv[1], memory_limit=sys.argv[2])\n"
            "print(json.dumps({'path': d['engine']['path'], 'samples': d['samples'],"
            " 'peak': peak()}))\n")

    def run(path, limit):
        out = subprocess.run([sys.executable, "-c", code, str(path), limit], capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout.strip().splitlines()[-1])

    small, large = run(paths[1_000_000], "1M"), run(paths[big], "1M")
    assert small["path"] == large["path"] == "chunked" and large["samples"] == big
    assert large["peak"] - small["peak"] < 50e6, (small, large)
    from imunoise.analysis.budget import CHUNKED_BYTES

    assert large["peak"] < CHUNKED_BYTES, (small, large)
    if fmt == "parquet":  # the in-memory path, for contrast (the same for every format)
        mem = run(paths[big], "64G")
        mem_small = run(paths[1_000_000], "64G")
        assert mem["path"] == "in_memory" and mem["peak"] - mem_small["peak"] > 240e6, (mem_small, mem)


def test_a_generic_csv_whose_integer_times_turn_decimal_is_refused_in_blocks_with_the_line(tmp_path):
    """The whole-file reader parses such a time column again as floats; the blocks cannot go back,
    and say so (where, and what to do) instead of mixing integer and decimal times."""
    from imunoise.analysis.errors import InputError
    from imunoise.analysis.io.chunks import open_chunks
    import imunoise.analysis.io._fastcsv as fc

    n = 300_000  # the decimal past the rows read first for the time's unit (100 001)
    rng = np.random.default_rng(3)
    rows = [f"{k * 5},{a:.6f},{b:.6f},{c:.6f}" for k, (a, b, c) in enumerate(rng.normal(size=(n, 3)) * 1e-3)]
    rows[250_000] = "1250000.5," + rows[250_000].split(",", 1)[1]
    path = tmp_path / "mixed.csv"
    path.write_text("time_ms,gyro_x,gyro_y,gyro_z\n" + "\n".join(rows) + "\n")
    from imunoise.analysis import io

    whole = io.read(path)  # floats after all, silently right
    assert whole.meta["format"] == "generic-csv" and whole.t[250_000] == pytest.approx(1250.0005)
    old, fc.PIECE_BYTES = fc.PIECE_BYTES, 1 << 18  # the decimal far past the first piece
    try:
        c = open_chunks(path)
        with pytest.raises(InputError) as e:
            list(c())
    finally:
        fc.PIECE_BYTES = old
    assert e.value.line == 250_002 and "integers in its first rows" in str(e.value) and "--memory-limit" in str(e.value)
    # no number at all there: what the whole-file reader says of it, not that advice
    for cell, said in (("abc", "text in a number: 'abc'"), ("", "time is not a finite number")):
        rows[250_000] = cell + "," + rows[250_000].split(",", 1)[1]
        path.write_text("time_ms,gyro_x,gyro_y,gyro_z\n" + "\n".join(rows) + "\n")
        with pytest.raises(InputError) as whole:
            io.read(path)
        old, fc.PIECE_BYTES = fc.PIECE_BYTES, 1 << 18
        try:
            with pytest.raises(InputError) as blocks:
                list(open_chunks(path)())
        finally:
            fc.PIECE_BYTES = old
        assert str(blocks.value) == str(whole.value) and said in str(whole.value)


def _run_dir(root, rec, files: int, *, overlap=False, temp=None):
    """A run directory as the recorder leaves it: the manifest and ``files`` data files in
    order, the temperature reported now and then (NaN between), as the acquisition writes it
    (or ``temp``, and six channels from those of ``rec``)."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.analysis.io.rundir import chunk_name

    run = root / "run"
    (run / "data").mkdir(parents=True)
    (run / "manifest.json").write_text(json.dumps({"schema": "imunoise.run/1", "device": {"name": "sim"},
                                                   "run_id": "r1", "counters": {"frames_ok": len(rec)}}))
    n = len(rec)
    if temp is None:
        temp = np.full(n, np.nan)
        temp[::997] = 25.0 + 0.01 * np.arange(len(temp[::997]))  # a reading now and then
        temp[: n // 7] = np.nan  # none at first
    data = rec.data if rec.data.shape[1] == 6 else np.column_stack([rec.data[:, j % rec.data.shape[1]]
                                                                   for j in range(6)])
    edges = np.linspace(0, n, files + 1).astype(int)
    for k in range(files):
        a, b = edges[k], edges[k + 1]
        if overlap and k == files - 1:
            a -= 10
        cols = {"t": rec.t[a:b] - rec.t[0], **{c: data[a:b, j] for j, c in enumerate(SIX)}, "temp": temp[a:b],
                "segment": np.zeros(b - a, dtype=np.int32)}
        pq.write_table(pa.table(cols), run / "data" / chunk_name(10 * k, 10 * k + 9), row_group_size=50_000)
    return run


def test_a_run_directory_in_blocks_gives_the_document_of_the_run_read_whole(tmp_path):
    from imunoise.analysis.pipeline import analyze_path

    rng = np.random.default_rng(78)
    t, data, _ = _base(300_000, 200.0, 78, line=23.0, warm=True)
    t, data, _ = _messy(t, data, None, rng, gaps=6, dups=0, conflicts=0, nans=0)  # a recorder's run: gaps
    data[len(t) - 5000, 2] = np.nan
    rec = Recording(t, data, SIX, None, "", {})
    run = _run_dir(tmp_path, rec, 4)
    mem = analyze_path(str(run), memory_limit="64G")
    blk = analyze_path(str(run), memory_limit=1)
    assert mem["engine"]["path"] == "in_memory" and blk["engine"]["path"] == "chunked"
    assert any(c["code"] == "temperature" for c in mem["checks"]) and mem["run"]["run_id"] == "r1"
    _close(_strip(blk), _strip(mem))


@pytest.mark.parametrize("case", ["overlap", "repeated", "segments"])
def test_a_run_whose_times_repeat_or_files_overlap_is_analysed_in_blocks(messy_recording, tmp_path, case):
    """The reader sorts such a run and drops rows written twice; in blocks, a merge of its files
    gives the same rows in the same order (analysis/io/_chunks_run.py): the same document."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.analysis.pipeline import analyze_path

    ropts = None
    if case == "overlap":  # the last file starts 10 rows before the one before it ends
        run = _run_dir(tmp_path, messy_recording, 3, overlap=True)
    elif case == "repeated":  # a sample written twice and a time repeated with other values
        run = _run_dir(tmp_path, messy_recording, 3)
    else:  # two daemon sessions, the second's rows in a file of their own, one of them asked for
        run = _run_dir(tmp_path, messy_recording, 4, overlap=True)
        f = sorted((run / "data").iterdir())[-1]
        tab = pq.read_table(f)
        seg = np.ones(tab.num_rows, dtype=np.int32)
        seg[: tab.num_rows // 2] = 0
        pq.write_table(tab.set_column(tab.schema.get_field_index("segment"), "segment", pa.array(seg)), f,
                       row_group_size=50_000)
        ropts = {"segments": "0"}
    mem = analyze_path(str(run), memory_limit="64G", read_options=ropts)
    blk = analyze_path(str(run), memory_limit=1, read_options=ropts)
    assert mem["engine"]["path"] == "in_memory" and blk["engine"]["path"] == "chunked", blk["engine"]
    assert mem["samples"] == blk["samples"]
    written = sum(pq.read_metadata(f).num_rows for f in (run / "data").iterdir())
    assert mem["samples"] < written  # rows written twice dropped (or another segment's left out)
    _close(_strip(blk), _strip(mem))


def _random_run(root, seed):
    """A run of 3-6 data files with what a merge must get right: files overlapping the one before
    (their shared rows written twice), times repeated with other values or the same, NaN samples,
    few distinct values (ties in every column), a sparse temperature, two segments."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.analysis.io.rundir import chunk_name

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2000, 6000))
    t = np.arange(n) * 0.005
    data = rng.integers(0, 3, size=(n, 6)) * 0.1
    data[rng.integers(0, n, 5), rng.integers(0, 6, 5)] = np.nan
    temp = np.full(n, np.nan)
    temp[rng.integers(0, n, 12)] = rng.normal(25.0, 1.0, 12)
    seg = (np.arange(n) > n // 2).astype(np.int32)
    rep = np.sort(rng.integers(1, n, 300))  # a time repeated: values copied or not
    copy = rng.random(300) < 0.5
    t = np.insert(t, rep, t[rep - 1])
    extra = np.where(copy[:, None], data[rep - 1], rng.integers(0, 3, size=(300, 6)) * 0.1)
    data, temp, seg = np.insert(data, rep, extra, axis=0), np.insert(temp, rep, np.nan), np.insert(seg, rep, seg[rep - 1])
    run = root / f"run{seed}"
    (run / "data").mkdir(parents=True)
    (run / "manifest.json").write_text(json.dumps({"schema": "imunoise.run/1", "run_id": str(seed)}))
    k = int(rng.integers(3, 7))
    edges = np.sort(rng.choice(np.arange(100, len(t) - 100), size=k - 1, replace=False))
    edges = np.concatenate([[0], edges, [len(t)]])
    while t[edges[-2]] == t[edges[-2] - 1]:  # the last file starts at a time of its own
        edges[-2] += 1
    for i in range(k):
        a, b = int(edges[i]), int(edges[i + 1])
        if 0 < i < k - 1 and rng.random() < 0.6:  # (the last file never: a place a part can start from)
            a -= int(rng.integers(1, 300))  # overlaps the file before: those rows written twice
        cols = {"t": t[a:b], **{c: data[a:b, j] for j, c in enumerate(SIX)}, "segment": seg[a:b]}
        if rng.random() < 0.8:
            cols["temp"] = temp[a:b]
        pq.write_table(pa.table(cols), run / "data" / chunk_name(10 * i, 10 * i + 9),
                       row_group_size=int(rng.integers(200, 2000)))
    return run


@pytest.mark.parametrize("seed", range(16))
def test_a_run_merged_in_blocks_is_the_run_the_reader_sorts(tmp_path, monkeypatch, seed):
    """Block by block, the rows rundir.read gives (sorted, rows written twice dropped, the
    temperature interpolated), exactly, for batches much smaller than the files."""
    from imunoise.analysis.io import rundir
    from imunoise.analysis.io.chunks import open_chunks

    monkeypatch.setattr(rundir, "BATCH_ROWS", 128 + 37 * seed)  # both readers' batches
    run = _random_run(tmp_path, seed)
    skipped = []
    for segments in (None, "1", "0,1"):
        whole = rundir.read(run, segments=segments)
        c = open_chunks(run, "rundir", segments=segments)
        blocks = list(c())
        assert c.rows == len(whole) == sum(len(b) for b in blocks)
        np.testing.assert_array_equal(np.concatenate([b.t for b in blocks]), whole.t)
        np.testing.assert_array_equal(np.concatenate([b.data for b in blocks]), whole.data)
        if whole.temp is None:
            assert all(b.temp is None for b in blocks)
        else:
            np.testing.assert_array_equal(np.concatenate([b.temp for b in blocks]), whole.temp)
        assert blocks[0].meta.get("reordered") == whole.meta.get("reordered") is True
        for row in (0, len(whole) // 3, len(whole) // 2, len(whole) - 1):  # a part: from a place where
            part = list(c.starting_at(row))  # nothing was pending at or before it, the rest as from the start
            first = part[0][0]
            assert first <= row < first + sum(len(b) for _, b in part) == len(whole)
            assert [p for p, _ in part] == list(np.cumsum([first] + [len(b) for _, b in part[:-1]]))
            np.testing.assert_array_equal(np.concatenate([b.t for _, b in part]), whole.t[first:])
            np.testing.assert_array_equal(np.concatenate([b.data for _, b in part]), whole.data[first:])
            if whole.temp is not None:
                np.testing.assert_array_equal(np.concatenate([b.temp for _, b in part]), whole.temp[first:])
            skipped.append(first > 0)
    assert any(skipped)  # some of these runs' parts start past their first row (a file boundary no file crosses)


def test_a_merged_run_holds_a_batch_per_file_it_needs_open(tmp_path, monkeypatch):
    """A file that spans the run (written last, a row in each other file's span) is open beside
    one other at a time: the merge's memory does not grow with the files it spans."""
    import json
    import tracemalloc

    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.analysis.io import rundir
    from imunoise.analysis.io.chunks import open_chunks
    from imunoise.analysis.io.rundir import chunk_name

    batch = 1 << 12
    monkeypatch.setattr(rundir, "BATCH_ROWS", batch)
    rng = np.random.default_rng(4)
    peaks = {}
    for files in (5, 40):
        per = 4 * batch
        t = np.arange(files * per) * 0.001
        data = rng.normal(size=(len(t), 6))
        run = tmp_path / f"run{files}"
        (run / "data").mkdir(parents=True)
        (run / "manifest.json").write_text(json.dumps({"schema": "imunoise.run/1"}))
        spans = [slice(i * per, (i + 1) * per) for i in range(files)] + [slice(None, None, per)]
        for k, sl in enumerate(spans):
            pq.write_table(pa.table({"t": t[sl], **{c: data[sl, j] for j, c in enumerate(SIX)}}),
                           run / "data" / chunk_name(10 * k, 10 * k + 9), row_group_size=batch)
        c = open_chunks(run, "rundir")
        tracemalloc.start()
        assert sum(len(b) for b in c()) == len(t)  # the spanning file's rows are written twice: dropped
        peaks[files] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    assert peaks[40] < 1.5 * peaks[5], peaks  # (a batch is 0.26 MB; opened in the files' order, 40 files took 13 MB)


def test_a_run_with_a_time_that_is_not_finite_is_refused_as_the_reader_refuses_it(messy_recording, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.analysis.pipeline import analyze_path

    for where, value in ((-1, np.inf), (0, -np.inf), (500, np.nan)):
        run = _run_dir(tmp_path / f"r{where}{value}", messy_recording, 2)
        f = sorted((run / "data").iterdir())[1 if where == -1 else 0]
        tab = pq.read_table(f)
        t = tab.column("t").to_numpy().copy()
        t[where] = value
        pq.write_table(tab.set_column(0, "t", pa.array(t)), f)
        with pytest.raises(ImunoiseError) as mem:
            analyze_path(str(run), memory_limit="64G")
        with pytest.raises(ImunoiseError) as blk:
            analyze_path(str(run), memory_limit=1)
        assert str(blk.value) == str(mem.value) and "time is not a finite number" in str(mem.value)


@pytest.mark.parametrize("column", ["gx", "t"])
def test_a_run_with_a_damaged_data_file_is_analysed_as_the_reader_reads_it(tmp_path, column):
    """A page that does not decode (its footer intact): the reader keeps the file's batches before
    it and lists the file. In blocks, a damaged time is met by the first read, a damaged channel
    only in the analysis, which then starts again with that file read as far (_chunks_run.Damaged)."""
    import pyarrow.parquet as pq

    from imunoise.analysis.io import rundir
    from imunoise.analysis.pipeline import analyze_path

    rng = np.random.default_rng(79)
    t, data, _ = _base(300_000, 200.0, 79, line=23.0)
    t, data, _ = _messy(t, data, None, rng, gaps=6, dups=0, conflicts=0, nans=0)  # times increase throughout
    rec = Recording(t, data, SIX, None, "", {})
    run = _run_dir(tmp_path, rec, 3)
    for f in sorted((run / "data").iterdir()):  # compressed pages, so that damage shows
        pq.write_table(pq.read_table(f), f, compression="snappy", row_group_size=20_000)
    f = sorted((run / "data").iterdir())[1]
    md = pq.read_metadata(f)
    col = md.row_group(3).column(md.schema.to_arrow_schema().names.index(column))
    raw = bytearray(f.read_bytes())
    raw[col.data_page_offset + 40:col.data_page_offset + 240] = bytes(200)
    f.write_bytes(bytes(raw))
    whole = rundir.read(run)
    assert [s["file"] for s in whole.meta["skipped_files"]] == [f.name]
    old = rundir.BATCH_ROWS
    try:
        rundir.BATCH_ROWS = 1 << 14  # several batches of the file decode before the damage (both readers')
        mem = analyze_path(str(run), memory_limit="64G")
        blk = analyze_path(str(run), memory_limit=1)
    finally:
        rundir.BATCH_ROWS = old
    assert mem["engine"]["path"] == "in_memory" and blk["engine"]["path"] == "chunked"
    assert mem["samples"] == blk["samples"] < len(rec)
    _close(_strip(blk), _strip(mem))


def test_a_run_read_in_blocks_says_when_it_is_read_whole(messy_recording, tmp_path):
    """What the blocks cannot give as the reader does: host_time (arrays in meta), and a data file
    whose times go back within it (the merge takes each file in order)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.analysis.pipeline import analyze_path

    run = _run_dir(tmp_path, messy_recording, 3)
    doc = analyze_path(str(run), memory_limit=1, read_options={"host_time": True})
    assert doc["engine"]["path"] == "in_memory" and "host_time" in doc["engine"]["reason"]
    f = sorted((run / "data").iterdir())[1]
    tab = pq.read_table(f)
    t = tab.column("t").to_numpy().copy()
    t[100], t[101] = t[101], t[100]
    pq.write_table(tab.set_column(0, "t", pa.array(t)), f)
    doc = analyze_path(str(run), memory_limit=1)
    assert doc["engine"]["path"] == "in_memory" and "go back within it" in doc["engine"]["reason"]


def test_a_large_run_directory_is_described_from_its_footers(tmp_path):
    """What the service reads back when a recording ends (describe): a run over FULL_READ_BYTES
    from its files' footers and the first and last row groups' times, as the full read says."""
    from imunoise.analysis.io._describe import describe

    t, data, _ = _base(300_000, 200.0, 5)
    run = _run_dir(tmp_path, Recording(t, data, SIX, None, "", {}), 4)
    full = describe(run, "rundir")
    parts = describe(run, "rundir", full_read_bytes=1000)
    assert full["validated"] == "all" and parts["validated"] == "footers, first and last row groups"
    assert parts["samples"] == full["samples"] == 300_000 and parts["channels"] == full["channels"]
    assert parts["rate_hz"] == pytest.approx(full["rate_hz"], rel=1e-9)
    assert parts["duration_s"] == pytest.approx(full["duration_s"], rel=1e-9)


# --------------------------------------------------------------------------- by temperature


@pytest.mark.parametrize("bins,repeat,fmt", [("auto", False, "parquet"), ("4", False, "parquet"),
                                             ("auto", True, "parquet"), ("auto", False, "csv"),
                                             ("auto", False, "rundir"), ("auto", False, "rundir-overlap")])
def test_the_analysis_by_temperature_in_blocks_gives_the_document_read_whole(tmp_path, bins, repeat, fmt):
    """A chamber run (steps and ramps; for bins=4, the ramps' bins; times repeated, each with its
    own reading, where the compensated run's interpolation gives the sample before its
    neighbour's) with gaps in its temperature column, as Parquet in small row groups: the thermal
    document down the in-memory path, in blocks with each segment's rows read into memory (those
    equal bit for bit but for the compensated run, analysed in blocks), and in blocks throughout
    (a limit no segment fits)."""
    from imunoise.analysis import budget, thermal
    from imunoise.analysis.io import parquet
    from imunoise.analysis.pipeline import analyze_path
    from tests.noise.test_thermal import chamber

    rec = chamber(4, plateau_s=1500.0, ramp_s=600.0, steps=(0.0, 25.0, 50.0, 70.0))
    temp = rec.temp.copy()
    temp[:3] = np.nan  # before the first reading: np.interp holds the first
    t = rec.t.copy()
    if repeat:  # and no other gap: the blocks without one must be interpolated all the same
        t[100_001:300_000:5000] = t[100_000:299_999:5000]
    else:
        temp[70_000:70_500] = np.nan  # straddling a row group's end (2^16)
        temp[-2:] = np.nan
    rec = Recording(t, rec.data, rec.channels, temp, "", {})
    path = tmp_path / f"chamber.{fmt}"
    if fmt.startswith("rundir"):  # what imunoise acquire leaves, in five data files (the last overlapping
        path = _run_dir(tmp_path, rec, 5, temp=temp, overlap=fmt.endswith("overlap"))  # the one before: merged)
    elif fmt == "csv":  # in pieces of 1 MiB of text: segments start at their pieces
        from imunoise.analysis import io
        import imunoise.analysis.io._fastcsv as fc

        io.write(rec, path, "csv")
        old, fc.PIECE_BYTES = fc.PIECE_BYTES, 1 << 20
    else:
        parquet.write(rec, path, row_group_size=1 << (14 if repeat else 16))
    opts = thermal.options_from(bins=bins, min_plateau_s=900.0)
    try:
        mem = analyze_path(str(path), by_temperature=opts, memory_limit="64G")
        fits = int(budget.in_memory_bytes(len(rec), 6 if fmt.startswith("rundir") else 2) // 2)  # the run does not fit,
        # a segment does
        part = analyze_path(str(path), by_temperature=opts, memory_limit=fits)
        blk = analyze_path(str(path), by_temperature=opts, memory_limit=1)
    finally:
        if fmt == "csv":
            fc.PIECE_BYTES = old
    assert mem["schema"] == "imunoise.thermal/1" and len(mem["segments"]) >= 3
    assert mem["engine"]["path"] == "in_memory" and part["engine"]["path"] == blk["engine"]["path"] == "chunked"
    a, b = _strip(mem), _strip(part)
    for k in ("profile", "segmentation", "duration_s", "rate_hz", "source"):
        assert a[k] == b[k], k
    for sa, sb in zip(a["segments"], b["segments"]):  # the segments' own analyses, bit for bit (their
        for c in sa["channels"]:  # means' intervals take the compensated run's B and K, within 1e-12)
            assert {k: v for k, v in sa["channels"][c].items() if k != "mean"} == \
                {k: v for k, v in sb["channels"][c].items() if k != "mean"}
    _close(b, a)
    _close(_strip(blk), a)
    assert mem["compensated"] is not None


def test_seconds_in_blocks_are_the_seconds_of_the_whole_run():
    """thermal_blocks.seconds against thermal._per_second, blocks that split seconds anywhere."""
    from imunoise.analysis import thermal
    from imunoise.analysis.thermal_blocks import seconds

    rng = np.random.default_rng(5)
    n = 20_000
    t = np.cumsum(rng.uniform(0.005, 0.015, n)) + 1000.3
    t[5000:5003] = t[5000]  # repeated times
    tp = 20 + np.cumsum(rng.normal(0, 0.01, n))
    tp[rng.random(n) < 0.2] = np.nan
    tp[9000:9400] = np.nan  # whole seconds without a reading: dropped
    rec = Recording(t, np.zeros((n, 1)), ("gx",), tp, "", {})
    for rows in (1, 7, 333, 4096, n):
        sec = seconds(_chunked(rec, rows), "x")
        ts, T, idx = thermal._per_second(t, tp)
        np.testing.assert_array_equal(sec.ts, ts)
        np.testing.assert_array_equal(sec.T, T)
        np.testing.assert_array_equal(sec.idx, idx)
        assert sec.n == n and sec.t_at(0) == t[0] and sec.t_at(n - 1) == t[-1]
        for i in idx[1:]:
            assert sec.t_at(int(i)) == t[i] and sec.t_at(int(i) - 1) == t[i - 1]


@pytest.mark.parametrize("fmt", ["parquet", "npy", "csv", "generic-csv", "rundir"])
def test_a_part_of_a_recording_starts_at_its_block(tmp_path, fmt):
    """Chunked.starting_at: the blocks from the one that holds the row (Parquet's row groups, .npy's
    slices, a CSV's pieces once a read from its start has found them), numbered with their first
    rows: the same blocks as a whole read."""
    from imunoise.analysis import io
    from imunoise.analysis.io import chunks, genericcsv, parquet
    import imunoise.analysis.io._fastcsv as fc

    t = _base(50_000, 100.0, 3)[0]
    data = np.random.default_rng(3).normal(size=(50_000, 6))
    r = Recording(t, data, SIX, None, "", {})
    path = tmp_path / ("r.csv" if fmt == "generic-csv" else f"r.{fmt}")
    if fmt == "parquet":
        parquet.write(r, path, row_group_size=7_000)
    elif fmt == "rundir":
        path = _run_dir(tmp_path, r, 7)
    elif fmt == "generic-csv":
        genericcsv.write(r, path, time_unit="ms")
    else:
        io.write(r, path, fmt)
    old, fc.PIECE_BYTES = fc.PIECE_BYTES, 1 << 18  # several pieces of text
    try:
        c = chunks.open_chunks(path, rows=6_000)
        first = list(c.starting_at(30_000))  # before any whole read: a CSV starts at its first piece
        whole, pos = [], 0
        for b in c():
            whole.append((pos, b))
            pos += len(b.t)
        assert len(whole) > 4
        if fmt.endswith("csv"):
            assert [p0 for p0, _ in first] == [p0 for p0, _ in whole]
        for row in (0, 1, 6_999, 7_000, 12_345, 49_999):
            got = list(c.starting_at(row))
            k = max(i for i, (p0, _) in enumerate(whole) if p0 <= row)
            assert [p0 for p0, _ in got] == [p0 for p0, _ in whole[k:]]
            assert all(np.array_equal(a.data, b.data) and np.array_equal(a.t, b.t)
                       for (_, a), (_, b) in zip(got, whole[k:]))
            assert all(np.array_equal(a.temp, b.temp, equal_nan=True) for (_, a), (_, b) in zip(got, whole[k:])
                       if a.temp is not None or b.temp is not None)
            assert all(a.meta == b.meta for (_, a), (_, b) in zip(got, whole[k:]))
    finally:
        fc.PIECE_BYTES = old


@pytest.mark.parametrize("bad", ["nan", "back"])
def test_a_structured_npy_with_bad_times_is_refused_in_blocks_as_whole(tmp_path, monkeypatch, bad):
    """Float t_ns with a NaN, or a time going back, far into a structured .npy: the blocks refuse
    it with the whole-file reader's own words (the sample numbers of the whole file)."""
    from imunoise.analysis.errors import InputError
    from imunoise.analysis.io import chunks, npy

    monkeypatch.setattr(chunks, "NPY_BLOCK_ROWS", 1 << 12)
    n = 50_000
    arr = np.zeros(n, dtype=[("t_ns", "f8")] + [(c, "f4") for c in SIX])
    arr["t_ns"] = 1e12 + np.arange(n) * 5e6
    if bad == "nan":
        arr["t_ns"][40_001] = np.nan
    else:
        arr["t_ns"][40_001] = arr["t_ns"][39_990]
    path = tmp_path / "bad.npy"
    np.save(path, arr)
    with pytest.raises(InputError) as whole:
        npy.read(path)
    with pytest.raises(InputError) as blocks:
        list(chunks.open_chunks(path, "npy")())
    assert str(blocks.value) == str(whole.value)
    assert "40001" in str(whole.value) or "40 001" in str(whole.value), str(whole.value)
