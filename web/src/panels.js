// The side panels' contents: legend, rovers, route reports, server metrics.
import uPlot from 'uplot';

import { classColour, niceTicks, ramp } from './colours.js';
import { LAYERS } from './maplayer.js';
import { routeColour } from './overlays.js';

// Rover ids and names come from clients: never trust them as HTML.
const esc = (text) => String(text ?? '').replace(/[&<>"']/g,
  (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
const fmt = (v, digits = 2) => (v === undefined || v === null ? '–' : Number(v).toFixed(digits));

export function drawLegend(canvas, terrain) {
  const context = canvas.getContext('2d');
  context.clearRect(0, 0, canvas.width, canvas.height);
  context.font = '12px sans-serif';
  context.fillStyle = '#111';
  if (terrain.view === 'class') {
    let x = 4;
    terrain.classes.forEach((name, i) => {
      context.fillStyle = `rgb(${classColour(i).join(',')})`;
      context.fillRect(x, 6, 18, 18);
      context.fillStyle = '#111';
      context.fillText(name, x + 22, 20);
      x += 30 + context.measureText(name).width;
    });
    const gradient = context.createLinearGradient(4, 0, 204, 0);
    gradient.addColorStop(0, 'rgba(80,80,80,1)');
    gradient.addColorStop(1, 'rgba(80,80,80,0.4)');
    context.fillStyle = gradient;
    context.fillRect(4, 32, 200, 10);
    context.fillStyle = '#111';
    context.fillText('certain', 4, 54);
    context.fillText('entropy → fades to 40 %', 80, 54);
    return;
  }
  const [lo, hi] = terrain.range();
  for (let x = 0; x < 280; ++x) {
    context.fillStyle = `rgb(${ramp(x / 279).join(',')})`;
    context.fillRect(8 + x, 6, 1, 18);
  }
  context.fillStyle = '#111';
  for (const t of niceTicks(hi - lo)) {
    const x = 8 + (279 * t) / (hi - lo || 1);
    context.fillRect(x, 24, 1, 5);
    const label = String(Number((lo + t).toPrecision(3)));
    context.fillText(label, Math.min(x - 3, 280 - context.measureText(label).width), 42);
  }
  const unit = LAYERS[terrain.view].unit;
  context.fillText(`${LAYERS[terrain.view].title}${unit ? ` [${unit}]` : ''}`, 8, 55);
}

export function renderRovers(element, rovers, classes) {
  if (rovers.size === 0) {
    element.textContent = 'none yet';
    return;
  }
  const rows = [...rovers.values()].sort((a, b) => a.rover_id.localeCompare(b.rover_id)).map((r) => {
    const e = r.latest || {};
    const probabilities = (e.class_probabilities || [])
      .map((p, i) => `${esc(classes[i] || i)} ${fmt(p)}`).join(', ');
    const state = e.idle ? 'idle' : esc(e.predicted_class_name || '–');
    return `<tr data-rover="${esc(r.rover_id)}"><td>${esc(r.rover_id)}${r.streaming ? ' ●' : ''}</td>
      <td>${state}${e.novel ? ' <b>novel</b>' : ''}</td><td>${probabilities}</td>
      <td>${fmt(e.predictive_entropy_nats)}</td><td>${fmt(e.mutual_information_nats, 3)}</td>
      <td>${esc(e.model_id)}</td></tr>`;
  });
  element.innerHTML = `<table class="rovers"><tr><th>rover</th><th>class</th><th>probabilities</th>
    <th>H [nats]</th><th>MI [nats]</th><th>model</th></tr>${rows.join('')}</table>`;
}

export function renderRoutes(element, routes, weights) {
  const rows = routes.map((route, i) => {
    const r = route.report;
    return `<tr class="route-row"><td><span class="swatch" style="background:${routeColour(i)}"></span>${fmt(weights[i], 1)}</td>
      <td>${fmt(r.length_m, 1)}</td><td>${fmt(r.cost, 1)}</td><td>${fmt(r.ratio_to_grid_optimum, 3)}</td>
      <td>${fmt(r.max_uncertainty)}</td><td>${fmt(r.mean_uncertainty)}</td>
      <td>${fmt(100 * r.unknown_fraction, 0)} %</td><td>${r.exact ? '' : 'near goal'}</td></tr>`;
  });
  element.innerHTML = `<table class="routes"><tr><th>λ</th><th>length [m]</th><th>cost</th>
    <th>÷ grid optimum</th><th>max unc.</th><th>mean unc.</th><th>unknown</th><th></th></tr>${rows.join('')}</table>`;
}

// Server metrics as a table and a rolling chart of windows/s and p99 latency.
export class MetricsPanel {
  constructor(table, chartElement) {
    this.table = table;
    this.data = [[], [], []];
    this.chart = new uPlot({
      width: 300, height: 140,
      series: [{}, { label: 'windows/s', stroke: '#1f77b4', scale: 'rate' },
        { label: 'p99 [ms]', stroke: '#d62728', scale: 'ms' }],
      axes: [{ space: 60 }, { scale: 'rate', size: 40 }, { scale: 'ms', side: 1, size: 40 }],
      scales: { x: { time: true } },
    }, this.data, chartElement);
  }

  update(m) {
    const rows = [['streams', `${m.active_streams} open, ${m.streams_total} in all`],
      ['windows/s', fmt(m.windows_per_s, 1)], ['latency p50 / p99', `${fmt(m.latency_p50_ms, 1)} / ${fmt(m.latency_p99_ms, 1)} ms`],
      ['queue', `${m.inference_queue_depth} / ${m.inference_queue_capacity}`],
      ['map', `version ${m.map_version}, ${m.observed_cells} cells`], ['plans / exports', `${m.plans_total} / ${m.exports_total}`]];
    this.table.innerHTML = rows.map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`).join('');
    const now = Date.now() / 1000;
    this.data[0].push(now);
    this.data[1].push(m.windows_per_s);
    this.data[2].push(m.latency_p99_ms);
    if (this.data[0].length > 300) this.data.forEach((s) => s.shift());
    this.chart.setData(this.data);
  }
}
