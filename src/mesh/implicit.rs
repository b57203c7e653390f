//! Closed surfaces of solids given by signed distance functions (tapered capsules, rounded
//! boxes, capped cylinders, tori; smooth unions, differences), meshed by naive surface nets
//! (`fast-surface-nets`). This is how `wdd demo --hard` builds class-level collections of
//! *different objects of one kind* (four-legged animals, figures, chairs, tables, cups,
//! bottles) in code, with no data licence to worry about: a solid is a function, one grid
//! spacing is one resolution, and the mesh is the largest connected piece of its zero set.

use super::{component_labels, Mesh, MeshErrorKind};
use fast_surface_nets::ndshape::{RuntimeShape, Shape};
use fast_surface_nets::{surface_nets, SurfaceNetsBuffer};
use rayon::prelude::*;

/// A point or vector.
pub type V = [f64; 3];

fn sub(a: V, b: V) -> V {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V, b: V) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn len(a: V) -> f64 {
    dot(a, a).sqrt()
}

/// Signed distance to the capsule around segment `a`-`b` whose radius goes linearly from
/// `ra` to `rb` (exact for equal radii; for a taper a bound good enough to mesh by).
pub fn capsule(p: V, a: V, b: V, ra: f64, rb: f64) -> f64 {
    let (pa, ba) = (sub(p, a), sub(b, a));
    let t = (dot(pa, ba) / dot(ba, ba).max(1e-300)).clamp(0.0, 1.0);
    let q = [pa[0] - t * ba[0], pa[1] - t * ba[1], pa[2] - t * ba[2]];
    len(q) - (ra + t * (rb - ra))
}

/// Signed distance to the axis-aligned box of centre `c` and half sizes `half`, its edges
/// rounded by `r` (`r` < every half size).
pub fn round_box(p: V, c: V, half: V, r: f64) -> f64 {
    let q: Vec<f64> = (0..3).map(|i| (p[i] - c[i]).abs() - half[i] + r).collect();
    let outside = [q[0].max(0.0), q[1].max(0.0), q[2].max(0.0)];
    len(outside) + q[0].max(q[1]).max(q[2]).min(0.0) - r
}

/// Signed distance to the solid cylinder of axis `z` through `c`, `radius`, from
/// `c.z - half_height` to `c.z + half_height`.
pub fn cylinder_z(p: V, c: V, radius: f64, half_height: f64) -> f64 {
    let d = [
        ((p[0] - c[0]).hypot(p[1] - c[1])) - radius,
        (p[2] - c[2]).abs() - half_height,
    ];
    d[0].max(d[1]).min(0.0) + d[0].max(0.0).hypot(d[1].max(0.0))
}

/// Signed distance to the torus in the `x`-`z` plane (axis `y`) centred at `c`.
pub fn torus_y(p: V, c: V, big_r: f64, r: f64) -> f64 {
    let q = sub(p, c);
    (q[0].hypot(q[2]) - big_r).hypot(q[1]) - r
}

/// Polynomial smooth minimum (a union whose seams are rounded over a width `k`).
pub fn smooth_union(a: f64, b: f64, k: f64) -> f64 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// The solid `a` without the solid `b`, its new edges rounded over `k`.
pub fn smooth_difference(a: f64, b: f64, k: f64) -> f64 {
    -smooth_union(-a, b, k)
}

