//! The 2D material (feature `render2d`): [`MudMaterial2d`] binds the surface's layer buffers
//! with the look of its [`MudMaterial`], for Bevy's 2D pipeline, kept up to date when that
//! changes.

use bevy::asset::{Asset, AssetEvent, Assets, Handle};
use bevy::ecs::prelude::*;
use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::pbr::MeshMaterial3d;
use bevy::reflect::TypePath;
use bevy::render::render_resource::{
    AsBindGroup, RenderPipelineDescriptor, SpecializedMeshPipelineError,
};
use bevy::render::storage::ShaderBuffer;
use bevy::shader::ShaderRef;
use bevy::sprite_render::{Material2d, Material2dKey, MeshMaterial2d};

use super::draw2d::MudDraw2d;
use super::material::{MudUniform, layer_material_struct, layer_vertex_layout};
use super::{MudCellsMaterial, MudMaterial, MudRenderState};

/// The 2D shader, embedded in the crate by [`MudRenderPlugin`](super::MudRenderPlugin).
const SHADER_2D: &str = "embedded://bevy_mudcrack/render/mud2d.wgsl";

layer_material_struct!(
    /// The material of a surface's layers in 2D ([`MudDraw2d`]): unlit, the mud colored by
    /// [`MudStyle`](super::MudStyle) (brightness variation, rim darkening, crack floor), the
    /// springs by ε/ε_T. Made by [`MudRenderPlugin`](super::MudRenderPlugin), one per surface.
    MudMaterial2d
);

impl Material2d for MudMaterial2d {
    fn vertex_shader() -> ShaderRef {
        SHADER_2D.into()
    }

    fn fragment_shader() -> ShaderRef {
        SHADER_2D.into()
    }

    fn specialize(
        descriptor: &mut RenderPipelineDescriptor,
        layout: &MeshVertexBufferLayoutRef,
        _key: Material2dKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        layer_vertex_layout(descriptor, layout)
    }
}

/// The 2D material of a [`MudDraw2d`] surface and the layer entities it was given to, on the
/// surface entity.
#[derive(Component, Debug, Clone)]
pub(crate) struct Surface2d {
    material: Handle<MudMaterial2d>,
    layers: [Entity; 3],
}

/// Gives each [`MudDraw2d`] surface whose layers were just made (or made again) its 2D
/// material, and its layer entities that material in the place of the 3D ones.
pub(crate) fn attach_2d_materials(
    mut commands: Commands,
    surfaces: Query<(Entity, &MudRenderState, Option<&Surface2d>), With<MudDraw2d>>,
    debug: Res<Assets<MudMaterial>>,
    mut two_d: ResMut<Assets<MudMaterial2d>>,
) {
    for (entity, state, attached) in &surfaces {
        let layers = state.layer_entities();
        if attached.is_some_and(|a| a.layers == layers) {
            continue;
        }
        let Some(m) = debug.get(state.material()) else {
            continue;
        };
        let material = two_d.add(state.buffers.material_2d(m.look));
        for layer in layers {
            commands
                .entity(layer)
                .try_remove::<(
                    MeshMaterial3d<MudMaterial>,
                    MeshMaterial3d<MudCellsMaterial>,
                )>()
                .try_insert(MeshMaterial2d(material.clone()));
        }
        commands
            .entity(entity)
            .try_insert(Surface2d { material, layers });
    }
}

/// A surface no longer drawn in 2D loses its 2D material (its layers are made again in 3D).
pub(crate) fn detach_2d_materials(
    mut commands: Commands,
    mut removed: RemovedComponents<MudDraw2d>,
) {
    for entity in removed.read() {
        if let Ok(mut e) = commands.get_entity(entity) {
            e.try_remove::<Surface2d>();
        }
    }
}

/// Copies each changed [`MudMaterial`] (new buffers, a new look) into its surface's 2D material.
pub(crate) fn sync_2d_materials(
    mut events: MessageReader<AssetEvent<MudMaterial>>,
    surfaces: Query<(&MudRenderState, &Surface2d)>,
    debug: Res<Assets<MudMaterial>>,
    mut two_d: ResMut<Assets<MudMaterial2d>>,
) {
    let mut any = false;
    for event in events.read() {
        any |= matches!(event, AssetEvent::Modified { .. });
    }
    if !any {
        return;
    }
    for (state, surface) in &surfaces {
        if let (Some(m), Some(mut target)) = (
            debug.get(state.material()),
            two_d.get_mut(&surface.material),
        ) {
            *target = state.buffers.material_2d(m.look);
        }
    }
}
