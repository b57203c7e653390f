//! The portable build of the binning (every processor): a tile's columns binned in
//! branch-free chunks that the compiler vectorises, and the truncation rule every build's
//! scalar code bins by.

use super::*;

/// The bin of `t`, `ceil(t)` clamped to `[0, top]` (`top` a whole number; NaN gives 0), and
/// whether `t` lies within `guard` of a whole number, by one truncation and no rounding
/// instruction (on a processor without SSE4.1 `f64::ceil` is a library call per pair, which
/// made the portable build 6x slower than the AVX2 one): for `c = t` in `[0, top]` and
/// `f = c - trunc c`, `ceil c = trunc c + (f > 0)` and the distance to the nearest whole
/// number is `min(f, 1 - f)`, both exact. Outside `[0, top]` (by rounding, or when a
/// provisional bracket missed, which a second pass then corrects) `t` is near only within
/// `guard` of the ends, so that a miss does not fill the pairs set aside; NaN is never near.
#[inline(always)]
pub(super) fn bin_near(t: f64, top: f64, guard: f64) -> (u32, bool) {
    // Comparisons, not `f64::clamp`/`min`, so that the loop vectorises (NaN goes to 0).
    let c = if t > 0.0 { t } else { 0.0 };
    let c = if c < top { c } else { top };
    // SAFETY: 0 <= c <= top, and `bins` (`top`) is at most [`MAX_BINS`](super::MAX_BINS), so
    // `c` truncates to an `i32` (one vector instruction, where `as i32` adds the saturation's
    // checks).
    let i = unsafe { c.to_int_unchecked::<i32>() };
    let f = c - i as f64;
    let e = if f < 1.0 - f { f } else { 1.0 - f };
    let inside = t > -guard && t < top + guard;
    ((i + (f > 0.0) as i32) as u32, e < guard && inside)
}

/// [`bin_near`] in single precision.
#[inline(always)]
pub(super) fn bin_near32(t: f32, top: f32, guard: f32) -> (u32, bool) {
    let c = if t > 0.0 { t } else { 0.0 };
    let c = if c < top { c } else { top };
    // SAFETY: as in `bin_near`.
    let i = unsafe { c.to_int_unchecked::<i32>() };
    let f = c - i as f32;
    let e = if f < 1.0 - f { f } else { 1.0 - f };
    let inside = t > -guard && t < top + guard;
    ((i + (f > 0.0) as i32) as u32, e < guard && inside)
}

