"""The Python API against the CLI, SciPy and libigl, and as a native extension should behave."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

import wdd
from conftest import torus, write_off


def test_version_is_the_cli_version(cli):
    assert cli("--version").stdout.split()[-1] == wdd.__version__


def test_load_gives_arrays_and_a_report(tmp_path):
    V, F = torus(16, 8)
    p = write_off(tmp_path / "t.off", V, F)
    V2, F2, rep = wdd.load(p, report=True)
    assert V2.dtype == np.float64 and V2.shape == V.shape
    assert F2.dtype == np.int64 and F2.shape == F.shape
    # Cleaning renumbers by first appearance; the triangles are the same geometry.
    np.testing.assert_array_equal(np.sort(V2[F2].reshape(-1, 9), 0), np.sort(V[F].reshape(-1, 9), 0))
    assert rep["components"] == 1 and rep["boundary_edges"] == 0
    # The arrays of wdd.load are already clean: loading them again changes nothing.
    p2 = write_off(tmp_path / "t2.off", V2, F2)
    V3, F3 = wdd.load(p2)
    np.testing.assert_array_equal(V2, V3)
    np.testing.assert_array_equal(F2, F3)


def test_curve_is_the_clis_bit_for_bit(cli, tmp_path):
    V, F = torus(30, 14, jitter=0.02)
    p = write_off(tmp_path / "t.off", V, F)
    out = tmp_path / "c.json"
    for preset in (None, "paper"):
        extra = ["--preset", preset] if preset else []
        cli("curve", p, "--no-cache", "-o", out, *extra)
        ref = json.loads(out.read_text())
        kw = {"preset": preset} if preset else {}
        for c in (wdd.curve(p, **kw), wdd.curve(*wdd.load(p), **kw)):
            assert c.x.tolist() == ref["x"] and c.F.tolist() == ref["F"]
            assert c.eigenvalues.tolist() == ref["eigenvalues"]
            assert c.params_hash == ref["params_hash"] and c.axis == ref["axis"]


def test_keywords_are_pipeline_toml_names(tmp_path):
    V, F = torus(20, 10, jitter=0.01)
    p = write_off(tmp_path / "t.off", V, F)
    c = wdd.curve(p, k=30, axis="zscore", bins=49, mass="voronoi")
    assert len(c.x) == 50 and c.axis == "zscore"
    assert c.params["eigen"]["k"] == 30 and c.params["operators"]["mass"] == "voronoi"
    # Same parameters by the config file route give the same hash as by keywords.
    toml = tmp_path / "p.toml"
    toml.write_text('[eigen]\nk = 30\n[operators]\nmass = "voronoi"\n[curve]\naxis = "zscore"\n')
    assert wdd.curve(p, config=toml).params_hash == wdd.curve(p, k=30, mass="voronoi", axis="zscore").params_hash
    assert "eigen.k" in wdd.parameters()


@pytest.mark.parametrize(
    "kw, names",
    [
        ({"kk": 3}, "kk"),
        ({"k": "many"}, "`k`"),
        ({"k": 0}, "eigen.k"),
        ({"axis": "sideways"}, "axis"),
        ({"filter": "blur"}, "filter"),
        ({"preset": "fancy"}, "preset"),
        ({"pairs": {"mode": "sampled"}}, "pairs"),
        ({"weights": "volume"}, "weights"),
    ],
)
def test_bad_parameters_raise_value_error_naming_them(tmp_path, kw, names):
    V, F = torus(12, 6)
    with pytest.raises(ValueError, match=names):
        wdd.curve(V, F, **kw)


def test_area_weights_with_sampled_pairs_in_either_order():
    # Keywords are set together and then checked, so the pair that needs the other may come
    # first; area weights change the curve and its parameter hash, vertex weights are the
    # default and stay out of the parameters (so earlier hashes hold).
    V, F = torus(20, 10, jitter=0.01)
    pairs = {"mode": "sampled", "eps": 1e-2, "alpha": 1e-3, "seed": 0}
    a = wdd.curve(V, F, k=30, **{"histogram.weights": "area", "pairs": pairs})
    b = wdd.curve(V, F, k=30, weights="area", **{"histogram.pairs": pairs})
    assert a.params["histogram"]["weights"] == "area" and a.F.tolist() == b.F.tolist()
    v = wdd.curve(V, F, k=30, pairs=pairs)
    assert "weights" not in v.params["histogram"] and v.params_hash != a.params_hash
    assert v.F.tolist() != a.F.tolist()
    # Exact pairs take area weights too: every pair once, a curve of its own.
    e = wdd.curve(V, F, k=30, weights="area")
    assert e.params["histogram"]["weights"] == "area" and e.mode == "exact"
    assert e.record["stats"]["n_pairs"] == len(V) * (len(V) - 1) // 2
    assert e.F.tolist() != wdd.curve(V, F, k=30).F.tolist()


def test_bad_meshes_raise_mesh_error_with_file_stage_and_reason(tmp_path):
    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(wdd.MeshError) as e:
        wdd.curve(bad)
    assert isinstance(e.value, ValueError)
    assert e.value.file == str(bad) and e.value.stage == "mesh" and e.value.reason
    with pytest.raises(FileNotFoundError):
        wdd.load(tmp_path / "missing.off")
    V, F = torus(12, 6)
    with pytest.raises(wdd.MeshError, match="references vertex") as e:
        wdd.operators(V, np.vstack([F, [[0, 1, len(V) + 5]]]))
    assert e.value.file is None and e.value.stage == "mesh"
    with pytest.raises(wdd.MeshError, match="in no triangle"):
        wdd.spectrum(np.vstack([V, [[9.0, 9.0, 9.0]]]), F)
    with pytest.raises(ValueError, match="integer"):
        wdd.operators(V, F.astype(float))
    with pytest.raises(wdd.MeshError, match="strict"):
        wdd.curve(np.vstack([V, V + 10]), np.vstack([F, F + len(V)]), strict=True)


def test_operators_match_libigl_on_clean_meshes(tmp_path, meshes_dir):
    igl = pytest.importorskip("igl")
    cases = [torus(24, 12, jitter=0.02)]
    for rel in ("camel_gallop_pyfm/camel-gallop-01.off", "tosca/wolf0.off"):
        if (meshes_dir / rel).exists():
            cases.append(wdd.load(meshes_dir / rel))
    for V, F in cases:
        for mass, kind in (("barycentric", igl.MASSMATRIX_TYPE_BARYCENTRIC), ("voronoi", igl.MASSMATRIX_TYPE_VORONOI)):
            L, M = wdd.operators(V, F, mass=mass)
            Li = -igl.cotmatrix(V, F)
            Mi = igl.massmatrix(V, F, kind)
            scale = abs(Li).max()
            assert abs(L - Li).max() <= 1e-12 * scale
            assert abs(M - Mi).max() <= 1e-12 * Mi.diagonal().max()


def test_operators_match_libigl_without_shared_meshes():
    igl = pytest.importorskip("igl")
    V, F = torus(18, 9, jitter=0.03, seed=4)
    L, M = wdd.operators(V, F)
    assert abs(L + igl.cotmatrix(V, F)).max() <= 1e-12 * abs(L).max()
    assert abs(M - igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC)).max() <= 1e-12 * M.max()


def _eigsh_check(V, F, k):
    sla = pytest.importorskip("scipy.sparse.linalg")
    L, M = wdd.operators(V, F)
    s = wdd.spectrum(V, F, k=k)
    ref = np.sort(sla.eigsh(L, k=k, M=M, sigma=-1e-3, which="LM", tol=1e-14)[0])
    lam1 = s.eigenvalues[s.n_zero]
    rel = np.abs(s.eigenvalues - ref) / np.maximum(np.abs(ref), lam1)
    assert rel.max() <= 1e-8, rel.max()
    phi = s.eigenvectors
    assert phi.shape == (len(V), k)
    np.testing.assert_allclose(phi.T @ (M @ phi), np.eye(k), atol=1e-9)
    r = L @ phi - (M @ phi) * s.eigenvalues
    assert np.abs(r).max() <= 1e-6 * max(1.0, s.eigenvalues[-1]) * abs(M).max()
    assert s.certificate is None or s.certificate["count"] >= k - s.n_zero - 1


def test_spectrum_matches_scipy_eigsh_on_a_torus():
    _eigsh_check(*torus(40, 20, jitter=0.02), k=40)


def test_spectrum_matches_scipy_eigsh_on_the_shared_meshes(meshes_dir):
    for rel in ("camel_gallop_pyfm/camel-gallop-01.off", "tosca/wolf0.off"):
        if (meshes_dir / rel).exists():
            _eigsh_check(*wdd.load(meshes_dir / rel), k=40)


def test_eigenvectors_are_a_view_of_the_solver_output():
    s = wdd.spectrum(*torus(30, 15), k=20)
    assert s.eigenvectors.flags["F_CONTIGUOUS"] and not s.eigenvectors.flags["OWNDATA"]
    assert s.eigenvectors.base is not None and s.eigenvectors.base.size == s.eigenvectors.size


def test_distance_matrix_and_evaluate_match_the_cli(cli, collection, tmp_path):
    records = tmp_path / "curves.jsonl"
    cli("ingest", collection, "--cache", tmp_path / "cache", "-o", records)
    curves = wdd.read_curves(records)
    assert sorted(c.path for c in curves) == sorted(os.listdir(collection))
    assert all(c.parts["descriptor"] == "heatw+wavew+dna" for c in curves)

    def cli_matrix(*flags):
        out = tmp_path / "D.csv"
        cli("matrix", records, "-o", out, *flags)
        rows = [l.split(",") for l in out.read_text().splitlines()]
        labels = rows[0][1:]
        ref = np.array([[float(v) for v in r[1:]] for r in rows[1:]])
        order = [labels.index(c.path) for c in curves]
        return out, ref[np.ix_(order, order)]

    # The default: the records' combination, bit for bit the CLI's; any other weighting of
    # the same parts, and the curves alone, likewise.
    D = wdd.matrix(curves)
    out, ref = cli_matrix()
    np.testing.assert_array_equal(D, ref)
    np.testing.assert_array_equal(wdd.matrix(records), D)
    np.testing.assert_array_equal(wdd.matrix(curves, descriptor="heatw+0.5dna"),
                                  cli_matrix("--descriptor", "heatw+0.5dna")[1])
    # The heat-signature part rides in every record: six times of 32 quantiles.
    assert all(len(c.parts["hks"]) == 6 * 32 for c in curves)
    with_hks = wdd.matrix(curves, descriptor="heatw+dna+hks")
    np.testing.assert_array_equal(with_hks, cli_matrix("--descriptor", "heatw+dna+hks")[1])
    assert not np.array_equal(with_hks, D)
    # The curves alone, by the distance their parameters name (Wasserstein-1 by default).
    assert all(c.compared_by == "wasserstein" for c in curves)
    curve_only = wdd.matrix(curves, distance="wasserstein")
    np.testing.assert_array_equal(curve_only, cli_matrix("--descriptor", "curve")[1])
    assert not np.array_equal(wdd.matrix(curves, distance="frechet"), curve_only)
    np.testing.assert_array_equal(wdd.matrix(curves, descriptor="curve"), curve_only)
    assert not np.array_equal(curve_only, D)
    with pytest.raises(ValueError, match="not both"):
        wdd.matrix(curves, distance="l1", descriptor="heat+d2")
    out, _ = cli_matrix()
    assert np.all(D == D.T) and np.all(np.diag(D) == 0)
    classes = tmp_path / "classes.csv"
    classes.write_text("path,class\n" + "".join(f"{c.path},{c.path[:-5]}\n" for c in curves))
    ref_eval = json.loads(cli("eval", out, "--classes", classes, "--json").stdout)
    got = wdd.evaluate(D, [c.path[:-5] for c in curves])
    for k in ("nn", "ft", "st", "e", "dcg", "dunn"):
        assert got[k] == ref_eval[k], k
    # A collection of several parameter settings is refused, as by `wdd matrix`.
    other = wdd.curve(collection / "thin0.off", axis="zscore")
    with pytest.raises(ValueError, match="x-axes|parameter"):
        wdd.matrix(curves + [other])
    with pytest.raises(ValueError, match="repeat"):
        wdd.matrix(curves + [curves[0]])


def test_distance_refuses_mixed_settings(tmp_path):
    V, F = torus(16, 8, jitter=0.01)
    a, b = wdd.curve(V, F), wdd.curve(V, F, axis="zscore")
    with pytest.raises(ValueError):
        wdd.distance(a, b)
    assert wdd.distance(a, a) == 0.0
    c = wdd.curve(*torus(16, 10, jitter=0.01))
    for kind in ("frechet", "hausdorff", "l1", "linf", "correlation", "cosine", "wasserstein"):
        d = wdd.distance(a, c, kind=kind)
        assert d >= 0 and d == wdd.distance(c, a, kind=kind)
    # Without a kind, the one the curves' parameters name: Wasserstein-1 by default, the
    # paper's Fréchet under its preset; a curve made by hand gets the library's default.
    assert (a.compared_by, a.axis) == ("wasserstein", "mean")
    assert wdd.distance(a, c) == wdd.distance(a, c, kind="wasserstein")
    pa, pc = wdd.curve(V, F, preset="paper"), wdd.curve(*torus(16, 10, jitter=0.01), preset="paper")
    assert pa.compared_by == "frechet"
    assert wdd.distance(pa, pc) == wdd.distance(pa, pc, kind="frechet") != wdd.distance(pa, pc, kind="wasserstein")
    bare_a, bare_c = wdd.Curve(a.x, a.F, "mean"), wdd.Curve(c.x, c.F, "mean")
    assert wdd.distance(bare_a, bare_c) == wdd.distance(a, c)


def test_wasserstein_on_the_mean_axis_is_the_area_between_the_cdfs():
    # Two tori on the mean axis: their x grids differ, and the distance is the integral of
    # |F - F'| over x, each curve 0 before its first point (F[0] is mass at the smallest
    # distance), linear between its points and 1 after the last.
    a = wdd.curve(*torus(16, 8, jitter=0.01), axis="mean")
    c = wdd.curve(*torus(20, 6, jitter=0.01), axis="mean")
    assert a.axis == "mean" and not np.allclose(a.x, c.x)
    t = np.linspace(min(a.x[0], c.x[0]) - 0.5, max(a.x[-1], c.x[-1]) + 0.5, 400_001)
    fa, fc = np.interp(t, a.x, a.F, left=0.0), np.interp(t, c.x, c.F, left=0.0)
    want = np.trapezoid(np.abs(fa - fc), t) if hasattr(np, "trapezoid") else np.trapz(np.abs(fa - fc), t)
    got = wdd.distance(a, c, kind="wasserstein")
    assert got > 0.005 and abs(got - want) < 1e-8


def test_ingest_streams_records_and_shares_the_cache_with_the_cli(cli, collection, tmp_path):
    (collection / "broken.off").write_text("OFF\n2 1 0\n0 0 0\n")
    cache = tmp_path / "cache"
    run = wdd.ingest(collection, cache=cache)
    records = list(run)
    assert [r["path"] for r in records] == sorted(os.listdir(collection))
    bad = [r for r in records if r["status"] == "error"]
    assert [r["path"] for r in bad] == ["broken.off"] and bad[0]["stage"] == "mesh"
    ok = [r for r in records if r["status"] == "ok"]
    assert all(isinstance(r["F"], np.ndarray) and len(r["F"]) == 100 for r in ok)
    s = run.summary
    assert s["counts"]["ok"] == 4 and s["counts"]["failed"] == 1
    # The CLI finds everything the Python run computed ...
    summary = tmp_path / "s.json"
    out = tmp_path / "r.jsonl"
    cli("ingest", collection, "--cache", cache, "--summary", summary, "-o", out, code=1)
    stages = json.loads(summary.read_text())["stages"]
    assert all(v["computed"] == 0 for k, v in stages.items() if k != "mesh"), stages
    cli_records = [json.loads(l) for l in out.read_text().splitlines()]
    for a, b in zip(ok, [r for r in cli_records if r["status"] == "ok"]):
        assert a["F"].tolist() == b["F"] and a["curve_key"] == b["curve_key"]
    # Records go straight into a matrix, the same as the CLI's records read back.
    np.testing.assert_array_equal(wdd.matrix(ok), wdd.matrix(out))
    # The records' parts are the CLI's; with descriptor="curve" there are none, and the
    # matrix of such records is their curves'.
    for a, b in zip(ok, [r for r in cli_records if r["status"] == "ok"]):
        assert a["parts"]["dna"] == b["parts"]["dna"] and a["parts"]["d2"] == b["parts"]["d2"]
    plain = [r for r in wdd.ingest(collection, cache=cache, descriptor="curve") if r["status"] == "ok"]
    assert all("parts" not in r for r in plain)
    np.testing.assert_array_equal(wdd.matrix(plain), wdd.matrix(ok, distance="wasserstein"))
    with pytest.raises(ValueError, match="no curve"):
        wdd.matrix(records)
    # ... and Python finds what the CLI computed.
    V, F = torus(22, 11, jitter=0.01, seed=9)
    p = write_off(tmp_path / "new.off", V, F)
    cli("curve", p, "--cache", cache, "-o", tmp_path / "new.json")
    c = wdd.curve(p, cache=cache)
    assert c.keys["computed"] == []
    assert c.F.tolist() == json.loads((tmp_path / "new.json").read_text())["F"]


def test_heavy_calls_release_the_gil():
    """While one thread is inside wdd.spectrum, another keeps running Python code."""
    V, F = torus(160, 80, jitter=0.01)  # 12.8k vertices: long enough to watch
    inside = {}

    def work():
        inside["start"] = time.perf_counter()
        wdd.spectrum(V, F, k=60)
        inside["end"] = time.perf_counter()

    t = threading.Thread(target=work)
    ticks = []
    t.start()
    while t.is_alive():
        ticks.append(time.perf_counter())
        time.sleep(0.001)
    t.join()
    during = [x for x in ticks if inside["start"] < x < inside["end"]]
    # With the GIL held for the whole call, this thread could not run at all inside it.
    assert len(during) >= 20, (len(during), inside["end"] - inside["start"])


def test_two_threads_compute_two_curves_side_by_side():
    """Two threads give the same curves as one after the other (no shared state)."""
    meshes = [torus(40, 20, jitter=0.01, seed=s) for s in range(2)]
    alone = [wdd.curve(V, F).F for V, F in meshes]
    got = [None, None]

    def work(i):
        got[i] = wdd.curve(*meshes[i]).F

    ts = [threading.Thread(target=work, args=(i,)) for i in range(2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for a, b in zip(alone, got):
        np.testing.assert_array_equal(a, b)


CHILD = textwrap.dedent(
    """
    import sys, time, numpy as np, wdd
    sys.path.insert(0, {tests!r})
    from conftest import torus, write_off
    what, cache = sys.argv[1], sys.argv[2]
    V, F = torus(300, 200, jitter=0.01)  # 60k vertices: several seconds of work
    path = write_off(cache + ".off", V, F)
    print("started", flush=True)
    t = time.perf_counter()
    try:
        if what == "spectrum":
            wdd.spectrum(V, F, k=100, cache=cache)
        else:
            for r in wdd.ingest(path, cache=cache):
                pass
        print("finished", flush=True)
    except KeyboardInterrupt:
        print("interrupted", time.perf_counter() - t, flush=True)
    """
)


@pytest.mark.parametrize("what", ["spectrum", "ingest"])
def test_ctrl_c_raises_keyboard_interrupt_and_leaves_the_cache_valid(what, tmp_path, cli):
    script = tmp_path / "child.py"
    script.write_text(CHILD.format(tests=os.path.dirname(__file__)))
    cache = tmp_path / "cache"
    p = subprocess.Popen([sys.executable, str(script), what, str(cache)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "started"
    time.sleep(1.5)
    sent = time.perf_counter()
    p.send_signal(signal.SIGINT)
    out = p.communicate(timeout=120)[0]
    waited = time.perf_counter() - sent
    assert out.startswith("interrupted"), out
    print(f"{what}: stopped {waited:.2f} s after SIGINT")
    # Every entry written before the stop verifies (exit 0: nothing removed).
    if cache.exists():
        cli("cache", "verify", "--cache", cache)


def test_a_cache_secret_keys_the_entries_python_writes_and_reads(cli, collection, tmp_path):
    secret = tmp_path / "team.secret"
    secret.write_text("a python team secret 0123456789\n")
    secret.chmod(0o600)
    cache = tmp_path / "cache"
    keyed = {r["path"]: r["F"].tolist() for r in wdd.ingest(collection, cache=cache, secret_file=str(secret))}
    # The CLI with the same secret reads everything; without it, nothing keyed is read.
    summary, out = tmp_path / "s.json", tmp_path / "r.jsonl"
    cli("ingest", collection, "--cache", cache, "--summary", summary, "-o", out,
        env={"WDD_CACHE_SECRET_FILE": str(secret)})
    s = json.loads(summary.read_text())
    assert s["cache_rejected"] == 0 and s["stages"]["curve"]["computed"] == 0, s
    run = wdd.ingest(collection, cache=cache)
    plain = {r["path"]: r["F"].tolist() for r in run}
    assert plain == keyed
    assert run.summary["cache_keyed_unread"] >= len(keyed)
    (tmp_path / "short").write_text("short")
    (tmp_path / "short").chmod(0o600)
    (tmp_path / "exposed").write_text("a secret that everyone can read\n")
    (tmp_path / "exposed").chmod(0o644)
    for name, says in [("missing", "missing"), ("short", "holds 5 bytes"), ("exposed", "mode 644")]:
        bad = tmp_path / name
        with pytest.raises(ValueError, match=says):
            wdd.curve(next(iter(sorted(collection.iterdir()))), cache=cache, secret_file=str(bad))


def test_the_knn_graph_loads_in_one_line_with_scipy(cli, collection, tmp_path):
    import scipy.sparse

    records = tmp_path / "curves.jsonl"
    cli("ingest", collection, "--cache", tmp_path / "cache", "-o", records)
    cli("knn", records, "-k", "2", "-o", tmp_path / "knn.npz")
    cli("knn", records, "-k", "2", "-o", tmp_path / "knn.csv")
    g = scipy.sparse.load_npz(tmp_path / "knn.npz")
    paths = (tmp_path / "knn.paths.txt").read_text().splitlines()
    n = len(paths)
    assert g.shape == (n, n) and g.nnz == 2 * n
    rows = [l.split(",") for l in (tmp_path / "knn.csv").read_text().splitlines()[1:]]
    for path, neighbour, rank, distance in rows:
        i, j = paths.index(path), paths.index(neighbour)
        assert g[i, j] == float(distance)
    # The graph's distances are the curves' matrix's (k-NN compares curves, not combinations).
    D = wdd.matrix(records, descriptor="curve")
    r, c = g.nonzero()
    np.testing.assert_array_equal(np.asarray(g[r, c]).ravel(), D[r, c])
