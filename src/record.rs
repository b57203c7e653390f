//! Curve files, the contract with downstream matchers: a JSON record per mesh (the curve plus
//! the metadata that produced it; `json.loads` / `serde_json::from_str` in one line) and a
//! two-column CSV (`x,F`; `numpy.loadtxt(f, delimiter=",", skiprows=1)`).

use crate::config::Config;
use crate::curve::{Axis, Curve};
use crate::eigen::Certificate;
use crate::histogram::{DistanceStats, SampleBound};
use crate::mesh::MeshReport;
use crate::pipeline::{Computed, Timings};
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
            stats: c.curve.stats.clone(),
            sample: c.curve.sample.clone(),
            x: c.curve.x.clone(),
            f: c.curve.f.clone(),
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

/// Writes `x,F` rows with a header.
pub fn write_csv(curve: &Curve, w: &mut impl Write) -> std::io::Result<()> {
    writeln!(w, "x,F")?;
    for (x, f) in curve.x.iter().zip(&curve.f) {
        writeln!(w, "{x:?},{f:?}")?;
    }
    Ok(())
}

/// Reads a curve from a JSON record (needs `x` and `F`) or an `x,F` CSV file.
pub fn read_curve(path: &Path) -> Result<Curve, RecordError> {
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
    let (x, f, axis, mode) = if is_csv {
        let mut x = Vec::new();
        let mut f = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || (i == 0 && line.starts_with('x')) {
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
        (x, f, Axis::Zscore, "exact".to_string())
    } else {
        #[derive(Deserialize)]
        struct Minimal {
            x: Vec<f64>,
            #[serde(rename = "F")]
            f: Vec<f64>,
            #[serde(default)]
            axis: Axis,
            #[serde(default)]
            mode: Option<String>,
        }
        let m: Minimal = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
        (m.x, m.f, m.axis, m.mode.unwrap_or_else(|| "exact".into()))
    };
    if x.len() != f.len() || x.len() < 2 {
        return Err(bad(format!(
            "x and F must have the same length >= 2 (got {} and {})",
            x.len(),
            f.len()
        )));
    }
    if x.iter().chain(&f).any(|v| !v.is_finite()) {
        return Err(bad("non-finite value".into()));
    }
    Ok(Curve::from_points(x, f, axis, mode))
}

/// Writes a record as pretty JSON, or its curve as CSV when `path` ends in `.csv`.
pub fn save(record: &CurveRecord, path: &Path) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
    {
        write_csv(&record.curve(), &mut w)?;
    } else {
        serde_json::to_writer_pretty(&mut w, record)?;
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
    #[derive(Deserialize)]
    struct Line {
        path: String,
        #[serde(default)]
        class: Option<String>,
        status: String,
        #[serde(default)]
        x: Option<Vec<f64>>,
        #[serde(rename = "F", default)]
        f: Option<Vec<f64>>,
        #[serde(default)]
        axis: Axis,
        #[serde(default)]
        mode: Option<String>,
    }
    let mut out = Vec::new();
    let mut errors = 0;
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let l: Line = serde_json::from_str(line).map_err(|e| RecordError::Format {
            path: p.clone(),
            msg: format!("line {}: {e}", i + 1),
        })?;
        match (l.status.as_str(), l.x, l.f) {
            ("ok", Some(x), Some(f)) if x.len() == f.len() && x.len() >= 2 => {
                out.push(LabelledCurve {
                    path: l.path,
                    class: l.class,
                    curve: Curve::from_points(
                        x,
                        f,
                        l.axis,
                        l.mode.unwrap_or_else(|| "exact".into()),
                    ),
                })
            }
            _ => errors += 1,
        }
    }
    Ok((out, errors))
}
