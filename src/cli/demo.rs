//! `wdd demo`: a built-in labelled collection of synthetic shapes (isometric bends, remeshings
//! and jitter of four base surfaces) written to disk and ingested through the cached pipeline,
//! then the Fréchet distance table and the nearest-neighbour score, with no input data at all.
//! `wdd demo --hard` writes instead the two hard collections the selection protocol of
//! `wdd bench-retrieval` is run on (near proportions; different objects of one kind).

use super::StageArgs;
use anyhow::{Context, Result};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::curve::Curve;
use wdd::mesh::{synth, write, Mesh};
use wdd::pipeline::{self, IngestOptions};
use wdd::retrieval;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Folder for the generated meshes and their curves.
    #[arg(long, short, default_value = "wdd-demo")]
    pub out: PathBuf,
    /// Writes the two hard collections instead (`OUT/hard/proportions`, `OUT/hard/kinds`,
    /// each with classes.csv) for `wdd bench-retrieval`, and computes nothing.
    #[arg(long)]
    pub hard: bool,
    #[command(flatten)]
    pub store: super::ComputeStoreArgs,
    #[command(flatten)]
    pub stages: StageArgs,
}

/// A seeded stream of uniform numbers in `[lo, hi)`.
struct Draw(rand_chacha::ChaCha8Rng);

impl Draw {
    fn new(seed: u64) -> Draw {
        use rand::SeedableRng;
        Draw(rand_chacha::ChaCha8Rng::seed_from_u64(seed))
    }
    fn in_(&mut self, lo: f64, hi: f64) -> f64 {
        use rand::Rng;
        self.0.gen_range(lo..hi)
    }
    fn pick<T: Copy>(&mut self, from: &[T]) -> T {
        use rand::Rng;
        from[self.0.gen_range(0..from.len())]
    }
}

/// A mesh as a scan would give it: remeshed at one of a few resolutions (already in `mesh`),
/// vertex noise relative to its size, then a random rotation and scale.
fn as_scanned(mesh: &Mesh, size: f64, d: &mut Draw, seed: u64) -> Mesh {
    let noisy = synth::jitter(mesh, d.in_(0.002, 0.01) * size, seed);
    let axis = [d.in_(-1.0, 1.0), d.in_(-1.0, 1.0), d.in_(0.1, 1.0)];
    // Any angle; the bound is 6.28 rather than TAU because the collections of
    // docs/retrieval.md were drawn with it (changing it changes every mesh).
    #[allow(clippy::approx_constant)]
    synth::transform(
        &noisy,
        synth::rotation(axis, d.in_(0.0, 6.28)),
        d.in_(0.5, 2.0),
        [0.0; 3],
    )
}

/// Hard collection 1, *proportions*: five classes of one articulated limb whose proportions
/// differ by 8-15 % (thickness, joint placement, length, a third joint), eight poses each at
/// three resolutions, with noise, rotation and scale. Near classes, as in figures that share a
/// skeleton.
pub fn proportions() -> Vec<(String, String, Mesh)> {
    let classes: [(&str, f64, f64, &[f64]); 5] = [
        ("base", 6.0, 0.40, &[2.0, 4.0]),
        ("thick", 6.0, 0.45, &[2.0, 4.0]),
        ("inner_joints", 6.0, 0.40, &[2.5, 3.5]),
        ("long", 6.8, 0.40, &[2.27, 4.53]),
        ("three_joints", 6.0, 0.40, &[1.5, 3.0, 4.5]),
    ];
    let mut d = Draw::new(17);
    let mut out = Vec::new();
    for (c, (name, length, radius, joints)) in classes.iter().enumerate() {
        for pose in 0..8 {
            let angles: Vec<f64> = joints.iter().map(|_| d.in_(-1.3, 1.3)).collect();
            let (nu, nv) = d.pick(&[(60, 14), (80, 18), (100, 22)]);
            let m = synth::limb(*length, *radius, joints, &angles, 0.7, nu, nv);
            let seed = (c * 100 + pose) as u64;
            out.push((
                name.to_string(),
                format!("{name}_{pose}"),
                as_scanned(&m, *radius, &mut d, seed),
            ));
        }
    }
    out
}

