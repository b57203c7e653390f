//! Stage 2: the cotangent stiffness matrix `L` and the lumped mass `B` (docs/spec.md §2), or
//! the robust Laplacian ([`robust`]) and, for point clouds, its point-cloud form ([`cloud`]).
//!
//! `L` is positive semi-definite (pyFM's and robust-laplacian's sign; libigl's `cotmatrix` is
//! `-L`): `L_ij = -(cot a_ij + cot b_ij) / 2` on each edge, `L_ii = -sum_j L_ij`. `B` is diagonal,
//! either barycentric (a third of each triangle's area to each corner) or mixed Voronoi
//! (Meyer et al. 2003). Triangles whose area is below `degenerate_rel_area` times the mean
//! triangle area contribute nothing and are counted, so no cotangent is ever infinite or NaN.

pub mod cloud;
pub mod robust;

use crate::mesh::{component_labels, cross, dot, norm, sub, Mesh};
use serde::{Deserialize, Serialize};
use sprs::{CsMat, TriMat};

/// Which discrete Laplacian.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LaplacianKind {
    /// The cotangent Laplacian of the mesh as given (libigl's, pyFM's).
    #[default]
    Cotan,
    /// The robust Laplacian of Sharp & Crane ([`robust`]): intrinsic Delaunay on the tufted
    /// cover, for non-manifold and badly triangulated meshes.
    Robust,
    /// Robust when the mesh needs it ([`needs_robust`]), cotan otherwise.
    Auto,
}

crate::config::named_enum!(LaplacianKind, "laplacian", { Cotan => "cotan", Robust => "robust", Auto => "auto" });

impl LaplacianKind {
    fn is_cotan(&self) -> bool {
        *self == LaplacianKind::Cotan
    }
}

/// The mollification factor robust-laplacian uses by default.
pub const DEFAULT_MOLLIFY: f64 = 1e-5;

fn is_default_mollify(f: &f64) -> bool {
    *f == DEFAULT_MOLLIFY
}

/// How the diagonal mass matrix is lumped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MassKind {
    /// Each triangle gives a third of its area to each corner.
    #[default]
    Barycentric,
    /// Mixed Voronoi areas (Meyer et al.): Voronoi cells, with obtuse triangles split 1/2, 1/4, 1/4.
    Voronoi,
}

crate::config::named_enum!(MassKind, "mass", { Barycentric => "barycentric", Voronoi => "voronoi" });

/// Parameters of the operator stage.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OperatorParams {
    /// Mass lumping.
    pub mass: MassKind,
    /// Triangles with area below this fraction of the mean triangle area are degenerate
    /// (cotan only: the robust Laplacian mollifies instead).
    pub degenerate_rel_area: f64,
    /// Which Laplacian. (Left out of serialisations at `cotan`, and the next one at its
    /// default, so parameter hashes of earlier versions hold.)
    #[serde(skip_serializing_if = "LaplacianKind::is_cotan")]
    pub laplacian: LaplacianKind,
    /// The robust Laplacian's `δ` as a fraction of the mean edge length: every triangle is
    /// made to satisfy the triangle inequality by `δ`.
    #[serde(skip_serializing_if = "is_default_mollify")]
    pub mollify_factor: f64,
    /// Point clouds: the nearest neighbours that give each point its tangent plane and fan.
    #[serde(skip_serializing_if = "is_default_neighbours")]
    pub neighbours: usize,
}

fn is_default_neighbours(k: &usize) -> bool {
    *k == cloud::DEFAULT_NEIGHBOURS
}

impl Default for OperatorParams {
    fn default() -> Self {
        OperatorParams {
            mass: MassKind::Barycentric,
            degenerate_rel_area: 1e-10,
            laplacian: LaplacianKind::Cotan,
            mollify_factor: DEFAULT_MOLLIFY,
            neighbours: cloud::DEFAULT_NEIGHBOURS,
        }
    }
}

