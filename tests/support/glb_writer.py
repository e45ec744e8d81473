"""A glTF binary with morph targets, written from the glTF 2.0 spec with the
standard library: what Blender exports for a mesh with shape keys (the base
mesh the neutral, one target per shape key, names in
mesh.extras.targetNames). Positions in metres, as glTF has them."""
import json
import struct


def _pad(b, byte=b"\0"):
    return b + byte * (-len(b) % 4)


def morph_glb(neutral, targets, triangles, names=None, uvs=None):
    """neutral: [(x, y, z)] in metres; targets: a list of displacement lists
    like it; triangles: [(a, b, c)] vertex indices; names: one per target;
    uvs: [(u, v)] per vertex (TEXCOORD_0), or None."""
    n = len(neutral)
    bin_ = b""
    views, accessors = [], []

    def add(data, count, kind, ctype, minmax=None):
        nonlocal bin_
        views.append({"buffer": 0, "byteOffset": len(bin_), "byteLength": len(data)})
        bin_ = _pad(bin_ + data)
        acc = {"bufferView": len(views) - 1, "componentType": ctype, "count": count, "type": kind}
        if minmax:
            acc["min"], acc["max"] = minmax
        accessors.append(acc)
        return len(accessors) - 1

    def vec3(points):
        lo = [min(p[k] for p in points) for k in range(3)]
        hi = [max(p[k] for p in points) for k in range(3)]
        return add(struct.pack("<%df" % (3 * len(points)), *[c for p in points for c in p]),
                   len(points), "VEC3", 5126, (lo, hi))

    pos = vec3(neutral)
    flat = [i for t in triangles for i in t]
    idx = add(struct.pack("<%dI" % len(flat), *flat), len(flat), "SCALAR", 5125)
    prim = {"attributes": {"POSITION": pos}, "indices": idx, "mode": 4}
    if uvs:
        prim["attributes"]["TEXCOORD_0"] = add(
            struct.pack("<%df" % (2 * len(uvs)), *[c for t in uvs for c in t]), len(uvs), "VEC2", 5126)
    if targets:
        prim["targets"] = [{"POSITION": vec3(t)} for t in targets]
    mesh = {"primitives": [prim]}
    if targets:
        mesh["weights"] = [0.0] * len(targets)
        if names:
            mesh["extras"] = {"targetNames": list(names)}
    doc = {"asset": {"version": "2.0", "generator": "sketchface tests"},
           "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}], "meshes": [mesh],
           "buffers": [{"byteLength": len(bin_)}], "bufferViews": views, "accessors": accessors}
    js = _pad(json.dumps(doc).encode(), b" ")
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(bin_), 0x004E4942) + bin_
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body
