//! The storage interface behind the cache (get, put-if-absent, list, remove) and its file
//! implementation: one file per entry at `<root>/<stage>/<2 hex>/<key>.wdd`, written to a
//! temporary file in the same folder, synced, then linked into place (never replacing an
//! existing entry) so a reader never sees half an entry.

use super::keys::Key;
use std::fs::{self, File};
use std::io::{self, Write};
use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::SystemTime;

/// The bytes of an entry: a read-only memory map, or a copy for small entries.
#[derive(Clone)]
pub enum Blob {
    /// Memory-mapped file (large entries; arrays view it in place).
    Mapped(Arc<memmap2::Mmap>),
    /// Bytes read into memory.
    Bytes(Arc<Vec<u8>>),
}

impl Deref for Blob {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            Blob::Mapped(m) => m,
            Blob::Bytes(b) => b,
        }
    }
}

/// Entries at least this large are memory-mapped rather than read.
const MAP_FROM: u64 = 1 << 16;

/// One stored entry, as listed.
#[derive(Clone, Debug)]
pub struct Listed {
    /// Stage folder.
    pub stage: String,
    /// Key (from the file name).
    pub key: Key,
    /// Size in bytes.
    pub bytes: u64,
    /// Last use (modification time, refreshed on every hit).
    pub last_used: SystemTime,
}

/// What a cache backend provides.
pub trait Store: Send + Sync {
    /// The entry, if present.
    fn get(&self, stage: &str, key: &Key) -> io::Result<Option<Blob>>;
    /// Whether an entry is present (not verified).
    fn contains(&self, stage: &str, key: &Key) -> bool;
    /// Stores `parts` concatenated unless the key is present; `Ok(true)` if this call wrote it.
    fn put_if_absent(&self, stage: &str, key: &Key, parts: &[&[u8]]) -> io::Result<bool>;
    /// Every entry.
    fn list(&self) -> io::Result<Vec<Listed>>;
    /// Deletes an entry (absent is fine).
    fn remove(&self, stage: &str, key: &Key) -> io::Result<()>;
    /// Deletes an entry that [`Store::get`] returned unusable. Stores that returned a local
    /// copy delete the copy, and their own entry only if `usable` rejects it too.
    fn discard_damaged(
        &self,
        stage: &str,
        key: &Key,
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<()> {
        let _ = usable;
        self.remove(stage, key)
    }
    /// Stores `parts` under a key whose entry was found unusable, so that a bad entry cannot
    /// keep the key (write-once would otherwise keep it for ever): creates the entry when
    /// absent; leaves one that `usable` accepts (someone replaced it meanwhile); otherwise
    /// overwrites it, atomically, and on object stores only if it is still the entry judged
    /// (a conditional write on its version). `Ok(true)` if this call wrote.
    fn replace(
        &self,
        stage: &str,
        key: &Key,
        parts: &[&[u8]],
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<bool>;
    /// Records a use, for least-recently-used collection.
    fn touch(&self, stage: &str, key: &Key);
    /// Whether it keeps what is put (false for [`NullStore`]: the cache then skips encoding).
    fn keeps(&self) -> bool {
        true
    }
    /// Removes leftovers of interrupted writes older than `age`; returns how many.
    fn clean_temporaries(&self, age: std::time::Duration) -> io::Result<usize>;
    /// A human-readable location.
    fn location(&self) -> String;
    /// The entry as the backing store holds it, bypassing any local copy (what `verify`
    /// checks). The same as [`Store::get`] for stores without a local copy.
    fn get_origin(&self, stage: &str, key: &Key) -> io::Result<Option<Blob>> {
        self.get(stage, key)
    }
    /// Stores a named object beside the entries (run plans and records), replacing any
    /// object of that name atomically. `name` is a `/`-separated relative path.
    fn put_object(&self, name: &str, bytes: &[u8]) -> io::Result<()>;
    /// A named object, if present.
    fn get_object(&self, name: &str) -> io::Result<Option<Vec<u8>>>;
    /// Names of the objects under `prefix` (a folder name, `/`-separated), sorted.
    fn list_objects(&self, prefix: &str) -> io::Result<Vec<String>>;
}

/// Checks an object name: `/`-separated components of letters, digits, `.`, `_`, `-`, none
/// empty, `.` or `..`, none starting with `.tmp-`.
pub fn check_object_name(name: &str) -> io::Result<()> {
    let ok = !name.is_empty()
        && name.split('/').all(|c| {
            !c.is_empty()
                && c != "."
                && c != ".."
                && !c.starts_with(".tmp-")
                && c.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b))
        });
    if ok {
        Ok(())
    } else {
        Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("not a valid object name: {name:?}"),
        ))
    }
}

