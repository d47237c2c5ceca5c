//! The plugin bounds a quasistatic avalanche by time per tick (`StepBudget::avalanche_time_per_tick`):
//! a step cut short goes on at the next tick, its clock waits for it, and the surface ends in the
//! state of a run with no bound, bit for bit.

use std::time::Duration;

use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::plugin::{DEFAULT_AVALANCHE_TIME, StepBudget, SurfaceClock};
use bevy_mudcrack::prelude::*;

mod common;

/// Ticks until the surface has completed `steps` steps, with `budget` per tick; the ticks taken
/// and the surface's final state.
fn run(budget: Option<Duration>, steps: u64) -> (u64, SurfacePoints, SurfaceSprings) {
    let mut app = headless_app(MudPlugin::default().with_avalanche_time_per_tick(budget));
    let lattice = Lattice::grid(24, 24)
        .periodic()
        .jitter(0.1, 3)
        .build()
        .unwrap();
    let e = app
        .world_mut()
        .spawn(MudSurface::new(lattice, common::small_mud(3)).unwrap())
        .id();
    let mut ticks = 0;
    while app.world().get::<SurfaceClock>(e).unwrap().steps < steps {
        run_fixed_steps(&mut app, 1);
        ticks += 1;
        assert!(ticks < 100_000, "the surface stopped moving on");
    }
    let world = app.world();
    let points = world.get::<SurfacePoints>(e).unwrap().clone();
    let springs = world.get::<SurfaceSprings>(e).unwrap().clone();
    (ticks, points, springs)
}

#[test]
fn a_time_bound_spreads_the_avalanche_over_ticks_with_the_same_result() {
    let (whole_ticks, whole_points, whole_springs) = run(None, 120);
    // Zero: every tick runs one relaxation, the least a tick may run.
    let (split_ticks, split_points, split_springs) = run(Some(Duration::ZERO), 120);
    assert!(whole_springs.broken > 20, "{} broken", whole_springs.broken);
    assert_eq!(
        whole_ticks, 120,
        "with no bound every tick completes a step"
    );
    assert!(
        split_ticks > whole_ticks + whole_springs.broken as u64,
        "{split_ticks} ticks: at least one per break"
    );
    assert_eq!(split_springs.alive, whole_springs.alive);
    let bits = |p: &SurfacePoints| {
        (p.positions.iter())
            .map(|x| x.to_array().map(f32::to_bits))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&split_points), bits(&whole_points));
}

#[test]
fn the_plugin_bounds_avalanches_by_time_by_default() {
    let app = headless_app(MudPlugin::default());
    let budget = app.world().resource::<StepBudget>();
    assert_eq!(budget.avalanche_time_per_tick, Some(DEFAULT_AVALANCHE_TIME));
    assert_eq!(budget.max_time_per_frame, None);
}
