"""Readers and writers of IMU recordings: ``read(path) -> Recording``, ``write(recording, path)``.

``FORMATS`` maps a format name to the module that reads it. Every reader module has
``sniff(path) -> bool`` and ``read(path, **options) -> Recording``; a module that also writes has
``write(recording, path, **options)``. A module serving several formats (``imunoise.analysis.io.mavlog``:
dataflash and tlog) may define ``sniff_<name>`` / ``read_<name>`` / ``write_<name>`` (name with
``-`` as ``_``), used before the plain functions. Modules are imported only when needed, and a
module that does not exist yet only makes its format unavailable.

Detection (``format=None``), first match wins:

1. a directory: ``manifest.json`` -> ``rundir`` (an acquisition run); ``metadata.yaml`` ->
   ``rosbag`` (ROS 2 bag); ``mav0/imu0/data.csv`` or ``imu0/data.csv`` inside -> ``euroc``;
2. a file's leading bytes (Parquet, NumPy, ZIP/npz, ULog, ROS bag, MCAP, SQLite); a known
   non-IMU kind (an image, an archive) is refused with what it is;
3. the extension (.csv/.txt: EuRoC header, imunoise header, else generic CSV; .bin -> dataflash,
   .tlog -> tlog, ...);
4. every reader's ``sniff``.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from imunoise.analysis.errors import InputError
from imunoise.analysis.types import Recording

__all__ = ["FORMATS", "read", "write", "detect", "describe", "available", "reader_module", "reader_options", "WRITABLE"]

#: format name -> module path (the module may not exist yet)
FORMATS: dict[str, str] = {
    "csv": "imunoise.analysis.io.imucsv",
    "generic-csv": "imunoise.analysis.io.genericcsv",
    "euroc": "imunoise.analysis.io.euroc",
    "npy": "imunoise.analysis.io.npy",
    "npz": "imunoise.analysis.io.npz",
    "parquet": "imunoise.analysis.io.parquet",
    "rundir": "imunoise.analysis.io.rundir",
    "rosbag": "imunoise.analysis.io.rosbag",
    "ulog": "imunoise.analysis.io.ulog",
    "dataflash": "imunoise.analysis.io.mavlog",
    "tlog": "imunoise.analysis.io.mavlog",
}

#: extension (lower case) -> format name
EXTENSIONS: dict[str, str] = {
    ".parquet": "parquet",
    ".pq": "parquet",
    ".npy": "npy",
    ".npz": "npz",
    ".bag": "rosbag",
    ".mcap": "rosbag",
    ".db3": "rosbag",
    ".ulg": "ulog",
    ".ulog": "ulog",
    ".bin": "dataflash",
    ".tlog": "tlog",
}

#: formats our own writers write (others' modules may add writers: see :func:`write`)
WRITABLE = ("csv", "generic-csv", "euroc", "npy", "npz", "parquet")


def reader_module(fmt: str):
    """Import the module of a format; ``None`` if it does not exist yet."""
    if fmt not in FORMATS:
        raise InputError(fmt, f"unknown format; known formats: {', '.join(FORMATS)}")
    name = FORMATS[fmt]
    try:
        return importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name == name:
            return None
        raise


def _func(mod, kind: str, fmt: str):
    return getattr(mod, f"{kind}_{fmt.replace('-', '_')}", None) or getattr(mod, kind, None)


def available() -> list[str]:
    """Names of the formats whose reader module is importable now."""
    return [f for f in FORMATS if _safe_module(f) is not None]


def _safe_module(fmt):
    try:
        return reader_module(fmt)
    except Exception:  # a half-written module of another part must not break detection
        return None


def _sniff(fmt: str, path: Path) -> bool:
    mod = _safe_module(fmt)
    if mod is None:
        return False
    f = _func(mod, "sniff", fmt)
    try:
        return bool(f(path)) if f is not None else False
    except Exception:
        return False


def detect(path) -> str:
    """The format name of ``path`` (see the module docstring), or raise InputError."""
    from imunoise.analysis.io import _common

    p = Path(path)
    if not p.exists():
        raise InputError(path, "no such file or directory")
    if p.is_dir():
        if (p / "manifest.json").is_file():
            return "rundir"
        if (p / "metadata.yaml").is_file():
            return "rosbag"
        for sub in ("mav0/imu0/data.csv", "imu0/data.csv", "data.csv"):
            if (p / sub).is_file() and _sniff("euroc", p / sub):
                return "euroc"
        raise InputError(path, "a directory that is neither an acquisition run (manifest.json), "
                               "a ROS 2 bag (metadata.yaml) nor a EuRoC dataset (mav0/imu0/data.csv)")
    _common.check_file(p)
    data = _common.head(p, 65536)
    kind = _common.magic_kind(data)
    ext = p.suffix.lower()
    if kind is not None:
        what, fmt = kind
        if fmt is None:
            raise InputError(path, f"this is {what}, not an IMU recording")
        if fmt == "npz" and ext not in (".npz", ""):
            raise InputError(path, f"this is {what}, not an IMU recording (rename to .npz if it is a NumPy archive)")
        return fmt
    if ext in EXTENSIONS:
        return EXTENSIONS[ext]
    if _common.is_text(data):
        if _sniff("euroc", p):
            return "euroc"
        if _sniff("csv", p):
            return "csv"
        for fmt in ("tlog", "dataflash", "ulog", "rosbag"):
            if _sniff(fmt, p):
                return fmt
        if ext in (".csv", ".txt", ".tsv", ".dat", ""):
            from imunoise.analysis.io import genericcsv

            if genericcsv.sniff(p):
                return "generic-csv"
            return "csv"  # the imunoise CSV reader explains what it expected
        raise InputError(path, f"unrecognised text file (extension {ext!r}); give the format explicitly")
    for fmt in FORMATS:
        if fmt not in ("csv", "generic-csv", "euroc") and _sniff(fmt, p):
            return fmt
    if ext in (".csv", ".txt", ".tsv"):
        raise InputError(path, f"binary data, not a CSV text file (is the extension {ext} right?)")
    raise InputError(path, "binary data of no known format (not CSV, Parquet, NumPy, ROS bag, ULog, "
                           "DataFlash or tlog; is the extension right?)")


def reader_options(fmt: str) -> tuple[str, ...]:
    """The keyword options the reader of ``fmt`` takes (``progress``, taken by all, not listed).

    A reader module may list them as ``OPTIONS`` (when its ``read`` forwards ``**options``);
    otherwise they are the keyword parameters of its reader function (``read_<format>`` or ``read``).
    """
    import inspect

    mod = reader_module(fmt)
    if mod is None:
        return ()
    f = _func(mod, "read", fmt)
    if f is None:
        return ()
    listed = getattr(mod, "OPTIONS", None)
    if listed is not None and f is getattr(mod, "read", None):
        return tuple(listed)
    kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    params = list(inspect.signature(f).parameters.values())[1:]  # the first is the path
    return tuple(q.name for q in params if q.kind in kinds and q.name != "progress" and not q.name.startswith("_"))


def check_options(path, fmt: str, options: dict) -> dict:
    """The options for the reader of ``fmt``, their values checked; InputError for an option the
    reader does not take (a misspelt unit option must not leave deg/s read as rad/s without a
    word) or a value of the wrong kind.

    Options the reader declares as ``bool``, ``int``, ``float`` or ``str`` (optionally ``| None``)
    take that kind: text from a command line is parsed (``header=false``, ``skip_rows=3``), whole
    floats are ints, floats must be finite; anything else (``header="no thanks"``, ``rate_hz=inf``,
    ``instance=1.5``) is refused naming the option. Other options are the reader's to check.
    """
    takes = reader_options(fmt)
    unknown = sorted(set(options) - set(takes) - {"progress"})
    if unknown:
        hint = ""
        if fmt == "csv" and set(unknown) <= set(reader_options("generic-csv")):
            # a CSV read as imunoise CSV (its header has t, gx, ...) with options of the generic reader
            hint = " (they are options of the generic CSV reader: add --format generic-csv)"
        raise InputError(path, f"the {fmt} reader has no option {', '.join(unknown)}; "
                               + (f"it takes: {', '.join(takes)}" if takes else "it takes none") + hint)
    kinds = _option_kinds(fmt)
    return {k: (_option_value(path, fmt, k, v, kinds[k]) if k in kinds else v) for k, v in options.items()}


_SCALARS = ("bool", "int", "float", "str")  # the annotations check_options enforces


def _option_kinds(fmt: str) -> dict:
    """``{option: (kind, optional)}`` for the reader's options annotated as a plain scalar."""
    import inspect

    mod = reader_module(fmt)
    if mod is None:
        return {}
    out = {}
    funcs = [_func(mod, "read", fmt), getattr(mod, f"read_{fmt.replace('-', '_')}", None)]
    for f in (f for f in funcs if callable(f)):
        for q in list(inspect.signature(f).parameters.values())[1:]:
            ann = q.annotation if isinstance(q.annotation, str) else getattr(q.annotation, "__name__", None)
            if not ann:
                continue
            parts = [a.strip() for a in ann.split("|")]
            optional = "None" in parts
            parts = [a for a in parts if a != "None"]
            if len(parts) == 1 and parts[0] in _SCALARS:
                out.setdefault(q.name, (parts[0], optional))
    return out


