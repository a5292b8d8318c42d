"""Remote acquisition agents (issue #20), with real parts: `imunoise serve`, `imunoise agent`, a
simulated IMU on a pseudo-terminal, and a TCP proxy between them that the test cuts and restores.

The agent records next to the IMU into its spool and uploads the run's data files as they close;
a cut link holds the uploads back (recording goes on), and once it is restored the run on the
service holds every sample the agent recorded: its files are the agent's, byte for byte, and the
analysis of the two is the same. Then the protocol's own promises: the same data file twice is
taken once, other content under a number already taken is refused (409); an agent's token
reaches only its own agent's devices and runs (403), a revoked one nothing (401).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import socket
import subprocess
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.acquisition.conftest import SimThread
from tests.service.conftest import BIN, Server, free_port, has_acquisition, has_pipeline, wait_for

pytestmark = pytest.mark.skipif(not (has_acquisition() and has_pipeline()), reason="needs acquisition and analysis")
RATE = 200.0


class Proxy:
    """A TCP proxy on loopback that can be cut (every connection closed, new ones refused at once)
    and restored."""

    def __init__(self, target_port: int):
        self.target = ("127.0.0.1", target_port)
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(64)
        self.port = self.sock.getsockname()[1]
        self.down = False
        self.conns: list[socket.socket] = []
        self.lock = threading.Lock()
        self.closed = False
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while not self.closed:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            if self.down:
                c.close()
                continue
            try:
                u = socket.create_connection(self.target, timeout=5)
            except OSError:
                c.close()
                continue
            with self.lock:
                self.conns += [c, u]
            for a, b in ((c, u), (u, c)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    @staticmethod
    def _pipe(a, b):
        try:
            while True:
                data = a.recv(65536)
                if not data:
                    break
                b.sendall(data)
        except OSError:
            pass
        finally:
            for s in (a, b):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def cut(self):
        self.down = True
        with self.lock:
            for s in self.conns:
                try:
                    s.shutdown(socket.SHUT_RDWR)
                    s.close()
                except OSError:
                    pass
            self.conns = []

    def restore(self):
        self.down = False

    def close(self):
        self.closed = True
        self.cut()
        self.sock.close()


@pytest.fixture()
def lab(tmp_path):
    # the agent's port is a pseudo-terminal link in the test's directory (on the agent's host)
    srv = Server(tmp_path / "data", None, live_interval_s="3600", serial_ports="/dev/*,/tmp/*").start()
    proxy = Proxy(srv.port)
    try:
        yield srv, proxy
    finally:
        proxy.close()
        srv.stop()


def _agent(srv, proxy, tmp_path, token, link, *extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    log = open(tmp_path / "agent.log", "ab")
    p = subprocess.Popen([str(BIN), "agent", "--server", f"http://127.0.0.1:{proxy.port}", "--token", token,
                          "--name", "lab2", "--spool", str(tmp_path / "spool"), "--port", str(link),
                          "--protocol", "vectornav", "--baud", "115200", "--device-name", "lab2-imu",
                          "--heartbeat", "1", *extra], env=env, stdout=log, stderr=subprocess.STDOUT,
                         stdin=subprocess.DEVNULL, start_new_session=True)
    return p, log


def _stop(p):
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGTERM)
        try:
            p.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(5)


@contextlib.contextmanager
def _agent_recording(srv, proxy, tmp_path, *extra, sim_s: float = 120.0):
    """A simulated IMU on a pty and `imunoise agent` on it, through the proxy, with an agent token
    of lab2's: ``(client, agent process, token, link, simulator)``; both stopped at the end."""
    token = srv.new_token("lab2", agent="lab2")
    link = tmp_path / "imu0"
    sim = SimThread(protocol="vectornav", rate_hz=RATE, duration_s=sim_s, link=str(link), wait_for_reader=True)
    sim.start()
    agent, log = _agent(srv, proxy, tmp_path, token, link, *extra)
    try:
        yield srv.client(headers=srv.auth), agent, token, link, sim
    finally:
        _stop(agent)
        log.close()
        sim.stop()


