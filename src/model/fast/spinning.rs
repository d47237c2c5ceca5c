//! [`SpinningThreads`]: a [`BandExecutor`] with threads of its own that wait for work by
//! spinning for a short while before they sleep.
//!
//! Thread pools that put idle threads to sleep (Bevy's, and most others) wake one with a system
//! call, and the woken thread takes tens of microseconds to run, so splitting a step of a tenth
//! of a millisecond across threads costs more than it saves. Threads that are still spinning
//! when the next step comes take its band at once. They spin for a bounded time after each job
//! (the `spin` duration), then sleep until the next one, so an idle simulation costs at most
//! that much CPU time per step.
//!
//! # The handoff
//!
//! [`run_all`](BandExecutor::run_all) first takes every job out of its iterator into an array
//! on its own stack (a `Vec` past [`MAX_SPINNING_THREADS`] jobs), so a panicking iterator
//! panics before anything is handed out. It then hands the array (a `Batch`) to up to one
//! helper per job but the first, and every participant, the calling thread included, claims
//! jobs from it one at a time (an atomic index) until none are left. Which thread runs which
//! job changes nothing in the result.
//!
//! Each helper has one atomic state, changed only as follows:
//!
//! | from | to | by | when |
//! |---|---|---|---|
//! | `IDLE`, `SLEEPING` | `READY` | caller | it hands a batch (written into the slot first) |
//! | `READY` | `RUNNING` | helper | it accepts the batch: from here on it may read it |
//! | `READY` | `IDLE` | caller | it takes back a batch not yet accepted (its jobs are done) |
//! | `RUNNING` | `WAITED` | caller | it gives up spinning and sleeps until the helper is done |
//! | `RUNNING`, `WAITED` | `IDLE` | helper | it is done with the batch (wakes the caller from `WAITED`) |
//! | `IDLE` | `SLEEPING` | either | the helper's spin ran out, or the caller skips it for a while |
//! | `IDLE`, `SLEEPING` | `SHUTDOWN` | owner | the threads are dropped |
//!
//! So a helper touches a batch only between its own `READY → RUNNING` and `→ IDLE`, and the
//! caller does not return (nor drop the batch, nor the jobs in it) until each helper it handed
//! the batch to has either been taken back from `READY` or been seen leaving `RUNNING`/`WAITED`.
//! That wait is in a drop guard, so it happens on every path out, unwinding included, the way
//! `std::thread::scope` joins its threads. The `loom_tests` module checks this protocol in
//! every interleaving (`--cfg loom`, see `.ci/run`).
//!
//! # Contention
//!
//! When another process holds a core, a helper may be off its core when a step comes. The
//! caller then runs the helper's job itself (a job is claimed only by a running thread) and
//! takes the batch back, and when it has to wait for a helper that accepted a job, it spins
//! for at most the time one of its own jobs took, then sleeps until the helper wakes it. A
//! helper that was late (taken back although it was spinning, or it kept the caller waiting
//! longer than a job) is left out of the next runs and put to sleep, for a number of runs
//! that doubles each time it is late again (up to 1024) and goes down by one each run it is
//! on time: a spinning helper that is never on time only takes the caller's core away.

use std::any::Any;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::atomic::Ordering::{Acquire, Relaxed, Release};
use std::time::Duration;

use super::sync::{
    Arc, AtomicBool, AtomicU32, AtomicUsize, Builder, JoinHandle, Thread, UnsafeCell, current,
    park, spin_loop,
};
use super::{BandExecutor, BandJob};

/// Most threads a [`SpinningThreads`] runs (the calling thread included).
pub const MAX_SPINNING_THREADS: usize = 64;

/// Jobs a run keeps on its stack; more go to a `Vec`. (Fewer under loom, which tracks every
/// cell, so that its models reach the `Vec` too.)
#[cfg(not(loom))]
const ON_STACK: usize = MAX_SPINNING_THREADS;
#[cfg(loom)]
const ON_STACK: usize = 3;

/// A helper's states (see the module's documentation).
const IDLE: u32 = 0;
const SLEEPING: u32 = 1;
const READY: u32 = 2;
const RUNNING: u32 = 3;
const WAITED: u32 = 4;
const SHUTDOWN: u32 = 5;

/// Runs a late helper is first left out for; doubled each time it is late again.
#[cfg(not(loom))]
const MIN_SKIP: u32 = 8;
#[cfg(loom)]
const MIN_SKIP: u32 = 1;
/// Most runs a late helper is left out for.
const MAX_SKIP: u32 = 1024;

/// A panic's payload.
type Payload = Box<dyn Any + Send>;

