//! The double-precision exact pass at single-precision speed on AVX2 processors: Gram blocks
//! from `f32` products, binned with a certificate (the method of the AMX pass, with `f32`
//! operands instead of a bfloat16 split).
//!
//! The embedding is rounded to `f32` once per pass and each tile's Gram block is one faer
//! `f32` product. For a pair, `d2 = (r_p + r_q) - 2 g` in `f32` (with `r` the squared norms
//! rounded to `f32` and `g` the `f32` product) is within `eps (|x_p|^2 + |x_q|^2)` of the
//! `f64` distance ([`eps`]: the rounding of the coordinates, `2 u`, the summation of `dim`
//! products in any order, `gamma_dim`, and the `f32` roundings of the norms, their sum and
//! `d2`, `4.02 u`; 6.3e-6 at `dim = 99`). So the bin of a pair is known unless its distance is
//! within that error (or the `f32` rounding of `t = (d - min) / delta`) of a bin edge, could be
//! an extreme (below `lo` or above `hi`, [`Thresholds`]), or cancelled (below `1e-3` of the
//! norms): those pairs, well under one per cent, are recomputed directly in `f64` and binned
//! as the `f64` pass bins them. Counts and extremes are therefore those of `f64` distances; the
//! caller checks that a recomputed pair lies at or beyond each threshold (the certificate) and
//! otherwise runs the plain `f64` pass.
//!
//! Moments are summed in `f64` from `e2 = |x_p|^2 + |x_q|^2 - 2 g` with the norms in `f64`, the
//! root by one Newton step from the `f32` one (`d + (e2 - d^2) / 2d`, the reciprocal refined
//! once): within about 1e-10 of those of the `f64` pass on the test clouds.

use super::avx512::{cancelled as recompute, finish_tile, merge_lanes};
use super::{Acc, Block, Exact, Pass, Thresholds, CLOSE};
use faer::MatRef;
use std::arch::x86_64::*;

/// Absolute part of the bound (coordinates and products below `2^-126` lose relative accuracy).
const TINY: f32 = 1e-30;

/// Lanes per vector.
const L: usize = 8;

/// The embedding in single precision, with what the certificate needs.
pub(super) struct Single {
    /// Row-major `n x dim`, each value rounded to nearest `f32`.
    pub(super) data: Vec<f32>,
    /// `|x_p|^2` (of the `f64` rows) rounded to `f32`.
    norms: Vec<f32>,
    /// `|x_p|^2` in `f64`, for the moments.
    norms64: Vec<f64>,
    /// The bound of [`eps`].
    eps: f32,
}

impl Single {
    /// `x` (`dim` values a row, squared row norms `norms`) in single precision, or `None` when
    /// its scale lies outside the range where the bound holds without overflow or underflow
    /// (squared norms between `1e-20` and `1e20`; the embedding's are near 1).
    pub(super) fn new(x: &[f64], dim: usize, norms: &[f64]) -> Option<Single> {
        let (lo, hi) = norms
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        if dim == 0 || !(hi <= 1e20 && (lo >= 1e-20 || lo == 0.0) && hi >= 1e-20) {
            return None;
        }
        Some(Single {
            data: x.iter().map(|&v| v as f32).collect(),
            norms: norms.iter().map(|&v| v as f32).collect(),
            norms64: norms.to_vec(),
            eps: eps(dim),
        })
    }
}

/// The bound `|d2 - |x_p - x_q|^2| <= eps (|x_p|^2 + |x_q|^2)` for `dim` coordinates,
/// `u = 2^-24`.
///
/// Rounding the coordinates to `f32` changes each product by at most `(2 u + u^2) |a b|`;
/// summing `dim` rounded products in any order (faer's blocking and vector lanes) adds at
/// most `gamma_dim (1 + u)^2 sum |a b|`; with `sum |a_k b_k| <= |x_p| |x_q|` (Cauchy–Schwarz)
/// and `2 |x_p| |x_q| <= |x_p|^2 + |x_q|^2`, `2 g` is off by at most
/// `(2.0001 u + 1.0001 gamma_dim)` of the norms. The `f32` roundings of the norms, their sum
/// and `d2` (`|d2| <= 2 (|x_p|^2 + |x_q|^2)`) add `4.02 u`.
pub(super) fn eps(dim: usize) -> f32 {
    let u = f64::from(f32::EPSILON) / 2.0;
    let m = dim as f64;
    let gamma = m * u / (1.0 - m * u);
    (((2.0001 + 4.02) * u + 1.0001 * gamma) * (1.0 + 1e-6)) as f32
}

