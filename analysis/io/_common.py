"""Shared helpers of the readers: file checks, content sniffing, time-axis checks.

Every reader ends bad input with :class:`imunoise.analysis.errors.InputError` naming the file, the line or
column, and the problem; nothing here prints or logs.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.types import ACCEL_CHANNELS, CHANNELS, GYRO_CHANNELS, Recording

#: Leading bytes of file kinds we recognise, with a human description and the reader that takes it
#: (None: a kind no reader takes, named in the error message).
MAGIC: tuple[tuple[bytes, str, str | None], ...] = (
    (b"\x89PNG\r\n\x1a\n", "a PNG image", None),
    (b"\xff\xd8\xff", "a JPEG image", None),
    (b"GIF87a", "a GIF image", None),
    (b"GIF89a", "a GIF image", None),
    (b"%PDF", "a PDF document", None),
    (b"\x1f\x8b", "gzip-compressed data", None),
    (b"BZh", "bzip2-compressed data", None),
    (b"\xfd7zXZ\x00", "xz-compressed data", None),
    (b"7z\xbc\xaf\x27\x1c", "a 7-Zip archive", None),
    (b"\x7fELF", "an executable", None),
    (b"PAR1", "a Parquet file", "parquet"),
    (b"\x93NUMPY", "a NumPy .npy array", "npy"),
    (b"PK\x03\x04", "a ZIP archive (or NumPy .npz)", "npz"),
    (b"ULog\x01\x12\x35", "a PX4 ULog", "ulog"),
    (b"#ROSBAG", "a ROS 1 bag", "rosbag"),
    (b"\x89MCAP", "an MCAP file", "rosbag"),
    (b"SQLite format 3\x00", "an SQLite database (ROS 2 bag?)", "rosbag"),
)


def head(path, size: int = 4096) -> bytes:
    """The first ``size`` bytes of a file (b"" if unreadable)."""
    try:
        with open(path, "rb") as f:
            return f.read(size)
    except OSError:
        return b""


def magic_kind(data: bytes) -> tuple[str, str | None] | None:
    """``(description, reader name or None)`` for a known binary signature, else None."""
    for sig, what, fmt in MAGIC:
        if data.startswith(sig):
            return what, fmt
    return None


def is_text(data: bytes) -> bool:
    """True if the bytes look like text: no NUL, few control characters, and UTF-8 (or at least
    mostly ASCII, so a Latin-1 degree sign in a header still counts as text)."""
    if not data:
        return True
    if b"\x00" in data:
        return False
    arr = np.frombuffer(data, dtype=np.uint8)
    ctrl = int(np.count_nonzero((arr < 32) & (arr != 9) & (arr != 10) & (arr != 13) & (arr != 12)))
    if ctrl > len(data) // 100:
        return False
    try:
        data.decode("utf-8")
        return True
    except UnicodeDecodeError as e:
        if e.start >= len(data) - 4:  # a multi-byte character cut at the end of the sample
            return True
    return int(np.count_nonzero(arr >= 128)) <= max(4, len(data) // 20)


def check_file(path) -> Path:
    """Raise InputError unless ``path`` is an existing, non-empty, readable file."""
    p = Path(path)
    if not p.exists():
        raise InputError(path, "no such file")
    if p.is_dir():
        raise InputError(path, "is a directory, not a file")
    try:
        size = p.stat().st_size
    except OSError as e:
        raise InputError(path, f"cannot read: {e.strerror or e}") from None
    if size == 0:
        raise InputError(path, "empty file (0 bytes): no samples")
    if not os.access(p, os.R_OK):
        raise InputError(path, "permission denied")
    return p


def check_text(path, what: str) -> bytes:
    """Raise InputError if the file is binary; return its first 64 KiB."""
    data = head(path, 65536)
    kind = magic_kind(data)
    if kind is not None:
        raise InputError(path, f"this is {kind[0]}, not {what}")
    if not is_text(data):
        raise InputError(path, f"binary data, not {what} (is the extension right?)")
    return data


def first_lines(data: bytes, k: int = 5) -> list[str]:
    """The first ``k`` non-empty lines of a text sample (decoded leniently, BOM removed)."""
    text = data.decode("utf-8", errors="replace").lstrip("\ufeff")
    out = []
    for ln in text.splitlines():
        if ln.strip():
            out.append(ln)
        if len(out) >= k:
            break
    return out


def header_line_no(data: bytes) -> int:
    """1-based line number of the first non-empty line of a text sample (1 if there is none)."""
    text = data.decode("utf-8", errors="replace")
    for i, ln in enumerate(text.splitlines(), start=1):
        if ln.strip():
            return i
    return 1


def split_header(line: str, delimiter: str = ",") -> list[str]:
    """The fields of a header line: BOM removed, split, each stripped of surrounding spaces."""
    return [c.strip() for c in line.lstrip("\ufeff").split(delimiter)]


def first_text_line(path, size: int = 4096) -> str | None:
    """The first non-empty line of a text file's first ``size`` bytes, as a header sniffer looks at it;
    None when the file is missing, empty, binary or blank."""
    data = head(path, size)
    if not data or not is_text(data):
        return None
    lines = first_lines(data, 1)
    return lines[0] if lines else None


def text_header(path, what: str) -> tuple[Path, str | None, int]:
    """Check a delimited text file and find its header, for the readers of a one-line-header CSV.

    Returns ``(path, header, line_no)``: the first non-empty line (BOM removed; None when the file
    has none) and its 1-based line number, the number of lines before the samples. Raises
    InputError as :func:`check_file` and :func:`check_text` (``what`` names the expected kind).
    """
    p = check_file(path)
    data = check_text(p, what)
    lines = first_lines(data, 1)
    return p, (lines[0] if lines else None), header_line_no(data)


def check_time(path, t: np.ndarray, *, first_line: int | None = None, column: str = "t", first_sample: int = 0,
               lines=None) -> None:
    """Reject non-finite or decreasing timestamps; equal timestamps pass (the analysis reports them).

    ``first_line`` is the file line of sample 0 (for text files), so the error names the line;
    ``first_sample`` the number of ``t[0]`` in the file (a block of a file checked piece by piece).
    ``lines`` (text files with blank lines, which the parser skips): ``row -> line`` of the
    file's rows (:func:`imunoise.analysis.io._fastcsv.data_lines`), asked for the faulty row
    only; where it knows no line, ``first_line`` counts.
    """
    t = np.asarray(t)
    if t.size == 0:
        return
    from imunoise.analysis.io._kernels import first_time_fault

    # one kernel pass, on float64 or int64 (integer nanoseconds) as the kernel is built; other
    # layouts and dtypes (a strided column, float32) are copied into one of those exactly
    want = np.float64 if t.dtype.kind == "f" else np.int64
    i, kind = first_time_fault(np.ascontiguousarray(t, dtype=want))
    if kind == 1:
        raise InputError(path, "time is not a finite number", **_where(int(i), first_sample, first_line, column, lines))
    if kind == 2:
        raise InputError(
            path,
            f"time goes backwards ({t[i].item()!r} after {t[i - 1].item()!r}); timestamps must not decrease",
            **_where(int(i), first_sample, first_line, column, lines),
        )


def _where(i: int, first_sample: int, first_line: int | None, column: str, lines=None) -> dict:
    line = lines(i + first_sample) if lines is not None else None
    if line is None and first_line is not None:
        line = first_line + i
    if line is None:
        return {"line": None, "column": f"{column} (sample {i + first_sample})"}
    return {"line": line, "column": column}


def recording(path, fmt: str, t, data, channels, temp=None, **meta) -> Recording:
    """Build the Recording every reader returns (source = the path, meta['format'] = fmt)."""
    if len(t) == 0:
        raise InputError(path, "no samples (header only?)")
    m = {"format": fmt}
    m.update({k: v for k, v in meta.items() if v is not None})
    return Recording(t=t, data=data, channels=tuple(channels), temp=temp, source=str(path), meta=m)


def canonical_order(channels) -> list[str]:
    """Channel names in the canonical gx..az order (unknown names kept at the end)."""
    known = [c for c in CHANNELS if c in channels]
    return known + [c for c in channels if c not in CHANNELS]


def fortran_columns(cols: list[np.ndarray], n: int, dtype=np.float64) -> np.ndarray:
    """Stack 1-D columns into one (n, c) Fortran-ordered array (each channel contiguous)."""
    out = np.empty((n, len(cols)), dtype=dtype, order="F")
    for j, c in enumerate(cols):
        out[:, j] = c
    return out


#: reader options that state the units of files with none of their own (imunoise CSV, npy,
#: npz, Parquet): ``gyro_unit`` one of :data:`imunoise.analysis.si.GYRO_UNITS`, ``accel_unit`` one of
#: :data:`imunoise.analysis.si.ACCEL_UNITS` (g-based ones with standard gravity), ``time_unit`` one of
#: :data:`imunoise.analysis.si.TIME_UNITS`
UNIT_OPTIONS = ("gyro_unit", "accel_unit", "time_unit")


def in_units(path, rec: Recording, gyro_unit: str | None = None, accel_unit: str | None = None,
             time_unit: str | None = None, *, t0: float | None = None) -> Recording:
    """``rec`` with samples given in ``gyro_unit`` / ``accel_unit`` and times in ``time_unit``
    converted to SI.

    Where the data are writable float64 (a reader's own buffer) they are scaled in place, keeping
    their layout; a read-only memory map is copied first. Times in another unit than seconds
    start at 0 (integer ns since an epoch keep their digits that way): ``t0``, the time taken
    as 0, is ``t[0]`` unless given (a block of a longer recording passes the whole's first time,
    so that its times are the ones the whole would get). ``meta["units"]`` records what was
    converted. None for all three returns ``rec`` unchanged.
    """
    import dataclasses

    from imunoise.analysis.si import ACCEL_UNITS, GYRO_UNITS, TIME_UNITS, canonical_unit

    factors = {}
    for what, opt, table in (("gyro", gyro_unit, GYRO_UNITS), ("accel", accel_unit, ACCEL_UNITS),
                             ("time", time_unit, TIME_UNITS)):
        if opt is None:
            continue
        u = canonical_unit(opt)
        if u not in table:
            raise InputError(path, f"unknown {what} unit {opt!r} ({what}_unit); use one of {', '.join(table)}")
        factors[what] = (u, table[u])
    if not factors:
        return rec
    cols = [(j, factors[s][1]) for j, c in enumerate(rec.channels)
            for s in [("gyro" if c in GYRO_CHANNELS else "accel" if c in ACCEL_CHANNELS else None)]
            if s in factors and factors[s][1] != 1.0]
    data = rec.data
    if cols and not (data.flags.writeable and data.dtype == np.float64):
        data = np.array(data, dtype=np.float64, order="F")
    for j, f in cols:
        data[:, j] *= f
    t = rec.t
    if "time" in factors and factors["time"][1] != 1.0:
        t = (np.asarray(t, dtype=np.float64) - float(t[0] if t0 is None else t0)) * factors["time"][1]
    meta = dict(rec.meta)
    meta["units"] = {**(meta.get("units") or {}), **{s: u for s, (u, _) in factors.items()}}
    return dataclasses.replace(rec, t=t, data=data, meta=meta)


# ---------------------------------------------------------------- decompression limits -----
#: largest ratio of the bytes a compressed input may make a reader hold to the bytes it has on
#: disk, over the parts the reader uses: a recording's noise channels deflate 1.0-1.1x (float64),
#: 3-4x (timestamps, float32 widened), about 20x at most (samples on a 1 mg grid), so that with
#: constant channels beside them (a zero channel, a scalar rate: ~1000x each) a real file stays
#: below 30x, while a decompression bomb is near 1000x (deflate) or far above (bzip2, zstd, lz4)
BOMB_RATIO = 200
#: bytes any input may make a reader hold, whatever its ratio (small files are never refused)
BOMB_FLOOR = 64 << 20
#: fraction of the physical memory one reading may need
MEMORY_FRACTION = 0.5


def memory_budget() -> int:
    """Bytes one reading may need: :data:`MEMORY_FRACTION` of the physical memory (8 GiB where
    the system does not say)."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        total = 0
    return int(MEMORY_FRACTION * total) if total > 0 else 8 << 30


def human_bytes(n: int) -> str:
    """``1.5 GiB``, ``64.0 MiB``, ``300 bytes``."""
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} bytes"


