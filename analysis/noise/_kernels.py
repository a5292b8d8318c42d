"""One-pass numba kernels for the data checks.

Why our own: the checks read a 12 h, 200 Hz, 6-channel recording (8.6e6 x 6 float64) and numpy
would walk each column several times (extremes, counts, window sums, window sums of squares):
about 4 s. One pass per kernel in the array's own memory order costs about 0.1 s. Readers give
row-major (C) or column-major (F, e.g. Parquet columns) arrays; each kernel has a variant for
each, so nothing is copied.

Data with contiguous columns (what every reader but a bare ``.npy`` gives) take one pass per channel that
also counts the samples at the running extremes (no second pass for the counts), the channels
spread over threads (``nogil``): 0.04 s for the 12 h recording on two cores, against 0.2 s for
the row-block pass plus the count pass. Its window sums are reassociated (vectorised), so they
agree with the row-major variant's to rounding, not bit for bit.
"""

from __future__ import annotations

from imunoise.analysis._jit import njit
import numpy as np


@njit(cache=True, inline="always")
def _block(x, r, h, lw):
    nb = 0
    sa = 0.0
    sq = 0.0
    for i in range(x.shape[0]):
        v = x[i]
        h = v if v > h else h  # NaN compares false: skipped
        lw = v if v < lw else lw
        nb += not np.isfinite(v)
        d = v - r
        sa += d
        sq += d * d
    return h, lw, nb, sa, sq


@njit(cache=True, aot=("float64[:, ::1], boolean, int64",))
def _pass1(data, channel_major, L):
    """max, min, non-finite count and window sums/sums of squares, one pass, few branches."""
    if channel_major:
        c, n = data.shape
    else:
        n, c = data.shape
    B = L if L > 0 else 4096  # row blocks (windows), so a row-major block stays in cache
    W = n // L if L > 0 else 0
    ws = np.zeros((W, c))
    wq = np.zeros((W, c))
    ref = np.empty(c)
    hi = np.full(c, -np.inf)
    lo = np.full(c, np.inf)
    bad = np.zeros(c, dtype=np.int64)
    for j in range(c):
        ref[j] = data[j, 0] if channel_major else data[0, j]
    for a in range(0, n, B):
        e = min(a + B, n)
        w = a // B
        for j in range(c):
            if channel_major:
                h, lw, nb, sa, sq = _block(data[j, a:e], ref[j], hi[j], lo[j])
            else:
                h, lw, nb, sa, sq = _block(data[a:e, j], ref[j], hi[j], lo[j])
            hi[j], lo[j] = h, lw
            bad[j] += nb
            if L > 0 and w < W:
                ws[w, j] = sa
                wq[w, j] = sq
    return hi, lo, bad, ws, wq, ref


# Not inline="always": numba inlines that into the caller's IR, where the caller's flags (no
# fastmath) apply and the sums stay one scalar chain; as a call, LLVM still inlines it and keeps
# its reassociation (0.7 of the column pass's time).
@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _window_moments(x, a, e, r):
    """sum and sum of squares of ``x[a:e] - r`` (reassociated: vectorised, memory speed)."""
    sa = 0.0
    sq = 0.0
    for i in range(a, e):
        d = x[i] - r
        sa += d
        sq += d * d
    return sa, sq


@njit(cache=True, nogil=True, inline="always")
def _extremes(x, a, e):
    """max and min of ``x[a:e]`` skipping NaN, in four lanes (one compare chain is latency-bound)."""
    h0 = h1 = h2 = h3 = -np.inf
    l0 = l1 = l2 = l3 = np.inf
    i = a
    while i + 4 <= e:
        v0 = x[i]
        v1 = x[i + 1]
        v2 = x[i + 2]
        v3 = x[i + 3]
        h0 = v0 if v0 > h0 else h0
        h1 = v1 if v1 > h1 else h1
        h2 = v2 if v2 > h2 else h2
        h3 = v3 if v3 > h3 else h3
        l0 = v0 if v0 < l0 else l0
        l1 = v1 if v1 < l1 else l1
        l2 = v2 if v2 < l2 else l2
        l3 = v3 if v3 < l3 else l3
        i += 4
    while i < e:
        v = x[i]
        h0 = v if v > h0 else h0
        l0 = v if v < l0 else l0
        i += 1
    h0 = h1 if h1 > h0 else h0
    h2 = h3 if h3 > h2 else h2
    l0 = l1 if l1 < l0 else l0
    l2 = l3 if l3 < l2 else l2
    return (h2 if h2 > h0 else h0), (l2 if l2 < l0 else l0)


