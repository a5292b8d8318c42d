"""Data checks before a noise fit, and the clean stretch the fit is run on.

An Allan-variance fit assumes uniformly sampled, finite, unclipped samples of a sensor at rest
whose statistics do not change. Each assumption is checked; every finding is a :class:`Check`
(``code``, ``severity`` info/warning/error, ``message``) that the report shows:

- timestamps: monotonic, the rate estimated from them (median interval) and the jitter;
  duplicated rows dropped, backward steps and gaps (an interval over 1.5 median intervals)
  split the recording;
- samples: NaN/infinite values and saturated samples (a pile-up at a channel's extreme, or
  outside a given full scale) split the recording too; the longest clean stretch is analysed,
  or the analysis is refused with the reason when nothing usable is left;
- warm-up: a transient at the start (the first twentieth of the record moves far more than any
  later one), its length from an exponential settling fit; trimmed on request;
- not static: bursts of motion or vibration (one-second windows whose spread is five times the
  typical one) and a change of the gravity direction (tilt) over the recording;
- quantization: samples on a lattice (the ADIS16405 gyro reports steps of 0.05 deg/s), with the
  white noise the rounding adds, ``step / sqrt(12 rate)``;
- periodic disturbances: narrow spectral lines standing far above the local Welch PSD, with
  frequency and amplitude (the fit then carries them as extra terms so they do not bias B);
- temperature (when recorded): its range, since bias follows it;
- accelerometer units: at rest the three axes read gravity; a magnitude of 1 or 1000 means
  samples in g or mg taken as m/s^2;
- what the reader inferred (a generic CSV's column map and units), so a guess is never silent.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from imunoise.analysis.errors import ImunoiseError
from imunoise.analysis.noise import _kernels, units
from imunoise.analysis.si import G_UNITS, PLAUSIBLE_RATE_HZ, TIME_UNITS, guess_time_unit
from imunoise.analysis.types import Recording, sensor_of

MIN_SAMPLES = 256  # fewer clean samples than this: refuse (no tau range to fit)
GAP_FACTOR = 1.5  # an interval longer than this many median intervals is a gap
# Short gaps (a dropped or corrupt frame on a serial link) are filled instead of cutting the
# recording there: at 1-2 % frame loss an overnight run split at every gap leaves seconds to
# analyse. A gap of up to FILL_MAX missing samples whose length is a whole number of sample
# intervals is filled by linear interpolation between its neighbours, while all filled samples
# stay under FILL_FRACTION of the recording. An interpolated sample halves the white-noise
# variance of its own difference but adds 1.5 sigma^2 to a window sum holding it and its
# neighbours: with a fraction f filled, the white part of the ADEV reads about 0.75 f low at tau0
# and 0.75 f high at long taus (-1.5 % / +1.5 % at f = 2 %, measured; N from the fit +0.1-0.4 %).
FILL_MAX = 10
FILL_FRACTION = 0.03


@dataclass
class Check:
    """One finding of the data checks."""

    code: str
    severity: str  # "info" | "warning" | "error"
    message: str
    channel: str | None = None
    data: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = asdict(self)
        if d["channel"] is None:
            del d["channel"]
        return d


@dataclass
class Prepared:
    """The clean stretch to analyse and what the checks found."""

    recording: Recording  # the stretch (a view where possible)
    rate_hz: float
    checks: list  # recording-level Checks
    channel_checks: dict  # channel -> list of Checks
    lines: dict  # channel -> list of spectral lines {"f_hz", "amplitude", ...}
    quant_step: dict  # channel -> step (SI) or None
    stretch: tuple  # (first, last + 1) sample indices in the input
    warmup_s: dict  # channel -> detected warm-up length (s) or None
    interpolated: int = 0  # samples of the stretch filled into short gaps (checks.FILL_MAX)


def _fmt_t(x: float) -> str:
    return f"{x:.6g} s"


# --------------------------------------------------------------------------- timestamps


#: a tilt turns the mean specific force without changing its length; a drift of the three
#: accelerometer biases changes its length about as much as its direction. Below this ratio of
#: the length's spread to the direction's (per transverse axis), the movement is read as a tilt
TILT_RADIAL_RATIO = 0.15  # bias drift of the adis16448 preset: 0.22-1.7 over 72 seeds; a 2-deg tilt: 0.06


def _tilt_or_drift(bm: np.ndarray, u: np.ndarray, tilt: float) -> Check:
    """The check for a mean specific force whose direction moves by ``tilt`` deg over the blocks
    (``bm`` (k, 3) block means, ``u`` their directions): a warning that the
    IMU was not static when the length stays put, else an info line that the accelerometer biases
    drift (bias instability and random walk, which the fit measures; the simulator's adis16448
    preset, K = 3e-3 m/s^3/sqrt(Hz), moves the direction by ~3 deg in 2 h)."""
    u0 = u.mean(axis=0)
    u0 /= np.linalg.norm(u0)
    radial = float(np.std(bm @ u0))
    across = bm - np.outer(bm @ u0, u0)
    transverse = float(np.sqrt(np.sum(np.var(across, axis=0)) / 2.0))  # per transverse axis
    ratio = radial / transverse if transverse > 0 else 0.0
    data = {"tilt_deg": tilt, "radial_sd": radial, "transverse_sd": transverse}
    if ratio < TILT_RADIAL_RATIO:
        return Check("not_static", "warning",
                     f"not static: the gravity direction moves by up to {tilt:.3g} deg during the recording while "
                     f"its magnitude stays within {radial:.2g} m/s^2 (sd): a tilt, or a drift of the horizontal "
                     "accelerometers' biases alone", data=data)
    return Check("accel_drift", "info",
                 f"the mean specific force turns by up to {tilt:.3g} deg and its magnitude changes with it (sd "
                 f"{radial:.2g} m/s^2 along gravity, {transverse:.2g} across; a tilt would leave the magnitude "
                 "still): accelerometer bias drift, which the fit measures as B and K, not a tilt", data=data)


def _time_unit_suspect(rate: float, med: float) -> Check:
    """The warning for a sample rate no IMU has: read in seconds, timestamps in ms, us or ns make
    every tau 1e3-1e9 times too long, so N comes out sqrt(f) times and K 1/sqrt(f) times its true
    value (ADEV is unchanged, tau is scaled by f; IEEE Std 952 slopes)."""
    lo, hi = PLAUSIBLE_RATE_HZ
    if rate < lo:
        unit = guess_time_unit(med)  # the unit that makes the rate an IMU's (1000 is us at 1 kHz)
        unit = unit if unit != "s" else "ms"
        f = 1.0 / TIME_UNITS[unit]
        true_rate = rate * f
        msg = (f"sample rate {rate:.3g} Hz, below any IMU's ({lo:g} Hz): the timestamps step by {med:.6g} "
               f"(median), which looks like {unit}, not seconds ({true_rate:.6g} Hz); read as seconds, every "
               f"tau is {f:g} times too long, N comes out {f ** 0.5:.3g}x and K {f ** -0.5:.3g}x its true value "
               f"(give the reader the time unit, -O time_unit={unit}: the imunoise CSV, generic CSV, npy, npz "
               "and Parquet readers take it)")
        return Check("time_units", "warning", msg, data={"rate_hz": rate, "looks_like": unit, "rate_if_hz": true_rate})
    msg = (f"sample rate {rate:.3g} Hz, above any IMU's ({hi:g} Hz): the timestamps are probably not in seconds "
           f"(median step {med:.3g}); every tau and so every noise term would be wrong")
    return Check("time_units", "warning", msg, data={"rate_hz": rate, "looks_like": None})


def _timestamps(t: np.ndarray, data: np.ndarray, checks: list):
    """Rate, break points and duplicate rows from the timestamps."""
    n = len(t)
    if n < 2:
        raise ImunoiseError(f"only {n} sample(s): nothing to analyse")
    if not np.isfinite(np.sum(t)) and not np.all(np.isfinite(t)):  # the sum: one pass, no temporary
        bad = int(np.count_nonzero(~np.isfinite(t)))
        raise ImunoiseError(f"{bad} timestamp(s) are NaN or infinite")
    t = np.ascontiguousarray(t)
    pos = _kernels.positive_intervals(t, min(n, HEAD_INTERVALS + 1))  # of the first million intervals
    if pos.size == 0:
        pos = _kernels.positive_intervals(t, n)
    rate, med = _rate_checks(n, pos, checks)
    odd = _kernels.odd_intervals(t, GAP_FACTOR * med)
    dto = t[odd + 1] - t[odd]
    back = odd[dto < 0]
    dup = odd[dto == 0]
    gaps = odd[dto > GAP_FACTOR * med]
    same = (np.all(data[dup] == data[dup + 1], axis=1) | np.all(np.isnan(data[dup]) & np.isnan(data[dup + 1]), axis=1)
            if dup.size else np.zeros(0, dtype=bool))
    breaks, drop = _odd_checks(checks, med, back, t[back], t[back + 1], dup[same] + 1, dup[~same], t[dup[~same]],
                               gaps, t[gaps + 1] - t[gaps], t[gaps])
    return rate, breaks, drop


#: the rate and jitter are read off the first million intervals (a 1 kHz run's first 17 min)
HEAD_INTERVALS = 1_000_000


def _rate_checks(n: int, pos: np.ndarray, checks: list) -> tuple[float, float]:
    """``(rate, median interval)`` from the positive intervals ``pos`` of the first
    ``HEAD_INTERVALS`` (all of them where those hold none) of ``n`` timestamps, and the rate,
    time-unit and jitter checks."""
    if pos.size == 0:
        raise ImunoiseError("all timestamps are equal: no sample rate")
    med = float(np.median(pos))
    rate = 1.0 / med
    # jitter on regular intervals only (from the first million). numpy's pairwise sums: the
    # intervals of float timestamps differ only in their last bits, and a plain running sum of a
    # million of them would move that rounding-level jitter in its second digit.
    reg = pos[(pos > 0.5 * med) & (pos < GAP_FACTOR * med)]
    jitter = float(np.std(reg) / med) if reg.size > 1 else 0.0
    msg = f"sample rate {rate:.6g} Hz from {n} timestamps (median interval {med * 1e3:.6g} ms, jitter {100 * jitter:.2g} %)"
    checks.append(Check("rate", "info", msg, data={"rate_hz": rate, "jitter": jitter}))
    # outside the rates any IMU has, the timestamps are almost surely not in seconds (ms, us, ns)
    if not (PLAUSIBLE_RATE_HZ[0] <= rate <= PLAUSIBLE_RATE_HZ[1]):
        checks.append(_time_unit_suspect(rate, med))
    if jitter > 0.05:
        checks.append(Check("jitter", "warning",
                            f"sample intervals vary by {100 * jitter:.2g} % (rms): the Allan deviation assumes uniform sampling",
                            data={"jitter": jitter}))
    return rate, med


def _odd_checks(checks: list, med: float, back, t_back, t_back_next, drop, conflict, t_conflict,
                gaps, lengths, t_gaps) -> tuple[np.ndarray, np.ndarray]:
    """The checks of the odd intervals (index arrays, in order): ``back`` (the time goes backwards
    after them), ``drop`` (rows repeating the time and values of the row before, dropped),
    ``conflict`` (rows whose next row repeats the time with other values), ``gaps`` (intervals
    over GAP_FACTOR median intervals, of ``lengths`` s), with the times the messages quote.
    Returns ``(breaks, drop)``: the rows the recording is split before, the rows dropped."""
    breaks = set((np.asarray(back) + 1).tolist()) | set((np.asarray(gaps) + 1).tolist())
    drop = np.asarray(drop, dtype=np.int64)
    if len(back):
        i = int(back[0])
        checks.append(Check("non_monotonic", "warning",
                            f"timestamps go backwards at {len(back)} place(s), first after sample {i} "
                            f"(t = {_fmt_t(t_back[0])} then {_fmt_t(t_back_next[0])}); the recording is split there",
                            data={"count": int(len(back)), "first_index": i}))
    if drop.size:
        checks.append(Check("duplicates", "warning",
                            f"{drop.size} duplicated sample(s) (same time, same values) dropped",
                            data={"count": int(drop.size)}))
    if len(conflict):
        checks.append(Check("duplicate_times", "warning",
                            f"{len(conflict)} timestamp(s) repeat with different values, first at t = {_fmt_t(t_conflict[0])}; "
                            "the recording is split there",
                            data={"count": int(len(conflict))}))
        breaks |= set((np.asarray(conflict) + 1).tolist())
    if len(gaps):
        lengths = np.asarray(lengths)
        k = int(np.argmax(lengths))
        missing = float(lengths.sum() / med - len(gaps))  # a gap of j intervals lacks j - 1 samples
        checks.append(Check("gaps", "warning",
                            f"{len(gaps)} gap(s) in the timestamps, longest {lengths[k]:.6g} s at t = {_fmt_t(t_gaps[k])} "
                            f"({missing:.0f} samples missing in all); the recording is split at gaps",
                            data={"count": int(len(gaps)), "longest_s": float(lengths[k]),
                                  "missing_samples": missing}))
    return np.array(sorted(breaks), dtype=np.int64), drop


# --------------------------------------------------------------------------- samples


def _saturation(data: np.ndarray, names, full_scale, lv):
    """channel index -> (mask of saturated samples, how they were recognised).

    Without a full scale, a saturated channel is one with a pile-up at its extreme value: at least
    3 samples equal to the maximum (or minimum), more than twice as many as at the next level
    inside, and either 3 of them in a row or 20 in all. A (quantised) noise distribution thins
    out towards its extremes instead, and a few stray spikes are not a rail.
    """
    hi, c_hi, _hi2, c_hi2, lo, c_lo, _lo2, c_lo2, _bad = lv
    out = {}
    fs_idx = [j for j, c in enumerate(names) if full_scale and full_scale.get(c) is not None]
    for j in fs_idx:
        fs = float(full_scale[names[j]])
        if max(abs(lo[j]), abs(hi[j])) >= fs:
            x = data[:, j]
            m = np.isfinite(x) & (np.abs(x) >= fs)
            out[j] = (m, f"{int(m.sum())} samples at or beyond the full scale {fs:g}")
    rest = [j for j in range(data.shape[1]) if j not in fs_idx and np.isfinite(lo[j]) and lo[j] < hi[j]]
    for j in rest:
        how, mask = [], None
        for cnt, cnt2, ext, name in ((c_hi[j], c_hi2[j], hi[j], "maximum"), (c_lo[j], c_lo2[j], lo[j], "minimum")):
            if cnt >= 3 and cnt > 2 * cnt2:
                at = data[:, j] == ext
                h = _stuck(cnt, ext, name, np.flatnonzero(at))
                if h is None:
                    continue
                mask = at if mask is None else (mask | at)
                how.append(h)
        if mask is not None:
            out[j] = (mask, "; ".join(how))
    return out


def _stuck(cnt: int, ext: float, name: str, idx: np.ndarray) -> str | None:
    """The finding for ``cnt`` samples at a channel's ``name`` ("maximum"/"minimum") ``ext``, at
    rows ``idx``, or None where they are a few stray spikes, not a rail."""
    # stuck: consecutive samples at the rail (or many of them), not a few stray spikes
    run = int(np.max(np.diff(np.concatenate(([-1], np.flatnonzero(np.diff(idx) != 1), [len(idx) - 1])))))
    if run < 3 and cnt < 20:
        return None
    return f"{int(cnt)} samples stuck at the {name} {ext:.6g} (up to {run} in a row)"


# --------------------------------------------------------------------------- segments


def _gaps_to_fill(odd: np.ndarray, dt: np.ndarray, med: float):
    """The short gaps to fill among the odd intervals ``odd`` (of lengths ``dt``): ``(i, k)``, each
    gap's left row and the samples it lacks (FILL_MAX, a whole number of intervals ``med``)."""
    k = np.rint(dt / med).astype(np.int64) - 1  # samples missing
    ok = (k >= 1) & (k <= FILL_MAX) & (np.abs(dt - (k + 1) * med) <= 0.25 * med)
    return odd[ok], k[ok]


