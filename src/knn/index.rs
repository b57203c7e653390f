//! The index file (`wdd index curves.jsonl --out curves.wddx`): a collection's curves as one
//! memory-mapped structure of arrays, with what the bounds need, verified like cache entries.
//!
//! ```text
//! 0    magic "WDDINDEX"                8 bytes
//! 8    layout version                  u32 LE, then 4 reserved bytes
//! 16   curves n, points m, pivots P    3 x u64 LE
//! 40   meta length, labels length      2 x u64 LE
//! 56   curves per hashed chunk C       u64 LE
//! 64   blake3(header with this field zeroed || every section but x and F)   32 bytes
//! 96   points per sketch S             u64 LE (0: no sketches; layout 1 has none)
//! 104  reserved (zero)                 24 bytes
//! 128  sections, each starting 64-aligned:
//!      meta        JSON: distance, ground metric, axis, params_hash, parameters, version
//!      labels      "path\tclass\n" per curve (class empty when unknown)
//!      offsets     (n + 1) x u64: where each curve's label starts
//!      chunks      ceil(n / C) x 32 bytes: blake3 of a chunk's x values then its F values
//!      pivot ids   P x u64
//!      pivots      n x P f64: each curve's distances to the pivots (the index's distance)
//!      ends        n x 4 f64: (x_0, F_0, x_last, F_last)
//!      sketches    n x S f64: F at `knn::sketch_points` (only when every curve has the first's
//!                  x values and rises: what the envelope test reads before a curve)
//!      x, F        n x m f64 each, curve after curve
//! ```
//!
//! Opening an index verifies the header and every section but the curves themselves (about
//! 80 MB for a million curves); the curves are verified when a search has read them
//! ([`Index::search`]; one hash a curve), so a query costs the curves it touches, not 1.6 GB
//! of hashing. Any damaged byte is an error naming the file; a file is written whole to a
//! temporary name and renamed into place.

use super::{CurveSet, Neighbour, Pivots, Search};
use crate::config::Config;
use crate::curve::{Axis, Columns, DistanceKind, GroundMetric};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU8, Ordering};

const MAGIC: &[u8; 8] = b"WDDINDEX";
/// Layout 2 added the sketches (layout 1 files, which have none, are still read).
const LAYOUT: u32 = 2;
const HEADER: usize = 128;
const HASH_AT: usize = 64;
/// Curves per hashed chunk in the indexes written here: one, so that a query hashes only the
/// curves it read (a search reads thousands of curves spread over the whole collection, which
/// would touch every chunk of a thousand). Any chunk size stored in a header is read.
const CHUNK: usize = 1;

/// What an index was built from and for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// The distance its pivot table holds (queries with another distance are not bounded by it).
    pub distance: DistanceKind,
    /// The ground metric of that distance.
    pub ground: GroundMetric,
    /// The curves' x-axis.
    pub axis: Axis,
    /// [`Config::params_hash`] of the curves.
    pub params_hash: String,
    /// The parameters, when known (a mesh query is computed with them).
    pub params: Option<Config>,
    /// The wdd that wrote it.
    pub version: String,
}

/// A bad or unusable index.
#[derive(Debug, thiserror::Error)]
pub enum IndexError {
    /// The file cannot be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not an index, another layout, or a damaged one.
    #[error("{path}: {reason}")]
    Format {
        /// The file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Curves that cannot share an index.
    #[error("{0}")]
    Curves(String),
}

/// One curve going into an index.
pub struct Entry<'a> {
    /// Path (the record's).
    pub path: &'a str,
    /// Class, if known.
    pub class: Option<&'a str>,
    /// x values.
    pub x: &'a [f64],
    /// F values.
    pub f: &'a [f64],
}

fn pad64(v: &mut Vec<u8>) {
    v.resize(v.len().div_ceil(64) * 64, 0);
}

fn f64_bytes(a: &[f64]) -> &[u8] {
    crate::cache::entry::array_bytes(a)
}

