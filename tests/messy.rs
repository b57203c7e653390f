//! Messy geometry: every case gives a valid, finite curve or its own clear error, and the
//! loaders never panic on random bytes or random (possibly broken) small meshes.

mod common;

use proptest::prelude::*;
use wdd::config::Config;
use wdd::mesh::{self, synth, Mesh, MeshErrorKind, RawMesh};
use wdd::pipeline::{self, Timings, WddError};

fn run(m: &Mesh) -> Result<wdd::curve::Curve, WddError> {
    let raw = RawMesh {
        vertices: m.vertices.clone(),
        faces: m.faces.iter().map(|f| f.map(|i| i as u64)).collect(),
        polygons: m.faces.len(),
        file_vertices: m.vertices.len(),
        points: false,
    };
    let (m, _) = mesh::clean(raw).map_err(|k| WddError::Mesh(mesh::MeshError::new("test", k)))?;
    Ok(pipeline::compute(&m, &Config::default(), Timings::default())?.curve)
}

fn finite(c: &wdd::curve::Curve) -> bool {
    c.x.iter().chain(&c.f).all(|v| v.is_finite()) && *c.f.last().unwrap() == 1.0
}

#[test]
fn scale_extremes_give_the_same_curve() {
    let m = synth::jitter(&synth::torus(2.0, 0.7, 40, 16), 0.02, 3);
    let id = synth::rotation([0.0, 0.0, 1.0], 0.0);
    let c = run(&m).unwrap();
    for s in [1e-12, 1e12] {
        let cs = run(&synth::transform(&m, id, s, [0.0; 3])).unwrap();
        let df =
            c.f.iter()
                .zip(&cs.f)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
        assert!(df < 1e-6, "scale {s}: dF {df}");
    }
}

/// The messy-geometry table: meshes that are bad in one way each but still usable.
fn usable_cases() -> Vec<(&'static str, Mesh)> {
    let mut cases = Vec::new();
    let base = synth::torus(2.0, 0.7, 40, 16);
    // Duplicate faces, a reversed duplicate and isolated vertices.
    let mut dup = base.clone();
    dup.faces.extend_from_slice(&base.faces[..10]);
    dup.faces
        .push([base.faces[0][2], base.faces[0][1], base.faces[0][0]]);
    dup.vertices.push([9.0, 9.0, 9.0]);
    cases.push(("duplicate faces, isolated vertex", dup));
    // A needle: a sliver triangle on an edge, 1e-3 of the edge length high. (Much thinner
    // slivers make L + sB too ill-conditioned for a residual of 1e-8: the solve then fails
    // loudly; see the issue notes.)
    let mut needle = base.clone();
    let n = needle.vertices.len() as u32;
    let (p, q) = (needle.vertices[0], needle.vertices[1]);
    needle.vertices.push([
        (p[0] + q[0]) / 2.0,
        (p[1] + q[1]) / 2.0,
        (p[2] + q[2]) / 2.0 + 1e-3 * edge_len(p, q),
    ]);
    needle.faces.push([0, 1, n]);
    cases.push(("needle", needle));
    // A zero-area triangle between existing vertices contributes nothing.
    let mut flat = base.clone();
    flat.faces.push([0, 1, 0]);
    let (a0, b0) = (flat.faces[0][0], flat.faces[0][1]);
    flat.faces.push([a0, b0, a0]);
    cases.push(("zero-area triangles", flat));
    // Non-manifold: a fin glued to one edge.
    let mut fin = base.clone();
    let (a, b) = (fin.faces[0][0], fin.faces[0][1]);
    fin.vertices.push([0.0, 0.0, 5.0]);
    fin.faces.push([a, b, fin.vertices.len() as u32 - 1]);
    cases.push(("fin", fin));
    // Non-manifold vertex: two spheres that share one vertex (a bowtie), one component.
    let ball = synth::icosphere(2);
    let mut other = synth::transform(
        &ball,
        synth::rotation([0.0, 0.0, 1.0], 0.0),
        1.0,
        [2.0, 0.0, 0.0],
    );
    let nb = ball.vertices.len() as u32;
    // Move the second sphere so that its vertex 0 lands on the first sphere's vertex 0.
    let shift = [
        ball.vertices[0][0] - other.vertices[0][0],
        ball.vertices[0][1] - other.vertices[0][1] + 1e-9,
        ball.vertices[0][2] - other.vertices[0][2],
    ];
    for v in &mut other.vertices {
        for c in 0..3 {
            v[c] += shift[c];
        }
    }
    let mut bowtie = synth::union(&[ball.clone(), other]);
    for f in &mut bowtie.faces {
        for i in f.iter_mut() {
            if *i == nb {
                *i = 0;
            }
        }
    }
    cases.push(("two spheres sharing a vertex", bowtie));
    // Open boundary and several components.
    let strip = synth::strip(2.0, 1.0, 20, 10);
    cases.push(("open strip", strip.clone()));
    let two = synth::union(&[
        strip.clone(),
        synth::transform(
            &base,
            synth::rotation([1.0, 0.0, 0.0], 0.3),
            0.5,
            [9.0, 0.0, 0.0],
        ),
    ]);
    cases.push(("two components", two));
    // A single triangle.
    let tri = Mesh {
        vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        faces: vec![[0, 1, 2]],
    };
    cases.push(("single triangle", tri));
    cases
}

