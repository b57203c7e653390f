//! Point clouds: read from `.xyz`/`.pts` and faceless PLY, given the Laplacian of their
//! neighbourhoods, and turned into curves that match their surface's curve and do not depend
//! on the points' order, position, orientation or scale.

mod common;

use common::TestCommand;
use rand::SeedableRng;
use wdd::config::Config;
use wdd::curve::{self, Curve, DistanceKind, GroundMetric};
use wdd::mesh::{self, synth, write, Mesh, MeshErrorKind};
use wdd::pipeline::{self, Timings};

fn points_on(m: &Mesh, n: usize, seed: u64) -> Mesh {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    Mesh::from_points(wdd::baselines::surface_points(m, n, &mut rng)).unwrap()
}

fn curve_of(m: &Mesh) -> Curve {
    pipeline::compute(m, &Config::default(), Timings::default())
        .unwrap()
        .curve
}

fn frechet(a: &Curve, b: &Curve) -> f64 {
    curve::distance(a, b, DistanceKind::Frechet, GroundMetric::default())
}

#[test]
fn point_files_load_as_clouds() {
    let dir = tempfile::tempdir().unwrap();
    let cloud = points_on(&synth::icosphere(2), 500, 1);
    for name in ["c.xyz", "c.pts", "c.ply"] {
        let p = dir.path().join(name);
        write::save(&cloud, &p).unwrap();
        let (m, r) = mesh::load(&p).unwrap();
        assert!(m.is_point_cloud(), "{name}");
        assert_eq!(
            m.vertices, cloud.vertices,
            "{name}: points round-trip exactly"
        );
        assert_eq!(r.input_vertices, 500);
    }
    // A PLY with no face element at all, and a .pts count header.
    let ply = dir.path().join("bare.ply");
    std::fs::write(
        &ply,
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n",
    )
    .unwrap();
    assert!(mesh::load(&ply).unwrap().0.is_point_cloud());
    let pts = dir.path().join("h.pts");
    std::fs::write(&pts, "4\n0 0 0 9\n1 0 0 9\n0 1 0 9\n0 0 1 9\n").unwrap();
    assert_eq!(mesh::load(&pts).unwrap().0.n_vertices(), 4);
    // Too few points, and a non-finite one, are errors naming the file; an OFF without faces
    // is still a broken mesh, not a cloud.
    std::fs::write(&pts, "0 0 0\n1 1 1\n").unwrap();
    let e = mesh::load(&pts).unwrap_err();
    assert!(matches!(e.kind, MeshErrorKind::TooFewPoints(2)) && e.to_string().contains("h.pts"));
    std::fs::write(&pts, "0 0 0\n1 1 1\n2 0 1\nnan 0 0\n").unwrap();
    assert!(matches!(
        mesh::load(&pts).unwrap_err().kind,
        MeshErrorKind::NonFinite { vertex: 3, .. }
    ));
    let off = dir.path().join("noface.off");
    std::fs::write(&off, "OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n").unwrap();
    assert!(matches!(
        mesh::load(&off).unwrap_err().kind,
        MeshErrorKind::NoFaces { .. }
    ));
}

/// A cloud sampled from a surface has nearly that surface's curve: nearer than the surface is
/// to another shape (a torus of other proportions), and nearer to its own surface than to it.
#[test]
fn a_sampled_cloud_has_its_surface_curve() {
    let torus = synth::torus(2.0, 0.7, 128, 48);
    let other = synth::torus(2.0, 1.0, 128, 48);
    let (ct, co) = (curve_of(&torus), curve_of(&other));
    let apart = frechet(&ct, &co);
    for n in [2000, 10000] {
        let cloud = curve_of(&points_on(&torus, n, 7));
        let d = frechet(&cloud, &ct);
        eprintln!("{n} points: {d} to its surface, {apart} between the surfaces");
        assert!(d < apart, "{n} points: {d} vs {apart} to the other torus");
        assert!(d < frechet(&cloud, &co));
    }
}

#[test]
fn cloud_curves_ignore_order_motion_and_scale() {
    let cloud = points_on(&synth::jitter(&synth::icosphere(3), 0.05, 2), 3000, 3);
    let base = curve_of(&cloud);
    let mut shuffled = cloud.vertices.clone();
    use rand::seq::SliceRandom;
    shuffled.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
    let moved = synth::transform(
        &Mesh::from_points(shuffled).unwrap(),
        synth::rotation([0.3, -1.0, 0.5], 1.1),
        7.5,
        [3.0, -2.0, 10.0],
    );
    let c = curve_of(&moved);
    let (dx, df) = common::max_diff(&base, &c);
    assert!(dx < 1e-6 && df < 1e-6, "dx {dx} dF {df}");
}

#[test]
fn the_cli_takes_a_cloud() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("ball.xyz");
    write::save(&points_on(&synth::icosphere(3), 2000, 5), &p).unwrap();
    let out = dir.path().join("ball.json");
    TestCommand::new([
        "curve".as_ref(),
        p.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ])
    .ok();
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(rec["n_faces"], 0);
    assert_eq!(rec["n_vertices"], 2000);
    assert_eq!(rec["F"].as_array().unwrap().len(), 100);
    // A cloud of one line has no neighbourhood triangles: one clear error line, exit 1.
    let line = dir.path().join("line.xyz");
    let pts: String = (0..50).map(|i| format!("{i} 0 0\n")).collect();
    std::fs::write(&line, pts).unwrap();
    let r = TestCommand::new(["curve".as_ref(), line.as_os_str()]).expect(1);
    assert!(
        r.stderr.contains("line.xyz") && r.stderr.contains("no neighbourhood triangle"),
        "{}",
        r.stderr
    );
}

/// `wdd ingest` of a mesh beside a cloud warns, once, that vertex weights count differently
/// sampled points, and says what compares the surfaces; with area weights it does not.
#[test]
fn ingest_warns_when_clouds_and_meshes_mix_under_vertex_weights() {
    let dir = tempfile::tempdir().unwrap();
    let sphere = synth::icosphere(3);
    write::save(&sphere, &dir.path().join("ball.off")).unwrap();
    write::save(&points_on(&sphere, 1500, 2), &dir.path().join("scan.xyz")).unwrap();
    let ingest = |extra: &[&str]| {
        let mut args = vec![
            "ingest".to_string(),
            dir.path().to_str().unwrap().into(),
            "--no-cache".into(),
            "--k".into(),
            "20".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        TestCommand::new(args).expect(0).stderr
    };
    let vertex = ingest(&[]);
    let warned = |e: &str| e.matches("1 point cloud and 1 mesh under").count();
    assert_eq!(warned(&vertex), 1, "{vertex}");
    assert!(vertex.contains("--pair-weights area"), "{vertex}");
    let area = ingest(&["--pair-weights", "area"]);
    assert_eq!(warned(&area), 0, "{area}");
}
