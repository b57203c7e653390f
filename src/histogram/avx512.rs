//! The exact pass in AVX-512 (x86-64 with AVX-512 F/DQ/VL): Gram block and binning fused.
//!
//! The other builds multiply a tile with faer and then read the tile back to bin it; there the
//! binning cost as much as the product (about 30 vector operations per vector of pairs and a
//! scalar load-increment-store per pair) and ran strictly after it. Here a register-blocked
//! product (24 rows of `f64` or 48 of `f32` by 8 columns: 24 accumulators, the embedding packed
//! k-major once per pass) leaves its squared distances in registers, they are binned there,
//! and the count increments of one block are issued inside the `k` loop of the next, beside its
//! FMAs. Each lane counts into its own copy of the counts (lane `l` at `l * stride`), so the
//! increments of a vector never touch the same word. docs/benchmarks.md has the measurements.
//!
//! The arithmetic is that of the AVX2 columns (`d2 = rp + rq - 2 g` with the fused `- 2 g`,
//! `t = (d - min) / delta`, the guard test and clamp as there), so bins, extremes and the pairs
//! set aside are those of the other builds; only the order of the Gram sums and of the moment
//! sums differs (rounding).

use super::{set_aside, set_aside_f32, Acc, Block, Exact, Pass, CLOSE, FIXED};
use std::arch::x86_64::*;

/// Whether this processor runs the kernels of this module.
pub(super) fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512dq")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("fma")
}

/// Columns per register block (one broadcast each per `k`).
const NR: usize = 8;
/// Row vectors per register block: `V * NR = 24` accumulators and `V` row vectors in
/// registers, the broadcasts as memory operands.
pub(super) const V: usize = 3;

/// Per-thread buffers of the fused pass, reused from tile to tile.
pub(super) struct Scratch<T> {
    /// One copy of the counts per lane.
    lanes: Vec<u64>,
    _t: std::marker::PhantomData<T>,
}

impl<T> Default for Scratch<T> {
    fn default() -> Self {
        Scratch {
            lanes: Vec::new(),
            _t: std::marker::PhantomData,
        }
    }
}

/// The embedding in panels of `w` rows (one vector's worth), k-major:
/// `out[(r / w * dim + k) * w + r % w] = x[r][k]`, zero past the last row, then `extra` panels
/// of zeros (a register block of `extra + 1` row vectors starting in any panel with rows stays
/// in the buffer). A row vector of the product is one load from it, a column's broadcast one
/// element; rows are packed once per pass (`N * dim` values), not per tile.
pub(super) fn pack<T: Copy + Default>(x: &[T], dim: usize, w: usize, extra: usize) -> Vec<T> {
    let n = x.len().checked_div(dim).unwrap_or(0);
    let mut out = vec![T::default(); (n.div_ceil(w) + extra) * dim * w];
    for (panel, chunk) in out.chunks_mut(dim * w).enumerate() {
        for r in 0..w.min(n.saturating_sub(panel * w)) {
            let row = &x[(panel * w + r) * dim..(panel * w + r + 1) * dim];
            for (k, &v) in row.iter().enumerate() {
                chunk[k * w + r] = v;
            }
        }
    }
    out
}

/// Lanes `0..m` set (m clamped to `0..=bits`).
#[inline(always)]
pub(super) fn first(m: isize, bits: u32) -> u32 {
    if m <= 0 {
        0
    } else if m as u32 >= bits {
        (((1u64) << bits) - 1) as u32
    } else {
        (1u32 << m) - 1
    }
}

/// Lane counts folded into `acc.counts` (slot `bins + 1` of each copy holds the pairs set
/// aside and the lanes past a block's edge, and is dropped).
pub(super) fn merge_lanes(acc: &mut Acc, lanes: &[u64], stride: usize, copies: usize) {
    for (i, c) in acc.counts.iter_mut().enumerate() {
        *c += (0..copies).map(|l| lanes[l * stride + i]).sum::<u64>();
    }
}

