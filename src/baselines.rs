//! Classic shape descriptors computed by the same tool, for comparison and as parts of the
//! combined descriptors: ShapeDNA (Reuter et al. 2006: the area-normalised Laplace–Beltrami
//! eigenvalue sequence, compared by Euclidean distance), Osada's D2 (2002: the distribution of
//! Euclidean distances between random surface points, scale-normalised, compared by L1), and
//! the distribution of the scaled heat kernel signature over the surface (after Sun et al.
//! 2009, compared by Wasserstein-1 distances).

use crate::mesh::{norm, sub, Mesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// ShapeDNA: `lambda_i * area` for the non-zero eigenvalues, ascending.
pub fn shape_dna(eigenvalues: &[f64], n_zero: usize, area: f64) -> Vec<f64> {
    eigenvalues[n_zero.min(eigenvalues.len())..]
        .iter()
        .map(|l| l * area)
        .collect()
}

/// The floor of a ShapeDNA entry under [`log_spectrum_distance`]: a scale-free `lambda * area`
/// below it can only be a zero mode the eigen stage did not count, not a shape's first
/// eigenvalue (a tube 100 times longer than wide has about 0.6).
pub const LOG_FLOOR: f64 = 1e-9;

/// ShapeDNA compared by relative differences: the Euclidean distance between
/// `ln(lambda_i * area)` of two sequences over their common prefix (entries floored at
/// [`LOG_FLOOR`]). By Weyl's law `lambda_i * area ~ 4 pi i`, so the plain Euclidean distance
/// ([`euclidean`]) weighs eigenvalue `i` by about `i` and is decided by the highest ones, the
/// least stable under remeshing; on the log scale a one per cent change of any eigenvalue
/// counts the same. A Euclidean distance of a fixed map, so a metric on spectra.
pub fn log_spectrum_distance(a: &[f64], b: &[f64]) -> f64 {
    let ln = |x: f64| x.max(LOG_FLOOR).ln();
    a.iter()
        .zip(b)
        .map(|(&x, &y)| (ln(x) - ln(y)).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Euclidean distance over the common prefix of two sequences.
pub fn euclidean(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// Parameters of D2.
#[derive(Clone, Debug)]
pub struct D2Params {
    /// Random surface points.
    pub points: usize,
    /// Random pairs of them.
    pub pairs: usize,
    /// Histogram bins on `[0, range * mean]`.
    pub bins: usize,
    /// Histogram range in multiples of the mean distance.
    pub range: f64,
    /// Sampler seed.
    pub seed: u64,
}

impl Default for D2Params {
    fn default() -> Self {
        D2Params {
            points: 4096,
            pairs: 200_000,
            bins: 64,
            range: 4.0,
            seed: 0,
        }
    }
}

/// Points drawn uniformly on the surface (area-weighted triangles, uniform barycentrics); of a
/// point cloud, points drawn from the cloud (uniformly, with replacement).
pub fn surface_points(mesh: &Mesh, count: usize, rng: &mut ChaCha8Rng) -> Vec<[f64; 3]> {
    if mesh.faces.is_empty() {
        let n = mesh.vertices.len();
        return (0..count)
            .map(|_| mesh.vertices[rng.gen_range(0..n)])
            .collect();
    }
    let mut cum = Vec::with_capacity(mesh.faces.len());
    let mut acc = 0.0;
    for f in 0..mesh.faces.len() {
        acc += mesh.triangle_area(f);
        cum.push(acc);
    }
    (0..count)
        .map(|_| {
            let t = rng.gen::<f64>() * acc;
            let f = cum.partition_point(|&c| c < t).min(mesh.faces.len() - 1);
            let [a, b, c] = mesh.faces[f].map(|i| mesh.vertices[i as usize]);
            let (mut u, mut v) = (rng.gen::<f64>(), rng.gen::<f64>());
            if u + v > 1.0 {
                u = 1.0 - u;
                v = 1.0 - v;
            }
            let (ab, ac) = (sub(b, a), sub(c, a));
            [
                a[0] + u * ab[0] + v * ac[0],
                a[1] + u * ab[1] + v * ac[1],
                a[2] + u * ab[2] + v * ac[2],
            ]
        })
        .collect()
}

/// The D2 histogram (fractions summing to 1) of distances divided by their mean.
pub fn d2(mesh: &Mesh, p: &D2Params) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
    let pts = surface_points(mesh, p.points, &mut rng);
    let d: Vec<f64> = (0..p.pairs)
        .map(|_| {
            let (i, j) = (rng.gen_range(0..pts.len()), rng.gen_range(0..pts.len()));
            norm(sub(pts[i], pts[j]))
        })
        .collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let mut h = vec![0.0; p.bins];
    for x in d {
        let k = ((x / mean) / p.range * p.bins as f64) as usize;
        h[k.min(p.bins - 1)] += 1.0;
    }
    let total: f64 = h.iter().sum();
    h.iter().map(|c| c / total).collect()
}

/// Parameters of [`heat_signatures`].
#[derive(Clone, Debug)]
pub struct HksParams {
    /// Scale-free diffusion times `tau` (in units of the surface area: a time `t` on a
    /// surface of area `A` is `tau = t / A`), ascending.
    pub times: Vec<f64>,
    /// Quantile levels per time, at `(j + 1/2) / quantiles`.
    pub quantiles: usize,
}

impl Default for HksParams {
    /// Six times from `0.005` to `0.2`, log-spaced (about a factor 2.1 apart): at the first,
    /// `exp(-lambda_100 * A * tau) ~ exp(-6)` (Weyl: `lambda_i * A ~ 4 pi i`), so 100
    /// eigenpairs resolve it; at the last, heat has spread over the whole of most shapes.
    /// 32 quantiles each.
    fn default() -> Self {
        let (lo, hi, t) = (0.005f64, 0.2f64, 6);
        HksParams {
            times: (0..t)
                .map(|j| lo * (hi / lo).powf(j as f64 / (t - 1) as f64))
                .collect(),
            quantiles: 32,
        }
    }
}

/// The distribution of the scaled heat kernel signature over the surface (after Sun,
/// Ovsjanikov and Guibas 2009, and Fang et al.'s temperature distribution, 2011): at each
/// scale-free time `tau`, `h(x) = sum_i exp(-lambda_i A tau) A phi_i(x)^2` (eigenvectors
/// `B`-orthonormal, so the area-weighted mean of `h` is the heat trace `Z(tau)`), scaled by
/// `Z(tau)`; the area-weighted quantiles of `ln(h / Z)`, time after time (`times.len() *
/// quantiles` values). Intrinsic (pose-free), scale-free, independent of the eigenvectors'
/// signs and of the basis chosen inside an eigenspace (one the `k` pairs hold whole), and,
/// being area-weighted, of how densely the vertices sample the surface. Compared by
/// [`quantile_l1`], the sum over times of the Wasserstein-1 distances between the
/// distributions.
///
/// `vectors` is column-major `n x k` (`k = eigenvalues.len()`), `mass` the lumped masses.
pub fn heat_signatures(
    eigenvalues: &[f64],
    vectors: &[f64],
    mass: &[f64],
    p: &HksParams,
) -> Vec<f64> {
    let n = mass.len();
    let k = eigenvalues.len().min(vectors.len() / n.max(1));
    let area: f64 = mass.iter().sum();
    let mut out = Vec::with_capacity(p.times.len() * p.quantiles);
    let mut h = vec![0.0; n];
    let mut order: Vec<usize> = (0..n).collect();
    for &tau in &p.times {
        h.iter_mut().for_each(|v| *v = 0.0);
        let mut trace = 0.0;
        for i in 0..k {
            let w = (-eigenvalues[i].max(0.0) * area * tau).exp();
            trace += w;
            let col = &vectors[i * n..(i + 1) * n];
            for (v, &phi) in h.iter_mut().zip(col) {
                *v += w * phi * phi;
            }
        }
        let scale = area / trace;
        let logs: Vec<f64> = h
            .iter()
            .map(|&v| (v * scale).max(f64::MIN_POSITIVE).ln())
            .collect();
        order.sort_unstable_by(|&a, &b| logs[a].total_cmp(&logs[b]));
        let mut cum = 0.0;
        let mut at = 0;
        for j in 0..p.quantiles {
            let level = (j as f64 + 0.5) / p.quantiles as f64 * area;
            while at + 1 < n && cum + mass[order[at]] < level {
                cum += mass[order[at]];
                at += 1;
            }
            out.push(if n == 0 { 0.0 } else { logs[order[at]] });
        }
    }
    out
}

/// `sum_j |a_j - b_j| / quantiles` over the common length: for the quantiles of several times
/// laid end to end, the sum over times of the Wasserstein-1 distances between the
/// distributions they sample (midpoint rule). A metric on quantile vectors.
pub fn quantile_l1(a: &[f64], b: &[f64], quantiles: usize) -> f64 {
    l1(a, b) / quantiles.max(1) as f64
}

/// L1 distance between two histograms.
pub fn l1(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::synth;

    #[test]
    fn d2_is_invariant_to_rigid_motion_and_scale_and_separates_shapes() {
        let s = synth::icosphere(3);
        let moved = synth::transform(
            &s,
            synth::rotation([1.0, 1.0, 0.0], 0.4),
            5.0,
            [3.0, 0.0, 1.0],
        );
        let p = D2Params::default();
        let (a, b) = (d2(&s, &p), d2(&moved, &p));
        assert!((a.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let torus = d2(&synth::torus(2.0, 0.5, 40, 16), &p);
        assert!(
            l1(&a, &b) < 0.5 * l1(&a, &torus),
            "{} vs {}",
            l1(&a, &b),
            l1(&a, &torus)
        );
    }

    /// On the log scale a one per cent change counts the same for the first eigenvalue as for
    /// the hundredth; the plain Euclidean distance makes the hundredth about a hundred times
    /// louder. The log distance is a metric, and a floored zero mode stays finite.
    #[test]
    fn the_log_spectrum_distance_weighs_every_eigenvalue_alike() {
        let weyl: Vec<f64> = (1..=100)
            .map(|i| 4.0 * std::f64::consts::PI * i as f64)
            .collect();
        let bumped = |k: usize| {
            let mut v = weyl.clone();
            v[k] *= 1.01;
            v
        };
        let (first, last) = (bumped(0), bumped(99));
        let (lf, ll) = (
            log_spectrum_distance(&weyl, &first),
            log_spectrum_distance(&weyl, &last),
        );
        assert!((lf - 1.01f64.ln()).abs() < 1e-12 && (lf - ll).abs() < 1e-12);
        let (ef, el) = (euclidean(&weyl, &first), euclidean(&weyl, &last));
        assert!((el / ef - 100.0).abs() < 1e-9, "{}", el / ef);
        assert_eq!(log_spectrum_distance(&weyl, &weyl), 0.0);
        // Symmetric, and the triangle inequality on random spectra.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let s: Vec<Vec<f64>> = (0..12)
            .map(|_| weyl.iter().map(|w| w * rng.gen_range(0.8..1.25)).collect())
            .collect();
        for a in &s {
            for b in &s {
                assert_eq!(log_spectrum_distance(a, b), log_spectrum_distance(b, a));
                for c in &s {
                    let (ab, bc) = (log_spectrum_distance(a, b), log_spectrum_distance(b, c));
                    assert!(log_spectrum_distance(a, c) <= ab + bc + 1e-12);
                }
            }
        }
        let zero = [0.0, 10.0];
        assert!(log_spectrum_distance(&zero, &[5.0, 10.0]).is_finite());
    }

    /// A mesh's heat signatures from `k` eigenpairs (and the basis, for tampering).
    fn signatures(m: &Mesh, k: usize) -> (Vec<f64>, crate::eigen::Eigenbasis, Vec<f64>) {
        let ops = crate::operators::build(m, &Default::default()).unwrap();
        let p = crate::eigen::EigenParams {
            k,
            ..Default::default()
        };
        let b = crate::eigen::solve(&ops, &p).unwrap();
        let h = heat_signatures(&b.eigenvalues, &b.vectors, &ops.mass, &HksParams::default());
        (h, b, ops.mass)
    }

    fn w1(a: &[f64], b: &[f64]) -> f64 {
        quantile_l1(a, b, HksParams::default().quantiles)
    }

    /// On the round sphere the heat kernel signature is the same at every point (each
    /// eigenspace of degree `l` sums to `(2l + 1) / 4 pi` everywhere), so with whole
    /// eigenspaces (36 pairs: `l <= 5`) every quantile of `ln(h / Z)` is about 0, whatever the
    /// time; a torus has a spread. Rigid motion, scale, vertex order and eigenvector signs
    /// change nothing; four times the vertex density on one side changes little (the
    /// distribution is area-weighted), against the distance to the sphere.
    #[test]
    fn heat_signatures_are_flat_on_the_sphere_and_invariant() {
        let p = HksParams::default();
        let (sphere, _, _) = signatures(&synth::icosphere(3), 36);
        assert_eq!(sphere.len(), p.times.len() * p.quantiles);
        let flat = sphere.iter().fold(0.0f64, |m, q| m.max(q.abs()));
        assert!(flat < 0.02, "sphere quantiles up to {flat}");
        let torus = synth::jitter(&synth::torus(2.0, 0.7, 48, 20), 0.01, 1);
        let (t, b, mass) = signatures(&torus, 40);
        let spread = t.iter().fold(0.0f64, |m, q| m.max(q.abs()));
        assert!(spread > 0.2, "torus quantiles only up to {spread}");
        let far = w1(&t, &sphere);
        let moved = synth::transform(
            &synth::permute(&torus, 7),
            synth::rotation([0.3, 1.0, 0.2], 1.1),
            3.5,
            [1.0, -2.0, 0.5],
        );
        let (m, _, _) = signatures(&moved, 40);
        assert!(w1(&t, &m) < 1e-6 * far, "{} against {far}", w1(&t, &m));
        let mut flipped = b.vectors.to_vec();
        for (i, col) in flipped.chunks_mut(b.n).enumerate() {
            if i % 3 == 1 {
                col.iter_mut().for_each(|v| *v = -*v);
            }
        }
        let f = heat_signatures(&b.eigenvalues, &flipped, &mass, &p);
        assert_eq!(f, t);
        let (dense, _, _) = signatures(&synth::refine_side(&torus, [1.0, 0.2, 0.1], 0.3), 40);
        assert!(
            w1(&t, &dense) < 0.1 * far,
            "one side refined: {} against {far}",
            w1(&t, &dense)
        );
        // A metric on quantile vectors (an L1 norm of differences, scaled).
        assert_eq!(w1(&t, &t), 0.0);
        assert_eq!(w1(&t, &sphere), w1(&sphere, &t));
        assert!(w1(&t, &sphere) <= w1(&t, &dense) + w1(&dense, &sphere) + 1e-12);
    }

    #[test]
    fn shape_dna_is_scale_free() {
        assert_eq!(shape_dna(&[0.0, 2.0, 4.0], 1, 3.0), vec![6.0, 12.0]);
        assert_eq!(euclidean(&[0.0, 3.0], &[4.0, 0.0, 9.0]), 5.0);
    }
}
