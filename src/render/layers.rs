//! The layer entities' lifecycle in the main world: made for new surfaces, rebuilt when the
//! lattice changes, synced with [`MudLayers`], [`MudStyle`], `RenderLayers` and the bounds.

use std::sync::Arc;

use bevy::asset::Assets;
use bevy::camera::visibility::{NoAutoAabb, RenderLayers, Visibility};
use bevy::ecs::prelude::*;
use bevy::ecs::system::SystemParam;
use bevy::log::warn;
use bevy::mesh::{Mesh, Mesh2d, Mesh3d};
use bevy::pbr::MeshMaterial3d;
use bevy::render::renderer::RenderDevice;
use bevy::render::storage::ShaderBuffer;
use bevy::transform::components::Transform;

use super::buffers::{
    BUFFERS, BufferKind, BufferLimits, Counts, LAYER_NAMES, LayerBuffers, LayerSizes,
    buffer_needed, filled_buffer, gpu_buffer, uniform,
};
use super::draw2d::MudDraw2d;
use super::material::{MudCellsMaterial, MudMaterial};
use super::state::MudRenderState;
use super::style::{MudBaseMaterial, MudLayers, MudStyle, base_material};
use super::{bounds, mesh};
use crate::model::Lattice;
use crate::plugin::{MudSurface, SurfacePoints};

/// Surfaces whose points moved, whose style changed or whose layer entities were just made.
pub(super) type BoundsToCheck = Or<(
    Changed<SurfacePoints>,
    Changed<MudStyle>,
    Added<MudRenderState>,
)>;

/// Surfaces whose look changed.
pub(super) type LookChanged = Or<(Changed<MudStyle>, Changed<MudBaseMaterial>)>;

/// What [`update_bounds`] reads of a surface.
pub(super) type BoundsInputs = (
    &'static mut MudRenderState,
    &'static MudSurface,
    &'static SurfacePoints,
    Option<Ref<'static, MudStyle>>,
);

/// Keeps each surface's layer entities bounded by an `Aabb` that holds every vertex drawn (see
/// [`bounds`]), growing it with some slack when the points move out of it, so that frustum
/// culling skips a surface off screen. One pass over the points of a surface whose points moved.
pub(super) fn update_bounds(
    mut commands: Commands,
    mut surfaces: Query<BoundsInputs, BoundsToCheck>,
) {
    for (mut state, surface, points, style) in &mut surfaces {
        // A new style may change the margins and the height: start the box again.
        let restyled = style.as_ref().is_some_and(|s| s.is_changed());
        let style = style.as_deref().copied().unwrap_or_default();
        let look = uniform(&style, state.spacing, style.mud_color);
        let needed = bounds::drawn_rect(surface.lattice().bounds(), &points.positions, &look);
        let current = if restyled { None } else { state.bounds };
        let Some(rect) = bounds::grown(current, needed) else {
            continue;
        };
        // Not a change the upload needs to see.
        state.bypass_change_detection().bounds = Some(rect);
        let aabb = bounds::aabb(rect, &look);
        for layer in state.layers {
            commands.entity(layer).try_insert(aabb);
        }
    }
}

/// Surfaces whose `RenderLayers` changed or whose layer entities were just made.
pub(super) type LayersChangedOrNew = Or<(Changed<RenderLayers>, Added<MudRenderState>)>;

/// Gives the layer entities of each surface the surface's `RenderLayers` (Bevy does not pass
/// them on to children), when they change, when the layers are made, and takes them off when the
/// surface loses them. `Visibility` needs nothing: the layers inherit it.
pub(super) fn sync_render_layers(
    mut commands: Commands,
    changed: Query<(&MudRenderState, Option<&RenderLayers>), LayersChangedOrNew>,
    mut removed: RemovedComponents<RenderLayers>,
    states: Query<&MudRenderState>,
) {
    for (state, layers) in &changed {
        for layer in state.layers {
            // A layer entity may be gone with its surface by now: never panic.
            match layers {
                Some(l) => commands.entity(layer).try_insert(l.clone()),
                None => commands.entity(layer).try_remove::<RenderLayers>(),
            };
        }
    }
    for entity in removed.read() {
        if let Ok(state) = states.get(entity) {
            for layer in state.layers {
                commands.entity(layer).try_remove::<RenderLayers>();
            }
        }
    }
}

