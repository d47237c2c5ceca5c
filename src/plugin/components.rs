//! The components of a surface entity: its configuration, its struct-of-arrays state and its
//! controls.

use std::sync::Arc;

use bevy::ecs::change_detection::DetectChangesMut;
use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::lifecycle::HookContext;
use bevy::ecs::reflect::ReflectComponent;
use bevy::ecs::world::DeferredWorld;
use bevy::log::warn;
use bevy::math::Vec2;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;
use bevy::reflect::{ReflectDeserialize, ReflectSerialize};
use bevy::transform::components::Transform;

pub use crate::model::IndexOutOfRange;
use crate::model::divergence::Divergence;
use crate::model::fast::FastGrid;
use crate::model::health::StopReason;
use crate::model::schemes::SchemeWorkspace;
use crate::model::{Lattice, ParamError, PointArrays, SimParams, SpringArrays, SurfaceError};

use super::messages::ParamsRefused;
use super::reflect::HealthForm;
pub use super::reflect::SurfaceLattice;

/// A drying surface: its lattice and its validated parameters.
///
/// Spawn it as one component (with a [`Transform`] where it should lie); its state components
/// ([`SurfacePoints`], [`SurfaceSprings`], [`SurfaceClock`], [`SurfaceControl`],
/// [`SurfaceBreaks`], [`SurfaceHealth`] and the kernels' workspace) are required components, and
/// a hook builds the state from the lattice whenever a `MudSurface` is inserted, so inserting a
/// new one on a live entity starts that entity over on the new lattice:
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_mudcrack::prelude::*;
/// # fn spawn(mut commands: Commands) -> Result<(), SurfaceError> {
/// let lattice = Lattice::grid(64, 64).spacing(0.1).build()?;
/// commands.spawn((MudSurface::new(lattice, SimParams { seed: 7, ..default() })?,
///                 Transform::from_xyz(0.0, 0.0, 0.0)));
/// # Ok(()) }
/// ```
///
/// Through reflection (the remote protocol, a scene, an inspector) it reads and writes as its
/// lattice ([`SurfaceLattice`], validated when read back) and its parameters; parameters written
/// in place are validated at the next tick, awake or asleep, as [`MudSurface::set_params`]
/// validates them, and a surface inserted with invalid ones keeps the entity's last valid ones
/// or, with none, does not start (see [`ParamsRefused`](super::ParamsRefused)).
#[derive(Component, Reflect, Debug, Clone, serde::Serialize, serde::Deserialize)]
#[reflect(Component, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[require(
    Transform,
    SurfacePoints,
    SurfaceSprings,
    SurfaceClock,
    SurfaceControl,
    SurfaceBreaks,
    SurfaceWorkspace,
    SurfaceHealth
)]
#[component(on_insert = rebuild_state)]
pub struct MudSurface {
    /// The lattice, shared with the state.
    pub(crate) lattice: SurfaceLattice,
    /// Edited in place (through reflection, say, as an inspector does), the parameters are
    /// validated at the next tick, awake or asleep: accepted ones apply as
    /// [`MudSurface::set_params`] would, rejected ones are put back (with a warning naming the
    /// field and a [`ParamsRefused`](super::ParamsRefused) message).
    #[serde(default)]
    pub(crate) params: SimParams,
    /// Bumped by every accepted [`MudSurface::set_params`]: the systems compare it with the
    /// one they last applied, so a mutable access that changes nothing (or a rejected change)
    /// neither wakes nor restarts the surface.
    #[reflect(ignore)]
    #[serde(skip)]
    pub(crate) generation: u64,
    /// A saved state for the insert hook to put in place of a fresh one
    /// (`MudSurface::from_snapshot`); taken by the hook.
    #[reflect(ignore)]
    #[serde(skip)]
    pub(crate) restore: Option<Box<dyn PendingRestore>>,
}

