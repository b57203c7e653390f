//! `wdd index`, `wdd query`, `wdd knn`: nearest curves without the full matrix
//! ([`wdd::knn`]): an index file of a collection, a mesh's or a curve's K nearest in it, and
//! the exact k-NN graph of a collection.

use super::{item_failed, ComputeStoreArgs, DistanceArg, StageArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wdd::config::Config;
use wdd::curve::{DistanceKind, GroundMetric};
use wdd::knn::index::{self, Entry, Index, Meta};
use wdd::knn::{CurveSet, Neighbour};
use wdd::record::LabelledCurve;

#[derive(Args, Debug)]
pub struct IndexArgs {
    /// Records of `wdd ingest` (JSON lines).
    pub curves: PathBuf,
    /// The index file to write (.wddx).
    #[arg(long, short)]
    pub out: PathBuf,
    /// The distance whose pivots the index stores (queries with others are still exact,
    /// bounded by end points only).
    #[arg(long, default_value = "frechet")]
    pub distance: DistanceArg,
    /// Pivot curves (more: tighter bounds, a larger index, n distances each to build).
    #[arg(long, default_value_t = 8)]
    pub pivots: usize,
    /// The parameters the records were computed with (`--config`, `--preset`, stage flags),
    /// kept in the index so that `wdd query MESH` computes its curve the same way; checked
    /// against the records' parameter hash.
    #[command(flatten)]
    pub stages: StageArgs,
}

#[derive(Args, Debug)]
pub struct QueryArgs {
    /// A mesh (its curve computed through the cache with the index's parameters) or a curve
    /// file (.json record or .csv of `wdd curve`).
    pub input: PathBuf,
    /// An index (.wddx, `wdd index`) or records (.jsonl).
    #[arg(long)]
    pub index: PathBuf,
    /// How many nearest curves.
    #[arg(long, default_value_t = 10)]
    pub top: usize,
    /// The distance (default: the index's).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
    /// One JSON object: `{"results": [{"path", "class", "distance"}, ...], "stats": {...}}`.
    #[arg(long)]
    pub json: bool,
    /// Parameters the query's curve should be computed with: checked against the index's
    /// (a mesh is always computed with the index's; a difference is an error naming it).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A preset to check against the index's parameters, as with --config.
    #[arg(long)]
    pub preset: Option<String>,
    #[command(flatten)]
    pub store: ComputeStoreArgs,
}

#[derive(Args, Debug)]
pub struct KnnArgs {
    /// An index (.wddx) or records (.jsonl).
    pub curves: PathBuf,
    /// Neighbours per curve (the curve itself left out).
    #[arg(long, short, default_value_t = 10)]
    pub k: usize,
    /// `.csv` (`path,neighbour,rank,distance`) or `.npz` (a SciPy CSR matrix:
    /// `scipy.sparse.load_npz`; row i holds curve i's neighbours, paths in `.paths.txt`).
    #[arg(long, short)]
    pub out: PathBuf,
    /// The distance (default: the index's, or Fréchet).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
}

/// Curves read from records or an index, ready to search.
struct Collection {
    set_x: Vec<f64>,
    set_f: Vec<f64>,
    ends: Vec<f64>,
    m: usize,
    labels: Vec<(String, Option<String>)>,
    /// Pivot ids and table, for the distance the collection was read for.
    pivots: Option<(Vec<u64>, Vec<f64>)>,
    params_hash: Option<String>,
}

impl Collection {
    fn set(&self) -> CurveSet<'_> {
        CurveSet {
            n: self.labels.len(),
            m: self.m,
            x: &self.set_x,
            f: &self.set_f,
            ends: &self.ends,
        }
    }
}

/// The ok records of a JSONL file, checked to be one parameter setting of one length.
fn records(path: &Path) -> Result<Vec<LabelledCurve>> {
    let (curves, errors) = wdd::record::read_jsonl(path)?;
    if errors > 0 {
        eprintln!("wdd: {errors} records without a curve left out");
    }
    // Duplicates are what a nearest-neighbour search finds: kept.
    let (curves, _) =
        wdd::record::check_collection(curves, true).with_context(|| path.display().to_string())?;
    if curves.is_empty() {
        bail!("{}: no curves", path.display());
    }
    Ok(curves)
}

