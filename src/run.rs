//! Named runs: a collection processed in shards by independent processes (cluster array
//! jobs), their plans, records and matrix blocks kept as named objects in the cache's store,
//! and the merge that `wdd collect` does.
//!
//! Layout under `runs/<name>/` in the store (a folder, or an object-store prefix):
//!
//! ```text
//! ingest/<N>/<I>.plan.json         written when shard I of N starts: the meshes it owns
//! ingest/<N>/<I>.records.jsonl     written when it finishes: their records, in plan order
//! matrix/<distance>/<N>/<I>.json   rows of the distance matrix computed by shard I of N
//! ```
//!
//! Every object is written whole and replaced atomically, so a shard killed at any point
//! leaves either its previous objects or its new ones; rerunning it rewrites the same ones
//! (its artifacts are in the shared cache, so a rerun computes only what it had not stored).
//! A shard with a plan but no records is unfinished; the merge names its meshes.

use crate::cache::Store;
use crate::curve::{Columns, Curve, DistanceKind};
use crate::inputs::Input;
use crate::shard::Shard;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io;

/// What can go wrong with a run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A run name that is not a plain identifier.
    #[error(
        "{0:?} is not a run name: use letters, digits, '.', '_' and '-' (not starting with '.')"
    )]
    Name(String),
    /// Nothing stored under the run.
    #[error("run {run:?} has nothing stored under runs/{run}/{what} in {store}")]
    Empty {
        /// Run.
        run: String,
        /// `ingest` or `matrix/<distance>`.
        what: String,
        /// Store location.
        store: String,
    },
    /// The run was sharded in more than one way.
    #[error("run {run:?} has shards of {counts:?}; choose one with --shards N")]
    Ambiguous {
        /// Run.
        run: String,
        /// The shard counts found.
        counts: Vec<u32>,
    },
    /// A stored object that does not parse.
    #[error("{object}: {reason}")]
    Format {
        /// Object name.
        object: String,
        /// Why.
        reason: String,
    },
    /// Stopped by [`crate::cancel::request`] between two shards.
    #[error("interrupted")]
    Interrupted,
    /// Store I/O.
    #[error("{store}: {source}")]
    Io {
        /// Store location.
        store: String,
        /// Cause.
        source: io::Error,
    },
}

/// Checks a run name.
pub fn check_name(name: &str) -> Result<(), RunError> {
    let ok = !name.is_empty()
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(RunError::Name(name.to_string()))
    }
}

/// One mesh of a plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Planned {
    /// Position in the collection's listing (orders the merged records).
    pub index: usize,
    /// Name (the record's `path`).
    pub path: String,
}

/// What a shard owns, written when it starts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Run name.
    pub run: String,
    /// Shard index.
    pub shard: u32,
    /// Shard count.
    pub shards: u32,
    /// Meshes in the whole listing.
    pub listed: usize,
    /// BLAKE3 of the listing's names (shards of one run must have seen the same collection).
    pub listing_hash: String,
    /// [`crate::config::Config::params_hash`] of the shard's parameters.
    pub params_hash: String,
    /// The shard's meshes, in listing order.
    pub meshes: Vec<Planned>,
    /// Rows of the listing that name no readable mesh (manifest rows without a path, ...):
    /// (where, why). They count as failed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lost: Vec<(String, String)>,
}

impl Plan {
    /// The plan of `shard` over a listing.
    pub fn new(run: &str, shard: Shard, listing: &[Input], params_hash: String) -> Plan {
        let mut h = blake3::Hasher::new();
        for i in listing {
            h.update(i.name.as_bytes());
            h.update(b"\n");
        }
        Plan {
            run: run.to_string(),
            shard: shard.index,
            shards: shard.count,
            listed: listing.len(),
            listing_hash: h.finalize().to_hex()[..16].to_string(),
            params_hash,
            meshes: listing
                .iter()
                .enumerate()
                .filter(|(_, m)| shard.owns(&m.name))
                .map(|(index, m)| Planned {
                    index,
                    path: m.name.clone(),
                })
                .collect(),
            lost: Vec::new(),
        }
    }
}

