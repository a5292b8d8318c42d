// A device's card: its port and recording state, the measured rate, frames, gaps and temperature
// (live while it records, its last run's once that has ended), a sparkline of the gyros, and the
// buttons that start and stop a recording. The overview shows one per device, the device page its own.

import { api } from './api.js';
import { AXIS } from './colors.js';
import { badge, h, replace, s } from './dom.js';
import { bytes, count, duration, isNum, num, percent, qty, rate, relPercent, when } from './fmt.js';
import { act, notify, progressBar } from './ui.js';

const RAD_TO_DEG_H = (180 / Math.PI) * 3600;

/** Re-render a container, keeping keyboard focus on the element with the same data-key. */
export function keepFocus(container, render) {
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

/** The live analysis's Allan deviation of the gyros (log-log, with the 95 % band) in a small
 *  SVG, and the rel of N, B and K per axis; null before the run's first live refresh. */
function liveAdev(an, runId) {
  if (!an || !an.channels) return null;
  const W = 300, H = 110, pad = 6;
  const chans = ['gx', 'gy', 'gz'].filter((c) => an.channels[c] && (an.channels[c].tau || []).length >= 2);
  if (!chans.length) return null;
  const xs = [], ys = [];
  for (const c of chans) {
    const ch = an.channels[c];
    ch.tau.forEach((t, i) => { if (t > 0) xs.push(Math.log10(t)); for (const k of ['adev', 'lo', 'hi']) if (ch[k][i] > 0) ys.push(Math.log10(ch[k][i])); });
  }
  const x0 = Math.min(...xs), x1 = Math.max(...xs), y0 = Math.min(...ys), y1 = Math.max(...ys);
  const sx = (t) => pad + ((Math.log10(t) - x0) / Math.max(1e-9, x1 - x0)) * (W - 2 * pad);
  const sy = (v) => H - pad - ((Math.log10(v) - y0) / Math.max(1e-9, y1 - y0)) * (H - 2 * pad);
  const svg = s('svg', { class: 'live-adev', viewBox: `0 0 ${W} ${H}`, role: 'img', dataset: { updated: an.updated_at } });
  for (const c of chans) {
    const ch = an.channels[c];
    const idx = ch.tau.map((t, i) => i).filter((i) => ch.tau[i] > 0 && ch.lo[i] > 0 && ch.hi[i] > 0);
    const band = [...idx.map((i) => `${sx(ch.tau[i]).toFixed(1)},${sy(ch.hi[i]).toFixed(1)}`), ...idx.reverse().map((i) => `${sx(ch.tau[i]).toFixed(1)},${sy(ch.lo[i]).toFixed(1)}`)];
    svg.append(s('polygon', { points: band.join(' '), fill: AXIS[c.slice(-1)], 'fill-opacity': 0.13, stroke: 'none' }));
    const line = ch.tau.map((t, i) => (t > 0 && ch.adev[i] > 0 ? `${sx(t).toFixed(1)},${sy(ch.adev[i]).toFixed(1)}` : null)).filter(Boolean);
    svg.append(s('polyline', { points: line.join(' '), fill: 'none', stroke: AXIS[c.slice(-1)], 'stroke-width': 1.5, dataset: { channel: c } }));
  }
  const rels = chans.map((c) => `${c}: ${['N', 'B', 'K'].map((t) => { const r = an.channels[c].rel[t]; return `${t} ${relPercent(r)}`; }).join(', ')}`);
  svg.setAttribute('aria-label', `gyro Allan deviation so far, log-log, tau ${num(10 ** x0)} to ${num(10 ** x1)} s; ${rels.join('; ')}`);
  const sw = an.stop_when;
  return h('figure', { class: 'live-adev-fig', style: { margin: '.3rem 0' } }, svg,
    h('figcaption', { class: 'small' }, h('a', { href: `#/runs/${runId}` }, 'live Allan deviation'),
      ` of ${duration(an.analysed_s)} recorded`, sw ? ` · stop rule ${sw.met ? 'met' : (sw.feasible === false ? 'not reachable in time' : 'not yet met')}` : '',
      h('br'), h('span', { class: 'muted' }, rels.join(' · '))));
}

/** Where the card's figures come from: the live recorder, the last run that ended (an idle
 *  device's counters are gone with its recorder; its run record keeps them), or nowhere. */
function figures(dev, live) {
  const st = dev.status || {};
  if (st.recording) {
    return {
      source: 'live', counters: (live && live.counters) || st.counters || {},
      rate: live ? live.rate_hz : st.rate_hz, temperature: live ? live.temperature : st.temperature,
    };
  }
  const last = dev.last_run;
  if (!last) return null;
  return { source: 'last-run', run: last, counters: last.counters || {}, rate: last.rate_hz, temperature: last.temperature };
}

function lastRunNote(run) {
  const ended = run.stopped_at ? `ended ${when(run.stopped_at)}` : 'end time unknown';
  return h('p', { class: 'small muted figures-from', dataset: { run: run.id } },
    `Figures from last run ${run.id} (${ended}${run.state !== 'done' ? `, ${run.state}` : ''}):`);
}

/** The card of one device; opts.link: its name links to its page (not on that page itself). */
export function deviceCard(dev, live, refresh, { link = true } = {}) {
  const st = dev.status || {};
  const recording = !!st.recording;
  const fig = figures(dev, live);
  const c = fig ? fig.counters : {};
  const bad = (c.checksum_errors || 0) + (c.parse_errors || 0);
  const head = h('h3', {},
    link ? h('a', { href: `#/devices/${dev.id}`, dataset: { key: `dev-${dev.id}` } }, dev.name) : h('span', {}, dev.name),
    dev.agent
      ? (st.agent_online ? badge(`agent ${dev.agent} online`, 'connected') : badge(`agent ${dev.agent} offline`, 'absent'))
      : (st.connected ? badge('connected', 'connected') : badge('port absent', 'absent')),
    recording ? h('a', { href: `#/runs/${st.run_id}`, class: 'badge-link', dataset: { key: `live-${dev.id}` }, title: 'the live analysis of this run' },
      badge(`recording run ${st.run_id}`, 'recording')) : badge('idle', 'idle'));
  const info = h('div', { class: 'small muted' },
    [dev.model, dev.serial_number ? `s/n ${dev.serial_number}` : null].filter(Boolean).join(' · '),
    dev.model || dev.serial_number ? ' · ' : '', h('code', {}, dev.port), ` · ${dev.protocol} @ ${count(dev.baud)} Bd`,
    dev.agent ? h('span', { class: 'agent-info' }, ` · on agent ${dev.agent}${dev.host ? ` (host ${dev.host})` : ''}`,
      st.agent_online === false && st.message ? ` · ${st.message}` : '',
      isNum(st.spool_bytes) && (st.spool_bytes > 0 || st.segments_pending > 0)
        ? ` · holds ${bytes(st.spool_bytes)} not yet uploaded (${count(st.segments_pending)} file${st.segments_pending === 1 ? '' : 's'})` : '') : null);
  const stat = (label, value, title) => h('div', { title }, h('dt', {}, label), h('dd', {}, value));
  const show = (f) => (fig ? f() : '—');
  const stats = h('dl', { class: 'stats', dataset: { from: fig ? fig.source : 'none' } },
    stat('measured rate', show(() => rate(fig.rate)), dev.rate_hz ? `expected ${rate(dev.rate_hz)}` : undefined),
    stat('good frames', show(() => count(c.frames_ok))),
    stat('bad frames', show(() => count(bad)), fig ? `checksum errors ${count(c.checksum_errors)}, parse errors ${count(c.parse_errors)}, resyncs ${count(c.resyncs)}` : undefined),
    stat('gaps', show(() => `${count(c.samples_missing)} samples`), fig ? `samples missing ${count(c.samples_missing)}, disconnects ${count(c.disconnects)}, reconnects ${count(c.reconnects)}` : undefined),
    stat('temperature', show(() => qty(fig.temperature, 'degC'))),
    stat('expected rate', rate(dev.rate_hz)));
  const sp = sparkline(live);
  const spark = h('figure', { style: { margin: '.3rem 0' } }, sp.svg,
    h('figcaption', { class: 'spark-caption' },
      h('span', {}, h('span', { class: 'axis-x' }, 'x'), ' ', h('span', { class: 'axis-y' }, 'y'), ' ', h('span', { class: 'axis-z' }, 'z'),
        ` gyro about its mean${sp.seconds ? `, last ${duration(sp.seconds)}` : ''}`),
      h('span', {}, sp.span !== null ? `±${num(sp.span * RAD_TO_DEG_H)} deg/h` : '')));
  const parts = [head, info, fig && fig.source === 'last-run' ? lastRunNote(fig.run) : null, stats];
  if (recording && live && typeof live.elapsed_s === 'number') {
    const p = progressBar(`recording progress of ${dev.name}`);
    const req = live.requested_duration_s;
    p.set(req ? live.elapsed_s / req : null, req ? `${duration(live.elapsed_s)} of ${duration(req)} recorded (${percent(live.elapsed_s / req)})` : `${duration(live.elapsed_s)} recorded, until stopped`);
    parts.push(p.el);
  }
  parts.push(spark);
  if (recording && live) {
    const la = liveAdev(live.analysis, st.run_id);
    if (la) parts.push(la);
  }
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

/** Draw device cards into a container, every refresh: not while the user types in one of its
 *  inputs, keeping the focus and the record controls' typed values. */
export function drawDeviceCards(container, devices, live, refresh, opts) {
  const a = document.activeElement;
  if (a && container.contains(a) && (a.tagName === 'INPUT' || a.tagName === 'SELECT')) return; // do not redraw under typing
  keepFocus(container, () => {
    const typed = {};
    for (const el of container.querySelectorAll('input[data-key]')) typed[el.dataset.key] = el.type === 'checkbox' ? el.checked : el.value;
    replace(container, devices.map((d) => deviceCard(d, live[d.id], refresh, opts)));
    for (const el of container.querySelectorAll('input[data-key]')) {
      if (el.dataset.key in typed) { if (el.type === 'checkbox') el.checked = typed[el.dataset.key]; else el.value = typed[el.dataset.key]; }
    }
  });
}
