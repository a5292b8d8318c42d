"""The data checks of :func:`imunoise.analysis.noise.checks.prepare` on a recording read in blocks.

Issue #23: a recording longer than memory is checked from sequential reads of its file (a
:class:`imunoise.analysis.io.chunks.Chunked`), with nothing of the recording's size in memory,
and every finding equals the one ``prepare`` makes of the whole recording: the same numbers from
the same operations in the same order, then the same messages (the findings' texts are
``checks``' own helpers). What ``prepare`` reads, and from where here:

- the rate and jitter come from the first million intervals: the first blocks (read 0, stopped
  there);
- the odd intervals (backward steps, repeated times, gaps), the rows dropped as duplicates, the
  NaN rows, each channel's extremes and their counts, and the 1 s window sums, of the rows as
  they come: read 1 (the rows re-blocked on whole windows, so every window's sums add the same
  terms in the same order as on the whole column, about the same reference, its first row);
- the second levels under the extremes and the rows at a rail or beyond a full scale, where a
  channel might be saturated (read 2, only then), and the timestamps again where short gaps are
  filled (read 3, only then): the filled rows are made block by block as ``prepare`` makes them;
- the stretch's window sums where it is not the whole recording (read 4), its temperature range
  and the first rows the quantisation and spectral checks read (while the Allan deviation reads
  the stretch: :meth:`ChunkedPrepared.source`).

Row sets are kept sparse (sorted indices), never as masks of the recording's length. The rows of
the stretch, with duplicates dropped and short gaps filled, are what :meth:`ChunkedPrepared.rows`
yields, for as many reads as the deviation engine needs.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Callable, Iterator

import numpy as np

from imunoise.analysis.errors import ImunoiseError
from imunoise.analysis.noise import _kernels
from imunoise.analysis.noise import checks as C

#: rows per block the checks work on (whole 1 s windows; about 48 MB for six channels)
BLOCK_ROWS = 1 << 20


@dataclass
class _Rows:
    """How the rows analysed come from the rows read: ``drop`` (input rows dropped, sorted), and
    where short gaps are filled ``lefts`` (rows after the drop each gap follows) and ``ks`` (rows
    each lacks)."""

    drop: np.ndarray
    lefts: np.ndarray | None = None
    ks: np.ndarray | None = None

    @property
    def filled(self) -> bool:
        return self.lefts is not None

    def n_after_drop(self, n_in: int) -> int:
        return n_in - len(self.drop)

    def inserted_before(self, p: np.ndarray) -> np.ndarray:
        """Filled rows before row ``p`` of the rows after the drop."""
        if not self.filled:
            return np.zeros_like(p)
        ck = np.concatenate(([0], np.cumsum(self.ks)))
        return ck[np.searchsorted(self.lefts, p, side="left")]  # gaps with left < p

    def to_filled(self, p: np.ndarray) -> np.ndarray:
        """Rows after the drop -> rows after the filling."""
        p = np.asarray(p, dtype=np.int64)
        return p + self.inserted_before(p)

    def source_rows(self, r: np.ndarray) -> np.ndarray:
        """Rows analysed -> input rows (-1 for a filled row)."""
        r = np.asarray(r, dtype=np.int64)
        p = r.copy()
        if self.filled:
            ck = np.concatenate(([0], np.cumsum(self.ks)))
            start = self.lefts + 1 + ck[:-1]  # first filled row of each gap
            g = np.searchsorted(start, r, side="right") - 1
            inside = (g >= 0) & (r < np.where(g >= 0, start[np.maximum(g, 0)] + self.ks[np.maximum(g, 0)], 0))
            p = r - np.where(g >= 0, ck[np.maximum(g, 0)] + np.where(inside, 0, self.ks[np.maximum(g, 0)]), 0)
            p = np.where(inside, -1, p)
        adj = self.drop - np.arange(len(self.drop))
        out = p + np.searchsorted(adj, p, side="right")
        return np.where(p < 0, -1, out)


def _input_rows(rows: _Rows, a: int, b: int) -> tuple[int, int]:
    """:func:`checks._input_rows` from the row plan (a few rows at either end)."""
    if b <= a or (len(rows.drop) == 0 and not rows.filled):
        return int(a), int(b)
    span = C.FILL_MAX + 2
    head = rows.source_rows(np.arange(a, min(b, a + span)))
    tail = rows.source_rows(np.arange(max(a, b - span), b))
    hr, tr = head[head >= 0], tail[tail >= 0]
    return (int(hr[0]), int(tr[-1]) + 1) if hr.size else (int(a), int(a))


class _Blocks:
    """Rows pushed in pieces, given back in blocks of whole ``align``-row windows (the last block
    whatever is left). A piece's own whole windows go out as a view of it (no copy); only the
    rows of a window that straddles two pieces are copied, into a block of their own, in the
    memory order of the rows read (a block's columns contiguous where the reader gives them so:
    the kernels then take the same path as on the whole column)."""

    def __init__(self, align: int, size: int | None = None):
        size = BLOCK_ROWS if size is None else size  # the module's, read now (tests shrink it)
        self.align = max(1, int(align))
        self.size = max(self.align, size // self.align * self.align)
        self.parts: list = []
        self.count = 0
        self.columns = None

    def push(self, part: tuple) -> Iterator[tuple]:
        n = len(part[0])
        if n == 0:
            return
        if self.columns is None and part[1] is not None:
            self.columns = part[1].ndim == 2 and part[1].shape[1] > 1 and part[1].strides[0] == part[1].itemsize
        if self.count:  # complete the window the rows held back began
            r = (-self.count) % self.align
            if r > n:
                self.parts.append(part)
                self.count += n
                return
            self.parts.append(tuple(None if v is None else v[:r] for v in part))
            yield self._joined()
            part = tuple(None if v is None else v[r:] for v in part)
            n -= r
        for a in range(0, n // self.align * self.align, self.size):  # whole windows: views
            e = min(a + self.size, n // self.align * self.align)
            yield part if (a == 0 and e == n) else tuple(None if v is None else v[a:e] for v in part)
        tail = n % self.align
        if tail:
            self.parts = [tuple(None if v is None else v[n - tail:] for v in part)]
            self.count = tail

    def flush(self) -> Iterator[tuple]:
        if self.count:
            yield self._joined()

    def _joined(self) -> tuple:
        out, self.parts, self.count = self.parts, [], 0
        if len(out) == 1:
            return out[0]
        res = []
        for i in range(len(out[0])):
            vals = [o[i] for o in out]
            if vals[0] is None:
                res.append(None)
            elif i == 1:
                d = np.concatenate(vals, axis=0)
                res.append(np.asfortranarray(d) if self.columns else d)
            else:
                res.append(np.concatenate(vals))
        return tuple(res)


def _read(chunked, idx, rows: _Rows | None, *, start: int = 0, stop: int | None = None, align: int = 1,
          need_data: bool = True, size: int | None = None) -> Iterator[tuple]:
    """``(t, data, temp, filled)`` blocks of the rows ``start:stop`` analysed: the rows read, the
    channels ``idx`` (float64), duplicates dropped and short gaps filled as ``rows`` says (None:
    the rows as read), blocked on whole ``align``-row windows from ``start``."""
    drop = np.zeros(0, dtype=np.int64) if rows is None else rows.drop
    fill = rows is not None and rows.filled
    blocks = _Blocks(align, size)
    raw = 0  # input rows read so far
    pd = 0  # rows after the drop given so far (to the filling)
    out = 0  # rows analysed made so far
    carry = None  # fill: the last row after the drop, held back until its right neighbour is read
    stop = np.inf if stop is None else stop
    g = 0  # next gap to fill
    for ch in chunked():
        t = ch.t
        n = len(t)
        d = None
        if need_data:
            d = ch.data if idx is None else ch.data[:, idx]
            if d.dtype != np.float64:
                d = d.astype(np.float64)
        tp = None if ch.temp is None else np.asarray(ch.temp, dtype=float)
        lo, hi = np.searchsorted(drop, [raw, raw + n])
        if hi > lo:
            keep = np.ones(n, dtype=bool)
            keep[drop[lo:hi] - raw] = False
            t = t[keep]
            d = None if d is None else d[keep]
            tp = None if tp is None else tp[keep]
        raw += n
        parts = (t, d, tp)
        if fill:
            if carry is not None:
                parts = tuple(None if v is None else np.concatenate((c, v), axis=0) for c, v in zip(carry, parts))
            if len(parts[0]) == 0:
                continue
            carry = tuple(None if v is None else v[-1:] for v in parts)
            body = tuple(None if v is None else v[:-1] for v in parts)
            parts, g = _fill(body, parts, pd, rows, g)
            pd += len(body[0])
        else:
            parts = parts + (None,)
            pd += len(parts[0])
        yield from _clip_push(blocks, parts, out, start, stop)
        out += len(parts[0])
        if out >= stop:
            carry = None
            break
    if fill and carry is not None:
        parts = carry + (np.zeros(1, dtype=bool),)
        yield from _clip_push(blocks, parts, out, start, stop)
    yield from blocks.flush()


def _clip_push(blocks: _Blocks, parts: tuple, out: int, start: int, stop) -> Iterator[tuple]:
    n = len(parts[0])
    a, b = max(start - out, 0), min(stop - out, n)
    if b <= a:
        return
    if a > 0 or b < n:
        parts = tuple(None if v is None else v[a:b] for v in parts)
    yield from blocks.push(parts)


def _fill(body: tuple, whole: tuple, pd: int, rows: _Rows, g: int):
    """Insert the filled rows of the gaps whose left row is in ``body`` (rows ``pd:`` after the
    drop; ``whole`` is ``body`` and the row after it), as ``checks._fill_short_gaps`` computes them."""
    nb = len(body[0])
    g2 = int(np.searchsorted(rows.lefts, pd + nb, side="left"))
    t, d, tp = body
    filled = np.zeros(nb, dtype=bool)
    if g2 == g:
        return (t, d, tp, filled), g2
    i = rows.lefts[g:g2] - pd
    k = rows.ks[g:g2]
    total = int(k.sum())
    pos = np.repeat(i + 1, k)
    c = np.cumsum(k)
    q = (np.arange(total) - np.repeat(c - k, k) + 1) / np.repeat(k + 1, k)  # fraction across the gap
    left = np.repeat(i, k)
    wt, wd, wtp = whole
    t = np.insert(t, pos, wt[left] + (wt[left + 1] - wt[left]) * q)
    if d is not None:
        d = np.insert(d, pos, wd[left] + (wd[left + 1] - wd[left]) * q[:, None], axis=0)
    if tp is not None:
        tp = np.insert(tp, pos, wtp[left] + (wtp[left + 1] - wtp[left]) * q)
    filled = np.insert(filled, pos, True)
    return (t, d, tp, filled), g2


# --------------------------------------------------------------------------- the timestamps


def _head_of(ts: Iterator[np.ndarray], limit: int) -> np.ndarray:
    """The first ``limit`` timestamps of the blocks ``ts`` (all of them where there are fewer);
    the blocks after those are not read."""
    got, n = [], 0
    for t in ts:
        got.append(t[: limit - n])
        n += len(got[-1])
        if n >= limit:
            break
    return np.concatenate(got) if got else np.zeros(0)


@dataclass
class _Odd:
    """The odd intervals of a pass over the timestamps (index arrays into the rows read)."""

    back: list = field(default_factory=list)
    t_back: list = field(default_factory=list)
    t_back_next: list = field(default_factory=list)
    drop: list = field(default_factory=list)
    conflict: list = field(default_factory=list)
    t_conflict: list = field(default_factory=list)
    gaps: list = field(default_factory=list)
    lengths: list = field(default_factory=list)
    t_gaps: list = field(default_factory=list)

    def add(self, off: int, tt: np.ndarray, dd, gap: float) -> None:
        """The odd intervals of ``tt`` (rows ``off:``), ``dd(ix)`` the samples of its rows ``ix``
        (None: a repeated time is a conflict, rows with the same values having been dropped)."""
        odd = _kernels.odd_intervals(np.ascontiguousarray(tt), gap)
        if odd.size == 0:
            return
        dto = tt[odd + 1] - tt[odd]
        back, dup, gaps = odd[dto < 0], odd[dto == 0], odd[dto > gap]
        self.back.append(back + off)
        self.t_back.append(tt[back])
        self.t_back_next.append(tt[back + 1])
        if dup.size:
            if dd is None:
                same = np.zeros(dup.size, dtype=bool)
            else:
                x0, x1 = dd(dup), dd(dup + 1)
                same = np.all(x0 == x1, axis=1) | np.all(np.isnan(x0) & np.isnan(x1), axis=1)
            self.drop.append(dup[same] + 1 + off)
            self.conflict.append(dup[~same] + off)
            self.t_conflict.append(tt[dup[~same]])
        self.gaps.append(gaps + off)
        self.lengths.append(tt[gaps + 1] - tt[gaps])
        self.t_gaps.append(tt[gaps])

    def arrays(self):
        cat = (lambda v, dt=np.float64: np.concatenate(v) if v else np.zeros(0, dtype=dt))
        return (cat(self.back, np.int64), cat(self.t_back), cat(self.t_back_next), cat(self.drop, np.int64),
                cat(self.conflict, np.int64), cat(self.t_conflict), cat(self.gaps, np.int64), cat(self.lengths),
                cat(self.t_gaps))


def _rate(n: int, head: np.ndarray, all_t: Callable[[], Iterator[np.ndarray]], checks: list):
    pos = _kernels.positive_intervals(np.ascontiguousarray(head), min(n, C.HEAD_INTERVALS + 1))
    if pos.size == 0 and n > len(head):  # none in the first million: all of them, as prepare takes them
        pos = _all_positive(all_t)
    return C._rate_checks(n, pos, checks)


def _all_positive(ts: Callable[[], Iterator[np.ndarray]]) -> np.ndarray:
    got, last = [], None
    for t in ts():
        tt = t if last is None else np.r_[last, t]
        if len(tt):
            got.append(_kernels.positive_intervals(np.ascontiguousarray(tt), len(tt)))
            last = tt[-1:]
    return np.concatenate(got) if got else np.zeros(0)


# --------------------------------------------------------------------------- levels


class _Levels:
    """Each channel's extremes and their counts, NaN counts and rows, and the 1 s window sums,
    merged over blocks as :func:`_kernels.levels` finds them on the whole column."""

    def __init__(self, c: int, L: int):
        self.L = L
        self.hi = np.full(c, -np.inf)
        self.lo = np.full(c, np.inf)
        self.ch = np.zeros(c, dtype=np.int64)
        self.cl = np.zeros(c, dtype=np.int64)
        self.bad = np.zeros(c, dtype=np.int64)
        self.nan_rows: list = []
        self.ws: list = []
        self.wq: list = []
        self.ref = None
        self.n = 0
        self.means = None  # a MeanSums of the rows, while they may all be the stretch

    def add(self, d: np.ndarray) -> None:
        if self.ref is None:
            self.ref = np.array(d[0], dtype=np.float64)
        hi, ch, _, _, lo, cl, _, _, bad, (ws, wq, _) = _kernels.levels(d, self.L, self.ref, second=False)
        for j in range(len(hi)):  # a block's extreme count at a new extreme, or added at the same
            if hi[j] > self.hi[j]:
                self.hi[j], self.ch[j] = hi[j], ch[j]
            elif hi[j] == self.hi[j]:
                self.ch[j] += ch[j]
            if lo[j] < self.lo[j]:
                self.lo[j], self.cl[j] = lo[j], cl[j]
            elif lo[j] == self.lo[j]:
                self.cl[j] += cl[j]
        self.bad += bad
        if bad.any():
            self.nan_rows.append(np.flatnonzero(~np.isfinite(d).all(axis=1)) + self.n)
        self.ws.append(ws)
        self.wq.append(wq)
        self.n += len(d)

    def windows(self):
        return np.concatenate(self.ws), np.concatenate(self.wq), self.ref


def _window_sums(blocks: Iterator[tuple], L: int):
    ws, wq, ref = [], [], None
    for t, d, tp, f in blocks:
        if ref is None:
            ref = np.array(d[0], dtype=np.float64)
        s, q, _ = _kernels.window_sums(d, L, ref)
        ws.append(s)
        wq.append(q)
    return np.concatenate(ws), np.concatenate(wq), ref


# --------------------------------------------------------------------------- the result


@dataclass
class ChunkedPrepared:
    """What :func:`prepare_chunked` found: the fields of :class:`checks.Prepared` but the
    recording (``n`` rows of the stretch, ``t0`` its first time, read by :meth:`rows`), and
    ``input_samples``, ``input_duration_s`` of the recording as read. ``checks``, ``lines``
    and ``quant_step`` are complete once :meth:`source`'s first read has been consumed."""

    chunked: object
    idx: list | None
    plan: _Rows
    start: int  # the stretch in the rows analysed
    stop: int
    rate_hz: float
    channels: tuple
    checks: list
    channel_checks: dict
    stretch: tuple
    warmup_s: dict
    interpolated: int
    input_samples: int
    input_duration_s: float
    source_name: str
    meta: dict
    lines: dict = field(default_factory=dict)
    quant_step: dict = field(default_factory=dict)
    t0: float | None = None
    #: ``(n, means)`` of the stretch for the deviation engine where read 1 gave them (the stretch
    #: is every row after the drop: no gap filled, nothing cut), else None
    means: tuple | None = None
    _temp_at: int = 0  # where the temperature check goes in ``checks``
    _gyro: tuple | None = None  # (ws, wref, L): the gyro units check needs the quantisation steps
    _done: bool = False

    @property
    def n(self) -> int:
        return self.stop - self.start

    def rows(self, size: int | None = None) -> Iterator[tuple]:
        """``(t, data, temp, filled)`` blocks of the stretch, in order."""
        return _read(self.chunked, self.idx, self.plan, start=self.start, stop=self.stop, size=size)

    def source(self) -> Callable[[], Iterator[np.ndarray]]:
        """The stretch's samples for :func:`imunoise.analysis.deviation.stream.stream_oadev`
        (blocks in the reader's memory order); its first read also makes the temperature, quantisation and spectral
        checks (the first rows and the temperature range are taken as they pass)."""

        def gen():
            if self._done:
                for t, d, tp, f in self.rows():
                    yield d
                return
            head_d, head_f, n_head, n_real = [], [], 0, 0
            tlo, thi, first = np.inf, -np.inf, True
            for t, d, tp, f in self.rows():
                if first:
                    self.t0 = float(t[0])
                    first = False
                if n_head < C.LINE_SAMPLES or n_real < C.QUANT_SAMPLES:
                    head_d.append(np.array(d))
                    head_f.append(np.zeros(len(d), dtype=bool) if f is None else np.array(f))
                    n_head += len(d)
                    n_real += int(len(d) - head_f[-1].sum())
                if tp is not None:
                    ok = tp[np.isfinite(tp)]
                    if ok.size:
                        tlo, thi = min(tlo, float(ok.min())), max(thi, float(ok.max()))
                yield d  # as read: columns contiguous from Parquet, what the engine's kernels take as is
            self._finish(np.concatenate(head_d), np.concatenate(head_f), tlo, thi)

        return gen

    def _finish(self, head: np.ndarray, filled: np.ndarray, tlo: float, thi: float) -> None:
        if self._done:
            return
        if np.isfinite(tlo):
            self.checks.insert(self._temp_at, C._temperature_check(tlo, thi))
        self.quant_step, self.lines = C._sample_checks(head, filled if self.plan.filled else None, self.rate_hz,
                                                      list(self.channels), self.channel_checks)
        ws, wref, L = self._gyro
        gyro = C._gyro_check(ws, wref, L, self.rate_hz, list(self.channels), self.quant_step)
        if gyro is not None:
            self.checks.append(gyro)
        self._done = True

    def finish(self) -> None:
        """The checks of the stretch's first rows without an Allan deviation (one more read)."""
        if not self._done:
            for _ in self.source()():
                pass


