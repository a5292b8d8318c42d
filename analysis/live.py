"""The analysis of a recording that is still growing: overlapping ADEV, intervals and terms so far.

A live view of an overnight run (issue #18) must be refreshed every minute for 24 h or more, so it
cannot recompute the Allan deviation from scratch each time: at 1 kHz a day holds 8.6e7 samples
per channel, and ~25 octave taus would cost 25 passes over them per refresh. :class:`LiveOADEV`
keeps, per averaging factor m, the running sum of the squared second differences of the phase,

    S_m = sum_{j = 2m}^{N-1} (x_j - 2 x_{j-m} + x_{j-2m})^2,   AVAR(m tau0) = S_m / (2 m^2 tau0^2 (N - 2m))

(NIST SP 1065 eq. 11, the overlapping Allan variance of N phase points), and a refresh adds only
the terms that end in the samples pushed since the last one; a factor that becomes available as
the run grows (one per doubling of the run) is summed once over the phase recorded so far. The
refresh does one O(N) pass per channel, the noise identification (:mod:`.deviation.noise_id`, the
lag-1 autocorrelations of all taus in one sweep, read window by window from the phase store by
:func:`imunoise.analysis.deviation.stream.identify_oadev`, so that no array of the run's size is
allocated), so its EDFs and intervals are those of the batch engine: at any moment :meth:`LiveOADEV.result` equals ``oadev(samples so far, rate,
"freq", "octave")`` (values within 1e-9 relative, alpha, n and EDF exactly; tests/test_live.py).

The phase history the long taus need is held by a *phase store* the caller gives: anything with
``append(block)`` (block shape (channels, n)), ``__len__`` and ``column(c)`` (a contiguous 1-D
float64 view of channel c's phase so far). :class:`MemoryPhase` keeps it in memory (tests, short
runs); the service keeps it in a file next to the run (``imunoise.service.live``), so a day at
1 kHz costs disk, not memory.

Phase: x_0 = 0, x_k = tau0 sum_{i<k} (y_i - y_ref), with y_ref each channel's mean over the
first block (a fixed reference, so that what is stored never changes). The batch engine removes
the mean of the whole series instead; the difference is the linear term (ybar - y_ref) k tau0,
which the second differences cancel exactly and which is removed before the noise identification
(the only statistic it would change).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from imunoise.analysis.deviation.api import _n_terms, valid_factors
from imunoise.analysis.deviation.confidence import chi2_interval, edf_for
from imunoise.analysis.deviation.result import DeviationResult
from imunoise.analysis.deviation.stream import Column, identify_oadev

#: samples per slice of a sum over the stored phase (bounds the temporaries: 3 x 8 MiB)
_SLICE = 1 << 20
#: phase points per window of the noise identification (8 MiB)
_ID_WINDOW = 1 << 20


class MemoryPhase:
    """A phase store in memory: ``(channels, capacity)`` float64, doubled as it fills."""

    def __init__(self, channels: int, capacity: int = 1 << 16):
        self._a = np.empty((int(channels), max(16, int(capacity))))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def append(self, block: np.ndarray) -> None:
        k, n = block.shape
        if self._n + n > self._a.shape[1]:
            cap = self._a.shape[1]
            while cap < self._n + n:
                cap *= 2
            grown = np.empty((self._a.shape[0], cap))
            grown[:, : self._n] = self._a[:, : self._n]
            self._a = grown
        self._a[:, self._n : self._n + n] = block
        self._n += n

    def column(self, c: int) -> np.ndarray:
        return self._a[c, : self._n]


class LiveOADEV:
    """Overlapping Allan deviation of rate samples pushed block by block (module docstring).

    Parameters
    ----------
    rate : float
        Sample rate in Hz (tau0 = 1/rate).
    channels : sequence of str
        Channel names, in the column order of the blocks pushed.
    store : phase store, optional
        Where the phase is kept (default :class:`MemoryPhase`). It must be empty.
    taus : str or array_like, default "octave"
        As for :func:`imunoise.analysis.oadev`; the factors are those the batch call would use for
        the samples so far.
    """

    def __init__(self, rate: float, channels, store=None, taus="octave"):
        self.rate = float(rate)
        if not (self.rate > 0 and math.isfinite(self.rate)):
            raise ValueError(f"rate must be a positive number of Hz, got {rate!r}")
        self.channels = tuple(channels)
        k = len(self.channels)
        if k == 0:
            raise ValueError("no channels")
        self.store = MemoryPhase(k) if store is None else store
        if len(self.store):
            raise ValueError("the phase store must start empty")
        self.taus = taus
        self._y_ref: np.ndarray | None = None
        self._x_last = np.zeros(k)  # the last phase value
        self._ysum = np.zeros(k)  # sum of (y - y_ref), compensated, for the mean
        self._ycomp = np.zeros(k)
        self._sums: dict[int, np.ndarray] = {}  # m -> S_m per channel
        self._end: dict[int, int] = {}  # m -> phase index up to which S_m holds its terms

    # -- state ---------------------------------------------------------------------------------
    @property
    def samples(self) -> int:
        """Rate samples pushed so far."""
        return max(0, len(self.store) - 1)

    @property
    def duration_s(self) -> float:
        return self.samples / self.rate

    def mean(self) -> np.ndarray:
        """Mean of each channel's samples so far (in their unit)."""
        if self._y_ref is None:
            return np.full(len(self.channels), np.nan)
        return self._y_ref + (self._ysum + self._ycomp) / max(1, self.samples)

    # -- input ---------------------------------------------------------------------------------
    def push(self, y: np.ndarray) -> None:
        """Add rate samples ``y``, shape (n, channels), in SI units; NaN or inf is refused
        (ValueError): the recorder leaves gaps out, it never writes NaN rates."""
        y = np.asarray(y, dtype=float)
        if y.ndim != 2 or y.shape[1] != len(self.channels):
            raise ValueError(f"expected samples of shape (n, {len(self.channels)}), got {y.shape}")
        if y.shape[0] == 0:
            return
        if not np.all(np.isfinite(y)):
            raise ValueError("NaN or infinite samples")
        if self._y_ref is None:
            self._y_ref = y.mean(axis=0)
            self.store.append(np.zeros((len(self.channels), 1)))  # x_0 = 0
        d = np.ascontiguousarray((y - self._y_ref).T)  # (k, n), contiguous rows
        # the mean: exact block sums (fsum), added with compensation (Neumaier)
        for c in range(d.shape[0]):
            self._ysum[c], self._ycomp[c] = _kahan(self._ysum[c], self._ycomp[c], math.fsum(d[c]))
        x = np.cumsum(d, axis=1) / self.rate
        x += self._x_last[:, None]
        self._x_last = x[:, -1].copy()
        self.store.append(x)
        self._update()

    def _factors(self) -> np.ndarray:
        N = len(self.store)
        if N < 3:
            return np.zeros(0, dtype=np.int64)
        return valid_factors("oadev", N, self.rate, self.taus)

    def _update(self) -> None:
        N = len(self.store)
        for m in self._factors():
            m = int(m)
            start = self._end.get(m, 2 * m)
            if start >= N:
                continue
            s = self._sums.setdefault(m, np.zeros(len(self.channels)))
            for c in range(len(self.channels)):
                x = self.store.column(c)
                for a in range(start, N, _SLICE):
                    b = min(N, a + _SLICE)
                    dd = x[a:b] - 2.0 * x[a - m : b - m] + x[a - 2 * m : b - 2 * m]
                    s[c] += float(np.dot(dd, dd))
            self._end[m] = N

    # -- output --------------------------------------------------------------------------------
    def result(self, confidence: float = 0.683) -> DeviationResult:
        """The overlapping ADEV of the samples so far, per channel, with intervals: what
        ``oadev(samples, rate, "freq", taus, confidence)`` returns (2-D, channels last).
        Raises ValueError while fewer than three phase points (two samples) are in."""
        N = len(self.store)
        m = self._factors()
        if m.size == 0:
            raise ValueError(f"no valid tau yet: {self.samples} sample(s)")
        k = len(self.channels)
        tau = m / self.rate
        n = _n_terms("oadev", N, m).astype(np.int64)
        shape = (len(m), k)
        dev, lo, hi, edf = (np.empty(shape) for _ in range(4))
        alpha = np.empty(shape, dtype=np.int64)
        ybar = self.mean()
        for c in range(k):
            S = np.array([self._sums[int(v)][c] for v in m])
            dev[:, c] = np.sqrt(S / (2.0 * m.astype(float) ** 2 * n) * self.rate**2)
            # the noise identification reads the batch engine's phase, the stored one with the
            # whole-series mean removed, window by window (stream.identify_oadev): nothing of the
            # run's size is allocated, a day at 1 kHz included
            slope = (ybar[c] - self._y_ref[c]) / self.rate
            alpha[:, c] = identify_oadev(Column(N, _detrended(self.store.column(c), slope)), m, n, window=_ID_WINDOW)
            edf[:, c] = [edf_for("oadev", int(a), int(mm), N) for a, mm in zip(alpha[:, c], m)]
            lo[:, c], hi[:, c] = chi2_interval(dev[:, c], edf[:, c], confidence)
        nn = np.repeat(n[:, None], k, axis=1)
        return DeviationResult("oadev", tau, m, dev, lo, hi, edf, nn, alpha, confidence, ybar)


