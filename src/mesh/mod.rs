//! Stage 1: the triangle mesh, its loaders and its clean-up report (docs/spec.md §1).
//!
//! This module owns reading OBJ (through `tobj`), OFF and PLY (ASCII, binary little- and
//! big-endian) into a [`RawMesh`] (vertex positions and fan-triangulated faces exactly as the
//! file has them), and [`clean`] which turns a raw mesh into a validated [`Mesh`] plus a
//! [`MeshReport`]: faces with a repeated vertex index and exact duplicate faces are dropped,
//! unreferenced vertices are removed, and components, boundary and non-manifold edges are
//! counted. Point clouds (`.xyz`/`.pts`, PLY without faces) load as a [`Mesh`] without faces
//! ([`Mesh::from_points`]): every point kept, in the file's order. It does not compute
//! operators or touch the cache.
//!
//! Every rejection is a [`MeshError`] that names the file and carries a typed [`MeshErrorKind`].

pub mod implicit;
mod obj;
mod off;
mod ply;
pub mod synth;
pub mod write;
mod xyz;

use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// A cleaned triangle mesh: every vertex is referenced, every face has three distinct indices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    /// Vertex positions.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles as indices into `vertices`.
    pub faces: Vec<[u32; 3]>,
}

/// Positions and fan-triangulated faces as read from a file, before validation.
#[derive(Clone, Debug, Default)]
pub struct RawMesh {
    /// Vertex positions as in the file.
    pub vertices: Vec<[f64; 3]>,
    /// Triangles, possibly with out-of-range or repeated indices.
    pub faces: Vec<[u64; 3]>,
    /// Polygons read (before fan triangulation).
    pub polygons: usize,
    /// Vertices the file declared (OBJ loaders may already have dropped unreferenced ones).
    pub file_vertices: usize,
    /// The file is a point cloud (`.xyz`/`.pts`, or a PLY without faces): no faces expected.
    pub points: bool,
}

/// What [`clean`] found and changed.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MeshReport {
    /// Vertices in the file.
    pub input_vertices: usize,
    /// Polygons in the file.
    pub input_polygons: usize,
    /// Triangles after fan triangulation.
    pub input_triangles: usize,
    /// Triangles dropped because two of their indices were equal.
    pub dropped_repeated_index: usize,
    /// Triangles dropped because the same three vertices already formed a face.
    pub dropped_duplicate: usize,
    /// Vertices no face referenced (removed).
    pub unreferenced_vertices: usize,
    /// Connected components (through shared vertices).
    pub components: usize,
    /// Edges with exactly one incident face.
    pub boundary_edges: usize,
    /// Edges with more than two incident faces.
    pub non_manifold_edges: usize,
}

