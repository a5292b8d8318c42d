"""Self-contained HTML report of an ``imunoise.analysis/1`` document.

By default one file that works offline: plotly.js is embedded from the installed ``plotly``
package (no CDN, no network; 4.6 MB of the file). ``plotly=`` chooses otherwise: ``"cdn"`` (a
``<script src>`` of cdn.plot.ly, for reports that travel by mail and open online), or the address
of a plotly.min.js to reference (the service's reports use the copy it serves at
``/vendor/plotly-VERSION.min.js``; ``imunoise analyze --html-plotly directory`` writes one beside
the report). Per channel: the log-log overlapping ADEV with its 95 % band, the fitted IEEE 952
curve, each resolved term's asymptote, the minimum marked; the table of terms (fit and slope
reading, 95 % intervals, SI and human units) and the data checks. A slope reading that disagrees
with the fit (``agrees_with_fit`` false, :func:`imunoise.analysis.noise.slope.agreement`) is marked
in the table with the reason, and a caveat names it above the channel's table and under the
summary.
"""

from __future__ import annotations

import html as _html
import json

from imunoise.analysis.noise.model import NAMES, TERMS
from imunoise.analysis.noise.slope import AGREEMENT_FACTOR, recorded_agreement
from imunoise.analysis.report.table import fmt_interval