fn io_err(store: &dyn Store) -> impl Fn(io::Error) -> RunError + '_ {
    move |source| RunError::Io {
        store: store.location(),
        source,
    }
}

fn ingest_object(run: &str, shard: Shard, what: &str) -> String {
    format!("runs/{run}/ingest/{}/{}.{what}", shard.count, shard.index)
}

/// Stores a shard's plan.
pub fn put_plan(store: &dyn Store, plan: &Plan) -> Result<(), RunError> {
    check_name(&plan.run)?;
    let shard = Shard {
        index: plan.shard,
        count: plan.shards,
    };
    let mut json = serde_json::to_vec_pretty(plan).expect("plan");
    json.push(b'\n');
    store
        .put_object(&ingest_object(&plan.run, shard, "plan.json"), &json)
        .map_err(io_err(store))
}

/// Stores a finished shard's records (JSON lines, in plan order).
pub fn put_records(
    store: &dyn Store,
    run: &str,
    shard: Shard,
    lines: &[String],
) -> Result<(), RunError> {
    check_name(run)?;
    let mut text = String::with_capacity(lines.iter().map(|l| l.len() + 1).sum());
    for l in lines {
        text.push_str(l);
        text.push('\n');
    }
    store
        .put_object(&ingest_object(run, shard, "records.jsonl"), text.as_bytes())
        .map_err(io_err(store))
}

/// A shard whose records are not (all) there.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Unfinished {
    /// Shard index.
    pub shard: u32,
    /// Its meshes without a record.
    pub missing: Vec<String>,
}

/// The merge of a run's shards.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Collected {
    /// Shard count.
    pub shards: u32,
    /// Meshes in the collection, as the shards listed it.
    pub listed: usize,
    /// The records of every finished shard, in listing order (JSON lines as stored).
    #[serde(skip)]
    pub records: Vec<String>,
    /// Shards with no plan: never started (their meshes are unknown here).
    pub not_started: Vec<u32>,
    /// Shards that started and have not finished.
    pub unfinished: Vec<Unfinished>,
    /// Meshes whose record is an error: (path, reason).
    pub failed: Vec<(String, String)>,
    /// Disagreements between shards (other collection, other parameters, damaged objects).
    pub problems: Vec<String>,
}

impl Collected {
    /// Whether every mesh of the run has an ok record.
    pub fn complete(&self) -> bool {
        self.not_started.is_empty()
            && self.unfinished.is_empty()
            && self.failed.is_empty()
            && self.problems.is_empty()
    }
}

/// The shard counts a run has objects for under `what` (`ingest`, `matrix/<distance>`).
fn shard_counts(store: &dyn Store, run: &str, what: &str) -> Result<Vec<u32>, RunError> {
    let prefix = format!("runs/{run}/{what}");
    let mut counts: Vec<u32> = store
        .list_objects(&prefix)
        .map_err(io_err(store))?
        .iter()
        .filter_map(|o| o.strip_prefix(&prefix)?.split('/').nth(1)?.parse().ok())
        .collect();
    counts.sort_unstable();
    counts.dedup();
    Ok(counts)
}

/// The distances a run holds rows of under `what` (`matrix`, or `knn` with `k`
/// neighbours), sorted: what `wdd collect` assembles when not told which.
pub fn stored_distances(
    store: &dyn Store,
    run: &str,
    what: &str,
    k: usize,
) -> Result<Vec<DistanceKind>, RunError> {
    check_name(run)?;
    let prefix = format!("runs/{run}/{what}");
    let suffix = format!("-k{k}");
    let mut kinds: Vec<DistanceKind> = store
        .list_objects(&prefix)
        .map_err(io_err(store))?
        .iter()
        .filter_map(|o| {
            let name = o.strip_prefix(&prefix)?.split('/').nth(1)?;
            let name = if what == "knn" {
                name.strip_suffix(&suffix)?
            } else {
                name
            };
            name.parse().ok()
        })
        .collect();
    kinds.sort_by_key(|k| k.name());
    kinds.dedup();
    Ok(kinds)
}