/// Hard collection 2, *kinds*: four classes of different objects of one kind each (rings of
/// any thickness, two-jointed fingers of any slenderness, rolled sheets of any aspect, snakes
/// of four to six joints), six objects a class, each at its own resolution, noise, rotation and
/// scale: what class-level benchmarks are made of.
pub fn kinds() -> Vec<(String, String, Mesh)> {
    let mut d = Draw::new(29);
    let mut out = Vec::new();
    for i in 0..6 {
        let seed = 1000 + i as u64;
        let r = d.in_(0.3, 0.9);
        let res = d.pick(&[(48, 16), (64, 20), (80, 24)]);
        let ring = synth::torus(2.0, r, res.0, res.1);
        out.push((
            "ring".into(),
            format!("ring_{i}"),
            as_scanned(&ring, r, &mut d, seed),
        ));
        let radius = 5.0 / d.in_(10.0, 16.0);
        let angles = [d.in_(-1.2, 1.2), d.in_(-1.2, 1.2)];
        let finger = synth::limb(5.0, radius, &[1.7, 3.4], &angles, 0.6, res.0, res.1 - 4);
        out.push((
            "finger".into(),
            format!("finger_{i}"),
            as_scanned(&finger, radius, &mut d, seed + 1),
        ));
        let width = 4.0 / d.in_(2.0, 5.0);
        let sheet = synth::bend_x(
            &synth::strip(
                4.0,
                width,
                res.0,
                (res.0 as f64 * width / 4.0).ceil() as usize + 2,
            ),
            d.in_(0.0, 4.5),
        );
        out.push((
            "sheet".into(),
            format!("sheet_{i}"),
            as_scanned(&sheet, width, &mut d, seed + 2),
        ));
        let n_joints = 4 + i % 3;
        let joints: Vec<f64> = (1..=n_joints)
            .map(|j| 10.0 * j as f64 / (n_joints + 1) as f64)
            .collect();
        let angles: Vec<f64> = joints.iter().map(|_| d.in_(-1.0, 1.0)).collect();
        let radius = 10.0 / d.in_(25.0, 40.0);
        let snake = synth::limb(10.0, radius, &joints, &angles, 0.8, 2 * res.0, 12);
        out.push((
            "snake".into(),
            format!("snake_{i}"),
            as_scanned(&snake, radius, &mut d, seed + 3),
        ));
    }
    out
}

/// Writes a collection and its classes.csv into `dir`.
fn write_collection(dir: &std::path::Path, shapes: &[(String, String, Mesh)]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut classes = String::from("path,class\n");
    for (class, name, mesh) in shapes {
        let path = dir.join(format!("{name}.off"));
        write::save(mesh, &path).with_context(|| format!("writing {}", path.display()))?;
        classes.push_str(&format!("{name}.off,{class}\n"));
    }
    std::fs::write(dir.join("classes.csv"), classes)?;
    Ok(())
}

/// The demo collection: (class, name, mesh). Five classes of five shapes: four poses of an
/// articulated limb (or isometric rolls / jitter for the strip and the torus) and a remeshed
/// copy at a finer resolution.
pub fn collection() -> Vec<(&'static str, String, Mesh)> {
    let mut out = Vec::new();
    let poses2 = [[0.0, 0.0], [0.8, 0.5], [1.4, -1.0], [-0.6, 1.3]];
    for (i, a) in poses2.iter().enumerate() {
        out.push((
            "finger",
            format!("finger_pose{i}"),
            synth::limb(5.0, 0.35, &[1.7, 3.4], a, 0.6, 60, 16),
        ));
    }
    out.push((
        "finger",
        "finger_fine".into(),
        synth::limb(5.0, 0.35, &[1.7, 3.4], &[1.0, 0.7], 0.6, 84, 22),
    ));
    for (i, a) in [0.0, 0.7, 1.3, -1.1].iter().enumerate() {
        out.push((
            "arm",
            format!("arm_pose{i}"),
            synth::limb(4.0, 0.7, &[2.0], &[*a], 1.2, 40, 20),
        ));
    }
    out.push((
        "arm",
        "arm_fine".into(),
        synth::limb(4.0, 0.7, &[2.0], &[0.9], 1.2, 56, 28),
    ));
    let poses4 = [
        [0.0; 4],
        [0.6, -0.6, 0.6, -0.6],
        [1.0, 1.0, -0.5, 0.3],
        [-0.8, 0.2, 1.2, 0.9],
    ];
    for (i, a) in poses4.iter().enumerate() {
        out.push((
            "snake",
            format!("snake_pose{i}"),
            synth::limb(10.0, 0.3, &[2.0, 4.0, 6.0, 8.0], a, 0.8, 100, 12),
        ));
    }
    out.push((
        "snake",
        "snake_fine".into(),
        synth::limb(10.0, 0.3, &[2.0, 4.0, 6.0, 8.0], &[0.5; 4], 0.8, 140, 16),
    ));
    for (i, bend) in [0.0, 1.5, 3.0, 4.5].into_iter().enumerate() {
        out.push((
            "strip",
            format!("strip_roll{i}"),
            synth::bend_x(&synth::strip(4.0, 1.0, 60, 15), bend),
        ));
    }
    out.push((
        "strip",
        "strip_fine".into(),
        synth::bend_x(&synth::strip(4.0, 1.0, 84, 21), 2.0),
    ));
    let torus = synth::torus(2.0, 0.6, 60, 24);
    out.push(("torus", "torus".into(), torus.clone()));
    for seed in 1..=3u64 {
        out.push((
            "torus",
            format!("torus_jitter{seed}"),
            synth::jitter(&torus, 0.01 * seed as f64, seed),
        ));
    }
    out.push(("torus", "torus_fine".into(), synth::torus(2.0, 0.6, 80, 32)));
    out
}

