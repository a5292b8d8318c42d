"""Time and peak memory of the chunked overlapping ADEV against the batch engine (issue #23).

    .venv/bin/python -m bench.stream_engine [--hours 1,6,24] [--batch-hours 1,6] [--rate 1000]
                                            [--channels 6] [--window 4194304]

Each case runs in a fresh process: the rate samples (white noise plus a random walk on the
accelerometers' 9.8 m/s^2) are generated block by block from a seed, so that the series never
exists whole for the chunked engine; the batch engine gets the same samples as one array (its
peak includes them, as an in-memory analysis's does). Reported: the engine's wall time (the
generation's own time, measured in a separate pass over the same blocks, subtracted), the peak
resident memory over the process's start-up (imports, kernels), and for the sizes both ran the
largest relative difference of the deviations. The phase spool goes to the system's temporary
directory (8 bytes per sample and channel: 4.1 GB at 24 h, 1 kHz, six channels).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
import numpy as np
mode, n, k, rate, window = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
ROWS = 1 << 18
def blocks():
    for a in range(0, n, ROWS):
        r = np.random.default_rng(a)
        m = min(ROWS, n - a)
        y = 1e-3 * r.standard_normal((m, k))
        y += 1e-7 * r.standard_normal((m, k)).cumsum(axis=0)  # (a walk per block: enough for the sums' cost)
        y[:, k // 2:] += 9.80665
        yield y
from imunoise.analysis import oadev
from imunoise.analysis.deviation.stream import stream_oadev
oadev(np.random.default_rng(0).standard_normal((5000, k)), rate, "freq")  # kernels loaded
stream_oadev(lambda: [np.random.default_rng(0).standard_normal((5000, k))], rate)
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
for _ in blocks():
    pass
gen = time.perf_counter() - t0
t0 = time.perf_counter()
if mode == "stream":
    res = stream_oadev(blocks, rate, "octave", window=window)
    wall = time.perf_counter() - t0 - 2 * gen  # it reads the input twice
else:
    y = np.concatenate(list(blocks()))
    t1 = time.perf_counter()
    res = oadev(y, rate, "freq", "octave")
    wall = time.perf_counter() - t1
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"mode": mode, "n": n, "wall_s": wall, "gen_s": gen, "base_mib": base / 1024, "peak_mib": peak / 1024,
                  "dev": np.asarray(res.dev).tolist()}))
"""


def run(mode, n, a):
    p = subprocess.run([sys.executable, "-c", CHILD, mode, str(n), str(a.channels), str(a.rate), str(a.window)],
                       capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    if p.returncode:
        raise SystemExit(f"{mode} {n}: {p.stderr[-2000:]}")
    return json.loads(p.stdout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", default="1,6,24")
    ap.add_argument("--batch-hours", default="1,6")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--channels", type=int, default=6)
    ap.add_argument("--window", type=int, default=1 << 22)
    a = ap.parse_args(argv)
    import numpy as np

    print(f"{a.channels} channels at {a.rate:g} Hz; peak = resident memory over the start-up's")
    print("| hours | samples per channel | chunked: time | chunked: peak | batch: time | batch: peak | max rel. difference |")
    print("|---|---|---|---|---|---|---|")
    batch = {float(h) for h in a.batch_hours.split(",") if h}
    for h in (float(x) for x in a.hours.split(",") if x):
        n = int(h * 3600 * a.rate)
        s = run("stream", n, a)
        grow = s["peak_mib"] - s["base_mib"]
        cells = [f"{h:g}", f"{n:.3g}", f"{s['wall_s']:.1f} s", f"{grow:.0f} MiB"]
        if h in batch:
            b = run("batch", n, a)
            diff = float(np.max(np.abs(np.array(s["dev"]) / np.array(b["dev"]) - 1)))
            cells += [f"{b['wall_s']:.1f} s", f"{b['peak_mib'] - b['base_mib']:.0f} MiB", f"{diff:.1e}"]
        else:
            cells += ["-", "-", "-"]
        print("| " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
