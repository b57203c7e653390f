//! `wdd ingest` end to end on a generated collection: warm reruns compute nothing, a filter
//! change reuses eigenbases, a `k` change reuses operators, OBJ and OFF copies share entries,
//! a corrupted eigenbasis is detected and recomputed identically, SIGKILL leaves a cache that
//! verifies, a bad mesh does not stop the batch, and two concurrent ingests agree.

mod common;

use common::runs::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

#[test]
fn warm_reruns_and_parameter_changes_reuse_what_they_can() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let cache = dir.path().join("cache");
    let cold = ingest(&input, &cache, &dir.path().join("cold.jsonl"), &[]);
    assert!(cold.ok);
    assert_eq!(cold.summary["counts"]["inputs"], 6);
    assert_eq!(cold.records.len(), 6);
    let names: Vec<_> = cold
        .records
        .iter()
        .map(|r| r["path"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "sphere.off",
            "sphere_copy.obj",
            "sub/tube_a.ply",
            "sub/tube_b.obj",
            "torus_a.off",
            "torus_b.off"
        ]
    );
    // The OBJ copy of the sphere shares every artifact with the OFF file.
    assert_eq!(cold.records[0]["key"], cold.records[1]["key"]);
    assert_eq!(count(&cold.summary, "eigen", "computed"), 5);
    assert_eq!(count(&cold.summary, "eigen", "reused"), 1);
    assert_eq!(
        count(&cold.summary, "mesh", "computed"),
        6,
        "both files are parsed once"
    );

    let warm = ingest(&input, &cache, &dir.path().join("warm.jsonl"), &[]);
    assert!(warm.ok);
    for stage in [
        "mesh",
        "operators",
        "eigen",
        "embedding",
        "histogram",
        "curve",
    ] {
        assert_eq!(
            count(&warm.summary, stage, "computed"),
            0,
            "{stage} recomputed on a warm run"
        );
        assert_eq!(count(&warm.summary, stage, "reused"), 6);
    }
    assert_eq!(curves(&warm), curves(&cold));

    // Another filter and its parameter: embeddings onwards are recomputed, eigenbases reused.
    let band = ingest(
        &input,
        &cache,
        &dir.path().join("band.jsonl"),
        &["--filter", "wave", "--band", "10:40"],
    );
    assert_eq!(count(&band.summary, "eigen", "computed"), 0);
    assert_eq!(count(&band.summary, "embedding", "computed"), 5);
    assert_eq!(count(&band.summary, "histogram", "computed"), 5);
    assert_ne!(curves(&band), curves(&cold));
    // k: eigenpairs recomputed, operators reused.
    let k = ingest(&input, &cache, &dir.path().join("k.jsonl"), &["--k", "60"]);
    assert_eq!(count(&k.summary, "operators", "computed"), 0);
    assert_eq!(count(&k.summary, "eigen", "computed"), 5);
    // A parameter of no stage (the tile size) changes no key.
    let cfg = dir.path().join("tile.toml");
    std::fs::write(&cfg, "[histogram]\ntile = 64\n").unwrap();
    let tile = ingest(
        &input,
        &cache,
        &dir.path().join("tile.jsonl"),
        &["--config", cfg.to_str().unwrap()],
    );
    assert_eq!(count(&tile.summary, "histogram", "computed"), 0);
}

fn entries(cache: &Path, stage: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for shard in std::fs::read_dir(cache.join(stage)).unwrap().flatten() {
        for f in std::fs::read_dir(shard.path()).unwrap().flatten() {
            out.push(f.path());
        }
    }
    out.sort();
    out
}

#[test]
fn a_flipped_byte_in_an_eigenbasis_is_detected_and_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let cache = dir.path().join("cache");
    let cold = ingest(&input, &cache, &dir.path().join("cold.jsonl"), &[]);
    // Flip one byte of every eigenbasis, and drop the later stages so they are needed.
    for e in entries(&cache, "eigen") {
        let mut b = std::fs::read(&e).unwrap();
        let at = b.len() / 2;
        b[at] ^= 0x40;
        std::fs::write(&e, b).unwrap();
    }
    for stage in ["embedding", "histogram", "curve"] {
        std::fs::remove_dir_all(cache.join(stage)).unwrap();
    }
    let again = ingest(&input, &cache, &dir.path().join("again.jsonl"), &[]);
    assert!(again.ok);
    assert_eq!(
        count(&again.summary, "eigen", "computed"),
        5,
        "corrupt eigenbases must be recomputed"
    );
    assert_eq!(curves(&again), curves(&cold));
    assert_verifies(&cache, "after the run");
}

