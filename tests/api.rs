//! The game-facing API: reflection (as an inspector edits a surface), entity events and
//! messages, Bevy diagnostics, and the deprecated names kept for one release.

use bevy::diagnostic::{DiagnosticPath, DiagnosticsPlugin, DiagnosticsStore};
use bevy::ecs::reflect::ReflectComponent;
use bevy::prelude::*;
use bevy::reflect::{GetPath, ReflectMut};
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::prelude::*;

fn spawn(app: &mut App, n: usize, params: SimParams) -> Entity {
    let lattice = Lattice::grid(n, n).build().unwrap();
    app.world_mut()
        .spawn(MudSurface::new(lattice, params).unwrap())
        .id()
}

/// Fast drying: springs break within a few dozen steps.
fn cracking() -> SimParams {
    SimParams {
        seed: 3,
        shrink_rate: 0.5,
        ..SimParams::default()
    }
}

/// Sets `path` of the surface's `MudSurface` through `ReflectComponent`, as an inspector would.
fn edit_through_reflection(app: &mut App, entity: Entity, path: &str, value: f32) {
    let registry = app.world().resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let registration = registry
        .get_with_type_path("bevy_mudcrack::plugin::components::MudSurface")
        .or_else(|| registry.get(std::any::TypeId::of::<MudSurface>()))
        .expect("MudSurface is registered");
    let reflect_component = registration
        .data::<ReflectComponent>()
        .expect("ReflectComponent");
    let mut entity_mut = app.world_mut().entity_mut(entity);
    let mut reflected = reflect_component
        .reflect_mut(&mut entity_mut)
        .expect("the entity has a MudSurface");
    assert!(
        matches!(reflected.reflect_mut(), ReflectMut::Struct(_)),
        "MudSurface reflects as a struct"
    );
    *reflected
        .path_mut::<f32>(path)
        .unwrap_or_else(|e| panic!("{path}: {e}")) = value;
}

#[test]
fn parameters_edited_through_reflection_apply_and_bad_ones_are_refused() {
    let mut app = headless_app(MudPlugin::default());
    let e = spawn(&mut app, 12, SimParams::default());
    run_fixed_steps(&mut app, 2);

    edit_through_reflection(&mut app, e, "params.alpha", 0.8);
    run_fixed_steps(&mut app, 1);
    let surface = app.world().get::<MudSurface>(e).unwrap();
    assert_eq!(surface.params().alpha, 0.8);
    // α lives in the per-spring target lengths too: the edit reached them.
    let springs = app.world().get::<SurfaceSprings>(e).unwrap();
    assert_eq!(
        springs.target_lengths[0],
        0.8 * springs.initial_lengths[0],
        "the accepted edit applies as set_params would"
    );

    // α must lie in (0, 1]: the edit is refused and the accepted value put back.
    edit_through_reflection(&mut app, e, "params.alpha", -2.0);
    run_fixed_steps(&mut app, 1);
    assert_eq!(
        app.world().get::<MudSurface>(e).unwrap().params().alpha,
        0.8
    );
    assert!(!app.world().get::<SurfaceHealth>(e).unwrap().is_stopped());
    assert_eq!(app.world().get::<SurfaceClock>(e).unwrap().steps, 4);
}

#[test]
fn every_game_facing_type_is_registered() {
    let app = headless_app(MudPlugin::default());
    let registry = app.world().resource::<AppTypeRegistry>().read();
    for (name, id) in [
        ("MudSurface", std::any::TypeId::of::<MudSurface>()),
        ("SurfaceClock", std::any::TypeId::of::<SurfaceClock>()),
        ("SurfaceControl", std::any::TypeId::of::<SurfaceControl>()),
        ("SurfaceHealth", std::any::TypeId::of::<SurfaceHealth>()),
        ("SurfacePoints", std::any::TypeId::of::<SurfacePoints>()),
        ("SurfaceSprings", std::any::TypeId::of::<SurfaceSprings>()),
        ("Sleeping", std::any::TypeId::of::<Sleeping>()),
    ] {
        let registration = registry
            .get(id)
            .unwrap_or_else(|| panic!("{name} registered"));
        assert!(
            registration.data::<ReflectComponent>().is_some(),
            "{name} reflects as a component"
        );
    }
    for (name, id) in [
        ("SleepSettings", std::any::TypeId::of::<SleepSettings>()),
        ("StepBudget", std::any::TypeId::of::<StepBudget>()),
        (
            "SimulationTotals",
            std::any::TypeId::of::<SimulationTotals>(),
        ),
        ("BandThreads", std::any::TypeId::of::<BandThreads>()),
    ] {
        let registration = registry
            .get(id)
            .unwrap_or_else(|| panic!("{name} registered"));
        assert!(
            registration.data::<ReflectResource>().is_some(),
            "{name} reflects as a resource"
        );
    }
    for id in [
        std::any::TypeId::of::<SimParams>(),
        std::any::TypeId::of::<SpringBroken>(),
        std::any::TypeId::of::<CracksFormed>(),
        std::any::TypeId::of::<SurfaceDiverged>(),
    ] {
        assert!(registry.get(id).is_some());
    }
}

/// Every spring that broke, as the `CracksFormed` observer on the surface saw them.
#[derive(Resource, Default)]
struct Observed(Vec<u32>, usize);

/// And as the `SpringBroken` messages told them, with their surface.
#[derive(Resource, Default)]
struct Messaged(Vec<(Entity, u32)>);

