//! Synthetic meshes with known geometry (icosphere, torus, strips) and the rigid, scaling and
//! reordering transforms the invariance tests, benchmarks and the demo apply to them.

use super::Mesh;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::f64::consts::PI;

/// Unit icosphere: an icosahedron subdivided `subdivisions` times, projected on the sphere
/// (`10 * 4^s + 2` vertices: 642, 2562, 10242, 40962, 163842).
pub fn icosphere(subdivisions: u32) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ];
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let unit = |p: [f64; 3]| {
        let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        [p[0] / n, p[1] / n, p[2] / n]
    };
    for p in &mut v {
        *p = unit(*p);
    }
    for _ in 0..subdivisions {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut nf = Vec::with_capacity(f.len() * 4);
        let mut midpoint = |a: u32, b: u32, v: &mut Vec<[f64; 3]>| {
            let key = (a.min(b), a.max(b));
            *mid.entry(key).or_insert_with(|| {
                let (pa, pb) = (v[a as usize], v[b as usize]);
                v.push(unit([
                    (pa[0] + pb[0]) / 2.0,
                    (pa[1] + pb[1]) / 2.0,
                    (pa[2] + pb[2]) / 2.0,
                ]));
                (v.len() - 1) as u32
            })
        };
        for &[a, b, c] in &f {
            let ab = midpoint(a, b, &mut v);
            let bc = midpoint(b, c, &mut v);
            let ca = midpoint(c, a, &mut v);
            nf.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        f = nf;
    }
    Mesh {
        vertices: v,
        faces: f,
    }
}

/// Torus with major radius `big_r`, minor radius `r`, `nu` segments around the axis and `nv`
/// around the tube.
pub fn torus(big_r: f64, r: f64, nu: usize, nv: usize) -> Mesh {
    let mut vertices = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = 2.0 * PI * i as f64 / nu as f64;
        for j in 0..nv {
            let w = 2.0 * PI * j as f64 / nv as f64;
            let rr = big_r + r * w.cos();
            vertices.push([rr * u.cos(), rr * u.sin(), r * w.sin()]);
        }
    }
    Mesh {
        vertices,
        faces: ring_faces(nu, nv, nu),
    }
}

