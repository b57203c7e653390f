//! Nearest curves without the full matrix: exact top-k queries and k-NN graphs.
//!
//! The answer is the one brute force gives — every distance computed with
//! [`curve::distance_within`], sorted by distance then by collection order — found by
//! computing few full distances:
//!
//! 1. **Bounds.** Every candidate gets a lower bound on its distance to the query, in O(P):
//!    - *pivots*, for the distances that are metrics (Fréchet, Hausdorff, L1, L∞,
//!      Wasserstein-1): with the distances `d(c, p)` from every curve to P pivot curves stored
//!      in the index, the triangle inequality gives `d(q, c) >= |d(q, p) - d(c, p)|` for each
//!      pivot;
//!    - *end points*: the discrete Fréchet distance is at least the ground distance between
//!      the first points and between the last points (every coupling pairs them), and L1 and
//!      L∞ are at least the gap between first and between last values.
//!
//!    Correlation and cosine distances are not metrics and have no bound here: they are
//!    computed for every candidate (brute force, O(m) each).
//! 2. **A first answer.** The K candidates of least bound are computed; the K-th distance τ is
//!    an upper bound on the answer's.
//! 3. **Survivors.** Candidates whose bound is at most τ are visited in bound order, a batch
//!    of [`curve::lanes::LANES`] at a time (Fréchet distances in SIMD lanes,
//!    [`curve::distances_within`]), each distance abandoned as soon as it must exceed τ; τ
//!    shrinks as better ones are found, and the visit stops at the first bound above τ.
//!    For Fréchet and Hausdorff an O(m) envelope test ([`curve::Envelope`]) comes first: on
//!    the candidate's [`sketches`] when the index has them (the curve is not read), then on
//!    the curve. For Wasserstein-1 in a k-NN graph, an O(K) test on the curves' integrals
//!    over K fixed intervals ([`Integrals`], computed once for the graph): the L1 distance of
//!    two curves' integrals is at most their Wasserstein-1 distance.
//!
//! Bounds from pivots are computed distances, each within a few ulps of the exact one, so
//! each is lowered by `1e-10 (d(q,p) + d(c,p))` before use: a candidate is never pruned by
//! rounding. The end-point bounds are the very values the dynamic programme takes a maximum
//! over, so they need no slack. Ties at the K-th distance go to the earlier curve, as in
//! brute force.

pub mod graph;
pub mod index;
pub mod synth;

use crate::curve::{self, Columns, DistanceKind, GroundMetric};
use rayon::prelude::*;

/// One neighbour: its position in the collection and its distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour {
    /// Curve index.
    pub index: usize,
    /// Distance to the query.
    pub distance: f64,
}

/// What a search computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct SearchStats {
    /// Candidates (the collection, less an excluded query).
    pub candidates: usize,
    /// Candidates the bounds did not rule out, whose distance was started.
    pub evaluated: usize,
    /// Of those, distances abandoned once past the K-th.
    pub abandoned: usize,
    /// Candidates within the bounds ruled out by the envelope test on the whole curve
    /// ([`curve::Envelope`]), without a distance.
    pub envelope: usize,
    /// Candidates ruled out by the envelope test on their sketch alone ([`sketches`]): their
    /// curves not read.
    pub sketched: usize,
    /// Distances to pivots (for the bounds).
    pub pivot_distances: usize,
    /// Candidates within the bounds ruled out by Wasserstein-1's interval bound
    /// ([`Integrals`]), without a distance or their curves read.
    pub integrals: usize,
}

/// Curves of one length as columns: curve `i` is `x[i m..(i+1) m]`, `f[i m..(i+1) m]`, and
/// its end points `ends[4 i..4 i + 4]` = `(x_0, F_0, x_last, F_last)` (kept apart so that the
/// bounds of a million curves read 32 MB, not the curves).
#[derive(Clone, Copy)]
pub struct CurveSet<'a> {
    /// Number of curves.
    pub n: usize,
    /// Points per curve.
    pub m: usize,
    /// x values, curve after curve.
    pub x: &'a [f64],
    /// F values, curve after curve.
    pub f: &'a [f64],
    /// End points, four values per curve ([`ends`]).
    pub ends: &'a [f64],
}

