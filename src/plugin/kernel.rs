//! Which kernel runs a surface's step, and on which threads its bands run.

use bevy::tasks::{ComputeTaskPool, TaskPool};

use super::components::{MudSurface, SurfaceWorkspace};
use crate::model::fast::{BandExecutor, BandJob, BandPool, FastGrid, Sequential};
use crate::model::surface::fast_applies;
use crate::model::{Scheme, SimParams, Substeps};

/// Surfaces with at least this many springs have their rows split across the band threads
/// ([`BandThreads`](super::BandThreads)); smaller ones run whole, many at a time.
pub const PARALLEL_SPRINGS: usize = 32_768;

/// `true` when the surface's step goes through [`advance`](crate::model::advance) (every
/// scheme and substep setting but the original scheme with one substep, which runs the three
/// passes).
pub(crate) fn uses_advance(params: &SimParams) -> bool {
    params.scheme != Scheme::Original || params.substeps != Substeps::Fixed(1)
}

/// `true` when the surface's original step runs the fast kernel (asked for, and on a grid).
pub(crate) fn runs_fast(surface: &MudSurface) -> bool {
    fast_applies(&surface.params) && surface.lattice.grid_rows().is_some()
}

/// The fast kernel's workspace of a surface that runs it (its state is that kernel's).
pub(crate) fn fast_workspace<'a>(
    workspace: &'a SurfaceWorkspace,
    surface: &MudSurface,
) -> Option<&'a FastGrid> {
    workspace.fast.as_ref().filter(|_| runs_fast(surface))
}

unstable_pub! {
    /// Runs fast-kernel bands on a Bevy [`TaskPool`], one task per band: the first on the calling
    /// thread, which needs no wake-up, the others on the pool's threads (the calling thread helps
    /// with them once its own is done).
    #[derive(Clone, Copy)]
    struct TaskPoolExecutor<'a>(pub &'a TaskPool);
}

impl BandExecutor for TaskPoolExecutor<'_> {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        self.0.scope(|scope| {
            let mut jobs = jobs;
            let own = jobs.next();
            for job in jobs {
                scope.spawn(async move { job.run() });
            }
            if let Some(job) = own {
                scope.spawn_on_scope(async move { job.run() });
            }
        });
    }
}

/// Where a surface's fast-kernel bands run: inline, across Bevy's compute pool, or on the
/// plugin's dedicated threads.
#[derive(Clone, Copy)]
pub(crate) enum Executor<'a> {
    Inline,
    Pool(&'static ComputeTaskPool),
    Dedicated(&'a BandPool),
}

impl Executor<'_> {
    /// The executor that splits large surfaces: the dedicated threads when the plugin has more
    /// than one, else the compute pool when it has more than one thread, else none.
    pub(crate) fn parallel(dedicated: Option<&BandPool>) -> Option<Executor<'_>> {
        match dedicated.filter(|threads| threads.threads() > 1) {
            Some(threads) => Some(Executor::Dedicated(threads)),
            None => ComputeTaskPool::try_get()
                .filter(|pool| pool.thread_num() > 1)
                .map(Executor::Pool),
        }
    }

    /// Bands to split a surface's rows into.
    pub(crate) fn bands(&self) -> usize {
        match self {
            Self::Inline => 1,
            Self::Pool(pool) => pool.thread_num(),
            Self::Dedicated(threads) => threads.threads(),
        }
    }
}

impl BandExecutor for Executor<'_> {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        match self {
            Self::Inline => Sequential.run_all(jobs),
            Self::Pool(pool) => TaskPoolExecutor(pool).run_all(jobs),
            Self::Dedicated(threads) => threads.run_all(jobs),
        }
    }
}
