//! Curve files, the contract with downstream matchers: a JSON record per mesh (the curve plus
//! the metadata that produced it; `json.loads` / `serde_json::from_str` in one line) and a
//! two-column CSV: the header `x,F`, then one metadata comment
//! `# wdd VERSION axis=unit mode=exact params_hash=HASH`, then the points
//! (`numpy.loadtxt(f, delimiter=",", skiprows=1)` or `pandas.read_csv(f, comment="#")`).
//!
//! Both formats read back to the same curve bit for bit (floats are written in Rust's shortest
//! round-trip form), with the axis and the parameter hash; a CSV without the metadata line is
//! refused rather than guessed at.

use crate::config::Config;
use crate::curve::{Axis, Curve, DistanceKind};
use crate::eigen::Certificate;
use crate::histogram::{DistanceStats, SampleBound};
use crate::mesh::MeshReport;
use crate::pipeline::{Computed, MeshRecord, Timings};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

/// One mesh's curve with its provenance.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CurveRecord {
    /// The wdd version that wrote it.
    pub wdd_version: String,
    /// Input path as given.
    #[serde(default)]
    pub path: Option<String>,
    /// Vertices after clean-up.
    pub n_vertices: usize,
    /// Faces after clean-up.
    pub n_faces: usize,
    /// Surface area.
    pub area: f64,
    /// What the loader dropped and found.
    #[serde(default)]
    pub mesh_report: Option<MeshReport>,
    /// Degenerate triangles skipped by the operators.
    pub degenerate_triangles: usize,
    /// The eigenvalues used, ascending (zero modes included).
    pub eigenvalues: Vec<f64>,
    /// Zero modes (components).
    pub n_zero: usize,
    /// Largest relative eigen residual.
    pub max_residual: f64,
    /// Inertia certificate, when the iterative solver ran.
    #[serde(default)]
    pub certificate: Option<Certificate>,
    /// Filter weights of the non-zero modes.
    pub weights: Vec<f64>,
    /// Filter name.
    pub filter: String,
    /// `"exact"` or `"sampled"`.
    pub mode: String,
    /// Curve x-axis.
    pub axis: Axis,
    /// The parameters of every stage.
    pub params: Config,
    /// [`Config::params_hash`] of `params`: two curves are comparable when these agree.
    #[serde(default)]
    pub params_hash: String,
    /// Raw distance extremes and moments.
    pub stats: DistanceStats,
    /// Sampling bound for sampled curves.
    #[serde(default)]
    pub sample: Option<SampleBound>,
    /// Curve x values.
    pub x: Vec<f64>,
    /// Curve CDF values.
    #[serde(rename = "F")]
    pub f: Vec<f64>,
    /// What is unusual about this mesh's result (empty for an ordinary mesh).
    #[serde(default)]
    pub warnings: Vec<crate::degenerate::Warning>,
    /// Seconds per stage.
    pub timings: Timings,
    /// The build of the exact pair pass that ran (absent for sampled pairs or when nothing ran).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kernel: Option<crate::histogram::Kernel>,
}

impl CurveRecord {
    /// Assembles the record of a computed mesh.
    pub fn new(
        c: &Computed,
        report: Option<MeshReport>,
        cfg: &Config,
        path: Option<String>,
    ) -> Self {
        let warnings = crate::degenerate::check(
            c.n_vertices,
            report.as_ref().map_or(c.basis.n_zero, |r| r.components),
            cfg.eigen.k,
            &c.curve.stats,
        );
        CurveRecord {
            wdd_version: env!("CARGO_PKG_VERSION").to_string(),
            path,
            n_vertices: c.n_vertices,
            n_faces: c.n_faces,
            area: c.area,
            mesh_report: report,
            degenerate_triangles: c.degenerate_triangles,
            eigenvalues: c.basis.eigenvalues.clone(),
            n_zero: c.basis.n_zero,
            max_residual: c.basis.max_residual(),
            certificate: c.basis.certificate.clone(),
            weights: c.weights.clone(),
            filter: cfg.embedding.filter.name().to_string(),
            mode: c.curve.mode.clone(),
            axis: c.curve.axis,
            params: cfg.clone(),
            params_hash: cfg.params_hash(),
            stats: c.curve.stats.clone(),
            sample: c.curve.sample.clone(),
            x: c.curve.x.clone(),
            f: c.curve.f.clone(),
            warnings,
            timings: c.timings.clone(),
            kernel: c.kernel,
        }
    }

