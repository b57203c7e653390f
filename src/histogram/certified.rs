//! The double-precision exact pass at single-precision speed on AVX2 and AVX-512 processors:
//! a register-blocked `f32` Gram product fused with a certified binning (the method of the AMX
//! pass, with `f32` operands instead of a bfloat16 split, and the register blocking of the
//! fused AVX-512 pass).
//!
//! The embedding is rounded to `f32` once per pass and packed in panels of eight rows ([`tile`],
//! AVX2) or sixteen ([`tile512`], AVX-512), k-major. On AVX2 a block of 24 rows (three row
//! vectors) by 4 columns is one product of twelve accumulators that stay in registers (per
//! step: three row loads, four broadcasts, twelve FMAs; the count increments of the previous
//! block issued one a step beside them); on AVX-512 a block of 48 rows by 8 columns, 24
//! accumulators (the product of the fused `f32` pass, `avx512::gram_f32`). Its squared
//! distances are binned before they leave the registers: no product tile is written to memory
//! and read back, which is what kept the faer-product build of this pass at 1.6x its `f32`
//! floor. Both builds decide each pair by one test, [`certify`], written once over the two
//! builds' intrinsics ([`Lanes`]).
//!
//! For a pair, `d2 = (r_p + r_q) - 2 g` in `f32` (with `r` the squared norms rounded to `f32`
//! and `g` the `f32` product) is within `EPS_ROUNDING (|x_p|^2 + |x_q|^2) + rho_p + rho_q` of
//! the `f64` distance: the rounding of the coordinates, `2 u`, and the `f32` roundings of the
//! norms, their sum and `d2`, `4.02 u` ([`EPS_ROUNDING`]), plus the error of the FMA chain,
//! bounded per row ([`summation_error`]: `rho_p = u (1 + gamma_dim) sum_k m_k x_pk^2`, with
//! `m_k` the partial sums that hold term `k`). The coordinates are summed in ascending order
//! of their energy, so that the large ones, the first modes of a heat-filtered embedding,
//! have small `m_k` (against the order-free bound `gamma_dim (|x_p|^2 + |x_q|^2)`, [`eps`],
//! which the probes' faer products keep). And the smallest coordinates, as long as their
//! energies add up to at most `EPS_ROUNDING` of the total, are left out of the product: the
//! norms stay whole, so leaving out `t_p` and `t_q` moves `d2` by `2 <t_p, t_q>`, at most
//! `|t_p|^2 + |t_q|^2`, which each row's `rho` takes in. So the bin of a pair is known unless
//! its distance is within that error (or the `f32` rounding of `t = (d - min) / delta`) of a
//! bin edge, or could be an extreme (below `lo` or above `hi`, [`Thresholds`]): those pairs
//! are recomputed directly in `f64` and binned as the `f64` pass bins them. On the 51.2k
//! torus (heat filter, 99 coordinates) the product keeps 78 coordinates, and 0.046 % of the
//! 1.31 G pairs are recomputed (0.60 M; 1.40 M, 0.107 %, with the order-free bound and all
//! 99 coordinates): the pass takes about 12 % less time. The distance's error is
//! the squared distance's bound `e` over `d`, and over `1.7 d` once `d2 >= 2 e`
//! ([`ROOT_ERROR`]; this cut the recomputed pairs by a third). (Close pairs, whose Gram
//! distance cancels, need no test of their own: the bound is absolute, so their bin is in
//! doubt, and they are recomputed, only when it is.) Counts and extremes are therefore those of
//! `f64` distances; the caller checks that a recomputed pair lies at or beyond each threshold
//! (the certificate) and otherwise runs the plain `f64` pass. The bracket's guess takes the
//! same route: the farthest-pairs probe on `f32` products with its candidates recomputed in
//! `f64` ([`Single::farthest`]), then this kernel over the near tiles with the probes' values
//! as thresholds, so that every pair that could be an extreme is recomputed.
//!
//! Moments: each block's `f32` distances of the sure pairs and their squares are summed in
//! `f32` (at most twelve terms a lane, 24 on AVX-512), the blocks and the recomputed pairs in
//! `f64`. These are the moments of the `f32` distances: on 30 random clouds (dimension 7 to 87)
//! the mean was within 1.6e-8 of the `f64` pass's and the standard deviation within 1.6e-6
//! (a block's `f32` sum of squares is off by up to about `12 u`, and the variance,
//! `E d^2 - mean^2`, multiplies that by `E d^2 / var`; the earlier bound and order of the
//! sums gave the same). A
//! per-pair `f64` Newton step on the root (`d + (e2 - d^2) / 2d` with `e2` from the `f64`
//! norms) would make them as accurate as the `f64` pass's, at about a fifth of the pass more on
//! the EPYC (its binning took 0.83 of the product's time in the profile, against 0.54 without
//! it).

use super::avx512::{self, cancelled as recompute, drain, finish_tile, first, merge_lanes, pack};
use super::probe::farthest_pairs_probe;
use super::{Acc, Block, Exact, Pass, Thresholds};
use std::arch::x86_64::*;

/// Absolute part of the bound (coordinates and products below `2^-126` lose relative accuracy).
const TINY: f32 = 1e-30;

/// The error of a root from that of its square, away from zero: for `a >= 2 e` and
/// `|a - b| <= e` (`b >= 0`), `|sqrt a - sqrt b| = |a - b| / (sqrt a + sqrt b) <= e / ((1 +
/// sqrt(1/2)) sqrt a) < 0.586 e / sqrt a`, as `sqrt b >= sqrt(a - e) >= sqrt(a / 2)`. Below
/// `2 e` the bound `e / sqrt a` (`sqrt b >= 0`) serves. Rounded up to leave room for the `f32`
/// product by it.
pub(super) const ROOT_ERROR: f32 = 0.5858 * (1.0 + 1e-3);

