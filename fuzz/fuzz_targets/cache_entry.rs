//! Fuzz target: cache entries as read back from a store. Mode 0 offers the bytes as they
//! are (they must be rejected unless they verify); mode 1 wraps them in a correctly hashed
//! header, so the fuzzer reaches each stage's decoder (bincode record and array sizes), which
//! must reject what does not fit rather than panic.
#![no_main]

use std::collections::HashMap;
use std::io;
use std::sync::{Arc, Mutex};
use wdd::cache::store::{Blob, Listed, Store};
use wdd::cache::{entry, Artifact, Cache, Key};

#[derive(Default)]
struct MemStore(Mutex<HashMap<(String, Key), Arc<Vec<u8>>>>);

impl Store for MemStore {
    fn get(&self, stage: &str, key: &Key) -> io::Result<Option<Blob>> {
        let m = self.0.lock().unwrap();
        Ok(m.get(&(stage.to_string(), *key)).cloned().map(Blob::Bytes))
    }
    fn contains(&self, stage: &str, key: &Key) -> bool {
        self.0
            .lock()
            .unwrap()
            .contains_key(&(stage.to_string(), *key))
    }
    fn put_if_absent(&self, stage: &str, key: &Key, parts: &[&[u8]]) -> io::Result<bool> {
        let mut m = self.0.lock().unwrap();
        let k = (stage.to_string(), *key);
        if m.contains_key(&k) {
            return Ok(false);
        }
        m.insert(k, Arc::new(parts.concat()));
        Ok(true)
    }
    fn replace(
        &self,
        stage: &str,
        key: &Key,
        parts: &[&[u8]],
        usable: &dyn Fn(&[u8]) -> bool,
    ) -> io::Result<bool> {
        let mut m = self.0.lock().unwrap();
        let k = (stage.to_string(), *key);
        if m.get(&k).is_some_and(|b| usable(b)) {
            return Ok(false);
        }
        m.insert(k, Arc::new(parts.concat()));
        Ok(true)
    }
    fn list(&self) -> io::Result<Vec<Listed>> {
        Ok(Vec::new())
    }
    fn remove(&self, stage: &str, key: &Key) -> io::Result<()> {
        self.0.lock().unwrap().remove(&(stage.to_string(), *key));
        Ok(())
    }
    fn touch(&self, _: &str, _: &Key) {}
    fn clean_temporaries(&self, _: std::time::Duration) -> io::Result<usize> {
        Ok(0)
    }
    fn location(&self) -> String {
        "memory".into()
    }
    fn put_object(&self, _: &str, _: &[u8]) -> io::Result<()> {
        Ok(())
    }
    fn get_object(&self, _: &str) -> io::Result<Option<Vec<u8>>> {
        Ok(None)
    }
    fn list_objects(&self, _: &str) -> io::Result<Vec<String>> {
        Ok(Vec::new())
    }
}

const KEY: Key = Key([7; 32]);

fn offer<A: Artifact>(data: &[u8], wrap: bool) {
    let store = Arc::new(MemStore::default());
    let bytes = if wrap {
        // First two bytes: where the record ends; the rest of the tail is the array.
        let split = data
            .get(..2)
            .map_or(0, |b| u16::from_le_bytes([b[0], b[1]]) as usize)
            .min(data.len().saturating_sub(2));
        let body = data.get(2..).unwrap_or(&[]);
        let (meta, tail) = body.split_at(split.min(body.len()));
        let array: Vec<f64> = tail
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let (header, padding) = entry::encode_header(A::STAGE, A::SCHEMA, &KEY, meta, &array, None);
        [&header[..], meta, &padding, entry::array_bytes(&array)].concat()
    } else {
        data.to_vec()
    };
    store
        .0
        .lock()
        .unwrap()
        .insert((A::STAGE.to_string(), KEY), Arc::new(bytes));
    let cache = Cache::new(store.clone());
    let got = cache.get::<A>(&KEY);
    if got.is_none() {
        // A rejected entry is removed, so the stage is recomputed.
        assert!(!store.contains(A::STAGE, &KEY));
    }
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let wrap = mode & 1 == 1;
    match (mode >> 1) % 7 {
        0 => offer::<wdd::cache::SourceIndex>(rest, wrap),
        1 => offer::<wdd::cache::MeshArtifact>(rest, wrap),
        2 => offer::<wdd::operators::Operators>(rest, wrap),
        3 => offer::<wdd::eigen::Eigenbasis>(rest, wrap),
        4 => offer::<wdd::embed::Embedding>(rest, wrap),
        5 => offer::<wdd::histogram::PairHistogram>(rest, wrap),
        _ => offer::<wdd::curve::Curve>(rest, wrap),
    }
});
