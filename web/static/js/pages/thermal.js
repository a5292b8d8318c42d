// An analysis by temperature (imunoise.thermal/1, issue #19): the temperature profile with the
// analysed segments shaded; per channel the Allan deviation of every segment overlaid, coloured
// from blue (coldest) to red (hottest); the bias and N, B, K against temperature with their 95 %
// intervals and the fitted polynomial / trend line; the per-segment table and the trends; the
// temperature-compensated whole run; exports of one segment (the worst by default).

import { api, download } from '../api.js';
import { CHANNELS, TERM_NAMES } from '../colors.js';
import { CONFIG, UNITS, channelTraces, layout, plotly } from '../adev.js';
import { field, h, replace, table } from '../dom.js';
import { bytes, duration, interval, isNum, num, rate, runName, when } from '../fmt.js';
import { act, notify, reportLink, showError } from '../ui.js';

const UNIT_KEY = 'imunoise.units';
const TREND_TERMS = ['N', 'B', 'K'];

/** Blue (coldest) to red (hottest), as analysis/report/thermal.py's temp_color. */
export function tempColor(T, lo, hi) {
  const x = hi <= lo ? 0.5 : Math.min(Math.max((T - lo) / (hi - lo), 0), 1);
  const r = Math.round(40 + 200 * x); const g = Math.round(90 + 40 * (1 - Math.abs(2 * x - 1))); const b = Math.round(230 - 200 * x);
  return `rgb(${r},${g},${b})`;
}

const sensorOf = (c) => (c.startsWith('g') ? 'gyro' : 'accel');

function profilePlot(el, r) {
  const segs = r.segments; const temps = segs.map((s) => s.temp_c);
  const lo = Math.min(...temps); const hi = Math.max(...temps);
  const p = r.profile || {};
  const traces = [{ type: 'scatter', mode: 'lines', x: (p.t_s || []).map((t) => t / 3600), y: p.temp_c || [], name: 'temperature',
    line: { color: '#333', width: 1.5 }, hovertemplate: '%{x:.3f} h<br>%{y:.3f} degC<extra></extra>', meta: { kind: 'profile' } }];
  const shapes = segs.map((s) => ({ type: 'rect', xref: 'x', yref: 'paper', x0: s.t_start_s / 3600, x1: s.t_end_s / 3600, y0: 0, y1: 1,
    fillcolor: tempColor(s.temp_c, lo, hi), opacity: 0.22, line: { width: 0 } }));
  const annotations = segs.map((s, k) => ({ x: (s.t_start_s + s.t_end_s) / 7200, y: 1, yref: 'paper', yanchor: 'bottom', showarrow: false,
    text: `${k + 1}: ${num(s.temp_c, 3)} °C`, font: { size: 11 } }));
  return plotly().then((P) => {
    el.setAttribute('role', 'img');
    el.setAttribute('aria-label', `temperature profile, ${segs.length} segments shaded (table below)`);
    return P.react(el, traces, {
      height: 300, margin: { l: 60, r: 16, t: 36, b: 44 }, shapes, annotations, showlegend: false,
      xaxis: { title: { text: 'time (h)' }, gridcolor: '#dfe2e6' }, yaxis: { title: { text: 'temperature (°C)' }, gridcolor: '#dfe2e6' },
      plot_bgcolor: '#fff', paper_bgcolor: '#fff', font: { family: 'system-ui, -apple-system, Segoe UI, Roboto, sans-serif' },
    }, CONFIG);
  });
}

function adevPlot(el, r, c, units) {
  const segs = r.segments; const temps = segs.map((s) => s.temp_c);
  const lo = Math.min(...temps); const hi = Math.max(...temps);
  const u = UNITS[units][sensorOf(c)];
  const traces = []; const chans = [];
  segs.forEach((s, k) => {
    const ch = s.channels[c];
    if (!ch) return;
    chans.push(ch);
    const color = tempColor(s.temp_c, lo, hi);
    traces.push(...channelTraces(c, ch, { label: `${num(s.temp_c, 3)} °C (segment ${k + 1})`, color, factor: u.factor, unit: u.unit,
      band: false, fit: false, asymptotes: false, minimum: false, analysis: k }).map((t) => ({ ...t, mode: 'markers+lines',
      meta: { ...t.meta, segment: k, temp_c: s.temp_c } })));
  });
  const comp = ((r.compensated || {}).channels || {})[c];
  if (comp && comp.tau) {
    traces.push(...channelTraces(c, comp, { label: 'whole run, compensated', color: '#111', factor: u.factor, unit: u.unit, band: true,
      fit: false, asymptotes: false, minimum: false, dash: 'dot', analysis: 'compensated' }));
    chans.push(comp);
  }
  return plotly().then((P) => {
    el.setAttribute('role', 'img');
    el.setAttribute('aria-label', `${c}: Allan deviation of ${segs.length} segments coloured by temperature, in ${u.unit}`);
    return P.react(el, traces, layout(`${c}: Allan deviation per segment`, u.unit, chans, u.factor, { height: 420 }), CONFIG);
  });
}

