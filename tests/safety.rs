//! What a game can do to a surface through the public API without making the plugin panic:
//! replacing, removing and re-inserting components, editing arrays, despawning, rejected
//! parameters; and what the plugin does about it (rebuild, stop with a reason, take a bad step
//! back whole), plus the bounds on one tick's work.

use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::model::{Kernel, MAX_SUBSTEPS, Scheme, Substeps, Substrate};
use bevy_mudcrack::plugin::{SleepSettings, Sleeping, SurfaceDiverged, SurfaceStopped};
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::{StopReason, Surface};

mod common;
use common::quick;

#[derive(Resource, Default)]
struct Log {
    diverged: Vec<SurfaceDiverged>,
    stopped: Vec<SurfaceStopped>,
    broken: Vec<SpringBroken>,
}

fn listen(
    mut diverged: MessageReader<SurfaceDiverged>,
    mut stopped: MessageReader<SurfaceStopped>,
    mut broken: MessageReader<SpringBroken>,
    mut log: ResMut<Log>,
) {
    log.diverged.extend(diverged.read().cloned());
    log.stopped.extend(stopped.read().cloned());
    log.broken.extend(broken.read().copied());
}

fn app_with(plugin: MudPlugin) -> App {
    let mut app = headless_app(plugin);
    app.init_resource::<Log>()
        .add_systems(FixedUpdate, listen.after(MudSystems::Writeback));
    app
}

fn app() -> App {
    app_with(MudPlugin::default())
}

fn spawn(app: &mut App, w: usize, h: usize, params: SimParams) -> Entity {
    let lattice = Lattice::grid(w, h).build().unwrap();
    app.world_mut()
        .spawn(MudSurface::new(lattice, params).unwrap())
        .id()
}

fn points(app: &App, e: Entity) -> &SurfacePoints {
    app.world().get::<SurfacePoints>(e).unwrap()
}

fn springs(app: &App, e: Entity) -> &SurfaceSprings {
    app.world().get::<SurfaceSprings>(e).unwrap()
}

fn steps(app: &App, e: Entity) -> u64 {
    app.world().get::<SurfaceClock>(e).unwrap().steps
}

fn health(app: &App, e: Entity) -> SurfaceHealth {
    app.world().get::<SurfaceHealth>(e).unwrap().clone()
}

#[test]
fn a_new_mud_surface_on_a_live_entity_rebuilds_its_state() {
    let mut app = app();
    let e = spawn(&mut app, 20, 16, quick(Kernel::Fast));
    run_fixed_steps(&mut app, 300);
    assert!(springs(&app, e).broken > 0);
    let other = Lattice::grid(9, 7).build().unwrap();
    let (n, s) = (other.point_count(), other.spring_count());
    app.world_mut()
        .entity_mut(e)
        .insert(MudSurface::new(other, quick(Kernel::Fast)).unwrap());
    assert_eq!(points(&app, e).len(), n, "rebuilt at once, by the hook");
    assert_eq!(springs(&app, e).len(), s);
    assert_eq!(springs(&app, e).broken, 0);
    assert_eq!(steps(&app, e), 0, "the clock starts over");
    run_fixed_steps(&mut app, 20);
    assert_eq!(steps(&app, e), 20);
    assert!(!health(&app, e).is_stopped());
}

