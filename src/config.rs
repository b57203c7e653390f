//! `pipeline.toml` and the stages' parameter structs: one [`Config`] holds every parameter,
//! each section is the `Default`-carrying parameter struct of one stage, unknown keys are
//! errors, and [`Config::validate`] rejects out-of-range values naming the key.

use crate::curve::{Axis, DistanceKind, GroundMetric};
use crate::eigen::EigenParams;
use crate::embed::{EnergySelection, FilterKind, FilterParams};
use crate::histogram::{HistogramParams, PairMode};
use crate::operators::OperatorParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Gives an option enum its words: `ALL` (in the order listed), `name()` (its word in
/// `pipeline.toml`, on the command line, in files and in Python) and the one `FromStr` that
/// every front end parses it with (clap calls it; an unknown word lists the valid ones).
macro_rules! named_enum {
    ($t:ident, $what:literal, { $($v:ident => $n:literal),+ $(,)? }) => {
        impl $t {
            /// Every value.
            pub const ALL: [$t; [$($n),+].len()] = [$($t::$v),+];
            /// Its word in `pipeline.toml`, on the command line and in files.
            pub fn name(self) -> &'static str {
                match self {
                    $($t::$v => $n),+
                }
            }
        }
        impl std::str::FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                $t::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| {
                    format!(concat!("unknown ", $what, " {:?} ({})"), s, [$($n),+].join(", "))
                })
            }
        }
    };
}
pub(crate) use named_enum;

/// Parameters of the curve stage and of curve comparison.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CurveParams {
    /// The curve's x-axis.
    pub axis: Axis,
    /// Default distance between curves.
    pub distance: DistanceKind,
    /// Ground metric of Fréchet and Hausdorff.
    pub ground: GroundMetric,
}

/// Parameters of the collection runner (they change no artifact, so no cache key).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineParams {
    /// Cache: a folder, or an object-store URL (`s3://bucket/prefix`, `gs://`, `az://`,
    /// `file://`).
    pub cache: String,
    /// Where entries fetched from an object-store cache are kept and memory-mapped.
    /// (Left out of serialisations at its default, so parameter hashes of earlier versions
    /// hold.)
    #[serde(skip_serializing_if = "is_default_local_cache")]
    pub local_cache: String,
    /// Worker threads of the compute pool (0 = one per core).
    pub threads: usize,
    /// Capacity of each bounded channel between stages (meshes in flight per edge).
    pub channel_capacity: usize,
    /// Memory a mesh may need (`auto`: 90 % of physical or cgroup memory; `unlimited`; or a
    /// size such as `8GiB`). A mesh whose estimated peak is larger is refused, not started.
    /// (Left out of serialisations when `auto`, so parameter hashes of earlier versions hold.)
    #[serde(skip_serializing_if = "crate::budget::Budget::is_auto")]
    pub memory_budget: crate::budget::Budget,
    /// Treat degenerate-input warnings ([`crate::degenerate`]) as failures. (Left out of
    /// serialisations when off.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub strict: bool,
}

impl Default for PipelineParams {
    fn default() -> Self {
        PipelineParams {
            cache: "cache".into(),
            local_cache: "cache".into(),
            threads: 0,
            channel_capacity: 2,
            memory_budget: crate::budget::Budget::Auto,
            strict: false,
        }
    }
}

fn is_default_local_cache(s: &str) -> bool {
    s == "cache"
}

/// Every parameter of the pipeline (the sections of `pipeline.toml`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Stage 2.
    pub operators: OperatorParams,
    /// Stage 3.
    pub eigen: EigenParams,
    /// Stage 4.
    pub embedding: FilterParams,
    /// Stage 5.
    pub histogram: HistogramParams,
    /// Stage 6.
    pub curve: CurveParams,
    /// The collection runner.
    pub pipeline: PipelineParams,
    /// Who may be trusted in the cache. (Left out of serialisations at its default, so
    /// parameter hashes of earlier versions hold; never part of a parameter hash.)
    #[serde(skip_serializing_if = "CacheParams::is_default")]
    pub cache: CacheParams,
    /// What a collection is compared by. (Left out of serialisations at its default, so
    /// parameter hashes of earlier versions hold; never part of a parameter hash: it changes
    /// no curve.)
    #[serde(skip_serializing_if = "CollectionParams::is_default")]
    pub collection: CollectionParams,
}

