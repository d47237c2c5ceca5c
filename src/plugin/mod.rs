//! Bevy glue: the plugin, the surface components, the system sets, the systems and the
//! messages.
//!
//! The model lives in [`crate::model`]; this module only stores it in components of one entity
//! per surface and runs its passes in a fixed-timestep schedule.

mod components;
mod messages;
mod sets;
mod systems;

use bevy::app::{App, First, FixedUpdate, Plugin};
use bevy::ecs::intern::Interned;
use bevy::ecs::resource::Resource;
use bevy::ecs::schedule::{IntoScheduleConfigs, ScheduleLabel};
use bevy::log::warn;
use bevy::tasks::ComputeTaskPool;

use crate::model::fast::SpinningThreads;
use std::time::Duration;

pub use components::{
    IndexOutOfRange, MudSurface, MudSurfaceBundle, Sleeping, SurfaceBreaks, SurfaceClock,
    SurfaceControl, SurfaceHealth, SurfacePoints, SurfaceSprings, SurfaceWorkspace,
};
pub use messages::{SpringBroken, SurfaceDiverged};
pub use sets::MudcrackSystems;
pub use systems::{PARALLEL_SPRINGS, StepBudget, TaskPoolExecutor};

/// When settled surfaces fall asleep (see [`Sleeping`]). A resource; change it at any time.
#[derive(Resource, Debug, Clone, PartialEq)]
pub struct SleepSettings {
    /// `false`: surfaces never sleep.
    pub enabled: bool,
    /// Largest `|L − αL0| / L0` over the springs for a surface to count as dried out.
    pub rest_tolerance: f32,
    /// Largest kinetic energy per point (in model units, ½·m·|v|²) for a surface to count as
    /// at rest.
    pub kinetic_energy_per_point: f64,
    /// Steps between two checks of a surface (the check reads every spring and point once).
    pub check_every: u64,
}

impl Default for SleepSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            rest_tolerance: 1e-5,
            kinetic_energy_per_point: 1e-12,
            check_every: 32,
        }
    }
}

/// Which threads share the rows of a large surface (one of at least [`PARALLEL_SPRINGS`]
/// springs on the fast kernel) between them. Results are bit-identical either way.
#[derive(Debug, Clone, PartialEq)]
pub enum BandThreads {
    /// Bevy's `ComputeTaskPool` (the default). Its idle threads sleep, and waking one takes
    /// tens of microseconds, so this pays for surfaces whose step takes well over that (about
    /// 1000×1000), and costs nothing when the simulation is idle.
    ComputePool,
    /// `threads` threads of the plugin's own ([`SpinningThreads`]): the system's thread and
    /// `threads − 1` helpers that, after each job, spin for `spin` before they sleep. Steps that
    /// follow each other within `spin` (a headless run, several fixed steps in one frame) hand
    /// a band over within a microsecond, which makes even a 200×200 surface faster on two
    /// threads than on one; each helper burns up to `spin` of CPU time after each step. Every
    /// thread takes bands until none are left, so a helper that is late (asleep, or off its
    /// core while another process holds it) leaves its band to the system's thread, and one that
    /// keeps being late is left out (asleep) for a while.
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
}

/// The plugin's spinning threads, when [`MudcrackPlugin::band_threads`] asks for them.
#[derive(Resource, Debug)]
pub struct BandWorkers(pub SpinningThreads);

/// Simulates every [`MudSurface`] in the world, one model step per run of its schedule.
///
/// Works under `MinimalPlugins` (no window, no renderer). By default the systems run in
/// [`FixedUpdate`], so a surface advances one step of its own Δt per tick of Bevy's fixed clock
/// (64 Hz unless changed) whatever the frame rate. The passes run in the public
/// [`MudcrackSystems`] sets, in order, so a game can place its own systems between them.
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
}

impl Plugin for MudcrackPlugin {
    fn build(&self, app: &mut App) {
        if let BandThreads::Spinning { threads, spin } = self.band_threads {
            let threads = match threads {
                0 => ComputeTaskPool::try_get().map_or(1, |pool| pool.thread_num()),
                n => n,
            };
            match SpinningThreads::new(threads, spin) {
                Ok(workers) => {
                    app.insert_resource(BandWorkers(workers));
                }
                Err(e) => warn!("mudcrack: no spinning band threads ({e}); using the compute pool"),
            }
        }
        app.add_message::<SpringBroken>()
            .add_message::<SurfaceDiverged>()
            .init_resource::<SleepSettings>()
            .insert_resource(StepBudget {
                max_time_per_frame: self.max_time_per_frame,
            })
            .init_resource::<systems::BudgetTracker>()
            .add_systems(First, systems::start_frame_budget);
        app.configure_sets(
            self.schedule,
            (
                MudcrackSystems::Prepare,
                MudcrackSystems::Forces,
                MudcrackSystems::Shrink,
                MudcrackSystems::Integrate,
                MudcrackSystems::Finish,
            )
                .chain(),
        );
        app.add_systems(
            self.schedule,
            (
                (
                    systems::repair_surfaces,
                    systems::wake_surfaces,
                    systems::prepare_step,
                )
                    .chain()
                    .in_set(MudcrackSystems::Prepare),
                systems::accumulate_forces.in_set(MudcrackSystems::Forces),
                systems::shrink_rest_lengths.in_set(MudcrackSystems::Shrink),
                systems::integrate.in_set(MudcrackSystems::Integrate),
                (
                    systems::check_health,
                    systems::finish_step,
                    systems::fall_asleep,
                    systems::spend_budget,
                )
                    .chain()
                    .in_set(MudcrackSystems::Finish),
            ),
        );
    }
}
