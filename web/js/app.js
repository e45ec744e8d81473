// The sketch client: joins (or starts) a shared session, shows its posed
// face, turns pointer strokes into `stroke` edits, and drives undo/reset,
// keyframes, animation preview, export and the participants list.
import * as THREE from 'three';
import { DRACOLoader } from 'three/addons/loaders/DRACOLoader.js';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';
import { Viewer } from './viewer.js';
import { SketchPad } from './sketch.js';
import { SessionClient } from './session.js';
import { MESH_STREAM, MESH_WEIGHTS } from './pose_frame.js';
import { loadBasis, canBlend, softwareRenderer } from './morph_basis.js';
import { Timeline, FPS } from './timeline.js';
import { showError, showNotice, hideNotice } from './errors.js';
import { api } from './api.js';

const $ = (id) => document.getElementById(id);
const GROUP_COLORS = ['#ff6b6b', '#ffa94d', '#ffd43b', '#69db7c', '#38d9a9', '#4dabf7', '#748ffc',
  '#da77f2', '#f783ac', '#a9e34b', '#66d9e8', '#e599f7'];
const UNLABELLED = '#7a7f88';
// In the Points tool, an FP within this many pixels of a press is dragged or clicked.
const FP_HIT_PX = 12;

function download(blob, name) {
  const a = document.createElement('a');
  a.href = URL.createObjectURL(blob);
  a.download = name;
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(a.href), 10000);
}

function participantName() {
  const asked = new URLSearchParams(location.search).get('name');
  if (asked) return asked.slice(0, 40);
  let n = localStorage.getItem('sketchface-name');
  if (!n) {
    n = 'artist-' + Math.random().toString(16).slice(2, 6);
    localStorage.setItem('sketchface-name', n);
  }
  return n;
}

export async function start() {
  const params = new URLSearchParams(location.search);
  let characters, pending;
  try {
    ({ characters, pending = [] } = await (await api('/v1/characters')).json());
  } catch (e) {
    showNotice('Cannot load the characters: ' + e.message + '. Is <code>sketchfaced</code> running? Reload to retry.');
    return;
  }
  // An upload that is not ready yet: say what it waits for (its feature points: the guided page).
  const waiting = pending.find((c) => c.id === params.get('character'));
  if (waiting) {
    const id = encodeURIComponent(waiting.id), name = waiting.id.replace(/</g, '&lt;');
    showNotice(waiting.status === 'needs_features'
      ? `${name} needs its feature points: <a href="/features.html?character=${id}">check and place them</a>, then sketch on it.`
      : `${name} is ${waiting.status}: <a href="/?character=${id}">reload</a> in a moment.`);
    return;
  }
  // The session: ?session=ID joins one (the share link); otherwise start one.
  let sessionId = params.get('session'), session;
  try {
    if (!sessionId) {
      const character = params.get('character') || (characters.find((c) => c.id === 'ict-generic') || characters[0]).id;
      const created = await (await api('/v1/sessions', { method: 'POST', headers: { 'Content-Type': 'application/json' },
        body: JSON.stringify({ character }) })).json();
      sessionId = created.id;
      const url = new URL(location.href);
      url.searchParams.set('session', sessionId);
      url.searchParams.delete('character');
      history.replaceState(null, '', url);
    }
    session = await (await api(`/v1/sessions/${encodeURIComponent(sessionId)}`)).json();
  } catch (e) {
    const what = e.status === 404 ? 'This session does not exist (any more)' : 'Cannot open the session: ' + e.message;
    showNotice(`${what}. <a href="/">Start a new session</a>.`);
    return;
  }
  const character = characters.find((c) => c.id === session.character);
  new App(character, characters, sessionId).run();
}