@njit(cache=True, nogil=True, aot=("float64[::1], int64, float64[:, ::1], float64[:, ::1], int64, float64",))
def _column_pass(x, L, ws, wq, j, r):
    """One channel (1-D ``x``): ``(hi, count at hi, lo, count at lo, non-finite, ref)`` and the
    sums of ``x - ref`` and their squares over windows of ``L`` rows into ``ws[:, j]``,
    ``wq[:, j]`` (``ref = r``: ``x[0]`` for a whole column, the column's first value for a block
    of it (the chunked checks); the tail that fills no window left out of them).

    Window by window (the window sits in L1 for the three short loops): the moments, the window's
    extremes, and the samples equal to them only when they reach the running extremes (rare
    after the first windows), so the counts at the final extremes need no second pass. A window
    whose moments are not finite holds a NaN or an infinity: only it is counted.
    """
    n = x.shape[0]
    W = ws.shape[0]
    h = -np.inf
    lw = np.inf
    ch = 0
    cl = 0
    nb = 0
    for a in range(0, n, L):
        e = min(a + L, n)
        sa, sq = _window_moments(x, a, e, r)
        w = a // L
        if w < W:
            ws[w, j] = sa
            wq[w, j] = sq
        if not np.isfinite(sa + sq):
            for i in range(a, e):
                nb += not np.isfinite(x[i])
        bh, bl = _extremes(x, a, e)
        if bh >= h and bh > -np.inf:
            c = 0
            for i in range(a, e):
                c += x[i] == bh
            if bh > h:
                h = bh
                ch = c
            else:
                ch += c
        if bl <= lw and bl < np.inf:
            c = 0
            for i in range(a, e):
                c += x[i] == bl
            if bl < lw:
                lw = bl
                cl = c
            else:
                cl += c
    if h == -np.inf:  # no sample above -inf: count those at -inf, as _count_eq would
        ch = 0
        for i in range(n):
            ch += x[i] == h
    if lw == np.inf:
        cl = 0
        for i in range(n):
            cl += x[i] == lw
    return h, ch, lw, cl, nb, r


@njit(cache=True, aot=("float64[:], float64, float64", "float64[::1], float64, float64",
                        "readonly(float64[:]), float64, float64"))
def _pass2(x, hi, lo):
    """Counts at the max and min of one column, the next levels inside and their counts."""
    ch = 0
    cl = 0
    hi2 = -np.inf
    lo2 = np.inf
    for i in range(x.shape[0]):
        v = x[i]
        if v == hi:
            ch += 1
        elif v > hi2:
            hi2 = v
        if v == lo:
            cl += 1
        elif v < lo2:
            lo2 = v
    ch2 = 0
    cl2 = 0
    for i in range(x.shape[0]):
        v = x[i]
        ch2 += v == hi2
        cl2 += v == lo2
    return ch, hi2, ch2, cl, lo2, cl2


@njit(cache=True, aot=("float64[:], float64, float64", "readonly(float64[:]), float64, float64"))
def _count_eq(x, hi, lo):
    ch = 0
    cl = 0
    for i in range(x.shape[0]):
        v = x[i]
        ch += v == hi
        cl += v == lo
    return ch, cl


def _layout(data):
    """(array to pass, channel_major) without copying when the data are C or F ordered."""
    if data.flags.c_contiguous:
        return data, False
    if data.flags.f_contiguous:
        return data.T, True
    return np.ascontiguousarray(data), False


