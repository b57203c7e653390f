//! Stage 5: the distribution of spectral distances over all vertex pairs (docs/spec.md §5).
//!
//! Exact mode visits every unordered pair `p < q` once, in square tiles of the upper triangle:
//! a tile's squared distances come from the Gram trick `|x_p|^2 + |x_q|^2 - 2 X_I X_J^T` (one
//! faer matmul per tile; where it cancelled, below `1e-3 (|x_p|^2 + |x_q|^2)` as for
//! near-duplicate vertices, the pair is recomputed directly in `f64`, in every build and
//! precision), tiles run in parallel on rayon, and memory is a few tiles per thread,
//! independent of `N^2`. The bins lie on `[min, max]` of all pairs, which are known only at the
//! end, so the pass bins on a provisional bracket `[a, b]` (the extremes of the diagonal tiles
//! and of the points farthest out, against all points) and sets aside, with their distances,
//! the few pairs within a guard band of `1e-8 (b - a)` of a provisional edge. If the pass's own
//! extremes are within a quarter of the guard of `a` and `b`, no pair outside the band can
//! change bin, and the set-aside pairs are binned on the true bracket: the result is that of
//! two passes, at the cost of one. Otherwise (a guess missed) a second pass bins on the true
//! bracket. Moments are accumulated in fixed point, so nothing depends on the order in which
//! threads finish.
//!
//! The pass has four builds with the same counts ([`Kernel`]; `histogram.kernel` picks one,
//! `auto` the fastest the processor has, and one it lacks is refused with the missing
//! feature named): portable Rust (faer's product, then the tile binned column by column), AVX2
//! and AVX-512 (`src/histogram/certified.rs` for f64: a register-blocked `f32` product fused
//! with the binning, a rigorous bound on its error, and the pairs it leaves in doubt
//! recomputed directly in `f64`; for f32 on AVX2 faer's product and the columns binned in
//! AVX2, on AVX-512 a fused kernel, `src/histogram/avx512.rs`, that bins each register block of
//! the product before it leaves the registers, which is also the f64 fallback there), and for
//! `f64` on processors with AMX-BF16 a pass on the tile unit (`src/histogram/amx.rs`, only
//! when asked for: the certified AVX-512 pass is faster): products of a six-part bfloat16
//! split, a rigorous bound on their error, and the pairs it leaves in doubt (under one per
//! cent) recomputed directly in `f64`. The certified builds' counts and extremes are those of
//! `f64` distances; their mean and standard deviation are those of their low-precision
//! distances (AMX within about 1e-11 and 1e-9 of the `f64` ones, AVX2 and AVX-512 5e-9 and
//! 7e-8 on the test clouds).
//!
//! Sampled mode draws `ceil(ln(2/alpha) / (2 eps^2))` pairs uniformly with replacement; by the
//! Dvoretzky–Kiefer–Wolfowitz–Massart inequality the empirical CDF of their distances is then
//! within `eps` of the exact one everywhere, with probability `1 - alpha`.
//!
//! With area weights ([`PairWeights::Area`]) pair `(p, q)` weighs `m_p m_q`, the product of
//! the lumped masses: exact mode adds every pair's weight to its bin (`weighted.rs`: the
//! vertex pass's bracket, then one weighted pass), sampled mode draws pairs by weight, and the
//! DKW bound holds for that distribution.
//!
//! Where each part lives: this file holds the parameters, the result, the builds' dispatch
//! ([`Kernel`]) and the entry point; `exact.rs` the pass (tiles, bracket, certificate, the
//! shared arithmetic), `probe.rs` the bracket's probes, `weighted.rs` the exact pass with area
//! weights, `sampled.rs` sampled mode; the builds
//! of the binning in `portable.rs`, `avx2.rs`, `certified.rs` (f64 on AVX2 and AVX-512),
//! `avx512.rs` and `amx.rs`; `tests.rs` checks them against each other and against the direct
//! pairs.

