"""Apache Parquet: columns ``t`` (s), ``gx gy gz`` (rad/s), ``ax ay az`` (m/s^2), optional ``temp`` (degC).

What acquisition writes. The reader is liberal: names are matched case-insensitively, extra
columns are ignored (and listed in ``meta["ignored_columns"]``), the time may be ``t``/``time``
in s or ``t_ns``/``timestamp_ns`` (integers, ns; or an Arrow timestamp column), float32 channels
are widened to float64, ``temperature`` is read as ``temp``.

Limits: before anything is allocated or decoded, the footer's row count times the columns read
and the column chunks' declared uncompressed sizes are checked against the bytes they take in the
file (at most ``_common.BOMB_RATIO`` = 200x, beyond a floor of 64 MiB) and against the memory
budget (half the physical memory): a small file cannot claim gigabytes. The page headers inside
the chunks (what pyarrow allocates each page from) are not parsed here; pyarrow checks them
against the chunk sizes.

Memory and speed: row group by row group into one pre-faulted float64 buffer
(:mod:`imunoise.analysis._memory`). Plain, uncompressed float64 chunks without nulls (what :func:`write`
and acquisition write) are read from the file straight into it (:mod:`imunoise.analysis.io._parquet_plain`,
one ``preadv`` per chunk: 0.25 s for the 12 h bench file against 0.35-0.45 s through pyarrow);
the other chunks are decoded by pyarrow (in parallel when compressed) and copied in: the peak is
the result plus one row group, never the whole Arrow table next to its NumPy copy. The buffer
is (c, n + 1) with channel j at ``[j, 1:]``: ``data`` is (n, c) with contiguous columns, each with
a spare slot before it, so the deviation engine can integrate the phase in place when the caller
owns the recording (``imunoise.analysis.deviation.kernels.spare_slot_phase``; the pipeline does). Float columns are viewed through their Arrow buffers, not
``Array.to_numpy``, which imports pandas (0.2 s of every fresh process).
"""

from __future__ import annotations

import os

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis import _memory
from imunoise.analysis.io import _common, _parquet_meta, _parquet_plain
from imunoise.analysis.types import CHANNELS, Recording

NAME = "parquet"
MAGIC = b"PAR1"
TIME_S = ("t", "time", "t_s", "time_s")
TIME_NS = ("t_ns", "timestamp_ns", "time_ns", "timestamp")
TEMP = ("temp", "temperature", "temp_c")


def sniff(path) -> bool:
    return _common.head(path, 4) == MAGIC