def _fill_short_gaps(t: np.ndarray, data: np.ndarray, temp, med: float):
    """``(t, data, temp, filled, gaps, pos)`` with the short gaps filled (see FILL_MAX; ``pos``: the
    row each filled sample was inserted before, as ``np.insert`` takes it); None when there are
    none to fill; the number of samples they lack when that is more than FILL_FRACTION of the
    recording (nothing filled)."""
    odd = _kernels.odd_intervals(np.ascontiguousarray(t), GAP_FACTOR * med)
    if odd.size == 0:
        return None
    i, k = _gaps_to_fill(odd, t[odd + 1] - t[odd], med)
    total = int(k.sum())
    if total == 0:
        return None
    if total > FILL_FRACTION * len(t):
        return total  # too many to fill: the caller says so
    pos = np.repeat(i + 1, k)  # insert before sample i + 1
    c = np.cumsum(k)
    q = (np.arange(total) - np.repeat(c - k, k) + 1) / np.repeat(k + 1, k)  # fraction across the gap
    left = np.repeat(i, k)
    t2 = np.insert(t, pos, t[left] + (t[left + 1] - t[left]) * q)
    vals = data[left] + (data[left + 1] - data[left]) * q[:, None]
    data2 = np.asfortranarray(np.insert(data, pos, vals, axis=0))
    temp2 = None if temp is None else np.insert(temp, pos, temp[left] + (temp[left + 1] - temp[left]) * q)
    return t2, data2, temp2, total, int(i.size), pos


