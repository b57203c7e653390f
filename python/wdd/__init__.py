"""wdd: spectral distance distribution curves and their distances, for non-rigid shape similarity.

For a triangle mesh ``M`` wdd computes the cotangent Laplacian ``L`` and lumped mass ``B``,
the ``k`` smallest eigenpairs of ``L phi = lambda B phi`` (certified shift-invert Lanczos on a
sparse Cholesky factor, no SciPy or SuiteSparse needed), a spectral embedding weighted by the
wave kernel, the distribution of the embedding distances between *all* vertex pairs, and its
CDF sampled at ``bins + 1`` points: the curve ``wdd(M)``. The paper z-scores the distances
and compares two shapes by the discrete Fréchet distance between their curves
(``preset="paper"``); by default, which the selection protocol in ``docs/retrieval.md``
chose, the distances are divided by their mean and two curves compared by the Wasserstein-1
distance between the distributions (the area between the CDFs). The method is that of "3D non-rigid shape
similarity measure based on Fréchet distance between spectral distance distribution curve";
``docs/spec.md`` in the repository states every choice.

Arrays in, arrays out::

    import wdd
    V, F = wdd.load("cat0.off")                 # float64 n x 3, int64 m x 3
    L, M = wdd.operators(V, F)                  # scipy.sparse CSR (SciPy imported lazily)
    s = wdd.spectrum(V, F, k=100)               # s.eigenvalues, s.eigenvectors (n x k)
    a, b = wdd.curve("cat0.off"), wdd.curve("cat1.off")
    d = wdd.distance(a, b)                      # Wasserstein-1 on the mean axis (the default)

Parameters are keyword arguments named as in ``pipeline.toml`` (``k``, ``mass``, ``filter``,
``axis``, ``bins``, ``pairs``, ...; a name two sections share is given in full,
``"eigen.seed"``); ``config="pipeline.toml"`` reads a file first and ``preset="paper"``
applies a preset. An unknown name or a bad value raises ``ValueError`` naming it; a mesh
that cannot be used raises :class:`MeshError` (a ``ValueError``) with ``file``, ``stage`` and
``reason``. Heavy calls release the GIL, and Ctrl-C stops them promptly with
``KeyboardInterrupt`` (a stop is process-wide: other threads' wdd calls stop too). With a
``cache`` folder, every artifact is stored under its content key in the same layout as the
``wdd`` command line, so a curve computed by one is reused by the other. A shared cache
written under a cache secret is read with the same secret: ``$WDD_CACHE_SECRET_FILE``, or
``secret_file="path"`` (the parameter ``cache.secret_file``; a file readable by its owner
only). Entries without that secret's MAC are then recomputed, never served; an unusable
secret file raises ``ValueError``.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _wdd
from ._wdd import MeshError, __version__

__all__ = [
    "Curve",
    "Ingest",
    "MeshError",
    "Spectrum",
    "__version__",
    "curve",
    "distance",
    "evaluate",
    "ingest",
    "load",
    "matrix",
    "operators",
    "parameters",
    "read_curves",
    "spectrum",
]

PathLike = Union[str, "os.PathLike[str]"]


def _json_default(o: Any) -> Any:
    if isinstance(o, os.PathLike):
        return os.fspath(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if hasattr(o, "item"):  # NumPy scalars
        return o.item()
    raise TypeError(f"parameter value {o!r} is not a number, string, list or dict")


def _params(params: Dict[str, Any]) -> str:
    try:
        return json.dumps(params, default=_json_default)
    except TypeError as e:
        raise ValueError(str(e)) from None


def _vf(V: Any, F: Any) -> Tuple[np.ndarray, np.ndarray]:
    V = np.ascontiguousarray(V, dtype=np.float64)
    # No faces: a point cloud (its Laplacian is built from each point's neighbourhood).
    F = np.zeros((0, 3), np.int64) if F is None else np.asarray(F)
    if F.size == 0:
        F = F.reshape(0, 3).astype(np.int64)
    if F.dtype.kind not in "iu":
        raise ValueError(f"F must hold integer vertex indices, got dtype {F.dtype}")
    F = np.ascontiguousarray(F, dtype=np.int64)
    if V.ndim != 2 or F.ndim != 2:
        raise ValueError(f"V and F must be 2-D (n x 3, m x 3), got shapes {V.shape} and {F.shape}")
    return V, F


def _source(mesh_or_V: Any, F: Any) -> Tuple[Optional[str], Optional[np.ndarray], Optional[np.ndarray]]:
    """A path, or (V, F) from arrays, a ``(V, F)`` tuple or a mesh object (trimesh, ...)."""
    if isinstance(mesh_or_V, (str, os.PathLike)):
        if F is not None:
            raise ValueError("give a path or V and F, not both")
        return os.fspath(mesh_or_V), None, None
    if F is None:
        if isinstance(mesh_or_V, tuple) and len(mesh_or_V) == 2:
            mesh_or_V, F = mesh_or_V
        elif hasattr(mesh_or_V, "vertices") and hasattr(mesh_or_V, "faces"):
            mesh_or_V, F = mesh_or_V.vertices, mesh_or_V.faces
        elif hasattr(mesh_or_V, "vertices"):
            mesh_or_V = mesh_or_V.vertices  # a point cloud object (trimesh.PointCloud)
        elif np.ndim(mesh_or_V) != 2:
            raise ValueError("give a mesh path, V and F, a (V, F) tuple, an object with .vertices and .faces, "
                             "or an n x 3 array of points")
    V, F = _vf(mesh_or_V, F)
    return None, V, F


def _cache(cache: Optional[PathLike]) -> Optional[str]:
    return None if cache is None else os.fspath(cache)


def parameters() -> List[str]:
    """Every parameter's dotted path (``eigen.k``, ``histogram.pairs``, ...).

    The keyword arguments are these names, or their last part when no other parameter
    shares it.
    """
    return _wdd.parameter_paths()


def load(path: PathLike, report: bool = False):
    """Reads an OBJ, OFF or PLY mesh, cleaned as every wdd command reads it.

    Returns ``(V, F)``: float64 ``n x 3`` positions and int64 ``m x 3`` triangles. Polygons
    are fan-triangulated; faces with a repeated corner and duplicate faces are dropped, and
    unreferenced vertices removed; vertices are numbered by first appearance in the face
    list, so one surface in any format gives the same arrays. ``report=True`` adds the
    loader's report (a dict: input counts, what was dropped, components, boundary and
    non-manifold edges) as a third value. Raises :class:`MeshError` for a file it cannot use.
    """
    V, F, rep = _wdd.load(os.fspath(path))
    return (V, F, json.loads(rep)) if report else (V, F)


def operators(V: Any, F: Any = None, mass: str = "barycentric", **params: Any):
    """The cotangent stiffness ``L`` and lumped mass ``M`` of ``(V, F)``, as given.

    ``L_ij = -(cot a_ij + cot b_ij) / 2`` for an edge ``ij`` with opposite angles ``a_ij``,
    ``b_ij``, and ``L_ii = -sum_j L_ij``: symmetric positive semi-definite, the sign of
    robust-laplacian (libigl's ``cotmatrix`` is ``-L``). ``mass="barycentric"`` gives each
    vertex a third of its triangles' area; ``"voronoi"`` the mixed Voronoi area of Meyer et
    al. Rows are the vertices of ``V`` in its order: every vertex must be in a triangle and
    every triangle must have three distinct corners (:func:`load` cleans a file that way).
    Returns ``scipy.sparse.csr_matrix`` objects (SciPy is needed here only).

    ``laplacian="robust"`` gives Sharp & Crane's robust Laplacian instead (intrinsic Delaunay
    on the tufted cover; equal to robust-laplacian's ``mesh_laplacian``, ``mollify_factor=``
    as there), for non-manifold or badly triangulated meshes; ``"auto"`` picks it when the
    mesh needs it. Without ``F`` (or with no faces), ``V`` is a point cloud and the result is
    the robust Laplacian of the union of its points' Delaunay fans over 3, the construction of
    robust-laplacian's ``point_cloud_laplacian`` (``neighbours=30``) but invariant to moving
    the cloud, which 1.1.0's is not (docs/robustness.md).
    """
    try:
        import scipy.sparse as sp
    except ImportError as e:  # pragma: no cover - exercised only without SciPy
        raise ImportError("wdd.operators returns SciPy sparse matrices: pip install scipy") from e
    V, F = _vf(V, F)
    indptr, indices, data, diag, _area = _wdd.operators(V, F, _params(dict(params, mass=mass)))
    n = V.shape[0]
    # The stiffness comes as CSC arrays; it is symmetric, so they are its CSR arrays too.
    L = sp.csr_matrix((data, indices, indptr), shape=(n, n))
    M = sp.csr_matrix((diag, np.arange(n), np.arange(n + 1)), shape=(n, n))
    return L, M


class Spectrum:
    """The ``k`` smallest eigenpairs of ``L phi = lambda B phi``.

    Attributes: ``eigenvalues`` (ascending, ``k``), ``eigenvectors`` (``n x k``, column ``i``
    for ``eigenvalues[i]``, ``B``-orthonormal: ``phi.T @ M @ phi = I``), ``residuals``
    (``||L phi - lambda B phi||_{B^-1} / max(lambda, lambda_1)`` per pair), ``n_zero`` (zero
    modes, one per component), ``certificate`` (the ``LDL^T`` inertia count proving that no
    eigenvalue below the last one was missed: ``sigma``, ``count``, ``returned``,
    ``pivot_ratio``; ``None`` for a dense solve, exact by construction), ``info`` (solver
    statistics, mesh report, which stages were computed rather than read from the cache).
    """

    __slots__ = ("eigenvalues", "eigenvectors", "residuals", "n_zero", "certificate", "info")

    def __init__(self, eigenvalues, eigenvectors, residuals, info: Dict[str, Any]):
        self.eigenvalues = eigenvalues
        self.eigenvectors = eigenvectors
        self.residuals = residuals
        self.n_zero = info["n_zero"]
        self.certificate = info["certificate"]
        self.info = info

    def __repr__(self) -> str:
        n, k = self.eigenvectors.shape
        return f"Spectrum(n={n}, k={k}, lambda_max={self.eigenvalues[-1]:.6g}, n_zero={self.n_zero})"


def spectrum(mesh_or_V: Any, F: Any = None, k: int = 100, cache: Optional[PathLike] = None, **params: Any) -> Spectrum:
    """The ``k`` smallest generalised eigenpairs of the cotangent Laplacian (zero modes included).

    ``mesh_or_V`` is a mesh path (cleaned as :func:`load` reads it), or ``V`` with ``F``
    (used as given: eigenvector rows are your vertices). Solved by certified shift-invert
    block Lanczos over a sparse Cholesky factor, with an inertia count as the certificate.
    With ``cache`` (a folder), the eigenbasis is stored and reused by wdd and the CLI.
    """
    path, V, F = _source(mesh_or_V, F)
    vals, vecs, res, info = _wdd.spectrum(path, V, F, _params(dict(params, k=k)), _cache(cache))
    return Spectrum(vals, vecs, res, json.loads(info))


class Curve:
    """A distribution curve ``wdd(M)``: ``F[i]`` is the share of vertex pairs whose spectral
    distance is at most the ``i``-th of ``bins + 1`` evenly spaced distances ``x[i]``.

    ``axis`` says what ``x`` is: ``"unit"`` (distances scaled to ``[0, 1]``), ``"zscore"``
    (``(d - mean) / std``, the paper's) or ``"mean"`` (``d / mean``). ``record`` is the full record the CLI's
    ``wdd curve`` writes (eigenvalues, weights, parameters, stats, timings, warnings);
    ``params_hash`` names the parameter setting (curves compare only within one); ``key`` is
    the curve's content key in the cache (``keys`` has every stage's); ``compared_by`` the
    distance that setting compares curves by (``curve.distance``: what :func:`distance` and
    :func:`matrix` take when not told; ``None`` for a curve made by hand, which then gets the
    library's default).
    """

    __slots__ = ("x", "F", "axis", "mode", "params_hash", "path", "class_", "key", "keys", "record",
                 "filter", "parts", "compared_by")

    def __init__(self, x, F, axis: str, mode: str = "exact", params_hash: Optional[str] = None,
                 path: Optional[str] = None, class_: Optional[str] = None, key: Optional[str] = None,
                 keys: Optional[Dict[str, Any]] = None, record: Optional[Dict[str, Any]] = None,
                 filter: Optional[str] = None, parts: Optional[Dict[str, Any]] = None,
                 compared_by: Optional[str] = None):
        self.x = np.asarray(x, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.float64)
        self.axis = axis
        self.mode = mode
        self.params_hash = params_hash
        self.path = path
        self.class_ = class_
        self.key = key
        self.keys = keys
        self.record = record
        self.filter = filter
        self.parts = parts
        self.compared_by = compared_by

    @classmethod
    def from_record(cls, r: Dict[str, Any]) -> "Curve":
        """The curve of an ok record (a dict from :func:`ingest` or a line of its JSONL)."""
        if r.get("status", "ok") != "ok" or r.get("x") is None:
            raise ValueError(f"{r.get('path')}: an error record has no curve ({r.get('error')})")
        keys = {"mesh": r.get("key"), "curve": r.get("curve_key")}
        # Records older than the field were compared by Fréchet, the default they were made under.
        return cls(r["x"], r["F"], r.get("axis", "unit"), r.get("mode") or "exact", r.get("params_hash") or None,
                   r.get("path"), r.get("class"), r.get("curve_key"), keys, None, r.get("filter") or None,
                   r.get("parts"), r.get("distance") or "frechet")

    @property
    def eigenvalues(self) -> Optional[np.ndarray]:
        """The eigenvalues used, ascending (zero modes included), when the record has them."""
        if self.record is None:
            return None
        return np.asarray(self.record["eigenvalues"], dtype=np.float64)

    @property
    def params(self) -> Optional[Dict[str, Any]]:
        """Every stage's parameters, when the record has them."""
        return None if self.record is None else self.record["params"]

    def distance(self, other: "Curve", kind: Optional[str] = None, wx: float = 1.0, wf: float = 1.0) -> float:
        """:func:`distance` to ``other``."""
        return distance(self, other, kind=kind, wx=wx, wf=wf)

    def __repr__(self) -> str:
        where = f" {self.path!r}" if self.path else ""
        return f"Curve({len(self.x)} points, axis={self.axis}{where})"


def curve(mesh_or_V: Any, F: Any = None, filter: Optional[str] = None, cache: Optional[PathLike] = None,
          **params: Any) -> Curve:
    """The curve ``wdd(M)`` of a mesh: a path, or ``V`` and ``F`` (cleaned as a file is).

    The same record as ``wdd curve`` on the command line, bit for bit. ``filter`` is the
    spectral filter (``wave``, the default and the paper's, ``heat``, ``commute``,
    ``biharmonic``; ``preset="paper"`` is the paper's whole setting); every other parameter is
    a keyword named as in ``pipeline.toml``. With ``cache`` (a folder or a store URL), every
    artifact is taken from it when present and stored when computed; without, nothing is kept.
    ``strict=True`` raises :class:`MeshError` for degenerate input instead of warning.
    """
    path, V, F = _source(mesh_or_V, F)
    if filter is not None:
        params = dict(params, filter=filter)
    rec, keys = _wdd.curve(path, V, F, _params(params), _cache(cache))
    rec = json.loads(rec)
    keys = json.loads(keys)
    return Curve(rec["x"], rec["F"], rec["axis"], rec["mode"], rec["params_hash"], rec.get("path"),
                 None, keys["curve"], keys, rec, compared_by=rec["params"]["curve"]["distance"])


def _points(c: Any) -> Tuple[np.ndarray, np.ndarray, str, Optional[str]]:
    if isinstance(c, Curve):
        return c.x, c.F, c.axis, c.params_hash
    raise ValueError(f"expected a wdd.Curve, got {type(c).__name__}")


def _compared_by(curves: Sequence[Curve]) -> Optional[str]:
    """The distance the curves' parameters name (one setting, so one), if any says."""
    named = {c.compared_by for c in curves if c.compared_by is not None}
    if len(named) > 1:
        raise ValueError(f"the curves name different distances {sorted(named)}: pass kind")
    return named.pop() if named else None


def distance(a: Curve, b: Curve, kind: Optional[str] = None, wx: float = 1.0, wf: float = 1.0) -> float:
    """The distance between two curves.

    Without ``kind``, the one the curves' parameters name (``curve.distance``: by default
    ``wasserstein``; with ``preset="paper"`` ``frechet``). ``wasserstein``: the area between
    the curves as functions of ``x`` (on the mean axis the Wasserstein-1 distance between the
    two distributions); ``frechet``: the discrete Fréchet distance between the polylines
    ``(x_i, F_i)`` under the ground metric ``sqrt((wx dx)^2 + (wf dF)^2)``; ``hausdorff`` under
    the same metric; ``l1``, ``linf`` between the ``F`` values; ``correlation`` (``1 -
    pearson``) and ``cosine``. Curves of different axes or parameter settings are refused.
    """
    xa, fa, axa, ha = _points(a)
    xb, fb, axb, hb = _points(b)
    kind = kind or _compared_by([a, b])
    if ha is not None and hb is not None and ha != hb:
        raise ValueError(f"the curves were computed with different parameters (params_hash {ha} and {hb})")
    return _wdd.distance(np.ascontiguousarray(xa), np.ascontiguousarray(fa), axa,
                         np.ascontiguousarray(xb), np.ascontiguousarray(fb), axb, kind, float(wx), float(wf))


def _record(line: str) -> Dict[str, Any]:
    r = json.loads(line)
    for k in ("x", "F"):
        if r.get(k) is not None:
            r[k] = np.asarray(r[k], dtype=np.float64)
    return r


class Ingest:
    """A collection streaming through the cached pipeline (what ``wdd ingest`` runs).

    Iterating yields each mesh's record, a dict as in the CLI's JSONL (``path``, ``class``,
    ``status``, ``x`` and ``F`` as arrays, ``stage`` and ``error`` for a failed mesh, ...), in
    input order as soon as it is done. A bad mesh gives an error record; the run goes on.
    ``summary`` is the run's summary (counts, per-stage times) once iteration ends.
    """

    def __init__(self, run: "_wdd.Ingest"):
        self._run = run

    def __iter__(self) -> Iterator[Dict[str, Any]]:
        for line in self._run:
            yield _record(line)

    @property
    def summary(self) -> Optional[Dict[str, Any]]:
        s = self._run.summary()
        return None if s is None else json.loads(s)

    def stop(self) -> None:
        """Takes no new meshes; those in flight finish and are still yielded."""
        self._run.stop()


def ingest(inputs: Union[PathLike, Sequence[PathLike]], cache: Optional[PathLike] = "cache", **params: Any) -> Ingest:
    """Runs meshes through every stage on the content-addressed cache, streaming records.

    ``inputs`` is a mesh file, a folder (searched recursively for .obj/.off/.ply), a
    manifest CSV (``path,class``), or a list of them. ``cache`` is the same folder (or store
    URL) the CLI uses, so nothing computed by either is computed again; ``None`` keeps
    nothing. Loading, eigenpairs and pair histograms run in parallel stages, as in the CLI.
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    return Ingest(_wdd.Ingest([os.fspath(i) for i in inputs], _params(params), _cache(cache)))


def read_curves(path: PathLike) -> List[Curve]:
    """The curves of a ``wdd ingest`` JSONL file (its ok records; error records are skipped)."""
    text, _errors = _wdd.read_curves(os.fspath(path))
    return [Curve.from_record(c) for c in json.loads(text)]


def matrix(curves: Union[PathLike, Sequence[Curve]], distance: Optional[str] = None, wx: float = 1.0,
           wf: float = 1.0, allow_duplicates: bool = False, descriptor: Optional[str] = None) -> np.ndarray:
    """The symmetric ``n x n`` matrix of distances between shapes (zero diagonal), as ``wdd matrix``.

    ``curves`` is a list of :class:`Curve` (or of ok records from :func:`ingest`) or a JSONL
    file. Records of ``wdd ingest`` carry *parts* by default (the other curve, ShapeDNA, D2, the
    heat signatures; ``collection.descriptor``), and are then compared by the combination they
    were ingested for (``heatw+wavew+dna``: each part's distances over their median in this
    collection, summed with those weights), as ``wdd matrix`` does; ``descriptor`` names another combination of
    the same parts, or ``"curve"``. With ``distance`` (``frechet``, ``hausdorff``, ``l1``,
    ``linf``, ``correlation``, ``cosine``, ``wasserstein``), or for curves without parts, the
    curves themselves are compared (without ``distance``, by the one their parameters name).
    As ``wdd matrix``, it refuses curves of several parameter settings or axes, and one mesh
    present twice (by path or by content key) unless ``allow_duplicates``.
    Computed in parallel without the GIL.
    """
    if distance is not None and descriptor not in (None, "curve"):
        raise ValueError("give a distance (between curves) or a descriptor (a combination), not both")
    if isinstance(curves, (str, os.PathLike)):
        curves = read_curves(curves)
    curves = [c if isinstance(c, Curve) else Curve.from_record(c) for c in curves]
    if not curves:
        return np.zeros((0, 0))
    lengths = {len(c.x) for c in curves}
    if len(lengths) != 1:
        raise ValueError(f"the curves have different lengths {sorted(lengths)}: compute them with one bins")
    labels = [c.path if c.path is not None else str(i) for i, c in enumerate(curves)]
    X = np.ascontiguousarray(np.stack([c.x for c in curves]))
    Fs = np.ascontiguousarray(np.stack([c.F for c in curves]))
    keys = [None if c.keys is None else c.keys.get("mesh") for c in curves]
    parts = [None if c.parts is None else json.dumps(c.parts) for c in curves]
    if descriptor is None:
        descriptor = "curve" if distance is not None else "auto"
    distance = distance or _compared_by(curves)
    return _wdd.matrix(X, Fs, labels, [c.axis for c in curves], [c.params_hash for c in curves], keys,
                       distance, float(wx), float(wf), bool(allow_duplicates),
                       [c.filter for c in curves], parts, descriptor)


def evaluate(D: Any, labels: Sequence[Any]) -> Dict[str, Any]:
    """Retrieval scores of a distance matrix against one class label per row.

    Each shape queries all others: ``nn`` (nearest neighbour in its class), ``ft`` and ``st``
    (first and second tier: the share of its class in the ``C - 1`` and ``2(C - 1)`` nearest,
    for a class of ``C``), ``e`` (E-measure at 32), ``dcg``, ``pr`` (interpolated precision at
    ``recall``), averaged over queries, and per class in ``classes``; ``dunn`` is the Dunn
    index (smallest between-class over largest within-class distance). ``confused`` lists
    class pairs by how often one's shapes sit in the other's first tier, ``first_wrong`` each
    query's first answer of another class (rank 1: a wrong nearest neighbour). Queries whose
    class has one member are skipped and counted.
    """
    D = np.ascontiguousarray(D, dtype=np.float64)
    return json.loads(_wdd.evaluate(D, [str(l) for l in labels]))
