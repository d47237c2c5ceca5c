//! The component and resource methods of Bevy's remote protocol (`bevy_remote` 0.19.1's
//! `builtin_methods`), the same reflection calls in the same order, for `tests/remote.rs`.
//!
//! Why not the crate itself: `bevy_remote` 0.19.1 depends on `bevy_dev_tools` with its default
//! features, which bring `bevy_ui_render`, `bevy_render` and wgpu into every
//! `cargo test --no-default-features` build (the headless tests would compile the whole render
//! stack). Each function below follows its namesake line by line: the same parameters as JSON,
//! the same `TypedReflectDeserializer` / `ReflectSerializer` / `insert_reflect` /
//! `reflect_path_mut` + `try_apply` calls, and an error where it answers with one. Where this
//! copy differs (the error's shape: a message, no JSON-RPC code) it does not change what reaches
//! the world.

use std::collections::HashMap;

use bevy::ecs::reflect::{AppTypeRegistry, ReflectComponent, ReflectResource};
use bevy::ecs::system::In;
use bevy::prelude::*;
use bevy::reflect::serde::{ReflectSerializer, TypedReflectDeserializer};
use bevy::reflect::{PartialReflect, Reflect, TypeRegistration, TypeRegistry};
use serde::de::DeserializeSeed as _;
use serde_json::{Map, Value};

/// What a method answers when it refuses a request.
#[derive(Debug)]
pub struct BrpError {
    /// Why, as the protocol's message says it.
    pub message: String,
}

/// A method's answer: its JSON result or its error.
pub type BrpResult = Result<Value, BrpError>;

fn error(message: impl std::fmt::Display) -> BrpError {
    BrpError {
        message: message.to_string(),
    }
}

fn field<'v>(params: &'v Value, name: &str) -> Result<&'v Value, BrpError> {
    params
        .get(name)
        .ok_or_else(|| error(format!("missing field `{name}`")))
}

fn string(params: &Value, name: &str) -> Result<String, BrpError> {
    field(params, name)?
        .as_str()
        .map(str::to_owned)
        .ok_or_else(|| error(format!("`{name}` is not a string")))
}

/// An entity in JSON: its bits, as `Entity` serialises (Bevy's `serialize` feature, which the
/// protocol turns on and this crate's tests do not need).
pub fn entity_json(e: Entity) -> Value {
    Value::from(e.to_bits())
}

/// The entity of an [`entity_json`] value.
pub fn entity_from_json(value: &Value) -> Result<Entity, BrpError> {
    value
        .as_u64()
        .and_then(Entity::try_from_bits)
        .ok_or_else(|| error(format!("{value} is not an entity")))
}

fn entity(params: &Value) -> Result<Entity, BrpError> {
    entity_from_json(field(params, "entity")?)
}

fn some(params: Option<Value>) -> Result<Value, BrpError> {
    params.ok_or_else(|| error("Params not provided"))
}

fn registration<'r>(
    registry: &'r TypeRegistry,
    path: &str,
) -> Result<&'r TypeRegistration, BrpError> {
    registry
        .get_with_type_path(path)
        .ok_or_else(|| error(format!("Unknown component type: `{path}`")))
}

fn reflect_component<'r>(
    registry: &'r TypeRegistry,
    path: &str,
) -> Result<&'r ReflectComponent, BrpError> {
    registration(registry, path)?
        .data::<ReflectComponent>()
        .ok_or_else(|| error(format!("Component `{path}` isn't reflectable")))
}

/// The entity that holds resource `path` (resources are entities in Bevy 0.19).
fn resource_entity(registry: &TypeRegistry, path: &str, world: &World) -> Result<Entity, BrpError> {
    let registration = registration(registry, path)?;
    registration
        .data::<ReflectResource>()
        .ok_or_else(|| error(format!("Resource `{path}` isn't reflectable")))?;
    let id = world
        .components()
        .get_id(registration.type_id())
        .ok_or_else(|| error(format!("Resource not registered: `{path}`")))?;
    world
        .resource_entities()
        .get(id)
        .ok_or_else(|| error("Resource entity does not exist."))
}

fn deserialize(
    registry: &TypeRegistry,
    path: &str,
    value: &Value,
) -> Result<Box<dyn PartialReflect>, BrpError> {
    TypedReflectDeserializer::new(registration(registry, path)?, registry)
        .deserialize(value)
        .map_err(|err| error(format!("{path} is invalid: {err}")))
}

fn serialize(
    value: &dyn PartialReflect,
    registry: &TypeRegistry,
) -> Result<Map<String, Value>, BrpError> {
    match serde_json::to_value(ReflectSerializer::new(value, registry)).map_err(error)? {
        Value::Object(map) => Ok(map),
        other => Err(error(format!("serialised as {other}, not a map"))),
    }
}

fn components(
    registry: &TypeRegistry,
    params: &Value,
) -> Result<Vec<Box<dyn PartialReflect>>, BrpError> {
    let map: HashMap<String, Value> =
        serde_json::from_value(field(params, "components")?.clone()).map_err(error)?;
    map.iter()
        .map(|(path, value)| deserialize(registry, path, value))
        .collect()
}

