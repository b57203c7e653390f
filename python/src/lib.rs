//! `wdd._wdd`: the native half of the `wdd` Python package, a thin PyO3 layer over the wdd
//! library. It converts arrays and strings at the edge and calls the library; every algorithm
//! lives in the library. The friendly API (keyword parameters, `Curve` and `Spectrum`
//! objects, SciPy matrices, docstrings) is `python/wdd/__init__.py`.
//!
//! Conventions at this boundary:
//! - parameters arrive as one JSON object (the keyword arguments; `config` names a
//!   `pipeline.toml` and `preset` a preset), applied with [`Config::set`], so a name or value the
//!   library refuses is a `ValueError` naming the parameter;
//! - heavy calls run on a worker thread while the caller waits without the GIL, polling for
//!   signals: Ctrl-C stops the library's long loops ([`wdd::cancel`]), waits for them to unwind
//!   (finished artifacts stay cached) and raises `KeyboardInterrupt`;
//! - records and reports cross as JSON text (the same text the CLI writes), big arrays as
//!   NumPy arrays that take over the library's vectors without a copy.

use numpy::{
    IntoPyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use wdd::cache::Cache;
use wdd::config::Config;
use wdd::curve::{Axis, Curve, DistanceKind, GroundMetric};
use wdd::inputs::Input;
use wdd::pipeline::{self, WddError};

pyo3::create_exception!(
    wdd,
    MeshError,
    PyValueError,
    "A mesh wdd cannot use. `file` is the mesh file (None for arrays), `stage` the stage that \
     failed (mesh, operators, eigen, embedding, histogram, curve) and `reason` why."
);

/// How often a waiting call looks for Ctrl-C.
const POLL: Duration = Duration::from_millis(20);

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A `MeshError` carrying `file`, `stage` and `reason`.
fn mesh_error(py: Python<'_>, file: Option<String>, stage: &str, reason: String) -> PyErr {
    let msg = match &file {
        Some(f) => format!("{f}: {stage}: {reason}"),
        None => format!("{stage}: {reason}"),
    };
    let err = MeshError::new_err(msg);
    let v = err.value(py);
    let _ = v.setattr("file", file);
    let _ = v.setattr("stage", stage);
    let _ = v.setattr("reason", reason);
    err
}

/// A pipeline failure as Python sees it: `KeyboardInterrupt` when stopped, else `MeshError`.
fn wdd_error(py: Python<'_>, file: Option<String>, e: WddError) -> PyErr {
    if e.is_interrupted() {
        return PyKeyboardInterrupt::new_err(e.to_string());
    }
    if let WddError::Mesh(m) = &e {
        if let wdd::mesh::MeshErrorKind::Io(io) = &m.kind {
            if io.kind() == std::io::ErrorKind::NotFound {
                return pyo3::exceptions::PyFileNotFoundError::new_err(m.to_string());
            }
        }
    }
    let stage = e.stage().name();
    let reason = match &e {
        WddError::Mesh(m) => m.kind.to_string(),
        other => {
            let s = other.to_string();
            s.strip_prefix(&format!("{stage}: "))
                .map(str::to_string)
                .unwrap_or(s)
        }
    };
    mesh_error(py, file, stage, reason)
}

/// Runs `f` on a worker thread while this thread waits without the GIL, checking for signals
/// every [`POLL`]. On Ctrl-C (or any pending Python exception from a signal handler) it asks
/// the library to stop, waits for `f` to return, re-arms the stop flag and raises.
fn cancellable<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    std::thread::scope(|s| {
        let (tx, rx) = crossbeam_channel::bounded(1);
        let worker = s.spawn(move || {
            // A panic is caught here and raised as RuntimeError, never unwound into Python.
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
            let _ = tx.send(r);
        });
        loop {
            match py.detach(|| rx.recv_timeout(POLL)) {
                Ok(r) => {
                    let _ = worker.join();
                    return r.map_err(|p| {
                        let msg = p
                            .downcast_ref::<&str>()
                            .map(|s| s.to_string())
                            .or_else(|| p.downcast_ref::<String>().cloned())
                            .unwrap_or_default();
                        PyRuntimeError::new_err(format!("wdd: internal error (a bug): {msg}"))
                    });
                }
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                    return Err(PyRuntimeError::new_err(
                        "wdd: the computation ended without a result",
                    ));
                }
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        wdd::cancel::request();
                        let _ = py.detach(|| worker.join());
                        wdd::cancel::reset();
                        return Err(e);
                    }
                }
            }
        }
    })
}

