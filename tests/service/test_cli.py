"""`imunoise token`, `serve`, `worker` and `demo` as a user runs them."""

from __future__ import annotations

import os
import socket
import subprocess

import pytest

from tests.service.conftest import BIN, free_port, has_pipeline, imunoise


@pytest.fixture
def env(tmp_path):
    e = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    e["IMUNOISE_DATA_DIR"] = str(tmp_path / "data")
    return e


def test_token_create_and_list(env):
    p = imunoise("token", "create", "--name", "robot", "--read-only", env=env)
    tok = p.stdout.strip().splitlines()[-1]
    assert tok.startswith("imn_") and len(tok) > 40 and "read token" in p.stderr
    listing = imunoise("token", "list", env=env).stdout
    assert "robot" in listing and "read" in listing and tok not in listing and tok[:10] in listing
    # revoking is exercised against a live server in test_api.test_revoked_token_is_refused


def test_token_errors_are_one_line(env):
    p = imunoise("token", "create", "--name", "   ", env=env, check=False)
    assert p.returncode == 2 and "name" in p.stderr and "Traceback" not in p.stderr
    assert p.stderr.startswith("imunoise: error:") and len(p.stderr.strip().splitlines()) == 1
    for bad in ("no-such-name", "99999999999999999999"):  # a number past the 32-bit ids is a name
        p = imunoise("token", "revoke", bad, env=env, check=False)
        assert p.returncode == 2 and p.stderr == f"imunoise: error: no active token {bad!r}\n", p.stderr


def test_worker_without_broker_says_why(env):
    p = imunoise("worker", env=env, check=False)
    assert p.returncode == 2 and "IMUNOISE_BROKER_URL" in p.stderr and "Traceback" not in p.stderr


def test_serve_on_a_busy_port_says_so(env):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        p = imunoise("serve", "--port", str(port), env=env, check=False, timeout=60)
    assert p.returncode == 2 and f"cannot listen on 127.0.0.1:{port}" in p.stderr and "Traceback" not in p.stderr


def test_bad_database_url_is_one_line(env):
    env["IMUNOISE_DATABASE_URL"] = "postgresql://nobody@127.0.0.1:1/none"
    p = imunoise("token", "create", "--name", "x", env=env, check=False)
    assert p.returncode != 0 and "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_demo_shows_a_device_a_run_and_its_analysis(tmp_path):
    """`make run` in short: the service, a simulated IMU (or an upload), a run, its analysis."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    port = free_port()
    p = subprocess.run([str(BIN), "demo", "--port", str(port), "--minutes", "2", "--speed", "40", "--exit"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=150)
    out = p.stdout
    assert f"service up at http://127.0.0.1:{port}/" in out, out + p.stderr
    assert "device 1" in out and "run 1" in out, out
    assert (tmp_path / "data" / "imunoise.db").exists()  # SQLite in ./data
    if has_pipeline():
        assert p.returncode == 0 and "/api/v1/analyses/1/report" in out, out + p.stderr
        assert (tmp_path / "data" / "reports" / "analysis-1.html").exists()
    else:
        assert p.returncode == 1 and "analysis engine not available" in out


@pytest.mark.parametrize("port", ["99999", "65536", "-1", "0"])
def test_serve_on_no_port_number_says_so(env, port):
    """A port outside 1..65535 passed the port check (getaddrinfo wraps it) and uvicorn's bind
    then printed a traceback ('OverflowError: bind(): port must be 0-65535')."""
    for cmd in ("serve", "demo"):
        p = imunoise(cmd, "--port", port, env=env, check=False, timeout=60)
        assert p.returncode == 2, (cmd, p.returncode, p.stderr[-500:])
        assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr[-800:]
        assert f"cannot listen on 127.0.0.1:{port}: not a port number (1 to 65535)" in p.stderr, p.stderr
