//! The on-disk entry format. One file per artifact:
//!
//! ```text
//! 0   magic "WDDCACHE"            8 bytes
//! 8   entry format version        u32 LE
//! 12  stage schema version        u32 LE
//! 16  stage name, NUL padded      16 bytes
//! 32  key                         32 bytes
//! 64  payload length              u64 LE
//! 72  meta length                 u64 LE   (bincode record at the payload's start)
//! 80  array length (f64 values)   u64 LE   (raw little-endian array after the meta)
//! 88  hash mode                   u32 LE   (0 plain blake3, 1 keyed blake3: a MAC)
//! 92  secret id                   4 bytes  (keyed: which secret; plain: zero)
//! 96  hash(header with this field zeroed || payload)   32 bytes
//! 128 payload: meta, zero padding to a multiple of 64, array
//! ```
//!
//! The header is 128 bytes and the array starts 64-aligned, so a memory map of the file can be
//! viewed as `&[f64]` in place. Every byte is covered by the hash, so any flipped byte,
//! truncation, or another entry's payload under this name is detected on read.
//!
//! The hash is plain blake3 without a [`Secret`], and blake3's keyed mode under the secret's
//! key with one (entries written before the mode existed have zeros there: plain). A reader
//! with a secret accepts only keyed entries whose MAC it can recompute, so an entry written by
//! anyone without the secret, however well-formed, is rejected; a reader without one accepts
//! only plain entries (it cannot check a MAC, and does not remove what it cannot check).

use super::keys::Key;
use super::secret::{hex4, Secret};

/// Entry magic.
pub const MAGIC: &[u8; 8] = b"WDDCACHE";
/// Version of this layout.
pub const FORMAT: u32 = 1;
/// Header size in bytes.
pub const HEADER: usize = 128;
const HASH_AT: usize = 96;
const MODE_AT: usize = 88;
const PLAIN: u32 = 0;
const KEYED: u32 = 1;

/// Why an entry was rejected.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EntryError {
    /// Shorter than its header or its stated payload.
    #[error("truncated entry ({0} bytes)")]
    Truncated(usize),
    /// Not a wdd cache entry.
    #[error("bad magic")]
    Magic,
    /// Written by another layout or stage schema version.
    #[error("entry format {format} / schema {schema}, expected {want_format} / {want_schema}")]
    Version {
        /// Found layout.
        format: u32,
        /// Found schema.
        schema: u32,
        /// Wanted layout.
        want_format: u32,
        /// Wanted schema.
        want_schema: u32,
    },
    /// Another stage or key than the file name says.
    #[error("entry belongs to another stage or key")]
    Foreign,
    /// Lengths that do not add up.
    #[error("inconsistent lengths")]
    Lengths,
    /// The hash does not match the content.
    #[error("checksum mismatch")]
    Checksum,
    /// A hash mode this version does not know.
    #[error("unknown hash mode {0}")]
    Mode(u32),
    /// A plain entry where the reader holds a secret: anyone could have written it.
    #[error("entry is not keyed (written without the cache secret)")]
    Unkeyed,
    /// A keyed entry and no secret to check it with (not removed: it is not known bad).
    #[error("keyed entry and no cache secret to check it")]
    NoSecret,
    /// The MAC does not match: forged, damaged, or written with another secret.
    #[error("MAC mismatch (the entry claims secret {claimed}, this reader's is {ours}): forged, damaged, or written with another secret")]
    Mac {
        /// The id the header claims.
        claimed: String,
        /// The reader's id.
        ours: String,
    },
}

impl EntryError {
    /// Whether the entry failed the trust check (as opposed to damage or another version):
    /// plain under a secret, or a MAC that fails.
    pub fn is_rejection(&self) -> bool {
        matches!(self, EntryError::Unkeyed | EntryError::Mac { .. })
    }
}

/// Where the parts of a verified entry lie.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Layout {
    /// Byte range of the bincode meta.
    pub meta: (usize, usize),
    /// Byte offset and value count of the array.
    pub array: (usize, usize),
}