#[test]
fn a_replaced_state_component_stops_the_surface_naming_the_array() {
    for kernel in [Kernel::Fast, Kernel::Plain] {
        let mut app = app();
        let e = spawn(&mut app, 16, 16, quick(kernel));
        run_fixed_steps(&mut app, 10);
        app.world_mut()
            .entity_mut(e)
            .insert(SurfacePoints::default());
        run_fixed_steps(&mut app, 5);
        let h = health(&app, e);
        let Some(StopReason::BrokenState(error)) = h.reason() else {
            panic!("{kernel:?}: stopped for a broken state, got {h:?}");
        };
        assert_eq!(error.array, "points.positions");
        assert_eq!((error.len, error.expected), (0, 256));
        assert_eq!(steps(&app, e), 10, "{kernel:?}: no step on a broken state");
        let log = app.world().resource::<Log>();
        assert!(log.diverged.is_empty(), "{kernel:?}: not a divergence");
        assert_eq!(log.stopped.len(), 1, "{kernel:?}: reported once");
        assert!(
            matches!(&log.stopped[0].reason, StopReason::BrokenState(e) if e.array == "points.positions"),
            "{:?}",
            log.stopped[0].reason
        );
        // A reset rebuilds the state and runs again.
        app.world_mut()
            .get_mut::<SurfaceControl>(e)
            .unwrap()
            .reset();
        run_fixed_steps(&mut app, 4);
        assert!(!health(&app, e).is_stopped(), "{kernel:?}");
        assert_eq!(
            steps(&app, e),
            4,
            "{kernel:?}: reset at the start of the first tick, then four steps"
        );
        assert_eq!(points(&app, e).len(), 256);
    }
}

#[test]
fn springs_from_another_surface_stop_this_one() {
    let mut app = app();
    let a = spawn(&mut app, 16, 16, quick(Kernel::Fast));
    let b = spawn(&mut app, 10, 10, quick(Kernel::Fast));
    run_fixed_steps(&mut app, 2);
    let foreign = springs(&app, b).clone();
    app.world_mut().entity_mut(a).insert(foreign);
    run_fixed_steps(&mut app, 2);
    let h = health(&app, a);
    assert!(
        matches!(h.reason(), Some(StopReason::BrokenState(e)) if e.array == "springs.ends"),
        "{h:?}"
    );
    assert_eq!(steps(&app, b), 4, "the other surface goes on");
}

#[test]
fn a_removed_state_component_is_rebuilt() {
    let mut app = app();
    let e = spawn(&mut app, 16, 12, quick(Kernel::Fast));
    run_fixed_steps(&mut app, 30);
    app.world_mut().entity_mut(e).remove::<SurfaceSprings>();
    run_fixed_steps(&mut app, 1);
    assert_eq!(
        springs(&app, e).len(),
        Lattice::grid_spring_count(16, 12).unwrap()
    );
    run_fixed_steps(&mut app, 10);
    assert!(!health(&app, e).is_stopped());
    assert!(steps(&app, e) >= 10, "stepping again after the rebuild");
    // Every other state component too.
    app.world_mut()
        .entity_mut(e)
        .remove::<(SurfaceClock, SurfaceHealth, SurfacePoints)>();
    run_fixed_steps(&mut app, 3);
    assert_eq!(points(&app, e).len(), 16 * 12);
    assert!(steps(&app, e) >= 1);
}

#[test]
fn despawning_a_surface_as_it_falls_asleep_does_not_panic() {
    // A game system that despawns every surface in the Finish set, unordered against the
    // plugin's sleep check, on the tick the check would put it to sleep.
    fn despawn_on_check(
        surfaces: Query<(Entity, &SurfaceClock)>,
        settings: Res<SleepSettings>,
        mut commands: Commands,
    ) {
        for (e, clock) in &surfaces {
            if (clock.steps + 1).is_multiple_of(settings.check_every) {
                commands.entity(e).despawn();
            }
        }
    }
    let mut app = app();
    app.insert_resource(SleepSettings {
        // Anything counts as settled: every check puts the surface to sleep.
        rest_tolerance: f32::INFINITY,
        kinetic_energy_per_point: f64::INFINITY,
        check_every: 4,
        ..SleepSettings::default()
    })
    .add_systems(FixedUpdate, despawn_on_check.in_set(MudSystems::Writeback));
    let es: Vec<_> = (0..4)
        .map(|_| spawn(&mut app, 8, 8, quick(Kernel::Fast)))
        .collect();
    run_fixed_steps(&mut app, 12);
    for e in es {
        assert!(app.world().get_entity(e).is_err(), "despawned");
    }
}

