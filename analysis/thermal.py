"""Noise terms and bias per temperature, from thermal-chamber steps or slow ramps (issue #19).

The seed's sensor models carry temperature in every equation (T_a dT, T_g dT, Eq. 11-12), and a
chamber run that steps -20, 0, 25, 50, 70 degC analysed as one curve reads its temperature-driven
bias changes as bias instability or random walk. Here temperature is an axis of the analysis:

1. :func:`segment` finds the plateaus of a step profile (the temperature within +-``tolerance_c``
   for at least ``min_duration_s`` after a settling margin ``settle_s``, transitions left out) or,
   for a slow ramp, contiguous stretches in bins of ``bin_width_c``; ``method="auto"`` chooses and
   says why.
2. Each segment is analysed by the engine (:func:`imunoise.analysis.pipeline.analyze`: the Allan
   deviation with intervals, the IEEE Std 952 terms with 95 % intervals and null-with-reason, the
   data checks), and each channel's mean is the bias at that temperature. Its uncertainty comes
   from the fitted noise model, not from std/sqrt(n) (which holds for white noise only): the
   variance of a mean over a duration T is the Allan variance at tau = T (exact for white noise,
   N^2/T; for the flicker and random-walk terms the usual approximation), evaluated on the fitted
   model.
3. Trends per channel: the bias against temperature as a weighted polynomial with its covariance
   (and the per-segment table, the seed's lookup table), each noise term against temperature as a
   weighted straight line with a 95 % interval of its slope and the p-value of "no dependence",
   and the hysteresis where the profile passes a temperature going up and going down.
4. Optionally the fitted bias(T) is subtracted from the whole recording (each sample at its own
   temperature) and the residual analysed as one run: B and K of the sensor, not of the chamber.

Temperatures in degC, everything else SI. Returns the ``imunoise.thermal/1`` document (plain
Python types).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.noise.model import TERMS, avar
from imunoise.analysis.types import SI_UNIT, Recording, sensor_of

SCHEMA = "imunoise.thermal/1"
Z95 = 1.959963984540054
#: a ramp's bin is kept when its stretch lasts at least this long
MIN_BIN_S = 600.0


@dataclass
class Segment:
    start: int  # sample index, inclusive
    stop: int  # exclusive
    temp_c: float
    temp_lo_c: float
    temp_hi_c: float
    direction: str | None = None  # "up" / "down" from the segment before, None for the first


@dataclass
class Segmentation:
    method: str
    reason: str
    tolerance_c: float
    min_duration_s: float
    settle_s: float
    bin_width_c: float | None
    segments: list[Segment] = field(default_factory=list)


def _per_second(t: np.ndarray, temp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean temperature of each whole second of the run (NaN samples left out; empty seconds
    dropped): (second start times, temperatures, index of each second's first sample)."""
    first, sums, counts = second_sums(temp, np.floor(t - t[0]).astype(np.int64))
    keep = counts > 0
    return t[first][keep], sums[keep] / counts[keep], first[keep]


