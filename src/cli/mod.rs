//! The command line: argument parsing, the stage flags shared by every subcommand, logging, and
//! the one place where errors become messages and exit codes. One file per subcommand.

/// `println!` that hands a write error back with `?` instead of panicking, so that a closed
/// pipe (`wdd ... | head`) ends the command quietly (see [`main`]).
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($t)*)?
    }};
}

mod bench_retrieval;
mod cache;
mod collect;
mod compare;
mod curve;
mod demo;
mod eval;
mod ingest;
mod knn;
mod matrix;
mod output;
#[cfg(feature = "plot")]
mod plot;
mod retrieve;
mod spectrum;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;
use wdd::config::Config;
use wdd::curve::{Axis, DistanceKind};
use wdd::embed::{EnergySelection, FilterKind};
use wdd::histogram::PairMode;
use wdd::operators::{LaplacianKind, MassKind};

/// Spectral distance distribution curves (wdd) and their Fréchet distances.
#[derive(Parser, Debug)]
#[command(name = "wdd", version, about, propagate_version = true)]
pub struct Cli {
    /// More log output on stderr (-v info, -vv debug); WDD_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Worker threads (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The distribution curve of one mesh (JSON on stdout, or --out FILE.json|FILE.csv).
    Curve(curve::CurveArgs),
    /// The distance between two meshes or curve files (a bare number on the last line).
    Compare(compare::CompareArgs),
    /// The smallest generalised eigenvalues of a mesh's Laplacian.
    Spectrum(spectrum::SpectrumArgs),
    /// A whole collection through the cached streaming pipeline (records as JSON lines).
    Ingest(ingest::IngestArgs),
    /// The all-pairs distance matrix of ingested curves (CSV or .npy), or one shard's rows.
    Matrix(matrix::MatrixArgs),
    /// Merges the shards of a run: records (and matrix), with what is missing or failed.
    Collect(collect::CollectArgs),
    /// Retrieval scores (NN, FT, ST, E, DCG), Dunn index and precision-recall of a matrix.
    Eval(eval::EvalArgs),
    /// Figures: curves by class, the distance heat map, precision-recall (SVG or PNG).
    #[cfg(feature = "plot")]
    Plot(plot::PlotArgs),
    /// Every filter x axis x distance, with NN/FT/ST/E/DCG and Dunn, plus ShapeDNA and D2.
    BenchRetrieval(bench_retrieval::BenchArgs),
    /// A collection's matrix by a combined descriptor (curves, ShapeDNA, D2), beside its parts.
    Retrieve(retrieve::RetrieveArgs),
    /// Inspect, verify or trim the artifact cache.
    Cache(cache::CacheArgs),
    /// Builds a small synthetic collection and compares its shapes (no input needed).
    Demo(demo::DemoArgs),
    /// Writes an index of ingested curves (.wddx) for fast exact nearest-curve queries.
    Index(knn::IndexArgs),
    /// The K curves nearest to a mesh or a curve, in an index or records, exactly.
    Query(knn::QueryArgs),
    /// The exact k-NN graph of a collection (CSV, or a SciPy sparse .npz).
    Knn(knn::KnnArgs),
    /// Many realistic curves made from ingested ones (records or an index), for benchmarks.
    SynthCurves(knn::SynthCurvesArgs),
}

/// Where the cache is (overriding `pipeline.toml`).
#[derive(Args, Debug, Clone, Default)]
pub struct StoreArgs {
    /// Cache: a folder, or an object-store URL (s3://bucket/prefix, gs://..., az://...,
    /// file:///folder); default from the config: `cache`.
    #[arg(long)]
    pub cache: Option<String>,
    /// With an object-store cache: the folder where fetched entries are kept (default
    /// `cache`).
    #[arg(long, value_name = "DIR")]
    pub local_cache: Option<String>,
}

/// The cache of a command that computes artifacts: [`StoreArgs`], or none at all.
#[derive(Args, Debug, Clone, Default)]
pub struct ComputeStoreArgs {
    #[command(flatten)]
    pub store: StoreArgs,
    /// Keep nothing: compute every artifact, read and write no cache.
    #[arg(long, conflicts_with_all = ["cache", "local_cache"])]
    pub no_cache: bool,
}