#[test]
fn degenerate_but_usable_meshes_give_finite_curves() {
    for (name, m) in usable_cases() {
        let c = run(&m).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(finite(&c), "{name}");
    }
}

/// The robust Laplacian on every case of the table: no negative weight, row sums zero,
/// positive mass, eigenvalues at least 0, a finite curve. Also on the case the cotan Laplacian
/// must refuse, a vertex only a zero-area triangle touches (a duplicate of its neighbour):
/// mollification gives it a mass, so the operators are valid, but a sliver of width
/// `1e-5` of the mean edge makes the pencil too ill-conditioned for the eigen stage's 1e-8
/// residual, which refuses it loudly (checked here too).
#[test]
fn the_robust_laplacian_takes_every_messy_mesh() {
    let mut cases = usable_cases();
    let base = synth::torus(2.0, 0.7, 30, 12);
    let mut lone = base.clone();
    let n = lone.vertices.len() as u32;
    lone.vertices.push(lone.vertices[0]);
    lone.faces.push([0, 1, n]);
    const LONE: &str = "a vertex only a zero-area triangle touches";
    cases.push((LONE, lone));
    let mut cfg = Config::default();
    cfg.operators.laplacian = wdd::operators::LaplacianKind::Robust;
    for (name, m) in cases {
        let m = mesh::clean(RawMesh {
            vertices: m.vertices.clone(),
            faces: m.faces.iter().map(|f| f.map(|i| i as u64)).collect(),
            polygons: m.faces.len(),
            file_vertices: m.vertices.len(),
            points: false,
        })
        .unwrap()
        .0;
        let (l, mass, report) =
            wdd::operators::robust::operators(&m.vertices, &m.faces, cfg.operators.mollify_factor);
        let scale = l.diag().data().iter().fold(0.0f64, |a, &b| a.max(b));
        let worst = l
            .iter()
            .filter(|(_, (i, j))| i != j)
            .fold(0.0f64, |a, (&v, _)| a.max(v));
        // Off-diagonal entries are minus the weights.
        assert!(worst <= 0.0, "{name}: weight {} left ({report:?})", -worst);
        assert!(report.min_weight >= 0.0, "{name}: {report:?}");
        assert!(mass.iter().all(|&x| x > 0.0), "{name}: zero mass");
        let ones = vec![1.0; m.n_vertices()];
        let mut y = vec![0.0; m.n_vertices()];
        wdd::operators::csc_matvec(&l, &ones, &mut y);
        assert!(
            y.iter().all(|v| v.abs() < 1e-10 * scale),
            "{name}: row sums"
        );
        let r = pipeline::compute(&m, &cfg, Timings::default());
        if name == LONE {
            assert!(
                matches!(r, Err(WddError::Eigen(_))),
                "{name}: {:?}",
                r.err()
            );
            continue;
        }
        let r = r.unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(finite(&r.curve), "{name}");
        assert!(
            r.basis
                .eigenvalues
                .iter()
                .all(|&v| v >= -1e-9 * r.basis.eigenvalues.last().unwrap()),
            "{name}: {:?}",
            &r.basis.eigenvalues[..3]
        );
    }
}

