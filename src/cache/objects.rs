//! Run objects (shard plans, records, matrix blocks: [`crate::run`]) under the cache secret.
//!
//! `wdd collect` serves the curves it finds in a run's record objects, so they need the same
//! protection as entries. [`Sealed`] wraps the store a [`Cache`](super::Cache) uses: with a
//! secret, every object written gets a trailer line holding a MAC over its name and bytes,
//!
//! ```text
//! <the object's bytes>\n#wdd-mac:v1:<secret id, 8 hex>:<keyed blake3 of id, name and bytes, 64 hex>\n
//! ```
//!
//! and every object read must carry one this secret made (it is returned without the
//! trailer). A plain object under a secret, or a MAC that fails, is an error naming the object
//! (the run's shard is then rerun, which rewrites it); without a secret a sealed object is an
//! error saying a secret is needed. Entries pass through untouched (they carry their own MAC).
//! A MAC binds an object to its name, so one shard's records cannot pose as another's; an
//! older object of the same name (an earlier rerun of the shard) can be put back by a bucket
//! writer, and is then checked against the plan like any rerun.

use super::keys::Key;
use super::secret::{hex4, Secret};
use super::store::{Blob, Listed, Store};
use std::io;
use std::sync::Arc;

const TAG: &[u8] = b"\n#wdd-mac:v1:";
/// Trailer length: tag, 8 hex, ':', 64 hex, '\n'.
const TRAILER: usize = TAG.len() + 8 + 1 + 64 + 1;

/// The MAC of an object's name and bytes (and the id its trailer claims).
fn mac(secret: &Secret, id: &[u8], name: &str, bytes: &[u8]) -> blake3::Hash {
    let mut h = blake3::Hasher::new_keyed(secret.mac_key());
    h.update(b"wdd run object v1\0");
    h.update(id);
    h.update(b"\0");
    h.update(name.as_bytes());
    h.update(b"\0");
    h.update(bytes);
    h.finalize()
}

/// `bytes` with the trailer of `secret`.
pub fn seal(secret: &Secret, name: &str, bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len() + TRAILER);
    out.extend_from_slice(bytes);
    out.extend_from_slice(TAG);
    let id = secret.id_hex();
    out.extend_from_slice(id.as_bytes());
    out.push(b':');
    out.extend_from_slice(mac(secret, id.as_bytes(), name, bytes).to_hex().as_bytes());
    out.push(b'\n');
    out
}

/// Splits a sealed object into its bytes, the id and the MAC (hex); `None` if not sealed.
fn trailer(sealed: &[u8]) -> Option<(&[u8], &[u8], &[u8])> {
    let at = sealed.len().checked_sub(TRAILER)?;
    let (bytes, t) = sealed.split_at(at);
    let rest = t.strip_prefix(TAG)?;
    (rest[8] == b':' && rest[TRAILER - TAG.len() - 1] == b'\n')
        .then(|| (bytes, &rest[..8], &rest[9..73]))
}

/// The bytes of an object read under `secret` (or none), or why it cannot be trusted.
pub fn open<'a>(secret: Option<&Secret>, name: &str, sealed: &'a [u8]) -> Result<&'a [u8], String> {
    match (trailer(sealed), secret) {
        (None, None) => Ok(sealed),
        (None, Some(_)) => Err(format!(
            "run object {name} is not keyed (written without the cache secret): rejected; rerun its shard"
        )),
        (Some(_), None) => Err(format!(
            "run object {name} is keyed: reading it needs the cache secret (${})",
            super::secret::ENV
        )),
        (Some((bytes, id, tag)), Some(s)) => {
            if tag == mac(s, id, name, bytes).to_hex().as_bytes() {
                Ok(bytes)
            } else {
                Err(format!(
                    "run object {name}: MAC mismatch (it claims secret {}, this reader's is {}): \
                     rejected; rerun its shard",
                    String::from_utf8_lossy(id),
                    hex4(s.id())
                ))
            }
        }
    }
}

/// A store whose run objects are sealed by a secret (see the module header).
pub struct Sealed {
    inner: Arc<dyn Store>,
    secret: Option<Secret>,
}

impl Sealed {
    /// `inner` with objects sealed by `secret` (none: plain objects, sealed ones refused).
    pub fn new(inner: Arc<dyn Store>, secret: Option<Secret>) -> Self {
        Sealed { inner, secret }
    }

    /// The store underneath.
    pub fn inner(&self) -> &Arc<dyn Store> {
        &self.inner
    }
}