def read(path, *, gyro_unit: str | None = None, accel_unit: str | None = None, time_unit: str | None = None,
         _row_groups=None, _opened=None, **_) -> Recording:
    """Read a Parquet recording; ``gyro_unit`` / ``accel_unit`` / ``time_unit`` (``deg/s``, ``g``,
    ``ms``, ...) when its samples or times are not SI (converted in place, keeping the layout).
    ``_opened``: what :func:`open_file` gave for this path, for a reader of one row group after
    another (:mod:`imunoise.analysis.io.chunks`), whose footer is then parsed once, not per group
    (14 ms for 83 row groups: a second per pass over a 24 h, 1 kHz file)."""
    p, pf, ident = _opened if _opened is not None else open_file(path)
    names = pf.schema_arrow.names
    low = {}
    for nm in names:
        low.setdefault(nm.strip().lower(), nm)
    channels = [c for c in CHANNELS if c in low]
    tcol = next((low[c] for c in TIME_S if c in low), None)
    tns = None if tcol else next((low[c] for c in TIME_NS if c in low), None)
    if (tcol is None and tns is None) or not channels:
        raise InputError(path, f"unknown columns: found {', '.join(names)}; expected t (s) or t_ns, "
                               f"{', '.join(CHANNELS)} (optional: temp)")
    tempcol = next((low[c] for c in TEMP if c in low), None)
    groups = range(pf.metadata.num_row_groups) if _row_groups is None else list(_row_groups)
    n = sum(pf.metadata.row_group(g).num_rows for g in groups)  # _row_groups: a part (io.describe)
    if n == 0:
        raise InputError(path, "no samples (0 rows)")
    want = [low[c] for c in channels] + [x for x in (tcol, tns, tempcol) if x is not None]
    _check_sizes(path, p, pf, groups, want, n)

    def as_float(chunk, name):
        import pyarrow as pa

        if pa.types.is_timestamp(chunk.type) or pa.types.is_integer(chunk.type):
            raise InputError(path, f"expected numbers in SI units, found {chunk.type}", column=name)
        if chunk.null_count:
            if name == tcol:
                raise InputError(path, f"{chunk.null_count} missing timestamp(s) (nulls)", column=name)
            # a missing sample (pandas writes NaN as null) is a NaN, as an empty CSV cell is: the
            # checks report it and split the recording there
            try:
                return chunk.cast(pa.float64()).fill_null(float("nan")).to_numpy(zero_copy_only=False)
            except (pa.ArrowException, ValueError) as e:
                raise InputError(path, f"not numeric ({chunk.type}): {' '.join(str(e).split())[:120]}", column=name) from None
        if pa.types.is_float64(chunk.type) or pa.types.is_float32(chunk.type):
            dt = np.float64 if pa.types.is_float64(chunk.type) else np.float32
            return np.frombuffer(chunk.buffers()[1], dtype=dt, count=len(chunk), offset=chunk.offset * dt().itemsize)
        try:
            return np.asarray(chunk.cast(pa.float64()).to_numpy(zero_copy_only=False))
        except (pa.ArrowException, ValueError) as e:
            raise InputError(path, f"not numeric ({chunk.type}): {' '.join(str(e).split())[:120]}", column=name) from None

    tbuf = _memory.Deferred(n) if tcol is not None else None
    t = None if tbuf is None else tbuf.array
    ns = np.empty(n, dtype=np.int64) if tns is not None else None
    dbuf = _memory.Deferred((len(channels), n + 1))
    data = dbuf.array[:, 1:].T  # (n, c), contiguous columns with a spare slot
    temp = np.empty(n) if tempcol is not None else None
    dests = {low[c]: data[:, j] for j, c in enumerate(channels)}  # column name -> where its rows go
    dests.update({nm: a for nm, a in ((tcol, t), (tns, ns), (tempcol, temp)) if nm is not None})

    def convert(name, chunk):
        """One Arrow chunk of column ``name`` as the NumPy values its destination takes."""
        import pyarrow as pa

        if name == tns:
            col = chunk
            if pa.types.is_timestamp(col.type):
                col = col.cast(pa.timestamp("ns")).cast(pa.int64())
            elif not pa.types.is_integer(col.type):
                raise InputError(path, f"expected integer nanoseconds, found {col.type}", column=name)
            ci = col.cast(pa.int64())
            if ci.null_count:
                raise InputError(path, f"{ci.null_count} missing timestamp(s) (nulls)", column=name)
            return np.frombuffer(ci.buffers()[1], dtype=np.int64, count=len(ci), offset=ci.offset * 8)
        if name == tempcol and chunk.null_count:  # a device may not report temperature in every sample
            return chunk.cast(pa.float64()).fill_null(float("nan")).to_numpy(zero_copy_only=False)
        return as_float(chunk, name)

    # Arrow's decoding threads pay off for compressed pages; plain uncompressed ones (what
    # write() makes) are a copy, and the threads would only compete with the analysis starting
    # up beside the read (analysis.pipeline._WarmUp): measured 0.11 s of 1.5 s for the 12 h file
    col0 = pf.metadata.row_group(groups[0] if len(groups) else 0).column(0)
    threads = col0.compression not in ("UNCOMPRESSED", "NONE")
    # plain float64 chunks (what write() makes) go from the file straight into their destination
    # (analysis.io._parquet_plain); the rest, and any chunk it declines, through pyarrow
    direct = _Direct.open(path, p, pf, [nm for nm in want if nm != tns], ident)
    filler = _Populate(pf, groups, n, len(channels), tbuf, dbuf)
    pos = 0
    try:
        for g in groups:
            pos = _row_group(path, pf, g, pos, want, dests, convert, direct, threads)
    finally:
        filler.stop()
        if direct is not None:
            direct.close()
    if pos != n:
        raise InputError(path, f"row groups hold {pos} rows, the footer says {n}")
    if tns is not None:
        t = (ns - ns[0]).astype(np.float64) * 1e-9
        del ns
    _common.check_time(path, t, column=tcol or tns)
    used = {tcol, tns, tempcol} | {low[c] for c in channels}
    ignored = [nm for nm in names if nm not in used]
    meta = {}
    kv = pf.schema_arrow.metadata or {}
    if b"imunoise" in kv:
        import json

        try:
            meta["file_meta"] = json.loads(kv[b"imunoise"])
        except ValueError:
            pass
    rec = _common.recording(path, NAME, t, data, channels, temp, ignored_columns=ignored or None, **meta)
    return _common.in_units(path, rec, gyro_unit, accel_unit, time_unit)


