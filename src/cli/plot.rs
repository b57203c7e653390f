//! `wdd plot curves|matrix|pr`: the paper's Figs. 6, 7 and 8 as SVG or PNG.

use super::eval::read_classes;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::plot::{self, Series};

#[derive(Args, Debug)]
pub struct PlotArgs {
    #[command(subcommand)]
    pub what: PlotWhat,
}

#[derive(Subcommand, Debug)]
pub enum PlotWhat {
    /// One CDF curve per shape, coloured by class (Fig. 6).
    Curves {
        /// Ingest records (JSON lines).
        curves: PathBuf,
        /// `path,class` CSV (default: the records' own classes).
        #[arg(long)]
        classes: Option<PathBuf>,
        /// Output .svg or .png; `-`: SVG on stdout.
        #[arg(short, long)]
        out: PathBuf,
    },
    /// The distance matrix as a heat map grouped by class (Fig. 7).
    Matrix {
        /// Labelled CSV from `wdd matrix`.
        matrix: PathBuf,
        /// `path,class` CSV or ingest JSONL.
        #[arg(long)]
        classes: PathBuf,
        /// Only the rows and columns of this class (repeat for several: the pair `wdd eval`
        /// lists as most confused, say).
        #[arg(long = "class", value_name = "CLASS")]
        only: Vec<String>,
        /// Output .svg or .png; `-`: SVG on stdout.
        #[arg(short, long)]
        out: PathBuf,
    },
    /// Precision-recall curves of one or more `wdd eval --json` files (Fig. 8).
    Pr {
        /// Evaluation JSON files.
        #[arg(required = true)]
        evals: Vec<PathBuf>,
        /// Legend names, in order (default: file names).
        #[arg(long)]
        label: Vec<String>,
        /// Output .svg or .png; `-`: SVG on stdout.
        #[arg(short, long)]
        out: PathBuf,
    },
}

/// Where the backend draws: the `--out` file, or for `-` a temporary SVG copied to stdout by
/// [`Target::finish`].
struct Target {
    path: PathBuf,
    _temp: Option<tempfile::TempDir>,
}

impl Target {
    fn new(out: &std::path::Path) -> Result<Target> {
        if out.as_os_str() != "-" {
            return Ok(Target {
                path: out.to_path_buf(),
                _temp: None,
            });
        }
        let dir = tempfile::tempdir().context("creating a temporary folder for the figure")?;
        Ok(Target {
            path: dir.path().join("figure.svg"),
            _temp: Some(dir),
        })
    }

    fn finish(self) -> Result<()> {
        if self._temp.is_some() {
            let svg = std::fs::read(&self.path).context("reading the drawn figure")?;
            let mut w = std::io::stdout().lock();
            w.write_all(&svg)?;
            w.flush()?;
        }
        Ok(())
    }
}

pub fn run(a: PlotArgs) -> Result<ExitCode> {
    let target = match &a.what {
        PlotWhat::Curves { out, .. } | PlotWhat::Matrix { out, .. } | PlotWhat::Pr { out, .. } => {
            Target::new(out)?
        }
    };
    match a.what {
        PlotWhat::Curves {
            curves,
            classes,
            out: _,
        } => {
            let (recs, _) = wdd::record::read_jsonl(&curves)?;
            let map = classes.as_deref().map(read_classes).transpose()?;
            let class_of = |r: &wdd::record::LabelledCurve| -> String {
                map.as_ref()
                    .and_then(|m| m.get(&r.path).cloned())
                    .or_else(|| r.class.clone())
                    .unwrap_or_else(|| "unlabelled".into())
            };
            let names: Vec<String> = recs.iter().map(class_of).collect();
            let mut idx: Vec<usize> = (0..recs.len()).collect();
            idx.sort_by(|&a, &b| names[a].cmp(&names[b]));
            let series: Vec<Series> = idx
                .iter()
                .map(|&i| Series {
                    class: &names[i],
                    x: &recs[i].curve.x,
                    y: &recs[i].curve.f,
                })
                .collect();
            let xlabel = recs
                .first()
                .map_or(wdd::curve::Axis::Zscore, |r| r.curve.axis)
                .label();
            plot::lines(
                &target.path,
                "Spectral distance distribution curves",
                xlabel,
                "CDF",
                &series,
                Some((0.0, 1.0)),
            )?;
        }
        PlotWhat::Matrix {
            matrix,
            classes,
            only,
            out: _,
        } => {
            let d = wdd::retrieval::read_matrix(&matrix)?;
            let map = read_classes(&classes)?;
            let mut labels: Vec<String> = d
                .labels
                .iter()
                .map(|l| map.get(l).cloned().unwrap_or_else(|| "unlabelled".into()))
                .collect();
            let d = if only.is_empty() {
                d
            } else {
                if let Some(c) = only.iter().find(|c| !labels.contains(c)) {
                    anyhow::bail!("--class {c}: no row of {} has that class", matrix.display());
                }
                let keep: Vec<usize> = (0..d.n()).filter(|&i| only.contains(&labels[i])).collect();
                labels = keep.iter().map(|&i| labels[i].clone()).collect();
                d.subset(&keep)
            };
            plot::heatmap(
                &target.path,
                "Shape distances (rows grouped by class)",
                &d,
                &labels,
            )?;
        }
        PlotWhat::Pr { evals, label, .. } => {
            let mut data = Vec::new();
            for (i, p) in evals.iter().enumerate() {
                let v: serde_json::Value = serde_json::from_str(
                    &std::fs::read_to_string(p)
                        .with_context(|| format!("reading {}", p.display()))?,
                )
                .with_context(|| format!("{} is not JSON", p.display()))?;
                let get = |k: &str| -> Result<Vec<f64>> {
                    serde_json::from_value(v[k].clone())
                        .with_context(|| format!("{}: no `{k}` array", p.display()))
                };
                let name = label.get(i).cloned().unwrap_or_else(|| {
                    p.file_stem()
                        .map(|s| s.to_string_lossy().into_owned())
                        .unwrap_or_default()
                });
                data.push((name, get("recall")?, get("pr")?));
            }
            if data.iter().any(|(_, r, p)| r.len() != p.len()) {
                bail!("recall and pr lengths differ");
            }
            let series: Vec<Series> = data
                .iter()
                .map(|(n, r, p)| Series {
                    class: n,
                    x: r,
                    y: p,
                })
                .collect();
            plot::lines(
                &target.path,
                "Precision-recall",
                "recall",
                "precision",
                &series,
                Some((0.0, 1.02)),
            )?;
        }
    }
    target.finish()?;
    Ok(ExitCode::SUCCESS)
}
