//! Sampled mode: `ceil(ln(2/alpha) / (2 eps^2))` pairs drawn uniformly with replacement, so
//! that by the Dvoretzky–Kiefer–Wolfowitz–Massart inequality the empirical CDF of their
//! distances is within `eps` of the exact one everywhere with probability `1 - alpha`.

use super::{dkw_pairs, finish, Binning, HistogramError, PairHistogram, SampleBound, FIXED};
use crate::embed::Embedding;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

pub(super) fn sampled(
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
    let scale = if max > 0.0 { 1.0 / max } else { 0.0 };
    let mut counts = vec![0u64; bins + 1];
    let (mut s, mut s2) = (0u128, 0u128);
    for &x in &d {
        counts[b.index(x)] += 1;
        let u = x * scale;
        s += (u * FIXED) as u128;
        s2 += (u * u * FIXED) as u128;
    }
    Ok(finish(
        counts,
        s,
        s2,
        scale,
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