/// Flat rectangular strip `[0, length] x [0, width]` in the plane z = 0, `nu x nv` quads, each
/// split along alternating diagonals.
pub fn strip(length: f64, width: f64, nu: usize, nv: usize) -> Mesh {
    let mut vertices = Vec::with_capacity((nu + 1) * (nv + 1));
    for i in 0..=nu {
        for j in 0..=nv {
            vertices.push([
                length * i as f64 / nu as f64,
                width * j as f64 / nv as f64,
                0.0,
            ]);
        }
    }
    let id = |i: usize, j: usize| (i * (nv + 1) + j) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            if (i + j) % 2 == 0 {
                faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            } else {
                faces.push([id(i, j), id(i + 1, j), id(i, j + 1)]);
                faces.push([id(i + 1, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
    }
    Mesh { vertices, faces }
}

/// Bends a strip lying in z = 0 along x into a circular arc of total angle `angle` (radians):
/// an isometry of the surface, so intrinsic quantities do not change.
pub fn bend_x(mesh: &Mesh, angle: f64) -> Mesh {
    if angle.abs() < 1e-12 {
        return mesh.clone();
    }
    let (lo, hi) = mesh
        .vertices
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), v| (a.min(v[0]), b.max(v[0])));
    let radius = (hi - lo) / angle;
    let vertices = mesh
        .vertices
        .iter()
        .map(|v| {
            let th = (v[0] - lo) / radius;
            [
                lo + radius * th.sin(),
                v[1],
                radius * (1.0 - th.cos()) + v[2],
            ]
        })
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}

/// Open tube of `length` and `radius` around a centreline bent into an arc of total angle
/// `bend` (0 = straight), `nu` rings of `nv` vertices. Bending is near-isometric for
/// `radius` much smaller than the bend radius.
pub fn tube(length: f64, radius: f64, nu: usize, nv: usize, bend: f64) -> Mesh {
    let frames: Vec<([f64; 3], f64)> = (0..=nu)
        .map(|i| {
            let s = length * i as f64 / nu as f64;
            if bend.abs() < 1e-12 {
                ([s, 0.0, 0.0], 0.0)
            } else {
                let big_r = length / bend;
                let th = s / big_r;
                ([big_r * th.sin(), 0.0, big_r * (1.0 - th.cos())], th)
            }
        })
        .collect();
    sweep(&frames, radius, nv)
}

/// Rings of `nv` vertices of `radius` around a centreline in the x-z plane, given as
/// (centre, heading angle) per ring, joined by triangles into an open tube.
fn sweep(frames: &[([f64; 3], f64)], radius: f64, nv: usize) -> Mesh {
    let mut vertices = Vec::with_capacity(frames.len() * nv);
    for &(c, th) in frames {
        let nrm = [-th.sin(), 0.0, th.cos()];
        for j in 0..nv {
            let w = 2.0 * PI * j as f64 / nv as f64;
            vertices.push([
                c[0] + radius * w.cos() * nrm[0],
                c[1] + radius * w.sin(),
                c[2] + radius * w.cos() * nrm[2],
            ]);
        }
    }
    let nu = frames.len() - 1;
    Mesh {
        vertices,
        faces: ring_faces(nu, nv, nu + 1),
    }
}

/// An articulated limb: an open tube of `radius` whose centreline is straight except at
/// joints, where it turns by `angles[j]` over an arc of length `joint` centred at arc length
/// `joints[j]`; `nu` rings of `nv` vertices. Posing the joints differently is near-isometric
/// (the surface stretches by about `radius * curvature` at a joint).
pub fn limb(
    length: f64,
    radius: f64,
    joints: &[f64],
    angles: &[f64],
    joint: f64,
    nu: usize,
    nv: usize,
) -> Mesh {
    assert_eq!(joints.len(), angles.len());
    let curvature = |s: f64| -> f64 {
        joints
            .iter()
            .zip(angles)
            .filter(|(c, _)| (s - **c).abs() <= joint / 2.0)
            .map(|(_, a)| a / joint)
            .sum()
    };
    // Integrate the heading and the centreline with small steps.
    let steps = nu * 16;
    let h = length / steps as f64;
    let (mut th, mut c) = (0.0f64, [0.0f64, 0.0, 0.0]);
    let mut frames = Vec::with_capacity(nu + 1);
    for i in 0..=steps {
        if i % 16 == 0 {
            frames.push((c, th));
        }
        let s = i as f64 * h;
        let k1 = curvature(s);
        let k2 = curvature(s + h);
        let th_mid = th + 0.25 * h * (k1 + k2);
        c = [c[0] + h * th_mid.cos(), 0.0, c[2] + h * th_mid.sin()];
        th += 0.5 * h * (k1 + k2);
    }
    sweep(&frames, radius, nv)
}

/// Triangles joining `nu` consecutive pairs of rings of `nv` vertices (ring `i` holds vertices
/// `i * nv ..`), closed around each ring; ring indices wrap modulo `rings` (`nu` for a closed
/// torus, `nu + 1` for an open tube).
fn ring_faces(nu: usize, nv: usize, rings: usize) -> Vec<[u32; 3]> {
    let id = |i: usize, j: usize| ((i % rings) * nv + (j % nv)) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    faces
}

/// Rotation matrix for `angle` radians about `axis`.
pub fn rotation(axis: [f64; 3], angle: f64) -> [[f64; 3]; 3] {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let [x, y, z] = axis.map(|a| a / n);
    let (s, c) = angle.sin_cos();
    let t = 1.0 - c;
    [
        [t * x * x + c, t * x * y - s * z, t * x * z + s * y],
        [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
        [t * x * z - s * y, t * y * z + s * x, t * z * z + c],
    ]
}

/// Applies `p -> scale * R p + t` to every vertex.
pub fn transform(mesh: &Mesh, r: [[f64; 3]; 3], scale: f64, t: [f64; 3]) -> Mesh {
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| {
            let mut q = [0.0; 3];
            for i in 0..3 {
                q[i] = scale * (r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2]) + t[i];
            }
            q
        })
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}