/// What a collection is compared by: `[collection]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollectionParams {
    /// `"curve"` (each mesh's curve, by `curve.distance`) or a combination of parts
    /// ([`crate::combine::Combination`], e.g. `"heatw+wavew+dna"`, the default the
    /// selection protocol picks). With a combination, `wdd ingest` records also carry the
    /// parts (the curves it weighs other than the record's own, ShapeDNA, D2, the heat
    /// signatures) and `wdd matrix` combines them.
    pub descriptor: String,
}

impl Default for CollectionParams {
    fn default() -> Self {
        CollectionParams {
            descriptor: crate::combine::Combination::PICKED.to_string(),
        }
    }
}

impl CollectionParams {
    fn is_default(&self) -> bool {
        *self == CollectionParams::default()
    }

    /// The combination, or `None` for `"curve"`.
    pub fn combination(&self) -> Option<crate::combine::Combination> {
        crate::combine::Combination::parse(&self.descriptor).ok()
    }
}

/// The cache's trust settings: `[cache]`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CacheParams {
    /// A file holding the cache secret (empty: none). With one, entries are written with a
    /// MAC and only entries with this secret's MAC are read ([`crate::cache::secret`]).
    /// `$WDD_CACHE_SECRET_FILE` overrides it. The secret itself is never a parameter.
    pub secret_file: String,
}

impl CacheParams {
    fn is_default(&self) -> bool {
        *self == CacheParams::default()
    }

    /// The secret file configured, if any.
    pub fn secret_file(&self) -> Option<&std::path::Path> {
        (!self.secret_file.is_empty()).then(|| self.secret_file.as_ref())
    }

    /// The secret of `$WDD_CACHE_SECRET_FILE`, else of `secret_file`, else none.
    pub fn secret(&self) -> Result<Option<crate::cache::Secret>, crate::cache::SecretError> {
        crate::cache::Secret::resolve(self.secret_file())
    }
}

/// A bad configuration: the key and what is wrong with it.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown key or a wrongly typed value.
    #[error("{path}: {msg}")]
    Parse {
        /// The file.
        path: String,
        /// The TOML parser's message (it names the key).
        msg: String,
    },
    /// A parameter set by name ([`Config::set`]) that does not exist, is ambiguous, or has a
    /// value of the wrong type.
    #[error("parameter `{name}`: {msg}")]
    Param {
        /// The name as given.
        name: String,
        /// What is wrong.
        msg: String,
    },
    /// A value out of its range.
    #[error("invalid value for `{key}`: {msg}")]
    Range {
        /// Dotted key.
        key: &'static str,
        /// What is wrong.
        msg: String,
    },
}

fn range(key: &'static str, ok: bool, msg: impl Into<String>) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::Range {
            key,
            msg: msg.into(),
        })
    }
}