impl<'a> CurveSet<'a> {
    /// Curves of `m` points stacked in `x` and `f` (as [`stack`] gives them), with their
    /// [`ends`].
    pub fn new(m: usize, x: &'a [f64], f: &'a [f64], ends: &'a [f64]) -> CurveSet<'a> {
        CurveSet {
            n: x.len() / m.max(1),
            m,
            x,
            f,
            ends,
        }
    }

    /// Curve `i`'s columns.
    pub fn curve(&self, i: usize) -> Columns<'a> {
        let r = i * self.m..(i + 1) * self.m;
        (&self.x[r.clone()], &self.f[r])
    }

    /// Curve `i`'s end points.
    fn end(&self, i: usize) -> Ends {
        let e = &self.ends[4 * i..4 * i + 4];
        [e[0], e[1], e[2], e[3]]
    }
}

/// `(x_0, F_0, x_last, F_last)`.
type Ends = [f64; 4];

/// The end points of curves of `m` points given as columns (what [`CurveSet::ends`] holds).
pub fn ends(m: usize, x: &[f64], f: &[f64]) -> Vec<f64> {
    x.chunks_exact(m)
        .zip(f.chunks_exact(m))
        .flat_map(|(x, f)| [x[0], f[0], x[m - 1], f[m - 1]])
        .collect()
}

/// Curves of `m` points stacked into the columns of a [`CurveSet`]: `(x, F, ends)`.
pub fn stack<'a>(
    m: usize,
    curves: impl ExactSizeIterator<Item = Columns<'a>>,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut x = Vec::with_capacity(curves.len() * m);
    let mut f = Vec::with_capacity(curves.len() * m);
    for (cx, cf) in curves {
        x.extend_from_slice(cx);
        f.extend_from_slice(cf);
    }
    let e = ends(m, &x, &f);
    (x, f, e)
}

fn ends_of(c: Columns<'_>) -> Ends {
    let l = c.0.len() - 1;
    [c.0[0], c.1[0], c.0[l], c.1[l]]
}

/// A search's answer and what it took.
#[derive(Clone, Debug, Default)]
pub struct Search {
    /// The nearest, best first.
    pub neighbours: Vec<Neighbour>,
    /// Counts.
    pub stats: SearchStats,
    /// Every curve whose points were read (pivots and evaluated candidates): a store that
    /// verifies lazily checks these.
    pub read: Vec<u32>,
}

/// Distances from every curve to a few pivot curves (row `i`: curve `i`'s `P` distances).
#[derive(Clone, Copy)]
pub struct Pivots<'a> {
    /// The pivots' indices in the collection.
    pub ids: &'a [u64],
    /// `n x P`, row-major.
    pub table: &'a [f64],
}

/// Whether `kind` is a metric (its pivots bound it).
pub fn is_metric(kind: DistanceKind) -> bool {
    matches!(
        kind,
        DistanceKind::Frechet
            | DistanceKind::Hausdorff
            | DistanceKind::L1
            | DistanceKind::Linf
            | DistanceKind::Wasserstein
    )
}

/// Relative slack taken off every pivot bound (see the module header).
const SLACK: f64 = 1e-10;

/// The end-point lower bound of `kind` between two curves of equal length (0 where there is
/// none).
fn end_bound(a: Ends, b: Ends, kind: DistanceKind, g: GroundMetric) -> f64 {
    match kind {
        DistanceKind::Frechet => {
            // The ground distance exactly as the dynamic programme computes it, so that the
            // bound is never above the distance by rounding.
            g.dist((a[0], a[1]), (b[0], b[1]))
                .max(g.dist((a[2], a[3]), (b[2], b[3])))
        }
        DistanceKind::L1 | DistanceKind::Linf => (a[1] - b[1]).abs().max((a[3] - b[3]).abs()),
        _ => 0.0,
    }
}

/// The pivot lower bound of curve `row` given the query's pivot distances.
fn pivot_bound(query_to_pivots: &[f64], row: &[f64]) -> f64 {
    query_to_pivots
        .iter()
        .zip(row)
        .map(|(a, b)| (a - b).abs() - SLACK * (a + b))
        .fold(0.0, f64::max)
}

