//! `wdd bench-retrieval INPUT`: the paper's Tables 4 and 5 on the user's data in one command:
//! every filter x curve axis x curve distance, each with NN/FT/ST/E/DCG and the Dunn index,
//! plus ShapeDNA and D2 baselines. Everything goes through the cache, so the eigenpairs are
//! computed once for all cells. Over several collections it also applies the selection rule
//! of [`wdd::selection`] (bootstrap intervals, not worse than the paper's setting anywhere,
//! better across collections) and leave-one-collection-out.

use super::StageArgs;
use anyhow::{bail, Context, Result};
use clap::Args;
use rayon::prelude::*;
use serde::Serialize;
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::ExitCode;
use wdd::baselines;
use wdd::combine::Combination;
use wdd::curve::{Axis, Curve, DistanceKind};
use wdd::embed::{EnergySelection, FilterKind, FilterParams};
use wdd::pipeline::{self, IngestOptions};
use wdd::retrieval::{self, DistanceMatrix};
use wdd::selection::{self, Interval, Scored};

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// One or more collections (each a folder, manifest CSV or file, as for `wdd ingest`):
    /// a table for each, one across them, the setting the selection rule picks and
    /// leave-one-collection-out.
    #[arg(required = true, num_args = 1..)]
    pub input: Vec<PathBuf>,
    /// `path,class` CSV (default: the collection's own classes; one input only).
    #[arg(long)]
    pub classes: Option<PathBuf>,
    /// Also sweep the filters' parameters: the wave energies in three bands (low, middle,
    /// high), the wave width `sigma` halved and doubled, and the heat filter's short and long
    /// halves of its time grid, each on every axis and distance (descriptor names such as
    /// `wave:band=0-32`, `heat:times=5-9`).
    #[arg(long)]
    pub sweep: bool,
    /// Seed of the bootstrap resamples (collection `i` uses `SEED + i`).
    #[arg(long, default_value_t = 0, value_name = "SEED")]
    pub bootstrap_seed: u64,
    /// Folder for bench-retrieval.md and bench-retrieval.json.
    #[arg(long, short, default_value = "bench-retrieval")]
    pub out: PathBuf,
    #[command(flatten)]
    pub store: super::ComputeStoreArgs,
    #[command(flatten)]
    pub stages: StageArgs,
}

/// One setting's scores on one collection, each with its bootstrap interval.
#[derive(Serialize, Clone)]
struct Row {
    descriptor: String,
    axis: String,
    distance: String,
    nn: Interval,
    ft: Interval,
    st: Interval,
    dunn: Interval,
    e: f64,
    dcg: f64,
}

/// A setting's name and matrix on one collection.
struct Setting {
    descriptor: String,
    axis: String,
    distance: String,
    matrix: DistanceMatrix,
    /// Whether the selection rule may pick it (curves and combinations; the baselines are
    /// shown beside them, not chosen).
    candidate: bool,
    /// All-pairs passes per mesh it needs (one per distinct filter): what the rule weighs
    /// against a gain.
    cost: u32,
}

impl Setting {
    fn name(&self) -> String {
        if self.axis == "-" {
            format!("{} {}", self.descriptor, self.distance)
        } else {
            format!("{} {} {}", self.descriptor, self.axis, self.distance)
        }
    }
}

/// A filter with its parameters: what a row's descriptor names.
#[derive(Clone, Debug)]
pub(super) struct Filter {
    /// The filter's name, with the swept parameter after a colon (`wave:band=0-32`).
    pub name: String,
    /// What the embedding is computed with.
    pub params: FilterParams,
}

impl Filter {
    /// `kind` with the configuration's parameters, named by the kind alone.
    pub(super) fn plain(kind: FilterKind, cfg: &wdd::config::Config) -> Filter {
        Filter {
            name: kind.name().into(),
            params: FilterParams {
                filter: kind,
                ..cfg.embedding.clone()
            },
        }
    }
}

