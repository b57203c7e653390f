//! The Laplacian of a point cloud, after Sharp & Crane, "A Laplacian for Nonmanifold Triangle
//! Meshes" (SGP 2020, §5) and robust-laplacian's `point_cloud_laplacian`.
//!
//! Each point `p` with its `k` nearest neighbours (a k-d tree, `kiddo`) gets a tangent plane:
//! the normal is the least principal direction of the neighbours' offsets `q - p` (the smallest
//! eigenvector of `Σ (q-p)(q-p)ᵀ`). The neighbourhood is projected onto the plane and
//! triangulated (2-D Delaunay, `spade`); the triangles around `p` (its fan) are kept. The union
//! of all fans, in which most triangles appear three times, once per corner, goes through the
//! robust mesh Laplacian ([`super::robust`]), and the result is divided by 3.
//!
//! Two choices differ from robust-laplacian 1.1.0, which estimates normals from offsets to
//! `sum(neighbours) / (k + 1)` in absolute coordinates (so its operators change when the cloud
//! is translated) and triangulates by an angular sweep with tolerances: here the offsets are
//! to the point itself and the fan is the exact Delaunay one, so the operators are invariant to
//! rigid motion, scale and point order (docs/robustness.md has the measured differences).
//!
//! Degenerate neighbourhoods never panic: a neighbour on top of `p` is nudged by `1e-6` of the
//! neighbourhood's radius (as the reference does), coincident neighbours are merged by the
//! triangulation, a collinear neighbourhood simply has no fan. A point in no triangle at all
//! has no mass, which [`cloud_operators`] reports as an error.

use super::robust::{self, RobustReport};
use crate::mesh::{cross, dot, norm, sub};
use rayon::prelude::*;
use spade::{DelaunayTriangulation, Point2, Triangulation};
use sprs::CsMat;
use std::num::NonZeroUsize;

/// The neighbours each point's tangent plane and fan are built from (robust-laplacian's
/// default).
pub const DEFAULT_NEIGHBOURS: usize = 30;

/// What the point-cloud construction did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CloudReport {
    /// Triangles in the union of the fans (with repeats).
    pub fan_triangles: usize,
    /// Points whose own fan was empty (a collinear or degenerate neighbourhood).
    pub empty_fans: usize,
    /// The robust Laplacian of the union.
    pub robust: RobustReport,
}

/// The union of the points' fans: triangles as indices into `points` (see the module docs).
pub fn fan_triangles(points: &[[f64; 3]], neighbours: usize) -> (Vec<[u32; 3]>, usize) {
    let n = points.len();
    let k = neighbours.min(n.saturating_sub(1));
    if k < 2 {
        return (Vec::new(), n);
    }
    let tree = match kiddo::ImmutableKdTree::<f64, 3>::new_from_slice(points) {
        Ok(t) => t,
        Err(_) => return (Vec::new(), n),
    };
    let fans: Vec<Vec<[u32; 3]>> = (0..n)
        .into_par_iter()
        .map(|i| {
            // k + 1 nearest, the point itself (or a duplicate of it) among them; drop i.
            let found = tree
                .query(&points[i])
                .nearest_n::<kiddo::SquaredEuclidean<f64>>(
                    NonZeroUsize::new(k + 1).expect("k + 1 > 0"),
                )
                .execute();
            let mut near: Vec<u32> = Vec::with_capacity(k + 1);
            near.push(i as u32);
            near.extend(
                found
                    .iter()
                    .map(|r| r.item)
                    .filter(|&j| j as usize != i)
                    .take(k),
            );
            fan(points, &near)
        })
        .collect();
    let empty = fans.iter().filter(|f| f.is_empty()).count();
    (fans.into_iter().flatten().collect(), empty)
}

/// The Delaunay fan of `near[0]` among `near` (the point first, then its neighbours by
/// distance), projected on their tangent plane; triangles in global indices, counterclockwise
/// in the plane's frame.
fn fan(points: &[[f64; 3]], near: &[u32]) -> Vec<[u32; 3]> {
    let p = points[near[0] as usize];
    let offsets: Vec<[f64; 3]> = near.iter().map(|&j| sub(points[j as usize], p)).collect();
    let Some(normal) = least_direction(&offsets[1..]) else {
        return Vec::new();
    };
    let (u, v) = tangent_basis(normal);
    let mut coords: Vec<[f64; 2]> = offsets.iter().map(|d| [dot(u, *d), dot(v, *d)]).collect();
    let radius = norm([
        coords[coords.len() - 1][0],
        coords[coords.len() - 1][1],
        0.0,
    ]);
    for c in coords.iter_mut().skip(1) {
        if norm([c[0], c[1], 0.0]) < 1e-6 * radius {
            c[0] += 1e-6 * radius;
        }
    }
    let mut t: DelaunayTriangulation<Point2<f64>> = DelaunayTriangulation::new();
    // Slot of each triangulation vertex (coincident points merge into the first).
    let mut slot: Vec<usize> = Vec::with_capacity(coords.len());
    for (s, c) in coords.iter().enumerate() {
        match t.insert(Point2::new(c[0], c[1])) {
            Ok(h) if h.index() == slot.len() => slot.push(s),
            Ok(_) => {}
            Err(_) if s == 0 => return Vec::new(),
            Err(_) => {}
        }
    }
    if slot.first() != Some(&0) {
        return Vec::new();
    }
    let mut out = Vec::new();
    for f in t.inner_faces() {
        let vs = f.vertices().map(|h| slot[h.fix().index()]);
        if let Some(r) = vs.iter().position(|&s| s == 0) {
            // Counterclockwise from the centre.
            let (a, b) = (vs[(r + 1) % 3], vs[(r + 2) % 3]);
            out.push([near[0], near[a], near[b]]);
        }
    }
    out
}

