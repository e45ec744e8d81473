// The SFP_POSE_REPLY frame a session pushes after each state
// (proto/PROTOCOL.md): a 16-byte header, then the pose reply payload. Only
// what the page needs is returned; the FPs and labels also come in the JSON
// state, so the frame is walked to find the mesh: the morph basis's weights
// (format 4, ?mesh=weights), a full Draco mesh (format 1, on joining) or a
// pose stream frame (format 3: positions only, a Draco point cloud in the
// full mesh's point order).
const MAGIC = 0x50464b53; // "SKFP" little-endian
const POSE_REPLY = 0x82;
export const MESH_DRACO = 1;
export const MESH_STREAM = 3;
export const MESH_WEIGHTS = 4;

// Format 4's bytes: u32 basis tag, u16 n_targets, u16 n_runs, then per run
// u16 first, u16 count and count float32 weights; zero elsewhere.
function parseWeights(dv, at, size) {
  const end = at + size;
  if (size < 8) throw new Error('truncated weights');
  const basis = dv.getUint32(at, true).toString(16).padStart(8, '0');
  const n = dv.getUint16(at + 4, true), runs = dv.getUint16(at + 6, true);
  const weights = new Float32Array(n);
  let p = at + 8, next = 0;
  for (let r = 0; r < runs; r++) {
    if (p + 4 > end) throw new Error('truncated weights');
    const first = dv.getUint16(p, true), count = dv.getUint16(p + 2, true);
    p += 4;
    if (first < next || first + count > n || p + 4 * count > end) throw new Error('bad weights run');
    for (let i = 0; i < count; i++) weights[first + i] = dv.getFloat32(p + 4 * i, true);
    p += 4 * count;
    next = first + count;
  }
  if (p !== end) throw new Error('trailing bytes after the weights');
  return { basis, weights };
}

export function parsePoseReply(buffer) {
  const dv = new DataView(buffer);
  let at = 0;
  const need = (n) => {
    if (at + n > dv.byteLength) throw new Error('truncated pose frame');
  };
  need(16);
  if (dv.getUint32(0, true) !== MAGIC) throw new Error('not a sketchface frame');
  if (dv.getUint8(4) !== 1) throw new Error('unsupported protocol version ' + dv.getUint8(4));
  if (dv.getUint8(5) !== POSE_REPLY) throw new Error('unexpected frame type 0x' + dv.getUint8(5).toString(16));
  const requestId = dv.getUint32(8, true), length = dv.getUint32(12, true);
  if (16 + length !== dv.byteLength) throw new Error('pose frame length does not match the message');
  at = 16;
  need(4);
  const component = dv.getUint16(at, true), nFeatures = dv.getUint16(at + 2, true);
  at += 4 + nFeatures * 12 + 16;
  need(2);
  const nStrokes = dv.getUint16(at, true);
  at += 2;
  for (let s = 0; s < nStrokes; s++) {
    need(4);
    const nPoints = dv.getUint32(at, true);
    at += 4 + 2 * nPoints;
    need(2);
    at += 2 + 10 * dv.getUint16(at, true);
  }
  need(5);
  const format = dv.getUint8(at), size = dv.getUint32(at + 1, true);
  at += 5;
  need(size);
  if (format === MESH_WEIGHTS)
    return { requestId, component, nFeatures, format, ...parseWeights(dv, at, size) };
  if (format !== MESH_DRACO && format !== MESH_STREAM)
    throw new Error('the pose frame carries no mesh (format ' + format + ')');
  return { requestId, component, nFeatures, format, draco: buffer.slice(at, at + size) };
}
