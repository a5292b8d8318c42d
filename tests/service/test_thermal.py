"""The analysis by temperature through the service (issue #19): the option by_temperature with its
segmentation options on POST /analyses (and their checks on runs and schedules), the
imunoise.thermal/1 result under GET /analyses/{id}, its HTML report and exports, and the routes
that take whole-run analyses only (comparison, baseline) saying so."""

from __future__ import annotations

import json
import subprocess

import pytest

from tests.service.conftest import BIN, serving, wait_analysis


@pytest.fixture(scope="module")
def srv(tmp_path_factory):
    """A server of its own: a chamber run is larger than the shared server's upload limit."""
    with serving(tmp_path_factory.mktemp("thermal-srv"), "sqlite", max_upload_bytes=200_000_000) as s:
        yield s


@pytest.fixture(scope="module")
def c(srv):
    with srv.client() as client:
        yield client


@pytest.fixture(scope="module")
def chamber(tmp_path_factory):
    """Three 25-min plateaus (-10, 20, 50 degC) with 5-min ramps at 50 Hz, N of gx rising with
    temperature; the file and its truth."""
    out = tmp_path_factory.mktemp("chamber") / "chamber.csv"
    p = subprocess.run([str(BIN), "simulate", str(out), "--temperature-steps", "-10,20,50", "--step-duration", "1500",
                        "--ramp", "300", "--rate", "50", "--seed", "4", "--preset", "adis16448",
                        "--set", "gx.N/degC=2e-6"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    return out, json.loads(out.with_name(out.name + ".truth.json").read_text())


@pytest.fixture(scope="module")
def thermal(srv, c, chamber):
    path, _ = chamber
    r = c.post("/api/v1/runs/upload", files={"file": (path.name, path.read_bytes())}, headers=srv.auth)
    assert r.status_code == 201, r.text
    r = c.post("/api/v1/analyses", json={"run_id": r.json()["id"], "options": {
        "by_temperature": True, "bins": "plateaus", "min_plateau_s": 900, "settle_s": 60}}, headers=srv.auth)
    assert r.status_code == 202 or r.status_code == 201, r.text
    a = wait_analysis(c, r.json()["id"], timeout=240)
    assert a["state"] == "done", a
    return a


def test_the_result_is_the_thermal_document(thermal, chamber):
    _, truth = chamber
    doc = thermal["result"]
    assert doc["schema"] == "imunoise.thermal/1" and doc["segmentation"]["method"] == "plateaus"
    assert doc["segmentation"]["min_duration_s"] == 900 and doc["segmentation"]["settle_s"] == 60
    assert [round(s["temp_c"]) for s in doc["segments"]] == [-10, 20, 50]
    per_t = truth["thermal"]["per_temperature"]
    for s, tt in zip(doc["segments"], per_t):
        n = s["channels"]["gx"]["terms"]["N"]
        assert n["value"] == pytest.approx(tt["terms"]["gx"]["N"], rel=0.05), (s["temp_c"], n, tt["terms"]["gx"])
    assert doc["trends"]["gx"]["N"]["per_degC"]["value"] == pytest.approx(2e-6, rel=0.3)
    assert doc["compensated"]["applied"] is True and len(doc["profile"]["t_s"]) == len(doc["profile"]["temp_c"]) > 10


def test_report_and_exports_of_a_thermal_analysis(srv, c, thermal):
    aid = thermal["id"]
    r = c.get(f"/api/v1/analyses/{aid}/report")
    assert r.status_code == 200 and "Noise and bias by temperature" in r.text and "thermal-profile" in r.text, r.text[:300]
    r = c.get(f"/api/v1/analyses/{aid}/export", params={"format": "kalibr", "temperature": "20"})
    assert r.status_code == 200 and "the segment nearest 20 degC" in r.text, r.text[:400]
    r = c.get(f"/api/v1/analyses/{aid}/export", params={"format": "json"})
    assert r.status_code == 200 and r.json()["schema"] == "imunoise.thermal-export/1", r.text[:300]


def test_whole_run_routes_refuse_a_thermal_analysis(srv, c, thermal):
    aid = thermal["id"]
    r = c.get(f"/api/v1/analyses/{aid}/comparison", params={"baseline": aid})
    assert r.status_code == 409 and "by temperature" in r.json()["detail"], r.text
    dev = c.post("/api/v1/devices", json={"name": "thermal-imu", "port": "/dev/null", "protocol": "csv"},
                 headers=srv.auth).json()
    r = c.put(f"/api/v1/devices/{dev['id']}/baseline", json={"analysis_id": aid}, headers=srv.auth)
    assert r.status_code == 422 and "by temperature" in r.json()["detail"], r.text


@pytest.mark.parametrize("route,body", [
    ("/api/v1/analyses", {"run_id": 1}),
    ("/api/v1/runs", {"device_id": 1, "duration_s": 10, "analyse": True}),
    ("/api/v1/schedules", {"device_id": 1, "name": "night", "cron": "0 22 * * *", "duration_s": 3600}),
])
@pytest.mark.parametrize("options,says", [
    ({"bins": "plateaus"}, "needs by_temperature true"),
    ({"by_temperature": True, "bins": "ramp"}, "'bins' must be auto, plateaus or a bin width"),
    ({"by_temperature": True, "bias_degree": 9}, "'bias_degree' must be an integer from 0 to 5"),
    ({"by_temperature": "yes"}, "'by_temperature' must be true or false"),
])
def test_bad_thermal_options_are_422_naming_them(srv, c, route, body, options, says):
    r = c.post(route, json={**body, "options": options}, headers=srv.auth)
    assert r.status_code == 422 and says in r.text, (route, r.text)


def test_a_recording_without_temperature_fails_with_one_line(srv, c, tmp_path):
    from tests.service.conftest import write_csv

    path = write_csv(tmp_path / "no_temp.csv", minutes=3)
    run = c.post("/api/v1/runs/upload", files={"file": (path.name, path.read_bytes())}, headers=srv.auth).json()
    r = c.post("/api/v1/analyses", json={"run_id": run["id"], "options": {"by_temperature": True}}, headers=srv.auth)
    a = wait_analysis(c, r.json()["id"])
    assert a["state"] == "failed" and "no temperature column" in a["error"] and "\n" not in a["error"], a
