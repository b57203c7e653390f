//! Per-stage benchmark on generated meshes: `cargo bench --bench stages [-- SIZES...]`.
//!
//! Jittered icospheres (fixed seeds) go through every stage; each size runs in a child
//! process so that its peak RSS (VmHWM) is its own. Prints one Markdown table: seconds per
//! stage, peak memory, pairs per second and the histogram's effective GFLOP/s
//! (`N^2/2 * 2 * dim` flops per pass, two passes).

use std::process::Command;
use std::time::Instant;
use wdd::config::Config;
use wdd::mesh::synth;
use wdd::pipeline::{self, Timings};

fn peak_rss_mib() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|kb| kb.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// Runs one size in this process and prints one table row.
fn one(subdiv: u32, sampled: bool) {
    let t = Instant::now();
    let mesh = synth::jitter(&synth::icosphere(subdiv), 1e-3, 42);
    let gen = t.elapsed().as_secs_f64();
    let mut cfg = Config::default();
    if sampled {
        cfg.histogram.pairs = wdd::histogram::PairMode::Sampled {
            eps: 1e-3,
            alpha: 1e-3,
            seed: 0,
        };
    }
    let t = Instant::now();
    let c = pipeline::compute(&mesh, &cfg, Timings::default()).expect("pipeline");
    let total = t.elapsed().as_secs_f64();
    let n = c.n_vertices as f64;
    let dim = c.weights.len() as f64;
    let pairs = if sampled {
        c.curve.stats.n_pairs as f64
    } else {
        n * (n - 1.0) / 2.0
    };
    let tm = &c.timings;
    let gflops = if sampled {
        f64::NAN
    } else {
        2.0 * pairs * 2.0 * dim / tm.histogram / 1e9
    };
    println!(
        "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} | {:.2e} | {:.1} |",
        c.n_vertices,
        if sampled { "sampled" } else { "exact" },
        tm.operators,
        tm.eigen,
        tm.embedding,
        tm.histogram,
        total,
        peak_rss_mib(),
        pairs / tm.histogram,
        gflops
    );
    let _ = gen;
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    if let Ok(spec) = std::env::var("WDD_BENCH_ONE") {
        let (s, mode) = spec.split_once(':').unwrap();
        one(s.parse().unwrap(), mode == "sampled");
        return;
    }
    // Icosphere subdivisions: 5 -> 10k, 6 -> 41k, 7 -> 164k vertices.
    let runs: Vec<(u32, &str)> = if args.is_empty() {
        vec![(5, "exact"), (6, "exact"), (7, "exact"), (7, "sampled")]
    } else {
        args.iter()
            .map(|a| match a.split_once(':') {
                Some((s, m)) => (
                    s.parse().unwrap(),
                    if m == "sampled" { "sampled" } else { "exact" },
                ),
                None => (a.parse().unwrap(), "exact"),
            })
            .collect()
    };
    println!(
        "machine: {} cores, {}; k = 100, wave filter, f64",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        std::fs::read_to_string("/proc/cpuinfo")
            .ok()
            .and_then(
                |s| s.lines().find(|l| l.starts_with("model name")).map(|l| l
                    .split(':')
                    .nth(1)
                    .unwrap_or("")
                    .trim()
                    .to_string())
            )
            .unwrap_or_default()
    );
    println!("| vertices | pairs | operators s | eigen s | embed s | histogram s | total s | peak MiB | pairs/s | hist GFLOP/s |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    let exe = std::env::current_exe().unwrap();
    for (s, mode) in runs {
        let status = Command::new(&exe)
            .env("WDD_BENCH_ONE", format!("{s}:{mode}"))
            .status()
            .expect("spawn");
        assert!(status.success());
    }
}
