//! The process-wide caches of immutable results (trim tables, controller gains), keyed by
//! every parameter they were built from, bit for bit, and bounded by memory: the environment
//! draws speeds at random and users sweep parameters, so an unbounded cache would grow with
//! the work. The least recently used entries are dropped first; an entry that alone exceeds
//! the budget is returned but not kept.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use crate::error::Result;
use crate::physics::model::Model;

/// The memory an entry holds (heap included), in bytes.
pub trait Footprint {
    fn bytes(&self) -> usize;
}

/// A cache key: every numeric parameter of the model plus the build's own numbers, as bits.
pub fn key(model: &Model, extra: &[f64]) -> Vec<u64> {
    let params = model.params.numeric().into_iter().map(|(_, v)| v.to_bits());
    params.chain(extra.iter().map(|v| v.to_bits())).collect()
}

struct Entry<V> {
    value: Arc<V>,
    bytes: usize,
    last_use: u64,
}

struct Entries<V> {
    map: HashMap<Vec<u64>, Entry<V>>,
    bytes: usize,
    clock: u64,
}

pub struct Cache<V> {
    budget: usize,
    entries: Mutex<Entries<V>>,
}

impl<V: Footprint> Cache<V> {
    pub fn new(budget_bytes: usize) -> Cache<V> {
        Cache {
            budget: budget_bytes,
            entries: Mutex::new(Entries {
                map: HashMap::new(),
                bytes: 0,
                clock: 0,
            }),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Entries<V>> {
        // A panic elsewhere cannot leave the map inconsistent: every update below is whole.
        self.entries.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The value for `key`, built by `build` (outside the lock) on a miss. Two threads that
    /// miss at once both build; the results are equal, the first one stored is kept.
    pub fn get_or_build(&self, key: Vec<u64>, build: impl FnOnce() -> Result<V>) -> Result<Arc<V>> {
        {
            let mut e = self.lock();
            e.clock += 1;
            let now = e.clock;
            if let Some(entry) = e.map.get_mut(&key) {
                entry.last_use = now;
                return Ok(entry.value.clone());
            }
        }
        let value = Arc::new(build()?);
        let bytes = value.bytes() + std::mem::size_of_val(key.as_slice());
        if bytes > self.budget {
            return Ok(value);
        }
        let mut e = self.lock();
        if let Some(existing) = e.map.get(&key) {
            return Ok(existing.value.clone());
        }
        while e.bytes + bytes > self.budget {
            let Some(oldest) = e.map.iter().min_by_key(|(_, v)| v.last_use).map(|(k, _)| k.clone()) else {
                break;
            };
            let dropped = e.map.remove(&oldest).expect("the key was just found");
            e.bytes -= dropped.bytes;
        }
        e.clock += 1;
        let last_use = e.clock;
        e.bytes += bytes;
        e.map.insert(
            key,
            Entry {
                value: value.clone(),
                bytes,
                last_use,
            },
        );
        Ok(value)
    }

    /// (entries, bytes) held now.
    #[cfg(test)]
    pub fn usage(&self) -> (usize, usize) {
        let e = self.lock();
        (e.map.len(), e.bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Blob(Vec<u8>);
    impl Footprint for Blob {
        fn bytes(&self) -> usize {
            self.0.capacity()
        }
    }

    #[test]
    fn memory_stays_within_the_budget_and_recent_entries_survive() {
        let cache = Cache::<Blob>::new(10_000);
        let keep = cache.get_or_build(vec![0], || Ok(Blob(vec![0; 1000]))).unwrap();
        for i in 1..100u64 {
            cache.get_or_build(vec![i], || Ok(Blob(vec![0; 1000]))).unwrap();
            // Key 0 is used every time: it stays.
            let again = cache.get_or_build(vec![0], || panic!("key 0 was evicted")).unwrap();
            assert!(Arc::ptr_eq(&keep, &again));
            assert!(cache.usage().1 <= 10_000);
        }
        assert!(cache.usage().0 < 10);
        // Too large to keep: built, returned, not stored.
        cache.get_or_build(vec![999], || Ok(Blob(vec![0; 20_000]))).unwrap();
        assert!(cache.usage().1 <= 10_000);
        let mut built = false;
        cache
            .get_or_build(vec![999], || {
                built = true;
                Ok(Blob(vec![]))
            })
            .unwrap();
        assert!(built);
    }

    #[test]
    fn a_failed_build_stores_nothing() {
        let cache = Cache::<Blob>::new(10_000);
        let err = cache.get_or_build(vec![1], || Err(crate::Error::Input("no".into())));
        assert!(err.is_err());
        assert_eq!(cache.usage(), (0, 0));
    }
}
