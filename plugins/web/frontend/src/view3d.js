// The 3D preview: the solid (or its components) on the printer's bed inside its build
// volume. Orbit, pan and zoom with the mouse or touch; the camera stays across re-renders.
import * as THREE from "three";
import { OrbitControls } from "three/examples/jsm/controls/OrbitControls.js";

/** Parse a mesh pack (see lipro_web.workshop): header JSON and typed arrays per mesh. */
export function readMeshPack(buf) {
  const magic = new TextDecoder().decode(new Uint8Array(buf, 0, 4));
  if (magic !== "LPM1") throw new Error("not a LIPRO mesh pack");
  const n = new DataView(buf).getUint32(4, true);
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 8, n)));
  let at = 8 + n;
  const meshes = header.meshes.map((m) => {
    const positions = new Float32Array(buf, at, m.vertices * 3);
    at += positions.byteLength;
    const index = new Uint32Array(buf, at, m.triangles * 3);
    at += index.byteLength;
    return { op: m.op, positions, index };
  });
  return { header, meshes };
}

const MATERIALS = {
  1: () => new THREE.MeshStandardMaterial({ color: 0x4a86c8, flatShading: true, metalness: 0.05,
    roughness: 0.7 }),
  [-1]: () => new THREE.MeshStandardMaterial({ color: 0xd04040, flatShading: true,
    transparent: true, opacity: 0.3, depthWrite: false }),
  2: () => new THREE.MeshStandardMaterial({ color: 0xd9b030, flatShading: true,
    transparent: true, opacity: 0.45, depthWrite: false }),
};

export class View3D {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xf4f6f9);
    this.camera = new THREE.PerspectiveCamera(40, 1, 0.5, 5000);
    this.camera.up.set(0, 0, 1);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.addEventListener("change", () => this.draw());
    canvas.tabIndex = 0; // arrow keys pan when the view has the focus
    this.controls.listenToKeyEvents(canvas);
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x667788, 1.6));
    const sun = new THREE.DirectionalLight(0xffffff, 1.6);
    sun.position.set(1, -2, 3);
    this.camera.add(sun);
    this.scene.add(this.camera);
    this.part = new THREE.Group();
    this.bed = new THREE.Group();
    this.scene.add(this.part, this.bed);
    this.volumeKey = null;
    this.framed = null;
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
  }

  resize() {
    const w = this.canvas.clientWidth || 300, h = this.canvas.clientHeight || 200;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.draw();
  }

  draw() { this.renderer.render(this.scene, this.camera); }

  /** The bed (a grid) and the build volume's box, from [[x0,y0,z0],[x1,y1,z1]]. */
  setVolume(volume) {
    const key = JSON.stringify(volume);
    if (key === this.volumeKey) return;
    this.volumeKey = key;
    this.bed.clear();
    if (!volume) return;
    const [[x0, y0, z0], [x1, y1, z1]] = volume;
    const w = x1 - x0, d = y1 - y0, h = z1 - z0;
    const plate = new THREE.Mesh(new THREE.PlaneGeometry(w, d),
      new THREE.MeshBasicMaterial({ color: 0xdfe3ea }));
    plate.position.set(x0 + w / 2, y0 + d / 2, -0.05);
    const step = w > 150 ? 10 : 5;
    const pts = [];
    for (let x = x0; x <= x1 + 1e-6; x += step) pts.push(x, y0, 0, x, y1, 0);
    for (let y = y0; y <= y1 + 1e-6; y += step) pts.push(x0, y, 0, x1, y, 0);
    const grid = new THREE.LineSegments(new THREE.BufferGeometry().setAttribute("position",
      new THREE.Float32BufferAttribute(pts, 3)), new THREE.LineBasicMaterial({ color: 0xc3c9d3 }));
    const box = new THREE.LineSegments(new THREE.EdgesGeometry(new THREE.BoxGeometry(w, d, h)),
      new THREE.LineBasicMaterial({ color: 0x8a94a3 }));
    box.position.set(x0 + w / 2, y0 + d / 2, z0 + h / 2);
    this.bed.add(plate, grid, box);
  }

  /** Show a parsed mesh pack; returns its triangle count. */
  show(pack, file) {
    this.setVolume(pack.header.build_volume);
    for (const m of this.part.children) { m.geometry.dispose(); m.material.dispose(); }
    this.part.clear();
    for (const m of pack.meshes) {
      const g = new THREE.BufferGeometry();
      g.setAttribute("position", new THREE.BufferAttribute(m.positions, 3));
      g.setIndex(new THREE.BufferAttribute(m.index, 1));
      const mesh = new THREE.Mesh(g, (MATERIALS[m.op] || MATERIALS[1])());
      if (m.op !== 1) mesh.renderOrder = 1;
      this.part.add(mesh);
    }
    if (this.framed !== file) { this.framed = file; this.fit(pack.header.bounds); }
    this.draw();
    return pack.header.triangles;
  }

  /** Point the camera at the box [[x0,y0,z0],[x1,y1,z1]] from the front, above. */
  fit(bounds) {
    if (!bounds) return;
    const [lo, hi] = bounds.map((v) => new THREE.Vector3(...v));
    const c = lo.clone().add(hi).multiplyScalar(0.5);
    const r = Math.max(hi.clone().sub(lo).length() / 2, 5);
    const dist = r / Math.sin((this.camera.fov * Math.PI) / 360) * 1.15;
    const dir = new THREE.Vector3(0.55, -1, 0.75).normalize();
    this.camera.position.copy(c.clone().add(dir.multiplyScalar(dist)));
    this.controls.target.copy(c);
    this.controls.update();
    this.draw();
  }
}
