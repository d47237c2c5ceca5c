//! The second stage of a tick: every surface that steps this tick takes its whole step, and a
//! step that diverged is taken back.

use bevy::ecs::change_detection::{DetectChanges, DetectChangesMut, Mut};
use bevy::ecs::query::{QueryItem, Without};
use bevy::ecs::system::{Query, Res, SystemParam};
use bevy::math::Vec2;
use bevy::platform::time::Instant;

use std::time::Duration;

use super::BandWorkers;
use super::budget::StepBudget;
use super::components::{
    MudSurface, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceHealth,
    SurfacePoints, SurfaceSprings, SurfaceWorkspace,
};
use super::kernel::{Executor, PARALLEL_SPRINGS, fast_workspace, runs_fast, uses_advance};
use crate::model::divergence::{Divergence, DivergenceCause};
use crate::model::health::{
    StopReason, check_measured_state, check_shapes, check_state_with_bound, energy_bound,
};
use crate::model::schemes::advance;
use crate::model::substrate::tether_forces;
use crate::model::surface::fast_grid;
use crate::model::{PointArrays, SpringArrays, step};

/// What the step reads and writes of each surface.
type StepData = (
    &'static MudSurface,
    &'static mut SurfaceControl,
    &'static mut SurfacePoints,
    &'static mut SurfaceSprings,
    &'static mut SurfaceBreaks,
    &'static mut SurfaceWorkspace,
    &'static mut SurfaceHealth,
    &'static SurfaceClock,
);

/// What the stage reads and writes.
#[derive(SystemParam)]
pub(crate) struct Step<'w, 's> {
    surfaces: Query<'w, 's, StepData, Without<Sleeping>>,
    band_threads: Option<Res<'w, BandWorkers>>,
    budget: Res<'w, StepBudget>,
}

impl Step<'_, '_> {
    /// The whole stage: steps every surface that steps this tick (small ones in parallel with
    /// each other, each on one thread; large ones one after the other, each with its rows split
    /// across the band threads), then checks the original scheme's state and takes back a step
    /// that diverged. Either way the result is the same, bit for bit.
    ///
    /// A surface whose arrays no longer fit its lattice (replaced after the first stage) is
    /// stopped here instead of stepped.
    pub(crate) fn run(&mut self) {
        let dedicated = self.band_threads.as_deref().map(|workers| &workers.0);
        let parallel = Executor::parallel(dedicated);
        let large =
            |springs: &SpringArrays| parallel.is_some() && springs.len() >= PARALLEL_SPRINGS;
        let stepping = |item: &QueryItem<'_, '_, StepData>| item.1.stepping && !item.6.is_stopped();
        let small = |item: &QueryItem<'_, '_, StepData>| stepping(item) && !large(&item.3);
        let surfaces = &mut self.surfaces;
        let avalanche = self.budget.avalanche_time_per_tick;
        // Handing work to the compute pool wakes its threads, which costs more than a step of
        // one small surface: only do it for several.
        if surfaces
            .iter_mut()
            .filter(|item| small(item))
            .nth(1)
            .is_some()
        {
            surfaces.par_iter_mut().for_each(|item| {
                if small(&item) {
                    step_one(item, &Executor::Inline, avalanche);
                }
            });
        } else {
            for item in surfaces.iter_mut() {
                if small(&item) {
                    step_one(item, &Executor::Inline, avalanche);
                }
            }
        }
        if let Some(executor) = parallel {
            for item in surfaces.iter_mut() {
                if stepping(&item) && large(&item.3) {
                    step_one(item, &executor, avalanche);
                }
            }
        }
    }
}

