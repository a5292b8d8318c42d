"""The HTTP API over real HTTP, on SQLite and PostgreSQL: health, auth on every write route,
uploads good and bad, the analysis job, exports, reports, baselines, 50 concurrent readers."""

from __future__ import annotations

import concurrent.futures as cf
import io
import json

import numpy as np
import pytest

from tests.service.conftest import SHARED_LIMIT, wait_analysis, write_csv

LIMIT = SHARED_LIMIT


@pytest.fixture(scope="module")
def run_id(srv, c, csv_small):
    r = c.post("/api/v1/runs/upload", files={"file": ("static.csv", csv_small.read_bytes())}, headers=srv.auth)
    assert r.status_code == 201, r.text
    return r.json()["id"]


@pytest.fixture(scope="module")
def analysis(srv, c, run_id):
    r = c.post("/api/v1/analyses", json={"run_id": run_id}, headers=srv.auth)
    assert r.status_code == 202, r.text
    return wait_analysis(c, r.json()["id"])


def test_health(c):
    r = c.get("/api/v1/health")
    assert r.status_code == 200
    h = r.json()
    assert h["status"] == "ok" and h["database"] in ("sqlite", "postgresql") and h["version"]
    assert h["queue"] == "embedded"


def test_database_backend_is_the_one_asked_for(srv, c):
    want = "postgresql" if "IMUNOISE_DATABASE_URL" in srv.env else "sqlite"
    assert c.get("/api/v1/health").json()["database"] == want


def _write_operations(c):
    spec = c.get("/openapi.json").json()
    ops = []
    for path, item in spec["paths"].items():
        for method in item:
            if method in ("post", "put", "patch", "delete"):
                ops.append((method.upper(), "/".join("1" if seg.startswith("{") else seg for seg in path.split("/"))))
    return ops


def test_every_write_route_needs_a_token(srv, c):
    ops = _write_operations(c)
    assert len(ops) >= 12, ops  # devices, baselines, runs, uploads, analyses, schedules
    ro = srv.new_token("reader", "--read-only")
    for method, path in ops:
        r = c.request(method, path, json={})
        assert r.status_code == 401, (method, path, r.status_code, r.text)
        assert r.headers.get("www-authenticate", "").lower().startswith("bearer")
        assert "token" in r.json()["detail"]
        r = c.request(method, path, json={}, headers={"Authorization": "Bearer imn_not-a-real-token"})
        assert r.status_code == 401, (method, path, r.status_code)
        r = c.request(method, path, json={}, headers={"Authorization": f"Bearer {ro}"})
        assert r.status_code == 403, (method, path, r.status_code)
        assert "read-only" in r.json()["detail"]


def test_reads_need_no_token_by_default(c):
    for path in ("/api/v1/devices", "/api/v1/runs", "/api/v1/analyses", "/api/v1/schedules", "/api/v1/baselines"):
        r = c.get(path)
        assert r.status_code == 200 and isinstance(r.json(), list), (path, r.text)


def test_revoked_token_is_refused(srv, c):
    from tests.service.conftest import imunoise

    tok = srv.new_token("short-lived")
    h = {"Authorization": f"Bearer {tok}"}
    assert c.post("/api/v1/devices", json={"name": "rv", "port": "/dev/null", "protocol": "csv"}, headers=h).status_code == 201
    imunoise("token", "revoke", "short-lived", env=srv.env)
    r = c.post("/api/v1/devices", json={"name": "rv2", "port": "/dev/null", "protocol": "csv"}, headers=h)
    assert r.status_code == 401 and "revoked" in r.json()["detail"]


def test_tokens_are_stored_hashed(srv):
    from sqlalchemy import create_engine, text

    url = srv.env.get("IMUNOISE_DATABASE_URL", f"sqlite:///{srv.data_dir / 'imunoise.db'}")
    url = url.replace("postgresql://", "postgresql+psycopg://")
    with create_engine(url).connect() as conn:
        stored = [r[0] for r in conn.execute(text("SELECT hash FROM tokens"))]
    assert stored and srv.token not in stored and all(len(h) == 64 for h in stored)