#[test]
fn a_rejected_set_params_neither_wakes_nor_restarts() {
    let mut app = app();
    app.insert_resource(SleepSettings {
        rest_tolerance: f32::INFINITY,
        kinetic_energy_per_point: f64::INFINITY,
        check_every: 2,
        ..SleepSettings::default()
    });
    let e = spawn(&mut app, 8, 8, quick(Kernel::Fast));
    run_fixed_steps(&mut app, 3);
    assert!(app.world().get::<Sleeping>(e).is_some(), "asleep");
    let bad = SimParams {
        alpha: f32::NAN,
        ..quick(Kernel::Fast)
    };
    let mut surface = app.world_mut().get_mut::<MudSurface>(e).unwrap();
    let error = surface.set_params(bad).unwrap_err();
    assert_eq!(error.field, "alpha");
    run_fixed_steps(&mut app, 3);
    assert!(app.world().get::<Sleeping>(e).is_some(), "still asleep");
    assert_eq!(steps(&app, e), 2);
    // Accepted parameters wake it.
    app.world_mut()
        .get_mut::<MudSurface>(e)
        .unwrap()
        .set_params(quick(Kernel::Plain))
        .unwrap();
    run_fixed_steps(&mut app, 1);
    assert!(app.world().get::<Sleeping>(e).is_none(), "woken");
    assert_eq!(steps(&app, e), 2, "woken at the end of the tick");
    run_fixed_steps(&mut app, 1);
    assert_eq!(steps(&app, e), 3, "and stepping from the next");
}

#[test]
fn a_rejected_set_params_does_not_restart_a_stopped_surface() {
    let mut app = app();
    let stiff = SimParams {
        stiffness: bevy_mudcrack::ValueRange::constant(1e4),
        dt: 0.08,
        ..SimParams::default()
    };
    let e = spawn(&mut app, 12, 12, stiff.clone());
    run_fixed_steps(&mut app, 3);
    assert!(health(&app, e).is_stopped());
    let bad = SimParams {
        dt: -1.0,
        ..stiff.clone()
    };
    assert!(
        app.world_mut()
            .get_mut::<MudSurface>(e)
            .unwrap()
            .set_params(bad)
            .is_err()
    );
    // Even a mutable access that changes nothing leaves it stopped.
    app.world_mut()
        .get_mut::<MudSurface>(e)
        .unwrap()
        .set_changed();
    run_fixed_steps(&mut app, 3);
    assert!(health(&app, e).is_stopped());
    assert_eq!(steps(&app, e), 0);
    assert_eq!(app.world().resource::<Log>().diverged.len(), 1);
    // A stable step restarts it (the drawn stiffness of 1e4 stays until a reset).
    app.world_mut()
        .get_mut::<MudSurface>(e)
        .unwrap()
        .set_params(SimParams { dt: 0.005, ..stiff })
        .unwrap();
    run_fixed_steps(&mut app, 3);
    assert!(!health(&app, e).is_stopped(), "{:?}", health(&app, e));
    assert_eq!(steps(&app, e), 3);
}

/// A surface's state just before a step that diverges.
struct Before {
    positions: Vec<Vec2>,
    velocities: Vec<Vec2>,
    rest_lengths: Vec<f32>,
    alive: Vec<bool>,
    broken: usize,
    steps: u64,
}

