"""Analysis jobs: how one runs, and the two ways they are dispatched.

The ``analyses`` table is the job table. A job is *claimed* by an atomic
``UPDATE ... SET state='running' WHERE state='queued'`` (so a job handed out twice runs once),
then refreshes ``heartbeat_at`` from a thread while the pipeline works. A job whose worker died
(``kill -9``, a power cut, an OOM kill) stops beating; :func:`reap` finds it after
``IMUNOISE_JOB_STALE_S`` and queues it again until it has been tried ``IMUNOISE_JOB_MAX_ATTEMPTS``
times, then marks it failed with the reason. Nothing stays ``running`` forever.

Dispatch:

- :class:`EmbeddedPool` (default): the service starts one process per job (``forkserver``
  with the numerical stack preloaded, so a job starts in milliseconds and a crash takes only that
  job down), at most ``IMUNOISE_WORKERS`` at a time, taking queued jobs from the database.
- :class:`RQQueue` (``IMUNOISE_BROKER_URL=redis://...``): jobs go to an RQ queue and
  ``imunoise worker`` processes on any machine run them (see docs/service.md for why RQ).
"""

from __future__ import annotations

import json
import logging
import math
import multiprocessing as mp
import os
import re
import signal
import socket
import threading
import time
from pathlib import Path
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import defer

from imunoise.service import db
from imunoise.service.config import settings
from imunoise.service.models import Analysis, Run, ScheduleRun, utcnow

log = logging.getLogger("imunoise.jobs")


def served_plotly() -> str:
    """Where the service's reports get plotly.js: the copy the dashboard serves
    (``/vendor/plotly-VERSION.min.js``, routes/dashboard.py). Inline, it made every report 5 MB
    (16 s to open on a loaded machine); the CLI's reports keep it inline (they travel alone)."""
    import plotly

    return f"/vendor/plotly-{plotly.__version__}.min.js"


# -- one job -----------------------------------------------------------------------------------

def _plain(o: Any):
    """JSON for numpy scalars and arrays that slipped into a result."""
    if hasattr(o, "tolist"):
        return o.tolist()
    if hasattr(o, "item"):
        return o.item()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _finite(o: Any):
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    return o


def dump_result(result: dict) -> str:
    """The result as strict JSON (NaN and infinities, which JSON lacks, become null)."""
    try:
        return json.dumps(result, default=_plain, allow_nan=False, separators=(",", ":"))
    except ValueError:
        return json.dumps(_finite(json.loads(json.dumps(result, default=_plain))), allow_nan=False, separators=(",", ":"))


class _Beat(threading.Thread):
    """Refreshes the job's heartbeat and writes its progress (throttled) while it runs."""

    def __init__(self, analysis_id: int, worker: str):
        super().__init__(name=f"heartbeat-{analysis_id}", daemon=True)
        self.id, self.worker = analysis_id, worker
        self.stop_event = threading.Event()
        self.progress: tuple[float, str] | None = None
        self._written: tuple[float, str] | None = None

    def report(self, fraction: float, message: str = "") -> None:
        try:
            f = min(1.0, max(0.0, float(fraction)))
        except (TypeError, ValueError):
            return
        self.progress = (f, str(message)[:500])

    def run(self) -> None:
        last = time.monotonic()
        step = min(settings.job_heartbeat_s, 0.5)
        while not self.stop_event.wait(step):
            p = self.progress
            now = time.monotonic()
            if p == self._written and now - last < settings.job_heartbeat_s:
                continue
            values: dict[str, Any] = {"heartbeat_at": utcnow()}
            if p is not None:
                values.update(progress=p[0], message=p[1])
            try:
                with db.session_scope() as s:
                    s.execute(
                        update(Analysis)
                        .where(Analysis.id == self.id, Analysis.state == "running", Analysis.worker == self.worker)
                        .values(**values)
                    )
                self._written, last = p, now
            except Exception as e:  # the database is away for a moment: try again next beat
                log.warning("heartbeat of analysis %s failed: %s", self.id, e)


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def claim(analysis_id: int, worker: str) -> bool:
    now = utcnow()
    with db.session_scope() as s:
        res = s.execute(
            update(Analysis)
            .where(Analysis.id == analysis_id, Analysis.state == "queued")
            .values(state="running", attempts=Analysis.attempts + 1, worker=worker, started_at=now,
                    heartbeat_at=now, progress=0.0, message="starting", error=None)
        )
        return res.rowcount == 1