def _read1(chunked, idx, c: int, med, progress=None):
    """Read 1 of :func:`prepare_chunked`: ``(rows, non-finite times, first time, last time, odd
    intervals, levels of the rows after the drop)``; with no median interval (``med`` None: no
    rate, a refusal follows) only the counts."""
    odd = _Odd()
    n_in, nonfinite, t_first, t_last = 0, 0, None, None
    L = max(16, int(round(1.0 / med))) if med else 16  # prepare's L from its rate, 1 / med
    lev, blocks = _Levels(c, L), _Blocks(L)
    from imunoise.analysis.deviation.stream import MeanSums

    lev.means = MeanSums(c)  # the deviation engine's means, should the stretch be these rows
    last_t, last_d = None, None
    for ch in chunked():
        t = np.asarray(ch.t, dtype=np.float64)
        n = len(t)
        if n == 0:
            continue
        if t_first is None:
            t_first = float(t[0])
        t_last = float(t[-1])
        nonfinite += int(np.count_nonzero(~np.isfinite(t)))
        if med is None or nonfinite:  # refused below: count only
            n_in += n
            continue
        d = ch.data if idx is None else ch.data[:, idx]
        if d.dtype != np.float64:
            d = d.astype(np.float64)
        if last_t is None:
            tt, off, rows_at = t, n_in, (lambda ix, d=d: d[ix])
        else:
            tt, off = np.r_[last_t, t], n_in - 1
            rows_at = (lambda ix, d=d, p=last_d: np.concatenate((p, d), axis=0)[ix])
        before = len(odd.drop)
        odd.add(off, tt, rows_at, C.GAP_FACTOR * med)
        if len(odd.drop) > before and sum(len(v) for v in odd.drop[before:]):
            keep = np.ones(n, dtype=bool)
            keep[np.concatenate(odd.drop[before:]) - n_in] = False
            d = d[keep]
        if progress is not None and getattr(chunked, "rows", -1) > 0:
            progress(min(1.0, n_in / chunked.rows), f"checking the data: {n_in} of {chunked.rows} rows")
        for blk in blocks.push((d[:, 0], d)):
            lev.add(blk[1])
            if lev.means is not None and lev.bad.any():
                lev.means.close()
                lev.means = None  # NaN: the stretch is not all of the rows
            if lev.means is not None:
                lev.means.add(blk[1])
        n_in += n
        last_t, last_d = t[-1:], d[-1:] if len(d) else last_d
    for blk in blocks.flush():
        lev.add(blk[1])
        if lev.means is not None and not lev.bad.any():
            lev.means.add(blk[1])
    return n_in, nonfinite, t_first, t_last, odd, lev


