// The 3D view: an orthographic camera (strokes are drawn in an orthographic
// view plane, as the server interprets them), the face mesh, its feature
// points and the session's strokes with their labels, and the animation
// preview. Renders on demand; model units are cm.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { pickMesh } from './morph_basis.js';

// The server's named views (server/model/view.c): right and up in model coordinates.
export const VIEWS = {
  front: { right: [1, 0, 0], up: [0, 1, 0] },
  left: { right: [0, 0, -1], up: [0, 1, 0] },
  right: { right: [0, 0, 1], up: [0, 1, 0] },
  top: { right: [1, 0, 0], up: [0, 0, -1] },
};

const CAMERA_DISTANCE = 200; // cm from the target; the camera is orthographic
const FP_RADIUS = 0.18;

const v3 = (a) => new THREE.Vector3(a[0], a[1], a[2]);

// Orbit speed relative to three's OrbitControls: 150 px of drag turn the
// view about 33° in a 560 px viewport (22° at 800 px).
const ORBIT_SPEED = 0.4;

export class Viewer {
  constructor(canvas, inputElement) {
    this.canvas = canvas;
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: true, alpha: true, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    this.renderer.setClearColor(0x000000, 0);
    this.scene = new THREE.Scene();
    this.camera = new THREE.OrthographicCamera(-1, 1, 1, -1, 1, 2 * CAMERA_DISTANCE);
    this.scene.add(this.camera);
    this.scene.add(new THREE.HemisphereLight(0xf4f6ff, 0x3a3230, 1.1));
    const key = new THREE.DirectionalLight(0xffffff, 1.6);
    key.position.set(0.4, 0.6, 1); // a headlight, slightly above and to the right
    this.camera.add(key);

    this.material = new THREE.MeshStandardMaterial({ color: 0xd8b6a0, roughness: 0.62, metalness: 0, side: THREE.DoubleSide });
    this.face = new THREE.Mesh(new THREE.BufferGeometry(), this.material);
    this.face.visible = false;
    this.scene.add(this.face);
    this.fpLayer = new THREE.Group();
    this.strokeLayer = new THREE.Group();
    this.labelLayer = new THREE.Group();
    this.drawnLayer = new THREE.Group(); // earlier edits' strokes
    this.scene.add(this.fpLayer, this.strokeLayer, this.labelLayer, this.drawnLayer);
    this.preview = null; // the animation's scene while previewing
    this.morph = null; // the morph basis while the face is posed by weights (morph_basis.js)
    this.weights = null;
    this.posed = null; // the posed positions, blended on the CPU when first read

    this.target = new THREE.Vector3();
    this.halfHeight = 12;
    this.controls = new OrbitControls(this.camera, inputElement);
    this.controls.enableDamping = false;
    // three's default turns a full circle per viewport height (a 150 px drag
    // was 82° at 560 px); a face is turned through tens of degrees.
    this.controls.rotateSpeed = ORBIT_SPEED;
    this.controls.addEventListener('change', () => { this.requestRender(); this.onViewChange?.(); });
    this.setTool('sketch');

    this.frameRequested = false;
    new ResizeObserver(() => this.resize()).observe(canvas.parentElement);
    this.resize();
  }

  // Sketch: the primary button/finger draws, right drag orbits, middle pans,
  // two fingers orbit and zoom. Points: the primary button drags and pins
  // FPs, as Sketch otherwise. Orbit: the primary button orbits.
  setTool(tool) {
    const sketch = tool !== 'orbit';
    this.controls.mouseButtons = {
      LEFT: sketch ? null : THREE.MOUSE.ROTATE, MIDDLE: THREE.MOUSE.PAN, RIGHT: THREE.MOUSE.ROTATE,
    };
    this.controls.touches = { ONE: sketch ? null : THREE.TOUCH.ROTATE, TWO: THREE.TOUCH.DOLLY_ROTATE };
  }

  resize() {
    const w = this.canvas.parentElement.clientWidth, h = this.canvas.parentElement.clientHeight;
    if (!w || !h) return;
    this.renderer.setSize(w, h, false);
    const aspect = w / h;
    Object.assign(this.camera, { top: this.halfHeight, bottom: -this.halfHeight,
      left: -this.halfHeight * aspect, right: this.halfHeight * aspect });
    this.camera.updateProjectionMatrix();
    this.render();
  }

