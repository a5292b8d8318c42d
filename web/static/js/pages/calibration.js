// Calibration results (issue #7, imunoise.calibration/1): the fitted parameters with their
// standard uncertainties and the residuals per pose. The service keeps no calibrations (yet):
// open a CAL.json written by `imunoise calibrate fit`; it is read in the browser, never uploaded.
// Should the API gain /calibrations, the page lists those too.

import { api } from '../api.js';
import { AXIS } from '../colors.js';
import { CONFIG, plotly } from '../adev.js';
import { h, replace, table } from '../dom.js';
import { count, isNum, num, qty, unit } from '../fmt.js';
import { notify, showError } from '../ui.js';

const AX = ['x', 'y', 'z'];
const G0 = 9.80665;
const DEG_H = (180 / Math.PI) * 3600;

const pm = (v, s, f = 1, u = '') => `${num(v * f)} ± ${typeof s === 'number' ? num(Math.abs(s * f), 2) : '—'}${u ? ` ${unit(u)}` : ''}`;

function vectorTable(title, values, sigmas, { factor = 1, unit: u = '', alt } = {}) {
  const rows = AX.map((ax, i) => [
    h('span', { class: `axis-${ax}` }, ax),
    { cell: pm(values[i], sigmas && sigmas[i], factor, u), class: 'num' },
    alt ? { cell: pm(values[i], sigmas && sigmas[i], alt.factor, alt.unit), class: 'num' } : null,
  ].filter((x) => x !== null));
  return table(['axis', `value ± σ (${unit(u) || '1'})`, alt ? `(${unit(alt.unit)})` : null].filter(Boolean), rows, { caption: title });
}

function matrixTable(title, m, sm, { factor = 1, unit: u = '', diagonal = true } = {}) {
  if (!m) return null;
  const rows = AX.map((ax, i) => [h('span', { class: `axis-${ax}` }, ax),
    ...AX.map((_, j) => ({ cell: !diagonal && i === j ? '—' : pm(m[i][j], sm && sm[i] ? sm[i][j] : null, factor), class: 'num' }))]);
  return table(['', 'x', 'y', 'z'], rows, { caption: u ? `${title} (${unit(u)})` : title });
}

function sensorSection(doc, sensor) {
  const p = doc[sensor];
  if (!p) return null;
  const sg = p.sigma || {};
  const isG = sensor === 'gyro';
  const parts = [h('h2', {}, isG ? 'Gyroscopes' : 'Accelerometers')];
  const meta = [];
  if (p.estimated) meta.push(`estimated: ${p.estimated.join(', ')}`);
  if (p.misalignment_form) meta.push(`misalignment: ${p.misalignment_form}`);
  if (p.mode) meta.push(`mode: ${p.mode.replace('_', ' ')}`);
  if (p.bias_during_motion) meta.push(`bias during motion: ${p.bias_during_motion}`);
  if (p.unobservable && p.unobservable.length) meta.push(`unobservable: ${p.unobservable.join(', ')}`);
  parts.push(h('p', { class: 'small muted' }, meta.join(' · ')), p.frame ? h('p', { class: 'small muted' }, `frame: ${p.frame}`) : null);
  const grid = h('div', { class: 'two-col' });
  grid.append(vectorTable('bias b', p.bias, sg.bias, isG
    ? { unit: 'rad/s', alt: { factor: DEG_H, unit: 'deg/h' } }
    : { unit: 'm/s^2', alt: { factor: 1e3 / G0, unit: 'mg' } }));
  grid.append(vectorTable('scale factor error S (diagonal)', p.scale, sg.scale, { factor: 1e6, unit: 'ppm' }));
  const mm = matrixTable('misalignment M', p.misalignment, sg.misalignment, { factor: 1e3, unit: 'mrad', diagonal: false });
  if (mm) grid.append(mm);
  if (isG && p.g_sensitivity) grid.append(matrixTable('g-sensitivity G_g', p.g_sensitivity, sg.g_sensitivity, { factor: (180 / Math.PI) * G0, unit: 'deg/s per g' }));
  parts.push(grid);
  if (p.temperature) parts.push(temperatureSection(p.temperature, sensor));
  const sol = p.solution && (p.solution.parameters !== undefined ? p.solution : p.solution.rests);
  if (sol) parts.push(h('p', { class: 'small muted' }, `least squares: ${sol.parameters} parameters from ${sol.equations} equations (${sol.dof} dof), variance factor ${num(sol.variance_factor)}, condition ${num(sol.condition)}, σ from ${sol.sigma_from || '—'}`));
  return h('section', { class: 'section', dataset: { sensor } }, parts);
}

