//! The AVX2 build of the binning: a tile's columns from faer's product binned four (`f64`) or
//! eight (`f32`) pairs a step with the portable build's arithmetic. (The `f64` pass on AVX2
//! runs `certified.rs` instead; this build serves single precision and the certificate's
//! fallback.)

use super::*;
/// [`tile_body`] compiled for AVX2 and FMA.
///
/// # Safety
/// The processor must have AVX2 and FMA ([`Kernel::Avx2`] passed `check`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn tile_avx2<T: Real>(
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
pub(super) unsafe fn bin_column_avx2(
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

/// [`bin_column_f32`] in AVX2 intrinsics, eight pairs per step, the same arithmetic.
///
/// # Safety
/// As [`bin_column_avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn bin_column_avx2_f32(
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
                let (a, b2) = pairs_f32(
                    acc,
                    lanes,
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
        let (rs, rs2) = pairs_f32(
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
        (s + cs + rs, s2 + cs2 + rs2)
    }
}
