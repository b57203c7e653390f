//! `wdd compare A B`: the distance between two meshes or curve files.

use super::{DistanceArg, StageArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wdd::config::Config;
use wdd::curve::{self, Curve};
use wdd::mesh::Format;
use wdd::pipeline::{self, Timings};

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// First mesh (.obj/.off/.ply) or curve file (.json/.csv).
    pub a: PathBuf,
    /// Second mesh or curve file.
    pub b: PathBuf,
    /// frechet, hausdorff, l1, linf, correlation or cosine (default from the config).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
    #[command(flatten)]
    pub stages: StageArgs,
}

fn curve_of(path: &Path, cfg: &Config) -> Result<Curve> {
    if Format::from_path(path).is_some() {
        let mut t = Timings::default();
        let (mesh, _) = pipeline::load(path, &mut t)?;
        Ok(pipeline::compute(&mesh, cfg, t)
            .with_context(|| path.display().to_string())?
            .curve)
    } else {
        Ok(wdd::record::read_curve(path)?)
    }
}

pub fn run(a: CompareArgs) -> Result<ExitCode> {
    let cfg = a.stages.config()?;
    let kind = a.distance.map_or(cfg.curve.distance, |d| d.0);
    let (ca, cb) = rayon::join(|| curve_of(&a.a, &cfg), || curve_of(&a.b, &cfg));
    let (ca, cb) = (ca?, cb?);
    if ca.axis != cb.axis {
        bail!(
            "the curves use different x-axes ({:?} and {:?}); recompute one with --axis",
            ca.axis,
            cb.axis
        );
    }
    let d = curve::distance(&ca, &cb, kind, cfg.curve.ground);
    if !d.is_finite() {
        bail!(
            "{} needs curves of equal length ({} and {} points)",
            kind.name(),
            ca.x.len(),
            cb.x.len()
        );
    }
    println!("{d}");
    Ok(ExitCode::SUCCESS)
}
