//! Stage 6: the distribution curve `wdd(M)` and the distances between curves (docs/spec.md §5–6).
//!
//! A [`Curve`] is the polyline of `I + 1` points `(x_i, F_i)`: `F_i` the fraction of pairs at
//! distance at most the `i`-th bin edge, `x_i` that edge z-scored (`(d - mean) / std`, the
//! paper), scaled to `[0, 1]` (`i / I`) or over the mean distance (`d / mean`). Curves are
//! compared by the discrete Fréchet distance between the polylines (Eiter & Mannila; `O(pq)`
//! time, `O(min(p, q))` memory), the symmetric Hausdorff distance between their point sets,
//! the area between them as functions of `x` (on the mean axis the Wasserstein-1 distance
//! between the two scale-free distance distributions), or index-aligned distances on the `F`
//! vectors.

pub mod lanes;

use crate::histogram::{DistanceStats, PairHistogram, SampleBound};
use serde::{Deserialize, Serialize};

/// The curve's x-axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// Z-scored distances `(d - mean) / std` (the paper; `--preset paper`).
    Zscore,
    /// Distances scaled to `[0, 1]`: `x_i = i / I`.
    Unit,
    /// Distances over their mean: `x_i = e_i / mean` for the bin edges `e_i`, the mean that of
    /// the curve's own distribution ([`cdf_mean`], so the same on every CPU). Scale-free like
    /// the others, but set by the bulk of the distribution, not by its extremes (the largest
    /// distance, which one vertex near a hole or a noisy spike moves, sets where every point
    /// of a unit-axis curve falls); with [`DistanceKind::Wasserstein`] the curves of the
    /// combined descriptor's `heatw` and `wavew` parts. The default, chosen by the selection
    /// protocol of docs/retrieval.md.
    #[default]
    Mean,
}

crate::config::named_enum!(Axis, "axis", { Zscore => "zscore", Unit => "unit", Mean => "mean" });

impl Axis {
    /// The axis of a curve file or record that names none: `unit`, the default until
    /// 2026-12-23 (wdd always wrote the axis; this is for hand-made files).
    pub fn legacy() -> Axis {
        Axis::Unit
    }

    /// What its `x` is, for a figure's axis.
    pub fn label(self) -> &'static str {
        match self {
            Axis::Zscore => "z-scored spectral distance",
            Axis::Unit => "spectral distance / max",
            Axis::Mean => "spectral distance / mean",
        }
    }
}

/// A distribution curve.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Bin edges on the chosen axis, ascending.
    pub x: Vec<f64>,
    /// CDF at the edges; the last is 1.
    #[serde(rename = "F")]
    pub f: Vec<f64>,
    /// The x-axis used.
    pub axis: Axis,
    /// `"exact"` or `"sampled"`.
    pub mode: String,
    /// Distance extremes and moments (raw, un-normalised).
    pub stats: DistanceStats,
    /// The sampling bound, for sampled curves.
    #[serde(default)]
    pub sample: Option<SampleBound>,
}

impl Curve {
    /// Its `(x, F)` columns.
    pub fn columns(&self) -> Columns<'_> {
        (&self.x, &self.f)
    }

    /// A curve from its points alone (as read back from files; the distance stats unknown).
    pub fn from_points(x: Vec<f64>, f: Vec<f64>, axis: Axis, mode: impl Into<String>) -> Curve {
        Curve {
            x,
            f,
            axis,
            mode: mode.into(),
            stats: DistanceStats::unknown(),
            sample: None,
        }
    }

    /// [`Curve::from_points`] for points from outside (a file, Python): `x` and `F` of one
    /// length of at least 2, every value finite; the error says which check failed.
    pub fn checked_points(
        x: Vec<f64>,
        f: Vec<f64>,
        axis: Axis,
        mode: impl Into<String>,
    ) -> Result<Curve, String> {
        if x.len() != f.len() || x.len() < 2 {
            return Err(format!(
                "x and F must have the same length >= 2 (got {} and {})",
                x.len(),
                f.len()
            ));
        }
        if x.iter().chain(&f).any(|v| !v.is_finite()) {
            return Err("non-finite value".into());
        }
        Ok(Curve::from_points(x, f, axis, mode))
    }
}

/// Builds the curve of a histogram. With zero spread (all distances equal), `x` is all zero
/// on the z-scored axis and all one on the mean axis.
pub fn curve(hist: &PairHistogram, axis: Axis) -> Curve {
    let bins = hist.bins();
    let s = &hist.stats;
    let delta = (s.max - s.min) / bins as f64;
    let edge = |i: usize| s.min + i as f64 * delta;
    let f = hist.cdf();
    let x = match axis {
        Axis::Unit => (0..=bins).map(|i| i as f64 / bins as f64).collect(),
        Axis::Zscore => (0..=bins)
            .map(|i| {
                if s.std > 0.0 {
                    (edge(i) - s.mean) / s.std
                } else {
                    0.0
                }
            })
            .collect(),
        Axis::Mean => {
            let mean = cdf_mean(s.min, delta, &f);
            (0..=bins)
                .map(|i| if mean > 0.0 { edge(i) / mean } else { 0.0 })
                .collect()
        }
    };
    Curve {
        x,
        f,
        axis,
        mode: if hist.sample.is_some() {
            "sampled"
        } else {
            "exact"
        }
        .into(),
        stats: s.clone(),
        sample: hist.sample.clone(),
    }
}

