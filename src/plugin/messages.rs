//! Messages and events the simulation sends to the game.

use bevy::ecs::entity::Entity;
use bevy::ecs::event::EntityEvent;
use bevy::ecs::message::Message;
use bevy::math::{Vec2, Vec3};
use bevy::reflect::Reflect;

use crate::model::{ParamError, StopReason};

/// A spring broke: play a sound, spawn dust.
///
/// Sent once per broken spring, in the [`MudSystems::Writeback`](super::MudSystems::Writeback)
/// set of the step in which it broke. Read it with a `MessageReader<SpringBroken>`.
#[derive(Message, Reflect, Debug, Clone, Copy, PartialEq)]
#[reflect(Debug, PartialEq)]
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
    /// Simulated time of the surface, in seconds (the sum of its steps' Δt, not wall time), of
    /// the state in which the spring was found past its limit (the start of the step).
    pub time: f64,
}

/// Springs of one surface broke in one step: an entity event, triggered on the surface once
/// per step that broke any, for observers on that entity.
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_mudcrack::prelude::*;
/// fn listen(surface: Entity, mut commands: Commands) {
///     commands.entity(surface).observe(|cracks: On<CracksFormed>| {
///         info!("{} springs broke at t = {} s", cracks.springs.len(), cracks.time);
///     });
/// }
/// ```
#[derive(EntityEvent, Reflect, Debug, Clone, PartialEq)]
#[reflect(Debug, PartialEq)]
pub struct CracksFormed {
    /// The surface entity.
    #[event_target]
    pub surface: Entity,
    /// The springs that broke, in the order they broke.
    pub springs: Vec<u32>,
    /// Midpoint of each of them when it broke, in the surface's local XY plane.
    pub local_positions: Vec<Vec2>,
    /// Simulated time of the surface at the start of the step, in seconds.
    pub time: f64,
}

/// A surface was stopped because its state diverged, or because its next step was certainly
/// unstable and was refused. Its [`SurfaceHealth`](super::SurfaceHealth) holds the details;
/// the surface keeps its last good state until reset or given new parameters.
///
/// Sent for divergence only ([`StopReason::Diverged`]); every stop, whatever its reason, also
/// sends a [`SurfaceStopped`].
#[derive(Message, Reflect, Debug, Clone, PartialEq)]
#[reflect(Debug, PartialEq)]
pub struct SurfaceDiverged {
    /// The surface entity.
    pub surface: Entity,
    /// The cause and what to change, e.g. "the step is unstable: Δt 0.05 is 6.1× the stable
    /// step 0.00825 for k_max = 1e4, m = 1: use substeps auto or Δt ≤ 0.00743".
    pub reason: String,
}

/// A surface dried out and came to rest, and fell asleep (it got
/// [`Sleeping`](super::Sleeping)): it costs nothing until something wakes it.
#[derive(Message, Reflect, Debug, Clone, Copy, PartialEq, Eq)]
#[reflect(Debug, PartialEq)]
pub struct SurfaceSettled {
    /// The surface entity.
    pub surface: Entity,
}

/// A sleeping surface woke (new parameters, a control request, or sleep turned off); it steps
/// again from the next tick.
#[derive(Message, Reflect, Debug, Clone, Copy, PartialEq, Eq)]
#[reflect(Debug, PartialEq)]
pub struct SurfaceWoke {
    /// The surface entity.
    pub surface: Entity,
}

/// A surface was stopped, for whatever reason ([`StopReason`]: divergence, a state that no
/// longer fits its lattice, no memory for its state, invalid parameters with no valid ones to
/// keep). Sent once per stop, in the
/// [`MudSystems::Writeback`](super::MudSystems::Writeback) set of the tick it stopped;
/// the surface takes no step until reset ([`SurfaceControl::reset`](super::SurfaceControl::reset))
/// or given new parameters.
#[derive(Message, Reflect, Debug, Clone, PartialEq)]
#[reflect(Debug, PartialEq)]
pub struct SurfaceStopped {
    /// The surface entity.
    pub surface: Entity,
    /// Why it stopped (as its [`SurfaceHealth`](super::SurfaceHealth) says).
    pub reason: StopReason,
}

/// Parameters written to a surface without [`MudSurface::set_params`](super::MudSurface::set_params)
/// (through reflection: the remote protocol, an inspector, a scene) failed its validation and
/// were refused: the surface keeps its last valid parameters and goes on as it was (a surface
/// inserted with invalid ones and no valid ones to keep is stopped instead, with
/// [`StopReason::InvalidParams`]). A warning naming the field is logged as well.
#[derive(Message, Reflect, Debug, Clone, PartialEq)]
#[reflect(Debug, PartialEq)]
pub struct ParamsRefused {
    /// The surface entity.
    pub surface: Entity,
    /// The first field out of range, its value and what is allowed.
    pub error: ParamError,
}
