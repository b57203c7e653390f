//! Two classic shape descriptors computed by the same tool for comparison: ShapeDNA (Reuter et
//! al. 2006: the area-normalised Laplace–Beltrami eigenvalue sequence, compared by Euclidean
//! distance) and Osada's D2 (2002: the distribution of Euclidean distances between random
//! surface points, scale-normalised, compared by L1).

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

    #[test]
    fn shape_dna_is_scale_free() {
        assert_eq!(shape_dna(&[0.0, 2.0, 4.0], 1, 3.0), vec![6.0, 12.0]);
        assert_eq!(euclidean(&[0.0, 3.0], &[4.0, 0.0, 9.0]), 5.0);
    }
}
