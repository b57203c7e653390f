//! Combined descriptors: one collection's distance matrices from several descriptors (curves of
//! different filters, ShapeDNA, D2, the heat-signature distribution), each divided by its own
//! typical distance in that collection, summed with fixed weights:
//!
//! `D(i, j) = Σ_k w_k · d_k(i, j) / median_{a≠b} d_k(a, b)`.
//!
//! Dividing by the median makes every part unit-free and equally loud whatever its scale (a
//! Fréchet distance between CDF curves, an L1 distance between histograms, a Euclidean one
//! between eigenvalue sequences), without looking at labels, so the weights mean the same on
//! every collection. They are chosen once, by the selection protocol over collections
//! (`wdd bench-retrieval`), never per query or per collection. A nonnegative sum of
//! pseudometrics is a pseudometric, so `D` keeps symmetry, the zero diagonal and the triangle
//! inequality of its parts.

use crate::curve::{Axis, Curve, DistanceKind, GroundMetric};
use crate::embed::FilterKind;
use crate::retrieval::DistanceMatrix;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// The parts a [`Combination`] weighs, in this order: four curve parts ([`CURVE_PARTS`]: the
/// heat-filter curve on the unit axis and the wave-filter curve on the z-scored axis, the
/// paper's, each compared by Fréchet; the same two filters' curves on the mean axis, compared
/// by the Wasserstein-1 distance); ShapeDNA by the Euclidean distance of its log spectrum
/// ([`crate::baselines::log_spectrum_distance`]); D2 (L1); the distribution of the scaled
/// heat kernel signature over the surface ([`crate::baselines::heat_signatures`], by
/// [`crate::baselines::quantile_l1`]). Every part but D2 comes from the same eigenpairs.
pub const PARTS: [&str; N_PARTS] = ["heat", "wave", "heatw", "wavew", "dna", "d2", "hks"];

/// How many parts there are.
pub const N_PARTS: usize = 7;

/// The index of ShapeDNA in [`PARTS`].
pub const DNA: usize = 4;
/// The index of D2 in [`PARTS`].
pub const D2: usize = 5;
/// The index of the heat signatures in [`PARTS`].
pub const HKS: usize = 6;

/// The curve parts, the first of [`PARTS`]: each one's filter, axis and distance. A curve
/// setting's curve is the same whatever the distance, so the filter and axis say which curve
/// a record carries; the heat parts share one all-pairs pass, and the wave parts another.
pub const CURVE_PARTS: [(FilterKind, Axis, DistanceKind); 4] = [
    (FilterKind::Heat, Axis::Unit, DistanceKind::Frechet),
    (FilterKind::Wave, Axis::Zscore, DistanceKind::Frechet),
    (FilterKind::Heat, Axis::Mean, DistanceKind::Wasserstein),
    (FilterKind::Wave, Axis::Mean, DistanceKind::Wasserstein),
];

/// Whether a curve of this filter and axis is one of [`CURVE_PARTS`].
pub fn is_curve_part(setting: (FilterKind, Axis)) -> bool {
    CURVE_PARTS.iter().any(|&(f, a, _)| (f, a) == setting)
}

/// Weights over [`PARTS`], written as their weighted names joined by `+`, a weight other
/// than 1 in front: `heat+wave+0.25d2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Combination {
    /// One weight per part of [`PARTS`].
    pub weights: [f64; N_PARTS],
}

impl Combination {
    /// The combination the selection protocol picks (docs/retrieval.md): the heat and the
    /// wave curves on the mean axis by Wasserstein-1, and ShapeDNA (by its log spectrum),
    /// equally loud.
    pub const PICKED: Combination = Combination {
        weights: [0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0],
    };