def test_a_cut_link_loses_nothing_and_the_run_equals_the_agents_own(lab, tmp_path):
    from imunoise.analysis import io
    from imunoise.analysis.pipeline import analyze_path

    srv, proxy = lab
    with _agent_recording(srv, proxy, tmp_path, "--keep") as (c, agent, token, link, sim):
        def device():
            devs = [d for d in c.get("/api/v1/devices").json() if d.get("agent") == "lab2"]
            return devs[0] if devs else None

        assert wait_for(lambda: device() is not None and device()["status"]["agent_online"], 30, what="registered")
        dev = device()
        assert dev["name"] == "lab2-imu" and dev["host"] == socket.gethostname()
        r = c.post("/api/v1/runs", json={"device_id": dev["id"], "duration_s": 60})
        assert r.status_code == 201, r.text
        run = r.json()
        assert run["state"] == "pending"
        assert wait_for(lambda: c.get(f"/api/v1/runs/{run['id']}").json()["state"] == "recording", 20, what="started")
        time.sleep(20)
        proxy.cut()  # 20 s without a link in the middle of a 60 s run (the case)
        time.sleep(20)
        st = c.get(f"/api/v1/devices/{dev['id']}").json()["status"]
        assert st["agent_online"] is False and st["recording"] is True
        proxy.restore()
        assert wait_for(lambda: c.get(f"/api/v1/runs/{run['id']}").json()["state"] == "done", 60, what="done")
        out = c.get(f"/api/v1/runs/{run['id']}").json()
        assert wait_for(lambda: c.get(f"/api/v1/devices/{dev['id']}").json()["status"]["spool_bytes"] == 0, 10,
                        what="the agent's next heartbeat")
        st = c.get(f"/api/v1/devices/{dev['id']}").json()["status"]
        assert st["agent_online"] is True and st["segments_pending"] == 0 and st["recording"] is False
    assert out["counters"]["segments_received"] == out["counters"]["segments_total"] >= 2
    assert "upload_retries" in out["counters"]
    assert "service unreachable" in (tmp_path / "agent.log").read_text()  # the cut was felt
    assert out["counters"]["frames_ok"] > 0 and "reconnects" in out["counters"]
    spool = tmp_path / "spool" / f"run-{run['id']}"
    mine = io.read(spool)
    runs_dir = srv.data_dir / "runs"
    theirs_dir = next(d for d in runs_dir.iterdir() if d.is_dir() and (d / "data").is_dir() and
                      {p.name for p in (d / "data").glob("*.parquet")} ==
                      {p.name for p in (spool / "data").glob("*.parquet")})
    for f in (spool / "data").glob("*.parquet"):
        assert hashlib.sha256(f.read_bytes()).digest() == hashlib.sha256((theirs_dir / "data" / f.name).read_bytes()).digest()
    theirs = io.read(theirs_dir)
    assert out["samples"] == len(mine) == len(theirs) > 58 * RATE
    np.testing.assert_array_equal(theirs.data, mine.data)
    a, b = analyze_path(str(spool)), analyze_path(str(theirs_dir))
    for ch in a["channels"]:
        assert a["channels"][ch]["adev"] == b["channels"][ch]["adev"]


