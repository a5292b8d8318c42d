"""NumPy ``.npy``: one 2-D float array, one row per sample, time first.

Layout (columns): ``t [s], gx, gy, gz [rad/s], ax, ay, az [m/s^2]`` (7 columns), optionally a
``temp [degC]`` eighth column; ``(n, 4)`` is read as ``t, gx, gy, gz``. Other layouts need
``channels=(...)`` naming the columns after ``t``. A structured array with named fields is read
like an ``.npz`` (field names ``t``, ``gx``..``az``, ``temp``).

The file is memory-mapped (``mmap_mode="r"``): ``t`` and ``data`` are strided views of the file,
nothing is copied, so a 12 h, 1 kHz recording costs no memory until it is used. Not compressed, so
no small file can claim much memory: the header's shape x itemsize must fit in the file (checked
before it is loaded or mapped).
"""

from __future__ import annotations

import numpy as np

from imunoise.analysis.errors import InputError
from imunoise.analysis.io import _common
from imunoise.analysis.types import CHANNELS, GYRO_CHANNELS, Recording

NAME = "npy"
MAGIC = b"\x93NUMPY"


def sniff(path) -> bool:
    return _common.head(path, 6) == MAGIC


def read(path, *, channels=None, mmap: bool = True, gyro_unit: str | None = None, accel_unit: str | None = None,
         time_unit: str | None = None, _check_time: bool = True, **_) -> Recording:
    """Read an ``.npy`` recording (see the module docstring for the layout).

    Parameters
    ----------
    channels : sequence of str, or str, optional
        Names of the columns after ``t`` (``"temp"`` allowed once); a string is split at commas
        (``"gx,gy,gz"``, as ``imunoise analyze -O channels=gx,gy,gz`` passes it).
    mmap : bool
        Memory-map the file (default) instead of loading it.
    gyro_unit, accel_unit, time_unit : str, optional
        Units of the samples and times when not SI (``deg/s``, ``g``, ``ms``, ...): converted (a
        copy of a memory-mapped file).
    _check_time : bool
        False: the caller checks the times itself (the block reader, :mod:`imunoise.analysis.io.chunks`,
        a block at a time, so that the map's pages are not all resident at once).
    """
    lay = layout(path, channels=channels, mmap=mmap)
    if isinstance(lay, dict):  # a structured array: its fields by name
        from imunoise.analysis.io.npz import from_named, refuse_stated_units

        refuse_stated_units(path, lay, gyro_unit, accel_unit, time_unit)
        return _common.in_units(path, from_named(path, lay, NAME), gyro_unit, accel_unit, time_unit)
    t = lay.t()
    if _check_time:
        _common.check_time(path, t)
    rec = lay.recording(path, t, lay.data(), lay.temp())
    return _common.in_units(path, rec, gyro_unit, accel_unit, time_unit)


class Layout:
    """Where a plain 2-D ``.npy`` array keeps its columns: ``arr`` (the map, in its stored dtype),
    ``cols`` the data's columns, ``temp_col`` the temperature's (or None), ``names`` the channels.
    ``t``, ``data`` and ``temp`` give rows ``a:b`` as :func:`read` gives the whole (float64 for the
    time and samples; a view of the map where the columns are float64 and side by side), so that
    a reader in blocks (:mod:`imunoise.analysis.io.chunks`) converts a block at a time what
    :func:`read` would convert whole (a float32 or integer file)."""

    def __init__(self, arr, cols, temp_col, names):
        self.arr, self.cols, self.temp_col, self.names = arr, cols, temp_col, tuple(names)

    def __len__(self) -> int:
        return int(self.arr.shape[0])

    def t(self, a: int = 0, b: int | None = None) -> np.ndarray:
        t = self.arr[a:b, 0]
        return t if t.dtype == np.float64 else t.astype(np.float64)

    def data(self, a: int = 0, b: int | None = None) -> np.ndarray:
        cols = self.cols
        if cols == list(range(cols[0], cols[0] + len(cols))):
            data = self.arr[a:b, cols[0]:cols[0] + len(cols)]  # a view of the memory map
        else:
            data = self.arr[a:b][:, cols]
        return data if data.dtype == np.float64 else data.astype(np.float64)

    def temp(self, a: int = 0, b: int | None = None):
        return None if self.temp_col is None else self.arr[a:b, self.temp_col]

    def recording(self, path, t, data, temp) -> Recording:
        return _common.recording(path, NAME, t, data, self.names, temp, shape=list(self.arr.shape),
                                 dtype=str(self.arr.dtype))