def second_sums(temp: np.ndarray, sec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(first row, sum, count)`` of the finite temperatures of each run of equal ``sec`` (the
    whole seconds since the run's start): each second's values summed in order, so that a second
    read whole from any block gives the same mean (:mod:`imunoise.analysis.thermal_blocks`)."""
    first = np.flatnonzero(np.r_[True, np.diff(sec) != 0])
    ok = np.isfinite(temp)
    return first, np.add.reduceat(np.where(ok, temp, 0.0), first), np.add.reduceat(ok.astype(np.int64), first)


def _plateaus(ts, T, idx, n_samples, tolerance_c, min_duration_s, settle_s) -> list[Segment]:
    """Maximal stretches whose temperature spans at most 2 tolerance_c (two pointers with running
    min/max), kept when they last min_duration_s after settle_s dropped at their start."""
    out = []
    lo_q, hi_q = deque(), deque()  # indices with increasing / decreasing T
    i = j = 0
    n = len(T)
    while i < n:
        while j < n:
            lo = min(T[lo_q[0]], T[j]) if lo_q else T[j]
            hi = max(T[hi_q[0]], T[j]) if hi_q else T[j]
            if hi - lo > 2.0 * tolerance_c:
                break  # j would break the window [i, j)
            while lo_q and T[lo_q[-1]] >= T[j]:
                lo_q.pop()
            while hi_q and T[hi_q[-1]] <= T[j]:
                hi_q.pop()
            lo_q.append(j)
            hi_q.append(j)
            j += 1
        end_t = ts[j - 1] + 1.0
        if end_t - ts[i] >= settle_s + min_duration_s:
            k0 = int(np.searchsorted(ts, ts[i] + settle_s))
            # the window may reach into the next ramp by up to 2 tolerance_c: the plateau ends where
            # its temperature leaves +-tolerance_c / 2 of its median for good
            med = float(np.median(T[k0:j]))
            inside = np.flatnonzero(np.abs(T[k0:j] - med) <= 0.5 * tolerance_c)
            j_end = k0 + int(inside[-1]) + 1 if inside.size else j
            if ts[j_end - 1] + 1.0 - ts[k0] < min_duration_s:
                i += 1
                while lo_q and lo_q[0] < i:
                    lo_q.popleft()
                while hi_q and hi_q[0] < i:
                    hi_q.popleft()
                continue
            seg_T = T[k0:j_end]
            stop = idx[j_end] if j_end < n else n_samples
            out.append(Segment(int(idx[k0]), int(stop), float(np.median(seg_T)), float(seg_T.min()), float(seg_T.max())))
            i = j
            lo_q.clear()
            hi_q.clear()
            continue
        i += 1
        while lo_q and lo_q[0] < i:
            lo_q.popleft()
        while hi_q and hi_q[0] < i:
            hi_q.popleft()
        if j < i:
            j = i
    return out


def _bins(ts, T, idx, n_samples, width) -> list[Segment]:
    """Contiguous stretches of each bin of ``width`` degC. Where the temperature crosses a bin's
    edge its noise makes the seconds flicker between the two bins: a stretch shorter than
    MIN_BIN_S joins the stretch before it (the first joins the one after), so consecutive bins
    meet without a gap; stretches of the same bin that then touch are one."""
    k = np.floor(T / width).astype(np.int64)
    edges = np.flatnonzero(np.r_[True, np.diff(k) != 0, True])
    runs = [[int(a), int(b), int(k[a])] for a, b in zip(edges[:-1], edges[1:])]

    def long(r):
        return ts[r[1] - 1] + 1.0 - ts[r[0]] >= MIN_BIN_S

    merged: list[list[int]] = []
    pending = None  # short stretches before the first long one
    for r in runs:
        if long(r) or not merged:
            if not long(r):
                pending = r if pending is None else [pending[0], r[1], pending[2]]
                continue
            if pending is not None:
                r = [pending[0], r[1], r[2]]
                pending = None
            if merged and merged[-1][2] == r[2]:
                merged[-1][1] = r[1]
            else:
                merged.append(r)
        else:
            merged[-1][1] = r[1]
    out = []
    for a, b, _ in merged:
        if ts[b - 1] + 1.0 - ts[a] < MIN_BIN_S:
            continue
        seg_T = T[a:b]
        stop = idx[b] if b < len(T) else n_samples
        out.append(Segment(int(idx[a]), int(stop), float(np.median(seg_T)), float(seg_T.min()), float(seg_T.max())))
    return out


def _directions(segs: list[Segment]) -> None:
    for prev, s in zip(segs[:-1], segs[1:]):
        s.direction = "up" if s.temp_c > prev.temp_c else "down"


def segment(t, temp, *, method: str = "auto", tolerance_c: float = 0.5, min_duration_s: float = 1200.0,
            settle_s: float = 300.0, bin_width_c: float = 5.0, source: str = "the recording") -> Segmentation:
    """Split a recording by temperature (module docstring, step 1).

    Parameters
    ----------
    t, temp : ndarray, shape (n,)
        Sample times (s) and the sensor temperature (degC; NaN where not reported).
    method : {"auto", "plateaus", "bins"}
    tolerance_c : float, default 0.5
        A plateau's temperature stays within +-tolerance_c of its middle.
    min_duration_s : float, default 1200
        Shortest plateau kept (after the settling margin).
    settle_s : float, default 300
        Dropped at the start of each plateau (the sensor still follows the chamber).
    bin_width_c : float, default 5
        Width of a ramp's bins; a bin's contiguous stretch is kept from MIN_BIN_S (600 s).

    Raises
    ------
    InputError
        No temperature, or nothing long enough to analyse (one line naming ``source``).
    """
    check_options(method, tolerance_c, min_duration_s, settle_s, bin_width_c)
    if temp is None or not np.any(np.isfinite(temp)):
        raise InputError(source, "no temperature column (temp, degC): --by-temperature needs the sensor's temperature")
    t = np.asarray(t, dtype=float)
    temp = np.asarray(temp, dtype=float)
    ts, T, idx = _per_second(t, temp)
    return segment_seconds(ts, T, idx, len(t), lambda i: float(t[i]), method=method, tolerance_c=tolerance_c,
                           min_duration_s=min_duration_s, settle_s=settle_s, bin_width_c=bin_width_c, source=source)


def check_options(method, tolerance_c, min_duration_s, settle_s, bin_width_c) -> None:
    """ValueError for a segmentation option out of its range (:func:`segment`'s parameters)."""
    if method not in ("auto", "plateaus", "bins"):
        raise ValueError(f"method must be auto, plateaus or bins, not {method!r}")
    for name, v in (("tolerance_c", tolerance_c), ("min_duration_s", min_duration_s), ("bin_width_c", bin_width_c)):
        if not (isinstance(v, (int, float)) and v > 0 and math.isfinite(v)):
            raise ValueError(f"{name} must be a positive number, not {v!r}")
    if not (settle_s >= 0):
        raise ValueError(f"settle_s must be >= 0, not {settle_s!r}")


def segment_seconds(ts, T, idx, n: int, t_at, *, method: str = "auto", tolerance_c: float = 0.5,
                    min_duration_s: float = 1200.0, settle_s: float = 300.0, bin_width_c: float = 5.0,
                    source: str = "the recording") -> Segmentation:
    """:func:`segment` from the run's whole seconds (:func:`_per_second`: their start times, mean
    temperatures, first samples), its number of samples ``n`` and ``t_at(i)``, the time of sample
    ``i`` (asked of the first and last samples and of the first and last of each segment), for a
    recording read in blocks (:mod:`imunoise.analysis.thermal_blocks`). The options are checked by
    :func:`segment`."""
    duration = t_at(n - 1) - t_at(0) if n > 1 else 0.0
    base = dict(tolerance_c=float(tolerance_c), min_duration_s=float(min_duration_s), settle_s=float(settle_s))
    if method in ("auto", "plateaus"):
        plats = _plateaus(ts, T, idx, n, tolerance_c, min_duration_s, settle_s)
        covered = sum(t_at(min(s.stop, n) - 1) - t_at(s.start) for s in plats)
        if method == "plateaus" or (len(plats) >= 2 and covered >= 0.4 * duration):
            if not plats:
                span = float(np.nanmax(T) - np.nanmin(T))
                raise InputError(source, f"no plateau of at least {min_duration_s / 60:g} min (after {settle_s / 60:g} min "
                                 f"of settling) within +-{tolerance_c:g} degC (the temperature spans {span:.3g} degC); "
                                 "use bins for a ramp (--bins WIDTH)")
            _directions(plats)
            reason = (f"{len(plats)} plateau(s) within +-{tolerance_c:g} degC cover {100 * covered / max(duration, 1e-9):.0f} % "
                      f"of the run" + ("" if method == "auto" else " (plateaus asked for)"))
            return Segmentation("plateaus", reason, bin_width_c=None, segments=plats, **base)
    span = float(np.nanmax(T) - np.nanmin(T))
    bins = _bins(ts, T, idx, n, bin_width_c)
    if method == "auto" and span < bin_width_c:
        raise InputError(source, f"the temperature spans only {span:.3g} degC (less than one {bin_width_c:g} degC bin) "
                         "and holds no two plateaus: analyse it as one run, or give --bins WIDTH")
    if not bins:
        raise InputError(source, f"no {bin_width_c:g} degC bin holds the temperature for {MIN_BIN_S / 60:g} min in a row")
    _directions(bins)
    reason = ("bins asked for" if method == "bins" else
              f"no step profile (fewer than two plateaus over 40 % of the run) but the temperature spans {span:.3g} degC: "
              f"a ramp, in {bin_width_c:g} degC bins")
    return Segmentation("bins", reason, bin_width_c=float(bin_width_c), segments=bins, **base)


def options_from(bins="auto", tolerance_c: float = 0.5, min_plateau_s: float = 1200.0, settle_s: float = 300.0,
                 bias_degree: int | None = None, compensate: bool = True, bin_width_c: float | None = None) -> dict:
    """The keyword options of :func:`analyze_by_temperature` from the segmentation options as the
    command line (``--bins``, ``--bin-width``, ``--tolerance``, ...) and the service (``bins``,
    ``bin_width_c``, ``tolerance_c``, ...) give them: ``bins`` is ``"auto"``, ``"plateaus"`` or a
    bin width in degC; ``bin_width_c`` the width of a ramp's bins whichever way they are chosen (a
    number in ``bins`` and another here contradict). ValueError (one line naming the option) for
    a bad value."""
    b = str(bins).strip().lower() if isinstance(bins, str) else bins
    opts = {"tolerance_c": float(tolerance_c), "min_duration_s": float(min_plateau_s), "settle_s": float(settle_s),
            "compensate": bool(compensate), "bias_degree": bias_degree}
    if bin_width_c is not None:
        w = float(bin_width_c)
        if not (w > 0 and math.isfinite(w)):
            raise ValueError(f"bin_width {bin_width_c!r}: the bin width must be a positive number of degC")
        opts["bin_width_c"] = w
    if b in ("auto", "plateaus"):
        opts["method"] = b
    else:
        try:
            w = float(b)
        except (TypeError, ValueError):
            raise ValueError(f"bins {bins!r}: expected auto, plateaus or a bin width in degC") from None
        if not (w > 0 and math.isfinite(w)):
            raise ValueError(f"bins {bins!r}: the bin width must be a positive number of degC")
        if bin_width_c is not None and float(bin_width_c) != w:
            raise ValueError(f"bins {bins!r}: bins of {w:g} degC and a bin width of {float(bin_width_c):g} degC; give one")
        opts.update(method="bins", bin_width_c=w)
    for name, v in (("tolerance", opts["tolerance_c"]), ("min_plateau", opts["min_duration_s"])):
        if not (v > 0 and math.isfinite(v)):
            raise ValueError(f"{name} must be a positive number, not {v:g}")
    if not (opts["settle_s"] >= 0 and math.isfinite(opts["settle_s"])):
        raise ValueError(f"settle must be >= 0 s, not {opts['settle_s']:g}")
    if bias_degree is not None and (isinstance(bias_degree, bool) or int(bias_degree) != bias_degree
                                    or not 0 <= int(bias_degree) <= 5):
        raise ValueError(f"bias_degree must be an integer from 0 to 5, not {bias_degree!r}")
    if bias_degree is not None:
        opts["bias_degree"] = int(bias_degree)
    return opts


def model_avar(terms: dict, tau: float) -> float:
    """The fitted IEEE Std 952 model at tau (estimated terms only; upper limits count as 0)."""
    return float(avar(tau, **{k: float((terms.get(k) or {}).get("value") or 0.0) for k in TERMS}))


def _value(terms: dict | None, k: str) -> float:
    return float(((terms or {}).get(k) or {}).get("value") or 0.0)


def barnes_b1_flicker(m: float) -> float:
    """Barnes' bias function B1(M, mu=0) for flicker frequency noise: the expected variance of M
    adjacent averages about their own mean over the Allan variance at their tau,
    ``M ln M / (2 (M - 1) ln 2)`` (NIST TN 1318, Barnes et al. 1969); 1 for M <= 2."""
    if m <= 2.0:
        return 1.0
    return m * math.log(m) / (2.0 * (m - 1.0) * math.log(2.0))


def mean_sd(terms: dict, duration_s: float, t_start_s: float, run_s: float, slow_terms: dict | None = None) -> float:
    """Standard uncertainty of a segment's mean as the bias at its temperature (module docstring,
    step 2), from the fitted noise model.

    ``var = 3 Q^2/T^2 + N^2/T + B1(M, 0) (2 ln 2/pi) B^2 + K^2 (t_0 + T/3) + R^2 T^2/2`` for a
    segment of duration T starting t_0 after the recording's start, in a recording of run_s:

    - Q, N: the Allan variance at tau = T, which for white noise is exactly the variance of a
      T-average (N^2/T);
    - B (flicker): a mean has no finite variance about a "true" level (1/f power grows without
      bound at low frequency); the variance about the recording's own long-term level is the
      Allan variance times Barnes' B1(M, mu=0) for the M = run_s/T averages the run holds;
    - K (random walk): the bias has wandered since the recording began; a Brownian motion from 0
      averaged over [t_0, t_0 + T] has variance K^2 (t_0 + T/3), so later segments are less sure;
    - R: the Allan variance at T.

    ``slow_terms``: where given (the temperature-compensated whole run, which reaches taus a
    segment does not), its B and K replace the segment's own.
    """
    T = max(float(duration_s), 1e-12)
    Q, N, R = (_value(terms, k) for k in "QNR")
    src = slow_terms if slow_terms else terms
    B, K = _value(src, "B"), _value(src, "K")
    if slow_terms and not B:
        B = _value(terms, "B")
    m = max(run_s / T, 1.0)
    return math.sqrt(3.0 * Q**2 / T**2 + N**2 / T + barnes_b1_flicker(m) * (2.0 * math.log(2.0) / math.pi) * B**2
                     + K**2 * (max(t_start_s, 0.0) + T / 3.0) + R**2 * T**2 / 2.0)


def _set_mean_sd(segments: list[dict], run_s: float, slow: dict | None) -> None:
    for s in segments:
        for c, ch in s["channels"].items():
            mean = ch["mean"]["value"]
            sd = mean_sd(ch["terms"], s["duration_s"], s["t_start_s"], run_s, (slow or {}).get(c))
            ch["mean"].update({"lo": None if mean is None else mean - Z95 * sd,
                               "hi": None if mean is None else mean + Z95 * sd, "sd": sd})


def _wls_poly(x, y, sd, degree):
    """Weighted least squares polynomial (coefficients lowest first) with covariance and chi2."""
    A = np.vander(x, degree + 1, increasing=True)
    w = 1.0 / sd
    Aw, yw = A * w[:, None], y * w
    coef, *_ = np.linalg.lstsq(Aw, yw, rcond=None)
    cov = np.linalg.inv(Aw.T @ Aw)
    r = yw - Aw @ coef
    return coef, cov, float(r @ r), len(x) - degree - 1


def _trend_line(x, y, sd):
    """Weighted straight line y = a + b (x - xbar): slope with its 95 % interval and the two-sided
    p-value of b = 0 (normal; the covariance scaled by chi2/dof when that exceeds 1)."""
    from scipy.special import ndtr

    xbar = float(np.sum(x / sd**2) / np.sum(1 / sd**2))
    coef, cov, chi2, dof = _wls_poly(x - xbar, y, sd, 1)
    scale = max(1.0, chi2 / dof) if dof > 0 else 1.0
    sb = math.sqrt(cov[1, 1] * scale)
    b = float(coef[1])
    p = float(2.0 * (1.0 - ndtr(abs(b) / sb))) if sb > 0 else None
    return {"value": b, "lo": b - Z95 * sb, "hi": b + Z95 * sb, "p_no_dependence": p, "at_c": xbar,
            "value_at_c": float(coef[0]), "segments": int(len(x)), "chi2": chi2, "dof": int(dof)}


def analyze_by_temperature(recording: Recording, *, method: str = "auto", tolerance_c: float = 0.5,
                           min_duration_s: float = 1200.0, settle_s: float = 300.0, bin_width_c: float = 5.0,
                           bias_degree: int | None = None, compensate: bool = True, progress=None, **options) -> dict:
    """The ``imunoise.thermal/1`` document of a recording with a temperature column (module
    docstring). ``options`` go to :func:`imunoise.analysis.pipeline.analyze` for every segment (and
    the compensated run); ``bias_degree`` defaults to min(2, segments - 1)."""
    from imunoise.analysis.pipeline import analyze

    src = recording.source or "the recording"
    seg = segment(recording.t, recording.temp, method=method, tolerance_c=tolerance_c, min_duration_s=min_duration_s,
                  settle_s=settle_s, bin_width_c=bin_width_c, source=src)
    t = recording.t

    def analyze_rows(s):
        sub = Recording(t[s.start:s.stop], recording.data[s.start:s.stop].copy(), recording.channels,
                        None if recording.temp is None else recording.temp[s.start:s.stop], source=src)
        return analyze(sub, **options)

    def compensated_run(models, deg):
        return _compensated(recording, models, deg, options) if recording.temp is not None else None

    ts, T, _ = _per_second(t, np.asarray(recording.temp, dtype=float))
    return thermal_document(src, recording.channels, seg, len(t), lambda i: float(t[i]), ts, T, analyze_rows,
                            compensated_run, bias_degree=bias_degree, compensate=compensate,
                            tolerance_c=tolerance_c, progress=progress)


def thermal_document(src: str, channels, seg: Segmentation, n: int, t_at, ts, T, analyze_rows, compensated_run, *,
                     bias_degree: int | None, compensate: bool, tolerance_c: float, progress=None) -> dict:
    """The ``imunoise.thermal/1`` document of a segmented run, however its samples are held:
    ``analyze_rows(segment)`` gives the ``imunoise.analysis/1`` document of a segment's rows,
    ``compensated_run(models, degree)`` the entry of the run with each channel's bias polynomial
    subtracted (None without it), ``t_at(i)`` the time of sample ``i``, ``ts, T`` the run's whole
    seconds and their temperatures (:func:`_per_second`)."""
    prog = progress or (lambda f, m: None)
    t0 = t_at(0)
    rate = None
    segments = []
    for k, s in enumerate(seg.segments):
        prog(0.8 * k / len(seg.segments), f"segment {k + 1} of {len(seg.segments)} at {s.temp_c:.3g} degC")
        doc = analyze_rows(s)
        rate = rate or doc["rate_hz"]
        # the segment's whole channel block (terms, slope reading, fit, checks: what the exports
        # read), with the mean as the bias at this temperature (its interval: _set_mean_sd)
        chans = {c: {**ch, "mean": {"value": ch.get("mean"), "unit": ch["unit"]}} for c, ch in doc["channels"].items()}
        segments.append({"temp_c": s.temp_c, "temp_lo_c": s.temp_lo_c, "temp_hi_c": s.temp_hi_c,
                         "direction": s.direction, "t_start_s": t_at(s.start) - t0,
                         "t_end_s": t_at(s.stop - 1) - t0, "duration_s": doc["duration_s"],
                         "samples": doc["samples"], "checks": doc.get("checks", []), "channels": chans})
    prog(0.8, "trends")
    run_s = t_at(n - 1) - t0 if n > 1 else 0.0
    _set_mean_sd(segments, run_s, None)
    deg = min(2, len(segments) - 1) if bias_degree is None else int(bias_degree)
    trends, bias_models = _bias_trends(segments, channels, deg)
    compensated = None
    if compensate and bias_models:
        prog(0.85, "the temperature-compensated run")
        compensated = compensated_run(bias_models, deg)
    if compensated is not None:
        # the bias intervals again with the whole run's B and K (a segment cannot see the slow
        # terms), and the polynomial refitted with them; the compensated run keeps the first fit
        _set_mean_sd(segments, run_s, {c: ch["terms"] for c, ch in compensated["channels"].items()})
        trends, _ = _bias_trends(segments, channels, deg)
        compensated["bias_sd_from"] = "this run's B and K"
    temps = np.array([s["temp_c"] for s in segments])
    for c in channels:
        tr = trends[c]
        for T_ in ("N", "B", "K"):
            pts = [(temps[i], segments[i]["channels"][c]["terms"][T_]) for i in range(len(segments))
                   if c in segments[i]["channels"]]
            est = [(x, t) for x, t in pts if t.get("value") is not None and t.get("lo") is not None
                   and t.get("hi") is not None and t["hi"] > t["lo"]]
            if len(est) >= 3:
                x = np.array([p[0] for p in est])
                y = np.array([p[1]["value"] for p in est])
                sd = np.array([(p[1]["hi"] - p[1]["lo"]) / (2 * Z95) for p in est])
                line = _trend_line(x, y, sd)
                tr[T_] = {"per_degC": {k: line[k] for k in ("value", "lo", "hi")}, "p_no_dependence": line["p_no_dependence"],
                          "value_at_c": {"temp_c": line["at_c"], "value": line["value_at_c"]}, "unit": pts[0][1].get("unit"),
                          "segments": line["segments"]}
            else:
                tr[T_] = {"per_degC": None, "p_no_dependence": None,
                          "reason": f"{len(est)} segment(s) estimate {T_} (a trend needs 3)"}
        tr["hysteresis"] = _hysteresis(segments, c, 2.0 * tolerance_c)
    prog(1.0, "done")
    return {
        "schema": SCHEMA, "source": src, "rate_hz": rate, "duration_s": t_at(n - 1) - t0,
        "segmentation": {"method": seg.method, "reason": seg.reason, "tolerance_c": seg.tolerance_c,
                         "min_duration_s": seg.min_duration_s, "settle_s": seg.settle_s, "bin_width_c": seg.bin_width_c,
                         "segments": len(segments)},
        "profile": _profile(ts - t0, T),
        "segments": segments, "trends": trends, "compensated": compensated, "confidence": 0.95,
        "bias_uncertainty": "the 95 % interval of each segment's mean: +-1.96 sd, sd^2 = 3Q^2/T^2 + N^2/T + B1(M,0) "
                            "(2 ln 2/pi) B^2 + K^2 (t_0 + T/3) + R^2 T^2/2 of the fitted model (T the segment's "
                            "duration, t_0 its start, M the run's length over T; B and K from the compensated "
                            "whole run when there is one): not std/sqrt(n), which holds for white noise only",
    }


#: points of the temperature profile kept in the document (for its plot)
PROFILE_POINTS = 2000


def _profile(ts, T) -> dict:
    """The temperature against time for plotting: whole-second means, averaged in blocks so that at
    most PROFILE_POINTS remain."""
    k = max(1, math.ceil(len(T) / PROFILE_POINTS))
    m = len(T) // k * k
    t_b, T_b = ts[:m].reshape(-1, k).mean(axis=1), T[:m].reshape(-1, k).mean(axis=1)
    if m < len(T):
        t_b, T_b = np.r_[t_b, ts[m:].mean()], np.r_[T_b, T[m:].mean()]
    return {"t_s": [round(float(x), 3) for x in t_b], "temp_c": [round(float(x), 4) for x in T_b], "block_s": float(k),
            "unit": "degC"}


def _bias_trends(segments: list[dict], channels, deg: int) -> tuple[dict, dict]:
    """Per channel {"bias": the weighted polynomial with its table}, and the coefficients."""
    temps = np.array([s["temp_c"] for s in segments])
    trends, models = {}, {}
    for c in channels:
        ok = [i for i, s in enumerate(segments) if c in s["channels"] and s["channels"][c]["mean"]["value"] is not None
              and s["channels"][c]["mean"]["sd"] > 0]
        unit = SI_UNIT[sensor_of(c)]
        if len(ok) >= deg + 1 and deg >= 0:
            x = temps[ok]
            y = np.array([segments[i]["channels"][c]["mean"]["value"] for i in ok])
            sd = np.array([segments[i]["channels"][c]["mean"]["sd"] for i in ok])
            coef, cov, chi2, dof = _wls_poly(x, y, sd, deg)
            models[c] = coef
            bias = {"model": "polynomial", "degree": deg, "coeffs": [float(v) for v in coef],
                    "cov": [[float(v) for v in row] for row in cov], "unit": unit, "per": "degC",
                    "chi2": chi2, "dof": int(dof),
                    "table": [{"temp_c": float(temps[i]), **{k: segments[i]["channels"][c]["mean"][k]
                                                             for k in ("value", "lo", "hi")}} for i in ok]}
        else:
            bias = {"model": None, "reason": f"{len(ok)} segment(s) with a bias: a degree-{deg} polynomial needs {deg + 1}"}
        trends[c] = {"bias": bias}
    return trends, models


def _hysteresis(segments: list[dict], c: str, within_c: float) -> list[dict]:
    """Bias differences between a temperature reached going up and the same going down."""
    out = []
    for i, a in enumerate(segments):
        for b in segments[i + 1:]:
            if {a["direction"], b["direction"]} != {"up", "down"} or abs(a["temp_c"] - b["temp_c"]) > within_c:
                continue
            ma, mb = a["channels"].get(c, {}).get("mean"), b["channels"].get(c, {}).get("mean")
            if not ma or not mb or ma["value"] is None or mb["value"] is None:
                continue
            up, down = (ma, mb) if a["direction"] == "up" else (mb, ma)
            d = up["value"] - down["value"]
            sd = math.hypot(up["sd"], down["sd"])
            out.append({"temp_c": 0.5 * (a["temp_c"] + b["temp_c"]), "up_minus_down": {"value": d, "lo": d - Z95 * sd,
                                                                                       "hi": d + Z95 * sd, "unit": up["unit"]}})
    return out


def _compensated(recording: Recording, models: dict, degree: int, options: dict) -> dict:
    from imunoise.analysis.pipeline import analyze

    temp = np.asarray(recording.temp, dtype=float)
    ok = np.isfinite(temp)
    if not ok.all():  # a sample without a temperature takes its neighbours' (linear in time)
        temp = np.interp(recording.t, recording.t[ok], temp[ok])
    data = subtract_bias(recording.data.copy(), recording.channels, models, temp)
    doc = analyze(Recording(recording.t, data, recording.channels, recording.temp, source=recording.source), **options)
    return compensated_entry(doc, degree)


def subtract_bias(data: np.ndarray, channels, models: dict, temp: np.ndarray) -> np.ndarray:
    """``data`` (samples x channels, changed in place and returned) less each modelled channel's
    bias polynomial (coefficients lowest first) at each sample's temperature ``temp``."""
    for k, c in enumerate(channels):
        if c in models:
            data[:, k] -= np.polyval(models[c][::-1], temp)
    return data


def compensated_entry(doc: dict, degree: int) -> dict:
    """The document's ``compensated``: from the analysis of the run with the bias polynomials subtracted."""
    return {"applied": True, "model": f"each channel's bias(T) polynomial of degree {degree} (trends.CH.bias), "
                                      "subtracted at each sample's temperature",
            "channels": {c: {k: ch.get(k) for k in ("sensor", "unit", "terms", "tau", "adev", "lo", "hi", "fit", "slope",
                                                    "checks")}
                         for c, ch in doc["channels"].items()},
            "duration_s": doc["duration_s"], "samples": doc["samples"]}


def segment_analysis(doc: dict, temperature: float | None = None, *, index: int | None = None) -> tuple[dict, str]:
    """One segment of an ``imunoise.thermal/1`` document as an ``imunoise.analysis/1`` one (what the
    exports read), with a sentence saying which: segment ``index``, the segment nearest
    ``temperature`` (degC), or by default the worst, the one whose white noise N is highest
    relative to the other segments' (the largest ratio to the channel's median over the segments,
    over every channel)."""
    segs = doc.get("segments") or []
    if not segs:
        raise ValueError("the thermal analysis has no segments")
    if index is not None:
        k = int(index)
        why = f"segment {k + 1}"
    elif temperature is not None:
        k = int(np.argmin([abs(s["temp_c"] - float(temperature)) for s in segs]))
        why = f"the segment nearest {float(temperature):g} degC"
    else:
        score = np.zeros(len(segs))
        for c in segs[0]["channels"]:
            n = np.array([float(((s["channels"].get(c) or {}).get("terms") or {}).get("N", {}).get("value") or np.nan)
                          for s in segs])
            med = np.nanmedian(n) if np.any(np.isfinite(n)) else np.nan
            if np.isfinite(med) and med > 0:
                score = np.fmax(score, np.nan_to_num(n / med, nan=0.0))
        k = int(np.argmax(score))
        why = "the worst segment (highest white noise N relative to the other segments)"
    s = segs[k]
    out = {key: doc[key] for key in ("device", "run", "software", "created") if key in doc}
    out.update({"schema": "imunoise.analysis/1", "source": doc.get("source"), "rate_hz": doc.get("rate_hz"),
                "duration_s": s["duration_s"], "samples": s["samples"], "confidence": doc.get("confidence", 0.95),
                "checks": s.get("checks", []), "channels": s["channels"]})
    text = (f"thermal analysis: {why}, at {s['temp_c']:.4g} degC ({s['temp_lo_c']:.4g} to {s['temp_hi_c']:.4g}), "
            f"{s['duration_s']:.0f} s, segment {k + 1} of {len(segs)}")
    return out, text
