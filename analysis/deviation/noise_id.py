"""Power-law noise identification at each averaging time, the way Stable32 does it.

The dominant noise at tau = m tau0 is described by the exponent alpha of S_y(f) ~ f^alpha
(2 white PM, 1 flicker PM, 0 white FM, -1 flicker FM, -2 random-walk FM, and for the Hadamard
variances also -3 flicker-walk and -4 random-run FM). Two estimators are combined, as in
Stable32 (W. J. Riley, "Handbook of Frequency Stability Analysis", NIST SP 1065, 2008,
section 5.6), with the details that reproduce its published tables (tests/reference/stable32):

Lag-1 autocorrelation, when at least 30 non-overlapped frequency averages remain
    W. J. Riley and C. A. Greenhall, "Power law noise identification using the lag 1
    autocorrelation", Proc. 18th EFTF, 2004 (SP 1065 section 5.6.2). The phase is decimated
    by m (z_t = x[t m]; no averaging, no detrending), then differenced d = 0, 1, ... times
    until delta = r1/(1 + r1) < 0.25 or d = dmax (2 for the Allan family and TOTVAR, 3 for
    the Hadamard variances), where r1 = sum (z_t - zbar)(z_{t+1} - zbar) / sum (z_t - zbar)^2.
    Then p = -2 (delta + d) and alpha = round(p) + 2, kept within [-2, 2] ([-4, 2] Hadamard).

B1 ratio, when fewer remain
    J. A. Barnes, NBS TN 375 (1969); D. A. Howe et al., "A total estimator of the Hadamard
    function used for GPS operations", 32nd PTTI, 2000 (table 3); SP 1065 section 5.6.1.
    B1 = s^2 / AVAR of the n = (N-1)//m non-overlapped m-averages of the frequency (s^2 the
    ordinary sample variance), compared with its expectation
    B1(N', mu) = N' (1 - N'^mu) / (2 (N' - 1)(1 - 2^mu)) (mu the tau exponent of AVAR, with
    the limits at mu = 0 and -1), boundaries at the geometric means of neighbouring values.
    N' = n for the non-overlapped estimators; for the overlapped ones Stable32 uses the
    estimator's term count (its "#" column), which is what reproduces its tables: with that
    large N' a random-walk B1 reads as flicker FM and B1 near 1 as white FM.
    mu = -2 covers both PM noises; R(n) = MVAR/AVAR separates them (expected 1/m for white PM
    and 3.37/(1.04 + 3 ln(pi m)) for flicker PM, NIST TN 1337, boundary at the geometric
    mean). For the Hadamard variances a random-walk result (mu = 1) is refined by B1 of the
    frequency data taken as phase, adding 2 to its mu (SP 1065 section 5.6.1): alpha -3, -4.

No identification at the longest taus: the noise of the previous tau is kept
    Where fewer non-overlapped averages (N - 1) // m remain than :data:`ID_MIN_AVERAGES` of
    the estimator (10 for ADEV and HDEV, 8 for the overlapped and modified ones, 4 for TOTDEV,
    whose reflected extension doubles the series), Stable32 does not identify the noise: its
    Alpha column repeats that of the previous (shorter) tau it identified, and the interval is
    that noise's. We do the same: such a tau takes the alpha of the longest tau of the same call
    that has enough averages, or, when the call has none, that of the longest factor that does,
    (N - 1) // ID_MIN_AVERAGES. The rule and its thresholds are read from Stable32's tables,
    not from its documentation (whose text on this we could not retrieve): the 43 tables of
    the four data sets of allantools 2024.6 (PHASE.DAT, 5071A, GPS 1 PPS, pink frequency; 4,916
    rows) agree with it at every tau past the threshold (the fixed-noise tables aside), and
    each threshold is sharp: one average more or fewer makes more rows disagree
    (test_kept_noise_thresholds_are_sharp). Stable32 1.53's all-tau PHASE.DAT
    tables, whose "alpha = 1 at the longest taus whatever B1 says" we once read as a version
    quirk, follow the same rule: 1 is the alpha of their last identified tau. A consequence,
    Stable32's too: the alpha (and interval) of such a tau depends on which taus were asked
    for with it; :func:`identify_many` documents the choice.

Known differences from the tables, each on a knife edge: 5071A AF 53297 (B1 = 2.91 against
a boundary of 3.04; Stable32 reads random walk there, we flicker FM); pink frequency AF 218
and 280 (lag-1 ACF alpha 0.514 and 0.507, rounded to 1; Stable32 says 0) and AF 831 for ADEV
and HDEV (B1 = 0.8501 against a boundary of 0.8500).

Cost: the lag-1 ACFs of all taus come from one cache-blocked sweep over the phase array
(:func:`lag1_acf_many`); B1 is O(N/m) per tau and R(n) one pass with strided starts. Nothing
of size N is allocated and x is never copied or written.
"""