  requestRender() {
    if (this.frameRequested) return;
    this.frameRequested = true;
    requestAnimationFrame(() => { this.frameRequested = false; this.render(); });
  }

  render() { this.renderer.render(this.scene, this.camera); }

  // Replace the face's geometry (a decoded Draco mesh). The first time, the
  // camera frames focus (the FPs: the face, not the neck and scalp).
  setGeometry(geometry, focus) {
    geometry.computeVertexNormals();
    geometry.computeBoundingBox();
    const first = !this.face.geometry.getAttribute('position');
    if (this.face.geometry !== (this.morph && this.morph.geometry)) this.face.geometry.dispose();
    this.morph = this.weights = this.posed = this.blend = null;
    this.face.geometry = geometry;
    this.face.updateMorphTargets();
    this.face.visible = !this.preview;
    if (first) this.frameFace(focus);
    this.requestRender();
  }

  // Pose the face from now on by the weights of basis (morph_basis.js). On
  // the GPU (gpu): the basis's geometry, the neutral with the targets,
  // becomes the face's and the vertex shader blends; otherwise the CPU
  // blends each pose into a plain geometry of the same triangles.
  setMorphBasis(basis, gpu) {
    this.face.geometry.dispose();
    this.morph = basis;
    this.blend = gpu ? 'gpu' : 'cpu';
    if (gpu) {
      this.face.geometry = basis.geometry;
    } else {
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(basis.geometry.getAttribute('position').array.slice(), 3));
      g.setAttribute('normal', basis.geometry.getAttribute('normal').clone());
      g.setIndex(basis.geometry.getIndex());
      g.boundingBox = basis.geometry.boundingBox;
      this.face.geometry = g;
    }
    this.face.updateMorphTargets();
    this.weights = new Float32Array(basis.count);
    this.posed = null;
    this.face.visible = !this.preview;
    this.unframed = true; // framed on the first pose's FPs
  }

  // A weights frame, drawn now (the caller times it). On the GPU only the
  // influences change (the CPU copy of the pose is made when read); on the
  // CPU the pose is blended, its normals computed, and uploaded. The first
  // frame frames focus (the FPs), as the first mesh does.
  setWeights(weights, focus) {
    this.weights = weights;
    this.posed = null;
    if (this.blend === 'gpu') {
      const influences = this.face.morphTargetInfluences;
      for (let i = 0; i < influences.length; i++) influences[i] = this.morph.influence(i, weights[i] || 0);
    } else {
      const g = this.face.geometry, pos = g.getAttribute('position');
      pos.array.set(this.positions());
      pos.needsUpdate = true;
      g.computeVertexNormals();
    }
    if (this.unframed) {
      this.unframed = false;
      this.frameFace(focus);
    }
    this.render();
  }

  // The posed face's positions (cm, xyz per vertex).
  positions() {
    if (!this.morph) return this.face.geometry.getAttribute('position').array;
    if (!this.posed) this.posed = this.morph.positions(this.weights);
    return this.posed;
  }

  // What raycasts meet: the face, or under weights a mesh of the CPU's pose.
  pickable() {
    if (!this.morph) return this.face;
    if (!this.pick || this.pick.userData.posed !== this.positions()) {
      this.pick = pickMesh(this.morph, this.positions());
      this.pick.userData.posed = this.positions();
    }
    return this.pick;
  }

  frameFace(focus) {
    const mesh = this.face.geometry.boundingBox;
    const box = focus && focus.length ? new THREE.Box3().setFromPoints(focus.map(v3)) : mesh;
    box.getCenter(this.target);
    const size = box.getSize(new THREE.Vector3());
    this.halfHeight = (box === mesh ? 0.55 : 0.8) * Math.max(size.y, size.x * 0.8);
    this.sceneDepth = mesh.getSize(new THREE.Vector3()).length();
    this.resize();
    this.setView('front');
  }

  // A named view or {right, up}.
  setView(view) {
    const v = typeof view === 'string' ? VIEWS[view] : view;
    const right = v3(v.right), up = v3(v.up);
    const toward = new THREE.Vector3().crossVectors(right, up);
    // The world's up stays the camera's up (orbiting needs it). Looking down
    // from the top, OrbitControls keeps the camera 1e-6 rad off the pole
    // towards +z, which makes the screen's up -z: the top view within 1e-6.
    this.camera.up.set(0, 1, 0);
    this.camera.position.copy(this.target).addScaledVector(toward, CAMERA_DISTANCE);
    this.camera.zoom = 1;
    this.camera.updateProjectionMatrix();
    this.controls.target.copy(this.target);
    this.controls.update();
    this.requestRender();
    this.onViewChange?.();
  }

  // The camera's view plane as right/up unit vectors in model coordinates.
  basis() {
    this.camera.updateMatrixWorld();
    const e = this.camera.matrixWorld.elements;
    const right = new THREE.Vector3(e[0], e[1], e[2]).normalize();
    const up = new THREE.Vector3(e[4], e[5], e[6]);
    up.addScaledVector(right, -up.dot(right)).normalize(); // exactly orthogonal
    return { right: right.toArray(), up: up.toArray() };
  }

  // The server's name of the current view, or null for any other orientation.
  viewName() {
    const b = this.basis();
    for (const [name, v] of Object.entries(VIEWS))
      if (v3(v.right).distanceTo(v3(b.right)) < 1e-5 && v3(v.up).distanceTo(v3(b.up)) < 1e-5) return name;
    return null;
  }

  // Client (CSS) pixels to the view plane's (u, v) of the given basis.
  clientToUV(x, y, basis) {
    const rect = this.canvas.getBoundingClientRect();
    const p = new THREE.Vector3(((x - rect.left) / rect.width) * 2 - 1, 1 - ((y - rect.top) / rect.height) * 2, 0);
    p.unproject(this.camera);
    return [p.dot(v3(basis.right)), p.dot(v3(basis.up))];
  }

  // A model point to client pixels (the test hook uses it to draw strokes).
  project(x, y, z) {
    this.camera.updateMatrixWorld();
    const rect = this.canvas.getBoundingClientRect();
    const p = new THREE.Vector3(x, y, z).project(this.camera);
    return { x: rect.left + ((p.x + 1) / 2) * rect.width, y: rect.top + ((1 - p.y) / 2) * rect.height };
  }

  // The FP nearest client point (x, y) within px pixels, or null.
  featurePointAt(x, y, px) {
    let best = null, bestD = px;
    if (!this.fpLayer.visible) return null;
    for (const m of this.fpLayer.children) {
      if (!m.userData.fp) continue;
      const p = this.project(m.position.x, m.position.y, m.position.z);
      const d = Math.hypot(p.x - x, p.y - y);
      if (d <= bestD) { best = m.userData.fp; bestD = d; }
    }
    return best;
  }

  // The FPs of the pose: larger where sketched or given, smaller where
  // completed; a pinned one inside a white ring.
  setFeaturePoints(fps, colorOf, pinned = new Set()) {
    this.fpLayer.clear();
    const sphere = new THREE.SphereGeometry(FP_RADIUS, 12, 8);
    const ring = new THREE.RingGeometry(FP_RADIUS * 1.6, FP_RADIUS * 2.2, 20);
    for (const fp of fps) {
      if (pinned.has(fp.id)) {
        const r = new THREE.Mesh(ring, new THREE.MeshBasicMaterial({ color: 0xffffff, depthTest: false, side: THREE.DoubleSide }));
        r.position.set(fp.xyz[0], fp.xyz[1], fp.xyz[2]);
        r.quaternion.copy(this.camera.quaternion);
        r.renderOrder = 2;
        r.userData.pin = fp.id;
        this.fpLayer.add(r);
      }
      const m = new THREE.Mesh(sphere, new THREE.MeshBasicMaterial({ color: colorOf(fp.id), depthTest: false,
        transparent: true, opacity: fp.source === 'completed' ? 0.55 : 1 }));
      m.position.set(fp.xyz[0], fp.xyz[1], fp.xyz[2]);
      m.scale.setScalar(fp.source === 'completed' ? 0.75 : 1.15);
      m.renderOrder = 2;
      m.userData.fp = fp.id;
      this.fpLayer.add(m);
    }
    this.requestRender();
  }

  // The session's strokes on the face: each point where the ray through it
  // along its view meets the posed surface (so a stroke drawn from the side
  // stays on the cheek after orbiting), or in the view plane in front of the
  // face where it meets nothing. A line per stroke and, on the label layer,
  // each point in its FP's group colour.
  setStrokes(input, poseStrokes, colorOf, groupColorOf = () => 0xffffff) {
    this.strokeLayer.clear();
    this.labelLayer.clear();
    this.drawnLayer.clear();
    if (!input) { this.requestRender(); return; }
    const onFace = this.face.geometry.getAttribute('position') ? this.pickable() : null;
    const ray = new THREE.Raycaster();
    // The points of a stroke drawn in view (right, up), placed on the face.
    const placer = (view) => {
      const right = v3(view.right), up = v3(view.up);
      const toward = new THREE.Vector3().crossVectors(right, up);
      const depth = this.target.dot(toward) + (this.sceneDepth || 30) / 2;
      const back = toward.clone().negate();
      return ([u, v]) => {
        const p = new THREE.Vector3().addScaledVector(right, u).addScaledVector(up, v).addScaledVector(toward, depth);
        if (!onFace) return p;
        ray.set(p, back);
        const hit = ray.intersectObject(onFace, false)[0];
        return hit ? hit.point.addScaledVector(toward, 0.05) : p; /* a hair in front: drawn over the skin */
      };
    };
    // Earlier edits' strokes, fainter, in their group's colour.
    for (const d of input.drawn || []) {
      const pts = d.points.map(placer(d.view));
      const line = new THREE.Line(new THREE.BufferGeometry().setFromPoints(pts),
        new THREE.LineBasicMaterial({ color: groupColorOf(d.group), depthTest: false, transparent: true, opacity: 0.35 }));
      line.renderOrder = 3;
      this.drawnLayer.add(line);
    }
    const place = placer(input.view);
    input.strokes.forEach((stroke, i) => {
      const pts = stroke.map(place);
      const line = new THREE.Line(new THREE.BufferGeometry().setFromPoints(pts),
        new THREE.LineBasicMaterial({ color: 0xffffff, depthTest: false, transparent: true, opacity: 0.45 }));
      line.renderOrder = 3;
      this.strokeLayer.add(line);
      const labels = (poseStrokes[i] && poseStrokes[i].point_labels) || [];
      const colors = [];
      for (let t = 0; t < pts.length; t++) colors.push(...new THREE.Color(colorOf(labels[t] ?? null)).toArray());
      const g = new THREE.BufferGeometry().setFromPoints(pts);
      g.setAttribute('color', new THREE.Float32BufferAttribute(colors, 3));
      const points = new THREE.Points(g, new THREE.PointsMaterial({ size: 6, sizeAttenuation: false, vertexColors: true, depthTest: false }));
      points.renderOrder = 4;
      points.userData.labelled = labels.filter((l) => l !== null).length;
      this.labelLayer.add(points);
    });
    this.requestRender();
  }

  setLayers({ fps, labels }) {
    this.fpLayer.visible = fps;
    this.labelLayer.visible = labels;
    this.requestRender();
  }

  // Show an animation scene (glTF, metres) instead of the posed face, or null.
  setPreview(scene) {
    if (this.preview) this.scene.remove(this.preview);
    this.preview = scene;
    if (scene) {
      scene.scale.setScalar(100); // the glTF node scales cm to m; undo it
      scene.traverse((o) => {
        if (o.isMesh) {
          o.geometry.computeVertexNormals();
          o.material = this.material;
        }
      });
      this.scene.add(scene);
    }
    this.face.visible = !scene && !!this.face.geometry.getAttribute('position');
    this.requestRender();
  }

  // Opaque pixels of the last frame (the canvas is cleared transparent).
  opaquePixels() {
    this.render();
    const gl = this.renderer.getContext();
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    const px = new Uint8Array(w * h * 4);
    gl.readPixels(0, 0, w, h, gl.RGBA, gl.UNSIGNED_BYTE, px);
    let n = 0, hash = 0x811c9dc5; // FNV-1a over the pixels: did the picture change?
    for (let i = 3; i < px.length; i += 4) if (px[i] > 0) n++;
    for (let i = 0; i < px.length; i++) hash = Math.imul(hash ^ px[i], 16777619) >>> 0;
    return { opaque: n, total: w * h, hash };
  }
}