pub fn run(a: DemoArgs) -> Result<ExitCode> {
    if a.hard {
        let root = a.out.join("hard");
        let (p, k) = (root.join("proportions"), root.join("kinds"));
        write_collection(&p, &proportions())?;
        write_collection(&k, &kinds())?;
        outln!("hard collections: {} and {}", p.display(), k.display());
        outln!(
            "score every setting on both: wdd bench-retrieval {} {}",
            p.display(),
            k.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let mut cfg = a.stages.config()?;
    a.store.apply(&mut cfg.pipeline);
    let meshes = a.out.join("meshes");
    let shapes: Vec<(String, String, Mesh)> = collection()
        .into_iter()
        .map(|(c, n, m)| (c.to_string(), n, m))
        .collect();
    write_collection(&meshes, &shapes)?;
    // The main job: ingest the collection through the cached pipeline.
    let (inputs, _) = wdd::inputs::list(&meshes)?;
    let cache = a.store.open(&cfg)?;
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
    let labels: Vec<String> = records.iter().map(|r| r.path.clone()).collect();
    let class: Vec<String> = records
        .iter()
        .map(|r| r.class.clone().unwrap_or_default())
        .collect();
    let curves: Vec<Curve> = records
        .iter()
        .map(|r| {
            Curve::from_points(
                r.x.clone().unwrap_or_default(),
                r.f.clone().unwrap_or_default(),
                r.axis,
                r.mode.clone().unwrap_or_default(),
            )
        })
        .collect();
    let kind = cfg.curve.distance;
    let d = retrieval::matrix(labels.clone(), &curves, kind, cfg.curve.ground);
    let csv = a.out.join("distances.csv");
    super::matrix::save(&d, &csv)?;
    super::matrix::save(&d, &a.out.join("distances.npy"))?;
    let e = retrieval::evaluate(&d, &class);
    let scores = a.out.join("scores.json");
    std::fs::write(&scores, serde_json::to_string_pretty(&e)? + "\n")?;
    let figs = figures(&a.out, &records, &class, &d, &e, cfg.curve.axis, kind)?;
    let computed = summary.stages.values().map(|c| c.computed).sum::<usize>();
    outln!(
        "demo: {} shapes in {} classes, {:.1}s ({} artifacts computed, cache {})",
        d.n(),
        e.classes.len(),
        summary.seconds,
        computed,
        cache.store().location()
    );
    super::eval::print_table(&e, &mut std::io::stdout().lock())?;
    outln!();
    outln!("meshes      {}", meshes.display());
    outln!("curves      {}", jsonl.display());
    outln!("distances   {} (and .npy)", csv.display());
    outln!("scores      {}", scores.display());
    for f in &figs {
        outln!("figure      {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// The demo's three figures (curves, distance heat map, precision-recall); none without a
/// TrueType font.
#[cfg(feature = "plot")]
fn figures(
    out: &std::path::Path,
    records: &[wdd::pipeline::MeshRecord],
    class: &[String],
    d: &retrieval::DistanceMatrix,
    e: &retrieval::Evaluation,
    axis: wdd::curve::Axis,
    kind: wdd::curve::DistanceKind,
) -> Result<Vec<std::path::PathBuf>> {
    use wdd::plot;
    let series: Vec<plot::Series> = records
        .iter()
        .zip(class)
        .map(|(r, c)| plot::Series {
            class: c,
            x: r.x.as_deref().unwrap_or(&[]),
            y: r.f.as_deref().unwrap_or(&[]),
        })
        .collect();
    let figs = [
        out.join("curves.svg"),
        out.join("distances.svg"),
        out.join("pr.svg"),
    ];
    let xlabel = match axis {
        wdd::curve::Axis::Unit => "spectral distance / max",
        wdd::curve::Axis::Zscore => "z-scored spectral distance",
    };
    let pr = [plot::Series {
        class: "wdd (this run)",
        x: &e.recall,
        y: &e.all.pr,
    }];
    // Figures need a TrueType font; without one the demo still delivers everything else.
    let drawn = plot::lines(
        &figs[0],
        "Demo: distribution curves by class",
        xlabel,
        "CDF",
        &series,
        Some((0.0, 1.0)),
    )
    .and_then(|_| {
        plot::heatmap(
            &figs[1],
            &format!("Demo: {} distances", kind.name()),
            d,
            class,
        )
    })
    .and_then(|_| {
        plot::lines(
            &figs[2],
            "Demo: precision-recall",
            "recall",
            "precision",
            &pr,
            Some((0.0, 1.02)),
        )
    });
    match drawn {
        Ok(()) => Ok(figs.to_vec()),
        Err(e @ plot::PlotError::NoFont) => {
            eprintln!("wdd: warning: figures skipped: {e}");
            Ok(Vec::new())
        }
        Err(e) => Err(e.into()),
    }
}

/// Without the `plot` feature the demo draws no figures.
#[cfg(not(feature = "plot"))]
fn figures(
    _: &std::path::Path,
    _: &[wdd::pipeline::MeshRecord],
    _: &[String],
    _: &retrieval::DistanceMatrix,
    _: &retrieval::Evaluation,
    _: wdd::curve::Axis,
    _: wdd::curve::DistanceKind,
) -> Result<Vec<std::path::PathBuf>> {
    Ok(Vec::new())
}
