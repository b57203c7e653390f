//! The content-addressed artifact cache.
//!
//! Every artifact of the pipeline (the source index, mesh, operators, eigenbasis, embedding,
//! histogram, curve) is stored once under its [`Key`] ([`keys`]), in the entry format of
//! [`entry`], through a [`Store`] ([`store`]: [`FileStore`] on local disk; [`remote`]:
//! [`RemoteStore`] on S3, GCS or Azure with a local read-through copy). Small records are
//! bincode; eigenvectors and embeddings are raw 64-aligned `f64` arrays that are read back as
//! memory-mapped views ([`F64Array`]). Every read re-hashes the entry; a corrupt, truncated,
//! foreign or older-schema entry is logged, removed and reported as a miss, so the caller
//! recomputes it, and the recomputed value replaces whatever is left under the key
//! ([`Store::replace`]). A write that fails (read-only or full disk) is logged once and the
//! run goes on without caching.
//!
//! With a [`Secret`] ([`secret`]) every entry written carries a MAC instead of a plain hash,
//! and every entry read must carry one this secret made: a well-formed entry written by
//! anyone else (a plain one, or another secret's) is *rejected*, counted once per run
//! ([`Cache::trust_counts`]), never served, and replaced by the recomputed value. A cache
//! without a secret reads plain entries only and leaves keyed ones alone. The run objects in
//! the same store (plans, records, matrix blocks) are sealed the same way ([`objects`]).

pub mod entry;
pub mod keys;
pub mod objects;
#[cfg(feature = "remote")]
pub mod remote;
pub mod secret;
pub mod store;

pub use keys::Key;
#[cfg(feature = "remote")]
pub use remote::RemoteStore;
pub use secret::{Secret, SecretError};
pub use store::{FileStore, NullStore, Store};

use crate::array::F64Array;
use crate::curve::Curve;
use crate::eigen::{Certificate, Eigenbasis, SolveStats};
use crate::embed::Embedding;
use crate::histogram::PairHistogram;
use crate::mesh::{Mesh, MeshReport};
use crate::operators::Operators;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use std::collections::HashSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// A value the cache can store: a stage name, a schema version and an encoding as a bincode
/// record plus an optional flat array.
pub trait Artifact: Sized {
    /// Stage folder and header name.
    const STAGE: &'static str;
    /// Bumped whenever the stage's output or encoding changes meaning.
    const SCHEMA: u32;
    /// The record and the array.
    fn encode(&self) -> (Vec<u8>, &[f64]);
    /// Rebuilds the value; `array` views the entry's array (mapped for large entries).
    fn decode(meta: &[u8], array: F64Array) -> Result<Self, String>;
}

fn to_bincode(v: &impl Serialize) -> Vec<u8> {
    bincode::serde::encode_to_vec(v, bincode::config::standard()).expect("bincode encode")
}

/// Decodes a record, allowing the decoder to claim at most 16 times the record's own size (at
/// least 16 MiB): a length prefix in a damaged or forged record cannot make it allocate more
/// than a bound derived from the entry's size (found by fuzzing the decoders).
fn from_bincode<T: DeserializeOwned>(b: &[u8]) -> Result<T, String> {
    fn decode<T: DeserializeOwned, C: bincode::config::Config>(
        b: &[u8],
        c: C,
    ) -> Result<T, String> {
        let (v, used) = bincode::serde::decode_from_slice(b, c).map_err(|e| e.to_string())?;
        if used != b.len() {
            return Err("trailing bytes in record".into());
        }
        Ok(v)
    }
    let c = bincode::config::standard();
    match b.len() {
        0..=0xF_FFFF => decode(b, c.with_limit::<{ 1 << 24 }>()),
        0x10_0000..=0xFF_FFFF => decode(b, c.with_limit::<{ 1 << 28 }>()),
        0x100_0000..=0xFFF_FFFF => decode(b, c.with_limit::<{ 1 << 32 }>()),
        _ => decode(b, c.with_limit::<{ 1 << 36 }>()),
    }
}

macro_rules! record_artifact {
    ($t:ty, $stage:expr, $schema:expr) => {
        impl Artifact for $t {
            const STAGE: &'static str = $stage;
            const SCHEMA: u32 = $schema;
            fn encode(&self) -> (Vec<u8>, &[f64]) {
                (to_bincode(self), &[])
            }
            fn decode(meta: &[u8], _: F64Array) -> Result<Self, String> {
                from_bincode(meta)
            }
        }
    };
}

/// The source index: a file's bytes (and format) to the mesh they hold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceIndex {
    /// The canonical mesh's key.
    pub mesh: [u8; 32],
    /// The loader's report.
    pub report: MeshReport,
    /// Vertices after clean-up.
    pub n_vertices: usize,
    /// Faces after clean-up.
    pub n_faces: usize,
}