/// The jobs of one `run_all`, on the calling thread's stack.
struct Batch {
    /// The next job to claim; a claim at or past `len` finds none.
    next: AtomicUsize,
    len: usize,
    /// `len` cells of `UnsafeCell<Option<J>>`, each taken by the one thread that claims it.
    jobs: *const (),
    /// `run_job::<J>`: takes job `i` out of `jobs` and runs it.
    run: unsafe fn(*const (), usize),
    /// The calling thread, for a helper to wake when it sleeps in `WAITED`.
    caller: Thread,
}

impl Batch {
    /// Claims jobs and runs them until none are left; returns how many it ran. A job's panic
    /// is caught (the first one kept in `panic`) and the claiming goes on.
    fn claim_and_run(&self, panic: &mut Option<Payload>) -> usize {
        let mut ran = 0;
        loop {
            let i = self.next.fetch_add(1, Relaxed);
            if i >= self.len {
                return ran;
            }
            // SAFETY: `i < len` was claimed by this thread alone, and `jobs` holds `len` cells
            // for as long as any participant may claim (see `run_cells`).
            let result = catch_unwind(AssertUnwindSafe(|| unsafe { (self.run)(self.jobs, i) }));
            ran += 1;
            if let Err(payload) = result
                && panic.is_none()
            {
                *panic = Some(payload);
            }
        }
    }
}

/// Takes job `i` out of the cells at `jobs` and runs it.
///
/// # Safety
/// `jobs` must point to at least `i + 1` live cells of `UnsafeCell<Option<J>>`, cell `i`
/// touched by nothing else during the call.
unsafe fn run_job<J: BandJob>(jobs: *const (), i: usize) {
    // SAFETY: see the function's contract.
    let cell = unsafe { &*jobs.cast::<UnsafeCell<Option<J>>>().add(i) };
    // SAFETY: as above, this thread alone touches cell `i`.
    if let Some(job) = cell.with_mut(|job| unsafe { (*job).take() }) {
        job.run();
    }
}

/// What one helper shares with the caller.
struct Slot {
    state: AtomicU32,
    /// Written by the caller while the helper is `IDLE` or `SLEEPING`, read by the helper
    /// after it accepts (`READY → RUNNING`).
    batch: UnsafeCell<*const Batch>,
    /// The first panic of the helper's jobs in a batch: written by the helper while `RUNNING`,
    /// taken by the caller once it has seen the helper done.
    panic: UnsafeCell<Option<Payload>>,
    /// How long the helper spins for a batch before it sleeps.
    spin: Duration,
}

// SAFETY: `batch` and `panic` are only touched by the side that the state gives them to (see
// the module's documentation), the state's release/acquire pairs ordering the accesses; the
// batch pointed to outlives every access (see `run_cells`), and the jobs in it are `Send`.
unsafe impl Sync for Slot {}
unsafe impl Send for Slot {}

struct Helper {
    slot: Arc<Slot>,
    thread: Thread,
    handle: Option<JoinHandle<()>>,
    /// Runs to leave this helper out of, and how many the next lateness costs. Only touched by
    /// the thread that holds `busy`.
    skip: std::sync::atomic::AtomicU32,
    backoff: std::sync::atomic::AtomicU32,
}

