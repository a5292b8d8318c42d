// One analysis: log-log ADEV per channel (gyros and accelerometers in separate plots) with the
// confidence band, the fitted IEEE 952 model, each term's asymptote and the minimum; the table of
// terms (fit and slope reading, 95 % intervals) in SI or lab units; the data checks; exports.

import { api, download } from '../api.js';
import { CHANNELS, SENSOR_TERM_NAMES, TERMS, TERM_DASH, TERM_NAMES } from '../colors.js';
import { UNITS, describeMinimum, drawSensor } from '../adev.js';
import { badge, field, h, replace, s, table } from '../dom.js';
import { bytes, count, duration, interval, isNum, num, percent, rate, runName, when } from '../fmt.js';
import { act, notify, progressBar, reportLink, showError } from '../ui.js';

const UNIT_KEY = 'imunoise.units';
const DASH_CSS = { dot: '1 3', dash: '6 4', longdash: '10 4', dashdot: '6 3 1 3', longdashdot: '10 3 1 3' };

function termCell(src, units) {
  if (!src) return '—';
  if (units === 'si') return h('span', { class: 'num' }, interval(src.value, src.lo, src.hi, src.unit));
  const hs = src.human || [];
  if (!hs.length) return h('span', { class: 'num' }, interval(src.value, src.lo, src.hi, src.unit));
  return h('span', { class: 'num' }, hs.map((x, i) => [i ? h('br') : null, interval(x.value, x.lo, x.hi, x.unit)]));
}

/** The slope reading's cell: its value, and where it contradicts the fit (agrees_with_fit false:
 *  more than 1.5x outside the fit's 95 % interval, or above 1.5x an unresolved term's upper limit)
 *  or is not offered (read on taus the checks give to a spectral line, the output filter or taus
 *  the fit leaves out), a badge saying so with the reason as its tooltip. */
function slopeCell(sl, units) {
  if (!sl) return '—';
  if (sl.status === 'not_offered') {
    return [termCell(sl, units), ' ', h('span', { class: 'badge na', title: sl.reason || sl.agreement || '' }, 'not offered')];
  }
  if (sl.agrees_with_fit === false) {
    return [termCell(sl, units), h('br'), h('span', { class: 'badge warn', title: sl.agreement || '' }, '⚠ disagrees with the fit')];
  }
  return termCell(sl, units);
}

function statusOf(src) {
  if (!src) return '';
  const st = src.status || (src.value !== null && src.value !== undefined ? 'estimated' : 'n/a');
  const label = { estimated: 'estimated', weak: 'weakly determined', upper_limit: 'upper limit', not_fitted: 'not fitted', no_slope: 'no slope', not_offered: 'not offered' }[st] || st;
  return badge(label, st.replace('/', ''));
}