impl ComputeStoreArgs {
    /// Applies the flags to the pipeline parameters.
    pub fn apply(&self, p: &mut wdd::config::PipelineParams) {
        self.store.apply(p);
    }

    /// Opens the cache of `cfg` (the configuration with these flags applied), keyed by its
    /// secret, or none with `--no-cache`.
    pub fn open(&self, cfg: &wdd::config::Config) -> Result<wdd::cache::Cache> {
        if self.no_cache {
            return Ok(wdd::cache::Cache::none());
        }
        open_cache(&cfg.pipeline, &cfg.cache)
    }
}

impl StoreArgs {
    /// Applies the flags to the pipeline parameters.
    pub fn apply(&self, p: &mut wdd::config::PipelineParams) {
        if let Some(c) = &self.cache {
            p.cache = c.clone();
        }
        if let Some(l) = &self.local_cache {
            p.local_cache = l.clone();
        }
    }
}

impl StoreArgs {
    /// Opens the cache these flags name (the defaults otherwise), keyed by the secret of
    /// `$WDD_CACHE_SECRET_FILE`, for commands without stage parameters.
    pub fn open(&self) -> Result<wdd::cache::Cache> {
        let mut p = wdd::config::PipelineParams::default();
        self.apply(&mut p);
        open_cache(&p, &Default::default())
    }
}

/// Opens the cache the parameters name, keyed by the secret they (or the environment) name:
/// a secret file that is named but unusable is an error, never a fallback to plain entries.
pub fn open_cache(
    p: &wdd::config::PipelineParams,
    trust: &wdd::config::CacheParams,
) -> Result<wdd::cache::Cache> {
    let secret = trust.secret().context("reading the cache secret")?;
    Ok(wdd::cache::Cache::at(&p.cache, &p.local_cache)
        .context("opening the cache")?
        .with_secret(secret))
}

/// Which share of a collection this process takes, and the run it belongs to.
#[derive(Args, Debug, Clone, Default)]
pub struct ShardArgs {
    /// Stores this process's plan, records or matrix rows in the cache's store under a run
    /// name, for `wdd collect NAME`.
    #[arg(long, value_name = "NAME")]
    pub run: Option<String>,
    /// This process's shard, I/N (0 <= I < N). With --run and no --shard, taken from the
    /// scheduler: SLURM_ARRAY_TASK_ID/COUNT, or JOB_COMPLETION_INDEX with --shards N.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<wdd::shard::Shard>,
    /// The number of shards when the scheduler gives only the index (default: $WDD_SHARDS).
    #[arg(long, value_name = "N")]
    pub shards: Option<u32>,
}

impl ShardArgs {
    /// The shard: given, from the scheduler's variables (only with --run), or the whole.
    pub fn resolve(&self) -> Result<wdd::shard::Shard> {
        if let Some(r) = &self.run {
            wdd::run::check_name(r)?;
        }
        if let Some(s) = self.shard {
            if self.shards.is_some_and(|n| n != s.count) {
                anyhow::bail!("--shard {s} and --shards {} disagree", self.shards.unwrap());
            }
            return Ok(s);
        }
        let count = match self.shards {
            Some(n) => Some(n),
            None => match std::env::var("WDD_SHARDS") {
                Ok(v) => Some(
                    v.trim()
                        .parse()
                        .with_context(|| format!("WDD_SHARDS={v:?} is not a count"))?,
                ),
                Err(_) => None,
            },
        };
        if count == Some(0) {
            anyhow::bail!("the number of shards must be at least 1");
        }
        if self.run.is_some() {
            if let Some(s) = wdd::shard::Shard::from_env(|k| std::env::var(k).ok(), count)? {
                return Ok(s);
            }
        }
        match count {
            Some(n) if n > 1 => anyhow::bail!(
                "{n} shards but no index: give --shard I/{n}, or run under a scheduler that sets \
                 JOB_COMPLETION_INDEX or SLURM_ARRAY_TASK_ID (with --run)"
            ),
            _ => Ok(wdd::shard::Shard::default()),
        }
    }
}

