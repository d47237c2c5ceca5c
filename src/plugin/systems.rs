//! The systems that run the model's passes over every surface.
//!
//! Surfaces are independent, so each pass iterates them in parallel; within one surface a pass
//! runs in its fixed order, so results do not depend on the number of threads.

use bevy::ecs::change_detection::DetectChanges;
use bevy::ecs::entity::Entity;
use bevy::ecs::message::MessageWriter;
use bevy::ecs::system::Query;
use bevy::math::Vec3;
use bevy::transform::components::GlobalTransform;

use super::components::{
    MudSurface, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfacePoints, SurfaceSprings,
};
use super::messages::SpringBroken;
use crate::model::{PointArrays, SpringArrays, step};

/// Applies resets and parameter changes, and decides which surfaces step this tick.
pub(crate) fn prepare_step(
    mut surfaces: Query<(
        &mut MudSurface,
        &mut SurfaceControl,
        &mut SurfacePoints,
        &mut SurfaceSprings,
        &mut SurfaceClock,
        &mut SurfaceBreaks,
    )>,
) {
    for (mut surface, mut control, mut points, mut springs, mut clock, mut breaks) in &mut surfaces
    {
        if !breaks.springs.is_empty() {
            breaks.springs.clear();
            breaks.midpoints.clear();
        }
        if let Some(seed) = control.take_reset() {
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
        control.begin_tick();
    }
}

/// Pass 1 on every stepping surface: forces, and springs past their limit break.
pub(crate) fn accumulate_forces(
    mut surfaces: Query<(
        &SurfaceControl,
        &mut SurfacePoints,
        &mut SurfaceSprings,
        &mut SurfaceBreaks,
    )>,
) {
    surfaces
        .par_iter_mut()
        .for_each(|(control, mut points, mut springs, mut breaks)| {
            if !control.stepping {
                return;
            }
            let breaks = &mut *breaks;
            step::accumulate_forces(&mut points, &mut springs, &mut breaks.springs);
            breaks.midpoints.extend(breaks.springs.iter().map(|&i| {
                let [a, b] = springs.ends[i as usize];
                (points.positions[a as usize] + points.positions[b as usize]) * 0.5
            }));
        });
}

/// Pass 2 on every stepping surface: rest lengths shrink.
pub(crate) fn shrink_rest_lengths(
    mut surfaces: Query<(&MudSurface, &SurfaceControl, &mut SurfaceSprings)>,
) {
    surfaces
        .par_iter_mut()
        .for_each(|(surface, control, mut springs)| {
            if control.stepping {
                step::shrink_rest_lengths(&mut springs, &surface.params);
            }
        });
}

/// Pass 3 on every stepping surface: free points move, forces are cleared.
pub(crate) fn integrate(mut surfaces: Query<(&MudSurface, &SurfaceControl, &mut SurfacePoints)>) {
    surfaces
        .par_iter_mut()
        .for_each(|(surface, control, mut points)| {
            if control.stepping {
                step::integrate(&mut points, &surface.params);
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
    mut surfaces: Query<FinishData>,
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
