"""Remote acquisition agents (issue #20): registration, heartbeats and commands, and the data path.

An agent runs on the host an IMU is plugged into (``imunoise agent``), records there exactly as
``imunoise acquire --run-dir`` does, and talks to the service only over HTTP:

- ``PUT /agents/{name}`` registers its devices (idempotent by agent and device name);
- ``POST /agents/{name}/heartbeat`` (every 5 s at most) says what it holds and records, and
  answers the runs to start or stop on its devices (a run is started with the usual
  ``POST /runs {"device_id", ...}``: on an agent's device it waits, ``pending``, for the agent);
- ``PUT /runs/{id}/segments/{seq}`` uploads one closed data file of a run, with its SHA-256 in
  ``X-Content-SHA256`` and its name in ``X-Segment-Name``: the same content again is accepted
  without a second copy, other content under the same number is refused (409) and logged;
- ``POST /runs/{id}/complete`` says how many data files the run has: it is ``done`` once every one
  has arrived, ``uploading`` until then.

An agent's token (``imunoise token create --agent NAME``) reaches only these routes, and only for
its own devices and runs; a lab-wide write token reaches them all.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import uuid

from typing import Annotated

from fastapi import APIRouter, HTTPException, Path, Request
from sqlalchemy import func, select

from imunoise.service.api.deps import AUTH_RESPONSES, AgentToken, PathId, ReadAccess, SessionDep, own_agent
from imunoise.service.api.routes._util import get_or_404
from imunoise.service.config import settings
from imunoise.service.agents import maybe_done, refresh_live
from imunoise.service.models import Device, Run, RunSegment, utcnow
from imunoise.service.schemas import (AgentCommand, AgentCommands, AgentHeartbeat, AgentName, AgentOut, AgentRegister,
                                      DeviceOut, Error, RunComplete, RunOut, SegmentOut)
from imunoise.service.security import inside

log = logging.getLogger("imunoise.agents")
router = APIRouter(tags=["agents"], dependencies=[ReadAccess], responses=AUTH_RESPONSES)
E404 = {404: {"model": Error}}
#: the largest data file one request may carry (the recorder's files are minutes to an hour long)
SEGMENT_MAX_BYTES = 1 << 30
_SEGMENT_NAME = re.compile(r"^\d{10}-\d{10}\.parquet$")  # the recorder's FIRST-LAST.parquet
_HEX64 = re.compile(r"^[0-9a-f]{64}$")
#: a segment's number: its first chunk's (the recorder's chunk numbers)
SegmentSeq = Annotated[int, Path(ge=0, le=10_000_000_000 - 1)]


@router.put("/agents/{name}", response_model=AgentOut, responses={409: {"model": Error}, 422: {"model": Error}})
def register(name: AgentName, body: AgentRegister, session: SessionDep, tok: AgentToken):
    """Register (or re-register) an agent's devices: created where new, updated where known."""
    from imunoise.service.api.routes.devices import check_port, check_protocol, outs

    own_agent(tok, name, f"agent {name!r}")
    now = utcnow()
    out = []
    names = [d.name for d in body.devices]
    if len(set(names)) != len(names):
        raise HTTPException(422, "each of the agent's devices needs a name of its own")
    for d in body.devices:
        check_protocol(d.protocol)
        check_port(d.port)
        dev = session.scalar(select(Device).where(Device.name == d.name))
        if dev is not None and dev.agent != name:
            owner = "a port of the service's own" if dev.agent is None else f"agent {dev.agent!r}"
            raise HTTPException(409, f"device name {d.name!r} is taken by {owner} (device {dev.id}); give the "
                                     "agent's device another name")
        if dev is None:
            dev = Device(name=d.name, port=d.port, protocol=d.protocol, baud=d.baud, rate_hz=d.rate_hz, agent=name)
            session.add(dev)
        else:
            dev.port, dev.protocol, dev.baud, dev.rate_hz = d.port, d.protocol, d.baud, d.rate_hz
        dev.agent_seen_at = now
        dev.agent_status = {**(dev.agent_status or {}), "host": body.host}
        out.append(dev)
    session.commit()
    return {"agent": name, "devices": outs(session, out)}


