//! SPEC §4 invariances, to 1e-6 on every `x_i` and `F_i`: rigid motion, uniform scale,
//! vertex/face order and eigenvector signs; and near-invariance to bending and remeshing,
//! with the margins stated against a change of shape.

mod common;

use common::{compute, curve, max_diff};
use wdd::config::Config;
use wdd::curve::{distance, DistanceKind, GroundMetric};
use wdd::embed::{self, FilterKind};
use wdd::histogram;
use wdd::mesh::synth;

fn base() -> wdd::mesh::Mesh {
    // A torus jittered so that no eigenvalue is repeated.
    synth::jitter(&synth::torus(2.0, 0.7, 48, 20), 0.02, 11)
}

#[test]
fn rigid_motion_scale_and_order_change_nothing() {
    let m = base();
    // The z-scored and mean axes, so that x is tested too (on the unit axis x is fixed).
    let axes = [wdd::curve::Axis::Zscore, wdd::curve::Axis::Mean];
    for (filter, axis) in [FilterKind::Wave, FilterKind::Commute, FilterKind::Heat]
        .into_iter()
        .flat_map(|f| axes.map(|a| (f, a)))
    {
        let mut cfg = Config::default();
        cfg.embedding.filter = filter;
        cfg.curve.axis = axis;
        let c0 = curve(&m, &cfg);
        let r = synth::rotation([0.3, -1.0, 0.6], 1.1);
        let moved = synth::transform(&m, r, 1.0, [4.0, -7.0, 2.5]);
        let scaled = synth::transform(&m, synth::rotation([0.0, 0.0, 1.0], 0.0), 3.7, [0.0; 3]);
        let permuted = synth::permute(&m, 99);
        for (what, mm) in [
            ("rigid", moved),
            ("scale 3.7", scaled),
            ("permutation", permuted),
        ] {
            let (dx, df) = max_diff(&c0, &curve(&mm, &cfg));
            assert!(
                dx < 1e-6 && df < 1e-6,
                "{filter:?} {axis:?} {what}: dx {dx:e}, dF {df:e}"
            );
        }
    }
}

#[test]
fn eigenvector_signs_change_nothing() {
    let m = base();
    let mut cfg = Config::default();
    cfg.curve.axis = wdd::curve::Axis::Zscore;
    let c = compute(&m, &cfg);
    let mut flipped = c.basis.clone();
    let n = flipped.n;
    for (i, chunk) in flipped.vectors.to_mut().chunks_mut(n).enumerate() {
        if i % 2 == 1 || i % 7 == 0 {
            chunk.iter_mut().for_each(|v| *v = -*v);
        }
    }
    let emb = embed::embed(&flipped, &cfg.embedding).unwrap();
    let h = histogram::histogram(&emb, &cfg.histogram).unwrap();
    let c2 = wdd::curve::curve(&h, cfg.curve.axis);
    let (dx, df) = max_diff(&c.curve, &c2);
    assert!(dx < 1e-6 && df < 1e-6, "dx {dx:e}, dF {df:e}");
}

#[test]
fn bending_and_remeshing_move_the_curve_far_less_than_changing_the_shape() {
    use wdd::curve::Axis;
    for (axis, distance) in [
        (Axis::Unit, DistanceKind::Frechet),
        (Axis::Zscore, DistanceKind::Frechet),
        (Axis::Mean, DistanceKind::Wasserstein),
    ] {
        let mut cfg = Config::default();
        cfg.curve.axis = axis;
        cfg.curve.distance = distance;
        margins(&cfg);
    }
}

fn margins(cfg: &Config) {
    let cfg = cfg.clone();
    let g = GroundMetric::default();
    let kind = cfg.curve.distance;
    let d = |a: &wdd::curve::Curve, b: &wdd::curve::Curve| distance(a, b, kind, g);
    // A developable bend: a strip rolled into an arc. The surface is isometric; the mesh's
    // chords shorten by at most ~1e-3 relative, so the curve moves by about that much.
    let strip = synth::strip(4.0, 1.0, 60, 15);
    let c_strip = curve(&strip, &cfg);
    let c_bent = curve(&synth::bend_x(&strip, 2.5), &cfg);
    let (dx, df) = max_diff(&c_strip, &c_bent);
    eprintln!("strip bend: max |dx| {dx:.2e}, max |dF| {df:.2e}");
    assert!(
        dx < 1e-3 && df < 1e-3,
        "developable bend: dx {dx:e}, dF {df:e}"
    );
    // Near-isometries of a tube: bending its axis, and a finer mesh of the same surface.
    let tube = curve(&synth::tube(5.0, 0.4, 60, 20, 0.0), &cfg);
    let tube_bent = curve(&synth::tube(5.0, 0.4, 60, 20, 1.5), &cfg);
    let tube_fine = curve(&synth::tube(5.0, 0.4, 90, 30, 0.0), &cfg);
    let sphere = curve(&synth::icosphere(4), &cfg);
    let torus = curve(&synth::torus(2.0, 0.6, 60, 24), &cfg);
    let bend = d(&tube, &tube_bent);
    let remesh = d(&tube, &tube_fine);
    let other = d(&tube, &torus)
        .min(d(&tube, &sphere))
        .min(d(&tube, &c_strip));
    let sphere_torus = d(&sphere, &torus);
    eprintln!("{:?} {kind:?} tube: bend {bend:.4}, remesh {remesh:.4}; nearest other shape {other:.4}; sphere-torus {sphere_torus:.4}", cfg.curve.axis);
    assert!(bend < 0.5 * other, "bend {bend} vs other {other}");
    assert!(remesh < 0.5 * other, "remesh {remesh} vs other {other}");
    assert!(sphere_torus > 4.0 * bend.max(remesh));
}
