//! Loaders: the same surface through OBJ, OFF, ASCII PLY and binary PLY gives the same mesh,
//! hash and curve; each kind of malformed file gives its own typed error.

mod common;

use std::path::Path;
use wdd::config::Config;
use wdd::mesh::write::{self, PlyEncoding};
use wdd::mesh::{self, synth, MeshErrorKind};
use wdd::pipeline::{self, Timings};

fn write_all(dir: &Path, m: &mesh::Mesh) -> Vec<std::path::PathBuf> {
    let off = dir.join("m.off");
    let obj = dir.join("m.obj");
    let ply_a = dir.join("m_ascii.ply");
    let ply_b = dir.join("m_binary.ply");
    write::save(m, &off).unwrap();
    write::save(m, &obj).unwrap();
    write::write_ply(
        m,
        PlyEncoding::Ascii,
        &mut std::fs::File::create(&ply_a).unwrap(),
    )
    .unwrap();
    write::write_ply(
        m,
        PlyEncoding::BinaryLittleEndian,
        &mut std::fs::File::create(&ply_b).unwrap(),
    )
    .unwrap();
    vec![off, obj, ply_a, ply_b]
}

#[test]
fn four_formats_give_one_mesh_and_one_curve() {
    let dir = tempfile::tempdir().unwrap();
    // Permuted so that file order differs from first-appearance order.
    let m = synth::permute(&synth::jitter(&synth::torus(2.0, 0.7, 30, 14), 0.02, 4), 8);
    let cfg = Config::default();
    let mut curves = Vec::new();
    let mut hashes = Vec::new();
    for p in write_all(dir.path(), &m) {
        let (mm, report) = mesh::load(&p).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(mm.n_vertices(), m.n_vertices(), "{}", p.display());
        assert_eq!(report.components, 1);
        hashes.push(mm.content_hash());
        curves.push(
            pipeline::compute(&mm, &cfg, Timings::default())
                .unwrap()
                .curve,
        );
    }
    assert!(
        hashes.iter().all(|h| *h == hashes[0]),
        "content hashes differ across formats"
    );
    for c in &curves[1..] {
        assert_eq!(c.x, curves[0].x);
        assert_eq!(c.f, curves[0].f);
    }
}

#[test]
fn obj_groups_and_polygons() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("quad.obj");
    // Two quads in two groups sharing an edge, with a material line and negative indices.
    std::fs::write(
        &p,
        "mtllib none.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nv 9 9 9\n\
         g a\nusemtl x\nf 1 2 3 4\ng b\nf 2 5 6 -5\n",
    )
    .unwrap();
    let (m, r) = mesh::load(&p).unwrap();
    assert_eq!(r.components, 1, "groups must not split the surface");
    assert_eq!(r.input_polygons, 2);
    assert_eq!(m.faces.len(), 4);
    assert_eq!(m.n_vertices(), 6);
    assert_eq!(r.unreferenced_vertices, 1);
    assert_eq!(r.boundary_edges, 6);
}

fn load_bytes(name: &str, bytes: &[u8]) -> Result<(mesh::Mesh, mesh::MeshReport), mesh::MeshError> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    let r = mesh::load(&p);
    if let Err(e) = &r {
        assert!(
            e.to_string().contains(name),
            "error must name the file: {e}"
        );
    }
    r
}

#[test]
fn malformed_files_give_their_own_errors() {
    use MeshErrorKind as K;
    let kind = |name: &str, b: &[u8]| load_bytes(name, b).unwrap_err().kind;
    assert!(matches!(kind("empty.off", b""), K::Parse { .. }));
    assert!(matches!(kind("empty.obj", b""), K::NoFaces { .. }));
    assert!(matches!(kind("empty.ply", b""), K::Parse { .. }));
    assert!(matches!(
        kind("trunc.off", b"OFF\n4 2 0\n0.125 0.25 0.5\n1.125 0.25 0.5\n0.125 1.25 0.5\n1.125 1.25 0.5\n3 0 1 2\n"),
        K::Truncated { what: "faces", expected: 2, found: 1 }
    ));
    assert!(matches!(
        kind("nan.off", b"OFF\n3 1 0\n0 0 0\nnan 0 0\n0 1 0\n3 0 1 2\n"),
        K::NonFinite { vertex: 1, .. }
    ));
    assert!(matches!(
        kind("range.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"),
        K::IndexOutOfRange { index: 7, .. }
    ));
    assert!(matches!(
        kind("bomb.off", b"OFF\n999999999999 1 0\n0 0 0\n"),
        K::HeaderTooLarge { .. }
    ));
    assert!(matches!(
        kind("bomb.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0"),
        K::HeaderTooLarge { .. }
    ));
    assert!(matches!(
        kind("noface.off", b"OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n"),
        K::NoFaces { .. }
    ));
    assert!(matches!(
        kind("flat.off", b"OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n"),
        K::ZeroArea
    ));
    assert!(matches!(
        kind("trunc.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\0\x03\0\0\0\0"),
        K::Truncated { .. }
    ));
    assert!(matches!(
        kind("mesh.stl", b"solid"),
        K::UnsupportedFormat(_)
    ));
    assert!(matches!(
        kind("bad.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n"),
        K::Parse { .. } | K::IndexOutOfRange { .. }
    ));
}

#[test]
fn every_shared_mesh_loads_and_gives_a_finite_curve() {
    let Some(dir) = common::shared_meshes() else {
        eprintln!("skipped: ../shared/data/meshes is absent");
        return;
    };
    let classes = std::fs::read_to_string(dir.join("classes.csv")).unwrap();
    let cfg = Config::default();
    let mut n = 0;
    for line in classes.lines().skip(1) {
        let path = dir.join(line.split(',').next().unwrap());
        let mut t0 = Timings::default();
        let (m, _) = pipeline::load(&path, &mut t0).unwrap_or_else(|e| panic!("{e}"));
        let out =
            pipeline::compute(&m, &cfg, t0).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let (c, t) = (out.curve, out.timings);
        assert!(
            c.x.iter().chain(&c.f).all(|v| v.is_finite()),
            "{}",
            path.display()
        );
        assert_eq!(*c.f.last().unwrap(), 1.0);
        eprintln!(
            "{:>40} n={:>6} eigen {:.2}s hist {:.2}s",
            line,
            m.n_vertices(),
            t.eigen,
            t.histogram
        );
        n += 1;
    }
    assert!(n >= 50, "only {n} meshes listed");
}