/// The flags of the first three stages (mesh, operators, eigenpairs): all `wdd spectrum`
/// uses.
#[derive(Args, Debug, Clone, Default)]
pub struct SpectralArgs {
    /// Parameter file (default: every parameter at its default).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Eigenpairs, zero modes included.
    #[arg(long)]
    pub k: Option<usize>,
    /// Mass matrix: barycentric or voronoi.
    #[arg(long)]
    pub mass: Option<MassKind>,
    /// Laplacian: cotan, robust (Sharp & Crane's, for non-manifold or badly triangulated
    /// meshes; point clouds always use it) or auto.
    #[arg(long)]
    pub laplacian: Option<LaplacianKind>,
    /// Refuse meshes whose estimated peak memory exceeds this: auto, unlimited, or a size
    /// such as 8GiB.
    #[arg(long, value_parser = wdd::budget::Budget::parse)]
    pub memory_budget: Option<wdd::budget::Budget>,
}

impl SpectralArgs {
    /// The configuration file (or defaults) with these flags applied, not yet validated.
    fn apply(&self) -> Result<Config> {
        let mut cfg = match &self.config {
            Some(p) => Config::load(p)?,
            None => Config::default(),
        };
        if let Some(k) = self.k {
            cfg.eigen.k = k;
        }
        if let Some(m) = self.mass {
            cfg.operators.mass = m;
        }
        if let Some(l) = self.laplacian {
            cfg.operators.laplacian = l;
        }
        if let Some(b) = self.memory_budget {
            cfg.pipeline.memory_budget = b;
        }
        Ok(cfg)
    }

    /// The validated configuration.
    pub fn config(&self) -> Result<Config> {
        let cfg = self.apply()?;
        cfg.validate().context("invalid parameters")?;
        Ok(cfg)
    }
}

/// Flags that override `pipeline.toml` for every stage.
#[derive(Args, Debug, Clone, Default)]
pub struct StageArgs {
    #[command(flatten)]
    pub spectral: SpectralArgs,
    /// A named setting applied before the other flags: `paper` (the paper's exact setting:
    /// wave filter, z-scored axis, Fréchet) or `default`.
    #[arg(long)]
    pub preset: Option<String>,
    /// What a collection is compared by: `curve`, or a combination such as
    /// `heatw+wavew+dna` (the default; `wdd ingest` records then carry its parts).
    #[arg(long)]
    pub descriptor: Option<String>,
    /// Spectral filter: wave, commute, biharmonic, heat.
    #[arg(long)]
    pub filter: Option<FilterKind>,
    /// Histogram bins (the curve has bins + 1 points).
    #[arg(long)]
    pub bins: Option<usize>,
    /// Curve x-axis: zscore (the paper), unit or mean (distances over their mean).
    #[arg(long)]
    pub axis: Option<Axis>,
    /// Wave filter: one energy, by index in 0..n_energies.
    #[arg(long, conflicts_with = "band")]
    pub energy: Option<usize>,
    /// Wave filter: a band of energies FROM:TO (inclusive indices).
    #[arg(long, value_parser = parse_band)]
    pub band: Option<(usize, usize)>,
    /// Wave filter: sigma factor (sigma = factor * log-span / E).
    #[arg(long)]
    pub sigma_factor: Option<f64>,
    /// Heat filter: diffusion times, comma-separated.
    #[arg(long, value_delimiter = ',')]
    pub heat_times: Option<Vec<f64>>,
    /// Sample pairs instead of visiting all (DKW bound from --eps and --alpha).
    #[arg(long)]
    pub sampled: bool,
    /// Sampled mode: CDF error bound.
    #[arg(long, default_value_t = 1e-3)]
    pub eps: f64,
    /// Sampled mode: probability the bound fails.
    #[arg(long, default_value_t = 1e-3)]
    pub alpha: f64,
    /// Sampled mode: seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Arithmetic of the exact all-pairs pass: f64 (reference) or f32 (F within 1e-4 of f64).
    #[arg(long)]
    pub precision: Option<wdd::histogram::Precision>,
    /// Build of the exact all-pairs pass: auto (the fastest this processor runs), portable,
    /// avx2, avx512 or amx; one the processor lacks is an error. Every build gives the same
    /// counts, so this changes no result and no cache key.
    #[arg(long)]
    pub kernel: Option<wdd::histogram::KernelChoice>,
    /// What each vertex pair weighs: vertex (each pair once, the paper's) or area (the
    /// product of the two lumped masses: the same distribution for any sampling of a surface,
    /// a mesh and a point cloud of it alike; with exact pairs one more pass).
    #[arg(long)]
    pub pair_weights: Option<wdd::histogram::PairWeights>,
    /// Fail a mesh with degenerate input (k cut, several components, no distance spread)
    /// instead of warning; for nightly jobs.
    #[arg(long)]
    pub strict: bool,
}

