//! Exact k-NN graphs of a collection: every curve's K nearest, itself left out, for all rows
//! or a shard's, and updated after curves were added without recomputing what they cannot
//! change.
//!
//! **Update.** A previous row (the K nearest among the curves there were) changes only if an
//! added curve comes before its K-th neighbour: nearer, or as near and earlier in the
//! collection. So an old row evaluates only the added curves whose lower bound (end points,
//! pivots) is at most its K-th distance, each abandoned past it, and the added curves' own
//! rows are searched in the whole collection. The result is the graph computed from scratch,
//! bit for bit: every distance is the one [`nearest`] computes (query first), and rows are
//! ordered by the same rule.

use super::Neighbour;
use super::{end_bound, is_metric, on_one_grid, pivot_bound, search, sketches, Best, CurveSet};
use super::{Integrals, Pivots, Probe, SearchStats};
use crate::curve::{DistanceKind, GroundMetric};
use rayon::prelude::*;
use std::ops::Range;

fn add(a: &mut SearchStats, b: SearchStats) {
    a.candidates += b.candidates;
    a.evaluated += b.evaluated;
    a.abandoned += b.abandoned;
    a.envelope += b.envelope;
    a.sketched += b.sketched;
    a.pivot_distances += b.pivot_distances;
    a.integrals += b.integrals;
}

/// What every row of one graph shares: the collection, its pivots, (when its curves share
/// one grid) the grid flag and sketches, and (for Wasserstein-1) the curves' interval
/// integrals, computed once.
struct Graph<'a> {
    set: CurveSet<'a>,
    pivots: Option<Pivots<'a>>,
    k: usize,
    kind: DistanceKind,
    ground: GroundMetric,
    grid: bool,
    sketch: Option<Vec<f64>>,
    integrals: Option<Integrals>,
}

impl<'a> Graph<'a> {
    fn new(
        set: CurveSet<'a>,
        pivots: Option<Pivots<'a>>,
        k: usize,
        kind: DistanceKind,
        ground: GroundMetric,
    ) -> Graph<'a> {
        let grid = on_one_grid(set);
        Graph {
            set,
            pivots,
            k,
            kind,
            ground,
            grid,
            sketch: grid.then(|| sketches(set)),
            integrals: (kind == DistanceKind::Wasserstein)
                .then(|| Integrals::new(set))
                .flatten(),
        }
    }

    /// The set's integrals and curve `i`'s, for Wasserstein-1.
    fn integrals(&self, i: usize) -> Option<(&Integrals, &[f64])> {
        self.integrals.as_ref().map(|t| (t, t.row(i)))
    }

    /// Curve `i`'s row searched in the whole collection.
    fn row(&self, i: usize) -> (Vec<Neighbour>, SearchStats) {
        let (set, g) = (self.set, self.ground);
        let s = search(
            set,
            self.pivots,
            set.curve(i),
            self.k,
            self.kind,
            g,
            Some(i),
            self.grid,
            self.sketch.as_deref(),
            self.integrals(i),
        );
        (s.neighbours, s.stats)
    }
}

/// Rows with their counts summed.
fn gather(rows: Vec<(Vec<Neighbour>, SearchStats)>) -> (Vec<Vec<Neighbour>>, SearchStats) {
    let mut stats = SearchStats::default();
    let rows = rows
        .into_iter()
        .map(|(r, s)| {
            add(&mut stats, s);
            r
        })
        .collect();
    (rows, stats)
}

/// Rows `rows` of the k-NN graph of `set` (curve `i`'s `k` nearest, best first, ties by
/// index, itself left out), in parallel, with the searches' summed counts.
pub fn rows(
    set: CurveSet<'_>,
    pivots: Option<Pivots<'_>>,
    rows: Range<usize>,
    k: usize,
    kind: DistanceKind,
    ground: GroundMetric,
) -> (Vec<Vec<Neighbour>>, SearchStats) {
    let graph = Graph::new(set, pivots, k, kind, ground);
    gather(rows.into_par_iter().map(|i| graph.row(i)).collect())
}