def prepare_chunked(chunked, *, channels=None, trim_warmup: bool = False, full_scale: dict | None = None,
                    min_samples: int = C.MIN_SAMPLES, progress=None) -> ChunkedPrepared:
    """:func:`imunoise.analysis.noise.checks.prepare` of the recording ``chunked`` reads (a
    :class:`imunoise.analysis.io.chunks.Chunked`), in bounded memory (module docstring).

    The same parameters (and ``progress(fraction, message)``, called as the first full read
    goes); the same findings, stretch and refusals. Memory: a block of
    :data:`BLOCK_ROWS` rows (twice, while re-blocking), the first million timestamps, the 1 s
    window sums (16 bytes per second and channel) and the odd rows found; never a value per row
    of the recording.
    """
    checks: list = []
    names = tuple(chunked.channels)
    want, idx = C.select_channels(names, channels)
    idx_sel = None if idx == list(range(len(names))) else idx
    # read 0: the first block's metadata, and the first million intervals for the median interval
    blocks = iter(chunked())
    first_chunk = next(blocks)
    meta, source = dict(first_chunk.meta), first_chunk.source
    C._read_as_check(meta, checks)
    ts = lambda: (np.asarray(c.t, dtype=np.float64) for c in chunked())  # noqa: E731
    head = _head_of((np.asarray(c.t, dtype=np.float64) for c in itertools.chain([first_chunk], blocks)),
                    C.HEAD_INTERVALS + 1)
    pos = _kernels.positive_intervals(np.ascontiguousarray(head), len(head)) if len(head) >= 2 else np.zeros(0)
    if pos.size == 0 and len(head) > C.HEAD_INTERVALS:  # none in the first million: all of them, as prepare
        pos = _all_positive(ts)
    med = float(np.median(pos)) if pos.size else None
    # read 1: the count, the odd intervals, the rows dropped on the way, the levels of the rest
    n_in, nonfinite, t_first, t_last, odd, lev = _read1(chunked, idx_sel, len(want), med, progress)
    n = n_in
    if n < 2:
        raise ImunoiseError(f"only {n} sample(s): nothing to analyse")
    if nonfinite:
        raise ImunoiseError(f"{nonfinite} timestamp(s) are NaN or infinite")
    rate, med = C._rate_checks(n, pos, checks)  # raises where no interval is positive
    L = lev.L
    back, t_back, t_back_next, drop, conflict, t_conflict, gaps, lengths, t_gaps = odd.arrays()
    breaks, drop = C._odd_checks(checks, med, back, t_back, t_back_next, drop, conflict, t_conflict, gaps, lengths,
                                 t_gaps)
    plan = _Rows(np.asarray(drop, dtype=np.int64))
    if drop.size:
        breaks = breaks - np.searchsorted(drop, breaks)
    n = n_in - len(drop)
    ch_checks: dict = {c: [] for c in want}
    nbad = lev.bad
    bad_rows = []  # sorted row sets (rows after the drop)
    if nbad.any():
        nan_rows = np.concatenate(lev.nan_rows)
        C._nan_checks(nbad, int(nan_rows.size), want, checks, ch_checks)
        bad_rows.append(nan_rows)

    # read 2 (only where a channel may be saturated): the second levels, the rows at the rails
    sat = _saturation(chunked, idx_sel, plan, want, full_scale, lev)
    for j, (rows_j, how) in sat.items():
        ch_checks[want[j]].append(C._saturation_check(want[j], how, int(rows_j.size)))
        bad_rows.append(rows_j)
    bad = np.unique(np.concatenate(bad_rows)) if bad_rows else None
    wins_whole = True
    if breaks.size:
        # the short gaps as prepare fills them (its median interval is 1 / rate), from the gaps found
        gi = gaps - np.searchsorted(drop, gaps, side="right")  # left rows after the drop (prepare's odd intervals)
        i, k = C._gaps_to_fill(gi, lengths, 1.0 / rate)
        order = np.argsort(i, kind="stable")
        i, k = i[order], k[order]
        total = int(k.sum())
        if total and total > C.FILL_FRACTION * n:
            checks.append(C._gaps_not_filled(total, n))
        elif total:
            plan = _Rows(plan.drop, i.astype(np.int64), k.astype(np.int64))
            if bad is not None:  # a filled row between a bad one and another is bad
                isbad = np.isin(i, bad) | np.isin(i + 1, bad)
                ins = plan.to_filled(i + 1)  # each gap's first filled row is at left + 1 + rows before
                ins = ins - k  # shift: to_filled counts the gap's own rows for left + 1
                extra = np.concatenate([np.arange(s, s + kk) for s, kk, b_ in zip(ins, k, isbad) if b_] or
                                       [np.zeros(0, dtype=np.int64)])
                bad = np.union1d(plan.to_filled(bad), extra)
            wins_whole = False
            # read 3: the timestamps again, on the rows analysed, for what is left to split at
            again: list = []
            breaks = _timestamps_again(chunked, plan, n + total, again)
            checks[:] = [c for c in checks if c.code != "gaps"] + [c for c in again if c.code == "gaps"]
            checks.append(C._gaps_filled(int(i.size), total, n))
            n = n + total
    a, b = _longest(n, breaks, bad)
    if b - a < min_samples:
        C._refuse(a, b, n, min_samples, checks, ch_checks)
    first, stop = _input_rows(plan, a, b)
    if (b - a) < n:
        checks.append(C._stretch_check(a, b, n, first, stop, rate))
    # read 4 (unless the stretch is the recording as read): the stretch's window sums
    if wins_whole and a == 0 and b == n:
        ws, wq, wref = lev.windows()
    else:
        ws, wq, wref = _window_sums(_read(chunked, idx_sel, plan, start=a, stop=b, align=L), L)
    nrec = b - a
    warm, cut, w0 = C._warmup_checks(ws, wref, L, rate, want, nrec, trim_warmup, min_samples, checks, ch_checks)
    a += cut
    ws, wq = ws[w0:], wq[w0:]
    C._static_checks(ws, wq, wref, L, rate, want, checks, ch_checks)
    interpolated = 0  # filled rows in the stretch
    if plan.filled:
        ck = np.concatenate(([0], np.cumsum(plan.ks)))
        start_g = plan.lefts + 1 + ck[:-1]
        lo_ = np.clip(a - start_g, 0, plan.ks)
        hi_ = np.clip(b - start_g, 0, plan.ks)
        interpolated = int(np.sum(hi_ - lo_))
    return ChunkedPrepared(
        chunked=chunked, idx=idx_sel, plan=plan, start=a, stop=b, rate_hz=rate, channels=tuple(want),
        checks=checks, channel_checks=ch_checks, stretch=_input_rows(plan, a, b), warmup_s=warm,
        interpolated=interpolated, input_samples=int(n_in),
        input_duration_s=(t_last - t_first) + 1.0 / rate, source_name=source, meta=meta,
        _temp_at=len(checks), _gyro=(ws, wref, L), means=_whole_means(lev, plan, a, b, n))


