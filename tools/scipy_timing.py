#!/usr/bin/env python3
"""The method in SciPy/NumPy as a notebook user would write it, timed stage by stage: the
reference against which `docs/benchmarks.md` states wdd's speed.

Usage: python3 tools/scipy_timing.py MESH.off [--k 100] [--bins 99] [--solver cholmod|superlu]
Prints one JSON object of seconds per stage. The mesh of a benchmark row comes from
`cargo run --release --example bench_mesh -- torus:51200 torus.off`.

Eigenpairs: `eigsh(L, k, M=B, sigma=-0.01)` in shift-invert mode, the factorisation of
`L - sigma B` by CHOLMOD (scikit-sparse; `apt-get install libsuitesparse-dev`,
`pip install scikit-sparse==0.4.16`) or by SciPy's default SuperLU. Pairs: the embedding's
Gram blocks of 2048 rows against all rows through BLAS, the upper triangle only, one pass for
the extremes and one for the counts (the bins are known only after the first).
NumPy's BLAS uses every core.
"""
import argparse, json, os, sys, time
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh, LinearOperator

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from scipy_reference import read_off, operators  # noqa: E402


def wave_weights(lam):
    E = 100
    lo, hi = np.log(lam[0]), np.log(lam[-1])
    sigma = 7 * (hi - lo) / E
    e = np.linspace(lo + 2 * sigma, hi - 2 * sigma, E)
    G = np.exp(-(e[:, None] - np.log(lam)[None, :]) ** 2 / (2 * sigma ** 2))
    return (G / G.sum(1, keepdims=True)).sum(0)


def pair_blocks(X, r, rows=2048):
    """Distances of every pair p < q, a block of rows at a time: the rows against the later
    rows (a rectangle) and the block's own upper triangle."""
    n = len(X)
    for s in range(0, n, rows):
        e = min(s + rows, n)
        blk = X[s:e]
        if e < n:
            d2 = r[s:e, None] + r[None, e:] - 2.0 * (blk @ X[e:].T)
            yield np.sqrt(np.maximum(d2, 0.0, out=d2), out=d2).ravel()
        i, j = np.triu_indices(e - s, 1)
        own = r[s:e, None] + r[None, s:e] - 2.0 * (blk @ blk.T)
        yield np.sqrt(np.maximum(own[i, j], 0.0))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh"); ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--bins", type=int, default=99)
    ap.add_argument("--solver", default="cholmod", choices=["cholmod", "superlu"])
    a = ap.parse_args()
    t = {}
    c = time.perf_counter()
    V, F = read_off(a.mesh)
    used = np.unique(F)
    remap = -np.ones(len(V), int); remap[used] = np.arange(len(used))
    V, F = V[used], remap[F]
    t["load"] = time.perf_counter() - c; c = time.perf_counter()
    L, m = operators(V, F)
    M = sp.diags(m).tocsc()
    t["operators"] = time.perf_counter() - c; c = time.perf_counter()
    sigma = -0.01
    if a.solver == "cholmod":
        from sksparse.cholmod import cholesky
        f = cholesky((L - sigma * M).tocsc())
        op = LinearOperator(L.shape, matvec=f, dtype=float)
        lam, phi = eigsh(L, k=a.k, M=M, sigma=sigma, OPinv=op)
    else:
        lam, phi = eigsh(L, k=a.k, M=M, sigma=sigma)
    t["eigen"] = time.perf_counter() - c; c = time.perf_counter()
    order = np.argsort(lam); lam, phi = lam[order], phi[:, order]
    nz = lam >= 1e-8 * lam.max()
    X = np.ascontiguousarray(phi[:, nz] * np.sqrt(wave_weights(lam[nz])))
    r = (X * X).sum(1)
    t["embedding"] = time.perf_counter() - c; c = time.perf_counter()
    lo, hi = np.inf, -np.inf
    for d in pair_blocks(X, r):
        lo, hi = min(lo, d.min()), max(hi, d.max())
    counts = np.zeros(a.bins + 1, np.int64)
    for d in pair_blocks(X, r):
        i = np.clip(np.ceil((d - lo) * (a.bins / (hi - lo))), 0, a.bins).astype(np.int64)
        counts += np.bincount(i, minlength=a.bins + 1)
    t["histogram"] = time.perf_counter() - c
    t["total"] = sum(t.values())
    t["n_vertices"] = len(V); t["solver"] = a.solver
    json.dump(t, sys.stdout); print()


if __name__ == "__main__":
    main()