def _input_rows(src, a: int, b: int) -> tuple:
    """Rows ``a:b`` of the rows analysed as ``(first, stop)`` in the input's sample numbers
    (``src``: input row of each analysed row, -1 for an interpolated one; None: the same)."""
    if src is None or b <= a:
        return int(a), int(b)
    real = src[a:b][src[a:b] >= 0]
    return (int(real[0]), int(real[-1]) + 1) if real.size else (int(a), int(a))


def _longest(n: int, breaks: np.ndarray, bad: np.ndarray | None):
    """Longest run of rows with no bad row and no break point inside: (start, stop)."""
    cuts = np.zeros(n + 1, dtype=bool)
    cuts[0] = cuts[n] = True
    if breaks.size:
        cuts[breaks] = True
    if bad is not None:
        # a bad row ends the run before it and starts one after it
        idx = np.flatnonzero(bad)
        cuts[idx] = True
        cuts[idx + 1] = True
    edges = np.flatnonzero(cuts)
    starts, stops = edges[:-1], edges[1:]
    if bad is not None:
        good = ~bad[np.minimum(starts, n - 1)]
        starts, stops = starts[good], stops[good]
    if starts.size == 0:
        return 0, 0
    k = int(np.argmax(stops - starts))
    return int(starts[k]), int(stops[k])


# --------------------------------------------------------------------------- per-channel checks


def block_means(x: np.ndarray, nblocks: int) -> tuple[np.ndarray, int]:
    """Means of ``nblocks`` equal consecutive blocks (the tail that does not fill one is dropped)."""
    L = len(x) // nblocks
    return x[: L * nblocks].reshape(nblocks, L).mean(axis=1), L


def warmup(x: np.ndarray, rate: float) -> float | None:
    """Length (s) of a warm-up transient at the start of ``x``, or None (see :func:`warmup_blocks`)."""
    if len(x) < 2000:
        return None
    b, L = block_means(x, 200)
    return warmup_blocks(b, L / rate, len(x) / rate)


