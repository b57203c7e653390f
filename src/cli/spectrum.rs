//! `wdd spectrum MESH`: eigenvalues, residuals and the certificate, for checking a mesh.

use super::output::check_mesh_input;
use super::{item_failed, SpectralArgs};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::pipeline::{self, Timings};

#[derive(Args, Debug)]
pub struct SpectrumArgs {
    /// Mesh file (.obj, .off, .ply).
    pub mesh: PathBuf,
    /// One JSON object instead of one eigenvalue per line.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub stages: SpectralArgs,
}

pub fn run(a: SpectrumArgs) -> Result<ExitCode> {
    let cfg = a.stages.config()?;
    let mut t = Timings::default();
    check_mesh_input(&a.mesh)?;
    let (mesh, report) = pipeline::load(&a.mesh, &mut t).map_err(item_failed)?;
    let (ops, basis) = pipeline::spectrum(&mesh, &cfg, &mut t)
        .with_context(|| a.mesh.display().to_string())
        .map_err(item_failed)?;
    if a.json {
        let out = serde_json::json!({
            "path": a.mesh.display().to_string(),
            "n_vertices": mesh.n_vertices(),
            "n_faces": mesh.faces.len(),
            "area": ops.area,
            "mesh_report": report,
            "eigenvalues": basis.eigenvalues,
            "n_zero": basis.n_zero,
            "residuals": basis.residuals,
            "max_residual": basis.max_residual(),
            "certificate": basis.certificate,
            "solver": basis.stats,
            "kernel": wdd::eigen::factor::solve_kernel(),
            "timings": t,
        });
        outln!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for l in &basis.eigenvalues {
            outln!("{l:.12e}");
        }
        eprintln!(
            "{} vertices, {} eigenvalues ({} zero), max relative residual {:.2e}, {:.2}s",
            mesh.n_vertices(),
            basis.eigenvalues.len(),
            basis.n_zero,
            basis.max_residual(),
            t.operators + t.eigen
        );
    }
    Ok(ExitCode::SUCCESS)
}
