// features.html?character=ID: the guided placement of an uploaded face's
// feature points (docs/own-character.md). The server proposed each FP from a
// bundled face (GET /v1/characters/{id}/proposal, with a confidence each);
// the user checks them least sure first, clicks the face to move one, and
// confirms: PUT features.tsv trains the character. Model units are cm.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { showError } from './errors.js';
import { api } from './api.js';

const $ = (id) => document.getElementById(id);
const PLACED = '#4dabf7';
const SELECTED = '#ffe066'; // here and on the reference face
const CLICK_PX = 4; // a press that moves less than this is a click, not an orbit
const FP_RADIUS = 0.2;

// Red (unsure) through yellow to green (sure).
const confidenceColor = (c) => new THREE.Color().setHSL(0.33 * Math.max(0, Math.min(1, c)), 0.75, 0.5);


// One canvas with an orthographic camera looking at -Z, orbitable.
class View {
  constructor(canvas) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, alpha: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.scene = new THREE.Scene();
    this.camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 1, 400);
    this.scene.add(this.camera);
    this.scene.add(new THREE.HemisphereLight(0xf4f6ff, 0x3a3230, 1.1));
    const key = new THREE.DirectionalLight(0xffffff, 1.6);
    key.position.set(0.4, 0.6, 1);
    this.camera.add(key);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.rotateSpeed = 0.4;
    this.controls.addEventListener('change', () => this.render());
    this.halfHeight = 12;
    new ResizeObserver(() => this.resize()).observe(canvas);
  }

  frame(box) {
    const centre = box.getCenter(new THREE.Vector3()), size = box.getSize(new THREE.Vector3());
    this.halfHeight = 0.6 * Math.max(size.x, size.y);
    this.controls.target.copy(centre);
    this.camera.position.set(centre.x, centre.y, centre.z + 200);
    this.camera.lookAt(centre);
    this.resize();
  }

  resize() {
    const w = this.canvas.clientWidth || 1, h = this.canvas.clientHeight || 1;
    this.renderer.setSize(w, h, false);
    const a = w / h;
    Object.assign(this.camera, { left: -this.halfHeight * a, right: this.halfHeight * a, top: this.halfHeight, bottom: -this.halfHeight });
    this.camera.updateProjectionMatrix();
    this.controls.update();
    this.render();
  }

  render() { this.renderer.render(this.scene, this.camera); }
}

function faceMesh(geometry, color = 0xd8b6a0) {
  return new THREE.Mesh(geometry, new THREE.MeshStandardMaterial({ color, roughness: 0.62, metalness: 0, side: THREE.DoubleSide }));
}

function marker(radius) {
  return new THREE.Mesh(new THREE.SphereGeometry(radius, 16, 12),
    new THREE.MeshBasicMaterial({ color: 0xffffff, depthTest: false, transparent: true }));
}

