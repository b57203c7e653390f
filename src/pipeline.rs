//! The pipeline runner: one mesh through every stage in order, with per-stage timings and an
//! error that says which stage failed. (Collections, channels and the cache build on this.)

use crate::config::Config;
use crate::curve::{self, Curve};
use crate::eigen::{self, Eigenbasis};
use crate::embed;
use crate::histogram;
use crate::mesh::{self, Mesh, MeshReport};
use crate::operators;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// The stages, in pipeline order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    /// Reading and cleaning the mesh.
    Mesh,
    /// `L` and `B`.
    Operators,
    /// Eigenpairs.
    Eigen,
    /// Filter and embedding.
    Embedding,
    /// Pair histogram.
    Histogram,
    /// CDF curve.
    Curve,
}

impl Stage {
    /// Every stage in order.
    pub const ALL: [Stage; 6] = [
        Stage::Mesh,
        Stage::Operators,
        Stage::Eigen,
        Stage::Embedding,
        Stage::Histogram,
        Stage::Curve,
    ];
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Mesh => "mesh",
            Stage::Operators => "operators",
            Stage::Eigen => "eigen",
            Stage::Embedding => "embedding",
            Stage::Histogram => "histogram",
            Stage::Curve => "curve",
        }
    }
}

/// A failure in one stage.
#[derive(Debug, thiserror::Error)]
pub enum WddError {
    /// Loading or validating the mesh.
    #[error(transparent)]
    Mesh(#[from] mesh::MeshError),
    /// Building operators.
    #[error("operators: {0}")]
    Operators(#[from] operators::OperatorError),
    /// Eigenpairs.
    #[error("eigen: {0}")]
    Eigen(#[from] eigen::EigenError),
    /// Filter weights.
    #[error("embedding: {0}")]
    Embedding(#[from] embed::FilterError),
    /// Pair histogram.
    #[error("histogram: {0}")]
    Histogram(#[from] histogram::HistogramError),
    /// The mesh would need more memory than the budget allows; refused before starting.
    #[error(
        "needs about {} for its eigenpairs ({n} vertices, k = {k}), more than the memory budget of {} \
         (pipeline.memory_budget / --memory-budget); raise the budget or lower eigen.k",
        crate::budget::human(*.need), crate::budget::human(*.budget)
    )]
    OverBudget {
        /// Vertices.
        n: usize,
        /// Eigenpairs asked for.
        k: usize,
        /// Estimated peak bytes.
        need: u64,
        /// Budget bytes.
        budget: u64,
    },
    /// A stop was asked for before or during this stage ([`crate::cancel`]).
    #[error("{} stage interrupted", .0.name())]
    Interrupted(Stage),
}

impl WddError {
    /// Whether the stage stopped because a stop was asked for ([`crate::cancel`]), rather
    /// than failed.
    pub fn is_interrupted(&self) -> bool {
        matches!(
            self,
            WddError::Eigen(eigen::EigenError::Lanczos(
                eigen::lanczos::LanczosError::Interrupted
            )) | WddError::Histogram(histogram::HistogramError::Interrupted)
                | WddError::Interrupted(_)
        )
    }

    /// The stage that failed.
    pub fn stage(&self) -> Stage {
        match self {
            WddError::Mesh(_) => Stage::Mesh,
            WddError::Operators(_) => Stage::Operators,
            WddError::Eigen(_) | WddError::OverBudget { .. } => Stage::Eigen,
            WddError::Embedding(_) => Stage::Embedding,
            WddError::Histogram(_) => Stage::Histogram,
            WddError::Interrupted(s) => *s,
        }
    }
}

/// Seconds spent per stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Loading and cleaning.
    pub mesh: f64,
    /// Operators.
    pub operators: f64,
    /// Eigenpairs (factorisation, Lanczos, certificate).
    pub eigen: f64,
    /// Embedding.
    pub embedding: f64,
    /// Histogram (both passes).
    pub histogram: f64,
}

/// Everything computed for one mesh.
pub struct Computed {
    /// Vertex count after clean-up.
    pub n_vertices: usize,
    /// Face count after clean-up.
    pub n_faces: usize,
    /// Surface area.
    pub area: f64,
    /// Degenerate triangles skipped by the operators.
    pub degenerate_triangles: usize,
    /// The eigenpairs.
    pub basis: Eigenbasis,
    /// Filter weights of the non-zero modes.
    pub weights: Vec<f64>,
    /// The curve.
    pub curve: Curve,
    /// Per-stage seconds.
    pub timings: Timings,
    /// The build of the exact pair pass that ran (`None` for sampled pairs).
    pub kernel: Option<histogram::Kernel>,
}

fn timed<T>(slot: &mut f64, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    *slot += t.elapsed().as_secs_f64();
    out
}

/// Loads a mesh file (stage 1) with its timing.
pub fn load(path: &Path, timings: &mut Timings) -> Result<(Mesh, MeshReport), WddError> {
    let _span = tracing::info_span!("mesh", path = %path.display()).entered();
    Ok(timed(&mut timings.mesh, || mesh::load(path))?)
}

/// Refuses a mesh of `n` vertices whose eigen stage would need more than the budget.
pub fn check_budget(n: usize, cfg: &Config) -> Result<(), WddError> {
    let need = crate::budget::eigen_peak(n, &cfg.eigen, cfg.eigen.k);
    match cfg.pipeline.memory_budget.bytes() {
        Some(budget) if need > budget => Err(WddError::OverBudget {
            n,
            k: cfg.eigen.k,
            need,
            budget,
        }),
        _ => Ok(()),
    }
}

/// Operators and eigenpairs of a mesh (stages 2 and 3), after the memory-budget check.
pub fn spectrum(
    mesh: &Mesh,
    cfg: &Config,
    timings: &mut Timings,
) -> Result<(operators::Operators, Eigenbasis), WddError> {
    check_budget(mesh.n_vertices(), cfg)?;
    let ops = timed(&mut timings.operators, || {
        operators::build(mesh, &cfg.operators)
    })?;
    let basis = timed(&mut timings.eigen, || eigen::solve(&ops, &cfg.eigen))?;
    tracing::info!(
        n = mesh.n_vertices(),
        k = basis.eigenvalues.len(),
        restarts = basis.stats.restarts,
        seconds = timings.eigen,
        "eigenpairs"
    );
    Ok((ops, basis))
}

/// Stages 4–6 from an eigenbasis.
pub fn curve_from_basis(
    basis: &Eigenbasis,
    cfg: &Config,
    timings: &mut Timings,
) -> Result<(Vec<f64>, Curve, Option<histogram::Kernel>), WddError> {
    let emb = timed(&mut timings.embedding, || {
        embed::embed(basis, &cfg.embedding)
    })?;
    let hist = timed(&mut timings.histogram, || {
        histogram::histogram(&emb, &cfg.histogram)
    })?;
    tracing::info!(
        pairs = hist.stats.n_pairs,
        seconds = timings.histogram,
        kernel = hist.kernel.map(|k| k.name()),
        "histogram"
    );
    Ok((
        emb.weights,
        curve::curve(&hist, cfg.curve.axis),
        hist.kernel,
    ))
}

/// Runs stages 2–6 on a loaded mesh.
pub fn compute(mesh: &Mesh, cfg: &Config, mut timings: Timings) -> Result<Computed, WddError> {
    let (ops, basis) = spectrum(mesh, cfg, &mut timings)?;
    let (weights, curve, kernel) = curve_from_basis(&basis, cfg, &mut timings)?;
    Ok(Computed {
        n_vertices: mesh.n_vertices(),
        n_faces: mesh.faces.len(),
        area: ops.area,
        degenerate_triangles: ops.degenerate_triangles,
        basis,
        weights,
        curve,
        timings,
        kernel,
    })
}

/// The curve of a mesh under the default parameters (a one-line library entry point).
pub fn wdd_curve(mesh: &Mesh) -> Result<Curve, WddError> {
    Ok(compute(mesh, &Config::default(), Timings::default())?.curve)
}

// ---------------------------------------------------------------------------------------
// Collections: stage threads over bounded channels, every artifact through the cache.
// ---------------------------------------------------------------------------------------

use crate::cache::{keys, Cache, Key, MeshArtifact, SourceIndex};
use crate::embed::Embedding;
use crate::histogram::PairHistogram;
use crate::inputs::Input;
use crate::operators::Operators;
use std::collections::{BTreeMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, RwLock};

/// The content addresses of one mesh's artifacts.
#[derive(Clone, Copy, Debug)]
pub struct Keys {
    /// The file's bytes and format.
    pub source: Key,
    /// Canonical geometry.
    pub mesh: Key,
    /// `L`, `B`.
    pub operators: Key,
    /// Eigenpairs.
    pub eigen: Key,
    /// Embedding.
    pub embedding: Key,
    /// Histogram.
    pub histogram: Key,
    /// Curve.
    pub curve: Key,
}

impl Keys {
    /// Derives the stage keys after the mesh from the parameters each stage depends on.
    pub fn derive(source: Key, mesh: Key, cfg: &Config) -> Keys {
        use crate::cache::Artifact;
        let operators = keys::derive(&mesh, Operators::STAGE, Operators::SCHEMA, &cfg.operators);
        let eigen = keys::derive(
            &operators,
            Eigenbasis::STAGE,
            Eigenbasis::SCHEMA,
            &cfg.eigen,
        );
        let embedding = keys::derive(
            &eigen,
            Embedding::STAGE,
            Embedding::SCHEMA,
            &cfg.embedding.effective(),
        );
        let histogram = keys::derive(
            &embedding,
            PairHistogram::STAGE,
            PairHistogram::SCHEMA,
            &cfg.histogram.effective(),
        );
        let curve = keys::derive(&histogram, Curve::STAGE, Curve::SCHEMA, &cfg.curve.axis);
        Keys {
            source,
            mesh,
            operators,
            eigen,
            embedding,
            histogram,
            curve,
        }
    }
}

/// The key of a file's bytes read as `format`.
pub fn source_key(bytes: &[u8], format: mesh::Format) -> Key {
    let mut h = blake3::Hasher::new();
    h.update(b"wdd-source-v1\0");
    h.update(format!("{format:?}").as_bytes());
    h.update(&[0]);
    h.update(bytes);
    h.finalize().into()
}

/// One mesh's line of output.
#[derive(Clone, Debug, Serialize)]
pub struct MeshRecord {
    /// Name (manifest path, or path relative to the input folder).
    pub path: String,
    /// Class, when known.
    pub class: Option<String>,
    /// `"ok"` or `"error"`.
    pub status: &'static str,
    /// Failing stage, for errors.
    pub stage: Option<Stage>,
    /// The failure, for errors.
    pub error: Option<String>,
    /// The mesh's content key (canonical geometry).
    pub key: Option<String>,
    /// The curve's key.
    pub curve_key: Option<String>,
    /// Vertices after clean-up.
    pub n_vertices: Option<usize>,
    /// Faces after clean-up.
    pub n_faces: Option<usize>,
    /// Filter name.
    pub filter: &'static str,
    /// Curve x-axis.
    pub axis: crate::curve::Axis,
    /// `"exact"` or `"sampled"`.
    pub mode: Option<String>,
    /// Hash of every result-affecting parameter ([`Config::params_hash`]).
    pub params_hash: String,
    /// Curve x values.
    pub x: Option<Vec<f64>>,
    /// Curve CDF values.
    #[serde(rename = "F")]
    pub f: Option<Vec<f64>>,
    /// What is unusual about this mesh's result ([`crate::degenerate`]); under
    /// `pipeline.strict` a mesh with warnings fails instead.
    pub warnings: Vec<crate::degenerate::Warning>,
    /// Stages computed for this mesh in this run (the rest came from the cache).
    pub computed: Vec<Stage>,
    /// The build of the exact pair pass, when this run computed the histogram.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kernel: Option<histogram::Kernel>,
}

/// Per-stage counts of a run.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StageCount {
    /// Artifacts computed.
    pub computed: usize,
    /// Artifacts taken from the cache (or not needed because a later one was cached).
    pub reused: usize,
    /// Seconds spent computing.
    pub seconds: f64,
}

/// A failed mesh.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Failure {
    /// Name.
    pub path: String,
    /// Stage.
    pub stage: Stage,
    /// Reason.
    pub reason: String,
}