/// Bins one column of a tile (pairs `(p, q)` for the rows `p` of `ni`/`col` and one `q`),
/// returning the sums of `d` and `d^2` and updating the extremes of `d^2`. The column goes in
/// chunks of [`CHUNK`] pairs through a buffer, one simple loop per step (squared distances;
/// extremes, roots and sums; bins), so that each step vectorises with few live registers
/// (SSE2 has sixteen; one fused loop over eight lanes spilled its accumulators). A chunk with
/// a pair near an edge sets those pairs aside. A Gram distance below [`CLOSE`] of `rp + rq`
/// lost its digits to cancellation and is recomputed directly (rows `ex.i0 + k`, column `q`).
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
    const L: usize = 4;
    let b = p.bin;
    let top = b.bins as f64;
    let skip = (b.bins + 1) as u32;
    let (mut cs, mut cs2) = ([0.0f64; L], [0.0f64; L]);
    let (mut lo4, mut hi4) = ([*lo; L], [*hi; L]);
    let mut nan = lo.is_nan() || hi.is_nan();
    let mut d = [0.0f64; CHUNK];
    let mut idx = [0u32; CHUNK];
    for (k0, (ni, col)) in ni.chunks(CHUNK).zip(col.chunks(CHUNK)).enumerate() {
        let m = ni.len();
        let (d, idx) = (&mut d[..m], &mut idx[..m]);
        squared_distances(d, ni, col, rq, ex, k0 * CHUNK, q);
        // Extremes of d^2 (NaN tracked by `nan`: plain comparisons vectorise where `f64::min`
        // does not), then the roots and their sums, lane `l % L` by lane: in groups of `L`
        // (the chunks start on multiples of `L`), so that each lane's sums stay in a register.
        let mut roots = |j: usize, v: &mut f64| {
            let x = *v;
            nan |= x.is_nan();
            lo4[j] = if x < lo4[j] { x } else { lo4[j] };
            hi4[j] = if x > hi4[j] { x } else { hi4[j] };
            let r = (if x > 0.0 { x } else { 0.0 }).sqrt();
            cs[j] += r;
            cs2[j] += r * r;
            *v = r;
        };
        let mut groups = d.chunks_exact_mut(L);
        for g in &mut groups {
            for (j, v) in g.iter_mut().enumerate() {
                roots(j, v);
            }
        }
        for (j, v) in groups.into_remainder().iter_mut().enumerate() {
            roots(j, v);
        }
        // Bins, and whether a pair lies near an edge (one truncation for both).
        let mut near = false;
        for (i, &r) in idx.iter_mut().zip(d.iter()) {
            let (bin, close) = bin_near((r - b.min) * b.inv_delta, top, p.guard);
            near |= close;
            *i = bin;
        }
        if near {
            for (i, &r) in idx.iter_mut().zip(d.iter()) {
                if bin_near((r - b.min) * b.inv_delta, top, p.guard).1 {
                    if acc.side.len() < SIDE_CAP {
                        acc.side.push(r);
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
    }
    *lo = lo4.iter().fold(*lo, |a, &b| a.min(b));
    *hi = hi4.iter().fold(*hi, |a, &b| a.max(b));
    if nan {
        (*lo, *hi) = (f64::NAN, f64::NAN);
    }
    (cs.iter().sum(), cs2.iter().sum())
}

/// Pairs a step of [`bin_column`] handles at a time (a buffer on the stack).
pub(super) const CHUNK: usize = 64;

/// The squared distances of rows `ex.i0 + r0 ..` (squared norms `ni`, Gram entries `col`)
/// to column `q` (squared norm `rq`), branch-free, then the cancelled ones, below [`CLOSE`] of
/// `rp + rq`, recomputed directly: the values of `d2_checked`. Every `f64` pass that must
/// see the portable build's distances bit for bit (the area-weighted pass) takes them here.
#[inline(always)]
pub(super) fn squared_distances(
    d: &mut [f64],
    ni: &[f64],
    col: &[f64],
    rq: f64,
    ex: &Exact<'_>,
    r0: usize,
    q: usize,
) {
    let mut cancel = false;
    for ((v, &rp), &g) in d.iter_mut().zip(ni).zip(col) {
        let sum = rp + rq;
        *v = sum - 2.0 * g;
        cancel |= *v < CLOSE as f64 * sum;
    }
    if cancel {
        for (l, v) in d.iter_mut().enumerate() {
            if *v < CLOSE as f64 * (ni[l] + rq) {
                *v = ex.d2(ex.i0 + r0 + l, q);
            }
        }
    }
}

/// [`bin_column`] in `f32` arithmetic (distances, bins and guard tests in single precision;
/// sums in double), in groups of eight pairs that the compiler vectorises, with the
/// arithmetic of the AVX2 build lane for lane (`bin_column_avx2_f32`: a group with a
/// cancelled pair goes pair by pair, [`pairs_f32`], as there).
#[inline(always)]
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
    q: usize,
) -> (f64, f64) {
    const G: usize = 8;
    let b = p.bin;
    let (min, inv, top, guard) = (
        b.min as f32,
        b.inv_delta as f32,
        b.bins as f32,
        p.guard as f32,
    );
    let skip = (b.bins + 1) as u32;
    // Sums in four double lanes, lane `j` taking pairs `j` and `j + 4` of each group.
    let (mut cs, mut cs2) = ([0.0f64; 4], [0.0f64; 4]);
    let (mut lo8, mut hi8) = ([f32::INFINITY; G], [f32::NEG_INFINITY; G]);
    let (mut rs, mut rs2) = (0.0f64, 0.0f64);
    let was_nan = lo.is_nan() || hi.is_nan();
    let mut nan = false;
    let full = ni.len() / G * G;
    for (k, (ni, col)) in ni[..full]
        .chunks_exact(G)
        .zip(col[..full].chunks_exact(G))
        .enumerate()
    {
        let mut d = [0.0f32; G];
        let mut cancel = false;
        for l in 0..G {
            let sum = ni[l] + rq;
            d[l] = sum - 2.0 * col[l];
            cancel |= d[l] < CLOSE * sum;
        }
        if cancel {
            let (a, a2) = pairs_f32(acc, lanes, ni, col, rq, p, lo, hi, ex, ex.i0 + k * G, q);
            rs += a;
            rs2 += a2;
            continue;
        }
        for l in 0..G {
            let x = d[l];
            nan |= x.is_nan();
            lo8[l] = if x < lo8[l] { x } else { lo8[l] };
            hi8[l] = if x > hi8[l] { x } else { hi8[l] };
            d[l] = (if x > 0.0 { x } else { 0.0 }).sqrt();
        }
        for j in 0..4 {
            let (a, c) = (f64::from(d[j]), f64::from(d[j + 4]));
            cs[j] += a + c;
            cs2[j] += a * a + c * c;
        }
        let mut idx = [0u32; G];
        let mut near = false;
        for l in 0..G {
            let (i, close) = bin_near32((d[l] - min) * inv, top, guard);
            idx[l] = i;
            near |= close;
        }
        if near {
            for l in 0..G {
                if bin_near32((d[l] - min) * inv, top, guard).1 {
                    set_aside_f32(acc, d[l]);
                    idx[l] = skip;
                }
            }
        }
        for (l, &i) in idx.iter().enumerate() {
            // SAFETY: i <= bins + 1 < stride, and (l % 4) * stride + i < 4 * stride.
            unsafe { *lanes.get_unchecked_mut((l & 3) * stride + i as usize) += 1 };
        }
    }
    // `f64::min` drops a NaN: one met before or by a cancelled group is kept by `nan`.
    nan |= was_nan || lo.is_nan() || hi.is_nan();
    *lo = lo8.iter().fold(*lo, |a, &v| a.min(f64::from(v)));
    *hi = hi8.iter().fold(*hi, |a, &v| a.max(f64::from(v)));
    if nan {
        (*lo, *hi) = (f64::NAN, f64::NAN);
    }
    let (ts, ts2) = pairs_f32(
        acc,
        lanes,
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
    (
        cs.iter().sum::<f64>() + rs + ts,
        cs2.iter().sum::<f64>() + rs2 + ts2,
    )
}

/// [`bin_column_f32`] pair by pair (rows `p0 + k` of `ex`): a cancelled pair in double
/// precision, binned in double precision.
#[allow(clippy::too_many_arguments)]
pub(super) fn pairs_f32(
    acc: &mut Acc,
    lanes: &mut [u64],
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
            let d2 = ex.d2(p0 + k, q);
            nan |= d2.is_nan();
            *lo = lo.min(d2);
            *hi = hi.max(d2);
            let d = d2.max(0.0).sqrt();
            s += d;
            s2 += d * d;
            let (i, near) = bin_near((d - b.min) * b.inv_delta, b.bins as f64, p.guard);
            if near {
                set_aside(acc, d);
                lanes[b.bins + 1] += 1;
            } else {
                lanes[i as usize] += 1;
            }
            continue;
        }
        *lo = lo.min(d2 as f64);
        *hi = hi.max(d2 as f64);
        let d = d2.max(0.0).sqrt();
        s += d as f64;
        s2 += (d as f64) * (d as f64);
        let (i, near) = bin_near32((d - min) * inv, top, guard);
        if near {
            set_aside_f32(acc, d);
            lanes[b.bins + 1] += 1;
        } else {
            lanes[i as usize] += 1;
        }
    }
    if nan {
        (*lo, *hi) = (f64::NAN, f64::NAN);
    }
    (s, s2)
}
