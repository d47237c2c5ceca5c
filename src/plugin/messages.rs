//! Messages the simulation sends to the game.

use bevy::ecs::entity::Entity;
use bevy::ecs::message::Message;
use bevy::math::{Vec2, Vec3};

/// A spring broke: play a sound, spawn dust.
///
/// Sent once per broken spring, in the [`MudcrackSystems::Finish`](super::MudcrackSystems::Finish)
/// set of the step in which it broke. Read it with a `MessageReader<SpringBroken>`.
#[derive(Message, Debug, Clone, Copy, PartialEq)]
pub struct SpringBroken {
    /// The surface entity.
    pub surface: Entity,
    /// Index of the spring in the surface's [`SurfaceSprings`](super::SurfaceSprings).
    pub spring: u32,
    /// Midpoint of the spring when it broke, in the surface's local XY plane.
    pub local_position: Vec2,
    /// The same midpoint in world space, through the surface's `GlobalTransform` (which
    /// `TransformPlugin`, part of `DefaultPlugins`, keeps up to date).
    pub position: Vec3,
    /// Simulated time of the surface, in seconds, of the state in which the spring was found
    /// past its limit (the start of the step).
    pub time: f64,
}

/// A surface was stopped because its state diverged, or because its next step was certainly
/// unstable and was refused. Its [`SurfaceHealth`](super::SurfaceHealth) holds the details;
/// the surface keeps its last good state until reset or given new parameters.
#[derive(Message, Debug, Clone, PartialEq)]
pub struct SurfaceDiverged {
    /// The surface entity.
    pub surface: Entity,
    /// The cause and what to change, e.g. "the step is unstable: Δt 0.05 is 6.1× the stable
    /// step 0.00825 for k_max = 1e4, m = 1: use substeps auto or Δt ≤ 0.00743".
    pub reason: String,
}