class App {
  constructor(character, characters, sessionId) {
    this.character = character;
    this.sessionId = sessionId;
    this.state = null;
    this.meshSeq = -1;
    this.tool = 'sketch';
    this.animation = null; // {key, scene, mixer, action, mesh} of the loaded animation glTF
    this.previewing = false;
    this.onFrameShown = null; // (time, morph weights) for each preview frame set (the test hook's log)

    // FP id -> group colour.
    const groups = [...new Set(character.feature_points.map((f) => f.group))];
    this.groupColor = new Map(groups.map((g, i) => [g, GROUP_COLORS[i % GROUP_COLORS.length]]));
    this.fpGroup = new Map(character.feature_points.map((f) => [f.id, f.group]));
    this.fpName = new Map(character.feature_points.map((f) => [f.id, f.name]));
    this.colorOf = (id) => (id === null ? UNLABELLED : this.groupColor.get(this.fpGroup.get(id)) || UNLABELLED);

    const select = $('character');
    for (const c of characters) select.append(new Option(c.id, c.id, false, c.id === character.id));
    select.addEventListener('change', () => { location.href = '/?character=' + encodeURIComponent(select.value); });
    $('share-url').value = location.href;
    $('legend').replaceChildren(...[...this.groupColor].map(([g, col]) => {
      const li = document.createElement('li');
      li.innerHTML = `<i style="background:${col}"></i>`;
      li.append(g);
      li.title = `Pin or unpin the ${g} feature points`;
      li.onclick = () => this.togglePinGroup(g);
      return li;
    }));

    this.viewer = new Viewer($('gl'), $('ink'));
    this.viewer.onViewChange = () => this.showViewName();
    this.sketch = new SketchPad($('ink'), {
      enabled: () => this.tool !== 'orbit',
      strokes: () => this.tool === 'sketch',
      onStroke: (p) => this.stroke(p),
      hitFP: (x, y) => (this.tool !== 'points' || this.previewing ? null
        : this.viewer.featurePointAt(x, y, FP_HIT_PX)),
      onDrag: (id, x, y, last) => { this.dragTo(id, x, y); if (last) this.dragGesture.ended = true; },
      onClickFP: (id) => this.togglePin(id),
    });
    this.draco = new DRACOLoader().setDecoderPath('/vendor/three/examples/jsm/libs/draco/');
    this.gltf = new GLTFLoader().setDRACOLoader(this.draco).setMeshoptDecoder(MeshoptDecoder);
    this.timeline = new Timeline({
      onTime: (t, o) => this.onTime(t, o),
      onMoveKey: (id, t) => this.edit({ type: 'keyframe_move', id, time: t }),
      onSelect: (id) => this.showSelectedKey(id),
    });
    this.session = new SessionClient(sessionId, participantName());
    this.session.addEventListener('state', (e) => this.onState(e.detail.state, e.detail.frame));
    this.session.addEventListener('participants', (e) => this.showParticipants(e.detail));
    this.session.addEventListener('status', (e) => this.onStatus(e.detail));
    this.session.addEventListener('problem', (e) => showError(e.detail.title, e.detail.detail));
    this.bindControls();
    this.exposeTestHook();
  }

  // Weights frames where the page can blend the basis on the GPU (and the
  // URL does not ask ?mesh=stream); Draco pose stream frames otherwise.
  async run() {
    if (new URLSearchParams(location.search).get('mesh') !== 'stream') {
      try {
        this.basis = await loadBasis(this.gltf, this.viewer.renderer, this.character);
      } catch (e) {
        showError('Posing by Draco meshes', `the morph basis did not load (${e.message})`);
      }
    }
    if (this.basis) {
      // The GPU blends where it can and is a GPU (?blend=gpu|cpu overrides).
      const r = this.viewer.renderer, asked = new URLSearchParams(location.search).get('blend');
      const gpu = canBlend(r, this.basis.count) && (asked === 'gpu' || (asked !== 'cpu' && !softwareRenderer(r)));
      this.viewer.setMorphBasis(this.basis, gpu);
      this.session.mesh = 'weights';
    }
    this.session.connect();
  }

  // A weights frame of another basis (the server's model changed): Draco
  // frames from here on, the page keeps working.
  dropBasis() {
    this.basis = null;
    this.session.mesh = 'stream';
    showError('The character changed on the server', 'posing by Draco meshes; reload the page for the new morph basis');
    this.session.ws?.close(4001, 'new basis');
  }

  // ---- the session ----
  onStatus({ online, code, reason, gone }) {
    const pill = $('connection');
    pill.textContent = online ? 'live' : 'offline';
    pill.classList.toggle('live', online);
    if (online) {
      hideNotice();
      if (this.lostError) { this.lostError.remove(); this.lostError = null; }
    } else if (gone) {
      showNotice('This session was deleted on the server. <a href="/">Start a new session</a>.');
    } else if (!this.lostError) {
      this.lostError = showError('Connection to the server lost', `reconnecting… (${code}${reason ? ' ' + reason : ''})`, { sticky: true });
    }
  }

