"""Recordings the service drives on its serial devices (through ``imunoise.acquisition.Recorder``).

Each recording runs in the service process (the devices are plugged into this machine), writes
its run directory under ``DATA_DIR/runs`` and, when it ends (duration, stop, or the service
shutting down), has its metadata stored and, if asked, an analysis queued. A run left in
``recording`` by a service that died is marked ``interrupted`` at the next start: its files stay
readable (the recorder's guarantee) and it can be analysed like any other run.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import threading
import time
import uuid
from typing import Any

from sqlalchemy import select

from imunoise.service import db
from imunoise.service.config import settings
from imunoise.service.engine import load
from imunoise.service.jobs import scrub
from imunoise.service.live import LiveRun
from imunoise.service.models import Analysis, Device, Run, ScheduleRun, utcnow

log = logging.getLogger("imunoise.recording")


class Busy(ValueError):
    """The device is already recording (HTTP 409)."""


def _events(run_dir) -> list[dict]:
    """The run's events.jsonl (connected, port_unavailable, disconnected, ...), best effort."""
    from imunoise.analysis.io.rundir import EVENTS  # the run directory's layout, which the recorder writes

    out = []
    try:
        with open(run_dir / EVENTS, encoding="utf-8") as f:
            for line in f:
                try:
                    out.append(json.loads(line))
                except ValueError:
                    pass
    except OSError:
        pass
    return out


def no_samples(dev: Device | None, counters: dict | None, st: dict, run_dir) -> str:
    """Why a recording ended without a sample, from what the recorder saw of the device: the port
    absent the whole run, present but never opened, open but silent, or bytes but no valid frame."""

    c = counters or st.get("counters") or {}
    port = dev.port if dev is not None else st.get("port") or "?"
    who = f"device {dev.id} ({dev.name})" if dev is not None else "the device"
    events = _events(run_dir)
    connected = bool(st.get("ever_connected")) or any(e.get("event") == "connected" for e in events)
    if not connected:
        why = next((" ".join(str(e.get("error") or "").split()) for e in reversed(events)
                    if e.get("event") == "port_unavailable" and e.get("error")), "")
        if not os.path.exists(port) and (not why or "No such file" in why or "could not open port" in why):
            return (f"no samples: port {port} of {who} was absent the whole run; the recorder kept trying to open "
                    f"it (connect the device, or correct the device's port)")
        return f"no samples: port {port} of {who} could not be opened during the run" + (f": {why[:200]}" if why else "")
    proto = (dev.protocol if dev is not None else st.get("protocol")) or "the protocol's"
    from imunoise.acquisition.recorder import silent_reason  # the service depends on acquisition (its recorder)

    # (the run has no sample: the counters say nothing was written, whatever they hold)
    return silent_reason(who, port, proto, {**c, "samples_written": 0}, baud=dev.baud if dev is not None else None)


def device_config(acq, dev: Device):
    """``imunoise.acquisition.DeviceConfig`` of a device row (fields the config does not have are left out)."""
    fields = getattr(acq.DeviceConfig, "__dataclass_fields__", None)
    cand: dict[str, Any] = dict(port=dev.port, protocol=dev.protocol, baud=dev.baud, rate_hz=dev.rate_hz, name=dev.name,
                                model=dev.model, serial=dev.serial_number, axes=dev.axes, units=dev.units,
                                options=dev.options)
    kw = {k: v for k, v in cand.items() if v is not None and (fields is None or k in fields)}
    return acq.DeviceConfig(**kw)


INTERRUPTED = "the service stopped during this recording; the data up to then is kept"


def read_back(run: Run, counters: dict | None) -> Exception | None:
    """Fill ``run``'s counters (the manifest's, else ``counters``), size, samples, rate, duration and
    channels from its run directory; returns why the directory cannot be read, or None."""
    from imunoise.service.engine import describe

    run_dir = settings.runs_dir / run.path
    manifest = run_dir / "manifest.json"
    if manifest.exists():
        try:
            counters = json.loads(manifest.read_text()).get("counters", counters)
        except (OSError, ValueError):
            pass
    run.counters = counters
    try:
        run.size_bytes = sum(p.stat().st_size for p in run_dir.rglob("*") if p.is_file()) if run_dir.exists() else 0
        meta = describe(run_dir, "rundir")
    except Exception as e:
        return e
    run.samples, run.rate_hz, run.duration_s, run.channels = (
        meta["samples"], meta["rate_hz"], meta["duration_s"], meta["channels"])
    return None


def after_recording(s, run: Run, options: dict | None, ok: bool, error: str | None) -> int | None:
    """A recording has ended (here or on an agent): its analysis queued where it asked for one and
    ``ok``, its schedule's history moved on (analysing, or done / failed with ``error``). Returns
    the analysis's id, for the caller to submit once the session is committed."""
    sr = s.get(ScheduleRun, run.schedule_run_id) if run.schedule_run_id else None
    if run.analyse and ok:
        a = Analysis(run_id=run.id, state="queued", progress=0.0, options=options, message="queued",
                     schedule_run_id=run.schedule_run_id)
        s.add(a)
        s.flush()
        if sr is not None:
            sr.state, sr.analysis_id = "analysing", a.id
        return a.id
    if sr is not None:
        sr.state = "done" if ok else "failed"
        sr.error, sr.finished_at = error, utcnow()
    return None