/// Lanes per vector.
const L: usize = 8;
/// Row vectors per register block.
const V: usize = 3;
/// Columns per register block (one broadcast each per step).
const NR: usize = 4;
/// Rows per register block.
const MR: usize = V * L;

/// Rows per register block of the AVX-512 build ([`tile512`]: three row vectors of sixteen).
const MR512: usize = avx512::V * 16;

/// The embedding in single precision, packed for the fused product, with what the
/// certificate needs.
pub(super) struct Single {
    /// Row-major `n x dim`, each value rounded to nearest `f32`, the coordinates in ascending
    /// order of energy (for the probes).
    data: Vec<f32>,
    /// The last `kept` coordinates of each row in panels of `width` rows, k-major ([`pack`]),
    /// then the zero panels a register block's loads past the last row read.
    packed: Vec<f32>,
    /// Rows per panel: eight for the AVX2 build, sixteen for the AVX-512 one.
    width: usize,
    n: usize,
    dim: usize,
    /// Coordinates in the fused product (the largest `kept` of the `dim`).
    kept: usize,
    /// `|x_p|^2` (of the `f64` rows) rounded to `f32`, then zeros (a block's loads past the
    /// last row stay inside).
    norms: Vec<f32>,
    /// The bound of [`eps`], for products summed in any order (the probes').
    eps: f32,
    /// `rho_p` of [`summation_error`] for each row (the fused products' summation error, the
    /// coordinates in the packed order), then zeros as for `norms`.
    rho: Vec<f32>,
}

impl Single {
    /// `x` (`dim` values a row, squared row norms `norms`) in single precision, packed in
    /// panels of `width` rows (8 for [`tile`], 16 for [`tile512`]), or `None` when its scale
    /// lies outside the range where the bound holds without overflow or underflow (squared
    /// norms between `1e-20` and `1e20`; the embedding's are near 1).
    pub(super) fn new(x: &[f64], dim: usize, norms: &[f64], width: usize) -> Option<Single> {
        assert!(width == L || width == 16, "panels of 8 or 16 rows");
        let (lo, hi) = norms
            .iter()
            .fold((f64::INFINITY, 0.0f64), |(a, b), &v| (a.min(v), b.max(v)));
        if dim == 0 || !(hi <= 1e20 && (lo >= 1e-20 || lo == 0.0) && hi >= 1e-20) {
            return None;
        }
        // The coordinates in ascending order of their energy (`sum_p x_pk^2`), so that the
        // fused products add the largest last and their rounding errors stay small
        // ([`summation_error`]); distances do not depend on the order.
        let mut energy = vec![0.0f64; dim];
        for row in x.chunks_exact(dim) {
            for (e, &v) in energy.iter_mut().zip(row) {
                *e += v * v;
            }
        }
        let mut order: Vec<usize> = (0..dim).collect();
        order.sort_by(|&a, &b| energy[a].total_cmp(&energy[b]).then(a.cmp(&b)));
        // The smallest coordinates, while their energies add up to at most `EPS_ROUNDING` of
        // the total, are left out of the product: a row's left-out part `t_p` changes the
        // product by `<t_p, t_q>`, which its bound takes in ([`summation_error`]). On
        // heat-filtered embeddings that is about a fifth of the coordinates (the last modes'
        // weights are below 1e-8 of the first's); on flat ones, none.
        let budget = EPS_ROUNDING * energy.iter().sum::<f64>();
        let (mut dropped, mut spent) = (0, 0.0);
        while dropped + 1 < dim && spent + energy[order[dropped]] <= budget {
            spent += energy[order[dropped]];
            dropped += 1;
        }
        let kept = dim - dropped;
        let x32: Vec<f32> = x
            .chunks_exact(dim)
            .flat_map(|row| order.iter().map(move |&k| row[k] as f32))
            .collect();
        let product: Vec<f32> = x32
            .chunks_exact(dim)
            .flat_map(|row| row[dropped..].iter().copied())
            .collect();
        let pad = MR.max(MR512);
        let rho = x32
            .chunks_exact(dim)
            .zip(x.chunks_exact(dim))
            .map(|(row32, row)| {
                let tail: f64 = order[..dropped].iter().map(|&k| row[k] * row[k]).sum();
                summation_error(&row32[dropped..], tail)
            })
            .chain(std::iter::repeat_n(0.0, pad));
        Some(Single {
            // Both builds block three row vectors (`V == avx512::V`).
            packed: pack(&product, kept, width, V - 1),
            rho: rho.collect(),
            data: x32,
            width,
            n: norms.len(),
            dim,
            kept,
            norms: norms
                .iter()
                .map(|&v| v as f32)
                .chain(std::iter::repeat_n(0.0, pad))
                .collect(),
            eps: eps(dim),
        })
    }

    /// Rows of the embedding.
    fn n(&self) -> usize {
        self.n
    }

    /// The farthest-pairs probe ([`farthest_pairs_probe`]) on `f32` products, its largest
    /// squared distance recomputed directly in `f64` (`ex`): every pair within twice the bound
    /// of the largest `f32` one is recomputed, and the largest true one is among them (its
    /// `f32` value is at most the bound below its true one, the largest `f32` one at most the
    /// bound above its own). `None` when too many pairs are that close.
    pub(super) fn farthest(&self, ex: &Exact<'_>) -> Option<f64> {
        let n = self.n();
        let x = faer::MatRef::from_row_major_slice(&self.data, n, self.dim);
        let top = self.norms[..n].iter().fold(0.0f32, |m, &v| m.max(v));
        let margin = 2.1 * f64::from(self.eps) * 2.0 * f64::from(top);
        let pairs = farthest_pairs_probe(x, &self.norms[..n], margin, 1 << 16)?;
        Some(
            pairs
                .iter()
                .map(|&(_, p, q)| ex.d2(p, q))
                .fold(f64::NEG_INFINITY, f64::max),
        )
    }
}