/// The discrete Laplace–Beltrami pair `(L, B)` of a mesh.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Operators {
    /// Stiffness `L`, symmetric positive semi-definite, CSC with sorted indices, both triangles.
    pub stiffness: CsMat<f64>,
    /// Diagonal of the mass matrix `B` (all entries positive).
    pub mass: Vec<f64>,
    /// Total surface area (`sum(mass)`).
    pub area: f64,
    /// Triangles skipped as degenerate.
    pub degenerate_triangles: usize,
    /// Component label per vertex, through non-degenerate triangles: the null space of `L` is
    /// spanned by the components' indicator vectors.
    pub components: Vec<u32>,
    /// Number of such components (the multiplicity of the eigenvalue 0).
    pub n_components: usize,
}

/// Why operators could not be built.
#[derive(Debug, thiserror::Error)]
pub enum OperatorError {
    /// Some vertices touch only degenerate triangles, so they have no mass.
    #[error("{count} vertices touch only degenerate (zero-area) triangles, e.g. vertex {first}")]
    ZeroMass {
        /// How many.
        count: usize,
        /// The first one.
        first: usize,
    },
    /// Some points of a point cloud are in no neighbourhood triangle (isolated, or all their
    /// neighbourhoods collinear).
    #[error(
        "{count} points are in no neighbourhood triangle (isolated or on a line), e.g. point {first}"
    )]
    NoNeighbourhood {
        /// How many.
        count: usize,
        /// The first one.
        first: usize,
    },
}

/// Builds `L` and `B` for `mesh` with the Laplacian `params.laplacian` names.
///
/// A mesh without faces is a point cloud: it always gets the point-cloud Laplacian
/// ([`cloud`]), whatever `laplacian` says, since a cloud has no cotangents of its own.
pub fn build(mesh: &Mesh, params: &OperatorParams) -> Result<Operators, OperatorError> {
    if mesh.faces.is_empty() {
        return cloud_pair(mesh, params);
    }
    match params.laplacian {
        LaplacianKind::Cotan => cotan(mesh, params),
        LaplacianKind::Robust => Ok(robust_operators(mesh, params.mollify_factor)),
        LaplacianKind::Auto if needs_robust(mesh) => {
            Ok(robust_operators(mesh, params.mollify_factor))
        }
        LaplacianKind::Auto => cotan(mesh, params),
    }
}

/// The robust pair ([`robust::operators`]) as [`Operators`]: no triangle is degenerate after
/// mollification, and components are those of all faces.
pub fn robust_operators(mesh: &Mesh, mollify_factor: f64) -> Operators {
    let (stiffness, mass, report) = robust::operators(&mesh.vertices, &mesh.faces, mollify_factor);
    tracing::debug!(
        mollify_epsilon = report.mollify_epsilon,
        flips = report.flips,
        refused = report.refused_flips,
        min_weight = report.min_weight,
        "robust laplacian"
    );
    mollified(stiffness, mass, mesh.components())
}

/// Operators of a mollified pair: no triangle is left degenerate.
fn mollified(stiffness: CsMat<f64>, mass: Vec<f64>, components: (Vec<u32>, usize)) -> Operators {
    Operators {
        area: mass.iter().sum(),
        stiffness,
        mass,
        degenerate_triangles: 0,
        components: components.0,
        n_components: components.1,
    }
}

/// The point-cloud pair of `mesh.vertices`; components are those of the union of fans.
fn cloud_pair(mesh: &Mesh, params: &OperatorParams) -> Result<Operators, OperatorError> {
    let (stiffness, mass, faces, report) =
        cloud::cloud_operators(&mesh.vertices, params.neighbours, params.mollify_factor);
    tracing::debug!(
        fan_triangles = report.fan_triangles,
        empty_fans = report.empty_fans,
        flips = report.robust.flips,
        "point-cloud laplacian"
    );
    let zero: Vec<usize> = (0..mass.len()).filter(|&i| !(mass[i] > 0.0)).collect();
    if let Some(&first) = zero.first() {
        return Err(OperatorError::NoNeighbourhood {
            count: zero.len(),
            first,
        });
    }
    let components = component_labels(mesh.n_vertices(), faces.into_iter());
    Ok(mollified(stiffness, mass, components))
}

