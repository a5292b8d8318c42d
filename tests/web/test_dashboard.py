"""The dashboard end to end in headless Chromium against a real `imunoise serve`: the overview lists
the simulated device with its live state, an upload through the page produces an analysis whose
plots have the expected traces, exports download, the baseline button works, every listed analysis
gets its verdict (pass, fail or inconclusive), a 12 h analysis draws fast from its stored curve,
analyses compare (labelled with device, date and temperature), a schedule is created, paused and
edited, a bad token shows the API's own message, a calibration file is shown with its temperature
model, the keyboard reaches everything, and nothing is fetched from anywhere but the service. Every page is photographed at 1280 and 800 px (out/screenshots/) and must not be wider
than the window at either width."""

from __future__ import annotations

import datetime as dt
import json
import math
import re
import time

import httpx
import pytest
import yaml

from tests.web.conftest import SHOTS, store_analysis, wait_analysis, wait_for, write_csv

AXIS = {"x": "#d62728", "y": "#2ca02c", "z": "#1f77b4"}
CHANNELS = {"gyro": ["gx", "gy", "gz"], "accel": ["ax", "ay", "az"]}
DEG_H = 180 / math.pi * 3600
BAD = "imn_not-a-real-token"

TRACES = """id => {
  const gd = document.getElementById(id);
  if (!gd || !gd.data) return null;
  return gd.data.map(t => ({name: t.name, meta: t.meta || {}, type: t.type, x: Array.from(t.x || []), y: Array.from(t.y || []),
    line: (t.line || {}).color || null, marker: (t.marker || {}).color || null, fill: t.fill || null, fillcolor: t.fillcolor || null}));
}"""


def open_page(page, lab, hash_="#/", token=None):
    tok = lab.token if token is None else token
    page.add_init_script(f"localStorage.setItem('imunoise.token', {json.dumps(tok)})")
    page.goto(f"{lab.url}/{hash_}")
    page.wait_for_selector("main[data-ready=true]")


def nav(page, hash_, name):
    page.evaluate("h => { location.hash = h; }", hash_)
    page.wait_for_selector(f"main[data-page={name}][data-ready=true]")


def shots(page, name):
    """Screenshots at 1280 and 800 px; the page must fit the window's width at both."""
    for w in (1280, 800):
        page.set_viewport_size({"width": w, "height": 900})
        page.wait_for_timeout(350)  # plotly relayouts on resize
        over = page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
        assert over <= 0, f"{name} at {w} px is {over} px wider than the window"
        page.screenshot(path=str(SHOTS / f"{name}-{w}.png"), full_page=True)
    page.set_viewport_size({"width": 1280, "height": 900})


def number(text: str) -> float:
    """A number as the page prints it: "-0.154", "2.44×10⁻⁴"."""
    sup = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")
    m, _, e = text.strip().replace("−", "-").partition("×10")
    return float(m) * 10 ** int(e.translate(sup)) if e else float(m)


def rgb(hexcolor: str) -> tuple[int, int, int]:
    n = int(hexcolor[1:], 16)
    return (n >> 16) & 255, (n >> 8) & 255, n & 255


def analysis_json(lab, aid) -> dict:
    with lab.client() as c:
        a = c.get(f"/api/v1/analyses/{aid}").json()
    assert a["state"] == "done", a
    return a["result"]


def as_exported(lab, aid, result: dict) -> dict:
    """The analysis as the service exports it: with the device and run it knows (the header's)."""
    with lab.client() as c:
        run = c.get(f"/api/v1/runs/{c.get(f'/api/v1/analyses/{aid}').json()['run_id']}").json()
        dev = c.get(f"/api/v1/devices/{run['device_id']}").json() if run["device_id"] else None
    out = dict(result)
    if not out.get("device") and dev:
        out["device"] = {k: v for k, v in (("name", dev["name"]), ("model", dev["model"]),
                                           ("serial", dev["serial_number"])) if v}
    if not out.get("run"):
        out["run"] = {"run_id": f"{run['id']}" + (f" ({run['filename']})" if run["filename"] else "")}
    return out


def clipped_tables(page, within="main"):
    """Captions (or first headers) of the tables in ``within`` wider than their scrolling wrapper."""
    return page.evaluate("""sel => [...document.querySelectorAll(`${sel} .table-wrap`)]
      .filter(w => w.scrollWidth > w.clientWidth + 1)
      .map(w => { const t = w.querySelector('table'); const c = t && (t.querySelector('caption') || t.querySelector('th'));
                  return `${c ? c.innerText : '?'}: ${w.scrollWidth} > ${w.clientWidth} px`; })""", within)


def need(lab, key):
    if key not in lab.shared:
        pytest.fail(f"an earlier test did not leave {key!r} (see its failure)")
    return lab.shared[key]


# -- upload and the analysis page ---------------------------------------------------------------
def test_upload_produces_analysis_with_expected_traces(page, lab):
    open_page(page, lab, "#/upload")
    page.select_option("select[name=device_id]", label="sim-imu")
    page.set_input_files("#upload-file", str(lab.paths["static"]))
    assert "static.csv" in page.inner_text("#file-hint")
    shots(page, "upload")
    # the progress bars: record what the page shows while the upload and the analysis run
    page.evaluate("""() => { window.__progress = [];
      new MutationObserver(() => { for (const p of document.querySelectorAll('progress')) if (p.hasAttribute('value')) window.__progress.push([p.getAttribute('aria-label'), p.value]); })
        .observe(document.querySelector('main'), {subtree: true, attributes: true, childList: true}); }""")
    page.click("#upload-form button[type=submit]")
    page.wait_for_function("location.hash.startsWith('#/analyses/')", timeout=90_000)
    page.wait_for_selector("main[data-page=analysis][data-ready=true][data-traces]", timeout=30_000)
    aid = int(page.evaluate("location.hash").split("/")[-1])
    lab.shared["aid"] = aid

    with lab.client() as c:
        a = c.get(f"/api/v1/analyses/{aid}").json()
        run = c.get(f"/api/v1/runs/{a['run_id']}").json()
    assert run["format"] == "csv" and run["samples"] == 60_000 and run["device_id"] == lab.device["id"], run
    result = a["result"]

    for sensor, chans in CHANNELS.items():
        traces = page.evaluate(TRACES, f"plot-{sensor}")
        assert traces, f"no plotly traces in #plot-{sensor}"
        assert {t["meta"]["channel"] for t in traces} == set(chans)
        for c in chans:
            ch = result["channels"][c]
            mine = [t for t in traces if t["meta"]["channel"] == c]
            kinds = {t["meta"]["kind"] for t in mine}
            assert {"adev", "band", "fit", "asymptote", "minimum"} <= kinds, (c, kinds)
            by = {t["meta"]["kind"]: t for t in mine}
            # the stored curve, in SI by default, never the raw samples
            assert by["adev"]["x"] == pytest.approx(ch["tau"]) and by["adev"]["y"] == pytest.approx(ch["adev"])
            n = len(ch["tau"])
            assert by["band"]["fill"] == "toself" and len(by["band"]["x"]) == 2 * n
            assert by["band"]["y"][:n] == pytest.approx(ch["hi"]) and by["band"]["y"][n:] == pytest.approx(ch["lo"][::-1])
            assert by["fit"]["x"] == pytest.approx(ch["fit"]["tau"]) and by["fit"]["y"] == pytest.approx(ch["fit"]["adev"])
            asym = {t["meta"]["term"]: t for t in mine if t["meta"]["kind"] == "asymptote"}
            assert set(asym) == set(ch["fit"]["asymptotes"]) and "N" in asym, (c, set(asym))
            for term, t in asym.items():
                assert t["y"] == pytest.approx(ch["fit"]["asymptotes"][term])
            assert by["minimum"]["x"] == pytest.approx([ch["slope"]["tau_min"]])
            # one colour per axis, the same on every trace of the channel
            color = AXIS[c[-1]]
            assert by["adev"]["marker"] == color and by["fit"]["line"] == color and all(t["line"] == color for t in asym.values())
            assert by["band"]["fillcolor"].startswith("rgba({},{},{},".format(*rgb(color)))

    # the table of terms: both methods with intervals and units
    row = page.locator("table.terms tr[data-channel=gx][data-term=N]")
    text = row.inner_text()
    assert "rad/s/√Hz" in text and "estimated" in text and "(" in text and "…" in text, text
    assert page.locator("#checks").inner_text().count("rate") >= 1

    # the unit switch: deg/h and µg in the plots, human units in the tables
    page.get_by_label("deg/h and µg").check()
    page.wait_for_function("document.querySelector('table.terms tr[data-channel=gx][data-term=N]').innerText.includes('deg/√h')")
    gyro = {t["meta"]["kind"]: t for t in page.evaluate(TRACES, "plot-gyro") if t["meta"]["channel"] == "gx"}
    assert gyro["adev"]["y"] == pytest.approx([v * DEG_H for v in result["channels"]["gx"]["adev"]])
    accel = {t["meta"]["kind"]: t for t in page.evaluate(TRACES, "plot-accel") if t["meta"]["channel"] == "ax"}
    assert accel["adev"]["y"] == pytest.approx([v * 1e6 / 9.80665 for v in result["channels"]["ax"]["adev"]])
    assert "µg/√Hz" in page.locator("table.terms tr[data-channel=ax][data-term=N]").inner_text()
    shots(page, "analysis-lab-units")
    page.get_by_label("SI (rad/s, m/s²)").check()
    page.wait_for_function("document.querySelector('table.terms tr[data-channel=gx][data-term=N]').innerText.includes('rad/s/√Hz')")
    shots(page, "analysis")

    progress = page.evaluate("window.__progress || []")
    assert any(label == "upload progress" for label, _ in progress), progress
    # the page drew from the stored curve: the recording itself was never fetched
    assert not [u for u in lab.requests if re.search(r"/api/v1/runs/\d+/file", u)]


