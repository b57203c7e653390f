//! The collection runner: a loader thread, spectrum workers and a curve thread connected by
//! bounded `crossbeam-channel` channels, every artifact through the resolver
//! ([`super::resolve`]), records emitted in input order. The runner is the one place that
//! decides parallelism (how many workers, which meshes share the pool).

use super::resolve::{Ctx, Work};
use super::summary::{Failure, MeshRecord, StageCount, Status, Summary};
use super::Stage;
use crate::cache::Cache;
use crate::config::Config;
use crate::curve::Curve;
use crate::embed::Embedding;
use crate::histogram::PairHistogram;
use crate::inputs::Input;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Meshes below this many vertices are solved side by side, one thread each.
const SIDE_BY_SIDE_BELOW: usize = 60_000;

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
    let trust_before = cache.trust_counts();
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
    let keep_basis = !super::resolve::other_curve_parts(cfg).is_empty();
    std::thread::scope(|s| {
        s.spawn(move || {
            for (index, input) in inputs.into_iter().enumerate() {
                if opts.stop.load(Ordering::Relaxed) || crate::cancel::requested() {
                    break;
                }
                opts.started.fetch_add(1, Ordering::SeqCst);
                let mut w = Work::new(index, input);
                w.for_parts = cfg.collection.combination().is_some();
                w.keep_basis = keep_basis;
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
                                Ok(b) => {
                                    w.spectrum = Some((b.eigenvalues.clone(), b.n_zero));
                                    w.basis = Some(b);
                                }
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
                    if w.failure.is_none() && cfg.collection.combination().is_some() {
                        match ctx.parts(&mut w) {
                            Ok(p) => w.parts = Some(p),
                            Err(e) => Ctx::fail(&mut w, e),
                        }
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
    let trust = cache.trust_counts() - trust_before;
    summary.cache_rejected = trust.rejected;
    summary.cache_keyed_unread = trust.keyed_unread;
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
        // Records carry parts only for a combined descriptor.
        if s == Stage::Parts && cfg.collection.combination().is_none() {
            continue;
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
        status: Status::Ok,
        stage: None,
        error: None,
        key: keys.map(|k| k.mesh.hex()),
        curve_key: None,
        n_vertices: (w.n_vertices > 0).then_some(w.n_vertices),
        n_faces: (w.n_faces > 0).then_some(w.n_faces),
        filter: cfg.embedding.filter.name().to_string(),
        axis: cfg.curve.axis,
        mode: None,
        params_hash: summary.params_hash.clone(),
        distance: Some(cfg.curve.distance),
        x: None,
        f: None,
        warnings: Vec::new(),
        parts: None,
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
            rec.status = Status::Error;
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
            summary.clouds += usize::from(w.n_faces == 0);
            rec.curve_key = keys.map(|k| k.curve.hex());
            rec.mode = Some(c.mode);
            rec.x = Some(c.x);
            rec.f = Some(c.f);
            rec.parts = w.parts;
        }
        (None, None) => unreachable!("a mesh without failure has a curve"),
    }
    Some(rec)
}