class Placement {
  constructor(id, proposal) {
    this.id = id;
    this.proposal = proposal;
    this.positions = proposal.mesh.positions;
    // Each FP: where it was proposed, where it is now, whether the user placed it.
    this.fps = proposal.feature_points.map((fp) => ({ ...fp, proposed: fp.vertex, placed: false }));
    this.selected = -1;
    this.view = new View($('fp-view'));
    this.reference = new View($('fp-reference'));
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.Float32BufferAttribute(this.positions, 3));
    g.setIndex(proposal.mesh.triangles);
    g.computeVertexNormals();
    g.computeBoundingBox();
    this.face = faceMesh(g);
    this.view.scene.add(this.face);
    this.markers = this.fps.map(() => marker(FP_RADIUS));
    this.markers.forEach((m) => { m.renderOrder = 2; this.view.scene.add(m); });
    this.view.frame(g.boundingBox);
    this.refMarker = marker(FP_RADIUS * 2.5);
    this.refMarker.renderOrder = 2;
    this.refMarker.material.color.set(SELECTED);
    this.reference.scene.add(this.refMarker);
    this.bindInput();
    this.buildList();
    this.refresh();
  }

  vertexPosition(v) { return new THREE.Vector3().fromArray(this.positions, 3 * v); }

  // Where each FP sits now: its marker, its colour, its row.
  refresh() {
    this.fps.forEach((fp, i) => {
      const m = this.markers[i];
      m.position.copy(this.vertexPosition(fp.vertex));
      m.material.color.set(i === this.selected ? SELECTED : fp.placed ? PLACED : confidenceColor(fp.confidence));
      m.scale.setScalar(i === this.selected ? 1.8 : 1);
      const row = this.rows[i];
      row.classList.toggle('selected', i === this.selected);
      row.querySelector('i').style.background = fp.placed ? PLACED : '#' + confidenceColor(fp.confidence).getHexString();
      row.querySelector('small').textContent = fp.placed ? 'placed' : fp.confidence.toFixed(2);
    });
    const fp = this.fps[this.selected];
    $('fp-caption').textContent = fp ? `${fp.name} (${fp.id}) on ${this.proposal.reference}` : this.proposal.reference;
    if (fp) this.refMarker.position.fromArray(fp.reference_position);
    this.refMarker.visible = !!fp;
    $('fp-reset').disabled = !fp || fp.vertex === fp.proposed;
    this.view.render();
    this.reference.render();
  }

  buildList() {
    const list = $('fp-list');
    list.replaceChildren();
    this.rows = this.fps.map((fp, i) => {
      const li = document.createElement('li');
      li.dataset.id = fp.id;
      li.title = `${fp.name} (${fp.id}), group ${fp.group}`;
      li.append(document.createElement('i'), Object.assign(document.createElement('span'), { textContent: fp.name }),
        document.createElement('small'));
      li.addEventListener('click', () => this.select(i));
      list.append(li);
      return li;
    });
  }

  select(i) {
    this.selected = i;
    this.refresh();
    this.rows[i]?.scrollIntoView({ block: 'nearest' });
  }

  // The least sure FP not yet placed by hand.
  nextUnsure() {
    let best = -1;
    this.fps.forEach((fp, i) => {
      if (!fp.placed && i !== this.selected && (best < 0 || fp.confidence < this.fps[best].confidence)) best = i;
    });
    if (best >= 0) this.select(best);
  }

  // The selected FP onto the vertex of the clicked triangle nearest the click.
  placeAt(clientX, clientY) {
    if (this.selected < 0) return false;
    const r = this.view.canvas.getBoundingClientRect();
    const ndc = new THREE.Vector2(((clientX - r.left) / r.width) * 2 - 1, -((clientY - r.top) / r.height) * 2 + 1);
    const ray = new THREE.Raycaster();
    ray.setFromCamera(ndc, this.view.camera);
    const hit = ray.intersectObject(this.face)[0];
    if (!hit) return false;
    const tri = [hit.face.a, hit.face.b, hit.face.c];
    const v = tri.reduce((a, b) => (this.vertexPosition(a).distanceTo(hit.point) <= this.vertexPosition(b).distanceTo(hit.point) ? a : b));
    const fp = this.fps[this.selected];
    fp.vertex = v;
    fp.placed = true;
    this.refresh();
    return true;
  }

  bindInput() {
    let down = null;
    const canvas = this.view.canvas;
    canvas.addEventListener('pointerdown', (e) => { down = { x: e.clientX, y: e.clientY }; });
    canvas.addEventListener('pointerup', (e) => {
      if (down && Math.hypot(e.clientX - down.x, e.clientY - down.y) < CLICK_PX && e.button === 0) this.placeAt(e.clientX, e.clientY);
      down = null;
    });
    $('fp-next').addEventListener('click', () => this.nextUnsure());
    $('fp-reset').addEventListener('click', () => {
      const fp = this.fps[this.selected];
      if (fp) Object.assign(fp, { vertex: fp.proposed, placed: false });
      this.refresh();
    });
    $('fp-download').addEventListener('click', () => {
      const a = Object.assign(document.createElement('a'), {
        href: URL.createObjectURL(new Blob([this.table()], { type: 'text/tab-separated-values' })),
        download: `${this.id}.features.tsv`,
      });
      a.click();
      URL.revokeObjectURL(a.href);
    });
    $('fp-confirm').addEventListener('click', () => this.confirm());
    window.addEventListener('keydown', (e) => { if (e.key === 'n' && e.target.tagName !== 'INPUT') this.nextUnsure(); });
  }

  // features.tsv (characters/README.md), rows in the proposal's order.
  table() {
    const rows = this.fps.map((f) => [f.id, f.name, f.group, f.vertex, f.sketchable ? 1 : 0, f.boundary ? 1 : 0].join('\t'));
    return ['id\tname\tgroup\tvertex\tsketchable\tboundary', ...rows].join('\n') + '\n';
  }

  async confirm() {
    const button = $('fp-confirm');
    button.disabled = true;
    setStatus('training');
    const headers = { 'Content-Type': 'text/tab-separated-values' };
    const token = $('fp-token').value.trim();
    if (token) headers.Authorization = `Bearer ${token}`;
    try {
      const reply = await api(`/v1/characters/${encodeURIComponent(this.id)}/features.tsv?wait=1`,
        { method: 'PUT', headers, body: this.table() });
      const doc = await reply.json();
      if (doc.status !== 'ready') throw new Error(doc.message || doc.status);
      setStatus('ready', true);
      const link = Object.assign(document.createElement('a'), { href: `/?character=${encodeURIComponent(this.id)}`, textContent: 'sketch on it' });
      $('fp-caption').replaceChildren(`${this.id} is trained: `, link);
      window.sketchface.trained = true;
    } catch (e) {
      setStatus('needs features');
      showError('Not trained', e.message, { sticky: true });
      button.disabled = false;
    }
  }
}