const SI = { accel: 'm/s^2', gyro: 'rad/s' };
const LAB = { accel: { factor: 1e3 / G0, unit: 'mg' }, gyro: { factor: DEG_H, unit: 'deg/h' } };
const perDeg = (u, j) => `${u}/degC${j > 1 ? `^${j}` : ''}`;

/** The temperature model of one sensor (analysis/calibration/temperature.py): the bias term
 *  sum_j c_j (T - T_ref)^j per axis, with its σ, and the lookup table of the seed's Sec. 3.1.5. */
function temperatureSection(tm, sensor) {
  const si = SI[sensor];
  const lab = LAB[sensor];
  const poly = tm.polynomial || {};
  const coef = poly.coefficients || [];
  const sig = (tm.sigma || {}).coefficients || [];
  const degree = poly.degree || (coef[0] ? coef[0].length : 0);
  const lut = tm.lut || {};
  const use = tm.use || 'polynomial';
  const range = tm.range_c || [];
  const facts = [
    ['reference temperature', isNum(tm.reference_c) ? `${num(tm.reference_c)} °C` : '—'],
    ['calibrated range', isNum(range[0]) && isNum(range[1]) ? `${num(range[0])} … ${num(range[1])} °C` : '—'],
    ['applied as', use === 'lut' ? `the lookup table (linear between rows, ${lut.outside_range || 'held at the end values'} outside)`
      : `the polynomial of degree ${degree}, zero at the reference temperature`],
    ['from', [isNum(tm.rests) ? `${tm.rests} rests` : null, isNum(tm.blocks) ? `${count(tm.blocks)} blocks` : null].filter(Boolean).join(', ') || '—'],
  ];
  const parts = [h('h3', {}, 'Temperature model'),
    h('dl', { class: 'kv small' }, facts.map(([k, v]) => [h('dt', {}, k), h('dd', {}, v)])),
    degree ? h('p', { class: 'small muted' }, `bias term added to the measurement, per axis: ${
      Array.from({ length: degree }, (_, k) => `${degree > 1 ? `c${sub(k + 1)}` : 'c'} (T − T_ref)${k ? sup(k + 1) : ''}`).join(' + ')}, T in °C`) : null];
  if (degree) {
    const heads = ['axis'];
    for (let j = 1; j <= degree; j += 1) {
      const u = (poly.units || [])[j - 1] || perDeg(si, j);
      heads.push(`${degree > 1 ? `c${sub(j)}` : 'coefficient'} ± σ (${unit(u)})`);
      heads.push(`(${unit(perDeg(lab.unit, j))})`);
    }
    if (tm.residual_rms) heads.push(`fit residual (${unit(si)})`);
    const rows = AX.map((ax, i) => {
      const cells = [h('span', { class: `axis-${ax}` }, ax)];
      for (let j = 0; j < degree; j += 1) {
        const v = (coef[i] || [])[j], sv = (sig[i] || [])[j];
        cells.push({ cell: pm(v, sv), class: 'num' }, { cell: pm(v, sv, lab.factor), class: 'num' });
      }
      if (tm.residual_rms) cells.push({ cell: num(tm.residual_rms[i]), class: 'num' });
      return cells;
    });
    parts.push(h('div', { class: 'temperature-coefficients' },
      table(heads, rows, { caption: `Temperature coefficients${use === 'polynomial' ? ' (applied)' : ''}` })));
  }
  const tt = lut.temperature_c || [];
  if (tt.length) {
    const lu = lut.units || si;
    const rows = tt.map((t, k) => [{ cell: num(t), class: 'num' },
      ...AX.map((_, i) => ({ cell: num(((lut.offset || [])[k] || [])[i]), class: 'num' })),
      ...AX.map((_, i) => ({ cell: num(((lut.offset || [])[k] || [])[i] * lab.factor), class: 'num' }))]);
    parts.push(h('div', { class: 'temperature-lut' }, table(
      ['T (°C)', ...AX.map((ax) => h('span', { class: `axis-${ax}` }, `${ax} (${unit(lu)})`)), ...AX.map((ax) => h('span', { class: `axis-${ax}` }, `${ax} (${unit(lab.unit)})`))],
      rows, { caption: `Lookup table: bias offset against temperature, ${tt.length} rows${isNum(lut.step_c) ? ` in ${num(lut.step_c)} °C bins` : ''}${use === 'lut' ? ' (applied)' : ''}` })));
  }
  return h('div', { class: 'temperature-model', dataset: { sensor } }, parts);
}

