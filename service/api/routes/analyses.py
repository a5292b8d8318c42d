from __future__ import annotations

import json
from typing import Literal

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, HTMLResponse
from sqlalchemy import select
from sqlalchemy.orm import defer

from imunoise.service.api.deps import AUTH_RESPONSES, PathId, QueryId, Offset, ReadAccess, SessionDep, WriteAccess
from imunoise.service.api.routes._util import check_read_options, get_or_404, runtime_or_503
from imunoise.service.baselines import compare
from imunoise.service.config import settings
from imunoise.service.engine import NotAvailable, export_formats, load
from imunoise.service.models import Analysis, Baseline, Run
from imunoise.service.schemas import AnalysisCreate, AnalysisOut, AnalysisSummary, Comparison, Created, Error
from imunoise.service.security import inside

router = APIRouter(prefix="/analyses", tags=["analyses"], dependencies=[ReadAccess], responses=AUTH_RESPONSES)
E404 = {404: {"model": Error}}
E409 = {409: {"model": Error}}

#: export format -> (media type, file name suffix); formats not listed are served as text
MEDIA = {
    "json": ("application/json", ".json"),
    "kalibr": ("application/yaml", "-imu.yaml"),
    "openvins": ("application/yaml", "-kalibr_imu_chain.yaml"),
    "vins": ("application/yaml", "-vins.yaml"),
    "orbslam3": ("application/yaml", "-orbslam3.yaml"),
    "basalt": ("application/json", "-basalt.json"),
    "px4": ("text/plain", "-px4.params"),
    "ardupilot": ("text/plain", "-ardupilot.param"),
    "matlab": ("text/plain", "-imuparams.m"),
    "ros": ("application/yaml", "-ros-imu.yaml"),
}


@router.post("", response_model=Created, status_code=202, dependencies=[WriteAccess],
             responses={**E409, 422: {"model": Error}, 503: {"model": Error}})
def create_analysis(body: AnalysisCreate, session: SessionDep):
    """Queue an analysis of a run; poll GET /analyses/{id} for its state and progress.

    422: no such run, or an option the analysis does not take; 409: the run is still recording;
    503: the service runtime is not running, or the queue (Redis) refused the job."""
    run = session.get(Run, body.run_id)
    if run is None:
        raise HTTPException(422, f"run {body.run_id} does not exist")
    if run.state == "recording":
        raise HTTPException(409, f"run {run.id} is still recording; analyse it when it has ended")
    check_read_options(body.options, run.format)
    rt = runtime_or_503()  # before the row exists: a refused request leaves nothing queued
    a = Analysis(run_id=run.id, state="queued", progress=0.0, options=body.options, message="queued")
    session.add(a)
    session.commit()
    try:
        rt.queue.submit(a.id)
    except Exception as e:  # the broker went away (Redis down): say so, and leave no row queued forever
        why = f"could not queue the analysis: {' '.join(str(e).split())[:200] or type(e).__name__}"
        a.state, a.error, a.message = "failed", why, "failed"
        session.commit()
        raise HTTPException(503, why) from None
    return Created(id=a.id)


@router.get("", response_model=list[AnalysisSummary])
def list_analyses(session: SessionDep, run_id: QueryId = None,
                  state: Literal["queued", "running", "done", "failed"] | None = None,
                  limit: int = Query(100, ge=1, le=1000), offset: Offset = 0):
    # the summaries leave the result out: loading each row's JSON (hundreds of kB) made the list's
    # time grow with the analyses stored (p99 of 50 polling dashboards 60-165 ms while analyses ran)
    q = select(Analysis).options(defer(Analysis.result)).order_by(Analysis.id.desc())
    if run_id is not None:
        q = q.where(Analysis.run_id == run_id)
    if state is not None:
        q = q.where(Analysis.state == state)
    return session.scalars(q.limit(limit).offset(offset)).all()


