//! Many discrete Fréchet distances at once: one curve against a batch of others, each batch
//! member in its own SIMD lane.
//!
//! Lane `l` runs exactly the scalar programme of [`super::distance_within`] on its pair: the
//! same squared ground distances `(wx (a_i - b_j))^2 + (wf (F_i - F'_j))^2`, the same minima
//! and maxima, one square root at the end. Minima and maxima of finite numbers are exact, so
//! each lane's value is bit for bit the scalar one; no lane waits on another, and the
//! row-to-row dependency chain (a minimum, then a maximum) of one vector overlaps the next
//! vector's. Pairs this kernel does not take (unequal lengths, a non-finite value) go to the
//! scalar programme.
//!
//! Builds: `portable` (whatever the target's baseline vectorises: SSE2 on x86-64, NEON on
//! AArch64) and, on x86-64 processors that have it, `avx2` (the same code compiled for
//! 256-bit vectors). [`Build::best`] picks at run time; no build runs where its instructions
//! are missing.

use super::{Columns, GroundMetric};

/// Curves per batch: two AVX2 vectors of `f64` (four SSE2 or NEON ones).
pub const LANES: usize = 8;

/// A compiled form of the batched programme.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Build {
    /// The target's baseline vectors.
    Portable,
    /// 256-bit AVX2 vectors (x86-64 only).
    Avx2,
}

impl Build {
    /// Every build, slowest first.
    pub const ALL: [Build; 2] = [Build::Portable, Build::Avx2];

    /// Its name (`portable`, `avx2`).
    pub fn name(self) -> &'static str {
        match self {
            Build::Portable => "portable",
            Build::Avx2 => "avx2",
        }
    }

    /// Whether this processor can run it.
    pub fn available(self) -> bool {
        match self {
            Build::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Build::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            Build::Avx2 => false,
        }
    }

    /// The fastest build this processor runs.
    pub fn best() -> Build {
        if Build::Avx2.available() {
            Build::Avx2
        } else {
            Build::Portable
        }
    }
}

/// Fréchet distances from `a` to each of `bs`: `out[i]` is
/// `distance_within(a, bs[i], Frechet, g, limit)`, bit for bit, with the fastest build.
pub fn frechet_many(
    a: Columns<'_>,
    bs: &[Columns<'_>],
    g: GroundMetric,
    limit: f64,
) -> Vec<Option<f64>> {
    frechet_many_with(Build::best(), a, bs, g, limit)
}

/// [`frechet_many`] with a given build.
///
/// # Panics
/// If this processor cannot run `build` (see [`Build::available`]).
pub fn frechet_many_with(
    build: Build,
    a: Columns<'_>,
    bs: &[Columns<'_>],
    g: GroundMetric,
    limit: f64,
) -> Vec<Option<f64>> {
    assert!(
        build.available(),
        "the {} build of the Fréchet lanes needs AVX2, which this processor lacks",
        build.name()
    );
    let m = a.0.len();
    let finite = |c: Columns<'_>| c.0.iter().chain(c.1).all(|v| v.is_finite());
    let lanes_take = m > 0 && a.1.len() == m && finite(a) && g.wx.is_finite() && g.wf.is_finite();
    let scalar =
        |b: Columns<'_>| super::distance_within(a, b, super::DistanceKind::Frechet, g, limit);
    let mut out = vec![None; bs.len()];
    // The pairs the lanes take, in batches of LANES.
    let taken: Vec<usize> = (0..bs.len())
        .filter(|&i| {
            let b = bs[i];
            let ok = lanes_take && b.0.len() == m && b.1.len() == m && finite(b);
            if !ok {
                out[i] = scalar(b);
            }
            ok
        })
        .collect();
    let mut scratch = Scratch::new(m);
    for batch in taken.chunks(LANES) {
        scratch.load(batch.iter().map(|&i| bs[i]));
        let got = match build {
            Build::Portable => programme(a, &mut scratch, g, limit),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `build.available()` was asserted: this processor has AVX2.
            Build::Avx2 => unsafe { programme_avx2(a, &mut scratch, g, limit) },
            #[cfg(not(target_arch = "x86_64"))]
            Build::Avx2 => unreachable!("not available off x86-64"),
        };
        for (&i, d) in batch.iter().zip(got) {
            out[i] = d;
        }
    }
    out
}

/// A batch in lane-major order (`bx[j][l]` is point `j` of lane `l`'s curve) and the
/// programme's row.
struct Scratch {
    bx: Vec<[f64; LANES]>,
    bf: Vec<[f64; LANES]>,
    row: Vec<[f64; LANES]>,
}

impl Scratch {
    fn new(m: usize) -> Scratch {
        Scratch {
            bx: vec![[0.0; LANES]; m],
            bf: vec![[0.0; LANES]; m],
            row: vec![[0.0; LANES]; m],
        }
    }

    /// Loads up to LANES curves of the scratch's length; missing lanes repeat the first
    /// curve (their results are dropped).
    fn load<'a>(&mut self, curves: impl Iterator<Item = Columns<'a>>) {
        let mut n = 0;
        for (l, c) in curves.enumerate() {
            for j in 0..self.bx.len() {
                self.bx[j][l] = c.0[j];
                self.bf[j][l] = c.1[j];
            }
            n = l + 1;
        }
        for j in 0..self.bx.len() {
            for l in n..LANES {
                self.bx[j][l] = self.bx[j][0];
                self.bf[j][l] = self.bf[j][0];
            }
        }
    }
}

/// The AVX2 compilation of [`programme`].
///
/// # Safety
/// The processor must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn programme_avx2(
    a: Columns<'_>,
    s: &mut Scratch,
    g: GroundMetric,
    limit: f64,
) -> [Option<f64>; LANES] {
    programme(a, s, g, limit)
}