from __future__ import annotations

import math

from imunoise.analysis._jit import njit
import numpy as np

ACF_MIN_AVERAGES = 30  # SP 1065 5.6: the lag-1 ACF method needs about 30 points or more
#: fewest non-overlapped averages (N - 1) // m at which Stable32 identifies the noise; at longer
#: taus it keeps the previous tau's (module docstring; tests/deviation/test_stable32_reference.py)
ID_MIN_AVERAGES = {"adev": 10, "hdev": 10, "oadev": 8, "mdev": 8, "tdev": 8, "ohdev": 8, "totdev": 4}
# alpha of each AVAR tau exponent mu (mu = -2 is resolved into 2 or 1 by R(n)).
_MU_TO_ALPHA = {-2: 2, -1: 0, 0: -1, 1: -2, 2: -3, 3: -4}


_BLOCK = 16384  # elements per cache block of the fused sweep (128 kB, stays in L2)


# reassoc lets LLVM split the running sums into vector lanes (1.8x here); the sums are of
# shifted, finite values, so the reordering costs no accuracy that matters for r1.
# The steady-state sums read the points through shifted views (index j >= 0 known to LLVM):
# with y[j - 1] numba's negative-index wraparound makes the loads gathers.
@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _moments2(y, f0, f1, f2, u0, u1, u2, q0, q1, q2, w):
    """Add the points y[3:] to the shifted sums of orders 0..2 and the raw squares of order 3
    (y[:3] are the three points before them)."""
    n = y.shape[0] - 3
    y3 = y[3:]
    y2 = y[2:2 + n]
    y1 = y[1:1 + n]
    y0 = y[0:n]
    for j in range(n):
        v = y3[j]
        p1 = y2[j]
        p2 = y1[j]
        bv = v - p1
        bp = p1 - p2
        cv = bv - bp
        ev = cv - (bp - (p2 - y0[j]))
        z0 = v - f0
        z1 = bv - f1
        z2 = cv - f2
        u0 += z0
        u1 += z1
        u2 += z2
        q0 += z0 * z0
        q1 += z1 * z1
        q2 += z2 * z2
        w += ev * ev
    return u0, u1, u2, q0, q1, q2, w


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _moments3(y, f0, f1, f2, f3, u0, u1, u2, u3, q0, q1, q2, q3, w):
    """:func:`_moments2` to order 3 (and raw squares of order 4); y[:4] are the points before."""
    n = y.shape[0] - 4
    y4 = y[4:]
    y3 = y[3:3 + n]
    y2 = y[2:2 + n]
    y1 = y[1:1 + n]
    y0 = y[0:n]
    for j in range(n):
        v = y4[j]
        p1 = y3[j]
        p2 = y2[j]
        p3 = y1[j]
        bv = v - p1
        bp = p1 - p2
        bq = p2 - p3
        cv = bv - bp
        cp = bp - bq
        ev = cv - cp
        gv = ev - (cp - (bq - (p3 - y0[j])))
        z0 = v - f0
        z1 = bv - f1
        z2 = cv - f2
        z3 = ev - f3
        u0 += z0
        u1 += z1
        u2 += z2
        u3 += z3
        q0 += z0 * z0
        q1 += z1 * z1
        q2 += z2 * z2
        q3 += z3 * z3
        w += gv * gv
    return u0, u1, u2, u3, q0, q1, q2, q3, w


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"},
      aot=("float64[::1], int64, int64, int64, int64[::1], int64, float64[:, ::1], int64[::1], int64[::1]",))
