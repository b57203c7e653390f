//! `wdd compare A B`: the distance between two meshes or curve files.

use super::output::check_mesh_input;
use super::{ComputeStoreArgs, DistanceArg, StageArgs};
use anyhow::{bail, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wdd::config::Config;
use wdd::curve::{self, DistanceKind};
use wdd::mesh::Format;
use wdd::record::CurveFile;

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// First mesh (.obj/.off/.ply) or curve file (.json/.csv).
    pub a: PathBuf,
    /// Second mesh or curve file.
    pub b: PathBuf,
    /// frechet, hausdorff, l1, linf, correlation, cosine or wasserstein (default: the one
    /// the curves were computed to be compared by: a mesh's from the config, a curve file's
    /// from its parameters; Fréchet for a file older than that).
    #[arg(long)]
    pub distance: Option<DistanceArg>,
    #[command(flatten)]
    pub store: ComputeStoreArgs,
    #[command(flatten)]
    pub stages: StageArgs,
}

/// The curve of a mesh (through the resolver with `cfg`) or of a curve file, with its
/// parameter hash.
fn curve_of(path: &Path, cfg: &Config, cache: &wdd::cache::Cache) -> Result<CurveFile> {
    if Format::from_path(path).is_some() {
        let rec = super::curve::record_of(path, cfg, cache)?;
        super::report_warnings(path, &rec.warnings, cfg.pipeline.strict)?;
        Ok(CurveFile {
            curve: rec.curve(),
            params_hash: Some(rec.params_hash),
            distance: Some(cfg.curve.distance),
        })
    } else {
        Ok(wdd::record::read_curve(path)?)
    }
}

pub fn run(a: CompareArgs) -> Result<ExitCode> {
    let mut cfg = a.stages.config()?;
    a.store.apply(&mut cfg.pipeline);
    check_mesh_input(&a.a)?;
    check_mesh_input(&a.b)?;
    let cache = a.store.open(&cfg)?;
    let (fa, fb) = rayon::join(
        || curve_of(&a.a, &cfg, &cache),
        || curve_of(&a.b, &cfg, &cache),
    );
    let (fa, fb) = (fa?, fb?);
    let (ca, cb) = (&fa.curve, &fb.curve);
    if ca.axis != cb.axis {
        bail!(
            "{} is on the {} axis and {} on the {} axis; recompute one with --axis",
            a.a.display(),
            ca.axis.name(),
            a.b.display(),
            cb.axis.name()
        );
    }
    if let (Some(ha), Some(hb)) = (&fa.params_hash, &fb.params_hash) {
        if ha != hb {
            bail!(
                "{} was computed with parameters {ha} and {} with {hb}: the curves are not \
                 comparable; give a mesh the same --config and flags as the curve file",
                a.a.display(),
                a.b.display()
            );
        }
    }
    let kind = match (a.distance, fa.distance, fb.distance) {
        (Some(d), _, _) => d.0,
        (None, Some(x), Some(y)) if x != y => bail!(
            "{} is compared by {} and {} by {}: give --distance",
            a.a.display(),
            x.name(),
            a.b.display(),
            y.name()
        ),
        (None, x, y) => x.or(y).unwrap_or(DistanceKind::Frechet),
    };
    let d = curve::distance(ca, cb, kind, cfg.curve.ground);
    if !d.is_finite() {
        bail!(
            "{} needs curves of equal length ({} and {} points)",
            kind.name(),
            ca.x.len(),
            cb.x.len()
        );
    }
    outln!("{d}");
    Ok(ExitCode::SUCCESS)
}