const SUB = '₀₁₂₃₄₅₆₇₈₉';
const SUP = '⁰¹²³⁴⁵⁶⁷⁸⁹';
const sub = (j) => String(j).split('').map((c) => SUB[Number(c)]).join('');
const sup = (j) => String(j).split('').map((c) => SUP[Number(c)]).join('');

async function residualPlot(el, fit) {
  const rr = fit.residual_rms || {};
  const acc = rr.accel_per_pose || [];
  const gyr = rr.gyro_per_pose || [];
  if (!acc.length && !gyr.length) return;
  const P = await plotly();
  const poses = acc.map((_, i) => i);
  await P.react(el, [
    { type: 'bar', x: poses, y: acc.map((v) => (v * 1e3) / G0), name: 'accel residual (mg)', marker: { color: AXIS.z }, offsetgroup: 'a', meta: { kind: 'accel_residual' } },
    { type: 'bar', x: poses, y: gyr.map((v) => v * DEG_H), name: 'gyro residual at rest (deg/h)', marker: { color: '#8c6bb1' }, yaxis: 'y2', offsetgroup: 'g', meta: { kind: 'gyro_residual' } },
  ], {
    barmode: 'group', height: 340, margin: { l: 60, r: 60, t: 36, b: 44 },
    title: { text: 'RMS residual per pose', font: { size: 15 }, x: 0.01, xanchor: 'left' },
    xaxis: { title: { text: 'pose' }, dtick: 1 },
    yaxis: { title: { text: 'accel (mg)' } }, yaxis2: { title: { text: 'gyro (deg/h)' }, overlaying: 'y', side: 'right' },
    legend: { orientation: 'h', y: -0.2 }, font: { family: 'system-ui, sans-serif' },
  }, CONFIG);
}

/** x, y, z: each component unbroken, the line free to break between them. */
const vec = (vs, f) => h('span', { class: 'vec' }, vs.map((v, i) => [i ? ', ' : '', h('span', { class: 'nowrap' }, f(v))]));

function poseTable(fit) {
  const ivs = fit.static_intervals || [];
  const rows = ivs.map((iv) => [
    { cell: String(iv.pose), class: 'num' },
    { cell: `${num(iv.start_s)} … ${num(iv.end_s)}`, class: 'num' },
    { cell: count(iv.samples), class: 'num r' },
    iv.listed_pose ? { cell: vec(iv.listed_pose, (v) => num(Math.abs(v) < 1e-9 ? 0 : v, 2)), class: 'num wrap' } : '—',
    iv.accel_mean ? { cell: vec(iv.accel_mean, (v) => num(v)), class: 'num wrap' } : '—',
    { cell: [`${num((iv.accel_residual * 1e3) / G0)} mg`, h('br'), h('span', { class: 'small muted' }, qty(iv.accel_residual, 'm/s^2'))], class: 'num' },
    { cell: `${num(iv.gyro_residual * DEG_H)} deg/h`, class: 'num' },
  ]);
  return h('div', { id: 'pose-residuals' }, table(['pose', 'rest (s)', 'samples', 'listed pose (g)', 'mean specific force (m/s²)', 'accel residual', 'gyro residual'], rows,
    { caption: 'Residuals per pose (RMS over each rest)' }));
}

