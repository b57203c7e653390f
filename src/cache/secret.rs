//! The cache secret: what turns every entry's hash into a MAC.
//!
//! Without a secret an entry's hash (blake3 over its header and payload) catches damage but
//! not intent: anyone who can write to the store can write a well-formed entry with other
//! numbers. With one, the hash is blake3's keyed mode under a key derived from the secret, so
//! only a holder of the secret can write an entry that a holder accepts. The secret is read
//! from a file (`WDD_CACHE_SECRET_FILE`, else `cache.secret_file`), never from a command line,
//! and never appears in a log, record, error message or entry: entries carry a 4-byte *id*
//! derived separately, so a reader can say "written with another secret" without learning
//! anything about the key.

use std::fmt;
use std::path::{Path, PathBuf};

/// The environment variable naming the secret file (it overrides `cache.secret_file`).
pub const ENV: &str = "WDD_CACHE_SECRET_FILE";

/// The shortest secret accepted, in bytes (128 bits when random).
pub const MIN_LEN: usize = 16;

const MAC_CONTEXT: &str = "wdd 2026-12 cache entry MAC v1";
const ID_CONTEXT: &str = "wdd 2026-12 cache secret id v1";

/// A loaded secret: the MAC key and its public id. `Debug` shows the id only.
#[derive(Clone, PartialEq, Eq)]
pub struct Secret {
    mac_key: [u8; 32],
    id: [u8; 4],
}

/// Why no secret could be loaded. No variant carries any byte of the file.
#[derive(Debug, thiserror::Error)]
pub enum SecretError {
    /// The file cannot be read.
    #[error("cache secret file {path}: {source}")]
    Unreadable {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is empty (or only white space).
    #[error("cache secret file {path} is empty")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// Readable or writable by users other than its owner (and its group).
    #[error(
        "cache secret file {path} has mode {mode:o}: anyone on the machine may read or change it; \
         make it 0600 or 0400 (chmod 600)"
    )]
    Exposed {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// Fewer than [`MIN_LEN`] bytes.
    #[error(
        "cache secret file {path} holds {len} bytes; a secret needs at least {MIN_LEN} \
         (make one with `head -c 32 /dev/urandom | base64 > FILE`)"
    )]
    TooShort {
        /// The file.
        path: PathBuf,
        /// Its length after trimming.
        len: usize,
    },
}

impl Secret {
    /// The secret of these bytes (at least [`MIN_LEN`]; the caller trims).
    pub fn from_bytes(bytes: &[u8]) -> Option<Secret> {
        if bytes.len() < MIN_LEN {
            return None;
        }
        let id = blake3::derive_key(ID_CONTEXT, bytes);
        Some(Secret {
            mac_key: blake3::derive_key(MAC_CONTEXT, bytes),
            id: id[..4].try_into().expect("4 bytes"),
        })
    }

    /// Reads a secret file: its bytes less surrounding white space (so `echo s > f` and a
    /// Kubernetes Secret both work). Refuses a file other users may read or write (mode
    /// `o+r`/`o+w`, or group-writable); warns when its group may read it (a Kubernetes Secret
    /// with an `fsGroup` is 0440).
    pub fn from_file(path: &Path) -> Result<Secret, SecretError> {
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            if let Ok(m) = std::fs::metadata(path) {
                let mode = m.permissions().mode() & 0o777;
                if mode & 0o027 != 0 {
                    return Err(SecretError::Exposed {
                        path: path.to_path_buf(),
                        mode,
                    });
                }
                if mode & 0o040 != 0 {
                    tracing::warn!(
                        "cache secret file {} is readable by its group (mode {mode:o})",
                        path.display()
                    );
                }
            }
        }
        let raw = std::fs::read(path).map_err(|source| SecretError::Unreadable {
            path: path.to_path_buf(),
            source,
        })?;
        let bytes = raw.trim_ascii();
        if bytes.is_empty() {
            return Err(SecretError::Empty {
                path: path.to_path_buf(),
            });
        }
        Secret::from_bytes(bytes).ok_or(SecretError::TooShort {
            path: path.to_path_buf(),
            len: bytes.len(),
        })
    }

    /// The secret the environment or the configuration names: `$WDD_CACHE_SECRET_FILE` if
    /// set (even to something unusable: a named secret that cannot be read is an error, never
    /// a silent fallback to unkeyed entries), else `configured`, else none.
    pub fn resolve(configured: Option<&Path>) -> Result<Option<Secret>, SecretError> {
        Self::resolve_with(std::env::var_os(ENV).map(PathBuf::from), configured)
    }

    /// [`Secret::resolve`] with the environment's value given.
    pub fn resolve_with(
        env: Option<PathBuf>,
        configured: Option<&Path>,
    ) -> Result<Option<Secret>, SecretError> {
        match env.as_deref().or(configured) {
            Some(p) => Secret::from_file(p).map(Some),
            None => Ok(None),
        }
    }

    /// The MAC key (blake3 keyed mode).
    pub(crate) fn mac_key(&self) -> &[u8; 32] {
        &self.mac_key
    }

    /// The public id written into keyed entries' headers.
    pub fn id(&self) -> [u8; 4] {
        self.id
    }

    /// The id as 8 hex digits.
    pub fn id_hex(&self) -> String {
        hex4(self.id)
    }
}