@router.post("/agents/{name}/heartbeat", response_model=AgentCommands, responses={404: {"model": Error}})
def heartbeat(name: AgentName, body: AgentHeartbeat, session: SessionDep, tok: AgentToken):
    """The agent is alive: what it holds and records. Answers the runs to start and to stop."""
    own_agent(tok, name, f"agent {name!r}")
    devs = session.scalars(select(Device).where(Device.agent == name)).all()
    if not devs:
        raise HTTPException(404, f"agent {name!r} has no devices: register them first (PUT /api/v1/agents/{name})")
    now = utcnow()
    ids = {d.id: d for d in devs}
    recording = set(body.recording)
    for d in devs:
        d.agent_seen_at = now
        d.agent_status = {**(d.agent_status or {}), "spool_bytes": body.spool_bytes,
                          "segments_pending": body.segments_pending}
    commands = []
    runs = session.scalars(select(Run).where(Run.device_id.in_(list(ids)),
                                             Run.state.in_(("pending", "recording", "stopping")))).all()
    for r in runs:
        dev = ids[r.device_id]
        if r.state == "pending" and r.id in recording:  # the agent has started it
            r.state, r.started_at = "recording", r.started_at or now
        if r.state == "pending":
            commands.append(AgentCommand(action="start", run_id=r.id, device_id=dev.id, device=dev.name,
                                         duration_s=r.requested_duration_s))
        elif r.state == "stopping" and r.id in recording:
            commands.append(AgentCommand(action="stop", run_id=r.id, device_id=dev.id, device=dev.name))
    session.commit()
    return {"commands": commands}


def _agent_run(session, run_id: int, tok) -> tuple[Run, Device]:
    run = get_or_404(session, Run, run_id, "run")
    dev = session.get(Device, run.device_id) if run.device_id else None
    if dev is None or dev.agent is None:
        raise HTTPException(409, f"run {run_id} is not a run of a remote agent's device")
    own_agent(tok, dev.agent, f"run {run_id}")
    return run, dev


@router.put("/runs/{run_id}/segments/{seq}", response_model=SegmentOut, status_code=201,
            responses={200: {"model": SegmentOut, "description": "The same content had arrived before."},
                       **E404, 409: {"model": Error}, 413: {"model": Error}, 422: {"model": Error}},
            openapi_extra={"requestBody": {"required": True, "content": {"application/octet-stream": {
                "schema": {"type": "string", "format": "binary"}}}},
                "parameters": [
                    {"name": "X-Content-SHA256", "in": "header", "required": True,
                     "schema": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
                     "description": "SHA-256 of the body, lower-case hex."},
                    {"name": "X-Segment-Name", "in": "header", "required": True,
                     "schema": {"type": "string", "pattern": r"^\d{10}-\d{10}\.parquet$"},
                     "description": "The data file's name in the run directory (FIRST-LAST.parquet)."}]})
