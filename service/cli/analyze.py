"""``imunoise analyze FILE``: the five IEEE Std 952 noise terms per channel of a static recording.

Prints a table per channel (fit and slope reading, 95 % intervals, SI and human units) and the
data checks; ``--json OUT`` writes the ``imunoise.analysis/1`` document, ``--html OUT`` the
self-contained report. FILE is any format ``imunoise.analysis.io.read`` detects, or an acquisition run
directory. A progress bar goes to stderr when it is a terminal or the file is large.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

LONG_BYTES = 64 << 20  # show progress even off a terminal for files over 64 MiB


from imunoise.service.cli import finite_float  # noqa: E402


def register(sub) -> None:
    p = sub.add_parser(
        "analyze",
        help="noise terms (Q, N, B, K, R) of a static recording, with intervals and data checks",
        description="Fit sigma^2(tau) = 3Q^2/tau^2 + N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 + R^2 tau^2/2 "
        "(IEEE Std 952) to the overlapping Allan variance of each channel, with 95 % intervals, after the data "
        "checks (gaps, saturation, warm-up, quantisation, spectral lines, units). Prints a table per channel; "
        "--json writes the imunoise.analysis/1 document, --html the report.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    # the format list is read off the readers' registry (analysis.io.catalog), only when help is shown:
    # it imports every reader module, which `imunoise analyze FILE` must not pay for
    p.__class__ = type("AnalyzeParser", (type(p),), {"format_help": _format_help_with_formats})
    p.add_argument("file", help="recording: imunoise CSV, generic CSV, EuRoC, npy/npz, Parquet, bag, ULog, ... or a run directory")
    p.add_argument("--format", default=None, metavar="NAME", help="input format (default: detected); the formats are listed below")
    p.add_argument("--json", metavar="OUT", help="write the imunoise.analysis/1 JSON here ('-' for stdout)")
    p.add_argument("--html", metavar="OUT", help="write the HTML report here (self-contained unless --html-plotly says otherwise)")
    p.add_argument("--html-plotly", metavar="HOW", default="inline",
                   help="how the HTML report gets plotly.js: 'inline' (default: embedded, 4.6 MB, works offline), "
                        "'cdn' (referenced on cdn.plot.ly, needs internet to open), 'directory' (plotly.min.js "
                        "written beside the report and referenced), or the URL or relative path of a plotly.min.js")
    p.add_argument("--calibration", metavar="CAL.json", help="apply this calibration before analysing")
    p.add_argument("--trim-warmup", action="store_true", help="drop a detected warm-up transient at the start")
    p.add_argument("--memory-limit", metavar="SIZE", default=None,
                   help="memory the analysis may take, e.g. 1G, 512M (default: IMUNOISE_MEMORY_LIMIT, else half the "
                        "memory available when it starts). A Parquet, .npy or CSV recording or a run directory whose "
                        "in-memory analysis would need more is read in blocks: the same results in bounded memory (about "
                        "600 MiB whatever its length)")
    p.add_argument("--channels", help="comma-separated channels to analyse, e.g. gx,gy,gz (default all)")
    p.add_argument("--quiet", "-q", action="store_true", help="no table, no progress bar")
    p.add_argument("--topic", metavar="NAME",
                   help="the IMU stream to read: the topic of a ROS bag or MCAP file or a PX4 ULog "
                        "(e.g. sensor_combined), the message of a MAVLink tlog or DataFlash log (e.g. SCALED_IMU2)")
    p.add_argument("--option", "-O", action="append", default=[], metavar="KEY=VALUE",
                   help="reader option, repeatable (e.g. -O gyro_unit=deg/s -O accel_unit=g for generic-csv, "
                        "-O instance=1 for a flight log)")
    t = p.add_argument_group("by temperature (thermal chamber runs; imunoise.thermal/1)")
    t.add_argument("--by-temperature", action="store_true",
                   help="analyse each temperature plateau (or ramp bin) on its own, with the bias and each term "
                        "against temperature and a temperature-compensated whole-run analysis")
    t.add_argument("--bins", default="auto", metavar="auto|plateaus|WIDTH",
                   help="segmentation: auto (default: plateaus of a step profile, else ramp bins, the reason "
                        "stated), plateaus, or ramp bins of WIDTH degC")
    t.add_argument("--bin-width", type=finite_float, default=None, metavar="C",
                   help="width of a ramp's bins, degC (5), whether auto chooses bins or --bins asks for them")
    t.add_argument("--tolerance", type=finite_float, default=0.5, metavar="C", help="a plateau stays within +-C degC (0.5)")
    t.add_argument("--min-plateau", type=finite_float, default=1200.0, metavar="S", help="shortest plateau kept, s (1200)")
    t.add_argument("--settle", type=finite_float, default=300.0, metavar="S",
                   help="dropped at the start of each plateau while the sensor settles, s (300)")
    t.add_argument("--bias-degree", type=int, default=None, metavar="D",
                   help="degree of the bias(T) polynomial (default min(2, segments - 1))")
    t.add_argument("--no-compensate", action="store_true", help="skip the temperature-compensated whole-run analysis")
    p.set_defaults(run=run)


def _thermal_options(args) -> dict | None:
    """--by-temperature's options, checked (ValueError: one line naming the flag)."""
    if not args.by_temperature:
        return None
    from imunoise.analysis.thermal import options_from

    try:
        return options_from(args.bins, args.tolerance, args.min_plateau, args.settle, args.bias_degree,
                            not args.no_compensate, args.bin_width)
    except ValueError as e:
        msg = str(e)
        for name, flag in (("bins", "--bins"), ("bin_width", "--bin-width"), ("tolerance", "--tolerance"),
                           ("min_plateau", "--min-plateau"),
                           ("settle", "--settle"), ("bias_degree", "--bias-degree")):
            if msg.startswith(name + " "):
                msg = flag + msg[len(name):]
                break
        raise ValueError(msg) from None


