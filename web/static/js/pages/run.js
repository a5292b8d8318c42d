// One run (#/runs/ID): what it is, how it ended (stop_reason, the rel values of a met stop rule),
// and its live analysis, refreshed every few seconds while it records (issue #18).

import { api } from '../api.js';
import { drawLive } from '../live.js';
import { badge, h, replace } from '../dom.js';
import { count, duration, rate, relPercent, when } from '../fmt.js';
import { errorOnce } from '../ui.js';

const REASONS = {
  target_reached: 'its stop rule was met', duration: 'it reached its duration', stopped: 'it was stopped', failed: 'it failed',
};

function facts(run) {
  const row = (label, value) => [h('dt', {}, label), h('dd', {}, value === null || value === undefined || value === '' ? '—' : value)];
  const rel = run.stop_rel ? Object.entries(run.stop_rel).map(([c, ts]) => `${c}: ${Object.entries(ts).map(([t, v]) => `${t} ${relPercent(v)}`).join(', ')}`).join('; ') : null;
  return h('dl', { class: 'kv', id: 'run-facts' },
    row('state', badge(run.state, run.state)),
    row('device', run.device_id ? h('a', { href: `#/devices/${run.device_id}` }, `device ${run.device_id}`) : null),
    row('started', when(run.started_at || run.created_at)),
    row('recorded', duration(run.duration_s)),
    row('samples', count(run.samples)),
    row('rate', rate(run.rate_hz)),
    row('longest', run.requested_duration_s ? duration(run.requested_duration_s) : null),
    row('ended because', run.stop_reason ? h('span', { id: 'run-stop-reason', dataset: { reason: run.stop_reason } }, REASONS[run.stop_reason] || run.stop_reason) : null),
    rel ? row('at the stop', h('span', { class: 'num', id: 'run-stop-rel' }, rel)) : null,
    upload(run) ? row('data files', upload(run)) : null,
    run.error ? row('error', h('span', { class: 'inline-error' }, run.error)) : null);
}

/** A remote agent's run (issue #20): how many of its data files have reached the service. */
function upload(run) {
  const c = run.counters || {};
  if (!('segments_received' in c) && run.state !== 'uploading') return null;
  const got = c.segments_received || 0;
  const total = c.segments_total;
  const text = typeof total === 'number' ? `${count(got)} of ${count(total)} received from the agent` : `${count(got)} received from the agent so far`;
  const bar = h('progress', { max: typeof total === 'number' && total > 0 ? total : 1, value: typeof total === 'number' ? got : 0, 'aria-label': 'data files received' });
  return h('span', { id: 'run-upload', dataset: { received: got, total: typeof total === 'number' ? total : '' } }, bar, ' ', text,
    run.state === 'uploading' ? ' (uploading)' : '');
}

export async function render(root, params, ctx) {
  const id = Number(params.id);
  if (!Number.isInteger(id) || id < 1) throw new Error(`not a run id: ${params.id}`);
  const title = h('h1', {}, `Run ${id}`);
  replace(root, title);
  let run;
  try {
    run = await api(`/runs/${id}`);
  } catch (e) {
    if (e.status !== 404) throw e;
    root.append(h('p', { class: 'inline-error', role: 'alert', id: 'run-error' }, e.detail));
    return;
  }
  if (!ctx.alive()) return;
  const factsBox = h('div', {});
  const liveBox = h('section', { class: 'section', id: 'run-live', 'aria-labelledby': 'h-run-live' });
  const liveInner = h('div', {});
  liveBox.append(h('h2', { id: 'h-run-live' }, 'Live analysis'), liveInner);
  root.append(h('p', { class: 'small muted' }, h('a', { href: '#/' }, 'Overview'),
    run.device_id ? [' › ', h('a', { href: `#/devices/${run.device_id}` }, `device ${run.device_id}`)] : '', ` › run ${id}`), factsBox, liveBox);
  const showErrorOnce = errorOnce();

  async function load() {
    try {
      const r = await api(`/runs/${id}`);
      let live = null;
      if (r.kind === 'recording') {
        try { live = await api(`/runs/${id}/live`); } catch (e) { if (e.status !== 409) throw e; }
      }
      if (!ctx.alive()) return;
      run = r;
      replace(factsBox, facts(run));
      if (live) await drawLive(liveInner, live);
      else replace(liveInner, h('p', { class: 'muted' }, run.kind === 'upload' ? 'An upload: there was no recording to watch.' : 'This run has no live analysis.'));
    } catch (e) { if (ctx.alive()) showErrorOnce(e, `run ${id}`); }
  }

  await load();
  ctx.every(3000, () => { if (['recording', 'pending', 'stopping', 'uploading'].includes(run.state)) load(); });
}