/// A store that keeps nothing: every read misses, every write is dropped (`--no-cache`).
pub struct NullStore;

impl Store for NullStore {
    fn get(&self, _: &str, _: &Key) -> io::Result<Option<Blob>> {
        Ok(None)
    }
    fn contains(&self, _: &str, _: &Key) -> bool {
        false
    }
    fn put_if_absent(&self, _: &str, _: &Key, _: &[&[u8]]) -> io::Result<bool> {
        Ok(false)
    }
    fn replace(
        &self,
        _: &str,
        _: &Key,
        _: &[&[u8]],
        _: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<bool> {
        Ok(false)
    }
    fn list(&self) -> io::Result<Vec<Listed>> {
        Ok(Vec::new())
    }
    fn remove(&self, _: &str, _: &Key) -> io::Result<()> {
        Ok(())
    }
    fn touch(&self, _: &str, _: &Key) {}
    fn keeps(&self) -> bool {
        false
    }
    fn clean_temporaries(&self, _: std::time::Duration) -> io::Result<usize> {
        Ok(0)
    }
    fn location(&self) -> String {
        "no cache".into()
    }
    fn put_object(&self, _: &str, _: &[u8]) -> io::Result<()> {
        Err(io::Error::new(
            io::ErrorKind::Unsupported,
            "no cache to store objects in (--no-cache)",
        ))
    }
    fn get_object(&self, _: &str) -> io::Result<Option<Vec<u8>>> {
        Ok(None)
    }
    fn list_objects(&self, _: &str) -> io::Result<Vec<String>> {
        Ok(Vec::new())
    }
}

/// Entries as files under a root folder.
pub struct FileStore {
    root: PathBuf,
    /// Whether writes are synced to disk before they are linked into place (off only for
    /// copies of entries held elsewhere: a copy lost or torn by a crash is caught by
    /// verification and fetched again).
    durable: bool,
}

static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// The folder of named objects (run plans and records); never an entry stage.
pub const OBJECTS: &str = "runs";

/// A fresh temporary file name in `dir` (`.tmp-<tag>-<pid>-<n>`).
fn temporary(dir: &Path, tag: &str) -> PathBuf {
    dir.join(format!(
        ".tmp-{tag}-{}-{}",
        std::process::id(),
        TMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ))
}

fn sync_dir(dir: &Path) {
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

impl FileStore {
    /// A store rooted at `root` (created on first write).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        FileStore {
            root: root.into(),
            durable: true,
        }
    }

    /// A store of copies of entries kept elsewhere: writes are not synced (see `durable`).
    pub fn copies(root: impl Into<PathBuf>) -> Self {
        FileStore {
            root: root.into(),
            durable: false,
        }
    }

    fn path(&self, stage: &str, key: &Key) -> PathBuf {
        let hex = key.hex();
        self.root
            .join(stage)
            .join(&hex[..2])
            .join(format!("{hex}.wdd"))
    }

    /// Like [`Store::put_if_absent`], with the bytes written by `write` (streamed, so a
    /// large entry fetched from elsewhere never has to be in memory whole).
    pub fn put_with(
        &self,
        stage: &str,
        key: &Key,
        write: impl FnOnce(&mut File) -> io::Result<()>,
    ) -> io::Result<bool> {
        self.write_entry(stage, key, write, false)
    }

