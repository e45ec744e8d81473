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

    def floats(self, accessor):
        """An accessor's float values, flat (sparse ones expanded)."""
        a = self.doc["accessors"][accessor]
        n = a["count"] * {"VEC3": 3, "SCALAR": 1}[a["type"]]
        out = list(self.view(a["bufferView"], "f", n)) if "bufferView" in a else [0.0] * n
        if "sparse" in a:
            s = a["sparse"]
            assert s["indices"]["componentType"] == 5125
            idx = self.view(s["indices"]["bufferView"], "I", s["count"])
            vals = self.view(s["values"]["bufferView"], "f", 3 * s["count"])
            assert list(idx) == sorted(set(idx)), "sparse indices strictly increase"
            for i, v in enumerate(idx):
                out[3 * v:3 * v + 3] = vals[3 * i:3 * i + 3]
        return out

    def mesh(self, weights):
        """neutral + Σ w_t target_t, as [x, y, z, ...]."""
        assert len(weights) == len(self.targets)
        out = list(self.neutral)
        for w, t in zip(weights, self.targets):
            if w == 0.0:
                continue
            a = self.doc["accessors"][t["POSITION"]]
            if "sparse" in a:
                s = a["sparse"]
                idx = self.view(s["indices"]["bufferView"], "I", s["count"])
                vals = self.view(s["values"]["bufferView"], "f", 3 * s["count"])
                for i, v in enumerate(idx):
                    for j in range(3):
                        out[3 * v + j] += w * vals[3 * i + j]
            else:
                vals = self.view(a["bufferView"], "f", 3 * a["count"])
                for i, x in enumerate(vals):
                    out[i] += w * x
        return out


    def error(self, weights, reference, step=5):
        """The largest distance from the rebuilt mesh to reference (a list of
        xyz, OBJ order) over every step-th vertex: the rebuild is pure
        Python, and every fifth vertex covers every region's support."""
        n = len(self.neutral) // 3
        picked = range(0, n, step)
        out = {v: list(self.neutral[3 * v:3 * v + 3]) for v in picked}
        for w, t in zip(weights, self.targets):
            if w == 0.0:
                continue
            a = self.doc["accessors"][t["POSITION"]]
            if "sparse" in a:
                s = a["sparse"]
                idx = self.view(s["indices"]["bufferView"], "I", s["count"])
                vals = self.view(s["values"]["bufferView"], "f", 3 * s["count"])
                for i, v in enumerate(idx):
                    if v % step == 0:
                        o = out[v]
                        o[0] += w * vals[3 * i]
                        o[1] += w * vals[3 * i + 1]
                        o[2] += w * vals[3 * i + 2]
            else:
                vals = self.view(a["bufferView"], "f", 3 * a["count"])
                for v in picked:
                    o = out[v]
                    o[0] += w * vals[3 * v]
                    o[1] += w * vals[3 * v + 1]
                    o[2] += w * vals[3 * v + 2]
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