async def put_segment(run_id: PathId, seq: SegmentSeq, request: Request, session: SessionDep, tok: AgentToken):
    """One closed data file of an agent's run (idempotent: see the module docstring)."""
    digest = (request.headers.get("x-content-sha256") or "").strip().lower()
    name = (request.headers.get("x-segment-name") or "").strip()
    if not _HEX64.match(digest):
        raise HTTPException(422, "X-Content-SHA256 must be the body's SHA-256 in lower-case hex (64 digits)")
    if not _SEGMENT_NAME.match(name):
        raise HTTPException(422, "X-Segment-Name must be the data file's name, FIRST-LAST.parquet (ten digits each)")
    run, dev = _agent_run(session, run_id, tok)
    old = session.scalar(select(RunSegment).where(RunSegment.run_id == run_id, RunSegment.seq == seq))
    h = hashlib.sha256()
    run_dir = inside(settings.runs_dir, run.path)
    data_dir = run_dir / "data"
    data_dir.mkdir(parents=True, exist_ok=True)
    tmp = data_dir / f".upload-{uuid.uuid4().hex}"
    size = 0
    try:
        with open(tmp, "wb") as f:
            async for chunk in request.stream():
                size += len(chunk)
                if size > SEGMENT_MAX_BYTES:
                    raise HTTPException(413, f"a segment may hold at most {SEGMENT_MAX_BYTES} bytes")
                h.update(chunk)
                f.write(chunk)
            f.flush()
            os.fsync(f.fileno())
        got = h.hexdigest()
        if got != digest:
            raise HTTPException(422, f"the body's SHA-256 is {got}, not {digest} as X-Content-SHA256 says: "
                                     "damaged on the way; send it again")
        if old is not None:
            if old.sha256 == got and old.name == name:
                return _segment_out(session, old, duplicate=True, status=200)
            log.warning("run %s: segment %s uploaded again with other content (%s %s, had %s %s): refused",
                        run_id, seq, name, got, old.name, old.sha256)
            raise HTTPException(409, f"segment {seq} of run {run_id} arrived before with other content "
                                     f"({old.name}, SHA-256 {old.sha256[:12]}...): refused, nothing changed")
        if run.state not in ("pending", "recording", "stopping", "uploading"):
            raise HTTPException(409, f"run {run_id} is {run.state}: it takes no more data files")
        os.replace(tmp, data_dir / name)
        seg = RunSegment(run_id=run_id, seq=seq, name=name, sha256=got, size_bytes=size)
        session.add(seg)
        if run.state == "pending":
            run.state, run.started_at = "recording", run.started_at or utcnow()
        session.commit()
        out = _segment_out(session, seg, duplicate=False, status=201)
        maybe_done(session, run)
        if run.state in ("recording", "stopping"):  # its live analysis and stop rule, beside the upload
            import threading

            threading.Thread(target=refresh_live, args=(run_id,), name=f"live-{run_id}", daemon=True).start()
        return out
    finally:
        tmp.unlink(missing_ok=True)


def _segment_out(session, seg: RunSegment, *, duplicate: bool, status: int):
    from fastapi.responses import JSONResponse

    n = session.scalar(select(func.count()).select_from(RunSegment).where(RunSegment.run_id == seg.run_id))
    body = {"run_id": seg.run_id, "seq": seg.seq, "name": seg.name, "sha256": seg.sha256, "size_bytes": seg.size_bytes,
            "duplicate": duplicate, "segments_received": int(n)}
    return JSONResponse(body, status_code=status)


@router.post("/runs/{run_id}/complete", response_model=RunOut, responses={**E404, 409: {"model": Error}})
def complete(run_id: PathId, body: RunComplete, session: SessionDep, tok: AgentToken):
    """The agent has recorded the run: it has ``segments`` data files in all. The run is done
    once every one has arrived (``uploading`` until then), then analysed if it asked to be."""
    import json

    from imunoise.analysis._files import atomic_write

    run, dev = _agent_run(session, run_id, tok)
    if run.state in ("done", "failed", "interrupted") and (run.counters or {}).get("segments_total") is not None:
        return run
    counters = dict(body.counters)
    counters["segments_total"] = int(body.segments)
    run.counters = {**(run.counters or {}), **counters}
    run.stopped_at = run.stopped_at or utcnow()
    if body.manifest:
        atomic_write(inside(settings.runs_dir, run.path) / "manifest.json", json.dumps(body.manifest, indent=1))
    run.error = body.error
    run.stop_reason = run.stop_reason or ("failed" if body.state == "failed" else
                                          "stopped" if run.state == "stopping" else "duration")
    run.state = "uploading"
    run.counters = {**run.counters, "agent_state": body.state}
    session.commit()
    maybe_done(session, run)
    session.refresh(run)
    return run


__all__ = ["router"]
