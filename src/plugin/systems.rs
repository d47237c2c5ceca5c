//! The systems that run the model's passes over every surface.
//!
//! Surfaces are independent, so each pass iterates them in parallel; within one surface a pass
//! runs in its fixed order, so results do not depend on the number of threads.

use bevy::ecs::change_detection::{DetectChanges, DetectChangesMut};
use bevy::ecs::change_detection::{Mut, Ref};
use bevy::ecs::component::{Component, Mutable};
use bevy::ecs::entity::Entity;
use bevy::ecs::message::MessageWriter;
use bevy::ecs::name::Name;
use bevy::ecs::query::{Or, With, Without};
use bevy::ecs::system::{Commands, Query, Res};
use bevy::log::warn;
use bevy::math::{Vec2, Vec3};
use bevy::transform::components::GlobalTransform;

use bevy::ecs::query::QueryItem;
use bevy::tasks::{ComputeTaskPool, TaskPool};

use bevy::ecs::resource::Resource;
use bevy::ecs::system::ResMut;
use bevy::platform::time::Instant;
use std::time::Duration;

use super::components::{
    MudSurface, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceHealth,
    SurfacePoints, SurfaceSprings, SurfaceWorkspace, initial_state,
};
use super::messages::{SpringBroken, SurfaceDiverged};
use super::{BandWorkers, SleepSettings};
use crate::model::fast::{BandExecutor, BandJob, FastGrid, Sequential, SpinningThreads};
use crate::model::health::{StopReason, check_shapes};
use crate::model::schemes::advance;
use crate::model::stability::{
    Divergence, DivergenceCause, check_measured_state, check_state_with_bound, energy_bound,
    refuse_unstable_step,
};
use crate::model::surface::{fast_applies, fast_grid};
use crate::model::{PointArrays, Scheme, SimParams, SpringArrays, Substeps, step};

/// What [`prepare_step`] reads and writes of each surface.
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

