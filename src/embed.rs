//! Stage 4: spectral filters and the embedding `psi(p)_i = sqrt(w_i) phi_i(p)` (docs/spec.md §4).
//!
//! A filter turns the non-zero eigenvalues into weights `w_i`; the spectral distance between
//! two vertices is then the Euclidean distance between their rows of the embedding. Zero modes
//! (constant per component) always get weight zero and are left out of the embedding.

use crate::array::F64Array;
use crate::eigen::Eigenbasis;
use serde::{Deserialize, Serialize};

/// Which points of a filter's list are summed: the wave kernel's energies, or the heat
/// filter's times.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", tag = "kind")]
pub enum EnergySelection {
    /// All of them (the WKS default, and the heat filter's).
    #[default]
    All,
    /// One, by index in `0..n` (for the wave, the paper's eq. 10 with one `e_N`).
    Single {
        /// Index.
        index: usize,
    },
    /// Those with index in `from..=to`.
    Band {
        /// First index.
        from: usize,
        /// Last index (inclusive).
        to: usize,
    },
}

impl EnergySelection {
    /// Whether every point is summed (the default, left out of cache keys).
    pub fn is_all(&self) -> bool {
        *self == EnergySelection::All
    }

    /// The inclusive index range `from..=to` of a list of `n`, or an error naming it.
    pub fn range(&self, n: usize) -> Result<(usize, usize), FilterError> {
        let (from, to) = match *self {
            EnergySelection::All => (0, n.saturating_sub(1)),
            EnergySelection::Single { index } => (index, index),
            EnergySelection::Band { from, to } => (from, to),
        };
        if from > to || to >= n {
            return Err(FilterError::BadEnergy(format!("{from}..={to}"), n));
        }
        Ok((from, to))
    }
}

/// Wave kernel (WKS) filter parameters, in pyFM's and geomfum's convention.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WaveParams {
    /// Number of energies `E`, evenly spaced on
    /// `[log l_1 + 2 sigma, log l_max - 2 sigma]`.
    pub n_energies: usize,
    /// `sigma = sigma_factor * (log l_max - log l_1) / E`.
    pub sigma_factor: f64,
    /// Which energies are summed.
    pub selection: EnergySelection,
}

impl Default for WaveParams {
    fn default() -> Self {
        WaveParams {
            n_energies: 100,
            sigma_factor: 7.0,
            selection: EnergySelection::All,
        }
    }
}

/// Heat kernel filter parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeatParams {
    /// Explicit diffusion times; empty means the default geometric grid.
    pub times: Vec<f64>,
    /// Points of the default grid from `4 ln 10 / l_max` to `4 ln 10 / l_1`.
    pub n_times: usize,
    /// Which of the times (explicit or the grid's, shortest first) are summed; a band of
    /// the grid is a scale-free choice of short or long times.
    #[serde(skip_serializing_if = "EnergySelection::is_all")]
    pub subset: EnergySelection,
}

impl Default for HeatParams {
    fn default() -> Self {
        HeatParams {
            times: Vec::new(),
            n_times: 10,
            subset: EnergySelection::All,
        }
    }
}

/// The spectral filter (docs/spec.md §4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FilterKind {
    /// Wave kernel: the wave diffusion distance, `wdd` (the paper's; `--preset paper`). The
    /// default, on the mean axis by Wasserstein-1, since the selection protocol of
    /// docs/retrieval.md chose that over nine collections.
    #[default]
    Wave,
    /// `1 / lambda`: commute-time distance (GPS).
    Commute,
    /// `1 / lambda^2`: biharmonic distance.
    Biharmonic,
    /// `exp(-2 t lambda)` summed over times: diffusion distance.
    Heat,
}

crate::config::named_enum!(FilterKind, "filter", {
    Wave => "wave",
    Commute => "commute",
    Biharmonic => "biharmonic",
    Heat => "heat",
});

/// Parameters of the embedding stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterParams {
    /// Which filter.
    pub filter: FilterKind,
    /// Wave parameters (used when `filter = wave`).
    pub wave: WaveParams,
    /// Heat parameters (used when `filter = heat`).
    pub heat: HeatParams,
}

impl FilterParams {
    /// The parameters that matter for the chosen filter (what a cache key should hash).
    pub fn effective(&self) -> serde_json::Value {
        match self.filter {
            FilterKind::Wave => serde_json::json!({"filter": "wave", "wave": self.wave}),
            FilterKind::Heat => serde_json::json!({"filter": "heat", "heat": self.heat}),
            f => serde_json::json!({"filter": f.name()}),
        }
    }
}

/// Why weights could not be computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FilterError {
    /// No non-zero eigenvalue to filter.
    #[error("no non-zero eigenvalue (all {0} modes are zero modes)")]
    NoNonZeroModes(usize),
    /// A selected index or band outside the list of energies (or times) `0..n`.
    #[error("selection {0} is outside 0..{1}")]
    BadEnergy(String, usize),
    /// A filter parameter that is not positive/finite.
    #[error("invalid filter parameter: {0}")]
    BadParameter(String),
}

