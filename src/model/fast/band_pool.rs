//! [`BandPool`]: a [`BandExecutor`] on a rayon thread pool of the plugin's own.
//!
//! The calling thread runs the first band and the pool's threads the others, so a step split in
//! `n` bands needs `n − 1` pool threads. Rayon's idle threads look for work for a short while
//! before they sleep, so steps that follow each other closely (a headless run, several fixed
//! steps in one frame) hand bands over without a system call, and an idle simulation costs no
//! CPU time. Rayon's scope waits for every band it was given on every path out, and resumes a
//! band's panic on the calling thread once the others are done.
//!
//! A maintained pool keeps the handoff between threads out of this crate, with no unsafe code
//! of its own; `docs/performance.md` ("Executors") compares it with the other executors.

use super::{BandExecutor, BandJob};

/// The most threads a [`BandPool`] starts (more are clamped to this).
pub const MAX_BAND_THREADS: usize = 64;

/// Threads of the plugin's own that run a large surface's bands: the calling thread and a rayon
/// pool of `threads − 1`.
///
/// A call made from several threads at once is fine: each call's bands queue on the pool and the
/// calling thread runs its own first band, so every call finishes.
pub struct BandPool {
    pool: Option<rayon::ThreadPool>,
    threads: usize,
}

impl std::fmt::Debug for BandPool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BandPool")
            .field("threads", &self.threads)
            .finish()
    }
}

impl BandPool {
    /// `threads` threads in all, the calling thread included (clamped to
    /// 1..=[`MAX_BAND_THREADS`]); an error when the pool's threads cannot be started.
    pub fn new(threads: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        let threads = threads.clamp(1, MAX_BAND_THREADS);
        let pool = match threads {
            1 => None,
            n => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n - 1)
                    .thread_name(|i| format!("mudcrack band {}", i + 1))
                    .build()?,
            ),
        };
        Ok(Self { pool, threads })
    }

    /// Threads in all, the calling thread included.
    pub fn threads(&self) -> usize {
        self.threads
    }
}

impl BandExecutor for BandPool {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        let Some(pool) = &self.pool else {
            jobs.for_each(BandJob::run);
            return;
        };
        pool.in_place_scope(|scope| {
            let mut jobs = jobs;
            let own = jobs.next();
            for job in jobs {
                scope.spawn(move |_| job.run());
            }
            if let Some(job) = own {
                job.run();
            }
        });
    }
}

#[cfg(test)]
mod tests {
    use std::panic::{AssertUnwindSafe, catch_unwind};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicUsize, Ordering};

    use super::*;

    struct Count(Arc<AtomicUsize>);
    impl BandJob for Count {
        fn run(self) {
            self.0.fetch_add(1, Ordering::Relaxed);
        }
    }

    struct Boom(bool, Arc<AtomicUsize>);
    impl BandJob for Boom {
        fn run(self) {
            self.1.fetch_add(1, Ordering::Relaxed);
            if self.0 {
                panic!("band failed");
            }
        }
    }

    #[test]
    fn every_job_runs_once_on_any_thread_count() {
        for threads in [0, 1, 2, 3, 200] {
            let pool = BandPool::new(threads).unwrap();
            assert_eq!(pool.threads(), threads.clamp(1, MAX_BAND_THREADS));
            for jobs in [0, 1, 2, 197] {
                let ran = Arc::new(AtomicUsize::new(0));
                pool.run_all((0..jobs).map(|_| Count(Arc::clone(&ran))));
                assert_eq!(
                    ran.load(Ordering::Relaxed),
                    jobs,
                    "{threads} threads, {jobs} jobs"
                );
            }
        }
    }

    #[test]
    fn a_panicking_job_is_resumed_after_the_others_ran() {
        let pool = BandPool::new(3).unwrap();
        let ran = Arc::new(AtomicUsize::new(0));
        for failing in 0..5 {
            ran.store(0, Ordering::Relaxed);
            let jobs = (0..5).map(|i| Boom(i == failing, Arc::clone(&ran)));
            let result = catch_unwind(AssertUnwindSafe(|| pool.run_all(jobs)));
            assert!(
                result.is_err(),
                "the panic of job {failing} reached the caller"
            );
            assert_eq!(ran.load(Ordering::Relaxed), 5, "every job ran");
        }
        // The pool still works after the panics.
        pool.run_all((0..4).map(|_| Count(Arc::clone(&ran))));
    }

    #[test]
    fn two_callers_at_once_both_finish() {
        let pool = Arc::new(BandPool::new(2).unwrap());
        let ran = Arc::new(AtomicUsize::new(0));
        std::thread::scope(|s| {
            for _ in 0..2 {
                let (pool, ran) = (Arc::clone(&pool), Arc::clone(&ran));
                s.spawn(move || {
                    for _ in 0..200 {
                        pool.run_all((0..3).map(|_| Count(Arc::clone(&ran))));
                    }
                });
            }
        });
        assert_eq!(ran.load(Ordering::Relaxed), 2 * 200 * 3);
    }
}