def _option_value(path, fmt: str, name: str, v, kind):
    import math

    want, optional = kind
    if v is None and optional:
        return None
    bad = InputError(path, f"the {fmt} reader's option {name} wants "
                           + {"bool": "true or false", "int": "a whole number", "float": "a finite number",
                              "str": "text"}[want] + f", not {v!r}")
    if want == "bool":
        if isinstance(v, bool):
            return v
        if isinstance(v, (int, float)) and v in (0, 1):
            return bool(v)
        if isinstance(v, str) and v.strip().lower() in ("true", "yes", "on", "1", "false", "no", "off", "0"):
            return v.strip().lower() in ("true", "yes", "on", "1")
        raise bad
    if want == "str":
        if isinstance(v, str):
            return v
        if isinstance(v, int) and not isinstance(v, bool):  # a command line parses -O message=5 as a number
            return str(v)
        raise bad
    if isinstance(v, bool):
        raise bad
    if isinstance(v, str):
        try:
            v = float(v.strip())
        except ValueError:
            raise bad from None
    if not isinstance(v, (int, float)) or not math.isfinite(v):
        raise bad
    if want == "int":
        if float(v) != int(v):
            raise bad
        return int(v)
    return float(v)


def read(path, format: str | None = None, *, _opened=None, **options) -> Recording:
    """Read an IMU recording in any known format.

    Parameters
    ----------
    path : path-like
        A file, or a directory (acquisition run, ROS 2 bag, EuRoC dataset).
    format : str, optional
        A name of :data:`FORMATS`; detected when None (see the module docstring).
    **options
        Passed to the reader (e.g. the column map and units of ``generic-csv``); an option the
        reader does not take (:func:`reader_options`) is an error, not silently ignored.

    Returns
    -------
    Recording
        SI units; ``source`` is the path and ``meta["format"]`` the format name.

    Raises
    ------
    InputError
        The file is missing, empty, of an unknown or unavailable format, or unusable (the message
        names the file, the line or column, and the problem).
    """
    fmt = format or detect(path)
    if fmt not in FORMATS:
        raise InputError(path, f"unknown format {fmt!r}; known formats: {', '.join(FORMATS)}")
    mod = reader_module(fmt)
    if mod is None:
        raise InputError(path, f"the {fmt} reader is not available in this version")
    f = _func(mod, "read", fmt)
    if f is None:
        raise InputError(path, f"the {fmt} module has no reader")
    options = check_options(path, fmt, options)
    if _opened is not None and fmt == "parquet":  # its footer, parsed already (parquet.open_file)
        options["_opened"] = _opened
    rec = f(path, **options)
    rec.meta.setdefault("format", fmt)
    return rec