def levels(data: np.ndarray, window: int = 0, ref=None, second: bool = True):
    """Per column: the two largest and two smallest distinct finite values with their counts,
    the number of non-finite values and, with ``window`` > 0, the window sums of
    :func:`window_sums` (from the same pass). The second levels are looked for only in columns
    with at least 3 samples at an extreme (a possible rail); elsewhere they are NaN, count 0.

    Returns ``hi, cnt_hi, hi2, cnt_hi2, lo, cnt_lo, lo2, cnt_lo2, bad`` (arrays of length c), and
    ``(s, q, ref)`` as well when ``window`` > 0. ``ref`` (one value per column): the window sums'
    reference for a block of a longer series (its first row; default this block's first row),
    summed as the whole series' would be (the chunked checks, :mod:`imunoise.analysis.noise.chunked`).
    ``second=False`` skips the second levels (a block's are not the series').
    """
    data = np.asarray(data, dtype=np.float64)
    c = data.shape[1]
    ch, cl, ch2, cl2 = (np.zeros(c, dtype=np.int64) for _ in range(4))
    hi2, lo2 = np.full(c, np.nan), np.full(c, np.nan)
    if data.strides[0] == data.itemsize and window > 0 and data.shape[0] > 0:  # contiguous columns
        hi, lo, bad, ws, wq, ref = _by_column(data, int(window), ch, cl, ref)
    else:
        a, cm = _layout(data)
        if ref is None:
            hi, lo, bad, ws, wq, ref = _pass1(a, cm, int(window))
        else:  # the same sums in the same order, about the given reference
            hi, lo, bad, _, _, _ = _pass1(a, cm, 0)
            ws, wq, ref = window_sums(data, int(window), ref) if window > 0 else (None, None, ref)
        for j in range(c):
            ch[j], cl[j] = _count_eq(data[:, j], hi[j], lo[j])
    for j in range(c if second else 0):
        col = data[:, j]
        if ch[j] >= 3 or cl[j] >= 3:
            _, hi2[j], ch2[j], _, lo2[j], cl2[j] = _pass2(col, hi[j], lo[j])
    out = (hi, ch, hi2, ch2, lo, cl, lo2, cl2, bad)
    return out + ((ws, wq, ref),) if window > 0 else out


def _by_column(data, L, ch, cl, ref=None):
    """:func:`_pass1` and the extreme counts for column-major ``data``, channels on threads
    (window sums about ``ref``, default the first row)."""
    from imunoise.analysis.deviation.kernels import _run, default_workers

    n, c = data.shape
    W = n // L
    ws = np.zeros((W, c))
    wq = np.zeros((W, c))
    ref = data[0] if ref is None else ref
    res = _run(_column_pass, [(data[:, j], L, ws, wq, j, float(ref[j])) for j in range(c)],
               1 if n * c < (1 << 16) else default_workers())
    hi = np.array([r[0] for r in res])
    lo = np.array([r[2] for r in res])
    bad = np.array([r[4] for r in res], dtype=np.int64)
    ref = np.array([r[5] for r in res])
    ch[:] = [r[1] for r in res]
    cl[:] = [r[3] for r in res]
    return hi, lo, bad, ws, wq, ref


@njit(cache=True, nogil=True, aot=("float64[::1], float64",))
def odd_intervals(t, gap):
    """Indices i where t[i+1] - t[i] <= 0 or > gap."""
    n = t.shape[0]
    k = 0
    for i in range(n - 1):  # branch-free count (vectorised); the second loop runs only if needed
        d = t[i + 1] - t[i]
        k += (d <= 0.0) | (d > gap)
    out = np.empty(k, dtype=np.int64)
    if k == 0:
        return out
    k = 0
    for i in range(n - 1):
        d = t[i + 1] - t[i]
        if d <= 0.0 or d > gap:
            out[k] = i
            k += 1
    return out