#[test]
fn a_diverged_step_is_taken_back_whole() {
    for kernel in [Kernel::Fast, Kernel::Plain] {
        let mut app = app();
        let e = spawn(&mut app, 24, 24, quick(kernel));
        // Past the first cracks, to a step after which a full check runs: the fast kernel
        // measures at its steps 0, 16, 32, …; the plain kernel checks after steps 15, 31, ….
        run_fixed_steps(&mut app, 300);
        assert!(springs(&app, e).broken > 0);
        let due = |s: u64| match kernel {
            Kernel::Fast => s.is_multiple_of(16),
            Kernel::Plain => (s + 1).is_multiple_of(16),
        };
        while !due(steps(&app, e)) {
            run_fixed_steps(&mut app, 1);
        }
        // Throw one point far away at a great (finite) speed: its springs break in the bad
        // step, and the energy check after it fails.
        let middle = 12 * 24 + 12;
        {
            let mut p = app.world_mut().get_mut::<SurfacePoints>(e).unwrap();
            p.positions_mut()[middle] += Vec2::new(3.0, 0.0);
            p.velocities_mut()[middle] = Vec2::new(1e15, 1e15);
        }
        let before = Before {
            positions: points(&app, e).positions.clone(),
            velocities: points(&app, e).velocities.clone(),
            rest_lengths: springs(&app, e).rest_lengths.clone(),
            alive: springs(&app, e).alive.clone(),
            broken: springs(&app, e).broken,
            steps: steps(&app, e),
        };
        let messages_before = app.world().resource::<Log>().broken.len();
        run_fixed_steps(&mut app, 1);

        let h = health(&app, e);
        assert!(h.divergence().is_some(), "{kernel:?}: stopped, {h:?}");
        assert_eq!(
            steps(&app, e),
            before.steps,
            "{kernel:?}: the step did not count"
        );
        let (p, s) = (points(&app, e), springs(&app, e));
        assert_eq!(p.positions, before.positions, "{kernel:?}: positions");
        assert_eq!(
            s.rest_lengths, before.rest_lengths,
            "{kernel:?}: rest lengths"
        );
        assert_eq!(s.alive, before.alive, "{kernel:?}: alive flags");
        assert_eq!(s.broken, before.broken, "{kernel:?}: broken count");
        match kernel {
            Kernel::Fast => assert!(p.velocities.iter().all(|v| *v == Vec2::ZERO)),
            _ => assert_eq!(p.velocities, before.velocities, "{kernel:?}: velocities"),
        }
        assert_eq!(
            app.world().resource::<Log>().broken.len(),
            messages_before,
            "{kernel:?}: no message for springs that broke in the step taken back"
        );
    }
}

#[test]
fn a_relaxation_that_finds_no_equilibrium_stops_the_surface() {
    // A tolerance far below f64 rounding: the first relaxation stops above it (its line search
    // finds no lower energy), so the step is undone and the surface stops with that reason.
    let quasistatic = |tolerance| SimParams {
        scheme: Scheme::Quasistatic { tolerance },
        ..quick(Kernel::Fast)
    };
    let mut app = app();
    let e = spawn(&mut app, 12, 12, quasistatic(1e-30));
    // The plugin cuts a relaxation after 1 ms of a tick (`StepBudget::avalanche_time_per_tick`):
    // this one reaches Newton's iteration cap some ticks later, and the tick it stops in is
    // undone, back to the state that tick began with.
    let mut ticks = 0;
    let (mut positions, mut rest_lengths);
    loop {
        positions = points(&app, e).positions.clone();
        rest_lengths = springs(&app, e).rest_lengths.clone();
        run_fixed_steps(&mut app, 1);
        ticks += 1;
        assert!(ticks < 100_000, "the surface never stopped");
        if health(&app, e).divergence().is_some() {
            break;
        }
    }
    let h = health(&app, e);
    let reason = h.divergence().expect("stopped").to_string();
    assert!(
        reason.starts_with("the relaxation found no equilibrium: its force residual stopped at"),
        "{reason}"
    );
    assert!(reason.contains("above the tolerance 1e-30"), "{reason}");
    assert_eq!(steps(&app, e), 0, "the step did not count");
    assert_eq!(points(&app, e).positions, positions);
    assert_eq!(springs(&app, e).rest_lengths, rest_lengths);
    assert_eq!(app.world().resource::<Log>().diverged.len(), 1);
    // Stopped means stopped: later ticks leave it as it is.
    run_fixed_steps(&mut app, 5);
    assert_eq!(steps(&app, e), 0);

    // At a tolerance f64 can reach, the same surface relaxes and runs on.
    let mut app = self::app();
    let e = spawn(&mut app, 12, 12, quasistatic(1e-9));
    let mut ticks = 0;
    while steps(&app, e) < 5 {
        run_fixed_steps(&mut app, 1);
        ticks += 1;
        assert!(ticks < 100_000, "the surface stopped stepping");
        assert!(
            health(&app, e).divergence().is_none(),
            "{:?}",
            health(&app, e)
        );
    }
}

