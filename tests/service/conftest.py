"""Real services for the service tests: `imunoise serve` under uvicorn on a free port, over SQLite
(a file under tmp_path) or PostgreSQL (127.0.0.1:5432, a schema of its own per server, dropped
afterwards, so parallel runs and the outside checks never collide), Redis at 127.0.0.1:6379 with
a unique queue name per test run."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import httpx
import numpy as np
import pytest

BIN = Path(sys.executable).with_name("imunoise")
PG = "postgresql://postgres@127.0.0.1:5432/test"
REDIS = "redis://127.0.0.1:6379/0"
RUN_ID = uuid.uuid4().hex[:10]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def pg_available() -> bool:
    try:
        import psycopg

        with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", connect_timeout=3):
            return True
    except Exception:
        return False


def redis_available() -> bool:
    try:
        import redis

        return bool(redis.Redis.from_url(REDIS, socket_timeout=2).ping())
    except Exception:
        return False


@contextlib.contextmanager
def pg_schema():
    """A fresh PostgreSQL schema; yields the database URL that uses it."""
    import psycopg

    name = f"imunoise_t_{uuid.uuid4().hex[:12]}"
    with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", autocommit=True) as c:
        c.execute(f'CREATE SCHEMA "{name}"')
    try:
        yield f"{PG}?options=-csearch_path%3D{name}"
    finally:
        with psycopg.connect("host=127.0.0.1 port=5432 user=postgres dbname=test", autocommit=True) as c:
            c.execute(f'DROP SCHEMA IF EXISTS "{name}" CASCADE')


@contextlib.contextmanager
def database(kind: str, tmp: Path):
    if kind == "sqlite":
        yield None  # the default: DATA_DIR/imunoise.db
    else:
        if not pg_available():
            pytest.skip("PostgreSQL not reachable at 127.0.0.1:5432")
        with pg_schema() as url:
            yield url


def imunoise(*args: str, env: dict, timeout: float = 60, check: bool = True) -> subprocess.CompletedProcess:
    p = subprocess.run([str(BIN), *args], env=env, capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"imunoise {' '.join(args)} -> {p.returncode}: {p.stderr[-2000:]}")
    return p


class Server:
    """`imunoise serve` in its own process group."""

    def __init__(self, data_dir: Path, db_url: str | None = None, **env: str):
        self.data_dir = Path(data_dir)
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
        self.env.update(IMUNOISE_DATA_DIR=str(self.data_dir), IMUNOISE_LOG_LEVEL="warning")
        if db_url:
            self.env["IMUNOISE_DATABASE_URL"] = db_url
        self.env.update({f"IMUNOISE_{k.upper()}": str(v) for k, v in env.items()})
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.token = self.new_token("tests")

    def new_token(self, name: str, *extra: str, agent: str | None = None, expires_at=None) -> str:
        """A token made in this process (as `imunoise token create` makes it, without its start-up
        time; test_cli runs the command itself)."""
        from sqlalchemy.orm import Session

        from imunoise.service import db
        from imunoise.service.security import create_token

        url = self.env.get("IMUNOISE_DATABASE_URL") or f"sqlite:///{(self.data_dir / 'imunoise.db').resolve()}"
        eng = db.make_engine(url.replace("postgresql://", "postgresql+psycopg://"))
        try:
            db.upgrade(eng)
            with Session(eng) as s:
                _, raw = create_token(s, name, "read" if "--read-only" in extra else "write", agent=agent,
                                      expires_at=expires_at)
                s.commit()
        finally:
            eng.dispose()
        return raw

    @property
    def auth(self) -> dict:
        return {"Authorization": f"Bearer {self.token}"}

    def start(self) -> Server:
        self.log = open(self.data_dir / f"serve-{self.port}.log", "ab")
        self.proc = subprocess.Popen([str(BIN), "serve", "--host", "127.0.0.1", "--port", str(self.port)], env=self.env,
                                     stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     start_new_session=True)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 40:
            if self.proc.poll() is not None:
                raise AssertionError(f"serve exited {self.proc.returncode}: {self.tail()}")
            try:
                if httpx.get(self.url + "/api/v1/health", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise AssertionError(f"serve not healthy after 40 s: {self.tail()}")

    def tail(self, n: int = 3000) -> str:
        try:
            return (self.data_dir / f"serve-{self.port}.log").read_text(errors="replace")[-n:]
        except OSError:
            return ""

    def stop(self, sig: int = signal.SIGTERM) -> None:
        if self.proc is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, sig)
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5)
        self.proc = None
        self.log.close()

    def client(self, **kw) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=kw.pop("timeout", 60), **kw)


@contextlib.contextmanager
def serving(tmp: Path, kind: str, **env):
    with database(kind, tmp) as url:
        srv = Server(tmp / "data", url, **env).start()
        try:
            yield srv
        finally:
            srv.stop()


def wait_for(pred, timeout: float, step: float = 0.2, what: str = "condition"):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def wait_analysis(c: httpx.Client, aid, timeout: float = 90) -> dict:
    out = {}

    def finished():
        out.update(c.get(f"/api/v1/analyses/{aid}").json())
        return out.get("state") in ("done", "failed")

    wait_for(finished, timeout, 0.25, f"analysis {aid} to finish (last: {out.get('state')})")
    return out


def write_csv(path: Path, minutes: float = 2.0, rate: float = 100.0, seed: int = 1,
              N: float = 3e-4, K: float = 3e-6) -> Path:
    """An imunoise CSV of a static IMU: white noise N and rate random walk K on every gyro
    (rad/s/sqrt(Hz), rad/s^2/sqrt(Hz)), 10x on the accelerometers, gravity on z."""
    n = int(minutes * 60 * rate)
    rng = np.random.default_rng(seed)
    cols = [np.arange(n) / rate]
    for i, ch in enumerate(("gx", "gy", "gz", "ax", "ay", "az")):
        f = 1.0 if ch[0] == "g" else 10.0
        bias = 9.80665 if ch == "az" else 0.001 * (i + 1)
        cols.append(bias + f * N * np.sqrt(rate) * rng.standard_normal(n)
                    + np.cumsum(f * K / np.sqrt(rate) * rng.standard_normal(n)))
    np.savetxt(path, np.column_stack(cols), delimiter=",", header="t,gx,gy,gz,ax,ay,az", comments="", fmt="%.10g")
    return path


def has_pipeline() -> bool:
    from imunoise.service.engine import available

    return available()["pipeline"]


def has_acquisition() -> bool:
    from imunoise.service.engine import available

    return available()["acquisition"]


@pytest.fixture(scope="session")
def csv_small(tmp_path_factory) -> Path:
    return write_csv(tmp_path_factory.mktemp("rec") / "static.csv", minutes=10, rate=100)


#: upload limit of the shared servers (bytes): small, so the 413 test is quick
SHARED_LIMIT = 6_000_000


@pytest.fixture(scope="session", params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def shared_srv(request, tmp_path_factory):
    """One server per database for the API and schemathesis tests (a server start costs seconds)."""
    with serving(tmp_path_factory.mktemp(f"shared-{request.param}"), request.param, max_upload_bytes=SHARED_LIMIT) as s:
        yield s


@pytest.fixture(scope="module")
def srv(shared_srv):
    """The shared server of the module's database (a module may define its own ``srv``)."""
    return shared_srv


@pytest.fixture(scope="module")
def c(srv):
    """An HTTP client of ``srv``, one per module."""
    with srv.client() as client:
        yield client
