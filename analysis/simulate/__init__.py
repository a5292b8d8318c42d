"""Simulated IMU recordings with known noise terms and deterministic errors (issue #3).

- :func:`noise`: rate samples whose Allan variance is the IEEE Std 952 model
  ``sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2``.
- :class:`NoiseTerms`, :class:`SensorModel`, :class:`ImuModel`: the five stochastic terms per
  axis and the deterministic terms of the seed's Eq. 11-12 (bias, scale, misalignment,
  g-sensitivity, temperature, sensitivity); :data:`PRESETS` / :func:`preset`.
- :func:`static_recording`: a static recording, its truth in ``recording.meta["truth"]``.
- :func:`quantize`: rounding of output samples to an LSB (what real sensors do; not IEEE's Q).

``imunoise.analysis.simulate.motion`` (calibration's) builds on these.
"""

from imunoise.analysis.simulate.model import (  # noqa: F401
    G0,
    PRESETS,
    ImuModel,
    NoiseTerms,
    SensorModel,
    misalignment,
    preset,
)
from imunoise.analysis.simulate.noise import FlickerFilter, avar_model, noise, quantize  # noqa: F401
from imunoise.analysis.simulate.recording import (  # noqa: F401
    static_recording,
    truth_at_temperatures,
    up_vector,
    warmup_temperature,
)

__all__ = [
    "noise",
    "avar_model",
    "quantize",
    "FlickerFilter",
    "NoiseTerms",
    "SensorModel",
    "ImuModel",
    "PRESETS",
    "preset",
    "misalignment",
    "static_recording",
    "truth_at_temperatures",
    "warmup_temperature",
    "up_vector",
    "G0",
]
