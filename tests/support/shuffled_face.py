"""A face of a topology no bundled character has, for the tests of the FP
proposal (standard library): the two bundled faces blended half and half,
pose for pose, as glTF shape keys (metres), its vertices in a shuffled
order. The FPs the artists put on both faces sit on the same vertices, so
perm gives where each of them is in the new file.

    python3 shuffled_face.py CHARACTERS_DIR OUT.glb
"""
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from glb_writer import morph_glb  # noqa: E402


def read_obj(path):
    vertices, faces = [], []
    with open(path) as f:
        for line in f:
            if line.startswith("v "):
                vertices.append(tuple(float(x) for x in line.split()[1:4]))
            elif line.startswith("f "):
                faces.append([int(x.split("/")[0]) - 1 for x in line.split()[1:]])
    return vertices, faces


def shuffled_face_glb(characters, seed=3):
    """Returns the glb and perm (perm[bundled vertex] = its index in the glb)."""
    folder = os.path.join(characters, "ict-generic")
    other = os.path.join(characters, "ict-identity-b")
    with open(os.path.join(folder, "poses.tsv")) as f:
        rows = [line.rstrip("\n").split("\t") for line in f][1:]  # index, name, file, ...
    poses, faces = [], None
    for row in rows:
        a, faces = read_obj(os.path.join(folder, row[2]))
        b, _ = read_obj(os.path.join(other, row[2]))
        poses.append([tuple(0.5 * (p + q) for p, q in zip(u, v)) for u, v in zip(a, b)])
    n = len(poses[0])
    perm = list(range(n))
    random.Random(seed).shuffle(perm)

    def moved(pose):
        out = [None] * n
        for v, p in enumerate(pose):
            out[perm[v]] = (p[0] / 100.0, p[1] / 100.0, p[2] / 100.0)
        return out

    neutral = moved(poses[0])
    targets = [[tuple(a - b for a, b in zip(p, q)) for p, q in zip(moved(pose), neutral)]
               for pose in poses[1:]]
    tris = [(perm[f[0]], perm[f[k]], perm[f[k + 1]]) for f in faces for k in range(1, len(f) - 1)]
    return morph_glb(neutral, targets, tris, [row[1] for row in rows[1:]]), perm


if __name__ == "__main__":
    glb, _ = shuffled_face_glb(sys.argv[1])
    with open(sys.argv[2], "wb") as f:
        f.write(glb)
