//! Running totals of the simulation's work, which the diagnostics and a game's own tools read.

use std::time::Duration;

use bevy::ecs::reflect::ReflectResource;
use bevy::ecs::resource::Resource;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;

/// What the simulation did since the app started, over every surface (a resource kept by
/// [`MudPlugin`](super::MudPlugin); [`MudDiagnosticsPlugin`](super::MudDiagnosticsPlugin)
/// turns it into rates).
#[derive(Resource, Reflect, Debug, Clone, Default, PartialEq)]
#[reflect(Resource, Default, Debug, PartialEq)]
pub struct SimulationTotals {
    /// Surface steps completed (one surface taking one step counts one).
    pub steps: u64,
    /// Spring updates: the live springs of each surface, summed over its completed steps.
    pub spring_updates: u64,
    /// Wall-clock time spent in the simulation's stages.
    pub busy: Duration,
}
