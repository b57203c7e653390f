//! The robust Laplacian: cotangent operators of an intrinsic Delaunay triangulation of the
//! tufted cover, after Sharp & Crane, "A Laplacian for Nonmanifold Triangle Meshes" (SGP 2020).
//!
//! Any triangle soup (non-manifold edges, fins, bowties, duplicated or inconsistently oriented
//! faces, slivers) goes through four steps, all on edge lengths alone:
//!
//! 1. **Mollification.** With `δ = factor · mean edge length`, the least `ε ≥ 0` such that every
//!    triangle satisfies the triangle inequality by `δ` after `ε` is added to every edge:
//!    `ε = max(0, max over faces and corners of l_c - l_a - l_b + δ)`.
//! 2. **Tufted cover.** Each face becomes two sheets (front and back). Around every edge the
//!    faces are sorted by the angle of their third vertex about the edge, and each sheet is
//!    glued to the neighbouring face's sheet across the wedge between them; a boundary edge
//!    glues a face's front to its own back. The result is a closed, oriented, edge-manifold
//!    Δ-complex on the same vertices whose area is twice the input's.
//! 3. **Intrinsic Delaunay flips.** While some edge's cotangent weight
//!    `(cot α + cot β) / 2` is below `-DELAUNAY_EPS`, it is flipped (its new length found by
//!    laying the two triangles out in the plane), its quad's edges queued again.
//! 4. **Operators.** Cotangent `L` and lumped (a third of each triangle's area per corner) `M`
//!    of the cover, halved, so they describe the surface once.
//!
//! On a manifold mesh whose triangulation is already Delaunay the result is the ordinary
//! cotangent pair (up to the mollification, which is zero when no triangle is within `δ` of
//! degenerate). Every off-diagonal weight of `L` is then at least `-DELAUNAY_EPS` times the
//! local cotangent scale, and in practice non-negative.
//!
//! The steps follow the reference implementation (robust-laplacian 1.1.0, geometry-central)
//! closely enough that `L` and `M` agree with it to rounding (python/tests/test_robust.py), but
//! the edge numbering is wdd's own, so where an edge's weight ends within `DELAUNAY_EPS` of
//! zero the two may flip differently; see docs/robustness.md.

use crate::mesh::{dot, norm, sub};
use sprs::{CsMat, TriMat};
use std::collections::VecDeque;

/// An edge whose cotangent weight is below `-DELAUNAY_EPS` is flipped (the reference's value).
pub const DELAUNAY_EPS: f64 = 1e-6;

/// What the construction did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobustReport {
    /// Length added to every edge by the mollification.
    pub mollify_epsilon: f64,
    /// Distinct edges of the input (vertex pairs).
    pub input_edges: usize,
    /// Edges of the tufted cover.
    pub cover_edges: usize,
    /// Intrinsic flips of the reference's pass (weights below `-DELAUNAY_EPS`).
    pub flips: usize,
    /// Flips of the strict pass after it (weights below minus their rounding error).
    pub strict_flips: usize,
    /// Flips that were due but refused (a face glued to itself along the edge, a non-finite
    /// new length).
    pub refused_flips: usize,
    /// The most negative off-diagonal cotangent weight left (0 when there is none).
    pub min_weight: f64,
}

/// The robust pair: `L` (symmetric positive semi-definite, CSC, sorted indices) and the
/// diagonal of `M`, for `vertices` joined by `faces` (each with three distinct corners).
///
/// `mollify_factor` is `δ / mean edge length` (robust-laplacian's `mollify_factor`, 1e-5 by
/// default); it must be positive for every triangle to have a positive area.
pub fn operators(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    mollify_factor: f64,
) -> (CsMat<f64>, Vec<f64>, RobustReport) {
    operators_scaled(vertices, faces, mollify_factor, 0.5)
}

