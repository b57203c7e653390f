//! The pipeline: the stages in order, and the layers that run them.
//!
//! - this file: the stage list ([`Stage`]), the error that names the failing stage
//!   ([`WddError`]), and [`compute`], one in-memory mesh through every stage (pure: no files,
//!   no cache, no threads of its own);
//! - [`resolve`]: the resolver, one mesh through the cache, each artifact got or computed
//!   and stored ([`resolve()`]); single-mesh commands use it directly;
//! - [`ingest`]: the runner, a collection through the resolver on stage threads over bounded
//!   channels, the only place that decides parallelism ([`ingest()`]);
//! - [`summary`]: what a run reports, each mesh's [`MeshRecord`] and the [`Summary`].

use crate::config::Config;
use crate::curve::Curve;
use crate::eigen::{self, Eigenbasis};
use crate::embed;
use crate::histogram;
use crate::mesh::{self, Mesh, MeshReport};
use crate::operators;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

pub mod ingest;
pub mod resolve;
pub mod summary;

pub use ingest::{ingest, IngestOptions};
pub use resolve::{
    resolve, resolve_mesh, resolve_mesh_spectrum, resolve_spectrum, shape_artifacts, source_key,
    Keys, Resolved, ShapeArtifacts, Spectrum,
};
pub use summary::{Counts, Failure, MeshRecord, StageCount, Status, Summary};

/// The stages, in pipeline order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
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
    /// What combined descriptors need besides the curve ([`crate::combine::Parts`]).
    Parts,
}

impl Stage {
    /// Every stage in order.
    pub const ALL: [Stage; 7] = [
        Stage::Mesh,
        Stage::Operators,
        Stage::Eigen,
        Stage::Embedding,
        Stage::Histogram,
        Stage::Curve,
        Stage::Parts,
    ];
    /// Lower-case name: the cache folder of the stage's artifact.
    pub fn name(self) -> &'static str {
        use crate::cache::{Artifact, MeshArtifact};
        match self {
            Stage::Mesh => MeshArtifact::STAGE,
            Stage::Operators => operators::Operators::STAGE,
            Stage::Eigen => Eigenbasis::STAGE,
            Stage::Embedding => embed::Embedding::STAGE,
            Stage::Histogram => histogram::PairHistogram::STAGE,
            Stage::Curve => Curve::STAGE,
            Stage::Parts => crate::combine::Parts::STAGE,
        }
    }

    /// The schema version of the stage's artifact.
    pub fn schema(self) -> u32 {
        crate::cache::schema_of(self.name()).expect("every stage has an artifact")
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
    /// The mesh would need more memory than the budget allows; refused before starting.
    #[error(
        "needs about {} for its eigenpairs ({n} vertices, k = {k}), more than the memory budget of {} \
         (pipeline.memory_budget / --memory-budget); raise the budget or lower eigen.k",
        crate::budget::human(*.need), crate::budget::human(*.budget)
    )]
    OverBudget {
        /// Vertices.
        n: usize,
        /// Eigenpairs asked for.
        k: usize,
        /// Estimated peak bytes.
        need: u64,
        /// Budget bytes.
        budget: u64,
    },
    /// A stop was asked for before or during this stage ([`crate::cancel`]).
    #[error("{} stage interrupted", .0.name())]
    Interrupted(Stage),
}

impl WddError {
    /// Whether the stage stopped because a stop was asked for ([`crate::cancel`]), rather
    /// than failed.
    pub fn is_interrupted(&self) -> bool {
        matches!(
            self,
            WddError::Eigen(eigen::EigenError::Lanczos(
                eigen::lanczos::LanczosError::Interrupted
            )) | WddError::Histogram(histogram::HistogramError::Interrupted)
                | WddError::Interrupted(_)
        )
    }

    /// The stage that failed.
    pub fn stage(&self) -> Stage {
        match self {
            WddError::Mesh(_) => Stage::Mesh,
            WddError::Operators(_) => Stage::Operators,
            WddError::Eigen(_) | WddError::OverBudget { .. } => Stage::Eigen,
            WddError::Embedding(_) => Stage::Embedding,
            WddError::Histogram(_) => Stage::Histogram,
            WddError::Interrupted(s) => *s,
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
    /// The build of the exact pair pass that ran (`None` for sampled pairs).
    pub kernel: Option<histogram::Kernel>,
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

/// Refuses a mesh of `n` vertices whose eigen stage would need more than the budget.
pub fn check_budget(n: usize, cfg: &Config) -> Result<(), WddError> {
    let need = crate::budget::eigen_peak(n, &cfg.eigen, cfg.eigen.k);
    match cfg.pipeline.memory_budget.bytes() {
        Some(budget) if need > budget => Err(WddError::OverBudget {
            n,
            k: cfg.eigen.k,
            need,
            budget,
        }),
        _ => Ok(()),
    }
}

/// Operators and eigenpairs of a mesh (stages 2 and 3), after the memory-budget check.
pub fn spectrum(
    mesh: &Mesh,
    cfg: &Config,
    timings: &mut Timings,
) -> Result<(operators::Operators, Eigenbasis), WddError> {
    check_budget(mesh.n_vertices(), cfg)?;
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

/// Runs stages 2–6 on a loaded mesh, keeping nothing: the resolver over no cache. `timings`
/// carries the loading time in.
pub fn compute(mesh: &Mesh, cfg: &Config, timings: Timings) -> Result<Computed, WddError> {
    let mut c = resolve::resolve_mesh(
        mesh,
        MeshReport::default(),
        cfg,
        &crate::cache::Cache::none(),
    )?
    .computed;
    c.timings.mesh += timings.mesh;
    Ok(c)
}

/// The curve of a mesh under the default parameters (a one-line library entry point).
pub fn wdd_curve(mesh: &Mesh) -> Result<Curve, WddError> {
    Ok(compute(mesh, &Config::default(), Timings::default())?.curve)
}
