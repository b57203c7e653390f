//! The exact pass: tiles of the upper triangle in parallel, the provisional bracket and its
//! one-pass check, the certificate of the certified builds, and the arithmetic shared by
//! every build ([`Real`], [`Binning`], [`Pass`], the accumulator [`Acc`]).

use super::*;
/// Fixed-point scale of the moment accumulators.
pub(super) const FIXED: f64 = (1u64 << 40) as f64;

/// Distances set aside (in all) before giving up on the one-pass result.
pub(super) const SIDE_CAP: usize = 1 << 24;

#[derive(Clone)]
pub(super) struct Acc {
    pub(super) counts: Vec<u64>,
    pub(super) sum: u128,
    pub(super) sum_sq: u128,
    pub(super) min2: f64,
    pub(super) max2: f64,
    /// Distances within the guard band of a provisional edge (not in `counts`).
    pub(super) side: Vec<f64>,
    /// `side` reached [`SIDE_CAP`]: the one-pass result is void.
    pub(super) side_full: bool,
}

impl Acc {
    pub(super) fn new(bins: usize) -> Self {
        Acc {
            counts: vec![0; bins + 1],
            sum: 0,
            sum_sq: 0,
            min2: f64::INFINITY,
            max2: f64::NEG_INFINITY,
            side: Vec::new(),
            side_full: false,
        }
    }
    pub(super) fn merge(mut self, mut o: Acc) -> Acc {
        self.counts
            .iter_mut()
            .zip(&o.counts)
            .for_each(|(a, b)| *a += b);
        self.sum += o.sum;
        self.sum_sq += o.sum_sq;
        // NaN-propagating: a NaN distance anywhere must reach the finiteness check.
        let nan = self.min2.is_nan() || o.min2.is_nan();
        self.min2 = if nan { f64::NAN } else { self.min2.min(o.min2) };
        let nan = self.max2.is_nan() || o.max2.is_nan();
        self.max2 = if nan { f64::NAN } else { self.max2.max(o.max2) };
        self.side_full |= o.side_full || self.side.len() + o.side.len() > SIDE_CAP;
        if !self.side_full {
            self.side.append(&mut o.side);
        }
        self
    }
}

/// Equal bins on `[min, max]`.
#[derive(Clone, Copy)]
pub(super) struct Binning {
    pub(super) min: f64,
    pub(super) inv_delta: f64,
    pub(super) bins: usize,
}

/// What a binning pass does with each pair: bin it, or set it aside when it lies within
/// `guard` bins of an edge; moments are scaled by `scale`.
#[derive(Clone, Copy)]
pub(super) struct Pass {
    pub(super) bin: Binning,
    pub(super) guard: f64,
    pub(super) scale: f64,
}

impl Binning {
    pub(super) fn new(min: f64, max: f64, bins: usize) -> Self {
        Binning {
            min,
            inv_delta: if max > min {
                bins as f64 / (max - min)
            } else {
                0.0
            },
            bins,
        }
    }

    /// Bin of distance `d`: `ceil((d - min) / delta)` clamped to `[0, bins]` (NaN gives 0).
    #[inline(always)]
    pub(super) fn index(&self, d: f64) -> usize {
        ((d - self.min) * self.inv_delta)
            .ceil()
            .clamp(0.0, self.bins as f64) as usize
    }
}

/// The exact histogram, and whether one pass sufficed (`one_pass = false` forces two).
pub(super) fn exact(
    emb: &Embedding,
    params: &HistogramParams,
    one_pass: bool,
    kernel: Kernel,
) -> Result<(PairHistogram, bool), HistogramError> {
    // The one gate every pass goes through: no build runs on a processor that lacks one of
    // its instructions (the builds below only fall back to ones whose features these imply).
    kernel.check()?;
    match params.precision {
        Precision::F64 => exact_in::<f64>(emb, &emb.data, params, one_pass, kernel),
        Precision::F32 => {
            let data: Vec<f32> = emb.data.iter().map(|&v| v as f32).collect();
            exact_in::<f32>(emb, &data, params, one_pass, kernel)
        }
    }
}

