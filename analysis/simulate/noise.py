"""Stochastic IMU error terms with the Allan variance of IEEE Std 952.

The model (IEEE Std 952-1997, Annex C; two-sided PSD conventions), for rate samples y::

    sigma^2(tau) = 3 Q^2 / tau^2 + N^2 / tau + (2 ln 2 / pi) B^2 + K^2 tau / 3 + R^2 tau^2 / 2

- ``Q`` quantization noise (gyro: rad, accel: m/s): white *phase* noise of the integrated signal
  (angle or velocity), std ``Q``; the rate is its first difference times the sample rate.
- ``N`` white rate noise density, the angle / velocity random walk coefficient
  (rad/s/sqrt(Hz), m/s^2/sqrt(Hz); Kalibr's ``noise_density``).
- ``B`` bias instability (rad/s, m/s^2): flicker (1/f) rate noise, two-sided PSD
  ``B^2 / (2 pi f)``, whose Allan deviation is the flat floor ``sqrt(2 ln 2 / pi) B = 0.664 B``.
- ``K`` rate / acceleration random walk (rad/s^2/sqrt(Hz), m/s^3/sqrt(Hz); Kalibr's ``random_walk``).
- ``R`` rate ramp (rad/s^2, m/s^3): a deterministic slope ``R`` (a ramp ``y = R t`` has
  ``sigma^2 = R^2 tau^2 / 2`` exactly, IEEE 952 Annex C.6).

Every term is generated as the *interval average* of a continuous-time process over each sample
period ``tau0 = 1/rate_hz``, which is what an integrating sensor reports. Averages of averages are
averages, so the Allan variance of the samples at ``tau = m tau0`` equals the continuous-time value
above for every ``m >= 1``, not only asymptotically:

- white noise: independent samples of variance ``N^2 rate_hz``;
- quantization: ``y_k = (x_{k+1} - x_k) / tau0`` with ``x`` white of std ``Q`` (so
  ``sigma^2 = 3 Q^2 / tau^2``, exact for every m);
- rate random walk: the increments of interval means of a Brownian motion are exactly an MA(1)
  process (:func:`rate_random_walk`);
- flicker: a tapered Kasdin-Walter filter with an interval-average correction (:func:`flicker`).

Speed: everything is O(n) except flicker, which costs one single-precision inverse FFT of length
about ``2 n`` per channel plus one forward FFT for the filter, shared by all channels of a
recording (:class:`FlickerFilter`). Memory: about 32 bytes per sample for a flicker channel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft as sfft
from scipy import special

__all__ = [
    "noise",
    "white",
    "quantization",
    "flicker",
    "rate_random_walk",
    "rate_ramp",
    "avar_model",
    "FlickerFilter",
    "quantize",
]

#: Allan variance of flicker rate noise per B^2 (IEEE 952 C.4): 2 ln 2 / pi; sqrt is 0.664.
FLICKER_AVAR = 2.0 * np.log(2.0) / np.pi


def _rng(rng) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def _check(n: int, rate_hz: float) -> tuple[int, float]:
    n = int(n)
    if n < 0:
        raise ValueError(f"n must be >= 0 samples, got {n}")
    rate_hz = float(rate_hz)
    if not (rate_hz > 0 and np.isfinite(rate_hz)):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
    return n, rate_hz


def _coef(name: str, v, n: int | None = None):
    """A term's coefficient: a float, or (temperature-dependent terms) one value per sample."""
    if np.ndim(v):
        a = np.asarray(v, dtype=np.float64)
        if n is not None and a.shape != (n,):
            raise ValueError(f"noise term {name} given per sample has {a.shape} values for {n} samples")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"noise term {name} must be finite")
        return a
    v = float(v)
    if not np.isfinite(v):
        raise ValueError(f"noise term {name} must be finite, got {v!r}")
    return v


def _on(v) -> bool:
    return bool(np.any(v != 0))


