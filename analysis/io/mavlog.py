"""ArduPilot DataFlash logs (``.bin``) and MAVLink telemetry logs (``.tlog``) through ``pymavlink``.

DataFlash (registry name ``dataflash``)
    ``IMU`` messages (ArduPilot LogStructure.h: ``TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,...``
    in us, rad/s, m/s^2, degC; older logs have no ``I`` and log ``IMU2``/``IMU3`` for further
    IMUs). ``pymavlink.DFReader_binary`` parses the FMT messages and indexes every message's
    offset; the IMU records are then gathered from the memory-mapped file with one numpy
    structured view instead of unpacking them one by one in Python.
    ArduPilot logs IMU at the loop rate it is set to (INS_LOG_BAT_* batch sampling and ISBD are
    not read here).

tlog (registry name ``tlog``)
    Each MAVLink packet is preceded by its receive time (big-endian uint64, us); ``pymavlink``'s
    ``mavlogfile`` reads them. IMU messages: ``HIGHRES_IMU`` (float SI, ``time_usec``; only
    samples whose ``fields_updated`` marks all six as fresh, when the sender sets it),
    ``SCALED_IMU``/``SCALED_IMU2``/``SCALED_IMU3`` (int16 mG and mrad/s, ``time_boot_ms``; an
    integer grid the analysis sees as quantization) and, only when asked for by
    ``message="RAW_IMU"``, ``RAW_IMU`` read with ArduPilot's scaling (mG, mrad/s; other
    autopilots fill it with raw ADC counts). Times are the sensor's, not the receive times.
    Telemetry streams are rate-limited (often 10-50 Hz), so tau starts high.

Options
-------
instance : int, optional
    Which IMU (DataFlash ``I`` or IMU/IMU2/IMU3; tlog ``HIGHRES_IMU.id`` or SCALED_IMU/2/3).
message : str, optional
    tlog: ``HIGHRES_IMU``, ``SCALED_IMU``, ``SCALED_IMU2``, ``SCALED_IMU3`` or ``RAW_IMU``;
    DataFlash: ``IMU``, ``IMU2`` or ``IMU3`` (the message name; IMU2/IMU3 are older logs' further IMUs).
system : int, optional
    tlog: MAVLink system id, when several vehicles are in one log.

With several IMU streams and no choice an :class:`~analysis.errors.InputError` lists them and
says how to choose, in the command line's spelling: ``imunoise analyze LOG --topic NAME`` sets
``message``, ``-O instance=N`` and ``-O system=N`` the others. Axes
are the autopilot's body frame (x forward, y right, z down). Times are seconds relative to the
first sample (``meta["t0_us"]``).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.io import _common
from imunoise.analysis.io._common import head
from imunoise.analysis.si import ACCEL_UNITS, GYRO_UNITS  # SCALED_IMU's mG and mrad/s
from imunoise.analysis.types import CHANNELS, Recording

DF_HEAD = b"\xa3\x95"
DF_TYPES = ("IMU", "IMU2", "IMU3")
#: the options as the errors name them (``imunoise analyze --topic`` maps to ``message``)
HOW = {"message": "--topic NAME (reader option message=NAME)",
       "instance": "-O instance=N (reader option instance=N)",
       "system": "-O system=N (reader option system=N)"}
IMU_FIELDS = ("GyrX", "GyrY", "GyrZ", "AccX", "AccY", "AccZ")
TLOG_TYPES = ("HIGHRES_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3")


# ---------------------------------------------------------------------------- sniffing ----
def sniff_dataflash(path) -> bool:
    """A DataFlash log starts with the FMT message that defines FMT: A3 95 80, type 0x80, length 89."""
    h = head(path, 5)
    return len(h) == 5 and h[:3] == DF_HEAD + b"\x80" and h[3] == 0x80 and h[4] == 89


def sniff_tlog(path) -> bool:
    """Three consecutive records of 8-byte time + a MAVLink 1 (0xFE) or 2 (0xFD) packet."""
    h = head(path, 1024)
    pos, ok = 0, 0
    while ok < 3 and pos + 10 <= len(h):
        magic = h[pos + 8]
        if magic == 0xFE:
            size = 8 + 6 + h[pos + 9] + 2
        elif magic == 0xFD and pos + 11 <= len(h):
            size = 8 + 10 + h[pos + 9] + 2 + (13 if h[pos + 10] & 0x01 else 0)
        else:
            return False
        pos += size
        ok += 1
    return ok >= 1 and (ok == 3 or pos >= len(h))


def sniff(path) -> bool:
    return sniff_dataflash(path) or sniff_tlog(path)


#: options of :func:`read` (forwarded to read_dataflash or read_tlog, each using its own)
OPTIONS = ("instance", "message", "system")


def read(path, **options) -> Recording:
    """Read a DataFlash or tlog file, whichever it is."""
    if sniff_dataflash(path):
        return read_dataflash(path, **options)
    if sniff_tlog(path):
        return read_tlog(path, **options)
    raise InputError(path, "neither an ArduPilot DataFlash log (.bin) nor a MAVLink telemetry log (.tlog)")


# --------------------------------------------------------------------------- DataFlash ----
_NP_OF_STRUCT = {"b": "i1", "B": "u1", "h": "<i2", "H": "<u2", "i": "<i4", "I": "<u4", "q": "<i8",
                 "Q": "<u8", "f": "<f4", "d": "<f8", "s": "S"}


def _dtype(fmt) -> np.dtype:
    """numpy dtype of a DataFlash record payload from pymavlink's struct string (packed, LE)."""
    names, formats, offsets, off = [], [], [], 0
    codes = re.findall(r"(\d*)([a-zA-Z])", fmt.msg_struct.lstrip("<"))
    if len(codes) != len(fmt.columns):
        raise ValueError(f"{fmt.name}: {len(codes)} fields but {len(fmt.columns)} columns")
    for col, (cnt, c) in zip(fmt.columns, codes):
        if c == "s":
            np_t = f"S{int(cnt or 1)}"
        else:
            np_t = np.dtype(_NP_OF_STRUCT[c])
            if cnt:
                np_t = (np_t, int(cnt))
        dt = np.dtype(np_t)
        names.append(col)
        formats.append(dt)
        offsets.append(off)
        off += dt.itemsize
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": off})


