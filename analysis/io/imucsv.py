"""imunoise CSV: the project's own text format.

One header line ``t,gx,gy,gz,ax,ay,az`` with an optional ``temp`` column, then one sample per line,
comma-separated: ``t`` in s, gyro in rad/s, accel in m/s^2, temperature in degC. The reader accepts
the columns in any order, any non-empty subset of the six channels, quoted names, surrounding
spaces and upper case, and ignores (and lists in ``meta["ignored_columns"]``) extra columns. Empty
fields are read as NaN (the analysis checks report them).

The reader is :mod:`imunoise.analysis.io._fastcsv` (Arrow's multi-threaded parser, one copy in memory).
The writer uses Arrow's CSV writer; by default every value is written with 10 significant digits
(``digits=10``, like ``%.10g``: a relative resolution of 1e-10, far below any IMU's noise, and
two thirds of the file size of full precision). Pass ``digits=None`` for the shortest exact round
trip.
"""

from __future__ import annotations

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.io import _common
from imunoise.analysis.io._fastcsv import Group, data_lines, read_numeric
from imunoise.analysis.types import CHANNELS, Recording

NAME = "csv"
HEADER = ("t",) + CHANNELS
OPTIONAL = ("temp",)
EXPECTED = ",".join(HEADER) + " (optional: temp)"


def parse_header(line: str, delimiter: str = ",") -> list[str]:
    """Column names of a header line: split, strip spaces and quotes, lower-cased."""
    return [c.strip('"').strip("'").strip().lower() for c in _common.split_header(line, delimiter)]


def sniff(path) -> bool:
    """True if the file is text whose first line names ``t`` and at least one channel."""
    line = _common.first_text_line(path)
    if line is None:
        return False
    cols = parse_header(line)
    return "t" in cols and any(c in cols for c in CHANNELS)


#: imunoise CSV is SI by definition; a file written by hand in other units may say so
#: (``gyro_unit``, ``accel_unit``: :func:`imunoise.analysis.io._common.in_units`)
OPTIONS = _common.UNIT_OPTIONS


def layout(path):
    """The file's header, checked: (path, all column names, channels in gx..az order, ignored
    columns, the reader's column groups, the header's line number). InputError as :func:`read`."""
    p, header, header_line_no = _common.text_header(path, "an imunoise CSV file")
    if header is None:
        raise InputError(path, "no header line (expected " + EXPECTED + ")")
    names = parse_header(header)
    if len(set(names)) != len(names):
        dup = sorted({c for c in names if names.count(c) > 1})
        raise InputError(path, f"duplicate columns {', '.join(dup)}", line=header_line_no)
    channels = [c for c in CHANNELS if c in names]
    if "t" not in names or not channels:
        found = ",".join(names) if len(",".join(names)) < 120 else ",".join(names)[:117] + "..."
        hint = ""
        if all(_is_number(c) for c in names if c):
            hint = " (the first line holds numbers: is the header missing?)"
        else:
            hint = " (for other column names use format 'generic-csv' with a column map)"
        raise InputError(path, f"unknown columns: found {found}; expected {EXPECTED}{hint}",
                         line=header_line_no)
    ignored = [c for c in names if c not in HEADER and c not in OPTIONAL]
    groups = [Group("t", ["t"], flat=True), Group("data", channels)]
    if "temp" in names:
        groups.append(Group("temp", ["temp"], flat=True))
    return p, names, channels, ignored, groups, header_line_no


