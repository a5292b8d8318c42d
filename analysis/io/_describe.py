"""``describe(path)``: what a recording holds, validated, without keeping its samples in memory.

The service calls this on every upload to refuse a bad file with a clear 4xx before it stores a
run (issue #5: multi-GB uploads, never held in memory). A file up to ``FULL_READ_BYTES`` is simply
read (every sample checked). A larger one is described from parts, for the formats that get that
large and whose parts can be read alone:

* Parquet: the footer (rows, columns, types) and the first and last row groups, read through the
  Parquet reader itself (the same column and type checks);
* imunoise CSV, generic CSV, EuRoC: the header and the first ``PART_BYTES`` of lines, and the
  header with the last ``PART_BYTES`` of lines, each read by the format's own reader from a
  small temporary file (the same parsing and error messages); the rows are counted by scanning
  the file for line ends (constant memory).

* run directories: every data file's footer (rows, columns) and the times of the first and the
  last row groups (a run of many hours is not read back whole when it ends);

* ``.npy``: every time checked a block at a time by the reader in blocks, the first and last
  blocks converted (a float32 or non-SI file is not copied whole).

Other formats are read whole: the IMU samples of a bag or a flight log are a small part of it. For a described-from-parts file, ``duration_s`` is samples /
rate (a gap in the middle is found by the analysis, which reads everything) and
``"validated"`` says which parts were read.
"""

from __future__ import annotations

import mmap
import tempfile
from pathlib import Path

from imunoise.analysis.errors import InputError

FULL_READ_BYTES = 256 << 20  # files up to this are read whole
PART_BYTES = 4 << 20  # head and tail of a large text file
_TEXT = ("csv", "generic-csv", "euroc")


def _summary(rec, fmt: str, validated: str, samples: int | None = None) -> dict:
    rate = rec.rate_hz
    n = len(rec.t) if samples is None else int(samples)
    out = {"format": rec.meta.get("format", fmt), "samples": n, "channels": list(rec.channels),
           "rate_hz": float(rate) if rate == rate else None, "validated": validated}
    if samples is None:
        out["duration_s"] = float(rec.duration_s) if len(rec.t) > 1 else None
    else:
        out["duration_s"] = n / rate if rate == rate and rate > 0 else None
    return out


def describe(path, format: str | None = None, *, full_read_bytes: int = FULL_READ_BYTES, **options) -> dict:
    """Validate a recording and summarise it: ``{"format", "samples", "channels", "rate_hz",
    "duration_s", "validated": "all" | "footer, first and last row groups" | "head and tail"}``.

    Raises InputError (with the file, line or column and the problem) for a bad file, like
    :func:`imunoise.analysis.io.read`.
    """
    from imunoise.analysis import io

    fmt = format or io.detect(path)
    if fmt in io.FORMATS:
        options = io.check_options(path, fmt, options)
    p = Path(path)
    size = p.stat().st_size if p.is_file() else 0
    if fmt == "rundir" and not options:
        from imunoise.analysis.io import rundir

        size = sum(f.stat().st_size for _a, _b, f in rundir.data_files(p))
        if size > full_read_bytes:
            return _rundir(p)
    if size > full_read_bytes and fmt == "parquet":
        return _parquet(p, options)
    if size > full_read_bytes and fmt in _TEXT:
        return _text(p, fmt, options)
    if size > full_read_bytes and fmt == "npy":
        return _npy(p, options)
    return _summary(io.read(p, fmt, **options), fmt, "all")


def _npy(p: Path, options: dict) -> dict:
    """A large ``.npy`` through the reader in blocks (:mod:`imunoise.analysis.io.chunks`): every
    time checked a block at a time, the map's pages dropped as it goes, the first and last blocks
    converted as the reader converts the whole (float64, the units given), so that a float32 or
    non-SI file is not copied whole to be described."""
    import dataclasses

    import numpy as np

    from imunoise.analysis.io.chunks import open_chunks

    c = open_chunks(p, "npy", **options)
    head = []  # the blocks that hold the first 10^6 intervals, whence the whole file's rate
    for b in c():
        head.append(b)
        if sum(len(x) for x in head) > 1_000_000:
            break
    first = head[0] if len(head) == 1 else dataclasses.replace(
        head[0], t=np.concatenate([b.t for b in head]), data=np.concatenate([b.data for b in head]),
        temp=None if head[0].temp is None else np.concatenate([b.temp for b in head]))
    last = first
    for _pos, last in c.starting_at(c.rows - 1):
        pass
    rate = first.rate_hz
    out = _summary(first, "npy", "all times, in blocks", samples=c.rows)
    if c.rows > 1:  # the span as Recording.duration_s gives it for the whole file
        out["duration_s"] = float(last.t[-1] - first.t[0]) + (1.0 / rate if rate == rate and rate > 0 else 0.0)
    return out


