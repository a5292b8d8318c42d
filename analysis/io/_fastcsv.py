"""Fast, memory-lean parsing of numeric CSV files (the engine of the CSV, generic-CSV and EuRoC readers).

Why our own loop around ``pyarrow.csv`` instead of one ``pyarrow.csv.read_csv`` call: a whole-file
read holds the Arrow table (all columns) *and* the NumPy result at once, two copies of a 12 h
recording; and Arrow's errors name neither the line nor the text. Here the file is memory-mapped
(to find the cuts) and cut at line boundaries into pieces of ``piece_bytes``; each piece, read
into one reused buffer, is parsed by Arrow's
multi-threaded parser and copied straight into preallocated, column-major NumPy arrays, so the peak
memory is the result plus one piece. A piece that fails is re-scanned line by line in Python to
name the exact line, column and problem (only on the error path).
"""

from __future__ import annotations

import mmap
from dataclasses import dataclass

import numpy as np

from imunoise.analysis.errors import InputError

#: bytes per piece handed to Arrow (a few MB of Arrow memory per piece per column)
PIECE_BYTES = 128 << 20


@dataclass
class Group:
    """Output array ``key``: the file columns ``columns`` as one (n, len) array (or (n,) if ``flat``)."""

    key: str
    columns: list[str]
    dtype: str = "f8"
    flat: bool = False


def read_numeric(path, names: list[str], groups: list[Group], *, skip_lines: int, delimiter: str = ",",
                 piece_bytes: int | None = None, progress=None) -> dict[str, np.ndarray]:
    """Parse the numeric columns of a CSV file into NumPy arrays.

    Parameters
    ----------
    path : path-like
    names : list of str
        The names of all the columns of the file, in file order (the header already read).
    groups : list of Group
        Which columns go into which output array. Integer groups (``dtype="i8"``) must have no
        empty fields.
    skip_lines : int
        Lines before the first data line (the header).
    delimiter : str
    progress : callable, optional
        ``progress(fraction, message)`` after each piece (0..1 of the file's bytes).

    Returns
    -------
    dict
        ``key -> ndarray`` with n rows (n = number of data rows; 0 if there are none).

    Raises
    ------
    InputError
        Text in a number, a wrong number of fields (with the line number and column), or a file
        Arrow cannot parse.
    """
    out, n = None, 0
    est = 0
    for a, b, start, size, bpl, table, fill in _pieces(path, names, groups, skip_lines, delimiter, piece_bytes):
        k = table.num_rows
        if out is None:  # size the outputs from the first piece's bytes per line; grow if short
            est = int((size - start) / bpl * 1.02) + 16
            out = {g.key: np.empty((est, len(g.columns)), dtype=g.dtype, order="F") for g in groups}
        if n + k > est:
            est = max(int((n + k) * 1.25), n + k)
            out = {key: _grow(arr, est) for key, arr in out.items()}
        fill(table, out, n)
        del table
        n += k
        if progress is not None:
            progress(b / size, f"reading {path}")
    if out is None:
        return _empty(groups)
    res = {}
    for g in groups:
        arr = out[g.key][:n]
        res[g.key] = arr[:, 0] if g.flat else arr
    return res


def iter_numeric(path, names: list[str], groups: list[Group], *, skip_lines: int, delimiter: str = ",",
                 piece_bytes: int | None = None):
    """:func:`read_numeric` a piece of the file at a time: yields ``key -> ndarray`` per piece
    (each group's columns, 2-D, or 1-D for ``flat`` groups), the pieces :func:`read_numeric`
    parses, so that joined they are its arrays. For reading files larger than memory."""
    for _a, arrays in iter_pieces(path, names, groups, skip_lines=skip_lines, delimiter=delimiter,
                                  piece_bytes=piece_bytes):
        yield arrays