/// A cleaned mesh as cached.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshArtifact {
    /// The mesh.
    pub mesh: Mesh,
}

record_artifact!(SourceIndex, "source", 1);
record_artifact!(MeshArtifact, "mesh", 1);
record_artifact!(Operators, "operators", 1);
// 2: cancelled f64 Gram distances recomputed directly (the closest distance of near-duplicate
// vertices was noise).
record_artifact!(PairHistogram, "histogram", 2);
// 2: the mean axis divides by the mean of the curve's own distribution (`curve::cdf_mean`,
// the same on every build of the pass), not by the pass's moment.
record_artifact!(Curve, "curve", 2);
// 2: the heat-signature distribution joined the parts. 3: their mean-axis curves as above.
record_artifact!(crate::combine::Parts, "parts", 3);

#[derive(Serialize, Deserialize)]
struct EigenMeta {
    eigenvalues: Vec<f64>,
    n: usize,
    residuals: Vec<f64>,
    n_zero: usize,
    certificate: Option<Certificate>,
    stats: SolveStats,
}

impl Artifact for Eigenbasis {
    const STAGE: &'static str = "eigen";
    const SCHEMA: u32 = 1;
    fn encode(&self) -> (Vec<u8>, &[f64]) {
        let meta = EigenMeta {
            eigenvalues: self.eigenvalues.clone(),
            n: self.n,
            residuals: self.residuals.clone(),
            n_zero: self.n_zero,
            certificate: self.certificate.clone(),
            stats: self.stats.clone(),
        };
        (to_bincode(&meta), &self.vectors)
    }
    fn decode(meta: &[u8], array: F64Array) -> Result<Self, String> {
        let m: EigenMeta = from_bincode(meta)?;
        if array.len() != m.n * m.eigenvalues.len() {
            return Err("eigenvector array has the wrong size".into());
        }
        Ok(Eigenbasis {
            eigenvalues: m.eigenvalues,
            n: m.n,
            vectors: array,
            residuals: m.residuals,
            n_zero: m.n_zero,
            certificate: m.certificate,
            stats: m.stats,
        })
    }
}

#[derive(Serialize, Deserialize)]
struct EmbedMeta {
    n: usize,
    dim: usize,
    weights: Vec<f64>,
}

impl Artifact for Embedding {
    const STAGE: &'static str = "embedding";
    const SCHEMA: u32 = 1;
    fn encode(&self) -> (Vec<u8>, &[f64]) {
        let meta = EmbedMeta {
            n: self.n,
            dim: self.dim,
            weights: self.weights.clone(),
        };
        (to_bincode(&meta), &self.data)
    }
    fn decode(meta: &[u8], array: F64Array) -> Result<Self, String> {
        let m: EmbedMeta = from_bincode(meta)?;
        if array.len() != m.n * m.dim {
            return Err("embedding array has the wrong size".into());
        }
        Ok(Embedding {
            n: m.n,
            dim: m.dim,
            data: array,
            weights: m.weights,
        })
    }
}

/// The stage names in pipeline order (the cache's folders): each artifact's own
/// [`Artifact::STAGE`], the one place a name is written.
pub const STAGES: [&str; 8] = [
    SourceIndex::STAGE,
    MeshArtifact::STAGE,
    Operators::STAGE,
    Eigenbasis::STAGE,
    Embedding::STAGE,
    PairHistogram::STAGE,
    Curve::STAGE,
    crate::combine::Parts::STAGE,
];

/// Schema versions, in the order of [`STAGES`].
const SCHEMAS: [u32; 8] = [
    SourceIndex::SCHEMA,
    MeshArtifact::SCHEMA,
    Operators::SCHEMA,
    Eigenbasis::SCHEMA,
    Embedding::SCHEMA,
    PairHistogram::SCHEMA,
    Curve::SCHEMA,
    crate::combine::Parts::SCHEMA,
];

/// Schema version of a stage folder (for `cache verify`).
pub fn schema_of(stage: &str) -> Option<u32> {
    STAGES.iter().position(|s| *s == stage).map(|i| SCHEMAS[i])
}

/// Why a cache could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// A local cache path that is something other than a folder.
    #[error("cache {0}: exists and is not a folder")]
    NotAFolder(String),
    /// Not a URL this build understands.
    #[error("{url}: {reason}")]
    Url {
        /// The location given.
        url: String,
        /// Why.
        reason: String,
    },
    /// The store's client could not be built (missing region, bad credentials format, ...).
    #[error("{url}: {reason}")]
    Store {
        /// The location given.
        url: String,
        /// The client's error.
        reason: String,
    },
    /// The store does not answer (endpoint, bucket, credentials), after the client's retries.
    #[error("cannot use the cache {url}: {reason}")]
    Unreachable {
        /// The location given.
        url: String,
        /// The client's error and its root cause.
        reason: String,
    },
    /// The runtime behind the client could not start.
    #[error("starting the object-store client: {0}")]
    Runtime(#[from] std::io::Error),
}

