"""Visual-inertial estimators: Kalibr, OpenVINS, VINS-Mono/Fusion, ORB-SLAM3, Basalt.

All five read the continuous-time densities of the Kalibr IMU noise model (Kalibr wiki
"IMU-Noise-Model"): the white-noise density sigma_g / sigma_a, which is the Allan N, and the bias
random-walk density sigma_bg / sigma_ba, which is the Allan K. Each discretises with its own IMU
rate r: per-sample white std = N sqrt(r), per-step bias std = K / sqrt(r) (Kalibr wiki; ORB-SLAM3
Tracking.cc ``sf = sqrt(mImuFreq); IMU::Calib(Tbc, Ng*sf, Na*sf, Ngw/sf, Naw/sf)``; Basalt
calibration.hpp ``dicrete_time_gyro_noise_std() = gyro_noise_std * sqrt(imu_update_rate)``).
So the export writes N and K themselves, exactly (times the inflation factor, 1 by default).

VINS-Mono/Fusion documents no unit for acc_n/gyr_n/acc_w/gyr_w; its integration uses them with
dt factors as if per-sample, and its shipped EuRoC config has acc_n/gyr_n about 50-60x the EuRoC
Kalibr densities (acc_n 0.1 vs 2e-3, gyr_n 0.01 vs 1.7e-4; the walks 0.3-5x). We write the Kalibr densities (the common practice) and say so; ``inflate`` is
there for the usual advice to scale them up.
"""

from __future__ import annotations

import json

from ._common import Context, ExportError, comment_block, fnum

KALIBR_RATE = 200.0  # the EuRoC / Kalibr examples' IMU rate, used only when the analysis has none


def _four(ctx: Context):
    ctx.require_sensors("gyro", "accel")
    return (
        ctx.pick("gyro", "N", required=True),
        ctx.pick("gyro", "K", required=True),
        ctx.pick("accel", "N", required=True),
        ctx.pick("accel", "K", required=True),
    )


def _units_lines(rate_text: str) -> list[str]:
    return [
        "units: noise_density N in rad/s/sqrt(Hz) (gyro) and m/s^2/sqrt(Hz) (accel); random_walk K in "
        "rad/s^2/sqrt(Hz) and m/s^3/sqrt(Hz): continuous-time densities (IEEE Std 952 N and K)",
        "conversion: noise_density = N, random_walk = K, unchanged (Kalibr's sigma_g, sigma_a, sigma_bg, sigma_ba); "
        "the consumer discretises: per-sample white std = N*sqrt(rate), per-step bias std = K/sqrt(rate)",
        f"rate: {rate_text}",
    ]


def kalibr(ctx: Context) -> str:
    """Kalibr ``imu.yaml``: flat keys, continuous densities, ``update_rate`` in Hz."""
    ctx.no_axis()
    gn, gk, an, ak = _four(ctx)
    rate, rate_text = ctx.rate(KALIBR_RATE)
    topic = ctx.topic or "/imu0"
    head = ctx.header("Kalibr IMU configuration (imu.yaml), written by imunoise", _units_lines(rate_text))
    body = (
        f"rostopic: {topic}\n"
        f"update_rate: {fnum(rate)}  # [Hz]\n"
        f"accelerometer_noise_density: {fnum(an.value)}  # [ m / s^2 / sqrt(Hz) ] accel N\n"
        f"accelerometer_random_walk: {fnum(ak.value)}  # [ m / s^3 / sqrt(Hz) ] accel K\n"
        f"gyroscope_noise_density: {fnum(gn.value)}  # [ rad / s / sqrt(Hz) ] gyro N\n"
        f"gyroscope_random_walk: {fnum(gk.value)}  # [ rad / s^2 / sqrt(Hz) ] gyro K\n"
    )
    return comment_block(head, "#") + body


_IDENTITY4 = "".join(
    f"    - [{', '.join('1.0' if i == j else '0.0' for j in range(4))}]\n" for i in range(4)
)