def read_dataflash(path, *, instance: int | None = None, message: str | None = None, progress=None,
                   **_ignored) -> Recording:
    from pymavlink import DFReader

    p = Path(path)
    if not sniff_dataflash(p):
        raise InputError(p, "not an ArduPilot DataFlash log (no FMT header)")
    if message is not None and message not in DF_TYPES:
        raise InputError(p, f"message must be one of {', '.join(DF_TYPES)} (DataFlash IMU messages), not {message!r}")
    if progress:
        progress(0.0, "indexing DataFlash log")
    class _Index(DFReader.DFReader_binary):
        # pymavlink's init_clock parses every message (in Python) looking for a GPS time base when
        # the log has none; we take TimeUS from the records themselves and need only the index.
        def init_clock(self):
            self.clock = DFReader.DFReaderClock_usec()

    try:
        with _common.captured_stdout() as printed:  # pymavlink prints a line per bad header it skips
            dfr = _Index(str(p), zero_time_base=True)
    except Exception as e:
        raise InputError(p, f"cannot parse the DataFlash log: {' '.join(str(e).split()) or type(e).__name__}") from None
    try:
        return _dataflash_records(p, dfr, instance, message, progress, printed.getvalue())
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - a damaged FMT record (ValueError from its dtype, ...)
        raise InputError(p, f"cannot read the DataFlash IMU records: {' '.join(str(e).split())[:150] or type(e).__name__}") from None
    finally:
        try:
            dfr.data_map.close()
            dfr.filehandle.close()
        except Exception:  # noqa: S110 - best effort; pymavlink keeps them private
            pass