/// A failed cache write.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {stage} entry to the cache at {location}: {source}")]
pub struct WriteError {
    /// Stage.
    pub stage: &'static str,
    /// Store location.
    pub location: String,
    /// Cause.
    pub source: std::io::Error,
}

/// The typed cache over a store.
pub struct Cache {
    /// The store, its run objects sealed by the secret.
    store: Arc<objects::Sealed>,
    write_failed: AtomicBool,
    secret: Option<Secret>,
    seen: Mutex<Seen>,
}

/// Entries this cache found unusable, each noted once.
#[derive(Default)]
struct Seen {
    /// Keys whose entry was unusable: a put replaces what is there instead of keeping it.
    unusable: HashSet<(&'static str, Key)>,
    /// Of those, how many failed the trust check ([`entry::EntryError::is_rejection`]).
    rejected: usize,
    /// Keyed entries passed over for want of a secret.
    keyed: HashSet<(&'static str, Key)>,
}

/// What the trust checks of a cache turned away so far, each entry counted once.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct TrustCounts {
    /// Entries rejected under the secret (plain ones, or MACs that fail): not served,
    /// recomputed and replaced.
    pub rejected: usize,
    /// Keyed entries a cache without a secret could not check (recomputed, left in place).
    pub keyed_unread: usize,
}

impl std::ops::Sub for TrustCounts {
    type Output = TrustCounts;
    fn sub(self, before: TrustCounts) -> TrustCounts {
        TrustCounts {
            rejected: self.rejected - before.rejected,
            keyed_unread: self.keyed_unread - before.keyed_unread,
        }
    }
}

impl Cache {
    /// A cache over `store`.
    pub fn new(store: Arc<dyn Store>) -> Self {
        Cache {
            store: Arc::new(objects::Sealed::new(store, None)),
            write_failed: AtomicBool::new(false),
            secret: None,
            seen: Mutex::new(Seen::default()),
        }
    }

    /// The same cache with entries keyed by `secret` (none: plain entries).
    pub fn with_secret(mut self, secret: Option<Secret>) -> Self {
        if let Some(s) = &secret {
            tracing::debug!("cache entries are keyed (secret id {})", s.id_hex());
        }
        self.store = Arc::new(objects::Sealed::new(
            self.store.inner().clone(),
            secret.clone(),
        ));
        self.secret = secret;
        self
    }

    /// The secret entries are keyed with, if any.
    pub fn secret(&self) -> Option<&Secret> {
        self.secret.as_ref()
    }

    /// What the trust checks have turned away so far.
    pub fn trust_counts(&self) -> TrustCounts {
        let seen = self.seen.lock().unwrap();
        TrustCounts {
            rejected: seen.rejected,
            keyed_unread: seen.keyed.len(),
        }
    }

    /// Whether `bytes` is a usable entry of this stage and key for this cache.
    fn usable<A: Artifact>(&self, key: &Key) -> impl Fn(&[u8]) -> bool + '_ {
        let key = *key;
        move |b: &[u8]| entry::verify(b, A::STAGE, A::SCHEMA, &key, self.secret.as_ref()).is_ok()
    }

    /// Notes an unusable entry (logged once per key and run) and removes it.
    fn discard<A: Artifact>(&self, key: &Key, why: &entry::EntryError) {
        let first = {
            let mut seen = self.seen.lock().unwrap();
            let first = seen.unusable.insert((A::STAGE, *key));
            if first && why.is_rejection() {
                seen.rejected += 1;
            }
            first
        };
        if first {
            match why {
                e if e.is_rejection() => tracing::warn!(
                    stage = A::STAGE,
                    key = %key,
                    "cache entry rejected ({e}); not served, recomputing and replacing it"
                ),
                e @ entry::EntryError::Version { .. } => tracing::warn!(
                    stage = A::STAGE,
                    key = %key,
                    "unusable cache entry removed ({e}: written by another version of wdd, not read); recomputing"
                ),
                e => tracing::warn!(
                    stage = A::STAGE,
                    key = %key,
                    "unusable cache entry removed ({e}); recomputing"
                ),
            }
        }
        let _ = self
            .store
            .discard_damaged(A::STAGE, key, &self.usable::<A>(key));
    }

    /// A cache that keeps nothing (every artifact is computed).
    pub fn none() -> Self {
        Self::new(Arc::new(NullStore))
    }

    /// A file cache rooted at `dir`.
    pub fn open(dir: impl Into<std::path::PathBuf>) -> Self {
        Self::new(Arc::new(FileStore::new(dir)))
    }

    /// The cache at `location`: a folder, `file:///folder`, or an object-store URL
    /// (`s3://`, `gs://`, `az://`, `abfs://`, `memory://`) whose fetched entries are kept in
    /// the folder `local` (see [`remote`]); an object store must answer one listing request.
    pub fn at(location: &str, local: &str) -> Result<Self, OpenError> {
        Ok(Self::new(open_store(location, local)?))
    }

