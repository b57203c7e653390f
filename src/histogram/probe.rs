//! The probes that guess the exact pass's bracket before it runs: the closest pairs along the
//! axis of largest spread and the farthest pairs from the points farthest out. A guess that
//! misses only costs the pass a second sweep (see the parent module).

use super::{Exact, Real};
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatRef, Par};
use rayon::prelude::*;

/// Smallest squared distance among pairs likely to hold the closest one that the near tiles
/// miss, computed as the tiles compute it: the points sorted along the coordinate of largest
/// spread, each against the next [`WINDOW`] in that order (a pair at distance `d` is at most
/// `d` apart along it). Catches close pairs far apart in vertex order, such as mirror images
/// near the symmetry plane of a symmetric shape; a miss only costs the second pass.
pub(super) fn closest_pairs_probe<T: Real>(x: &[T], dim: usize, norms: &[T], data: &[f64]) -> f64 {
    const WINDOW: usize = 8;
    let n = norms.len();
    if n < 2 || dim == 0 {
        return f64::INFINITY;
    }
    // Spread of every coordinate, in one pass over the rows.
    let (mut s, mut s2) = (vec![0.0f64; dim], vec![0.0f64; dim]);
    for row in x.chunks_exact(dim) {
        for ((a, b), &v) in s.iter_mut().zip(&mut s2).zip(row) {
            let v = v.wide();
            *a += v;
            *b += v * v;
        }
    }
    let axis = (0..dim)
        .map(|c| (s2[c] - s[c] * s[c] / n as f64, c))
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map_or(0, |(_, c)| c);
    let key: Vec<T> = x.iter().skip(axis).step_by(dim).copied().collect();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_unstable_by(|&p, &q| key[p].wide().total_cmp(&key[q].wide()));
    let ex = Exact {
        data,
        dim,
        i0: 0,
        j0: 0,
    };
    let row = |p: usize| &x[p * dim..(p + 1) * dim];
    order
        .par_windows(WINDOW + 1)
        .map(|w| {
            let p = w[0];
            w[1..]
                .iter()
                .map(|&q| T::d2_checked(norms[p], norms[q], dot(row(p), row(q)), &ex, p, q))
                .fold(f64::INFINITY, f64::min)
        })
        .reduce(|| f64::INFINITY, f64::min)
}