/// The certified pass over one tile whose `f32` Gram block (`ni x nj`, column-major) is `g`
/// (upper triangle only when `diagonal`), under `p`; `lanes` is per-thread scratch.
///
/// # Safety
/// The processor must have AVX2 and FMA; `s` is the embedding of `ex` in single precision and
/// `blk` lies inside it.
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn tile(
    acc: &mut Acc,
    ex: &Exact<'_>,
    s: &Single,
    g: MatRef<'_, f32>,
    blk: &Block,
    diagonal: bool,
    p: Pass,
    th: Thresholds,
    lanes: &mut Vec<u64>,
) {
    let n = s.norms.len();
    assert!(
        blk.i0 + blk.ni <= n
            && blk.j0 + blk.nj <= n
            && g.nrows() == blk.ni
            && g.ncols() == blk.nj
            && ex.data.len() == n * ex.dim,
        "tile outside the embedding"
    );
    let bn = p.bin;
    let stride = bn.bins + 2;
    lanes.clear();
    lanes.resize(L * stride, 0);
    let skip = (bn.bins + 1) as u32;
    // SAFETY (the whole body): loads read `L` values at `k + L <= rows <= ni` of the rows'
    // norms (inside `norms`, asserted above) and of a contiguous column of `g`; count
    // increments index `l * stride + i` with `l < L` and `i <= bins + 1 < stride`.
    unsafe {
        let (two, zero) = (_mm256_set1_ps(2.0), _mm256_setzero_ps());
        let (close, eps, tiny, ulps) = (
            _mm256_set1_ps(CLOSE),
            _mm256_set1_ps(s.eps),
            _mm256_set1_ps(TINY),
            _mm256_set1_ps(8.0 * f32::EPSILON / 2.0),
        );
        // Below one bin in 1e4 the f32 arithmetic of t itself is not trusted; the
        // provisional edges' guard band is added to it.
        let g0 = _mm256_set1_ps(p.guard.max(<f32 as super::Real>::GUARD_BINS) as f32);
        let (vmin, vinv, vtop) = (
            _mm256_set1_ps(bn.min as f32),
            _mm256_set1_ps(bn.inv_delta as f32),
            _mm256_set1_ps(bn.bins as f32),
        );
        let sign = _mm256_set1_ps(-0.0);
        let (vlo, vhi) = (_mm256_set1_ps(th.lo), _mm256_set1_ps(th.hi));
        let two64 = _mm256_set1_pd(2.0);
        let (mut vs, mut vs2) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut lohi = (f64::INFINITY, f64::NEG_INFINITY);
        let mut sums = (0.0f64, 0.0f64);
        let mut idx = [0u32; L];
        let np32 = s.norms.as_ptr().add(blk.i0);
        let np64 = s.norms64.as_ptr().add(blk.i0);
        for c in 0..blk.nj {
            let q = blk.j0 + c;
            let rows = if diagonal { c } else { blk.ni };
            let col = g
                .col(c)
                .try_as_col_major()
                .expect("contiguous tile")
                .as_slice();
            let gp = col.as_ptr();
            let vrq = _mm256_set1_ps(*s.norms.get_unchecked(q));
            let vrq64 = _mm256_set1_pd(*s.norms64.get_unchecked(q));
            let full = rows / L * L;
            for k in (0..full).step_by(L) {
                let rp = _mm256_loadu_ps(np32.add(k));
                let gv = _mm256_loadu_ps(gp.add(k));
                let sum = _mm256_add_ps(rp, vrq);
                let d2 = _mm256_fnmadd_ps(two, gv, sum);
                let err = _mm256_fmadd_ps(sum, eps, tiny);
                let d2c = _mm256_max_ps(d2, zero);
                let d = _mm256_sqrt_ps(d2c);
                let t = _mm256_mul_ps(_mm256_sub_ps(d, vmin), vinv);
                let r = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(t);
                let off = _mm256_andnot_ps(sign, _mm256_sub_ps(t, r));
                // Sure: (|off| - g0) d >= (err / d + 8 u d) inv d, multiplied out by d >= 0
                // (the error of d from that of d2, err / 2d, and the f32 roundings of the
                // root, of min and 1 / delta, of d - min and of t: 5 u d inv at most, as
                // d inv >= t), not a possible extreme, not cancelled. Ordered comparisons:
                // a NaN is never sure.
                let slack = _mm256_mul_ps(_mm256_sub_ps(off, g0), d);
                let bound = _mm256_mul_ps(_mm256_fmadd_ps(d2c, ulps, err), vinv);
                let floor = _mm256_max_ps(_mm256_mul_ps(close, sum), _mm256_add_ps(vlo, err));
                let sure = _mm256_and_ps(
                    _mm256_and_ps(
                        _mm256_cmp_ps::<_CMP_GE_OQ>(slack, bound),
                        _mm256_cmp_ps::<_CMP_GT_OQ>(d2, floor),
                    ),
                    _mm256_cmp_ps::<_CMP_LT_OQ>(_mm256_add_ps(d2, err), vhi),
                );
                let bin = _mm256_min_ps(_mm256_max_ps(_mm256_ceil_ps(t), zero), vtop);
                let bin = _mm256_blendv_ps(_mm256_set1_ps(skip as f32), bin, sure);
                _mm256_storeu_si256(idx.as_mut_ptr().cast(), _mm256_cvttps_epi32(bin));
                // Moments of the sure pairs in f64 (see the module header).
                let rcp = _mm256_rcp_ps(_mm256_add_ps(d, d));
                let rcp = _mm256_mul_ps(rcp, _mm256_fnmadd_ps(_mm256_add_ps(d, d), rcp, two));
                let halves = |v: __m256| {
                    [
                        _mm256_cvtps_pd(_mm256_castps256_ps128(v)),
                        _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v)),
                    ]
                };
                let (gs, ds, rs) = (halves(gv), halves(d), halves(rcp));
                let m = _mm256_castps_si256(sure);
                let masks = [
                    _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm256_castsi256_si128(m))),
                    _mm256_castsi256_pd(_mm256_cvtepi32_epi64(_mm256_extracti128_si256::<1>(m))),
                ];
                for e in 0..2 {
                    let rp64 = _mm256_loadu_pd(np64.add(k + 4 * e));
                    let e2 = _mm256_fnmadd_pd(two64, gs[e], _mm256_add_pd(rp64, vrq64));
                    let e2 = _mm256_max_pd(e2, _mm256_setzero_pd());
                    let step = _mm256_mul_pd(_mm256_fnmadd_pd(ds[e], ds[e], e2), rs[e]);
                    let root = _mm256_add_pd(ds[e], step);
                    vs = _mm256_add_pd(vs, _mm256_and_pd(root, masks[e]));
                    vs2 = _mm256_add_pd(vs2, _mm256_and_pd(e2, masks[e]));
                }
                for (l, &i) in idx.iter().enumerate() {
                    *lanes.get_unchecked_mut(l * stride + i as usize) += 1;
                }
                let unsure = !_mm256_movemask_ps(sure) & 0xff;
                if unsure != 0 {
                    recompute(
                        acc,
                        lanes,
                        ex,
                        p,
                        (blk.i0 + k, q),
                        unsure as u32,
                        &mut lohi,
                        &mut sums,
                    );
                }
            }
            // The last rows % 8 pairs of the column, directly.
            if full < rows {
                let tail = (1u32 << (rows - full)) - 1;
                recompute(
                    acc,
                    lanes,
                    ex,
                    p,
                    (blk.i0 + full, q),
                    tail,
                    &mut lohi,
                    &mut sums,
                );
            }
        }
        merge_lanes(acc, lanes, stride, L);
        let mut out = [0.0f64; 4];
        _mm256_storeu_pd(out.as_mut_ptr(), vs);
        let s1: f64 = out.iter().sum();
        _mm256_storeu_pd(out.as_mut_ptr(), vs2);
        let s2: f64 = out.iter().sum();
        finish_tile(acc, lohi.0, lohi.1, sums.0 + s1, sums.1 + s2, p);
    }
}
