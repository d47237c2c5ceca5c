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
