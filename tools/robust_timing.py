#!/usr/bin/env python3
"""Times wdd's robust operators against robust-laplacian's in the same process, alternated.

    python tools/robust_timing.py MESH_OR_CLOUD [--reps 3]

A mesh (OBJ/OFF/PLY with faces) is timed as ``wdd.operators(V, F, laplacian="robust")``
against ``robust_laplacian.mesh_laplacian(V, F)`` (and wdd's cotan pair); a point cloud
(``.xyz``/``.pts``, faceless PLY) as ``wdd.operators(P)`` against
``robust_laplacian.point_cloud_laplacian(P)``. Needs ``pip install . robust-laplacian==1.1.0``.
"""

import argparse
import time

import numpy as np
import robust_laplacian as rl

import wdd


def timed(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("path")
    ap.add_argument("--reps", type=int, default=3)
    a = ap.parse_args()
    V, F = wdd.load(a.path)
    cloud = len(F) == 0
    for _ in range(a.reps):
        if cloud:
            ref = timed(lambda: rl.point_cloud_laplacian(V))
            ours = timed(lambda: wdd.operators(V))
            print(f"{len(V)} points: robust-laplacian {ref:.3f} s, wdd {ours:.3f} s, ratio {ref / ours:.2f}")
        else:
            F64 = F.astype(np.int64)
            ref = timed(lambda: rl.mesh_laplacian(V, F64))
            ours = timed(lambda: wdd.operators(V, F, laplacian="robust"))
            cot = timed(lambda: wdd.operators(V, F))
            print(f"{len(V)} vertices: robust-laplacian {ref:.3f} s, wdd robust {ours:.3f} s "
                  f"(ratio {ref / ours:.2f}), wdd cotan {cot:.3f} s")


if __name__ == "__main__":
    main()