/// The bound `|d2 - |x_p - x_q|^2| <= eps (|x_p|^2 + |x_q|^2)` for `dim` coordinates,
/// `u = 2^-24`, whatever the order in which the products are summed (the probes' faer
/// products).
///
/// Rounding the coordinates to `f32` changes each product by at most `(2 u + u^2) |a b|`;
/// summing `dim` products in any order, rounded one by one or fused, adds at most
/// `gamma_dim (1 + u)^2 sum |a b|`; with `sum |a_k b_k| <= |x_p| |x_q|` (Cauchy–Schwarz)
/// and `2 |x_p| |x_q| <= |x_p|^2 + |x_q|^2`, `2 g` is off by at most
/// `(2.0001 u + 1.0001 gamma_dim)` of the norms. The `f32` roundings of the norms, their sum
/// and `d2` (`|d2| <= 2 (|x_p|^2 + |x_q|^2)`) add `4.02 u`.
pub(super) fn eps(dim: usize) -> f32 {
    let u = f64::from(f32::EPSILON) / 2.0;
    let m = dim as f64;
    let gamma = m * u / (1.0 - m * u);
    (EPS_ROUNDING + 1.0001 * gamma * (1.0 + 1e-6)) as f32
}

/// The part of [`eps`] that does not depend on the summation: the coordinates' rounding and
/// the `f32` arithmetic of the norms and of `d2`, `(2.0001 + 4.02) u`. The fused kernels'
/// bound is `EPS_ROUNDING (|x_p|^2 + |x_q|^2) + rho_p + rho_q` ([`summation_error`]).
const EPS_ROUNDING: f64 = (2.0001 + 4.02) * (f32::EPSILON as f64 / 2.0) * (1.0 + 1e-6);

/// `rho_p` for row `a` (the `f32` coordinates of the product, in the order the fused kernels
/// sum them) whose left-out coordinates have squared norm `tail`. With one FMA chain per
/// pair, `s_k = fl(s_(k-1) + a_k b_k)` is off by at most `u |s_k|` and `|s_k| <= (1 + u)^k
/// sum_(j <= k) |a_j b_j|`, so the product is off by at most `u (1 + gamma_m) sum_j m_j
/// |a_j b_j|` over its `m` terms, with `m_j = m - j` (0-based: the partial sums that hold term
/// `j`); by `|a_j b_j| <= (a_j^2 + b_j^2) / 2` twice the product is off by at most `rho_a +
/// rho_b` with `rho_a = u (1 + gamma_m) sum_j m_j a_j^2`. Leaving out coordinates `t_a` and
/// `t_b` changes twice the product by `2 <t_a, t_b>`, at most `|t_a|^2 + |t_b|^2`: `tail` is
/// added. With the coordinates in ascending order of energy the large ones have small `m_j`:
/// on heat-filtered embeddings, whose weights fall by orders of magnitude, `rho` is a small
/// fraction of `gamma_dim |a|^2`, the bound of a summation in any order, and fewer pairs are
/// recomputed. Rounded up (the factor `1 + 1e-6` covers the `f64` sums and the rounding to
/// `f32`), plus half of [`TINY`] (the products below `2^-126`).
fn summation_error(a: &[f32], tail: f64) -> f32 {
    let u = f64::from(f32::EPSILON) / 2.0;
    let m = a.len() as f64;
    let gamma = m * u / (1.0 - m * u);
    let r: f64 = a
        .iter()
        .enumerate()
        .map(|(j, &v)| (a.len() - j) as f64 * f64::from(v) * f64::from(v))
        .sum();
    ((u * (1.0 + gamma) * r + tail) * (1.0 + 1e-6) + f64::from(TINY) / 2.0) as f32
}

/// One register of `f32` pairs as the certificate sees it, in the two builds' intrinsics:
/// AVX2's `__m256` (eight lanes, a mask is a vector of all-ones lanes) and AVX-512's `__m512`
/// (sixteen, a mask is a `k` register). The test itself, [`certify`], is written once over
/// these, so both builds decide every pair by the same arithmetic, lane for lane.
///
/// # Safety
/// Every method is an intrinsic of its build: it may run only where the processor has that
/// build's features (AVX2 and FMA; AVX-512 F/DQ/VL), as in [`tile`] and [`tile512`], which
/// inline them.
trait Lanes: Copy {
    type Mask: Copy;
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn splat(v: f32) -> Self;
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn add(self, o: Self) -> Self;
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn sub(self, o: Self) -> Self;
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn mul(self, o: Self) -> Self;
    /// `self * a + b`, fused.
    ///
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn mul_add(self, a: Self, b: Self) -> Self;
    /// `b - self * a`, fused.
    ///
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn neg_mul_add(self, a: Self, b: Self) -> Self;
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn max(self, o: Self) -> Self;
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn sqrt(self) -> Self;
    /// `|t - round(t)|` (ties to even), exactly.
    ///
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn edge_distance(self) -> Self;
    /// Ordered `>=` (false with a NaN).
    ///
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn ge(self, o: Self) -> Self::Mask;
    /// Ordered `>`.
    ///
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn gt(self, o: Self) -> Self::Mask;
    /// Ordered `<`.
    ///
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn lt(self, o: Self) -> Self::Mask;
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask;
    /// `if m { a } else { b }` lane by lane.
    ///
    /// # Safety
    /// The build's features (trait doc).
    unsafe fn select(m: Self::Mask, a: Self, b: Self) -> Self;
}

