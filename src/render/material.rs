//! The materials of a surface's layers: [`MudCellsMaterial`] (Bevy's PBR) for the mud, the
//! unlit [`MudMaterial`] for the springs and points debugging views.

use bevy::asset::{Asset, Handle};
use bevy::math::Vec4;
use bevy::mesh::MeshVertexBufferLayoutRef;
use bevy::pbr::{
    ExtendedMaterial, MaterialExtension, MaterialExtensionKey, MaterialExtensionPipeline,
    StandardMaterial,
};
use bevy::pbr::{Material, MaterialPipeline, MaterialPipelineKey};
use bevy::reflect::TypePath;
use bevy::render::render_resource::{
    AsBindGroup, RenderPipelineDescriptor, ShaderType, SpecializedMeshPipelineError,
};
use bevy::render::storage::ShaderBuffer;
use bevy::shader::ShaderRef;

use super::mesh::{ATTRIBUTE_MUD_VERTEX, ATTRIBUTE_POINT_VERTEX, ATTRIBUTE_SPRING_VERTEX};

/// The shaders, embedded in the crate by [`MudRenderPlugin`](super::MudRenderPlugin).
const SHADER: &str = "embedded://bevy_mudcrack/render/mud.wgsl";
const CELLS_SHADER: &str = "embedded://bevy_mudcrack/render/cells.wgsl";

/// Colors and sizes, as the shader reads them.
#[derive(ShaderType, Debug, Clone, Copy, PartialEq)]
pub(crate) struct MudUniform {
    pub mud_color: Vec4,
    pub floor_color: Vec4,
    pub sizes: Vec4,
    pub extra: Vec4,
}

/// Defines a layer material: the look uniform and the storage buffers at the numbers every
/// layer shader binds them (`lattice.wgsl`); a buffer no drawn layer reads is a 16-byte empty
/// one.
macro_rules! layer_material_struct {
    ($(#[$meta:meta])* $name:ident) => {
        $(#[$meta])*
        #[derive(Asset, TypePath, AsBindGroup, Debug, Clone)]
        pub struct $name {
            #[uniform(100)]
            pub(crate) look: MudUniform,
            #[storage(101, read_only)]
            pub(crate) positions: Handle<ShaderBuffer>,
            #[storage(102, read_only)]
            pub(crate) alive: Handle<ShaderBuffer>,
            #[storage(103, read_only)]
            pub(crate) initial_positions: Handle<ShaderBuffer>,
            #[storage(104, read_only)]
            pub(crate) triangles: Handle<ShaderBuffer>,
            #[storage(105, read_only)]
            pub(crate) ends: Handle<ShaderBuffer>,
            #[storage(106, read_only)]
            pub(crate) rest_lengths: Handle<ShaderBuffer>,
            #[storage(107, read_only)]
            pub(crate) breaking_strains: Handle<ShaderBuffer>,
            #[storage(108, read_only)]
            pub(crate) marks: Handle<ShaderBuffer>,
            #[storage(109, read_only)]
            pub(crate) crossings: Handle<ShaderBuffer>,
            #[storage(110, read_only)]
            pub(crate) drying: Handle<ShaderBuffer>,
        }
    };
}
#[cfg(feature = "render2d")]
pub(crate) use layer_material_struct;

layer_material_struct!(
    /// The unlit material of a surface's springs and points layers: its look and the storage
    /// buffers the vertex shader reads (point positions and spring flags, ends, rest lengths and
    /// breaking strains, from which it colors each spring by ε/ε_T). Every layer material binds
    /// the same buffers at the same numbers (see `lattice.wgsl`); a buffer no drawn layer reads is
    /// a 16-byte empty one. Made by [`MudRenderPlugin`](super::MudRenderPlugin), one per surface.
    MudMaterial
);

/// The material of a surface's mud layer: a [`StandardMaterial`] (its base color, color
/// texture, roughness, normal map, ... as a game sets them, see
/// [`MudBaseMaterial`](super::MudBaseMaterial)) drawn through Bevy's PBR, so the mud gets every
/// light, casts and receives shadows and is in the prepass; [`MudCells`] places the triangles
/// from the simulation and varies the look.
pub type MudCellsMaterial = ExtendedMaterial<StandardMaterial, MudCells>;

layer_material_struct!(
    /// The mud layer's part of [`MudCellsMaterial`]: the look and the storage buffers its vertex
    /// stage reads (point positions, spring flags, initial positions, the triangle table, the
    /// rim marks, the cracks' crossings and the drying). Made by [`MudRenderPlugin`](super::MudRenderPlugin), one per
    /// surface.
    MudCells
);

/// The old name of [`MudCellsMaterial`].
#[deprecated(
    since = "0.5.0",
    note = "renamed `MudCellsMaterial` (the intact regions are cells everywhere); removed in 0.6"
)]
pub type MudPlatesMaterial = MudCellsMaterial;