#[test]
fn the_fast_kernel_honours_one_rest_length_edited_by_hand() {
    let mut app = app();
    let e = spawn(&mut app, 20, 20, SimParams::default());
    run_fixed_steps(&mut app, 3);
    let i = 400;
    let edited = springs(&app, e).rest_lengths[i] * 1.01;
    app.world_mut()
        .get_mut::<SurfaceSprings>(e)
        .unwrap()
        .rest_lengths_mut()[i] = edited;
    run_fixed_steps(&mut app, 1);
    let s = springs(&app, e);
    let p = SimParams::default();
    let expected = edited + p.dt * p.shrink_rate * (s.target_lengths[i] - edited);
    assert_eq!(s.rest_lengths[i], expected, "shrunk from the edited value");
    assert_ne!(s.rest_lengths[i], s.rest_lengths[i + 1]);
}

#[test]
fn kill_keeps_the_broken_count_and_refuses_a_bad_index() {
    let mut app = app();
    let e = spawn(&mut app, 10, 10, SimParams::default());
    let mut s = app.world_mut().get_mut::<SurfaceSprings>(e).unwrap();
    assert_eq!(s.kill(5), Ok(true));
    assert_eq!(s.kill(5), Ok(false), "already dead");
    let len = s.len();
    let error = s.kill(len).unwrap_err();
    assert_eq!((error.index, error.len), (len, len));
    assert_eq!(s.broken, 1);
    run_fixed_steps(&mut app, 5);
    assert!(!springs(&app, e).alive[5], "never simulated again");
}

#[test]
fn substeps_are_capped_and_an_auto_step_past_the_cap_is_refused() {
    let over = SimParams {
        substeps: Substeps::Fixed(MAX_SUBSTEPS + 1),
        ..SimParams::default()
    };
    let error = over.validate().unwrap_err();
    assert_eq!(error.field, "substeps");
    assert!(error.to_string().contains("1024"), "{error}");
    assert!(
        SimParams {
            substeps: Substeps::Fixed(MAX_SUBSTEPS),
            ..SimParams::default()
        }
        .validate()
        .is_ok()
    );
    assert_eq!(
        SimParams {
            substeps: Substeps::Fixed(u32::MAX),
            ..SimParams::default()
        }
        .validate()
        .unwrap_err()
        .field,
        "substeps"
    );
    // Automatic substeps that would need about 10 000: refused, not run.
    let mut surface = Surface::new(
        Lattice::grid(8, 8).build().unwrap(),
        SimParams {
            stiffness: bevy_mudcrack::ValueRange::constant(1e4),
            dt: 80.0,
            substeps: Substeps::Auto,
            ..SimParams::default()
        },
    )
    .unwrap();
    let divergence = surface.try_step().unwrap_err();
    assert_eq!(divergence.substeps, MAX_SUBSTEPS, "{divergence}");
    assert_eq!(surface.steps, 0);
}

/// A quasistatic avalanche split across calls ends in the same state as one run whole, with or
/// without a substrate whose tethers slip and detach between the relaxations.
#[test]
fn the_relaxation_budget_does_not_change_the_result() {
    for substrate in [
        Substrate::NONE,
        Substrate {
            stiffness: 0.05,
            slip_force: 0.004,
            detach_distance: 0.15,
        },
    ] {
        budget_does_not_change_the_result(substrate);
    }
}