def open_file(path):
    """``(path, file, identity)``: the file's footer as the reader uses it (its own parse for a
    flat file, :mod:`imunoise.analysis.io._parquet_meta`; else ``pyarrow.parquet.ParquetFile``),
    after the checks that keep pyarrow's accessors from aborting; InputError for what is not a
    readable Parquet file. The identity (:func:`_identity`) is that of the file the footer came from."""
    p = _common.check_file(path)
    if not sniff(p):
        what = _common.magic_kind(_common.head(p))
        raise InputError(path, f"not a Parquet file ({what[0] if what else 'no PAR1 signature'})")
    ident = _identity(os.stat(p))  # the file whose footer is read; every later open must find it
    bad, meta, leaves = _parquet_plain.parse_footer(p)  # before pyarrow's accessors, which abort on these
    if bad:
        raise InputError(path, f"damaged Parquet footer: {bad}")
    # a flat file's footer as parsed here; pyarrow is imported only for a chunk that needs decoding
    pf = None if meta is None else _parquet_meta.footer(p, meta, leaves)
    if pf is None:
        pf = _arrow_file(path, p, ident)
    else:
        pf.ident = ident
    return p, pf, ident


def _identity(st) -> tuple:
    """What tells a file from its replacement (or from itself rewritten): device, inode, size, mtime."""
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns


def _changed(path) -> InputError:
    return InputError(path, "the file changed while it was read (replaced or rewritten); read it again once "
                            "it is complete")