/// 4 bytes as 8 hex digits.
pub fn hex4(id: [u8; 4]) -> String {
    id.iter().map(|b| format!("{b:02x}")).collect()
}

impl fmt::Debug for Secret {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Secret(id {})", self.id_hex())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    fn chmod(f: &Path, mode: u32) {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(f, std::fs::Permissions::from_mode(mode)).unwrap();
    }

    #[test]
    fn files_are_trimmed_short_and_empty_ones_refused_and_nothing_leaks() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("s");
        std::fs::write(&f, "correct horse battery staple\n").unwrap();
        #[cfg(unix)]
        {
            for (mode, ok) in [
                (0o644, false),
                (0o602, false),
                (0o620, false),
                (0o440, true),
            ] {
                chmod(&f, mode);
                let r = Secret::from_file(&f);
                assert_eq!(r.is_ok(), ok, "mode {mode:o}");
                if let Err(e) = r {
                    assert!(matches!(e, SecretError::Exposed { .. }));
                    assert!(!e.to_string().contains("horse"), "{e}");
                }
            }
            chmod(&f, 0o600);
        }
        let a = Secret::from_file(&f).unwrap();
        std::fs::write(&f, "  correct horse battery staple").unwrap();
        assert_eq!(
            Secret::from_file(&f).unwrap(),
            a,
            "white space is not the secret"
        );
        std::fs::write(&f, "correct horse battery stapler").unwrap();
        let b = Secret::from_file(&f).unwrap();
        assert_ne!(a, b);
        assert_ne!(a.id(), b.id());
        assert_ne!(
            &a.mac_key()[..4],
            &a.id(),
            "the id is not a part of the key"
        );
        assert!(!format!("{a:?}").contains("horse"));
        std::fs::write(&f, " \n").unwrap();
        assert!(matches!(
            Secret::from_file(&f),
            Err(SecretError::Empty { .. })
        ));
        std::fs::write(&f, "hunter2").unwrap();
        let e = Secret::from_file(&f).unwrap_err();
        assert!(matches!(e, SecretError::TooShort { len: 7, .. }));
        assert!(!e.to_string().contains("hunter2"), "{e}");
        let missing = dir.path().join("missing");
        assert!(matches!(
            Secret::from_file(&missing),
            Err(SecretError::Unreadable { .. })
        ));
        // The environment wins over the configuration, and a bad one is an error.
        std::fs::write(&f, "correct horse battery staple").unwrap();
        assert_eq!(
            Secret::resolve_with(Some(f.clone()), Some(&missing)).unwrap(),
            Some(a.clone())
        );
        assert!(Secret::resolve_with(Some(missing.clone()), Some(&f)).is_err());
        assert_eq!(Secret::resolve_with(None, Some(&f)).unwrap(), Some(a));
        assert_eq!(Secret::resolve_with(None, None).unwrap(), None);
    }
}