def warmup_blocks(b: np.ndarray, dt_block: float, duration: float) -> float | None:
    """Warm-up length (s) from 200 consecutive block means ``b`` of ``dt_block`` seconds each.

    The record is cut in 20 windows of 10 blocks; the drift of a window is the difference of
    its last and first block means. For a stationary-increment process (white, flicker, random
    walk) every window's drift has the same distribution, so a first window drifting more than
    six times the median drift of the others, and beyond every one of them, is a transient.
    Its length is 5 time constants of the best exponential ``c + d t + A exp(-t/tau_w)`` fitted to
    the block means of the first half (the line takes up slow random-walk wander).
    """
    if len(b) != 200:
        return None
    w = b.reshape(20, 10)
    drift = np.abs(w[:, -1] - w[:, 0])
    # short-term noise of a block mean, from neighbouring-block differences
    noise = 1.4826 * np.median(np.abs(np.diff(b))) / np.sqrt(2.0)
    others = drift[1:]
    ref = np.median(others)
    if not (drift[0] > 6.0 * max(ref, 1e-300) and drift[0] > 1.5 * others.max() and drift[0] > 8.0 * noise):
        return None
    tb = (np.arange(100) + 0.5) * dt_block
    yb = b[:100]
    best = None
    for tw in np.geomspace(dt_block, 0.5 * duration, 40):
        e = np.exp(-tb / tw)
        A = np.column_stack([np.ones_like(e), tb, e])  # the line absorbs slow wander (random walk)
        coef, *_ = np.linalg.lstsq(A, yb, rcond=None)
        r = float(np.sum((A @ coef - yb) ** 2))
        if best is None or r < best[0]:
            best = (r, tw)
    return float(min(5.0 * best[1], 0.5 * duration))


def motion_bursts(x: np.ndarray, rate: float):
    """Windows (about 1 s) whose standard deviation is over 5 times the median: (count, first t, ratio)."""
    L = max(16, int(round(rate)))
    s, q, _ = _kernels.window_sums(np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 1), L)
    return _bursts(s[:, 0], q[:, 0], L, rate)


def _bursts(s, q, L, rate):
    if len(s) < 8:
        return 0, None, 1.0
    sd = np.sqrt(np.maximum(q / L - (s / L) ** 2, 0.0))
    med = float(np.median(sd))
    if med <= 0:
        return 0, None, 1.0
    hot = np.flatnonzero(sd > 5.0 * med)
    if hot.size == 0:
        return 0, None, float(sd.max() / med)
    return int(hot.size), float(hot[0] * L / rate), float(sd.max() / med)


def _blocks_from_windows(s, ref, L, nblocks):
    """Block means of ``nblocks`` blocks made of whole windows (sums ``s`` of L rows about ``ref``)."""
    W = s.shape[0]
    k = W // nblocks
    if k < 1:
        return None, None
    b = s[: k * nblocks].reshape(nblocks, k, -1).sum(axis=1) / (k * L) + ref
    return b, k * L


def quantization_step(x: np.ndarray, max_samples: int = 200_000) -> float | None:
    """The lattice step of the samples, if they sit on one (few distinct values); else None."""
    sub = x[:max_samples]
    sub = sub[np.isfinite(sub)]
    if sub.size < 100:
        return None
    u = np.unique(sub)
    if u.size < 2 or u.size > 0.25 * sub.size:
        return None
    d = np.diff(u)
    step = float(np.min(d))
    # every spacing an integer multiple of the step (to 2 %)
    q = d / step
    if np.mean(np.abs(q - np.round(q)) < 0.02) < 0.99:
        # the smallest spacing may be a rounding artefact: try the most common one
        vals, cnt = np.unique(np.round(d / np.median(d), 3), return_counts=True)
        step = float(np.median(d) * vals[np.argmax(cnt)])
        q = d / step
        if np.mean(np.abs(q - np.round(q)) < 0.02) < 0.99:
            return None
    return step


def _welch(y: np.ndarray, rate: float, nper: int):
    """One-sided Welch PSD (Hann window, 50 % overlap, mean removed) of each column of ``y``.

    Welch (1967); the same estimate as ``scipy.signal.welch(detrend="constant")`` without its
    per-segment Python overhead: one rFFT of all segments of a column at once (numpy's pocketfft:
    importing scipy.fft costs more than the transforms).
    """
    from imunoise.analysis.deviation import kernels as _dk

    step = nper // 2
    win = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nper) / nper)  # periodic Hann
    scale = 1.0 / (rate * np.sum(win**2))
    nf = nper // 2 + 1
    P = np.empty((nf, y.shape[1]))

    def column(j):
        col = np.ascontiguousarray(y[:, j])
        segs = np.lib.stride_tricks.sliding_window_view(col, nper)[::step]
        segs = segs - segs.mean(axis=1, keepdims=True)
        segs *= win
        F = np.fft.rfft(segs, axis=-1)
        p = np.einsum("ij,ij->j", F.real, F.real) + np.einsum("ij,ij->j", F.imag, F.imag)
        p *= scale / segs.shape[0]
        p[1:-1] *= 2.0  # one-sided
        P[:, j] = p

    # the channels on the kernels' threads: numpy's transforms release the GIL, and the other
    # core is idle here (the checks of the 12 h, 200 Hz bench file: 31 -> ~20 ms)
    _dk._run(column, [(j,) for j in range(y.shape[1])], _dk._nworkers(y.size, None))
    return np.arange(nf) * rate / nper, P