/// What became of every input item; the four outcomes add up to `inputs`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    /// Items of the input: every listed mesh, plus every entry that lost one (a manifest row
    /// without a path, a dangling link) or was passed over (a symbolic-link loop).
    pub inputs: usize,
    /// Meshes with a curve.
    pub ok: usize,
    /// Meshes and entries that failed.
    pub failed: usize,
    /// Entries passed over without losing a mesh.
    pub skipped: usize,
    /// Meshes not finished because the run was stopped (never started, or stopped in flight).
    pub not_started: usize,
}

/// The end-of-run summary (`--summary FILE.json`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    /// The outcome of every input item (see [`Summary::recount`]).
    pub counts: Counts,
    /// Meshes with a curve.
    pub ok: usize,
    /// Meshes and input entries that failed.
    pub failed: Vec<Failure>,
    /// Entries of the input passed over while listing it without losing a mesh (symbolic-link
    /// loops).
    pub skipped: Vec<Failure>,
    /// Meshes not finished because the run was stopped, in input order.
    pub not_started: Vec<String>,
    /// How many of `not_started` were in flight (started, stopped inside a stage; the stages
    /// they finished are cached).
    pub stopped_in_flight: usize,
    /// Per stage.
    pub stages: BTreeMap<Stage, StageCount>,
    /// Cache writes that failed (the run went on without caching them).
    pub cache_write_failures: usize,
    /// Whether the run was stopped early (Ctrl-C).
    pub interrupted: bool,
    /// Wall-clock seconds.
    pub seconds: f64,
    /// [`Config::params_hash`].
    pub params_hash: String,
}