impl Lanes for __m256 {
    type Mask = __m256;
    #[inline(always)]
    unsafe fn splat(v: f32) -> Self {
        unsafe { _mm256_set1_ps(v) }
    }
    #[inline(always)]
    unsafe fn add(self, o: Self) -> Self {
        unsafe { _mm256_add_ps(self, o) }
    }
    #[inline(always)]
    unsafe fn sub(self, o: Self) -> Self {
        unsafe { _mm256_sub_ps(self, o) }
    }
    #[inline(always)]
    unsafe fn mul(self, o: Self) -> Self {
        unsafe { _mm256_mul_ps(self, o) }
    }
    #[inline(always)]
    unsafe fn mul_add(self, a: Self, b: Self) -> Self {
        unsafe { _mm256_fmadd_ps(self, a, b) }
    }
    #[inline(always)]
    unsafe fn neg_mul_add(self, a: Self, b: Self) -> Self {
        unsafe { _mm256_fnmadd_ps(self, a, b) }
    }
    #[inline(always)]
    unsafe fn max(self, o: Self) -> Self {
        unsafe { _mm256_max_ps(self, o) }
    }
    #[inline(always)]
    unsafe fn sqrt(self) -> Self {
        unsafe { _mm256_sqrt_ps(self) }
    }
    #[inline(always)]
    unsafe fn edge_distance(self) -> Self {
        unsafe {
            let r = _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(self);
            _mm256_andnot_ps(_mm256_set1_ps(-0.0), _mm256_sub_ps(self, r))
        }
    }
    #[inline(always)]
    unsafe fn ge(self, o: Self) -> Self::Mask {
        unsafe { _mm256_cmp_ps::<_CMP_GE_OQ>(self, o) }
    }
    #[inline(always)]
    unsafe fn gt(self, o: Self) -> Self::Mask {
        unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self, o) }
    }
    #[inline(always)]
    unsafe fn lt(self, o: Self) -> Self::Mask {
        unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(self, o) }
    }
    #[inline(always)]
    unsafe fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask {
        unsafe { _mm256_and_ps(a, b) }
    }
    #[inline(always)]
    unsafe fn select(m: Self::Mask, a: Self, b: Self) -> Self {
        unsafe { _mm256_blendv_ps(b, a, m) }
    }
}

impl Lanes for __m512 {
    type Mask = __mmask16;
    #[inline(always)]
    unsafe fn splat(v: f32) -> Self {
        unsafe { _mm512_set1_ps(v) }
    }
    #[inline(always)]
    unsafe fn add(self, o: Self) -> Self {
        unsafe { _mm512_add_ps(self, o) }
    }
    #[inline(always)]
    unsafe fn sub(self, o: Self) -> Self {
        unsafe { _mm512_sub_ps(self, o) }
    }
    #[inline(always)]
    unsafe fn mul(self, o: Self) -> Self {
        unsafe { _mm512_mul_ps(self, o) }
    }
    #[inline(always)]
    unsafe fn mul_add(self, a: Self, b: Self) -> Self {
        unsafe { _mm512_fmadd_ps(self, a, b) }
    }
    #[inline(always)]
    unsafe fn neg_mul_add(self, a: Self, b: Self) -> Self {
        unsafe { _mm512_fnmadd_ps(self, a, b) }
    }
    #[inline(always)]
    unsafe fn max(self, o: Self) -> Self {
        unsafe { _mm512_max_ps(self, o) }
    }
    #[inline(always)]
    unsafe fn sqrt(self) -> Self {
        unsafe { _mm512_sqrt_ps(self) }
    }
    #[inline(always)]
    unsafe fn edge_distance(self) -> Self {
        // `vreduceps` gives `t - round(t)` in one instruction (AVX-512 DQ).
        unsafe {
            _mm512_abs_ps(_mm512_reduce_ps::<
                { _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC },
            >(self))
        }
    }
    #[inline(always)]
    unsafe fn ge(self, o: Self) -> Self::Mask {
        unsafe { _mm512_cmp_ps_mask::<_CMP_GE_OQ>(self, o) }
    }
    #[inline(always)]
    unsafe fn gt(self, o: Self) -> Self::Mask {
        unsafe { _mm512_cmp_ps_mask::<_CMP_GT_OQ>(self, o) }
    }
    #[inline(always)]
    unsafe fn lt(self, o: Self) -> Self::Mask {
        unsafe { _mm512_cmp_ps_mask::<_CMP_LT_OQ>(self, o) }
    }
    #[inline(always)]
    unsafe fn and(a: Self::Mask, b: Self::Mask) -> Self::Mask {
        a & b
    }
    #[inline(always)]
    unsafe fn select(m: Self::Mask, a: Self, b: Self) -> Self {
        unsafe { _mm512_mask_mov_ps(b, m, a) }
    }
}

/// The pass's constants in every lane: the bounds' factors, the bracket and the thresholds.
#[derive(Clone, Copy)]
struct Consts<V> {
    two: V,
    zero: V,
    eps: V,
    ulps: V,
    g0: V,
    min: V,
    inv: V,
    lo: V,
    hi: V,
    root: V,
}

impl<V: Lanes> Consts<V> {
    /// # Safety
    /// The build's features ([`Lanes`]).
    #[inline(always)]
    unsafe fn new(p: Pass, th: Thresholds) -> Self {
        unsafe {
            Consts {
                two: V::splat(2.0),
                zero: V::splat(0.0),
                eps: V::splat(EPS_ROUNDING as f32),
                ulps: V::splat(8.0 * f32::EPSILON / 2.0),
                // Below one bin in 1e4 the f32 arithmetic of t itself is not trusted; the
                // provisional edges' guard band is added to it.
                g0: V::splat(p.guard.max(<f32 as super::Real>::GUARD_BINS) as f32),
                min: V::splat(p.bin.min as f32),
                inv: V::splat(p.bin.inv_delta as f32),
                lo: V::splat(th.lo),
                hi: V::splat(th.hi),
                root: V::splat(ROOT_ERROR),
            }
        }
    }
}