fn budget_does_not_change_the_result(substrate: Substrate) {
    let run = |budget: u32| {
        let params = SimParams {
            scheme: Scheme::Quasistatic { tolerance: 1e-6 },
            alpha: 0.8,
            shrink_rate: 0.5,
            dt: 0.5,
            relaxation_budget: budget,
            substrate,
            ..SimParams::default()
        };
        let mut surface = Surface::new(Lattice::grid(12, 12).build().unwrap(), params).unwrap();
        let (mut calls, mut most) = (0u32, 0u32);
        while surface.steps < 12 {
            let info = surface.try_step().unwrap();
            assert!(
                info.relaxations <= budget,
                "{} > {budget}",
                info.relaxations
            );
            most = most.max(info.relaxations);
            calls += 1;
        }
        (surface, calls, most)
    };
    let (whole, whole_calls, most) = run(10_000);
    assert!(whole.springs().broken > 0, "the test must break springs");
    assert!(most > 2, "an avalanche of several relaxations happened");
    assert_eq!(whole_calls, 12);
    for budget in [1, 2, 3] {
        let (split, calls, _) = run(budget);
        assert!(calls > whole_calls, "budget {budget}: the step was split");
        assert_eq!(
            split.springs().alive,
            whole.springs().alive,
            "budget {budget}"
        );
        assert_eq!(
            split.points().positions,
            whole.points().positions,
            "budget {budget}"
        );
        assert_eq!(
            split.points().anchors,
            whole.points().anchors,
            "budget {budget}"
        );
        assert_eq!(
            split.points().tethered,
            whole.points().tethered,
            "budget {budget}"
        );
        assert_eq!(split.time, whole.time);
    }
    if substrate.is_active() {
        let held = whole.points().tethered.iter().filter(|&&t| t).count();
        let free = whole.points().fixed.iter().filter(|&&f| !f).count();
        assert!(held < free, "some tethers detached");
        let slid = (0..whole.points().len())
            .filter(|&i| whole.points().tethered[i])
            .any(|i| whole.points().anchors[i] != whole.lattice().positions()[i]);
        assert!(slid, "some anchors slid");
    }
}

#[test]
fn a_frame_budget_takes_surfaces_in_turn_without_changing_their_results() {
    let run = |budget: Option<std::time::Duration>| {
        let mut app = app_with(MudPlugin {
            max_time_per_frame: budget,
            ..MudPlugin::default()
        });
        let es: Vec<_> = (0..4)
            .map(|i| {
                spawn(
                    &mut app,
                    16,
                    16,
                    SimParams {
                        seed: i,
                        ..quick(Kernel::Fast)
                    },
                )
            })
            .collect();
        (app, es)
    };
    // A budget of 1 ns: after its first step, each surface costs more than that, so each frame
    // steps one surface (the first of every frame always steps).
    let (mut budgeted, es) = run(Some(std::time::Duration::from_nanos(1)));
    run_fixed_steps(&mut budgeted, 200);
    let counts: Vec<u64> = es.iter().map(|&e| steps(&budgeted, e)).collect();
    let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
    assert!(hi - lo <= 1, "in turn: {counts:?}");
    assert!(counts.iter().sum::<u64>() <= 200 + 4, "{counts:?}");
    assert!(*lo >= 45, "every surface moves on: {counts:?}");
    // The same number of steps without a budget gives the same bits.
    let (mut free, free_es) = run(None);
    for (&e, &f) in es.iter().zip(&free_es) {
        let want = steps(&budgeted, e);
        while steps(&free, f) < want {
            // Step only this surface: pause the others.
            for &g in &free_es {
                let mut control = free.world_mut().get_mut::<SurfaceControl>(g).unwrap();
                if g == f {
                    control.resume();
                } else {
                    control.pause();
                }
            }
            run_fixed_steps(&mut free, 1);
        }
        assert_eq!(points(&free, f).positions, points(&budgeted, e).positions);
        assert_eq!(springs(&free, f).alive, springs(&budgeted, e).alive);
    }
}
