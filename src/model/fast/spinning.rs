//! [`SpinningThreads`]: a [`BandExecutor`] with threads of its own that wait for work by
//! spinning for a short while before they sleep.
//!
//! A fast step of a 200×200 surface takes about a tenth of a millisecond. Thread pools that put
//! idle threads to sleep (Bevy's, and most others) wake one with a system call, and the woken
//! thread takes tens of microseconds to run (more in a virtual machine), so splitting such a
//! step across threads costs more than it saves. Threads that are still spinning when the next
//! step comes take its band within a microsecond. They spin for a bounded time after each job
//! (the `spin` duration), then sleep until the next one, so an idle simulation costs at most
//! that much CPU time per step.

use std::any::Any;
use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::{JoinHandle, Thread};
use std::time::{Duration, Instant};

use super::{BandExecutor, BandJob};

/// Most threads a [`SpinningThreads`] runs (the calling thread included).
pub const MAX_SPINNING_THREADS: usize = 64;

/// A helper's state.
const IDLE: u32 = 0;
const READY: u32 = 1;
const DONE: u32 = 2;
const SHUTDOWN: u32 = 3;

/// A job handed to a helper: a pointer to an `Option<J>` on the caller's stack and the function
/// that takes it out and runs it.
#[derive(Clone, Copy)]
struct Handed {
    data: *mut (),
    run: unsafe fn(*mut ()),
}

/// What one helper shares with the caller.
struct Slot {
    state: AtomicU32,
    /// Set by the helper just before it sleeps.
    sleeping: AtomicBool,
    /// Written by the caller before `READY`, read by the helper after it.
    job: UnsafeCell<Option<Handed>>,
    /// A panic of the helper's last job, for the caller to resume.
    panic: Mutex<Option<Box<dyn Any + Send>>>,
}

// SAFETY: `job` is only written by the caller while the helper is `IDLE` or `DONE` and only
// read by the helper between `READY` and `DONE`; the state's release/acquire pairs order them.
// The pointer it holds is to a `J: Send`, valid until the caller sees `DONE` (see `run_all`).
unsafe impl Sync for Slot {}
unsafe impl Send for Slot {}

struct Helper {
    slot: Arc<Slot>,
    thread: Thread,
    handle: Option<JoinHandle<()>>,
}

/// A [`BandExecutor`] that runs the first job on the calling thread and each other one on a
/// helper thread of its own, `threads − 1` of them, which spin for `spin` after each job
/// before they sleep: back-to-back steps hand their bands over within a microsecond, where a
/// pool whose idle threads sleep takes tens of microseconds to wake one.
///
/// Jobs beyond the number of threads run on the calling thread after its own. A call made
/// while another is running on the same threads (from another thread) runs its jobs on the
/// calling thread. A panic in a job is resumed on the calling thread once every job is done.
pub struct SpinningThreads {
    helpers: Vec<Helper>,
    spin: Duration,
    busy: AtomicBool,
}

impl std::fmt::Debug for SpinningThreads {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpinningThreads")
            .field("threads", &self.threads())
            .field("spin", &self.spin)
            .finish()
    }
}

impl SpinningThreads {
    /// `threads` threads in all (the calling thread and `threads − 1` helpers, clamped to
    /// 1..=[`MAX_SPINNING_THREADS`]), helpers spinning for `spin` after each job.
    pub fn new(threads: usize, spin: Duration) -> std::io::Result<Self> {
        let helpers = (1..threads.clamp(1, MAX_SPINNING_THREADS))
            .map(|i| Helper::spawn(i, spin))
            .collect::<std::io::Result<_>>()?;
        Ok(Self {
            helpers,
            spin,
            busy: AtomicBool::new(false),
        })
    }

    /// Threads in all, the calling thread included.
    pub fn threads(&self) -> usize {
        self.helpers.len() + 1
    }

    /// How long a helper spins after a job before it sleeps.
    pub fn spin(&self) -> Duration {
        self.spin
    }
}

impl Helper {
    fn spawn(index: usize, spin: Duration) -> std::io::Result<Self> {
        let slot = Arc::new(Slot {
            state: AtomicU32::new(IDLE),
            sleeping: AtomicBool::new(false),
            job: UnsafeCell::new(None),
            panic: Mutex::new(None),
        });
        let shared = Arc::clone(&slot);
        let handle = std::thread::Builder::new()
            .name(format!("mudcrack band {index}"))
            .spawn(move || helper_loop(&shared, spin))?;
        Ok(Self {
            slot,
            thread: handle.thread().clone(),
            handle: Some(handle),
        })
    }