def write(recording: Recording, path, format: str | None = None, **options) -> Path:
    """Write a recording; the format comes from the extension when ``format`` is None.

    ``.csv`` -> imunoise CSV, ``.parquet``/``.pq``, ``.npy`` ((n, 1 + c) array, t first), ``.npz``;
    ``euroc`` must be asked for (``path`` a dataset directory, written as ``mav0/imu0/data.csv``,
    or a ``.csv`` file). Other formats are written by their module's ``write`` where it has one.
    Returns the path of the file written.
    """
    p = Path(path)
    fmt = format
    if fmt is None:
        ext = p.suffix.lower()
        fmt = "csv" if ext in (".csv", ".txt") else EXTENSIONS.get(ext)
        if fmt is None:
            raise InputError(path, f"cannot tell the format from the extension {ext!r}; "
                                   f"give one of {', '.join(WRITABLE)}")
    if fmt not in FORMATS:
        raise InputError(path, f"unknown format {fmt!r}; known formats: {', '.join(FORMATS)}")
    mod = reader_module(fmt)
    f = None if mod is None else _func(mod, "write", fmt)
    if f is None:
        raise InputError(path, f"no writer for format {fmt!r}; writable: {', '.join(WRITABLE)}")
    out = f(recording, p, **options)
    return Path(out) if out is not None else p


def describe(path, format: str | None = None, **options) -> dict:
    """What a recording holds (format, samples, channels, rate, duration), validated, without
    keeping a large file's samples in memory (see :mod:`imunoise.analysis.io._describe`)."""
    from imunoise.analysis.io._describe import describe as _describe

    return _describe(path, format, **options)