/// [`operators`] with the cover's pair scaled by `scale` (`1/2` undoes the double cover; a
/// point cloud's union of fans, which covers the surface about three times, takes `1/6`).
pub fn operators_scaled(
    vertices: &[[f64; 3]],
    faces: &[[u32; 3]],
    mollify_factor: f64,
    scale: f64,
) -> (CsMat<f64>, Vec<f64>, RobustReport) {
    let mut report = RobustReport::default();
    let mut cover = Cover::new(vertices, faces, mollify_factor, &mut report);
    cover.flip_to_delaunay(&mut report);
    let (l, m, min_weight) = cover.assemble(vertices.len(), scale);
    report.min_weight = min_weight;
    report.cover_edges = cover.len.len();
    (l, m, report)
}

/// Distinct undirected edges of `faces`, numbered by first appearance (face by face, corners
/// `0→1, 1→2, 2→0`): the edge of each halfedge `3f + k` and each edge's two vertices.
pub(crate) fn edge_table(faces: &[[u32; 3]]) -> (Vec<u32>, Vec<[u32; 2]>) {
    let mut keyed: Vec<(u64, u32)> = Vec::with_capacity(faces.len() * 3);
    for (f, t) in faces.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let key = ((a.min(b) as u64) << 32) | a.max(b) as u64;
            keyed.push((key, (3 * f + k) as u32));
        }
    }
    keyed.sort_unstable();
    // Groups of equal keys, each led by its least halfedge; numbered in that halfedge's order.
    let mut groups: Vec<(u32, usize, usize)> = Vec::new();
    let mut i = 0;
    while i < keyed.len() {
        let mut j = i + 1;
        while j < keyed.len() && keyed[j].0 == keyed[i].0 {
            j += 1;
        }
        groups.push((keyed[i].1, i, j));
        i = j;
    }
    groups.sort_unstable_by_key(|g| g.0);
    let mut edge_of = vec![0u32; faces.len() * 3];
    let mut ends = Vec::with_capacity(groups.len());
    for (id, &(_, s, e)) in groups.iter().enumerate() {
        let key = keyed[s].0;
        ends.push([(key >> 32) as u32, key as u32]);
        for &(_, h) in &keyed[s..e] {
            edge_of[h as usize] = id as u32;
        }
    }
    (edge_of, ends)
}

/// The tufted cover as explicit halfedges: `next` cycles each face's three, `twin` pairs each
/// with the one glued to it, `edge` names their shared edge.
struct Cover {
    tail: Vec<u32>,
    next: Vec<u32>,
    twin: Vec<u32>,
    edge: Vec<u32>,
    face: Vec<u32>,
    /// One halfedge per face.
    face_he: Vec<u32>,
    /// One halfedge per edge, and the edge's intrinsic length.
    edge_he: Vec<u32>,
    len: Vec<f64>,
}

const NONE: u32 = u32::MAX;

