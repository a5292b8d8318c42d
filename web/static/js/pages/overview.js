// Overview: devices with their live state and a sparkline of the last minutes, work in progress
// (recordings, analyses) and what is scheduled next, the latest analyses with pass/fail against
// each device's baseline, and the recent runs.

import { api } from '../api.js';
import { drawDeviceCards, keepFocus } from '../devicecard.js';
import { badge, field, h, replace, table } from '../dom.js';
import { count, duration, percent, rate, relative, runName, when } from '../fmt.js';
import { act, errorOnce, notify, progressBar, reportLink } from '../ui.js';

const PROTOCOLS = ['csv', 'vectornav', 'xsens', 'mip', 'mavlink'];
/** Rows of "Latest analyses": the same ones get their comparison with the baseline. */
const LATEST = 15;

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
      // the tables name runs by their device: redraw them when the names arrive (the lists may
      // have come first) or change
      const names = JSON.stringify(devices.map((d) => [d.id, d.name]));
      const renamed = names !== state.names;
      state.devices = devices; state.live = live; state.names = names;
      drawDevices();
      if (state.listsLoaded) drawWork();
      if (state.listsLoaded && renamed) { drawAnalyses(); drawRuns(); }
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

  const showErrorOnce = errorOnce();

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
    if (!state.devices.length) {
      replace(devCards, h('p', { class: 'muted' }, 'No devices yet. Add a serial IMU below, or upload a recording on the ', h('a', { href: '#/upload' }, 'Upload'), ' page.'));
      return;
    }
    drawDeviceCards(devCards, state.devices, state.live, refreshAll);
  }

  /** A device's name linking to its page ("device N" for one deleted meanwhile). */
  const devLink = (id, devs, key) => (devs[id] ? h('a', { href: `#/devices/${id}`, dataset: { key } }, devs[id].name) : `device ${id}`);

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
      items.push(h('li', { dataset: { run: r.id } }, badge('recording', 'recording'), ` run ${r.id} on `, devLink(r.device_id, devs, `dev-work-${r.id}`), p.el));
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
      const src = r ? runName(r, devs[r.device_id] && devs[r.device_id].name) : `run ${a.run_id}`;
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
        r.device_id ? devLink(r.device_id, devs, `dev-run-${r.id}`) : '—',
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
        canAnalyse ? h('button', {
          type: 'button', class: 'secondary small', dataset: { key: `analyse-t-${r.id}` },
          title: 'per temperature plateau of a chamber run, or per bin of a ramp (needs the temperature column)',
          onclick: (e) => act(e.currentTarget, `analyse run ${r.id} by temperature`, async () => {
            const { id } = await api('/analyses', { method: 'POST', json: { run_id: r.id, options: { by_temperature: true } } });
            notify(`Analysis ${id} of run ${r.id} by temperature queued.`, 'ok', { timeout: 4000 });
            loadLists();
          }),
        }, 'by temperature') : '',
      ];
    });
    keepFocus(runBody, () => replace(runBody, rows.length
      ? table(['run', 'kind', 'device', 'file', 'state', 'samples', 'rate', 'length', 'analyses', '', ''], rows)
      : h('p', { class: 'muted' }, 'No runs yet.')));
  }

  await Promise.all([loadDevices(), loadLists()]);
  ctx.every(2000, loadDevices);
  ctx.every(3000, loadLists);
}