#[test]
fn a_bad_mesh_fails_alone() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    std::fs::write(
        input.join("broken.off"),
        "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n",
    )
    .unwrap();
    std::fs::write(
        input.join("flat.off"),
        "OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n",
    )
    .unwrap();
    let cache = dir.path().join("cache");
    let run = ingest(&input, &cache, &dir.path().join("out.jsonl"), &[]);
    assert_eq!(run.code, Some(1), "a failed mesh must make the exit code 1");
    assert_eq!(run.records.len(), 8);
    let errors: Vec<_> = run
        .records
        .iter()
        .filter(|r| r["status"] == "error")
        .collect();
    assert_eq!(errors.len(), 2);
    assert_eq!(errors[0]["path"], "broken.off");
    assert_eq!(errors[0]["stage"], "mesh");
    assert!(errors[0]["error"].as_str().unwrap().contains("vertex 9"));
    assert_eq!(run.summary["failed"].as_array().unwrap().len(), 2);
    assert_eq!(run.summary["ok"], 6);
    // A manifest naming a missing file is handled the same way.
    let manifest = dir.path().join("list.csv");
    std::fs::write(
        &manifest,
        "path,class\nmeshes/torus_a.off,torus\nmeshes/nope.off,torus\n",
    )
    .unwrap();
    let run = ingest(&manifest, &cache, &dir.path().join("m.jsonl"), &[]);
    assert_eq!(run.code, Some(1));
    assert_eq!(run.records[0]["class"], "torus");
    assert_eq!(run.records[0]["status"], "ok");
    assert_eq!(run.records[1]["status"], "error");
    assert_eq!(run.records[1]["path"], "meshes/nope.off");
}

#[test]
fn sigkill_at_twenty_moments_leaves_a_cache_that_verifies_and_the_rerun_completes() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let clean = ingest(
        &input,
        &dir.path().join("clean-cache"),
        &dir.path().join("clean.jsonl"),
        &[],
    );
    let cache = dir.path().join("cache");
    // 20 trials at delays spread over a cold run (about 0.5 s here).
    for (trial, delay_ms) in (0..20u64).map(|t| 15 + t * 37).enumerate() {
        let mut child = spawn_ingest(&input, &cache, None);
        std::thread::sleep(std::time::Duration::from_millis(delay_ms));
        let _ = child.kill();
        let _ = child.wait();
        assert_verifies(&cache, &format!("SIGKILL trial {trial}"));
    }
    // SIGINT: a clean stop (exit 130 when it lands mid-run), then the same checks.
    std::fs::remove_dir_all(&cache).unwrap();
    let mut child = spawn_ingest(&input, &cache, None);
    std::thread::sleep(std::time::Duration::from_millis(150));
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
    let code = child.wait().unwrap().code();
    assert!(
        matches!(code, Some(130) | Some(0)),
        "SIGINT exit code {code:?}"
    );
    assert_verifies(&cache, "after the run");
    let rerun = ingest(&input, &cache, &dir.path().join("rerun.jsonl"), &[]);
    assert!(rerun.ok);
    assert_eq!(curves(&rerun), curves(&clean));
}

#[test]
fn two_concurrent_ingests_agree() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let cache = dir.path().join("cache");
    let spawn = |out: &Path| spawn_ingest(&input, &cache, Some(out));
    let (a, b) = (dir.path().join("a.jsonl"), dir.path().join("b.jsonl"));
    let (mut pa, mut pb) = (spawn(&a), spawn(&b));
    assert_eq!(
        (pa.wait().unwrap().code(), pb.wait().unwrap().code()),
        (Some(0), Some(0))
    );
    let read = |p: &Path| -> Vec<(String, Value, Value)> {
        std::fs::read_to_string(p)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str::<Value>(l).unwrap())
            .map(|v| {
                (
                    v["path"].as_str().unwrap().to_string(),
                    v["x"].clone(),
                    v["F"].clone(),
                )
            })
            .collect()
    };
    assert_eq!(read(&a), read(&b));
    assert_eq!(read(&a).len(), 6);
    assert_verifies(&cache, "after the run");
}

