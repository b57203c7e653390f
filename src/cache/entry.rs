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
//! 88  reserved                    8 bytes (zero)
//! 96  blake3(header with this field zeroed || payload)   32 bytes
//! 128 payload: meta, zero padding to a multiple of 64, array
//! ```
//!
//! The header is 128 bytes and the array starts 64-aligned, so a memory map of the file can be
//! viewed as `&[f64]` in place. Every byte is covered by the hash, so any flipped byte,
//! truncation, or another entry's payload under this name is detected on read.

use super::keys::Key;

/// Entry magic.
pub const MAGIC: &[u8; 8] = b"WDDCACHE";
/// Version of this layout.
pub const FORMAT: u32 = 1;
/// Header size in bytes.
pub const HEADER: usize = 128;
const HASH_AT: usize = 96;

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

/// The header (128 bytes) and padding for a payload of `meta` and `array`; the caller writes
/// `header, meta, padding, array bytes` in that order.
pub fn encode_header(
    stage: &str,
    schema: u32,
    key: &Key,
    meta: &[u8],
    array: &[f64],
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
    let mut hasher = blake3::Hasher::new();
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
    let bytes = array_bytes(a);
    if bytes.len() > 1 << 20 {
        hasher.update_rayon(bytes);
    } else {
        hasher.update(bytes);
    }
}

/// Verifies a whole entry against the stage, schema and key expected, returning its layout.
pub fn verify(bytes: &[u8], stage: &str, schema: u32, key: &Key) -> Result<Layout, EntryError> {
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
    let mut hasher = blake3::Hasher::new();
    let mut head = [0u8; HEADER];
    head.copy_from_slice(&bytes[..HEADER]);
    head[HASH_AT..HASH_AT + 32].fill(0);
    hasher.update(&head);
    let body = &bytes[HEADER..];
    if body.len() > 1 << 20 {
        hasher.update_rayon(body);
    } else {
        hasher.update(body);
    }
    if hasher.finalize().as_bytes() != &bytes[HASH_AT..HASH_AT + 32] {
        return Err(EntryError::Checksum);
    }
    Ok(Layout {
        meta: (HEADER, HEADER + meta),
        array: (array_at, array),
    })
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
        let key = Key([3; 32]);
        let (h, p) = encode_header("eigen", 2, &key, meta, array);
        [h, meta.to_vec(), p, array_bytes(array).to_vec()].concat()
    }

    #[test]
    fn round_trip_and_every_flipped_byte_is_caught() {
        let key = Key([3; 32]);
        let bytes = entry(b"hello meta", &[1.0, 2.5, -3.0]);
        let l = verify(&bytes, "eigen", 2, &key).unwrap();
        assert_eq!(&bytes[l.meta.0..l.meta.1], b"hello meta");
        assert_eq!(l.array, (HEADER + 64, 3));
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            assert!(
                verify(&b, "eigen", 2, &key).is_err(),
                "flip at {i} not detected"
            );
        }
        for cut in [0, 10, HEADER, bytes.len() - 1] {
            assert!(verify(&bytes[..cut], "eigen", 2, &key).is_err());
        }
        assert!(matches!(
            verify(&bytes, "eigen", 3, &key),
            Err(EntryError::Version { .. })
        ));
        assert_eq!(verify(&bytes, "embed", 2, &key), Err(EntryError::Foreign));
        assert_eq!(
            verify(&bytes, "eigen", 2, &Key([4; 32])),
            Err(EntryError::Foreign)
        );
        assert_eq!(peek(&bytes), Some(("eigen".into(), 2, key)));
    }
}