#[test]
fn hopeless_meshes_give_specific_errors() {
    let line = Mesh {
        vertices: vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
        ],
        faces: vec![[0, 1, 2], [1, 2, 3]],
    };
    assert!(matches!(
        run(&line),
        Err(WddError::Mesh(mesh::MeshError {
            kind: MeshErrorKind::ZeroArea,
            ..
        }))
    ));
    let mut nan = synth::icosphere(1);
    nan.vertices[3][1] = f64::NAN;
    assert!(matches!(
        run(&nan),
        Err(WddError::Mesh(mesh::MeshError {
            kind: MeshErrorKind::NonFinite { vertex: 3, .. },
            ..
        }))
    ));
    // A vertex that only a zero-area triangle touches has no mass: a clear operator error.
    let base = synth::torus(2.0, 0.7, 30, 12);
    let mut dup = base.clone();
    let n = dup.vertices.len() as u32;
    dup.vertices.push(dup.vertices[0]);
    dup.faces.push([0, 1, n]);
    let e = run(&dup).unwrap_err();
    assert!(
        matches!(
            e,
            WddError::Operators(wdd::operators::OperatorError::ZeroMass { count: 1, .. })
        ),
        "{e}"
    );
    let none = Mesh {
        vertices: vec![[0.0; 3]; 3],
        faces: vec![[0, 0, 1]],
    };
    assert!(matches!(
        run(&none),
        Err(WddError::Mesh(mesh::MeshError {
            kind: MeshErrorKind::NoFaces { .. },
            ..
        }))
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn parsers_never_panic_on_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..600), which in 0..3usize) {
        let format = [mesh::Format::Off, mesh::Format::Ply, mesh::Format::Obj][which];
        // No panic, and whatever survives is a valid mesh.
        if let Ok(raw) = mesh::parse(&bytes, format) {
            if let Ok((m, _)) = mesh::clean(raw) {
                // Faces, or a PLY without them: a point cloud of at least four points.
                prop_assert!(!m.faces.is_empty() || (format == mesh::Format::Ply && m.n_vertices() >= 4));
                prop_assert!(m.faces.iter().flatten().all(|&i| (i as usize) < m.n_vertices()));
            }
        }
    }

    #[test]
    fn headers_with_random_counts_are_bounded(nv in 0u64..u64::MAX / 4, nf in 0u64..u64::MAX / 4, body in proptest::collection::vec(any::<u8>(), 0..200)) {
        let mut off = format!("OFF\n{nv} {nf} 0\n").into_bytes();
        off.extend_from_slice(&body);
        // Must return (error or mesh) without trying to allocate what the header claims, and
        // a header claiming more vertices than the body can hold is an error.
        let r = mesh::parse(&off, mesh::Format::Off);
        if nv > body.len() as u64 {
            prop_assert!(r.is_err(), "OFF with {nv} vertices in {} bytes parsed", body.len());
        }
        let mut ply = format!("ply\nformat binary_little_endian 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\nproperty float z\nelement face {nf}\nproperty list uchar int vertex_indices\nend_header\n").into_bytes();
        ply.extend_from_slice(&body);
        let r = mesh::parse(&ply, mesh::Format::Ply);
        if nv.saturating_mul(12) > body.len() as u64 {
            prop_assert!(r.is_err(), "PLY with {nv} vertices in {} bytes parsed", body.len());
        }
    }

    #[test]
    fn random_small_meshes_clean_to_valid_meshes_or_typed_errors(
        verts in proptest::collection::vec((-2.0f64..2.0, -2.0f64..2.0, -2.0f64..2.0), 0..12),
        faces in proptest::collection::vec((0u64..14, 0u64..14, 0u64..14), 0..20),
    ) {
        let raw = RawMesh {
            vertices: verts.iter().map(|&(a, b, c)| [a, b, c]).collect(),
            faces: faces.iter().map(|&(a, b, c)| [a, b, c]).collect(),
            polygons: faces.len(),
            file_vertices: verts.len(),
            points: false,
        };
        if let Ok((m, r)) = mesh::clean(raw) {
                prop_assert!(!m.faces.is_empty());
                prop_assert!(m.faces.iter().all(|f| f.iter().all(|&i| (i as usize) < m.n_vertices())));
                prop_assert!(m.faces.iter().all(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2]));
                prop_assert!(r.components >= 1);
                // Operators and eigenpairs either work or fail with a typed error, no panic.
                if let Ok(ops) = wdd::operators::build(&m, &Default::default()) {
                    let _ = wdd::eigen::solve(&ops, &wdd::eigen::EigenParams { k: 6, ..Default::default() });
                }
        }
    }
}

fn edge_len(p: [f64; 3], q: [f64; 3]) -> f64 {
    ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
}
