//! The double-precision exact pass on Intel AMX (tile matrix units): Gram blocks from bf16
//! products, binned with a certificate.
//!
//! A coordinate `x` is split into bfloat16 parts `x = h + l + r + e` ([`split`]; `|e|` about
//! `2^-24 |x|`), and the rows and columns are packed so that one bf16 product with `f32` accumulation
//! (`TDPBF16PS`, 32 x 32 pairs per register block) gives `g~ = sum r_p h_q + h_p r_q + l_p l_q
//! + l_p h_q + h_p l_q + h_p h_q`: six segments of `dim` values, smallest first, coordinates
//! in reverse order (the embedding's weights fall with the index), so that the `f32` sum adds
//! the large terms last. Its error, with that of `d2 = rp + rq - 2 g~` in `f32`, is at most
//! `eps (rp + rq)` ([`eps`]: the dropped terms, `4.1 u`, and recursive `f32` summation of
//! `6 dim` products in any order, `gamma_{6 dim}`: 3.7e-5 at `dim = 99`). So the bin of every
//! pair is known unless its distance is within that error of a bin edge, of the provisional
//! bracket's extremes, or cancelled: those pairs, under one per cent, are recomputed in `f64`
//! from the embedding and binned as the `f64` pass bins them. The counts and extremes are
//! therefore those of the double-precision pass (up to its own rounding, 1e-13 of a bin). The
//! moments are summed in `f64` from `|x_p|^2 + |x_q|^2 - 2 g~`: the split keeps `g~` to single
//! precision and, small terms first, none is lost against the large ones, so the mean and standard deviation
//! are within about 1e-11 and 1e-9 of those of the `f64` distances (a three-part split, which
//! drops `l l`, `h r` and `r h`, was 1e-7 off on a heat-kernel embedding).
//!
//! The bracket's extremes are taken from recomputed pairs only, which is right when every pair
//! at the extremes was recomputed: [`Thresholds`] come from the provisional bracket, whose
//! pairs are real, so the true minimum lies at or below `lo` and the maximum at or above `hi`.
//! The caller checks that the pass's extremes fall inside them and otherwise runs the AVX-512
//! pass instead.

use super::avx512::{bin_exact, merge_lanes};
use super::{Acc, Block, Exact, Pass, Thresholds, CLOSE};
use std::arch::x86_64::*;
use std::sync::OnceLock;

/// Absolute part of the bound (products flushed to zero below `2^-126`).
const TINY: f32 = 1e-30;

/// Whether this processor and kernel run AMX-BF16 with AVX-512 (asks Linux for the tile
/// state once per process).
pub(super) fn available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| {
        if !super::avx512::available() {
            return false;
        }
        // Leaf 7 exists on every processor with AVX-512.
        let edx = __cpuid_count(7, 0).edx;
        let (tile, bf16) = (edx & (1 << 24) != 0, edx & (1 << 22) != 0);
        tile && bf16 && request_tile_state()
    })
}

/// `arch_prctl(ARCH_REQ_XCOMP_PERM, XFEATURE_XTILEDATA)`: Linux enables the tile registers
/// per process on request (kernel 5.16 and later); elsewhere the answer is no.
fn request_tile_state() -> bool {
    #[cfg(target_os = "linux")]
    {
        let ret: i64;
        // SAFETY: the arch_prctl system call (158) reads two integer arguments and
        // clobbers rcx and r11 only.
        unsafe {
            std::arch::asm!(
                "syscall",
                inlateout("rax") 158i64 => ret,
                in("rdi") 0x1023i64,
                in("rsi") 18i64,
                lateout("rcx") _,
                lateout("r11") _,
                options(nostack),
            );
        }
        ret == 0
    }
    #[cfg(not(target_os = "linux"))]
    false
}

/// bf16 of `x`, rounded to nearest even (finite `x`).
fn bf16(x: f32) -> u16 {
    let b = x.to_bits();
    ((b + 0x7fff + ((b >> 16) & 1)) >> 16) as u16
}

fn widen(h: u16) -> f64 {
    f32::from_bits((h as u32) << 16) as f64
}