impl Config {
    /// Reads and validates a TOML file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Parses and validates TOML text (`origin` names it in errors).
    pub fn from_toml(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            msg: e.to_string(),
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// Checks every value's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let d = &self.collection.descriptor;
        if d != "curve" {
            if let Err(e) = crate::combine::Combination::parse(d) {
                return Err(ConfigError::Range {
                    key: "collection.descriptor",
                    msg: format!("{d:?}: {e} (or \"curve\")"),
                });
            }
        }
        let o = &self.operators;
        range(
            "operators.degenerate_rel_area",
            o.degenerate_rel_area >= 0.0 && o.degenerate_rel_area < 1.0,
            "must be in [0, 1)",
        )?;
        range(
            "operators.mollify_factor",
            o.mollify_factor > 0.0 && o.mollify_factor <= 0.1,
            "must be in (0, 0.1]",
        )?;
        range(
            "operators.neighbours",
            (3..=256).contains(&o.neighbours),
            "must be in 3..=256",
        )?;
        let e = &self.eigen;
        range("eigen.k", e.k >= 2, "must be at least 2")?;
        range(
            "eigen.block",
            (1..=64).contains(&e.block),
            "must be in 1..=64",
        )?;
        range(
            "eigen.basis_factor",
            e.basis_factor >= 1.5 && e.basis_factor <= 10.0,
            "must be in [1.5, 10]",
        )?;
        range(
            "eigen.tol",
            e.tol > 0.0 && e.tol < 1e-4,
            "must be in (0, 1e-4)",
        )?;
        range(
            "eigen.shift",
            e.shift > 0.0 && e.shift.is_finite(),
            "must be positive",
        )?;
        range(
            "eigen.max_residual",
            e.max_residual > 0.0,
            "must be positive",
        )?;
        let f = &self.embedding;
        range(
            "embedding.wave.n_energies",
            f.wave.n_energies >= 1,
            "must be at least 1",
        )?;
        range(
            "embedding.wave.sigma_factor",
            f.wave.sigma_factor > 0.0 && f.wave.sigma_factor.is_finite(),
            "must be positive",
        )?;
        match f.wave.selection {
            EnergySelection::All => {}
            EnergySelection::Single { index } => range(
                "embedding.wave.selection.index",
                index < f.wave.n_energies,
                format!("must be below n_energies = {}", f.wave.n_energies),
            )?,
            EnergySelection::Band { from, to } => range(
                "embedding.wave.selection",
                from <= to && to < f.wave.n_energies,
                format!("band {from}..={to} must lie in 0..{}", f.wave.n_energies),
            )?,
        }
        range(
            "embedding.heat.times",
            f.heat.times.iter().all(|t| *t > 0.0 && t.is_finite()),
            "times must be positive",
        )?;
        range(
            "embedding.heat.n_times",
            f.heat.n_times >= 1,
            "must be at least 1",
        )?;
        let n_times = if f.heat.times.is_empty() {
            f.heat.n_times
        } else {
            f.heat.times.len()
        };
        range(
            "embedding.heat.subset",
            f.heat.subset.range(n_times).is_ok(),
            format!("must lie in 0..{n_times} (the times listed or n_times)"),
        )?;
        let h = &self.histogram;
        range(
            "histogram.bins",
            (1..=crate::histogram::MAX_BINS).contains(&h.bins),
            "must be in 1..=100000",
        )?;
        range(
            "histogram.tile",
            (16..=8192).contains(&h.tile),
            "must be in 16..=8192",
        )?;
        if let Err(e) = h.kernel.resolve() {
            range("histogram.kernel", false, e.to_string())?;
        }
        if let PairMode::Sampled { eps, alpha, .. } = h.pairs {
            range(
                "histogram.pairs.eps",
                eps > 0.0 && eps < 1.0,
                "must be in (0, 1)",
            )?;
            range(
                "histogram.pairs.alpha",
                alpha > 0.0 && alpha < 1.0,
                "must be in (0, 1)",
            )?;
        }
        let p = &self.pipeline;
        range(
            "pipeline.cache",
            !p.cache.is_empty(),
            "must name a folder or a URL",
        )?;
        range(
            "pipeline.local_cache",
            !p.local_cache.is_empty(),
            "must name a folder",
        )?;
        range(
            "pipeline.threads",
            p.threads <= 1024,
            "must be at most 1024",
        )?;
        range(
            "pipeline.channel_capacity",
            (1..=1024).contains(&p.channel_capacity),
            "must be in 1..=1024",
        )?;
        let g = &self.curve.ground;
        range(
            "curve.ground",
            g.wx >= 0.0 && g.wf >= 0.0 && (g.wx + g.wf) > 0.0,
            "weights must be non-negative and not both zero",
        )?;
        Ok(())
    }

    /// Applies a named preset: `paper` is the paper's exact setting (wave filter over all
    /// energies, z-scored x-axis, discrete Fréchet with an unweighted ground metric).
    pub fn apply_preset(&mut self, name: &str) -> Result<(), ConfigError> {
        match name {
            "paper" => {
                self.collection.descriptor = "curve".into();
                self.embedding.filter = FilterKind::Wave;
                self.embedding.wave.selection = EnergySelection::All;
                self.curve.axis = Axis::Zscore;
                self.curve.distance = DistanceKind::Frechet;
                self.curve.ground = GroundMetric::default();
                Ok(())
            }
            "default" => {
                self.embedding = FilterParams::default();
                self.curve = CurveParams::default();
                self.collection = CollectionParams::default();
                Ok(())
            }
            _ => Err(ConfigError::Range {
                key: "preset",
                msg: format!("unknown preset {name:?} (paper, default)"),
            }),
        }
    }