impl Cover {
    /// Steps 1 and 2: mollified lengths, and the sheets glued in angular order.
    ///
    /// Cover face `2f` is face `f` as given (halfedges `6f + k`: corner `k` to `k + 1`), face
    /// `2f + 1` its reverse `(f0, f2, f1)`; front halfedge `6f + k` and back `6f + 5 - k` run
    /// along the same edge in opposite directions.
    fn new(
        vertices: &[[f64; 3]],
        faces: &[[u32; 3]],
        mollify_factor: f64,
        report: &mut RobustReport,
    ) -> Cover {
        let (edge_of, ends) = edge_table(faces);
        let mut len: Vec<f64> = ends
            .iter()
            .map(|&[a, b]| norm(sub(vertices[a as usize], vertices[b as usize])))
            .collect();
        report.input_edges = len.len();
        let mean = len.iter().sum::<f64>() / len.len().max(1) as f64;
        let delta = mollify_factor * mean;
        let mut eps = 0.0f64;
        for f in 0..faces.len() {
            let l = [0, 1, 2].map(|k| len[edge_of[3 * f + k] as usize]);
            for k in 0..3 {
                eps = eps.max(l[k] - l[(k + 1) % 3] - l[(k + 2) % 3] + delta);
            }
        }
        len.iter_mut().for_each(|l| *l += eps);
        report.mollify_epsilon = eps;

        let nh = faces.len() * 6;
        let mut tail = vec![0u32; nh];
        let mut next = vec![0u32; nh];
        let mut face = vec![0u32; nh];
        for (f, t) in faces.iter().enumerate() {
            let back = [t[0], t[2], t[1]];
            for k in 0..3 {
                tail[6 * f + k] = t[k];
                tail[6 * f + 3 + k] = back[k];
                next[6 * f + k] = (6 * f + (k + 1) % 3) as u32;
                next[6 * f + 3 + k] = (6 * f + 3 + (k + 1) % 3) as u32;
                face[6 * f + k] = (2 * f) as u32;
                face[6 * f + 3 + k] = (2 * f + 1) as u32;
            }
        }
        let face_he = (0..2 * faces.len()).map(|c| (3 * c) as u32).collect();

        // Front halfedges of each input edge, grouped (edge_of numbers them densely).
        let ne = ends.len();
        let mut start = vec![0usize; ne + 1];
        for &e in &edge_of {
            start[e as usize + 1] += 1;
        }
        for e in 0..ne {
            start[e + 1] += start[e];
        }
        let mut fill = start.clone();
        let mut members = vec![0u32; edge_of.len()];
        for (h, &e) in edge_of.iter().enumerate() {
            members[fill[e as usize]] = h as u32;
            fill[e as usize] += 1;
        }

        let mut twin = vec![NONE; nh];
        let mut edge = vec![NONE; nh];
        let mut edge_he = vec![NONE; ne];
        let mut extra_len = Vec::new();
        let mut extra_he = Vec::new();
        let front = |h: u32| 6 * (h / 3) + h % 3;
        let back = |h: u32| 6 * (h / 3) + 5 - h % 3;
        let mut around: Vec<(f64, i64, u32, u32)> = Vec::new();
        for e in 0..ne {
            let [p, q] = ends[e];
            // (angle, stacking key, side running p→q, side running q→p) of each incident face.
            around.clear();
            let (pp, pq) = (vertices[p as usize], vertices[q as usize]);
            let frame = tangent_frame(sub(pq, pp));
            for &h in &members[start[e]..start[e + 1]] {
                let (fr, bk) = (front(h), back(h));
                let (a, b) = if tail[fr as usize] == p {
                    (fr, bk)
                } else {
                    (bk, fr)
                };
                let k = h % 3;
                let opposite = faces[(h / 3) as usize][((k + 2) % 3) as usize];
                let angle = match frame {
                    Some((u, v)) if start[e + 1] - start[e] > 2 => {
                        let w = sub(vertices[opposite as usize], pp);
                        dot(v, w).atan2(dot(u, w))
                    }
                    _ => 0.0,
                };
                around.push((angle, stack_key(faces[(h / 3) as usize], h / 3, p, q), a, b));
            }
            // Decreasing angle; ties (coincident copies of one triangle) in stack order.
            around.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
            let k = around.len();
            for j in 0..k {
                let (hb, ha) = (around[j].3, around[(j + 1) % k].2);
                let id = if j + 1 == k {
                    e as u32
                } else {
                    extra_len.push(len[e]);
                    extra_he.push(hb);
                    (ne + extra_len.len() - 1) as u32
                };
                twin[hb as usize] = ha;
                twin[ha as usize] = hb;
                edge[hb as usize] = id;
                edge[ha as usize] = id;
                if id as usize == e {
                    edge_he[e] = hb;
                }
            }
        }
        len.extend(extra_len);
        edge_he.extend(extra_he);
        debug_assert!(twin.iter().all(|&t| t != NONE));
        Cover {
            tail,
            next,
            twin,
            edge,
            face,
            face_he,
            edge_he,
            len,
        }
    }

