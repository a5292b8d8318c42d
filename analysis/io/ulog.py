"""PX4 ULog (``.ulg``) IMU data through ``pyulog``.

Streams (``topic=`` chooses one; without it the log's only stream set is used, or the only one
that gives both gyro and accel; with several such, or several and none complete, the reader
refuses and lists them):

1. ``sensor_gyro_fifo`` + ``sensor_accel_fifo``: the raw FIFO samples (SDLOG_PROFILE "raw FIFO"):
   ``samples`` valid int16 values per message in ``x[32] y[32] z[32]``, times ``scale`` (rad/s,
   m/s^2), ``dt`` us apart; ``timestamp_sample`` is taken as the time of the newest sample (PX4
   drivers stamp the FIFO read), so sample i of n is at ``timestamp_sample - (n-1-i) dt``.
2. ``sensor_gyro`` + ``sensor_accel``: one (averaged) sample per message, ``x y z`` at
   ``timestamp_sample``, with ``temperature`` (degC).
3. ``sensor_combined``: ``gyro_rad[3]`` at ``timestamp`` and ``accelerometer_m_s2[3]`` at
   ``timestamp + accelerometer_timestamp_relative`` (the primary IMU, filtered and decimated by
   PX4: the least raw of the three).

Options
-------
topic : str, optional
    ``"sensor_gyro_fifo"``, ``"sensor_gyro"`` or ``"sensor_combined"`` (the accel partner comes
    along), or ``"sensor_accel_fifo"`` / ``"sensor_accel"`` for accel only.
instance : int, optional
    The ``multi_id`` of the sensor (sensor_gyro 0, 1, 2 for several IMUs). With several and no
    choice an :class:`~analysis.errors.InputError` lists them.

On the command line these are ``imunoise analyze LOG.ulg --topic NAME -O instance=N``. A log
without IMU data is refused with the names of the messages it does hold.
progress : callable, optional
    ``progress(fraction, message)``.

Gyro and accel streams with different timestamps are put on one time base without inventing
samples: the slower stream's times are kept and the faster stream is averaged over each slower
sample's interval (a box average preserves the Allan variance at tau >= that interval; picking
nearest samples instead would alias the white noise and inflate N). The choice is recorded in
``meta["notes"]``. Times are seconds relative to the first sample (``meta["t0_us"]`` is that
sample's PX4 boot time in us). Axes are PX4's FRD body frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.io import _common
from imunoise.analysis.types import Recording

MAGIC = b"ULog\x01\x12\x35"
STREAMS = {
    "sensor_gyro_fifo": ("sensor_gyro_fifo", "sensor_accel_fifo"),
    "sensor_gyro": ("sensor_gyro", "sensor_accel"),
    "sensor_combined": ("sensor_combined", None),
    "sensor_accel_fifo": (None, "sensor_accel_fifo"),
    "sensor_accel": (None, "sensor_accel"),
}
ALL_TOPICS = sorted({t for pair in STREAMS.values() for t in pair if t})


#: how the options are spelt in the errors (the CLI's --topic maps to ``topic``)
HOW_TOPIC = "--topic NAME (reader option topic=NAME)"
HOW_INSTANCE = "-O instance=N (reader option instance=N)"


class _Seen(list):
    """pyulog's message filter (it only asks ``name in filter``) that also remembers every logged
    message name it was asked about, so an error can say what the log holds."""

    def __init__(self, names):
        super().__init__(names)
        self.seen: dict[str, int] = {}

    def __contains__(self, name) -> bool:
        self.seen[name] = self.seen.get(name, 0) + 1
        return super().__contains__(name)


def sniff(path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(7) == MAGIC
    except OSError:
        return False


def _col(d: dict, name: str, p: Path, topic: str) -> np.ndarray:
    if name not in d:
        raise InputError(p, f"{topic} has no field {name!r} (fields: {', '.join(sorted(d))})")
    return d[name]


def _fifo(d: dict, p: Path, topic: str):
    """Expand FIFO messages into samples: times in us (int64) and (n, 3) values."""
    k = _col(d, "samples", p, topic).astype(np.int64)
    width = 0
    while f"x[{width}]" in d:
        width += 1
    if width == 0:
        raise InputError(p, f"{topic} has no x[] samples")
    if np.any(k > width) or np.any(k < 0):
        raise InputError(p, f"{topic}: 'samples' exceeds the {width} values a message holds")
    scale = _col(d, "scale", p, topic).astype(np.float64)
    dt = _col(d, "dt", p, topic).astype(np.float64)
    ts = (_col(d, "timestamp_sample", p, topic) if "timestamp_sample" in d else d["timestamp"]).astype(np.int64)
    idx = np.arange(width)
    mask = idx[None, :] < k[:, None]
    # sample i of k is (k-1-i) dt before the message's timestamp_sample (us, rounded to the us)
    t = ts[:, None] - np.rint((k[:, None] - 1 - idx[None, :]) * dt[:, None]).astype(np.int64)
    vals = []
    for axis in "xyz":
        raw = np.stack([d[f"{axis}[{i}]"] for i in range(width)], axis=1).astype(np.float64)
        vals.append((raw * scale[:, None])[mask])
    return t[mask], np.column_stack(vals)


def _plain(d: dict, p: Path, topic: str):
    ts = (d["timestamp_sample"] if "timestamp_sample" in d else d["timestamp"]).astype(np.int64)
    with np.errstate(invalid="ignore"):  # a damaged message's NaN stays NaN, without a warning
        v = np.column_stack([_col(d, a, p, topic).astype(np.float64) for a in "xyz"])
        temp = d["temperature"].astype(np.float64) if "temperature" in d else None
    return ts, v, temp


def _combine(tg, g, ta, a):
    """One time base for a gyro and an accel stream (see the module doc)."""
    notes = []
    if len(tg) == len(ta):
        tol = 0.25 * np.median(np.diff(tg)) if len(tg) > 1 else 0
        if np.all(np.abs(tg - ta) <= tol):  # sampled together (same IMU, same ODR): pair them
            return tg, np.hstack([g, a]), notes
    slow_is_g = len(tg) <= len(ta)
    ts, vs, tf, vf = (tg, g, ta, a) if slow_is_g else (ta, a, tg, g)
    period = np.median(np.diff(ts)) if len(ts) > 1 else 1.0
    lo = np.searchsorted(tf, ts - period / 2, side="right")
    hi = np.searchsorted(tf, ts + period / 2, side="right")
    cnt = hi - lo
    keep = cnt > 0
    csum = np.vstack([np.zeros((1, vf.shape[1])), np.cumsum(vf, axis=0)])
    avg = (csum[hi[keep]] - csum[lo[keep]]) / cnt[keep][:, None]
    slow, fast = ("gyro", "accel") if slow_is_g else ("accel", "gyro")
    notes.append(
        f"{fast} samples ({len(tf)}) averaged over each {slow} sample's interval ({len(ts)} samples, "
        f"median {period:g} us apart) to share its time base"
    )
    if not np.all(keep):
        notes.append(f"{int(np.sum(~keep))} {slow} samples had no {fast} sample in their interval and were dropped")
    t = ts[keep]
    data = np.hstack([vs[keep], avg]) if slow_is_g else np.hstack([avg, vs[keep]])
    return t, data, notes


def read(path, *, topic: str | None = None, instance: int | None = None, progress=None, **_ignored) -> Recording:
    """Read PX4 IMU samples from a ULog file (see the module doc)."""
    from pyulog import ULog

    p = Path(path)
    if not sniff(p):
        raise InputError(p, "not a ULog file (no 'ULog' header)")
    if topic is not None and topic not in STREAMS:
        raise InputError(p, f"topic must be one of {', '.join(STREAMS)}, not {topic!r}")
    if progress:
        progress(0.0, "parsing ULog")
    wanted = _Seen(ALL_TOPICS)
    try:
        with _common.captured_stdout() as printed:  # pyulog prints its warnings about a corrupt file
            ulog = ULog(str(p), wanted)
    except Exception as e:  # pyulog raises ULogException, struct.error, IndexError on bad files
        raise InputError(p, f"cannot parse the ULog: {' '.join(str(e).split()) or type(e).__name__}") from None
    if progress:
        progress(0.8, "parsed ULog")
    present: dict[str, dict[int, dict]] = {}
    for ds in ulog.data_list:
        if len(ds.data.get("timestamp", ())):
            present.setdefault(ds.name, {})[ds.multi_id] = ds.data
    if not present:
        raise InputError(p, f"no IMU data: the log has none of {', '.join(ALL_TOPICS)} with samples; "
                            f"it holds: {_logged(wanted.seen, ulog)} (set SDLOG_PROFILE to log sensor data)")
    notes: list[str] = []
    if "corrupt" in printed.getvalue().lower():  # pyulog skipped what it could not parse
        notes.append("pyulog reports file corruption (unparsable records were skipped)")
    if topic is None:
        topic = _choose(p, present, instance, notes)
    gname, aname = STREAMS[topic]
    names = [n for n in (gname, aname) if n]
    if not any(n in present for n in names):
        raise InputError(p, f"no {topic} in the log; it has: {_describe(present)}")
    instances = sorted(set().union(*(present.get(n, {}).keys() for n in names)))
    if instance is None:
        if len(instances) > 1:
            raise InputError(p, f"several IMU instances: {_describe({n: present[n] for n in names if n in present})}; "
                                f"choose one with {HOW_INSTANCE}")
        instance = instances[0]
    instance = int(instance)
    got = {n: present.get(n, {}).get(instance) for n in names}
    if all(v is None for v in got.values()):
        raise InputError(p, f"no instance {instance} of {topic}; the log has: {_describe(present)}")
    temp = None
    streams = {}
    for role, name in (("gyro", gname), ("accel", aname)):
        d = got.get(name) if name else None
        if d is None:
            if name:
                notes.append(f"{name} instance {instance} is not in the log: no {role} channels")
            continue
        if name == "sensor_combined":
            tg = d["timestamp"].astype(np.int64)
            g = np.column_stack([_col(d, f"gyro_rad[{i}]", p, name) for i in range(3)]).astype(np.float64)
            a = np.column_stack([_col(d, f"accelerometer_m_s2[{i}]", p, name) for i in range(3)]).astype(np.float64)
            rel = d.get("accelerometer_timestamp_relative")
            ok = np.ones(len(tg), bool) if rel is None else rel.astype(np.int64) != 0x7FFFFFFF
            if not np.all(ok):
                notes.append(f"{int(np.sum(~ok))} sensor_combined samples without a valid accel dropped")
            streams = {"gyro": (tg[ok], g[ok]), "accel": (tg[ok], a[ok])}
            break
        if name.endswith("_fifo"):
            t, v = _fifo(d, p, name)
        else:
            t, v, tmp = _plain(d, p, name)
            if role == "gyro" or temp is None:
                temp = (t, tmp) if tmp is not None else temp
        order = np.argsort(t, kind="stable")
        streams[role] = (t[order], v[order])
    if "gyro" in streams and "accel" in streams:
        (tg, g), (ta, a) = streams["gyro"], streams["accel"]
        t, data, more = _combine(tg, g, ta, a)
        notes += more
        channels = ("gx", "gy", "gz", "ax", "ay", "az")
    elif "gyro" in streams:
        t, data = streams["gyro"]
        channels = ("gx", "gy", "gz")
    else:
        t, data = streams["accel"]
        channels = ("ax", "ay", "az")
    if len(t) == 0:
        raise InputError(p, f"{topic} instance {instance} holds no samples")
    temps = None
    if temp is not None:
        tt, tv = temp
        temps = np.interp(t, tt, tv) if len(tt) > 1 else np.full(len(t), tv[0])
        temps = None if not np.any(np.isfinite(temps)) else temps
    t0 = int(t[0])
    meta = {
        "format": "ulog",
        "topic": topic,
        "instance": instance,
        "t0_us": t0,
        "frame": "PX4 FRD body frame",
        "notes": notes,
        "sys_name": ulog.msg_info_dict.get("sys_name"),
        "ver_hw": ulog.msg_info_dict.get("ver_hw"),
    }
    if progress:
        progress(1.0, "read ULog")
    return Recording(t=(t - t0) / 1e6, data=data, channels=channels, temp=temps, source=str(p), meta=meta)


def _sets(have) -> list[tuple[str, str]]:
    """The stream sets among the message names ``have``: (the topic option choosing it, what it gives)."""
    out = []
    for g, a in (("sensor_gyro_fifo", "sensor_accel_fifo"), ("sensor_gyro", "sensor_accel")):
        if g in have:
            out.append((g, "gyro + accel" if a in have else "gyro only"))
        elif a in have:
            out.append((a, "accel only"))
    if "sensor_combined" in have:
        out.append(("sensor_combined", "gyro + accel"))
    return out


def _choose(p: Path, present: dict, instance, notes: list) -> str:
    """The stream set to read when no topic was given: the only one, or the only one with both
    gyro and accel; else an InputError listing them and how to choose."""
    have = {n for n, ids in present.items() if instance is None or int(instance) in ids} or set(present)
    cands = _sets(have)
    if len(cands) == 1:
        return cands[0][0]
    full = [c for c, what in cands if what == "gyro + accel"]
    if len(full) == 1:
        others = ", ".join(f"{c} ({what})" for c, what in cands if c != full[0])
        notes.append(f"{full[0]} read: the only stream set with both gyro and accel (also in the log: {others}; "
                     f"choose with {HOW_TOPIC})")
        return full[0]

    def members(c):
        g, a = STREAMS[c]
        return _describe({n: present[n] for n in (g, a) if n and n in present})

    listed = "; ".join(f"{c}: {what}: {members(c)}" for c, what in cands)
    why = "several stream sets with gyro and accel" if full else "several IMU streams, none with both gyro and accel"
    raise InputError(p, f"{why}: {listed}; choose one with {HOW_TOPIC}, NAME one of {', '.join(c for c, _ in cands)}")


def _logged(seen: dict, ulog) -> str:
    """The message names the log subscribes (with their instance counts), else its formats."""
    names = dict(seen)
    if not names:  # a pyulog that no longer asks the filter per message: the defined formats
        names = {n: 0 for n in getattr(ulog, "message_formats", {}) or {}}
    if not names:
        return "no logged messages"
    shown = sorted(names)
    more = len(shown) - 60
    text = ", ".join(f"{n} ({names[n]} instances)" if names[n] > 1 else n for n in shown[:60])
    return text + (f" and {more} more" if more > 0 else "")


def _describe(present: dict) -> str:
    parts = []
    for name in sorted(present):
        for mid, d in sorted(present[name].items()):
            ts = d["timestamp"]
            rate = (len(ts) - 1) / ((ts[-1] - ts[0]) * 1e-6) if len(ts) > 1 and ts[-1] > ts[0] else float("nan")
            dev = d.get("device_id")
            dev = f", device {int(dev[0])}" if dev is not None and len(dev) else ""
            parts.append(f"{name} instance {mid} ({len(ts)} messages, {rate:.4g} Hz{dev})")
    return ", ".join(parts)
