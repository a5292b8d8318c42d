"""``imunoise analyze`` of multi-hour recordings: bounded memory against in memory (issue #23).

    .venv/bin/python -m bench.analyze_memory [--hours 1,6,24] [--memory-hours 1,6,24] [--rate 1000]
                                             [--limit 1G] [--dir DIR] [--format parquet|csv|npy]

For each length, a six-channel recording at ``--rate`` (white noise, a random walk and gravity on
az, a temperature column) is written block by block as imunoise writes Parquet (float64, PLAIN,
uncompressed, row groups of 2^20 rows; 4.8 GB at 24 h, 1 kHz), then analysed by the command users
run, each time in a fresh process: ``imunoise analyze FILE --json OUT --memory-limit LIMIT``
(the chunked path) and, for ``--memory-hours``, ``--memory-limit 64G`` (the in-memory path).
Reported per run: wall time of the whole command, its peak resident memory (VmHWM of the process
image, read as it exits), the path it took, and for the lengths both ran the ratio of the wall
times and the largest relative difference of any ADEV value between the two documents. The
files and the phase spool go to ``--dir`` (default the system's temporary directory).
``--by-temperature`` gives the recording a chamber's four temperature steps (gx's bias following
them) and analyses it by temperature. ``--format csv`` or ``npy`` writes the same samples as imunoise CSV (Arrow's CSV writer, block by
block, under imunoise's header) or as a ``.npy`` array of (n, 8) float64 instead.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHANNELS = ("gx", "gy", "gz", "ax", "ay", "az")

# the CLI, then this process image's peak (VmHWM; ru_maxrss would keep the forking parent's)
WRAP = r"""
import sys
from imunoise.service.cli import main
rc = main(sys.argv[1:])
for line in open("/proc/self/status"):
    if line.startswith("VmHWM:"):
        sys.stderr.write("VMHWM_KB %s\n" % line.split()[1])
