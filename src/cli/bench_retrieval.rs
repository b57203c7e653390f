//! `wdd bench-retrieval INPUT`: the paper's Tables 4 and 5 on the user's data in one command:
//! every filter x curve axis x curve distance, each with NN/FT/ST/E/DCG and the Dunn index,
//! plus ShapeDNA and D2 baselines. Everything goes through the cache, so the eigenpairs are
//! computed once for all cells.

use super::StageArgs;
use anyhow::{bail, Context, Result};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::baselines;
use wdd::curve::{Axis, Curve, DistanceKind};
use wdd::embed::FilterKind;
use wdd::pipeline::{self, IngestOptions};
use wdd::retrieval::{self, DistanceMatrix};

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// A folder, manifest CSV or file, as for `wdd ingest`.
    pub input: PathBuf,
    /// `path,class` CSV (default: the collection's own classes).
    #[arg(long)]
    pub classes: Option<PathBuf>,
    /// Folder for bench-retrieval.md and bench-retrieval.json.
    #[arg(long, short, default_value = "bench-retrieval")]
    pub out: PathBuf,
    #[command(flatten)]
    pub store: super::ComputeStoreArgs,
    #[command(flatten)]
    pub stages: StageArgs,
}

#[derive(Serialize, Clone)]
struct Row {
    descriptor: String,
    axis: String,
    distance: String,
    nn: f64,
    ft: f64,
    st: f64,
    e: f64,
    dcg: f64,
    dunn: f64,
}

fn row(
    descriptor: &str,
    axis: &str,
    distance: &str,
    d: &DistanceMatrix,
    classes: &[String],
) -> Row {
    let e = retrieval::evaluate(d, classes);
    Row {
        descriptor: descriptor.into(),
        axis: axis.into(),
        distance: distance.into(),
        nn: e.all.nn,
        ft: e.all.ft,
        st: e.all.st,
        e: e.all.e,
        dcg: e.all.dcg,
        dunn: e.dunn,
    }
}

fn pairwise(labels: &[String], f: impl Fn(usize, usize) -> f64 + Sync) -> DistanceMatrix {
    let n = labels.len();
    let rows: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|i| (0..n).map(|j| if i == j { 0.0 } else { f(i, j) }).collect())
        .collect();
    DistanceMatrix {
        labels: labels.to_vec(),
        values: rows.concat(),
    }
}

