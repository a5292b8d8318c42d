"""analysis.thermal (issue #19, first part): segmentation of chamber steps and ramps, per-segment
terms and bias with intervals, trends against temperature, the temperature-compensated run, and
`imunoise analyze --by-temperature`, on simulated chamber runs with known truth."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from imunoise.analysis.errors import InputError
from imunoise.analysis.thermal import SCHEMA, analyze_by_temperature, segment
from imunoise.analysis.types import Recording

RATE = 50.0
STEPS = (-20.0, 0.0, 25.0, 50.0, 70.0)
N25, N_SLOPE = 1e-4, 4e-7  # rad/s/sqrt(Hz) at 25 degC, and per degC


def bias_of(T):
    return 1e-3 + 2e-5 * (T - 25) + 3e-7 * (T - 25) ** 2


def chamber(seed: int, plateau_s: float = 2400.0, ramp_s: float = 900.0, steps=STEPS, lag_s: float = 30.0):
    """Steps with ramps between them; the sensor follows the chamber with a first-order lag; gx has
    a temperature-dependent bias and white noise, gy neither (a control)."""
    rng = np.random.default_rng(seed)
    prof = []
    for k, s in enumerate(steps):
        if k:
            prof.append(np.linspace(steps[k - 1], s, int(ramp_s * RATE)))
        prof.append(np.full(int(plateau_s * RATE), s))
    chamber_t = np.concatenate(prof)
    # first-order lag, exactly (an exponential filter), then the sensor's 0.05 degC readout noise
    a = 1.0 / (lag_s * RATE)
    from scipy.signal import lfilter

    temp = lfilter([a], [1.0, a - 1.0], chamber_t, zi=[chamber_t[0] * (1 - a)])[0]
    n = len(temp)
    t = np.arange(n) / RATE
    gx = bias_of(temp) + (N25 + N_SLOPE * (temp - 25)) * np.sqrt(RATE) * rng.standard_normal(n)
    gy = 5e-4 + N25 * np.sqrt(RATE) * rng.standard_normal(n)
    return Recording(t, np.column_stack([gx, gy]), ("gx", "gy"), temp + 0.05 * rng.standard_normal(n),
                     source="chamber.csv")


@pytest.mark.parametrize("seed", range(3))
def test_plateaus_found_exactly_and_terms_per_temperature(seed):
    d = analyze_by_temperature(chamber(seed))
    assert d["schema"] == SCHEMA and d["segmentation"]["method"] == "plateaus", d["segmentation"]
    segs = d["segments"]
    assert len(segs) == len(STEPS)
    for s, T in zip(segs, STEPS):
        assert abs(s["temp_c"] - T) <= 0.5 and s["temp_hi_c"] - s["temp_lo_c"] <= 1.0, s
        assert s["duration_s"] >= 1200
        gx = s["channels"]["gx"]
        N = gx["terms"]["N"]
        assert N["status"] == "estimated" and N["value"] == pytest.approx(N25 + N_SLOPE * (s["temp_c"] - 25), rel=0.03)
        m = gx["mean"]
        assert m["lo"] < m["value"] < m["hi"] and m["unit"] == "rad/s"
    assert [s["direction"] for s in segs] == [None, "up", "up", "up", "up"]
    tr = d["trends"]["gx"]
    assert tr["N"]["per_degC"]["value"] == pytest.approx(N_SLOPE, rel=0.2)
    assert tr["N"]["per_degC"]["lo"] > 0 and tr["N"]["p_no_dependence"] < 1e-3
    # the control channel: no dependence of N on temperature
    assert d["trends"]["gy"]["N"]["p_no_dependence"] > 1e-3
    b = tr["bias"]
    assert b["degree"] == 2 and b["coeffs"][2] == pytest.approx(3e-7, rel=0.25) and len(b["table"]) == 5


def test_bias_intervals_cover_the_truth():
    """The bias at each plateau inside its 95 % interval in most cases (from the fitted model's
    sigma_A at the plateau's duration), over seeds."""
    inside = total = 0
    for seed in range(10, 16):
        d = analyze_by_temperature(chamber(seed, plateau_s=1800.0, lag_s=10.0), compensate=False)
        for s in d["segments"]:
            m = s["channels"]["gx"]["mean"]
            # the truth at the plateau's own temperature (the sensor's, median)
            inside += int(m["lo"] <= bias_of(s["temp_c"]) <= m["hi"])
            total += 1
    assert total == 30 and inside >= 25, (inside, total)


def test_ramp_bins_cover_the_range_and_hysteresis():
    """A slow ramp up and back down: 5 degC bins without gaps each way, and where a temperature is
    passed both ways, the up-minus-down bias difference (zero here) with its interval."""
    rng = np.random.default_rng(5)
    n_half = int(4 * 3600 * RATE)
    up = np.linspace(10.0, 50.0, n_half)
    temp = np.concatenate([up, up[::-1]])
    n = len(temp)
    t = np.arange(n) / RATE
    gx = bias_of(temp) + N25 * np.sqrt(RATE) * rng.standard_normal(n)
    rec = Recording(t, gx[:, None], ("gx",), temp, source="ramp.csv")
    d = analyze_by_temperature(rec, compensate=False)
    seg = d["segmentation"]
    assert seg["method"] == "bins" and "ramp" in seg["reason"] and seg["bin_width_c"] == 5.0
    temps = [s["temp_c"] for s in d["segments"]]
    assert len(temps) == 15, temps  # 7 bins up, the top bin across the turn, 7 down
    covered = sorted((s["temp_lo_c"], s["temp_hi_c"]) for s in d["segments"][:8])
    assert covered[0][0] < 10.1 and covered[-1][1] > 49.9
    assert all(b[0] - a[1] < 0.05 for a, b in zip(covered[:-1], covered[1:]))  # no gaps
    hyst = d["trends"]["gx"]["hysteresis"]
    assert len(hyst) >= 6
    assert sum(h["up_minus_down"]["lo"] <= 0 <= h["up_minus_down"]["hi"] for h in hyst) >= len(hyst) - 1


def test_compensation_removes_the_chamber_from_b():
    """A ramp whose only long-term change is the temperature-driven bias: uncompensated, the bias
    swing reads as B (and K); compensated, B is the sensor's (none here: an upper limit)."""
    rng = np.random.default_rng(7)
    n = int(6 * 3600 * RATE)
    t = np.arange(n) / RATE
    temp = 20 + 30 * np.sin(2 * np.pi * t / (6 * 3600)) ** 2
    gx = 1e-3 + 4e-5 * (temp - 25) + N25 * np.sqrt(RATE) * rng.standard_normal(n)
    rec = Recording(t, gx[:, None], ("gx",), temp, source="swing.csv")
    d = analyze_by_temperature(rec, method="bins", bin_width_c=5.0, bias_degree=1)
    from imunoise.analysis.pipeline import analyze

    plain = analyze(Recording(t, gx[:, None].copy(), ("gx",), temp))["channels"]["gx"]["terms"]
    comp = d["compensated"]
    assert comp["applied"] is True and "degree 1" in comp["model"]
    cb = comp["channels"]["gx"]["terms"]
    swing = plain["B"]["value"] or plain["B"]["hi"]
    assert plain["K"]["value"] is not None or plain["B"]["value"] is not None  # the chamber shows as drift
    assert (cb["B"]["value"] or cb["B"]["hi"]) < 0.2 * swing, (cb["B"], plain["B"])
    assert cb["N"]["value"] == pytest.approx(N25, rel=0.02)


def test_clear_errors():
    rec = chamber(0)
    no_temp = Recording(rec.t, rec.data, rec.channels, None, source="x.csv")
    with pytest.raises(InputError, match="x.csv: no temperature column"):
        analyze_by_temperature(no_temp)
    flat = Recording(rec.t, rec.data, rec.channels, np.full(len(rec.t), 25.0), source="flat.csv")
    with pytest.raises(InputError, match="flat.csv: the temperature spans only"):
        segment(flat.t, flat.temp, source="flat.csv")
    with pytest.raises(InputError, match="no plateau of at least 200 min"):
        segment(rec.t, rec.temp, method="plateaus", min_duration_s=12000, source="c.csv")
    with pytest.raises(ValueError, match="method"):
        segment(rec.t, rec.temp, method="steps")


def test_cli_by_temperature(tmp_path):
    from tests.service.conftest import BIN

    rec = chamber(1, plateau_s=1800.0, steps=(0.0, 40.0, 80.0))
    path = tmp_path / "chamber.csv"
    with open(path, "w") as f:
        f.write("t,gx,gy,gz,ax,ay,az,temp\n")
        rng = np.random.default_rng(3)
        n = len(rec.t)
        acc = np.array([0.0, 0.0, 9.81]) + 2e-3 * np.sqrt(RATE) * rng.standard_normal((n, 3))
        gz = 1e-4 + N25 * np.sqrt(RATE) * rng.standard_normal(n)
        np.savetxt(f, np.column_stack([rec.t, rec.data[:, 0], rec.data[:, 1], gz, acc, rec.temp]),
                   delimiter=",", fmt="%.10g")
    out = tmp_path / "t.json"
    p = subprocess.run([str(BIN), "analyze", str(path), "--by-temperature", "--json", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(out.read_text())
    assert d["schema"] == "imunoise.thermal/1" and len(d["segments"]) == 3
    assert set(d["segments"][0]["channels"]) == {"gx", "gy", "gz", "ax", "ay", "az"}
    assert "3 segment(s) by plateaus" in p.stdout and "N per degC" in p.stdout
    # exports: the filter formats take one segment (the worst, or the one nearest --temperature)
    # and say which; json carries them all
    exp = subprocess.run([str(BIN), "export", str(out), "--format", "kalibr"], capture_output=True, text=True, timeout=120)
    assert exp.returncode == 0, exp.stderr
    assert "# note: thermal analysis: the worst segment" in exp.stdout and "segment" in exp.stdout
    exp = subprocess.run([str(BIN), "export", str(out), "--format", "px4", "--temperature", "38"], capture_output=True,
                         text=True, timeout=120)
    assert exp.returncode == 0 and "the segment nearest 38 degC, at 40 degC" in exp.stdout, exp.stdout + exp.stderr
    exp = subprocess.run([str(BIN), "export", str(out), "--format", "json"], capture_output=True, text=True, timeout=120)
    j = json.loads(exp.stdout)
    assert j["schema"] == "imunoise.thermal-export/1" and [round(s["temp_c"]) for s in j["segments"]] == [0, 40, 80]
    assert j["segments"][1]["bias"]["gx"]["unit"] == "rad/s" and "gyro" in json.dumps(j["segments"][1]["noise"])
    plain = tmp_path / "plain.json"
    assert subprocess.run([str(BIN), "analyze", str(path), "--json", str(plain), "-q"], timeout=300).returncode == 0
    exp = subprocess.run([str(BIN), "export", str(plain), "--format", "kalibr", "--temperature", "20"], capture_output=True,
                         text=True, timeout=120)
    assert exp.returncode == 2 and "not one" in exp.stderr, exp.stderr
    for bad, msg in ((["--bins", "abc"], "--bins 'abc'"), (["--bins", "-2"], "positive"),
                     (["--bias-degree", "7"], "--bias-degree"), (["--tolerance", "0"], "--tolerance")):
        p = subprocess.run([str(BIN), "analyze", str(path), "--by-temperature", *bad], capture_output=True, text=True,
                           timeout=120)
        assert p.returncode == 2 and msg in p.stderr and p.stderr.count("\n") == 1, p.stderr


def test_simulate_temperature_steps_and_their_truth(tmp_path):
    """`imunoise simulate --temperature-steps -20,25,70` (a negative first step is a value, not an
    option): the profile, the bias following the model's T dT, the truth per temperature; and the
    thermal analysis of it finds the three plateaus with the true bias inside each interval."""
    from tests.service.conftest import BIN

    out = tmp_path / "steps.csv"
    p = subprocess.run([str(BIN), "simulate", str(out), "--temperature-steps", "-20,25,70", "--step-duration", "1800",
                        "--ramp", "600", "--rate", "50", "--seed", "2", "--preset", "adis16448"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    truth = json.loads((tmp_path / "steps.csv.truth.json").read_text())
    assert truth["duration_s"] == 3 * 1800 + 2 * 600
    th = truth["thermal"]
    assert th["profile"] == {"kind": "steps", "steps_c": [-20.0, 25.0, 70.0], "step_duration_s": 1800.0, "ramp_s": 600.0}
    exp = {round(e["temp_c"]): e for e in th["expected_mean"]}
    p = subprocess.run([str(BIN), "analyze", str(out), "--by-temperature", "--settle", "120", "--json", "-", "-q"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert [round(s["temp_c"]) for s in d["segments"]] == [-20, 25, 70]
    for s in d["segments"]:
        for c in ("gx", "gy", "gz"):
            m = s["channels"][c]["mean"]
            assert m["lo"] <= exp[round(s["temp_c"])][c] <= m["hi"], (s["temp_c"], c, m, exp[round(s["temp_c"])][c])
    p = subprocess.run([str(BIN), "simulate", str(tmp_path / "x.csv"), "--temperature", "25", "--temperature-steps", "0,10"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "give one temperature" in p.stderr, p.stderr


# -- noise terms that follow the temperature (the simulator) ---------------------------------------
def _avar(y, m):
    """Non-overlapped Allan variance of rate samples at m samples per average."""
    k = len(y) // m
    a = y[: k * m].reshape(k, m).mean(axis=1)
    return 0.5 * np.mean(np.diff(a) ** 2)


@pytest.mark.parametrize("term", ["N", "K", "B", "Q"])
def test_a_term_given_per_sample_holds_its_local_value(term):
    """noise(..., term=array): each half of the run has the Allan variance of its own coefficient
    (white N^2/tau, random walk K^2 tau/3, flicker 0.664 B, quantization 3 Q^2/tau^2), and a walk
    whose K changes does not jump in level where it does."""
    from imunoise.analysis.simulate import avar_model, noise

    rate, n = 100.0, 400_000
    lo, hi = {"N": (1e-4, 3e-4), "K": (1e-5, 3e-5), "B": (1e-5, 3e-5), "Q": (1e-5, 3e-5)}[term]
    coef = np.where(np.arange(n) < n // 2, lo, hi)
    m = {"N": 10, "K": 2000, "B": 200, "Q": 10}[term]
    ratios = {0: [], 1: []}
    for seed in range(8):
        y = noise(n, rate, **{term: coef}, rng=seed)
        for half, v in ((0, lo), (1, hi)):
            part = y[half * n // 2:(half + 1) * n // 2]
            ratios[half].append(_avar(part, m) / float(avar_model(m / rate, **{term: v})))
        if term == "K":  # no jump at the change: the step there is an ordinary increment
            d = np.diff(y)
            assert abs(d[n // 2 - 1]) < 6 * np.std(d[n // 2: n // 2 + 1000])
    for half in (0, 1):
        assert np.mean(ratios[half]) == pytest.approx(1.0, rel=0.12 if term in "KB" else 0.05), (term, half, ratios[half])
    R = np.where(np.arange(n) < n // 2, 1e-6, 3e-6)
    y = noise(n, rate, R=R)
    assert np.diff(y)[: n // 2 - 1] * rate == pytest.approx(1e-6) and np.diff(y)[n // 2 + 1:] * rate == pytest.approx(3e-6)


def test_simulate_noise_that_follows_the_temperature_and_its_truth(tmp_path):
    """`--set gx.N@50=X --set gx.N/degC=S`: N is X at 50 degC (so X - 25 S at T_ref 25 degC), the
    truth gives it per step, and the analysis finds it there within 3 %; a slope that would make N
    negative inside the profile is refused in one line."""
    from tests.service.conftest import BIN

    out = tmp_path / "tn.parquet"
    p = subprocess.run([str(BIN), "simulate", str(out), "--temperature-steps", "0,50", "--step-duration", "2400",
                        "--ramp", "300", "--rate", "50", "--seed", "3", "--preset", "white",
                        "--set", "gx.N@50=1.1e-4", "--set", "gx.N/degC=4e-7", "--set", "accel.N/degC=-1e-5"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    truth = json.loads(out.with_name(out.name + ".truth.json").read_text())
    assert truth["channels"]["gx"]["terms"]["N"] == pytest.approx(1e-4)
    assert truth["channels"]["gx"]["terms_per_degC"]["N"] == 4e-7 and truth["channels"]["ay"]["terms_per_degC"]["N"] == -1e-5
    assert truth["model"]["gyro"]["noise_per_degC"][0] == {"N": 4e-7}
    per_t = {round(r["temp_c"]): r["terms"] for r in truth["thermal"]["per_temperature"]}
    assert per_t[0]["gx"]["N"] == pytest.approx(0.9e-4) and per_t[50]["gx"]["N"] == pytest.approx(1.1e-4)
    assert per_t[0]["az"]["N"] == pytest.approx(1e-3 + 25 * 1e-5) and per_t[0]["gy"]["N"] == pytest.approx(1e-4)
    p = subprocess.run([str(BIN), "analyze", str(out), "--by-temperature", "--json", "-", "-q"], capture_output=True,
                       text=True, timeout=300)
    d = json.loads(p.stdout)
    for s in d["segments"]:
        for c in ("gx", "gy", "az"):
            assert s["channels"][c]["terms"]["N"]["value"] == pytest.approx(per_t[round(s["temp_c"])][c]["N"], rel=0.03)
    # the same model again from its truth file
    again = tmp_path / "again.csv"
    p = subprocess.run([str(BIN), "simulate", str(again), "--model-file", str(out) + ".truth.json", "--temperature", "0",
                        "--duration", "60", "--seed", "1"], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    t2 = json.loads((tmp_path / "again.csv.truth.json").read_text())
    assert t2["channels"]["gx"]["terms_per_degC"]["N"] == 4e-7 and t2["preset"] is None
    for bad, says in ((["--set", "gx.N/degC=1e-5", "--temperature-steps", "-20,70"], "gx.N reaches 0 at -20 degC"),
                      (["--set", "gx.N/degC=1e-7"], "give one"), (["--set", "gq.N/degC=1"], "expected CH.T=X"),
                      (["--set", "gx.N@25=-1"], "cannot be negative"), (["--model-file", str(tmp_path / "none.json")],
                                                                         "--model-file")):
        p = subprocess.run([str(BIN), "simulate", str(tmp_path / "bad.csv"), *bad], capture_output=True, text=True,
                           timeout=120)
        assert p.returncode == 2 and says in p.stderr and p.stderr.count("\n") == 1, (bad, p.stderr)


def test_the_mean_uncertainty_of_each_term():
    """mean_sd: white noise N^2/T exactly; flicker the Allan variance times Barnes' B1(M, 0); the
    random walk K^2 (t0 + T/3) of a walk from the recording's start; the whole run's B and K when
    given."""
    import math

    from imunoise.analysis.thermal import barnes_b1_flicker, mean_sd

    def terms(**kw):
        return {k: {"value": kw.get(k)} for k in "QNBKR"}

    assert mean_sd(terms(N=1e-4), 100.0, 50.0, 1000.0) == pytest.approx(1e-4 / 10)
    assert barnes_b1_flicker(2) == 1.0 and barnes_b1_flicker(6) == pytest.approx(6 * math.log(6) / (10 * math.log(2)))
    b = mean_sd(terms(B=1e-5), 100.0, 0.0, 600.0)
    assert b == pytest.approx(1e-5 * math.sqrt(barnes_b1_flicker(6) * 2 * math.log(2) / math.pi))
    assert mean_sd(terms(K=1e-6), 300.0, 600.0, 3600.0) == pytest.approx(1e-6 * math.sqrt(600 + 100))
    # the slow terms of the compensated run replace the segment's own
    assert mean_sd(terms(N=1e-4, K=1e-9), 100.0, 0.0, 100.0, terms(K=1e-6)) == pytest.approx(
        math.sqrt(1e-8 / 100 + 1e-12 * 100 / 3))


def test_a_ramp_with_readout_noise_has_no_gap_between_bins():
    """The temperature's readout noise makes the seconds at a bin's edge flicker between two bins:
    they join the bin before, so each bin starts where the previous one stops."""
    rate = 10.0
    t = np.arange(int(6 * 3600 * rate)) / rate
    T = -20.0 + 60.0 * t / t[-1] + 0.03 * np.random.default_rng(1).standard_normal(t.size)
    seg = segment(t, T, method="bins", bin_width_c=5.0)
    assert len(seg.segments) == 12
    assert all(b.start == a.stop for a, b in zip(seg.segments[:-1], seg.segments[1:]))
    assert seg.segments[0].start < rate * 2 and seg.segments[-1].stop == len(t)


def test_thermal_html_report(tmp_path):
    """The report of a thermal analysis: the profile, each channel's overlaid ADEV and trends, the
    tables, the compensated run; analyze --html writes it."""
    from imunoise.analysis.report import html

    d = analyze_by_temperature(chamber(0))
    page = html(d, plotly="cdn")
    assert "Noise and bias by temperature" in page and "thermal-profile" in page
    for c in ("gx", "gy"):
        assert f"thermal-adev-{c}" in page and f"thermal-trends-{c}" in page
    assert "Temperature-compensated whole run" in page and "compensated-gx" in page
    assert page.count("<tr><td>1</td>") + page.count("<tr><td>1 (") >= 2  # the per-segment table of each channel
    assert len(d["profile"]["t_s"]) <= 2000 and d["profile"]["temp_c"][0] == pytest.approx(-20.0, abs=0.5)


def test_by_temperature_applies_the_calibration_first(tmp_path):
    """analyze_path(..., calibration=CAL, by_temperature=...) corrects the samples before the
    segments are analysed, as a whole-run analysis does: a calibration whose only term is a gyro
    bias b shifts every segment's gx bias by -b and says it was applied."""
    from imunoise.analysis import io
    from imunoise.analysis import calibration as cal
    from imunoise.analysis.pipeline import analyze_path
    from imunoise.analysis.thermal import options_from

    rec = chamber(1, plateau_s=1500.0, ramp_s=300.0, steps=(0.0, 40.0, 80.0))
    six = Recording(rec.t, np.column_stack([rec.data, np.zeros((len(rec), 3)), np.full((len(rec), 1), 9.8)]),
                    ("gx", "gy", "gz", "ax", "ay", "az"), rec.temp)
    six.data[:, 3:5] += 1e-3 * np.random.default_rng(2).standard_normal((len(rec), 2))
    six.data[:, 5] += 1e-3 * np.random.default_rng(3).standard_normal(len(rec))
    p = tmp_path / "c.parquet"
    io.write(six, p)
    doc = cal.identity()
    doc["gyro"]["bias"] = [2e-3, 0.0, 0.0]
    calp = tmp_path / "cal.json"
    cal.save(doc, calp)
    opts = options_from(bins="plateaus", min_plateau_s=900, settle_s=120)
    plain = analyze_path(p, by_temperature=opts)
    corrected = analyze_path(p, calibration=calp, by_temperature=opts)
    assert corrected["calibration"] == str(calp)
    for a, b in zip(plain["segments"], corrected["segments"]):
        assert b["channels"]["gx"]["mean"]["value"] == pytest.approx(a["channels"]["gx"]["mean"]["value"] - 2e-3, abs=1e-12)
        assert b["channels"]["gy"]["mean"]["value"] == pytest.approx(a["channels"]["gy"]["mean"]["value"], abs=1e-15)


def test_bin_width_sets_the_ramps_bins_however_they_are_chosen(tmp_path):
    """--bin-width (the service's bin_width_c): the width of a ramp's bins when auto chooses bins,
    as when --bins asks for them; a different width in --bins contradicts it (one line)."""
    from imunoise.analysis.thermal import options_from
    from tests.service.conftest import BIN

    rate = 10.0
    t = np.arange(int(6 * 3600 * rate)) / rate
    temp = 10.0 + 40.0 * t / t[-1]
    rec = Recording(t, 1e-3 * np.random.default_rng(1).standard_normal((len(t), 1)), ("gx",), temp, source="ramp")
    d = analyze_by_temperature(rec, **options_from(bin_width_c=10.0, compensate=False))
    assert d["segmentation"]["method"] == "bins" and d["segmentation"]["bin_width_c"] == 10.0
    assert len(d["segments"]) == 4
    with pytest.raises(ValueError, match="give one"):
        options_from(bins=5, bin_width_c=3)
    path = tmp_path / "r.csv"
    from imunoise.analysis import io
    io.write(rec, path, "csv")
    p = subprocess.run([str(BIN), "analyze", str(path), "--by-temperature", "--bins", "5", "--bin-width", "3"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "--bins" in p.stderr and "give one" in p.stderr and p.stderr.count("\n") == 1, p.stderr
