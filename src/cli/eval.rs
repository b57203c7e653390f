//! `wdd eval D.csv --classes classes.csv`: retrieval scores and the Dunn index of a matrix.

use anyhow::{bail, Context, Result};
use clap::Args;
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::retrieval::{self, Evaluation};

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// A labelled distance matrix (CSV from `wdd matrix`).
    pub matrix: PathBuf,
    /// `path,class` CSV (or an ingest JSONL whose records carry classes).
    #[arg(long)]
    pub classes: PathBuf,
    /// One JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// Classes by path from a `path,class` CSV or an ingest JSONL.
pub fn read_classes(path: &std::path::Path) -> Result<HashMap<String, String>> {
    if path.extension().is_some_and(|e| e == "jsonl") {
        let (curves, _) = wdd::record::read_jsonl(path)?;
        return Ok(curves
            .into_iter()
            .filter_map(|c| Some((c.path, c.class?)))
            .collect());
    }
    Ok(wdd::inputs::read_manifest(path)?
        .0
        .into_iter()
        .filter_map(|i| Some((i.name, i.class?)))
        .collect())
}

pub fn print_table(e: &Evaluation) {
    println!("| queries | NN | FT | ST | E | DCG | Dunn |");
    println!("|---|---|---|---|---|---|---|");
    println!(
        "| {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
        e.all.queries, e.all.nn, e.all.ft, e.all.st, e.all.e, e.all.dcg, e.dunn
    );
    println!();
    println!("| class | queries | NN | FT | ST | E | DCG |");
    println!("|---|---|---|---|---|---|---|");
    for (c, s) in &e.classes {
        println!(
            "| {c} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            s.queries, s.nn, s.ft, s.st, s.e, s.dcg
        );
    }
    println!();
    println!(
        "precision at recall 0.05..1.00: {}",
        e.all
            .pr
            .iter()
            .map(|p| format!("{p:.3}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    if e.skipped_singletons > 0 {
        println!(
            "({} queries of single-member classes left out)",
            e.skipped_singletons
        );
    }
}

pub fn run(a: EvalArgs) -> Result<ExitCode> {
    let d = retrieval::read_csv(&a.matrix)
        .with_context(|| format!("reading {}", a.matrix.display()))?;
    let classes = read_classes(&a.classes)?;
    let missing: Vec<&String> = d
        .labels
        .iter()
        .filter(|l| !classes.contains_key(*l))
        .collect();
    if !missing.is_empty() {
        bail!(
            "{} of {} matrix rows have no class in {} (first: {})",
            missing.len(),
            d.n(),
            a.classes.display(),
            missing[0]
        );
    }
    let labels: Vec<String> = d.labels.iter().map(|l| classes[l].clone()).collect();
    let e = retrieval::evaluate(&d, &labels);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&e)?);
    } else {
        print_table(&e);
    }
    Ok(ExitCode::SUCCESS)
}