/// A [`BandExecutor`] that runs jobs on the calling thread and on up to `threads − 1` helper
/// threads of its own, which spin for `spin` after each job before they sleep: back-to-back
/// steps hand their bands over within a microsecond, where a pool whose idle threads sleep
/// takes tens of microseconds to wake one.
///
/// Every thread, the calling one included, takes jobs until none are left, so a helper that is
/// late (asleep, or off its core because another process holds it) leaves its job to the
/// others, and one that keeps being late is left out for a while (see the module's
/// documentation). A call made while another is running on the same threads (from another
/// thread) runs its jobs on the calling thread. A panic of the jobs' iterator is resumed
/// before any job runs; a panic in a job is resumed on the calling thread once every other job
/// is done.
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
    /// 1..=[`MAX_SPINNING_THREADS`]), helpers spinning for `spin` after each job. When a helper
    /// cannot be started, the ones already started are stopped again and the error returned.
    pub fn new(threads: usize, spin: Duration) -> std::io::Result<Self> {
        Self::with_spawner(threads, spin, Helper::spawn)
    }

    /// [`SpinningThreads::new`] with helper `i` started by `spawn(i, spin)`.
    fn with_spawner(
        threads: usize,
        spin: Duration,
        mut spawn: impl FnMut(usize, Duration) -> std::io::Result<Helper>,
    ) -> std::io::Result<Self> {
        let helpers = threads.clamp(1, MAX_SPINNING_THREADS) - 1;
        let mut this = Self {
            helpers: Vec::with_capacity(helpers),
            spin,
            busy: AtomicBool::new(false),
        };
        for i in 1..=helpers {
            // On an error, dropping `this` shuts down and joins the helpers started so far.
            this.helpers.push(spawn(i, spin)?);
        }
        Ok(this)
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
            batch: UnsafeCell::new(std::ptr::null()),
            panic: UnsafeCell::new(None),
            spin,
        });
        let shared = Arc::clone(&slot);
        let handle = Builder::new()
            .name(format!("mudcrack band {index}"))
            .spawn(move || helper_loop(&shared))?;
        Ok(Self {
            slot,
            thread: handle.thread().clone(),
            handle: Some(handle),
            skip: std::sync::atomic::AtomicU32::new(0),
            backoff: std::sync::atomic::AtomicU32::new(MIN_SKIP),
        })
    }

    /// Whether to leave the helper out of this run (counting the run down if so).
    fn skipped(&self) -> bool {
        let skip = self.skip.load(Relaxed);
        if skip > 0 {
            self.skip.store(skip - 1, Relaxed);
        }
        skip > 0
    }

    /// Hands `batch` to the helper, waking it if it sleeps; returns whether it slept.
    ///
    /// The helper must be `IDLE` or `SLEEPING` (as every helper is between runs).
    fn hand(&self, batch: *const Batch) -> bool {
        // SAFETY: the helper is IDLE or SLEEPING, so it does not read `batch` until it has
        // accepted the READY stored below (which orders this write before its read), and its
        // last read (if any) came before its `→ IDLE`, which the caller saw with acquire.
        self.slot.batch.with_mut(|slot| unsafe { *slot = batch });
        let slept = self.slot.state.swap(READY, Release) == SLEEPING;
        if slept {
            self.thread.unpark();
        }
        slept
    }

    /// Takes the batch back if the helper has not accepted it yet; else waits until the helper
    /// is done with it, spinning for up to `patience`, then sleeping until the helper wakes
    /// this thread. Afterwards the helper no longer touches the batch.
    fn take_back_or_wait(&self, patience: Duration) -> Finished {
        let state = &self.slot.state;
        if state
            .compare_exchange(READY, IDLE, Acquire, Acquire)
            .is_ok()
        {
            return Finished::TakenBack;
        }
        // The helper accepted: RUNNING, WAITED (set below) or, once done, IDLE or SLEEPING.
        let mut spin = Spin::new(patience);
        let mut waited = false;
        loop {
            match state.load(Acquire) {
                IDLE | SLEEPING => break,
                RUNNING => {
                    if !spin.pause() {
                        waited = true;
                        // The helper wakes this thread when it leaves WAITED; if it is done
                        // already, the exchange fails and the next load sees it.
                        let _ = state.compare_exchange(RUNNING, WAITED, Acquire, Acquire);
                    }
                }
                WAITED => park(),
                other => unreachable!("helper in state {other} while it holds a batch"),
            }
        }
        // SAFETY: the helper is done (seen with acquire above) and only writes `panic` while
        // it holds a batch.
        let panic = self.slot.panic.with_mut(|panic| unsafe { (*panic).take() });
        Finished::Done { waited, panic }
    }

    /// Updates the helper's skipping after a run in which it was handed a batch: `late`, or
    /// on time.
    fn record(&self, late: bool) {
        let backoff = self.backoff.load(Relaxed);
        if late {
            self.skip.store(backoff, Relaxed);
            self.backoff.store((backoff * 2).min(MAX_SKIP), Relaxed);
            // Sleep now rather than spin through runs it is left out of. (If its spin ran out
            // and it sleeps already, this fails and changes nothing.)
            let _ = self
                .slot
                .state
                .compare_exchange(IDLE, SLEEPING, Relaxed, Relaxed);
        } else {
            // Down by one run only: a run whose helper loses its core after taking a job costs
            // the caller many runs' worth of waiting, so one run on time says little.
            self.backoff.store((backoff - 1).max(MIN_SKIP), Relaxed);
        }
    }
}

/// How a helper's part in a run ended.
enum Finished {
    /// It never accepted the batch.
    TakenBack,
    /// It ran (or found no job left to claim), and the caller `waited` longer than its
    /// patience for it; the first panic of its jobs.
    Done {
        waited: bool,
        panic: Option<Payload>,
    },
}

/// A bounded spin: [`Spin::pause`] pauses the CPU for one turn until `limit` has passed. (Under
/// loom, which has no clock, a spin of a non-zero limit is one turn.)
struct Spin {
    #[cfg(not(loom))]
    start: std::time::Instant,
    limit: Duration,
    turns: u32,
}

impl Spin {
    fn new(limit: Duration) -> Self {
        Self {
            #[cfg(not(loom))]
            start: std::time::Instant::now(),
            limit,
            turns: 0,
        }
    }

    /// One turn of spinning; `false` (without pausing) once the time is up. The clock is only
    /// read every 64 turns: reading it costs far more than a pause.
    fn pause(&mut self) -> bool {
        self.turns = self.turns.wrapping_add(1);
        #[cfg(not(loom))]
        if self.turns % 64 == 1 && self.start.elapsed() >= self.limit {
            return false;
        }
        #[cfg(loom)]
        if self.limit.is_zero() || self.turns > 1 {
            return false;
        }
        spin_loop();
        true
    }
}