_COLORS = {"Q": "#9467bd", "N": "#1f77b4", "B": "#2ca02c", "K": "#d62728", "R": "#8c564b"}

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:1.5em auto;max-width:1100px;color:#222;padding:0 1em}
h1{font-size:1.4em}h2{font-size:1.15em;margin-top:2em;border-bottom:1px solid #ddd;padding-bottom:.2em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}td,th{border:1px solid #ddd;padding:.25em .5em;text-align:left;vertical-align:top}
th{background:#f5f5f5}.num{font-family:ui-monospace,Menlo,Consolas,monospace;white-space:nowrap}
.caveat{border-left:4px solid #b36b00;background:#fff7e6;padding:.4em .8em;margin:.6em 0}.caveat ul{margin:.3em 0}
tr.disagrees td{background:#fff7e6}
.wide{overflow-x:auto}table.summary{width:100%}table.summary td{min-width:0}.sev-info{color:#555}.sev-warning{color:#b36b00}.sev-error{color:#c00;font-weight:bold}.muted{color:#777;font-size:.85em}
"""


def _esc(x) -> str:
    return _html.escape(str(x))


def _figure(name: str, ch: dict) -> str:
    import plotly.graph_objects as go

    fig = go.Figure()
    tau, dev, lo, hi = ch["tau"], ch["adev"], ch["lo"], ch["hi"]
    unit = ch["unit"]
    band_x = list(tau) + list(tau)[::-1]
    band_y = [h if h is not None else d for h, d in zip(hi, dev)] + [
        v if v is not None else d for v, d in zip(lo, dev)][::-1]
    fig.add_trace(go.Scatter(x=band_x, y=band_y, fill="toself", fillcolor="rgba(31,119,180,0.15)",
                             line={"width": 0}, hoverinfo="skip", name=f"{int(100 * ch.get('curve_confidence', 0.95))} % band"))
    fig.add_trace(go.Scatter(x=tau, y=dev, mode="markers+lines", name="overlapping ADEV",
                             line={"color": "#1f77b4"}, marker={"size": 6}))
    fit = ch.get("fit") or {}
    if fit.get("tau"):
        fig.add_trace(go.Scatter(x=fit["tau"], y=fit["adev"], mode="lines", name="fitted model",
                                 line={"color": "#000", "width": 2}))
        for t, ys in (fit.get("asymptotes") or {}).items():
            fig.add_trace(go.Scatter(x=fit["tau"], y=ys, mode="lines", name=f"{t}: {NAMES[t]}",
                                     line={"color": _COLORS[t], "dash": "dash", "width": 1.5}))
    sl = ch.get("slope") or {}
    if sl.get("tau_min") is not None:
        fig.add_trace(go.Scatter(x=[sl["tau_min"]], y=[sl["adev_min"]], mode="markers", name="minimum",
                                 marker={"symbol": "star", "size": 14, "color": "#2ca02c"}))
    ys = [v for v in list(dev) + list(lo) + list(hi) if v]
    ymin, ymax = (min(ys) / 3, max(ys) * 3) if ys else (None, None)
    import math

    fig.update_layout(
        title=f"{name}: Allan deviation ({unit})", height=460, margin={"l": 70, "r": 20, "t": 50, "b": 50},
        xaxis={"type": "log", "title": "tau (s)", "exponentformat": "power"},
        yaxis={"type": "log", "title": f"sigma(tau) ({unit})", "exponentformat": "power",
               "range": [math.log10(ymin), math.log10(ymax)] if ymin else None},
        legend={"font": {"size": 11}}, template="plotly_white",
    )
    return fig.to_html(full_html=False, include_plotlyjs=False, include_mathjax=False,
                       div_id=f"adev-{name}", config={"displaylogo": False, "responsive": True})


def _disagreeing(ch: dict) -> list:
    """``(term, slope reading, agreement)`` of the channel's slope readings that contradict the fit."""
    out = []
    for t in TERMS:
        a = recorded_agreement(ch, t)
        if a["agrees_with_fit"] is False:
            out.append((t, (ch.get("slope") or {}).get(t) or {}, a))
    return out


def _caveat(ch: dict) -> str:
    """The visible caveat over a channel's table where a slope reading contradicts the fit."""
    bad = _disagreeing(ch)
    if not bad:
        return ""
    items = "".join(
        f"<li>the slope reading of <b>{t}</b>, {_esc(fmt_interval(src.get('value'), None, None))} {_esc(src.get('unit', ''))}, "
        f"disagrees with the fit: {_esc(a['agreement'])}</li>" for t, src, a in bad)
    return (f"<div class='caveat' role='note'><b>Caveat:</b> "
            f"{'slope readings that contradict' if len(bad) > 1 else 'a slope reading that contradicts'} the fit (more than {AGREEMENT_FACTOR:g}x outside its 95 % interval, or above {AGREEMENT_FACTOR:g}x "
            f"its upper limit); the fit is the number to use.<ul>{items}</ul></div>")


def _terms_table(ch: dict) -> str:
    rows = ["<div class='wide'><table><tr><th>term</th><th>method</th><th>SI (95 % interval)</th><th>human units</th><th>note</th></tr>"]
    for t in TERMS:
        for method, src in (("fit", ch["terms"][t]), ("slope", (ch.get("slope") or {}).get(t) or {})):
            si = f"{fmt_interval(src.get('value'), src.get('lo'), src.get('hi'))} {src.get('unit', '')}"
            human = "<br>".join(f"{_esc(fmt_interval(h['value'], h['lo'], h['hi']))} {_esc(h['unit'])}"
                                for h in src.get("human") or [])
            note = src.get("reason") or src.get("note") or ""
            a = recorded_agreement(ch, t) if method == "slope" else {"agrees_with_fit": None}
            if (method == "slope" and src.get("tau") is not None and src.get("status") != "not_offered"
                    and "read at tau" not in str(a.get("agreement") or "")):
                note = (note + " " if note else "") + f"read at tau = {src['tau']:.4g} s"
            label = f"<b>{t}</b><br><span class='muted'>{_esc(NAMES[t])}</span>" if method == "fit" else ""
            if a["agrees_with_fit"] is False:
                rows.append(f"<tr class='disagrees'><td>{label}</td><td>{method}</td>"
                            f"<td class='num' title='{_esc(a['agreement'])}'>&#9888; {_esc(si)}</td>"
                            f"<td class='num'>{human}</td><td><span class='sev-warning'><b>disagrees with the fit:</b> "
                            f"{_esc(a['agreement'])}</span> <span class='muted'>{_esc(note)}</span></td></tr>")
                continue
            rows.append(f"<tr><td>{label}</td><td>{method}</td><td class='num'>{_esc(si)}</td>"
                        f"<td class='num'>{human}</td><td class='muted'>{_esc(note)}</td></tr>")
    rows.append("</table></div>")
    return "\n".join(rows)


def _summary_cell(h: dict) -> str:
    """A summary cell on up to three short lines (value, interval, unit) so that the five terms
    fit the page's width (on one line each, the R column fell behind a scrollbar at 1400 px)."""
    value, lo, hi = h.get("value"), h.get("lo"), h.get("hi")
    unit = f"<br><span class='muted'>{_esc(h['unit'])}</span>" if h.get("unit") else ""
    if value is None or (lo is None and hi is None):
        return f"<span class='num'>{_esc(fmt_interval(value, lo, hi))}</span>{unit}"
    band = fmt_interval(value, lo, hi)[len(fmt_interval(value, None, None)):].strip()
    return (f"<span class='num'>{_esc(fmt_interval(value, None, None))}</span><br>"
            f"<span class='num muted'>{_esc(band)}</span>{unit}")


def _checks_list(checks: list) -> str:
    if not checks:
        return "<p class='muted'>no findings</p>"
    items = [f"<li class='sev-{_esc(c['severity'])}'><b>{_esc(c['severity'])}</b> "
             f"<code>{_esc(c['code'])}</code>: {_esc(c['message'])}</li>" for c in checks]
    return "<ul>" + "\n".join(items) + "</ul>"


def plotly_script(plotly: str = "inline") -> str:
    """The ``<script>`` element that loads plotly.js: ``"inline"`` embeds it, ``"cdn"`` references
    the installed version on cdn.plot.ly, anything else is used as the script's address (a URL
    or a path relative to the report)."""
    if plotly == "inline":
        from plotly.offline import get_plotlyjs

        return f"<script type='text/javascript'>{get_plotlyjs()}</script>"
    if plotly == "cdn":
        import plotly as _plotly

        plotly = f"https://cdn.plot.ly/plotly-{_plotly.__version__}.min.js"
    if not plotly:
        raise ValueError("plotly: 'inline', 'cdn' or the address of a plotly.min.js, not an empty string")
    return f"<script type='text/javascript' charset='utf-8' src='{_esc(plotly)}'></script>"


def html(result: dict, plotly: str = "inline") -> str:
    """The report of an ``imunoise.analysis/1`` document as one HTML string.

    ``plotly``: how the report gets plotly.js (:func:`plotly_script`); the default embeds it, so
    the file works offline and alone. An ``imunoise.thermal/1`` document (an analysis by
    temperature) gets its own report, :func:`imunoise.analysis.report.thermal.html`."""
    if result.get("schema") == "imunoise.thermal/1":
        from imunoise.analysis.report import thermal

        return thermal.html(result, plotly)
    src = result.get("source", "")
    head = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>imunoise analysis: {_esc(src)}</title><style>{_CSS}</style>"
            f"{plotly_script(plotly)}</head><body>")
    sw = result.get("software") or {}
    parts = [head, f"<h1>Noise analysis: {_esc(src)}</h1>",
             f"<p>{result['samples']} samples, {result['duration_s']:.6g} s at {result['rate_hz']:.6g} Hz. "
             f"Model (IEEE Std 952): <code>{_esc(result.get('model', ''))}</code>. Intervals are 95 %. "
             f"<span class='muted'>{_esc(sw.get('name', 'imunoise'))} {_esc(sw.get('version', ''))}, "
             f"{_esc(result.get('created', ''))}</span></p>",
             "<h2>Data checks</h2>", _checks_list(result.get("checks", []))]
    # summary table: fit values in human units
    parts.append("<h2>Summary (fit)</h2><div class='wide'><table class='summary'><tr><th>channel</th>" + "".join(f"<th>{t}</th>" for t in TERMS) + "</tr>")
    for name, ch in result["channels"].items():
        cells = []
        for t in TERMS:
            tj = ch["terms"][t]
            h = (tj.get("human") or [{}])[0]
            cells.append(f"<td>{_summary_cell(h)}</td>")
        parts.append(f"<tr><td><a href='#ch-{_esc(name)}'>{_esc(name)}</a></td>{''.join(cells)}</tr>")
    parts.append("</table></div>")
    bad = [f"<a href='#ch-{_esc(name)}'>{_esc(name)}</a> {t}" for name, ch in result["channels"].items()
           for t, _src, _a in _disagreeing(ch)]
    if bad:
        parts.append(f"<p class='caveat' role='note'><b>Caveat:</b> the slope reading{'s' if len(bad) > 1 else ''} of "
                     f"{', '.join(bad)} disagree{'' if len(bad) > 1 else 's'} with the fit (see the channel); the fit is "
                     "the number to use.</p>")
    for name, ch in result["channels"].items():
        parts.append(f"<h2 id='ch-{_esc(name)}'>{_esc(name)} ({_esc(ch['sensor'])}, {_esc(ch['unit'])})</h2>")
        parts.append(_figure(name, ch))
        parts.append(_caveat(ch))
        parts.append(_terms_table(ch))
        fit = ch.get("fit") or {}
        if fit.get("chi2") is not None:
            parts.append(f"<p class='muted'>fit over tau {fit['tau_fitted'][0]:.4g} to {fit['tau_fitted'][1]:.4g} s "
                         f"({fit['points']} points): chi2 = {fit['chi2']:.3g} for {fit['dof']} degrees of freedom "
                         f"(p = {fit['p_value']:.2g}); {_esc(fit.get('method', ''))}</p>")
        parts.append("<h3>Checks</h3>" + _checks_list(ch.get("checks", [])))
    parts.append("<script type='application/json' id='imunoise-analysis'>"
                 + json.dumps({k: result[k] for k in ("schema", "source", "rate_hz", "duration_s", "samples")})
                 .replace("</", "<\\/") + "</script>")
    parts.append("</body></html>")
    return "\n".join(parts)
