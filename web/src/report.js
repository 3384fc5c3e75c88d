// Charts of the HTML reports (`regolith eval --report`, `regolith tune-report`). The report
// inlines this bundle and a JSON list of chart specs (<script id="regolith-charts">); each spec
// names the <canvas data-chart="ID"> it draws into. Chart.js does the drawing: rounded ticks,
// readable sizes, legends outside the data, category axes for categorical values.
import { Chart, registerables } from 'chart.js';

Chart.register(...registerables);
Chart.defaults.font.size = 13;
Chart.defaults.maintainAspectRatio = false;

const COLOURS = ['#3b7dd8', '#d8453b', '#2a9d5c', '#e39b2d', '#8a4fc9', '#555555', '#17becf', '#bcbd22'];
const colour = (i) => COLOURS[i % COLOURS.length];
const axisTitle = (text) => ({ display: Boolean(text), text });

// Accuracy per confidence bin as bars at their bin's place, the diagonal, and the number of
// windows in each bin on a second axis; the ECE in the title.
function reliability(spec) {
  const bins = spec.bins.filter((b) => b.count > 0);
  return {
    type: 'bar',
    data: {
      datasets: [
        { type: 'bar', label: 'accuracy in the bin', data: bins.map((b) => ({ x: (b.lo + b.hi) / 2, y: b.accuracy })),
          backgroundColor: 'rgba(59,125,216,0.75)', barPercentage: 1, categoryPercentage: 1, yAxisID: 'y',
          grouped: false, order: 2 },
        { type: 'line', label: 'perfect calibration', data: [{ x: spec.x_min, y: spec.x_min }, { x: 1, y: 1 }],
          borderColor: '#888', borderDash: [5, 4], pointRadius: 0, yAxisID: 'y', order: 1 },
        { type: 'line', label: 'windows in the bin', data: bins.map((b) => ({ x: (b.lo + b.hi) / 2, y: b.count })),
          borderColor: '#e39b2d', backgroundColor: '#e39b2d', showLine: false, pointRadius: 4, yAxisID: 'count', order: 0 },
      ],
    },
    options: {
      scales: {
        x: { type: 'linear', min: spec.x_min, max: 1, title: axisTitle('confidence (top-label probability)') },
        y: { min: 0, max: 1, title: axisTitle('accuracy') },
        count: { position: 'right', beginAtZero: true, grid: { drawOnChartArea: false }, title: axisTitle('windows') },
      },
    },
  };
}

function lines(spec) {
  return {
    type: 'line',
    data: {
      datasets: spec.series.map((s, i) => ({
        label: s.label, data: s.points.map(([x, y]) => ({ x, y })), borderColor: colour(i),
        backgroundColor: colour(i), borderDash: s.dashed ? [6, 4] : [], pointRadius: s.points.length > 60 ? 0 : 2,
        stepped: s.stepped ? 'after' : false, spanGaps: true,
      })),
    },
    options: {
      scales: {
        x: { type: spec.x_log ? 'logarithmic' : 'linear', min: spec.x_min, max: spec.x_max, title: axisTitle(spec.x_label) },
        y: { min: spec.y_min, max: spec.y_max, title: axisTitle(spec.y_label) },
      },
    },
  };
}

// Grouped bars over named bins or categories (histograms, means per group).
function bars(spec) {
  return {
    type: 'bar',
    data: {
      labels: spec.categories,
      datasets: spec.series.map((s, i) => ({ label: s.label, data: s.values, backgroundColor: colour(i) })),
    },
    options: {
      scales: { x: { title: axisTitle(spec.x_label) }, y: { beginAtZero: true, title: axisTitle(spec.y_label) } },
      plugins: { tooltip: { callbacks: { afterLabel: (c) => (spec.series[c.datasetIndex].notes || [])[c.dataIndex] || '' } } },
    },
  };
}

// Points, one dataset per series; a categorical x axis when the spec names categories.
function scatter(spec) {
  const categorical = Array.isArray(spec.x_categories);
  return {
    type: 'scatter',
    data: {
      labels: categorical ? spec.x_categories : undefined,
      datasets: spec.series.map((s, i) => ({
        label: s.label, data: s.points.map((p) => ({ x: p.x, y: p.y, note: p.note })),
        backgroundColor: colour(i), pointRadius: 5,
      })),
    },
    options: {
      scales: {
        x: categorical ? { type: 'category', labels: spec.x_categories, offset: true, title: axisTitle(spec.x_label) }
          : { type: spec.x_log ? 'logarithmic' : 'linear', min: spec.x_min, max: spec.x_max, title: axisTitle(spec.x_label) },
        y: { min: spec.y_min, max: spec.y_max, title: axisTitle(spec.y_label) },
      },
      plugins: { tooltip: { callbacks: { afterLabel: (c) => c.raw.note || '' } } },
    },
  };
}

const KINDS = { reliability, lines, bars, scatter };

function draw(spec) {
  const canvas = document.querySelector(`canvas[data-chart="${spec.id}"]`);
  if (!canvas) return;
  const config = KINDS[spec.kind](spec);
  config.options.plugins = { ...config.options.plugins,
    title: { display: Boolean(spec.title), text: spec.title, font: { size: 15, weight: 'bold' } },
    legend: { position: 'bottom' } };
  config.options.animation = false;
  window.regolithCharts.push(new Chart(canvas, config));
}

window.regolithCharts = [];
const specs = JSON.parse(document.getElementById('regolith-charts').textContent);
specs.forEach(draw);
