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
use bevy::ecs::query::{With, Without};
use bevy::ecs::system::{Commands, Query, Res};
use bevy::log::warn;
use bevy::math::{Vec2, Vec3};
use bevy::transform::components::GlobalTransform;

use bevy::ecs::query::QueryItem;
use bevy::tasks::{ComputeTaskPool, TaskPool};

use super::components::{
    MudSurface, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceHealth,
    SurfacePoints, SurfaceSprings, SurfaceWorkspace,
};
use super::messages::{SpringBroken, SurfaceDiverged};
use super::{BandWorkers, SleepSettings};
use crate::model::fast::{BandExecutor, BandJob, FastGrid, Sequential, SpinningThreads};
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

/// Applies resets and parameter changes, and decides which surfaces step this tick.
pub(crate) fn prepare_step(mut surfaces: Query<PrepareData, Without<Sleeping>>) {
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
        let changed = surface.is_changed();
        if let Some(seed) = reset {
            if let Some(seed) = seed {
                surface.params.seed = seed;
            }
            points.0 = PointArrays::from_lattice(&surface.lattice, surface.params.mass);
            springs.0 = SpringArrays::from_lattice(&surface.lattice, &surface.params);
            *clock = SurfaceClock::default();
        } else if changed && !surface.is_added() {
            // α and the mass live in per-spring and per-point arrays: refresh them.
            let (alpha, mass) = (surface.params.alpha, surface.params.mass);
            let springs = &mut springs.0;
            for (target, &l0) in springs
                .target_lengths
                .iter_mut()
                .zip(&springs.initial_lengths)
            {
                *target = alpha * l0;
            }
            if points.masses.first() != Some(&mass) {
                points.masses.fill(mass);
            }
        }
        if reset.is_some() || changed {
            // New state or parameters: forget cached figures, run again, and refuse up front
            // a seed step that is certainly unstable (the other schemes check every step).
            workspace.scheme.clear();
            workspace.energy_bound = None;
            let params = &surface.params;
            let refused = (!uses_advance(params))
                .then(|| refuse_unstable_step(&points, &springs, params))
                .flatten();
            if refused.is_some() || health.is_stopped() {
                health.divergence = refused;
            }
        }
        let stepping = control.bypass_change_detection().begin_tick() && !health.is_stopped();
        control.bypass_change_detection().stepping = stepping;
        if stepping && !uses_advance(&surface.params) && !runs_fast(&surface) {
            // The plain kernel overwrites positions in place: keep the last good ones.
            let workspace = workspace.bypass_change_detection();
            workspace.last_good.clone_from(&points.positions);
        }
    }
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