    /// Parses `heat+wave+0.25d2` (parts in any order, each at most once).
    pub fn parse(s: &str) -> Result<Combination, String> {
        let mut weights = [0.0; N_PARTS];
        for term in s.split('+').map(str::trim) {
            let at = term
                .find(|c: char| c.is_ascii_alphabetic())
                .ok_or_else(|| format!("{term:?}: no part name (one of {})", PARTS.join(", ")))?;
            let (w, name) = term.split_at(at);
            let k = PARTS
                .iter()
                .position(|p| *p == name)
                .ok_or_else(|| format!("{name:?} is not a part (one of {})", PARTS.join(", ")))?;
            let w: f64 = if w.is_empty() {
                1.0
            } else {
                w.parse()
                    .map_err(|_| format!("{term:?}: bad weight {w:?}"))?
            };
            if !(w > 0.0 && w.is_finite()) {
                return Err(format!("{term:?}: a weight is a positive number"));
            }
            if weights[k] > 0.0 {
                return Err(format!("{name} appears twice"));
            }
            weights[k] = w;
        }
        Ok(Combination { weights })
    }

    /// The combined matrix of the parts' matrices (in the order of [`PARTS`]).
    pub fn apply(&self, parts: [&DistanceMatrix; N_PARTS]) -> Result<DistanceMatrix, CombineError> {
        let weighted: Vec<(&DistanceMatrix, f64)> = parts.into_iter().zip(self.weights).collect();
        combine(&weighted)
    }
}

impl fmt::Display for Combination {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let terms: Vec<String> = self
            .weights
            .iter()
            .zip(PARTS)
            .filter(|(&w, _)| w > 0.0)
            .map(|(&w, n)| {
                if w == 1.0 {
                    n.to_string()
                } else {
                    format!("{w}{n}")
                }
            })
            .collect();
        f.write_str(&terms.join("+"))
    }
}

/// The median of the off-diagonal entries (`i < j`; the mean of the middle two for an even
/// count), the scale a part is divided by; `None` for fewer than two items or when the median
/// is not positive and finite (a part that does not tell the items apart).
pub fn typical(d: &DistanceMatrix) -> Option<f64> {
    let n = d.n();
    let mut v: Vec<f64> = (0..n)
        .flat_map(|i| (i + 1..n).map(move |j| (i, j)))
        .map(|(i, j)| d.get(i, j))
        .collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len();
    let median = if m % 2 == 1 {
        v[m / 2]
    } else {
        0.5 * (v[m / 2 - 1] + v[m / 2])
    };
    (median > 0.0 && median.is_finite()).then_some(median)
}

/// Why parts cannot be combined.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CombineError {
    /// No part has a positive weight.
    #[error("a combination needs a part with a positive weight")]
    NoWeight,
    /// A weight is negative or not finite.
    #[error("part {0}: weight {1} is not a finite nonnegative number")]
    BadWeight(usize, f64),
    /// The parts are matrices of different items (or the same items in another order).
    #[error("part {0} is a matrix of other items than part 0")]
    OtherItems(usize),
    /// A weighted part has no typical distance (see [`typical`]).
    #[error("part {0} does not tell the items apart (its median distance is not positive)")]
    Flat(usize),
}

/// `Σ_k w_k d_k / typical(d_k)` over the parts with a positive weight (labels of the first).
pub fn combine(parts: &[(&DistanceMatrix, f64)]) -> Result<DistanceMatrix, CombineError> {
    let first = parts.first().ok_or(CombineError::NoWeight)?.0;
    let mut values = vec![0.0; first.values.len()];
    let mut any = false;
    for (k, &(d, w)) in parts.iter().enumerate() {
        if !(w >= 0.0 && w.is_finite()) {
            return Err(CombineError::BadWeight(k, w));
        }
        if d.labels != first.labels {
            return Err(CombineError::OtherItems(k));
        }
        if w == 0.0 {
            continue;
        }
        let s = typical(d).ok_or(CombineError::Flat(k))?;
        for (out, x) in values.iter_mut().zip(&d.values) {
            *out += w * x / s;
        }
        any = true;
    }
    if !any {
        return Err(CombineError::NoWeight);
    }
    Ok(DistanceMatrix {
        labels: first.labels.clone(),
        values,
    })
}

/// A curve part's points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartCurve {
    /// x values.
    pub x: Vec<f64>,
    /// CDF values.
    #[serde(rename = "F")]
    pub f: Vec<f64>,
}

