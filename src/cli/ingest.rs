//! `wdd ingest INPUT`: a whole collection (or one shard of it) through the streaming
//! pipeline and the cache; with `--run`, the shard's plan and records go to the cache's store.

use super::output::Output;
use super::{exit, ComputeStoreArgs, DistanceArg, ShardArgs, StageArgs};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;
use wdd::pipeline::{self, IngestOptions, MeshRecord, Summary};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum OutFormat {
    /// One JSON object per line.
    Jsonl,
    /// One CSV row per mesh: metadata, then x_0..x_I and F_0..F_I.
    Csv,
}

#[derive(Args, Debug)]
pub struct IngestArgs {
    /// A folder (searched recursively), a manifest CSV (`path[,class]`) or one mesh file.
    pub input: PathBuf,
    /// Records file: .jsonl or .csv (the format follows the extension); `-` or none: stdout
    /// (none with --run).
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// Records format on stdout (default jsonl); with --out FILE it must match the extension.
    #[arg(long, value_enum)]
    pub format: Option<OutFormat>,
    /// Writes the run summary as JSON.
    #[arg(long, value_name = "FILE.json")]
    pub summary: Option<PathBuf>,
    /// The distance the curves are to be compared by (`curve.distance`: records and curve
    /// files carry it, `matrix`, `knn` and `compare` take it; part of the parameter hash).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
    #[command(flatten)]
    pub store: ComputeStoreArgs,
    #[command(flatten)]
    pub shard: ShardArgs,
    #[command(flatten)]
    pub stages: StageArgs,
}

fn csv_header(bins: usize) -> String {
    let mut h = String::from("path,class,status,stage,error,key,n_vertices");
    for i in 0..=bins {
        h.push_str(&format!(",x_{i}"));
    }
    for i in 0..=bins {
        h.push_str(&format!(",F_{i}"));
    }
    h
}

fn csv_row(r: &MeshRecord, bins: usize) -> Result<String> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    let mut row: Vec<String> = vec![
        r.path.clone(),
        r.class.clone().unwrap_or_default(),
        r.status.name().to_string(),
        r.stage.map(|s| s.name().to_string()).unwrap_or_default(),
        r.error.clone().unwrap_or_default(),
        r.key.clone().unwrap_or_default(),
        r.n_vertices.map(|n| n.to_string()).unwrap_or_default(),
    ];
    for v in [&r.x, &r.f] {
        match v {
            Some(v) => row.extend(v.iter().map(|x| format!("{x:?}"))),
            None => row.extend(std::iter::repeat_n(String::new(), bins + 1)),
        }
    }
    w.write_record(&row)?;
    Ok(String::from_utf8(w.into_inner()?)?.trim_end().to_string())
}

/// The records' output: `--out` by extension (`.jsonl`/`.json` lines or `.csv`), agreeing
/// with `--format` when both are given.
fn records_output(a: &IngestArgs) -> Result<(Output, OutFormat)> {
    let stdout_format = match a.format {
        Some(OutFormat::Csv) => "csv",
        _ => "jsonl",
    };
    let out = Output::resolve(a.out.as_deref(), &["jsonl", "json", "csv"], stdout_format)?;
    let format = if out.format == "csv" {
        OutFormat::Csv
    } else {
        OutFormat::Jsonl
    };
    if let (Some(f), Some(p)) = (a.format, &out.path) {
        if std::mem::discriminant(&f) != std::mem::discriminant(&format) {
            bail!(
                "--format {} but --out {} names the other format",
                f.to_possible_value().expect("a value").get_name(),
                p.display()
            );
        }
    }
    Ok((out, format))
}

