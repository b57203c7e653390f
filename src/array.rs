//! `F64Array`: a flat `f64` array that is either owned or a view into a memory-mapped cache
//! entry, so eigenbases and embeddings larger than memory can be read page by page.

use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::ops::Deref;
use std::sync::Arc;

/// Owned values or an aligned window of a read-only memory map.
#[derive(Clone)]
pub struct F64Array(Repr);

#[derive(Clone)]
enum Repr {
    Owned(Vec<f64>),
    Mapped {
        map: Arc<memmap2::Mmap>,
        offset: usize,
        len: usize,
    },
}

impl F64Array {
    /// A view of `len` values at byte `offset` of `map`; `None` if misaligned or out of range.
    pub fn mapped(map: Arc<memmap2::Mmap>, offset: usize, len: usize) -> Option<F64Array> {
        let end = offset.checked_add(len.checked_mul(8)?)?;
        let aligned = (map.as_ptr() as usize + offset).is_multiple_of(std::mem::align_of::<f64>());
        (end <= map.len() && aligned).then_some(F64Array(Repr::Mapped { map, offset, len }))
    }

    /// Whether the values live in a memory map.
    pub fn is_mapped(&self) -> bool {
        matches!(self.0, Repr::Mapped { .. })
    }

    /// The values as a vector: moved when owned, copied out of the map when mapped.
    pub fn into_vec(self) -> Vec<f64> {
        match self.0 {
            Repr::Owned(v) => v,
            Repr::Mapped { .. } => self.to_vec(),
        }
    }

    /// Mutable access; a mapped array is copied into memory first.
    pub fn to_mut(&mut self) -> &mut [f64] {
        if let Repr::Mapped { .. } = self.0 {
            self.0 = Repr::Owned(self.to_vec());
        }
        match &mut self.0 {
            Repr::Owned(v) => v,
            Repr::Mapped { .. } => unreachable!(),
        }
    }
}

impl From<Vec<f64>> for F64Array {
    fn from(v: Vec<f64>) -> Self {
        F64Array(Repr::Owned(v))
    }
}

impl Deref for F64Array {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        match &self.0 {
            Repr::Owned(v) => v,
            Repr::Mapped { map, offset, len } => {
                // SAFETY: `mapped` checked bounds and alignment; the map is read-only and kept
                // alive by the Arc; every bit pattern is a valid f64.
                unsafe { std::slice::from_raw_parts(map.as_ptr().add(*offset) as *const f64, *len) }
            }
        }
    }
}

impl std::fmt::Debug for F64Array {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "F64Array(len = {}, mapped = {})",
            self.len(),
            self.is_mapped()
        )
    }
}

impl PartialEq for F64Array {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl Serialize for F64Array {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (**self).serialize(s)
    }
}

impl<'de> Deserialize<'de> for F64Array {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Vec::<f64>::deserialize(d).map(F64Array::from)
    }
}