fn parse_band(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s.split_once(':').ok_or("expected FROM:TO")?;
    Ok((
        a.trim().parse().map_err(|_| format!("bad FROM in {s:?}"))?,
        b.trim().parse().map_err(|_| format!("bad TO in {s:?}"))?,
    ))
}

impl StageArgs {
    /// The configuration: the file (or defaults), then these flags, validated.
    pub fn config(&self) -> Result<Config> {
        let mut cfg = self.spectral.apply()?;
        if let Some(p) = &self.preset {
            cfg.apply_preset(p)?;
        }
        if let Some(d) = &self.descriptor {
            cfg.collection.descriptor = d.clone();
        }
        if let Some(f) = self.filter {
            cfg.embedding.filter = f;
        }
        if let Some(b) = self.bins {
            cfg.histogram.bins = b;
        }
        if let Some(a) = self.axis {
            cfg.curve.axis = a;
        }
        if let Some(index) = self.energy {
            cfg.embedding.wave.selection = EnergySelection::Single { index };
        }
        if let Some((from, to)) = self.band {
            cfg.embedding.wave.selection = EnergySelection::Band { from, to };
        }
        if let Some(s) = self.sigma_factor {
            cfg.embedding.wave.sigma_factor = s;
        }
        if let Some(t) = &self.heat_times {
            cfg.embedding.heat.times = t.clone();
        }
        if let Some(p) = self.precision {
            cfg.histogram.precision = p;
        }
        if let Some(k) = self.kernel {
            cfg.histogram.kernel = k;
        }
        if let Some(w) = self.pair_weights {
            cfg.histogram.weights = w;
        }
        if self.strict {
            cfg.pipeline.strict = true;
        }
        if self.sampled {
            cfg.histogram.pairs = PairMode::Sampled {
                eps: self.eps,
                alpha: self.alpha,
                seed: self.seed,
                range: Default::default(),
            };
        }
        cfg.validate().context("invalid parameters")?;
        Ok(cfg)
    }
}

fn init_logging(verbose: u8) {
    use tracing_subscriber::EnvFilter;
    let default = match verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = EnvFilter::try_from_env("WDD_LOG").unwrap_or_else(|_| EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// The exit codes a nightly job can act on (documented in the README, each asserted by a
/// test in `tests/exit_codes.rs`).
pub mod exit {
    /// Everything asked for was done.
    pub const OK: u8 = 0;
    /// The command finished, but some items failed: bad meshes, missing shards, cache entries
    /// that failed verification, warnings under `--strict`.
    pub const FAILED_ITEMS: u8 = 1;
    /// Usage or fatal error: nothing useful ran (a missing input, a bad flag, an unusable
    /// cache). Clap's own usage errors use it too.
    pub const FATAL: u8 = 2;
    /// Stopped by Ctrl-C (SIGINT) or SIGTERM.
    pub const INTERRUPTED: u8 = 130;
}

/// An error that ends a command whose items failed (exit 1) rather than one that could not
/// start (exit 2): a single-mesh command whose mesh is rejected, for instance.
#[derive(Debug)]
pub struct ItemFailed(pub String);

impl std::fmt::Display for ItemFailed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ItemFailed {}

/// Marks `e` as the failure of an item (exit 1), keeping its message.
pub fn item_failed(e: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(ItemFailed(message(&e.into())))
}

/// The error's chain on one line, each cause once: a cause whose text the message already
/// holds (an `io::Error` shown by its wrapper and again as its source) is not repeated.
pub fn message(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if text.is_empty() || out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

/// Installs the Ctrl-C (and SIGTERM) handler of a long command: the first stop sets `stop`,
/// asks the long loops to stop ([`wdd::cancel`]) and says what `what` says will happen; a
/// second one exits at once with 130 (cache entries are written atomically, so nothing is
/// left half-written). Every command that runs for long installs it through here.
pub fn on_stop(
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    what: impl Fn() -> String + Send + 'static,
) -> Result<()> {
    use std::sync::atomic::Ordering;
    ctrlc::set_handler(move || {
        if stop.swap(true, Ordering::SeqCst) {
            std::process::exit(exit::INTERRUPTED.into());
        }
        wdd::cancel::request();
        eprintln!("\nwdd: stopping: {} (Ctrl-C again to quit now)", what());
    })
    .context("installing the Ctrl-C handler")
}

/// [`on_stop`] for a pipeline run: it says how many meshes are in flight; they stop at their
/// next step, keeping every finished artifact.
pub fn on_interrupt(opts: &wdd::pipeline::IngestOptions) -> Result<()> {
    let o = opts.clone();
    on_stop(opts.stop.clone(), move || {
        format!(
            "{} meshes in flight are stopped at their next step",
            o.in_flight()
        )
    })
}

/// Prints a mesh's warnings, or under `--strict` fails with them (exit 1).
pub fn report_warnings(
    path: &std::path::Path,
    warnings: &[wdd::degenerate::Warning],
    strict: bool,
) -> Result<()> {
    if strict && !warnings.is_empty() {
        return Err(item_failed(anyhow::anyhow!(
            "{}: strict: {}",
            path.display(),
            warnings
                .iter()
                .map(|w| w.to_string())
                .collect::<Vec<_>>()
                .join("; ")
        )));
    }
    for w in warnings {
        eprintln!("wdd: warning: {}: {w}", path.display());
    }
    Ok(())
}

/// The progress bar of a long command, `total` items of `unit`: drawn on stderr when it is a
/// terminal, `None` otherwise (logs and redirected runs get one line per item instead).
pub fn progress(total: u64, unit: &str) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    std::io::stderr().is_terminal().then(|| {
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{bar:40}} {{pos}}/{{len}} {unit}  {{elapsed_precise}} (eta {{eta}})  {{msg}}"
            ))
            .expect("template"),
        );
        b
    })
}

