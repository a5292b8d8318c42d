"""Accuracy of the analysis by temperature (issue #19) on simulated chamber runs over many seeds.

    .venv/bin/python -m bench.thermal_accuracy [--seeds 20] [--presets bmi088,stim300] [--rate 100]
                                               [--hold 7200] [--ramp 1200] [--json OUT]

Three studies, each on recordings simulated with known per-temperature truth
(``imunoise.analysis.simulate``, the seed's T dT bias, noise terms that follow the temperature):

1. **Steps.** -20, 0, 25, 50, 70 degC held ``--hold`` s with ``--ramp`` s ramps, at ``--rate``;
   every gyro's N rises 0.16 %/degC and every accelerometer's 0.17 %/degC (slopes 4e-7
   rad/s/sqrt(Hz) and 3e-6 m/s^2/sqrt(Hz) per degC). Judged: the plateaus found exactly (count,
   each within its tolerance of the step); per segment and channel N within 2 % of the truth at
   that temperature; the truth's bias at each temperature inside the segment's 95 % interval
   (the issue asks 90-98 %); each channel's fitted N slope within 20 % of the true one.
2. **Ramp.** -20 to 70 degC over 8 h: the 5 degC bins cover the range, contiguous, without gaps.
3. **Compensation.** The step profile on a sensor with N and B only (no random walk): its only
   long-term change is the temperature-driven bias (the preset's T, or for a preset without one
   a coefficient swinging the bias by 30 B over the profile). Judged: the compensated whole-run
   B within 15 % of the true B; beside it the same noise without the temperature effect (the
   scatter of B itself) and the uncompensated analysis.

Prints one table per study; the numbers are quoted in docs/noise-model.md ("By temperature").
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from imunoise.analysis.pipeline import analyze  # noqa: E402
from imunoise.analysis.simulate import NoiseTerms, preset, static_recording, truth_at_temperatures  # noqa: E402
from imunoise.analysis.thermal import analyze_by_temperature, segment  # noqa: E402
from imunoise.analysis.types import CHANNELS  # noqa: E402

STEPS = [-20.0, 0.0, 25.0, 50.0, 70.0]
N_SLOPE = {"gyro": 4e-7, "accel": 3e-6}
TOL = 0.5


def profile(hold, ramp, steps=STEPS):
    kt, kT = [0.0], [steps[0]]
    for k, T in enumerate(steps):
        if k:
            kt.append(kt[-1] + ramp)
            kT.append(T)
        kt.append(kt[-1] + hold)
        kT.append(T)
    kt, kT = np.array(kt), np.array(kT)
    return kt[-1], (lambda t: np.interp(t, kt, kT))


def thermal_model(name):
    m = preset(name)
    for sensor in ("gyro", "accel"):
        sm = getattr(m, sensor)
        m = replace(m, **{sensor: replace(sm, noise_per_degC=({"N": N_SLOPE[sensor]},) * 3)})
    return m


def steps_study(a, name):
    duration, temp = profile(a.hold, a.ramp)
    model = thermal_model(name)
    found, n_err, cover, slope_err = [], [], [], []
    for seed in range(a.seeds):
        rec = static_recording(duration, a.rate, model, seed=seed, temperature=temp)
        truth = rec.meta["truth"]
        doc = analyze_by_temperature(rec)
        segs = doc["segments"]
        ok = len(segs) == len(STEPS) and all(abs(s["temp_c"] - T) <= TOL for s, T in zip(segs, STEPS))
        found.append(ok)
        if not ok:
            continue
        per_t = truth_at_temperatures(model, truth, STEPS, a.rate)
        for s, tt in zip(segs, per_t):
            for c in CHANNELS:
                ch = s["channels"][c]
                n = ch["terms"]["N"]["value"]
                n_err.append(abs(n / tt["terms"][c]["N"] - 1.0) if n else np.inf)
                m = ch["mean"]
                cover.append(m["lo"] <= tt["mean"][c] <= m["hi"])
        for c in CHANNELS:
            est = (doc["trends"][c]["N"].get("per_degC") or {}).get("value")
            true = N_SLOPE["gyro" if c[0] == "g" else "accel"]
            slope_err.append(abs(est / true - 1.0) if est is not None else np.inf)
        print(f"  {name} seed {seed}: N worst {100 * max(n_err[-30:]):.2f} %, bias covered "
              f"{sum(cover[-30:])}/30", file=sys.stderr, flush=True)
    n_err, slope_err = np.array(n_err), np.array(slope_err)
    return {"preset": name, "seeds": a.seeds, "plateaus_exact": int(sum(found)),
            "N_within_2pct": float(np.mean(n_err <= 0.02)) if n_err.size else None,
            "N_err_median": float(np.median(n_err)) if n_err.size else None,
            "N_err_max": float(n_err.max()) if n_err.size else None,
            "bias_coverage": float(np.mean(cover)) if cover else None, "bias_cases": len(cover),
            "N_slope_within_20pct": float(np.mean(slope_err <= 0.2)) if slope_err.size else None,
            "N_slope_err_max": float(slope_err.max()) if slope_err.size else None}


def ramp_study(a):
    out = []
    for seed in range(min(a.seeds, 5)):
        rate = 10.0
        t = np.arange(int(8 * 3600 * rate)) / rate
        T = -20.0 + 90.0 * t / t[-1] + 0.02 * np.random.default_rng(seed).standard_normal(t.size)
        seg = segment(t, T, method="auto")
        bins = seg.segments
        contiguous = all(b.start == c.stop for b, c in zip(bins[1:], bins[:-1]))
        centres = [round((b.temp_lo_c + b.temp_hi_c) / 2 / 5 - 0.5) for b in bins]
        no_gap = centres == list(range(centres[0], centres[0] + len(centres)))
        covered = (bins[0].temp_lo_c <= -20.0 + 5.0) and (bins[-1].temp_hi_c >= 70.0 - 5.0)
        out.append({"seed": seed, "method": seg.method, "bins": len(bins), "contiguous": contiguous,
                    "no_gap": no_gap, "covers_range": covered, "first": bins[0].temp_lo_c, "last": bins[-1].temp_hi_c})
    return out


#: a preset without a temperature coefficient gets one that swings its bias by this many B over the profile
SWING_IN_B = 30.0


def compensation_study(a, name):
    duration, temp = profile(a.hold, a.ramp)
    m = preset(name)
    span = max(STEPS) - min(STEPS)
    for sensor in ("gyro", "accel"):
        sm = getattr(m, sensor)
        T = sm.T if np.any(sm.T) else np.array([SWING_IN_B * t.B / span for t in sm.noise])
        m = replace(m, **{sensor: replace(sm, noise=tuple(NoiseTerms(N=t.N, B=t.B) for t in sm.noise), T=T)})
    # the same noise (same seed: the channels' streams do not depend on the deterministic terms)
    # without the temperature coefficients: the scatter of B itself
    still = replace(m, gyro=replace(m.gyro, T=np.zeros(3)), accel=replace(m.accel, T=np.zeros(3)))
    comp, raw, floor, spurious, control = [], [], [], [], []
    for seed in range(a.seeds):
        rec = static_recording(duration, a.rate, m, seed=1000 + seed, temperature=temp)
        truth = rec.meta["truth"]["channels"]
        doc = analyze_by_temperature(rec)
        whole = analyze(rec)
        ctrl = analyze(static_recording(duration, a.rate, still, seed=1000 + seed, temperature=temp))
        for c in CHANNELS:
            b_true = truth[c]["terms"]["B"]
            bc = doc["compensated"]["channels"][c]["terms"]["B"]["value"]
            bu = whole["channels"][c]["terms"]["B"]["value"]
            comp.append(abs(bc / b_true - 1.0) if bc else np.inf)
            b0 = ctrl["channels"][c]["terms"]["B"]["value"]
            control.append(abs(b0 / b_true - 1.0) if b0 else np.inf)
            raw.append((bu / b_true) if bu else np.nan)
            wc = whole["channels"][c]
            tau, adev = np.asarray(wc["tau"]), np.asarray(wc["adev"], dtype=float)
            floor.append(float(np.nanmax(adev[tau >= 100.0])) / (0.664 * b_true))
            spurious.append(any((wc["terms"][t].get("value") or 0) > 0 for t in ("K", "R")))
        print(f"  {name} compensation seed {seed}: worst {100 * max(comp[-6:]):.1f} %", file=sys.stderr, flush=True)
    comp, control = np.array(comp), np.array(control)
    return {"preset": name, "cases": int(comp.size), "B_within_15pct": float(np.mean(comp <= 0.15)),
            "control_B_within_15pct": float(np.mean(control <= 0.15)), "control_B_err_max": float(control.max()),
            "swing_in_B": None if np.any(preset(name).gyro.T) else SWING_IN_B,
            "B_err_median": float(np.median(comp)), "B_err_max": float(comp.max()),
            "uncompensated_B_over_true_median": float(np.nanmedian(raw)),
            "uncompensated_B_over_true_min": float(np.nanmin(raw)),
            "uncompensated_adev_max_over_floor_median": float(np.median(floor)),
            "uncompensated_spurious_K_or_R": float(np.mean(spurious))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--presets", default="bmi088,stim300")
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--hold", type=float, default=7200.0, help="each step's hold, s (7200: the issue's 2 h plateaus)")
    ap.add_argument("--ramp", type=float, default=1200.0, help="ramps between steps, s (1200: 20 min)")
    ap.add_argument("--only", default="steps,compensation,ramp", help="the studies to run (default all three)")
    ap.add_argument("--json", default=None, metavar="OUT")
    a = ap.parse_args(argv)
    only = set(a.only.split(","))
    t0 = time.perf_counter()
    res = {"steps": [], "ramp": [], "compensation": []}
    for name in a.presets.split(","):
        if "steps" in only:
            res["steps"].append(steps_study(a, name))
        if "compensation" in only:
            res["compensation"].append(compensation_study(a, name))
    if "ramp" in only:
        res["ramp"] = ramp_study(a)
    print(f"\nSteps {STEPS} degC, {a.hold:g} s holds, {a.ramp:g} s ramps, {a.rate:g} Hz, {a.seeds} seeds "
          f"(N slopes {N_SLOPE['gyro']:g} and {N_SLOPE['accel']:g} per degC)")
    print("| preset | plateaus exact | N within 2 % | N error median / max | bias in 95 % interval | N slope within 20 % |")
    print("|---|---|---|---|---|---|")
    for r in res["steps"]:
        print(f"| {r['preset']} | {r['plateaus_exact']}/{r['seeds']} | {100 * r['N_within_2pct']:.1f} % | "
              f"{100 * r['N_err_median']:.2f} / {100 * r['N_err_max']:.2f} % | {100 * r['bias_coverage']:.1f} % "
              f"of {r['bias_cases']} | {100 * r['N_slope_within_20pct']:.0f} % (worst {100 * r['N_slope_err_max']:.1f} %) |")
    print("\nCompensation (N and B only; the bias follows the model's T dT)")
    print("| preset | compensated B within 15 % | error median / max | no temperature effect: within 15 %, max | "
          "uncompensated B / true (median, min) | uncompensated ADEV max beyond 100 s / true floor (median) | "
          "uncompensated K or R reported |")
    print("|---|---|---|---|---|---|---|")
    for r in res["compensation"]:
        print(f"| {r['preset']} | {100 * r['B_within_15pct']:.0f} % of {r['cases']} | {100 * r['B_err_median']:.1f} / "
              f"{100 * r['B_err_max']:.1f} % | {100 * r['control_B_within_15pct']:.0f} %, {100 * r['control_B_err_max']:.1f} % | "
              f"{r['uncompensated_B_over_true_median']:.3g}x, "
              f"{r['uncompensated_B_over_true_min']:.3g}x | {r['uncompensated_adev_max_over_floor_median']:.3g}x | "
              f"{100 * r['uncompensated_spurious_K_or_R']:.0f} % |")
    ok = all(r["contiguous"] and r["no_gap"] and r["covers_range"] for r in res["ramp"])
    if res["ramp"]:
        print(f"\nRamp -20 to 70 degC over 8 h: {len(res['ramp'])} runs, "
              f"{res['ramp'][0]['bins']} bins of 5 degC each ({res['ramp'][0]['method']}), "
              f"contiguous and covering the range: {'all' if ok else 'NOT all'}")
    print(f"({time.perf_counter() - t0:.0f} s)")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
