//! The remote protocol (and any other reflection: an inspector, a scene) is outside data like a
//! save file: a headless app driven through the remote protocol's component and resource
//! methods, called in-process with JSON values (no network, no HTTP server), with hostile values.
//! The methods are `remote_protocol`'s line-by-line copies of `bevy_remote`'s (its module doc says
//! why the crate itself is not a dependency).

use bevy::ecs::reflect::{AppTypeRegistry, ReflectComponent, ReflectResource};
use bevy::ecs::system::In;
use bevy::prelude::*;
use bevy::reflect::serde::{ReflectSerializer, TypedReflectDeserializer};
use bevy::reflect::{FromReflect, GetPath, PartialReflect, TypePath};
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::model::{Substeps, Substrate};
use bevy_mudcrack::plugin::{
    MudDiagnosticsPlugin, ParamsRefused, SimulationTotals, Sleeping, SurfaceDiverged,
    SurfaceStopped,
};
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::{StopReason, Surface};
use serde::de::DeserializeSeed;
use serde_json::{Value, json};

mod common;
mod remote_protocol;
use common::{quick, settled};
use remote_protocol::{
    BrpResult, entity_from_json, entity_json, process_remote_get_components_request,
    process_remote_get_resources_request, process_remote_insert_components_request,
    process_remote_insert_resources_request, process_remote_mutate_components_request,
    process_remote_mutate_resources_request, process_remote_spawn_entity_request,
};

#[derive(Resource, Default)]
struct Log {
    refused: Vec<ParamsRefused>,
    stopped: Vec<SurfaceStopped>,
    diverged: Vec<SurfaceDiverged>,
}

fn listen(
    mut refused: MessageReader<ParamsRefused>,
    mut stopped: MessageReader<SurfaceStopped>,
    mut diverged: MessageReader<SurfaceDiverged>,
    mut log: ResMut<Log>,
) {
    log.refused.extend(refused.read().cloned());
    log.stopped.extend(stopped.read().cloned());
    log.diverged.extend(diverged.read().cloned());
}

fn app() -> App {
    let mut app = headless_app(MudPlugin::default());
    app.init_resource::<Log>()
        .add_systems(FixedUpdate, listen.after(MudSystems::Writeback));
    app
}

fn spawn(app: &mut App, w: usize, h: usize, params: SimParams) -> Entity {
    let lattice = Lattice::grid(w, h).build().unwrap();
    app.world_mut()
        .spawn(MudSurface::new(lattice, params).unwrap())
        .id()
}

/// A surface asleep after its first sleep check.
fn sleeper(app: &mut App) -> Entity {
    let e = spawn(app, 6, 6, settled());
    run_fixed_steps(app, 40);
    assert!(app.world().get::<Sleeping>(e).is_some(), "asleep");
    e
}

/// Calls one remote-protocol method with `params`, as the protocol's server would.
fn call<M>(
    app: &mut App,
    method: impl IntoSystem<In<Option<Value>>, BrpResult, M> + 'static,
    params: Value,
) -> BrpResult {
    app.world_mut()
        .run_system_cached_with(method, Some(params))
        .expect("the method runs")
}

fn path<T: TypePath>() -> &'static str {
    T::type_path()
}

/// The JSON of component `T` of `e`, read remotely.
fn read<T: TypePath>(app: &mut App, e: Entity) -> Value {
    let got = call(
        app,
        process_remote_get_components_request,
        json!({ "entity": entity_json(e), "components": [path::<T>()], "strict": true }),
    )
    .unwrap_or_else(|err| panic!("{} reads: {err:?}", path::<T>()));
    // Strict answers are the map of components itself.
    got[path::<T>()].clone()
}

fn mutate<T: TypePath>(app: &mut App, e: Entity, field: &str, value: Value) -> BrpResult {
    call(
        app,
        process_remote_mutate_components_request,
        json!({ "entity": entity_json(e), "component": path::<T>(), "path": field, "value": value }),
    )
}

