//! Helpers of the tests that drive `wdd ingest` as a user would: a small generated
//! collection, runs with their records and summary, background runs, cache verification.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use wdd::mesh::{synth, write};

/// Runs `wdd ARGS` in a fresh working folder (so that the default `cache/` is its own).
pub fn wdd(args: &[&str]) -> Output {
    super::TestCommand::new(args).output()
}

/// A small labelled collection: (name, mesh).
pub fn collection(dir: &Path) -> PathBuf {
    let root = dir.join("meshes");
    std::fs::create_dir_all(root.join("sub")).unwrap();
    let shapes = [
        (
            "torus_a.off",
            synth::jitter(&synth::torus(2.0, 0.6, 36, 14), 0.01, 1),
        ),
        (
            "torus_b.off",
            synth::jitter(&synth::torus(2.0, 0.6, 40, 16), 0.01, 2),
        ),
        ("sub/tube_a.ply", synth::tube(4.0, 0.4, 40, 14, 0.0)),
        ("sub/tube_b.obj", synth::tube(4.0, 0.4, 40, 14, 1.2)),
        ("sphere.off", synth::icosphere(3)),
        ("sphere_copy.obj", synth::icosphere(3)),
    ];
    for (name, m) in &shapes {
        write::save(m, &root.join(name)).unwrap();
    }
    root
}

/// Starts `wdd ingest INPUT --cache CACHE [--out OUT]` in the background, output discarded.
pub fn spawn_ingest(input: &Path, cache: &Path, out: Option<&Path>) -> std::process::Child {
    let mut args = vec![
        "ingest",
        input.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
    ];
    if let Some(o) = out {
        args.extend(["--out", o.to_str().unwrap()]);
    }
    Command::new(env!("CARGO_BIN_EXE_wdd"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Asserts that `wdd cache verify` finds nothing corrupt (a cache never created is clean).
pub fn assert_verifies(cache: &Path, what: &str) {
    if !cache.exists() {
        return;
    }
    let v = wdd(&["cache", "verify", "--cache", cache.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&v.stdout);
    assert_eq!(v.status.code(), Some(0), "{what}: {text}");
    assert!(text.contains(" 0 corrupt removed"), "{what}: {text}");
}

pub struct Run {
    pub records: Vec<Value>,
    pub summary: Value,
    /// Exit code 0.
    pub ok: bool,
    /// The exit code.
    pub code: Option<i32>,
    pub stderr: String,
}

pub fn ingest(input: &Path, cache: &Path, out: &Path, extra: &[&str]) -> Run {
    ingest_env(input, cache, out, extra, &[])
}

/// [`ingest`] with environment variables set.
pub fn ingest_env(
    input: &Path,
    cache: &Path,
    out: &Path,
    extra: &[&str],
    env: &[(&str, &std::ffi::OsStr)],
) -> Run {
    let summary = out.with_extension("summary.json");
    let mut args = vec![
        "ingest",
        input.to_str().unwrap(),
        "--cache",
        cache.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--summary",
        summary.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let mut cmd = super::TestCommand::new(&args);
    for (k, v) in env {
        cmd = cmd.env(k, v);
    }
    let o = cmd.output();
    let text = std::fs::read_to_string(out).unwrap_or_default();
    Run {
        records: text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect(),
        summary: serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap(),
        ok: o.status.code() == Some(0),
        code: o.status.code(),
        stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
    }
}

pub fn count(s: &Value, stage: &str, what: &str) -> u64 {
    s["stages"][stage][what].as_u64().unwrap()
}

pub fn curves(r: &Run) -> Vec<(String, Value, Value)> {
    curves_of(&r.records)
}

/// (path, x, F) of every record, in order.
pub fn curves_of(records: &[Value]) -> Vec<(String, Value, Value)> {
    records
        .iter()
        .map(|v| {
            (
                v["path"].as_str().unwrap().to_string(),
                v["x"].clone(),
                v["F"].clone(),
            )
        })
        .collect()
}
