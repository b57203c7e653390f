//! Nearest-curve benchmark: `cargo bench --bench knn [-- N ...]` (default 10000 100000).
//!
//! A collection of N realistic curves is generated from real ones: the curves of
//! `../shared/data/meshes` when present (ingested once into `target/knn-bench-cache`), else of a
//! built-in synthetic collection. Each generated curve is a mixture `(1 - t) F_a + t F_b` of
//! two curves of one class (t uniform in [0, 0.5]) whose increments are then perturbed by a
//! factor `exp(0.1 z)` and renormalised, so it is again a CDF, of that class. The index is
//! written (`knn::index::write`, 8 pivots, Fréchet) and mapped; 20 new curves of the same kind
//! are queried for their top 10, and 3 of them by brute force (every distance), whose answers
//! must be equal.

use std::time::Instant;
use wdd::cache::Cache;
use wdd::config::Config;
use wdd::curve::{DistanceKind, GroundMetric};
use wdd::knn::index::{self, Entry, Index, Meta};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-300), self.next());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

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

fn generate(base: &[(String, Vec<f64>, Vec<f64>)], n: usize, rng: &mut Rng) -> Curves {
    let mut by_class: std::collections::BTreeMap<&str, Vec<usize>> = Default::default();
    for (i, b) in base.iter().enumerate() {
        by_class.entry(&b.0).or_default().push(i);
    }
    let classes: Vec<&Vec<usize>> = by_class.values().collect();
    (0..n)
        .map(|i| {
            let members = classes[i % classes.len()];
            let a = &base[members[(rng.next() * members.len() as f64) as usize % members.len()]];
            let b = &base[members[(rng.next() * members.len() as f64) as usize % members.len()]];
            let t = 0.5 * rng.next();
            let mix: Vec<f64> =
                a.2.iter()
                    .zip(&b.2)
                    .map(|(p, q)| (1.0 - t) * p + t * q)
                    .collect();
            let mut f = Vec::with_capacity(mix.len());
            let mut acc = 0.0;
            let mut prev = 0.0;
            for v in &mix {
                acc += (v - prev).max(0.0) * (0.1 * rng.normal()).exp();
                prev = *v;
                f.push(acc);
            }
            let total = acc.max(1e-300);
            for v in &mut f {
                *v /= total;
            }
            (a.0.clone(), a.1.clone(), f)
        })
        .collect()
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
    println!(
        "machine: {} cores; base curves: {} ({} curves); top 10, Fréchet, 8 pivots; 20 queries, 3 checked by brute force",
        rayon::current_num_threads(),
        label,
        base.len()
    );
    println!("| curves | index build s | index MB | query median ms | query max ms | full evaluations (median) | abandoned (median) | brute force s (1 thread) | speed-up |");
    println!("|---|---|---|---|---|---|---|---|---|");
    let g = GroundMetric::default();
    for n in sizes {
        let mut rng = Rng(n as u64);
        let curves = generate(&base, n, &mut rng);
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
        let queries = generate(&base, 20, &mut Rng(n as u64 + 1));
        // Warm the map (as a query service would be).
        let _ = ix.search(
            (&queries[0].1, &queries[0].2),
            10,
            DistanceKind::Frechet,
            g,
            None,
        );
        let (mut times, mut evals, mut aband) = (Vec::new(), Vec::new(), Vec::new());
        let mut brute_s = Vec::new();
        for (qi, q) in queries.iter().enumerate() {
            let t = Instant::now();
            let s = ix
                .search((&q.1, &q.2), 10, DistanceKind::Frechet, g, None)
                .unwrap();
            times.push(t.elapsed().as_secs_f64() * 1e3);
            evals.push(s.stats.evaluated);
            aband.push(s.stats.abandoned);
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
            "| {n} | {build:.1} | {mb:.0} | {qmed:.2} | {qmax:.2} | {} | {} | {bmed:.2} | {:.0}x |",
            medu(evals),
            medu(aband),
            bmed * 1e3 / qmed
        );
    }
}