/// `a . b` in eight partial sums (so that it vectorises).
fn dot<T: Real>(a: &[T], b: &[T]) -> T {
    let mut acc = [T::of(0.0); 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let mut tail = T::of(0.0);
    for (&u, &v) in ca.remainder().iter().zip(cb.remainder()) {
        tail += u * v;
    }
    for (u, v) in ca.zip(cb) {
        for l in 0..8 {
            acc[l] += u[l] * v[l];
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
}

/// Largest squared distance between the points most likely to hold the diameter and all
/// points, computed as the tiles compute it (Gram products): the points farthest from the
/// centroid (`n / 64`, at least 64 and at most 1024: a few per cent of the pass), and
/// farthest-point chains of 3 steps from the 16 farthest of them. Returns the pairs `(d2, p,
/// q)` within `margin` of that largest one (with `margin = 0`, a pair holding it per block of columns), so that a
/// caller whose products carry an error bound can recompute the candidates exactly; `None`
/// when more than `cap` pairs are that close (nearly equal distances everywhere).
pub(super) fn farthest_pairs_probe<T: Real>(
    x: MatRef<'_, T>,
    norms: &[T],
    margin: f64,
    cap: usize,
) -> Option<Vec<(f64, usize, usize)>> {
    let (n, dim) = (x.nrows(), x.ncols());
    let row = |p: usize| (0..dim).map(move |c| x[(p, c)].wide());
    let mut centroid = vec![0.0; dim];
    for p in 0..n {
        for (c, v) in centroid.iter_mut().zip(row(p)) {
            *c += v / n as f64;
        }
    }
    let dist2 =
        |p: usize, q: &[f64]| -> f64 { row(p).zip(q).map(|(a, b)| (a - b) * (a - b)).sum() };
    let from_centroid: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|p| dist2(p, &centroid))
        .collect();
    let mut order: Vec<usize> = (0..n).collect();
    let top = (n / 64).clamp(64, 1024).min(n);
    let farther = |&p: &usize, &q: &usize| from_centroid[q].total_cmp(&from_centroid[p]);
    order.select_nth_unstable_by(top - 1, farther);
    let mut probe: Vec<usize> = order[..top].to_vec();
    probe.sort_unstable_by(farther);
    // Farthest-point chains, all 16 a step at a time: the squared distances from the chains'
    // current points to all points are one product with the 16 points (Gram form, in `T`).
    let mut ends: Vec<usize> = probe.iter().copied().take(16).collect();
    for _ in 0..3 {
        let mut here = Mat::<T>::zeros(dim, ends.len());
        for (j, &p) in ends.iter().enumerate() {
            for c in 0..dim {
                here[(c, j)] = x[(p, c)];
            }
        }
        const ROWS: usize = 4096;
        ends = (0..n.div_ceil(ROWS))
            .into_par_iter()
            .map(|blk| {
                let (i0, ni) = (blk * ROWS, ROWS.min(n - blk * ROWS));
                let mut g = Mat::<T>::zeros(ni, ends.len());
                matmul(
                    g.as_mut(),
                    Accum::Replace,
                    x.subrows(i0, ni),
                    here.as_ref(),
                    T::of(1.0),
                    Par::Seq,
                );
                ends.iter()
                    .enumerate()
                    .map(|(j, &p)| {
                        (0..ni)
                            .map(|r| (T::d2(norms[i0 + r], norms[p], g[(r, j)]), i0 + r))
                            .fold((f64::NEG_INFINITY, 0), |a, b| if b.0 > a.0 { b } else { a })
                    })
                    .collect::<Vec<_>>()
            })
            .reduce(
                || vec![(f64::NEG_INFINITY, 0); ends.len()],
                |a, b| {
                    a.into_iter()
                        .zip(b)
                        .map(|(a, b)| {
                            if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
                                b
                            } else {
                                a
                            }
                        })
                        .collect()
                },
            )
            .into_iter()
            .map(|(_, q)| q)
            .collect();
        probe.extend(&ends);
    }
    probe.sort_unstable();
    probe.dedup();
    let mut rows = Mat::<T>::zeros(probe.len(), dim);
    for (r, &p) in probe.iter().enumerate() {
        for c in 0..dim {
            rows[(r, c)] = x[(p, c)];
        }
    }
    let probe_norms: Vec<T> = probe.iter().map(|&p| norms[p]).collect();
    // Column blocks of the probe's Gram rows, so memory stays a few MiB at any `n`.
    const COLS: usize = 2048;
    let mut candidates = (0..n.div_ceil(COLS))
        .into_par_iter()
        .map(|blk| {
            let (j0, nj) = (blk * COLS, COLS.min(n - blk * COLS));
            let mut g = Mat::<T>::zeros(probe.len(), nj);
            matmul(
                g.as_mut(),
                Accum::Replace,
                rows.as_ref(),
                x.subrows(j0, nj).transpose(),
                T::of(1.0),
                Par::Seq,
            );
            // The pairs within `margin` of the running largest (a superset of those within
            // it of the overall largest; NaNs are passed over, as `f64::max` does).
            let mut best = f64::NEG_INFINITY;
            let mut near_best = Vec::new();
            let mut limit = 4096;
            for q in 0..nj {
                let col = super::exact::column(g.as_ref(), q);
                let rq = norms[j0 + q];
                for (r, (&rp, &gpq)) in probe_norms.iter().zip(col).enumerate() {
                    let d2 = T::d2(rp, rq, gpq);
                    // Ties add nothing when `margin = 0` (all rows equal would store every pair).
                    if d2 > best || (margin > 0.0 && d2 >= best - margin) {
                        best = best.max(d2);
                        near_best.push((d2, probe[r], j0 + q));
                        if near_best.len() > limit {
                            // Rising distances: drop those the running largest has passed.
                            near_best.retain(|c: &(f64, usize, usize)| c.0 >= best - margin);
                            if near_best.len() > cap {
                                return None;
                            }
                            limit = limit.max(2 * near_best.len());
                        }
                    }
                }
            }
            Some(near_best)
        })
        .collect::<Option<Vec<_>>>()?
        .into_iter()
        .flatten()
        .collect::<Vec<_>>();
    let best = candidates.iter().fold(f64::NEG_INFINITY, |m, c| m.max(c.0));
    candidates.retain(|c| c.0 >= best - margin);
    (candidates.len() <= cap).then_some(candidates)
}

/// The largest squared distance [`farthest_pairs_probe`] finds (its plain use: no margin, no
/// cap); `-inf` when it found none.
pub(super) fn farthest_pair_d2<T: Real>(x: MatRef<'_, T>, norms: &[T]) -> f64 {
    farthest_pairs_probe(x, norms, 0.0, usize::MAX)
        .into_iter()
        .flatten()
        .fold(f64::NEG_INFINITY, |m, c| m.max(c.0))
}