fn choose_count(
    store: &dyn Store,
    run: &str,
    what: &str,
    given: Option<u32>,
) -> Result<u32, RunError> {
    let counts = shard_counts(store, run, what)?;
    match (given, counts.as_slice()) {
        (Some(n), _) => Ok(n),
        (None, [n]) => Ok(*n),
        (None, []) => Err(RunError::Empty {
            run: run.to_string(),
            what: what.to_string(),
            store: store.location(),
        }),
        (None, _) => Err(RunError::Ambiguous {
            run: run.to_string(),
            counts,
        }),
    }
}

/// Merges the shards of a run (the count found in the store, or `shards`).
pub fn collect(store: &dyn Store, run: &str, shards: Option<u32>) -> Result<Collected, RunError> {
    collect_with(store, run, shards, &mut |_, _| {})
}

/// [`collect`], calling `tick(done, count)` after each shard and stopping between shards
/// once a stop is requested ([`RunError::Interrupted`]).
pub fn collect_with(
    store: &dyn Store,
    run: &str,
    shards: Option<u32>,
    tick: &mut dyn FnMut(u32, u32),
) -> Result<Collected, RunError> {
    check_name(run)?;
    let count = choose_count(store, run, "ingest", shards)?;
    let mut out = Collected {
        shards: count,
        ..Default::default()
    };
    let mut merged: BTreeMap<usize, String> = BTreeMap::new();
    let mut first: Option<Plan> = None;
    for index in 0..count {
        crate::cancel::check().map_err(|_| RunError::Interrupted)?;
        if index > 0 {
            tick(index, count);
        }
        let shard = Shard { index, count };
        let plan_name = ingest_object(run, shard, "plan.json");
        let Some(bytes) = store.get_object(&plan_name).map_err(io_err(store))? else {
            out.not_started.push(index);
            continue;
        };
        let plan: Plan = match serde_json::from_slice(&bytes) {
            Ok(p) => p,
            Err(e) => {
                out.problems.push(format!("{plan_name}: {e}"));
                continue;
            }
        };
        match &first {
            None => first = Some(plan.clone()),
            Some(f) => {
                if f.listing_hash != plan.listing_hash {
                    out.problems.push(format!(
                        "shards {} and {index} listed different collections ({} and {} meshes): rerun them on one listing",
                        f.shard, f.listed, plan.listed
                    ));
                }
                if f.params_hash != plan.params_hash {
                    out.problems.push(format!(
                        "shards {} and {index} ran with different parameters ({} and {})",
                        f.shard, f.params_hash, plan.params_hash
                    ));
                }
            }
        }
        out.listed = out.listed.max(plan.listed);
        out.failed.extend(plan.lost.iter().cloned());
        let rec_name = ingest_object(run, shard, "records.jsonl");
        let Some(bytes) = store.get_object(&rec_name).map_err(io_err(store))? else {
            out.unfinished.push(Unfinished {
                shard: index,
                missing: plan.meshes.iter().map(|m| m.path.clone()).collect(),
            });
            continue;
        };
        let text = String::from_utf8_lossy(&bytes);
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        if lines.len() != plan.meshes.len() {
            out.problems.push(format!(
                "{rec_name}: {} records for {} planned meshes",
                lines.len(),
                plan.meshes.len()
            ));
        }
        for (m, line) in plan.meshes.iter().zip(&lines) {
            match serde_json::from_str::<crate::pipeline::MeshRecord>(line) {
                Ok(h) if h.path == m.path => {
                    if h.status != crate::pipeline::Status::Ok {
                        out.failed
                            .push((h.path, h.error.unwrap_or_else(|| "failed".into())));
                    }
                    merged.insert(m.index, line.to_string());
                }
                Ok(h) => out.problems.push(format!(
                    "{rec_name}: record for {:?} where the plan has {:?}",
                    h.path, m.path
                )),
                Err(e) => out.problems.push(format!("{rec_name}: {e}")),
            }
        }
    }
    tick(count, count);
    out.records = merged.into_values().collect();
    Ok(out)
}

