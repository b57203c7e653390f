//! Degenerate input, reported where it matters. A result computed from such a mesh is still a
//! result, but one a matcher should not take at face value: the checks here name what is
//! unusual, every record carries them (`warnings`), the CLI prints them, and `--strict`
//! (`pipeline.strict`) turns them into failures for nightly jobs.

use crate::histogram::DistanceStats;
use serde::{Deserialize, Serialize};

/// Relative spread `(max - min) / max` below which the distances count as all equal.
pub const ZERO_SPREAD: f64 = 1e-9;

/// Something unusual about a mesh's result.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Warning {
    /// The mesh has fewer vertices than the eigenpairs asked for, so `k` was cut.
    KCut {
        /// `eigen.k`.
        asked: usize,
        /// Eigenpairs computed (the vertex count).
        used: usize,
    },
    /// Several connected components: one zero mode each, and no path on the surface between
    /// them, so distances across components reflect the embedding's offsets only.
    Components {
        /// Connected components.
        components: usize,
    },
    /// All pair distances are equal or nearly so: the curve is a single step.
    ZeroSpread {
        /// Smallest distance.
        min: f64,
        /// Largest distance.
        max: f64,
    },
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Warning::KCut { asked, used } => write!(
                f,
                "k cut from {asked} to {used}: the mesh has only {used} vertices"
            ),
            Warning::Components { components } => write!(
                f,
                "{components} connected components ({components} zero modes): distances \
                 across components are not surface distances"
            ),
            Warning::ZeroSpread { min, max } => write!(
                f,
                "the pair distances have (almost) no spread (min {min:e}, max {max:e}): the \
                 curve is a single step"
            ),
        }
    }
}

/// The warnings of a mesh of `n_vertices` vertices and `components` components, computed with
/// `k` eigenpairs asked for, whose pair distances have `stats` (unknown stats, NaN, are not
/// judged).
pub fn check(
    n_vertices: usize,
    components: usize,
    k: usize,
    stats: &DistanceStats,
) -> Vec<Warning> {
    let mut out = Vec::new();
    if n_vertices < k {
        out.push(Warning::KCut {
            asked: k,
            used: n_vertices,
        });
    }
    if components > 1 {
        out.push(Warning::Components { components });
    }
    if stats.max.is_finite() && stats.min.is_finite() {
        let spread = stats.max - stats.min;
        if spread <= ZERO_SPREAD * stats.max.abs() || stats.max == 0.0 {
            out.push(Warning::ZeroSpread {
                min: stats.min,
                max: stats.max,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(min: f64, max: f64) -> DistanceStats {
        DistanceStats {
            n_pairs: 10,
            min,
            max,
            mean: (min + max) / 2.0,
            std: (max - min) / 4.0,
        }
    }

    #[test]
    fn each_condition_warns_and_a_plain_mesh_does_not() {
        assert!(check(1000, 1, 100, &stats(0.1, 2.0)).is_empty());
        assert_eq!(
            check(3, 1, 100, &stats(0.1, 2.0)),
            [Warning::KCut {
                asked: 100,
                used: 3
            }]
        );
        assert_eq!(
            check(1000, 2, 100, &stats(0.1, 2.0)),
            [Warning::Components { components: 2 }]
        );
        assert!(matches!(
            check(1000, 1, 100, &stats(1.0, 1.0 + 1e-12))[..],
            [Warning::ZeroSpread { .. }]
        ));
        assert!(matches!(
            check(1000, 1, 100, &stats(0.0, 0.0))[..],
            [Warning::ZeroSpread { .. }]
        ));
        // Unknown stats (a curve read from a file) are not judged.
        assert!(check(1000, 1, 100, &DistanceStats::unknown()).is_empty());
    }

    #[test]
    fn warnings_read_back_from_json() {
        let w = vec![
            Warning::KCut {
                asked: 100,
                used: 3,
            },
            Warning::Components { components: 2 },
            Warning::ZeroSpread { min: 1.0, max: 1.0 },
        ];
        let text = serde_json::to_string(&w).unwrap();
        assert!(text.contains(r#""kind":"k_cut""#), "{text}");
        assert_eq!(serde_json::from_str::<Vec<Warning>>(&text).unwrap(), w);
    }
}
