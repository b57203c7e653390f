//! Choosing a setting across collections without fooling ourselves: bootstrap confidence
//! intervals over queries, paired comparisons against a reference setting, the selection rule,
//! and leave-one-collection-out. Pure functions over distance matrices; `wdd bench-retrieval`
//! does the I/O.
//!
//! **Scores with intervals.** For a collection of `n` shapes, each resample draws `n` shapes with
//! replacement (seeded, the same draws for every setting of that collection). NN, FT and ST are
//! the means of the drawn shapes' query scores (each query ranks the whole collection); the
//! Dunn index is that of the drawn shapes' sub-matrix. The interval is the 2.5 % and 97.5 %
//! percentiles over [`RESAMPLES`] resamples.
//!
//! **Not worse, and better.** A candidate is *not worse* than the reference on a collection
//! when, for each of NN, FT and ST, the paired interval of `candidate - reference` (the same
//! draws for both) reaches zero or above, and its Dunn index on the whole collection is at
//! least the reference's. The Dunn index is a worst case (the smallest gap between classes over
//! the largest spread within one), and a resample can only drop the pairs that decide it, so
//! its paired interval nearly always reaches zero and would let any margin through: the
//! margin is compared as it is. A candidate is *better across collections*
//! when the interval of the mean over collections (each weighted equally) of its paired
//! `(NN + FT + ST) / 3` gain lies above zero. The rule: among the candidates not worse on every
//! collection and better across them, the one with the largest mean gain, unless a cheaper
//! one (fewer all-pairs passes per mesh) is not significantly behind it (the paired interval
//! of the lead reaches zero): then the cheapest such. If no candidate qualifies, the
//! reference.

use crate::retrieval::{score_query, DistanceMatrix};
use rand::{Rng, SeedableRng};

/// Resamples per interval.
pub const RESAMPLES: usize = 1000;

/// The scores compared: NN, FT, ST and Dunn.
pub const METRICS: [&str; 4] = ["nn", "ft", "st", "dunn"];

/// One setting's matrix on one collection, reduced to what resampling needs.
#[derive(Clone, Debug)]
pub struct Scored {
    /// Per shape: its NN, FT, ST as a query (`None` when its class has one member).
    pub queries: Vec<Option<[f64; 3]>>,
    /// Same-class pairs `(d, i, j)`, farthest first.
    intra: Vec<(f64, u32, u32)>,
    /// Different-class pairs, nearest first.
    inter: Vec<(f64, u32, u32)>,
}

impl Scored {
    /// Scores every query of `matrix` (one class per shape).
    pub fn new(matrix: &DistanceMatrix, classes: &[String]) -> Scored {
        let n = matrix.n();
        let queries = (0..n)
            .map(|q| score_query(q, classes, |i| matrix.get(q, i)).map(|s| [s.nn, s.ft, s.st]))
            .collect();
        let (mut intra, mut inter) = (Vec::new(), Vec::new());
        for i in 0..n {
            for j in i + 1..n {
                let p = (matrix.get(i, j), i as u32, j as u32);
                if classes[i] == classes[j] {
                    intra.push(p);
                } else {
                    inter.push(p);
                }
            }
        }
        intra.sort_by(|a, b| b.0.total_cmp(&a.0));
        inter.sort_by(|a, b| a.0.total_cmp(&b.0));
        Scored {
            queries,
            intra,
            inter,
        }
    }

    /// NN, FT, ST and Dunn of the shapes `draw` (indices, repeats allowed).
    pub fn on(&self, draw: &[usize]) -> [f64; 4] {
        let mut sum = [0.0; 3];
        let mut k = 0usize;
        let mut present = vec![false; self.queries.len()];
        for &i in draw {
            present[i] = true;
            if let Some(s) = self.queries[i] {
                for m in 0..3 {
                    sum[m] += s[m];
                }
                k += 1;
            }
        }
        let k = k.max(1) as f64;
        [sum[0] / k, sum[1] / k, sum[2] / k, self.dunn_on(&present)]
    }

    /// The Dunn index of the shapes present: the nearest different-class pair over the
    /// farthest same-class pair, found by scanning the sorted pair lists (a repeat of one shape
    /// adds only a zero same-class distance, which changes neither); NaN when no two distinct
    /// shapes of one class are present.
    fn dunn_on(&self, present: &[bool]) -> f64 {
        let first = |pairs: &[(f64, u32, u32)]| {
            pairs
                .iter()
                .find(|(_, i, j)| present[*i as usize] && present[*j as usize])
                .map(|p| p.0)
        };
        match (first(&self.inter), first(&self.intra)) {
            (Some(inter), Some(intra)) if intra > 0.0 => inter / intra,
            _ => f64::NAN,
        }
    }

