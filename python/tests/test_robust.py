"""The robust Laplacian against its reference, robust-laplacian 1.1.0 (Sharp & Crane's code).

``wdd.operators(V, F, laplacian="robust")`` must give the same ``L`` and ``M`` as
``robust_laplacian.mesh_laplacian(V, F)`` entry by entry (1e-8 relative) on clean, shared and
non-manifold meshes, and the same eigenvalues (1e-6). CI installs the reference in the test
venv; without it (no PyPI) these tests are skipped with that reason.
"""

import csv

import numpy as np
import pytest
import scipy.sparse as sp

import wdd
from conftest import torus

rl = pytest.importorskip("robust_laplacian", reason="robust-laplacian 1.1.0 is not installed (pip install robust-laplacian==1.1.0)")


def icosphere(sub=2, centre=(0.0, 0.0, 0.0), radius=1.0):
    t = (1 + 5**0.5) / 2
    V = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    F = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11],
         [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    V = [np.array(v, float) / np.linalg.norm(v) for v in V]
    for _ in range(sub):
        mid = {}

        def m(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                p = V[a] + V[b]
                V.append(p / np.linalg.norm(p))
                mid[key] = len(V) - 1
            return mid[key]

        F = [g for a, b, c in F for g in ([a, m(a, b), m(c, a)], [b, m(b, c), m(a, b)], [c, m(c, a), m(b, c)],
                                          [m(a, b), m(b, c), m(c, a)])]
    return np.array(V) * radius + np.asarray(centre), np.array(F)


def fixtures():
    """Non-manifold and badly triangulated soups, each named."""
    rng = np.random.default_rng(0)
    V, F = icosphere(2)
    V = V + rng.normal(scale=0.02, size=V.shape)
    out = {"jittered sphere": (V, F)}
    # Fins: two triangles of opposite orientation hanging off each of ten edges.
    Vf, Ff = list(V), list(F)
    for e in range(0, 40, 4):
        a, b = F[e][0], F[e][1]
        for s, flip in ((1.6, False), (0.5, True)):
            Vf.append((V[a] + V[b]) / 2 * s + rng.normal(scale=0.05, size=3))
            Ff.append([b, a, len(Vf) - 1] if flip else [a, b, len(Vf) - 1])
    out["fins"] = (np.array(Vf), np.array(Ff))
    # A book: seven pages of four triangles around one spine, in no angular order.
    Vb, Fb = [np.zeros(3), np.array([0.0, 0.0, 1.0])], []
    for page, ang in enumerate(rng.permutation(np.linspace(0, 2 * np.pi, 7, endpoint=False)) + 0.1):
        d = np.array([np.cos(ang), np.sin(ang), 0.0])
        base = len(Vb)
        Vb += [d * 0.6 + [0, 0, 0.5] + rng.normal(scale=0.02, size=3), d * 1.2, d * 1.2 + [0, 0, 1]]
        Fb += [[0, 1, base], [1, base + 2, base], [0, base, base + 1], [base, base + 2, base + 1]]
        if page % 2:
            Fb[-4:] = [f[::-1] for f in Fb[-4:]]
    out["book"] = (np.array(Vb), np.array(Fb))
    # A bowtie: two fans sharing only their centre.
    out["bowtie"] = (np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.1], [-1, 0, 0.05], [-1, -1, 0], [0, -1, 0.2]],
                              float), np.array([[0, 1, 2], [0, 2, 3], [0, 4, 5], [0, 5, 6]]))
    # Two spheres sharing one vertex.
    V1, F1 = icosphere(2)
    V2, F2 = icosphere(2, centre=(2.0, 0.0, 0.0))
    i1, i2 = int(np.argmax(V1[:, 0])), int(np.argmin(V2[:, 0]))
    V2 = V2 - V2[i2] + V1[i1]
    keep = [i for i in range(len(V2)) if i != i2]
    remap = {i: len(V1) + k for k, i in enumerate(keep)}
    remap[i2] = i1
    Vs = np.vstack([V1, V2[keep]]) + rng.normal(scale=0.01, size=(len(V1) + len(keep), 3))
    out["two spheres, one vertex"] = (Vs, np.vstack([F1, np.vectorize(remap.get)(F2)]))
    # Duplicated faces, reversed duplicates and a patch of flipped orientation.
    Fd = np.vstack([F, F[:30], F[30:60, ::-1]])
    Fd[100:150] = Fd[100:150, ::-1]
    out["duplicated and reversed faces"] = (V, Fd)
    # A jittered grid with boundary, and slivers.
    Vt, Ft = torus(30, 8, jitter=0.05, seed=3)
    out["jittered torus"] = (Vt, Ft)
    return out