pub(super) fn exact_in<T: Real>(
    emb: &Embedding,
    data: &[T],
    params: &HistogramParams,
    one_pass: bool,
    kernel: Kernel,
) -> Result<(PairHistogram, bool), HistogramError> {
    let n = emb.n;
    let x = MatRef::from_row_major_slice(data, n, emb.dim);
    let norms: Vec<T> = (0..n)
        .map(|p| T::of(emb.row(p).iter().map(|v| v * v).sum()))
        .collect();
    // A NaN or infinite coordinate makes its squared norm non-finite; with finite norms no
    // Gram distance is NaN (an overflow to infinity shows in the extremes).
    if !norms.iter().all(|v| v.wide().is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    // Tiles start on multiples of 16 rows (the fused kernels' panels).
    let t = params.tile.max(16).next_multiple_of(16);
    let nt = n.div_ceil(t);
    // The fused kernels need at least one coordinate. The AMX pass serves double precision:
    // in single precision the AVX-512 pass is as fast, and its moments are those of `f32`.
    let kernel = match kernel {
        Kernel::Avx512 | Kernel::Amx if emb.dim == 0 => Kernel::Avx2,
        Kernel::Amx if std::any::TypeId::of::<T>() != std::any::TypeId::of::<f64>() => {
            Kernel::Avx512
        }
        k => k,
    };
    #[cfg(target_arch = "x86_64")]
    let packed = if matches!(kernel, Kernel::Avx512 | Kernel::Amx) {
        avx512::pack(data, emb.dim, 64 / std::mem::size_of::<T>(), avx512::V - 1)
    } else {
        Vec::new()
    };
    #[cfg(target_arch = "x86_64")]
    let tiles_bf16 = (kernel == Kernel::Amx)
        .then(|| amx::Packed::new(&emb.data, emb.dim, norms.iter().map(|v| v.wide()).collect()));
    // The AVX2 and AVX-512 builds of the f64 pass: f32 products with a certificate.
    #[cfg(target_arch = "x86_64")]
    let operands32 = match kernel {
        Kernel::Avx2 | Kernel::Avx512
            if std::any::TypeId::of::<T>() == std::any::TypeId::of::<f64>() =>
        {
            let wide: Vec<f64> = norms.iter().map(|v| v.wide()).collect();
            let width = if kernel == Kernel::Avx512 { 16 } else { 8 };
            certified::Single::new(&emb.data, emb.dim, &wide, width)
        }
        _ => None,
    };
    let block = |i0: usize, j0: usize| Block {
        i0,
        ni: t.min(n - i0),
        j0,
        nj: t.min(n - j0),
    };
    let tiles: Vec<Block> = (0..nt)
        .flat_map(|i| (i..nt).map(move |j| (i, j)))
        .map(|(i, j)| block(i * t, j * t))
        .collect();
    // Every pair of the diagonal tiles, and of diagonal tiles shifted by half a tile (pairs
    // across tile borders): the closest pairs are mostly among vertices close in mesh order.
    let near: Vec<Block> = (0..nt)
        .map(|i| block(i * t, i * t))
        .chain((0..nt).filter_map(|i| {
            // On a multiple of 16 rows, as the fused kernels' panels need.
            let at = i * t + (t / 2).next_multiple_of(16);
            (at + 1 < n && nt > 1).then(|| block(at, at))
        }))
        .collect();
    let bins = params.bins;
    #[cfg_attr(not(target_arch = "x86_64"), allow(unused_variables))]
    // `certify`: the f64 AVX2 and AVX-512 passes run on f32 products with a certificate.
    let run = |tiles: &[Block],
               pass: Option<Pass>,
               kernel: Kernel,
               th: Thresholds,
               certify: bool|
     -> Acc {
        tiles
            .par_iter()
            .fold(
                || {
                    let scratch = (
                        Scratch::<T>::default(),
                        AmxScratch::default(),
                        Vec::<u64>::new(),
                    );
                    (Acc::new(bins), None::<Mat<T>>, scratch)
                },
                |(mut acc, mut g, mut scratch), b| {
                    // After a stop, the remaining tiles are passed over (the pass then fails).
                    if crate::cancel::requested() {
                        return (acc, g, scratch);
                    }
                    let ex = Exact {
                        data: &emb.data,
                        dim: emb.dim,
                        i0: b.i0,
                        j0: b.j0,
                    };
                    #[cfg(target_arch = "x86_64")]
                    if let (Kernel::Amx, Some(p), Some(pk)) = (kernel, pass, &tiles_bf16) {
                        // SAFETY: `Kernel::Amx` is only chosen where `amx::available()`, and
                        // `pk` packs this embedding.
                        unsafe {
                            amx::tile(&mut acc, &ex, pk, b, b.i0 == b.j0, p, th, &mut scratch.1)
                        };
                        return (acc, g, scratch);
                    }
                    #[cfg(target_arch = "x86_64")]
                    if let (Kernel::Avx2 | Kernel::Avx512, true, Some(p), Some(sg)) =
                        (kernel, certify, pass, &operands32)
                    {
                        let (diagonal, lanes) = (b.i0 == b.j0, &mut scratch.2);
                        // SAFETY: the kernel passed `check()` (AVX-512 implies AVX2 and FMA
                        // there); `sg` is this embedding, packed for this kernel.
                        unsafe {
                            if kernel == Kernel::Avx512 {
                                certified::tile512(&mut acc, &ex, sg, b, diagonal, p, th, lanes)
                            } else {
                                certified::tile(&mut acc, &ex, sg, b, diagonal, p, th, lanes)
                            }
                        };
                        return (acc, g, scratch);
                    }
                    #[cfg(target_arch = "x86_64")]
                    if let (Kernel::Avx512 | Kernel::Amx, Some(p)) = (kernel, pass) {
                        // SAFETY: both are only chosen where `avx512::available()`.
                        unsafe {
                            T::fused_avx512(&mut acc, &ex, &packed, &norms, b, p, &mut scratch.0)
                        };
                        return (acc, g, scratch);
                    }
                    let gm = g.get_or_insert_with(|| Mat::<T>::zeros(t, t));
                    let mut gv = gm.as_mut().submatrix_mut(0, 0, b.ni, b.nj);
                    matmul(
                        gv.as_mut(),
                        Accum::Replace,
                        x.subrows(b.i0, b.ni),
                        x.subrows(b.j0, b.nj).transpose(),
                        T::of(1.0),
                        Par::Seq,
                    );
                    tile(
                        &mut acc,
                        ex,
                        gv.as_ref(),
                        &norms[b.i0..b.i0 + b.ni],
                        &norms[b.j0..b.j0 + b.nj],
                        b.i0 == b.j0,
                        pass,
                        kernel,
                    );
                    (acc, g, scratch)
                },
            )
            .map(|(acc, _, _)| acc)
            .reduce(|| Acc::new(bins), Acc::merge)
    };
    // The provisional bracket: the near pairs above, and the points farthest out against all.
    // The fused kernels bin as they go; a pass on a throwaway bracket gives the extremes (its
    // counts and sums are dropped).
    let extremes = matches!(kernel, Kernel::Avx512 | Kernel::Amx).then(|| Pass {
        bin: Binning::new(0.0, 1.0, bins),
        guard: 0.0,
        scale: 0.0,
    });
    // The AMX pass takes its extremes from recomputed pairs; the guess is the AVX-512 pass's.
    let guess_kernel = if kernel == Kernel::Amx {
        Kernel::Avx512
    } else {
        kernel
    };
    let near2 = closest_pairs_probe(data, emb.dim, &norms, &emb.data);
    let plain_far2 = || farthest_pair_d2(x, &norms);
    // The certified pass takes the probe and the guess on `f32` products too: the probe's
    // candidates and the near tiles' pairs that could be extremes recomputed in `f64`.
    #[cfg(target_arch = "x86_64")]
    let certified_far2 = operands32.as_ref().and_then(|s| {
        s.farthest(&Exact {
            data: &emb.data,
            dim: emb.dim,
            i0: 0,
            j0: 0,
        })
    });
    #[cfg(not(target_arch = "x86_64"))]
    let certified_far2: Option<f64> = None;
    let far2 = certified_far2.unwrap_or_else(plain_far2);
    let guess = if certified_far2.is_some() {
        // Pairs below the closest probe's or above the farthest probe's are recomputed (the
        // thresholds rounded outwards), so the extremes are those of the plain guess; a sure
        // pair lies inside the throwaway bracket, whose counts are dropped.
        let th = Thresholds {
            lo: f32_at_least(near2),
            hi: f32_at_most(far2),
        };
        let pass = Pass {
            bin: Binning::new(near2.max(0.0).sqrt(), far2.max(0.0).sqrt(), bins),
            guard: 0.0,
            scale: 0.0,
        };
        run(&near, Some(pass), kernel, th, true)
    } else {
        run(&near, extremes, guess_kernel, Thresholds::NONE, false)
    };
    if crate::cancel::requested() {
        return Err(HistogramError::Interrupted);
    }
    let (lo2, hi2) = (guess.min2.min(near2), guess.max2.max(far2));
    if !(lo2.is_finite() && hi2.is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    let (a, b) = (lo2.max(0.0).sqrt(), hi2.max(0.0).sqrt());
    let guard = T::GUARD_BINS / bins as f64 * (b - a);
    let scale = if b > 0.0 { 1.0 / b } else { 0.0 };
    let first = Pass {
        bin: Binning::new(a, b, bins),
        guard: if b > a { T::GUARD_BINS } else { 0.0 },
        scale,
    };
    // Pairs that may hold an extreme (for the AMX pass, in f64 only): the provisional ones are
    // real pairs, and their squared distances in the f64 Gram form are within
    // `(dim + 3) u (rp + rq + 2 |x_p| |x_q|)` of the truth (under `8 (dim + 3) u` of the largest
    // squared norm; 1e-13 of them unless they cancelled, and cancelled ones are recomputed),
    // so the closest pair lies below `lo` and the farthest above `hi`.
    let top_norm = norms.iter().fold(0.0f64, |m, v| m.max(v.wide()));
    let cancelled = 4.0 * (emb.dim + 3) as f64 * f64::EPSILON * top_norm;
    let th = Thresholds {
        lo: (lo2.max(0.0) * 1.01 + cancelled) as f32,
        hi: (hi2 * (1.0 - 1e-3)) as f32,
    };
    let mut kernel = kernel;
    #[cfg(target_arch = "x86_64")]
    let mut certify = operands32.is_some();
    #[cfg(not(target_arch = "x86_64"))]
    let mut certify = false;
    let mut acc = run(&tiles, Some(first), kernel, th, certify);
    if crate::cancel::requested() {
        return Err(HistogramError::Interrupted);
    }
    // The certificate of the AMX pass and of the certified AVX2 and AVX-512 passes: a
    // recomputed pair at or beyond each threshold (every other pair lies strictly between
    // them).
    if (kernel == Kernel::Amx || certify) && !(acc.min2 <= th.lo as f64 && acc.max2 >= th.hi as f64)
    {
        tracing::debug!(
            min2 = acc.min2,
            max2 = acc.max2,
            lo = th.lo,
            hi = th.hi,
            kernel = kernel.name(),
            "certified pass without an extreme inside its thresholds; plain pass"
        );
        if kernel == Kernel::Amx {
            kernel = Kernel::Avx512;
        }
        #[cfg(test)]
        CERTIFICATE_FAILED.with(|c| c.set(c.get() + 1));
        certify = false;
        acc = run(&tiles, Some(first), kernel, th, certify);
        if crate::cancel::requested() {
            return Err(HistogramError::Interrupted);
        }
    }
    if !(acc.min2.is_finite() && acc.max2.is_finite()) {
        return Err(HistogramError::NonFinite);
    }
    let (min, max) = (acc.min2.max(0.0).sqrt(), acc.max2.max(0.0).sqrt());
    let exact_bracket = Binning::new(min, max, bins);
    let held = if b > a {
        (min - a).abs() <= guard / 4.0 && (max - b).abs() <= guard / 4.0
    } else {
        min == a && max == b
    };
    let single = held && !acc.side_full && one_pass;
    let counts = if single {
        let mut counts = acc.counts;
        // The arithmetic of a second pass: single-precision distances (stored negated) against
        // the bracket rounded to single precision, the others in double precision.
        let (min32, inv32, top32) = (
            exact_bracket.min as f32,
            exact_bracket.inv_delta as f32,
            bins as f32,
        );
        for &d in &acc.side {
            let i = if d.is_sign_negative() {
                ((-d as f32 - min32) * inv32).ceil().clamp(0.0, top32) as usize
            } else {
                exact_bracket.index(d)
            };
            counts[i] += 1;
        }
        tracing::debug!(set_aside = acc.side.len(), "pair histogram in one pass");
        counts
    } else {
        tracing::debug!(
            guess_min = a,
            guess_max = b,
            min,
            max,
            "provisional bracket missed; second pass"
        );
        let second = Pass {
            bin: exact_bracket,
            guard: 0.0,
            scale,
        };
        run(&tiles, Some(second), kernel, Thresholds::NONE, certify).counts
    };
    if crate::cancel::requested() {
        return Err(HistogramError::Interrupted);
    }
    let n_pairs = (n as u64) * (n as u64 - 1) / 2;
    let mut h = finish(counts, acc.sum, acc.sum_sq, scale, n_pairs, min, max, None);
    tracing::debug!(
        kernel = kernel.name(),
        one_pass = single,
        "exact pair histogram"
    );
    h.kernel = Some(kernel);
    Ok((h, single))
}

#[cfg(test)]
thread_local! {
    /// Certified passes on this thread whose certificate failed (so the plain pass ran).
    pub(super) static CERTIFICATE_FAILED: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// The least `f32` at or above `v` (infinity above the `f32` range).
fn f32_at_least(v: f64) -> f32 {
    let r = v as f32;
    if f64::from(r) < v {
        r.next_up()
    } else {
        r
    }
}

/// The greatest `f32` at or below `v`.
fn f32_at_most(v: f64) -> f32 {
    let r = v as f32;
    if f64::from(r) > v {
        r.next_down()
    } else {
        r
    }
}

/// The embedding in double precision and where a tile starts, so that single-precision
/// passes can recompute in `f64` the pairs whose Gram distance cancels (close pairs).
#[derive(Clone, Copy)]
pub(super) struct Exact<'a> {
    pub(super) data: &'a [f64],
    pub(super) dim: usize,
    pub(super) i0: usize,
    pub(super) j0: usize,
}

impl Exact<'_> {
    /// `|x_p - x_q|^2`, directly (eight partial sums, so that it vectorises).
    #[inline]
    pub(super) fn d2(&self, p: usize, q: usize) -> f64 {
        let (a, b) = (
            &self.data[p * self.dim..(p + 1) * self.dim],
            &self.data[q * self.dim..(q + 1) * self.dim],
        );
        let mut acc = [0.0f64; 8];
        let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
        let tail: f64 = ca
            .remainder()
            .iter()
            .zip(cb.remainder())
            .map(|(u, v)| (u - v) * (u - v))
            .sum();
        for (u, v) in ca.zip(cb) {
            for l in 0..8 {
                let d = u[l] - v[l];
                acc[l] += d * d;
            }
        }
        ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])) + tail
    }
}

