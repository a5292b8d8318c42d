"""Remote acquisition agent cost (issue #20): CPU per 1 kHz device, and upload rate of a backlog.

    .venv/bin/python -m bench agent                      # 30 s at 1 kHz, then a 200 MB backlog
    .venv/bin/python -m bench agent -- --seconds 60 --backlog-mb 500 --protocol xsens

Real parts: ``imunoise serve`` (SQLite in a temporary data directory), ``imunoise agent`` on a
simulated IMU (``python -m imunoise.acquisition.simserial``, a pty, 1 kHz), everything on loopback.

1. CPU: the agent process's user+system time (``/proc/PID/stat``) over a steady window of a run
   it records and uploads as it goes (after a 4 s warm-up), as a percentage of one core; the
   budget is acquisition's, about 5 % of a core per 1 kHz device (bench acquire).
2. Backlog: a spool holding an ended run of ``--backlog-mb`` MB of part files (10 s at 1 kHz each,
   as the agent's recorder writes them) is handed to a fresh agent, which uploads it oldest
   first; the rate is the bytes over the time from the agent's start to the last file confirmed
   (SHA-256 on both sides, an fsync per file on the service).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).with_name("imunoise")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime


def _wait(pred, timeout, what):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(0.2)
    raise SystemExit(f"bench agent: timed out waiting for {what}")


def _serve(tmp: Path):
    import httpx

    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    env.update(IMUNOISE_DATA_DIR=str(tmp / "data"), IMUNOISE_LOG_LEVEL="warning", IMUNOISE_SERIAL_PORTS=f"/dev/*,{tmp}/*",
               IMUNOISE_LIVE_INTERVAL_S="3600")
    port = _free_port()
    tok = subprocess.run([str(BIN), "token", "create", "--name", "bench", "--agent", "bench"], env=env,
                         capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
    lab = subprocess.run([str(BIN), "token", "create", "--name", "lab"], env=env, capture_output=True, text=True,
                         check=True).stdout.strip().splitlines()[-1]
    log = open(tmp / "serve.log", "ab")
    p = subprocess.Popen([str(BIN), "serve", "--host", "127.0.0.1", "--port", str(port)], env=env, stdout=log,
                         stderr=subprocess.STDOUT, start_new_session=True)
    url = f"http://127.0.0.1:{port}"

    def up():
        try:
            return httpx.get(url + "/api/v1/health", timeout=2).status_code == 200
        except httpx.HTTPError:
            return False

    _wait(up, 40, "the service")
    return p, url, tok, lab, env


def _agent(url, tok, spool: Path, link: Path, protocol: str, tmp: Path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    log = open(tmp / "agent.log", "ab")
    return subprocess.Popen([str(BIN), "agent", "--server", url, "--token", tok, "--name", "bench", "--spool",
                             str(spool), "--port", str(link), "--protocol", protocol, "--baud", "921600",
                             "--device-name", "bench-imu", "--heartbeat", "2"], env=env, stdout=log,
                            stderr=subprocess.STDOUT, start_new_session=True)


def _stop(p):
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)


def _backlog(run_dir: Path, mb: float, rate: float) -> int:
    """Part files of 10 s at ``rate`` in the recorder's columns, until ``mb`` MB: their bytes."""
    import numpy as np
    import pyarrow as pa
    import pyarrow.parquet as pq

    from imunoise.acquisition.agent import PART_CHUNKS

    (run_dir / "data").mkdir(parents=True)
    rng = np.random.default_rng(1)
    total, k, t0 = 0, 0, 0.0
    n = int(10 * rate)
    while total < mb * 1e6:
        t = t0 + np.arange(n) / rate
        cols = {"t": t, **{c: rng.normal(size=n) * 1e-3 for c in ("gx", "gy", "gz", "ax", "ay")},
                "az": 9.81 + rng.normal(size=n) * 1e-3, "temp": np.full(n, 25.0), "device_time": t,
                "counter": np.arange(k * n, (k + 1) * n, dtype=np.int64), "host_mono": t, "host_wall": t + 1.7e9,
                "segment": np.zeros(n, dtype=np.int32)}
        f = run_dir / "data" / f"{k * PART_CHUNKS:010d}-{(k + 1) * PART_CHUNKS - 1:010d}.parquet"
        pq.write_table(pa.table(cols), f)
        total += f.stat().st_size
        k += 1
        t0 = t[-1] + 1.0 / rate
    (run_dir / "manifest.json").write_text(json.dumps({"schema": "imunoise.run/1", "device": {"name": "bench-imu"},
                                                       "counters": {"frames_ok": k * n}}))
    return total