def test_upload_good_file(srv, c, run_id, csv_small):
    r = c.get(f"/api/v1/runs/{run_id}")
    assert r.status_code == 200
    run = r.json()
    assert run["kind"] == "upload" and run["state"] == "done" and run["filename"] == "static.csv"
    assert run["samples"] == 60_000 and abs(run["rate_hz"] - 100) < 1e-6 and run["size_bytes"] == csv_small.stat().st_size
    assert any(x["id"] == run_id for x in c.get("/api/v1/runs").json())
    assert c.get(f"/api/v1/runs/{run_id}/file").content == csv_small.read_bytes()


BAD = {
    "garbage.csv": b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR garbage",
    "empty.csv": b"",
    "words.csv": b"t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n0.01,x,y,z,a,b,c\n",
    "columns.csv": b"time,foo,bar\n1,2,3\n",
    "backwards.csv": b"t,gx,gy,gz,ax,ay,az\n1,0,0,0,0,0,9.8\n0.5,0,0,0,0,0,9.8\n0,0,0,0,0,0,9.8\n",
    "fake.npy": b"t,gx\n1,2\n",
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_upload_bad_files(srv, c, name):
    before = len(list((srv.data_dir / "runs").iterdir()))
    r = c.post("/api/v1/runs/upload", files={"file": (name, BAD[name])}, headers=srv.auth)
    assert 400 <= r.status_code < 500, (name, r.status_code, r.text)
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert isinstance(detail, str) and name in detail, detail
    assert str(srv.data_dir) not in detail  # no server paths in errors
    assert len(list((srv.data_dir / "runs").iterdir())) == before  # nothing left behind


def test_upload_request_errors(srv, c, csv_small):
    h = srv.auth
    r = c.post("/api/v1/runs/upload", files={"other": ("x.csv", b"t,gx\n")}, headers=h)
    assert r.status_code == 422 and "'file'" in r.json()["detail"]
    r = c.post("/api/v1/runs/upload", content=b"t,gx\n", headers={**h, "Content-Type": "text/csv"})
    assert r.status_code == 415 and "multipart" in r.json()["detail"]
    r = c.post("/api/v1/runs/upload", files={"file": ("a.csv", csv_small.read_bytes())}, data={"format": "nope"}, headers=h)
    assert r.status_code == 422 and "unknown format" in r.json()["detail"]
    r = c.post("/api/v1/runs/upload", files={"file": ("a.csv", csv_small.read_bytes())}, data={"device_id": "999999"}, headers=h)
    assert r.status_code == 422 and "device 999999" in r.json()["detail"]
    r = c.post("/api/v1/runs/upload", files={"file": ("a.csv", csv_small.read_bytes())}, data={"device_id": "x"}, headers=h)
    assert r.status_code == 422


def test_upload_in_the_wrong_field_or_without_a_boundary(srv, c, csv_small):
    r = c.post("/api/v1/runs/upload", files={"wrongfield": ("static.csv", csv_small.read_bytes())}, headers=srv.auth)
    assert r.status_code == 422 and "the file came in the form field 'wrongfield'; send it in the field 'file'" in r.text
    r = c.post("/api/v1/runs/upload", content=b"abc", headers={**srv.auth, "Content-Type": "multipart/form-data"})
    assert r.status_code == 400 and "without a boundary" in r.json()["detail"], r.text
    # an HTML form's empty file input in another field is no file: the upload goes through
    r = c.post("/api/v1/runs/upload", files={"file": ("static.csv", csv_small.read_bytes()), "notes": ("", b"")},
               headers=srv.auth)
    assert r.status_code == 201, r.text


def test_upload_cut_short_is_400(srv, c, csv_small):
    """A body that ends before its closing boundary (a connection cut mid-upload) is refused and its
    partial file removed, never stored as a good, shorter recording."""
    runs, tmp = (len(list((srv.data_dir / d).iterdir())) for d in ("runs", "tmp"))
    head = b'--B\r\nContent-Disposition: form-data; name="file"; filename="cut.csv"\r\n\r\n'
    data = csv_small.read_bytes()[:200_000]
    data = data[:data.rindex(b"\n") + 1]  # whole lines: as a file it would read as a good recording
    hdr = {**srv.auth, "Content-Type": "multipart/form-data; boundary=B"}
    for body, want in [
        (head + data, "incomplete upload: the body ended inside the file part"),
        (head + data + b"\r\n--B", "incomplete upload: the body ended inside the file part"),  # half the delimiter
        (head + data + b"\r\n--B\r\nContent-Disposition: form-data; name=\"format\"\r\n\r\ncs",
         "incomplete upload: the body ended before the closing multipart boundary"),
    ]:
        r = c.post("/api/v1/runs/upload", content=body, headers=hdr)
        assert r.status_code == 400, (r.status_code, r.text[:300])
        assert r.json()["detail"] == want
    assert len(list((srv.data_dir / "runs").iterdir())) == runs  # no run stored
    assert len(list((srv.data_dir / "tmp").iterdir())) == tmp  # the partial file removed
    r = c.post("/api/v1/runs/upload", content=head + data + b"\r\n--B--\r\n", headers=hdr)  # the same, complete
    assert r.status_code == 201, r.text
    assert c.delete(f"/api/v1/runs/{r.json()['id']}", headers=srv.auth).status_code == 204


def test_upload_too_large_is_413(srv, c):
    before = len(list((srv.data_dir / "tmp").iterdir()))
    big = b"t,gx,gy,gz,ax,ay,az\n" + b"0,0,0,0,0,0,9.8\n" * (LIMIT // 16 + 10)
    r = c.post("/api/v1/runs/upload", files={"file": ("big.csv", big)}, headers=srv.auth)
    assert r.status_code == 413 and "limit" in r.json()["detail"]

    def chunks():  # no Content-Length: the limit holds on the bytes received
        yield b"--B\r\nContent-Disposition: form-data; name=\"file\"; filename=\"big.csv\"\r\n\r\n"
        for _ in range(LIMIT // 65536 + 2):
            yield b"0" * 65536
        yield b"\r\n--B--\r\n"

    r = c.post("/api/v1/runs/upload", content=chunks(), headers={**srv.auth, "Content-Type": "multipart/form-data; boundary=B"})
    assert r.status_code == 413
    assert len(list((srv.data_dir / "tmp").iterdir())) == before  # partial files removed


def test_upload_path_is_sanitised(srv, c, csv_small):
    r = c.post("/api/v1/runs/upload", files={"file": ("../../../../tmp/evil/..\\x.csv", csv_small.read_bytes())}, headers=srv.auth)
    assert r.status_code == 201, r.text
    run = r.json()
    assert "/" not in run["filename"] and "\\" not in run["filename"] and not run["filename"].startswith(".")
    files = [p for p in (srv.data_dir / "runs").rglob("*") if p.is_file()]
    assert all(srv.data_dir in p.parents for p in files)
    assert c.delete(f"/api/v1/runs/{run['id']}", headers=srv.auth).status_code == 204
    assert c.get(f"/api/v1/runs/{run['id']}").status_code == 404


def test_errors_are_json_with_detail(srv, c):
    for method, path, kw in [
        ("GET", "/api/v1/analyses/987654", {}),
        ("GET", "/api/v1/runs/987654", {}),
        ("GET", "/api/v1/devices/987654", {}),
        ("GET", "/api/v1/schedules/987654", {}),
        ("GET", "/api/v1/analyses/abc", {}),
        ("GET", "/api/v1/nothing-here", {}),
        ("POST", "/api/v1/analyses", {"json": {"run_id": 987654}}),
        ("POST", "/api/v1/analyses", {"json": {}}),
        ("POST", "/api/v1/analyses", {"content": b"{not json", "headers": {"Content-Type": "application/json"}}),
        ("POST", "/api/v1/devices", {"json": {"name": "x"}}),
    ]:
        headers = {**srv.auth, **kw.pop("headers", {})}
        r = c.request(method, path, headers=headers, **kw)
        assert r.status_code in (404, 422), (method, path, r.status_code)
        body = r.json()
        assert isinstance(body["detail"], str) and body["detail"], (path, body)
    r = c.post("/api/v1/analyses", json={}, headers=srv.auth)
    assert "run_id" in r.json()["detail"]


def test_openapi_declares_the_error_statuses_routes_return(srv, c):
    """Each status a route raises (itself or through the helpers it calls) is declared in
    /openapi.json with the Error body; and every API route declares auth's 401 and 403."""
    import inspect
    import re

    from imunoise.service.main import api_routes, create_app

    spec = c.get("/openapi.json").json()["paths"]
    assert {"409", "422", "503"} <= set(spec["/api/v1/analyses"]["post"]["responses"])
    assert {"404", "409", "503"} <= set(spec["/api/v1/schedules/{schedule_id}/run"]["post"]["responses"])
    assert spec["/api/v1/analyses"]["post"]["responses"]["409"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/Error"}
    helpers = {r"runtime_or_503\(": {503}, r"get_or_404\(": {404}, r"_done\(": {404, 409},
               r"check_read_options\(": {422}, r"uploads\.receive\(": {400, 413, 415, 422, 507},
               r"check_(protocol|port|config)\(": {422}, r"_check\(": {422}, r"_unique_name\(": {409},
               r"parse_read_options\(": {422}}
    missing = []
    # the app's path operations as FastAPI sees them (app.routes holds included routers unflattened
    # since FastAPI 0.16x: a loop over it found no route, and this check could not fail)
    routes = [r for r in api_routes(create_app()) if r.path.startswith("/api/")]
    assert len(routes) >= 30, len(routes)
    checked = 0
    for ctx in routes:
        route = ctx.route
        checked += 1
        src = inspect.getsource(route.endpoint)
        raised = {int(x) for x in re.findall(r"HTTPException\((\d{3})", src)}
        for pat, codes in helpers.items():
            if re.search(pat, src):
                raised |= codes
        for method in ctx.methods:
            # what /openapi.json says (FastAPI adds the 422 of a request body there, not in route.responses)
            declared = {int(k) for k in spec[ctx.path][method.lower()]["responses"] if k.isdigit()}
            if raised - declared:
                missing.append(f"{method} {ctx.path}: {sorted(raised - declared)}")
    assert checked == len(routes) and not missing, missing
    undeclared = [f"{m} {p}" for p, ops in spec.items() if p.startswith("/api/v1/") and p != "/api/v1/health"
                  for m, op in ops.items() if not {"401", "403"} <= set(op["responses"])]
    assert not undeclared, undeclared
    assert spec["/api/v1/runs"]["get"]["responses"]["401"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/Error"}
    # and the behaviour behind one of them: a disabled schedule cannot be run
    dev = c.post("/api/v1/devices", json={"name": "oas-imu", "port": "/dev/null", "protocol": "csv"}, headers=srv.auth).json()
    sch = c.post("/api/v1/schedules", json={"name": "off", "device_id": dev["id"], "at": "22:00", "duration_s": 60,
                                            "enabled": False}, headers=srv.auth).json()
    r = c.post(f"/api/v1/schedules/{sch['id']}/run", headers=srv.auth)
    assert r.status_code == 409 and "disabled" in r.json()["detail"]


def test_cors_is_off_by_default(c):
    r = c.options("/api/v1/runs", headers={"Origin": "https://evil.example", "Access-Control-Request-Method": "GET"})
    assert "access-control-allow-origin" not in r.headers
    r = c.get("/api/v1/runs", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in r.headers


def test_devices_crud(srv, c):
    h = srv.auth
    body = {"name": "bench-imu-1", "port": "/dev/serial/by-id/usb-nothing", "protocol": "vectornav", "baud": 921600,
            "rate_hz": 200, "model": "VN-100", "serial_number": "0100123"}
    r = c.post("/api/v1/devices", json=body, headers=h)
    assert r.status_code == 201, r.text
    dev = r.json()
    assert dev["status"] == {"connected": False, "recording": False, "port_present": False, "state": None,
                             "message": "port /dev/serial/by-id/usb-nothing is absent", "run_id": None, "rate_hz": None,
                             "counters": None, "temperature": None, "agent_online": None, "spool_bytes": None,
                             "segments_pending": None}
    assert c.post("/api/v1/devices", json=body, headers=h).status_code == 409
    r = c.patch(f"/api/v1/devices/{dev['id']}", json={"rate_hz": 400}, headers=h)
    assert r.status_code == 200 and r.json()["rate_hz"] == 400 and r.json()["model"] == "VN-100"
    assert any(d["id"] == dev["id"] for d in c.get("/api/v1/devices").json())
    assert c.delete(f"/api/v1/devices/{dev['id']}", headers=h).status_code == 204
    assert c.get(f"/api/v1/devices/{dev['id']}").status_code == 404


def test_device_ports_are_checked(srv, c):
    """The port is a path the service opens: only absolute, normalised paths under IMUNOISE_SERIAL_PORTS."""
    for port in ("/etc/passwd", "../../dev/ttyUSB0", "/dev/../etc/passwd", "dev/ttyUSB0", "/dev//ttyUSB0", "COM3"):
        r = c.post("/api/v1/devices", json={"name": f"p-{port}", "port": port, "protocol": "csv"}, headers=srv.auth)
        assert r.status_code == 422 and "port" in r.json()["detail"], (port, r.status_code, r.text)
    r = c.post("/api/v1/devices", json={"name": "p-ok", "port": "/dev/serial/by-id/usb-X-if00", "protocol": "csv"},
               headers=srv.auth)
    assert r.status_code == 201
    assert c.patch(f"/api/v1/devices/{r.json()['id']}", json={"port": "/etc/shadow"}, headers=srv.auth).status_code == 422
    r = c.post("/api/v1/devices", json={"name": "p-proto", "port": "/dev/ttyUSB9", "protocol": "morse"}, headers=srv.auth)
    assert r.status_code == 422 and "protocol" in r.json()["detail"]


def test_device_settings_are_checked_when_given(srv, c):
    """Axes, units and parser options the recorder refuses are a 422 now, not at the first recording."""
    h = srv.auth
    for bad in ({"axes": {"gx": "zz"}}, {"units": {"gyro": "furlong/s"}}, {"options": {"fields": ["t", "nope"]}}):
        r = c.post("/api/v1/devices", json={"name": f"s-{bad}", "port": "/dev/ttyUSB7", "protocol": "csv", **bad}, headers=h)
        assert r.status_code == 422 and "recorder refuses" in r.json()["detail"], (bad, r.status_code, r.text)
    r = c.post("/api/v1/devices", json={"name": "s-ok", "port": "/dev/ttyUSB7", "protocol": "csv",
                                        "axes": {"gx": "-gy", "gy": "gx"}, "units": {"gyro": "deg/s"}}, headers=h)
    assert r.status_code == 201, r.text
    r = c.patch(f"/api/v1/devices/{r.json()['id']}", json={"axes": {"gx": "zz"}}, headers=h)
    assert r.status_code == 422
    assert c.get(f"/api/v1/devices/{r.request.url.path.rsplit('/', 1)[1]}").json()["axes"] == {"gx": "-gy", "gy": "gx"}


def test_schedule_validation(srv, c):
    h = srv.auth
    dev = c.post("/api/v1/devices", json={"name": "sched-imu", "port": "/dev/null", "protocol": "csv"}, headers=h).json()
    bad = [{"cron": "61 * * * *"}, {"cron": "every night"}, {}, {"cron": "0 22 * * *", "at": "22:00"},
           {"at": "25:00"}, {"at": "22:00", "timezone": "Mars/Olympus"}]
    for extra in bad:
        r = c.post("/api/v1/schedules", json={"name": "n", "device_id": dev["id"], "duration_s": 60, **extra}, headers=h)
        assert r.status_code == 422, (extra, r.text)
        assert isinstance(r.json()["detail"], str)
    r = c.post("/api/v1/schedules", json={"name": "nightly", "device_id": dev["id"], "at": "22:00", "duration_s": 8 * 3600,
                                          "timezone": "Europe/Berlin"}, headers=h)
    assert r.status_code == 201, r.text
    s = r.json()
    assert s["cron"] == "0 22 * * *" and s["next_run_at"] is not None and "T22:00:00+0" in s["next_run_at"].replace("+01:00", "+0")
    assert any(x["id"] == s["id"] for x in c.get("/api/v1/schedules").json())
    r = c.patch(f"/api/v1/schedules/{s['id']}", json={"enabled": False}, headers=h)
    assert r.status_code == 200 and r.json()["next_run_at"] is None
    assert c.get(f"/api/v1/schedules/{s['id']}/history").json() == []
    assert c.delete(f"/api/v1/schedules/{s['id']}", headers=h).status_code == 204


def test_analysis_job(srv, c, analysis, run_id):
    assert set(analysis) >= {"id", "state", "progress", "error", "result"}
    if not c.get("/api/v1/health").json()["engine"]["pipeline"]:
        assert analysis["state"] == "failed"
        assert "analysis engine not available" in analysis["error"]
        assert analysis["result"] is None
        pytest.skip("analysis.pipeline not installed yet: the job fails with a clear error (checked)")
    assert analysis["state"] == "done", analysis["error"]
    assert analysis["progress"] == 1.0 and analysis["error"] is None
    res = analysis["result"]
    assert res["schema"] == "imunoise.analysis/1" and set(res["channels"]) == {"gx", "gy", "gz", "ax", "ay", "az"}
    n = res["channels"]["gx"]["terms"]["N"]["value"]
    assert n == pytest.approx(3e-4, rel=0.1)
    # the recording is named relative to the data directory, never by its path on the server
    assert res["source"].startswith("runs/") and res["source"].endswith("/static.csv"), res["source"]
    assert str(srv.data_dir.resolve()) not in json.dumps(analysis)
    listed = c.get("/api/v1/analyses", params={"run_id": run_id}).json()
    assert listed[0]["id"] == analysis["id"] and "result" not in listed[0]


def test_unknown_analysis_options_are_422_up_front(srv, c, run_id):
    """An option the pipeline does not take, or of the wrong type, is refused when the request is
    made (naming it and the valid ones), not accepted with 202 to fail in the job."""
    h = srv.auth
    before = len(c.get("/api/v1/analyses", params={"run_id": run_id}).json())
    for bad, says in [({"nonsense": 1}, "nonsense"), ({"trim_warmup": "yes"}, "trim_warmup"),
                      ({"max_tau_fraction": -1}, "max_tau_fraction"), ({"terms": ["N", "X"]}, "terms"),
                      ({"read_options": {"topic": "/imu0"}}, "topic")]:  # the csv reader takes no topic
        r = c.post("/api/v1/analyses", json={"run_id": run_id, "options": bad}, headers=h)
        assert r.status_code == 422, (bad, r.status_code, r.text)
        assert says in r.json()["detail"], (bad, r.json()["detail"])
    detail = c.post("/api/v1/analyses", json={"run_id": run_id, "options": {"nonsense": 1}}, headers=h).json()["detail"]
    assert "valid options: channels, trim_warmup, full_scale, taus, max_tau_fraction, fit_lines, terms, read_options" in detail
    assert len(c.get("/api/v1/analyses", params={"run_id": run_id}).json()) == before  # nothing queued
    # the same check wherever a request gives analysis options: a recording, a schedule
    dev = c.post("/api/v1/devices", json={"name": "opt-imu", "port": "/dev/null", "protocol": "csv"}, headers=h).json()
    for path, body in [("/api/v1/runs", {"device_id": dev["id"], "analyse": True}),
                       ("/api/v1/schedules", {"name": "opt", "device_id": dev["id"], "at": "22:00", "duration_s": 60})]:
        for bad in ({"nonsense": 1}, {"read_options": {"topic": "/imu0"}}):
            r = c.post(path, json={**body, "options": bad}, headers=h)
            assert r.status_code == 422, (path, bad, r.status_code, r.text)
            want = "not an analysis option: 'nonsense'" if "nonsense" in bad else "rundir reader (read_options): topic"
            assert want in r.json()["detail"], (path, r.json()["detail"])
    # valid options still go through
    r = c.post("/api/v1/analyses", json={"run_id": run_id, "options": {"channels": ["gx", "gy", "gz"], "trim_warmup": True,
                                                                        "taus": "octave", "fit_lines": True}}, headers=h)
    assert r.status_code == 202, r.text
    a = wait_analysis(c, r.json()["id"])
    if a["state"] == "done":
        assert set(a["result"]["channels"]) == {"gx", "gy", "gz"}


def _need_done(analysis):
    if analysis["state"] != "done":
        pytest.skip(f"analysis {analysis['state']}: {analysis['error']}")


def test_report_and_exports(srv, c, analysis):
    _need_done(analysis)
    aid = analysis["id"]
    r = c.get(f"/api/v1/analyses/{aid}/report")
    if c.get("/api/v1/health").json()["engine"]["report"]:  # the server's view, not this process's
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/html") and "<html" in r.text.lower()
    else:
        assert r.status_code == 503 and "HTML report not available" in r.json()["detail"]
    r = c.get(f"/api/v1/analyses/{aid}/export", params={"format": "json"})
    assert r.status_code == 200
    json.loads(r.text)
    from imunoise.service.engine import export_formats

    for fmt in export_formats():
        r = c.get(f"/api/v1/analyses/{aid}/export", params={"format": fmt})
        assert r.status_code in (200, 422), (fmt, r.status_code, r.text[:200])  # 422: a term the data lack
        if r.status_code == 200:
            assert r.text.strip() and "attachment" in r.headers["content-disposition"]
        # with upper limits for unresolved terms every format can be written
        r = c.get(f"/api/v1/analyses/{aid}/export", params={"format": fmt, "missing": "bound"})
        assert r.status_code == 200 and r.text.strip(), (fmt, r.status_code, r.text[:200])
    r = c.get(f"/api/v1/analyses/{aid}/export", params={"format": "kalibr", "rate": 400, "inflate": 2, "missing": "bound"})
    assert r.status_code == 200, r.text[:300]
    import yaml

    doc = yaml.safe_load(r.text)
    n = analysis["result"]["channels"]
    gyro_n = max(n[ch]["terms"]["N"]["value"] for ch in ("gx", "gy", "gz"))
    assert doc["gyroscope_noise_density"] == pytest.approx(2 * gyro_n, rel=1e-3) and doc["update_rate"] == 400
    assert c.get(f"/api/v1/analyses/{aid}/export", params={"format": "nope"}).status_code == 422


def test_export_refuses_numbers_the_analysis_says_are_wrong(srv, c, tmp_path):
    # accelerometers written in g: the analysis warns, the export refuses (422) until the warning is accepted
    path = write_csv(tmp_path / "in_g.csv", minutes=5, rate=100)
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    data[:, 4:] /= 9.80665
    np.savetxt(path, data, delimiter=",", header="t,gx,gy,gz,ax,ay,az", comments="", fmt="%.10g")
    r = c.post("/api/v1/runs/upload", files={"file": ("in_g.csv", path.read_bytes())}, headers=srv.auth)
    assert r.status_code == 201, r.text
    r = c.post("/api/v1/analyses", json={"run_id": r.json()["id"]}, headers=srv.auth)
    a = wait_analysis(c, r.json()["id"])
    _need_done(a)
    assert any(ch["code"] == "accel_units" for ch in a["result"]["checks"])
    r = c.get(f"/api/v1/analyses/{a['id']}/export", params={"format": "kalibr", "missing": "bound"})
    assert r.status_code == 422 and "the analysis warns that its numbers are wrong" in r.json()["detail"], r.text
    r = c.get(f"/api/v1/analyses/{a['id']}/export", params={"format": "kalibr", "missing": "bound", "accept_warnings": "true"})
    assert r.status_code == 200 and "[accepted: exported anyway]" in r.text, r.text[:300]


def test_export_of_unfinished_analysis_is_409(srv, c):
    r = c.post("/api/v1/runs/upload", files={"file": ("tiny.csv", b"t,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,9.8\n0.01,0,0,0,0,0,9.8\n")},
               headers=srv.auth)
    if r.status_code != 201:
        pytest.skip("the readers refuse a two-sample file (fine)")
    a = c.post("/api/v1/analyses", json={"run_id": r.json()["id"]}, headers=srv.auth).json()
    st = wait_analysis(c, a["id"])
    assert st["state"] == "failed" and st["error"]
    assert str(srv.data_dir.resolve()) not in st["error"] + (st["message"] or "")
    r = c.get(f"/api/v1/analyses/{a['id']}/export")
    assert r.status_code == 409 and "failed" in r.json()["detail"]


def test_baseline_comparison(srv, c, analysis, tmp_path):
    _need_done(analysis)
    h = srv.auth
    dev = c.post("/api/v1/devices", json={"name": "baseline-imu", "port": "/dev/null", "protocol": "csv"}, headers=h).json()
    ids = []
    for seed, N in ((11, 3e-4), (12, 3e-4), (13, 6e-4)):  # the third: white noise doubled (a damaged IMU)
        f = write_csv(tmp_path / f"b{seed}.csv", minutes=5, seed=seed, N=N)
        run = c.post("/api/v1/runs/upload", files={"file": (f.name, f.read_bytes())}, data={"device_id": str(dev["id"])}, headers=h)
        assert run.status_code == 201 and run.json()["device_id"] == dev["id"]
        ids.append(c.post("/api/v1/analyses", json={"run_id": run.json()["id"]}, headers=h).json()["id"])
    for aid in ids:
        assert wait_analysis(c, aid)["state"] == "done"
    assert c.get(f"/api/v1/analyses/{ids[1]}/comparison").status_code == 409  # no baseline yet
    r = c.put(f"/api/v1/devices/{dev['id']}/baseline", json={"analysis_id": ids[0], "thresholds": {"N": 0.2}}, headers=h)
    assert r.status_code == 200, r.text
    assert c.get(f"/api/v1/devices/{dev['id']}").json()["baseline_analysis_id"] == ids[0]
    same = c.get(f"/api/v1/analyses/{ids[1]}/comparison").json()
    assert same["channels"]["gx"]["N"]["status"] == "pass" and same["channels"]["gx"]["N"]["threshold"] == 0.2
    assert not any(f.endswith(".N") for f in same["failed"])
    assert same["compared"] >= 6 and same["passed"] in (True, False) and same["reason"]  # N of six channels at least
    worse = c.get(f"/api/v1/analyses/{ids[2]}/comparison").json()
    assert worse["passed"] is False and "gx.N" in worse["reason"]
    for ch in ("gx", "gy", "gz"):
        t = worse["channels"][ch]["N"]
        assert t["status"] == "fail" and t["change"] == pytest.approx(1.0, abs=0.15), t
    r = c.put(f"/api/v1/devices/{dev['id']}/baseline", json={"analysis_id": ids[0], "thresholds": {"Z": 1}}, headers=h)
    assert r.status_code == 422
    # an export names the device and the run the service knows (the header of issue #6)
    run0 = c.get(f"/api/v1/analyses/{ids[0]}").json()["run_id"]
    head = c.get(f"/api/v1/analyses/{ids[0]}/export", params={"format": "px4"}).text
    assert f"# device: baseline-imu; run: {run0} (b11.csv)" in head, head[:600]
    assert "# recording: runs/" in head and "/b11.csv" in head and str(srv.data_dir.resolve()) not in head, head[:600]
    # the baseline's run cannot be deleted from under it (its analysis would take the baseline along)
    base_run = c.get(f"/api/v1/analyses/{ids[0]}").json()["run_id"]
    r = c.delete(f"/api/v1/runs/{base_run}", headers=h)
    assert r.status_code == 409 and "baseline" in r.json()["detail"]
    assert c.get(f"/api/v1/devices/{dev['id']}/baseline").json()["analysis_id"] == ids[0]


def test_fifty_concurrent_readers(srv, c, analysis):
    aid = analysis["id"]
    paths = [f"/api/v1/analyses/{aid}", "/api/v1/analyses", "/api/v1/runs", "/api/v1/devices", "/api/v1/health", "/"]
    import httpx

    def client_session(i):
        codes = []
        with httpx.Client(base_url=srv.url, timeout=60) as cl:
            for k in range(8):
                r = cl.get(paths[(i + k) % len(paths)])
                codes.append(r.status_code)
                if r.status_code == 200 and r.headers["content-type"].startswith("application/json"):
                    r.json()
        return codes

    with cf.ThreadPoolExecutor(50) as ex:
        codes = [x for cs in ex.map(client_session, range(50)) for x in cs]
    assert len(codes) == 400 and all(x == 200 for x in codes), {x: codes.count(x) for x in set(codes)}


def test_index_page_lists_runs_and_reports(srv, c, analysis, run_id):
    r = c.get("/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "Devices" in r.text and "Runs" in r.text and "static.csv" in r.text
    if analysis["state"] == "done":
        assert f"/api/v1/analyses/{analysis['id']}/report" in r.text


def test_npz_upload(srv, c):
    t = np.arange(6000) / 100.0
    rng = np.random.default_rng(3)
    buf = io.BytesIO()
    np.savez(buf, t=t, **{ch: rng.standard_normal(6000) * 1e-3 for ch in ("gx", "gy", "gz", "ax", "ay", "az")})
    r = c.post("/api/v1/runs/upload", files={"file": ("rec.npz", buf.getvalue())}, headers=srv.auth)
    assert r.status_code == 201, r.text
    assert r.json()["samples"] == 6000 and r.json()["format"] in ("npz", None)