def _dataflash_records(p: Path, dfr, instance, message, progress, printed: str) -> Recording:
    """The IMU records of an indexed log (the rest of :func:`read_dataflash`)."""
    streams = {}  # (name, instance) -> structured array
    buf = np.frombuffer(dfr.data_map, dtype=np.uint8)
    for mtype, fmt in dfr.formats.items():
        if not re.fullmatch(r"IMU[23]?", fmt.name or "") or (message is not None and fmt.name != message):
            continue
        offs = np.asarray(dfr.offsets[mtype], dtype=np.int64)
        if not len(offs):
            continue
        if not all(c in fmt.colhash for c in IMU_FIELDS):
            raise InputError(p, f"{fmt.name} messages lack {', '.join(c for c in IMU_FIELDS if c not in fmt.colhash)}")
        dt = _dtype(fmt)
        offs = offs[offs + fmt.len <= len(buf)]  # a record cut off at the end of the file
        rows = buf[(offs[:, None] + 3 + np.arange(dt.itemsize)[None, :])]
        rec = rows.view(dt)[:, 0]
        if "I" in fmt.colhash:
            for i in np.unique(rec["I"]):
                streams[(fmt.name, int(i))] = rec[rec["I"] == i]
        else:
            streams[(fmt.name, {"IMU": 0, "IMU2": 1, "IMU3": 2}[fmt.name])] = rec
        bad = [c for c, mult in zip(fmt.columns, fmt.msg_mults) if c in IMU_FIELDS and mult not in (None, 1)]
        if bad:  # IMU fields are plain floats in every ArduPilot version we know
            raise InputError(p, f"{fmt.name}: unexpected scaled format for {', '.join(bad)}")
    if not streams:
        names = sorted({f.name for t, f in dfr.formats.items() if dfr.counts[t]})
        what = f"no {message} messages" if message is not None else "no IMU messages"
        raise InputError(p, f"{what}; the log has: {', '.join(names) or 'nothing'}")
    by_inst = {}
    for (name, i), rec in streams.items():
        by_inst.setdefault(i, []).append((name, rec))

    def describe():
        out = []
        for i in sorted(by_inst):
            for name, rec in by_inst[i]:
                tcol = "TimeUS" if "TimeUS" in rec.dtype.names else "TimeMS"
                tt = rec[tcol].astype(np.float64) * (1e-6 if tcol == "TimeUS" else 1e-3)
                rate = (len(tt) - 1) / (tt[-1] - tt[0]) if len(tt) > 1 and tt[-1] > tt[0] else float("nan")
                out.append(f"IMU instance {i} ({name}, {len(rec)} messages, {rate:.4g} Hz)")
        return ", ".join(out)

    if instance is None:
        if len(by_inst) > 1:
            raise InputError(p, f"several IMUs: {describe()}; choose one with {HOW['instance']}")
        instance = next(iter(by_inst))
    instance = int(instance)
    if instance not in by_inst:
        raise InputError(p, f"no IMU instance {instance}; the log has: {describe()}")
    name, rec = by_inst[instance][0]
    if "TimeUS" in rec.dtype.names:
        t_us = rec["TimeUS"].astype(np.int64)
    elif "TimeMS" in rec.dtype.names:
        t_us = rec["TimeMS"].astype(np.int64) * 1000
    else:
        raise InputError(p, f"{name} messages have no TimeUS or TimeMS column")
    data = np.empty((len(rec), 6))
    with np.errstate(invalid="ignore"):  # a damaged record's NaN stays NaN, without a warning
        for j, c in enumerate(IMU_FIELDS):
            data[:, j] = rec[c]
    temp = rec["T"].astype(np.float64) if "T" in rec.dtype.names else None
    notes = []
    if np.any(np.diff(t_us) < 0):
        notes.append("TimeUS is not monotonic (a reboot or a corrupt log?)")
    t0 = int(t_us[0])
    meta = {"format": "dataflash", "message": name, "instance": instance, "t0_us": t0,
            "frame": "ArduPilot body frame (x forward, y right, z down)", "notes": notes}
    skipped = sum(1 for ln in printed.splitlines() if ln.startswith("bad header"))
    if skipped:
        notes.append(f"{skipped} bytes without a valid record header were skipped (a corrupt log?)")
    if progress:
        progress(1.0, "read DataFlash log")
    return Recording(t=(t_us - t0) / 1e6, data=data, channels=CHANNELS, temp=temp, source=str(p), meta=meta)


