"""Sample times, sample rate and gaps for one device stream.

Each ``read()`` gives a batch of samples and one host receive time ``h`` (seconds on the run's
time axis, from the monotonic clock). Samples get a time ``t`` on that axis by one of two clocks:

Device clock (the protocol carries a sample time: Xsens SampleTimeFine, MAVLink ``time_usec``,
MIP GPS timestamp)
    ``t = anchor + device_time`` (unwrapped), anchored on the first batch of a connection so
    its last sample lands at ``h``. The spacing is the device's own, which is what an Allan
    analysis wants. A device time that runs backwards or jumps by more than
    ``max_device_jump_s`` re-anchors (the device was reset).

Host clock (no device time: VectorNav ASCII, plain CSV)
    Samples are spaced ``1/rate`` apart. The line ``t_k`` is kept on the lower envelope of the
    receive times: a batch's last sample cannot have been sampled after it was received, so a
    negative lateness ``h - t_last`` pulls the line back, and a positive one, if it persists for
    a whole window, nudges it forward (half way; latency jitter averages out). The rate is the
    slope between the least-late points of the oldest and newest of up to 64 windows (10 s
    each once warm), so its error shrinks like (latency jitter) / (baseline). Without a
    configured rate the first half second of samples is held back to estimate it (``WARMUP_S``;
    it counts against the 1 s a crash may lose); with one it is held back too, to check it: a
    configured rate off by more than ``RATE_TOLERANCE`` from the measured one is replaced by
    the measurement (a wrong ``--rate`` spaced the samples wrongly until the windows caught up,
    and a 10x one put the first batch seconds before the run began), and :attr:`rate_note`
    says so.

Missing samples, in order of preference: a packet counter (wrap-around aware), the device time
step (``round(dt * rate) - 1``), and for the host clock a lateness above ``gap_threshold_s``
(default 0.25 s, or 5 sample intervals if longer): a gap shorter than that cannot be told
from receive jitter without a counter. A reconnect records the gap between the last sample
before and the first after; so does the first connection of a continued run (a restart, or a
start after ``kill -9``: ``last_t`` is finite), as a ``"restart"`` gap counted at the previous
segment's rate (``restart_rate_hz``), else the configured or estimated rate.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

#: column order of the value arrays handled here (the parser Sample fields)
COLS = ("gx", "gy", "gz", "ax", "ay", "az", "temp", "device_time", "counter")
DEV, CNT = 7, 8


class Timebase:
    """Timestamping state of one stream; see the module docstring.

    Parameters
    ----------
    nominal_rate_hz : float, optional
        The configured output rate (used until a better estimate exists, and to skip warm-up).
    device_time_wrap : float, optional
        Period after which the device time wraps, in s.
    counter_bits : int, optional
        Width of the packet counter.
    gap_threshold_s : float
        Host-clock lateness above which samples are declared missing.
    last_t : float
        Time of the last sample already stored (a continued run), so ``t`` stays increasing;
        when finite, the time from it to the first new sample is recorded as a ``"restart"`` gap.
    restart_rate_hz : float, optional
        The rate of the previous segment of a continued run, to count the samples missing in
        that gap (default: the nominal rate, else the rate estimated on this segment).
    """

    WINDOWS = 64
    MAX_WINDOW_S = 10.0
    #: without a configured rate, samples are held this long (s) to estimate it (refined later by
    #: the windows); held samples are not yet on disk, so this, the look-ahead, the batching and
    #: the recorder's flush interval together must stay under the 1 s loss bound of a crash
    WARMUP_S = 0.5
    #: a configured rate this far (relative) from the first measurement is not the device's (the
    #: half-second estimate from arrival times is good to a few % with 20 ms of USB batching;
    #: the mistakes this is for are 2x and 10x: 100 for 200 Hz, 200 for 2000)
    RATE_TOLERANCE = 0.25

    def __init__(self, *, nominal_rate_hz=None, device_time_wrap=None, counter_bits=None,
                 gap_threshold_s: float = 0.25, max_device_jump_s: float = 60.0,
                 last_t: float = -math.inf, lookahead_s: float = 0.2,
                 restart_rate_hz: float | None = None) -> None:
        self.nominal = float(nominal_rate_hz) if nominal_rate_hz else None
        self.rate = self.nominal
        self.wrap = device_time_wrap
        self.cmod = (1 << counter_bits) if counter_bits else None
        self.gap_threshold_s = float(gap_threshold_s)
        self.max_jump = float(max_device_jump_s)
        self.last_t = float(last_t)
        #: host-clock batches are held this long (s) so a lateness can be checked against what
        #: follows: a stalled sender that catches up is not a gap
        self.lookahead_s = float(lookahead_s)
        self.samples_missing = 0
        self.gaps: list[dict] = []  # new gap events, popped by the caller
        self._reconnected = False
        #: the first sample of this segment ends a gap that began at the stored ``last_t``
        self._restart = math.isfinite(self.last_t)
        self._restart_rate = float(restart_rate_hz) if restart_rate_hz and restart_rate_hz > 0 else None
        self._restart_wait = None  # (t0, t1, index in gaps): waiting for a rate to count it
        #: why the configured rate was replaced by the measured one (None while it was not)
        self.rate_note: str | None = None
        self._rate_checked = self.nominal is None
        self.new_connection(first=True)

    # ---------------------------------------------------------------------------------------
    def new_connection(self, *, first: bool = False) -> None:
        """Forget the anchors (the stream restarted); the rate estimate is kept.

        Call :meth:`release` first: held batches belong to the old connection."""
        if getattr(self, "_pending", None):
            raise RuntimeError("Timebase.new_connection with batches held: call release() first")
        # a device clock that kept running while the link was down is picked up again
        prev = getattr(self, "_prev_dev", None)
        self._cont = None if first or prev is None else (prev, self._last_h, self._anchor,
                                                          self._conn_first_dev, self._conn_k)
        self._last_h = getattr(self, "_last_h", None)
        self._mode = None  # "device" | "host"
        self._pending: list[tuple] = []
        self._carry_lost = 0
        self._prev_counter = None
        self._prev_dev_raw = None
        self._dev_offset = 0.0
        self._prev_dev = None
        self._anchor = 0.0
        self._conn_first_dev = None
        self._conn_k = 0  # samples (incl. missing) since the connection's first sample
        self._t_prev = None
        self._win: deque = deque(maxlen=self.WINDOWS)
        self._win_start = None
        self._win_best = None  # (de-trended receive time, k, h)
        self._win_rref = None
        self._win_minlat = np.inf
        self._lat_floor = 0.0
        self._conn_h0 = None
        self._reconnected = not first

    def tick(self, h: float):
        """Nothing arrived until ``h``: let out held batches older than the look-ahead."""
        if not self._pending or self.rate is None or not self._rate_checked:
            return np.empty((0, 9)), np.empty(0), np.empty(0)
        return self._drain_pending(h - self.lookahead_s)

    def release(self):
        """Timestamp whatever is still held (warm-up, look-ahead) at a disconnect or the end of
        a run, with the best rate available; same return as :meth:`process`."""
        if not self._pending:
            return np.empty((0, 9)), np.empty(0), np.empty(0)
        if not self._rate_checked and self._mode == "host":
            # too short a connection to judge the configured rate by: keep it for these samples
            # and check again on the next connection
            measured = self._estimate()
            if measured is not None:
                self._check_nominal(measured, "the arrival times")
            out = self._drain_pending(np.inf) if self.rate is not None else None
            if out is not None:
                return out
        if self.rate is None and not self._warm_up(force=True):
            self.rate = 100.0  # a single sample: any spacing will do
        return self._drain_pending(np.inf)

    def pop_gaps(self) -> list[dict]:
        g, self.gaps = self.gaps, []
        if self._restart_wait is not None:  # the gaps before it are gone: it goes first
            self._restart_wait = self._restart_wait[:2] + (0,)
        return g

    @property
    def rate_hz(self) -> float | None:
        return self.rate

    # ---------------------------------------------------------------------------------------
    def process(self, vals: np.ndarray, h: float):
        """Timestamp a batch ``vals`` (n, 9) received at ``h``.

        Returns ``(vals, t, h_each)`` for the samples ready now (possibly including held-back
        earlier batches, possibly empty).
        """
        extra = None
        lost = vals[:, CNT] == -2 if len(vals) else np.zeros(0, bool)
        if lost.any() or self._carry_lost:
            # frames that failed their checksum: samples missing at known places in the sequence
            real = np.flatnonzero(~lost)
            cum = np.cumsum(lost)
            if len(real):
                c = cum[real]
                extra = np.diff(np.concatenate(([0], c)))
                extra[0] += self._carry_lost
                self._carry_lost = int(cum[-1] - c[-1])
            else:
                self._carry_lost += int(cum[-1])
            vals = vals[real]
        if len(vals) == 0:
            return vals, np.empty(0), np.empty(0)
        if self._mode is None:
            self._mode = "device" if np.isfinite(vals[0, DEV]) else "host"
            self._conn_h0 = h
        self._last_h = h
        if self._mode == "device":
            t = self._device(vals, h)
            return vals, t, np.full(len(vals), h)
        self._pending.append((vals, h, extra))
        if not self._rate_checked:
            # a configured rate: hold the first half second too, and check it against the arrivals
            early = self._before_silence()
            measured = self._estimate()
            if measured is None:
                return early if early is not None else (vals[:0], np.empty(0), np.empty(0))
            self._check_nominal(measured, "the arrival times")
            later = self._drain_pending(h - self.lookahead_s)
            return later if early is None else tuple(np.concatenate([a, b]) for a, b in zip(early, later))
        if self.rate is None and not self._warm_up():
            return vals[:0], np.empty(0), np.empty(0)
        return self._drain_pending(h - self.lookahead_s)

    def _before_silence(self):
        """While the configured rate waits for its check: a silence among the held batches (a
        device that boots after the port opens, a stall) would make the arrivals' rate wrong;
        the batches before the last silence are timestamped with the configured rate, as they
        were before this check existed, and the measurement starts again after it. Returns
        those samples, or None."""
        h = np.array([p[1] for p in self._pending])
        if len(h) < 4:
            return None
        dh = np.diff(h)
        # a pause: five times the usual interval between reads, or 50 ms (samples are missing, or
        # the device was not sending; either way the arrivals around it do not give the rate)
        thr = max(5.0 * float(np.median(dh)), 0.05)
        cut = [i + 1 for i in np.flatnonzero(dh > thr)]
        if not cut:
            return None
        keep, self._pending = self._pending[cut[-1]:], self._pending[:cut[-1]]
        out = self._drain_pending(np.inf)
        self._pending = keep + self._pending  # a look-ahead batch the drain left, if any
        return out

    def _check_nominal(self, measured: float, how: str) -> None:
        """Keep the configured rate if ``measured`` agrees with it, else take the measurement."""
        self._rate_checked = True
        if measured > 0 and abs(measured / self.nominal - 1.0) > self.RATE_TOLERANCE:
            self.rate_note = (f"the configured rate {self.nominal:g} Hz is not the device's: {measured:.4g} Hz from "
                              f"{how}; using the measured rate")
            self.rate = float(measured)
            self.nominal = float(measured)  # for the gaps counted at the nominal rate too (restarts)

    def _drain_pending(self, until: float):
        """Timestamp the held batches received up to ``until``, each with the later ones as
        look-ahead (a lateness that the following batches make up was a stall, not a gap)."""
        out_v, out_t, out_h = [], [], []
        while self._pending and self._pending[0][1] <= until:
            v, hh, ex = self._pending.pop(0)
            out_v.append(v)
            out_t.append(self._host(v, hh, ex, self._pending))
            out_h.append(np.full(len(v), hh))
        if not out_v:
            return np.empty((0, 9)), np.empty(0), np.empty(0)
        if len(out_v) == 1:
            return out_v[0], out_t[0], out_h[0]
        return np.concatenate(out_v), np.concatenate(out_t), np.concatenate(out_h)

    # -- helpers ------------------------------------------------------------------------------
    def _counter_steps(self, vals: np.ndarray) -> np.ndarray | None:
        """Per-sample index steps from the packet counter (1 = no sample missing)."""
        c = vals[:, CNT]
        if self.cmod is None or c[0] < 0:
            return None
        c = c.astype(np.int64)
        prev = self._prev_counter
        ext = np.concatenate(([c[0] - 1 if prev is None else prev], c))
        d = np.mod(np.diff(ext), self.cmod)
        d[d == 0] = 1  # a repeated counter: treat as the next sample rather than going back
        self._prev_counter = int(c[-1])
        return d

    def _record_gap(self, t0: float, t1: float, missing: int, reason: str) -> None:
        if missing <= 0:
            return
        self.samples_missing += int(missing)
        self.gaps.append({"t_start": float(t0), "t_stop": float(t1), "samples_missing": int(missing),
                          "reason": reason})

    def _reconnect_gap(self, t_first: float) -> None:
        """The first sample of a connection is at ``t_first``: the gap since the last sample
        before (a reconnect, or a restart of the recorder on a continued run)."""
        restart, self._restart = self._restart, False
        reconnected, self._reconnected = self._reconnected, False
        if not math.isfinite(self.last_t) or not (restart or reconnected):
            return
        if restart:
            rate = self._restart_rate or self.nominal or self.rate
            if not rate:  # a device clock without a configured rate: counted once estimated
                self._restart_wait = (self.last_t, float(t_first), len(self.gaps))
                return
            self._record_gap(self.last_t, t_first, int(round((t_first - self.last_t) * rate)) - 1, "restart")
        elif self.rate:
            missing = int(round((t_first - self.last_t) * self.rate)) - 1
            self._record_gap(self.last_t, t_first, missing, "reconnect")

    def _restart_gap_late(self) -> None:
        """Count a restart gap left waiting for the rate, now that it is estimated."""
        if self._restart_wait is None or not self.rate:
            return
        t0, t1, at = self._restart_wait
        self._restart_wait = None
        n = len(self.gaps)
        self._record_gap(t0, t1, int(round((t1 - t0) * self.rate)) - 1, "restart")
        if len(self.gaps) > n and at < n:  # keep the gaps in time order
            self.gaps.insert(at, self.gaps.pop())

    # -- device clock ---------------------------------------------------------------------------
    def _unwrap(self, vals: np.ndarray) -> np.ndarray:
        raw = vals[:, DEV].astype(np.float64)
        ok = np.isfinite(raw)
        if not ok.all():  # a frame without its time inside a device-clock stream: interpolate
            idx = np.arange(len(raw))
            if ok.any():
                raw = np.interp(idx, idx[ok], raw[ok])
            else:
                base = self._prev_dev_raw if self._prev_dev_raw is not None else 0.0
                raw = base + (idx + 1) / (self.rate or 100.0)
        if not self.wrap:
            self._prev_dev_raw = float(raw[-1])
            return raw
        prev = raw[0] if self._prev_dev_raw is None else self._prev_dev_raw
        d = np.diff(np.concatenate(([prev], raw)))
        jumps = np.cumsum(np.where(d < -self.wrap / 2, self.wrap, 0.0))
        dev = raw + self._dev_offset + jumps
        self._dev_offset += float(jumps[-1])
        self._prev_dev_raw = float(raw[-1])
        return dev

    def _device(self, vals: np.ndarray, h: float) -> np.ndarray:
        dev = self._unwrap(vals)
        if not self._rate_checked and len(dev) >= 2:
            # a configured rate against the device's own sample spacing, before it counts a gap
            d = np.diff(dev)
            d = d[(d > 0) & (d <= self.max_jump)]
            if len(d):
                self._check_nominal(1.0 / float(np.median(d)), "the device's sample times")
        steps = self._counter_steps(vals)
        n = len(dev)
        t = np.empty(n)
        prev = self._prev_dev
        cont = False
        if prev is None and self._cont is not None:
            last_dev, last_h, anchor, first_dev, conn_k = self._cont
            self._cont = None
            if 0 < dev[0] - last_dev <= (h - last_h) + 2.0:  # device time advanced with host time
                prev, self._prev_dev, self._anchor, cont = last_dev, last_dev, anchor, True
                self._conn_first_dev, self._conn_k = first_dev, conn_k
                self._reconnected = False
                if steps is not None:  # the counter may have wrapped while away: trust the clock
                    steps[0] = max(1, int(round((dev[0] - last_dev) * (self.rate or 1.0))))
        dd = np.diff(np.concatenate(([dev[0] if prev is None else prev], dev)))
        breaks = [0] if prev is None else []
        breaks += [int(i) for i in np.flatnonzero((dd <= 0) | (dd > self.max_jump))
                   if (i or prev is not None) and not (cont and i == 0)]
        bounds = sorted(set(breaks)) + [n]
        if bounds[0] != 0:
            bounds.insert(0, 0)
        for j in range(len(bounds) - 1):
            a, b = bounds[j], bounds[j + 1]
            if a in breaks:  # a new stretch of device time: anchor it
                if a == 0 and prev is None:
                    anchor = h - dev[b - 1]
                    reason = "reconnect"
                else:
                    anchor = -math.inf
                    reason = "device_reset"
                r = self.rate or 1000.0
                if math.isfinite(self.last_t):
                    anchor = max(anchor, self.last_t + 1.0 / r - dev[a])
                t0 = anchor + dev[a]
                if reason == "reconnect":
                    self._reconnect_gap(t0)
                elif math.isfinite(self.last_t) and self.rate:
                    # the device restarted its clock: the gap is unknown, count nothing but note it
                    self.gaps.append({"t_start": self.last_t, "t_stop": float(t0), "samples_missing": 0,
                                      "reason": reason})
                self._anchor = anchor
                self._conn_first_dev = dev[a]
                self._conn_k = 0
                self._prev_counter = None if steps is None else self._prev_counter
                seg_dd, seg_steps = dd[a + 1:b], None if steps is None else steps[a + 1:b]
                seg_dev = dev[a + 1:b]
            else:
                seg_dd, seg_steps, seg_dev = dd[a:b], None if steps is None else steps[a:b], dev[a:b]
            self._device_missing(seg_dev, seg_dd, seg_steps)
            t[a:b] = self._anchor + dev[a:b]
            self._prev_dev = float(dev[b - 1])
            self.last_t = float(t[b - 1])
        span = self._prev_dev - self._conn_first_dev
        if span >= 1.0 and self._conn_k >= 10:
            self.rate = self._conn_k / span
        self._restart_gap_late()
        return t

    def _device_missing(self, dev, dd, steps) -> None:
        """Count the samples missing before each of ``dev`` (steps ``dd`` from the previous)."""
        if len(dd) == 0:
            return
        if self.rate is None:
            pos = dd[dd > 0]
            if len(pos):
                self.rate = 1.0 / float(np.median(pos))
        if steps is not None:
            miss = steps - 1
            reason = "counter"
        elif self.rate:
            miss = np.maximum(np.rint(dd * self.rate).astype(np.int64) - 1, 0)
            reason = "device_time"
        else:
            miss = np.zeros(len(dd), dtype=np.int64)
            reason = ""
        for i in np.flatnonzero(miss > 0):
            self._record_gap(self._anchor + dev[i] - dd[i], self._anchor + dev[i], int(miss[i]), reason)
        self._conn_k += int(len(dd) + miss.sum())

    # -- host clock -----------------------------------------------------------------------------
    def _warm_up(self, force: bool = False) -> bool:
        """Set the rate from the held-back batches (:meth:`_estimate`); True once it is known."""
        r = self._estimate(force)
        if r is not None:
            self.rate = r
        return self.rate is not None

    def _estimate(self, force: bool = False) -> float | None:
        """The rate the held-back batches give (None while they are too few; ``force``: from
        whatever there is)."""
        n = np.array([len(p[0]) + (0 if p[2] is None else int(p[2].sum())) for p in self._pending])
        h = np.array([p[1] for p in self._pending])
        k = np.cumsum(n) - 1  # index of each batch's last sample
        span = h[-1] - h[0]
        if span >= self.WARMUP_S and k[-1] - k[0] >= 10:
            r0 = (k[-1] - k[0]) / span
            # refine on the lower envelope: the least-late batch of each half
            late = h - k / r0
            mid = h[0] + span / 2
            a = np.flatnonzero(h < mid)
            b = np.flatnonzero(h >= mid)
            ia, ib = a[np.argmin(late[a])], b[np.argmin(late[b])]
            r1 = (k[ib] - k[ia]) / (h[ib] - h[ia]) if h[ib] - h[ia] >= 0.5 * self.WARMUP_S else r0
            return float(r1 if 0.5 < r1 / r0 < 2.0 else r0)
        if (span >= self.WARMUP_S or force) and span > 0 and k[-1] - k[0] >= 1:
            return float((k[-1] - k[0]) / span)
        if force and k[-1] >= 1 and span > 0:
            return float(k[-1] / span)
        return None

    def _host(self, vals: np.ndarray, h: float, extra=None, ahead=()) -> np.ndarray:
        r = self.rate
        n = len(vals)
        nudge = 0.0
        steps = self._counter_steps(vals)
        counted = extra  # checksum placeholders: counted in samples_missing here, not as gaps
        if steps is None:
            steps = np.ones(n, dtype=np.int64)
            if extra is not None:  # checksum failures: one sample missing each
                steps = steps + extra
                self.samples_missing += int(extra.sum())
                if self._t_prev is None:
                    self.samples_missing -= int(extra[0])
                    extra = None
        if self._t_prev is None:
            # first batch of a connection: its last sample lands at h
            off = np.cumsum(steps) - steps[0]
            t = h - (off[-1] - off) / r
            if t[0] <= self.last_t:
                t += self.last_t + 0.25 / r - t[0]
            self._reconnect_gap(float(t[0]))
            # samples missing inside this first batch (a counter that skips): after the gap above
            gaps = steps - 1 if counted is None else steps - 1 - counted
            for i in np.flatnonzero(gaps[1:] > 0) + 1:
                self._record_gap(t[i - 1], t[i], int(gaps[i]), "counter" if self.cmod is not None else "host_time")
            self._conn_k = int(off[-1])
            self._start_window(h)
        else:
            # missing samples per the counter (already in steps), then by lateness
            off = np.cumsum(steps)
            t = self._t_prev + off / r
            lat = h - t[-1]
            thr = max(self.gap_threshold_s, 5.0 / r)
            if lat > thr and self.cmod is None and not self._made_up(t[-1], ahead, thr):
                # measured from the recent lateness floor (the line may lag the envelope a little)
                late_n = int(round((lat - max(0.0, self._lat_floor)) * r))
                steps[0] += late_n
                t += late_n / r
                lat = h - t[-1]
            elif lat > thr and self.cmod is not None:  # counter wrapped during a long silence
                late_n = int(round(lat * r / self.cmod)) * self.cmod
                if late_n:
                    steps[0] += late_n
                    t += late_n / r
                    lat = h - t[-1]
            if lat < 0:  # the line is ahead of reality: pull it back, keeping t increasing
                shift = max(lat, self._t_prev + 0.25 / r - t[0])
                t += shift
                lat -= shift
            self._conn_k += int(steps.sum())
            nudge = self._window(lat, h)
            gaps = steps - 1 if extra is None else steps - 1 - extra
            for i in np.flatnonzero(gaps > 0):
                t0 = t[i - 1] if i else self._t_prev
                self._record_gap(t0, t[i], int(gaps[i]), "counter" if self.cmod is not None else "host_time")
        self._t_prev = float(t[-1])
        self.last_t = self._t_prev
        if nudge:
            self._t_prev += nudge  # the next sample starts a little later: still increasing
        return t

    def _made_up(self, t_last: float, ahead, thr: float) -> bool:
        """True if a later batch arrives no longer late: the sender stalled, then caught up."""
        k = 0
        for v, hh, ex in ahead:
            k += len(v) + (0 if ex is None else int(ex.sum()))
            if hh - (t_last + k / self.rate) < 0.5 * thr:
                return True
        return False

    def _start_window(self, h: float) -> None:
        self._win_start = h
        self._win_rref = self.rate
        self._win_best = (h - self._conn_k / self.rate, self._conn_k, h)
        self._win_minlat = np.inf

    def _window(self, lat: float, h: float) -> float:
        """Track the window's envelope point and least lateness; at its end refine the rate.

        Returns how far to move the line forward (half the window's least lateness when the
        whole window lagged it)."""
        k = self._conn_k
        e = h - k / self._win_rref  # de-trended receive time: its minimum is the envelope point
        if e < self._win_best[0]:
            self._win_best = (e, k, h)
        self._win_minlat = min(self._win_minlat, lat)
        elapsed = h - self._conn_h0
        length = min(self.MAX_WINDOW_S, max(1.0, elapsed / 8.0))
        if h - self._win_start < length:
            return 0.0
        _, kb, hb = self._win_best
        floor = self._win_minlat
        self._lat_floor = floor
        self._win.append((kb, hb))
        if len(self._win) >= 2:
            k0, h0 = self._win[0]
            if hb - h0 >= 2.0 and kb > k0:
                self.rate = (kb - k0) / (hb - h0)
        self._start_window(h)
        return 0.5 * floor if floor > 0 else 0.0