/// Extremes and moments of a tile folded into `acc`.
pub(super) fn finish_tile(acc: &mut Acc, lo: f64, hi: f64, s: f64, s2: f64, p: Pass) {
    let nan = lo.is_nan() || hi.is_nan() || acc.min2.is_nan() || acc.max2.is_nan();
    let (lo, hi) = if nan {
        (f64::NAN, f64::NAN)
    } else {
        (acc.min2.min(lo), acc.max2.max(hi))
    };
    acc.min2 = lo;
    acc.max2 = hi;
    // Per-tile sums are deterministic; their fixed-point images add up in any order.
    acc.sum += (s * p.scale * FIXED) as u128;
    acc.sum_sq += (s2 * p.scale * p.scale * FIXED) as u128;
}

/// The 16-lane binning constants: lane `l`'s count copy at `l * stride`, the dropped slot
/// `bins + 1` and the top bin `bins`.
///
/// # Safety
/// The processor has AVX-512F.
#[inline(always)]
pub(super) unsafe fn lanes16(stride: usize, bins: usize) -> (__m512i, __m512i, __m512i) {
    unsafe {
        let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        (
            _mm512_mullo_epi32(iota, _mm512_set1_epi32(stride as i32)),
            _mm512_set1_epi32((bins + 1) as i32),
            _mm512_set1_epi32(bins as i32),
        )
    }
}

/// Sets aside the lanes of `near` (rare: out of the hot loop, so that its registers stay put).
#[cold]
#[inline(never)]
fn aside(acc: &mut Acc, d: &[f64], near: u32) {
    for (l, &v) in d.iter().enumerate() {
        if near & (1 << l) != 0 {
            set_aside(acc, v);
        }
    }
}

/// [`aside`] for single-precision distances.
#[cold]
#[inline(never)]
fn aside_f32(acc: &mut Acc, d: &[f32], near: u32) {
    for (l, &v) in d.iter().enumerate() {
        if near & (1 << l) != 0 {
            set_aside_f32(acc, v);
        }
    }
}

/// Bins the pairs of one vector (up to 16 lanes) whose Gram distance cancelled or is in
/// doubt (lane `l` is the pair `(p0 + l, q)`), in double precision from the embedding, as the
/// other builds do; counts go to copy 0. Built for AVX2 (its callers' processors have it), so
/// that the direct distance is vectorised four wide and the rounding of the bin is one
/// instruction, not a library call; the values are those of the baseline build (no
/// contraction into FMA, and rounding is exact).
///
/// # Safety
/// The processor has AVX2 and FMA.
#[cold]
#[inline(never)]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn cancelled(
    acc: &mut Acc,
    lanes: &mut [u64],
    ex: &Exact<'_>,
    p: Pass,
    (p0, q): (usize, usize),
    mask: u32,
    lohi: &mut (f64, f64),
    sums: &mut (f64, f64),
) {
    for l in 0..16 {
        if mask & (1 << l) != 0 {
            exact_pair(acc, lanes, ex, p, (p0 + l, q), lohi, sums);
        }
    }
}

/// `d2` with the lanes of `mask` (pairs `(p0 + l, q)`) recomputed directly in `f64`: their
/// Gram distances cancelled.
///
/// # Safety
/// The processor has AVX-512F; the lanes of `mask` are pairs of rows of `ex`.
#[cold]
#[inline(never)]
#[target_feature(enable = "avx512f")]
unsafe fn direct(ex: &Exact<'_>, d2: __m512d, (p0, q): (usize, usize), mask: u8) -> __m512d {
    unsafe {
        let mut v = [0.0f64; 8];
        _mm512_storeu_pd(v.as_mut_ptr(), d2);
        for (l, v) in v.iter_mut().enumerate() {
            if mask & (1 << l) != 0 {
                *v = ex.d2(p0 + l, q);
            }
        }
        _mm512_loadu_pd(v.as_ptr())
    }
}

/// Bins pair `(p, q)` from its squared distance computed directly in `f64` (extremes and sums
/// into `lohi` and `sums`, the count into `lanes`, or set aside near a provisional edge).
#[inline]
pub(super) fn exact_pair(
    acc: &mut Acc,
    lanes: &mut [u64],
    ex: &Exact<'_>,
    p: Pass,
    (pi, qi): (usize, usize),
    lohi: &mut (f64, f64),
    sums: &mut (f64, f64),
) {
    bin_exact(acc, lanes, p, ex.d2(pi, qi), lohi, sums);
}