/// Rebuilds the render state of surfaces whose lattice changed (a new [`MudSurface`] inserted
/// on the entity) or that begin or stop being drawn in 2D ([`MudDraw2d`]): the state is removed (its layer entities go with it, see
/// [`despawn_layers`]) and [`attach_render_state`] makes a new one.
pub(super) fn rebuild_changed_surfaces(
    mut commands: Commands,
    changed: Query<(Entity, &MudSurface, &MudRenderState), Changed<MudSurface>>,
    drawn_2d: Query<Entity, (Added<MudDraw2d>, With<MudRenderState>)>,
    mut not_2d: RemovedComponents<MudDraw2d>,
) {
    for (entity, surface, state) in &changed {
        if !state.is_built_for(surface.lattice()) {
            commands.entity(entity).try_remove::<MudRenderState>();
        }
    }
    // Drawn in 2D from now on, or no longer: the layers are made again with the other meshes.
    if cfg!(feature = "render2d") {
        for entity in drawn_2d.iter().chain(not_2d.read()) {
            if let Ok(mut e) = commands.get_entity(entity) {
                e.try_remove::<MudRenderState>();
            }
        }
    }
}

/// When a [`MudRenderState`] goes (removed, or its entity despawned), its layer entities go
/// with it; their meshes, the material and the buffers are freed with their last handles.
pub(super) fn despawn_layers(
    removed: On<Remove, MudRenderState>,
    states: Query<&MudRenderState>,
    mut commands: Commands,
) {
    if let Ok(state) = states.get(removed.entity) {
        for layer in state.layers {
            if let Ok(mut e) = commands.get_entity(layer) {
                e.try_despawn();
            }
        }
    }
}

pub(super) type NewSurface<'a> = (
    Entity,
    &'a MudSurface,
    Option<&'a MudLayers>,
    Option<&'a MudStyle>,
    Option<&'a MudBaseMaterial>,
    Has<Visibility>,
);

/// The materials of the layers.
#[derive(SystemParam)]
pub(super) struct LayerMaterials<'w> {
    pub(super) debug: ResMut<'w, Assets<MudMaterial>>,
    pub(super) cells: ResMut<'w, Assets<MudCellsMaterial>>,
}

/// Gives each new surface its material and its three layer entities, with no mesh and no
/// buffer yet: [`sync_layers`] builds those of the layers that are on.
pub(super) fn attach_render_state(
    mut commands: Commands,
    new: Query<NewSurface, Without<MudRenderState>>,
    mut buffers: ResMut<Assets<ShaderBuffer>>,
    mut materials: LayerMaterials,
) {
    for (entity, surface, layers, style, base, has_visibility) in &new {
        let lattice = surface.lattice();
        let layers = layers.copied().unwrap_or_default();
        let style = style.copied().unwrap_or_default();
        let spacing = mesh::spacing(lattice);
        let empty = buffers.add(gpu_buffer(Vec::new()));
        let base = base_material(&style, base);
        let look = uniform(&style, spacing, base.base_color);
        let layer_buffers = LayerBuffers::new(empty);
        let material = materials.debug.add(layer_buffers.debug_material(look));
        let cells = materials.cells.add(MudCellsMaterial {
            base,
            extension: layer_buffers.cells(look),
        });
        let ids = [0, 1, 2].map(|i| {
            let mut layer = commands.spawn((
                Transform::IDENTITY,
                Visibility::Hidden,
                // Vertex positions come from the storage buffer, not from the mesh: the box is
                // ours (`update_bounds`).
                NoAutoAabb,
                ChildOf(entity),
            ));
            if i == 0 {
                layer.insert(MeshMaterial3d(cells.clone()));
            } else {
                layer.insert(MeshMaterial3d(material.clone()));
            }
            layer.id()
        });
        // The surface may be despawned by a command queued before this one: never panic.
        let mut e = commands.entity(entity);
        e.try_insert((
            MudRenderState {
                material,
                cells,
                buffers: layer_buffers,
                layers: ids,
                meshes: [None, None, None],
                too_large: [false; 3],
                lattice: Arc::downgrade(lattice),
                counts: Counts::of(lattice),
                sizes: LayerSizes::of(lattice),
                spacing,
                bounds: None,
            },
            layers,
        ));
        if !has_visibility {
            e.try_insert(Visibility::default());
        }
    }
}