/// What one mesh's record carries so that a collection of records can be compared by any
/// combination: the curve parts other than the record's own curve, ShapeDNA, D2 and the
/// heat-signature distribution.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Parts {
    /// The combination the records were ingested for (`collection.descriptor`), what
    /// `wdd matrix` combines by default.
    pub descriptor: String,
    /// The curve parts ([`PARTS`] names) the combination weighs, other than the record's own
    /// curve.
    #[serde(default)]
    pub curves: BTreeMap<String, PartCurve>,
    /// ShapeDNA: `lambda_i * area` of the non-zero eigenvalues, ascending.
    pub dna: Vec<f64>,
    /// D2: the histogram of [`crate::baselines::d2`] with its default parameters.
    pub d2: Vec<f64>,
    /// The heat-signature distribution ([`crate::baselines::heat_signatures`], default
    /// parameters); empty in records written before it was a part.
    #[serde(default)]
    pub hks: Vec<f64>,
}

/// One collection member for [`part_matrices`]: its label, its own curve and the curve's
/// setting, and its parts.
#[derive(Clone, Copy)]
pub struct Member<'a> {
    /// Row label.
    pub label: &'a str,
    /// The record's own curve.
    pub curve: &'a Curve,
    /// Its filter and axis (`None` when the record does not say: its curve is then no part).
    pub setting: Option<(FilterKind, Axis)>,
    /// Its parts.
    pub parts: &'a Parts,
}

/// Why part matrices cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PartError {
    /// A member lacks a part the combination weighs.
    #[error("{label} has no {part} part (ingest it with collection.descriptor naming {part})")]
    Missing {
        /// The member.
        label: String,
        /// The part.
        part: &'static str,
    },
}

/// The matrices of the parts `c` weighs (in the order of [`PARTS`]; an unweighted part's
/// matrix is zeros): curves by their part's distance (Fréchet with ground metric `g`, or
/// Wasserstein-1), ShapeDNA by its log spectrum over the common length, D2 by L1, the heat
/// signatures by [`hks_matrix`].
pub fn part_matrices(
    members: &[Member<'_>],
    c: &Combination,
    g: GroundMetric,
) -> Result<[DistanceMatrix; N_PARTS], PartError> {
    let labels: Vec<String> = members.iter().map(|m| m.label.to_string()).collect();
    let n = labels.len();
    let zeros = DistanceMatrix {
        labels: labels.clone(),
        values: vec![0.0; n * n],
    };
    let mut out: [DistanceMatrix; N_PARTS] = std::array::from_fn(|_| zeros.clone());
    for k in (0..PARTS.len()).filter(|&k| c.weights[k] > 0.0) {
        let missing = |m: &Member<'_>| PartError::Missing {
            label: m.label.to_string(),
            part: PARTS[k],
        };
        out[k] = if k < CURVE_PARTS.len() {
            let (filter, axis, distance) = CURVE_PARTS[k];
            let curves: Vec<Curve> = members
                .iter()
                .map(|m| {
                    if m.setting == Some((filter, axis)) {
                        return Ok(m.curve.clone());
                    }
                    let p = m.parts.curves.get(PARTS[k]).ok_or_else(|| missing(m))?;
                    Ok(Curve::from_points(
                        p.x.clone(),
                        p.f.clone(),
                        axis,
                        m.curve.mode.clone(),
                    ))
                })
                .collect::<Result<_, PartError>>()?;
            crate::retrieval::matrix(labels.clone(), &curves, distance, g)
        } else {
            let vectors: Vec<&[f64]> = members
                .iter()
                .map(|m| {
                    let v = match k {
                        DNA => &m.parts.dna,
                        D2 => &m.parts.d2,
                        _ => &m.parts.hks,
                    };
                    if v.is_empty() {
                        Err(missing(m))
                    } else {
                        Ok(v.as_slice())
                    }
                })
                .collect::<Result<_, PartError>>()?;
            match k {
                DNA => dna_matrix(&labels, &vectors),
                D2 => d2_matrix(&labels, &vectors),
                _ => hks_matrix(&labels, &vectors),
            }
        };
    }
    Ok(out)
}