    /// Every parameter's dotted path (`eigen.k`, `histogram.pairs`, ...), sorted. A
    /// table that is one value (`histogram.pairs`, `embedding.wave.selection`, tagged by
    /// `mode`/`kind`) is one parameter.
    pub fn parameter_paths() -> Vec<String> {
        // Every field set away from its default, so that none is skipped when serialised.
        let mut c = Config::default();
        c.pipeline.local_cache = "-".into();
        c.pipeline.memory_budget = crate::budget::Budget::Unlimited;
        c.pipeline.strict = true;
        c.histogram.precision = crate::histogram::Precision::F32;
        c.histogram.kernel = crate::histogram::KernelChoice::Portable;
        c.histogram.weights = crate::histogram::PairWeights::Area;
        c.cache.secret_file = "-".into();
        c.operators.laplacian = crate::operators::LaplacianKind::Robust;
        c.operators.mollify_factor = 1e-6;
        c.operators.neighbours = 12;
        c.embedding.heat.subset = EnergySelection::Band { from: 0, to: 4 };
        c.collection.descriptor = "curve".into();
        fn walk(v: &serde_json::Value, prefix: &str, out: &mut Vec<String>) {
            for (k, v) in v.as_object().expect("a table") {
                let path = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                match v.as_object() {
                    Some(t) if !t.contains_key("mode") && !t.contains_key("kind") => {
                        walk(v, &path, out)
                    }
                    _ => out.push(path),
                }
            }
        }
        let mut out = Vec::new();
        walk(&serde_json::to_value(&c).expect("config"), "", &mut out);
        out
    }

    /// Sets one parameter by its dotted path or, when that is unique, by its last part
    /// (`k` for `eigen.k`, `pairs` for `histogram.pairs`), as the Python keywords do; a value
    /// of the wrong type or out of range is an error naming the parameter.
    pub fn set(&mut self, name: &str, value: serde_json::Value) -> Result<(), ConfigError> {
        self.set_all([(name.to_string(), value)])
    }

    /// One parameter set by name and type-checked, ranges not yet checked.
    fn assign(&mut self, name: &str, value: serde_json::Value) -> Result<(), ConfigError> {
        let err = |msg: String| ConfigError::Param {
            name: name.to_string(),
            msg,
        };
        let paths = Self::parameter_paths();
        let hits: Vec<&String> = paths
            .iter()
            .filter(|p| *p == name || p.rsplit('.').next() == Some(name))
            .collect();
        let path = match hits.as_slice() {
            [p] => (*p).clone(),
            [] => return Err(err("no such parameter (see pipeline.toml)".into())),
            many => {
                let names: Vec<&str> = many.iter().map(|p| p.as_str()).collect();
                return Err(err(format!("ambiguous: one of {}", names.join(", "))));
            }
        };
        let mut tree = serde_json::to_value(&*self).expect("config");
        let mut at = &mut tree;
        let parts: Vec<&str> = path.split('.').collect();
        for part in &parts[..parts.len() - 1] {
            at = at
                .as_object_mut()
                .expect("a table")
                .entry(part.to_string())
                .or_insert_with(|| serde_json::json!({}));
        }
        at.as_object_mut()
            .expect("a table")
            .insert(parts[parts.len() - 1].to_string(), value);
        *self = serde_json::from_value(tree).map_err(|e| err(e.to_string()))?;
        Ok(())
    }

    /// [`Config::set`] for several parameters at once, checked together when all are set (so
    /// that `weights = "area"` and sampled `pairs` may come in either order); on an error
    /// nothing is changed.
    pub fn set_all(
        &mut self,
        values: impl IntoIterator<Item = (String, serde_json::Value)>,
    ) -> Result<(), ConfigError> {
        let mut next = self.clone();
        for (name, value) in values {
            next.assign(&name, value)?;
        }
        next.validate()?;
        *self = next;
        Ok(())
    }

    /// The parameters a curve depends on: these, with every section that changes no curve
    /// (`pipeline`, `cache`, `collection`, the histogram build) at its default.
    pub fn curve_params(&self) -> Config {
        let mut c = self.clone();
        c.pipeline = PipelineParams::default();
        c.cache = CacheParams::default();
        c.collection = CollectionParams::default();
        // Which build ran changes no result.
        c.histogram.kernel = crate::histogram::KernelChoice::Auto;
        c
    }

    /// Hash of every parameter that affects results (all but `pipeline`), for records.
    pub fn params_hash(&self) -> String {
        let c = self.curve_params();
        let json = serde_json::to_vec(&serde_json::to_value(&c).expect("config")).expect("json");
        blake3::hash(&json).to_hex()[..16].to_string()
    }