#[test]
fn an_unwritable_cache_is_reported_and_the_run_goes_on() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    // A regular file where each stage's folder should be: every write fails (also as root),
    // while the cache itself opens (a cache path that is a file is refused at once, exit 2).
    let cache = dir.path().join("blocked");
    std::fs::create_dir(&cache).unwrap();
    for stage in wdd::cache::STAGES {
        std::fs::write(cache.join(stage), "x").unwrap();
    }
    let run = ingest(&input, &cache, &dir.path().join("o.jsonl"), &[]);
    assert!(run.ok, "{}", run.stderr);
    assert!(
        run.stderr.contains("cannot write") && run.stderr.contains("continuing without caching"),
        "{}",
        run.stderr
    );
    assert!(run.summary["cache_write_failures"].as_u64().unwrap() > 0);
    assert_eq!(run.summary["ok"], 6);
    let clean = ingest(
        &input,
        &dir.path().join("cache"),
        &dir.path().join("c.jsonl"),
        &[],
    );
    assert_eq!(curves(&run), curves(&clean));
}

/// Spectrum workers run side by side; copies of one mesh in every format still compute its
/// eigenbasis once (the second worker waits for the first), and records keep input order.
#[test]
fn copies_in_flight_at_once_compute_one_eigenbasis_and_records_keep_order() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("copies");
    std::fs::create_dir_all(&root).unwrap();
    let m = wdd::mesh::synth::jitter(&wdd::mesh::synth::torus(2.0, 0.6, 60, 24), 0.01, 3);
    let names = ["a.off", "b.obj", "c.ply", "d.off", "e.obj", "f.ply"];
    for n in names {
        wdd::mesh::write::save(&m, &root.join(n)).unwrap();
    }
    let run = ingest(
        &root,
        &dir.path().join("cache"),
        &dir.path().join("o.jsonl"),
        &[],
    );
    assert!(run.ok, "{}", run.stderr);
    assert_eq!(
        count(&run.summary, "eigen", "computed"),
        1,
        "{}",
        run.summary
    );
    let paths: Vec<_> = curves(&run).into_iter().map(|(p, _, _)| p).collect();
    assert_eq!(paths, names);
    let first = &curves(&run)[0];
    assert!(curves(&run).iter().all(|c| c.2 == first.2));
}

/// Without a cache the default descriptor's parts (the curves on the mean axis, ShapeDNA, D2,
/// the heat signatures) take what the spectrum stage solved: one eigen solve per mesh, not
/// two or three, one all-pairs pass per filter (the heat curve on the unit and on the mean
/// axis are one histogram), and the records of a cached run.
#[test]
fn without_a_cache_each_eigenbasis_is_solved_once() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let cached = ingest(
        &input,
        &dir.path().join("cache"),
        &dir.path().join("c.jsonl"),
        &[],
    );
    assert!(cached.ok, "{}", cached.stderr);
    let out = dir.path().join("n.jsonl");
    let r = common::TestCommand::new([
        "ingest",
        common::arg(&input),
        "--no-cache",
        "--out",
        common::arg(&out),
        "-v",
    ])
    .run();
    // Each mesh's line lists the stages it computed, in order, a stage again each time it
    // was computed again.
    let lines: Vec<&str> = r.stderr.lines().filter(|l| l.contains(" ok ")).collect();
    assert_eq!(lines.len(), 6, "{}", r.stderr);
    for l in &lines {
        assert_eq!(l.matches("eigen").count(), 1, "{l}");
        assert_eq!(l.matches("histogram").count(), 2, "{l}");
        assert!(l.contains("parts"), "{l}");
    }
    let records: Vec<Value> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(curves_of(&records), curves(&cached));
    for (a, b) in records.iter().zip(&cached.records) {
        assert_eq!(a["parts"], b["parts"], "{}", a["path"]);
    }
    // Another combination over the same cache: its parts are new, the eigenbases cached, so
    // the heat signatures come from the cached basis and operators, not from the eigen stage:
    // the same values.
    let other = ingest(
        &input,
        &dir.path().join("cache"),
        &dir.path().join("o.jsonl"),
        &["--descriptor", "heat+hks"],
    );
    assert!(other.ok, "{}", other.stderr);
    assert_eq!(count(&other.summary, "eigen", "computed"), 0);
    assert!(count(&other.summary, "parts", "computed") > 0);
    for (a, b) in other.records.iter().zip(&cached.records) {
        let hks = a["parts"]["hks"].as_array().unwrap();
        assert_eq!(hks.len(), 6 * 32);
        assert_eq!(a["parts"]["hks"], b["parts"]["hks"], "{}", a["path"]);
    }
}
