//! Exact against sampled pairs on a 5,000-vertex mesh: the sampled empirical CDF of the raw
//! distances stays within the DKW bound `eps` at the exact curve's bin edges, and the extra
//! error of the sampled curve (its own min, max, mean and std) is measured.

use wdd::config::Config;
use wdd::curve::{self, Axis};
use wdd::embed;
use wdd::histogram::{self, dkw_pairs, HistogramParams, PairMode};
use wdd::mesh::synth;
use wdd::pipeline::{self, Timings};

#[test]
fn sampled_cdf_is_within_the_dkw_bound_of_the_exact_one() {
    let mesh = synth::jitter(&synth::torus(2.0, 0.8, 100, 50), 0.01, 5);
    assert_eq!(mesh.n_vertices(), 5000);
    let cfg = Config::default();
    let mut t = Timings::default();
    let (_, basis) = pipeline::spectrum(&mesh, &cfg, &mut t).unwrap();
    let emb = embed::embed(&basis, &cfg.embedding).unwrap();
    let exact = histogram::histogram(&emb, &HistogramParams::default()).unwrap();
    let f_exact = exact.cdf();
    let (eps, alpha) = (1e-3, 1e-3);
    let bins = exact.bins();
    let delta = (exact.stats.max - exact.stats.min) / bins as f64;
    let edges: Vec<f64> = (0..=bins)
        .map(|i| exact.stats.min + i as f64 * delta)
        .collect();
    let mut worst_raw = 0.0f64;
    for seed in 0..3 {
        let mut d = histogram::sample_distances(&emb, dkw_pairs(eps, alpha), seed);
        d.sort_by(f64::total_cmp);
        for (i, t) in edges.iter().enumerate() {
            let below = d.partition_point(|x| x <= t) as f64 / d.len() as f64;
            worst_raw = worst_raw.max((below - f_exact[i]).abs());
        }
    }
    assert!(
        worst_raw <= eps,
        "sup |F_n - F| = {worst_raw:e} > eps = {eps:e}"
    );
    // The sampled curve re-bins on the sample's own [min, max] and z-scores with its own
    // moments; measure what that adds.
    let sampled = histogram::histogram(
        &emb,
        &HistogramParams {
            pairs: PairMode::Sampled {
                eps,
                alpha,
                seed: 0,
            },
            ..Default::default()
        },
    )
    .unwrap();
    let ce = curve::curve(&exact, Axis::Zscore);
    let cs = curve::curve(&sampled, Axis::Zscore);
    let df =
        ce.f.iter()
            .zip(&cs.f)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
    let dx =
        ce.x.iter()
            .zip(&cs.x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
    let frechet = curve::distance(&ce, &cs, curve::DistanceKind::Frechet, Default::default());
    eprintln!(
        "raw ECDF sup error {worst_raw:.2e} (eps {eps:e}); sampled curve: max |dF| {df:.2e}, max |dx| {dx:.2e}, Fréchet {frechet:.2e}; sample range [{:.5}, {:.5}] vs exact [{:.5}, {:.5}]",
        sampled.stats.min, sampled.stats.max, exact.stats.min, exact.stats.max
    );
    assert_eq!(cs.mode, "sampled");
    // Measured (seed 0, the same on every CPU): dF 6.7e-4, dx 1.15e-2, Fréchet 1.15e-2. The
    // sample is deterministic, so these allow 3x that and no more.
    assert!(
        df < 2e-3 && dx < 3.5e-2 && frechet < 3.5e-2,
        "sampled curve far from exact: dF {df}, dx {dx}, Fréchet {frechet}"
    );
}