impl Store for Sealed {
    fn get(&self, stage: &str, key: &Key) -> io::Result<Option<Blob>> {
        self.inner.get(stage, key)
    }
    fn contains(&self, stage: &str, key: &Key) -> bool {
        self.inner.contains(stage, key)
    }
    fn put_if_absent(&self, stage: &str, key: &Key, parts: &[&[u8]]) -> io::Result<bool> {
        self.inner.put_if_absent(stage, key, parts)
    }
    fn replace(
        &self,
        stage: &str,
        key: &Key,
        parts: &[&[u8]],
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<bool> {
        self.inner.replace(stage, key, parts, usable)
    }
    fn list(&self) -> io::Result<Vec<Listed>> {
        self.inner.list()
    }
    fn remove(&self, stage: &str, key: &Key) -> io::Result<()> {
        self.inner.remove(stage, key)
    }
    fn discard_damaged(
        &self,
        stage: &str,
        key: &Key,
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<()> {
        self.inner.discard_damaged(stage, key, usable)
    }
    fn touch(&self, stage: &str, key: &Key) {
        self.inner.touch(stage, key)
    }
    fn keeps(&self) -> bool {
        self.inner.keeps()
    }
    fn clean_temporaries(&self, age: std::time::Duration) -> io::Result<usize> {
        self.inner.clean_temporaries(age)
    }
    fn location(&self) -> String {
        self.inner.location()
    }
    fn get_origin(&self, stage: &str, key: &Key) -> io::Result<Option<Blob>> {
        self.inner.get_origin(stage, key)
    }
    fn put_object(&self, name: &str, bytes: &[u8]) -> io::Result<()> {
        match &self.secret {
            Some(s) => self.inner.put_object(name, &seal(s, name, bytes)),
            None => self.inner.put_object(name, bytes),
        }
    }
    fn get_object(&self, name: &str) -> io::Result<Option<Vec<u8>>> {
        let Some(sealed) = self.inner.get_object(name)? else {
            return Ok(None);
        };
        match open(self.secret.as_ref(), name, &sealed) {
            Ok(bytes) => Ok(Some(bytes.to_vec())),
            Err(why) => {
                tracing::warn!("{why}");
                Err(io::Error::new(io::ErrorKind::InvalidData, why))
            }
        }
    }
    fn list_objects(&self, prefix: &str) -> io::Result<Vec<String>> {
        self.inner.list_objects(prefix)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objects_round_trip_under_their_secret_and_nothing_else() {
        let a = Secret::from_bytes(b"the first cache secret").unwrap();
        let b = Secret::from_bytes(b"the other cache secret").unwrap();
        for bytes in [&b""[..], b"{\"a\": 1}\n", b"no newline", b"x\n#wdd-mac:v1:"] {
            let s = seal(&a, "runs/r/ingest/2/0.records.jsonl", bytes);
            assert_eq!(
                open(Some(&a), "runs/r/ingest/2/0.records.jsonl", &s),
                Ok(bytes)
            );
            assert!(open(Some(&b), "runs/r/ingest/2/0.records.jsonl", &s).is_err());
            // Bound to its name: another shard's records cannot pose as these.
            assert!(open(Some(&a), "runs/r/ingest/2/1.records.jsonl", &s).is_err());
            assert!(open(None, "runs/r/ingest/2/0.records.jsonl", &s)
                .unwrap_err()
                .contains("needs the cache secret"));
            // A plain object under a secret.
            assert!(open(Some(&a), "n", bytes)
                .unwrap_err()
                .contains("not keyed"));
            assert_eq!(open(None, "n", bytes), Ok(bytes));
            // Any flipped byte.
            for i in 0..s.len() {
                let mut x = s.clone();
                x[i] ^= 0x01;
                assert!(
                    open(Some(&a), "runs/r/ingest/2/0.records.jsonl", &x).is_err(),
                    "{i}"
                );
            }
        }
    }

    #[test]
    fn a_sealed_store_seals_objects_and_passes_entries_through() {
        let dir = tempfile::tempdir().unwrap();
        let inner: Arc<dyn Store> = Arc::new(super::super::FileStore::new(dir.path()));
        let a = Secret::from_bytes(b"the first cache secret").unwrap();
        let keyed = Sealed::new(inner.clone(), Some(a));
        keyed.put_object("runs/r/x.json", b"{}\n").unwrap();
        assert_eq!(keyed.get_object("runs/r/x.json").unwrap().unwrap(), b"{}\n");
        assert_eq!(
            inner.get_object("runs/r/x.json").unwrap().unwrap().len(),
            3 + TRAILER
        );
        let plain = Sealed::new(inner.clone(), None);
        assert!(plain.get_object("runs/r/x.json").is_err());
        // A bucket writer replaces the object with a plain one: the keyed reader refuses it.
        inner
            .put_object("runs/r/x.json", b"{\"forged\": 1}\n")
            .unwrap();
        let e = keyed.get_object("runs/r/x.json").unwrap_err();
        assert!(e.to_string().contains("not keyed"), "{e}");
        assert_eq!(keyed.get_object("runs/r/none.json").unwrap(), None);
        let k = Key([1; 32]);
        keyed.put_if_absent("curve", &k, &[b"entry"]).unwrap();
        assert_eq!(&*inner.get("curve", &k).unwrap().unwrap(), b"entry");
    }
}