def assert_same(V, F, name):
    L0, M0 = rl.mesh_laplacian(np.asarray(V, float), np.asarray(F, np.int64))
    L1, M1 = wdd.operators(V, F, laplacian="robust")
    L0, L1 = sp.csr_matrix(L0), sp.csr_matrix(L1)
    scale = abs(L0).max()
    D = abs(L0 - L1)
    # Entrywise relative to the reference (the reference's own rounding floor, 1e-14 of the
    # largest entry, for entries that cancel to about zero).
    bound = 1e-8 * abs(L0) + 1e-14 * scale * (abs(L0) + abs(L1) > 0)
    excess = (D - bound).max()
    assert excess <= 0, f"{name}: L differs by {D.max() / scale:.2e} of its largest entry"
    m0, m1 = M0.diagonal(), M1.diagonal()
    assert np.all(np.abs(m0 - m1) <= 1e-8 * m0), f"{name}: M differs by {np.max(np.abs(m0 - m1) / m0):.2e}"
    return L0, M0


@pytest.mark.parametrize("name", list(fixtures()))
def test_robust_operators_match_the_reference_on_soups(name):
    V, F = fixtures()[name]
    L, M = assert_same(V, F, name)
    # Every weight non-negative.
    off = sp.triu(wdd.operators(V, F, laplacian="robust")[0], 1)
    assert off.max() <= 0 if off.nnz else True


