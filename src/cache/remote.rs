//! The cache on an object store (`s3://`, `gs://`, `az://`, `memory://`) through the
//! `object_store` crate, with a local read-through copy.
//!
//! Entries keep the file store's layout under the URL's prefix
//! (`<prefix>/<stage>/<2 hex>/<key>.wdd`) and stay write-once: a put is `PutMode::Create`
//! (S3 `If-None-Match: *`), and a put that finds the key taken is a successful no-op, so
//! shards racing on one key all succeed and the entry is whichever complete upload landed
//! first. Reads go through a local [`FileStore`]: an entry fetched once is streamed into it and
//! memory-mapped from there, so large arrays are viewed in place as with a local cache, and a
//! second read costs no request. Every read is still verified by the [`Cache`](super::Cache)
//! above; an entry found unusable is removed from both places, and its recomputed value
//! replaces it with a conditional write on the version judged (`PutMode::Update`, S3
//! `If-Match`), so a bad entry, damaged or planted, never keeps its key. The object store's own retries
//! (exponential back-off on 5xx and timeouts) apply to every request.
//!
//! The interface is synchronous (the pipeline's workers are plain threads): every call blocks
//! on a small Tokio runtime owned by the store.

use super::keys::Key;
use super::store::{check_object_name, Blob, FileStore, Listed, Store};
use super::OpenError;
use futures::{StreamExt, TryStreamExt};
use object_store::path::Path as ObjectPath;
use object_store::{ObjectStore, ObjectStoreExt, PutMode, PutOptions, PutPayload};
use std::future::Future;
use std::io::{self, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Entries in an object store, read through a local folder.
pub struct RemoteStore {
    store: Arc<dyn ObjectStore>,
    prefix: ObjectPath,
    url: String,
    local: FileStore,
    runtime: tokio::runtime::Runtime,
    /// Set once the store has refused a conditional put (then: check, then overwrite).
    no_conditional_put: AtomicBool,
    /// Set once the store has refused a conditional overwrite (then: overwrite).
    no_conditional_update: AtomicBool,
    /// After a request failed for want of the store (network, server, credentials, after the
    /// client's own retries): until when further reads, and writes, fail at once, and why.
    /// A failed read closes both; a failed write only writes (read-only credentials still read).
    outage: [Mutex<Option<(Instant, String)>>; 2],
}

/// What a request does, for [`RemoteStore::request`]'s outages.
#[derive(Clone, Copy, PartialEq)]
enum Access {
    Read = 0,
    Write = 1,
}

/// How long requests fail fast after the store stopped answering (then one is tried again).
const OUTAGE: Duration = Duration::from_secs(60);

/// Whether an error means the store is not there for us (as opposed to an answer about a key).
fn is_outage(e: &object_store::Error) -> bool {
    matches!(
        e,
        object_store::Error::Generic { .. }
            | object_store::Error::PermissionDenied { .. }
            | object_store::Error::Unauthenticated { .. }
            | object_store::Error::JoinError { .. }
    )
}

fn to_io(e: object_store::Error) -> io::Error {
    let kind = match &e {
        object_store::Error::NotFound { .. } => io::ErrorKind::NotFound,
        object_store::Error::PermissionDenied { .. } => io::ErrorKind::PermissionDenied,
        object_store::Error::Unauthenticated { .. } => io::ErrorKind::PermissionDenied,
        _ => io::ErrorKind::Other,
    };
    io::Error::new(kind, e)
}

impl RemoteStore {
    /// Opens `url` (`s3://bucket/prefix`, `gs://bucket/prefix`, `az://container/prefix`,
    /// `abfs://...`, `memory:///`), with credentials and endpoints from the environment as the
    /// providers' own tools read them (`AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`,
    /// `AWS_REGION`, `AWS_ENDPOINT`, `AWS_ALLOW_HTTP`, `GOOGLE_SERVICE_ACCOUNT`,
    /// `AZURE_STORAGE_ACCOUNT_NAME`, `AZURE_STORAGE_ACCOUNT_KEY`, ...). Fetched entries are
    /// kept under `local`.
    pub fn open(url: &str, local: impl Into<std::path::PathBuf>) -> Result<Self, OpenError> {
        use object_store::ObjectStoreScheme as S;
        let bad = |reason: String| OpenError::Url {
            url: url.to_string(),
            reason,
        };
        let parsed = url::Url::parse(url).map_err(|e| bad(e.to_string()))?;
        const KNOWN: &str = "a folder, file:///folder, s3://, gs://, az://, abfs:// or memory://";
        let (scheme, path) = S::parse(&parsed)
            .map_err(|_| bad(format!("not a cache location wdd supports ({KNOWN})")))?;
        let built: Result<Arc<dyn ObjectStore>, object_store::Error> = match scheme {
            S::AmazonS3 => object_store::aws::AmazonS3Builder::from_env()
                .with_url(url)
                .build()
                .map(|s| Arc::new(s) as _),
            S::GoogleCloudStorage => object_store::gcp::GoogleCloudStorageBuilder::from_env()
                .with_url(url)
                .build()
                .map(|s| Arc::new(s) as _),
            S::MicrosoftAzure => object_store::azure::MicrosoftAzureBuilder::from_env()
                .with_url(url)
                .build()
                .map(|s| Arc::new(s) as _),
            S::Memory => Ok(Arc::new(object_store::memory::InMemory::new())),
            other => {
                return Err(bad(format!(
                    "{other:?} stores are not supported as caches ({KNOWN})"
                )))
            }
        };
        let store = built.map_err(|e| OpenError::Store {
            url: url.to_string(),
            reason: e.to_string(),
        })?;
        let prefix = ObjectPath::parse(path).map_err(|e| bad(e.to_string()))?;
        Self::with_store(store, prefix, url, local)
    }

    /// A store over an existing client (tests, embedding applications).
    pub fn with_store(
        store: Arc<dyn ObjectStore>,
        prefix: ObjectPath,
        url: &str,
        local: impl Into<std::path::PathBuf>,
    ) -> Result<Self, OpenError> {
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("wdd-object-store")
            .enable_all()
            .build()?;
        Ok(RemoteStore {
            store,
            prefix,
            url: url.trim_end_matches('/').to_string(),
            local: FileStore::copies(local),
            runtime,
            no_conditional_put: AtomicBool::new(false),
            no_conditional_update: AtomicBool::new(false),
            outage: [Mutex::new(None), Mutex::new(None)],
        })
    }

    /// Runs one request. While the store is out for this kind of access (a request of it
    /// failed for want of the store within the last [`OUTAGE`]), fails at once instead, so
    /// that a run against an unreachable store goes on uncached at full speed rather than
    /// waiting out the client's retries request after request.
    fn request<T>(
        &self,
        access: Access,
        fut: impl Future<Output = object_store::Result<T>>,
    ) -> object_store::Result<T> {
        self.request_gated(access, true, fut)
    }

    /// [`RemoteStore::request`], tried even during an outage unless `gated`: for the run's own
    /// objects (plans, records), which are few and are its results, so that one cache write
    /// lost to a dropped connection cannot cost a shard its records.
    fn request_gated<T>(
        &self,
        access: Access,
        gated: bool,
        fut: impl Future<Output = object_store::Result<T>>,
    ) -> object_store::Result<T> {
        if let Some((until, why)) = gated
            .then(|| self.outage[access as usize].lock().unwrap().clone())
            .flatten()
        {
            if Instant::now() < until {
                return Err(object_store::Error::Generic {
                    store: "wdd",
                    source: format!("{} is unavailable ({why})", self.url).into(),
                });
            }
        }
        let result = self.runtime.block_on(fut);
        let closes: &[Access] = match access {
            Access::Read => &[Access::Read, Access::Write],
            Access::Write => &[Access::Write],
        };
        match &result {
            Err(e) if is_outage(e) => {
                for &a in closes {
                    let mut outage = self.outage[a as usize].lock().unwrap();
                    if outage.is_none() && a == access {
                        tracing::warn!(
                            store = %self.url,
                            "object store unavailable for {}: {e}; they fail at once for {} s",
                            if a == Access::Read { "reads" } else { "writes" },
                            OUTAGE.as_secs()
                        );
                    }
                    *outage = Some((Instant::now() + OUTAGE, e.to_string()));
                }
            }
            _ => {
                for &a in closes {
                    *self.outage[a as usize].lock().unwrap() = None;
                }
            }
        }
        result
    }

    /// One listing request: whether the store answers (with these credentials) at all.
    pub fn check(&self) -> Result<(), OpenError> {
        let listed = self
            .runtime
            .block_on(self.store.list_with_delimiter(Some(&self.prefix)));
        listed.map(|_| ()).map_err(|e| {
            // The client nests each layer's message in the next one; its first and its root
            // cause say it all.
            let mut root: &dyn std::error::Error = &e;
            while let Some(s) = root.source() {
                root = s;
            }
            let (top, root) = (e.to_string(), root.to_string());
            let top = top.lines().next().unwrap_or_default().to_string();
            OpenError::Unreachable {
                url: self.url.clone(),
                reason: if top.contains(&root) {
                    top
                } else {
                    format!("{top}: {root}")
                },
            }
        })
    }

    fn entry(&self, stage: &str, key: &Key) -> ObjectPath {
        let hex = key.hex();
        self.object(&format!("{stage}/{}/{hex}.wdd", &hex[..2]))
    }

    fn object(&self, name: &str) -> ObjectPath {
        name.split('/')
            .fold(self.prefix.clone(), |p, part| p.join(part))
    }

    /// The part of `location` below the prefix, as `/`-separated components.
    fn relative(&self, location: &ObjectPath) -> Option<Vec<String>> {
        let parts = location.prefix_match(&self.prefix)?;
        Some(parts.map(|p| p.as_ref().to_string()).collect())
    }

    /// Fetches an object whole into memory; `None` if absent.
    fn fetch(&self, path: &ObjectPath) -> io::Result<Option<Vec<u8>>> {
        match self.request(Access::Read, async {
            self.store.get(path).await?.bytes().await
        }) {
            Ok(b) => Ok(Some(b.to_vec())),
            Err(object_store::Error::NotFound { .. }) => Ok(None),
            Err(e) => Err(to_io(e)),
        }
    }

    /// Streams an entry into the local copy; `Ok(false)` if the store does not have it.
    fn fetch_to_local(&self, stage: &str, key: &Key) -> io::Result<bool> {
        let path = self.entry(stage, key);
        let got = self.request(Access::Read, self.store.get(&path));
        let result = match got {
            Ok(r) => r,
            Err(object_store::Error::NotFound { .. }) => return Ok(false),
            Err(e) => return Err(to_io(e)),
        };
        let mut stream = Some(result.into_stream());
        self.local.put_with(stage, key, |file| {
            let mut s = stream.take().expect("written once");
            self.runtime.block_on(async {
                while let Some(chunk) = s.next().await {
                    file.write_all(&chunk.map_err(to_io)?)?;
                }
                Ok(())
            })
        })?;
        Ok(true)
    }

    fn put_remote(&self, path: &ObjectPath, payload: PutPayload) -> io::Result<bool> {
        if !self.no_conditional_put.load(Ordering::Relaxed) {
            let opts = PutOptions::from(PutMode::Create);
            match self.request(
                Access::Write,
                self.store.put_opts(path, payload.clone(), opts),
            ) {
                Ok(_) => return Ok(true),
                Err(object_store::Error::AlreadyExists { .. }) => return Ok(false),
                Err(object_store::Error::NotImplemented { .. }) => {
                    tracing::warn!(
                        store = %self.url,
                        "the object store refuses conditional puts; checking before writing instead"
                    );
                    self.no_conditional_put.store(true, Ordering::Relaxed);
                }
                Err(e) => return Err(to_io(e)),
            }
        }
        // Without conditional puts two writers of one key can both upload; the entries are
        // equal in meaning and each upload is atomic, so the survivor is a whole entry.
        if self.request(Access::Read, self.store.head(path)).is_ok() {
            return Ok(false);
        }
        self.request(Access::Write, self.store.put(path, payload))
            .map(|_| true)
            .map_err(to_io)
    }

    /// [`Store::replace`] on the store: the entry there is fetched with its version and judged;
    /// an unusable one is overwritten only if still that version (else judged again).
    fn replace_remote(
        &self,
        path: &ObjectPath,
        payload: PutPayload,
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<bool> {
        for _ in 0..4 {
            let got = self.request(Access::Read, async {
                let r = self.store.get(path).await?;
                let meta = r.meta.clone();
                Ok((meta, r.bytes().await?))
            });
            let version = match got {
                Err(object_store::Error::NotFound { .. }) => {
                    if self.put_remote(path, payload.clone())? {
                        return Ok(true);
                    }
                    continue;
                }
                Err(e) => return Err(to_io(e)),
                Ok((_, bytes)) if usable(&bytes) => return Ok(false),
                Ok((meta, _)) => object_store::UpdateVersion {
                    e_tag: meta.e_tag,
                    version: meta.version,
                },
            };
            if version.e_tag.is_some() && !self.no_conditional_update.load(Ordering::Relaxed) {
                let opts = PutOptions::from(PutMode::Update(version));
                match self.request(
                    Access::Write,
                    self.store.put_opts(path, payload.clone(), opts),
                ) {
                    Ok(_) => return Ok(true),
                    // Changed since it was judged: judge the new one.
                    Err(object_store::Error::Precondition { .. })
                    | Err(object_store::Error::NotFound { .. }) => continue,
                    Err(object_store::Error::NotImplemented { .. }) => {
                        tracing::warn!(
                            store = %self.url,
                            "the object store refuses conditional overwrites; unusable entries are overwritten unconditionally"
                        );
                        self.no_conditional_update.store(true, Ordering::Relaxed);
                    }
                    Err(e) => return Err(to_io(e)),
                }
            }
            // Each upload is atomic; at worst an honest writer's equal entry is overwritten.
            return self
                .request(Access::Write, self.store.put(path, payload))
                .map(|_| true)
                .map_err(to_io);
        }
        Ok(false)
    }
}

impl Store for RemoteStore {
    fn get(&self, stage: &str, key: &Key) -> io::Result<Option<Blob>> {
        // The local folder is only an accelerator: if it fails, read from the store.
        match self.local.get(stage, key) {
            Ok(Some(b)) => return Ok(Some(b)),
            Ok(None) => {}
            Err(e) => tracing::debug!(stage, key = %key, "local copy unreadable: {e}"),
        }
        match self.fetch_to_local(stage, key) {
            Ok(false) => return Ok(None),
            Ok(true) => {
                if let Ok(Some(b)) = self.local.get(stage, key) {
                    return Ok(Some(b));
                }
            }
            Err(e) => {
                tracing::debug!(stage, key = %key, "no local copy ({e}); reading into memory");
            }
        }
        self.get_origin(stage, key)
    }

    fn get_origin(&self, stage: &str, key: &Key) -> io::Result<Option<Blob>> {
        Ok(self
            .fetch(&self.entry(stage, key))?
            .map(|v| Blob::Bytes(Arc::new(v))))
    }

    fn contains(&self, stage: &str, key: &Key) -> bool {
        self.local.contains(stage, key)
            || self
                .request(Access::Read, self.store.head(&self.entry(stage, key)))
                .is_ok()
    }

    fn put_if_absent(&self, stage: &str, key: &Key, parts: &[&[u8]]) -> io::Result<bool> {
        let payload: PutPayload = parts
            .iter()
            .map(|p| bytes::Bytes::copy_from_slice(p))
            .collect();
        let wrote = self.put_remote(&self.entry(stage, key), payload)?;
        // The local copy saves the next read a request; failing to keep it loses nothing.
        if let Err(e) = self.local.put_if_absent(stage, key, parts) {
            tracing::debug!(stage, key = %key, "local copy not kept: {e}");
        }
        Ok(wrote)
    }

    fn replace(
        &self,
        stage: &str,
        key: &Key,
        parts: &[&[u8]],
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<bool> {
        let payload: PutPayload = parts
            .iter()
            .map(|p| bytes::Bytes::copy_from_slice(p))
            .collect();
        let wrote = self.replace_remote(&self.entry(stage, key), payload, usable)?;
        if let Err(e) = self.local.replace(stage, key, parts, usable) {
            tracing::debug!(stage, key = %key, "local copy not kept: {e}");
        }
        Ok(wrote)
    }

    fn list(&self) -> io::Result<Vec<Listed>> {
        let metas: Vec<object_store::ObjectMeta> = self
            .request(
                Access::Read,
                self.store.list(Some(&self.prefix)).try_collect(),
            )
            .map_err(to_io)?;
        let mut out: Vec<Listed> = metas
            .into_iter()
            .filter_map(|m| {
                let parts = self.relative(&m.location)?;
                let [stage, _, file] = parts.as_slice() else {
                    return None;
                };
                let key = Key::from_hex(file.strip_suffix(".wdd")?)?;
                Some(Listed {
                    stage: stage.clone(),
                    key,
                    bytes: m.size,
                    last_used: m.last_modified.into(),
                })
            })
            .collect();
        out.sort_by(|a, b| (&a.stage, a.key).cmp(&(&b.stage, b.key)));
        Ok(out)
    }

    fn remove(&self, stage: &str, key: &Key) -> io::Result<()> {
        if let Err(e) = self.local.remove(stage, key) {
            tracing::debug!(stage, key = %key, "local copy not removed: {e}");
        }
        match self.request(Access::Write, self.store.delete(&self.entry(stage, key))) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(to_io(e)),
        }
    }

    fn discard_damaged(
        &self,
        stage: &str,
        key: &Key,
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<()> {
        let had_copy = self.local.contains(stage, key);
        if let Err(e) = self.local.remove(stage, key) {
            tracing::debug!(stage, key = %key, "local copy not removed: {e}");
        }
        if had_copy {
            // The copy may have been damaged here (copies are not synced): keep the store's
            // entry for everyone else if it is whole.
            let intact = match self.get_origin(stage, key)? {
                Some(blob) => usable(&blob),
                None => return Ok(()),
            };
            if intact {
                tracing::debug!(stage, key = %key, "damaged local copy dropped; the stored entry is whole");
                return Ok(());
            }
        }
        self.remove(stage, key)
    }

    fn touch(&self, stage: &str, key: &Key) {
        // Objects cannot be touched without rewriting them; least-recently-used collection
        // of the store itself goes by upload time (or the bucket's lifecycle rules).
        self.local.touch(stage, key);
    }

    fn clean_temporaries(&self, age: std::time::Duration) -> io::Result<usize> {
        // Uploads are atomic: only the local copy can hold leftovers.
        self.local.clean_temporaries(age)
    }

    fn location(&self) -> String {
        self.url.clone()
    }

    fn put_object(&self, name: &str, bytes: &[u8]) -> io::Result<()> {
        check_object_name(name)?;
        let payload = PutPayload::from(bytes::Bytes::copy_from_slice(bytes));
        self.request_gated(
            Access::Write,
            false,
            self.store.put(&self.object(name), payload),
        )
        .map(|_| ())
        .map_err(to_io)
    }

    fn get_object(&self, name: &str) -> io::Result<Option<Vec<u8>>> {
        check_object_name(name)?;
        self.fetch(&self.object(name))
    }

    fn list_objects(&self, prefix: &str) -> io::Result<Vec<String>> {
        check_object_name(prefix)?;
        let metas: Vec<object_store::ObjectMeta> = self
            .request(
                Access::Read,
                self.store.list(Some(&self.object(prefix))).try_collect(),
            )
            .map_err(to_io)?;
        let mut out: Vec<String> = metas
            .iter()
            .filter_map(|m| Some(self.relative(&m.location)?.join("/")))
            .collect();
        out.sort();
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn memory(local: &std::path::Path) -> RemoteStore {
        RemoteStore::open("memory:///", local).unwrap()
    }

    #[test]
    fn entries_are_write_once_and_read_through_a_local_copy() {
        let dir = tempfile::tempdir().unwrap();
        let s = memory(&dir.path().join("local"));
        let k = Key([7; 32]);
        assert!(s.get("eigen", &k).unwrap().is_none());
        assert!(!s.contains("eigen", &k));
        assert!(s.put_if_absent("eigen", &k, &[b"abc", b"def"]).unwrap());
        assert!(!s.put_if_absent("eigen", &k, &[b"zzz"]).unwrap());
        assert_eq!(&*s.get_origin("eigen", &k).unwrap().unwrap(), b"abcdef");
        // Drop the local copy: the next read fetches it again.
        s.local.remove("eigen", &k).unwrap();
        assert!(!s.local.contains("eigen", &k));
        assert_eq!(&*s.get("eigen", &k).unwrap().unwrap(), b"abcdef");
        assert!(s.local.contains("eigen", &k));
        let l = s.list().unwrap();
        assert_eq!(l.len(), 1);
        assert_eq!((l[0].stage.as_str(), l[0].key, l[0].bytes), ("eigen", k, 6));
        s.put_object("runs/r/a.json", b"1").unwrap();
        s.put_object("runs/r/a.json", b"2").unwrap();
        assert_eq!(s.get_object("runs/r/a.json").unwrap().unwrap(), b"2");
        assert_eq!(s.list_objects("runs/r").unwrap(), ["runs/r/a.json"]);
        assert_eq!(s.list().unwrap().len(), 1, "objects are not entries");
        s.remove("eigen", &k).unwrap();
        assert!(s.get("eigen", &k).unwrap().is_none());
        assert!(s.list().unwrap().is_empty());
    }

    #[test]
    fn a_bad_entry_is_overwritten_by_version_and_a_good_one_is_left() {
        let dir = tempfile::tempdir().unwrap();
        let s = memory(&dir.path().join("local"));
        let k = Key([6; 32]);
        let good = |b: &[u8]| b.starts_with(b"good");
        assert!(s.put_if_absent("curve", &k, &[b"planted"]).unwrap());
        // Write-once keeps it from a plain put ...
        assert!(!s.put_if_absent("curve", &k, &[b"good 1"]).unwrap());
        // ... a replacement overwrites it, in the store and in the local copy.
        assert!(s.replace("curve", &k, &[b"good 1"], &good).unwrap());
        assert_eq!(&*s.get_origin("curve", &k).unwrap().unwrap(), b"good 1");
        assert_eq!(&*s.local.get("curve", &k).unwrap().unwrap(), b"good 1");
        // A racing replacement finds a good entry and leaves it.
        assert!(!s.replace("curve", &k, &[b"good 2"], &good).unwrap());
        assert_eq!(&*s.get_origin("curve", &k).unwrap().unwrap(), b"good 1");
        // Absent: created.
        s.remove("curve", &k).unwrap();
        assert!(s.replace("curve", &k, &[b"good 3"], &good).unwrap());
        assert_eq!(&*s.get("curve", &k).unwrap().unwrap(), b"good 3");
    }

    #[test]
    fn a_damaged_local_copy_does_not_cost_the_store_its_entry() {
        use crate::embed::Embedding;
        let dir = tempfile::tempdir().unwrap();
        let store = Arc::new(memory(&dir.path().join("local")));
        let cache = crate::cache::Cache::new(store.clone());
        let emb = Embedding {
            n: 3,
            dim: 2,
            data: vec![1.0; 6].into(),
            weights: vec![1.0, 2.0],
        };
        let key = Key([4; 32]);
        cache.put(&key, &emb).unwrap();
        let copy = dir
            .path()
            .join("local/embedding")
            .join(&key.hex()[..2])
            .join(format!("{}.wdd", key.hex()));
        let mut bytes = std::fs::read(&copy).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        std::fs::write(&copy, &bytes).unwrap();
        assert!(
            cache.get::<Embedding>(&key).is_none(),
            "the damaged copy is not used"
        );
        assert!(
            store.get_origin("embedding", &key).unwrap().is_some(),
            "store keeps it"
        );
        assert_eq!(cache.get::<Embedding>(&key).unwrap().weights, emb.weights);
        // Damaged in the store itself: gone from both.
        let path = store.entry("embedding", &key);
        store
            .runtime
            .block_on(store.store.put(&path, PutPayload::from(bytes.clone())))
            .unwrap();
        store.local.remove("embedding", &key).unwrap();
        assert!(cache.get::<Embedding>(&key).is_none());
        assert!(store.get_origin("embedding", &key).unwrap().is_none());
        assert!(!store.local.contains("embedding", &key));
    }

    /// A store with read-only credentials: every write is refused.
    #[derive(Debug)]
    struct ReadOnly(Arc<object_store::memory::InMemory>);

    impl std::fmt::Display for ReadOnly {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "read-only")
        }
    }

    fn denied() -> object_store::Error {
        object_store::Error::Generic {
            store: "S3",
            source: "403 Forbidden: AccessDenied".into(),
        }
    }

    #[async_trait::async_trait]
    impl ObjectStore for ReadOnly {
        async fn put_opts(
            &self,
            _: &ObjectPath,
            _: PutPayload,
            _: PutOptions,
        ) -> object_store::Result<object_store::PutResult> {
            Err(denied())
        }
        async fn put_multipart_opts(
            &self,
            _: &ObjectPath,
            _: object_store::PutMultipartOptions,
        ) -> object_store::Result<Box<dyn object_store::MultipartUpload>> {
            Err(denied())
        }
        async fn get_opts(
            &self,
            l: &ObjectPath,
            o: object_store::GetOptions,
        ) -> object_store::Result<object_store::GetResult> {
            self.0.get_opts(l, o).await
        }
        fn delete_stream(
            &self,
            locations: futures::stream::BoxStream<'static, object_store::Result<ObjectPath>>,
        ) -> futures::stream::BoxStream<'static, object_store::Result<ObjectPath>> {
            Box::pin(locations.map(|_| Err(denied())))
        }
        fn list(
            &self,
            p: Option<&ObjectPath>,
        ) -> futures::stream::BoxStream<'static, object_store::Result<object_store::ObjectMeta>>
        {
            self.0.list(p)
        }
        async fn list_with_delimiter(
            &self,
            p: Option<&ObjectPath>,
        ) -> object_store::Result<object_store::ListResult> {
            self.0.list_with_delimiter(p).await
        }
        async fn copy_opts(
            &self,
            _: &ObjectPath,
            _: &ObjectPath,
            _: object_store::CopyOptions,
        ) -> object_store::Result<()> {
            Err(denied())
        }
    }

    #[test]
    fn refused_writes_do_not_stop_reads() {
        let dir = tempfile::tempdir().unwrap();
        let mem = Arc::new(object_store::memory::InMemory::new());
        let rw =
            RemoteStore::with_store(mem.clone(), "p".into(), "mem", dir.path().join("a")).unwrap();
        let (have, new) = (Key([1; 32]), Key([2; 32]));
        rw.put_if_absent("curve", &have, &[b"entry"]).unwrap();
        let ro = RemoteStore::with_store(
            Arc::new(ReadOnly(mem)),
            "p".into(),
            "ro",
            dir.path().join("b"),
        )
        .unwrap();
        assert!(ro.put_if_absent("curve", &new, &[b"x"]).is_err());
        // Cache writes now fail at once (a run's own objects are still tried, and refused);
        // reads still go to the store.
        assert!(ro.put_if_absent("curve", &Key([4; 32]), &[b"y"]).is_err());
        assert!(ro.put_object("runs/r/x", b"1").is_err());
        assert_eq!(&*ro.get("curve", &have).unwrap().unwrap(), b"entry");
        assert!(ro.contains("curve", &have));
        assert!(ro.get("curve", &new).unwrap().is_none());
    }

    #[test]
    fn large_entries_fetched_from_the_store_are_memory_mapped() {
        let dir = tempfile::tempdir().unwrap();
        let s = memory(&dir.path().join("local"));
        let k = Key([8; 32]);
        let big = vec![7u8; 1 << 20];
        s.put_if_absent("eigen", &k, &[&big]).unwrap();
        s.local.remove("eigen", &k).unwrap();
        match s.get("eigen", &k).unwrap().unwrap() {
            Blob::Mapped(m) => assert_eq!(&m[..], &big[..]),
            Blob::Bytes(_) => panic!("a fetched large entry must be mapped from its local copy"),
        }
        // With no usable local folder the entry still reads, from memory.
        let file = dir.path().join("not-a-folder");
        std::fs::write(&file, b"x").unwrap();
        let t = RemoteStore::with_store(s.store.clone(), s.prefix.clone(), "memory:///", &file)
            .unwrap();
        assert_eq!(&*t.get("eigen", &k).unwrap().unwrap(), &big[..]);
    }

    #[test]
    fn racing_puts_of_one_key_all_succeed_and_one_entry_stands() {
        let dir = tempfile::tempdir().unwrap();
        let s = Arc::new(memory(&dir.path().join("local")));
        let k = Key([3; 32]);
        let wrote: Vec<bool> = std::thread::scope(|sc| {
            let hs: Vec<_> = (0..8u8)
                .map(|i| {
                    let s = s.clone();
                    sc.spawn(move || s.put_if_absent("curve", &k, &[&[i; 1000]]).unwrap())
                })
                .collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(wrote.iter().filter(|w| **w).count(), 1, "{wrote:?}");
        let b = s.get_origin("curve", &k).unwrap().unwrap();
        assert_eq!(b.len(), 1000);
        assert!(b.iter().all(|x| *x == b[0]), "one writer's bytes, whole");
    }
}
