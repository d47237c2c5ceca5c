//! Bevy glue: the plugin, the surface components, the system sets, the systems and the
//! messages.
//!
//! The model lives in [`crate::model`]; this module only stores it in components of one entity
//! per surface and runs its passes in a fixed-timestep schedule.

mod budget;
mod components;
mod diagnostics;
mod kernel;
mod messages;
mod prepare;
mod sets;
mod sleep;
mod step;
mod totals;
mod writeback;

use std::time::Duration;

use bevy::app::{App, FixedUpdate, Plugin};
use bevy::ecs::intern::Interned;
use bevy::ecs::reflect::ReflectResource;
use bevy::ecs::resource::Resource;
use bevy::ecs::schedule::{IntoScheduleConfigs, ScheduleLabel};
use bevy::ecs::system::ParamSet;
use bevy::log::warn;
use bevy::reflect::Reflect;
use bevy::tasks::ComputeTaskPool;

use crate::model::fast::SpinningThreads;

pub(crate) use budget::BudgetTracker;
pub use budget::StepBudget;
#[allow(deprecated)]
pub use components::MudSurfaceBundle;
pub use components::{
    IndexOutOfRange, MudSurface, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl,
    SurfaceHealth, SurfacePoints, SurfaceSprings, SurfaceWorkspace,
};
pub use diagnostics::MudDiagnosticsPlugin;
pub use kernel::PARALLEL_SPRINGS;
#[doc(hidden)]
pub use kernel::TaskPoolExecutor;
pub use messages::{CracksFormed, SpringBroken, SurfaceDiverged, SurfaceSettled, SurfaceWoke};
pub use sets::MudcrackSystems;
pub use sleep::SleepSettings;
pub use totals::SimulationTotals;

/// Which threads share the rows of a large surface (one of at least [`PARALLEL_SPRINGS`]
/// springs on the fast kernel) between them. Results are bit-identical either way.
///
/// Set it with [`MudcrackPlugin::with_band_threads`]; the plugin also keeps the choice it made
/// as a resource (with the thread count it got), which [`BandThreads::threads`] reads.
#[derive(Resource, Reflect, Debug, Clone, PartialEq)]
#[reflect(Resource, Debug, PartialEq)]
pub enum BandThreads {
    /// Bevy's `ComputeTaskPool` (the default). Its idle threads sleep, and waking one takes
    /// tens of microseconds, so this pays for surfaces whose step takes well over that (about
    /// 1000×1000), and costs nothing when the simulation is idle.
    ComputePool,
    /// `threads` threads of the plugin's own: the system's thread and `threads − 1` helpers
    /// that, after each job, spin for `spin` before they sleep. Steps that follow each other
    /// within `spin` (a headless run, several fixed steps in one frame) hand a band over within
    /// a microsecond; each helper burns up to `spin` of CPU time after each step. Every thread
    /// takes bands until none are left, so a helper that is late (asleep, or off its core while
    /// another process holds it) leaves its band to the system's thread, and one that keeps
    /// being late is left out (asleep) for a while.
    Spinning {
        /// Threads in all, the calling thread included; 0: as many as Bevy's compute pool has
        /// when the plugin is added.
        threads: usize,
        /// How long an idle helper spins before it sleeps.
        spin: Duration,
    },
}

impl BandThreads {
    /// [`BandThreads::Spinning`] on `threads` threads with the default spin of 2 ms.
    pub fn spinning(threads: usize) -> Self {
        Self::Spinning {
            threads,
            spin: Duration::from_millis(2),
        }
    }

    /// Threads a large surface's rows are split across: those of Bevy's compute pool (1 before
    /// it exists), or the spinning threads'.
    pub fn threads(&self) -> usize {
        match self {
            Self::ComputePool => ComputeTaskPool::try_get().map_or(1, |pool| pool.thread_num()),
            Self::Spinning { threads, .. } => *threads,
        }
    }
}

/// The plugin's spinning threads, when [`MudcrackPlugin::band_threads`] asks for them.
#[derive(Resource, Debug)]
pub(crate) struct BandWorkers(pub SpinningThreads);

/// The schedule [`MudcrackPlugin`] runs in, for plugins that place systems beside it.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq)]
pub struct MudcrackSchedule(pub Interned<dyn ScheduleLabel>);

/// Simulates every [`MudSurface`] in the world, one model step per run of its schedule.
///
/// Works under `MinimalPlugins` (no window, no renderer). By default the systems run in
/// [`FixedUpdate`], so a surface advances one step of its own Δt per tick of Bevy's fixed clock
/// (64 Hz unless changed) whatever the frame rate. Each tick runs three systems, one per
/// [`MudcrackSystems`] set (prepare, step, writeback), chained without sync points, so a game
/// can place its own systems between them.
#[derive(Debug, Clone)]
pub struct MudcrackPlugin {
    /// The schedule the simulation runs in (default [`FixedUpdate`]).
    pub schedule: Interned<dyn ScheduleLabel>,
    /// Which threads split large surfaces (default [`BandThreads::ComputePool`]).
    pub band_threads: BandThreads,
    /// Most time the simulation may take per frame (default `None`: no bound); surfaces that
    /// do not fit wait for a later tick, in turn, with unchanged results. The initial value of
    /// the [`StepBudget`] resource.
    pub max_time_per_frame: Option<Duration>,
}

