// Colour maps for the map layers, the same as the exports': classes get fixed, saturated colours
// faded towards transparent as the cell's entropy rises; continuous layers use the exports'
// perceptually ordered ramp (viridis stops, mapping/src/GdalSupport.h).

// The exports' palette (mapping/src/Export.cpp, classColour), by class index, so the page and
// the PNG / OctoMap files agree.
const PALETTE = [[96, 104, 128], [232, 160, 32], [60, 140, 60], [70, 110, 200], [180, 60, 60],
  [150, 90, 170], [60, 170, 170], [230, 230, 80]];

export function classColour(index) {
  return PALETTE[((index % PALETTE.length) + PALETTE.length) % PALETTE.length];
}

const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];

export function ramp(t) {
  const x = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const f = x - i;
  return VIRIDIS[i].map((c, k) => Math.round(c + f * (VIRIDIS[i + 1][k] - c)));
}

// Rounded ticks for a colour bar: 0, a nice step, ..., up to max.
export function niceTicks(max, count = 4) {
  if (!(max > 0)) return [0];
  const raw = max / count;
  const magnitude = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * magnitude).find((s) => s >= raw);
  const ticks = [];
  for (let v = 0; v <= max + 1e-9; v += step) ticks.push(Number(v.toPrecision(6)));
  return ticks;
}
