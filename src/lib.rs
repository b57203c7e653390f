//! # wdd — spectral distance distribution curves for non-rigid shape similarity
//!
//! wdd implements the method of *"3D non-rigid shape similarity measure based on Fréchet
//! distance between spectral distance distribution curve"*, with every choice the paper leaves
//! open pinned down in `docs/spec.md`. Data flows one way, one module per stage:
//!
//! ```text
//! mesh::load ─▶ operators::build ─▶ eigen::solve ─▶ embed::embed ─▶ histogram::histogram ─▶ curve::curve
//!   Mesh          Operators (L, B)    Eigenbasis       Embedding        PairHistogram           Curve
//! ```
//!
//! 1. [`mesh`]: OBJ/OFF/PLY into a validated triangle mesh and a clean-up report.
//! 2. [`operators`]: the PSD cotangent stiffness `L` and lumped mass `B` (or the robust
//!    Laplacian of Sharp & Crane, [`operators::robust`]; point clouds: [`operators::cloud`]).
//! 3. [`eigen`]: the `k` smallest pairs of `L phi = lambda B phi` by certified shift-invert
//!    block Lanczos over a sparse Cholesky factor.
//! 4. [`embed`]: a spectral filter (wave, commute, biharmonic, heat) and the embedding whose
//!    Euclidean distances are the spectral distances.
//! 5. [`histogram`]: all `N(N-1)/2` pair distances binned in tiles (or a DKW-bounded sample).
//! 6. [`curve`]: the 100-point CDF curve `wdd(M)` and the distances between curves (Fréchet).
//!
//! Every stage is a pure function of its input and a parameter struct with a `Default` that
//! matches `docs/spec.md`; [`config::Config`] gathers them (`pipeline.toml`), [`pipeline`]
//! runs them in order, and [`record`] writes the curve files downstream tools read. A collection
//! is compared by [`combine`]: curves of two filters, ShapeDNA and D2 ([`baselines`]), each
//! over its median distance, summed with the weights the selection protocol ([`selection`])
//! picks; [`retrieval`] scores the matrix. Around them, [`cache`]
//! keeps every artifact under a content key (on disk, or in an object store read through a
//! local copy), and [`shard`] and [`run`] split a collection over independent processes (a
//! cluster's array jobs) and merge the records they stored.
//!
//! ```no_run
//! let (mesh, _report) = wdd::mesh::load("cat.off".as_ref())?;
//! let curve = wdd::pipeline::wdd_curve(&mesh)?;
//! # let other = curve.clone();
//! let d = wdd::curve::distance(&curve, &other, wdd::curve::DistanceKind::Frechet, Default::default());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

// Index loops mirror the math (rows, columns, corners); negated comparisons are NaN-aware on
// purpose (`!(x > 0.0)` is true for NaN).
#![allow(clippy::needless_range_loop, clippy::neg_cmp_op_on_partial_ord)]
#![deny(unsafe_op_in_unsafe_fn)]

/// This library's version (the CLI's `wdd --version`, the Python module's `__version__`).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

pub mod array;
pub mod baselines;
pub mod budget;
pub mod cache;
pub mod cancel;
pub mod combine;
pub mod config;
pub mod curve;
pub mod degenerate;
pub mod eigen;
pub mod embed;
pub mod histogram;
pub mod inputs;
pub mod knn;
pub mod mesh;
pub mod operators;
pub mod pipeline;
#[cfg(feature = "plot")]
pub mod plot;
pub mod record;
pub mod retrieval;
pub mod run;
pub mod selection;
pub mod shard;