/// Rows of the distance matrix computed by one shard.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MatrixBlock {
    /// Distance name.
    pub distance: String,
    /// Shard index.
    pub shard: u32,
    /// Shard count.
    pub shards: u32,
    /// Matrix size.
    pub n: usize,
    /// First row.
    pub start: usize,
    /// One past the last row.
    pub end: usize,
    /// [`inputs_hash`] of the labelled curves the rows were computed from.
    pub inputs_hash: String,
    /// The labels (in shard 0's block only; the others check `inputs_hash`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub labels: Vec<String>,
    /// The entries `d(i, j)`, `j > i`, row after row (`retrieval::upper_rows`).
    pub values: Vec<f64>,
}

/// BLAKE3 of labels and curves (every shard of a matrix must have read the same ones).
pub fn inputs_hash(labels: &[String], curves: &[Curve]) -> String {
    columns_hash(
        labels
            .iter()
            .map(String::as_str)
            .zip(curves.iter().map(Curve::columns)),
    )
}

/// [`inputs_hash`] of labelled curve columns.
pub fn columns_hash<'a>(items: impl Iterator<Item = (&'a str, Columns<'a>)>) -> String {
    let mut h = blake3::Hasher::new();
    for (l, (x, f)) in items {
        h.update(l.as_bytes());
        h.update(b"\n");
        for v in x.iter().chain(f) {
            h.update(&v.to_le_bytes());
        }
    }
    h.finalize().to_hex()[..16].to_string()
}

fn matrix_object(run: &str, kind: DistanceKind, shard: Shard) -> String {
    format!(
        "runs/{run}/matrix/{}/{}/{}.json",
        kind.name(),
        shard.count,
        shard.index
    )
}

/// Stores a shard's block of the matrix.
pub fn put_matrix_block(store: &dyn Store, run: &str, b: &MatrixBlock) -> Result<(), RunError> {
    check_name(run)?;
    let kind: DistanceKind = b.distance.parse().map_err(|e: String| RunError::Format {
        object: run.to_string(),
        reason: e,
    })?;
    let shard = Shard {
        index: b.shard,
        count: b.shards,
    };
    let json = serde_json::to_vec(b).expect("block");
    store
        .put_object(&matrix_object(run, kind, shard), &json)
        .map_err(io_err(store))
}

/// The blocks of a run's matrix that are there (by shard), and the shards missing; `tick` and
/// stopping as in [`collect_with`].
pub fn matrix_blocks(
    store: &dyn Store,
    run: &str,
    kind: DistanceKind,
    shards: Option<u32>,
    tick: &mut dyn FnMut(u32, u32),
) -> Result<(Vec<MatrixBlock>, Vec<u32>), RunError> {
    blocks(store, run, &format!("matrix/{}", kind.name()), shards, tick)
}

/// The objects `runs/RUN/WHAT/COUNT/INDEX.json` of every shard (the count found, or
/// `shards`), parsed, and the shards missing.
fn blocks<T: serde::de::DeserializeOwned>(
    store: &dyn Store,
    run: &str,
    what: &str,
    shards: Option<u32>,
    tick: &mut dyn FnMut(u32, u32),
) -> Result<(Vec<T>, Vec<u32>), RunError> {
    check_name(run)?;
    let count = choose_count(store, run, what, shards)?;
    let (mut found, mut missing) = (Vec::new(), Vec::new());
    for index in 0..count {
        crate::cancel::check().map_err(|_| RunError::Interrupted)?;
        tick(index, count);
        let name = format!("runs/{run}/{what}/{count}/{index}.json");
        match store.get_object(&name).map_err(io_err(store))? {
            None => missing.push(index),
            Some(bytes) => {
                found.push(
                    serde_json::from_slice(&bytes).map_err(|e| RunError::Format {
                        object: name.clone(),
                        reason: e.to_string(),
                    })?,
                )
            }
        }
    }
    tick(count, count);
    Ok((found, missing))
}