def test_robust_operators_match_the_reference_on_the_shared_meshes(meshes_dir):
    with open(meshes_dir / "classes.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) >= 50
    for row in rows:
        V, F = wdd.load(meshes_dir / row["path"])
        assert_same(V, F, row["path"])


def test_robust_eigenvalues_match_the_reference(meshes_dir):
    sla = pytest.importorskip("scipy.sparse.linalg")
    cases = [fixtures()["fins"], fixtures()["duplicated and reversed faces"]]
    for rel in ("camel_gallop_pyfm/camel-gallop-01.off", "sumner_deftransfer/cat-poses/cat-01.obj"):
        if (meshes_dir / rel).exists():
            cases.append(wdd.load(meshes_dir / rel))
    for V, F in cases:
        L0, M0 = rl.mesh_laplacian(np.asarray(V, float), np.asarray(F, np.int64))
        ref = np.sort(sla.eigsh(L0, k=30, M=M0, sigma=-1e-3, which="LM", tol=1e-14)[0])
        s = wdd.spectrum(V, F, k=30, laplacian="robust")
        lam1 = s.eigenvalues[s.n_zero]
        rel = np.abs(s.eigenvalues - ref) / np.maximum(np.abs(ref), lam1)
        assert rel.max() <= 1e-6, rel.max()
        assert s.eigenvalues.min() >= -1e-9 * s.eigenvalues.max()


def _scipy_fans(P, k=30):
    """Each point's fan, built independently of wdd: SciPy's k-d tree, NumPy's SVD for the
    normal, SciPy's Delaunay of the projected neighbourhood, the triangles at the centre."""
    from scipy.spatial import Delaunay, cKDTree

    _, near = cKDTree(P).query(P, k=k + 1)
    F = []
    for i in range(len(P)):
        idx = [i] + [j for j in near[i] if j != i][:k]
        n = np.linalg.svd((P[idx[1:]] - P[i]).T, full_matrices=False)[0][:, 2]
        u = np.cross([0.0, 1.0, 0.0] if abs(n[0]) > 0.9 else [1.0, 0.0, 0.0], n)
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        Q = P[idx] - P[i]
        C = np.c_[Q @ u, Q @ v]
        for s in Delaunay(C).simplices:
            if 0 in s:
                r = list(s).index(0)
                F.append([i, idx[s[(r + 1) % 3]], idx[s[(r + 2) % 3]]])
    return np.array(F)


def _torus_cloud(rng, n=3000):
    """``n`` points drawn uniformly on a jittered torus (area-weighted triangles)."""
    V, F = torus(60, 24, jitter=0.01, seed=2)
    a = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    f = rng.choice(len(F), size=n, p=a / a.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return V[F[f, 0]] + u[:, None] * (V[F[f, 1]] - V[F[f, 0]]) + v[:, None] * (V[F[f, 2]] - V[F[f, 0]])


def _ev20(L, M):
    """The 19 least non-zero eigenvalues of ``L x = lambda M x``."""
    sla = pytest.importorskip("scipy.sparse.linalg")
    return np.sort(sla.eigsh(L, k=20, M=sp.csr_matrix(M), sigma=-1e-3, which="LM", tol=1e-12)[0])[1:]


def test_point_cloud_operators_are_the_robust_laplacian_of_the_fans():
    """A cloud's pair is the robust Laplacian of the union of its points' Delaunay fans, over
    3. Against the reference's mesh Laplacian of fans built by SciPy: eigenvalues within 2e-3
    (the reference glues coincident copies of a triangle in the order faces are listed, which
    moves its own eigenvalues by 1e-4 to 3e-4 when the same fans are shuffled; wdd's order is
    fixed, and shuffling changes nothing)."""
    pytest.importorskip("scipy.spatial")
    rng = np.random.default_rng(5)
    P = _torus_cloud(rng)
    fans = _scipy_fans(P)

    L0, M0 = rl.mesh_laplacian(P, fans)
    ref = _ev20(L0 / 3, M0 / 3)
    L1, M1 = wdd.operators(P)
    assert abs(M1.diagonal().sum() - M0.diagonal().sum() / 3) <= 1e-9 * M1.diagonal().sum()
    got = _ev20(L1, M1)
    assert np.max(np.abs(got - ref) / ref) <= 2e-3
    # The same fans given as a mesh, in two orders: the same operators.
    La, _ = wdd.operators(P, fans[rng.permutation(len(fans))], laplacian="robust")
    Lb, _ = wdd.operators(P, fans[rng.permutation(len(fans))], laplacian="robust")
    assert abs(La - Lb).max() <= 1e-12 * abs(La).max()
    assert abs(La / 3 - L1).max() <= 1e-9 * abs(L1).max()
    # A point cloud of a file: the same as the arrays.
    s = wdd.spectrum(P, k=10)
    assert s.n_zero == 1 and s.eigenvalues[1] > 0


def test_the_reference_point_cloud_laplacian_moves_with_the_cloud_and_wdd_does_not():
    """Why wdd's cloud pair is not robust-laplacian 1.1.0's ``point_cloud_laplacian``, bounded.

    Its normals come from neighbour offsets to ``sum(neighbours) / (k + 1)`` in absolute
    coordinates, a point that drifts off the neighbourhood as the cloud moves away from the
    origin, so its operators change with a translation; its local triangulation is an angular
    sweep with tolerances rather than Delaunay. Measured on 10,000 points of TOSCA's wolf0: 7 %
    from wdd's eigenvalues as given, 12 % when shifted by 1000, 3 % centred at the origin.
    Here (3000 points of a torus): translating by 60 changes the reference's spectrum by 18 %
    (asserted: over 1 %) and wdd's by 1e-14 (under 1e-8), and centred at the origin the two are
    0.3 % apart (under 1 %)."""
    rng = np.random.default_rng(6)
    P = _torus_cloud(rng)
    P -= P.mean(0)

    def rel(x, y):
        return np.max(np.abs(x - y) / y)

    shift = np.array([0.0, 0.0, 60.0])
    ours, ours_moved = _ev20(*wdd.operators(P)), _ev20(*wdd.operators(P + shift))
    ref, ref_moved = _ev20(*rl.point_cloud_laplacian(P)), _ev20(*rl.point_cloud_laplacian(P + shift))
    assert rel(ours_moved, ours) < 1e-8
    assert rel(ref_moved, ref) > 1e-2
    assert rel(ref, ours) < 1e-2
