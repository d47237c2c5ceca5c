//! Drawing surfaces (feature `render`, on by default).
//!
//! [`MudRenderPlugin`] gives every [`MudSurface`] entity three child entities, one per layer
//! ([`MudLayers`]): the **mud** (the lattice's triangles, each drawn while its three springs
//! live, over a dark crack floor), the **springs** (each live spring as a thin quad coloured by
//! ε/ε_T) and the **points**. Each layer is one mesh and one draw; the meshes hold only indices,
//! and the vertex shader reads the point positions, spring strain ratios and triangle flags from
//! storage buffers that are written straight from the simulation's arrays once per frame, during
//! extraction, into buffers that live on the GPU. No entity or transform per spring, and nothing
//! is allocated per frame once the scratch arrays have grown to the largest surface.
//!
//! The surface is drawn in its entity's **local XY plane** with +Z as the mud's upper side,
//! exactly where the model's points are. To lay it on the ground of a Y-up 3D scene, rotate the
//! entity by −90° about X (local +Y then points to world −Z, local +Z to world +Y):
//!
//! ```no_run
//! # use bevy::prelude::*;
//! # use bevy_mudcrack::prelude::*;
//! # fn spawn(mut commands: Commands) -> Result<(), SurfaceError> {
//! let lattice = Lattice::grid(64, 64).spacing(0.05).build()?;
//! commands.spawn((
//!     MudSurface::new(lattice, SimParams { seed: 7, ..default() })?,
//!     Transform::from_rotation(Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2)),
//!     MudLayers { springs: true, ..default() },
//! ));
//! # Ok(()) }
//! ```
//!
//! The material is a 3D [`Material`], so the layers show in any `Camera3d` (perspective or
//! orthographic, which also gives a flat top-down view); `Camera2d` is not supported.

mod material;
mod mesh;
mod stats;

use bevy::app::{App, Plugin, PostUpdate};
use bevy::asset::{Assets, Handle, RenderAssetUsages, embedded_asset};
use bevy::camera::visibility::{NoFrustumCulling, Visibility};
use bevy::color::{Color, ColorToComponents, LinearRgba};
use bevy::ecs::entity::EntityHashSet;
use bevy::ecs::prelude::*;
use bevy::ecs::reflect::ReflectComponent;
use bevy::math::Vec4;
use bevy::mesh::{Mesh, Mesh3d};
use bevy::pbr::{MaterialPlugin, MeshMaterial3d};
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;
use bevy::render::render_asset::RenderAssets;
use bevy::render::renderer::RenderQueue;
use bevy::render::storage::{GpuShaderBuffer, ShaderBuffer};
use bevy::render::{Extract, ExtractSchedule, RenderApp};
use bevy::transform::components::Transform;

pub use material::MudMaterial;
use material::MudUniform;
#[allow(deprecated)]
pub use stats::{MudFrameStats, MudStatsPlugin, SurfaceStats};

use crate::model::health::check_shapes;
use crate::plugin::{MudSurface, SurfacePoints, SurfaceSprings};

/// Draws every [`MudSurface`]; add it beside [`MudcrackPlugin`](crate::MudcrackPlugin) in an app
/// with Bevy's render plugins (`DefaultPlugins`).
///
/// Surfaces without [`MudLayers`] get the default (mud only); a [`MudStyle`] sets their colours.
/// Without a renderer (e.g. under `MinimalPlugins`) the plugin only attaches the layer
/// entities, which nothing draws.
#[derive(Debug, Clone, Copy, Default)]
pub struct MudRenderPlugin;

impl Plugin for MudRenderPlugin {
    fn build(&self, app: &mut App) {
        embedded_asset!(app, "mud.wgsl");
        app.register_type::<MudLayers>()
            .register_type::<MudStyle>()
            .add_plugins(MaterialPlugin::<MudMaterial>::default());
        app.add_systems(
            PostUpdate,
            (attach_render_state, sync_layers, sync_style)
                .chain()
                .in_set(MudRenderSystems),
        );
        if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
            render_app.add_systems(ExtractSchedule, upload_surfaces);
        }
    }
}

/// The main-world systems of [`MudRenderPlugin`] (in `PostUpdate`): they attach the layer
/// entities to new surfaces and apply [`MudLayers`] and [`MudStyle`] changes.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MudRenderSystems;

/// Which layers of a surface are drawn. A layer that is off is hidden (not extracted, not
/// drawn) and its per-frame data is not uploaded.
#[derive(Component, Reflect, Debug, Clone, Copy, PartialEq, Eq)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct MudLayers {
    /// The mud: live triangles over the crack floor.
    pub mud: bool,
    /// Every live spring as a thin line coloured by its strain over its breaking strain
    /// (blue slack, green, yellow, red about to break). A debugging view.
    pub springs: bool,
    /// Every point as a small square (white free, black fixed). A debugging view.
    pub points: bool,
}

