from __future__ import annotations

import json
import logging
import os
import shutil
import uuid
from typing import Any

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse
from sqlalchemy import select

from imunoise.service import uploads
from imunoise.service.api.deps import AUTH_RESPONSES, PathId, QueryId, Offset, ReadAccess, SessionDep, WriteAccess
from imunoise.service.api.routes._util import check_read_options, check_stop_channels, get_or_404, runtime_or_503
from imunoise.service.config import settings
from imunoise.analysis.errors import ImunoiseError
from imunoise.service.engine import NotAvailable, describe, detect, io_formats
from imunoise.service.jobs import scrub
from imunoise.service.models import Device, Run, utcnow
from imunoise.service.recording import Busy
from imunoise.service.schemas import ID_MAX, Error, LiveState, RunOut, RunStart
from imunoise.service.security import inside, safe_filename

log = logging.getLogger("imunoise.api")
router = APIRouter(prefix="/runs", tags=["runs"], dependencies=[ReadAccess], responses=AUTH_RESPONSES)
E404 = {404: {"model": Error}}

UPLOAD_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {"type": "string", "format": "binary", "description": "The recording."},
                        "format": {"type": "string", "description": "Reader name (default: detected)."},
                        "device_id": {"type": "integer", "minimum": 1, "maximum": ID_MAX,
                                      "description": "Device the recording comes from (one that exists: else 422)."},
                        "read_options": {"type": "string", "description":
                                         "A JSON object of the reader's options, for a file without units or "
                                         "columns of its own, e.g. {\"gyro_unit\": \"deg/s\", \"accel_unit\": "
                                         "\"g\"} (docs/readers.md lists each format's). Checked against the "
                                         "reader, used to read the file here, stored with the run and used by "
                                         "every analysis of it."},
                    },
                }
            }
        },
    }
}


@router.get("", response_model=list[RunOut])
def list_runs(session: SessionDep, device_id: QueryId = None, limit: int = Query(100, ge=1, le=1000),
              offset: Offset = 0):
    q = select(Run).order_by(Run.id.desc())
    if device_id is not None:
        q = q.where(Run.device_id == device_id)
    return session.scalars(q.limit(limit).offset(offset)).all()


@router.get("/{run_id}", response_model=RunOut, responses=E404)
def get_run(run_id: PathId, session: SessionDep):
    return get_or_404(session, Run, run_id, "run")


def _basic_check(path, name: str) -> dict:
    """Until the readers (analysis.io) are installed: refuse what is plainly no recording."""
    with open(path, "rb") as f:
        head = f.read(65536)
    if not head:
        raise ValueError(f"{name}: the file is empty")
    if b"\x00" in head:
        raise ValueError(f"{name}: binary data, and the readers for binary formats are not installed yet")
    return {"samples": None, "rate_hz": None, "duration_s": None, "channels": None, "format": None}


#: reader option values an upload may give: what ``-O KEY=VALUE`` gives on the command line
#: (strings and numbers), and lists of them (e.g. columns)
_SCALAR = (str, int, float, bool)


def parse_read_options(raw: str | None) -> dict[str, Any]:
    """The multipart field ``read_options``: a JSON object of the reader's options (names and
    simple values; the reader checks the values), or 422 in one line."""
    if raw is None or not raw.strip():
        return {}
    try:
        opts = json.loads(raw)
    except ValueError as e:
        raise HTTPException(422, f"read_options is not JSON: {e}") from None
    if not isinstance(opts, dict):
        raise HTTPException(422, "read_options must be a JSON object of the reader's options, "
                                 "e.g. {\"gyro_unit\": \"deg/s\"}")
    for k, v in opts.items():
        if not k.isidentifier():
            raise HTTPException(422, f"read_options: not an option name: {k[:64]!r}")
        if not (isinstance(v, _SCALAR) or (isinstance(v, list) and all(isinstance(x, _SCALAR) for x in v))):
            raise HTTPException(422, f"read_options: {k} takes a string, a number or a list of them")
    return opts


@router.post("/upload", response_model=RunOut, status_code=201, dependencies=[WriteAccess], openapi_extra=UPLOAD_BODY,
             responses={400: {"model": Error}, 413: {"model": Error}, 415: {"model": Error}, 422: {"model": Error},
                        507: {"model": Error}})