/// The helper's side: waits for batches and claims their jobs until shut down.
fn helper_loop(slot: &Slot) {
    while wait_for_batch(slot) {
        // SAFETY: accepted READY, which the caller stored after writing the pointer.
        let batch = slot.batch.with(|batch| unsafe { *batch });
        // SAFETY: the caller keeps the batch alive until it sees this helper leave RUNNING or
        // WAITED, which only `Done` below does, after the last use of `batch`.
        let batch = unsafe { &*batch };
        let done = Done {
            slot,
            caller: batch.caller.clone(),
        };
        let mut panic = None;
        batch.claim_and_run(&mut panic);
        // SAFETY: this helper holds the batch (RUNNING or WAITED), so the caller does not touch
        // `panic` until `done` below.
        slot.panic.with_mut(|slot| unsafe { *slot = panic });
        drop(done);
    }
}

/// Spins, then sleeps, until handed a batch (`true`, once accepted) or shut down (`false`).
fn wait_for_batch(slot: &Slot) -> bool {
    let state = &slot.state;
    let mut spin = Spin::new(slot.spin);
    loop {
        match state.load(Acquire) {
            READY => {
                if state
                    .compare_exchange(READY, RUNNING, Acquire, Relaxed)
                    .is_ok()
                {
                    return true;
                }
            }
            IDLE => {
                if !spin.pause() {
                    // Release: a caller that sees SLEEPING after its own READY also sees
                    // everything this helper did before (see `take_back_or_wait`).
                    let _ = state.compare_exchange(IDLE, SLEEPING, Release, Relaxed);
                }
            }
            SLEEPING => {
                park();
                // Woken (or spuriously): a batch is likely on its way, so spin afresh.
                spin = Spin::new(slot.spin);
            }
            SHUTDOWN => return false,
            other => unreachable!("helper waiting for a batch in state {other}"),
        }
    }
}

/// Marks a helper done with its batch when dropped, after its last use of the batch, on every
/// path (a panic outside the jobs included): leaves RUNNING or WAITED, and wakes the caller
/// from WAITED.
struct Done<'a> {
    slot: &'a Slot,
    caller: Thread,
}

impl Drop for Done<'_> {
    fn drop(&mut self) {
        if self.slot.state.swap(IDLE, Release) == WAITED {
            self.caller.unpark();
        }
    }
}

/// Clears `busy` when dropped.
struct Busy<'a>(&'a AtomicBool);

impl<'a> Busy<'a> {
    /// Takes `busy`, unless another call holds it.
    fn take(busy: &'a AtomicBool) -> Option<Self> {
        (!busy.swap(true, Acquire)).then_some(Self(busy))
    }
}

impl Drop for Busy<'_> {
    fn drop(&mut self) {
        self.0.store(false, Release);
    }
}

/// The helpers a batch was handed to. Dropped, it closes the batch to further claims and
/// takes it back from each of them or waits until each is done with it, so the batch and its
/// jobs outlive every helper's use on every path, unwinding included.
struct Handoff<'a> {
    helpers: &'a [Helper],
    batch: &'a Batch,
    /// Bit `i`: helper `i` was handed the batch and not yet finished with; and it slept when
    /// handed it.
    handed: u64,
    slept: u64,
}

impl Handoff<'_> {
    /// Finishes every handed helper; returns the first panic of their jobs (or `panic`, when
    /// given) and notes which helpers were late. A helper is late when it was taken back
    /// although it was spinning when handed the batch, or when the caller waited for it for
    /// longer than `patience` (the time one of the caller's own jobs took).
    fn finish(&mut self, patience: Duration, mut panic: Option<Payload>) -> Option<Payload> {
        while self.handed != 0 {
            let i = self.handed.trailing_zeros() as usize;
            self.handed &= !(1 << i);
            let helper = &self.helpers[i];
            let late = match helper.take_back_or_wait(patience) {
                Finished::TakenBack => self.slept & (1 << i) == 0,
                Finished::Done { waited, panic: p } => {
                    if panic.is_none() {
                        panic = p;
                    }
                    waited
                }
            };
            helper.record(late);
        }
        panic
    }
}

impl Drop for Handoff<'_> {
    fn drop(&mut self) {
        if self.handed != 0 {
            // Unwinding (or finish was not called): no more claims, then wait for the helpers.
            self.batch.next.store(self.batch.len, Relaxed);
            while self.handed != 0 {
                let i = self.handed.trailing_zeros() as usize;
                self.handed &= !(1 << i);
                drop(self.helpers[i].take_back_or_wait(Duration::ZERO));
            }
        }
    }
}

