"""Generic CSV: any delimited text with a time column and gyro/accel columns, in any common units.

Options (all optional; what is not given is inferred, and every inference is recorded in
``meta["inferred"]`` so a report can show it):

- ``columns``: which file column holds what, ``{"t": "time", "gx": "GyroX", ...}`` (names or
  0-based indices), or the same as a string ``"t=time,gx=GyroX,..."`` (command-line friendly).
  Without it, names are matched against common spellings: ``gx``, ``gyro_x``, ``gyr_x``, ``wx``,
  ``omega_x``, ``angular_velocity.x`` (``rostopic echo -p``), ``ax``, ``acc_x``, ``accel_x``,
  ``linear_acceleration.x``, ``t``, ``time``, ``timestamp``, ``%time``, ``temp``, ``temperature``...
- ``time_unit``: ``s``, ``ms``, ``us``, ``ns``. Else from the column name (``time_ns``,
  ``timestamp [us]``), else from the median step (<= 1: s, <= 1e3: ms, <= 1e6: us, else ns),
  noted in ``meta["inferred"]``.
- ``gyro_unit``: ``rad/s`` (default), ``deg/s`` (``dps``), ``mrad/s``, ``deg/h``, ``rpm``;
  ``accel_unit``: ``m/s^2`` (default), ``g``, ``mg``, ``ug``; ``g0`` the standard gravity used
  for g units (9.80665 m/s^2). Units in the column names are used when the option is not given:
  in brackets (``gyro_x [deg/s]``, ``acc_x (g)``) or as a suffix (``acc_x_mg``, ``acc_x_g``,
  ``acc_x_ug``, ``acc_x_m_s2``, ``gyro_x_dps``, ``gyro_x_deg_s``, ``gyro_x_rad_s``); a unit of the
  wrong kind (``gyro_x_g``) or one the reader does not know is an error, never guessed.
- ``delimiter``: inferred from the header (``,``, ``;``, tab, ``|``, space) when not given.
- ``header``: ``True`` (default) or ``False`` (then ``columns`` uses indices);
  ``skip_rows``: lines to skip before the header.
- ``rate_hz``: when the file has no time column, ``t = k / rate_hz``.

Without a column map, no column is dropped silently: two columns that name the same channel
(``gyro_x`` and ``gyro_x_dps``) are an error, and so is a column that looks like a channel (a gyro
or accel word and an axis: ``gyro_x_raw``, ``AccX (counts)``) when the reader cannot map it and
the recording would lack that channel; the message names the columns and asks for a column map.
Columns that are no channel (``gyro_temp``, ``acc_norm``) are ignored.

Timestamps are returned relative to the first sample when they are epoch-like (ns or us
integers); the first raw value is kept in ``meta["t0_raw"]``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.io import _common
from imunoise.analysis.io._fastcsv import Group, data_lines, read_numeric
from imunoise.analysis.si import G0, G_UNITS, GYRO_UNITS, TIME_UNITS, canonical_unit, guess_time_unit  # noqa: F401 - re-exported
from imunoise.analysis.types import CHANNELS, Recording

NAME = "generic-csv"

ACCEL_UNITS = {"m/s^2": 1.0, **dict.fromkeys(G_UNITS)}  # g-based: factor from g0 (_accel_factor)

_AXES = "xyz"
_GYRO_STEMS = ("g", "gyro", "gyr", "gyroscope", "w", "omega", "angular_velocity", "rate", "w_rs_s", "gyro_rad",
               "angvel", "ang_vel")
_ACCEL_STEMS = ("a", "acc", "accel", "accelerometer", "linear_acceleration", "a_rs_s", "accelerometer_m_s2",
                "lin_acc", "linacc", "f", "specific_force")
_TIME_NAMES = ("t", "time", "timestamp", "stamp", "header_stamp", "time_s", "t_s", "sec", "seconds",
               "time_ns", "t_ns", "timestamp_ns", "time_us", "t_us", "timestamp_us", "time_ms", "t_ms")
_TEMP_NAMES = ("temp", "temperature", "temp_c", "imu_temp", "temperature_c", "t_degc")

_UNIT_WORDS = {
    # gyro
    "rad/s": ("gyro", "rad/s"), "rad s^-1": ("gyro", "rad/s"), "rads": ("gyro", "rad/s"),
    "deg/s": ("gyro", "deg/s"), "dps": ("gyro", "deg/s"), "°/s": ("gyro", "deg/s"), "degs": ("gyro", "deg/s"),
    "mrad/s": ("gyro", "mrad/s"), "deg/h": ("gyro", "deg/h"), "rpm": ("gyro", "rpm"),
    # accel
    "m/s^2": ("accel", "m/s^2"), "m/s2": ("accel", "m/s^2"), "m s^-2": ("accel", "m/s^2"),
    "m_s2": ("accel", "m/s^2"), "mps2": ("accel", "m/s^2"),
    "g": ("accel", "g"), "mg": ("accel", "mg"), "ug": ("accel", "ug"), "µg": ("accel", "ug"),
    # time
    "s": ("time", "s"), "sec": ("time", "s"), "ms": ("time", "ms"), "us": ("time", "us"), "µs": ("time", "us"),
    "ns": ("time", "ns"), "nsec": ("time", "ns"), "usec": ("time", "us"), "msec": ("time", "ms"),
}


def _norm(name: str) -> str:
    """Lower case, units in brackets removed, separators as ``_``, ROS ``field.`` prefix removed."""
    s = name.strip().strip('"').strip("'").lower()
    s = re.sub(r"\[(\d)\]", r"_\1", s)  # an index, PX4's gyro_rad[0], is part of the name
    s = re.sub(r"[\[(].*?[\])]", "", s).strip()
    s = s.lstrip("%#").strip()
    s = re.sub(r"[.\s\-/]+", "_", s)
    s = re.sub(r"_+", "_", s).strip("_")
    if s.startswith("field_"):
        s = s[6:]
    return s


def _unit_in_name(name: str) -> tuple[str, str] | None:
    """``(kind, unit)`` stated in a column name: ``[deg/s]``, ``(g)``, ``_mg`` suffix, ``time_ns``."""
    low = name.strip().strip('"').lower()
    m = re.search(r"[\[(]\s*([^\])]+?)\s*[\])]", re.sub(r"\[\d\]", "", low))  # not an index: gyro_rad[0]
    if m:
        u = m.group(1).strip()
        if u in _UNIT_WORDS:
            return _UNIT_WORDS[u]
        u2 = u.replace(" ", "")
        for k, v in _UNIT_WORDS.items():
            if k.replace(" ", "") == u2:
                return v
        return ("?", u)  # a unit we do not know: never guess
    m = _SUFFIX_RE.search(low)
    if m:
        return _SUFFIX_UNITS[m.group(1)]
    return None


#: unit suffixes of column names (``acc_x_mg``, ``gyro_x_dps``, ``gyro_x_deg/s``, ``time_ns``),
#: matched at the end of the lower-cased name; the leftmost match wins, so ``_deg_s`` is deg/s,
#: never a time in s
_SUFFIX_UNITS = {
    "dps": ("gyro", "deg/s"), "degs": ("gyro", "deg/s"), "deg_s": ("gyro", "deg/s"), "deg/s": ("gyro", "deg/s"),
    "degps": ("gyro", "deg/s"), "rads": ("gyro", "rad/s"), "rad_s": ("gyro", "rad/s"), "rad/s": ("gyro", "rad/s"),
    "radps": ("gyro", "rad/s"), "mrad_s": ("gyro", "mrad/s"), "mrad/s": ("gyro", "mrad/s"),
    "deg_h": ("gyro", "deg/h"), "deg/h": ("gyro", "deg/h"), "dph": ("gyro", "deg/h"), "rpm": ("gyro", "rpm"),
    "mg": ("accel", "mg"), "ug": ("accel", "ug"), "µg": ("accel", "ug"), "g": ("accel", "g"),
    "mps2": ("accel", "m/s^2"), "m_s2": ("accel", "m/s^2"), "m/s2": ("accel", "m/s^2"), "m_s_2": ("accel", "m/s^2"),
    "m/s^2": ("accel", "m/s^2"), "m_s^2": ("accel", "m/s^2"), "ms2": ("accel", "m/s^2"),
    "ns": ("time", "ns"), "us": ("time", "us"), "ms": ("time", "ms"), "s": ("time", "s"), "nsec": ("time", "ns"),
    "usec": ("time", "us"), "msec": ("time", "ms"), "sec": ("time", "s"),
}
_SUFFIX_RE = re.compile("_(" + "|".join(re.escape(k) for k in sorted(_SUFFIX_UNITS, key=len, reverse=True)) + ")$")
#: the same suffixes on a normalised name (:func:`_norm`: ``/`` as ``_``), stripped to find the channel
_NORM_SUFFIX_RE = re.compile("_(" + "|".join(sorted({re.escape(re.sub(r"[/]", "_", k)) for k, v in _SUFFIX_UNITS.items()
                                                       if v[0] != "time"}, key=len, reverse=True)) + ")$")


def _channel_of(raw: str) -> str | None:
    """The canonical name (``t``, ``gx``.., ``temp``) a column name stands for, with a unit suffix
    (``acc_x_mg``, ``gyro_x_dps``) or a unit in brackets (``gyro_x [deg/s]``) allowed; None if none."""
    n = _norm(raw)
    canon = ALIASES.get(n)
    if canon is None:
        m = _NORM_SUFFIX_RE.search(n)
        if m:
            canon = ALIASES.get(n[:m.start()])
            if canon in ("t", "temp"):
                canon = None  # a time or temperature "in mg" is no channel
    return canon


_GYRO_WORDS = ("gyro", "gyr", "gyros", "gyroscope", "omega", "angvel", "angular", "gyrox", "gyroy", "gyroz")
_ACCEL_WORDS = ("acc", "accel", "accl", "accelerometer", "acceleration", "linacc", "accelx", "accely", "accelz",
                "accx", "accy", "accz")


def _looks_like_channel(raw: str) -> str | None:
    """The channel (``gx``..``az``) an unmapped column name looks like (a gyro or accel word and an
    axis among its parts: ``gyro_x_raw``, ``accel_y_lsb``, ``AccX (counts)``), else None."""
    parts = [x for x in re.split(r"[^a-z0-9]+", raw.lower()) if x]
    sensor = axis = None
    for i, w in enumerate(parts):
        m = re.fullmatch(r"(gyro|gyr|gyroscope|omega|angvel|acc|accel|accl|accelerometer|linacc)([xyz])", w)
        if m:
            sensor, axis = ("g" if m.group(1) in _GYRO_WORDS else "a"), m.group(2)
            break
        if w in _GYRO_WORDS or w in _ACCEL_WORDS:
            sensor = "g" if w in _GYRO_WORDS else "a"
        elif sensor and w in ("x", "y", "z"):
            axis = w
            break
        elif sensor and w in ("0", "1", "2") and i > 0 and parts[i - 1] in _GYRO_WORDS + _ACCEL_WORDS:
            axis = "xyz"[int(w)]
            break
    return sensor + axis if sensor and axis else None


def _alias_map() -> dict[str, str]:
    """normalised column name -> canonical channel."""
    out = {}
    for j, ax in enumerate(_AXES):
        for stem in _GYRO_STEMS:
            for form in (f"{stem}_{ax}", f"{stem}{ax}", f"{stem}_{j}", f"{stem}{j}"):
                out.setdefault(form, "g" + ax)
        for stem in _ACCEL_STEMS:
            for form in (f"{stem}_{ax}", f"{stem}{ax}", f"{stem}_{j}", f"{stem}{j}"):
                out.setdefault(form, "a" + ax)
    # "g0" etc. collide with nothing; single-letter stems only in the xyz form
    for k in [k for k in out if re.fullmatch(r"[gwaf]_?\d", k)]:
        del out[k]
    for k in ("gyro_rad_0", "gyro_rad_1", "gyro_rad_2"):  # PX4 gyro_rad[0]
        out[k] = "g" + _AXES[int(k[-1])]
    for k in ("accelerometer_m_s2_0", "accelerometer_m_s2_1", "accelerometer_m_s2_2"):
        out[k] = "a" + _AXES[int(k[-1])]
    for t in _TIME_NAMES:
        out[t] = "t"
    for t in _TEMP_NAMES:
        out[t] = "temp"
    return out


ALIASES = _alias_map()


def _guess_delimiter(line: str) -> str:
    counts = {d: line.count(d) for d in (",", ";", "\t", "|")}
    d = max(counts, key=counts.get)
    if counts[d] > 0:
        return d
    if line.strip().count(" ") > 0:
        return " "
    return ","


def _parse_columns(columns) -> dict:
    if columns is None:
        return {}
    if isinstance(columns, str):
        out = {}
        for part in columns.split(","):
            if not part.strip():
                continue
            if "=" not in part:
                raise InputError("columns", f"expected key=column pairs like t=time,gx=GyroX; got {part!r}")
            k, v = part.split("=", 1)
            v = v.strip()
            out[k.strip().lower()] = int(v) if v.isdigit() else v
        return out
    return {str(k).lower(): v for k, v in dict(columns).items()}


def sniff(path) -> bool:
    """A text file whose first line maps to a time column and at least one channel."""
    data = _common.head(path, 8192)
    if not data or not _common.is_text(data):
        return False
    lines = _common.first_lines(data, 2)
    if len(lines) < 1:
        return False
    d = _guess_delimiter(lines[0])
    mapped = {_channel_of(c) for c in lines[0].split(d)}
    return "t" in mapped and bool(mapped & set(CHANNELS))


@dataclass
class Layout:
    """What the header and the options say about a file, before its rows are parsed: the file's
    columns, which go where (``groups`` for :mod:`imunoise.analysis.io._fastcsv`), the units known
    so far and what was inferred. :func:`read` and the bounded-memory reader
    (:mod:`imunoise.analysis.io.chunks`) both start here."""

    p: Path
    names: list
    groups: list
    skip: int
    delim: str
    channels: list
    chosen: dict
    units: dict
    inferred: dict
    time_col: str | None
    time_int: bool
    rate_hz: float | None
    g0: float

    def int_time_fault(self, e: InputError) -> bool:
        """``e`` is the parser's refusal of a value of the time column parsed as integers (a
        decimal further on: the whole-file reader parses the column again as floats)."""
        return self.time_int and "not an integer" in e.problem and e.column == self.time_col

    def float_time(self) -> None:
        """The time column parsed as floats after all (a later row is not an integer)."""
        self.groups[0] = Group("t", [self.time_col], flat=True)
        self.time_int = False


def read(path, *, columns=None, time_unit: str | None = None, gyro_unit: str | None = None,
         accel_unit: str | None = None, g0: float = G0, delimiter: str | None = None, header: bool = True,
         skip_rows: int = 0, rate_hz: float | None = None, progress=None, **_) -> Recording:
    """Read a generic CSV file (see the module docstring for the options)."""
    lay = layout(path, columns=columns, time_unit=time_unit, gyro_unit=gyro_unit, accel_unit=accel_unit, g0=g0,
                 delimiter=delimiter, header=header, skip_rows=skip_rows, rate_hz=rate_hz)
    try:
        arrays = read_numeric(lay.p, lay.names, lay.groups, skip_lines=lay.skip, delimiter=lay.delim,
                              progress=progress)
    except InputError as e:
        if lay.int_time_fault(e):
            lay.float_time()
            arrays = read_numeric(lay.p, lay.names, lay.groups, skip_lines=lay.skip, delimiter=lay.delim)
        else:
            raise
    if arrays["data"].shape[0] == 0:
        raise InputError(path, "header only: no samples")
    base = time_base(path, lay, arrays.get("t"))
    return block(path, lay, base, arrays, 0)


def layout(path, *, columns=None, time_unit: str | None = None, gyro_unit: str | None = None,
           accel_unit: str | None = None, g0: float = G0, delimiter: str | None = None, header: bool = True,
           skip_rows: int = 0, rate_hz: float | None = None, **_) -> Layout:
    """The file's :class:`Layout` from its first 64 KiB and the options (those of :func:`read`)."""
    _check_numbers(path, g0=g0, rate_hz=rate_hz, skip_rows=skip_rows)
    p = _common.check_file(path)
    data = _common.check_text(p, "a CSV text file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        text = data.decode("utf-8" if e.start >= len(data) - 4 else "latin-1", errors="replace")
    text_lines = text.lstrip("\ufeff").split("\n")
    if len(text_lines) <= skip_rows or not "".join(text_lines[skip_rows:]).strip():
        raise InputError(path, "no lines after the skipped rows")
    # blank lines before the header are skipped too
    hdr_idx = skip_rows
    while hdr_idx < len(text_lines) and not text_lines[hdr_idx].strip():
        hdr_idx += 1
    first = text_lines[hdr_idx].rstrip("\r")
    delim = delimiter or _guess_delimiter(first)
    raw_names = [c.strip().strip('"') for c in first.split(delim)]
    if not header:
        raw_names = [f"c{i}" for i in range(len(raw_names))]
    names = _unique(raw_names)
    cmap = _parse_columns(columns)
    for k in cmap:
        if k not in ("t",) + CHANNELS + ("temp",):
            raise InputError(path, f"unknown key {k!r} in the column map; use t, {', '.join(CHANNELS)}, temp")
    chosen: dict[str, str] = {}
    for k, v in cmap.items():
        if isinstance(v, (int, np.integer)):
            if not 0 <= int(v) < len(names):
                raise InputError(path, f"column index {v} out of range (the file has {len(names)} columns)",
                                 column=k)
            chosen[k] = names[int(v)]
        else:
            hits = [nm for nm, raw in zip(names, raw_names) if raw == v or raw.lower() == str(v).lower()]
            if not hits:
                raise InputError(path, f"no column {v!r} (for {k}); found {', '.join(raw_names)}")
            chosen[k] = hits[0]
    twice = sorted({nm for nm in chosen.values() if list(chosen.values()).count(nm) > 1})
    if twice:  # one file column read as two quantities (gy a copy of gx, without a word)
        both = ", ".join(f"{'/'.join(k for k, v in chosen.items() if v == nm)} <- {nm!r}" for nm in twice)
        raise InputError(path, f"the column map reads one file column as two: {both}")
    inferred = {}
    if not cmap or "t" not in cmap or not any(c in cmap for c in CHANNELS):
        by_name: dict[str, list[str]] = {}
        for nm, raw in zip(names, raw_names):
            canon = _channel_of(raw)
            if canon and canon not in cmap and nm not in chosen.values():
                by_name.setdefault(canon, []).append(raw)
                if canon not in chosen:
                    chosen[canon] = nm
                    inferred[canon] = raw
        twice = {c: v for c, v in by_name.items() if c in CHANNELS and len(v) > 1}
        if twice:  # which one is the channel (and in which unit) is not the reader's guess to make
            both = "; ".join(f"{', '.join(map(repr, v))} all read as {c}" for c, v in twice.items())
            raise InputError(path, f"several columns for one channel: {both}; choose with a column map "
                                   f"(columns=t=...,{next(iter(twice))}=NAME)")
        lost = {}
        for nm, raw in zip(names, raw_names):
            like = None if nm in chosen.values() else _looks_like_channel(raw)
            if like and like not in chosen:
                lost.setdefault(like, []).append(raw)
        if lost:  # the analysis would run on what is left, as if the file had no such channel
            cols = ", ".join(repr(r) for v in lost.values() for r in v)
            raise InputError(path, f"column(s) {cols} look like {', '.join(lost)} but the reader cannot map them "
                                   f"(a name or unit it does not know); give a column map (columns=t=...,"
                                   f"{next(iter(lost))}={next(iter(lost.values()))[0]}) and the unit "
                                   "(gyro_unit=, accel_unit=)")
    channels = [c for c in CHANNELS if c in chosen]
    if not channels:
        raise InputError(path, f"unknown columns: found {', '.join(raw_names)}; expected a time column and gyro/accel "
                               f"columns (e.g. t, gyro_x, acc_x) or a column map t=...,gx=...,ax=...")
    if "t" not in chosen and rate_hz is None:
        raise InputError(path, f"no time column among {', '.join(raw_names)}; give one in the column map "
                               f"(t=NAME) or the sample rate (rate_hz)")
    if "t" in chosen and rate_hz is not None:  # it would be ignored: the timestamps give the rate
        raise InputError(path, f"rate_hz is for a file without a time column; this one has {chosen['t']!r} "
                               "(drop rate_hz, or map the columns without t)")
    # units
    units = {}
    for kind, opt, table in (("gyro", gyro_unit, GYRO_UNITS), ("accel", accel_unit, ACCEL_UNITS),
                             ("time", time_unit, TIME_UNITS)):
        if opt is not None:
            u = canonical_unit(opt)
            if u not in table:
                raise InputError(path, f"unknown {kind} unit {opt!r}; use one of {', '.join(table)}")
            units[kind] = u
            continue
        cols = [chosen[c] for c in channels if (c[0] == "g") == (kind == "gyro")] if kind != "time" else \
            ([chosen["t"]] if "t" in chosen else [])
        stated = {(c, _unit_in_name(raw_names[names.index(c)])) for c in cols}
        unknown = [(c, u[1]) for c, u in stated if u is not None and u[0] == "?"]
        if unknown:
            c, u = unknown[0]
            raise InputError(path, f"unrecognised unit [{u}] in the name; give {kind}_unit "
                                   f"(one of {', '.join(table)})", column=raw_names[names.index(c)])
        wrong = [(c, u) for c, u in stated if u is not None and u[0] not in (kind, "?")]
        if wrong:
            c, u = sorted(wrong)[0]
            raise InputError(path, f"the name states {u[1]} (a unit of {u[0]}) for a {kind} column; give a column map "
                                   f"and {kind}_unit", column=raw_names[names.index(c)])
        found = {u[1] for c, u in stated if u is not None and u[0] == kind}
        if len(found) == 1:
            units[kind] = found.pop()
            inferred[f"{kind}_unit"] = units[kind] + " (from the column name)"
        elif len(found) > 1:
            raise InputError(path, f"{kind} columns in different units ({', '.join(sorted(found))}); "
                                   f"give {kind}_unit")
    for kind, default in (("gyro", "rad/s"), ("accel", "m/s^2")):
        if kind not in units and any((c[0] == "g") == (kind == "gyro") for c in channels):
            inferred[f"{kind}_unit"] = f"{default} (assumed: no unit given)"
    time_col = chosen.get("t")
    time_int = False
    if time_col:
        # integer timestamps (ns, us epochs) are read as int64: a float64 of 1.7e18 keeps only 256 ns steps
        k = names.index(time_col)
        sample = [ln.rstrip("\r").split(delim) for ln in text_lines[hdr_idx + (1 if header else 0):][:20] if ln.strip()]
        vals = [row[k].strip().strip('"') for row in sample if len(row) > k]
        time_int = bool(vals) and all(re.fullmatch(r"[+-]?\d+", v) for v in vals)
    groups = [Group("data", [chosen[c] for c in channels])]
    if time_col:
        groups.insert(0, Group("t", [time_col], dtype="i8" if time_int else "f8", flat=True))
    if "temp" in chosen:
        groups.append(Group("temp", [chosen["temp"]], flat=True))
    skip = hdr_idx + 1 if header else hdr_idx
    return Layout(p, names, groups, skip, delim, channels, chosen, units, inferred, time_col, time_int, rate_hz, g0)


#: the time steps the time unit is inferred from (the first ones of the file)
UNIT_STEPS = 100_000


def time_base(path, lay: Layout, traw_head) -> dict:
    """The time's unit and origin from the first rows of the time column (``traw_head``, at least
    :data:`UNIT_STEPS` + 1 of them where the file has as many; None without a time column):
    ``{"unit", "t0" (the raw first value, or None where times are kept as they are), "inferred"}``."""
    inferred = {}
    unit = lay.units.get("time", "s")
    t0 = None
    if lay.time_col:
        if "time" not in lay.units:
            steps = np.diff(traw_head[: UNIT_STEPS + 1].astype(np.float64))
            med = float(np.median(steps)) if steps.size else 0.0
            unit = guess_time_unit(med)  # the unit that makes the rate an IMU's: 1000 is us at 1 kHz
            inferred["time_unit"] = f"{unit} (from the median step {med:g})"
        if traw_head.dtype.kind == "i" or unit in ("us", "ns") or abs(float(traw_head[0])) > 1e6:
            t0 = traw_head[0]
    else:
        inferred["t"] = f"k / {float(lay.rate_hz):g} Hz (no time column)"
    return {"unit": unit, "t0": t0, "inferred": inferred}


def block(path, lay: Layout, base: dict, arrays: dict, pos: int, *, last_t=None) -> Recording:
    """The Recording of parsed rows (``arrays`` as :mod:`imunoise.analysis.io._fastcsv` gives them,
    from row ``pos`` of the file's samples): times checked (after ``last_t``, the previous rows'
    last raw time) and converted, samples scaled to SI. The whole file's rows give :func:`read`."""
    d = arrays["data"]
    n = d.shape[0]
    first_line = lay.skip + 1 + pos
    meta = {"columns": {c: lay.chosen[c] for c in ["t", *lay.channels, "temp"] if c in lay.chosen}}
    units, inferred = dict(lay.units), {**lay.inferred, **base["inferred"]}
    if lay.time_col:
        traw = arrays["t"]
        lines = data_lines(lay.p, lay.skip)  # the line of a bad time, past blank lines too
        if last_t is None:
            _common.check_time(path, traw, first_line=first_line, column=lay.time_col, first_sample=pos, lines=lines)
        else:  # across pieces too: the previous piece's last time before this one's first
            _common.check_time(path, np.r_[np.asarray(last_t, dtype=traw.dtype), traw], first_line=first_line - 1,
                               column=lay.time_col, first_sample=pos - 1, lines=lines)
        units["time"] = base["unit"]
        scale = TIME_UNITS[units["time"]]
        t0 = base["t0"]
        if t0 is not None:
            t = (traw - t0).astype(np.float64) * scale
            meta["t0_raw"] = int(t0) if np.asarray(t0).dtype.kind == "i" else float(t0)
        else:
            t = traw.astype(np.float64, copy=False) * scale if scale != 1.0 else traw.astype(np.float64, copy=False)
    else:
        t = (pos + np.arange(n, dtype=np.float64)) / float(lay.rate_hz)
    gyro_u, accel_u = units.get("gyro", "rad/s"), units.get("accel", "m/s^2")
    gf = GYRO_UNITS[gyro_u]
    af = _accel_factor(accel_u, lay.g0)
    for j, c in enumerate(lay.channels):
        f = gf if c[0] == "g" else af
        if f != 1.0:
            d[:, j] *= f
    meta["units"] = {"time": units.get("time", "s"), "gyro": gyro_u, "accel": accel_u}
    if inferred:
        meta["inferred"] = inferred
    return _common.recording(path, NAME, t, d, lay.channels, arrays.get("temp"), **meta)


def _check_numbers(path, *, g0, rate_hz, skip_rows) -> None:
    """The ranges of the numeric options, before the file is read (their kinds, finite floats and
    whole numbers, are :func:`imunoise.analysis.io.check_options`'s): a g0 of 0 made every accelerometer
    sample 0."""
    if not g0 > 0:
        raise InputError(path, f"g0 must be a positive number of m/s^2 (standard gravity 9.80665), not {g0!r}")
    if rate_hz is not None and not rate_hz > 0:
        raise InputError(path, f"rate_hz must be a positive number of samples per second, not {rate_hz!r}")
    if skip_rows < 0:
        raise InputError(path, f"skip_rows must be a whole number of lines >= 0, not {skip_rows!r}")


def _accel_factor(unit: str, g0: float) -> float:
    """Factor from an acceleration unit of :data:`ACCEL_UNITS` to m/s^2, g-based ones with ``g0``."""
    return 1.0 if unit == "m/s^2" else g0 * G_UNITS[unit]


def _unique(names: list[str]) -> list[str]:
    seen: dict[str, int] = {}
    out = []
    for nm in names:
        key = nm or "col"
        if key in seen:
            seen[key] += 1
            key = f"{key}.{seen[key]}"
        else:
            seen[key] = 0
        out.append(key)
    return out


def write(rec: Recording, path, *, columns=None, time_unit: str = "s", gyro_unit: str = "rad/s",
          accel_unit: str = "m/s^2", delimiter: str = ",", g0: float = G0, digits: int | None = 10, **_) -> None:
    """Write a CSV in chosen units and column names (the inverse of :func:`read`, for tests and users).

    ``columns`` maps canonical names to the header names (default ``t``, ``gyro_x``... ``acc_z``
    with the units in brackets).
    """
    from imunoise.analysis.io.imucsv import round_significant, write_table

    gyro_unit, accel_unit, time_unit = canonical_unit(gyro_unit), canonical_unit(accel_unit), canonical_unit(time_unit)
    if gyro_unit not in GYRO_UNITS or accel_unit not in ACCEL_UNITS or time_unit not in TIME_UNITS:
        raise InputError(path, "unknown unit for the generic CSV writer")
    cmap = _parse_columns(columns)
    af = _accel_factor(accel_unit, g0)
    gf = GYRO_UNITS[gyro_unit]
    default = {c: (f"gyro_{c[1]} [{gyro_unit}]" if c[0] == "g" else f"acc_{c[1]} [{accel_unit}]") for c in CHANNELS}
    header = [str(cmap.get("t", f"time [{time_unit}]"))]
    if time_unit in ("ns", "us"):
        cols = [np.round(np.asarray(rec.t) / TIME_UNITS[time_unit]).astype(np.int64)]
    else:
        cols = [np.asarray(rec.t, dtype=np.float64) / TIME_UNITS[time_unit]]
    for j, c in enumerate(rec.channels):
        header.append(str(cmap.get(c, default.get(c, c))))
        cols.append(round_significant(rec.data[:, j] / (gf if c[0] == "g" else af), digits))
    if rec.temp is not None:
        header.append(str(cmap.get("temp", "temperature")))
        cols.append(np.asarray(rec.temp))
    write_table(path, cols, header, delimiter=delimiter)
