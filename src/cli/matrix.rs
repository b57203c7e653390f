//! `wdd matrix CURVES.jsonl`: the all-pairs distance matrix of a collection (CSV or .npy).

use super::DistanceArg;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wdd::curve::{DistanceKind, GroundMetric};
use wdd::retrieval::{self, DistanceMatrix};

#[derive(Args, Debug)]
pub struct MatrixArgs {
    /// Records of `wdd ingest` (JSON lines).
    pub curves: PathBuf,
    /// frechet, hausdorff, l1, linf, correlation, cosine, or all (one file per distance).
    #[arg(long, default_value = "frechet")]
    pub distance: String,
    /// Output: .csv (labelled) or .npy (with a .paths.txt beside it); default CSV on stdout.
    #[arg(long, short)]
    pub out: Option<PathBuf>,
}

/// Writes a matrix as CSV or .npy by extension.
pub fn save(d: &DistanceMatrix, path: &Path) -> Result<()> {
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?,
    );
    if path.extension().is_some_and(|e| e == "npy") {
        retrieval::write_npy(d, &mut w)?;
        std::fs::write(path.with_extension("paths.txt"), d.labels.join("\n") + "\n")?;
    } else {
        retrieval::write_csv(d, &mut w)?;
    }
    Ok(())
}

pub fn run(a: MatrixArgs) -> Result<ExitCode> {
    let (curves, errors) = wdd::record::read_jsonl(&a.curves)?;
    if errors > 0 {
        eprintln!("wdd: {errors} records without a curve left out");
    }
    if curves.len() < 2 {
        bail!("{}: need at least two curves", a.curves.display());
    }
    if curves.iter().any(|c| c.curve.axis != curves[0].curve.axis) {
        bail!("the curves use different x-axes");
    }
    let kinds: Vec<DistanceKind> = if a.distance == "all" {
        DistanceKind::ALL.to_vec()
    } else {
        vec![
            a.distance
                .parse::<DistanceArg>()
                .map_err(anyhow::Error::msg)?
                .0,
        ]
    };
    let labels: Vec<String> = curves.iter().map(|c| c.path.clone()).collect();
    let cs: Vec<_> = curves.into_iter().map(|c| c.curve).collect();
    for kind in &kinds {
        let t = std::time::Instant::now();
        let d = retrieval::matrix(labels.clone(), &cs, *kind, GroundMetric::default());
        eprintln!(
            "{}: {} x {} in {:.2}s",
            kind.name(),
            d.n(),
            d.n(),
            t.elapsed().as_secs_f64()
        );
        match &a.out {
            None => retrieval::write_csv(&d, &mut std::io::stdout().lock())?,
            Some(p) if kinds.len() == 1 => save(&d, p)?,
            Some(p) => {
                let stem = p.file_stem().unwrap_or_default().to_string_lossy();
                let ext = p.extension().map_or("csv".into(), |e| e.to_string_lossy());
                save(
                    &d,
                    &p.with_file_name(format!("{stem}_{}.{ext}", kind.name())),
                )?
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