    /// Writes an entry through a temporary file: linked into place unless one is there, or
    /// (`over`) renamed over whatever is there. Readers that mapped the old file keep its
    /// bytes (a rename never changes a file in place).
    fn write_entry(
        &self,
        stage: &str,
        key: &Key,
        write: impl FnOnce(&mut File) -> io::Result<()>,
        over: bool,
    ) -> io::Result<bool> {
        let path = self.path(stage, key);
        if !over && path.exists() {
            return Ok(false);
        }
        let dir = path.parent().expect("entry has a folder");
        fs::create_dir_all(dir)?;
        let tmp = temporary(dir, &key.hex());
        let result = (|| {
            let mut f = File::create(&tmp)?;
            write(&mut f)?;
            if self.durable {
                f.sync_all()?;
            }
            drop(f);
            if over {
                return fs::rename(&tmp, &path).map(|_| true);
            }
            match fs::hard_link(&tmp, &path) {
                Ok(()) => Ok(true),
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => Ok(false),
                // Filesystems without hard links: rename (replacing an equal entry is harmless).
                Err(_) => fs::rename(&tmp, &path).map(|_| true),
            }
        })();
        let _ = fs::remove_file(&tmp);
        if result.is_ok() && self.durable {
            sync_dir(dir);
        }
        result
    }