fn collection(path: &Path, pivots_for: Option<DistanceKind>) -> Result<Collection> {
    let curves = records(path)?;
    let m = curves[0].curve.x.len();
    if let Some(c) = curves.iter().find(|c| c.curve.x.len() != m) {
        bail!(
            "{}: {} has {} points, the others {m}",
            path.display(),
            c.path,
            c.curve.x.len()
        );
    }
    let (x, f, ends) = wdd::knn::stack(m, curves.iter().map(|c| (&c.curve.x[..], &c.curve.f[..])));
    let mut c = Collection {
        set_x: x,
        set_f: f,
        ends,
        m,
        params_hash: curves[0].params_hash.clone(),
        labels: curves.into_iter().map(|c| (c.path, c.class)).collect(),
        pivots: None,
    };
    if let Some(kind) = pivots_for.filter(|k| wdd::knn::is_metric(*k)) {
        let (ids, table) = wdd::knn::choose_pivots(c.set(), 8, kind, GroundMetric::default());
        c.pivots = Some((ids, table));
    }
    Ok(c)
}

fn is_index(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "wddx")
}

pub fn index(a: IndexArgs) -> Result<ExitCode> {
    let t = std::time::Instant::now();
    let curves = records(&a.curves)?;
    let cfg = a.stages.config()?;
    let hash = curves[0].params_hash.clone().unwrap_or_default();
    let params = (cfg.params_hash() == hash).then(|| cfg.clone());
    if params.is_none() {
        eprintln!(
            "wdd: the records' parameter hash is {hash:?}, the given parameters' {}: the index \
             will answer curve queries but not mesh queries (give the --config/--preset/flags \
             the records were computed with)",
            cfg.params_hash()
        );
    }
    let entries: Vec<Entry> = curves
        .iter()
        .map(|c| Entry {
            path: &c.path,
            class: c.class.as_deref(),
            x: &c.curve.x,
            f: &c.curve.f,
        })
        .collect();
    let meta = Meta {
        distance: a.distance.0,
        ground: GroundMetric::default(),
        axis: curves[0].curve.axis,
        params_hash: hash,
        params,
        version: wdd::VERSION.to_string(),
    };
    let content = index::write(&a.out, &entries, &meta, a.pivots)?;
    eprintln!(
        "indexed {} curves ({} points) with {} pivots for {}: {} (blake3 {}) in {:.2}s",
        entries.len(),
        entries[0].x.len(),
        if wdd::knn::is_metric(meta.distance) {
            a.pivots.min(entries.len())
        } else {
            0
        },
        meta.distance.name(),
        a.out.display(),
        &content[..16],
        t.elapsed().as_secs_f64()
    );
    Ok(ExitCode::SUCCESS)
}

/// The first parameter where two configurations differ (dotted path), if any.
fn first_difference(a: &Config, b: &Config) -> Option<String> {
    fn walk(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
        match (a, b) {
            (serde_json::Value::Object(x), serde_json::Value::Object(y)) => {
                let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                keys.sort();
                keys.dedup();
                keys.into_iter().find_map(|k| {
                    let path = if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    };
                    let null = serde_json::Value::Null;
                    walk(x.get(k).unwrap_or(&null), y.get(k).unwrap_or(&null), &path)
                })
            }
            _ => (a != b).then(|| format!("{at} ({a} in the index, {b} here)")),
        }
    }
    let strip = |c: &Config| {
        let mut c = c.clone();
        c.pipeline = Default::default();
        c.cache = Default::default();
        c.histogram.kernel = Default::default();
        serde_json::to_value(c).expect("config")
    };
    walk(&strip(a), &strip(b), "")
}