@njit(cache=True, aot=("float64[:, ::1], int64, boolean, float64[::1]",))
def _window_sums(data, L, channel_major, ref):
    if channel_major:
        c, n = data.shape
    else:
        n, c = data.shape
    W = n // L
    s = np.zeros((W, c))
    q = np.zeros((W, c))
    if channel_major:
        for j in range(c):
            r = ref[j]
            for w in range(W):
                a = 0.0
                b = 0.0
                for i in range(w * L, (w + 1) * L):
                    d = data[j, i] - r
                    a += d
                    b += d * d
                s[w, j] = a
                q[w, j] = b
    else:
        for w in range(W):
            for i in range(w * L, (w + 1) * L):
                for j in range(c):
                    d = data[i, j] - ref[j]
                    s[w, j] += d
                    q[w, j] += d * d
    return s, q, ref


def window_sums(data: np.ndarray, L: int, ref=None):
    """Sums and sums of squares over consecutive windows of L rows (the tail is dropped), per column,
    about the first row (so a large offset such as gravity costs no precision), or about ``ref``
    (one value per column: a block of a longer series about that series' first row): ``(s, q, ref)``
    with ``s, q`` of shape (n // L, c). Each window's sums add its rows in order, whatever the
    memory layout: a window's sums do not depend on where the block it sits in starts."""
    data = np.asarray(data, dtype=np.float64)
    a, cm = _layout(data)
    ref = np.array(data[0] if ref is None else ref, dtype=np.float64)
    return _window_sums(a, int(L), cm, ref)


@njit(cache=True, nogil=True, aot=("float64[:], int64", "float64[::1], int64"))
def running_median(p, size):
    """Median of every ``size``-point neighbourhood (``size`` odd), the ends extended with the end
    values: ``scipy.ndimage.median_filter(p, size, mode="nearest")``, the same numbers (a median of
    an odd count is one of the values). A sorted copy of the window is updated by one removal and
    one insertion per step: O(n size), a fraction of a millisecond for a Welch spectrum.
    """
    n = p.shape[0]
    h = size // 2
    out = np.empty(n)
    if n == 0:
        return out
    win = np.empty(size)
    for k in range(size):  # the window centred on 0: p[0] repeated h times, then p[0..h]
        win[k] = p[min(max(k - h, 0), n - 1)]
    win.sort()
    for i in range(n):
        out[i] = win[h]
        if i + 1 == n:
            break
        old = p[min(max(i - h, 0), n - 1)]
        new = p[min(i + 1 + h, n - 1)]
        j = np.searchsorted(win, old)  # remove one copy of old ...
        while j < size - 1:
            win[j] = win[j + 1]
            j += 1
        j = np.searchsorted(win[: size - 1], new)  # ... insert new
        k = size - 1
        while k > j:
            win[k] = win[k - 1]
            k -= 1
        win[j] = new
    return out


@njit(cache=True, nogil=True, aot=("float64[::1], int64",))
def positive_intervals(t, stop):
    """The intervals ``t[i + 1] - t[i]`` that are > 0, for ``i < stop - 1`` (no temporaries)."""
    k = 0
    for i in range(stop - 1):
        k += t[i + 1] - t[i] > 0.0
    out = np.empty(k)
    k = 0
    for i in range(stop - 1):
        d = t[i + 1] - t[i]
        if d > 0.0:
            out[k] = d
            k += 1
    return out


def warm_up() -> None:
    """Load the compiled kernels (numba's on-disk cache) for the argument types a Parquet, CSV or
    NumPy recording gives them, on tiny inputs: called from a helper thread while a file is read
    (see ``imunoise.analysis.pipeline.analyze_path``), so the first real call does not pay for it."""
    x = np.asfortranarray(np.arange(24.0).reshape(8, 3))
    levels(x, 2)
    levels(np.ascontiguousarray(x), 2)
    window_sums(x, 2)
    odd_intervals(np.arange(8.0), 1.5)
    running_median(np.arange(8.0), 3)
    _pass2(x[:, 0], 7.0, 0.0)
    positive_intervals(np.arange(8.0), 8)
