"""Files read in blocks (analysis/io/chunks.py) feed the chunked ADEV (issue #23): the blocks joined
are what the reader gives for the whole file, and the ADEV from them equals the batch one, on
Parquet as imunoise and as pandas (Snappy) write it and on .npy."""

from __future__ import annotations

import numpy as np
import pytest

from imunoise.analysis import io, oadev
from imunoise.analysis.deviation.stream import stream_oadev
from imunoise.analysis.errors import InputError
from imunoise.analysis.io.chunks import open_chunks
from imunoise.analysis.simulate import static_recording


@pytest.fixture(scope="module")
def rec():
    return static_recording(1800, 100.0, "bmi088", seed=4, temperature={"start": 20, "end": 30, "tau_s": 600})


def _write(rec, path, how):
    if how == "imunoise":
        from imunoise.analysis.io import parquet
        parquet.write(rec, path, row_group_size=40_000)
    elif how == "pandas":
        import pandas as pd
        df = pd.DataFrame({"t": rec.t, **{c: rec.data[:, j] for j, c in enumerate(rec.channels)}, "temp": rec.temp})
        df.to_parquet(path, row_group_size=50_000)  # Snappy, pyarrow's defaults otherwise
    elif how == "csv":
        io.write(rec, path, "csv")
    else:
        io.write(rec, path, "npy")
    return path


@pytest.mark.parametrize("how,name", [("imunoise", "r.parquet"), ("pandas", "p.parquet"), ("npy", "r.npy"),
                                      ("csv", "r.csv")])
def test_blocks_join_to_the_whole_file_and_give_the_batch_adev(rec, tmp_path, how, name):
    path = _write(rec, tmp_path / name, how)
    whole = io.read(path)
    ch = open_chunks(path, rows=33_333)
    if how == "csv":  # pieces of 64 MiB of text: smaller ones here, so that there are several
        import imunoise.analysis.io._fastcsv as fc
        old, fc.PIECE_BYTES = fc.PIECE_BYTES, 1 << 20
        try:
            blocks = list(ch())
        finally:
            fc.PIECE_BYTES = old
    else:
        blocks = list(ch())
    assert len(blocks) > 2 and ch.rows in (len(whole), -1) and ch.channels == whole.channels
    np.testing.assert_array_equal(np.concatenate([b.t for b in blocks]), whole.t)
    np.testing.assert_array_equal(np.concatenate([b.data for b in blocks]), whole.data)
    np.testing.assert_array_equal(np.concatenate([b.temp for b in blocks]), whole.temp)
    ref = oadev(np.asfortranarray(whole.data), 100.0, "freq", "octave")
    got = stream_oadev(ch.samples(), 100.0, "octave", window=1 << 14)
    assert np.max(np.abs(got.dev / ref.dev - 1)) < 1e-12
    assert np.array_equal(got.alpha, ref.alpha) and np.array_equal(got.edf, ref.edf) and np.array_equal(got.n, ref.n)


def test_a_format_not_chunked_says_so(rec, tmp_path):
    path = tmp_path / "r.npz"
    io.write(rec, path, "npz")
    with pytest.raises(InputError, match="not supported yet"):
        open_chunks(path)


def test_csv_pieces_check_the_time_across_them(rec, tmp_path):
    """Time going backwards where one piece ends and the next begins is refused with its line."""
    import imunoise.analysis.io._fastcsv as fc

    path = tmp_path / "back.csv"
    io.write(rec, path, "csv")
    lines = path.read_text().splitlines()
    k = len(lines) // 2
    lines[k] = "0.5" + lines[k][lines[k].index(","):]  # a time far earlier than its neighbours
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="backwards") as whole:
        io.read(path)
    old, fc.PIECE_BYTES = fc.PIECE_BYTES, 1 << 20
    try:
        with pytest.raises(InputError, match="backwards") as e:
            list(open_chunks(path)())
    finally:
        fc.PIECE_BYTES = old
    assert str(e.value) == str(whole.value)