def test_upload_with_reader_options(page, lab, tmp_path):
    """Upload had no place for reader options, so a file without units of its own could not be
    uploaded correctly. The same recording as static.csv, written in deg/s and g with ms
    timestamps, uploaded with the units chosen on the page (time_unit typed as KEY=VALUE), analyses
    as the SI file does, within 1 %; a line that is no KEY=VALUE is refused before anything is sent."""
    import numpy as np

    a = np.loadtxt(lab.paths["static"], delimiter=",", skiprows=1)
    a[:, 0] *= 1e3
    a[:, 1:4] *= 180 / math.pi
    a[:, 4:7] /= 9.80665
    lab_csv = tmp_path / "static_dps_g_ms.csv"
    np.savetxt(lab_csv, a, delimiter=",", header="t,gx,gy,gz,ax,ay,az", comments="", fmt="%.12g")

    open_page(page, lab, "#/upload")
    assert page.locator("#upload-reader-options legend").inner_text().startswith("Reader options")
    assert "choose a format to see them" in page.inner_text("#upload-options-hint")
    page.select_option("select[name=format]", "euroc")  # EuRoC files say their units: no unit choice
    assert page.locator("select[name=gyro_unit]").is_disabled()
    assert "euroc reader takes" in page.inner_text("#upload-options-hint")
    page.select_option("select[name=format]", "csv")
    assert not page.locator("select[name=gyro_unit]").is_disabled()
    assert "gyro_unit" in page.inner_text("#upload-options-hint")
    page.select_option("select[name=gyro_unit]", "deg/s")
    page.select_option("select[name=accel_unit]", "g")
    page.set_input_files("#upload-file", str(lab_csv))
    page.fill("#upload-options", "time unit ms")
    page.click("#upload-form button[type=submit]")
    msg = page.locator("#messages .msg.error").last
    msg.wait_for()
    assert "line 1" in msg.inner_text() and "KEY=VALUE" in msg.inner_text(), msg.inner_text()
    assert page.evaluate("location.hash") == "#/upload"
    page.fill("#upload-options", "# the logger writes ms\ntime_unit=ms")
    shots(page, "upload-options")
    page.click("#upload-form button[type=submit]")
    page.wait_for_function("location.hash.startsWith('#/analyses/')", timeout=90_000)
    page.wait_for_selector("main[data-page=analysis][data-ready=true][data-traces]", timeout=30_000)
    aid = int(page.evaluate("location.hash").split("/")[-1])
    with lab.client() as c:
        run = c.get(f"/api/v1/runs/{c.get(f'/api/v1/analyses/{aid}').json()['run_id']}").json()
        assert run["read_options"] == {"gyro_unit": "deg/s", "accel_unit": "g", "time_unit": "ms"}, run
        assert run["rate_hz"] == pytest.approx(100, rel=1e-6) and run["samples"] == 60_000, run
        # the same recording in SI: the first upload test's analysis, else one made here
        si = lab.shared.get("aid")
        if si is None:
            r = c.post("/api/v1/runs/upload", files={"file": ("static.csv", lab.paths["static"].read_bytes())})
            si = c.post("/api/v1/analyses", json={"run_id": r.json()["id"]}).json()["id"]
            assert wait_analysis(c, si)["state"] == "done"
    got, want = analysis_json(lab, aid), analysis_json(lab, si)
    for ch in ("gx", "gy", "gz", "ax", "ay", "az"):
        for k, t in want["channels"][ch]["terms"].items():
            if t.get("value") is not None:
                assert got["channels"][ch]["terms"][k]["value"] == pytest.approx(t["value"], rel=0.01), (ch, k)


def test_export_downloads(page, lab, tmp_path):
    from imunoise.analysis.export import export

    aid = need(lab, "aid")
    result = as_exported(lab, aid, analysis_json(lab, aid))
    open_page(page, lab, f"#/analyses/{aid}")
    buttons = page.locator("#export-buttons button")
    names = buttons.evaluate_all("bs => bs.map(b => b.dataset.format)")
    assert {"kalibr", "openvins", "vins", "orbslam3", "basalt", "px4", "ardupilot", "matlab", "ros", "json"} <= set(names)
    try:
        with page.expect_download(timeout=10000) as dl:
            page.click("#export-buttons button[data-format=kalibr]")
        d = dl.value
    except Exception:
        print("MESSAGES", page.inner_text("#messages"), page.errors)
        raise
    assert d.suggested_filename == f"analysis-{aid}-imu.yaml"
    path = tmp_path / d.suggested_filename
    d.save_as(path)
    got = yaml.safe_load(path.read_text())
    assert got == yaml.safe_load(export(result, "kalibr"))
    n_gyro = max(result["channels"][c]["terms"]["N"]["value"] for c in CHANNELS["gyro"])
    assert got["gyroscope_noise_density"] == pytest.approx(n_gyro, rel=1e-6)
    page.wait_for_selector(".msg.ok:has-text('Downloaded analysis-')")

    # an option from the form reaches the exporter
    page.click("summary:has-text('Export options')")
    page.get_by_label("three axes become").select_option("axis")
    with page.expect_download() as dl:
        page.click("#export-buttons button[data-format=json]")
    d = dl.value
    d.save_as(tmp_path / "noise.json")
    got, want = json.loads((tmp_path / "noise.json").read_text()), json.loads(export(result, "json", combine="axis"))
    assert got.pop("exported") and want.pop("exported")  # a time stamp of its own
    for doc in (got, want):  # which the header's comment repeats (the two exports may be a second apart)
        doc["comment"] = [re.sub(r"exported: \S+", "exported: <time>", ln) for ln in doc["comment"]]
    assert got == want and got["combine"] == "axis"

    # the HTML report is the service's
    href = page.get_attribute("#report-link", "href")
    r = httpx.get(lab.url + href, timeout=60)
    assert r.status_code == 200 and "<html" in r.text.lower()


def test_an_export_the_analysis_says_is_wrong_needs_the_users_word(page, lab, tmp_path):
    # accelerometers in g: the service refuses the export (the message says why); ticking
    # "export despite ..." downloads it, and the file says the warning was accepted
    import numpy as np

    path = write_csv(tmp_path / "in_g.csv", minutes=3, rate=100, seed=4)
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    data[:, 4:] /= 9.80665
    np.savetxt(path, data, delimiter=",", header="t,gx,gy,gz,ax,ay,az", comments="", fmt="%.10g")
    with lab.client() as c:
        r = c.post("/api/v1/runs/upload", files={"file": ("in_g.csv", path.read_bytes())})
        assert r.status_code == 201, r.text
        aid = c.post("/api/v1/analyses", json={"run_id": r.json()["id"]}).json()["id"]
        assert wait_analysis(c, aid)["state"] == "done"
    open_page(page, lab, f"#/analyses/{aid}")
    page.click("#export-buttons button[data-format=matlab]")
    page.wait_for_selector(".msg.error:has-text('the analysis warns that its numbers are wrong')")
    page.click("summary:has-text('Export options')")
    box = page.get_by_label("export despite a warning that the numbers are wrong")
    assert "samples look like g" in page.inner_text("#export-buttons ~ details")
    box.check()
    with page.expect_download(timeout=10000) as dl:
        page.click("#export-buttons button[data-format=matlab]")
    dl.value.save_as(tmp_path / "imu.m")
    assert "[accepted: exported anyway]" in (tmp_path / "imu.m").read_text()