# -------------------------------------------------------------------------------- tlog ----
def _tlog_records(data, ids: set, seen: dict):
    """Yield the MAVLink packets (bytes) whose message id is in ``ids``; count every id in ``seen``.

    The framing is walked here (8-byte time, then a MAVLink 1 or 2 packet whose length is in its
    header) so that packets we do not need are skipped unparsed; pymavlink decodes and CRC-checks
    the ones we keep. On a byte that starts no packet we step forward one byte, as mavlogfile does.
    """
    pos, n, skipped = 0, len(data), 0
    while pos + 8 + 8 <= n:
        magic = data[pos + 8]
        if magic == 0xFE:
            size = 6 + data[pos + 9] + 2
            msgid = data[pos + 13]
        elif magic == 0xFD:
            if pos + 18 > n:  # a MAVLink 2 header cut off at the end of the file
                break
            size = 10 + data[pos + 9] + 2 + (13 if data[pos + 10] & 0x01 else 0)
            msgid = data[pos + 15] | (data[pos + 16] << 8) | (data[pos + 17] << 16)
        else:
            pos += 1
            skipped += 1
            continue
        end = pos + 8 + size
        if end > n:
            break
        seen[msgid] = seen.get(msgid, 0) + 1
        if msgid in ids:
            yield data[pos + 8 : end]
        pos = end
    seen["_skipped_bytes"] = skipped


