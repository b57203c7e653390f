//! Stage 5: the distribution of spectral distances over all vertex pairs (SPEC §5).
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
//! (`src/histogram/certified.rs` for f64: faer's product in `f32`, a rigorous bound on its
//! error, and the pairs it leaves in doubt recomputed directly in `f64`; for f32 the columns
//! binned in AVX2), on AVX-512 processors a fused kernel (`src/histogram/avx512.rs`) that bins
//! each register block of the product before it leaves the registers, and for `f64` on
//! processors with AMX-BF16 a pass on the tile unit (`src/histogram/amx.rs`): products of a
//! six-part bfloat16 split, a rigorous bound on their error, and the pairs it leaves in doubt
//! (under one per cent) recomputed directly in `f64`. The certified builds' counts and
//! extremes are those of `f64` distances; their mean and standard deviation are those of
//! their low-precision products summed in `f64` (within about 1e-8).
//!
//! Sampled mode draws `ceil(ln(2/alpha) / (2 eps^2))` pairs uniformly with replacement; by the
//! Dvoretzky–Kiefer–Wolfowitz–Massart inequality the empirical CDF of their distances is then
//! within `eps` of the exact one everywhere, with probability `1 - alpha`.

use crate::embed::Embedding;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

#[cfg(target_arch = "x86_64")]
mod amx;
#[cfg(target_arch = "x86_64")]
mod avx512;
#[cfg(target_arch = "x86_64")]
mod certified;
mod probe;
mod sampled;
#[cfg(target_arch = "x86_64")]
use amx::Scratch as AmxScratch;
#[cfg(target_arch = "x86_64")]
use avx512::Scratch;
use probe::{closest_pairs_probe, farthest_pairs_probe};
pub use sampled::sample_distances;
use sampled::sampled;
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
    },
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
}

impl Default for HistogramParams {
    fn default() -> Self {
        HistogramParams {
            bins: 99,
            pairs: PairMode::Exact,
            tile: 512,
            precision: Precision::F64,
            kernel: KernelChoice::Auto,
        }
    }
}