/// The k-NN graph of `set` from a previous one. `previous[i]` is curve `i`'s row as computed
/// without the curves `added` (its neighbours indexed in `set`, in the graph's order), or
/// `None` for a row to search afresh (an added curve, or a row that listed a curve since
/// removed). `pivots`, if given, must cover all of `set`.
pub fn update(
    set: CurveSet<'_>,
    pivots: Option<Pivots<'_>>,
    k: usize,
    kind: DistanceKind,
    ground: GroundMetric,
    previous: Vec<Option<Vec<Neighbour>>>,
    added: &[usize],
) -> (Vec<Vec<Neighbour>>, SearchStats) {
    assert_eq!(previous.len(), set.n, "one previous row per curve");
    let np = pivots.map_or(0, |p| p.ids.len());
    let table = pivots.filter(|_| is_metric(kind)).map(|p| p.table);
    let bound = |i: usize, j: usize| -> f64 {
        let mut b = end_bound(set.end(i), set.end(j), kind, ground);
        if let Some(t) = table {
            b = b.max(pivot_bound(
                &t[i * np..(i + 1) * np],
                &t[j * np..(j + 1) * np],
            ));
        }
        b
    };
    let graph = Graph::new(set, pivots, k, kind, ground);
    let rows: Vec<(Vec<Neighbour>, SearchStats)> = previous
        .into_par_iter()
        .enumerate()
        .map(|(i, row)| match row {
            None => graph.row(i),
            Some(list) => {
                let mut stats = SearchStats {
                    candidates: added.len(),
                    ..Default::default()
                };
                let mut best = Best { k, list };
                let probe = Probe {
                    set,
                    query: set.curve(i),
                    kind,
                    ground,
                    grid: graph.grid,
                    sketch: graph.sketch.as_deref(),
                    integrals: graph.integrals(i),
                };
                let candidates: Vec<(f64, u32)> = added
                    .iter()
                    .filter(|&&j| j != i)
                    .map(|&j| (bound(i, j), j as u32))
                    .collect();
                probe.visit(candidates, &mut best, &mut stats, &mut Vec::new());
                (best.list, stats)
            }
        })
        .collect();
    gather(rows)
}

#[cfg(test)]
mod tests {
    use super::super::{choose_pivots, ends, tests::curves};
    use super::*;

    /// Every row of a graph is brute force's answer, with every bound in use (pivots, end
    /// points, envelopes, Wasserstein-1's interval integrals), on shared and jittered grids.
    #[test]
    fn rows_are_brute_force_and_the_integrals_prune() {
        let g = GroundMetric::default();
        let (n, m) = (200, 24);
        for shared_x in [true, false] {
            let (x, f) = curves(n, m, 5, shared_x);
            let e = ends(m, &x, &f);
            let set = CurveSet::new(m, &x, &f, &e);
            for kind in DistanceKind::ALL {
                let (ids, table) = choose_pivots(set, 6, kind, g);
                let pivots = Pivots {
                    ids: &ids,
                    table: &table,
                };
                for k in [1, 7] {
                    let (got, stats) = rows(set, Some(pivots), 0..n, k, kind, g);
                    for (i, row) in got.iter().enumerate() {
                        let want =
                            super::super::nearest_brute(set, set.curve(i), k, kind, g, Some(i));
                        assert_eq!(row, &want, "{kind:?} k {k} row {i} shared {shared_x}");
                    }
                    if kind == DistanceKind::Wasserstein {
                        assert!(stats.integrals > 0, "{stats:?}");
                    } else {
                        assert_eq!(stats.integrals, 0);
                    }
                }
            }
        }
    }

    #[test]
    fn updates_are_the_graph_from_scratch() {
        let g = GroundMetric { wx: 1.0, wf: 1.5 };
        let (n, m) = (160, 20);
        let (x, f) = curves(n, m, 11, false);
        let e = ends(m, &x, &f);
        let set = CurveSet::new(m, &x, &f, &e);
        for kind in DistanceKind::ALL {
            let (ids, table) = choose_pivots(set, 5, kind, g);
            let pivots = Pivots {
                ids: &ids,
                table: &table,
            };
            for k in [1, 4, 9] {
                let (full, _) = rows(set, Some(pivots), 0..n, k, kind, g);
                // The previous graph: curves at positions in `added` were not there (every
                // seventh, and the last 20: appended and interleaved additions); one old row is
                // dropped (as if a neighbour had been removed).
                let added: Vec<usize> = (0..n).filter(|i| i % 7 == 2 || *i >= n - 20).collect();
                let old: Vec<usize> = (0..n).filter(|i| !added.contains(i)).collect();
                let old_x: Vec<f64> = old.iter().flat_map(|&i| set.curve(i).0.to_vec()).collect();
                let old_f: Vec<f64> = old.iter().flat_map(|&i| set.curve(i).1.to_vec()).collect();
                let old_e = ends(m, &old_x, &old_f);
                let old_set = CurveSet::new(m, &old_x, &old_f, &old_e);
                let (before, _) = rows(old_set, None, 0..old.len(), k, kind, g);
                let mut previous: Vec<Option<Vec<Neighbour>>> = vec![None; n];
                for (r, list) in before.into_iter().enumerate() {
                    previous[old[r]] = Some(
                        list.into_iter()
                            .map(|nb| Neighbour {
                                index: old[nb.index],
                                distance: nb.distance,
                            })
                            .collect(),
                    );
                }
                previous[old[5]] = None;
                for p in [Some(pivots), None] {
                    let (got, stats) = update(set, p, k, kind, g, previous.clone(), &added);
                    assert_eq!(got, full, "{kind:?} k {k}");
                    assert!(stats.evaluated > 0);
                }
            }
        }
    }
}