class Recordings:
    """The recorders running in this process, by run id."""

    def __init__(self, submit):
        self.submit = submit  # queue.submit(analysis_id)
        self.active: dict[int, tuple[Any, int]] = {}  # run id -> (Recorder, device id)
        self.live: dict[int, Any] = {}  # run id -> service.live.LiveRun, while recording
        self.stopped: set[int] = set()  # runs a stop request ended
        self.lock = threading.Lock()
        self.stopping = False

    # -- state at start ------------------------------------------------------------------------
    @staticmethod
    def mark_interrupted() -> list[int]:
        """Runs a dead service left 'recording' become 'interrupted'; returns their ids (their
        metadata is read back from their run directories by :meth:`read_back_interrupted`)."""
        ids = []
        with db.session_scope() as s:
            # not a remote agent's: it records on, whatever becomes of this process (issue #20)
            agents = select(Device.id).where(Device.agent.is_not(None))
            for r in s.scalars(select(Run).where(Run.state == "recording", Run.device_id.is_(None) |
                                                 Run.device_id.not_in(agents))):
                r.state, r.stopped_at = "interrupted", r.stopped_at or utcnow()
                r.error = INTERRUPTED
                ids.append(r.id)
                if r.schedule_run_id and (sr := s.get(ScheduleRun, r.schedule_run_id)) and sr.state == "recording":
                    sr.state, sr.error, sr.finished_at = "failed", r.error, utcnow()
        return ids

    @staticmethod
    def read_back_interrupted(ids: list[int]) -> None:
        """What the run directories of interrupted runs hold (samples, rate, duration, channels,
        counters, size), as a run that ended normally has it; a service killed mid-run left them
        empty. Run in a thread at start: reading a long run takes a moment."""
        for run_id in ids:
            try:
                with db.session_scope() as s:
                    run = s.get(Run, run_id)
                    if run is None or run.state != "interrupted":
                        continue
                    err = read_back(run, run.counters)
                    if err is not None:
                        run.error = f"{INTERRUPTED}; the recording cannot be read: {scrub(' '.join(str(err).split()))}"
                    elif not run.samples:
                        run.error = "the service stopped during this recording, before any sample was recorded"
            except Exception:
                log.exception("reading back interrupted run %s", run_id)

    # -- start / stop --------------------------------------------------------------------------
    def start(self, device_id: int, duration_s: float | None, *, analyse: bool = False,
              options: dict | None = None, schedule_run_id: int | None = None, stop_when: dict | None = None) -> int:
        """Start recording on a device; returns the new run's id.
        Raises LookupError (no such device), NotAvailable, Busy, ValueError (a device setting the
        recorder refuses), ImunoiseError / OSError (the run directory cannot be written)."""
        with db.session_scope() as s:
            if s.get(Device, device_id) is None:
                raise LookupError(f"device {device_id} does not exist")
        acq = load("acquisition")
        with self.lock:
            if self.stopping:
                raise Busy("the service is shutting down")
            if any(dev == device_id for _, dev in self.active.values()):
                raise Busy(f"device {device_id} is already recording")
            rel = uuid.uuid4().hex
            run_dir = settings.runs_dir / rel
            run_dir.parent.mkdir(parents=True, exist_ok=True)
            try:
                with db.session_scope() as s:
                    dev = s.get(Device, device_id)
                    if dev is None:
                        raise LookupError(f"device {device_id} does not exist")
                    # two readers on one port split its bytes between them: both runs are corrupt
                    here = os.path.realpath(dev.port)
                    for other_rec, other in self.active.values():
                        if os.path.realpath(other_rec.device.port) == here:
                            raise Busy(f"port {dev.port} is being recorded by device {other}; stop that run "
                                       "first (two readers on one port would each get part of its data)")
                    run = Run(device_id=dev.id, kind="recording", state="recording", path=rel, filename=None,
                              format="rundir", requested_duration_s=duration_s, analyse=analyse,
                              schedule_run_id=schedule_run_id, started_at=utcnow(), stop_when=stop_when or None)
                    s.add(run)
                    s.flush()
                    cfg = device_config(acq, dev)  # ValueError: a device setting the recorder refuses
                    rec = acq.Recorder(cfg, str(run_dir), duration_s=duration_s)
                    rec.start()  # StoreError (an ImunoiseError): the data directory cannot be written
                    run_id = run.id
                    if schedule_run_id and (sr := s.get(ScheduleRun, schedule_run_id)):
                        sr.run_id = run_id
                    live = LiveRun(run_id, run_dir, rate_hz=dev.rate_hz, duration_s=duration_s, stop_when=stop_when,
                                   started_at=run.started_at, options=options)
            except BaseException:
                shutil.rmtree(run_dir, ignore_errors=True)
                raise
            self.active[run_id] = (rec, device_id)
            self.live[run_id] = live
        t = threading.Thread(target=self._watch, args=(run_id, rec, options or {}), name=f"recording-{run_id}", daemon=True)
        t.start()
        return run_id

    def stop(self, run_id: int) -> bool:
        with self.lock:
            item = self.active.get(run_id)
        if item is None:
            return False
        with self.lock:
            self.stopped.add(run_id)
        item[0].stop()
        return True

    def live_state(self, run_id: int) -> dict | None:
        """The live state of a run recording in this process (None before its first refresh, or
        if it is not recording here)."""
        with self.lock:
            lr = self.live.get(run_id)
        return None if lr is None else lr.state

    def status(self, device_id: int) -> dict | None:
        with self.lock:
            items = [(rid, rec) for rid, (rec, dev) in self.active.items() if dev == device_id]
        if not items:
            return None
        rid, rec = items[0]
        try:
            st = dict(rec.status())
        except Exception as e:  # status of a recorder in trouble: say so, do not fail the listing
            st = {"connected": False, "error": str(e)}
        st["run_id"] = rid
        return st

    def shutdown(self) -> None:
        with self.lock:
            self.stopping = True
            items = list(self.active.values())
        for rec, _ in items:
            try:
                rec.stop()
            except Exception:
                log.exception("stopping a recorder")
        for rec, _ in items:
            try:
                rec.wait()
            except Exception:
                pass

    # -- end of a recording --------------------------------------------------------------------
    def _watch(self, run_id: int, rec, options: dict) -> None:
        error = None
        ever_connected = False  # the recorder reconnects by itself: did it get the port at all?
        with self.lock:
            live = self.live.get(run_id)
        next_live = time.monotonic() + settings.live_interval_s
        try:
            while True:
                ended = rec.wait(0.5)
                try:
                    ever_connected = ever_connected or bool(rec.status().get("connected"))
                except Exception:
                    pass
                if ended:
                    break
                if live is not None and time.monotonic() >= next_live:
                    next_live = time.monotonic() + settings.live_interval_s
                    self._live_update(run_id, rec, live)
            error = getattr(rec, "error", None)
        except Exception as e:
            error = " ".join(str(e).split()) or type(e).__name__
        if error:  # the recorder names its run directory by its path on the server
            error = scrub(" ".join(str(error).split()))
        try:
            st = dict(rec.status())
        except Exception:
            st = {}
        st["ever_connected"] = ever_connected or bool(st.get("connected"))
        with self.lock:
            self.active.pop(run_id, None)
            stopping = self.stopping
            stopped = run_id in self.stopped
            self.stopped.discard(run_id)
        if live is not None and not stopping:
            # the samples of the last interval: the live state ends on the whole recording
            try:
                live.update()
            except Exception:
                log.exception("last live analysis of run %s", run_id)
        self._finish(run_id, st, error, options, stopping, stopped, live)

    def _live_update(self, run_id: int, rec, live) -> None:
        """One refresh of the run's live analysis; stops the recorder once its stop rule is met."""
        try:
            state = live.update()
        except Exception:  # the live view must never take the recording down
            log.exception("live analysis of run %s", run_id)
            return
        if state and (state.get("stop_when") or {}).get("met"):
            log.info("run %s: stop rule met (%s), stopping", run_id, state["stop_when"].get("rel"))
            rec.stop()

    def _finish(self, run_id: int, st: dict, error: str | None, options: dict, stopping: bool,
                stopped: bool = False, live=None) -> None:
        with db.session_scope() as s:
            run = s.get(Run, run_id)
            if run is None:
                return
            run.stopped_at = utcnow()
            run_dir = settings.runs_dir / run.path
            e = read_back(run, st.get("counters"))
            counters = run.counters
            written = (counters or {}).get("samples_written")
            if e is None:
                if not run.samples:
                    error = error or no_samples(run.device, counters, st, run_dir)
            elif not written:  # nothing reached the disk: say why, from the device's side
                error = error or no_samples(run.device, counters, st, run_dir)
            else:
                error = error or f"the recording cannot be read: {scrub(' '.join(str(e).split()))}"
            run.state = "failed" if error else "done"
            run.error = error
            if stopping and not error:
                run.error = "stopped when the service shut down"
            met = None if live is None else live.met
            if error:
                run.stop_reason = "failed"
            elif met is not None and not stopped and not stopping:
                run.stop_reason, run.stop_rel = "target_reached", met
            elif stopped or stopping:
                run.stop_reason = "stopped"
            else:
                run.stop_reason = "duration"
            final_state = run.state
            aid = after_recording(s, run, options, not error, error)
        if live is not None:
            with self.lock:
                self.live.pop(run_id, None)
            try:
                live.close(final_state)
            except Exception:
                log.exception("closing the live analysis of run %s", run_id)
        if aid is not None:
            self.submit(aid)
