//! Hostile input under a counting allocator. Inputs the fuzzers in `fuzz/` once found failing
//! (`fuzz/regressions/<target>/`) are replayed on the stable toolchain with every test run, and
//! must give a result or a typed error without a single allocation above 256 MiB (the bound
//! the fuzz runs enforce). A property test generates random small meshes, valid and broken, in
//! every format and encoding, damages their bytes, and checks that the loader returns a valid
//! mesh or a typed error, never panics, and never allocates more than a bound derived from the
//! file's size. Tests here run one at a time (they share the allocation counter).

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// Serialises the tests: the counter is global.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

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

/// The largest single allocation `f` made.
fn largest_allocation(f: impl FnOnce()) -> usize {
    LARGEST.store(0, Ordering::Relaxed);
    f();
    LARGEST.load(Ordering::Relaxed)
}

/// Runs `f` and checks the largest single allocation it made stayed under 256 MiB.
fn bounded(what: &Path, f: impl FnOnce()) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let largest = largest_allocation(f);
    assert!(
        largest < 256 << 20,
        "{}: allocated {largest} bytes at once",
        what.display()
    );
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
        let (header, padding) = entry::encode_header(A::STAGE, A::SCHEMA, &key, meta, &array, None);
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

use proptest::prelude::*;
use wdd::mesh::{write, Format, Mesh};

/// A random small mesh, possibly broken: faces may repeat vertices, point past the end, or be
/// duplicated; coordinates may be huge, tiny or non-finite.
fn any_mesh() -> impl Strategy<Value = Mesh> {
    let coord = prop_oneof![
        8 => -10.0f64..10.0,
        1 => Just(f64::NAN),
        1 => Just(1e300),
        1 => Just(-1e-300),
    ];
    (
        proptest::collection::vec([coord.clone(), coord.clone(), coord], 0..10),
        proptest::collection::vec([0u32..12, 0u32..12, 0u32..12], 0..16),
    )
        .prop_map(|(vertices, faces)| Mesh { vertices, faces })
}

fn encode(m: &Mesh, which: usize) -> (Vec<u8>, Format) {
    let mut b = Vec::new();
    let format = match which {
        0 => {
            write::write_off(m, &mut b).unwrap();
            Format::Off
        }
        1 => {
            write::write_obj(m, &mut b).unwrap();
            Format::Obj
        }
        2 => {
            write::write_ply(m, write::PlyEncoding::Ascii, &mut b).unwrap();
            Format::Ply
        }
        _ => {
            write::write_ply(m, write::PlyEncoding::BinaryLittleEndian, &mut b).unwrap();
            Format::Ply
        }
    };
    (b, format)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn loaders_return_valid_meshes_or_typed_errors_within_a_size_bound(
        mesh in any_mesh(),
        which in 0..4usize,
        damage in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..4),
        cut in proptest::option::of(any::<prop::sample::Index>()),
    ) {
        let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        let (mut bytes, format) = encode(&mesh, which);
        for (at, byte) in damage {
            if !bytes.is_empty() {
                let i = at.index(bytes.len());
                bytes[i] = byte;
            }
        }
        if let Some(c) = cut {
            let keep = c.index(bytes.len() + 1);
            bytes.truncate(keep);
        }
        let mut outcome = None;
        let largest = largest_allocation(|| {
            outcome = Some(wdd::mesh::parse(&bytes, format).and_then(wdd::mesh::clean));
        });
        // Whatever the header claims: no single allocation beyond 64 bytes per byte of file
        // (a vertex is at least 6 bytes of text and takes 24 in memory) plus 64 KiB.
        prop_assert!(largest <= 64 * bytes.len() + (64 << 10), "{largest} bytes for a {}-byte file", bytes.len());
        if let Some(Ok((m, _))) = outcome {
            let n = m.n_vertices();
            // A mesh with faces, or (a PLY without faces) a point cloud of at least four points.
            if m.is_point_cloud() {
                prop_assert!(n >= 4 && format == wdd::mesh::Format::Ply, "{format:?} cloud of {n}");
            } else {
                prop_assert!(n >= 3);
            }
            prop_assert!(m.vertices.iter().flatten().all(|c| c.is_finite()));
            for f in &m.faces {
                prop_assert!(f.iter().all(|&i| (i as usize) < n));
                prop_assert!(f[0] != f[1] && f[1] != f[2] && f[0] != f[2]);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Headers that claim far more elements than the file holds allocate for the file, not
    /// for the claim.
    #[test]
    fn header_counts_do_not_drive_allocation(
        nv in 0u64..u64::MAX / 4,
        nf in 0u64..u64::MAX / 4,
        body in proptest::collection::vec(any::<u8>(), 0..300),
    ) {
        let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
        let mut files = Vec::new();
        let mut off = format!("OFF\n{nv} {nf} 0\n").into_bytes();
        off.extend_from_slice(&body);
        files.push((off, Format::Off));
        for enc in ["ascii", "binary_little_endian"] {
            let mut ply = format!("ply\nformat {enc} 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\nelement face {nf}\nproperty list uchar int vertex_indices\nend_header\n").into_bytes();
            ply.extend_from_slice(&body);
            files.push((ply, Format::Ply));
        }
        for (bytes, format) in files {
            let largest = largest_allocation(|| {
                if let Ok(raw) = wdd::mesh::parse(&bytes, format) {
                    let _ = wdd::mesh::clean(raw);
                }
            });
            prop_assert!(largest <= 64 * bytes.len() + (64 << 10), "{largest} bytes for {} bytes", bytes.len());
        }
    }
}