    /// The scores on the whole collection.
    pub fn full(&self) -> [f64; 4] {
        self.on(&(0..self.queries.len()).collect::<Vec<_>>())
    }
}

/// The resamples of a collection of `n` shapes: `RESAMPLES` draws of `n` indices, from `seed`.
pub fn draws(n: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..RESAMPLES)
        .map(|_| (0..n).map(|_| rng.gen_range(0..n)).collect())
        .collect()
}

/// A value with its 95 % interval.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Interval {
    /// On the whole collection (or the mean over collections).
    pub value: f64,
    /// 2.5 % percentile.
    pub lo: f64,
    /// 97.5 % percentile.
    pub hi: f64,
}

/// The 2.5 % and 97.5 % percentiles of `samples` (NaNs left out) around `value`.
pub fn interval(value: f64, mut samples: Vec<f64>) -> Interval {
    samples.retain(|x| !x.is_nan());
    samples.sort_by(f64::total_cmp);
    if samples.is_empty() {
        return Interval {
            value,
            lo: f64::NAN,
            hi: f64::NAN,
        };
    }
    let at = |p: f64| samples[((samples.len() - 1) as f64 * p).round() as usize];
    Interval {
        value,
        lo: at(0.025),
        hi: at(0.975),
    }
}

/// Each metric of `s` with its interval over `draws`.
pub fn intervals(s: &Scored, draws: &[Vec<usize>]) -> [Interval; 4] {
    let per: Vec<[f64; 4]> = draws.iter().map(|d| s.on(d)).collect();
    let full = s.full();
    std::array::from_fn(|m| interval(full[m], per.iter().map(|p| p[m]).collect()))
}

/// Paired differences `a - b` per resample, per metric, and of the mean gain
/// `(NN + FT + ST) / 3` (index 4).
pub fn paired(a: &Scored, b: &Scored, draws: &[Vec<usize>]) -> Vec<[f64; 5]> {
    draws
        .iter()
        .map(|d| {
            let (x, y) = (a.on(d), b.on(d));
            let g = ((x[0] - y[0]) + (x[1] - y[1]) + (x[2] - y[2])) / 3.0;
            [x[0] - y[0], x[1] - y[1], x[2] - y[2], x[3] - y[3], g]
        })
        .collect()
}

/// A candidate's standing against the reference.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Standing {
    /// Per collection: not worse on NN, FT, ST (by paired intervals) and Dunn (by value).
    pub not_worse: Vec<bool>,
    /// Per collection: the paired gain `(NN + FT + ST) / 3` with its interval.
    pub gain: Vec<Interval>,
    /// The gain averaged over collections, with its interval.
    pub mean_gain: Interval,
}

impl Standing {
    /// Not worse everywhere and better across collections.
    pub fn qualifies(&self) -> bool {
        self.not_worse.iter().all(|&b| b) && self.mean_gain.lo > 0.0
    }
}

/// How `candidate[c]` stands against `reference[c]` over collections `c` (with their draws).
pub fn standing(
    candidate: &[&Scored],
    reference: &[&Scored],
    draws: &[Vec<Vec<usize>>],
) -> Standing {
    let mut not_worse = Vec::new();
    let mut gain = Vec::new();
    let mut sum = vec![0.0; RESAMPLES];
    let mut full_sum = 0.0;
    for c in 0..candidate.len() {
        let p = paired(candidate[c], reference[c], &draws[c]);
        let (x, y) = (candidate[c].full(), reference[c].full());
        let worse = (0..3).any(|m| {
            let i = interval(0.0, p.iter().map(|x| x[m]).collect());
            i.hi < 0.0
        }) || x[3] < y[3];
        not_worse.push(!worse);
        let g = ((x[0] - y[0]) + (x[1] - y[1]) + (x[2] - y[2])) / 3.0;
        full_sum += g;
        for (s, d) in sum.iter_mut().zip(&p) {
            *s += d[4];
        }
        gain.push(interval(g, p.iter().map(|x| x[4]).collect()));
    }
    let k = candidate.len().max(1) as f64;
    Standing {
        not_worse,
        gain,
        mean_gain: interval(full_sum / k, sum.into_iter().map(|s| s / k).collect()),
    }
}

