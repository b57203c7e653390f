//! `wdd retrieve INPUT`: a collection's distance matrix by a combined descriptor (by default
//! the one the selection protocol of `wdd bench-retrieval` picks, docs/retrieval.md), the
//! matrices of its parts beside it, and, when the collection has classes, the scores of the
//! combination beside those of each part. Everything goes through the cache: the parts share
//! one eigenbasis per mesh, and a second run computes nothing.

use super::bench_retrieval::{baseline_matrices, curves_for, Filter};
use super::StageArgs;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::combine::{Combination, CURVE_PARTS, D2, DNA, HKS, N_PARTS, PARTS};
use wdd::curve::Curve;
use wdd::pipeline::IngestOptions;
use wdd::retrieval::{self, DistanceMatrix};

#[derive(Args, Debug)]
pub struct RetrieveArgs {
    /// A collection: a folder, a manifest CSV or one file, as for `wdd ingest`.
    pub input: PathBuf,
    /// The combination, as weighted parts joined by `+` (parts: heat = the heat curve on the
    /// unit axis, wave = the wave curve on the z-scored axis, both by Fréchet; heatw, wavew =
    /// the heat and wave curves on the mean axis, by Wasserstein-1; dna = ShapeDNA by its log
    /// spectrum; d2 = D2; hks = the heat-signature distribution), each part divided by its
    /// median distance in this collection. Default: `collection.descriptor`
    /// (`heatw+wavew+dna`), or that when it is `curve`.
    #[arg(long)]
    pub combine: Option<String>,
    /// `path,class` CSV (default: the collection's own classes, when it has them).
    #[arg(long)]
    pub classes: Option<PathBuf>,
    /// Folder for combined.csv, combined.npy (with combined.paths.txt), each weighted part's
    /// matrix (PART.csv) and, with classes, scores.json.
    #[arg(long, short, default_value = "wdd-retrieve")]
    pub out: PathBuf,
    #[command(flatten)]
    pub store: super::ComputeStoreArgs,
    #[command(flatten)]
    pub stages: StageArgs,
}

pub fn run(a: RetrieveArgs) -> Result<ExitCode> {
    let mut cfg = a.stages.config()?;
    let combination = match &a.combine {
        Some(c) => Combination::parse(c).map_err(|e| anyhow::anyhow!("--combine {c}: {e}"))?,
        None => cfg.collection.combination().unwrap_or(Combination::PICKED),
    };
    a.store.apply(&mut cfg.pipeline);
    let cache = a.store.open(&cfg)?;
    let opts = IngestOptions::default();
    super::on_interrupt(&opts)?;
    let (inputs, skipped) = wdd::inputs::list(&a.input)?;
    for s in &skipped {
        eprintln!("wdd: skipped {}: {}", s.path, s.reason);
    }
    if inputs.len() < 2 {
        bail!("{}: need at least two meshes", a.input.display());
    }
    let class_map = super::eval::class_map(a.classes.as_deref(), &inputs)?;
    // The weighted curve parts, through the cache.
    let weighted: Vec<usize> = (0..PARTS.len())
        .filter(|&k| combination.weights[k] > 0.0)
        .collect();
    let curve_parts: Vec<usize> = weighted
        .iter()
        .copied()
        .filter(|&k| k < CURVE_PARTS.len())
        .collect();
    let settings: Vec<_> = curve_parts
        .iter()
        .map(|&k| (Filter::plain(CURVE_PARTS[k].0, &cfg), CURVE_PARTS[k].1))
        .collect();
    let Some(curves) = curves_for(&inputs, &settings, &cfg, &cache, &opts)? else {
        return Ok(ExitCode::from(super::exit::INTERRUPTED));
    };
    let labels: Vec<String> = inputs
        .iter()
        .map(|i| i.name.clone())
        .filter(|n| curves.iter().all(|m| m.contains_key(n)))
        .collect();
    let failed = inputs.len() - labels.len();
    if labels.len() < 2 {
        bail!(
            "{}: {} of {} meshes have every part; need at least two",
            a.input.display(),
            labels.len(),
            inputs.len()
        );
    }
    let n = labels.len();
    let unused = DistanceMatrix {
        labels: labels.clone(),
        values: vec![0.0; n * n],
    };
    let mut parts: [DistanceMatrix; N_PARTS] = std::array::from_fn(|_| unused.clone());
    for (map, &k) in curves.iter().zip(&curve_parts) {
        let cs: Vec<Curve> = labels.iter().map(|l| map[l].clone()).collect();
        parts[k] = retrieval::matrix(labels.clone(), &cs, CURVE_PARTS[k].2, cfg.curve.ground);
    }
    if weighted.iter().any(|&k| k >= CURVE_PARTS.len()) {
        let b = baseline_matrices(&labels, &inputs, &cfg, &cache)?;
        (parts[DNA], parts[D2], parts[HKS]) = (b.dna, b.d2, b.hks);
    }
    let combined = combination
        .apply(std::array::from_fn(|k| &parts[k]))
        .with_context(|| format!("{}: combining {combination}", a.input.display()))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    super::matrix::save(&combined, &a.out.join("combined.csv"))?;
    super::matrix::save(&combined, &a.out.join("combined.npy"))?;
    for &k in &weighted {
        super::matrix::save(&parts[k], &a.out.join(format!("{}.csv", PARTS[k])))?;
    }
    outln!(
        "{combination}: {n} meshes, matrices in {} (combined.csv, combined.npy, {})",
        a.out.display(),
        weighted
            .iter()
            .map(|&k| format!("{}.csv", PARTS[k]))
            .collect::<Vec<_>>()
            .join(", ")
    );
    if labels.iter().all(|l| class_map.contains_key(l)) {
        let classes: Vec<String> = labels.iter().map(|l| class_map[l].clone()).collect();
        let e = retrieval::evaluate(&combined, &classes);
        let mut all = vec![(combination.to_string(), e.clone())];
        for &k in &weighted {
            all.push((
                PARTS[k].to_string(),
                retrieval::evaluate(&parts[k], &classes),
            ));
        }
        let mut w = std::io::stdout().lock();
        writeln!(w)?;
        writeln!(w, "| descriptor | NN | FT | ST | E | DCG | Dunn |")?;
        writeln!(w, "|---|---|---|---|---|---|---|")?;
        for (name, e) in &all {
            writeln!(
                w,
                "| {name} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                e.all.nn, e.all.ft, e.all.st, e.all.e, e.all.dcg, e.dunn
            )?;
        }
        writeln!(w)?;
        writeln!(w, "the combination in full:")?;
        super::eval::print_table(&e, &mut w)?;
        let json: serde_json::Map<String, serde_json::Value> = all
            .iter()
            .map(|(name, e)| Ok((name.clone(), serde_json::to_value(e)?)))
            .collect::<Result<_>>()?;
        std::fs::write(
            a.out.join("scores.json"),
            serde_json::to_string_pretty(&json)? + "\n",
        )?;
    }
    if failed > 0 {
        eprintln!(
            "wdd: {failed} of {} meshes failed (listed above) and are not in the matrices",
            inputs.len()
        );
        return Ok(ExitCode::from(super::exit::FAILED_ITEMS));
    }
    Ok(ExitCode::SUCCESS)
}