/// The embedding split and packed for the tile products, per panel of 16 points and chunk of
/// 32 values (1 KiB, one tile load): rows `[r | h | l | l | h | h]` as `[point][k]`, columns
/// `[h | r | l | h | l | h]` ([`SEGMENTS`], coordinates reversed within each) in the
/// pair-interleaved layout `TDPBF16PS` reads, `[k / 2][point][k % 2]`; both padded with zero
/// points to whole register blocks.
pub(super) struct Packed {
    rows: Vec<Line<u16, 32>>,
    cols: Vec<Line<u16, 32>>,
    /// `|x_p|^2` in f64 (for the moments).
    norms: Vec<f64>,
    /// `|x_p|^2` rounded to f32 (for the binning and its bound).
    norms32: Vec<f32>,
    /// bf16 values per packed row, a multiple of 32.
    k: usize,
    /// The error bound of the pass's `d2` ([`eps`]).
    eps: f32,
}

impl Packed {
    /// Packs `x` (`dim` values a row) whose squared row norms are `norms`.
    pub(super) fn new(x: &[f64], dim: usize, norms: Vec<f64>) -> Packed {
        let n = x.len() / dim;
        let k = (PARTS * dim).next_multiple_of(32);
        let chunks = k / 32;
        // Blocks of 32 points may start on any multiple of 16 below n.
        let np = n.next_multiple_of(16) + 32;
        let mut rows = vec![Line([0u16; 32]); np * chunks];
        let mut cols = vec![Line([0u16; 32]); np * chunks];
        let put = |to: &mut Vec<Line<u16, 32>>, at: usize, v: u16| to[at / 32].0[at % 32] = v;
        for p in 0..n {
            let (panel, lane) = (p / 16, p % 16);
            for (c, &v) in x[p * dim..(p + 1) * dim].iter().enumerate() {
                let parts = split(v);
                // Coordinates in reverse order (the embedding's weights fall with the index).
                let c = dim - 1 - c;
                for (s, (rp, cp)) in SEGMENTS.into_iter().enumerate() {
                    let (chunk, within) = ((s * dim + c) / 32, (s * dim + c) % 32);
                    let base = (panel * chunks + chunk) * 512;
                    put(&mut rows, base + lane * 32 + within, parts[rp]);
                    put(
                        &mut cols,
                        base + within / 2 * 32 + lane * 2 + within % 2,
                        parts[cp],
                    );
                }
            }
        }
        Packed {
            rows,
            cols,
            norms32: norms.iter().map(|&v| v as f32).collect(),
            norms,
            k,
            eps: eps(dim),
        }
    }
}

/// Products of parts kept per coordinate ([`SEGMENTS`]; `x = h + l + r + e`, [`split`]).
const PARTS: usize = 6;

/// The parts' products kept, as (row part, column part) of `[h, l, r]`, smallest first (the
/// `f32` sum then adds the large terms last): `r h, h r, l l, l h, h l, h h`.
const SEGMENTS: [(usize, usize); PARTS] = [(2, 0), (0, 2), (1, 1), (1, 0), (0, 1), (0, 0)];

/// `[h, l, r]`: `h = bf16(x)`, `l = bf16(x - h)`, `r = bf16(x - h - l)`, each rounded to `f32`
/// then to nearest bf16, so `|x - h| <= a |x|` with `a = 2^-8 (1 + 2^-15)` and so on.
fn split(v: f64) -> [u16; 3] {
    let h = bf16(v as f32);
    let l = bf16((v - widen(h)) as f32);
    let r = bf16((v - widen(h) - widen(l)) as f32);
    [h, l, r]
}

/// The bound `|d2 - |x_p - x_q|^2| <= eps (rp + rq)` for `dim` coordinates, `u = 2^-24`.
///
/// With `t = r + e` (`|t| <= a^2 |x|`), the dropped terms of `x_p . x_q` are
/// `h_p e_q + l_p r_q + l_p e_q + t_p t_q` and their mirror images: at most `4.1 u |x_p| |x_q|`.
/// The products sum in `f32` (`TDPBF16PS` rounds each addition; products of bf16 are exact):
/// `gamma_m sum |terms| <= 1.024 gamma_m |x_p| |x_q|` for `m = 6 dim` terms in any order. Doubled
/// for `2 g` with `2 |x_p| |x_q| <= rp + rq`, plus the `f32` roundings of `rp`, `rq`, their sum and
/// `d2` (`|d2| <= 2 (rp + rq)`): `4.02 u`.
pub(super) fn eps(dim: usize) -> f32 {
    let u = f64::from(f32::EPSILON) / 2.0;
    let m = (PARTS * dim) as f64;
    let gamma = m * u / (1.0 - m * u);
    ((4.1 + 4.02) * u + 1.024 * gamma) as f32 * (1.0 + 1e-6)
}