    /// The store underneath.
    pub fn store(&self) -> &dyn Store {
        &*self.store
    }

    /// Whether some write failed during this run.
    pub fn had_write_failure(&self) -> bool {
        self.write_failed.load(Ordering::Relaxed)
    }

    /// Whether an entry exists (unverified; a corrupt one is still caught by `get`).
    pub fn contains<A: Artifact>(&self, key: &Key) -> bool {
        self.store.contains(A::STAGE, key)
    }

    /// The verified artifact, or `None` (absent, unreadable or corrupt; corrupt ones removed).
    pub fn get<A: Artifact>(&self, key: &Key) -> Option<A> {
        let blob = match self.store.get(A::STAGE, key) {
            Ok(Some(b)) => b,
            Ok(None) => return None,
            Err(e) => {
                tracing::warn!(stage = A::STAGE, key = %key, "cache read failed: {e}");
                return None;
            }
        };
        let layout = match entry::verify(&blob, A::STAGE, A::SCHEMA, key, self.secret.as_ref()) {
            Ok(l) => l,
            Err(entry::EntryError::NoSecret) => {
                let mut seen = self.seen.lock().unwrap();
                if seen.keyed.is_empty() {
                    tracing::warn!(
                        "the cache holds keyed entries and this run has no cache secret \
                         (${}, cache.secret_file): they are recomputed, not read, and left in place",
                        secret::ENV
                    );
                }
                if seen.keyed.insert((A::STAGE, *key)) {
                    tracing::debug!(stage = A::STAGE, key = %key, "keyed entry not read (no secret)");
                }
                return None;
            }
            Err(e) => {
                self.discard::<A>(key, &e);
                return None;
            }
        };
        let (off, len) = layout.array;
        let array = match &blob {
            store::Blob::Mapped(map) if len > 0 => F64Array::mapped(map.clone(), off, len)
                .ok_or_else(|| "misaligned array".to_string()),
            _ => Ok(F64Array::from(
                blob[off..off + len * 8]
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                    .collect::<Vec<_>>(),
            )),
        };
        let decoded = array.and_then(|a| A::decode(&blob[layout.meta.0..layout.meta.1], a));
        match decoded {
            Ok(a) => {
                self.store.touch(A::STAGE, key);
                Some(a)
            }
            Err(why) => {
                // Verified yet undecodable: written by a broken build (or a secret holder).
                let first = self.seen.lock().unwrap().unusable.insert((A::STAGE, *key));
                if first {
                    tracing::warn!(stage = A::STAGE, key = %key, "unusable cache entry removed ({why}); recomputing");
                }
                let _ = self.store.discard_damaged(A::STAGE, key, &|_| false);
                None
            }
        }
    }

    /// Stores an artifact unless present. Errors are returned for the caller to report; after
    /// the first failure further writes are still attempted (space may come back).
    pub fn put<A: Artifact>(&self, key: &Key, a: &A) -> Result<(), WriteError> {
        // Encoding an eigenbasis copies and hashes tens of megabytes: not for a store that
        // keeps nothing (`--no-cache`, `pipeline::compute`).
        if !self.store.keeps() {
            return Ok(());
        }
        let (meta, array) = a.encode();
        let (header, padding) =
            entry::encode_header(A::STAGE, A::SCHEMA, key, &meta, array, self.secret.as_ref());
        let parts: [&[u8]; 4] = [&header, &meta, &padding, entry::array_bytes(array)];
        let replacing = self
            .seen
            .lock()
            .unwrap()
            .unusable
            .contains(&(A::STAGE, *key));
        let written = if replacing {
            self.store
                .replace(A::STAGE, key, &parts, &self.usable::<A>(key))
        } else {
            match self.store.put_if_absent(A::STAGE, key, &parts) {
                // Under a secret, an entry already there that this run never read (a stage
                // recomputed because an earlier one was rejected, say) may be one anyone wrote:
                // it is checked, and replaced unless it carries this secret's MAC. (Without a
                // secret, whatever is there is left: it may be a keyed entry.)
                Ok(false) if self.secret.is_some() => {
                    self.store
                        .replace(A::STAGE, key, &parts, &self.usable::<A>(key))
                }
                other => other,
            }
        };
        written.map(|_| ()).map_err(|source| {
            self.write_failed.store(true, Ordering::Relaxed);
            WriteError {
                stage: A::STAGE,
                location: self.store.location(),
                source,
            }
        })
    }
}