/// Whether `auto` takes the robust Laplacian: the mesh has an edge with more than two faces, or
/// more than [`AUTO_NEGATIVE_SHARE`] of its edges have a negative cotangent weight.
pub fn needs_robust(mesh: &Mesh) -> bool {
    let (_, non_manifold) = mesh.edge_counts();
    non_manifold > 0 || negative_weight_share(mesh) > AUTO_NEGATIVE_SHARE
}

/// `auto` goes robust above this share of edges with a negative cotangent weight.
pub const AUTO_NEGATIVE_SHARE: f64 = 0.05;

/// The share of distinct edges whose cotangent weight `(cot α + cot β) / 2` is negative.
pub fn negative_weight_share(mesh: &Mesh) -> f64 {
    let (edge_of, ends) = robust::edge_table(&mesh.faces);
    let mut w = vec![0.0; ends.len()];
    for (f, t) in mesh.faces.iter().enumerate() {
        let p = t.map(|i| mesh.vertices[i as usize]);
        for k in 0..3 {
            // The corner opposite edge (k, k+1) is k+2.
            let o = (k + 2) % 3;
            let a = sub(p[k], p[o]);
            let b = sub(p[(k + 1) % 3], p[o]);
            let c = norm(cross(a, b));
            if c > 0.0 {
                w[edge_of[3 * f + k] as usize] += 0.5 * dot(a, b) / c;
            }
        }
    }
    w.iter().filter(|&&x| x < 0.0).count() as f64 / w.len().max(1) as f64
}

/// The cotangent pair of the mesh as given.
fn cotan(mesh: &Mesh, params: &OperatorParams) -> Result<Operators, OperatorError> {
    let n = mesh.n_vertices();
    let areas: Vec<f64> = (0..mesh.faces.len())
        .map(|f| mesh.triangle_area(f))
        .collect();
    let mean = areas.iter().sum::<f64>() / areas.len().max(1) as f64;
    let tol = params.degenerate_rel_area * mean;
    let mut tri = TriMat::with_capacity((n, n), mesh.faces.len() * 9);
    let mut diag = vec![0.0; n];
    let mut mass = vec![0.0; n];
    let mut degenerate = 0;
    for (fi, f) in mesh.faces.iter().enumerate() {
        let area = areas[fi];
        if !(area > tol) {
            degenerate += 1;
            continue;
        }
        let idx = f.map(|i| i as usize);
        let p = idx.map(|i| mesh.vertices[i]);
        // cot[k]: cotangent of the angle at corner k, opposite edge (k+1, k+2).
        let mut cot = [0.0; 3];
        for k in 0..3 {
            let a = sub(p[(k + 1) % 3], p[k]);
            let b = sub(p[(k + 2) % 3], p[k]);
            cot[k] = dot(a, b) / norm(cross(a, b));
        }
        for k in 0..3 {
            let (i, j) = (idx[(k + 1) % 3], idx[(k + 2) % 3]);
            let w = -0.5 * cot[k];
            tri.add_triplet(i, j, w);
            tri.add_triplet(j, i, w);
            diag[i] -= w;
            diag[j] -= w;
        }
        match params.mass {
            MassKind::Barycentric => {
                for &i in &idx {
                    mass[i] += area / 3.0;
                }
            }
            MassKind::Voronoi => {
                let share = voronoi_shares(p, cot, area);
                for k in 0..3 {
                    mass[idx[k]] += share[k];
                }
            }
        }
    }
    for (i, d) in diag.iter().enumerate() {
        tri.add_triplet(i, i, *d);
    }
    let zero: Vec<usize> = (0..n).filter(|&i| !(mass[i] > 0.0)).collect();
    if let Some(&first) = zero.first() {
        return Err(OperatorError::ZeroMass {
            count: zero.len(),
            first,
        });
    }
    let area = mass.iter().sum();
    let good = mesh
        .faces
        .iter()
        .zip(&areas)
        .filter(|(_, &a)| a > tol)
        .map(|(f, _)| *f);
    let (components, n_components) = component_labels(n, good);
    Ok(Operators {
        stiffness: tri.to_csc(),
        mass,
        area,
        degenerate_triangles: degenerate,
        components,
        n_components,
    })
}

