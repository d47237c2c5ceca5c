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
use super::messages::{ParamsRefused, SurfaceWoke};
use super::pace::DryingPace;
use super::sleep::SleepSettings;
use crate::model::divergence::refuse_unstable_step;
use crate::model::health::{StopReason, check_ends, check_shapes};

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
    Entity,
    Option<&'static mut DryingPace>,
);

/// What [`prepare_surfaces`] reads and writes of each sleeping surface.
type SleeperData = (
    Entity,
    &'static mut MudSurface,
    &'static mut SurfaceWorkspace,
    Ref<'static, SurfaceControl>,
    &'static mut SurfaceHealth,
);

/// A sleeping surface entity with all its state components (the ones without are
/// [`MissingState`]).
type CompleteSleeper = (
    With<Sleeping>,
    With<SurfacePoints>,
    With<SurfaceSprings>,
    With<SurfaceClock>,
    With<SurfaceBreaks>,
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
    sleepers: Query<'w, 's, SleeperData, CompleteSleeper>,
    incomplete: Query<'w, 's, (Entity, &'static MudSurface), MissingState>,
    settings: Res<'w, SleepSettings>,
    budget: Res<'w, StepBudget>,
    tracker: ResMut<'w, BudgetTracker>,
    real_time: Res<'w, Time<Real>>,
    /// The schedule's clock (the fixed clock in `FixedUpdate`), which paces surfaces.
    time: Res<'w, Time>,
    woke: MessageWriter<'w, SurfaceWoke>,
    refused: MessageWriter<'w, ParamsRefused>,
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
            &mut self.sleepers,
            &self.settings,
            (&mut self.woke, &mut self.refused),
            &mut self.commands,
        );
        let tick_seconds = self.time.delta_secs_f64();
        for item in &mut self.surfaces {
            prepare(item, &mut self.refused, tick_seconds);
        }
        self.tracker
            .begin_frame_if_new(self.real_time.last_update());
        if let Some(limit) = self.budget.max_time_per_frame {
            self.tracker.admit(
                limit,
                self.surfaces
                    .iter()
                    .map(|(_, control, .., workspace, _, _, _)| {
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
        for (surface, control, points, springs, _, _, mut workspace, ..) in &mut self.surfaces {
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
/// [`MudSurface::set_params`], or valid ones written in place) or whose controls changed, or all
/// of them when sleep is off. Parameters written in place are validated here, as on an awake
/// surface: refused ones are put back and the surface sleeps on.
fn wake(
    sleepers: &mut Query<SleeperData, CompleteSleeper>,
    settings: &SleepSettings,
    (woke, refused): (
        &mut MessageWriter<SurfaceWoke>,
        &mut MessageWriter<ParamsRefused>,
    ),
    commands: &mut Commands,
) {
    for (entity, mut surface, mut workspace, control, mut health) in sleepers {
        adopt_restored_params(&surface, &mut workspace);
        guard_health(entity, &mut health, &workspace);
        if surface.is_changed() && edited_in_place(&surface, &workspace) {
            accept_edit(entity, &mut surface, &workspace, refused);
        }
        let new_params = workspace.applied_generation != Some(surface.generation);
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

/// A restored surface (from a snapshot) has its parameters applied but not recorded: record
/// them, so that an edit in place is told from them.
fn adopt_restored_params(surface: &MudSurface, workspace: &mut Mut<SurfaceWorkspace>) {
    if workspace.applied_params.is_none()
        && workspace.applied_generation == Some(surface.generation)
    {
        workspace.bypass_change_detection().applied_params = Some(surface.params.clone());
    }
}

/// Puts back the plugin's own health over one inserted or written from outside: a stop is
/// cleared only by a reset or new parameters, and only the plugin stops a surface.
fn guard_health(entity: Entity, health: &mut Mut<SurfaceHealth>, workspace: &SurfaceWorkspace) {
    if !health.is_changed() {
        return;
    }
    if let Some(own) = &workspace.own_health
        && **health != *own
    {
        warn!(
            "mud surface {entity}: its SurfaceHealth was written from outside and is put back \
             (only the plugin stops a surface; reset it or give it new parameters to restart it)"
        );
        *health.bypass_change_detection() = own.clone();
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
/// [`MudSurface::set_params`] would make); refused, the applied ones are put back, with a
/// warning naming the field and a [`ParamsRefused`] message.
fn accept_edit(
    entity: Entity,
    surface: &mut Mut<MudSurface>,
    workspace: &SurfaceWorkspace,
    refused: &mut MessageWriter<ParamsRefused>,
) {
    let surface = surface.bypass_change_detection();
    match surface.params.validate() {
        Ok(()) => surface.generation = surface.generation.wrapping_add(1),
        Err(error) => {
            warn!(
                "mud surface {entity}: edited parameters refused ({error}); keeping the previous \
                 ones"
            );
            if let Some(applied) = &workspace.applied_params {
                surface.params = applied.clone();
            }
            refused.write(ParamsRefused {
                surface: entity,
                error,
            });
        }
    }
}

/// One awake surface's requests and parameter changes; sets whether it steps this tick (its
/// [`DryingPace`], if any, moved on by `tick_seconds`).
fn prepare(
    item: bevy::ecs::query::QueryItem<'_, '_, PrepareData>,
    refused: &mut MessageWriter<ParamsRefused>,
    tick_seconds: f64,
) {
    let (
        mut surface,
        mut control,
        mut points,
        mut springs,
        mut clock,
        mut breaks,
        mut workspace,
        mut health,
        entity,
        pace,
    ) = item;
    if !breaks.springs.is_empty() {
        breaks.springs.clear();
        breaks.midpoints.clear();
    }
    adopt_restored_params(&surface, &mut workspace);
    guard_health(entity, &mut health, &workspace);
    // The plugin's step changes the springs every step: only a write after it (reflection
    // writes the arrays whole, a game's system) counts as one from outside.
    let outside_springs =
        springs.is_changed() && workspace.own_springs_write != Some(springs.last_changed());
    if outside_springs {
        // Written from outside: the fast kernel checks its rest lengths again, and the ends are
        // checked against the lattice below.
        springs.bypass_change_detection().rest_edited = true;
    }
    if surface.is_changed() && edited_in_place(&surface, &workspace) {
        accept_edit(entity, &mut surface, &workspace, refused);
    }
    let reset = control.bypass_change_detection().take_reset();
    let new_params = workspace.applied_generation != Some(surface.generation);
    // Parameters that reach a surface without `MudSurface::new` or `set_params` (inserted
    // through reflection with none valid to keep) are checked here; a surface that never
    // started for want of valid ones starts afresh on its first valid ones.
    let invalid = (reset.is_some() || new_params)
        .then(|| surface.params.validate().err())
        .flatten();
    let never_started = new_params && matches!(health.reason(), Some(StopReason::InvalidParams(_)));
    let mut stop = None;
    let rebuild = if invalid.is_none() && never_started {
        Some(None)
    } else {
        reset.filter(|_| invalid.is_none())
    };
    if let Some(seed) = rebuild {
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
    let shapes = check_shapes(&surface.lattice, &points, &springs).and_then(|()| {
        if outside_springs {
            check_ends(&surface.lattice, &springs)
        } else {
            Ok(())
        }
    });
    if rebuild.is_none()
        && invalid.is_none()
        && new_params
        && workspace.applied_generation.is_some()
        && shapes.is_ok()
    {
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
        // and refuse up front an original step that is certainly unstable (the other schemes check
        // every step).
        workspace.applied_generation = Some(surface.generation);
        workspace.applied_params = Some(surface.params.clone());
        workspace.scheme.clear();
        workspace.energy_bound = None;
        workspace.step_unfinished = false;
        let params = &surface.params;
        if let Some(error) = invalid {
            warn!("mud surface {entity}: parameters refused ({error}); it does not start");
            refused.write(ParamsRefused {
                surface: entity,
                error: error.clone(),
            });
            stop = Some(StopReason::InvalidParams(error));
        } else if stop.is_none() && shapes.is_ok() && !uses_advance(params) {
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
    let control = control.bypass_change_detection();
    let mut stepping = control.begin_tick() && !health.is_stopped();
    if stepping
        && !control.took_single_step()
        && let Some(mut pace) = pace
    {
        let due =
            (pace.bypass_change_detection()).advance(&surface.params, clock.time, tick_seconds);
        // An avalanche under way goes on whatever the pace: its step is already taken.
        stepping = due || workspace.step_unfinished;
    }
    control.stepping = stepping;
}