def _thermal_table(doc: dict) -> str:
    """Per segment and channel: temperature, bias with its 95 % interval, N and B (SI)."""
    from imunoise.analysis.noise.units import human_units, to_human

    lines = [f"{doc['source']}: {doc['segmentation']['segments']} segment(s) by {doc['segmentation']['method']} "
             f"({doc['segmentation']['reason']})"]
    for s in doc["segments"]:
        lines.append(f"  {s['temp_c']:7.2f} degC ({s['temp_lo_c']:.2f} .. {s['temp_hi_c']:.2f}), "
                     f"{s['duration_s'] / 60:.0f} min{'' if s['direction'] is None else ', ' + s['direction']}")
        for c, ch in s["channels"].items():
            m = ch["mean"]
            parts = [f"bias {m['value']:.4g} ({m['lo']:.4g} .. {m['hi']:.4g}) {m['unit']}" if m["value"] is not None else "bias -"]
            for T in ("N", "B"):
                t = ch["terms"][T]
                sensor = "gyro" if c.startswith("g") else "accel"
                u = (human_units(sensor, T) or [None])[0]
                if t.get("value") is not None:
                    v = to_human(sensor, T, t["value"], u) if u else t["value"]
                    parts.append(f"{T} {v:.3g} {u or t['unit']}")
                elif t.get("hi") is not None:
                    v = to_human(sensor, T, t["hi"], u) if u else t["hi"]
                    parts.append(f"{T} < {v:.3g} {u or t['unit']}")
            lines.append(f"    {c}: " + ", ".join(parts))
    for c, tr in doc["trends"].items():
        n = tr.get("N") or {}
        if n.get("per_degC"):
            pn = n["per_degC"]
            lines.append(f"  {c}: N per degC {pn['value']:.3g} ({pn['lo']:.3g} .. {pn['hi']:.3g}) {n['unit']}/degC, "
                         f"p(no dependence) {n['p_no_dependence']:.2g}")
    if doc.get("compensated"):
        lines.append("  compensated whole run: " + doc["compensated"]["model"])
    return "\n".join(lines)


