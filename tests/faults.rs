//! Faults around the cache, driven through the binary: a full disk (a tiny tmpfs), a read-only
//! cache (a read-only bind mount, which binds root too), entries of another schema version,
//! and a memory budget too small for a mesh. In every case the run finishes the collection,
//! reports what failed and why, and leaves a cache that verifies.
//!
//! The real full disk and read-only mount need `mount` (root or CAP_SYS_ADMIN): those two
//! tests are `#[ignore]`d and CI runs them as root (`cargo test --release --test faults --
//! --ignored`); asked for where mount is refused, they fail. The same two faults also run
//! everywhere through the library with an injected store that fails its writes the same way.

mod common;

use common::runs::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use wdd::cache::{entry, Key};

/// A mount that is undone when dropped.
struct Mount(PathBuf);

impl Mount {
    fn new(args: &[&str], at: &Path) -> Mount {
        std::fs::create_dir_all(at).unwrap();
        let ok = Command::new("mount")
            .args(args)
            .arg(at)
            .output()
            .is_ok_and(|o| o.status.success());
        assert!(
            ok,
            "`mount {}` was refused: this test needs root or CAP_SYS_ADMIN",
            args.join(" ")
        );
        Mount(at.to_path_buf())
    }
}

impl Drop for Mount {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Every file under `dir` whose name starts with `prefix`.
fn files_named(dir: &Path, prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(p);
            }
        }
    }
    out
}

#[test]
#[ignore = "needs mount (root or CAP_SYS_ADMIN); CI runs it with --ignored"]
fn a_full_disk_is_reported_the_run_finishes_and_no_partial_entry_is_left() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let clean = ingest(
        &input,
        &dir.path().join("clean"),
        &dir.path().join("c.jsonl"),
        &[],
    );
    // 192 KiB: the small records fit, eigenbases (642 x 100 doubles = 500 KiB) do not.
    let _m = Mount::new(
        &["-t", "tmpfs", "-o", "size=192k", "tmpfs"],
        &dir.path().join("tiny"),
    );
    let cache = dir.path().join("tiny/cache");
    let out = dir.path().join("o.jsonl");
    let r = ingest(&input, &cache, &out, &[]);
    let (ok, err, s) = (r.ok, &r.stderr, &r.summary);
    assert!(ok, "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(s["cache_write_failures"].as_u64().unwrap() > 0);
    assert_eq!(s["ok"], 6);
    assert_eq!(curves(&r), curves(&clean));
    assert!(files_named(&dir.path().join("tiny"), ".tmp-").is_empty());
    assert!(!files_named(&cache, "").is_empty(), "nothing was cached");
    assert_verifies(&cache, "full disk");
    // The rerun uses what did fit and gives the same curves.
    let r = ingest(&input, &cache, &out, &[]);
    let (ok, err, s) = (r.ok, &r.stderr, &r.summary);
    assert!(ok, "{err}");
    assert!(count(s, "mesh", "reused") > 0, "{s}");
    assert_eq!(curves(&r), curves(&clean));
}

#[test]
#[ignore = "needs mount (root or CAP_SYS_ADMIN); CI runs it with --ignored"]
fn a_read_only_cache_is_read_reported_and_worked_around() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let clean = ingest(
        &input,
        &dir.path().join("clean"),
        &dir.path().join("c.jsonl"),
        &[],
    );
    // Cache one mesh, then offer that cache read-only.
    let cache = dir.path().join("rw");
    let one = ingest(
        &input.join("sphere.off"),
        &cache,
        &dir.path().join("one.jsonl"),
        &[],
    );
    assert!(one.ok);
    let ro = dir.path().join("ro");
    let _bind = Mount::new(&["--bind", cache.to_str().unwrap()], &ro);
    let remounted = Command::new("mount")
        .args(["-o", "remount,bind,ro"])
        .arg(&ro)
        .status()
        .is_ok_and(|s| s.success());
    assert!(remounted, "cannot remount {} read-only", ro.display());
    let out = dir.path().join("o.jsonl");
    let r = ingest(&input, &ro, &out, &[]);
    let (ok, err, s) = (r.ok, &r.stderr, &r.summary);
    assert!(ok, "{err}");
    assert!(err.contains("Read-only file system"), "{err}");
    assert!(err.contains("continuing without caching"), "{err}");
    assert!(s["cache_write_failures"].as_u64().unwrap() > 0);
    // sphere.off and its OBJ copy come from the read-only cache.
    assert_eq!(count(s, "curve", "computed"), 4, "{s}");
    assert_eq!(curves(&r), curves(&clean));
    assert!(files_named(&cache, ".tmp-").is_empty());
}