impl Summary {
    /// Adds what listing the input found: entries that lost a mesh fail, the others are
    /// skipped. Call before [`Summary::recount`].
    pub fn add_listing(&mut self, skipped: Vec<crate::inputs::Skipped>) {
        for s in skipped {
            let f = Failure {
                path: s.path,
                stage: Stage::Mesh,
                reason: s.reason,
            };
            if s.lost {
                self.failed.push(f);
            } else {
                self.skipped.push(f);
            }
        }
        self.recount();
    }

    /// Sets [`Summary::counts`] from the lists.
    pub fn recount(&mut self) {
        let (failed, skipped, not_started) = (
            self.failed.len(),
            self.skipped.len(),
            self.not_started.len(),
        );
        self.counts = Counts {
            inputs: self.ok + failed + skipped + not_started,
            ok: self.ok,
            failed,
            skipped,
            not_started,
        };
    }

    /// `N inputs: a ok, b failed, c skipped, d not started`.
    pub fn line(&self) -> String {
        let c = &self.counts;
        let mut s = format!(
            "{} inputs: {} ok, {} failed, {} skipped, {} not started",
            c.inputs, c.ok, c.failed, c.skipped, c.not_started
        );
        if self.stopped_in_flight > 0 {
            s.push_str(&format!(
                " ({} of them stopped in flight; their finished stages are cached)",
                self.stopped_in_flight
            ));
        }
        s
    }
}