fn params(app: &App, e: Entity) -> SimParams {
    app.world().get::<MudSurface>(e).unwrap().params().clone()
}

fn clock(app: &App, e: Entity) -> SurfaceClock {
    *app.world().get::<SurfaceClock>(e).unwrap()
}

fn health(app: &App, e: Entity) -> SurfaceHealth {
    app.world().get::<SurfaceHealth>(e).unwrap().clone()
}

#[test]
fn a_sleeping_surface_refuses_a_negative_dt_written_remotely() {
    let mut app = app();
    let e = sleeper(&mut app);
    let before = clock(&app, e);
    mutate::<MudSurface>(&mut app, e, ".params.dt", json!(-1.0)).unwrap();
    run_fixed_steps(&mut app, 100);
    assert_eq!(params(&app, e).dt, SimParams::default().dt, "put back");
    assert_eq!(clock(&app, e), before, "still asleep, its clock as it was");
    assert!(app.world().get::<Sleeping>(e).is_some());
    assert!(!health(&app, e).is_stopped());
    let refused = &app.world().resource::<Log>().refused;
    assert_eq!(refused.len(), 1, "reported once");
    assert_eq!((refused[0].surface, refused[0].error.field), (e, "dt"));
}

#[test]
fn a_sleeping_surface_refuses_too_many_substeps_written_remotely() {
    let mut app = app();
    let e = sleeper(&mut app);
    mutate::<MudSurface>(&mut app, e, ".params.substeps", json!({ "Fixed": 100000 })).unwrap();
    run_fixed_steps(&mut app, 3);
    assert_eq!(params(&app, e).substeps, Substeps::Fixed(1));
    let refused = &app.world().resource::<Log>().refused;
    assert_eq!(refused.len(), 1);
    assert_eq!(refused[0].error.field, "substeps");
}

#[test]
fn an_awake_surface_refuses_hostile_params_and_goes_on() {
    let mut app = app();
    let e = spawn(&mut app, 8, 8, quick(bevy_mudcrack::model::Kernel::Fast));
    run_fixed_steps(&mut app, 5);
    for (field, value) in [
        (".params.dt", json!(-1.0)),
        (".params.substeps", json!({ "Fixed": 100000 })),
        (".params.substeps", json!({ "Fixed": 0 })),
        (".params.alpha", json!(0.0)),
        (".params.substrate.slip_force", json!(-3.0)),
    ] {
        mutate::<MudSurface>(&mut app, e, field, value).unwrap();
        run_fixed_steps(&mut app, 1);
        assert_eq!(
            params(&app, e),
            quick(bevy_mudcrack::model::Kernel::Fast),
            "{field}"
        );
    }
    assert_eq!(clock(&app, e).steps, 10, "it stepped every tick");
    assert!(!health(&app, e).is_stopped());
    assert_eq!(app.world().resource::<Log>().refused.len(), 5);
}

#[test]
fn a_nan_written_through_reflection_is_refused_asleep_and_awake() {
    // JSON cannot carry NaN: an inspector writing through reflection can.
    for asleep in [true, false] {
        let mut app = app();
        let e = if asleep {
            sleeper(&mut app)
        } else {
            spawn(&mut app, 6, 6, SimParams::default())
        };
        run_fixed_steps(&mut app, 1);
        let steps = clock(&app, e).steps;
        {
            let registry = app.world().resource::<AppTypeRegistry>().clone();
            let registry = registry.read();
            let reflect = registry
                .get_type_data::<ReflectComponent>(std::any::TypeId::of::<MudSurface>())
                .unwrap();
            let mut entity = app.world_mut().entity_mut(e);
            let mut surface = reflect.reflect_mut(&mut entity).unwrap();
            *surface.path_mut::<f32>("params.dt").unwrap() = f32::NAN;
        }
        run_fixed_steps(&mut app, 2);
        assert_eq!(
            params(&app, e).dt,
            SimParams::default().dt,
            "asleep {asleep}"
        );
        assert!(clock(&app, e).time.is_finite());
        let expected = if asleep { steps } else { steps + 2 };
        assert_eq!(clock(&app, e).steps, expected, "asleep {asleep}");
        assert_eq!(app.world().resource::<Log>().refused.len(), 1);
    }
}

