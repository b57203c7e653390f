//! `wdd matrix CURVES.jsonl`: the all-pairs distance matrix of a collection (CSV or .npy), or,
//! with `--run NAME --shard I/N`, one shard's block of rows, stored for `wdd collect`.

use super::output::Output;
use super::{DistanceArg, ShardArgs, StoreArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wdd::combine::Combination;
use wdd::curve::{DistanceKind, GroundMetric};
use wdd::retrieval::{self, DistanceMatrix};

#[derive(Args, Debug)]
pub struct MatrixArgs {
    /// Records of `wdd ingest` (JSON lines); with --run and no file, the run's merged records.
    pub curves: Option<PathBuf>,
    /// Compare the records' curves by this distance: frechet, hausdorff, l1, linf,
    /// correlation, cosine, wasserstein, or all (one file per distance). Without it, records that carry
    /// parts (`collection.descriptor`, by default) are compared by their combination, others
    /// by the distance their parameters name (`curve.distance`; Fréchet for records older
    /// than that field).
    #[arg(long, conflicts_with = "descriptor")]
    pub distance: Option<String>,
    /// `curve` (the records' curves by their `curve.distance`) or a combination of the parts the records
    /// carry (`heat+wave+0.25d2`, `heat+0.5dna+0.5d2`, ...). Default: the combination the
    /// records were ingested for, when they carry parts; else `curve`.
    #[arg(long)]
    pub descriptor: Option<String>,
    /// Output: .csv (labelled) or .npy (with a .paths.txt beside it); `-` or none: CSV on
    /// stdout.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Keep records of one mesh under two paths, or of one path with two curves (refused by
    /// default: each would be the other's nearest neighbour).
    #[arg(long)]
    pub allow_duplicates: bool,
    #[command(flatten)]
    pub shard: ShardArgs,
    #[command(flatten)]
    pub store: StoreArgs,
}

/// Writes a matrix as CSV or .npy by extension.
pub fn save(d: &DistanceMatrix, path: &Path) -> Result<()> {
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    if path.extension().is_some_and(|e| e == "npy") {
        retrieval::write_npy(d, &mut w)?;
        std::fs::write(path.with_extension("paths.txt"), d.labels.join("\n") + "\n")?;
    } else {
        retrieval::write_csv(d, &mut w)?;
    }
    Ok(())
}

/// Writes `d` to `path` (CSV or .npy by extension), or as CSV to the output's stream.
fn write(d: &DistanceMatrix, output: &Output, path: Option<&Path>) -> Result<()> {
    match path {
        Some(p) => save(d, p),
        None => {
            let mut w = output.writer()?;
            retrieval::write_csv(d, &mut w)?;
            w.flush()?;
            Ok(())
        }
    }
}

/// The labelled curves: from the file, or from the run's merged records.
fn curves(
    a: &MatrixArgs,
    cache: Option<&wdd::cache::Cache>,
) -> Result<(Vec<wdd::record::LabelledCurve>, String)> {
    let (curves, errors, name) = match (&a.curves, &a.shard.run) {
        (Some(path), _) => {
            let (c, e) = wdd::record::read_jsonl(path)?;
            (c, e, path.display().to_string())
        }
        (None, Some(run)) => {
            let store = cache.expect("a run has its cache open").store();
            let c = wdd::run::collect(store, run, None)?;
            if !c.complete() {
                bail!(
                    "run {run} is not complete ({} failed, {} shards unfinished, {} not started): \
                     `wdd collect {run}` says what is missing",
                    c.failed.len(),
                    c.unfinished.len(),
                    c.not_started.len()
                );
            }
            let (curves, e) = wdd::record::parse_jsonl(&c.records.join("\n"), run)?;
            (curves, e, format!("run {run}"))
        }
        (None, None) => bail!("give a records file, or --run NAME"),
    };
    if errors > 0 {
        eprintln!("wdd: {errors} records without a curve left out");
    }
    let (curves, merged) =
        wdd::record::check_collection(curves, a.allow_duplicates).with_context(|| name.clone())?;
    if merged > 0 {
        eprintln!("wdd: {name}: {merged} repeated records (same path, same curve) merged");
    }
    if curves.len() < 2 {
        bail!("{name}: need at least two curves");
    }
    Ok((curves, name))
}

/// The all-pairs matrix in blocks of rows of about a hundredth of the pairs each, with a
/// progress bar over pairs; `None` once `stop` is set (checked between blocks).
fn matrix_with_progress(
    labels: &[String],
    cs: &[wdd::curve::Curve],
    kind: DistanceKind,
    stop: &std::sync::atomic::AtomicBool,
) -> Option<DistanceMatrix> {
    let n = cs.len();
    let pairs = n * n.saturating_sub(1) / 2;
    let bar = super::progress(pairs as u64, &format!("{} pairs", kind.name()));
    let mut blocks = Vec::new();
    let mut start = 0;
    while start < n {
        if stop.load(std::sync::atomic::Ordering::SeqCst) {
            return None;
        }
        // Rows until about 1 % of the pairs (row i has n - 1 - i of them).
        let (mut end, mut in_block) = (start, 0);
        while end < n && (in_block == 0 || in_block < pairs / 100) {
            in_block += n - 1 - end;
            end += 1;
        }
        let upper = retrieval::upper_rows(cs, start..end, kind, GroundMetric::default());
        if let Some(b) = &bar {
            b.inc(in_block as u64);
        }
        blocks.push((start..end, upper));
        start = end;
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Some(retrieval::assemble(labels.to_vec(), &blocks).expect("the blocks cover every row"))
}

/// The combination to compare `curves` by, or `None` for their curves: `--descriptor`, else
/// (without `--distance`) the one the records were ingested for when every record carries
/// parts. Shards compare curves: a combination divides by medians over the whole collection.
fn combination(
    a: &MatrixArgs,
    curves: &[wdd::record::LabelledCurve],
    name: &str,
    sharded: bool,
) -> Result<Option<Combination>> {
    let parse = |s: &str| {
        Combination::parse(s).map_err(|e| anyhow::anyhow!("descriptor {s:?}: {e} (or \"curve\")"))
    };
    let chosen = match a.descriptor.as_deref() {
        Some("curve") => return Ok(None),
        Some(s) => Some(parse(s)?),
        None if a.distance.is_some() => return Ok(None),
        None => wdd::combine::records_combination(curves),
    };
    match chosen {
        Some(c) if sharded => {
            if a.descriptor.is_some() {
                bail!(
                    "--descriptor {c} with --run: a combination divides each part by its median \
                     over the whole collection, which one shard's rows do not have; compute it \
                     with `wdd matrix` on the collected records"
                );
            }
            eprintln!(
                "wdd: {name}: shard rows compare the records' curves (a combination needs the \
                 whole collection's medians)"
            );
            Ok(None)
        }
        c => Ok(c),
    }
}

/// The records' combined matrix: each weighted part's matrix over its median, summed.
pub fn combined(
    curves: &[wdd::record::LabelledCurve],
    c: &Combination,
) -> Result<retrieval::DistanceMatrix> {
    Ok(wdd::combine::of_records(curves, c)?)
}

pub fn run(a: MatrixArgs) -> Result<ExitCode> {
    let output = Output::resolve(a.out.as_deref(), &["csv", "npy"], "csv")?;
    let shard = a.shard.resolve()?;
    if shard.count > 1 && a.shard.run.is_none() {
        bail!("--shard needs --run NAME: the rows are stored for `wdd collect NAME --matrix`");
    }
    // With a run, the cache is opened once: for its records and for the rows.
    let cache = a.shard.run.as_ref().map(|_| a.store.open()).transpose()?;
    let (curves, name) = curves(&a, cache.as_ref())?;
    let sharded = a.shard.run.is_some();
    if let Some(c) = combination(&a, &curves, &name, sharded)? {
        // Records of another curve setting (`--filter commute`, say) carry both curve parts;
        // their own curves are then in no part, which the user should hear of.
        let own = curves.first().and_then(|r| {
            let f = r
                .filter
                .as_deref()?
                .parse::<wdd::embed::FilterKind>()
                .ok()?;
            Some((f, r.curve.axis))
        });
        if let Some((f, x)) = own.filter(|&s| !wdd::combine::is_curve_part(s)) {
            eprintln!(
                "wdd: {name}: the records' own curves ({} filter, {} axis) are no part of {c}; \
                 --descriptor curve compares them",
                f.name(),
                x.name()
            );
        }
        let t = std::time::Instant::now();
        let d = combined(&curves, &c).with_context(|| name.clone())?;
        eprintln!(
            "{c}: {} x {} in {:.2}s (each part over its median; --descriptor curve: the \
             records' curves alone)",
            d.n(),
            d.n(),
            t.elapsed().as_secs_f64()
        );
        write(&d, &output, output.path.as_deref())?;
        return Ok(ExitCode::SUCCESS);
    }
    let theirs = wdd::record::records_distance(&curves);
    let distance = a.distance.as_deref().unwrap_or(theirs.name());
    let kinds: Vec<DistanceKind> = if distance == "all" {
        DistanceKind::ALL.to_vec()
    } else {
        vec![
            distance
                .parse::<DistanceArg>()
                .map_err(anyhow::Error::msg)?
                .0,
        ]
    };
    let labels: Vec<String> = curves.iter().map(|c| c.path.clone()).collect();
    let cs: Vec<_> = curves.into_iter().map(|c| c.curve).collect();
    if let (Some(run), Some(cache)) = (&a.shard.run, &cache) {
        let rows = shard.rows(cs.len());
        let hash = wdd::run::inputs_hash(&labels, &cs);
        for kind in &kinds {
            let t = std::time::Instant::now();
            let values = retrieval::upper_rows(&cs, rows.clone(), *kind, GroundMetric::default());
            let block = wdd::run::MatrixBlock {
                distance: kind.name().to_string(),
                shard: shard.index,
                shards: shard.count,
                n: cs.len(),
                start: rows.start,
                end: rows.end,
                inputs_hash: hash.clone(),
                labels: if shard.index == 0 {
                    labels.clone()
                } else {
                    Vec::new()
                },
                values,
            };
            wdd::run::put_matrix_block(cache.store(), run, &block)
                .with_context(|| format!("storing rows of shard {shard} of run {run}"))?;
            eprintln!(
                "{}: rows {}..{} of {} (shard {shard}) in {:.2}s, stored in run {run}",
                kind.name(),
                rows.start,
                rows.end,
                cs.len(),
                t.elapsed().as_secs_f64()
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    super::on_stop(stop.clone(), || "the matrix is not written".into())?;
    for kind in &kinds {
        let t = std::time::Instant::now();
        let Some(d) = matrix_with_progress(&labels, &cs, *kind, &stop) else {
            eprintln!("wdd: interrupted: {} matrix not written", kind.name());
            return Ok(ExitCode::from(super::exit::INTERRUPTED));
        };
        eprintln!(
            "{}: {} x {} in {:.2}s",
            kind.name(),
            d.n(),
            d.n(),
            t.elapsed().as_secs_f64()
        );
        match &output.path {
            Some(p) if kinds.len() > 1 => {
                let stem = p.file_stem().unwrap_or_default().to_string_lossy();
                let ext = p.extension().map_or("csv".into(), |e| e.to_string_lossy());
                let each = p.with_file_name(format!("{stem}_{}.{ext}", kind.name()));
                write(&d, &output, Some(&each))?
            }
            p => write(&d, &output, p.as_deref())?,
        }
    }
    Ok(ExitCode::SUCCESS)
}