impl SpinningThreads {
    /// Runs the jobs in `cells` on this thread and the helpers.
    fn run_cells<J: BandJob>(&self, cells: &[UnsafeCell<Option<J>>]) {
        let batch = Batch {
            next: AtomicUsize::new(0),
            len: cells.len(),
            jobs: cells.as_ptr().cast(),
            run: run_job::<J>,
            caller: current(),
        };
        let mut handoff = Handoff {
            helpers: &self.helpers,
            batch: &batch,
            handed: 0,
            slept: 0,
        };
        // One helper per job but the one this thread starts with, leaving out late helpers.
        let mut wanted = cells.len().saturating_sub(1);
        for (i, helper) in self.helpers.iter().enumerate() {
            if wanted == 0 {
                break;
            }
            if helper.skipped() {
                continue;
            }
            if helper.hand(&batch) {
                handoff.slept |= 1 << i;
            }
            handoff.handed |= 1 << i;
            wanted -= 1;
        }
        #[cfg(not(loom))]
        let start = std::time::Instant::now();
        let mut panic = None;
        let ran = batch.claim_and_run(&mut panic);
        #[cfg(not(loom))]
        let patience = start.elapsed() / ran.max(1) as u32;
        #[cfg(loom)]
        let patience = Duration::from_nanos(ran as u64);
        let panic = handoff.finish(patience, panic);
        drop(handoff);
        // Under loom, a write to every cell: a helper's access that the handoff did not order
        // before this point (and before the cells are dropped) is reported as a race.
        #[cfg(loom)]
        cells.iter().for_each(|cell| cell.with_mut(|_| ()));
        if let Some(payload) = panic {
            resume_unwind(payload);
        }
    }
}

impl BandExecutor for SpinningThreads {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        let busy = (!self.helpers.is_empty()).then(|| Busy::take(&self.busy));
        let Some(_busy) = busy.flatten() else {
            jobs.for_each(BandJob::run);
            return;
        };
        // Every job is taken before any is handed out: if the iterator panics, no helper has
        // anything of it (the jobs taken so far are dropped, `_busy` is cleared).
        let mut jobs = jobs;
        let array: [UnsafeCell<Option<J>>; ON_STACK] =
            std::array::from_fn(|_| UnsafeCell::new(None));
        let mut len = 0;
        for (cell, job) in array.iter().zip(jobs.by_ref()) {
            // SAFETY: nothing else has the cells yet.
            cell.with_mut(|cell| unsafe { *cell = Some(job) });
            len += 1;
        }
        let heap: Vec<UnsafeCell<Option<J>>>;
        let cells = match jobs.next() {
            None => &array[..len],
            Some(more) => {
                let more = std::iter::once(more).chain(jobs);
                heap = (array.into_iter().take(len))
                    .chain(more.map(|job| UnsafeCell::new(Some(job))))
                    .collect();
                &heap[..]
            }
        };
        self.run_cells(cells);
    }
}

impl Drop for SpinningThreads {
    fn drop(&mut self) {
        // No run is in progress (`&mut self`): every helper is IDLE or SLEEPING.
        for helper in &self.helpers {
            if helper.slot.state.swap(SHUTDOWN, Release) == SLEEPING {
                helper.thread.unpark();
            }
        }
        for helper in &mut self.helpers {
            if let Some(handle) = helper.handle.take() {
                let _ = handle.join();
            }
        }
    }
}

