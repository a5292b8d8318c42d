"""CSV files read in blocks (issue #23): imunoise CSV and generic CSV, for
:func:`imunoise.analysis.io.chunks.open_chunks` (see its module docstring for what each gives).

Both go through the readers' own pieces of text (:func:`imunoise.analysis.io._fastcsv.iter_pieces`,
``chunks.CSV_PIECE_BYTES`` each) and learn, on a read from the start to the end, where each
piece begins, so that a later read can start at the piece that holds a row
(:meth:`imunoise.analysis.io.chunks.Chunked.starting_at`).
"""

from __future__ import annotations

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.io.chunks import Chunked


def _piece_bytes() -> int:
    from imunoise.analysis.io import _fastcsv, chunks

    # read at the call: tests make pieces small
    return min(chunks.CSV_PIECE_BYTES, _fastcsv.PIECE_BYTES)


def csv(path, opts) -> Chunked:
    from imunoise.analysis.io import _common, imucsv
    from imunoise.analysis.io._fastcsv import data_lines, iter_pieces

    unknown = set(opts) - {"gyro_unit", "accel_unit", "time_unit"}
    if unknown:
        raise InputError(path, f"unknown reader option(s) {', '.join(sorted(unknown))} (imunoise CSV takes gyro_unit, "
                               "accel_unit, time_unit)")
    p, names, channels, ignored, groups, header_line = imucsv.layout(path)
    pieces = _Pieces()

    def from_row(row):
        pos, a, (line, last) = pieces.find(row, (header_line + 1, None), _piece_bytes())  # line: of the next sample
        learn = [] if a is None else None
        for a, arrays in iter_pieces(p, names, groups, skip_lines=header_line, piece_bytes=_piece_bytes(), resume=a):
            t = arrays["t"]
            if len(t) == 0:
                continue
            if learn is not None:
                learn.append((pos, a, (line, last)))
            # across pieces too: the previous piece's last time before this one's first
            _common.check_time(path, t if last is None else np.r_[last, t], first_line=line if last is None else line - 1,
                               first_sample=pos if last is None else pos - 1, lines=data_lines(p, header_line))
            last = float(t[-1])
            rec = _common.recording(path, imucsv.NAME, t, arrays["data"], channels, arrays.get("temp"),
                                    ignored_columns=ignored or None)
            line += len(t)
            yield pos, _common.in_units(path, rec, opts.get("gyro_unit"), opts.get("accel_unit"), opts.get("time_unit"))
            pos += len(t)
        pieces.learnt(learn, _piece_bytes())

    return Chunked.numbered(str(path), "csv", tuple(channels), -1, from_row)  # rows unknown before a read


class _Pieces:
    """Where each piece of a text file read in blocks starts: its first row, its first byte and the
    reader's state there (the line number, the previous piece's last time), learnt on a read
    from the start to the end, so that a later read can start at the piece that holds a row."""

    def __init__(self):
        self.index, self.piece_bytes = None, None  # [(row, byte, state), ...] once learnt, for pieces of this size

    def find(self, row: int, first_state, piece_bytes: int):
        """``(row, byte, state)`` to start a read that reaches ``row``: the piece holding it, or the
        file's start (byte None) until the pieces (of this size) are known."""
        if self.index and row > 0 and piece_bytes == self.piece_bytes:
            k = int(np.searchsorted([q[0] for q in self.index], row, side="right")) - 1
            if k > 0:
                return self.index[k]
        return 0, None, first_state

    def learnt(self, index, piece_bytes: int) -> None:
        """The pieces of a read that went from the start to the end (None: it did not)."""
        if index is not None:
            self.index, self.piece_bytes = index, piece_bytes


def generic_csv(path, opts) -> Chunked:
    """A generic CSV file in the reader's pieces (module docstring)."""
    from imunoise.analysis import io
    from imunoise.analysis.io import genericcsv
    from imunoise.analysis.io._fastcsv import data_lines, iter_pieces

    opts = io.check_options(path, "generic-csv", {k: v for k, v in opts.items() if k != "progress"})
    lay = genericcsv.layout(path, **opts)

    def pieces(resume=None):
        return iter_pieces(lay.p, lay.names, lay.groups, skip_lines=lay.skip, delimiter=lay.delim,
                           piece_bytes=_piece_bytes(), resume=resume)

    def head():  # the first rows the unit is inferred from, or None for an empty file
        got, rows = [], 0
        for _a, arrays in pieces():
            k = arrays["data"].shape[0]
            if k:
                got.append(arrays["t"] if lay.time_col else np.empty(0))
                rows += k
            if rows > genericcsv.UNIT_STEPS:
                break
        return (np.concatenate(got) if len(got) > 1 else got[0]) if rows else None

    try:
        traw = head()
    except InputError as e:
        if not lay.int_time_fault(e):
            raise
        lay.float_time()  # in the first rows: as the whole-file reader does, floats from the start
        traw = head()
    if traw is None:
        raise InputError(path, "header only: no samples")
    base = genericcsv.time_base(path, lay, traw if lay.time_col else None)
    del traw

    index = _Pieces()

    def from_row(row):
        pos, a, last = index.find(row, None, _piece_bytes())
        learn = [] if a is None else None
        it = pieces(a)
        while True:
            try:
                a, arrays = next(it)
            except StopIteration:
                index.learnt(learn, _piece_bytes())
                return
            except InputError as e:
                if lay.int_time_fault(e):
                    raise _as_float_fault(path, lay, e) from None
                raise
            k = arrays["data"].shape[0]
            if k == 0:
                continue
            if learn is not None:
                learn.append((pos, a, last))
            rec = genericcsv.block(path, lay, base, arrays, pos, last_t=last)
            if lay.time_col:
                last = arrays["t"][-1]
            yield pos, rec
            pos += k

    return Chunked.numbered(str(path), "generic-csv", tuple(lay.channels), -1, from_row)


def _as_float_fault(path, lay, e: InputError) -> InputError:
    """What to say of a value past the first rows of an integer time column that is no integer:
    what the whole-file reader, which parses the column again as floats, says of it (text in a
    number; an empty or non-finite time), and for a number it would take (a decimal), that the
    blocks cannot go back and parse the rows before it again."""
    import ast

    try:
        raw = ast.literal_eval(e.problem.partition(": ")[2])  # the value, as the parser quoted it
    except (ValueError, SyntaxError):
        raw = ""
    try:
        v = float(raw)
    except ValueError:
        if raw.strip() == "":
            return InputError(path, "time is not a finite number", line=e.line, column=lay.time_col)
        return InputError(path, f"text in a number: {raw[:40]!r}", line=e.line, column=lay.time_col)
    if not np.isfinite(v):
        return InputError(path, "time is not a finite number", line=e.line, column=lay.time_col)
    return InputError(path, f"the time column holds integers in its first rows and {raw[:40]!r} here, which the "
                            "bounded-memory path cannot read again as decimals: analyse the file in memory (a "
                            "larger --memory-limit) or write the whole column one way", line=e.line,
                      column=lay.time_col)