def check_claim(path, what: str, claimed: int, stored: int, *, ratio=None, floor=None, budget=None) -> None:
    """InputError when ``claimed`` bytes (what the reader would hold for ``what``) exceed
    ``max(ratio x stored, floor)`` (a decompression bomb) or the memory budget; checked from an
    input's headers before anything is decompressed."""
    ratio = BOMB_RATIO if ratio is None else ratio
    floor = BOMB_FLOOR if floor is None else floor
    if claimed > max(ratio * stored, floor):
        raise InputError(path, f"{what} would unpack to {human_bytes(claimed)} from {human_bytes(stored)} stored "
                               f"(ratio {claimed / max(stored, 1):.0f}): over the {ratio}x a recording reaches, "
                               "refused unread as a possible decompression bomb")
    budget = memory_budget() if budget is None else budget
    if claimed > budget:
        raise InputError(path, f"{what} would need {human_bytes(claimed)} of memory, over the reader's budget of "
                               f"{human_bytes(budget)} ({MEMORY_FRACTION:g} of the physical memory); refused unread")


def npy_header(f):
    """``(shape, fortran_order, dtype)`` of the ``.npy`` header at ``f``'s position, read without
    its data (numpy's own parsers; a version they do not name goes to the private one numpy uses)."""
    from numpy.lib import format as npf

    version = npf.read_magic(f)
    if version == (1, 0):
        return npf.read_array_header_1_0(f)
    if version == (2, 0):
        return npf.read_array_header_2_0(f)
    from numpy.lib import _format_impl

    return _format_impl._read_array_header(f, version)