/// Orders `(distance, index)` as brute force does: by distance (NaN last), then index.
fn before(a: (f64, usize), b: (f64, usize)) -> bool {
    match a.0.total_cmp(&b.0) {
        std::cmp::Ordering::Less => !a.0.is_nan(),
        std::cmp::Ordering::Greater => b.0.is_nan() && !a.0.is_nan(),
        std::cmp::Ordering::Equal => a.1 < b.1,
    }
}

/// The `k` nearest so far, best first.
struct Best {
    k: usize,
    list: Vec<Neighbour>,
}

impl Best {
    /// The distance a candidate must not exceed to enter (infinite until full).
    fn limit(&self) -> f64 {
        if self.list.len() < self.k {
            f64::INFINITY
        } else {
            self.list[self.k - 1].distance
        }
    }

    fn offer(&mut self, n: Neighbour) {
        let key = (n.distance, n.index);
        if self.list.len() == self.k {
            let last = self.list[self.k - 1];
            if !before(key, (last.distance, last.index)) {
                return;
            }
            self.list.pop();
        }
        let at = self
            .list
            .iter()
            .position(|o| before(key, (o.distance, o.index)))
            .unwrap_or(self.list.len());
        self.list.insert(at, n);
    }
}

/// The `k` curves of `set` nearest to `query` (best first; ties by index), leaving out
/// `exclude` (a query that is itself in the set), with what it took. `pivots` (if any) must
/// have been computed with this `kind` and `ground`; the query has `set.m` points.
pub fn nearest(
    set: CurveSet<'_>,
    pivots: Option<Pivots<'_>>,
    query: Columns<'_>,
    k: usize,
    kind: DistanceKind,
    ground: GroundMetric,
    exclude: Option<usize>,
) -> Search {
    search(
        set, pivots, query, k, kind, ground, exclude, false, None, None,
    )
}

/// Whether every curve of `set` has the x values of the first and is [`curve::rising`] (the
/// unit axis gives all curves one grid): then a set member's envelope tests skip both checks.
pub fn on_one_grid(set: CurveSet<'_>) -> bool {
    set.n > 0
        && (0..set.n).into_par_iter().with_min_len(1024).all(|i| {
            let c = set.curve(i);
            curve::rising(c) && c.0 == set.curve(0).0
        })
}

/// Points of an `m`-point curve whose F values a sketch keeps: [`SKETCH`] spread evenly,
/// the first and the last among them.
pub fn sketch_points(m: usize) -> Vec<usize> {
    let s = SKETCH.min(m);
    let mut v: Vec<usize> = (0..s)
        .map(|k| match s {
            1 => 0,
            _ => (k * (m - 1) + (s - 1) / 2) / (s - 1),
        })
        .collect();
    v.dedup();
    v
}

/// Points per sketch.
pub const SKETCH: usize = 16;

/// Every curve's F values at [`sketch_points`], curve after curve: what the envelope test
/// reads first when all curves share one grid ([`on_one_grid`]), 128 bytes a curve instead
/// of its 1.6 KB.
pub fn sketches(set: CurveSet<'_>) -> Vec<f64> {
    let points = sketch_points(set.m);
    (0..set.n)
        .flat_map(|i| {
            let f = set.curve(i).1;
            points.iter().map(move |&p| f[p])
        })
        .collect()
}

/// Intervals of [`Integrals`] over the span of a set's curves.
pub const INTERVALS: usize = 64;

/// Every curve's integrals `D_k = ∫ F(x) dx` over [`INTERVALS`] fixed intervals `[t_{k-1},
/// t_k]` that split the span of the set's curves evenly (`F` as [`curve::wasserstein`] takes
/// it: 0 before the first point, linear between points, the last value after the last).
/// For two curves with the same last value the integrand `|F - F'|` vanishes outside both
/// spans, so `sum_k |D_k - D'_k| <= ∫ |F - F'| dx`, their Wasserstein-1 distance: a bound
/// in O(K) from 512 bytes a curve, which never reads the curve. Computed once for a whole
/// set (a k-NN graph, whose rows read every curve anyway). 64 intervals: on 50,000 curves the
/// graph took 83 s with 16, 64 s with 32, 45 s with 64 and 128 (docs/knn.md).
pub struct Integrals {
    t: Vec<f64>,
    d: Vec<f64>,
}

