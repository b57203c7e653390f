//! Nearest-curve benchmark: `cargo bench --bench knn [-- N ...]` (default 10000 100000).
//!
//! First the cost of one Fréchet distance (scalar, and each SIMD build this processor runs),
//! then queries. A collection of N realistic curves is generated from real ones: the curves of
//! `../shared/data/meshes` when present (ingested once into `target/knn-bench-cache`), else of a
//! built-in synthetic collection, by `wdd::knn::synth` (mixtures of two curves of one class,
//! increments perturbed and renormalised; what `wdd synth-curves` writes). The index is
//! written (`knn::index::write`, 8 pivots, Fréchet) and mapped; 20 new curves of the same kind
//! are queried for their top 10, and 3 of them by brute force (every distance), whose answers
//! must be equal.

use std::time::Instant;
use wdd::cache::Cache;
use wdd::config::Config;
use wdd::curve::{DistanceKind, GroundMetric};
use wdd::knn::index::{self, Entry, Index, Meta};

/// Curves as (class, x, F).
type Curves = Vec<(String, Vec<f64>, Vec<f64>)>;

/// The base curves, with what they are.
fn base() -> (String, Curves) {
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let shared = root.join("../shared/data/meshes/classes.csv");
    let cfg = Config::default();
    let cache = Cache::open(root.join("target/knn-bench-cache"));
    let (inputs, label) = if shared.exists() {
        (
            wdd::inputs::list(&shared).unwrap().0,
            "the 57 shared meshes",
        )
    } else {
        let dir = root.join("target/knn-bench-meshes");
        std::fs::create_dir_all(&dir).unwrap();
        let mut list = String::from("path,class\n");
        for i in 0..4u64 {
            use wdd::mesh::{synth, write};
            for (class, m) in [
                (
                    "torus",
                    synth::jitter(&synth::torus(2.0, 0.5 + 0.05 * i as f64, 40, 16), 0.01, i),
                ),
                ("tube", synth::tube(4.0, 0.4, 40, 14, 0.3 * i as f64)),
                (
                    "sphere",
                    synth::jitter(&synth::icosphere(3), 0.01 + 0.005 * i as f64, i),
                ),
            ] {
                let name = format!("{class}{i}.off");
                write::save(&m, &dir.join(&name)).unwrap();
                list.push_str(&format!("{name},{class}\n"));
            }
        }
        std::fs::write(dir.join("classes.csv"), list).unwrap();
        (
            wdd::inputs::list(&dir.join("classes.csv")).unwrap().0,
            "12 synthetic meshes",
        )
    };
    let mut out = Vec::new();
    wdd::pipeline::ingest(inputs, &cfg, &cache, &Default::default(), |r| {
        if let (Some(x), Some(f)) = (&r.x, &r.f) {
            out.push((r.class.clone().unwrap_or_default(), x.clone(), f.clone()));
        }
    });
    (label.to_string(), out)
}