function setStatus(text, ok = false) {
  $('fp-status').textContent = text;
  $('fp-status').classList.toggle('live', ok);
}

// The reference face, neutral, beside: where the selected FP sits on it.
async function loadReference(placement) {
  const reply = await api(`/v1/characters/${encodeURIComponent(placement.proposal.reference)}/mesh?gltf=plain`,
    { headers: { Accept: 'model/gltf-binary' } });
  const gltf = await new GLTFLoader().parseAsync(await reply.arrayBuffer(), '');
  const root = new THREE.Group();
  root.add(gltf.scene);
  root.scale.setScalar(100); // glTF is in metres; the proposal in cm
  root.traverse((o) => { if (o.isMesh) o.material = faceMesh(o.geometry, 0xb9c2cc).material; });
  placement.reference.scene.add(root);
  root.updateMatrixWorld(true);
  placement.reference.frame(new THREE.Box3().setFromObject(root));
  placement.refresh();
}

async function main() {
  window.sketchface = { ready: false };
  const id = new URLSearchParams(location.search).get('character');
  if (!id) {
    showError('No character', 'open this page as /features.html?character=ID (an upload that needs its feature points)', { sticky: true });
    return;
  }
  $('character-name').textContent = id;
  const status = await (await api(`/v1/characters/${encodeURIComponent(id)}`)).json();
  if (status.status !== 'needs_features') {
    setStatus(status.status, status.status === 'ready');
    showError(`${id} is ${status.status}`, status.status === 'ready' ? 'it has its feature points: sketch on it from the main page' : status.message || '', { sticky: true });
    return;
  }
  const proposal = await (await api(`/v1/characters/${encodeURIComponent(id)}/proposal`)).json();
  $('reference-name').textContent = proposal.reference;
  setStatus('needs features');
  const placement = new Placement(id, proposal);
  placement.nextUnsure();
  Object.assign(window.sketchface, {
    placement,
    // For the browser tests: an FP's current vertex, and a vertex's pixel on the canvas.
    vertexOf: (fpId) => placement.fps.find((f) => f.id === fpId).vertex,
    pixelOf: (v) => {
      const p = placement.vertexPosition(v).project(placement.view.camera);
      const r = placement.view.canvas.getBoundingClientRect();
      return [r.left + (p.x + 1) / 2 * r.width, r.top + (1 - p.y) / 2 * r.height];
    },
  });
  await loadReference(placement).catch((e) => showError('The reference face could not be shown', e.message));
  window.sketchface.ready = true;
}

main().catch((e) => showError('Cannot place the feature points', e.message, { sticky: true }));
