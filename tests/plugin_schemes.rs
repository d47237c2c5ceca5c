//! The plugin runs every scheme, stops a diverging surface before a NaN reaches its positions,
//! reports it once, and keeps the rest of the world running.

use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::model::{Kernel, Scheme, Substeps, Substrate};
use bevy_mudcrack::plugin::{SurfaceDiverged, SurfaceHealth};
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::{Surface, ValueRange};

#[derive(Resource, Default)]
struct Reports(Vec<SurfaceDiverged>);

fn listen(mut reader: MessageReader<SurfaceDiverged>, mut reports: ResMut<Reports>) {
    reports.0.extend(reader.read().cloned());
}

fn app() -> App {
    let mut app = headless_app(MudPlugin::default());
    app.init_resource::<Reports>()
        .add_systems(FixedUpdate, listen.after(MudSystems::Writeback));
    app
}

fn spawn(app: &mut App, n: usize, params: SimParams) -> Entity {
    let lattice = Lattice::grid(n, n).build().unwrap();
    app.world_mut()
        .spawn(MudSurface::new(lattice, params).unwrap())
        .id()
}

/// k = 1e4, m = 1: the stable step is about 0.008, so Δt = 0.08 is about 10× too long.
fn stiff(substeps: Substeps) -> SimParams {
    SimParams {
        stiffness: ValueRange::constant(1e4),
        dt: 0.08,
        substeps,
        ..SimParams::default()
    }
}

fn health(app: &App, e: Entity) -> SurfaceHealth {
    app.world().get::<SurfaceHealth>(e).unwrap().clone()
}

fn steps(app: &App, e: Entity) -> u64 {
    app.world().get::<SurfaceClock>(e).unwrap().steps
}

#[test]
fn a_step_ten_times_too_long_is_stopped_and_reported_once() {
    let mut app = app();
    let bad = spawn(&mut app, 20, stiff(Substeps::Fixed(1)));
    let good = spawn(&mut app, 20, SimParams::default());
    let start = app
        .world()
        .get::<SurfacePoints>(bad)
        .unwrap()
        .positions
        .clone();
    run_fixed_steps(&mut app, 50);

    let h = health(&app, bad);
    let reason = h.divergence().expect("stopped").to_string();
    assert!(
        reason.contains("stable step") && reason.contains("substeps auto"),
        "{reason}"
    );
    assert_eq!(steps(&app, bad), 0, "refused before its first step");
    assert_eq!(
        app.world().get::<SurfacePoints>(bad).unwrap().positions,
        start
    );
    let reports = &app.world().resource::<Reports>().0;
    assert_eq!(reports.len(), 1, "reported once");
    assert_eq!(reports[0].surface, bad);
    assert_eq!(reports[0].reason, reason);
    // The game and the other surface go on.
    assert_eq!(steps(&app, good), 50);
    assert!(!health(&app, good).is_stopped());

    // New parameters run it again.
    let mut surface = app.world_mut().get_mut::<MudSurface>(bad).unwrap();
    let fixed = SimParams {
        substeps: Substeps::Auto,
        ..surface.params().clone()
    };
    surface.set_params(fixed).unwrap();
    run_fixed_steps(&mut app, 20);
    assert!(!health(&app, bad).is_stopped());
    assert_eq!(steps(&app, bad), 20);
}

#[test]
fn auto_substeps_run_the_stiff_surface_stably() {
    let mut app = app();
    let e = spawn(&mut app, 20, stiff(Substeps::Auto));
    run_fixed_steps(&mut app, 100);
    assert!(!health(&app, e).is_stopped());
    assert_eq!(steps(&app, e), 100);
    let points = app.world().get::<SurfacePoints>(e).unwrap();
    assert!(points.positions.iter().all(|p| p.is_finite()));
    assert!(app.world().resource::<Reports>().0.is_empty());
}

