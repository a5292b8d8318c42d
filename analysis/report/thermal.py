"""Self-contained HTML report of an ``imunoise.thermal/1`` document (issue #19).

What a thermal-chamber engineer reads off it: the temperature profile with the segments that were
analysed marked on it; per channel the Allan deviation of every segment overlaid, coloured by its
temperature; the bias against temperature with each segment's 95 % interval and the fitted
polynomial (the seed's T dT, or its lookup table); N, B and K against temperature with their
intervals and the fitted trend; the tables behind the plots (SI and human units); and the
temperature-compensated whole run. plotly.js is loaded as in :func:`imunoise.analysis.report.html`.
"""

from __future__ import annotations

import json

from imunoise.analysis.noise.model import NAMES
from imunoise.analysis.noise.units import human_units, rate_to_human, rate_unit, to_human
from imunoise.analysis.report.html import _CSS, _checks_list, _esc, _figure, _terms_table, plotly_script
from imunoise.analysis.report.table import fmt_interval

TREND_TERMS = ("N", "B", "K")


def temp_color(T: float, lo: float, hi: float) -> str:
    """Blue (coldest) to red (hottest), as a chamber engineer reads a temperature."""
    x = 0.5 if hi <= lo else min(max((T - lo) / (hi - lo), 0.0), 1.0)
    r, g, b = int(40 + 200 * x), int(90 + 40 * (1 - abs(2 * x - 1))), int(230 - 200 * x)
    return f"rgb({r},{g},{b})"


def _html_fig(fig, div_id: str) -> str:
    return fig.to_html(full_html=False, include_plotlyjs=False, include_mathjax=False, div_id=div_id,
                       config={"displaylogo": False, "responsive": True})


def _profile_figure(doc: dict) -> str:
    import plotly.graph_objects as go

    prof = doc.get("profile") or {}
    fig = go.Figure()
    h = 1 / 3600.0
    if prof.get("t_s"):
        fig.add_trace(go.Scatter(x=[t * h for t in prof["t_s"]], y=prof["temp_c"], mode="lines", name="temperature",
                                 line={"color": "#444"}))
    segs = doc["segments"]
    temps = [s["temp_c"] for s in segs]
    lo, hi = min(temps), max(temps)
    for k, s in enumerate(segs):
        fig.add_vrect(x0=s["t_start_s"] * h, x1=s["t_end_s"] * h, fillcolor=temp_color(s["temp_c"], lo, hi),
                      opacity=0.25, line_width=0, annotation_text=f"{k + 1}", annotation_position="top left")
    fig.update_layout(title="Temperature profile; the analysed segments shaded", height=360, template="plotly_white",
                      margin={"l": 70, "r": 20, "t": 50, "b": 50}, xaxis={"title": "time (h)"},
                      yaxis={"title": "temperature (degC)"}, showlegend=False)
    return _html_fig(fig, "thermal-profile")


def _adev_overlay(c: str, doc: dict) -> str:
    import plotly.graph_objects as go

    segs = doc["segments"]
    temps = [s["temp_c"] for s in segs]
    lo, hi = min(temps), max(temps)
    fig = go.Figure()
    unit = None
    for k, s in enumerate(segs):
        ch = s["channels"].get(c)
        if not ch:
            continue
        unit = ch["unit"]
        fig.add_trace(go.Scatter(x=ch["tau"], y=ch["adev"], mode="lines+markers", marker={"size": 4},
                                 line={"color": temp_color(s["temp_c"], lo, hi)},
                                 name=f"{s['temp_c']:.3g} degC (segment {k + 1})"))
    comp = ((doc.get("compensated") or {}).get("channels") or {}).get(c)
    if comp and comp.get("tau"):
        fig.add_trace(go.Scatter(x=comp["tau"], y=comp["adev"], mode="lines", name="whole run, compensated",
                                 line={"color": "#000", "dash": "dot"}))
    fig.update_layout(title=f"{c}: Allan deviation per segment ({unit})", height=420, template="plotly_white",
                      margin={"l": 70, "r": 20, "t": 50, "b": 50},
                      xaxis={"type": "log", "title": "tau (s)", "exponentformat": "power"},
                      yaxis={"type": "log", "title": f"sigma(tau) ({unit})", "exponentformat": "power"},
                      legend={"font": {"size": 11}})
    return _html_fig(fig, f"thermal-adev-{c}")


def _err(points):
    return {"type": "data", "symmetric": False, "array": [p[3] - p[1] for p in points],
            "arrayminus": [p[1] - p[2] for p in points]}


