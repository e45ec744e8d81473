"""basis.glb (server/formats/basis_glb.h) read with the standard library:
the neutral, each target's positions (dense or sparse accessors) and the
mesh a weight vector gives. Written from the glTF spec, not the server's
code, so that the tests check the file a viewer reads."""
import json
import math
import struct


class Basis:
    def __init__(self, glb):
        magic, version, total = struct.unpack_from("<III", glb, 0)
        assert magic == 0x46546C67 and version == 2 and total == len(glb)
        n, kind = struct.unpack_from("<II", glb, 12)
        assert kind == 0x4E4F534A
        self.doc = json.loads(glb[20:20 + n])
        bn, bkind = struct.unpack_from("<II", glb, 20 + n)
        assert bkind == 0x004E4942
        self.bin = glb[28 + n:28 + n + bn]
        prim = self.doc["meshes"][0]["primitives"][0]
        self.neutral = self.floats(prim["attributes"]["POSITION"])
        self.targets = prim["targets"]
        self.extras = self.doc["meshes"][0]["extras"]
        ours = self.extras.get("sketchface", {})  # basis.glb's; other glTFs have none
        self.tag = ours.get("basis")
        self.blocks = ours.get("blocks")

    def view(self, index, fmt, count):
        v = self.doc["bufferViews"][index]
        assert struct.calcsize("<" + fmt) * count <= v["byteLength"]
        return struct.unpack_from("<%d%s" % (count, fmt), self.bin, v.get("byteOffset", 0))

    def values(self, accessor):
        """An accessor's stored values: (indices, values), indices the
        vertices a sparse accessor gives (None: dense, every element)."""
        a = self.doc["accessors"][accessor]
        n = {"VEC3": 3, "SCALAR": 1}[a["type"]]
        if "sparse" not in a:
            return None, self.view(a["bufferView"], "f", n * a["count"])
        assert "bufferView" not in a, "a sparse accessor on zeros"
        s = a["sparse"]
        assert s["indices"]["componentType"] == 5125
        idx = self.view(s["indices"]["bufferView"], "I", s["count"])
        assert list(idx) == sorted(set(idx)), "sparse indices strictly increase"
        return idx, self.view(s["values"]["bufferView"], "f", n * s["count"])

    def floats(self, accessor):
        """An accessor's float values, flat (sparse ones expanded)."""
        a = self.doc["accessors"][accessor]
        n = {"VEC3": 3, "SCALAR": 1}[a["type"]]
        idx, vals = self.values(accessor)
        if idx is None:
            return list(vals)
        out = [0.0] * (n * a["count"])
        for i, v in enumerate(idx):
            out[n * v:n * v + n] = vals[n * i:n * i + n]
        return out

    def error(self, weights, reference, step=5):
        """The largest distance from neutral + Σ w_t target_t to reference (a
        list of xyz, OBJ order) over every step-th vertex: the rebuild is
        pure Python, and every fifth vertex covers every region's support."""
        assert len(weights) == len(self.targets)
        picked = range(0, len(self.neutral) // 3, step)
        out = {v: list(self.neutral[3 * v:3 * v + 3]) for v in picked}
        for w, t in zip(weights, self.targets):
            if w == 0.0:
                continue
            idx, vals = self.values(t["POSITION"])
            pairs = enumerate(idx) if idx is not None else ((v, v) for v in picked)
            for i, v in pairs:
                if v % step == 0:
                    o = out[v]
                    o[0] += w * vals[3 * i]
                    o[1] += w * vals[3 * i + 1]
                    o[2] += w * vals[3 * i + 2]
        return max(math.dist(out[v], reference[v]) for v in picked)


def decode_runs(mesh, n_targets):
    """SFP_MESH_WEIGHTS bytes (proto/PROTOCOL.md): (tag, dense weights)."""
    tag, n, runs = struct.unpack_from("<IHH", mesh, 0)
    assert n == n_targets, (n, n_targets)
    w, at, end = [0.0] * n, 8, 0
    for _ in range(runs):
        first, count = struct.unpack_from("<HH", mesh, at)
        assert first >= end and first + count <= n
        w[first:first + count] = struct.unpack_from("<%df" % count, mesh, at + 4)
        at += 4 + 4 * count
        end = first + count
    assert at == len(mesh), "no trailing bytes"
    return "%08x" % tag, w