class _RoutedStdout:
    """``sys.stdout`` while a reader captures what its parser prints: each capturing thread's
    writes go to its own buffer, every other thread's to the stream that was there before."""

    def __init__(self, real):
        self.real, self.local = real, __import__("threading").local()

    def _target(self):
        return getattr(self.local, "buf", None) or self.real

    def write(self, s):
        t = self._target()
        return len(s) if t is None else t.write(s)  # no stream (pythonw, a daemon): print() writes nothing

    def flush(self):
        t = self._target()
        if t is not None and hasattr(t, "flush"):
            t.flush()

    def __getattr__(self, name):  # encoding, isatty, fileno, ... of the real stream
        return getattr(self.real, name)


_route_lock = __import__("threading").Lock()
_route = {"stdout": None, "users": 0}


def captured_stdout():
    """A context manager that gives a ``StringIO`` holding what the calling thread prints inside it
    (pymavlink and pyulog print their warnings about damaged files instead of raising them).

    Why not ``contextlib.redirect_stdout``: it replaces ``sys.stdout`` for the whole process, so
    in the service, where several uploads or jobs read at once, other threads' output lands in a
    reader's buffer, and two overlapping redirections restore each other's buffers, leaving
    ``sys.stdout`` pointing at a ``StringIO`` for good. Here one router is installed while any
    thread captures (counted under a lock) and the real stream is put back when the last leaves."""
    import contextlib
    import io as _io
    import sys

    @contextlib.contextmanager
    def cm():
        buf = _io.StringIO()
        with _route_lock:
            if _route["users"] == 0:
                _route["stdout"] = _RoutedStdout(sys.stdout)
                sys.stdout = _route["stdout"]
            _route["users"] += 1
            router = _route["stdout"]
        outer = getattr(router.local, "buf", None)  # a capture inside a capture of this thread
        router.local.buf = buf
        try:
            yield buf
        finally:
            router.local.buf = outer
            with _route_lock:
                _route["users"] -= 1
                if _route["users"] == 0:
                    if sys.stdout is router:  # unless someone replaced it meanwhile
                        sys.stdout = router.real
                    _route["stdout"] = None

    return cm()