/// A single-precision Gram distance below this fraction of `|x_p|^2 + |x_q|^2` has lost most
/// of its digits to cancellation and is recomputed in `f64`.
pub(super) const CLOSE: f32 = 1e-3;

/// Squared distances at or beyond which the AMX pass recomputes a pair in `f64`, because it
/// may be the closest (`<= lo`) or the farthest (`>= hi`); see `src/histogram/amx.rs`.
#[derive(Clone, Copy)]
pub(super) struct Thresholds {
    pub(super) lo: f32,
    pub(super) hi: f32,
}

impl Thresholds {
    /// No pair is recomputed for the extremes (they are known).
    pub(super) const NONE: Thresholds = Thresholds {
        lo: f32::NEG_INFINITY,
        hi: f32::INFINITY,
    };
}

/// Rows `i0..i0 + ni` against rows `j0..j0 + nj` (upper triangle only when `i0 == j0`).
pub(super) struct Block {
    pub(super) i0: usize,
    pub(super) ni: usize,
    pub(super) j0: usize,
    pub(super) nj: usize,
}

/// Column `c` of a tile's Gram block, as a slice (the blocks are column-major).
#[inline(always)]
pub(super) fn column<T>(g: MatRef<'_, T>, c: usize) -> &[T] {
    g.col(c)
        .try_as_col_major()
        .expect("contiguous tile")
        .as_slice()
}