def test_baseline_button_and_comparison(page, lab):
    aid = need(lab, "aid")
    open_page(page, lab, f"#/analyses/{aid}")
    page.get_by_role("button", name="Make this sim-imu's baseline").click()
    page.wait_for_selector(".msg.ok:has-text('is now the baseline')")
    with lab.client() as c:
        b = c.get(f"/api/v1/devices/{lab.device['id']}/baseline").json()
        assert b["analysis_id"] == aid
        # a second recording of the device, with twice the white noise: it must fail against the baseline
        with open(lab.paths["noisier"], "rb") as f:
            r = c.post("/api/v1/runs/upload", files={"file": ("noisier.csv", f)}, data={"device_id": str(lab.device["id"])})
        assert r.status_code == 201, r.text
        r = c.post("/api/v1/analyses", json={"run_id": r.json()["id"]})
        aid2 = r.json()["id"]
        assert wait_analysis(c, aid2)["state"] == "done"
    lab.shared["aid2"] = aid2
    nav(page, f"#/analyses/{aid2}", "analysis")
    box = page.locator("#baseline-comparison")
    box.wait_for()
    assert "fail" in box.inner_text() and "gx.N" in box.inner_text()


# -- overview -----------------------------------------------------------------------------------
def test_overview_lists_the_simulated_device_live(page, lab):
    aid, aid2 = need(lab, "aid"), need(lab, "aid2")
    open_page(page, lab, "#/")
    card = page.locator("article.device[data-name=sim-imu]")
    card.wait_for()
    # the sparkline fills with one point a second while the device records
    page.wait_for_function("""() => { const ls = document.querySelectorAll('article.device[data-name="sim-imu"] svg.spark polyline');
      return ls.length === 3 && [...ls].every(l => l.getAttribute('points').split(' ').length >= 4); }""", timeout=30_000)
    text = card.inner_text()
    assert "connected" in text and f"recording run {lab.run_id}" in text, text
    stats = dict(zip(card.locator("dt").all_inner_texts(), card.locator("dd").all_inner_texts()))
    assert re.fullmatch(r"\d+(\.\d+)? Hz", stats["measured rate"]) and 80 < float(stats["measured rate"].split()[0]) < 120, stats
    assert int(stats["good frames"].replace(" ", "")) > 100, stats
    assert stats["bad frames"] == "0" and stats["gaps"].endswith("samples"), stats
    assert stats["temperature"].endswith("°C") or stats["temperature"] == "—", stats
    with lab.client() as c:
        live = c.get(f"/api/v1/devices/{lab.device['id']}/live").json()
    assert live["recording"] and len(live["history"]["t"]) >= 4 and len(live["history"]["channels"]["gz"]) == len(live["history"]["t"])

    # work in progress and the latest analyses, with pass/fail against the baseline
    assert f"run {lab.run_id} on sim-imu" in page.inner_text("#work")
    table = page.locator("#latest-analyses")
    page.wait_for_function(f"""() => {{ const t = document.querySelector('#latest-analyses').innerText; return t.includes('#{aid2}') && /fail/.test(t); }}""")
    rows = {r.split("\t")[0]: r for r in table.locator("tbody tr").all_inner_texts()}
    assert "fail" in rows[f"#{aid2}"] and "N" in rows[f"#{aid2}"], rows
    assert "baseline" in rows[f"#{aid}"], rows
    assert "static.csv" in page.inner_text("#runs") and "noisier.csv" in page.inner_text("#runs")
    shots(page, "overview")


def test_the_live_analysis_of_the_recording_updates_without_a_reload(page, lab):
    """The run page (#/runs/ID, linked from the device card) draws the live ADEV with its band per
    sensor, the terms with their intervals and the convergence trend, and redraws them as the live
    analysis refreshes (issue #18); the device page shows the same section."""
    open_page(page, lab, "#/")
    card = page.locator("article.device[data-name=sim-imu]")
    card.wait_for()
    # the card: the live ADEV of the gyros with its band, and the rel of N, B, K per axis
    page.wait_for_function("""() => document.querySelectorAll('article.device[data-name="sim-imu"] svg.live-adev polyline').length === 3""",
                           timeout=30_000)
    fig = card.locator("figure.live-adev-fig").inner_text()
    assert "live Allan deviation" in fig and "gx: N ±" in fig, fig
    assert card.locator("svg.live-adev polygon").count() == 3
    card.locator(f"h3 a[href='#/runs/{lab.run_id}']").click()
    page.wait_for_selector(f"h1:has-text('Run {lab.run_id}')")
    page.wait_for_function("() => document.querySelector('#run-live [data-updated]')", timeout=30_000)
    first = page.evaluate("() => document.querySelector('#run-live [data-updated]').dataset.samples")
    page.wait_for_function(f"() => Number(document.querySelector('#run-live [data-updated]').dataset.samples) > {first}",
                           timeout=30_000)
    kinds = page.evaluate("""() => ['live-gyro', 'live-accel'].map(id => {
      const el = document.getElementById(id); return (el.data || []).map(t => t.meta && `${t.meta.channel}:${t.meta.kind}`); })""")
    for sensor, chans in ((0, ("gx", "gy", "gz")), (1, ("ax", "ay", "az"))):
        for c in chans:
            assert f"{c}:adev" in kinds[sensor] and f"{c}:band" in kinds[sensor], kinds
    n_cells = page.locator("table.live-terms td[data-term=N]")
    assert n_cells.count() == 6
    text = n_cells.first.inner_text()
    assert "deg/√h" in text and "rad/s/√Hz" in text and "±" in text, text
    trend = page.evaluate("() => (document.getElementById('live-trend').data || []).map(t => `${t.meta.channel}:${t.meta.term}`)")
    assert "gx:N" in trend and "az:N" in trend, trend
    assert page.evaluate("() => document.getElementById('live-trend').data[0].x.length") >= 2
    shots(page, "run-live")
    # the device page: the same live section, linked to the run
    open_page(page, lab, f"#/devices/{lab.device['id']}")
    page.wait_for_function("() => document.querySelector('#device-live-run[data-updated]')", timeout=30_000)
    assert page.locator(f"#h-dev-live-run a[href='#/runs/{lab.run_id}']").count() == 1
    assert page.evaluate("() => (document.getElementById('live-gyro').data || []).length") >= 6


INCONCLUSIVE = "no term has a value in both analyses"


def inconclusive_comparison(page, aid, baseline_id, device_id):
    """The comparison of ``aid`` answered as the service answers when it can compare no term:
    passed null, with the reason (the verdict the service's baselines give then)."""
    body = {"analysis_id": aid, "baseline_analysis_id": baseline_id, "device_id": device_id, "passed": None,
            "failed": [], "reason": INCONCLUSIVE, "channels": {}}
    page.route(f"**/api/v1/analyses/{aid}/comparison",
               lambda route: route.fulfill(status=200, content_type="application/json", body=json.dumps(body)))


def test_overview_judges_every_listed_analysis(page, lab):
    """All of the latest analyses shown get their verdict against the baseline (the 13th to 15th
    rows once stayed at '…'), and an inconclusive comparison (passed null) is no pass."""
    aid, aid2 = need(lab, "aid"), need(lab, "aid2")
    passing, failing = analysis_json(lab, aid), analysis_json(lab, aid2)
    with lab.client() as c:
        run_id = c.get(f"/api/v1/analyses/{aid}").json()["run_id"]
    # the 15 newest analyses, all of the baseline's device: even ones as the baseline, odd ones noisier
    ids = [store_analysis(lab, run_id, failing if k % 2 else passing) for k in range(15)]
    odd = ids[0]  # the oldest of them: the 15th row
    inconclusive_comparison(page, odd, aid, lab.device["id"])
    open_page(page, lab, "#/")
    page.wait_for_selector(f"#latest-analyses a[data-key=a-{ids[-1]}]")
    verdicts = {}
    for aid_ in ids:
        cell = page.locator(f"#latest-analyses tbody tr:has(a[data-key=a-{aid_}]) td").nth(5)
        verdicts[aid_] = (cell.inner_text().strip(), cell.locator("[title]").first.get_attribute("title")
                          if cell.locator("[title]").count() else None)
    for k, aid_ in enumerate(ids):
        text, title = verdicts[aid_]
        if aid_ == odd:
            assert text.startswith("inconclusive") and "pass" not in text, (aid_, text)
            assert INCONCLUSIVE in title, title
        elif k % 2:
            assert text.startswith("fail") and "gx.N" in text, (k, aid_, text)
        else:
            assert text.startswith("pass") and f"vs {aid}" in text, (k, aid_, text)
    shots(page, "overview-verdicts")

    # the analysis page says the same, with the reason
    nav(page, f"#/analyses/{odd}", "analysis")
    box = page.locator("#baseline-comparison")
    box.wait_for()
    verdict = box.locator("[data-verdict]")
    assert verdict.get_attribute("data-verdict") == "inconclusive"
    assert "inconclusive" in verdict.inner_text() and INCONCLUSIVE in verdict.inner_text() and "pass" not in verdict.inner_text()
    nav(page, f"#/analyses/{ids[1]}", "analysis")
    page.wait_for_selector("#baseline-comparison [data-verdict=fail]")
    assert "gx.N" in page.inner_text("#baseline-comparison")