/// Randomly renumbers vertices and reorders faces (and rotates each face's corners).
pub fn permute(mesh: &Mesh, seed: u64) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = mesh.vertices.len();
    let mut perm: Vec<u32> = (0..n as u32).collect();
    perm.shuffle(&mut rng);
    let mut vertices = vec![[0.0; 3]; n];
    for (old, &new) in perm.iter().enumerate() {
        vertices[new as usize] = mesh.vertices[old];
    }
    let mut faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .map(|f| {
            let g = f.map(|i| perm[i as usize]);
            let k = rng.gen_range(0..3);
            [g[k], g[(k + 1) % 3], g[(k + 2) % 3]]
        })
        .collect();
    faces.shuffle(&mut rng);
    Mesh { vertices, faces }
}

/// Moves every vertex by a uniform random offset in `[-amplitude, amplitude]^3`.
pub fn jitter(mesh: &Mesh, amplitude: f64, seed: u64) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let vertices = mesh
        .vertices
        .iter()
        .map(|p| p.map(|c| c + amplitude * (2.0 * rng.gen::<f64>() - 1.0)))
        .collect();
    Mesh {
        vertices,
        faces: mesh.faces.clone(),
    }
}

/// The holes of a partial scan: removes every face with a corner within `radius` (a fraction
/// of the bounding-box diagonal) of each of `holes` random vertices, then the vertices no face
/// uses, and keeps the largest connected piece.
pub fn punch_holes(mesh: &Mesh, holes: usize, radius: f64, seed: u64) -> Mesh {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for v in &mesh.vertices {
        for k in 0..3 {
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    let r = radius * (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt();
    let centres: Vec<[f64; 3]> = (0..holes)
        .map(|_| mesh.vertices[rng.gen_range(0..mesh.vertices.len())])
        .collect();
    let inside = |v: &[f64; 3]| {
        centres
            .iter()
            .any(|c| (0..3).map(|k| (v[k] - c[k]).powi(2)).sum::<f64>() < r * r)
    };
    let cut: Vec<bool> = mesh.vertices.iter().map(inside).collect();
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .filter(|f| !f.iter().any(|&i| cut[i as usize]))
        .copied()
        .collect();
    let (label, count) = super::component_labels(mesh.vertices.len(), faces.iter().copied());
    let mut size = vec![0usize; count];
    for f in &faces {
        size[label[f[0] as usize] as usize] += 1;
    }
    let keep = (0..count)
        .max_by_key(|&c| (size[c], usize::MAX - c))
        .unwrap_or(0) as u32;
    let mut index = vec![u32::MAX; mesh.vertices.len()];
    let mut vertices = Vec::new();
    let faces = faces
        .iter()
        .filter(|f| label[f[0] as usize] == keep)
        .map(|f| {
            f.map(|i| {
                if index[i as usize] == u32::MAX {
                    index[i as usize] = vertices.len() as u32;
                    vertices.push(mesh.vertices[i as usize]);
                }
                index[i as usize]
            })
        })
        .collect();
    Mesh { vertices, faces }
}

/// Uneven sampling, as meshes from different sources have: every face whose centroid `c` has
/// `dot(c - centroid, dir) > offset` (`dir` a unit vector, `offset` in units of the bounding
/// box's half diagonal) is split into four at its edges' midpoints, and the faces beside them
/// into two or three so the mesh stays conforming (red-green refinement: an edge is split when a
/// face on either side is refined). The surface, its area and its topology do not change; the
/// vertex density on that side becomes four times the other's.
pub fn refine_side(mesh: &Mesh, dir: [f64; 3], offset: f64) -> Mesh {
    let n = mesh.vertices.len();
    let mut centre = [0.0; 3];
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for v in &mesh.vertices {
        for k in 0..3 {
            centre[k] += v[k] / n as f64;
            lo[k] = lo[k].min(v[k]);
            hi[k] = hi[k].max(v[k]);
        }
    }
    let half = 0.5 * (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f64>().sqrt();
    let refined = |f: &[u32; 3]| {
        let s: f64 = (0..3)
            .map(|k| {
                let c = f.iter().map(|&i| mesh.vertices[i as usize][k]).sum::<f64>() / 3.0;
                (c - centre[k]) * dir[k]
            })
            .sum();
        s > offset * half
    };
    let key = |a: u32, b: u32| (a.min(b), a.max(b));
    let mut vertices = mesh.vertices.clone();
    let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
    for f in mesh.faces.iter().filter(|f| refined(f)) {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            mid.entry(key(a, b)).or_insert_with(|| {
                let (p, q) = (mesh.vertices[a as usize], mesh.vertices[b as usize]);
                vertices.push(std::array::from_fn(|c| 0.5 * (p[c] + q[c])));
                (vertices.len() - 1) as u32
            });
        }
    }
    let mut faces = Vec::with_capacity(mesh.faces.len() * 2);
    for f in &mesh.faces {
        let m: [Option<u32>; 3] =
            std::array::from_fn(|k| mid.get(&key(f[k], f[(k + 1) % 3])).copied());
        match m.iter().filter(|x| x.is_some()).count() {
            0 => faces.push(*f),
            3 => {
                let [a, b, c] = *f;
                let [ab, bc, ca] = m.map(Option::unwrap);
                faces.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
            }
            1 => {
                // Rotate so the split edge is (a, b).
                let k = m.iter().position(Option::is_some).unwrap();
                let [a, b, c] = [f[k], f[(k + 1) % 3], f[(k + 2) % 3]];
                let ab = m[k].unwrap();
                faces.extend([[a, ab, c], [ab, b, c]]);
            }
            _ => {
                // Rotate so the edge left whole is (c, a).
                let k = (m.iter().position(Option::is_none).unwrap() + 1) % 3;
                let [a, b, c] = [f[k], f[(k + 1) % 3], f[(k + 2) % 3]];
                let (ab, bc) = (m[k].unwrap(), m[(k + 1) % 3].unwrap());
                faces.extend([[ab, b, bc], [a, ab, bc], [a, bc, c]]);
            }
        }
    }
    Mesh { vertices, faces }
}

/// Concatenates meshes into one (several components).
pub fn union(meshes: &[Mesh]) -> Mesh {
    let mut out = Mesh {
        vertices: Vec::new(),
        faces: Vec::new(),
    };
    for m in meshes {
        let base = out.vertices.len() as u32;
        out.vertices.extend_from_slice(&m.vertices);
        out.faces
            .extend(m.faces.iter().map(|f| f.map(|i| i + base)));
    }
    out
}

/// The benchmark meshes, by name: `torus:N` (a torus of about `N` vertices on a 2:1 grid,
/// jittered by 2e-3) or `sphere:S` (an icosphere of subdivision `S`, jittered by 1e-3), with
/// fixed seeds, so that `cargo bench` and the SciPy timing script measure the same surfaces.
pub fn benchmark_mesh(spec: &str) -> Option<Mesh> {
    let (kind, size) = spec.split_once(':')?;
    match kind {
        "torus" => {
            let n: usize = size.parse().ok()?;
            let nv = ((n / 2) as f64).sqrt().round().max(3.0) as usize;
            let nu = (n / nv).max(3);
            Some(jitter(&torus(2.0, 0.8, nu, nv), 2e-3, 42))
        }
        "sphere" => Some(jitter(&icosphere(size.parse().ok()?), 1e-3, 42)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn icosphere_counts_and_area() {
        let m = icosphere(3);
        assert_eq!(m.vertices.len(), 642);
        assert_eq!(m.faces.len(), 1280);
        assert!((m.area() - 4.0 * PI).abs() / (4.0 * PI) < 0.01);
        assert_eq!(m.edge_counts(), (0, 0));
    }

    #[test]
    fn bending_a_strip_keeps_edge_lengths() {
        let s = strip(4.0, 1.0, 40, 10);
        let b = bend_x(&s, 2.0);
        for f in &s.faces {
            for k in 0..3 {
                let (i, j) = (f[k] as usize, f[(k + 1) % 3] as usize);
                let l0 = crate::mesh::norm(crate::mesh::sub(s.vertices[i], s.vertices[j]));
                let l1 = crate::mesh::norm(crate::mesh::sub(b.vertices[i], b.vertices[j]));
                // Chords of an arc are slightly shorter than the arc: relative 1e-3 here.
                assert!((l0 - l1).abs() / l0 < 1e-3);
            }
        }
    }

    #[test]
    fn torus_is_closed() {
        let t = torus(2.0, 0.5, 30, 12);
        assert_eq!(t.edge_counts(), (0, 0));
        assert_eq!(t.components().1, 1);
    }

    /// Refining one side keeps a closed conforming surface (no boundary edge appears, so no
    /// T-junction), its area and its Euler characteristic, and multiplies the faces there by four.
    #[test]
    fn refining_a_side_keeps_the_surface_and_quadruples_its_density() {
        let t = torus(2.0, 0.6, 40, 16);
        let r = refine_side(&t, [1.0, 0.0, 0.0], 0.0);
        assert_eq!(r.edge_counts(), (0, 0));
        assert_eq!(r.components().1, 1);
        let euler = |m: &Mesh| {
            let (v, f) = (m.vertices.len() as i64, m.faces.len() as i64);
            v - 3 * f / 2 + f
        };
        assert_eq!(euler(&r), euler(&t));
        assert!((r.area() - t.area()).abs() < 1e-12 * t.area());
        // Vertices per unit area on each side of the plane x = 0.
        let density = |m: &Mesh, side: f64| {
            let v = m.vertices.iter().filter(|p| p[0] * side > 0.3).count() as f64;
            let a: f64 = (0..m.faces.len())
                .filter(|&f| {
                    m.faces[f]
                        .iter()
                        .all(|&i| m.vertices[i as usize][0] * side > 0.3)
                })
                .map(|f| m.triangle_area(f))
                .sum();
            v / a
        };
        let ratio = density(&r, 1.0) / density(&r, -1.0);
        assert!((3.5..4.5).contains(&ratio), "{ratio}");
        // Orientation is kept: every edge is used once in each direction.
        let mut directed = std::collections::HashSet::new();
        for f in &r.faces {
            for k in 0..3 {
                assert!(directed.insert((f[k], f[(k + 1) % 3])));
            }
        }
        // An offset past the far side refines nothing.
        assert_eq!(refine_side(&t, [0.0, 0.0, 1.0], 2.0).faces, t.faces);
    }

    /// A hole of chord radius r in the unit sphere removes a cap of area pi r^2 (Archimedes),
    /// plus at most a ring of faces one edge wide; it leaves one piece with one boundary loop.
    #[test]
    fn a_hole_removes_its_cap_and_leaves_one_piece() {
        let s = icosphere(4);
        let radius = 0.1;
        let r = radius * 2.0 * 3f64.sqrt();
        let h = punch_holes(&s, 1, radius, 7);
        assert_eq!(h.components().1, 1);
        let (boundary, non_manifold) = h.edge_counts();
        assert!(boundary > 0 && non_manifold == 0);
        let removed = s.area() - h.area();
        let edge = 4.0 * std::f64::consts::PI.sqrt() / (s.faces.len() as f64).sqrt() * 1.6;
        let pi = std::f64::consts::PI;
        assert!(removed > 0.97 * pi * r * r, "{removed} vs {}", pi * r * r);
        assert!(removed < pi * (r + edge).powi(2), "{removed}");
        // No vertex is left without a face, none is inside the hole.
        let mut used = vec![false; h.vertices.len()];
        for f in &h.faces {
            for &i in f {
                used[i as usize] = true;
            }
        }
        assert!(used.iter().all(|&u| u));
        assert_eq!(punch_holes(&s, 0, radius, 7).faces.len(), s.faces.len());
    }
}