/// One tile: squared distances from the Gram block, then extremes (no pass) or bins, in the
/// portable or the AVX2 build (vector sqrt, min/max and rounding instead of a libm `ceil`
/// call per pair).
#[allow(clippy::too_many_arguments)]
pub(super) fn tile<T: Real>(
    acc: &mut Acc,
    ex: Exact<'_>,
    g: MatRef<'_, T>,
    ni: &[T],
    nj: &[T],
    diagonal: bool,
    pass: Option<Pass>,
    kernel: Kernel,
) {
    #[cfg(target_arch = "x86_64")]
    if kernel != Kernel::Portable {
        // SAFETY: both vector builds are only chosen where AVX2 and FMA were detected.
        unsafe { tile_avx2(acc, ex, g, ni, nj, diagonal, pass) };
        return;
    }
    let _ = kernel;
    tile_body(acc, ex, g, ni, nj, diagonal, pass, false)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(super) fn tile_body<T: Real>(
    acc: &mut Acc,
    ex: Exact<'_>,
    g: MatRef<'_, T>,
    ni: &[T],
    nj: &[T],
    diagonal: bool,
    pass: Option<Pass>,
    simd: bool,
) {
    let (mut lo, mut hi) = (acc.min2, acc.max2);
    let (mut s, mut s2) = (0.0f64, 0.0f64);
    // Four interleaved copies of the counts (lane l of a chunk counts into copy l % 4), so
    // that runs of pairs in one bin do not wait on each other's increments; slot `bins + 1`
    // of each copy takes the pairs set aside.
    let stride = acc.counts.len() + 1;
    let mut lanes = vec![0u64; if pass.is_some() { 4 * stride } else { 0 }];
    for (c, &rq) in nj.iter().enumerate() {
        let rows = if diagonal { c } else { ni.len() };
        let col = &column(g, c)[..rows];
        let ni = &ni[..rows];
        match pass {
            None => {
                let mut nan = false;
                for (r, (&rp, &gpq)) in ni.iter().zip(col).enumerate() {
                    let d2 = T::d2_checked(rp, rq, gpq, &ex, ex.i0 + r, ex.j0 + c);
                    nan |= d2.is_nan();
                    lo = lo.min(d2);
                    hi = hi.max(d2);
                }
                if nan {
                    (lo, hi) = (f64::NAN, f64::NAN);
                }
            }
            Some(p) => {
                let (ds, ds2) = T::bin_column(
                    acc,
                    &mut lanes,
                    stride,
                    ni,
                    col,
                    rq,
                    p,
                    &mut lo,
                    &mut hi,
                    simd,
                    &ex,
                    ex.j0 + c,
                );
                s += ds;
                s2 += ds2;
            }
        }
    }
    if pass.is_some() {
        for (i, c) in acc.counts.iter_mut().enumerate() {
            *c += (0..4).map(|l| lanes[l * stride + i]).sum::<u64>();
        }
    }
    acc.min2 = lo;
    acc.max2 = hi;
    if let Some(p) = pass {
        // Per-tile sums are deterministic; their fixed-point images add up in any order.
        acc.sum += (s * p.scale * FIXED) as u128;
        acc.sum_sq += (s2 * p.scale * p.scale * FIXED) as u128;
    }
}

/// The arithmetic of an exact pass: `f64` (the reference) or `f32`.
pub(super) trait Real:
    faer::traits::ComplexField + Copy + Default + Send + Sync + 'static
{
    /// Guard band around provisional edges, in bins: well above the rounding of `t`.
    const GUARD_BINS: f64;
    /// Rounds an `f64`.
    fn of(v: f64) -> Self;
    /// Widens to `f64`.
    fn wide(self) -> f64;
    /// `rp + rq - 2 g` in this arithmetic, widened.
    fn d2(rp: Self, rq: Self, g: Self) -> f64;
    /// [`Real::d2`] of rows `p` and `q`, recomputed in `f64` where it cancelled.
    fn d2_checked(rp: Self, rq: Self, g: Self, ex: &Exact<'_>, p: usize, q: usize) -> f64;
    /// Bins one column (column `q`) of a tile (see [`bin_column`]).
    #[allow(clippy::too_many_arguments)]
    fn bin_column(
        acc: &mut Acc,
        lanes: &mut [u64],
        stride: usize,
        ni: &[Self],
        col: &[Self],
        rq: Self,
        p: Pass,
        lo: &mut f64,
        hi: &mut f64,
        simd: bool,
        ex: &Exact<'_>,
        q: usize,
    ) -> (f64, f64);
    /// The fused AVX-512 pass over one tile (see [`avx512`]).
    ///
    /// # Safety
    /// The processor must have the features `avx512::available` checks.
    /// # Safety
    /// As [`Real::fused_avx512`]: the processor has the features `avx512::available` checks.
    #[cfg(target_arch = "x86_64")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn fused_avx512(
        acc: &mut Acc,
        ex: &Exact<'_>,
        x: &[Self],
        norms: &[Self],
        b: &Block,
        p: Pass,
        s: &mut avx512::Scratch<Self>,
    );
}

impl Real for f64 {
    const GUARD_BINS: f64 = 1e-6;
    fn of(v: f64) -> Self {
        v
    }
    fn wide(self) -> f64 {
        self
    }
    #[inline(always)]
    fn d2(rp: f64, rq: f64, g: f64) -> f64 {
        rp + rq - 2.0 * g
    }
    #[inline(always)]
    fn d2_checked(rp: f64, rq: f64, g: f64, ex: &Exact<'_>, p: usize, q: usize) -> f64 {
        let v = rp + rq - 2.0 * g;
        if v < CLOSE as f64 * (rp + rq) {
            ex.d2(p, q)
        } else {
            v
        }
    }
    #[inline(always)]
    fn bin_column(
        acc: &mut Acc,
        lanes: &mut [u64],
        stride: usize,
        ni: &[f64],
        col: &[f64],
        rq: f64,
        p: Pass,
        lo: &mut f64,
        hi: &mut f64,
        simd: bool,
        ex: &Exact<'_>,
        q: usize,
    ) -> (f64, f64) {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: `simd` is set only by `tile_avx2`, after detecting AVX2 and FMA.
            return unsafe { bin_column_avx2(acc, lanes, stride, ni, col, rq, p, lo, hi, ex, q) };
        }
        let _ = simd;
        bin_column(acc, lanes, stride, ni, col, rq, p, lo, hi, ex, q)
    }
    /// # Safety
    /// As [`Real::fused_avx512`]: the processor has the features `avx512::available` checks.
    #[cfg(target_arch = "x86_64")]
    unsafe fn fused_avx512(
        acc: &mut Acc,
        ex: &Exact<'_>,
        x: &[f64],
        norms: &[f64],
        b: &Block,
        p: Pass,
        s: &mut avx512::Scratch<f64>,
    ) {
        unsafe { avx512::tile_f64(acc, ex, x, ex.dim, norms, b, b.i0 == b.j0, p, s) }
    }
}

