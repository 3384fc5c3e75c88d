// Colour maps for the map layers. Classes get fixed, saturated colours (the PNG exports' own for
// rock and sand) faded towards transparent as the cell's entropy rises; continuous layers use a
// perceptually ordered ramp (viridis stops).

const CLASS_COLOURS = {
  rock: [96, 104, 128],
  sand: [232, 160, 32],
  gravel: [150, 90, 60],
};
const SPARE = [[46, 134, 193], [39, 174, 96], [192, 57, 43], [142, 68, 173], [22, 160, 133],
  [211, 84, 0], [127, 140, 141], [241, 196, 15]];

export function classColour(name, index) {
  return CLASS_COLOURS[name.toLowerCase()] || SPARE[index % SPARE.length];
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
