"""The memory budget of an analysis: in memory, or read in blocks (issue #23).

``imunoise analyze --memory-limit`` (and ``IMUNOISE_MEMORY_LIMIT`` for the service's jobs) sets
how much memory an analysis may take. Where the in-memory path would need more
(:func:`in_memory_bytes`), a recording whose format is read in blocks
(:data:`imunoise.analysis.io.chunks.CHUNKED`) is analysed by the chunked path instead
(:func:`imunoise.analysis.pipeline.analyze_chunked`), whose memory does not grow with the
recording: :data:`CHUNKED_BYTES` whatever its length.

The default budget is :data:`DEFAULT_FRACTION` of the memory the machine has available when the
analysis starts (``MemAvailable`` of ``/proc/meminfo``; the physical memory where that is not
known): the analysis then leaves the other half to the rest of the machine (a recorder, the
service, a second analysis).
"""

from __future__ import annotations

import math
import os
import re

from imunoise.analysis.errors import ImunoiseError

#: the share of the available memory an analysis takes by default
DEFAULT_FRACTION = 0.5
#: the chunked path's peak resident memory, whatever the recording's length (measured with
#: bench/stream_engine.py --analyze, six channels: imports and kernels ~150 MB, two blocks of
#: 2^20 rows, the deviation engine's windows ~80 MB a thread)
CHUNKED_BYTES = 600 * 2**20
#: what the in-memory path holds per row and channel beyond the samples (the time and temperature
#: columns, the checks' window sums, the fit's and the deviation engine's working arrays),
#: measured: 382 MB peak for 4.32e6 rows x 6 channels (bench/stream_engine.py --analyze)
_ROW_FACTOR = 1.6
_BASE = 150 * 2**20

_UNITS = {"": 1, "b": 1, "k": 2**10, "kb": 10**3, "kib": 2**10, "m": 2**20, "mb": 10**6, "mib": 2**20,
          "g": 2**30, "gb": 10**9, "gib": 2**30, "t": 2**40, "tb": 10**12, "tib": 2**40}


def parse_size(text, what: str = "memory limit") -> int:
    """Bytes from ``"1G"``, ``"512M"``, ``"1.5GiB"``, ``"2GB"`` or a plain number of bytes.

    K, M, G, T and KiB... are powers of 1024, kB, MB, GB, TB powers of 1000 (IEC 80000-13 and the
    SI). An ImunoiseError, one line, for anything else.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        v = float(text)
        unit = ""
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", str(text))
        if not m or m.group(2).lower() not in _UNITS:
            raise ImunoiseError(f"{what} {text!r}: give a size such as 1G, 512M, 1.5GiB or a number of bytes")
        v, unit = float(m.group(1)), m.group(2).lower()
    b = v * _UNITS[unit]
    if not math.isfinite(b) or b <= 0:
        raise ImunoiseError(f"{what} {text!r}: must be a positive size")
    return int(b)


def available_bytes() -> int:
    """The memory available to new work now: ``MemAvailable`` (Linux), else the physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def resolve(limit=None) -> int:
    """The budget in bytes: ``limit`` (a size, :func:`parse_size`), or with None / ``"auto"``
    :data:`DEFAULT_FRACTION` of :func:`available_bytes`."""
    if limit is None or (isinstance(limit, str) and limit.strip().lower() in ("", "auto")):
        return int(DEFAULT_FRACTION * available_bytes())
    return parse_size(limit)


def in_memory_bytes(rows: int, channels: int) -> int:
    """The in-memory path's peak for a recording of ``rows`` x ``channels`` (float64 samples)."""
    return int(_BASE + _ROW_FACTOR * rows * (channels + 2) * 8)


def describe(n: int) -> str:
    """``n`` bytes for a message: 1.5 GiB, 600 MiB."""
    for unit, f in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= f:
            return f"{n / f:.3g} {unit}"
    return f"{n} B"


__all__ = ["parse_size", "resolve", "available_bytes", "in_memory_bytes", "describe", "DEFAULT_FRACTION",
           "CHUNKED_BYTES"]