/// A saved state a [`MudSurface`] carries into its insert hook (a snapshot's, see
/// `MudSurface::from_snapshot`), which puts it into the entity's state components in place of a
/// fresh state. The plugin only knows this trait, so that it does not depend on the snapshot
/// format.
pub(crate) trait PendingRestore: std::fmt::Debug + Send + Sync {
    /// Puts the state into `entity`'s components (`generation` is the inserted surface's);
    /// `false` when it cannot, and the hook builds a fresh state instead.
    fn restore_into(
        self: Box<Self>,
        world: &mut DeferredWorld,
        entity: Entity,
        generation: u64,
    ) -> bool;

    /// A copy, for a cloned [`MudSurface`].
    fn clone_box(&self) -> Box<dyn PendingRestore>;
}

impl Clone for Box<dyn PendingRestore> {
    fn clone(&self) -> Self {
        self.clone_box()
    }
}

impl MudSurface {
    /// A surface on `lattice` with `params`, after validating them. Spawn it (see the type's
    /// docs); its state is built when it is inserted.
    pub fn new(lattice: impl Into<Arc<Lattice>>, params: SimParams) -> Result<Self, SurfaceError> {
        params.validate()?;
        Ok(Self {
            lattice: SurfaceLattice(lattice.into()),
            params,
            generation: 0,
            restore: None,
        })
    }

    /// The lattice the surface was built on.
    pub fn lattice(&self) -> &Arc<Lattice> {
        &self.lattice.0
    }