    fn l(&self, h: u32) -> f64 {
        self.len[self.edge[h as usize] as usize]
    }

    /// Half the cotangent `(b² + c² - a²) / 8A` and the size of its terms `(a² + b² + c²) / 8A`,
    /// which bounds its rounding error in units of the machine epsilon.
    fn half_cot_and_size(&self, h: u32) -> (f64, f64) {
        let h1 = self.next[h as usize];
        let h2 = self.next[h1 as usize];
        let (a, b, c) = (self.l(h), self.l(h1), self.l(h2));
        let d = 8.0 * triangle_area(a, b, c);
        ((b * b + c * c - a * a) / d, (a * a + b * b + c * c) / d)
    }

    /// The cotangent weight of edge `e`, `(cot α + cot β) / 2`, and the bound on its rounding
    /// error (16 machine epsilons of its terms' size): a weight within it of zero is zero.
    fn weight(&self, e: usize) -> (f64, f64) {
        let h = self.edge_he[e];
        let (a, sa) = self.half_cot_and_size(h);
        let (b, sb) = self.half_cot_and_size(self.twin[h as usize]);
        (a + b, 16.0 * f64::EPSILON * (sa + sb))
    }

    /// Step 3: flips edges until every weight is at least `-DELAUNAY_EPS` (the reference's
    /// pass, in its queue order), then, from the same state, until every weight is at least
    /// minus its rounding error (so none is left negative; rare, a near-cocircular quad).
    ///
    /// The second pass starts from the edges the first left negative or flipped: every other
    /// edge was last seen non-negative, and an edge's weight changes only when a flip in one of
    /// its two triangles queues it again.
    fn flip_to_delaunay(&mut self, report: &mut RobustReport) {
        let all = (0..self.len.len() as u32).collect();
        let (flips, suspects) = self.flip_while(|w, _| w < -DELAUNAY_EPS, all, report);
        report.flips = flips;
        report.strict_flips = self.flip_while(|w, err| w < -err, suspects, report).0;
    }

    /// Flips edges (`start` queued in order, then the quads of flipped ones) while
    /// `due(weight, rounding)`; returns the flips done and, in edge order, the edges whose
    /// weight was negative when last seen or which were flipped.
    fn flip_while(
        &mut self,
        due: impl Fn(f64, f64) -> bool,
        start: Vec<u32>,
        report: &mut RobustReport,
    ) -> (usize, Vec<u32>) {
        let ne = self.len.len();
        let mut queued = vec![false; ne];
        let mut suspect = vec![false; ne];
        for &e in &start {
            queued[e as usize] = true;
        }
        let mut queue: VecDeque<u32> = start.into();
        let mut flips = 0;
        while let Some(e) = queue.pop_front() {
            queued[e as usize] = false;
            let (w, err) = self.weight(e as usize);
            suspect[e as usize] = w < 0.0;
            if !due(w, err) {
                continue;
            }
            match self.flip(e as usize) {
                Some(quad) => {
                    flips += 1;
                    // The new diagonal's weight is positive in exact arithmetic; rounding can
                    // leave it a hair below zero, so the strict pass looks again.
                    suspect[e as usize] = true;
                    for h in quad {
                        let f = self.edge[h as usize];
                        if !queued[f as usize] {
                            queued[f as usize] = true;
                            queue.push_back(f);
                        }
                    }
                }
                None => report.refused_flips += 1,
            }
        }
        let suspects = (0..ne as u32).filter(|&e| suspect[e as usize]).collect();
        (flips, suspects)
    }

