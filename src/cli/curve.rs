//! `wdd curve MESH`: one mesh's curve with its metadata.

use super::output::{check_mesh_input, Output};
use super::{item_failed, StageArgs};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::pipeline::{self, Timings};
use wdd::record::{self, CurveRecord};

#[derive(Args, Debug)]
pub struct CurveArgs {
    /// Mesh file (.obj, .off, .ply).
    pub mesh: PathBuf,
    /// Output file: .json (the record) or .csv (x,F rows after a metadata line); `-` or none:
    /// the JSON record on stdout.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub stages: StageArgs,
}

pub fn run(a: CurveArgs) -> Result<ExitCode> {
    let cfg = a.stages.config()?;
    let out = Output::resolve(a.out.as_deref(), &["json", "csv"], "json")?;
    check_mesh_input(&a.mesh)?;
    let mut t = Timings::default();
    let (mesh, report) = pipeline::load(&a.mesh, &mut t).map_err(item_failed)?;
    let computed = pipeline::compute(&mesh, &cfg, t)
        .with_context(|| format!("{}", a.mesh.display()))
        .map_err(item_failed)?;
    let rec = CurveRecord::new(
        &computed,
        Some(report),
        &cfg,
        Some(a.mesh.display().to_string()),
    );
    super::report_warnings(&a.mesh, &rec.warnings, cfg.pipeline.strict)?;
    let mut w = out.writer()?;
    record::write(&rec, out.format, &mut w)
        .with_context(|| format!("writing {}", out.describe()))?;
    if out.path.is_some() {
        eprintln!("wrote {}", out.describe());
    }
    Ok(ExitCode::SUCCESS)
}
