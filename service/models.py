"""Database tables (SQLAlchemy 2 declarative). The recordings themselves are files under
``DATA_DIR/runs``; the database holds their metadata, the analyses (which double as the job
table of the embedded worker pool), schedules with their history, baselines and API tokens.

Any change here needs a migration in ``service/migrations/versions``.
"""

from __future__ import annotations

import datetime as dt
from typing import Any

from sqlalchemy import (JSON, BigInteger, Boolean, DateTime, Float, ForeignKey, Integer, String, Text, TypeDecorator,
                        UniqueConstraint)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator):
    """Timezone-aware UTC datetimes on every backend (SQLite stores them naive)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value, dialect):
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=dt.UTC)
        if value is not None and dialect.name == "sqlite":
            value = value.astimezone(dt.UTC).replace(tzinfo=None)
        return value

    def process_result_value(self, value, dialect):
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=dt.UTC)
        return value


class Base(DeclarativeBase):
    type_annotation_map = {dt.datetime: UTCDateTime, dict[str, Any]: JSON, list[Any]: JSON}


class Token(Base):
    """An API token. Only its SHA-256 is stored (tokens are 256-bit random, so a fast hash
    is enough: there is nothing to brute-force); ``prefix`` identifies it in listings."""

    __tablename__ = "tokens"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100))
    prefix: Mapped[str] = mapped_column(String(16))
    hash: Mapped[str] = mapped_column(String(64), unique=True, index=True)
    scope: Mapped[str] = mapped_column(String(10), default="write")  # "write" | "read"
    # an agent's token (issue #20): it may register and write only that agent's devices and runs
    agent: Mapped[str | None] = mapped_column(String(100))
    expires_at: Mapped[dt.datetime | None]  # refused from then on (401), like a revoked one
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    last_used_at: Mapped[dt.datetime | None]
    revoked_at: Mapped[dt.datetime | None]


class Device(Base):
    __tablename__ = "devices"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    port: Mapped[str] = mapped_column(String(500))
    protocol: Mapped[str] = mapped_column(String(40))
    baud: Mapped[int] = mapped_column(Integer, default=115200)
    rate_hz: Mapped[float | None] = mapped_column(Float)
    model: Mapped[str | None] = mapped_column(String(200))
    serial_number: Mapped[str | None] = mapped_column(String(200))
    axes: Mapped[dict[str, Any] | None]
    units: Mapped[dict[str, Any] | None]
    options: Mapped[dict[str, Any] | None]
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    # a device on a remote acquisition agent (issue #20): the agent's name, when it was last heard
    # from, and what it said then (host, spool_bytes, segments_pending, recording)
    agent: Mapped[str | None] = mapped_column(String(100), index=True)
    agent_seen_at: Mapped[dt.datetime | None]
    agent_status: Mapped[dict[str, Any] | None]


class RunSegment(Base):
    """A closed data file of an agent's run, as uploaded: its sequence number, name and SHA-256
    (a second upload of the same content is accepted once, other content under the number refused)."""

    __tablename__ = "run_segments"
    __table_args__ = (UniqueConstraint("run_id", "seq"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    seq: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(100))
    sha256: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    received_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


class Run(Base):
    """A recording: uploaded (``kind="upload"``) or recorded from a device (``kind="recording"``)."""

    __tablename__ = "runs"
    id: Mapped[int] = mapped_column(primary_key=True)
    device_id: Mapped[int | None] = mapped_column(ForeignKey("devices.id", ondelete="SET NULL"), index=True)
    kind: Mapped[str] = mapped_column(String(20))
    state: Mapped[str] = mapped_column(String(20))  # recording | done | failed | interrupted
    path: Mapped[str] = mapped_column(String(500))  # relative to DATA_DIR/runs
    filename: Mapped[str | None] = mapped_column(String(300))
    format: Mapped[str | None] = mapped_column(String(40))
    size_bytes: Mapped[int | None] = mapped_column(BigInteger)
    samples: Mapped[int | None]
    rate_hz: Mapped[float | None] = mapped_column(Float)
    duration_s: Mapped[float | None] = mapped_column(Float)
    requested_duration_s: Mapped[float | None] = mapped_column(Float)
    channels: Mapped[list[Any] | None]
    counters: Mapped[dict[str, Any] | None]
    # the reader's options the file was uploaded with (units, columns, ...): every analysis of the
    # run reads it with them, as the upload's own check did
    read_options: Mapped[dict[str, Any] | None]
    error: Mapped[str | None] = mapped_column(Text)
    analyse: Mapped[bool] = mapped_column(Boolean, default=False)  # queue an analysis when it ends
    # the options of that analysis, for a run that ends in another process (an agent's, issue #20)
    analysis_options: Mapped[dict[str, Any] | None]
    schedule_run_id: Mapped[int | None] = mapped_column(ForeignKey("schedule_runs.id", ondelete="SET NULL"))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    started_at: Mapped[dt.datetime | None]
    stopped_at: Mapped[dt.datetime | None]
    # the stop rule of a recording (terms -> target rel, channels, min_duration_s), why it ended,
    # and for target_reached the rel values at the stop (issue #18)
    stop_when: Mapped[dict[str, Any] | None]
    stop_reason: Mapped[str | None] = mapped_column(String(20))
    stop_rel: Mapped[dict[str, Any] | None]

    device: Mapped[Device | None] = relationship(lazy="joined")


class Analysis(Base):
    """An analysis job and its result (the ``imunoise.analysis/1`` JSON, stored as text)."""

    __tablename__ = "analyses"
    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("runs.id", ondelete="CASCADE"), index=True)
    state: Mapped[str] = mapped_column(String(10), index=True)  # queued | running | done | failed
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str | None] = mapped_column(Text)
    error: Mapped[str | None] = mapped_column(Text)
    options: Mapped[dict[str, Any] | None]
    result: Mapped[str | None] = mapped_column(Text)
    report: Mapped[str | None] = mapped_column(String(500))  # file name under DATA_DIR/reports
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    worker: Mapped[str | None] = mapped_column(String(200))
    heartbeat_at: Mapped[dt.datetime | None]
    schedule_run_id: Mapped[int | None] = mapped_column(ForeignKey("schedule_runs.id", ondelete="SET NULL"))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    started_at: Mapped[dt.datetime | None]
    finished_at: Mapped[dt.datetime | None]

    run: Mapped[Run] = relationship(lazy="joined")


class Schedule(Base):
    """A recurring characterisation: record ``duration_s`` from a device, then analyse it.
    The trigger itself (with its next fire time) persists in APScheduler's job store."""

    __tablename__ = "schedules"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    device_id: Mapped[int] = mapped_column(ForeignKey("devices.id", ondelete="CASCADE"), index=True)
    cron: Mapped[str] = mapped_column(String(100))
    timezone: Mapped[str | None] = mapped_column(String(64))
    duration_s: Mapped[float] = mapped_column(Float)
    analyse: Mapped[bool] = mapped_column(Boolean, default=True)
    enabled: Mapped[bool] = mapped_column(Boolean, default=True)
    options: Mapped[dict[str, Any] | None]
    stop_when: Mapped[dict[str, Any] | None]  # each run's stop rule (issue #18)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


class ScheduleRun(Base):
    """One firing of a schedule: what ran and how it ended."""

    __tablename__ = "schedule_runs"
    id: Mapped[int] = mapped_column(primary_key=True)
    schedule_id: Mapped[int] = mapped_column(ForeignKey("schedules.id", ondelete="CASCADE"), index=True)
    state: Mapped[str] = mapped_column(String(20))  # recording | analysing | done | failed
    fired_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    finished_at: Mapped[dt.datetime | None]
    # plain ids, not foreign keys: runs and analyses point here, and history outlives deletions
    run_id: Mapped[int | None]
    analysis_id: Mapped[int | None]
    error: Mapped[str | None] = mapped_column(Text)


class Baseline(Base):
    """A device's reference analysis and the thresholds a new analysis is judged by."""

    __tablename__ = "baselines"
    id: Mapped[int] = mapped_column(primary_key=True)
    device_id: Mapped[int] = mapped_column(ForeignKey("devices.id", ondelete="CASCADE"), unique=True)
    analysis_id: Mapped[int] = mapped_column(ForeignKey("analyses.id", ondelete="CASCADE"))
    thresholds: Mapped[dict[str, Any]]
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