async def upload_run(request: Request, session: SessionDep):
    """Upload a recorded file (streamed to disk; any format the readers know), validated by reading it
    (a file over 256 MiB from its parts, without holding its samples: analysis.io.describe)."""
    up = await uploads.receive(request, settings.tmp_dir, settings.max_upload_bytes)
    try:
        if up.path is None:
            raise HTTPException(422, "no file: send the recording in the multipart field 'file'")
        fmt = (up.fields.get("format") or "").strip() or None
        formats = io_formats()
        if fmt is not None and formats is not None and fmt not in formats:
            raise HTTPException(422, f"unknown format {fmt!r}; known: {', '.join(formats)}")
        device_id = None
        if (raw := (up.fields.get("device_id") or "").strip()):
            try:
                device_id = int(raw)
            except ValueError:
                raise HTTPException(422, f"device_id must be an integer, not {raw[:40]!r}") from None
            if not 1 <= device_id <= ID_MAX or session.get(Device, device_id) is None:
                raise HTTPException(422, f"device {device_id} does not exist")
        read_options = parse_read_options(up.fields.get("read_options"))
        name = safe_filename(up.filename, default="upload.csv")
        rel = uuid.uuid4().hex
        run_dir = inside(settings.runs_dir, rel)
        run_dir.mkdir(parents=True)
        dest = inside(run_dir, name)
        os.replace(up.path, dest)
        up.path = None
    except OSError as e:  # the data directory: full, read-only
        uploads.discard(up)
        raise HTTPException(507, f"cannot store the upload: {e.strerror or e}") from None
    except BaseException:
        uploads.discard(up)
        raise
    try:
        read_as = fmt
        if read_options:
            # the keys are checked against the reader that will read the file: the chosen one,
            # else the detected one, which then reads it (detection fails here as in describe)
            try:
                read_as = fmt or await run_in_threadpool(detect, dest)
                check_read_options({"read_options": read_options}, read_as)
            except NotAvailable:
                pass
        try:
            meta = await run_in_threadpool(describe, dest, read_as, read_options)
        except NotAvailable:
            meta = await run_in_threadpool(_basic_check, dest, name)
    except HTTPException:
        shutil.rmtree(run_dir, ignore_errors=True)
        raise
    except Exception as e:
        shutil.rmtree(run_dir, ignore_errors=True)
        msg = " ".join(str(e).split()).replace(str(dest), name) or type(e).__name__
        if not isinstance(e, ValueError):  # InputError is a ValueError; anything else is a reader bug
            log.exception("reading upload %s", name)
            msg = f"{name}: cannot be read: {msg}"
        raise HTTPException(422, msg) from None
    run = Run(kind="upload", state="done", device_id=device_id, path=f"{rel}/{name}", filename=name,
              format=meta.get("format") or fmt, size_bytes=up.size, samples=meta.get("samples"),
              rate_hz=meta.get("rate_hz"), duration_s=meta.get("duration_s"), channels=meta.get("channels"),
              read_options=read_options or None)
    session.add(run)
    session.commit()
    return run


@router.get("/{run_id}/file", responses={**E404, 409: {"model": Error}, 200: {
    "description": "The recording as it was uploaded, its type guessed from its name (text/csv, "
                   "application/octet-stream, ...).",
    "content": {"*/*": {"schema": {"type": "string", "format": "binary"}}}}})
def download_run(run_id: PathId, session: SessionDep):
    """The uploaded file as it was received (recordings are directories: use their path on the server)."""
    run = get_or_404(session, Run, run_id, "run")
    path = inside(settings.runs_dir, run.path)
    if not path.is_file():
        raise HTTPException(409, f"run {run_id} is a run directory, not a single file")
    return FileResponse(path, filename=run.filename or path.name)


@router.post("", response_model=RunOut, status_code=201, dependencies=[WriteAccess],
             responses={409: {"model": Error}, 422: {"model": Error}, 503: {"model": Error}, 507: {"model": Error}})
def start_run(body: RunStart, session: SessionDep):
    """Start recording on a device (until duration_s, or until stopped)."""
    check_read_options(body.options, "rundir")  # what the analysis will read
    stop_when = check_stop_channels(session, body.device_id, body.stop_when)
    dev = session.get(Device, body.device_id)
    if dev is not None and dev.agent is not None:  # recorded on the agent's host (issue #20)
        from imunoise.service.agents import start_agent_run

        try:
            run = start_agent_run(session, dev, body.duration_s, analyse=body.analyse, options=body.options,
                                  stop_when=stop_when)
        except Busy as e:
            raise HTTPException(409, str(e)) from None
        except ValueError as e:
            raise HTTPException(422, str(e)) from None
        session.commit()
        return run
    rt = runtime_or_503()
    try:
        run_id = rt.recordings.start(body.device_id, body.duration_s, analyse=body.analyse, options=body.options,
                                     stop_when=stop_when)
    except NotAvailable as e:
        raise HTTPException(503, str(e)) from None
    except LookupError as e:
        raise HTTPException(422, str(e)) from None
    except Busy as e:
        raise HTTPException(409, str(e)) from None
    except (ImunoiseError, OSError) as e:  # the data directory: full, read-only (named relative to it)
        raise HTTPException(507, f"cannot record: {scrub(' '.join(str(e).split()))}") from None
    except (ValueError, TypeError) as e:  # a device setting the recorder refuses
        raise HTTPException(422, f"cannot record from device {body.device_id}: {scrub(' '.join(str(e).split()))}") from None
    return session.get(Run, run_id)


