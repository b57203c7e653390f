//! Memory planning: what a mesh will need at its peak (the eigen stage: operators, the
//! Cholesky factor, the Lanczos basis, the eigenvectors) and the budget it is checked against,
//! so that a mesh too large for the machine is refused with a message instead of being killed
//! by the out-of-memory killer halfway through a night's batch.
//!
//! The estimate is a linear model in the vertex count, fitted conservatively to measured peaks
//! (jittered tori, k = 100; docs/robustness.md): 64 MiB of fixed cost plus, per vertex,
//! `8 * (4 m + 2 k + dim + 150)` bytes with `m = ceil(basis_factor * k)` Lanczos vectors.
//! Measured peaks were 112 MiB, 210 MiB, 472 MiB and 1.84 GiB at 5k, 20k, 51k and 205k
//! vertices; the model gives 120 MiB, 290 MiB, 650 MiB and 2.3 GiB.

use crate::eigen::EigenParams;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A memory budget: a byte count or `auto` (90 % of the memory this process may use).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Budget {
    /// 90 % of physical memory, or of the cgroup limit when there is a lower one.
    Auto,
    /// No check.
    Unlimited,
    /// This many bytes.
    Bytes(u64),
}

impl Budget {
    /// Whether this is the default, `auto`.
    pub fn is_auto(&self) -> bool {
        *self == Budget::Auto
    }

    /// The budget in bytes (`None`: unlimited, or memory size unknown).
    pub fn bytes(self) -> Option<u64> {
        match self {
            Budget::Auto => available_memory().map(|m| m / 10 * 9),
            Budget::Unlimited => None,
            Budget::Bytes(b) => Some(b),
        }
    }

    /// Parses `auto`, `unlimited`, or a size ([`parse_size`]).
    pub fn parse(s: &str) -> Result<Budget, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(Budget::Auto),
            "unlimited" | "none" => Ok(Budget::Unlimited),
            _ => parse_size(s)
                .map(Budget::Bytes)
                .map_err(|e| format!("{e} (or auto, unlimited)")),
        }
    }
}

/// Parses a positive size in bytes: a number with an optional unit, decimal (`k`, `M`, `G`,
/// `T`, with or without `B`: powers of 1000) or binary (`KiB`, `MiB`, `GiB`, `TiB`: powers
/// of 1024), case-insensitive: `512MiB`, `16GiB`, `10G`, `2e9`. The one size syntax of every
/// flag and setting.
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    // The longest prefix that is a number (`2e9` is one), then the unit.
    let (v, unit) = (1..=t.len())
        .rev()
        .filter(|&i| t.is_char_boundary(i))
        .find_map(|i| Some((t[..i].trim().parse::<f64>().ok()?, &t[i..])))
        .ok_or_else(|| format!("`{s}`: expected a size like 8GiB"))?;
    let mult = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1.0,
        "k" | "kb" => 1e3,
        "kib" => 1024.0,
        "m" | "mb" => 1e6,
        "mib" => 1024.0 * 1024.0,
        "g" | "gb" => 1e9,
        "gib" => 1024.0 * 1024.0 * 1024.0,
        "t" | "tb" => 1e12,
        "tib" => 1024f64.powi(4),
        u => return Err(format!("`{s}`: unknown unit `{u}`")),
    };
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("`{s}`: a size must be positive"));
    }
    Ok((v * mult) as u64)
}

impl fmt::Display for Budget {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Budget::Auto => f.write_str("auto"),
            Budget::Unlimited => f.write_str("unlimited"),
            Budget::Bytes(b) => f.write_str(&human(*b)),
        }
    }
}

impl Serialize for Budget {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Budget::Bytes(b) => s.serialize_str(&format!("{b}B")),
            other => s.serialize_str(&other.to_string()),
        }
    }
}

impl<'de> Deserialize<'de> for Budget {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        Budget::parse(&s).map_err(serde::de::Error::custom)
    }
}