/// One mesh on its way through the stage threads.
struct Work {
    /// Position in the collection (records are emitted in this order).
    index: usize,
    input: Input,
    keys: Option<Keys>,
    mesh: Option<Mesh>,
    report: Option<MeshReport>,
    n_vertices: usize,
    n_faces: usize,
    ops: Option<Operators>,
    basis: Option<Eigenbasis>,
    curve: Option<Curve>,
    computed: Vec<Stage>,
    kernel: Option<histogram::Kernel>,
    failure: Option<(Stage, String)>,
    /// The failure is a stop, not a fault of the mesh.
    interrupted: bool,
}

impl Work {
    fn new(index: usize, input: Input) -> Work {
        Work {
            index,
            input,
            keys: None,
            mesh: None,
            report: None,
            n_vertices: 0,
            n_faces: 0,
            ops: None,
            basis: None,
            curve: None,
            computed: Vec::new(),
            kernel: None,
            failure: None,
            interrupted: false,
        }
    }
}

struct Ctx<'a> {
    cache: &'a Cache,
    cfg: &'a Config,
    seconds: Mutex<BTreeMap<Stage, f64>>,
    write_failures: AtomicUsize,
    /// Eigenbasis keys being computed by a spectrum worker: a second worker with the same key
    /// (an OBJ and an OFF copy of one mesh) waits and then reads the cache.
    in_flight: Mutex<HashSet<Key>>,
    landed: Condvar,
    /// Held shared by workers solving small meshes side by side on one thread each, and
    /// exclusively by a worker solving a large mesh on every thread.
    exclusive: RwLock<()>,
}

/// An eigenbasis key claimed by one worker until dropped.
struct Claim<'c, 'a> {
    ctx: &'c Ctx<'a>,
    key: Key,
}

impl Drop for Claim<'_, '_> {
    fn drop(&mut self) {
        self.ctx.in_flight.lock().unwrap().remove(&self.key);
        self.ctx.landed.notify_all();
    }
}

/// Meshes below this many vertices are solved side by side, one thread each.
const SIDE_BY_SIDE_BELOW: usize = 60_000;

impl<'a> Ctx<'a> {
    fn new(cache: &'a Cache, cfg: &'a Config) -> Self {
        Ctx {
            cache,
            cfg,
            seconds: Mutex::new(BTreeMap::new()),
            write_failures: AtomicUsize::new(0),
            in_flight: Mutex::new(HashSet::new()),
            landed: Condvar::new(),
            exclusive: RwLock::new(()),
        }
    }

    /// Claims `key` for computing, waiting while another worker holds it.
    fn claim(&self, key: Key) -> Claim<'_, 'a> {
        let mut set = self.in_flight.lock().unwrap();
        while set.contains(&key) {
            set = self.landed.wait(set).unwrap();
        }
        set.insert(key);
        Claim { ctx: self, key }
    }