fn stage_field(stage: &str) -> [u8; 16] {
    let mut f = [0u8; 16];
    let b = stage.as_bytes();
    assert!(b.len() <= 16, "stage name too long");
    f[..b.len()].copy_from_slice(b);
    f
}

fn pad(meta_len: usize) -> usize {
    (64 - meta_len % 64) % 64
}

/// The hasher of an entry: keyed with a secret, plain without.
fn hasher(secret: Option<&Secret>) -> blake3::Hasher {
    match secret {
        Some(s) => blake3::Hasher::new_keyed(s.mac_key()),
        None => blake3::Hasher::new(),
    }
}

/// Writes the mode and secret id into a header.
fn set_mode(h: &mut [u8], secret: Option<&Secret>) {
    let (mode, id) = match secret {
        Some(s) => (KEYED, s.id()),
        None => (PLAIN, [0; 4]),
    };
    h[MODE_AT..MODE_AT + 4].copy_from_slice(&mode.to_le_bytes());
    h[MODE_AT + 4..HASH_AT].copy_from_slice(&id);
}

/// The header (128 bytes) and padding for a payload of `meta` and `array`, hashed plain or
/// keyed by `secret`; the caller writes `header, meta, padding, array bytes` in that order.
pub fn encode_header(
    stage: &str,
    schema: u32,
    key: &Key,
    meta: &[u8],
    array: &[f64],
    secret: Option<&Secret>,
) -> (Vec<u8>, Vec<u8>) {
    let padding = vec![0u8; pad(meta.len())];
    let payload_len = meta.len() + padding.len() + array.len() * 8;
    let mut h = vec![0u8; HEADER];
    h[0..8].copy_from_slice(MAGIC);
    h[8..12].copy_from_slice(&FORMAT.to_le_bytes());
    h[12..16].copy_from_slice(&schema.to_le_bytes());
    h[16..32].copy_from_slice(&stage_field(stage));
    h[32..64].copy_from_slice(&key.0);
    h[64..72].copy_from_slice(&(payload_len as u64).to_le_bytes());
    h[72..80].copy_from_slice(&(meta.len() as u64).to_le_bytes());
    h[80..88].copy_from_slice(&(array.len() as u64).to_le_bytes());
    set_mode(&mut h, secret);
    let mut hasher = hasher(secret);
    hasher.update(&h);
    hasher.update(meta);
    hasher.update(&padding);
    hash_array(&mut hasher, array);
    h[HASH_AT..HASH_AT + 32].copy_from_slice(hasher.finalize().as_bytes());
    (h, padding)
}

/// Raw little-endian bytes of an array (the in-memory layout on little-endian machines).
pub fn array_bytes(a: &[f64]) -> &[u8] {
    #[cfg(target_endian = "big")]
    compile_error!("the cache stores arrays little-endian; big-endian targets are not supported");
    // SAFETY: f64 has no padding; reading its bytes is always valid.
    unsafe { std::slice::from_raw_parts(a.as_ptr() as *const u8, a.len() * 8) }
}

fn hash_array(hasher: &mut blake3::Hasher, a: &[f64]) {
    hash_bytes(hasher, array_bytes(a));
}

fn hash_bytes(hasher: &mut blake3::Hasher, bytes: &[u8]) {
    if bytes.len() > 1 << 20 {
        hasher.update_rayon(bytes);
    } else {
        hasher.update(bytes);
    }
}

/// The hash of an entry of this header and payload as `secret` (or none) would write it.
fn digest(header: &[u8], payload: &[u8], secret: Option<&Secret>) -> blake3::Hash {
    let mut head = [0u8; HEADER];
    head.copy_from_slice(&header[..HEADER]);
    head[HASH_AT..HASH_AT + 32].fill(0);
    let mut hasher = hasher(secret);
    hasher.update(&head);
    hash_bytes(&mut hasher, payload);
    hasher.finalize()
}

