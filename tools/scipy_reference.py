#!/usr/bin/env python3
"""Independent SciPy/NumPy implementation of SPEC.md, to cross-check wdd.

Usage: python3 tools/scipy_reference.py MESH.off [--k 100] [--bins 99] [--axis unit|zscore]
Prints one JSON object: eigenvalues, x, F (wave filter, exact pairs). Needs numpy and scipy.
Reads OFF only (triangles); it shares no code with wdd.
"""
import argparse, json, sys
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import eigsh


def read_off(path):
    toks = [l.split("#")[0].split() for l in open(path)]
    toks = [t for t in toks if t]
    assert toks[0][0].endswith("OFF")
    head = toks[0][1:] if len(toks[0]) > 1 else toks[1]
    start = 1 if len(toks[0]) > 1 else 2
    nv, nf = int(head[0]), int(head[1])
    V = np.array([[float(x) for x in t[:3]] for t in toks[start:start + nv]])
    F = []
    for t in toks[start + nv:start + nv + nf]:
        n = int(t[0]); idx = [int(x) for x in t[1:1 + n]]
        F += [[idx[0], idx[k], idx[k + 1]] for k in range(1, n - 1)]
    return V, np.array(F)


def operators(V, F):
    n = len(V)
    I, J, W = [], [], []
    mass = np.zeros(n)
    for k in range(3):
        i, j, o = F[:, (k + 1) % 3], F[:, (k + 2) % 3], F[:, k]
        a, b = V[i] - V[o], V[j] - V[o]
        cr = np.linalg.norm(np.cross(a, b), axis=1)
        cot = (a * b).sum(1) / cr
        I += [i, j]; J += [j, i]; W += [-0.5 * cot, -0.5 * cot]
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    for k in range(3):
        np.add.at(mass, F[:, k], area / 3)
    L = sp.coo_matrix((np.concatenate(W), (np.concatenate(I), np.concatenate(J))), shape=(n, n)).tocsr()
    L = L - sp.diags(np.asarray(L.sum(1)).ravel())
    return L.tocsc(), mass


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh"); ap.add_argument("--k", type=int, default=100)
    ap.add_argument("--bins", type=int, default=99); ap.add_argument("--axis", default="unit")
    a = ap.parse_args()
    V, F = read_off(a.mesh)
    used = np.unique(F)
    remap = -np.ones(len(V), int); remap[used] = np.arange(len(used))
    V, F = V[used], remap[F]
    L, m = operators(V, F)
    lam, phi = eigsh(L, k=a.k, M=sp.diags(m), sigma=-0.01)
    order = np.argsort(lam); lam, phi = lam[order], phi[:, order]
    nz = lam >= 1e-8 * lam.max()
    l, ph = lam[nz], phi[:, nz]
    E = 100
    lo, hi = np.log(l[0]), np.log(l[-1])
    sigma = 7 * (hi - lo) / E
    e = np.linspace(lo + 2 * sigma, hi - 2 * sigma, E)
    G = np.exp(-(e[:, None] - np.log(l)[None, :]) ** 2 / (2 * sigma ** 2))
    w = (G / G.sum(1, keepdims=True)).sum(0)
    X = ph * np.sqrt(w)
    n = len(X)
    d = []
    for s in range(0, n, 1024):
        blk = X[s:s + 1024]
        D = np.sqrt(np.maximum(((blk[:, None, :] - X[None, :, :]) ** 2).sum(-1), 0))
        for r in range(len(blk)):
            d.append(D[r, s + r + 1:])
    d = np.concatenate(d)
    z = (d - d.mean()) / d.std()
    I = a.bins
    x = z.min() + np.arange(I + 1) * (z.max() - z.min()) / I
    Fc = np.searchsorted(np.sort(z), x, side="right") / len(z)
    if a.axis == "unit":
        x = np.arange(I + 1) / I
    json.dump({"eigenvalues": lam.tolist(), "x": x.tolist(), "F": Fc.tolist()}, sys.stdout)


if __name__ == "__main__":
    main()
