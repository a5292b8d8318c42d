"""GET /devices: each device's baseline and last ended recording come from one query each for the
whole list (not two per device), and an ended run's manifest is read once, again only when it
changes; the figures are those of the newest ended recording of each device. Run against a real
SQLite file and a real PostgreSQL schema, in a process of its own (the settings are read at import)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.service.conftest import database

CODE = r"""
import json, sys
from sqlalchemy import event
from imunoise.service import db
from imunoise.service.api.routes import devices as routes
from imunoise.service.config import settings
from imunoise.service.models import Analysis, Baseline, Device, Run

db.upgrade()
opened = []
real_open = open
def counting_open(path, *a, **k):  # the route module's own name for open: its manifest reads
    opened.append(str(path))
    return real_open(path, *a, **k)
routes.open = counting_open

expect = {}
with db.session_scope() as s:
    for i in range(int(sys.argv[1])):
        dev = Device(name=f"imu{i}", port="/dev/null", protocol="csv")
        s.add(dev)
        s.flush()
        ended = []
        for k, state in enumerate(("done", "interrupted", "failed")[: 1 + i % 3]):  # ended ones, the newest last
            d = settings.runs_dir / f"d{i}r{k}"
            d.mkdir(parents=True)
            (d / "manifest.json").write_text(json.dumps({"temperature": 20.0 + i + k / 10, "gaps": [[1, 2]] * 900}))
            r = Run(device_id=dev.id, kind="recording", state=state, path=d.name, samples=1000 * (k + 1), rate_hz=100.0)
            s.add(r)
            s.flush()
            ended.append(r)
        # newer rows that are not an ended recording of this device: never its last run
        s.add(Run(device_id=dev.id, kind="recording", state="recording", path=f"d{i}live"))
        s.add(Run(device_id=dev.id, kind="upload", state="done", path=f"d{i}up", samples=5))
        s.flush()
        last = ended[-1]
        expect[dev.id] = {"run": last.id, "samples": last.samples, "temperature": 20.0 + i + (len(ended) - 1) / 10}
        if i % 2 == 0:
            a = Analysis(run_id=last.id, state="done", progress=1.0, options={})
            s.add(a)
            s.flush()
            s.add(Baseline(device_id=dev.id, analysis_id=a.id, thresholds={}))
            expect[dev.id]["baseline"] = a.id
        else:
            expect[dev.id]["baseline"] = None

statements = []
event.listen(db.engine(), "before_cursor_execute", lambda *a, **k: statements.append(a[2]))

def listed():
    statements.clear()
    opened.clear()
    with db.session_scope() as s:
        rows = routes.list_devices(s, limit=1000, offset=0)
        out = [{"id": o.id, "run": o.last_run.id, "samples": o.last_run.samples,
                "temperature": o.last_run.temperature, "baseline": o.baseline_analysis_id} for o in rows]
    return out, len([q for q in statements if q.lstrip().upper().startswith("SELECT")]), len(opened)

first, q1, o1 = listed()
second, q2, o2 = listed()
# a manifest rewritten: read again, the others not
m = settings.runs_dir / "d0r0" / "manifest.json"
m.write_text(json.dumps({"temperature": -5.5}))
third, q3, o3 = listed()
one = None
with db.session_scope() as s:
    one = routes.out(s, s.get(Device, first[0]["id"])).last_run.temperature
print(json.dumps({"first": first, "second": second, "third": third, "queries": [q1, q2, q3],
                  "opened": [o1, o2, o3], "expect": {str(k): v for k, v in expect.items()}, "one": one}))
"""


def _run(tmp_path, url, n):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    env["IMUNOISE_DATA_DIR"] = str(tmp_path / f"data{n}")
    if url:
        env["IMUNOISE_DATABASE_URL"] = url
    p = subprocess.run([sys.executable, "-c", CODE, str(n)], capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("kind", ["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def test_the_device_list_costs_the_same_queries_for_any_number_of_devices(tmp_path, kind):
    counts = {}
    for n in (3, 30):
        with database(kind, tmp_path) as url:
            out = _run(tmp_path, url, n)
        counts[n] = out["queries"]
        assert len(out["first"]) == n
        for row in out["first"]:
            want = out["expect"][str(row["id"])]
            assert (row["run"], row["samples"], row["baseline"]) == (want["run"], want["samples"], want["baseline"])
            assert row["temperature"] == pytest.approx(want["temperature"])
        assert out["second"] == out["first"]
        assert out["opened"][0] == n and out["opened"][1] == 0  # each manifest read once, then remembered
        assert out["opened"][2] == 1  # the one that changed, read again
        assert out["third"][0]["temperature"] == -5.5 and out["one"] == -5.5
        assert out["third"][1:] == out["first"][1:]
    assert counts[3] == counts[30], counts  # not one more query per device
    assert counts[30][0] <= 3, counts