def spectral_lines(x: np.ndarray, rate: float, *, max_samples: int = 1 << 19, max_lines: int = 5):
    """Narrow lines standing at least 8 times (9 dB) above the local median of the Welch PSD.

    ``x`` is one channel (n,) or several (n, c): then a list per channel. Each line is
    ``{"f_hz", "amplitude", "rms", "snr", "resolution_hz"}`` (amplitude of the sinusoid in the
    channel's SI unit), strongest first. Frequencies below 20 resolution bins are not searched
    (the PSD of random walk and flicker is steep there). The first ``max_samples`` are used.
    """
    one = np.ndim(x) == 1
    y = np.asarray(x[:max_samples], dtype=np.float64)
    y = y[:, None] if one else y
    n = y.shape[0]
    if n < 4096:
        return [] if one else [[] for _ in range(y.shape[1])]
    nper = int(min(8192, 2 ** int(np.floor(np.log2(n / 16)))))
    f, P2 = _welch(y, rate, nper)
    df = f[1] - f[0]
    out = []
    for j in range(y.shape[1]):
        P = P2[:, j]
        bg = _kernels.running_median(P, 41)  # = scipy.ndimage.median_filter(P, 41, mode="nearest")
        with np.errstate(divide="ignore", invalid="ignore"):
            r = P / bg
        r[:20] = 0
        r[~np.isfinite(r)] = 0
        cand = np.flatnonzero((r > 8.0) & (r >= np.roll(r, 1)) & (r >= np.roll(r, -1)))
        lines = []
        for i in cand:
            lo, hi = max(i - 3, 0), min(i + 4, len(P))
            power = float(np.sum(np.maximum(P[lo:hi] - bg[lo:hi], 0.0)) * df)
            # parabolic interpolation of the peak in log power
            off = 0.0
            if 0 < i < len(P) - 1 and P[i - 1] > 0 and P[i + 1] > 0:
                a_, b_, c_ = np.log(P[i - 1]), np.log(P[i]), np.log(P[i + 1])
                den = a_ - 2 * b_ + c_
                off = 0.5 * (a_ - c_) / den if den != 0 else 0.0
            lines.append({"f_hz": float(f[i] + off * df), "rms": float(np.sqrt(power)),
                          "amplitude": float(np.sqrt(2.0 * power)), "snr": float(r[i]),
                          "resolution_hz": float(df)})
        lines.sort(key=lambda d: -d["rms"])
        out.append(lines[:max_lines])
    return out[0] if one else out


def line_avar(f_hz: float, rate: float, resolution_hz: float = 0.0):
    """Allan variance per unit amplitude^2 of a sampled sinusoid at ``f_hz``, as a function of tau.

    ``sigma^2(tau) = sin^2(pi f m tau0)^2 / (m sin(pi f tau0))^2 * A^2 / ... `` exactly:
    a sinusoid of amplitude A averaged over m samples has amplitude
    ``A sin(pi f m tau0) / (m sin(pi f tau0))``; consecutive averages differ by
    ``2 sin(pi f m tau0)`` times that, so ``sigma^2 = A^2 sin^4(pi f tau) / (m sin(pi f tau0))^2``.
    Averaged over the frequency uncertainty (one resolution bin) so the fast oscillation at long
    taus is not taken literally.
    """
    tau0 = 1.0 / rate
    fs = f_hz + resolution_hz * np.linspace(-0.5, 0.5, 9) if resolution_hz > 0 else np.array([f_hz])

    def fn(tau):
        tau = np.asarray(tau, dtype=float)
        m = np.round(tau / tau0)
        acc = np.zeros_like(tau)
        for fk in fs:
            acc += np.sin(np.pi * fk * tau) ** 4 / (m * np.sin(np.pi * fk * tau0)) ** 2
        return acc / len(fs)

    return fn


def _accel_unit_suspect(norm: float) -> str | None:
    """'g' or 'mg' when a static accelerometer's magnitude (taken as m/s^2) is gravity in those
    units (within 20 %, wider than any scale error a working sensor has), else None."""
    for unit in ("g", "mg"):
        g = 1.0 / G_UNITS[unit]  # gravity in that unit
        if 0.8 * g < norm < 1.25 * g:
            return unit
    return None


# A gyro recorded in deg/s and read as rad/s comes out 180/pi = 57.3 times too large in every term,
# and nothing in a file without units of its own says so. What a gyro at rest shows that a 57x
# scaling makes impossible (issue #22; the study behind the thresholds is in docs/noise-model.md,
# "Gyro units", made by bench/gyro_units.py over the presets and many seeds):
#: the coarsest output step of any gyro we know: 16-bit at +-4000 deg/s is 0.12 deg/s (2.1e-3
#: rad/s); 0.01 rad/s is 0.57 deg/s, which a deg/s gyro of 0.01 deg/s LSB or coarser shows read as rad/s
GYRO_QUANTUM_MAX = 0.01
#: the noisiest gyro at rest we know: ADEV(1 s) about N; rate grade MEMS are 0.005-0.05 deg/s/sqrt(Hz)
#: (1e-4 to 9e-4 rad/s/sqrt(Hz)); 5e-3 rad/s at 1 s is 1000 deg/h, 0.29 deg/s/sqrt(Hz). Read as
#: rad/s, a deg/s recording shows 57x: the consumer and industrial classes land at 0.006-0.04
GYRO_ADEV1_MAX = 5e-3
#: Earth's rotation rate, rad/s (WGS 84); a gyro whose bias is well below it reads its norm at rest
EARTH_RATE = 7.292115e-5
#: the mean's norm matches the Earth rate (or 57.3x it) within 3 standard errors plus a scale
#: error of EARTH_SCALE (a tactical gyro's is under 0.1 %), once resolved to EARTH_RESOLVED of it
EARTH_SCALE, EARTH_RESOLVED = 0.002, 0.05