def test_compare_overlays_and_ratios(page, lab):
    aid, aid2 = need(lab, "aid"), need(lab, "aid2")
    open_page(page, lab, f"#/compare?ids={aid},{aid2}")
    page.wait_for_selector("main[data-traces]")
    page.wait_for_selector("#ratio-table")
    traces = page.evaluate(TRACES, "plot-compare")
    adev = [t for t in traces if t["meta"]["kind"] == "adev"]
    assert {(t["meta"]["analysis"], t["meta"]["channel"]) for t in adev} == {(a, c) for a in (aid, aid2) for c in CHANNELS["gyro"]}
    first = {t["meta"]["channel"]: t["marker"] for t in adev if t["meta"]["analysis"] == aid}
    second = {t["meta"]["channel"]: t["marker"] for t in adev if t["meta"]["analysis"] == aid2}
    assert first == {c: AXIS[c[-1]] for c in CHANNELS["gyro"]} and all(second[c] != first[c] for c in first)
    row = page.locator("#ratio-table tr[data-channel=gx][data-term=N] td.ratio").inner_text()
    ratio = float(re.match(r"×(\d+(\.\d+)?)", row).group(1))
    assert ratio == pytest.approx(2.0, rel=0.15) and "fail" in row, row
    page.get_by_label("accelerometers").check()
    page.wait_for_function("document.getElementById('plot-compare').data.some(t => t.meta.channel === 'ax')")
    page.wait_for_selector("#ratio-table tr[data-channel=ax][data-term=N]")
    shots(page, "compare")


def test_a_12_hour_analysis_draws_fast_from_its_stored_curve(page, lab, tmp_path):
    """The page of a 12 h analysis (the pipeline's result for a simulated 12 h, 200 Hz recording,
    stored as the worker stores one) draws its plots within a few seconds, from the stored curve:
    no request fetches the recording, though the run has a file the service would serve."""
    lab.long_thread.join(300)
    if "path" not in lab.long:
        pytest.fail(f"making the 12 h result failed: {lab.long.get('error', 'timed out')}")
    result = json.loads(lab.long["path"].read_text())
    assert result["duration_s"] == pytest.approx(12 * 3600) and result["samples"] == 12 * 3600 * 200
    assert all(len(ch["tau"]) >= 22 and len(ch["fit"]["tau"]) == 120 for ch in result["channels"].values())
    rec = write_csv(tmp_path / "twelve-hours.csv", minutes=1, rate=100, seed=5)
    with lab.client() as c:
        with open(rec, "rb") as f:
            r = c.post("/api/v1/runs/upload", files={"file": ("twelve-hours.csv", f)}, data={"device_id": str(lab.device["id"])})
        assert r.status_code == 201, r.text
        run_id = r.json()["id"]
        aid = store_analysis(lab, run_id, result)
        assert c.get(f"/api/v1/runs/{run_id}/file").status_code == 200  # there is a recording to fetch
        stored = c.get(f"/api/v1/analyses/{aid}")
    assert stored.json()["result"]["duration_s"] == pytest.approx(12 * 3600) and len(stored.content) > 100_000
    lab.shared["aid12"] = aid

    first = len(lab.requests)
    page.add_init_script(f"localStorage.setItem('imunoise.token', {json.dumps(lab.token)})")
    t0 = time.perf_counter()
    page.goto(f"{lab.url}/#/analyses/{aid}")
    page.wait_for_selector("main[data-page=analysis][data-ready=true][data-traces]", timeout=20_000)
    seconds = time.perf_counter() - t0
    assert seconds < 5.0, f"the plots of a 12 h analysis took {seconds:.1f} s"
    for sensor, chans in CHANNELS.items():
        traces = page.evaluate(TRACES, f"plot-{sensor}")
        for c in chans:
            by = {t["meta"]["kind"]: t for t in traces if t["meta"]["channel"] == c}
            ch = result["channels"][c]
            assert by["adev"]["x"] == pytest.approx(ch["tau"]) and by["adev"]["y"] == pytest.approx(ch["adev"])
            assert by["fit"]["x"] == pytest.approx(ch["fit"]["tau"])
    assert "12 h" in page.inner_text("#summary")
    urls = lab.requests[first:]
    assert any(u.endswith(f"/api/v1/analyses/{aid}") for u in urls), urls
    assert not [u for u in urls if re.search(r"/api/v1/runs/\d+/file", u)], urls
    print(f"12 h analysis ({len(stored.content)} bytes of JSON): plots drawn in {seconds:.2f} s")
    shots(page, "analysis-12h")


def test_compare_labels_name_device_date_and_temperature(page, lab):
    aid, aid12 = need(lab, "aid"), need(lab, "aid12")
    open_page(page, lab, f"#/compare?ids={aid},{aid12}")
    page.wait_for_selector("#ratio-table")
    with lab.client() as c:
        run = c.get(f"/api/v1/runs/{c.get(f'/api/v1/analyses/{aid}').json()['run_id']}").json()
    label = page.locator(f"#compare-picker label[data-analysis='{aid}']").inner_text()
    started = dt.datetime.fromisoformat(run["started_at"] or run["created_at"])
    date = (started if started.tzinfo else started.replace(tzinfo=dt.timezone.utc)).astimezone().strftime("%Y-%m-%d")
    assert f"#{aid} static.csv" in label and "sim-imu" in label and date in label and "10 min" in label, label
    assert "°C" not in label, label  # the recording had no temperature
    # the 12 h recording warmed from 22 to 31 degC: its label gets the range once its result is in
    page.wait_for_function(f"document.querySelector(\"#compare-picker label[data-analysis='{aid12}']\").innerText.includes('°C')")
    label12 = page.locator(f"#compare-picker label[data-analysis='{aid12}']").inner_text()
    assert "sim-imu" in label12 and "22.0 … 31.0 °C" in label12, label12
    opt = page.locator(f"#compare-ref option[value='{aid12}']").inner_text()
    assert "22.0 … 31.0 °C" in opt, opt
    shots(page, "compare-labels")


# -- schedules -----------------------------------------------------------------------------------
def test_schedule_created_paused_and_edited(page, lab):
    open_page(page, lab, "#/schedules")
    page.get_by_label("name").fill("nightly")
    page.get_by_label("device").select_option(label="sim-imu")
    page.fill("input[name=at]", "22:00")
    page.get_by_label("record for (hours)").fill("8")
    page.click("#schedule-submit")
    page.wait_for_selector("#schedules-table tr:has-text('nightly')")
    with lab.client() as c:
        (s,) = [x for x in c.get("/api/v1/schedules").json() if x["name"] == "nightly"]
    assert s["cron"] == "0 22 * * *" and s["duration_s"] == 28800 and s["enabled"] and s["analyse"] and s["next_run_at"], s
    row = page.locator(f"#schedules-table tr[data-schedule='{s['id']}']")
    assert "every day at 22:00" in row.inner_text() and "8 h" in row.inner_text()

    row.get_by_role("button", name="Pause").click()
    page.wait_for_selector(f"#schedules-table tr[data-schedule='{s['id']}'] .badge.paused")
    with lab.client() as c:
        assert c.get(f"/api/v1/schedules/{s['id']}").json()["enabled"] is False

    page.locator(f"#schedules-table tr[data-schedule='{s['id']}']").get_by_role("button", name="Edit").click()
    assert page.get_by_label("name").input_value() == "nightly"
    page.get_by_label("record for (hours)").fill("12")
    page.check("input[name=enabled]")
    page.click("#schedule-submit")
    page.wait_for_selector(".msg.ok:has-text('saved')")
    with lab.client() as c:
        s2 = c.get(f"/api/v1/schedules/{s['id']}").json()
    assert s2["duration_s"] == 43200 and s2["enabled"] is True and s2["cron"] == "0 22 * * *", s2
    # the form is back to a new schedule's defaults
    assert page.is_checked("input[name=analyse]") and page.is_checked("input[name=enabled]")
    assert page.is_checked("input[name=when-mode][value=at]") and page.input_value("input[name=at]") == "22:00"
    page.locator(f"#schedules-table tr[data-schedule='{s['id']}']").get_by_role("button", name="History").click()
    page.wait_for_selector("#schedule-history:has-text('has not fired yet')")
    shots(page, "schedules")


