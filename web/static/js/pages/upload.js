// Upload a recorded file: a progress bar while it is sent (streamed to the service's disk), the
// format detected from the file or chosen, then the analysis queued, its progress, and its page.

import { api, upload } from '../api.js';
import { field, h, replace } from '../dom.js';
import { bytes, count, duration, percent, rate } from '../fmt.js';
import { notify, progressBar, showError } from '../ui.js';

/** The unit options a file without units of its own needs (docs/readers.md, "Unit names"). */
const UNIT_OPTIONS = [['gyro_unit', 'gyro unit'], ['accel_unit', 'accel unit'], ['time_unit', 'time unit']];

/** "KEY=VALUE" lines as reader options, numbers parsed, as `imunoise analyze -O KEY=VALUE` does;
 *  blank lines and lines starting with # skipped. Throws an Error naming the line it cannot read. */
export function parseOptionLines(text) {
  const out = {};
  text.split(/\r?\n/).forEach((raw, i) => {
    const line = raw.trim();
    if (!line || line.startsWith('#')) return;
    const eq = line.indexOf('=');
    const key = eq > 0 ? line.slice(0, eq).trim().replace(/-/g, '_') : '';
    if (!/^[A-Za-z_][A-Za-z0-9_]*$/.test(key)) throw new Error(`reader options, line ${i + 1}: want KEY=VALUE, got "${line.slice(0, 60)}"`);
    if (key in out) throw new Error(`reader options, line ${i + 1}: ${key} given twice`);
    const v = line.slice(eq + 1).trim();
    out[key] = v !== '' && Number.isFinite(Number(v)) ? Number(v) : v;
  });
  return out;
}