    /// The curve part.
    pub fn curve(&self) -> Curve {
        Curve {
            x: self.x.clone(),
            f: self.f.clone(),
            axis: self.axis,
            mode: self.mode.clone(),
            stats: self.stats.clone(),
            sample: self.sample.clone(),
        }
    }
}

/// Errors reading curve files.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// I/O.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// Not a curve file.
    #[error("{path}: not a curve file: {msg}")]
    Format {
        /// File.
        path: String,
        /// What is wrong.
        msg: String,
    },
}

/// A curve read from a file, with what is needed to compare it safely.
#[derive(Clone, Debug, PartialEq)]
pub struct CurveFile {
    /// The curve (its distance stats are unknown unless the file is a JSON record).
    pub curve: Curve,
    /// The parameter hash it was computed with, when the file says.
    pub params_hash: Option<String>,
    /// The distance its parameters compare curves by (`curve.distance`), when the file says
    /// (a CSV written before 2026-12-24 does not).
    pub distance: Option<DistanceKind>,
}

/// The CSV metadata line's prefix.
const CSV_META: &str = "# wdd ";

/// Writes the `x,F` header, the metadata line and the rows.
pub fn write_csv(
    curve: &Curve,
    params_hash: &str,
    distance: DistanceKind,
    w: &mut impl Write,
) -> std::io::Result<()> {
    writeln!(w, "x,F")?;
    writeln!(
        w,
        "{CSV_META}{} axis={} mode={} params_hash={params_hash} distance={}",
        env!("CARGO_PKG_VERSION"),
        curve.axis.name(),
        curve.mode,
        distance.name()
    )?;
    for (x, f) in curve.x.iter().zip(&curve.f) {
        writeln!(w, "{x:?},{f:?}")?;
    }
    Ok(())
}

/// What a CSV metadata line (after [`CSV_META`]) says besides the points.
struct CsvMeta {
    axis: Axis,
    mode: String,
    params_hash: Option<String>,
    distance: Option<DistanceKind>,
}

/// Parses a CSV metadata line (after [`CSV_META`]); `axis=` is required.
fn parse_csv_meta(line: &str) -> Result<CsvMeta, String> {
    let (mut axis, mut mode, mut hash, mut distance) = (None, "exact".to_string(), None, None);
    for field in line.split_whitespace().skip(1) {
        match field.split_once('=') {
            Some(("axis", v)) => axis = Some(v.parse::<Axis>()?),
            Some(("mode", v)) => mode = v.to_string(),
            Some(("params_hash", v)) if !v.is_empty() => hash = Some(v.to_string()),
            Some(("distance", v)) => distance = Some(v.parse::<DistanceKind>()?),
            _ => {}
        }
    }
    Ok(CsvMeta {
        axis: axis.ok_or("the metadata line has no axis=")?,
        mode,
        params_hash: hash,
        distance,
    })
}

