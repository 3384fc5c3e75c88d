// The live terrain map as an OpenLayers image layer. WatchMap sends changed tiles only; each tile
// keeps its layer values and a 1-pixel-per-cell canvas of the layer on show, and the layer draws
// the tiles in view onto the map's canvas (nearest-neighbour, so cells stay crisp).
import ImageLayer from 'ol/layer/Image.js';
import ImageCanvasSource from 'ol/source/ImageCanvas.js';

import { decodeFloats } from './api.js';
import { classColour, ramp } from './colours.js';

// What the page can show, and how each layer's values map to colour.
export const LAYERS = {
  class: { title: 'class (fades with entropy)', band: 'argmax_class' },
  cost: { title: 'expected cost', band: 'cost', unit: 'per m' },
  entropy: { title: 'entropy', band: 'entropy', unit: 'nats' },
  epistemic: { title: 'epistemic share (prior evidence)', band: 'epistemic', max: 1 },
  count: { title: 'observation count', band: 'observation_count' },
  novelty: { title: 'novelty (share flagged novel)', band: 'novelty', max: 1 },
};

export class TerrainLayer {
  constructor(projection) {
    this.live = new Map();  // "row/column" -> { geometry, values: { band: Float32Array }, canvas }
    this.snapshot = null;   // a saved snapshot on show instead of the live map (same shape)
    this.view = 'class';
    this.classes = [];       // names, in the server's order
    this.maxCost = 1;
    this.maxCount = 1;
    this.source = new ImageCanvasSource({
      projection,
      ratio: 1,
      canvasFunction: (extent, resolution, pixelRatio, size) =>
        this.draw(extent, resolution, pixelRatio, size),
    });
    this.layer = new ImageLayer({ source: this.source, opacity: 0.9 });
  }

  setClasses(classes) {
    this.classes = classes.map((c) => c.name);
    this.maxCost = Math.max(1e-6, ...classes.map((c) => c.cost));
  }

  // Range of the continuous layer on show, for the legend.
  range(view = this.view) {
    if (view === 'cost') return [0, this.maxCost];
    if (view === 'entropy') return [0, Math.log(Math.max(2, this.classes.length))];
    if (view === 'count') return [0, this.maxCount];
    return [0, LAYERS[view].max ?? 1];
  }

  get tiles() { return this.snapshot || this.live; }

  static decode(tiles, into) {
    for (const tile of tiles) {
      const values = {};
      for (const [band, packed] of Object.entries(tile.layers)) values[band] = decodeFloats(packed);
      into.set(`${tile.row}/${tile.column}`, { geometry: tile.geometry, values, canvas: null });
    }
    return into;
  }

  noteCounts(tiles) {
    for (const tile of tiles.values())
      for (const c of tile.values.observation_count || []) if (c > this.maxCount) this.maxCount = c;
  }

  // A saved snapshot's whole map (one MapUpdate-shaped answer) instead of the live map; null:
  // back to the live map, which kept following the feed meanwhile.
  showSnapshot(update) {
    this.snapshot = update ? TerrainLayer.decode(update.tiles, new Map()) : null;
    this.noteCounts(this.tiles);
    this.show(this.view);
  }

  // One MapUpdate from the live feed.
  apply(update) {
    // A fresh watch (after a reconnect) starts from every tile again: drop what it replaces.
    // Its first update may come in parts (`more`); only the first part starts afresh.
    if (update.reset || (update.initial && !this.inParts)) this.live.clear();
    this.inParts = update.more;
    const changed = TerrainLayer.decode(update.tiles, new Map());
    for (const [key, tile] of changed) this.live.set(key, tile);
    this.noteCounts(changed);
    if (this.snapshot) return;  // the live map is not on show
    // A new count maximum re-scales every tile; otherwise only the changed ones repaint.
    for (const tile of this.tiles.values()) if (!tile.canvas || this.view === 'count') this.paint(tile);
    this.redraw();
  }

  // One map render per animation frame however many updates arrive in it.
  redraw() {
    if (this.redrawPending) return;
    this.redrawPending = true;
    requestAnimationFrame(() => {
      this.redrawPending = false;
      this.source.changed();
    });
  }

  show(view) {
    this.view = view;
    for (const tile of this.tiles.values()) this.paint(tile);
    this.redraw();
  }

  observedCells() {
    let n = 0;
    for (const t of this.tiles.values()) for (const c of t.values.observation_count || []) if (c > 0) ++n;
    return n;
  }

  paint(tile) {
    const { columns, rows } = tile.geometry;
    if (!tile.canvas) {
      tile.canvas = document.createElement('canvas');
      tile.canvas.width = columns;
      tile.canvas.height = rows;
    }
    const context = tile.canvas.getContext('2d');
    const image = context.createImageData(columns, rows);
    const band = tile.values[LAYERS[this.view].band];
    const entropy = tile.values.entropy;
    const count = tile.values.observation_count;
    const [lo, hi] = this.range();
    const maxEntropy = Math.log(Math.max(2, this.classes.length));
    for (let i = 0; i < columns * rows; ++i) {
      const v = band ? band[i] : NaN;
      if (!(count && count[i] > 0) || Number.isNaN(v)) continue;  // never observed: see-through
      let rgb;
      let alpha = 255;
      if (this.view === 'class') {
        rgb = classColour(v);
        // Certain cells are opaque; at full entropy they keep 40 %, as the PNG previews do.
        alpha = Math.round(255 * (1 - 0.6 * Math.min(1, entropy[i] / maxEntropy)));
      } else {
        rgb = ramp((v - lo) / (hi - lo || 1));
      }
      image.data.set([rgb[0], rgb[1], rgb[2], alpha], 4 * i);
    }
    context.putImageData(image, 0, 0);
  }

  draw(extent, resolution, pixelRatio, size) {
    const canvas = document.createElement('canvas');
    canvas.width = size[0];
    canvas.height = size[1];
    const context = canvas.getContext('2d');
    context.imageSmoothingEnabled = false;
    const scale = pixelRatio / resolution;
    for (const tile of this.tiles.values()) {
      const g = tile.geometry;
      const x = (g.min_x_m - extent[0]) * scale;
      const y = (extent[3] - (g.min_y_m + g.rows * g.resolution_m)) * scale;
      const w = g.columns * g.resolution_m * scale;
      const h = g.rows * g.resolution_m * scale;
      if (x > size[0] || y > size[1] || x + w < 0 || y + h < 0) continue;
      context.drawImage(tile.canvas, x, y, w, h);
    }
    return canvas;
  }
}
