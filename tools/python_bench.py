#!/usr/bin/env python3
"""Times the Python package against the CLI and against SciPy, and prints a table.

Usage: python tools/python_bench.py MESH.off [--wdd target/release/wdd] [--reps 2] [--k 100]

- ``wdd.curve(MESH)`` in this process against ``wdd curve MESH --no-cache`` as a process,
  alternated ``--reps`` times (neither caches);
- ``wdd.spectrum(V, F, k)`` against ``scipy.sparse.linalg.eigsh(L, k, M, sigma=-0.01)`` on
  ``wdd.operators(V, F)`` (the same matrices), shift-invert factorised by SciPy's default
  SuperLU and, when scikit-sparse is installed, by CHOLMOD;
- two curves of small meshes (under 5,000 vertices, which wdd solves on one thread each) one
  after the other and in two Python threads: the ratio shows the GIL is released.

The benchmark mesh comes from ``cargo run --release --example bench_mesh -- torus:51200 t.off``.
Name the processor with the figures (the table's first line reads it from /proc/cpuinfo).
"""
import argparse
import os
import subprocess
import tempfile
import threading
import time

import scipy.sparse.linalg as sla

import wdd


def cpu():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown CPU"


def clock(f):
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def eigsh_seconds(L, M, k, cholmod):
    sigma = -0.01
    if cholmod:
        from sksparse.cholmod import cholesky

        def run():
            fac = cholesky((L - sigma * M).tocsc())
            op = sla.LinearOperator(L.shape, matvec=fac, dtype=float)
            sla.eigsh(L, k=k, M=M, sigma=sigma, OPinv=op)
    else:

        def run():
            sla.eigsh(L, k=k, M=M, sigma=sigma)

    return clock(run)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh")
    ap.add_argument("--wdd", default=os.path.join(os.path.dirname(__file__), "..", "target", "release", "wdd"))
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--k", type=int, default=100)
    a = ap.parse_args()
    V, F = wdd.load(a.mesh)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "c.json")
        cli, py = [], []
        for _ in range(a.reps):
            cli.append(clock(lambda: subprocess.run([a.wdd, "curve", a.mesh, "--no-cache", "-o", out], check=True)))
            py.append(clock(lambda: wdd.curve(a.mesh)))
        rows.append(("curve: `wdd curve` process / `wdd.curve` call", min(cli), min(py), min(cli) / min(py)))
    L, M = wdd.operators(V, F)
    ours = min(clock(lambda: wdd.spectrum(V, F, k=a.k)) for _ in range(a.reps))
    superlu = eigsh_seconds(L, M, a.k, cholmod=False)
    rows.append((f"eigenpairs k={a.k}: SciPy eigsh + SuperLU / wdd.spectrum", superlu, ours, superlu / ours))
    try:
        import sksparse  # noqa: F401

        chol = min(eigsh_seconds(L, M, a.k, cholmod=True) for _ in range(a.reps))
        rows.append((f"eigenpairs k={a.k}: SciPy eigsh + CHOLMOD / wdd.spectrum", chol, ours, chol / ours))
    except ImportError:
        rows.append(("eigenpairs: eigsh + CHOLMOD", float("nan"), ours, float("nan")))

    from importlib import util

    spec = util.spec_from_file_location("conftest", os.path.join(os.path.dirname(__file__), "..", "python", "tests", "conftest.py"))
    conftest = util.module_from_spec(spec)
    spec.loader.exec_module(conftest)
    small = [conftest.torus(70, 60, jitter=0.01, seed=s) for s in range(2)]  # 4,200 vertices each

    def one_after_the_other():
        for V_, F_ in small:
            wdd.curve(V_, F_)

    def side_by_side():
        ts = [threading.Thread(target=wdd.curve, args=m) for m in small]
        for t in ts:
            t.start()
        for t in ts:
            t.join()

    seq = min(clock(one_after_the_other) for _ in range(a.reps))
    par = min(clock(side_by_side) for _ in range(a.reps))
    rows.append(("two 4.2k-vertex curves: sequential / two threads", seq, par, seq / par))

    print(f"{cpu()}, {os.cpu_count()} cores; mesh {a.mesh} ({len(V)} vertices); best of {a.reps}")
    print()
    print("| comparison | first (s) | second (s) | first / second |")
    print("|---|---|---|---|")
    for name, x, y, r in rows:
        print(f"| {name} | {x:.2f} | {y:.2f} | {r:.2f}x |")


if __name__ == "__main__":
    main()