def gyro_unit_evidence(means: np.ndarray, q: list, tau: float = 1.0) -> dict:
    """Signatures of a gyro in deg/s read as rad/s, from 1 s window means at rest.

    ``means``: (W, 3) gyro means of consecutive windows of ``tau`` seconds (as read, "rad/s"), W >= 16;
    ``q``: each axis's output step or None. ADEV(tau) is scaled to 1 s as white noise scales
    (sqrt(tau)), for windows longer than 1 s at low rates. Returns ``{"looks_like": "deg/s" | None, "signatures": [...],
    "confirmed_rad_s": bool, "quantum": q_max, "adev_1s": median over the axes, "mean_norm",
    "mean_norm_se", "undetectable": reason | None}``. The rules (thresholds above):

    - quantum: an output step >= GYRO_QUANTUM_MAX rad/s;
    - noise: the median over the axes of ADEV(1 s) >= GYRO_ADEV1_MAX rad/s;
    - earth_rate: the mean rate vector's norm resolved (its standard error, from 8 blocks, under
      EARTH_RESOLVED of it) and within 3 standard errors (plus EARTH_SCALE) of 57.3 x the Earth
      rate; the same match with the Earth rate itself confirms rad/s instead. Only a gyro whose bias is far below 15 deg/h
      shows either, and a MEMS bias of 0.24 deg/s could meet the first by chance: it is reported as
      a signature only beside a noise level that could be a tactical gyro's in deg/s.

    Where none fires and the noise read in deg/s would still be a plausible gyro's (a tactical
    gyro: 57x its N looks like a consumer MEMS's), no signature can exist; ``undetectable`` says so.
    """
    W = means.shape[0]
    d = np.diff(means, axis=0)
    adev1 = np.sqrt(0.5 * np.mean(d * d, axis=0) * tau)
    a1 = float(np.median(adev1))
    qs = [x for x in q if x is not None]
    qmax = max(qs) if qs else None
    m = means.mean(axis=0)
    norm = float(np.linalg.norm(m))
    k = W // 8
    blocks = means[: 8 * k].reshape(8, k, 3).mean(axis=1)
    se = float(np.std(np.linalg.norm(blocks, axis=1), ddof=1) / np.sqrt(8))
    sig = []
    if qmax is not None and qmax >= GYRO_QUANTUM_MAX:
        sig.append("quantum")
    if a1 >= GYRO_ADEV1_MAX:
        sig.append("noise")
    resolved = norm > 0 and se < EARTH_RESOLVED * norm

    def matches(ref: float) -> bool:
        return bool(resolved and abs(norm - ref) < 3.0 * se + EARTH_SCALE * ref)

    earth_deg, earth_si = matches(EARTH_RATE * 180.0 / np.pi), matches(EARTH_RATE)
    # 57x a tactical gyro's noise is 1e-3 to 5e-3 rad/s at 1 s: only there is an Earth-rate norm telling
    if earth_deg and 5e-4 <= a1:
        sig.append("earth_rate")
    undetectable = None
    if not sig and not earth_si:
        undetectable = (f"the gyros' noise (ADEV(1 s) {a1:.3g} rad/s) would be a plausible gyro's in rad/s and in deg/s, "
                        "no output step and no Earth rate tells them apart: the unit the reader was given is trusted")
    return {"looks_like": "deg/s" if sig else None, "signatures": sig, "confirmed_rad_s": bool(earth_si and not sig),
            "quantum": qmax, "adev_1s": a1, "mean_norm": norm, "mean_norm_se": se, "undetectable": undetectable,
            "thresholds": {"quantum": GYRO_QUANTUM_MAX, "adev_1s": GYRO_ADEV1_MAX, "earth_rate": EARTH_RATE,
                           "earth_scale": EARTH_SCALE, "earth_resolved": EARTH_RESOLVED}}


def _gyro_units_check(ev: dict) -> Check:
    if ev["looks_like"]:
        why = []
        if "quantum" in ev["signatures"]:
            why.append(f"output steps of {ev['quantum']:.3g} rad/s ({ev['quantum'] * 180 / np.pi:.3g} deg/s; no gyro's "
                       f"is coarser than about 0.12 deg/s)")
        if "noise" in ev["signatures"]:
            why.append(f"a noise level of {ev['adev_1s']:.3g} rad/s at 1 s ({units.rate_to_human('gyro', ev['adev_1s']):.4g} "
                       "deg/h, far above any gyro's)")
        if "earth_rate" in ev["signatures"]:
            why.append(f"a mean rate of {ev['mean_norm']:.4g}, 57.3 times the Earth rate")
        return Check("gyro_units", "warning",
                     "the gyros look like deg/s, not rad/s: " + "; ".join(why) + ". Every gyro term would come out "
                     "57.3 times its true value (give the reader the unit, -O gyro_unit=deg/s: the imunoise CSV, "
                     "generic CSV, npy, npz and Parquet readers take it)", data=ev)
    if ev["confirmed_rad_s"]:
        msg = f"gyros read as rad/s, confirmed by the Earth rate: mean rate {ev['mean_norm']:.4g} rad/s"
    else:
        msg = "gyros read as rad/s; " + ev["undetectable"]
    return Check("gyro_units", "info", msg, data=ev)


def select_channels(names: tuple, channels) -> tuple[list, list]:
    """``(want, idx)``: the channels asked for (a sequence or a comma-separated string; default all)
    and their columns; ImunoiseError for one the recording lacks or a name neither gyro nor accel."""
    if channels is not None:
        want = [c.strip() for c in (channels.split(",") if isinstance(channels, str) else channels) if c.strip()]
        missing = [c for c in want if c not in names]
        if missing:
            raise ImunoiseError(f"no channel {', '.join(missing)} in the recording (it has {', '.join(names)})")
        idx = [names.index(c) for c in want]
    else:
        want, idx = list(names), list(range(len(names)))
    for c in want:
        sensor_of(c)  # raises for a name that is neither gyro nor accel
    return want, idx


def _read_as_check(meta: dict, checks: list) -> None:
    inferred = meta.get("inferred")
    if isinstance(inferred, dict) and inferred:  # what a reader guessed (generic CSV): columns, units
        checks.append(Check("read_as", "info", "read as: " + "; ".join(f"{k} = {v}" for k, v in inferred.items()),
                            data={"inferred": {str(k): str(v) for k, v in inferred.items()}}))


# --------------------------------------------------------------------------- findings
# (shared by prepare and the chunked checks: the same messages from the same numbers)


def _nan_checks(nbad, rows: int, want, checks, ch_checks) -> None:
    for j, c in enumerate(want):
        if nbad[j]:
            ch_checks[c].append(Check("nan", "warning", f"{int(nbad[j])} NaN or infinite sample(s)", c,
                                      {"count": int(nbad[j])}))
    checks.append(Check("nan", "warning",
                        f"{rows} row(s) with NaN or infinite samples; the recording is split at them",
                        data={"rows": rows}))


def _saturation_check(c: str, how: str, count: int) -> Check:
    return Check("saturation", "warning", f"saturated: {how}; those samples are excluded", c, {"count": count})


def _gaps_not_filled(filled: int, n: int) -> Check:
    return Check("gaps_not_filled", "info",
                 f"the short gaps lack {filled} samples, {100 * filled / n:.2g} % of the recording: over the "
                 f"{100 * FILL_FRACTION:g} % that may be interpolated, so the recording is split at them",
                 data={"samples": filled})


def _gaps_filled(ngaps: int, nfill: int, n: int) -> Check:
    return Check("gaps_filled", "warning" if nfill > 0.01 * n else "info",
                 f"{ngaps} short gap(s) filled: {nfill} missing sample(s) ({100 * nfill / n:.2g} % of the "
                 f"recording, at most {FILL_MAX} in a row) interpolated between their neighbours instead "
                 "of splitting the recording there; the white-noise level of the curve, and N, may be off "
                 f"by up to {75 * nfill / n:.2g} %", data={"gaps": ngaps, "samples": nfill})