/// Applies resets and parameter changes, stops surfaces whose arrays no longer fit their
/// lattice, decides which surfaces step this tick (within the [`StepBudget`]) and saves what a
/// plain-kernel step overwrites.
pub(crate) fn prepare_step(
    mut surfaces: Query<PrepareData, Without<Sleeping>>,
    budget: Res<StepBudget>,
    mut tracker: ResMut<BudgetTracker>,
) {
    for (
        mut surface,
        mut control,
        mut points,
        mut springs,
        mut clock,
        mut breaks,
        mut workspace,
        mut health,
    ) in &mut surfaces
    {
        if !breaks.springs.is_empty() {
            breaks.springs.clear();
            breaks.midpoints.clear();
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
        if reset.is_none() && new_params && workspace.applied_generation.is_some() && shapes.is_ok()
        {
            // α and the mass live in per-spring and per-point arrays: refresh them.
            let (alpha, mass) = (surface.params.alpha, surface.params.mass);
            let springs = springs.arrays_mut();
            for (target, &l0) in springs
                .target_lengths
                .iter_mut()
                .zip(&springs.initial_lengths)
            {
                *target = alpha * l0;
            }
            if points.masses.first() != Some(&mass) {
                points.arrays_mut().masses.fill(mass);
            }
        }
        if reset.is_some() || new_params {
            // New state or parameters: forget cached figures and any step under way, run
            // again, and refuse up front a seed step that is certainly unstable (the other
            // schemes check every step).
            workspace.applied_generation = Some(surface.generation);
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
    apply_budget(&mut surfaces, &budget, &mut tracker);
    for (surface, control, points, springs, _, _, mut workspace, _) in &mut surfaces {
        if control.stepping && !uses_advance(&surface.params) && !runs_fast(&surface) {
            // The plain kernel overwrites its state in place: keep what it changes.
            let saved = &mut workspace.bypass_change_detection().last_good;
            saved.positions.clone_from(&points.positions);
            saved.velocities.clone_from(&points.velocities);
            saved.rest_lengths.clone_from(&springs.rest_lengths);
        }
    }
    tracker.started = Some(Instant::now());
}

/// Most time the simulation may take per frame, over every surface and every run of the
/// plugin's schedule in that frame (a resource, initialised from
/// [`MudcrackPlugin::max_time_per_frame`](super::MudcrackPlugin::max_time_per_frame); change it
/// at any time).
///
/// Each surface's step is whole and its result does not depend on when it is taken: a surface
/// that does not fit in what is left of the budget keeps its step for a later tick, and the
/// next tick starts with the first surface that waited, so every surface gets its turn. Each
/// frame's first run steps at least one surface, so the simulation always moves on.
#[derive(Resource, Debug, Clone, Default, PartialEq)]
pub struct StepBudget {
    /// `None` (the default): no bound; every surface steps every tick.
    pub max_time_per_frame: Option<Duration>,
}

/// What the budget has spent this frame, where the round robin stands, and per-surface cost
/// estimates of this tick (reused, so steady stepping allocates nothing).
#[derive(Resource, Debug, Default)]
pub(crate) struct BudgetTracker {
    used: Duration,
    started: Option<Instant>,
    cursor: usize,
    costs: Vec<Option<Duration>>,
}

/// Starts a new frame's budget (in `First`).
pub(crate) fn start_frame_budget(mut tracker: ResMut<BudgetTracker>) {
    tracker.used = Duration::ZERO;
}

/// Adds the time from the end of [`prepare_step`] to now to the frame's budget (the last
/// system of [`MudcrackSystems::Finish`](super::MudcrackSystems::Finish)).
pub(crate) fn spend_budget(mut tracker: ResMut<BudgetTracker>) {
    if let Some(started) = tracker.started.take() {
        tracker.used += started.elapsed();
    }
}

/// Keeps the stepping surfaces whose estimated costs fit in what is left of the frame's budget,
/// in round-robin order from the first that waited last time; the others wait (a single step
/// they were granted while paused is handed back).
fn apply_budget(
    surfaces: &mut Query<PrepareData, Without<Sleeping>>,
    budget: &StepBudget,
    tracker: &mut BudgetTracker,
) {
    let Some(limit) = budget.max_time_per_frame else {
        return;
    };
    let left = limit.saturating_sub(tracker.used);
    let first_of_frame = tracker.used.is_zero();
    let mut costs = std::mem::take(&mut tracker.costs);
    costs.clear();
    costs.extend(
        surfaces
            .iter()
            .map(|(_, control, _, _, _, _, workspace, _)| {
                control.stepping.then_some(workspace.last_step_cost)
            }),
    );
    let count = costs.len();
    let start = if count == 0 {
        0
    } else {
        tracker.cursor % count
    };
    let (mut spent, mut admitted, mut first_waiting) = (Duration::ZERO, 0usize, None);
    for k in 0..count {
        let i = (start + k) % count;
        let Some(cost) = costs[i] else { continue };
        let fits = spent + cost <= left || (admitted == 0 && first_of_frame);
        if fits && first_waiting.is_none() {
            spent += cost;
            admitted += 1;
            // Admitted: nothing to do to it below.
            costs[i] = None;
        } else {
            first_waiting.get_or_insert(i);
        }
    }
    // What is left in `costs` are the surfaces that wait.
    for ((_, mut control, ..), waits) in surfaces.iter_mut().zip(&costs) {
        if waits.is_some() {
            control.bypass_change_detection().wait_for_next_tick();
        }
    }
    tracker.cursor = first_waiting.unwrap_or(start);
    tracker.costs = costs;
}

/// `true` when the surface's step goes through [`advance`] (every scheme and substep setting
/// but the seed scheme with one substep, which runs the three passes).
fn uses_advance(params: &SimParams) -> bool {
    params.scheme != Scheme::Seed || params.substeps != Substeps::Fixed(1)
}

/// `true` when the surface's seed step runs the fast kernel (asked for, and on a grid).
fn runs_fast(surface: &MudSurface) -> bool {
    fast_applies(&surface.params) && surface.lattice.grid_layout().is_some()
}

/// The fast kernel's workspace of a surface that runs it (its state is that kernel's).
fn fast_workspace<'a>(
    workspace: &'a SurfaceWorkspace,
    surface: &MudSurface,
) -> Option<&'a FastGrid> {
    workspace.fast.as_ref().filter(|_| runs_fast(surface))
}

/// Surfaces with at least this many springs have their rows split across the band threads
/// ([`BandThreads`](super::BandThreads)); smaller ones run whole, many at a time.
pub const PARALLEL_SPRINGS: usize = 32_768;

/// Runs fast-kernel bands on a Bevy [`TaskPool`], one task per band: the first on the calling
/// thread, which needs no wake-up, the others on the pool's threads (the calling thread helps
/// with them once its own is done).
#[derive(Clone, Copy)]
pub struct TaskPoolExecutor<'a>(pub &'a TaskPool);