def _whole_means(lev: _Levels, plan: _Rows, a: int, b: int, n: int):
    if lev.means is None:
        return None
    if plan.filled or a != 0 or b != n or lev.n != n:
        lev.means.close()
        return None
    try:
        return lev.means.result()
    except ValueError:
        return None


def _saturation(chunked, idx, plan: _Rows, names, full_scale, lev: _Levels) -> dict:
    """:func:`checks._saturation` from sparse row sets: channel index -> (rows, how)."""
    c = len(names)
    hi, lo, ch, cl = lev.hi, lev.lo, lev.ch, lev.cl
    fs_idx = [j for j, nm in enumerate(names) if full_scale and full_scale.get(nm) is not None]
    fs_hit = [j for j in fs_idx if max(abs(lo[j]), abs(hi[j])) >= float(full_scale[names[j]])]
    rest = [j for j in range(c) if j not in fs_idx and np.isfinite(lo[j]) and lo[j] < hi[j]]
    second = [j for j in range(c) if ch[j] >= 3 or cl[j] >= 3]
    if not fs_hit and not any(j in second for j in rest):
        return {}
    hi2, lo2 = np.full(c, -np.inf), np.full(c, np.inf)
    ch2, cl2 = np.zeros(c, dtype=np.int64), np.zeros(c, dtype=np.int64)
    at_hi = {j: [] for j in rest if ch[j] >= 3}
    at_lo = {j: [] for j in rest if cl[j] >= 3}
    beyond = {j: [] for j in fs_hit}
    off = 0
    for t, d, tp, f in _read(chunked, idx, _Rows(plan.drop)):
        for j in second:
            x = np.ascontiguousarray(d[:, j])
            _, h2, c2, _, l2, c2l = _kernels._pass2(x, hi[j], lo[j])
            if h2 > hi2[j]:
                hi2[j], ch2[j] = h2, c2
            elif h2 == hi2[j]:
                ch2[j] += c2
            if l2 < lo2[j]:
                lo2[j], cl2[j] = l2, c2l
            elif l2 == lo2[j]:
                cl2[j] += c2l
        for j in at_hi:
            at_hi[j].append(np.flatnonzero(d[:, j] == hi[j]) + off)
        for j in at_lo:
            at_lo[j].append(np.flatnonzero(d[:, j] == lo[j]) + off)
        for j in beyond:
            fs = float(full_scale[names[j]])
            x = d[:, j]
            beyond[j].append(np.flatnonzero(np.isfinite(x) & (np.abs(x) >= fs)) + off)
        off += len(d)
    for j in range(c):
        if j not in second:
            ch2[j], cl2[j] = 0, 0
    out = {}
    for j in fs_hit:
        r = np.concatenate(beyond[j])
        out[j] = (r, f"{int(r.size)} samples at or beyond the full scale {float(full_scale[names[j]]):g}")
    for j in rest:
        how, rows = [], None
        for cnt, cnt2, ext, name, at in ((ch[j], ch2[j], hi[j], "maximum", at_hi), (cl[j], cl2[j], lo[j], "minimum", at_lo)):
            if cnt >= 3 and cnt > 2 * cnt2:
                r = np.concatenate(at[j])
                h = C._stuck(cnt, ext, name, r)
                if h is None:
                    continue
                rows = r if rows is None else np.union1d(rows, r)
                how.append(h)
        if rows is not None:
            out[j] = (rows, "; ".join(how))
    return out