/// Bins a squared distance computed directly in `f64` (see [`exact_pair`]).
#[inline(always)]
pub(super) fn bin_exact(
    acc: &mut Acc,
    lanes: &mut [u64],
    p: Pass,
    d2: f64,
    lohi: &mut (f64, f64),
    sums: &mut (f64, f64),
) {
    let b = p.bin;
    lohi.0 = lohi.0.min(d2);
    lohi.1 = lohi.1.max(d2);
    if d2.is_nan() {
        *lohi = (f64::NAN, f64::NAN);
    }
    let d = d2.max(0.0).sqrt();
    sums.0 += d;
    sums.1 += d * d;
    let t = (d - b.min) * b.inv_delta;
    if (t - t.round_ties_even()).abs() < p.guard {
        set_aside(acc, d);
    } else {
        lanes[t.ceil().clamp(0.0, b.bins as f64) as usize] += 1;
    }
}

/// Issues up to `per` pending increments (from the end of `pend`).
///
/// # Safety
/// Every index in `pend[..npend]` lies inside `lanes`.
#[inline(always)]
pub(super) unsafe fn drain(lanes: &mut [u64], pend: &[u32], npend: &mut usize, per: usize) {
    unsafe {
        for _ in 0..per {
            if *npend == 0 {
                return;
            }
            *npend -= 1;
            // SAFETY: every pending index is l * stride + j with l < copies and j <= bins + 1.
            *lanes.get_unchecked_mut(*pend.get_unchecked(*npend) as usize) += 1;
        }
    }
}

