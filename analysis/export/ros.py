"""ROS ``sensor_msgs/Imu`` covariance diagonals.

Imu.msg: ``angular_velocity_covariance`` and ``linear_acceleration_covariance`` are float64[9],
row major about x, y, z, in (rad/s)^2 and (m/s^2)^2 *per message*; "if all you know is the
variance of each measurement ... put those along the diagonal". A sample of white noise of density
N taken at rate fs (with the sensor's anti-alias filter at fs/2, the Kalibr assumption) has
variance N^2 * fs, so the diagonal is (k*N)^2 * fs with k the inflation factor. The bias terms
(B, K) are not measurement noise and have no place in the message.
"""

from __future__ import annotations

from ._common import Context, comment_block, fnum

ROS_RATE = 100.0


def _diag(v) -> list[float]:
    d = v if isinstance(v, list) else [v, v, v]
    m = [0.0] * 9
    m[0], m[4], m[8] = d
    return m


def ros(ctx: Context) -> str:
    if not (ctx.sensors["gyro"] or ctx.sensors["accel"]):
        ctx.require_sensors("gyro")
    fs, rate_text = ctx.rate(ROS_RATE, "message rate")
    out = []
    for sensor, field, unit in (
        ("gyro", "angular_velocity", "(rad/s)^2"),
        ("accel", "linear_acceleration", "(m/s^2)^2"),
    ):
        if not ctx.sensors[sensor]:
            ctx.notes.append(f"{field}_covariance not written: the analysis has no {sensor} channels")
            continue
        p = ctx.pick(sensor, "N", required=True)
        var = [x * x * fs for x in p.value] if isinstance(p.value, list) else p.value * p.value * fs
        std = [x**0.5 for x in var] if isinstance(var, list) else var**0.5
        out.append(f"{field}_covariance: [{', '.join(fnum(x) for x in _diag(var))}]  # {unit}, row major x y z\n")
        out.append(
            f"{field}_stdev: "
            + (f"[{', '.join(fnum(x) for x in std)}]" if isinstance(std, list) else fnum(std))
            + f"  # per-message std, sqrt of the diagonal ({unit[1:-3]})\n"
        )
    head = ctx.header(
        "ROS sensor_msgs/Imu covariance diagonals, written by imunoise",
        [
            "units: covariances per message, (rad/s)^2 and (m/s^2)^2, row major about x, y, z",
            "conversion: diagonal = (inflation*N)^2 * rate (white noise of density N sampled at the message rate); "
            "bias instability and random walk are not measurement noise and are not included",
            f"rate: {rate_text}",
            "orientation_covariance is not written: set its element 0 to -1 if your driver gives no orientation",
        ],
    )
    return comment_block(head, "#") + f"rate_hz: {fnum(fs)}\n" + "".join(out)
