// The HTTP API of semkp/annotate/server.py, and its two binary formats
// (semkp/annotate/folder.py: little-endian, a 16-byte header, then the arrays).

/** An error the server explained: `message` is its one line. */
export class ApiError extends Error {
  constructor(status, message) { super(message); this.status = status; }
}

async function request(url, options = {}) {
  const res = await fetch(url, options);
  if (!res.ok) {
    let message = `${res.status} ${res.statusText}`;
    try { message = (await res.json()).error || message; } catch (e) { /* not JSON */ }
    throw new ApiError(res.status, message);
  }
  return res;
}

const scanUrl = (name) => `/api/scans/${encodeURIComponent(name)}`;

export const getInfo = async () => (await request('/api/info')).json();
export const listScans = async (sort) =>
  (await request(`/api/scans?sort=${encodeURIComponent(sort)}`)).json();
export const getScan = async (name) => (await request(scanUrl(name))).json();
export const getPrediction = async (name) => (await request(`${scanUrl(name)}/prediction`)).json();

/** Save the m keypoints ([x, y, z] metres each) over the CSV version the page opened. */
export async function saveAnnotation(name, keypoints, baseVersion, force = false) {
  const body = JSON.stringify({ keypoints, base_version: baseVersion, force });
  const res = await request(`${scanUrl(name)}/annotation`, {
    method: 'PUT', headers: { 'Content-Type': 'application/json' }, body });
  return res.json();
}

function header(buffer, magic) {
  const bytes = new Uint8Array(buffer, 0, 4);
  const got = String.fromCharCode(...bytes);
  if (got !== magic) throw new ApiError(0, `bad binary answer: expected ${magic}, got ${got}`);
  return new Uint32Array(buffer, 4, 3);
}

/** -> {n, points: Float32Array (n*3) metres, camera: Int32Array (n), hasCamera}. */
export async function getCloud(name) {
  const buffer = await (await request(`${scanUrl(name)}/cloud`)).arrayBuffer();
  const [n, flags] = header(buffer, 'SKPC');
  return { n, hasCamera: (flags & 1) === 1,
           points: new Float32Array(buffer, 16, n * 3),
           camera: new Int32Array(buffer, 16 + n * 12, n) };
}

/** -> {n, m, heat: Uint8Array (n*m) row-major, heat*255}. */
export async function getHeat(name) {
  const buffer = await (await request(`${scanUrl(name)}/heat`)).arrayBuffer();
  const [n, m] = header(buffer, 'SKPH');
  return { n, m, heat: new Uint8Array(buffer, 16, n * m) };
}