def test_bad_token_shows_the_api_error(page, lab):
    open_page(page, lab, "#/schedules", token="")
    assert "no token" in page.inner_text("#token-state")
    # the token dialog, by keyboard
    page.focus("#token-button")
    page.keyboard.press("Enter")
    page.wait_for_selector("#token-dialog[open]")
    page.keyboard.type(BAD)
    assert page.input_value("#token-input") == BAD
    page.keyboard.press("Enter")
    page.wait_for_selector("#token-state:text-is('token set')")  # the dialog's close event comes after [open] goes
    assert page.evaluate("localStorage.getItem('imunoise.token')") == BAD
    page.get_by_label("name").fill("with a bad token")
    page.click("#schedule-submit")
    msg = page.locator(".msg[data-kind=error]").last
    msg.wait_for()
    detail = httpx.post(lab.url + "/api/v1/schedules", json={"name": "x", "device_id": 1, "at": "22:00", "duration_s": 1},
                        headers={"Authorization": f"Bearer {BAD}"}).json()["detail"]
    assert detail in msg.inner_text() and "401" in msg.inner_text(), msg.inner_text()
    assert msg.get_by_role("button", name="Set API token…").count() == 1
    shots(page, "bad-token")

    # no token at all: the API's other message
    page.click("#token-button")
    page.click("#token-forget")
    page.click("#schedule-submit")
    page.wait_for_selector(".msg[data-kind=error]:has-text('missing API token')")
    with lab.client() as c:
        assert not [x for x in c.get("/api/v1/schedules").json() if x["name"] == "with a bad token"]

    # an error that is not about tokens: the detail of a 422
    open_page(page, lab, f"#/analyses/{need(lab, 'aid')}")
    page.click("summary:has-text('Export options')")
    page.get_by_label("inflate noise by").fill("-3")
    page.click("#export-buttons button[data-format=kalibr]")
    err = page.locator(".msg[data-kind=error]").last
    err.wait_for()
    assert "422" in err.inner_text(), err.inner_text()


# -- calibration ---------------------------------------------------------------------------------
def test_calibration_results(page, lab, tmp_path):
    lab.cal_thread.join(120)
    if "error" in lab.calibration or "path" not in lab.calibration:
        pytest.fail(f"making the CAL.json failed: {lab.calibration.get('error', 'timed out')}")
    doc = json.loads(lab.calibration["path"].read_text())
    open_page(page, lab, "#/calibration")
    page.set_input_files("#cal-file", str(lab.calibration["path"]))
    page.wait_for_selector("#cal-summary")
    poses = doc["fit"]["poses"]
    assert f"{poses} rests" in page.inner_text("#cal-summary")
    acc = page.locator("section[data-sensor=accel]").inner_text()
    assert "±" in acc and "mg" in acc and "ppm" in acc, acc
    gyr = page.locator("section[data-sensor=gyro]").inner_text()
    assert "deg/h" in gyr and "g-sensitivity" in gyr, gyr
    page.wait_for_function("document.getElementById('plot-residuals').data")
    bars = page.evaluate(TRACES, "plot-residuals")
    assert [len(b["x"]) for b in bars] == [poses, poses]
    assert bars[0]["y"] == pytest.approx([v * 1e3 / 9.80665 for v in doc["fit"]["residual_rms"]["accel_per_pose"]])
    assert page.locator("caption:has-text('Residuals per pose') + thead + tbody tr").count() == poses

    # the temperature model of each sensor as tables with their units, not JSON
    assert page.locator("#calibration-result pre").count() == 0
    assert "reference_c" not in page.inner_text("#calibration-result")
    for sensor, si, lab_unit, factor in (("accel", "m/s²/°C", "mg/°C", 1e3 / 9.80665), ("gyro", "rad/s/°C", "deg/h/°C", DEG_H)):
        tm = doc[sensor]["temperature"]
        box = page.locator(f".temperature-model[data-sensor={sensor}]")
        text = box.inner_text()
        assert "reference temperature" in text and f"{tm['reference_c']:.1f} °C" in text, text
        lo, hi = tm["range_c"]
        assert f"{lo:.1f} … {hi:.1f} °C" in text, text
        coef = box.locator(".temperature-coefficients table")
        heads = coef.locator("thead th").all_inner_texts()
        assert heads[:3] == ["axis", f"coefficient ± σ ({si})", f"({lab_unit})"], heads
        rows = coef.locator("tbody tr").all_inner_texts()
        assert len(rows) == 3
        for i, row in enumerate(rows):
            cells = row.split("\t")
            c, sc = tm["polynomial"]["coefficients"][i][0], tm["sigma"]["coefficients"][i][0]
            assert cells[0] == "xyz"[i], cells
            assert number(cells[1].split(" ± ")[0]) == pytest.approx(c, rel=6e-3), (cells, c)
            assert number(cells[2].split(" ± ")[0]) == pytest.approx(c * factor, rel=6e-3), (cells, c)
            assert number(cells[2].split(" ± ")[1]) == pytest.approx(sc * factor, rel=0.05), (cells, sc)
        lut = box.locator(".temperature-lut table")
        assert lut.locator("thead th").first.inner_text() == "T (°C)"
        assert f"x ({si.split('/°C')[0]})" in lut.locator("thead").inner_text()
        lut_rows = lut.locator("tbody tr").all_inner_texts()
        assert len(lut_rows) == len(tm["lut"]["temperature_c"]) >= 5
        first = lut_rows[0].split("\t")
        assert number(first[0]) == pytest.approx(tm["lut"]["temperature_c"][0], rel=5e-3), first
        assert number(first[1]) == pytest.approx(tm["lut"]["offset"][0][0], rel=6e-3), first
    shots(page, "calibration")
    # no table of the page is clipped at either width (the residuals once were at 800 px)
    for w in (1280, 800):
        page.set_viewport_size({"width": w, "height": 900})
        page.wait_for_timeout(200)
        assert not clipped_tables(page, "#calibration-result"), (w, clipped_tables(page, "#calibration-result"))
    page.set_viewport_size({"width": 1280, "height": 900})

    bad = tmp_path / "not-a-calibration.json"
    bad.write_text(json.dumps({"schema": "imunoise.analysis/1"}))
    page.set_input_files("#cal-file", str(bad))
    page.wait_for_selector(".msg[data-kind=error]:has-text('not an imunoise calibration')")


def test_overview_stops_starts_and_analyses_recordings(page, lab):
    """The protected actions of the overview: stop the live recording, analyse it, record again."""
    open_page(page, lab, "#/")
    card = page.locator("article.device[data-name=sim-imu]")
    card.get_by_role("button", name="Stop recording").click()
    page.wait_for_selector(f".msg.info:has-text('Run {lab.run_id} stopping')")
    with lab.client() as c:
        wait_for(lambda: c.get(f"/api/v1/runs/{lab.run_id}").json()["state"] == "done", 30, 0.3, "the run to stop")
    card.get_by_role("button", name="Start recording").wait_for(timeout=15_000)
    assert "idle" in card.inner_text()

    page.click(f"#runs button[data-key=analyse-{lab.run_id}]")
    page.wait_for_selector(f".msg.ok:has-text('of run {lab.run_id} queued')")
    with lab.client() as c:
        assert c.get(f"/api/v1/analyses?run_id={lab.run_id}").json(), "no analysis was queued"

    card.get_by_label("minutes to record from sim-imu").fill("0.05")
    card.locator("input[type=checkbox]").uncheck()
    card.get_by_role("button", name="Start recording").click()
    msg = page.locator(".msg.ok:has-text('Recording run')")
    msg.wait_for()
    new_run = int(re.search(r"Recording run (\d+)", msg.inner_text()).group(1))
    with lab.client() as c:
        r = c.get(f"/api/v1/runs/{new_run}").json()
        assert r["device_id"] == lab.device["id"] and r["requested_duration_s"] == pytest.approx(3.0)
        wait_for(lambda: c.get(f"/api/v1/runs/{new_run}").json()["state"] == "done", 30, 0.3, "the 3 s run to end")


# -- the device page, an idle device's figures, analysis titles, the fit's interval widening ---------
def finished_recording(lab) -> dict:
    """The device's newest recording that has ended, once the device is idle: the overview's test
    stops the lab's recording; run alone, this stops it."""
    dev = lab.device["id"]
    with lab.client() as c:
        if c.get(f"/api/v1/runs/{lab.run_id}").json()["state"] == "recording":
            c.post(f"/api/v1/runs/{lab.run_id}/stop")
        wait_for(lambda: not c.get(f"/api/v1/devices/{dev}").json()["status"]["recording"], 30, 0.3, "the device to be idle")
        runs = c.get("/api/v1/runs", params={"device_id": dev}).json()
    return next(r for r in runs if r["kind"] == "recording" and r["state"] != "recording")


def recorded_analysis(lab) -> int:
    """A finished analysis of the lab's (minutes long) recording: the one the overview's test
    queued, else one queued here."""
    finished_recording(lab)
    with lab.client() as c:
        done = [a for a in c.get("/api/v1/analyses", params={"run_id": lab.run_id}).json() if a["state"] != "failed"]
        aid = done[-1]["id"] if done else c.post("/api/v1/analyses", json={"run_id": lab.run_id}).json()["id"]
        assert wait_analysis(c, aid)["state"] == "done", aid
    return aid


def local_minute(iso: str) -> str:
    t = dt.datetime.fromisoformat(iso)
    return (t if t.tzinfo else t.replace(tzinfo=dt.timezone.utc)).astimezone().strftime("%Y-%m-%d %H:%M")