def openvins(ctx: Context) -> str:
    """OpenVINS ``kalibr_imu_chain.yaml`` (OpenCV FileStorage ``%YAML:1.0``, nested under ``imu0``)."""
    ctx.no_axis()
    gn, gk, an, ak = _four(ctx)
    rate, rate_text = ctx.rate(KALIBR_RATE)
    topic = ctx.topic or "/imu0"
    head = ctx.header(
        "OpenVINS IMU chain (kalibr_imu_chain.yaml, referenced by estimator_config.yaml relative_config_imu), written by imunoise",
        _units_lines(rate_text) + ["T_i_b is the identity: put your IMU-to-body transform there if you have one"],
    )
    body = (
        "imu0:\n"
        "  T_i_b:\n"
        f"{_IDENTITY4}"
        f"  accelerometer_noise_density: {fnum(an.value)}  # [ m / s^2 / sqrt(Hz) ]\n"
        f"  accelerometer_random_walk: {fnum(ak.value)}  # [ m / s^3 / sqrt(Hz) ]\n"
        f"  gyroscope_noise_density: {fnum(gn.value)}  # [ rad / s / sqrt(Hz) ]\n"
        f"  gyroscope_random_walk: {fnum(gk.value)}  # [ rad / s^2 / sqrt(Hz) ]\n"
        '  model: "kalibr"\n'
        f'  rostopic: "{topic}"\n'
        "  time_offset: 0.0\n"
        f"  update_rate: {fnum(rate)}  # [Hz]\n"
    )
    # OpenCV FileStorage wants the directive on the very first line; the comment follows it.
    return "%YAML:1.0\n" + comment_block(head, "#") + "\n" + body


def vins(ctx: Context) -> str:
    """VINS-Mono / VINS-Fusion config keys ``acc_n gyr_n acc_w gyr_w`` (OpenCV ``%YAML:1.0``)."""
    ctx.no_axis()
    gn, gk, an, ak = _four(ctx)
    topic = ctx.topic or "/imu0"
    head = ctx.header(
        "VINS-Mono / VINS-Fusion IMU noise keys (merge into your config yaml), written by imunoise",
        [
            "units: acc_n = accel N [m/s^2/sqrt(Hz)], gyr_n = gyro N [rad/s/sqrt(Hz)], acc_w = accel K [m/s^3/sqrt(Hz)], "
            "gyr_w = gyro K [rad/s^2/sqrt(Hz)]",
            "conversion: acc_n = N, gyr_n = N, acc_w = K, gyr_w = K, unchanged (times the inflation). VINS documents no "
            "unit for these keys; these are the continuous densities Kalibr and imu_utils give, which is what VINS "
            "configs are usually filled with",
            "VINS has no IMU-rate key, so no rate enters these numbers. Its EuRoC config ships acc_n/gyr_n ~50-60x "
            "the EuRoC Kalibr densities: many users inflate (the inflate option) for unmodelled vibration and timing",
            "keep g_norm, topics and extrinsics from your own config",
        ],
    )
    body = (
        "imu: 1\n"
        f'imu_topic: "{topic}"\n'
        f"acc_n: {fnum(an.value)}  # accelerometer measurement noise (N, m/s^2/sqrt(Hz))\n"
        f"gyr_n: {fnum(gn.value)}  # gyroscope measurement noise (N, rad/s/sqrt(Hz))\n"
        f"acc_w: {fnum(ak.value)}  # accelerometer bias random walk (K, m/s^3/sqrt(Hz))\n"
        f"gyr_w: {fnum(gk.value)}  # gyroscope bias random walk (K, rad/s^2/sqrt(Hz))\n"
    )
    return "%YAML:1.0\n" + comment_block(head, "#") + "\n" + body