/// The configuration of a call: `config` (a `pipeline.toml`), then `preset`, then every other
/// key of `params` (a JSON object), all set and then checked together by [`Config::set_all`].
fn config(params: &str) -> PyResult<Config> {
    let mut map: serde_json::Map<String, serde_json::Value> =
        serde_json::from_str(params).map_err(value_error)?;
    let mut cfg = match map.remove("config") {
        None | Some(serde_json::Value::Null) => Config::default(),
        Some(serde_json::Value::String(p)) => Config::load(p.as_ref()).map_err(value_error)?,
        Some(v) => return Err(value_error(format!("config must be a path, got {v}"))),
    };
    match map.remove("preset") {
        None | Some(serde_json::Value::Null) => {}
        Some(serde_json::Value::String(p)) => cfg.apply_preset(&p).map_err(value_error)?,
        Some(v) => return Err(value_error(format!("preset must be a name, got {v}"))),
    }
    cfg.set_all(map).map_err(value_error)?;
    Ok(cfg)
}

/// The cache at `location` (`None`: no cache, everything computed and nothing kept).
fn open_cache(location: Option<&str>, cfg: &Config) -> PyResult<Cache> {
    match location {
        None => Ok(Cache::none()),
        Some(l) => {
            let secret = cfg.cache.secret().map_err(value_error)?;
            Ok(Cache::at(l, &cfg.pipeline.local_cache)
                .map_err(value_error)?
                .with_secret(secret))
        }
    }
}

fn input(path: &std::path::Path) -> Input {
    Input {
        file: path.to_path_buf(),
        name: path.display().to_string(),
        class: None,
    }
}

/// Vertices and triangles as the library takes them.
type Arrays = (Vec<[f64; 3]>, Vec<[u64; 3]>);

/// `(V, F)` arrays as the library's vertices and faces.
fn arrays(v: &PyReadonlyArray2<'_, f64>, f: &PyReadonlyArray2<'_, i64>) -> PyResult<Arrays> {
    let (vs, fs) = (v.shape(), f.shape());
    if vs[1] != 3 || fs[1] != 3 {
        return Err(value_error(format!(
            "V must be n x 3 and F m x 3 (triangles), got {vs:?} and {fs:?}"
        )));
    }
    let vertices = v
        .as_array()
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2]])
        .collect();
    let mut faces = Vec::with_capacity(fs[0]);
    for (i, r) in f.as_array().rows().into_iter().enumerate() {
        if r.iter().any(|&x| x < 0) {
            return Err(value_error(format!("F[{i}] has a negative index: {r}")));
        }
        faces.push([r[0] as u64, r[1] as u64, r[2] as u64]);
    }
    Ok((vertices, faces))
}

/// The mesh of arrays in their own order (checked, not cleaned).
fn mesh_as_given(
    py: Python<'_>,
    v: &PyReadonlyArray2<'_, f64>,
    f: &PyReadonlyArray2<'_, i64>,
) -> PyResult<wdd::mesh::Mesh> {
    let (vertices, faces) = arrays(v, f)?;
    // No faces at all: a point cloud.
    let mesh = if faces.is_empty() {
        wdd::mesh::Mesh::from_points(vertices)
    } else {
        wdd::mesh::Mesh::from_arrays(vertices, &faces)
    };
    mesh.map_err(|e| mesh_error(py, None, "mesh", e.to_string()))
}

