//! Running the plugin without a window: a deterministic fixed-step [`App`] for tests, tools
//! and servers.
//!
//! ```
//! use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
//! use bevy_mudcrack::prelude::*;
//!
//! let mut app = headless_app(MudPlugin::default());
//! let lattice = Lattice::grid(16, 16).build().unwrap();
//! let surface = app
//!     .world_mut()
//!     .spawn(MudSurface::new(lattice, SimParams::default()).unwrap())
//!     .id();
//! run_fixed_steps(&mut app, 10);
//! assert_eq!(app.world().get::<SurfaceClock>(surface).unwrap().steps, 10);
//! ```

use std::time::Duration;

use bevy::MinimalPlugins;
use bevy::app::{
    App, PluginGroup, PluginsState, TaskPoolOptions, TaskPoolPlugin, TaskPoolThreadAssignmentPolicy,
};
use bevy::ecs::schedule::{Schedules, SingleThreadedExecutor};
use bevy::time::{Real, Time, TimeUpdateStrategy, Virtual};

use crate::plugin::MudPlugin;

/// An [`App`] with `MinimalPlugins` and `plugin`, whose every [`App::update`] runs exactly one
/// tick of the fixed clock (`TimeUpdateStrategy::FixedTimesteps(1)`), from the first update on.
///
/// Bevy's task pools are made as `TaskPoolPlugin` makes them, but without its per-update tick
/// of main-thread tasks (`spawn_local`): a plugin added to this app that spawns such tasks must
/// tick them itself (`bevy::tasks::tick_global_task_pools_on_main_thread`).
///
/// Its schedules run on Bevy's single-threaded executor ([`single_threaded_schedules`]); the
/// simulation still uses every thread of the compute pool inside its systems.
pub fn headless_app(plugin: MudPlugin) -> App {
    headless_app_with_threads(plugin, None)
}

/// Like [`headless_app`], with Bevy's compute pool, which runs the simulation, given exactly
/// `threads` threads (`None`: Bevy's default, one per core less the I/O and async threads).
/// With one thread every surface steps on the calling thread. Results do not depend on it.
pub fn headless_app_with_threads(plugin: MudPlugin, threads: Option<usize>) -> App {
    let task_pool_options = match threads {
        Some(n) => TaskPoolOptions {
            compute: TaskPoolThreadAssignmentPolicy {
                min_threads: n.max(1),
                max_threads: n.max(1),
                ..TaskPoolOptions::default().compute
            },
            ..TaskPoolOptions::default()
        },
        None => TaskPoolOptions::default(),
    };
    // The pools `TaskPoolPlugin` would make, without the system it adds to `Last`, which ticks
    // tasks spawned to run on the main thread (`spawn_local`) on every update: nothing in a
    // headless simulation spawns one, and the tick costs about half of an empty update.
    task_pool_options.create_default_pools();
    let mut app = App::new();
    app.add_plugins((MinimalPlugins.build().disable::<TaskPoolPlugin>(), plugin))
        .insert_resource(TimeUpdateStrategy::FixedTimesteps(1));
    // The real clock's first update only records its start, so seed it now: then the first
    // `update` already advances by one fixed step.
    let start = app.world().resource::<Time<Real>>().startup();
    app.world_mut()
        .resource_mut::<Time<Real>>()
        .update_with_instant(start);
    app.world_mut()
        .resource_mut::<Time<Virtual>>()
        .set_max_delta(Duration::from_secs(3600));
    single_threaded_schedules(&mut app);
    app
}

/// Runs every schedule the app has on Bevy's [`SingleThreadedExecutor`]: its systems one after
/// the other on the calling thread, instead of each one handed to a thread of the compute pool.
///
/// The simulation's systems form one chain, so the multi-threaded executor cannot run them side
/// by side, and each hand-off to another thread and back costs a wake-up; a headless tool has no
/// other systems to run beside them. Surfaces still step in parallel, and large ones split their
/// rows across the compute pool, inside the systems.
///
/// [`headless_app_with_threads`] calls it, and [`run_fixed_steps`] again on its first call, for
/// schedules that plugins added in between.
pub fn single_threaded_schedules(app: &mut App) {
    let mut schedules = app.world_mut().resource_mut::<Schedules>();
    for (_, schedule) in schedules.iter_mut() {
        schedule.set_executor(SingleThreadedExecutor::new());
    }
}

/// Threads of the compute pool the simulation runs on (1 before the pool exists).
pub fn compute_threads() -> usize {
    bevy::tasks::ComputeTaskPool::try_get().map_or(1, |pool| pool.thread_num())
}

/// Runs `n` updates of an app made by [`headless_app`], so exactly `n` fixed ticks.
///
/// Plugins can be added to the app until the first call, which finishes their setup
/// ([`App::finish`], [`App::cleanup`]) as `App::run` would.
pub fn run_fixed_steps(app: &mut App, n: u64) {
    if app.plugins_state() == PluginsState::Ready {
        app.finish();
        app.cleanup();
        single_threaded_schedules(app);
    }
    for _ in 0..n {
        app.update();
    }
}