@router.get("/{analysis_id}", response_model=AnalysisOut, responses=E404)
def get_analysis(analysis_id: PathId, session: SessionDep):
    """State, progress (0..1), error and, once done, the imunoise.analysis/1 result."""
    a = get_or_404(session, Analysis, analysis_id, "analysis")
    head = AnalysisSummary.model_validate(a).model_dump_json()
    # the stored result is already strict JSON: splice it in instead of parsing and re-encoding it
    body = head[:-1] + ',"result":' + (a.result if a.state == "done" and a.result else "null") + "}"
    return Response(body, media_type="application/json")


def _done(session, analysis_id: int) -> tuple[Analysis, dict]:
    a = get_or_404(session, Analysis, analysis_id, "analysis")
    if a.state != "done" or not a.result:
        detail = f"analysis {a.id} is {a.state}" + (f": {a.error}" if a.error else "") + "; nothing to show yet" * (a.state != "failed")
        raise HTTPException(409, detail)
    return a, json.loads(a.result)


def _option(v: str):
    if v.lower() in ("true", "false"):
        return v.lower() == "true"
    try:
        return int(v)
    except ValueError:
        try:
            return float(v)
        except ValueError:
            return v


def _name_device_and_run(session, a: Analysis, result: dict) -> None:
    """What the service knows of the recording, for the header every export starts with (issue #6:
    device, run): an uploaded file's analysis carries neither, a run directory's at most the device."""
    run = session.get(Run, a.run_id)
    if run is None:
        return
    dev = run.device
    if not result.get("device") and dev is not None:
        result["device"] = {k: v for k, v in (("name", dev.name), ("model", dev.model),
                                               ("serial", dev.serial_number)) if v}
    if not result.get("run"):
        result["run"] = {"run_id": f"{run.id}" + (f" ({run.filename})" if run.filename else "")}


@router.get("/{analysis_id}/export", responses={**E404, **E409, 422: {"model": Error}, 503: {"model": Error}, 200: {
    "description": "The export in its format's media type (application/json, application/yaml, text/plain), "
                   "Content-Disposition naming the file.",
    "content": {m: {"schema": {} if m == "application/json" else {"type": "string"}}
                for m in dict.fromkeys(m for m, _ in [*MEDIA.values(), ("text/plain", "")])}}})
async def export_analysis(analysis_id: PathId, session: SessionDep, request: Request,
                          format: str = Query("json", max_length=40, description="An export format (issue #6) or json.")):
    """The noise parameters in a filter's format. Further query parameters are passed to the exporter
    as options (e.g. the filter rate, how three axes become one number, an inflation factor)."""
    a, result = _done(session, analysis_id)
    names = export_formats()
    if format not in names:
        raise HTTPException(422, f"unknown export format {format!r}; known: {', '.join(names)}")
    options = {k: _option(v) for k, v in request.query_params.items() if k != "format"}
    _name_device_and_run(session, a, result)
    try:
        ex = load("export")
    except NotAvailable as e:
        if format != "json" or options:
            raise HTTPException(503, str(e)) from None
        ex = None  # until the exporters land, json is the analysis itself
    if ex is None:
        text = a.result
    else:
        try:
            text = await run_in_threadpool(ex.export, result, format, **options)
        except TypeError as e:
            raise HTTPException(422, f"bad export option: {' '.join(str(e).split())}") from None
        except ValueError as e:  # ExportError: a value the format cannot take, a term missing
            raise HTTPException(422, " ".join(str(e).split())) from None
    media, suffix = MEDIA.get(format, ("text/plain", f".{format}.txt"))
    try:
        fname = f"analysis-{a.id}-" + load("export").FILENAMES[format]
    except (NotAvailable, AttributeError, KeyError):
        fname = f"analysis-{a.id}{suffix}"
    return Response(text, media_type=media, headers={"Content-Disposition": f'attachment; filename="{fname}"'})