/// The wave energies `e_j` and the width `sigma` for eigenvalues `l_1 <= ... <= l_max` (> 0).
pub fn wave_energies(l_first: f64, l_max: f64, p: &WaveParams) -> (Vec<f64>, f64) {
    let (a, b) = (l_first.ln(), l_max.ln());
    let e = p.n_energies.max(1);
    let sigma = p.sigma_factor * (b - a) / e as f64;
    let (lo, hi) = (a + 2.0 * sigma, b - 2.0 * sigma);
    let energies = if e == 1 {
        vec![0.5 * (lo + hi)]
    } else {
        (0..e)
            .map(|j| lo + (hi - lo) * j as f64 / (e - 1) as f64)
            .collect()
    };
    (energies, sigma)
}

/// Filter weights `w_i` for the non-zero eigenvalues `lambdas` (ascending, all > 0).
pub fn weights(lambdas: &[f64], params: &FilterParams) -> Result<Vec<f64>, FilterError> {
    let (l_first, l_max) = match (lambdas.first(), lambdas.last()) {
        (Some(&a), Some(&b)) => (a, b),
        _ => return Err(FilterError::NoNonZeroModes(0)),
    };
    Ok(match params.filter {
        FilterKind::Commute => lambdas.iter().map(|l| 1.0 / l).collect(),
        FilterKind::Biharmonic => lambdas.iter().map(|l| 1.0 / (l * l)).collect(),
        FilterKind::Heat => {
            let times = heat_times(l_first, l_max, &params.heat)?;
            lambdas
                .iter()
                .map(|l| times.iter().map(|t| (-2.0 * t * l).exp()).sum())
                .collect()
        }
        FilterKind::Wave => {
            let p = &params.wave;
            let (energies, sigma) = wave_energies(l_first, l_max, p);
            let (from, to) = p.selection.range(energies.len())?;
            if !(sigma > 0.0) {
                // l_first == l_max: a single distinct eigenvalue; every mode weighs the same.
                return Ok(vec![1.0; lambdas.len()]);
            }
            let logs: Vec<f64> = lambdas.iter().map(|l| l.ln()).collect();
            let mut w = vec![0.0; lambdas.len()];
            let mut g = vec![0.0; lambdas.len()];
            for &ej in &energies[from..=to] {
                for (gi, li) in g.iter_mut().zip(&logs) {
                    *gi = (-(ej - li).powi(2) / (2.0 * sigma * sigma)).exp();
                }
                let sum: f64 = g.iter().sum();
                if sum > 0.0 {
                    for (wi, gi) in w.iter_mut().zip(&g) {
                        *wi += gi / sum;
                    }
                }
            }
            w
        }
    })
}

/// The heat filter's diffusion times: the explicit ones or the default geometric grid
/// (shortest first), restricted to `p.subset`.
pub fn heat_times(l_first: f64, l_max: f64, p: &HeatParams) -> Result<Vec<f64>, FilterError> {
    let all = all_heat_times(l_first, l_max, p)?;
    let (from, to) = p.subset.range(all.len())?;
    Ok(all[from..=to].to_vec())
}

fn all_heat_times(l_first: f64, l_max: f64, p: &HeatParams) -> Result<Vec<f64>, FilterError> {
    if !p.times.is_empty() {
        if p.times.iter().any(|t| !(*t > 0.0 && t.is_finite())) {
            return Err(FilterError::BadParameter(
                "heat times must be positive".into(),
            ));
        }
        return Ok(p.times.clone());
    }
    let n = p.n_times.max(1);
    let (t0, t1) = (4.0 * 10f64.ln() / l_max, 4.0 * 10f64.ln() / l_first);
    if n == 1 {
        return Ok(vec![(t0 * t1).sqrt()]);
    }
    let r = (t1 / t0).ln();
    Ok((0..n)
        .map(|i| t0 * (r * i as f64 / (n - 1) as f64).exp())
        .collect())
}

/// The spectral embedding: row `p` is `psi(p)`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Embedding {
    /// Vertex count (rows).
    pub n: usize,
    /// Embedding dimension (non-zero modes kept).
    pub dim: usize,
    /// Row-major `n x dim` values.
    pub data: F64Array,
    /// The weights `w_i` of the non-zero modes, in eigenvalue order.
    pub weights: Vec<f64>,
}

impl Embedding {
    /// Row `p`.
    pub fn row(&self, p: usize) -> &[f64] {
        &self.data[p * self.dim..(p + 1) * self.dim]
    }
}