/// Rewrites an entry as if a build with another schema version of its stage had written it:
/// a well-formed, correctly hashed entry that this build must not read.
fn rewrite_with_schema(path: &Path, schema: u32) {
    let bytes = std::fs::read(path).unwrap();
    let layout_meta_len = u64::from_le_bytes(bytes[72..80].try_into().unwrap()) as usize;
    let n_array = u64::from_le_bytes(bytes[80..88].try_into().unwrap()) as usize;
    let stage_end = bytes[16..32].iter().position(|&b| b == 0).unwrap_or(16);
    let stage = std::str::from_utf8(&bytes[16..16 + stage_end]).unwrap();
    let key = Key(bytes[32..64].try_into().unwrap());
    let meta = &bytes[entry::HEADER..entry::HEADER + layout_meta_len];
    let array: Vec<f64> = bytes[bytes.len() - n_array * 8..]
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect();
    let (header, padding) = entry::encode_header(stage, schema, &key, meta, &array, None);
    let mut out = header;
    out.extend_from_slice(meta);
    out.extend_from_slice(&padding);
    out.extend_from_slice(entry::array_bytes(&array));
    std::fs::write(path, out).unwrap();
}

#[test]
fn entries_of_another_schema_version_are_recognised_ignored_and_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let cache = dir.path().join("cache");
    // Records without parts: one curve entry per mesh (the parts, a cached entry of their
    // own, would keep their wave curves' entries unread).
    let plain = ["--descriptor", "curve"];
    let first = ingest(&input, &cache, &dir.path().join("a.jsonl"), &plain);
    assert!(first.ok);
    let stage_dir = |s: &str| cache.join(s);
    let curves_now = files_named(&stage_dir("curve"), "");
    let eigens = files_named(&stage_dir("eigen"), "");
    assert_eq!((curves_now.len(), eigens.len()), (5, 5));
    for (i, p) in curves_now.iter().chain(&eigens).enumerate() {
        // Older (0) and newer (9) versions alike.
        rewrite_with_schema(p, if i % 2 == 0 { 0 } else { 9 });
    }
    // Without embeddings and histograms the curves need the eigenbases again.
    std::fs::remove_dir_all(stage_dir("embedding")).unwrap();
    std::fs::remove_dir_all(stage_dir("histogram")).unwrap();
    let out = dir.path().join("b.jsonl");
    let r = ingest(&input, &cache, &out, &plain);
    let (ok, err, s) = (r.ok, &r.stderr, &r.summary);
    assert!(ok, "{err}");
    assert!(err.contains("written by another version of wdd"), "{err}");
    assert_eq!(count(s, "curve", "computed"), 5, "{s}");
    assert_eq!(count(s, "eigen", "computed"), 5, "{s}");
    // Operators were still good: the eigenbases were recomputed from them.
    assert_eq!(count(s, "operators", "computed"), 0, "{s}");
    assert_eq!(curves(&r), curves(&first));
    assert_verifies(&cache, "after replacing");
    // `cache verify` names the version mismatch too.
    rewrite_with_schema(&files_named(&stage_dir("curve"), "")[0], 7);
    let v = wdd(&["cache", "verify", "--cache", cache.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&v.stdout);
    assert!(text.contains("schema 7, expected 1 / 2"), "{text}");
}