    /// Flips edge `e` (halfedges `i→j` in face `(i, j, k)` and `j→i` in `(j, i, l)`) to `k–l`,
    /// returning the quad's four other halfedges; `None` when the flip is impossible.
    fn flip(&mut self, e: usize) -> Option<[u32; 4]> {
        let h = self.edge_he[e];
        let t = self.twin[h as usize];
        let (hn, tn) = (self.next[h as usize], self.next[t as usize]);
        let (hp, tp) = (self.next[hn as usize], self.next[tn as usize]);
        // A face glued to itself along `e` has no quad to flip in. (A flip that leaves an
        // endpoint with a single edge, as at the tip of a fin, is fine in a Δ-complex.)
        if self.face[h as usize] == self.face[t as usize] {
            return None;
        }
        // Lay out i = (0, 0), j = (l_ij, 0), k above and l below the axis.
        let lij = self.len[e];
        let (ljk, lki) = (self.l(hn), self.l(hp));
        let (lil, llj) = (self.l(tn), self.l(tp));
        let xk = (lij * lij + lki * lki - ljk * ljk) / (2.0 * lij);
        let yk = 2.0 * triangle_area(lij, ljk, lki) / lij;
        let xl = (lij * lij + lil * lil - llj * llj) / (2.0 * lij);
        let yl = -2.0 * triangle_area(lij, lil, llj) / lij;
        let new = (xk - xl).hypot(yk - yl);
        if !new.is_finite() || !(new > 0.0) {
            return None;
        }
        let (fa, fb) = (self.face[h as usize], self.face[t as usize]);
        let (k, l) = (self.tail[hp as usize], self.tail[tp as usize]);
        // (l→k, k→i, i→l) and (k→l, l→j, j→k).
        self.tail[h as usize] = l;
        self.tail[t as usize] = k;
        self.next[h as usize] = hp;
        self.next[hp as usize] = tn;
        self.next[tn as usize] = h;
        self.next[t as usize] = tp;
        self.next[tp as usize] = hn;
        self.next[hn as usize] = t;
        self.face[tn as usize] = fa;
        self.face[hn as usize] = fb;
        self.face_he[fa as usize] = h;
        self.face_he[fb as usize] = t;
        self.len[e] = new;
        Some([hp, tn, tp, hn])
    }

    /// Step 4: `scale` times the cover's cotangent `L` and lumped mass, and the least
    /// off-diagonal weight.
    fn assemble(&self, n: usize, scale: f64) -> (CsMat<f64>, Vec<f64>, f64) {
        let mut mass = vec![0.0; n];
        for &h in &self.face_he {
            let h1 = self.next[h as usize];
            let h2 = self.next[h1 as usize];
            let third = triangle_area(self.l(h), self.l(h1), self.l(h2)) / 3.0;
            for x in [h, h1, h2] {
                mass[self.tail[x as usize] as usize] += scale * third;
            }
        }
        let mut tri = TriMat::with_capacity((n, n), self.len.len() * 4);
        let mut diag = vec![0.0; n];
        let mut min_weight = 0.0f64;
        for e in 0..self.len.len() {
            let h = self.edge_he[e];
            let (i, j) = (
                self.tail[h as usize] as usize,
                self.tail[self.twin[h as usize] as usize] as usize,
            );
            if i == j {
                continue; // a loop adds w twice and takes it twice from the same diagonal
            }
            let (mut w, err) = self.weight(e);
            // A weight within its rounding error of zero (a cocircular quad, such as a
            // rectangle's diagonal) is zero, not negative.
            if w < 0.0 && -w <= err {
                w = 0.0;
            }
            let w = scale * w;
            min_weight = min_weight.min(w);
            tri.add_triplet(i, j, -w);
            tri.add_triplet(j, i, -w);
            diag[i] += w;
            diag[j] += w;
        }
        for (i, d) in diag.into_iter().enumerate() {
            tri.add_triplet(i, i, d);
        }
        (tri.to_csc(), mass, min_weight)
    }
}

