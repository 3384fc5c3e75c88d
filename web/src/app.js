// The Regolith ground station: live terrain map, rovers, click-to-plan with a λ comparison,
// snapshots, exports and server metrics, all through the `regolith view` gateway.
import 'ol/ol.css';
import 'uplot/dist/uPlot.min.css';
import './style.css';

import Map from 'ol/Map.js';
import View from 'ol/View.js';
import { Projection } from 'ol/proj.js';
import ScaleLine from 'ol/control/ScaleLine.js';
import { defaults as defaultInteractions } from 'ol/interaction/defaults.js';

import { ApiError, download, getJson, postJson, readLive, setToken, token } from './api.js';
import { LAYERS, TerrainLayer } from './maplayer.js';
import { RouteLayer, RoverLayer } from './overlays.js';
import { MetricsPanel, drawLegend, renderRoutes, renderRovers } from './panels.js';

const $ = (id) => document.getElementById(id);

// What the Playwright test reads: the map version on show and when it arrived.
const status = { mapVersion: 0, mapUpdates: 0, lastMapUpdateMs: 0, liveError: '', rovers: 0, routes: 0 };
window.regolith = status;

let terrain;
let rovers;
let routeLayer;
let metricsPanel;
let started = false;
let live = null;  // AbortController of the live feed
// Whether the feed and the metrics are being followed; a refusal stops them until sign-in.
const following = { live: false, metrics: false };

function showSignIn(reason) {
  $('signin').hidden = false;
  $('signin-reason').textContent = reason;
  $('live-state').textContent = 'signed out';
  $('live-state').className = 'pill bad';
}

$('signin-form').addEventListener('submit', (event) => {
  event.preventDefault();
  setToken($('token').value.trim());
  $('signin').hidden = true;
  boot();
});

function refused(error) {
  if (error instanceof ApiError && (error.status === 401 || error.status === 403)) {
    showSignIn(error.status === 401 ? `The server wants a token (${error.message}).`
      : `This token may not do that (${error.message}).`);
    return true;
  }
  return false;
}

function buildMap(info) {
  const g = info.map.geometry;
  const extent = [g.min_x_m, g.min_y_m, g.min_x_m + g.columns * g.resolution_m,
    g.min_y_m + g.rows * g.resolution_m];
  // Site metres, x east and y north: the map's own frame, which suits any body.
  const projection = new Projection({ code: 'regolith:site', units: 'm', extent });
  terrain = new TerrainLayer(projection);
  terrain.setClasses(info.map.classes);
  rovers = new RoverLayer();
  rovers.classes = info.map.classes.map((c) => c.name);
  routeLayer = new RouteLayer();
  const map = new Map({
    target: 'map',
    layers: [terrain.layer, rovers.layer, routeLayer.layer],
    view: new View({ projection, extent, constrainOnlyCenter: true, maxZoom: 12 }),
    controls: [new ScaleLine({ units: 'metric' })],
    // Clicks pick route ends: two quick ones must not zoom.
    interactions: defaultInteractions({ doubleClickZoom: false }),
  });
  map.getView().fit(extent, { padding: [10, 10, 10, 10] });
  status.view = map.getView();  // for tests and the console
  for (const [key, layer] of Object.entries(LAYERS)) $('layer').add(new Option(layer.title, key));
  $('layer').addEventListener('change', () => {
    terrain.show($('layer').value);
    drawLegend($('legend'), terrain);
  });
  $('opacity').addEventListener('input', () => terrain.layer.setOpacity(Number($('opacity').value)));
  drawLegend($('legend'), terrain);
  setUpCursor(map);
  setUpRoutes(map);
  return map;
}

