//! `wdd collect NAME`: merges the shards of a run from the cache's store into one records
//! file (and one distance matrix), and says what is missing or failed.

use super::{DistanceArg, StoreArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::curve::DistanceKind;

#[derive(Args, Debug)]
pub struct CollectArgs {
    /// Run name (as given to `wdd ingest --run`).
    pub run: String,
    /// Merged records, JSON lines in collection order: a .jsonl file; `-` or none: stdout.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Also assembles the matrix computed by `wdd matrix --run NAME --shard I/N` (.csv or .npy).
    #[arg(long, value_name = "FILE")]
    pub matrix: Option<PathBuf>,
    /// Also assembles the k-NN graph computed by `wdd knn --run NAME --shard I/N` (.csv or
    /// .npz).
    #[arg(long, value_name = "FILE")]
    pub knn: Option<PathBuf>,
    /// The k-NN graph's neighbours per curve (its --k).
    #[arg(long, short, default_value_t = 10)]
    pub k: usize,
    /// The matrix's or graph's distance; default: the one its shards computed, when the run
    /// holds rows of one (the records' `curve.distance`, unless `--distance` told them
    /// otherwise).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
    /// The shard count, when a run was sharded more than one way.
    #[arg(long, value_name = "N")]
    pub shards: Option<u32>,
    /// Writes what was found (shards, missing, failed) as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub summary: Option<PathBuf>,
    #[command(flatten)]
    pub store: StoreArgs,
}

/// At most `n` names, then a count of the rest.
fn some(names: &[String], n: usize) -> String {
    let mut s = names.iter().take(n).cloned().collect::<Vec<_>>().join(", ");
    if names.len() > n {
        s.push_str(&format!(" and {} more", names.len() - n));
    }
    s
}

/// Writes the merged records and says what is missing or failed.
fn report_records(
    a: &CollectArgs,
    c: &wdd::run::Collected,
    output: &super::output::Output,
) -> Result<()> {
    {
        let mut out = output.writer()?;
        for l in &c.records {
            writeln!(out, "{l}")?;
        }
        out.flush().context("writing records")?;
    }
    let missing: usize = c.unfinished.iter().map(|u| u.missing.len()).sum();
    eprintln!(
        "run {}: {} shards, {} records of {} meshes listed ({} failed, {} missing{})",
        a.run,
        c.shards,
        c.records.len(),
        c.listed,
        c.failed.len(),
        missing,
        if c.not_started.is_empty() {
            String::new()
        } else {
            format!(
                ", and the meshes of {} shards not started",
                c.not_started.len()
            )
        }
    );
    for i in &c.not_started {
        eprintln!(
            "not started: shard {i}/{} (rerun it: wdd ingest ... --run {} --shard {i}/{})",
            c.shards, a.run, c.shards
        );
    }
    for u in &c.unfinished {
        eprintln!(
            "unfinished: shard {}/{}: {} meshes missing: {}",
            u.shard,
            c.shards,
            u.missing.len(),
            some(&u.missing, 5)
        );
    }
    for (path, why) in &c.failed {
        eprintln!("failed: {path}: {why}");
    }
    for pr in &c.problems {
        eprintln!("problem: {pr}");
    }
    Ok(())
}

/// The distance of the rows to assemble under `what`: `--distance`, else the only one the
/// run holds rows of.
fn distance(a: &CollectArgs, store: &dyn wdd::cache::Store, what: &str) -> Result<DistanceKind> {
    if let Some(d) = a.distance {
        return Ok(d.0);
    }
    let found = wdd::run::stored_distances(store, &a.run, what, a.k)?;
    match found[..] {
        [one] => Ok(one),
        [] => bail!(
            "run {}: no {what} rows stored{}",
            a.run,
            if what == "knn" {
                format!(" for k = {}", a.k)
            } else {
                String::new()
            }
        ),
        _ => bail!(
            "run {}: {what} rows of several distances ({}): say which with --distance",
            a.run,
            found
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

pub fn run(a: CollectArgs) -> Result<ExitCode> {
    let output = super::output::Output::resolve(a.out.as_deref(), &["jsonl", "json"], "jsonl")?;
    let cache = a.store.open()?;
    let store = cache.store();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    super::on_stop(stop, || "nothing is written".into())?;
    let interrupted = || {
        eprintln!(
            "wdd: interrupted: run {} not collected, nothing written",
            a.run
        );
        Ok(ExitCode::from(super::exit::INTERRUPTED))
    };
    let bar = |unit: &str| {
        let mut bar: Option<indicatif::ProgressBar> = None;
        let unit = unit.to_string();
        move |done: u32, count: u32| {
            let b = bar.get_or_insert_with(|| {
                super::progress(count.into(), &unit).unwrap_or_else(indicatif::ProgressBar::hidden)
            });
            b.set_position(done.into());
            if done == count {
                b.finish_and_clear();
            }
        }
    };
    // A run may hold only a matrix or a graph (computed from a records file).
    let c = match wdd::run::collect_with(store, &a.run, a.shards, &mut bar("shards")) {
        Err(wdd::run::RunError::Interrupted) => return interrupted(),
        Err(wdd::run::RunError::Empty { what, .. })
            if what == "ingest" && (a.matrix.is_some() || a.knn.is_some()) =>
        {
            eprintln!("run {}: no records stored (only rows)", a.run);
            None
        }
        r => Some(r?),
    };
    if let Some(c) = &c {
        report_records(&a, c, &output)?;
    }
    let mut complete = c.as_ref().is_none_or(|c| c.complete());
    let mut matrix_report = serde_json::Value::Null;
    if let Some(path) = &a.matrix {
        let kind = distance(&a, store, "matrix")?;
        let (blocks, missing) =
            match wdd::run::matrix_blocks(store, &a.run, kind, a.shards, &mut bar("matrix shards"))
            {
                Err(wdd::run::RunError::Interrupted) => return interrupted(),
                r => r?,
            };
        let labels = blocks
            .iter()
            .find(|b| b.shard == 0)
            .map(|b| b.labels.clone());
        let hashes: std::collections::BTreeSet<&str> =
            blocks.iter().map(|b| b.inputs_hash.as_str()).collect();
        let mut problem = None;
        if !missing.is_empty() {
            problem = Some(format!(
                "matrix shards missing: {}",
                some(
                    &missing.iter().map(|m| m.to_string()).collect::<Vec<_>>(),
                    10
                )
            ));
        } else if hashes.len() > 1 {
            problem = Some("matrix shards were computed from different curves".into());
        } else if let Some(labels) = labels {
            let parts: Vec<_> = blocks
                .into_iter()
                .map(|b| (b.start..b.end, b.values))
                .collect();
            match wdd::retrieval::assemble(labels, &parts) {
                Ok(d) => {
                    super::matrix::save(&d, path)?;
                    eprintln!("{}: {} x {} matrix written", kind.name(), d.n(), d.n());
                }
                Err(e) => problem = Some(e),
            }
        }
        if let Some(pr) = &problem {
            eprintln!("matrix not written: {pr}");
            complete = false;
        }
        matrix_report = serde_json::json!({ "missing_shards": missing, "problem": problem });
    }
    let mut knn_report = serde_json::Value::Null;
    if let Some(path) = &a.knn {
        let kind = distance(&a, store, "knn")?;
        let (blocks, missing) =
            match wdd::run::knn_blocks(store, &a.run, kind, a.k, a.shards, &mut bar("k-NN shards"))
            {
                Err(wdd::run::RunError::Interrupted) => return interrupted(),
                r => r?,
            };
        let problem = match wdd::run::assemble_knn(blocks, &missing) {
            Ok((labels, rows)) => {
                let rows: Vec<Vec<wdd::knn::Neighbour>> = rows
                    .into_iter()
                    .map(|r| {
                        r.into_iter()
                            .map(|(index, distance)| wdd::knn::Neighbour { index, distance })
                            .collect()
                    })
                    .collect();
                super::knn::write_graph(path, &labels, &rows)?;
                eprintln!(
                    "{}: {}-NN graph of {} curves written",
                    kind.name(),
                    a.k,
                    labels.len()
                );
                None
            }
            Err(pr) => {
                eprintln!("k-NN graph not written: {pr}");
                complete = false;
                Some(pr)
            }
        };
        knn_report = serde_json::json!({ "missing_shards": missing, "problem": problem });
    }
    if let Some(path) = &a.summary {
        let mut v = match &c {
            Some(c) => {
                let mut v = serde_json::to_value(c)?;
                v["records"] = c.records.len().into();
                v
            }
            None => serde_json::json!({ "records": 0 }),
        };
        v["matrix"] = matrix_report;
        v["knn"] = knn_report;
        std::fs::write(path, serde_json::to_string_pretty(&v)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(if complete {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
