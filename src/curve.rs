//! Stage 6: the distribution curve `wdd(M)` and the distances between curves (docs/spec.md §5–6).
//!
//! A [`Curve`] is the polyline of `I + 1` points `(x_i, F_i)`: `F_i` the fraction of pairs at
//! distance at most the `i`-th bin edge, `x_i` that edge z-scored (`(d - mean) / std`, the
//! paper) or scaled to `[0, 1]` (`i / I`). Curves are compared by the discrete Fréchet distance
//! between the polylines (Eiter & Mannila; `O(pq)` time, `O(min(p, q))` memory), the symmetric
//! Hausdorff distance between their point sets, or index-aligned distances on the `F` vectors.

use crate::histogram::{DistanceStats, PairHistogram, SampleBound};
use serde::{Deserialize, Serialize};

/// The curve's x-axis.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    /// Z-scored distances `(d - mean) / std` (the paper; `--preset paper`).
    Zscore,
    /// Distances scaled to `[0, 1]`: `x_i = i / I` (wdd's default, see docs/retrieval.md).
    #[default]
    Unit,
}

crate::config::named_enum!(Axis, "axis", { Zscore => "zscore", Unit => "unit" });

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

/// Builds the curve of a histogram. With zero spread (all distances equal), `x` is all zero.
pub fn curve(hist: &PairHistogram, axis: Axis) -> Curve {
    let bins = hist.bins();
    let s = &hist.stats;
    let delta = (s.max - s.min) / bins as f64;
    let x = (0..=bins)
        .map(|i| match axis {
            Axis::Unit => i as f64 / bins as f64,
            Axis::Zscore => {
                if s.std > 0.0 {
                    (s.min + i as f64 * delta - s.mean) / s.std
                } else {
                    0.0
                }
            }
        })
        .collect();
    Curve {
        x,
        f: hist.cdf(),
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

/// A distance between two curves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DistanceKind {
    /// Discrete Fréchet distance between the polylines.
    #[default]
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
}

// In the paper's table order.
crate::config::named_enum!(DistanceKind, "distance", {
    Frechet => "frechet",
    Cosine => "cosine",
    Correlation => "correlation",
    Hausdorff => "hausdorff",
    L1 => "l1",
    Linf => "linf",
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
    fn dist(&self, a: (f64, f64), b: (f64, f64)) -> f64 {
        (self.wx * (a.0 - b.0)).hypot(self.wf * (a.1 - b.1))
    }
}

/// Distance between two curves. Index-aligned distances need equal lengths (else NaN).
pub fn distance(a: &Curve, b: &Curve, kind: DistanceKind, ground: GroundMetric) -> f64 {
    let pa: Vec<(f64, f64)> = a.x.iter().copied().zip(a.f.iter().copied()).collect();
    let pb: Vec<(f64, f64)> = b.x.iter().copied().zip(b.f.iter().copied()).collect();
    match kind {
        DistanceKind::Frechet => frechet(&pa, &pb, ground),
        DistanceKind::Hausdorff => hausdorff(&pa, &pb, ground),
        DistanceKind::L1 => aligned(&a.f, &b.f, |x, y| {
            x.iter().zip(y).map(|(p, q)| (p - q).abs()).sum()
        }),
        DistanceKind::Linf => aligned(&a.f, &b.f, |x, y| {
            x.iter()
                .zip(y)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max)
        }),
        DistanceKind::Correlation => aligned(&a.f, &b.f, correlation_distance),
        DistanceKind::Cosine => aligned(&a.f, &b.f, cosine_distance),
    }
}

fn aligned(a: &[f64], b: &[f64], f: impl Fn(&[f64], &[f64]) -> f64) -> f64 {
    if a.len() != b.len() {
        return f64::NAN;
    }
    f(a, b)
}

/// Discrete Fréchet distance between polylines `p` and `q` (Eiter & Mannila 1994), one row
/// of the coupling table at a time along the shorter curve.
pub fn frechet(p: &[(f64, f64)], q: &[(f64, f64)], g: GroundMetric) -> f64 {
    let (long, short) = if p.len() >= q.len() { (p, q) } else { (q, p) };
    if short.is_empty() {
        return f64::NAN;
    }
    let mut row = vec![0.0f64; short.len()];
    for (i, &a) in long.iter().enumerate() {
        let mut diag = 0.0; // row[j-1] of the previous row
        for (j, &b) in short.iter().enumerate() {
            let d = g.dist(a, b);
            let up = row[j];
            row[j] = match (i, j) {
                (0, 0) => d,
                (0, _) => row[j - 1].max(d),
                (_, 0) => up.max(d),
                _ => up.min(diag).min(row[j - 1]).max(d),
            };
            diag = up;
        }
    }
    row[short.len() - 1]
}

/// Symmetric Hausdorff distance between the point sets `p` and `q`.
pub fn hausdorff(p: &[(f64, f64)], q: &[(f64, f64)], g: GroundMetric) -> f64 {
    let directed = |a: &[(f64, f64)], b: &[(f64, f64)]| {
        a.iter()
            .map(|&x| {
                b.iter()
                    .map(|&y| g.dist(x, y))
                    .fold(f64::INFINITY, f64::min)
            })
            .fold(0.0, f64::max)
    };
    directed(p, q).max(directed(q, p))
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

    #[test]
    fn aligned_distances() {
        let a = [0.0, 0.5, 1.0];
        let b = [0.0, 0.25, 1.0];
        assert!((correlation_distance(&a, &a)).abs() < 1e-15);
        assert!(cosine_distance(&a, &b) > 0.0);
        assert!((cosine_distance(&a, &[0.0, 1.0, 2.0])).abs() < 1e-15);
    }
}