impl Default for MudLayers {
    fn default() -> Self {
        Self {
            mud: true,
            springs: false,
            points: false,
        }
    }
}

/// How a surface looks. Optional: surfaces without one use [`MudStyle::default`]. Changes apply
/// on the next frame.
#[derive(Component, Reflect, Debug, Clone, Copy, PartialEq)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct MudStyle {
    /// Base colour of the dried mud.
    pub mud_color: Color,
    /// Colour of the crack floor, seen through open cracks.
    pub floor_color: Color,
    /// How much brightness varies across the mud (blotches, grain, per triangle); 0 = flat.
    pub variation: f32,
    /// How much plate rims next to an open crack are darkened, 0 to 1.
    pub rim_darkening: f32,
    /// Height of the mud above the crack floor, in lattice spacings.
    pub thickness: f32,
    /// Width of the spring lines, in lattice spacings.
    pub line_width: f32,
    /// Size of the point squares, in lattice spacings.
    pub point_size: f32,
    /// Perceptual roughness of the mud, 0 to 1.
    pub roughness: f32,
}

impl Default for MudStyle {
    fn default() -> Self {
        Self {
            mud_color: Color::srgb(0.56, 0.45, 0.34),
            floor_color: Color::srgb(0.10, 0.065, 0.04),
            variation: 0.55,
            rim_darkening: 0.45,
            thickness: 0.25,
            line_width: 0.12,
            point_size: 0.22,
            roughness: 0.92,
        }
    }
}

/// The render state of a surface: its material, storage buffers and layer entities. Added by
/// [`MudRenderPlugin`]; remove it to rebuild the layers (e.g. after replacing the
/// [`MudSurface`]).
#[derive(Component, Debug, Clone)]
pub struct MudRenderState {
    material: Handle<MudMaterial>,
    positions: Handle<ShaderBuffer>,
    springs: Handle<ShaderBuffer>,
    triangles: Handle<ShaderBuffer>,
    layers: [Entity; 3],
    spacing: f32,
}

impl MudRenderState {
    /// The surface's material (shared by its three layers).
    pub fn material(&self) -> &Handle<MudMaterial> {
        &self.material
    }

    /// The child entities drawing the mud, springs and points layers.
    pub fn layer_entities(&self) -> [Entity; 3] {
        self.layers
    }
}

fn uniform(style: &MudStyle, spacing: f32) -> MudUniform {
    let a = spacing;
    MudUniform {
        mud_color: Vec4::from_array(LinearRgba::from(style.mud_color).to_f32_array()),
        floor_color: Vec4::from_array(LinearRgba::from(style.floor_color).to_f32_array()),
        sizes: Vec4::new(
            style.thickness * a,
            0.5 * style.line_width * a,
            0.5 * style.point_size * a,
            style.variation,
        ),
        extra: Vec4::new(a, style.rim_darkening, style.roughness, 0.0),
    }
}

/// A storage buffer of `bytes` (at least 16 bytes), uploaded once and then written in place.
fn gpu_buffer(bytes: &[u8]) -> ShaderBuffer {
    let mut data = bytes.to_vec();
    data.resize(data.len().max(16), 0);
    ShaderBuffer::new(&data, RenderAssetUsages::RENDER_WORLD)
}

type NewSurface<'a> = (
    Entity,
    &'a MudSurface,
    Option<&'a MudLayers>,
    Option<&'a MudStyle>,
    Has<Visibility>,
);

/// Gives each new surface its meshes, buffers, material and layer entities.
fn attach_render_state(
    mut commands: Commands,
    new: Query<NewSurface, Without<MudRenderState>>,
    mut meshes: ResMut<Assets<Mesh>>,
    mut buffers: ResMut<Assets<ShaderBuffer>>,
    mut materials: ResMut<Assets<MudMaterial>>,
) {
    for (entity, surface, layers, style, has_visibility) in &new {
        let lattice = surface.lattice();
        let layers = layers.copied().unwrap_or_default();
        let style = style.copied().unwrap_or_default();
        let spacing = mesh::spacing(lattice);

        let positions = buffers.add(gpu_buffer(bytemuck::cast_slice(lattice.positions())));
        let springs = buffers.add(gpu_buffer(bytemuck::cast_slice(&vec![
            0.0f32;
            lattice
                .spring_count()
        ])));
        let triangles = buffers.add(gpu_buffer(bytemuck::cast_slice(&vec![
            1u32;
            lattice
                .triangles()
                .len()
        ])));
        let material = materials.add(MudMaterial {
            look: uniform(&style, spacing),
            positions: positions.clone(),
            springs: springs.clone(),
            triangles: triangles.clone(),
        });

        let layer_meshes = [
            mesh::mud_mesh(lattice),
            mesh::spring_mesh(lattice),
            mesh::point_mesh(lattice),
        ];
        let on = [layers.mud, layers.springs, layers.points];
        let mut ids = [Entity::PLACEHOLDER; 3];
        for (i, m) in layer_meshes.into_iter().enumerate() {
            ids[i] = commands
                .spawn((
                    Mesh3d(meshes.add(m)),
                    MeshMaterial3d(material.clone()),
                    Transform::IDENTITY,
                    visibility(on[i]),
                    // Vertex positions come from the storage buffer, not from the mesh.
                    NoFrustumCulling,
                    ChildOf(entity),
                ))
                .id();
        }
        // The surface may be despawned by a command queued before this one: never panic.
        let mut e = commands.entity(entity);
        e.try_insert((
            MudRenderState {
                material,
                positions,
                springs,
                triangles,
                layers: ids,
                spacing,
            },
            layers,
        ));
        if !has_visibility {
            e.try_insert(Visibility::default());
        }
    }
}