def orbslam3(ctx: Context) -> str:
    """ORB-SLAM3 settings keys ``IMU.NoiseGyro IMU.NoiseAcc IMU.GyroWalk IMU.AccWalk IMU.Frequency``.

    Option ``settings``: ``"1.0"`` (default; ``File.version: "1.0"`` settings, whose Settings.cc
    reads IMU.Frequency with ``readParameter<float>`` and aborts unless it is a real, so ``200.0``)
    or ``"legacy"`` (pre-1.0 files, Tracking::ParseIMUParamFile insists on an integer, so ``200``).
    """
    ctx.no_axis()
    settings = str(ctx.extra.get("settings") or "1.0")
    if settings not in ("1.0", "legacy"):
        raise ExportError(f"orbslam3 settings must be '1.0' or 'legacy', not {settings!r}")
    gn, gk, an, ak = _four(ctx)
    rate, rate_text = ctx.rate(KALIBR_RATE)
    if settings == "legacy":
        freq = str(int(round(rate)))
        if abs(round(rate) - rate) > 1e-9:
            ctx.notes.append(f"IMU.Frequency rounded to {freq} Hz: legacy ORB-SLAM3 settings need an integer")
    else:
        freq = fnum(rate)
    head = ctx.header(
        f"ORB-SLAM3 IMU settings (merge into your settings yaml; written for settings {settings!r}), by imunoise",
        _units_lines(rate_text)
        + [
            "ORB-SLAM3 discretises itself (Tracking.cc: sf = sqrt(IMU.Frequency); Ng*sf, Na*sf, Ngw/sf, Naw/sf)",
            "IMU.Frequency is a real for File.version \"1.0\" settings (Settings.cc), an integer for legacy ones "
            "(the settings option)",
        ],
    )
    body = (
        f"IMU.NoiseGyro: {fnum(gn.value)}  # gyro N [rad/s/sqrt(Hz)]\n"
        f"IMU.NoiseAcc: {fnum(an.value)}  # accel N [m/s^2/sqrt(Hz)]\n"
        f"IMU.GyroWalk: {fnum(gk.value)}  # gyro K [rad/s^2/sqrt(Hz)]\n"
        f"IMU.AccWalk: {fnum(ak.value)}  # accel K [m/s^3/sqrt(Hz)]\n"
        f"IMU.Frequency: {freq}  # [Hz]\n"
    )
    return "%YAML:1.0\n" + comment_block(head, "#") + "\n" + body


def basalt(ctx: Context) -> str:
    """Basalt calibration JSON (cereal, under ``value0``): the IMU keys, each a 3-vector.

    JSON has no comments, so the header goes into a ``_comment`` list *after* ``value0``. Basalt
    loads the file with cereal's unnamed ``archive(calib)``, which takes the first member of the
    top-level object by position, whatever its name (cereal's JSONInputArchive searches by name
    only for named values): ``value0`` must come first. A member after it is never read. Inside
    ``value0`` cereal finds the fields by name. Basalt's ``*_noise_std`` / ``*_bias_std`` are
    ``Vec3`` in current versions; with the default combine=max the three entries are equal.
    """
    gn, gk, an, ak = _four(ctx)
    rate, rate_text = ctx.rate(KALIBR_RATE)

    def vec(p):
        return [float(x) for x in p.value] if isinstance(p.value, list) else [float(p.value)] * 3

    head = ctx.header(
        "Basalt IMU calibration fields (merge into your calib json under value0), written by imunoise",
        _units_lines(rate_text)
        + ["Basalt discretises itself: dicrete_time_gyro_noise_std() = gyro_noise_std * sqrt(imu_update_rate)"],
    )
    doc = {  # value0 first: cereal reads the unnamed top-level value by position
        "value0": {
            "imu_update_rate": float(rate),
            "accel_noise_std": vec(an),
            "gyro_noise_std": vec(gn),
            "accel_bias_std": vec(ak),
            "gyro_bias_std": vec(gk),
        },
        "_comment": head,
    }
    return json.dumps(doc, indent=4) + "\n"
