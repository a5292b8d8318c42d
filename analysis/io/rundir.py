"""An acquisition run directory (what ``imunoise acquire`` writes), read as one recording.

Layout (written by :mod:`imunoise.acquisition.store`)::

    RUN/manifest.json                       {"schema": "imunoise.run/1", device, started, stopped, counters, ...}
    RUN/data/0000000000-0000000000.parquet  samples, one file per flushed chunk or compacted range
    RUN/events.jsonl                        connects, disconnects, gaps, errors (one JSON object a line)

Data files are Parquet with columns ``t`` (s since the run started), ``gx gy gz`` (rad/s),
``ax ay az`` (m/s^2), ``temp`` (degC, NaN where not reported), ``device_time`` (s, NaN),
``counter`` (int64, -1), ``host_mono`` and ``host_wall`` (s: receive time on the host's monotonic
and wall clocks), ``segment`` (int32: one per daemon process that wrote to the run). The file name
``FIRST-LAST`` gives the chunk sequence numbers it holds; a file whose range lies inside another's
is a leftover of an interrupted compaction and is skipped (its rows are in the larger file). Every
file is complete (written under a temporary dot-name, fsynced, renamed), so ``pandas.read_parquet(RUN
+ "/data")`` works too; only this reader removes such leftovers. The data files' footers are checked before the arrays
are allocated: their row counts may not claim more than 200x the files' bytes (beyond 64 MiB)
nor more than the memory budget (``imunoise.analysis.io._common.check_claim``). Where the times
do not increase throughout (a file overlapping the one before, a time repeated) the rows are
sorted by time, then by their values (:func:`sort_order`), and a row equal to the one before it in
time and every value (written twice) is dropped; ``meta["reordered"]`` says so. The bounded-memory
path reads a run in blocks with the same result (:mod:`imunoise.analysis.io._chunks_run`).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.types import CHANNELS, Recording

NAME = "rundir"
SCHEMA = "imunoise.run/1"
MANIFEST = "manifest.json"
DATA_DIR = "data"
EVENTS = "events.jsonl"
#: columns of every data file, in order
COLUMNS = ("t",) + CHANNELS + ("temp", "device_time", "counter", "host_mono", "host_wall", "segment")
#: rows per batch read from a data file; the reader in blocks reads the same batches (so that a
#: damaged file gives both its batches before the damage, :mod:`imunoise.analysis.io._chunks_run`)
BATCH_ROWS = 1 << 18
_NAME_RE = re.compile(r"^(\d{10})-(\d{10})\.parquet$")


def chunk_name(first: int, last: int) -> str:
    """File name of the data file holding chunks ``first..last`` (inclusive)."""
    return f"{first:010d}-{last:010d}.parquet"


def parse_chunk_name(name: str) -> tuple[int, int] | None:
    m = _NAME_RE.match(name)
    if not m:
        return None
    a, b = int(m.group(1)), int(m.group(2))
    return (a, b) if a <= b else None


def data_files(run_dir, *, with_covered: bool = False):
    """Data files of a run in chunk order, as ``[(first, last, path)]``.

    Files whose range lies inside another file's range (left by a compaction that was
    interrupted between writing the merged file and deleting its inputs) are left out unless
    ``with_covered``; they are returned as a second list when it is True.
    """
    d = Path(run_dir) / DATA_DIR
    items = []
    if d.is_dir():
        for p in d.iterdir():
            r = parse_chunk_name(p.name)
            if r is not None and p.is_file():
                items.append((r[0], r[1], p))
    # widest first for equal starts, so covered files are seen after their cover
    items.sort(key=lambda x: (x[0], -x[1]))
    keep, covered = [], []
    reach = -1
    for a, b, p in items:
        if b <= reach:
            covered.append((a, b, p))
            continue
        keep.append((a, b, p))
        reach = b
    return (keep, covered) if with_covered else keep


def read_manifest(run_dir) -> dict:
    from imunoise.analysis._files import read_json

    p = Path(run_dir) / MANIFEST
    if not p.exists():
        raise InputError(run_dir, "not an acquisition run directory (no manifest.json)")
    man = read_json(p, "run manifest")
    if not isinstance(man, dict) or not str(man.get("schema", "")).startswith("imunoise.run/"):
        raise InputError(p, f"not an imunoise run manifest (schema {man.get('schema') if isinstance(man, dict) else None!r}, "
                            f"expected {SCHEMA!r})")
    return man


def sniff(path) -> bool:
    p = Path(path)
    if not p.is_dir() or not (p / MANIFEST).is_file():
        return False
    try:
        read_manifest(p)
    except InputError:
        return False
    return True


def _segments(run: Path, segments) -> set:
    """The segment numbers asked for: an int, text like ``"0,2"`` (a command line) or integers."""
    items = segments.replace(";", ",").split(",") if isinstance(segments, str) else \
        [segments] if isinstance(segments, (int, float)) else segments
    try:
        items = list(items)
        out = set()
        for s in items:
            f = float(s.strip()) if isinstance(s, str) else s
            if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) or f != int(f) or f < 0:
                raise ValueError
            out.add(int(f))
    except (TypeError, ValueError):
        raise InputError(run, f"option segments wants segment numbers (0, 1, ...: an integer, a list, or text "
                              f"like 0,2), not {segments!r}") from None
    if not out:
        raise InputError(run, "option segments is empty: name at least one segment")
    return out


def footers(files) -> tuple[list, list]:
    """``([(path, metadata, column names)], skipped)``: the data files (as :func:`data_files`
    lists them) whose footers read and that hold ``t`` and the six channels, and for each other
    ``{"file", "problem"}``; nothing but the footers is read."""
    import pyarrow.parquet as pq

    from imunoise.analysis.io._parquet_plain import footer_problem

    found, skipped = [], []
    for _a, _b, f in files:
        bad = footer_problem(f)  # before pyarrow's metadata accessors, which abort on these
        if bad:
            skipped.append({"file": f.name, "problem": f"damaged Parquet footer: {bad}"})
            continue
        try:
            md = pq.read_metadata(f)
            have = set(md.schema.to_arrow_schema().names)
        except Exception as e:  # noqa: BLE001 - ArrowException, OSError, UnicodeDecodeError (a damaged footer)
            skipped.append({"file": f.name, "problem": " ".join(str(e).split())[:200]})
            continue
        missing = [c for c in ("t", *CHANNELS) if c not in have]
        if missing:
            skipped.append({"file": f.name, "problem": f"missing columns {', '.join(missing)}"})
            continue
        found.append((f, md, have))
    return found, skipped


def sort_order(t: np.ndarray, data: np.ndarray) -> np.ndarray:
    """The order of the rows by time, then by the channels' values in column order, rows equal in
    all of them kept in the order given: ``np.lexsort((data[:, -1], ..., data[:, 0], t))``.

    Computed as a stable sort by time alone, near-linear where the rows are a few runs already in
    order (a run's data files), then a lexsort of only the rows that share a time: 0.5 s against
    45 s for 2.2e7 rows in six overlapping files. (A NaN time sorts last either way; the rows with
    one are not ordered by their values, and the reader refuses them.)"""
    order = np.argsort(t, kind="stable")
    ts = t[order]
    eq = ts[1:] == ts[:-1]
    if eq.any():
        tied = np.zeros(len(ts), dtype=bool)
        tied[1:] |= eq
        tied[:-1] |= eq
        sub = np.flatnonzero(tied)  # runs of equal times, each in the order given
        rows = order[sub]
        inner = np.lexsort(tuple(data[rows, j] for j in range(data.shape[1] - 1, -1, -1)) + (ts[sub],))
        order[sub] = rows[inner]
    return order


def first_copies(t: np.ndarray, data: np.ndarray) -> np.ndarray:
    """Of rows sorted by :func:`sort_order`, the mask of those to keep: all but a row equal to the
    one before it in time and every value (a sample written twice). Only the rows that share a
    time are compared."""
    tied = np.flatnonzero(t[1:] == t[:-1])
    keep = np.ones(len(t), dtype=bool)
    keep[tied[np.all(data[tied + 1] == data[tied], axis=1)] + 1] = False
    return keep


def _permuted(data: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``data[rows]`` (``rows`` a permutation, or increasing row numbers to keep) in ``data``'s own
    buffer, a column at a time: the peak is one column more, not a second copy of the samples."""
    if not data.flags.writeable or not data.flags.f_contiguous:
        return data[rows]
    for j in range(data.shape[1]):
        data[: len(rows), j] = data[rows, j]
    return data[: len(rows)]


def read(path, *, segments=None, host_time: bool = False, **_) -> Recording:
    """Read every sample of a run directory.

    Parameters
    ----------
    path : path-like
        The run directory.
    segments : iterable of int, optional
        Only these segments (daemon sessions); default all.
    host_time : bool
        Also return the receive times and device times in ``meta`` (``host_mono``,
        ``host_wall``, ``device_time``, ``counter``, ``segment`` arrays).

    Returns
    -------
    Recording
        ``t`` s since the run started, ``data`` (n, 6) SI, ``temp`` degC (None if the device
        reports none; gaps in it interpolated); ``meta`` holds the manifest (``device``,
        ``counters``, ``gaps``, ``segments``, ``started``, ``stopped``, ...) and
        ``skipped_files`` (unreadable data files, normally empty).
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    run = Path(path)
    man = read_manifest(run)
    files = data_files(run)
    want = None if segments is None else _segments(run, segments)
    extra = ("device_time", "counter", "host_mono", "host_wall", "segment") if host_time else ("segment",)
    cols = ["t", *CHANNELS, "temp", *extra]
    # first pass: footers only (rows, columns), so the arrays are allocated once
    found, skipped = footers(files)
    usable = [(f, [c for c in cols if c in have]) for f, _md, have in found]
    upper = sum(md.num_rows for _f, md, _have in found)
    if usable:  # the footers' row counts against the files' sizes, before the arrays are allocated
        from imunoise.analysis.io._common import check_claim

        stored = sum(f.stat().st_size for f, _ in usable)
        check_claim(run, f"{upper} rows in {len(usable)} data file(s)", upper * 8 * (len(cols) + 1), stored)
    fills = {"counter": -1, "segment": -1}
    dtypes = {"counter": np.int64, "segment": np.int32}
    out = {c: np.empty(upper, dtype=dtypes.get(c, np.float64)) for c in cols if c not in CHANNELS}
    data = np.empty((upper, len(CHANNELS)), order="F")
    pos = 0
    # second pass: a row-group-sized batch at a time (an hour file never sits in memory whole)
    for f, present in usable:
        try:
            pf = pq.ParquetFile(f)
            for batch in pf.iter_batches(batch_size=BATCH_ROWS, columns=present):
                arrs = {name: batch.column(i).to_numpy(zero_copy_only=False) for i, name in enumerate(present)}
                if want is not None:
                    seg = arrs.get("segment")
                    if seg is None:
                        continue
                    mask = np.isin(seg, list(want))
                    if not mask.any():
                        continue
                    arrs = {k: v[mask] for k, v in arrs.items()}
                k = len(arrs["t"])
                for i, c in enumerate(CHANNELS):
                    data[pos:pos + k, i] = arrs[c]
                for c, dst in out.items():
                    dst[pos:pos + k] = arrs[c] if c in arrs else fills.get(c, np.nan)
                pos += k
            pf.close() if hasattr(pf, "close") else None
        except Exception as e:  # noqa: BLE001 - rows read before the fault are kept
            skipped.append({"file": f.name, "problem": " ".join(str(e).split())[:200]})
    n = pos
    if n == 0:
        why = "no samples recorded yet" if not skipped else f"no readable data files ({skipped[0]['file']}: {skipped[0]['problem']})"
        raise InputError(run, why)
    if n < upper:  # filtered or cut short: keep only what was filled (copy if much smaller)
        shrink = (lambda a: a[:n].copy()) if n < 0.9 * upper else (lambda a: a[:n])
        data = np.asfortranarray(shrink(data))
        out = {c: shrink(v) for c, v in out.items()}
    t, temp = out["t"], out["temp"]
    meta = {k: v for k, v in man.items() if k != "schema"}
    meta.update({"run_dir": str(run), "manifest_schema": man.get("schema"), "skipped_files": skipped,
                 "data_files": len(files)})
    if host_time:
        for c in ("host_mono", "host_wall", "device_time", "counter", "segment"):
            meta[c] = out[c]
    if n > 1 and not np.all(np.diff(t) > 0):
        # by time, then by the values, so that a sample written twice sits next to its copy
        order = sort_order(t, data)
        t, temp = t[order], temp[order]
        data = _permuted(data, order)
        for c in ("host_mono", "host_wall", "device_time", "counter", "segment"):
            if isinstance(meta.get(c), np.ndarray):
                meta[c] = meta[c][order]
        # Drop exact duplicates only (a chunk present twice after an interrupted merge): same time
        # and same values. Equal times with other values are kept for the analysis checks to report.
        keep = first_copies(t, data)
        if not keep.all():
            t, temp = t[keep], temp[keep]
            data = _permuted(data, np.flatnonzero(keep))
            for c in ("host_mono", "host_wall", "device_time", "counter", "segment"):
                if isinstance(meta.get(c), np.ndarray):
                    meta[c] = meta[c][keep]
        meta["reordered"] = True
    from imunoise.analysis.io._common import check_time

    check_time(run, t)  # a NaN time in a data file (sorted to the end above) is refused
    ok = np.isfinite(temp)
    if not ok.any():
        temp = None
    elif not ok.all():
        idx = np.arange(len(temp))
        temp = np.interp(idx, idx[ok], temp[ok])
    return Recording(t=t, data=data, channels=CHANNELS, temp=temp, source=str(run), meta=meta)