/// The mean of the distribution whose CDF is `f` at the edges `e_i = e_0 + i delta`, 0 below
/// `e_0` and linear between edges (the distribution [`wasserstein`] compares): `e_0 + sum_i
/// delta (1 - (F_i + F_{i+1}) / 2)`, for `F_I = 1`. It is a function of the counts and the
/// extremes alone, which every build of the all-pairs pass computes alike (the same counts;
/// extremes to the last bit or two), where the pass's own mean, in the builds on `f32`
/// products, is only within about 5e-9 of the `f64` one; it is within half a bin of the mean
/// distance, and a curve on the mean axis has mean 1.
pub fn cdf_mean(e0: f64, delta: f64, f: &[f64]) -> f64 {
    let above: f64 = f.windows(2).map(|w| 1.0 - 0.5 * (w[0] + w[1])).sum();
    e0 + delta * above
}

/// A distance between two curves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DistanceKind {
    /// Discrete Fréchet distance between the polylines.
    Frechet,
    /// Symmetric Hausdorff distance between the point sets.
    Hausdorff,
    /// `sum |F_i - F'_i|`.
    L1,
    /// `max |F_i - F'_i|`.
    Linf,
    /// `1 - pearson(F, F')`.
    Correlation,
    /// `1 - cos(F, F')`.
    Cosine,
    /// `∫ |F(x) - F'(x)| dx`: the area between the curves as functions of `x`, each 0 before
    /// its first point, linear between its points and at its last value after its last
    /// ([`wasserstein`]). For CDFs, the Wasserstein-1 (earth mover's) distance between the two
    /// distributions; on the mean axis, between the distributions of `d / mean`. The default,
    /// chosen by the selection protocol of docs/retrieval.md.
    #[default]
    Wasserstein,
}

// In the paper's table order.
crate::config::named_enum!(DistanceKind, "distance", {
    Frechet => "frechet",
    Cosine => "cosine",
    Correlation => "correlation",
    Hausdorff => "hausdorff",
    L1 => "l1",
    Linf => "linf",
    Wasserstein => "wasserstein",
});

/// Weights of the Fréchet/Hausdorff ground metric `sqrt((wx dx)^2 + (wf dF)^2)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundMetric {
    /// Weight of the x-axis.
    pub wx: f64,
    /// Weight of the F-axis.
    pub wf: f64,
}

impl Default for GroundMetric {
    fn default() -> Self {
        GroundMetric { wx: 1.0, wf: 1.0 }
    }
}

impl GroundMetric {
    /// The squared ground distance (the dynamic programmes work on squares: `sqrt` is
    /// monotone, so minima and maxima of squares are the squares of minima and maxima, and one
    /// square root at the end replaces one per cell).
    #[inline]
    fn dist2(&self, a: (f64, f64), b: (f64, f64)) -> f64 {
        let (dx, df) = (self.wx * (a.0 - b.0), self.wf * (a.1 - b.1));
        dx * dx + df * df
    }

    /// The ground distance `sqrt((wx dx)^2 + (wf dF)^2)`, as the distances compute it.
    #[inline]
    pub fn dist(&self, a: (f64, f64), b: (f64, f64)) -> f64 {
        self.dist2(a, b).sqrt()
    }
}

/// Distance between two curves. Index-aligned distances need equal lengths (else NaN).
pub fn distance(a: &Curve, b: &Curve, kind: DistanceKind, ground: GroundMetric) -> f64 {
    distance_within((&a.x, &a.f), (&b.x, &b.f), kind, ground, f64::INFINITY)
        .unwrap_or(f64::INFINITY)
}

/// A curve as its `(x, F)` columns.
pub type Columns<'a> = (&'a [f64], &'a [f64]);

