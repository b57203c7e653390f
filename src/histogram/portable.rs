//! The portable build of the binning (every processor): a tile's columns binned pair by pair,
//! in branch-free chunks that the compiler vectorises, and the truncation rule every build's
//! scalar code bins by.

use super::*;
/// `ceil(t)` clamped to `[0, top]` (`top` a whole number; NaN gives 0), by truncation: on a
/// processor without SSE4.1 `f64::ceil` is a library call per pair, which made the portable
/// build 6x slower than the AVX2 one.
#[inline(always)]
pub(super) fn ceil_bin(t: f64, top: f64) -> usize {
    // `bins` is at most 100000 (config), so `i32` holds every bin; its conversion is one
    // instruction (and a vector one), where `usize`'s is a branchy sequence.
    let c = t.clamp(0.0, top);
    let i = c as i32;
    (i + ((i as f64) < c) as i32) as usize
}

/// [`ceil_bin`] in single precision.
#[inline(always)]
pub(super) fn ceil_bin32(t: f32, top: f32) -> usize {
    let c = t.clamp(0.0, top);
    let i = c as i32;
    (i + ((i as f32) < c) as i32) as usize
}

/// `|t - round(t)|`, the distance to the nearest whole number, exactly (`t - trunc(t)` and
/// `1 - f` for `f >= 1/2` are exact), without a rounding instruction (see [`ceil_bin`]).
#[inline(always)]
pub(super) fn edge_distance(t: f64) -> f64 {
    let a = t.abs();
    // Far beyond any bin (and NaN) the distance stays large (NaN).
    let f = a - (a.min(1e9) as i32) as f64;
    f.min(1.0 - f).abs()
}

/// [`edge_distance`] in single precision.
#[inline(always)]
pub(super) fn edge_distance32(t: f32) -> f32 {
    let a = t.abs();
    let f = a - (a.min(1e7) as i32) as f32;
    f.min(1.0 - f).abs()
}

/// Bins one column of a tile (pairs `(p, q)` for the rows `p` of `ni`/`col` and one `q`),
/// returning the sums of `d` and `d^2` and updating the extremes of `d^2`. Written as chunks of
/// eight independent lanes so that it vectorises; a chunk with a pair near an edge is redone
/// pair by pair to set those pairs aside. A Gram distance below [`CLOSE`] of `rp + rq` lost
/// its digits to cancellation and is recomputed directly (rows `ex.i0 + k`, column `q`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn bin_column(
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

/// [`bin_column`] in `f32` arithmetic (distances, bins and guard tests in single precision;
/// sums in double), pair by pair.
#[allow(clippy::too_many_arguments)]
pub(super) fn bin_column_f32(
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