    /// The rectangle the surface spans at rest in its entity's local XY plane
    /// ([`Lattice::bounds`]): where to place it, and how big a collider under it should be.
    pub fn bounds(&self) -> bevy::math::Rect {
        self.lattice.bounds()
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Replaces the parameters after validating them; on `Err` nothing changes (the surface is
    /// neither woken nor restarted).
    ///
    /// α, μ, s, Δt and the mass apply from the next step; the k and ε_T ranges and the seed
    /// apply at the next reset ([`SurfaceControl::reset`]), since they are drawn per spring.
    /// Accepted parameters wake a sleeping surface and restart a stopped one.
    pub fn set_params(&mut self, params: SimParams) -> Result<(), ParamError> {
        params.validate()?;
        self.params = params;
        self.generation = self.generation.wrapping_add(1);
        Ok(())
    }
}

/// The state arrays of a surface on `lattice`, at rest; `Err` names what could not be
/// allocated.
pub(crate) fn initial_state(
    lattice: &Lattice,
    params: &SimParams,
) -> Result<(PointArrays, SpringArrays), StopReason> {
    let oom = |e: SurfaceError| StopReason::OutOfMemory(e.to_string());
    Ok((
        PointArrays::try_from_lattice(lattice, params.mass).map_err(oom)?,
        SpringArrays::try_from_lattice(lattice, params).map_err(oom)?,
    ))
}

/// The insert hook of [`MudSurface`]: (re)builds the entity's state from the lattice, at rest,
/// so the state always fits the lattice of the `MudSurface` it sits beside.
fn rebuild_state(mut world: DeferredWorld, context: HookContext) {
    let entity = context.entity;
    let saved = world
        .get_mut::<MudSurface>(entity)
        .and_then(|mut surface| surface.bypass_change_detection().restore.take());
    if let Some(saved) = saved {
        let generation = world.get::<MudSurface>(entity).map_or(0, |s| s.generation);
        if saved.restore_into(&mut world, entity, generation) {
            return;
        }
    }
    let Some(surface) = world.get::<MudSurface>(entity) else {
        return;
    };
    let (lattice, mut params) = (Arc::clone(surface.lattice()), surface.params.clone());
    if let Err(error) = params.validate() {
        // Inserted through reflection (a remote protocol, a scene) with parameters that
        // `MudSurface::new` would have refused: keep the entity's last valid ones, or, with
        // none, build the state from the defaults and let the first tick stop the surface.
        let previous = world
            .get::<SurfaceWorkspace>(entity)
            .and_then(|w| w.applied_params.clone())
            .filter(|p| p.validate().is_ok());
        match previous {
            Some(previous) => {
                warn!(
                    "mud surface {entity}: inserted with parameters refused ({error}); keeping                      its previous ones"
                );
                if let Some(mut surface) = world.get_mut::<MudSurface>(entity) {
                    surface.bypass_change_detection().params = previous.clone();
                }
                params = previous;
                world.write_message(ParamsRefused {
                    surface: entity,
                    error,
                });
            }
            None => params = SimParams::default(),
        }
    }
    let state = initial_state(&lattice, &params);
    let stop = match state {
        Ok((points, springs)) => {
            if let Some(mut p) = world.get_mut::<SurfacePoints>(entity) {
                p.0 = points;
            }
            if let Some(mut s) = world.get_mut::<SurfaceSprings>(entity) {
                *s = SurfaceSprings::new(springs);
            }
            None
        }
        Err(reason) => Some(reason),
    };
    if let Some(mut clock) = world.get_mut::<SurfaceClock>(entity) {
        *clock = SurfaceClock::default();
    }
    if let Some(mut breaks) = world.get_mut::<SurfaceBreaks>(entity) {
        breaks.springs.clear();
        breaks.midpoints.clear();
    }
    if let Some(mut workspace) = world.get_mut::<SurfaceWorkspace>(entity) {
        // No generation applied yet: the first tick checks the parameters against the new
        // state (and refuses a certainly unstable step).
        *workspace = SurfaceWorkspace::default();
    }
    if let Some(mut health) = world.get_mut::<SurfaceHealth>(entity) {
        // The workspace was reset above: the first tick takes this health as the plugin's own.
        *health = SurfaceHealth { stop };
    }
    if let Some(mut control) = world.get_mut::<SurfaceControl>(entity) {
        control.reset = None;
        control.stepping = false;
    }
    world.commands().entity(entity).try_remove::<Sleeping>();
}

unstable_pub! {
    /// Scratch state the step kernels keep between passes and steps (the fast kernel's tensions and
    /// second position buffer, the other schemes' saved state and solver). Made and resized by the
    /// plugin; nothing in it is part of the surface's state.
    #[derive(Component, Debug, Clone, Default)]
    struct SurfaceWorkspace {
        pub(crate) fast: Option<FastGrid>,
        pub(crate) scheme: SchemeWorkspace,
        /// State before the current plain-kernel step, to put back if it diverges.
        pub(crate) last_good: SavedState,
        /// The surface's kinetic energy bound ([`energy_bound`](crate::model::health::energy_bound)),
        /// which only changes with its parameters; computed at its first full health check.
        pub(crate) energy_bound: Option<f64>,
        /// The [`MudSurface`] parameter generation last applied to the state (`None`: never).
        pub(crate) applied_generation: Option<u64>,
        /// The parameters of that generation, to tell an edit in place (through reflection) from
        /// no change, and to put them back when the edit is rejected.
        pub(crate) applied_params: Option<SimParams>,
        /// The health the plugin last gave the surface, to put back one written from outside (an
        /// insert, reflection); `None` after a rebuild or a restore: the next tick takes the
        /// current one as its own.
        pub(crate) own_health: Option<SurfaceHealth>,
        /// When the plugin's own step last wrote the spring arrays, to tell a write from outside
        /// (reflection, a game's system) from the step's (which changes them every step).
        pub(crate) own_springs_write: Option<bevy::ecs::change_detection::Tick>,
        /// `true` while a step is still under way: a quasistatic avalanche that used up its
        /// budget of relaxations goes on at the next tick, and the clock waits for it.
        pub(crate) step_unfinished: bool,
        /// Measured cost of the surface's last step, for the plugin's time budget.
        pub(crate) last_step_cost: std::time::Duration,
    }
}

/// What a plain-kernel step changes in place, saved before it so a diverged step can be taken
/// back whole.
#[derive(Debug, Clone, Default)]
pub(crate) struct SavedState {
    pub positions: Vec<Vec2>,
    pub velocities: Vec<Vec2>,
    pub rest_lengths: Vec<f32>,
}

/// Whether a surface is still running or was stopped, and why: its state diverged (or its next
/// step was certainly unstable and was refused), its state arrays were replaced from outside by
/// ones that do not fit its lattice, or its state could not be allocated.
///
/// A surface stopped on divergence keeps its state as it was before the step that diverged
/// (what exactly is put back is below) and takes no step until it is reset ([`SurfaceControl::reset`]) or given new parameters ([`MudSurface::set_params`]). The
/// plugin logs the reason as a warning and sends a
/// [`SurfaceDiverged`](super::SurfaceDiverged) message; the game keeps running.
///
/// What a diverged step puts back: positions, rest lengths, alive flags and the broken count as
/// they were before the step, and no [`SpringBroken`](super::SpringBroken) message for springs
/// that broke in it. Velocities are put back on the plain kernel and the other schemes; the fast
/// kernel updates them in place and keeps no copy (that would cost about a tenth of its step), so
/// there they are set to zero: the surface stops at rest.
///
/// The plugin's to write: a `SurfaceHealth` inserted or written from outside (through
/// reflection, say) is put back at the next tick, with a warning, so a stopped surface is
/// restarted only by a reset ([`SurfaceControl::reset`]) or new parameters. Through reflection
/// it is one value, in JSON `{"stopped": true, "reason": "…"}`: what a remote client reads. Read
/// back from JSON it is a running surface's health (a stop reason cannot be made from its
/// words), as a snapshot saved stopped loads running.
#[derive(Component, Reflect, Debug, Clone, Default, PartialEq)]
#[reflect(
    opaque,
    Component,
    Default,
    Debug,
    PartialEq,
    Clone,
    Serialize,
    Deserialize
)]
pub struct SurfaceHealth {
    pub(crate) stop: Option<StopReason>,
}