/// [`distance`] on columns, abandoned as soon as it must exceed `limit`: `None` then, else
/// the distance, bit for bit what [`distance`] gives (the same operations in the same order;
/// `distance` is this with an infinite limit). Abandoning: Fréchet once a whole row of the
/// coupling table exceeds `limit` (every coupling crosses every row), Hausdorff once one
/// point is farther than `limit` from the other set, L1 once the partial sum and L∞ once the
/// running maximum exceed it. Correlation and cosine are computed whole.
pub fn distance_within(
    a: Columns<'_>,
    b: Columns<'_>,
    kind: DistanceKind,
    ground: GroundMetric,
    limit: f64,
) -> Option<f64> {
    let at = |c: Columns<'_>, i: usize| (c.0[i], c.1[i]);
    match kind {
        DistanceKind::Frechet => frechet_within(
            a.0.len(),
            |i| at(a, i),
            b.0.len(),
            |j| at(b, j),
            ground,
            limit,
        ),
        DistanceKind::Hausdorff => hausdorff_within(
            a.0.len(),
            |i| at(a, i),
            b.0.len(),
            |j| at(b, j),
            ground,
            limit,
        ),
        DistanceKind::L1 => aligned(a.1, b.1, |x, y| {
            let mut s = 0.0;
            for (p, q) in x.iter().zip(y) {
                s += (p - q).abs();
                if s > limit {
                    return None;
                }
            }
            Some(s)
        }),
        DistanceKind::Linf => aligned(a.1, b.1, |x, y| {
            let mut m = 0.0f64;
            for (p, q) in x.iter().zip(y) {
                m = m.max((p - q).abs());
                if m > limit {
                    return None;
                }
            }
            Some(m)
        }),
        DistanceKind::Correlation => aligned(a.1, b.1, |x, y| Some(correlation_distance(x, y))),
        DistanceKind::Cosine => aligned(a.1, b.1, |x, y| Some(cosine_distance(x, y))),
        DistanceKind::Wasserstein => Some(wasserstein(a, b)),
    }
    .filter(|d| !(*d > limit))
}

/// [`distance_within`] from `a` to each of `bs`, bit for bit, Fréchet distances computed
/// several at a time in SIMD lanes ([`lanes`]).
pub fn distances_within(
    a: Columns<'_>,
    bs: &[Columns<'_>],
    kind: DistanceKind,
    ground: GroundMetric,
    limit: f64,
) -> Vec<Option<f64>> {
    match kind {
        DistanceKind::Frechet => lanes::frechet_many(a, bs, ground, limit),
        _ => bs
            .iter()
            .map(|&b| distance_within(a, b, kind, ground, limit))
            .collect(),
    }
}

/// A test of whether some point of a curve `a` is farther than a limit from every point of
/// another, so that the Fréchet and Hausdorff distances both exceed the limit (every point of
/// `a` is coupled with, or near, some point of the other): `O(m)`, for curves whose x values
/// rise and whose F values never fall (never true for others, nor for an infinite limit).
///
/// The points of `b` within `limit / wx` of `a_i` in x have consecutive indices, and their F
/// values lie between the first's and the last's; `a_i` is beyond `limit` of them all when
/// its F is more than `limit / wf` outside that interval (or the window is empty). The
/// differences are the ones the dynamic programme computes, and the thresholds carry a
/// relative margin of 1e-9, so a curve within the limit by the programme's arithmetic is
/// never declared beyond it.
///
/// Curves on `a`'s own x values (the unit axis gives every curve the same ones) take a faster
/// path: the windows depend only on the limit, and are kept until it changes.
#[derive(Clone)]
pub struct Envelope<'a> {
    a: Columns<'a>,
    g: GroundMetric,
    usable: bool,
    /// The limit `windows` are for.
    limit: f64,
    /// `[lo, hi)` of each point of `a` against `a`'s own x values.
    windows: Vec<(u32, u32)>,
    /// `w` when every window is `[i - w, i + w]` (clamped): a uniform grid.
    shift: Option<usize>,
    /// The points of the sketches [`Envelope::excludes_sketch`] reads.
    sketch_at: Vec<usize>,
    /// Per sketch point, the points of `a` it is compared with (below, above).
    sketch_pairs: Vec<(Option<usize>, Option<usize>)>,
}

/// Whether x rises and F never falls (and so, with finite ends, every value is finite): what
/// [`Envelope`] needs.
pub fn rising((x, f): Columns<'_>) -> bool {
    let m = x.len();
    if m == 0 || f.len() != m || !(x[0].is_finite() && x[m - 1].is_finite()) {
        return false;
    }
    if !(f[0].is_finite() && f[m - 1].is_finite()) {
        return false;
    }
    // Branch-free, so that it vectorises.
    let mut ok = true;
    for j in 1..m {
        ok &= (x[j - 1] < x[j]) & (f[j - 1] <= f[j]);
    }
    ok
}