def lag1_sweep(x, off, g0, g1, ms, dmax, st, nxt, cnt):
    """Advance the lag-1 sweep of :func:`lag1_acf_many` over the points g0 <= i < g1 of the phase.

    ``x[j]`` is the phase point ``off + j``: the whole series (off = 0) or a chunk of it that
    holds the points g0 - dmax - 1 .. g1 - 1 (the unit-stride path rereads the dmax + 1 points
    before a block). ``st`` (T, 17), ``nxt`` and ``cnt`` (T,) are the sweep's state, zeros at the
    start, carried from chunk to chunk. g0 must be a multiple of the block (16384 points) and g1
    too unless it is the series' end: then a chunked sweep visits the same blocks as one call over
    the whole series, and gives the same bits.
    """
    T = ms.shape[0]
    for b0 in range(g0, g1, _BLOCK):
        b1 = min(g1, b0 + _BLOCK)
        for k in range(T):
            i = nxt[k]
            if i >= b1:
                continue
            m = ms[k]
            s = st[k]
            f0, f1, f2, f3 = s[0], s[1], s[2], s[3]
            u0, u1, u2, u3 = s[4], s[5], s[6], s[7]
            q0, q1, q2, q3 = s[8], s[9], s[10], s[11]
            w = s[12]
            a, b, c, e = s[13], s[14], s[15], s[16]
            t = cnt[k]
            while t <= dmax + 1 and i < b1:  # start-up: orders begin one point apart
                v = x[i - off]
                if t == 0:
                    f0 = v
                z = v - f0
                u0 += z
                q0 += z * z
                if t >= 1:
                    bv = v - a
                    if t == 1:
                        f1 = bv
                    z = bv - f1
                    u1 += z
                    q1 += z * z
                    if t >= 2:
                        cv = bv - b
                        if t == 2:
                            f2 = cv
                        z = cv - f2
                        u2 += z
                        q2 += z * z
                        if t >= 3:
                            ev = cv - c
                            if dmax == 2:
                                w += ev * ev
                            else:
                                if t == 3:
                                    f3 = ev
                                z = ev - f3
                                u3 += z
                                q3 += z * z
                                if t >= 4:
                                    gv = ev - e
                                    w += gv * gv
                            e = ev
                        c = cv
                    b = bv
                a = v
                t += 1
                i += m
            nloc = (b1 - i + m - 1) // m if i < b1 else 0
            if nloc > 0 and m == 1:
                # unit stride: the moments in a loop without a recurrence, which LLVM
                # vectorises (each difference recomputed from the points, bit for bit what
                # extending the previous one gives): 3x faster than the loop below
                y = x[i - off - dmax - 1:i - off + nloc]
                if dmax == 2:
                    u0, u1, u2, q0, q1, q2, w = _moments2(y, f0, f1, f2, u0, u1, u2, q0, q1, q2, w)
                else:
                    u0, u1, u2, u3, q0, q1, q2, q3, w = _moments3(y, f0, f1, f2, f3, u0, u1, u2, u3,
                                                                  q0, q1, q2, q3, w)
                # (the latest raw values a, b, c, e are not needed: past the start-up every
                # block of m = 1 comes here and reads its points from x)
                i += nloc
                t += nloc
                nloc = 0
            i0 = i
            i += nloc * m
            t += nloc
            if dmax == 2:
                for j in range(nloc):
                    v = x[i0 - off + j * m]
                    bv = v - a
                    cv = bv - b
                    ev = cv - c
                    z0 = v - f0
                    z1 = bv - f1
                    z2 = cv - f2
                    u0 += z0
                    u1 += z1
                    u2 += z2
                    q0 += z0 * z0
                    q1 += z1 * z1
                    q2 += z2 * z2
                    w += ev * ev
                    a = v
                    b = bv
                    c = cv
            else:
                for j in range(nloc):
                    v = x[i0 - off + j * m]
                    bv = v - a
                    cv = bv - b
                    ev = cv - c
                    gv = ev - e
                    z0 = v - f0
                    z1 = bv - f1
                    z2 = cv - f2
                    z3 = ev - f3
                    u0 += z0
                    u1 += z1
                    u2 += z2
                    u3 += z3
                    q0 += z0 * z0
                    q1 += z1 * z1
                    q2 += z2 * z2
                    q3 += z3 * z3
                    w += gv * gv
                    a = v
                    b = bv
                    c = cv
                    e = ev
            s[0], s[1], s[2], s[3] = f0, f1, f2, f3
            s[4], s[5], s[6], s[7] = u0, u1, u2, u3
            s[8], s[9], s[10], s[11] = q0, q1, q2, q3
            s[12] = w
            s[13], s[14], s[15], s[16] = a, b, c, e
            nxt[k] = i
            cnt[k] = t
    return 0