  async onState(state, frame) {
    const keysChanged = JSON.stringify(state.keyframes) !== JSON.stringify(this.state && this.state.keyframes);
    this.state = state;
    $('undo').disabled = !state.can_undo;
    $('redo').disabled = !state.can_redo;
    if (state.participants) this.showParticipants({ participants: state.participants, you: this.session.you });
    if (keysChanged) {
      this.timeline.setKeys(state.keyframes);
      this.showSelectedKey(this.timeline.selected);
    }
    const arrived = performance.now();
    const pose = state.pose || { feature_points: [], strokes: [] };
    if (frame.format === MESH_WEIGHTS) {
      if (!this.basis || frame.basis !== this.basis.tag) { this.dropBasis(); return; }
      this.shownWeights = frame.weights;
      if (!this.previewing) this.viewer.setWeights(frame.weights, pose.feature_points.map((f) => f.xyz));
      this.showState(state, frame, pose, arrived, performance.now(), keysChanged);
      return;
    }
    let geometry;
    try {
      geometry = await new Promise((resolve, reject) => this.draco.parse(frame.draco, resolve, reject));
      geometry = this.withConnectivity(geometry, frame.format === MESH_STREAM);
    } catch (e) {
      showError('Cannot decode the mesh', String(e && e.message || e));
      return;
    }
    if (state !== this.state) return; // a newer state arrived while decoding
    this.viewer.setGeometry(geometry, pose.feature_points.map((f) => f.xyz));
    this.viewer.render();
    this.showState(state, frame, pose, arrived, performance.now(), keysChanged);
  }

  // All but the face itself: the FPs, strokes, lists, the stroke's timing.
  // faceShown: when the frame with the new face was drawn.
  showState(state, frame, pose, arrived, faceShown, keysChanged) {
    this.meshSeq = state.seq;
    this.lastFaceMs = faceShown - arrived; // a frame's arrival to the new face drawn
    this.meshFormat = frame.format;
    const mine = this.session.you && state.by === this.session.you.id;
    if (mine) this.sketch.clear(); // my inked stroke is now drawn from the state
    this.viewer.setFeaturePoints(pose.feature_points, this.colorOf, new Set(state.pins || []));
    this.viewer.setStrokes(state.input, pose.strokes, this.colorOf, (g) => this.groupColor.get(g) || UNLABELLED);
    this.showStrokes(pose.strokes, state.input.drawn || []);
    this.showPoses(state.poses || []);
    this.applyLayers();
    // My own pose edit ends the preview; others' edits don't stop my playback.
    if (mine && state.edit === 'stroke' && this.strokeSent) this.timeStroke(this.strokeSent, arrived, faceShown);
    if (this.previewing && mine && state.edit && !state.edit.startsWith('keyframe')) this.endPreview();
    else if (this.previewing && keysChanged) this.onTime(this.timeline.time);
  }

  // Pose stream mode (proto/PROTOCOL.md): the full mesh comes on joining, then
  // each pose only as positions in its point order, so its triangles are kept.
  withConnectivity(geometry, positionsOnly) {
    if (!positionsOnly) {
      this.baseIndex = geometry.getIndex();
      return geometry;
    }
    const n = geometry.getAttribute('position').count;
    if (!this.baseIndex || n !== this.baseCount())
      throw new Error(`a pose stream frame of ${n} points does not fit the mesh`);
    geometry.setIndex(this.baseIndex);
    return geometry;
  }

  baseCount() {
    const pos = this.viewer.face.geometry.getAttribute('position');
    return pos ? pos.count : -1;
  }

  // Stroke latency for bench/browser_stroke.mjs: pointer up to the state's
  // arrival (server + network), from there to the frame with the new face
  // drawn (mesh: Draco decode and geometry update, or the weights set for
  // the GPU), and the posed face on screen two frames later (total).
  timeStroke(sent, arrived, decoded) {
    this.strokeSent = null;
    requestAnimationFrame(() => requestAnimationFrame(() => {
      this.lastStrokeTiming = { server: arrived - sent, mesh: decoded - arrived, total: performance.now() - sent };
    }));
  }

