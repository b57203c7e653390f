//! Content addresses: a [`Key`] is a blake3 hash. A mesh's key hashes its canonical geometry;
//! every later artifact's key hashes its parent's key, the stage name, the stage's schema
//! version and the parameters that affect that stage (as canonical JSON: sorted keys,
//! shortest round-trip floats), so a parameter change invalidates exactly the stages after it.

use serde::Serialize;
use std::fmt;

/// A 32-byte blake3 content address.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Key(pub [u8; 32]);

impl Key {
    /// Lower-case hex.
    pub fn hex(&self) -> String {
        blake3::Hash::from(self.0).to_hex().to_string()
    }
    /// Parses 64 hex digits.
    pub fn from_hex(s: &str) -> Option<Key> {
        blake3::Hash::from_hex(s).ok().map(|h| Key(*h.as_bytes()))
    }
}

impl From<blake3::Hash> for Key {
    fn from(h: blake3::Hash) -> Self {
        Key(*h.as_bytes())
    }
}

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Key({})", &self.hex()[..16])
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.hex())
    }
}

impl Serialize for Key {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.hex())
    }
}

/// `blake3(parent || stage || schema || canonical_json(params))`.
pub fn derive(parent: &Key, stage: &str, schema: u32, params: &impl Serialize) -> Key {
    let json =
        serde_json::to_vec(&serde_json::to_value(params).expect("params serialise")).expect("json");
    let mut h = blake3::Hasher::new();
    h.update(b"wdd-key-v1\0");
    h.update(&parent.0);
    h.update(stage.as_bytes());
    h.update(&[0]);
    h.update(&schema.to_le_bytes());
    h.update(&json);
    h.finalize().into()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_depend_on_every_input_and_parse_back() {
        let p = Key([7; 32]);
        let a = derive(&p, "eigen", 1, &serde_json::json!({"k": 100, "tol": 1e-12}));
        assert_eq!(
            a,
            derive(&p, "eigen", 1, &serde_json::json!({"tol": 1e-12, "k": 100}))
        );
        assert_ne!(
            a,
            derive(&p, "eigen", 2, &serde_json::json!({"k": 100, "tol": 1e-12}))
        );
        assert_ne!(
            a,
            derive(&p, "embed", 1, &serde_json::json!({"k": 100, "tol": 1e-12}))
        );
        assert_ne!(
            a,
            derive(
                &Key([8; 32]),
                "eigen",
                1,
                &serde_json::json!({"k": 100, "tol": 1e-12})
            )
        );
        assert_ne!(
            a,
            derive(&p, "eigen", 1, &serde_json::json!({"k": 101, "tol": 1e-12}))
        );
        assert_eq!(Key::from_hex(&a.hex()), Some(a));
    }
}