def _parquet(p: Path, options: dict) -> dict:
    import pyarrow.parquet as pq

    from imunoise.analysis.io import parquet

    try:
        md = pq.ParquetFile(p).metadata
    except Exception as e:  # noqa: BLE001 - the reader names the problem
        parquet.read(p)
        raise InputError(p, f"unreadable Parquet file: {e}") from None
    last = md.num_row_groups - 1
    head = parquet.read(p, _row_groups=[0])
    if last > 0:
        tail = parquet.read(p, _row_groups=[last])
        if tail.channels != head.channels:  # pragma: no cover - one schema per file
            raise InputError(p, "row groups disagree on the channels")
    return _summary(head, "parquet", "footer, first and last row groups", samples=md.num_rows)


def _rundir(p: Path) -> dict:
    """A large run directory from its data files' footers (rows, columns) and the times of its
    first and last row groups: what a recording of many hours ends with, without reading it."""
    import numpy as np
    import pyarrow.parquet as pq

    from imunoise.analysis.io import rundir
    from imunoise.analysis.types import CHANNELS

    found, _ = rundir.footers(rundir.data_files(p))
    readable = [(f, md) for f, md, _have in found if md.num_rows]
    rows = sum(md.num_rows for _f, md in readable)
    if not readable:
        return _summary(rundir.read(p), "rundir", "all")  # the reader says what is wrong
    f0, md0 = readable[0]
    t0 = pq.ParquetFile(f0).read_row_group(0, columns=["t"]).column("t").to_numpy()
    fl, mdl = readable[-1]
    tl = pq.ParquetFile(fl).read_row_group(mdl.num_row_groups - 1, columns=["t"]).column("t").to_numpy()
    d = np.diff(t0)
    d = d[d > 0]
    rate = 1.0 / float(np.median(d)) if d.size else None
    span = float(tl[-1] - t0[0]) if len(tl) and len(t0) else None
    return {"format": "rundir", "samples": int(rows), "channels": list(CHANNELS), "rate_hz": rate,
            "duration_s": None if rate is None or span is None else span + 1.0 / rate,
            "validated": "footers, first and last row groups"}


def _count_lines(mm) -> int:
    n = 0
    step = 64 << 20
    for a in range(0, len(mm), step):
        n += mm[a:a + step].count(b"\n")
    if len(mm) and mm[-1:] != b"\n":
        n += 1
    return n


def _blank_tail_lines(mm) -> int:
    """Empty lines at the end of the file (not data)."""
    k = len(mm)
    n = 0
    while k > 0 and mm[k - 1:k] in (b"\n", b"\r"):
        if mm[k - 1:k] == b"\n" and k > 1 and mm[k - 2:k - 1] == b"\n":
            n += 1
        k -= 1
    return n


def _text(p: Path, fmt: str, options: dict) -> dict:
    from imunoise.analysis import io

    f = io._func(io.reader_module(fmt), "read", fmt)
    with open(p, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        cut = mm.rfind(b"\n", 0, PART_BYTES)
        head_bytes = bytes(mm[: cut + 1]) if cut >= 0 else bytes(mm[:PART_BYTES])
        with tempfile.TemporaryDirectory(prefix="imunoise-describe-") as d:
            hp = Path(d) / p.name  # same name and extension: the reader's messages read the same
            hp.write_bytes(head_bytes)
            try:
                head = f(hp, **options)
            except InputError as e:  # the head's lines are the file's lines
                raise InputError(p, e.problem, line=e.line, column=e.column) from None
            lines_head = head_bytes.count(b"\n")
            prefix_lines = lines_head - len(head.t)  # header, comments: not samples
            if prefix_lines < 0:  # pragma: no cover - a reader that made more samples than lines
                prefix_lines = 0
            total = _count_lines(mm) - _blank_tail_lines(mm)
            samples = total - prefix_lines
            # the end of the file, behind the same header, through the same reader
            start = mm.find(b"\n", max(len(mm) - PART_BYTES, len(head_bytes)))
            if start >= 0 and start + 1 < len(mm):
                prefix = b"".join(head_bytes.splitlines(keepends=True)[:prefix_lines])
                tp = Path(d) / ("tail-" + p.name)
                tp.write_bytes(prefix + bytes(mm[start + 1:]))
                try:
                    tail = f(tp, **options)
                except InputError as e:  # tail line k is file line (lines before the tail) + k - prefix
                    line = None if e.line is None else e.line - prefix_lines + mm[: start + 1].count(b"\n")
                    raise InputError(p, e.problem, line=line, column=e.column) from None
                if len(tail.t) and len(head.t) and fmt != "euroc" and tail.t[0] < head.t[-1]:
                    raise InputError(p, "time goes backwards between the start and the end of the file")
    return _summary(head, fmt, "head and tail", samples=samples)