impl HistogramParams {
    /// Parameters that change the result (the tile size does not; f64, the default, is left
    /// out so that its keys are those of earlier versions).
    pub fn effective(&self) -> serde_json::Value {
        let mut v = serde_json::json!({"bins": self.bins, "pairs": self.pairs});
        if self.precision == Precision::F32 && self.pairs == PairMode::Exact {
            v["precision"] = serde_json::json!("f32");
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
/// the CDF at edge `i` is `sum(counts[..=i]) / n_pairs`.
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
    /// `F_i`, the fraction of pairs with `d <= min + i delta`, for `i = 0..=I`.
    pub fn cdf(&self) -> Vec<f64> {
        let total = self.stats.n_pairs as f64;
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

/// Fixed-point scale of the moment accumulators.
const FIXED: f64 = (1u64 << 40) as f64;

/// Distances set aside (in all) before giving up on the one-pass result.
const SIDE_CAP: usize = 1 << 24;

#[derive(Clone)]
struct Acc {
    counts: Vec<u64>,
    sum: u128,
    sum_sq: u128,
    min2: f64,
    max2: f64,
    /// Distances within the guard band of a provisional edge (not in `counts`).
    side: Vec<f64>,
    /// `side` reached [`SIDE_CAP`]: the one-pass result is void.
    side_full: bool,
}

impl Acc {
    fn new(bins: usize) -> Self {
        Acc {
            counts: vec![0; bins + 1],
            sum: 0,
            sum_sq: 0,
            min2: f64::INFINITY,
            max2: f64::NEG_INFINITY,
            side: Vec::new(),
            side_full: false,
        }
    }
    fn merge(mut self, mut o: Acc) -> Acc {
        self.counts
            .iter_mut()
            .zip(&o.counts)
            .for_each(|(a, b)| *a += b);
        self.sum += o.sum;
        self.sum_sq += o.sum_sq;
        // NaN-propagating: a NaN distance anywhere must reach the finiteness check.
        let nan = self.min2.is_nan() || o.min2.is_nan();
        self.min2 = if nan { f64::NAN } else { self.min2.min(o.min2) };
        let nan = self.max2.is_nan() || o.max2.is_nan();
        self.max2 = if nan { f64::NAN } else { self.max2.max(o.max2) };
        self.side_full |= o.side_full || self.side.len() + o.side.len() > SIDE_CAP;
        if !self.side_full {
            self.side.append(&mut o.side);
        }
        self
    }
}

/// Equal bins on `[min, max]`.
#[derive(Clone, Copy)]
struct Binning {
    min: f64,
    inv_delta: f64,
    bins: usize,
}

/// What a binning pass does with each pair: bin it, or set it aside when it lies within
/// `guard` bins of an edge; moments are scaled by `scale`.
#[derive(Clone, Copy)]
struct Pass {
    bin: Binning,
    guard: f64,
    scale: f64,
}

impl Binning {
    fn new(min: f64, max: f64, bins: usize) -> Self {
        Binning {
            min,
            inv_delta: if max > min {
                bins as f64 / (max - min)
            } else {
                0.0
            },
            bins,
        }
    }

    /// Bin of distance `d`: `ceil((d - min) / delta)` clamped to `[0, bins]` (NaN gives 0).
    #[inline(always)]
    fn index(&self, d: f64) -> usize {
        ((d - self.min) * self.inv_delta)
            .ceil()
            .clamp(0.0, self.bins as f64) as usize
    }
}

/// `ceil(t)` clamped to `[0, top]` (`top` a whole number; NaN gives 0), by truncation: on a
/// processor without SSE4.1 `f64::ceil` is a library call per pair, which made the portable
/// build 6x slower than the AVX2 one.
#[inline(always)]
fn ceil_bin(t: f64, top: f64) -> usize {
    // `bins` is at most 100000 (config), so `i32` holds every bin; its conversion is one
    // instruction (and a vector one), where `usize`'s is a branchy sequence.
    let c = t.clamp(0.0, top);
    let i = c as i32;
    (i + ((i as f64) < c) as i32) as usize
}

/// [`ceil_bin`] in single precision.
#[inline(always)]
fn ceil_bin32(t: f32, top: f32) -> usize {
    let c = t.clamp(0.0, top);
    let i = c as i32;
    (i + ((i as f32) < c) as i32) as usize
}

/// `|t - round(t)|`, the distance to the nearest whole number, exactly (`t - trunc(t)` and
/// `1 - f` for `f >= 1/2` are exact), without a rounding instruction (see [`ceil_bin`]).
#[inline(always)]
fn edge_distance(t: f64) -> f64 {
    let a = t.abs();
    // Far beyond any bin (and NaN) the distance stays large (NaN).
    let f = a - (a.min(1e9) as i32) as f64;
    f.min(1.0 - f).abs()
}

/// [`edge_distance`] in single precision.
#[inline(always)]
fn edge_distance32(t: f32) -> f32 {
    let a = t.abs();
    let f = a - (a.min(1e7) as i32) as f32;
    f.min(1.0 - f).abs()
}

/// Computes the pair histogram of an embedding.
pub fn histogram(
    emb: &Embedding,
    params: &HistogramParams,
) -> Result<PairHistogram, HistogramError> {
    if emb.n < 2 {
        return Err(HistogramError::TooFewVertices(emb.n));
    }
    if params.bins == 0 {
        return Err(HistogramError::BadParameter(
            "bins must be at least 1".into(),
        ));
    }
    match &params.pairs {
        PairMode::Exact => {
            let kernel = params.kernel.resolve()?;
            exact(emb, params, true, kernel).map(|(h, _)| h)
        }
        PairMode::Sampled { eps, alpha, seed } => {
            if !(*eps > 0.0 && *eps < 1.0 && *alpha > 0.0 && *alpha < 1.0) {
                return Err(HistogramError::BadParameter(format!(
                    "sampled mode needs 0 < eps < 1 and 0 < alpha < 1 (eps = {eps}, alpha = {alpha})"
                )));
            }
            sampled(emb, params.bins, *eps, *alpha, *seed)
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
    /// x86-64 AVX2 and FMA: faer's product, then the tile binned column by column.
    Avx2,
    /// x86-64 AVX-512 F/DQ/VL: the product and the binning fused, a tile per call.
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

impl std::str::FromStr for KernelChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        serde_json::from_value(serde_json::Value::String(s.to_string()))
            .map_err(|_| format!("unknown kernel {s:?} (auto, portable, avx2, avx512, amx)"))
    }
}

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

    /// The fastest build this processor runs.
    pub fn best() -> Kernel {
        [Kernel::Amx, Kernel::Avx512, Kernel::Avx2]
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

/// The exact histogram, and whether one pass sufficed (`one_pass = false` forces two).
fn exact(
    emb: &Embedding,
    params: &HistogramParams,
    one_pass: bool,
    kernel: Kernel,
) -> Result<(PairHistogram, bool), HistogramError> {
    // The one gate every pass goes through: no build runs on a processor that lacks one of
    // its instructions (the builds below only fall back to ones whose features these imply).
    kernel.check()?;
    match params.precision {
        Precision::F64 => exact_in::<f64>(emb, &emb.data, params, one_pass, kernel),
        Precision::F32 => {
            let data: Vec<f32> = emb.data.iter().map(|&v| v as f32).collect();
            exact_in::<f32>(emb, &data, params, one_pass, kernel)
        }
    }
}

fn exact_in<T: Real>(
    emb: &Embedding,
    data: &[T],
    params: &HistogramParams,
    one_pass: bool,
    kernel: Kernel,
) -> Result<(PairHistogram, bool), HistogramError> {
    let n = emb.n;
    let x = MatRef::from_row_major_slice(data, n, emb.dim);
    let norms: Vec<T> = (0..n)
        .map(|p| T::of(emb.row(p).iter().map(|v| v * v).sum()))
        .collect();
    // A NaN or infinite coordinate makes its squared norm non-finite; with finite norms no
    // Gram distance is NaN (an overflow to infinity shows in the extremes).
    if !norms.iter().all(|v| v.wide().is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    // Tiles start on multiples of 16 rows (the fused kernels' panels).
    let t = params.tile.max(16).next_multiple_of(16);
    let nt = n.div_ceil(t);
    // The fused kernels need at least one coordinate. The AMX pass serves double precision:
    // in single precision the AVX-512 pass is as fast, and its moments are those of `f32`.
    let kernel = match kernel {
        Kernel::Avx512 | Kernel::Amx if emb.dim == 0 => Kernel::Avx2,
        Kernel::Amx if std::any::TypeId::of::<T>() != std::any::TypeId::of::<f64>() => {
            Kernel::Avx512
        }
        k => k,
    };
    #[cfg(target_arch = "x86_64")]
    let packed = if matches!(kernel, Kernel::Avx512 | Kernel::Amx) {
        avx512::pack(data, emb.dim)
    } else {
        Vec::new()
    };
    #[cfg(target_arch = "x86_64")]
    let tiles_bf16 = (kernel == Kernel::Amx)
        .then(|| amx::Packed::new(&emb.data, emb.dim, norms.iter().map(|v| v.wide()).collect()));
    // The AVX2 build of the f64 pass: f32 products with a certificate.
    #[cfg(target_arch = "x86_64")]
    let operands32 =
        if kernel == Kernel::Avx2 && std::any::TypeId::of::<T>() == std::any::TypeId::of::<f64>() {
            let wide: Vec<f64> = norms.iter().map(|v| v.wide()).collect();
            certified::Single::new(&emb.data, emb.dim, &wide)
        } else {
            None
        };
    #[cfg(target_arch = "x86_64")]
    let x32 = operands32
        .as_ref()
        .map(|s| MatRef::from_row_major_slice(&s.data, n, emb.dim));
    let block = |i0: usize, j0: usize| Block {
        i0,
        ni: t.min(n - i0),
        j0,
        nj: t.min(n - j0),
    };
    let tiles: Vec<Block> = (0..nt)
        .flat_map(|i| (i..nt).map(move |j| (i, j)))
        .map(|(i, j)| block(i * t, j * t))
        .collect();
    // Every pair of the diagonal tiles, and of diagonal tiles shifted by half a tile (pairs
    // across tile borders): the closest pairs are mostly among vertices close in mesh order.
    let near: Vec<Block> = (0..nt)
        .map(|i| block(i * t, i * t))
        .chain((0..nt).filter_map(|i| {
            // On a multiple of 16 rows, as the fused kernels' panels need.
            let at = i * t + (t / 2).next_multiple_of(16);
            (at + 1 < n && nt > 1).then(|| block(at, at))
        }))
        .collect();
    let bins = params.bins;
    #[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
    // `certify`: the f64 AVX2 pass runs on f32 products with a certificate.
    let run = |tiles: &[Block],
               pass: Option<Pass>,
               kernel: Kernel,
               th: Thresholds,
               certify: bool|
     -> Acc {
        tiles
            .par_iter()
            .fold(
                || {
                    let scratch = (
                        Scratch::<T>::default(),
                        AmxScratch::default(),
                        None::<Mat<f32>>,
                        Vec::<u64>::new(),
                    );
                    (Acc::new(bins), None::<Mat<T>>, scratch)
                },
                |(mut acc, mut g, mut scratch), b| {
                    let ex = Exact {
                        data: &emb.data,
                        dim: emb.dim,
                        i0: b.i0,
                        j0: b.j0,
                    };
                    #[cfg(target_arch = "x86_64")]
                    if let (Kernel::Amx, Some(p), Some(pk)) = (kernel, pass, &tiles_bf16) {
                        // SAFETY: `Kernel::Amx` is only chosen where `amx::available()`, and
                        // `pk` packs this embedding.
                        unsafe {
                            amx::tile(&mut acc, &ex, pk, b, b.i0 == b.j0, p, th, &mut scratch.1)
                        };
                        return (acc, g, scratch);
                    }
                    #[cfg(target_arch = "x86_64")]
                    if let (Kernel::Avx2, true, Some(p), Some(sg), Some(x32)) =
                        (kernel, certify, pass, &operands32, x32)
                    {
                        let gm = scratch.2.get_or_insert_with(|| Mat::<f32>::zeros(t, t));
                        let mut gv = gm.as_mut().submatrix_mut(0, 0, b.ni, b.nj);
                        matmul(
                            gv.as_mut(),
                            Accum::Replace,
                            x32.subrows(b.i0, b.ni),
                            x32.subrows(b.j0, b.nj).transpose(),
                            1.0f32,
                            Par::Seq,
                        );
                        // SAFETY: `Kernel::Avx2` passed `check()`; `sg` is this embedding.
                        unsafe {
                            certified::tile(
                                &mut acc,
                                &ex,
                                sg,
                                gv.as_ref(),
                                b,
                                b.i0 == b.j0,
                                p,
                                th,
                                &mut scratch.3,
                            )
                        };
                        return (acc, g, scratch);
                    }
                    #[cfg(target_arch = "x86_64")]
                    if let (Kernel::Avx512 | Kernel::Amx, Some(p)) = (kernel, pass) {
                        // SAFETY: both are only chosen where `avx512::available()`.
                        unsafe {
                            T::fused_avx512(&mut acc, &ex, &packed, &norms, b, p, &mut scratch.0)
                        };
                        return (acc, g, scratch);
                    }
                    let gm = g.get_or_insert_with(|| Mat::<T>::zeros(t, t));
                    let mut gv = gm.as_mut().submatrix_mut(0, 0, b.ni, b.nj);
                    matmul(
                        gv.as_mut(),
                        Accum::Replace,
                        x.subrows(b.i0, b.ni),
                        x.subrows(b.j0, b.nj).transpose(),
                        T::of(1.0),
                        Par::Seq,
                    );
                    tile(
                        &mut acc,
                        ex,
                        gv.as_ref(),
                        &norms[b.i0..b.i0 + b.ni],
                        &norms[b.j0..b.j0 + b.nj],
                        b.i0 == b.j0,
                        pass,
                        kernel,
                    );
                    (acc, g, scratch)
                },
            )
            .map(|(acc, _, _)| acc)
            .reduce(|| Acc::new(bins), Acc::merge)
    };
    // The provisional bracket: the near pairs above, and the points farthest out against all.
    // The fused kernels bin as they go; a pass on a throwaway bracket gives the extremes (its
    // counts and sums are dropped).
    let extremes = matches!(kernel, Kernel::Avx512 | Kernel::Amx).then(|| Pass {
        bin: Binning::new(0.0, 1.0, bins),
        guard: 0.0,
        scale: 0.0,
    });
    // The AMX pass takes its extremes from recomputed pairs; the guess is the AVX-512 pass's.
    let guess_kernel = if kernel == Kernel::Amx {
        Kernel::Avx512
    } else {
        kernel
    };
    let guess = run(&near, extremes, guess_kernel, Thresholds::NONE, false);
    let far2 = farthest_pairs_probe(x, &norms);
    let near2 = closest_pairs_probe(data, emb.dim, &norms, &emb.data);
    let (lo2, hi2) = (guess.min2.min(near2), guess.max2.max(far2));
    if !(lo2.is_finite() && hi2.is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    let (a, b) = (lo2.max(0.0).sqrt(), hi2.max(0.0).sqrt());
    let guard = T::GUARD_BINS / bins as f64 * (b - a);
    let scale = if b > 0.0 { 1.0 / b } else { 0.0 };
    let first = Pass {
        bin: Binning::new(a, b, bins),
        guard: if b > a { T::GUARD_BINS } else { 0.0 },
        scale,
    };
    // Pairs that may hold an extreme (for the AMX pass, in f64 only): the provisional ones are
    // real pairs, and their squared distances in the f64 Gram form are within
    // `(dim + 3) u (rp + rq + 2 |x_p| |x_q|)` of the truth (under `8 (dim + 3) u` of the largest
    // squared norm; 1e-13 of them unless they cancelled, and cancelled ones are recomputed),
    // so the closest pair lies below `lo` and the farthest above `hi`.
    let top_norm = norms.iter().fold(0.0f64, |m, v| m.max(v.wide()));
    let cancelled = 4.0 * (emb.dim + 3) as f64 * f64::EPSILON * top_norm;
    let th = Thresholds {
        lo: (lo2.max(0.0) * 1.01 + cancelled) as f32,
        hi: (hi2 * (1.0 - 1e-3)) as f32,
    };
    let mut kernel = kernel;
    #[cfg(target_arch = "x86_64")]
    let mut certify = operands32.is_some();
    #[cfg(not(target_arch = "x86_64"))]
    let mut certify = false;
    let mut acc = run(&tiles, Some(first), kernel, th, certify);
    // The certificate of the AMX and certified AVX2 passes: a recomputed pair at or beyond
    // each threshold (every other pair lies strictly between them).
    if (kernel == Kernel::Amx || certify) && !(acc.min2 <= th.lo as f64 && acc.max2 >= th.hi as f64)
    {
        tracing::debug!(
            min2 = acc.min2,
            max2 = acc.max2,
            lo = th.lo,
            hi = th.hi,
            kernel = kernel.name(),
            "certified pass without an extreme inside its thresholds; plain pass"
        );
        if kernel == Kernel::Amx {
            kernel = Kernel::Avx512;
        }
        certify = false;
        acc = run(&tiles, Some(first), kernel, th, certify);
    }
    if !(acc.min2.is_finite() && acc.max2.is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    let (min, max) = (acc.min2.max(0.0).sqrt(), acc.max2.max(0.0).sqrt());
    let exact_bracket = Binning::new(min, max, bins);
    let held = if b > a {
        (min - a).abs() <= guard / 4.0 && (max - b).abs() <= guard / 4.0
    } else {
        min == a && max == b
    };
    let single = held && !acc.side_full && one_pass;
    let counts = if single {
        let mut counts = acc.counts;
        // The arithmetic of a second pass: single-precision distances (stored negated) against
        // the bracket rounded to single precision, the others in double precision.
        let (min32, inv32, top32) = (
            exact_bracket.min as f32,
            exact_bracket.inv_delta as f32,
            bins as f32,
        );
        for &d in &acc.side {
            let i = if d.is_sign_negative() {
                ((-d as f32 - min32) * inv32).ceil().clamp(0.0, top32) as usize
            } else {
                exact_bracket.index(d)
            };
            counts[i] += 1;
        }
        tracing::debug!(set_aside = acc.side.len(), "pair histogram in one pass");
        counts
    } else {
        tracing::debug!(
            guess_min = a,
            guess_max = b,
            min,
            max,
            "provisional bracket missed; second pass"
        );
        let second = Pass {
            bin: exact_bracket,
            guard: 0.0,
            scale,
        };
        run(&tiles, Some(second), kernel, Thresholds::NONE, certify).counts
    };
    let n_pairs = (n as u64) * (n as u64 - 1) / 2;
    let mut h = finish(counts, acc.sum, acc.sum_sq, scale, n_pairs, min, max, None);
    tracing::debug!(
        kernel = kernel.name(),
        one_pass = single,
        "exact pair histogram"
    );
    h.kernel = Some(kernel);
    Ok((h, single))
}

/// The embedding in double precision and where a tile starts, so that single-precision
/// passes can recompute in `f64` the pairs whose Gram distance cancels (close pairs).
#[derive(Clone, Copy)]
struct Exact<'a> {
    data: &'a [f64],
    dim: usize,
    i0: usize,
    j0: usize,
}

impl Exact<'_> {
    /// `|x_p - x_q|^2`, directly (eight partial sums, so that it vectorises).
    fn d2(&self, p: usize, q: usize) -> f64 {
        let (a, b) = (
            &self.data[p * self.dim..(p + 1) * self.dim],
            &self.data[q * self.dim..(q + 1) * self.dim],
        );
        let mut acc = [0.0f64; 8];
        let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
        let tail: f64 = ca
            .remainder()
            .iter()
            .zip(cb.remainder())
            .map(|(u, v)| (u - v) * (u - v))
            .sum();
        for (u, v) in ca.zip(cb) {
            for l in 0..8 {
                let d = u[l] - v[l];
                acc[l] += d * d;
            }
        }
        ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
    }
}

/// A single-precision Gram distance below this fraction of `|x_p|^2 + |x_q|^2` has lost most
/// of its digits to cancellation and is recomputed in `f64`.
const CLOSE: f32 = 1e-3;

/// Squared distances at or beyond which the AMX pass recomputes a pair in `f64`, because it
/// may be the closest (`<= lo`) or the farthest (`>= hi`); see `src/histogram/amx.rs`.
#[derive(Clone, Copy)]
struct Thresholds {
    lo: f32,
    hi: f32,
}

impl Thresholds {
    /// No pair is recomputed for the extremes (they are known).
    const NONE: Thresholds = Thresholds {
        lo: f32::NEG_INFINITY,
        hi: f32::INFINITY,
    };
}

/// Rows `i0..i0 + ni` against rows `j0..j0 + nj` (upper triangle only when `i0 == j0`).
struct Block {
    i0: usize,
    ni: usize,
    j0: usize,
    nj: usize,
}

/// One tile: squared distances from the Gram block, then extremes (no pass) or bins, in the
/// portable or the AVX2 build (vector sqrt, min/max and rounding instead of a libm `ceil`
/// call per pair).
#[allow(clippy::too_many_arguments)]
fn tile<T: Real>(
    acc: &mut Acc,
    ex: Exact<'_>,
    g: MatRef<'_, T>,
    ni: &[T],
    nj: &[T],
    diagonal: bool,
    pass: Option<Pass>,
    kernel: Kernel,
) {
    #[cfg(target_arch = "x86_64")]
    if kernel != Kernel::Portable {
        // SAFETY: both vector builds are only chosen where AVX2 and FMA were detected.
        unsafe { tile_avx2(acc, ex, g, ni, nj, diagonal, pass) };
        return;
    }
    let _ = kernel;
    tile_body(acc, ex, g, ni, nj, diagonal, pass, false)
}

/// [`tile_body`] compiled for AVX2 and FMA.
///
/// # Safety
/// The processor must have AVX2 and FMA ([`Kernel::Avx2`] passed `check`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_avx2<T: Real>(
    acc: &mut Acc,
    ex: Exact<'_>,
    g: MatRef<'_, T>,
    ni: &[T],
    nj: &[T],
    diagonal: bool,
    pass: Option<Pass>,
) {
    tile_body(acc, ex, g, ni, nj, diagonal, pass, true)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn tile_body<T: Real>(
    acc: &mut Acc,
    ex: Exact<'_>,
    g: MatRef<'_, T>,
    ni: &[T],
    nj: &[T],
    diagonal: bool,
    pass: Option<Pass>,
    simd: bool,
) {
    let (mut lo, mut hi) = (acc.min2, acc.max2);
    let (mut s, mut s2) = (0.0f64, 0.0f64);
    // Four interleaved copies of the counts (lane l of a chunk counts into copy l % 4), so
    // that runs of pairs in one bin do not wait on each other's increments; slot `bins + 1`
    // of each copy takes the pairs set aside.
    let stride = acc.counts.len() + 1;
    let mut lanes = vec![0u64; if pass.is_some() { 4 * stride } else { 0 }];
    for (c, &rq) in nj.iter().enumerate() {
        let rows = if diagonal { c } else { ni.len() };
        let col = &g
            .col(c)
            .try_as_col_major()
            .expect("contiguous tile")
            .as_slice()[..rows];
        let ni = &ni[..rows];
        match pass {
            None => {
                let mut nan = false;
                for (r, (&rp, &gpq)) in ni.iter().zip(col).enumerate() {
                    let d2 = T::d2_checked(rp, rq, gpq, &ex, ex.i0 + r, ex.j0 + c);
                    nan |= d2.is_nan();
                    lo = lo.min(d2);
                    hi = hi.max(d2);
                }
                if nan {
                    (lo, hi) = (f64::NAN, f64::NAN);
                }
            }
            Some(p) => {
                let (ds, ds2) = T::bin_column(
                    acc,
                    &mut lanes,
                    stride,
                    ni,
                    col,
                    rq,
                    p,
                    &mut lo,
                    &mut hi,
                    simd,
                    &ex,
                    ex.j0 + c,
                );
                s += ds;
                s2 += ds2;
            }
        }
    }
    if pass.is_some() {
        for (i, c) in acc.counts.iter_mut().enumerate() {
            *c += (0..4).map(|l| lanes[l * stride + i]).sum::<u64>();
        }
    }
    acc.min2 = lo;
    acc.max2 = hi;
    if let Some(p) = pass {
        // Per-tile sums are deterministic; their fixed-point images add up in any order.
        acc.sum += (s * p.scale * FIXED) as u128;
        acc.sum_sq += (s2 * p.scale * p.scale * FIXED) as u128;
    }
}

/// Bins one column of a tile (pairs `(p, q)` for the rows `p` of `ni`/`col` and one `q`),
/// returning the sums of `d` and `d^2` and updating the extremes of `d^2`. Written as chunks of
/// eight independent lanes so that it vectorises; a chunk with a pair near an edge is redone
/// pair by pair to set those pairs aside. A Gram distance below [`CLOSE`] of `rp + rq` lost
/// its digits to cancellation and is recomputed directly (rows `ex.i0 + k`, column `q`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn bin_column(
    acc: &mut Acc,
    lanes: &mut [u64],
    stride: usize,
    ni: &[f64],
    col: &[f64],
    rq: f64,
    p: Pass,
    lo: &mut f64,
    hi: &mut f64,
    ex: &Exact<'_>,
    q: usize,
) -> (f64, f64) {
    const L: usize = 8;
    let b = p.bin;
    let top = b.bins as f64;
    let skip = (b.bins + 1) as u32;
    let (mut cs, mut cs2) = ([0.0f64; L], [0.0f64; L]);
    let (mut lo8, mut hi8) = ([*lo; L], [*hi; L]);
    let mut idx = [0u32; L];
    let mut dv = [0.0f64; L];
    let near_edge = |d: f64| {
        let t = (d - b.min) * b.inv_delta;
        edge_distance(t) < p.guard
    };
    let mut count = |acc: &mut Acc, idx: &mut [u32], dv: &[f64], near: bool| {
        if near {
            for (i, &d) in idx.iter_mut().zip(dv) {
                if near_edge(d) {
                    if acc.side.len() < SIDE_CAP {
                        acc.side.push(d);
                    } else {
                        acc.side_full = true;
                    }
                    *i = skip;
                }
            }
        }
        for (l, &i) in idx.iter().enumerate() {
            // SAFETY: i <= bins + 1 < stride, and (l % 4) * stride + i < 4 * stride.
            unsafe { *lanes.get_unchecked_mut((l & 3) * stride + i as usize) += 1 };
        }
    };
    let rows = ni.len();
    let full = rows / L * L;
    let mut nan = lo.is_nan() || hi.is_nan();
    for k in (0..full).step_by(L) {
        // Branch-free lanes (so that they vectorise even on SSE2), cancelled pairs fixed up
        // after: the same values as `d2_checked`.
        let mut d2 = [0.0f64; L];
        let mut cancel = false;
        for l in 0..L {
            let sum = ni[k + l] + rq;
            d2[l] = sum - 2.0 * col[k + l];
            cancel |= d2[l] < CLOSE as f64 * sum;
        }
        if cancel {
            for (l, v) in d2.iter_mut().enumerate() {
                if *v < CLOSE as f64 * (ni[k + l] + rq) {
                    *v = ex.d2(ex.i0 + k + l, q);
                }
            }
        }
        let mut near = false;
        for l in 0..L {
            let v = d2[l];
            nan |= v.is_nan();
            // NaN is tracked by `nan`; plain comparisons vectorise where `f64::min` does not.
            lo8[l] = if v < lo8[l] { v } else { lo8[l] };
            hi8[l] = if v > hi8[l] { v } else { hi8[l] };
            let d = (if v > 0.0 { v } else { 0.0 }).sqrt();
            cs[l] += d;
            cs2[l] += d * d;
            let t = (d - b.min) * b.inv_delta;
            near |= edge_distance(t) < p.guard;
            idx[l] = ceil_bin(t, top) as u32;
            dv[l] = d;
        }
        count(acc, &mut idx, &dv, near);
    }
    for k in full..rows {
        let d2 = <f64 as Real>::d2_checked(ni[k], rq, col[k], ex, ex.i0 + k, q);
        nan |= d2.is_nan();
        lo8[0] = lo8[0].min(d2);
        hi8[0] = hi8[0].max(d2);
        let d = d2.max(0.0).sqrt();
        cs[0] += d;
        cs2[0] += d * d;
        let t = (d - b.min) * b.inv_delta;
        let mut i = [ceil_bin(t, top) as u32];
        count(acc, &mut i, &[d], near_edge(d));
    }
    *lo = lo8.iter().fold(*lo, |a, &b| a.min(b));
    *hi = hi8.iter().fold(*hi, |a, &b| a.max(b));
    if nan {
        (*lo, *hi) = (f64::NAN, f64::NAN);
    }
    (cs.iter().sum(), cs2.iter().sum())
}

/// [`bin_column`] in AVX2 intrinsics: four pairs per step, the same arithmetic (the fused
/// `c - 2 g` rounds as the two scalar operations do, `2 g` being exact), so bins and extremes
/// are identical (cancelled pairs recomputed directly too); a NaN anywhere makes the extremes
/// NaN.
///
/// # Safety
/// The processor must have AVX2 and FMA; `lanes` holds four copies of `stride > bins + 1`
/// counts; `ni` and `col` have the same length; rows `ex.i0 + k` and `q` are rows of `ex`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn bin_column_avx2(
    acc: &mut Acc,
    lanes: &mut [u64],
    stride: usize,
    ni: &[f64],
    col: &[f64],
    rq: f64,
    p: Pass,
    lo: &mut f64,
    hi: &mut f64,
    ex: &Exact<'_>,
    q: usize,
) -> (f64, f64) {
    unsafe {
        use std::arch::x86_64::*;
        let b = p.bin;
        let rows = ni.len();
        let full = rows / 4 * 4;
        let (vrq, two, zero) = (_mm256_set1_pd(rq), _mm256_set1_pd(2.0), _mm256_setzero_pd());
        let vclose = _mm256_set1_pd(CLOSE as f64);
        let (vmin, vinv) = (_mm256_set1_pd(b.min), _mm256_set1_pd(b.inv_delta));
        let (vtop, vguard, sign) = (
            _mm256_set1_pd(b.bins as f64),
            _mm256_set1_pd(p.guard),
            _mm256_set1_pd(-0.0),
        );
        let was_nan = lo.is_nan() || hi.is_nan();
        let (mut vlo, mut vhi) = (_mm256_set1_pd(*lo), _mm256_set1_pd(*hi));
        let (mut vs, mut vs2, mut vnan) = (zero, zero, zero);
        let skip = (b.bins + 1) as i32;
        let mut idx = [0i32; 4];
        let mut dv = [0.0f64; 4];
        for k in (0..full).step_by(4) {
            let rp = _mm256_loadu_pd(ni.as_ptr().add(k));
            let g = _mm256_loadu_pd(col.as_ptr().add(k));
            let sum = _mm256_add_pd(rp, vrq);
            let mut d2 = _mm256_fnmadd_pd(two, g, sum);
            let cancel =
                _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(d2, _mm256_mul_pd(vclose, sum)));
            if cancel != 0 {
                let mut v = [0.0f64; 4];
                _mm256_storeu_pd(v.as_mut_ptr(), d2);
                for (l, v) in v.iter_mut().enumerate() {
                    if cancel & (1 << l) != 0 {
                        *v = ex.d2(ex.i0 + k + l, q);
                    }
                }
                d2 = _mm256_loadu_pd(v.as_ptr());
            }
            vnan = _mm256_or_pd(vnan, _mm256_cmp_pd::<_CMP_UNORD_Q>(d2, d2));
            vlo = _mm256_min_pd(vlo, d2);
            vhi = _mm256_max_pd(vhi, d2);
            let d = _mm256_sqrt_pd(_mm256_max_pd(d2, zero));
            vs = _mm256_add_pd(vs, d);
            vs2 = _mm256_add_pd(vs2, _mm256_mul_pd(d, d));
            let t = _mm256_mul_pd(_mm256_sub_pd(d, vmin), vinv);
            let r = _mm256_round_pd::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(t);
            let off = _mm256_andnot_pd(sign, _mm256_sub_pd(t, r));
            let near = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(off, vguard));
            let c = _mm256_min_pd(_mm256_max_pd(_mm256_ceil_pd(t), zero), vtop);
            _mm_storeu_si128(idx.as_mut_ptr() as *mut __m128i, _mm256_cvttpd_epi32(c));
            if near != 0 {
                _mm256_storeu_pd(dv.as_mut_ptr(), d);
                for l in 0..4 {
                    if near & (1 << l) != 0 {
                        if acc.side.len() < SIDE_CAP {
                            acc.side.push(dv[l]);
                        } else {
                            acc.side_full = true;
                        }
                        idx[l] = skip;
                    }
                }
            }
            for (l, &i) in idx.iter().enumerate() {
                // SAFETY: 0 <= i <= bins + 1 < stride.
                *lanes.get_unchecked_mut(l * stride + i as usize) += 1;
            }
        }
        let mut out = [0.0f64; 4];
        _mm256_storeu_pd(out.as_mut_ptr(), vlo);
        let mut l = out.iter().fold(f64::INFINITY, |a, &b| a.min(b));
        _mm256_storeu_pd(out.as_mut_ptr(), vhi);
        let mut h = out.iter().fold(f64::NEG_INFINITY, |a, &b| a.max(b));
        if was_nan || _mm256_movemask_pd(vnan) != 0 {
            (l, h) = (f64::NAN, f64::NAN);
        }
        _mm256_storeu_pd(out.as_mut_ptr(), vs);
        let s: f64 = out.iter().sum();
        _mm256_storeu_pd(out.as_mut_ptr(), vs2);
        let s2: f64 = out.iter().sum();
        *lo = l;
        *hi = h;
        // The last rows % 4 pairs as the portable code does them.
        let tail = Exact {
            i0: ex.i0 + full,
            ..*ex
        };
        let (ni, col) = (&ni[full..], &col[full..]);
        let (rs, rs2) = bin_column(acc, lanes, stride, ni, col, rq, p, lo, hi, &tail, q);
        (s + rs, s2 + rs2)
    }
}

/// The arithmetic of an exact pass: `f64` (the reference) or `f32`.
trait Real: faer::traits::ComplexField + Copy + Default + Send + Sync + 'static {
    /// Guard band around provisional edges, in bins: well above the rounding of `t`.
    const GUARD_BINS: f64;
    /// Rounds an `f64`.
    fn of(v: f64) -> Self;
    /// Widens to `f64`.
    fn wide(self) -> f64;
    /// `rp + rq - 2 g` in this arithmetic, widened.
    fn d2(rp: Self, rq: Self, g: Self) -> f64;
    /// [`Real::d2`] of rows `p` and `q`, recomputed in `f64` where it cancelled.
    fn d2_checked(rp: Self, rq: Self, g: Self, ex: &Exact<'_>, p: usize, q: usize) -> f64;
    /// Bins one column (column `q`) of a tile (see [`bin_column`]).
    #[allow(clippy::too_many_arguments)]
    fn bin_column(
        acc: &mut Acc,
        lanes: &mut [u64],
        stride: usize,
        ni: &[Self],
        col: &[Self],
        rq: Self,
        p: Pass,
        lo: &mut f64,
        hi: &mut f64,
        simd: bool,
        ex: &Exact<'_>,
        q: usize,
    ) -> (f64, f64);
    /// The fused AVX-512 pass over one tile (see [`avx512`]).
    ///
    /// # Safety
    /// The processor must have the features `avx512::available` checks.
    /// # Safety
    /// As [`Real::fused_avx512`]: the processor has the features `avx512::available` checks.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn fused_avx512(
        acc: &mut Acc,
        ex: &Exact<'_>,
        x: &[Self],
        norms: &[Self],
        b: &Block,
        p: Pass,
        s: &mut avx512::Scratch<Self>,
    );
}

impl Real for f64 {
    const GUARD_BINS: f64 = 1e-6;
    fn of(v: f64) -> Self {
        v
    }
    fn wide(self) -> f64 {
        self
    }
    #[inline(always)]
    fn d2(rp: f64, rq: f64, g: f64) -> f64 {
        rp + rq - 2.0 * g
    }
    #[inline(always)]
    fn d2_checked(rp: f64, rq: f64, g: f64, ex: &Exact<'_>, p: usize, q: usize) -> f64 {
        let v = rp + rq - 2.0 * g;
        if v < CLOSE as f64 * (rp + rq) {
            ex.d2(p, q)
        } else {
            v
        }
    }
    #[inline(always)]
    fn bin_column(
        acc: &mut Acc,
        lanes: &mut [u64],
        stride: usize,
        ni: &[f64],
        col: &[f64],
        rq: f64,
        p: Pass,
        lo: &mut f64,
        hi: &mut f64,
        simd: bool,
        ex: &Exact<'_>,
        q: usize,
    ) -> (f64, f64) {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: `simd` is set only by `tile_avx2`, after detecting AVX2 and FMA.
            return unsafe { bin_column_avx2(acc, lanes, stride, ni, col, rq, p, lo, hi, ex, q) };
        }
        let _ = simd;
        bin_column(acc, lanes, stride, ni, col, rq, p, lo, hi, ex, q)
    }
    /// # Safety
    /// As [`Real::fused_avx512`]: the processor has the features `avx512::available` checks.
    #[cfg(target_arch = "x86_64")]
    unsafe fn fused_avx512(
        acc: &mut Acc,
        ex: &Exact<'_>,
        x: &[f64],
        norms: &[f64],
        b: &Block,
        p: Pass,
        s: &mut avx512::Scratch<f64>,
    ) {
        unsafe { avx512::tile_f64(acc, ex, x, ex.dim, norms, b, b.i0 == b.j0, p, s) }
    }
}

impl Real for f32 {
    // t <= bins is accurate to a few f32 ulps (1e-5 bins at t = 99).
    const GUARD_BINS: f64 = 1e-4;
    fn of(v: f64) -> Self {
        v as f32
    }
    fn wide(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn d2(rp: f32, rq: f32, g: f32) -> f64 {
        (rp + rq - 2.0 * g) as f64
    }
    #[inline(always)]
    fn d2_checked(rp: f32, rq: f32, g: f32, ex: &Exact<'_>, p: usize, q: usize) -> f64 {
        let v = rp + rq - 2.0 * g;
        if v < CLOSE * (rp + rq) {
            ex.d2(p, q)
        } else {
            v as f64
        }
    }
    #[inline(always)]
    fn bin_column(
        acc: &mut Acc,
        lanes: &mut [u64],
        stride: usize,
        ni: &[f32],
        col: &[f32],
        rq: f32,
        p: Pass,
        lo: &mut f64,
        hi: &mut f64,
        simd: bool,
        ex: &Exact<'_>,
        q: usize,
    ) -> (f64, f64) {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: `simd` is set only by `tile_avx2`, after detecting AVX2 and FMA.
            return unsafe {
                bin_column_avx2_f32(acc, lanes, stride, ni, col, rq, p, lo, hi, ex, q)
            };
        }
        let _ = simd;
        bin_column_f32(acc, lanes, stride, ni, col, rq, p, lo, hi, ex, ex.i0, q)
    }
    /// # Safety
    /// As [`Real::fused_avx512`]: the processor has the features `avx512::available` checks.
    #[cfg(target_arch = "x86_64")]
    unsafe fn fused_avx512(
        acc: &mut Acc,
        ex: &Exact<'_>,
        x: &[f32],
        norms: &[f32],
        b: &Block,
        p: Pass,
        s: &mut avx512::Scratch<f32>,
    ) {
        unsafe { avx512::tile_f32(acc, ex, x, ex.dim, norms, b, b.i0 == b.j0, p, s) }
    }
}

/// Sets a pair aside (or marks the side buffer full).
#[inline(always)]
fn set_aside(acc: &mut Acc, d: f64) {
    if acc.side.len() < SIDE_CAP {
        acc.side.push(d);
    } else {
        acc.side_full = true;
    }
}

/// Sets aside a pair whose distance was computed in single precision: stored negated (the
/// sign marks it) so that it is binned as a second single-precision pass would bin it.
#[inline(always)]
fn set_aside_f32(acc: &mut Acc, d: f32) {
    set_aside(acc, -(d as f64));
}

/// [`bin_column`] in `f32` arithmetic (distances, bins and guard tests in single precision;
/// sums in double), pair by pair.
#[allow(clippy::too_many_arguments)]
fn bin_column_f32(
    acc: &mut Acc,
    lanes: &mut [u64],
    stride: usize,
    ni: &[f32],
    col: &[f32],
    rq: f32,
    p: Pass,
    lo: &mut f64,
    hi: &mut f64,
    ex: &Exact<'_>,
    p0: usize,
    q: usize,
) -> (f64, f64) {
    let b = p.bin;
    let (min, inv, top, guard) = (
        b.min as f32,
        b.inv_delta as f32,
        b.bins as f32,
        p.guard as f32,
    );
    let (mut s, mut s2) = (0.0f64, 0.0f64);
    let mut nan = lo.is_nan() || hi.is_nan();
    for (k, (&rp, &g)) in ni.iter().zip(col).enumerate() {
        let d2 = rp + rq - 2.0 * g;
        nan |= d2.is_nan();
        if d2 < CLOSE * (rp + rq) {
            // Cancelled: the pair in double precision, binned in double precision.
            let d2 = ex.d2(p0 + k, q);
            nan |= d2.is_nan();
            *lo = lo.min(d2);
            *hi = hi.max(d2);
            let d = d2.max(0.0).sqrt();
            s += d;
            s2 += d * d;
            let t = (d - b.min) * b.inv_delta;
            if edge_distance(t) < p.guard {
                set_aside(acc, d);
                lanes[b.bins + 1] += 1;
            } else {
                lanes[ceil_bin(t, b.bins as f64)] += 1;
            }
            continue;
        }
        *lo = lo.min(d2 as f64);
        *hi = hi.max(d2 as f64);
        let d = d2.max(0.0).sqrt();
        s += d as f64;
        s2 += (d as f64) * (d as f64);
        let t = (d - min) * inv;
        if edge_distance32(t) < guard {
            set_aside_f32(acc, d);
            lanes[b.bins + 1] += 1;
        } else {
            lanes[ceil_bin32(t, top)] += 1;
        }
    }
    if nan {
        (*lo, *hi) = (f64::NAN, f64::NAN);
    }
    let _ = stride;
    (s, s2)
}

/// [`bin_column_f32`] in AVX2 intrinsics, eight pairs per step, the same arithmetic.
///
/// # Safety
/// As [`bin_column_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn bin_column_avx2_f32(
    acc: &mut Acc,
    lanes: &mut [u64],
    stride: usize,
    ni: &[f32],
    col: &[f32],
    rq: f32,
    p: Pass,
    lo: &mut f64,
    hi: &mut f64,
    ex: &Exact<'_>,
    q: usize,
) -> (f64, f64) {
    unsafe {
        use std::arch::x86_64::*;
        let b = p.bin;
        let rows = ni.len();
        let full = rows / 8 * 8;
        let close = _mm256_set1_ps(CLOSE);
        let (mut cs, mut cs2) = (0.0f64, 0.0f64);
        let (vrq, two, zero) = (_mm256_set1_ps(rq), _mm256_set1_ps(2.0), _mm256_setzero_ps());
        let (vmin, vinv) = (
            _mm256_set1_ps(b.min as f32),
            _mm256_set1_ps(b.inv_delta as f32),
        );
        let (vtop, vguard, sign) = (
            _mm256_set1_ps(b.bins as f32),
            _mm256_set1_ps(p.guard as f32),
            _mm256_set1_ps(-0.0),
        );
        let was_nan = lo.is_nan() || hi.is_nan();
        let (mut vlo, mut vhi) = (
            _mm256_set1_ps(f32::INFINITY),
            _mm256_set1_ps(f32::NEG_INFINITY),
        );
        let (mut vs, mut vs2) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut vnan = zero;
        let skip = (b.bins + 1) as i32;
        let mut idx = [0i32; 8];
        let mut dv = [0.0f32; 8];
        for k in (0..full).step_by(8) {
            let rp = _mm256_loadu_ps(ni.as_ptr().add(k));
            let g = _mm256_loadu_ps(col.as_ptr().add(k));
            let sum = _mm256_add_ps(rp, vrq);
            let d2 = _mm256_fnmadd_ps(two, g, sum);
            if _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(d2, _mm256_mul_ps(close, sum))) != 0 {
                // A cancelled pair among these eight: do them one by one.
                let (a, b2) = bin_column_f32(
                    acc,
                    lanes,
                    stride,
                    &ni[k..k + 8],
                    &col[k..k + 8],
                    rq,
                    p,
                    lo,
                    hi,
                    ex,
                    ex.i0 + k,
                    q,
                );
                cs += a;
                cs2 += b2;
                continue;
            }
            vnan = _mm256_or_ps(vnan, _mm256_cmp_ps::<_CMP_UNORD_Q>(d2, d2));
            vlo = _mm256_min_ps(vlo, d2);
            vhi = _mm256_max_ps(vhi, d2);
            let d = _mm256_sqrt_ps(_mm256_max_ps(d2, zero));
            // Sums in double: the low and high four lanes widened.
            let dl = _mm256_cvtps_pd(_mm256_castps256_ps128(d));
            let dh = _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(d));
            vs = _mm256_add_pd(vs, _mm256_add_pd(dl, dh));
            vs2 = _mm256_add_pd(
                vs2,
                _mm256_add_pd(_mm256_mul_pd(dl, dl), _mm256_mul_pd(dh, dh)),
            );
            let t = _mm256_mul_ps(_mm256_sub_ps(d, vmin), vinv);
            let r = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(t);
            let off = _mm256_andnot_ps(sign, _mm256_sub_ps(t, r));
            let near = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(off, vguard));
            let c = _mm256_min_ps(_mm256_max_ps(_mm256_ceil_ps(t), zero), vtop);
            _mm256_storeu_si256(idx.as_mut_ptr() as *mut __m256i, _mm256_cvttps_epi32(c));
            if near != 0 {
                _mm256_storeu_ps(dv.as_mut_ptr(), d);
                for l in 0..8 {
                    if near & (1 << l) != 0 {
                        set_aside_f32(acc, dv[l]);
                        idx[l] = skip;
                    }
                }
            }
            for (l, &i) in idx.iter().enumerate() {
                // SAFETY: 0 <= i <= bins + 1 < stride, and (l % 4) * stride + i < 4 * stride.
                *lanes.get_unchecked_mut((l & 3) * stride + i as usize) += 1;
            }
        }
        let was_nan = was_nan || lo.is_nan() || hi.is_nan();
        let mut out = [0.0f32; 8];
        _mm256_storeu_ps(out.as_mut_ptr(), vlo);
        let l = out.iter().fold(*lo, |a, &b| a.min(b as f64));
        _mm256_storeu_ps(out.as_mut_ptr(), vhi);
        let h = out.iter().fold(*hi, |a, &b| a.max(b as f64));
        let mut sums = [0.0f64; 4];
        _mm256_storeu_pd(sums.as_mut_ptr(), vs);
        let s: f64 = sums.iter().sum();
        _mm256_storeu_pd(sums.as_mut_ptr(), vs2);
        let s2: f64 = sums.iter().sum();
        *lo = l;
        *hi = h;
        if was_nan || _mm256_movemask_ps(vnan) != 0 {
            (*lo, *hi) = (f64::NAN, f64::NAN);
        }
        let (rs, rs2) = bin_column_f32(
            acc,
            lanes,
            stride,
            &ni[full..],
            &col[full..],
            rq,
            p,
            lo,
            hi,
            ex,
            ex.i0 + full,
            q,
        );
        (s + cs + rs, s2 + cs2 + rs2)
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_embedding(n: usize, dim: usize, seed: u64) -> Embedding {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Embedding {
            n,
            dim,
            data: (0..n * dim)
                .map(|_| rng.gen::<f64>())
                .collect::<Vec<_>>()
                .into(),
            weights: vec![1.0; dim],
        }
    }

    /// The corners of a simplex, jittered by 1e-4: every distance is `sqrt 2` to within 1e-4,
    /// so the minimum is thousands of bins from zero and single-precision `t` is off by a
    /// sizeable part of a bin.
    fn simplex(n: usize, seed: u64) -> Embedding {
        let mut emb = random_embedding(n, n, seed);
        let mut data = emb.data.to_vec();
        for (i, v) in data.iter_mut().enumerate() {
            *v = if i % (n + 1) == 0 { 1.0 } else { 0.0 } + 1e-4 * (*v - 0.5);
        }
        emb.data = data.into();
        emb
    }

    /// The builds this processor runs. For each of the others, asserts that running it is
    /// refused with the missing feature named, by the pass itself and through the parameters,
    /// so that a test over the builds never passes silently where one cannot run.
    fn runnable_kernels() -> Vec<Kernel> {
        let emb = random_embedding(50, 3, 1);
        let mut ran = Vec::new();
        for (k, choice) in Kernel::ALL.into_iter().zip([
            KernelChoice::Portable,
            KernelChoice::Avx2,
            KernelChoice::Avx512,
            KernelChoice::Amx,
        ]) {
            let params = HistogramParams {
                kernel: choice,
                ..Default::default()
            };
            match k.check() {
                Ok(()) => {
                    assert_eq!(choice.resolve(), Ok(k));
                    ran.push(k)
                }
                Err(e) => {
                    assert!(
                        matches!(e, HistogramError::KernelUnavailable { kernel, .. } if kernel == k.name()),
                        "{e}"
                    );
                    assert_eq!(exact(&emb, &params, true, k).unwrap_err(), e);
                    assert_eq!(histogram(&emb, &params).unwrap_err(), e);
                    eprintln!("{}: not run on this processor: {e}", k.name());
                }
            }
        }
        eprintln!(
            "kernels run: {}",
            ran.iter().map(|k| k.name()).collect::<Vec<_>>().join(", ")
        );
        ran
    }

    /// What this processor runs is consistent (each build's features imply the slower
    /// builds'; `auto` is the fastest), and, where CI runs the tests as another processor
    /// (`qemu-x86_64 -cpu MODEL`), is what that model must run: `WDD_EXPECT_KERNELS`.
    #[test]
    fn dispatch_matches_the_processor() {
        let ran: Vec<&str> = runnable_kernels().iter().map(|k| k.name()).collect();
        let prefix: Vec<&str> = Kernel::ALL[..ran.len()].iter().map(|k| k.name()).collect();
        assert_eq!(
            ran, prefix,
            "a build ran without the slower builds' features"
        );
        assert_eq!(
            KernelChoice::Auto.resolve().unwrap().name(),
            *ran.last().unwrap()
        );
        let emb = random_embedding(120, 4, 2);
        let h = histogram(&emb, &HistogramParams::default()).unwrap();
        assert_eq!(h.kernel, Some(Kernel::best()));
        match std::env::var("WDD_EXPECT_KERNELS") {
            Ok(expect) => assert_eq!(ran.join(","), expect),
            Err(_) => eprintln!("WDD_EXPECT_KERNELS not set: checked consistency only"),
        }
        assert_eq!("avx2".parse::<KernelChoice>(), Ok(KernelChoice::Avx2));
        assert!("sse9".parse::<KernelChoice>().unwrap_err().contains("sse9"));
    }

    #[test]
    fn exact_tiles_agree_with_direct_pairs() {
        let emb = random_embedding(157, 7, 3);
        let params = HistogramParams {
            tile: 512,
            ..Default::default()
        };
        let h = histogram(&emb, &params).unwrap();
        let d = all_distances(&emb);
        assert_eq!(h.stats.n_pairs as usize, d.len());
        let min = d.iter().cloned().fold(f64::INFINITY, f64::min);
        let max = d.iter().cloned().fold(0.0, f64::max);
        assert!((h.stats.min - min).abs() < 1e-7 && (h.stats.max - max).abs() < 1e-9);
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let std = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
        // Within 1e-9 for the f64 Gram builds; the certified AVX2 build's moments are those of
        // the embedding rounded to f32 (2.5e-9 off for the mean here, 8.4e-9 for the std).
        let rel = if h.kernel == Some(Kernel::Avx2) {
            1e-8
        } else {
            1e-9
        };
        assert!(
            (h.stats.mean - mean).abs() < rel * mean,
            "{} vs {mean}",
            h.stats.mean
        );
        assert!(
            (h.stats.std - std).abs() < 2.0 * rel * std,
            "{} vs {std}",
            h.stats.std
        );
        let f = h.cdf();
        assert_eq!(f.len(), 100);
        assert_eq!(*f.last().unwrap(), 1.0);
        let delta = (max - min) / 99.0;
        for (i, fi) in f.iter().enumerate() {
            let edge = min + i as f64 * delta;
            let direct = d.iter().filter(|&&x| x <= edge).count() as f64 / d.len() as f64;
            // Pairs within rounding of an edge may fall either side.
            assert!(
                (fi - direct).abs() <= 2.0 / d.len() as f64,
                "F_{i}: {fi} vs {direct}"
            );
        }
        // Tile size changes nothing.
        let h2 = histogram(
            &emb,
            &HistogramParams {
                tile: 16,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(h2.counts, h.counts);
    }

    /// A random cloud in which every third row has a near-duplicate next to it (single-precision
    /// Gram distances of those pairs cancel). `n` must be a multiple of 3.
    fn near_duplicates(n: usize, dim: usize, seed: u64) -> Embedding {
        let mut emb = random_embedding(n, dim, seed);
        let mut data = emb.data.to_vec();
        for p in (0..n).step_by(3) {
            for c in 0..dim {
                data[(p + 1) * dim + c] = data[p * dim + c] + 1e-6 * c as f64;
            }
        }
        emb.data = data.into();
        emb
    }

    /// A spread-out cloud (40 dimensions) with its two closest points far apart in vertex order
    /// (in different tiles, so no near tile holds them) and 0.1 apart along every coordinate
    /// (dozens of points lie between them along any axis, more than the closest-pair probe's
    /// window): the guessed minimum misses.
    fn close_pair_across_tiles() -> Embedding {
        let mut emb = random_embedding(400, 40, 9);
        let mut data = emb.data.to_vec();
        for c in 0..40 {
            data[350 * 40 + c] = data[3 * 40 + c] + 0.1;
        }
        emb.data = data.into();
        emb
    }

    fn lattice(n: usize) -> Embedding {
        Embedding {
            n,
            dim: 1,
            data: (0..n).map(|i| i as f64).collect::<Vec<_>>().into(),
            weights: vec![1.0],
        }
    }

    /// One pass gives exactly the counts of two, where the guess holds, where it misses, and
    /// where every pair sits on an edge.
    #[test]
    fn one_pass_equals_two_passes() {
        let cases = [
            (random_embedding(700, 5, 1), 64, 99),
            (random_embedding(1000, 12, 2), 512, 99),
            (random_embedding(333, 3, 3), 16, 7),
            // Integer distances 1..=N-1 on bins of width 1: every pair lies on an edge.
            (lattice(300), 32, 298),
            (lattice(300), 512, 298),
        ];
        let mut one_pass_seen = 0;
        for (emb, tile, bins) in cases {
            let params = HistogramParams {
                tile,
                bins,
                ..Default::default()
            };
            let (one, single) = exact(&emb, &params, true, Kernel::best()).unwrap();
            let (two, forced) = exact(&emb, &params, false, Kernel::best()).unwrap();
            assert!(!forced);
            assert_eq!(one, two, "tile {tile}, bins {bins}");
            one_pass_seen += single as usize;
        }
        assert!(
            one_pass_seen >= 3,
            "the one-pass path was taken {one_pass_seen} times"
        );
        // Tiles of 112 rows in single precision: the near tiles shifted by half a tile must
        // start on the fused kernel's 16-row panels (they did not: it read other rows).
        let params = HistogramParams {
            tile: 100,
            precision: Precision::F32,
            ..Default::default()
        };
        let emb = random_embedding(1000, 30, 6);
        let (one, _) = exact(&emb, &params, true, Kernel::best()).unwrap();
        let (two, _) = exact(&emb, &params, false, Kernel::best()).unwrap();
        assert_eq!(one, two);
    }

    /// The guess misses when the closest pair is in no diagonal tile: two points placed
    /// together in different tiles of a spread-out cloud.
    #[test]
    fn a_missed_guess_falls_back_to_the_exact_bracket() {
        let emb = close_pair_across_tiles();
        let params = HistogramParams {
            tile: 64,
            ..Default::default()
        };
        let (h, single) = exact(&emb, &params, true, Kernel::best()).unwrap();
        assert!(!single, "the provisional bracket cannot have held");
        assert!(
            (h.stats.min - 0.1 * 40f64.sqrt()).abs() < 1e-9,
            "{}",
            h.stats.min
        );
        let d = all_distances(&emb);
        let delta = (h.stats.max - h.stats.min) / 99.0;
        let f = h.cdf();
        for (i, fi) in f.iter().enumerate() {
            let edge = h.stats.min + i as f64 * delta;
            let direct = d.iter().filter(|&&x| x <= edge).count() as f64 / d.len() as f64;
            assert!((fi - direct).abs() <= 2.0 / d.len() as f64, "F_{i}");
        }
    }

    /// Two points nearly on top of each other but far apart in vertex order (different tiles):
    /// the closest-pair probe finds them, so the guess holds and one pass suffices.
    #[test]
    fn the_closest_pair_probe_finds_pairs_far_apart_in_vertex_order() {
        let mut emb = random_embedding(400, 4, 9);
        let mut data = emb.data.to_vec();
        for c in 0..4 {
            data[350 * 4 + c] = data[3 * 4 + c] + 1e-4;
        }
        emb.data = data.into();
        for precision in [Precision::F64, Precision::F32] {
            let params = HistogramParams {
                tile: 64,
                precision,
                ..Default::default()
            };
            let (h, single) = exact(&emb, &params, true, Kernel::best()).unwrap();
            assert!(single, "{precision:?}: the probe missed the closest pair");
            assert!((h.stats.min - 2e-4).abs() < 1e-9, "{}", h.stats.min);
        }
    }

    #[test]
    fn a_nan_anywhere_is_an_error() {
        for at in [0, 5, 333, 699] {
            let mut emb = random_embedding(700, 5, 4);
            let mut data = emb.data.to_vec();
            data[at * 5 + 2] = f64::NAN;
            emb.data = data.into();
            let params = HistogramParams {
                tile: 64,
                ..Default::default()
            };
            assert_eq!(
                histogram(&emb, &params),
                Err(HistogramError::NonFinite),
                "{at}"
            );
        }
    }

    /// Rows 1e-9 apart: the Gram form loses every digit of their distance even in `f64` (its
    /// square is 1e-15 of the norms), so every build recomputes such pairs directly and reports
    /// the true closest distance (the Gram form's was noise, often 0).
    #[test]
    fn the_closest_distance_survives_cancellation_in_every_build() {
        let (n, dim) = (300, 20);
        let mut emb = random_embedding(n, dim, 3);
        let mut data = emb.data.to_vec();
        for p in (0..n).step_by(3) {
            for c in 0..dim {
                data[(p + 1) * dim + c] = data[p * dim + c] + 1e-9 * (c + 1) as f64;
            }
        }
        emb.data = data.into();
        let direct = direct_histogram(&emb, 99);
        for kernel in runnable_kernels() {
            for precision in [Precision::F64, Precision::F32] {
                let params = HistogramParams {
                    precision,
                    ..Default::default()
                };
                let (h, _) = exact(&emb, &params, true, kernel).unwrap();
                let what = format!("{kernel:?} {precision:?}");
                let min = direct.stats.min;
                assert!(
                    (h.stats.min - min).abs() <= 1e-6 * min,
                    "{what}: {} against {min}",
                    h.stats.min
                );
                if precision.is_f64() {
                    assert_eq!(h.counts, direct.counts, "{what}");
                }
            }
        }
    }

    /// Single precision stays within 1e-4 of double everywhere, including clouds with very
    /// close pairs (where the Gram trick cancels and pairs are recomputed in f64), and a NaN
    /// is still an error.
    #[test]
    fn f32_curves_are_within_1e4_of_f64() {
        let close = near_duplicates(900, 20, 5);
        for (emb, tile) in [(random_embedding(1000, 30, 6), 128), (close, 100)] {
            let p64 = HistogramParams {
                tile,
                ..Default::default()
            };
            let p32 = HistogramParams {
                precision: Precision::F32,
                ..p64.clone()
            };
            let (a, b) = (
                histogram(&emb, &p64).unwrap(),
                histogram(&emb, &p32).unwrap(),
            );
            let worst = a
                .cdf()
                .iter()
                .zip(b.cdf())
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            assert!(worst <= 1e-4, "F differs by {worst}");
            assert!((a.stats.min - b.stats.min).abs() <= 1e-5 * a.stats.max);
            assert!((a.stats.max - b.stats.max).abs() <= 1e-6 * a.stats.max);
            assert!((a.stats.mean - b.stats.mean).abs() <= 1e-6 * a.stats.mean);
        }
        let mut bad = random_embedding(300, 4, 7);
        let mut data = bad.data.to_vec();
        data[77] = f64::NAN;
        bad.data = data.into();
        let p32 = HistogramParams {
            precision: Precision::F32,
            tile: 64,
            ..Default::default()
        };
        assert_eq!(histogram(&bad, &p32), Err(HistogramError::NonFinite));
        // The default's cache key parameters are those of earlier versions.
        assert_eq!(
            HistogramParams::default().effective(),
            serde_json::json!({"bins": 99, "pairs": {"mode": "exact"}})
        );
        assert_ne!(p32.effective(), HistogramParams::default().effective());
    }

    /// Every build of the pass (portable, AVX2, fused AVX-512, as far as this processor runs
    /// them) gives the same counts, in both precisions, in one pass or two: clouds of several
    /// sizes and dimensions (the default's 99 too), tiles that are not multiples of the fused
    /// kernels' blocks, a lattice whose pairs all sit on edges, near-duplicate rows (cancelled
    /// single-precision Gram distances), a cloud whose provisional bracket misses, and one whose
    /// distances all lie within 1e-4 of each other.
    #[test]
    fn every_kernel_gives_the_same_histogram() {
        let (close, missed) = (near_duplicates(702, 20, 5), close_pair_across_tiles());
        let cases = [
            (random_embedding(157, 7, 3), 512, 99),
            (random_embedding(1000, 30, 6), 100, 99),
            (random_embedding(333, 3, 3), 16, 7),
            (random_embedding(517, 99, 8), 512, 99),
            (random_embedding(1000, 9, 11), 512, 99),
            (lattice(300), 32, 298),
            (close, 64, 99),
            (missed, 64, 99),
            (simplex(200, 4), 64, 99),
        ];
        let kernels = runnable_kernels();
        assert!(kernels.contains(&Kernel::best()));
        for (emb, tile, bins) in cases {
            let direct = direct_histogram(&emb, bins);
            for precision in [Precision::F64, Precision::F32] {
                let params = HistogramParams {
                    tile,
                    bins,
                    precision,
                    ..Default::default()
                };
                let (reference, _) = exact(&emb, &params, false, Kernel::Portable).unwrap();
                let close_to =
                    |a: f64, b: f64, rel: f64| (a - b).abs() <= rel * b.abs().max(1e-300);
                for &kernel in &kernels {
                    // The AMX and AVX2 f64 passes certify the counts and extremes of the
                    // distances computed directly in f64 (more accurate than the Gram form for
                    // close pairs); their moments are those of their low-precision products
                    // (six-part bf16, or f32), summed in f64.
                    let (reference, rel) = match (kernel, precision) {
                        // AMX: within 1e-11 and 1e-9 measured on its machine. AVX2: the moments
                        // of the embedding rounded to f32, up to 4.6e-9 (mean) and 8.4e-9 (std)
                        // off on these clouds of 157 to 1000 points (the rounding of each
                        // point's coordinates averages out over more points).
                        (Kernel::Amx, Precision::F64) => (&direct, 1e-9),
                        (Kernel::Avx2, Precision::F64) => (&direct, 1e-8),
                        (_, Precision::F64) => (&reference, 1e-12),
                        (_, Precision::F32) => (&reference, 1e-6),
                    };
                    let std_rel = match (kernel, precision) {
                        (Kernel::Avx2, Precision::F64) => 2.0 * rel,
                        _ => 10.0 * rel,
                    };
                    // Extremes from the Gram form in f64 or directly: equal to 1e-12 of the
                    // largest.
                    let extreme = |a: f64, b: f64| (a - b).abs() <= 1e-12 * reference.stats.max;
                    for one_pass in [true, false] {
                        let (h, _s) = exact(&emb, &params, one_pass, kernel).unwrap();
                        let what = format!(
                            "{kernel:?} {precision:?} n {} tile {tile} one_pass {one_pass} {_s}",
                            emb.n
                        );
                        assert_eq!(h.counts, reference.counts, "{what}");
                        assert!(extreme(h.stats.min, reference.stats.min), "{what}");
                        assert!(extreme(h.stats.max, reference.stats.max), "{what}");
                        assert!(close_to(h.stats.mean, reference.stats.mean, rel), "{what}");
                        // The standard deviation comes from the sums of d and d^2: the rounding
                        // of each d (1e-16 or 1e-7) grows by (mean / std)^2 (1e9 for the simplex).
                        let unit = if precision.is_f64() { 1e-14 } else { 1e-6 };
                        let cond = (reference.stats.mean / reference.stats.std).powi(2);
                        assert!(
                            close_to(h.stats.std, reference.stats.std, std_rel + unit * cond),
                            "{what}"
                        );
                    }
                }
            }
        }
    }

    /// The histogram of [`all_distances`], binned in `f64` (moments from the same distances).
    fn direct_histogram(emb: &Embedding, bins: usize) -> PairHistogram {
        let d = all_distances(emb);
        let (min, max) = d
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let bin = Binning::new(min, max, bins);
        let mut counts = vec![0u64; bins + 1];
        d.iter().for_each(|&v| counts[bin.index(v)] += 1);
        let total = d.len() as f64;
        let mean = d.iter().sum::<f64>() / total;
        let var = d.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / total;
        PairHistogram {
            counts,
            stats: DistanceStats {
                n_pairs: d.len() as u64,
                min,
                max,
                mean,
                std: var.sqrt(),
            },
            sample: None,
            kernel: None,
        }
    }

    /// The rounding-free bin and edge distance agree with `ceil` and `round` everywhere that
    /// matters: on and beside whole numbers, halves, below zero, past the top, NaN.
    #[test]
    fn truncation_bins_equal_ceil_and_round() {
        let mut ts = vec![
            f64::NAN,
            -1e300,
            1e300,
            -0.0,
            0.0,
            99.0,
            100.0,
            3e9 + 0.5,
            1e16,
        ];
        for i in -3..103 {
            for dt in [-0.5, -1e-9, -1e-15, 0.0, 1e-15, 1e-9, 0.25, 0.5] {
                ts.push(i as f64 + dt);
            }
        }
        for &t in &ts {
            let want = if t.is_nan() {
                0
            } else {
                t.ceil().clamp(0.0, 99.0) as usize
            };
            assert_eq!(ceil_bin(t, 99.0), want, "{t}");
            let e = (t - t.round_ties_even()).abs();
            let got = edge_distance(t);
            assert!(
                got == e || (t.abs() > 1e9 && got >= 0.5) || (e.is_nan() && got.is_nan()),
                "{t}: {got} vs {e}"
            );
            let t32 = t as f32;
            let want = if t32.is_nan() {
                0
            } else {
                t32.ceil().clamp(0.0, 99.0) as usize
            };
            assert_eq!(ceil_bin32(t32, 99.0), want, "{t32}");
            let e = (t32 - t32.round_ties_even()).abs();
            let got = edge_distance32(t32);
            assert!(
                got == e || (t32.abs() > 1e7 && got >= 0.5) || (e.is_nan() && got.is_nan()),
                "{t32}: {got} vs {e}"
            );
        }
    }

    #[test]
    fn dkw_pair_count() {
        assert_eq!(dkw_pairs(1e-3, 1e-3), 3_800_452);
        assert_eq!(dkw_pairs(0.1, 0.05), 185);
    }
}