/// Reads a curve from a JSON record (needs `x` and `F`) or a CSV written by [`write_csv`].
pub fn read_curve(path: &Path) -> Result<CurveFile, RecordError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: p.clone(),
        source,
    })?;
    let bad = |msg: String| RecordError::Format {
        path: p.clone(),
        msg,
    };
    let is_csv = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    let (x, f, axis, mode, params_hash, distance) = if is_csv {
        let mut x = Vec::new();
        let mut f = Vec::new();
        let mut meta = None;
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if let Some(rest) = line.strip_prefix(CSV_META) {
                let m = parse_csv_meta(rest).map_err(|e| bad(format!("line {}: {e}", i + 1)))?;
                meta = Some(m);
                continue;
            }
            if line.is_empty() || line.starts_with('#') || (i == 0 && line.starts_with('x')) {
                continue;
            }
            let (a, b) = line
                .split_once(',')
                .ok_or_else(|| bad(format!("line {}: expected x,F", i + 1)))?;
            let parse = |s: &str| {
                s.trim()
                    .parse::<f64>()
                    .map_err(|_| bad(format!("line {}: bad number {s:?}", i + 1)))
            };
            x.push(parse(a)?);
            f.push(parse(b)?);
        }
        let meta = meta.ok_or_else(|| {
            bad(format!(
                "no metadata line `{CSV_META}... axis=...`, so its x-axis is unknown (the file \
                 is from an older wdd or made by hand): add `{CSV_META}- axis=mean` (or \
                 axis=unit, axis=zscore: the axis it was computed on) as its second line"
            ))
        })?;
        (x, f, meta.axis, meta.mode, meta.params_hash, meta.distance)
    } else {
        #[derive(Deserialize)]
        struct Minimal {
            x: Vec<f64>,
            #[serde(rename = "F")]
            f: Vec<f64>,
            #[serde(default = "Axis::legacy")]
            axis: Axis,
            #[serde(default)]
            mode: Option<String>,
            #[serde(default)]
            params_hash: Option<String>,
            #[serde(default)]
            params: Option<serde_json::Value>,
            /// An ingest record's own field.
            #[serde(default)]
            distance: Option<DistanceKind>,
        }
        let m: Minimal = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        // A `wdd curve` record names its distance among its parameters; a record written
        // before the parameter existed was compared by Fréchet (`None` here, as below).
        let distance = m.distance.or_else(|| {
            m.params
                .as_ref()
                .and_then(|p| p.get("curve")?.get("distance")?.as_str()?.parse().ok())
        });
        // Records written before `params_hash` was stored carry the parameters themselves.
        let hash = m.params_hash.filter(|h| !h.is_empty()).or_else(|| {
            m.params
                .and_then(|v| serde_json::from_value::<Config>(v).ok())
                .map(|c| c.params_hash())
        });
        let mode = m.mode.unwrap_or_else(|| "exact".into());
        (m.x, m.f, m.axis, mode, hash, distance)
    };
    Ok(CurveFile {
        curve: Curve::checked_points(x, f, axis, mode).map_err(bad)?,
        params_hash,
        distance,
    })
}

/// Writes a record as pretty JSON, or its curve as CSV when `format` is `"csv"`.
pub fn write(record: &CurveRecord, format: &str, w: &mut impl Write) -> std::io::Result<()> {
    if format == "csv" {
        write_csv(
            &record.curve(),
            &record.params_hash,
            record.params.curve.distance,
            w,
        )?;
    } else {
        serde_json::to_writer_pretty(&mut *w, record)?;
        writeln!(w)?;
    }
    w.flush()
}

/// One ok record of an ingest JSONL file.
#[derive(Clone, Debug)]
pub struct LabelledCurve {
    /// The record's `path`.
    pub path: String,
    /// Its `class`.
    pub class: Option<String>,
    /// Its curve.
    pub curve: Curve,
    /// The parameter hash it was computed with.
    pub params_hash: Option<String>,
    /// The filter's name.
    pub filter: Option<String>,
    /// The mesh's content key.
    pub key: Option<String>,
    /// The curve's key.
    pub curve_key: Option<String>,
    /// What combined descriptors need besides the curve, when the record carries it.
    pub parts: Option<crate::combine::Parts>,
    /// The distance its parameters compare curves by (`curve.distance`), when it says.
    pub distance: Option<DistanceKind>,
}

/// The distance a collection's records are compared by when none is asked for: the one
/// their parameters name (one parameter setting, so one distance), or Fréchet for records
/// older than the field (the default they were computed under) and for an empty set.
pub fn records_distance(curves: &[LabelledCurve]) -> DistanceKind {
    curves
        .first()
        .and_then(|c| c.distance)
        .unwrap_or(DistanceKind::Frechet)
}

/// Reads the `status: ok` records of a `wdd ingest` JSONL file (error records are counted).
pub fn read_jsonl(path: &Path) -> Result<(Vec<LabelledCurve>, usize), RecordError> {
    let p = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| RecordError::Io {
        path: p.clone(),
        source,
    })?;
    parse_jsonl(&text, &p)
}