pub(super) fn visibility(on: bool) -> Visibility {
    if on {
        Visibility::Inherited
    } else {
        Visibility::Hidden
    }
}

pub(super) type LayerQuery<'a> = (
    Entity,
    &'a MudSurface,
    &'a MudLayers,
    &'a mut MudRenderState,
    Has<MudDraw2d>,
);

/// Surfaces whose layers were switched, or whose render state is new.
pub(super) type LayersToSync = Or<(Changed<MudLayers>, Added<MudRenderState>)>;

/// The assets a layer's mesh and buffers live in.
#[derive(SystemParam)]
pub(super) struct LayerAssets<'w> {
    pub(super) meshes: ResMut<'w, Assets<Mesh>>,
    pub(super) buffers: ResMut<'w, Assets<ShaderBuffer>>,
    pub(super) materials: LayerMaterials<'w>,
}

/// Applies [`MudLayers`] to new surfaces and after a change: builds the mesh and buffers of
/// each layer turned on (unless they exceed the GPU's limits: a warning, once, and the layer is
/// not drawn), frees those of each layer turned off, and shows or hides the layer entities.
pub(super) fn sync_layers(
    mut commands: Commands,
    mut surfaces: Query<LayerQuery, LayersToSync>,
    mut vis: Query<&mut Visibility>,
    assets: LayerAssets,
    device: Option<Res<RenderDevice>>,
    lower: Option<Res<BufferLimits>>,
) {
    let LayerAssets {
        mut meshes,
        mut buffers,
        mut materials,
    } = assets;
    let mut read_limits = None;
    for (entity, surface, layers, mut state, is_2d) in &mut surfaces {
        let lattice = surface.lattice();
        if !state.is_built_for(lattice) {
            // Rebuilt next frame (see `rebuild_changed_surfaces`).
            continue;
        }
        let limits = *read_limits
            .get_or_insert_with(|| BufferLimits::get(device.as_deref(), lower.as_deref()));
        let on = [layers.mud, layers.springs, layers.points];
        let state = &mut *state;
        for i in 0..3 {
            let layer = state.layers[i];
            if on[i] && state.meshes[i].is_none() {
                if let Some(why) = state.sizes.over_limit(i, limits) {
                    if !state.too_large[i] {
                        state.too_large[i] = true;
                        warn!(
                            "bevy_mudcrack: surface {entity}: the {} layer is not drawn: {why} \
                             (use a smaller lattice or turn the layer off)",
                            LAYER_NAMES[i]
                        );
                    }
                } else {
                    let mesh = match i {
                        0 => mesh::mud_mesh(lattice),
                        1 => mesh::spring_mesh(lattice),
                        _ => mesh::point_mesh(lattice),
                    };
                    let handle = meshes.add(mesh);
                    if is_2d && cfg!(feature = "render2d") {
                        commands.entity(layer).try_insert(Mesh2d(handle.clone()));
                    } else {
                        commands.entity(layer).try_insert(Mesh3d(handle.clone()));
                    }
                    state.meshes[i] = Some(handle);
                }
            } else if !on[i]
                && let Some(handle) = state.meshes[i].take()
            {
                commands.entity(layer).try_remove::<(Mesh3d, Mesh2d)>();
                meshes.remove(&handle);
            }
            if let Ok(mut v) = vis.get_mut(layer) {
                v.set_if_neq(visibility(state.meshes[i].is_some()));
            }
        }
        // The buffers the drawn layers read; the others are the empty one.
        let drawn = state.drawn_flags();
        let mut changed = false;
        let slots = &mut state.buffers;
        for (i, &(kind, _, _)) in BUFFERS.iter().enumerate() {
            let need = buffer_needed(i, drawn);
            let has = slots.slots[i] != slots.empty;
            if need && !has {
                slots.slots[i] = buffers.add(initial_buffer(kind, lattice));
            } else if !need && has {
                buffers.remove(&slots.slots[i]);
                slots.slots[i] = slots.empty.clone();
            } else {
                continue;
            }
            changed = true;
        }
        if changed {
            if let Some(mut m) = materials.debug.get_mut(&state.material) {
                *m = slots.debug_material(m.look);
            }
            if let Some(mut m) = materials.cells.get_mut(&state.cells) {
                m.extension = slots.cells(m.extension.look);
            }
        }
    }
}

