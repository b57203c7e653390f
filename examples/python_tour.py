#!/usr/bin/env python3
"""A notebook-style tour of the `wdd` Python package (run cell by cell, or as a script).

    pip install .                       # from a clone: builds the native module (Rust toolchain only)
    python examples/python_tour.py [FOLDER_OF_MESHES]

Without a folder it makes a small collection of tori (two shapes, three poses each) in a
temporary folder. With matplotlib installed it saves the curves as `wdd-tour.png`.
"""
import os
import re
import sys
import tempfile

import numpy as np

import wdd

# %% A collection: the folder given, or synthetic tori.
if len(sys.argv) > 1:
    folder = sys.argv[1]
else:
    folder = tempfile.mkdtemp(prefix="wdd-tour-")
    rng = np.random.default_rng(0)
    for name, (R, r) in {"thin": (2.0, 0.5), "fat": (1.3, 0.8)}.items():
        nu, nv = 48, 24
        u, v = np.meshgrid(2 * np.pi * np.arange(nu) / nu, 2 * np.pi * np.arange(nv) / nv, indexing="ij")
        for pose in range(3):
            bend = 1 + 0.15 * pose * np.cos(u)  # a non-rigid deformation
            V = np.stack([(R + r * np.cos(v)) * np.cos(u) * bend, (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], -1)
            V = V.reshape(-1, 3) + 0.005 * rng.standard_normal((nu * nv, 3))
            i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
            a, b = i * nv + j, ((i + 1) % nu) * nv + j
            c, d = ((i + 1) % nu) * nv + (j + 1) % nv, i * nv + (j + 1) % nv
            F = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
            with open(os.path.join(folder, f"{name}{pose}.off"), "w") as f:
                f.write(f"OFF\n{len(V)} {len(F)} 0\n")
                f.writelines(f"{x!r} {y!r} {z!r}\n" for x, y, z in V.tolist())
                f.writelines(f"3 {p} {q} {s}\n" for p, q, s in F.tolist())
meshes = sorted(os.path.join(folder, m) for m in os.listdir(folder) if m.endswith((".off", ".obj", ".ply")))
print(f"{len(meshes)} meshes in {folder}")

# %% One mesh: arrays, operators, eigenpairs.
V, F, report = wdd.load(meshes[0], report=True)
print("vertices", V.shape, "faces", F.shape, "components", report["components"])
s = wdd.spectrum(V, F, k=30)
print(s, "first non-zero eigenvalues", np.round(s.eigenvalues[s.n_zero:s.n_zero + 4], 6))
try:
    L, M = wdd.operators(V, F)  # SciPy CSR matrices
    print("B-orthonormal:", np.allclose(s.eigenvectors.T @ (M @ s.eigenvectors), np.eye(30)))
except ImportError:
    print("(SciPy not installed: wdd.operators skipped)")

# %% Curves and one distance. The cache folder is shared with the `wdd` command line.
cache = os.path.join(tempfile.gettempdir(), "wdd-tour-cache")
a, b = wdd.curve(meshes[0], cache=cache), wdd.curve(meshes[-1], cache=cache)
print(f"Fréchet({os.path.basename(meshes[0])}, {os.path.basename(meshes[-1])}) = {wdd.distance(a, b):.4f}")

# %% The whole folder through the streaming pipeline, then a matrix and retrieval scores.
records = [r for r in wdd.ingest(folder, cache=cache) if r["status"] == "ok"]
curves = [wdd.Curve.from_record(r) for r in records]
D = wdd.matrix(curves)
# Classes from a manifest when the records have them, else the file name without its pose number.
labels = [r["class"] or re.sub(r"\d*\.\w+$", "", os.path.basename(r["path"])) for r in records]
scores = wdd.evaluate(D, labels)
print("NN %.3f  FT %.3f  ST %.3f  Dunn %.3f" % (scores["nn"], scores["ft"], scores["st"], scores["dunn"]))

# %% A figure, when matplotlib is there.
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    for c in curves:
        plt.plot(c.x, c.F, label=c.path)
    plt.xlabel("distance (scaled to [0, 1])")
    plt.ylabel("share of vertex pairs")
    plt.legend(fontsize=7)
    plt.savefig("wdd-tour.png", dpi=120)
    print("wrote wdd-tour.png")
except ImportError:
    print("(matplotlib not installed: no figure)")
