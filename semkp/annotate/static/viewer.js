// The 3-D view: one point cloud (three.js Points), orbit / pan / zoom (OrbitControls),
// and the keypoint markers and labels as HTML over the canvas (constant size, crisp
// text, always visible: a keypoint hidden behind the body must still be seen).
//
// Coordinates are the rig frame in metres (x lateral, y along the animal, z up), so
// the camera's up is +z. Rendering is on demand (a change, not every frame).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const FOV = 40;                 // degrees, vertical
const POINT_SIZE = 2.5;         // CSS px
const PICK_RADIUS = 8;          // CSS px around the cursor where a click finds points
const FRONT_BAND = 0.03;        // m behind the nearest such point still counted as "in front"
const MARKER_RADIUS = 10;       // CSS px: a press this close to a marker drags it

export class Viewer {
  constructor(box, overlay) {
    this.box = box;
    this.overlay = overlay;
    this.renderer = new THREE.WebGLRenderer({ antialias: false });
    this.renderer.setPixelRatio(window.devicePixelRatio);
    box.appendChild(this.renderer.domElement);
    this.canvas = this.renderer.domElement;
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x1d2025);
    this.camera = new THREE.PerspectiveCamera(FOV, 1, 0.01, 200);
    this.camera.up.set(0, 0, 1);
    this.controls = new OrbitControls(this.camera, this.canvas);
    this.controls.addEventListener('change', () => this.requestRender());
    this.points = null;         // Float32Array (n*3) of the shown cloud
    this.cloud = null;          // THREE.Points
    this.centre = new THREE.Vector3();
    this.radius = 1;
    this.markers = [];          // [{pos, color, label, kind: 'placed'|'predicted', chosen}]
    this.nodes = [];            // their DOM nodes, reused
    this.pending = false;
    this.afterRender = [];
    new ResizeObserver(() => this.resize()).observe(box);
    this.resize();
  }

  resize() {
    const w = Math.max(this.box.clientWidth, 1), h = Math.max(this.box.clientHeight, 1);
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.requestRender();
  }

  /** Show a new cloud: points Float32Array (n*3) metres, colors Float32Array (n*3). */
  setCloud(points, colors) {
    this.clear();
    const geometry = new THREE.BufferGeometry();
    geometry.setAttribute('position', new THREE.BufferAttribute(points, 3));
    geometry.setAttribute('color', new THREE.BufferAttribute(colors, 3));
    geometry.computeBoundingSphere();
    const material = new THREE.PointsMaterial({ size: POINT_SIZE, sizeAttenuation: false,
                                                vertexColors: true });
    this.cloud = new THREE.Points(geometry, material);
    this.scene.add(this.cloud);
    this.points = points;
    this.centre.copy(geometry.boundingSphere.center);
    this.radius = Math.max(geometry.boundingSphere.radius, 0.05);
    this.view('reset');
  }

  /** Show nothing (a scan whose cloud cannot be read). */
  clear() {
    if (this.cloud) {
      this.scene.remove(this.cloud);
      this.cloud.geometry.dispose();
      this.cloud.material.dispose();
    }
    this.cloud = null;
    this.points = null;
    this.setMarkers([]);
  }

  setColors(colors) {
    if (!this.cloud) return;
    this.cloud.geometry.setAttribute('color', new THREE.BufferAttribute(colors, 3));
    this.requestRender();
  }

  /** Preset views around the cloud's centre: side (from -x), top (from +z), front
   *  (from -y, the head's end), reset (oblique, from the side, front and above). */
  view(name) {
    const dirs = { side: [-1, 0, 0], top: [0, -0.002, 1], front: [0, -1, 0],
                   reset: [-0.8, -0.45, 0.45] };
    const d = new THREE.Vector3(...(dirs[name] || dirs.reset)).normalize();
    // the bounding sphere is loose around an elongated animal (and its stray points):
    // closer than the distance that fits the whole sphere, the body fills the view
    const dist = 0.8 * this.radius / Math.sin(THREE.MathUtils.degToRad(FOV / 2));
    this.camera.position.copy(this.centre).addScaledVector(d, dist);
    this.camera.near = dist / 100;
    this.camera.far = dist * 10;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(this.centre);
    this.controls.update();
    this.requestRender();
  }

  setMarkers(markers) {
    this.markers = markers;
    this.requestRender();
  }

  requestRender() {
    if (this.pending) return;
    this.pending = true;
    requestAnimationFrame(() => this.render());
  }

  /** Draw now; callbacks queued with onNextRender run once the frame is drawn. */
  render() {
    this.pending = false;
    this.renderer.render(this.scene, this.camera);
    this.drawOverlay();
    const done = this.afterRender;
    this.afterRender = [];
    done.forEach((f) => f());
  }

  onNextRender(f) { this.afterRender.push(f); this.requestRender(); }

  drawOverlay() {
    while (this.nodes.length < this.markers.length) {
      const node = document.createElement('div');
      node.innerHTML = '<span class="dot"></span><span class="text"></span>';
      this.overlay.appendChild(node);
      this.nodes.push(node);
    }
    this.nodes.forEach((node, k) => {
      const m = this.markers[k];
      const s = m && m.pos ? this.project(m.pos[0], m.pos[1], m.pos[2]) : null;
      if (!s || s.depth <= 0) { node.style.display = 'none'; return; }
      node.style.display = '';
      node.className = `marker ${m.kind}${m.chosen ? ' chosen' : ''}`;
      node.style.transform = `translate(${s.x}px, ${s.y}px)`;
      node.style.setProperty('--c', m.color);
      node.querySelector('.text').textContent = m.label || '';
    });
  }

  /** World point -> {x, y} CSS px from the canvas's top-left, depth (m, along the view). */
  project(x, y, z) {
    const v = new THREE.Vector3(x, y, z).applyMatrix4(this.camera.matrixWorldInverse);
    const depth = -v.z;
    v.applyMatrix4(this.camera.projectionMatrix);
    return { x: (v.x + 1) / 2 * this.canvas.clientWidth,
             y: (1 - v.y) / 2 * this.canvas.clientHeight, depth };
  }

  /** Index of the cloud point under the cursor (client coordinates), or -1: among the
   *  points drawn within PICK_RADIUS px, those within FRONT_BAND of the nearest one's
   *  depth are the visible surface; of those, the one closest to the cursor. */
  pick(clientX, clientY) {
    const P = this.points;
    if (!P) return -1;
    const rect = this.canvas.getBoundingClientRect();
    const px = clientX - rect.left, py = clientY - rect.top;
    const W = this.canvas.clientWidth, H = this.canvas.clientHeight;
    const e = new THREE.Matrix4()
      .multiplyMatrices(this.camera.projectionMatrix, this.camera.matrixWorldInverse).elements;
    const r2 = PICK_RADIUS * PICK_RADIUS;
    const near = [], d2s = [], depths = [];
    let front = Infinity;
    for (let i = 0, n = P.length / 3; i < n; i++) {
      const x = P[3 * i], y = P[3 * i + 1], z = P[3 * i + 2];
      const w = e[3] * x + e[7] * y + e[11] * z + e[15];   // = depth for a perspective camera
      if (w <= 0) continue;
      const sx = ((e[0] * x + e[4] * y + e[8] * z + e[12]) / w + 1) / 2 * W;
      const sy = (1 - (e[1] * x + e[5] * y + e[9] * z + e[13]) / w) / 2 * H;
      const d2 = (sx - px) * (sx - px) + (sy - py) * (sy - py);
      if (d2 > r2) continue;
      near.push(i); d2s.push(d2); depths.push(w);
      if (w < front) front = w;
    }
    let best = -1, bestD2 = Infinity;
    for (let k = 0; k < near.length; k++) {
      if (depths[k] <= front + FRONT_BAND && d2s[k] < bestD2) { best = near[k]; bestD2 = d2s[k]; }
    }
    return best;
  }

  /** Index (into the markers given) of the placed marker under the cursor, or -1. */
  markerAt(clientX, clientY) {
    const rect = this.canvas.getBoundingClientRect();
    let best = -1, bestD = MARKER_RADIUS;
    this.markers.forEach((m, k) => {
      if (m.kind !== 'placed' || !m.pos) return;
      const s = this.project(m.pos[0], m.pos[1], m.pos[2]);
      const d = Math.hypot(s.x - (clientX - rect.left), s.y - (clientY - rect.top));
      if (s.depth > 0 && d <= bestD) { best = k; bestD = d; }
    });
    return best;
  }

  /** Client coordinates and depth of every cloud point, as three arrays (the browser
   *  test finds a point drawn in front of the others, then clicks there). */
  projectAll() {
    const P = this.points, n = P.length / 3, rect = this.canvas.getBoundingClientRect();
    const x = new Array(n), y = new Array(n), depth = new Array(n);
    for (let i = 0; i < n; i++) {
      const s = this.project(P[3 * i], P[3 * i + 1], P[3 * i + 2]);
      x[i] = rect.left + s.x; y[i] = rect.top + s.y; depth[i] = s.depth;
    }
    return { x, y, depth };
  }
}