impl Integrals {
    /// The integrals of every curve of `set` (`None` for an empty set or one without spread).
    pub fn new(set: CurveSet<'_>) -> Option<Integrals> {
        let (lo, hi) = (0..set.n)
            .map(|i| set.end(i))
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), e| {
                (lo.min(e[0]), hi.max(e[2]))
            });
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            return None;
        }
        let t: Vec<f64> = (0..=INTERVALS)
            .map(|k| lo + (hi - lo) * k as f64 / INTERVALS as f64)
            .collect();
        let d = (0..set.n)
            .into_par_iter()
            .with_min_len(1024)
            .flat_map_iter(|i| interval_integrals(set.curve(i), &t))
            .collect();
        Some(Integrals { t, d })
    }

    /// The integrals of any curve over this set's intervals.
    pub fn of(&self, c: Columns<'_>) -> Vec<f64> {
        interval_integrals(c, &self.t)
    }

    /// Curve `i`'s integrals.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.d[i * INTERVALS..(i + 1) * INTERVALS]
    }

    /// The lower bound on the Wasserstein-1 distance between a curve of integrals `q` and
    /// curve `i` (both ending at the same value), lowered by `1e-10` of the integrals'
    /// magnitude so that rounding never prunes a candidate; NaN for a curve that is not one.
    pub fn bound(&self, q: &[f64], i: usize) -> f64 {
        let (gap, size) = q
            .iter()
            .zip(self.row(i))
            .fold((0.0, 0.0), |(g, s), (a, b)| {
                (g + (a - b).abs(), s + a.abs() + b.abs())
            });
        gap - SLACK * size
    }
}

/// `∫_{t_{k-1}}^{t_k} F` for each interval of the breakpoints `t` (NaN for every interval when
/// `c` is no curve: non-finite values, or `x` falling).
fn interval_integrals(c: Columns<'_>, t: &[f64]) -> Vec<f64> {
    let (x, f) = c;
    let valid = !x.is_empty()
        && x.len() == f.len()
        && x.iter().chain(f).all(|v| v.is_finite())
        && x.windows(2).all(|w| w[0] <= w[1]);
    if !valid {
        return vec![f64::NAN; t.len().saturating_sub(1)];
    }
    // G(s) = ∫_{-inf}^{s} F, for rising s: `area` holds the integral up to x[i].
    let last = x.len() - 1;
    let (mut i, mut area) = (0usize, 0.0f64);
    let mut g = |s: f64| -> f64 {
        if s <= x[0] {
            return 0.0;
        }
        while i < last && x[i + 1] <= s {
            area += 0.5 * (f[i] + f[i + 1]) * (x[i + 1] - x[i]);
            i += 1;
        }
        if i == last {
            return area + f[last] * (s - x[last]);
        }
        let h = x[i + 1] - x[i];
        let fs = f[i] + (f[i + 1] - f[i]) * (s - x[i]) / h;
        area + 0.5 * (f[i] + fs) * (s - x[i])
    };
    let at: Vec<f64> = t.iter().map(|&s| g(s)).collect();
    at.windows(2).map(|w| w[1] - w[0]).collect()
}