/// [`read_jsonl`] on text already read; `name` labels errors.
pub fn parse_jsonl(text: &str, name: &str) -> Result<(Vec<LabelledCurve>, usize), RecordError> {
    let p = name.to_string();
    let mut out = Vec::new();
    let mut errors = 0;
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let l: MeshRecord = serde_json::from_str(line).map_err(|e| RecordError::Format {
            path: p.clone(),
            msg: format!("line {}: {e}", i + 1),
        })?;
        match (l.status, l.x, l.f) {
            (crate::pipeline::Status::Ok, Some(x), Some(f))
                if x.len() == f.len() && x.len() >= 2 =>
            {
                out.push(LabelledCurve {
                    path: l.path,
                    class: l.class,
                    curve: Curve::from_points(
                        x,
                        f,
                        l.axis,
                        l.mode.unwrap_or_else(|| "exact".into()),
                    ),
                    params_hash: Some(l.params_hash).filter(|h| !h.is_empty()),
                    filter: Some(l.filter).filter(|f| !f.is_empty()),
                    key: l.key,
                    curve_key: l.curve_key,
                    parts: l.parts,
                    distance: l.distance,
                })
            }
            _ => errors += 1,
        }
    }
    Ok((out, errors))
}

/// Why a set of records cannot be compared as one collection.
#[derive(Debug, thiserror::Error)]
pub enum CollectionError {
    /// Records computed with different parameters.
    #[error(
        "the records hold {n} parameter settings ({list}): their curves are not comparable; \
             compare the records of one setting"
    )]
    MixedParameters {
        /// Settings.
        n: usize,
        /// Each setting with its record count and an example path.
        list: String,
    },
    /// Records on different x-axes.
    #[error("the records use both x-axes ({0}); recompute one part with --axis")]
    MixedAxes(String),
    /// The same mesh twice.
    #[error(
        "{what}; each would be the other's nearest neighbour at distance 0 \
             (--allow-duplicates keeps them)"
    )]
    Duplicates {
        /// Which, and how many.
        what: String,
    },
}