    /// Hands `job` to the helper, waking it if it sleeps.
    fn hand(&self, job: Handed) {
        // SAFETY: the helper is IDLE (it finished its last job and the caller saw DONE, or never
        // had one), so it does not read `job` until it sees READY below.
        unsafe { *self.slot.job.get() = Some(job) };
        self.slot.state.store(READY, Ordering::SeqCst);
        if self.slot.sleeping.load(Ordering::SeqCst) {
            self.thread.unpark();
        }
    }

    /// Waits until the helper's job is done, and returns its panic if it had one.
    fn wait(&self) -> Option<Box<dyn Any + Send>> {
        let mut spin = Spin::new(Duration::from_millis(1));
        while self.slot.state.load(Ordering::Acquire) != DONE {
            if !spin.pause() {
                std::thread::yield_now();
            }
        }
        self.slot.state.store(IDLE, Ordering::Release);
        self.slot.panic.lock().map_or(None, |mut p| p.take())
    }
}

/// A bounded spin: [`Spin::pause`] pauses the CPU for one turn until `limit` has passed.
struct Spin {
    start: Instant,
    limit: Duration,
    turns: u32,
}

impl Spin {
    fn new(limit: Duration) -> Self {
        Self {
            start: Instant::now(),
            limit,
            turns: 0,
        }
    }

    /// One turn of spinning; `false` (without pausing) once the time is up. The clock is only
    /// read every 64 turns: reading it costs far more than a pause.
    fn pause(&mut self) -> bool {
        self.turns = self.turns.wrapping_add(1);
        if self.turns.is_multiple_of(64) && self.start.elapsed() >= self.limit {
            return false;
        }
        std::hint::spin_loop();
        true
    }
}

fn helper_loop(slot: &Slot, spin: Duration) {
    loop {
        // Spin for `spin`, then sleep until handed a job.
        let mut spinning = Spin::new(spin);
        let mut state = slot.state.load(Ordering::Acquire);
        while state != READY && state != SHUTDOWN {
            if !spinning.pause() {
                slot.sleeping.store(true, Ordering::SeqCst);
                if !matches!(slot.state.load(Ordering::SeqCst), READY | SHUTDOWN) {
                    std::thread::park();
                }
                slot.sleeping.store(false, Ordering::SeqCst);
            }
            state = slot.state.load(Ordering::Acquire);
        }
        if state == SHUTDOWN {
            return;
        }
        // SAFETY: READY was stored after the job (release/acquire above); the caller does not
        // touch it again until it sees DONE.
        let job = unsafe { (*slot.job.get()).take() };
        if let Some(Handed { data, run }) = job {
            // SAFETY: `data` points to the caller's `Option<J>` of the matching `run::<J>`,
            // alive until DONE.
            let result = std::panic::catch_unwind(|| unsafe { run(data) });
            if let Err(payload) = result
                && let Ok(mut panic) = slot.panic.lock()
            {
                *panic = Some(payload);
            }
        }
        slot.state.store(DONE, Ordering::Release);
    }
}

/// Takes the job out of the `Option<J>` at `data` and runs it.
///
/// # Safety
/// `data` must point to a live `Option<J>` that nothing else touches during the call.
unsafe fn run_job<J: BandJob>(data: *mut ()) {
    // SAFETY: see the function's contract.
    let job = unsafe { (*data.cast::<Option<J>>()).take() };
    if let Some(job) = job {
        job.run();
    }
}

impl BandExecutor for SpinningThreads {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        let mut jobs = jobs;
        if self.helpers.is_empty() || self.busy.swap(true, Ordering::Acquire) {
            jobs.for_each(BandJob::run);
            return;
        }
        let own = jobs.next();
        // One job per helper, kept here, on this stack, until every helper is done with it.
        let mut handed: [Option<J>; MAX_SPINNING_THREADS] = std::array::from_fn(|_| None);
        let mut count = 0;
        for (cell, helper) in handed.iter_mut().zip(&self.helpers) {
            let Some(job) = jobs.next() else { break };
            *cell = Some(job);
            helper.hand(Handed {
                data: std::ptr::from_mut(cell).cast(),
                run: run_job::<J>,
            });
            count += 1;
        }
        // This thread's own job and any left over; a panic waits for the helpers.
        let mine = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            own.into_iter().chain(jobs).for_each(BandJob::run);
        }));
        let mut panic = mine.err();
        for helper in &self.helpers[..count] {
            if let Some(p) = helper.wait() {
                panic.get_or_insert(p);
            }
        }
        drop(handed);
        self.busy.store(false, Ordering::Release);
        if let Some(payload) = panic {
            std::panic::resume_unwind(payload);
        }
    }
}

impl Drop for SpinningThreads {
    fn drop(&mut self) {
        for helper in &self.helpers {
            helper.slot.state.store(SHUTDOWN, Ordering::SeqCst);
            helper.thread.unpark();
        }
        for helper in &mut self.helpers {
            if let Some(handle) = helper.handle.take() {
                let _ = handle.join();
            }
        }
    }
}