/// The certificate of one register of pairs (module header): from `sum = r_p + r_q`, the
/// product `g` and `rho = rho_p + rho_q`, the distance `d`, its position `t = (d - min) /
/// delta` in bins and the lanes that are sure: their bin is certain (they lie farther from
/// an edge than their error) and they cannot be an extreme (strictly between the
/// thresholds). The caller masks out lanes that are not pairs of its block; the others are
/// recomputed in `f64`.
///
/// Sure: `(|off| - g0) d >= (err_d + 8 u d^2) inv`, the test `|off| - g0 >= (err_d / d + 8 u
/// d) inv` multiplied out by `d >= 0`: the error of `d` from that of `d2` is at most `err /
/// d`, as `|sqrt a - sqrt b| <= |a - b| / sqrt a`, and `0.586 err / d` once `d2 >= 2 err`
/// ([`ROOT_ERROR`]); the `f32` roundings of the root, of `min` and `1 / delta`, of `d - min`
/// and of `t` add `5 u d inv` at most, as `d inv >= t`. A cancelled pair needs no test of its
/// own: the bound is absolute, so a close pair is only in doubt when its bin is. Ordered
/// comparisons: a NaN is never sure.
///
/// # Safety
/// The build's features ([`Lanes`]).
#[inline(always)]
unsafe fn certify<V: Lanes>(k: &Consts<V>, sum: V, g: V, rho: V) -> (V, V, V::Mask) {
    unsafe {
        let d2 = k.two.neg_mul_add(g, sum);
        let err = sum.mul_add(k.eps, rho);
        let d2c = d2.max(k.zero);
        let d = d2c.sqrt();
        let t = d.sub(k.min).mul(k.inv);
        let off = t.edge_distance();
        let far = d2.ge(err.add(err));
        let err_d = V::select(far, err.mul(k.root), err);
        let slack = off.sub(k.g0).mul(d);
        let bound = d2c.mul_add(k.ulps, err_d).mul(k.inv);
        let sure = V::and(
            V::and(slack.ge(bound), d2.gt(k.lo.add(err))),
            d2.add(err).lt(k.hi),
        );
        (d, t, sure)
    }
}

/// `g[c * V + v] = sum_k a_v[k] b_c[k]` over `dim >= 1` steps, for the three row vectors
/// `a_v` at `ap + v * panel` values and the four columns at `bp` (both advancing eight values
/// a step), issuing one pending increment of `pend[..npend]` a step. In assembly so that the
/// twelve accumulators stay in registers (the compiler spills some of them): per step three
/// row loads, four broadcasts, twelve FMAs.
///
/// # Safety
/// The processor has AVX2 and FMA; `ap` (three row vectors `panel` values apart) and `bp`
/// are readable for `dim` steps of eight values; `pend[..npend]` index inside `lanes`.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn gram(
    ap: *const f32,
    panel: usize,
    bp: *const f32,
    dim: usize,
    lanes: *mut u64,
    pend: *const u32,
    npend: &mut usize,
) -> [__m256; V * NR] {
    let mut g = [_mm256_setzero_ps(); V * NR];
    debug_assert!(dim >= 1);
    // SAFETY: the loads stay inside the rows and columns the caller vouches for, and each
    // increment's index is a pending one.
    unsafe {
        std::arch::asm!(
            "2:",
            "vmovups ymm12, [{a}]",
            "vmovups ymm13, [{a} + {pa}]",
            "vmovups ymm14, [{a} + {pa}*2]",
            "vbroadcastss ymm15, dword ptr [{b}]",
            "vfmadd231ps ymm0, ymm12, ymm15",
            "vfmadd231ps ymm1, ymm13, ymm15",
            "vfmadd231ps ymm2, ymm14, ymm15",
            "vbroadcastss ymm15, dword ptr [{b} + 4]",
            "vfmadd231ps ymm3, ymm12, ymm15",
            "vfmadd231ps ymm4, ymm13, ymm15",
            "vfmadd231ps ymm5, ymm14, ymm15",
            "vbroadcastss ymm15, dword ptr [{b} + 8]",
            "vfmadd231ps ymm6, ymm12, ymm15",
            "vfmadd231ps ymm7, ymm13, ymm15",
            "vfmadd231ps ymm8, ymm14, ymm15",
            "vbroadcastss ymm15, dword ptr [{b} + 12]",
            "vfmadd231ps ymm9, ymm12, ymm15",
            "vfmadd231ps ymm10, ymm13, ymm15",
            "vfmadd231ps ymm11, ymm14, ymm15",
            "test {np}, {np}",
            "jz 3f",
            "dec {np}",
            "mov {t:e}, dword ptr [{pend} + {np}*4]",
            "inc qword ptr [{lanes} + {t}*8]",
            "3:",
            "add {a}, 32",
            "add {b}, 32",
            "dec {k}",
            "jnz 2b",
            a = inout(reg) ap => _,
            pa = in(reg) panel * 4,
            b = inout(reg) bp => _,
            k = inout(reg) dim => _,
            np = inout(reg) *npend,
            pend = in(reg) pend,
            lanes = in(reg) lanes,
            t = out(reg) _,
            inout("ymm0") g[0],
            inout("ymm1") g[1],
            inout("ymm2") g[2],
            inout("ymm3") g[3],
            inout("ymm4") g[4],
            inout("ymm5") g[5],
            inout("ymm6") g[6],
            inout("ymm7") g[7],
            inout("ymm8") g[8],
            inout("ymm9") g[9],
            inout("ymm10") g[10],
            inout("ymm11") g[11],
            out("ymm12") _,
            out("ymm13") _,
            out("ymm14") _,
            out("ymm15") _,
            options(nostack),
        );
    }
    g
}

