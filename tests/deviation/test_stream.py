"""The chunked overlapping ADEV (analysis/deviation/stream.py, issue #23) against the batch engine:
the same deviations and intervals within 1e-12 relative, the same term counts, identified noise
and EDFs exactly, on every noise type and chunking; the phase it spools bit for bit the batch
phase; and memory that does not grow with the series."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from imunoise.analysis import oadev
from imunoise.analysis.deviation.stream import PhaseSpool, _means, _phase, stream_oadev

RATE = 100.0


def source(y, rows):
    def gen():
        for a in range(0, len(y), rows):
            yield y[a:a + rows]
    return gen


def series(kind: str, n: int, k: int, seed: int) -> np.ndarray:
    """Rate samples (n, k) of one power-law noise, on a large offset (9.8: the accelerometer's)."""
    rng = np.random.default_rng(seed)
    e = rng.standard_normal((n + 1, k))
    if kind == "white_fm":
        y = 1e-3 * e[:n]
    elif kind == "random_walk":
        y = np.cumsum(1e-5 * e[:n], axis=0)
    elif kind == "white_pm":  # white phase: quantisation-like, R(n) decides at the longest taus
        y = np.diff(1e-4 * e, axis=0) * RATE
    elif kind == "flicker_fm":
        from imunoise.analysis.simulate.noise import flicker
        y = np.column_stack([flicker(n, RATE, 1e-4, rng) for _ in range(k)])
    else:  # a mix: white, random walk and a ramp
        y = 1e-3 * e[:n] + np.cumsum(1e-6 * rng.standard_normal((n, k)), axis=0) + 1e-9 * np.arange(n)[:, None]
    return y + np.linspace(0.01, 9.8, k)


def same(got, ref):
    for f in ("dev", "lo", "hi"):
        a, b = getattr(got, f), getattr(ref, f)
        assert a.shape == b.shape
        assert np.max(np.abs(a / b - 1.0)) < 1e-12, (f, np.max(np.abs(a / b - 1.0)))
    for f in ("m", "n", "alpha", "edf"):
        assert np.array_equal(getattr(got, f), getattr(ref, f)), f
    assert np.array_equal(np.asarray(got.mean), np.asarray(ref.mean))
    assert np.array_equal(got.tau, ref.tau)


@pytest.mark.parametrize("kind", ["white_fm", "random_walk", "white_pm", "flicker_fm", "mix"])
@pytest.mark.parametrize("k", [1, 3])
def test_equals_the_batch_engine(kind, k):
    n = 120_000
    y = series(kind, n, k, seed=sum(map(ord, kind)) + k)
    data = y[:, 0] if k == 1 else y
    ref = oadev(data, RATE, "freq", "octave")
    got = stream_oadev(source(data, 7_777), RATE, "octave", window=1 << 14)
    same(got, ref)


@pytest.mark.parametrize("taus", ["all", "decade", [0.05, 1.0, 7.3, 300.0]])
def test_equals_the_batch_engine_on_other_taus(taus):
    y = series("mix", 40_000, 2, seed=3)
    same(stream_oadev(source(y, 1000), RATE, taus, window=1 << 14), oadev(y, RATE, "freq", taus))


def test_short_series_and_one_chunk():
    """A series too short for any factor to have enough averages (identify_many's fallback) and
    one given as a single chunk of odd length."""
    for n in (20, 61, 333):
        y = series("white_pm", n, 2, seed=n)
        same(stream_oadev(source(y, 13), RATE, "octave", window=1 << 14), oadev(y, RATE, "freq", "octave"))
    y = series("random_walk", 50_001, 1, seed=9)[:, 0]
    same(stream_oadev(lambda: [y], RATE, window=1 << 14), oadev(y, RATE, "freq"))


def test_long_factors_from_three_windows():
    """Past 2^19 (order m beyond the fused kernel's span) the sums come from three windows side by
    side: a series long enough to have such factors, read in windows smaller than them."""
    y = series("mix", 2_200_000, 1, seed=5)[:, 0]
    ref = oadev(y, RATE, "freq", "octave")
    assert ref.m.max() > 1 << 19
    same(stream_oadev(source(y, 100_000), RATE, "octave", window=1 << 16), ref)


def test_the_spooled_phase_is_the_batch_phase_bit_for_bit(tmp_path):
    from imunoise.analysis.deviation import kernels

    y = series("mix", 100_001, 3, seed=2)
    n, k, means, _ = _means(source(y, 999), 64)
    np.testing.assert_array_equal(means, kernels.freq_means(y))
    with PhaseSpool(k, tmp_path) as sp:
        _phase(source(y, 999), k, means, RATE, sp, 64)
        for c in range(k):  # the batch integration on one thread (several restart at their pieces)
            x = np.empty(len(y) + 1)
            kernels.channel_phase(y[:, c], means[c], RATE, 1, x)
            np.testing.assert_array_equal(sp.read(c, 0, len(sp)), x)
    assert not any(tmp_path.iterdir())  # the spool is gone


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="NaN"):
        stream_oadev(lambda: [np.array([1.0, np.nan, 2.0, 3.0])], RATE)
    with pytest.raises(ValueError, match="no samples"):
        stream_oadev(lambda: [], RATE)
    with pytest.raises(ValueError, match="channels"):
        stream_oadev(lambda: [np.zeros((100, 2)), np.zeros((100, 3))], RATE)


_RSS = r"""
import json, resource, sys
import numpy as np
from imunoise.analysis.deviation.stream import stream_oadev
n, rows = int(sys.argv[1]), 1 << 16
def gen():  # generated chunk by chunk: the series never exists whole
    for a in range(0, n, rows):
        r = np.random.default_rng(a)
        yield 1e-3 * r.standard_normal((min(rows, n - a), 2)) + 9.8
stream_oadev(lambda: [np.zeros((1000, 2))], 100.0)  # imports and kernels loaded
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
res = stream_oadev(gen, 100.0, window=1 << 18)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"base_kib": base, "peak_kib": peak, "taus": len(res.m)}))
"""


def test_memory_does_not_grow_with_the_series():
    """Peak RSS over the start-up's: the same for 1e6 and 8e6 samples x 2 channels (16 and 128 MB
    of samples, the longer one's phase 128 MB on disk), and far below the series' size."""
    out = {}
    for n in (1_000_000, 8_000_000):
        p = subprocess.run([sys.executable, "-c", _RSS, str(n)], capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr
        out[n] = json.loads(p.stdout)
    grow = {n: (v["peak_kib"] - v["base_kib"]) / 1024 for n, v in out.items()}
    assert grow[8_000_000] < 40, grow  # MiB: windows and chunks, not the series (128 MB)
    assert grow[8_000_000] - grow[1_000_000] < 15, grow