impl<'a> Envelope<'a> {
    /// The test for points of `a`.
    pub fn new(a: Columns<'a>, g: GroundMetric) -> Envelope<'a> {
        let usable = g.wx > 0.0 && g.wf > 0.0 && g.wx.is_finite() && g.wf.is_finite();
        Envelope {
            a,
            g,
            usable: usable && rising(a),
            limit: f64::NAN,
            windows: Vec::new(),
            shift: None,
            sketch_at: Vec::new(),
            sketch_pairs: Vec::new(),
        }
    }

    /// For each point of `a`, the window `[lo, hi)` of the points of `bx` (rising) within
    /// `wx_lim` of it in x; `None` if one is empty.
    fn windows(
        ax: &[f64],
        bx: &[f64],
        wx_lim: f64,
        mut each: impl FnMut(usize, usize, usize) -> bool,
    ) -> bool {
        let (mut lo, mut hi) = (0, 0);
        for (i, &x) in ax.iter().enumerate() {
            while hi < bx.len() && !(bx[hi] - x > wx_lim) {
                hi += 1;
            }
            while lo < hi && x - bx[lo] > wx_lim {
                lo += 1;
            }
            if each(i, lo, hi) {
                return true;
            }
        }
        false
    }

    /// Whether some point of `a` is farther than `limit` from every point of `b`.
    pub fn excludes(&mut self, b: Columns<'_>, limit: f64) -> bool {
        if !(self.usable && limit.is_finite() && rising(b)) {
            return false;
        }
        let ((ax, af), (bx, bf)) = (self.a, b);
        let slack = 1.0 + 1e-9;
        let (wx_lim, wf_lim) = (limit / self.g.wx * slack, limit * slack);
        let wf = self.g.wf;
        // a_i is beyond the window's F interval by more than the limit.
        let gap = |i: usize, lo: usize, hi: usize| {
            let f = af[i];
            wf * (bf[lo] - f).max(f - bf[hi - 1]).max(0.0) > wf_lim
        };
        if bx == ax {
            return self.excludes_on_grid(bf, limit);
        }
        Self::windows(ax, bx, wx_lim, |i, lo, hi| lo == hi || gap(i, lo, hi))
    }

    /// The windows of `a`'s points against its own x values for `limit` (kept until the
    /// limit changes), whether they are a uniform shift, and the points of `a` that the
    /// sketch test compares each sketch point with.
    fn prepare(&mut self, limit: f64) {
        if self.limit.to_bits() == limit.to_bits() {
            return;
        }
        let (ax, _) = self.a;
        let m = ax.len();
        let wx_lim = limit / self.g.wx * (1.0 + 1e-9);
        self.windows.clear();
        // Never empty: a point is within any limit of itself.
        Self::windows(ax, ax, wx_lim, |_, lo, hi| {
            self.windows.push((lo as u32, hi as u32));
            false
        });
        self.limit = limit;
        // The first point's window is [0, w].
        let w = self.windows[0].1 as usize - 1;
        let uniform = self.windows.iter().enumerate().all(|(i, &(lo, hi))| {
            lo as usize == i.saturating_sub(w) && hi as usize == (i + w + 1).min(m)
        });
        self.shift = uniform.then_some(w);
        // For sketch point p: the first point of `a` whose window starts at p or later, and
        // the last whose window ends at p or before (windows move right along `a`).
        self.sketch_pairs.clear();
        for &p in &self.sketch_at {
            let below = self.windows.iter().position(|&(lo, _)| lo as usize >= p);
            let above = self
                .windows
                .iter()
                .rposition(|&(_, hi)| hi as usize - 1 <= p);
            self.sketch_pairs.push((below, above));
        }
    }

    /// Sets the points of the other curves' sketches (their indices, rising), for
    /// [`Envelope::excludes_sketch`].
    pub(crate) fn with_sketch(mut self, at: &[usize]) -> Self {
        self.sketch_at = at.to_vec();
        self.limit = f64::NAN;
        self
    }

    /// [`Envelope::excludes`] from a curve's F values at the sketch points alone, for a curve
    /// on `a`'s own x values whose F values never fall (the caller has checked both): a
    /// weaker test than the whole curve's (a sketch point at or before a window's start has
    /// an F no larger than the start's; at or after its end, no smaller), read from 16
    /// values instead of the curve.
    pub(crate) fn excludes_sketch(&mut self, values: &[f64], limit: f64) -> bool {
        if !(self.usable && limit.is_finite()) {
            return false;
        }
        self.prepare(limit);
        let (_, af) = self.a;
        let (wf, wf_lim) = (self.g.wf, limit * (1.0 + 1e-9));
        let beyond = |d: f64| wf * d > wf_lim;
        values
            .iter()
            .zip(&self.sketch_pairs)
            .any(|(&v, &(below, above))| {
                below.is_some_and(|i| beyond(v - af[i])) | above.is_some_and(|i| beyond(af[i] - v))
            })
    }

    /// [`Envelope::excludes`] for a curve on `a`'s own x values whose F values `bf` never
    /// fall (the caller has checked both).
    pub(crate) fn excludes_on_grid(&mut self, bf: &[f64], limit: f64) -> bool {
        if !(self.usable && limit.is_finite()) {
            return false;
        }
        self.prepare(limit);
        let (_, af) = self.a;
        let m = af.len();
        let (wf, wf_lim) = (self.g.wf, limit * (1.0 + 1e-9));
        let beyond = |d: f64| wf * d > wf_lim;
        if let Some(w) = self.shift {
            // Branch-free over shifted slices (it vectorises). Points whose window is clamped
            // at an end are decided by the first (last) one: F rises along `a`.
            let below = bf[..m - w]
                .iter()
                .zip(&af[w..])
                .fold(false, |h, (b, f)| h | beyond(b - f));
            let above = af[..m - w]
                .iter()
                .zip(&bf[w..])
                .fold(false, |h, (f, b)| h | beyond(f - b));
            return below | above | beyond(bf[0] - af[0]) | beyond(af[m - 1] - bf[m - 1]);
        }
        self.windows.iter().enumerate().any(|(i, &(lo, hi))| {
            let f = af[i];
            beyond((bf[lo as usize] - f).max(f - bf[hi as usize - 1]))
        })
    }
}

fn aligned(a: &[f64], b: &[f64], f: impl Fn(&[f64], &[f64]) -> Option<f64>) -> Option<f64> {
    if a.len() != b.len() {
        return Some(f64::NAN);
    }
    f(a, b)
}

/// `∫ |f_a(x) - f_b(x)| dx` over the span of the two curves, `f` a curve's piecewise-linear
/// interpolant through its points, 0 before its first point and its last value after its
/// last: exact, in `O(len a + len b)`. A point repeated in `x` is a jump, and so is the first
/// point when its value is not 0: a CDF's `F_0` is the share of pairs at the smallest
/// distance, mass at that point. For two CDFs (last values 1) this is the Wasserstein-1
/// distance between the distributions, and a metric on such functions. NaN when a curve is
/// empty, has a non-finite value, or has `x` falling somewhere.
pub fn wasserstein(a: Columns<'_>, b: Columns<'_>) -> f64 {
    let ok = |(x, f): Columns<'_>| {
        !x.is_empty()
            && x.len() == f.len()
            && x.iter().chain(f).all(|v| v.is_finite())
            && x.windows(2).all(|w| w[0] <= w[1])
    };
    if !(ok(a) && ok(b)) {
        return f64::NAN;
    }
    // Between consecutive breakpoints of either curve both are linear: integrate |d| there
    // from the difference at the interval's ends (right limit at its start, left limit at
    // its end).
    let mut walk = [Piece::new(a), Piece::new(b)];
    let mut t = a.0[0].min(b.0[0]);
    let end = a.0[a.0.len() - 1].max(b.0[b.0.len() - 1]);
    let mut total = 0.0;
    while t < end {
        let next = walk[0].next_break(t).min(walk[1].next_break(t));
        let d0 = walk[0].at(t) - walk[1].at(t);
        let d1 = walk[0].at(next) - walk[1].at(next);
        let h = next - t;
        total += if d0 * d1 >= 0.0 {
            0.5 * (d0.abs() + d1.abs()) * h
        } else {
            // The difference changes sign inside: two triangles.
            0.5 * (d0 * d0 + d1 * d1) / (d0.abs() + d1.abs()) * h
        };
        t = next;
    }
    total
}