/// The order of coincident copies of one triangle around its edge `p < q`, which their equal
/// angles leave open: copies are layers stacked along the normal of the triangle's vertices
/// taken in increasing order, in face order, and each edge sees them in that stacking. The
/// cover is then the same, up to renaming, however faces or vertices are listed (an arbitrary
/// order, as in the reference's unstable sort, glues the layers differently at different
/// edges, so that L depends on the listing; nonmanifold-laplacian issue #4).
fn stack_key(face: [u32; 3], index: u32, p: u32, q: u32) -> i64 {
    let (lo, hi) = (
        face.iter().copied().min().expect("three corners"),
        face.iter().copied().max().expect("three corners"),
    );
    // The winding lo → mid → hi runs p → q unless the edge is (lo, hi); the stacking normal
    // then faces increasing angle, where the upper layers lie, so they come first.
    if (p, q) == (lo, hi) {
        index as i64
    } else {
        -(index as i64)
    }
}

/// Area from edge lengths (Kahan's form of Heron's formula, stable for needles; 0 when the
/// lengths violate the triangle inequality).
pub(crate) fn triangle_area(a: f64, b: f64, c: f64) -> f64 {
    let (mut a, mut b, mut c) = (a, b, c);
    if a < b {
        std::mem::swap(&mut a, &mut b);
    }
    if b < c {
        std::mem::swap(&mut b, &mut c);
    }
    if a < b {
        std::mem::swap(&mut a, &mut b);
    }
    let p = (a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c));
    0.25 * p.max(0.0).sqrt()
}