/// Sizes the compute pool (rayon's global pool, which every stage runs on): the one place
/// the binary decides parallelism (`--threads`, else `pipeline.threads` for `ingest`; 0 means
/// one thread per core). The object store's two I/O threads are not compute.
pub fn compute_threads(n: usize) -> Result<()> {
    if n == 0 {
        return Ok(());
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global()
        .with_context(|| format!("starting {n} compute threads"))
}

/// Whether the error comes from writing to a closed pipe (`wdd ... | head`).
fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Parses the command line and runs it; the exit code and one error line are decided here.
pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    init_logging(cli.verbose);
    if let Some(t) = cli.threads {
        if let Err(e) = compute_threads(t) {
            eprintln!("wdd: error: {}", message(&e));
            return std::process::ExitCode::from(exit::FATAL);
        }
    }
    let threads_given = cli.threads.is_some();
    let result = match cli.command {
        Command::Curve(a) => curve::run(a),
        Command::Compare(a) => compare::run(a),
        Command::Spectrum(a) => spectrum::run(a),
        Command::Ingest(a) => ingest::run(a, threads_given),
        Command::Cache(a) => cache::run(a),
        Command::Matrix(a) => matrix::run(a),
        Command::Collect(a) => collect::run(a),
        Command::Eval(a) => eval::run(a),
        #[cfg(feature = "plot")]
        Command::Plot(a) => plot::run(a),
        Command::BenchRetrieval(a) => bench_retrieval::run(a),
        Command::Retrieve(a) => retrieve::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Index(a) => knn::index(a),
        Command::Query(a) => knn::query(a),
        Command::Knn(a) => knn::knn(a),
        Command::SynthCurves(a) => knn::synth_curves(a),
    };
    match result {
        Ok(code) => code,
        // The reader has gone: nothing more to say, and nothing went wrong here.
        Err(e) if is_broken_pipe(&e) => std::process::ExitCode::from(exit::OK),
        Err(e) => {
            eprintln!("wdd: error: {}", message(&e));
            let code = if e.downcast_ref::<ItemFailed>().is_some() {
                exit::FAILED_ITEMS
            } else {
                exit::FATAL
            };
            std::process::ExitCode::from(code)
        }
    }
}

impl std::str::FromStr for DistanceArg {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        s.parse::<DistanceKind>().map(DistanceArg)
    }
}

/// A curve distance given on the command line.
#[derive(Clone, Copy, Debug)]
pub struct DistanceArg(pub DistanceKind);