    fn put<A: crate::cache::Artifact>(&self, key: &Key, a: &A) {
        if let Err(e) = self.cache.put(key, a) {
            if self.write_failures.fetch_add(1, Ordering::Relaxed) == 0 {
                tracing::warn!("{e}; continuing without caching");
            } else {
                tracing::debug!("{e}");
            }
        }
    }

    /// Runs one stage's computation, timed; refused once a stop was asked for.
    fn timed<T, E: Into<WddError>>(
        &self,
        w: &mut Work,
        stage: Stage,
        f: impl FnOnce() -> Result<T, E>,
    ) -> Result<T, WddError> {
        if crate::cancel::requested() {
            return Err(WddError::Interrupted(stage));
        }
        let t = Instant::now();
        let out = f();
        *self.seconds.lock().unwrap().entry(stage).or_default() += t.elapsed().as_secs_f64();
        w.computed.push(stage);
        out.map_err(Into::into)
    }

    /// Parses the file (stage 1) and stores the mesh and the source index.
    fn parse(
        &self,
        w: &mut Work,
        bytes: &[u8],
        format: mesh::Format,
        source: Key,
    ) -> Result<(), WddError> {
        let file = w.input.file.clone();
        let parsed = self.timed(w, Stage::Mesh, || {
            mesh::parse(bytes, format)
                .and_then(mesh::clean)
                .map_err(|kind| mesh::MeshError::new(&file, kind))
        })?;
        let (m, report) = parsed;
        let mesh_key: Key = m.content_hash().into();
        self.put(&mesh_key, &MeshArtifact { mesh: m.clone() });
        self.put(
            &source,
            &SourceIndex {
                mesh: mesh_key.0,
                report: report.clone(),
                n_vertices: m.n_vertices(),
                n_faces: m.faces.len(),
            },
        );
        w.n_vertices = m.n_vertices();
        w.n_faces = m.faces.len();
        w.report = Some(report);
        w.keys = Some(Keys::derive(source, mesh_key, self.cfg));
        w.mesh = Some(m);
        Ok(())
    }