/// The cleaned mesh of arrays, as the loader cleans a file (so a curve of `wdd.load`'s arrays
/// is the curve of the file).
fn mesh_cleaned(
    py: Python<'_>,
    v: &PyReadonlyArray2<'_, f64>,
    f: &PyReadonlyArray2<'_, i64>,
) -> PyResult<(wdd::mesh::Mesh, wdd::mesh::MeshReport)> {
    let (vertices, faces) = arrays(v, f)?;
    // No faces at all: a point cloud.
    let raw = wdd::mesh::RawMesh {
        polygons: faces.len(),
        file_vertices: vertices.len(),
        points: faces.is_empty(),
        vertices,
        faces,
    };
    wdd::mesh::clean(raw).map_err(|e| mesh_error(py, None, "mesh", e.to_string()))
}

/// `V` (`n x 3`), `F` (`m x 3`) and the loader's report (JSON).
type LoadedArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<i64>>, String);

/// `(V, F, report_json)` of a mesh file, cleaned as every wdd command reads it.
#[pyfunction]
fn load<'py>(py: Python<'py>, path: PathBuf) -> PyResult<LoadedArrays<'py>> {
    let (mesh, report) = py
        .detach(|| wdd::mesh::load(&path))
        .map_err(|e| match &e.kind {
            wdd::mesh::MeshErrorKind::Io(io) if io.kind() == std::io::ErrorKind::NotFound => {
                pyo3::exceptions::PyFileNotFoundError::new_err(e.to_string())
            }
            kind => mesh_error(
                py,
                Some(e.path.display().to_string()),
                "mesh",
                kind.to_string(),
            ),
        })?;
    let n = mesh.n_vertices();
    let m = mesh.faces.len();
    let v: Vec<f64> = mesh.vertices.iter().flatten().copied().collect();
    let f: Vec<i64> = mesh.faces.iter().flatten().map(|&i| i as i64).collect();
    Ok((
        v.into_pyarray(py).reshape([n, 3])?,
        f.into_pyarray(py).reshape([m, 3])?,
        serde_json::to_string(&report).expect("report"),
    ))
}

/// The stiffness matrix as CSC arrays `(indptr, indices, data)` (it is symmetric, so they
/// are also its CSR arrays), the lumped mass diagonal and the area.
type OperatorArrays<'py> = (
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
);

/// `L` and `B` of `(V, F)` as given (vertex `i` is row `i`).
#[pyfunction]
fn operators<'py>(
    py: Python<'py>,
    v: PyReadonlyArray2<'py, f64>,
    f: PyReadonlyArray2<'py, i64>,
    params: &str,
) -> PyResult<OperatorArrays<'py>> {
    let cfg = config(params)?;
    let mesh = mesh_as_given(py, &v, &f)?;
    let ops = cancellable(py, || wdd::operators::build(&mesh, &cfg.operators))?
        .map_err(|e| mesh_error(py, None, "operators", e.to_string()))?;
    let area = ops.area;
    let mass = ops.mass;
    let (indptr, indices, data) = ops.stiffness.into_raw_storage();
    Ok((
        indptr
            .into_iter()
            .map(|i| i as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
        indices
            .into_iter()
            .map(|i| i as i64)
            .collect::<Vec<_>>()
            .into_pyarray(py),
        data.into_pyarray(py),
        mass.into_pyarray(py),
        area,
    ))
}

/// Eigenvalues, eigenvectors (`n x k`, column-major), residuals and a JSON report.
type SpectrumArrays<'py> = (
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    String,
);

