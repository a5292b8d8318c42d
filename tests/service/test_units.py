"""Pieces of the service that need no server: file-name sanitising, settings, baseline verdicts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imunoise.service.baselines import compare, thresholds_of
from imunoise.service.config import Settings
from imunoise.service.security import hash_token, inside, safe_filename


@pytest.mark.parametrize("raw, want", [
    ("run.csv", "run.csv"),
    ("../../etc/passwd", "passwd"),
    ("..\\..\\windows\\system.ini", "system.ini"),
    ("/abs/path/x.parquet", "x.parquet"),
    (".hidden", "hidden"),
    ("..", "upload.bin"),
    ("", "upload.bin"),
    (None, "upload.bin"),
    ("mes données 2024.csv", "mes_donnees_2024.csv"),
    ("a\x00b.csv", "a_b.csv"),
    ("x" * 300 + ".ulg", "x" * 116 + ".ulg"),
])
def test_safe_filename(raw, want):
    assert safe_filename(raw) == want


def test_inside_refuses_escapes(tmp_path):
    assert inside(tmp_path, "a", "b.csv") == (tmp_path / "a" / "b.csv").resolve()
    for bad in ("../x", "/etc/passwd", "a/../../x"):
        with pytest.raises(ValueError):
            inside(tmp_path, bad)
    (tmp_path / "link").symlink_to("/etc")
    with pytest.raises(ValueError):
        inside(tmp_path, "link", "passwd")


def test_settings_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("IMUNOISE_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("IMUNOISE_CORS_ORIGINS", "https://a.example, https://b.example")
    monkeypatch.setenv("IMUNOISE_DATABASE_URL", "postgresql://u@h:5432/d")
    monkeypatch.setenv("IMUNOISE_BROKER_URL", "")
    s = Settings()
    assert s.cors_origins == ["https://a.example", "https://b.example"]
    assert s.db_url == "postgresql+psycopg://u@h:5432/d" and s.broker_url is None
    monkeypatch.delenv("IMUNOISE_DATABASE_URL")
    assert Settings().db_url == f"sqlite:///{(tmp_path / 'imunoise.db').resolve()}"
    monkeypatch.setenv("IMUNOISE_AUTH", "sometimes")
    with pytest.raises(ValueError):
        Settings()


def test_defaults_are_safe():
    s = Settings(_env_file=None)
    assert s.cors_origins == [] and s.auth == "writes" and s.host == "127.0.0.1" and s.data_dir == Path("./data")


def test_token_hash_is_sha256():
    import hashlib

    assert hash_token("imn_x") == hashlib.sha256(b"imn_x").hexdigest()
    assert hash_token("imn_x") != hash_token("imn_y")


def _res(**terms):
    return {"channels": {"gx": {"terms": {k: {"value": v, "lo": v * 0.9 if v else None, "hi": v * 1.1 if v else None,
                                              "unit": "u"} for k, v in terms.items()}}}}


def test_baseline_verdicts():
    base = _res(N=1.0, B=1.0, K=None, Q=1.0, R=1.0)
    same = compare(_res(N=1.05, B=1.3, K=2.0, Q=1.5, R=0.5), base, None)
    assert same["passed"] and same["channels"]["gx"]["K"]["status"] == "n/a"
    assert same["channels"]["gx"]["N"]["change"] == pytest.approx(0.05)
    worse = compare(_res(N=2.0, B=1.0, K=None, Q=1.0, R=1.0), base, None)
    assert not worse["passed"] and worse["failed"] == ["gx.N"] and worse["channels"]["gx"]["N"]["overlap"] is False
    strict = compare(_res(N=1.05, B=1.0, K=None, Q=1.0, R=1.0), base, {"N": 0.01})
    assert strict["failed"] == ["gx.N"]
    assert thresholds_of({"default": 0.3, "N": 0.1}) == {"Q": 0.3, "N": 0.1, "B": 0.3, "K": 0.3, "R": 0.3}


def test_baseline_verdict_is_inconclusive_when_nothing_was_compared():
    """No term with a value on both sides: the verdict is None with a reason, never a pass."""
    empty = {"channels": {"gx": {"terms": {}}}}
    for new, base in ((empty, empty), ({"channels": {}}, {"channels": {}}), ({}, {}),
                      (_res(N=1.0), _res(N=None, B=None)),  # the baseline has no value to compare with
                      (_res(N=1.0), {"channels": {"gy": {"terms": {}}}})):
        v = compare(new, base, None)
        assert v["passed"] is None and v["compared"] == 0 and v["failed"] == [], (new, base, v)
        assert v["reason"].startswith("inconclusive"), v["reason"]
    ok = compare(_res(N=1.0), _res(N=1.0), None)
    assert ok["passed"] is True and ok["compared"] == 1 and "1 term" in ok["reason"]
    from imunoise.service.schemas import Comparison  # what the route answers with: null is a valid verdict

    assert Comparison(analysis_id=2, baseline_analysis_id=1, device_id=None, **compare(empty, empty, None)).passed is None


def test_baseline_term_missing_from_the_new_analysis_fails():
    """A term the baseline has and the new analysis lacks (its fit failed, the channel was not
    analysed) is 'missing', a failure: what the baseline pinned down is no longer checked."""
    base = _res(N=1.0, B=1.0)
    failed_fit = {"channels": {"gx": {"terms": {
        "N": {"value": 1.0, "lo": 0.9, "hi": 1.1},
        "B": {"value": None, "lo": None, "hi": None, "status": "not_fitted", "reason": "no fit: too few taus"}}}}}
    v = compare(failed_fit, base, None)
    assert v["passed"] is False and v["failed"] == ["gx.B"] and v["missing"] == ["gx.B"], v
    b = v["channels"]["gx"]["B"]
    assert b["status"] == "missing" and b["change"] is None and "not_fitted" in b["reason"]
    assert v["channels"]["gx"]["N"]["status"] == "pass" and "gx.B" in v["reason"]
    for new in ({"channels": {"gx": {"terms": {}}}}, {"channels": {}}, {}):  # terms, or the channel, gone
        v = compare(new, base, None)
        assert v["passed"] is False and sorted(v["missing"]) == ["gx.B", "gx.N"], (new, v)
        assert v["channels"]["gx"]["N"]["status"] == "missing"
    # a term only the new analysis has is n/a (nothing to compare with), not a failure
    v = compare(_res(N=1.0, K=3.0), _res(N=1.0, K=None), None)
    assert v["passed"] is True and v["channels"]["gx"]["K"]["status"] == "n/a"


def test_baseline_term_now_only_an_upper_limit_is_bounded_or_missing():
    """Q and R are often only upper limits: a limit within the threshold above the baseline value
    is a pass ('bounded': the term cannot have grown beyond it); a higher limit is 'missing'."""
    base = _res(N=1.0, R=2.0)

    def new(hi):
        return {"channels": {"gx": {"terms": {
            "N": {"value": 1.0, "lo": 0.9, "hi": 1.1},
            "R": {"value": None, "lo": 0.0, "hi": hi, "status": "upper_limit", "reason": "not resolved"}}}}}

    v = compare(new(3.5), base, None)  # R threshold 100 %: up to 4.0
    assert v["passed"] is True and v["channels"]["gx"]["R"]["status"] == "bounded" and v["compared"] == 2, v
    from imunoise.service.schemas import Comparison  # what the route answers with must accept it

    assert Comparison(analysis_id=2, baseline_analysis_id=1, device_id=None, **v).channels["gx"]["R"].status == "bounded"
    v = compare(new(5.0), base, None)
    assert v["passed"] is False and v["missing"] == ["gx.R"], v


@pytest.mark.parametrize("schema, base", [
    ("AnalysisCreate", {"run_id": 1}),
    ("RunStart", {"device_id": 1, "analyse": True}),
    ("ScheduleCreate", {"name": "n", "device_id": 1, "at": "22:00", "duration_s": 60}),
    ("ScheduleUpdate", {}),
])
def test_analysis_options_never_name_a_file(schema, base):
    """Every body that carries analysis options refuses the ones that are paths (calibration)."""
    import pydantic

    from imunoise.service import schemas

    model = getattr(schemas, schema)
    assert model(**base, options={"trim_warmup": True}).options == {"trim_warmup": True}
    for bad in ({"calibration": "/etc/passwd"}, {"path": "/etc"}, {"../x": 1}):
        with pytest.raises(pydantic.ValidationError, match="not an analysis option"):
            model(**base, options=bad)


def test_analysis_options_are_those_of_the_pipeline():
    """The options a request may set are the ones analysis.pipeline.analyze documents and takes
    (plus analyze_path's read_options); every other name is a 422 naming the valid ones."""
    import inspect
    import re

    import pydantic

    from imunoise.analysis import pipeline
    from imunoise.analysis.deviation.taus import KEYWORDS
    from imunoise.analysis import thermal
    from imunoise.service.schemas import ANALYSIS_OPTIONS, TAU_KEYWORDS, THERMAL_OPTIONS, AnalysisCreate

    params = re.findall(r"^    (\w+) : ", inspect.getdoc(pipeline.analyze).replace("\n", "\n    "), re.M)
    by_t = {"by_temperature", *THERMAL_OPTIONS}
    assert set(params) - {"recording", "progress"} == set(ANALYSIS_OPTIONS) - {"read_options"} - by_t
    # the segmentation options are those of analysis.thermal.options_from, which analyze_path takes as by_temperature
    assert set(THERMAL_OPTIONS) == set(inspect.signature(thermal.options_from).parameters)
    assert "read_options" in inspect.signature(pipeline.analyze_path).parameters
    assert set(TAU_KEYWORDS) == set(KEYWORDS)
    valid = {"channels": ["gx", "gy"], "trim_warmup": True, "full_scale": {"gx": 8.7}, "taus": "decade",
             "max_tau_fraction": 0.25, "fit_lines": False, "terms": ["N", "K"]}
    assert set(valid) | {"read_options"} | by_t == set(ANALYSIS_OPTIONS)
    for k, v in valid.items():  # analyze checks the names before it looks at the recording
        with pytest.raises(Exception) as e:
            pipeline.analyze(None, **{k: v})
        assert "unknown option" not in str(e.value), (k, e.value)
    with pytest.raises(TypeError, match="unknown option"):
        pipeline.analyze(None, nonsense=1)
    assert AnalysisCreate(run_id=1, options={**valid, "read_options": {"segments": 2}}).options["taus"] == "decade"
    for bad, says in [({"nonsense": 1}, "not an analysis option: 'nonsense'; valid options: channels, trim_warmup"),
                      ({"_consume": True}, "not an analysis option: '_consume'"),
                      ({"trim_warmup": "yes"}, "'trim_warmup' must be true or false, not 'yes'"),
                      ({"taus": "weekly"}, "'taus' must be one of octave"), ({"taus": [1, -2]}, "'taus'"),
                      ({"max_tau_fraction": 2}, "'max_tau_fraction' must be a number in (0, 1]"),
                      ({"terms": ["N", "X"]}, "'terms'"), ({"terms": "NK"}, "'terms'"), ({"channels": 3}, "'channels'"),
                      ({"full_scale": {"gx": "big"}}, "'full_scale'"),
                      ({"read_options": {"progress": 1}}, "'read_options'"), ({"read_options": [1]}, "'read_options'")]:
        with pytest.raises(pydantic.ValidationError) as e:
            AnalysisCreate(run_id=1, options=bad)
        assert says in str(e.value), (bad, str(e.value))


def test_upload_that_cannot_be_stored_is_507(tmp_path):
    """A write error while an upload streams to disk (here the file size limit, as a full disk would)
    is the server's 507, not the client's 'malformed multipart body' 400; no partial file stays."""
    import subprocess
    import sys

    code = r"""
import asyncio, resource, signal, sys
from pathlib import Path
from fastapi import HTTPException
from starlette.requests import Request
from imunoise.service import uploads

signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail with EFBIG instead
resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))
body = (b'--B\r\nContent-Disposition: form-data; name="file"; filename="a.csv"\r\n\r\n' + b"x" * 20000
        + b"\r\n--B--\r\n")
chunks = [body[i:i + 1000] for i in range(0, len(body), 1000)]

async def receive():
    return {"type": "http.request", "body": chunks.pop(0), "more_body": bool(chunks[1:])}

scope = {"type": "http", "method": "POST", "headers": [(b"content-type", b"multipart/form-data; boundary=B")]}
try:
    asyncio.run(uploads.receive(Request(scope, receive), Path(sys.argv[1]), 10**9))
    print("stored")
except HTTPException as e:
    print(e.status_code, e.detail)
"""
    p = subprocess.run([sys.executable, "-c", code, str(tmp_path / "tmp")], capture_output=True, text=True, timeout=60)
    assert p.stdout.startswith("507 cannot store the upload"), p.stdout + p.stderr
    assert list((tmp_path / "tmp").iterdir()) == []


def test_analysis_job_names_no_server_path(tmp_path, csv_small):
    """A job's progress messages, its error and the stored result's source name the recording
    relative to the data directory (runs/<id>/a.csv), never by its absolute path on the server."""
    import json
    import os
    import subprocess
    import sys

    from tests.service.conftest import has_pipeline

    if not has_pipeline():
        pytest.skip("analysis.pipeline not installed yet")
    code = r"""
import json, shutil, sys
from imunoise.service import db, jobs
from imunoise.service.config import settings
from imunoise.service.models import Analysis, Run

db.upgrade()
msgs = []
report = jobs._Beat.report
jobs._Beat.report = lambda self, f, m="": (msgs.append(m), report(self, f, m))[1]
ids = []
for name, src in (("a.csv", sys.argv[1]), ("tiny.csv", None)):
    d = settings.runs_dir / name.split(".")[0]
    d.mkdir(parents=True)
    if src:
        shutil.copy(src, d / name)
    else:
        (d / name).write_text("t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n0.01,x,y,z,a,b,c\n")  # the reader names the file
    with db.session_scope() as s:
        r = Run(kind="upload", state="done", path=f"{d.name}/{name}", filename=name, format="csv")
        s.add(r)
        s.flush()
        a = Analysis(run_id=r.id, state="queued", progress=0.0, options={}, message="queued")
        s.add(a)
        s.flush()
        ids.append(a.id)
states = [jobs.execute_analysis(i) for i in ids]
with db.session_scope() as s:
    rows = [s.get(Analysis, i) for i in ids]
    out = {"states": states, "msgs": msgs, "errors": [a.error for a in rows], "result": rows[0].result}
print(json.dumps(out))
"""
    data = tmp_path / "data"
    env = {k: v for k, v in os.environ.items() if not k.startswith("IMUNOISE_")}
    env.update(IMUNOISE_DATA_DIR=str(data), IMUNOISE_JOB_HEARTBEAT_S="0.2")
    p = subprocess.run([sys.executable, "-c", code, str(csv_small)], capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["states"] == ["done", "failed"], out["errors"]
    root = str(data.resolve())
    assert "reading runs/a/a.csv" in out["msgs"], out["msgs"][:5]
    assert not [m for m in out["msgs"] if root in m]
    assert out["errors"][1] and root not in out["errors"][1] and "runs/tiny/tiny.csv" in out["errors"][1], out["errors"]
    assert root not in out["result"]
    assert json.loads(out["result"])["source"] == "runs/a/a.csv"
    # IMUNOISE_MEMORY_LIMIT: the job reads the recording in blocks (issue #23), to the same result
    env.update(IMUNOISE_DATA_DIR=str(tmp_path / "data2"), IMUNOISE_MEMORY_LIMIT="1")
    p = subprocess.run([sys.executable, "-c", code, str(csv_small)], capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    out2 = json.loads(p.stdout.strip().splitlines()[-1])
    assert out2["states"] == ["done", "failed"], out2["errors"]
    mem, blk = json.loads(out["result"]), json.loads(out2["result"])
    assert mem["engine"]["path"] == "in_memory" and blk["engine"]["path"] == "chunked"
    assert blk["checks"] == mem["checks"] and blk["samples"] == mem["samples"]
    for c in mem["channels"]:
        assert {t: v["status"] for t, v in blk["channels"][c]["terms"].items()} == \
            {t: v["status"] for t, v in mem["channels"][c]["terms"].items()}
        np.testing.assert_allclose(blk["channels"][c]["adev"], mem["channels"][c]["adev"], rtol=1e-12)


def test_scrub_takes_the_data_dir_out_of_paths(monkeypatch, tmp_path):
    from imunoise.service import jobs

    monkeypatch.setattr(jobs.settings, "data_dir", tmp_path / "data")
    root = str((tmp_path / "data").resolve())
    assert jobs.scrub(f"reading {root}/runs/x/a.csv") == "reading runs/x/a.csv"
    assert jobs.scrub(f"[Errno 2] No such file: '{root}//runs/x'") == "[Errno 2] No such file: 'runs/x'"
    assert jobs.scrub(f"cannot write {root}") == "cannot write DATA_DIR"
    assert jobs.scrub(f"{root}2/other") == f"{root}2/other"  # another directory that only starts alike
