#!/usr/bin/python3
"""Cross-check our EM against an independent implementation: scikit-learn's
GaussianMixture (same data, same initial parameters, same reg_covar) and its
PCA, whose noise_variance_ and score() are Tipping & Bishop's PPCA.

Usage: crosscheck_sklearn.py EM_TOOL CHARACTERS_DIR
Data: the sketchable feature points of the bundled ict-generic character
(6 FPs x 36 poses, 3-D) for the GMM, its 36 x 138 FP poses for PPCA."""
import subprocess
import sys

import numpy as np
from sklearn.decomposition import PCA
from sklearn.mixture import GaussianMixture

tool, chars = sys.argv[1], sys.argv[2]
failures = 0


def check(name, ok, detail):
    global failures
    print(("ok   " if ok else "FAIL ") + name + ": " + detail)
    failures += 0 if ok else 1


def load_fps(folder):
    rows = [l.split("\t") for l in open(folder + "/features.tsv").read().splitlines()[1:]]
    vertices = [int(r[3]) for r in rows]
    sketch = [int(r[4]) for r in rows]
    poses = [l.split("\t") for l in open(folder + "/poses.tsv").read().splitlines()[1:]]
    P = []
    for p in poses:
        V = np.array([[float(x) for x in l.split()[1:4]]
                      for l in open(folder + "/" + p[2]) if l.startswith("v ")])
        P.append(V[vertices])
    return np.array(P), np.array(sketch, bool)  # poses x FPs x 3


def run(mode, text):
    out = subprocess.run([tool, mode], input=text, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"{tool} {mode} failed ({out.returncode}):\n{out.stderr}")
    return [np.array(l.split(), float) for l in out.stdout.strip().splitlines()]


P, sketch = load_fps(chars + "/ict-generic")

# GMM: one cluster per FP of the right brow and eye, started at the FP means.
fps = np.flatnonzero(sketch)[:7]
X = np.concatenate([P[:, f, :] for f in fps])
k, d = len(fps), 3
# Started off the FP means, with broad overlapping clusters, so EM has work.
shift = np.array([0.4, -0.3, 0.2])
means0 = np.array([P[:, f, :].mean(0) + (1 if i % 2 else -1) * shift for i, f in enumerate(fps)])
covs0 = np.array([np.eye(3) * 0.5 for _ in fps])
w0 = np.full(k, 1.0 / k)
text = f"{len(X)} {d} {k}\n" + "\n".join(" ".join(map(repr, r)) for r in X) + "\n"
text += " ".join(map(repr, w0)) + "\n" + " ".join(map(repr, means0.ravel())) + "\n"
text += " ".join(map(repr, covs0.ravel())) + "\n"
ll, w, mu, cv = run("gmm", text)
sk = GaussianMixture(k, covariance_type="full", reg_covar=1e-6, tol=1e-13, max_iter=2000,
                     weights_init=w0, means_init=means0,
                     precisions_init=np.linalg.inv(covs0)).fit(X)
order = np.argsort(sk.means_[:, 0])
ours = np.argsort(mu.reshape(k, d)[:, 0])
moved = np.abs(sk.means_ - means0).max()
check("GMM EM moved from its start", moved > 1e-3 and sk.n_iter_ > 2,
      f"{sk.n_iter_} sklearn iterations, means moved up to {moved:.3f} cm")
check("GMM mean log-likelihood", abs(ll[0] - sk.score(X)) < 1e-6,
      f"ours {ll[0]:.9f}, sklearn {sk.score(X):.9f}")
check("GMM means", np.allclose(mu.reshape(k, d)[ours], sk.means_[order], atol=1e-5),
      f"max diff {np.abs(mu.reshape(k, d)[ours] - sk.means_[order]).max():.2e} cm")
check("GMM weights", np.allclose(w[ours], sk.weights_[order], atol=1e-5),
      f"max diff {np.abs(w[ours] - sk.weights_[order]).max():.2e}")
check("GMM covariances", np.allclose(cv.reshape(k, d, d)[ours], sk.covariances_[order], atol=1e-6),
      f"max diff {np.abs(cv.reshape(k, d, d)[ours] - sk.covariances_[order]).max():.2e}")

# PPCA against PCA's probabilistic model. scikit-learn's covariance uses the
# 1/(n-1) estimate and averages the noise over the computed eigenvalues only,
# so compare on n > d data (10 FPs x 36 poses) with the n/(n-1) factor.
F = P[:, :10, :].reshape(len(P), -1)
n = len(F)
for q in (3, 8, 15):
    text = f"{n} {F.shape[1]} {q}\n" + "\n".join(" ".join(map(repr, r)) for r in F) + "\n"
    sigma2, ll, C = run("ppca", text)
    C = C.reshape(F.shape[1], F.shape[1])
    pca = PCA(q, svd_solver="full").fit(F)
    scale = n / (n - 1)
    check(f"PPCA q={q} sigma2", abs(sigma2[0] * scale - pca.noise_variance_) < 1e-9 * pca.noise_variance_,
          f"ours {sigma2[0] * scale:.6e}, sklearn {pca.noise_variance_:.6e}")
    diff = np.abs(C * scale - pca.get_covariance()).max()
    check(f"PPCA q={q} covariance WW'+s2 I", diff < 1e-9, f"max diff {diff:.2e}")
    # Our Woodbury log-density against a dense Gaussian log-density.
    L = np.linalg.cholesky(C)
    Y = np.linalg.solve(L, (F - F.mean(0)).T)
    dense = np.mean(-0.5 * (F.shape[1] * np.log(2 * np.pi) + 2 * np.log(np.diag(L)).sum()
                            + (Y * Y).sum(0)))
    check(f"PPCA q={q} log-likelihood", abs(ll[0] - dense) < 1e-8 * abs(dense),
          f"ours {ll[0]:.6f}, dense {dense:.6f}")

print(f"{14 - failures} passed, {failures} failed")
sys.exit(1 if failures else 0)