/// Writes an index of `entries` (one length, at least one) with `pivots` pivots for `meta`'s
/// distance to `out`; returns its content hash (hex).
pub fn write(
    out: &Path,
    entries: &[Entry<'_>],
    meta: &Meta,
    pivots: usize,
) -> Result<String, IndexError> {
    write_chunked(out, entries, meta, pivots, CHUNK)
}

/// [`write`] with `chunk` curves per hashed chunk (earlier versions wrote 1024).
fn write_chunked(
    out: &Path,
    entries: &[Entry<'_>],
    meta: &Meta,
    pivots: usize,
    chunk: usize,
) -> Result<String, IndexError> {
    let n = entries.len();
    let m = entries.first().map_or(0, |e| e.x.len());
    if n == 0 || m < 2 {
        return Err(IndexError::Curves("no curves to index".into()));
    }
    if let Some(e) = entries.iter().find(|e| e.x.len() != m || e.f.len() != m) {
        return Err(IndexError::Curves(format!(
            "{}: {} points where the others have {m}; one index holds curves of one length",
            e.path,
            e.x.len()
        )));
    }
    if let Some(e) = entries.iter().find(|e| {
        e.path.contains(['\t', '\n']) || e.class.is_some_and(|c| c.contains(['\t', '\n']))
    }) {
        return Err(IndexError::Curves(format!(
            "{:?}: a path or class with a tab or newline",
            e.path
        )));
    }
    let (x, f, ends) = super::stack(m, entries.iter().map(|e| (e.x, e.f)));
    let set = CurveSet::new(m, &x, &f, &ends);
    let sketch = if super::on_one_grid(set) {
        super::sketches(set)
    } else {
        Vec::new()
    };
    let (ids, table) = if super::is_metric(meta.distance) {
        super::choose_pivots(set, pivots, meta.distance, meta.ground)
    } else {
        (Vec::new(), Vec::new())
    };
    let mut labels = Vec::new();
    let mut offsets = Vec::with_capacity(n + 1);
    for e in entries {
        offsets.push(labels.len() as u64);
        labels.extend_from_slice(e.path.as_bytes());
        labels.push(b'\t');
        labels.extend_from_slice(e.class.unwrap_or("").as_bytes());
        labels.push(b'\n');
    }
    offsets.push(labels.len() as u64);
    let chunks: Vec<u8> = (0..n.div_ceil(chunk))
        .flat_map(|c| *chunk_hash(&x, &f, m, n, chunk, c).as_bytes())
        .collect();
    let meta_json = serde_json::to_vec(meta).expect("meta");
    let mut head = vec![0u8; HEADER];
    head[0..8].copy_from_slice(MAGIC);
    head[8..12].copy_from_slice(&LAYOUT.to_le_bytes());
    for (at, v) in [
        (16, n),
        (24, m),
        (32, ids.len()),
        (40, meta_json.len()),
        (48, labels.len()),
        (56, chunk),
        (
            96,
            if sketch.is_empty() {
                0
            } else {
                super::sketch_points(m).len()
            },
        ),
    ] {
        head[at..at + 8].copy_from_slice(&(v as u64).to_le_bytes());
    }
    let ids_bytes: Vec<u8> = ids.iter().flat_map(|i| i.to_le_bytes()).collect();
    let offset_bytes: Vec<u8> = offsets.iter().flat_map(|o| o.to_le_bytes()).collect();
    let mut verified = Vec::new();
    for s in [
        &meta_json[..],
        &labels,
        &offset_bytes,
        &chunks,
        &ids_bytes,
        f64_bytes(&table),
        f64_bytes(&ends),
        f64_bytes(&sketch),
    ] {
        verified.extend_from_slice(s);
        pad64(&mut verified);
    }
    let mut h = blake3::Hasher::new();
    h.update(&head);
    h.update_rayon(&verified);
    let hash = h.finalize();
    head[HASH_AT..HASH_AT + 32].copy_from_slice(hash.as_bytes());
    let io = |source| IndexError::Io {
        path: out.to_path_buf(),
        source,
    };
    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut tmp = tempfile::NamedTempFile::new_in(dir).map_err(io)?;
    {
        let mut w = std::io::BufWriter::new(tmp.as_file_mut());
        w.write_all(&head).map_err(io)?;
        w.write_all(&verified).map_err(io)?;
        w.write_all(f64_bytes(&x)).map_err(io)?;
        w.write_all(f64_bytes(&f)).map_err(io)?;
        w.flush().map_err(io)?;
    }
    tmp.as_file().sync_all().map_err(io)?;
    // The written pages leave the page cache: queries then read the curves they need back
    // as single pages, rather than map the large folios the writer left (which count in a
    // query's resident set: up to the whole index for a few thousand scattered curves).
    #[cfg(unix)]
    let _ = rustix::fs::fadvise(tmp.as_file(), 0, None, rustix::fs::Advice::DontNeed);
    tmp.persist(out).map_err(|e| io(e.error))?;
    Ok(hash.to_hex().to_string())
}

fn chunk_hash(x: &[f64], f: &[f64], m: usize, n: usize, chunk: usize, c: usize) -> blake3::Hash {
    let r = c * chunk * m..((c + 1) * chunk).min(n) * m;
    let mut h = blake3::Hasher::new();
    h.update(f64_bytes(&x[r.clone()]));
    h.update(f64_bytes(&f[r]));
    h.finalize()
}

/// An open index: the file mapped, its small sections verified.
pub struct Index {
    path: PathBuf,
    map: memmap2::Mmap,
    /// The index's metadata.
    pub meta: Meta,
    /// Curves.
    pub n: usize,
    /// Points per curve.
    pub m: usize,
    /// Content hash (hex).
    pub hash: String,
    p: usize,
    at: Sections,
    /// Curves per hashed chunk.
    chunk: usize,
    /// Points per sketch (0: none).
    sketch: usize,
    /// Per chunk: 0 unchecked, 1 good, 2 damaged.
    checked: Vec<AtomicU8>,
}

#[derive(Clone, Copy, Default)]
struct Sections {
    labels: usize,
    offsets: usize,
    chunks: usize,
    ids: usize,
    table: usize,
    ends: usize,
    sketch: usize,
    x: usize,
    f: usize,
}

impl Index {
    /// Opens and verifies an index (all but its curves' chunks).
    pub fn open(path: &Path) -> Result<Index, IndexError> {
        let bad = |reason: String| IndexError::Format {
            path: path.to_path_buf(),
            reason,
        };
        let file = std::fs::File::open(path).map_err(|source| IndexError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        // SAFETY: index files are written whole and renamed into place, never changed; a
        // file truncated under us while mapped is the one case verification cannot cover.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|source| IndexError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        // Searches read scattered curves: no read-ahead around them (it would map, and count
        // in the process's resident set, most of a large index for a few thousand curves).
        #[cfg(unix)]
        let _ = map.advise(memmap2::Advice::Random);
        if map.len() < HEADER || &map[0..8] != MAGIC {
            return Err(bad("not a wdd index (wdd index writes them)".into()));
        }
        let u64_at = |o: usize| u64::from_le_bytes(map[o..o + 8].try_into().unwrap()) as usize;
        let layout = u32::from_le_bytes(map[8..12].try_into().unwrap());
        if !(1..=LAYOUT).contains(&layout) {
            return Err(bad(format!(
                "index layout {layout}, this wdd reads layouts 1 to {LAYOUT}: rebuild it with wdd index"
            )));
        }
        let (n, m, p, meta_len, labels_len, chunk) = (
            u64_at(16),
            u64_at(24),
            u64_at(32),
            u64_at(40),
            u64_at(48),
            u64_at(56),
        );
        let sketch = u64_at(96);
        let sketch_ok = sketch == 0 || (layout > 1 && sketch == super::sketch_points(m).len());
        if chunk == 0 || n == 0 || m < 2 || !sketch_ok {
            return Err(bad("inconsistent header".into()));
        }
        let up = |v: usize| v.div_ceil(64) * 64;
        let sizes = [
            Some(meta_len),
            Some(labels_len),
            n.checked_add(1).and_then(|v| v.checked_mul(8)),
            n.div_ceil(chunk).checked_mul(32),
            p.checked_mul(8),
            n.checked_mul(p).and_then(|v| v.checked_mul(8)),
            n.checked_mul(32),
            n.checked_mul(sketch).and_then(|v| v.checked_mul(8)),
        ];
        let mut at = HEADER;
        let mut starts = [0usize; 8];
        for (i, s) in sizes.iter().enumerate() {
            let s = s.ok_or_else(|| bad("inconsistent header".into()))?;
            starts[i] = at;
            at = at
                .checked_add(up(s))
                .ok_or_else(|| bad("inconsistent header".into()))?;
        }
        let verified_end = at;
        let curves = n
            .checked_mul(m)
            .and_then(|v| v.checked_mul(8))
            .ok_or_else(|| bad("inconsistent header".into()))?;
        if verified_end.checked_add(2 * curves) != Some(map.len()) {
            return Err(bad(format!(
                "{} bytes where the header needs {} (truncated or damaged)",
                map.len(),
                verified_end.saturating_add(2 * curves)
            )));
        }
        let mut head = [0u8; HEADER];
        head.copy_from_slice(&map[..HEADER]);
        head[HASH_AT..HASH_AT + 32].fill(0);
        let mut h = blake3::Hasher::new();
        h.update(&head);
        h.update_rayon(&map[HEADER..verified_end]);
        let hash = h.finalize();
        if hash.as_bytes() != &map[HASH_AT..HASH_AT + 32] {
            return Err(bad(
                "checksum mismatch: the index is damaged; rebuild it".into()
            ));
        }
        let meta: Meta = serde_json::from_slice(&map[starts[0]..starts[0] + meta_len])
            .map_err(|e| bad(format!("metadata: {e}")))?;
        let at = Sections {
            labels: starts[1],
            offsets: starts[2],
            chunks: starts[3],
            ids: starts[4],
            table: starts[5],
            ends: starts[6],
            sketch: starts[7],
            x: verified_end,
            f: verified_end + curves,
        };
        let index = Index {
            path: path.to_path_buf(),
            map,
            meta,
            n,
            m,
            hash: hash.to_hex().to_string(),
            p,
            at,
            chunk,
            sketch,
            checked: (0..n.div_ceil(chunk)).map(|_| AtomicU8::new(0)).collect(),
        };
        // Every label offset in range and increasing (they are read without checks later).
        let offs = index.offsets();
        if offs.windows(2).any(|w| w[0] > w[1]) || offs[n] as usize != labels_len {
            return Err(bad("label offsets out of order".into()));
        }
        if index.pivot_ids().iter().any(|&i| i as usize >= n) {
            return Err(bad("pivot out of range".into()));
        }
        Ok(index)
    }

    fn f64s(&self, at: usize, len: usize) -> &[f64] {
        // SAFETY: sections start 64-aligned in a page-aligned map, lie inside it (checked by
        // `open`), and any bytes are a valid f64.
        unsafe { std::slice::from_raw_parts(self.map[at..].as_ptr() as *const f64, len) }
    }

    fn u64s(&self, at: usize, len: usize) -> &[u64] {
        // SAFETY: as for `f64s`.
        unsafe { std::slice::from_raw_parts(self.map[at..].as_ptr() as *const u64, len) }
    }

    fn offsets(&self) -> &[u64] {
        self.u64s(self.at.offsets, self.n + 1)
    }

    fn pivot_ids(&self) -> &[u64] {
        self.u64s(self.at.ids, self.p)
    }

    /// The curves (their chunks unverified until [`Index::search`] checks them).
    pub fn curves(&self) -> CurveSet<'_> {
        CurveSet {
            n: self.n,
            m: self.m,
            x: self.f64s(self.at.x, self.n * self.m),
            f: self.f64s(self.at.f, self.n * self.m),
            ends: self.f64s(self.at.ends, self.n * 4),
        }
    }

    /// The curves' sketches (`knn::sketches`), if it has them.
    pub fn sketches(&self) -> Option<&[f64]> {
        (self.sketch > 0).then(|| self.f64s(self.at.sketch, self.n * self.sketch))
    }

    /// The pivots, if the index has any.
    pub fn pivots(&self) -> Option<Pivots<'_>> {
        (self.p > 0).then(|| Pivots {
            ids: self.pivot_ids(),
            table: self.f64s(self.at.table, self.n * self.p),
        })
    }

    /// Curve `i`'s path and class.
    pub fn label(&self, i: usize) -> (&str, Option<&str>) {
        let o = self.offsets();
        let bytes = &self.map[self.at.labels + o[i] as usize..self.at.labels + o[i + 1] as usize];
        let text = std::str::from_utf8(bytes).unwrap_or("");
        let text = text.strip_suffix('\n').unwrap_or(text);
        let (path, class) = text.split_once('\t').unwrap_or((text, ""));
        (path, (!class.is_empty()).then_some(class))
    }

    /// Verifies the chunk holding curve `i` (once); false if it is damaged.
    fn chunk_ok(&self, i: usize) -> bool {
        let c = i / self.chunk;
        match self.checked[c].load(Ordering::Relaxed) {
            1 => true,
            2 => false,
            _ => {
                let set = self.curves();
                let want = &self.map[self.at.chunks + 32 * c..self.at.chunks + 32 * (c + 1)];
                let ok = chunk_hash(set.x, set.f, self.m, self.n, self.chunk, c).as_bytes() == want;
                self.checked[c].store(if ok { 1 } else { 2 }, Ordering::Relaxed);
                ok
            }
        }
    }

    /// The `k` nearest curves to `query` under `kind` (the index's pivots bound it when it is
    /// the index's distance and ground metric), leaving out `exclude`; an error if a chunk
    /// the answer was read from is damaged.
    pub fn search(
        &self,
        query: Columns<'_>,
        k: usize,
        kind: DistanceKind,
        ground: GroundMetric,
        exclude: Option<usize>,
    ) -> Result<Search, IndexError> {
        if query.0.len() != self.m {
            return Err(IndexError::Curves(format!(
                "the query has {} points, the index's curves {}",
                query.0.len(),
                self.m
            )));
        }
        let pivots = self
            .pivots()
            .filter(|_| kind == self.meta.distance && ground == self.meta.ground);
        let s = super::search(
            self.curves(),
            pivots,
            query,
            k,
            kind,
            ground,
            exclude,
            false,
            self.sketches(),
            // A single query reads few curves: computing every curve's integrals (reading
            // them all) would cost more than the distances it could save.
            None,
        );
        if let Some(&i) = s.read.iter().find(|&&i| !self.chunk_ok(i as usize)) {
            return Err(IndexError::Format {
                path: self.path.clone(),
                reason: format!(
                    "checksum mismatch in the curves of chunk {} (curves {}..): the index is damaged; rebuild it",
                    i as usize / self.chunk,
                    i as usize / self.chunk * self.chunk
                ),
            });
        }
        Ok(s)
    }

    /// Verifies every chunk (what `wdd index --verify` does); the first damaged one.
    pub fn verify_all(&self) -> Result<(), IndexError> {
        use rayon::prelude::*;
        let bad = (0..self.checked.len())
            .into_par_iter()
            .find_first(|&c| !self.chunk_ok(c * self.chunk));
        match bad {
            None => Ok(()),
            Some(c) => Err(IndexError::Format {
                path: self.path.clone(),
                reason: format!("checksum mismatch in the curves of chunk {c}"),
            }),
        }
    }
}

/// A neighbour with its label, as `wdd query` prints it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Labelled {
    /// Path.
    pub path: String,
    /// Class.
    pub class: Option<String>,
    /// Distance.
    pub distance: f64,
}

