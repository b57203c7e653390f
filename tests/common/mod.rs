//! Helpers shared by the integration tests.
#![allow(dead_code)]

pub mod runs;

use std::path::PathBuf;
use wdd::config::Config;
use wdd::curve::Curve;
use wdd::mesh::{self, Mesh};
use wdd::pipeline::{self, Computed, Timings};

/// Runs the default pipeline (or `cfg`) on an in-memory mesh, cleaned as a file would be.
pub fn compute(mesh: &Mesh, cfg: &Config) -> Computed {
    let raw = mesh::RawMesh {
        vertices: mesh.vertices.clone(),
        faces: mesh.faces.iter().map(|f| f.map(|i| i as u64)).collect(),
        polygons: mesh.faces.len(),
        file_vertices: mesh.vertices.len(),
    };
    let (m, _) = mesh::clean(raw).expect("valid mesh");
    pipeline::compute(&m, cfg, Timings::default()).expect("pipeline")
}

pub fn curve(mesh: &Mesh, cfg: &Config) -> Curve {
    compute(mesh, cfg).curve
}

/// Largest difference between two curves, over x and F.
pub fn max_diff(a: &Curve, b: &Curve) -> (f64, f64) {
    assert_eq!(a.x.len(), b.x.len());
    let dx =
        a.x.iter()
            .zip(&b.x)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    let df =
        a.f.iter()
            .zip(&b.f)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
    (dx, df)
}

/// The shared real meshes, when present beside the project.
pub fn shared_meshes() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data/meshes");
    p.join("classes.csv").exists().then_some(p)
}