def iter_pieces(path, names: list[str], groups: list[Group], *, skip_lines: int, delimiter: str = ",",
                piece_bytes: int | None = None, resume: int | None = None):
    """:func:`iter_numeric` with each piece's first byte: yields ``(byte, arrays)``. ``resume``: a
    piece's first byte from an earlier read of the same file with the same ``piece_bytes``, to
    start there (the pieces after it are cut where they were)."""
    for a, _b, _start, _size, _bpl, table, fill in _pieces(path, names, groups, skip_lines, delimiter, piece_bytes,
                                                            resume, bounded=True):
        k = table.num_rows
        arrays = {g.key: np.empty((k, len(g.columns)), dtype=g.dtype, order="F") for g in groups}
        fill(table, arrays, 0)
        del table
        yield a, {g.key: (arrays[g.key][:, 0] if g.flat else arrays[g.key]) for g in groups}


def _pieces(path, names, groups, skip_lines, delimiter, piece_bytes, resume=None, bounded=False):
    """Parse the file piece by piece: yields (a, b, the data's first byte, the file's size, bytes
    per line of the first piece, the piece's Arrow table, fill(table, dest, pos) copying its columns into the arrays
    ``dest[key]`` from row pos) for the byte ranges [a, b) of whole lines.

    ``bounded`` (a file read in blocks, :func:`iter_pieces`): each piece's text is copied into one
    reused buffer instead of parsed from Arrow's map of the file, and the pages of this module's
    own map are dropped after each piece. Why: a mapped page counts in the process's resident
    memory once read, so a whole multi-gigabyte file would (issue #23: memory flat whatever the
    length). A whole-file read, whose result is in memory anyway, parses from the map: the copy
    cost it 0.35 s of a 12 h, 200 Hz analysis (1.92 -> 2.28 s, 12 alternating pairs)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    piece_bytes = int(piece_bytes or PIECE_BYTES)
    index = {c: i for i, c in enumerate(names)}
    wanted = [c for g in groups for c in g.columns]
    types = {}
    for g in groups:
        for c in g.columns:
            types[c] = pa.int64() if g.dtype == "i8" else pa.float64()
    read_opts = pacsv.ReadOptions(column_names=names, autogenerate_column_names=False, use_threads=True,
                                  block_size=4 << 20)
    parse_opts = pacsv.ParseOptions(delimiter=delimiter, ignore_empty_lines=True)
    conv_opts = pacsv.ConvertOptions(include_columns=list(dict.fromkeys(wanted)), column_types=types,
                                     strings_can_be_null=False, quoted_strings_can_be_null=False)
    pool = pa.system_memory_pool()  # give Arrow's memory back as soon as each piece is copied

    with open(path, "rb", buffering=0) as f:
        size = f.seek(0, 2)
        if size == 0:
            return
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        amm = None
        try:
            start = _after_lines(mm, skip_lines)
            if start is None or start >= size or not mm[start:min(size, start + 65536)].strip() and not _has_data(mm, start, size):
                return
            first_end = _cut(mm, start, piece_bytes, size)
            bpl = (first_end - start) / max(_newlines(mm, start, first_end), 1)
            a, text = (start if resume is None else max(start, int(resume))), None
            amm = None if bounded else pa.memory_map(str(path), "r")
            while a < size:
                b = _cut(mm, a, piece_bytes, size)
                if bounded:  # (the docstring says why)
                    if text is None or len(text) < b - a:
                        text = np.empty(b - a, dtype=np.uint8)
                    _pread(f.fileno(), text[:b - a], a)
                    buf = pa.py_buffer(text[:b - a])
                else:
                    amm.seek(a)
                    buf = amm.read_buffer(b - a)  # zero-copy, a slice of Arrow's map
                table, err = _parse(buf, read_opts, parse_opts, conv_opts, pool)
                del buf
                if err is not None:
                    raise _diagnose(path, mm, a, b, names, index, wanted, types, delimiter, err) from None

                def fill(table, dest, pos0, a=a, b=b):
                    """Copy the piece's columns into ``dest[key][pos0:pos0 + rows]``."""
                    for g in groups:
                        arr = dest[g.key]
                        for j, c in enumerate(g.columns):
                            pos = pos0
                            for chunk in table.column(c).chunks:
                                m = len(chunk)
                                if g.dtype == "i8" and chunk.null_count:
                                    raise _diagnose(path, mm, a, b, names, index, wanted, types, delimiter,
                                                    ValueError("empty field in an integer column"))
                                arr[pos:pos + m, j] = chunk.to_numpy(zero_copy_only=False)
                                pos += m

                yield a, b, start, size, bpl, table, fill
                del table  # before the next piece is parsed: one piece's table alive at a time
                if bounded:
                    _release(mm)
                a = b
        finally:
            mm.close()
            if amm is not None:
                amm.close()


