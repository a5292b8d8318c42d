"""/openapi.json says what the server does (issue 22, part 5): the body of every 422 is the
ValidationFailed the handler answers (checked by validating the server's real answers against the
declared schema), reads are public unless IMUNOISE_AUTH=all, path ids are 1..ID_MAX, the body
routes declare the 400 and 413 that come before their route runs, every error is JSON, and the
schema of the analysis options agrees with the check behind them."""

from __future__ import annotations

import json
import re

import pytest

from imunoise.service.schemas import ID_MAX

jsonschema_rs = pytest.importorskip("jsonschema_rs")

WRITES = ("post", "put", "patch", "delete")


@pytest.fixture(scope="module")
def spec(c) -> dict:
    return c.get("/openapi.json").json()


def operations(spec):
    for path, item in spec["paths"].items():
        for method, op in item.items():
            yield path, method, op


def declared(spec: dict, path: str, method: str, status: int):
    """A validator of the JSON body the schema declares for ``status``, and its media types."""
    resp = spec["paths"][path][method]["responses"].get(str(status))
    assert resp is not None, f"{method.upper()} {path} does not declare {status}"
    content = resp["content"]
    schema = content["application/json"]["schema"]
    return jsonschema_rs.validator_for({**schema, "components": spec["components"]}), set(content)


def test_every_422_is_validation_failed_and_the_default_is_gone(spec):
    schemas = spec["components"]["schemas"]
    assert "HTTPValidationError" not in schemas and "ValidationError" not in schemas
    assert "HTTPValidationError" not in json.dumps(spec)
    assert schemas["ValidationFailed"]["properties"]["detail"]["type"] == "string"
    n = 0
    for path, method, op in operations(spec):
        if "422" in op["responses"]:
            n += 1
            assert op["responses"]["422"]["content"] == {
                "application/json": {"schema": {"$ref": "#/components/schemas/ValidationFailed"}}}, (method, path)
        if op.get("parameters") or "requestBody" in op:
            assert "422" in op["responses"], (method, path)
    assert n >= 25, n


def test_every_error_is_json(spec):
    for path, method, op in operations(spec):
        for status, r in op["responses"].items():
            if status[0] in "45":
                assert set(r.get("content", {})) == {"application/json"}, (method, path, status, r)


def test_path_ids_are_declared_1_to_id_max(spec):
    n = 0
    for path, method, op in operations(spec):
        for p in op.get("parameters", []):
            if p["in"] == "path" and p["name"] in ("name", "seq") and "/agents/" in path or "/segments/" in path:
                # the two path parameters that are no ids (issue #20): an agent's name, a segment's number
                assert p["required"] and (p["schema"].get("pattern") or p["schema"].get("maximum")), (method, path, p)
                continue
            if p["in"] == "path":
                n += 1
                assert p["name"].endswith("_id") and p["required"], (method, path, p)
                assert p["schema"]["type"] == "integer", (method, path, p)
                assert (p["schema"]["minimum"], p["schema"]["maximum"]) == (1, ID_MAX), (method, path, p)
    assert n >= 20, n


def test_no_pydantic_only_keywords(spec):
    """Constraints written after a BeforeValidator came out as pydantic's names ("ge": 1), which
    no JSON Schema validator (nor schemathesis) knows: a request the schema allowed was a 422."""
    bad = []

    def walk(o, where):
        if isinstance(o, dict):
            if o.get("type") in ("integer", "number") and {"ge", "le", "gt", "lt"} & set(o):
                bad.append(where)
            for k, v in o.items():
                walk(v, f"{where}/{k}")
        elif isinstance(o, list):
            for i, v in enumerate(o):
                walk(v, f"{where}/{i}")

    walk(spec, "")
    assert not bad, bad


def test_body_routes_declare_400_and_413(spec):
    n = 0
    for path, method, op in operations(spec):
        if "requestBody" in op:
            n += 1
            assert {"400", "413"} <= set(op["responses"]), (method, path)
    assert n >= 8, n  # devices (POST, PATCH), baseline PUT, runs (POST, upload), analyses, schedules (POST, PATCH)


@pytest.mark.parametrize("auth", ["writes", "all"])
def test_security_follows_imunoise_auth(monkeypatch, auth):
    """Writes need the bearer token; reads only with IMUNOISE_AUTH=all; /health never."""
    from imunoise.service.config import settings
    from imunoise.service.main import create_app

    monkeypatch.setattr(settings, "auth", auth)
    spec = create_app().openapi()
    assert "HTTPBearer" in spec["components"]["securitySchemes"]
    reads = writes = 0
    for path, method, op in operations(spec):
        if path == "/api/v1/health":
            assert "security" not in op
        elif method in WRITES:
            writes += 1
            assert op.get("security") == [{"HTTPBearer": []}], (method, path)
        else:
            reads += 1
            assert op.get("security") == ([{"HTTPBearer": []}] if auth == "all" else None), (auth, method, path)
    assert reads >= 15 and writes >= 12, (reads, writes)