function termsTable(result, sensor, units) {
  const rows = [];
  for (const c of CHANNELS[sensor]) {
    const ch = result.channels[c];
    if (!ch) continue;
    rows.push(h('tr', { class: 'group' }, h('th', { colspan: 6, scope: 'rowgroup' }, h('span', { class: `axis-${c.slice(-1)}` }, c), ` · ${sensor} ${c.slice(-1)} axis`)));
    for (const t of TERMS) {
      const fit = (ch.terms || {})[t];
      const sl = (ch.slope || {})[t];
      const notes = [];
      const offered = sl && sl.status !== 'not_offered';
      const disagrees = !!(sl && offered && sl.agrees_with_fit === false);
      if (disagrees) notes.push(`slope reading disagrees with the fit: ${sl.agreement || ''}; use the fit`);
      if (sl && offered && typeof sl.tau === 'number') {
        notes.push(sl.read_at === 'minimum' ? `slope reading at the minimum of σ, τ = ${num(sl.tau)} s`
          : `slope reading at τ = ${sl.read_at || '?'} on the line through τ = ${num(sl.tau)} s`);
      }
      if (sl && !offered) notes.push('slope reading not offered (why: below)');
      const why = [fit && fit.reason ? `fit: ${fit.reason}` : null, sl && sl.reason ? `slope reading: ${sl.reason}` : null].filter(Boolean);
      const slopeAttrs = disagrees ? { class: 'slope-disagrees', title: sl.agreement || '', dataset: { agrees: 'false' } }
        : { dataset: { agrees: sl && sl.agrees_with_fit === true ? 'true' : (sl && !offered ? 'not-offered' : 'null') } };
      rows.push(h('tr', { dataset: { channel: c, term: t } },
        h('th', { scope: 'row' }, t),
        h('td', { class: 'small' }, SENSOR_TERM_NAMES[sensor][t]),
        h('td', {}, termCell(fit, units)), h('td', {}, statusOf(fit)),
        h('td', slopeAttrs, slopeCell(sl, units)),
        h('td', { class: 'small muted' }, notes.join(' · '),
          why.length ? h('details', { class: 'why' }, h('summary', {}, 'why'), why.map((x) => h('p', {}, x))) : null)));
    }
  }
  return h('div', { class: 'table-wrap' }, h('table', { class: 'terms', dataset: { sensor } },
    h('caption', {}, `${sensor === 'gyro' ? 'Gyroscope' : 'Accelerometer'} noise terms, 95 % intervals, ${units === 'si' ? 'SI units' : 'lab units'}`),
    h('thead', {}, h('tr', {}, ['term', 'name', 'fit (95 % interval)', 'fit status', 'slope reading (95 %)', 'notes'].map((x) => h('th', { scope: 'col' }, x)))),
    h('tbody', {}, rows)));
}

const WIDENING_TITLE = 'factor on the 95 % intervals\' widths because the five-term model misfits (χ²/dof); 1 = the model fits';

/** The factor on the intervals' widths, as the misfit check quotes it: interval_widening, or for a
 *  result stored before it existed the square root of interval_inflation (the factor on the χ²
 *  threshold, a variance factor, which is never shown: one quantity, one way). */
function widening(f) {
  if (isNum(f.interval_widening)) return f.interval_widening;
  return isNum(f.interval_inflation) && f.interval_inflation >= 0 ? Math.sqrt(f.interval_inflation) : null;
}

function fitTable(result, units) {
  const rows = [];
  for (const sensor of ['gyro', 'accel']) {
    const u = UNITS[units][sensor];
    for (const c of CHANNELS[sensor]) {
      const ch = result.channels[c];
      if (!ch) continue;
      const f = ch.fit || {};
      rows.push([
        h('span', { class: `axis-${c.slice(-1)}` }, c),
        describeMinimum(ch, u.factor, u.unit),
        f.tau_fitted ? `${num(f.tau_fitted[0])} s … ${num(f.tau_fitted[1])} s` : '—',
        { cell: f.points ?? '—', class: 'num r' },
        { cell: typeof f.chi2 === 'number' ? `${num(f.chi2)} / ${f.dof}` : '—', class: 'num' },
        { cell: num(f.p_value), class: 'num' },
        { cell: isNum(widening(f)) ? `×${num(widening(f))}` : '—', class: 'num', dataset: { widening: c } },
      ]);
    }
  }
  const widened = { cell: 'intervals widened', scope: 'col', title: WIDENING_TITLE };
  return table(['channel', 'minimum of σ(τ)', 'τ fitted', 'points', 'χ² / dof', 'p-value', widened], rows);
}

function checksList(checks) {
  if (!checks || !checks.length) return h('p', { class: 'muted small' }, 'no findings');
  return h('ul', { class: 'checks' }, checks.map((c) => h('li', { dataset: { code: c.code, severity: c.severity } },
    badge(c.severity, c.severity), ' ', h('code', {}, c.code), ': ', c.message)));
}

