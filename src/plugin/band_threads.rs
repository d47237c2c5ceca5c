//! Which threads split a large surface's rows: Bevy's compute pool or a pool of the plugin's own.

use bevy::app::App;
use bevy::ecs::reflect::ReflectResource;
use bevy::ecs::resource::Resource;
use bevy::log::warn;
use bevy::reflect::Reflect;
use bevy::tasks::ComputeTaskPool;

use crate::model::fast::BandPool;

/// Which threads share the rows of a large surface (one of at least
/// [`PARALLEL_SPRINGS`](super::PARALLEL_SPRINGS) springs on the fast kernel) between them.
/// Results are bit-identical either way.
///
/// Set it with [`MudPlugin::with_band_threads`](super::MudPlugin::with_band_threads);
/// the plugin also keeps the choice it made as a resource (with the thread count it got), which
/// [`BandThreads::threads`] reads.
#[derive(Resource, Reflect, Debug, Clone, PartialEq)]
#[reflect(Resource, Debug, PartialEq)]
pub enum BandThreads {
    /// Bevy's `ComputeTaskPool` (the default). Its idle threads sleep, so it costs nothing when
    /// the simulation is idle, but waking one costs more than a small surface's step: it pays
    /// for large surfaces (`docs/performance.md` says from which size).
    ComputePool,
    /// `threads` threads of the plugin's own: the system's thread and a rayon pool of
    /// `threads − 1`, whose idle threads look for work a short while before they sleep. Steps
    /// that follow each other closely (a headless run, several fixed steps in one frame) hand a
    /// band over without waking a thread, so smaller surfaces gain from a second thread too
    /// (`docs/performance.md`).
    Dedicated {
        /// Threads in all, the calling thread included; 0: as many as Bevy's compute pool has
        /// when the plugin is added.
        threads: usize,
    },
}

impl BandThreads {
    /// [`BandThreads::Dedicated`] on `threads` threads.
    pub fn dedicated(threads: usize) -> Self {
        Self::Dedicated { threads }
    }

    /// Threads a large surface's rows are split across: those of Bevy's compute pool (1 before
    /// it exists), or the dedicated pool's.
    pub fn threads(&self) -> usize {
        match self {
            Self::ComputePool => ComputeTaskPool::try_get().map_or(1, |pool| pool.thread_num()),
            Self::Dedicated { threads } => *threads,
        }
    }
}

/// The plugin's own band threads, when [`MudPlugin::band_threads`](super::MudPlugin)
/// asks for them.
#[derive(Resource, Debug)]
pub(crate) struct BandWorkers(pub BandPool);

/// Starts the dedicated threads `asked` names, if any; the band threads in use (the compute
/// pool, with a warning, when they cannot be started).
pub(super) fn start(asked: &BandThreads, app: &mut App) -> BandThreads {
    let BandThreads::Dedicated { threads } = *asked else {
        return BandThreads::ComputePool;
    };
    let threads = match threads {
        0 => BandThreads::ComputePool.threads(),
        n => n,
    };
    match BandPool::new(threads) {
        Ok(pool) => {
            let threads = pool.threads();
            app.insert_resource(BandWorkers(pool));
            BandThreads::Dedicated { threads }
        }
        Err(e) => {
            warn!("mudcrack: no dedicated band threads ({e}); using the compute pool");
            BandThreads::ComputePool
        }
    }
}
