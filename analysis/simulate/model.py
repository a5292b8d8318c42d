"""The IMU error model of the seed's Eq. 11-12, with the IEEE Std 952 stochastic terms per axis.

Accelerometer (seed Eq. 11) and gyroscope (Eq. 12), all SI::

    K_a a_meas = (I + S_a + M_a) f + b_a + T_a dT + n_a
    K_g w_meas = (I + S_g + M_g) w + b_g + G_g f + T_g dT + n_g

- ``f`` the true specific force (m/s^2; at rest with z up, ``f = (0, 0, +g)``), ``w`` the true
  angular rate (rad/s);
- ``b`` bias (Eq. 7), ``S`` scale-factor errors, diagonal (Eq. 8; ``I + S`` is the scale),
  ``M`` misalignment, skew-symmetric per Eq. 9 (``M_xy, M_xz, M_yz`` above the diagonal, their
  negatives below; a general 3x3 matrix with zero diagonal is accepted too);
- ``G_g`` the gyro g-sensitivity (Eq. 10), rad/s per m/s^2, acting on the specific force;
- ``T`` the temperature coefficient of the bias per axis (units per degC), ``dT = temp - T_ref``;
- ``K`` the sensitivity of Eq. 11-12: the output is ``(...) / K`` (1 for SI output; e.g.
  ``K_g = pi/180`` makes the output deg/s);
- ``n`` the stochastic part, :class:`NoiseTerms` per axis (Q, N, B, K, R of IEEE Std 952; the seed's
  eta is N, its epsilon the random walk K);
- optionally the output is clipped to ``range`` and rounded to an ``lsb`` (real sensors output a
  fixed step, e.g. the ADIS16405's 0.05 deg/s). Rounding adds white noise of variance
  ``lsb^2 / 12`` per sample when the noise spans several steps, and is not part of the IEEE model.

This is the convention calibration inverts (``imunoise.analysis.calibration``): keep it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from imunoise.analysis.si import DEG, G0  # standard gravity (m/s^2) and rad per degree, re-exported

__all__ = ["NoiseTerms", "SensorModel", "ImuModel", "PRESETS", "preset", "misalignment", "G0", "DEG", "DEG_H"]

#: 1 deg/h in rad/s
DEG_H = DEG / 3600.0
#: 1 deg/sqrt(h) in rad/s/sqrt(Hz)  (= rad/sqrt(s))
DEG_SQRT_H = DEG / 60.0
#: 1 m/s/sqrt(h) in m/s^2/sqrt(Hz)
MS_SQRT_H = 1.0 / 60.0
UG = 1e-6 * G0


@dataclass(frozen=True)
class NoiseTerms:
    """The five IEEE Std 952 noise terms of one axis, SI.

    ``sigma^2(tau) = 3 Q^2/tau^2 + N^2/tau + (2 ln 2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2``.

    Attributes
    ----------
    Q : float
        Quantization noise, rad (gyro) / m/s (accel).
    N : float
        White noise density (ARW / VRW), rad/s/sqrt(Hz) / m/s^2/sqrt(Hz).
    B : float
        Bias instability, rad/s / m/s^2 (ADEV floor 0.664 B).
    K : float
        Rate / acceleration random walk, rad/s^2/sqrt(Hz) / m/s^3/sqrt(Hz).
    R : float
        Rate ramp, rad/s^2 / m/s^3.
    """

    Q: float = 0.0
    N: float = 0.0
    B: float = 0.0
    K: float = 0.0
    R: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            v = float(getattr(self, f.name))
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"noise term {f.name} must be a finite number >= 0, got {v!r}")
            object.__setattr__(self, f.name, v)

    def as_dict(self) -> dict:
        return {k: float(getattr(self, k)) for k in "QNBKR"}

    @classmethod
    def from_dict(cls, d) -> "NoiseTerms":
        if isinstance(d, NoiseTerms):
            return d
        return cls(**{k: float(d.get(k, 0.0) or 0.0) for k in "QNBKR"})

    def avar(self, tau) -> np.ndarray:
        """The IEEE 952 Allan variance of these terms at ``tau`` (s)."""
        from imunoise.analysis.simulate.noise import avar_model

        return avar_model(tau, **self.as_dict())

    def adev(self, tau) -> np.ndarray:
        return np.sqrt(self.avar(tau))


def misalignment(xy: float = 0.0, xz: float = 0.0, yz: float = 0.0) -> np.ndarray:
    """The skew-symmetric misalignment matrix of the seed's Eq. 9 (dimensionless, small angles)."""
    return np.array([[0.0, xy, xz], [-xy, 0.0, yz], [-xz, -yz, 0.0]])


def _vec3(v, name) -> np.ndarray:
    a = np.broadcast_to(np.asarray(v, dtype=np.float64), (3,)).copy()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def _mat3(v, name) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape == ():
        a = np.zeros((3, 3)) if float(a) == 0.0 else None
        if a is None:
            raise ValueError(f"{name} must be a 3x3 matrix")
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3x3 matrix, got shape {a.shape}")
    return a.copy()


def _axes(v, name) -> tuple[NoiseTerms, NoiseTerms, NoiseTerms]:
    if isinstance(v, (NoiseTerms, dict)):
        t = NoiseTerms.from_dict(v)
        return (t, t, t)
    v = tuple(NoiseTerms.from_dict(x) for x in v)
    if len(v) != 3:
        raise ValueError(f"{name} needs one NoiseTerms or three (x, y, z)")
    return v


def _slopes(v) -> tuple[dict, dict, dict]:
    """noise_per_degC as three dicts term -> finite float (one dict: the same on every axis)."""
    if isinstance(v, dict):
        v = (v, v, v)
    v = tuple(v)
    if len(v) != 3:
        raise ValueError("noise_per_degC needs one dict of term -> slope or three (x, y, z)")
    out = []
    for ax in v:
        d = {}
        for k, x in dict(ax).items():
            if k not in "QNBKR" or len(k) != 1:
                raise ValueError(f"noise_per_degC: unknown term {k!r} (Q, N, B, K, R)")
            x = float(x)
            if not np.isfinite(x):
                raise ValueError(f"noise_per_degC: the slope of {k} must be finite, got {x!r}")
            if x:
                d[k] = x
        out.append(d)
    return tuple(out)


@dataclass
class SensorModel:
    """Deterministic and stochastic errors of one triad (gyro or accel), seed Eq. 11 / 12.

    ``noise``: one NoiseTerms (all axes) or three; ``b`` (3,); ``S`` (3,) diagonal of the scale
    error (or a diagonal 3x3); ``M`` (3, 3) misalignment (Eq. 9; see :func:`misalignment`);
    ``G`` (3, 3) g-sensitivity (gyro only; rad/s per m/s^2); ``T`` (3,) bias temperature
    coefficient per degC; ``K`` sensitivity (scalar or (3,)); ``lsb`` output step and ``range``
    full scale (None: none).

    ``noise_per_degC``: the noise terms' temperature coefficients, one dict per axis (or one for
    all) of term -> slope (SI unit of the term per degC, may be negative), e.g. ``{"N": 4e-7}``:
    the term at temperature T is ``noise + slope (T - T_ref)``, clipped at 0 (:meth:`noise_at`).
    Empty (the default): the noise is stationary whatever the temperature.
    """

    noise: tuple = (NoiseTerms(), NoiseTerms(), NoiseTerms())
    b: np.ndarray = field(default_factory=lambda: np.zeros(3))
    S: np.ndarray = field(default_factory=lambda: np.zeros(3))
    M: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    G: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    T: np.ndarray = field(default_factory=lambda: np.zeros(3))
    K: np.ndarray = field(default_factory=lambda: np.ones(3))
    lsb: float | None = None
    range: float | None = None
    noise_per_degC: tuple = ({}, {}, {})

    def __post_init__(self):
        self.noise = _axes(self.noise, "noise")
        self.noise_per_degC = _slopes(self.noise_per_degC)
        self.b = _vec3(self.b, "b")
        S = np.asarray(self.S, dtype=np.float64)
        if S.shape == (3, 3):
            if np.any(S - np.diag(np.diag(S))):
                raise ValueError("S is the diagonal scale-factor matrix of Eq. 8; put cross-axis terms in M")
            S = np.diag(S)
        self.S = _vec3(S, "S")
        self.M = _mat3(self.M, "M")
        if np.any(np.diag(self.M)):
            raise ValueError("M (misalignment, Eq. 9) has a zero diagonal; scale errors go in S")
        self.G = _mat3(self.G, "G")
        self.T = _vec3(self.T, "T")
        self.K = _vec3(self.K, "K")
        if np.any(self.K == 0):
            raise ValueError("sensitivity K must not be 0")
        for name in ("lsb", "range"):
            v = getattr(self, name)
            if v is not None and not (float(v) > 0):
                raise ValueError(f"{name} must be > 0 or None")

    @property
    def matrix(self) -> np.ndarray:
        """``I + S + M`` (Eq. 11-12)."""
        return np.eye(3) + np.diag(self.S) + self.M

    def deterministic(self, x: np.ndarray, f: np.ndarray | None = None, dT: np.ndarray | None = None) -> np.ndarray:
        """``(I + S + M) x + b + G f + T dT`` for rows of ``x`` (n, 3) (before noise and ``/ K``)."""
        out = np.asarray(x, dtype=np.float64) @ self.matrix.T + self.b
        if f is not None and np.any(self.G):
            out = out + np.asarray(f, dtype=np.float64) @ self.G.T
        if dT is not None and np.any(self.T):
            out = out + np.asarray(dT, dtype=np.float64)[:, None] * self.T
        return out

    def output(self, y: np.ndarray) -> np.ndarray:
        """Apply ``/ K``, the full-scale clip and the LSB rounding, in place; returns ``y``."""
        if np.any(self.K != 1.0):
            y /= self.K
        if self.range is not None:
            np.clip(y, -self.range, self.range, out=y)
        if self.lsb is not None:
            y /= self.lsb
            np.rint(y, out=y)
            y *= self.lsb
        return y

    @property
    def thermal_noise(self) -> bool:
        """True when some noise term depends on the temperature."""
        return any(v for ax in self.noise_per_degC for v in ax.values())

    def noise_at(self, axis: int, dT):
        """The noise terms of ``axis`` (0, 1, 2) at ``dT = temp - T_ref`` (degC; a float or one
        value per sample): a dict term -> value (a float, or an array for an array ``dT``), each
        ``noise + noise_per_degC * dT`` clipped at 0 (a density cannot be negative)."""
        base, slope = self.noise[axis].as_dict(), self.noise_per_degC[axis]
        out = {}
        for k, v in base.items():
            s = float(slope.get(k, 0.0))
            out[k] = v if not s else np.maximum(v + s * np.asarray(dT, dtype=np.float64), 0.0)
            if np.ndim(out[k]) == 0:
                out[k] = float(out[k])
        return out

    def to_dict(self) -> dict:
        d = {
            "noise": [t.as_dict() for t in self.noise],
            "b": self.b.tolist(), "S": self.S.tolist(), "M": self.M.tolist(), "G": self.G.tolist(),
            "T": self.T.tolist(), "K": self.K.tolist(), "lsb": self.lsb, "range": self.range,
        }
        if self.thermal_noise:
            d["noise_per_degC"] = [dict(ax) for ax in self.noise_per_degC]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SensorModel":
        kw = {k: d[k] for k in ("noise", "b", "S", "M", "G", "T", "K", "lsb", "range", "noise_per_degC")
              if k in d and d[k] is not None}
        if "noise" in kw and isinstance(kw["noise"], list):
            kw["noise"] = [NoiseTerms.from_dict(x) for x in kw["noise"]]
        return cls(**kw)


@dataclass
class ImuModel:
    """A six-axis IMU: gyro and accel :class:`SensorModel` plus the reference temperature.

    Convention (seed Eq. 11-12, SI; calibration inverts it)::

        measured = ((I + S + M) true + b [+ G_g f for the gyro] + T (temp - T_ref) + noise) / K

    Parameters
    ----------
    gyro, accel : SensorModel or dict, optional
    T_ref : float
        Reference temperature of ``T``, degC.
    name : str
        Label kept in the truth (e.g. the preset name).
    source : str
        Where the numbers come from.
    """

    gyro: SensorModel = field(default_factory=SensorModel)
    accel: SensorModel = field(default_factory=SensorModel)
    T_ref: float = 25.0
    name: str = "custom"
    source: str = ""

    def __post_init__(self):
        if isinstance(self.gyro, dict):
            self.gyro = SensorModel.from_dict(self.gyro)
        if isinstance(self.accel, dict):
            self.accel = SensorModel.from_dict(self.accel)
        if np.any(self.accel.G):
            raise ValueError("g-sensitivity G is a gyro term (seed Eq. 10); the accel G must be zero")

    def noise_terms(self) -> dict[str, NoiseTerms]:
        """Channel name -> NoiseTerms (gx..az)."""
        out = {}
        for sensor, p in (("g", self.gyro), ("a", self.accel)):
            for j, ax in enumerate("xyz"):
                out[sensor + ax] = p.noise[j]
        return out

    def with_noise(self, sensor: str, **terms) -> "ImuModel":
        """A copy with some noise terms of ``sensor`` ("gyro"/"accel") set on all three axes."""
        s = getattr(self, sensor)
        new = tuple(replace(t, **terms) for t in s.noise)
        return replace(self, **{sensor: replace(s, noise=new)})

    def measure(self, w: np.ndarray, f: np.ndarray, rate_hz: float, *, temp: np.ndarray | None = None,
                rng=None, noise: bool = True, n: int | None = None) -> np.ndarray:
        """Measured (n, 6) ``gx..az`` for true rate ``w`` and specific force ``f``.

        ``w`` and ``f`` are (n, 3), or (3,) / (1, 3) for a constant input (then ``n`` gives the
        length). ``temp`` (n,) degC or None (dT = 0); it drives the bias ``T dT`` and, where a
        sensor has ``noise_per_degC``, the noise terms sample by sample. Each channel's noise uses its own child stream
        of ``rng``, so changing one axis' terms leaves the other channels' noise unchanged.
        Memory: the (n, 6) output plus one channel of noise at a time.
        """
        from imunoise.analysis.simulate.noise import FlickerFilter, noise as gen

        w = np.atleast_2d(np.asarray(w, dtype=np.float64))
        f = np.atleast_2d(np.asarray(f, dtype=np.float64))
        if w.shape[1:] != (3,) or f.shape[1:] != (3,):
            raise ValueError("w and f must be (n, 3) or (3,)")
        if n is None:
            n = max(w.shape[0], f.shape[0], 0 if temp is None else len(temp))
        for name, a in (("w", w), ("f", f)):
            if a.shape[0] not in (1, n):
                raise ValueError(f"{name} has {a.shape[0]} rows for {n} samples")
        dT = None if temp is None else np.asarray(temp, dtype=np.float64) - self.T_ref
        if dT is not None and dT.shape != (n,):
            raise ValueError(f"temp must have {n} values")
        out = np.empty((n, 6), order="F")
        out[:, :3] = self.gyro.deterministic(w, f, dT)
        out[:, 3:] = self.accel.deterministic(f, None, dT)
        if noise:
            g = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
            # a term that follows the temperature is given per sample (noise_at); with no
            # temperature the terms are those at T_ref
            zero = 0.0 if dT is None else dT
            terms = [sm.noise_at(j, zero) if sm.thermal_noise else sm.noise[j].as_dict()
                     for sm in (self.gyro, self.accel) for j in range(3)]
            seeds = g.integers(0, 2**63, size=6)
            filt = FlickerFilter.build(n) if any(np.any(t["B"] > 0) for t in terms) and n > 0 else None
            for j, t in enumerate(terms):
                if any(np.any(v) for v in t.values()):
                    out[:, j] += gen(n, rate_hz, **t, rng=np.random.default_rng(seeds[j]), flicker_filter=filt)
        self.gyro.output(out[:, :3])
        self.accel.output(out[:, 3:])
        return out

    def to_dict(self) -> dict:
        """JSON-serialisable description (the simulator's truth)."""
        return {"name": self.name, "source": self.source, "T_ref": float(self.T_ref),
                "gyro": self.gyro.to_dict(), "accel": self.accel.to_dict(),
                "convention": "measured = ((I + S + M) true + b [+ G f for the gyro] + T (temp - T_ref) + noise) / K, "
                              "SI (rad/s, m/s^2); seed Eq. 11-12"}

    @classmethod
    def from_dict(cls, d: dict) -> "ImuModel":
        return cls(gyro=SensorModel.from_dict(d.get("gyro", {})), accel=SensorModel.from_dict(d.get("accel", {})),
                   T_ref=float(d.get("T_ref", 25.0)), name=str(d.get("name", "custom")), source=str(d.get("source", "")))


def _preset_bmi088() -> ImuModel:
    return ImuModel(
        gyro=SensorModel(noise=NoiseTerms(N=0.014 * DEG, B=8.0 * DEG_H / 0.664, K=3e-5),
                         b=[0.002, -0.003, 0.001], S=[0.002, -0.001, 0.0015], M=misalignment(1e-3, -5e-4, 8e-4),
                         G=np.full((3, 3), 0.0) + np.diag([1e-4, 1e-4, 1e-4]), T=[1.5e-4, -1e-4, 5e-5]),
        accel=SensorModel(noise=NoiseTerms(N=175 * UG, B=0.04e-3 * G0 / 0.664, K=1e-4),
                          b=[0.02, -0.03, 0.05], S=[0.003, -0.002, 0.001], M=misalignment(2e-3, 1e-3, -1e-3),
                          T=[2e-4, 1e-4, -3e-4]),
        name="bmi088",
        source=("consumer MEMS class (Bosch BMI088): N from the datasheet typicals (gyro 0.014 deg/s/sqrt(Hz), "
                "accel 175 ug/sqrt(Hz)); B, K and all deterministic terms are assumed, typical of the class, "
                "not datasheet values"),
    )


def _preset_adis16448() -> ImuModel:
    return ImuModel(
        gyro=SensorModel(noise=NoiseTerms(N=1.6968e-04, K=1.9393e-05, B=14.5 * DEG_H / 0.664),
                         b=[0.0015, -0.001, 0.0005], S=[0.001, 0.0005, -0.0008], M=misalignment(5e-4, 3e-4, -4e-4),
                         G=np.diag([2e-4, 2e-4, 2e-4])),
        accel=SensorModel(noise=NoiseTerms(N=2.0e-3, K=3.0e-3, B=0.25e-3 * G0 / 0.664),
                          b=[0.05, -0.02, 0.03], S=[0.002, -0.001, 0.0012], M=misalignment(1e-3, -6e-4, 5e-4)),
        name="adis16448",
        source=("ADIS16448 as in the EuRoC dataset (VI-Sensor): N and K from EuRoC mav0/imu0/sensor.yaml "
                "(Kalibr values, inflated for estimation), B from the datasheet in-run bias stability "
                "(14.5 deg/h, 0.25 mg, taken as the ADEV floor = 0.664 B; verify); deterministic terms assumed"),
    )


def _preset_adis16405() -> ImuModel:
    return ImuModel(
        gyro=SensorModel(noise=NoiseTerms(N=2.0 * DEG_SQRT_H, B=0.007 * DEG / 0.664), lsb=0.05 * DEG),
        accel=SensorModel(noise=NoiseTerms(N=0.5e-3 * G0, B=0.2e-3 * G0 / 0.664), lsb=3.33e-3 * G0),
        name="adis16405",
        source=("ADIS16405 datasheet typicals as quoted in ../shared/data/adis16405/README.md (ARW 2.0 deg/sqrt(h), "
                "in-run bias stability 0.007 deg/s, accel noise density 0.5 mg/sqrt(Hz), bias stability 0.2 mg, taken "
                "as the ADEV floor 0.664 B), output steps 0.05 deg/s and 3.33 mg; no K or R given"),
    )


def _preset_stim300() -> ImuModel:
    return ImuModel(
        gyro=SensorModel(noise=NoiseTerms(N=0.15 * DEG_SQRT_H, B=0.5 * DEG_H / 0.664, K=1e-7)),
        accel=SensorModel(noise=NoiseTerms(N=0.07 * MS_SQRT_H, B=0.05e-3 * G0 / 0.664, K=2e-6)),
        name="stim300",
        source=("tactical grade (Sensonor STIM300): ARW 0.15 deg/sqrt(h), bias instability 0.5 deg/h, VRW 0.07 m/s/sqrt(h), "
                "accel bias instability 0.05 mg (datasheet values as tabulated in NAVIGATION (ION) papers; Sensonor "
                "defines bias instability as the ADEV minimum, so B = value / 0.664); K assumed"),
    )


def _preset_ideal() -> ImuModel:
    return ImuModel(gyro=SensorModel(noise=NoiseTerms(N=1e-4)), accel=SensorModel(noise=NoiseTerms(N=1e-3)),
                    name="white", source="white noise only (N = 1e-4 rad/s/sqrt(Hz), 1e-3 m/s^2/sqrt(Hz)), no errors")


#: preset name -> factory (a new model each call)
PRESETS = {
    "bmi088": _preset_bmi088,
    "consumer": _preset_bmi088,
    "adis16448": _preset_adis16448,
    "euroc": _preset_adis16448,
    "adis16405": _preset_adis16405,
    "stim300": _preset_stim300,
    "tactical": _preset_stim300,
    "white": _preset_ideal,
}


def preset(name: str) -> ImuModel:
    """A preset model by name (see :data:`PRESETS`; ``model.source`` says where the numbers come from)."""
    try:
        return PRESETS[name.lower()]()
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; presets: {', '.join(PRESETS)}") from None
