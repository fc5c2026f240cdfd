// Per-point colours of the three colourings, as Float32Array (n*3) RGB in [0, 1]
// for three.js's `color` attribute (loops over typed arrays: JS has no vector ops).

const hex = (h) => [parseInt(h.slice(1, 3), 16) / 255, parseInt(h.slice(3, 5), 16) / 255,
                    parseInt(h.slice(5, 7), 16) / 255];

// matplotlib's tab20 (light and dark pairs split so neighbours in id differ strongly)
const CAMERA_HEX = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b',
  '#e377c2', '#7f7f7f', '#bcbd22', '#17becf', '#aec7e8', '#ffbb78', '#98df8a', '#ff9896',
  '#c5b0d5', '#c49c94', '#f7b6d2', '#c7c7c7', '#dbdb8d', '#9edae5'];
const CAMERA_PALETTE = CAMERA_HEX.map(hex);
// viridis at 5 stops, for height
const RAMP = ['#440154', '#3b528b', '#21918c', '#5ec962', '#fde725'].map(hex);
export const GREY = [0.78, 0.78, 0.78];   // semkp.viz.BACKGROUND: a point with no heat

/** Camera ids (any non-negative integers) -> colours; the legend lists [id, '#rrggbb']. */
export function cameraColors(camera) {
  const ids = Array.from(new Set(camera)).sort((a, b) => a - b);
  const slot = new Map(ids.map((id, k) => [id, k]));
  const out = new Float32Array(camera.length * 3);
  for (let i = 0; i < camera.length; i++) {
    const c = CAMERA_PALETTE[slot.get(camera[i]) % CAMERA_PALETTE.length];
    out[3 * i] = c[0]; out[3 * i + 1] = c[1]; out[3 * i + 2] = c[2];
  }
  const legend = ids.map((id, k) => [id, CAMERA_HEX[k % CAMERA_HEX.length]]);
  return { colors: out, legend };
}

function ramp(t) {
  const x = Math.min(Math.max(t, 0), 1) * (RAMP.length - 1);
  const k = Math.min(Math.floor(x), RAMP.length - 2), f = x - k;
  const a = RAMP[k], b = RAMP[k + 1];
  return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])];
}

/** Height (z, metres) -> viridis between the 1st and 99th percentile of the scan. */
export function heightColors(points) {
  const n = points.length / 3;
  const z = new Float32Array(n);
  for (let i = 0; i < n; i++) z[i] = points[3 * i + 2];
  const sorted = z.slice().sort();
  const lo = sorted[Math.floor(0.01 * (n - 1))], hi = sorted[Math.ceil(0.99 * (n - 1))];
  const out = new Float32Array(n * 3);
  for (let i = 0; i < n; i++) {
    const c = ramp((z[i] - lo) / Math.max(hi - lo, 1e-6));
    out[3 * i] = c[0]; out[3 * i + 1] = c[1]; out[3 * i + 2] = c[2];
  }
  return { colors: out, range: [lo, hi] };
}

/** Heat of keypoint j (uint8 n*m, heat*255) -> grey blended toward that keypoint's
 *  colour by the heat, as semkp.viz.heat_colors paints predict's PLY files. */
export function heatColors(heat, m, j, color) {
  const c = hex(color), n = heat.length / m;
  const out = new Float32Array(n * 3);
  for (let i = 0; i < n; i++) {
    const h = heat[i * m + j] / 255;
    out[3 * i] = GREY[0] + h * (c[0] - GREY[0]);
    out[3 * i + 1] = GREY[1] + h * (c[1] - GREY[1]);
    out[3 * i + 2] = GREY[2] + h * (c[2] - GREY[2]);
  }
  return { colors: out };
}

/** A flat colour for every point (no camera ids in the file). */
export function flatColors(n, rgb = GREY) {
  const out = new Float32Array(n * 3);
  for (let i = 0; i < n; i++) { out[3 * i] = rgb[0]; out[3 * i + 1] = rgb[1]; out[3 * i + 2] = rgb[2]; }
  return { colors: out };
}
