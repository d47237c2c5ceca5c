//! Settled surfaces sleep (skipped by every pass, their clocks stopped) until something wakes
//! them.

use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::model::Shrink;
use bevy_mudcrack::plugin::{SleepSettings, Sleeping};
use bevy_mudcrack::prelude::*;

mod common;
use common::settled;

fn spawn(app: &mut App, params: SimParams) -> Entity {
    let lattice = Lattice::grid(20, 20).build().unwrap();
    app.world_mut()
        .spawn(MudSurface::new(lattice, params).unwrap())
        .id()
}

fn asleep(app: &App, e: Entity) -> bool {
    app.world().get::<Sleeping>(e).is_some()
}

fn steps(app: &App, e: Entity) -> u64 {
    app.world().get::<SurfaceClock>(e).unwrap().steps
}

/// Runs fixed ticks in runs of 32 (the default check interval) until the surface falls asleep,
/// at most `limit` ticks (bounded by ticks, not by the surface's clock, which may stop): the
/// step it fell asleep at, or `None`.
fn run_until_asleep(app: &mut App, e: Entity, limit: u64) -> Option<u64> {
    for _ in 0..limit / 32 {
        run_fixed_steps(app, 32);
        if asleep(app, e) {
            return Some(steps(app, e));
        }
    }
    None
}

#[test]
fn a_settled_surface_sleeps_and_stops_its_clock() {
    let mut app = headless_app(MudPlugin::default());
    let e = spawn(&mut app, settled());
    let every = SleepSettings::default().check_every;
    run_fixed_steps(&mut app, every);
    assert!(asleep(&app, e), "asleep at the first check");
    assert_eq!(steps(&app, e), every);
    let positions = app
        .world()
        .get::<SurfacePoints>(e)
        .unwrap()
        .positions
        .clone();
    run_fixed_steps(&mut app, 100);
    assert_eq!(steps(&app, e), every, "a sleeping surface does not step");
    assert_eq!(
        app.world().get::<SurfacePoints>(e).unwrap().positions,
        positions
    );
}

#[test]
fn wake_parameter_change_and_reset_wake_it() {
    let mut app = headless_app(MudPlugin::default());
    let e = spawn(&mut app, settled());
    run_fixed_steps(&mut app, 32);
    assert!(asleep(&app, e));

    app.world_mut().get_mut::<SurfaceControl>(e).unwrap().wake();
    // Woken at the end of the first tick, it steps from the second on.
    run_fixed_steps(&mut app, 5);
    assert!(!asleep(&app, e));
    assert_eq!(steps(&app, e), 36);
    run_fixed_steps(&mut app, 27);
    assert!(!asleep(&app, e), "awake until the next check, at step 64");
    run_fixed_steps(&mut app, 1);
    assert!(asleep(&app, e), "and falls asleep again at the next check");

    // Drying again: a parameter change wakes it and it stays awake while it dries.
    let mut surface = app.world_mut().get_mut::<MudSurface>(e).unwrap();
    let drying = SimParams {
        alpha: 0.9,
        ..surface.params().clone()
    };
    surface.set_params(drying).unwrap();
    run_fixed_steps(&mut app, 200);
    assert!(!asleep(&app, e));
    assert_eq!(steps(&app, e), 263);

    app.world_mut()
        .get_mut::<SurfaceControl>(e)
        .unwrap()
        .pause();
    run_fixed_steps(&mut app, 1);
    app.world_mut()
        .get_mut::<SurfaceControl>(e)
        .unwrap()
        .reset();
    run_fixed_steps(&mut app, 1);
    assert_eq!(steps(&app, e), 0, "reset");
}