export function renderCalibration(box, doc, name) {
  if (!doc || typeof doc !== 'object' || doc.schema !== 'imunoise.calibration/1') {
    throw new Error(`${name}: not an imunoise calibration (schema ${doc && doc.schema ? `'${doc.schema}'` : 'missing'}; expected imunoise.calibration/1)`);
  }
  const fit = doc.fit || {};
  const rr = fit.residual_rms || {};
  const plotEl = h('div', { class: 'plot', id: 'plot-residuals', style: { minHeight: '340px' } });
  replace(box,
    h('h2', {}, `Calibration ${name}`),
    h('dl', { class: 'kv', id: 'cal-summary' },
      h('dt', {}, 'model'), h('dd', {}, doc.model || '—'),
      h('dt', {}, 'poses'), h('dd', {}, `${fit.poses ?? '—'} rests, ${fit.distinct_poses ?? '—'} distinct directions${fit.motions ? `, ${fit.motions.length} motions` : ''}`),
      h('dt', {}, 'residual RMS'), h('dd', {}, [
        typeof rr.accel === 'number' ? `accel ${qty(rr.accel, 'm/s^2')} (${num((rr.accel * 1e3) / G0)} mg)` : null,
        typeof rr.gyro_rest === 'number' ? `gyro at rest ${num(rr.gyro_rest * DEG_H)} deg/h` : null,
        typeof rr.gyro_rotation === 'number' ? `rotations ${num((rr.gyro_rotation * 180) / Math.PI)} deg` : null,
      ].filter(Boolean).join(' · ') || '—'),
      h('dt', {}, 'source'), h('dd', {}, fit.source || '—'),
      h('dt', {}, 'software'), h('dd', {}, `${doc.software || '—'}${doc.created ? `, ${doc.created}` : ''}`)),
    (fit.notes || []).length ? h('ul', { class: 'checks' }, fit.notes.map((n) => h('li', {}, n))) : null,
    sensorSection(doc, 'accel'),
    sensorSection(doc, 'gyro'),
    h('section', { class: 'section' }, h('h2', {}, 'Residuals per pose'), plotEl, poseTable(fit)));
  return residualPlot(plotEl, fit);
}

export async function render(root) {
  const box = h('div', { id: 'calibration-result' });
  const file = h('input', { type: 'file', id: 'cal-file', accept: '.json,application/json' });
  const listBox = h('div', { id: 'calibration-list' });
  file.addEventListener('change', async () => {
    const f = file.files[0];
    if (!f) return;
    try {
      const doc = JSON.parse(await f.text());
      await renderCalibration(box, doc, f.name);
      root.dataset.calibration = f.name;
    } catch (e) {
      showError(e instanceof SyntaxError ? new Error(`${f.name}: not JSON (${e.message})`) : e, 'calibration');
    }
  });
  replace(root,
    h('h1', {}, 'Calibration results'),
    h('p', { class: 'muted' }, 'Deterministic calibration (bias, scale, misalignment, g-sensitivity, temperature; the seed paper\'s Eq. 11-12) with standard uncertainties, and how well each pose fits.'),
    listBox,
    h('div', { class: 'toolbar' }, h('label', { for: 'cal-file' }, 'Open a CAL.json'), file,
      h('span', { class: 'hint' }, 'written by ', h('code', {}, 'imunoise calibrate fit DATA --json CAL.json'), '; read in this browser only')),
    box);
  // calibrations stored by the service, where the API has them
  try {
    const spec = await fetch('/openapi.json').then((r) => (r.ok ? r.json() : { paths: {} }));
    if (spec.paths && spec.paths['/api/v1/calibrations']) {
      const items = await api('/calibrations');
      replace(listBox, h('h2', {}, 'Stored calibrations'), h('ul', {}, items.map((c) => h('li', {},
        h('button', { type: 'button', class: 'secondary small', onclick: async () => {
          try { await renderCalibration(box, await api(`/calibrations/${c.id}`), c.name || `#${c.id}`); } catch (e) { showError(e, 'calibration'); }
        } }, c.name || `calibration ${c.id}`)))));
    } else {
      replace(listBox, h('p', { class: 'small muted' }, 'This service keeps no calibrations; open a CAL.json to see one.'));
    }
  } catch (e) { notify(`Could not ask the service for calibrations: ${e.message}`, 'info', { timeout: 5000 }); }
}
