//! Collection benchmark: `cargo bench --bench ingest [-- 10 100 1000] [-- shared]`.
//!
//! Cold ingestion (empty cache) then warm (same command again) of generated collections of
//! N jittered icospheres (642 vertices, distinct seeds, so distinct artifacts), and of
//! `../shared/data/meshes` when present. Each collection runs in its own process, so its peak
//! RSS (VmHWM) is its own: flat in N means the bounded channels bound the memory.
//!
//! Warm runs are then repeated, interleaved, with plain entries and with the same entries
//! re-keyed under a cache secret (`wdd cache rekey --from-plain`): the medians and their ratio
//! are what MAC verification costs a warm re-ingest.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;
use wdd::cache::Cache;
use wdd::config::Config;
use wdd::mesh::{synth, write};
use wdd::pipeline::{self, IngestOptions};

fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn one(spec: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let (label, input) = if spec == "shared" {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/meshes");
        ("shared meshes".to_string(), p)
    } else {
        let n: usize = spec.parse().unwrap();
        let dir = tmp.path().join("meshes");
        std::fs::create_dir_all(&dir).unwrap();
        let base = synth::icosphere(3);
        for i in 0..n {
            let m = synth::jitter(&base, 0.02, i as u64);
            write::save(&m, &dir.join(format!("m{i:05}.off"))).unwrap();
        }
        (
            format!("generated, {} vertices each", base.n_vertices()),
            dir,
        )
    };
    let cfg = Config::default();
    let plain_dir = tmp.path().join("cache");
    let cache = Cache::open(&plain_dir);
    let run = |cache: &Cache| {
        let (inputs, _) = wdd::inputs::list(&input).unwrap();
        let t = Instant::now();
        let s = pipeline::ingest(inputs, &cfg, cache, &IngestOptions::default(), |_| {});
        assert!(s.failed.is_empty(), "{:?}", s.failed);
        assert_eq!(s.cache_rejected, 0);
        (t.elapsed().as_secs_f64(), s.counts.inputs)
    };
    let (cold, n) = run(&cache);
    let (warm, _) = run(&cache);
    let peak = peak_rss_mib();
    // The same entries plain and under a secret, each in a fresh copy (equal file layout).
    let (plain_copy, keyed_dir) = (tmp.path().join("plain"), tmp.path().join("keyed"));
    copy_dir(&plain_dir, &plain_copy);
    copy_dir(&plain_dir, &keyed_dir);
    let plain = Cache::open(&plain_copy);
    let secret = wdd::cache::Secret::from_bytes(b"a benchmark cache secret").unwrap();
    wdd::cache::rekey(Cache::open(&keyed_dir).store(), &secret, None).unwrap();
    let keyed = Cache::open(&keyed_dir).with_secret(Some(secret));
    let (mut p, mut k) = (Vec::new(), Vec::new());
    for _ in 0..25 {
        p.push(run(&plain).0);
        k.push(run(&keyed).0);
    }
    let (p, k) = (median(p), median(k));
    println!(
        "| {label} | {n} | {cold:.2} | {warm:.4} | {:.0}x | {peak:.0} | {p:.4} | {k:.4} | {:.3} |",
        cold / warm,
        k / p
    );
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

fn main() {
    if let Ok(spec) = std::env::var("WDD_BENCH_ONE") {
        one(&spec);
        return;
    }
    let mut specs: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if specs.is_empty() {
        specs = vec!["10".into(), "100".into(), "1000".into()];
        let shared = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/meshes");
        if shared.join("classes.csv").exists() {
            specs.push("shared".into());
        }
    }
    println!(
        "| collection | meshes | cold s | warm s | cold / warm | peak MiB | warm s, plain (median of 25) | warm s, keyed | keyed / plain |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let exe = std::env::current_exe().unwrap();
    for s in specs {
        let st = Command::new(&exe)
            .env("WDD_BENCH_ONE", &s)
            .status()
            .unwrap();
        assert!(st.success());
    }
}