def read_tlog(path, *, message: str | None = None, instance: int | None = None, system: int | None = None,
              progress=None, **_ignored) -> Recording:
    import mmap

    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    p = Path(path)
    if not sniff_tlog(p):
        raise InputError(p, "not a MAVLink telemetry log (want 8-byte timestamps before MAVLink packets)")
    wanted = TLOG_TYPES + ("RAW_IMU",)
    if message is not None and message not in wanted:
        raise InputError(p, f"message must be one of {', '.join(wanted)}, not {message!r}")
    ids = {getattr(mavlink, f"MAVLINK_MSG_ID_{t}") for t in wanted}
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    groups: dict[tuple, list] = {}
    seen: dict = {}
    bad = 0
    with open(p, "rb") as f:
        try:
            data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        except ValueError:  # empty file
            raise InputError(p, "empty file") from None
        try:
            for k, pkt in enumerate(_tlog_records(data, ids, seen)):
                try:
                    msg = mav.decode(bytearray(pkt))
                except Exception:  # bad CRC or truncated packet: count, skip
                    bad += 1
                    continue
                typ = msg.get_type()
                if typ == "HIGHRES_IMU":
                    inst = int(getattr(msg, "id", 0) or 0)
                    row = (msg.time_usec, msg.xgyro, msg.ygyro, msg.zgyro, msg.xacc, msg.yacc, msg.zacc,
                           msg.temperature, msg.fields_updated)
                else:
                    inst = {"SCALED_IMU": 0, "RAW_IMU": int(getattr(msg, "id", 0) or 0),
                            "SCALED_IMU2": 1, "SCALED_IMU3": 2}[typ]
                    tt = msg.time_usec if typ == "RAW_IMU" else msg.time_boot_ms * 1000
                    row = (tt, msg.xgyro, msg.ygyro, msg.zgyro, msg.xacc, msg.yacc, msg.zacc,
                           getattr(msg, "temperature", 0), 0)
                groups.setdefault((typ, msg.get_srcSystem(), msg.get_srcComponent(), inst), []).append(row)
                if progress and k % 20000 == 0:
                    progress(0.5, "reading tlog")
        finally:
            data.close()
    seen_types = {}
    for mid, cnt in seen.items():
        if mid == "_skipped_bytes":
            continue
        cls = mavlink.mavlink_map.get(mid)
        name = cls.msgname if cls is not None else f"id {mid}"
        seen_types[name] = seen_types.get(name, 0) + cnt
    cands = {k: v for k, v in groups.items() if (k[0] != "RAW_IMU" or message == "RAW_IMU")}
    if message is not None:
        cands = {k: v for k, v in cands.items() if k[0] == message}
    if system is not None:
        cands = {k: v for k, v in cands.items() if k[1] == int(system)}
    if instance is not None:
        cands = {k: v for k, v in cands.items() if k[3] == int(instance)}

    def describe(gs):
        return ", ".join(f"{k[0]} (system {k[1]}, component {k[2]}, IMU {k[3]}: {len(v)} messages)"
                         for k, v in sorted(gs.items())) or "none"

    if not cands:
        other = ", ".join(f"{t} ({n})" for t, n in sorted(seen_types.items())) or "no MAVLink messages"
        raise InputError(p, f"no IMU messages matching the choice; IMU streams: {describe(groups)}; "
                            f"message types in the log: {other}")
    if len(cands) > 1:
        raise InputError(p, f"several IMU streams: {describe(cands)}; choose with {HOW['message']}, "
                            f"{HOW['instance']} or {HOW['system']}")
    (typ, sysid, compid, inst), rows = next(iter(cands.items()))
    a = np.asarray(rows, dtype=np.float64)
    t_us = np.asarray([r[0] for r in rows], dtype=np.int64)
    notes = []
    if bad:
        notes.append(f"{bad} IMU packets failed the MAVLink CRC check and were skipped")
    if seen.get("_skipped_bytes"):
        notes.append(f"{seen['_skipped_bytes']} bytes between records were skipped (corrupt or foreign data)")
    if typ == "HIGHRES_IMU":
        fu = a[:, 8].astype(np.int64)
        if np.any(fu):
            fresh = (fu & 0x3F) == 0x3F  # bits 0-5: xacc..zacc, xgyro..zgyro updated
            if not np.all(fresh):
                notes.append(f"{int(np.sum(~fresh))} HIGHRES_IMU messages without fresh gyro+accel dropped")
            a, t_us = a[fresh], t_us[fresh]
        gyro, acc = a[:, 1:4], a[:, 4:7]
        temp = a[:, 7]
    else:
        gyro, acc = a[:, 1:4] * GYRO_UNITS["mrad/s"], a[:, 4:7] * ACCEL_UNITS["mg"]
        temp = a[:, 7] * 0.01 if np.any(a[:, 7]) else None  # cdegC; 0 = not sent
        if typ == "RAW_IMU":
            notes.append("RAW_IMU read with ArduPilot's scaling (mG, mrad/s): other autopilots send raw counts")
    if len(t_us) == 0:
        raise InputError(p, f"{typ} has no usable samples")
    if np.any(np.diff(t_us) < 0):
        notes.append("sensor times are not monotonic (reboot, or packets from two links?)")
    t0 = int(t_us[0])
    meta = {"format": "tlog", "message": typ, "system": sysid, "component": compid, "instance": inst,
            "t0_us": t0, "frame": "MAVLink body frame (x forward, y right, z down)", "notes": notes}
    if progress:
        progress(1.0, "read tlog")
    return Recording(t=(t_us - t0) / 1e6, data=np.hstack([gyro, acc]), channels=CHANNELS,
                     temp=temp if temp is not None and np.all(np.isfinite(temp)) else None,
                     source=str(p), meta=meta)


__all__ = ["sniff", "read", "sniff_dataflash", "read_dataflash", "sniff_tlog", "read_tlog"]