def read(path, *, progress=None, **options) -> Recording:
    """Read an imunoise CSV file.

    Parameters
    ----------
    path : path-like
    progress : callable, optional
        ``progress(fraction, message)`` as the file is read.
    **options
        ``gyro_unit`` (e.g. ``deg/s``), ``accel_unit`` (e.g. ``g``), ``time_unit`` (e.g. ``ms``):
        the units of a file written in other than SI, converted on reading; nothing else
        (``OPTIONS``).

    Returns
    -------
    Recording
        ``t`` (n,) s as written; ``data`` (n, c) column-major, channels in gx..az order; ``temp``.

    Raises
    ------
    InputError
        Missing, empty, binary or header-only file; unknown columns (what was found and expected);
        text in a number (line and column); time going backwards (line).
    """
    p, names, channels, ignored, groups, header_line_no = layout(path)
    arrays = read_numeric(p, names, groups, skip_lines=header_line_no, progress=progress)
    t = arrays["t"]
    if len(t) == 0:
        raise InputError(path, "header only: no samples")
    _common.check_time(path, t, first_line=header_line_no + 1, lines=data_lines(p, header_line_no))
    rec = _common.recording(path, NAME, t, arrays["data"], channels, arrays.get("temp"),
                            ignored_columns=ignored or None)
    return _common.in_units(path, rec, options.get("gyro_unit"), options.get("accel_unit"), options.get("time_unit"))


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def write(rec: Recording, path, *, digits: int | None = 10, **_) -> None:
    """Write ``rec`` as imunoise CSV (header ``t,<channels>[,temp]``, SI units).

    ``digits``: significant digits of every value (see :func:`round_significant`); ``None`` writes
    the shortest representation that reads back bit-exactly. ``t`` is always written exactly.
    """
    write_table(path, _columns(rec, digits), header=["t", *rec.channels] + (["temp"] if rec.temp is not None else []))


def _columns(rec: Recording, digits):
    cols = [np.asarray(rec.t, dtype=np.float64)]
    for j in range(rec.data.shape[1]):
        cols.append(round_significant(rec.data[:, j], digits))
    if rec.temp is not None:
        cols.append(round_significant(rec.temp, digits))
    return cols


_POW10 = 10.0 ** np.arange(0, 23)  # exact doubles


def round_significant(x: np.ndarray, digits: int | None) -> np.ndarray:
    """Round every value to ``digits`` significant digits (like ``%.{digits}g``), so it prints short.

    ``k = rint(x * 10^d)`` then ``k / 10^d``, with ``d = digits - 1 - floor(log10 |x|)`` per value:
    for ``|k| < 2^53`` and ``0 <= d <= 22`` both are exact doubles and the quotient is the double
    nearest to the decimal ``k * 10^-d``, whose shortest repr (what Arrow writes) has at most
    ``digits`` digits. Values outside that range (``|x| < 1e-13`` or huge), zeros and NaN/inf are
    kept as they are.
    """
    x = np.asarray(x, dtype=np.float64)
    if digits is None or x.size == 0:
        return x
    digits = int(digits)
    if not 1 <= digits <= 15:
        raise ValueError(f"digits must be 1..15 or None, got {digits}")
    out = np.array(x, dtype=np.float64, copy=True)
    step = 1 << 20
    for a in range(0, x.size, step):  # blocks: small temporaries
        blk = out[a:a + step]
        with np.errstate(divide="ignore", invalid="ignore"):
            e = np.floor(np.log10(np.abs(blk)))
        d = (digits - 1) - e
        ok = np.isfinite(d) & (d >= 0) & (d <= 22)
        if not ok.any():
            continue
        s = _POW10[d[ok].astype(np.int64)]
        blk[ok] = np.rint(blk[ok] * s) / s
    return out


def write_table(path, cols: list[np.ndarray], header: list[str], delimiter: str = ",", header_line: str | None = None) -> None:
    """Write columns with Arrow's CSV writer under a plain (unquoted) header line."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    table = pa.table({f"c{i}": c for i, c in enumerate(cols)})
    with open(path, "wb") as f:
        f.write(((header_line if header_line is not None else delimiter.join(header)) + "\n").encode())
        pacsv.write_csv(table, f, write_options=pacsv.WriteOptions(include_header=False, delimiter=delimiter,
                                                                    batch_size=1 << 16))
