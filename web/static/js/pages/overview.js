// Overview: devices with their live state and a sparkline of the last minutes, work in progress
// (recordings, analyses) and what is scheduled next, the latest analyses with pass/fail against
// each device's baseline, and the recent runs.

import { api } from '../api.js';
import { AXIS } from '../colors.js';
import { badge, field, h, replace, s, table } from '../dom.js';
import { count, duration, num, percent, qty, rate, relative, when } from '../fmt.js';
import { act, notify, progressBar, reportLink, showError } from '../ui.js';

const PROTOCOLS = ['csv', 'vectornav', 'xsens', 'mip', 'mavlink'];
const RAD_TO_DEG_H = (180 / Math.PI) * 3600;
/** Rows of "Latest analyses": the same ones get their comparison with the baseline. */
const LATEST = 15;

/** Re-render a container, keeping keyboard focus on the element with the same data-key. */
function keepFocus(container, render) {
  const active = document.activeElement;
  const key = active && container.contains(active) ? active.dataset.key : null;
  render();
  if (key) {
    const el = container.querySelector(`[data-key="${CSS.escape(key)}"]`);
    if (el) el.focus();
  }
}

function sparkline(live) {
  const W = 300, H = 56, pad = 4;
  const svg = s('svg', { class: 'spark', viewBox: `0 0 ${W} ${H}`, preserveAspectRatio: 'none', role: 'img' });
  const hist = live && live.history;
  let series = [];
  if (hist && hist.t.length >= 2) {
    series = ['gx', 'gy', 'gz'].map((c) => ({ c, t: hist.t, v: hist.channels[c] || [] }));
  } else if (live && live.last && live.last.t && live.last.t.length >= 2) {
    series = ['gx', 'gy', 'gz'].map((c) => ({ c, t: live.last.t, v: live.last[c] || [] }));
  }
  if (!series.length) {
    svg.setAttribute('aria-label', 'no samples: the device is not recording');
    svg.append(s('text', { x: W / 2, y: H / 2 + 4, 'text-anchor': 'middle', 'font-size': 12, fill: '#5d6670' }, live && live.recording ? 'waiting for samples…' : 'not recording'));
    return { svg, span: null, seconds: null };
  }
  // each axis about its own mean, on one shared scale: drift and noise, comparable between axes
  let span = 0;
  const centred = series.map(({ c, t, v }) => {
    const ok = v.filter((x) => typeof x === 'number');
    const m = ok.reduce((a, b) => a + b, 0) / Math.max(1, ok.length);
    const d = v.map((x) => (typeof x === 'number' ? x - m : null));
    for (const x of d) if (x !== null) span = Math.max(span, Math.abs(x));
    return { c, t, d };
  });
  const t0 = series[0].t[0], t1 = series[0].t[series[0].t.length - 1];
  const sx = (t) => pad + ((t - t0) / Math.max(1e-9, t1 - t0)) * (W - 2 * pad);
  const sy = (x) => H / 2 - (span > 0 ? (x / span) * (H / 2 - pad) : 0);
  svg.append(s('line', { x1: 0, x2: W, y1: H / 2, y2: H / 2, stroke: '#c9ced4', 'stroke-width': 1, 'vector-effect': 'non-scaling-stroke' }));
  for (const { c, t, d } of centred) {
    const pts = d.map((x, i) => (x === null ? null : `${sx(t[i]).toFixed(1)},${sy(x).toFixed(1)}`)).filter(Boolean).join(' ');
    svg.append(s('polyline', { points: pts, fill: 'none', stroke: AXIS[c.slice(-1)], 'stroke-width': 1.4, 'vector-effect': 'non-scaling-stroke' }));
  }
  const seconds = t1 - t0;
  svg.setAttribute('aria-label', `gyro x, y, z about their means over the last ${duration(seconds)}: within ±${num(span * RAD_TO_DEG_H)} deg/h`);
  return { svg, span, seconds };
}