/// [`nearest`]; `grid`: the query and every curve are on one grid ([`on_one_grid`]);
/// `sketch`: every curve is on one grid and these are their [`sketches`] (used when the
/// query is on that grid too).
#[allow(clippy::too_many_arguments)]
pub(crate) fn search(
    set: CurveSet<'_>,
    pivots: Option<Pivots<'_>>,
    query: Columns<'_>,
    k: usize,
    kind: DistanceKind,
    ground: GroundMetric,
    exclude: Option<usize>,
    grid: bool,
    sketch: Option<&[f64]>,
    integrals: Option<(&Integrals, &[f64])>,
) -> Search {
    let mut stats = SearchStats {
        candidates: set.n - usize::from(exclude.is_some_and(|e| e < set.n)),
        ..Default::default()
    };
    let mut read: Vec<u32> = Vec::new();
    if k == 0 || stats.candidates == 0 {
        return Search {
            stats,
            ..Default::default()
        };
    }
    let query_ends = ends_of(query);
    // 1. Bounds.
    let to_pivots: Option<Vec<f64>> = pivots.filter(|_| is_metric(kind)).map(|p| {
        stats.pivot_distances = p.ids.len();
        read.extend(p.ids.iter().map(|&i| i as u32));
        let curves: Vec<Columns<'_>> = p.ids.iter().map(|&id| set.curve(id as usize)).collect();
        curve::distances_within(query, &curves, kind, ground, f64::INFINITY)
            .into_iter()
            .map(|d| d.unwrap_or(f64::INFINITY))
            .collect()
    });
    let bound = |i: usize| -> f64 {
        let mut b = end_bound(query_ends, set.end(i), kind, ground);
        if let (Some(q), Some(p)) = (&to_pivots, pivots) {
            let np = p.ids.len();
            b = b.max(pivot_bound(q, &p.table[i * np..(i + 1) * np]));
        }
        b
    };
    let mut order: Vec<(f64, u32)> = (0..set.n)
        .into_par_iter()
        .with_min_len(4096)
        .filter(|&i| Some(i) != exclude)
        .map(|i| (bound(i), i as u32))
        .collect();
    let cmp = |a: &(f64, u32), b: &(f64, u32)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    // 2. A first answer from the K least bounds.
    let first = k.min(order.len());
    if first < order.len() {
        order.select_nth_unstable_by(first - 1, cmp);
    }
    let mut best = Best {
        k,
        list: Vec::with_capacity(k + 1),
    };
    // Sketches are of curves on one grid: usable if the query is on it too (which reads the
    // first curve's x values).
    let on_sketch_grid =
        sketch.is_some() && set.n > 0 && curve::rising(query) && query.0 == set.curve(0).0;
    if on_sketch_grid {
        read.push(0);
    }
    let probe = Probe {
        set,
        query,
        kind,
        ground,
        grid: grid || on_sketch_grid,
        sketch: sketch.filter(|_| grid || on_sketch_grid),
        integrals: integrals.filter(|_| kind == DistanceKind::Wasserstein),
    };
    let ids: Vec<u32> = order[..first].iter().map(|&(_, i)| i).collect();
    read.extend_from_slice(&ids);
    probe.evaluate(&ids, &mut best, &mut stats);
    // 3. The survivors.
    let rest = order.split_off(first);
    probe.visit(rest, &mut best, &mut stats, &mut read);
    Search {
        neighbours: best.list,
        stats,
        read,
    }
}

/// A query against a set, and how distances are taken.
#[derive(Clone, Copy)]
struct Probe<'a> {
    set: CurveSet<'a>,
    query: Columns<'a>,
    kind: DistanceKind,
    ground: GroundMetric,
    /// The query and every curve are on one grid ([`on_one_grid`]).
    grid: bool,
    /// Every curve's [`sketches`], when `grid`.
    sketch: Option<&'a [f64]>,
    /// For Wasserstein-1: the set's [`Integrals`] and the query's.
    integrals: Option<(&'a Integrals, &'a [f64])>,
}