/// Why a mesh was rejected.
#[derive(Debug, thiserror::Error)]
pub enum MeshErrorKind {
    /// The file could not be read.
    #[error("cannot read file: {0}")]
    Io(#[from] std::io::Error),
    /// The file extension is not one of obj, off, ply, xyz, pts.
    #[error("unsupported format {0:?} (expected .obj, .off, .ply, or .xyz/.pts for points)")]
    UnsupportedFormat(String),
    /// The file's text or header does not follow the format.
    #[error("{}", parse_message(*line, msg))]
    Parse {
        /// 1-based line (0 when unknown, e.g. binary data).
        line: usize,
        /// What was wrong.
        msg: String,
    },
    /// The file ended before the elements its header announced.
    #[error("truncated: expected {expected} {what}, found {found}")]
    Truncated {
        /// Element kind (vertices, faces, bytes).
        what: &'static str,
        /// Announced count.
        expected: u64,
        /// Count actually present.
        found: u64,
    },
    /// The header claims more elements than the file's size can hold.
    #[error(
        "header claims {claimed} {what}, but a file of {file_bytes} bytes can hold at most {max}"
    )]
    HeaderTooLarge {
        /// Element kind.
        what: &'static str,
        /// Count in the header.
        claimed: u64,
        /// Upper bound from the file size.
        max: u64,
        /// Size of the file.
        file_bytes: u64,
    },
    /// A face references a vertex that does not exist.
    #[error("face {face} references vertex {index}, but there are only {n_vertices} vertices")]
    IndexOutOfRange {
        /// Face number (0-based, after fan triangulation).
        face: usize,
        /// The bad index.
        index: u64,
        /// Vertex count.
        n_vertices: usize,
    },
    /// A referenced vertex has a NaN or infinite coordinate.
    #[error("vertex {vertex} has a non-finite coordinate {coords:?}")]
    NonFinite {
        /// Vertex number in the file.
        vertex: usize,
        /// Its coordinates.
        coords: [f64; 3],
    },
    /// A vertex no triangle uses (only arrays given as they are are checked for this; files
    /// are cleaned, dropping such vertices).
    #[error(
        "vertex {vertex} is in no triangle: drop unreferenced vertices first (wdd's loader does)"
    )]
    Unreferenced {
        /// Its index.
        vertex: usize,
    },
    /// A triangle with a repeated corner, in arrays given as they are.
    #[error("face {face} repeats a vertex: {corners:?}")]
    RepeatedIndex {
        /// Face number.
        face: usize,
        /// Its corners.
        corners: [u64; 3],
    },
    /// No usable faces.
    #[error("mesh has no faces{detail}")]
    NoFaces {
        /// Extra context (e.g. all faces were degenerate).
        detail: String,
    },
    /// All triangles have zero area.
    #[error("total surface area is zero")]
    ZeroArea,
    /// A point cloud too small to have neighbourhoods.
    #[error("a point cloud of {0} points (at least 4 needed)")]
    TooFewPoints(usize),
    /// More vertices than the 32-bit index type allows.
    #[error("{0} vertices exceed the supported 2^32-1")]
    TooManyVertices(usize),
}

/// "parse error at line N: ..." when the line is known, "parse error: ..." otherwise.
fn parse_message(line: usize, msg: &str) -> String {
    match line {
        0 => format!("parse error: {msg}"),
        n => format!("parse error at line {n}: {msg}"),
    }
}

/// A rejected mesh: the file and the reason.
#[derive(Debug, thiserror::Error)]
#[error("{}: {kind}", path.display())]
pub struct MeshError {
    /// The file.
    pub path: PathBuf,
    /// The reason (part of the message, so not repeated as a source).
    pub kind: MeshErrorKind,
}

impl MeshError {
    /// Attaches a path to a reason.
    pub fn new(path: impl Into<PathBuf>, kind: MeshErrorKind) -> Self {
        MeshError {
            path: path.into(),
            kind,
        }
    }
}

/// Mesh file formats wdd reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Wavefront OBJ.
    Obj,
    /// Object File Format.
    Off,
    /// Stanford PLY (ASCII or binary); without faces, a point cloud.
    Ply,
    /// A point cloud as text, one point a line (`.xyz`, `.pts`): `x y z` and any further
    /// columns (normals, colours), which are ignored.
    Xyz,
}

impl Format {
    /// The format named by a path's extension (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "obj" => Some(Format::Obj),
            "off" => Some(Format::Off),
            "ply" => Some(Format::Ply),
            "xyz" | "pts" => Some(Format::Xyz),
            _ => None,
        }
    }
}

/// Reads a raw mesh from bytes in the given format.
pub fn parse(bytes: &[u8], format: Format) -> Result<RawMesh, MeshErrorKind> {
    match format {
        Format::Obj => obj::parse(bytes),
        Format::Off => off::parse(bytes),
        Format::Ply => ply::parse(bytes),
        Format::Xyz => xyz::parse(bytes),
    }
}