/// The ShapeDNA part: distances of the log spectra
/// ([`crate::baselines::log_spectrum_distance`]) over the sequences' common length.
pub fn dna_matrix(labels: &[String], dna: &[&[f64]]) -> DistanceMatrix {
    spectra_matrix(labels, dna, crate::baselines::log_spectrum_distance)
}

/// ShapeDNA as its authors compare it, the baseline beside the part: Euclidean distances over
/// the sequences' common length.
pub fn dna_euclidean_matrix(labels: &[String], dna: &[&[f64]]) -> DistanceMatrix {
    spectra_matrix(labels, dna, crate::baselines::euclidean)
}

/// The matrix of `d` over the sequences' common length.
fn spectra_matrix(
    labels: &[String],
    dna: &[&[f64]],
    d: fn(&[f64], &[f64]) -> f64,
) -> DistanceMatrix {
    let len = dna.iter().map(|v| v.len()).min().unwrap_or(0);
    pairwise(labels, |i, j| d(&dna[i][..len], &dna[j][..len]))
}

/// The D2 part: L1 distances between the histograms.
pub fn d2_matrix(labels: &[String], d2: &[&[f64]]) -> DistanceMatrix {
    pairwise(labels, |i, j| crate::baselines::l1(d2[i], d2[j]))
}

/// The heat-signature part: [`crate::baselines::quantile_l1`] between the quantile vectors
/// (default parameters), the sum over times of Wasserstein-1 distances.
pub fn hks_matrix(labels: &[String], hks: &[&[f64]]) -> DistanceMatrix {
    let q = crate::baselines::HksParams::default().quantiles;
    pairwise(labels, |i, j| {
        crate::baselines::quantile_l1(hks[i], hks[j], q)
    })
}

/// The symmetric matrix of a symmetric `d(i, j)` (computed for `i < j`), row by row in
/// parallel, zero diagonal.
fn pairwise(labels: &[String], d: impl Fn(usize, usize) -> f64 + Sync) -> DistanceMatrix {
    let n = labels.len();
    let values: Vec<f64> = (0..n)
        .into_par_iter()
        .flat_map_iter(|i| (0..n).map(move |j| (i, j)))
        .map(|(i, j)| match i.cmp(&j) {
            std::cmp::Ordering::Equal => 0.0,
            std::cmp::Ordering::Less => d(i, j),
            std::cmp::Ordering::Greater => d(j, i),
        })
        .collect();
    DistanceMatrix {
        labels: labels.to_vec(),
        values,
    }
}