def _finish(analysis_id: int, worker: str, **values) -> bool:
    with db.session_scope() as s:
        res = s.execute(
            update(Analysis)
            .where(Analysis.id == analysis_id, Analysis.state == "running", Analysis.worker == worker)
            .values(finished_at=utcnow(), **values)
        )
        ok = res.rowcount == 1
        a = s.get(Analysis, analysis_id)
        if ok and a is not None and a.schedule_run_id is not None:
            sr = s.get(ScheduleRun, a.schedule_run_id)
            if sr is not None:
                sr.state = "done" if values.get("state") == "done" else "failed"
                sr.error = values.get("error")
                sr.finished_at = utcnow()
        return ok


def _error_line(e: BaseException) -> str:
    return scrub(" ".join(str(e).split()) or type(e).__name__)


def _roots() -> list[str]:
    """The data directory as the pipeline may name it: resolved, and as configured (a symlink)."""
    out = []
    for p in (settings.data_dir.resolve(), Path(os.path.abspath(settings.data_dir))):
        s = str(p).rstrip(os.sep)
        if s and s != os.sep and s not in out:
            out.append(s)
    return sorted(out, key=len, reverse=True)


def scrub(text: str) -> str:
    """``text`` with the server's data directory taken out of every path in it: messages, errors and
    results name a recording relative to the data directory (``runs/<id>/a.csv``), never by the
    absolute path the worker read it from."""
    if not isinstance(text, str) or not text:
        return text
    for root in _roots():
        if root in text:
            text = re.sub(re.escape(root) + r"(?:/+|(?![\w.-]))", lambda m: "" if m.group(0) != root else "DATA_DIR", text)
    return text


