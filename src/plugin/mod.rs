//! Bevy glue: the plugin, the surface components, the system sets, the systems and the
//! messages.
//!
//! The model lives in [`crate::model`]; this module only stores it in components of one entity
//! per surface and runs its passes in a fixed-timestep schedule.

mod components;
mod messages;
mod sets;
mod systems;

use bevy::app::{App, FixedUpdate, Plugin};
use bevy::ecs::intern::Interned;
use bevy::ecs::resource::Resource;
use bevy::ecs::schedule::{IntoScheduleConfigs, ScheduleLabel};

pub use components::{
    MudSurface, MudSurfaceBundle, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl,
    SurfaceHealth, SurfacePoints, SurfaceSprings, SurfaceWorkspace,
};
pub use messages::{SpringBroken, SurfaceDiverged};
pub use sets::MudcrackSystems;
pub use systems::{PARALLEL_SPRINGS, TaskPoolExecutor};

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
}

impl Default for MudcrackPlugin {
    fn default() -> Self {
        Self {
            schedule: FixedUpdate.intern(),
        }
    }
}

impl MudcrackPlugin {
    /// The plugin with its systems in `schedule` instead of [`FixedUpdate`].
    pub fn in_schedule(schedule: impl ScheduleLabel) -> Self {
        Self {
            schedule: schedule.intern(),
        }
    }
}

impl Plugin for MudcrackPlugin {
    fn build(&self, app: &mut App) {
        app.add_message::<SpringBroken>()
            .add_message::<SurfaceDiverged>()
            .init_resource::<SleepSettings>();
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
                (systems::wake_surfaces, systems::prepare_step)
                    .chain()
                    .in_set(MudcrackSystems::Prepare),
                systems::accumulate_forces.in_set(MudcrackSystems::Forces),
                systems::shrink_rest_lengths.in_set(MudcrackSystems::Shrink),
                systems::integrate.in_set(MudcrackSystems::Integrate),
                (
                    systems::check_health,
                    systems::finish_step,
                    systems::fall_asleep,
                )
                    .chain()
                    .in_set(MudcrackSystems::Finish),
            ),
        );
    }
}