impl serde::Serialize for SurfaceHealth {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        HealthForm {
            stopped: self.is_stopped(),
            reason: self.stop.as_ref().map(ToString::to_string),
        }
        .serialize(serializer)
    }
}

impl<'de> serde::Deserialize<'de> for SurfaceHealth {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        HealthForm::deserialize(deserializer)?;
        Ok(Self::default())
    }
}

impl SurfaceHealth {
    /// Why the surface was stopped, if it diverged.
    pub fn divergence(&self) -> Option<&Divergence> {
        self.stop.as_ref().and_then(StopReason::divergence)
    }

    /// Why the surface was stopped, if it was (divergence, broken state, no memory, invalid
    /// parameters).
    pub fn reason(&self) -> Option<&StopReason> {
        self.stop.as_ref()
    }

    /// `true` once the surface was stopped.
    pub fn is_stopped(&self) -> bool {
        self.stop.is_some()
    }
}

/// The point arrays of a surface (positions, velocities, forces, masses, fixed flags).
///
/// Read them through `Deref` ([`PointArrays`]). Their values can be changed through the slice
/// accessors, which cannot change a length: the plugin builds the arrays to fit the lattice and
/// relies on it. A position or velocity set to NaN or infinity stops the surface at its next
/// health check, like any divergence. Through reflection (and in JSON) the arrays read and
/// write whole; arrays written there that do not fit the lattice stop the surface with a
/// [`StopReason::BrokenState`] naming the array.
#[derive(Component, Reflect, Debug, Clone, Default)]
#[reflect(Component, Default, Debug)]
pub struct SurfacePoints(PointArrays);

impl SurfacePoints {
    /// Positions x, to move points by hand (wake a sleeping surface after it:
    /// [`SurfaceControl::wake`]).
    pub fn positions_mut(&mut self) -> &mut [Vec2] {
        &mut self.0.positions
    }

    /// Velocities v.
    pub fn velocities_mut(&mut self) -> &mut [Vec2] {
        &mut self.0.velocities
    }

    /// Masses m (replaced by the parameters' mass when it changes).
    pub fn masses_mut(&mut self) -> &mut [f32] {
        &mut self.0.masses
    }

    /// Fixed flags: `true` holds a point in place.
    pub fn fixed_mut(&mut self) -> &mut [bool] {
        &mut self.0.fixed
    }

    /// The arrays themselves, for the plugin's passes.
    pub(crate) fn arrays_mut(&mut self) -> &mut PointArrays {
        &mut self.0
    }
}