/// A walk along one curve's breakpoints for [`wasserstein`], for arguments that only rise.
struct Piece<'a> {
    x: &'a [f64],
    f: &'a [f64],
    /// The first point with `x > ` the last argument (`x.len()` past the end).
    i: usize,
}

impl<'a> Piece<'a> {
    fn new((x, f): Columns<'a>) -> Piece<'a> {
        Piece { x, f, i: 0 }
    }

    /// The first breakpoint after `t` (infinity past the last), moving the walk to `t`.
    fn next_break(&mut self, t: f64) -> f64 {
        while self.i < self.x.len() && self.x[self.i] <= t {
            self.i += 1;
        }
        self.x.get(self.i).copied().unwrap_or(f64::INFINITY)
    }

    /// The value at `t` on the walk's current piece (the segment ending at the next
    /// breakpoint, or 0 before the first point, or the last value after the last): the right
    /// limit at the walk's argument, the left limit at the next breakpoint.
    fn at(&self, t: f64) -> f64 {
        match self.i {
            0 => 0.0,
            i if i == self.x.len() => self.f[i - 1],
            i => self.interpolate(i, t),
        }
    }

    /// The segment from point `i - 1` to point `i` at `t`.
    fn interpolate(&self, i: usize, t: f64) -> f64 {
        let (x0, x1, f0, f1) = (self.x[i - 1], self.x[i], self.f[i - 1], self.f[i]);
        f0 + (f1 - f0) * ((t - x0) / (x1 - x0))
    }
}

/// Discrete Fréchet distance between polylines `p` and `q` (Eiter & Mannila 1994), one row
/// of the coupling table at a time along the shorter curve.
pub fn frechet(p: &[(f64, f64)], q: &[(f64, f64)], g: GroundMetric) -> f64 {
    frechet_within(p.len(), |i| p[i], q.len(), |j| q[j], g, f64::INFINITY).unwrap_or(f64::INFINITY)
}

/// [`frechet`] on points given by index, `None` once a whole row exceeds `limit`.
fn frechet_within(
    np: usize,
    p: impl Fn(usize) -> (f64, f64),
    nq: usize,
    q: impl Fn(usize) -> (f64, f64),
    g: GroundMetric,
    limit: f64,
) -> Option<f64> {
    if np < nq {
        return frechet_within(nq, q, np, p, g, limit);
    }
    // Rows along the longer curve `p`, columns along the shorter `q`.
    if nq == 0 {
        return Some(f64::NAN);
    }
    // Squared distances throughout (see `GroundMetric::dist2`).
    let mut row = vec![0.0f64; nq];
    for i in 0..np {
        let a = p(i);
        let mut diag = 0.0; // row[j-1] of the previous row
        let mut least = f64::INFINITY;
        for j in 0..nq {
            let d = g.dist2(a, q(j));
            let up = row[j];
            row[j] = match (i, j) {
                (0, 0) => d,
                (0, _) => row[j - 1].max(d),
                (_, 0) => up.max(d),
                _ => up.min(diag).min(row[j - 1]).max(d),
            };
            least = least.min(row[j]);
            diag = up;
        }
        if least.sqrt() > limit {
            return None;
        }
    }
    Some(row[nq - 1].sqrt())
}

/// Symmetric Hausdorff distance between the point sets `p` and `q`.
pub fn hausdorff(p: &[(f64, f64)], q: &[(f64, f64)], g: GroundMetric) -> f64 {
    hausdorff_within(p.len(), |i| p[i], q.len(), |j| q[j], g, f64::INFINITY)
        .unwrap_or(f64::INFINITY)
}

/// [`hausdorff`] on points given by index, `None` once one point is beyond `limit`.
fn hausdorff_within(
    np: usize,
    p: impl Fn(usize) -> (f64, f64),
    nq: usize,
    q: impl Fn(usize) -> (f64, f64),
    g: GroundMetric,
    limit: f64,
) -> Option<f64> {
    let directed =
        |na: usize, a: &dyn Fn(usize) -> (f64, f64), nb: usize, b: &dyn Fn(usize) -> (f64, f64)| {
            let mut worst = 0.0f64;
            for i in 0..na {
                let x = a(i);
                let near = (0..nb)
                    .map(|j| g.dist(x, b(j)))
                    .fold(f64::INFINITY, f64::min);
                worst = worst.max(near);
                if worst > limit {
                    return None;
                }
            }
            Some(worst)
        };
    let pq = directed(np, &p, nq, &q)?;
    Some(pq.max(directed(nq, &q, np, &p)?))
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// `1 - pearson(a, b)`; 0 when both are constant and equal, 1 when one is constant.
pub fn correlation_distance(a: &[f64], b: &[f64]) -> f64 {
    let (ma, mb) = (mean(a), mean(b));
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa == 0.0 || sbb == 0.0 {
        return if a == b { 0.0 } else { 1.0 };
    }
    (1.0 - sab / (saa * sbb).sqrt()).max(0.0)
}

/// `1 - cos(a, b)`.
pub fn cosine_distance(a: &[f64], b: &[f64]) -> f64 {
    let ab: f64 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let aa: f64 = a.iter().map(|x| x * x).sum();
    let bb: f64 = b.iter().map(|x| x * x).sum();
    if aa == 0.0 || bb == 0.0 {
        return if a == b { 0.0 } else { 1.0 };
    }
    (1.0 - ab / (aa * bb).sqrt()).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[(f64, f64)]) -> Vec<(f64, f64)> {
        v.to_vec()
    }

    #[test]
    fn frechet_small_known_cases() {
        let g = GroundMetric::default();
        let a = pts(&[(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]);
        let b = pts(&[(0.0, 1.0), (1.0, 1.0), (2.0, 1.0)]);
        assert!((frechet(&a, &b, g) - 1.0).abs() < 1e-15);
        // Fréchet respects order: a curve walked backwards is far, Hausdorff does not see it.
        let r: Vec<_> = a.iter().rev().copied().collect();
        assert!((frechet(&a, &r, g) - 2.0).abs() < 1e-15);
        assert_eq!(hausdorff(&a, &r, g), 0.0);
        // Different lengths.
        let c = pts(&[(0.0, 0.0), (2.0, 0.0)]);
        assert!((frechet(&a, &c, g) - 1.0).abs() < 1e-15);
        assert!((frechet(&c, &a, g) - 1.0).abs() < 1e-15);
    }

    /// The mean axis in closed form: pairs spread evenly over `[2, 6]` (one count per bin)
    /// have mean 4, and their curve is the edges over 4; a point mass at the smallest
    /// distance moves the mean towards it; the curve itself has mean 1.
    #[test]
    fn the_mean_axis_divides_by_the_curves_own_mean() {
        use crate::histogram::{DistanceStats, PairHistogram};
        let hist = |counts: Vec<u64>| PairHistogram {
            stats: DistanceStats {
                n_pairs: counts.iter().sum(),
                min: 2.0,
                max: 6.0,
                // The pass's moments: not what the mean axis reads.
                mean: 100.0,
                std: 1.0,
            },
            counts,
            sample: None,
            kernel: None,
        };
        let even = curve(&hist(vec![0, 1, 1, 1, 1]), Axis::Mean);
        assert_eq!(even.x, [0.5, 0.75, 1.0, 1.25, 1.5]);
        assert_eq!(even.f, [0.0, 0.25, 0.5, 0.75, 1.0]);
        // Half the mass at 2, half spread over [2, 6]: mean (2 + 4) / 2 = 3.
        let lumped = hist(vec![4, 1, 1, 1, 1]);
        let m = cdf_mean(2.0, 1.0, &lumped.cdf());
        assert!((m - 3.0).abs() < 1e-15, "{m}");
        let c = curve(&lumped, Axis::Mean);
        assert!((c.x[0] - 2.0 / 3.0).abs() < 1e-15);
        let own = cdf_mean(c.x[0], c.x[1] - c.x[0], &c.f);
        assert!((own - 1.0).abs() < 1e-15, "{own}");
        // No spread: every x is 1.
        let mut flat = hist(vec![5, 0, 0, 0, 0]);
        flat.stats.max = 2.0;
        assert_eq!(curve(&flat, Axis::Mean).x, [1.0; 5]);
    }

    /// The area between two piecewise-linear CDFs, on their own grids: the Wasserstein-1
    /// distance of the distributions in closed form (uniform laws shifted by `s`: `s`; point
    /// masses: their gap; crossing lines: two triangles), a fine Riemann sum for random
    /// curves, and the metric axioms.
    #[test]
    fn wasserstein_is_the_area_between_the_curves() {
        let w = |a: &[(f64, f64)], b: &[(f64, f64)]| {
            let (ax, af): (Vec<f64>, Vec<f64>) = a.iter().copied().unzip();
            let (bx, bf): (Vec<f64>, Vec<f64>) = b.iter().copied().unzip();
            wasserstein((&ax, &af), (&bx, &bf))
        };
        let close = |x: f64, y: f64| (x - y).abs() < 1e-12;
        assert!(close(
            w(&[(0.0, 0.0), (1.0, 1.0)], &[(0.3, 0.0), (1.3, 1.0)]),
            0.3
        ));
        assert!(close(
            w(&[(1.0, 0.0), (1.0, 1.0)], &[(3.0, 0.0), (3.0, 1.0)]),
            2.0
        ));
        assert!(close(
            w(&[(0.0, 0.0), (1.0, 1.0)], &[(0.0, 1.0), (1.0, 0.0)]),
            0.5
        ));
        // A point mass at 0.5 against the uniform law on [0, 1]: 1/4.
        assert!(close(
            w(&[(0.5, 0.0), (0.5, 1.0)], &[(0.0, 0.0), (1.0, 1.0)]),
            0.25
        ));
        // A first value above 0 is mass at the first point: half at 0 and half uniform on
        // [0, 1], against the same law moved by 1.
        assert!(close(
            w(&[(0.0, 0.5), (1.0, 1.0)], &[(1.0, 0.5), (2.0, 1.0)]),
            1.0
        ));
        // Falling x, a non-finite value or no point: NaN.
        assert!(w(&[(1.0, 0.0), (0.0, 1.0)], &[(0.0, 0.0), (1.0, 1.0)]).is_nan());
        assert!(w(&[(0.0, f64::NAN), (1.0, 1.0)], &[(0.0, 0.0), (1.0, 1.0)]).is_nan());
        assert!(w(&[], &[(0.0, 0.0), (1.0, 1.0)]).is_nan());
        // Random CDFs on different grids, against a midpoint sum of |F - F'|.
        let mut s = 11u64;
        let mut rnd = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut cdf = |m: usize| {
            let mut x = 2.0 * rnd();
            let mut f = rnd(); // mass at the first point
            let mut out = vec![(x, f)];
            for i in 1..m {
                x += 0.05 * rnd() * (i % 7 != 0) as u8 as f64; // some repeated x: jumps
                f += rnd();
                out.push((x, f));
            }
            let top = out[m - 1].1;
            out.iter().map(|&(x, f)| (x, f / top)).collect::<Vec<_>>()
        };
        let eval = |c: &[(f64, f64)], t: f64| {
            if t < c[0].0 {
                return 0.0;
            }
            match c.iter().rposition(|p| p.0 <= t) {
                Some(i) if i + 1 < c.len() => {
                    let (p, q) = (c[i], c[i + 1]);
                    p.1 + (q.1 - p.1) * (t - p.0) / (q.0 - p.0)
                }
                _ => c[c.len() - 1].1,
            }
        };
        let curves: Vec<Vec<(f64, f64)>> = (0..6).map(|i| cdf(20 + 13 * i)).collect();
        for a in &curves {
            assert_eq!(w(a, a), 0.0);
            for b in &curves {
                let d = w(a, b);
                assert_eq!(d, w(b, a));
                let n = 200_000;
                let riemann: f64 = (0..n)
                    .map(|i| {
                        let t = -1.0 + 6.0 * (i as f64 + 0.5) / n as f64;
                        (eval(a, t) - eval(b, t)).abs()
                    })
                    .sum::<f64>()
                    * 6.0
                    / n as f64;
                assert!((d - riemann).abs() < 1e-4, "{d} against {riemann}");
                for c in &curves {
                    assert!(d <= w(a, c) + w(c, b) + 1e-12);
                }
            }
        }
    }

    /// The envelope test only excludes curves whose every point-to-set distance from some
    /// point of `a` exceeds the limit (so Fréchet and Hausdorff do), on one grid (the shifted
    /// and the general windows) and on others, and excludes something.
    #[test]
    fn envelope_excludes_only_what_is_beyond() {
        let mut s = 3u64;
        let mut rnd = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let m = 40;
        let unit: Vec<f64> = (0..m).map(|i| i as f64 / (m - 1) as f64).collect();
        let uneven: Vec<f64> = (0..m)
            .map(|i| (i as f64 / (m - 1) as f64).powi(2))
            .collect();
        let mut curves = Vec::new();
        for c in 0..60 {
            let p = 0.3 + 3.0 * rnd();
            let x = match c % 3 {
                0 => unit.clone(),
                1 => uneven.clone(),
                _ => (0..m)
                    .map(|i| i as f64 * (0.9 + 0.2 * rnd()) / m as f64 + i as f64 * 1e-3)
                    .collect(),
            };
            let f: Vec<f64> = (0..m)
                .map(|i| (i as f64 / (m - 1) as f64).powf(p))
                .collect();
            curves.push((x, f));
        }
        let (mut excluded, mut sketched) = (0, 0);
        for g in [GroundMetric::default(), GroundMetric { wx: 0.5, wf: 3.0 }] {
            for a in &curves {
                let mut e = Envelope::new((&a.0, &a.1), g);
                for b in &curves {
                    let fr = distance_within(
                        (&a.0, &a.1),
                        (&b.0, &b.1),
                        DistanceKind::Frechet,
                        g,
                        f64::INFINITY,
                    )
                    .unwrap();
                    // The directed distance from a's points to b's set.
                    let directed =
                        a.0.iter()
                            .zip(&a.1)
                            .map(|p| {
                                b.0.iter()
                                    .zip(&b.1)
                                    .map(|q| g.dist((*p.0, *p.1), (*q.0, *q.1)))
                                    .fold(f64::INFINITY, f64::min)
                            })
                            .fold(0.0, f64::max);
                    // The sketch test, for curves on one grid: never more than the whole test.
                    let points = [0, 3, 9, 10, 20, 33, m - 1];
                    let mut sk = Envelope::new((&a.0, &a.1), g).with_sketch(&points);
                    let values: Vec<f64> = points.iter().map(|&p| b.1[p]).collect();
                    for t in [0.0, 0.01, 0.05, 0.1, 0.2, 0.5, directed, fr] {
                        let whole = e.excludes((&b.0, &b.1), t);
                        if whole {
                            excluded += 1;
                            assert!(
                                directed > t && fr > t,
                                "limit {t}: directed {directed}, Fréchet {fr}"
                            );
                        }
                        if a.0 == b.0 && sk.excludes_sketch(&values, t) {
                            sketched += 1;
                            assert!(whole, "the sketch excluded what the curve does not");
                        }
                    }
                }
            }
        }
        assert!(excluded > 1000, "{excluded}");
        assert!(sketched > 100, "{sketched}");
        // Curves it cannot judge: a falling F, a NaN, an infinite limit.
        let mut e = Envelope::new((&unit, &curves[0].1), GroundMetric::default());
        let falling: Vec<f64> = curves[0].1.iter().rev().copied().collect();
        assert!(!e.excludes((&unit, &falling), 0.01));
        assert!(!e.excludes((&unit, &curves[3].1), f64::INFINITY));
        let mut nan = curves[3].1.clone();
        nan[5] = f64::NAN;
        assert!(!e.excludes((&unit, &nan), 0.0));
    }

    #[test]
    fn aligned_distances() {
        let a = [0.0, 0.5, 1.0];
        let b = [0.0, 0.25, 1.0];
        assert!((correlation_distance(&a, &a)).abs() < 1e-15);
        assert!(cosine_distance(&a, &b) > 0.0);
        assert!((cosine_distance(&a, &[0.0, 1.0, 2.0])).abs() < 1e-15);
    }
}