function deviceCard(dev, live, ctx, refresh) {
  const st = dev.status || {};
  const c = (live && live.counters) || st.counters || {};
  const bad = (c.checksum_errors || 0) + (c.parse_errors || 0);
  const recording = !!st.recording;
  const head = h('h3', {},
    h('span', {}, dev.name),
    st.connected ? badge('connected', 'connected') : badge('port absent', 'absent'),
    recording ? badge(`recording run ${st.run_id}`, 'recording') : badge('idle', 'idle'));
  const info = h('div', { class: 'small muted' },
    [dev.model, dev.serial_number ? `s/n ${dev.serial_number}` : null].filter(Boolean).join(' · '),
    dev.model || dev.serial_number ? ' · ' : '', h('code', {}, dev.port), ` · ${dev.protocol} @ ${count(dev.baud)} Bd`);
  const stat = (label, value, title) => h('div', { title }, h('dt', {}, label), h('dd', {}, value));
  const stats = h('dl', { class: 'stats' },
    stat('measured rate', recording ? rate(live ? live.rate_hz : st.rate_hz) : '—', dev.rate_hz ? `expected ${rate(dev.rate_hz)}` : undefined),
    stat('good frames', recording ? count(c.frames_ok) : '—'),
    stat('bad frames', recording ? count(bad) : '—', recording ? `checksum errors ${count(c.checksum_errors)}, parse errors ${count(c.parse_errors)}, resyncs ${count(c.resyncs)}` : undefined),
    stat('gaps', recording ? `${count(c.samples_missing)} samples` : '—', recording ? `samples missing ${count(c.samples_missing)}, disconnects ${count(c.disconnects)}, reconnects ${count(c.reconnects)}` : undefined),
    stat('temperature', recording ? qty(live ? live.temperature : st.temperature, 'degC') : '—'),
    stat('expected rate', rate(dev.rate_hz)));
  const sp = sparkline(live);
  const spark = h('figure', { style: { margin: '.3rem 0' } }, sp.svg,
    h('figcaption', { class: 'spark-caption' },
      h('span', {}, h('span', { class: 'axis-x' }, 'x'), ' ', h('span', { class: 'axis-y' }, 'y'), ' ', h('span', { class: 'axis-z' }, 'z'),
        ` gyro about its mean${sp.seconds ? `, last ${duration(sp.seconds)}` : ''}`),
      h('span', {}, sp.span !== null ? `±${num(sp.span * RAD_TO_DEG_H)} deg/h` : '')));
  const parts = [head, info, stats];
  if (recording && live && typeof live.elapsed_s === 'number') {
    const p = progressBar(`recording progress of ${dev.name}`);
    const req = live.requested_duration_s;
    p.set(req ? live.elapsed_s / req : null, req ? `${duration(live.elapsed_s)} of ${duration(req)} recorded (${percent(live.elapsed_s / req)})` : `${duration(live.elapsed_s)} recorded, until stopped`);
    parts.push(p.el);
  }
  parts.push(spark);
  const controls = h('div', { class: 'buttons' });
  if (recording) {
    controls.append(h('button', {
      type: 'button', class: 'danger', dataset: { key: `stop-${dev.id}` },
      onclick: (e) => act(e.currentTarget, `stop run ${st.run_id}`, async () => { await api(`/runs/${st.run_id}/stop`, { method: 'POST' }); notify(`Run ${st.run_id} stopping.`, 'info', { timeout: 4000 }); refresh(); }),
    }, 'Stop recording'));
  } else {
    const mins = h('input', { type: 'number', min: 0.1, step: 'any', value: '10', size: 6, style: { width: '6rem' }, dataset: { key: `mins-${dev.id}` }, 'aria-label': `minutes to record from ${dev.name}` });
    const an = h('input', { type: 'checkbox', checked: true, dataset: { key: `an-${dev.id}` } });
    controls.append(
      h('label', { class: 'inline' }, 'record ', mins, ' min'),
      h('label', { class: 'inline' }, an, ' then analyse'),
      h('button', {
        type: 'button', class: 'secondary', disabled: !st.connected, dataset: { key: `start-${dev.id}` },
        onclick: (e) => act(e.currentTarget, `start recording on ${dev.name}`, async () => {
          const m = Number(mins.value);
          if (!(m > 0)) throw new Error('the duration must be a positive number of minutes');
          const run = await api('/runs', { method: 'POST', json: { device_id: dev.id, duration_s: m * 60, analyse: an.checked } });
          notify(`Recording run ${run.id} on ${dev.name} for ${duration(m * 60)}.`, 'ok', { timeout: 5000 });
          refresh();
        }),
      }, 'Start recording'));
  }
  if (dev.baseline_analysis_id) controls.append(h('span', { class: 'small' }, 'baseline: ', h('a', { href: `#/analyses/${dev.baseline_analysis_id}` }, `analysis ${dev.baseline_analysis_id}`)));
  parts.push(controls);
  return h('article', { class: 'card device', dataset: { device: dev.id, name: dev.name }, 'aria-label': `device ${dev.name}` }, parts);
}