use crate::embed::Embedding;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[cfg(target_arch = "x86_64")]
mod amx;
#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
mod certified;
mod exact;
mod portable;
mod probe;
mod sampled;
#[cfg(test)]
mod tests;
mod weighted;
#[cfg(target_arch = "x86_64")]
use amx::Scratch as AmxScratch;
#[cfg(target_arch = "x86_64")]
use avx2::*;
#[cfg(target_arch = "x86_64")]
use avx512::Scratch;
use exact::*;
use portable::*;
use probe::{closest_pairs_probe, farthest_pair_d2};
use sampled::sampled;
pub use sampled::{sample_distances, sample_weighted_distances};
/// Buffers of the fused pass (none off x86-64).
#[cfg(not(target_arch = "x86_64"))]
struct Scratch<T>(std::marker::PhantomData<T>);
#[cfg(not(target_arch = "x86_64"))]
impl<T> Default for Scratch<T> {
    fn default() -> Self {
        Scratch(std::marker::PhantomData)
    }
}
/// Buffers of the AMX pass (none off x86-64).
#[cfg(not(target_arch = "x86_64"))]
#[derive(Default)]
struct AmxScratch;

/// Exact (all pairs) or sampled pairs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "mode")]
pub enum PairMode {
    /// Every unordered pair.
    Exact,
    /// Pairs drawn uniformly with replacement, enough for the DKW bound `eps` at `1 - alpha`.
    Sampled {
        /// Sup-norm bound on the CDF error.
        eps: f64,
        /// Probability that the bound fails.
        alpha: f64,
        /// Seed of the pair sampler.
        seed: u64,
        /// What the bins span (always written, so that sampled keys and parameter hashes of
        /// the versions before it, which spanned the sample only, differ from today's).
        #[serde(default)]
        range: SampleRange,
    },
}

/// What the bins of a sampled histogram span.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleRange {
    /// The sample's extremes widened by the exact pass's probes, which look at all pairs near
    /// the likely extremes (a sample rarely holds the farthest pair).
    #[default]
    Probes,
    /// The sample's own extremes: what wdd did before 2026-12-18 (reproduces its records).
    Sample,
}

/// What each pair of vertices weighs in the distribution.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PairWeights {
    /// Every vertex pair counts once: the distribution over vertex pairs (the paper's). It
    /// depends on how the vertices sample the surface: a finely triangulated part, or a
    /// denser scan, counts more.
    #[default]
    Vertex,
    /// Pair `(p, q)` weighs `m_p m_q`, the product of the lumped masses: each vertex stands
    /// for its share of the surface, so the distribution is that of pairs of surface points,
    /// the same for any sampling of one surface (a mesh and a point cloud of it, two
    /// resolutions).
    Area,
}

crate::config::named_enum!(PairWeights, "pair weights", { Vertex => "vertex", Area => "area" });

impl PairWeights {
    /// Whether this is the default, [`PairWeights::Vertex`].
    pub fn is_vertex(&self) -> bool {
        *self == PairWeights::Vertex
    }
}

/// Arithmetic of the exact pass's Gram products and distances.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// Double precision (the reference).
    #[default]
    F64,
    /// Single precision: every `F_i` within 1e-4 of f64 on the benchmark meshes; faster
    /// than f64 only on the builds whose f64 pass has no certificate (docs/benchmarks.md).
    F32,
}

crate::config::named_enum!(Precision, "precision", { F64 => "f64", F32 => "f32" });

impl Precision {
    /// Whether this is the default, double precision.
    pub fn is_f64(&self) -> bool {
        *self == Precision::F64
    }
}

/// Parameters of the histogram stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HistogramParams {
    /// Number of equal bins `I` (the curve has `I + 1` points).
    pub bins: usize,
    /// Exact or sampled.
    pub pairs: PairMode,
    /// Tile edge (rows) of the exact pass.
    pub tile: usize,
    /// Arithmetic of the exact pass (left out when f64, so that parameter hashes of earlier
    /// versions stay valid).
    #[serde(skip_serializing_if = "Precision::is_f64")]
    pub precision: Precision,
    /// Build of the exact pass (speed only: every build gives the same counts, so it is in
    /// no cache key or parameter hash; left out when `auto`).
    #[serde(skip_serializing_if = "KernelChoice::is_auto")]
    pub kernel: KernelChoice,
    /// What each pair weighs (left out when `vertex`, the default, so that earlier keys stay
    /// valid).
    #[serde(skip_serializing_if = "PairWeights::is_vertex")]
    pub weights: PairWeights,
}