#[test]
fn an_accepted_remote_edit_wakes_a_sleeper_and_restarts_a_stopped_surface() {
    let mut app = app();
    let e = sleeper(&mut app);
    mutate::<MudSurface>(&mut app, e, ".params.dt", json!(0.2)).unwrap();
    run_fixed_steps(&mut app, 2);
    assert!(app.world().get::<Sleeping>(e).is_none(), "woken");
    assert_eq!(params(&app, e).dt, 0.2);

    // A certainly unstable step stops a surface; a good Δt written remotely restarts it.
    let f = spawn(&mut app, 8, 8, SimParams::default());
    run_fixed_steps(&mut app, 1);
    mutate::<MudSurface>(&mut app, f, ".params.dt", json!(50.0)).unwrap();
    run_fixed_steps(&mut app, 2);
    assert!(
        health(&app, f).divergence().is_some(),
        "{:?}",
        health(&app, f)
    );
    let steps = clock(&app, f).steps;
    mutate::<MudSurface>(&mut app, f, ".params.dt", json!(0.4)).unwrap();
    run_fixed_steps(&mut app, 3);
    assert!(!health(&app, f).is_stopped());
    assert_eq!(clock(&app, f).steps, steps + 3);
}

#[test]
fn a_surface_spawns_through_the_remote_protocol_and_steps_as_its_original() {
    let mut app = app();
    let params = quick(bevy_mudcrack::model::Kernel::Fast);
    let lattices = [
        Lattice::grid(12, 10).build().unwrap(),
        Lattice::grid(10, 10).jitter(0.2, 5).build().unwrap(),
        Lattice::grid(10, 8)
            .periodic()
            .fixed(FixedPoints::None)
            .build()
            .unwrap(),
        common::one_spring(),
    ];
    for lattice in lattices {
        let original = app
            .world_mut()
            .spawn(MudSurface::new(lattice, params.clone()).unwrap())
            .id();
        let surface = read::<MudSurface>(&mut app, original);
        let got = call(
            &mut app,
            process_remote_spawn_entity_request,
            json!({ "components": { path::<MudSurface>(): surface } }),
        )
        .unwrap();
        let copy = entity_from_json(&got["entity"]).unwrap();
        run_fixed_steps(&mut app, 150);
        let a = app.world().get::<SurfacePoints>(original).unwrap();
        let b = app.world().get::<SurfacePoints>(copy).unwrap();
        assert_eq!(a.positions, b.positions);
        let (a, b) = (
            app.world().get::<MudSurface>(original).unwrap(),
            app.world().get::<MudSurface>(copy).unwrap(),
        );
        assert_eq!(**a.lattice(), **b.lattice());
        assert_eq!(a.params(), b.params());
    }
}