pub fn query(a: QueryArgs) -> Result<ExitCode> {
    let t = std::time::Instant::now();
    let loaded = if is_index(&a.index) {
        Err(Index::open(&a.index)?)
    } else {
        Ok(collection(&a.index, None)?)
    };
    // The parameters a mesh's curve is computed with: the index's; for records, the given
    // (or default) ones when their hash is the records'.
    let given = || -> Result<Config> {
        let mut c = match &a.config {
            Some(f) => Config::load(f)?,
            None => Config::default(),
        };
        if let Some(p) = &a.preset {
            c.apply_preset(p)?;
        }
        Ok(c)
    };
    let (params, params_hash, kind) = match &loaded {
        Err(ix) => (
            ix.meta.params.clone(),
            Some(ix.meta.params_hash.clone()),
            ix.meta.distance,
        ),
        Ok(c) => {
            let g = given()?;
            let same = c.params_hash.as_deref() == Some(g.params_hash().as_str());
            (
                same.then_some(g),
                c.params_hash.clone(),
                DistanceKind::Frechet,
            )
        }
    };
    let kind = a.distance.map_or(kind, |d| d.0);
    let ext = a.input.extension().and_then(|e| e.to_str()).unwrap_or("");
    let query = if matches!(ext, "json" | "csv") {
        let c = wdd::record::read_curve(&a.input)?;
        if let (Some(q), Some(i)) = (&c.params_hash, &params_hash) {
            if q != i {
                bail!(
                    "{}: computed with parameters {q}, the index's curves with {i}: not comparable",
                    a.input.display()
                );
            }
        }
        c.curve
    } else {
        let Some(cfg) = params else {
            bail!(
                "{}: its curves' parameters (hash {}) are not known here (an index built without \
                 the --config/--preset/flags of its records, or records of other parameters than \
                 --config/--preset), so a mesh cannot be computed the same way: give them, or \
                 query with the mesh's curve file (wdd curve)",
                a.index.display(),
                params_hash.as_deref().unwrap_or("unknown")
            );
        };
        if a.config.is_some() || a.preset.is_some() {
            if let Some(d) = first_difference(&cfg, &given()?) {
                bail!("the given parameters differ from the index's: {d}");
            }
        }
        let mut cfg = cfg;
        a.store.apply(&mut cfg.pipeline);
        super::output::check_mesh_input(&a.input)?;
        let cache = a.store.open(&cfg)?;
        super::curve::record_of(&a.input, &cfg, &cache)?.curve()
    };
    let columns = (&query.x[..], &query.f[..]);
    let (results, stats) = match &loaded {
        Err(ix) => {
            let s = ix
                .search(columns, a.top, kind, GroundMetric::default(), None)
                .map_err(item_failed)?;
            (ix.labelled(&s.neighbours), s.stats)
        }
        Ok(c) => {
            if query.x.len() != c.m {
                bail!("the query has {} points, the curves {}", query.x.len(), c.m);
            }
            let s = wdd::knn::nearest(
                c.set(),
                None,
                columns,
                a.top,
                kind,
                GroundMetric::default(),
                None,
            );
            let label = |i: usize| (c.labels[i].0.as_str(), c.labels[i].1.as_deref());
            (index::labelled(&s.neighbours, label), s.stats)
        }
    };
    let seconds = t.elapsed().as_secs_f64();
    let mut out = std::io::stdout().lock();
    if a.json {
        let v = serde_json::json!({ "results": results, "stats": stats, "distance": kind.name(), "seconds": seconds });
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        writeln!(
            out,
            "{:>4}  {:>12}  {:<12} path",
            "rank",
            kind.name(),
            "class"
        )?;
        for (r, n) in results.iter().enumerate() {
            writeln!(
                out,
                "{:>4}  {:>12.6}  {:<12} {}",
                r + 1,
                n.distance,
                n.class.as_deref().unwrap_or("-"),
                n.path
            )?;
        }
    }
    eprintln!(
        "{} of {} candidates evaluated ({} abandoned, {} pivot distances) in {seconds:.3}s",
        stats.evaluated, stats.candidates, stats.abandoned, stats.pivot_distances
    );
    Ok(ExitCode::SUCCESS)
}

