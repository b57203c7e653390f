//! Inputs the fuzzers in `fuzz/` once found failing (`fuzz/regressions/<target>/`), replayed
//! on the stable toolchain with every test run: each must now give a result or a typed error.
//! The allocation bound the fuzz runs enforce (no single allocation above 256 MiB for an input
//! of at most 64 KiB) is checked here with a counting allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Largest;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator and only records sizes.
unsafe impl GlobalAlloc for Largest {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        System.alloc_zeroed(l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        LARGEST.fetch_max(new, Ordering::Relaxed);
        System.realloc(p, l, new)
    }
}

#[global_allocator]
static A: Largest = Largest;

fn inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/regressions")
        .join(target);
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| (e.path(), std::fs::read(e.path()).unwrap()))
        .collect();
    out.sort();
    assert!(!out.is_empty(), "no regression inputs for {target}");
    out
}

/// Runs `f` and checks the largest single allocation it made stayed under 256 MiB.
fn bounded(what: &Path, f: impl FnOnce()) {
    LARGEST.store(0, Ordering::Relaxed);
    f();
    let largest = LARGEST.load(Ordering::Relaxed);
    assert!(largest < 256 << 20, "{}: allocated {largest} bytes at once", what.display());
}

#[test]
fn obj_inputs_that_crashed_tobj_parse_or_fail_cleanly() {
    for (path, bytes) in inputs("mesh_obj") {
        bounded(&path, || {
            if let Ok(raw) = wdd::mesh::parse(&bytes, wdd::mesh::Format::Obj) {
                let _ = wdd::mesh::clean(raw);
            }
        });
    }
}

#[test]
fn manifests_with_absolute_paths_are_read() {
    for (path, bytes) in inputs("manifest") {
        bounded(&path, || {
            let (rows, _) = wdd::inputs::parse_manifest(&bytes, Path::new("/c/list.csv")).unwrap();
            for r in rows {
                if Path::new(&r.name).is_absolute() {
                    assert_eq!(r.file, Path::new(&r.name));
                }
            }
        });
    }
}

/// The cache-entry target's wrapped mode: the payload under a correct header, so that the
/// record decoder sees it (mode byte: stage << 1 | 1; then u16 record length; record; array).
#[test]
fn cache_records_with_huge_length_prefixes_are_rejected_without_allocating_them() {
    use wdd::cache::{entry, Artifact, Cache, FileStore, Key};
    fn offer<A: Artifact>(data: &[u8]) -> bool {
        let dir = tempfile::tempdir().unwrap();
        let store = std::sync::Arc::new(FileStore::new(dir.path()));
        let split = u16::from_le_bytes([data[0], data[1]]) as usize;
        let body = &data[2..];
        let (meta, tail) = body.split_at(split.min(body.len()));
        let array: Vec<f64> = tail
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let key = Key([7; 32]);
        let (header, padding) = entry::encode_header(A::STAGE, A::SCHEMA, &key, meta, &array);
        let cache = Cache::new(store);
        cache
            .store()
            .put_if_absent(
                A::STAGE,
                &key,
                &[&header, meta, &padding, entry::array_bytes(&array)],
            )
            .unwrap();
        cache.get::<A>(&key).is_some()
    }
    for (path, bytes) in inputs("cache_entry") {
        let (&mode, rest) = bytes.split_first().unwrap();
        assert_eq!(mode & 1, 1, "wrapped-mode inputs only");
        bounded(&path, || {
            let got = match (mode >> 1) % 7 {
                0 => offer::<wdd::cache::SourceIndex>(rest),
                1 => offer::<wdd::cache::MeshArtifact>(rest),
                2 => offer::<wdd::operators::Operators>(rest),
                3 => offer::<wdd::eigen::Eigenbasis>(rest),
                4 => offer::<wdd::embed::Embedding>(rest),
                5 => offer::<wdd::histogram::PairHistogram>(rest),
                _ => offer::<wdd::curve::Curve>(rest),
            };
            assert!(!got, "{}: a damaged record was accepted", path.display());
        });
    }
}