/// The rule over candidates `scored[s][c]` (setting `s`, collection `c`) with `reference` the
/// index of the reference setting and `cost[s]` what setting `s` costs to compute (all-pairs
/// passes per mesh): the chosen setting's index and every standing.
///
/// Among the qualifying candidates, `best` has the largest mean gain; the pick is the
/// cheapest qualifier that `best` is not significantly better than (the paired interval of
/// its mean-gain lead reaches zero), the largest gain among equal costs: a costlier
/// descriptor has to earn its cost.
pub fn choose(
    scored: &[Vec<Scored>],
    reference: usize,
    draws: &[Vec<Vec<usize>>],
    cost: &[u32],
) -> (usize, Vec<Standing>) {
    assert_eq!(cost.len(), scored.len(), "one cost per candidate");
    let r: Vec<&Scored> = scored[reference].iter().collect();
    let standings: Vec<Standing> = scored
        .iter()
        .map(|s| standing(&s.iter().collect::<Vec<_>>(), &r, draws))
        .collect();
    let Some(best) = best_qualifier(&standings, reference) else {
        return (reference, standings);
    };
    let mut cheaper: Vec<usize> = (0..standings.len())
        .filter(|&i| i != reference && standings[i].qualifies() && cost[i] < cost[best])
        .collect();
    cheaper.sort_by(|&a, &b| cost[a].cmp(&cost[b]).then(gain_order(&standings, b, a)));
    let b: Vec<&Scored> = scored[best].iter().collect();
    let pick = cheaper
        .into_iter()
        .find(|&i| {
            let lead = standing(&b, &scored[i].iter().collect::<Vec<_>>(), draws);
            lead.mean_gain.lo <= 0.0
        })
        .unwrap_or(best);
    (pick, standings)
}

/// Orders candidates `a`, `b` by mean gain, the earlier first among equals.
fn gain_order(standings: &[Standing], a: usize, b: usize) -> std::cmp::Ordering {
    standings[a]
        .mean_gain
        .value
        .total_cmp(&standings[b].mean_gain.value)
        .then(b.cmp(&a))
}

/// The qualifying candidate (not the reference) of largest mean gain, the earliest among
/// equals; `None` when none qualifies. [`choose`] picks it unless a cheaper one ties it.
pub fn best_qualifier(standings: &[Standing], reference: usize) -> Option<usize> {
    (0..standings.len())
        .filter(|&i| i != reference && standings[i].qualifies())
        .max_by(|&a, &b| gain_order(standings, a, b))
}

