//! Stage 5: the distribution of spectral distances over all vertex pairs (SPEC §5).
//!
//! Exact mode visits every unordered pair `p < q` once, in square tiles of the upper triangle:
//! a tile's squared distances come from the Gram trick `|x_p|^2 + |x_q|^2 - 2 X_I X_J^T` (one
//! faer matmul per tile), tiles run in parallel on rayon, and memory is a few tiles per thread,
//! independent of `N^2`. A first pass finds the extreme distances, a second bins every distance
//! into `bins` equal bins on `[min, max]` and accumulates the moments in fixed point, so the
//! result does not depend on the order in which threads finish.
//!
//! Sampled mode draws `ceil(ln(2/alpha) / (2 eps^2))` pairs uniformly with replacement; by the
//! Dvoretzky–Kiefer–Wolfowitz–Massart inequality the empirical CDF of their distances is then
//! within `eps` of the exact one everywhere, with probability `1 - alpha`.

use crate::embed::Embedding;
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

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
}

impl Default for HistogramParams {
    fn default() -> Self {
        HistogramParams {
            bins: 99,
            pairs: PairMode::Exact,
            tile: 512,
        }
    }
}

impl HistogramParams {
    /// Parameters that change the result (the tile size does not).
    pub fn effective(&self) -> serde_json::Value {
        serde_json::json!({"bins": self.bins, "pairs": self.pairs})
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
}

/// Fixed-point scale of the moment accumulators.
const FIXED: f64 = (1u64 << 40) as f64;

#[derive(Clone)]
struct Acc {
    counts: Vec<u64>,
    sum: u128,
    sum_sq: u128,
    min2: f64,
    max2: f64,
}

impl Acc {
    fn new(bins: usize) -> Self {
        Acc {
            counts: vec![0; bins + 1],
            sum: 0,
            sum_sq: 0,
            min2: f64::INFINITY,
            max2: f64::NEG_INFINITY,
        }
    }
    fn merge(mut self, o: Acc) -> Acc {
        self.counts
            .iter_mut()
            .zip(&o.counts)
            .for_each(|(a, b)| *a += b);
        self.sum += o.sum;
        self.sum_sq += o.sum_sq;
        self.min2 = self.min2.min(o.min2);
        self.max2 = self.max2.max(o.max2);
        self
    }
}

/// The binning of a pass: edges on `[min, max]`, moments scaled by `1 / max`.
#[derive(Clone, Copy)]
struct Binning {
    min: f64,
    inv_delta: f64,
    inv_max: f64,
    bins: usize,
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
            inv_max: if max > 0.0 { 1.0 / max } else { 0.0 },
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
        PairMode::Exact => exact(emb, params),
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

fn exact(emb: &Embedding, params: &HistogramParams) -> Result<PairHistogram, HistogramError> {
    let n = emb.n;
    let x = MatRef::from_row_major_slice(&emb.data, n, emb.dim);
    let norms: Vec<f64> = (0..n)
        .map(|p| emb.row(p).iter().map(|v| v * v).sum())
        .collect();
    let t = params.tile.max(16);
    let nt = n.div_ceil(t);
    let tiles: Vec<(usize, usize)> = (0..nt).flat_map(|i| (i..nt).map(move |j| (i, j))).collect();
    let bins = params.bins;
    let run = |binning: Option<Binning>| -> Acc {
        tiles
            .par_iter()
            .fold(
                || (Acc::new(bins), Mat::<f64>::zeros(t, t)),
                |(mut acc, mut g), &(bi, bj)| {
                    let (i0, j0) = (bi * t, bj * t);
                    let (ni, nj) = (t.min(n - i0), t.min(n - j0));
                    let mut gv = g.as_mut().submatrix_mut(0, 0, ni, nj);
                    matmul(
                        gv.as_mut(),
                        Accum::Replace,
                        x.subrows(i0, ni),
                        x.subrows(j0, nj).transpose(),
                        1.0,
                        Par::Seq,
                    );
                    tile(
                        &mut acc,
                        gv.as_ref(),
                        &norms[i0..i0 + ni],
                        &norms[j0..j0 + nj],
                        bi == bj,
                        binning,
                    );
                    (acc, g)
                },
            )
            .map(|(acc, _)| acc)
            .reduce(|| Acc::new(bins), Acc::merge)
    };
    let first = run(None);
    if !(first.min2.is_finite() && first.max2.is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    let (min, max) = (first.min2.max(0.0).sqrt(), first.max2.max(0.0).sqrt());
    let binning = Binning::new(min, max, bins);
    let acc = run(Some(binning));
    let n_pairs = (n as u64) * (n as u64 - 1) / 2;
    Ok(finish(
        acc.counts, acc.sum, acc.sum_sq, n_pairs, min, max, None,
    ))
}

/// One tile: squared distances from the Gram block, then extremes (pass 1) or bins (pass 2).
/// Dispatches to an AVX2 build of the same code where the processor has it (vector sqrt,
/// min/max and rounding instead of a libm `ceil` call per pair).
fn tile(
    acc: &mut Acc,
    g: MatRef<'_, f64>,
    ni: &[f64],
    nj: &[f64],
    diagonal: bool,
    binning: Option<Binning>,
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the features were just detected.
            unsafe { tile_avx2(acc, g, ni, nj, diagonal, binning) };
            return;
        }
    }
    tile_body(acc, g, ni, nj, diagonal, binning)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn tile_avx2(
    acc: &mut Acc,
    g: MatRef<'_, f64>,
    ni: &[f64],
    nj: &[f64],
    diagonal: bool,
    binning: Option<Binning>,
) {
    tile_body(acc, g, ni, nj, diagonal, binning)
}

#[inline(always)]
fn tile_body(
    acc: &mut Acc,
    g: MatRef<'_, f64>,
    ni: &[f64],
    nj: &[f64],
    diagonal: bool,
    binning: Option<Binning>,
) {
    let (mut lo, mut hi) = (acc.min2, acc.max2);
    let (mut s, mut s2) = (0.0f64, 0.0f64);
    for (c, &rq) in nj.iter().enumerate() {
        let rows = if diagonal { c } else { ni.len() };
        let col = &g
            .col(c)
            .try_as_col_major()
            .expect("contiguous tile")
            .as_slice()[..rows];
        let ni = &ni[..rows];
        match binning {
            None => {
                for (&rp, &gpq) in ni.iter().zip(col) {
                    let d2 = rp + rq - 2.0 * gpq;
                    lo = lo.min(d2);
                    hi = hi.max(d2);
                }
            }
            Some(b) => {
                // Four independent accumulators so the sums vectorise (still a fixed order).
                let (mut cs, mut cs2) = ([0.0f64; 4], [0.0f64; 4]);
                let mut bin = |d: f64| {
                    // SAFETY: the index is in [0, bins] and counts.len() == bins + 1.
                    unsafe { *acc.counts.get_unchecked_mut(b.index(d)) += 1 };
                };
                let mut rp4 = ni.chunks_exact(4);
                let mut g4 = col.chunks_exact(4);
                for (rp, gpq) in (&mut rp4).zip(&mut g4) {
                    let mut d = [0.0f64; 4];
                    for l in 0..4 {
                        d[l] = (rp[l] + rq - 2.0 * gpq[l]).max(0.0).sqrt();
                        cs[l] += d[l];
                        cs2[l] += d[l] * d[l];
                    }
                    for dl in d {
                        bin(dl);
                    }
                }
                for (&rp, &gpq) in rp4.remainder().iter().zip(g4.remainder()) {
                    let d = (rp + rq - 2.0 * gpq).max(0.0).sqrt();
                    bin(d);
                    cs[0] += d;
                    cs2[0] += d * d;
                }
                let (cs, cs2) = (cs.iter().sum::<f64>(), cs2.iter().sum::<f64>());
                s += cs;
                s2 += cs2;
            }
        }
    }
    acc.min2 = lo;
    acc.max2 = hi;
    if let Some(b) = binning {
        // Per-tile sums are deterministic; their fixed-point images add up in any order.
        acc.sum += (s * b.inv_max * FIXED) as u128;
        acc.sum_sq += (s2 * b.inv_max * b.inv_max * FIXED) as u128;
    }
}

fn finish(
    counts: Vec<u64>,
    sum: u128,
    sum_sq: u128,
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
            mean: mean_u * max,
            std: var_u.sqrt() * max,
        },
        sample,
    }
}