  edit(msg) {
    return this.session.edit(msg).catch((e) => {
      showError(e.error || 'Edit refused', e.message);
      this.sketch.clear();
      return null;
    });
  }

  // A dragged FP: one drag_fp edit in flight at a time, the latest position
  // waiting behind it (the face follows at the server's rate; the last wins).
  dragTo(id, x, y) {
    if (this.previewing) this.endPreview();
    const name = this.viewer.viewName(), basis = this.viewer.basis();
    const to = this.viewer.clientToUV(x, y, basis).map((c) => Math.round(c * 1e4) / 1e4);
    // One pointer drag is one gesture: the server keeps it as one undo step.
    if (!this.dragGesture || this.dragGesture.id !== id || this.dragGesture.ended)
      this.dragGesture = { id, n: (this.dragGesture ? this.dragGesture.n : 0) + 1 };
    this.dragNext = { type: 'drag_fp', id, to, view: name || basis, gesture: `${this.session.you ? this.session.you.id : 0}-${this.dragGesture.n}` };
    if (this.dragging) return;
    this.dragging = (async () => {
      while (this.dragNext) {
        const msg = this.dragNext;
        this.dragNext = null;
        await this.edit(msg);
      }
      this.dragging = null;
    })();
  }

  // A legend entry pins its group's FPs (or unpins them when all are pinned).
  togglePinGroup(group) {
    const ids = [...this.fpGroup].filter(([, g]) => g === group).map(([id]) => id);
    const pins = new Set((this.state && this.state.pins) || []);
    this.edit({ type: ids.every((id) => pins.has(id)) ? 'unpin' : 'pin', ids });
  }

  togglePin(id) {
    const pinned = this.state && (this.state.pins || []).includes(id);
    this.edit({ type: pinned ? 'unpin' : 'pin', ids: [id] });
  }

  // A finished pointer stroke: into the current view's plane, then a `stroke` edit.
  stroke(clientPoints) {
    if (this.previewing) this.endPreview();
    const name = this.viewer.viewName();
    const basis = this.viewer.basis();
    const uv = clientPoints.map(([x, y]) => this.viewer.clientToUV(x, y, basis).map((c) => Math.round(c * 1e4) / 1e4));
    // Drop repeated points (a pointer held still), which add nothing.
    const points = uv.filter((p, i) => i === 0 || p[0] !== uv[i - 1][0] || p[1] !== uv[i - 1][1]);
    if (points.length < 2) return this.sketch.clear();
    this.strokeSent = performance.now();
    // Keep (the session's default): the stroke edits its region, the rest stays.
    const rest = $('whole-face').checked ? { rest: 'infer' } : {};
    this.edit({ type: 'stroke', view: name || basis, strokes: [points], ...rest });
  }

  // ---- panels ----
  showParticipants({ participants, you }) {
    $('participants').replaceChildren(...participants.map((p) => {
      const li = document.createElement('li');
      li.textContent = p.name + (you && p.id === you.id ? ' (you)' : '');
      li.classList.toggle('me', !!(you && p.id === you.id));
      return li;
    }));
  }