/// The spring arrays of a surface (ends, rest lengths, stiffness, breaking strain, alive).
///
/// Read them through `Deref` ([`SpringArrays`]). Rest lengths, stiffness and breaking strains
/// can be changed through the slice accessors; a spring is broken with
/// [`SurfaceSprings::kill`], which keeps the broken count right. Ends and lengths cannot be
/// changed: the plugin relies on them fitting the lattice. Through reflection (and in JSON) the
/// arrays read and write whole; arrays written there that do not fit the lattice (lengths, ends,
/// the broken count) stop the surface with a [`StopReason::BrokenState`] naming the array.
#[derive(Component, Reflect, Debug, Clone, Default)]
#[reflect(Component, Default, Debug)]
pub struct SurfaceSprings {
    arrays: SpringArrays,
    /// Set when rest lengths were handed out mutably: the fast kernel then checks whether they
    /// are still all equal.
    #[reflect(ignore)]
    pub(crate) rest_edited: bool,
}

impl SurfaceSprings {
    pub(crate) fn new(arrays: SpringArrays) -> Self {
        Self {
            arrays,
            rest_edited: false,
        }
    }

    /// Rest lengths L, spring by spring.
    pub fn rest_lengths_mut(&mut self) -> &mut [f32] {
        self.rest_edited = true;
        &mut self.arrays.rest_lengths
    }

    /// Stiffness k, spring by spring.
    pub fn stiffness_mut(&mut self) -> &mut [f32] {
        &mut self.arrays.stiffness
    }

    /// Breaking strains ε_T, spring by spring.
    pub fn breaking_strain_mut(&mut self) -> &mut [f32] {
        &mut self.arrays.breaking_strain
    }

    /// Breaks spring `spring` (it is never simulated again, as if it had broken; no
    /// [`SpringBroken`](super::SpringBroken) message is sent). `Ok(true)` if it was alive.
    pub fn kill(&mut self, spring: usize) -> Result<bool, IndexOutOfRange> {
        self.arrays.kill(spring)
    }

    /// The arrays themselves, for the plugin's passes.
    pub(crate) fn arrays_mut(&mut self) -> &mut SpringArrays {
        &mut self.arrays
    }
}

impl std::ops::Deref for SurfacePoints {
    type Target = PointArrays;
    fn deref(&self) -> &PointArrays {
        &self.0
    }
}

impl std::ops::Deref for SurfaceSprings {
    type Target = SpringArrays;
    fn deref(&self) -> &SpringArrays {
        &self.arrays
    }
}

/// A surface's own simulated clock.
#[derive(Component, Reflect, Debug, Clone, Copy, Default, PartialEq)]
#[reflect(Component, Default, Debug, PartialEq)]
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
/// A surface falls asleep when, at one of the plugin's periodic checks, every rest length has
/// dried (within [`SleepSettings::rest_tolerance`](super::SleepSettings::rest_tolerance) of its
/// final length αL0, or where one more step of its scheme no longer changes it) and the kinetic
/// energy per point is below
/// [`SleepSettings::kinetic_energy_per_point`](super::SleepSettings::kinetic_energy_per_point);
/// see [`SleepSettings::is_settled_with`](super::SleepSettings::is_settled_with).
#[derive(Component, Reflect, Debug, Clone, Copy, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct Sleeping;