def _format_help_with_formats(self) -> str:
    from imunoise.analysis.io.catalog import help_text

    self.epilog = ("formats (--format NAME; reader options as -O KEY=VALUE; docs/readers.md has the details):\n"
                   + help_text())
    return argparse.ArgumentParser.format_help(self)


#: keys ``-O`` may not set: ``analysis.io.read(path, format, **options)`` takes the first two itself
#: (FILE and ``--format``), and ``analyze_path`` passes the reader its own ``progress`` callback
RESERVED = {
    "path": "the recording is the FILE argument",
    "format": "use --format",
    "progress": "imunoise passes the reader its own progress callback",
}


#: the reader option ``--topic`` sets, per format (the others take ``topic`` when they take one)
TOPIC_OPTION = {"tlog": "message", "dataflash": "message", "ulog": "topic", "rosbag": "topic"}


def _topic_option(fmt: str) -> str:
    """The name of the reader option ``--topic`` stands for with format ``fmt``; ValueError
    when that reader has no stream to choose."""
    from imunoise.analysis.io import reader_options

    takes = reader_options(fmt)
    name = TOPIC_OPTION.get(fmt) or next((k for k in ("topic", "message") if k in takes), None)
    if name is None or name not in takes:
        raise ValueError(f"--topic: the {fmt} reader has no topic or message to choose "
                         f"({'it takes: -O ' + ', -O '.join(takes) if takes else 'it takes no options'})")
    return name


def _reader_options(args, fmt: str | None = None) -> dict:
    """``--topic`` and ``-O KEY=VALUE`` as keyword arguments of the reader (numbers parsed).

    ``--topic`` becomes the option of the reader of ``fmt`` that chooses the stream
    (:data:`TOPIC_OPTION`: ``message`` for tlog and DataFlash, ``topic`` for ULog and ROS bags);
    without ``fmt`` it stays ``topic``. Raises ``ValueError`` (one line for the user) for an item
    without ``=``, for a key of :data:`RESERVED`, for ``--topic`` with a reader that has no
    stream choice, and for ``--topic`` together with ``-O`` of the same option.
    """
    return parse_options(args.option, fmt, getattr(args, "topic", None))


def parse_options(items, fmt: str | None = None, topic: str | None = None, flag: str = "-O") -> dict:
    """The ``-O KEY=VALUE`` items as reader keyword arguments (see :func:`_reader_options`)."""
    opts = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{flag} wants KEY=VALUE, got {item!r}")
        name = key.strip().replace("-", "_")
        if name in RESERVED:
            raise ValueError(f"{flag} {name} is reserved, not a reader option ({RESERVED[name]})")
        v: object = value
        for conv in (int, float):
            try:
                v = conv(value)
                break
            except ValueError:
                pass
        opts[name] = v
    if topic:
        name = "topic" if fmt is None else _topic_option(fmt)
        if name in opts and opts[name] != topic:
            raise ValueError(f"--topic {topic} and {flag} {name}={opts[name]} say two things; give one")
        opts[name] = topic
    return opts


def _progress_bar(args):
    if args.quiet:
        return None, None
    size = 0
    try:
        if os.path.isdir(args.file):  # a run directory: its files, one level down included
            for root, _dirs, files in os.walk(args.file):
                size += sum(os.path.getsize(os.path.join(root, f)) for f in files)
                if root.count(os.sep) - args.file.count(os.sep) >= 1:
                    break
        else:
            size = os.path.getsize(args.file)
    except OSError:
        pass
    if not (sys.stderr.isatty() or size > LONG_BYTES):
        return None, None
    import shutil

    from tqdm import tqdm

    cols = shutil.get_terminal_size((80, 24)).columns or 80  # a pty without a size reports 0
    bar = tqdm(total=1000, file=sys.stderr, desc="analyze", unit="", ncols=min(cols, 100), leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed} {postfix}")

    def cb(frac, msg):
        bar.n = int(round(1000 * frac))
        bar.set_postfix_str(msg[:60], refresh=False)
        bar.refresh()

    return cb, bar