export async function render(root, params, ctx) {
  const [formats, devices] = await Promise.all([
    api('/formats').catch((e) => { showError(e, 'reader formats'); return { readers: [], extensions: {} }; }),
    api('/devices').catch(() => [])]);
  const file = h('input', { type: 'file', name: 'file', required: true, 'aria-describedby': 'file-hint' });
  const detected = h('span', { class: 'hint', id: 'file-hint' }, 'imunoise CSV, generic CSV, EuRoC, NumPy, Parquet, rosbag/MCAP, ULog, DataFlash, tlog');
  const fmt = h('select', { name: 'format' }, h('option', { value: '' }, 'detect from the file'),
    formats.readers.map((f) => h('option', { value: f }, f)));
  const dev = h('select', { name: 'device_id' }, h('option', { value: '' }, 'none'),
    devices.map((d) => h('option', { value: String(d.id) }, d.name)));
  // reader options: the units of a file that holds none of its own, and any other option of the reader
  const units = formats.units || {};
  const unitSel = Object.fromEntries(UNIT_OPTIONS.map(([k]) => [k, h('select', { name: k, dataset: { option: k } },
    h('option', { value: '' }, k === 'time_unit' ? 'from the file (else s)' : 'from the file (else SI)'),
    (units[k] || []).map((u) => h('option', { value: u }, u)))]));
  const extra = h('textarea', { name: 'read_options', id: 'upload-options', rows: 3, spellcheck: false,
    placeholder: 'columns=t,gx,gy,gz,ax,ay,az\ndelimiter=;', 'aria-describedby': 'upload-options-hint' });
  const optHint = h('span', { class: 'hint', id: 'upload-options-hint' });
  /** Units a chosen format does not take are disabled, so saying: a format left to detection takes any. */
  function fitOptions() {
    const takes = fmt.value ? (formats.reader_options || {})[fmt.value] : null;
    for (const [k, sel] of Object.entries(unitSel)) {
      const no = !!takes && !takes.includes(k);
      sel.disabled = no;
      if (no) sel.value = '';
      sel.title = no ? `the ${fmt.value} reader takes no ${k}: its files say their units` : '';
    }
    // the chosen reader's options by name (docs/readers.md has what each means)
    optHint.textContent = 'KEY=VALUE, one per line, as imunoise analyze -O takes them: '
      + (takes ? (takes.length ? `the ${fmt.value} reader takes ${takes.join(', ')}` : `the ${fmt.value} reader takes none`)
        : 'the options of the reader the file is read with (choose a format to see them)');
  }
  fmt.addEventListener('change', fitOptions);
  fitOptions();
  /** The read_options of the form, or throws an Error saying what is wrong. */
  function readOptions() {
    const opts = parseOptionLines(extra.value);
    for (const [k, sel] of Object.entries(unitSel)) {
      if (!sel.value) continue;
      if (k in opts && opts[k] !== sel.value) throw new Error(`reader options: ${k} is chosen as ${sel.value} and written as ${opts[k]}; give one`);
      opts[k] = sel.value;
    }
    return opts;
  }
  const analyse = h('input', { type: 'checkbox', name: 'analyse', checked: true });
  const warm = h('input', { type: 'checkbox', name: 'trim_warmup' });
  // a thermal-chamber recording: per temperature plateau (or bin of a ramp), imunoise.thermal/1
  const byT = h('input', { type: 'checkbox', name: 'by_temperature' });
  const bins = h('select', { name: 'bins' }, [['auto', 'plateaus or bins, whichever fits'], ['plateaus', 'plateaus of a step profile'],
    ['5', 'bins of 5 °C (a ramp)'], ['2', 'bins of 2 °C (a ramp)']].map(([v, t]) => h('option', { value: v }, t)));
  const submit = h('button', { type: 'submit' }, 'Upload');
  const cancel = h('button', { type: 'button', class: 'secondary', hidden: true, onclick: () => upload.current && upload.current.abort() }, 'Cancel upload');
  const up = progressBar('upload progress');
  const an = progressBar('analysis progress');
  up.el.hidden = true; an.el.hidden = true;
  const status = h('div', { id: 'upload-status', 'aria-live': 'polite' });

  file.addEventListener('change', () => {
    const f = file.files[0];
    if (!f) return;
    const ext = (f.name.match(/\.[^.]+$/) || [''])[0].toLowerCase();
    const guess = formats.extensions[ext] || (ext === '.csv' ? 'csv or generic-csv (from the header)' : null);
    detected.textContent = `${f.name}, ${bytes(f.size)}${guess ? `: will be read as ${guess} unless you choose` : ''}`;
  });

  const form = h('form', { id: 'upload-form', onsubmit: (e) => { e.preventDefault(); go(); } },
    h('div', { class: 'form-grid' },
      h('div', { class: 'wide' }, h('label', { for: 'upload-file' }, 'Recorded file'), file, detected),
      field('format', fmt, 'detected from the name and content unless chosen'),
      field('device', dev, 'the IMU it was recorded from (for baselines)'),
      h('div', {}, h('label', { class: 'inline' }, analyse, ' analyse it'), h('label', { class: 'inline' }, warm, ' trim a warm-up transient')),
      h('div', {}, h('label', { class: 'inline' }, byT, ' by temperature (thermal chamber; needs a temp column)'),
        field('segments', bins, 'auto: plateaus when two or more cover 40 % of the run, else bins'))),
    h('fieldset', { id: 'upload-reader-options' }, h('legend', {}, 'Reader options, for a file without units or columns of its own'),
      h('div', { class: 'form-grid' },
        UNIT_OPTIONS.map(([k, label]) => field(label, unitSel[k])),
        h('div', { class: 'wide' }, h('label', { for: 'upload-options' }, 'other options'), extra, optHint))),
    h('div', { class: 'buttons' }, submit, cancel));
  file.id = 'upload-file';

  replace(root, h('h1', {}, 'Upload a recording'),
    h('p', { class: 'muted' }, 'The file is streamed to the service (multi-GB files are fine) and read to check it; the analysis then runs in the background.'),
    form, up.el, status, an.el);

  async function go() {
    const f = file.files[0];
    if (!f) { notify('Choose a file to upload first.', 'error'); file.focus(); return; }
    let opts;
    try { opts = readOptions(); } catch (e) { notify(e.message, 'error'); extra.focus(); return; }
    const fd = new FormData();
    fd.append('file', f, f.name);
    if (fmt.value) fd.append('format', fmt.value);
    if (Object.keys(opts).length) fd.append('read_options', JSON.stringify(opts));
    if (dev.value) fd.append('device_id', dev.value);
    submit.disabled = true; cancel.hidden = false; up.el.hidden = false;
    replace(status);
    up.set(0, `sending ${f.name}…`);
    let run;
    try {
      run = await upload('/runs/upload', fd, (sent, total, phase) => {
        if (phase === 'reading') up.set(null, `sent ${bytes(f.size)}; the service is reading the file…`);
        else up.set(total ? sent / total : null, `${bytes(sent)} of ${bytes(total || f.size)} sent (${percent(total ? sent / total : 0)})`);
      });
    } catch (e) {
      up.set(0, 'upload failed');
      showError(e, `upload of ${f.name}`);
      submit.disabled = false; cancel.hidden = true;
      return;
    } finally { cancel.hidden = true; }
    up.set(1, `uploaded ${bytes(run.size_bytes)}`);
    replace(status, h('p', { id: 'upload-result' }, `Run ${run.id}: ${run.filename}, read as `, h('strong', {}, run.format || 'detected format'),
      run.read_options ? ` with ${Object.entries(run.read_options).map(([k, v]) => `${k}=${v}`).join(', ')}` : '',
      `: ${count(run.samples)} samples, ${rate(run.rate_hz)}, ${duration(run.duration_s)}.`));
    if (!analyse.checked) {
      status.append(h('p', {}, 'Not analysed. ', h('a', { href: '#/' }, 'Analyse it from the overview'), '.'));
      submit.disabled = false;
      return;
    }
    let aid;
    try {
      const options = warm.checked ? { trim_warmup: true } : {};
      if (byT.checked) Object.assign(options, { by_temperature: true, bins: /^\d/.test(bins.value) ? Number(bins.value) : bins.value });
      ({ id: aid } = await api('/analyses', { method: 'POST', json: { run_id: run.id, options } }));
    } catch (e) { showError(e, `analysis of run ${run.id}`); submit.disabled = false; return; }
    an.el.hidden = false;
    an.set(0, `analysis ${aid} queued`);
    const poll = async () => {
      let a;
      try { a = await api(`/analyses/${aid}`); } catch (e) { showError(e, `analysis ${aid}`); return; }
      if (!ctx.alive()) return;
      if (a.state === 'failed') {
        an.set(0, 'failed');
        status.append(h('p', { class: 'inline-error', role: 'alert' }, `Analysis ${aid} failed: ${a.error}`));
        submit.disabled = false;
        return;
      }
      an.set(a.state === 'running' || a.state === 'done' ? a.progress : 0, `analysis ${aid}: ${a.state}${a.message ? ` · ${a.message}` : ''} (${percent(a.progress)})`);
      if (a.state === 'done') { ctx.navigate(`#/analyses/${aid}`); return; }
      setTimeout(poll, 500);
    };
    poll();
  }
}
