//! The system sets of one simulation tick.

use bevy::ecs::schedule::SystemSet;

/// Where a game's systems go around the simulation, configured to run in this order in the
/// plugin's schedule.
///
/// The simulation itself is one system in [`Step`](Self::Step): handing a system to another
/// thread costs a wake-up, so the stages of a tick (requests, the step, the messages) run fused.
/// [`Prepare`](Self::Prepare) and [`Writeback`](Self::Writeback) are for the game's systems:
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_mudcrack::prelude::*;
/// # fn steer() {}
/// # fn react() {}
/// # let mut app = App::new();
/// app.add_systems(FixedUpdate, (
///     steer.in_set(MudSystems::Prepare),   // its requests apply this tick
///     react.in_set(MudSystems::Writeback), // sees this tick's state and messages
/// ));
/// ```
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MudSystems {
    /// Before the tick: pause, single-step and reset requests, parameter changes and edits of
    /// the state arrays made here apply this tick.
    Prepare,
    /// The tick itself: requests are applied, sleepers woken, every surface that steps takes
    /// its whole step (whatever its kernel and scheme, a step that diverged taken back), its
    /// clock advances, and the messages and events of the step are sent (a
    /// [`SpringBroken`](super::SpringBroken) per broken spring, a
    /// [`CracksFormed`](super::CracksFormed) per surface that cracked, and the stop, sleep and
    /// wake messages).
    Step,
    /// After the tick: the new state, clocks and this tick's messages are there to read.
    Writeback,
}
