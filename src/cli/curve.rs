//! `wdd curve MESH`: one mesh's curve with its metadata, through the cache.

use super::output::{check_mesh_input, Output};
use super::{item_failed, ComputeStoreArgs, DistanceArg, StageArgs};
use anyhow::{Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wdd::config::Config;
use wdd::inputs::Input;
use wdd::record::{self, CurveRecord};

#[derive(Args, Debug)]
pub struct CurveArgs {
    /// Mesh file (.obj, .off, .ply).
    pub mesh: PathBuf,
    /// Output file: .json (the record) or .csv (x,F rows after a metadata line); `-` or none:
    /// the JSON record on stdout.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    /// The distance the curves are to be compared by (`curve.distance`: records and curve
    /// files carry it, `matrix`, `knn` and `compare` take it; part of the parameter hash).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
    #[command(flatten)]
    pub store: ComputeStoreArgs,
    #[command(flatten)]
    pub stages: StageArgs,
}

/// One mesh file as a pipeline input.
pub fn input(path: &Path) -> Input {
    Input {
        file: path.to_path_buf(),
        name: path.display().to_string(),
        class: None,
    }
}

/// The record of one mesh through the resolver: every artifact from the cache when present.
pub fn record_of(path: &Path, cfg: &Config, cache: &wdd::cache::Cache) -> Result<CurveRecord> {
    let r = wdd::pipeline::resolve(&input(path), cfg, cache)
        .with_context(|| path.display().to_string())
        .map_err(item_failed)?;
    tracing::debug!(
        computed = ?r.stages.iter().map(|s| s.name()).collect::<Vec<_>>(),
        "resolved"
    );
    Ok(CurveRecord::new(
        &r.computed,
        Some(r.report),
        cfg,
        Some(path.display().to_string()),
    ))
}

pub fn run(a: CurveArgs) -> Result<ExitCode> {
    let mut cfg = a.stages.config()?;
    if let Some(d) = a.distance {
        cfg.curve.distance = d.0;
    }
    a.store.apply(&mut cfg.pipeline);
    let out = Output::resolve(a.out.as_deref(), &["json", "csv"], "json")?;
    check_mesh_input(&a.mesh)?;
    let cache = a.store.open(&cfg)?;
    let rec = record_of(&a.mesh, &cfg, &cache)?;
    super::report_warnings(&a.mesh, &rec.warnings, cfg.pipeline.strict)?;
    let mut w = out.writer()?;
    record::write(&rec, out.format, &mut w)
        .with_context(|| format!("writing {}", out.describe()))?;
    if out.path.is_some() {
        eprintln!("wrote {}", out.describe());
    }
    Ok(ExitCode::SUCCESS)
}