/// Loads, validates and cleans a mesh file.
pub fn load(path: &Path) -> Result<(Mesh, MeshReport), MeshError> {
    let err = |kind| MeshError::new(path, kind);
    let format = Format::from_path(path).ok_or_else(|| {
        err(MeshErrorKind::UnsupportedFormat(
            path.extension()
                .map(|e| e.to_string_lossy().into_owned())
                .unwrap_or_default(),
        ))
    })?;
    let bytes = std::fs::read(path).map_err(|e| err(e.into()))?;
    let raw = parse(&bytes, format).map_err(err)?;
    clean(raw).map_err(err)
}

/// Validates a raw mesh and cleans it (docs/spec.md §1); see the module docs for what is dropped.
pub fn clean(raw: RawMesh) -> Result<(Mesh, MeshReport), MeshErrorKind> {
    let nv = raw.vertices.len();
    if nv > u32::MAX as usize {
        return Err(MeshErrorKind::TooManyVertices(nv));
    }
    let mut report = MeshReport {
        input_vertices: nv,
        input_polygons: raw.polygons,
        input_triangles: raw.faces.len(),
        ..Default::default()
    };
    if raw.points {
        return clean_points(raw, report);
    }
    let mut seen: HashMap<[u32; 3], ()> = HashMap::with_capacity(raw.faces.len());
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(raw.faces.len());
    for (fi, f) in raw.faces.iter().enumerate() {
        for &i in f {
            if i >= nv as u64 {
                return Err(MeshErrorKind::IndexOutOfRange {
                    face: fi,
                    index: i,
                    n_vertices: nv,
                });
            }
        }
        let t = [f[0] as u32, f[1] as u32, f[2] as u32];
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            report.dropped_repeated_index += 1;
            continue;
        }
        let mut s = t;
        s.sort_unstable();
        if seen.insert(s, ()).is_some() {
            report.dropped_duplicate += 1;
            continue;
        }
        faces.push(t);
    }
    if faces.is_empty() {
        let detail = if report.input_triangles > 0 {
            format!(
                " (all {} triangles had repeated indices or were duplicates)",
                report.input_triangles
            )
        } else {
            String::new()
        };
        return Err(MeshErrorKind::NoFaces { detail });
    }
    // Canonical vertex order: first appearance in the file's face list (dropped faces
    // included), so the same surface read from OBJ (tobj orders vertices this way), OFF or PLY
    // gets the same numbering and the same content hash. Unreferenced vertices go.
    const UNSEEN: u32 = u32::MAX;
    let mut appearance = vec![UNSEEN; nv];
    let mut order: Vec<u32> = Vec::with_capacity(nv);
    for f in &raw.faces {
        for &i in f {
            if appearance[i as usize] == UNSEEN {
                appearance[i as usize] = order.len() as u32;
                order.push(i as u32);
            }
        }
    }
    let mut kept = vec![false; nv];
    for f in &faces {
        for &i in f {
            kept[i as usize] = true;
        }
    }
    let mut remap = vec![UNSEEN; nv];
    let mut vertices = Vec::with_capacity(order.len());
    for &i in &order {
        let i = i as usize;
        if kept[i] {
            let v = raw.vertices[i];
            if !v.iter().all(|c| c.is_finite()) {
                return Err(MeshErrorKind::NonFinite {
                    vertex: i,
                    coords: v,
                });
            }
            remap[i] = vertices.len() as u32;
            vertices.push(v);
        }
    }
    report.input_vertices = raw.file_vertices.max(nv);
    report.unreferenced_vertices = report.input_vertices - vertices.len();
    for f in &mut faces {
        for i in f.iter_mut() {
            *i = remap[*i as usize];
        }
    }
    let mesh = Mesh { vertices, faces };
    if mesh.area() <= 0.0 {
        return Err(MeshErrorKind::ZeroArea);
    }
    report.components = mesh.components().1;
    let (boundary, non_manifold) = mesh.edge_counts();
    report.boundary_edges = boundary;
    report.non_manifold_edges = non_manifold;
    Ok((mesh, report))
}

