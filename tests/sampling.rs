//! Exact against sampled pairs on a 5,000-vertex mesh: the sampled empirical CDF of the raw
//! distances stays within the DKW bound `eps` at the exact curve's bin edges, and the extra
//! error of the sampled curve (its range from the sample and the probes, its own mean and
//! std) is measured; area pair weights (sampled and exact) against a change of vertex
//! density.

use wdd::config::Config;
use wdd::curve::{self, Axis};
use wdd::embed::{self, FilterKind};
use wdd::histogram::{self, dkw_pairs, HistogramParams, PairMode, PairWeights};
use wdd::mesh::synth;
use wdd::pipeline::{self, Timings};

#[test]
fn sampled_cdf_is_within_the_dkw_bound_of_the_exact_one() {
    let mesh = synth::jitter(&synth::torus(2.0, 0.8, 100, 50), 0.01, 5);
    assert_eq!(mesh.n_vertices(), 5000);
    // The heat filter, which the measured figures below are of (the wave filter's distances
    // have a wider tail: its sampled z-scored x is 1.1e-2 off at seed 0).
    let mut cfg = Config::default();
    cfg.embedding.filter = FilterKind::Heat;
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
    // The sampled curve bins on the sample's [min, max] widened by the probes and z-scores
    // with the sample's moments; measure what that adds.
    let sampled = histogram::histogram(
        &emb,
        &HistogramParams {
            pairs: PairMode::Sampled {
                eps,
                alpha,
                seed: 0,
                range: Default::default(),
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
    // The range is the sample's widened by the probes, which find this mesh's farthest pair
    // (the sample alone fell short of it: x was off by 1.15e-2 before they were used).
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-300);
    assert!(
        rel(sampled.stats.max, exact.stats.max) < 1e-12,
        "sampled max {} against exact {}",
        sampled.stats.max,
        exact.stats.max
    );
    // Measured (seed 0, the same on every CPU): dF 5.1e-4, dx 3.0e-3 (the sample's mean and
    // std), Fréchet 3.0e-3. The sample is deterministic, so these allow about 3x that.
    assert!(
        df < 2e-3 && dx < 1e-2 && frechet < 1e-2,
        "sampled curve far from exact: dF {df}, dx {dx}, Fréchet {frechet}"
    );
}

/// The torus of [`synth::torus`] with its rings moved along the axis: ring `i` at angle
/// `2 pi s + a sin(2 pi s)` for `s = i / nu`, so one side has `(1 + a) / (1 - a)` times the
/// vertex density of the other. The same surface, sampled unevenly.
fn warped_torus(nu: usize, nv: usize, a: f64) -> wdd::mesh::Mesh {
    use std::f64::consts::PI;
    let mut m = synth::torus(2.0, 0.8, nu, nv);
    for i in 0..nu {
        let s = i as f64 / nu as f64;
        let u = 2.0 * PI * s + a * (2.0 * PI * s).sin();
        for j in 0..nv {
            let w = 2.0 * PI * j as f64 / nv as f64;
            let rr = 2.0 + 0.8 * w.cos();
            m.vertices[i * nv + j] = [rr * u.cos(), rr * u.sin(), 0.8 * w.sin()];
        }
    }
    m
}

/// Area weights make the distance distribution a property of the surface, not of its
/// sampling: an evenly and an unevenly sampled torus (four times the vertex density on one
/// side) give area-weighted CDFs within a few `eps` of each other (`eps`: the DKW bound of
/// each draw), while their vertex-weighted CDFs differ many times more; and the curves follow.
#[test]
fn area_weighted_curves_do_not_depend_on_the_sampling_density() {
    // The heat filter, which the measured figures below are of.
    let mut cfg = Config::default();
    cfg.embedding.filter = FilterKind::Heat;
    let (eps, alpha) = (1e-3, 1e-3);
    let params = |weights| HistogramParams {
        pairs: PairMode::Sampled {
            eps,
            alpha,
            seed: 0,
            range: Default::default(),
        },
        weights,
        ..Default::default()
    };
    // Per mesh: the sorted distances of both draws, and both curves.
    let draws = |mesh: &wdd::mesh::Mesh| {
        let mut t = Timings::default();
        let (ops, basis) = pipeline::spectrum(mesh, &cfg, &mut t).unwrap();
        let emb = embed::embed(&basis, &cfg.embedding).unwrap();
        let count = dkw_pairs(eps, alpha);
        let mut vertex = histogram::sample_distances(&emb, count, 0);
        let mut area = histogram::sample_weighted_distances(&emb, &ops.mass, count, 0).unwrap();
        vertex.sort_by(f64::total_cmp);
        area.sort_by(f64::total_cmp);
        let curve = |w| {
            let h = histogram::histogram_with_mass(&emb, &ops.mass, &params(w)).unwrap();
            curve::curve(&h, Axis::Unit)
        };
        (
            [vertex, area],
            [curve(PairWeights::Vertex), curve(PairWeights::Area)],
        )
    };
    let (even, even_curves) = draws(&synth::torus(2.0, 0.8, 120, 40));
    let (uneven, uneven_curves) = draws(&warped_torus(120, 40, 0.6));
    let sup = |a: &[f64], b: &[f64]| {
        let top = a[a.len() - 1].max(b[b.len() - 1]);
        (0..=1000)
            .map(|i| {
                let t = top * i as f64 / 1000.0;
                let f = |d: &[f64]| d.partition_point(|x| *x <= t) as f64 / d.len() as f64;
                (f(a) - f(b)).abs()
            })
            .fold(0.0, f64::max)
    };
    let [vertex, area] = [0, 1].map(|w| sup(&even[w], &uneven[w]));
    let [cv, ca] = [0, 1].map(|w| {
        curve::distance(
            &even_curves[w],
            &uneven_curves[w],
            curve::DistanceKind::Frechet,
            Default::default(),
        )
    });
    eprintln!(
        "even vs uneven torus: sup |F_even - F_uneven| vertex weights {vertex:.4}, area weights \
         {area:.4} (eps {eps}); curves (Fréchet): vertex {cv:.4}, area {ca:.4}"
    );
    // Measured (seed 0, the same on every CPU): CDFs 0.0008 against 0.0513; curves 0.0100
    // against 0.0295, the area curves' distance being that of the two meshes' farthest pairs
    // (each curve spans its own mesh's range).
    assert!(
        area <= 3.0 * eps && area < 0.1 * vertex,
        "CDFs: area weights {area}, vertex weights {vertex}"
    );
    assert!(
        ca < 0.5 * cv,
        "curves: area weights {ca}, vertex weights {cv}"
    );
}

/// Exact area weights on a real surface: on the unevenly sampled torus the weighted draws
/// are within their DKW bound of the exact area-weighted CDF at its bin edges; and the exact
/// area-weighted curves of the even and the uneven torus are closer than their exact
/// vertex-weighted curves, as the sampled ones are above.
#[test]
fn exact_area_weights_match_their_draws_and_remove_the_sampling() {
    let mut cfg = Config::default();
    cfg.embedding.filter = FilterKind::Heat;
    let exact = |weights| HistogramParams {
        weights,
        ..Default::default()
    };
    let run = |mesh: &wdd::mesh::Mesh| {
        let mut t = Timings::default();
        let (ops, basis) = pipeline::spectrum(mesh, &cfg, &mut t).unwrap();
        let emb = embed::embed(&basis, &cfg.embedding).unwrap();
        let h = |w| histogram::histogram_with_mass(&emb, &ops.mass, &exact(w)).unwrap();
        let (vertex, area) = (h(PairWeights::Vertex), h(PairWeights::Area));
        (emb, ops.mass.clone(), vertex, area)
    };
    let (emb, mass, uneven_vertex, uneven_area) = run(&warped_torus(120, 40, 0.6));
    let n = emb.n as u64;
    assert_eq!(uneven_area.stats.n_pairs, n * (n - 1) / 2);
    assert_eq!(
        (uneven_area.stats.min, uneven_area.stats.max),
        (uneven_vertex.stats.min, uneven_vertex.stats.max)
    );
    let (eps, alpha) = (1e-3, 1e-3);
    let bins = uneven_area.bins();
    let delta = (uneven_area.stats.max - uneven_area.stats.min) / bins as f64;
    let f = uneven_area.cdf();
    let mut d =
        histogram::sample_weighted_distances(&emb, &mass, dkw_pairs(eps, alpha), 0).unwrap();
    d.sort_by(f64::total_cmp);
    let worst = (0..bins)
        .map(|i| {
            let t = uneven_area.stats.min + i as f64 * delta;
            (d.partition_point(|x| *x <= t) as f64 / d.len() as f64 - f[i]).abs()
        })
        .fold(0.0, f64::max);
    assert!(worst <= eps, "sup |F_n - F_area| = {worst} > {eps}");
    let (_, _, even_vertex, even_area) = run(&synth::torus(2.0, 0.8, 120, 40));
    let gap = |a: &histogram::PairHistogram, b: &histogram::PairHistogram| {
        let (a, b) = (curve::curve(a, Axis::Mean), curve::curve(b, Axis::Mean));
        curve::distance(&a, &b, curve::DistanceKind::Wasserstein, Default::default())
    };
    let (cv, ca) = (
        gap(&even_vertex, &uneven_vertex),
        gap(&even_area, &uneven_area),
    );
    eprintln!("even vs uneven torus, exact pairs (W1, mean axis): vertex {cv:.4}, area {ca:.4}; draws {worst:.1e}");
    // Measured: 0.0002 against 0.0226 (W1 on the mean axis).
    assert!(ca < 0.1 * cv, "area weights {ca}, vertex weights {cv}");
}
