//! `wdd curve MESH`: one mesh's curve with its metadata.

use super::StageArgs;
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
    /// Output file: .json (the record) or .csv (x,F rows); default: JSON on stdout.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub stages: StageArgs,
}

pub fn run(a: CurveArgs) -> Result<ExitCode> {
    let cfg = a.stages.config()?;
    let mut t = Timings::default();
    let (mesh, report) = pipeline::load(&a.mesh, &mut t)?;
    let computed =
        pipeline::compute(&mesh, &cfg, t).with_context(|| format!("{}", a.mesh.display()))?;
    let rec = CurveRecord::new(
        &computed,
        Some(report),
        &cfg,
        Some(a.mesh.display().to_string()),
    );
    match &a.out {
        Some(p) => {
            record::save(&rec, p).with_context(|| format!("writing {}", p.display()))?;
            eprintln!("wrote {}", p.display());
        }
        None => println!("{}", serde_json::to_string_pretty(&rec)?),
    }
    Ok(ExitCode::SUCCESS)
}