/// The store behind a cache location (see [`Cache::at`]).
pub fn open_store(location: &str, local: &str) -> Result<Arc<dyn Store>, OpenError> {
    if let Some(path) = location.strip_prefix("file://") {
        let url = url::Url::parse(location).map_err(|e| OpenError::Url {
            url: location.to_string(),
            reason: e.to_string(),
        })?;
        let dir = url.to_file_path().map_err(|()| OpenError::Url {
            url: location.to_string(),
            reason: format!("{path:?} is not an absolute local path"),
        })?;
        return Ok(Arc::new(FileStore::new(dir)));
    }
    #[cfg(not(feature = "remote"))]
    if is_url(location) {
        let _ = local;
        return Err(OpenError::Url {
            url: location.to_string(),
            reason: "this build of wdd has no object-store support (the `remote` feature)".into(),
        });
    }
    #[cfg(feature = "remote")]
    if is_url(location) {
        let store = RemoteStore::open(location, local)?;
        // A store that does not answer now is misconfigured far more often than it is out:
        // say so at once rather than run the whole collection uncached.
        store.check()?;
        return Ok(Arc::new(store));
    }
    let path = std::path::Path::new(location);
    if path.exists() && !path.is_dir() {
        return Err(OpenError::NotAFolder(location.to_string()));
    }
    Ok(Arc::new(FileStore::new(location)))
}

/// Whether a cache location is a URL (`scheme://...`) rather than a folder.
pub fn is_url(location: &str) -> bool {
    location.split_once("://").is_some_and(|(scheme, _)| {
        !scheme.is_empty()
            && scheme
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"+-.".contains(&b))
    })
}

/// Entries and bytes of one stage.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct StageUsage {
    /// Entries.
    pub entries: usize,
    /// Bytes.
    pub bytes: u64,
}

/// Entries and bytes per stage.
pub fn stats(store: &dyn Store) -> std::io::Result<Vec<(String, StageUsage)>> {
    let mut per: std::collections::BTreeMap<String, StageUsage> = Default::default();
    for e in store.list()? {
        let u = per.entry(e.stage).or_default();
        u.entries += 1;
        u.bytes += e.bytes;
    }
    let mut out: Vec<(String, StageUsage)> = per.into_iter().collect();
    out.sort_by_key(|(s, _)| STAGES.iter().position(|x| x == s).unwrap_or(usize::MAX));
    Ok(out)
}

/// Result of [`verify_all`].
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct VerifyReport {
    /// Entries that verified.
    pub ok: usize,
    /// Entries removed, with the reason.
    pub removed: Vec<(String, String, String)>,
    /// Of those, entries that failed the trust check under the secret (plain, or a MAC that
    /// fails).
    pub rejected: usize,
    /// Keyed entries left unchecked for want of a secret.
    pub keyed_unchecked: usize,
    /// Leftover temporary files of interrupted writes removed.
    pub temporaries: usize,
}

/// Re-hashes every entry (checking MACs under `secret`); removes (and reports) those that
/// fail, and stale temporaries. Without a secret, keyed entries are counted and left.
pub fn verify_all(store: &dyn Store, secret: Option<&Secret>) -> std::io::Result<VerifyReport> {
    let mut report = VerifyReport {
        temporaries: store.clean_temporaries(std::time::Duration::from_secs(600))?,
        ..Default::default()
    };
    for e in store.list()? {
        let why = match (store.get_origin(&e.stage, &e.key), schema_of(&e.stage)) {
            (_, None) => Some("unknown stage folder".to_string()),
            (Err(err), _) => Some(err.to_string()),
            (Ok(None), _) => continue,
            (Ok(Some(blob)), Some(schema)) => {
                match entry::verify(&blob, &e.stage, schema, &e.key, secret) {
                    Ok(_) => None,
                    Err(entry::EntryError::NoSecret) => {
                        report.keyed_unchecked += 1;
                        continue;
                    }
                    Err(x) => {
                        report.rejected += usize::from(x.is_rejection());
                        Some(x.to_string())
                    }
                }
            }
        };
        match why {
            None => report.ok += 1,
            Some(w) => {
                store.remove(&e.stage, &e.key)?;
                report.removed.push((e.stage, e.key.hex(), w));
            }
        }
    }
    Ok(report)
}

/// Result of [`rekey`].
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct RekeyReport {
    /// Entries the new secret already verified.
    pub current: usize,
    /// Entries verified under the old secret (or plain) and rewritten under the new one.
    pub rekeyed: usize,
    /// Entries neither verified (stage, key, why): left for readers to reject and replace.
    pub unverified: Vec<(String, String, String)>,
}

