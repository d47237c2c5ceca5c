//! The components of a surface entity: its configuration, its struct-of-arrays state and its
//! controls.

use std::sync::Arc;

use bevy::ecs::bundle::Bundle;
use bevy::ecs::component::Component;
use bevy::math::Vec2;
use bevy::transform::components::Transform;

use crate::model::fast::FastGrid;
use crate::model::schemes::SchemeWorkspace;
use crate::model::stability::Divergence;
use crate::model::{Lattice, ParamError, PointArrays, SimParams, SpringArrays, SurfaceError};

/// A drying surface: its lattice and its validated parameters.
///
/// Spawn it through [`MudSurface::bundle`], which builds the state components beside it:
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_mudcrack::prelude::*;
/// # fn spawn(mut commands: Commands) -> Result<(), SurfaceError> {
/// let lattice = Lattice::grid(64, 64).spacing(0.1).build()?;
/// commands.spawn((MudSurface::bundle(lattice, SimParams { seed: 7, ..default() })?,
///                 Transform::from_xyz(0.0, 0.0, 0.0)));
/// # Ok(()) }
/// ```
#[derive(Component, Debug, Clone)]
#[require(Transform)]
pub struct MudSurface {
    pub(crate) lattice: Arc<Lattice>,
    pub(crate) params: SimParams,
}

impl MudSurface {
    /// Validates `params` and builds every component of a surface entity at rest.
    pub fn bundle(
        lattice: impl Into<Arc<Lattice>>,
        params: SimParams,
    ) -> Result<MudSurfaceBundle, SurfaceError> {
        params.validate()?;
        let lattice = lattice.into();
        Ok(MudSurfaceBundle {
            points: SurfacePoints(PointArrays::from_lattice(&lattice, params.mass)),
            springs: SurfaceSprings(SpringArrays::from_lattice(&lattice, &params)),
            surface: MudSurface { lattice, params },
            clock: SurfaceClock::default(),
            control: SurfaceControl::default(),
            breaks: SurfaceBreaks::default(),
            workspace: SurfaceWorkspace::default(),
            health: SurfaceHealth::default(),
        })
    }

    /// The lattice the surface was built on.
    pub fn lattice(&self) -> &Arc<Lattice> {
        &self.lattice
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Replaces the parameters after validating them.
    ///
    /// α, μ, s, Δt and the mass apply from the next step; the k and ε_T ranges and the seed
    /// apply at the next reset ([`SurfaceControl::reset`]), since they are drawn per spring.
    pub fn set_params(&mut self, params: SimParams) -> Result<(), ParamError> {
        params.validate()?;
        self.params = params;
        Ok(())
    }
}

/// Every component of a surface entity; made by [`MudSurface::bundle`].
#[derive(Bundle)]
pub struct MudSurfaceBundle {
    /// Lattice and parameters.
    pub surface: MudSurface,
    /// Point state.
    pub points: SurfacePoints,
    /// Spring state.
    pub springs: SurfaceSprings,
    /// Simulated time.
    pub clock: SurfaceClock,
    /// Pause, single-step and reset.
    pub control: SurfaceControl,
    /// Springs broken in the last step.
    pub breaks: SurfaceBreaks,
    /// Scratch state of the step kernels.
    pub workspace: SurfaceWorkspace,
    /// Running, or stopped on divergence.
    pub health: SurfaceHealth,
}

/// Scratch state the step kernels keep between passes and steps (the fast kernel's tensions and
/// second position buffer, the other schemes' saved state and solver). Made and resized by the
/// plugin; nothing in it is part of the surface's state.
#[derive(Component, Debug, Clone, Default)]
pub struct SurfaceWorkspace {
    pub(crate) fast: Option<FastGrid>,
    pub(crate) scheme: SchemeWorkspace,
    /// Positions before the current plain-kernel step, to restore if it diverges.
    pub(crate) last_good: Vec<Vec2>,
    /// The surface's kinetic energy bound ([`energy_bound`](crate::model::stability::energy_bound)),
    /// which only changes with its parameters; computed at its first full health check.
    pub(crate) energy_bound: Option<f64>,
}

/// Whether a surface is still running or was stopped because its state diverged (or would
/// have: a step certainly unstable is refused before it is taken).
///
/// A stopped surface keeps its last good (finite) state and takes no step until it is reset
/// ([`SurfaceControl::reset`]) or given new parameters ([`MudSurface::set_params`]). The
/// plugin logs the reason as a warning and sends a
/// [`SurfaceDiverged`](super::SurfaceDiverged) message; the game keeps running.
#[derive(Component, Debug, Clone, Default, PartialEq)]
pub struct SurfaceHealth {
    pub(crate) divergence: Option<Divergence>,
}

impl SurfaceHealth {
    /// Why the surface was stopped, if it was.
    pub fn divergence(&self) -> Option<&Divergence> {
        self.divergence.as_ref()
    }

