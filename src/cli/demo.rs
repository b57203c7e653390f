//! `wdd demo`: a built-in labelled collection of synthetic shapes (isometric bends, remeshings
//! and jitter of four base surfaces) written to disk and ingested through the cached pipeline,
//! then the Fréchet distance table and the nearest-neighbour score, with no input data at all.

use super::StageArgs;
use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::cache::Cache;
use wdd::curve::{self, Curve};
use wdd::mesh::{synth, write, Mesh};
use wdd::pipeline::{self, IngestOptions};

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the generated meshes and their curves.
    #[arg(long, short, default_value = "wdd-demo")]
    pub out: PathBuf,
    #[command(flatten)]
    pub stages: StageArgs,
}

/// The demo collection: (class, name, mesh).
pub fn collection() -> Vec<(&'static str, String, Mesh)> {
    let mut out = Vec::new();
    for (i, bend) in [0.0, 1.5, 3.0].into_iter().enumerate() {
        out.push((
            "strip",
            format!("strip_bend{i}"),
            synth::bend_x(&synth::strip(4.0, 1.0, 60, 15), bend),
        ));
    }
    out.push((
        "strip",
        "strip_fine".into(),
        synth::bend_x(&synth::strip(4.0, 1.0, 84, 21), 2.0),
    ));
    for (i, bend) in [0.0, 1.0, 2.0].into_iter().enumerate() {
        out.push((
            "tube",
            format!("tube_bend{i}"),
            synth::tube(5.0, 0.4, 60, 20, bend),
        ));
    }
    out.push((
        "tube",
        "tube_fine".into(),
        synth::tube(5.0, 0.4, 80, 26, 1.5),
    ));
    let sphere = synth::icosphere(4);
    out.push(("sphere", "sphere".into(), sphere.clone()));
    out.push((
        "sphere",
        "sphere_jitter".into(),
        synth::jitter(&sphere, 0.01, 1),
    ));
    out.push(("sphere", "sphere_coarse".into(), synth::icosphere(3)));
    out.push((
        "sphere",
        "sphere_moved".into(),
        synth::transform(
            &sphere,
            synth::rotation([1.0, 2.0, 3.0], 0.7),
            2.5,
            [1.0, -2.0, 0.5],
        ),
    ));
    let torus = synth::torus(2.0, 0.6, 60, 24);
    out.push(("torus", "torus".into(), torus.clone()));
    out.push((
        "torus",
        "torus_jitter".into(),
        synth::jitter(&torus, 0.01, 2),
    ));
    out.push(("torus", "torus_fine".into(), synth::torus(2.0, 0.6, 80, 32)));
    out.push(("torus", "torus_permuted".into(), synth::permute(&torus, 3)));
    out
}

pub fn run(a: DemoArgs) -> Result<ExitCode> {
    let cfg = a.stages.config()?;
    let meshes = a.out.join("meshes");
    std::fs::create_dir_all(&meshes).with_context(|| format!("creating {}", meshes.display()))?;
    let shapes = collection();
    let mut classes = String::from("path,class\n");
    for (class, name, mesh) in &shapes {
        let path = meshes.join(format!("{name}.off"));
        write::save(mesh, &path).with_context(|| format!("writing {}", path.display()))?;
        classes.push_str(&format!("{name}.off,{class}\n"));
    }
    std::fs::write(meshes.join("classes.csv"), classes)?;
    // The main job: ingest the collection through the cached pipeline.
    let (inputs, _) = wdd::inputs::list(&meshes)?;
    let cache = Cache::open(&cfg.pipeline.cache);
    let jsonl = a.out.join("curves.jsonl");
    let mut out = std::io::BufWriter::new(std::fs::File::create(&jsonl)?);
    let mut records = Vec::new();
    let summary = pipeline::ingest(inputs, &cfg, &cache, &IngestOptions::default(), |r| {
        records.push(r.clone());
    });
    for r in &records {
        writeln!(out, "{}", serde_json::to_string(r)?)?;
    }
    out.flush()?;
    if let Some(f) = summary.failed.first() {
        anyhow::bail!("{} [{}]: {}", f.path, f.stage.name(), f.reason);
    }
    let curves: Vec<Curve> = records
        .iter()
        .map(|r| Curve {
            x: r.x.clone().unwrap_or_default(),
            f: r.f.clone().unwrap_or_default(),
            axis: r.axis,
            mode: r.mode.clone().unwrap_or_default(),
            stats: wdd::histogram::DistanceStats {
                n_pairs: 0,
                min: 0.0,
                max: 0.0,
                mean: 0.0,
                std: 0.0,
            },
            sample: None,
        })
        .collect();
    let names: Vec<String> = records
        .iter()
        .map(|r| r.path.trim_end_matches(".off").to_string())
        .collect();
    let class: Vec<String> = records
        .iter()
        .map(|r| r.class.clone().unwrap_or_default())
        .collect();
    let n = records.len();
    let kind = cfg.curve.distance;
    let d: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| curve::distance(&curves[i], &curves[j], kind, cfg.curve.ground))
                .collect()
        })
        .collect();
    let computed = summary.stages.values().map(|c| c.computed).sum::<usize>();
    println!(
        "{} distances between {n} demo shapes ({:.1}s, {} artifacts computed, cache {}):",
        kind.name(),
        summary.seconds,
        computed,
        cache.store().location()
    );
    print!("{:>16}", "");
    for name in &names {
        print!(" {:>6.6}", name);
    }
    println!();
    let mut hits = 0;
    for i in 0..n {
        print!("{:>16}", names[i]);
        for dij in &d[i] {
            print!(" {dij:>6.3}");
        }
        let nn = (0..n)
            .filter(|&j| j != i)
            .min_by(|&x, &y| d[i][x].total_cmp(&d[i][y]))
            .expect("two shapes at least");
        let ok = class[nn] == class[i];
        hits += ok as usize;
        println!(
            "  nearest: {}{}",
            names[nn],
            if ok { "" } else { "  (other class)" }
        );
    }
    println!("nearest-neighbour accuracy: {hits}/{n}");
    println!(
        "meshes in {}, curves in {}",
        meshes.display(),
        jsonl.display()
    );
    Ok(ExitCode::SUCCESS)
}
