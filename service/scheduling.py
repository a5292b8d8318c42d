"""Schedules: "every night at 22:00 record 8 h from device X, then analyse and keep the report".

The ``schedules`` table says what to do; APScheduler 3 (``BackgroundScheduler`` with its
``SQLAlchemyJobStore`` in the service's own database) says when, and keeps each trigger's next fire
time across restarts: a night missed while the service was down is run once when it comes back
(``coalesce``, within ``misfire_grace_time``). Each firing leaves a ``schedule_runs`` row, the
history of what ran and how it ended. One service process per database runs the schedules.
"""

from __future__ import annotations

import logging
import zoneinfo

from sqlalchemy import select

from imunoise.service import db
from imunoise.service.config import settings
from imunoise.service.models import Schedule, ScheduleRun, utcnow

log = logging.getLogger("imunoise.schedules")
JOBSTORE_TABLE = "apscheduler_jobs"
MISFIRE_GRACE_S = 6 * 3600


def job_id(schedule_id: int) -> str:
    return f"schedule-{schedule_id}"


def cron_of(cron: str | None, at: str | None) -> str:
    """The crontab string of a schedule (``at="22:00"`` is ``"0 22 * * *"``)."""
    if cron and at:
        raise ValueError("give either cron or at, not both")
    if at:
        h, m = at.split(":")
        return f"{int(m)} {int(h)} * * *"
    if not cron or not cron.strip():
        raise ValueError("a schedule needs cron (e.g. '0 22 * * *') or at (e.g. '22:00')")
    return " ".join(cron.split())


def trigger(cron: str, tz: str | None):
    """APScheduler trigger of a 5-field crontab, or 6 fields with seconds first."""
    from apscheduler.triggers.cron import CronTrigger

    tzinfo = zone(tz)
    fields = cron.split()
    try:
        if len(fields) == 5:
            return CronTrigger.from_crontab(cron, timezone=tzinfo)
        if len(fields) == 6:
            s, mi, h, dom, mon, dow = fields
            return CronTrigger(second=s, minute=mi, hour=h, day=dom, month=mon, day_of_week=dow, timezone=tzinfo)
    except (ValueError, TypeError, KeyError) as e:
        raise ValueError(f"bad cron expression {cron!r}: {e}") from None
    raise ValueError(f"bad cron expression {cron!r}: need 5 fields (min hour dom mon dow) or 6 (seconds first)")


def zone(tz: str | None):
    name = tz or settings.timezone
    if not name:
        import tzlocal

        return tzlocal.get_localzone()
    try:
        return zoneinfo.ZoneInfo(name)
    except (zoneinfo.ZoneInfoNotFoundError, ValueError):
        raise ValueError(f"unknown time zone {name!r}; use an IANA name such as Europe/Berlin") from None


def fire(schedule_id: int) -> None:
    """What APScheduler calls (by reference, so the job store can hold it)."""
    from imunoise.service.runtime import runtime

    with db.session_scope() as s:
        sch = s.get(Schedule, schedule_id)
        if sch is None or not sch.enabled:
            return
        sr = ScheduleRun(schedule_id=sch.id, state="recording", fired_at=utcnow())
        s.add(sr)
        s.flush()
        sr_id, device_id, duration, analyse, options = sr.id, sch.device_id, sch.duration_s, sch.analyse, sch.options
        stop_when = sch.stop_when
    try:
        with db.session_scope() as s:
            from imunoise.service.models import Device

            dev = s.get(Device, device_id)
            if dev is not None and dev.agent is not None:  # the agent records it (issue #20)
                from imunoise.service.agents import start_agent_run

                run = start_agent_run(s, dev, duration, analyse=analyse, options=options or {}, stop_when=stop_when,
                                      schedule_run_id=sr_id)
                s.get(ScheduleRun, sr_id).run_id = run.id
                log.info("schedule %s fired: run %s waits for agent %s", schedule_id, run.id, dev.agent)
                return
        if runtime is None:
            raise RuntimeError("the service is not running")
        runtime.recordings.start(device_id, duration, analyse=analyse, options=options or {}, schedule_run_id=sr_id,
                                 stop_when=stop_when)
        log.info("schedule %s fired: recording %s s from device %s", schedule_id, duration, device_id)
    except Exception as e:
        from imunoise.service.jobs import scrub

        msg = scrub(" ".join(str(e).split())) or type(e).__name__  # the history names no server path
        log.warning("schedule %s fired but could not record: %s", schedule_id, msg)
        with db.session_scope() as s:
            sr = s.get(ScheduleRun, sr_id)
            sr.state, sr.error, sr.finished_at = "failed", msg, utcnow()


class Scheduler:
    def __init__(self):
        from apscheduler.executors.pool import ThreadPoolExecutor
        from apscheduler.jobstores.sqlalchemy import SQLAlchemyJobStore
        from apscheduler.schedulers.background import BackgroundScheduler

        self.aps = BackgroundScheduler(
            jobstores={"default": SQLAlchemyJobStore(engine=db.engine(), tablename=JOBSTORE_TABLE)},
            executors={"default": ThreadPoolExecutor(4)},
            job_defaults={"coalesce": True, "max_instances": 1, "misfire_grace_time": MISFIRE_GRACE_S},
            timezone=zone(None),
        )

    def start(self) -> None:
        self.aps.start()
        self.sync()

    def stop(self) -> None:
        if self.aps.running:
            self.aps.shutdown(wait=False)

    def sync(self) -> None:
        """Make the job store agree with the schedules table (keeping next fire times)."""
        with db.session_scope() as s:
            rows = list(s.scalars(select(Schedule)))
        want = {job_id(r.id): r for r in rows if r.enabled}
        for job in self.aps.get_jobs():
            if job.id.startswith("schedule-") and job.id not in want and "-now-" not in job.id:
                job.remove()
        for r in want.values():
            self.put(r, keep_existing=True)

    def put(self, sch: Schedule, keep_existing: bool = False) -> None:
        jid = job_id(sch.id)
        if not sch.enabled:
            self.remove(sch.id)
            return
        trig = trigger(sch.cron, sch.timezone)
        job = self.aps.get_job(jid)
        if keep_existing and job is not None and str(job.trigger) == str(trig):
            return
        self.aps.add_job("imunoise.service.scheduling:fire", trig, args=[sch.id], id=jid, name=sch.name, replace_existing=True)

    def remove(self, schedule_id: int) -> None:
        if self.aps.get_job(job_id(schedule_id)) is not None:
            self.aps.remove_job(job_id(schedule_id))

    def run_now(self, schedule_id: int) -> None:
        import uuid

        self.aps.add_job("imunoise.service.scheduling:fire", "date", args=[schedule_id],
                         id=f"{job_id(schedule_id)}-now-{uuid.uuid4().hex[:8]}")

    def next_run(self, schedule_id: int):
        job = self.aps.get_job(job_id(schedule_id))
        return job.next_run_time if job is not None else None
