//! Drawing surfaces (feature `render`, on by default).
//!
//! [`MudRenderPlugin`] gives every [`MudSurface`] entity three child entities, one per layer
//! ([`MudLayers`]): the **mud** (the lattice's triangles over a dark crack floor, a triangle with
//! broken springs cut into the pieces its corners keep so that a crack is as wide as it opened,
//! see [`crate::crack_edges`]), the **springs** (each live spring as a thin quad colored by
//! ε/ε_T) and the **points**. Each layer is one mesh and one draw; a mesh vertex is one `u32`
//! naming its element and corner, and the vertex shader reads the point positions and the
//! springs' flags (and for the springs layer rest lengths and breaking strains) from storage
//! buffers that are copied as they are from the simulation's arrays once per frame, during
//! extraction, into buffers that live on the GPU; it derives which pieces each triangle keeps and
//! each spring's strain itself. No entity or transform per spring, no work per spring on the CPU
//! except in frames springs broke (the cracks' crossings are placed again: a pass over the spring
//! flags and a few over the broken springs), and nothing is allocated per frame. Only the
//! layers that are on have a mesh and buffers (see [`MudRenderState`]).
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
//! The layers inherit the surface's `Visibility`, get its `RenderLayers`, and carry an `Aabb`
//! that holds everything they draw, so frustum culling skips a surface off screen.
//!
//! The mud layer is drawn through Bevy's PBR ([`MudCellsMaterial`], an extension of
//! `StandardMaterial`): it is lit by every light of the scene, casts and receives shadows, and is
//! in the prepass (SSAO, TAA, depth of field) and deferred rendering like any `StandardMaterial`
//! mesh. [`MudBaseMaterial`] gives it a `StandardMaterial` of the game's own (a color texture,
//! a normal map, roughness); without one it is made from [`MudStyle`]. The springs and points
//! layers are unlit debugging views ([`MudMaterial`]). These layers show in any `Camera3d`
//! (perspective or orthographic, which also gives a flat top-down view). For a `Camera2d`, put
//! [`MudDraw2d`] on the surface (feature `render2d`): the same layers are then `Mesh2d`s drawn
//! unlit through Bevy's 2D pipeline (`MudMaterial2d`).
//!
//! [`MudSurface`]: crate::plugin::MudSurface

mod bounds;
mod buffers;
mod draw2d;
mod edges;
mod growth;
mod layers;
mod material;
#[cfg(feature = "render2d")]
mod material2d;
mod mesh;
mod rims;
mod sight;
mod state;
mod style;
#[cfg(test)]
mod tests;
mod upload;

use bevy::app::{App, Plugin, PostUpdate};
use bevy::asset::embedded_asset;
use bevy::camera::visibility::VisibilitySystems;
use bevy::ecs::prelude::*;
use bevy::pbr::MaterialPlugin;
use bevy::render::{ExtractSchedule, RenderApp};

#[allow(deprecated)]
pub use crate::bake::images::BakedColours;
pub use crate::bake::images::{
    BakedColors, BakedCrackMaps, BakedImages, CRACK_FLOOR_OCCLUSION, baked_decal, baked_material,
};
// The bake's ECS side lives in `bake` (it draws nothing); its types stay here too, for games that
// name them through `render`.
pub use crate::bake::{BakeFailed, BakeWhenAsleep, SpringBreakTimes};
pub use draw2d::MudDraw2d;
pub use growth::{CrackGrowth, CrackGrowthMaterial, growth_material};
use layers::*;
pub use material::{MudCells, MudCellsMaterial, MudMaterial};
#[allow(deprecated)]
pub use material::{MudPlates, MudPlatesMaterial};
#[cfg(feature = "render2d")]
pub use material2d::MudMaterial2d;
pub use sight::SimulateWhileSeen;
pub use state::MudRenderState;
use style::warn_about_non_finite_styles;
pub use style::{MudBaseMaterial, MudLayers, MudStyle};
use upload::upload_surfaces;