def _refuse(a: int, b: int, n: int, min_samples: int, checks, ch_checks):
    """Raise: the longest clean stretch ``a:b`` of ``n`` rows is too short. The findings that cut
    the recording go in the message itself: a refusal is all a caller may get to see (the CLI
    prints it alone, the report is not written)."""
    if b - a == n:
        raise ImunoiseError(f"only {n} samples (need {min_samples} for an Allan-variance fit)")
    why = [c.message for c in checks if c.severity != "info"]
    why += [f"{c.channel}: {c.message}" for lst in ch_checks.values() for c in lst if c.severity != "info"]
    raise ImunoiseError(
        f"no usable stretch: the longest run of clean, evenly sampled data has {b - a} of {n} samples "
        f"(need {min_samples})" + (": " + "; ".join(why) if why else "")
    )


def _stretch_check(a: int, b: int, n: int, first: int, stop: int, rate: float) -> Check:
    frac = (b - a) / n
    sev = "warning" if frac < 0.9 else "info"
    return Check("stretch", sev,
                 f"analysing the longest clean stretch: samples {first} to {stop - 1}, "
                 f"{(b - a) / rate:.6g} s ({100 * frac:.3g} % of the recording)",
                 data={"first": first, "stop": stop, "fraction": frac})


# --------------------------------------------------------------------------- the stretch's checks
# (shared by prepare and the chunked checks of imunoise.analysis.noise.chunked: the same messages
# from the same numbers)


