//! The first stage of a tick: requests and parameter changes are applied, and the surfaces that
//! step this tick are chosen.

use bevy::ecs::change_detection::{DetectChanges, DetectChangesMut, Mut, Ref};
use bevy::ecs::entity::Entity;
use bevy::ecs::message::MessageWriter;
use bevy::ecs::query::{Or, With, Without};
use bevy::ecs::system::{Commands, Query, Res, ResMut, SystemParam};
use bevy::log::warn;
use bevy::time::{Real, Time};

use super::budget::{BudgetTracker, StepBudget};
use super::components::{
    MudSurface, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceHealth,
    SurfacePoints, SurfaceSprings, SurfaceWorkspace, initial_state,
};
use super::kernel::{runs_fast, uses_advance};
use super::messages::SurfaceWoke;
use super::sleep::SleepSettings;
use crate::model::divergence::refuse_unstable_step;
use crate::model::health::{StopReason, check_shapes};

/// What [`prepare_surfaces`] reads and writes of each awake surface.
type PrepareData = (
    &'static mut MudSurface,
    &'static mut SurfaceControl,
    &'static mut SurfacePoints,
    &'static mut SurfaceSprings,
    &'static mut SurfaceClock,
    &'static mut SurfaceBreaks,
    &'static mut SurfaceWorkspace,
    &'static mut SurfaceHealth,
);

/// What [`prepare_surfaces`] reads of each sleeping surface.
type SleeperData = (
    Entity,
    Ref<'static, MudSurface>,
    &'static SurfaceWorkspace,
    Ref<'static, SurfaceControl>,
);

/// A surface entity missing one of its state components (removed by the game).
type MissingState = Or<(
    Without<SurfacePoints>,
    Without<SurfaceSprings>,
    Without<SurfaceClock>,
    Without<SurfaceControl>,
    Without<SurfaceBreaks>,
    Without<SurfaceWorkspace>,
    Without<SurfaceHealth>,
)>;