/// The filters `--sweep` adds, from the configuration's parameters: the wave energies in
/// thirds (low, middle and high frequencies), the wave width halved and doubled, and the
/// heat times in halves (short times weigh fine detail, long times the coarse shape). Each is
/// scale-free: bands of index lists that are themselves spread over the mesh's own spectrum.
fn sweep(cfg: &wdd::config::Config) -> Vec<Filter> {
    let mut out = Vec::new();
    let wave = Filter::plain(FilterKind::Wave, cfg);
    let e = cfg.embedding.wave.n_energies;
    if e >= 3 {
        for (from, to) in [(0, e / 3 - 1), (e / 3, 2 * e / 3 - 1), (2 * e / 3, e - 1)] {
            let mut f = wave.clone();
            f.params.wave.selection = EnergySelection::Band { from, to };
            f.name = format!("wave:band={from}-{to}");
            out.push(f);
        }
    }
    for factor in [0.5, 2.0] {
        let mut f = wave.clone();
        f.params.wave.sigma_factor *= factor;
        f.name = format!("wave:sigma={}", f.params.wave.sigma_factor);
        out.push(f);
    }
    let heat = Filter::plain(FilterKind::Heat, cfg);
    let n = match cfg.embedding.heat.times.len() {
        0 => cfg.embedding.heat.n_times,
        n => n,
    };
    if n >= 2 {
        for (from, to) in [(0, n / 2 - 1), (n / 2, n - 1)] {
            let mut f = heat.clone();
            f.params.heat.subset = EnergySelection::Band { from, to };
            f.name = format!("heat:times={from}-{to}");
            out.push(f);
        }
    }
    out
}

/// All-pairs passes per mesh a combination needs: one per distinct filter of its weighted
/// curve parts (`heat` and `heatw` share the heat filter's histogram, `wave` and `wavew` the
/// wave filter's); ShapeDNA, D2 and the heat signatures need none.
fn passes(c: &Combination) -> u32 {
    let mut filters: Vec<FilterKind> = wdd::combine::CURVE_PARTS
        .iter()
        .zip(c.weights)
        .filter(|(_, w)| *w > 0.0)
        .map(|(p, _)| p.0)
        .collect();
    filters.sort_by_key(|f| f.name());
    filters.dedup();
    filters.len() as u32
}

/// `n` all-pairs passes, in words.
fn passes_per_mesh(n: u32) -> String {
    match n {
        1 => "one all-pairs pass per mesh".into(),
        n => format!("{n} all-pairs passes per mesh"),
    }
}

/// The weight grid of the combinations over [`wdd::combine::PARTS`]: each curve part 0 or 1,
/// each other part 0, 1/4, 1/2 or 1, at least two parts weighted. A common factor changes no
/// ranking, so the grid holds each ratio it can express once.
fn weight_grid() -> Vec<Combination> {
    use wdd::combine::{CURVE_PARTS, N_PARTS};
    const STEPS: [f64; 4] = [0.0, 0.25, 0.5, 1.0];
    let curves = CURVE_PARTS.len();
    let others = N_PARTS - curves;
    let mut out = Vec::new();
    for on in 0..1usize << curves {
        for step in 0..STEPS.len().pow(others as u32) {
            let mut weights = [0.0; N_PARTS];
            for (k, w) in weights.iter_mut().enumerate() {
                *w = if k < curves {
                    ((on >> k) & 1) as f64
                } else {
                    STEPS[step / STEPS.len().pow((k - curves) as u32) % STEPS.len()]
                };
            }
            if weights.iter().filter(|&&v| v > 0.0).count() >= 2 {
                out.push(Combination { weights });
            }
        }
    }
    out
}

/// One collection's settings (the 48 curve settings, the baselines, the combinations).
struct Collection {
    name: String,
    labels: Vec<String>,
    classes: Vec<String>,
    settings: Vec<Setting>,
    seconds: f64,
}

/// The reference of the selection rule: the paper's setting.
const PAPER: (&str, &str, &str) = ("wave", "zscore", "frechet");

fn fmt(i: &Interval) -> String {
    format!("{:.3} [{:.3}, {:.3}]", i.value, i.lo, i.hi)
}