function addDeviceForm(refresh) {
  const name = h('input', { required: true, maxlength: 200 });
  const port = h('input', { required: true, placeholder: '/dev/serial/by-id/…' });
  const protocol = h('select', {}, PROTOCOLS.map((p) => h('option', { value: p }, p)));
  const baud = h('input', { type: 'number', value: '115200', min: 50 });
  const rateHz = h('input', { type: 'number', step: 'any', min: 0, placeholder: 'e.g. 200' });
  const model = h('input', { maxlength: 200 });
  const err = h('p', { class: 'inline-error', role: 'alert' });
  const form = h('form', {
    class: 'form-grid',
    onsubmit: (e) => {
      e.preventDefault();
      err.textContent = '';
      act(form.querySelector('button'), 'add device', async () => {
        const body = { name: name.value.trim(), port: port.value.trim(), protocol: protocol.value, baud: Number(baud.value) };
        if (rateHz.value) body.rate_hz = Number(rateHz.value);
        if (model.value.trim()) body.model = model.value.trim();
        const d = await api('/devices', { method: 'POST', json: body });
        notify(`Device ${d.name} added.`, 'ok', { timeout: 4000 });
        form.reset();
        refresh();
      });
    },
  }, field('name', name), field('serial port', port), field('protocol', protocol), field('baud (Bd)', baud), field('rate (Hz)', rateHz), field('model', model),
  h('div', {}, h('button', { type: 'submit' }, 'Add device')), err);
  return h('details', { class: 'section' }, h('summary', {}, 'Add a serial device'), form);
}