impl Probe<'_> {
    /// The distances to curves `ids` (a batch: SIMD lanes for Fréchet), each abandoned past
    /// the K-th so far, offered to `best`.
    fn evaluate(&self, ids: &[u32], best: &mut Best, stats: &mut SearchStats) {
        let curves: Vec<Columns<'_>> = ids.iter().map(|&i| self.set.curve(i as usize)).collect();
        let got =
            curve::distances_within(self.query, &curves, self.kind, self.ground, best.limit());
        stats.evaluated += ids.len();
        for (&i, d) in ids.iter().zip(got) {
            match d {
                Some(d) => best.offer(Neighbour {
                    index: i as usize,
                    distance: d,
                }),
                None => stats.abandoned += 1,
            }
        }
    }

    /// Visits candidates `(bound, index)` in bound order, a batch of
    /// [`curve::lanes::LANES`] at a time, until a bound passes the K-th distance so far; for
    /// Wasserstein-1, candidates whose [`Integrals`] bound passes the K-th are passed over
    /// first (`stats.integrals`); for Fréchet and Hausdorff, candidates [`curve::Envelope`]
    /// the K-th (`stats.envelope`). Every candidate whose points were read is added to
    /// `read`.
    fn visit(
        &self,
        mut candidates: Vec<(f64, u32)>,
        best: &mut Best,
        stats: &mut SearchStats,
        read: &mut Vec<u32>,
    ) {
        let points = sketch_points(self.set.m);
        let mut envelope = matches!(self.kind, DistanceKind::Frechet | DistanceKind::Hausdorff)
            .then(|| curve::Envelope::new(self.query, self.ground).with_sketch(&points));
        let query_last = self.query.1[self.query.1.len() - 1];
        let limit = best.limit();
        candidates.retain(|&(b, _)| !(b > limit));
        candidates.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut next = candidates.iter().peekable();
        let mut batch = Vec::with_capacity(curve::lanes::LANES);
        let s = points.len();
        loop {
            batch.clear();
            let limit = best.limit();
            while batch.len() < curve::lanes::LANES {
                let Some(&(_, i)) = next.next_if(|&&(b, _)| !(b > limit)) else {
                    break;
                };
                let at = i as usize;
                if let Some((ints, q)) = self.integrals {
                    if self.set.end(at)[3] == query_last && ints.bound(q, at) > limit {
                        stats.integrals += 1;
                        continue;
                    }
                }
                if let Some(e) = envelope.as_mut() {
                    // The sketch first (a verified section: the curve is not read), then the
                    // whole curve.
                    if let Some(sk) = self.sketch {
                        if e.excludes_sketch(&sk[at * s..(at + 1) * s], limit) {
                            stats.sketched += 1;
                            continue;
                        }
                    }
                    read.push(i);
                    let c = self.set.curve(at);
                    let beyond = match self.grid {
                        true => e.excludes_on_grid(c.1, limit),
                        false => e.excludes(c, limit),
                    };
                    if beyond {
                        stats.envelope += 1;
                        continue;
                    }
                } else {
                    read.push(i);
                }
                batch.push(i);
            }
            if batch.is_empty() {
                return;
            }
            self.evaluate(&batch, best, stats);
        }
    }
}

/// Brute force: every distance, sorted by distance then index (the reference of the tests;
/// Fréchet distances in SIMD lanes, each equal to the scalar programme's, `curve::lanes`).
pub fn nearest_brute(
    set: CurveSet<'_>,
    query: Columns<'_>,
    k: usize,
    kind: DistanceKind,
    ground: GroundMetric,
    exclude: Option<usize>,
) -> Vec<Neighbour> {
    let ids: Vec<usize> = (0..set.n).filter(|&i| Some(i) != exclude).collect();
    let curves: Vec<Columns<'_>> = ids.iter().map(|&i| set.curve(i)).collect();
    let mut all: Vec<Neighbour> =
        curve::distances_within(query, &curves, kind, ground, f64::INFINITY)
            .into_iter()
            .zip(ids)
            .map(|(d, index)| Neighbour {
                index,
                distance: d.unwrap_or(f64::INFINITY),
            })
            .collect();
    all.sort_by(|a, b| {
        if before((a.distance, a.index), (b.distance, b.index)) {
            std::cmp::Ordering::Less
        } else {
            std::cmp::Ordering::Greater
        }
    });
    all.truncate(k);
    all
}