def test_device_page(page, lab):
    """#/devices/ID showed "No such page". It shows the device's settings, its live card, its
    baseline and its runs, newest first, with their analyses and reports; the device's name on the
    overview and on an analysis page links to it; an unknown id shows the API's 404 text."""
    dev = lab.device
    aid = recorded_analysis(lab)
    with lab.client() as c:
        if not c.get(f"/api/v1/devices/{dev['id']}").json()["baseline_analysis_id"]:
            assert c.put(f"/api/v1/devices/{dev['id']}/baseline", json={"analysis_id": aid}).status_code == 200
        want = c.get(f"/api/v1/devices/{dev['id']}").json()
        runs = c.get("/api/v1/runs", params={"device_id": dev["id"]}).json()
    open_page(page, lab, "#/")
    page.locator("article.device[data-name=sim-imu] h3 a").click()
    page.wait_for_selector("main[data-page=device][data-ready=true]")
    assert page.evaluate("location.hash") == f"#/devices/{dev['id']}"
    page.wait_for_selector("#device-runs table")
    assert page.inner_text("main h1") == "sim-imu"

    settings = dict(zip(page.locator("#device-settings dt").all_inner_texts(), page.locator("#device-settings dd").all_inner_texts()))
    assert settings["name"] == "sim-imu" and settings["model"] == "simulated MTi" and settings["port"] == dev["port"], settings
    assert settings["protocol"] == dev["protocol"] and settings["baud"] == "115 200 Bd", settings
    assert settings["expected rate"] == "100.0 Hz" and settings["serial number"] == "—", settings
    card = page.locator("#device-live article.device[data-name=sim-imu]")
    assert "idle" in card.inner_text() and card.locator(".figures-from").count() == 1, card.inner_text()
    assert page.locator(f"#device-baseline a[href='#/analyses/{want['baseline_analysis_id']}']").count() == 1

    # the runs, newest first, each with its state, length and samples, analyses and reports
    rows = page.locator("#device-runs tbody tr")
    assert [int(x) for x in rows.evaluate_all("rs => rs.map(r => r.dataset.run)")] == [r["id"] for r in runs]
    assert [r["id"] for r in runs] == sorted((r["id"] for r in runs), reverse=True)
    mine = page.locator(f"#device-runs tr[data-run='{lab.run_id}']")
    cells = mine.locator("td").all_inner_texts()
    run = next(r for r in runs if r["id"] == lab.run_id)
    assert cells[3] == "done" and cells[6].replace(" ", "") == str(run["samples"]) and cells[5] not in ("", "—"), cells
    assert mine.locator(f"a[href='#/analyses/{aid}']").count() == 1
    assert mine.locator(f"a[href='/api/v1/analyses/{aid}/report']").count() == 1
    shots(page, "device")

    # the analysis page names the device with a link to its page
    mine.locator(f"a[href='#/analyses/{aid}']").click()
    page.wait_for_selector("main[data-page=analysis][data-ready=true] #device-link")
    page.click("#device-link")
    page.wait_for_selector("main[data-page=device][data-ready=true]")
    assert page.inner_text("main h1") == "sim-imu"

    # an unknown device: the API's words, not a blank page
    with lab.client() as c:
        detail = c.get("/api/v1/devices/999999").json()["detail"]
    nav(page, "#/devices/999999", "device")
    assert page.inner_text("#device-error") == detail and "999999" in detail, detail
    shots(page, "device-unknown")


def test_an_idle_device_card_shows_its_last_runs_figures(page, lab):
    """After a run ended, the device's card showed "—" for the measured rate, frames, gaps and
    temperature: those were the live recorder's only. They now come from the last run, so labelled."""
    last = finished_recording(lab)
    with lab.client() as c:
        got = c.get(f"/api/v1/devices/{lab.device['id']}").json()["last_run"]
    assert got["id"] == last["id"] and got["counters"] == last["counters"] and got["rate_hz"] == last["rate_hz"], (got, last)
    counters = last["counters"]
    assert counters["frames_ok"] > 0, last
    open_page(page, lab, "#/")
    card = page.locator("article.device[data-name=sim-imu]")
    card.locator(".figures-from").wait_for()
    note = card.locator(".figures-from").inner_text()
    assert note.startswith(f"Figures from last run {last['id']} (ended {local_minute(last['stopped_at'])}"), note
    stats = dict(zip(card.locator("dt").all_inner_texts(), card.locator("dd").all_inner_texts()))
    assert stats["measured rate"].endswith(" Hz") and number(stats["measured rate"].split()[0]) == pytest.approx(last["rate_hz"], rel=1e-3), stats
    assert int(stats["good frames"].replace(" ", "")) == counters["frames_ok"], stats
    assert int(stats["bad frames"].replace(" ", "")) == counters["checksum_errors"] + counters["parse_errors"], stats
    assert stats["gaps"] == f"{counters['samples_missing']} samples", stats
    if got["temperature"] is None:
        assert stats["temperature"] == "—", stats
    else:
        assert stats["temperature"].endswith(" °C") and number(stats["temperature"].split()[0]) == pytest.approx(got["temperature"], abs=0.05), stats
    shots(page, "overview-idle")


def test_analysis_titles_name_the_device_and_run(page, lab):
    """An analysis of a recording was titled with its run directory's random name ("Analysis #1:
    162167ca..."). It is titled with the device and the run; an upload of no device by its file."""
    aid = recorded_analysis(lab)
    with lab.client() as c:
        run = c.get(f"/api/v1/runs/{lab.run_id}").json()
        r = c.post("/api/v1/runs/upload", files={"file": ("no-device.csv", b"t,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,9.8\n0.01,0,0,0,0,0,9.8\n")})
        assert r.status_code == 201, r.text
        upload_run = r.json()["id"]
    result = analysis_json(lab, aid)
    random_name = str(result["source"]).rstrip("/").split("/")[-1]
    up_aid = store_analysis(lab, upload_run, result)
    want = f"Analysis #{aid}: sim-imu, run {lab.run_id} ({local_minute(run['started_at'])})"
    open_page(page, lab, f"#/analyses/{aid}")
    page.wait_for_selector("main[data-traces]")
    assert page.inner_text("main h1") == want and random_name not in page.inner_text("main h1")
    assert page.title() == f"{want} · imunoise"
    nav(page, f"#/analyses/{up_aid}", "analysis")
    page.wait_for_selector("main[data-traces]")
    assert page.inner_text("main h1") == f"Analysis #{up_aid}: no-device.csv"
    # the overview's latest analyses name them the same way
    nav(page, "#/", "overview")
    page.wait_for_selector(f"#latest-analyses a[data-key=a-{aid}]")
    row = page.locator(f"#latest-analyses tbody tr:has(a[data-key=a-{aid}])").locator("td").all_inner_texts()
    assert row[1] == want.split(": ", 1)[1], row


def test_fit_table_shows_one_interval_widening(page, lab):
    """The fit table's "interval inflation" showed the variance factor on the chi2 threshold (x1.97)
    where the misfit check quoted its square root, the factor on the intervals' widths (1.4). The
    table now shows that widening (interval_widening; sqrt(interval_inflation) for a result stored
    before the field existed), labelled, and never the variance factor."""
    result = analysis_json(lab, recorded_analysis(lab))
    new, old = json.loads(json.dumps(result)), json.loads(json.dumps(result))
    for doc, infl in ((new, 3.8809), (old, 2.25)):
        for c, ch in doc["channels"].items():
            f = ch["fit"]
            f["interval_inflation"] = infl if c == "gx" else 1.0
            f.pop("interval_widening", None)
            if doc is new:
                f["interval_widening"] = math.sqrt(f["interval_inflation"])
    ids = [store_analysis(lab, lab.run_id, doc) for doc in (new, old)]
    open_page(page, lab, f"#/analyses/{ids[0]}")
    page.wait_for_selector("#fit-details table")
    for aid, shown, hidden in ((ids[0], "×1.97", "3.88"), (ids[1], "×1.50", "2.25")):
        if aid != ids[0]:
            nav(page, f"#/analyses/{aid}", "analysis")
            page.wait_for_selector("#fit-details table")
        heads = page.locator("#fit-details th").all_inner_texts()
        assert heads[-1] == "intervals widened" and "interval inflation" not in heads, heads
        tip = page.locator("#fit-details th:has-text('intervals widened')").get_attribute("title")
        assert "95 % intervals' widths" in tip and "misfits" in tip and "1 = the model fits" in tip, tip
        assert page.inner_text("#fit-details td[data-widening=gx]") == shown
        assert page.inner_text("#fit-details td[data-widening=gy]") == "×1.00"
        # the variance factor is nowhere in the column (a chi2 elsewhere in the table may read 3.88)
        cells = page.locator("#fit-details td[data-widening]").all_inner_texts()
        assert cells and not [t for t in cells if hidden in t], (hidden, cells)
    shots(page, "analysis-widening")