/// `n` curves made from `base` by `wdd::knn::synth` (what `wdd synth-curves` writes).
fn generate(base: &Curves, n: usize, seed: u64) -> Curves {
    let cols: Vec<(&str, wdd::curve::Columns<'_>)> = base
        .iter()
        .map(|(c, x, f)| (c.as_str(), (&x[..], &f[..])))
        .collect();
    wdd::knn::synth::generate(&cols, n, seed)
        .map(|s| (s.class, s.x, s.f))
        .collect()
}

/// Microseconds per Fréchet distance of 100-point curves on one thread: the scalar programme
/// and each build of the SIMD lanes this processor runs (forced), without a limit and under
/// the 1 % quantile of the distances (the band); then the all-pairs matrix on every core.
fn pair_costs(base: &Curves) {
    use wdd::curve::lanes::{self, Build};
    let curves = generate(base, 2000, 7);
    let cols: Vec<wdd::curve::Columns<'_>> =
        curves.iter().map(|(_, x, f)| (&x[..], &f[..])).collect();
    let g = GroundMetric::default();
    let (a, rest) = (cols[0], &cols[1..]);
    let mut all: Vec<f64> = lanes::frechet_many(a, rest, g, f64::INFINITY)
        .into_iter()
        .flatten()
        .collect();
    all.sort_by(f64::total_cmp);
    let q1 = all[all.len() / 100];
    let reps = 5;
    let time = |f: &dyn Fn() -> usize| {
        let t = Instant::now();
        let mut n = 0;
        for _ in 0..reps {
            n += f();
        }
        t.elapsed().as_secs_f64() * 1e6 / n as f64
    };
    println!(
        "| Fréchet, 100-point curves, 1 thread | µs a pair | µs a pair under the 1 % quantile |"
    );
    println!("|---|---|---|");
    let scalar = |limit: f64| {
        rest.iter()
            .filter(|&&b| {
                wdd::curve::distance_within(a, b, DistanceKind::Frechet, g, limit).is_some()
            })
            .count();
        rest.len()
    };
    println!(
        "| scalar programme | {:.2} | {:.2} |",
        time(&|| scalar(f64::INFINITY)),
        time(&|| scalar(q1))
    );
    for b in Build::ALL {
        if !b.available() {
            println!("| lanes, {} | not on this processor | |", b.name());
            continue;
        }
        let run = |limit: f64| lanes::frechet_many_with(b, a, rest, g, limit).len();
        println!(
            "| lanes, {} | {:.2} | {:.2} |",
            b.name(),
            time(&|| run(f64::INFINITY)),
            time(&|| run(q1))
        );
    }
    let as_curves: Vec<wdd::curve::Curve> = curves
        .iter()
        .map(|(_, x, f)| {
            wdd::curve::Curve::from_points(x.clone(), f.clone(), wdd::curve::Axis::Unit, "exact")
        })
        .collect();
    let labels: Vec<String> = (0..as_curves.len()).map(|i| i.to_string()).collect();
    let t = Instant::now();
    let d = wdd::retrieval::matrix(labels, &as_curves, DistanceKind::Frechet, g);
    let pairs = d.n() * (d.n() - 1) / 2;
    println!(
        "\nall-pairs matrix of {} curves ({pairs} pairs) on {} threads: {:.2} s, {:.2} µs a pair\n",
        d.n(),
        rayon::current_num_threads(),
        t.elapsed().as_secs_f64(),
        t.elapsed().as_secs_f64() * 1e6 / pairs as f64
    );
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .filter_map(|a| a.parse().ok())
        .collect();
    let sizes = if sizes.is_empty() {
        vec![10_000, 100_000]
    } else {
        sizes
    };
    let (label, base) = base();
    pair_costs(&base);
    println!(
        "machine: {} cores; base curves: {} ({} curves); top 10, Fréchet, 8 pivots; 20 queries, 3 checked by brute force",
        rayon::current_num_threads(),
        label,
        base.len()
    );
    println!("| curves | index build s | index MB | query median ms | query max ms | ruled out by sketches (median) | by the envelope on the curve (median) | distances started (median) | abandoned (median) | brute force s (1 thread, SIMD lanes) | speed-up |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let g = GroundMetric::default();
    for n in sizes {
        let curves = generate(&base, n, n as u64);
        let names: Vec<String> = (0..n).map(|i| format!("c{i}")).collect();
        let entries: Vec<Entry> = curves
            .iter()
            .zip(&names)
            .map(|((c, x, f), p)| Entry {
                path: p,
                class: Some(c),
                x,
                f,
            })
            .collect();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bench.wddx");
        let meta = Meta {
            distance: DistanceKind::Frechet,
            ground: g,
            axis: wdd::curve::Axis::Unit,
            params_hash: Config::default().params_hash(),
            params: None,
            version: wdd::VERSION.into(),
        };
        let t = Instant::now();
        index::write(&path, &entries, &meta, 8).unwrap();
        let build = t.elapsed().as_secs_f64();
        let mb = std::fs::metadata(&path).unwrap().len() as f64 / 1e6;
        drop(entries);
        let ix = Index::open(&path).unwrap();
        let queries = generate(&base, 20, n as u64 + 1);
        // Warm the map (as a query service would be).
        let _ = ix.search(
            (&queries[0].1, &queries[0].2),
            10,
            DistanceKind::Frechet,
            g,
            None,
        );
        let (mut times, mut evals, mut aband, mut env, mut sk) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut brute_s = Vec::new();
        for (qi, q) in queries.iter().enumerate() {
            let t = Instant::now();
            let s = ix
                .search((&q.1, &q.2), 10, DistanceKind::Frechet, g, None)
                .unwrap();
            times.push(t.elapsed().as_secs_f64() * 1e3);
            evals.push(s.stats.evaluated);
            aband.push(s.stats.abandoned);
            env.push(s.stats.envelope);
            sk.push(s.stats.sketched);
            if qi < 3 {
                let t = Instant::now();
                let all = wdd::knn::nearest_brute(
                    ix.curves(),
                    (&q.1, &q.2),
                    10,
                    DistanceKind::Frechet,
                    g,
                    None,
                );
                brute_s.push(t.elapsed().as_secs_f64());
                assert_eq!(
                    all, s.neighbours,
                    "the bounded search must be brute force's"
                );
            }
        }
        let med = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let medu = |mut v: Vec<usize>| {
            v.sort();
            v[v.len() / 2]
        };
        let qmax = times.iter().copied().fold(0.0, f64::max);
        let qmed = med(times);
        let bmed = med(brute_s);
        println!(
            "| {n} | {build:.1} | {mb:.0} | {qmed:.2} | {qmax:.2} | {} | {} | {} | {} | {bmed:.2} | {:.0}x |",
            medu(sk),
            medu(env),
            medu(evals),
            medu(aband),
            bmed * 1e3 / qmed
        );
    }
}