impl BandExecutor for TaskPoolExecutor<'_> {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        self.0.scope(|scope| {
            let mut jobs = jobs;
            let own = jobs.next();
            for job in jobs {
                scope.spawn(async move { job.run() });
            }
            if let Some(job) = own {
                scope.spawn_on_scope(async move { job.run() });
            }
        });
    }
}

/// Where a surface's fast-kernel bands run: inline, across Bevy's compute pool, or on the
/// plugin's spinning threads.
#[derive(Clone, Copy)]
enum Executor<'a> {
    Inline,
    Pool(&'static ComputeTaskPool),
    Spinning(&'a SpinningThreads),
}

impl Executor<'_> {
    /// Bands to split a surface's rows into.
    fn bands(&self) -> usize {
        match self {
            Self::Inline => 1,
            Self::Pool(pool) => pool.thread_num(),
            Self::Spinning(threads) => threads.threads(),
        }
    }
}

impl BandExecutor for Executor<'_> {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        match self {
            Self::Inline => Sequential.run_all(jobs),
            Self::Pool(pool) => TaskPoolExecutor(pool).run_all(jobs),
            Self::Spinning(threads) => threads.run_all(jobs),
        }
    }
}

/// What the force pass reads and writes of each surface.
type PassData = (
    &'static MudSurface,
    &'static SurfaceControl,
    &'static mut SurfacePoints,
    &'static mut SurfaceSprings,
    &'static mut SurfaceBreaks,
    &'static mut SurfaceWorkspace,
    &'static mut SurfaceHealth,
);

/// One stepping surface, as a pass sees it.
struct Pass<'a> {
    surface: &'a MudSurface,
    points: &'a mut PointArrays,
    springs: &'a mut SpringArrays,
    breaks: &'a mut SurfaceBreaks,
    workspace: &'a mut SurfaceWorkspace,
    /// Only written when the surface stops, so its change ticks mark that moment.
    health: Mut<'a, SurfaceHealth>,
}