#[test]
fn a_hostile_remote_spawn_is_an_error_or_a_stopped_surface_never_a_panic() {
    let mut app = app();
    let e = spawn(&mut app, 6, 6, SimParams::default());
    let good = read::<MudSurface>(&mut app, e);
    let mut huge = good.clone();
    huge["lattice"]["Grid"]["width"] = json!(2_147_483_647u64);
    huge["lattice"]["Grid"]["height"] = json!(2_147_483_647u64);
    let mut bad_fixed = good.clone();
    bad_fixed["lattice"]["Grid"]["fixed"] = json!([100_000]);
    let mesh = json!({ "Mesh": {
        "positions": [[0.0, 0.0], [1.0, 0.0]],
        "fixed": [],
        "springs": [[0, 7]],
        "triangles": [],
    }});
    let mut bad_mesh = good.clone();
    bad_mesh["lattice"] = mesh;
    let mut no_lattice = good.clone();
    no_lattice.as_object_mut().unwrap().remove("lattice");
    for (what, value, says) in [
        ("a huge grid", huge, "point indices must fit in 32 bits"),
        (
            "a fixed point past the end",
            bad_fixed,
            "point 100000 is out of range",
        ),
        (
            "a spring to a point that is not there",
            bad_mesh,
            "refers to point 7",
        ),
        ("no lattice", no_lattice, "missing field `lattice`"),
    ] {
        let got = call(
            &mut app,
            process_remote_spawn_entity_request,
            json!({ "components": { path::<MudSurface>(): value } }),
        );
        let Err(error) = got else {
            panic!("{what}: spawned {got:?}");
        };
        assert!(error.message.contains(says), "{what}: {}", error.message);
    }
    // Parameters that fail validation: the surface is spawned stopped, and says why.
    let mut bad_params = good.clone();
    bad_params["params"]["dt"] = json!(-1.0);
    let got = call(
        &mut app,
        process_remote_spawn_entity_request,
        json!({ "components": { path::<MudSurface>(): bad_params } }),
    )
    .unwrap();
    let f = entity_from_json(&got["entity"]).unwrap();
    run_fixed_steps(&mut app, 3);
    assert!(
        matches!(health(&app, f).reason(), Some(StopReason::InvalidParams(p)) if p.field == "dt"),
        "{:?}",
        health(&app, f)
    );
    assert_eq!(clock(&app, f).steps, 0);
    let log = app.world().resource::<Log>();
    assert_eq!(log.refused.len(), 1);
    assert_eq!(log.stopped.len(), 1);
    assert!(log.diverged.is_empty(), "not a divergence");
    // Valid parameters start it.
    let mut fixed = app.world_mut().get_mut::<MudSurface>(f).unwrap();
    fixed.set_params(SimParams::default()).unwrap();
    run_fixed_steps(&mut app, 3);
    assert!(!health(&app, f).is_stopped());
    assert_eq!(clock(&app, f).steps, 3);
}

#[test]
fn a_remote_insert_of_bad_params_on_a_live_surface_keeps_its_last_good_ones() {
    let mut app = app();
    let e = spawn(&mut app, 6, 6, SimParams::default());
    run_fixed_steps(&mut app, 3);
    let mut value = read::<MudSurface>(&mut app, e);
    value["params"]["mass"] = json!(-2.0);
    call(
        &mut app,
        process_remote_insert_components_request,
        json!({ "entity": entity_json(e), "components": { path::<MudSurface>(): value } }),
    )
    .unwrap();
    run_fixed_steps(&mut app, 3);
    assert_eq!(params(&app, e), SimParams::default());
    assert!(!health(&app, e).is_stopped());
    assert_eq!(clock(&app, e).steps, 3, "started over, as any insert does");
    assert_eq!(app.world().resource::<Log>().refused.len(), 1);
}

#[test]
fn a_stopped_surface_reads_remotely_and_its_health_cannot_be_written() {
    let mut app = app();
    let e = spawn(&mut app, 8, 8, SimParams::default());
    run_fixed_steps(&mut app, 1);
    app.world_mut()
        .get_mut::<MudSurface>(e)
        .unwrap()
        .set_params(SimParams {
            dt: 50.0,
            ..SimParams::default()
        })
        .unwrap();
    run_fixed_steps(&mut app, 1);
    assert!(health(&app, e).is_stopped());
    let value = read::<SurfaceHealth>(&mut app, e);
    assert_eq!(value["stopped"], json!(true), "{value}");
    assert!(
        value["reason"].as_str().unwrap().contains("unstable"),
        "{value}"
    );
    // Written back (or cleared), the plugin's own health stays.
    for written in [value, json!({ "stopped": false, "reason": null })] {
        call(
            &mut app,
            process_remote_insert_components_request,
            json!({ "entity": entity_json(e), "components": { path::<SurfaceHealth>(): written } }),
        )
        .unwrap();
        run_fixed_steps(&mut app, 2);
        assert!(health(&app, e).divergence().is_some(), "still stopped");
        assert_eq!(clock(&app, e).steps, 1);
    }
    // And from Rust: inserting a fresh health does not clear the stop either.
    app.world_mut()
        .entity_mut(e)
        .insert(SurfaceHealth::default());
    run_fixed_steps(&mut app, 2);
    assert!(health(&app, e).is_stopped());
    assert_eq!(clock(&app, e).steps, 1);
}

