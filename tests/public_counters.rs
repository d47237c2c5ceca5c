//! The plugin's public counters (the `SimulationTotals` resource, each surface's `SurfaceClock`)
//! may be set to anything by a game, an inspector or the remote protocol: the plugin never
//! panics on them, in builds with overflow checks too (the tests' profile).

use std::time::Duration;

use bevy::diagnostic::DiagnosticsPlugin;
use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::prelude::*;

/// A headless app with the diagnostics plugins and one small surface.
fn app_with_surface() -> (App, Entity) {
    let mut app = headless_app(MudPlugin::default());
    app.add_plugins((DiagnosticsPlugin, MudDiagnosticsPlugin));
    let lattice = Lattice::grid(16, 16).build().unwrap();
    let mud = app
        .world_mut()
        .spawn(MudSurface::new(lattice, SimParams::default()).unwrap())
        .id();
    (app, mud)
}

/// A game resets the totals: the diagnostics count again from zero (before: "attempt to
/// subtract with overflow" in `MudDiagnosticsPlugin`'s measurement).
#[test]
fn resetting_the_totals_leaves_the_diagnostics_counting() {
    let (mut app, mud) = app_with_surface();
    run_fixed_steps(&mut app, 5);
    assert_eq!(app.world().resource::<SimulationTotals>().steps, 5);
    *app.world_mut().resource_mut::<SimulationTotals>() = SimulationTotals::default();
    run_fixed_steps(&mut app, 3);
    assert_eq!(app.world().resource::<SimulationTotals>().steps, 3);
    assert_eq!(app.world().get::<SurfaceClock>(mud).unwrap().steps, 8);
}

/// Counters at their largest values stay there instead of overflowing (before: "overflow when
/// adding durations" for `busy`, in any build; "attempt to add with overflow" for the step
/// counts with overflow checks), and the surface goes on stepping.
#[test]
fn counters_at_their_largest_values_saturate() {
    let (mut app, mud) = app_with_surface();
    run_fixed_steps(&mut app, 1);
    {
        let mut totals = app.world_mut().resource_mut::<SimulationTotals>();
        totals.steps = u64::MAX;
        totals.spring_updates = u64::MAX;
        totals.busy = Duration::MAX;
    }
    app.world_mut().get_mut::<SurfaceClock>(mud).unwrap().steps = u64::MAX;
    let before = app.world().get::<SurfaceClock>(mud).unwrap().time;
    run_fixed_steps(&mut app, 2);
    let totals = app.world().resource::<SimulationTotals>();
    assert_eq!(
        (totals.steps, totals.spring_updates, totals.busy),
        (u64::MAX, u64::MAX, Duration::MAX)
    );
    let clock = app.world().get::<SurfaceClock>(mud).unwrap();
    assert_eq!(clock.steps, u64::MAX);
    assert!(clock.time > before, "the surface stopped stepping");
    assert!(!app.world().get::<SurfaceHealth>(mud).unwrap().is_stopped());
}