/// The `k` smallest eigenpairs of `L phi = lambda B phi`, of a file (`path`, cleaned) or of
/// arrays as given, through `cache`.
#[pyfunction]
#[pyo3(signature = (path, v, f, params, cache))]
fn spectrum<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    v: Option<PyReadonlyArray2<'py, f64>>,
    f: Option<PyReadonlyArray2<'py, i64>>,
    params: &str,
    cache: Option<&str>,
) -> PyResult<SpectrumArrays<'py>> {
    let cfg = config(params)?;
    let store = open_cache(cache, &cfg)?;
    let file = path.as_ref().map(|p| p.display().to_string());
    let result = match (&path, v, f) {
        (Some(p), None, None) => {
            cancellable(py, || pipeline::resolve_spectrum(&input(p), &cfg, &store))?
        }
        (None, Some(v), Some(f)) => {
            let mesh = mesh_as_given(py, &v, &f)?;
            cancellable(py, || {
                pipeline::resolve_mesh_spectrum(&mesh, Default::default(), &cfg, &store)
            })?
        }
        _ => return Err(value_error("give a path, or both V and F")),
    };
    let s = result.map_err(|e| wdd_error(py, file, e))?;
    let basis = s.basis;
    let (n, k) = (basis.n, basis.eigenvalues.len());
    let info = serde_json::json!({
        "n_zero": basis.n_zero,
        "certificate": basis.certificate,
        "stats": basis.stats,
        "area": s.ops.area,
        "n_vertices": s.n_vertices,
        "n_faces": s.n_faces,
        "mesh_report": s.report,
        "computed": s.stages,
        "params_hash": cfg.params_hash(),
    });
    let vectors = basis
        .vectors
        .into_vec()
        .into_pyarray(py)
        .reshape_with_order([n, k], numpy::npyffi::NPY_ORDER::NPY_FORTRANORDER)?;
    Ok((
        basis.eigenvalues.into_pyarray(py),
        vectors,
        basis.residuals.into_pyarray(py),
        info.to_string(),
    ))
}

/// The curve record (JSON, as `wdd curve` writes it) and the artifact keys (JSON) of a file
/// or of arrays (cleaned as a file is), through `cache`.
#[pyfunction]
#[pyo3(signature = (path, v, f, params, cache))]
fn curve<'py>(
    py: Python<'py>,
    path: Option<PathBuf>,
    v: Option<PyReadonlyArray2<'py, f64>>,
    f: Option<PyReadonlyArray2<'py, i64>>,
    params: &str,
    cache: Option<&str>,
) -> PyResult<(String, String)> {
    let cfg = config(params)?;
    let store = open_cache(cache, &cfg)?;
    let file = path.as_ref().map(|p| p.display().to_string());
    let result = match (&path, v, f) {
        (Some(p), None, None) => cancellable(py, || pipeline::resolve(&input(p), &cfg, &store))?,
        (None, Some(v), Some(f)) => {
            let (mesh, report) = mesh_cleaned(py, &v, &f)?;
            cancellable(py, || pipeline::resolve_mesh(&mesh, report, &cfg, &store))?
        }
        _ => return Err(value_error("give a path, or both V and F")),
    };
    let r = result.map_err(|e| wdd_error(py, file.clone(), e))?;
    let k = &r.keys;
    let keys = serde_json::json!({
        "source": k.source.hex(), "mesh": k.mesh.hex(), "operators": k.operators.hex(),
        "eigen": k.eigen.hex(), "embedding": k.embedding.hex(), "histogram": k.histogram.hex(),
        "curve": k.curve.hex(), "computed": r.stages,
    });
    let rec = wdd::record::CurveRecord::new(&r.computed, Some(r.report), &cfg, file.clone());
    if cfg.pipeline.strict && !rec.warnings.is_empty() {
        let reason: Vec<String> = rec.warnings.iter().map(|w| w.to_string()).collect();
        let reason = format!("strict: {}", reason.join("; "));
        return Err(mesh_error(py, file, "curve", reason));
    }
    Ok((
        serde_json::to_string(&rec).expect("record"),
        keys.to_string(),
    ))
}