def _pread(fd: int, dest: np.ndarray, offset: int) -> None:
    """Fill ``dest`` with the file's bytes from ``offset`` (``os.preadv`` may return fewer)."""
    import os

    view, got = memoryview(dest), 0
    while got < len(view):
        k = os.preadv(fd, [view[got:]], offset + got)
        if k <= 0:
            raise OSError(f"the file ended {len(view) - got} bytes early (it shrank while it was read?)")
        got += k


def _release(mm) -> None:
    """Drop the pages of the file's map from this process's resident set (the page cache keeps
    them): the cuts, the first piece's line count and any diagnosis touched some."""
    if hasattr(mm, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        try:
            mm.madvise(mmap.MADV_DONTNEED)
        except OSError:
            pass


def data_lines(path, skip_lines: int):
    """``row -> line``: the file line (from 1) of data row ``row`` (from 0) of a text file whose
    data start after ``skip_lines`` lines, blank lines not counted (Arrow's parser skips them, so
    the row's number and its line part after the first blank one). Scans the file on each call
    (a few tenths of a second a gigabyte): for the line of an error, not for every row."""

    def line_of(row: int) -> int | None:
        try:
            with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
                return _data_line(mm, skip_lines, int(row))
        except (OSError, ValueError):  # gone, or empty: no line to name
            return None

    return line_of


def _data_line(mm, skip_lines: int, row: int, step: int = 16 << 20) -> int | None:
    # Rows are what Arrow's parser makes of the text after the skipped lines: lines ending in
    # "\n", "\r\n" or a "\r" alone ("\r\r\n" is two empty lines), the empty ones skipped. A row's
    # line is counted in "\n" as grep -n, sed and editors reading Unix or DOS text count it.
    size = len(mm)
    start = _after_lines(mm, skip_lines)
    if start is None:
        return None
    base = before = skip_lines  # "\n" before the slice; before the line that begins at ``start``
    left = row  # rows still to pass
    for a in range(start, size, step):
        b = min(size, a + step)
        buf = np.frombuffer(mm[a:min(size, b + 1)], dtype=np.uint8)  # a byte more: is a "\r" a "\r\n"?
        nxt = buf[1:] if b < size else np.append(buf[1:], np.uint8(0))
        buf = buf[:b - a]
        nl, cr = buf == 10, buf == 13
        crlf = cr & (nxt == 10)  # the "\r" of a "\r\n": part of the end at its "\n"
        rel = np.flatnonzero(nl | (cr & ~crlf))  # where each line ends
        if not rel.size:
            continue
        cnl = np.cumsum(nl)  # "\n" up to and including each byte of the slice
        ends = rel + a
        starts = np.concatenate(([start], ends[:-1] + 1))
        nl_before = np.concatenate(([before], base + cnl[rel[:-1]]))
        in_crlf = np.where(rel > 0, crlf[np.maximum(rel - 1, 0)], a > start and mm[a - 1] == 13)
        width = ends - starts - (nl[rel] & in_crlf)
        count = np.cumsum(width > 0)
        if count[-1] > left:
            return int(nl_before[np.searchsorted(count, left + 1)]) + 1
        left -= int(count[-1])
        start, before = int(ends[-1]) + 1, base + int(cnl[rel[-1]])
        base += int(cnl[-1])
    if left == 0 and start < size:
        return before + 1  # the last line, without an end (not empty, or it would hold no row)
    return None


def _after_lines(mm, k: int) -> int | None:
    """The first byte after the first ``k`` lines (ended by "\\n"), or None if the file has fewer."""
    start = 0
    for _ in range(k):
        j = mm.find(b"\n", start)
        if j < 0:
            return None
        start = j + 1
    return start


def _newlines(mm, a: int, b: int, step: int = 16 << 20) -> int:
    """Newlines in ``mm[a:b]``, counted in slices of ``step`` bytes (not one copy of it all)."""
    return sum(mm[i:min(b, i + step)].count(b"\n") for i in range(a, b, step))


def _parse(buf, read_opts, parse_opts, conv_opts, pool):
    """Parse the bytes of ``buf`` (a piece of whole lines)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    try:
        return pacsv.read_csv(buf, read_options=read_opts, parse_options=parse_opts,
                              convert_options=conv_opts, memory_pool=pool), None
    except (pa.ArrowInvalid, pa.ArrowTypeError) as e:
        return None, e


def _has_data(mm, start: int, size: int) -> bool:
    """True if anything but whitespace follows ``start`` (scanned in 1 MiB steps)."""
    step = 1 << 20
    for a in range(start, size, step):
        if mm[a:min(size, a + step)].strip():
            return True
    return False


def _empty(groups):
    return {g.key: (np.empty(0, dtype=g.dtype) if g.flat else np.empty((0, len(g.columns)), dtype=g.dtype))
            for g in groups}


def _cut(mm, a: int, piece_bytes: int, size: int) -> int:
    """End of the piece starting at ``a``: just after a newline at least ``piece_bytes`` further."""
    if a + piece_bytes >= size:
        return size
    j = mm.find(b"\n", a + piece_bytes)
    return size if j < 0 else j + 1


def _grow(arr: np.ndarray, rows: int) -> np.ndarray:
    new = np.empty((rows, arr.shape[1]), dtype=arr.dtype, order="F")
    new[: arr.shape[0]] = arr
    return new


def _text_rows(text: str, line_no: int):
    """``(line, row)`` for the rows of ``text`` that hold something, its first line numbered
    ``line_no``: rows end where Arrow ends them ("\\n", "\\r\\n", a "\\r" alone: "\\r\\r\\n" is two
    empty ones), lines are counted in "\\n"."""
    for ln in text.split("\n"):
        body = ln[:-1] if ln.endswith("\r") else ln  # the "\r" of a "\r\n"
        for raw in body.split("\r"):
            if raw.strip():
                yield line_no, raw
        line_no += 1


def _diagnose(path, mm, a, b, names, index, wanted, types, delimiter, err) -> InputError:
    """Find the first bad line of the piece ``mm[a:b]`` and describe it."""
    text = mm[a:b].decode("utf-8", errors="replace")
    ints = {c for c, t in types.items() if str(t) == "int64"}
    for line_no, raw in _text_rows(text, _newlines(mm, 0, a) + 1):
        fields = [x.strip().strip('"') for x in raw.split(delimiter)]
        if len(fields) != len(names):
            return InputError(path, f"expected {len(names)} values ({delimiter.join(names)}), found {len(fields)}",
                              line=line_no)
        for c in wanted:
            v = fields[index[c]]
            if c in ints:
                try:
                    int(v)
                    continue
                except ValueError:
                    return InputError(path, f"not an integer: {v[:40]!r}", line=line_no, column=c)
            if v == "":
                continue  # an empty field is a missing value (NaN), reported by the analysis checks
            try:
                float(v)
            except ValueError:
                return InputError(path, f"text in a number: {v[:40]!r}", line=line_no, column=c)
    return InputError(path, f"cannot parse as CSV: {' '.join(str(err).split())[:200]}")
