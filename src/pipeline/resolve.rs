//! The resolver: one mesh through the cache. Each stage's artifact is taken from the cache
//! when present, otherwise computed from the one before it and stored ([`Ctx::resolve`], the
//! one get-or-compute-put step). [`resolve()`] runs one input to its curve (what the
//! single-mesh commands call); the collection runner ([`super::ingest`]) calls the same steps
//! from its stage threads.

use super::{Stage, WddError};
use crate::cache::{keys, Artifact, Cache, Key, MeshArtifact, SourceIndex};
use crate::config::Config;
use crate::curve::{self, Curve};
use crate::eigen::{self, Eigenbasis};
use crate::embed::{self, Embedding};
use crate::histogram::{self, PairHistogram};
use crate::inputs::Input;
use crate::mesh::{self, Mesh, MeshReport};
use crate::operators::{self, Operators};
use std::collections::{BTreeMap, HashSet};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Condvar, Mutex, OnceLock, RwLock};
use std::time::Instant;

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

/// One mesh on its way through the stages.
pub(super) struct Work {
    /// Position in the collection (records are emitted in this order).
    pub(super) index: usize,
    pub(super) input: Input,
    pub(super) keys: Option<Keys>,
    pub(super) mesh: Option<Mesh>,
    pub(super) report: Option<MeshReport>,
    pub(super) n_vertices: usize,
    pub(super) n_faces: usize,
    pub(super) ops: Option<Operators>,
    /// The lumped masses, kept past the eigen stage for area pair weights (a mesh in memory
    /// cannot be read again to rebuild its operators).
    pub(super) mass: Option<Vec<f64>>,
    pub(super) basis: Option<Eigenbasis>,
    /// The eigenvalues and zero modes of the basis the spectrum stage solved, and the surface
    /// area of the operators, kept for the parts' ShapeDNA: without a cache the basis is gone
    /// by then, and solving it again would double the mesh's cost.
    pub(super) spectrum: Option<(Vec<f64>, usize)>,
    pub(super) area: Option<f64>,
    /// The parts' heat-signature distribution, computed by the eigen stage while it has the
    /// basis and the masses at hand (for the same reason as `spectrum`) when `for_parts`.
    pub(super) hks: Option<Vec<f64>>,
    /// The record will carry parts (an ingest with a combined descriptor).
    pub(super) for_parts: bool,
    /// The parts will need the basis again (the combination weighs a curve part other than
    /// the record's own), so the embedding stage hands it back rather than dropping it:
    /// without a cache it would otherwise be solved again.
    pub(super) keep_basis: bool,
    /// The last histogram this work item computed, with its key: a curve part of the same
    /// filter on another axis is the same histogram (without a cache, no second pass).
    pub(super) histogram: Option<(Key, PairHistogram)>,
    pub(super) curve: Option<Curve>,
    /// What a combined descriptor needs besides the curve ([`Ctx::parts`]).
    pub(super) parts: Option<crate::combine::Parts>,
    pub(super) computed: Vec<Stage>,
    pub(super) kernel: Option<histogram::Kernel>,
    pub(super) failure: Option<(Stage, String)>,
    /// The failure is a stop, not a fault of the mesh.
    pub(super) interrupted: bool,
}

impl Work {
    pub(super) fn new(index: usize, input: Input) -> Work {
        Work {
            index,
            input,
            keys: None,
            mesh: None,
            report: None,
            n_vertices: 0,
            n_faces: 0,
            ops: None,
            mass: None,
            basis: None,
            spectrum: None,
            area: None,
            hks: None,
            for_parts: false,
            keep_basis: false,
            histogram: None,
            curve: None,
            parts: None,
            computed: Vec::new(),
            kernel: None,
            failure: None,
            interrupted: false,
        }
    }
}

pub(super) struct Ctx<'a> {
    pub(super) cache: &'a Cache,
    pub(super) cfg: &'a Config,
    pub(super) seconds: Mutex<BTreeMap<Stage, f64>>,
    pub(super) write_failures: AtomicUsize,
    /// Eigenbasis keys being computed by a spectrum worker: a second worker with the same key
    /// (an OBJ and an OFF copy of one mesh) waits and then reads the cache.
    pub(super) in_flight: Mutex<HashSet<Key>>,
    pub(super) landed: Condvar,
    /// Held shared by workers solving small meshes side by side on one thread each, and
    /// exclusively by a worker solving a large mesh on every thread.
    pub(super) exclusive: RwLock<()>,
    /// A one-thread pool for solving small meshes (built on first use).
    single: OnceLock<Option<rayon::ThreadPool>>,
}

