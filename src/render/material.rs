//! The material shared by a surface's layers.

use bevy::asset::{Asset, Handle};
use bevy::math::Vec4;
use bevy::mesh::{Mesh, MeshVertexAttribute, MeshVertexBufferLayoutRef};
use bevy::pbr::{Material, MaterialPipeline, MaterialPipelineKey};
use bevy::reflect::TypePath;
use bevy::render::render_resource::{
    AsBindGroup, RenderPipelineDescriptor, ShaderType, SpecializedMeshPipelineError, VertexFormat,
};
use bevy::render::storage::ShaderBuffer;
use bevy::shader::ShaderRef;

/// The shader, embedded in the crate by [`MudRenderPlugin`](super::MudRenderPlugin).
const SHADER: &str = "embedded://bevy_mudcrack/render/mud.wgsl";

/// Per vertex: (point, element, corner, kind); see `mud.wgsl`.
pub(crate) const ATTRIBUTE_MUD_A: MeshVertexAttribute =
    MeshVertexAttribute::new("MudcrackA", 2_718_281_828, VertexFormat::Uint32x4);
/// Per vertex: kind-specific indices (neighbour triangles, the spring's other end, fixed flag).
pub(crate) const ATTRIBUTE_MUD_B: MeshVertexAttribute =
    MeshVertexAttribute::new("MudcrackB", 3_141_592_653, VertexFormat::Uint32x4);

/// Colours and sizes, as the shader reads them.
#[derive(ShaderType, Debug, Clone, Copy)]
pub(crate) struct MudUniform {
    pub mud_color: Vec4,
    pub floor_color: Vec4,
    pub sizes: Vec4,
    pub extra: Vec4,
}

/// The material of a surface's layers: its look and the storage buffers the vertex shader reads
/// (point positions, spring strain ratios, triangle flags). Made by
/// [`MudRenderPlugin`](super::MudRenderPlugin), one per surface.
#[derive(Asset, TypePath, AsBindGroup, Debug, Clone)]
pub struct MudMaterial {
    #[uniform(0)]
    pub(crate) look: MudUniform,
    #[storage(1, read_only)]
    pub(crate) positions: Handle<ShaderBuffer>,
    #[storage(2, read_only)]
    pub(crate) springs: Handle<ShaderBuffer>,
    #[storage(3, read_only)]
    pub(crate) triangles: Handle<ShaderBuffer>,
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
        let vertex_layout = layout.0.get_layout(&[
            Mesh::ATTRIBUTE_POSITION.at_shader_location(0),
            ATTRIBUTE_MUD_A.at_shader_location(1),
            ATTRIBUTE_MUD_B.at_shader_location(2),
        ])?;
        descriptor.vertex.buffers = vec![vertex_layout];
        // Spring quads wind either way; the mud is only seen from above anyway.
        descriptor.primitive.cull_mode = None;
        Ok(())
    }
}