#[test]
fn a_mesh_over_the_memory_budget_is_refused_with_what_it_needs() {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let big = wdd::mesh::synth::torus(2.0, 0.6, 200, 100);
    wdd::mesh::write::save(&big, &input.join("big.off")).unwrap();
    let out = dir.path().join("o.jsonl");
    let summary = dir.path().join("s.json");
    let o = wdd(&[
        "ingest",
        input.to_str().unwrap(),
        "--cache",
        dir.path().join("cache").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--summary",
        summary.to_str().unwrap(),
        "--memory-budget",
        "160MiB",
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "a mesh over budget is a failed item"
    );
    let s: Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["ok"], 6, "{s}");
    let failed = s["failed"].as_array().unwrap();
    assert_eq!(failed.len(), 1, "{s}");
    assert_eq!(failed[0]["path"], "big.off");
    assert_eq!(failed[0]["stage"], "eigen");
    let why = failed[0]["reason"].as_str().unwrap();
    assert!(
        why.contains("needs about 291.4 MiB")
            && why.contains("20000 vertices")
            && why.contains("160.0 MiB"),
        "{why}"
    );
    // The same budget from pipeline.toml, and `unlimited` lets it through.
    let cfg = dir.path().join("p.toml");
    std::fs::write(&cfg, "[pipeline]\nmemory_budget = \"unlimited\"\n").unwrap();
    let o = wdd(&[
        "curve",
        input.join("big.off").to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--sampled",
        "--no-cache",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::write(&cfg, "[pipeline]\nmemory_budget = \"100 MiB\"\n").unwrap();
    let o = wdd(&[
        "curve",
        input.join("big.off").to_str().unwrap(),
        "--config",
        cfg.to_str().unwrap(),
        "--no-cache",
    ]);
    assert_eq!(
        o.status.code(),
        Some(1),
        "a mesh over budget is a failed item"
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("memory budget of 100.0 MiB"));
}

#[cfg(unix)]
#[test]
fn manifest_rows_with_spaces_non_utf8_missing_files_or_no_path_are_handled() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let odd = b"caf\xe9 torus.off";
    std::fs::copy(
        input.join("torus_a.off"),
        input.join(std::ffi::OsStr::from_bytes(odd)),
    )
    .unwrap();
    let manifest = input.join("list.csv");
    let mut csv = b"path,class\nsub/tube_a.ply,tube\n".to_vec();
    csv.extend_from_slice(odd);
    csv.extend_from_slice(
        b",torus\nmissing file.off,x\n,nothing\n\"with space/../sphere.off\",ball\n",
    );
    std::fs::write(&manifest, csv).unwrap();
    std::fs::create_dir_all(input.join("with space")).unwrap();
    let out = dir.path().join("o.jsonl");
    let r = ingest(&manifest, &dir.path().join("cache"), &out, &[]);
    let (ok, err, s) = (r.ok, &r.stderr, &r.summary);
    assert!(!ok, "a lost row must fail the run");
    assert_eq!(r.code, Some(1));
    assert_eq!(s["ok"], 3, "{s}");
    let failed: Vec<String> = s["failed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| format!("{} {}", f["path"], f["reason"]))
        .collect();
    assert_eq!(failed.len(), 2, "{failed:?}");
    assert!(failed[0].contains("missing file.off"), "{failed:?}");
    assert!(
        failed[1].contains("list.csv:5") && failed[1].contains("no path"),
        "{failed:?}"
    );
    assert!(err.contains("list.csv:5"), "{err}");
    let recs = curves(&r);
    assert_eq!(recs[1].0, "caf\u{fffd} torus.off");
    assert!(recs[1].2.is_array(), "the non-UTF-8 file was read");
}

/// A store over a folder whose writes fail as a full disk (after `room` bytes) or a read-only
/// file system (`room == 0`) would fail them: the same faults without `mount`.
struct Failing {
    inner: wdd::cache::FileStore,
    room: std::sync::atomic::AtomicU64,
    error: std::io::ErrorKind,
}

impl wdd::cache::Store for Failing {
    fn get(&self, s: &str, k: &Key) -> std::io::Result<Option<wdd::cache::store::Blob>> {
        self.inner.get(s, k)
    }
    fn contains(&self, s: &str, k: &Key) -> bool {
        self.inner.contains(s, k)
    }
    fn put_if_absent(&self, s: &str, k: &Key, parts: &[&[u8]]) -> std::io::Result<bool> {
        use std::sync::atomic::Ordering;
        let n: u64 = parts.iter().map(|p| p.len() as u64).sum();
        let left = self.room.load(Ordering::SeqCst);
        if n > left {
            return Err(std::io::Error::new(self.error, format!("{:?}", self.error)));
        }
        self.room.store(left - n, Ordering::SeqCst);
        self.inner.put_if_absent(s, k, parts)
    }
    fn replace(
        &self,
        s: &str,
        k: &Key,
        parts: &[&[u8]],
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> std::io::Result<bool> {
        if self.room.load(std::sync::atomic::Ordering::SeqCst) == 0 {
            return Err(std::io::Error::new(self.error, format!("{:?}", self.error)));
        }
        self.inner.replace(s, k, parts, usable)
    }
    fn list(&self) -> std::io::Result<Vec<wdd::cache::store::Listed>> {
        self.inner.list()
    }
    fn remove(&self, s: &str, k: &Key) -> std::io::Result<()> {
        self.inner.remove(s, k)
    }
    fn touch(&self, s: &str, k: &Key) {
        self.inner.touch(s, k)
    }
    fn clean_temporaries(&self, age: std::time::Duration) -> std::io::Result<usize> {
        self.inner.clean_temporaries(age)
    }
    fn location(&self) -> String {
        self.inner.location()
    }
    fn put_object(&self, name: &str, bytes: &[u8]) -> std::io::Result<()> {
        self.inner.put_object(name, bytes)
    }
    fn get_object(&self, name: &str) -> std::io::Result<Option<Vec<u8>>> {
        self.inner.get_object(name)
    }
    fn list_objects(&self, prefix: &str) -> std::io::Result<Vec<String>> {
        self.inner.list_objects(prefix)
    }
}

/// Runs the collection through the library on a store that fails writes, then on a clean
/// cache: every mesh still gets its curve, the failures are counted, what fitted verifies.
fn ingest_on_failing_store(room: u64, error: std::io::ErrorKind) {
    let dir = tempfile::tempdir().unwrap();
    let input = collection(dir.path());
    let (inputs, _) = wdd::inputs::list(&input).unwrap();
    let cfg = wdd::config::Config::default();
    let run = |cache: &wdd::cache::Cache| {
        let mut curves = Vec::new();
        let s = wdd::pipeline::ingest(inputs.clone(), &cfg, cache, &Default::default(), |r| {
            curves.push((r.path.clone(), r.f.clone()))
        });
        (s, curves)
    };
    let root = dir.path().join("failing");
    let failing = wdd::cache::Cache::new(std::sync::Arc::new(Failing {
        inner: wdd::cache::FileStore::new(&root),
        room: room.into(),
        error,
    }));
    let (s, curves) = run(&failing);
    let (clean, expected) = run(&wdd::cache::Cache::open(dir.path().join("clean")));
    assert_eq!(s.ok, 6);
    assert!(s.failed.is_empty(), "{:?}", s.failed);
    assert!(s.cache_write_failures > 0);
    assert_eq!(clean.cache_write_failures, 0);
    assert_eq!(curves, expected);
    if root.exists() {
        assert_verifies(&root, "failing store");
    }
}

#[test]
fn writes_failing_as_on_a_full_disk_leave_every_curve_and_a_cache_that_verifies() {
    ingest_on_failing_store(192 << 10, std::io::ErrorKind::StorageFull);
}

#[test]
fn writes_failing_as_on_a_read_only_cache_leave_every_curve() {
    ingest_on_failing_store(0, std::io::ErrorKind::ReadOnlyFilesystem);
}