@router.get("/{run_id}/live", response_model=LiveState, responses={**E404, 409: {"model": Error}})
def live_run(run_id: PathId, session: SessionDep):
    """The live analysis of a recording: ADEV so far with its band, the fitted terms with their
    intervals, the duration plan and the stop rule's state, refreshed every IMUNOISE_LIVE_INTERVAL_S
    of recording; after the run, its last live state. 409 for a run that is not recording and never
    had one (an upload, a run recorded before live analyses)."""
    from imunoise.service.live import read_state
    from imunoise.service.runtime import runtime

    run = get_or_404(session, Run, run_id, "run")
    state = None
    if run.state == "recording" and runtime is not None:
        state = runtime.recordings.live_state(run_id)
    if state is None and run.kind == "recording":
        state = read_state(settings.runs_dir / run.path)
        if state is not None:
            state = {**state, "state": run.state}
    if state is None:
        if run.state != "recording":
            raise HTTPException(409, f"run {run_id} is not recording (state {run.state}) and has no live analysis")
        started = run.started_at
        elapsed = None if started is None else (utcnow() - started).total_seconds()
        state = {"run_id": run_id, "state": "recording", "elapsed_s": elapsed, "samples": 0, "updated_at": None,
                 "channels": {}, "plan": None, "stop_when": run.stop_when,
                 "note": f"the first live analysis comes {settings.live_interval_s:g} s into the recording"}
    return state


@router.post("/{run_id}/stop", response_model=RunOut, status_code=202, dependencies=[WriteAccess],
             responses={**E404, 409: {"model": Error}, 503: {"model": Error}})
def stop_run(run_id: PathId, session: SessionDep):
    run = get_or_404(session, Run, run_id, "run")
    dev = session.get(Device, run.device_id) if run.device_id else None
    if dev is not None and dev.agent is not None and run.kind == "recording":  # the agent stops it
        if run.state == "pending":
            run.state, run.stop_reason, run.error = "failed", "stopped", "stopped before the agent started it"
        elif run.state == "recording":
            run.state, run.stop_reason = "stopping", "stopped"
        elif run.state != "stopping":
            raise HTTPException(409, f"run {run_id} is not recording (state {run.state})")
        session.commit()
        session.refresh(run)
        return run
    rt = runtime_or_503()
    if not rt.recordings.stop(run_id):
        raise HTTPException(409, f"run {run_id} is not recording (state {run.state})")
    session.refresh(run)
    return run


@router.delete("/{run_id}", status_code=204, dependencies=[WriteAccess], responses={**E404, 409: {"model": Error}})
def delete_run(run_id: PathId, session: SessionDep):
    """Delete a run, its files and its analyses (not while one of them is a device's baseline)."""
    from imunoise.service.models import Analysis, Baseline

    run = get_or_404(session, Run, run_id, "run")
    if run.state in ("recording", "pending", "stopping", "uploading"):
        raise HTTPException(409, f"run {run_id} is {run.state}; stop it first")
    if session.scalar(select(Analysis.id).where(Analysis.run_id == run_id, Analysis.state.in_(("queued", "running")))):
        raise HTTPException(409, f"run {run_id} has an analysis in progress")
    # the baselines' foreign key cascades: deleting the analysis would silently drop the baseline
    base = session.scalar(select(Baseline).join(Analysis, Baseline.analysis_id == Analysis.id)
                          .where(Analysis.run_id == run_id))
    if base is not None:
        raise HTTPException(409, f"analysis {base.analysis_id} of run {run_id} is the baseline of device "
                                 f"{base.device_id}; set another baseline first")
    path = inside(settings.runs_dir, run.path.split("/")[0])
    for a in session.scalars(select(Analysis).where(Analysis.run_id == run_id)):
        session.delete(a)
    session.delete(run)
    session.commit()
    shutil.rmtree(path, ignore_errors=True)
    return Response(status_code=204)