export async function render(root, params, ctx) {
  const devSec = h('section', { 'aria-labelledby': 'h-devices' });
  const workSec = h('section', { 'aria-labelledby': 'h-work', class: 'section' });
  const anSec = h('section', { 'aria-labelledby': 'h-analyses', class: 'section' });
  const runSec = h('section', { 'aria-labelledby': 'h-runs', class: 'section' });
  const devCards = h('div', { class: 'cards', id: 'devices' });
  const workBody = h('div', { id: 'work' });
  const anBody = h('div', { id: 'latest-analyses' });
  const runBody = h('div', { id: 'runs' });
  let refreshing = false;
  const state = { devices: [], live: {}, runs: [], analyses: [], schedules: [], baselines: [], comparisons: {} };

  replace(root,
    h('h1', {}, 'Overview'),
    devSec, workSec, anSec, runSec);
  devSec.append(h('h2', { id: 'h-devices' }, 'Devices'), devCards);
  workSec.append(h('h2', { id: 'h-work' }, 'Running and scheduled'), workBody);
  anSec.append(h('h2', { id: 'h-analyses' }, 'Latest analyses'), anBody);
  runSec.append(h('h2', { id: 'h-runs' }, 'Recent runs'), runBody);

  const refreshAll = () => { loadDevices(); loadLists(); };
  devSec.append(addDeviceForm(refreshAll));

  async function loadDevices() {
    try {
      const devices = await api('/devices');
      const live = {};
      await Promise.all(devices.filter((d) => d.status && d.status.recording).map(async (d) => {
        try { live[d.id] = await api(`/devices/${d.id}/live`); } catch (e) { if (e.status !== 404) throw e; }
      }));
      if (!ctx.alive()) return;
      state.devices = devices; state.live = live;
      drawDevices();
      if (state.listsLoaded) drawWork();
    } catch (e) { if (ctx.alive()) showErrorOnce(e, 'devices'); }
  }

  async function loadLists() {
    if (refreshing) return;
    refreshing = true;
    try {
      const [runs, analyses, schedules, baselines] = await Promise.all([
        api('/runs?limit=30'), api('/analyses?limit=30'), api('/schedules'), api('/baselines')]);
      if (!ctx.alive()) return;
      Object.assign(state, { runs, analyses, schedules, baselines, listsLoaded: true });
      await loadOlderRuns();
      if (!ctx.alive()) return;
      await loadComparisons();
      if (!ctx.alive()) return;
      drawWork(); drawAnalyses(); drawRuns();
    } catch (e) { if (ctx.alive()) showErrorOnce(e, 'runs and analyses'); } finally { refreshing = false; }
  }

  const shown = new Set();
  function showErrorOnce(e, what) {
    const key = `${what}:${e.status}:${e.message}`;
    if (shown.has(key)) return;
    shown.add(key);
    showError(e, `loading ${what}`);
  }

  // runs of listed analyses that are older than the runs list (a run analysed again, a backlog
  // analysed in order): fetched once each, so their device, baseline verdict and length show
  const olderRuns = {};
  async function loadOlderRuns() {
    const listed = new Set(state.runs.map((r) => r.id));
    const want = [...new Set(state.analyses.slice(0, LATEST).map((a) => a.run_id))].filter((id) => !listed.has(id) && !(id in olderRuns));
    await Promise.all(want.map(async (id) => {
      try { olderRuns[id] = await api(`/runs/${id}`); } catch (e) { if (e.status === 404) olderRuns[id] = null; }
    }));
  }
  const runById = () => Object.assign(
    Object.fromEntries(Object.entries(olderRuns).filter(([, r]) => r)),
    Object.fromEntries(state.runs.map((r) => [r.id, r])));
  const devById = () => Object.fromEntries(state.devices.map((d) => [d.id, d]));

  async function loadComparisons() {
    const runs = runById();
    const base = Object.fromEntries(state.baselines.map((b) => [b.device_id, b]));
    const todo = state.analyses.slice(0, LATEST).filter((a) => a.state === 'done').filter((a) => {
      const r = runs[a.run_id];
      const b = r && base[r.device_id];
      return b && b.analysis_id !== a.id && !state.comparisons[`${a.id}:${b.analysis_id}:${b.created_at}`];
    });
    await Promise.all(todo.map(async (a) => {
      const b = base[runs[a.run_id].device_id];
      try { state.comparisons[`${a.id}:${b.analysis_id}:${b.created_at}`] = await api(`/analyses/${a.id}/comparison`); } catch (e) { state.comparisons[`${a.id}:${b.analysis_id}:${b.created_at}`] = { error: e.message }; }
    }));
  }

  function drawDevices() {
    const a = document.activeElement;
    if (a && devCards.contains(a) && (a.tagName === 'INPUT' || a.tagName === 'SELECT')) return; // do not redraw under typing
    keepFocus(devCards, () => {
      if (!state.devices.length) {
        replace(devCards, h('p', { class: 'muted' }, 'No devices yet. Add a serial IMU below, or upload a recording on the ', h('a', { href: '#/upload' }, 'Upload'), ' page.'));
        return;
      }
      // keep the record controls' typed values across refreshes
      const typed = {};
      for (const el of devCards.querySelectorAll('input[data-key]')) typed[el.dataset.key] = el.type === 'checkbox' ? el.checked : el.value;
      replace(devCards, state.devices.map((d) => deviceCard(d, state.live[d.id], ctx, refreshAll)));
      for (const el of devCards.querySelectorAll('input[data-key]')) {
        if (el.dataset.key in typed) { if (el.type === 'checkbox') el.checked = typed[el.dataset.key]; else el.value = typed[el.dataset.key]; }
      }
    });
  }

  function drawWork() {
    const runs = runById();
    const devs = devById();
    const active = state.analyses.filter((a) => a.state === 'queued' || a.state === 'running');
    const recording = state.runs.filter((r) => r.state === 'recording');
    const scheduled = state.schedules.filter((x) => x.enabled && x.next_run_at).sort((a, b) => a.next_run_at.localeCompare(b.next_run_at));
    const items = [];
    for (const r of recording) {
      const d = devs[r.device_id];
      const live = state.live[r.device_id];
      const p = progressBar(`run ${r.id} recording`);
      const started = r.started_at ? Date.parse(/[zZ]|[+-]\d\d:?\d\d$/.test(r.started_at) ? r.started_at : `${r.started_at}Z`) : NaN;
      const el = live && typeof live.elapsed_s === 'number' ? live.elapsed_s : (Number.isFinite(started) ? (Date.now() - started) / 1000 : null);
      const req = r.requested_duration_s;
      p.set(req && el ? el / req : null, req ? `${duration(el)} of ${duration(req)}` : `${duration(el)}, until stopped`);
      items.push(h('li', { dataset: { run: r.id } }, badge('recording', 'recording'), ` run ${r.id} on ${d ? d.name : `device ${r.device_id}`}`, p.el));
    }
    for (const a of active) {
      const r = runs[a.run_id];
      const p = progressBar(`analysis ${a.id} progress`);
      p.set(a.state === 'running' ? a.progress : 0, `${percent(a.progress)}${a.message ? ` · ${a.message}` : ''}`);
      items.push(h('li', { dataset: { analysis: a.id } }, badge(a.state, a.state), ' ', h('a', { href: `#/analyses/${a.id}` }, `analysis ${a.id}`),
        ` of run ${a.run_id}${r && r.filename ? ` (${r.filename})` : ''}`, p.el));
    }
    for (const x of scheduled.slice(0, 6)) {
      const d = devs[x.device_id];
      items.push(h('li', { dataset: { schedule: x.id } }, badge('scheduled', 'info'), ' ', h('a', { href: `#/schedules?id=${x.id}` }, x.name),
        `: records ${duration(x.duration_s)} from ${d ? d.name : `device ${x.device_id}`}${x.analyse ? ', then analyses' : ''}, next ${when(x.next_run_at)} (${relative(x.next_run_at)})`));
    }
    keepFocus(workBody, () => replace(workBody, items.length ? h('ul', { class: 'checks' }, items) : h('p', { class: 'muted' }, 'Nothing running, nothing scheduled. ', h('a', { href: '#/schedules' }, 'Schedule an overnight run'), '.')));
  }

  function baselineCell(a) {
    const r = runById()[a.run_id];
    if (!r || !r.device_id) return h('span', { class: 'muted small' }, 'no device');
    const b = state.baselines.find((x) => x.device_id === r.device_id);
    if (!b) return h('span', { class: 'muted small' }, 'no baseline');
    if (b.analysis_id === a.id) return badge('baseline', 'info');
    if (a.state !== 'done') return '—';
    const c = state.comparisons[`${a.id}:${b.analysis_id}:${b.created_at}`];
    if (!c) return '…';
    if (c.error) return h('span', { class: 'small muted', title: c.error }, 'n/a');
    const vs = h('span', { class: 'small muted' }, ` vs ${b.analysis_id}`);
    if (c.passed === true) return h('span', {}, badge('pass', 'pass'), vs);
    if (c.passed === false) {
      const failed = c.failed || [];
      return h('span', { title: `against analysis ${b.analysis_id}: ${failed.join(', ')}` }, badge('fail', 'fail'),
        h('span', { class: 'small' }, ` ${failed.slice(0, 4).join(', ')}${failed.length > 4 ? ', …' : ''}`));
    }
    // null: no term could be compared (neither a pass nor a fail)
    const why = c.reason || 'no term could be compared';
    return h('span', { title: `against analysis ${b.analysis_id}: ${why}`, dataset: { verdict: 'inconclusive' } },
      badge('inconclusive', 'inconclusive'), vs);
  }

  function drawAnalyses() {
    const runs = runById();
    const devs = devById();
    const rows = state.analyses.slice(0, LATEST).map((a) => {
      const r = runs[a.run_id];
      const src = r ? (r.filename || (devs[r.device_id] ? `${devs[r.device_id].name}, run ${r.id}` : `run ${r.id}`)) : `run ${a.run_id}`;
      let st = badge(a.state, a.state);
      if (a.state === 'running') st = h('span', {}, badge('running', 'running'), ` ${percent(a.progress)}`);
      if (a.state === 'failed') st = h('span', { title: a.error || '' }, badge('failed', 'failed'), h('span', { class: 'small' }, ` ${(a.error || '').slice(0, 80)}`));
      return [
        h('a', { href: `#/analyses/${a.id}`, dataset: { key: `a-${a.id}` } }, `#${a.id}`),
        src,
        { cell: r ? duration(r.duration_s) : '—', class: 'num' },
        when(a.finished_at || a.created_at),
        st,
        baselineCell(a),
        a.state === 'done' ? reportLink(a.id, 'report', { dataset: { key: `rep-${a.id}` } }) : '',
      ];
    });
    keepFocus(anBody, () => replace(anBody, rows.length
      ? table(['analysis', 'recording', 'length', 'finished', 'state', 'against baseline', ''], rows)
      : h('p', { class: 'muted' }, 'No analyses yet. ', h('a', { href: '#/upload' }, 'Upload a recording'), ' to get one.')));
  }

  function drawRuns() {
    const devs = devById();
    const byRun = {};
    for (const a of state.analyses) (byRun[a.run_id] ||= []).push(a);
    const rows = state.runs.slice(0, 15).map((r) => {
      const as = byRun[r.id] || [];
      const canAnalyse = r.state !== 'recording' && !as.some((a) => a.state === 'queued' || a.state === 'running');
      return [
        { cell: String(r.id), class: 'num' },
        r.kind,
        r.device_id ? (devs[r.device_id] ? devs[r.device_id].name : `device ${r.device_id}`) : '—',
        r.filename || (r.kind === 'recording' ? 'run directory' : '—'),
        badge(r.state, r.state),
        { cell: count(r.samples), class: 'num r' },
        { cell: rate(r.rate_hz), class: 'num' },
        { cell: duration(r.duration_s), class: 'num' },
        h('span', {}, as.map((a, i) => [i ? ', ' : '', h('a', { href: `#/analyses/${a.id}` }, `#${a.id}`)])),
        canAnalyse ? h('button', {
          type: 'button', class: 'secondary small', dataset: { key: `analyse-${r.id}` },
          onclick: (e) => act(e.currentTarget, `analyse run ${r.id}`, async () => {
            const { id } = await api('/analyses', { method: 'POST', json: { run_id: r.id } });
            notify(`Analysis ${id} of run ${r.id} queued.`, 'ok', { timeout: 4000 });
            loadLists();
          }),
        }, as.length ? 'Analyse again' : 'Analyse') : '',
      ];
    });
    keepFocus(runBody, () => replace(runBody, rows.length
      ? table(['run', 'kind', 'device', 'file', 'state', 'samples', 'rate', 'length', 'analyses', ''], rows)
      : h('p', { class: 'muted' }, 'No runs yet.')));
  }

  await Promise.all([loadDevices(), loadLists()]);
  ctx.every(2000, loadDevices);
  ctx.every(3000, loadLists);
}
