#!/usr/bin/env python3
"""Derived collections for the robust-Laplacian tables in docs/retrieval.md.

From a collection (a ``path,class`` CSV whose paths are relative to it), writes beside each
other under OUT:

- ``messy/``: every mesh with Gaussian vertex noise (sigma = ``--noise`` x its mean edge
  length) and ``--holes`` holes (faces whose centroid is within ``--hole-radius`` x the
  bounding-box diagonal of a random face's centroid are removed), as OFF;
- ``points-N/`` for each N of ``--points``: N points drawn uniformly on each surface (area-
  weighted triangles, uniform barycentrics), as ``.xyz``;

each with its own ``classes.csv``; and ``meshes-and-points-N.csv``, each mesh followed by its
N-point cloud, both in the mesh's class (a mesh against its own scan). Seeded, so the same
command writes the same files. Needs
numpy and the ``wdd`` package (``pip install .``) to read the meshes as wdd does.

    python tools/derive_collections.py ../shared/data/meshes/classes.csv derived/
    wdd bench-retrieval derived/messy/classes.csv --laplacian robust
"""

import argparse
import csv
import os
import pathlib

import numpy as np

import wdd


def sample_surface(V, F, n, rng):
    a = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    f = rng.choice(len(F), size=n, p=a / a.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return V[F[f, 0]] + u[:, None] * (V[F[f, 1]] - V[F[f, 0]]) + v[:, None] * (V[F[f, 2]] - V[F[f, 0]])


def messy(V, F, noise, holes, radius, rng):
    edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    mean_edge = np.linalg.norm(V[edges[:, 0]] - V[edges[:, 1]], axis=1).mean()
    V = V + rng.normal(scale=noise * mean_edge, size=V.shape)
    centroids = V[F].mean(axis=1)
    r = radius * np.linalg.norm(V.max(0) - V.min(0))
    keep = np.ones(len(F), bool)
    for seed in rng.choice(len(F), size=holes, replace=False):
        keep &= np.linalg.norm(centroids - centroids[seed], axis=1) > r
    return V, F[keep]


def write_off(path, V, F):
    with open(path, "w") as f:
        f.write(f"OFF\n{len(V)} {len(F)} 0\n")
        np.savetxt(f, V, fmt="%.17g")
        np.savetxt(f, np.c_[np.full(len(F), 3), F], fmt="%d")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("classes", type=pathlib.Path)
    ap.add_argument("out", type=pathlib.Path)
    ap.add_argument("--points", default="2000,10000,30000")
    ap.add_argument("--noise", type=float, default=0.1)
    ap.add_argument("--holes", type=int, default=3)
    ap.add_argument("--hole-radius", type=float, default=0.03)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    rows = list(csv.DictReader(open(a.classes)))
    sizes = [int(s) for s in a.points.split(",") if s]
    outs = {"messy": []} | {f"points-{n}": [] for n in sizes}
    mixed = {n: [] for n in sizes}
    for d in outs:
        (a.out / d).mkdir(parents=True, exist_ok=True)
    for i, row in enumerate(rows):
        rng = np.random.default_rng([a.seed, i])
        V, F = wdd.load(a.classes.parent / row["path"])
        stem = pathlib.Path(row["path"]).with_suffix("").as_posix().replace("/", "_")
        Vm, Fm = messy(V, F, a.noise, a.holes, a.hole_radius, rng)
        write_off(a.out / "messy" / f"{stem}.off", Vm, Fm)
        outs["messy"].append((f"{stem}.off", row["class"]))
        for n in sizes:
            np.savetxt(a.out / f"points-{n}" / f"{stem}.xyz", sample_surface(V, F, n, rng), fmt="%.17g")
            outs[f"points-{n}"].append((f"{stem}.xyz", row["class"]))
            mesh = os.path.relpath((a.classes.parent / row["path"]).resolve(), a.out.resolve())
            mixed[n] += [(mesh, row["class"]), (f"points-{n}/{stem}.xyz", row["class"])]
    for d, listed in outs.items():
        with open(a.out / d / "classes.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["path", "class"])
            w.writerows(listed)
        print(f"{a.out / d}: {len(listed)} shapes")
    for n, listed in mixed.items():
        with open(a.out / f"meshes-and-points-{n}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["path", "class"])
            w.writerows(listed)
        print(f"{a.out / f'meshes-and-points-{n}.csv'}: {len(listed)} shapes")


if __name__ == "__main__":
    main()