#[test]
fn the_controls_internals_are_not_writable() {
    let mut app = app();
    let e = spawn(&mut app, 6, 6, SimParams::default());
    for field in [
        ".stepping",
        ".took_single_step",
        ".wake_requests",
        ".out_of_sight",
    ] {
        assert!(
            mutate::<SurfaceControl>(&mut app, e, field, json!(true)).is_err(),
            "{field} is writable"
        );
    }
    let value = read::<SurfaceControl>(&mut app, e);
    for field in [
        "stepping",
        "took_single_step",
        "wake_requests",
        "out_of_sight",
    ] {
        assert!(value.get(field).is_none(), "{field} in {value}");
    }
}

#[test]
fn hostile_totals_and_clocks_do_not_panic_the_plugin() {
    let mut app = app();
    app.add_plugins((bevy::diagnostic::DiagnosticsPlugin, MudDiagnosticsPlugin));
    let e = spawn(&mut app, 6, 6, quick(bevy_mudcrack::model::Kernel::Fast));
    run_fixed_steps(&mut app, 5);
    // A game resetting the totals (the diagnostics must not subtract past zero).
    call(
        &mut app,
        process_remote_insert_resources_request,
        json!({ "resource": path::<SimulationTotals>(), "value": { "steps": 0, "spring_updates": 0, "busy": { "secs": 0, "nanos": 0 } } }),
    )
    .unwrap();
    run_fixed_steps(&mut app, 2);
    // The largest duration, the largest step count.
    call(
        &mut app,
        process_remote_mutate_resources_request,
        json!({ "resource": path::<SimulationTotals>(), "path": ".busy", "value": { "secs": u64::MAX, "nanos": 999_999_999 } }),
    )
    .unwrap();
    call(
        &mut app,
        process_remote_mutate_resources_request,
        json!({ "resource": path::<SimulationTotals>(), "path": ".steps", "value": u64::MAX }),
    )
    .unwrap();
    mutate::<SurfaceClock>(&mut app, e, ".steps", json!(u64::MAX)).unwrap();
    run_fixed_steps(&mut app, 3);
    assert_eq!(clock(&app, e).steps, u64::MAX, "saturates");
    let totals = app.world().resource::<SimulationTotals>();
    assert_eq!(totals.steps, u64::MAX);
    assert_eq!(totals.busy, std::time::Duration::MAX);
    // Back to zero: the rates start again from there.
    app.world_mut().insert_resource(SimulationTotals::default());
    run_fixed_steps(&mut app, 2);
    assert_eq!(app.world().resource::<SimulationTotals>().steps, 2);
}

