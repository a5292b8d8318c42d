"""End-to-end ``imunoise analyze`` vs the pipeline a user writes today (pandas + allantools).

    python -m bench analyze                    # 12 h at 200 Hz, 6 channels (8.64e6 rows)
    python -m bench analyze -- --hours 1       # a quick run
    python -m bench analyze -- --dir /tmp/x    # keep the generated files there for reruns

Workload (issue #3): a simulated static recording (``imunoise.analysis.simulate.static_recording``, the
bmi088 preset: white noise, flicker, random walk, biases, gravity), written as imunoise CSV and
as Parquet. Timed, each in a fresh process, wall clock, imports included:

* ``baseline``: ``pandas.read_csv(csv)`` then ``allantools.oadev(column, rate, "freq", taus)``
  for each of the 6 channels, on the taus ``imunoise analyze`` uses (octave); the ratios are
  against it. ``baseline, read_parquet`` (printed beside it): the same with
  ``pandas.read_parquet`` of the pandas-written file, what a user with Parquet writes;
* ``ours parquet`` / ``ours csv``: ``imunoise analyze FILE --json OUT -q`` (reading, checks,
  Allan deviation of all channels in one 2-D call, fits with intervals, slope reading, JSON);
  the Parquet file as ``imunoise.analysis.io.write`` writes it (float columns plain, uncompressed), and
  the same samples as pandas writes them by default (``DataFrame.to_parquet``: Snappy,
  dictionaries, pandas' own metadata).

Two floors, each also timed in a fresh process in the same alternation, say how far any
implementation can go on this machine (issue #23's 20x is a budget of baseline / 20):

* ``floor, read_table``: ``import numpy, pyarrow.parquet``, ``pyarrow.parquet.read_table`` of
  the pandas-written file's six channels and ``to_numpy`` of each, nothing else: what reading
  that file with the standard reader costs before any analysis;
* ``floor, samples' memory``: ``import numpy`` and one write of a fresh array of the samples'
  size (rows x 6 float64, ``imunoise.analysis._memory.empty``, pre-faulted as the readers'
  buffers are): what holding the decoded samples costs a fresh process on this machine, before
  they are read or analysed (the kernel's zeroing and mapping of every page, and its freeing at
  exit).

The warm stage breakdown printed last adds what the deviation and the checks take.

Each is run ``--runs`` times (default 3), alternating, and the medians compared.
Goals: baseline / ours-parquet >= 10 and baseline / ours-csv >= 1 (issue #3); baseline / ours >=
20 on both Parquet files (issue #23). The exit status is 1 when a goal is missed. A stage breakdown of ours (from the progress callback, in this process) follows.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BASELINE = r"""
import sys, time, json
t0 = time.perf_counter()
import numpy as np, pandas, allantools
src, rate, taus = sys.argv[1], float(sys.argv[2]), json.loads(sys.argv[3])
df = pandas.read_parquet(src) if src.endswith(".parquet") else pandas.read_csv(src)
t1 = time.perf_counter()
out = {}
for ch in ("gx", "gy", "gz", "ax", "ay", "az"):
    tau, dev, err, n = allantools.oadev(df[ch].to_numpy(), rate=rate, data_type="freq", taus=taus)
    out[ch] = [float(tau[1]), float(dev[1])]