/// Neighbours with their labels, `label(i)` giving curve `i`'s path and class.
pub fn labelled<'a>(
    ns: &[Neighbour],
    label: impl Fn(usize) -> (&'a str, Option<&'a str>),
) -> Vec<Labelled> {
    ns.iter()
        .map(|n| {
            let (path, class) = label(n.index);
            Labelled {
                path: path.to_string(),
                class: class.map(str::to_string),
                distance: n.distance,
            }
        })
        .collect()
}

impl Index {
    /// The labels of neighbours.
    pub fn labelled(&self, ns: &[Neighbour]) -> Vec<Labelled> {
        labelled(ns, |i| self.label(i))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta(distance: DistanceKind) -> Meta {
        Meta {
            distance,
            ground: GroundMetric::default(),
            axis: Axis::Unit,
            params_hash: "h".into(),
            params: None,
            version: crate::VERSION.into(),
        }
    }

    fn data(n: usize, m: usize) -> (Vec<Vec<f64>>, Vec<Vec<f64>>, Vec<String>) {
        let xs = (0..n)
            .map(|_| (0..m).map(|i| i as f64 / (m - 1) as f64).collect())
            .collect();
        let fs = (0..n)
            .map(|c| {
                let p = 0.3 + (c * 37 % 101) as f64 / 30.0;
                (0..m)
                    .map(|i| (i as f64 / (m - 1) as f64).powf(p))
                    .collect()
            })
            .collect();
        let names = (0..n).map(|c| format!("meshes/m{c}.off")).collect();
        (xs, fs, names)
    }

    #[test]
    fn an_index_round_trips_searches_like_brute_force_and_catches_damage() {
        let dir = tempfile::tempdir().unwrap();
        let (n, m) = (2500, 12);
        let (xs, fs, names) = data(n, m);
        let entries: Vec<Entry> = (0..n)
            .map(|i| Entry {
                path: &names[i],
                class: (i % 3 == 0).then_some("even"),
                x: &xs[i],
                f: &fs[i],
            })
            .collect();
        let path = dir.path().join("c.wddx");
        let hash = write(&path, &entries, &meta(DistanceKind::Frechet), 8).unwrap();
        let index = Index::open(&path).unwrap();
        assert_eq!((index.n, index.m, index.hash.clone()), (n, m, hash));
        assert_eq!(index.label(3), ("meshes/m3.off", Some("even")));
        assert_eq!(index.label(4), ("meshes/m4.off", None));
        assert_eq!(index.curves().curve(7), (&xs[7][..], &fs[7][..]));
        index.verify_all().unwrap();
        let g = GroundMetric::default();
        for kind in [DistanceKind::Frechet, DistanceKind::L1] {
            for q in [0, 1234, n - 1] {
                let s = index.search((&xs[q], &fs[q]), 5, kind, g, Some(q)).unwrap();
                let want = super::super::nearest_brute(
                    index.curves(),
                    (&xs[q], &fs[q]),
                    5,
                    kind,
                    g,
                    Some(q),
                );
                assert_eq!(s.neighbours, want);
                if kind == DistanceKind::Frechet {
                    assert!(s.stats.evaluated < n / 4, "{:?}", s.stats);
                }
            }
        }
        // A flipped byte anywhere: caught at open (small sections) or by the search that
        // reads the damaged curves.
        let good = std::fs::read(&path).unwrap();
        let x_at = good.len() - 2 * n * m * 8;
        for at in [10, 70, 200, 300, x_at - 8, x_at + 8, good.len() - 8] {
            let mut b = good.clone();
            b[at] ^= 0x20;
            std::fs::write(&path, &b).unwrap();
            let caught = match Index::open(&path) {
                Err(_) => true,
                Ok(i) => {
                    i.verify_all().is_err()
                        && [0, n - 1].into_iter().any(|q| {
                            i.search((&xs[q], &fs[q]), 3, DistanceKind::L1, g, None)
                                .is_err()
                        })
                }
            };
            assert!(caught, "flip at {at}");
        }
        std::fs::write(&path, &good[..good.len() - 1]).unwrap();
        assert!(Index::open(&path).is_err());
        // Curves of two lengths cannot share an index.
        let short = [0.0, 1.0];
        let mut mixed: Vec<Entry> = entries.into_iter().take(3).collect();
        mixed.push(Entry {
            path: "short",
            class: None,
            x: &short,
            f: &short,
        });
        assert!(write(&path, &mixed, &meta(DistanceKind::Frechet), 2).is_err());
    }

    /// Curves on one grid get sketches, others none; a layout-1 file (no sketches) is read.
    #[test]
    fn sketches_where_curves_share_a_grid_and_layout_1_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let (n, m) = (300, 20);
        let (mut xs, fs, names) = data(n, m);
        let g = GroundMetric::default();
        for shared in [true, false] {
            if !shared {
                xs[7] = xs[7].iter().map(|x| x * 1.01).collect();
            }
            let entries: Vec<Entry> = (0..n)
                .map(|i| Entry {
                    path: &names[i],
                    class: None,
                    x: &xs[i],
                    f: &fs[i],
                })
                .collect();
            let path = dir.path().join("s.wddx");
            write(&path, &entries, &meta(DistanceKind::Frechet), 4).unwrap();
            let index = Index::open(&path).unwrap();
            let want_sketch = shared.then(|| super::super::sketches(index.curves()));
            assert_eq!(index.sketches().map(<[f64]>::to_vec), want_sketch);
            for q in [0, 7, 150] {
                let s = index
                    .search((&xs[q], &fs[q]), 4, DistanceKind::Frechet, g, None)
                    .unwrap();
                let want = super::super::nearest_brute(
                    index.curves(),
                    (&xs[q], &fs[q]),
                    4,
                    DistanceKind::Frechet,
                    g,
                    None,
                );
                assert_eq!(s.neighbours, want, "shared {shared} query {q}");
            }
            if !shared {
                // The same file as layout 1 wrote it (no sketches): read alike.
                let mut b = std::fs::read(&path).unwrap();
                b[8..12].copy_from_slice(&1u32.to_le_bytes());
                b[HASH_AT..HASH_AT + 32].fill(0);
                let end = b.len() - 2 * n * m * 8;
                let mut h = blake3::Hasher::new();
                h.update(&b[..HEADER]);
                h.update(&b[HEADER..end]);
                b[HASH_AT..HASH_AT + 32].copy_from_slice(h.finalize().as_bytes());
                std::fs::write(&path, &b).unwrap();
                let old = Index::open(&path).unwrap();
                assert!(old.sketches().is_none());
                let s = old
                    .search((&xs[3], &fs[3]), 4, DistanceKind::Frechet, g, None)
                    .unwrap();
                assert_eq!(s.neighbours.len(), 4);
                // A layout-1 header that claims sketches is inconsistent.
                b[96..104].copy_from_slice(&16u64.to_le_bytes());
                std::fs::write(&path, &b).unwrap();
                assert!(Index::open(&path).is_err());
            }
        }
    }