pub fn run(a: BenchArgs) -> Result<ExitCode> {
    if a.classes.is_some() && a.input.len() > 1 {
        bail!("--classes applies to one input; give each collection its own classes.csv");
    }
    let mut cfg = a.stages.config()?;
    a.store.apply(&mut cfg.pipeline);
    let cache = a.store.open(&cfg)?;
    let opts = IngestOptions::default();
    super::on_interrupt(&opts)?;
    let mut collections = Vec::new();
    for input in &a.input {
        match collection(&a, input, &cfg, &cache, &opts)? {
            Some(c) => collections.push(c),
            None => return Ok(ExitCode::from(super::exit::INTERRUPTED)),
        }
    }
    // Every collection has the same settings in the same order.
    let names: Vec<String> = collections[0].settings.iter().map(Setting::name).collect();
    let reference = collections[0]
        .settings
        .iter()
        .position(|s| (s.descriptor.as_str(), s.axis.as_str(), s.distance.as_str()) == PAPER)
        .expect("the paper's setting is one of the curve settings");
    let draws: Vec<Vec<Vec<usize>>> = collections
        .iter()
        .enumerate()
        .map(|(i, c)| selection::draws(c.labels.len(), a.bootstrap_seed + i as u64))
        .collect();
    // scored[setting][collection]
    let scored: Vec<Vec<Scored>> = (0..names.len())
        .into_par_iter()
        .map(|s| {
            collections
                .iter()
                .map(|c| Scored::new(&c.settings[s].matrix, &c.classes))
                .collect()
        })
        .collect();
    let mut md = String::new();
    let mut json_collections = Vec::new();
    for (ci, c) in collections.iter().enumerate() {
        let rows: Vec<Row> = c
            .settings
            .par_iter()
            .enumerate()
            .map(|(si, st)| {
                let iv = selection::intervals(&scored[si][ci], &draws[ci]);
                let e = retrieval::evaluate(&st.matrix, &c.classes);
                Row {
                    descriptor: st.descriptor.clone(),
                    axis: st.axis.clone(),
                    distance: st.distance.clone(),
                    nn: iv[0],
                    ft: iv[1],
                    st: iv[2],
                    dunn: iv[3],
                    e: e.all.e,
                    dcg: e.all.dcg,
                }
            })
            .collect();
        md.push_str(&format!(
            "## {} ({} meshes, {} classes; k = {}; {:.0} s)\n\nScores on the whole collection, with 95 % bootstrap intervals over queries ({} resamples, seed {}).\n\n| descriptor | axis | distance | NN | FT | ST | Dunn | E | DCG |\n|---|---|---|---|---|---|---|---|---|\n",
            c.name,
            c.labels.len(),
            c.classes.iter().collect::<std::collections::BTreeSet<_>>().len(),
            cfg.eigen.k,
            c.seconds,
            selection::RESAMPLES,
            a.bootstrap_seed + ci as u64
        ));
        for r in &rows {
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.3} |\n",
                r.descriptor,
                r.axis,
                r.distance,
                fmt(&r.nn),
                fmt(&r.ft),
                fmt(&r.st),
                fmt(&r.dunn),
                r.e,
                r.dcg
            ));
        }
        md.push('\n');
        json_collections.push(serde_json::json!({
            "name": c.name, "meshes": c.labels.len(), "seed": a.bootstrap_seed + ci as u64, "rows": rows,
        }));
    }
    // The rule over the curve settings and combinations (the baselines are shown, not chosen).
    let curve_settings: Vec<usize> = (0..names.len())
        .filter(|&s| collections[0].settings[s].candidate)
        .collect();
    let candidates: Vec<Vec<Scored>> = curve_settings.iter().map(|&s| scored[s].clone()).collect();
    let ref_in = curve_settings.iter().position(|&s| s == reference).unwrap();
    let cost: Vec<u32> = curve_settings
        .iter()
        .map(|&s| collections[0].settings[s].cost)
        .collect();
    let (pick, standings) = selection::choose(&candidates, ref_in, &draws, &cost);
    let loco = selection::leave_one_out(&candidates, ref_in, &draws, &cost);
    let mean = |s: usize, m: usize| {
        scored[s].iter().map(|x| x.full()[m]).sum::<f64>() / collections.len() as f64
    };
    let min = |s: usize, m: usize| {
        scored[s]
            .iter()
            .map(|x| x.full()[m])
            .fold(f64::INFINITY, f64::min)
    };
    md.push_str(&format!(
        "## Across the {} collections\n\nMean (and worst) over collections; gain: the paired `(NN + FT + ST) / 3` gain over the paper's setting ({}), averaged over collections, with its interval; not worse: on how many collections no score is significantly below the paper's; passes: all-pairs passes per mesh, the cost the rule weighs.\n\n| setting | NN | FT | ST | Dunn | gain | not worse | passes |\n|---|---|---|---|---|---|---|---|\n",
        collections.len(),
        names[reference]
    ));
    for s in 0..names.len() {
        let standing = curve_settings
            .iter()
            .position(|&x| x == s)
            .map(|i| &standings[i]);
        let (gain, nw) = match standing {
            Some(st) => (
                fmt(&st.mean_gain),
                format!(
                    "{}/{}",
                    st.not_worse.iter().filter(|&&b| b).count(),
                    collections.len()
                ),
            ),
            None => ("-".into(), "-".into()),
        };
        md.push_str(&format!(
            "| {} | {:.3} ({:.3}) | {:.3} ({:.3}) | {:.3} ({:.3}) | {:.3} ({:.3}) | {gain} | {nw} | {} |\n",
            names[s],
            mean(s, 0),
            min(s, 0),
            mean(s, 1),
            min(s, 1),
            mean(s, 2),
            min(s, 2),
            mean(s, 3),
            min(s, 3),
            collections[0].settings[s].cost,
        ));
    }
    let chosen = curve_settings[pick];
    // The qualifier of largest gain, when the cost rule passed over it.
    let best = selection::best_qualifier(&standings, ref_in).filter(|&b| b != pick);
    md.push_str(&format!(
        "\n**The rule picks: {}**{}\n",
        names[chosen],
        match best {
            _ if chosen == reference => {
                " (no setting is not worse on every collection and better across them)".into()
            }
            Some(b) => format!(
                " ({}): {}, of the largest gain ({:+.4} against {:+.4}), needs {} and is not \
                 significantly better",
                passes_per_mesh(cost[pick]),
                names[curve_settings[b]],
                standings[b].mean_gain.value,
                standings[pick].mean_gain.value,
                passes_per_mesh(cost[b])
            ),
            None => String::new(),
        }
    ));
    let mut loco_rows = Vec::new();
    if collections.len() > 1 {
        md.push_str("\n## Leave one collection out\n\nThe setting the rule picks on the other collections, scored on the one left out, beside the paper's setting there.\n\n| left out | picked on the others | its NN | its FT | its ST | paper NN | paper FT | paper ST |\n|---|---|---|---|---|---|---|---|\n");
        for (ci, &p) in loco.iter().enumerate() {
            let s = curve_settings[p];
            let (x, y) = (scored[s][ci].full(), scored[reference][ci].full());
            md.push_str(&format!(
                "| {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
                collections[ci].name, names[s], x[0], x[1], x[2], y[0], y[1], y[2]
            ));
            loco_rows.push(serde_json::json!({
                "left_out": collections[ci].name, "picked": names[s],
                "scores": x, "paper": y,
            }));
        }
    }
    std::fs::create_dir_all(&a.out)?;
    std::fs::write(a.out.join("bench-retrieval.md"), &md)?;
    let standings_json: Vec<_> = curve_settings
        .iter()
        .zip(&standings)
        .zip(&cost)
        .map(|((&s, st), c)| serde_json::json!({"setting": names[s], "standing": st, "passes": c}))
        .collect();
    std::fs::write(
        a.out.join("bench-retrieval.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "k": cfg.eigen.k, "resamples": selection::RESAMPLES, "reference": names[reference],
            "collections": json_collections, "standings": standings_json,
            "picked": names[chosen], "leave_one_out": loco_rows,
        }))? + "\n",
    )?;
    outln!("{}", md.trim_end());
    eprintln!("written to {}", a.out.display());
    Ok(ExitCode::SUCCESS)
}