def _trend_figure(c: str, doc: dict) -> str:
    """The bias and N, B, K against temperature (SI), with intervals and the fitted curves."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    segs, tr = doc["segments"], doc["trends"].get(c) or {}
    fig = make_subplots(rows=1, cols=4, subplot_titles=["bias"] + [f"{t}: {NAMES[t]}" for t in TREND_TERMS],
                        horizontal_spacing=0.07)
    pts = [(s["temp_c"], m["value"], m["lo"], m["hi"]) for s in segs
           if (m := (s["channels"].get(c) or {}).get("mean")) and m.get("value") is not None and m.get("lo") is not None]
    if pts:
        fig.add_trace(go.Scatter(x=[p[0] for p in pts], y=[p[1] for p in pts], mode="markers", error_y=_err(pts),
                                 name="bias (95 %)", marker={"color": "#1f77b4"}), row=1, col=1)
    bias = tr.get("bias") or {}
    if bias.get("coeffs") and pts:
        x0, x1 = min(p[0] for p in pts), max(p[0] for p in pts)
        xs = [x0 + (x1 - x0) * i / 50 for i in range(51)]
        ys = [sum(cf * x**j for j, cf in enumerate(bias["coeffs"])) for x in xs]
        fig.add_trace(go.Scatter(x=xs, y=ys, mode="lines", name=f"degree-{bias['degree']} fit",
                                 line={"color": "#000"}), row=1, col=1)
    for col, t in enumerate(TREND_TERMS, start=2):
        tp = [(s["temp_c"], tj["value"], tj.get("lo"), tj.get("hi")) for s in segs
              if (tj := ((s["channels"].get(c) or {}).get("terms") or {}).get(t)) and tj.get("value") is not None]
        tp = [(x, v, lo if lo is not None else v, hi if hi is not None else v) for x, v, lo, hi in tp]
        if tp:
            fig.add_trace(go.Scatter(x=[p[0] for p in tp], y=[p[1] for p in tp], mode="markers", error_y=_err(tp),
                                     name=f"{t} (95 %)", marker={"color": "#2ca02c"}), row=1, col=col)
        line = tr.get(t) or {}
        if line.get("per_degC") and tp:
            a, b, xc = line["value_at_c"]["value"], line["per_degC"]["value"], line["value_at_c"]["temp_c"]
            xs = [min(p[0] for p in tp), max(p[0] for p in tp)]
            fig.add_trace(go.Scatter(x=xs, y=[a + b * (x - xc) for x in xs], mode="lines", name=f"{t} trend",
                                     line={"color": "#000", "dash": "dash"}), row=1, col=col)
    fig.update_xaxes(title_text="degC")
    fig.update_layout(title=f"{c}: against temperature (SI)", height=360, template="plotly_white", showlegend=False,
                      margin={"l": 60, "r": 20, "t": 70, "b": 50})
    return _html_fig(fig, f"thermal-trends-{c}")


def _human(sensor: str, t: str, tj: dict) -> str:
    u = (human_units(sensor, t) or [None])[0]
    if not u:
        return fmt_interval(tj.get("value"), tj.get("lo"), tj.get("hi")) + f" {tj.get('unit', '')}"
    return fmt_interval(*(to_human(sensor, t, tj.get(k), u) for k in ("value", "lo", "hi"))) + f" {u}"


def _segment_table(c: str, doc: dict) -> str:
    sensor = "gyro" if c.startswith("g") else "accel"
    rows = [f"<div class='wide'><table><tr><th>segment</th><th>temperature (degC)</th><th>duration</th>"
            f"<th>bias ({_esc(rate_unit(sensor))}, 95 %)</th>" + "".join(f"<th>{t}</th>" for t in TREND_TERMS) + "</tr>"]
    for k, s in enumerate(doc["segments"]):
        ch = s["channels"].get(c)
        if not ch:
            continue
        m = ch["mean"]
        bias = fmt_interval(*(None if m.get(x) is None else rate_to_human(sensor, m[x]) for x in ("value", "lo", "hi")))
        cells = "".join(f"<td class='num'>{_esc(_human(sensor, t, ch['terms'][t]))}</td>" for t in TREND_TERMS)
        rows.append(f"<tr><td>{k + 1}{'' if not s.get('direction') else ' (' + _esc(s['direction']) + ')'}</td>"
                    f"<td class='num'>{s['temp_c']:.4g} ({s['temp_lo_c']:.4g} to {s['temp_hi_c']:.4g})</td>"
                    f"<td class='num'>{s['duration_s'] / 60:.0f} min</td><td class='num'>{_esc(bias)}</td>{cells}</tr>")
    rows.append("</table></div>")
    return "\n".join(rows)


def _trend_table(c: str, doc: dict) -> str:
    tr = doc["trends"].get(c) or {}
    rows = ["<div class='wide'><table><tr><th>quantity</th><th>per degC (95 %)</th><th>p (no dependence)</th>"
            "<th>note</th></tr>"]
    bias = tr.get("bias") or {}
    if bias.get("coeffs"):
        coeffs = ", ".join(f"{v:.4g}" for v in bias["coeffs"])
        rows.append(f"<tr><td>bias ({_esc(bias['unit'])})</td><td class='num'>polynomial of degree {bias['degree']}, "
                    f"coefficients (lowest first) {_esc(coeffs)}</td><td></td><td class='muted'>chi2 {bias['chi2']:.3g} "
                    f"for {bias['dof']} dof</td></tr>")
    else:
        rows.append(f"<tr><td>bias</td><td>-</td><td></td><td class='muted'>{_esc(bias.get('reason', ''))}</td></tr>")
    for t in TREND_TERMS:
        line = tr.get(t) or {}
        if line.get("per_degC"):
            pd = line["per_degC"]
            p = line.get("p_no_dependence")
            rows.append(f"<tr><td>{t} ({_esc(line.get('unit') or '')})</td><td class='num'>"
                        f"{_esc(fmt_interval(pd['value'], pd['lo'], pd['hi']))}</td>"
                        f"<td class='num'>{'-' if p is None else f'{p:.2g}'}</td><td></td></tr>")
        else:
            rows.append(f"<tr><td>{t}</td><td>-</td><td></td><td class='muted'>{_esc(line.get('reason', ''))}</td></tr>")
    for h in tr.get("hysteresis") or []:
        d = h["up_minus_down"]
        rows.append(f"<tr><td>hysteresis at {h['temp_c']:.3g} degC (bias up minus down, {_esc(d['unit'])})</td>"
                    f"<td class='num'>{_esc(fmt_interval(d['value'], d['lo'], d['hi']))}</td><td></td><td></td></tr>")
    rows.append("</table></div>")
    return "\n".join(rows)


def html(doc: dict, plotly: str = "inline") -> str:
    """The report of an ``imunoise.thermal/1`` document as one HTML string (``plotly`` as in
    :func:`imunoise.analysis.report.html`)."""
    src = doc.get("source", "")
    seg = doc["segmentation"]
    segs = doc["segments"]
    channels = list(segs[0]["channels"]) if segs else []
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
             f"<title>imunoise thermal analysis: {_esc(src)}</title><style>{_CSS}</style>{plotly_script(plotly)}</head><body>",
             f"<h1>Noise and bias by temperature: {_esc(src)}</h1>",
             f"<p>{len(segs)} segment(s) by <b>{_esc(seg['method'])}</b>: {_esc(seg['reason'])}. "
             f"{doc['duration_s'] / 3600:.3g} h at {doc['rate_hz']:.6g} Hz. Intervals are 95 %. "
             f"<span class='muted'>{_esc(doc.get('bias_uncertainty', ''))}</span></p>",
             _profile_figure(doc)]
    for c in channels:
        parts.append(f"<h2 id='ch-{_esc(c)}'>{_esc(c)}</h2>")
        parts.append(_adev_overlay(c, doc))
        parts.append(_trend_figure(c, doc))
        parts.append("<h3>Per segment</h3>" + _segment_table(c, doc))
        parts.append("<h3>Trends</h3>" + _trend_table(c, doc))
    comp = doc.get("compensated")
    parts.append("<h2 id='compensated'>Temperature-compensated whole run</h2>")
    if comp:
        parts.append(f"<p>{_esc(comp['model'])}; {comp['duration_s'] / 3600:.3g} h, {comp['samples']} samples.</p>")
        for c, ch in comp["channels"].items():
            parts.append(f"<h3>{_esc(c)}</h3>")
            if ch.get("tau") and ch.get("unit"):
                parts.append(_figure(f"compensated-{c}", {**ch, "fit": ch.get("fit") or {}}))
            parts.append(_terms_table(ch))
            parts.append(_checks_list(ch.get("checks") or []))
    else:
        parts.append("<p class='muted'>not computed (no bias model, or --no-compensate)</p>")
    checks = [dict(c, message=f"segment {k + 1}: {c['message']}") for k, s in enumerate(segs) for c in s.get("checks") or []]
    parts.append("<h2>Data checks</h2>" + _checks_list(checks))
    parts.append("<script type='application/json' id='imunoise-analysis'>"
                 + json.dumps({"schema": doc["schema"], "source": src, "rate_hz": doc["rate_hz"],
                               "duration_s": doc["duration_s"], "segments": len(segs)}).replace("</", "<\\/")
                 + "</script></body></html>")
    return "\n".join(p for p in parts if p)


__all__ = ["html", "temp_color"]