def _arrow_file(path, p, ident=None):
    """``p`` opened by pyarrow (``ParquetFile``), or an InputError saying why it cannot be; with
    ``ident`` (:func:`_identity` of the file first read), an InputError if the path now names
    another file or the file changed (pyarrow opens by path, after the footer was read here)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        pf = pq.ParquetFile(p, memory_map=True)
    except (pa.ArrowException, OSError, ValueError) as e:  # ValueError: a column name that is not UTF-8, say
        raise InputError(path, f"unreadable Parquet file: {' '.join(str(e).split())[:150]}") from None
    try:
        same = ident is None or _identity(os.stat(p)) == ident
    except OSError:
        same = False
    if not same:
        raise _changed(path)
    return pf


def _check_sizes(path, p, pf, groups, want, n) -> None:
    """The footer's claims against the file, before any buffer is allocated or page decoded
    (:func:`imunoise.analysis.io._common.check_claim`): the rows times the columns read (the
    float64 buffers the reader allocates, one more for a time in ns) and the declared uncompressed
    size of the column chunks read, against the bytes those chunks take in the file."""
    md = pf.metadata
    idx = {md.schema.column(i).path: i for i in range(md.num_columns)}
    cols = [idx[nm] for nm in want if nm in idx]
    stored = unpacked = 0
    for g in groups:
        rg = md.row_group(g)
        for i in cols:
            cc = rg.column(i)
            stored += max(int(cc.total_compressed_size or 0), 0)
            unpacked += max(int(cc.total_uncompressed_size or 0), 0)
    stored = min(stored, os.path.getsize(p))  # the footer's own figure may lie too
    held = int(n) * 8 * (len(want) + 1)
    claimed = max(held, unpacked)
    what = (f"{n} rows of {len(want)} columns" if held >= unpacked
            else f"column chunks declaring {_common.human_bytes(unpacked)}")
    _common.check_claim(path, what, claimed, stored)


class _Populate:
    """Faults in the sample buffers' pages on a helper thread, row group by row group from the
    last one back (:class:`imunoise.analysis._memory.Deferred`): the kernel zeroes pages on the
    other core while the reader copies from the first (``preadv`` releases the GIL, so does
    ``madvise`` through ctypes), and the reader faults its own pages until the two meet.

    Why from the end: in the reader's order the helper was soon overtaken, after which both
    faulted pages of the same row group, or the reader waited on pages the helper had under way;
    starting at opposite ends, each page is faulted once, by one of them (``io.read`` of the 12 h,
    200 Hz bench file, warm: 0.14-0.15 s against 0.17-0.19 s, six reads each of three processes)."""

    def __init__(self, pf, groups, n, c, tbuf, dbuf):
        import threading

        self._halt = False
        self._spans = []
        tbuf = tbuf if tbuf is not None and tbuf.deferred else None  # a small one is already there
        dbuf = dbuf if dbuf.deferred else None
        pos = 0
        for g in groups:
            k = pf.metadata.row_group(g).num_rows
            if tbuf is not None:
                sz = tbuf.array.itemsize
                self._spans.append((tbuf, pos * sz, (pos + k) * sz))
            if dbuf is not None:
                sz = dbuf.array.itemsize
                for j in range(c):  # channel j's rows live at [j, 1 + pos ...] of the (c, n + 1) buffer
                    off = (j * (n + 1) + 1 + pos) * sz
                    self._spans.append((dbuf, off - (sz if pos == 0 else 0), off + k * sz))
            pos += k
        self._spans.reverse()  # from the last row group back: see the class
        self._thread = None
        if self._spans:
            self._thread = threading.Thread(target=self._run, name="imunoise-populate", daemon=True)
            self._thread.start()

    def _run(self):
        for buf, a, b in self._spans:
            if self._halt or not buf.populate(a, b):
                return

    def stop(self):
        self._halt = True
        if self._thread is not None:
            self._thread.join()


class _Direct:
    """Plain float64 column chunks read from the file itself (:mod:`imunoise.analysis.io._parquet_plain`)."""

    def __init__(self, leaves, file, map_):
        self.leaves, self.file, self.fd, self.map = leaves, file, file.fileno(), map_

    @classmethod
    def open(cls, path, p, pf, names, ident) -> "_Direct | None":
        """None where it cannot be used (no ``os.preadv``, no such columns, the file will not map):
        pyarrow then reads everything. InputError if ``p`` is no longer the file whose footer was
        read (``ident``)."""
        import mmap

        leaves = {}
        for i in range(pf.metadata.num_columns):
            sc = pf.schema.column(i)
            if sc.path == sc.name:  # a top-level column, not a field of a nested one
                leaves.setdefault(sc.name, (i, sc.max_definition_level, sc.max_repetition_level))
        leaves = {nm: leaves[nm] for nm in names if nm in leaves}
        if not leaves or not hasattr(os, "preadv"):
            return None
        try:
            f = open(p, "rb", buffering=0)
        except OSError:
            return None
        if _identity(os.fstat(f.fileno())) != ident:
            f.close()
            raise _changed(path)
        try:
            return cls(leaves, f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ))
        except (OSError, ValueError):
            f.close()
            return None

    def read(self, rg, name, dest) -> bool:
        """Row group ``rg``'s chunk of column ``name`` into ``dest``; False if it is not one we read."""
        if name not in self.leaves or len(dest) != rg.num_rows:
            return False
        i, max_def, max_rep = self.leaves[name]
        col = rg.column(i)
        return _parquet_plain.chunk_ok(col, max_def, max_rep) \
            and _parquet_plain.read_chunk(self.map, self.fd, col, max_def, dest)

    def close(self):
        self.map.close()
        self.file.close()