/// Draws every [`MudSurface`]; add it beside [`MudPlugin`](crate::MudPlugin) in an app
/// with Bevy's render plugins (`DefaultPlugins`).
///
/// Surfaces without [`MudLayers`] get the default (mud only); a [`MudStyle`] sets their colors.
/// Without a renderer (e.g. under `MinimalPlugins`) the plugin only attaches the layer
/// entities and builds the meshes of the layers that are on, which nothing draws.
///
/// [`MudSurface`]: crate::plugin::MudSurface
#[derive(Debug, Clone, Copy, Default)]
pub struct MudRenderPlugin;

impl Plugin for MudRenderPlugin {
    fn build(&self, app: &mut App) {
        bevy::shader::load_shader_library!(app, "look.wgsl");
        bevy::shader::load_shader_library!(app, "lattice.wgsl");
        embedded_asset!(app, "mud.wgsl");
        embedded_asset!(app, "cells.wgsl");
        embedded_asset!(app, "growth.wgsl");
        embedded_asset!(app, "rims.wgsl");
        app.register_type::<MudLayers>()
            .register_type::<MudStyle>()
            .register_type::<SimulateWhileSeen>()
            .register_type::<MudDraw2d>()
            .add_plugins((
                MaterialPlugin::<MudMaterial>::default(),
                MaterialPlugin::<MudCellsMaterial>::default(),
                MaterialPlugin::<CrackGrowthMaterial>::default(),
            ));
        #[cfg(feature = "render2d")]
        {
            embedded_asset!(app, "mud2d.wgsl");
            app.add_plugins(bevy::sprite_render::Material2dPlugin::<MudMaterial2d>::default());
        }
        add_main_world_systems(app);
        if let Some(render_app) = app.get_sub_app_mut(RenderApp) {
            render_app.add_systems(ExtractSchedule, upload_surfaces);
        }
        rims::add_to(app);
    }
}

/// The main-world part of [`MudRenderPlugin`] (all that runs without a renderer).
fn add_main_world_systems(app: &mut App) {
    // The bake's break-time record reads these; the simulation plugin adds them too.
    app.add_message::<crate::plugin::SpringBroken>();
    app.add_observer(despawn_layers)
        .add_observer(sight::release_on_remove)
        .add_systems(
            PostUpdate,
            (
                (
                    rebuild_changed_surfaces,
                    attach_render_state,
                    sync_layers,
                    edges::update_crack_edges,
                    (sync_style, warn_about_non_finite_styles),
                    sync_render_layers,
                    update_bounds,
                    crate::bake::plugin::bake_systems(),
                )
                    .chain()
                    .before(VisibilitySystems::CheckVisibility),
                // Lights mark what they see too: the final word comes after this set.
                sight::hold_unseen_surfaces
                    .after(VisibilitySystems::MarkNewlyHiddenEntitiesInvisible),
            )
                .in_set(MudRenderSystems),
        );
    #[cfg(feature = "render2d")]
    app.add_systems(
        PostUpdate,
        (
            material2d::detach_2d_materials.before(rebuild_changed_surfaces),
            (
                material2d::attach_2d_materials,
                material2d::sync_2d_materials,
            )
                .chain()
                .after(sync_style)
                .before(VisibilitySystems::CheckVisibility),
        )
            .in_set(MudRenderSystems),
    );
    #[cfg(not(feature = "render2d"))]
    app.add_systems(PostUpdate, draw2d::warn_without_2d.in_set(MudRenderSystems));
}

/// The main-world systems of [`MudRenderPlugin`] (in `PostUpdate`): they rebuild the render
/// state of surfaces whose lattice changed, attach the layer entities to new surfaces and apply
/// [`MudLayers`] and [`MudStyle`] changes.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MudRenderSystems;

/// The main-world part of the render plugin, without a renderer (for tests).
#[cfg(test)]
pub(crate) fn main_world_app() -> App {
    use bevy::asset::{AssetApp, AssetPlugin};
    use bevy::mesh::Mesh;
    use bevy::render::storage::ShaderBuffer;
    let mut app = App::new();
    app.add_plugins((bevy::MinimalPlugins, AssetPlugin::default()))
        .init_asset::<Mesh>()
        .init_asset::<ShaderBuffer>()
        .init_asset::<MudMaterial>()
        .init_asset::<MudCellsMaterial>()
        .init_asset::<bevy::image::Image>();
    #[cfg(feature = "render2d")]
    app.init_asset::<MudMaterial2d>();
    add_main_world_systems(&mut app);
    app
}