impl Default for MudcrackPlugin {
    fn default() -> Self {
        Self {
            schedule: FixedUpdate.intern(),
            band_threads: BandThreads::ComputePool,
            max_time_per_frame: None,
        }
    }
}

impl MudcrackPlugin {
    /// The plugin with its systems in `schedule` instead of [`FixedUpdate`].
    pub fn in_schedule(schedule: impl ScheduleLabel) -> Self {
        Self {
            schedule: schedule.intern(),
            ..Self::default()
        }
    }

    /// The plugin with the simulation bounded to `budget` per frame (see [`StepBudget`]).
    pub fn with_max_time_per_frame(self, budget: Duration) -> Self {
        Self {
            max_time_per_frame: Some(budget),
            ..self
        }
    }

    /// The plugin with large surfaces split across `band_threads`.
    pub fn with_band_threads(self, band_threads: BandThreads) -> Self {
        Self {
            band_threads,
            ..self
        }
    }

    /// Starts the spinning threads asked for, if any; the band threads in use.
    fn start_band_threads(&self, app: &mut App) -> BandThreads {
        let BandThreads::Spinning { threads, spin } = self.band_threads else {
            return BandThreads::ComputePool;
        };
        let threads = match threads {
            0 => BandThreads::ComputePool.threads(),
            n => n,
        };
        match SpinningThreads::new(threads, spin) {
            Ok(workers) => {
                app.insert_resource(BandWorkers(workers));
                BandThreads::Spinning { threads, spin }
            }
            Err(e) => {
                warn!("mudcrack: no spinning band threads ({e}); using the compute pool");
                BandThreads::ComputePool
            }
        }
    }
}

impl Plugin for MudcrackPlugin {
    fn build(&self, app: &mut App) {
        let band_threads = self.start_band_threads(app);
        register_types(app);
        app.add_message::<SpringBroken>()
            .add_message::<SurfaceDiverged>()
            .add_message::<SurfaceSettled>()
            .add_message::<SurfaceWoke>()
            .insert_resource(band_threads)
            .insert_resource(MudcrackSchedule(self.schedule))
            .init_resource::<SleepSettings>()
            .init_resource::<SimulationTotals>()
            .insert_resource(StepBudget {
                max_time_per_frame: self.max_time_per_frame,
            })
            .init_resource::<BudgetTracker>();
        app.configure_sets(
            self.schedule,
            (
                MudcrackSystems::Prepare,
                MudcrackSystems::Step,
                MudcrackSystems::Writeback,
            )
                .chain_ignore_deferred(),
        );
        #[allow(deprecated)]
        app.configure_sets(
            self.schedule,
            (
                (
                    MudcrackSystems::Forces,
                    MudcrackSystems::Shrink,
                    MudcrackSystems::Integrate,
                )
                    .chain()
                    .after(MudcrackSystems::Step)
                    .before(MudcrackSystems::Writeback),
                MudcrackSystems::Finish.in_set(MudcrackSystems::Writeback),
            ),
        );
        app.add_systems(self.schedule, simulate.in_set(MudcrackSystems::Step));
    }
}

/// One tick of the simulation, in one system: the three stages in order. A system that only
/// reads or writes surface components and the plugin's resources, so the game's systems that
/// touch neither run beside it; its commands (waking, rebuilding, falling asleep, the
/// [`CracksFormed`] events) take effect at the end of the schedule.
fn simulate(mut stages: ParamSet<(prepare::Prepare, step::Step, writeback::Writeback)>) {
    stages.p0().run();
    stages.p1().run();
    stages.p2().run();
}

/// Registers every reflected type of the plugin, so scenes, inspectors and the remote protocol
/// see them.
fn register_types(app: &mut App) {
    app.register_type::<MudSurface>()
        .register_type::<SurfaceClock>()
        .register_type::<SurfaceControl>()
        .register_type::<SurfaceHealth>()
        .register_type::<SurfaceBreaks>()
        .register_type::<SurfacePoints>()
        .register_type::<SurfaceSprings>()
        .register_type::<Sleeping>()
        .register_type::<SleepSettings>()
        .register_type::<StepBudget>()
        .register_type::<SimulationTotals>()
        .register_type::<BandThreads>()
        .register_type::<SpringBroken>()
        .register_type::<CracksFormed>()
        .register_type::<SurfaceDiverged>()
        .register_type::<SurfaceSettled>()
        .register_type::<SurfaceWoke>()
        .register_type::<crate::model::SimParams>();
}