def avar_model(tau, Q=0.0, N=0.0, B=0.0, K=0.0, R=0.0) -> np.ndarray:
    """The IEEE Std 952 Allan variance model (Annex C, Eq. C.6-C.11 summed).

    ``sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2``.

    Parameters
    ----------
    tau : array_like
        Averaging times, s.
    Q, N, B, K, R : float
        Noise terms in SI units (see the module docstring).

    Returns
    -------
    ndarray
        Allan variance, (unit of the rate)^2, same shape as ``tau``.
    """
    tau = np.asarray(tau, dtype=np.float64)
    return (
        3.0 * Q**2 / tau**2
        + N**2 / tau
        + FLICKER_AVAR * B**2
        + K**2 * tau / 3.0
        + R**2 * tau**2 / 2.0
    )


def white(n: int, rate_hz: float, N: float, rng=None) -> np.ndarray:
    """White rate noise of density ``N`` (units/sqrt(Hz)): per-sample std ``N sqrt(rate_hz)``.

    Allan variance ``N^2 / tau`` exactly at every ``tau = m / rate_hz`` (IEEE 952 C.2). ``N`` may
    be one value per sample (a density that follows the temperature): each sample then has its own.
    """
    n, rate_hz = _check(n, rate_hz)
    return _coef("N", N, n) * np.sqrt(rate_hz) * _rng(rng).standard_normal(n)


def quantization(n: int, rate_hz: float, Q: float, rng=None) -> np.ndarray:
    """Angle (velocity) quantization noise of coefficient ``Q`` (rad, m/s), as rate samples.

    IEEE 952 C.1 models quantization as white noise on the *integrated* signal, so the phase
    (angle) ``x`` is white with std ``Q`` and the rate is ``y_k = (x_{k+1} - x_k) rate_hz``. Then
    ``sigma^2(tau) = 3 Q^2 / tau^2`` exactly for every ``m >= 1``: the difference of two
    adjacent m-averages is ``(x_{k+2m} - 2 x_{k+m} + x_k) / tau`` with variance ``6 Q^2 / tau^2``.
    A uniform angle quantizer of step ``q`` has ``Q = q / sqrt(12)``.

    This is not a rounding of rate samples; for that see :func:`imunoise.analysis.simulate.quantize`.
    ``Q`` per sample (n values) scales the phase sample that ends each rate sample (the first
    phase sample takes the first value).
    """
    n, rate_hz = _check(n, rate_hz)
    Q = _coef("Q", Q, n)
    if np.ndim(Q):
        Q = np.r_[Q[:1], Q]
    x = Q * _rng(rng).standard_normal(n + 1)
    y = np.diff(x)
    y *= rate_hz
    return y


def rate_random_walk(n: int, rate_hz: float, K: float, rng=None) -> np.ndarray:
    """Rate random walk of coefficient ``K`` (units/s/sqrt(Hz)), as interval averages.

    The continuous process is a Brownian motion W with ``E[dW^2] = K^2 dt`` (two-sided PSD
    ``K^2 / (2 pi f)^2``, IEEE 952 C.5); the sample ``y_k`` is its mean over
    ``[k tau0, (k+1) tau0]``. The increments ``d_k = y_k - y_{k-1}`` are then exactly a stationary
    Gaussian MA(1) process (the triangle kernel of two adjacent interval means): variance
    ``2/3 K^2 tau0``, lag-1 covariance ``K^2 tau0 / 6``, none beyond; so
    ``d_k = K sqrt(tau0) (a e_k + b e_{k-1})`` with ``a, b = (1 +- 1/sqrt(3)) / 2``. The Allan
    variance is ``K^2 tau / 3`` for every m (a plain cumulative sum of white noise would add
    ``K^2 tau0^2 / (6 tau)``: 50 % too much at m = 1). The first sample is drawn
    ``N(0, K^2 tau0 / 3)`` (W near 0 at the start). Costs n + 1 normals.

    ``K`` per sample (n values): each increment ``d_k`` is scaled by its own ``K_k`` before the sum,
    so the walk's local Allan variance follows ``K_k^2 tau / 3`` without a jump in level where K
    changes (scaling the walk itself would add one).
    """
    n, rate_hz = _check(n, rate_hz)
    K = _coef("K", K, n)
    if n == 0:
        return np.zeros(0)
    e = _rng(rng).standard_normal(n + 1)
    a, b = (1.0 + 1.0 / np.sqrt(3.0)) / 2.0, (1.0 - 1.0 / np.sqrt(3.0)) / 2.0
    y = np.empty(n)
    y[0] = e[n] * np.sqrt(1.0 / 3.0)
    per_sample = np.ndim(K) > 0
    if per_sample:
        y[0] *= K[0]
    if n > 1:
        d = e[1:n] * a
        d += e[: n - 1] * b
        if per_sample:
            d *= K[1:]
        np.cumsum(d, out=y[1:])
        y[1:] += y[0]
    y *= np.sqrt(1.0 / rate_hz) * (1.0 if per_sample else K)
    return y