#[test]
fn the_plugin_runs_each_scheme_as_the_model_does() {
    const STEPS: u64 = 250;
    for params in [
        SimParams {
            scheme: Scheme::Exact {
                damping_per_second: 0.5,
            },
            ..SimParams::default()
        },
        SimParams {
            scheme: Scheme::Quasistatic { tolerance: 1e-4 },
            dt: 2.0,
            ..SimParams::default()
        },
        SimParams {
            substeps: Substeps::Fixed(3),
            ..SimParams::default()
        },
        // A substrate: the plain passes with the tethers' pass.
        SimParams {
            substrate: Substrate {
                stiffness: 0.05,
                slip_force: 0.02,
                detach_distance: 0.5,
            },
            dt: 0.05,
            alpha: 0.7,
            damping: 0.99,
            shrink_rate: 0.1,
            ..SimParams::default()
        },
    ] {
        let mut app = app();
        let e = spawn(&mut app, 16, params.clone());
        let mut model =
            Surface::new(Lattice::grid(16, 16).build().unwrap(), params.clone()).unwrap();
        // Past the first breaks (near step 160 with the default parameters), so the alive
        // flags compared are not all `true`.
        // Ticks until the clock reads STEPS: a quasistatic avalanche longer than the plugin's
        // time bound per tick (`StepBudget::avalanche_time_per_tick`) takes several.
        let mut ticks = 0;
        while steps(&app, e) < STEPS {
            run_fixed_steps(&mut app, 1);
            ticks += 1;
            assert!(
                ticks <= 100 * STEPS,
                "{:?}: the clock stopped",
                params.scheme
            );
        }
        for _ in 0..STEPS {
            model.try_step().unwrap();
        }
        assert!(model.springs().broken > 0, "{params:?}: springs broke");
        let points = app.world().get::<SurfacePoints>(e).unwrap();
        assert_eq!(
            points.positions,
            model.points().positions,
            "{:?}",
            params.scheme
        );
        let springs = app.world().get::<SurfaceSprings>(e).unwrap();
        assert_eq!(springs.alive, model.springs().alive, "{:?}", params.scheme);
        assert_eq!(springs.broken, model.springs().broken);
        assert_eq!(steps(&app, e), STEPS);
    }
}

#[test]
fn a_state_turning_non_finite_is_undone_and_stopped() {
    let mut app = app();
    let e = spawn(&mut app, 24, SimParams::default());
    run_fixed_steps(&mut app, 10);
    // Something outside the model poisons a velocity.
    app.world_mut()
        .get_mut::<SurfacePoints>(e)
        .unwrap()
        .velocities_mut()[30]
        .x = f32::NAN;
    let before = app
        .world()
        .get::<SurfacePoints>(e)
        .unwrap()
        .positions
        .clone();
    run_fixed_steps(&mut app, 5);

    let points = app.world().get::<SurfacePoints>(e).unwrap();
    assert!(
        points.positions.iter().all(|p| p.is_finite()),
        "no NaN reaches positions"
    );
    assert_eq!(points.positions, before, "the bad step was undone");
    assert!(health(&app, e).is_stopped());
    assert_eq!(steps(&app, e), 10);
    assert_eq!(app.world().resource::<Reports>().0.len(), 1);

    // A reset runs it again.
    app.world_mut()
        .get_mut::<SurfaceControl>(e)
        .unwrap()
        .reset();
    run_fixed_steps(&mut app, 3);
    assert!(!health(&app, e).is_stopped());
    assert_eq!(
        steps(&app, e),
        3,
        "reset at the start of the first tick, then three steps"
    );
}

#[test]
fn energy_pumped_in_from_outside_is_caught_by_the_next_full_check() {
    use bevy_mudcrack::model::DivergenceCause;
    use bevy_mudcrack::model::fast::ENERGY_EVERY;
    // Both kernels: the fast one measures the energy in its own step, the plain one in a pass.
    for kernel in [Kernel::Fast, Kernel::Plain] {
        let mut app = app();
        let e = spawn(
            &mut app,
            24,
            SimParams {
                kernel,
                ..SimParams::default()
            },
        );
        run_fixed_steps(&mut app, 5);
        // Something outside the model throws every point at a great (finite) speed.
        for v in app
            .world_mut()
            .get_mut::<SurfacePoints>(e)
            .unwrap()
            .velocities_mut()
        {
            *v = Vec2::new(1e6, -1e6);
        }
        run_fixed_steps(&mut app, ENERGY_EVERY);
        let health = health(&app, e);
        let divergence = health
            .divergence()
            .expect("stopped within one check period");
        assert!(
            matches!(divergence.cause, DivergenceCause::EnergyGrowth { .. }),
            "{kernel:?}: {divergence}"
        );
        assert!(steps(&app, e) < 5 + ENERGY_EVERY, "{kernel:?}");
        let points = app.world().get::<SurfacePoints>(e).unwrap();
        match kernel {
            // The fast kernel keeps no copy of the velocities: it stops at rest.
            Kernel::Fast => assert!(points.velocities.iter().all(|v| *v == Vec2::ZERO)),
            // The plain kernel puts back the velocities from before the bad step.
            Kernel::Plain => assert!(
                points.velocities.iter().all(|v| v.is_finite())
                    && points.velocities.iter().any(|v| *v != Vec2::ZERO)
            ),
        }
        assert_eq!(app.world().resource::<Reports>().0.len(), 1, "{kernel:?}");
    }
}