def _detrended(x: np.ndarray, slope: float):
    """read(a, b, out) of ``x[i] - slope i``: the same operations, element by element, as the
    batch engine's phase of the whole series (module docstring)."""
    N = x.shape[0]
    base = [np.zeros(0)]  # 0, 1, 2, ... as floats, grown to the longest read

    def read(a, b, out=None):
        a, b = max(0, int(a)), min(N, int(b))
        n = b - a
        out = np.empty(n) if out is None else out[:n]
        if base[0].shape[0] < n:  # (with room for the windows' few points of overlap)
            base[0] = None
            base[0] = np.arange(n + 64, dtype=float)
        np.add(base[0][:n], a, out=out)  # the indices a .. b - 1, exact, without a temporary
        out *= -slope
        out += x[a:b]
        return out

    return read


def _kahan(s: float, comp: float, v: float) -> tuple[float, float]:
    t = s + v
    comp += (s - t) + v if abs(s) >= abs(v) else (v - t) + s
    return t, comp


def live_channels(live: LiveOADEV, **options) -> dict:
    """The ``channels`` block of an ``imunoise.analysis/1`` document for the samples so far:
    per channel ``tau, adev, lo, hi, edf, n, mean`` and the fitted ``terms`` (with the same
    statuses and reasons as a finished analysis: estimated / weak / upper_limit / not_fitted),
    ``slope`` and ``fit``. The data checks of a finished analysis (gaps, warm-up, lines,
    quantisation) are left to it: options ``terms``, ``max_tau_fraction``.
    """
    from imunoise.analysis.pipeline import CONFIDENCE, _channel

    res = live.result(CONFIDENCE)
    prep = SimpleNamespace(channel_checks={}, lines={}, quant_step={})
    opts = {"fit_lines": False, **{k: v for k, v in options.items() if k in ("terms", "max_tau_fraction")}}
    return {name: _channel(name, res.channel(k), prep, len(live.store), live.rate, opts)
            for k, name in enumerate(live.channels)}


def live_document(live: LiveOADEV, **options) -> dict:
    """A partial ``imunoise.analysis/1`` document of the samples so far (``rate_hz``,
    ``duration_s``, ``samples``, ``confidence``, ``channels``): what
    :func:`imunoise.analysis.noise.plan.plan` and the reports read."""
    from imunoise.analysis.pipeline import CONFIDENCE, SCHEMA

    return {"schema": SCHEMA, "live": True, "rate_hz": live.rate, "duration_s": live.duration_s,
            "samples": live.samples, "confidence": CONFIDENCE, "channels": live_channels(live, **options)}