/** The bias and N, B, K against temperature: error bars are the 95 % intervals. */
function trendPlot(el, r, c, units) {
  const segs = r.segments; const tr = (r.trends || {})[c] || {};
  const sensor = sensorOf(c); const u = UNITS[units][sensor];
  const traces = []; const axes = {};
  const pts = segs.map((s) => [s.temp_c, (s.channels[c] || {}).mean]).filter(([, m]) => m && isNum(m.value) && isNum(m.lo));
  const err = (ps) => ({ type: 'data', symmetric: false, array: ps.map((p) => p[3] - p[1]), arrayminus: ps.map((p) => p[1] - p[2]) });
  const bp = pts.map(([T, m]) => [T, m.value * u.factor, m.lo * u.factor, m.hi * u.factor]);
  traces.push({ type: 'scatter', mode: 'markers', x: bp.map((p) => p[0]), y: bp.map((p) => p[1]), error_y: err(bp), xaxis: 'x', yaxis: 'y',
    name: 'bias', marker: { color: '#1f77b4', size: 8 }, meta: { kind: 'bias', channel: c } });
  const bias = tr.bias || {};
  if (bias.coeffs && bp.length) {
    const x0 = Math.min(...bp.map((p) => p[0])); const x1 = Math.max(...bp.map((p) => p[0]));
    const xs = Array.from({ length: 41 }, (_, i) => x0 + ((x1 - x0) * i) / 40);
    traces.push({ type: 'scatter', mode: 'lines', x: xs, y: xs.map((x) => u.factor * bias.coeffs.reduce((a, cf, j) => a + cf * x ** j, 0)),
      xaxis: 'x', yaxis: 'y', name: `bias polynomial (degree ${bias.degree})`, line: { color: '#111' }, meta: { kind: 'bias-fit', channel: c } });
  }
  axes.yaxis = { title: { text: `bias (${u.unit})` }, domain: [0, 1], anchor: 'x' };
  axes.xaxis = { domain: [0, 0.19], title: { text: '°C' }, zeroline: false };
  TREND_TERMS.forEach((t, i) => {
    const xa = `x${i + 2}`; const ya = `y${i + 2}`;
    const tp = segs.map((s) => [s.temp_c, ((s.channels[c] || {}).terms || {})[t]]).filter(([, x]) => x && isNum(x.value))
      .map(([T, x]) => [T, x.value, isNum(x.lo) ? x.lo : x.value, isNum(x.hi) ? x.hi : x.value]);
    const unitT = (segs.find((s) => s.channels[c]) || { channels: { [c]: { terms: { [t]: {} } } } }).channels[c].terms[t].unit || '';
    traces.push({ type: 'scatter', mode: 'markers', x: tp.map((p) => p[0]), y: tp.map((p) => p[1]), error_y: err(tp), xaxis: xa, yaxis: ya,
      name: t, marker: { color: '#2ca02c', size: 8 }, meta: { kind: 'term', term: t, channel: c } });
    const line = tr[t] || {};
    if (line.per_degC && tp.length) {
      const a = line.value_at_c.value; const b = line.per_degC.value; const xc = line.value_at_c.temp_c;
      const xs = [Math.min(...tp.map((p) => p[0])), Math.max(...tp.map((p) => p[0]))];
      traces.push({ type: 'scatter', mode: 'lines', x: xs, y: xs.map((x) => a + b * (x - xc)), xaxis: xa, yaxis: ya, name: `${t} trend`,
        line: { color: '#111', dash: 'dash' }, meta: { kind: 'term-trend', term: t, channel: c } });
    }
    const d0 = 0.27 * (i + 1);
    axes[`xaxis${i + 2}`] = { domain: [d0, d0 + 0.19], title: { text: '°C' }, anchor: ya, zeroline: false };
    axes[`yaxis${i + 2}`] = { title: { text: `${t} (${unitT})`, font: { size: 11 } }, anchor: xa, exponentformat: 'power' };
  });
  return plotly().then((P) => {
    el.setAttribute('role', 'img');
    el.setAttribute('aria-label', `${c}: bias and noise terms against temperature with 95 % intervals (tables below)`);
    return P.react(el, traces, {
      height: 320, margin: { l: 64, r: 16, t: 28, b: 48 }, showlegend: false, ...axes,
      title: { text: `${c}: against temperature`, font: { size: 14 }, x: 0.01, xanchor: 'left' },
      plot_bgcolor: '#fff', paper_bgcolor: '#fff', font: { family: 'system-ui, -apple-system, Segoe UI, Roboto, sans-serif' },
    }, CONFIG);
  });
}