  // The input's strokes, each with its reading, a menu of the others, and ×;
  // below them, fainter, the earlier edits' strokes (already part of the pose).
  showStrokes(strokes, drawn = []) {
    const list = $('stroke-list');
    const earlier = drawn.slice().reverse().map((d) => {
      const li = document.createElement('li');
      li.className = 'stroke-item earlier';
      li.innerHTML = `<i style="background:${d.group ? this.groupColor.get(d.group) : UNLABELLED}"></i> `;
      li.append(`${d.group || 'unlabelled'} (earlier)`);
      return li;
    });
    if (!strokes.length && earlier.length) return list.replaceChildren(...earlier);
    if (!strokes.length) {
      list.innerHTML = '<li class="hint">none yet: draw on the face</li>';
      return;
    }
    const reading = (a) => `${a.group} ${this.fpName.get(a.first) || a.first} → ${this.fpName.get(a.last) || a.last}`;
    list.replaceChildren(...strokes.map((s, i) => {
      const li = document.createElement('li');
      const col = s.group ? this.groupColor.get(s.group) : UNLABELLED;
      li.innerHTML = `<i style="background:${col}"></i> `;
      const alts = s.alternatives || [];
      if (alts.length > 1) {
        const menu = document.createElement('select');
        menu.className = 'reading';
        menu.title = 'Read this stroke as another feature';
        alts.forEach((a, k) => menu.append(new Option(reading(a), String(k), k === 0, k === 0)));
        menu.onchange = () => {
          const a = alts[Number(menu.value)];
          this.edit({ type: 'relabel', index: i, label: { group: a.group, first: a.first, last: a.last } });
        };
        li.append(menu);
      } else {
        li.append(`${s.group || 'unlabelled'}: ` + (s.placed.map((p) => this.fpName.get(p.id) || p.id).join(', ') || 'no FP placed'));
      }
      const del = document.createElement('button');
      del.className = 'delete-stroke';
      del.textContent = '×';
      del.title = 'Delete this stroke';
      del.onclick = () => this.edit({ type: 'delete_stroke', index: i });
      li.append(del);
      li.className = 'stroke-item';
      return li;
    }), ...earlier);
  }

  showPoses(poses) {
    const list = $('pose-list');
    if (!poses.length) {
      list.innerHTML = '<li class="hint">no saved poses</li>';
      return;
    }
    list.replaceChildren(...poses.map((name) => {
      const li = document.createElement('li');
      li.className = 'pose-item';
      const label = document.createElement('span');
      label.textContent = name;
      li.append(label);
      const rename = () => {
        const to = (prompt(`Rename "${name}" to`, name) || '').trim();
        if (to && to !== name) this.edit({ type: 'rename_pose', name, to });
      };
      for (const [text, title, act] of [
        ['Apply', 'Make this the current pose', () => this.edit({ type: 'apply_pose', name })],
        ['Key', 'Keyframe this pose at the playhead', () => this.addKeyframe(name)],
        ['✎', 'Rename this pose', rename],
        ['×', 'Delete this pose', () => this.edit({ type: 'delete_pose', name })]]) {
        const b = document.createElement('button');
        b.textContent = text;
        b.title = title;
        b.onclick = act;
        li.append(b);
      }
      return li;
    }));
  }

  showViewName() {
    const name = this.viewer.viewName();
    $('view-name').textContent = name ? name + ' view' : 'current view (orthographic)';
  }

  applyLayers() {
    this.viewer.setLayers({ fps: $('show-fps').checked && !this.previewing, labels: $('show-labels').checked && !this.previewing });
    this.viewer.strokeLayer.visible = this.viewer.drawnLayer.visible = !this.previewing;
  }

  setTool(tool) {
    this.tool = tool;
    this.viewer.setTool(tool);
    $('tool-sketch').classList.toggle('on', tool === 'sketch');
    $('tool-points').classList.toggle('on', tool === 'points');
    $('tool-orbit').classList.toggle('on', tool === 'orbit');
    $('ink').classList.toggle('orbit', tool === 'orbit');
    $('ink').classList.toggle('points', tool === 'points');
  }

  // ---- keyframes and animation ----
  async addKeyframe(pose) {
    const t = this.timeline.time;
    const ack = await this.edit({ type: 'keyframe_add', time: t, ...(pose ? { pose } : {}) });
    if (ack) this.timeline.setTime(Math.round((t + 1) * FPS) / FPS); // ready for the next pose
  }

  // The selected keyframe's interpolation and easing, in the transport bar.
  showSelectedKey(id) {
    const key = id === null || !this.state ? null : this.state.keyframes.find((k) => k.id === id);
    for (const el of ['key-delete', 'key-interp', 'key-ease']) $(el).disabled = !key;
    if (key) {
      $('key-interp').value = key.interpolation || 'spline';
      $('key-ease').value = key.ease || 'none';
    }
  }

  deleteKeyframe() {
    if (this.timeline.selected !== null) this.edit({ type: 'keyframe_delete', id: this.timeline.selected });
  }