def test_segments_are_idempotent_and_tokens_are_scoped(lab, tmp_path):
    srv, _ = lab
    agent_tok = srv.new_token("lab2", agent="lab2")
    other_tok = srv.new_token("lab3", agent="lab3")
    c = srv.client()
    A = {"Authorization": f"Bearer {agent_tok}"}
    O = {"Authorization": f"Bearer {other_tok}"}
    body = {"host": "pi-7", "devices": [{"name": "lab2-a", "port": "/dev/ttyUSB0", "protocol": "vectornav",
                                         "baud": 921600, "rate_hz": 200}]}
    r = c.put("/api/v1/agents/lab2", json=body, headers=A)
    assert r.status_code == 200, r.text
    dev_id = r.json()["devices"][0]["id"]
    again = c.put("/api/v1/agents/lab2", json=body, headers=A)  # idempotent by agent and device name
    assert again.status_code == 200 and again.json()["devices"][0]["id"] == dev_id
    assert len([d for d in c.get("/api/v1/devices").json() if d["name"] == "lab2-a"]) == 1
    # another agent's token: 403 on lab2's registration, its heartbeat and its device's name
    assert c.put("/api/v1/agents/lab2", json=body, headers=O).status_code == 403
    assert c.post("/api/v1/agents/lab2/heartbeat", json={}, headers=O).status_code == 403
    assert c.put("/api/v1/agents/lab3", json=body, headers=O).status_code == 409  # the name is lab2's device's
    # an agent token on the lab's own routes: 403
    r = c.post("/api/v1/devices", json={"name": "x", "port": "/dev/ttyS0", "protocol": "csv"}, headers=A)
    assert r.status_code == 403 and "agent" in r.json()["detail"]
    # a run on lab2's device waits for the agent; its heartbeat answers the command
    r = c.post("/api/v1/runs", json={"device_id": dev_id, "duration_s": 5}, headers=srv.auth)
    assert r.status_code == 201 and r.json()["state"] == "pending"
    rid = r.json()["id"]
    cmds = c.post("/api/v1/agents/lab2/heartbeat", json={"spool_bytes": 10, "segments_pending": 1}, headers=A).json()
    assert cmds["commands"] == [{"action": "start", "run_id": rid, "device_id": dev_id, "device": "lab2-a",
                                 "duration_s": 5.0}]
    st = c.get(f"/api/v1/devices/{dev_id}").json()
    assert st["agent"] == "lab2" and st["host"] == "pi-7" and st["status"]["agent_online"] is True
    assert st["status"]["spool_bytes"] == 10 and st["status"]["segments_pending"] == 1
    # segments: new 201, the same again 200 (no second copy), other content under the number 409
    data = b"PAR1" + os.urandom(1000)
    h = {"X-Content-SHA256": hashlib.sha256(data).hexdigest(), "X-Segment-Name": "0000000000-0000000033.parquet"}
    url = f"/api/v1/runs/{rid}/segments/0"
    r = c.put(url, content=data, headers={**A, **h})
    assert r.status_code == 201 and r.json()["duplicate"] is False and r.json()["segments_received"] == 1
    r = c.put(url, content=data, headers={**A, **h})
    assert r.status_code == 200 and r.json()["duplicate"] is True and r.json()["segments_received"] == 1
    other = data + b"x"
    r = c.put(url, content=other, headers={**A, **h, "X-Content-SHA256": hashlib.sha256(other).hexdigest()})
    assert r.status_code == 409 and "other content" in r.json()["detail"]
    r = c.put(url, content=data, headers={**A, **h, "X-Content-SHA256": "0" * 64})  # damaged on the way
    assert r.status_code == 422
    assert c.put(url, content=data, headers={**O, **h}).status_code == 403  # not lab3's run
    assert c.get(f"/api/v1/runs/{rid}").json()["state"] == "recording"  # data arrived: it started
    # complete with two segments announced, one received: uploading, with the count pending
    r = c.post(f"/api/v1/runs/{rid}/complete", json={"segments": 2, "counters": {"frames_ok": 3}}, headers=A)
    assert r.status_code == 200 and r.json()["state"] == "uploading"
    cnt = r.json()["counters"]
    assert (cnt["segments_received"], cnt["segments_total"], cnt["segments_pending"], cnt["frames_ok"]) == (1, 2, 1, 3)
    # a revoked token: 401; an expired one too
    subprocess.run([str(BIN), "token", "revoke", "lab3"], env={**srv.env}, check=True, capture_output=True)
    assert c.post("/api/v1/agents/lab3/heartbeat", json={}, headers=O).status_code == 401
    import datetime as dt

    old = srv.new_token("lab2-old", agent="lab2", expires_at=dt.datetime.now(dt.timezone.utc) - dt.timedelta(seconds=1))
    r = c.post("/api/v1/agents/lab2/heartbeat", json={}, headers={"Authorization": f"Bearer {old}"})
    assert r.status_code == 401 and "expired" in r.json()["detail"]
    soon = srv.new_token("lab2-new", agent="lab2", expires_at=dt.datetime.now(dt.timezone.utc) + dt.timedelta(days=1))
    assert c.post("/api/v1/agents/lab2/heartbeat", json={}, headers={"Authorization": f"Bearer {soon}"}).status_code == 200