/// Rows of an exact k-NN graph computed by one shard (`wdd knn --run NAME --shard I/N`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KnnBlock {
    /// Distance name.
    pub distance: String,
    /// Neighbours per row.
    pub k: usize,
    /// Shard index.
    pub shard: u32,
    /// Shard count.
    pub shards: u32,
    /// Curves in the collection.
    pub n: usize,
    /// First row.
    pub start: usize,
    /// One past the last row.
    pub end: usize,
    /// [`columns_hash`] of the labelled curves the rows were computed from.
    pub inputs_hash: String,
    /// The labels (in shard 0's block only; the others check `inputs_hash`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub labels: Vec<String>,
    /// Row after row, `(neighbour, distance)` best first.
    pub rows: KnnRows,
}

/// Rows of a k-NN graph: `(neighbour, distance)` best first.
pub type KnnRows = Vec<Vec<(usize, f64)>>;

fn knn_what(distance: &str, k: usize) -> String {
    format!("knn/{distance}-k{k}")
}

/// Stores a shard's rows of a k-NN graph.
pub fn put_knn_block(store: &dyn Store, run: &str, b: &KnnBlock) -> Result<(), RunError> {
    check_name(run)?;
    let name = format!(
        "runs/{run}/{}/{}/{}.json",
        knn_what(&b.distance, b.k),
        b.shards,
        b.shard
    );
    let json = serde_json::to_vec(b).expect("block");
    store.put_object(&name, &json).map_err(io_err(store))
}

/// The blocks of a run's k-NN graph that are there, and the shards missing.
pub fn knn_blocks(
    store: &dyn Store,
    run: &str,
    kind: DistanceKind,
    k: usize,
    shards: Option<u32>,
    tick: &mut dyn FnMut(u32, u32),
) -> Result<(Vec<KnnBlock>, Vec<u32>), RunError> {
    blocks(store, run, &knn_what(kind.name(), k), shards, tick)
}