def _scrub_all(o: Any):
    """Every string of a result, scrubbed (source, run_dir, check messages, ...)."""
    if isinstance(o, str):
        return scrub(o)
    if isinstance(o, dict):
        return {k: _scrub_all(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_scrub_all(v) for v in o]
    return o


def pipeline_options(options: dict) -> dict:
    """A request's analysis options as analysis.pipeline.analyze_path takes them: by_temperature
    true and the segmentation options (schemas.THERMAL_OPTIONS) become its by_temperature={...}."""
    from imunoise.service.schemas import THERMAL_OPTIONS

    options = dict(options)
    thermal = {k: options.pop(k) for k in THERMAL_OPTIONS if k in options}
    if options.pop("by_temperature", False):
        from imunoise.analysis.thermal import options_from

        options["by_temperature"] = options_from(**thermal)
    return options


def execute_analysis(analysis_id: int) -> str:
    """Run analysis ``analysis_id`` if it is still queued; returns its final state.

    Called in an embedded worker process or by an RQ worker. Reads the run's file, calls
    :func:`imunoise.analysis.pipeline.analyze_path`, stores the JSON and the HTML report.
    """
    from imunoise.analysis._files import atomic_write
    from imunoise.analysis.errors import ImunoiseError

    from imunoise.service.engine import NotAvailable, load

    worker = worker_name()
    if not claim(analysis_id, worker):
        return "skipped"
    beat = _Beat(analysis_id, worker)
    beat.start()
    try:
        with db.session_scope() as s:
            a = s.get(Analysis, analysis_id)
            run = s.get(Run, a.run_id) if a else None
            if a is None or run is None:
                raise ImunoiseError("the run of this analysis was deleted")
            path = settings.runs_dir / run.path
            run_path, fmt, options = run.path, run.format, dict(a.options or {})
            if run.read_options:  # the upload's reader options; the analysis's own win key by key
                options["read_options"] = {**run.read_options, **(options.get("read_options") or {})}
        if not path.exists():
            raise ImunoiseError(f"the recording of run {run.id} is missing from the data directory")
        options = pipeline_options(options)
        pipeline = load("pipeline")
        beat.report(0.0, "analysing")
        # IMUNOISE_MEMORY_LIMIT: a recording whose in-memory analysis needs more is read in blocks
        options.setdefault("memory_limit", settings.memory_limit)
        result = pipeline.analyze_path(str(path), fmt, progress=lambda f, msg: beat.report(f, scrub(str(msg))), **options)
        result = _scrub_all(json.loads(dump_result(result)))
        if not result.get("source"):
            result["source"] = f"runs/{run_path}"
        text = dump_result(result)
        report = None
        try:
            rep = load("report")
            html = rep.html(json.loads(text), plotly=served_plotly())
            settings.reports_dir.mkdir(parents=True, exist_ok=True)
            report = f"analysis-{analysis_id}.html"
            atomic_write(settings.reports_dir / report, html)
        except NotAvailable:
            pass
        ok = _finish(analysis_id, worker, state="done", progress=1.0, message="done", result=text, report=report, error=None)
        return "done" if ok else "superseded"
    except (ImunoiseError, ValueError, OSError, TypeError) as e:
        # TypeError: an analysis option the pipeline does not take, which is the user's input
        _finish(analysis_id, worker, state="failed", message="failed", error=_error_line(e))
        return "failed"
    except BaseException as e:
        log.exception("analysis %s crashed", analysis_id)
        _finish(analysis_id, worker, state="failed", message="failed", error=f"internal error: {type(e).__name__}: {_error_line(e)}")
        if not isinstance(e, Exception):
            raise
        return "failed"
    finally:
        beat.stop_event.set()
        beat.join(timeout=5)


def reap(*, stale_s: float | None = None, max_attempts: int | None = None, only: set[int] | None = None,
         alive: set[int] | None = None) -> list[int]:
    """Requeue (or fail, after ``max_attempts``) running jobs whose worker stopped beating.

    ``only``: ids known dead right now (an embedded child that exited); they skip the wait.
    ``alive``: ids whose process is known to be alive (an embedded child: a long numerical
    kernel holding the GIL may delay its heartbeat, which is no reason to run it twice).
    Returns the ids queued again.
    """
    stale_s = settings.job_stale_s if stale_s is None else stale_s
    max_attempts = settings.job_max_attempts if max_attempts is None else max_attempts
    cutoff = utcnow().timestamp() - stale_s
    requeued = []
    with db.session_scope() as s:
        q = select(Analysis).options(defer(Analysis.result)).where(Analysis.state == "running")
        if only is not None:
            q = q.where(Analysis.id.in_(only))
        for a in s.scalars(q):
            beat = (a.heartbeat_at or a.started_at or a.created_at).timestamp()
            if only is None and (beat > cutoff or (alive and a.id in alive)):
                continue
            cond = [Analysis.id == a.id, Analysis.state == "running", Analysis.worker == a.worker]
            if a.attempts < max_attempts:
                values = dict(state="queued", worker=None, progress=0.0,
                              message=f"worker {a.worker} lost; queued again (attempt {a.attempts + 1} of {max_attempts})")
            else:
                values = dict(state="failed", finished_at=utcnow(), message="failed",
                              error=f"worker {a.worker} stopped mid-job (attempt {a.attempts} of {max_attempts}); giving up")
            if s.execute(update(Analysis).where(*cond).values(**values)).rowcount == 1:
                if values["state"] == "queued":
                    requeued.append(a.id)
                elif a.schedule_run_id is not None and (sr := s.get(ScheduleRun, a.schedule_run_id)) is not None:
                    sr.state, sr.error, sr.finished_at = "failed", values["error"], utcnow()
                log.warning("analysis %s: %s", a.id, values.get("error") or values["message"])
    return requeued


def fail(analysis_id: int, error: str) -> None:
    """Mark a running job failed (its process was stopped by the dispatcher)."""
    with db.session_scope() as s:
        res = s.execute(update(Analysis).where(Analysis.id == analysis_id, Analysis.state == "running")
                        .values(state="failed", message="failed", error=error, finished_at=utcnow()))
        a = s.get(Analysis, analysis_id)
        if res.rowcount == 1 and a is not None and a.schedule_run_id is not None:
            if (sr := s.get(ScheduleRun, a.schedule_run_id)) is not None:
                sr.state, sr.error, sr.finished_at = "failed", error, utcnow()


# -- dispatch ----------------------------------------------------------------------------------
def lower_priority() -> None:
    """An analysis yields the cores to the API and the recorders (IMUNOISE_WORKER_NICE): on a
    2-core lab PC a running analysis took both and dashboards' p99 went from 80 to 280 ms (#22)."""
    if settings.worker_nice > 0:
        try:
            os.nice(settings.worker_nice)
        except OSError:  # not permitted here: run at the normal priority
            pass


def _child(analysis_id: int) -> None:
    """Entry of an embedded worker process."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C on the service: the service decides
    lower_priority()
    db.dispose()
    try:
        execute_analysis(analysis_id)
    finally:
        db.dispose()


def _noop() -> None:
    pass


class EmbeddedPool:
    """Worker processes of the service itself, fed from the job table (no broker needed)."""

    kind = "embedded"

    def __init__(self, workers: int | None = None):
        self.workers = settings.workers if workers is None else workers
        self.ctx = mp.get_context("forkserver")
        self.ctx.set_forkserver_preload(["imunoise.service.jobs", "imunoise.service.engine", "numpy", "scipy"])
        self.running: dict[int, mp.process.BaseProcess] = {}
        self.started: dict[int, float] = {}
        self.wake = threading.Event()
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._loop, name="embedded-pool", daemon=True)

    def start(self) -> None:
        if self.workers > 0:
            self.thread.start()
            threading.Thread(target=self._warm, name="forkserver-warmup", daemon=True).start()

    def _warm(self) -> None:
        """Start the fork server (importing the numerical stack once) before the first job needs it."""
        try:
            p = self.ctx.Process(target=_noop)
            p.start()
            p.join()
        except Exception:
            log.exception("starting the fork server")

    def submit(self, analysis_id: int) -> None:
        self.wake.set()

    def _loop(self) -> None:
        last_reap = 0.0
        while not self.stopping.is_set():
            self.wake.wait(0.5)
            self.wake.clear()
            try:
                dead = set()
                for aid, p in list(self.running.items()):
                    if p.is_alive() and time.monotonic() - self.started[aid] > settings.job_timeout_s:
                        p.kill()  # deterministic: fail it rather than run it again
                        p.join(5)
                        fail(aid, f"took longer than IMUNOISE_JOB_TIMEOUT_S = {settings.job_timeout_s} s; stopped")
                    if not p.is_alive():
                        p.join()
                        del self.running[aid]
                        self.started.pop(aid, None)
                        if p.exitcode != 0:
                            dead.add(aid)
                if dead:
                    reap(only=dead)
                if time.monotonic() - last_reap > max(1.0, settings.job_stale_s / 4):
                    reap(alive={aid for aid, p in self.running.items() if p.is_alive()})
                    last_reap = time.monotonic()
                free = self.workers - len(self.running)
                if free > 0 and not self.stopping.is_set():
                    with db.session_scope() as s:
                        ids = s.scalars(
                            select(Analysis.id).where(Analysis.state == "queued", Analysis.id.not_in(list(self.running) or [-1]))
                            .order_by(Analysis.id).limit(free)
                        ).all()
                    for aid in ids:
                        p = self.ctx.Process(target=_child, args=(aid,), name=f"imunoise-analysis-{aid}", daemon=False)
                        p.start()
                        self.running[aid] = p
                        self.started[aid] = time.monotonic()
            except Exception:
                log.exception("embedded pool")
                time.sleep(1)

    def stop(self) -> None:
        """Stop taking jobs; jobs in progress are interrupted and go back to the queue."""
        self.stopping.set()
        self.wake.set()
        if self.thread.is_alive():
            self.thread.join(timeout=5)
        for p in self.running.values():
            p.terminate()
        for p in self.running.values():
            p.join(timeout=5)
            if p.is_alive():
                p.kill()
        if self.running:
            # interrupted, not failed: they run again at the next start (attempts are not spent)
            with db.session_scope() as s:
                s.execute(
                    update(Analysis).where(Analysis.id.in_(list(self.running)), Analysis.state == "running")
                    .values(state="queued", worker=None, progress=0.0, attempts=Analysis.attempts - 1,
                            message="interrupted by a service shutdown; queued again")
                )
        self.running.clear()


class RQQueue:
    """Jobs for ``imunoise worker`` processes through RQ on Redis."""

    kind = "redis"

    def __init__(self, url: str | None = None, name: str | None = None):
        from redis import Redis
        from rq import Queue

        self.redis = Redis.from_url(url or settings.broker_url)
        self.queue = Queue(name or settings.queue, connection=self.redis)
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._loop, name="rq-reaper", daemon=True)

    def start(self) -> None:
        # jobs queued in the database but perhaps never handed to Redis (a crash in between):
        # hand them over again; a job handed out twice still runs once (see claim()).
        with db.session_scope() as s:
            for aid in s.scalars(select(Analysis.id).where(Analysis.state == "queued")):
                self.submit(aid)
        self.thread.start()

    def submit(self, analysis_id: int) -> None:
        self.queue.enqueue(
            "imunoise.service.jobs.execute_analysis", analysis_id,
            job_timeout=settings.job_timeout_s, result_ttl=3600, failure_ttl=7 * 86400,
            description=f"imunoise analysis {analysis_id}",
        )

    def _loop(self) -> None:
        while not self.stopping.wait(max(0.5, settings.job_stale_s / 4)):
            try:
                for aid in reap():
                    self.submit(aid)
            except Exception:
                log.exception("rq reaper")

    def stop(self) -> None:
        self.stopping.set()
        if self.thread.is_alive():
            self.thread.join(timeout=5)


def make_queue():
    return RQQueue() if settings.broker_url else EmbeddedPool()


def run_worker(queue: str | None = None, burst: bool = False) -> int:
    """The loop of ``imunoise worker``: an RQ worker on the service's queue."""
    from redis import Redis
    from rq import Worker

    if not settings.broker_url:
        raise ValueError("IMUNOISE_BROKER_URL is not set: without a broker the service runs analyses itself")
    conn = Redis.from_url(settings.broker_url)
    conn.ping()
    db.dispose()  # the work horses are forked: each builds its own engine
    lower_priority()  # the whole worker: its work horses inherit it
    w = Worker([queue or settings.queue], connection=conn, name=f"imunoise-{worker_name().replace(':', '-')}")
    w.work(burst=burst, logging_level=settings.log_level.upper())
    return 0