/// Per-thread buffers, reused from tile to tile.
#[derive(Default)]
pub(super) struct Scratch {
    lanes: Vec<u64>,
    pend: Vec<u32>,
    c: Vec<Line<f32, 16>>,
    /// Pairs of a block to recompute, as `row << 8 | column`.
    todo: Vec<u32>,
    /// The tile's blocks with pairs.
    blocks: Vec<(usize, usize)>,
}

#[repr(C, align(64))]
struct Config([u8; 64]);

/// One cache line of values (so that every tile row is one line).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
pub(super) struct Line<T, const N: usize>([T; N]);

/// Palette 1, eight tiles of 16 rows x 64 bytes: C blocks in 0..4, rows in 4..6, columns in
/// 6..8.
static CONFIG: Config = {
    let mut c = [0u8; 64];
    c[0] = 1;
    let mut t = 0;
    while t < 8 {
        c[16 + 2 * t] = 64;
        c[48 + t] = 16;
        t += 1;
    }
    Config(c)
};

/// Where a 32 x 32 block's operands start: its two row panels and its two column panels
/// (`chunks` tiles of 1 KiB each).
struct Operands {
    a0: *const u16,
    a1: *const u16,
    b0: *const u16,
    b1: *const u16,
}

/// Clears the four accumulator tiles.
///
/// # Safety
/// The processor has AMX and this thread loaded [`CONFIG`] (`ldtilecfg`).
#[inline(always)]
unsafe fn zero_c() {
    unsafe {
        std::arch::asm!(
            "tilezero tmm0",
            "tilezero tmm1",
            "tilezero tmm2",
            "tilezero tmm3",
            options(nostack, nomem)
        );
    }
}

/// Half `h` of the block product's chunks (chunk `h / 2`, 32 bf16): the first half loads the
/// upper rows and both column panels and updates the upper accumulators, the second the
/// lower rows and accumulators.
///
/// # Safety
/// As [`zero_c`]; the operands hold `chunks > h / 2` tiles of 1 KiB each.
#[inline(always)]
unsafe fn half(o: &Operands, h: usize) {
    unsafe {
        let c = h / 2;
        if h.is_multiple_of(2) {
            std::arch::asm!(
                "tileloadd tmm4, [{a} + {s}*1]",
                "tileloadd tmm6, [{b0} + {s}*1]",
                "tileloadd tmm7, [{b1} + {s}*1]",
                "tdpbf16ps tmm0, tmm4, tmm6",
                "tdpbf16ps tmm1, tmm4, tmm7",
                a = in(reg) o.a0.add(c * 512),
                b0 = in(reg) o.b0.add(c * 512),
                b1 = in(reg) o.b1.add(c * 512),
                s = in(reg) 64usize,
                options(nostack, readonly),
            );
        } else {
            std::arch::asm!(
                "tileloadd tmm5, [{a} + {s}*1]",
                "tdpbf16ps tmm2, tmm5, tmm6",
                "tdpbf16ps tmm3, tmm5, tmm7",
                a = in(reg) o.a1.add(c * 512),
                s = in(reg) 64usize,
                options(nostack, readonly),
            );
        }
    }
}

/// Issues up to `upto` of the `count` pending increments at `pend[from..]`.
///
/// # Safety
/// Every pending index must lie inside `lanes`.
#[inline(always)]
unsafe fn increments(
    lanes: &mut [u64],
    pend: &[u32],
    from: &mut usize,
    count: &mut usize,
    upto: usize,
) {
    unsafe {
        let m = upto.min(*count);
        for &i in &pend[*from..*from + m] {
            *lanes.get_unchecked_mut(i as usize) += 1;
        }
        *from += m;
        *count -= m;
    }
}