  // The session's animation, fetched again only when the keyframes change:
  // with the morph basis, the keyframes' weights and each frame's blend of
  // them (played on the face itself); otherwise glTF morph targets (a scene
  // of its own).
  async loadAnimation() {
    const key = JSON.stringify(this.state.keyframes);
    if (this.animation && this.animation.key === key) return this.animation;
    if (this.loading && this.loading.key === key) return this.loading.promise;
    const promise = this.basis ? this.loadAnimationWeights(key) : (async () => {
      const reply = await api(`/v1/sessions/${encodeURIComponent(this.sessionId)}/animation.glb?fps=${FPS}`);
      const gltf = await this.gltf.parseAsync(await reply.arrayBuffer(), '');
      const mixer = new THREE.AnimationMixer(gltf.scene);
      const action = mixer.clipAction(gltf.animations[0]);
      action.setLoop(THREE.LoopOnce, 1);
      action.clampWhenFinished = true;
      action.play();
      let mesh = null;
      gltf.scene.traverse((o) => { if (o.isMesh) mesh = o; });
      this.animation = { key, scene: gltf.scene, mixer, action, mesh };
      return this.animation;
    })();
    this.loading = { key, promise };
    try {
      return await promise;
    } finally {
      if (this.loading && this.loading.promise === promise) this.loading = null;
    }
  }

  async loadAnimationWeights(key) {
    const reply = await api(`/v1/sessions/${encodeURIComponent(this.sessionId)}/animation?fps=${FPS}&mesh=weights`,
      { headers: { Accept: 'application/json' } });
    const doc = await reply.json();
    if (doc.basis !== this.basis.tag) throw new Error('the animation is of another basis: reload the page');
    const keys = doc.keyframe_weights.map((w) => Float32Array.from(w));
    this.animation = { key, frames: doc.frames, keys, blend: null };
    return this.animation;
  }

  // The frame at time t (held before the first and after the last): its
  // blend of the keyframes and the face's weights Σ blend_k · keyframe_k.
  animationFrame(anim, t) {
    const f = anim.frames;
    let i = 0;
    while (i + 1 < f.length && f[i + 1].time <= t + 1e-9) i++;
    const w = new Float32Array(this.basis.count);
    f[i].blend.forEach((b, k) => { const kw = anim.keys[k]; for (let j = 0; j < w.length; j++) w[j] += b * kw[j]; });
    return { blend: f[i].blend, weights: w };
  }

  async onTime(t) {
    if (!this.state || this.state.keyframes.length < 2) {
      if (this.previewing) this.endPreview(); // nothing left to preview
      return;
    }
    let anim;
    try {
      anim = await this.loadAnimation();
    } catch (e) {
      this.timeline.pause();
      showError('Cannot load the animation', e.message);
      return;
    }
    if (anim.frames) { // on the face, by the basis
      if (!this.previewing) {
        this.previewing = true;
        $('preview-badge').hidden = false;
        this.applyLayers();
      }
      const { blend, weights } = this.animationFrame(anim, this.timeline.time);
      anim.blend = blend;
      this.viewer.setWeights(weights);
      if (this.onFrameShown) this.onFrameShown(this.timeline.time, blend);
      return;
    }
    if (!this.previewing || this.viewer.preview !== anim.scene) {
      this.previewing = true;
      this.viewer.setPreview(anim.scene);
      $('preview-badge').hidden = false;
      this.applyLayers();
    }
    // A LoopOnce action that reaches its end pauses itself (clampWhenFinished),
    // and a paused action ignores setTime: it would show the first keyframe
    // for ever after the first loop or a scrub to the end. Unpause it first.
    anim.action.paused = false;
    anim.mixer.setTime(this.timeline.time);
    if (this.onFrameShown && anim.mesh) this.onFrameShown(this.timeline.time, anim.mesh.morphTargetInfluences);
    this.viewer.requestRender();
  }

  endPreview() {
    this.timeline.pause();
    this.previewing = false;
    this.viewer.setPreview(null);
    if (this.basis && this.shownWeights) this.viewer.setWeights(this.shownWeights); // the session's pose again
    $('preview-badge').hidden = true;
    this.applyLayers();
  }

  togglePlay() {
    if (this.timeline.playing) return this.timeline.pause();
    if (!this.timeline.play()) showError('Nothing to play', 'add at least two keyframes (K) at different times');
  }