impl Mesh {
    /// The mesh of these arrays in their own order, checked but not cleaned (for operators and
    /// eigenvectors indexed as the caller's vertices): every index in range, every face with
    /// three distinct corners, every vertex used and finite, some area. [`clean`] is the
    /// forgiving path that drops what it cannot use and renumbers.
    pub fn from_arrays(vertices: Vec<[f64; 3]>, faces: &[[u64; 3]]) -> Result<Mesh, MeshErrorKind> {
        let nv = vertices.len();
        if nv > u32::MAX as usize {
            return Err(MeshErrorKind::TooManyVertices(nv));
        }
        if faces.is_empty() {
            return Err(MeshErrorKind::NoFaces {
                detail: String::new(),
            });
        }
        let mut used = vec![false; nv];
        let mut out = Vec::with_capacity(faces.len());
        for (face, f) in faces.iter().enumerate() {
            if let Some(&index) = f.iter().find(|&&i| i >= nv as u64) {
                return Err(MeshErrorKind::IndexOutOfRange {
                    face,
                    index,
                    n_vertices: nv,
                });
            }
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                return Err(MeshErrorKind::RepeatedIndex { face, corners: *f });
            }
            for &i in f {
                used[i as usize] = true;
            }
            out.push(f.map(|i| i as u32));
        }
        if let Some(vertex) = used.iter().position(|u| !u) {
            return Err(MeshErrorKind::Unreferenced { vertex });
        }
        all_finite(&vertices)?;
        let mesh = Mesh {
            vertices,
            faces: out,
        };
        if !(mesh.area() > 0.0) {
            return Err(MeshErrorKind::ZeroArea);
        }
        Ok(mesh)
    }

    /// A point cloud (a mesh without faces), in the given order: every point finite, at least
    /// four of them.
    pub fn from_points(vertices: Vec<[f64; 3]>) -> Result<Mesh, MeshErrorKind> {
        if vertices.len() > u32::MAX as usize {
            return Err(MeshErrorKind::TooManyVertices(vertices.len()));
        }
        all_finite(&vertices)?;
        if vertices.len() < 4 {
            return Err(MeshErrorKind::TooFewPoints(vertices.len()));
        }
        Ok(Mesh {
            vertices,
            faces: Vec::new(),
        })
    }

    /// Whether this is a point cloud (no faces).
    pub fn is_point_cloud(&self) -> bool {
        self.faces.is_empty()
    }

    /// Number of vertices.
    pub fn n_vertices(&self) -> usize {
        self.vertices.len()
    }

    /// Area of triangle `f`.
    pub fn triangle_area(&self, f: usize) -> f64 {
        let [a, b, c] = self.faces[f].map(|i| self.vertices[i as usize]);
        0.5 * norm(cross(sub(b, a), sub(c, a)))
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.faces.len()).map(|f| self.triangle_area(f)).sum()
    }

    /// Component label per vertex (through shared face vertices) and the number of components.
    pub fn components(&self) -> (Vec<u32>, usize) {
        component_labels(self.vertices.len(), self.faces.iter().copied())
    }

    /// (boundary edges, non-manifold edges): edges with one, and with more than two, faces.
    pub fn edge_counts(&self) -> (usize, usize) {
        let mut edges: Vec<(u32, u32)> = Vec::with_capacity(self.faces.len() * 3);
        for f in &self.faces {
            for k in 0..3 {
                let (a, b) = (f[k], f[(k + 1) % 3]);
                edges.push((a.min(b), a.max(b)));
            }
        }
        edges.sort_unstable();
        let (mut boundary, mut non_manifold) = (0, 0);
        let mut i = 0;
        while i < edges.len() {
            let mut j = i + 1;
            while j < edges.len() && edges[j] == edges[i] {
                j += 1;
            }
            match j - i {
                1 => boundary += 1,
                2 => {}
                _ => non_manifold += 1,
            }
            i = j;
        }
        (boundary, non_manifold)
    }

    /// A blake3 hash of the geometry (positions and faces, little-endian), the mesh's identity.
    pub fn content_hash(&self) -> blake3::Hash {
        let mut h = blake3::Hasher::new();
        h.update(b"wdd-mesh-v1");
        h.update(&(self.vertices.len() as u64).to_le_bytes());
        h.update(&(self.faces.len() as u64).to_le_bytes());
        for v in &self.vertices {
            for c in v {
                h.update(&c.to_le_bytes());
            }
        }
        for f in &self.faces {
            for i in f {
                h.update(&i.to_le_bytes());
            }
        }
        h.finalize()
    }
}