/// A curve from its points.
fn points(
    x: PyReadonlyArray1<'_, f64>,
    f: PyReadonlyArray1<'_, f64>,
    axis: &str,
) -> PyResult<Curve> {
    let axis: Axis = axis.parse().map_err(value_error)?;
    Curve::checked_points(x.as_array().to_vec(), f.as_array().to_vec(), axis, "exact")
        .map_err(|e| value_error(format!("a curve: {e}")))
}

/// A distance named from Python; `None` is the library's default (`curve.distance`).
fn distance_kind(kind: Option<&str>) -> PyResult<DistanceKind> {
    kind.map_or(Ok(DistanceKind::default()), |k| {
        k.parse().map_err(value_error)
    })
}

/// The distance between two curves.
#[pyfunction]
#[pyo3(signature = (x1, f1, axis1, x2, f2, axis2, kind, wx, wf))]
#[allow(clippy::too_many_arguments)]
fn distance(
    x1: PyReadonlyArray1<'_, f64>,
    f1: PyReadonlyArray1<'_, f64>,
    axis1: &str,
    x2: PyReadonlyArray1<'_, f64>,
    f2: PyReadonlyArray1<'_, f64>,
    axis2: &str,
    kind: Option<&str>,
    wx: f64,
    wf: f64,
) -> PyResult<f64> {
    let (a, b) = (points(x1, f1, axis1)?, points(x2, f2, axis2)?);
    if a.axis != b.axis {
        return Err(value_error(format!(
            "the curves have different x-axes ({} and {}): compute both with one axis",
            a.axis.name(),
            b.axis.name()
        )));
    }
    let kind = distance_kind(kind)?;
    Ok(wdd::curve::distance(&a, &b, kind, GroundMetric { wx, wf }))
}

/// The ok records of a `wdd ingest` JSONL file as JSON (one object per curve), and how many
/// error records it had.
#[pyfunction]
fn read_curves(path: PathBuf) -> PyResult<(String, usize)> {
    let (curves, errors) = wdd::record::read_jsonl(&path).map_err(|e| match e {
        wdd::record::RecordError::Io { .. } => PyOSError::new_err(e.to_string()),
        other => value_error(other),
    })?;
    let list: Vec<serde_json::Value> = curves
        .into_iter()
        .map(|c| {
            serde_json::json!({
                "path": c.path, "class": c.class, "x": c.curve.x, "F": c.curve.f,
                "axis": c.curve.axis, "mode": c.curve.mode, "params_hash": c.params_hash,
                "filter": c.filter, "key": c.key, "curve_key": c.curve_key, "parts": c.parts,
                "distance": c.distance,
            })
        })
        .collect();
    Ok((serde_json::Value::Array(list).to_string(), errors))
}