    /// `true` once the surface was stopped.
    pub fn is_stopped(&self) -> bool {
        self.divergence.is_some()
    }
}

/// The point arrays of a surface (positions, velocities, forces, masses, fixed flags).
#[derive(Component, Debug, Clone, Default)]
pub struct SurfacePoints(pub PointArrays);

/// The spring arrays of a surface (ends, rest lengths, stiffness, breaking strain, alive).
#[derive(Component, Debug, Clone, Default)]
pub struct SurfaceSprings(pub SpringArrays);

macro_rules! deref_to {
    ($outer:ty => $inner:ty) => {
        impl std::ops::Deref for $outer {
            type Target = $inner;
            fn deref(&self) -> &$inner {
                &self.0
            }
        }
        impl std::ops::DerefMut for $outer {
            fn deref_mut(&mut self) -> &mut $inner {
                &mut self.0
            }
        }
    };
}
deref_to!(SurfacePoints => PointArrays);
deref_to!(SurfaceSprings => SpringArrays);

/// A surface's own simulated clock.
#[derive(Component, Debug, Clone, Copy, Default, PartialEq)]
pub struct SurfaceClock {
    /// Simulated time in seconds: the sum of Δt over the steps taken.
    pub time: f64,
    /// Steps taken since spawn or the last reset.
    pub steps: u64,
}

/// Marks a surface that has settled and sleeps: its passes skip it entirely (it is not even
/// iterated) and its clock stops, until something wakes it (a parameter change, a reset, a
/// pause or single step, or [`SurfaceControl::wake`]).
///
/// A surface falls asleep when, at one of the plugin's periodic checks, every rest length is
/// within [`SleepSettings::rest_tolerance`](super::SleepSettings::rest_tolerance) of its final length αL0 and the kinetic energy per
/// point is below [`SleepSettings::kinetic_energy_per_point`](super::SleepSettings::kinetic_energy_per_point); see
/// [`SleepSettings`](super::SleepSettings).
#[derive(Component, Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sleeping;

/// What a surface should do on the next ticks: run, pause, single-step or reset.
#[derive(Component, Debug, Clone, Default, PartialEq)]
pub struct SurfaceControl {
    paused: bool,
    pending_steps: u32,
    reset: Option<Option<u64>>,
    wake_requests: u32,
    pub(crate) stepping: bool,
}

impl SurfaceControl {
    /// Stops the surface after the current step.
    pub fn pause(&mut self) {
        self.paused = true;
    }

    /// Lets a paused surface run again.
    pub fn resume(&mut self) {
        self.paused = false;
    }

    /// Pauses a running surface, resumes a paused one.
    pub fn toggle_pause(&mut self) {
        self.paused = !self.paused;
    }

    /// `true` while the surface is paused.
    pub fn is_paused(&self) -> bool {
        self.paused
    }

    /// Runs exactly one step on the next tick, even while paused (calls add up).
    pub fn step_once(&mut self) {
        self.pending_steps = self.pending_steps.saturating_add(1);
    }

    /// Wakes a sleeping surface (after moving its points by hand, say). Any change to this
    /// component or to [`MudSurface`] wakes it too.
    pub fn wake(&mut self) {
        self.wake_requests = self.wake_requests.wrapping_add(1);
    }

    /// Returns the surface to its initial state on the next tick, with the same seed.
    pub fn reset(&mut self) {
        self.reset = Some(None);
    }

    /// Returns the surface to its initial state on the next tick, redrawing the springs from
    /// `seed`.
    pub fn reset_with_seed(&mut self, seed: u64) {
        self.reset = Some(Some(seed));
    }

    /// `true` if the surface took a step in the current tick (between
    /// [`MudcrackSystems::Prepare`](super::MudcrackSystems::Prepare) and the next tick).
    pub fn stepped_this_tick(&self) -> bool {
        self.stepping
    }

    /// Takes the reset request, if any: `Some(None)` for the same seed, `Some(Some(s))` for
    /// seed `s`.
    pub(crate) fn take_reset(&mut self) -> Option<Option<u64>> {
        self.reset.take()
    }

    /// Decides whether the surface steps this tick, consuming a single-step request if paused.
    pub(crate) fn begin_tick(&mut self) -> bool {
        self.stepping = if !self.paused {
            true
        } else if self.pending_steps > 0 {
            self.pending_steps -= 1;
            true
        } else {
            false
        };
        self.stepping
    }
}

/// The springs that broke during the surface's last step and their midpoints (local XY).
///
/// Emptied at the start of every step; the buffers keep their capacity, so steady stepping
/// allocates nothing.
#[derive(Component, Debug, Clone, Default)]
pub struct SurfaceBreaks {
    /// Indices of the springs, in the order they broke.
    pub springs: Vec<u32>,
    /// Midpoint of each spring when it broke.
    pub midpoints: Vec<Vec2>,
}
