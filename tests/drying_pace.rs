//! `DryingPace` paces a surface to game time: it dries in the seconds it is given, taking the
//! same steps as a surface stepped every tick, only on fewer ticks.

use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::plugin::{DRIED_SHARE, DryingPace, SurfaceClock};
use bevy_mudcrack::prelude::*;

mod common;

/// An app whose avalanches always finish in their tick, so that the pace alone decides.
fn app() -> App {
    headless_app(MudPlugin::default().with_avalanche_time_per_tick(None))
}

fn spawn(app: &mut App, pace: Option<DryingPace>) -> Entity {
    let lattice = Lattice::grid(20, 20)
        .periodic()
        .jitter(0.1, 2)
        .build()
        .unwrap();
    let mut e = app
        .world_mut()
        .spawn(MudSurface::new(lattice, common::small_mud(2)).unwrap());
    if let Some(pace) = pace {
        e.insert(pace);
    }
    e.id()
}

fn clock(app: &App, e: Entity) -> SurfaceClock {
    *app.world().get::<SurfaceClock>(e).unwrap()
}

#[test]
fn a_paced_surface_dries_in_its_seconds_with_the_same_steps() {
    let seconds = 6.0;
    let mut paced_app = app();
    let paced = spawn(&mut paced_app, Some(DryingPace::dried_in(seconds).unwrap()));
    // The fixed clock's default rate, 64 Hz: six seconds of game time.
    let ticks = (seconds * 64.0) as u64;
    run_fixed_steps(&mut paced_app, ticks);
    let time = clock(&paced_app, paced).time;
    let p = common::small_mud(2);
    let drying = (1.0 / (1.0 - DRIED_SHARE)).ln() / p.shrink_rate as f64;
    assert!(
        (time - drying).abs() <= 2.0 * p.dt as f64,
        "model time {time} after {seconds} s, drying takes {drying}"
    );
    let steps = clock(&paced_app, paced).steps;
    assert!(steps < ticks / 2, "{steps} steps in {ticks} ticks");

    // The same steps, one per tick.
    let mut every_tick = app();
    let unpaced = spawn(&mut every_tick, None);
    run_fixed_steps(&mut every_tick, steps);
    assert_eq!(clock(&every_tick, unpaced).steps, steps);
    let world = (paced_app.world(), every_tick.world());
    let springs = (
        world.0.get::<SurfaceSprings>(paced).unwrap(),
        world.1.get::<SurfaceSprings>(unpaced).unwrap(),
    );
    assert!(springs.0.broken > 10, "{} broken", springs.0.broken);
    assert_eq!(springs.0.alive, springs.1.alive);
    let points = (
        world.0.get::<SurfacePoints>(paced).unwrap(),
        world.1.get::<SurfacePoints>(unpaced).unwrap(),
    );
    assert_eq!(points.0.positions, points.1.positions);
}

#[test]
fn a_paused_paced_surface_waits_and_steps_once_on_request() {
    let mut app = app();
    let e = spawn(&mut app, Some(DryingPace::dried_in(1e4).unwrap()));
    run_fixed_steps(&mut app, 10);
    assert_eq!(clock(&app, e).steps, 0, "a slow pace has no step due yet");
    let mut control = app.world_mut().get_mut::<SurfaceControl>(e).unwrap();
    control.pause();
    control.step_once();
    run_fixed_steps(&mut app, 3);
    assert_eq!(clock(&app, e).steps, 1, "a single step ignores the pace");
}
