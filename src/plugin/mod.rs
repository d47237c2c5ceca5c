//! Bevy glue: the plugin, the surface components, the system sets, the systems and the
//! messages.
//!
//! The model lives in [`crate::model`]; this module only stores it in components of one entity
//! per surface and runs its passes in a fixed-timestep schedule.

mod band_threads;
mod budget;
mod components;
mod diagnostics;
mod kernel;
mod messages;
mod pace;
mod prepare;
mod reflect;
mod sets;
mod sleep;
mod step;
mod totals;
mod writeback;

use std::time::Duration;

use bevy::app::{App, FixedUpdate, Plugin};
use bevy::ecs::intern::Interned;
use bevy::ecs::resource::Resource;
use bevy::ecs::schedule::{IntoScheduleConfigs, ScheduleLabel};
use bevy::ecs::system::{NonSendMarker, ParamSet};

pub use band_threads::BandThreads;
pub(crate) use band_threads::BandWorkers;
pub(crate) use budget::BudgetTracker;
pub use budget::{DEFAULT_AVALANCHE_TIME, StepBudget};
#[cfg(feature = "serialize")]
pub(crate) use components::PendingRestore;
pub use components::{
    IndexOutOfRange, MudSurface, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl,
    SurfaceHealth, SurfaceLattice, SurfacePoints, SurfaceSprings,
};
unstable_pub! {
    use components::SurfaceWorkspace;
}
pub use diagnostics::MudDiagnosticsPlugin;
pub use kernel::PARALLEL_SPRINGS;
unstable_pub! {
    use kernel::TaskPoolExecutor;
}
pub use messages::{
    CracksFormed, ParamsRefused, SpringBroken, SurfaceDiverged, SurfaceSettled, SurfaceStopped,
    SurfaceWoke,
};
pub use pace::{DRIED_SHARE, DryingPace};
pub use sets::MudSystems;
pub use sleep::SleepSettings;
pub use totals::SimulationTotals;

/// The schedule [`MudPlugin`] runs in, for plugins that place systems beside it.
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq)]
pub struct MudSchedule(pub Interned<dyn ScheduleLabel>);

/// Simulates every [`MudSurface`] in the world, one model step per run of its schedule.
///
/// Works under `MinimalPlugins` (no window, no renderer). By default the systems run in
/// [`FixedUpdate`], so a surface advances one step of its own Δt per tick of Bevy's fixed clock
/// (64 Hz unless changed) whatever the frame rate. Each tick runs three systems, one per
/// [`MudSystems`] set (prepare, step, writeback), chained without sync points, so a game
/// can place its own systems between them.
#[derive(Debug, Clone)]
pub struct MudPlugin {
    /// The schedule the simulation runs in (default [`FixedUpdate`]).
    pub schedule: Interned<dyn ScheduleLabel>,
    /// Which threads split large surfaces (default [`BandThreads::ComputePool`]).
    pub band_threads: BandThreads,
    /// Most time the simulation may take per frame (default `None`: no bound); surfaces that
    /// do not fit wait for a later tick, in turn, with unchanged results. The initial value of
    /// the [`StepBudget`] resource.
    pub max_time_per_frame: Option<Duration>,
    /// Most time a quasistatic surface's avalanche takes per tick (default
    /// [`DEFAULT_AVALANCHE_TIME`]; see [`StepBudget::avalanche_time_per_tick`]). The initial
    /// value of that field.
    pub avalanche_time_per_tick: Option<Duration>,
}

/// The old name of [`MudPlugin`] (one prefix, `Mud`, for the crate's types).
#[deprecated(since = "0.5.0", note = "renamed `MudPlugin`; removed in 0.6")]
pub type MudcrackPlugin = MudPlugin;

/// The old name of [`MudSystems`].
#[deprecated(since = "0.5.0", note = "renamed `MudSystems`; removed in 0.6")]
pub type MudcrackSystems = MudSystems;

impl Default for MudPlugin {
    fn default() -> Self {
        Self {
            schedule: FixedUpdate.intern(),
            band_threads: BandThreads::ComputePool,
            max_time_per_frame: None,
            avalanche_time_per_tick: Some(DEFAULT_AVALANCHE_TIME),
        }
    }
}

impl MudPlugin {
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

    /// The plugin with each quasistatic avalanche bounded to `budget` per tick (`None`: by
    /// [`SimParams::relaxation_budget`](crate::model::SimParams::relaxation_budget) alone; see
    /// [`StepBudget::avalanche_time_per_tick`]).
    pub fn with_avalanche_time_per_tick(self, budget: Option<Duration>) -> Self {
        Self {
            avalanche_time_per_tick: budget,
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

impl Plugin for MudPlugin {
    fn build(&self, app: &mut App) {
        let band_threads = band_threads::start(&self.band_threads, app);
        register_types(app);
        app.add_message::<SpringBroken>()
            .add_message::<SurfaceDiverged>()
            .add_message::<SurfaceStopped>()
            .add_message::<ParamsRefused>()
            .add_message::<SurfaceSettled>()
            .add_message::<SurfaceWoke>()
            .insert_resource(band_threads)
            .insert_resource(MudSchedule(self.schedule))
            .init_resource::<SleepSettings>()
            .init_resource::<SimulationTotals>()
            .insert_resource(StepBudget {
                max_time_per_frame: self.max_time_per_frame,
                avalanche_time_per_tick: self.avalanche_time_per_tick,
            })
            .init_resource::<BudgetTracker>();
        app.configure_sets(
            self.schedule,
            (MudSystems::Prepare, MudSystems::Step, MudSystems::Writeback).chain_ignore_deferred(),
        );
        app.add_systems(self.schedule, simulate.in_set(MudSystems::Step));
    }
}

/// One tick of the simulation, in one system: the three stages in order. A system that only
/// reads or writes surface components and the plugin's resources, so the game's systems that
/// touch neither run beside it; its commands (waking, rebuilding, falling asleep, the
/// [`CracksFormed`] events) take effect at the end of the schedule.
///
/// The [`NonSendMarker`] keeps it on the thread that runs the schedule (the main thread): the
/// multi-threaded executor then runs it without waking a worker thread, which on a small surface
/// costs more than the step itself, and the game's systems still run beside it on the workers.
/// Large surfaces split their rows across threads inside the step ([`BandThreads`]).
fn simulate(
    _on_the_schedule_thread: NonSendMarker,
    mut stages: ParamSet<(prepare::Prepare, step::Step, writeback::Writeback)>,
) {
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
        .register_type::<DryingPace>()
        .register_type::<SimulationTotals>()
        .register_type::<BandThreads>()
        .register_type::<SpringBroken>()
        .register_type::<CracksFormed>()
        .register_type::<SurfaceDiverged>()
        .register_type::<SurfaceStopped>()
        .register_type::<ParamsRefused>()
        .register_type::<SurfaceLattice>()
        .register_type::<SurfaceSettled>()
        .register_type::<SurfaceWoke>()
        .register_type::<crate::model::SimParams>();
}