/// `1.5 GiB`-style rendering.
pub fn human(b: u64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = b as f64;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 {
        format!("{b} B")
    } else {
        format!("{v:.1} {}", units[u])
    }
}

/// Estimated peak bytes of computing the eigenpairs (and everything after) of a mesh with
/// `n` vertices, for an embedding of `dim` columns.
pub fn eigen_peak(n: usize, eigen: &EigenParams, dim: usize) -> u64 {
    let k = eigen.k.min(n) as f64;
    let m = (eigen.basis_factor * k).ceil() + eigen.block as f64;
    let per_vertex = 8.0 * (4.0 * m + 2.0 * k + dim as f64 + 150.0);
    (64.0 * 1024.0 * 1024.0 + per_vertex * n as f64) as u64
}

/// The memory this process may use: the lower of physical memory and a cgroup limit.
pub fn available_memory() -> Option<u64> {
    let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        s.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
            .map(|kb| kb * 1024)
    });
    let cgroup = [
        "/sys/fs/cgroup/memory.max",
        "/sys/fs/cgroup/memory/memory.limit_in_bytes",
    ]
    .iter()
    .filter_map(|p| std::fs::read_to_string(p).ok())
    .filter_map(|s| s.trim().parse::<u64>().ok())
    .min();
    match (total, cgroup) {
        (Some(t), Some(c)) => Some(t.min(c)),
        (t, c) => t.or(c),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One syntax for every size: decimal units are powers of 1000, binary ones of 1024.
    #[test]
    fn sizes_parse_one_way() {
        assert_eq!(parse_size("10GiB"), Ok(10 << 30));
        assert_eq!(parse_size("10G"), Ok(10_000_000_000));
        assert_eq!(parse_size("10gb"), Ok(10_000_000_000));
        assert_eq!(parse_size("512 MiB"), Ok(512 << 20));
        assert_eq!(parse_size("2e9"), Ok(2_000_000_000));
        assert!(parse_size("10 parsecs").is_err());
        assert!(parse_size("-1G").is_err());
        assert_eq!(Budget::parse("10GiB"), Ok(Budget::Bytes(10 << 30)));
    }

    #[test]
    fn budgets_parse_and_print() {
        assert_eq!(Budget::parse("auto"), Ok(Budget::Auto));
        assert_eq!(Budget::parse("unlimited"), Ok(Budget::Unlimited));
        assert_eq!(Budget::parse("512MiB"), Ok(Budget::Bytes(512 << 20)));
        assert_eq!(Budget::parse("2 GB"), Ok(Budget::Bytes(2_000_000_000)));
        assert_eq!(Budget::parse("1.5GiB"), Ok(Budget::Bytes(3 << 29)));
        assert_eq!(Budget::parse("4096"), Ok(Budget::Bytes(4096)));
        assert!(Budget::parse("-1G").is_err());
        assert!(Budget::parse("12 parsecs").is_err());
        assert!(Budget::parse("lots").is_err());
        assert_eq!(human(3 << 29), "1.5 GiB");
        let b = Budget::Bytes(123456);
        let s = serde_json::to_string(&b).unwrap();
        assert_eq!(serde_json::from_str::<Budget>(&s).unwrap(), b);
    }

    #[test]
    fn the_estimate_covers_the_measured_peaks() {
        // Peak RSS of `wdd curve --sampled` on tori (2-core Xeon, k = 100), in MiB.
        let measured = [
            (5_000, 110.0),
            (20_000, 210.0),
            (51_200, 472.0),
            (204_800, 1887.0),
        ];
        let p = EigenParams::default();
        for (n, mib) in measured {
            let est = eigen_peak(n, &p, 100) as f64 / (1024.0 * 1024.0);
            assert!(est >= mib && est <= 1.6 * mib, "{n}: {est} vs {mib}");
        }
    }

    #[test]
    fn this_machine_reports_its_memory() {
        if cfg!(target_os = "linux") {
            assert!(available_memory().unwrap() > 1 << 26);
        }
    }
}
