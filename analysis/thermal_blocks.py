"""The analysis by temperature of a recording read in blocks (issues #19 and #23).

A chamber run of days does not fit in memory any more than a static one does. This gives
:func:`imunoise.analysis.thermal.analyze_by_temperature`'s ``imunoise.thermal/1`` document from a
:class:`imunoise.analysis.io.chunks.Chunked` recording, in bounded memory:

1. one read of the times and temperatures gives the run's whole seconds (their start times, mean
   temperatures, first samples: :func:`imunoise.analysis.thermal._per_second`, exactly: the rows of
   a second split between two blocks are carried to the next block, so each second's mean adds
   the same values in the same order), the time of the sample before each second, and each
   block's first and last finite temperatures (for the compensated run's interpolation);
2. the segmentation from those seconds (:func:`imunoise.analysis.thermal.segment_seconds`);
3. each segment's rows: read into memory and analysed as the in-memory path analyses them (the
   same document, bit for bit) where they fit the memory budget, else analysed in blocks
   (:func:`imunoise.analysis.pipeline.analyze_chunked`: within 1e-12);
4. the temperature-compensated run, block by block: each sample's temperature interpolated in time
   between the run's own finite neighbours where it is missing (as ``np.interp`` over the whole
   run does), each channel's bias polynomial subtracted, analysed in blocks.

The trends, intervals and profile are then what :func:`imunoise.analysis.thermal.thermal_document`
makes of those, as for a recording in memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.io.chunks import Chunked
from imunoise.analysis.types import Recording


@dataclass
class Seconds:
    """What one read of the times and temperatures gives (module docstring, step 1)."""

    ts: np.ndarray  # start time of each kept second (one with a finite temperature)
    T: np.ndarray  # its mean temperature
    idx: np.ndarray  # its first sample
    before: np.ndarray  # the time of the sample just before it (NaN for the first sample)
    n: int
    t0: float
    t_last: float
    firsts: list = field(default_factory=list)  # (sample, t, temp) of each block's first finite temperature
    lasts: list = field(default_factory=list)  # and of its last
    any_missing: bool = False  # a sample without a finite temperature, anywhere in the run

    def t_at(self, i: int) -> float:
        """The time of sample ``i``: the first or the last of the run, a kept second's first, or
        the one just before a kept second (what the segmentation and the document ask for)."""
        if i == 0:
            return self.t0
        if i == self.n - 1:
            return self.t_last
        k = int(np.searchsorted(self.idx, i))
        if k < len(self.idx) and self.idx[k] == i:
            return float(self.ts[k])
        if k < len(self.idx) and self.idx[k] == i + 1:
            return float(self.before[k])
        raise KeyError(f"sample {i} is no second's first or last")  # not asked for by the callers


def seconds(chunked: Chunked, source: str) -> Seconds:
    """Step 1 of the module docstring: one read of the recording."""
    from imunoise.analysis.thermal import second_sums

    t0 = None
    carry_t = carry_tp = None  # the rows of a second that may go on in the next block
    carry_pos = 0  # the sample number of the carried rows' first
    pos = 0
    parts = {"ts": [], "T": [], "idx": [], "before": []}
    prev_last = np.nan  # the time of the sample before the carried rows
    firsts, lasts, t_last, any_temp, any_missing = [], [], None, False, False

    def emit(t, tp, first_sample, final):
        """The whole seconds of rows t, tp (from sample first_sample): all of them if final, else
        all but the last second, whose rows are returned to be carried."""
        nonlocal prev_last
        sec = np.floor(t - t0).astype(np.int64)
        cut = len(t) if final else int(np.searchsorted(sec, sec[-1], side="left"))
        if cut == 0:
            return t, tp
        first, sums, counts = second_sums(tp[:cut], sec[:cut])
        before = np.empty(len(first))
        before[0] = prev_last
        before[1:] = t[first[1:] - 1]
        ok = counts > 0  # as thermal._per_second keeps them
        parts["ts"].append(t[first][ok])
        parts["T"].append(sums[ok] / counts[ok])
        parts["idx"].append(first[ok] + first_sample)
        parts["before"].append(before[ok])
        prev_last = float(t[cut - 1])
        return t[cut:], tp[cut:]

    for b in chunked():
        t = np.asarray(b.t, dtype=float)
        k = len(t)
        if k == 0:
            continue
        tp = np.full(k, np.nan) if b.temp is None else np.asarray(b.temp, dtype=float)
        fin = np.flatnonzero(np.isfinite(tp))
        any_missing = any_missing or fin.size < k
        if fin.size:
            any_temp = True
            firsts.append((pos + int(fin[0]), float(t[fin[0]]), float(tp[fin[0]])))
            lasts.append((pos + int(fin[-1]), float(t[fin[-1]]), float(tp[fin[-1]])))
        if t0 is None:
            t0 = float(t[0])
        if carry_t is not None and len(carry_t):
            t, tp = np.concatenate([carry_t, t]), np.concatenate([carry_tp, tp])
        else:
            carry_pos = pos
        carry_t, carry_tp = emit(t, tp, carry_pos, final=False)
        carry_pos = pos + k - len(carry_t)
        pos += k
        t_last = float(b.t[-1])
    if t0 is None:
        raise InputError(source, "no samples")
    if not any_temp:
        raise InputError(source, "no temperature column (temp, degC): --by-temperature needs the sensor's temperature")
    if carry_t is not None and len(carry_t):
        emit(carry_t, carry_tp, carry_pos, final=True)
    cat = {k: np.concatenate(v) if v else np.empty(0) for k, v in parts.items()}
    return Seconds(cat["ts"], cat["T"], cat["idx"].astype(np.int64), cat["before"], pos, t0, t_last, firsts, lasts,
                   any_missing)


def rows(chunked: Chunked, start: int, stop: int, source: str) -> Iterator[Recording]:
    """The blocks of rows ``start:stop`` of the recording (views of the blocks' slices), read from
    the block that holds ``start`` where the format can skip to it (:meth:`Chunked.starting_at`)."""
    it = chunked.starting_at(start)
    try:
        for pos, b in it:
            k = len(b.t)
            a, e = max(start, pos), min(stop, pos + k)
            if a < e:
                yield Recording(b.t[a - pos:e - pos], b.data[a - pos:e - pos], b.channels,
                                None if b.temp is None else b.temp[a - pos:e - pos], source, {})
            if pos + k >= stop:
                return
    finally:
        it.close()  # the reader's file, now, not when the generator is collected


def _read_rows(chunked: Chunked, start: int, stop: int, source: str) -> Recording:
    """Rows ``start:stop`` in memory, copied into arrays of their size block by block (never all
    the blocks and their join at once): as the in-memory path's segment (C-ordered samples)."""
    k = stop - start
    t = np.empty(k)
    data = np.empty((k, len(chunked.channels)))
    temp, channels, q = None, None, 0
    for b in rows(chunked, start, stop, source):
        m = len(b.t)
        channels = b.channels
        t[q:q + m] = b.t
        data[q:q + m] = b.data
        if b.temp is not None:
            if temp is None:
                temp = np.full(k, np.nan)
            temp[q:q + m] = b.temp
        q += m
    if temp is not None and q < k:
        temp = temp[:q]
    return Recording(t[:q], data[:q], channels or tuple(chunked.channels), temp, source=source)


def analyze_by_temperature_blocks(chunked: Chunked, *, memory_limit: int, method: str = "auto",
                                  tolerance_c: float = 0.5, min_duration_s: float = 1200.0, settle_s: float = 300.0,
                                  bin_width_c: float = 5.0, bias_degree: int | None = None, compensate: bool = True,
                                  progress=None, **options) -> dict:
    """The ``imunoise.thermal/1`` document of a recording read in blocks (module docstring); the
    options of :func:`imunoise.analysis.thermal.analyze_by_temperature`, and ``memory_limit`` (bytes)
    that a segment's rows must fit (:func:`imunoise.analysis.budget.in_memory_bytes`) to be analysed
    in memory."""
    from imunoise.analysis import budget, thermal
    from imunoise.analysis.pipeline import analyze, analyze_chunked

    prog = progress or (lambda f, m: None)
    src = chunked.path
    thermal.check_options(method, tolerance_c, min_duration_s, settle_s, bin_width_c)  # before the read
    prog(0.0, "the temperature, per second (reading the file in blocks)")
    sec = seconds(chunked, src)
    seg = thermal.segment_seconds(sec.ts, sec.T, sec.idx, sec.n, sec.t_at, method=method, tolerance_c=tolerance_c,
                                  min_duration_s=min_duration_s, settle_s=settle_s, bin_width_c=bin_width_c,
                                  source=src)
    channels = tuple(chunked.channels)

    def analyze_rows(s):
        if budget.in_memory_bytes(s.stop - s.start, len(channels)) <= memory_limit:
            return analyze(_read_rows(chunked, s.start, s.stop, src), **options)
        part = Chunked(src, chunked.format, channels, s.stop - s.start, lambda: rows(chunked, s.start, s.stop, src))
        return analyze_chunked(part, **options)

    def compensated_run(models, deg):
        doc = analyze_chunked(_compensated(chunked, sec, models, src), **options)
        return thermal.compensated_entry(doc, deg)

    return thermal.thermal_document(src, channels, seg, sec.n, sec.t_at, sec.ts, sec.T, analyze_rows,
                                    compensated_run, bias_degree=bias_degree, compensate=compensate,
                                    tolerance_c=tolerance_c, progress=lambda f, m: prog(0.05 + 0.95 * f, m))


def _compensated(chunked: Chunked, sec: Seconds, models: dict, source: str) -> Chunked:
    """The recording with each channel's bias polynomial subtracted at each sample's temperature
    (missing ones interpolated in time between the run's finite neighbours), block by block: what
    :func:`imunoise.analysis.thermal._compensated` does to the whole."""
    from imunoise.analysis.io.chunks import interp_across
    from imunoise.analysis.thermal import subtract_bias

    def blocks():
        pos = 0
        for b in chunked():
            k = len(b.t)
            if k == 0:
                continue
            t = np.asarray(b.t, dtype=float)
            tp = np.full(k, np.nan) if b.temp is None else np.asarray(b.temp, dtype=float)
            ok = np.isfinite(tp)
            temp = tp
            if sec.any_missing:  # as np.interp over the whole run: every sample's (a repeated time takes its
                # neighbour's reading there), not only the missing ones
                temp = interp_across(t, tp, ok, [q[1:] for q in sec.lasts if q[0] < pos][-1:],
                                     [q[1:] for q in sec.firsts if q[0] >= pos + k][:1])
            data = subtract_bias(np.array(b.data, dtype=float), b.channels, models, temp)
            pos += k
            yield Recording(b.t, data, b.channels, b.temp, source, {})

    return Chunked(source, chunked.format, tuple(chunked.channels), chunked.rows, blocks)