/// Defines `$name`: `g[3 c + v] += sum_k a_v[k] * b[k][c]` over `dim >= 1` steps, for the
/// three row vectors `a_v` at `ap + v * panel` bytes and the eight columns at `bp` (both
/// advancing 64 bytes a step), issuing up to one pending increment a step per `$inc` token.
/// In assembly so that the 24 accumulators stay in registers and each column's broadcast is an
/// FMA memory operand (24 FMAs, 27 loads a step). `$o0..$o7` are the columns' byte offsets.
macro_rules! gram {
    ($name:ident, $t:ty, $v:ty, $mov:literal, $fma:literal, $ptr:literal, $bc:literal,
     [$o0:literal, $o1:literal, $o2:literal, $o3:literal,
      $o4:literal, $o5:literal, $o6:literal, $o7:literal], [$($inc:ident)*]) => {
        /// # Safety
        /// The processor has AVX-512F; `ap` (three row vectors `panel` bytes apart) and `bp`
        /// are readable for `dim` steps of 64 bytes; `pend[..npend]` index inside `lanes`.
        #[inline]
        #[target_feature(enable = "avx512f")]
        #[allow(clippy::too_many_arguments)]
        pub(super) unsafe fn $name(
            ap: *const $t,
            panel: usize,
            bp: *const $t,
            dim: usize,
            g: &mut [$v; 24],
            lanes: *mut u64,
            pend: *const u32,
            npend: &mut usize,
        ) { unsafe {
            debug_assert!(dim >= 1);
            std::arch::asm!(
                "2:",
                concat!($mov, " zmm24, [{a}]"),
                concat!($mov, " zmm25, [{a} + {pa}]"),
                concat!($mov, " zmm26, [{a} + {pa}*2]"),
                concat!($fma, " zmm0, zmm24, ", $ptr, " [{b} + ", $o0, "]", $bc),
                concat!($fma, " zmm1, zmm25, ", $ptr, " [{b} + ", $o0, "]", $bc),
                concat!($fma, " zmm2, zmm26, ", $ptr, " [{b} + ", $o0, "]", $bc),
                concat!($fma, " zmm3, zmm24, ", $ptr, " [{b} + ", $o1, "]", $bc),
                concat!($fma, " zmm4, zmm25, ", $ptr, " [{b} + ", $o1, "]", $bc),
                concat!($fma, " zmm5, zmm26, ", $ptr, " [{b} + ", $o1, "]", $bc),
                concat!($fma, " zmm6, zmm24, ", $ptr, " [{b} + ", $o2, "]", $bc),
                concat!($fma, " zmm7, zmm25, ", $ptr, " [{b} + ", $o2, "]", $bc),
                concat!($fma, " zmm8, zmm26, ", $ptr, " [{b} + ", $o2, "]", $bc),
                concat!($fma, " zmm9, zmm24, ", $ptr, " [{b} + ", $o3, "]", $bc),
                concat!($fma, " zmm10, zmm25, ", $ptr, " [{b} + ", $o3, "]", $bc),
                concat!($fma, " zmm11, zmm26, ", $ptr, " [{b} + ", $o3, "]", $bc),
                concat!($fma, " zmm12, zmm24, ", $ptr, " [{b} + ", $o4, "]", $bc),
                concat!($fma, " zmm13, zmm25, ", $ptr, " [{b} + ", $o4, "]", $bc),
                concat!($fma, " zmm14, zmm26, ", $ptr, " [{b} + ", $o4, "]", $bc),
                concat!($fma, " zmm15, zmm24, ", $ptr, " [{b} + ", $o5, "]", $bc),
                concat!($fma, " zmm16, zmm25, ", $ptr, " [{b} + ", $o5, "]", $bc),
                concat!($fma, " zmm17, zmm26, ", $ptr, " [{b} + ", $o5, "]", $bc),
                concat!($fma, " zmm18, zmm24, ", $ptr, " [{b} + ", $o6, "]", $bc),
                concat!($fma, " zmm19, zmm25, ", $ptr, " [{b} + ", $o6, "]", $bc),
                concat!($fma, " zmm20, zmm26, ", $ptr, " [{b} + ", $o6, "]", $bc),
                concat!($fma, " zmm21, zmm24, ", $ptr, " [{b} + ", $o7, "]", $bc),
                concat!($fma, " zmm22, zmm25, ", $ptr, " [{b} + ", $o7, "]", $bc),
                concat!($fma, " zmm23, zmm26, ", $ptr, " [{b} + ", $o7, "]", $bc),
                $(
                    "test {np}, {np}",
                    "jz 3f",
                    "dec {np}",
                    concat!("mov {t:e}, dword ptr [{pend} + {np}*4] /* ", stringify!($inc), " */"),
                    "inc qword ptr [{lanes} + {t}*8]",
                )*
                "3:",
                "add {a}, 64",
                "add {b}, 64",
                "dec {k}",
                "jnz 2b",
                a = inout(reg) ap => _,
                pa = in(reg) panel,
                b = inout(reg) bp => _,
                k = inout(reg) dim => _,
                np = inout(reg) *npend,
                pend = in(reg) pend,
                lanes = in(reg) lanes,
                t = out(reg) _,
                inout("zmm0") g[0],
                inout("zmm1") g[1],
                inout("zmm2") g[2],
                inout("zmm3") g[3],
                inout("zmm4") g[4],
                inout("zmm5") g[5],
                inout("zmm6") g[6],
                inout("zmm7") g[7],
                inout("zmm8") g[8],
                inout("zmm9") g[9],
                inout("zmm10") g[10],
                inout("zmm11") g[11],
                inout("zmm12") g[12],
                inout("zmm13") g[13],
                inout("zmm14") g[14],
                inout("zmm15") g[15],
                inout("zmm16") g[16],
                inout("zmm17") g[17],
                inout("zmm18") g[18],
                inout("zmm19") g[19],
                inout("zmm20") g[20],
                inout("zmm21") g[21],
                inout("zmm22") g[22],
                inout("zmm23") g[23],
                out("zmm24") _,
                out("zmm25") _,
                out("zmm26") _,
                options(nostack),
            );
        }}
    };
}

gram!(
    gram_f64,
    f64,
    __m512d,
    "vmovupd",
    "vfmadd231pd",
    "qword ptr",
    "{{1to8}}",
    ["0", "8", "16", "24", "32", "40", "48", "56"],
    [i i]
);
gram!(
    gram_f32,
    f32,
    __m512,
    "vmovups",
    "vfmadd231ps",
    "dword ptr",
    "{{1to16}}",
    ["0", "4", "8", "12", "16", "20", "24", "28"],
    [i i i i]
);

