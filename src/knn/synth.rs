//! Many realistic curves from a few real ones, for measuring nearest-curve search where it
//! matters (a million curves): `wdd synth-curves`, and `cargo bench --bench knn`.
//!
//! Curve `i` takes class `i mod C` (classes in name order) and two of that class's curves `a`,
//! `b` at random; its F values are the mixture `(1 - t) F_a + t F_b` (`t` uniform in
//! `[0, 0.5]`) whose increments are multiplied by `exp(0.1 z)` (`z` standard normal) and
//! renormalised, so it is again a CDF; its x values are `a`'s. Deterministic in the seed.

use crate::curve::Columns;
use std::collections::BTreeMap;

/// A generated curve.
#[derive(Clone, Debug, PartialEq)]
pub struct Synthetic {
    /// Its class (its base curves').
    pub class: String,
    /// The base curve whose x values it has.
    pub base: usize,
    /// x values.
    pub x: Vec<f64>,
    /// F values.
    pub f: Vec<f64>,
}

/// A 64-bit linear congruential generator (Knuth's constants): fast, and the same everywhere.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Box–Muller.
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// `n` curves made from `base` (class and columns of each; one length), as an iterator.
///
/// # Panics
/// If `base` is empty or its curves differ in length.
pub fn generate<'a>(
    base: &'a [(&'a str, Columns<'a>)],
    n: usize,
    seed: u64,
) -> impl Iterator<Item = Synthetic> + 'a {
    assert!(!base.is_empty(), "no base curves");
    let m = base[0].1 .0.len();
    assert!(
        base.iter().all(|b| b.1 .0.len() == m && b.1 .1.len() == m),
        "base curves of one length"
    );
    let mut by_class: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, b) in base.iter().enumerate() {
        by_class.entry(b.0).or_default().push(i);
    }
    let classes: Vec<Vec<usize>> = by_class.into_values().collect();
    let mut rng = Rng(seed);
    (0..n).map(move |i| {
        let members = &classes[i % classes.len()];
        let mut pick = || members[(rng.uniform() * members.len() as f64) as usize % members.len()];
        let (ia, ib) = (pick(), pick());
        let (a, b) = (base[ia].1, base[ib].1);
        let t = 0.5 * rng.uniform();
        let mut f = Vec::with_capacity(m);
        let (mut acc, mut prev) = (0.0, 0.0);
        for (p, q) in a.1.iter().zip(b.1) {
            let v = (1.0 - t) * p + t * q;
            acc += (v - prev).max(0.0) * (0.1 * rng.normal()).exp();
            prev = v;
            f.push(acc);
        }
        let total = acc.max(1e-300);
        for v in &mut f {
            *v /= total;
        }
        Synthetic {
            class: base[ia].0.to_string(),
            base: ia,
            x: a.0.to_vec(),
            f,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdfs_of_the_base_classes_and_deterministic() {
        let x: Vec<f64> = (0..20).map(|i| i as f64 / 19.0).collect();
        let f1: Vec<f64> = x.iter().map(|t| t * t).collect();
        let f2: Vec<f64> = x.iter().map(|t| t.sqrt()).collect();
        let f3: Vec<f64> = x.clone();
        let base = [
            ("b", (&x[..], &f1[..])),
            ("a", (&x[..], &f2[..])),
            ("b", (&x[..], &f3[..])),
        ];
        let one: Vec<Synthetic> = generate(&base, 50, 7).collect();
        assert_eq!(one, generate(&base, 50, 7).collect::<Vec<_>>());
        assert_ne!(one, generate(&base, 50, 8).collect::<Vec<_>>());
        for (i, s) in one.iter().enumerate() {
            // Classes in name order, round robin; the class is the base curve's.
            assert_eq!(s.class, if i % 2 == 0 { "a" } else { "b" });
            assert_eq!(base[s.base].0, s.class);
            assert!(s.f.windows(2).all(|w| w[0] <= w[1]), "monotone");
            assert!((s.f[19] - 1.0).abs() < 1e-12 && s.f[0] >= 0.0);
        }
    }
}