/// Leave-one-collection-out: for each collection, the setting [`choose`] picks on the others
/// (the reference when there is only one collection).
pub fn leave_one_out(
    scored: &[Vec<Scored>],
    reference: usize,
    draws: &[Vec<Vec<usize>>],
    cost: &[u32],
) -> Vec<usize> {
    let n = draws.len();
    (0..n)
        .map(|left| {
            if n < 2 {
                return reference;
            }
            let keep: Vec<usize> = (0..n).filter(|&c| c != left).collect();
            let sub: Vec<Vec<Scored>> = scored
                .iter()
                .map(|s| keep.iter().map(|&c| s[c].clone()).collect())
                .collect();
            let d: Vec<Vec<Vec<usize>>> = keep.iter().map(|&c| draws[c].clone()).collect();
            choose(&sub, reference, &d, cost).0
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::retrieval::dunn;

    /// Two classes of `k` points on a line: class 0 near 0, class 1 near `gap`, each point
    /// `noise` times its rank away.
    fn line(k: usize, gap: f64, noise: f64) -> Scored {
        let pos: Vec<f64> = (0..2 * k)
            .map(|i| if i < k { 0.0 } else { gap } + noise * (i % k) as f64)
            .collect();
        let n = pos.len();
        let matrix = DistanceMatrix {
            labels: (0..n).map(|i| i.to_string()).collect(),
            values: (0..n * n)
                .map(|x| (pos[x / n] - pos[x % n]).abs())
                .collect(),
        };
        let classes: Vec<String> = (0..n).map(|i| (i / k).to_string()).collect();
        let s = Scored::new(&matrix, &classes);
        // The sorted-pair Dunn index is the matrix's own on the whole collection.
        assert_eq!(s.full()[3], dunn(&matrix, &classes));
        s
    }

    #[test]
    fn intervals_contain_the_value_and_shrink_with_certainty() {
        let s = line(10, 1.0, 0.3);
        let d = draws(20, 7);
        let iv = intervals(&s, &d);
        for i in &iv[..3] {
            assert!(i.lo <= i.value && i.value <= i.hi, "{i:?}");
        }
        // Perfectly separated classes: every resample scores 1.
        let sure = intervals(&line(10, 100.0, 0.01), &d);
        for i in &sure[..3] {
            assert_eq!((i.lo, i.value, i.hi), (1.0, 1.0, 1.0));
        }
        // Seeded: the same draws every time.
        assert_eq!(draws(20, 7), d);
        assert_ne!(draws(20, 8), d);
    }

    #[test]
    fn the_rule_keeps_the_reference_unless_a_candidate_wins_everywhere() {
        let d = vec![draws(20, 1), draws(20, 2)];
        let good = line(10, 100.0, 0.01);
        let poor = line(10, 1.0, 0.3);
        // Reference poor on both collections, candidate good on both: the candidate.
        let scored = vec![
            vec![poor.clone(), poor.clone()],
            vec![good.clone(), good.clone()],
        ];
        let (pick, st) = choose(&scored, 0, &d, &[1, 1]);
        assert_eq!(pick, 1);
        assert!(st[1].qualifies() && st[1].mean_gain.lo > 0.0);
        // Better on one, worse on the other: not worse everywhere, so the reference stays.
        let mixed = vec![
            vec![poor.clone(), good.clone()],
            vec![good.clone(), poor.clone()],
        ];
        let (pick, st) = choose(&mixed, 0, &d, &[1, 1]);
        assert_eq!(pick, 0);
        assert_eq!(st[1].not_worse, [true, false]);
        // Equal settings: no gain, the reference.
        let same = vec![
            vec![poor.clone(), poor.clone()],
            vec![poor.clone(), poor.clone()],
        ];
        assert_eq!(choose(&same, 0, &d, &[1, 1]).0, 0);
        // Leave-one-out on the mixed pair: each side picks what won on the other.
        assert_eq!(leave_one_out(&mixed, 0, &d, &[1, 1]), [0, 1]);
    }

    /// A costlier candidate is picked only when it is significantly better than every
    /// cheaper qualifier: two equally good candidates, the cheaper; a clearly better one over
    /// a cheaper weaker one, the better.
    #[test]
    fn a_costlier_candidate_has_to_earn_its_cost() {
        let d = vec![draws(20, 1), draws(20, 2)];
        // `poor`'s classes interleave on one grid (Dunn 0), `mid`'s overlap a little.
        let (good, mid, poor) = (
            line(10, 100.0, 0.01),
            line(10, 1.0, 0.12),
            line(10, 0.3, 0.3),
        );
        let both = |s: &Scored| vec![s.clone(), s.clone()];
        let tie = vec![both(&poor), both(&good), both(&good)];
        assert_eq!(choose(&tie, 0, &d, &[1, 2, 1]).0, 2);
        assert_eq!(choose(&tie, 0, &d, &[1, 1, 2]).0, 1);
        assert_eq!(
            choose(&tie, 0, &d, &[1, 1, 1]).0,
            1,
            "equal costs: the first"
        );
        let apart = vec![both(&poor), both(&good), both(&mid)];
        let (pick, st) = choose(&apart, 0, &d, &[1, 2, 1]);
        assert!(st[2].qualifies(), "the cheaper one qualifies: {:?}", st[2]);
        let lead = standing(&[&good, &good], &[&mid, &mid], &d);
        assert!(lead.mean_gain.lo > 0.0, "{lead:?}");
        assert_eq!(pick, 1);
        // Leave-one-out weighs costs the same way.
        assert_eq!(leave_one_out(&tie, 0, &d, &[1, 2, 1]), [2, 2]);
    }

    /// Two classes on a line (ten points each, 0..0.9 and 10..10.9), one of class 1 moved to
    /// `outlier`: NN, FT and ST stay 1 while the margin (Dunn) falls to about 1 from 9.
    fn with_outlier(outlier: Option<f64>) -> Scored {
        let mut pos: Vec<f64> = (0..20)
            .map(|i| if i < 10 { 0.0 } else { 10.0 } + 0.1 * (i % 10) as f64)
            .collect();
        if let Some(x) = outlier {
            pos[19] = x;
        }
        let matrix = DistanceMatrix {
            labels: (0..20).map(|i| i.to_string()).collect(),
            values: (0..400)
                .map(|x| (pos[x / 20] - pos[x % 20]).abs())
                .collect(),
        };
        let classes: Vec<String> = (0..20).map(|i| (i / 10).to_string()).collect();
        Scored::new(&matrix, &classes)
    }

    /// A margin lost to one outlier is worse, although a third of the resamples drop the
    /// outlier and so tie with the reference (the paired Dunn interval reaches zero).
    #[test]
    fn a_lower_margin_is_worse_even_when_resamples_hide_it() {
        let (clean, odd) = (with_outlier(None), with_outlier(Some(6.0)));
        assert_eq!(&odd.full()[..3], &[1.0, 1.0, 1.0]);
        assert!(odd.full()[3] < 0.25 * clean.full()[3]);
        let d = vec![draws(20, 3)];
        let p = paired(&odd, &clean, &d[0]);
        let dunn = interval(0.0, p.iter().map(|x| x[3]).collect());
        assert!(dunn.hi >= 0.0, "the paired interval reaches zero: {dunn:?}");
        let st = standing(&[&odd], &[&clean], &d);
        assert_eq!(st.not_worse, [false]);
        assert_eq!(standing(&[&clean], &[&clean], &d).not_worse, [true]);
    }
}