impl Messaged {
    /// The springs the messages gave for `surface`, sorted.
    fn of(&self, surface: Entity) -> Vec<u32> {
        let mut springs: Vec<u32> = (self.0.iter())
            .filter(|(e, _)| *e == surface)
            .map(|&(_, s)| s)
            .collect();
        springs.sort_unstable();
        springs
    }
}

fn read_broken(mut reader: MessageReader<SpringBroken>, mut seen: ResMut<Messaged>) {
    seen.0.extend(reader.read().map(|m| (m.surface, m.spring)));
}

#[test]
fn cracks_formed_reaches_observers_on_the_surface_once_per_cracking_step() {
    let mut app = headless_app(MudPlugin::default());
    app.init_resource::<Observed>()
        .init_resource::<Messaged>()
        .add_systems(FixedUpdate, read_broken.after(MudSystems::Writeback));
    let e = spawn(&mut app, 16, cracking());
    let other = spawn(
        &mut app,
        16,
        SimParams {
            seed: 4,
            ..cracking()
        },
    );
    app.world_mut().entity_mut(e).observe(
        |cracks: On<CracksFormed>, mut seen: ResMut<Observed>| {
            assert_eq!(cracks.springs.len(), cracks.local_positions.len());
            assert!(!cracks.springs.is_empty());
            seen.0.extend(&cracks.springs);
            seen.1 += 1;
        },
    );
    run_fixed_steps(&mut app, 80);
    let broken = app.world().get::<SurfaceSprings>(e).unwrap().broken;
    let other_broken = app.world().get::<SurfaceSprings>(other).unwrap().broken;
    assert!(broken > 0 && other_broken > 0, "both surfaces cracked");
    let observed = app.world().resource::<Observed>();
    assert_eq!(
        observed.0.len(),
        broken,
        "every break of this surface, none of the other"
    );
    assert!(observed.1 >= 1 && observed.1 <= 80);
    let messaged = app.world().resource::<Messaged>();
    assert_eq!(messaged.0.len(), broken + other_broken);
    assert_eq!(messaged.of(other).len(), other_broken);
    // The observer saw this surface's breaks, each once, as its messages gave them.
    let mut by_event = observed.0.clone();
    by_event.sort_unstable();
    assert_eq!(by_event, messaged.of(e));
    assert_ne!(by_event, messaged.of(other));
}

#[derive(Resource, Default)]
struct SleepLog(Vec<&'static str>);

fn log_sleep(
    mut settled: MessageReader<SurfaceSettled>,
    mut woke: MessageReader<SurfaceWoke>,
    mut log: ResMut<SleepLog>,
) {
    log.0.extend(settled.read().map(|_| "settled"));
    log.0.extend(woke.read().map(|_| "woke"));
}

#[test]
fn settling_and_waking_send_messages() {
    let mut app = headless_app(MudPlugin::default());
    app.init_resource::<SleepLog>()
        .add_systems(FixedUpdate, log_sleep.after(MudSystems::Writeback));
    // α = 1: nothing shrinks or moves, so the surface settles at its first check.
    let e = spawn(
        &mut app,
        10,
        SimParams {
            alpha: 1.0,
            ..default()
        },
    );
    run_fixed_steps(&mut app, 40);
    assert!(app.world().get::<Sleeping>(e).is_some());
    assert_eq!(app.world().resource::<SleepLog>().0, ["settled"]);
    app.world_mut().get_mut::<SurfaceControl>(e).unwrap().wake();
    run_fixed_steps(&mut app, 2);
    assert!(app.world().get::<Sleeping>(e).is_none());
    assert_eq!(app.world().resource::<SleepLog>().0, ["settled", "woke"]);
}

#[test]
fn diagnostics_report_rates_and_spring_counts() {
    let mut app = headless_app(MudPlugin::default());
    app.add_plugins((DiagnosticsPlugin, MudDiagnosticsPlugin));
    let e = spawn(&mut app, 16, cracking());
    run_fixed_steps(&mut app, 60);
    let springs = app.world().get::<SurfaceSprings>(e).unwrap();
    let (live, broken) = (springs.live() as f64, springs.broken as f64);
    assert!(broken > 0.0);
    let store = app.world().resource::<DiagnosticsStore>();
    let value = |path: &DiagnosticPath| {
        store
            .get(path)
            .and_then(|d| d.value())
            .unwrap_or_else(|| panic!("{path:?} measured"))
    };
    assert_eq!(value(&MudDiagnosticsPlugin::LIVE_SPRINGS), live);
    assert_eq!(value(&MudDiagnosticsPlugin::BROKEN_SPRINGS), broken);
    // One step per update: the rate is one step per frame time (fixed frames of 1/64 s).
    let steps_per_second = value(&MudDiagnosticsPlugin::STEPS_PER_SECOND);
    assert!(steps_per_second > 0.0, "{steps_per_second}");
    assert!(value(&MudDiagnosticsPlugin::SPRING_UPDATES_PER_SECOND) > steps_per_second);
    assert!(value(&MudDiagnosticsPlugin::SIMULATION_MS_PER_FRAME) > 0.0);
    let totals = app.world().resource::<SimulationTotals>();
    assert_eq!(totals.steps, 60);
}

#[test]
#[allow(deprecated)]
fn the_deprecated_simulation_time_name_is_the_same_path() {
    assert_eq!(
        MudDiagnosticsPlugin::SIMULATION_TIME_PER_FRAME,
        MudDiagnosticsPlugin::SIMULATION_MS_PER_FRAME
    );
    assert_eq!(
        MudDiagnosticsPlugin::SIMULATION_MS_PER_FRAME.as_str(),
        "mudcrack/simulation_ms_per_frame"
    );
}
