//! [`MudRenderState`]: a surface's materials, buffers, layer entities and meshes.

use std::sync::{Arc, Weak};

use bevy::asset::Handle;
use bevy::ecs::prelude::*;
use bevy::math::Rect;
use bevy::mesh::Mesh;

use super::buffers::{Counts, LayerBuffers, LayerSizes};
use super::material::{MudCellsMaterial, MudMaterial};
use super::style::MudLayers;
use crate::model::Lattice;

/// The render state of a surface: its materials, storage buffers, layer entities and the meshes
/// of the layers that are drawn. Added by [`MudRenderPlugin`] and rebuilt by it when the
/// surface's lattice changes (a new [`MudSurface`] inserted on the entity); removing it also
/// rebuilds the layers.
///
/// Only the layers that are on have a mesh and their storage buffers: a layer turned off frees
/// them, one turned on builds them. A layer whose mesh or buffers would exceed the GPU's limits
/// (`max_buffer_size`, `max_storage_buffer_binding_size`) is not drawn, and a warning says so
/// once.
///
/// [`MudRenderPlugin`]: super::MudRenderPlugin
/// [`MudSurface`]: crate::plugin::MudSurface
#[derive(Component, Debug, Clone)]
pub struct MudRenderState {
    /// The springs' and points' material.
    pub(super) material: Handle<MudMaterial>,
    /// The mud's material.
    pub(super) cells: Handle<MudCellsMaterial>,
    /// The storage buffers the drawn layers read.
    pub(super) buffers: LayerBuffers,
    pub(super) layers: [Entity; 3],
    /// The mesh of each drawn layer, in [`LAYER_NAMES`](super::buffers::LAYER_NAMES) order.
    pub(super) meshes: [Option<Handle<Mesh>>; 3],
    /// Layers found too large for the GPU (warned about once).
    pub(super) too_large: [bool; 3],
    /// The lattice the state was built for, and its counts and sizes.
    pub(super) lattice: Weak<Lattice>,
    pub(super) counts: Counts,
    pub(super) sizes: LayerSizes,
    pub(super) spacing: f32,
    /// The rectangle the layers' `Aabb` covers (`None` until the first).
    pub(super) bounds: Option<Rect>,
}

impl MudRenderState {
    /// The material of the surface's springs and points layers.
    pub fn material(&self) -> &Handle<MudMaterial> {
        &self.material
    }

    /// The material of the surface's mud layer.
    pub fn cells_material(&self) -> &Handle<MudCellsMaterial> {
        &self.cells
    }

    /// The old name of [`cells_material`](Self::cells_material).
    #[deprecated(since = "0.5.0", note = "renamed `cells_material`; removed in 0.6")]
    pub fn plates_material(&self) -> &Handle<MudCellsMaterial> {
        self.cells_material()
    }

    /// The child entities drawing the mud, springs and points layers.
    pub fn layer_entities(&self) -> [Entity; 3] {
        self.layers
    }

    /// The layers drawn now: those on in [`MudLayers`] whose mesh and buffers fit the GPU's
    /// limits.
    pub fn drawn(&self) -> MudLayers {
        let [mud, springs, points] = self.drawn_flags();
        MudLayers {
            mud,
            springs,
            points,
        }
    }

    /// Bytes of GPU memory the surface's layers take: the vertex data of the drawn layers'
    /// meshes and the storage buffers they read (a buffer not in use takes 16 bytes). A layer
    /// that is off takes none.
    pub fn gpu_bytes(&self) -> u64 {
        self.sizes.gpu_bytes(self.drawn_flags())
    }

    /// Bytes [`MudRenderPlugin`] copies to the GPU in a frame in which the surface changed (and
    /// some camera or light sees it): the positions and the spring flags of the drawn layers,
    /// and the rest lengths and breaking strains while the springs layer is drawn. A sleeping,
    /// paused or unseen surface uploads nothing.
    ///
    /// [`MudRenderPlugin`]: super::MudRenderPlugin
    pub fn upload_bytes(&self) -> u64 {
        self.sizes.upload_bytes(self.drawn_flags())
    }

    pub(super) fn drawn_flags(&self) -> [bool; 3] {
        self.meshes.each_ref().map(Option::is_some)
    }

    /// Whether the state was built for this lattice (the same one, with the same counts).
    pub(super) fn is_built_for(&self, lattice: &Arc<Lattice>) -> bool {
        std::ptr::eq(self.lattice.as_ptr(), Arc::as_ptr(lattice))
            && self.counts == Counts::of(lattice)
    }
}
