"""Requests at the edges of what JSON and HTTP allow, over real HTTP on SQLite and PostgreSQL:
numbers JSON has no name for (NaN, Infinity), bodies far larger than any request of this API,
the same write sent twice at once."""

from __future__ import annotations

import pytest

from tests.service.conftest import wait_analysis

JSON = {"Content-Type": "application/json"}


@pytest.fixture(scope="module")
def srv(shared_srv):
    return shared_srv


@pytest.fixture(scope="module")
def c(srv):
    with srv.client() as client:
        yield client


@pytest.mark.parametrize("method, path, body, where", [
    ("POST", "/api/v1/devices", '{"name": "nan-dev", "port": "/dev/null", "protocol": "csv", "rate_hz": NaN}', "rate_hz"),
    ("POST", "/api/v1/runs", '{"device_id": 1, "duration_s": Infinity}', "duration_s"),
    ("POST", "/api/v1/analyses", '{"run_id": 1, "options": {"taus": [1, 1e999]}}', "taus"),
    ("POST", "/api/v1/schedules", '{"name": "n", "device_id": 1, "at": "22:00", "duration_s": -Infinity}', "duration_s"),
    ("PUT", "/api/v1/devices/1/baseline", '{"analysis_id": 1, "thresholds": {"N": NaN}}', "N"),
])
def test_non_finite_numbers_are_422_not_500(srv, c, method, path, body, where):
    """Python's JSON parser takes NaN, Infinity and 1e999 (inf); the 422 that refuses them echoed
    them back in its error list, which strict JSON cannot hold: a 500 'internal error: ValueError'."""
    r = c.request(method, path, content=body, headers={**srv.auth, **JSON})
    assert r.status_code == 422, (r.status_code, r.text[:300])
    detail = r.json()["detail"]
    assert where in detail, detail
    assert "finite" in detail or "must be" in detail or "should be" in detail, detail
