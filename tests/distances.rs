//! Curve distances: zero on identical curves, symmetric, non-negative; Fréchet obeys the
//! triangle inequality and dominates Hausdorff (property tests on random monotone curves).

use proptest::prelude::*;
use wdd::curve::{distance, frechet, hausdorff, Axis, Curve, DistanceKind, GroundMetric};
use wdd::histogram::DistanceStats;

fn monotone(len: usize) -> impl Strategy<Value = Curve> {
    (
        proptest::collection::vec(0.001f64..1.0, len),
        proptest::collection::vec(0.0f64..1.0, len),
        -3.0f64..0.0,
    )
        .prop_map(move |(dx, df, x0)| {
            let mut x = Vec::with_capacity(len);
            let mut acc = x0;
            for s in dx {
                x.push(acc);
                acc += s;
            }
            let total: f64 = df.iter().sum::<f64>().max(1e-9);
            let mut f = Vec::with_capacity(len);
            let mut acc = 0.0;
            for s in df {
                acc += s / total;
                f.push(acc.min(1.0));
            }
            *f.last_mut().unwrap() = 1.0;
            Curve {
                x,
                f,
                axis: Axis::Zscore,
                mode: "exact".into(),
                stats: DistanceStats {
                    n_pairs: 0,
                    min: 0.0,
                    max: 0.0,
                    mean: 0.0,
                    std: 0.0,
                },
                sample: None,
            }
        })
}

fn pts(c: &Curve) -> Vec<(f64, f64)> {
    c.x.iter().copied().zip(c.f.iter().copied()).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn metric_axioms(a in monotone(30), b in monotone(30), c in monotone(30)) {
        let g = GroundMetric::default();
        for kind in DistanceKind::ALL {
            let dab = distance(&a, &b, kind, g);
            prop_assert!(dab >= 0.0, "{kind:?} negative");
            prop_assert!((dab - distance(&b, &a, kind, g)).abs() <= 1e-12 * (1.0 + dab), "{kind:?} asymmetric");
            prop_assert!(distance(&a, &a, kind, g).abs() < 1e-12, "{kind:?} not zero on identical");
        }
        let (fa, fb, fc) = (pts(&a), pts(&b), pts(&c));
        let ab = frechet(&fa, &fb, g);
        prop_assert!(frechet(&fa, &fc, g) <= ab + frechet(&fb, &fc, g) + 1e-12);
        prop_assert!(ab + 1e-15 >= hausdorff(&fa, &fb, g));
    }

    #[test]
    fn frechet_triangle_with_unequal_lengths(a in monotone(12), b in monotone(31), c in monotone(7)) {
        let g = GroundMetric { wx: 0.3, wf: 2.0 };
        let (fa, fb, fc) = (pts(&a), pts(&b), pts(&c));
        prop_assert!(frechet(&fa, &fc, g) <= frechet(&fa, &fb, g) + frechet(&fb, &fc, g) + 1e-12);
        prop_assert!((frechet(&fa, &fb, g) - frechet(&fb, &fa, g)).abs() < 1e-12);
        prop_assert!(frechet(&fa, &fb, g) + 1e-15 >= hausdorff(&fa, &fb, g));
    }
}