function setUpCursor(map) {
  let pending = false;
  let last = null;
  map.on('pointermove', (event) => {
    const [x, y] = event.coordinate;
    last = [x, y];
    $('cursor').textContent = `x ${x.toFixed(1)} m, y ${y.toFixed(1)} m`;
    if (pending) return;
    pending = true;
    setTimeout(async () => {  // at most five lookups a second while the pointer moves
      const [qx, qy] = last;
      try {
        const g = await getJson(`/api/geo?x=${qx}&y=${qy}`);
        $('cursor').textContent = `x ${qx.toFixed(1)} m, y ${qy.toFixed(1)} m · ` +
          `${g.latitude_deg.toFixed(6)}°, ${g.longitude_deg.toFixed(6)}° (${g.crs})`;
      } catch (_) { /* keep the metres */ }
      pending = false;
    }, 200);
  });
}

function routeRequest(weights) {
  const base = {
    start: { x_m: state.start[0], y_m: state.start[1] },
    goal: { x_m: state.goal[0], y_m: state.goal[1] },
    cvar_alpha: Number($('cvar').value) || 0,
    novel_cells: $('novel').value,
    time_budget_s: 1,
    snapshot: $('snapshot').value,
  };
  return { base, risk_weights: weights };
}

const state = { picking: false, start: null, goal: null };

async function plan(weights) {
  $('route-result').textContent = `planning ${weights.length} route${weights.length > 1 ? 's' : ''}…`;
  try {
    const answer = await postJson('/api/routes', routeRequest(weights));
    routeLayer.showRoutes(answer.routes, state.start, state.goal);
    renderRoutes($('route-result'), answer.routes, weights);
    status.routes = answer.routes.length;
    status.routeEnds = [state.start, state.goal];
    status.firstWaypoints = answer.routes.map((r) => [r.waypoints[0].x_m, r.waypoints[0].y_m]);
  } catch (error) {
    if (!refused(error)) $('route-result').textContent = error.message;
  }
}

function setUpRoutes(map) {
  $('lambda').addEventListener('input', () => { $('lambda-value').textContent = $('lambda').value; });
  $('pick').addEventListener('click', () => {
    state.picking = true;
    state.start = state.goal = null;
    routeLayer.showEnds(null, null);
    $('pick-hint').textContent = 'click the start';
  });
  map.on('click', (event) => {
    if (!state.picking) return;
    if (!state.start) {
      state.start = event.coordinate;
      $('pick-hint').textContent = 'click the goal';
    } else {
      state.goal = event.coordinate;
      state.picking = false;
      $('pick-hint').textContent = '';
      $('plan').disabled = $('compare').disabled = false;
      plan([Number($('lambda').value)]);
    }
    routeLayer.showEnds(state.start, state.goal);
  });
  $('plan').addEventListener('click', () => plan([Number($('lambda').value)]));
  $('compare').addEventListener('click', () => {
    const weights = $('sweep').value.split(/[ ,;]+/).filter(Boolean).map(Number);
    if (weights.some((w) => !(w >= 0))) {
      $('route-result').textContent = 'λ to compare: numbers ≥ 0, separated by commas';
      return;
    }
    plan(weights);
  });
}

async function refreshSnapshots() {
  try {
    const list = await getJson('/api/snapshots');
    const select = $('snapshot');
    const chosen = select.value;
    select.length = 1;
    for (const s of list.snapshots || []) select.add(new Option(`${s.name} (v${s.map_version})`, s.name));
    select.value = chosen;
  } catch (error) {
    $('snapshot-result').textContent = error.message;  // a server without --data-dir keeps none
  }
}

async function showSnapshot() {
  const name = $('snapshot').value;
  try {
    terrain.showSnapshot(name ? await getJson(`/api/map?snapshot=${encodeURIComponent(name)}`) : null);
    status.showing = name || 'live';
    $('snapshot-result').textContent = name ? `showing snapshot ${name}; plans and exports use it` : '';
  } catch (error) {
    if (!refused(error)) $('snapshot-result').textContent = error.message;
  }
}

