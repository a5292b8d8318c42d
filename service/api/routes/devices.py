from __future__ import annotations

import fnmatch
import json
import math
import os
import posixpath

from fastapi import APIRouter, HTTPException, Query, Response
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from imunoise.service.api.deps import AUTH_RESPONSES, PathId, Offset, ReadAccess, SessionDep, WriteAccess
from imunoise.service.api.routes._util import get_or_404
from imunoise.service.config import settings
from imunoise.service.models import Analysis, Baseline, Device, Run, Schedule
from imunoise.service.schemas import (BaselineOut, BaselineSet, DeviceCreate, DeviceLastRun, DeviceOut, DeviceStatus,
                                      DeviceUpdate, Error)
from imunoise.service.security import inside

router = APIRouter(prefix="/devices", tags=["devices"], dependencies=[ReadAccess], responses=AUTH_RESPONSES)
E404 = {404: {"model": Error}}


def agent_status_of(dev: Device) -> DeviceStatus:
    """A remote agent's device (issue #20): online, recording, what its agent still holds."""
    from imunoise.service.agents import agent_online
    from imunoise.service.db import session_scope

    online = agent_online(dev)
    st = dev.agent_status or {}
    with session_scope() as s:
        run = s.scalars(select(Run).where(Run.device_id == dev.id, Run.state.in_(("recording", "stopping")))
                        .order_by(Run.id.desc()).limit(1)).first()
        run_id = None if run is None else run.id
    msg = None if online else (f"agent {dev.agent!r} not heard from since {dev.agent_seen_at:%Y-%m-%d %H:%M:%S} UTC"
                               if dev.agent_seen_at else f"agent {dev.agent!r} has not registered yet")
    return DeviceStatus(connected=online, recording=run_id is not None, port_present=online, message=msg,
                        run_id=run_id, agent_online=online, spool_bytes=st.get("spool_bytes"),
                        segments_pending=st.get("segments_pending"))


def status_of(dev: Device) -> DeviceStatus:
    from imunoise.service.runtime import runtime

    if dev.agent is not None:
        return agent_status_of(dev)

    st = runtime.recordings.status(dev.id) if runtime is not None else None
    present = os.path.exists(dev.port)
    if st is None:
        return DeviceStatus(connected=present, recording=False, port_present=present,
                            message=None if present else f"port {dev.port} is absent")
    temp = st.get("temperature")
    return DeviceStatus(connected=bool(st.get("connected")), recording=True, port_present=present,
                        state=st.get("state"), message=port_message(dev.port, present, st), run_id=st.get("run_id"),
                        rate_hz=st.get("rate_hz"), counters=st.get("counters"),
                        temperature=temp if isinstance(temp, (int, float)) else None)


def port_message(port: str, present: bool, st: dict) -> str | None:
    """While recording: the port's trouble in one line (the recorder keeps trying to open it)."""
    if st.get("connected"):
        return None
    if not present:
        return f"port {port} is absent; recording starts when it appears"
    return f"port {port} is not open yet ({st.get('state') or 'connecting'})"


def check_protocol(protocol: str | None) -> None:
    """422 for a protocol the recorder does not speak (once acquisition is installed)."""
    if protocol is None:
        return
    try:
        from imunoise.acquisition.protocols import PROTOCOLS
    except ImportError:
        return
    if protocol not in PROTOCOLS:
        raise HTTPException(422, f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")


def check_port(port: str | None) -> None:
    """A port is a path the service will open: absolute, normalised, and matching one of
    IMUNOISE_SERIAL_PORTS (default /dev/*), so a request cannot point the recorder, or the
    status check, at an arbitrary file."""
    if port is None:
        return
    if not port.startswith("/") or posixpath.normpath(port) != port or "\x00" in port:
        raise HTTPException(422, f"port must be an absolute, normalised path such as /dev/ttyUSB0, not {port[:80]!r}")
    if not any(fnmatch.fnmatchcase(port, pat) for pat in settings.serial_ports):
        raise HTTPException(422, f"port {port[:80]!r} is not allowed: it must match IMUNOISE_SERIAL_PORTS "
                                 f"({', '.join(settings.serial_ports)})")


def check_config(dev: Device) -> None:
    """422 for settings the recorder refuses (axes, units, parser options), when they are given
    rather than at the device's first recording (a schedule's, in the night)."""
    from imunoise.service.engine import NotAvailable, load
    from imunoise.service.recording import device_config

    try:
        acq = load("acquisition")
    except NotAvailable:
        return
    try:
        device_config(acq, dev)
    except (ValueError, TypeError) as e:
        raise HTTPException(422, f"the recorder refuses these settings: {' '.join(str(e).split())}") from None


#: manifest path -> ((mtime_ns, size, inode), temperature): an ended run's manifest is read once,
#: not on every poll of the device list (it holds up to 1000 gaps); a changed file is read again
_TEMPERATURES: dict[str, tuple[tuple, float | None]] = {}
_TEMPERATURES_MAX = 4096


def last_temperature(run: Run) -> float | None:
    """The last temperature the device reported in ``run`` (its manifest keeps it; the run's row
    does not), or None: no manifest, none reported, unreadable."""
    try:
        path = inside(settings.runs_dir, run.path, "manifest.json")
        st = os.stat(path)
    except (OSError, ValueError, TypeError):
        return None
    key = (st.st_mtime_ns, st.st_size, st.st_ino)
    hit = _TEMPERATURES.get(str(path))
    if hit is not None and hit[0] == key:
        return hit[1]
    try:
        with open(path, encoding="utf-8") as f:
            t = json.load(f).get("temperature")
    except (OSError, ValueError, AttributeError):
        return None
    t = float(t) if isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t) else None
    if len(_TEMPERATURES) >= _TEMPERATURES_MAX:
        _TEMPERATURES.clear()
    _TEMPERATURES[str(path)] = (key, t)
    return t


