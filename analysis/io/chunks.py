"""Recordings read a block of rows at a time (issue #23): the chunked reader interface.

:func:`open_chunks` gives a :class:`Chunked`: calling it starts a new read of the file and
yields :class:`~imunoise.analysis.types.Recording` blocks in order, each what the format's reader
gives for those rows (SI units, the same checks of the file), so that the blocks joined are what
:func:`imunoise.analysis.io.read` returns. What the bounded-memory analysis reads its input
with, twice or more (sequential reads, never random ones).

- Parquet: one row group per block (pyarrow writes at most 2^20 rows per group by default,
  imunoise's writer 2^20 too): the reader's own row-group path, so plain chunks are read straight
  from the file and others decoded by pyarrow, one group at a time.
- ``.npy``: the memory map, sliced into ``rows`` rows and copied block by block, each block
  converted as the reader converts the whole (float32 or integer columns to float64, the units
  given as reader options; times in another unit from the file's first time). A structured
  array (named fields) the same way, each block's fields made a recording by the reader's own
  code; read whole only where its times come from a rate instead of a field ``t`` or ``t_ns``.
- imunoise CSV: the reader's own pieces (Arrow's parser on whole lines, :data:`CSV_PIECE_BYTES`
  of text each), the time checked across pieces with the file's line numbers.
- generic CSV: the same pieces, after the reader's :func:`~imunoise.analysis.io.genericcsv.layout`
  (columns, units, options) and a first read of at least 100 001 rows, from which the time's
  unit (where neither option nor name gives it) and origin are taken as the whole-file reader
  takes them. One case reads otherwise: a time column of integers in its first rows and a decimal
  number further on, which the whole-file reader parses again as floats, is refused here (the
  message says where and what to do).

- run directories (what ``imunoise acquire`` writes): the data files in order, a batch of 2^18
  rows at a time, after a read of the times and temperature alone, so that each block's
  temperature gaps are interpolated between the same neighbours as the whole run's; a run whose
  times repeat or whose files overlap (the reader sorts it and drops rows written twice) from a
  merge of its files, in the reader's order (:mod:`imunoise.analysis.io._chunks_run`). Read whole
  instead: a run with ``host_time``, or one whose times go back within a data file.

Other formats are not chunked yet (:func:`open_chunks` says so; ``imunoise analyze`` reads them
whole, and says so in the document's ``engine``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.types import Recording

#: formats :func:`open_chunks` reads in blocks
CHUNKED = ("parquet", "npy", "csv", "generic-csv", "rundir")


@dataclass
class Chunked:
    """A recording read in blocks: ``chunked()`` yields Recording blocks; ``channels``, ``rows``
    (the total where the file's header says it, -1 for text) and ``format`` are known before any
    block."""

    path: str
    format: str
    channels: tuple
    rows: int
    _blocks: Callable[[], Iterator[Recording]] = field(repr=False)
    #: ``row -> iterator of (first row, block)`` from the block that holds ``row``, for a format
    #: that can start there without reading what comes before (Parquet's row groups, ``.npy``; a
    #: CSV's pieces once a read from its start has found them)
    _from: Callable[[int], Iterator[tuple[int, Recording]]] | None = field(default=None, repr=False)

    @classmethod
    def numbered(cls, path, format: str, channels, rows: int,
                 from_row: Callable[[int], Iterator[tuple[int, Recording]]]) -> "Chunked":
        """A recording whose blocks are ``from_row(0)``'s: a reader that can start at any block gives
        that alone (see ``_from``)."""
        return cls(path, format, channels, rows, lambda: (b for _, b in from_row(0)), from_row)

    def __call__(self) -> Iterator[Recording]:
        return self._blocks()

    def starting_at(self, row: int) -> Iterator[tuple[int, Recording]]:
        """``(first row, block)`` pairs, in order, from a block at or before ``row``: the block that
        holds it where the format can skip to it, else the first (a part of a run, such as a
        temperature segment, is then read from the file's start). A run directory merged in
        blocks starts at the last place before ``row`` where no file crosses into the next."""
        if self._from is not None:
            return self._from(int(row))

        def numbered():
            pos = 0
            for b in self():
                yield pos, b
                pos += len(b.t)

        return numbered()

    def samples(self) -> Callable[[], Iterator[np.ndarray]]:
        """The rate samples alone, (n_i, channels) float64 blocks: the source
        :func:`imunoise.analysis.deviation.stream.stream_oadev` takes."""
        return lambda: (np.ascontiguousarray(b.data) for b in self())


#: rows per block of the formats not stored in blocks of their own (``.npy``), by default
NPY_BLOCK_ROWS = 1 << 20


def open_chunks(path, format: str | None = None, *, rows: int | None = None, **read_options) -> Chunked:
    """Open ``path`` for reading in blocks (module docstring); ``rows`` bounds the blocks of the
    formats that are not stored in blocks of their own (``.npy``; default :data:`NPY_BLOCK_ROWS`).
    InputError for a format that is not chunked."""
    from imunoise.analysis import io

    fmt = format or io.detect(path)
    if fmt == "parquet":
        return _parquet(path, read_options)
    if fmt == "npy":
        return _npy(path, int(rows or NPY_BLOCK_ROWS), read_options)
    if fmt in ("csv", "generic-csv"):
        from imunoise.analysis.io import _chunks_text

        return (_chunks_text.csv if fmt == "csv" else _chunks_text.generic_csv)(path, read_options)
    if fmt == "rundir":
        from imunoise.analysis.io._chunks_run import run_dir

        return run_dir(path, read_options)
    raise InputError(path, f"reading {fmt} in blocks is not supported yet (the bounded-memory path reads "
                           f"{', '.join(CHUNKED)}); convert it, e.g. imunoise simulate's writers or pandas' to_parquet")


def _parquet(path, opts) -> Chunked:
    from imunoise.analysis.io import parquet

    from imunoise.analysis.io._parquet_meta import Footer

    opened = parquet.open_file(path)
    _p, pf, ident = opened
    md = pf.metadata
    if not isinstance(pf, Footer):  # pyarrow's file maps what it reads: one per block, as the reader opens it
        opened = None
    groups = [g for g in range(md.num_row_groups) if md.row_group(g).num_rows]
    if not groups:
        raise InputError(path, "no samples (0 rows)")

    def read_group(g):
        rec = parquet.read(path, _row_groups=[g], _opened=opened, **opts)
        if opened is not None:  # the footer is shared, not pyarrow's map of the file (its pages
            pf._arrow = None  # would stay resident from block to block)
        return rec

    chans = read_group(groups[0]).channels  # the channels (and the file's checks) from its first row group

    starts = np.cumsum([0] + [md.row_group(g).num_rows for g in groups])

    def from_row(row):
        import os

        for k in range(max(0, int(np.searchsorted(starts, row, side="right")) - 1), len(groups)):
            if parquet._identity(os.stat(path)) != ident:  # each block from the file opened here, not
                raise parquet._changed(path)  # one that replaced it since
            yield int(starts[k]), read_group(groups[k])

    return Chunked.numbered(str(path), "parquet", tuple(chans), int(md.num_rows), from_row)


def _npy(path, rows, opts) -> Chunked:
    """An ``.npy`` file in blocks of ``rows`` from its memory map: each block converted (float64,
    the units given as reader options) as :func:`imunoise.analysis.io.npy.read` converts the whole,
    so that a float32 or non-SI file costs a block's memory, not a copy of the file. A structured
    array (fields by name, as :mod:`imunoise.analysis.io.npz` reads them) is read in blocks of its
    fields where its times are a field ``t`` or ``t_ns``; one whose times come from a rate is read
    whole."""
    from imunoise.analysis.io import _common, npy

    units = {k: opts.pop(k, None) for k in ("gyro_unit", "accel_unit", "time_unit")}
    lay = npy.layout(path, mmap=True, **{k: v for k, v in opts.items() if k == "channels"})
    if isinstance(lay, dict):
        named = _npy_named(path, rows, lay, units)
        if named is not None:
            return named
        rec = npy.read(path, mmap=True, **units, **opts)

        def whole(row):
            yield 0, rec

        return Chunked.numbered(str(path), "npy", tuple(rec.channels), len(rec), whole)
    n = len(lay)
    _check_times(path, n, rows, lay.t, lay.arr)
    t0 = float(lay.t(0, 1)[0])  # the origin of times in another unit (as the whole file's first)

    def own(x):  # the block's own copy: a view of the map copied, a converted column (float32) as it is
        return x if x.flags.owndata else np.array(x)

    def block(a, b):
        rec = lay.recording(path, own(lay.t(a, b)), own(lay.data(a, b)),
                            None if lay.temp_col is None else own(lay.temp(a, b)))
        return _common.in_units(path, rec, **units, t0=t0)

    block(0, 1)  # unknown units refused here, before any analysis
    return Chunked.numbered(str(path), "npy", lay.names, n, _mapped_blocks(n, rows, block, lay.arr))


def _check_times(path, n: int, rows: int, times, mapped, **where) -> None:
    """The reader's check of ``n`` times, ``times(a, b)`` a block of ``rows`` at a time, each with
    the previous block's last time (a step back across blocks too) and the whole file's sample
    numbers; the pages of the map behind ``mapped`` dropped after each block."""
    from imunoise.analysis.io import _common

    for a in range(0, n, rows):
        first = max(a - 1, 0)
        _common.check_time(path, times(first, min(n, a + rows)), first_sample=first, **where)
        _drop_pages(mapped)


def _mapped_blocks(n: int, rows: int, block, mapped):
    """``Chunked.numbered``'s ``from_row`` for ``n`` rows of a memory map in blocks of ``rows``
    (``block(a, b)``: rows a:b as a recording), the map's pages dropped after each block."""
    def from_row(row):
        for a in range(min(row, n) // rows * rows, n, rows):
            yield a, block(a, min(n, a + rows))
            _drop_pages(mapped)

    return from_row


def interp_across(x: np.ndarray, v: np.ndarray, ok: np.ndarray, before, after) -> np.ndarray:
    """``np.interp`` of a block's values ``v`` at ``x`` from its own finite ones (``ok``) and the
    nearest finite ones outside the block, ``before`` and ``after`` (``[(x, value)]`` or ``[]``):
    what ``np.interp`` over the whole recording gives for the block's samples."""
    xp = np.concatenate([[q[0] for q in before], x[ok], [q[0] for q in after]])
    fp = np.concatenate([[q[1] for q in before], v[ok], [q[1] for q in after]])
    return np.interp(x, xp, fp)


def _npy_named(path, rows, fields: dict, units: dict) -> "Chunked | None":
    """A structured ``.npy`` (``fields``: name -> view of the map) in blocks of ``rows``, each
    block's fields made a recording by the reader's own :func:`imunoise.analysis.io.npz.from_named`
    and converted with the whole file's first time as the origin (``t_ns``: integer nanoseconds
    made seconds from the first, as the reader makes them); None where its times come from a rate
    (the caller reads it whole)."""
    from imunoise.analysis.io import _common, npy
    from imunoise.analysis.io.npz import from_named, refuse_stated_units

    keys = {k.lower(): k for k in fields}
    tkey = keys.get("t", keys.get("t_ns"))
    if tkey is None or fields[tkey].ndim != 1 or fields[tkey].dtype.kind not in "iuf" or not len(fields[tkey]):
        return None  # times from a rate, not numbers, none: the whole-file reader says what it says
    refuse_stated_units(path, fields, **units)
    names = list(fields)
    tcol = fields[tkey]
    n = int(tcol.shape[0])
    ns = tkey.lower() == "t_ns"

    def part(a, b):
        if not ns:
            return {k: v[a:b] for k, v in fields.items()}
        # integer ns made seconds from the file's first time, as the reader makes them of the whole
        t = (tcol[a:b].astype(np.int64) - ns0).astype(np.float64) * 1e-9
        return {"t": t, **{k: v[a:b] for k, v in fields.items() if k != tkey}}

    ns0 = None
    if ns:
        if tcol.dtype.kind == "f":  # a NaN must not become an integer: the reader's check of t_ns first
            _check_times(path, n, rows, lambda a, b: tcol[a:b], tcol, column=tkey)
        ns0 = np.int64(tcol[0])
    first = from_named(path, part(0, min(n, 2)), npy.NAME, names=names)  # what the reader refuses, refused here
    _check_times(path, n, rows, lambda a, b: part(a, b)["t" if ns else tkey].astype(np.float64, copy=False), tcol)
    t0 = float(np.float64(tcol[0])) if not ns else None  # the origin of times in another unit (the file's first)

    def block(a, b):
        return _common.in_units(path, from_named(path, part(a, b), npy.NAME, names=names), **units, t0=t0)

    block(0, 1)  # unknown units refused here, before any analysis
    return Chunked.numbered(str(path), "npy", tuple(first.channels), n, _mapped_blocks(n, rows, block, tcol))


def _drop_pages(view) -> None:
    """Drop the pages of the memory map behind ``view`` (a view of an ``np.memmap``) from this
    process's resident set; the page cache keeps them, a later read maps them again. Why: a page
    of a mapped file counts in the resident memory once read, so a block-by-block read of a map
    would end with the whole file resident (issue #23: memory flat whatever the length)."""
    import mmap

    from imunoise.analysis._memory import mapping_of

    a = mapping_of(view)
    if a is not None and hasattr(a, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        try:
            a.madvise(mmap.MADV_DONTNEED)
        except (OSError, ValueError):
            pass


#: bytes of text per piece of a CSV read in blocks (:mod:`imunoise.analysis.io._chunks_text`): a quarter of the whole-file reader's (its
#: text, its Arrow table and its arrays are a piece's memory; Arrow's parser still gets 8 blocks)
CSV_PIECE_BYTES = 32 << 20


def size_of(path, format: str, *, opened=None) -> tuple[int, int]:
    """``(rows, channels)`` of a file the chunked reader reads, from its header where it has one
    (Parquet's footer, the ``.npy`` header), else estimated from the file's size and its first
    lines (CSV): what the memory budget weighs, before any sample is read. ``opened``: what
    ``parquet.open_file`` gave for this Parquet file (its footer is then not parsed again)."""
    import os

    if format == "parquet":
        from imunoise.analysis.io import parquet

        # a flat file's footer without pyarrow; InputError if unreadable
        pf = (opened if opened is not None else parquet.open_file(path))[1]
        md = pf.metadata
        rows = sum(md.row_group(g).num_rows for g in range(md.num_row_groups))
        return int(rows), max(1, len(set(pf.schema_arrow.names) - {"t", "time", "timestamp", "temp"}))
    if format == "rundir":
        from imunoise.analysis.io import rundir

        found, _ = rundir.footers(rundir.data_files(path))
        return sum(md.num_rows for _f, md, _have in found), 6
    if format == "npy":
        arr = np.load(str(path), mmap_mode="r")
        shape = arr.shape
        return int(shape[0]), int(shape[1]) - 1 if len(shape) == 2 and shape[1] > 1 else 1
    size = os.path.getsize(path)
    with open(path, "rb") as f:
        head = f.read(1 << 16)
    lines = [ln for ln in head.split(b"\n")[1:-1] if ln and not ln.startswith(b"#")]
    if not lines:
        return 0, 1
    per = sum(len(ln) + 1 for ln in lines) / len(lines)
    if format == "generic-csv":  # any delimiter; the columns past the time, at most six channels
        from imunoise.analysis.io.genericcsv import _guess_delimiter

        text = lines[-1].decode("latin-1")
        return int(size / per), max(1, min(6, len(text.split(_guess_delimiter(text))) - 1))
    return int(size / per), max(1, lines[-1].count(b",") - 1)


__all__ = ["open_chunks", "Chunked", "CHUNKED", "size_of"]