@router.get("/{analysis_id}/report", response_class=HTMLResponse, responses={**E404, **E409, 503: {"model": Error}})
async def report(analysis_id: PathId, session: SessionDep,
                 plotly: Literal["served", "inline"] = Query(
                     "served", description="served: the report loads the plotly.js this service serves at /vendor "
                                           "(under 1 MB; needs the service to draw); inline: plotly.js inside the "
                                           "file (about 5 MB), a report that draws anywhere, offline, as a download.")):
    """The HTML report; its plotly.js is the one this service serves at /vendor (no CDN), or inline."""
    a, result = _done(session, analysis_id)
    if plotly == "served" and a.report:  # the one the worker stored
        path = inside(settings.reports_dir, a.report)
        if path.is_file():
            return FileResponse(path, media_type="text/html")
    try:
        rep = load("report")
    except NotAvailable as e:
        raise HTTPException(503, str(e)) from None
    from imunoise.service.jobs import served_plotly

    if plotly == "inline":
        html = await run_in_threadpool(rep.html, result, "inline")
        return HTMLResponse(html, headers={"Content-Disposition": f'attachment; filename="analysis-{a.id}.html"'})
    return HTMLResponse(await run_in_threadpool(rep.html, result, served_plotly()))


THERMAL_SCHEMA = "imunoise.thermal/1"


@router.get("/{analysis_id}/comparison", response_model=Comparison, responses={**E404, **E409})
def comparison(analysis_id: PathId, session: SessionDep,
               baseline: QueryId = None):
    """Each term's change against the baseline, with pass/fail against its threshold.

    ``baseline``: the analysis to compare with; default the device's baseline."""
    a, result = _done(session, analysis_id)
    if result.get("schema") == THERMAL_SCHEMA:
        raise HTTPException(409, f"analysis {a.id} is an analysis by temperature (imunoise.thermal/1): a comparison "
                                 "takes whole-run analyses; compare per temperature on its report or dashboard page")
    run = session.get(Run, a.run_id)
    device_id = run.device_id if run else None
    thresholds = {}
    if baseline is None:
        b = session.scalar(select(Baseline).where(Baseline.device_id == device_id)) if device_id else None
        if b is None:
            raise HTTPException(409, f"analysis {a.id} has no device baseline to compare with; pass ?baseline=ID"
                                     " or PUT /api/v1/devices/{id}/baseline")
        baseline, thresholds = b.analysis_id, b.thresholds
    elif device_id is not None:
        b = session.scalar(select(Baseline).where(Baseline.device_id == device_id))
        thresholds = b.thresholds if b else {}
    base = session.get(Analysis, baseline)
    if base is None:
        raise HTTPException(404, f"analysis {baseline} does not exist")
    if base.state != "done" or not base.result:
        raise HTTPException(409, f"baseline analysis {base.id} is {base.state}")
    base_result = json.loads(base.result)
    if base_result.get("schema") == THERMAL_SCHEMA:
        raise HTTPException(409, f"baseline analysis {base.id} is an analysis by temperature (imunoise.thermal/1): a "
                                 "comparison takes whole-run analyses")
    cmp = compare(result, base_result, thresholds)
    return Comparison(analysis_id=a.id, baseline_analysis_id=base.id, device_id=device_id, **cmp)


@router.delete("/{analysis_id}", status_code=204, dependencies=[WriteAccess], responses={**E404, **E409})
def delete_analysis(analysis_id: PathId, session: SessionDep):
    a = get_or_404(session, Analysis, analysis_id, "analysis")
    if a.state in ("queued", "running"):
        raise HTTPException(409, f"analysis {a.id} is {a.state}")
    if session.scalar(select(Baseline.id).where(Baseline.analysis_id == a.id)):
        raise HTTPException(409, f"analysis {a.id} is a device's baseline; set another baseline first")
    report = a.report
    session.delete(a)
    session.commit()
    if report:
        inside(settings.reports_dir, report).unlink(missing_ok=True)
    return Response(status_code=204)