#[cfg(all(test, not(loom)))]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering::SeqCst};
    use std::time::Instant;

    /// How long a test job waits for the others before it gives up and reports it.
    const TIMEOUT: Duration = Duration::from_secs(10);

    /// A job that waits until `parties` jobs have started (so each runs on a thread of its
    /// own), or until [`TIMEOUT`], which it reports; it panics when it runs on a helper and
    /// `panic_on_helper` is set.
    struct Meet {
        arrived: Arc<AtomicUsize>,
        parties: usize,
        timed_out: Arc<AtomicBool>,
        ran: Arc<AtomicUsize>,
        panic_on_helper: bool,
    }

    impl BandJob for Meet {
        fn run(self) {
            self.ran.fetch_add(1, SeqCst);
            self.arrived.fetch_add(1, SeqCst);
            let deadline = Instant::now() + TIMEOUT;
            while self.arrived.load(SeqCst) < self.parties {
                if Instant::now() > deadline {
                    self.timed_out.store(true, SeqCst);
                    break;
                }
                std::thread::yield_now();
            }
            let name = std::thread::current().name().map(str::to_owned);
            if self.panic_on_helper && name.is_some_and(|n| n.starts_with("mudcrack band")) {
                panic!("helper job panics");
            }
        }
    }

    /// Shared counters of a set of [`Meet`] jobs.
    #[derive(Default)]
    struct Meeting {
        arrived: Arc<AtomicUsize>,
        timed_out: Arc<AtomicBool>,
        ran: Arc<AtomicUsize>,
    }

    impl Meeting {
        fn jobs(&self, parties: usize, panic_on_helper: bool) -> impl Iterator<Item = Meet> {
            (0..parties).map(move |_| Meet {
                arrived: Arc::clone(&self.arrived),
                parties,
                timed_out: Arc::clone(&self.timed_out),
                ran: Arc::clone(&self.ran),
                panic_on_helper,
            })
        }
    }

    /// Runs `threads.threads()` jobs that each wait for all the others: only passes when every
    /// helper takes one. Fails (after [`TIMEOUT`]) instead of hanging when one does not.
    fn every_helper_takes_a_job(threads: &SpinningThreads) {
        // Not a test of the skipping: a helper found late in an earlier run (on a loaded
        // machine it may lose its core at any time) is handed a job all the same.
        threads
            .helpers
            .iter()
            .for_each(|h| h.skip.store(0, Relaxed));
        let meeting = Meeting::default();
        threads.run_all(meeting.jobs(threads.threads(), false));
        assert!(
            !meeting.timed_out.load(SeqCst),
            "a helper did not take a job within {TIMEOUT:?}"
        );
        assert_eq!(meeting.ran.load(SeqCst), threads.threads());
    }

    /// A job that counts its runs and its drops.
    struct Counted(Arc<AtomicUsize>, Arc<AtomicUsize>);

    impl BandJob for Counted {
        fn run(self) {
            self.0.fetch_add(1, SeqCst);
        }
    }

    impl Drop for Counted {
        fn drop(&mut self) {
            self.1.fetch_add(1, SeqCst);
        }
    }

    #[test]
    fn sleeping_helpers_wake_for_the_next_run() {
        let threads = SpinningThreads::new(3, Duration::from_micros(1)).unwrap();
        for _ in 0..5 {
            // Past their spin: the helpers sleep.
            std::thread::sleep(Duration::from_millis(5));
            every_helper_takes_a_job(&threads);
        }
        // And spinning ones, back to back.
        for _ in 0..20 {
            every_helper_takes_a_job(&threads);
        }
    }

    #[test]
    fn a_panicking_iterator_hands_nothing_out_and_leaves_the_threads_usable() {
        let threads = SpinningThreads::new(2, Duration::from_millis(1)).unwrap();
        let (ran, dropped) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
        let jobs = (0..4).map(|i| {
            assert!(i < 2, "the iterator panics");
            Counted(Arc::clone(&ran), Arc::clone(&dropped))
        });
        let result = catch_unwind(AssertUnwindSafe(|| threads.run_all(jobs)));
        let message = result.expect_err("the iterator's panic reaches the caller");
        assert_eq!(message.downcast_ref::<&str>(), Some(&"the iterator panics"));
        assert_eq!(ran.load(SeqCst), 0, "no job ran");
        assert_eq!(dropped.load(SeqCst), 2, "the jobs taken were dropped");
        // Not left busy: the helper still takes jobs.
        every_helper_takes_a_job(&threads);
    }

    #[test]
    fn a_panicking_job_on_a_helper_reaches_the_caller_after_every_job_is_done() {
        let threads = SpinningThreads::new(3, Duration::from_millis(1)).unwrap();
        for _ in 0..3 {
            threads
                .helpers
                .iter()
                .for_each(|h| h.skip.store(0, Relaxed));
            let meeting = Meeting::default();
            let result = catch_unwind(AssertUnwindSafe(|| {
                threads.run_all(meeting.jobs(3, true));
            }));
            let message = result.expect_err("the helpers' panic reaches the caller");
            assert_eq!(message.downcast_ref::<&str>(), Some(&"helper job panics"));
            assert_eq!(meeting.ran.load(SeqCst), 3, "every job ran");
            assert!(
                !meeting.timed_out.load(SeqCst),
                "each on a thread of its own"
            );
        }
        every_helper_takes_a_job(&threads);
    }

    #[test]
    fn jobs_past_the_array_run_once_each_and_are_dropped() {
        let threads = SpinningThreads::new(3, Duration::from_millis(1)).unwrap();
        let (ran, dropped) = (Arc::new(AtomicUsize::new(0)), Arc::new(AtomicUsize::new(0)));
        let n = 3 * MAX_SPINNING_THREADS + 5;
        threads.run_all((0..n).map(|_| Counted(Arc::clone(&ran), Arc::clone(&dropped))));
        assert_eq!(ran.load(SeqCst), n);
        assert_eq!(dropped.load(SeqCst), n);
    }

    #[test]
    fn calls_from_two_threads_at_once_each_run_every_job() {
        let threads = SpinningThreads::new(2, Duration::from_millis(1)).unwrap();
        let ran = Arc::new(AtomicUsize::new(0));
        let dropped = Arc::new(AtomicUsize::new(0));
        std::thread::scope(|scope| {
            for _ in 0..2 {
                scope.spawn(|| {
                    for _ in 0..200 {
                        let jobs = (0..3).map(|_| Counted(Arc::clone(&ran), Arc::clone(&dropped)));
                        threads.run_all(jobs);
                    }
                });
            }
        });
        assert_eq!(ran.load(SeqCst), 2 * 200 * 3);
        assert_eq!(dropped.load(SeqCst), 2 * 200 * 3);
    }

    #[test]
    fn a_helper_that_cannot_start_stops_the_ones_started_before_it() {
        let mut started = Vec::new();
        let result = SpinningThreads::with_spawner(5, Duration::from_millis(50), |i, spin| {
            if i == 3 {
                return Err(std::io::Error::other("no thread for helper 3"));
            }
            let helper = Helper::spawn(i, spin)?;
            started.push(std::sync::Arc::downgrade(&helper.slot));
            Ok(helper)
        });
        assert_eq!(result.unwrap_err().to_string(), "no thread for helper 3");
        assert_eq!(started.len(), 2);
        // Joined: each helper thread has ended and let go of its slot.
        assert!(started.iter().all(|slot| slot.upgrade().is_none()));
    }

    #[test]
    fn a_late_helper_is_left_out_then_tried_again() {
        let threads = SpinningThreads::new(2, Duration::from_millis(1)).unwrap();
        let helper = &threads.helpers[0];
        helper.record(true);
        assert_eq!(helper.skip.load(Relaxed), MIN_SKIP);
        assert_eq!(helper.backoff.load(Relaxed), 2 * MIN_SKIP);
        // Left out: its jobs run on the caller, which is not late.
        let caller = std::thread::current().id();
        for _ in 0..MIN_SKIP {
            let on_caller = Arc::new(AtomicUsize::new(0));
            let jobs = (0..2).map(|_| {
                let on_caller = Arc::clone(&on_caller);
                OnCaller(caller, on_caller)
            });
            threads.run_all(jobs);
            assert_eq!(on_caller.load(SeqCst), 2);
        }
        assert_eq!(helper.skip.load(Relaxed), 0);
        // Then handed jobs again.
        every_helper_takes_a_job(&threads);
        // On time (whether this run was depends on the machine's load): one run less next time.
        let backoff = helper.backoff.load(Relaxed);
        helper.skip.store(0, Relaxed);
        helper.record(false);
        assert_eq!(helper.skip.load(Relaxed), 0);
        assert_eq!(helper.backoff.load(Relaxed), (backoff - 1).max(MIN_SKIP));
        // Late again: left out for that many runs.
        helper.record(true);
        assert_eq!(helper.skip.load(Relaxed), (backoff - 1).max(MIN_SKIP));
    }

    /// A job that counts whether it ran on the thread `.0`.
    struct OnCaller(std::thread::ThreadId, Arc<AtomicUsize>);

    impl BandJob for OnCaller {
        fn run(self) {
            if std::thread::current().id() == self.0 {
                self.1.fetch_add(1, SeqCst);
            }
        }
    }
}