def _row_group(path, pf, g, pos, want, dests, convert, direct, threads) -> int:
    """Read row group ``g`` into ``dests`` (column name -> array) from row ``pos``; the next row."""
    rg = pf.metadata.row_group(g)
    k = rg.num_rows
    rest = [nm for nm in want if direct is None or not direct.read(rg, nm, dests[nm][pos:pos + k])]
    if rest:
        import pyarrow as pa

        if isinstance(pf, _parquet_meta.Footer) and pf._arrow is None:
            pf._arrow = _arrow_file(path, pf.path, pf.ident)  # a chunk to decode: now pyarrow opens the file
        try:
            tab = pf.read_row_group(g, columns=rest, use_threads=threads)
        except (pa.ArrowException, OSError) as e:
            raise InputError(path, f"unreadable row group {g}: {' '.join(str(e).split())[:150]}") from None
        k = tab.num_rows
        for name in rest:
            q = pos
            for chunk in tab.column(name).chunks:
                m = len(chunk)
                dests[name][q:q + m] = convert(name, chunk)
                q += m
        del tab
    return pos + k


def write(rec: Recording, path, *, compression: str | None = None, row_group_size: int = 1 << 20, **_) -> None:
    """Write ``t``, the channels and ``temp`` (float64); JSON-able ``rec.meta`` goes in the schema metadata.

    By default the float columns are stored PLAIN and uncompressed (``compression`` names one
    codec for all columns instead, e.g. ``"snappy"``, pyarrow's default). Why: sensor samples
    are noise in their low bits, so Snappy saves ~4 % of the 12 h, 200 Hz bench record (467 MB
    against 484 MB) and dictionary encoding gives up after the first page, while decoding them
    costs a third of reading the file back (io.read of that record: 0.46 s Snappy, 0.33 s plain;
    ``python -m bench analyze`` prints both).
    """
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    cols = {"t": pa.array(np.asarray(rec.t, dtype=np.float64))}
    for j, c in enumerate(rec.channels):
        cols[c] = pa.array(np.ascontiguousarray(rec.data[:, j], dtype=np.float64))
    if rec.temp is not None:
        cols["temp"] = pa.array(np.asarray(rec.temp, dtype=np.float64))
    table = pa.table(cols)
    try:
        meta = json.dumps({"source": rec.source, **{k: v for k, v in rec.meta.items() if k != "format"}})
        table = table.replace_schema_metadata({"imunoise": meta})
    except (TypeError, ValueError):
        pass
    if compression is None:
        pq.write_table(table, path, compression="none", use_dictionary=False, row_group_size=row_group_size,
                       **page_options(row_group_size))
    else:
        pq.write_table(table, path, compression=compression, row_group_size=row_group_size)


def page_options(row_group_size: int = 1 << 20) -> dict:
    """Data pages of a whole column chunk (up to 64 MiB) for plain uncompressed columns.

    Why: Arrow cuts pages at 20 000 rows by default, so a 12 h, 200 Hz recording has ~3 000 pages
    whose headers the fast reader (analysis.io._parquet_plain) parses in Python, beside the
    analysis starting up; one page per chunk makes that ~60. Nothing is lost: the page index
    only helps filtered reads, and every reader decodes a page this size (8 MiB per 2^20
    rows). A pyarrow without ``max_rows_per_page`` gets only the byte limit.
    """
    import inspect

    import pyarrow.parquet as pq

    opts = {"data_page_size": 1 << 26}
    try:
        if "max_rows_per_page" in inspect.signature(pq.ParquetWriter.__init__).parameters:
            opts["max_rows_per_page"] = int(row_group_size)
    except (TypeError, ValueError):  # a signature inspect cannot read: the byte limit alone
        pass
    return opts