def test_token_create_agent_and_serve_https(tmp_path):
    """`imunoise token create --agent` makes an agent's token; `imunoise serve --ssl-*` serves HTTPS,
    which a client verifies with the CA made here (and refuses without it)."""
    _make_ca_and_cert(tmp_path)
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    env.update(IMUNOISE_DATA_DIR=str(tmp_path / "data"), IMUNOISE_LOG_LEVEL="warning")
    out = subprocess.run([str(BIN), "token", "create", "--name", "pi", "--agent", "pi"], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "agent 'pi'" in out.stderr and out.stdout.strip().splitlines()[-1].startswith("imn_")
    port = free_port()
    p = subprocess.Popen([str(BIN), "serve", "--host", "127.0.0.1", "--port", str(port), "--ssl-certfile",
                          str(tmp_path / "cert.pem"), "--ssl-keyfile", str(tmp_path / "key.pem")], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        url = f"https://localhost:{port}/api/v1/health"
        assert wait_for(lambda: _ok(url, str(tmp_path / "ca.pem")), 40, what="https")
        with pytest.raises(httpx.ConnectError):  # not in the system's store
            httpx.get(url, timeout=5)
        # the agent over HTTPS: with --ca it registers; without, it cannot verify the server
        tok = out.stdout.strip().splitlines()[-1]
        base = [str(BIN), "agent", "--server", f"https://localhost:{port}", "--token", tok, "--name", "pi", "--spool",
                str(tmp_path / "spool"), "--port", "/dev/ttyUSB9", "--protocol", "mip", "--device-name", "pi-imu"]
        ag = subprocess.Popen([*base, "--ca", str(tmp_path / "ca.pem")], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            import ssl

            ctx = ssl.create_default_context(cafile=str(tmp_path / "ca.pem"))
            assert wait_for(lambda: any(d["name"] == "pi-imu" and d["agent"] == "pi" for d in httpx.get(
                f"https://localhost:{port}/api/v1/devices", verify=ctx, timeout=5).json()), 30, what="registered")
        finally:
            os.killpg(ag.pid, signal.SIGTERM)
            ag.wait(20)
        ag = subprocess.Popen([*base, "--device-name", "pi-imu"], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            time.sleep(3)
        finally:
            os.killpg(ag.pid, signal.SIGTERM)
            _, err = ag.communicate(timeout=20)
        assert "CERTIFICATE_VERIFY_FAILED" in err or "certificate verify failed" in err, err[-500:]
    finally:
        os.killpg(p.pid, signal.SIGTERM)
        p.wait(20)
    bad = subprocess.run([str(BIN), "serve", "--ssl-certfile", str(tmp_path / "cert.pem")], env=env,
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode != 0 and "both --ssl-certfile and --ssl-keyfile" in bad.stderr and "Traceback" not in bad.stderr


def _make_ca_and_cert(d: Path) -> None:
    """A CA and a certificate for localhost signed by it (openssl, as a lab would make them)."""
    def ossl(*args):
        subprocess.run(["openssl", *args], check=True, capture_output=True, timeout=60)

    ossl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-days", "1",
         "-subj", "/CN=imunoise test CA", "-keyout", str(d / "ca-key.pem"), "-out", str(d / "ca.pem"))
    ossl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes", "-subj", "/CN=localhost",
         "-keyout", str(d / "key.pem"), "-out", str(d / "cert.csr"))
    (d / "ext.cnf").write_text("subjectAltName=DNS:localhost\nbasicConstraints=CA:FALSE\n")
    ossl("x509", "-req", "-in", str(d / "cert.csr"), "-CA", str(d / "ca.pem"), "-CAkey", str(d / "ca-key.pem"),
         "-CAcreateserial", "-days", "1", "-extfile", str(d / "ext.cnf"), "-out", str(d / "cert.pem"))


def _ok(url, ca):
    try:
        import ssl

        return httpx.get(url, verify=ssl.create_default_context(cafile=ca), timeout=3).status_code == 200
    except httpx.HTTPError:
        return False


def _registered(c, timeout=30):
    def device():
        devs = [d for d in c.get("/api/v1/devices").json() if d.get("agent") == "lab2"]
        return devs[0] if devs and devs[0]["status"]["agent_online"] else None

    return wait_for(device, timeout, what="the agent's registration")


def _start_run(c, dev, duration_s):
    r = c.post("/api/v1/runs", json={"device_id": dev["id"], "duration_s": duration_s})
    assert r.status_code == 201, r.text
    rid = r.json()["id"]
    wait_for(lambda: c.get(f"/api/v1/runs/{rid}").json()["state"] == "recording", 20, what="recording")
    return rid


def test_kill_9_of_the_agent_loses_at_most_a_second_and_the_restart_delivers_the_rest(lab, tmp_path):
    srv, proxy = lab
    with _agent_recording(srv, proxy, tmp_path) as (c, agent, token, link, sim):
        dev = _registered(c)
        rid = _start_run(c, dev, 60)
        time.sleep(6)
        sent = sim.sim.stats()["sent"]
        os.killpg(agent.pid, signal.SIGKILL)
        agent.wait(10)
        agent2, log2 = _agent(srv, proxy, tmp_path, token, link)  # the same spool
        try:
            wait_for(lambda: c.get(f"/api/v1/runs/{rid}").json()["state"] not in ("recording", "uploading"), 60,
                     what="the interrupted run delivered")
        finally:
            _stop(agent2)
            log2.close()
    run = c.get(f"/api/v1/runs/{rid}").json()
    assert run["state"] == "interrupted", run
    # confirmed and done: the spool lets its files go (no --keep)
    assert not list((tmp_path / "spool" / f"run-{rid}" / "data").glob("*.parquet"))
    lost = sent - run["samples"]
    assert -RATE <= lost <= RATE * 1.0 + 20, f"kill -9 lost {lost} samples ({lost / RATE:.2f} s)"
    assert "interrupted by the agent's own end" in (tmp_path / "agent.log").read_text()


def test_a_service_killed_mid_run_loses_nothing(lab, tmp_path):
    from imunoise.analysis import io

    srv, proxy = lab
    with _agent_recording(srv, proxy, tmp_path, "--keep") as (c, agent, token, link, sim):
        dev = _registered(c)
        rid = _start_run(c, dev, 24)
        time.sleep(6)
        srv.stop(signal.SIGKILL)
        time.sleep(8)
        srv.start()  # the same database and data directory; the agent's run is not 'interrupted' by it
        c = srv.client(headers=srv.auth)
        assert c.get(f"/api/v1/runs/{rid}").json()["state"] == "recording"
        wait_for(lambda: c.get(f"/api/v1/runs/{rid}").json()["state"] == "done", 60, what="done")
    run = c.get(f"/api/v1/runs/{rid}").json()
    mine = io.read(tmp_path / "spool" / f"run-{rid}")
    assert run["samples"] == len(mine) > 22 * RATE


def test_a_full_spool_stops_the_recording_and_says_why(lab, tmp_path):
    srv, proxy = lab
    with _agent_recording(srv, proxy, tmp_path, "--spool-max", "200k") as (c, agent, token, link, sim):
        dev = _registered(c)
        rid = _start_run(c, dev, 60)
        proxy.cut()  # nothing confirmed: the spool fills
        wait_for(lambda: "spool_full" in (tmp_path / "agent.log").read_text(), 40, what="spool_full")
        proxy.restore()
        wait_for(lambda: c.get(f"/api/v1/runs/{rid}").json()["state"] == "failed", 60, what="the run ended")
    run = c.get(f"/api/v1/runs/{rid}").json()
    assert "spool_full" in run["error"] and run["samples"] > 0  # what it recorded is kept and delivered
    assert "spool_full" in (tmp_path / "agent.log").read_text()
    assert run["counters"]["segments_received"] == run["counters"]["segments_total"]


def test_a_stop_rule_on_an_agents_device_stops_it_from_the_service(tmp_path):
    """The live analysis of an agent's run runs on the service, on the data files as they arrive;
    once its stop rule is met the agent is told to stop (issue #18's rules on #20's devices)."""
    srv = Server(tmp_path / "data", None, live_interval_s="2", serial_ports="/dev/*,/tmp/*").start()
    proxy = Proxy(srv.port)
    try:
        with _agent_recording(srv, proxy, tmp_path, sim_s=180.0) as (c, agent, token, link, sim):
            dev = _registered(c)
            r = c.post("/api/v1/runs", json={"device_id": dev["id"], "duration_s": 150,
                                             "stop_when": {"N": 0.3, "min_duration_s": 15}})
            assert r.status_code == 201, r.text
            rid = r.json()["id"]
            wait_for(lambda: c.get(f"/api/v1/runs/{rid}").json()["state"] == "done", 90, what="stopped by its rule")
            run = c.get(f"/api/v1/runs/{rid}").json()
            live = c.get(f"/api/v1/runs/{rid}/live").json()
    finally:
        proxy.close()
        srv.stop()
    assert run["stop_reason"] == "target_reached" and run["stop_rel"], run
    assert 15 * RATE <= run["samples"] < 100 * RATE, run["samples"]
    assert live["stop_when"]["met"] and live["state"] == "done"