/// Verifies a whole entry against the stage, schema and key expected, returning its layout:
/// a plain hash without a secret, the secret's MAC with one.
pub fn verify(
    bytes: &[u8],
    stage: &str,
    schema: u32,
    key: &Key,
    secret: Option<&Secret>,
) -> Result<Layout, EntryError> {
    if bytes.len() < HEADER {
        return Err(EntryError::Truncated(bytes.len()));
    }
    if &bytes[0..8] != MAGIC {
        return Err(EntryError::Magic);
    }
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().unwrap()) as usize;
    let (format, found_schema) = (u32_at(8), u32_at(12));
    if format != FORMAT || found_schema != schema {
        return Err(EntryError::Version {
            format,
            schema: found_schema,
            want_format: FORMAT,
            want_schema: schema,
        });
    }
    if bytes[16..32] != stage_field(stage) || bytes[32..64] != key.0 {
        return Err(EntryError::Foreign);
    }
    let (payload, meta, array) = (u64_at(64), u64_at(72), u64_at(80));
    if bytes.len() - HEADER != payload {
        return Err(if bytes.len() - HEADER < payload {
            EntryError::Truncated(bytes.len())
        } else {
            EntryError::Lengths
        });
    }
    let array_at = HEADER + meta + pad(meta);
    if array.checked_mul(8).and_then(|a| a.checked_add(array_at)) != Some(bytes.len()) {
        return Err(EntryError::Lengths);
    }
    let claimed: [u8; 4] = bytes[MODE_AT + 4..HASH_AT].try_into().unwrap();
    match (u32_at(MODE_AT), secret) {
        (PLAIN, None) | (KEYED, Some(_)) => {}
        (PLAIN, Some(_)) => return Err(EntryError::Unkeyed),
        (KEYED, None) => return Err(EntryError::NoSecret),
        (mode, _) => return Err(EntryError::Mode(mode)),
    }
    if digest(bytes, &bytes[HEADER..], secret).as_bytes() != &bytes[HASH_AT..HASH_AT + 32] {
        return Err(match secret {
            None => EntryError::Checksum,
            Some(s) => EntryError::Mac {
                claimed: hex4(claimed),
                ours: s.id_hex(),
            },
        });
    }
    Ok(Layout {
        meta: (HEADER, HEADER + meta),
        array: (array_at, array),
    })
}

/// A verified entry's header re-hashed under `secret` (or plain without): the bytes that,
/// followed by the entry's unchanged payload, make the same entry for other readers.
/// (`wdd cache rekey`; the caller has verified `bytes` under the old secret.)
pub fn reseal_header(bytes: &[u8], secret: Option<&Secret>) -> Vec<u8> {
    let mut h = bytes[..HEADER].to_vec();
    set_mode(&mut h, secret);
    let hash = digest(&h, &bytes[HEADER..], secret);
    h[HASH_AT..HASH_AT + 32].copy_from_slice(hash.as_bytes());
    h
}