#: run states of a recording that has not ended
_NOT_ENDED = ("recording", "pending", "stopping", "uploading")


def _last_runs(session, ids: list[int]) -> dict[int, Run]:
    """device id -> its newest recording that has ended, for all of ``ids`` in one query: its
    figures stand in for the live ones on an idle device's card (an upload has no counters, rate
    or temperature of the device's own)."""
    if not ids:
        return {}
    newest = (select(func.max(Run.id)).where(Run.device_id.in_(ids), Run.kind == "recording",
                                             Run.state.notin_(_NOT_ENDED))
              .group_by(Run.device_id))
    return {r.device_id: r for r in session.scalars(select(Run).where(Run.id.in_(newest)))}


def _last_run_out(run: Run | None) -> DeviceLastRun | None:
    if run is None:
        return None
    return DeviceLastRun(id=run.id, state=run.state, started_at=run.started_at, stopped_at=run.stopped_at,
                         samples=run.samples, rate_hz=run.rate_hz, duration_s=run.duration_s, counters=run.counters,
                         temperature=last_temperature(run))


def outs(session, devs) -> list[DeviceOut]:
    """``DeviceOut`` of each device; their baselines and last runs in one query each, whatever
    the number of devices (the dashboard polls the list)."""
    ids = [d.id for d in devs]
    base = dict(session.execute(select(Baseline.device_id, Baseline.analysis_id)
                                .where(Baseline.device_id.in_(ids))).all()) if ids else {}
    runs = _last_runs(session, ids)
    result = []
    for dev in devs:
        o = DeviceOut.model_validate(dev)
        o.status = status_of(dev)
        o.baseline_analysis_id = base.get(dev.id)
        o.last_run = _last_run_out(runs.get(dev.id))
        o.host = (dev.agent_status or {}).get("host") if dev.agent else None
        result.append(o)
    return result


def out(session, dev: Device) -> DeviceOut:
    return outs(session, [dev])[0]


@router.get("", response_model=list[DeviceOut])
def list_devices(session: SessionDep, limit: int = Query(100, ge=1, le=1000), offset: Offset = 0):
    """Devices with their live status (connected, rate, counters, temperature while recording)."""
    rows = session.scalars(select(Device).order_by(Device.id).limit(limit).offset(offset)).all()
    return outs(session, rows)


@router.post("", response_model=DeviceOut, status_code=201, dependencies=[WriteAccess],
             responses={409: {"model": Error}, 422: {"model": Error}})
def create_device(body: DeviceCreate, session: SessionDep):
    check_protocol(body.protocol)
    check_port(body.port)
    dev = Device(**body.model_dump())
    check_config(dev)
    session.add(dev)
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        raise HTTPException(409, f"a device named {body.name!r} exists already") from None
    return out(session, dev)


@router.get("/{device_id}", response_model=DeviceOut, responses=E404)
def get_device(device_id: PathId, session: SessionDep):
    return out(session, get_or_404(session, Device, device_id, "device"))


@router.patch("/{device_id}", response_model=DeviceOut, dependencies=[WriteAccess], responses={**E404, 409: {"model": Error}})
def update_device(device_id: PathId, body: DeviceUpdate, session: SessionDep):
    from imunoise.service.runtime import runtime

    dev = get_or_404(session, Device, device_id, "device")
    if runtime is not None and runtime.recordings.status(dev.id) is not None:
        # the recorder has the old settings: the run and the device would disagree
        raise HTTPException(409, f"device {device_id} is recording; stop the run first, then change it")
    check_protocol(body.protocol)
    check_port(body.port)
    for k, v in body.model_dump(exclude_unset=True).items():
        if v is None and k in ("name", "port", "protocol", "baud"):
            raise HTTPException(422, f"{k} cannot be null")
        setattr(dev, k, v)
    check_config(dev)
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        raise HTTPException(409, f"a device named {body.name!r} exists already") from None
    return out(session, dev)