/// What a surface should do on the next ticks: run, pause, single-step or reset.
#[derive(Component, Reflect, Debug, Clone, Default, PartialEq)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct SurfaceControl {
    paused: bool,
    pub(crate) pending_steps: u32,
    pub(crate) reset: Option<Option<u64>>,
    /// A wet/dry request for the next tick: `Some(Some(heal))` rewet, `Some(None)` dry.
    pub(crate) wetting: Option<Option<f32>>,
    /// Internal (not reflected): counts wake requests, so that a request changes the component.
    #[reflect(ignore)]
    wake_requests: u32,
    /// Internal (not reflected): whether the surface steps this tick.
    #[reflect(ignore)]
    pub(crate) stepping: bool,
    /// Whether this tick's step used up a single-step request (to hand it back if the step
    /// waits for the next tick). Internal (not reflected).
    #[reflect(ignore)]
    took_single_step: bool,
    /// Set by the render plugin on a surface that simulates only while seen, while no camera
    /// or light sees it: it does not step (its clock stops, as if paused).
    #[reflect(ignore)]
    pub(crate) out_of_sight: bool,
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

    /// `true` while the surface is held because nothing sees it (a surface marked to simulate
    /// only while seen, with the render plugin's `SimulateWhileSeen`).
    pub fn is_out_of_sight(&self) -> bool {
        self.out_of_sight
    }

    /// Runs exactly one step on the next tick, even while paused (calls add up).
    pub fn step_once(&mut self) {
        self.pending_steps = self.pending_steps.saturating_add(1);
    }

    /// Wakes a sleeping surface (after moving its points by hand, say). Any change to this
    /// component, and parameters accepted by [`MudSurface::set_params`], wake it too.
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

    /// Rewets the surface on the next tick (a wet/dry cycle, [`Surface::rewet`]): rest lengths
    /// swell back towards L0, dead springs heal to `heal` times their breaking strain (0: the
    /// cracks stay open), and the substrate's tethers are made again. A sleeping surface wakes.
    /// [`SurfaceControl::dry`] starts the next drying. (A request not yet taken is not saved
    /// in snapshots.)
    ///
    /// [`Surface::rewet`]: crate::model::Surface::rewet
    pub fn rewet(&mut self, heal: f32) {
        self.wetting = Some(Some(heal));
    }

    /// Dries the surface again on the next tick, after [`SurfaceControl::rewet`]: rest lengths
    /// shrink towards α·L0 again.
    pub fn dry(&mut self) {
        self.wetting = Some(None);
    }

    /// `true` if the surface took a step in the current tick (between
    /// [`MudSystems::Prepare`](super::MudSystems::Prepare) and the next tick).
    pub fn stepped_this_tick(&self) -> bool {
        self.stepping
    }

    /// Takes the wet/dry request, if any.
    pub(crate) fn take_wetting(&mut self) -> Option<Option<f32>> {
        self.wetting.take()
    }

    /// Takes the reset request, if any: `Some(None)` for the same seed, `Some(Some(s))` for
    /// seed `s`.
    pub(crate) fn take_reset(&mut self) -> Option<Option<u64>> {
        self.reset.take()
    }

    /// Decides whether the surface steps this tick, consuming a single-step request if paused.
    pub(crate) fn begin_tick(&mut self) -> bool {
        self.took_single_step = false;
        self.stepping = if self.out_of_sight {
            false
        } else if !self.paused {
            true
        } else if self.pending_steps > 0 {
            self.pending_steps -= 1;
            self.took_single_step = true;
            true
        } else {
            false
        };
        self.stepping
    }

    /// Whether this tick's step is a single-step request's (made while paused).
    pub(crate) fn took_single_step(&self) -> bool {
        self.took_single_step
    }

    /// Puts off this tick's step to a later tick (the time budget ran out), handing back a
    /// single-step request it used.
    pub(crate) fn wait_for_next_tick(&mut self) {
        if std::mem::take(&mut self.took_single_step) {
            self.pending_steps = self.pending_steps.saturating_add(1);
        }
        self.stepping = false;
    }
}

/// The springs that broke during the surface's last step and their midpoints (local XY).
///
/// Emptied at the start of every step; the buffers keep their capacity, so steady stepping
/// allocates nothing.
#[derive(Component, Reflect, Debug, Clone, Default)]
#[reflect(Component, Default, Debug)]
pub struct SurfaceBreaks {
    /// Indices of the springs, in the order they broke.
    pub springs: Vec<u32>,
    /// Midpoint of each spring when it broke.
    pub midpoints: Vec<Vec2>,
}

#[cfg(test)]
mod tests {
    use super::SurfaceControl;

    #[test]
    fn a_surface_out_of_sight_does_not_step_and_keeps_its_single_steps() {
        let mut control = SurfaceControl::default();
        assert!(control.begin_tick());
        control.out_of_sight = true;
        control.step_once();
        assert!(!control.begin_tick());
        assert!(!control.stepped_this_tick());
        control.out_of_sight = false;
        control.pause();
        // The single step asked for while out of sight is taken once it is seen.
        assert!(control.begin_tick());
        assert!(!control.begin_tick());
    }
}