/// `world.get_components`: `{ "entity", "components": [paths], "strict" }` → strict, a map from
/// each path to its JSON (an error for any path not read); lenient (the default),
/// `{ "components": {path: JSON}, "errors": {path: error} }`.
pub fn process_remote_get_components_request(
    In(params): In<Option<Value>>,
    world: &World,
) -> BrpResult {
    let params = some(params)?;
    let e = entity(&params)?;
    let paths: Vec<String> =
        serde_json::from_value(field(&params, "components")?.clone()).map_err(error)?;
    let strict = params
        .get("strict")
        .and_then(Value::as_bool)
        .unwrap_or(false);
    let registry = world.resource::<AppTypeRegistry>().read();
    let entity_ref = world
        .get_entity(e)
        .map_err(|_| error(format!("Entity {e} not found")))?;
    let (mut components, mut errors) = (Map::new(), Map::new());
    for path in paths {
        let read = reflect_component(&registry, &path).and_then(|reflect| {
            let reflected = reflect
                .reflect(entity_ref)
                .ok_or_else(|| error(format!("Component `{path}` not present on {e}")))?;
            serialize(reflected.as_partial_reflect(), &registry)
        });
        match read {
            Ok(map) => components.extend(map),
            Err(err) if strict => return Err(err),
            Err(err) => {
                errors.insert(path, Value::String(err.message));
            }
        }
    }
    Ok(match strict {
        true => Value::Object(components),
        false => serde_json::json!({ "components": components, "errors": errors }),
    })
}

/// `world.get_resources`: `{ "resource": path }` → `{ "value": JSON }`.
pub fn process_remote_get_resources_request(
    In(params): In<Option<Value>>,
    world: &World,
) -> BrpResult {
    let path = string(&some(params)?, "resource")?;
    let registry = world.resource::<AppTypeRegistry>().read();
    let holder = resource_entity(&registry, &path, world)?;
    let entity_ref = world.get_entity(holder).map_err(error)?;
    let reflected = reflect_component(&registry, &path)?
        .reflect(entity_ref)
        .ok_or_else(|| error(format!("Resource `{path}` not present")))?;
    let value = serialize(reflected.as_partial_reflect(), &registry)?
        .into_iter()
        .next()
        .map(|(_, value)| value)
        .ok_or_else(|| error("Unexpected format of serialized resource value"))?;
    Ok(serde_json::json!({ "value": value }))
}

/// `world.spawn_entity`: `{ "components": { path: JSON } }` → `{ "entity" }`.
pub fn process_remote_spawn_entity_request(
    In(params): In<Option<Value>>,
    world: &mut World,
) -> BrpResult {
    let params = some(params)?;
    let registry = world.resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let reflected = components(&registry, &params)?;
    let mut spawned = world.spawn_empty();
    for component in reflected {
        spawned.insert_reflect(component);
    }
    Ok(serde_json::json!({ "entity": entity_json(spawned.id()) }))
}

/// `world.insert_components`: `{ "entity", "components": { path: JSON } }`.
pub fn process_remote_insert_components_request(
    In(params): In<Option<Value>>,
    world: &mut World,
) -> BrpResult {
    let params = some(params)?;
    let e = entity(&params)?;
    let registry = world.resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let reflected = components(&registry, &params)?;
    let mut target = world
        .get_entity_mut(e)
        .map_err(|_| error(format!("Entity {e} not found")))?;
    for component in reflected {
        target.insert_reflect(component);
    }
    Ok(Value::Null)
}

/// `world.insert_resources`: `{ "resource": path, "value": JSON }`.
pub fn process_remote_insert_resources_request(
    In(params): In<Option<Value>>,
    world: &mut World,
) -> BrpResult {
    let params = some(params)?;
    let path = string(&params, "resource")?;
    let registry = world.resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let value = deserialize(&registry, &path, field(&params, "value")?)?;
    let id = world
        .components()
        .get_id(registration(&registry, &path)?.type_id())
        .ok_or_else(|| error(format!("Resource is not registered: `{path}`")))?;
    world.insert_reflect_resource(id, value);
    Ok(Value::Null)
}

/// Writes `value` (JSON) at the reflection path `field` of `target`, typed by what is there now.
fn mutate_at(
    target: &mut dyn Reflect,
    field: &str,
    value: &Value,
    registry: &TypeRegistry,
) -> Result<(), BrpError> {
    let field_type = target
        .reflect_path(field)
        .map_err(error)?
        .reflect_type_path()
        .to_owned();
    let value = deserialize(registry, &field_type, value)?;
    target
        .reflect_path_mut(field)
        .map_err(error)?
        .try_apply(value.as_ref())
        .map_err(error)
}

/// `world.mutate_components`: `{ "entity", "component": path, "path": field, "value": JSON }`.
pub fn process_remote_mutate_components_request(
    In(params): In<Option<Value>>,
    world: &mut World,
) -> BrpResult {
    let params = some(params)?;
    let e = entity(&params)?;
    let (component, at) = (string(&params, "component")?, string(&params, "path")?);
    let registry = world.resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let mut reflected = reflect_component(&registry, &component)?
        .reflect_mut(world.entity_mut(e))
        .ok_or_else(|| error(format!("Cannot reflect component `{component}`")))?;
    mutate_at(&mut *reflected, &at, field(&params, "value")?, &registry)?;
    Ok(Value::Null)
}

/// `world.mutate_resources`: `{ "resource": path, "path": field, "value": JSON }`.
pub fn process_remote_mutate_resources_request(
    In(params): In<Option<Value>>,
    world: &mut World,
) -> BrpResult {
    let params = some(params)?;
    let (path, at) = (string(&params, "resource")?, string(&params, "path")?);
    let registry = world.resource::<AppTypeRegistry>().clone();
    let registry = registry.read();
    let holder = resource_entity(&registry, &path, world)?;
    let mut reflected = reflect_component(&registry, &path)?
        .reflect_mut(world.entity_mut(holder))
        .ok_or_else(|| error(format!("Resource `{path}` not present")))?;
    mutate_at(&mut *reflected, &at, field(&params, "value")?, &registry)?;
    Ok(Value::Null)
}
