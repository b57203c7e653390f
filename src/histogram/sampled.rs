//! Sampled mode: `ceil(ln(2/alpha) / (2 eps^2))` pairs drawn with replacement, so that by the
//! Dvoretzky–Kiefer–Wolfowitz–Massart inequality the empirical CDF of their distances is within
//! `eps` of the exact one everywhere with probability `1 - alpha`.
//!
//! Pairs `p != q` are drawn uniformly (every vertex pair counts once, [`super::PairWeights::Vertex`])
//! or with probability proportional to `m_p m_q`, the product of the lumped masses
//! ([`super::PairWeights::Area`]): each vertex stands for its share of the surface, so the
//! distribution is that of pairs of surface points and does not depend on how densely the
//! vertices sample each part. Both draws are i.i.d. from their target, so the bound holds for
//! each.
//!
//! The bins span the sample's extremes widened by the exact pass's probes, which look at all
//! pairs near the likely extremes ([`SampleRange::Probes`]): the farthest pair is rarely among
//! the drawn ones, and the unit axis and every bin edge follow it.

use super::probe::{closest_pairs_probe, farthest_pair_d2};
use super::{
    dkw_pairs, finish, Binning, HistogramError, PairHistogram, SampleBound, SampleRange, FIXED,
};
use crate::embed::Embedding;
use faer::MatRef;
use rand::distributions::{Distribution, WeightedIndex};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

pub(super) fn sampled(
    emb: &Embedding,
    mass: Option<&[f64]>,
    bins: usize,
    eps: f64,
    alpha: f64,
    seed: u64,
    range: SampleRange,
) -> Result<PairHistogram, HistogramError> {
    let total = dkw_pairs(eps, alpha);
    let d = match mass {
        None => sample_distances(emb, total, seed),
        Some(m) => sample_weighted_distances(emb, m, total, seed)?,
    };
    let (min, max) = d
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if !(min.is_finite() && max.is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    let (min, max) = match range {
        SampleRange::Probes => widen_by_probes(emb, min, max),
        SampleRange::Sample => (min, max),
    };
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

/// The sample's extremes widened by the exact pass's probes: the closest pairs along the axis
/// of largest spread and the farthest pairs from the points farthest out, both over all pairs
/// and not only the drawn ones. A sample of millions of the `N^2 / 2` pairs rarely holds the
/// farthest one, and the unit axis and the bin edges follow the maximum, so the curve's range
/// is the largest (smallest) distance known; each probe is a bound on the true extreme that
/// usually is it, at a cost of `O(N dim)` times at most 1024 + 48 rows.
fn widen_by_probes(emb: &Embedding, min: f64, max: f64) -> (f64, f64) {
    let (n, dim) = (emb.n, emb.dim);
    let norms: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|p| emb.row(p).iter().map(|v| v * v).sum())
        .collect();
    let near2 = closest_pairs_probe::<f64>(&emb.data, dim, &norms, &emb.data);
    let x = MatRef::from_row_major_slice(&emb.data, n, dim);
    let far2 = farthest_pair_d2::<f64>(x, &norms);
    // A probe's NaN (a NaN row the sample missed) leaves the sample's bracket alone; the
    // distances drawn are what the curve is made of, and they were checked finite.
    let lo = if near2.is_finite() {
        min.min(near2.max(0.0).sqrt())
    } else {
        min
    };
    let hi = if far2.is_finite() {
        max.max(far2.max(0.0).sqrt())
    } else {
        max
    };
    (lo, hi)
}

/// Distances of `count` vertex pairs drawn uniformly with replacement (`p != q`), in a
/// deterministic order for a given `seed` whatever the thread count.
pub fn sample_distances(emb: &Embedding, count: u64, seed: u64) -> Vec<f64> {
    let n = emb.n;
    draw(emb, count, seed, |rng| {
        let p = rng.gen_range(0..n);
        let mut q = rng.gen_range(0..n - 1);
        if q >= p {
            q += 1;
        }
        (p, q)
    })
}

/// Distances of `count` pairs `p != q` drawn with replacement with probability proportional
/// to `mass[p] * mass[q]` (both ends drawn by mass, the pair redrawn when they coincide, which
/// leaves the distribution conditioned on `p != q` exactly), deterministic for a given `seed`.
///
/// `mass` needs one finite, non-negative entry per vertex, at least two of them positive, and
/// no vertex holding nine tenths of the total or more (so that a draw rarely repeats).
pub fn sample_weighted_distances(
    emb: &Embedding,
    mass: &[f64],
    count: u64,
    seed: u64,
) -> Result<Vec<f64>, HistogramError> {
    let sum = super::weighted::check_mass(mass, emb.n)?;
    let largest = mass.iter().cloned().fold(0.0, f64::max);
    if largest >= 0.9 * sum {
        return Err(HistogramError::BadParameter(
            "pair weights: one vertex holds nearly all the mass".into(),
        ));
    }
    let index = WeightedIndex::new(mass)
        .map_err(|e| HistogramError::BadParameter(format!("pair weights: {e}")))?;
    Ok(draw(emb, count, seed, |rng| loop {
        let (p, q) = (index.sample(rng), index.sample(rng));
        if p != q {
            break (p, q);
        }
    }))
}

/// The distances of `count` pairs from `pair`, drawn in chunks of `2^16`, chunk `c` from
/// stream `c` of the seeded generator, so the result does not depend on the thread count.
fn draw(
    emb: &Embedding,
    count: u64,
    seed: u64,
    pair: impl Fn(&mut ChaCha8Rng) -> (usize, usize) + Sync,
) -> Vec<f64> {
    const CHUNK: u64 = 1 << 16;
    (0..count.div_ceil(CHUNK))
        .into_par_iter()
        .flat_map_iter(|c| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(c);
            let len = CHUNK.min(count - c * CHUNK);
            (0..len)
                .map(|_| {
                    let (p, q) = pair(&mut rng);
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