  // ---- export ----
  async exportPose(accept, name) {
    if (!this.state || !this.state.pose) return;
    // The session's own mesh (a pose of region edits is not its FPs posed
    // again); glTF plain, in metres, for pipelines without Draco.
    const plain = accept === 'model/gltf-binary' ? '?gltf=plain' : '';
    try {
      const reply = await api(`/v1/sessions/${encodeURIComponent(this.sessionId)}/mesh${plain}`,
        { headers: { Accept: accept } });
      download(await reply.blob(), name);
    } catch (e) {
      showError('Export failed', e.message);
    }
  }

  async exportAnimation() {
    if (!this.state || this.state.keyframes.length < 1) return showError('Nothing to export', 'add keyframes first (K)');
    try {
      const reply = await api(`/v1/sessions/${encodeURIComponent(this.sessionId)}/animation.glb?fps=${FPS}`);
      download(await reply.blob(), `${this.character.id}-animation.glb`);
    } catch (e) {
      showError('Export failed', e.message);
    }
  }

  // ---- input ----
  bindControls() {
    $('tool-sketch').onclick = () => this.setTool('sketch');
    $('tool-points').onclick = () => this.setTool('points');
    $('tool-orbit').onclick = () => this.setTool('orbit');
    for (const b of document.querySelectorAll('[data-view]')) b.onclick = () => this.viewer.setView(b.dataset.view);
    $('undo').onclick = () => this.edit({ type: 'undo' });
    $('redo').onclick = () => this.edit({ type: 'redo' });
    $('reset').onclick = () => this.edit({ type: 'clear' });
    $('mirror-left').onclick = () => this.edit({ type: 'mirror', to: 'left' });
    $('mirror-right').onclick = () => this.edit({ type: 'mirror', to: 'right' });
    $('pose-save').onsubmit = async (e) => {
      e.preventDefault();
      const name = $('pose-name').value.trim();
      if (!name) return;
      if (await this.edit({ type: 'save_pose', name })) $('pose-name').value = '';
    };
    $('show-fps').onchange = $('show-labels').onchange = () => this.applyLayers();
    $('export-obj').onclick = () => this.exportPose('model/obj', `${this.character.id}-pose.obj`);
    $('export-glb').onclick = () => this.exportPose('model/gltf-binary', `${this.character.id}-pose.glb`);
    $('export-anim').onclick = () => this.exportAnimation();
    $('play').onclick = () => this.togglePlay();
    $('key-add').onclick = () => this.addKeyframe();
    $('key-delete').onclick = () => this.deleteKeyframe();
    $('key-interp').onchange = $('key-ease').onchange = () => {
      const id = this.timeline.selected;
      if (id !== null) this.edit({ type: 'keyframe_set', id, interpolation: $('key-interp').value, ease: $('key-ease').value });
    };
    $('share').onclick = async () => {
      $('share-url').select();
      try { await navigator.clipboard.writeText(location.href); } catch { /* selected for copying by hand */ }
    };
    // A clicked button keeps no focus, so Space plays instead of clicking it again.
    document.addEventListener('click', (e) => { const b = e.target.closest('button'); if (b) b.blur(); });
    const views = { 1: 'front', 2: 'left', 3: 'right', 4: 'top' };
    window.addEventListener('keydown', (e) => {
      if (e.target.closest('input, select, textarea') || e.ctrlKey || e.metaKey || e.altKey) return;
      const k = e.key;
      if (k === 'z' || k === 'Z') this.edit({ type: e.shiftKey ? 'redo' : 'undo' });
      else if (k === 'y') this.edit({ type: 'redo' });
      else if (k === 'k') this.addKeyframe();
      else if (k === ' ') this.togglePlay();
      else if (k === 'r') this.edit({ type: 'clear' });
      else if (k === 'Delete' || k === 'Backspace') this.deleteKeyframe();
      else if (k === 's') this.setTool('sketch');
      else if (k === 'o') this.setTool('orbit');
      else if (k === 'd') this.setTool('points');
      else if (k === 'f') { $('show-fps').checked = !$('show-fps').checked; this.applyLayers(); }
      else if (k === 'l') { $('show-labels').checked = !$('show-labels').checked; this.applyLayers(); }
      else if (k === 'w') $('whole-face').checked = !$('whole-face').checked;
      else if (k === 'm') this.edit({ type: 'mirror', to: 'left' });
      else if (k === 'M') this.edit({ type: 'mirror', to: 'right' });
      else if (k === 'p') { if (this.state && this.state.pins.length) this.edit({ type: 'unpin', ids: this.state.pins }); }
      else if (k === '?') $('help').hidden = !$('help').hidden;
      else if (k === 'Escape') { if (this.previewing) this.endPreview(); this.sketch.cancel(); $('help').hidden = true; }
      else if (views[k]) this.viewer.setView(views[k]);
      else return;
      e.preventDefault();
    });
  }