/// Every component and resource of the crate reads as JSON and, written back, leaves the world
/// as it was (on surfaces that do not step: asleep, stopped, paused).
#[test]
fn every_component_and_resource_reads_and_writes_back_as_json() {
    let mut app = app();
    let asleep = sleeper(&mut app);
    let stopped = spawn(&mut app, 8, 8, SimParams::default());
    let paused = spawn(
        &mut app,
        7,
        5,
        SimParams {
            substrate: Substrate {
                stiffness: 0.01,
                ..Substrate::NONE
            },
            ..SimParams::default()
        },
    );
    app.world_mut()
        .get_mut::<SurfaceControl>(paused)
        .unwrap()
        .pause();
    run_fixed_steps(&mut app, 1);
    app.world_mut()
        .get_mut::<MudSurface>(stopped)
        .unwrap()
        .set_params(SimParams {
            dt: 50.0,
            ..SimParams::default()
        })
        .unwrap();
    run_fixed_steps(&mut app, 2);
    assert!(health(&app, stopped).is_stopped());
    let registry = app.world().resource::<AppTypeRegistry>().clone();
    let ours: Vec<(String, bool, bool)> = registry
        .read()
        .iter()
        .filter(|r| r.type_info().type_path().starts_with("bevy_mudcrack::"))
        .map(|r| {
            (
                r.type_info().type_path().to_string(),
                r.data::<ReflectComponent>().is_some(),
                r.data::<ReflectResource>().is_some(),
            )
        })
        .collect();
    assert!(ours.iter().filter(|(_, c, _)| *c).count() >= 8, "{ours:?}");
    let before = |app: &App, e: Entity| {
        (
            clock(app, e),
            params(app, e),
            health(app, e),
            app.world()
                .get::<SurfacePoints>(e)
                .unwrap()
                .positions
                .clone(),
        )
    };
    let states: Vec<_> = [asleep, stopped, paused]
        .into_iter()
        .map(|e| before(&app, e))
        .collect();
    for (path, component, resource) in &ours {
        if *component && !resource {
            for e in [asleep, stopped, paused] {
                let got = call(
                    &mut app,
                    process_remote_get_components_request,
                    json!({ "entity": entity_json(e), "components": [path], "strict": false }),
                )
                .unwrap();
                let Some(value) = got["components"].get(path) else {
                    // Not on this entity (a marker of another state).
                    continue;
                };
                call(
                    &mut app,
                    process_remote_insert_components_request,
                    json!({ "entity": entity_json(e), "components": { path.clone(): value.clone() } }),
                )
                .unwrap_or_else(|err| panic!("{path} writes back: {err:?}"));
            }
        }
        if *resource {
            let got = call(
                &mut app,
                process_remote_get_resources_request,
                json!({ "resource": path }),
            )
            .unwrap_or_else(|err| panic!("{path} reads: {err:?}"));
            call(
                &mut app,
                process_remote_insert_resources_request,
                json!({ "resource": path, "value": got["value"].clone() }),
            )
            .unwrap_or_else(|err| panic!("{path} writes back: {err:?}"));
        }
    }
    run_fixed_steps(&mut app, 3);
    for (e, state) in [asleep, stopped, paused].into_iter().zip(states) {
        let after = before(&app, e);
        // The MudSurface written back started each surface over (as any insert of one does):
        // compare what that keeps.
        assert_eq!(after.1, state.1, "params");
        assert_eq!(after.2.is_stopped(), state.2.is_stopped(), "{e}");
    }
}

/// Every registered value of the crate with a default goes to JSON and back unchanged.
#[test]
fn every_registered_default_round_trips_through_json() {
    let app = app();
    let registry = app.world().resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let mut checked = Vec::new();
    for registration in registry.iter() {
        let path = registration.type_info().type_path();
        if !path.starts_with("bevy_mudcrack::") {
            continue;
        }
        let Some(default) = registration.data::<bevy::reflect::std_traits::ReflectDefault>() else {
            continue;
        };
        let value = default.default();
        let json = serde_json::to_value(ReflectSerializer::new(
            value.as_partial_reflect(),
            &registry,
        ))
        .unwrap_or_else(|e| panic!("{path} serialises: {e}"));
        let inner = json.as_object().unwrap().values().next().unwrap().clone();
        let back = TypedReflectDeserializer::new(registration, &registry)
            .deserialize(&inner)
            .unwrap_or_else(|e| panic!("{path} deserialises from {inner}: {e}"));
        let back = registration
            .data::<bevy::reflect::ReflectFromReflect>()
            .and_then(|from| from.from_reflect(back.as_ref()))
            .unwrap_or_else(|| panic!("{path} is made from {inner}"));
        assert_ne!(
            value.reflect_partial_eq(back.as_partial_reflect()),
            Some(false),
            "{path}: {inner}"
        );
        let again =
            serde_json::to_value(ReflectSerializer::new(back.as_partial_reflect(), &registry))
                .unwrap();
        assert_eq!(again, json, "{path}");
        checked.push(path);
    }
    assert!(
        checked.iter().any(|p| p.ends_with("SimParams")),
        "{checked:?}"
    );
    // The default substrate's infinite limits, explicitly.
    let params = SimParams::default();
    let json = serde_json::to_value(ReflectSerializer::new(&params, &registry)).unwrap();
    let inner = json.as_object().unwrap().values().next().unwrap().clone();
    let registration = registry.get(std::any::TypeId::of::<SimParams>()).unwrap();
    let back = TypedReflectDeserializer::new(registration, &registry)
        .deserialize(&inner)
        .unwrap();
    assert_eq!(SimParams::from_reflect(back.as_ref()), Some(params));
    let _ = Surface::new(common::one_spring(), SimParams::default()).unwrap();
}