function termText(x, units) {
  if (!x) return '—';
  if (units === 'lab' && x.human && x.human.length) { const hh = x.human[0]; return interval(hh.value, hh.lo, hh.hi, hh.unit); }
  if (!isNum(x.value) && isNum(x.hi)) return `< ${num(x.hi)} ${x.unit || ''}`;
  return interval(x.value, x.lo, x.hi, x.unit);
}

function segmentTable(r, c, units) {
  const u = UNITS[units][sensorOf(c)];
  const rows = r.segments.map((s, k) => {
    const ch = s.channels[c];
    if (!ch) return null;
    const m = ch.mean || {};
    return [`${k + 1}${s.direction ? ` (${s.direction})` : ''}`,
      { cell: `${num(s.temp_c, 4)} (${num(s.temp_lo_c, 4)} to ${num(s.temp_hi_c, 4)})`, class: 'num' },
      duration(s.duration_s),
      { cell: isNum(m.value) ? interval(m.value * u.factor, m.lo * u.factor, m.hi * u.factor, u.unit) : '—', class: 'num' },
      ...TREND_TERMS.map((t) => ({ cell: termText(ch.terms[t], units), class: 'num' }))];
  }).filter(Boolean);
  return table(['segment', 'temperature (°C)', 'duration', 'bias (95 %)', ...TREND_TERMS.map((t) => `${t}: ${TERM_NAMES[t] || t}`)], rows,
    { className: 'thermal-segments' });
}

function trendTable(r, c) {
  const tr = (r.trends || {})[c] || {};
  const rows = [];
  const bias = tr.bias || {};
  rows.push(['bias', bias.coeffs ? { cell: `degree ${bias.degree}: ${bias.coeffs.map((x) => num(x, 4)).join(', ')} (${bias.unit}, lowest power first)`, class: 'num' }
    : (bias.reason || '—'), '', '']);
  for (const t of TREND_TERMS) {
    const l = tr[t] || {};
    rows.push([t, l.per_degC ? { cell: interval(l.per_degC.value, l.per_degC.lo, l.per_degC.hi, `${l.unit || ''}/°C`), class: 'num' } : '—',
      isNum(l.p_no_dependence) ? { cell: num(l.p_no_dependence, 2), class: 'num' } : '—', l.reason || '']);
  }
  for (const hy of tr.hysteresis || []) {
    const d = hy.up_minus_down;
    rows.push([`hysteresis at ${num(hy.temp_c, 3)} °C (up − down)`, { cell: interval(d.value, d.lo, d.hi, d.unit), class: 'num' }, '', '']);
  }
  return table(['quantity', 'per °C (95 %)', 'p (no dependence)', 'note'], rows, { className: 'thermal-trends' });
}

function exportSection(a, r, formats) {
  const seg = h('select', { name: 'segment' }, h('option', { value: '' }, 'the worst (highest N relative to the others)'),
    r.segments.map((s, k) => h('option', { value: String(s.temp_c) }, `segment ${k + 1}: ${num(s.temp_c, 4)} °C`)));
  const buttons = formats.map((f) => h('button', {
    type: 'button', class: 'secondary', dataset: { format: f.name }, title: f.description || f.name,
    onclick: (e) => act(e.currentTarget, `export ${f.name}`, async () => {
      const q = new URLSearchParams({ format: f.name });
      if (seg.value && f.name !== 'json') q.set('temperature', seg.value);
      const got = await download(`/analyses/${a.id}/export?${q}`, `analysis-${a.id}-${f.filename || `${f.name}.txt`}`);
      notify(`Downloaded ${got.name} (${bytes(got.size)}).`, 'ok', { timeout: 5000 });
    }),
  }, f.name));
  return h('section', { class: 'section', 'aria-labelledby': 'h-export' },
    h('h2', { id: 'h-export' }, 'Report and exports'),
    h('div', { class: 'buttons' }, reportLink(a.id, 'HTML report', { class: 'button', id: 'report-link' })),
    h('div', { class: 'form-grid' }, field('the filter formats export', seg, 'json carries every segment')),
    h('div', { class: 'buttons', role: 'group', 'aria-label': 'Export the noise parameters for a filter', id: 'export-buttons' },
      h('span', { class: 'small' }, 'Noise parameters for:'), buttons));
}