#[test]
fn a_drying_surface_sleeps_only_once_it_has_settled() {
    let mut app = headless_app(MudPlugin::default());
    let params = SimParams {
        shrink_rate: 0.05,
        ..SimParams::default()
    };
    let e = spawn(&mut app, params);
    // A surface that never falls asleep fails the test after `LIMIT` ticks.
    const LIMIT: u64 = 9600;
    let Some(at) = run_until_asleep(&mut app, e, LIMIT) else {
        panic!(
            "the surface did not fall asleep within {LIMIT} ticks (its clock at step {})",
            steps(&app, e)
        );
    };
    // L − αL0 decays by (1 − Δt·s) = 0.98 a step: under 1e-5·L0 from 0.1·L0 takes > 450 steps.
    assert!(at > 450, "fell asleep at step {at}");
    let springs = app.world().get::<SurfaceSprings>(e).unwrap();
    let tolerance = SleepSettings::default().rest_tolerance;
    assert!(
        springs
            .rest_lengths
            .iter()
            .zip(&springs.target_lengths)
            .all(|(l, t)| (l - t).abs() <= tolerance)
    );
    let energy = app
        .world()
        .get::<SurfacePoints>(e)
        .unwrap()
        .kinetic_energy();
    assert!(energy <= 1e-12 * 400.0, "kinetic energy {energy}");
}

#[derive(Resource, Default)]
struct Settled(Vec<(Entity, u64)>);

fn log_settled(
    mut settled: MessageReader<SurfaceSettled>,
    clocks: Query<&SurfaceClock>,
    mut log: ResMut<Settled>,
) {
    for m in settled.read() {
        let steps = clocks.get(m.surface).map_or(0, |c| c.steps);
        log.0.push((m.surface, steps));
    }
}

/// With the default parameters the f32 shrink stalls about 1.5e-5·L0 short of αL0, outside the
/// default tolerance of 1e-5: such a surface used to stay awake for ever. It falls asleep once
/// its rest lengths reach that fixed point.
#[test]
fn a_default_surface_falls_asleep_at_the_f32_fixed_point_of_its_shrink() {
    let mut app = headless_app(MudPlugin::default());
    app.init_resource::<Settled>()
        .add_systems(FixedUpdate, log_settled.after(MudSystems::Writeback));
    let lattice = Lattice::grid(16, 16).build().unwrap();
    let params = SimParams::default();
    let e = app
        .world_mut()
        .spawn(MudSurface::new(lattice, params.clone()).unwrap())
        .id();
    const LIMIT: u64 = 8000;
    let Some(at) = run_until_asleep(&mut app, e, LIMIT) else {
        panic!("the surface did not fall asleep within {LIMIT} ticks");
    };
    // L − αL0 decays by (1 − Δt·s) = 0.998 a step: from 0.1·L0 to 2e-5·L0 takes > 4200 steps.
    assert!(at > 4200, "fell asleep at step {at}");
    assert_eq!(app.world().resource::<Settled>().0, [(e, at)]);
    let springs = app.world().get::<SurfaceSprings>(e).unwrap();
    let shrink = Shrink::of(&params, 1);
    let mut outside_tolerance = 0;
    for ((&l, &t), &l0) in springs
        .rest_lengths
        .iter()
        .zip(&springs.target_lengths)
        .zip(&springs.initial_lengths)
    {
        assert!((l - t).abs() <= 3e-5 * l0, "L {l}, αL0 {t}");
        assert_eq!(shrink.apply(l, t), l, "one more step would still shrink it");
        outside_tolerance += usize::from((l - t).abs() > 1e-5 * l0);
    }
    assert!(
        outside_tolerance > 0,
        "some rest lengths stalled outside 1e-5·L0"
    );
    run_fixed_steps(&mut app, 64);
    assert_eq!(steps(&app, e), at, "asleep, its clock stopped");
    println!("default 16×16 surface fell asleep at step {at}");
}

#[test]
fn sleeping_can_be_switched_off() {
    let mut app = headless_app(MudPlugin::default());
    app.world_mut().resource_mut::<SleepSettings>().enabled = false;
    let e = spawn(&mut app, settled());
    run_fixed_steps(&mut app, 100);
    assert!(!asleep(&app, e));
    assert_eq!(steps(&app, e), 100);
}