/// The all-pairs distance matrix (`n x n`) of curves given as rows of `x` and `F`, checked as
/// `wdd matrix` checks a collection (one parameter setting, one axis, no duplicates unless
/// allowed).
/// With `descriptor` (a combination, or `"auto"`: the one every curve's `parts` were
/// ingested for), the combined matrix of the curves and their parts (JSON, one per curve, or
/// `None`), as `wdd matrix` computes it by default; `"auto"` without parts on every curve, or
/// no descriptor, compares the curves by `kind`.
#[pyfunction]
#[pyo3(signature = (x, f, labels, axes, params_hashes, keys, kind, wx, wf, allow_duplicates, filters, parts, descriptor))]
#[allow(clippy::too_many_arguments)]
fn matrix<'py>(
    py: Python<'py>,
    x: PyReadonlyArray2<'py, f64>,
    f: PyReadonlyArray2<'py, f64>,
    labels: Vec<String>,
    axes: Vec<String>,
    params_hashes: Vec<Option<String>>,
    keys: Vec<Option<String>>,
    kind: Option<&str>,
    wx: f64,
    wf: f64,
    allow_duplicates: bool,
    filters: Vec<Option<String>>,
    parts: Vec<Option<String>>,
    descriptor: Option<String>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = labels.len();
    if x.shape() != f.shape()
        || x.shape()[0] != n
        || axes.len() != n
        || params_hashes.len() != n
        || keys.len() != n
        || filters.len() != n
        || parts.len() != n
    {
        return Err(value_error(
            "one label, axis, hash, key, filter and parts per curve row",
        ));
    }
    let kind = distance_kind(kind)?;
    let (xa, fa) = (x.as_array(), f.as_array());
    let mut curves = Vec::with_capacity(n);
    for i in 0..n {
        let axis: Axis = axes[i].parse().map_err(value_error)?;
        curves.push(wdd::record::LabelledCurve {
            path: labels[i].clone(),
            class: None,
            curve: Curve::from_points(
                xa.row(i).to_vec(),
                fa.row(i).to_vec(),
                axis,
                String::from("exact"),
            ),
            params_hash: params_hashes[i].clone(),
            filter: filters[i].clone(),
            key: keys[i].clone(),
            curve_key: None,
            parts: parts[i]
                .as_deref()
                .map(serde_json::from_str::<wdd::combine::Parts>)
                .transpose()
                .map_err(|e| value_error(format!("{}: parts: {e}", labels[i])))?,
            distance: None,
        });
    }
    let (curves, _) =
        wdd::record::check_collection(curves, allow_duplicates).map_err(value_error)?;
    if curves.len() != n {
        return Err(value_error(format!(
            "{} of the {n} curves are exact repeats: pass each curve once",
            n - curves.len()
        )));
    }
    let combination = match descriptor.as_deref() {
        None | Some("curve") => None,
        Some("auto") => wdd::combine::records_combination(&curves),
        Some(s) => Some(wdd::combine::Combination::parse(s).map_err(value_error)?),
    };
    if let Some(c) = combination {
        let d = cancellable(py, || wdd::combine::of_records(&curves, &c))?.map_err(value_error)?;
        return d.values.into_pyarray(py).reshape([n, n]);
    }
    let labels: Vec<String> = curves.iter().map(|c| c.path.clone()).collect();
    let curves: Vec<Curve> = curves.into_iter().map(|c| c.curve).collect();
    let d = cancellable(py, || {
        wdd::retrieval::matrix(labels, &curves, kind, GroundMetric { wx, wf })
    })?;
    d.values.into_pyarray(py).reshape([n, n])
}

/// Retrieval scores of a distance matrix against one class label per row, as JSON.
#[pyfunction]
fn evaluate(py: Python<'_>, d: PyReadonlyArray2<'_, f64>, labels: Vec<String>) -> PyResult<String> {
    let n = labels.len();
    if d.shape() != [n, n] {
        return Err(value_error(format!(
            "D must be {n} x {n} (one label per row), got {:?}",
            d.shape()
        )));
    }
    let values: Vec<f64> = d.as_array().iter().copied().collect();
    if values.iter().any(|v| !v.is_finite()) {
        return Err(value_error("D has a non-finite entry"));
    }
    let m = wdd::retrieval::DistanceMatrix {
        labels: (0..n).map(|i| i.to_string()).collect(),
        values,
    };
    let e = cancellable(py, || wdd::retrieval::evaluate(&m, &labels))?;
    Ok(serde_json::to_string(&e).expect("evaluation"))
}

/// Every parameter's dotted path (the keyword arguments' names are their last parts).
#[pyfunction]
fn parameter_paths() -> Vec<String> {
    Config::parameter_paths()
}

/// The canonical configuration (JSON) and its `params_hash` for keyword parameters.
#[pyfunction]
fn resolve_config(params: &str) -> PyResult<(String, String)> {
    let cfg = config(params)?;
    Ok((
        serde_json::to_string(&cfg).expect("config"),
        cfg.params_hash(),
    ))
}

