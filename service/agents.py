"""Runs on remote acquisition agents' devices (issue #20): what the routes, the schedules and the
device status share. The protocol itself is in :mod:`imunoise.service.api.routes.agents`."""

from __future__ import annotations

import uuid

from sqlalchemy import func, select

from imunoise.service.config import settings
from imunoise.service.models import Analysis, Device, Run, RunSegment, ScheduleRun, utcnow

#: an agent not heard from for this long is offline (it beats every 5 s at most)
ONLINE_S = 15.0


def agent_online(dev: Device) -> bool:
    return dev.agent_seen_at is not None and (utcnow() - dev.agent_seen_at).total_seconds() <= ONLINE_S


def start_agent_run(session, dev: Device, duration_s, *, analyse: bool = False, options: dict | None = None,
                    stop_when: dict | None = None, schedule_run_id: int | None = None) -> Run:
    """A run on a remote agent's device: ``pending`` until the agent's next heartbeat takes it.
    Busy (the device records already) and ValueError (a stop rule: not on agents' devices yet)."""
    from imunoise.service.recording import Busy

    if stop_when:
        raise ValueError("stop rules on a remote agent's device are not supported yet (its live analysis would run "
                         "on the agent's data as it arrives); give duration_s")
    busy = session.scalar(select(Run.id).where(Run.device_id == dev.id,
                                               Run.state.in_(("pending", "recording", "stopping"))))
    if busy is not None:
        raise Busy(f"device {dev.id} is already recording (run {busy})")
    run = Run(device_id=dev.id, kind="recording", state="pending", path=uuid.uuid4().hex, filename=None,
              format="rundir", requested_duration_s=duration_s, analyse=analyse, analysis_options=options or None,
              schedule_run_id=schedule_run_id)
    session.add(run)
    session.flush()
    (settings.runs_dir / run.path).mkdir(parents=True, exist_ok=True)
    return run


def maybe_done(session, run: Run) -> None:
    """``done`` (or failed) once every data file the agent announced has arrived; then read back
    and analysed if asked."""
    from imunoise.service.recording import read_back

    total = (run.counters or {}).get("segments_total")
    n = session.scalar(select(func.count()).select_from(RunSegment).where(RunSegment.run_id == run.id))
    run.counters = {**(run.counters or {}), "segments_received": int(n)}
    if run.state != "uploading" or total is None or n < total:
        session.commit()
        return
    keep = dict(run.counters)
    e = read_back(run, keep)
    run.counters = {**(run.counters or {}), **{k: keep[k] for k in ("segments_total", "segments_received",
                                                                     "upload_retries", "agent_state") if k in keep}}
    agent_state = keep.get("agent_state", "done")
    if e is not None and n:
        run.state, run.error = "failed", f"the recording cannot be read: {' '.join(str(e).split())[:300]}"
    elif n == 0:
        run.state, run.error = "failed", run.error or "the agent recorded no data file"
    else:
        run.state = "interrupted" if agent_state == "interrupted" else ("failed" if agent_state == "failed" else "done")
    aid = None
    sr = session.get(ScheduleRun, run.schedule_run_id) if run.schedule_run_id else None
    if run.analyse and run.state in ("done", "interrupted"):
        a = Analysis(run_id=run.id, state="queued", progress=0.0, options=run.analysis_options or {}, message="queued",
                     schedule_run_id=run.schedule_run_id)
        session.add(a)
        session.flush()
        aid = a.id
        if sr is not None:
            sr.state, sr.analysis_id = "analysing", aid
    elif sr is not None:
        sr.state = "failed" if run.state == "failed" else "done"
        sr.error, sr.finished_at = run.error, utcnow()
    session.commit()
    if aid is not None:
        from imunoise.service.runtime import runtime

        if runtime is not None:
            runtime.queue.submit(aid)


__all__ = ["ONLINE_S", "agent_online", "start_agent_run", "maybe_done"]