  // window.sketchface: read-only probes for the browser tests (tests/browser/).
  exposeTestHook() {
    const app = this;
    const shown = []; // the last 1000, each numbered (n) from the page's first
    let count = 0;
    this.onFrameShown = (time, weights) => {
      shown.push({ n: count++, time, playing: app.timeline.playing, weights: Array.from(weights) });
      if (shown.length > 1000) shown.shift();
    };
    window.sketchface = {
      get seq() { return app.meshSeq; },
      get meshFormat() { return app.meshFormat; }, // 1 full Draco mesh, 3 pose stream, 4 weights
      get lastFaceMs() { return app.lastFaceMs; }, // a pose frame's arrival to its face drawn
      get blend() { return app.viewer.blend; }, // weights blended on the 'gpu' or the 'cpu' (null: Draco)
      // The posed positions against a raw mesh (OBJ order, float32 xyz): the largest difference.
      async diffFromRaw(url) {
        const raw = new Float32Array(await (await fetch(url, { headers: { Accept: 'application/octet-stream' } })).arrayBuffer());
        const a = app.viewer.positions();
        if (a.length !== raw.length) return Infinity;
        let m = 0;
        for (let i = 0; i < a.length; i++) m = Math.max(m, Math.abs(a[i] - raw[i]));
        return m;
      },
      get state() { return app.state; },
      get dragging() { return !!app.dragging; },
      viewBasis: () => app.viewer.basis(),
      // Stroke i's points as drawn (model cm), and the face's bounding box.
      strokePoints: (i) => Array.from(app.viewer.strokeLayer.children[i].geometry.getAttribute('position').array),
      faceBox: () => {
        const b = new THREE.Box3().setFromArray(app.viewer.positions());
        return { min: b.min.toArray(), max: b.max.toArray() };
      },
      get previewing() { return app.previewing; },
      project: (x, y, z) => app.viewer.project(x, y, z),
      featurePoint: (id) => app.state.pose.feature_points.find((f) => f.id === id).xyz,
      vertexCount: () => app.viewer.positions().length / 3,
      // Mesh comparisons stay in the page (copying 28 000 floats out is slow).
      snapshot(name) { (this.snapshots ||= {})[name] = app.viewer.positions().slice(); },
      diffFrom(name) {
        const a = app.viewer.positions(), b = this.snapshots[name];
        let m = 0;
        for (let i = 0; i < a.length; i++) m = Math.max(m, Math.abs(a[i] - b[i]));
        return m;
      },
      meshHash() { // FNV-1a over the position bytes
        const a = app.viewer.positions();
        const u = new Uint32Array(a.buffer, a.byteOffset, a.length);
        let h = 0x811c9dc5;
        for (let i = 0; i < u.length; i++) h = Math.imul(h ^ u[i], 16777619) >>> 0;
        return h.toString(16) + ':' + u.length;
      },
      opaquePixels: () => app.viewer.opaquePixels(),
      inkShown: () => !!(app.sketch.pending || app.sketch.active),
      get lastPointerType() { return app.sketch.lastPointerType; },
      get lastStrokeTiming() { return app.lastStrokeTiming; },
      labelledPointsShown: () => (app.viewer.labelLayer.visible
        ? app.viewer.labelLayer.children.reduce((n, p) => n + p.userData.labelled, 0) : 0),
      // The preview frames the page has shown (time, weights), oldest first,
      // so a test decides from what was played, not from when it looked.
      shownFrames: () => shown.slice(),
      animation: () => ({
        playing: app.timeline.playing, time: app.timeline.time, frame: app.timeline.frame,
        weights: !app.animation ? null : app.animation.mesh ? Array.from(app.animation.mesh.morphTargetInfluences)
          : app.animation.blend ? Array.from(app.animation.blend) : null,
      }),
    };
  }
}