/// The certified pass over one tile (`blk`, upper triangle only when `diagonal`) of the
/// embedding `ex`, whose single-precision image is `s`, under `p`; `lanes` is per-thread
/// scratch.
///
/// # Safety
/// The processor must have AVX2 and FMA; `s` is the embedding of `ex` in single precision.
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn tile(
    acc: &mut Acc,
    ex: &Exact<'_>,
    s: &Single,
    blk: &Block,
    diagonal: bool,
    p: Pass,
    th: Thresholds,
    lanes: &mut Vec<u64>,
) {
    let (n, dim) = (s.n(), s.kept);
    // Blocks start on panels, and their columns lie in one panel.
    assert!(
        blk.i0.is_multiple_of(L)
            && blk.j0.is_multiple_of(NR)
            && blk.ni >= 1
            && blk.nj >= 1
            && blk.i0 + blk.ni <= n
            && blk.j0 + blk.nj <= n
            && s.width == L
            && s.packed.len() == (n.div_ceil(L) + V - 1) * dim * L
            && s.norms.len() >= n + MR
            && s.rho.len() >= n + MR
            && ex.data.len() == n * s.dim,
        "tile outside the embedding"
    );
    let bn = p.bin;
    let stride = bn.bins + 2;
    lanes.clear();
    lanes.resize(L * stride, 0);
    let skip = (bn.bins + 1) as f32;
    // SAFETY (the whole body): a row block's loads read panels `(i0 + r0) / L + v`, `v < V`,
    // with `i0 + r0 < n`, inside the `V - 1` zero panels past the last (asserted above); a
    // column's, lane `(j0 + c0) % L + c < L` of panel `(j0 + c0) / L`; norms and `rho` at
    // most `MR - 1` past row `n - 1`, inside their padding; count increments index
    // `l * stride + i` with `l < L` and `i <= bins + 1 < stride`.
    unsafe {
        let k = Consts::<__m256>::new(p, th);
        let zero = k.zero;
        let bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        let vskip = _mm256_set1_epi32((bn.bins + 1) as i32);
        let offs = _mm256_mullo_epi32(
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            _mm256_set1_epi32(stride as i32),
        );
        // A block's sums (at most 12 terms a lane) widened to f64.
        let wide = |v: __m256| {
            _mm256_add_pd(
                _mm256_cvtps_pd(_mm256_castps256_ps128(v)),
                _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(v)),
            )
        };
        let (mut vs, mut vs2) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut lohi = (f64::INFINITY, f64::NEG_INFINITY);
        let mut sums = (0.0f64, 0.0f64);
        let mut pend = [0u32; MR * NR];
        let mut npend = 0usize;
        let panel = dim * L;
        for ib in 0..blk.ni.div_ceil(MR) {
            let r0 = ib * MR;
            let ap = s.packed.as_ptr().add((blk.i0 + r0) * dim);
            let mut rows = [0u32; V];
            let (mut rp, mut rhop) = ([zero; V], [zero; V]);
            for v in 0..V {
                rows[v] = first(blk.ni as isize - (r0 + v * L) as isize, L as u32);
                rp[v] = _mm256_loadu_ps(s.norms.as_ptr().add(blk.i0 + r0 + v * L));
                rhop[v] = _mm256_loadu_ps(s.rho.as_ptr().add(blk.i0 + r0 + v * L));
            }
            for jb in 0..blk.nj.div_ceil(NR) {
                let c0 = jb * NR;
                if diagonal && r0 + 1 >= c0 + NR {
                    continue; // every row at or below every column: no pair p < q
                }
                let q0 = blk.j0 + c0;
                let bp = s.packed.as_ptr().add(q0 / L * L * dim + q0 % L);
                let g = gram(
                    ap,
                    panel,
                    bp,
                    dim,
                    lanes.as_mut_ptr(),
                    pend.as_ptr(),
                    &mut npend,
                );
                drain(lanes, &pend, &mut npend, MR * NR);
                let (mut cs, mut cs2) = (zero, zero);
                for c in 0..NR {
                    let q = c0 + c;
                    if q >= blk.nj {
                        break;
                    }
                    let qq = blk.j0 + q;
                    let vrq = _mm256_set1_ps(*s.norms.get_unchecked(qq));
                    let vrhoq = _mm256_set1_ps(*s.rho.get_unchecked(qq));
                    for v in 0..V {
                        let mut valid = rows[v];
                        if diagonal {
                            valid &= first(q as isize - (r0 + v * L) as isize, L as u32);
                        }
                        if valid == 0 {
                            continue;
                        }
                        let (d, t, mut sure) = certify(
                            &k,
                            _mm256_add_ps(rp[v], vrq),
                            g[c * V + v],
                            _mm256_add_ps(rhop[v], vrhoq),
                        );
                        if valid != 0xff {
                            // Lanes past the block's rows or on or below the diagonal.
                            sure = _mm256_and_ps(
                                sure,
                                _mm256_castsi256_ps(_mm256_cmpeq_epi32(
                                    _mm256_and_si256(_mm256_set1_epi32(valid as i32), bits),
                                    bits,
                                )),
                            );
                        }
                        // A sure pair's bin is certain and lies in 1..=bins (a distance outside
                        // the bracket is below `lo` or above `hi`, and one within `g0` of an
                        // edge, never sure), so no clamp to the bins; the unsigned minimum
                        // with the dropped slot only keeps every index inside the counts
                        // whatever the caller's bracket. The others are dropped.
                        let bin = _mm256_blendv_ps(_mm256_set1_ps(skip), _mm256_ceil_ps(t), sure);
                        let bin = _mm256_min_epu32(_mm256_cvttps_epi32(bin), vskip);
                        _mm256_storeu_si256(
                            pend.as_mut_ptr().add(npend).cast(),
                            _mm256_add_epi32(bin, offs),
                        );
                        npend += L;
                        // Moments of the sure pairs, a block's in `f32` (module header).
                        let ds = _mm256_and_ps(d, sure);
                        cs = _mm256_add_ps(cs, ds);
                        cs2 = _mm256_fmadd_ps(ds, ds, cs2);
                        let unsure = valid & !(_mm256_movemask_ps(sure) as u32);
                        if unsure != 0 {
                            recompute(
                                acc,
                                lanes,
                                ex,
                                p,
                                (blk.i0 + r0 + v * L, qq),
                                unsure,
                                &mut lohi,
                                &mut sums,
                            );
                        }
                    }
                }
                vs = _mm256_add_pd(vs, wide(cs));
                vs2 = _mm256_add_pd(vs2, wide(cs2));
            }
        }
        drain(lanes, &pend, &mut npend, MR * NR);
        merge_lanes(acc, lanes, stride, L);
        let mut out = [0.0f64; 4];
        _mm256_storeu_pd(out.as_mut_ptr(), vs);
        let s1: f64 = out.iter().sum();
        _mm256_storeu_pd(out.as_mut_ptr(), vs2);
        let s2: f64 = out.iter().sum();
        finish_tile(acc, lohi.0, lohi.1, sums.0 + s1, sums.1 + s2, p);
    }
}