/// The exact pass over one `f64` tile (`b`, upper triangle only when `diagonal`) of the
/// row-major embedding `x` with squared norms `norms`, under `p`.
///
/// # Safety
/// The processor must have the features [`available`] checks.
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn tile_f64(
    acc: &mut Acc,
    ex: &Exact<'_>,
    x: &[f64],
    dim: usize,
    norms: &[f64],
    blk: &Block,
    diagonal: bool,
    p: Pass,
    s: &mut Scratch<f64>,
) {
    unsafe {
        const L: usize = 8;
        const MR: usize = V * L;
        // Blocks start on panels, and the last row block's loads, and the last column's, stay in
        // the packed buffer.
        assert!(
            blk.i0.is_multiple_of(L)
                && blk.j0.is_multiple_of(NR)
                && ((blk.i0 + (blk.ni - 1) / MR * MR) / L + V) * dim * L <= x.len()
                && (blk.j0 + blk.nj).div_ceil(L) * dim * L <= x.len(),
            "tile off the packed panels or past the packed embedding"
        );
        let bn = p.bin;
        let stride = bn.bins + 2;
        s.lanes.clear();
        s.lanes.resize(L * stride, 0);
        let lanes = &mut s.lanes[..];
        let offs = _mm256_mullo_epi32(
            _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            _mm256_set1_epi32(stride as i32),
        );
        let (skip, top) = (
            _mm256_set1_epi32((bn.bins + 1) as i32),
            _mm256_set1_epi32(bn.bins as i32),
        );
        let (two, zero) = (_mm512_set1_pd(2.0), _mm512_setzero_pd());
        let close = _mm512_set1_pd(CLOSE as f64);
        let (vmin, vinv, vguard) = (
            _mm512_set1_pd(bn.min),
            _mm512_set1_pd(bn.inv_delta),
            _mm512_set1_pd(p.guard),
        );
        let (mut vlo, mut vhi) = (
            _mm512_set1_pd(f64::INFINITY),
            _mm512_set1_pd(f64::NEG_INFINITY),
        );
        let (mut vs, mut vs2) = (zero, zero);
        let mut pend = [0u32; MR * NR];
        let mut npend = 0usize;
        let mut dv = [0.0f64; L];
        for ib in 0..blk.ni.div_ceil(MR) {
            let r0 = ib * MR;
            // Row vector v of this block: panel (i0 + r0) / L + v.
            let ap = x.as_ptr().add((blk.i0 + r0) * dim);
            let mut rows = [0u32; V];
            let mut rp = [zero; V];
            for v in 0..V {
                rows[v] = first(blk.ni as isize - (r0 + v * L) as isize, L as u32);
                rp[v] = _mm512_maskz_loadu_pd(
                    rows[v] as u8,
                    norms.as_ptr().wrapping_add(blk.i0 + r0 + v * L),
                );
            }
            for jb in 0..blk.nj.div_ceil(NR) {
                let c0 = jb * NR;
                if diagonal && r0 + 1 >= c0 + NR {
                    continue; // every row at or below every column: no pair p < q
                }
                // Column c of this block: lane (j0 + c0) % L + c of panel (j0 + c0) / L.
                let q0 = blk.j0 + c0;
                let bp = x.as_ptr().add(q0 / L * L * dim + q0 % L);
                let mut g = [zero; V * NR];
                let panel = dim * 64;
                gram_f64(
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
                for c in 0..NR {
                    let q = c0 + c;
                    if q >= blk.nj {
                        break;
                    }
                    let vrq = _mm512_set1_pd(*norms.get_unchecked(blk.j0 + q));
                    for v in 0..V {
                        let mut valid = rows[v];
                        if diagonal {
                            valid &= first(q as isize - (r0 + v * L) as isize, L as u32);
                        }
                        if valid == 0 {
                            continue;
                        }
                        let valid = valid as u8;
                        let sum = _mm512_add_pd(rp[v], vrq);
                        let mut d2 = _mm512_fnmadd_pd(two, g[c * V + v], sum);
                        let cancel = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(
                            valid,
                            d2,
                            _mm512_mul_pd(close, sum),
                        );
                        if cancel != 0 {
                            d2 = direct(ex, d2, (blk.i0 + r0 + v * L, blk.j0 + q), cancel);
                        }
                        vlo = _mm512_mask_min_pd(vlo, valid, vlo, d2);
                        vhi = _mm512_mask_max_pd(vhi, valid, vhi, d2);
                        let d2 = _mm512_max_pd(d2, zero);
                        let d = _mm512_sqrt_pd(d2);
                        vs = _mm512_mask_add_pd(vs, valid, vs, d);
                        vs2 = _mm512_mask_add_pd(vs2, valid, vs2, d2);
                        let t = _mm512_mul_pd(_mm512_sub_pd(d, vmin), vinv);
                        // t - round(t), exactly.
                        let off = _mm512_reduce_pd::<
                            { _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC },
                        >(t);
                        let near = _mm512_mask_cmp_pd_mask::<_CMP_LT_OQ>(
                            valid,
                            _mm512_abs_pd(off),
                            vguard,
                        );
                        let i = _mm512_cvt_roundpd_epi32::<
                            { _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC },
                        >(t);
                        // Clamped to the top bin; t <= -1 (only when the provisional bracket
                        // missed, and those counts are dropped) wraps and lands there too.
                        let i = _mm256_min_epu32(i, top);
                        let i = _mm256_mask_mov_epi32(skip, valid & !near, i);
                        _mm256_storeu_si256(
                            pend.as_mut_ptr().add(npend) as *mut __m256i,
                            _mm256_add_epi32(i, offs),
                        );
                        npend += L;
                        if near != 0 {
                            _mm512_storeu_pd(dv.as_mut_ptr(), d);
                            aside(acc, &dv, near as u32);
                        }
                    }
                }
            }
        }
        drain(lanes, &pend, &mut npend, MR * NR);
        merge_lanes(acc, lanes, stride, L);
        let lo = _mm512_reduce_min_pd(vlo);
        let hi = _mm512_reduce_max_pd(vhi);
        finish_tile(
            acc,
            lo,
            hi,
            _mm512_reduce_add_pd(vs),
            _mm512_reduce_add_pd(vs2),
            p,
        );
    }
}

/// [`tile_f64`] in single precision: 16 lanes; a Gram distance below `CLOSE` of
/// `|x_p|^2 + |x_q|^2` is recomputed in double precision, as in the other builds. Sums of a
/// block are kept in `f32` (at most `V * NR` terms per lane) and added to `f64` totals.
///
/// # Safety
/// The processor must have the features [`available`] checks.
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn tile_f32(
    acc: &mut Acc,
    ex: &Exact<'_>,
    x: &[f32],
    dim: usize,
    norms: &[f32],
    blk: &Block,
    diagonal: bool,
    p: Pass,
    s: &mut Scratch<f32>,
) {
    unsafe {
        const L: usize = 16;
        const MR: usize = V * L;
        // Blocks start on panels, and the last row block's loads, and the last column's, stay in
        // the packed buffer.
        assert!(
            blk.i0.is_multiple_of(L)
                && blk.j0.is_multiple_of(NR)
                && ((blk.i0 + (blk.ni - 1) / MR * MR) / L + V) * dim * L <= x.len()
                && (blk.j0 + blk.nj).div_ceil(L) * dim * L <= x.len(),
            "tile off the packed panels or past the packed embedding"
        );
        let bn = p.bin;
        let stride = bn.bins + 2;
        s.lanes.clear();
        s.lanes.resize(L * stride, 0);
        let lanes = &mut s.lanes[..];
        let (offs, skip, top) = lanes16(stride, bn.bins);
        let (two, zero, close) = (
            _mm512_set1_ps(2.0),
            _mm512_setzero_ps(),
            _mm512_set1_ps(CLOSE),
        );
        let (vmin, vinv, vguard) = (
            _mm512_set1_ps(bn.min as f32),
            _mm512_set1_ps(bn.inv_delta as f32),
            _mm512_set1_ps(p.guard as f32),
        );
        let (mut vlo, mut vhi) = (
            _mm512_set1_ps(f32::INFINITY),
            _mm512_set1_ps(f32::NEG_INFINITY),
        );
        let (mut vs, mut vs2) = (_mm512_setzero_pd(), _mm512_setzero_pd());
        // The cancelled pairs' extremes and sums, in double precision.
        let mut lohi = (f64::INFINITY, f64::NEG_INFINITY);
        let mut sums = (0.0f64, 0.0f64);
        let mut pend = [0u32; MR * NR];
        let mut npend = 0usize;
        let mut dv = [0.0f32; L];
        let wide = |v: __m512| {
            _mm512_add_pd(
                _mm512_cvtps_pd(_mm512_castps512_ps256(v)),
                _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(
                    _mm512_castps_pd(v),
                ))),
            )
        };
        for ib in 0..blk.ni.div_ceil(MR) {
            let r0 = ib * MR;
            // Row vector v of this block: panel (i0 + r0) / L + v.
            let ap = x.as_ptr().add((blk.i0 + r0) * dim);
            let mut rows = [0u32; V];
            let mut rp = [zero; V];
            for v in 0..V {
                rows[v] = first(blk.ni as isize - (r0 + v * L) as isize, L as u32);
                rp[v] = _mm512_maskz_loadu_ps(
                    rows[v] as u16,
                    norms.as_ptr().wrapping_add(blk.i0 + r0 + v * L),
                );
            }
            for jb in 0..blk.nj.div_ceil(NR) {
                let c0 = jb * NR;
                if diagonal && r0 + 1 >= c0 + NR {
                    continue; // every row at or below every column: no pair p < q
                }
                // Column c of this block: lane (j0 + c0) % L + c of panel (j0 + c0) / L.
                let q0 = blk.j0 + c0;
                let bp = x.as_ptr().add(q0 / L * L * dim + q0 % L);
                let mut g = [zero; V * NR];
                let panel = dim * 64;
                gram_f32(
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
                    let rq = *norms.get_unchecked(blk.j0 + q);
                    let vrq = _mm512_set1_ps(rq);
                    for v in 0..V {
                        let mut valid = rows[v];
                        if diagonal {
                            valid &= first(q as isize - (r0 + v * L) as isize, L as u32);
                        }
                        if valid == 0 {
                            continue;
                        }
                        let mut valid = valid as u16;
                        let sum = _mm512_add_ps(rp[v], vrq);
                        let d2 = _mm512_fnmadd_ps(two, g[c * V + v], sum);
                        let cancel = _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(
                            valid,
                            d2,
                            _mm512_mul_ps(close, sum),
                        );
                        if cancel != 0 {
                            cancelled(
                                acc,
                                lanes,
                                ex,
                                p,
                                (blk.i0 + r0 + v * L, blk.j0 + q),
                                cancel as u32,
                                &mut lohi,
                                &mut sums,
                            );
                            valid &= !cancel;
                        }
                        vlo = _mm512_mask_min_ps(vlo, valid, vlo, d2);
                        vhi = _mm512_mask_max_ps(vhi, valid, vhi, d2);
                        let d2 = _mm512_max_ps(d2, zero);
                        let d = _mm512_sqrt_ps(d2);
                        cs = _mm512_mask_add_ps(cs, valid, cs, d);
                        cs2 = _mm512_mask_add_ps(cs2, valid, cs2, d2);
                        let t = _mm512_mul_ps(_mm512_sub_ps(d, vmin), vinv);
                        let off = _mm512_reduce_ps::<
                            { _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC },
                        >(t);
                        let near = _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(
                            valid,
                            _mm512_abs_ps(off),
                            vguard,
                        );
                        let i = _mm512_cvt_roundps_epi32::<
                            { _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC },
                        >(t);
                        // Clamped to the top bin; t <= -1 (only when the provisional bracket
                        // missed, and those counts are dropped) wraps and lands there too.
                        let i = _mm512_min_epu32(i, top);
                        let i = _mm512_mask_mov_epi32(skip, valid & !near, i);
                        _mm512_storeu_si512(
                            pend.as_mut_ptr().add(npend) as *mut __m512i,
                            _mm512_add_epi32(i, offs),
                        );
                        npend += L;
                        if near != 0 {
                            _mm512_storeu_ps(dv.as_mut_ptr(), d);
                            aside_f32(acc, &dv, near as u32);
                        }
                    }
                }
                vs = _mm512_add_pd(vs, wide(cs));
                vs2 = _mm512_add_pd(vs2, wide(cs2));
            }
        }
        drain(lanes, &pend, &mut npend, MR * NR);
        merge_lanes(acc, lanes, stride, L);
        let lo = lohi.0.min(_mm512_reduce_min_ps(vlo) as f64);
        let hi = lohi.1.max(_mm512_reduce_max_ps(vhi) as f64);
        let lo = if lohi.0.is_nan() { f64::NAN } else { lo };
        finish_tile(
            acc,
            lo,
            hi,
            sums.0 + _mm512_reduce_add_pd(vs),
            sums.1 + _mm512_reduce_add_pd(vs2),
            p,
        );
    }
}
