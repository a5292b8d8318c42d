"""The remote acquisition agent (issue #20): record next to the IMU, deliver to the service.

``imunoise agent --server URL --token TOKEN --name NAME --spool DIR ...`` runs on the host an IMU
is plugged into. It records with :class:`imunoise.acquisition.recorder.Recorder`, exactly as
``imunoise acquire --run-dir`` does (crash-safe files, counters, reconnects), into a run directory
in its spool, and talks to the service only over HTTP (httpx; ``acquisition`` never imports
``service``):

- on start it registers its devices (``PUT /api/v1/agents/NAME``), then beats every
  ``heartbeat_s`` (<= 5 s) with what it holds and records; the answer holds the runs to start
  (made with the usual ``POST /api/v1/runs`` on one of its devices) and to stop;
- each *final* data file of a run (a merged part of ``PART_CHUNKS`` flushes, about 10 s, that the
  recorder will not merge again; at the run's end every file left) is uploaded with its sequence
  number (its first chunk's) and SHA-256, oldest first, while recording goes on. What the service
  confirmed is noted in ``RUN/upload.json`` (written atomically), so an agent restarted with the
  same spool resumes where it was; a run it was recording when it died is delivered as
  ``interrupted`` (the recorder lost at most its last second, its own bound);
- when the service is unreachable or a request fails, recording goes on into the spool and the
  uploads wait, retried with a growing back-off (0.5 s to 30 s); ``upload_retries`` counts them;
- the HTTP client is httpx, whose transport retries a failed connection once; the waits between
  attempts are the agent's own back-off (not a retrying library's), because a request must never
  hold up the loop that watches the recorders and the spool;
- ``spool_max``: when the spool holds more, the recordings are stopped (reason ``spool_full``, said
  on stderr and to the service); a file the service has not confirmed is never deleted. Confirmed
  files are deleted once the service says the run is done, unless ``keep``.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import re
import socket
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from imunoise.acquisition.config import DeviceConfig
from imunoise.acquisition.recorder import Recorder

#: recorder flushes per upload segment: about 10 s of data a file at the recorder's 0.3 s flushes
PART_CHUNKS = 34
#: the agent's recorder never merges its parts again: once written, a part is final
MERGE_NEVER = 10**9
UPLOAD_STATE = "upload.json"
_FILE = re.compile(r"^(\d{10})-(\d{10})\.parquet$")
API = "/api/v1"


def _log(msg: str) -> None:
    print(f"imunoise agent: {msg}", file=sys.stderr, flush=True)


class Backoff:
    """Waits that grow from ``first`` to ``cap`` s (doubling, with jitter) while requests fail."""

    def __init__(self, first: float = 0.5, cap: float = 30.0):
        self.first, self.cap = first, cap
        self.delay = 0.0
        self.until = 0.0

    def ready(self) -> bool:
        return time.monotonic() >= self.until

    def failed(self) -> None:
        self.delay = self.first if self.delay == 0 else min(self.cap, 2 * self.delay)
        self.until = time.monotonic() + self.delay * random.uniform(0.8, 1.2)

    def ok(self) -> None:
        self.delay, self.until = 0.0, 0.0


@dataclass
class SpoolRun:
    """One of the service's runs in the spool: its directory and what the service confirmed."""

    dir: Path
    run_id: int
    device: str
    confirmed: dict = field(default_factory=dict)  # file name -> sha256
    over: bool = False  # the recording has ended (or the agent died while it recorded)
    state: str = "done"  # how it ended: done | interrupted | failed
    error: str | None = None
    completed: bool = False  # the service has every file and says so
    upload_retries: int = 0
    conflicts: list = field(default_factory=list)

    def save(self) -> None:
        tmp = self.dir / f".{UPLOAD_STATE}.tmp"
        doc = {"run_id": self.run_id, "device": self.device, "confirmed": self.confirmed, "over": self.over,
               "state": self.state, "error": self.error, "completed": self.completed,
               "upload_retries": self.upload_retries, "conflicts": self.conflicts}
        with open(tmp, "w") as f:
            json.dump(doc, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.dir / UPLOAD_STATE)

    @classmethod
    def load(cls, d: Path) -> "SpoolRun | None":
        try:
            doc = json.loads((d / UPLOAD_STATE).read_text())
        except (OSError, ValueError):
            return None
        return cls(d, int(doc["run_id"]), str(doc.get("device", "")), dict(doc.get("confirmed", {})),
                   bool(doc.get("over")), str(doc.get("state", "done")), doc.get("error"), bool(doc.get("completed")),
                   int(doc.get("upload_retries", 0)), list(doc.get("conflicts", [])))

    def files(self) -> list[tuple[int, int, Path]]:
        """Data files in chunk order, without those inside another's range (a merge's inputs)."""
        d = self.dir / "data"
        items = []
        if d.is_dir():
            for p in d.iterdir():
                m = _FILE.match(p.name)
                if m and p.is_file():
                    items.append((int(m.group(1)), int(m.group(2)), p))
        items.sort(key=lambda x: (x[0], -x[1]))
        out, reach = [], -1
        for a, b, p in items:
            if b <= reach:
                continue
            out.append((a, b, p))
            reach = b
        return out

    def final_files(self) -> list[tuple[int, Path]]:
        """``(seq, path)`` of the files the recorder will not change any more: its merged parts
        while it records, every file once the recording is over."""
        return [(a, p) for a, b, p in self.files() if self.over or b > a]

    def pending(self) -> list[tuple[int, Path]]:
        return [(s, p) for s, p in self.final_files() if p.name not in self.confirmed and p.name not in self.conflicts]

    def held_files(self) -> int:
        """Data files the service has not confirmed (those still written to included)."""
        return sum(1 for _a, _b, p in self.files() if p.name not in self.confirmed)

    def held_bytes(self) -> int:
        """Bytes of data files the service has not confirmed."""
        total = 0
        for _a, _b, p in self.files():
            if p.name not in self.confirmed:
                try:
                    total += p.stat().st_size
                except OSError:
                    pass
        return total