    /// Stage 1 through the source index: reads and hashes the file, parses only on a miss.
    fn locate(&self, w: &mut Work) -> Result<(), WddError> {
        let err = |kind| WddError::Mesh(mesh::MeshError::new(&w.input.file, kind));
        let format = mesh::Format::from_path(&w.input.file).ok_or_else(|| {
            err(mesh::MeshErrorKind::UnsupportedFormat(
                w.input
                    .file
                    .extension()
                    .map(|e| e.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            ))
        })?;
        let bytes = std::fs::read(&w.input.file).map_err(|e| err(e.into()))?;
        let source = source_key(&bytes, format);
        match self.cache.get::<SourceIndex>(&source) {
            Some(ix) => {
                w.n_vertices = ix.n_vertices;
                w.n_faces = ix.n_faces;
                w.report = Some(ix.report);
                w.keys = Some(Keys::derive(source, Key(ix.mesh), self.cfg));
                Ok(())
            }
            None => self.parse(w, &bytes, format, source),
        }
    }

    fn keys(w: &Work) -> Keys {
        w.keys.expect("keys are set by the mesh stage")
    }

    fn mesh(&self, w: &mut Work) -> Result<Mesh, WddError> {
        if let Some(m) = w.mesh.take() {
            return Ok(m);
        }
        let k = Self::keys(w);
        if let Some(a) = self.cache.get::<MeshArtifact>(&k.mesh) {
            return Ok(a.mesh);
        }
        // The index survived but the mesh entry did not: parse the file again.
        let format = mesh::Format::from_path(&w.input.file).expect("checked by locate");
        let bytes = std::fs::read(&w.input.file)
            .map_err(|e| mesh::MeshError::new(&w.input.file, e.into()))?;
        self.parse(w, &bytes, format, k.source)?;
        Ok(w.mesh.take().expect("parsed"))
    }

    fn operators(&self, w: &mut Work) -> Result<Operators, WddError> {
        if let Some(o) = w.ops.take() {
            return Ok(o);
        }
        let k = Self::keys(w);
        if let Some(o) = self.cache.get::<Operators>(&k.operators) {
            return Ok(o);
        }
        let m = self.mesh(w)?;
        let ops = self.timed(w, Stage::Operators, || {
            operators::build(&m, &self.cfg.operators)
        })?;
        self.put(&k.operators, &ops);
        Ok(ops)
    }

    fn eigen(&self, w: &mut Work) -> Result<Eigenbasis, WddError> {
        if let Some(b) = w.basis.take() {
            return Ok(b);
        }
        let k = Self::keys(w);
        if let Some(b) = self.cache.get::<Eigenbasis>(&k.eigen) {
            return Ok(b);
        }
        check_budget(w.n_vertices, self.cfg)?;
        let _claim = self.claim(k.eigen);
        // Another worker may have computed it while this one waited.
        if let Some(b) = self.cache.get::<Eigenbasis>(&k.eigen) {
            return Ok(b);
        }
        let ops = self.operators(w)?;
        let _span = tracing::info_span!("eigen", path = %w.input.name).entered();
        let b = self.timed(w, Stage::Eigen, || eigen::solve(&ops, &self.cfg.eigen))?;
        self.put(&k.eigen, &b);
        Ok(b)
    }

    fn embedding(&self, w: &mut Work) -> Result<Embedding, WddError> {
        let k = Self::keys(w);
        if let Some(e) = self.cache.get::<Embedding>(&k.embedding) {
            return Ok(e);
        }
        let b = self.eigen(w)?;
        let e = self.timed(w, Stage::Embedding, || {
            embed::embed(&b, &self.cfg.embedding)
        })?;
        self.put(&k.embedding, &e);
        Ok(e)
    }

    fn histogram(&self, w: &mut Work) -> Result<PairHistogram, WddError> {
        let k = Self::keys(w);
        if let Some(h) = self.cache.get::<PairHistogram>(&k.histogram) {
            return Ok(h);
        }
        let e = self.embedding(w)?;
        let _span = tracing::info_span!("histogram", path = %w.input.name).entered();
        let h = self.timed(w, Stage::Histogram, || {
            histogram::histogram(&e, &self.cfg.histogram)
        })?;
        w.kernel = h.kernel;
        self.put(&k.histogram, &h);
        Ok(h)
    }

    fn curve(&self, w: &mut Work) -> Result<Curve, WddError> {
        let k = Self::keys(w);
        if let Some(c) = self.cache.get::<Curve>(&k.curve) {
            return Ok(c);
        }
        let h = self.histogram(w)?;
        let c = self.timed(w, Stage::Curve, || {
            Ok::<_, WddError>(curve::curve(&h, self.cfg.curve.axis))
        })?;
        self.put(&k.curve, &c);
        Ok(c)
    }

    fn fail(w: &mut Work, e: WddError) {
        w.interrupted = e.is_interrupted();
        let stage = e.stage();
        w.failure = Some((stage, e.to_string()));
        w.mesh = None;
        w.ops = None;
        w.basis = None;
    }
}

/// Options of [`ingest`].
#[derive(Clone, Default)]
pub struct IngestOptions {
    /// Set to stop taking new meshes. Meshes in flight finish unless [`crate::cancel`] is
    /// requested too (the CLI's Ctrl-C does both), in which case they stop in their stage.
    pub stop: Arc<AtomicBool>,
    /// Meshes the loader has taken so far.
    pub started: Arc<AtomicUsize>,
    /// Meshes whose record has been emitted (or that were stopped).
    pub finished: Arc<AtomicUsize>,
}

impl IngestOptions {
    /// Meshes taken but not finished.
    pub fn in_flight(&self) -> usize {
        self.started
            .load(Ordering::SeqCst)
            .saturating_sub(self.finished.load(Ordering::SeqCst))
    }
}

/// Runs a collection through every stage: a loader thread (stage 1 and the keys), spectrum
/// workers (operators and eigenpairs; one per compute thread, meshes under 60k vertices side
/// by side on one thread each when the memory budget allows, larger ones alone on the global
/// pool), a curve thread (embedding, histogram, curve) and the calling thread collecting
/// records in input order, connected by bounded channels of `cfg.pipeline.channel_capacity`.
/// Two workers never compute the same eigenbasis at once (the second waits and reads it). Each artifact is taken from
/// `cache` when present and stored when computed. `on_record` sees every mesh, in order, as
/// soon as it is done.
pub fn ingest(
    inputs: Vec<Input>,
    cfg: &Config,
    cache: &Cache,
    opts: &IngestOptions,
    mut on_record: impl FnMut(&MeshRecord),
) -> Summary {
    let start = Instant::now();
    let names: Vec<String> = inputs.iter().map(|i| i.name.clone()).collect();
    let cap = cfg.pipeline.channel_capacity.max(1);
    let ctx = Ctx::new(cache, cfg);
    let mut summary = Summary {
        params_hash: cfg.params_hash(),
        ..Default::default()
    };
    for s in Stage::ALL {
        summary.stages.insert(s, StageCount::default());
    }
    let (to_spectrum, from_loader) = crossbeam_channel::bounded::<Work>(cap);
    let (to_curve, from_spectrum) = crossbeam_channel::bounded::<Work>(cap);
    let (to_collector, done) = crossbeam_channel::bounded::<Work>(cap);
    let ctx = &ctx;
    std::thread::scope(|s| {
        s.spawn(move || {
            for (index, input) in inputs.into_iter().enumerate() {
                if opts.stop.load(Ordering::Relaxed) || crate::cancel::requested() {
                    break;
                }
                opts.started.fetch_add(1, Ordering::SeqCst);
                let mut w = Work::new(index, input);
                let _span = tracing::info_span!("mesh", path = %w.input.name).entered();
                if let Err(e) = ctx.locate(&mut w) {
                    Ctx::fail(&mut w, e);
                }
                if to_spectrum.send(w).is_err() {
                    break;
                }
            }
        });
        // Spectrum workers, one per compute thread: small meshes are solved side by side on a
        // private one-thread pool each (the solver's own parallelism is memory-bound and
        // gains less than a second mesh does), a large one alone on every thread.
        let workers = rayon::current_num_threads().max(1);
        let budget = cfg.pipeline.memory_budget.bytes();
        for _ in 0..workers {
            let (from_loader, to_curve) = (from_loader.clone(), to_curve.clone());
            s.spawn(move || {
                let local = rayon::ThreadPoolBuilder::new().num_threads(1).build().ok();
                for mut w in from_loader {
                    if w.failure.is_none() {
                        let k = Ctx::keys(&w);
                        let needed = !cache.contains::<Curve>(&k.curve)
                            && !cache.contains::<PairHistogram>(&k.histogram)
                            && !cache.contains::<Embedding>(&k.embedding);
                        if needed {
                            let need =
                                crate::budget::eigen_peak(w.n_vertices, &cfg.eigen, cfg.eigen.k);
                            let beside = workers > 1
                                && w.n_vertices < SIDE_BY_SIDE_BELOW
                                && budget.is_none_or(|b| need.saturating_mul(workers as u64) <= b);
                            let result = match (&local, beside) {
                                (Some(pool), true) => {
                                    let _shared = ctx.exclusive.read().unwrap();
                                    pool.install(|| ctx.eigen(&mut w))
                                }
                                _ => {
                                    let _alone = ctx.exclusive.write().unwrap();
                                    ctx.eigen(&mut w)
                                }
                            };
                            match result {
                                Ok(b) => w.basis = Some(b),
                                Err(e) => Ctx::fail(&mut w, e),
                            }
                        }
                        w.mesh = None;
                        w.ops = None;
                    }
                    if to_curve.send(w).is_err() {
                        break;
                    }
                }
            });
        }
        drop((from_loader, to_curve));
        s.spawn(move || {
            for mut w in from_spectrum {
                if w.failure.is_none() {
                    match ctx.curve(&mut w) {
                        Ok(c) => w.curve = Some(c),
                        Err(e) => Ctx::fail(&mut w, e),
                    }
                    w.basis = None;
                }
                if to_collector.send(w).is_err() {
                    break;
                }
            }
        });
        // Workers finish out of order; records go out in input order.
        let mut waiting = BTreeMap::new();
        let mut next = 0;
        for w in done {
            waiting.insert(w.index, w);
            while let Some(w) = waiting.remove(&next) {
                if let Some(record) = finish(&mut summary, cfg, w) {
                    on_record(&record);
                }
                opts.finished.fetch_add(1, Ordering::SeqCst);
                next += 1;
            }
        }
    });
    let seconds = ctx.seconds.lock().unwrap();
    for (stage, t) in seconds.iter() {
        summary.stages.get_mut(stage).unwrap().seconds = *t;
    }
    summary.cache_write_failures = ctx.write_failures.load(Ordering::Relaxed);
    summary.interrupted = opts.stop.load(Ordering::Relaxed) || crate::cancel::requested();
    // Meshes after the last one taken never started; the stopped ones are already listed.
    let taken = opts.started.load(Ordering::SeqCst).min(names.len());
    summary.not_started.extend(names.into_iter().skip(taken));
    summary.seconds = start.elapsed().as_secs_f64();
    summary.recount();
    summary
}

/// Counts a finished mesh into the summary and builds its record; a mesh stopped in flight
/// has none (it is listed as not started).
fn finish(summary: &mut Summary, cfg: &Config, w: Work) -> Option<MeshRecord> {
    if w.interrupted {
        summary.not_started.push(w.input.name);
        summary.stopped_in_flight += 1;
        return None;
    }
    let failed_at = w.failure.as_ref().map(|(s, _)| *s);
    for s in Stage::ALL {
        if let Some(f) = failed_at {
            if s >= f {
                break;
            }
        }
        let c = summary.stages.get_mut(&s).unwrap();
        if w.computed.contains(&s) {
            c.computed += 1;
        } else {
            c.reused += 1;
        }
    }
    let keys = w.keys;
    let mut rec = MeshRecord {
        path: w.input.name.clone(),
        class: w.input.class.clone(),
        status: "ok",
        stage: None,
        error: None,
        key: keys.map(|k| k.mesh.hex()),
        curve_key: None,
        n_vertices: (w.n_vertices > 0).then_some(w.n_vertices),
        n_faces: (w.n_faces > 0).then_some(w.n_faces),
        filter: cfg.embedding.filter.name(),
        axis: cfg.curve.axis,
        mode: None,
        params_hash: summary.params_hash.clone(),
        x: None,
        f: None,
        warnings: Vec::new(),
        computed: w.computed.clone(),
        kernel: w.kernel,
    };
    let components = w.report.as_ref().map_or(1, |r| r.components);
    let warnings = w.curve.as_ref().map_or_else(Vec::new, |c| {
        crate::degenerate::check(w.n_vertices, components, cfg.eigen.k, &c.stats)
    });
    let failure = match w.failure {
        None if cfg.pipeline.strict && !warnings.is_empty() => Some((
            Stage::Curve,
            format!(
                "strict: {}",
                warnings
                    .iter()
                    .map(|w| w.to_string())
                    .collect::<Vec<_>>()
                    .join("; ")
            ),
        )),
        f => f,
    };
    rec.warnings = warnings;
    match (failure, w.curve) {
        (Some((stage, reason)), _) => {
            rec.status = "error";
            rec.stage = Some(stage);
            rec.error = Some(reason.clone());
            summary.failed.push(Failure {
                path: w.input.name,
                stage,
                reason,
            });
        }
        (None, Some(c)) => {
            summary.ok += 1;
            rec.curve_key = keys.map(|k| k.curve.hex());
            rec.mode = Some(c.mode);
            rec.x = Some(c.x);
            rec.f = Some(c.f);
        }
        (None, None) => unreachable!("a mesh without failure has a curve"),
    }
    Some(rec)
}

/// What the retrieval baselines need of one mesh, through the cache.
pub struct ShapeArtifacts {
    /// The cleaned mesh.
    pub mesh: Mesh,
    /// Surface area.
    pub area: f64,
    /// Eigenvalues, ascending.
    pub eigenvalues: Vec<f64>,
    /// Zero modes.
    pub n_zero: usize,
}

/// The mesh, area and spectrum of one input, taken from `cache` when present.
pub fn shape_artifacts(
    input: &Input,
    cfg: &Config,
    cache: &Cache,
) -> Result<ShapeArtifacts, WddError> {
    let ctx = Ctx::new(cache, cfg);
    let mut w = Work::new(0, input.clone());
    ctx.locate(&mut w)?;
    let basis = ctx.eigen(&mut w)?;
    let ops = ctx.operators(&mut w)?;
    let mesh = ctx.mesh(&mut w)?;
    Ok(ShapeArtifacts {
        mesh,
        area: ops.area,
        eigenvalues: basis.eigenvalues,
        n_zero: basis.n_zero,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every input item lands in exactly one count, and the line says the same figures.
    #[test]
    fn summary_counts_add_up() {
        let mut s = Summary {
            ok: 3,
            failed: vec![Failure {
                path: "bad.off".into(),
                stage: Stage::Mesh,
                reason: "x".into(),
            }],
            not_started: vec!["late.off".into()],
            ..Default::default()
        };
        s.add_listing(vec![
            crate::inputs::Skipped {
                path: "m.csv:3".into(),
                reason: "row has no path".into(),
                lost: true,
            },
            crate::inputs::Skipped {
                path: "loop".into(),
                reason: "folder already visited".into(),
                lost: false,
            },
        ]);
        let c = s.counts;
        assert_eq!(
            (c.inputs, c.ok, c.failed, c.skipped, c.not_started),
            (7, 3, 2, 1, 1)
        );
        assert_eq!(c.ok + c.failed + c.skipped + c.not_started, c.inputs);
        assert_eq!(
            s.line(),
            "7 inputs: 3 ok, 2 failed, 1 skipped, 1 not started"
        );
    }
}