def _timestamps_again(chunked, plan: _Rows, n: int, again: list) -> np.ndarray:
    """``checks._timestamps`` of the rows analysed (short gaps filled): the rows to split at,
    and its findings in ``again``."""
    ts = lambda: (t for t, d, tp, f in _read(chunked, None, plan, need_data=False))  # noqa: E731
    head = _head_of(ts(), C.HEAD_INTERVALS + 1)
    pos = _kernels.positive_intervals(np.ascontiguousarray(head), min(n, C.HEAD_INTERVALS + 1))
    if pos.size == 0:
        pos = _all_positive(ts)
    _, med = C._rate_checks(n, pos, again)
    odd = _Odd()
    off, last = 0, None
    for t in ts():
        if len(t) == 0:
            continue
        tt = t if last is None else np.r_[last, t]
        odd.add(off if last is None else off - 1, tt, None, C.GAP_FACTOR * med)
        off += len(t)
        last = t[-1:]
    back, t_back, t_back_next, drop, conflict, t_conflict, gaps, lengths, t_gaps = odd.arrays()
    breaks, _ = C._odd_checks(again, med, back, t_back, t_back_next, drop, conflict, t_conflict, gaps, lengths, t_gaps)
    return breaks


def _longest(n: int, breaks: np.ndarray, bad: np.ndarray | None) -> tuple[int, int]:
    """:func:`checks._longest` from the sorted bad rows (no mask of ``n`` rows)."""
    parts = [np.array([0, n], dtype=np.int64), np.asarray(breaks, dtype=np.int64)]
    if bad is not None and bad.size:
        parts += [bad, bad + 1]
    edges = np.unique(np.concatenate(parts))
    edges = edges[(edges >= 0) & (edges <= n)]
    starts, stops = edges[:-1], edges[1:]
    if bad is not None and bad.size:
        good = ~np.isin(np.minimum(starts, n - 1), bad)
        starts, stops = starts[good], stops[good]
    if starts.size == 0:
        return 0, 0
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


__all__ = ["prepare_chunked", "ChunkedPrepared", "BLOCK_ROWS"]