export async function renderThermal(a, root, title, body, ctx) {
  const r = a.result;
  const [run, formats] = await Promise.all([
    api(`/runs/${a.run_id}`).catch(() => null),
    api('/formats').then((x) => x.exports).catch(() => [{ name: 'json', description: 'the analysis' }])]);
  if (!ctx.alive()) return;
  title.textContent = `Analysis #${a.id} by temperature: ${run ? runName(run) : `run ${a.run_id}`}`;
  let units = localStorage.getItem(UNIT_KEY) === 'lab' ? 'lab' : 'si';
  const segs = r.segments || [];
  const channels = [...CHANNELS.gyro, ...CHANNELS.accel].filter((c) => segs.some((s) => s.channels[c]));
  let channel = channels[0];
  const sg = r.segmentation || {};
  const summary = h('dl', { class: 'kv', id: 'summary' },
    h('dt', {}, 'recording'), h('dd', {}, `${duration(r.duration_s)} at ${rate(r.rate_hz)}`),
    h('dt', {}, 'segments'), h('dd', { id: 'thermal-segmentation' }, `${segs.length} by ${sg.method}: ${sg.reason}`),
    h('dt', {}, 'compensated'), h('dd', {}, r.compensated ? r.compensated.model : 'not computed'),
    h('dt', {}, 'bias intervals'), h('dd', { class: 'small' }, r.bias_uncertainty || ''),
    h('dt', {}, 'analysed'), h('dd', {}, when(a.finished_at)));
  const profileEl = h('div', { class: 'plot', id: 'thermal-profile', style: { minHeight: '300px' } });
  const adevEl = h('div', { class: 'plot', id: 'thermal-adev' });
  const trendEl = h('div', { class: 'plot', id: 'thermal-trends', style: { minHeight: '320px' } });
  const tables = h('div', { id: 'thermal-tables' });
  const chSelect = h('select', { name: 'channel', onchange: (e) => { channel = e.target.value; redraw(); } },
    channels.map((c) => h('option', { value: c }, c)));
  const unitRadios = Object.entries(UNITS).map(([k, v]) => h('label', { class: 'inline' },
    h('input', { type: 'radio', name: 'units', value: k, checked: k === units, onchange: () => { units = k; localStorage.setItem(UNIT_KEY, k); redraw(); } }), ` ${v.label}`));
  const toolbar = h('div', { class: 'toolbar' }, h('fieldset', {}, h('legend', {}, 'Channel'), chSelect),
    h('fieldset', {}, h('legend', {}, 'Units'), unitRadios));
  async function redraw() {
    replace(tables, h('h3', {}, `${channel}: per segment`), segmentTable(r, channel, units), h('h3', {}, `${channel}: trends`), trendTable(r, channel));
    try {
      await Promise.all([adevPlot(adevEl, r, channel, units), trendPlot(trendEl, r, channel, units)]);
      root.dataset.thermal = `${channel} ${units}`; // drawn (tests wait for it)
    } catch (e) { showError(e, 'drawing the plots'); }
  }
  replace(body, summary, exportSection(a, r, formats),
    h('section', { class: 'section', 'aria-labelledby': 'h-profile' }, h('h2', { id: 'h-profile' }, 'Temperature profile'),
      h('div', { class: 'plot-box' }, profileEl)),
    h('section', { class: 'section', 'aria-labelledby': 'h-by-t' }, h('h2', { id: 'h-by-t' }, 'By temperature'), toolbar,
      h('div', { class: 'plot-box' }, adevEl), h('div', { class: 'plot-box' }, trendEl), tables));
  await profilePlot(profileEl, r).catch((e) => showError(e, 'drawing the temperature profile'));
  await redraw();
}
