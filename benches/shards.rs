//! Sharded throughput: `cargo bench --bench shards [-- N_MESHES] [-- shared]`.
//!
//! Runs `wdd ingest --run bench --shard I/P` as P concurrent processes (P = 1, 2, 4; each with
//! `--threads max(1, cores / P)`) against a local folder cache and against an S3 bucket on a
//! loopback s3s-fs server, and prints one Markdown table: cold wall time and meshes per
//! second (empty cache), warm time on a "fresh node" (shared cache full, node-local copies
//! empty: what a new machine joining the run pays), and the object store's cost relative to
//! local files. The collection is N generated tori of 2,000-6,000 vertices (default 24), or
//! `../shared/data/meshes`.

#[path = "../tests/common/s3.rs"]
#[allow(dead_code)]
mod s3;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;
use wdd::mesh::{synth, write};

fn collection(dir: &Path, n: usize) -> PathBuf {
    let root = dir.join("meshes");
    std::fs::create_dir_all(&root).unwrap();
    for i in 0..n {
        let nu = 50 + (i * 37) % 50;
        let m = synth::jitter(&synth::torus(2.0, 0.6, nu, 40 + i % 20), 0.01, i as u64);
        write::save(&m, &root.join(format!("t{i:04}.off"))).unwrap();
    }
    root
}

/// Wall seconds of `procs` concurrent shard processes.
fn shards(
    server: &s3::S3Server,
    input: &Path,
    cache: &str,
    local: &Path,
    procs: u32,
    cores: usize,
) -> f64 {
    let threads = (cores / procs as usize).max(1).to_string();
    let t = Instant::now();
    let kids: Vec<_> = (0..procs)
        .map(|i| {
            Command::new(env!("CARGO_BIN_EXE_wdd"))
                .args(["--threads", &threads, "ingest"])
                .arg(input)
                .args(["--run", "bench", "--shard", &format!("{i}/{procs}")])
                .args(["--cache", cache, "--local-cache"])
                .arg(local.join(format!("node{i}")))
                .envs(server.env())
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::null())
                .spawn()
                .unwrap()
        })
        .collect();
    for mut k in kids {
        assert!(k.wait().unwrap().success(), "a shard failed");
    }
    t.elapsed().as_secs_f64()
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let tmp = tempfile::tempdir().unwrap();
    let (label, input) = match args.first().map(|s| s.as_str()) {
        Some("shared") => (
            "shared meshes".to_string(),
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/meshes"),
        ),
        other => {
            let n = other.map_or(24, |s| s.parse().expect("N_MESHES"));
            (format!("{n} generated tori"), collection(tmp.path(), n))
        }
    };
    let n = wdd::inputs::list(&input).unwrap().0.len();
    let cores = std::thread::available_parallelism().map_or(2, |c| c.get());
    let server = s3::S3Server::start(&["bench"]);
    println!(
        "{label}: {n} meshes, {cores} cores; each shard process gets max(1, cores / shards) threads\n"
    );
    println!("| store | shards | cold s | cold meshes/s | fresh-node warm s | warm meshes/s | cold vs local files |");
    println!("|---|---|---|---|---|---|---|");
    let mut local_cold = std::collections::HashMap::new();
    for store in ["local folder", "S3 (loopback s3s-fs)"] {
        for procs in [1u32, 2, 4] {
            let case = tmp.path().join(format!("{}-{procs}", store.len()));
            let cache = if store.starts_with("local") {
                case.join("cache").display().to_string()
            } else {
                format!("s3://bench/p{procs}")
            };
            let cold = shards(&server, &input, &cache, &case.join("cold"), procs, cores);
            let warm = shards(&server, &input, &cache, &case.join("warm"), procs, cores);
            let ratio = match local_cold.get(&procs) {
                None => {
                    local_cold.insert(procs, cold);
                    "1.00x".to_string()
                }
                Some(l) => format!("{:.2}x", cold / l),
            };
            println!(
                "| {store} | {procs} | {cold:.2} | {:.2} | {warm:.2} | {:.0} | {ratio} |",
                n as f64 / cold,
                n as f64 / warm,
            );
        }
    }
}