/// What a scene does with a component: a dynamic copy, inserted on another entity through its
/// reflected `Component` data.
#[test]
fn a_surface_inserts_from_its_dynamic_copy_as_a_scene_does() {
    let mut app = app();
    let original = spawn(&mut app, 9, 7, quick(bevy_mudcrack::model::Kernel::Fast));
    let registry = app.world().resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let dynamic = app
        .world()
        .get::<MudSurface>(original)
        .unwrap()
        .to_dynamic();
    let reflect = registry
        .get_type_data::<ReflectComponent>(std::any::TypeId::of::<MudSurface>())
        .unwrap();
    let copy = app.world_mut().spawn_empty().id();
    reflect.insert(
        &mut app.world_mut().entity_mut(copy),
        dynamic.as_partial_reflect(),
        &registry,
    );
    drop(registry);
    run_fixed_steps(&mut app, 200);
    let a = app.world().get::<SurfacePoints>(original).unwrap();
    let b = app.world().get::<SurfacePoints>(copy).unwrap();
    assert_eq!(a.positions, b.positions);
    assert!(app.world().get::<SurfaceSprings>(copy).unwrap().broken > 0);
}

/// The state arrays read and write whole through reflection; arrays that do not fit the
/// lattice stop the surface, naming the array, and never index out of bounds.
#[test]
fn state_arrays_written_remotely_that_do_not_fit_stop_the_surface() {
    for kernel in [
        bevy_mudcrack::model::Kernel::Plain,
        bevy_mudcrack::model::Kernel::Fast,
    ] {
        let mut app = app();
        let e = spawn(&mut app, 6, 6, quick(kernel));
        run_fixed_steps(&mut app, 2);
        mutate::<SurfaceSprings>(&mut app, e, ".arrays.ends[0]", json!([0, 9999])).unwrap();
        run_fixed_steps(&mut app, 2);
        let h = health(&app, e);
        assert!(
            matches!(h.reason(), Some(StopReason::BrokenState(s)) if s.array == "springs.ends"),
            "{kernel:?}: {h:?}"
        );
        assert_eq!(clock(&app, e).steps, 2);
        let log = app.world().resource::<Log>();
        assert_eq!(log.stopped.len(), 1);
        assert!(log.diverged.is_empty());
        // Points of the wrong count, written whole (reflection applies a list element by
        // element and appends the extra ones: a longer list makes a longer array).
        let f = spawn(&mut app, 6, 6, quick(kernel));
        run_fixed_steps(&mut app, 1);
        let too_many = vec![[0.0f32, 0.0]; 37];
        mutate::<SurfacePoints>(&mut app, f, ".0.positions", json!(too_many)).unwrap();
        assert_eq!(
            app.world().get::<SurfacePoints>(f).unwrap().positions.len(),
            37
        );
        run_fixed_steps(&mut app, 2);
        assert!(
            matches!(health(&app, f).reason(), Some(StopReason::BrokenState(s)) if s.array == "points.positions"),
            "{kernel:?}: {:?}",
            health(&app, f)
        );
        // A reset rebuilds the state from the lattice.
        app.world_mut()
            .get_mut::<SurfaceControl>(f)
            .unwrap()
            .reset();
        run_fixed_steps(&mut app, 2);
        assert!(!health(&app, f).is_stopped());
    }
}