/// What the stage reads and writes.
#[derive(SystemParam)]
pub(crate) struct Prepare<'w, 's> {
    surfaces: Query<'w, 's, PrepareData, Without<Sleeping>>,
    sleepers: Query<'w, 's, SleeperData, With<Sleeping>>,
    incomplete: Query<'w, 's, (Entity, &'static MudSurface), MissingState>,
    settings: Res<'w, SleepSettings>,
    budget: Res<'w, StepBudget>,
    tracker: ResMut<'w, BudgetTracker>,
    real_time: Res<'w, Time<Real>>,
    woke: MessageWriter<'w, SurfaceWoke>,
    commands: Commands<'w, 's>,
}

impl Prepare<'_, '_> {
    /// The whole stage: rebuilds surfaces that lost a state component, wakes sleepers that were
    /// asked to, applies resets and parameter changes, stops surfaces whose arrays no longer fit
    /// their lattice, decides which surfaces step this tick (within the [`StepBudget`]) and
    /// saves what a plain-kernel step overwrites.
    ///
    /// Waking and rebuilding go through commands, applied at the end of the schedule: such a
    /// surface steps from the next tick on.
    pub(crate) fn run(&mut self) {
        repair(&self.incomplete, &mut self.commands);
        wake(
            &self.sleepers,
            &self.settings,
            &mut self.woke,
            &mut self.commands,
        );
        for item in &mut self.surfaces {
            prepare(item);
        }
        self.tracker
            .begin_frame_if_new(self.real_time.last_update());
        if let Some(limit) = self.budget.max_time_per_frame {
            self.tracker.admit(
                limit,
                self.surfaces.iter().map(|(_, control, .., workspace, _)| {
                    control.stepping.then_some(workspace.last_step_cost)
                }),
            );
            let surfaces = self.surfaces.iter_mut();
            for ((_, mut control, ..), waits) in surfaces.zip(self.tracker.waiting()) {
                if waits {
                    control.bypass_change_detection().wait_for_next_tick();
                }
            }
        }
        for (surface, control, points, springs, _, _, mut workspace, _) in &mut self.surfaces {
            if control.stepping && !uses_advance(&surface.params) && !runs_fast(&surface) {
                // The plain kernel overwrites its state in place: keep what it changes.
                let saved = &mut workspace.bypass_change_detection().last_good;
                saved.positions.clone_from(&points.positions);
                saved.velocities.clone_from(&points.velocities);
                saved.rest_lengths.clone_from(&springs.rest_lengths);
            }
        }
        self.tracker.start();
    }
}

/// Rebuilds surfaces one of whose state components was removed: inserting their
/// [`MudSurface`] again adds the missing required components and its hook rebuilds the state,
/// at rest. (Without it the stages would silently skip such a surface.)
fn repair(incomplete: &Query<(Entity, &MudSurface), MissingState>, commands: &mut Commands) {
    for (entity, surface) in incomplete {
        warn!("mud surface {entity} lost a state component: rebuilding its state");
        commands.entity(entity).try_insert(surface.clone());
    }
}

/// Wakes sleeping surfaces whose parameters changed (an accepted
/// [`MudSurface::set_params`]) or whose controls changed, or all of them when sleep is off.
fn wake(
    sleepers: &Query<SleeperData, With<Sleeping>>,
    settings: &SleepSettings,
    woke: &mut MessageWriter<SurfaceWoke>,
    commands: &mut Commands,
) {
    for (entity, surface, workspace, control) in sleepers {
        let new_params = workspace.applied_generation != Some(surface.generation)
            || (surface.is_changed() && edited_in_place(&surface, workspace));
        // A surface spawned asleep (loaded from a snapshot) stays asleep: its new control
        // component counts as changed, but nothing asked it to wake.
        let woken = control.is_changed() && !control.is_added();
        if !settings.enabled || new_params || woken {
            // The entity may have been despawned by a command queued before this one.
            commands.entity(entity).try_remove::<Sleeping>();
            woke.write(SurfaceWoke { surface: entity });
        }
    }
}

/// `true` when the parameters were changed in place (through reflection) since they were last
/// applied, rather than through [`MudSurface::set_params`].
fn edited_in_place(surface: &MudSurface, workspace: &SurfaceWorkspace) -> bool {
    workspace.applied_generation == Some(surface.generation)
        && workspace
            .applied_params
            .as_ref()
            .is_some_and(|applied| *applied != surface.params)
}

/// Validates parameters edited in place: accepted, they count as a new generation (as
/// [`MudSurface::set_params`] would make); rejected, the applied ones are put back.
fn accept_edit(surface: &mut Mut<MudSurface>, workspace: &SurfaceWorkspace) {
    let surface = surface.bypass_change_detection();
    match surface.params.validate() {
        Ok(()) => surface.generation = surface.generation.wrapping_add(1),
        Err(e) => {
            warn!("mud surface: edited parameters refused ({e}); keeping the previous ones");
            if let Some(applied) = &workspace.applied_params {
                surface.params = applied.clone();
            }
        }
    }
}

/// One awake surface's requests and parameter changes; sets whether it steps this tick.
fn prepare(item: bevy::ecs::query::QueryItem<'_, '_, PrepareData>) {
    let (
        mut surface,
        mut control,
        mut points,
        mut springs,
        mut clock,
        mut breaks,
        mut workspace,
        mut health,
    ) = item;
    if !breaks.springs.is_empty() {
        breaks.springs.clear();
        breaks.midpoints.clear();
    }
    if surface.is_changed() && edited_in_place(&surface, &workspace) {
        accept_edit(&mut surface, &workspace);
    }
    let reset = control.bypass_change_detection().take_reset();
    let new_params = workspace.applied_generation != Some(surface.generation);
    let mut stop = None;
    if let Some(seed) = reset {
        if let Some(seed) = seed {
            surface.params.seed = seed;
        }
        match initial_state(&surface.lattice, &surface.params) {
            Ok((p, s)) => {
                *points.arrays_mut() = p;
                *springs = SurfaceSprings::new(s);
            }
            Err(reason) => stop = Some(reason),
        }
        *clock = SurfaceClock::default();
    }
    let shapes = check_shapes(&surface.lattice, &points, &springs);
    if reset.is_none() && new_params && workspace.applied_generation.is_some() && shapes.is_ok() {
        // α and the mass live in per-spring and per-point arrays: refresh them.
        let (alpha, mass) = (surface.params.alpha, surface.params.mass);
        springs.arrays_mut().dry(alpha);
        if points.masses.first() != Some(&mass) {
            points.arrays_mut().masses.fill(mass);
        }
    }
    let wetting = control.bypass_change_detection().take_wetting();
    if let Some(wet) = wetting.filter(|_| shapes.is_ok()) {
        match wet {
            Some(heal) => {
                springs.arrays_mut().rewet(&points.positions, heal);
                // The wet layer sticks to the ground anew where it is.
                points.arrays_mut().untether();
            }
            None => springs.arrays_mut().dry(surface.params.alpha),
        }
        workspace.scheme.clear();
        workspace.energy_bound = None;
        if let Some(fast) = &mut workspace.fast {
            fast.forget_uniform_rest();
        }
    }
    if reset.is_some() || new_params {
        // New state or parameters: forget cached figures and any step under way, run again,
        // and refuse up front a seed step that is certainly unstable (the other schemes check
        // every step).
        workspace.applied_generation = Some(surface.generation);
        workspace.applied_params = Some(surface.params.clone());
        workspace.scheme.clear();
        workspace.energy_bound = None;
        workspace.step_unfinished = false;
        let params = &surface.params;
        if stop.is_none() && shapes.is_ok() && !uses_advance(params) {
            stop = refuse_unstable_step(&points, &springs, params).map(StopReason::from);
        }
        health.set_if_neq(SurfaceHealth { stop });
    }
    if let Err(e) = shapes {
        health.set_if_neq(SurfaceHealth {
            stop: Some(StopReason::BrokenState(e)),
        });
    }
    if springs.rest_edited {
        let springs = springs.bypass_change_detection();
        springs.rest_edited = false;
        if let Some(fast) = &mut workspace.bypass_change_detection().fast {
            fast.forget_uniform_rest();
        }
    }
    let stepping = control.bypass_change_detection().begin_tick() && !health.is_stopped();
    control.bypass_change_detection().stepping = stepping;
}