/// `min` and `max` as single vector instructions; equal to `f64::min`/`max` on the
/// non-NaN values the programme sees.
#[inline(always)]
fn lo(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn hi(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// The weighted differences `(wx dx, wf dF)`; unweighted (`W` false) when both weights are 1,
/// which is the same value (a product by 1 is exact) for two multiplications less a cell.
#[inline(always)]
fn weigh<const W: bool>(wx: f64, dx: f64, wf: f64, df: f64) -> (f64, f64) {
    if W {
        (wx * dx, wf * df)
    } else {
        (dx, df)
    }
}

/// [`table`], without the weights' products when both are 1.
#[inline(always)]
fn programme(a: Columns<'_>, s: &mut Scratch, g: GroundMetric, limit: f64) -> [Option<f64>; LANES] {
    if g.wx == 1.0 && g.wf == 1.0 {
        table::<false>(a, s, g, limit)
    } else {
        table::<true>(a, s, g, limit)
    }
}

/// The coupling table of `a` against every lane, a row (a point of `a`) at a time, only
/// over the band of columns where some lane's cell can still be at most `limit`.
///
/// A cell's value is the maximum of its ground distance and the least of its three
/// predecessors. Cells outside the band are read as infinite: that only raises values, and a
/// cell whose exact value is within `limit` has its least predecessor within it too, inside
/// the band, so it is computed exactly; so is every distance within `limit`.
#[inline(always)]
fn table<const W: bool>(
    a: Columns<'_>,
    s: &mut Scratch,
    g: GroundMetric,
    limit: f64,
) -> [Option<f64>; LANES] {
    type V = [f64; LANES];
    let m = a.0.len();
    let (wx, wf) = (g.wx, g.wf);
    let (bx, bf, row) = (&s.bx[..m], &s.bf[..m], &mut s.row[..m]);
    let d2 = |i: usize, j: usize| -> V {
        let mut d = [0.0; LANES];
        for l in 0..LANES {
            let (dx, df) = weigh::<W>(wx, a.0[i] - bx[j][l], wf, a.1[i] - bf[j][l]);
            d[l] = dx * dx + df * df;
        }
        d
    };
    // Cells beyond `stop` in every lane are dead: their square root exceeds `limit` (with a
    // margin for the rounding of the square), and so does every coupling through them.
    let stop = limit * limit * (1.0 + 1e-12);
    let alive = |v: &V| v.iter().any(|&x| !(x > stop));
    let inf = [f64::INFINITY; LANES];
    // Row 0: the coupling can only move along `b`; every coupling starts at (0, 0).
    let mut left = d2(0, 0);
    if !alive(&left) {
        return [None; LANES];
    }
    row[0] = left;
    // Columns `band` of the previous row may hold live cells; outside it, all are dead.
    let (mut lo_col, mut hi_col) = (0usize, 0usize);
    for j in 1..m {
        let d = d2(0, j);
        for l in 0..LANES {
            left[l] = hi(left[l], d[l]);
        }
        if !alive(&left) {
            break;
        }
        row[j] = left;
        hi_col = j;
    }
    for i in 1..m {
        let (ax, af) = (a.0[i], a.1[i]);
        let (mut left, mut diag) = (inf, inf);
        let (mut first, mut last) = (None, 0);
        for j in lo_col..m {
            let up = if j <= hi_col { row[j] } else { inf };
            let (x, f) = (&bx[j], &bf[j]);
            for l in 0..LANES {
                let (dx, df) = weigh::<W>(wx, ax - x[l], wf, af - f[l]);
                let d = dx * dx + df * df;
                left[l] = hi(lo(lo(up[l], diag[l]), left[l]), d);
            }
            row[j] = left;
            diag = up;
            // Where the live cells start, and how far right they reach past the band.
            if first.is_none() || j > hi_col {
                if alive(&left) {
                    first.get_or_insert(j);
                    last = j;
                } else if j > hi_col {
                    break;
                }
            }
        }
        match first {
            None => return [None; LANES],
            Some(f) => (lo_col, hi_col) = (f, hi_col.max(last)),
        }
    }
    if hi_col + 1 < m {
        return [None; LANES];
    }
    let last = row[m - 1];
    let mut out = [None; LANES];
    for l in 0..LANES {
        let d = last[l].sqrt();
        out[l] = (!(d > limit)).then_some(d);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::curve::{distance_within, DistanceKind};

    /// Curves of `m` points (a few of unequal length or with a NaN, for the scalar path).
    fn curves(n: usize, m: usize, seed: u64) -> Vec<(Vec<f64>, Vec<f64>)> {
        let mut s = seed;
        let mut rnd = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n)
            .map(|c| {
                let len = if c % 11 == 5 { m + 3 } else { m };
                let (x0, p) = (rnd() - 0.5, 0.5 + 2.0 * rnd());
                let mut x: Vec<f64> = (0..len).map(|i| x0 + i as f64 / len as f64).collect();
                let f: Vec<f64> = (0..len)
                    .map(|i| ((i as f64 + rnd()) / len as f64).powf(p))
                    .collect();
                if c % 13 == 7 {
                    x[len / 2] = f64::NAN;
                }
                (x, f)
            })
            .collect()
    }

    /// Which builds this processor runs, checked against `WDD_EXPECT_KERNELS` where CI runs
    /// the tests as another processor (the histogram's convention: `avx2` listed or not).
    fn runnable() -> Vec<Build> {
        let ran: Vec<Build> = Build::ALL.into_iter().filter(|b| b.available()).collect();
        if let Ok(expect) = std::env::var("WDD_EXPECT_KERNELS") {
            let want_avx2 = expect.split(',').any(|k| k == "avx2");
            assert_eq!(Build::Avx2.available(), want_avx2, "expected: {expect}");
        }
        for b in Build::ALL {
            if !b.available() {
                eprintln!("Fréchet lanes: {} not run on this processor", b.name());
            }
        }
        assert_eq!(Build::best(), *ran.last().unwrap());
        ran
    }

    #[test]
    fn every_build_is_the_scalar_programme_bit_for_bit() {
        let builds = runnable();
        for (m, wf) in [(1, 1.0), (2, 1.0), (17, 2.5), (100, 1.0)] {
            let cs = curves(45, m, m as u64);
            let cols: Vec<Columns<'_>> = cs.iter().map(|(x, f)| (&x[..], &f[..])).collect();
            let g = GroundMetric { wx: 1.0, wf };
            for q in [0, 3, 5, 7] {
                let full: Vec<Option<f64>> = cols
                    .iter()
                    .map(|&b| distance_within(cols[q], b, DistanceKind::Frechet, g, f64::INFINITY))
                    .collect();
                let mut finite: Vec<f64> = full
                    .iter()
                    .flatten()
                    .copied()
                    .filter(|d| d.is_finite())
                    .collect();
                finite.sort_by(f64::total_cmp);
                // Limits that keep all, some (one exactly at a distance), none (curve 7 has a
                // NaN: its distances are all NaN).
                let mut limits = vec![f64::INFINITY, 0.0];
                if let [first, ..] = finite[..] {
                    limits.push(first * 0.5 + 1e-3);
                    for q in [0.05, 0.2, 0.33, 0.5, 0.8] {
                        limits.push(finite[(q * finite.len() as f64) as usize]);
                    }
                }
                for limit in limits {
                    let want: Vec<Option<f64>> = cols
                        .iter()
                        .map(|&b| distance_within(cols[q], b, DistanceKind::Frechet, g, limit))
                        .collect();
                    for &b in &builds {
                        let got = frechet_many_with(b, cols[q], &cols, g, limit);
                        let bits = |v: &[Option<f64>]| -> Vec<Option<u64>> {
                            v.iter().map(|d| d.map(f64::to_bits)).collect()
                        };
                        assert_eq!(
                            bits(&got),
                            bits(&want),
                            "{} m {m} q {q} limit {limit}",
                            b.name()
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn batches_of_every_size_and_the_symmetric_pair() {
        let cs = curves(LANES * 2 + 3, 30, 9);
        let cols: Vec<Columns<'_>> = cs.iter().map(|(x, f)| (&x[..], &f[..])).collect();
        let g = GroundMetric::default();
        for n in 0..cols.len() {
            let got = frechet_many(cols[1], &cols[..n], g, f64::INFINITY);
            assert_eq!(got.len(), n);
            for (j, d) in got.iter().enumerate() {
                let back =
                    distance_within(cols[j], cols[1], DistanceKind::Frechet, g, f64::INFINITY);
                assert_eq!(d.map(f64::to_bits), back.map(f64::to_bits), "n {n} j {j}");
            }
        }
    }
}