def _warmup_checks(ws, wref, L, rate, want, nrec, trim_warmup, min_samples, checks, ch_checks):
    """The warm-up of each channel from the stretch's 1 s window sums: ``(warm, cut, w0)``, the
    rows to trim (0 unless trimmed) and the first window wholly after them."""
    warm = {}
    blocks, blen = _blocks_from_windows(ws, wref, L, 200) if nrec >= 2000 else (None, None)
    for j, c in enumerate(want):
        w = None if blocks is None else warmup_blocks(blocks[:, j], blen / rate, nrec / rate)
        warm[c] = w
        if w is not None:
            msg = f"warm-up transient at the start, settling in about {w:.4g} s"
            msg += ": trimmed" if trim_warmup else " (use --trim-warmup / trim_warmup=True to drop it)"
            ch_checks[c].append(Check("warmup", "warning", msg, c, {"seconds": w, "trimmed": bool(trim_warmup)}))
    cut = 0
    if trim_warmup and any(v is not None for v in warm.values()):
        cut = int(np.ceil(max(v for v in warm.values() if v is not None) * rate))
        if nrec - cut >= min_samples:
            checks.append(Check("warmup_trimmed", "info", f"first {cut / rate:.6g} s ({cut} samples) trimmed as warm-up",
                                data={"seconds": cut / rate, "samples": cut}))
        else:
            cut = 0
    return warm, cut, -(-cut // L)  # windows wholly after the cut


def _static_checks(ws, wq, wref, L, rate, want, checks, ch_checks) -> None:
    """Motion bursts per channel; the accelerometers' units, gravity and tilt (from the windows)."""
    for j, c in enumerate(want):
        cnt, t_first, ratio = _bursts(ws[:, j], wq[:, j], L, rate)
        if cnt:
            ch_checks[c].append(Check("not_static", "warning",
                                      f"not static: {cnt} one-second window(s) with {ratio:.3g}x the typical spread, "
                                      f"first at {t_first:.6g} s into the stretch (motion or vibration)",
                                      c, {"windows": cnt, "first_s": t_first, "max_ratio": ratio}))
    acc = [j for j, c in enumerate(want) if sensor_of(c) == "accel"]
    unit = None
    if len(acc) == 3 and ws.shape[0] >= 1:
        # units: at rest the three axes read gravity, 9.81 m/s^2; in g or mg they read 1 or 1000
        gm = float(np.linalg.norm(_blocks_from_windows(ws[:, acc], wref[acc], L, 1)[0][0]))  # the whole mean
        unit = _accel_unit_suspect(gm)
        if unit:
            checks.append(Check("accel_units", "warning",
                                f"the accelerometers read {gm:.4g} m/s^2 at rest, where gravity gives {units.G0:.4g}: "
                                f"the samples look like {unit}, not m/s^2, and every accelerometer term would come out "
                                f"{1.0 / (units.G0 * G_UNITS[unit]):.3g} times its true value "
                                f"(give the reader the unit, -O accel_unit={unit}: the imunoise CSV, generic CSV, npy, npz and "
                                "Parquet readers take it)",
                                data={"norm": gm, "looks_like": unit}))
    if len(acc) == 3 and ws.shape[0] >= 100:
        bm, _ = _blocks_from_windows(ws[:, acc], wref[acc], L, 100)
        g = np.linalg.norm(bm, axis=1)
        if np.all(g > (0.0 if unit else 1.0)):  # a direction needs gravity; in g units it is ~1
            u = bm / g[:, None]
            tilt = float(np.degrees(np.arccos(np.clip((u @ u.T).min(), -1.0, 1.0))))  # widest pair of blocks
            gm = float(np.median(g))
            checks.append(Check("gravity", "info", f"mean specific force {gm:.5g} m/s^2 ({gm / units.G0:.4g} g)",
                                data={"norm": gm}))
            if tilt > 1.0:
                checks.append(_tilt_or_drift(bm, u, tilt))


def _temperature_check(lo: float, hi: float) -> Check:
    span = float(hi - lo)
    sev = "warning" if span > 2.0 else "info"
    extra = ": bias follows temperature, so expect extra random walk / ramp" if span > 2.0 else ""
    return Check("temperature", sev, f"temperature {lo:.4g} to {hi:.4g} degC{extra}", data={"min": float(lo), "max": float(hi)})


#: rows at the start of the stretch the quantisation and spectral checks read (at most)
QUANT_SAMPLES = 200_000
LINE_SAMPLES = 1 << 19


def _sample_checks(data, filled, rate, want, ch_checks):
    """Quantisation and spectral lines from the first rows of the stretch (``data``: at least its
    first LINE_SAMPLES rows and QUANT_SAMPLES rows not ``filled``, or all of it):
    ``(qsteps, lines)``."""
    qsteps, lines = {}, {}
    all_lines = spectral_lines(data, rate, max_samples=LINE_SAMPLES)
    for j, c in enumerate(want):
        x = data[:, j]
        sensor = sensor_of(c)
        # the step of the sensor's own readings: interpolated samples lie between its levels
        q = quantization_step(x if filled is None or not filled.any() else x[~filled], QUANT_SAMPLES)
        qsteps[c] = q
        if q is not None:
            nq = q / np.sqrt(12.0 * rate)
            ch_checks[c].append(Check(
                "quantization", "info",
                f"output quantised in steps of {q:.4g} {'rad/s' if sensor == 'gyro' else 'm/s^2'} "
                f"({units.rate_to_human(sensor, q):.4g} {units.rate_unit(sensor)}); rounding adds white noise "
                f"of {nq:.3g} {'rad/s/sqrt(Hz)' if sensor == 'gyro' else 'm/s^2/sqrt(Hz)'} to N",
                c, {"step": q, "white_noise_added": nq}))
        ls = all_lines[j]
        lines[c] = ls
        if ls:
            desc = ", ".join(
                f"{d['f_hz']:.4g} Hz ({units.rate_to_human(sensor, d['amplitude']):.3g} {units.rate_unit(sensor)} amplitude)"
                for d in ls[:3])
            ch_checks[c].append(Check("periodic", "warning",
                                      f"periodic disturbance: spectral line(s) at {desc}; fitted as extra terms so they do not bias B",
                                      c, {"lines": ls}))
    return qsteps, lines


def _gyro_check(ws, wref, L, rate, want, qsteps):
    gyr = [j for j, c in enumerate(want) if sensor_of(c) == "gyro"]
    if len(gyr) == 3 and ws.shape[0] >= 16:
        means = ws[:, gyr] / L + wref[gyr]
        return _gyro_units_check(gyro_unit_evidence(means, [qsteps[want[j]] for j in gyr], L / rate))
    return None


# --------------------------------------------------------------------------- entry point


def prepare(
    recording: Recording,
    *,
    channels=None,
    trim_warmup: bool = False,
    full_scale: dict | None = None,
    min_samples: int = MIN_SAMPLES,
) -> Prepared:
    """Check a recording and return the clean stretch to analyse.

    Parameters
    ----------
    recording : Recording
    channels : sequence of str, optional
        Channels to analyse (default all).
    trim_warmup : bool, default False
        Drop the detected warm-up transient (the longest over the channels) from the start.
    full_scale : dict, optional
        channel -> full-scale magnitude (SI); samples at or beyond it are saturated. Without it
        saturation is recognised as a pile-up of samples at a channel's extreme value.
    min_samples : int
        Refuse (ImunoiseError) when the longest clean stretch is shorter.
    """
    checks: list[Check] = []
    names = tuple(recording.channels)
    want, idx = select_channels(names, channels)
    t = recording.t
    temp = None if recording.temp is None else np.asarray(recording.temp, dtype=float)
    data = recording.data if idx == list(range(len(names))) else recording.data[:, idx]
    if data.dtype != np.float64:
        data = data.astype(np.float64)
    n = len(t)
    _read_as_check(recording.meta, checks)
    rate, breaks, drop = _timestamps(t, data, checks)
    src = None  # input row of each row, where rows were dropped or interpolated ones inserted
    if drop.size:
        keep = np.ones(n, dtype=bool)
        keep[drop] = False
        t, data = t[keep], data[keep]
        temp = None if temp is None else temp[keep]
        src = np.flatnonzero(keep)
        # break indices shift by the number of dropped rows before them
        breaks = breaks - np.searchsorted(drop, breaks)
        n = len(t)
    ch_checks: dict = {c: [] for c in want}
    bad = None
    L = max(16, int(round(rate)))  # 1 s windows for warm-up, motion and tilt
    *lv, wins = _kernels.levels(data, L)
    nbad = lv[-1]
    if nbad.any():
        nan_rows = ~np.isfinite(data).all(axis=1)
        _nan_checks(nbad, int(nan_rows.sum()), want, checks, ch_checks)
        bad = nan_rows
    for j, (m, how) in _saturation(data, want, full_scale, lv).items():
        ch_checks[want[j]].append(_saturation_check(want[j], how, int(m.sum())))
        bad = m if bad is None else (bad | m)
    interpolated = None  # rows filled in (True), on the rows analysed
    if breaks.size:
        # after the checks that read values (NaN, saturation; quantisation below skips the filled
        # rows): an interpolated sample is no reading of the sensor's
        filled = _fill_short_gaps(t, data, temp, 1.0 / rate)
        if isinstance(filled, int):
            checks.append(_gaps_not_filled(filled, n))
            filled = None
        if filled is not None:
            t, data, temp, nfill, ngaps, pos = filled
            src = np.insert(np.arange(n) if src is None else src, pos, -1)
            interpolated = src < 0
            if bad is not None:  # a filled row between a bad one and another is bad
                bad = np.insert(bad, pos, bad[pos - 1] | bad[np.minimum(pos, len(bad) - 1)])
            wins = None  # the 1 s window sums were of the rows as they came
            # the timestamps again, for what is left to split at; their findings replace the gaps
            # line (the rate, jitter and the rest were found on the recording as it came)
            again: list[Check] = []
            _, breaks, _ = _timestamps(t, data, again)
            checks[:] = [c for c in checks if c.code != "gaps"] + [c for c in again if c.code == "gaps"]
            checks.append(_gaps_filled(ngaps, nfill, n))
            n = len(t)
    a, b = _longest(n, breaks, bad)
    if b - a < min_samples:
        _refuse(a, b, n, min_samples, checks, ch_checks)
    # the stretch in the input's own sample numbers (rows dropped as duplicates and rows
    # interpolated into gaps are not the input's)
    first, stop = _input_rows(src, a, b)
    if (b - a) < n:
        checks.append(_stretch_check(a, b, n, first, stop, rate))
    rec = Recording(t[a:b], data[a:b], tuple(want), None if temp is None else temp[a:b],
                    recording.source, dict(recording.meta))
    # 1 s window sums (from the same pass as the levels unless the stretch is not the whole record)
    ws, wq, wref = wins if (wins is not None and a == 0 and b == n) else _kernels.window_sums(rec.data, L)
    warm, cut, w0 = _warmup_checks(ws, wref, L, rate, want, len(rec), trim_warmup, min_samples, checks, ch_checks)
    if cut:
        rec = rec.slice(cut, len(rec))
        a += cut
    ws, wq = ws[w0:], wq[w0:]
    _static_checks(ws, wq, wref, L, rate, want, checks, ch_checks)
    if rec.temp is not None and np.isfinite(rec.temp).any():
        tt = rec.temp[np.isfinite(rec.temp)]
        checks.append(_temperature_check(float(tt.min()), float(tt.max())))
    # quantization and spectral lines
    filled_here = None if interpolated is None else interpolated[a:b]
    qsteps, lines = _sample_checks(rec.data, filled_here, rate, want, ch_checks)
    gyro = _gyro_check(ws, wref, L, rate, want, qsteps)
    if gyro is not None:
        checks.append(gyro)
    return Prepared(rec, rate, checks, ch_checks, lines, qsteps, _input_rows(src, a, b), warm,
                    0 if filled_here is None else int(filled_here.sum()))
