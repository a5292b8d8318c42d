// Compare: any analyses on one plot (devices, dates, temperatures, before and after calibration),
// the axes in their usual colours and each analysis in its own shade, dash and marker; a table of
// each term's ratio to a reference analysis (through the API's comparison).

import { api } from '../api.js';
import { CHANNELS, DASHES, SYMBOLS, TERMS, colorOf, shade } from '../colors.js';
import { CONFIG, UNITS, channelTraces, layout, plotly } from '../adev.js';
import { badge, h, replace } from '../dom.js';
import { duration, isNum, num, qty, when } from '../fmt.js';
import { showError } from '../ui.js';

/** The recording's temperature from the analysis's data check ("24.8 … 25.3 °C"), or ''. */
function temperatureText(result) {
  const c = ((result && result.checks) || []).find((x) => x && x.code === 'temperature' && x.data);
  if (!c || !isNum(c.data.min) || !isNum(c.data.max)) return '';
  const lo = num(c.data.min), hi = num(c.data.max);
  return lo === hi ? `${lo} °C` : `${lo} … ${hi} °C`;
}

export async function render(root, params, ctx) {
  const [analyses, runs, devices] = await Promise.all([
    api('/analyses?state=done&limit=500'), api('/runs?limit=1000'), api('/devices')]);
  const runById = Object.fromEntries(runs.map((r) => [r.id, r]));
  const devById = Object.fromEntries(devices.map((d) => [d.id, d]));
  const temps = {}; // analysis id -> its temperature text, once its result is here ('' if none)
  // "#12 static.csv · sim-imu · 2026-01-05 22:00 · 8 h · 24.8 … 25.3 °C": what, device, when
  // recorded (else analysed), length, and the temperature where the recording had one
  const label = (a) => {
    const r = runById[a.run_id];
    const what = r ? (r.filename || `run ${r.id}`) : `run ${a.run_id}`;
    const dev = r && r.device_id ? (devById[r.device_id] ? devById[r.device_id].name : `device ${r.device_id}`) : 'no device';
    const date = r && (r.started_at || r.created_at) ? when(r.started_at || r.created_at) : when(a.finished_at);
    return [`#${a.id} ${what}`, dev, date, r && r.duration_s ? duration(r.duration_s) : null, temps[a.id] || null].filter(Boolean).join(' · ');
  };
  const known = new Set(analyses.map((a) => a.id));
  const sel = {
    ids: (params.ids || '').split(',').map(Number).filter((x) => known.has(x)),
    sensor: params.sensor === 'accel' ? 'accel' : 'gyro',
    axes: params.axes ? params.axes.split('').filter((x) => 'xyz'.includes(x)) : ['x', 'y', 'z'],
    units: params.units === 'lab' ? 'lab' : (params.units === 'si' ? 'si' : (localStorage.getItem('imunoise.units') === 'lab' ? 'lab' : 'si')),
    band: params.band === '1',
    ref: Number(params.ref) || null,
  };
  if (!sel.ids.length && analyses.length >= 2 && !params.ids) sel.ids = analyses.slice(0, 2).map((a) => a.id).reverse();

  const cache = {};
  const plotEl = h('div', { class: 'plot', id: 'plot-compare' });
  const ratioBox = h('div', { id: 'ratios' });
  const refSel = h('select', { id: 'compare-ref' });
  const labelText = {};
  const picker = h('fieldset', { class: 'picker', id: 'compare-picker' }, h('legend', {}, 'Analyses to overlay'),
    analyses.length ? analyses.map((a) => h('label', { dataset: { analysis: a.id } },
      h('input', { type: 'checkbox', value: String(a.id), checked: sel.ids.includes(a.id), onchange: (e) => {
        const id = Number(e.target.value);
        sel.ids = e.target.checked ? [...sel.ids, id] : sel.ids.filter((x) => x !== id);
        update();
      } }), ' ', (labelText[a.id] = h('span', {}, label(a))))) : h('p', { class: 'muted' }, 'No finished analyses yet.'));
  const sensorRadios = ['gyro', 'accel'].map((sn) => h('label', { class: 'inline' },
    h('input', { type: 'radio', name: 'cmp-sensor', value: sn, checked: sel.sensor === sn, onchange: () => { sel.sensor = sn; update(); } }),
    sn === 'gyro' ? ' gyroscopes' : ' accelerometers'));
  const axisBoxes = ['x', 'y', 'z'].map((ax) => h('label', { class: 'inline' },
    h('input', { type: 'checkbox', value: ax, checked: sel.axes.includes(ax), onchange: (e) => {
      sel.axes = e.target.checked ? [...new Set([...sel.axes, ax])].sort() : sel.axes.filter((x) => x !== ax);
      update();
    } }), ' ', h('span', { class: `axis-${ax}` }, ax)));
  const unitRadios = Object.entries(UNITS).map(([k, v]) => h('label', { class: 'inline' },
    h('input', { type: 'radio', name: 'cmp-units', value: k, checked: sel.units === k, onchange: () => { sel.units = k; update(); } }), ` ${v.label}`));
  const bandBox = h('label', { class: 'inline' }, h('input', { type: 'checkbox', checked: sel.band, onchange: (e) => { sel.band = e.target.checked; update(); } }), ' 95 % bands');
  refSel.addEventListener('change', () => { sel.ref = Number(refSel.value); update(); });

  replace(root,
    h('h1', {}, 'Compare analyses'),
    h('p', { class: 'muted' }, 'Overlay analyses of one or more devices (dates, temperatures, before and after calibration). Colour = axis; each analysis has its own shade, dash and marker.'),
    h('div', { class: 'two-col' }, picker,
      h('div', {},
        h('div', { class: 'toolbar' },
          h('fieldset', {}, h('legend', {}, 'Sensor'), sensorRadios),
          h('fieldset', {}, h('legend', {}, 'Axes'), axisBoxes)),
        h('div', { class: 'toolbar' },
          h('fieldset', {}, h('legend', {}, 'Units'), unitRadios), bandBox),
        h('div', { class: 'toolbar' }, h('label', { for: 'compare-ref' }, 'Ratios against'), refSel))),
    h('section', { class: 'section', 'aria-labelledby': 'h-cmp-plot' }, h('h2', { id: 'h-cmp-plot' }, 'Allan deviation'), plotEl),
    h('section', { class: 'section', 'aria-labelledby': 'h-cmp-ratio' }, h('h2', { id: 'h-cmp-ratio' }, 'Term ratios'), ratioBox));

  async function result(id) {
    if (!cache[id]) {
      cache[id] = api(`/analyses/${id}`).then((a) => { noteTemperature(id, a.result); return a.result; });
      cache[id].catch(() => { delete cache[id]; });
    }
    return cache[id];
  }

  // The temperature is in each analysis's result (its data check), not in the lists: the result
  // of a label is fetched once the label scrolls into view, a few at a time.
  function noteTemperature(id, r) {
    if (id in temps) return;
    temps[id] = temperatureText(r);
    if (labelText[id]) labelText[id].textContent = label(analyses.find((a) => a.id === id));
    for (const o of refSel.options) if (Number(o.value) === id) o.textContent = label(analyses.find((a) => a.id === id));
  }
  const wanted = [];
  let fetching = 0;
  let stopObserving = null;
  function pump() {
    while (fetching < 3 && wanted.length) {
      const id = wanted.shift();
      if (id in temps || !ctx.alive()) continue;
      fetching += 1;
      result(id).catch(() => { temps[id] = ''; }).finally(() => { fetching -= 1; pump(); });
    }
  }
  if (analyses.length && 'IntersectionObserver' in window) {
    const seen = new IntersectionObserver((entries) => {
      for (const e of entries) {
        if (!e.isIntersecting) continue;
        seen.unobserve(e.target);
        wanted.push(Number(e.target.dataset.analysis));
      }
      pump();
    }, { root: picker, rootMargin: '200px 0px' });
    for (const el of picker.querySelectorAll('label[data-analysis]')) seen.observe(el);
    stopObserving = () => seen.disconnect();
  }

  let seq = 0;
  async function update() {
    const my = ++seq;
    const q = new URLSearchParams({ ids: sel.ids.join(','), sensor: sel.sensor, axes: sel.axes.join(''), units: sel.units });
    if (sel.band) q.set('band', '1');
    if (sel.ref && sel.ids.includes(sel.ref)) q.set('ref', String(sel.ref));
    history.replaceState(null, '', `#/compare?${q}`);
    if (!sel.ref || !sel.ids.includes(sel.ref)) sel.ref = sel.ids[0] || null;
    replace(refSel, sel.ids.map((id) => h('option', { value: String(id), selected: id === sel.ref }, label(analyses.find((a) => a.id === id)))));
    refSel.disabled = sel.ids.length < 2;
    let results;
    try { results = await Promise.all(sel.ids.map(result)); } catch (e) { showError(e, 'loading the analyses'); return; }
    if (my !== seq || !ctx.alive()) return;
    await drawPlot(results);
    await drawRatios();
  }

  async function drawPlot(results) {
    const P = await plotly();
    const u = UNITS[sel.units][sel.sensor];
    const chans = CHANNELS[sel.sensor].filter((c) => sel.axes.includes(c.slice(-1)));
    const traces = [];
    const used = [];
    sel.ids.forEach((id, i) => {
      const r = results[i];
      for (const c of chans) {
        const ch = r.channels[c];
        if (!ch) continue;
        used.push(ch);
        traces.push(...channelTraces(c, ch, {
          label: `#${id} ${c}`, color: shade(colorOf(c), i), dash: DASHES[i % DASHES.length], symbol: SYMBOLS[i % SYMBOLS.length],
          factor: u.factor, unit: u.unit, band: sel.band, asymptotes: false, minimum: true, analysis: id,
        }));
      }
    });
    const lay = layout(`${sel.sensor === 'gyro' ? 'Gyroscopes' : 'Accelerometers'}: ${sel.ids.length} analys${sel.ids.length === 1 ? 'is' : 'es'}`, u.unit, used, u.factor, { height: 520 });
    plotEl.setAttribute('role', 'img');
    plotEl.setAttribute('aria-label', `Allan deviation of analyses ${sel.ids.join(', ')}; the ratios are in the table below`);
    await P.react(plotEl, traces, lay, CONFIG);
    root.dataset.traces = String(traces.length);
  }

  async function drawRatios() {
    if (sel.ids.length < 2) {
      replace(ratioBox, h('p', { class: 'muted' }, 'Choose at least two analyses to see the ratios of their terms.'));
      return;
    }
    const others = sel.ids.filter((x) => x !== sel.ref);
    let cmps;
    try {
      cmps = await Promise.all(others.map((id) => api(`/analyses/${id}/comparison?baseline=${sel.ref}`)));
    } catch (e) { showError(e, 'term ratios'); return; }
    const chans = CHANNELS[sel.sensor].filter((c) => sel.axes.includes(c.slice(-1)));
    const rows = [];
    for (const c of chans) {
      for (const t of TERMS) {
        const cells = cmps.map((cmp) => (cmp.channels[c] || {})[t]);
        if (cells.every((x) => !x || x.status === 'n/a')) continue;
        const ref = cells.find((x) => x && typeof x.baseline === 'number');
        rows.push(h('tr', { dataset: { channel: c, term: t } },
          h('th', { scope: 'row' }, h('span', { class: `axis-${c.slice(-1)}` }, c), ` ${t}`),
          h('td', { class: 'num' }, ref ? qty(ref.baseline, ref.unit) : '—'),
          cells.map((x) => h('td', { class: `num ratio ${x ? x.status : ''}` },
            x && typeof x.change === 'number'
              ? [`×${num(1 + x.change)}`, ' ', badge(x.status, x.status), x.overlap === false ? h('span', { class: 'small' }, ' (intervals apart)') : '']
              : (x && x.status && x.status !== 'n/a' ? ['—', ' ', badge(x.status, x.status)] : '—')))));
      }
    }
    replace(ratioBox,
      h('p', { class: 'small muted' }, `Each term divided by the same term of analysis #${sel.ref}; pass/fail against the device's baseline thresholds (default N 15 %, B and K 50 %, Q and R 100 %).`),
      h('div', { class: 'table-wrap' }, h('table', { id: 'ratio-table' },
        h('thead', {}, h('tr', {}, h('th', { scope: 'col' }, 'term'), h('th', { scope: 'col' }, `#${sel.ref} (reference)`),
          others.map((id) => h('th', { scope: 'col' }, `#${id} / #${sel.ref}`)))),
        h('tbody', {}, rows.length ? rows : h('tr', {}, h('td', { colspan: others.length + 2, class: 'muted' }, 'No term has a value in both analyses.'))))));
  }

  await update();
  return () => { if (stopObserving) stopObserving(); if (window.Plotly) window.Plotly.purge(plotEl); };
}
