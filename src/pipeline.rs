//! The pipeline runner: one mesh through every stage in order, with per-stage timings and an
//! error that says which stage failed. (Collections, channels and the cache build on this.)

use crate::config::Config;
use crate::curve::{self, Curve};
use crate::eigen::{self, Eigenbasis};
use crate::embed;
use crate::histogram;
use crate::mesh::{self, Mesh, MeshReport};
use crate::operators;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// The stages, in pipeline order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Reading and cleaning the mesh.
    Mesh,
    /// `L` and `B`.
    Operators,
    /// Eigenpairs.
    Eigen,
    /// Filter and embedding.
    Embedding,
    /// Pair histogram.
    Histogram,
    /// CDF curve.
    Curve,
}

impl Stage {
    /// Every stage in order.
    pub const ALL: [Stage; 6] = [
        Stage::Mesh,
        Stage::Operators,
        Stage::Eigen,
        Stage::Embedding,
        Stage::Histogram,
        Stage::Curve,
    ];
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Mesh => "mesh",
            Stage::Operators => "operators",
            Stage::Eigen => "eigen",
            Stage::Embedding => "embedding",
            Stage::Histogram => "histogram",
            Stage::Curve => "curve",
        }
    }
}

/// A failure in one stage.
#[derive(Debug, thiserror::Error)]
pub enum WddError {
    /// Loading or validating the mesh.
    #[error(transparent)]
    Mesh(#[from] mesh::MeshError),
    /// Building operators.
    #[error("operators: {0}")]
    Operators(#[from] operators::OperatorError),
    /// Eigenpairs.
    #[error("eigen: {0}")]
    Eigen(#[from] eigen::EigenError),
    /// Filter weights.
    #[error("embedding: {0}")]
    Embedding(#[from] embed::FilterError),
    /// Pair histogram.
    #[error("histogram: {0}")]
    Histogram(#[from] histogram::HistogramError),
}

impl WddError {
    /// The stage that failed.
    pub fn stage(&self) -> Stage {
        match self {
            WddError::Mesh(_) => Stage::Mesh,
            WddError::Operators(_) => Stage::Operators,
            WddError::Eigen(_) => Stage::Eigen,
            WddError::Embedding(_) => Stage::Embedding,
            WddError::Histogram(_) => Stage::Histogram,
        }
    }
}

/// Seconds spent per stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Loading and cleaning.
    pub mesh: f64,
    /// Operators.
    pub operators: f64,
    /// Eigenpairs (factorisation, Lanczos, certificate).
    pub eigen: f64,
    /// Embedding.
    pub embedding: f64,
    /// Histogram (both passes).
    pub histogram: f64,
}

/// Everything computed for one mesh.
pub struct Computed {
    /// Vertex count after clean-up.
    pub n_vertices: usize,
    /// Face count after clean-up.
    pub n_faces: usize,
    /// Surface area.
    pub area: f64,
    /// Degenerate triangles skipped by the operators.
    pub degenerate_triangles: usize,
    /// The eigenpairs.
    pub basis: Eigenbasis,
    /// Filter weights of the non-zero modes.
    pub weights: Vec<f64>,
    /// The curve.
    pub curve: Curve,
    /// Per-stage seconds.
    pub timings: Timings,
}

fn timed<T>(slot: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    *slot += t.elapsed().as_secs_f64();
    out
}

/// Loads a mesh file (stage 1) with its timing.
pub fn load(path: &Path, timings: &mut Timings) -> Result<(Mesh, MeshReport), WddError> {
    let _span = tracing::info_span!("mesh", path = %path.display()).entered();
    Ok(timed(&mut timings.mesh, || mesh::load(path))?)
}

/// Operators and eigenpairs of a mesh (stages 2 and 3).
pub fn spectrum(
    mesh: &Mesh,
    cfg: &Config,
    timings: &mut Timings,
) -> Result<(operators::Operators, Eigenbasis), WddError> {
    let ops = timed(&mut timings.operators, || {
        operators::build(mesh, &cfg.operators)
    })?;
    let basis = timed(&mut timings.eigen, || eigen::solve(&ops, &cfg.eigen))?;
    tracing::info!(
        n = mesh.n_vertices(),
        k = basis.eigenvalues.len(),
        restarts = basis.stats.restarts,
        seconds = timings.eigen,
        "eigenpairs"
    );
    Ok((ops, basis))
}

/// Stages 4–6 from an eigenbasis.
pub fn curve_from_basis(
    basis: &Eigenbasis,
    cfg: &Config,
    timings: &mut Timings,
) -> Result<(Vec<f64>, Curve), WddError> {
    let emb = timed(&mut timings.embedding, || {
        embed::embed(basis, &cfg.embedding)
    })?;
    let hist = timed(&mut timings.histogram, || {
        histogram::histogram(&emb, &cfg.histogram)
    })?;
    tracing::info!(
        pairs = hist.stats.n_pairs,
        seconds = timings.histogram,
        "histogram"
    );
    Ok((emb.weights, curve::curve(&hist, cfg.curve.axis)))
}

/// Runs stages 2–6 on a loaded mesh.
pub fn compute(mesh: &Mesh, cfg: &Config, mut timings: Timings) -> Result<Computed, WddError> {
    let (ops, basis) = spectrum(mesh, cfg, &mut timings)?;
    let (weights, curve) = curve_from_basis(&basis, cfg, &mut timings)?;
    Ok(Computed {
        n_vertices: mesh.n_vertices(),
        n_faces: mesh.faces.len(),
        area: ops.area,
        degenerate_triangles: ops.degenerate_triangles,
        basis,
        weights,
        curve,
        timings,
    })
}

/// The curve of a mesh under the default parameters (a one-line library entry point).
pub fn wdd_curve(mesh: &Mesh) -> Result<Curve, WddError> {
    Ok(compute(mesh, &Config::default(), Timings::default())?.curve)
}