@njit(cache=True, nogil=True, aot=("int64[::1], int64, float64[:, ::1], int64[::1], float64[:, ::1]",))
def lag1_finish(ms, dmax, st, cnt, tails):
    """The lag-1 autocorrelations from the sweep's state; ``tails[k, j]`` is the decimated point
    ``(n0 - nl + j) ms[k]`` of the phase, for the last nl = min(n0, dmax + 2) of its n0 = cnt[k]."""
    T = ms.shape[0]
    out = np.full((T, dmax + 1), np.nan)
    last = np.zeros(5)
    for k in range(T):
        n0 = cnt[k]
        s = st[k]
        # the last raw value of every order, from the last dmax + 2 points
        nl = min(n0, dmax + 2)
        for j in range(nl):
            last[j] = tails[k, j]
        for d in range(dmax + 1):
            nd = n0 - d
            if nd < 3:
                break
            # order-d values of the tail: difference the tail d times
            tail = last[: nl - d]
            ld = tail[nl - d - 1] - s[d]  # last shifted value of order d
            for j in range(nl - d - 1):
                last[j] = last[j + 1] - last[j]
            u = s[4 + d]
            q = s[8 + d]
            if d < dmax:  # raw squares of order d + 1 from its shifted sums
                fn = s[d + 1]
                wn = s[8 + d + 1] + 2.0 * fn * s[4 + d + 1] + (nd - 1) * fn * fn
            else:
                wn = s[12]
            lag = 0.5 * (2.0 * q - ld * ld - wn)  # sum of shifted z_i z_{i+1}; first value 0
            mu = u / nd
            den = q - nd * mu * mu
            num = lag - mu * (2.0 * u - ld) + (nd - 1) * mu * mu
            if den > 0.0:
                out[k, d] = num / den
    return out




def lag1_tail_index(ms: np.ndarray, cnt: np.ndarray, dmax: int) -> np.ndarray:
    """Phase indices (T, dmax + 2) of the points :func:`lag1_finish` reads (-1: none)."""
    out = np.full((ms.shape[0], dmax + 2), -1, dtype=np.int64)
    for k in range(ms.shape[0]):
        n0 = int(cnt[k])
        nl = min(n0, dmax + 2)
        for j in range(nl):
            out[k, j] = (n0 - nl + j) * int(ms[k])
    return out