/// The whole graph from every shard's block: labels and rows, or what is wrong (a missing
/// shard, blocks of other curves, rows no block covers).
pub fn assemble_knn(
    blocks: Vec<KnnBlock>,
    missing: &[u32],
) -> Result<(Vec<String>, KnnRows), String> {
    if !missing.is_empty() {
        let m: Vec<String> = missing.iter().map(|m| m.to_string()).collect();
        return Err(format!("k-NN shards missing: {}", m.join(", ")));
    }
    let hashes: std::collections::BTreeSet<&str> =
        blocks.iter().map(|b| b.inputs_hash.as_str()).collect();
    if hashes.len() > 1 {
        return Err("k-NN shards were computed from different curves".into());
    }
    let Some(first) = blocks.iter().find(|b| b.shard == 0) else {
        return Err("no shard 0 (which holds the labels)".into());
    };
    let (labels, n) = (first.labels.clone(), first.n);
    if labels.len() != n {
        return Err(format!(
            "shard 0 has {} labels for {n} curves",
            labels.len()
        ));
    }
    let mut rows: Vec<Option<Vec<(usize, f64)>>> = vec![None; n];
    for b in blocks {
        if b.n != n || b.end > n || b.rows.len() != b.end - b.start {
            return Err(format!(
                "shard {} holds rows {}..{} ({} of them) of {}, expected {n}",
                b.shard,
                b.start,
                b.end,
                b.rows.len(),
                b.n
            ));
        }
        for (i, r) in (b.start..b.end).zip(b.rows) {
            rows[i] = Some(r);
        }
    }
    match rows.iter().position(Option::is_none) {
        Some(i) => Err(format!("row {i} is in no shard's block")),
        None => Ok((labels, rows.into_iter().flatten().collect())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cache::FileStore;

    fn listing(names: &[&str]) -> Vec<Input> {
        names
            .iter()
            .map(|n| Input {
                file: n.into(),
                name: n.to_string(),
                class: None,
            })
            .collect()
    }

    fn record(path: &str, ok: bool) -> String {
        if ok {
            format!(r#"{{"path":"{path}","status":"ok","x":[0,1],"F":[0,1]}}"#)
        } else {
            format!(r#"{{"path":"{path}","status":"error","error":"bad mesh"}}"#)
        }
    }

    #[test]
    fn shards_merge_in_listing_order_and_gaps_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let store = FileStore::new(dir.path());
        let names: Vec<String> = (0..20).map(|i| format!("m{i:02}.off")).collect();
        let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
        let all = listing(&refs);
        let count = 3;
        let plans: Vec<Plan> = (0..count)
            .map(|index| Plan::new("r1", Shard { index, count }, &all, "p".into()))
            .collect();
        assert_eq!(
            plans.iter().map(|p| p.meshes.len()).sum::<usize>(),
            names.len()
        );
        // Shard 0 finished, shard 1 started only, shard 2 never started.
        put_plan(&store, &plans[0]).unwrap();
        put_plan(&store, &plans[1]).unwrap();
        let lines: Vec<String> = plans[0]
            .meshes
            .iter()
            .enumerate()
            .map(|(i, m)| record(&m.path, i != 0))
            .collect();
        put_records(&store, "r1", Shard { index: 0, count }, &lines).unwrap();
        let c = collect(&store, "r1", None).unwrap();
        assert_eq!(c.shards, 3);
        assert_eq!(c.not_started, [2]);
        assert_eq!(c.unfinished.len(), 1);
        assert_eq!(c.unfinished[0].shard, 1);
        assert_eq!(c.unfinished[0].missing.len(), plans[1].meshes.len());
        assert_eq!(
            c.failed,
            [(plans[0].meshes[0].path.clone(), "bad mesh".into())]
        );
        assert!(!c.complete());
        // Finish the rest: every mesh once, in listing order.
        for index in 1..count {
            put_plan(&store, &plans[index as usize]).unwrap();
            let lines: Vec<String> = plans[index as usize]
                .meshes
                .iter()
                .map(|m| record(&m.path, true))
                .collect();
            put_records(&store, "r1", Shard { index, count }, &lines).unwrap();
        }
        let lines: Vec<String> = names
            .iter()
            .map(|n| record(n, n != &plans[0].meshes[0].path))
            .collect();
        let mut ticks = Vec::new();
        let c = collect_with(&store, "r1", None, &mut |d, n| ticks.push((d, n))).unwrap();
        assert_eq!(ticks, [(1, 3), (2, 3), (3, 3)]);
        assert_eq!(c.records, lines);
        assert_eq!(c.failed.len(), 1);
        assert!(c.not_started.is_empty() && c.unfinished.is_empty() && c.problems.is_empty());
        // A second sharding of the same run is ambiguous until one is chosen.
        put_plan(
            &store,
            &Plan::new("r1", Shard { index: 0, count: 2 }, &all, "p".into()),
        )
        .unwrap();
        assert!(matches!(
            collect(&store, "r1", None),
            Err(RunError::Ambiguous { .. })
        ));
        assert_eq!(collect(&store, "r1", Some(3)).unwrap().records.len(), 20);
        assert!(matches!(
            collect(&store, "none", None),
            Err(RunError::Empty { .. })
        ));
    }

    #[test]
    fn shards_of_other_listings_or_parameters_are_problems() {
        let dir = tempfile::tempdir().unwrap();
        let store = FileStore::new(dir.path());
        let a = listing(&["a.off", "b.off", "c.off"]);
        let b = listing(&["a.off", "b.off", "c.off", "d.off"]);
        put_plan(
            &store,
            &Plan::new("r", Shard { index: 0, count: 2 }, &a, "p".into()),
        )
        .unwrap();
        put_plan(
            &store,
            &Plan::new("r", Shard { index: 1, count: 2 }, &b, "q".into()),
        )
        .unwrap();
        let c = collect(&store, "r", None).unwrap();
        assert_eq!(c.problems.len(), 2, "{:?}", c.problems);
    }

    #[test]
    fn run_names_are_plain() {
        for ok in ["nightly-2026-12-12", "a", "x_1.2"] {
            check_name(ok).unwrap();
        }
        for bad in ["", ".hidden", "a/b", "..", "a b", "é"] {
            assert!(check_name(bad).is_err(), "{bad}");
        }
    }
}
