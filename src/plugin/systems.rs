//! The systems that run the model's passes over every surface.
//!
//! Surfaces are independent, so each pass iterates them in parallel; within one surface a pass
//! runs in its fixed order, so results do not depend on the number of threads.

use bevy::ecs::change_detection::Ref;
use bevy::ecs::change_detection::{DetectChanges, DetectChangesMut};
use bevy::ecs::entity::Entity;
use bevy::ecs::message::MessageWriter;
use bevy::ecs::query::{With, Without};
use bevy::ecs::system::{Commands, Query, Res};
use bevy::math::Vec3;
use bevy::transform::components::GlobalTransform;

use super::components::{
    MudSurface, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfacePoints, SurfaceSprings,
};
use super::messages::SpringBroken;
use bevy::ecs::query::QueryItem;
use bevy::tasks::{ComputeTaskPool, TaskPool};

use super::SleepSettings;
use super::components::{Sleeping, SurfaceWorkspace};
use crate::model::fast::{BandExecutor, BandJob, Sequential};
use crate::model::surface::{fast_applies, fast_grid};
use crate::model::{PointArrays, SpringArrays, step};

/// What [`prepare_step`] reads and writes of each surface.
type PrepareData = (
    &'static mut MudSurface,
    &'static mut SurfaceControl,
    &'static mut SurfacePoints,
    &'static mut SurfaceSprings,
    &'static mut SurfaceClock,
    &'static mut SurfaceBreaks,
);

/// Applies resets and parameter changes, and decides which surfaces step this tick.
pub(crate) fn prepare_step(mut surfaces: Query<PrepareData, Without<Sleeping>>) {
    for (mut surface, mut control, mut points, mut springs, mut clock, mut breaks) in &mut surfaces
    {
        if !breaks.springs.is_empty() {
            breaks.springs.clear();
            breaks.midpoints.clear();
        }
        if let Some(seed) = control.bypass_change_detection().take_reset() {
            if let Some(seed) = seed {
                surface.params.seed = seed;
            }
            points.0 = PointArrays::from_lattice(&surface.lattice, surface.params.mass);
            springs.0 = SpringArrays::from_lattice(&surface.lattice, &surface.params);
            *clock = SurfaceClock::default();
        } else if surface.is_changed() && !surface.is_added() {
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
        // Deciding whether to step is not a change a sleeping surface should wake for.
        control.bypass_change_detection().begin_tick();
    }
}

/// Surfaces with at least this many springs have their rows split across the compute pool;
/// smaller ones run whole, many at a time.
pub const PARALLEL_SPRINGS: usize = 32_768;

/// Runs fast-kernel bands on a Bevy [`TaskPool`], one task per band, the calling thread
/// helping.
#[derive(Clone, Copy)]
pub struct TaskPoolExecutor<'a>(pub &'a TaskPool);

impl BandExecutor for TaskPoolExecutor<'_> {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        self.0.scope(|scope| {
            for job in jobs {
                scope.spawn(async move { job.run() });
            }
        });
    }
}

/// Where a surface's fast-kernel bands run: inline, or across Bevy's compute pool.
enum Executor {
    Inline,
    Pool(&'static ComputeTaskPool),
}

impl Executor {
    /// Bands to split a surface's rows into.
    fn bands(&self) -> usize {
        match self {
            Self::Inline => 1,
            Self::Pool(pool) => pool.thread_num(),
        }
    }
}

impl BandExecutor for Executor {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        match self {
            Self::Inline => Sequential.run_all(jobs),
            Self::Pool(pool) => TaskPoolExecutor(pool).run_all(jobs),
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
);

/// One stepping surface, as a pass sees it.
struct Pass<'a> {
    surface: &'a MudSurface,
    points: &'a mut PointArrays,
    springs: &'a mut SpringArrays,
    breaks: &'a mut SurfaceBreaks,
    workspace: &'a mut SurfaceWorkspace,
}

/// Runs `pass` on every stepping surface: small ones in parallel with each other, each on one
/// thread; large ones one after the other, each with its rows split across the compute pool.
/// Either way the result is the same, bit for bit.
fn for_each_stepping(
    surfaces: &mut Query<PassData, Without<Sleeping>>,
    pass: impl Fn(Pass<'_>, &Executor) + Sync,
) {
    let pool = ComputeTaskPool::try_get().filter(|pool| pool.thread_num() > 1);
    let large = |springs: &SpringArrays| pool.is_some() && springs.len() >= PARALLEL_SPRINGS;
    let run = |item: QueryItem<'_, '_, PassData>, executor: &Executor| {
        let (surface, _, mut points, mut springs, mut breaks, mut workspace) = item;
        let pass_item = Pass {
            surface,
            points: &mut points,
            springs: &mut springs,
            breaks: &mut breaks,
            workspace: &mut workspace,
        };
        pass(pass_item, executor);
    };
    surfaces.par_iter_mut().for_each(|item| {
        if item.1.stepping && !large(&item.3) {
            run(item, &Executor::Inline);
        }
    });
    if let Some(pool) = pool {
        for item in surfaces.iter_mut() {
            if item.1.stepping && large(&item.3) {
                run(item, &Executor::Pool(pool));
            }
        }
    }
}

/// Pass 1 on every stepping surface: forces, and springs past their limit break. The fast
/// kernel also shrinks the rest lengths here (fused; the result is unchanged).
pub(crate) fn accumulate_forces(mut surfaces: Query<PassData, Without<Sleeping>>) {
    for_each_stepping(&mut surfaces, |pass, executor| {
        let Pass {
            surface,
            points,
            springs,
            breaks,
            workspace,
        } = pass;
        let broken = &mut breaks.springs;
        let fast = fast_grid(
            &mut workspace.fast,
            &surface.lattice,
            &surface.params,
            executor.bands(),
        );
        match fast {
            Some(fast) => fast.spring_pass(points, springs, &surface.params, broken, executor),
            None => step::accumulate_forces(points, springs, broken),
        }
        breaks.midpoints.extend(breaks.springs.iter().map(|&i| {
            let [a, b] = springs.ends[i as usize];
            (points.positions[a as usize] + points.positions[b as usize]) * 0.5
        }));
    });
}

/// Pass 2 on every stepping surface that runs the plain kernel: rest lengths shrink.
pub(crate) fn shrink_rest_lengths(
    mut surfaces: Query<(&MudSurface, &SurfaceControl, &mut SurfaceSprings), Without<Sleeping>>,
) {
    surfaces
        .par_iter_mut()
        .for_each(|(surface, control, mut springs)| {
            let fused = fast_applies(&surface.params) && surface.lattice.grid_layout().is_some();
            if control.stepping && !fused {
                step::shrink_rest_lengths(&mut springs, &surface.params);
            }
        });
}

/// Pass 3 on every stepping surface: free points move, forces are cleared.
pub(crate) fn integrate(mut surfaces: Query<PassData, Without<Sleeping>>) {
    for_each_stepping(&mut surfaces, |pass, executor| {
        let Pass {
            surface,
            points,
            workspace,
            ..
        } = pass;
        match workspace
            .fast
            .as_mut()
            .filter(|_| fast_applies(&surface.params))
        {
            Some(fast) => fast.point_pass(points, &surface.params, executor),
            None => step::integrate(points, &surface.params),
        }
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
    let n = points.len().max(1) as f64;
    points.kinetic_energy() <= settings.kinetic_energy_per_point * n
        && springs
            .rest_lengths
            .iter()
            .zip(&springs.target_lengths)
            .zip(&springs.initial_lengths)
            .all(|((&l, &t), &l0)| (l - t).abs() <= settings.rest_tolerance * l0)
}