/// A right-handed frame `(u, v)` perpendicular to `d` (`u × v` along `d`), `None` for `d = 0`.
fn tangent_frame(d: [f64; 3]) -> Option<([f64; 3], [f64; 3])> {
    let n = norm(d);
    if !(n > 0.0) {
        return None;
    }
    let d = d.map(|c| c / n);
    let t = if d[0].abs() > 0.9 {
        [0.0, 1.0, 0.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let u = unit(crate::mesh::cross(t, d));
    let v = crate::mesh::cross(d, u);
    Some((u, v))
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = norm(v);
    v.map(|c| c / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{synth, Mesh};
    use crate::operators::{build, OperatorParams};

    fn dense(l: &CsMat<f64>) -> Vec<Vec<f64>> {
        let n = l.rows();
        let mut d = vec![vec![0.0; n]; n];
        for (&v, (i, j)) in l.iter() {
            d[i][j] += v;
        }
        d
    }

    fn max_diff(a: &CsMat<f64>, b: &CsMat<f64>) -> f64 {
        let (a, b) = (dense(a), dense(b));
        a.iter()
            .flatten()
            .zip(b.iter().flatten())
            .fold(0.0, |m, (x, y)| m.max((x - y).abs()))
    }

    /// A jittered sphere with fins (two on one edge, of both orientations), a duplicated face,
    /// a reversed duplicate and a second sphere touching it at one vertex.
    fn soup() -> Mesh {
        let ball = synth::jitter(&synth::icosphere(1), 0.03, 4);
        let mut m = ball.clone();
        let nb = m.vertices.len() as u32;
        let [a, b, _] = m.faces[0];
        let (pa, pb) = (m.vertices[a as usize], m.vertices[b as usize]);
        let mid = [0, 1, 2].map(|c| (pa[c] + pb[c]) / 2.0);
        m.vertices.push(mid.map(|c| 1.7 * c));
        m.vertices
            .push([mid[0] * 1.3, mid[1] * 1.3, mid[2] * 1.3 + 0.3]);
        m.faces.push([a, b, nb]);
        m.faces.push([b, a, nb + 1]);
        m.faces.push(m.faces[5]);
        let f = m.faces[7];
        m.faces.push([f[2], f[1], f[0]]);
        let other = synth::transform(
            &ball,
            synth::rotation([0.0, 1.0, 0.0], 0.4),
            0.8,
            [2.5, 0.0, 0.0],
        );
        let shift = nb + 2;
        m.vertices.extend(other.vertices.iter().skip(1));
        for f in &other.faces {
            m.faces
                .push(f.map(|i| if i == 0 { 3 } else { i - 1 + shift }));
        }
        m
    }

    #[test]
    fn a_delaunay_manifold_mesh_gets_the_cotan_pair() {
        let m = synth::icosphere(3);
        let (l, mass, report) = operators(&m.vertices, &m.faces, 1e-5);
        assert_eq!(
            (report.flips, report.strict_flips, report.mollify_epsilon),
            (0, 0, 0.0)
        );
        let c = build(&m, &OperatorParams::default()).unwrap();
        let scale = c
            .stiffness
            .data()
            .iter()
            .fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(max_diff(&l, &c.stiffness) < 1e-13 * scale);
        for (x, y) in mass.iter().zip(&c.mass) {
            assert!((x - y).abs() < 1e-14 * y);
        }
    }

    #[test]
    fn a_soup_gets_a_valid_pair_whatever_the_order_of_its_faces() {
        let m = soup();
        let (_, non_manifold) = m.edge_counts();
        assert!(non_manifold >= 1);
        let (l, mass, report) = operators(&m.vertices, &m.faces, 1e-5);
        assert!(report.flips > 0, "{report:?}");
        assert!(report.min_weight >= 0.0, "{report:?}");
        assert!(mass.iter().all(|&x| x > 0.0));
        let scale = l.diag().data().iter().fold(0.0f64, |a, &b| a.max(b));
        for row in dense(&l) {
            assert!(row.iter().sum::<f64>().abs() < 1e-12 * scale);
        }
        // Faces listed backwards, each with its corners rotated and every third reversed: the
        // same cover, so the same operators.
        let mut faces: Vec<[u32; 3]> = m.faces.iter().rev().copied().collect();
        for (i, f) in faces.iter_mut().enumerate() {
            *f = [f[1], f[2], f[0]];
            if i % 3 == 0 {
                f.swap(0, 1);
            }
        }
        let (l2, mass2, _) = operators(&m.vertices, &faces, 1e-5);
        assert!(max_diff(&l, &l2) < 1e-12 * scale, "{}", max_diff(&l, &l2));
        for (x, y) in mass.iter().zip(&mass2) {
            assert!((x - y).abs() < 1e-12 * y);
        }
    }

    #[test]
    fn mollification_is_the_least_epsilon_that_clears_delta() {
        // One triangle with a flat corner (1 + 1 = 2) gets exactly delta more on each edge.
        let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        let (_, mass, r) = operators(&v, &[[0, 1, 2]], 1e-3);
        let delta = 1e-3 * (1.0 + 1.0 + 2.0) / 3.0;
        assert!((r.mollify_epsilon - delta).abs() < 1e-15, "{r:?}");
        // Lengths 1+d, 1+d, 2+d: a positive area, which the flips (the obtuse corner's edge
        // goes) share out but keep.
        let area = triangle_area(1.0 + delta, 1.0 + delta, 2.0 + delta);
        assert!(area > 0.0);
        assert!(
            (mass.iter().sum::<f64>() - area).abs() < 1e-12 * area,
            "{mass:?} {area}"
        );
        assert!(r.min_weight >= 0.0, "{r:?}");
    }

    #[test]
    fn heron_is_stable_for_needles() {
        // Sides 1, 1, 2 - t with t = 2^-33: the area is (2 - t) sqrt((4 - t) t) / 4, which
        // the textbook form s(s-a)(s-b)(s-c) gets wrong in most digits.
        let t = 2f64.powi(-33);
        let exact = (2.0 - t) * ((4.0 - t) * t).sqrt() / 4.0;
        let area = triangle_area(1.0, 2.0 - t, 1.0);
        assert!(
            (area - exact).abs() < 4.0 * f64::EPSILON * exact,
            "{area} {exact}"
        );
        assert_eq!(triangle_area(1.0, 1.0, 3.0), 0.0);
    }
}