def test_reads_without_a_token_are_answered(srv, c, spec):
    """The default server (IMUNOISE_AUTH=writes): a read without any token is not a 401, as its
    operation, declaring no security, says."""
    for path, method, op in operations(spec):
        if method == "get" and path.startswith("/api/v1/") and "{" not in path:
            assert "security" not in op, path
            r = c.get(path)
            assert r.status_code != 401, (path, r.status_code, r.text)


def test_the_servers_errors_match_their_declared_schemas(srv, c):
    """Real answers to bad requests, each validated against the schema its operation declares for
    its status: the handler's 422 (with errors) and a route's own (without), 400, 413."""
    spec = c.get("/openapi.json").json()
    dev = c.post("/api/v1/devices", json={"name": "oas-truth", "port": "/dev/null", "protocol": "csv"},
                 headers=srv.auth).json()["id"]
    auth = srv.auth
    cases = [  # (method, url, operation path, request kwargs, status, from the request validation?)
        ("GET", "/api/v1/runs/0", "/api/v1/runs/{run_id}", {}, 422, True),
        ("GET", f"/api/v1/runs/{ID_MAX + 1}", "/api/v1/runs/{run_id}", {}, 422, True),
        ("GET", "/api/v1/devices/abc", "/api/v1/devices/{device_id}", {}, 422, True),
        ("GET", "/api/v1/runs?limit=x", "/api/v1/runs", {}, 422, True),
        ("POST", "/api/v1/analyses", "/api/v1/analyses",
         {"content": b"{not json", "headers": {**auth, "Content-Type": "application/json"}}, 422, True),
        ("POST", "/api/v1/runs", "/api/v1/runs",
         {"content": b'{"device_id": NaN}', "headers": {**auth, "Content-Type": "application/json"}}, 422, True),
        ("POST", "/api/v1/devices", "/api/v1/devices", {"json": {"name": "x", "rate": 200}, "headers": auth}, 422, True),
        ("POST", "/api/v1/analyses", "/api/v1/analyses", {"json": {"run_id": ID_MAX}, "headers": auth}, 422, False),
        ("PATCH", f"/api/v1/devices/{dev}", "/api/v1/devices/{device_id}", {"json": {"name": None}, "headers": auth},
         422, False),
        ("POST", "/api/v1/analyses", "/api/v1/analyses",
         {"content": b"\xff\xfe\xfa", "headers": {**auth, "Content-Type": "application/json"}}, 400, False),
        ("POST", "/api/v1/devices", "/api/v1/devices",
         {"content": b"{" + b" " * (2 * 1024 * 1024) + b"}", "headers": {**auth, "Content-Type": "application/json"}},
         413, False),
    ]
    for method, url, path, kw, status, validation in cases:
        r = c.request(method, url, **kw)
        assert r.status_code == status, (method, url, r.status_code, r.text[:300])
        validator, media = declared(spec, path, method.lower(), status)
        assert r.headers["content-type"].split(";")[0] in media, (method, url, r.headers["content-type"])
        body = r.json()
        errors = [str(e) for e in validator.iter_errors(body)]
        assert not errors, (method, url, body, errors)
        if status == 422:
            assert ("errors" in body) == validation, (method, url, body)
            if validation:
                assert body["errors"] and all({"type", "loc", "msg"} <= set(e) for e in body["errors"]), body
    # and the declared model rejects FastAPI's default shape, which the schema used to promise
    validator, _ = declared(spec, "/api/v1/runs/{run_id}", "get", 422)
    assert not validator.is_valid({"detail": [{"loc": ["path", "run_id"], "msg": "x", "type": "y"}]})


@pytest.mark.parametrize("key,value", [
    ("channels", "gx"), ("channels", ["gx", "ay"]), ("channels", ""), ("channels", "  "), ("channels", []),
    ("channels", ["gx", " "]), ("channels", 3), ("trim_warmup", True), ("trim_warmup", 1), ("trim_warmup", "true"),
    ("full_scale", {"gx": 8.7}), ("full_scale", {"gx": 0}), ("full_scale", {"gx": True}), ("full_scale", {}),
    ("full_scale", [1]), ("taus", "octave"), ("taus", "weekly"), ("taus", [0.1, 2]), ("taus", []),
    ("taus", [0.1, -1]), ("taus", [True]), ("max_tau_fraction", 1), ("max_tau_fraction", 0.25),
    ("max_tau_fraction", 0), ("max_tau_fraction", 1.5), ("max_tau_fraction", "0.5"), ("fit_lines", False),
    ("fit_lines", None), ("terms", ["N", "K"]), ("terms", []), ("terms", ["N", "X"]), ("terms", "N"),
    ("read_options", {"gyro_unit": "deg/s"}), ("read_options", {}), ("read_options", {"progress": 1}),
    ("read_options", {"1x": 1}), ("read_options", {"a-b": 1}), ("read_options", {"x" * 65: 1}),
    ("read_options", "gyro_unit=deg/s"), ("calibration", "/etc/passwd"), ("path", "x"),
])
def test_the_options_schema_agrees_with_the_options_check(key, value):
    from imunoise.service.schemas import OPTIONS_SCHEMA, _analysis_options

    try:
        _analysis_options({key: value})
        ok = True
    except ValueError:
        ok = False
    assert jsonschema_rs.is_valid(OPTIONS_SCHEMA, {key: value}) == ok, (key, value, ok)