/// Mixed Voronoi area of each corner of one triangle (sums to `area`).
fn voronoi_shares(p: [[f64; 3]; 3], cot: [f64; 3], area: f64) -> [f64; 3] {
    let obtuse = (0..3).find(|&k| cot[k] < 0.0);
    match obtuse {
        Some(o) => {
            let mut s = [area / 4.0; 3];
            s[o] = area / 2.0;
            s
        }
        None => {
            let mut s = [0.0; 3];
            for k in 0..3 {
                // Edge opposite corner k joins corners k+1 and k+2; it contributes to both.
                let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                let e = sub(p[i], p[j]);
                let c = dot(e, e) * cot[k] / 8.0;
                s[i] += c;
                s[j] += c;
            }
            s
        }
    }
}

/// `y = L x` for a CSC matrix.
pub fn csc_matvec(m: &CsMat<f64>, x: &[f64], y: &mut [f64]) {
    y.iter_mut().for_each(|v| *v = 0.0);
    let indptr = m.indptr();
    let idx = m.indices();
    let data = m.data();
    for j in 0..m.cols() {
        let xj = x[j];
        for p in indptr.outer_inds_sz(j) {
            y[idx[p]] += data[p] * xj;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::synth;

    #[test]
    fn rows_sum_to_zero_and_mass_is_area() {
        let m = synth::jitter(&synth::icosphere(2), 0.02, 1);
        for kind in [MassKind::Barycentric, MassKind::Voronoi] {
            let ops = build(
                &m,
                &OperatorParams {
                    mass: kind,
                    ..Default::default()
                },
            )
            .unwrap();
            assert!((ops.area - m.area()).abs() < 1e-12 * m.area());
            let ones = vec![1.0; m.n_vertices()];
            let mut y = vec![0.0; m.n_vertices()];
            csc_matvec(&ops.stiffness, &ones, &mut y);
            assert!(y.iter().all(|v| v.abs() < 1e-12));
            // Symmetric with a non-negative diagonal.
            let t = ops.stiffness.transpose_view().to_csc();
            assert_eq!(t.indices(), ops.stiffness.indices());
            for (a, b) in t.data().iter().zip(ops.stiffness.data()) {
                assert!((a - b).abs() < 1e-14);
            }
        }
    }

    #[test]
    fn flat_equilateral_pair_has_known_weights() {
        // Two equilateral triangles sharing edge (0, 1): each opposite angle is 60 degrees.
        let h = 3f64.sqrt() / 2.0;
        let m = Mesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5, h, 0.0],
                [0.5, -h, 0.0],
            ],
            faces: vec![[0, 1, 2], [1, 0, 3]],
        };
        let ops = build(&m, &OperatorParams::default()).unwrap();
        let cot60 = 1.0 / 3f64.sqrt();
        let l01 = *ops.stiffness.get(0, 1).unwrap();
        assert!((l01 + cot60).abs() < 1e-14);
        assert!((ops.mass[0] - 2.0 * (h / 2.0) / 3.0).abs() < 1e-14);
    }

    #[test]
    fn degenerate_triangles_are_skipped_and_counted() {
        let m = Mesh {
            vertices: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.5, 0.0, 0.0],
            ],
            // Vertex 3 sits on edge (0, 1): the last triangle is collinear.
            faces: vec![[0, 3, 2], [3, 1, 2], [0, 3, 1]],
        };
        let ops = build(&m, &OperatorParams::default()).unwrap();
        assert_eq!(ops.degenerate_triangles, 1);
        assert!(ops.stiffness.data().iter().all(|v| v.is_finite()));
        assert!((ops.area - 0.5).abs() < 1e-15);
        // A vertex that only degenerate triangles touch has no mass: a clear error.
        let lone = Mesh {
            vertices: m.vertices.clone(),
            faces: vec![[0, 1, 2], [0, 3, 1]],
        };
        assert!(matches!(
            build(&lone, &OperatorParams::default()),
            Err(OperatorError::ZeroMass { count: 1, first: 3 })
        ));
    }
}
