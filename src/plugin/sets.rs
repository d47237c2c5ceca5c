//! The system sets of one simulation step.

use bevy::ecs::schedule::SystemSet;

/// The passes of one step, configured to run in this order in the plugin's schedule.
///
/// Order a game system around them with `.before(...)`, `.after(...)` or `.in_set(...)`.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MudcrackSystems {
    /// Applies resets, parameter changes, pause and single-step requests, and decides which
    /// surfaces step this tick.
    Prepare,
    /// Spring forces; springs past their breaking strain die here. Surfaces on the fast kernel
    /// and on the schemes other than the seed scheme take their whole step here (forces,
    /// shrink and integration, fused), so only plain-kernel surfaces have forces in
    /// `SurfacePoints::forces` between this set and [`MudcrackSystems::Integrate`].
    Forces,
    /// Rest lengths of plain-kernel surfaces shrink towards α·L0.
    Shrink,
    /// Free points of plain-kernel surfaces move; forces are cleared.
    Integrate,
    /// Advances each surface's clock and sends a [`SpringBroken`](super::SpringBroken)
    /// message per spring that broke.
    Finish,
}