    fn walk(&self, mut f: impl FnMut(&str, &Path, &fs::Metadata)) -> io::Result<()> {
        let stages = match fs::read_dir(&self.root) {
            Ok(d) => d,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(e),
        };
        for stage in stages.flatten() {
            if !stage.file_type().is_ok_and(|t| t.is_dir()) || stage.file_name() == OBJECTS {
                continue;
            }
            let name = stage.file_name().to_string_lossy().into_owned();
            for shard in fs::read_dir(stage.path())?.flatten() {
                if !shard.file_type().is_ok_and(|t| t.is_dir()) {
                    continue;
                }
                for file in fs::read_dir(shard.path())?.flatten() {
                    if let Ok(meta) = file.metadata() {
                        if meta.is_file() {
                            f(&name, &file.path(), &meta);
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

impl Store for FileStore {
    fn get(&self, stage: &str, key: &Key) -> io::Result<Option<Blob>> {
        let mut file = match File::open(self.path(stage, key)) {
            Ok(f) => f,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e),
        };
        if file.metadata()?.len() < MAP_FROM {
            let mut v = Vec::new();
            io::Read::read_to_end(&mut file, &mut v)?;
            return Ok(Some(Blob::Bytes(Arc::new(v))));
        }
        // SAFETY: entries are never modified in place (written once, then linked), so the
        // mapped bytes do not change under us; a file truncated by someone else is caught by
        // verification before any value is used, except if truncated while mapped.
        let map = unsafe { memmap2::Mmap::map(&file)? };
        Ok(Some(Blob::Mapped(Arc::new(map))))
    }

    fn contains(&self, stage: &str, key: &Key) -> bool {
        self.path(stage, key).is_file()
    }

    fn put_if_absent(&self, stage: &str, key: &Key, parts: &[&[u8]]) -> io::Result<bool> {
        self.put_with(stage, key, |f| {
            for p in parts {
                f.write_all(p)?;
            }
            Ok(())
        })
    }

    fn replace(
        &self,
        stage: &str,
        key: &Key,
        parts: &[&[u8]],
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<bool> {
        let write = |f: &mut File| {
            for p in parts {
                f.write_all(p)?;
            }
            Ok(())
        };
        // A folder has no conditional rename: the check and the rename are apart by the time
        // of one write, in which an honest writer could only have put an equal entry.
        for _ in 0..4 {
            match self.get(stage, key)? {
                None => {
                    if self.write_entry(stage, key, write, false)? {
                        return Ok(true);
                    }
                }
                Some(b) if usable(&b) => return Ok(false),
                Some(_) => return self.write_entry(stage, key, write, true),
            }
        }
        Ok(false)
    }

    fn list(&self) -> io::Result<Vec<Listed>> {
        let mut out = Vec::new();
        self.walk(|stage, path, meta| {
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            if let Some(key) = name.strip_suffix(".wdd").and_then(Key::from_hex) {
                out.push(Listed {
                    stage: stage.to_string(),
                    key,
                    bytes: meta.len(),
                    last_used: meta.modified().unwrap_or(SystemTime::UNIX_EPOCH),
                });
            }
        })?;
        out.sort_by(|a, b| (&a.stage, a.key).cmp(&(&b.stage, b.key)));
        Ok(out)
    }

    fn remove(&self, stage: &str, key: &Key) -> io::Result<()> {
        match fs::remove_file(self.path(stage, key)) {
            Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        }
    }

    fn touch(&self, stage: &str, key: &Key) {
        if let Ok(f) = File::options().append(true).open(self.path(stage, key)) {
            let _ = f.set_modified(SystemTime::now());
        }
    }

    fn clean_temporaries(&self, age: std::time::Duration) -> io::Result<usize> {
        let now = SystemTime::now();
        let mut stale = Vec::new();
        self.walk(|_, path, meta| {
            let is_tmp = path
                .file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(".tmp-"));
            let old = meta
                .modified()
                .ok()
                .and_then(|m| now.duration_since(m).ok())
                .is_some_and(|d| d >= age);
            if is_tmp && old {
                stale.push(path.to_path_buf());
            }
        })?;
        for p in &stale {
            let _ = fs::remove_file(p);
        }
        Ok(stale.len())
    }

    fn location(&self) -> String {
        self.root.display().to_string()
    }

    fn put_object(&self, name: &str, bytes: &[u8]) -> io::Result<()> {
        check_object_name(name)?;
        let path = self.root.join(name);
        let dir = path.parent().expect("object has a folder");
        fs::create_dir_all(dir)?;
        let tmp = temporary(dir, "object");
        let result = (|| {
            let mut f = File::create(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()?;
            fs::rename(&tmp, &path)
        })();
        if result.is_err() {
            let _ = fs::remove_file(&tmp);
        } else {
            sync_dir(dir);
        }
        result
    }

    fn get_object(&self, name: &str) -> io::Result<Option<Vec<u8>>> {
        check_object_name(name)?;
        match fs::read(self.root.join(name)) {
            Ok(b) => Ok(Some(b)),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(e),
        }
    }

    fn list_objects(&self, prefix: &str) -> io::Result<Vec<String>> {
        check_object_name(prefix)?;
        fn walk(dir: &Path, name: &str, out: &mut Vec<String>) -> io::Result<()> {
            let entries = match fs::read_dir(dir) {
                Ok(d) => d,
                Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
                Err(e) => return Err(e),
            };
            for e in entries.flatten() {
                let file = e.file_name().to_string_lossy().into_owned();
                if file.starts_with(".tmp-") {
                    continue;
                }
                let full = format!("{name}/{file}");
                match e.file_type() {
                    Ok(t) if t.is_dir() => walk(&e.path(), &full, out)?,
                    Ok(t) if t.is_file() => out.push(full),
                    _ => {}
                }
            }
            Ok(())
        }
        let mut out = Vec::new();
        walk(&self.root.join(prefix), prefix, &mut out)?;
        out.sort();
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn put_if_absent_get_list_remove() {
        let dir = tempfile::tempdir().unwrap();
        let s = FileStore::new(dir.path());
        let k = Key([9; 32]);
        assert!(s.get("eigen", &k).unwrap().is_none());
        assert!(s.put_if_absent("eigen", &k, &[b"abc", b"def"]).unwrap());
        assert!(!s.put_if_absent("eigen", &k, &[b"zzz"]).unwrap());
        assert_eq!(&*s.get("eigen", &k).unwrap().unwrap(), b"abcdef");
        let l = s.list().unwrap();
        assert_eq!(l.len(), 1);
        assert_eq!((l[0].stage.as_str(), l[0].key, l[0].bytes), ("eigen", k, 6));
        s.put_object("runs/a/x.json", b"1").unwrap();
        s.put_object("runs/a/x.json", b"22").unwrap();
        s.put_object("runs/a/b/y.json", b"3").unwrap();
        assert_eq!(s.get_object("runs/a/x.json").unwrap().unwrap(), b"22");
        assert_eq!(s.get_object("runs/a/z.json").unwrap(), None);
        assert_eq!(
            s.list_objects("runs/a").unwrap(),
            ["runs/a/b/y.json", "runs/a/x.json"]
        );
        assert!(s.list_objects("runs/none").unwrap().is_empty());
        for bad in ["", "/x", "a//b", "a/../b", "a/.tmp-x", "a b"] {
            assert!(s.put_object(bad, b"").is_err(), "{bad:?}");
        }
        assert_eq!(s.list().unwrap().len(), 1, "objects are not entries");
        s.remove("eigen", &k).unwrap();
        assert!(!s.contains("eigen", &k));
        assert_eq!(s.clean_temporaries(std::time::Duration::ZERO).unwrap(), 0);
    }
}
