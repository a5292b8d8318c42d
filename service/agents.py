"""Runs on remote acquisition agents' devices (issue #20): what the routes, the schedules and the
device status share. The protocol itself is in :mod:`imunoise.service.api.routes.agents`."""

from __future__ import annotations

import logging
import math
import threading
import time
import uuid

from sqlalchemy import func, select

from imunoise.service import db
from imunoise.service.config import settings
from imunoise.service.models import Device, Run, RunSegment, utcnow

#: an agent not heard from for this long is offline (it beats every 5 s at most)
ONLINE_S = 15.0
log = logging.getLogger("imunoise.agents")

# the live analyses of agents' runs in this process, by run id (made at their first data file,
# again after a restart of the service: they read the run directory from its start)
_live: dict = {}
_live_locks: dict[int, threading.Lock] = {}
_live_at: dict[int, float] = {}


def refresh_live(run_id: int) -> None:
    """Refresh the live analysis of an agent's run from the data files that have arrived, at most
    every IMUNOISE_LIVE_INTERVAL_S; once its stop rule is met the run is ``stopping``, which the
    agent's next heartbeat turns into a stop. Called in a thread of its own after a data file
    arrives; never raises (the live view must not take the upload down)."""
    from imunoise.service.live import LiveRun

    lock = _live_locks.setdefault(run_id, threading.Lock())
    if not lock.acquire(blocking=False):
        return  # a refresh of this run is under way: it reads this file too
    try:
        if time.monotonic() - _live_at.get(run_id, -math.inf) < settings.live_interval_s:
            return
        with db.session_scope() as s:
            run = s.get(Run, run_id)
            if run is None or run.state not in ("recording", "stopping"):
                return
            dev = s.get(Device, run.device_id) if run.device_id else None
            args = dict(rate_hz=None if dev is None else dev.rate_hz, duration_s=run.requested_duration_s,
                        stop_when=run.stop_when, started_at=run.started_at, options=run.analysis_options)
            path = run.path
        lr = _live.get(run_id)
        if lr is None:
            lr = _live[run_id] = LiveRun(run_id, settings.runs_dir / path, **args)
        st = lr.update()
        _live_at[run_id] = time.monotonic()
        if st and (st.get("stop_when") or {}).get("met"):
            with db.session_scope() as s:
                run = s.get(Run, run_id)
                if run is not None and run.state == "recording":
                    log.info("run %s: stop rule met (%s): the agent stops it", run_id, st["stop_when"].get("rel"))
                    run.state, run.stop_reason, run.stop_rel = "stopping", "target_reached", lr.met
    except Exception:  # noqa: BLE001
        log.exception("live analysis of agent run %s", run_id)
    finally:
        lock.release()


def close_live(run_id: int, final_state: str) -> None:
    """The run has ended: its live state keeps its final state, the phase files go."""
    lr = _live.pop(run_id, None)
    _live_at.pop(run_id, None)
    if lr is not None:
        lock = _live_locks.setdefault(run_id, threading.Lock())
        with lock:
            try:
                lr.update()  # the last files: the live state ends on the whole recording
                lr.close(final_state)
            except Exception:  # noqa: BLE001
                log.exception("closing the live analysis of agent run %s", run_id)
    _live_locks.pop(run_id, None)


def agent_online(dev: Device) -> bool:
    return dev.agent_seen_at is not None and (utcnow() - dev.agent_seen_at).total_seconds() <= ONLINE_S


def start_agent_run(session, dev: Device, duration_s, *, analyse: bool = False, options: dict | None = None,
                    stop_when: dict | None = None, schedule_run_id: int | None = None) -> Run:
    """A run on a remote agent's device: ``pending`` until the agent's next heartbeat takes it.
    Busy where the device records already. Its live analysis (and stop rule) runs here, on the data
    files as they arrive (:func:`refresh_live`)."""
    from imunoise.service.recording import Busy

    busy = session.scalar(select(Run.id).where(Run.device_id == dev.id,
                                               Run.state.in_(("pending", "recording", "stopping"))))
    if busy is not None:
        raise Busy(f"device {dev.id} is already recording (run {busy})")
    run = Run(device_id=dev.id, kind="recording", state="pending", path=uuid.uuid4().hex, filename=None,
              format="rundir", requested_duration_s=duration_s, analyse=analyse, analysis_options=options or None,
              schedule_run_id=schedule_run_id, stop_when=stop_when or None)
    session.add(run)
    session.flush()
    (settings.runs_dir / run.path).mkdir(parents=True, exist_ok=True)
    return run


def maybe_done(session, run: Run) -> None:
    """``done`` (or failed) once every data file the agent announced has arrived; then read back
    and analysed if asked."""
    from imunoise.service.recording import after_recording, read_back

    total = (run.counters or {}).get("segments_total")
    n = session.scalar(select(func.count()).select_from(RunSegment).where(RunSegment.run_id == run.id))
    run.counters = {**(run.counters or {}), "segments_received": int(n)}
    if total is not None:  # "uploading, with the count pending"
        run.counters = {**run.counters, "segments_pending": max(0, int(total) - int(n))}
    if run.state != "uploading" or total is None or n < total:
        session.commit()
        return
    keep = dict(run.counters)
    e = read_back(run, keep)
    run.counters = {**(run.counters or {}), **{k: keep[k] for k in ("segments_total", "segments_received",
                                                                     "segments_pending", "upload_retries",
                                                                     "agent_state") if k in keep}}
    agent_state = keep.get("agent_state", "done")
    if e is not None and n:
        run.state, run.error = "failed", f"the recording cannot be read: {' '.join(str(e).split())[:300]}"
    elif n == 0:
        run.state, run.error = "failed", run.error or "the agent recorded no data file"
    else:
        run.state = "interrupted" if agent_state == "interrupted" else ("failed" if agent_state == "failed" else "done")
    aid = after_recording(session, run, run.analysis_options or {}, run.state in ("done", "interrupted"), run.error)
    session.commit()
    threading.Thread(target=close_live, args=(run.id, run.state), name=f"live-close-{run.id}", daemon=True).start()
    if aid is not None:
        from imunoise.service.runtime import runtime

        if runtime is not None:
            runtime.queue.submit(aid)


__all__ = ["ONLINE_S", "agent_online", "start_agent_run", "maybe_done", "refresh_live", "close_live"]
