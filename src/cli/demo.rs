//! `wdd demo`: a built-in labelled collection of synthetic shapes (isometric bends, remeshings
//! and jitter of four base surfaces), their curves, the Fréchet distance table and the
//! nearest-neighbour score, with no input data at all.

use super::StageArgs;
use anyhow::{Context, Result};
use clap::Args;
use rayon::prelude::*;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::curve::{self, Curve};
use wdd::mesh::{synth, write, Mesh};
use wdd::pipeline::{self, Timings};
use wdd::record::{self, CurveRecord};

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
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let shapes = collection();
    let t0 = std::time::Instant::now();
    let curves: Vec<Result<Curve>> = shapes
        .par_iter()
        .map(|(_, name, mesh)| {
            let path = a.out.join(format!("{name}.off"));
            write::save(mesh, &path).with_context(|| format!("writing {}", path.display()))?;
            let mut t = Timings::default();
            let (m, report) = pipeline::load(&path, &mut t)?;
            let c = pipeline::compute(&m, &cfg, t).with_context(|| name.clone())?;
            let rec = CurveRecord::new(&c, Some(report), &cfg, Some(path.display().to_string()));
            record::save(&rec, &a.out.join(format!("{name}.json")))?;
            Ok(c.curve)
        })
        .collect();
    let curves: Vec<Curve> = curves.into_iter().collect::<Result<_>>()?;
    let n = shapes.len();
    let kind = cfg.curve.distance;
    let mut d = vec![vec![0.0; n]; n];
    for i in 0..n {
        for j in 0..n {
            d[i][j] = curve::distance(&curves[i], &curves[j], kind, cfg.curve.ground);
        }
    }
    println!(
        "{} distances between the demo shapes ({} shapes, {:.1}s):",
        kind.name(),
        n,
        t0.elapsed().as_secs_f64()
    );
    print!("{:>16}", "");
    for (_, name, _) in &shapes {
        print!(" {:>6.6}", name);
    }
    println!();
    let mut hits = 0;
    for i in 0..n {
        print!("{:>16}", shapes[i].1);
        for j in 0..n {
            print!(" {:>6.3}", d[i][j]);
        }
        let nn = (0..n)
            .filter(|&j| j != i)
            .min_by(|&x, &y| d[i][x].total_cmp(&d[i][y]))
            .unwrap();
        let ok = shapes[nn].0 == shapes[i].0;
        hits += ok as usize;
        println!(
            "  nearest: {}{}",
            shapes[nn].1,
            if ok { "" } else { "  (other class)" }
        );
    }
    println!("nearest-neighbour accuracy: {hits}/{n}");
    println!("meshes and curves written to {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}