function setUpSnapshotsAndExports() {
  $('snapshot').addEventListener('change', showSnapshot);
  $('snapshot').addEventListener('focus', refreshSnapshots);  // others may have saved one
  $('save-snapshot').addEventListener('click', async () => {
    try {
      const saved = await postJson('/api/snapshots', { name: $('snapshot-name').value, overwrite: true });
      $('snapshot-result').textContent = `saved ${saved.name}: version ${saved.map_version}, ${saved.observed_cells} cells`;
      refreshSnapshots();
    } catch (error) {
      if (!refused(error)) $('snapshot-result').textContent = error.message;
    }
  });
  for (const [format, label, suffix] of [['geotiff', 'GeoTIFF', 'tif'], ['cog', 'COG', 'tif'],
    ['png', 'PNG', 'png'], ['octomap', 'OctoMap .ot', 'ot']]) {
    const button = document.createElement('button');
    button.textContent = label;
    button.dataset.format = format;
    button.addEventListener('click', async () => {
      const snapshot = $('snapshot').value;
      try {
        const bytes = await download(`/api/export?format=${format}&snapshot=${encodeURIComponent(snapshot)}`,
          `regolith-${snapshot || 'live'}.${suffix}`);
        $('snapshot-result').textContent = `${label}: ${(bytes / 1024).toFixed(0)} KiB`;
      } catch (error) {
        if (!refused(error)) $('snapshot-result').textContent = error.message;
      }
    });
    $('exports').append(button);
  }
}

// The rover table is text for people: at most twice a second.
let roverTableDue = false;
function scheduleRoverTable() {
  if (roverTableDue) return;
  roverTableDue = true;
  setTimeout(() => {
    roverTableDue = false;
    renderRovers($('rovers'), rovers.rovers, rovers.classes);
  }, 500);
}

async function followLive() {
  if (following.live) return;
  following.live = true;
  for (;;) {
    live = new AbortController();
    try {
      $('live-state').textContent = 'live';
      $('live-state').className = 'pill good';
      await readLive((message) => {
        if (message.type === 'map') {
          terrain.apply(message);
          status.mapVersion = Number(message.map_version);
          status.mapUpdates += 1;
          status.lastMapUpdateMs = Date.now();
          $('map-stats').textContent = `map version ${message.map_version} · ${terrain.observedCells()} cells observed`;
          if (terrain.view === 'count') drawLegend($('legend'), terrain);
        } else if (message.type === 'fleet') {
          rovers.update(message.update);
          status.rovers = rovers.rovers.size;
          scheduleRoverTable();
        } else if (message.type === 'error') {
          status.liveError = message.error.message;
        }
      }, live.signal);
    } catch (error) {
      if (refused(error)) {
        following.live = false;
        return;
      }
      status.liveError = error.message;
    }
    $('live-state').textContent = 'reconnecting';
    $('live-state').className = 'pill bad';
    await new Promise((resolve) => { setTimeout(resolve, 1000); });
  }
}

async function pollMetrics() {
  following.metrics = true;
  try {
    metricsPanel.update(await getJson('/api/metrics'));
  } catch (error) {
    if (refused(error)) {
      following.metrics = false;
      return;
    }
  }
  setTimeout(pollMetrics, 1000);
}

async function boot() {
  let info;
  try {
    info = await getJson('/api/info');
    // Reading the map needs an operator: ask now, so a rover token is told at once.
    await getJson('/api/metrics');
  } catch (error) {
    if (!refused(error)) $('server-line').textContent = `server unreachable: ${error.message}`;
    return;
  }
  $('signin').hidden = true;
  const model = info.model || {};
  // The novelty flag's operating point: the share of the model's validation windows it flags.
  const novelty = model.has_novelty_threshold
    ? ` · novelty flag at ${+(100 * (model.novelty_false_alarm || 0.05)).toFixed(2)} % of validation`
    : '';
  $('server-line').textContent = `regolith ${info.version} · model ${model.name || model.model_id} ` +
    `(${model.architecture}, ${model.uq_method})${novelty} · frame ${info.map.frame_name}`;
  if (started) {  // signed in again after a refusal: follow again what was stopped
    followLive();
    if (!following.metrics) pollMetrics();
    return;
  }
  started = true;
  buildMap(info);
  setUpSnapshotsAndExports();
  metricsPanel = new MetricsPanel($('metrics'), $('metrics-chart'));
  refreshSnapshots();
  followLive();
  pollMetrics();
}

boot();
if (!token()) $('token').value = '';