/// Stores the accumulators as a row-major 32 x 32 block at `c` (128-byte rows).
///
/// # Safety
/// As [`zero_c`]; `c` is valid for writing 32 x 32 `f32`.
#[inline(always)]
unsafe fn store_c(c: *mut f32) {
    unsafe {
        std::arch::asm!(
            "tilestored [{c} + {cs}*1], tmm0",
            "tilestored [{c} + {cs}*1 + 64], tmm1",
            "tilestored [{c2} + {cs}*1], tmm2",
            "tilestored [{c2} + {cs}*1 + 64], tmm3",
            c = in(reg) c,
            c2 = in(reg) c.add(16 * 32),
            cs = in(reg) 128usize,
            options(nostack),
        );
    }
}

/// `|x_p - x_q|^2` in `f64`, directly, eight lanes at a time.
///
/// # Safety
/// AVX-512F; `p` and `q` are rows of `ex`.
#[inline(always)]
unsafe fn d2_direct(ex: &Exact<'_>, p: usize, q: usize) -> f64 {
    unsafe {
        let dim = ex.dim;
        debug_assert!(p.max(q) < ex.data.len() / dim);
        let (a, b) = (ex.data.as_ptr().add(p * dim), ex.data.as_ptr().add(q * dim));
        let (mut s0, mut s1) = (_mm512_setzero_pd(), _mm512_setzero_pd());
        let mut c = 0;
        while c + 16 <= dim {
            let d0 = _mm512_sub_pd(_mm512_loadu_pd(a.add(c)), _mm512_loadu_pd(b.add(c)));
            let d1 = _mm512_sub_pd(_mm512_loadu_pd(a.add(c + 8)), _mm512_loadu_pd(b.add(c + 8)));
            s0 = _mm512_fmadd_pd(d0, d0, s0);
            s1 = _mm512_fmadd_pd(d1, d1, s1);
            c += 16;
        }
        while c < dim {
            let m = super::avx512::first((dim - c) as isize, 8) as u8;
            let d = _mm512_sub_pd(
                _mm512_maskz_loadu_pd(m, a.add(c)),
                _mm512_maskz_loadu_pd(m, b.add(c)),
            );
            s0 = _mm512_fmadd_pd(d, d, s0);
            c += 8;
        }
        _mm512_reduce_add_pd(_mm512_add_pd(s0, s1))
    }
}

/// The low and high eight lanes of `v` in `f64`.
///
/// # Safety
/// The processor has AVX-512F.
#[inline(always)]
unsafe fn widen16(v: __m512) -> [__m512d; 2] {
    unsafe {
        [
            _mm512_cvtps_pd(_mm512_castps512_ps256(v)),
            _mm512_cvtps_pd(_mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(
                _mm512_castps_pd(v),
            ))),
        ]
    }
}

/// `c[32 x 32] = rows[32 x k] * cols[k x 32]`, all of it.
///
/// # Safety
/// As [`half`] for every chunk and [`store_c`].
#[cfg(test)]
unsafe fn block(o: &Operands, chunks: usize, c: *mut f32) {
    unsafe {
        zero_c();
        for h in 0..2 * chunks {
            half(o, h);
        }
        store_c(c);
    }
}