def rate_ramp(n: int, rate_hz: float, R: float, t0: float = 0.0) -> np.ndarray:
    """A deterministic rate ramp of slope ``R`` (units/s), as interval averages.

    ``y_k = R (t0 + (k + 1/2) tau0)``, the mean of ``R t`` over each sample period; its Allan
    variance is ``R^2 tau^2 / 2`` exactly (IEEE 952 C.6: adjacent averages differ by ``R tau``).
    ``R`` per sample (n values): the rate is the integral of the slope, ``y_k = R_0 t0 + tau0
    (sum_{i<k} R_i + R_k / 2)``.
    """
    n, rate_hz = _check(n, rate_hz)
    R = _coef("R", R, n)
    if np.ndim(R):
        if n == 0:
            return np.zeros(0)
        y = np.cumsum(R) - 0.5 * R
        y /= rate_hz
        y += R[0] * t0
        return y
    return R * (t0 + (np.arange(n, dtype=np.float64) + 0.5) / rate_hz)


def _averaged_over_kasdin(u: np.ndarray) -> np.ndarray:
    """Spectrum ratio (interval-averaged continuous 1/f) / (Kasdin-Walter discrete 1/f).

    ``u`` is frequency in cycles per sample, 0 <= u <= 1/2. With ``S_c(f) = B^2 / (2 pi |f|)`` the
    interval averages over ``tau0`` have the aliased spectrum
    ``S_d(u) = B^2 tau0 / (2 pi) * sin^2(pi u) / pi^2 * sum_k |u + k|^-3``
    (the sum is ``zeta(3, u) + zeta(3, 1 - u)``, Hurwitz zeta); the Kasdin & Walter (1992)
    fractional difference of order 1/2 has ``S_K(u) = B^2 tau0 |2 sin(pi u)|^-1``.
    The ratio is analytic, even and 1-periodic, equal to 1 at u = 0 and about 0.543 at u = 1/2,
    so the correcting filter is short.
    """
    u = np.asarray(u, dtype=np.float64)
    r = np.ones_like(u)
    nz = u > 0
    un = u[nz]
    s = np.sin(np.pi * un)
    r[nz] = s**3 * (special.zeta(3.0, un) + special.zeta(3.0, 1.0 - un)) / np.pi**3
    return r


def _correction(m: int, L: int) -> np.ndarray:
    """``sqrt(r(k / L))`` for k < m; r is smooth, so it is evaluated on at most 2^16 + 1 points and
    interpolated linearly (error below 1e-9 relative; the Hurwitz zeta is slow)."""
    u = np.arange(m, dtype=np.float64) / L
    if m <= 65537:
        return np.sqrt(_averaged_over_kasdin(u))
    grid = np.linspace(0.0, u[-1], 65537)
    return np.interp(u, grid, np.sqrt(_averaged_over_kasdin(grid)))


#: guard samples beyond 2 n so that the short two-sided correction filter never wraps around
_GUARD = 256