/// The stage name and key a header claims (for `cache verify`, before knowing what to expect).
pub fn peek(bytes: &[u8]) -> Option<(String, u32, Key)> {
    if bytes.len() < HEADER || &bytes[0..8] != MAGIC {
        return None;
    }
    let name = bytes[16..32].split(|&b| b == 0).next()?;
    let schema = u32::from_le_bytes(bytes[12..16].try_into().ok()?);
    Some((
        String::from_utf8(name.to_vec()).ok()?,
        schema,
        Key(bytes[32..64].try_into().ok()?),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(meta: &[u8], array: &[f64]) -> Vec<u8> {
        sealed(meta, array, None)
    }

    fn sealed(meta: &[u8], array: &[f64], secret: Option<&Secret>) -> Vec<u8> {
        let key = Key([3; 32]);
        let (h, p) = encode_header("eigen", 2, &key, meta, array, secret);
        [h, meta.to_vec(), p, array_bytes(array).to_vec()].concat()
    }

    #[test]
    fn round_trip_and_every_flipped_byte_is_caught() {
        let key = Key([3; 32]);
        let bytes = entry(b"hello meta", &[1.0, 2.5, -3.0]);
        let l = verify(&bytes, "eigen", 2, &key, None).unwrap();
        assert_eq!(&bytes[l.meta.0..l.meta.1], b"hello meta");
        assert_eq!(l.array, (HEADER + 64, 3));
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            assert!(
                verify(&b, "eigen", 2, &key, None).is_err(),
                "flip at {i} not detected"
            );
        }
        for cut in [0, 10, HEADER, bytes.len() - 1] {
            assert!(verify(&bytes[..cut], "eigen", 2, &key, None).is_err());
        }
        assert!(matches!(
            verify(&bytes, "eigen", 3, &key, None),
            Err(EntryError::Version { .. })
        ));
        assert_eq!(
            verify(&bytes, "embed", 2, &key, None),
            Err(EntryError::Foreign)
        );
        assert_eq!(
            verify(&bytes, "eigen", 2, &Key([4; 32]), None),
            Err(EntryError::Foreign)
        );
        assert_eq!(peek(&bytes), Some(("eigen".into(), 2, key)));
    }

    #[test]
    fn keyed_entries_verify_only_under_their_secret() {
        let key = Key([3; 32]);
        let a = Secret::from_bytes(b"the first secret, 32 bytes long!").unwrap();
        let b = Secret::from_bytes(b"the other secret, 32 bytes long!").unwrap();
        let plain = entry(b"meta", &[1.0, 2.0]);
        let keyed = sealed(b"meta", &[1.0, 2.0], Some(&a));
        assert_eq!(&keyed[MODE_AT..MODE_AT + 4], &KEYED.to_le_bytes());
        assert_eq!(&keyed[MODE_AT + 4..HASH_AT], &a.id());
        assert!(verify(&keyed, "eigen", 2, &key, Some(&a)).is_ok());
        // A plain entry under a secret, however well-formed: rejected.
        assert_eq!(
            verify(&plain, "eigen", 2, &key, Some(&a)),
            Err(EntryError::Unkeyed)
        );
        // Another secret's entry, and one relabelled with our id: the MAC fails.
        let e = verify(&keyed, "eigen", 2, &key, Some(&b)).unwrap_err();
        assert!(
            e.is_rejection() && e.to_string().contains(&a.id_hex()),
            "{e}"
        );
        let mut relabelled = sealed(b"meta", &[1.0, 2.0], Some(&b));
        relabelled[MODE_AT + 4..HASH_AT].copy_from_slice(&a.id());
        assert!(verify(&relabelled, "eigen", 2, &key, Some(&a))
            .unwrap_err()
            .is_rejection());
        // Relabelled as plain: a plain hash check fails, a keyed one says unkeyed.
        let mut as_plain = keyed.clone();
        as_plain[MODE_AT..HASH_AT].fill(0);
        assert_eq!(
            verify(&as_plain, "eigen", 2, &key, None),
            Err(EntryError::Checksum)
        );
        // Without a secret a keyed entry is unreadable but not called damaged.
        assert_eq!(
            verify(&keyed, "eigen", 2, &key, None),
            Err(EntryError::NoSecret)
        );
        // Every flipped byte of a keyed entry fails.
        for i in 0..keyed.len() {
            let mut x = keyed.clone();
            x[i] ^= 0x04;
            assert!(
                verify(&x, "eigen", 2, &key, Some(&a)).is_err(),
                "flip at {i}"
            );
        }
        // Resealing: plain to keyed and keyed to another secret, same payload.
        let resealed = [reseal_header(&plain, Some(&b)), plain[HEADER..].to_vec()].concat();
        assert!(verify(&resealed, "eigen", 2, &key, Some(&b)).is_ok());
        assert_eq!(resealed, sealed(b"meta", &[1.0, 2.0], Some(&b)));
        let back = [reseal_header(&resealed, None), plain[HEADER..].to_vec()].concat();
        assert_eq!(back, plain);
    }
}