    /// Indexes hashed in chunks of other sizes (1024 curves before, a few, one) are read,
    /// searched and checked alike.
    #[test]
    fn any_chunk_size_is_read_and_verified() {
        let dir = tempfile::tempdir().unwrap();
        let (n, m) = (2100, 8);
        let (xs, fs, names) = data(n, m);
        let entries: Vec<Entry> = (0..n)
            .map(|i| Entry {
                path: &names[i],
                class: None,
                x: &xs[i],
                f: &fs[i],
            })
            .collect();
        let g = GroundMetric::default();
        for chunk in [1024, 7, 1] {
            let path = dir.path().join(format!("c{chunk}.wddx"));
            write_chunked(&path, &entries, &meta(DistanceKind::Frechet), 4, chunk).unwrap();
            let index = Index::open(&path).unwrap();
            assert_eq!(index.checked.len(), n.div_ceil(chunk));
            index.verify_all().unwrap();
            let s = index
                .search((&xs[5], &fs[5]), 3, DistanceKind::Frechet, g, None)
                .unwrap();
            let want = super::super::nearest_brute(
                index.curves(),
                (&xs[5], &fs[5]),
                3,
                DistanceKind::Frechet,
                g,
                None,
            );
            assert_eq!(s.neighbours, want);
            // Curve 5's last F value damaged: the search that reads it says so.
            let mut b = std::fs::read(&path).unwrap();
            let at = b.len() - (n - 6) * m * 8 - 8;
            b[at] ^= 0x10;
            std::fs::write(&path, &b).unwrap();
            let index = Index::open(&path).unwrap();
            let e = index.search((&xs[5], &fs[5]), 3, DistanceKind::Frechet, g, None);
            assert!(e.is_err(), "chunk {chunk}");
            assert!(index.verify_all().is_err());
        }
    }
}