/// The first vertex with a NaN or infinite coordinate, as an error.
fn all_finite(vertices: &[[f64; 3]]) -> Result<(), MeshErrorKind> {
    match vertices
        .iter()
        .position(|v| !v.iter().all(|c| c.is_finite()))
    {
        Some(vertex) => Err(MeshErrorKind::NonFinite {
            vertex,
            coords: vertices[vertex],
        }),
        None => Ok(()),
    }
}

/// A point cloud: every point kept, in the file's order (points have no face order to follow).
/// Needs finite coordinates and at least four points not all on one line.
fn clean_points(raw: RawMesh, mut report: MeshReport) -> Result<(Mesh, MeshReport), MeshErrorKind> {
    let mesh = Mesh::from_points(raw.vertices)?;
    // A cloud's report: its points; no polygons, hence 0 faces downstream, which is how
    // records tell a cloud.
    report.input_vertices = mesh.n_vertices();
    report.components = 1;
    Ok((mesh, report))
}

/// Connected components of `n` vertices joined by `faces` (union–find): a label per vertex,
/// numbered by first vertex, and the count. Vertices in no face are their own component.
pub fn component_labels(n: usize, faces: impl Iterator<Item = [u32; 3]>) -> (Vec<u32>, usize) {
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for f in faces {
        for k in 1..3 {
            let a = find(&mut parent, f[0]);
            let b = find(&mut parent, f[k]);
            if a != b {
                parent[a.max(b) as usize] = a.min(b);
            }
        }
    }
    let mut label = vec![u32::MAX; n];
    let mut count = 0u32;
    let mut out = vec![0u32; n];
    for i in 0..n {
        let r = find(&mut parent, i as u32) as usize;
        if label[r] == u32::MAX {
            label[r] = count;
            count += 1;
        }
        out[i] = label[r];
    }
    (out, count as usize)
}

pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub(crate) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub(crate) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// Fan-triangulates a polygon given by its vertex indices into `out`.
pub(crate) fn fan(poly: &[u64], out: &mut Vec<[u64; 3]>) {
    for k in 1..poly.len().saturating_sub(1) {
        out.push([poly[0], poly[k], poly[k + 1]]);
    }
}