impl Default for HistogramParams {
    fn default() -> Self {
        HistogramParams {
            bins: 99,
            pairs: PairMode::Exact,
            tile: 512,
            precision: Precision::F64,
            kernel: KernelChoice::Auto,
            weights: PairWeights::Vertex,
        }
    }
}

impl HistogramParams {
    /// Parameters that change the result (the tile size does not; f64, the default, is left
    /// out so that its keys are those of earlier versions).
    pub fn effective(&self) -> serde_json::Value {
        let mut v = serde_json::json!({"bins": self.bins, "pairs": self.pairs});
        // The exact area-weighted pass is f64 whatever `precision` says.
        if self.precision == Precision::F32
            && self.pairs == PairMode::Exact
            && self.weights == PairWeights::Vertex
        {
            v["precision"] = serde_json::json!("f32");
        }
        if self.weights == PairWeights::Area {
            v["weights"] = serde_json::json!("area");
        }
        v
    }
}

/// Pairs needed for the DKW–Massart bound: `ceil(ln(2 / alpha) / (2 eps^2))`.
pub fn dkw_pairs(eps: f64, alpha: f64) -> u64 {
    ((2.0 / alpha).ln() / (2.0 * eps * eps)).ceil() as u64
}

/// Moments and extremes of the pair distances.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DistanceStats {
    /// Pairs counted.
    pub n_pairs: u64,
    /// Smallest distance.
    pub min: f64,
    /// Largest distance.
    pub max: f64,
    /// Mean distance.
    pub mean: f64,
    /// Standard deviation (population).
    pub std: f64,
}

impl DistanceStats {
    /// Stats of a curve read from a file that does not carry them (all NaN, no pairs).
    pub fn unknown() -> Self {
        DistanceStats {
            n_pairs: 0,
            min: f64::NAN,
            max: f64::NAN,
            mean: f64::NAN,
            std: f64::NAN,
        }
    }
}

/// How a sampled histogram was drawn and what it guarantees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SampleBound {
    /// `sup |F_n - F| <= eps` ...
    pub eps: f64,
    /// ... with probability `1 - alpha`.
    pub alpha: f64,
    /// Seed used.
    pub seed: u64,
}

/// Distances binned on `[min, max]`: `counts[c]` pairs have `ceil((d - min) / delta) = c`, so
/// the CDF at edge `i` is `sum(counts[..=i]) / sum(counts)` (`sum(counts)` is `n_pairs`, except
/// for exact area weights, whose counts are the weights of the bin's pairs in fixed-point units,
/// `weighted.rs`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairHistogram {
    /// `bins + 1` counts.
    pub counts: Vec<u64>,
    /// Extremes and moments.
    pub stats: DistanceStats,
    /// Present for sampled histograms.
    pub sample: Option<SampleBound>,
    /// The build of the exact pass that computed the counts in this process (not stored in
    /// the cache: `None` for a histogram read back from it, and for sampled ones).
    #[serde(skip)]
    pub kernel: Option<Kernel>,
}

impl PairHistogram {
    /// Number of bins `I`.
    pub fn bins(&self) -> usize {
        self.counts.len() - 1
    }
    /// `F_i`, the fraction of pairs (of their weight) with `d <= min + i delta`, for
    /// `i = 0..=I`.
    pub fn cdf(&self) -> Vec<f64> {
        let total = self.counts.iter().sum::<u64>() as f64;
        let mut acc = 0u64;
        self.counts
            .iter()
            .map(|c| {
                acc += c;
                acc as f64 / total
            })
            .collect()
    }
}

/// Why a histogram could not be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum HistogramError {
    /// Fewer than two vertices.
    #[error("need at least two vertices for a pair, got {0}")]
    TooFewVertices(usize),
    /// A stop was asked for ([`crate::cancel`]).
    #[error("interrupted")]
    Interrupted,
    /// `bins`, `eps` or `alpha` out of range.
    #[error("invalid histogram parameter: {0}")]
    BadParameter(String),
    /// A distance was NaN or infinite.
    #[error("non-finite spectral distance (embedding has NaN/Inf)")]
    NonFinite,
    /// The requested build executes an instruction this processor lacks.
    #[error("the {kernel} histogram kernel needs {feature}, which this processor lacks (histogram.kernel = \"auto\" picks the fastest it has)")]
    KernelUnavailable {
        /// The build asked for.
        kernel: &'static str,
        /// The first feature it needs that is missing.
        feature: &'static str,
    },
}