def test_405_allows_what_the_schema_declares(c, spec):
    """A method a path does not take is 405 with ``Allow`` naming all of the path's operations (not
    only the first route's), also where a parameterised sibling would have caught it
    (GET /runs/upload is not GET /runs/{run_id} with run_id "upload")."""
    for path, item in spec["paths"].items():
        url = re.sub(r"\{[^}]+\}", "1", path)
        r = c.request("OPTIONS", url)
        assert r.status_code == 405, (url, r.status_code, r.text)
        allow = {m.strip().lower() for m in r.headers["allow"].split(",")} - {"head"}
        assert allow == set(item), (path, r.headers["allow"], sorted(item))
    r = c.get("/api/v1/runs/upload")
    assert r.status_code == 405 and r.headers["allow"] == "POST", (r.status_code, r.headers.get("allow"), r.text)
    assert c.get("/api/v1/runs/abc").status_code == 422  # a bad id is still a 422 naming it


def test_request_booleans_are_json_booleans(srv, c):
    """The schema says boolean: 0/1 and "yes" are 422, not read as false/true."""
    dev = c.post("/api/v1/devices", json={"name": "oas-bool", "port": "/dev/null", "protocol": "csv"},
                 headers=srv.auth).json()["id"]
    for bad in (0, 1, "true", "yes"):
        r = c.post("/api/v1/schedules", json={"name": f"b{bad}", "device_id": dev, "at": "03:00", "duration_s": 60,
                                              "enabled": bad}, headers=srv.auth)
        assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "enabled"], (bad, r.text)
        r = c.post("/api/v1/runs", json={"device_id": dev, "duration_s": 1, "analyse": bad}, headers=srv.auth)
        assert r.status_code == 422 and r.json()["errors"][0]["loc"] == ["body", "analyse"], (bad, r.text)
    r = c.post("/api/v1/schedules", json={"name": "bool-ok", "device_id": dev, "at": "03:00", "duration_s": 60,
                                          "enabled": False}, headers=srv.auth)
    assert r.status_code == 201 and r.json()["enabled"] is False, r.text


def test_a_server_with_auth_all_declares_the_token_on_reads(tmp_path):
    """The schema a server with IMUNOISE_AUTH=all serves: every read but /health requires the
    token, and refuses a request without one with the 401 it declares."""
    from tests.service.conftest import serving

    with serving(tmp_path, "sqlite", auth="all") as s, s.client() as c:
        spec = c.get("/openapi.json").json()
        for path, method, op in operations(spec):
            if path == "/api/v1/health":
                assert "security" not in op and c.get(path).status_code == 200
                continue
            assert op.get("security") == [{"HTTPBearer": []}], (method, path)
            if method == "get" and "{" not in path:
                r = c.get(path)
                validator, _ = declared(spec, path, method, 401)
                assert r.status_code == 401 and validator.is_valid(r.json()), (path, r.status_code, r.text)


@pytest.mark.parametrize("options", [
    {"by_temperature": True}, {"by_temperature": False}, {"by_temperature": "yes"}, {"bins": "auto"},
    {"by_temperature": True, "bins": "plateaus"}, {"by_temperature": True, "bins": 5}, {"by_temperature": True, "bins": 0},
    {"by_temperature": True, "bins": "ramp"}, {"by_temperature": False, "tolerance_c": 0.5},
    {"by_temperature": True, "tolerance_c": 0}, {"by_temperature": True, "settle_s": 0},
    {"by_temperature": True, "settle_s": -1}, {"by_temperature": True, "min_plateau_s": 600},
    {"by_temperature": True, "bias_degree": 2}, {"by_temperature": True, "bias_degree": 2.0},
    {"by_temperature": True, "bias_degree": 2.5},
    {"by_temperature": True, "bias_degree": 6}, {"by_temperature": True, "bias_degree": True},
    {"by_temperature": True, "compensate": False}, {"compensate": False}, {"by_temperature": True, "compensate": 0},
    {"by_temperature": True, "bin_width_c": 2}, {"bin_width_c": 2}, {"by_temperature": True, "bin_width_c": -1},
])
def test_the_options_schema_agrees_with_the_check_on_thermal_options(options):
    """The segmentation options need by_temperature true, in the schema (dependentSchemas) as in the check."""
    from imunoise.service.schemas import OPTIONS_SCHEMA, _analysis_options

    try:
        _analysis_options(options)
        ok = True
    except ValueError:
        ok = False
    assert jsonschema_rs.is_valid(OPTIONS_SCHEMA, options) == ok, (options, ok)