pub fn run(a: BenchArgs) -> Result<ExitCode> {
    let mut cfg = a.stages.config()?;
    a.store.apply(&mut cfg.pipeline);
    let cache = a.store.open(&cfg.pipeline)?;
    let (inputs, _) = wdd::inputs::list(&a.input)?;
    let class_map: HashMap<String, String> = match &a.classes {
        Some(p) => super::eval::read_classes(p)?,
        None => inputs
            .iter()
            .filter_map(|i| Some((i.name.clone(), i.class.clone()?)))
            .collect(),
    };
    let inputs: Vec<_> = inputs
        .into_iter()
        .filter(|i| class_map.contains_key(&i.name))
        .collect();
    if inputs.len() < 2 {
        bail!(
            "need at least two meshes with classes (give --classes or a folder with classes.csv)"
        );
    }
    let t0 = std::time::Instant::now();
    let opts = IngestOptions::default();
    super::on_interrupt(&opts)?;
    let settings = 8;
    let bar = super::progress((settings * inputs.len()) as u64, "curves");
    // Curves for every filter and axis; meshes that fail anywhere are left out everywhere.
    let mut curves: Vec<((FilterKind, Axis), HashMap<String, Curve>)> = Vec::new();
    for filter in [
        FilterKind::Wave,
        FilterKind::Commute,
        FilterKind::Biharmonic,
        FilterKind::Heat,
    ] {
        for axis in [Axis::Zscore, Axis::Unit] {
            let mut c = cfg.clone();
            c.embedding.filter = filter;
            c.curve.axis = axis;
            let mut got = HashMap::new();
            let s = pipeline::ingest(inputs.clone(), &c, &cache, &opts, |r| {
                if let Some(b) = &bar {
                    b.set_message(format!("{} {}", filter.name(), axis.name()));
                    b.inc(1);
                }
                if let (Some(x), Some(f)) = (&r.x, &r.f) {
                    got.insert(
                        r.path.clone(),
                        Curve::from_points(
                            x.clone(),
                            f.clone(),
                            axis,
                            r.mode.clone().unwrap_or_default(),
                        ),
                    );
                }
            });
            if s.interrupted {
                if let Some(b) = &bar {
                    b.abandon();
                }
                eprintln!(
                    "wdd: interrupted during {} {} ({} of {settings} settings done; their \
                     artifacts are cached)",
                    filter.name(),
                    axis.name(),
                    curves.len()
                );
                return Ok(ExitCode::from(super::exit::INTERRUPTED));
            }
            let computed: usize = s.stages.values().map(|c| c.computed).sum();
            let line = format!(
                "{:>10} {:?}: {} curves, {} artifacts computed, {:.1}s",
                filter.name(),
                axis,
                got.len(),
                computed,
                s.seconds
            );
            match &bar {
                Some(b) => b.println(line),
                None => eprintln!("{line}"),
            }
            for f in &s.failed {
                let l = format!("  failed {} [{}]: {}", f.path, f.stage.name(), f.reason);
                match &bar {
                    Some(b) => b.println(l),
                    None => eprintln!("{l}"),
                }
            }
            curves.push(((filter, axis), got));
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let labels: Vec<String> = inputs
        .iter()
        .map(|i| i.name.clone())
        .filter(|n| curves.iter().all(|(_, m)| m.contains_key(n)))
        .collect();
    let classes: Vec<String> = labels.iter().map(|l| class_map[l].clone()).collect();
    let mut rows = Vec::new();
    for ((filter, axis), map) in &curves {
        let cs: Vec<Curve> = labels.iter().map(|l| map[l].clone()).collect();
        for kind in DistanceKind::ALL {
            let d = retrieval::matrix(labels.clone(), &cs, kind, cfg.curve.ground);
            rows.push(row(
                filter.name(),
                &format!("{axis:?}").to_lowercase(),
                kind.name(),
                &d,
                &classes,
            ));
        }
    }
    // Baselines, from the cached meshes and spectra.
    let by_name: HashMap<&str, &wdd::inputs::Input> =
        inputs.iter().map(|i| (i.name.as_str(), i)).collect();
    let arts: Vec<pipeline::ShapeArtifacts> = labels
        .iter()
        .map(|l| {
            pipeline::shape_artifacts(by_name[l.as_str()], &cfg, &cache).with_context(|| l.clone())
        })
        .collect::<Result<_>>()?;
    let dna: Vec<Vec<f64>> = arts
        .iter()
        .map(|s| baselines::shape_dna(&s.eigenvalues, s.n_zero, s.area))
        .collect();
    let len = dna.iter().map(Vec::len).min().unwrap_or(0);
    let d = pairwise(&labels, |i, j| {
        baselines::euclidean(&dna[i][..len], &dna[j][..len])
    });
    rows.push(row("shapedna", "-", "euclidean", &d, &classes));
    let d2p = baselines::D2Params::default();
    let d2: Vec<Vec<f64>> = arts
        .par_iter()
        .map(|s| baselines::d2(&s.mesh, &d2p))
        .collect();
    let d = pairwise(&labels, |i, j| baselines::l1(&d2[i], &d2[j]));
    rows.push(row("d2", "-", "l1", &d, &classes));

    let mut md = format!(
        "Retrieval on {} ({} meshes, {} classes; k = {}; {:.0}s)\n\n| descriptor | axis | distance | NN | FT | ST | E | DCG | Dunn |\n|---|---|---|---|---|---|---|---|---|\n",
        a.input.display(),
        labels.len(),
        classes.iter().collect::<std::collections::BTreeSet<_>>().len(),
        cfg.eigen.k,
        t0.elapsed().as_secs_f64()
    );
    for r in &rows {
        md.push_str(&format!(
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
            r.descriptor, r.axis, r.distance, r.nn, r.ft, r.st, r.e, r.dcg, r.dunn
        ));
    }
    std::fs::create_dir_all(&a.out)?;
    std::fs::write(a.out.join("bench-retrieval.md"), &md)?;
    std::fs::write(
        a.out.join("bench-retrieval.json"),
        serde_json::to_string_pretty(
            &serde_json::json!({"meshes": labels.len(), "k": cfg.eigen.k, "rows": rows}),
        )? + "\n",
    )?;
    outln!("{}", md.trim_end());
    eprintln!("written to {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}