/// [`tile`] on AVX-512: sixteen lanes, the register block of the fused `f32` pass
/// ([`avx512::gram_f32`]: 48 rows by 8 columns, 24 accumulators, the columns broadcast from
/// memory) and the same certificate ([`certify`], its masks in `k` registers). `s` is packed in panels
/// of sixteen rows.
///
/// # Safety
/// The processor must have AVX-512 F/DQ/VL, AVX2 and FMA; `s` is the embedding of `ex` in
/// single precision.
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn tile512(
    acc: &mut Acc,
    ex: &Exact<'_>,
    s: &Single,
    blk: &Block,
    diagonal: bool,
    p: Pass,
    th: Thresholds,
    lanes: &mut Vec<u64>,
) {
    const L: usize = 16;
    const V: usize = avx512::V;
    const NR: usize = 8;
    const MR: usize = MR512;
    let (n, dim) = (s.n(), s.kept);
    assert!(
        s.width == L
            && blk.i0.is_multiple_of(L)
            && blk.j0.is_multiple_of(NR)
            && blk.ni >= 1
            && blk.nj >= 1
            && blk.i0 + blk.ni <= n
            && blk.j0 + blk.nj <= n
            && s.packed.len() == (n.div_ceil(L) + V - 1) * dim * L
            && s.norms.len() >= n + MR
            && s.rho.len() >= n + MR
            && ex.data.len() == n * s.dim,
        "tile outside the embedding"
    );
    let bn = p.bin;
    let stride = bn.bins + 2;
    lanes.clear();
    lanes.resize(L * stride, 0);
    // SAFETY (the whole body): as in `tile`, with panels of sixteen rows: a row block's loads
    // read panels `(i0 + r0) / L + v`, `v < V`, with `i0 + r0 < n`, inside the `V - 1` zero
    // panels past the last; a column's, lane `(j0 + c0) % L + c < L` of panel `(j0 + c0) / L`
    // (`j0 + c0` a multiple of `NR = L / 2`); norms and `rho` at most `MR - 1` past row `n - 1`,
    // inside their padding; count increments index `l * stride + i` with `l < L` and
    // `i <= bins + 1 < stride`.
    unsafe {
        let (offs, vskip, _) = avx512::lanes16(stride, bn.bins);
        let k = Consts::<__m512>::new(p, th);
        let zero = k.zero;
        // A block's sums (at most 24 terms a lane) widened to f64.
        let wide = |v: __m512| {
            _mm512_add_pd(
                _mm512_cvtps_pd(_mm512_castps512_ps256(v)),
                _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(
                    _mm512_castps_pd(v),
                ))),
            )
        };
        let (mut vs, mut vs2) = (_mm512_setzero_pd(), _mm512_setzero_pd());
        let mut lohi = (f64::INFINITY, f64::NEG_INFINITY);
        let mut sums = (0.0f64, 0.0f64);
        let mut pend = [0u32; MR * NR];
        let mut npend = 0usize;
        let panel = dim * L * std::mem::size_of::<f32>();
        for ib in 0..blk.ni.div_ceil(MR) {
            let r0 = ib * MR;
            let ap = s.packed.as_ptr().add((blk.i0 + r0) * dim);
            let mut rows = [0u32; V];
            let (mut rp, mut rhop) = ([zero; V], [zero; V]);
            for v in 0..V {
                rows[v] = first(blk.ni as isize - (r0 + v * L) as isize, L as u32);
                rp[v] = _mm512_loadu_ps(s.norms.as_ptr().add(blk.i0 + r0 + v * L));
                rhop[v] = _mm512_loadu_ps(s.rho.as_ptr().add(blk.i0 + r0 + v * L));
            }
            for jb in 0..blk.nj.div_ceil(NR) {
                let c0 = jb * NR;
                if diagonal && r0 + 1 >= c0 + NR {
                    continue; // every row at or below every column: no pair p < q
                }
                let q0 = blk.j0 + c0;
                let bp = s.packed.as_ptr().add(q0 / L * L * dim + q0 % L);
                let mut g = [zero; V * NR];
                avx512::gram_f32(
                    ap,
                    panel,
                    bp,
                    dim,
                    &mut g,
                    lanes.as_mut_ptr(),
                    pend.as_ptr(),
                    &mut npend,
                );
                drain(lanes, &pend, &mut npend, MR * NR);
                let (mut cs, mut cs2) = (zero, zero);
                for c in 0..NR {
                    let q = c0 + c;
                    if q >= blk.nj {
                        break;
                    }
                    let qq = blk.j0 + q;
                    let vrq = _mm512_set1_ps(*s.norms.get_unchecked(qq));
                    let vrhoq = _mm512_set1_ps(*s.rho.get_unchecked(qq));
                    for v in 0..V {
                        let mut valid = rows[v];
                        if diagonal {
                            valid &= first(q as isize - (r0 + v * L) as isize, L as u32);
                        }
                        if valid == 0 {
                            continue;
                        }
                        let valid = valid as u16;
                        let (d, t, sure) = certify(
                            &k,
                            _mm512_add_ps(rp[v], vrq),
                            g[c * V + v],
                            _mm512_add_ps(rhop[v], vrhoq),
                        );
                        let sure = sure & valid;
                        // A sure pair's bin is certain and lies in 1..=bins; the others go to
                        // the dropped slot (the minimum keeps any conversion inside).
                        let bin = _mm512_cvt_roundps_epi32::<
                            { _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC },
                        >(t);
                        let bin = _mm512_mask_mov_epi32(vskip, sure, _mm512_min_epu32(bin, vskip));
                        _mm512_storeu_si512(
                            pend.as_mut_ptr().add(npend).cast(),
                            _mm512_add_epi32(bin, offs),
                        );
                        npend += L;
                        cs = _mm512_mask_add_ps(cs, sure, cs, d);
                        cs2 = _mm512_mask3_fmadd_ps(d, d, cs2, sure);
                        let unsure = valid & !sure;
                        if unsure != 0 {
                            recompute(
                                acc,
                                lanes,
                                ex,
                                p,
                                (blk.i0 + r0 + v * L, qq),
                                u32::from(unsure),
                                &mut lohi,
                                &mut sums,
                            );
                        }
                    }
                }
                vs = _mm512_add_pd(vs, wide(cs));
                vs2 = _mm512_add_pd(vs2, wide(cs2));
            }
        }
        drain(lanes, &pend, &mut npend, MR * NR);
        merge_lanes(acc, lanes, stride, L);
        finish_tile(
            acc,
            lohi.0,
            lohi.1,
            sums.0 + _mm512_reduce_add_pd(vs),
            sums.1 + _mm512_reduce_add_pd(vs2),
            p,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// `n` rows of `dim` coordinates, coordinate `k` scaled by `w(k)` and, when `positive`,
    /// all of one sign (the partial sums then only grow, the summation's worst case).
    fn rows(n: usize, dim: usize, w: impl Fn(usize) -> f64, positive: bool) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        (0..n * dim)
            .map(|i| {
                let v: f64 = rng.gen_range(-1.0..1.0);
                w(i % dim) * if positive { v.abs() + 0.5 } else { v }
            })
            .collect()
    }

    /// The fused kernels' arithmetic for one pair, in scalar: the FMA chain over the kept
    /// coordinates in the packed order, `d2 = (r_p + r_q) - 2 g` and its bound, all in `f32`; and the running error of
    /// the chain, `u sum_k |s_k|` (what the proof of [`summation_error`] bounds).
    fn pair(s: &Single, p: usize, q: usize) -> (f32, f32, f64) {
        let u = f64::from(f32::EPSILON) / 2.0;
        let skip = s.dim - s.kept;
        let (a, b) = (
            &s.data[p * s.dim + skip..(p + 1) * s.dim],
            &s.data[q * s.dim + skip..(q + 1) * s.dim],
        );
        let (mut g, mut running) = (0.0f32, 0.0f64);
        for (x, y) in a.iter().zip(b) {
            g = x.mul_add(*y, g);
            running += u * f64::from(g.abs());
        }
        let sum = s.norms[p] + s.norms[q];
        let d2 = (-2.0f32).mul_add(g, sum);
        let err = sum.mul_add(EPS_ROUNDING as f32, s.rho[p] + s.rho[q]);
        (d2, err, running)
    }

    /// Every pair's `f32` distance is within the fused kernels' bound of the `f64` one, the
    /// chain's running error within `(rho_p + rho_q) / 2`, on embeddings whose coordinates fall
    /// off as heat-filtered ones do, listed largest first (the order is the kernels' to
    /// choose), and on flat all-positive ones; on the first the bound is a small fraction
    /// of the order-free one.
    #[test]
    fn the_fused_bound_holds_and_is_tighter_for_falling_weights() {
        let (n, dim) = (240, 99);
        for (name, w, positive, gain, dropped) in [
            (
                "falling",
                &(|k: usize| (-(k as f64) / 8.0).exp()) as &dyn Fn(usize) -> f64,
                false,
                4.0,
                20..60,
            ),
            (
                "falling, positive",
                &|k: usize| (-(k as f64) / 8.0).exp(),
                true,
                4.0,
                20..60,
            ),
            ("flat, positive", &|_: usize| 1.0, true, 1.8, 0..1),
        ] {
            let x = rows(n, dim, w, positive);
            let norms: Vec<f64> = x
                .chunks_exact(dim)
                .map(|r| r.iter().map(|v| v * v).sum())
                .collect();
            let s = Single::new(&x, dim, &norms, L).expect("in range");
            assert!(
                dropped.contains(&(dim - s.kept)),
                "{name}: {} left out",
                dim - s.kept
            );
            let (mut worst, mut ratio) = (0.0f64, 0.0f64);
            for p in 0..n {
                for q in p + 1..n {
                    let (d2, err, running) = pair(&s, p, q);
                    let exact: f64 = x[p * dim..(p + 1) * dim]
                        .iter()
                        .zip(&x[q * dim..(q + 1) * dim])
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum();
                    let off = (f64::from(d2) - exact).abs();
                    assert!(off <= f64::from(err), "{name} ({p}, {q}): {off} > {err}");
                    let half = f64::from(s.rho[p] + s.rho[q]) / 2.0;
                    assert!(
                        running <= half,
                        "{name} ({p}, {q}): running {running} > {half}"
                    );
                    worst = worst.max(off / f64::from(err));
                    let order_free = f64::from(s.eps) * (norms[p] + norms[q]);
                    ratio += order_free / f64::from(err);
                }
            }
            let ratio = ratio / (n * (n - 1) / 2) as f64;
            assert!(ratio >= gain, "{name}: the bound only {ratio}x tighter");
            assert!(worst > 1e-3, "{name}: the errors are {worst} of the bound");
        }
    }
}