def _sha256(path: Path) -> tuple[bytes, str]:
    data = path.read_bytes()
    return data, hashlib.sha256(data).hexdigest()


class Agent:
    """The agent's loop (module docstring). ``devices``: DeviceConfig with a unique ``name`` each."""

    def __init__(self, server: str, token: str, name: str, spool, devices: list[DeviceConfig], *,
                 ca: str | None = None, spool_max: int | None = None, keep: bool = False,
                 heartbeat_s: float = 2.0, timeout_s: float = 10.0) -> None:
        import httpx

        if not devices:
            raise ValueError("the agent needs at least one device")
        names = [d.name for d in devices]
        if any(not n for n in names) or len(set(names)) != len(names):
            raise ValueError("each of the agent's devices needs a name of its own (--device-name)")
        if not 0 < heartbeat_s <= 5:
            raise ValueError("the heartbeat comes every 5 s at most")
        self.name = name
        self.spool = Path(spool)
        self.spool.mkdir(parents=True, exist_ok=True)
        self.devices = {d.name: d for d in devices}
        self.spool_max = spool_max
        self.keep = keep
        self.heartbeat_s = float(heartbeat_s)
        import ssl

        verify = ssl.create_default_context(cafile=ca) if ca else True  # the system's store by default
        self.http = httpx.Client(base_url=server.rstrip("/"), headers={"Authorization": f"Bearer {token}"},
                                 timeout=timeout_s, verify=verify,
                                 transport=httpx.HTTPTransport(retries=1, verify=verify))
        self.device_ids: dict[str, int] = {}
        self.recorders: dict[int, Recorder] = {}  # run id -> recorder
        self.runs: dict[int, SpoolRun] = {}
        self.registered = False
        self.net = Backoff()
        self.stop_event = threading.Event()
        self.spool_full = False
        self._last_beat = 0.0
        self._resume()

    # -- the spool -----------------------------------------------------------------------------
    def _resume(self) -> None:
        """Runs left in the spool by an earlier agent: delivered; one it was recording, as interrupted."""
        for d in sorted(self.spool.iterdir()) if self.spool.is_dir() else []:
            if not d.is_dir():
                continue
            sr = SpoolRun.load(d)
            if sr is None or sr.completed:
                continue
            if not sr.over:
                sr.over, sr.state = True, "interrupted"
                sr.error = sr.error or "the agent stopped while recording (restarted with the same spool)"
                _log(f"run {sr.run_id}: interrupted by the agent's own end; delivering what it recorded")
                sr.save()
            self.runs[sr.run_id] = sr

    def spool_bytes(self) -> int:
        return sum(sr.held_bytes() for sr in self.runs.values())

    # -- HTTP ----------------------------------------------------------------------------------
    def _request(self, method: str, url: str, **kw):
        """A request; None where the service cannot be reached (the caller waits for the back-off)."""
        import httpx

        try:
            r = self.http.request(method, url, **kw)
        except httpx.HTTPError as e:
            self.net.failed()
            _log(f"service unreachable ({type(e).__name__}: {' '.join(str(e).split())[:120]}); recording goes on, "
                 f"retry in {self.net.delay:.1f} s")
            return None
        if r.status_code >= 500:
            self.net.failed()
            _log(f"{method} {url}: {r.status_code} from the service; retry in {self.net.delay:.1f} s")
            return None
        self.net.ok()
        return r

    def register(self) -> bool:
        body = {"host": socket.gethostname(), "devices": [
            {"name": d.name, "port": d.port, "protocol": d.protocol, "baud": d.baud, "rate_hz": d.rate_hz}
            for d in self.devices.values()]}
        r = self._request("PUT", f"{API}/agents/{self.name}", json=body)
        if r is None:
            return False
        if r.status_code != 200:
            from imunoise.analysis.errors import ImunoiseError

            raise ImunoiseError(f"the service refused the registration: {r.status_code} {_detail(r)}")
        self.device_ids = {d["name"]: d["id"] for d in r.json()["devices"]}
        self.registered = True
        _log(f"registered {len(self.device_ids)} device(s) with the service as agent {self.name!r}")
        return True

    def heartbeat(self) -> None:
        # everything the service does not have yet: the files still being written too
        pending = sum(sr.held_files() for sr in self.runs.values())
        body = {"spool_bytes": self.spool_bytes(), "segments_pending": pending,
                "recording": sorted(rid for rid, rec in self.recorders.items() if rec.running)}
        r = self._request("POST", f"{API}/agents/{self.name}/heartbeat", json=body)
        self._last_beat = time.monotonic()
        if r is None:
            return
        if r.status_code == 404:  # the service lost our devices (a new database): register again
            self.registered = False
            return
        if r.status_code != 200:
            _log(f"heartbeat refused: {r.status_code} {_detail(r)}")
            return
        for cmd in r.json().get("commands", []):
            if cmd["action"] == "start" and cmd["run_id"] not in self.recorders and cmd["run_id"] not in self.runs:
                self.start(cmd["run_id"], cmd["device"], cmd.get("duration_s"))
            elif cmd["action"] == "stop" and cmd["run_id"] in self.recorders:
                rec = self.recorders[cmd["run_id"]]
                threading.Thread(target=rec.stop, kwargs={"reason": "api", "timeout": None}, daemon=True).start()

    # -- recording -----------------------------------------------------------------------------
    def start(self, run_id: int, device: str, duration_s) -> None:
        if self.spool_full:
            _log(f"run {run_id}: not started: the spool is full")
            return
        cfg = self.devices.get(device)
        if cfg is None:
            _log(f"run {run_id}: no device {device!r} on this agent")
            return
        d = self.spool / f"run-{run_id}"
        d.mkdir(parents=True, exist_ok=True)
        sr = SpoolRun(d, run_id, device)
        sr.save()
        rec = Recorder(cfg, d, duration_s=duration_s, part_chunks=PART_CHUNKS, merge_parts=MERGE_NEVER)
        try:
            rec.start()
        except Exception as e:  # noqa: BLE001 - the spool cannot be written: the run fails, said to the service
            sr.over, sr.state, sr.error = True, "failed", f"cannot record: {' '.join(str(e).split())}"
            sr.save()
            self.runs[run_id] = sr
            _log(f"run {run_id}: {sr.error}")
            return
        self.recorders[run_id] = rec
        self.runs[run_id] = sr
        _log(f"run {run_id}: recording {device} ({cfg.port}) into {d}")

    def _reap(self) -> None:
        """Recorders that have ended: their runs are over (delivered as they ended)."""
        for rid, rec in list(self.recorders.items()):
            if rec.running:
                continue
            rec.wait(30)
            sr = self.runs[rid]
            sr.over = True
            if self.spool_full:
                sr.state, sr.error = "failed", sr.error or "spool_full: the agent's spool reached --spool-max"
            elif rec.error:
                sr.state, sr.error = "failed", rec.error
            sr.save()
            del self.recorders[rid]
            _log(f"run {rid}: recording ended ({sr.state}); {len(sr.pending())} file(s) to upload")

    def _check_spool(self) -> None:
        if self.spool_max is None or self.spool_full:
            return
        held = self.spool_bytes()
        if held >= self.spool_max:
            self.spool_full = True
            _log(f"spool_full: the spool holds {held} bytes the service has not confirmed (--spool-max "
                 f"{self.spool_max}): stopping the recordings; nothing unconfirmed is deleted")
            for rec in self.recorders.values():
                threading.Thread(target=rec.stop, kwargs={"reason": "spool_full", "timeout": None}, daemon=True).start()

    # -- delivery ------------------------------------------------------------------------------
    def _upload(self, sr: SpoolRun, seq: int, path: Path) -> bool:
        """One file; False where the service could not be reached (the back-off waits)."""
        data, digest = _sha256(path)
        r = self._request("PUT", f"{API}/runs/{sr.run_id}/segments/{seq}", content=data,
                          headers={"X-Content-SHA256": digest, "X-Segment-Name": path.name,
                                   "Content-Type": "application/octet-stream"})
        if r is None:
            sr.upload_retries += 1
            return False
        if r.status_code in (200, 201):
            sr.confirmed[path.name] = digest
        elif r.status_code == 409:
            _log(f"run {sr.run_id}: segment {seq} ({path.name}) refused by the service: {_detail(r)}")
            sr.conflicts.append(path.name)
        else:
            _log(f"run {sr.run_id}: segment {seq} ({path.name}): {r.status_code} {_detail(r)}")
            sr.upload_retries += 1
            self.net.failed()
            return False
        sr.save()
        return True

    def deliver(self) -> None:
        """Upload what is final, oldest run and file first; complete the runs whose files are all in."""
        for rid in sorted(self.runs):
            sr = self.runs[rid]
            if sr.completed:
                continue
            for seq, path in sr.pending():
                if self.stop_event.is_set() or not self.net.ready():
                    return
                if not self._upload(sr, seq, path):
                    return
            if sr.over and not sr.pending() and self.net.ready():
                self._complete(sr)

    def _complete(self, sr: SpoolRun) -> None:
        man = {}
        try:
            man = json.loads((sr.dir / "manifest.json").read_text())
        except (OSError, ValueError):
            pass
        counters = dict(man.get("counters") or {})
        counters["upload_retries"] = sr.upload_retries
        body = {"segments": len(sr.final_files()) - len(sr.conflicts), "counters": counters, "manifest": man,
                "state": sr.state, "error": sr.error}
        r = self._request("POST", f"{API}/runs/{sr.run_id}/complete", json=body)
        if r is None:
            return
        if r.status_code != 200:
            _log(f"run {sr.run_id}: completion refused: {r.status_code} {_detail(r)}")
            if r.status_code in (403, 404, 409):
                sr.completed = True  # the service will not take it: keep the files, stop asking
                sr.save()
            return
        st = r.json().get("state")
        if st in ("done", "failed", "interrupted"):
            sr.completed = True
            sr.save()
            _log(f"run {sr.run_id}: on the service ({st}), {len(sr.confirmed)} file(s)")
            if not self.keep and not sr.conflicts:
                for _a, _b, p in sr.files():
                    if p.name in sr.confirmed:
                        p.unlink(missing_ok=True)

    # -- the loop ------------------------------------------------------------------------------
    def step(self) -> None:
        if not self.registered:
            if self.net.ready():
                self.register()
        elif time.monotonic() - self._last_beat >= self.heartbeat_s and self.net.ready():
            self.heartbeat()
        self._reap()
        self._check_spool()
        if self.registered:
            self.deliver()

    def run(self, poll_s: float = 0.2) -> int:
        """Until :attr:`stop_event` is set (SIGINT/SIGTERM): then the recordings are stopped and
        closed, and what can be delivered in ``drain_s`` is."""
        try:
            while not self.stop_event.is_set():
                self.step()
                self.stop_event.wait(poll_s)
        finally:
            for rec in list(self.recorders.values()):
                rec.stop(reason="signal", timeout=30)
            self._reap()
            deadline = time.monotonic() + 5.0
            self.stop_event.clear()
            while time.monotonic() < deadline and any(not sr.completed for sr in self.runs.values()):
                if self.registered and self.net.ready():
                    self.deliver()
                time.sleep(0.2)
            self.http.close()
        return 0


def _detail(r) -> str:
    try:
        return str(r.json().get("detail"))[:300]
    except ValueError:
        return r.text[:300]


__all__ = ["Agent", "SpoolRun", "Backoff", "PART_CHUNKS"]
