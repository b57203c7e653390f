//! `wdd spectrum MESH`: eigenvalues, residuals and the certificate, for checking a mesh.

use super::output::check_mesh_input;
use super::{item_failed, ComputeStoreArgs, SpectralArgs};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::pipeline;

#[derive(Args, Debug)]
pub struct SpectrumArgs {
    /// Mesh file (.obj, .off, .ply).
    pub mesh: PathBuf,
    /// One JSON object instead of one eigenvalue per line.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub store: ComputeStoreArgs,
    #[command(flatten)]
    pub stages: SpectralArgs,
}

pub fn run(a: SpectrumArgs) -> Result<ExitCode> {
    let mut cfg = a.stages.config()?;
    a.store.apply(&mut cfg.pipeline);
    check_mesh_input(&a.mesh)?;
    let cache = a.store.open(&cfg)?;
    let clock = std::time::Instant::now();
    let s = pipeline::resolve_spectrum(&super::curve::input(&a.mesh), &cfg, &cache)
        .with_context(|| a.mesh.display().to_string())
        .map_err(item_failed)?;
    let seconds = clock.elapsed().as_secs_f64();
    let (ops, basis) = (&s.ops, &s.basis);
    if a.json {
        let out = serde_json::json!({
            "path": a.mesh.display().to_string(),
            "n_vertices": s.n_vertices,
            "n_faces": s.n_faces,
            "area": ops.area,
            "mesh_report": s.report,
            "eigenvalues": basis.eigenvalues,
            "n_zero": basis.n_zero,
            "residuals": basis.residuals,
            "max_residual": basis.max_residual(),
            "certificate": basis.certificate,
            "solver": basis.stats,
            "kernel": wdd::eigen::factor::solve_kernel(),
            "seconds": seconds,
            "computed": s.stages,
        });
        outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for l in &basis.eigenvalues {
            outln!("{l:.12e}");
        }
        eprintln!(
            "{} vertices, {} eigenvalues ({} zero), max relative residual {:.2e}, {:.2}s",
            s.n_vertices,
            basis.eigenvalues.len(),
            basis.n_zero,
            basis.max_residual(),
            seconds
        );
    }
    Ok(ExitCode::SUCCESS)
}