def layout(path, *, channels=None, mmap: bool = True):
    """The file's :class:`Layout` after the checks :func:`read` makes (header, shape, dtype,
    channel names), nothing read but the header; for a structured array, its fields
    (``{name: array}``). InputError for a file :func:`read` refuses."""
    p = _common.check_file(path)
    if not sniff(p):
        what = _common.magic_kind(_common.head(p))
        raise InputError(path, f"not a NumPy .npy file ({what[0] if what else 'no NUMPY signature'})")
    _check_header(p, path)
    try:
        arr = np.load(p, mmap_mode="r" if mmap else None, allow_pickle=False)
    except Exception as e:  # noqa: BLE001 - a broken header raises ValueError, SyntaxError, TokenError...
        raise InputError(path, f"unreadable .npy file: {' '.join(str(e).split())[:150] or type(e).__name__}") from None
    if arr.dtype.names:
        return {k: np.asarray(arr[k]) for k in arr.dtype.names}
    if arr.ndim != 2:
        raise InputError(path, f"expected a 2-D array (samples x (1 + channels)), got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
        raise InputError(path, f"expected a numeric array, got dtype {arr.dtype}")
    c = arr.shape[1] - 1
    if channels is None:
        if c == 6:
            channels = CHANNELS
        elif c == 7:
            channels = CHANNELS + ("temp",)
        elif c == 3:
            channels = GYRO_CHANNELS
        else:
            raise InputError(path, f"{arr.shape[1]} columns: expected 7 (t, gx, gy, gz, ax, ay, az), 8 (+ temp) "
                                   f"or 4 (t, gx, gy, gz); pass channels=... for other layouts")
    if isinstance(channels, str):  # "gx,gy,gz" as a command line gives it (-O channels=...)
        channels = [x.strip() for x in channels.split(",")]
    try:
        channels = tuple(channels)
    except TypeError:
        raise InputError(path, f"channels must be a list of names, got {channels!r}") from None
    if not all(isinstance(x, str) and x for x in channels):
        raise InputError(path, f"channels must be non-empty names, got {list(channels)!r}")
    if len(set(channels)) != len(channels):
        raise InputError(path, f"channels names a column twice: {', '.join(channels)}")
    if len(channels) != c:
        raise InputError(path, f"{c} columns after t but {len(channels)} channel names given")
    if arr.shape[0] == 0:
        raise InputError(path, "no samples (0 rows)")
    names = list(channels)
    temp_col = None
    if "temp" in names:
        k = names.index("temp")
        temp_col = 1 + k
        del names[k]
        cols = [1 + i for i in range(c) if i != k]
    else:
        cols = list(range(1, c + 1))
    return Layout(arr, cols, temp_col, names)


def _check_header(p, path) -> None:
    """InputError unless the header parses and the file holds the bytes it declares (shape x
    itemsize after the header): checked before loading, so that a small file whose header claims
    terabytes is refused instead of allocated (``mmap=False``) or mapped."""
    try:
        with open(p, "rb") as f:
            shape, _fortran, dtype = _common.npy_header(f)
            start = f.tell()
    except Exception as e:  # noqa: BLE001 - ValueError, SyntaxError, tokenize.TokenError, EOFError...
        raise InputError(path, f"unreadable .npy header: {' '.join(str(e).split())[:150] or type(e).__name__}") from None
    if dtype.hasobject:
        raise InputError(path, f"dtype {dtype} holds Python objects, not numbers")
    count = 1
    for k in shape:
        count *= int(k)
    declared = start + count * dtype.itemsize
    size = p.stat().st_size
    if size < declared:
        raise InputError(path, f"the header declares shape {tuple(shape)} of {dtype} ({declared} bytes with the "
                               f"header) but the file holds {size} bytes (cut short?)")


def write(rec: Recording, path, **_) -> None:
    """Write ``[t, channels..., (temp)]`` as one float64 (n, 1 + c [+ 1]) array."""
    cols = 1 + rec.data.shape[1] + (rec.temp is not None)
    out = np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=(len(rec), cols))
    out[:, 0] = rec.t
    out[:, 1:1 + rec.data.shape[1]] = rec.data
    if rec.temp is not None:
        out[:, -1] = rec.temp
    out.flush()
    del out
