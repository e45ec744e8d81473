// The character's morph basis (GET /v1/characters/{id}/basis.glb,
// docs/morph-weights.md): the neutral face with one morph target per basis
// column. A session's weights frame then poses the face on the GPU (three.js
// blends the targets in the vertex shader from morphTargetInfluences); the
// posed positions are blended on the CPU only when something reads them
// (raycasts that put strokes on the skin, the test probes).
import * as THREE from 'three';

export class MorphBasis {
  // scales: the compressed file's per-target scale (a weight w drives target
  // t as w·scales[t]: its values are stored divided by it), or null.
  constructor(geometry, tag, blocks, scales) {
    this.geometry = geometry;
    this.tag = tag;
    this.blocks = blocks;
    this.scales = scales;
    // The targets as float cm for the CPU's blend (normalized int16 expanded).
    this.targets = geometry.morphAttributes.position.map((a, t) => {
      if (!a.normalized && !scales) return a.array;
      const out = new Float32Array(a.count * 3), s = scales ? scales[t] : 1;
      for (let i = 0; i < a.count; i++) {
        out[3 * i] = a.getX(i) * s;
        out[3 * i + 1] = a.getY(i) * s;
        out[3 * i + 2] = a.getZ(i) * s;
      }
      return out;
    });
    this.count = this.targets.length;
    // Where each target is not zero (a region's targets touch part of the face).
    this.spans = this.targets.map((t) => {
      let lo = 0, hi = t.length;
      while (lo < hi && t[lo] === 0) lo++;
      while (hi > lo && t[hi - 1] === 0) hi--;
      return [lo, hi];
    });
  }

  // The GPU's influence of target t for weight w.
  influence(t, w) { return this.scales ? w * this.scales[t] : w; }

  // neutral + Σ w_t target_t as a new Float32Array.
  positions(weights) {
    const out = this.geometry.getAttribute('position').array.slice();
    for (let t = 0; t < this.count; t++) {
      const w = weights[t];
      if (w === 0) continue;
      const a = this.targets[t], [lo, hi] = this.spans[t];
      for (let i = lo; i < hi; i++) out[i] += w * a[i];
    }
    return out;
  }
}

// Whether the WebGL context renders in software (SwiftShader, llvmpipe):
// there the vertex shader's loop over every target costs a frame's time
// (about 150 ms a frame for 300 targets, measured), and the page blends the
// weights on the CPU instead (a few ms), as it uploads a Draco frame's.
export function softwareRenderer(renderer) {
  const gl = renderer.getContext();
  const info = gl.getExtension('WEBGL_debug_renderer_info');
  const name = info ? String(gl.getParameter(info.UNMASKED_RENDERER_WEBGL)) : '';
  return /swiftshader|llvmpipe|softpipe|software/i.test(name);
}

// Whether this WebGL context can blend n targets in its vertex shader: one
// uniform per influence and one texture layer per target.
export function canBlend(renderer, n) {
  const gl = renderer.getContext();
  return typeof WebGL2RenderingContext !== 'undefined' && gl instanceof WebGL2RenderingContext &&
    gl.getParameter(gl.MAX_VERTEX_UNIFORM_VECTORS) >= n + 256 &&
    gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS) >= n;
}

// The basis of character (its JSON's "basis": {tag, targets, url}), or null
// where the page cannot use it (no basis, a context that cannot blend it,
// a file that does not load): the caller then asks for Draco frames.
export async function loadBasis(gltfLoader, renderer, character) {
  const info = character.basis;
  if (!info) return null;
  // The compressed variant (EXT_meshopt_compression: about 40 % of the bytes).
  const gltf = await gltfLoader.loadAsync(info.url + (info.url.includes('?') ? '&' : '?') + 'compress=meshopt');
  let mesh = null;
  gltf.scene.traverse((o) => { if (o.isMesh && !mesh) mesh = o; });
  const extras = mesh && mesh.userData.sketchface;
  if (!extras || extras.basis !== info.tag || !mesh.geometry.morphAttributes.position ||
      mesh.geometry.morphAttributes.position.length !== info.targets)
    throw new Error('basis.glb does not match the character');
  mesh.geometry.computeBoundingBox();
  mesh.geometry.computeBoundingSphere();
  return new MorphBasis(mesh.geometry, extras.basis, extras.blocks, extras.targetScales || null);
}

// A mesh to raycast against: positions as given, the basis's triangles.
export function pickMesh(basis, positions) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(positions, 3));
  g.setIndex(basis.geometry.getIndex());
  g.computeBoundingSphere();
  return new THREE.Mesh(g, new THREE.MeshBasicMaterial({ side: THREE.DoubleSide }));
}
