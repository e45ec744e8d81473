#!/usr/bin/env python3
"""Strokes that meet mid-lip: over every training pose of a character, the
outer upper lip in two halves from its middle, the outer lower lip whole and
the inner lower lip in two halves (front view, linear through the true FPs at
0.15 cm, noise sigma 0.03 cm), posed with `sketchface pose`; prints how many
of the drawn FPs the labelling missed. The synthetic-stroke study never draws
two strokes sharing a middle FP; this checks that drawing style (README,
Accuracy: the shared-end cost that was tried and dropped).
  bench/split_strokes.py BUILD_DIR MODEL.skm [CHARACTER_DIR]"""
import json, math, os, random, re, subprocess, sys, tempfile

build, model = sys.argv[1], sys.argv[2]
char = sys.argv[3] if len(sys.argv) > 3 else "characters/ict-generic"
vertex = {}
for line in open(os.path.join(char, "features.tsv")).read().splitlines()[1:]:
    f = line.split("\t")
    if len(f) > 3:
        vertex[f[1]] = int(f[3])
STROKES = [["lip_upper_mid", "lip_peak_r", "lip_upper_r", "lip_corner_r"],
           ["lip_upper_mid", "lip_peak_l", "lip_upper_l", "lip_corner_l"],
           ["lip_corner_r", "lip_lower_r", "lip_lower_mid", "lip_lower_l", "lip_corner_l"],
           ["inner_lower_mid", "inner_lower_r", "inner_corner_r"],
           ["inner_lower_mid", "inner_lower_l", "inner_corner_l"]]

def stroke(v, names, rnd):
    pts = [(v[vertex[n]][0], v[vertex[n]][1]) for n in names]
    out = []
    for a, b in zip(pts, pts[1:]):
        k = max(1, int(math.hypot(b[0] - a[0], b[1] - a[1]) / 0.15))
        for i in range(k):
            t = i / k
            out.append([a[0] + t * (b[0] - a[0]) + rnd.gauss(0, 0.03),
                        a[1] + t * (b[1] - a[1]) + rnd.gauss(0, 0.03)])
    out.append(list(pts[-1]))
    return out

missed = drawn = poses_missing = 0
with tempfile.TemporaryDirectory() as tmp:
    for fn in sorted(os.listdir(os.path.join(char, "poses"))):
        v = [list(map(float, l.split()[1:4])) for l in open(os.path.join(char, "poses", fn))
             if l.startswith("v ")]
        rnd = random.Random(1)
        req = os.path.join(tmp, "s.json")
        json.dump({"view": "front", "strokes": [stroke(v, s, rnd) for s in STROKES]}, open(req, "w"))
        out = subprocess.run([os.path.join(build, "server", "sketchface"), "pose", "--model", model,
                              "--strokes", req, "-o", os.path.join(tmp, "p.obj")],
                             capture_output=True, text=True, check=True).stdout
        lines = [l for l in out.splitlines() if l.startswith("stroke ")]
        m = sum(n not in re.findall(r"\((\w+)\)@", lines[k]) for k, s in enumerate(STROKES) for n in s)
        missed += m
        drawn += sum(map(len, STROKES))
        poses_missing += m > 0
print(f"split strokes: {missed} of {drawn} drawn FPs missed, in {poses_missing} poses")