@router.delete("/{device_id}", status_code=204, dependencies=[WriteAccess], responses={**E404, 409: {"model": Error}})
def delete_device(device_id: PathId, session: SessionDep,
                  force: bool = Query(False, description="Delete its schedules (with their history) and its "
                                                         "baseline with it.")):
    """Forget a device (its runs stay, without the device). A device with schedules or a baseline
    is kept (409 naming them) unless ``force``: those go with it."""
    from imunoise.service.runtime import runtime

    dev = get_or_404(session, Device, device_id, "device")
    if runtime is not None and runtime.recordings.status(dev.id) is not None:
        raise HTTPException(409, f"device {device_id} is recording; stop the run first")
    if not force:
        held = [f"schedule {x.id} ({x.name})" for x in
                session.scalars(select(Schedule).where(Schedule.device_id == dev.id).order_by(Schedule.id))]
        base = session.scalars(select(Baseline).where(Baseline.device_id == dev.id)).first()
        if base is not None:
            held.append(f"its baseline (analysis {base.analysis_id})")
        if held:
            raise HTTPException(409, f"device {device_id} has {', '.join(held)}: deleting it would delete them too; "
                                     f"delete them first, or DELETE /api/v1/devices/{device_id}?force=true")
    session.delete(dev)
    session.commit()
    if runtime is not None and runtime.scheduler is not None:
        runtime.scheduler.sync()
    return Response(status_code=204)


# -- baseline ----------------------------------------------------------------------------------
@router.get("/{device_id}/baseline", response_model=BaselineOut, responses=E404)
def get_baseline(device_id: PathId, session: SessionDep):
    get_or_404(session, Device, device_id, "device")
    b = session.scalar(select(Baseline).where(Baseline.device_id == device_id))
    if b is None:
        raise HTTPException(404, f"device {device_id} has no baseline; PUT one with an analysis_id")
    return b


@router.put("/{device_id}/baseline", response_model=BaselineOut, dependencies=[WriteAccess],
            responses={**E404, 409: {"model": Error}, 422: {"model": Error}})
def set_baseline(device_id: PathId, body: BaselineSet, session: SessionDep):
    """Mark a finished analysis as the device's reference (replacing any earlier one)."""
    get_or_404(session, Device, device_id, "device")
    a = session.get(Analysis, body.analysis_id)
    if a is None:
        raise HTTPException(422, f"analysis {body.analysis_id} does not exist")
    if a.state != "done":
        raise HTTPException(409, f"analysis {a.id} is {a.state}; only a finished analysis can be a baseline")
    if (a.options or {}).get("by_temperature"):
        raise HTTPException(422, f"analysis {a.id} is an analysis by temperature (imunoise.thermal/1); a baseline is "
                                 "a whole-run analysis, which later analyses are compared with term by term")
    run = session.get(Run, a.run_id)
    if run is not None and run.device_id not in (None, device_id):
        raise HTTPException(422, f"analysis {a.id} is of a run of device {run.device_id}, not device {device_id}")
    analysis_id = a.id
    for attempt in range(2):
        b = session.scalar(select(Baseline).where(Baseline.device_id == device_id))
        if b is None:
            b = Baseline(device_id=device_id, analysis_id=analysis_id, thresholds=body.thresholds)
            session.add(b)
        else:
            b.analysis_id, b.thresholds = analysis_id, body.thresholds
        try:
            session.commit()
            return b
        except IntegrityError:
            # another request inserted this device's first baseline between our look and our insert
            # (device_id is unique): it is there now, so the second pass replaces it, as a PUT does
            session.rollback()
    raise HTTPException(409, f"the baseline of device {device_id} or analysis {analysis_id} changed during this "
                             "request (deleted?); try again")


@router.delete("/{device_id}/baseline", status_code=204, dependencies=[WriteAccess], responses=E404)
def delete_baseline(device_id: PathId, session: SessionDep):
    b = session.scalar(select(Baseline).where(Baseline.device_id == device_id))
    if b is None:
        raise HTTPException(404, f"device {device_id} has no baseline")
    session.delete(b)
    session.commit()
    return Response(status_code=204)


baselines_router = APIRouter(prefix="/baselines", tags=["baselines"], dependencies=[ReadAccess], responses=AUTH_RESPONSES)


@baselines_router.get("", response_model=list[BaselineOut])
def list_baselines(session: SessionDep):
    return session.scalars(select(Baseline).order_by(Baseline.device_id)).all()