fn sampled(
    emb: &Embedding,
    bins: usize,
    eps: f64,
    alpha: f64,
    seed: u64,
) -> Result<PairHistogram, HistogramError> {
    let total = dkw_pairs(eps, alpha);
    let d = sample_distances(emb, total, seed);
    let (min, max) = d
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if !(min.is_finite() && max.is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    let b = Binning::new(min, max, bins);
    let mut counts = vec![0u64; bins + 1];
    let (mut s, mut s2) = (0u128, 0u128);
    for &x in &d {
        counts[b.index(x)] += 1;
        let u = x * b.inv_max;
        s += (u * FIXED) as u128;
        s2 += (u * u * FIXED) as u128;
    }
    Ok(finish(
        counts,
        s,
        s2,
        total,
        min,
        max,
        Some(SampleBound { eps, alpha, seed }),
    ))
}

/// Distances of `count` vertex pairs drawn uniformly with replacement (`p != q`), in a
/// deterministic order for a given `seed` whatever the thread count.
pub fn sample_distances(emb: &Embedding, count: u64, seed: u64) -> Vec<f64> {
    let n = emb.n;
    const CHUNK: u64 = 1 << 16;
    (0..count.div_ceil(CHUNK))
        .into_par_iter()
        .flat_map_iter(|c| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(c);
            let len = CHUNK.min(count - c * CHUNK);
            (0..len)
                .map(|_| {
                    let p = rng.gen_range(0..n);
                    let mut q = rng.gen_range(0..n - 1);
                    if q >= p {
                        q += 1;
                    }
                    emb.row(p)
                        .iter()
                        .zip(emb.row(q))
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                        .sqrt()
                })
                .collect::<Vec<_>>()
        })
        .collect()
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
        assert!((h.stats.mean - mean).abs() < 1e-9 * mean);
        assert!((h.stats.std - std).abs() < 1e-8 * std);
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
                tile: 512,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(h2.counts, h.counts);
    }

    #[test]
    fn dkw_pair_count() {
        assert_eq!(dkw_pairs(1e-3, 1e-3), 3_800_452);
        assert_eq!(dkw_pairs(0.1, 0.05), 185);
    }
}