#[cfg(all(test, loom))]
mod loom_tests {
    //! The handoff protocol in every interleaving loom explores: run with
    //! `cargo rustc --profile test --lib --no-default-features -- --cfg loom` and the test
    //! binary's `loom_tests` filter (see `.ci/run`).

    use super::*;
    use loom::sync::atomic::AtomicUsize as Counter;

    /// A value the caller owns and one job writes, checked by loom for unordered accesses.
    struct Cell(loom::cell::UnsafeCell<u32>);

    // SAFETY: each cell is written by one job, and read by the caller after `run_all` (loom
    // checks that the handoff orders the two).
    unsafe impl Sync for Cell {}

    impl Cell {
        fn new() -> Self {
            Self(loom::cell::UnsafeCell::new(0))
        }

        fn get(&self) -> u32 {
            // SAFETY: loom checks the access.
            self.0.with(|v| unsafe { *v })
        }
    }

    /// Writes 1 into its cell; panics instead if `.1` is set (after the write).
    struct Write<'a>(&'a Cell, bool);

    impl BandJob for Write<'_> {
        fn run(self) {
            // SAFETY: loom checks the access.
            self.0.0.with_mut(|v| unsafe { *v += 1 });
            if self.1 {
                std::panic::panic_any(Boom);
            }
        }
    }

    /// The payload of the jobs' planned panics.
    struct Boom;

    /// Silences the default panic message for [`Boom`] only.
    fn quiet_booms() {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !info.payload().is::<Boom>() {
                default(info);
            }
        }));
    }

    /// `n` jobs into `cells`, job `panicking` panicking.
    fn writes(cells: &[Cell], panicking: Option<usize>) -> impl Iterator<Item = Write<'_>> {
        cells
            .iter()
            .enumerate()
            .map(move |(i, cell)| Write(cell, panicking == Some(i)))
    }

    fn model(f: impl Fn() + Sync + Send + 'static) {
        let mut builder = loom::model::Builder::new();
        if builder.preemption_bound.is_none() {
            builder.preemption_bound = Some(3);
        }
        builder.check(f);
    }

    #[test]
    fn loom_handoff_runs_every_job_once_and_publishes_its_writes() {
        model(|| {
            let threads = SpinningThreads::new(2, Duration::from_nanos(1)).unwrap();
            let cells = [Cell::new(), Cell::new()];
            threads.run_all(writes(&cells, None));
            assert!(cells.iter().all(|c| c.get() == 1));
        });
    }

    #[test]
    fn loom_jobs_past_the_stack_array_run_too() {
        model(|| {
            let threads = SpinningThreads::new(2, Duration::from_nanos(1)).unwrap();
            let cells: [Cell; ON_STACK + 1] = std::array::from_fn(|_| Cell::new());
            threads.run_all(writes(&cells, None));
            assert!(cells.iter().all(|c| c.get() == 1));
        });
    }

    #[test]
    fn loom_a_sleeping_helper_is_woken_for_each_run() {
        model(|| {
            // No spin: the helper goes to sleep as soon as it has nothing to do.
            let threads = SpinningThreads::new(2, Duration::ZERO).unwrap();
            for _ in 0..2 {
                let cells = [Cell::new(), Cell::new()];
                threads.run_all(writes(&cells, None));
                assert!(cells.iter().all(|c| c.get() == 1));
            }
        });
    }

    #[test]
    fn loom_a_late_helper_is_put_to_sleep_left_out_and_woken_again() {
        model(|| {
            let threads = SpinningThreads::new(2, Duration::from_nanos(1)).unwrap();
            for _ in 0..3 {
                let cells = [Cell::new(), Cell::new()];
                threads.run_all(writes(&cells, None));
                assert!(cells.iter().all(|c| c.get() == 1));
            }
        });
    }

    #[test]
    fn loom_a_panicking_job_reaches_the_caller_after_every_job() {
        quiet_booms();
        model(|| {
            let threads = SpinningThreads::new(2, Duration::from_nanos(1)).unwrap();
            let cells = [Cell::new(), Cell::new()];
            let result = catch_unwind(AssertUnwindSafe(|| {
                threads.run_all(writes(&cells, Some(1)));
            }));
            assert!(result.is_err_and(|p| p.is::<Boom>()));
            assert!(cells.iter().all(|c| c.get() == 1));
            // Usable again.
            let cells = [Cell::new(), Cell::new()];
            threads.run_all(writes(&cells, None));
            assert!(cells.iter().all(|c| c.get() == 1));
        });
    }

    #[test]
    fn loom_a_panicking_iterator_hands_nothing_out() {
        quiet_booms();
        model(|| {
            let threads = SpinningThreads::new(2, Duration::from_nanos(1)).unwrap();
            let cells = [Cell::new(), Cell::new()];
            let jobs = writes(&cells, None).enumerate().map(|(i, job)| {
                if i == 1 {
                    std::panic::panic_any(Boom);
                }
                job
            });
            let result = catch_unwind(AssertUnwindSafe(|| threads.run_all(jobs)));
            assert!(result.is_err_and(|p| p.is::<Boom>()));
            assert!(cells.iter().all(|c| c.get() == 0), "no job ran");
            let cells = [Cell::new(), Cell::new()];
            threads.run_all(writes(&cells, None));
            assert!(cells.iter().all(|c| c.get() == 1));
        });
    }

    #[test]
    fn loom_two_callers_at_once_each_run_every_job() {
        model(|| {
            let threads = Arc::new(SpinningThreads::new(2, Duration::ZERO).unwrap());
            let other = {
                let threads = Arc::clone(&threads);
                loom::thread::spawn(move || {
                    let ran = Counter::new(0);
                    threads.run_all((0..2).map(|_| Count(&ran)));
                    ran.load(Relaxed)
                })
            };
            let ran = Counter::new(0);
            threads.run_all((0..2).map(|_| Count(&ran)));
            assert_eq!(ran.load(Relaxed), 2);
            assert_eq!(other.join().unwrap(), 2);
        });
    }

    /// Counts its run.
    struct Count<'a>(&'a Counter);

    impl BandJob for Count<'_> {
        fn run(self) {
            self.0.fetch_add(1, Relaxed);
        }
    }

    #[test]
    fn loom_dropping_the_threads_stops_a_spinning_or_sleeping_helper() {
        model(|| {
            drop(SpinningThreads::new(2, Duration::from_nanos(1)).unwrap());
        });
        model(|| {
            drop(SpinningThreads::new(2, Duration::ZERO).unwrap());
        });
    }
}