function dashLegend(result) {
  const present = new Set();
  for (const ch of Object.values(result.channels || {})) for (const t of Object.keys((ch.fit || {}).asymptotes || {})) present.add(t);
  const items = TERMS.filter((t) => present.has(t)).map((t) => h('span', { class: 'nowrap' },
    s('svg', { width: 34, height: 10, 'aria-hidden': 'true' },
      s('line', { x1: 1, x2: 33, y1: 5, y2: 5, stroke: '#1d2228', 'stroke-width': 1.6, 'stroke-dasharray': DASH_CSS[TERM_DASH[t]] || '' })),
    ` ${t} ${TERM_NAMES[t]}`));
  return h('p', { class: 'small muted row' },
    h('span', {}, 'Colour = axis: ', h('span', { class: 'axis-x' }, 'x'), ', ', h('span', { class: 'axis-y' }, 'y'), ', ', h('span', { class: 'axis-z' }, 'z'),
      '. Markers: σ(τ); shaded: 95 % band; solid: fitted model; ★ minimum. Asymptotes:'), items);
}

function exportSection(a, formats) {
  const combine = h('select', {}, ['max', 'mean', 'rms', 'axis'].map((x) => h('option', { value: x }, x)));
  const inflate = h('input', { type: 'number', min: 0.01, step: 'any', placeholder: '1', style: { width: '6rem' } });
  const rateIn = h('input', { type: 'number', min: 0.01, step: 'any', placeholder: 'the recording\'s', style: { width: '8rem' } });
  const missing = h('select', {}, ['slope', 'bound', 'error'].map((x) => h('option', { value: x }, x)));
  // the analysis warns that its numbers are wrong (samples in g read as m/s^2, ms read as s):
  // the service refuses the export until the user says to go on (the file then says so)
  const WRONG = ['accel_units', 'time_units'];
  const wrong = ((a.result || {}).checks || []).filter((c) => WRONG.includes(c.code));
  const accept = h('input', { type: 'checkbox', name: 'accept-warnings', checked: false });
  const opts = h('details', {}, h('summary', {}, 'Export options'),
    h('div', { class: 'form-grid' },
      field('three axes become', combine, 'axis: one value per axis (basalt, matlab, ros, json)'),
      field('inflate noise by', inflate, 'factor on every standard deviation'),
      field('filter / IMU rate (Hz)', rateIn),
      field('a term the fit left out', missing, 'slope: use the slope reading; bound: an upper bound; error: refuse'),
      field('export despite a warning that the numbers are wrong', accept,
        wrong.length ? `this analysis warns: ${wrong.map((c) => c.message).join('; ')}` : 'this analysis has no such warning')));
  const query = (fmt) => {
    const q = new URLSearchParams({ format: fmt });
    if (combine.value !== 'max') q.set('combine', combine.value);
    if (inflate.value) q.set('inflate', inflate.value);
    if (rateIn.value) q.set('rate', rateIn.value);
    if (missing.value !== 'slope') q.set('missing', missing.value);
    if (accept.checked) q.set('accept_warnings', 'true');
    return q.toString();
  };
  const buttons = formats.map((f) => h('button', {
    type: 'button', class: 'secondary', title: f.description || f.name, dataset: { format: f.name },
    onclick: (e) => act(e.currentTarget, `export ${f.name}`, async () => {
      const got = await download(`/analyses/${a.id}/export?${query(f.name)}`, `analysis-${a.id}-${f.filename || `${f.name}.txt`}`);
      notify(`Downloaded ${got.name} (${bytes(got.size)}).`, 'ok', { timeout: 5000 });
    }),
  }, f.name));
  const report = reportLink(a.id, 'HTML report', { class: 'button', id: 'report-link' });
  const json = h('button', {
    type: 'button', class: 'secondary', onclick: (e) => act(e.currentTarget, 'download the analysis JSON', async () => {
      const blob = new Blob([JSON.stringify(a.result, null, 1)], { type: 'application/json' });
      const url = URL.createObjectURL(blob);
      const el = h('a', { href: url, download: `analysis-${a.id}.json` });
      document.body.append(el); el.click(); el.remove();
      setTimeout(() => URL.revokeObjectURL(url), 30000);
    }),
  }, 'analysis JSON');
  return h('section', { class: 'section', 'aria-labelledby': 'h-export' },
    h('h2', { id: 'h-export' }, 'Report and exports'),
    h('div', { class: 'buttons' }, report, json, h('a', { class: 'button secondary', href: `#/compare?ids=${a.id}` }, 'Compare with…')),
    h('div', { class: 'buttons', role: 'group', 'aria-label': 'Export the noise parameters for a filter', id: 'export-buttons' },
      h('span', { class: 'small' }, 'Noise parameters for:'), buttons),
    opts);
}