/// Runs `pass` on every stepping surface: small ones in parallel with each other, each on one
/// thread; large ones one after the other, each with its rows split across the band threads
/// (the spinning ones when the plugin has them, else the compute pool).
/// Either way the result is the same, bit for bit.
///
/// A surface whose arrays no longer fit its lattice (a game system replaced them after
/// [`prepare_step`]) is stopped here instead of stepped.
fn for_each_stepping(
    surfaces: &mut Query<PassData, Without<Sleeping>>,
    spinning: Option<&SpinningThreads>,
    pass: impl Fn(Pass<'_>, &Executor) + Sync,
) {
    let parallel = match spinning.filter(|threads| threads.threads() > 1) {
        Some(threads) => Some(Executor::Spinning(threads)),
        None => ComputeTaskPool::try_get()
            .filter(|pool| pool.thread_num() > 1)
            .map(Executor::Pool),
    };
    let large = |springs: &SpringArrays| parallel.is_some() && springs.len() >= PARALLEL_SPRINGS;
    let run = |item: QueryItem<'_, '_, PassData>, executor: &Executor| {
        let (surface, _, mut points, mut springs, mut breaks, mut workspace, mut health) = item;
        if let Err(e) = check_shapes(&surface.lattice, &points, &springs) {
            health.stop = Some(StopReason::BrokenState(e));
            return;
        }
        let started = Instant::now();
        let pass_item = Pass {
            surface,
            points: points.arrays_mut(),
            springs: springs.arrays_mut(),
            breaks: &mut breaks,
            workspace: &mut workspace,
            health,
        };
        pass(pass_item, executor);
        workspace.last_step_cost = started.elapsed();
    };
    let stepping = |item: &QueryItem<'_, '_, PassData>| item.1.stepping && !item.6.is_stopped();
    let small = |item: &QueryItem<'_, '_, PassData>| stepping(item) && !large(&item.3);
    // Handing work to the compute pool wakes its threads, which costs more than a step of one
    // small surface: only do it for several.
    if surfaces
        .iter_mut()
        .filter(|item| small(item))
        .nth(1)
        .is_some()
    {
        surfaces.par_iter_mut().for_each(|item| {
            if small(&item) {
                run(item, &Executor::Inline);
            }
        });
    } else {
        for item in surfaces.iter_mut() {
            if small(&item) {
                run(item, &Executor::Inline);
            }
        }
    }
    if let Some(executor) = parallel {
        for item in surfaces.iter_mut() {
            if stepping(&item) && large(&item.3) {
                run(item, &executor);
            }
        }
    }
}

/// Pass 1 on every stepping surface: forces, and springs past their limit break. A surface on
/// the fast kernel takes its whole fused step here (forces, shrink and integration), as do the
/// other schemes.
pub(crate) fn accumulate_forces(
    mut surfaces: Query<PassData, Without<Sleeping>>,
    band_threads: Option<Res<BandWorkers>>,
) {
    let spinning = band_threads.as_deref().map(|workers| &workers.0);
    for_each_stepping(&mut surfaces, spinning, |pass, executor| {
        let Pass {
            surface,
            points,
            springs,
            breaks,
            workspace,
            mut health,
        } = pass;
        let broken = &mut breaks.springs;
        workspace.step_unfinished = false;
        if uses_advance(&surface.params) {
            // Any other scheme or substep setting: the whole checked step, here.
            let params = &surface.params;
            match advance(points, springs, params, &mut workspace.scheme, broken) {
                Ok(info) => workspace.step_unfinished = !info.complete,
                Err(divergence) => health.stop = Some(divergence.into()),
            }
        } else {
            let fast = fast_grid(
                &mut workspace.fast,
                &surface.lattice,
                &surface.params,
                executor.bands(),
            );
            match fast {
                // The whole fused step; the Shrink and Integrate passes skip this surface.
                Some(fast) => fast.step(points, springs, &surface.params, broken, executor),
                None => step::accumulate_forces(points, springs, broken),
            }
        }
        breaks.midpoints.extend(breaks.springs.iter().map(|&i| {
            let [a, b] = springs.ends[i as usize];
            (points.positions[a as usize] + points.positions[b as usize]) * 0.5
        }));
    });
}

/// What the plain kernel's shrink and integrate passes read of each surface.
type PlainData<C> = (
    &'static MudSurface,
    &'static SurfaceControl,
    &'static SurfaceHealth,
    &'static mut C,
);

/// Runs `pass` on the `C` of every stepping surface that runs the plain kernel's passes: in
/// parallel when there are several (waking the compute pool costs more than one small pass).
fn for_each_plain<C: Component<Mutability = Mutable>>(
    surfaces: &mut Query<PlainData<C>, Without<Sleeping>>,
    pass: impl Fn(&SimParams, &mut C) + Send + Sync,
) {
    let plain = |surface: &MudSurface, control: &SurfaceControl, health: &SurfaceHealth| {
        control.stepping
            && !health.is_stopped()
            && !runs_fast(surface)
            && !uses_advance(&surface.params)
    };
    let count = surfaces
        .iter()
        .filter(|(s, c, h, _)| plain(s, c, h))
        .take(2)
        .count();
    let run = |(surface, control, health, mut state): QueryItem<'_, '_, PlainData<C>>| {
        if plain(surface, control, health) {
            pass(&surface.params, &mut state);
        }
    };
    match count {
        0 => {}
        1 => surfaces.iter_mut().for_each(run),
        _ => surfaces.par_iter_mut().for_each(run),
    }
}

/// Pass 2 on every stepping surface that runs the plain kernel: rest lengths shrink.
pub(crate) fn shrink_rest_lengths(
    mut surfaces: Query<PlainData<SurfaceSprings>, Without<Sleeping>>,
) {
    for_each_plain(&mut surfaces, |params, springs| {
        step::shrink_rest_lengths(springs.arrays_mut(), params);
    });
}

/// Pass 3 on every stepping surface that runs the plain kernel: free points move, forces are
/// cleared.
pub(crate) fn integrate(mut surfaces: Query<PlainData<SurfacePoints>, Without<Sleeping>>) {
    for_each_plain(&mut surfaces, |params, points| {
        step::integrate(points.arrays_mut(), params)
    });
}

/// What [`finish_step`] reads and writes of each surface.
type FinishData = (
    Entity,
    &'static MudSurface,
    &'static SurfaceControl,
    &'static SurfaceBreaks,
    &'static SurfaceWorkspace,
    &'static SurfaceHealth,
    &'static mut SurfaceClock,
    Option<&'static GlobalTransform>,
);

/// Reports the broken springs of the surfaces that stepped, and advances the clocks of those
/// whose step is complete.
pub(crate) fn finish_step(
    mut surfaces: Query<FinishData, Without<Sleeping>>,
    mut broken: MessageWriter<SpringBroken>,
) {
    for (entity, surface, control, breaks, workspace, health, mut clock, transform) in &mut surfaces
    {
        if !control.stepping || health.is_stopped() {
            continue;
        }
        let time = clock.time;
        let to_world = transform.copied().unwrap_or_default();
        broken.write_batch(breaks.springs.iter().zip(&breaks.midpoints).map(
            |(&spring, &local_position)| SpringBroken {
                surface: entity,
                spring,
                local_position,
                position: to_world.transform_point(Vec3::new(
                    local_position.x,
                    local_position.y,
                    0.0,
                )),
                time,
            },
        ));
        if !workspace.step_unfinished {
            clock.steps += 1;
            clock.time += surface.params.dt as f64;
        }
    }
}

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

/// Rebuilds surfaces one of whose state components was removed: inserting their
/// [`MudSurface`] again adds the missing required components and its hook rebuilds the state,
/// at rest. (Without it the passes would silently skip such a surface.)
pub(crate) fn repair_surfaces(
    broken: Query<(Entity, &MudSurface), MissingState>,
    mut commands: Commands,
) {
    for (entity, surface) in &broken {
        warn!("mud surface {entity} lost a state component: rebuilding its state");
        commands.entity(entity).try_insert(surface.clone());
    }
}

/// What [`wake_surfaces`] reads of each sleeping surface.
type SleeperData = (
    Entity,
    &'static MudSurface,
    &'static SurfaceWorkspace,
    Ref<'static, SurfaceControl>,
);

/// Wakes sleeping surfaces whose parameters changed (an accepted
/// [`MudSurface::set_params`]) or whose controls changed.
pub(crate) fn wake_surfaces(
    sleepers: Query<SleeperData, With<Sleeping>>,
    settings: Res<SleepSettings>,
    mut commands: Commands,
) {
    for (entity, surface, workspace, control) in &sleepers {
        let new_params = workspace.applied_generation != Some(surface.generation);
        // A surface spawned asleep (loaded from a snapshot) stays asleep: its new control
        // component counts as changed, but nothing asked it to wake.
        let woken = control.is_changed() && !control.is_added();
        if !settings.enabled || new_params || woken {
            // The entity may have been despawned by a command queued before this one.
            commands.entity(entity).try_remove::<Sleeping>();
        }
    }
}

/// What [`fall_asleep`] reads of each surface.
type AsleepData = (
    Entity,
    &'static SurfaceControl,
    &'static SurfaceHealth,
    &'static SurfaceWorkspace,
    &'static SurfaceClock,
    &'static SurfacePoints,
    &'static SurfaceSprings,
);

/// Puts surfaces to sleep that have dried out and come to rest, checking each one every
/// [`SleepSettings::check_every`] steps.
pub(crate) fn fall_asleep(
    surfaces: Query<AsleepData, Without<Sleeping>>,
    settings: Res<SleepSettings>,
    mut commands: Commands,
) {
    if !settings.enabled {
        return;
    }
    let every = settings.check_every.max(1);
    for (entity, control, health, workspace, clock, points, springs) in &surfaces {
        if control.stepping
            && !health.is_stopped()
            && !workspace.step_unfinished
            && clock.steps % every == 0
            && is_settled(points, springs, &settings)
        {
            // The entity may be despawned by a command queued before this one: never panic.
            commands.entity(entity).try_insert(Sleeping);
        }
    }
}

/// `true` when every rest length is within tolerance of its target and the points are at rest.
fn is_settled(points: &PointArrays, springs: &SpringArrays, settings: &SleepSettings) -> bool {
    // The rest lengths first: while drying, the first spring already fails.
    let n = points.len().max(1) as f64;
    springs
        .rest_lengths
        .iter()
        .zip(&springs.target_lengths)
        .zip(&springs.initial_lengths)
        .all(|((&l, &t), &l0)| (l - t).abs() <= settings.rest_tolerance * l0)
        && points.kinetic_energy() <= settings.kinetic_energy_per_point * n
}

/// What [`check_health`] reads and writes of each surface.
type HealthData = (
    Entity,
    Option<&'static Name>,
    &'static MudSurface,
    &'static mut SurfaceControl,
    &'static mut SurfacePoints,
    &'static mut SurfaceSprings,
    &'static mut SurfaceBreaks,
    &'static mut SurfaceWorkspace,
    &'static mut SurfaceHealth,
    &'static SurfaceClock,
);

/// Steps between two full checks (finite state and the energy bound) of a seed-scheme surface
/// on the plain kernel; in between, every step checks that positions and velocities are finite.
/// The fast kernel's surfaces have theirs every [`ENERGY_EVERY`](crate::model::fast::ENERGY_EVERY)
/// steps, when it measures their kinetic energy.
const FULL_CHECK_EVERY: u64 = 16;

/// The full health check of one step, when one is due (see [`check_health`]).
enum FullCheck {
    /// The fast kernel measured the kinetic energy this step: check it and the rest lengths
    /// (just the shared one, when they are uniform).
    Measured {
        energy: f64,
        uniform_rest: Option<f32>,
    },
    /// Scan every point and spring.
    Scan,
}

/// Stops seed-scheme surfaces whose state turned non-finite or whose energy passed its bound,
/// taking the step back before anything else can read the bad state, and reports every surface
/// stopped this tick (by any scheme or cause) as a warning and a [`SurfaceDiverged`] message.
pub(crate) fn check_health(
    mut surfaces: Query<HealthData, Without<Sleeping>>,
    mut diverged: MessageWriter<SurfaceDiverged>,
) {
    for (
        entity,
        name,
        surface,
        mut control,
        mut points,
        mut springs,
        mut breaks,
        mut workspace,
        mut health,
        clock,
    ) in &mut surfaces
    {
        let params = &surface.params;
        let shapes = check_shapes(&surface.lattice, &points, &springs);
        if let Err(e) = &shapes {
            health.set_if_neq(SurfaceHealth {
                stop: Some(StopReason::BrokenState(e.clone())),
            });
        }
        if control.stepping && !uses_advance(params) && !health.is_stopped() {
            // Computed once per parameter set (cleared when they change).
            let bound = *workspace
                .energy_bound
                .get_or_insert_with(|| energy_bound(&springs));
            let fault = seed_step_fault(&workspace, surface, &points, &springs, clock, bound);
            if let Some(cause) = fault {
                undo_seed_step(
                    &mut workspace,
                    surface,
                    points.arrays_mut(),
                    springs.arrays_mut(),
                    &mut breaks,
                );
                breaks.springs.clear();
                breaks.midpoints.clear();
                control.stepping = false;
                let divergence = Divergence::diagnose(cause, &points, &springs, params, 1);
                health.stop = Some(divergence.into());
            }
        }
        if health.is_changed()
            && let Some(reason) = health.reason()
        {
            let label = name.map_or_else(|| format!("{entity}"), |n| format!("{n} ({entity})"));
            warn!("mud surface {label} stopped: {reason}");
            diverged.write(SurfaceDiverged {
                surface: entity,
                reason: reason.to_string(),
            });
        }
    }
}

/// What is wrong with the state a seed step just left, if anything: a non-finite position or
/// velocity (every step), or the full check when one is due.
fn seed_step_fault(
    workspace: &SurfaceWorkspace,
    surface: &MudSurface,
    points: &PointArrays,
    springs: &SpringArrays,
    clock: &SurfaceClock,
    bound: f64,
) -> Option<DivergenceCause> {
    let fast = fast_workspace(workspace, surface);
    let finite = match fast {
        Some(fast) => fast.last_step_finite(),
        None => all_finite(&points.positions) && all_finite(&points.velocities),
    };
    if !finite {
        return Some(DivergenceCause::NonFinite {
            what: "position or velocity",
            index: 0,
        });
    }
    // A full check this step: on the fast kernel when it measured the kinetic energy (every
    // ENERGY_EVERY steps), with that energy and its shared rest length.
    let full_check = match fast {
        Some(fast) => fast.kinetic_energy().map(|energy| FullCheck::Measured {
            energy,
            uniform_rest: fast.uniform_rest_length(),
        }),
        None => (clock.steps + 1)
            .is_multiple_of(FULL_CHECK_EVERY)
            .then_some(FullCheck::Scan),
    }?;
    match full_check {
        FullCheck::Measured {
            energy,
            uniform_rest,
        } => check_measured_state(points, springs, bound, energy, uniform_rest).err(),
        FullCheck::Scan => check_state_with_bound(points, springs, bound).err(),
    }
}

/// Takes a diverged seed step back whole: positions, rest lengths, alive flags and the broken
/// count as before it; velocities as before it on the plain kernel, zero on the fast one (see
/// [`SurfaceHealth`]). The step's breaks are dropped, so no message goes out for them.
fn undo_seed_step(
    workspace: &mut SurfaceWorkspace,
    surface: &MudSurface,
    points: &mut PointArrays,
    springs: &mut SpringArrays,
    breaks: &mut SurfaceBreaks,
) {
    let runs_fast = runs_fast(surface);
    match workspace.fast.as_mut().filter(|_| runs_fast) {
        Some(fast) => fast.undo_step(points, springs, &breaks.springs),
        None => {
            let saved = &workspace.last_good;
            if saved.positions.len() == points.positions.len()
                && saved.velocities.len() == points.velocities.len()
                && saved.rest_lengths.len() == springs.rest_lengths.len()
            {
                points.positions.copy_from_slice(&saved.positions);
                points.velocities.copy_from_slice(&saved.velocities);
                springs.rest_lengths.copy_from_slice(&saved.rest_lengths);
            } else {
                points.velocities.fill(Vec2::ZERO);
            }
            points.forces.fill(Vec2::ZERO);
            springs.revive(&breaks.springs);
        }
    }
    if !all_finite(&points.positions) || !all_finite(&points.velocities) {
        // The state before the step was already bad (set from outside): back to the start.
        points
            .positions
            .copy_from_slice(surface.lattice.positions());
        points.velocities.fill(Vec2::ZERO);
    }
}

/// `true` when every component is finite (one pass with no early exit, which vectorizes).
fn all_finite(values: &[Vec2]) -> bool {
    !values
        .iter()
        .fold(false, |bad, v| bad | !v.x.is_finite() | !v.y.is_finite())
}