@dataclass
class FlickerFilter:
    """Frequency response of the flicker generator for ``n`` samples (shareable between channels).

    ``G = FFT_L(h) * sqrt(r(u))``: ``h_k = c_k (1 - k/n)``, ``k < n``, where ``c_k`` are the
    Kasdin & Walter (1992, Eq. 115-116) coefficients of ``(1 - z^-1)^(-1/2)``
    (``c_0 = 1, c_k = c_{k-1} (k - 1/2) / k``) under a triangular (Fejer) taper, and ``r`` the
    interval-average correction of :func:`_averaged_over_kasdin`. ``L >= 2 n + 256`` keeps every
    pair of the n output samples free of wrap-around. ``dtype`` float32 (default) halves the time
    and memory of the FFTs; the result differs from float64 arithmetic by about 1e-6 of its RMS.
    """

    n: int
    L: int
    G: np.ndarray

    @classmethod
    def build(cls, n: int, dtype=np.float32) -> "FlickerFilter":
        n = int(n)
        dtype = np.dtype(dtype)
        L = sfft.next_fast_len(2 * n + _GUARD, real=True)
        k = np.arange(1, n, dtype=np.float64)
        h = np.empty(n, dtype=np.float64)
        h[0] = 1.0
        if n > 1:
            np.cumprod((k - 0.5) / k, out=h[1:])
            h[1:] *= 1.0 - k / n  # the taper: see flicker()
        del k
        G = sfft.rfft(h.astype(dtype, copy=False), n=L, workers=-1)
        del h
        G *= _correction(G.shape[0], L).astype(dtype)
        return cls(n=n, L=L, G=G)


def flicker(n: int, rate_hz: float, B: float, rng=None, *, filt: FlickerFilter | None = None) -> np.ndarray:
    """Flicker (1/f, bias instability) rate noise with Allan deviation floor ``0.664 B``.

    Continuous model: two-sided PSD ``B^2 / (2 pi f)`` (IEEE 952 C.4), so
    ``sigma^2(tau) = (2 ln 2 / pi) B^2`` for every tau.

    Generator (one inverse FFT of length ``L ~ 2 n`` per channel):

    1. Kasdin & Walter (1992): discrete 1/f noise is white noise through the fractional
       difference ``(1 - z^-1)^(-1/2)``, an MA filter with coefficients ``c_k ~ k^(-1/2)``.
       It is truncated to ``n`` taps with a triangular taper ``(1 - k/n)``: a plain truncation
       puts too much power near ``f ~ 1/T`` (the expected ADEV is 5 % high at tau = T/3), a
       causal filter switched on at the first sample too little (1.5 % low); with the taper the
       expected ADEV is flat within 0.5 % for every tau up to T/2 (computed exactly from the
       generator's impulse response in ``tests/simulate/test_noise.py``).
    2. A short zero-phase correction (:func:`_averaged_over_kasdin`) turns the discrete 1/f
       spectrum into that of interval averages of continuous 1/f noise, which is what an
       integrating sensor outputs; without it the ADEV at ``m = 1`` is ``sqrt(2/pi) B = 0.798 B``.
    3. The white input is drawn directly in the frequency domain (the DFT of L iid normals:
       independent complex bins), the filter applied by one multiplication, and samples
       ``n-1 .. 2n-2`` of the inverse FFT kept: each has the filter's full n-tap history.

    ``B`` per sample (n values) scales the unit-B process sample by sample: locally, where B varies
    slowly against tau, the floor is ``0.664 B_k``.

    Limits: the band is 1/f from Nyquist down to about ``1/T``; below, the spectrum levels off
    (the taper), so the process is stationary with a random offset, and its Allan variance beyond
    ``tau = T/2`` (which no estimate of a length-T record reaches) is not 1/f.

    Parameters
    ----------
    n : int
        Number of samples.
    rate_hz : float
        Sample rate, Hz (the flicker floor does not depend on it).
    B : float
        Bias instability, rate units (rad/s, m/s^2).
    rng : Generator or seed, optional
    filt : FlickerFilter, optional
        A precomputed filter for this ``n`` (shared between channels).
    """
    n, rate_hz = _check(n, rate_hz)
    B = _coef("B", B, n)
    if n == 0:
        return np.zeros(0)
    if filt is None or filt.n != n:
        filt = FlickerFilter.build(n)
    L = filt.L
    real = np.float32 if filt.G.dtype == np.complex64 else np.float64
    # The DFT of L iid N(0, 1) samples, drawn directly: independent complex bins of variance L
    # (L/2 per part), real at DC and Nyquist. Same distribution as rfft(white), one FFT saved.
    m = L // 2 + 1
    W = _rng(rng).standard_normal((m, 2), dtype=real).view(np.complex64 if real is np.float32 else np.complex128)[:, 0]
    W *= np.sqrt(L / 2.0)
    W[0] = W[0].real * np.sqrt(2.0)
    if L % 2 == 0:
        W[-1] = W[-1].real * np.sqrt(2.0)
    W *= filt.G
    y = sfft.irfft(W, n=L, workers=-1)
    del W
    out = y[n - 1:2 * n - 1].astype(np.float64)
    del y
    out *= B
    return out