sys.exit(rc)
"""


#: --by-temperature: the chamber's steps (degC), each a quarter of the run, its first tenth a ramp
STEPS = (-10.0, 10.0, 30.0, 50.0)


def chamber(t: np.ndarray, duration: float) -> np.ndarray:
    """The temperature of a step profile over ``duration`` seconds (:data:`STEPS`)."""
    step = duration / len(STEPS)
    k = np.minimum((t // step).astype(int), len(STEPS) - 1)
    into = (t - k * step) / (0.1 * step)
    prev = np.asarray(STEPS)[np.maximum(k - 1, 0)]
    here = np.asarray(STEPS)[k]
    return np.where((k > 0) & (into < 1.0), prev + (here - prev) * np.clip(into, 0, 1), here)


def write(path: Path, n: int, rate: float, seed: int = 1, thermal: bool = False) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.analysis.io.parquet import page_options

    rows = 1 << 20
    schema = pa.schema([("t", pa.float64()), *[(c, pa.float64()) for c in CHANNELS], ("temp", pa.float64())])
    walk = np.zeros(6)
    with pq.ParquetWriter(str(path), schema, compression="none", use_dictionary=False,
                          **page_options(rows)) as w:
        for a in range(0, n, rows):
            m = min(rows, n - a)
            r = np.random.default_rng([seed, a])
            y = 1e-3 * r.standard_normal((m, 6))
            steps = 1e-7 * r.standard_normal((m, 6))
            y += walk + steps.cumsum(axis=0)
            walk = walk + steps.sum(axis=0)
            y[:, 5] += 9.80665
            t = np.arange(a, a + m) / rate
            temp = chamber(t, n / rate) if thermal else 25.0 + 0.5 * np.sin(t / 3600.0)
            if thermal:
                y[:, 0] += 1e-5 * (temp - 25.0)  # gx's bias follows the temperature
            cols = {"t": t, **{c: y[:, j] for j, c in enumerate(CHANNELS)}, "temp": temp}
            w.write_table(pa.table(cols, schema=schema), row_group_size=rows)


def write_as(fmt: str, path: Path, n: int, rate: float, work: Path, thermal: bool = False) -> None:
    """The recording :func:`write` makes, as ``fmt`` (parquet, csv, npy), written a block at a time."""
    if fmt == "parquet":
        write(path, n, rate, thermal=thermal)
        return
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    src = work / "source.parquet"
    write(src, n, rate, thermal=thermal)
    names = ("t", *CHANNELS, "temp")
    pf = pq.ParquetFile(str(src))
    if fmt == "csv":
        with open(path, "wb") as f:
            f.write((",".join(names) + "\n").encode())
            for b in pf.iter_batches(batch_size=1 << 20):
                pacsv.write_csv(b, f, write_options=pacsv.WriteOptions(include_header=False))
    elif fmt == "npy":
        out = np.lib.format.open_memmap(str(path), mode="w+", dtype=np.float64, shape=(n, len(names)))
        pos = 0
        for b in pf.iter_batches(batch_size=1 << 20):
            k = b.num_rows
            for j, c in enumerate(names):
                out[pos:pos + k, j] = b.column(c).to_numpy()
            pos += k
        out.flush()
        del out
    else:
        raise SystemExit(f"--format must be parquet, csv or npy, not {fmt!r}")
    src.unlink()


def run(path: Path, limit: str, out: Path, spool: str, extra=()) -> dict:
    env = dict(os.environ, TMPDIR=spool)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", WRAP, "analyze", str(path), "--json", str(out), "-q",
                        "--memory-limit", limit, *extra], capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"imunoise analyze failed: {p.stderr.strip()[-2000:]}")
    kb = [int(line.split()[1]) for line in p.stderr.splitlines() if line.startswith("VMHWM_KB")]
    doc = json.loads(out.read_text())
    return {"wall_s": wall, "peak_mib": kb[-1] / 1024 if kb else None, "path": doc["engine"]["path"], "doc": doc}


def _max_rel(a: dict, b: dict) -> float:
    if "segments" in a:  # a thermal document: every segment's, and the compensated run's
        parts = [(sa, sb) for sa, sb in zip(a["segments"], b["segments"])]
        if a.get("compensated") and b.get("compensated"):
            parts.append((a["compensated"], b["compensated"]))
        return max(_max_rel(x, y) for x, y in parts)
    worst = 0.0
    for c in a["channels"]:
        x, y = np.array(a["channels"][c]["adev"], float), np.array(b["channels"][c]["adev"], float)
        worst = max(worst, float(np.max(np.abs(x / y - 1.0))))
    return worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--hours", default="1,6,24")
    ap.add_argument("--memory-hours", default="1,6,24")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--limit", default="1G")
    ap.add_argument("--dir", default=None)
    ap.add_argument("--keep", action="store_true", help="keep the recordings")
    ap.add_argument("--format", default="parquet", choices=("parquet", "csv", "npy"))
    ap.add_argument("--by-temperature", action="store_true",
                    help="a chamber's four temperature steps in the recording, analysed with --by-temperature")
    a = ap.parse_args(argv)
    hours = [float(h) for h in a.hours.split(",") if h]
    mem_hours = {float(h) for h in a.memory_hours.split(",") if h}
    work = Path(a.dir or tempfile.mkdtemp(prefix="imunoise-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    what = {"parquet": "Parquet as imunoise writes it", "csv": "imunoise CSV", "npy": ".npy"}[a.format]
    print(f"imunoise analyze, six channels at {a.rate:g} Hz, {what}; "
          f"chunked: --memory-limit {a.limit}; in memory: --memory-limit 64G")
    print(f"{'hours':>6} {'rows':>11} {'file GB':>8} {'path':>9} {'wall s':>8} {'peak MiB':>9} {'x in-mem':>9} {'max rel':>9}")
    for h in hours:
        n = int(round(h * 3600 * a.rate))
        f = work / f"r{h:g}h{'-chamber' if a.by_temperature else ''}.{a.format}"
        if not f.exists():
            write_as(a.format, f, n, a.rate, work, thermal=a.by_temperature)
        extra = ()
        if a.by_temperature:  # plateaus of half a step after 60 s of settling
            extra = ("--by-temperature", "--min-plateau", f"{h * 3600 / len(STEPS) / 2:g}", "--settle", "60")
        size = f.stat().st_size / 1e9
        res = {}
        for kind, limit in (("chunked", a.limit), ("in_memory", "64G")):
            if kind == "in_memory" and h not in mem_hours:
                continue
            res[kind] = run(f, limit, work / f"{kind}.json", str(work), extra)
        for kind, r in res.items():
            ratio = rel = ""
            if kind == "chunked" and "in_memory" in res:
                ratio = f"{r['wall_s'] / res['in_memory']['wall_s']:.2f}"
                rel = f"{_max_rel(r['doc'], res['in_memory']['doc']):.1e}"
            print(f"{h:>6g} {n:>11} {size:>8.2f} {r['path']:>9} {r['wall_s']:>8.1f} {r['peak_mib']:>9.0f} {ratio:>9} {rel:>9}",
                  flush=True)
        if not a.keep:
            f.unlink()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