/// Checks a header's element count against what `bytes_left` can hold at `min_bytes` each.
pub(crate) fn check_claim(
    what: &'static str,
    claimed: u64,
    min_bytes: u64,
    bytes_left: u64,
    file_bytes: u64,
) -> Result<(), MeshErrorKind> {
    let max = (bytes_left + 1) / min_bytes.max(1);
    if claimed > max {
        return Err(MeshErrorKind::HeaderTooLarge {
            what,
            claimed,
            max,
            file_bytes,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(vertices: Vec<[f64; 3]>, faces: Vec<[u64; 3]>) -> RawMesh {
        let polygons = faces.len();
        RawMesh {
            file_vertices: vertices.len(),
            vertices,
            faces,
            polygons,
            points: false,
        }
    }

    /// Arrays taken as given keep their numbering; what `clean` would repair is refused.
    #[test]
    fn arrays_as_given_keep_their_order_or_are_refused() {
        let v = vec![
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0],
        ];
        let f = [[3, 1, 2], [3, 2, 0], [3, 0, 1], [0, 2, 1]];
        let m = Mesh::from_arrays(v.clone(), &f).unwrap();
        assert_eq!(m.vertices, v);
        assert_eq!(m.faces[0], [3, 1, 2]);
        let err = |v: Vec<[f64; 3]>, f: &[[u64; 3]]| Mesh::from_arrays(v, f).unwrap_err();
        assert!(matches!(
            err(v.clone(), &[[0, 1, 9]]),
            MeshErrorKind::IndexOutOfRange { index: 9, .. }
        ));
        assert!(matches!(
            err(v.clone(), &[[0, 1, 1]]),
            MeshErrorKind::RepeatedIndex { face: 0, .. }
        ));
        assert!(matches!(
            err(v.clone(), &f[..1]),
            MeshErrorKind::Unreferenced { vertex: 0 }
        ));
        let mut bad = v.clone();
        bad[2][1] = f64::NAN;
        assert!(matches!(
            err(bad, &f),
            MeshErrorKind::NonFinite { vertex: 2, .. }
        ));
        assert!(matches!(err(v, &[]), MeshErrorKind::NoFaces { .. }));
        let flat = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert!(matches!(err(flat, &[[0, 1, 2]]), MeshErrorKind::ZeroArea));
    }

    #[test]
    fn clean_drops_repeated_duplicate_and_unreferenced() {
        let v = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [5.0, 5.0, 5.0],
            [1.0, 1.0, 0.0],
        ];
        let f = vec![[0, 1, 2], [2, 1, 0], [1, 1, 2], [1, 4, 2]];
        let (m, r) = clean(raw(v, f)).unwrap();
        assert_eq!(r.dropped_duplicate, 1);
        assert_eq!(r.dropped_repeated_index, 1);
        assert_eq!(r.unreferenced_vertices, 1);
        assert_eq!(m.vertices.len(), 4);
        assert_eq!(m.faces, vec![[0, 1, 2], [1, 3, 2]]);
        assert_eq!(m.vertices[3], [1.0, 1.0, 0.0]);
        assert_eq!(r.components, 1);
        assert_eq!(r.boundary_edges, 4);
        assert_eq!(r.non_manifold_edges, 0);
        assert!((m.area() - 1.0).abs() < 1e-15);
    }

    #[test]
    fn clean_rejects_each_problem_with_its_own_error() {
        let tri = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(matches!(
            clean(raw(tri.clone(), vec![[0, 1, 3]])),
            Err(MeshErrorKind::IndexOutOfRange { index: 3, .. })
        ));
        assert!(matches!(
            clean(raw(tri.clone(), vec![])),
            Err(MeshErrorKind::NoFaces { .. })
        ));
        let mut nan = tri.clone();
        nan[1][2] = f64::NAN;
        assert!(matches!(
            clean(raw(nan, vec![[0, 1, 2]])),
            Err(MeshErrorKind::NonFinite { vertex: 1, .. })
        ));
        let line = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert!(matches!(
            clean(raw(line, vec![[0, 1, 2]])),
            Err(MeshErrorKind::ZeroArea)
        ));
    }

    #[test]
    fn non_manifold_edge_and_components_are_counted() {
        // Three triangles on one edge, plus a separate triangle.
        let v = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.5, 1.0, 0.0],
            [0.5, -1.0, 0.0],
            [0.5, 0.0, 1.0],
            [9.0, 0.0, 0.0],
            [10.0, 0.0, 0.0],
            [9.0, 1.0, 0.0],
        ];
        let f = vec![[0, 1, 2], [1, 0, 3], [0, 1, 4], [5, 6, 7]];
        let (_, r) = clean(raw(v, f)).unwrap();
        assert_eq!(r.non_manifold_edges, 1);
        assert_eq!(r.components, 2);
    }

    #[test]
    fn header_claim_is_bounded_by_file_size() {
        assert!(check_claim("vertices", 10, 6, 59, 100).is_ok());
        assert!(matches!(
            check_claim("vertices", 1 << 40, 6, 100, 200),
            Err(MeshErrorKind::HeaderTooLarge { .. })
        ));
    }
}