# -- keyboard, widths, offline ---------------------------------------------------------------------
def test_keyboard_focus_order_and_visible_focus(page, lab):
    open_page(page, lab, "#/")
    order = []
    for _ in range(8):
        page.keyboard.press("Tab")
        order.append(page.evaluate("(document.activeElement.innerText || document.activeElement.id).trim()"))
    assert order[:8] == ["Skip to content", "imunoise", "Overview", "Compare", "Schedules", "Upload", "Calibration",
                         "Change token…"], order
    outline = page.evaluate("getComputedStyle(document.activeElement).outlineStyle")
    assert outline != "none", "the focused button shows no outline"
    page.keyboard.press("Shift+Tab")
    page.keyboard.press("Shift+Tab")
    page.keyboard.press("Shift+Tab")  # Schedules
    page.keyboard.press("Enter")
    page.wait_for_selector("main[data-page=schedules][data-ready=true]")
    assert page.evaluate("document.activeElement.tagName") == "H1"

    # the unit switch of an analysis, by the arrow keys
    nav(page, f"#/analyses/{need(lab, 'aid')}", "analysis")
    page.focus("input[name=units][value=si]")
    page.keyboard.press("ArrowRight")
    page.wait_for_function("document.querySelector('input[name=units][value=lab]').checked")
    page.wait_for_function("document.querySelector('table.terms tr[data-channel=gx][data-term=N]').innerText.includes('deg/√h')")
    page.keyboard.press("ArrowLeft")
    # every control the pages make is a real button, link or input
    for hash_, name in (("#/", "overview"), ("#/schedules", "schedules"), ("#/upload", "upload")):
        nav(page, hash_, name)
        fake = page.evaluate("[...document.querySelectorAll('main [onclick], main [role=button]')].filter(e => !['BUTTON','A','INPUT'].includes(e.tagName)).length")
        assert fake == 0


def test_everything_came_from_the_service(lab):
    assert lab.requests, "the browser made no requests"
    foreign = [u for u in lab.requests if not (u.startswith(lab.url + "/") or u.startswith(("blob:", "data:")))]
    assert not foreign, f"requests that left the service: {foreign[:5]}"
    assert any(re.search(r"/vendor/plotly-[\d.]+\.min\.js$", u) for u in lab.requests)
    shots_made = sorted(p.name for p in SHOTS.glob("*.png"))
    for name in ("overview", "analysis", "compare", "schedules", "upload", "calibration", "bad-token"):
        assert f"{name}-1280.png" in shots_made and f"{name}-800.png" in shots_made, shots_made


def test_plotly_is_served_from_the_package(lab):
    import plotly

    r = httpx.get(f"{lab.url}/vendor/plotly-{plotly.__version__}.min.js", headers={"Accept-Encoding": "gzip"}, timeout=60)
    assert r.status_code == 200 and r.headers["content-encoding"] == "gzip"
    assert "immutable" in r.headers["cache-control"] and len(r.content) > 1_000_000
    assert httpx.get(f"{lab.url}/vendor/plotly-0.0.1.min.js", timeout=60).status_code == 404
    page = httpx.get(lab.url + "/", timeout=60)
    assert page.status_code == 200 and f"/vendor/plotly-{plotly.__version__}.min.js" in page.text
    assert "cdn" not in page.text.lower()


def test_reads_need_a_token_with_auth_all(browser, tmp_path):
    """With IMUNOISE_AUTH=all the page still loads (it holds no data), says what the API says
    without a token, and shows the data once the token is entered in its dialog."""
    from tests.service.conftest import Server

    srv = Server(tmp_path / "data", AUTH="all").start()
    try:
        page = srv.url + "/"
        r = httpx.get(page, timeout=60)
        assert r.status_code == 200 and "/static/js/main.js" in r.text and "<h2>Devices</h2>" not in r.text
        assert httpx.get(srv.url + "/api/v1/devices", timeout=60).status_code == 401
        pg = browser.new_page()
        try:
            pg.goto(page)
            pg.wait_for_selector(".msg[data-kind=error]:has-text('missing API token')")
            pg.click("#token-button")
            pg.fill("#token-input", srv.token)
            pg.click("#token-save")
            pg.evaluate("location.hash = '#/schedules'")
            pg.wait_for_selector("main[data-page=schedules][data-ready=true]")
            assert pg.locator(".msg[data-kind=error]").count() == 0
            assert "No schedules yet" in pg.inner_text("#schedule-list")
        finally:
            pg.close()
    finally:
        srv.stop()


def test_overview_judges_analyses_of_older_runs(page, lab):
    """An analysis of a run older than the 30 the overview lists (a run analysed again, a backlog
    analysed in order) showed 'no device' against the baseline and no recording or length: the
    overview looked its run up in that list only. Now it fetches the runs it lacks."""
    aid, aid2 = need(lab, "aid"), need(lab, "aid2")
    with lab.client() as c:
        run_id = c.get(f"/api/v1/analyses/{aid2}").json()["run_id"]  # the noisier run of the baseline's device
        for k in range(31):
            r = c.post("/api/v1/runs/upload", files={"file": (f"filler-{k}.csv", b"t,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,9.8\n")})
            assert r.status_code == 201, r.text
        assert run_id not in [x["id"] for x in c.get("/api/v1/runs", params={"limit": 30}).json()]
    again = store_analysis(lab, run_id, analysis_json(lab, aid2))  # that old run, analysed again
    open_page(page, lab, "#/")
    row = page.locator(f"#latest-analyses tbody tr:has(a[data-key=a-{again}])")
    row.wait_for()
    page.wait_for_function("""id => { const r = document.querySelector(`#latest-analyses a[data-key=a-${id}]`).closest('tr');
      return r.cells[5].innerText.trim() !== '…'; }""", arg=again)
    cells = row.locator("td").all_inner_texts()
    assert "noisier.csv" in cells[1] and cells[2] == "10 min", cells
    assert cells[5].startswith("fail") and "gx.N" in cells[5], cells
    # the baseline itself, of an older run too, is marked as the baseline
    base = page.locator(f"#latest-analyses tbody tr:has(a[data-key=a-{aid}]) td").nth(5)
    if base.count():
        assert base.inner_text().strip() == "baseline"


def test_report_links_carry_the_token_with_auth_all(browser, tmp_path, lab):
    """With IMUNOISE_AUTH=all the 'report' links of the overview and of a schedule's history were
    plain links: the new tab sent no token and showed the API's 401 JSON instead of the report.
    They now fetch the report with the token, as the analysis page's button did."""
    from tests.service.conftest import Server

    srv = Server(tmp_path / "data", AUTH="all").start()
    try:
        with httpx.Client(base_url=srv.url, timeout=60, headers=srv.auth) as c:
            with open(lab.paths["static"], "rb") as f:
                run = c.post("/api/v1/runs/upload", files={"file": ("static.csv", f)}).json()
            aid = c.post("/api/v1/analyses", json={"run_id": run["id"]}).json()["id"]
            assert wait_analysis(c, aid)["state"] == "done"
        assert httpx.get(f"{srv.url}/api/v1/analyses/{aid}/report", timeout=60).status_code == 401
        pg = browser.new_page()
        try:
            pg.add_init_script(f"localStorage.setItem('imunoise.token', {json.dumps(srv.token)})")
            pg.goto(srv.url + "/#/")
            pg.wait_for_selector(f"#latest-analyses a[data-key=rep-{aid}]")
            with pg.context.expect_page() as popup:
                pg.click(f"#latest-analyses a[data-key=rep-{aid}]")
            rep = popup.value
            rep.wait_for_load_state()
            # and it draws: a blob: page cannot load the served plotly.js by its /vendor path
            rep.wait_for_function("() => window.Plotly && document.querySelector('.js-plotly-plot .main-svg')", timeout=30_000)
            html = rep.content()
            rep.close()
            assert "missing API token" not in html and "Allan" in html, html[:300]
            assert pg.locator(".msg[data-kind=error]").count() == 0
        finally:
            pg.close()
    finally:
        srv.stop()