function comparisonSection(cmp) {
  if (!cmp) return null;
  const rows = [];
  for (const [c, terms] of Object.entries(cmp.channels || {})) {
    for (const [t, x] of Object.entries(terms)) {
      if (x.status === 'n/a') continue;
      rows.push([h('span', { class: `axis-${c.slice(-1)}` }, c), t,
        { cell: typeof x.change === 'number' ? `${x.change >= 0 ? '+' : ''}${num(100 * x.change)} %` : '—', class: 'num' },
        { cell: `±${num(100 * x.threshold)} %`, class: 'num' },
        x.overlap == null ? '—' : (x.overlap ? 'yes' : 'no'), badge(x.status, x.status)]);
    }
  }
  const base = h('a', { href: `#/analyses/${cmp.baseline_analysis_id}` }, `analysis ${cmp.baseline_analysis_id}`);
  let verdict;
  if (cmp.passed === true) {
    verdict = h('p', { dataset: { verdict: 'pass' } }, badge('pass', 'pass'), ' compared with ', base, ': no term changed beyond its threshold.');
  } else if (cmp.passed === false) {
    // a failed term is one that changed beyond its threshold, or one this analysis lacks
    const term = (name) => { const [c, t] = name.split('.'); return ((cmp.channels || {})[c] || {})[t]; };
    const changed = (cmp.failed || []).filter((x) => { const v = term(x); return !v || typeof v.value === 'number'; });
    const missing = (cmp.failed || []).filter((x) => !changed.includes(x));
    verdict = h('p', { dataset: { verdict: 'fail' } }, badge('fail', 'fail'), ' compared with ', base, ': ',
      [changed.length ? `${changed.join(', ')} changed beyond the threshold` : null,
        missing.length ? `${missing.join(', ')} missing from this analysis` : null].filter(Boolean).join('; ') || 'failed', '.');
  } else {
    // null: the service could compare no term, so there is no verdict
    const why = cmp.reason || 'no term could be compared';
    verdict = h('p', { dataset: { verdict: 'inconclusive' }, title: why }, badge('inconclusive', 'inconclusive'), ' compared with ', base,
      `: no verdict (${why}).`);
  }
  return h('section', { class: 'section', 'aria-labelledby': 'h-baseline', id: 'baseline-comparison' },
    h('h2', { id: 'h-baseline' }, 'Against the device\'s baseline'),
    verdict,
    h('details', {}, h('summary', {}, 'Each term\'s change'), rows.length
      ? table(['channel', 'term', 'change', 'threshold', '95 % intervals overlap', ''], rows)
      : h('p', { class: 'small muted' }, 'No term has a value in both analyses.')));
}

export async function render(root, params, ctx) {
  const id = Number(params.id);
  if (!(id >= 1)) throw new Error(`not an analysis id: ${params.id}`);
  const title = h('h1', {}, `Analysis #${id}`);
  const body = h('div', {});
  replace(root, title, body);
  let a;
  try { a = await api(`/analyses/${id}`); } catch (e) { showError(e, `analysis ${id}`); return; }
  if (a.state !== 'done') {
    await waitDone(a, body, ctx);
    return;
  }
  return renderDone(a, root, title, body, ctx);
}