/// Every setting's matrix on one collection; `None` when interrupted.
fn collection(
    a: &BenchArgs,
    input: &std::path::Path,
    cfg: &wdd::config::Config,
    cache: &wdd::cache::Cache,
    opts: &IngestOptions,
) -> Result<Option<Collection>> {
    let (inputs, _) = wdd::inputs::list(input)?;
    let class_map = super::eval::class_map(a.classes.as_deref(), &inputs)?;
    let inputs: Vec<_> = inputs
        .into_iter()
        .filter(|i| class_map.contains_key(&i.name))
        .collect();
    if inputs.len() < 2 {
        bail!(
            "{}: need at least two meshes with classes (give --classes or a folder with classes.csv)",
            input.display()
        );
    }
    let t0 = std::time::Instant::now();
    let mut filters: Vec<Filter> = [
        FilterKind::Wave,
        FilterKind::Commute,
        FilterKind::Biharmonic,
        FilterKind::Heat,
    ]
    .into_iter()
    .map(|k| Filter::plain(k, cfg))
    .collect();
    if a.sweep {
        filters.extend(sweep(cfg));
    }
    let mut each = Vec::new();
    for filter in &filters {
        for axis in Axis::ALL {
            each.push((filter.clone(), axis));
        }
    }
    let Some(curves) = curves_for(&inputs, &each, cfg, cache, opts)? else {
        return Ok(None);
    };
    let labels: Vec<String> = inputs
        .iter()
        .map(|i| i.name.clone())
        .filter(|n| curves.iter().all(|m| m.contains_key(n)))
        .collect();
    let classes: Vec<String> = labels.iter().map(|l| class_map[l].clone()).collect();
    let mut settings = Vec::new();
    for ((filter, axis), map) in each.iter().zip(&curves) {
        let cs: Vec<Curve> = labels.iter().map(|l| map[l].clone()).collect();
        for kind in DistanceKind::ALL {
            settings.push(Setting {
                descriptor: filter.name.clone(),
                axis: axis.name().into(),
                distance: kind.name().into(),
                matrix: retrieval::matrix(labels.clone(), &cs, kind, cfg.curve.ground),
                candidate: true,
                cost: 1,
            });
        }
    }
    let b = baseline_matrices(&labels, &inputs, cfg, cache)?;
    let baseline = |descriptor: &str, distance: &str, matrix| Setting {
        descriptor: descriptor.into(),
        axis: "-".into(),
        distance: distance.into(),
        matrix,
        candidate: false,
        cost: 0,
    };
    settings.push(baseline("shapedna", "euclidean", b.dna_euclidean));
    settings.push(baseline("shapedna", "log", b.dna));
    settings.push(baseline("d2", "l1", b.d2));
    settings.push(baseline("hks", "w1", b.hks));
    // Combinations of curves and baselines, each part over its median on this collection.
    let part = |(d, x, k): (&str, &str, &str)| {
        &settings
            .iter()
            .find(|s| (s.descriptor.as_str(), s.axis.as_str(), s.distance.as_str()) == (d, x, k))
            .expect("every part is a setting")
            .matrix
    };
    let parts: [&DistanceMatrix; wdd::combine::N_PARTS] =
        std::array::from_fn(|k| match wdd::combine::CURVE_PARTS.get(k) {
            Some(&(f, x, d)) => part((f.name(), x.name(), d.name())),
            None => part(match k {
                wdd::combine::DNA => ("shapedna", "-", "log"),
                wdd::combine::D2 => ("d2", "-", "l1"),
                _ => ("hks", "-", "w1"),
            }),
        });
    let mut combined = Vec::new();
    for c in weight_grid() {
        let matrix = c
            .apply(parts)
            .with_context(|| format!("{}: combining {c}", input.display()))?;
        combined.push(Setting {
            descriptor: "combined".into(),
            axis: "-".into(),
            distance: c.to_string(),
            matrix,
            candidate: true,
            cost: passes(&c),
        });
    }
    // With --sweep, the default combination with each swept curve (mean axis, W1) in place
    // of its filter's part, and beside it.
    let mut swept = Vec::new();
    for f in filters.iter().filter(|f| f.name.contains(':')) {
        let m = part((
            f.name.as_str(),
            Axis::Mean.name(),
            DistanceKind::Wasserstein.name(),
        ));
        let picked = Combination::PICKED;
        let own = match f.params.filter {
            FilterKind::Heat => "heatw",
            _ => "wavew",
        };
        let slot = wdd::combine::PARTS.iter().position(|p| *p == own).unwrap();
        let mut instead = parts;
        instead[slot] = m;
        let mut beside: Vec<(&DistanceMatrix, f64)> =
            parts.into_iter().zip(picked.weights).collect();
        beside.push((m, 1.0));
        for (name, matrix, cost) in [
            (
                format!("{picked}[{}={}]", wdd::combine::PARTS[slot], f.name),
                picked.apply(instead),
                passes(&picked),
            ),
            (
                format!("{picked}+{}", f.name),
                wdd::combine::combine(&beside),
                passes(&picked) + 1,
            ),
        ] {
            swept.push(Setting {
                descriptor: "combined".into(),
                axis: "-".into(),
                matrix: matrix.with_context(|| format!("{}: combining {name}", input.display()))?,
                distance: name,
                candidate: true,
                cost,
            });
        }
    }
    settings.extend(combined);
    settings.extend(swept);
    Ok(Some(Collection {
        name: input.display().to_string(),
        labels,
        classes,
        settings,
        seconds: t0.elapsed().as_secs_f64(),
    }))
}