/// Checks that records form one collection: one parameter setting (records without a hash
/// count as their own setting), one x-axis, and each mesh once. A record repeated exactly
/// (same path, same curve: the same file read twice) is merged, and `merged` counts it;
/// other duplicates (one path with two curves, one mesh under two paths) are refused unless
/// `allow_duplicates`.
pub fn check_collection(
    curves: Vec<LabelledCurve>,
    allow_duplicates: bool,
) -> Result<(Vec<LabelledCurve>, usize), CollectionError> {
    use std::collections::{BTreeMap, HashMap};
    let mut settings: BTreeMap<String, (usize, &LabelledCurve)> = BTreeMap::new();
    for c in &curves {
        let h = c.params_hash.clone().unwrap_or_else(|| "unknown".into());
        settings.entry(h).or_insert((0, c)).0 += 1;
    }
    if settings.len() > 1 {
        let list = settings
            .iter()
            .map(|(h, (n, c))| {
                let filter = c.filter.as_deref().unwrap_or("?");
                let axis = c.curve.axis.name();
                format!(
                    "params_hash {h} (filter {filter}, axis {axis}): {n} records, e.g. {}",
                    c.path
                )
            })
            .collect::<Vec<_>>()
            .join("; ");
        return Err(CollectionError::MixedParameters {
            n: settings.len(),
            list,
        });
    }
    let axes: std::collections::BTreeSet<&str> =
        curves.iter().map(|c| c.curve.axis.name()).collect();
    if axes.len() > 1 {
        let mut counts = BTreeMap::<&str, usize>::new();
        for c in &curves {
            *counts.entry(c.curve.axis.name()).or_default() += 1;
        }
        let list = counts
            .iter()
            .map(|(a, n)| format!("{a}: {n} records"))
            .collect::<Vec<_>>()
            .join(", ");
        return Err(CollectionError::MixedAxes(list));
    }
    if allow_duplicates {
        return Ok((curves, 0));
    }
    let mut by_path: HashMap<String, usize> = HashMap::new();
    let mut by_key: HashMap<String, String> = HashMap::new();
    let (mut out, mut merged) = (Vec::with_capacity(curves.len()), 0);
    let (mut conflicts, mut first) = (0usize, None::<String>);
    for c in curves {
        if let Some(&i) = by_path.get(&c.path) {
            let same: &LabelledCurve = &out[i];
            if same.curve.x == c.curve.x && same.curve.f == c.curve.f {
                merged += 1;
            } else {
                conflicts += 1;
                first.get_or_insert(format!("{} has two different curves", c.path));
            }
            continue;
        }
        if let Some(k) = &c.key {
            if let Some(other) = by_key.get(k) {
                conflicts += 1;
                first.get_or_insert(format!(
                    "{other} and {} are the same mesh (key {})",
                    c.path,
                    &k[..k.len().min(16)]
                ));
                continue;
            }
            by_key.insert(k.clone(), c.path.clone());
        }
        by_path.insert(c.path.clone(), out.len());
        out.push(c);
    }
    if let Some(f) = first {
        return Err(CollectionError::Duplicates {
            what: if conflicts > 1 {
                format!("{f} ({conflicts} duplicates in all)")
            } else {
                f
            },
        });
    }
    Ok((out, merged))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labelled(path: &str, hash: &str, key: &str, f0: f64) -> LabelledCurve {
        LabelledCurve {
            path: path.into(),
            class: None,
            curve: Curve::from_points(vec![0.0, 1.0], vec![f0, 1.0], Axis::Unit, "exact"),
            params_hash: Some(hash.into()),
            filter: Some("wave".into()),
            key: Some(key.into()),
            curve_key: None,
            parts: None,
            distance: None,
        }
    }

    /// A CSV curve reads back bit for bit, with its axis, mode, hash and distance, for
    /// awkward floats.
    #[test]
    fn csv_curves_round_trip_exactly() {
        let x = vec![-1.234_567_890_123_456_7e-300, 0.1 + 0.2, 1.0 / 3.0, 7.0e300];
        let f = vec![0.0, 1e-17, 0.999_999_999_999_999_9, 1.0];
        for (i, kind) in DistanceKind::ALL.into_iter().enumerate() {
            let axis = Axis::ALL[i % Axis::ALL.len()];
            let c = Curve::from_points(x.clone(), f.clone(), axis, "sampled");
            let dir = tempfile::tempdir().unwrap();
            let p = dir.path().join("c.csv");
            let mut w = Vec::new();
            write_csv(&c, "abc123", kind, &mut w).unwrap();
            std::fs::write(&p, w).unwrap();
            let back = read_curve(&p).unwrap();
            assert_eq!(back.params_hash.as_deref(), Some("abc123"));
            assert_eq!(back.distance, Some(kind));
            assert_eq!(back.curve.axis, axis);
            assert_eq!(back.curve.mode, "sampled");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&back.curve.x), bits(&x));
            assert_eq!(bits(&back.curve.f), bits(&f));
        }
    }

    #[test]
    fn collections_of_one_setting_pass_and_mixtures_do_not() {
        let ok = vec![labelled("a", "h", "ka", 0.1), labelled("b", "h", "kb", 0.2)];
        let paths = |r: Result<(Vec<LabelledCurve>, usize), CollectionError>| {
            let (c, merged) = r.unwrap();
            (
                c.into_iter().map(|c| c.path).collect::<Vec<String>>(),
                merged,
            )
        };
        assert_eq!(
            paths(check_collection(ok.clone(), false)),
            (vec!["a".into(), "b".into()], 0)
        );
        let mixed = vec![labelled("a", "h", "ka", 0.1), labelled("b", "g", "kb", 0.2)];
        let e = check_collection(mixed, false).unwrap_err().to_string();
        assert!(
            e.contains("2 parameter settings") && e.contains("params_hash g"),
            "{e}"
        );
        // An exact repeat is merged; one path with another curve, or one mesh under two
        // paths, is refused unless allowed.
        let repeat = vec![ok[0].clone(), ok[1].clone(), ok[0].clone()];
        assert_eq!(
            paths(check_collection(repeat, false)),
            (vec!["a".into(), "b".into()], 1)
        );
        let other = vec![ok[0].clone(), labelled("a", "h", "ka", 0.3)];
        let e = check_collection(other, false).unwrap_err().to_string();
        assert!(e.contains("a has two different curves"), "{e}");
        let renamed = vec![ok[0].clone(), labelled("c", "h", "ka", 0.1)];
        let e = check_collection(renamed.clone(), false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("a and c are the same mesh"), "{e}");
        assert_eq!(
            paths(check_collection(renamed, true)),
            (vec!["a".into(), "c".into()], 0)
        );
    }
}