/// Why a collection of records cannot be compared by a combination.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordsError {
    /// A record lacks a part.
    #[error(transparent)]
    Part(#[from] PartError),
    /// The parts do not combine.
    #[error(transparent)]
    Combine(#[from] CombineError),
}

/// The combined matrix of ingest records (`wdd matrix`'s default when records carry parts):
/// each record's own curve stands for the curve part of its setting, the rest come from its
/// [`Parts`]; curves by Fréchet with the default ground metric.
pub fn of_records(
    records: &[crate::record::LabelledCurve],
    c: &Combination,
) -> Result<DistanceMatrix, RecordsError> {
    let empty = Parts::default();
    let members: Vec<Member<'_>> = records
        .iter()
        .map(|r| Member {
            label: &r.path,
            curve: &r.curve,
            setting: r
                .filter
                .as_deref()
                .and_then(|f| f.parse::<FilterKind>().ok())
                .map(|f| (f, r.curve.axis)),
            parts: r.parts.as_ref().unwrap_or(&empty),
        })
        .collect();
    let parts = part_matrices(&members, c, GroundMetric::default())?;
    Ok(c.apply(std::array::from_fn(|k| &parts[k]))?)
}

/// The combination records were ingested for, when every record carries parts of the same
/// one (what `wdd matrix` and `wdd.matrix` compare by when no distance is asked for).
pub fn records_combination(records: &[crate::record::LabelledCurve]) -> Option<Combination> {
    let first = records.first()?.parts.as_ref()?.descriptor.as_str();
    records
        .iter()
        .all(|r| r.parts.as_ref().is_some_and(|p| p.descriptor == first))
        .then(|| Combination::parse(first).ok())
        .flatten()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The Euclidean distances of random points in `dim` dimensions: a metric.
    fn metric(n: usize, dim: usize, seed: u64) -> DistanceMatrix {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let p: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..dim).map(|_| rng.gen_range(-1.0..1.0)).collect())
            .collect();
        let mut values = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                values[i * n + j] = crate::baselines::euclidean(&p[i], &p[j]);
            }
        }
        DistanceMatrix {
            labels: (0..n).map(|i| format!("s{i}")).collect(),
            values,
        }
    }

    #[test]
    fn a_combination_is_a_metric_and_ignores_each_parts_scale() {
        let (a, b) = (metric(30, 3, 1), metric(30, 8, 2));
        let d = combine(&[(&a, 1.0), (&b, 0.5)]).unwrap();
        let n = d.n();
        for i in 0..n {
            assert_eq!(d.get(i, i), 0.0);
            for j in 0..n {
                assert_eq!(d.get(i, j), d.get(j, i));
                assert!(i == j || d.get(i, j) > 0.0);
                for k in 0..n {
                    assert!(d.get(i, k) <= d.get(i, j) + d.get(j, k) + 1e-12);
                }
            }
        }
        // Any part in any unit: the same combination.
        let scaled = DistanceMatrix {
            labels: b.labels.clone(),
            values: b.values.iter().map(|x| 1e6 * x).collect(),
        };
        let d2 = combine(&[(&a, 1.0), (&scaled, 0.5)]).unwrap();
        for (x, y) in d.values.iter().zip(&d2.values) {
            assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0));
        }
        // One weighted part: that part over its median.
        let only = combine(&[(&a, 2.0), (&b, 0.0)]).unwrap();
        let s = typical(&a).unwrap();
        for (x, y) in only.values.iter().zip(&a.values) {
            assert!((x - 2.0 * y / s).abs() < 1e-12);
        }
    }

    #[test]
    fn typical_is_the_median_off_the_diagonal() {
        let d = DistanceMatrix {
            labels: vec!["a".into(), "b".into(), "c".into()],
            values: vec![0.0, 1.0, 5.0, 1.0, 0.0, 2.0, 5.0, 2.0, 0.0],
        };
        assert_eq!(typical(&d), Some(2.0));
        let four = metric(4, 2, 3);
        let mut v: Vec<f64> = vec![
            four.get(0, 1),
            four.get(0, 2),
            four.get(0, 3),
            four.get(1, 2),
            four.get(1, 3),
            four.get(2, 3),
        ];
        v.sort_by(f64::total_cmp);
        assert_eq!(typical(&four), Some(0.5 * (v[2] + v[3])));
        let one = DistanceMatrix {
            labels: vec!["a".into()],
            values: vec![0.0],
        };
        assert_eq!(typical(&one), None);
    }

    /// A record's own curve stands for its setting's part; other parts come from the record;
    /// a missing part is named.
    #[test]
    fn part_matrices_take_the_own_curve_and_name_what_is_missing() {
        let c = |f0: f64| Curve::from_points(vec![0.0, 1.0], vec![f0, 1.0], Axis::Unit, "exact");
        let own = [c(0.0), c(0.5), c(0.25)];
        let parts: Vec<Parts> = (0..3)
            .map(|i| Parts {
                descriptor: "heat+wave+0.25d2".into(),
                curves: [
                    (
                        "wave".to_string(),
                        PartCurve {
                            x: vec![-1.0, 1.0],
                            f: vec![0.1 * i as f64, 1.0],
                        },
                    ),
                    (
                        // Uniform laws on [0.1 i, 2 + 0.1 i] (the mean axis).
                        "wavew".to_string(),
                        PartCurve {
                            x: vec![0.1 * i as f64, 2.0 + 0.1 * i as f64],
                            f: vec![0.0, 1.0],
                        },
                    ),
                ]
                .into(),
                dna: vec![1.0, 2.0 + i as f64],
                d2: vec![0.5, 0.5 - 0.1 * i as f64],
                hks: vec![0.0, 0.3 * i as f64],
            })
            .collect();
        let labels = ["a", "b", "c"];
        let members: Vec<Member<'_>> = (0..3)
            .map(|i| Member {
                label: labels[i],
                curve: &own[i],
                setting: Some((FilterKind::Heat, Axis::Unit)),
                parts: &parts[i],
            })
            .collect();
        let all = Combination::parse("heat+wave+wavew+dna+d2+hks").unwrap();
        let m = part_matrices(&members, &all, GroundMetric::default()).unwrap();
        // heat: the own curves (F0 0, 0.5, 0.25); Fréchet on equal x is the largest F gap.
        assert_eq!((m[0].get(0, 1), m[0].get(0, 2)), (0.5, 0.25));
        assert!((m[1].get(0, 2) - 0.2).abs() < 1e-12, "wave from the parts");
        // wavew: by Wasserstein-1, the shift of the uniform laws.
        assert!(
            (m[3].get(0, 2) - 0.2).abs() < 1e-12,
            "wavew by Wasserstein-1"
        );
        // dna: [1, 2] against [1, 4] on the log scale, ln 2 (the Euclidean distance is 2).
        assert!(
            (m[DNA].get(0, 2) - 2f64.ln()).abs() < 1e-12,
            "dna by its log spectrum"
        );
        assert!((m[D2].get(0, 1) - 0.1).abs() < 1e-12);
        // hks: quantiles [0, 0] against [0, 0.6], over the default 32 quantiles per time.
        assert!((m[HKS].get(0, 2) - 0.6 / 32.0).abs() < 1e-12);
        // Records of another setting: their curve is no part, and heat is missing.
        let other: Vec<Member<'_>> = members
            .iter()
            .map(|m| Member {
                setting: Some((FilterKind::Commute, Axis::Unit)),
                ..*m
            })
            .collect();
        assert_eq!(
            part_matrices(&other, &all, GroundMetric::default()).unwrap_err(),
            PartError::Missing {
                label: "a".into(),
                part: "heat"
            }
        );
        // Without the heat part, they combine.
        let no_heat = Combination::parse("wave+d2").unwrap();
        assert!(part_matrices(&other, &no_heat, GroundMetric::default()).is_ok());
    }

    #[test]
    fn combinations_parse_and_print_back() {
        for s in [
            "heat+wave+0.25d2",
            "heat+0.5dna+0.5d2",
            "wave+d2",
            "0.25dna+heat",
            "heat+dna+hks",
            "0.5hks+d2",
        ] {
            let c = Combination::parse(s).unwrap();
            assert_eq!(Combination::parse(&c.to_string()).unwrap(), c, "{s}");
        }
        assert_eq!(Combination::PICKED.to_string(), "heatw+wavew+dna");
        assert_eq!(
            Combination::parse("0.25dna+heat").unwrap().weights,
            [1.0, 0.0, 0.0, 0.0, 0.25, 0.0, 0.0]
        );
        assert_eq!(
            Combination::parse("wavew+0.5hks").unwrap().weights,
            [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.5]
        );
        for bad in ["", "heat+heat", "cats", "-1d2", "0d2", "x1heat", "heat+"] {
            assert!(Combination::parse(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn bad_combinations_are_refused() {
        let (a, b) = (metric(5, 2, 4), metric(5, 2, 5));
        assert_eq!(combine(&[]).unwrap_err(), CombineError::NoWeight);
        assert_eq!(
            combine(&[(&a, 0.0), (&b, 0.0)]).unwrap_err(),
            CombineError::NoWeight
        );
        assert_eq!(
            combine(&[(&a, 1.0), (&b, -1.0)]).unwrap_err(),
            CombineError::BadWeight(1, -1.0)
        );
        let mut other = b.clone();
        other.labels.swap(0, 1);
        assert_eq!(
            combine(&[(&a, 1.0), (&other, 1.0)]).unwrap_err(),
            CombineError::OtherItems(1)
        );
        let flat = DistanceMatrix {
            labels: a.labels.clone(),
            values: vec![0.0; 25],
        };
        assert_eq!(
            combine(&[(&a, 1.0), (&flat, 1.0)]).unwrap_err(),
            CombineError::Flat(1)
        );
        // A flat part with no weight is harmless.
        assert!(combine(&[(&a, 1.0), (&flat, 0.0)]).is_ok());
    }
}
