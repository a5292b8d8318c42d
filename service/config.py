"""The one settings object of imunoise: every ``IMUNOISE_*`` environment variable is read here.

``analysis`` and ``acquisition`` never read the environment; the service and the command line
take their configuration from :data:`settings` (pydantic-settings, prefix ``IMUNOISE_``,
case-insensitive). Each field's docstring is what ``docs/service.md`` lists.

Example::

    IMUNOISE_DATA_DIR=/srv/imunoise IMUNOISE_DATABASE_URL=postgresql://lab@db/imunoise imunoise serve
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

GiB = 1024**3


class Settings(BaseSettings):
    """Service configuration; one instance, :data:`settings`, built from the environment."""

    model_config = SettingsConfigDict(env_prefix="IMUNOISE_", extra="ignore", case_sensitive=False)

    data_dir: Path = Field(Path("./data"), description="Recordings, reports and the SQLite database live here.")
    database_url: str | None = Field(
        None, description="SQLAlchemy URL; default sqlite:///DATA_DIR/imunoise.db. postgresql://... uses psycopg 3."
    )
    broker_url: str | None = Field(
        None, description="redis://host:port/db: analyses run in separate `imunoise worker` processes (RQ)."
    )
    queue: str = Field("imunoise", description="RQ queue name (one per lab; tests use a unique one).")
    auth: Literal["writes", "all"] = Field("writes", description="'writes': tokens for writes only; 'all': reads too.")
    max_upload_bytes: int = Field(16 * GiB, gt=0, description="Largest accepted upload (413 above).")
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="Comma-separated origins allowed by CORS; empty (default) = CORS off."
    )
    serial_ports: Annotated[list[str], NoDecode] = Field(
        default_factory=lambda: ["/dev/*"],
        description="Comma-separated glob patterns a device's port must match (default /dev/*).",
    )
    host: str = Field("127.0.0.1", description="Default bind address of `imunoise serve`.")
    port: int = Field(8000, ge=1, le=65535, description="Default port of `imunoise serve`.")
    workers: int = Field(1, ge=0, description="Embedded analysis processes (no broker); 0 = none in this process.")
    job_heartbeat_s: float = Field(5.0, gt=0, description="A running job refreshes its heartbeat this often.")
    job_stale_s: float = Field(60.0, gt=0, description="A running job whose heartbeat is older is taken as lost.")
    job_max_attempts: int = Field(2, ge=1, description="A lost job is queued again until it has run this often.")
    job_timeout_s: int = Field(24 * 3600, gt=0, description="Hard limit of one analysis in an RQ worker.")
    worker_nice: int = Field(10, ge=0, le=19, description="Niceness added to analysis processes (embedded and "
                                                          "`imunoise worker`): the API and the recorders keep their "
                                                          "latency while a long analysis takes the cores; 0 = none.")
    live_interval_s: float = Field(60.0, gt=0, le=3600, description="A recording's live analysis (GET "
                                   "/api/v1/runs/{id}/live, stop rules) is refreshed this often, in s.")
    memory_limit: str | None = Field(None, description="Memory one analysis may take (e.g. 4G; default half the "
                                     "memory available when it starts): a longer Parquet, .npy or imunoise CSV "
                                     "recording is analysed in blocks, in bounded memory (also `imunoise analyze`'s "
                                     "default for --memory-limit).")
    scheduler: bool = Field(True, description="Run the schedules (APScheduler) in this service process.")
    timezone: str | None = Field(None, description="Time zone of schedules (IANA name); default: the machine's.")
    log_level: str = Field("info", description="uvicorn / service log level.")

    @field_validator("cors_origins", "serial_ports", mode="before")
    @classmethod
    def _split_origins(cls, v):
        if isinstance(v, str):
            return [o.strip() for o in v.split(",") if o.strip()]
        return v

    @field_validator("database_url", "broker_url", mode="before")
    @classmethod
    def _empty_is_none(cls, v):
        return None if isinstance(v, str) and not v.strip() else v

    # -- derived -------------------------------------------------------------------------------
    @property
    def db_url(self) -> str:
        """The SQLAlchemy URL actually used: SQLite under DATA_DIR unless DATABASE_URL is set;
        ``postgresql://`` and ``postgres://`` are rewritten to the psycopg 3 driver."""
        url = self.database_url or f"sqlite:///{(self.data_dir / 'imunoise.db').resolve()}"
        for prefix in ("postgresql://", "postgres://"):
            if url.startswith(prefix):
                url = "postgresql+psycopg://" + url[len(prefix):]
        return url

    @property
    def runs_dir(self) -> Path:
        return self.data_dir.resolve() / "runs"

    @property
    def reports_dir(self) -> Path:
        return self.data_dir.resolve() / "reports"

    @property
    def tmp_dir(self) -> Path:
        return self.data_dir.resolve() / "tmp"


settings = Settings()