/// Meshes below this many vertices are solved on one thread: their dense products and solves
/// are too small to gain from threads (two threads were 2x slower at 642 vertices), and
/// collections of them gain from solving several meshes side by side instead.
const ONE_THREAD_BELOW: usize = 5000;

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

impl<'a> Ctx<'a> {
    pub(super) fn new(cache: &'a Cache, cfg: &'a Config) -> Self {
        Ctx {
            cache,
            cfg,
            seconds: Mutex::new(BTreeMap::new()),
            write_failures: AtomicUsize::new(0),
            in_flight: Mutex::new(HashSet::new()),
            landed: Condvar::new(),
            exclusive: RwLock::new(()),
            single: OnceLock::new(),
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
    pub(super) fn locate(&self, w: &mut Work) -> Result<(), WddError> {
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

    pub(super) fn keys(w: &Work) -> Keys {
        w.keys.expect("keys are set by the mesh stage")
    }

    pub(super) fn mesh(&self, w: &mut Work) -> Result<Mesh, WddError> {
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

    /// The pool a mesh of `n` vertices is solved on, when not the current one: small meshes
    /// get one thread (unless the current pool has one already).
    fn small_pool(&self, n: usize) -> Option<&rayon::ThreadPool> {
        if n >= ONE_THREAD_BELOW || rayon::current_num_threads() == 1 {
            return None;
        }
        self.single
            .get_or_init(|| rayon::ThreadPoolBuilder::new().num_threads(1).build().ok())
            .as_ref()
    }

    /// The one get-or-compute-put step: the artifact under `key` from the cache, or else
    /// computed by `compute` and stored.
    fn resolve<A: Artifact>(
        &self,
        key: &Key,
        compute: impl FnOnce() -> Result<A, WddError>,
    ) -> Result<A, WddError> {
        if let Some(a) = self.cache.get::<A>(key) {
            return Ok(a);
        }
        let a = compute()?;
        self.put(key, &a);
        Ok(a)
    }

    pub(super) fn operators(&self, w: &mut Work) -> Result<Operators, WddError> {
        let o = match w.ops.take() {
            Some(o) => o,
            None => {
                let k = Self::keys(w);
                self.resolve(&k.operators, || {
                    let m = self.mesh(w)?;
                    self.timed(w, Stage::Operators, || {
                        operators::build(&m, &self.cfg.operators)
                    })
                })?
            }
        };
        w.area = Some(o.area);
        Ok(o)
    }

    pub(super) fn eigen(&self, w: &mut Work) -> Result<Eigenbasis, WddError> {
        if let Some(b) = w.basis.take() {
            return Ok(b);
        }
        let k = Self::keys(w);
        if let Some(b) = self.cache.get::<Eigenbasis>(&k.eigen) {
            return Ok(b);
        }
        super::check_budget(w.n_vertices, self.cfg)?;
        // Held until the entry is stored: a second worker with the same key waits, then finds
        // it in the cache (resolve looks again).
        let _claim = self.claim(k.eigen);
        let mut mass = None;
        let b = self.resolve(&k.eigen, || {
            let ops = self.operators(w)?;
            let _span = tracing::info_span!("eigen", path = %w.input.name).entered();
            let solve = || eigen::solve(&ops, &self.cfg.eigen);
            let b = match self.small_pool(w.n_vertices) {
                Some(pool) => self.timed(w, Stage::Eigen, || pool.install(solve)),
                None => self.timed(w, Stage::Eigen, solve),
            }?;
            mass = Some(ops.mass);
            Ok(b)
        })?;
        // A record's parts need the heat signatures, which need the eigenvectors: without a
        // cache the basis is gone by the parts stage, so they are taken now (O(n k)).
        if let (Some(m), true) = (mass, w.for_parts) {
            w.hks = Some(heat_signatures(&b, &m));
        }
        Ok(b)
    }

    fn embedding(&self, w: &mut Work) -> Result<Embedding, WddError> {
        let k = Self::keys(w);
        self.resolve(&k.embedding, || {
            let b = self.eigen(w)?;
            let e = self.timed(w, Stage::Embedding, || {
                embed::embed(&b, &self.cfg.embedding)
            });
            if w.keep_basis {
                w.basis = Some(b);
            }
            e
        })
    }

    fn histogram(&self, w: &mut Work) -> Result<PairHistogram, WddError> {
        let k = Self::keys(w);
        if let Some((_, h)) = w.histogram.take_if(|(key, _)| *key == k.histogram) {
            return Ok(h);
        }
        let h = self.resolve(&k.histogram, || {
            let e = self.embedding(w)?;
            // Area weights read the lumped masses (the operators' key is under the embedding's,
            // so the histogram's key covers them).
            let mass = match (self.cfg.histogram.weights, w.mass.take()) {
                (histogram::PairWeights::Area, Some(m)) => m,
                (histogram::PairWeights::Area, None) => self.operators(w)?.mass,
                (histogram::PairWeights::Vertex, _) => Vec::new(),
            };
            let _span = tracing::info_span!("histogram", path = %w.input.name).entered();
            let h = self.timed(w, Stage::Histogram, || {
                histogram::histogram_with_mass(&e, &mass, &self.cfg.histogram)
            })?;
            w.kernel = h.kernel;
            Ok(h)
        })?;
        if w.keep_basis {
            w.histogram = Some((k.histogram, h.clone()));
        }
        Ok(h)
    }

    pub(super) fn curve(&self, w: &mut Work) -> Result<Curve, WddError> {
        let k = Self::keys(w);
        self.resolve(&k.curve, || {
            let h = self.histogram(w)?;
            self.timed(w, Stage::Curve, || {
                Ok::<_, WddError>(curve::curve(&h, self.cfg.curve.axis))
            })
        })
    }

    /// The parts a record carries for combined descriptors: the curves of
    /// [`crate::combine::CURVE_PARTS`] other than this configuration's own (same eigenpairs,
    /// through the cache), ShapeDNA, D2 and the heat signatures. Uses `w.basis` when the work
    /// item still has it.
    pub(super) fn parts(&self, w: &mut Work) -> Result<crate::combine::Parts, WddError> {
        use crate::combine::{PartCurve, Parts};
        let k = Self::keys(w);
        let others = other_curve_parts(self.cfg);
        // The entry's key: the eigenbasis (ShapeDNA, and through it the operators and the
        // mesh of D2), the other parts' curve keys and the descriptor the record names.
        let curve_keys: Vec<String> = others
            .iter()
            .map(|(_, pc)| Keys::derive(k.source, k.mesh, pc).curve.hex())
            .collect();
        let key = keys::derive(
            &k.eigen,
            Parts::STAGE,
            Parts::SCHEMA,
            &serde_json::json!({
                "curves": curve_keys,
                "descriptor": self.cfg.collection.descriptor,
                "d2": "default",
                "hks": "default",
            }),
        );
        self.resolve(&key, || {
            // The basis only when a curve part or the heat signatures need it; ShapeDNA needs
            // its eigenvalues, which the spectrum stage kept when it solved them, as it did
            // the heat signatures.
            let ready = w.hks.take();
            let mut basis = if others.is_empty() && ready.is_some() {
                None
            } else {
                Some(self.eigen(w)?)
            };
            let hks = match (ready, &basis) {
                (Some(h), _) => h,
                (None, Some(b)) => heat_signatures(b, &self.operators(w)?.mass),
                (None, None) => unreachable!("the basis is loaded when no signatures are ready"),
            };
            let (values, n_zero) = match (&basis, w.spectrum.take()) {
                (Some(b), _) => (b.eigenvalues.clone(), b.n_zero),
                (None, Some(s)) => s,
                (None, None) => {
                    let b = self.eigen(w)?;
                    (b.eigenvalues, b.n_zero)
                }
            };
            let area = match w.area {
                Some(a) => a,
                None => self.operators(w)?.area,
            };
            let mesh = self.mesh(w)?;
            let (dna, d2) = self.timed(w, Stage::Parts, || {
                Ok::<_, WddError>((
                    crate::baselines::shape_dna(&values, n_zero, area),
                    crate::baselines::d2(&mesh, &crate::baselines::D2Params::default()),
                ))
            })?;
            drop(mesh);
            let mut curves = BTreeMap::new();
            for (i, (name, pc)) in others.iter().enumerate() {
                let sub = Ctx::new(self.cache, pc);
                let mut pw = Work::new(w.index, w.input.clone());
                pw.keys = Some(Keys::derive(k.source, k.mesh, pc));
                pw.n_vertices = w.n_vertices;
                pw.n_faces = w.n_faces;
                // The histogram of the curves before it, and the basis: a part that reads that
                // histogram needs none, the last takes it, any other gets a copy (without a
                // cache a part would otherwise solve the basis again).
                let last = i + 1 == others.len();
                let known = w
                    .histogram
                    .as_ref()
                    .is_some_and(|(h, _)| *h == Self::keys(&pw).histogram);
                pw.basis = match (last, known) {
                    (true, _) => basis.take(),
                    (false, true) => None,
                    (false, false) => basis.clone(),
                };
                pw.keep_basis = !last;
                pw.histogram = w.histogram.take();
                let c = sub.curve(&mut pw)?;
                w.histogram = pw.histogram.take();
                let mut seconds = self.seconds.lock().unwrap();
                for (s, t) in sub.seconds.lock().unwrap().iter() {
                    *seconds.entry(*s).or_default() += t;
                }
                self.write_failures.fetch_add(
                    sub.write_failures.load(Ordering::Relaxed),
                    Ordering::Relaxed,
                );
                w.computed.extend(pw.computed);
                curves.insert(name.to_string(), PartCurve { x: c.x, f: c.f });
            }
            Ok(Parts {
                descriptor: self.cfg.collection.descriptor.clone(),
                curves,
                dna,
                d2,
                hks,
            })
        })
    }

    pub(super) fn fail(w: &mut Work, e: WddError) {
        w.interrupted = e.is_interrupted();
        let stage = e.stage();
        w.failure = Some((stage, e.to_string()));
        w.mesh = None;
        w.ops = None;
        w.mass = None;
        w.basis = None;
        w.hks = None;
    }
}

/// The curve parts `cfg`'s combination weighs other than `cfg`'s own curve, each with its
/// configuration (empty for `descriptor = "curve"`): an unweighted curve part would cost an
/// all-pairs pass for nothing (ShapeDNA, D2 and the heat signatures are cheap, and always
/// carried).
pub(super) fn other_curve_parts(cfg: &Config) -> Vec<(&'static str, Config)> {
    use crate::combine::{CURVE_PARTS, PARTS};
    let own = (cfg.embedding.filter, cfg.curve.axis);
    let Some(c) = cfg.collection.combination() else {
        return Vec::new();
    };
    PARTS
        .iter()
        .zip(&CURVE_PARTS)
        .zip(c.weights)
        .filter(|&((_, &(filter, axis, _)), w)| (filter, axis) != own && w > 0.0)
        .map(|((name, &(filter, axis, _)), _)| {
            let mut pc = cfg.clone();
            pc.embedding.filter = filter;
            pc.curve.axis = axis;
            (*name, pc)
        })
        .collect()
}

/// [`crate::baselines::heat_signatures`] of a basis and its masses, default parameters.
fn heat_signatures(b: &Eigenbasis, mass: &[f64]) -> Vec<f64> {
    crate::baselines::heat_signatures(
        &b.eigenvalues,
        &b.vectors,
        mass,
        &crate::baselines::HksParams::default(),
    )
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
    /// The heat-signature distribution ([`crate::baselines::heat_signatures`], default
    /// parameters).
    pub hks: Vec<f64>,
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
    let hks = heat_signatures(&basis, &ops.mass);
    Ok(ShapeArtifacts {
        mesh,
        area: ops.area,
        eigenvalues: basis.eigenvalues,
        n_zero: basis.n_zero,
        hks,
    })
}

/// One mesh resolved to its curve, with what its record reports.
pub struct Resolved {
    /// Everything a record needs (timings are of the stages computed in this call).
    pub computed: super::Computed,
    /// What the loader found.
    pub report: MeshReport,
    /// The artifacts' keys.
    pub keys: Keys,
    /// The stages computed in this call (the rest came from the cache).
    pub stages: Vec<Stage>,
}

/// One input through the resolver: every artifact from `cache` when present, computed and
/// stored otherwise (with a cache over [`crate::cache::NullStore`], everything is computed
/// and nothing kept). The eigensolver runs on the calling thread's rayon pool.
pub fn resolve(input: &Input, cfg: &Config, cache: &Cache) -> Result<Resolved, WddError> {
    let ctx = Ctx::new(cache, cfg);
    let mut w = Work::new(0, input.clone());
    let _span = tracing::info_span!("mesh", path = %w.input.name).entered();
    ctx.locate(&mut w)?;
    to_curve(&ctx, w)
}

/// One input's operators and eigenbasis through the resolver (what `wdd spectrum` reports),
/// with the loader's report and the stages computed.
pub fn resolve_spectrum(input: &Input, cfg: &Config, cache: &Cache) -> Result<Spectrum, WddError> {
    let ctx = Ctx::new(cache, cfg);
    let mut w = Work::new(0, input.clone());
    let _span = tracing::info_span!("mesh", path = %w.input.name).entered();
    ctx.locate(&mut w)?;
    spectrum_of(&ctx, w)
}

/// The operators and eigenbasis of a located work item.
fn spectrum_of(ctx: &Ctx<'_>, mut w: Work) -> Result<Spectrum, WddError> {
    // The operators first, lent to the eigen stage: the mesh is read once (a mesh in memory
    // has no file to read again).
    let ops = ctx.operators(&mut w)?;
    w.ops = Some(ops.clone());
    let basis = ctx.eigen(&mut w)?;
    w.ops = None;
    Ok(Spectrum {
        ops,
        basis,
        report: w.report.take().unwrap_or_default(),
        n_vertices: w.n_vertices,
        n_faces: w.n_faces,
        stages: w.computed,
    })
}

/// What [`resolve_spectrum`] gives.
pub struct Spectrum {
    /// `L` and `B`.
    pub ops: Operators,
    /// The eigenpairs.
    pub basis: Eigenbasis,
    /// What the loader found.
    pub report: MeshReport,
    /// Vertices after clean-up.
    pub n_vertices: usize,
    /// Faces after clean-up.
    pub n_faces: usize,
    /// The stages computed in this call.
    pub stages: Vec<Stage>,
}

/// [`resolve()`] for a mesh already in memory (its source key is its content key).
pub fn resolve_mesh(
    mesh: &Mesh,
    report: MeshReport,
    cfg: &Config,
    cache: &Cache,
) -> Result<Resolved, WddError> {
    let ctx = Ctx::new(cache, cfg);
    to_curve(&ctx, in_memory(mesh, report, cfg))
}

/// [`resolve_spectrum`] for a mesh already in memory, numbered as given (the eigenvectors'
/// rows are its vertices).
pub fn resolve_mesh_spectrum(
    mesh: &Mesh,
    report: MeshReport,
    cfg: &Config,
    cache: &Cache,
) -> Result<Spectrum, WddError> {
    let ctx = Ctx::new(cache, cfg);
    spectrum_of(&ctx, in_memory(mesh, report, cfg))
}

/// The work item of a mesh in memory: its source key is its content key.
fn in_memory(mesh: &Mesh, report: MeshReport, cfg: &Config) -> Work {
    let input = Input {
        file: std::path::PathBuf::new(),
        name: String::new(),
        class: None,
    };
    let mut w = Work::new(0, input);
    let key: Key = mesh.content_hash().into();
    w.n_vertices = mesh.n_vertices();
    w.n_faces = mesh.faces.len();
    w.report = Some(report);
    w.keys = Some(Keys::derive(key, key, cfg));
    w.mesh = Some(mesh.clone());
    w
}

/// The stages after the mesh, for [`resolve()`] and [`resolve_mesh`].
fn to_curve(ctx: &Ctx<'_>, mut w: Work) -> Result<Resolved, WddError> {
    let cfg = ctx.cfg;
    // The record needs the operators' area and the basis after the curve: the later stages
    // get the operators, and a copy of the basis (a memory map shares its pages).
    let ops = ctx.operators(&mut w)?;
    let (area, degenerate_triangles) = (ops.area, ops.degenerate_triangles);
    let mass = (cfg.histogram.weights == histogram::PairWeights::Area).then(|| ops.mass.clone());
    w.ops = Some(ops);
    let basis = ctx.eigen(&mut w)?;
    w.ops = None;
    w.mass = mass;
    w.basis = Some(basis.clone());
    let curve = ctx.curve(&mut w)?;
    w.basis = None;
    let keys = Ctx::keys(&w);
    let weights = embed::weights(&basis.eigenvalues[basis.n_zero..], &cfg.embedding)?;
    let seconds = ctx.seconds.lock().unwrap().clone();
    let t = |s: Stage| seconds.get(&s).copied().unwrap_or(0.0);
    let timings = super::Timings {
        mesh: t(Stage::Mesh),
        operators: t(Stage::Operators),
        eigen: t(Stage::Eigen),
        embedding: t(Stage::Embedding),
        histogram: t(Stage::Histogram),
    };
    Ok(Resolved {
        computed: super::Computed {
            n_vertices: w.n_vertices,
            n_faces: w.n_faces,
            area,
            degenerate_triangles,
            basis,
            weights,
            curve,
            timings,
            kernel: w.kernel,
        },
        report: w.report.take().unwrap_or_default(),
        keys,
        stages: w.computed,
    })
}