def lag1_state(ms: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The zero state (st, nxt, cnt) of a sweep over the factors ``ms``."""
    T = ms.shape[0]
    return np.zeros((T, 17)), np.zeros(T, dtype=np.int64), np.zeros(T, dtype=np.int64)


def lag1_acf_many(x, ms, dmax):
    """Lag-1 autocorrelations of x[::m] differenced d = 0 .. dmax (2 or 3) times, for all m.

    One sequential sweep over x in cache-sized blocks; inside a block every factor m visits
    its decimated points (strided reads that now hit the cache), so the whole set of taus
    costs one read of the phase array plus sum(N/m) point updates. At each point the new
    sample extends the differences of every order backwards, and per order d the sum and
    the sum of squares of its values shifted by the order's first value are accumulated (the
    shift keeps these one-pass moments accurate: shifted values are of the size of their
    spread, not of an offset). The lag-1 products follow from the next order's squares,
    sum z_i z_{i+1} = (sum_{i<n-1} z_i^2 + sum_{i>0} z_i^2 - sum (z_{i+1} - z_i)^2) / 2,
    which keeps few values live per point.

    Returns an array (len(ms), dmax + 1); nan where fewer than 3 differenced points exist or
    the differenced series is constant.
    """
    ms = np.ascontiguousarray(ms, dtype=np.int64)
    st, nxt, cnt = lag1_state(ms)
    lag1_sweep(x, 0, 0, x.shape[0], ms, int(dmax), st, nxt, cnt)
    idx = lag1_tail_index(ms, cnt, int(dmax))
    tails = np.zeros((ms.shape[0], 5))
    ok = idx >= 0
    tails[:, : idx.shape[1]][ok] = x[idx[ok]]
    return lag1_finish(ms, int(dmax), st, cnt, tails)


def lag1_acf(x: np.ndarray, m: int, dmax: int) -> np.ndarray:
    """Lag-1 autocorrelations r1 of x[::m] differenced d = 0 .. dmax (2 or 3) times."""
    return lag1_acf_many(x, np.array([int(m)], dtype=np.int64), max(2, int(dmax)))[0, : int(dmax) + 1]


@njit(cache=True, nogil=True, aot=("float64[::1], int64, boolean",))
def b1_ratio(x, m, first_difference):
    """B1 = s^2 / AVAR of the n = (N-1)//m non-overlapped m-averages of the frequency.

    With ``first_difference`` the frequency series y_j = x[j+1] - x[j] is treated as the
    phase (the Hadamard refinement). tau0 cancels in the ratio. Returns nan if n < 2 or
    AVAR = 0.
    """
    N = x.shape[0] - (1 if first_difference else 0)
    n = (N - 1) // m
    if n < 2:
        return np.nan
    # averages y_i = (p[(i+1) m] - p[i m]) / m of the (possibly differenced) phase p
    s = 0.0
    for i in range(n):
        s += _avg(x, i, m, first_difference)
    mean = s / n
    ss = 0.0
    sd = 0.0
    prev = _avg(x, 0, m, first_difference)
    ss += (prev - mean) ** 2
    for i in range(1, n):
        cur = _avg(x, i, m, first_difference)
        ss += (cur - mean) ** 2
        sd += (cur - prev) ** 2
        prev = cur
    svar = ss / (n - 1)
    avar = 0.5 * sd / (n - 1)
    if avar <= 0.0:
        return np.nan
    return svar / avar


@njit(cache=True, nogil=True)
def _avg(x, i, m, first_difference):
    a = i * m
    b = a + m
    if first_difference:
        return ((x[b + 1] - x[b]) - (x[a + 1] - x[a])) / m
    return (x[b] - x[a]) / m


@njit(cache=True, nogil=True)
def avar_mvar_overlapping(x, m):
    """Overlapping AVAR and MVAR at factor m in units of tau0 = 1 (SP 1065 eq. 11, 14).

    Needed only by R(n). The modified variance uses the running sum of the second differences
    over m starting points, recomputed exactly now and then to stop rounding drift.
    """
    N = x.shape[0]
    na = N - 2 * m
    sa = 0.0
    for i in range(na):
        d = x[i + 2 * m] - 2.0 * x[i + m] + x[i]
        sa += d * d
    avar = sa / (2.0 * na * m * m) if na > 0 else np.nan
    nm = N - 3 * m + 1
    if nm <= 0:
        return avar, np.nan
    sm = 0.0
    run = 0.0
    resync = max(4096, 16 * m)  # exact restart costs m; amortised to 1/16 per step
    for j in range(nm):
        if j % resync == 0:
            run = 0.0
            for i in range(j, j + m):
                run += x[i + 2 * m] - 2.0 * x[i + m] + x[i]
        else:
            i_out = j - 1
            i_in = j + m - 1
            run += (x[i_in + 2 * m] - 2.0 * x[i_in + m] + x[i_in]) - (
                x[i_out + 2 * m] - 2.0 * x[i_out + m] + x[i_out]
            )
        sm += run * run
    mvar = sm / (2.0 * float(m) ** 4 * nm)  # m**4 overflows int64 for m >= 2**16
    return avar, mvar


@njit(cache=True, nogil=True, aot=("float64[::1], float64[:, ::1], int64, int64, int64",))
def rn_mvar_sum(P, R, N, m, b):
    """``(sum, count)`` of the modified variance's squared terms at factor m, starting every b
    samples, from the block prefix sums ``P`` and the partial block sums ``R`` at the three offsets
    (:func:`rn_ratio`; the chunked engine's ``stream._rn`` fills them from a spool)."""
    r = m % b
    mb = m // b
    nb = P.shape[0] - 1
    k1 = mb
    k2 = 2 * mb + (2 * r) // b
    k3 = 3 * mb + (3 * r) // b
    sm = 0.0
    nm = 0
    q = 0
    while q * b + 3 * m <= N and q + k3 < nb + 1:
        p0 = P[q]
        p1 = P[q + k1] + R[0, q + k1]
        p2 = P[q + k2] + R[1, q + k2]
        p3 = P[q + k3] + R[2, q + k3]
        d = (p3 - 3.0 * p2 + 3.0 * p1 - p0) / m
        sm += d * d
        nm += 1
        q += 1
    return sm, nm


@njit(cache=True, nogil=True, aot=("float64[::1], int64",))
def rn_ratio(x, m):
    """R(n) = MVAR/AVAR at factor m (overlapping estimators, tau0 = 1), for noise ID.

    For m >= 128 the terms start every b = m // 64 samples instead of every sample (64
    starts per tau, against ~1 for a non-overlapped estimate; the expected R(n) of the two PM
    noises differ by orders of magnitude, so this is plenty). The window sums of the modified
    variance come from prefix sums at block boundaries plus partial block sums at the three
    offsets m, 2m, 3m (mod b) need: one pass over x, arrays of about 64 N/m values. For
    m < 128 the exact all-starts kernel is used (the B1 regime then implies N < 3840).
    """
    N = x.shape[0]
    if N < 3 * m + 1:
        return np.nan
    b = m // 64
    if b < 2:
        avar, mvar = avar_mvar_overlapping(x, m)
        return mvar / avar if avar > 0.0 else np.nan
    r = m % b
    nb = N // b
    offs = (r, (2 * r) % b, (3 * r) % b)
    x0 = x[0]
    P = np.zeros(nb + 1)  # P[k] = sum_{i < k b} (x_i - x0)
    R = np.zeros((3, nb + 1))  # R[o, k] = sum_{k b <= i < k b + offs[o]} (x_i - x0)
    for k in range(nb + 1):
        base = k * b
        for o in range(3):
            s = 0.0
            for i in range(base, min(N, base + offs[o])):
                s += x[i] - x0
            R[o, k] = s
        if k < nb:
            s = 0.0
            for i in range(base, base + b):
                s += x[i] - x0
            P[k + 1] = P[k] + s
    sm, nm = rn_mvar_sum(P, R, N, m, b)
    sa = 0.0
    na = 0
    j = 0
    while j + 2 * m < N:
        d = x[j + 2 * m] - 2.0 * x[j + m] + x[j]
        sa += d * d
        na += 1
        j += b
    if nm == 0 or na == 0 or sa <= 0.0:
        return np.nan
    return (sm / nm) / (sa / na)


def b1_expected(N: int, mu: int) -> float:
    """Expected B1 for N frequency averages and AVAR tau exponent mu (Howe et al. 2000, table 3)."""
    N = float(N)
    if mu == -1:
        return 1.0
    if mu == 0:
        return N * math.log(N) / (2.0 * (N - 1.0) * math.log(2.0))
    return N * (1.0 - N**mu) / (2.0 * (N - 1.0) * (1.0 - 2.0**mu))


def b1_mu(b1: float, N: int, mus=(1, 0, -1, -2)) -> int:
    """The mu (tested from the largest down) whose B1 region contains the measured ratio."""
    for hi, lo in zip(mus[:-1], mus[1:]):
        if b1 > math.sqrt(b1_expected(N, hi) * b1_expected(N, lo)):
            return hi
    return mus[-1]


def rn_boundary(m: int) -> float:
    """R(n) boundary between white PM (1/m) and flicker PM (3.37/(1.04 + 3 ln(pi m)))."""
    r_wpm = 1.0 / m
    r_fpm = 3.37 / (1.04 + 3.0 * math.log(math.pi * m))
    return math.sqrt(r_wpm * r_fpm)


def _acf_decision(r1: np.ndarray, dmax: int) -> tuple[float, int]:
    """Riley-Greenhall stopping rule on r1 of orders 0..dmax: (fractional alpha, d)."""
    for d in range(dmax + 1):
        r = r1[d]
        if not np.isfinite(r):
            return float("nan"), d
        delta = r / (1.0 + r)
        if delta < 0.25 or d == dmax:
            return -2.0 * (delta + d) + 2.0, d
    raise AssertionError("unreachable")


def acf_alpha(x: np.ndarray, m: int, dmax: int) -> tuple[float, int]:
    """Riley-Greenhall lag-1 ACF estimate at factor m: (fractional alpha, differences taken)."""
    return _acf_decision(lag1_acf(x, m, dmax), dmax)


def _lowest(kind: str) -> int:
    return -4 if kind in ("hdev", "ohdev") else -2


def _from_acf(kind: str, r1: np.ndarray) -> int:
    a, _ = _acf_decision(r1, 3 if kind in ("hdev", "ohdev") else 2)
    if not np.isfinite(a):
        return 0
    return int(min(2, max(_lowest(kind), round(a))))


def _from_b1(kind: str, x: np.ndarray, m: int, n: int) -> int:
    N = x.shape[0]
    b1 = b1_ratio(x, m, False)
    # N of the expected B1: the number of averages for the non-overlapped estimators, the
    # number of terms ("#") for the overlapped ones (this is what reproduces Stable32).
    nb = (N - 1) // m if kind in ("adev", "hdev") else int(n)
    if not np.isfinite(b1) or nb < 2:
        return 0  # one frequency average or a constant series: nothing to identify, white FM
    mu = b1_mu(b1, nb)
    if mu == 1 and kind in ("hdev", "ohdev"):
        b1y = b1_ratio(x, m, True)
        if np.isfinite(b1y):
            mu = max(1, b1_mu(b1y, nb, (1, 0, -1)) + 2)
    if mu == -2:
        rn = rn_ratio(x, m)
        if np.isfinite(rn):
            return 2 if rn < rn_boundary(m) else 1
        return 2
    return _MU_TO_ALPHA[mu]


def identify(kind: str, x: np.ndarray, m: int, n: int) -> int:
    """Identified alpha at factor m for the estimator ``kind`` with ``n`` terms (its "#")."""
    m = int(m)
    if (x.shape[0] - 1) // m >= ACF_MIN_AVERAGES:
        return _from_acf(kind, lag1_acf(x, m, 3 if kind in ("hdev", "ohdev") else 2))
    return _from_b1(kind, x, m, n)


def identify_many(kind: str, x: np.ndarray, ms: np.ndarray, ns: np.ndarray) -> np.ndarray:
    """The alpha Stable32 prints at each factor ``ms`` (with ``ns`` the estimator's terms, its "#").

    Where at least ``ID_MIN_AVERAGES[kind]`` non-overlapped averages remain, :func:`identify`
    (the lag-1 ACFs of all those taus come from one sweep). At a longer tau, the alpha of the
    longest factor of ``ms`` that has enough averages; if ``ms`` has none, that of the longest
    factor that does, (N - 1) // ID_MIN_AVERAGES[kind] (module docstring). White FM (0) when
    the series is too short for even that.
    """
    ms = np.asarray(ms, dtype=np.int64)
    ns = np.asarray(ns, dtype=np.int64)
    out = np.zeros(ms.shape, dtype=np.int64)
    N = x.shape[0]
    averages = (N - 1) // np.maximum(ms, 1)
    own = averages >= ID_MIN_AVERAGES.get(kind, 1)
    acf = own & (averages >= ACF_MIN_AVERAGES)
    if acf.any():
        r1 = lag1_acf_many(x, np.ascontiguousarray(ms[acf]), 3 if kind in ("hdev", "ohdev") else 2)
        out[acf] = [_from_acf(kind, row) for row in r1]
    for i in np.flatnonzero(own & ~acf):
        out[i] = _from_b1(kind, x, int(ms[i]), int(ns[i]))
    if not own.all():
        if own.any():
            last = int(out[own][np.argmax(ms[own])])
        else:
            m_cut = (N - 1) // ID_MIN_AVERAGES.get(kind, 1)
            last = identify(kind, x, m_cut, _terms(kind, N, m_cut)) if m_cut >= 1 else 0
        out[~own] = last
    return out


def _terms(kind: str, N: int, m: int) -> int:
    """The estimator's number of terms at factor m for N phase points (Stable32's "#"; only
    its B1 uses it)."""
    if kind == "adev":
        return (N - 1) // m - 1
    if kind == "hdev":
        return (N - 1) // m - 2
    if kind in ("oadev",):
        return N - 2 * m
    if kind in ("mdev", "tdev"):
        return N - 3 * m + 1
    if kind == "ohdev":
        return N - 3 * m
    return N - 2  # totdev
