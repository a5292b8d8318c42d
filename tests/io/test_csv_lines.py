"""The line an error names in a CSV file is the file's line, past blank lines too.

Arrow's parser skips blank lines, so a row's number and its line part after the first one; a bad
time (backwards, not a number) is found by row, and its line is looked up in the file
(``_fastcsv.data_lines``). Whole-file reads and reads in blocks (pieces small enough that the
fault is several pieces in) name the same line.
"""

from __future__ import annotations

import numpy as np
import pytest

from imunoise.analysis import io
from imunoise.analysis.errors import InputError
from imunoise.analysis.io._fastcsv import _data_line

FORMATS = {
    "csv": ("t,gx,gy,gz,ax,ay,az", lambda k: f"{k * 0.005:.3f},0.001,0.002,0.003,0.1,0.2,9.8", "nan,0,0,0,0,0,9.8"),
    "generic-csv": ("time_s,gyro_x,gyro_y,gyro_z", lambda k: f"{k * 0.005:.3f},0.001,0.002,0.003", "nan,0,0,0"),
    "euroc": ("#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
              "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]",
              lambda k: f"{1_000_000 + 5_000_000 * k},0.001,0.002,0.003,0.1,0.2,9.8", None),
}


def _file(tmp_path, fmt, fault, *, crlf, seed):
    """A file with blank lines here and there and a bad time; its true line. With ``crlf`` every
    line ends in "\\r\\n"; else in "\\n", some blank ones in "\\r\\n" (a file edited on two systems)."""
    head, row, nan_row = FORMATS[fmt]
    rng = np.random.default_rng(seed)
    n = 40_000
    lines = [head] + [row(k) for k in range(n)]
    bad = int(rng.integers(n // 2, n))  # the row that goes wrong (index into lines)
    lines[bad] = row(bad - 3) if fault == "backwards" else nan_row
    for at in sorted(rng.integers(2, bad, 25), reverse=True):  # blank lines before it
        lines.insert(int(at), "\r" if not crlf and at % 2 else "")
    true_line = next(i for i in range(len(lines) - 1, 0, -1) if lines[i] in (row(bad - 3), nan_row)) + 1
    path = tmp_path / f"{fmt}-{fault}-{seed}.csv"
    path.write_bytes(("\r\n" if crlf else "\n").join(lines).encode() + b"\n")
    return path, true_line


def _error_in_blocks(path, monkeypatch) -> InputError:
    """The error of the read in blocks, in pieces of 64 KiB (the fault several pieces in)."""
    import imunoise.analysis.io._fastcsv as fc
    from imunoise.analysis.io.chunks import open_chunks

    monkeypatch.setattr(fc, "PIECE_BYTES", 1 << 16)
    with pytest.raises(InputError) as blocks:
        list(open_chunks(path)())
    return blocks.value


@pytest.mark.parametrize("crlf", [False, True])
@pytest.mark.parametrize("fmt,fault", [(f, x) for f in FORMATS for x in ("backwards", "nan")
                                       if x != "nan" or FORMATS[f][2] is not None])  # EuRoC's times: integers
def test_a_bad_time_after_blank_lines_names_its_own_line(tmp_path, monkeypatch, fmt, fault, crlf):
    path, line = _file(tmp_path, fmt, fault, crlf=crlf, seed=len(fmt) + 7 * crlf)
    with pytest.raises(InputError) as whole:
        io.read(path)
    assert whole.value.line == line, str(whole.value)
    if fmt == "euroc":
        return
    blocks = _error_in_blocks(path, monkeypatch)
    assert blocks.line == line and str(blocks) == str(whole.value)


def _reference(text: bytes, skip: int, row: int):
    """The line (counted in "\\n") of data row ``row``: Arrow's lines after ``skip`` "\\n"-lines
    end in "\\n", "\\r\\n" or a lone "\\r", and the empty ones hold no row."""
    import re

    pos = 0
    for _ in range(skip):
        j = text.find(b"\n", pos)
        if j < 0:
            return None
        pos = j + 1
    k = 0
    for m in re.finditer(rb"([^\r\n]*)(\r\n|\n|\r|$)", text[pos:]):
        if m.group(1):
            if k == row:
                return text[:pos + m.start()].count(b"\n") + 1
            k += 1
        if m.end() == len(text) - pos:
            break
    return None


def test_data_lines_against_a_plain_count():
    """Random files of blank, "\\r"-only, "\\r\\r" and data lines, scanned in slices of every size."""
    rng = np.random.default_rng(5)
    for _ in range(3000):
        parts = rng.choice([b"", b"\r", b"\r\r", b"1,2", b"3", b"4,5\r", b"6\r7"], size=int(rng.integers(0, 25))).tolist()
        text = b"\n".join(parts) + [b"", b"\n", b"\r", b"\r\n"][int(rng.integers(0, 4))]
        skip = int(rng.integers(0, 3))
        for row in range(len(parts) + 3):
            got = _data_line(text, skip, row, step=int(rng.integers(1, 9)))
            assert got == _reference(text, skip, row), (text, skip, row)


def test_the_rows_are_arrows_rows():
    """The reference's rows are the rows Arrow's parser reads (its line ends, its empty lines)."""
    import io as _io

    import pyarrow.csv as pacsv

    for text in (b"a\n1\n\r\r\n2\n", b"a\n1\r2\n\n3", b"a\r\n1\r\n\r\n\r2\r\n", b"a\n1\n\r\n\n2\r"):
        rows = pacsv.read_csv(_io.BytesIO(text)).column(0).to_pylist()
        k = 0
        while _reference(text, 1, k) is not None:
            k += 1
        assert len(rows) == k, (text, rows)


@pytest.mark.parametrize("fmt", ["csv", "generic-csv"])
def test_text_in_a_number_names_its_line_past_lone_cr_line_ends(tmp_path, monkeypatch, fmt):
    """Rows that end in a lone "\\r" (two rows on one line as grep counts lines) and "\\r\\r\\n" blank
    lines before a bad number: the line counted in "\\n", whole and in blocks."""
    head, row, _ = FORMATS[fmt]
    lines = [head] + [row(k) for k in range(30_000)]
    lines[100] = lines[100] + "\r" + row(100)  # two rows, one line
    lines[101:101] = ["\r", "\r"]  # "\r\r\n" twice: four empty rows to Arrow
    bad = 20_000
    lines[bad] = lines[bad].replace("0.001", "x1", 1)
    path = tmp_path / "cr.csv"
    path.write_bytes("\n".join(lines).encode() + b"\n")
    with pytest.raises(InputError) as whole:
        io.read(path)
    assert whole.value.line == bad + 1 and "text in a number: 'x1'" in str(whole.value)
    assert str(_error_in_blocks(path, monkeypatch)) == str(whole.value)
