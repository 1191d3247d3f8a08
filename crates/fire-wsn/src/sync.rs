//! A mutex guard that survives a panicked holder: every lock in this crate guards plain data
//! whose invariants hold between statements, so a poisoned lock's data is still good.
use std::sync::{Mutex, MutexGuard};

/// Locks `m`, taking the data of a poisoned lock as it is.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}