    /// The name of the filter in use.
    pub fn filter(&self) -> FilterKind {
        self.embedding.filter
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Parameters set by name land where the file would put them; wrong names, ambiguous
    /// names, wrong types and out-of-range values are refused naming the parameter.
    #[test]
    fn parameters_set_by_name() {
        let paths = Config::parameter_paths();
        for p in [
            "eigen.k",
            "histogram.pairs",
            "embedding.wave.selection",
            "curve.ground.wx",
        ] {
            assert!(paths.iter().any(|q| q == p), "{p} missing from {paths:?}");
        }
        let last: Vec<&str> = paths
            .iter()
            .map(|p| p.rsplit('.').next().unwrap())
            .collect();
        let mut c = Config::default();
        c.set("k", 20.into()).unwrap();
        c.set("curve.axis", "zscore".into()).unwrap();
        c.set("mass", "voronoi".into()).unwrap();
        c.set("precision", "f32".into()).unwrap();
        c.set("strict", true.into()).unwrap();
        c.set("memory_budget", "8GiB".into()).unwrap();
        c.set(
            "pairs",
            serde_json::json!({"mode": "sampled", "eps": 1e-2, "alpha": 1e-3, "seed": 1}),
        )
        .unwrap();
        let mut want = Config::default();
        want.eigen.k = 20;
        want.curve.axis = Axis::Zscore;
        want.operators.mass = crate::operators::MassKind::Voronoi;
        want.histogram.precision = crate::histogram::Precision::F32;
        want.pipeline.strict = true;
        want.pipeline.memory_budget = crate::budget::Budget::parse("8GiB").unwrap();
        want.histogram.pairs = PairMode::Sampled {
            eps: 1e-2,
            alpha: 1e-3,
            seed: 1,
            range: Default::default(),
        };
        assert_eq!(c, want);
        let e = |name: &str, v: serde_json::Value| {
            Config::default().set(name, v).unwrap_err().to_string()
        };
        assert!(e("kk", 1.into()).contains("`kk`: no such parameter"));
        assert!(e("k", "many".into()).contains("`k`"));
        assert!(e("axis", "sideways".into()).contains("`axis`"));
        assert!(e("k", 0.into()).contains("eigen.k"));
        // Area weights go with exact and with sampled pairs.
        let sampled = serde_json::json!({"mode": "sampled", "eps": 1e-2, "alpha": 1e-3, "seed": 1});
        for pairs in [serde_json::json!({"mode": "exact"}), sampled] {
            let mut c = Config::default();
            c.set_all([
                ("weights".to_string(), "area".into()),
                ("pairs".to_string(), pairs),
            ])
            .unwrap();
            assert_eq!(c.histogram.weights, crate::histogram::PairWeights::Area);
        }
        // A refused set changes nothing, not even the names before the bad one.
        let mut c = Config::default();
        assert!(c
            .set_all([("k".to_string(), 20.into()), ("bins".to_string(), 0.into())])
            .is_err());
        assert_eq!(c, Config::default());
        // A short name that two sections share must be given in full.
        let dup = last
            .iter()
            .find(|n| last.iter().filter(|m| m == n).count() > 1);
        if let Some(d) = dup {
            assert!(e(d, 1.into()).contains("ambiguous"));
        }
    }

    /// Each option word parses back to its value, is the word serde writes in `pipeline.toml`
    /// and records, and an unknown word is refused with the valid ones listed.
    #[test]
    fn option_words_round_trip_and_match_serde() {
        fn check<T>(all: &[T], name: fn(T) -> &'static str)
        where
            T: Copy + PartialEq + std::fmt::Debug + Serialize + std::str::FromStr<Err = String>,
        {
            for &v in all {
                assert_eq!(name(v).parse::<T>(), Ok(v));
                assert_eq!(serde_json::to_value(v).unwrap(), name(v));
            }
            let e = "nonsense".parse::<T>().unwrap_err();
            assert!(
                e.contains("\"nonsense\"") && e.contains(name(all[0])),
                "{e}"
            );
        }
        check(&FilterKind::ALL, FilterKind::name);
        check(&Axis::ALL, Axis::name);
        check(&DistanceKind::ALL, DistanceKind::name);
        check(
            &crate::operators::MassKind::ALL,
            crate::operators::MassKind::name,
        );
        check(
            &crate::histogram::Precision::ALL,
            crate::histogram::Precision::name,
        );
        check(
            &crate::histogram::KernelChoice::ALL,
            crate::histogram::KernelChoice::name,
        );
        check(
            &crate::histogram::PairWeights::ALL,
            crate::histogram::PairWeights::name,
        );
    }

    /// Defaults added later (memory budget, histogram precision) stay out of the hash: the
    /// default configuration's hash is the one records written by earlier versions carry.
    #[test]
    fn the_default_parameter_hash_is_stable_across_versions() {
        // The defaults before (wave filter and unit axis until 2026-12-17, heat filter and unit
        // axis until 2026-12-23) keep the hashes their records carry; the default the
        // nine-collection protocol chose (wave filter, mean axis) has its own.
        let mut c = Config::default();
        c.curve.axis = Axis::Unit;
        c.curve.distance = DistanceKind::Frechet;
        assert_eq!(c.params_hash(), "e65d0d722baff07c");
        let mut heat = c.clone();
        heat.embedding.filter = FilterKind::Heat;
        assert_eq!(heat.params_hash(), "19c9ae2728c978bf");
        let mut short = heat.clone();
        short.embedding.heat.subset = EnergySelection::Band { from: 0, to: 4 };
        assert_ne!(
            short.params_hash(),
            heat.params_hash(),
            "a subset is a new curve"
        );
        short.embedding.heat.subset = EnergySelection::Band { from: 0, to: 10 };
        assert!(short.validate().is_err(), "n_times is 10");
        assert_eq!(Config::default().params_hash(), "da30d0ca1ecb684a");
        c.pipeline.memory_budget = crate::budget::Budget::Bytes(1 << 30);
        assert_eq!(c.params_hash(), "e65d0d722baff07c");
        c.histogram.kernel = crate::histogram::KernelChoice::Portable;
        assert_eq!(c.params_hash(), "e65d0d722baff07c");
        c.histogram.precision = crate::histogram::Precision::F32;
        assert_ne!(c.params_hash(), "e65d0d722baff07c");
    }

    #[test]
    fn shipped_pipeline_toml_is_the_default() {
        let text = include_str!("../pipeline.toml");
        let cfg = Config::from_toml(text, "pipeline.toml").unwrap();
        assert_eq!(cfg, Config::default());
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_key() {
        let e = Config::from_toml("[eigen]\nkk = 3\n", "t").unwrap_err();
        assert!(e.to_string().contains("kk"), "{e}");
        let e = Config::from_toml("[histogram]\nbins = 0\n", "t").unwrap_err();
        assert!(e.to_string().contains("histogram.bins"), "{e}");
        let e = Config::from_toml(
            "[histogram.pairs]\nmode = \"sampled\"\neps = 2.0\nalpha = 0.1\nseed = 1\n",
            "t",
        )
        .unwrap_err();
        assert!(e.to_string().contains("histogram.pairs.eps"), "{e}");
    }

    #[test]
    fn paper_preset_is_the_papers_setting() {
        let mut cfg = Config::default();
        cfg.embedding.filter = FilterKind::Heat;
        cfg.apply_preset("paper").unwrap();
        assert_eq!(cfg.embedding.filter, FilterKind::Wave);
        assert_eq!(cfg.curve.axis, Axis::Zscore);
        assert_eq!(cfg.curve.distance, DistanceKind::Frechet);
        assert!(cfg.apply_preset("fast").is_err());
        assert_eq!(cfg.collection.descriptor, "curve");
        assert_eq!(cfg.collection.combination(), None);
        assert_eq!(
            Config::default().collection.combination(),
            Some(crate::combine::Combination::PICKED)
        );
        let mut bad = Config::default();
        bad.collection.descriptor = "heat+cats".into();
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("collection.descriptor"), "{e}");
        // The default differs from the paper in the axis, the distance and the descriptor (a
        // combination; the paper compares curves).
        let mut d = Config::default();
        d.curve.axis = Axis::Zscore;
        d.curve.distance = DistanceKind::Frechet;
        d.collection.descriptor = "curve".into();
        let mut p = Config::default();
        p.apply_preset("paper").unwrap();
        assert_eq!(d, p);
    }

    #[test]
    fn toml_round_trip() {
        let mut cfg = Config::default();
        cfg.embedding.wave.selection = EnergySelection::Band { from: 3, to: 9 };
        cfg.histogram.pairs = PairMode::Sampled {
            eps: 1e-3,
            alpha: 1e-3,
            seed: 5,
            range: Default::default(),
        };
        let text = toml::to_string(&cfg).unwrap();
        assert_eq!(Config::from_toml(&text, "t").unwrap(), cfg);
    }
}