pub fn knn(a: KnnArgs) -> Result<ExitCode> {
    let t = std::time::Instant::now();
    let ext = a.out.extension().and_then(|e| e.to_str()).unwrap_or("");
    if !matches!(ext, "csv" | "npz") {
        bail!("{}: wdd knn writes .csv or .npz", a.out.display());
    }
    let g = GroundMetric::default();
    let (labels, searches): (Vec<(String, Option<String>)>, Vec<wdd::knn::Search>) =
        if is_index(&a.curves) {
            let ix = Index::open(&a.curves)?;
            let kind = a.distance.map_or(ix.meta.distance, |d| d.0);
            ix.verify_all()?;
            let (set, pivots) = (
                ix.curves(),
                ix.pivots().filter(|_| kind == ix.meta.distance),
            );
            let searches = (0..ix.n)
                .into_par_iter()
                .map(|i| wdd::knn::nearest(set, pivots, set.curve(i), a.k, kind, g, Some(i)))
                .collect();
            let labels = (0..ix.n)
                .map(|i| {
                    let (p, c) = ix.label(i);
                    (p.to_string(), c.map(str::to_string))
                })
                .collect();
            (labels, searches)
        } else {
            let kind = a.distance.map_or(DistanceKind::Frechet, |d| d.0);
            let c = collection(&a.curves, Some(kind))?;
            let set = c.set();
            let pivots = c
                .pivots
                .as_ref()
                .map(|(ids, table)| wdd::knn::Pivots { ids, table });
            let searches = (0..set.n)
                .into_par_iter()
                .map(|i| wdd::knn::nearest(set, pivots, set.curve(i), a.k, kind, g, Some(i)))
                .collect();
            (c.labels, searches)
        };
    let evaluated: usize = searches.iter().map(|s| s.stats.evaluated).sum();
    let candidates: usize = searches.iter().map(|s| s.stats.candidates).sum();
    let rows: Vec<Vec<Neighbour>> = searches.into_iter().map(|s| s.neighbours).collect();
    let write_err = |e: std::io::Error| anyhow::anyhow!("writing {}: {e}", a.out.display());
    if ext == "csv" {
        let mut w = std::io::BufWriter::new(std::fs::File::create(&a.out).map_err(write_err)?);
        writeln!(w, "path,neighbour,rank,distance").map_err(write_err)?;
        for (i, row) in rows.iter().enumerate() {
            for (r, n) in row.iter().enumerate() {
                writeln!(
                    w,
                    "{},{},{},{:?}",
                    csv_field(&labels[i].0),
                    csv_field(&labels[n.index].0),
                    r + 1,
                    n.distance
                )
                .map_err(write_err)?;
            }
        }
        w.flush().map_err(write_err)?;
    } else {
        write_npz(&a.out, &rows, labels.len()).map_err(write_err)?;
        let paths: String = labels.iter().map(|l| format!("{}\n", l.0)).collect();
        std::fs::write(a.out.with_extension("paths.txt"), paths).map_err(write_err)?;
    }
    eprintln!(
        "{}-NN graph of {} curves: {} of {} pair distances evaluated ({:.2} %) in {:.2}s: {}",
        a.k,
        labels.len(),
        evaluated,
        candidates,
        100.0 * evaluated as f64 / candidates.max(1) as f64,
        t.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A `.npy` of an array of `shape` (a Python tuple: `(n,)`, `()`).
fn npy(descr: &str, bytes: &[u8], shape: &str) -> Vec<u8> {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(bytes);
    out
}

/// The k-NN graph as `scipy.sparse.save_npz` writes a CSR matrix: `data`, `indices`,
/// `indptr`, `shape` and `format` arrays in a zip.
fn write_npz(path: &Path, rows: &[Vec<Neighbour>], n: usize) -> std::io::Result<()> {
    let mut data: Vec<u8> = Vec::new();
    let mut indices: Vec<u8> = Vec::new();
    let mut indptr: Vec<u8> = 0i64.to_le_bytes().to_vec();
    let mut nnz = 0usize;
    for row in rows {
        for nb in row {
            data.extend_from_slice(&nb.distance.to_le_bytes());
            indices.extend_from_slice(&(nb.index as i64).to_le_bytes());
            nnz += 1;
        }
        indptr.extend_from_slice(&(nnz as i64).to_le_bytes());
    }
    let shape: Vec<u8> = [n as i64, n as i64]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let len = |n: usize| format!("({n},)");
    let files = [
        ("data.npy", npy("<f8", &data, &len(nnz))),
        ("indices.npy", npy("<i8", &indices, &len(nnz))),
        ("indptr.npy", npy("<i8", &indptr, &len(rows.len() + 1))),
        ("shape.npy", npy("<i8", &shape, &len(2))),
        // A 0-d array of the bytes b'csr', as scipy writes it.
        ("format.npy", npy("|S3", b"csr", "()")),
    ];
    let file = std::fs::File::create(path)?;
    let mut zip = zip::ZipWriter::new(file);
    let opts =
        zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    for (name, bytes) in files {
        zip.start_file(name, opts).map_err(std::io::Error::other)?;
        zip.write_all(&bytes)?;
    }
    zip.finish().map_err(std::io::Error::other)?;
    Ok(())
}
