//! Shards of a collection: which process of `N` handles which mesh, and which rows of a
//! distance matrix.
//!
//! A mesh belongs to shard `h(name) mod N`, where `h` is the first eight bytes of the BLAKE3
//! hash of its name (the manifest path, or the path relative to the input folder). The
//! assignment depends on nothing but the name and `N`: appending meshes to a collection, or
//! listing it in another order, moves none, and a retried shard gets exactly the same meshes.
//! Matrix rows are split into `N` contiguous blocks holding equal shares of the upper
//! triangle's pairs.

use std::ops::Range;

/// Shard `index` of `count` (0-based).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard, `0..count`.
    pub index: u32,
    /// Number of shards.
    pub count: u32,
}

/// A shard that could not be determined.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// Not `I/N` with `I < N`.
    #[error("{0:?} is not a shard: expected I/N with 0 <= I < N, e.g. 3/8")]
    Syntax(String),
    /// A scheduler variable that does not hold a valid index.
    #[error("{var}={value:?}: {why}")]
    Env {
        /// Variable.
        var: &'static str,
        /// Its value.
        value: String,
        /// What is wrong.
        why: String,
    },
}

impl Default for Shard {
    fn default() -> Self {
        Shard { index: 0, count: 1 }
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = ShardError;
    fn from_str(s: &str) -> Result<Self, ShardError> {
        let bad = || ShardError::Syntax(s.to_string());
        let (i, n) = s.trim().split_once('/').ok_or_else(bad)?;
        let index: u32 = i.trim().parse().map_err(|_| bad())?;
        let count: u32 = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// The shard a name belongs to among `count`.
pub fn shard_of(name: &str, count: u32) -> u32 {
    let h = blake3::hash(name.as_bytes());
    let first = u64::from_le_bytes(h.as_bytes()[..8].try_into().expect("8 bytes"));
    (first % u64::from(count.max(1))) as u32
}

impl Shard {
    /// Whether the mesh named `name` is this shard's.
    pub fn owns(&self, name: &str) -> bool {
        shard_of(name, self.count) == self.index
    }

    /// This shard's rows when every row costs about the same (the searches of a k-NN graph):
    /// contiguous, as equal in number as `n` allows.
    pub fn even_rows(&self, n: usize) -> Range<usize> {
        let (i, c) = (self.index as u128, self.count as u128);
        let at = |p: u128| (n as u128 * p / c) as usize;
        at(i)..at(i + 1)
    }

    /// This shard's rows of an `n x n` symmetric matrix of which each row `i` computes the
    /// pairs `(i, j > i)`: contiguous, with as equal a share of the `n(n-1)/2` pairs as rows
    /// allow.
    pub fn rows(&self, n: usize) -> Range<usize> {
        let total = n * n.saturating_sub(1) / 2;
        // First row whose preceding pairs reach `t`: rows before `r` hold `r(2n-r-1)/2`.
        let start = |part: u64| -> usize {
            let t = (total as u128 * part as u128 / self.count as u128) as usize;
            let (mut lo, mut hi) = (0usize, n);
            while lo < hi {
                let mid = (lo + hi) / 2;
                if mid * (2 * n - mid - 1) / 2 >= t {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            lo
        };
        let a = if self.index == 0 {
            0
        } else {
            start(self.index as u64)
        };
        let b = if self.index + 1 == self.count {
            n
        } else {
            start(self.index as u64 + 1)
        };
        a..b.max(a)
    }

    /// The shard the scheduler gave this process, if any.
    ///
    /// SLURM job arrays: with `count` given (`--shards N`), the shard is
    /// `SLURM_ARRAY_TASK_ID` itself (so `sbatch --array=5` reruns shard 5 of `N`); without
    /// it, the task's position in the array (`SLURM_ARRAY_TASK_MIN`, `SLURM_ARRAY_TASK_STEP`)
    /// of `SLURM_ARRAY_TASK_COUNT`. Kubernetes Indexed Jobs: `JOB_COMPLETION_INDEX`, with
    /// `count` given (a pod does not see its Job's completion count).
    pub fn from_env(
        env: impl Fn(&str) -> Option<String>,
        count: Option<u32>,
    ) -> Result<Option<Shard>, ShardError> {
        let num = |var: &'static str| -> Result<Option<u64>, ShardError> {
            match env(var) {
                None => Ok(None),
                Some(v) => v.trim().parse().map(Some).map_err(|_| ShardError::Env {
                    var,
                    value: v.clone(),
                    why: "not a non-negative integer".into(),
                }),
            }
        };
        let invalid = |var: &'static str, value: u64, why: String| ShardError::Env {
            var,
            value: value.to_string(),
            why,
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            if let Some(n) = count {
                if id >= u64::from(n) {
                    return Err(invalid(
                        "SLURM_ARRAY_TASK_ID",
                        id,
                        format!(
                            "not a shard of {n}: submit the array as --array=0-{}",
                            n - 1
                        ),
                    ));
                }
                return Ok(Some(Shard {
                    index: id as u32,
                    count: n,
                }));
            }
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let Some(n) = num("SLURM_ARRAY_TASK_COUNT")? else {
                return Err(invalid(
                    "SLURM_ARRAY_TASK_ID",
                    id,
                    "SLURM_ARRAY_TASK_COUNT is not set; give --shards N".into(),
                ));
            };
            if id < min || (id - min) % step != 0 || (id - min) / step >= n {
                return Err(invalid(
                    "SLURM_ARRAY_TASK_ID",
                    id,
                    format!("not one of {n} tasks from {min} in steps of {step}"),
                ));
            }
            let n = u32::try_from(n)
                .map_err(|_| invalid("SLURM_ARRAY_TASK_COUNT", n, "too many tasks".into()))?;
            return Ok(Some(Shard {
                index: ((id - min) / step) as u32,
                count: n,
            }));
        }
        if let Some(i) = num("JOB_COMPLETION_INDEX")? {
            let Some(n) = count else {
                return Err(invalid(
                    "JOB_COMPLETION_INDEX",
                    i,
                    "give the job's completions as --shards N (or WDD_SHARDS)".into(),
                ));
            };
            if i >= u64::from(n) {
                return Err(invalid(
                    "JOB_COMPLETION_INDEX",
                    i,
                    format!("not below the {n} shards given"),
                ));
            }
            return Ok(Some(Shard {
                index: i as u32,
                count: n,
            }));
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn parses_and_prints() {
        assert_eq!("3/8".parse(), Ok(Shard { index: 3, count: 8 }));
        assert_eq!("0/1".parse::<Shard>().unwrap().to_string(), "0/1");
        for bad in ["", "3", "8/8", "1/0", "-1/4", "a/b", "1/2/3"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }

    #[test]
    fn schedulers_variables() {
        let s = |vars: &[(&str, &str)], n| Shard::from_env(env(vars), n);
        assert_eq!(s(&[], None), Ok(None));
        assert_eq!(s(&[], Some(4)), Ok(None));
        assert_eq!(
            s(&[("JOB_COMPLETION_INDEX", "2")], Some(4)),
            Ok(Some(Shard { index: 2, count: 4 }))
        );
        assert!(s(&[("JOB_COMPLETION_INDEX", "2")], None).is_err());
        assert!(s(&[("JOB_COMPLETION_INDEX", "4")], Some(4)).is_err());
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "5"),
        ];
        assert_eq!(s(&slurm, None), Ok(Some(Shard { index: 3, count: 5 })));
        let plain = [
            ("SLURM_ARRAY_TASK_ID", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        assert_eq!(s(&plain, None), Ok(Some(Shard { index: 0, count: 3 })));
        assert!(s(&[("SLURM_ARRAY_TASK_ID", "x")], Some(2)).is_err());
        assert!(s(&[("SLURM_ARRAY_TASK_ID", "3")], None).is_err());
        // A rerun of one task (`sbatch --array=5`) with the run's shard count keeps its shard.
        let rerun = [
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "1"),
        ];
        assert_eq!(s(&rerun, Some(8)), Ok(Some(Shard { index: 5, count: 8 })));
        assert!(s(&rerun, Some(4)).is_err());
        let off = [
            ("SLURM_ARRAY_TASK_ID", "8"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        assert!(s(&off, None).is_err());
    }

    proptest! {
        #[test]
        fn every_mesh_in_exactly_one_shard_and_appending_moves_none(
            names in proptest::collection::vec("[a-z/]{1,12}\\.(off|obj)", 1..200),
            extra in proptest::collection::vec("[a-z/]{1,12}\\.ply", 0..50),
            count in 1u32..17,
        ) {
            let before: Vec<u32> = names.iter().map(|m| shard_of(m, count)).collect();
            for (m, &s) in names.iter().zip(&before) {
                let owners: Vec<u32> = (0..count)
                    .filter(|&i| Shard { index: i, count }.owns(m))
                    .collect();
                prop_assert_eq!(owners, vec![s]);
            }
            let grown: Vec<&String> = names.iter().chain(&extra).collect();
            for (m, &s) in grown.iter().zip(&before) {
                prop_assert_eq!(shard_of(m, count), s);
            }
        }

        #[test]
        fn even_rows_cover_every_row_once_in_equal_parts(n in 0usize..5000, count in 1u32..40) {
            let mut next = 0;
            for index in 0..count {
                let r = Shard { index, count }.even_rows(n);
                prop_assert_eq!(r.start, next);
                prop_assert!(r.len().abs_diff(n / count as usize) <= 1);
                next = r.end;
            }
            prop_assert_eq!(next, n);
        }

        #[test]
        fn row_blocks_cover_the_matrix_once_and_balance_pairs(n in 0usize..400, count in 1u32..12) {
            let mut next = 0;
            let pairs = |r: &Range<usize>| r.clone().map(|i| n - 1 - i).sum::<usize>();
            let total = n * n.saturating_sub(1) / 2;
            for index in 0..count {
                let r = Shard { index, count }.rows(n);
                prop_assert_eq!(r.start, next);
                next = r.end;
                // No block holds more than its share plus one row's pairs.
                prop_assert!(pairs(&r) <= total / count as usize + n);
            }
            prop_assert_eq!(next, n);
        }
    }

    #[test]
    fn assignment_spreads_names_evenly() {
        let count = 8;
        let mut per = vec![0usize; count as usize];
        for i in 0..8000 {
            per[shard_of(&format!("tosca/cat{i}.off"), count) as usize] += 1;
        }
        // 1000 expected per shard; binomial sd ~30.
        assert!(per.iter().all(|&c| (850..1150).contains(&c)), "{per:?}");
    }
}