t2 = time.perf_counter()
print(json.dumps({"read": t1 - t0, "oadev": t2 - t1, "check": out}))
"""


FLOOR_READ = r"""
import sys
import numpy as np, pyarrow.parquet as pq
cols = [c.to_numpy() for c in pq.read_table(sys.argv[1], columns=["gx", "gy", "gz", "ax", "ay", "az"]).columns]
print(len(cols[0]))
"""

FLOOR_MEMORY = r"""
import sys
import numpy as np
from imunoise.analysis import _memory
a = _memory.empty((int(sys.argv[1]), 6))
a[:] = 1.0
print(a.nbytes)
"""


def _imunoise() -> str:
    exe = Path(sys.executable).with_name("imunoise")
    return str(exe) if exe.exists() else "imunoise"


def _timed(cmd, **kw) -> tuple[float, subprocess.CompletedProcess]:
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    return time.perf_counter() - t, r


class _Failed(Exception):
    """A timed command exited non-zero (its stderr is the message)."""


def _timed_ok(cmd) -> tuple[float, subprocess.CompletedProcess]:
    dt, r = _timed(cmd)
    if r.returncode:
        raise _Failed(r.stderr)
    return dt, r


def make_files(directory: Path, hours: float, rate: float, seed: int = 7) -> tuple[Path, Path, Path]:
    from imunoise.analysis import io
    from imunoise.analysis.simulate import static_recording

    stem = f"static-{hours:g}h-{rate:g}hz-{seed}"
    pq, csv, snappy = directory / f"{stem}.parquet", directory / f"{stem}.csv", directory / f"{stem}-pandas.parquet"
    if pq.exists() and csv.exists() and snappy.exists():
        return pq, csv, snappy
    t = time.perf_counter()
    rec = static_recording(hours * 3600.0, rate, seed=seed)
    print(f"generated {len(rec)} x {len(rec.channels)} samples in {time.perf_counter() - t:.1f} s", flush=True)
    t = time.perf_counter()
    io.write(rec, pq)
    print(f"wrote {pq.name} ({pq.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t:.1f} s", flush=True)
    t = time.perf_counter()
    io.write(rec, csv)
    print(f"wrote {csv.name} ({csv.stat().st_size / 1e6:.0f} MB) in {time.perf_counter() - t:.1f} s", flush=True)
    import pandas

    cols = {"t": rec.t, **{c: rec.data[:, j] for j, c in enumerate(rec.channels)}}
    if rec.temp is not None:
        cols["temp"] = rec.temp
    pandas.DataFrame(cols).to_parquet(snappy)  # as pandas writes by default: Snappy, dictionaries
    print(f"wrote {snappy.name} ({snappy.stat().st_size / 1e6:.0f} MB, pandas' defaults)", flush=True)
    return pq, csv, snappy


def stages(path: Path) -> list[tuple[str, float]]:
    """Wall time per pipeline stage, from the progress callback (in this process, warm)."""
    from imunoise.analysis.pipeline import analyze_path

    marks = []
    t0 = time.perf_counter()
    analyze_path(path, progress=lambda f, m: marks.append((time.perf_counter() - t0, m)))
    out, prev_t, prev_m = [], 0.0, "start"
    for t, m in marks:
        out.append((prev_m, t - prev_t))
        prev_t, prev_m = t, m
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench analyze", description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=12.0)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--runs", type=int, default=3, help="fresh-process runs of each pipeline (medians reported)")
    ap.add_argument("--dir", type=Path, default=None, help="where to keep the generated files (default: a temp dir)")
    args = ap.parse_args(argv)
    tmp = None
    if args.dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="imunoise-bench-analyze-")
        directory = Path(tmp.name)
    else:
        directory = args.dir
        directory.mkdir(parents=True, exist_ok=True)
    try:
        pq, csv, snappy = make_files(directory, args.hours, args.rate)
        out = directory / "out.json"
        exe = _imunoise()
        ours = {"parquet": pq, "csv": csv, "snappy": snappy}
        runs = {name: [] for name in (*ours, "baseline", "read_parquet", "floor_read", "floor_memory")}
        taus, base = None, None
        for k in range(args.runs):  # alternating, so a slow spell of the machine hits all of them
            for name, path in ours.items():
                runs[name].append(_timed_ok([exe, "analyze", str(path), "--json", str(out), "-q"])[0])
                if taus is None:
                    first = json.loads(out.read_text())
                    taus, rows = first["channels"]["gx"]["tau"], first["input"]["samples"]
            dt, r = _timed_ok([sys.executable, "-c", BASELINE, str(csv), str(args.rate), json.dumps(taus)])
            runs["baseline"].append(dt)
            if base is None or dt == min(runs["baseline"]):
                base = json.loads(r.stdout.strip().splitlines()[-1])
            dt, r = _timed_ok([sys.executable, "-c", BASELINE, str(snappy), str(args.rate), json.dumps(taus)])
            runs["read_parquet"].append(dt)
            runs["floor_read"].append(_timed_ok([sys.executable, "-c", FLOOR_READ, str(snappy)])[0])
            runs["floor_memory"].append(_timed_ok([sys.executable, "-c", FLOOR_MEMORY, str(rows)])[0])
            print(f"run {k + 1}/{args.runs}: Parquet {runs['parquet'][-1]:.2f} s, CSV {runs['csv'][-1]:.2f} s, "
                  f"baseline {dt:.2f} s", flush=True)
        all_runs = {k: runs[k] for k in ("parquet", "snappy", "csv", "baseline", "read_parquet", "floor_read",
                                         "floor_memory")}
        t_pq, t_sn, t_csv, t_base, t_rp, t_fr, t_fm = (statistics.median(v) for v in all_runs.values())
        # same numbers: allantools' second tau against ours
        doc = json.loads(out.read_text())
        ours_dev = doc["channels"]["gx"]["adev"][1]
        agree = abs(base["check"]["gx"][1] / ours_dev - 1)
        n = doc["samples"]
        print(f"\nrecording: {n} rows x 6 channels ({args.hours:g} h at {args.rate:g} Hz), {len(taus)} octave taus")
        from imunoise.analysis import _jit

        print(f"kernels of imunoise: {_jit.status()} (analysis._jit)")
        print(f"medians of {args.runs} alternating runs (all: {json.dumps({k: [round(x, 2) for x in v] for k, v in all_runs.items()})})")
        print(f"{'pipeline':34s} {'wall s':>8s} {'vs baseline':>12s}")
        print(f"{'baseline: pandas.read_csv':34s} {base['read']:8.2f}   (fastest baseline run)")
        print(f"{'baseline: allantools.oadev x 6':34s} {base['oadev']:8.2f}")
        print(f"{'baseline total (fresh process)':34s} {t_base:8.2f} {1.0:12.2f}")
        print(f"{'baseline, read_parquet (pandas file)':34s} {t_rp:8.2f} {t_base / t_rp:11.1f}x")
        print(f"{'imunoise analyze  Parquet':34s} {t_pq:8.2f} {t_base / t_pq:11.1f}x")
        print(f"{'imunoise analyze  Parquet, pandas':34s} {t_sn:8.2f} {t_base / t_sn:11.1f}x")
        print(f"{'imunoise analyze  CSV':34s} {t_csv:8.2f} {t_base / t_csv:11.1f}x")
        pair = [b / q for b, q in zip(runs["baseline"], runs["parquet"])]  # each run's own pair: drift cancels
        print(f"per-run ratios, baseline / Parquet of the same run: {' '.join(f'{r:.1f}' for r in pair)} "
              f"(median {statistics.median(pair):.1f}x)")
        pair = [b / q for b, q in zip(runs["read_parquet"], runs["snappy"])]
        print(f"against read_parquet, both on the pandas file: {t_rp / t_sn:.1f}x "
              f"(per run {' '.join(f'{r:.1f}' for r in pair)})")
        print(f"oadev at tau = {taus[1]:g} s, gx: allantools / ours - 1 = {agree:.1e}")
        print(f"\nissue #23's 20x is a budget of baseline / 20 = {t_base / 20:.2f} s a run; the floors, fresh processes:")
        print(f"  {t_fr:6.2f} s  pyarrow.parquet.read_table of the pandas file, nothing else "
              f"({t_fr / (t_base / 20):.1f}x the budget)")
        print(f"  {t_fm:6.2f} s  numpy imported and a fresh array of the samples' size written once "
              f"({t_fm / (t_base / 20):.1f}x the budget)")
        print("\nstages of ours from Parquet (this process, warm):")
        for m, dt in stages(pq):
            print(f"  {dt:7.2f} s  {m}")
        ok = t_base / t_pq >= 10.0 and t_base / t_csv >= 1.0 and agree < 1e-9
        print(f"\ngoals of issue #3 (Parquet >= 10x, CSV >= 1x, same numbers): {'met' if ok else 'NOT met'}")
        ok23 = min(t_base / t_pq, t_base / t_sn) >= 20.0
        print(f"goal of issue #23 (both Parquet files >= 20x): {'met' if ok23 else 'NOT met'}")
        return 0 if ok and ok23 else 1
    except _Failed as e:
        print(e, file=sys.stderr)
        return 1
    finally:
        if tmp is not None:
            tmp.cleanup()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