pub fn run(a: IngestArgs, threads_given: bool) -> Result<ExitCode> {
    let (output, format) = records_output(&a)?;
    let mut cfg = a.stages.config()?;
    if let Some(d) = a.distance {
        cfg.curve.distance = d.0;
    }
    a.store.apply(&mut cfg.pipeline);
    let shard = a.shard.resolve()?;
    if !threads_given {
        super::compute_threads(cfg.pipeline.threads)?;
    }
    let (listing, mut skipped) = wdd::inputs::list(&a.input)?;
    if listing.is_empty() && skipped.is_empty() {
        bail!("{}: no meshes (.obj, .off, .ply) found", a.input.display());
    }
    let cache = a.store.open(&cfg)?;
    let run = a.shard.run.as_deref();
    skipped.retain(|s| shard.owns(&s.path));
    if let Some(run) = run {
        let mut plan = wdd::run::Plan::new(run, shard, &listing, cfg.params_hash());
        plan.lost = skipped
            .iter()
            .filter(|s| s.lost)
            .map(|s| (s.path.clone(), s.reason.clone()))
            .collect();
        wdd::run::put_plan(cache.store(), &plan)
            .with_context(|| format!("storing the plan of shard {shard} of run {run}"))?;
    }
    let inputs: Vec<_> = listing
        .into_iter()
        .filter(|m| shard.owns(&m.name))
        .collect();
    if shard.count > 1 {
        eprintln!(
            "wdd: shard {shard}: {} meshes{}",
            inputs.len(),
            run.map(|r| format!(" of run {r}")).unwrap_or_default()
        );
    }
    for s in &skipped {
        let what = if s.lost { "failed" } else { "skipped" };
        eprintln!("wdd: {what} {}: {}", s.path, s.reason);
    }
    let total = inputs.len();
    let opts = IngestOptions::default();
    super::on_interrupt(&opts)?;
    let mut out: Box<dyn Write> = match &output.path {
        None if run.is_some() && a.out.is_none() => Box::new(std::io::sink()),
        _ => output.writer()?,
    };
    let mut lines: Vec<String> = Vec::new();
    let bins = cfg.histogram.bins;
    if let OutFormat::Csv = format {
        writeln!(out, "{}", csv_header(bins))?;
    }
    let bar = super::progress(total as u64, "meshes");
    let mut write_error: Option<anyhow::Error> = None;
    let mut done = 0usize;
    let mut summary = pipeline::ingest(inputs, &cfg, &cache, &opts, |r| {
        done += 1;
        let line = match format {
            OutFormat::Jsonl => serde_json::to_string(r).map_err(anyhow::Error::from),
            OutFormat::Csv => csv_row(r, bins),
        };
        let res = line.and_then(|l| {
            writeln!(out, "{l}")?;
            out.flush()?;
            if run.is_some() {
                lines.push(match format {
                    OutFormat::Jsonl => l,
                    OutFormat::Csv => serde_json::to_string(r)?,
                });
            }
            Ok(())
        });
        if let Err(e) = res {
            // Nobody reads the records any more (a closed pipe, a full disk): stop.
            if write_error.is_none() {
                opts.stop.store(true, Ordering::SeqCst);
                wdd::cancel::request();
            }
            write_error.get_or_insert(e);
        }
        let note = match (&r.error, r.computed.is_empty()) {
            (Some(e), _) => format!("error {}: {e}", r.path),
            (None, true) => format!("ok {} (cached)", r.path),
            (None, false) => format!(
                "ok {} (computed {})",
                r.path,
                r.computed
                    .iter()
                    .map(|s| s.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let warnings: Vec<String> = r
            .warnings
            .iter()
            .map(|w| format!("wdd: warning: {}: {w}", r.path))
            .collect();
        match &bar {
            Some(b) => {
                if r.error.is_some() {
                    b.println(format!("wdd: {note}"));
                }
                for w in &warnings {
                    b.println(w);
                }
                b.set_message(r.path.clone());
                b.inc(1);
            }
            None => {
                eprintln!("[{done}/{total}] {note}");
                for w in &warnings {
                    eprintln!("{w}");
                }
            }
        }
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    drop(out);
    summary.add_listing(skipped);
    if let Some(e) = write_error {
        return Err(e.context(format!("writing records to {}", output.describe())));
    }
    print_summary(&summary, cache.store().location());
    if let Some(w) = summary.mixed_sampling(cfg.histogram.weights) {
        eprintln!("wdd: warning: {w}");
    }
    if let (Some(run), false) = (run, summary.interrupted) {
        wdd::run::put_records(cache.store(), run, shard, &lines)
            .with_context(|| format!("storing the records of shard {shard} of run {run}"))?;
        eprintln!(
            "records of shard {shard} stored in run {run} ({})",
            cache.store().location()
        );
    }
    if let Some(p) = &a.summary {
        std::fs::write(p, serde_json::to_string_pretty(&summary)? + "\n")
            .with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(ExitCode::from(if summary.interrupted {
        exit::INTERRUPTED
    } else if summary.failed.is_empty() {
        exit::OK
    } else {
        exit::FAILED_ITEMS
    }))
}

fn print_summary(s: &Summary, cache: String) {
    eprintln!(
        "{}{} in {:.2}s (cache {cache})",
        s.line(),
        if s.interrupted { ", interrupted" } else { "" },
        s.seconds
    );
    eprintln!(
        "{:>10} {:>9} {:>9} {:>10}",
        "stage", "computed", "reused", "seconds"
    );
    for (stage, c) in &s.stages {
        let name = stage.name();
        eprintln!(
            "{name:>10} {:>9} {:>9} {:>10.2}",
            c.computed, c.reused, c.seconds
        );
    }
    for f in &s.failed {
        eprintln!("failed: {} [{}]: {}", f.path, f.stage.name(), f.reason);
    }
    for f in &s.skipped {
        eprintln!("skipped: {}: {}", f.path, f.reason);
    }
    if s.cache_write_failures > 0 {
        eprintln!(
            "warning: {} cache writes failed; those artifacts were not cached",
            s.cache_write_failures
        );
    }
    if s.cache_rejected > 0 {
        eprintln!(
            "warning: {} cache entries rejected by the cache secret (not keyed, or a MAC that \
             fails); none was served, each was recomputed and replaced",
            s.cache_rejected
        );
    }
    if s.cache_keyed_unread > 0 {
        eprintln!(
            "note: {} keyed cache entries not read (no cache secret); recomputed",
            s.cache_keyed_unread
        );
    }
}
