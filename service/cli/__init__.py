"""The ``imunoise`` command: one entry point, one module per subcommand.

Each subcommand module defines ``register(subparsers)`` and ``run(args) -> int`` and imports the
heavy packages only inside ``run``, so ``imunoise analyze`` never loads the web stack.
Errors the user can act on (:class:`imunoise.analysis.errors.ImunoiseError`, ``ValueError``, ``OSError``)
are printed as one line on stderr with exit status 2; set ``IMUNOISE_DEBUG=1`` for a traceback.
"""

from __future__ import annotations

import argparse
import re
import importlib
import os
import sys

from imunoise.analysis._args import NotANumber, finite_float  # noqa: F401 - the subcommands' number type

#: subcommand name -> module under service.cli
SUBCOMMANDS = {
    "analyze": "analyze",
    "simulate": "simulate",
    "export": "export",
    "plan": "plan",
    "calibrate": "calibrate",
    "acquire": "acquire",
    "agent": "agent",
    "serve": "serve",
    "worker": "worker",
    "token": "token",
    "demo": "demo",
}


def distinct_outputs(inputs: dict, outputs: dict, directories: tuple = ()) -> None:
    """ValueError when an output file (``{"--json": path, ...}``, None or "-" skipped) is one of
    the inputs or another output: writing it would replace the recording, the analysis or the
    other file without a word. Paths are compared as the files they name (links and relative
    spellings included). An output file whose directory does not exist is refused too, before
    any work (the analysis of a night's recording must not end in "No such file or directory");
    outputs named in ``directories`` are directories their writer creates (a EuRoC dataset)."""
    def key(p):
        try:
            st = os.stat(p)
            return ("file", st.st_dev, st.st_ino)
        except OSError:  # not there yet: compare the absolute path
            return ("path", os.path.realpath(p))

    seen = {key(p): name for name, p in inputs.items() if p}
    for name, p in outputs.items():
        if not p or p == "-":
            continue
        parent = os.path.dirname(os.path.abspath(p))
        if name not in directories:
            if not os.path.isdir(parent):
                raise ValueError(f"{name} {p}: the directory {parent} does not exist; create it or give another path")
            if os.path.isdir(p):
                raise ValueError(f"{name} {p} is a directory; give a file name")
        k = key(p)
        if k in seen:
            raise ValueError(f"{name} {p} is also {seen[k]}: writing it would overwrite that; give another file")
        seen[k] = f"{name} {p}"


def build_parser() -> argparse.ArgumentParser:
    from imunoise.analysis import __version__

    p = argparse.ArgumentParser(prog="imunoise", description="IMU noise characterisation and calibration.")
    p.add_argument("--version", action="version", version=f"imunoise {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for name, mod in SUBCOMMANDS.items():
        try:
            m = importlib.import_module(f"imunoise.service.cli.{mod}")
        except ModuleNotFoundError as e:
            if e.name != f"imunoise.service.cli.{mod}":
                raise
            continue  # subcommand not built yet
        m.register(sub)
    return p


#: options whose value is a comma-separated list that may start with a negative number
#: (``--temperature-steps -20,0,25``): argparse would take the value for an option
LIST_OPTIONS = ("--temperature-steps", "--temperature-ramp", "--warmup")
_NEGATIVE_LIST = re.compile(r"^-\d|^-\.\d")


def _join_negative_lists(argv: list[str]) -> list[str]:
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a in LIST_OPTIONS and i + 1 < len(argv) and _NEGATIVE_LIST.match(argv[i + 1]):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        out.append(a)
        i += 1
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(_join_negative_lists(list(sys.argv[1:] if argv is None else argv)))
    if not getattr(args, "run", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        print("imunoise: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `imunoise analyze ... | head`: the reader left, nothing to report
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except Exception as e:  # one line for the user, never a traceback (unless asked for)
        if os.environ.get("IMUNOISE_DEBUG"):
            raise
        from imunoise.analysis.errors import ImunoiseError

        kind = "error" if isinstance(e, (ImunoiseError, ValueError, OSError, MemoryError)) else "internal error"
        msg = " ".join(str(e).split()) or type(e).__name__
        if isinstance(e, MemoryError):  # a request too large for this machine (a week at 1 MHz, ...)
            msg = f"not enough memory for what was asked ({msg}); ask for less"
        print(f"imunoise: {kind}: {msg}", file=sys.stderr)
        return 2 if kind == "error" else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
