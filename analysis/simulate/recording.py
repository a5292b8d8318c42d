"""Static recordings from an :class:`~analysis.simulate.model.ImuModel`, with their truth.

A static IMU sees the specific force ``f = g0 * up`` (``up`` the sensor axis pointing up: at rest
with z up the accelerometer reads ``+g0`` on z) and, optionally, the Earth's rotation
``Omega_E (cos(lat) north + sin(lat) up)``. The model (seed Eq. 11-12) adds its deterministic
terms and the five IEEE Std 952 noise terms per axis.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from imunoise.analysis.simulate.model import G0, ImuModel, preset
from imunoise.analysis.types import CHANNELS, SI_UNIT, Recording, sensor_of

__all__ = ["static_recording", "warmup_temperature", "OMEGA_E", "up_vector", "truth_at_temperatures"]

#: Earth's rotation rate, rad/s (WGS 84)
OMEGA_E = 7.2921150e-5

_TERM_UNITS = {
    "gyro": {"Q": "rad", "N": "rad/s/sqrt(Hz)", "B": "rad/s", "K": "rad/s^2/sqrt(Hz)", "R": "rad/s^2"},
    "accel": {"Q": "m/s", "N": "m/s^2/sqrt(Hz)", "B": "m/s^2", "K": "m/s^3/sqrt(Hz)", "R": "m/s^3"},
}


def up_vector(gravity_axis) -> np.ndarray:
    """Unit vector (sensor axes) pointing up: ``"z"``, ``"-z"``, ``"x"``... or any 3-vector."""
    if isinstance(gravity_axis, str):
        s = gravity_axis.strip().lower()
        sign = -1.0 if s.startswith("-") else 1.0
        ax = s.lstrip("+-")
        if ax not in ("x", "y", "z"):
            raise ValueError(f"gravity_axis must be x, y, z, -x, -y, -z or a 3-vector, got {gravity_axis!r}")
        u = np.zeros(3)
        u["xyz".index(ax)] = sign
        return u
    u = np.asarray(gravity_axis, dtype=np.float64)
    if u.shape != (3,) or not np.all(np.isfinite(u)) or np.linalg.norm(u) == 0:
        raise ValueError("gravity_axis as a vector must be 3 finite numbers, not all zero")
    return u / np.linalg.norm(u)


def warmup_temperature(t: np.ndarray, start: float = 25.0, end: float | None = None, tau_s: float = 600.0,
                       noise: float = 0.0, lsb: float | None = None, rng=None) -> np.ndarray:
    """An exponential warm-up ``T(t) = end + (start - end) exp(-(t - t_0) / tau_s)`` in degC.

    ``noise``: white measurement noise (degC, std); ``lsb``: rounding step of the reported value.
    With ``end`` None the temperature is constant at ``start``.
    """
    t = np.asarray(t, dtype=np.float64)
    if end is None:
        T = np.full(t.shape, float(start))
    else:
        T = end + (start - end) * np.exp(-(t - (t[0] if t.size else 0.0)) / float(tau_s))
    if noise:
        g = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        T = T + float(noise) * g.standard_normal(t.shape)
    if lsb:
        T = np.round(T / lsb) * lsb
    return T


def _temperature(temperature, t, rng):
    """(temp array or None, JSON description)."""
    if temperature is None:
        return None, None
    if isinstance(temperature, (int, float, np.floating)):
        return np.full(t.shape, float(temperature)), {"kind": "constant", "value_c": float(temperature)}
    if isinstance(temperature, dict):
        kw = {k: temperature[k] for k in ("start", "end", "tau_s", "noise", "lsb") if k in temperature}
        return warmup_temperature(t, **kw, rng=rng), {"kind": "warmup", **{k: (None if v is None else float(v)) for k, v in kw.items()}}
    if callable(temperature):
        T = np.asarray(temperature(t), dtype=np.float64)
        if T.shape != t.shape:
            raise ValueError("temperature(t) must return one value per sample")
        return T, {"kind": "function", "name": getattr(temperature, "__name__", "callable")}
    T = np.asarray(temperature, dtype=np.float64)
    if T.shape != t.shape:
        raise ValueError(f"temperature array has {T.shape[0] if T.ndim else 1} values for {t.shape[0]} samples")
    return T, {"kind": "array", "min_c": float(T.min()), "max_c": float(T.max())}


def static_recording(duration_s: float, rate_hz: float, model: ImuModel | str | None = None, *, seed=None,
                     gravity_axis="z", temperature=None, earth_rate_latitude_deg: float | None = None,
                     t0: float = 0.0, g0: float = G0) -> Recording:
    """Simulate a static IMU recording.

    Parameters
    ----------
    duration_s : float
        Length, s (``n = round(duration_s * rate_hz)`` samples).
    rate_hz : float
        Sample rate, Hz. Samples are at ``t0 + k / rate_hz``.
    model : ImuModel, str or dict, optional
        The sensor: a model, a preset name, or ``ImuModel.to_dict()`` output (e.g. a truth's
        ``model``); default the ``"bmi088"`` preset.
    seed : int or numpy.random.Generator, optional
        Random source. Each channel uses its own child stream drawn from it.
    gravity_axis : str or array_like
        The sensor axis pointing up (``"z"``: the accelerometer z reads ``+g0``), or a vector.
    temperature : None, float, dict, callable or array
        The sensor temperature (degC) driving ``T dT``: None (no temperature channel, dT = 0), a
        constant, a warm-up ``{"start", "end", "tau_s", "noise", "lsb"}``
        (:func:`warmup_temperature`), ``f(t)`` or one value per sample.
    earth_rate_latitude_deg : float, optional
        Add the Earth's rotation seen at this latitude (sensor x horizontal towards north when
        possible). Default: none, the true rate is zero.
    g0 : float
        Gravity magnitude, m/s^2.

    Returns
    -------
    Recording
        Channels gx..az, SI; ``temp`` when a temperature is given; ``meta["truth"]`` a
        JSON-serialisable dict: per channel ``terms`` (Q, N, B, K, R in SI with ``units``), the true
        input, the expected deterministic output and the full model (``model``).
    """
    if isinstance(model, str):
        model = preset(model)
    elif isinstance(model, dict):
        model = ImuModel.from_dict(model)
    elif model is None:
        model = preset("bmi088")
    duration_s, rate_hz = float(duration_s), float(rate_hz)
    if not (rate_hz > 0 and np.isfinite(rate_hz)):
        raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
    if not (duration_s > 0 and np.isfinite(duration_s)):
        raise ValueError(f"duration_s must be a positive number, got {duration_s!r}")
    n = int(round(duration_s * rate_hz))
    if n < 2:
        raise ValueError(f"{duration_s:g} s at {rate_hz:g} Hz is fewer than 2 samples")
    g = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    t = t0 + np.arange(n, dtype=np.float64) / rate_hz
    up = up_vector(gravity_axis)
    f_true = g0 * up
    w_true = np.zeros(3)
    earth = None
    if earth_rate_latitude_deg is not None:
        lat = np.deg2rad(float(earth_rate_latitude_deg))
        ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        north = ref - (ref @ up) * up
        north /= np.linalg.norm(north)
        w_true = OMEGA_E * (np.cos(lat) * north + np.sin(lat) * up)
        earth = {"latitude_deg": float(earth_rate_latitude_deg), "north": north.tolist()}
    temp_rng = np.random.default_rng(g.integers(0, 2**63))
    temp, temp_desc = _temperature(temperature, t, temp_rng)
    data = model.measure(np.broadcast_to(w_true, (1, 3)), np.broadcast_to(f_true, (1, 3)), rate_hz,
                         temp=temp, rng=g, n=n)
    truth = _truth(model, n, rate_hz, w_true, f_true, up, gravity_axis, temp_desc, earth, seed, g0)
    return Recording(t=t, data=data, channels=CHANNELS, temp=temp, source="simulated",
                     meta={"truth": truth, "simulated": True})


def _truth(model: ImuModel, n, rate_hz, w, f, up, gravity_axis, temp_desc, earth, seed, g0) -> dict:
    terms = model.noise_terms()
    det_g = model.gyro.deterministic(w[None, :], f[None, :], None)[0] / model.gyro.K
    det_a = model.accel.deterministic(f[None, :], None, None)[0] / model.accel.K
    expected = dict(zip(CHANNELS, [float(v) for v in np.concatenate([det_g, det_a])]))
    channels = {}
    for ch in CHANNELS:
        s = sensor_of(ch)
        sm = model.gyro if s == "gyro" else model.accel
        ch_terms = terms[ch].as_dict()
        entry = {
            "sensor": s,
            "unit": SI_UNIT[s],
            "terms": ch_terms,
            "units": _TERM_UNITS[s],
            "true_input": float((w if s == "gyro" else f)["xyz".index(ch[1])]),
            "expected_mean_at_T_ref": expected[ch],
            "adev_floor": float(0.664 * ch_terms["B"]) if ch_terms["B"] else None,
        }
        slope = sm.noise_per_degC["xyz".index(ch[1])]
        if slope:
            # the terms above are those at T_ref; at temperature T each is terms + slope (T - T_ref), >= 0
            entry["terms_per_degC"] = {k: float(slope.get(k, 0.0)) for k in "QNBKR"}
            entry["terms_at"] = "T_ref"
        if sm.lsb is not None:
            entry["lsb"] = float(sm.lsb)
            # rounding to the LSB adds white noise of variance lsb^2/12 per sample (when the noise spans several LSB)
            entry["lsb_white_N"] = float(sm.lsb / np.sqrt(12.0 * rate_hz))
        channels[ch] = entry
    return {
        "schema": "imunoise.simtruth/1",
        "samples": int(n),
        "rate_hz": float(rate_hz),
        "duration_s": float(n / rate_hz),
        "seed": seed if isinstance(seed, (int, type(None))) else str(seed),
        "gravity_axis": gravity_axis if isinstance(gravity_axis, str) else [float(x) for x in up],
        "up": [float(x) for x in up],
        "g0": float(g0),
        "angular_rate": [float(x) for x in w],
        "specific_force": [float(x) for x in f],
        "earth_rate": earth,
        "temperature": temp_desc,
        "T_ref": float(model.T_ref),
        "model_equation": "IEEE Std 952: sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2",
        "channels": channels,
        "model": model.to_dict(),
    }


def truth_at_temperatures(model: ImuModel, truth: dict, temps, rate_hz: float) -> list[dict]:
    """The truth of a static recording at each temperature of ``temps`` (degC): per channel the
    expected output at rest (``mean``: the deterministic terms with the seed's ``T dT``, in the
    output unit) and the noise terms at that temperature (``terms``, SI: with ``noise_per_degC``
    they differ from ``truth["channels"][ch]["terms"]``, which are at ``T_ref``)."""
    temps = np.asarray(temps, dtype=np.float64)
    w = np.asarray(truth["angular_rate"], dtype=np.float64)
    f = np.asarray(truth["specific_force"], dtype=np.float64)
    expected = model.measure(w, f, rate_hz, temp=temps, noise=False, n=len(temps))
    out = []
    for k, T in enumerate(temps):
        dT = float(T) - model.T_ref
        row = {"temp_c": float(T), "mean": {}, "terms": {}}
        for j, c in enumerate(CHANNELS):
            sm = model.gyro if j < 3 else model.accel
            row["mean"][c] = float(expected[k, j])
            row["terms"][c] = {t: float(v) for t, v in sm.noise_at(j % 3, dT).items()}
        out.append(row)
    return out