def run(args) -> int:
    import atexit
    import gc
    import json

    # The analysis threads its own kernels; BLAS only sees tiny matrices (the fits), where
    # OpenBLAS's worker threads (numpy's and scipy's pools) spin for nothing: ~0.25 CPU-s of the
    # 12 h benchmark on two cores. Before numpy is imported; an explicit setting wins.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

    # At exit, the interpreter's last garbage collection walks every object numba and scipy created
    # (~0.1 s of a 1 s command); frozen objects are skipped. Registered here so it runs first at
    # exit, when nothing is left to collect that matters (files are closed by then).
    atexit.register(gc.freeze)
    # Importing numba and loading its kernels allocates about a million objects: at the default
    # thresholds (700, 10, 10) the collector runs hundreds of times meanwhile, ~0.07 s of the
    # benchmark's 1.4 s on the critical path. A one-shot command can collect less often.
    gc.set_threshold(20_000, 20, 20)

    from imunoise.analysis.errors import InputError
    from imunoise.analysis.pipeline import analyze_path

    from imunoise.service.cli import distinct_outputs

    for flag, v in (("--json", args.json), ("--html", args.html), ("--format", args.format)):
        if v is not None and not v.strip():  # an empty value was skipped as if not given
            raise ValueError(f"{flag} needs a value ({'a format name' if flag == '--format' else 'a file name'}), not {v!r}")
    read_options = _reader_options(args)  # a bad -O fails before any work
    from imunoise.analysis import budget

    memory_limit = args.memory_limit
    # the settings object costs ~80 ms of imports (pydantic-settings), a tenth of a 12 h analysis:
    # read only where the variable is set (settings are case-insensitive, as the environment may be)
    if memory_limit is None and any(k.upper() == "IMUNOISE_MEMORY_LIMIT" for k in os.environ):
        from imunoise.service.config import settings

        memory_limit = settings.memory_limit
    budget.resolve(memory_limit)  # a bad size fails before any work
    thermal = _thermal_options(args)
    if not os.path.exists(args.file):
        raise InputError(args.file, "no such file or directory")
    distinct_outputs({"the recording": args.file, "--calibration": args.calibration},
                     {"--json": args.json, "--html": args.html})
    if args.topic:  # --topic is the option of this format's reader that chooses the stream
        from imunoise.analysis.io import detect

        read_options = _reader_options(args, args.format or detect(args.file))
    cb, bar = _progress_bar(args)
    try:
        extra = {} if thermal is None else {"by_temperature": thermal}
        doc = analyze_path(args.file, args.format, progress=cb, calibration=args.calibration,
                           read_options=read_options, trim_warmup=args.trim_warmup, channels=args.channels,
                           memory_limit=memory_limit, **extra)
    finally:
        if bar is not None:
            bar.close()
    from imunoise.analysis._files import atomic_write  # whole or not at all; the error names the file

    text = json.dumps(doc, indent=1, allow_nan=False)
    if args.json == "-":
        sys.stdout.write(text + "\n")
    elif args.json:
        atomic_write(args.json, text)
    if args.html:
        from imunoise.analysis.report import html

        how = args.html_plotly
        if how == "directory":  # as plotly's own write_html(include_plotlyjs="directory")
            from plotly.offline import get_plotlyjs

            atomic_write(os.path.join(os.path.dirname(os.path.abspath(args.html)), "plotly.min.js"), get_plotlyjs())
            how = "plotly.min.js"
        atomic_write(args.html, html(doc, plotly=how))
    if not args.quiet and args.json != "-":
        from imunoise.analysis.report.table import text_table

        print(_thermal_table(doc) if thermal is not None else text_table(doc))
        for p, what in ((args.json, "JSON"), (args.html, "HTML report")):
            if p:
                print(f"{what}: {p}")
    return 0
