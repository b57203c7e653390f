//! `wdd eval D.csv --classes classes.csv`: retrieval scores and the Dunn index of a matrix.

use anyhow::{bail, Result};
use clap::Args;
use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::retrieval::{self, Evaluation};

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// A distance matrix from `wdd matrix`: labelled .csv, or .npy with its .paths.txt beside.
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

/// Classes by input name: from `classes` (a `path,class` CSV or an ingest JSONL) when given,
/// else the inputs' own (a folder's classes.csv, a manifest's class column).
pub fn class_map(
    classes: Option<&std::path::Path>,
    inputs: &[wdd::inputs::Input],
) -> Result<HashMap<String, String>> {
    Ok(match classes {
        Some(p) => read_classes(p)?,
        None => inputs
            .iter()
            .filter_map(|i| Some((i.name.clone(), i.class.clone()?)))
            .collect(),
    })
}

pub fn print_table(e: &Evaluation, w: &mut impl Write) -> std::io::Result<()> {
    writeln!(w, "| queries | NN | FT | ST | E | DCG | Dunn |")?;
    writeln!(w, "|---|---|---|---|---|---|---|")?;
    writeln!(
        w,
        "| {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
        e.all.queries, e.all.nn, e.all.ft, e.all.st, e.all.e, e.all.dcg, e.dunn
    )?;
    writeln!(w)?;
    writeln!(w, "| class | queries | NN | FT | ST | E | DCG |")?;
    writeln!(w, "|---|---|---|---|---|---|---|")?;
    for (c, s) in &e.classes {
        writeln!(
            w,
            "| {c} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            s.queries, s.nn, s.ft, s.st, s.e, s.dcg
        )?;
    }
    writeln!(w)?;
    writeln!(
        w,
        "precision at recall 0.05..1.00: {}",
        e.all
            .pr
            .iter()
            .map(|p| format!("{p:.3}"))
            .collect::<Vec<_>>()
            .join(" ")
    )?;
    if e.skipped_singletons > 0 {
        writeln!(
            w,
            "({} queries of single-member classes left out)",
            e.skipped_singletons
        )?;
    }
    if !e.confused.is_empty() {
        writeln!(w)?;
        writeln!(
            w,
            "most confused classes (answers of one in the other's first tier):"
        )?;
        for c in e.confused.iter().take(10) {
            writeln!(w, "  {} <-> {}: {}", c.a, c.b, c.count)?;
        }
    }
    let early: Vec<_> = e.first_wrong.iter().filter(|f| f.rank == 1).collect();
    if !early.is_empty() {
        writeln!(w)?;
        writeln!(w, "wrong nearest neighbours ({}):", early.len())?;
        for f in early.iter().take(10) {
            writeln!(
                w,
                "  {} ({}) -> {} ({}), distance {:.4}",
                f.query, f.class, f.answer, f.answer_class, f.distance
            )?;
        }
    }
    Ok(())
}

pub fn run(a: EvalArgs) -> Result<ExitCode> {
    let d = retrieval::read_matrix(&a.matrix)?;
    if let Some(l) = retrieval::first_duplicate(&d.labels) {
        bail!(
            "{}: {l} is a row twice; each copy would be the other's nearest neighbour at \
             distance 0 (build the matrix from records without duplicates)",
            a.matrix.display()
        );
    }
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
    let mut w = std::io::BufWriter::new(std::io::stdout().lock());
    if a.json {
        writeln!(w, "{}", serde_json::to_string_pretty(&e)?)?;
    } else {
        print_table(&e, &mut w)?;
    }
    w.flush()?;
    Ok(ExitCode::SUCCESS)
}
