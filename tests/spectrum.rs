//! Eigen stage against analytic spectra: the unit sphere's `l(l+1)` with multiplicity `2l+1`,
//! two disjoint spheres' double zero, and the certificate's count against the returned values.

use wdd::eigen::{self, EigenParams};
use wdd::mesh::synth;
use wdd::operators::{self, OperatorParams};

#[test]
fn unit_sphere_spectrum_is_l_l_plus_1() {
    let mesh = synth::icosphere(5); // 10242 vertices
    assert!(mesh.n_vertices() >= 10_000);
    let ops = operators::build(&mesh, &OperatorParams::default()).unwrap();
    assert!((ops.mass.iter().sum::<f64>() - mesh.area()).abs() < 1e-12 * mesh.area());
    let basis = eigen::solve(&ops, &EigenParams::default()).unwrap();
    let ev = &basis.eigenvalues;
    assert_eq!(ev.len(), 100);
    assert!(ev[0].abs() < 1e-8, "lambda_0 = {}", ev[0]);
    assert_eq!(basis.n_zero, 1);
    // l = 1..4: 3 + 5 + 7 + 9 = 24 eigenvalues after the zero mode.
    let mut i = 1;
    for l in 1..=4usize {
        let exact = (l * (l + 1)) as f64;
        for _ in 0..(2 * l + 1) {
            let rel = (ev[i] - exact).abs() / exact;
            assert!(rel < 5e-3, "lambda_{i} = {} vs {exact} (rel {rel})", ev[i]);
            i += 1;
        }
    }
    // The next eigenvalue belongs to l = 5 (30), so multiplicities are exactly 2l+1.
    assert!(
        (ev[25] - 30.0).abs() / 30.0 < 1e-2,
        "lambda_25 = {}",
        ev[25]
    );
    assert!(basis.stats.orthogonality_error < 1e-8, "{:?}", basis.stats);
    assert!(basis.max_residual() < 1e-8, "{}", basis.max_residual());
    let cert = basis.certificate.as_ref().unwrap();
    assert_eq!(cert.count, cert.returned);
    eprintln!("{:?} {:?}", basis.stats, cert);
}

#[test]
fn two_disjoint_spheres_give_two_zero_modes() {
    let a = synth::icosphere(3);
    let b = synth::transform(
        &synth::icosphere(3),
        synth::rotation([0.0, 0.0, 1.0], 0.0),
        0.7,
        [5.0, 0.0, 0.0],
    );
    let mesh = synth::union(&[a, b]);
    let ops = operators::build(&mesh, &OperatorParams::default()).unwrap();
    let basis = eigen::solve(
        &ops,
        &EigenParams {
            k: 40,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(basis.n_zero, 2, "{:?}", &basis.eigenvalues[..4]);
    assert!(basis.eigenvalues[2] > 1.0);
    // The curve is still finite: zero modes get zero weight.
    let emb = wdd::embed::embed(&basis, &Default::default()).unwrap();
    let hist = wdd::histogram::histogram(&emb, &Default::default()).unwrap();
    let curve = wdd::curve::curve(&hist, Default::default());
    assert!(curve.x.iter().chain(&curve.f).all(|v| v.is_finite()));
    assert_eq!(*curve.f.last().unwrap(), 1.0);
}

/// The robust Laplacian of a badly triangulated unit sphere (tangential jitter makes many
/// cotangent weights negative) still has the sphere's spectrum, with multiplicities.
#[test]
fn robust_laplacian_of_a_jittered_sphere_is_l_l_plus_1() {
    let mesh = synth::jitter(&synth::icosphere(4), 0.03, 7);
    // Back onto the unit sphere: only the triangulation is bad, not the surface.
    let mesh = wdd::mesh::Mesh {
        vertices: mesh
            .vertices
            .iter()
            .map(|v| {
                let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                v.map(|c| c / n)
            })
            .collect(),
        faces: mesh.faces,
    };
    let share = operators::negative_weight_share(&mesh);
    assert!(share > 0.05, "{share}");
    let params = OperatorParams {
        laplacian: operators::LaplacianKind::Robust,
        ..Default::default()
    };
    let ops = operators::build(&mesh, &params).unwrap();
    let off = ops
        .stiffness
        .iter()
        .filter(|(_, (i, j))| i != j)
        .fold(f64::MIN, |a, (&v, _)| a.max(v));
    assert!(off <= 0.0, "a negative weight {}", -off);
    let basis = eigen::solve(
        &ops,
        &EigenParams {
            k: 26,
            ..Default::default()
        },
    )
    .unwrap();
    let ev = &basis.eigenvalues;
    assert!(ev[0].abs() < 1e-8);
    let mut i = 1;
    for l in 1..=4usize {
        let exact = (l * (l + 1)) as f64;
        for _ in 0..(2 * l + 1) {
            let rel = (ev[i] - exact).abs() / exact;
            assert!(rel < 2e-2, "lambda_{i} = {} vs {exact}", ev[i]);
            i += 1;
        }
    }
}