/// The exact pass over one tile (`blk`, upper triangle only when `diagonal`) under `p`.
///
/// # Safety
/// [`available`] must have returned true; `pk` packs the embedding of `ex`.
#[target_feature(enable = "avx512f,avx512dq,avx512vl,avx2,fma")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn tile(
    acc: &mut Acc,
    ex: &Exact<'_>,
    pk: &Packed,
    blk: &Block,
    diagonal: bool,
    p: Pass,
    th: Thresholds,
    s: &mut Scratch,
) {
    unsafe {
        const L: usize = 16;
        let norms = &pk.norms32[..];
        let n = norms.len();
        assert!(
            blk.i0.is_multiple_of(L)
                && blk.j0.is_multiple_of(L)
                && blk.i0 + blk.ni <= n
                && blk.j0 + blk.nj <= n
                && pk.rows.len() * 32 >= (n.next_multiple_of(16) + 32) * pk.k
                && pk.cols.len() == pk.rows.len()
                && ex.data.len() == n * ex.dim,
            "tile outside the packed embedding"
        );
        let bn = p.bin;
        let stride = bn.bins + 2;
        s.lanes.clear();
        s.lanes.resize(L * stride, 0);
        s.pend.resize(2 * 32 * 32, 0);
        s.todo.resize(32 * 32 + 16, 0);
        s.c.resize(2 * 32 * 32 / 16, Line([0.0; 16]));
        let (lanes, pend, todo) = (&mut s.lanes[..], &mut s.pend[..], &mut s.todo[..]);
        let cbuf = std::slice::from_raw_parts_mut(s.c.as_mut_ptr().cast::<f32>(), 2 * 32 * 32);
        let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let (offs, skip, top) = super::avx512::lanes16(stride, bn.bins);
        let (two, zero) = (_mm512_set1_ps(2.0), _mm512_setzero_ps());
        let (close, eps, tiny, ulps) = (
            _mm512_set1_ps(CLOSE),
            _mm512_set1_ps(pk.eps),
            _mm512_set1_ps(TINY),
            _mm512_set1_ps(8.0 * f32::EPSILON / 2.0),
        );
        // Below one bin in 1e4 the f32 arithmetic of t itself is not trusted (as in the AVX-512
        // pass); the provisional edges' guard band is added to it.
        let g0 = _mm512_set1_ps(p.guard.max(<f32 as super::Real>::GUARD_BINS) as f32);
        let (vmin, vinv) = (
            _mm512_set1_ps(bn.min as f32),
            _mm512_set1_ps(bn.inv_delta as f32),
        );
        let (vlo, vhi) = (_mm512_set1_ps(th.lo), _mm512_set1_ps(th.hi));
        let (mut vs, mut vs2) = (_mm512_setzero_pd(), _mm512_setzero_pd());
        let mut lohi = (f64::INFINITY, f64::NEG_INFINITY);
        let mut sums = (0.0f64, 0.0f64);
        let chunks = pk.k / 32;
        // The blocks with pairs; block k + 1's products are issued a chunk-half per row while
        // block k is binned (the tile unit and the vector units work side by side), into the
        // other half of `cbuf`.
        s.blocks.clear();
        for rb in (0..blk.ni).step_by(32) {
            for cb in (0..blk.nj).step_by(32) {
                // In a diagonal tile, skip blocks with every row at or below every column.
                if !(diagonal && rb + 1 >= cb + 32) {
                    s.blocks.push((rb, cb));
                }
            }
        }
        let ops = |(rb, cb): (usize, usize)| {
            let a0 = pk
                .rows
                .as_ptr()
                .cast::<u16>()
                .add((blk.i0 + rb) / L * chunks * 512);
            let b0 = pk
                .cols
                .as_ptr()
                .cast::<u16>()
                .add((blk.j0 + cb) / L * chunks * 512);
            Operands {
                a0,
                a1: a0.add(chunks * 512),
                b0,
                b1: b0.add(chunks * 512),
            }
        };
        let halves = 2 * chunks;
        // The previous block's count increments, issued 32 per row of the next (beside its
        // vector work): `pend[last..last + nlast]`.
        let (mut last, mut nlast) = (0usize, 0usize);

        std::arch::asm!("ldtilecfg [{}]", in(reg) CONFIG.0.as_ptr(), options(nostack, readonly));
        if let Some(&b) = s.blocks.first() {
            let o = ops(b);
            zero_c();
            for h in 0..halves {
                half(&o, h);
            }
            store_c(cbuf.as_mut_ptr());
        }
        for (k, &(rb, cb)) in s.blocks.iter().enumerate() {
            let next = s.blocks.get(k + 1).map(|&b| ops(b));
            if next.is_some() {
                zero_c();
            }
            let mut issued = 0;
            let cur = cbuf.as_ptr().add(k % 2 * 1024);
            let base = k % 2 * 1024;
            let (mut npend, mut ntodo) = (base, 0usize);
            let (zd, two64) = (_mm512_setzero_pd(), _mm512_set1_pd(2.0));
            let (mut cs, mut cs2) = ([zd; 2], [zd; 2]);
            let colmask =
                |h: usize| super::avx512::first(blk.nj as isize - (cb + h * L) as isize, L as u32);
            let cols = [colmask(0), colmask(1)];
            let rq64 = [0, 1, 2, 3].map(|h| {
                _mm512_maskz_loadu_pd(
                    (cols[h / 2] >> (8 * (h % 2))) as u8,
                    pk.norms.as_ptr().wrapping_add(blk.j0 + cb + h * 8),
                )
            });
            let rq = [0, 1].map(|h| {
                _mm512_maskz_loadu_ps(
                    cols[h] as u16,
                    norms.as_ptr().wrapping_add(blk.j0 + cb + h * L),
                )
            });
            for r in 0..32.min(blk.ni - rb) {
                if let Some(o) = &next {
                    if issued < halves {
                        half(o, issued);
                        issued += 1;
                    }
                }
                increments(lanes, pend, &mut last, &mut nlast, 32);
                let rp = _mm512_set1_ps(*norms.get_unchecked(blk.i0 + rb + r));
                let rp64 = _mm512_set1_pd(*pk.norms.get_unchecked(blk.i0 + rb + r));
                for h in 0..2 {
                    let c0 = cb + h * L;
                    let mut valid = cols[h];
                    if diagonal {
                        // columns c0 + l > rb + r
                        valid &=
                            !super::avx512::first((rb + r + 1) as isize - c0 as isize, L as u32);
                    }
                    if valid == 0 {
                        continue;
                    }
                    let valid = valid as u16;
                    let g = _mm512_loadu_ps(cur.add(r * 32 + h * L));
                    let sum = _mm512_add_ps(rp, rq[h]);
                    let d2 = _mm512_fnmadd_ps(two, g, sum);
                    let err = _mm512_fmadd_ps(sum, eps, tiny);
                    let d2 = _mm512_max_ps(d2, zero);
                    let d = _mm512_sqrt_ps(d2);
                    let t = _mm512_mul_ps(_mm512_sub_ps(d, vmin), vinv);
                    let off =
                        _mm512_reduce_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(t);
                    // |off| - g0 < (err / d + 8 u d) inv, multiplied out by d >= 0: the error of
                    // d from that of d2 (err / 2d), and the f32 roundings of the root, of min and
                    // 1 / delta, of d - min and of t (5 u d inv at most; d inv >= t), with room for
                    // those of this test.
                    let slack = _mm512_mul_ps(_mm512_sub_ps(_mm512_abs_ps(off), g0), d);
                    let unsure = _mm512_mask_cmp_ps_mask::<_CMP_LT_OQ>(
                        valid,
                        slack,
                        _mm512_mul_ps(_mm512_fmadd_ps(d2, ulps, err), vinv),
                    ) | _mm512_mask_cmp_ps_mask::<_CMP_LE_OQ>(
                        valid,
                        d2,
                        _mm512_max_ps(_mm512_mul_ps(close, sum), _mm512_add_ps(vlo, err)),
                    ) | _mm512_mask_cmp_ps_mask::<_CMP_GE_OQ>(
                        valid,
                        _mm512_add_ps(d2, err),
                        vhi,
                    );
                    let sure = valid & !unsure;
                    // Moments from `e2 = |x_p|^2 + |x_q|^2 - 2 g~` in f64 (the norms rounded to
                    // f32 would bias the mean by 1e-9, which the z-scored axis would show); its
                    // root by one Newton step from the f32 one, `d + (e2 - d^2) / 2d`, with
                    // `1 / 2d` to 2^-14 (the step is 1e-7 of d): 1e-15 of `sqrt(e2)`. Sure pairs
                    // have `d > 0`.
                    let gs = widen16(g);
                    let ds = widen16(d);
                    let rs = widen16(_mm512_rcp14_ps(_mm512_add_ps(d, d)));
                    for e in 0..2 {
                        let m = (sure >> (8 * e)) as u8;
                        let s64 = _mm512_add_pd(rp64, rq64[2 * h + e]);
                        let e2 = _mm512_max_pd(_mm512_fnmadd_pd(two64, gs[e], s64), zd);
                        let step = _mm512_mul_pd(_mm512_fnmadd_pd(ds[e], ds[e], e2), rs[e]);
                        cs[e] = _mm512_mask_add_pd(cs[e], m, cs[e], _mm512_add_pd(ds[e], step));
                        cs2[e] = _mm512_mask_add_pd(cs2[e], m, cs2[e], e2);
                    }
                    let i = _mm512_cvt_roundps_epi32::<{ _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC }>(
                        t,
                    );
                    let i = _mm512_min_epu32(i, top);
                    let i = _mm512_mask_mov_epi32(skip, sure, i);
                    _mm512_storeu_si512(
                        pend.as_mut_ptr().add(npend) as *mut __m512i,
                        _mm512_add_epi32(i, offs),
                    );
                    npend += L;
                    if unsure != 0 {
                        // Queued (rows and columns of the block), recomputed after it.
                        _mm512_mask_compressstoreu_epi32(
                            todo.as_mut_ptr().add(ntodo) as *mut i32,
                            unsure,
                            _mm512_add_epi32(iota, _mm512_set1_epi32(((r << 8) | (h * L)) as i32)),
                        );
                        ntodo += unsure.count_ones() as usize;
                    }
                }
            }
            if let Some(o) = &next {
                for h in issued..halves {
                    half(o, h);
                }
                store_c(cbuf.as_mut_ptr().add((k + 1) % 2 * 1024));
            }
            for &rc in &todo[..ntodo] {
                let (r, c) = ((rc >> 8) as usize, (rc & 255) as usize);
                let d2 = d2_direct(ex, blk.i0 + rb + r, blk.j0 + cb + c);
                bin_exact(acc, lanes, p, d2, &mut lohi, &mut sums);
            }
            increments(lanes, pend, &mut last, &mut nlast, usize::MAX);
            (last, nlast) = (base, npend - base);
            vs = _mm512_add_pd(vs, _mm512_add_pd(cs[0], cs[1]));
            vs2 = _mm512_add_pd(vs2, _mm512_add_pd(cs2[0], cs2[1]));
        }
        increments(lanes, pend, &mut last, &mut nlast, usize::MAX);
        std::arch::asm!("tilerelease", options(nostack, nomem));
        merge_lanes(acc, lanes, stride, L);
        let (s1, s2) = (
            sums.0 + _mm512_reduce_add_pd(vs),
            sums.1 + _mm512_reduce_add_pd(vs2),
        );
        super::avx512::finish_tile(acc, lohi.0, lohi.1, s1, s2, p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The packed product reproduces `x_p . x_q` within the bound [`eps`] is built on, and to
    /// single precision.
    /// Ignored by default (most processors have no tile unit; the AMX pass as a whole is
    /// checked by the histogram tests wherever it runs); on a processor with AMX-BF16 run it
    /// with `cargo test --release -- --ignored packed_products`.
    #[test]
    #[ignore = "needs AMX-BF16 (Intel Sapphire Rapids or later): run with --ignored there"]
    fn packed_products_are_within_the_bound() {
        assert!(available(), "this processor has no AMX-BF16");
        let (n, dim) = (64, 99);
        let x: Vec<f64> = (0..n * dim)
            .map(|i| (((i * 7919) % 1009) as f64 / 504.5 - 1.0) * 10f64.powi(-((i % 5) as i32)))
            .collect();
        let norms = x
            .chunks(dim)
            .map(|r| r.iter().map(|v| v * v).sum())
            .collect();
        let pk = Packed::new(&x, dim, norms);
        let mut c = vec![0f32; 32 * 32];
        let chunks = pk.k / 32;
        // SAFETY: available() above; blocks inside the packed buffers.
        unsafe {
            std::arch::asm!("ldtilecfg [{}]", in(reg) CONFIG.0.as_ptr());
            let o = Operands {
                a0: pk.rows.as_ptr().cast::<u16>(),
                a1: pk.rows.as_ptr().cast::<u16>().add(chunks * 512),
                b0: pk.cols.as_ptr().cast::<u16>().add(2 * chunks * 512),
                b1: pk.cols.as_ptr().cast::<u16>().add(3 * chunks * 512),
            };
            block(&o, chunks, c.as_mut_ptr());
            std::arch::asm!("tilerelease");
        }
        let row = |p: usize| &x[p * dim..(p + 1) * dim];
        let mut worst = 0.0f64;
        for p in 0..32 {
            for q in 0..32 {
                let (a, b) = (row(p), row(32 + q));
                let g: f64 = a.iter().zip(b).map(|(u, v)| u * v).sum();
                let na: f64 = a.iter().map(|u| u * u).sum();
                let nb: f64 = b.iter().map(|u| u * u).sum();
                let e = (c[p * 32 + q] as f64 - g).abs() / (na + nb);
                worst = worst.max(e);
            }
        }
        // The bound holds, and the products are as close as single-precision ones: within 4 u
        // of `|x_p|^2 + |x_q|^2` (0.5 u here; without `l l`, `h r` and `r h`, 17 u).
        assert!(
            worst > 0.0 && worst * 2.0 <= pk.eps as f64 && worst <= 4.0 * 2f64.powi(-24),
            "relative error {worst}, bound {}",
            pk.eps
        );
    }
}