fn visibility(on: bool) -> Visibility {
    if on {
        Visibility::Inherited
    } else {
        Visibility::Hidden
    }
}

/// Shows and hides layer entities after a [`MudLayers`] change.
fn sync_layers(
    surfaces: Query<(&MudLayers, &MudRenderState), Changed<MudLayers>>,
    mut vis: Query<&mut Visibility>,
) {
    for (layers, state) in &surfaces {
        let on = [layers.mud, layers.springs, layers.points];
        for (entity, on) in state.layers.iter().zip(on) {
            if let Ok(mut v) = vis.get_mut(*entity) {
                v.set_if_neq(visibility(on));
            }
        }
    }
}

/// Writes a changed [`MudStyle`] into the surface's material.
fn sync_style(
    surfaces: Query<(&MudStyle, &MudRenderState), Changed<MudStyle>>,
    mut materials: ResMut<Assets<MudMaterial>>,
) {
    for (style, state) in &surfaces {
        if let Some(mut m) = materials.get_mut(&state.material) {
            m.look = uniform(style, state.spacing);
        }
    }
}

type UploadQuery<'a> = (
    Entity,
    &'a MudSurface,
    &'a MudRenderState,
    Ref<'a, MudLayers>,
    Ref<'a, SurfacePoints>,
    Ref<'a, SurfaceSprings>,
);

/// Render world, during extraction: writes each visible surface's positions, spring strain
/// ratios and triangle flags into its GPU buffers, when they changed since the last frame (a
/// sleeping or paused surface costs nothing) or were never written. The scratch arrays are
/// reused across frames.
fn upload_surfaces(
    surfaces: Extract<Query<UploadQuery>>,
    gpu: Res<RenderAssets<GpuShaderBuffer>>,
    queue: Res<RenderQueue>,
    mut ratios: Local<Vec<f32>>,
    mut alive: Local<Vec<u32>>,
    mut uploaded: Local<EntityHashSet>,
    mut still_uploaded: Local<EntityHashSet>,
) {
    still_uploaded.clear();
    for (entity, surface, state, layers, points, springs) in &surfaces {
        if !(layers.mud || layers.springs || layers.points) {
            continue;
        }
        // Arrays that no longer fit the lattice (a component replaced from outside; the
        // simulation stops such a surface): draw nothing new rather than read out of bounds.
        if check_shapes(surface.lattice(), &points, &springs).is_err() {
            continue;
        }
        let changed = points.is_changed() || springs.is_changed() || layers.is_changed();
        if uploaded.contains(&entity) && !changed {
            still_uploaded.insert(entity);
            continue;
        }
        let write = |handle: &Handle<ShaderBuffer>, bytes: &[u8]| {
            if let Some(buffer) = gpu.get(handle)
                && buffer.buffer.size() >= bytes.len() as u64
                && !bytes.is_empty()
            {
                queue.write_buffer(&buffer.buffer, 0, bytes);
                return true;
            }
            false
        };
        // Until its buffers exist on the GPU, a surface is written again every frame.
        if write(&state.positions, bytemuck::cast_slice(&points.positions)) {
            still_uploaded.insert(entity);
        }
        if layers.springs {
            ratios.clear();
            ratios.extend((0..springs.len()).map(|i| {
                if springs.alive[i] {
                    (springs.strain(i, &points.positions) / springs.breaking_strain[i]).max(0.0)
                } else {
                    -1.0
                }
            }));
            write(&state.springs, bytemuck::cast_slice(&ratios));
        }
        if layers.mud {
            alive.clear();
            alive.extend(
                surface
                    .lattice()
                    .triangle_springs()
                    .iter()
                    .map(|s| s.iter().all(|&s| springs.alive[s as usize]) as u32),
            );
            write(&state.triangles, bytemuck::cast_slice(&alive));
        }
    }
    std::mem::swap(&mut *uploaded, &mut *still_uploaded);
}
