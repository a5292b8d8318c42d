"""analysis.live: the incremental overlapping ADEV of a growing recording equals the batch engine
on the samples so far (values, n, alpha, EDF, intervals), whatever the block sizes, over seeds and
noise mixes; the terms of its live document are those a finished analysis fits."""

from __future__ import annotations

import numpy as np
import pytest

from imunoise.analysis import oadev
from imunoise.analysis.live import LiveOADEV, MemoryPhase, live_document


def _signal(seed: int, n: int, rate: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    white = rng.standard_normal((n, 3)) * np.array([1e-3, 3e-2, 5e-4]) * np.sqrt(rate)
    walk = np.cumsum(rng.standard_normal((n, 3)), axis=0) * np.array([2e-6, 1e-4, 0.0]) / np.sqrt(rate)
    quant = np.round(rng.standard_normal((n, 3)) * 4) * np.array([0.0, 0.0, 1e-4])  # a quantised channel
    bias = np.array([0.01, 9.81, -0.2])
    return bias + white + walk + quant


@pytest.mark.parametrize("seed", range(6))
def test_equals_the_batch_engine_at_every_refresh(seed):
    rate = 100.0 + 50 * seed
    y = _signal(seed, 40_000, rate)
    rng = np.random.default_rng(100 + seed)
    live = LiveOADEV(rate, ["gx", "az", "gz"], store=MemoryPhase(3, capacity=64))  # grows many times
    pos = 0
    while pos < len(y):
        step = int(rng.integers(1, 9000))
        live.push(y[pos:pos + step])
        pos = min(len(y), pos + step)
        if pos < 8:
            continue
        r, b = live.result(), oadev(y[:pos], rate, "freq", "octave")
        np.testing.assert_array_equal(r.m, b.m)
        np.testing.assert_array_equal(r.n, b.n)
        np.testing.assert_allclose(r.dev, b.dev, rtol=1e-9)
        np.testing.assert_array_equal(r.alpha, b.alpha)
        np.testing.assert_allclose(r.edf, b.edf, rtol=1e-12)
        np.testing.assert_allclose(r.lo, b.lo, rtol=1e-9)
        np.testing.assert_allclose(r.hi, b.hi, rtol=1e-9)
        np.testing.assert_allclose(r.mean, b.mean, rtol=1e-12)
    assert live.samples == len(y)


def test_terms_are_the_finished_analysis_terms():
    from imunoise.analysis.pipeline import analyze
    from imunoise.analysis.types import Recording

    rate, n = 200.0, 60_000
    y = _signal(7, n, rate)
    live = LiveOADEV(rate, ["gx", "az", "gz"])
    for a in range(0, n, 7000):
        live.push(y[a:a + 7000])
    doc = live_document(live)
    t = np.arange(n) / rate
    full = analyze(Recording(t=t, data=y.copy(), channels=("gx", "az", "gz"), source="mem"))
    for ch in ("gx", "az", "gz"):
        ours, theirs = doc["channels"][ch], full["channels"][ch]
        np.testing.assert_allclose(ours["adev"], theirs["adev"], rtol=1e-9)
        for T in ("N", "B", "K"):
            a, b = ours["terms"][T], theirs["terms"][T]
            assert a["status"] == b["status"], (ch, T, a, b)
            for k in ("value", "lo", "hi"):
                if b[k] is None:
                    assert a[k] is None
                else:
                    assert a[k] == pytest.approx(b[k], rel=1e-6), (ch, T, k)
    assert doc["samples"] == n and doc["duration_s"] == pytest.approx(n / rate)


def test_bad_input():
    live = LiveOADEV(100.0, ["gx"])
    with pytest.raises(ValueError, match="shape"):
        live.push(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="NaN"):
        live.push(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="no valid tau"):
        live.result()
    with pytest.raises(ValueError, match="rate"):
        LiveOADEV(0.0, ["gx"])


def test_a_refresh_allocates_nothing_of_the_runs_size():
    """The noise identification reads the stored phase window by window (stream.identify_oadev):
    a refresh of 8e6 samples a channel (64 MB of phase each) allocates a window and its indices
    (8 MiB each), not a detrended copy of the phase; its alphas are still the batch engine's."""
    import tracemalloc

    rate = 200.0
    y = _signal(3, 8_000_000, rate)[:, :2]
    live = LiveOADEV(rate, ["gx", "az"])
    live.push(y)
    live.result()  # kernels compiled, caches warm
    tracemalloc.start()
    r = live.result()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 20e6, peak  # two 8 MiB buffers and small arrays; the phase is 64 MB a channel
    np.testing.assert_array_equal(r.alpha, oadev(y, rate, "freq", "octave").alpha)
