//! `wdd index`, `wdd query`, `wdd knn`: nearest curves without the full matrix
//! ([`wdd::knn`]): an index file of a collection, a mesh's or a curve's K nearest in it, and
//! the exact k-NN graph of a collection.

use super::{item_failed, ComputeStoreArgs, DistanceArg, ShardArgs, StageArgs, StoreArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wdd::config::Config;
use wdd::curve::{DistanceKind, GroundMetric};
use wdd::knn::index::{self, Entry, Index, Meta};
use wdd::knn::{graph, CurveSet, Neighbour};
use wdd::record::LabelledCurve;

#[derive(Args, Debug)]
pub struct IndexArgs {
    /// Records of `wdd ingest` (JSON lines).
    pub curves: PathBuf,
    /// The index file to write (.wddx).
    #[arg(long, short)]
    pub out: PathBuf,
    /// The distance whose pivots the index stores (queries with others are still exact,
    /// bounded by end points only); default: the records' (`curve.distance`).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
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
    /// With --run, the rows are stored instead (`wdd collect NAME --knn FILE` writes them).
    #[arg(long, short, required_unless_present = "run", conflicts_with = "run")]
    pub out: Option<PathBuf>,
    /// The distance (default: the index's, or the records' `curve.distance`).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
    /// The previous graph (.csv, or .npz beside its .paths.txt, of `wdd knn` with this --k and
    /// distance) of this collection before curves were added or removed: only the rows the
    /// change can alter are computed, and the result is the graph from scratch, bit for bit.
    /// Every distance it lists is recomputed first and must agree.
    #[arg(long, value_name = "FILE", conflicts_with = "run")]
    pub update: Option<PathBuf>,
    #[command(flatten)]
    pub shard: ShardArgs,
    #[command(flatten)]
    pub store: StoreArgs,
}

#[derive(Args, Debug)]
pub struct SynthCurvesArgs {
    /// Records of `wdd ingest` (JSON lines): the base curves, their classes kept.
    pub curves: PathBuf,
    /// How many curves to make.
    #[arg(long, short = 'n', default_value_t = 100_000)]
    pub count: usize,
    /// `.jsonl` (records as `wdd ingest` writes them, paths `synthetic/CLASS/NUMBER`) or
    /// `.wddx` (the index `wdd index` would write of them, without the JSON in between).
    #[arg(long, short)]
    pub out: PathBuf,
    /// Seed of the generator (the same seed, the same curves).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// For a .wddx: the distance whose pivots it stores (default: the base records').
    #[arg(long)]
    pub distance: Option<DistanceArg>,
    /// For a .wddx: pivot curves.
    #[arg(long, default_value_t = 8)]
    pub pivots: usize,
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
    /// The distance the records' parameters name ([`wdd::record::records_distance`]).
    distance: DistanceKind,
}

impl Collection {
    fn set(&self) -> CurveSet<'_> {
        CurveSet::new(self.m, &self.set_x, &self.set_f, &self.ends)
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

/// The records at `path` as a set, with pivots for `pivots_for` (given the records' own
/// distance) when it is a metric.
fn collection(
    path: &Path,
    pivots_for: impl FnOnce(DistanceKind) -> Option<DistanceKind>,
) -> Result<Collection> {
    let curves = records(path)?;
    let distance = wdd::record::records_distance(&curves);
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
        distance,
    };
    if let Some(kind) = pivots_for(distance).filter(|k| wdd::knn::is_metric(*k)) {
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
        distance: a
            .distance
            .map_or_else(|| wdd::record::records_distance(&curves), |d| d.0),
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
    let strip = |c: &Config| serde_json::to_value(c.curve_params()).expect("config");
    walk(&strip(a), &strip(b), "")
}

pub fn query(a: QueryArgs) -> Result<ExitCode> {
    let t = std::time::Instant::now();
    let loaded = if is_index(&a.index) {
        Err(Index::open(&a.index)?)
    } else {
        Ok(collection(&a.index, |_| None)?)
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
            (same.then_some(g), c.params_hash.clone(), c.distance)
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
        "{} of {} candidates evaluated ({} abandoned, {} pivot distances; {} ruled out by their \
         sketch, {} by their envelope) in {seconds:.3}s",
        stats.evaluated,
        stats.candidates,
        stats.abandoned,
        stats.pivot_distances,
        stats.sketched,
        stats.envelope
    );
    Ok(ExitCode::SUCCESS)
}

pub fn synth_curves(a: SynthCurvesArgs) -> Result<ExitCode> {
    let t = std::time::Instant::now();
    let base = records(&a.curves)?;
    let m = base[0].curve.x.len();
    let base: Vec<&LabelledCurve> = base.iter().filter(|c| c.curve.x.len() == m).collect();
    let hash = base[0].params_hash.clone().unwrap_or_default();
    let theirs = wdd::record::records_distance(std::slice::from_ref(base[0]));
    let columns: Vec<(&str, wdd::curve::Columns<'_>)> = base
        .iter()
        .map(|c| (c.class.as_deref().unwrap_or("-"), c.curve.columns()))
        .collect();
    let made = wdd::knn::synth::generate(&columns, a.count, a.seed);
    let path_of = |i: usize, class: &str| format!("synthetic/{class}/{i:07}");
    let write_err = |e: std::io::Error| anyhow::anyhow!("writing {}: {e}", a.out.display());
    if is_index(&a.out) {
        let made: Vec<_> = made.collect();
        let paths: Vec<String> = made
            .iter()
            .enumerate()
            .map(|(i, s)| path_of(i, &s.class))
            .collect();
        let entries: Vec<Entry> = made
            .iter()
            .zip(&paths)
            .map(|(s, p)| Entry {
                path: p,
                class: Some(&s.class),
                x: &s.x,
                f: &s.f,
            })
            .collect();
        let meta = Meta {
            distance: a.distance.map_or(theirs, |d| d.0),
            ground: GroundMetric::default(),
            axis: base[0].curve.axis,
            params_hash: hash,
            params: None,
            version: wdd::VERSION.to_string(),
        };
        index::write(&a.out, &entries, &meta, a.pivots)?;
    } else if a.out.extension().is_some_and(|e| e == "jsonl") {
        let mut w = std::io::BufWriter::new(std::fs::File::create(&a.out).map_err(write_err)?);
        let axis = base[0].curve.axis;
        let filter = base[0].filter.clone().unwrap_or_default();
        let distance = theirs;
        for (i, s) in made.enumerate() {
            let r = serde_json::json!({
                "path": path_of(i, &s.class), "class": s.class, "status": "ok",
                "filter": filter, "axis": axis, "mode": "synthetic", "params_hash": hash,
                "distance": distance, "x": s.x, "F": s.f,
            });
            writeln!(w, "{r}").map_err(write_err)?;
        }
        w.flush().map_err(write_err)?;
    } else {
        bail!("{}: write .jsonl or .wddx", a.out.display());
    }
    let classes: std::collections::BTreeSet<_> = base.iter().map(|c| &c.class).collect();
    eprintln!(
        "{} curves from {} base curves of {} classes in {:.1}s: {}",
        a.count,
        base.len(),
        classes.len(),
        t.elapsed().as_secs_f64(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// A collection to build a graph of: an index (mapped, verified) or records.
enum Loaded {
    Index(Box<Index>),
    Records(Collection),
}

impl Loaded {
    /// The collection at `path` and the distance (`distance`, else the index's, else the
    /// records').
    fn open(path: &Path, distance: Option<DistanceKind>) -> Result<(Loaded, DistanceKind)> {
        if is_index(path) {
            let ix = Index::open(path)?;
            ix.verify_all()?;
            let kind = distance.unwrap_or(ix.meta.distance);
            Ok((Loaded::Index(Box::new(ix)), kind))
        } else {
            let c = collection(path, |theirs| Some(distance.unwrap_or(theirs)))?;
            let kind = distance.unwrap_or(c.distance);
            Ok((Loaded::Records(c), kind))
        }
    }

    fn set(&self) -> CurveSet<'_> {
        match self {
            Loaded::Index(ix) => ix.curves(),
            Loaded::Records(c) => c.set(),
        }
    }

    /// Pivots computed for `kind`, if there are any.
    fn pivots(&self, kind: DistanceKind) -> Option<wdd::knn::Pivots<'_>> {
        match self {
            Loaded::Index(ix) => ix.pivots().filter(|_| kind == ix.meta.distance),
            Loaded::Records(c) => c
                .pivots
                .as_ref()
                .map(|(ids, table)| wdd::knn::Pivots { ids, table }),
        }
    }

    fn paths(&self) -> Vec<String> {
        match self {
            Loaded::Index(ix) => (0..ix.n).map(|i| ix.label(i).0.to_string()).collect(),
            Loaded::Records(c) => c.labels.iter().map(|l| l.0.clone()).collect(),
        }
    }
}

pub fn knn(a: KnnArgs) -> Result<ExitCode> {
    let t = std::time::Instant::now();
    let shard = a.shard.resolve()?;
    if shard.count > 1 && a.shard.run.is_none() {
        bail!("--shard needs --run NAME: the rows are stored for `wdd collect NAME --knn FILE`");
    }
    if let Some(out) = &a.out {
        graph_format(out)?;
    }
    let (loaded, kind) = Loaded::open(&a.curves, a.distance.map(|d| d.0))?;
    let (set, pivots, paths) = (loaded.set(), loaded.pivots(kind), loaded.paths());
    let g = GroundMetric::default();
    if let Some(run) = &a.shard.run {
        let cache = a.store.open()?;
        let rows = shard.even_rows(set.n);
        let (graph, stats) = graph::rows(set, pivots, rows.clone(), a.k, kind, g);
        let block = wdd::run::KnnBlock {
            distance: kind.name().to_string(),
            k: a.k,
            shard: shard.index,
            shards: shard.count,
            n: set.n,
            start: rows.start,
            end: rows.end,
            inputs_hash: inputs_hash(&paths, set),
            labels: if shard.index == 0 {
                paths.clone()
            } else {
                Vec::new()
            },
            rows: graph
                .into_iter()
                .map(|r| r.into_iter().map(|n| (n.index, n.distance)).collect())
                .collect(),
        };
        wdd::run::put_knn_block(cache.store(), run, &block)
            .with_context(|| format!("storing rows of shard {shard} of run {run}"))?;
        eprintln!(
            "{}-NN rows {}..{} of {} (shard {shard}): {} of {} pair distances evaluated in \
             {:.2}s, stored in run {run}",
            a.k,
            rows.start,
            rows.end,
            set.n,
            stats.evaluated,
            stats.candidates,
            t.elapsed().as_secs_f64()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let out = a.out.as_deref().expect("clap: --out or --run");
    let (rows, stats, what) = match &a.update {
        Some(prev) => {
            let p = previous(prev, &paths, set, a.k, kind, g)?;
            let what = format!(
                "updated from {}: {} curves added, {} removed, {} rows kept, {} searched afresh",
                prev.display(),
                p.added.len(),
                p.removed,
                p.rows.iter().filter(|r| r.is_some()).count(),
                p.rows.iter().filter(|r| r.is_none()).count(),
            );
            let (rows, stats) = graph::update(set, pivots, a.k, kind, g, p.rows, &p.added);
            (rows, stats, what)
        }
        None => {
            let (rows, stats) = graph::rows(set, pivots, 0..set.n, a.k, kind, g);
            (rows, stats, "from scratch".to_string())
        }
    };
    write_graph(out, &paths, &rows)?;
    eprintln!(
        "{}-NN graph of {} curves ({what}): {} pair distances evaluated ({:.2} % of all pairs) \
         in {:.2}s: {}",
        a.k,
        set.n,
        stats.evaluated,
        100.0 * stats.evaluated as f64 / (set.n * set.n.saturating_sub(1)).max(1) as f64,
        t.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// [`wdd::run::columns_hash`] of a collection.
fn inputs_hash(paths: &[String], set: CurveSet<'_>) -> String {
    wdd::run::columns_hash(
        paths
            .iter()
            .enumerate()
            .map(|(i, p)| (p.as_str(), set.curve(i))),
    )
}

/// Whether a graph file is `.csv` (true) or `.npz` (false).
fn graph_format(path: &Path) -> Result<bool> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("csv") => Ok(true),
        Some("npz") => Ok(false),
        _ => bail!("{}: a k-NN graph is .csv or .npz", path.display()),
    }
}

/// Writes a k-NN graph as CSV (`path,neighbour,rank,distance`, distances printed so that they
/// read back exactly) or as a SciPy CSR `.npz` with the paths in `.paths.txt` beside it.
pub fn write_graph(path: &Path, paths: &[String], rows: &[Vec<Neighbour>]) -> Result<()> {
    let write_err = |e: std::io::Error| anyhow::anyhow!("writing {}: {e}", path.display());
    if graph_format(path)? {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path).map_err(write_err)?);
        writeln!(w, "path,neighbour,rank,distance").map_err(write_err)?;
        for (i, row) in rows.iter().enumerate() {
            for (r, n) in row.iter().enumerate() {
                writeln!(
                    w,
                    "{},{},{},{:?}",
                    csv_field(&paths[i]),
                    csv_field(&paths[n.index]),
                    r + 1,
                    n.distance
                )
                .map_err(write_err)?;
            }
        }
        w.flush().map_err(write_err)?;
    } else {
        write_npz(path, rows, paths.len()).map_err(write_err)?;
        let list: String = paths.iter().map(|p| format!("{p}\n")).collect();
        std::fs::write(path.with_extension("paths.txt"), list).map_err(write_err)?;
    }
    Ok(())
}

/// A previous graph, checked against tonight's collection, as [`graph::update`] takes it.
struct PreviousGraph {
    rows: Vec<Option<Vec<Neighbour>>>,
    added: Vec<usize>,
    removed: usize,
}

/// A graph file's paths (collection order) and rows (`(neighbour, distance)` by index).
type GraphFile = (Vec<String>, wdd::run::KnnRows);

/// Reads a graph written by [`write_graph`].
fn read_graph(path: &Path) -> Result<GraphFile> {
    let ctx = || path.display().to_string();
    if graph_format(path)? {
        let mut r = csv::Reader::from_path(path).with_context(ctx)?;
        let header: Vec<String> = r
            .headers()
            .with_context(ctx)?
            .iter()
            .map(String::from)
            .collect();
        if header != ["path", "neighbour", "rank", "distance"] {
            bail!(
                "{}: not a k-NN graph of wdd knn (header {header:?})",
                path.display()
            );
        }
        let mut ids: std::collections::HashMap<String, usize> = Default::default();
        let mut paths: Vec<String> = Vec::new();
        let mut named: Vec<Vec<(String, f64)>> = Vec::new();
        for (line, rec) in r.records().enumerate() {
            let rec = rec.with_context(ctx)?;
            let bad = |what: &str| anyhow::anyhow!("{}: line {}: {what}", path.display(), line + 2);
            let (p, nb) = (&rec[0], &rec[1]);
            let rank: usize = rec[2].parse().map_err(|_| bad("rank is not a count"))?;
            let d: f64 = rec[3]
                .parse()
                .map_err(|_| bad("distance is not a number"))?;
            let id = *ids.entry(p.to_string()).or_insert_with(|| {
                paths.push(p.to_string());
                named.push(Vec::new());
                paths.len() - 1
            });
            if id + 1 != paths.len() {
                return Err(bad(&format!("{p}'s rows are not together")));
            }
            if rank != named[id].len() + 1 {
                return Err(bad(&format!("rank {rank} of {p} out of order")));
            }
            named[id].push((nb.to_string(), d));
        }
        let rows = named
            .into_iter()
            .map(|row| {
                row.into_iter()
                    .map(|(nb, d)| match ids.get(&nb) {
                        Some(&j) => Ok((j, d)),
                        None => bail!("{}: neighbour {nb} has no row of its own", path.display()),
                    })
                    .collect()
            })
            .collect::<Result<_>>()?;
        Ok((paths, rows))
    } else {
        let list = path.with_extension("paths.txt");
        let paths: Vec<String> = std::fs::read_to_string(&list)
            .with_context(|| format!("{} (the .npz's paths)", list.display()))?
            .lines()
            .map(String::from)
            .collect();
        let (indptr, indices, data) = read_npz(path).with_context(ctx)?;
        if indptr.len() != paths.len() + 1 || indices.len() != data.len() {
            bail!(
                "{}: {} rows for {} paths",
                path.display(),
                indptr.len().saturating_sub(1),
                paths.len()
            );
        }
        let mut rows = Vec::with_capacity(paths.len());
        for w in indptr.windows(2) {
            let (a, b) = (w[0] as usize, w[1] as usize);
            if a > b || b > data.len() {
                bail!("{}: bad row pointers", path.display());
            }
            let row: Vec<(usize, f64)> = (a..b).map(|e| (indices[e] as usize, data[e])).collect();
            if row.iter().any(|&(j, _)| j >= paths.len()) {
                bail!("{}: a neighbour index beyond the paths", path.display());
            }
            rows.push(row);
        }
        Ok((paths, rows))
    }
}

/// The previous graph at `path` in terms of tonight's collection (`paths`, `set`): rows of
/// curves still there, in the new numbering, `None` where a listed neighbour was removed;
/// the added curves. Refused unless it is a graph of this `k` and distance whose curves kept
/// their order: every distance it lists is recomputed and must be equal, bit for bit.
fn previous(
    path: &Path,
    paths: &[String],
    set: CurveSet<'_>,
    k: usize,
    kind: DistanceKind,
    g: GroundMetric,
) -> Result<PreviousGraph> {
    let (old_paths, old_rows) = read_graph(path)?;
    let mut now: std::collections::HashMap<&str, usize> = Default::default();
    for (i, p) in paths.iter().enumerate() {
        if now.insert(p, i).is_some() {
            bail!("--update needs one curve per path; {p} has two (compute without --update)");
        }
    }
    let redo = |why: String| {
        anyhow::anyhow!(
            "{}: {why}; compute the graph without --update",
            path.display()
        )
    };
    // Where each old curve is now (None: removed); kept ones must keep their order.
    let moved: Vec<Option<usize>> = old_paths
        .iter()
        .map(|p| now.get(p.as_str()).copied())
        .collect();
    let kept: Vec<usize> = moved.iter().flatten().copied().collect();
    if kept.windows(2).any(|w| w[0] >= w[1]) {
        return Err(redo("its curves are in another order than here".into()));
    }
    let want = k.min(old_paths.len().saturating_sub(1));
    let mut rows: Vec<Option<Vec<Neighbour>>> = vec![None; set.n];
    let mut is_old = vec![false; set.n];
    for (o, row) in old_rows.iter().enumerate() {
        if row.len() != want {
            return Err(redo(format!(
                "{} has {} neighbours, not min(--k {k}, curves - 1) = {want}",
                old_paths[o],
                row.len()
            )));
        }
        let Some(i) = moved[o] else { continue };
        is_old[i] = true;
        rows[i] = row
            .iter()
            .map(|&(j, d)| moved[j].map(|index| Neighbour { index, distance: d }))
            .collect();
    }
    // Every listed distance recomputed (the query first, as a search computes it).
    let wrong: Option<(usize, Neighbour, f64)> = rows
        .par_iter()
        .enumerate()
        .filter_map(|(i, r)| r.as_ref().map(|r| (i, r)))
        .find_map_first(|(i, r)| {
            let curves: Vec<_> = r.iter().map(|n| set.curve(n.index)).collect();
            let got = wdd::curve::distances_within(set.curve(i), &curves, kind, g, f64::INFINITY);
            r.iter()
                .zip(got)
                .find(|(n, d)| d.map(f64::to_bits) != Some(n.distance.to_bits()))
                .map(|(n, d)| (i, *n, d.unwrap_or(f64::INFINITY)))
        });
    if let Some((i, n, d)) = wrong {
        return Err(redo(format!(
            "it lists {} at {:?} from {}, here it is {d:?}: another distance, or other curves \
             under those paths",
            paths[n.index], n.distance, paths[i]
        )));
    }
    Ok(PreviousGraph {
        rows,
        added: (0..set.n).filter(|&i| !is_old[i]).collect(),
        removed: moved.iter().filter(|m| m.is_none()).count(),
    })
}

/// The CSR arrays `(indptr, indices, data)` of a `.npz` that [`write_npz`] wrote (or SciPy's
/// `save_npz(..., compressed=False)` of int64 indices).
fn read_npz(path: &Path) -> Result<(Vec<i64>, Vec<i64>, Vec<f64>)> {
    let mut zip = zip::ZipArchive::new(std::fs::File::open(path)?)?;
    let mut array = |name: &str, descr: &str| -> Result<Vec<[u8; 8]>> {
        let mut f = zip
            .by_name(name)
            .with_context(|| format!("no {name} (a SciPy sparse .npz, stored uncompressed)"))?;
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut f, &mut bytes)?;
        let header_len = match bytes.get(..10) {
            Some([0x93, b'N', b'U', b'M', b'P', b'Y', 1, 0, a, b]) => {
                u16::from_le_bytes([*a, *b]) as usize
            }
            _ => bail!("{name}: not a version 1.0 .npy"),
        };
        let header = String::from_utf8_lossy(bytes.get(10..10 + header_len).unwrap_or_default());
        if !header.contains(&format!("'descr': '{descr}'"))
            || header.contains("'fortran_order': True")
        {
            bail!(
                "{name}: expected {descr} values, found header {}",
                header.trim()
            );
        }
        let body = &bytes[(10 + header_len).min(bytes.len())..];
        Ok(body
            .chunks_exact(8)
            .map(|c| c.try_into().expect("8 bytes"))
            .collect())
    };
    let indptr = array("indptr.npy", "<i8")?
        .into_iter()
        .map(i64::from_le_bytes)
        .collect();
    let indices = array("indices.npy", "<i8")?
        .into_iter()
        .map(i64::from_le_bytes)
        .collect();
    let data = array("data.npy", "<f8")?
        .into_iter()
        .map(f64::from_le_bytes)
        .collect();
    Ok((indptr, indices, data))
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