/// A collection running through the cached streaming pipeline on a background thread;
/// iterating yields each mesh's record (JSON) in input order as soon as it is done.
#[pyclass(module = "wdd._wdd")]
struct Ingest {
    records: crossbeam_channel::Receiver<String>,
    run: Mutex<Option<std::thread::JoinHandle<wdd::pipeline::Summary>>>,
    summary: Mutex<Option<String>>,
    stop: Arc<AtomicBool>,
}

#[pymethods]
impl Ingest {
    #[new]
    #[pyo3(signature = (inputs, params, cache))]
    fn new(inputs: Vec<PathBuf>, params: &str, cache: Option<&str>) -> PyResult<Ingest> {
        let cfg = config(params)?;
        let store = open_cache(cache, &cfg)?;
        let mut listing = Vec::new();
        let mut skipped = Vec::new();
        for i in &inputs {
            let (l, s) = wdd::inputs::list(i).map_err(value_error)?;
            listing.extend(l);
            skipped.extend(s);
        }
        let opts = pipeline::IngestOptions::default();
        let stop = opts.stop.clone();
        let (tx, records) = crossbeam_channel::bounded(cfg.pipeline.channel_capacity.max(1));
        let run = std::thread::spawn(move || {
            let mut summary = pipeline::ingest(listing, &cfg, &store, &opts, |r| {
                let line = serde_json::to_string(r).expect("record");
                if tx.send(line).is_err() {
                    // Nobody iterates any more: take no new meshes.
                    opts.stop.store(true, Ordering::SeqCst);
                }
            });
            summary.add_listing(skipped);
            summary
        });
        Ok(Ingest {
            records,
            run: Mutex::new(Some(run)),
            summary: Mutex::new(None),
            stop,
        })
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__(&self, py: Python<'_>) -> PyResult<Option<String>> {
        loop {
            match py.detach(|| self.records.recv_timeout(POLL)) {
                Ok(line) => return Ok(Some(line)),
                Err(crossbeam_channel::RecvTimeoutError::Disconnected) => {
                    self.finish(py)?;
                    return Ok(None);
                }
                Err(crossbeam_channel::RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        self.stop.store(true, Ordering::SeqCst);
                        wdd::cancel::request();
                        // Drain so the pipeline is never blocked on a full channel.
                        py.detach(|| while self.records.recv().is_ok() {});
                        let _ = self.finish(py);
                        wdd::cancel::reset();
                        return Err(e);
                    }
                }
            }
        }
    }

    /// The run's summary (JSON) once every record has been taken; `None` before.
    fn summary(&self) -> Option<String> {
        self.summary.lock().unwrap().clone()
    }

    /// Takes no new meshes; those in flight finish and are still yielded.
    fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

impl Ingest {
    fn finish(&self, py: Python<'_>) -> PyResult<()> {
        let handle = self.run.lock().unwrap().take();
        if let Some(h) = handle {
            let s = py
                .detach(|| h.join())
                .map_err(|_| PyRuntimeError::new_err("wdd: the ingest thread panicked"))?;
            *self.summary.lock().unwrap() = Some(serde_json::to_string(&s).expect("summary"));
        }
        Ok(())
    }
}

impl Drop for Ingest {
    fn drop(&mut self) {
        // An abandoned iterator: meshes in flight finish (and stay cached), no new ones start.
        self.stop.store(true, Ordering::SeqCst);
    }
}

#[pymodule]
fn _wdd(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", wdd::VERSION)?;
    m.add("MeshError", m.py().get_type::<MeshError>())?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(operators, m)?)?;
    m.add_function(wrap_pyfunction!(spectrum, m)?)?;
    m.add_function(wrap_pyfunction!(curve, m)?)?;
    m.add_function(wrap_pyfunction!(distance, m)?)?;
    m.add_function(wrap_pyfunction!(read_curves, m)?)?;
    m.add_function(wrap_pyfunction!(matrix, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(parameter_paths, m)?)?;
    m.add_function(wrap_pyfunction!(resolve_config, m)?)?;
    m.add_class::<Ingest>()?;
    Ok(())
}