/// Builds the embedding of `basis` under `params`.
pub fn embed(basis: &Eigenbasis, params: &FilterParams) -> Result<Embedding, FilterError> {
    let z = basis.n_zero;
    let lambdas = &basis.eigenvalues[z..];
    if lambdas.is_empty() {
        return Err(FilterError::NoNonZeroModes(basis.eigenvalues.len()));
    }
    let w = weights(lambdas, params)?;
    // Modes with zero weight contribute nothing; keep them anyway so `dim` is stable.
    let n = basis.n;
    let dim = lambdas.len();
    let phi = basis.vectors();
    let scale: Vec<f64> = w.iter().map(|x| x.max(0.0).sqrt()).collect();
    let mut data = vec![0.0; n * dim];
    for (c, s) in scale.iter().enumerate() {
        let col = phi.col(z + c);
        for p in 0..n {
            data[p * dim + c] = s * col[p];
        }
    }
    Ok(Embedding {
        n,
        dim,
        data: data.into(),
        weights: w,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wave_energies_follow_the_wks_convention() {
        let (e, sigma) = wave_energies(1.0, 100f64.exp().max(1.0), &WaveParams::default());
        assert_eq!(e.len(), 100);
        let span = 100f64.exp().ln();
        assert!((sigma - 7.0 * span / 100.0).abs() < 1e-12);
        assert!((e[0] - 2.0 * sigma).abs() < 1e-12);
        assert!((e[99] - (span - 2.0 * sigma)).abs() < 1e-9);
    }

    #[test]
    fn wave_weights_of_all_energies_sum_to_the_energy_count() {
        let l: Vec<f64> = (1..50).map(|i| i as f64 * 1.3).collect();
        let wave = FilterParams {
            filter: FilterKind::Wave,
            ..Default::default()
        };
        let w = weights(&l, &wave).unwrap();
        // Each energy's normalised kernel sums to one over the modes.
        assert!((w.iter().sum::<f64>() - 100.0).abs() < 1e-9);
        assert!(w.iter().all(|x| *x > 0.0));
    }

    #[test]
    fn single_and_band_are_parts_of_all() {
        let l: Vec<f64> = (1..30).map(|i| (i * i) as f64).collect();
        let mut p = FilterParams {
            filter: FilterKind::Wave,
            ..Default::default()
        };
        let all = weights(&l, &p).unwrap();
        let mut sum = vec![0.0; l.len()];
        for index in 0..100 {
            p.wave.selection = EnergySelection::Single { index };
            let w = weights(&l, &p).unwrap();
            sum.iter_mut().zip(&w).for_each(|(s, x)| *s += x);
        }
        for (a, b) in all.iter().zip(&sum) {
            assert!((a - b).abs() < 1e-9 * a.max(1e-300));
        }
        p.wave.selection = EnergySelection::Band { from: 90, to: 100 };
        assert!(matches!(weights(&l, &p), Err(FilterError::BadEnergy(..))));
    }

    #[test]
    fn classic_filters() {
        let l = [2.0, 4.0];
        let f = |filter| FilterParams {
            filter,
            ..Default::default()
        };
        assert_eq!(
            weights(&l, &f(FilterKind::Commute)).unwrap(),
            vec![0.5, 0.25]
        );
        assert_eq!(
            weights(&l, &f(FilterKind::Biharmonic)).unwrap(),
            vec![0.25, 0.0625]
        );
        let mut h = f(FilterKind::Heat);
        h.heat.times = vec![0.5];
        let w = weights(&l, &h).unwrap();
        assert!((w[0] - (-2.0f64).exp()).abs() < 1e-15);
        let t = heat_times(2.0, 4.0, &HeatParams::default()).unwrap();
        assert_eq!(t.len(), 10);
        assert!((t[0] - 4.0 * 10f64.ln() / 4.0).abs() < 1e-12);
        assert!((t[9] - 4.0 * 10f64.ln() / 2.0).abs() < 1e-12);
    }

    /// A band of heat times sums the grid's terms of those times: the halves add up to the
    /// whole, the short half weighs high frequencies more than the long half, and a band
    /// outside the grid is refused.
    #[test]
    fn heat_subsets_are_parts_of_the_grid() {
        let l: Vec<f64> = (1..30).map(|i| (i * i) as f64).collect();
        let mut p = FilterParams {
            filter: FilterKind::Heat,
            ..Default::default()
        };
        let all = weights(&l, &p).unwrap();
        p.heat.subset = EnergySelection::Band { from: 0, to: 4 };
        let short = weights(&l, &p).unwrap();
        assert_eq!(heat_times(1.0, 841.0, &p.heat).unwrap().len(), 5);
        p.heat.subset = EnergySelection::Band { from: 5, to: 9 };
        let long = weights(&l, &p).unwrap();
        for i in 0..l.len() {
            assert!((all[i] - short[i] - long[i]).abs() < 1e-12 * all[i].max(1e-300));
        }
        let (top, bottom) = (l.len() - 1, 0);
        assert!(short[top] / short[bottom] > 1e3 * (long[top] / long[bottom]));
        p.heat.subset = EnergySelection::Single { index: 10 };
        assert!(matches!(weights(&l, &p), Err(FilterError::BadEnergy(..))));
        p.heat.times = vec![0.1, 0.2, 0.4];
        p.heat.subset = EnergySelection::Single { index: 2 };
        assert_eq!(heat_times(1.0, 841.0, &p.heat).unwrap(), vec![0.4]);
    }
}