/// Computes the pair histogram of an embedding, every vertex pair counting once
/// ([`PairWeights::Vertex`]; [`histogram_with_mass`] takes the masses area weights need).
pub fn histogram(
    emb: &Embedding,
    params: &HistogramParams,
) -> Result<PairHistogram, HistogramError> {
    if params.weights == PairWeights::Area {
        return Err(HistogramError::BadParameter(
            "area pair weights need the vertex masses (histogram_with_mass)".into(),
        ));
    }
    histogram_with_mass(emb, &[], params)
}

/// The most bins a histogram may have (the kernels truncate bin positions to `i32`).
pub const MAX_BINS: usize = 100_000;

/// Computes the pair histogram of an embedding whose vertices have lumped masses `mass` (read
/// only when `params.weights` is [`PairWeights::Area`]).
pub fn histogram_with_mass(
    emb: &Embedding,
    mass: &[f64],
    params: &HistogramParams,
) -> Result<PairHistogram, HistogramError> {
    if emb.n < 2 {
        return Err(HistogramError::TooFewVertices(emb.n));
    }
    if !(1..=MAX_BINS).contains(&params.bins) {
        return Err(HistogramError::BadParameter(format!(
            "bins must be in 1..={MAX_BINS} (got {})",
            params.bins
        )));
    }
    match &params.pairs {
        PairMode::Exact if params.weights == PairWeights::Area => {
            // Refuses a build this processor lacks, as for vertex weights; the pass itself
            // runs the portable build (`weighted.rs`).
            params.kernel.resolve()?;
            weighted::exact_area(emb, mass, params)
        }
        PairMode::Exact => {
            let kernel = params.kernel.resolve()?;
            exact(emb, params, true, kernel).map(|(h, _)| h)
        }
        PairMode::Sampled {
            eps,
            alpha,
            seed,
            range,
        } => {
            if !(*eps > 0.0 && *eps < 1.0 && *alpha > 0.0 && *alpha < 1.0) {
                return Err(HistogramError::BadParameter(format!(
                    "sampled mode needs 0 < eps < 1 and 0 < alpha < 1 (eps = {eps}, alpha = {alpha})"
                )));
            }
            let mass = (params.weights == PairWeights::Area).then_some(mass);
            sampled(emb, mass, params.bins, *eps, *alpha, *seed, *range)
        }
    }
}

/// A build of the exact pass. Every build gives the same counts and extremes; they differ in
/// speed and in the instructions they execute.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kernel {
    /// Plain Rust, pair by pair or in chunks the compiler may vectorise (every processor).
    Portable,
    /// x86-64 AVX2 and FMA: for `f64` a certified `f32` product fused with the binning
    /// (`certified.rs`); for `f32` faer's product, then the tile binned column by column.
    Avx2,
    /// x86-64 AVX-512 F/DQ/VL: for `f64` the certified `f32` product of the AVX2 build in
    /// sixteen lanes (`certified.rs`), with the product and the binning fused in `f64` as its
    /// fallback; for `f32` that fused pass in single precision.
    Avx512,
    /// x86-64 AMX-BF16 (with AVX-512): double precision from bf16 products on the tile unit,
    /// with a certificate (the counts and extremes of `f64` distances). Single-precision
    /// passes run the AVX-512 build.
    Amx,
}

/// Which build the exact pass runs: the fastest this processor has, or one named. Not part of
/// any cache key or parameter hash (every build gives the same counts).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KernelChoice {
    /// The fastest build this processor runs.
    #[default]
    Auto,
    /// [`Kernel::Portable`].
    Portable,
    /// [`Kernel::Avx2`].
    Avx2,
    /// [`Kernel::Avx512`].
    Avx512,
    /// [`Kernel::Amx`].
    Amx,
}

impl KernelChoice {
    /// Whether this is `auto`.
    pub fn is_auto(&self) -> bool {
        *self == KernelChoice::Auto
    }

    /// The build this choice runs on this processor, or why it cannot run here.
    pub fn resolve(self) -> Result<Kernel, HistogramError> {
        let k = match self {
            KernelChoice::Auto => return Ok(Kernel::best()),
            KernelChoice::Portable => Kernel::Portable,
            KernelChoice::Avx2 => Kernel::Avx2,
            KernelChoice::Avx512 => Kernel::Avx512,
            KernelChoice::Amx => Kernel::Amx,
        };
        k.check().map(|()| k)
    }
}