/// What the force and integrate passes read and write of each surface.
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
        let (surface, _, mut points, mut springs, mut breaks, mut workspace, health) = item;
        let pass_item = Pass {
            surface,
            points: &mut points,
            springs: &mut springs,
            breaks: &mut breaks,
            workspace: &mut workspace,
            health,
        };
        pass(pass_item, executor);
    };
    let small = |item: &QueryItem<'_, '_, PassData>| item.1.stepping && !large(&item.3);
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
            if item.1.stepping && large(&item.3) {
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
        if uses_advance(&surface.params) {
            // Any other scheme or substep setting: the whole checked step, here.
            let params = &surface.params;
            if let Err(divergence) = advance(points, springs, params, &mut workspace.scheme, broken)
            {
                health.divergence = Some(divergence);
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

/// Runs `pass` on the `C` of every stepping surface that runs the plain kernel's passes: in
/// parallel when there are several (waking the compute pool costs more than one small pass).
fn for_each_plain<C: Component<Mutability = Mutable>>(
    surfaces: &mut Query<(&MudSurface, &SurfaceControl, &mut C), Without<Sleeping>>,
    pass: impl Fn(&SimParams, &mut C) + Send + Sync,
) {
    let plain = |surface: &MudSurface, control: &SurfaceControl| {
        control.stepping && !runs_fast(surface) && !uses_advance(&surface.params)
    };
    let count = surfaces
        .iter()
        .filter(|(s, c, _)| plain(s, c))
        .take(2)
        .count();
    let run = |(surface, control, mut state): (&MudSurface, &SurfaceControl, Mut<'_, C>)| {
        if plain(surface, control) {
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
    mut surfaces: Query<(&MudSurface, &SurfaceControl, &mut SurfaceSprings), Without<Sleeping>>,
) {
    for_each_plain(&mut surfaces, |params, springs| {
        step::shrink_rest_lengths(springs, params);
    });
}

/// Pass 3 on every stepping surface that runs the plain kernel: free points move, forces are
/// cleared.
pub(crate) fn integrate(
    mut surfaces: Query<(&MudSurface, &SurfaceControl, &mut SurfacePoints), Without<Sleeping>>,
) {
    for_each_plain(&mut surfaces, |params, points| {
        step::integrate(points, params)
    });
}

/// What [`finish_step`] reads and writes of each surface.
type FinishData = (
    Entity,
    &'static MudSurface,
    &'static SurfaceControl,
    &'static SurfaceBreaks,
    &'static mut SurfaceClock,
    Option<&'static GlobalTransform>,
);

/// Advances the clocks of the surfaces that stepped and reports their broken springs.
pub(crate) fn finish_step(
    mut surfaces: Query<FinishData, Without<Sleeping>>,
    mut broken: MessageWriter<SpringBroken>,
) {
    for (entity, surface, control, breaks, mut clock, transform) in &mut surfaces {
        if !control.stepping {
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
        clock.steps += 1;
        clock.time += surface.params.dt as f64;
    }
}

/// Wakes sleeping surfaces whose parameters or controls changed.
pub(crate) fn wake_surfaces(
    sleepers: Query<(Entity, Ref<MudSurface>, Ref<SurfaceControl>), With<Sleeping>>,
    settings: Res<SleepSettings>,
    mut commands: Commands,
) {
    for (entity, surface, control) in &sleepers {
        if !settings.enabled || surface.is_changed() || control.is_changed() {
            commands.entity(entity).remove::<Sleeping>();
        }
    }
}

/// Puts surfaces to sleep that have dried out and come to rest, checking each one every
/// [`SleepSettings::check_every`] steps.
pub(crate) fn fall_asleep(
    surfaces: Query<
        (
            Entity,
            &SurfaceControl,
            &SurfaceClock,
            &SurfacePoints,
            &SurfaceSprings,
        ),
        Without<Sleeping>,
    >,
    settings: Res<SleepSettings>,
    mut commands: Commands,
) {
    if !settings.enabled {
        return;
    }
    let every = settings.check_every.max(1);
    for (entity, control, clock, points, springs) in &surfaces {
        if control.stepping && clock.steps % every == 0 && is_settled(points, springs, &settings) {
            commands.entity(entity).insert(Sleeping);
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
    &'static SurfaceSprings,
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
/// restoring their last good positions before anything else can read the bad ones, and reports
/// every surface stopped this tick (by any scheme) as a warning and a [`SurfaceDiverged`]
/// message.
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
        springs,
        mut breaks,
        mut workspace,
        mut health,
        clock,
    ) in &mut surfaces
    {
        let params = &surface.params;
        if control.stepping && !uses_advance(params) && !health.is_stopped() {
            let fast = fast_workspace(&workspace, surface);
            let finite = match fast {
                Some(fast) => fast.last_step_finite(),
                None => all_finite(&points.positions) && all_finite(&points.velocities),
            };
            // A full check this step: on the fast kernel when it measured the kinetic energy
            // (every ENERGY_EVERY steps), with that energy and its shared rest length.
            let full_check = match fast {
                Some(fast) => fast.kinetic_energy().map(|energy| FullCheck::Measured {
                    energy,
                    uniform_rest: fast.uniform_rest_length(),
                }),
                None => ((clock.steps + 1) % FULL_CHECK_EVERY == 0).then_some(FullCheck::Scan),
            };
            let bad = if !finite {
                Some(DivergenceCause::NonFinite {
                    what: "position or velocity",
                    index: 0,
                })
            } else if let Some(check) = full_check {
                let bound = *workspace
                    .energy_bound
                    .get_or_insert_with(|| energy_bound(springs));
                match check {
                    FullCheck::Measured {
                        energy,
                        uniform_rest,
                    } => check_measured_state(&points, springs, bound, energy, uniform_rest).err(),
                    FullCheck::Scan => check_state_with_bound(&points, springs, bound).err(),
                }
            } else {
                None
            };
            if let Some(cause) = bad {
                // Undo the step: the positions it started from, at rest.
                let previous = match fast_workspace(&workspace, surface) {
                    Some(fast) => fast.previous_positions(),
                    None => &workspace.last_good,
                };
                if previous.len() == points.positions.len() {
                    points.positions.copy_from_slice(previous);
                }
                points.velocities.fill(Vec2::ZERO);
                if !all_finite(&points.positions) {
                    points
                        .positions
                        .copy_from_slice(surface.lattice.positions());
                }
                breaks.springs.clear();
                breaks.midpoints.clear();
                control.stepping = false;
                health.divergence = Some(Divergence::diagnose(cause, &points, springs, params, 1));
            }
        }
        if health.is_changed()
            && let Some(divergence) = health.divergence()
        {
            let label = name.map_or_else(|| format!("{entity}"), |n| format!("{n} ({entity})"));
            warn!("mud surface {label} stopped: {divergence}");
            diverged.write(SurfaceDiverged {
                surface: entity,
                reason: divergence.to_string(),
            });
        }
    }
}

/// `true` when every component is finite (one pass with no early exit, which vectorizes).
fn all_finite(values: &[Vec2]) -> bool {
    !values
        .iter()
        .fold(false, |bad, v| bad | !v.x.is_finite() | !v.y.is_finite())
}