/// Each curve setting's curves of `inputs` by mesh name, through the cache (one ingest per
/// setting, eigenpairs shared), with a progress bar; `None` when interrupted. A mesh that
/// fails is reported and left out of that setting.
pub(super) fn curves_for(
    inputs: &[wdd::inputs::Input],
    each: &[(Filter, Axis)],
    cfg: &wdd::config::Config,
    cache: &wdd::cache::Cache,
    opts: &IngestOptions,
) -> Result<Option<Vec<HashMap<String, Curve>>>> {
    let bar = super::progress((each.len() * inputs.len()) as u64, "curves");
    let mut curves = Vec::new();
    for (filter, axis) in each {
        let axis = *axis;
        let mut c = cfg.clone();
        c.embedding = filter.params.clone();
        c.curve.axis = axis;
        // Each setting's curve is all this needs: the records need not carry parts.
        c.collection.descriptor = "curve".into();
        let mut got = HashMap::new();
        let s = pipeline::ingest(inputs.to_vec(), &c, cache, opts, |r| {
            if let Some(b) = &bar {
                b.set_message(format!("{} {}", filter.name, axis.name()));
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
                "wdd: interrupted during {} {} ({} of {} settings done; their artifacts are \
                 cached)",
                filter.name,
                axis.name(),
                curves.len(),
                each.len()
            );
            return Ok(None);
        }
        if curves.is_empty() {
            if let Some(w) = s.mixed_sampling(c.histogram.weights) {
                let w = format!("wdd: warning: {w}");
                match &bar {
                    Some(b) => b.println(w),
                    None => eprintln!("{w}"),
                }
            }
        }
        let computed: usize = s.stages.values().map(|c| c.computed).sum();
        let line = format!(
            "{:>16} {:?}: {} curves, {} artifacts computed, {:.1}s",
            filter.name,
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
        curves.push(got);
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(Some(curves))
}

/// The baselines' matrices of the meshes `labels`, from the cached meshes and spectra.
pub(super) struct Baselines {
    /// ShapeDNA by its log spectrum: the combinations' `dna` part.
    pub dna: DistanceMatrix,
    /// ShapeDNA by the Euclidean distance, as its authors compare it.
    pub dna_euclidean: DistanceMatrix,
    /// D2 by L1.
    pub d2: DistanceMatrix,
    /// The heat-signature distribution by the sum of its Wasserstein-1 distances.
    pub hks: DistanceMatrix,
}

/// The ShapeDNA (log spectrum and Euclidean) and D2 (L1) matrices of the meshes `labels`,
/// from the cached meshes and spectra.
pub(super) fn baseline_matrices(
    labels: &[String],
    inputs: &[wdd::inputs::Input],
    cfg: &wdd::config::Config,
    cache: &wdd::cache::Cache,
) -> Result<Baselines> {
    let by_name: HashMap<&str, &wdd::inputs::Input> =
        inputs.iter().map(|i| (i.name.as_str(), i)).collect();
    let arts: Vec<pipeline::ShapeArtifacts> = labels
        .iter()
        .map(|l| {
            pipeline::shape_artifacts(by_name[l.as_str()], cfg, cache).with_context(|| l.clone())
        })
        .collect::<Result<_>>()?;
    let dna: Vec<Vec<f64>> = arts
        .iter()
        .map(|s| baselines::shape_dna(&s.eigenvalues, s.n_zero, s.area))
        .collect();
    let d2p = baselines::D2Params::default();
    let d2: Vec<Vec<f64>> = arts
        .par_iter()
        .map(|s| baselines::d2(&s.mesh, &d2p))
        .collect();
    let hks: Vec<&[f64]> = arts.iter().map(|s| s.hks.as_slice()).collect();
    let dna: Vec<&[f64]> = dna.iter().map(Vec::as_slice).collect();
    let d2: Vec<&[f64]> = d2.iter().map(Vec::as_slice).collect();
    Ok(Baselines {
        dna: wdd::combine::dna_matrix(labels, &dna),
        dna_euclidean: wdd::combine::dna_euclidean_matrix(labels, &dna),
        d2: wdd::combine::d2_matrix(labels, &d2),
        hks: wdd::combine::hks_matrix(labels, &hks),
    })
}