def test_slope_readings_that_disagree_or_are_not_offered_are_marked(page, lab):
    """Issue #22: a slope reading that contradicts the fit is marked in the terms table with the reason
    as its tooltip; one read on a spectral line's taus is not offered, with the reason; agreeing
    readings carry no mark. The result is the pipeline's, stored as the worker stores one."""
    import numpy as np

    from imunoise.analysis.pipeline import analyze
    from imunoise.analysis.simulate.noise import noise
    from imunoise.analysis.types import Recording

    rate, n = 100.0, 180_000
    rng = np.random.default_rng(0)  # white noise only: Q read in random dips at long taus on some axes
    data = np.column_stack([noise(n, rate, N=2e-3, rng=rng) for _ in range(3)])
    t = np.arange(n) / rate
    data[:, 2] += 0.005 * np.sin(2 * np.pi * 0.5 * t)  # az: a 0.5 Hz line
    result = analyze(Recording(t, data, ("ax", "ay", "az")))
    sl = {c: result["channels"][c]["slope"] for c in ("ax", "ay", "az")}
    bad = [(c, x) for c in sl for x in "QNBKR" if sl[c][x]["agrees_with_fit"] is False]
    withheld = [(c, x) for c in sl for x in "QNBKR" if sl[c][x]["status"] == "not_offered"]
    assert bad and ("az", "Q") in withheld, (bad, withheld)
    with lab.client() as c:
        r = c.post("/api/v1/runs/upload", files={"file": ("slope-caveats.csv", b"t,ax,ay,az\n0,0,0,9.8\n0.01,0,0,9.8\n")})
        assert r.status_code == 201, r.text
        aid = store_analysis(lab, r.json()["id"], result)
        stored = c.get(f"/api/v1/analyses/{aid}").json()["result"]
    assert stored["channels"]["az"]["slope"]["Q"]["status"] == "not_offered"  # the service keeps the keys
    open_page(page, lab, f"#/analyses/{aid}")
    page.wait_for_selector("main[data-traces] #terms table.terms")
    for c, x in bad:
        cell = page.locator(f"#terms tr[data-channel={c}][data-term={x}] td.slope-disagrees")
        assert cell.count() == 1, (c, x)
        assert cell.get_attribute("title") == sl[c][x]["agreement"]
        assert "disagrees with the fit" in cell.inner_text()
        row = page.locator(f"#terms tr[data-channel={c}][data-term={x}]").inner_text()
        assert "slope reading disagrees with the fit: " + sl[c][x]["agreement"] in row
    for c, x in withheld:
        badge = page.locator(f"#terms tr[data-channel={c}][data-term={x}] td[data-agrees=not-offered] .badge")
        assert badge.inner_text() == "not offered" and badge.get_attribute("title") == sl[c][x]["reason"]
    assert page.locator("#terms td.slope-disagrees").count() == len(bad)
    for c in sl:  # white noise: the N readings agree, unmarked
        assert page.locator(f"#terms tr[data-channel={c}][data-term=N] td[data-agrees=true]").count() == 1
    page.locator("#terms").scroll_into_view_if_needed()
    shots(page, "analysis-slope-caveats")


def test_a_chamber_run_uploaded_by_temperature_shows_profile_segments_and_trends(page, lab, tmp_path):
    """Issue #19 on the dashboard: the upload's "by temperature" option; the analysis page draws the
    temperature profile with each segment shaded, the ADEV of every segment coloured from blue
    (coldest) to red (hottest), and the bias and N, B, K against temperature with the stored 95 %
    intervals as error bars; the channel switch redraws; the tables carry the same numbers."""
    import subprocess

    from tests.web.conftest import BIN

    path = tmp_path / "chamber.csv"
    p = subprocess.run([str(BIN), "simulate", str(path), "--temperature-steps", "-10,20,50", "--step-duration", "1800",
                        "--ramp", "300", "--rate", "20", "--seed", "5", "--preset", "adis16448",
                        "--set", "gyro.N/degC=2e-6"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    open_page(page, lab, "#/upload")
    page.set_input_files("#upload-file", str(path))
    page.check("input[name=by_temperature]")
    page.select_option("select[name=bins]", "plateaus")
    page.click("#upload-form button[type=submit]")
    page.wait_for_function("location.hash.startsWith('#/analyses/')", timeout=120_000)
    page.wait_for_selector("main[data-page=analysis][data-ready=true][data-thermal]", timeout=60_000)
    aid = int(page.evaluate("location.hash").split("/")[-1])
    doc = analysis_json(lab, aid)
    assert doc["schema"] == "imunoise.thermal/1" and len(doc["segments"]) == 3
    assert "3 by plateaus" in page.inner_text("#thermal-segmentation")

    prof = page.evaluate(TRACES, "thermal-profile")
    assert [t["meta"]["kind"] for t in prof] == ["profile"]
    assert prof[0]["y"] == pytest.approx(doc["profile"]["temp_c"])
    shapes = page.evaluate("() => document.getElementById('thermal-profile').layout.shapes.flatMap(s => [s.x0, s.x1])")
    assert shapes == pytest.approx([x / 3600 for s in doc["segments"] for x in (s["t_start_s"], s["t_end_s"])])

    adev = [t for t in page.evaluate(TRACES, "thermal-adev") if t["meta"].get("kind") == "adev"]
    segs = [t for t in adev if isinstance(t["meta"].get("segment"), int)]
    assert [t["meta"]["segment"] for t in segs] == [0, 1, 2]
    for t, s in zip(segs, doc["segments"]):
        assert t["y"] == pytest.approx(s["channels"]["gx"]["adev"])
    blue = [int(x) for x in re.findall(r"\d+", segs[0]["line"])]
    red = [int(x) for x in re.findall(r"\d+", segs[-1]["line"])]
    assert blue[2] > blue[0] and red[0] > red[2], (blue, red)  # coldest blue, hottest red

    trends = page.evaluate("""() => document.getElementById('thermal-trends').data.map(t => ({meta: t.meta, x: Array.from(t.x),
      y: Array.from(t.y), plus: t.error_y ? Array.from(t.error_y.array) : null}))""")
    bias = next(t for t in trends if t["meta"]["kind"] == "bias")
    means = [s["channels"]["gx"]["mean"] for s in doc["segments"]]
    assert bias["y"] == pytest.approx([m["value"] for m in means])
    assert bias["plus"] == pytest.approx([m["hi"] - m["value"] for m in means])
    n = next(t for t in trends if t["meta"]["kind"] == "term" and t["meta"]["term"] == "N")
    assert n["y"] == pytest.approx([s["channels"]["gx"]["terms"]["N"]["value"] for s in doc["segments"]])
    assert any(t["meta"]["kind"] == "term-trend" and t["meta"]["term"] == "N" for t in trends)
    assert "p (no dependence)" in page.inner_text("table.thermal-trends")
    assert page.locator("table.thermal-segments tbody tr").count() == 3
    shots(page, "analysis-thermal")

    page.select_option("select[name=channel]", "az")
    page.wait_for_selector("main[data-thermal^='az']")
    adev = [t for t in page.evaluate(TRACES, "thermal-adev") if t["meta"].get("kind") == "adev"
            and isinstance(t["meta"].get("segment"), int)]
    assert adev[1]["y"] == pytest.approx(doc["segments"][1]["channels"]["az"]["adev"])
    assert "az: per segment" in page.inner_text("#thermal-tables")


def test_an_agents_device_shows_its_host_and_state_and_its_run_the_upload(page, lab):
    """A device on a remote agent (issue #20): its card names the agent and host, whether the agent
    is online and what it holds not yet uploaded; a run's page shows how many of its data files
    have arrived."""
    import hashlib

    tok = lab.srv.new_token("rack1", agent="rack1")
    A = {"Authorization": f"Bearer {tok}"}
    with httpx.Client(base_url=lab.url, timeout=60, headers=A) as c:
        r = c.put("/api/v1/agents/rack1", json={"host": "pi-rack1", "devices": [
            {"name": "rack1-imu", "port": "/dev/ttyACM7", "protocol": "mip", "rate_hz": 100}]})
        assert r.status_code == 200, r.text
        dev = r.json()["devices"][0]
        assert c.post("/api/v1/agents/rack1/heartbeat", json={"spool_bytes": 3 * 2**20, "segments_pending": 2}).status_code == 200
    open_page(page, lab, "#/")
    card = page.locator("article.device[data-name=rack1-imu]")
    card.wait_for()
    page.wait_for_function("""() => document.querySelector('article.device[data-name="rack1-imu"]').innerText.includes('not yet uploaded')""")
    text = card.inner_text()
    assert "agent rack1 online" in text and "on agent rack1 (host pi-rack1)" in text, text
    assert "holds 3.0 MiB not yet uploaded (2 files)" in text, text
    with lab.client() as c:
        run = c.post("/api/v1/runs", json={"device_id": dev["id"], "duration_s": 5}).json()
    assert run["state"] == "pending"
    data = b"PAR1" + bytes(200)
    with httpx.Client(base_url=lab.url, timeout=60, headers=A) as c:
        r = c.put(f"/api/v1/runs/{run['id']}/segments/0", content=data, headers={
            "X-Content-SHA256": hashlib.sha256(data).hexdigest(), "X-Segment-Name": "0000000000-0000000033.parquet"})
        assert r.status_code == 201, r.text
        assert c.post(f"/api/v1/runs/{run['id']}/complete", json={"segments": 2}).json()["state"] == "uploading"
    open_page(page, lab, f"#/runs/{run['id']}")
    page.wait_for_selector("#run-upload")
    assert "1 of 2 received from the agent (uploading)" in page.inner_text("#run-upload")
    assert page.get_attribute("#run-upload", "data-received") == "1"
    shots(page, "agent-run")