/// The old name of [`MudCells`].
#[deprecated(
    since = "0.5.0",
    note = "renamed `MudCells` (the intact regions are cells everywhere); removed in 0.6"
)]
pub type MudPlates = MudCells;

/// Which layer a mesh draws, told by its vertex attribute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layer {
    Mud,
    Springs,
    Points,
}

/// The layers' vertex buffer layout, whatever the pass would lay out from the mesh: the one
/// packed `u32` per vertex (see `mesh::MudVertex`) at the layer's location, and the layer's
/// shader definition (`MUD_LAYER`, `SPRINGS_LAYER`, `POINTS_LAYER`).
pub(crate) fn layer_vertex_layout(
    descriptor: &mut RenderPipelineDescriptor,
    layout: &MeshVertexBufferLayoutRef,
) -> Result<(), SpecializedMeshPipelineError> {
    let attributes = [
        (ATTRIBUTE_MUD_VERTEX, Layer::Mud),
        (ATTRIBUTE_SPRING_VERTEX, Layer::Springs),
        (ATTRIBUTE_POINT_VERTEX, Layer::Points),
    ];
    let (attribute, layer) = (attributes.iter())
        .find(|(a, _)| layout.0.contains(a.id))
        .unwrap_or(&attributes[0]);
    // Each layer at a location of its own: Bevy caches a specialized pipeline by the vertex
    // layout, and the layers' layouts would otherwise be the same (one `u32`) though their
    // shader definitions differ.
    let (location, def) = match layer {
        Layer::Mud => (0, "MUD_LAYER"),
        Layer::Springs => (1, "SPRINGS_LAYER"),
        Layer::Points => (2, "POINTS_LAYER"),
    };
    let vertex_layout = layout
        .0
        .get_layout(&[attribute.at_shader_location(location)])?;
    descriptor.vertex.shader_defs.push(def.into());
    descriptor.vertex.buffers = vec![vertex_layout];
    // Triangles and quads wind either way; the mud is seen from above.
    descriptor.primitive.cull_mode = None;
    Ok(())
}

impl MaterialExtension for MudCells {
    fn vertex_shader() -> ShaderRef {
        CELLS_SHADER.into()
    }

    fn fragment_shader() -> ShaderRef {
        CELLS_SHADER.into()
    }

    fn prepass_vertex_shader() -> ShaderRef {
        CELLS_SHADER.into()
    }

    fn deferred_vertex_shader() -> ShaderRef {
        CELLS_SHADER.into()
    }

    fn specialize(
        _pipeline: &MaterialExtensionPipeline,
        descriptor: &mut RenderPipelineDescriptor,
        layout: &MeshVertexBufferLayoutRef,
        _key: MaterialExtensionKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        layer_vertex_layout(descriptor, layout)?;
        // The vertex stage makes UVs, tangents and a color (the look, for the prepass and
        // deferred fragment stages) that the mesh does not carry: the StandardMaterial's
        // fragment code reads them under these definitions.
        let defs = [
            "VERTEX_UVS",
            "VERTEX_UVS_A",
            "VERTEX_TANGENTS",
            "VERTEX_COLORS",
        ];
        for def in defs {
            descriptor.vertex.shader_defs.push(def.into());
            if let Some(fragment) = descriptor.fragment.as_mut() {
                fragment.shader_defs.push(def.into());
            }
        }
        Ok(())
    }
}

impl Material for MudMaterial {
    fn vertex_shader() -> ShaderRef {
        SHADER.into()
    }

    fn fragment_shader() -> ShaderRef {
        SHADER.into()
    }

    fn enable_prepass() -> bool {
        false
    }

    fn enable_shadows() -> bool {
        false
    }

    fn specialize(
        _pipeline: &MaterialPipeline,
        descriptor: &mut RenderPipelineDescriptor,
        layout: &MeshVertexBufferLayoutRef,
        _key: MaterialPipelineKey<Self>,
    ) -> Result<(), SpecializedMeshPipelineError> {
        layer_vertex_layout(descriptor, layout)
    }
}
