//! The synchronisation primitives [`SpinningThreads`](super::SpinningThreads) uses: the
//! standard library's, or under `--cfg loom` the `loom` crate's models of them, so that its
//! handoff protocol can be checked in every interleaving (see the `loom_tests` module of
//! `spinning.rs`).

#[cfg(not(loom))]
pub(super) use std::sync::Arc;
#[cfg(not(loom))]
pub(super) use std::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize};
#[cfg(not(loom))]
pub(super) use std::thread::{Builder, JoinHandle, Thread, current, park};

#[cfg(loom)]
pub(super) use loom::sync::Arc;
#[cfg(loom)]
pub(super) use loom::sync::atomic::{AtomicBool, AtomicU32, AtomicUsize};
#[cfg(loom)]
pub(super) use loom::thread::{Builder, JoinHandle, Thread, current, park};

/// An `UnsafeCell` with loom's closure-based interface, which loom checks for unsynchronised
/// accesses.
#[cfg(not(loom))]
#[derive(Debug)]
pub(super) struct UnsafeCell<T>(std::cell::UnsafeCell<T>);

#[cfg(not(loom))]
impl<T> UnsafeCell<T> {
    /// A cell holding `value`.
    pub(super) const fn new(value: T) -> Self {
        Self(std::cell::UnsafeCell::new(value))
    }

    /// Calls `f` with a pointer to the value, to read it.
    #[inline(always)]
    pub(super) fn with<R>(&self, f: impl FnOnce(*const T) -> R) -> R {
        f(self.0.get())
    }

    /// Calls `f` with a pointer to the value, to write it.
    #[inline(always)]
    pub(super) fn with_mut<R>(&self, f: impl FnOnce(*mut T) -> R) -> R {
        f(self.0.get())
    }
}

#[cfg(loom)]
pub(super) use loom::cell::UnsafeCell;

/// Pauses a spinning thread for one turn.
#[inline(always)]
pub(super) fn spin_loop() {
    #[cfg(not(loom))]
    std::hint::spin_loop();
    #[cfg(loom)]
    loom::hint::spin_loop();
}