/// Rewrites every entry that verifies under `old` (`None`: plain entries, trusted as they
/// are) with a MAC under `new`; the payloads are unchanged, so no artifact is recomputed.
/// Entries that verify under neither are reported and left (a mistyped old secret costs
/// nothing).
pub fn rekey(
    store: &dyn Store,
    new: &Secret,
    old: Option<&Secret>,
) -> std::io::Result<RekeyReport> {
    let mut report = RekeyReport::default();
    for e in store.list()? {
        let Some(schema) = schema_of(&e.stage) else {
            report
                .unverified
                .push((e.stage, e.key.hex(), "unknown stage folder".into()));
            continue;
        };
        let Some(blob) = store.get_origin(&e.stage, &e.key)? else {
            continue;
        };
        let is_new = |b: &[u8]| entry::verify(b, &e.stage, schema, &e.key, Some(new)).is_ok();
        if is_new(&blob) {
            report.current += 1;
            continue;
        }
        if let Err(why) = entry::verify(&blob, &e.stage, schema, &e.key, old) {
            report
                .unverified
                .push((e.stage, e.key.hex(), why.to_string()));
            continue;
        }
        let header = entry::reseal_header(&blob, Some(new));
        store.replace(
            &e.stage,
            &e.key,
            &[&header, &blob[entry::HEADER..]],
            &is_new,
        )?;
        report.rekeyed += 1;
    }
    Ok(report)
}