/// One surface's step on `executor`, with its health check; records its cost for the budget.
/// A quasistatic step starts no relaxation once `avalanche` has passed since it began.
fn step_one(item: QueryItem<'_, '_, StepData>, executor: &Executor, avalanche: Option<Duration>) {
    let (
        surface,
        mut control,
        mut points,
        mut springs,
        mut breaks,
        mut workspace,
        mut health,
        clock,
    ) = item;
    if let Err(e) = check_shapes(&surface.lattice, &points, &springs) {
        health.stop = Some(StopReason::BrokenState(e));
        return;
    }
    let started = Instant::now();
    let deadline = avalanche.and_then(|budget| started.checked_add(budget));
    workspace.scheme.set_deadline(deadline);
    let springs_written = &mut springs;
    let (points, springs) = (points.arrays_mut(), springs_written.arrays_mut());
    let (breaks, workspace) = (&mut *breaks, &mut *workspace);
    take_step(
        surface,
        points,
        springs,
        breaks,
        workspace,
        &mut health,
        executor,
    );
    if !uses_advance(&surface.params) && !health.is_stopped() {
        check_seed_step(
            surface,
            points,
            springs,
            breaks,
            workspace,
            &mut health,
            clock,
        );
        if health.is_stopped() {
            control.bypass_change_detection().stepping = false;
        }
    }
    workspace.last_step_cost = started.elapsed();
    workspace.own_springs_write = Some(springs_written.last_changed());
}

/// The step itself: the checked step of [`advance`] for every scheme and substep setting but
/// the original scheme with one substep, which runs fused on the fast kernel or as the three plain
/// passes. Records the springs that broke and their midpoints.
fn take_step(
    surface: &MudSurface,
    points: &mut PointArrays,
    springs: &mut SpringArrays,
    breaks: &mut SurfaceBreaks,
    workspace: &mut SurfaceWorkspace,
    health: &mut Mut<SurfaceHealth>,
    executor: &Executor,
) {
    let params = &surface.params;
    let broken = &mut breaks.springs;
    workspace.step_unfinished = false;
    if uses_advance(params) {
        match advance(points, springs, params, &mut workspace.scheme, broken) {
            Ok(info) => workspace.step_unfinished = !info.complete,
            Err(divergence) => health.stop = Some(divergence.into()),
        }
    } else {
        let bands = executor.bands();
        match fast_grid(&mut workspace.fast, &surface.lattice, params, bands) {
            Some(fast) => fast.step(points, springs, params, broken, executor),
            None => {
                step::accumulate_forces(points, springs, broken);
                tether_forces(points, &params.substrate, springs.period);
                step::shrink_rest_lengths(springs, params);
                step::integrate(points, params);
            }
        }
    }
    breaks.midpoints.extend(breaks.springs.iter().map(|&i| {
        let [a, _] = springs.ends[i as usize];
        points.positions[a as usize] + springs.vector(i as usize, &points.positions) * 0.5
    }));
}

/// Steps between two full checks (finite state and the energy bound) of an original-scheme surface
/// on the plain kernel; in between, every step checks that positions and velocities are finite.
/// The fast kernel's surfaces have theirs every [`ENERGY_EVERY`](crate::model::fast::ENERGY_EVERY)
/// steps, when it measures their kinetic energy.
const FULL_CHECK_EVERY: u64 = 16;

/// The full health check of one step, when one is due (see [`check_seed_step`]).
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

/// Stops an original-scheme surface whose state turned non-finite or whose energy passed its bound,
/// taking the step back before anything else can read the bad state. (The other schemes check
/// their own steps in [`advance`].)
fn check_seed_step(
    surface: &MudSurface,
    points: &mut PointArrays,
    springs: &mut SpringArrays,
    breaks: &mut SurfaceBreaks,
    workspace: &mut SurfaceWorkspace,
    health: &mut Mut<SurfaceHealth>,
    clock: &SurfaceClock,
) {
    // Computed once per parameter set (cleared when they change).
    let bound = *workspace
        .energy_bound
        .get_or_insert_with(|| energy_bound(springs));
    let Some(cause) = seed_step_fault(workspace, surface, points, springs, clock, bound) else {
        return;
    };
    undo_seed_step(workspace, surface, points, springs, breaks);
    breaks.springs.clear();
    breaks.midpoints.clear();
    let divergence = Divergence::diagnose(cause, points, springs, &surface.params, 1);
    health.stop = Some(divergence.into());
}

/// What is wrong with the state an original step just left, if anything: a non-finite position or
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

/// Takes a diverged original step back whole: positions, rest lengths, alive flags and the broken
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