def main(argv=None) -> int:
    import httpx

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="the CPU window (after a 4 s warm-up)")
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--protocol", default="vectornav")
    ap.add_argument("--backlog-mb", type=float, default=200.0)
    a = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="imunoise-bench-agent-"))
    srv, url, tok, lab, env = _serve(tmp)
    c = httpx.Client(base_url=url, timeout=60, headers={"Authorization": f"Bearer {lab}"})
    sim = agent = None
    try:
        link = tmp / "imu0"
        sim = subprocess.Popen([sys.executable, "-m", "imunoise.acquisition.simserial", "--serial", a.protocol, "--rate",
                                str(a.rate), "--link", str(link), "--wait-for-reader",
                                "--duration", str(a.seconds + 60)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                               start_new_session=True)
        _wait(lambda: link.exists(), 20, "the simulator's pty")
        agent = _agent(url, tok, tmp / "spool", link, a.protocol, tmp)
        dev = _wait(lambda: next((d for d in c.get("/api/v1/devices").json() if d.get("agent") == "bench"), None), 40,
                    "the agent's registration")
        run = c.post("/api/v1/runs", json={"device_id": dev["id"], "duration_s": a.seconds + 8}).json()
        _wait(lambda: c.get(f"/api/v1/runs/{run['id']}").json()["state"] == "recording", 30, "recording")
        time.sleep(4)
        cpu0, w0 = _cpu_s(agent.pid), time.monotonic()
        time.sleep(a.seconds)
        cpu1, w1 = _cpu_s(agent.pid), time.monotonic()
        _wait(lambda: c.get(f"/api/v1/runs/{run['id']}").json()["state"] in ("done", "failed"), 90, "the run done")
        out = c.get(f"/api/v1/runs/{run['id']}").json()
        pct = 100 * (cpu1 - cpu0) / (w1 - w0)
        cnt = out["counters"]
        print(f"agent, one {a.rate:g} Hz {a.protocol} device, recording and uploading as it goes: "
              f"{pct:.2f} % of a core over {w1 - w0:.0f} s (budget: acquisition's, ~5 %)")
        print(f"  run {out['id']}: {out['state']}, {out['samples']} samples, frames_ok {cnt.get('frames_ok')}, "
              f"{cnt.get('segments_received')} of {cnt.get('segments_total')} data files, "
              f"upload_retries {cnt.get('upload_retries')}")
        _stop(agent)
        agent = None
        # the backlog: an ended run in a fresh spool, handed to a new agent
        run2 = c.post("/api/v1/runs", json={"device_id": dev["id"], "duration_s": 60}).json()
        spool2 = tmp / "spool2"
        rd = spool2 / f"run-{run2['id']}"
        size = _backlog(rd, a.backlog_mb, a.rate)
        files = len(list((rd / "data").glob("*.parquet")))
        (rd / "upload.json").write_text(json.dumps({"run_id": run2["id"], "device": "bench-imu", "confirmed": {},
                                                    "over": True, "state": "done"}))
        t0 = time.monotonic()
        agent = _agent(url, tok, spool2, link, a.protocol, tmp)

        def received():
            cnt2 = c.get(f"/api/v1/runs/{run2['id']}").json().get("counters") or {}
            return cnt2.get("segments_received", 0) >= files

        _wait(received, 600, "the backlog uploaded")
        dt = time.monotonic() - t0
        print(f"backlog: {files} data files, {size / 1e6:.0f} MB, uploaded in {dt:.1f} s from the agent's start: "
              f"{size / 1e6 / dt:.0f} MB/s on loopback (SHA-256 both sides, an fsync per file)")
    finally:
        for p in (agent, sim):
            if p is not None:
                _stop(p)
        _stop(srv)
        c.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