/// The unit eigenvector of the least eigenvalue of `Σ d dᵀ` (the least principal direction of
/// the offsets `d`), `None` when the offsets are all zero or not finite.
fn least_direction(offsets: &[[f64; 3]]) -> Option<[f64; 3]> {
    let mut c = faer::Mat::<f64>::zeros(3, 3);
    for d in offsets {
        for r in 0..3 {
            for s in 0..3 {
                c[(r, s)] += d[r] * d[s];
            }
        }
    }
    if !(0..3).all(|r| c[(r, r)].is_finite()) || (0..3).all(|r| c[(r, r)] == 0.0) {
        return None;
    }
    let eig = c.self_adjoint_eigen(faer::Side::Lower).ok()?;
    // Eigenvalues ascending: the first column.
    let u = eig.U();
    let n = [u[(0, 0)], u[(1, 0)], u[(2, 0)]];
    let l = norm(n);
    (l > 0.0 && l.is_finite()).then(|| n.map(|x| x / l))
}

/// Two unit vectors spanning the plane normal to the unit vector `n`.
fn tangent_basis(n: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let t = if n[0].abs() > 0.9 {
        [0.0, 1.0, 0.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let u = cross(t, n);
    let l = norm(u);
    let u = u.map(|x| x / l);
    (u, cross(n, u))
}

/// `L` and the diagonal of `M` of a point cloud (see the module docs), or the points that
/// ended in no triangle.
pub fn cloud_operators(
    points: &[[f64; 3]],
    neighbours: usize,
    mollify_factor: f64,
) -> (CsMat<f64>, Vec<f64>, Vec<[u32; 3]>, CloudReport) {
    let (faces, empty_fans) = fan_triangles(points, neighbours);
    let (l, m, robust) = robust::operators_scaled(points, &faces, mollify_factor, 0.5 / 3.0);
    let report = CloudReport {
        fan_triangles: faces.len(),
        empty_fans,
        robust,
    };
    (l, m, faces, report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::synth;

    #[test]
    fn a_sampled_sphere_has_fans_and_its_area() {
        let m = synth::icosphere(3);
        let (l, mass, faces, report) = cloud_operators(&m.vertices, 12, 1e-5);
        assert_eq!(report.empty_fans, 0);
        assert!(faces.len() >= 3 * m.faces.len() / 2, "{}", faces.len());
        // The union of fans covers the sphere about three times: a third of it is near 4π.
        let area: f64 = mass.iter().sum();
        assert!(
            (area - 4.0 * std::f64::consts::PI).abs() < 0.05 * area,
            "{area}"
        );
        assert!(mass.iter().all(|&x| x > 0.0));
        assert!(l
            .iter()
            .filter(|(_, (i, j))| i != j)
            .all(|(&v, _)| v <= 0.0));
    }

    #[test]
    fn degenerate_neighbourhoods_do_not_panic() {
        // Collinear points, duplicates and a lone far point.
        let mut pts: Vec<[f64; 3]> = (0..20).map(|i| [i as f64, 0.0, 0.0]).collect();
        pts.extend((0..5).map(|_| [3.0, 0.0, 0.0]));
        pts.push([100.0, 100.0, 100.0]);
        let (_, empty) = fan_triangles(&pts, 8);
        assert!(empty > 0);
        // Duplicated points of a sphere get fans through the nudge.
        let m = synth::icosphere(2);
        let mut pts = m.vertices.clone();
        pts.extend_from_slice(&m.vertices[..10]);
        let (_, mass, _, report) = cloud_operators(&pts, 10, 1e-5);
        assert_eq!(report.empty_fans, 0);
        assert!(mass.iter().all(|&x| x > 0.0));
        // Too few points for a neighbourhood.
        assert_eq!(fan_triangles(&pts[..2], 30).0.len(), 0);
        assert_eq!(fan_triangles(&[], 30).0.len(), 0);
    }

    /// The union of fans holds up to three coincident copies of each triangle; shuffling the
    /// points reorders them, which must not change the operators (see `robust::stack_key`).
    #[test]
    fn shuffled_points_give_the_same_operators() {
        use rand::seq::SliceRandom;
        use rand::SeedableRng;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let m = synth::jitter(&synth::icosphere(3), 0.05, 2);
        let pts = crate::baselines::surface_points(&m, 3000, &mut rng);
        let mut perm: Vec<usize> = (0..pts.len()).collect();
        perm.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
        let shuffled: Vec<[f64; 3]> = perm.iter().map(|&i| pts[i]).collect();
        let (l, mass, _, _) = cloud_operators(&pts, 30, 1e-5);
        let (l2, mass2, _, _) = cloud_operators(&shuffled, 30, 1e-5);
        let scale = l.diag().data().iter().fold(0.0f64, |a, &b| a.max(b));
        for (k, &i) in perm.iter().enumerate() {
            assert!((mass2[k] - mass[i]).abs() < 1e-12 * mass[i]);
        }
        let mut at = vec![0usize; perm.len()];
        for (k, &i) in perm.iter().enumerate() {
            at[i] = k;
        }
        assert_eq!(l.nnz(), l2.nnz());
        for (&v, (i, j)) in l.iter() {
            let w = l2.get(at[i], at[j]).copied().unwrap_or(0.0);
            assert!((v - w).abs() < 1e-10 * scale, "L[{i},{j}] {v} vs {w}");
        }
    }
}