/// The surface of `{p : sdf(p) < 0}` inside the box `lo`..`hi`, sampled every `cell`: the
/// surface-nets mesh of the samples (one vertex per grid cell the surface crosses, two
/// triangles per crossed grid edge), its largest connected component, in world coordinates.
/// The solid must lie inside the box; a one-cell margin of outside samples is added so the
/// surface closes. Also returns the share of the surface's triangles the mesh kept (below 1
/// when the solid falls apart at this spacing, or has several pieces).
pub fn mesh(
    sdf: impl Fn(V) -> f64 + Sync,
    lo: V,
    hi: V,
    cell: f64,
) -> Result<(Mesh, f64), MeshErrorKind> {
    let origin = lo.map(|c| c - 2.0 * cell);
    let dims: [u32; 3] = std::array::from_fn(|i| ((hi[i] - lo[i]) / cell).ceil() as u32 + 5);
    let shape = RuntimeShape::<u32, 3>::new(dims);
    let samples: Vec<f32> = (0..shape.size())
        .into_par_iter()
        .map(|i| {
            let g = shape.delinearize(i);
            let on_border = (0..3).any(|k| g[k] == 0 || g[k] == dims[k] - 1);
            let p = std::array::from_fn(|k| origin[k] + g[k] as f64 * cell);
            // The outermost samples are outside whatever the function says, so the mesh closes.
            if on_border {
                cell as f32
            } else {
                (sdf(p) / cell) as f32
            }
        })
        .collect();
    let mut buffer = SurfaceNetsBuffer::default();
    surface_nets(
        &samples,
        &shape,
        [0; 3],
        [dims[0] - 1, dims[1] - 1, dims[2] - 1],
        &mut buffer,
    );
    let faces: Vec<[u32; 3]> = buffer
        .indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .filter(|t| t[0] != t[1] && t[1] != t[2] && t[0] != t[2])
        .collect();
    if faces.is_empty() {
        return Err(MeshErrorKind::NoFaces {
            detail: " (the solid has no surface in the box)".into(),
        });
    }
    let n = buffer.positions.len();
    let (label, count) = component_labels(n, faces.iter().copied());
    let mut size = vec![0usize; count];
    for t in &faces {
        size[label[t[0] as usize] as usize] += 1;
    }
    let keep = (0..count)
        .max_by_key(|&c| (size[c], usize::MAX - c))
        .unwrap() as u32;
    let mut index = vec![u64::MAX; n];
    let mut vertices = Vec::new();
    let mut kept = Vec::new();
    for t in faces.iter().filter(|t| label[t[0] as usize] == keep) {
        kept.push(t.map(|v| {
            let v = v as usize;
            if index[v] == u64::MAX {
                index[v] = vertices.len() as u64;
                let p = buffer.positions[v];
                vertices.push(std::array::from_fn(|k| origin[k] + p[k] as f64 * cell));
            }
            index[v]
        }));
    }
    let share = kept.len() as f64 / faces.len() as f64;
    Ok((Mesh::from_arrays(vertices, &kept)?, share))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sphere_meshes_closed_with_its_area() {
        let r = 1.0;
        let (m, share) = mesh(|p| len(p) - r, [-r; 3], [r; 3], 0.05).unwrap();
        assert_eq!(share, 1.0);
        let (b, nm) = m.edge_counts();
        assert_eq!((b, nm), (0, 0), "closed and edge-manifold");
        let area = m.area();
        let exact = 4.0 * std::f64::consts::PI * r * r;
        assert!((area / exact - 1.0).abs() < 0.02, "area {area} vs {exact}");
        // Euler characteristic of a sphere.
        let e = m.faces.len() * 3 / 2;
        assert_eq!(m.vertices.len() as i64 - e as i64 + m.faces.len() as i64, 2);
    }

    #[test]
    fn a_torus_has_genus_one_and_only_the_largest_piece_is_kept() {
        let sdf = |p: V| {
            let t = torus_y(p, [0.0; 3], 1.0, 0.3);
            // A separate small ball far away: dropped.
            t.min(len(sub(p, [2.5, 0.0, 0.0])) - 0.2)
        };
        let (m, share) = mesh(sdf, [-1.4, -0.4, -1.4], [2.8, 0.4, 1.4], 0.04).unwrap();
        assert!(share > 0.9 && share < 1.0, "{share}");
        let e = m.faces.len() * 3 / 2;
        assert_eq!(m.vertices.len() as i64 - e as i64 + m.faces.len() as i64, 0);
        assert!(m.vertices.iter().all(|v| v[0] < 2.0));
        assert_eq!(m.components().1, 1);
    }

    #[test]
    fn primitives_are_distances() {
        // On the surface, zero; inside negative; a known outside distance.
        assert!(
            capsule([0.0, 0.5, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.5, 0.5).abs() < 1e-12
        );
        assert!(
            (capsule([3.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.5, 0.5) - 1.5).abs()
                < 1e-12
        );
        assert!((round_box([2.0, 0.0, 0.0], [0.0; 3], [1.0; 3], 0.1) - 1.0).abs() < 1e-12);
        assert!(round_box([0.0; 3], [0.0; 3], [1.0; 3], 0.1) < 0.0);
        assert!((cylinder_z([0.0, 0.0, 3.0], [0.0; 3], 1.0, 1.0) - 2.0).abs() < 1e-12);
        assert!((torus_y([1.3, 0.0, 0.0], [0.0; 3], 1.0, 0.3)).abs() < 1e-12);
        assert!(smooth_union(0.0, 5.0, 0.1) == 0.0 && smooth_union(0.0, 0.0, 0.1) < 0.0);
        assert!(smooth_difference(-1.0, 5.0, 0.1) == -1.0);
    }
}