async function waitDone(a, body, ctx) {
  const p = progressBar(`analysis ${a.id} progress`);
  const msg = h('p', {});
  replace(body, msg, p.el);
  const upd = (x) => {
    if (x.state === 'failed') {
      replace(body, h('p', { class: 'inline-error', role: 'alert' }, badge('failed', 'failed'), ` ${x.error || 'the analysis failed'}`),
        h('p', {}, h('a', { href: '#/' }, 'Back to the overview'), ' (a run can be analysed again from there).'));
      return true;
    }
    replace(msg, badge(x.state, x.state), ` ${x.message || ''}`);
    p.set(x.state === 'running' ? x.progress : 0, percent(x.progress));
    return x.state === 'done';
  };
  if (upd(a)) return;
  ctx.every(800, async () => {
    try {
      const x = await api(`/analyses/${a.id}`);
      if (upd(x) && x.state === 'done' && ctx.alive()) ctx.navigate(`#/analyses/${a.id}`);
    } catch (e) { showError(e, `analysis ${a.id}`); }
  });
}

async function renderDone(a, root, title, body, ctx) {
  const r = a.result;
  if (r && r.schema === 'imunoise.thermal/1') {
    const { renderThermal } = await import('./thermal.js');
    return renderThermal(a, root, title, body, ctx);
  }
  const [run, formats] = await Promise.all([
    api(`/runs/${a.run_id}`).catch(() => null),
    api('/formats').then((x) => x.exports).catch(() => [{ name: 'json', description: 'the analysis' }])]);
  const device = run && run.device_id ? await api(`/devices/${run.device_id}`).catch(() => null) : null;
  let cmp = null;
  if (device && device.baseline_analysis_id && device.baseline_analysis_id !== a.id) {
    cmp = await api(`/analyses/${a.id}/comparison`).catch((e) => { showError(e, 'comparison with the baseline'); return null; });
  }
  if (!ctx.alive()) return;
  // the device and run a person knows, never r.source (a recording's is its run directory's random name)
  title.textContent = `Analysis #${a.id}: ${run ? runName(run, device && device.name) : `run ${a.run_id}`}`;
  let units = localStorage.getItem(UNIT_KEY) === 'lab' ? 'lab' : 'si';
  const show = { band: true, fit: true, asymptotes: true, minimum: true };

  const summary = h('dl', { class: 'kv', id: 'summary' },
    h('dt', {}, 'recording'), h('dd', {}, `${duration(r.duration_s)} at ${rate(r.rate_hz)}, ${count(r.samples)} samples analysed`,
      r.input && r.input.samples !== r.samples ? ` (of ${count(r.input.samples)} in the file)` : '',
      r.stretch && r.stretch.interpolated ? `, ${count(r.stretch.interpolated)} of them interpolated into short gaps` : ''),
    h('dt', {}, 'run'), h('dd', {}, run ? `${run.kind} run ${run.id}${run.format ? `, read as ${run.format}` : ''}${run.size_bytes ? `, ${bytes(run.size_bytes)}` : ''}` : `run ${a.run_id}`,
      device ? [', device ', h('a', { href: `#/devices/${device.id}`, id: 'device-link' }, h('strong', {}, device.name))] : ''),
    h('dt', {}, 'analysed'), h('dd', {}, `${when(a.finished_at)} by ${(r.software && r.software.name) || 'imunoise'} ${(r.software && r.software.version) || ''}`),
    r.calibration ? [h('dt', {}, 'calibration'), h('dd', {}, `applied before the analysis: ${r.calibration}`)] : null,
    h('dt', {}, 'model'), h('dd', { class: 'small' }, h('code', {}, r.model || '')));

  const setBaseline = device ? h('button', {
    type: 'button', class: 'secondary', disabled: device.baseline_analysis_id === a.id,
    onclick: (e) => {
      const btn = e.currentTarget;
      act(btn, `make analysis ${a.id} the baseline of ${device.name}`, async () => {
        await api(`/devices/${device.id}/baseline`, { method: 'PUT', json: { analysis_id: a.id } });
        notify(`Analysis ${a.id} is now the baseline of ${device.name}.`, 'ok', { timeout: 5000 });
        btn.textContent = `Baseline of ${device.name}`;
        setTimeout(() => { btn.disabled = true; });
      });
    },
  }, device.baseline_analysis_id === a.id ? `Baseline of ${device.name}` : `Make this ${device.name}'s baseline`) : null;

  // toolbar: units and what to draw
  const unitRadios = Object.entries(UNITS).map(([k, v]) => h('label', { class: 'inline' },
    h('input', { type: 'radio', name: 'units', value: k, checked: k === units, onchange: () => { units = k; localStorage.setItem(UNIT_KEY, k); redraw(); } }), ` ${v.label}`));
  const toggles = [['band', '95 % band'], ['fit', 'fitted model'], ['asymptotes', 'asymptotes'], ['minimum', 'minimum']].map(([k, label]) => h('label', { class: 'inline' },
    h('input', { type: 'checkbox', name: `show-${k}`, checked: true, onchange: (e) => { show[k] = e.target.checked; redrawPlots(); } }), ` ${label}`));
  const toolbar = h('div', { class: 'toolbar' },
    h('fieldset', {}, h('legend', {}, 'Units'), unitRadios),
    h('fieldset', {}, h('legend', {}, 'Show'), toggles));

  const plotEls = {};
  const plotBoxes = ['gyro', 'accel'].filter((sn) => CHANNELS[sn].some((c) => r.channels[c])).map((sn) => {
    plotEls[sn] = h('div', { class: 'plot', id: `plot-${sn}`, dataset: { sensor: sn } });
    return h('div', { class: 'plot-box' }, plotEls[sn]);
  });
  const termsBox = h('div', { id: 'terms' });
  const fitBox = h('div', { id: 'fit-details' });

  const channelChecks = Object.entries(r.channels).filter(([, ch]) => ch.checks && ch.checks.length);
  const checks = h('section', { class: 'section', 'aria-labelledby': 'h-checks', id: 'checks' },
    h('h2', { id: 'h-checks' }, 'Data checks'),
    checksList(r.checks),
    channelChecks.map(([c, ch]) => [h('h3', {}, h('span', { class: `axis-${c.slice(-1)}` }, c)), checksList(ch.checks)]));

  replace(body,
    summary,
    setBaseline ? h('div', { class: 'buttons' }, setBaseline) : null,
    comparisonSection(cmp),
    exportSection(a, formats),
    h('section', { class: 'section', 'aria-labelledby': 'h-adev' }, h('h2', { id: 'h-adev' }, 'Allan deviation'),
      toolbar, h('div', { class: 'plots' }, plotBoxes), dashLegend(r)),
    h('section', { class: 'section', 'aria-labelledby': 'h-terms' }, h('h2', { id: 'h-terms' }, 'Noise terms'),
      h('p', { class: 'small muted' }, 'Fit: weighted least squares of the IEEE Std 952 model over the whole curve, 95 % profile-likelihood intervals. ',
        'Slope reading: N on the −½ line at τ = 1 s, K on the +½ line at τ = 3 s, B = σmin / 0.664; ',
        'marked where it disagrees with the fit (more than 1.5× outside its 95 % interval, or above 1.5× an upper limit), ',
        'and not offered where the checks give its τ to a spectral line, the output filter or τ the fit leaves out.'),
      termsBox),
    h('section', { class: 'section', 'aria-labelledby': 'h-fit' }, h('h2', { id: 'h-fit' }, 'Fit per channel'), fitBox),
    checks);

  async function redrawPlots() {
    try {
      let n = 0;
      for (const [sn, el] of Object.entries(plotEls)) n += await drawSensor(el, r, sn, units, show);
      root.dataset.traces = String(n);
    } catch (e) { showError(e, 'drawing the plots'); }
  }
  function redrawTables() {
    replace(termsBox, ['gyro', 'accel'].filter((sn) => CHANNELS[sn].some((c) => r.channels[c])).map((sn) => termsTable(r, sn, units)));
    replace(fitBox, fitTable(r, units));
  }
  function redraw() { redrawTables(); return redrawPlots(); }
  await redraw();
  return () => { if (window.Plotly) for (const el of Object.values(plotEls)) window.Plotly.purge(el); };
}