def noise(n: int, rate_hz: float, *, Q=0.0, N=0.0, B=0.0, K=0.0, R=0.0, rng=None,
          flicker_filter: FlickerFilter | None = None) -> np.ndarray:
    """Rate samples whose Allan variance is the IEEE Std 952 model.

    ``sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2``
    (IEEE Std 952-1997 Annex C; the terms are independent, so their Allan variances add).

    Parameters
    ----------
    n : int
        Number of samples.
    rate_hz : float
        Sample rate, Hz.
    Q : float or ndarray (n,)
        Quantization noise, rad (gyro) or m/s (accel): white noise of the integrated signal. Every
        term may be given per sample (a term that follows the temperature, see
        :meth:`imunoise.analysis.simulate.SensorModel.noise_at`); a scalar is the stationary case.
    N : float
        White rate noise density (ARW / VRW), rad/s/sqrt(Hz) or m/s^2/sqrt(Hz).
    B : float
        Bias instability, rad/s or m/s^2 (ADEV floor 0.664 B).
    K : float
        Rate random walk, rad/s^2/sqrt(Hz) or m/s^3/sqrt(Hz).
    R : float
        Rate ramp, rad/s^2 or m/s^3 (deterministic slope; ``y = R t``).
    rng : numpy.random.Generator or int, optional
        Random source or seed.
    flicker_filter : FlickerFilter, optional
        Shared flicker filter for this ``n`` (see :func:`flicker`).

    Returns
    -------
    ndarray, shape (n,)
        float64 rate samples, zero mean apart from the ramp and the random walks.
    """
    n, rate_hz = _check(n, rate_hz)
    Q, N, B, K, R = (_coef(a, v, n) for a, v in zip("QNBKR", (Q, N, B, K, R)))
    g = _rng(rng)
    y = np.zeros(n)
    if _on(N):
        y += white(n, rate_hz, N, g)
    if _on(Q):
        y += quantization(n, rate_hz, Q, g)
    if _on(B):
        y += flicker(n, rate_hz, B, g, filt=flicker_filter)
    if _on(K):
        y += rate_random_walk(n, rate_hz, K, g)
    if _on(R):
        y += rate_ramp(n, rate_hz, R)
    return y


def quantize(y: np.ndarray, lsb: float, *, out: np.ndarray | None = None) -> np.ndarray:
    """Round output samples to multiples of ``lsb`` (a sensor's output step), e.g. 0.05 deg/s.

    This is *output* quantisation of the rate, unlike IEEE 952's angle quantization Q
    (:func:`quantization`). When the noise spans several steps it adds white rate noise of variance
    ``lsb^2 / 12`` per sample (an extra ``N = lsb / sqrt(12 rate_hz)``); when it does not, the output
    is mostly constant and the Allan curve at short tau no longer follows the IEEE model.
    """
    lsb = float(lsb)
    if not lsb > 0:
        raise ValueError(f"lsb must be > 0, got {lsb!r}")
    y = np.asarray(y, dtype=np.float64)
    if out is None:
        out = np.empty_like(y)
    np.divide(y, lsb, out=out)
    np.rint(out, out=out)
    out *= lsb
    return out