/// The [`BufferKind::Drying`] buffer of a surface that has not shrunk: the mud as long as its
/// springs at first.
const DRYING_AT_FIRST: [f32; 4] = [1.0, 0.0, 0.0, 0.0];

/// Buffer `kind` of a layer as it starts: the lattice's positions and tables, every spring alive
/// (the first upload writes the simulation's state).
pub(super) fn initial_buffer(kind: BufferKind, lattice: &Lattice) -> ShaderBuffer {
    let springs = lattice.spring_count();
    match kind {
        BufferKind::Positions | BufferKind::InitialPositions => {
            gpu_buffer(bytemuck::cast_slice(lattice.positions()).to_vec())
        }
        BufferKind::Alive => gpu_buffer(vec![1; springs.next_multiple_of(4)]),
        BufferKind::RestLengths | BufferKind::BreakingStrains => filled_buffer(1.0f32, springs),
        BufferKind::Triangles => {
            gpu_buffer(bytemuck::cast_slice(&mesh::triangle_table(lattice)).to_vec())
        }
        BufferKind::Ends => gpu_buffer(bytemuck::cast_slice(lattice.springs()).to_vec()),
        BufferKind::RimMarks => gpu_buffer(vec![0; lattice.point_count().next_multiple_of(4)]),
        BufferKind::Crossings => gpu_buffer(vec![128; springs.next_multiple_of(4)]),
        BufferKind::Drying => gpu_buffer(bytemuck::cast_slice(&DRYING_AT_FIRST).to_vec()),
    }
}

pub(super) type LookQuery<'a> = (
    Option<&'a MudStyle>,
    Option<&'a MudBaseMaterial>,
    &'a MudRenderState,
);

/// Writes a changed, added or removed [`MudStyle`] or [`MudBaseMaterial`] into the surface's
/// materials (a removed one falls back to the default style or the style's matte material).
pub(super) fn sync_style(
    changed: Query<Entity, LookChanged>,
    mut removed_base: RemovedComponents<MudBaseMaterial>,
    mut removed_style: RemovedComponents<MudStyle>,
    surfaces: Query<LookQuery>,
    mut materials: LayerMaterials,
) {
    let removed = removed_base.read().chain(removed_style.read());
    for entity in changed.iter().chain(removed) {
        let Ok((style, base, state)) = surfaces.get(entity) else {
            continue;
        };
        let style = style.copied().unwrap_or_default();
        let base = base_material(&style, base);
        let look = uniform(&style, state.spacing, base.base_color);
        if let Some(mut m) = materials.debug.get_mut(&state.material) {
            m.look = look;
        }
        if let Some(mut m) = materials.cells.get_mut(&state.cells) {
            m.base = base;
            m.extension.look = look;
        }
    }
}
