"""A run directory read in blocks (issue #23): what :func:`imunoise.analysis.io.chunks.open_chunks`
gives for ``rundir``, block by block what :func:`imunoise.analysis.io.rundir.read` gives whole.

The whole-run reader joins the data files in order, keeps the segments asked for
(``segments``), and where the times do not increase throughout (a time repeated, a file that
overlaps the one before) sorts the rows by time, then by their values, and drops the rows
written twice (same time, same values), before it interpolates the temperature's gaps. In blocks:

1. One read of the times and the temperature alone (and the segment, to filter), file by file:
   the rows kept, each file's first and last time, whether the times increase throughout.
2. Where they do, the blocks are the files' batches in order; each block's temperature gaps are
   interpolated between the same neighbours as the whole run's (the first read found them).
3. Where they do not, the blocks come from a merge of the files (:func:`_merged`): each file's
   times must not decrease within it (else the run is read whole); a file is opened when the
   merge reaches its first time, and a block holds every row earlier than the first time any
   open file or file still to open can give, sorted and rid of rows written twice as the whole
   run is. A second read (all columns, merged) then counts the rows and finds the temperature's
   neighbours in that order, and where a later read may start: each place where nothing was
   pending and the files before were all read (a part of the run, such as a temperature segment,
   is read from the last such place before it). Files are opened in the order of their first
   times, so the memory is a batch per file open at once: two where one file overlaps the next,
   or one spans many.

A data file damaged past its footer (a page that does not decode) is read by the reader up to
the batch the damage is in (its batches are :data:`imunoise.analysis.io.rundir.BATCH_ROWS` rows,
the same here) and listed in ``meta["skipped_files"]``. In blocks, damage met by the reads made
at the start is read round the same way at once; damage in a column those reads do not decode (a
channel) is met in a later read, which raises :class:`Damaged`: the pipeline opens the run again
with that file read as far (:meth:`Damaged.reopen`) and starts its analysis again.

``host_time`` (the receive times as arrays in ``meta``) is not for an analysis: a run read with it
is read whole.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.types import CHANNELS, Recording


class Damaged(InputError):
    """A data file that does not decode past its footer, met in a block: the whole-run reader keeps
    its batches before the damage and lists it in ``skipped_files``. :meth:`reopen` gives the run in
    blocks again, that file read as far (an analysis started on the blocks is started again)."""

    def __init__(self, run, fl, batches: int, problem: str):
        super().__init__(run, f"data file {fl.path.name} is damaged past its footer ({problem[:150]})")
        self.file, self.batches, self.damage = fl.path, batches, problem
        self.reopen = None  # set by run_dir: () -> Chunked

    def __reduce__(self):  # across processes (a queue's worker): the InputError it also is
        return InputError, (self.path, self.problem)


@dataclass
class _File:
    path: Path
    temp: bool  # has a temperature column
    segment: bool  # has a segment column
    rows: int = 0  # rows kept (after the segment filter), from the first read
    first: float = np.inf  # its smallest time kept
    last: float = -np.inf  # its last time kept
    sorted: bool = True  # times do not decrease within it
    stop: int | None = None  # batches to read of a damaged file (as many as decode), None: all


def run_dir(path, opts):
    """:class:`~imunoise.analysis.io.chunks.Chunked` blocks of a run directory (module docstring)."""
    from imunoise.analysis.io import rundir
    from imunoise.analysis.io._common import check_claim

    extra = {k for k, v in opts.items() if k not in ("progress", "segments", "_damaged") and v not in (None, False)}
    if extra:
        raise InputError(path, f"a run directory is read in blocks without the reader's options {', '.join(sorted(extra))} "
                               "(given): read whole")
    run = Path(path)
    man = rundir.read_manifest(run)
    want = None if opts.get("segments") is None else sorted(rundir._segments(run, opts["segments"]))
    files = rundir.data_files(run)
    found, skipped = rundir.footers(files)
    usable = [_File(f, "temp" in have, "segment" in have) for f, _md, have in found]
    if not usable:
        raise InputError(run, "no samples recorded yet" if not skipped else
                         f"no readable data files ({skipped[0]['file']}: {skipped[0]['problem']})")
    footer_rows = sum(md.num_rows for _f, md, _have in found)
    check_claim(run, f"{footer_rows} rows in {len(usable)} data file(s)", footer_rows * 8 * 10,
                sum(fl.path.stat().st_size for fl in usable), budget=float("inf"))
    damaged = dict(opts.get("_damaged") or {})  # file -> (batches read, problem): met before, read as far
    for fl in usable:
        fl.stop = damaged.get(fl.path, (None,))[0]
    try:
        return _open(path, run, man, files, usable, skipped, want, damaged)
    except Damaged as e:  # in the reads made here: again, that file read as far as it goes
        return run_dir(path, {**opts, "_damaged": {**damaged, e.file: (e.batches, e.damage)}})


def _open(path, run, man, files, usable, skipped, want, damaged):
    from imunoise.analysis.io.chunks import Chunked, interp_across

    meta = {k: v for k, v in man.items() if k != "schema"}
    skipped = skipped + [{"file": fl.path.name, "problem": damaged[fl.path][1]} for fl in usable if fl.path in damaged]
    meta.update({"run_dir": str(run), "manifest_schema": man.get("schema"), "skipped_files": skipped,
                 "data_files": len(files)})

    # 1. the times (and temperature) alone, file by file
    increasing, prev, pos = True, -np.inf, 0
    firsts, lasts = [], []  # the first and last finite temperature of each batch: (row, value)
    starts = []  # each file's first row in the run
    for fl in usable:
        starts.append(pos)
        for b in _batches(run, fl, ("t", "temp"), want):
            t = b["t"]
            if not np.isfinite(t).all():  # the whole-run reader refuses it, with the sample's number
                raise InputError(run, "a time in the run is not a finite number: the reader sorts such a run to "
                                      "refuse it")
            if len(t):
                step = np.diff(t)
                if (fl.rows and t[0] < fl.last) or np.any(step < 0):
                    fl.sorted = False
                increasing = increasing and t[0] > prev and bool(np.all(step > 0))
                prev = fl.last = float(t[-1])
                fl.first = min(fl.first, float(t.min()))
            _temp_ends(b["temp"], pos, firsts, lasts)
            fl.rows += len(t)
            pos += len(t)
    rows = pos
    if rows == 0:
        raise InputError(run, "no samples in the segments asked for" if want is not None else "no samples recorded yet")
    if not increasing:
        bad = next((fl for fl in usable if not fl.sorted), None)
        if bad is not None:
            raise InputError(path, f"the times of data file {bad.path.name} go back within it: the reader sorts such "
                                   "a run, which needs all of it in memory")
        meta["reordered"] = True
        # 2. the run's own order: its rows and the temperature's ends counted again, merged, and
        # where a read may start (nothing pending, the files before all read: a part of the run
        # read from there, not from its start)
        firsts, lasts, at = [], [], [0, -np.inf]  # the rows so far, the last time
        cuts = []  # (first row, files opened before it, the time before it)
        for b in _merged(run, usable, ("t", *CHANNELS, "temp"), want, cut=lambda i: cuts.append((*at, i))):
            _temp_ends(b["temp"], at[0], firsts, lasts)
            at = [at[0] + len(b["t"]), float(b["t"][-1])]
        rows = at[0]
    any_temp = bool(firsts)

    def block(pos, b):
        t = b["t"]
        k = len(t)
        data = np.empty((k, len(CHANNELS)), order="F")
        for i, c in enumerate(CHANNELS):
            data[:, i] = b[c]
        temp = None
        if any_temp:
            tp = b["temp"]
            ok = np.isfinite(tp)
            if not ok.all():
                tp = interp_across(np.arange(pos, pos + k), tp, ok, [p for p in lasts if p[0] < pos][-1:],
                                   [p for p in firsts if p[0] >= pos + k][:1])
            temp = tp
        return Recording(t=t, data=data, channels=CHANNELS, temp=temp, source=str(run), meta=dict(meta))

    changed = InputError(path, "the run's data files changed while it was read")

    def numbered(blocks, pos, last_t, strict):
        for b in blocks:
            t = b["t"]
            if not len(t):
                continue
            if not t[0] > last_t or (strict and not np.all(np.diff(t) > 0)):  # not what the first reads saw
                raise changed
            last_t = float(t[-1])
            yield pos, block(pos, b)
            pos += len(t)
        if pos != rows:
            raise changed

    def in_order(row):
        fk = max(0, int(np.searchsorted(starts, row, side="right")) - 1)  # the file that holds the row
        last_t = usable[fk - 1].last if fk > 0 and starts[fk] > 0 else -np.inf
        cols = ("t", *CHANNELS, "temp")
        return numbered((b for fl in usable[fk:] for b in _batches(run, fl, cols, want)), starts[fk], last_t, True)

    def merged(row):  # from the last place before the row where nothing was pending
        pos, last_t, opened = max((c for c in cuts if c[0] <= row), default=(0, -np.inf, 0), key=lambda c: c[0])
        return numbered(_merged(run, usable, ("t", *CHANNELS, "temp"), want, start=opened), pos, last_t, False)

    def reopening(read):
        def from_row(row):
            try:
                yield from read(row)
            except Damaged as e:  # past the reads made at the start (a column they do not read)
                more = {**damaged, e.file: (e.batches, e.damage)}
                e.reopen = lambda: run_dir(path, {"segments": want, "_damaged": more})
                raise
        return from_row

    return Chunked.numbered(str(path), "rundir", tuple(CHANNELS), int(rows),
                            reopening(in_order if increasing else merged))


def _temp_ends(tp, pos, firsts, lasts) -> None:
    ok = np.flatnonzero(np.isfinite(tp))
    if ok.size:
        firsts.append((pos + int(ok[0]), float(tp[ok[0]])))
        lasts.append((pos + int(ok[-1]), float(tp[ok[-1]])))


def _batches(run, fl: _File, columns, want):
    """A data file's batches as ``{column: float64 array}`` (``temp`` NaN where the file has none),
    the segments asked for kept as the whole-run reader keeps them (a file without a segment
    column then gives nothing), as many as the reader reads of a damaged file (``fl.stop``).
    :class:`Damaged` where a batch does not decode."""
    import pyarrow.parquet as pq

    from imunoise.analysis.io.rundir import BATCH_ROWS  # the reader's own batches

    if want is not None and not fl.segment:
        return
    cols = [c for c in columns if c != "temp" or fl.temp] + (["segment"] if want is not None else [])
    k = 0
    try:
        if fl.stop == 0:
            return
        pf = pq.ParquetFile(fl.path)
        for b in pf.iter_batches(batch_size=BATCH_ROWS, columns=cols):
            k += 1
            arrs = {name: b.column(i).to_numpy(zero_copy_only=False) for i, name in enumerate(cols)}
            if want is not None:
                mask = np.isin(arrs.pop("segment"), want)
                if not mask.any():
                    continue
                arrs = {c: v[mask] for c, v in arrs.items()}
            out = {c: np.asarray(v, dtype=np.float64) for c, v in arrs.items()}
            if "temp" in columns and "temp" not in out:
                out["temp"] = np.full(len(out["t"]), np.nan)
            yield out
            if fl.stop is not None and k >= fl.stop:
                return
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - ArrowException, OSError: a file damaged past its footer
        raise Damaged(run, fl, k, " ".join(str(e).split())[:200]) from None  # k batches decoded before


def _merged(run, files, columns, want, *, start: int = 0, cut=None):
    """The rows of ``files`` (each with its times not decreasing) in the whole-run reader's order:
    by time, then by the values of the channels in order, rows of equal time and values once (the
    first in the files' order), as ``{column: array}`` blocks (module docstring, 3). ``cut(i)``
    is called where no row is pending and the files to open are the ``i``-th on in the order of
    their first times: a merge called with ``start=i`` gives the rows from there on."""
    import bisect

    # files opened in the order of their first times (a file that spans the run is open beside
    # one other at a time, however many it spans), the open ones kept in the files' order: rows
    # of equal time and values go out in that order, as the reader's stable sort keeps them
    opening = sorted(range(len(files)), key=lambda i: (files[i].first, i))
    streams = []  # [file index, batches, pending rows {column: array}, done], by file index
    nxt = start

    def load(s) -> None:
        try:
            b = next(s[1])
        except StopIteration:
            s[3] = True
            return
        if len(s[2]["t"]) and len(b["t"]) and b["t"][0] < s[2]["t"][-1]:
            raise InputError(run, "the run's data files changed while it was read")
        s[2] = b if not len(s[2]["t"]) else {c: np.concatenate([s[2][c], b[c]]) for c in b}

    def take(bound) -> dict | None:
        """Every pending row earlier than ``bound``, sorted as the reader sorts; None if none."""
        parts = []
        for s in streams:
            k = len(s[2]["t"]) if bound == np.inf else int(np.searchsorted(s[2]["t"], bound, side="left"))
            if k:
                parts.append({c: v[:k] for c, v in s[2].items()})
                s[2] = {c: v[k:] for c, v in s[2].items()}
        return _sorted({c: np.concatenate([p[c] for p in parts]) for c in columns}) if parts else None

    empty = {c: np.empty(0) for c in columns}
    while True:
        for s in streams:
            while not s[3] and not len(s[2]["t"]):
                load(s)
        streams = [s for s in streams if len(s[2]["t"]) or not s[3]]
        open_at = files[opening[nxt]].first if nxt < len(files) else np.inf
        stream_at = min((s[2]["t"][-1] for s in streams if not s[3]), default=np.inf)
        bound = min(open_at, stream_at)
        if nxt < len(files) and open_at <= stream_at:  # a file that may hold rows before any pending:
            out = take(open_at)  # what no file can come before goes out first
            if out is not None:
                yield out
                continue
            if not streams and cut is not None and nxt > 0:
                cut(nxt)  # nothing pending, the files before all read: a read may start here
            i = opening[nxt]
            bisect.insort(streams, [i, _batches(run, files[i], columns, want), dict(empty), False], key=lambda s: s[0])
            nxt += 1
            continue
        out = take(bound)
        if out is not None:
            yield out
            continue
        if bound == np.inf:
            return
        for s in streams:  # every pending row is at the bound: more of the files that set it
            if not s[3] and s[2]["t"][-1] == bound:
                load(s)


def _sorted(b: dict) -> dict:
    """A block by time, then by the channels' values (:func:`imunoise.analysis.io.rundir.sort_order`,
    as the whole-run reader sorts), without the rows that repeat the one before it in time and
    every value (a sample written twice)."""
    from imunoise.analysis.io.rundir import first_copies, sort_order

    t = b["t"]
    if np.all(np.diff(t) > 0):
        return b
    data = np.column_stack([b[c] for c in CHANNELS])
    order = sort_order(t, data)
    keep = first_copies(t[order], data[order])
    return {c: v[order][keep] for c, v in b.items()}
