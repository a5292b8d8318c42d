"""The overlapping Allan deviation of a series read in chunks, in bounded memory (issue #23).

A 72 h run at 1 kHz holds 2.6e8 samples per channel: its phase alone (2 GB a channel) does not
belong in memory beside five others. :func:`stream_oadev` computes what
:func:`imunoise.analysis.oadev` computes (``data_type="freq"``), from an input it reads twice in
chunks, with every channel's phase in a file of its own (:class:`PhaseSpool`) and nothing of the
series' size in memory:

1. First read: each channel's mean, as the batch engine takes it (the double-double sums of
   64-sample blocks, added exactly; :func:`imunoise.analysis.deviation.kernels.freq_means`).
2. Second read: the phase, integrated by the batch engine's own kernel with its double-double
   running sum carried from chunk to chunk, so every phase value is bit for bit the batch one
   (on one thread), appended to the spool.
3. Per channel, sequential windows of the spool (``window`` points, plus the span the factors
   reach): the sums of squared second differences of the short factors by the batch kernel
   (``fused_small``, cache-blocked, the octaves fused), the lag-1 noise-identification sweep
   (its state carried from window to window, the same blocks in the same order: the same bits),
   and for each long factor m three windows ``x[a:b], x[a+m:b+m], x[a+2m:b+2m]`` read side by
   side. Where fewer than 30 averages remain, B1 reads its few decimated points from the spool
   and R(n) (only for phase-modulation noise) its block sums in one more sequential pass.

What differs from the batch engine is only the order in which the sums of squares add their
terms (windows instead of thread chunks): deviations and intervals agree within about 1e-15
relative, the term counts, the identified noise and the EDFs exactly
(tests/deviation/test_stream.py). Memory: the input chunk, one window (default 2^22 points) plus
the factors' span (at most 2^20 points), three windows for the long factors, per thread (a
channel per thread): about 80 MB a thread, whatever the series' length. Disk: 8 bytes per sample and channel, in ``spool_dir`` (default the
system's temporary directory), removed at the end.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from typing import Callable, Iterable, Iterator

import numpy as np

from imunoise.analysis.deviation import _nb_diff, _nb_phase, _nb_stream, noise_id
from imunoise.analysis.deviation.api import _n_terms, valid_factors
from imunoise.analysis.deviation.confidence import chi2_interval, edf_for
from imunoise.analysis.deviation.kernels import _FUSE_SPAN
from imunoise.analysis.deviation.result import DeviationResult

#: phase points per window of the third step (a multiple of the lag-1 sweep's block)
WINDOW = 1 << 22
_LAG1_BLOCK = noise_id._BLOCK
#: points read before each window (the lag-1 sweep rereads 3; 8 keeps the window's first point
#: 64-byte aligned)
_PAD = 8


def _aligned_buffer(n: int) -> np.ndarray:
    """n float64 whose point _PAD is 64-byte aligned (the kernels' vector loops split as on the
    batch engine's page-aligned phase)."""
    raw = np.empty(n + 8)
    shift = (-(raw.ctypes.data + 8 * _PAD) % 64) // 8
    return raw[shift:shift + n]
_PHASE_BLOCK = _nb_phase._BLOCK


class PhaseSpool:
    """Each channel's phase in a file of raw float64 in a directory of its own (removed by
    :meth:`close`): appended in order, read back by ranges (``os.pread``, no memory map, so
    that what was read does not stay resident in the process)."""

    def __init__(self, channels: int, directory=None):
        self.dir = tempfile.mkdtemp(prefix="imunoise-phase-", dir=directory)
        self._fds = [os.open(os.path.join(self.dir, f"x{c}.f64"), os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o600)
                     for c in range(int(channels))]
        self.n = 0

    def __len__(self) -> int:
        return self.n

    def append(self, c: int, x: np.ndarray) -> None:
        """Append phase points to channel ``c`` (all channels must be appended alike)."""
        buf = memoryview(np.ascontiguousarray(x, dtype=np.float64)).cast("B")
        while buf:
            k = os.write(self._fds[c], buf)
            buf = buf[k:]

    def reserve(self, points: int) -> None:
        """Allocate each channel's file for ``points`` points before they are appended: growing a
        file write by write costs its filesystem a block allocation and a size update each time
        (1 GB appended in 1.4 s on ext4 here, against 0.1 s into an allocated file). A file
        system without ``fallocate`` gets a sparse file of that size (also fast)."""
        size = int(points) * 8
        for fd in self._fds:
            try:
                os.posix_fallocate(fd, 0, size)
            except (OSError, AttributeError):
                try:
                    os.ftruncate(fd, size)
                except OSError:
                    pass  # appended as before

    def grow(self, k: int) -> None:
        """Say that every channel now holds ``k`` more points."""
        self.n += int(k)

    def read(self, c: int, a: int, b: int, out: np.ndarray | None = None) -> np.ndarray:
        """Points ``a <= i < b`` of channel ``c`` (clipped to what is there)."""
        a, b = max(0, int(a)), min(self.n, int(b))
        n = max(0, b - a)
        out = np.empty(n) if out is None else out[:n]
        mv = memoryview(out).cast("B")
        got = 0
        while got < mv.nbytes:
            k = os.preadv(self._fds[c], [mv[got:]], (a * 8) + got)
            if k <= 0:
                raise OSError(f"{self.dir}: the phase spool ended early (read {got} of {mv.nbytes} bytes)")
            got += k
        return out

    def point(self, c: int, i: int) -> float:
        return float(self.read(c, i, i + 1)[0])

    def column(self, c: int) -> "Column":
        """Channel c as a :class:`Column` (what the identification reads)."""
        return Column(self.n, lambda a, b, out=None: self.read(c, a, b, out))

    def close(self) -> None:
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds = []
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Column:
    """One channel's phase as the chunked identification reads it: ``n`` points,
    ``read(a, b, out=None)`` giving points a <= i < b (into ``out`` when given, clipped to n)."""

    def __init__(self, n: int, read):
        self.n = int(n)
        self.read = read

    def __len__(self) -> int:
        return self.n

    def point(self, i: int) -> float:
        return float(self.read(i, i + 1)[0])


def _aligned(chunks: Iterable[np.ndarray], k: int, block: int) -> Iterator[np.ndarray]:
    """The rows of ``chunks`` again, in pieces whose lengths are multiples of ``block`` (the last
    excepted), so that the phase kernels' 64-sample blocks fall where the batch engine's do."""
    carry = np.empty((0, k))
    for ch in chunks:
        ch = np.asarray(ch, dtype=np.float64)
        if ch.ndim == 1:
            ch = ch[:, None]
        if ch.shape[1] != k:
            raise ValueError(f"a chunk has {ch.shape[1]} channels, the first had {k}")
        if carry.shape[0]:
            ch = np.concatenate([carry, ch])
        cut = ch.shape[0] // block * block
        if cut:
            yield ch[:cut]
        carry = ch[cut:]
    if carry.shape[0]:
        yield carry


def _first(source: Callable[[], Iterable[np.ndarray]]) -> tuple[int, bool, Iterator[np.ndarray]]:
    """(channels, 1-D?, the chunks) of a new read of the source."""
    it = iter(source())
    for ch in it:
        ch = np.asarray(ch)
        if ch.shape[0] == 0:
            continue
        k = 1 if ch.ndim == 1 else ch.shape[1]

        def again():
            yield ch
            yield from it
        return k, ch.ndim == 1, again()
    raise ValueError("the input holds no samples")


def _pool(k: int):
    """Threads for the channels (the kernels release the GIL): the CPUs this process may use."""
    from concurrent.futures import ThreadPoolExecutor

    from imunoise.analysis.deviation.kernels import default_workers

    return ThreadPoolExecutor(max(1, min(k, default_workers())))


class MeanSums:
    """The batch engine's compensated means of ``k`` channels, from chunks added in order (the
    double-double sums of the 64-sample blocks counted from the first sample, added exactly):
    what :func:`stream_oadev`'s first read computes, for a caller that reads the series anyway
    (the chunked data checks) and passes ``means=`` instead."""

    def __init__(self, k: int, block: int | None = None):
        self.k = int(k)
        self.block = _PHASE_BLOCK if block is None else int(block)
        self.parts = [[] for _ in range(self.k)]
        self.n = 0
        self.bad = 0
        self._carry = None
        self._zero = np.zeros(self.k)
        self._pool = None

    def add(self, ch: np.ndarray) -> None:
        ch = np.asarray(ch, dtype=np.float64)
        if ch.ndim == 1:
            ch = ch[:, None]
        if self._carry is not None and self._carry.shape[0]:  # the block the last chunk began: its rows only
            r = min((-self._carry.shape[0]) % self.block, ch.shape[0])
            self._carry = np.concatenate([self._carry, ch[:r]])
            ch = ch[r:]
            if self._carry.shape[0] % self.block:
                return
            self._sums(self._carry)
            self._carry = None
        cut = ch.shape[0] // self.block * self.block
        if cut:
            self._sums(ch[:cut])
        self._carry = ch[cut:]

    def _sums(self, ch: np.ndarray) -> None:
        k = self.k
        if k > 1 and ch.strides[0] != ch.itemsize:
            # rows together (a C-ordered chunk): all channels from one read, the batch
            # engine's row-chunk kernel (the same 64-sample blocks, so the same sums)
            o = np.zeros((k, 3))
            _nb_phase.chunk_sums(ch, 0, ch.shape[0], self._zero, o)
            sums = [tuple(o[c]) for c in range(k)]
        else:
            if self._pool is None:
                self._pool = _pool(k)
            sums = list(self._pool.map(lambda c: _nb_phase.chunk_sums1(ch[:, c], 0, ch.shape[0], 0.0), range(k)))
        for c, (hi, lo, bad) in enumerate(sums):
            if bad and not self.bad:  # the first channel's count, as the batch engine reports it
                self.bad = int(bad)
            self.parts[c] += [hi, lo]
        self.n += ch.shape[0]

    def close(self) -> None:
        """Stop the channel threads (:meth:`result` does)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def result(self) -> tuple[int, np.ndarray]:
        """``(n, means)``; ValueError for NaN or too few samples, as the batch engine says."""
        if self._carry is not None and self._carry.shape[0]:
            self._sums(self._carry)
            self._carry = None
        self.close()
        if self.bad:
            raise ValueError(f"data contains {self.bad} NaN or infinite value(s); remove or split the "
                             "record at them first")
        if self.n < 3:
            raise ValueError(f"data too short: {self.n} freq samples, need at least 3 for a deviation")
        return self.n, np.array([math.fsum(p) / self.n for p in self.parts])


def _means(source, block):
    """(n, k, means, 1-D?): the batch engine's compensated means, from one read."""
    k, one_d, it = _first(source)
    acc = MeanSums(k, block)
    for ch in _aligned(it, k, block):
        acc.add(ch)
        if acc.bad:
            break
    n, means = acc.result()
    return n, k, means, one_d


def _phase(source, k, means, rate, spool: PhaseSpool, block):
    """Integrate the input into the spool, chunk by chunk: one uninterrupted integration by the
    batch kernel (its double-double running sum carried across chunks), so the phase is bit for
    bit that of the batch engine on one thread (on several, each thread's piece restarts from an
    exactly rounded offset, which may move a value by an ulp)."""
    hl = [np.zeros(2) for _ in range(k)]
    last = np.zeros(k)
    for c in range(k):
        spool.append(c, np.zeros(1))  # x_0 = 0
    spool.grow(1)
    dt = 1.0 / rate
    _, _, it = _first(source)

    def one(c, ch, n):
        x = np.empty(n + 1)
        x[0] = last[c]
        _nb_stream.integrate_carry(ch[:, c], float(means[c]), hl[c], dt, x)
        spool.append(c, x[1:])
        last[c] = x[n]

    with _pool(k) as pool:
        for ch in _aligned(it, k, block):
            n = ch.shape[0]
            list(pool.map(lambda c: one(c, ch, n), range(k)))
            spool.grow(n)


def _b1_points(p: np.ndarray, m: int) -> float:
    """:func:`noise_id.b1_ratio` (not first-differenced) from the points p[i] = x[i m],
    i <= n: the same operations in the same order (Python floats are IEEE doubles)."""
    n = len(p) - 1
    if n < 2:
        return float("nan")
    avg = [(float(p[i + 1]) - float(p[i])) / m for i in range(n)]
    s = 0.0
    for v in avg:
        s += v
    mean = s / n
    ss = (avg[0] - mean) ** 2
    sd = 0.0
    prev = avg[0]
    for i in range(1, n):
        cur = avg[i]
        ss += (cur - mean) ** 2
        sd += (cur - prev) ** 2
        prev = cur
    svar = ss / (n - 1)
    avar = 0.5 * sd / (n - 1)
    return float("nan") if avar <= 0.0 else svar / avar


def _rn(col: Column, m: int, window: int) -> float:
    """:func:`noise_id.rn_ratio` at factor m from the spool: its block sums in one sequential
    pass, its strided terms point by point (few: the B1 regime leaves fewer than 30 averages)."""
    N = len(col)
    if N < 3 * m + 1:
        return float("nan")
    b = m // 64
    if b < 2:  # m < 128: the series is short (N < 30 m), read it whole
        return float(noise_id.rn_ratio(np.ascontiguousarray(col.read(0, N)), m))
    r = m % b
    nb = N // b
    offs = (r, (2 * r) % b, (3 * r) % b)
    x0 = col.point(0)
    P = np.zeros(nb + 1)
    R = np.zeros((3, nb + 1))
    step = max(1, window // b) * b
    offs_a = np.array(offs, dtype=np.int64)
    buf = np.empty(step)
    for a in range(0, nb * b + 1, step):  # windows of whole blocks; a block never straddles two
        w = col.read(a, a + step, out=buf)
        _nb_stream.rn_blocks(w, a, b, N, nb, offs_a, x0, P, R)
    for k in range(1, nb + 1):
        P[k] += P[k - 1]
    sm, nm = noise_id.rn_mvar_sum(P, R, N, m, b)  # the batch kernel's own loop over the same sums
    sa = 0.0
    na = 0
    j = 0
    while j + 2 * m < N:
        x_j, x_m, x_2m = col.point(j), col.point(j + m), col.point(j + 2 * m)
        d = x_2m - 2.0 * x_m + x_j
        sa += d * d
        na += 1
        j += b
    if nm == 0 or na == 0 or sa <= 0.0:
        return float("nan")
    return (sm / nm) / (sa / na)


def stream_oadev(source: Callable[[], Iterable[np.ndarray]], rate: float, taus="octave", confidence: float = 0.683,
                 *, spool_dir=None, window: int | None = None, progress=None, means=None) -> DeviationResult:
    """Overlapping Allan deviation of rate samples read in chunks (module docstring).

    Parameters
    ----------
    source : callable
        Called twice; each call returns an iterable of chunks of the same rate samples, in order,
        each an array (n_i,) or (n_i, channels), SI (rad/s, m/s^2). Any chunk sizes.
    rate : float
        Sample rate, Hz (tau0 = 1/rate).
    taus, confidence
        As for :func:`imunoise.analysis.oadev`.
    spool_dir : path, optional
        Where the phase spool goes (8 bytes per sample and channel; default the system's
        temporary directory).
    window : int, optional
        Phase points per window of the sums (default :data:`WINDOW`; a multiple of 16384; memory about 8 x 3 x window
        bytes for the long factors).
    progress : callable(fraction, message), optional
    means : (int, ndarray), optional
        ``(n, means)`` of the series as :class:`MeanSums` gives them, from a read the caller
        makes anyway: the first read is skipped (the series is then read once).

    Returns
    -------
    DeviationResult
        Exactly the fields of ``oadev(data, rate, "freq", taus, confidence)`` for the whole
        series, 2-D (channels last) for 2-D chunks.
    """
    rate = float(rate)
    if not (rate > 0 and math.isfinite(rate)):
        raise ValueError(f"rate must be a positive number of samples per second, got {rate!r}")
    confidence = float(confidence)
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be between 0 and 1, got {confidence!r}")
    window = WINDOW if window is None else window  # the module's, read now (tests shrink it)
    window = max(_LAG1_BLOCK, int(window) // _LAG1_BLOCK * _LAG1_BLOCK)
    prog = progress or (lambda f, msg: None)
    prog(0.0, "means")
    if means is None:
        n, k, means, one_d = _means(source, _PHASE_BLOCK)
    else:
        n, means = int(means[0]), np.asarray(means[1], dtype=np.float64)
        k, one_d = len(means), False
    N = n + 1
    m = valid_factors("oadev", N, rate, taus)
    if m.size == 0:
        raise ValueError(f"no valid tau for oadev: {N} phase points at rate {rate:g} Hz and taus={taus!r}")
    tau = m / rate
    nterms = _n_terms("oadev", N, m).astype(np.int64)
    shape = (len(m), k)
    dev, lo, hi, edf = (np.empty(shape) for _ in range(4))
    alpha = np.empty(shape, dtype=np.int64)
    with PhaseSpool(k, spool_dir) as spool:
        spool.reserve(N)
        prog(0.1, "phase")
        _phase(source, k, means, rate, spool, _PHASE_BLOCK)
        done = [0]

        def one(c):
            S, a_c = _channel(spool, c, m, nterms, window)
            done[0] += 1
            prog(0.3 + 0.7 * done[0] / k, f"channel {done[0]} of {k}")
            return S, a_c

        with _pool(k) as pool:  # a channel per thread, each with its own windows
            for c, (S, a_c) in enumerate(pool.map(one, range(k))):
                dev[:, c] = np.sqrt(S / (2.0 * nterms * tau**2))
                alpha[:, c] = a_c
                edf[:, c] = [edf_for("oadev", int(a), int(mm), N) for a, mm in zip(a_c, m)]
                lo[:, c], hi[:, c] = chi2_interval(dev[:, c], edf[:, c], confidence)
    prog(1.0, "done")
    nn = np.repeat(nterms[:, None], k, axis=1)
    mean = means
    if one_d and k == 1:
        dev, lo, hi, edf, nn, alpha = (v[:, 0] for v in (dev, lo, hi, edf, nn, alpha))
        mean = means[0]
    return DeviationResult("oadev", tau, m, dev, lo, hi, edf, nn, alpha, confidence, mean)


def _plan(N: int, m: np.ndarray):
    """Which factors identify_many identifies, and by which estimator: (own, the factors of the
    lag-1 sweep, identify_many's fallback factor when no factor of the call has enough averages)."""
    kind = "oadev"
    averages = (N - 1) // np.maximum(m, 1)
    own = averages >= noise_id.ID_MIN_AVERAGES[kind]
    acf = own & (averages >= noise_id.ACF_MIN_AVERAGES)
    extra = None
    if not own.any():
        m_cut = (N - 1) // noise_id.ID_MIN_AVERAGES[kind]
        extra = m_cut if m_cut >= 1 else None
    acf_ms = list(m[acf])
    if extra is not None and (N - 1) // extra >= noise_id.ACF_MIN_AVERAGES:
        acf_ms.append(extra)
    return own, np.ascontiguousarray(acf_ms, dtype=np.int64), extra


def _channel(spool: PhaseSpool, c: int, m: np.ndarray, nterms: np.ndarray, window: int):
    """(S_m sums of squares, identified alpha) of channel c, from sequential windows."""
    col = spool.column(c)
    N = len(col)
    small = 2 * m <= _FUSE_SPAN
    ms, ml = np.ascontiguousarray(m[small]), m[~small]
    S = np.zeros(m.size)
    own, acf_ms, extra = _plan(N, m)
    st, nxt, cnt = noise_id.lag1_state(acf_ms)
    span = 2 * int(ms[-1]) if ms.size else 0
    n_max = N - 2 * int(ms[0]) if ms.size else 0
    part = np.zeros(ms.size)
    for g0, lo_i, w in _windows(col, window, span):
        if acf_ms.size:
            noise_id.lag1_sweep(w, lo_i, g0, min(N, g0 + window), acf_ms, _DMAX, st, nxt, cnt)
        if ms.size and g0 < n_max:
            x = w[g0 - lo_i:]
            _nb_diff.fused_small(x, ms, 2, 0, min(window, n_max - g0), part)
    S[small] = part
    if ml.size:
        S[~small] = _long_sums(col, ml)
    return S, _identify(col, m, nterms, own, acf_ms, extra, st, cnt, window)


_DMAX = 2  # the Allan family's most differences (noise_id)


def _windows(col: Column, window: int, span: int):
    """(g0, index of w[0], w) for the windows of ``window`` points from g0, each with the _PAD
    points before it and ``span`` after; point g0 lands at a 64-byte boundary, as in the batch
    engine's phase buffer, so that the vectorised kernels split their loops alike (with
    reassociation allowed, where a loop's vector body starts changes the last bits of a sum)."""
    N = len(col)
    buf = _aligned_buffer(_PAD + min(window, N) + span)
    for g0 in range(0, N, window):
        lo_i = max(0, g0 - _PAD)
        w = col.read(lo_i, min(N, g0 + window + span), out=buf[_PAD - (g0 - lo_i):])
        yield g0, lo_i, w


def _identify(col, m, nterms, own, acf_ms, extra, st, cnt, window) -> np.ndarray:
    """identify_many's alphas from the finished lag-1 sweep and, where fewer than 30 averages
    remain, B1 (and R(n)) read from the column."""
    kind = "oadev"
    N = len(col)
    r1 = None
    if acf_ms.size:
        idx = noise_id.lag1_tail_index(acf_ms, cnt, _DMAX)
        tails = np.zeros((acf_ms.size, 5))
        for i in range(idx.shape[0]):
            for j in range(idx.shape[1]):
                if idx[i, j] >= 0:
                    tails[i, j] = col.point(int(idx[i, j]))
        r1 = noise_id.lag1_finish(acf_ms, _DMAX, st, cnt, tails)
    r1_of = {int(mm): r1[i] for i, mm in enumerate(acf_ms)} if r1 is not None else {}

    def identify(mm: int, n_terms: int) -> int:
        if (N - 1) // mm >= noise_id.ACF_MIN_AVERAGES:
            return noise_id._from_acf(kind, r1_of[mm])
        return _from_b1(col, mm, n_terms, window)

    out = np.zeros(m.size, dtype=np.int64)
    for i in np.flatnonzero(own):
        out[i] = identify(int(m[i]), int(nterms[i]))
    if not own.all():
        if own.any():
            last = int(out[own][np.argmax(m[own])])
        else:
            last = identify(extra, noise_id._terms(kind, N, extra)) if extra is not None else 0
        out[~own] = last
    return out


def identify_oadev(col: Column, m: np.ndarray, nterms: np.ndarray, *, window: int = WINDOW) -> np.ndarray:
    """The noise (alpha) :func:`noise_id.identify_many` identifies for the overlapping ADEV at
    factors ``m`` (``nterms`` their term counts), from a phase :class:`Column` read in windows:
    memory of one window whatever the series' length. What a growing run's refresh uses, whose
    phase is in a file (``imunoise.analysis.live``)."""
    m = np.asarray(m, dtype=np.int64)
    window = max(_LAG1_BLOCK, int(window) // _LAG1_BLOCK * _LAG1_BLOCK)
    N = len(col)
    own, acf_ms, extra = _plan(N, m)
    st, nxt, cnt = noise_id.lag1_state(acf_ms)
    if acf_ms.size:
        for g0, lo_i, w in _windows(col, window, 0):
            noise_id.lag1_sweep(w, lo_i, g0, min(N, g0 + window), acf_ms, _DMAX, st, nxt, cnt)
    return _identify(col, m, np.asarray(nterms, dtype=np.int64), own, acf_ms, extra, st, cnt, window)


def _from_b1(col: Column, m, n_terms, window) -> int:
    """noise_id._from_b1 for the overlapping ADEV, from a phase column."""
    N = len(col)
    nav = (N - 1) // m
    p = np.array([col.point(i * m) for i in range(nav + 1)])
    b1 = _b1_points(p, m)
    nb = int(n_terms)
    if not np.isfinite(b1) or nb < 2:
        return 0
    mu = noise_id.b1_mu(b1, nb)
    if mu == -2:
        rn = _rn(col, m, window)
        if np.isfinite(rn):
            return 2 if rn < noise_id.rn_boundary(m) else 1
        return 2
    return noise_id._MU_TO_ALPHA[mu]


#: points per window of the long factors' sums (one window per distinct offset is held)
LONG_WINDOW = 1 << 20


def _long_sums(col: Column, ms: np.ndarray, window: int | None = None) -> np.ndarray:
    """S(m) = sum_{i < N - 2m} ((x[i+2m] - x[i+m]) - (x[i+m] - x[i]))^2 for the long factors ms,
    window by window of i: the windows at the distinct offsets 0, m, 2m (octave factors share
    them: 2m is the next factor's m) are each read once and used by every factor that needs them."""
    window = LONG_WINDOW if window is None else int(window)  # the module's, read now (tests shrink it)
    N = len(col)
    ms = [int(v) for v in ms]
    offs = sorted({0, *ms, *(2 * m for m in ms)})
    bufs = {o: _aligned_buffer(window + _PAD)[_PAD:] for o in offs}
    acc = np.zeros(len(ms))
    n_max = N - 2 * min(ms)
    for a in range(0, n_max, window):
        got = {}
        for o in offs:
            if a + o < N and any(a < N - 2 * m and o in (0, m, 2 * m) for m in ms):
                got[o] = col.read(a + o, min(N, a + o + window), out=bufs[o])
        for j, m in enumerate(ms):
            e = min(window, N - 2 * m - a)
            if e > 0:
                acc[j] += _nb_stream.sq2_three(got[0][:e], got[m][:e], got[2 * m][:e])
    return acc


__all__ = ["stream_oadev", "identify_oadev", "PhaseSpool", "Column", "MeanSums", "WINDOW"]