impl Real for f32 {
    // t <= bins is accurate to a few f32 ulps (1e-5 bins at t = 99).
    const GUARD_BINS: f64 = 1e-4;
    fn of(v: f64) -> Self {
        v as f32
    }
    fn wide(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn d2(rp: f32, rq: f32, g: f32) -> f64 {
        (rp + rq - 2.0 * g) as f64
    }
    #[inline(always)]
    fn d2_checked(rp: f32, rq: f32, g: f32, ex: &Exact<'_>, p: usize, q: usize) -> f64 {
        let v = rp + rq - 2.0 * g;
        if v < CLOSE * (rp + rq) {
            ex.d2(p, q)
        } else {
            v as f64
        }
    }
    #[inline(always)]
    fn bin_column(
        acc: &mut Acc,
        lanes: &mut [u64],
        stride: usize,
        ni: &[f32],
        col: &[f32],
        rq: f32,
        p: Pass,
        lo: &mut f64,
        hi: &mut f64,
        simd: bool,
        ex: &Exact<'_>,
        q: usize,
    ) -> (f64, f64) {
        #[cfg(target_arch = "x86_64")]
        if simd {
            // SAFETY: `simd` is set only by `tile_avx2`, after detecting AVX2 and FMA.
            return unsafe {
                bin_column_avx2_f32(acc, lanes, stride, ni, col, rq, p, lo, hi, ex, q)
            };
        }
        let _ = simd;
        bin_column_f32(acc, lanes, stride, ni, col, rq, p, lo, hi, ex, q)
    }
    /// # Safety
    /// As [`Real::fused_avx512`]: the processor has the features `avx512::available` checks.
    #[cfg(target_arch = "x86_64")]
    unsafe fn fused_avx512(
        acc: &mut Acc,
        ex: &Exact<'_>,
        x: &[f32],
        norms: &[f32],
        b: &Block,
        p: Pass,
        s: &mut avx512::Scratch<f32>,
    ) {
        unsafe { avx512::tile_f32(acc, ex, x, ex.dim, norms, b, b.i0 == b.j0, p, s) }
    }
}

/// Sets a pair aside (or marks the side buffer full).
#[inline(always)]
pub(super) fn set_aside(acc: &mut Acc, d: f64) {
    if acc.side.len() < SIDE_CAP {
        acc.side.push(d);
    } else {
        acc.side_full = true;
    }
}

/// Sets aside a pair whose distance was computed in single precision: stored negated (the
/// sign marks it) so that it is binned as a second single-precision pass would bin it.
#[inline(always)]
pub(super) fn set_aside_f32(acc: &mut Acc, d: f32) {
    set_aside(acc, -(d as f64));
}