crate::config::named_enum!(KernelChoice, "kernel", {
    Auto => "auto",
    Portable => "portable",
    Avx2 => "avx2",
    Avx512 => "avx512",
    Amx => "amx",
});

impl Kernel {
    /// Every build, slowest first.
    pub const ALL: [Kernel; 4] = [Kernel::Portable, Kernel::Avx2, Kernel::Avx512, Kernel::Amx];

    /// Its name in `pipeline.toml` and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
            Kernel::Amx => "amx",
        }
    }

    /// The fastest build this processor runs. Not the AMX one: on the one AMX processor
    /// measured (docs/benchmarks.md) the certified AVX-512 pass was 4-19 % faster at 51.2k
    /// vertices, with a third less peak memory; `amx` stays available when asked for.
    pub fn best() -> Kernel {
        [Kernel::Avx512, Kernel::Avx2]
            .into_iter()
            .find(|k| k.available())
            .unwrap_or(Kernel::Portable)
    }

    /// `Ok` when this processor has every feature this build executes, otherwise the
    /// error naming the first one it lacks.
    pub fn check(self) -> Result<(), HistogramError> {
        match self.missing() {
            None => Ok(()),
            Some(feature) => Err(HistogramError::KernelUnavailable {
                kernel: self.name(),
                feature,
            }),
        }
    }

    /// The first feature this build needs that this processor (or its operating system) lacks.
    fn missing(self) -> Option<&'static str> {
        #[cfg(target_arch = "x86_64")]
        {
            let has = |f: &'static str, ok: bool| (!ok).then_some(f);
            let avx2 = || {
                has("AVX2", std::arch::is_x86_feature_detected!("avx2"))
                    .or_else(|| has("FMA", std::arch::is_x86_feature_detected!("fma")))
            };
            let avx512 = || {
                avx2()
                    .or_else(|| has("AVX-512F", std::arch::is_x86_feature_detected!("avx512f")))
                    .or_else(|| has("AVX-512DQ", std::arch::is_x86_feature_detected!("avx512dq")))
                    .or_else(|| has("AVX-512VL", std::arch::is_x86_feature_detected!("avx512vl")))
            };
            match self {
                Kernel::Portable => None,
                Kernel::Avx2 => avx2(),
                Kernel::Avx512 => avx512(),
                Kernel::Amx => avx512().or_else(|| {
                    has(
                        "AMX-BF16 (with the tile state enabled by the kernel)",
                        amx::available(),
                    )
                }),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        match self {
            Kernel::Portable => None,
            _ => Some("an x86-64 processor"),
        }
    }

    /// Whether this processor has every feature this build executes.
    pub fn available(self) -> bool {
        self.missing().is_none()
    }
}

/// The histogram from counts and fixed-point moments of `d * scale`.
#[allow(clippy::too_many_arguments)]
fn finish(
    counts: Vec<u64>,
    sum: u128,
    sum_sq: u128,
    scale: f64,
    n_pairs: u64,
    min: f64,
    max: f64,
    sample: Option<SampleBound>,
) -> PairHistogram {
    let np = n_pairs as f64;
    let mean_u = sum as f64 / FIXED / np;
    let var_u = (sum_sq as f64 / FIXED / np - mean_u * mean_u).max(0.0);
    PairHistogram {
        counts,
        stats: DistanceStats {
            n_pairs,
            min,
            max,
            mean: if scale > 0.0 { mean_u / scale } else { 0.0 },
            std: if scale > 0.0 {
                var_u.sqrt() / scale
            } else {
                0.0
            },
        },
        sample,
        kernel: None,
    }
}

/// All pair distances of an embedding, directly (`O(N^2)` memory; for tests on small meshes).
pub fn all_distances(emb: &Embedding) -> Vec<f64> {
    let mut out = Vec::with_capacity(emb.n * (emb.n - 1) / 2);
    for p in 0..emb.n {
        for q in p + 1..emb.n {
            out.push(
                emb.row(p)
                    .iter()
                    .zip(emb.row(q))
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    .sqrt(),
            );
        }
    }
    out
}