/// Removes least-recently-used entries until the store holds at most `max_bytes`; returns
/// (entries removed, bytes freed).
pub fn gc(store: &dyn Store, max_bytes: u64) -> std::io::Result<(usize, u64)> {
    let mut all = store.list()?;
    let mut total: u64 = all.iter().map(|e| e.bytes).sum();
    all.sort_by_key(|e| e.last_used);
    let (mut n, mut freed) = (0, 0);
    for e in all {
        if total <= max_bytes {
            break;
        }
        store.remove(&e.stage, &e.key)?;
        total -= e.bytes;
        freed += e.bytes;
        n += 1;
    }
    Ok((n, freed))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::mesh::synth;

    #[test]
    fn every_artifact_round_trips_and_large_arrays_are_mapped() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path());
        let mesh = synth::jitter(&synth::torus(2.0, 0.6, 40, 16), 0.01, 1);
        let cfg = Config::default();
        let mut t = crate::pipeline::Timings::default();
        let (ops, basis) = crate::pipeline::spectrum(&mesh, &cfg, &mut t).unwrap();
        let emb = crate::embed::embed(&basis, &cfg.embedding).unwrap();
        let hist = crate::histogram::histogram(&emb, &cfg.histogram).unwrap();
        let curve = crate::curve::curve(&hist, cfg.curve.axis);
        let k = |i: u8| Key([i; 32]);
        cache
            .put(&k(1), &MeshArtifact { mesh: mesh.clone() })
            .unwrap();
        cache.put(&k(2), &ops).unwrap();
        cache.put(&k(3), &basis).unwrap();
        cache.put(&k(4), &emb).unwrap();
        cache.put(&k(5), &hist).unwrap();
        cache.put(&k(6), &curve).unwrap();
        assert_eq!(cache.get::<MeshArtifact>(&k(1)).unwrap().mesh, mesh);
        let o: Operators = cache.get(&k(2)).unwrap();
        assert_eq!(o.stiffness, ops.stiffness);
        assert_eq!(o.mass, ops.mass);
        let b: Eigenbasis = cache.get(&k(3)).unwrap();
        assert!(b.vectors.is_mapped());
        assert_eq!(b.vectors, basis.vectors);
        assert_eq!(b.eigenvalues, basis.eigenvalues);
        let e: Embedding = cache.get(&k(4)).unwrap();
        assert!(e.data.is_mapped());
        assert_eq!(e.data, emb.data);
        // Everything but the build that ran in this process (not stored: it changes nothing).
        assert!(hist.kernel.is_some());
        let stored = PairHistogram {
            kernel: None,
            ..hist.clone()
        };
        assert_eq!(cache.get::<PairHistogram>(&k(5)).unwrap(), stored);
        assert_eq!(cache.get::<Curve>(&k(6)).unwrap(), curve);
        // A wrong key or stage is a miss, never another artifact.
        assert!(cache.get::<Curve>(&k(5)).is_none());
        let usage = stats(cache.store()).unwrap();
        assert_eq!(usage.len(), 6);
        assert_eq!(verify_all(cache.store(), None).unwrap().ok, 6);
        let (removed, _) = gc(cache.store(), 0).unwrap();
        assert_eq!(removed, 6);
    }

    #[test]
    fn corrupt_entries_are_removed_on_read() {
        let dir = tempfile::tempdir().unwrap();
        let cache = Cache::open(dir.path());
        let key = Key([1; 32]);
        let emb = Embedding {
            n: 3,
            dim: 2,
            data: vec![1.0; 6].into(),
            weights: vec![1.0, 2.0],
        };
        cache.put(&key, &emb).unwrap();
        let path = dir
            .path()
            .join("embedding")
            .join(&key.hex()[..2])
            .join(format!("{}.wdd", key.hex()));
        let good = std::fs::read(&path).unwrap();
        // Any flipped byte.
        for at in 0..good.len() {
            let mut bytes = good.clone();
            bytes[at] ^= 0x10;
            std::fs::write(&path, &bytes).unwrap();
            assert!(cache.get::<Embedding>(&key).is_none(), "flip at {at}");
            assert!(!path.exists(), "corrupt entry must be removed");
        }
        // Any truncation.
        for len in [0, 1, 64, 127, 128, good.len() / 2, good.len() - 1] {
            std::fs::write(&path, &good[..len]).unwrap();
            assert!(cache.get::<Embedding>(&key).is_none(), "cut at {len}");
            assert!(!path.exists());
        }
        // Another entry's (valid) bytes under this key.
        let other = Key([2; 32]);
        cache.put(&other, &emb).unwrap();
        let other_path = path
            .parent()
            .unwrap()
            .parent()
            .unwrap()
            .join(&other.hex()[..2])
            .join(format!("{}.wdd", other.hex()));
        std::fs::write(&path, std::fs::read(&other_path).unwrap()).unwrap();
        assert!(cache.get::<Embedding>(&key).is_none(), "foreign entry");
        assert!(cache.get::<Embedding>(&other).is_some());
        // And the intact entry still reads.
        std::fs::write(&path, &good).unwrap();
        assert_eq!(cache.get::<Embedding>(&key).unwrap().weights, emb.weights);
    }

    fn embedding(w: f64) -> Embedding {
        Embedding {
            n: 3,
            dim: 2,
            data: vec![w; 6].into(),
            weights: vec![w, 2.0],
        }
    }

    fn secret(s: &str) -> Secret {
        Secret::from_bytes(s.as_bytes()).unwrap()
    }

    #[test]
    fn a_secret_rejects_planted_entries_counts_them_once_and_replaces_them() {
        let dir = tempfile::tempdir().unwrap();
        let key = Key([1; 32]);
        let (right, forged) = (embedding(1.0), embedding(9.0));
        // A well-formed plain entry with other numbers: served by a cache without a secret.
        Cache::open(dir.path()).put(&key, &forged).unwrap();
        assert_eq!(
            Cache::open(dir.path())
                .get::<Embedding>(&key)
                .unwrap()
                .weights,
            forged.weights
        );
        let keyed = Cache::open(dir.path()).with_secret(Some(secret("the team's cache secret")));
        for _ in 0..3 {
            assert!(keyed.get::<Embedding>(&key).is_none(), "never served");
        }
        assert_eq!(keyed.trust_counts().rejected, 1, "counted once");
        keyed.put(&key, &right).unwrap();
        assert_eq!(keyed.get::<Embedding>(&key).unwrap().weights, right.weights);
        // Another secret's entry (a planted keyed one): rejected and replaced too.
        let other = Cache::open(dir.path()).with_secret(Some(secret("a guessed other secret")));
        assert!(other.get::<Embedding>(&key).is_none());
        other.put(&key, &forged).unwrap();
        assert!(keyed.get::<Embedding>(&key).is_none());
        assert_eq!(
            keyed.trust_counts().rejected,
            1,
            "already noted in this run"
        );
        keyed.put(&key, &right).unwrap();
        let fresh = Cache::open(dir.path()).with_secret(Some(secret("the team's cache secret")));
        assert_eq!(fresh.get::<Embedding>(&key).unwrap().weights, right.weights);
        assert_eq!(fresh.trust_counts(), TrustCounts::default());
        // Without a secret the keyed entry is neither read nor removed, and a put keeps it.
        let plain = Cache::open(dir.path());
        assert!(plain.get::<Embedding>(&key).is_none());
        plain.put(&key, &forged).unwrap();
        assert_eq!(plain.trust_counts().keyed_unread, 1);
        assert_eq!(fresh.get::<Embedding>(&key).unwrap().weights, right.weights);
        let r = verify_all(plain.store(), None).unwrap();
        assert_eq!((r.ok, r.keyed_unchecked, r.removed.len()), (0, 1, 0));
        let r = verify_all(plain.store(), fresh.secret()).unwrap();
        assert_eq!((r.ok, r.rejected, r.removed.len()), (1, 0, 0));
    }

    /// A store that keeps a bad entry in place (deletes refused, as for a writer without
    /// delete permission): the recomputed value still replaces it.
    struct NoDelete(FileStore);

    impl Store for NoDelete {
        fn get(&self, s: &str, k: &Key) -> std::io::Result<Option<store::Blob>> {
            self.0.get(s, k)
        }
        fn contains(&self, s: &str, k: &Key) -> bool {
            self.0.contains(s, k)
        }
        fn put_if_absent(&self, s: &str, k: &Key, p: &[&[u8]]) -> std::io::Result<bool> {
            self.0.put_if_absent(s, k, p)
        }
        fn replace(
            &self,
            s: &str,
            k: &Key,
            p: &[&[u8]],
            u: &dyn Fn(&[u8]) -> bool,
        ) -> std::io::Result<bool> {
            self.0.replace(s, k, p, u)
        }
        fn list(&self) -> std::io::Result<Vec<store::Listed>> {
            self.0.list()
        }
        fn remove(&self, _: &str, _: &Key) -> std::io::Result<()> {
            Err(std::io::ErrorKind::PermissionDenied.into())
        }
        fn touch(&self, s: &str, k: &Key) {
            self.0.touch(s, k)
        }
        fn clean_temporaries(&self, a: std::time::Duration) -> std::io::Result<usize> {
            self.0.clean_temporaries(a)
        }
        fn location(&self) -> String {
            self.0.location()
        }
        fn put_object(&self, n: &str, b: &[u8]) -> std::io::Result<()> {
            self.0.put_object(n, b)
        }
        fn get_object(&self, n: &str) -> std::io::Result<Option<Vec<u8>>> {
            self.0.get_object(n)
        }
        fn list_objects(&self, p: &str) -> std::io::Result<Vec<String>> {
            self.0.list_objects(p)
        }
    }

    #[test]
    fn a_bad_entry_that_cannot_be_removed_is_replaced_and_a_good_one_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let key = Key([5; 32]);
        let s = secret("the team's cache secret");
        Cache::open(dir.path()).put(&key, &embedding(9.0)).unwrap();
        let cache = Cache::new(Arc::new(NoDelete(FileStore::new(dir.path())))).with_secret(Some(s));
        assert!(cache.get::<Embedding>(&key).is_none());
        assert!(cache.contains::<Embedding>(&key), "the delete was refused");
        cache.put(&key, &embedding(1.0)).unwrap();
        assert_eq!(
            cache.get::<Embedding>(&key).unwrap().weights,
            vec![1.0, 2.0]
        );
        // Replacing a key whose entry is good now leaves it.
        let good = |_: &[u8]| true;
        assert!(!cache
            .store()
            .replace("embedding", &key, &[b"junk"], &good)
            .unwrap());
        assert_eq!(
            cache.get::<Embedding>(&key).unwrap().weights,
            vec![1.0, 2.0]
        );
    }

    #[test]
    fn a_put_under_a_secret_replaces_an_unread_plain_entry_and_keeps_a_good_one() {
        let dir = tempfile::tempdir().unwrap();
        let key = Key([8; 32]);
        Cache::open(dir.path()).put(&key, &embedding(9.0)).unwrap();
        let keyed = Cache::open(dir.path()).with_secret(Some(secret("the team's cache secret")));
        // Recomputed without reading the entry first (as a stage after a rejected one is).
        keyed.put(&key, &embedding(1.0)).unwrap();
        let fresh = Cache::open(dir.path()).with_secret(Some(secret("the team's cache secret")));
        assert_eq!(
            fresh.get::<Embedding>(&key).unwrap().weights,
            vec![1.0, 2.0]
        );
        // A good entry stays (write-once for honest writers), and a plain cache keeps keyed ones.
        fresh.put(&key, &embedding(3.0)).unwrap();
        Cache::open(dir.path()).put(&key, &embedding(4.0)).unwrap();
        assert_eq!(
            fresh.get::<Embedding>(&key).unwrap().weights,
            vec![1.0, 2.0]
        );
    }

    #[test]
    fn rekey_keeps_payloads_and_leaves_what_neither_secret_verifies() {
        let dir = tempfile::tempdir().unwrap();
        let (old, new) = (
            secret("the old cache secret!"),
            secret("the new cache secret!"),
        );
        let by_old = Cache::open(dir.path()).with_secret(Some(old.clone()));
        by_old.put(&Key([1; 32]), &embedding(1.0)).unwrap();
        by_old.put(&Key([2; 32]), &embedding(2.0)).unwrap();
        Cache::open(dir.path())
            .put(&Key([3; 32]), &embedding(3.0))
            .unwrap();
        let store = by_old.store();
        let r = rekey(store, &new, Some(&old)).unwrap();
        assert_eq!((r.rekeyed, r.current, r.unverified.len()), (2, 0, 1));
        assert!(
            r.unverified[0].2.contains("not keyed"),
            "{:?}",
            r.unverified
        );
        let by_new = Cache::open(dir.path()).with_secret(Some(new.clone()));
        assert_eq!(
            by_new.get::<Embedding>(&Key([2; 32])).unwrap().weights,
            vec![2.0, 2.0]
        );
        assert!(
            by_old.get::<Embedding>(&Key([1; 32])).is_none(),
            "the old secret is out"
        );
        let r = rekey(store, &new, None).unwrap();
        assert_eq!((r.rekeyed, r.current, r.unverified.len()), (1, 1, 0));
        assert_eq!(
            by_new.get::<Embedding>(&Key([3; 32])).unwrap().weights,
            vec![3.0, 2.0]
        );
        assert_eq!(by_new.trust_counts(), TrustCounts::default());
    }
}