/// Chooses `count` pivots by farthest-first traversal from curve 0 (each next pivot the curve
/// farthest from those chosen) and returns their indices and the `n x count` table.
pub fn choose_pivots(
    set: CurveSet<'_>,
    count: usize,
    kind: DistanceKind,
    ground: GroundMetric,
) -> (Vec<u64>, Vec<f64>) {
    let count = count.min(set.n);
    let mut ids: Vec<u64> = Vec::with_capacity(count);
    let mut columns: Vec<Vec<f64>> = Vec::with_capacity(count);
    let mut nearest_pivot = vec![f64::INFINITY; set.n];
    let mut next = 0usize;
    for _ in 0..count {
        ids.push(next as u64);
        let pivot = set.curve(next);
        let col: Vec<f64> = (0..set.n.div_ceil(256))
            .into_par_iter()
            .flat_map_iter(|c| {
                let ids = 256 * c..(256 * (c + 1)).min(set.n);
                let curves: Vec<Columns<'_>> = ids.map(|i| set.curve(i)).collect();
                curve::distances_within(pivot, &curves, kind, ground, f64::INFINITY)
                    .into_iter()
                    .map(|d| d.unwrap_or(f64::INFINITY))
            })
            .collect();
        for (m, d) in nearest_pivot.iter_mut().zip(&col) {
            *m = m.min(*d);
        }
        columns.push(col);
        next = (0..set.n)
            .max_by(|&a, &b| {
                nearest_pivot[a]
                    .total_cmp(&nearest_pivot[b])
                    .then(b.cmp(&a))
            })
            .unwrap_or(0);
    }
    let mut table = vec![0.0; set.n * count];
    for (p, col) in columns.iter().enumerate() {
        for (i, d) in col.iter().enumerate() {
            table[i * count + p] = *d;
        }
    }
    (ids, table)
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Monotone CDF-like curves on a shared or a jittered x grid, some of them equal (ties).
    pub(super) fn curves(n: usize, m: usize, seed: u64, shared_x: bool) -> (Vec<f64>, Vec<f64>) {
        let mut s = seed;
        let mut rnd = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut x, mut f) = (Vec::new(), Vec::new());
        for c in 0..n {
            if c % 7 == 3 {
                // A copy of the previous curve: a tie.
                let from = (c - 1) * m;
                x.extend_from_within(from..from + m);
                f.extend_from_within(from..from + m);
                continue;
            }
            let (shift, power) = (rnd() * 0.4, 0.5 + rnd() * 2.5);
            let x0 = if shared_x { 0.0 } else { -2.0 + rnd() };
            let x1 = if shared_x { 1.0 } else { 2.0 + 3.0 * rnd() };
            for i in 0..m {
                let t = i as f64 / (m - 1) as f64;
                x.push(x0 + (x1 - x0) * t);
                f.push(((t + shift).min(1.0)).powf(power));
            }
        }
        (x, f)
    }

    #[test]
    fn nearest_is_brute_force_for_every_distance_with_and_without_pivots() {
        let g = GroundMetric { wx: 1.0, wf: 2.0 };
        for shared_x in [true, false] {
            let (n, m) = (300, 24);
            let (x, f) = curves(n, m, 7, shared_x);
            let e = ends(m, &x, &f);
            let set = CurveSet::new(m, &x, &f, &e);
            for kind in DistanceKind::ALL {
                let (ids, table) = choose_pivots(set, 6, kind, g);
                let pivots = Pivots {
                    ids: &ids,
                    table: &table,
                };
                let (qx, qf) = curves(20, m, 99, shared_x);
                let qe = ends(m, &qx, &qf);
                let queries = CurveSet::new(m, &qx, &qf, &qe);
                for k in [1, 5, 17] {
                    for q in 0..20 {
                        let want = nearest_brute(set, queries.curve(q), k, kind, g, None);
                        for p in [Some(pivots), None] {
                            let r = nearest(set, p, queries.curve(q), k, kind, g, None);
                            assert_eq!(r.neighbours, want, "{kind:?} k {k} query {q}");
                            assert!(r.stats.evaluated <= r.stats.candidates);
                        }
                    }
                    // Members as queries, themselves excluded.
                    for q in [0, 3, 4, 150] {
                        let want = nearest_brute(set, set.curve(q), k, kind, g, Some(q));
                        let r = nearest(set, Some(pivots), set.curve(q), k, kind, g, Some(q));
                        assert_eq!(r.neighbours, want, "{kind:?} member {q}");
                        assert_eq!(r.stats.candidates, n - 1);
                        assert!(r.neighbours.iter().all(|nb| nb.index != q));
                        if is_metric(kind) && k == 1 && shared_x {
                            assert!(r.stats.evaluated < n / 2, "{kind:?}: {:?}", r.stats);
                        }
                    }
                }
            }
        }
    }

    /// The interval bound never exceeds Wasserstein-1 (random CDFs on shared and jittered
    /// grids, every pair), and equals it where one curve lies above the other over the span
    /// (a uniform distribution and its shift by 0.3: W1 = 0.3); a curve ending elsewhere is
    /// not bounded (the search checks the last values), and a falling one gives NaN.
    #[test]
    fn the_interval_integrals_bound_wasserstein_from_below() {
        for shared_x in [true, false] {
            let m = 30;
            let (x, f) = curves(60, m, 17, shared_x);
            let e = ends(m, &x, &f);
            let set = CurveSet::new(m, &x, &f, &e);
            let ints = Integrals::new(set).unwrap();
            let mut tight = 0;
            for a in 0..set.n {
                let q = ints.of(set.curve(a));
                assert_eq!(q, ints.row(a));
                for b in 0..set.n {
                    let w = curve::wasserstein(set.curve(a), set.curve(b));
                    let lb = ints.bound(&q, b);
                    assert!(lb <= w, "{a} {b}: {lb} > {w}");
                    tight += usize::from(lb > 0.5 * w);
                }
            }
            // A bound that is not vacuous: above half the distance for most pairs.
            assert!(tight > set.n * set.n / 2, "{tight} of {}", set.n * set.n);
        }
        let uniform = |s: f64| -> (Vec<f64>, Vec<f64>) {
            (
                (0..=10).map(|i| s + i as f64 / 10.0).collect(),
                (0..=10).map(|i| i as f64 / 10.0).collect(),
            )
        };
        let (ax, af) = uniform(0.0);
        let (bx, bf) = uniform(0.3);
        let x = [ax.clone(), bx.clone()].concat();
        let f = [af.clone(), bf.clone()].concat();
        let e = ends(11, &x, &f);
        let ints = Integrals::new(CurveSet::new(11, &x, &f, &e)).unwrap();
        let lb = ints.bound(ints.row(0), 1);
        assert!((lb - 0.3).abs() < 1e-9 && lb <= 0.3, "{lb}");
        let falling = ints.of((&[1.0, 0.5], &[0.0, 1.0]));
        assert!(falling.iter().all(|v| v.is_nan()));
        assert!(!(ints.bound(&falling, 0) > 0.0));
    }

    #[test]
    fn ties_go_to_the_earlier_curve_and_k_beyond_n_returns_all() {
        let m = 10;
        let (x, f) = curves(8, m, 3, true);
        let e = ends(m, &x, &f);
        let set = CurveSet::new(m, &x, &f, &e);
        let g = GroundMetric::default();
        // Curve 3 is a copy of curve 2: the query equal to them has both at distance 0.
        let got = nearest(set, None, set.curve(2), 2, DistanceKind::Frechet, g, None).neighbours;
        assert_eq!((got[0].index, got[1].index), (2, 3));
        assert_eq!((got[0].distance, got[1].distance), (0.0, 0.0));
        let all = nearest(set, None, set.curve(0), 50, DistanceKind::L1, g, Some(0)).neighbours;
        assert_eq!(all.len(), 7);
    }

    #[test]
    fn abandoned_distances_are_exact_when_kept() {
        let m = 30;
        let (x, f) = curves(40, m, 5, false);
        let e = ends(m, &x, &f);
        let set = CurveSet::new(m, &x, &f, &e);
        let g = GroundMetric::default();
        for kind in DistanceKind::ALL {
            for i in 1..40 {
                let full =
                    curve::distance_within(set.curve(0), set.curve(i), kind, g, f64::INFINITY)
                        .unwrap();
                assert!(end_bound(set.end(0), set.end(i), kind, g) <= full);
                for limit in [full * 0.5, full, full * 2.0] {
                    let got = curve::distance_within(set.curve(0), set.curve(i), kind, g, limit);
                    if full <= limit {
                        assert_eq!(got, Some(full), "{kind:?}");
                    } else {
                        assert_eq!(got, None, "{kind:?}");
                    }
                }
            }
        }
    }
}
