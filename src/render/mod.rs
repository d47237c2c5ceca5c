//! Drawing surfaces (feature `render`, on by default).
//!
//! [`MudRenderPlugin`] gives every [`MudSurface`] entity three child entities, one per layer
//! ([`MudLayers`]): the **mud** (the lattice's triangles, each drawn while its three springs
//! live, over a dark crack floor), the **springs** (each live spring as a thin quad coloured by
//! ε/ε_T) and the **points**. Each layer is one mesh and one draw; a mesh vertex is one `u32`
//! naming its element and corner, and the vertex shader reads the point positions and the
//! springs' flags (and for the springs layer rest lengths and breaking strains) from storage
//! buffers that are copied as they are from the simulation's arrays once per frame, during
//! extraction, into buffers that live on the GPU; it derives which triangles are whole and each
//! spring's strain itself. No entity or transform per spring, no work per spring on the CPU,
//! and nothing is allocated per frame. Only the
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
//! The mud layer is drawn through Bevy's PBR ([`MudPlatesMaterial`], an extension of
//! `StandardMaterial`): it is lit by every light of the scene, casts and receives shadows, and is
//! in the prepass (SSAO, TAA, depth of field) and deferred rendering like any `StandardMaterial`
//! mesh. [`MudBaseMaterial`] gives it a `StandardMaterial` of the game's own (a colour texture,
//! a normal map, roughness); without one it is made from [`MudStyle`]. The springs and points
//! layers are unlit debugging views ([`MudMaterial`]). These layers show in any `Camera3d`
//! (perspective or orthographic, which also gives a flat top-down view). For a `Camera2d`, put
//! [`MudDraw2d`] on the surface (feature `render2d`): the same layers are then `Mesh2d`s drawn
//! unlit through Bevy's 2D pipeline (`MudMaterial2d`).

use std::sync::{Arc, Weak};

pub(crate) mod baked;
mod bounds;
mod draw2d;
mod growth;
mod material;
#[cfg(feature = "render2d")]
mod material2d;
mod mesh;
mod rims;
mod sight;
mod stats;

use bevy::app::{App, Plugin, PostUpdate};
use bevy::asset::{Assets, Handle, RenderAssetUsages, embedded_asset};
use bevy::camera::visibility::{
    NoAutoAabb, RenderLayers, ViewVisibility, Visibility, VisibilitySystems,
};
use bevy::color::{Color, ColorToComponents, LinearRgba};
use bevy::ecs::entity::EntityHashSet;
use bevy::ecs::prelude::*;
use bevy::ecs::reflect::ReflectComponent;
use bevy::ecs::system::SystemParam;
use bevy::log::warn;
use bevy::math::{Rect, Vec4};
use bevy::mesh::{Mesh, Mesh2d, Mesh3d};
use bevy::pbr::{MaterialPlugin, MeshMaterial3d, StandardMaterial};
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;
use bevy::render::render_asset::RenderAssets;
use bevy::render::renderer::{RenderDevice, RenderQueue};
use bevy::render::storage::{GpuShaderBuffer, ShaderBuffer};
use bevy::render::{Extract, ExtractSchedule, RenderApp};
use bevy::transform::components::Transform;

pub use baked::{
    BakedColours, BakedCrackMaps, BakedImages, CRACK_FLOOR_OCCLUSION, baked_decal, baked_material,
};
// The bake's ECS side lives in `bake` (it draws nothing); its types stay here too, for games that
// name them through `render`.
pub use crate::bake::{BakeFailed, BakeWhenAsleep, SpringBreakTimes};
pub use draw2d::MudDraw2d;
pub use growth::{CrackGrowth, CrackGrowthMaterial, growth_material};
use material::MudUniform;
pub use material::{MudMaterial, MudPlates, MudPlatesMaterial};
#[cfg(feature = "render2d")]
pub use material2d::MudMaterial2d;
pub use sight::SimulateWhileSeen;
#[allow(deprecated)]
pub use stats::{MudFrameStats, MudStatsPlugin, SurfaceStats};

use crate::model::Lattice;
use crate::model::health::check_shapes;
use crate::plugin::{MudSurface, SurfacePoints, SurfaceSprings};

/// Draws every [`MudSurface`]; add it beside [`MudcrackPlugin`](crate::MudcrackPlugin) in an app
/// with Bevy's render plugins (`DefaultPlugins`).
///
/// Surfaces without [`MudLayers`] get the default (mud only); a [`MudStyle`] sets their colours.
/// Without a renderer (e.g. under `MinimalPlugins`) the plugin only attaches the layer
/// entities and builds the meshes of the layers that are on, which nothing draws.
#[derive(Debug, Clone, Copy, Default)]
pub struct MudRenderPlugin;

impl Plugin for MudRenderPlugin {
    fn build(&self, app: &mut App) {
        bevy::shader::load_shader_library!(app, "look.wgsl");
        bevy::shader::load_shader_library!(app, "lattice.wgsl");
        embedded_asset!(app, "mud.wgsl");
        embedded_asset!(app, "plates.wgsl");
        embedded_asset!(app, "growth.wgsl");
        embedded_asset!(app, "rims.wgsl");
        app.register_type::<MudLayers>()
            .register_type::<MudStyle>()
            .register_type::<SimulateWhileSeen>()
            .register_type::<MudDraw2d>()
            .add_plugins((
                MaterialPlugin::<MudMaterial>::default(),
                MaterialPlugin::<MudPlatesMaterial>::default(),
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

/// Surfaces whose points moved, whose style changed or whose layer entities were just made.
type BoundsToCheck = Or<(
    Changed<SurfacePoints>,
    Changed<MudStyle>,
    Added<MudRenderState>,
)>;

/// Surfaces whose look changed.
type LookChanged = Or<(Changed<MudStyle>, Changed<MudBaseMaterial>)>;

/// What [`update_bounds`] reads of a surface.
type BoundsInputs = (
    &'static mut MudRenderState,
    &'static MudSurface,
    &'static SurfacePoints,
    Option<Ref<'static, MudStyle>>,
);

/// Keeps each surface's layer entities bounded by an `Aabb` that holds every vertex drawn (see
/// [`bounds`]), growing it with some slack when the points move out of it, so that frustum
/// culling skips a surface off screen. One pass over the points of a surface whose points moved.
fn update_bounds(mut commands: Commands, mut surfaces: Query<BoundsInputs, BoundsToCheck>) {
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
type LayersChangedOrNew = Or<(Changed<RenderLayers>, Added<MudRenderState>)>;

/// Gives the layer entities of each surface the surface's `RenderLayers` (Bevy does not pass
/// them on to children), when they change, when the layers are made, and takes them off when the
/// surface loses them. `Visibility` needs nothing: the layers inherit it.
fn sync_render_layers(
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

/// The main-world systems of [`MudRenderPlugin`] (in `PostUpdate`): they rebuild the render
/// state of surfaces whose lattice changed, attach the layer entities to new surfaces and apply
/// [`MudLayers`] and [`MudStyle`] changes.
#[derive(SystemSet, Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MudRenderSystems;

/// Which layers of a surface are drawn. A layer that is off has no mesh and no buffers of its
/// own (they are built when it is turned on and freed when it is turned off), so it costs
/// neither memory nor uploads.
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
    /// How far plate rims curl up as they dry, in lattice spacings above the plate (0: flat
    /// plates). A point of the mud rises by it once one of its springs broke; the mud's
    /// normals follow the tilted triangles, so a low sun draws the rims.
    pub curl: f32,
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
            curl: 0.35,
        }
    }
}

impl MudStyle {
    /// Its numbers that are not finite (NaN or infinite), by field name. They are drawn with
    /// their default values instead, and the render plugin warns once per change of the style.
    pub fn non_finite_fields(&self) -> Vec<&'static str> {
        let mut style = *self;
        style
            .numbers_mut()
            .into_iter()
            .filter(|(_, value)| !value.is_finite())
            .map(|(name, _)| name)
            .collect()
    }

    /// This style with every number that is not finite replaced by its default, as drawn.
    pub fn finite(&self) -> Self {
        let (mut style, mut default) = (*self, Self::default());
        for ((_, value), (_, fallback)) in
            style.numbers_mut().into_iter().zip(default.numbers_mut())
        {
            if !value.is_finite() {
                *value = *fallback;
            }
        }
        style
    }

    /// Every number of the style with its field name (the colours are not among them).
    fn numbers_mut(&mut self) -> [(&'static str, &mut f32); 7] {
        [
            ("variation", &mut self.variation),
            ("rim_darkening", &mut self.rim_darkening),
            ("thickness", &mut self.thickness),
            ("line_width", &mut self.line_width),
            ("point_size", &mut self.point_size),
            ("roughness", &mut self.roughness),
            ("curl", &mut self.curl),
        ]
    }
}

/// Warns about a style whose numbers are not all finite when it is added or changed (it is
/// drawn with their defaults: see [`MudStyle::finite`]), so a NaN in a game's style reads as
/// one line in its log instead of mud that vanishes.
fn warn_about_non_finite_styles(styles: Query<(Entity, &MudStyle), Changed<MudStyle>>) {
    for (entity, style) in &styles {
        let bad = style.non_finite_fields();
        if !bad.is_empty() {
            warn!(
                "bevy_mudcrack: surface {entity}: MudStyle {} not finite, drawn with the \
                 default instead",
                bad.join(", ")
            );
        }
    }
}

/// The `StandardMaterial` a surface's mud layer is drawn with: its base colour and colour
/// texture, roughness, normal map, reflectance, ... as on any mesh (UVs are the points' initial
/// local coordinates (x, −y) in the surface's units: scale them with `uv_transform`). Optional:
/// without it the mud is a matte material of [`MudStyle::mud_color`] and
/// [`MudStyle::roughness`]. The style's variation and rim darkening apply on top, and the crack
/// floor keeps [`MudStyle::floor_color`]. Changes apply on the next frame.
#[derive(Component, Debug, Clone, Default)]
pub struct MudBaseMaterial(pub StandardMaterial);

/// The mud layer's `StandardMaterial` for a surface: its own [`MudBaseMaterial`], else a matte
/// one from its style.
fn base_material(style: &MudStyle, base: Option<&MudBaseMaterial>) -> StandardMaterial {
    match base {
        Some(base) => base.0.clone(),
        None => StandardMaterial {
            base_color: style.mud_color,
            perceptual_roughness: style.finite().roughness,
            reflectance: 0.3,
            ..StandardMaterial::default()
        },
    }
}

/// The render state of a surface: its materials, storage buffers, layer entities and the meshes
/// of the layers that are drawn. Added by [`MudRenderPlugin`] and rebuilt by it when the
/// surface's lattice changes (a new [`MudSurface`] inserted on the entity); removing it also
/// rebuilds the layers.
///
/// Only the layers that are on have a mesh and their storage buffers: a layer turned off frees
/// them, one turned on builds them. A layer whose mesh or buffers would exceed the GPU's limits
/// (`max_buffer_size`, `max_storage_buffer_binding_size`) is not drawn, and a warning says so
/// once.
#[derive(Component, Debug, Clone)]
pub struct MudRenderState {
    /// The springs' and points' material.
    material: Handle<MudMaterial>,
    /// The mud's material.
    plates: Handle<MudPlatesMaterial>,
    /// The storage buffers the drawn layers read.
    buffers: LayerBuffers,
    layers: [Entity; 3],
    /// The mesh of each drawn layer, in [`LAYER_NAMES`] order.
    meshes: [Option<Handle<Mesh>>; 3],
    /// Layers found too large for the GPU (warned about once).
    too_large: [bool; 3],
    /// The lattice the state was built for, and its counts and sizes.
    lattice: Weak<Lattice>,
    counts: Counts,
    sizes: LayerSizes,
    spacing: f32,
    /// The rectangle the layers' `Aabb` covers (`None` until the first).
    bounds: Option<Rect>,
}

/// Points, springs and triangles of the lattice a render state was built for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Counts {
    points: usize,
    springs: usize,
    triangles: usize,
}

impl Counts {
    fn of(lattice: &Lattice) -> Self {
        Self {
            points: lattice.point_count(),
            springs: lattice.spring_count(),
            triangles: lattice.triangles().len(),
        }
    }
}

/// The layers, in the order of [`MudRenderState::layer_entities`].
const LAYER_NAMES: [&str; 3] = ["mud", "springs", "points"];
/// The size of the buffer bound in the place of one not in use (the smallest storage buffer).
const EMPTY_BUFFER_BYTES: u64 = 16;

impl MudRenderState {
    /// The material of the surface's springs and points layers.
    pub fn material(&self) -> &Handle<MudMaterial> {
        &self.material
    }

    /// The material of the surface's mud layer.
    pub fn plates_material(&self) -> &Handle<MudPlatesMaterial> {
        &self.plates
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
    pub fn upload_bytes(&self) -> u64 {
        self.sizes.upload_bytes(self.drawn_flags())
    }

    fn drawn_flags(&self) -> [bool; 3] {
        self.meshes.each_ref().map(Option::is_some)
    }

    /// Whether the state was built for this lattice (the same one, with the same counts).
    fn is_built_for(&self, lattice: &Arc<Lattice>) -> bool {
        std::ptr::eq(self.lattice.as_ptr(), Arc::as_ptr(lattice))
            && self.counts == Counts::of(lattice)
    }
}

/// A layer material (they bind the same buffers, see `lattice.wgsl`) with `look` and the
/// buffers of a [`LayerBuffers`].
macro_rules! layer_material {
    ($material:ident, $look:expr, $buffers:expr) => {{
        let get = |kind| $buffers.get(kind).clone();
        $material {
            look: $look,
            positions: get(BufferKind::Positions),
            alive: get(BufferKind::Alive),
            initial_positions: get(BufferKind::InitialPositions),
            triangles: get(BufferKind::Triangles),
            ends: get(BufferKind::Ends),
            rest_lengths: get(BufferKind::RestLengths),
            breaking_strains: get(BufferKind::BreakingStrains),
            marks: get(BufferKind::RimMarks),
        }
    }};
}

/// The storage buffers of a surface's layers, in [`BUFFERS`] order. A buffer no drawn layer
/// reads is `empty`.
#[derive(Debug, Clone)]
struct LayerBuffers {
    /// Bound in the place of every buffer not in use (16 bytes).
    empty: Handle<ShaderBuffer>,
    /// One per [`BufferKind`].
    slots: [Handle<ShaderBuffer>; BUFFERS.len()],
}

impl LayerBuffers {
    fn new(empty: Handle<ShaderBuffer>) -> Self {
        Self {
            slots: std::array::from_fn(|_| empty.clone()),
            empty,
        }
    }

    fn get(&self, kind: BufferKind) -> &Handle<ShaderBuffer> {
        &self.slots[kind as usize]
    }

    /// The springs' and points' material, reading these buffers.
    fn debug_material(&self, look: MudUniform) -> MudMaterial {
        layer_material!(MudMaterial, look, self)
    }

    /// The mud's material extension, reading these buffers.
    fn plates(&self, look: MudUniform) -> MudPlates {
        layer_material!(MudPlates, look, self)
    }

    /// The layers' 2D material, reading these buffers.
    #[cfg(feature = "render2d")]
    fn material_2d(&self, look: MudUniform) -> MudMaterial2d {
        layer_material!(MudMaterial2d, look, self)
    }
}

/// The storage buffers the layers read. The first four are written every frame from the
/// simulation's arrays as they are (no per-spring work on the CPU); the rest are built once.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BufferKind {
    /// Point positions (every layer), 8 bytes a point.
    Positions,
    /// Spring flags, one byte a spring (mud and springs).
    Alive,
    /// Rest lengths (springs), 4 bytes a spring.
    RestLengths,
    /// Breaking strains (springs), 4 bytes a spring.
    BreakingStrains,
    /// Initial point positions (mud: the floor, UVs and the look), 8 bytes a point.
    InitialPositions,
    /// Corners and springs of each triangle (mud), 24 bytes a triangle.
    Triangles,
    /// The two ends of each spring (springs), 8 bytes a spring.
    Ends,
    /// Which points are on a crack's rim (mud), one byte a point, written on the GPU by the
    /// rim pass ([`rims`]) whenever the spring flags are uploaded.
    RimMarks,
}

impl BufferKind {
    /// Whether the buffer is written from the simulation's arrays every frame they change (else
    /// it is built once from the lattice).
    fn is_per_frame(self) -> bool {
        matches!(
            self,
            Self::Positions | Self::Alive | Self::RestLengths | Self::BreakingStrains
        )
    }
}

/// Every [`BufferKind`], with the layers (mud, springs, points) that read it and its name in
/// warnings.
const BUFFERS: [(BufferKind, [bool; 3], &str); 8] = [
    (BufferKind::Positions, [true; 3], "point position"),
    (BufferKind::Alive, [true, true, false], "spring flag"),
    (BufferKind::RestLengths, [false, true, false], "rest length"),
    (
        BufferKind::BreakingStrains,
        [false, true, false],
        "breaking strain",
    ),
    (
        BufferKind::InitialPositions,
        [true, false, false],
        "initial position",
    ),
    (
        BufferKind::Triangles,
        [true, false, false],
        "triangle table",
    ),
    (BufferKind::Ends, [false, true, false], "spring end"),
    (BufferKind::RimMarks, [true, false, false], "rim mark"),
];

/// Whether a drawn layer reads buffer `i` of [`BUFFERS`].
fn buffer_needed(i: usize, drawn: [bool; 3]) -> bool {
    (0..3).any(|layer| drawn[layer] && BUFFERS[i].1[layer])
}

/// Bytes of each layer's mesh and of each storage buffer for a lattice, and the elements each
/// layer's packed vertices name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct LayerSizes {
    /// Vertex data of the mud, springs and points meshes.
    vertex_bytes: [u64; 3],
    /// One per [`BUFFERS`] entry.
    buffers: [u64; BUFFERS.len()],
    /// The largest count of elements each layer's vertices name.
    elements: [u64; 3],
}

impl LayerSizes {
    fn of(lattice: &Lattice) -> Self {
        let counts = Counts::of(lattice);
        let (points, springs, triangles) = (
            counts.points as u64,
            counts.springs as u64,
            counts.triangles as u64,
        );
        let v = mesh::VERTEX_BYTES;
        let buffers = BUFFERS.map(|(kind, _, _)| match kind {
            BufferKind::Positions | BufferKind::InitialPositions => 8 * points,
            BufferKind::Alive => springs.next_multiple_of(4),
            BufferKind::RestLengths | BufferKind::BreakingStrains => 4 * springs,
            BufferKind::Triangles => 4 * mesh::TABLE_WORDS * triangles,
            BufferKind::Ends => 8 * springs,
            BufferKind::RimMarks => points.next_multiple_of(4),
        });
        Self {
            vertex_bytes: [
                mesh::mud_vertex_count(lattice) as u64 * v,
                6 * springs * v,
                6 * points * v,
            ],
            buffers,
            elements: [triangles.max(points), springs, points],
        }
    }

    /// Bytes of GPU memory with the `drawn` layers (mud, springs, points) drawn: their meshes'
    /// vertex data, the buffers they read, 16 bytes for each buffer not in use and for the
    /// empty buffer bound in their place.
    fn gpu_bytes(&self, drawn: [bool; 3]) -> u64 {
        let meshes: u64 = (0..3)
            .filter(|&i| drawn[i])
            .map(|i| self.vertex_bytes[i])
            .sum();
        let buffers: u64 = (0..BUFFERS.len())
            .map(|i| {
                if buffer_needed(i, drawn) {
                    self.buffers[i].max(EMPTY_BUFFER_BYTES)
                } else {
                    EMPTY_BUFFER_BYTES
                }
            })
            .sum();
        meshes + buffers + EMPTY_BUFFER_BYTES
    }

    /// Bytes written in a frame with the `drawn` layers: the per-frame buffers they read.
    fn upload_bytes(&self, drawn: [bool; 3]) -> u64 {
        (0..BUFFERS.len())
            .filter(|&i| BUFFERS[i].0.is_per_frame() && buffer_needed(i, drawn))
            .map(|i| self.buffers[i])
            .sum()
    }

    /// Why layer `i` cannot be drawn within `limits`: the first of its buffers over a limit,
    /// or more elements than its packed vertices can name.
    fn over_limit(&self, i: usize, limits: BufferLimits) -> Option<String> {
        let layer = LAYER_NAMES[i];
        if self.elements[i] > mesh::MAX_ELEMENTS[i] {
            return Some(format!(
                "the {layer} layer names {} elements, more than its vertices can hold ({})",
                self.elements[i],
                mesh::MAX_ELEMENTS[i]
            ));
        }
        let storage = (0..BUFFERS.len())
            .filter(|&b| BUFFERS[b].1[i])
            .map(|b| (BUFFERS[b].2, "storage buffer", self.buffers[b], true));
        std::iter::once(("mesh", "vertex buffer", self.vertex_bytes[i], false))
            .chain(storage)
            .find_map(|(what, buffer, bytes, storage)| {
                let (limit, name) = if bytes > limits.buffer {
                    (limits.buffer, "max_buffer_size")
                } else if storage && bytes > limits.storage_binding {
                    (limits.storage_binding, "max_storage_buffer_binding_size")
                } else {
                    return None;
                };
                Some(format!(
                    "its {what} {buffer} would take {bytes} bytes, over this GPU's {name} of \
                     {limit} bytes"
                ))
            })
    }
}

/// The GPU's limits on buffer sizes that matter to the layers, read from the
/// [`RenderDevice`]; a `BufferLimits` resource in the main world lowers them (for tests). With
/// neither, nothing is limited (nothing is drawn either).
#[derive(Resource, Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct BufferLimits {
    /// `max_storage_buffer_binding_size`.
    pub storage_binding: u64,
    /// `max_buffer_size`.
    pub buffer: u64,
}

impl BufferLimits {
    const NONE: Self = Self {
        storage_binding: u64::MAX,
        buffer: u64::MAX,
    };

    fn get(device: Option<&RenderDevice>, lower: Option<&BufferLimits>) -> Self {
        let device = device.map_or(Self::NONE, |d| {
            let l = d.limits();
            Self {
                storage_binding: l.max_storage_buffer_binding_size,
                buffer: l.max_buffer_size,
            }
        });
        let lower = lower.copied().unwrap_or(Self::NONE);
        Self {
            storage_binding: device.storage_binding.min(lower.storage_binding),
            buffer: device.buffer.min(lower.buffer),
        }
    }
}

/// The look uniform of a surface with `style`, lattice spacing `spacing` and mud base colour
/// `mud_color` (the deferred path tints the floor relative to it).
fn uniform(style: &MudStyle, spacing: f32, mud_color: Color) -> MudUniform {
    let style = style.finite();
    let a = spacing;
    MudUniform {
        mud_color: Vec4::from_array(LinearRgba::from(mud_color).to_f32_array()),
        floor_color: Vec4::from_array(LinearRgba::from(style.floor_color).to_f32_array()),
        sizes: Vec4::new(
            style.thickness * a,
            0.5 * style.line_width * a,
            0.5 * style.point_size * a,
            style.variation,
        ),
        extra: Vec4::new(a, style.rim_darkening, style.roughness, style.curl * a),
    }
}

/// A storage buffer holding `data` (padded to at least 16 bytes), uploaded once and then
/// written in place.
fn gpu_buffer(mut data: Vec<u8>) -> ShaderBuffer {
    data.resize(data.len().max(EMPTY_BUFFER_BYTES as usize), 0);
    ShaderBuffer {
        data: Some(data),
        asset_usage: RenderAssetUsages::RENDER_WORLD,
        ..ShaderBuffer::default()
    }
}

/// A storage buffer of `len` copies of `value`.
fn filled_buffer<T: bytemuck::Pod>(value: T, len: usize) -> ShaderBuffer {
    gpu_buffer(bytemuck::bytes_of(&value).repeat(len))
}

/// Rebuilds the render state of surfaces whose lattice changed (a new [`MudSurface`] inserted
/// on the entity) or that begin or stop being drawn in 2D ([`MudDraw2d`]): the state is removed (its layer entities go with it, see
/// [`despawn_layers`]) and [`attach_render_state`] makes a new one.
fn rebuild_changed_surfaces(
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
fn despawn_layers(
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

type NewSurface<'a> = (
    Entity,
    &'a MudSurface,
    Option<&'a MudLayers>,
    Option<&'a MudStyle>,
    Option<&'a MudBaseMaterial>,
    Has<Visibility>,
);

/// The materials of the layers.
#[derive(SystemParam)]
struct LayerMaterials<'w> {
    debug: ResMut<'w, Assets<MudMaterial>>,
    plates: ResMut<'w, Assets<MudPlatesMaterial>>,
}

/// Gives each new surface its material and its three layer entities, with no mesh and no
/// buffer yet: [`sync_layers`] builds those of the layers that are on.
fn attach_render_state(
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
        let plates = materials.plates.add(MudPlatesMaterial {
            base,
            extension: layer_buffers.plates(look),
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
                layer.insert(MeshMaterial3d(plates.clone()));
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
                plates,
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

fn visibility(on: bool) -> Visibility {
    if on {
        Visibility::Inherited
    } else {
        Visibility::Hidden
    }
}

type LayerQuery<'a> = (
    Entity,
    &'a MudSurface,
    &'a MudLayers,
    &'a mut MudRenderState,
    Has<MudDraw2d>,
);

/// Surfaces whose layers were switched, or whose render state is new.
type LayersToSync = Or<(Changed<MudLayers>, Added<MudRenderState>)>;

/// The assets a layer's mesh and buffers live in.
#[derive(SystemParam)]
struct LayerAssets<'w> {
    meshes: ResMut<'w, Assets<Mesh>>,
    buffers: ResMut<'w, Assets<ShaderBuffer>>,
    materials: LayerMaterials<'w>,
}

/// Applies [`MudLayers`] to new surfaces and after a change: builds the mesh and buffers of
/// each layer turned on (unless they exceed the GPU's limits: a warning, once, and the layer is
/// not drawn), frees those of each layer turned off, and shows or hides the layer entities.
fn sync_layers(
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
            if let Some(mut m) = materials.plates.get_mut(&state.plates) {
                m.extension = slots.plates(m.extension.look);
            }
        }
    }
}

/// Buffer `kind` of a layer as it starts: the lattice's positions and tables, every spring alive
/// (the first upload writes the simulation's state).
fn initial_buffer(kind: BufferKind, lattice: &Lattice) -> ShaderBuffer {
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
    }
}

type LookQuery<'a> = (
    Option<&'a MudStyle>,
    Option<&'a MudBaseMaterial>,
    &'a MudRenderState,
);

/// Writes a changed, added or removed [`MudStyle`] or [`MudBaseMaterial`] into the surface's
/// materials (a removed one falls back to the default style or the style's matte material).
fn sync_style(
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
        if let Some(mut m) = materials.plates.get_mut(&state.plates) {
            m.base = base;
            m.extension.look = look;
        }
    }
}

type UploadQuery<'a> = (
    Entity,
    &'a MudSurface,
    Ref<'a, MudRenderState>,
    Ref<'a, SurfacePoints>,
    Ref<'a, SurfaceSprings>,
);

/// Whether a surface's arrays fit its lattice and its render state was built for that
/// lattice, so that the upload indexes nothing out of bounds.
fn fits_render_state(
    surface: &MudSurface,
    state: &MudRenderState,
    points: &SurfacePoints,
    springs: &SurfaceSprings,
) -> bool {
    // `is_built_for` compares the lattice's counts too.
    let lattice = surface.lattice();
    state.is_built_for(lattice) && check_shapes(lattice, points, springs).is_ok()
}

/// Render world, during extraction: copies each drawn surface's positions and spring flags (and,
/// for the springs layer, rest lengths and breaking strains) into its GPU buffers as they are,
/// with no work per spring on the CPU (the shaders derive triangle flags and strain ratios, the
/// rim pass the points on a crack's rim),
/// when they changed since the last frame (a sleeping or paused surface costs nothing) or were
/// never written, and some camera or light sees one of its layers (a surface off screen costs no
/// upload). Only the buffers of drawn layers are written; a surface whose arrays do not have the
/// lengths its render state was built for (a new lattice not rebuilt yet) is skipped that frame.
fn upload_surfaces(
    surfaces: Extract<Query<UploadQuery>>,
    views: Extract<Query<&ViewVisibility>>,
    gpu: Res<RenderAssets<GpuShaderBuffer>>,
    queue: Res<RenderQueue>,
    mut rim_jobs: ResMut<rims::RimJobs>,
    mut scratch: Local<UploadScratch>,
) {
    let UploadScratch {
        uploaded,
        still_uploaded,
    } = &mut *scratch;
    still_uploaded.clear();
    for (entity, surface, state, points, springs) in &surfaces {
        let drawn = state.drawn_flags();
        // Arrays that no longer fit the lattice (a component replaced from outside; the
        // simulation stops such a surface) or a lattice not rebuilt yet: draw nothing new
        // rather than read out of bounds.
        if !drawn.contains(&true) || !fits_render_state(surface, &state, &points, &springs) {
            continue;
        }
        // Nothing draws a surface no camera or light sees: it is written when it is seen again.
        if !sight::any_layer_seen(&state, &views) {
            continue;
        }
        let changed = points.is_changed() || springs.is_changed() || state.is_changed();
        if uploaded.contains(&entity) && !changed {
            still_uploaded.insert(entity);
            continue;
        }
        // Until every buffer in use exists on the GPU, a surface is written again every frame.
        let mut written = true;
        for (i, &(kind, _, _)) in BUFFERS.iter().enumerate() {
            if !kind.is_per_frame() || !buffer_needed(i, drawn) {
                continue;
            }
            let bytes: &[u8] = match kind {
                BufferKind::Positions => bytemuck::cast_slice(&points.positions),
                BufferKind::Alive => bytemuck::cast_slice(&springs.alive),
                BufferKind::RestLengths => bytemuck::cast_slice(&springs.rest_lengths),
                BufferKind::BreakingStrains => bytemuck::cast_slice(&springs.breaking_strain),
                BufferKind::InitialPositions
                | BufferKind::Triangles
                | BufferKind::Ends
                | BufferKind::RimMarks => continue,
            };
            written &= match gpu.get(state.buffers.get(kind)) {
                Some(buffer) => write_padded(&queue, &buffer.buffer, bytes),
                None => bytes.is_empty(),
            };
        }
        if written {
            still_uploaded.insert(entity);
        }
        // New spring flags under the mud: its rim marks are rewritten before it is drawn.
        if drawn[0] {
            let get = |kind| gpu.get(state.buffers.get(kind)).map(|b| b.buffer.clone());
            let buffers = [
                BufferKind::Triangles,
                BufferKind::Alive,
                BufferKind::RimMarks,
            ];
            if let [Some(triangles), Some(alive), Some(marks)] = buffers.map(get) {
                rim_jobs.push(rims::RimJob {
                    triangles,
                    alive,
                    marks,
                    triangle_count: state.counts.triangles as u32,
                });
            }
        }
    }
    std::mem::swap(uploaded, still_uploaded);
}

/// Writes `bytes` at the start of `buffer`, the last partial word (a byte array's tail) padded
/// with zeros: the GPU copies whole 4-byte words. `false` if the buffer is too small.
fn write_padded(
    queue: &RenderQueue,
    buffer: &bevy::render::render_resource::Buffer,
    bytes: &[u8],
) -> bool {
    let whole = bytes.len() & !3;
    if buffer.size() < bytes.len().next_multiple_of(4) as u64 {
        return false;
    }
    if whole > 0 {
        queue.write_buffer(buffer, 0, &bytes[..whole]);
    }
    if whole < bytes.len() {
        let mut tail = [0u8; 4];
        tail[..bytes.len() - whole].copy_from_slice(&bytes[whole..]);
        queue.write_buffer(buffer, whole as u64, &tail);
    }
    true
}

/// What [`upload_surfaces`] keeps from frame to frame: the surfaces whose buffers are up to date.
#[derive(Default)]
struct UploadScratch {
    uploaded: EntityHashSet,
    still_uploaded: EntityHashSet,
}

/// The main-world part of the render plugin, without a renderer (for tests).
#[cfg(test)]
pub(crate) fn main_world_app() -> App {
    use bevy::asset::{AssetApp, AssetPlugin};
    let mut app = App::new();
    app.add_plugins((bevy::MinimalPlugins, AssetPlugin::default()))
        .init_asset::<Mesh>()
        .init_asset::<ShaderBuffer>()
        .init_asset::<MudMaterial>()
        .init_asset::<MudPlatesMaterial>()
        .init_asset::<bevy::image::Image>();
    #[cfg(feature = "render2d")]
    app.init_asset::<MudMaterial2d>();
    add_main_world_systems(&mut app);
    app
}

#[cfg(test)]
mod tests {
    use bevy::math::Vec2;

    use super::*;
    use crate::model::{Lattice, SimParams};
    use crate::plugin::SurfaceControl;

    fn render_app() -> App {
        main_world_app()
    }

    fn grid(w: usize, h: usize) -> Lattice {
        Lattice::grid(w, h).spacing(0.1).build().unwrap()
    }

    #[test]
    fn render_layer_boxes_hold_the_points_and_grow_with_them() {
        use bevy::camera::primitives::Aabb;
        let mut app = render_app();
        let e = spawn(&mut app, grid(6, 5), MudLayers::default());
        let layers = state(&app, e).layer_entities();
        let boxes = |app: &App| layers.map(|l| *app.world().get::<Aabb>(l).expect("a box"));
        let holds = |aabb: &Aabb, p: Vec2| {
            let (lo, hi) = (aabb.min(), aabb.max());
            lo.x <= p.x && p.x <= hi.x && lo.y <= p.y && p.y <= hi.y
        };
        let first = boxes(&app);
        let positions = app
            .world()
            .get::<SurfacePoints>(e)
            .unwrap()
            .positions
            .clone();
        for aabb in &first {
            assert!(positions.iter().all(|&p| holds(aabb, p)));
            assert_eq!(aabb.min().z, 0.0);
            assert!(aabb.max().z > 0.0);
        }
        // A point far outside: the boxes grow to hold it.
        let far = Vec2::new(100.0, -50.0);
        app.world_mut()
            .get_mut::<SurfacePoints>(e)
            .unwrap()
            .positions_mut()[3] = far;
        app.update();
        let second = boxes(&app);
        assert!(second.iter().all(|aabb| holds(aabb, far)));
        assert_ne!(first[0].max(), second[0].max());
        // Moving back inside keeps the box (no shrinking every frame).
        app.world_mut()
            .get_mut::<SurfacePoints>(e)
            .unwrap()
            .positions_mut()[3] = positions[3];
        app.update();
        assert_eq!(boxes(&app)[0].max(), second[0].max());
    }

    #[test]
    fn render_layers_of_a_surface_reach_its_layer_entities() {
        let mut app = render_app();
        let e = spawn(&mut app, grid(6, 5), MudLayers::default());
        let layers = state(&app, e).layer_entities();
        let on = |app: &App| layers.map(|l| app.world().get::<RenderLayers>(l).cloned());
        assert_eq!(on(&app), [None, None, None]);
        app.world_mut().entity_mut(e).insert(RenderLayers::layer(3));
        app.update();
        assert_eq!(on(&app), [(); 3].map(|()| Some(RenderLayers::layer(3))));
        app.world_mut().entity_mut(e).insert(RenderLayers::layer(5));
        app.update();
        assert_eq!(on(&app), [(); 3].map(|()| Some(RenderLayers::layer(5))));
        app.world_mut().entity_mut(e).remove::<RenderLayers>();
        app.update();
        assert_eq!(on(&app), [None, None, None]);
        // A surface spawned with layers gives them to its layer entities from the start.
        let f = app
            .world_mut()
            .spawn((
                MudSurface::new(grid(6, 5), SimParams::default()).unwrap(),
                RenderLayers::layer(2),
            ))
            .id();
        app.update();
        for layer in state(&app, f).layer_entities() {
            assert_eq!(
                app.world().get::<RenderLayers>(layer),
                Some(&RenderLayers::layer(2))
            );
        }
    }

    fn spawn(app: &mut App, lattice: Lattice, layers: MudLayers) -> Entity {
        let surface = MudSurface::new(lattice, SimParams::default()).unwrap();
        let e = app.world_mut().spawn((surface, layers)).id();
        // Two frames: the second sees the handles the first dropped.
        app.update();
        app.update();
        e
    }

    fn state(app: &App, e: Entity) -> MudRenderState {
        app.world().get::<MudRenderState>(e).unwrap().clone()
    }

    fn set_layers(app: &mut App, e: Entity, layers: MudLayers) {
        *app.world_mut().get_mut::<MudLayers>(e).unwrap() = layers;
        app.update();
        app.update();
    }

    /// Every mesh's vertex bytes and every storage buffer's bytes in the assets.
    fn asset_bytes(app: &App) -> (Vec<u64>, Vec<u64>) {
        let meshes = app.world().resource::<Assets<Mesh>>();
        let buffers = app.world().resource::<Assets<ShaderBuffer>>();
        let mut m: Vec<u64> = meshes
            .iter()
            .map(|(_, m)| m.get_vertex_buffer_size() as u64)
            .collect();
        let mut b: Vec<u64> = buffers
            .iter()
            .map(|(_, b)| b.data.as_ref().map_or(0, |d| d.len() as u64))
            .collect();
        m.sort_unstable();
        b.sort_unstable();
        (m, b)
    }

    const NO_LAYERS: MudLayers = MudLayers {
        mud: false,
        springs: false,
        points: false,
    };

    #[test]
    fn a_surface_simulated_only_while_seen_is_held_until_a_layer_is_seen() {
        let mut app = render_app();
        let e = spawn(&mut app, grid(6, 5), MudLayers::default());
        let held = |app: &App| {
            app.world()
                .get::<SurfaceControl>(e)
                .unwrap()
                .is_out_of_sight()
        };
        // Without the component nothing is held, seen or not.
        assert!(!held(&app));
        app.world_mut().entity_mut(e).insert(SimulateWhileSeen);
        app.update();
        // No camera (nothing marks the layers visible): held.
        assert!(held(&app));
        let [mud, ..] = state(&app, e).layer_entities();
        app.world_mut()
            .entity_mut(mud)
            .insert(ViewVisibility::VISIBLE);
        app.update();
        assert!(!held(&app));
        app.world_mut()
            .entity_mut(mud)
            .insert(ViewVisibility::HIDDEN);
        app.update();
        assert!(held(&app));
        // Holding is not a change to the control (which would wake a sleeping surface).
        let control = app.world().entity(e).get_ref::<SurfaceControl>().unwrap();
        assert!(!control.is_changed());
        app.world_mut().entity_mut(e).remove::<SimulateWhileSeen>();
        assert!(!held(&app));
    }

    #[cfg(feature = "render2d")]
    #[test]
    fn a_surface_drawn_in_2d_has_2d_meshes_and_material_and_goes_back_to_3d() {
        use bevy::sprite_render::MeshMaterial2d;
        let mut app = render_app();
        let lattice = grid(6, 5);
        let springs_layer = MudLayers {
            springs: true,
            ..Default::default()
        };
        let surface = MudSurface::new(lattice, SimParams::default()).unwrap();
        let e = app
            .world_mut()
            .spawn((surface, springs_layer, MudDraw2d))
            .id();
        for _ in 0..3 {
            app.update();
        }
        let layers = state(&app, e).layer_entities();
        let world = app.world();
        for layer in &layers[..2] {
            assert!(world.get::<Mesh2d>(*layer).is_some());
            assert!(world.get::<Mesh3d>(*layer).is_none());
        }
        for layer in layers {
            assert!(world.get::<MeshMaterial2d<MudMaterial2d>>(layer).is_some());
            assert!(world.get::<MeshMaterial3d<MudMaterial>>(layer).is_none());
            assert!(
                world
                    .get::<MeshMaterial3d<MudPlatesMaterial>>(layer)
                    .is_none()
            );
        }
        // The 2D material binds the buffers the layers' 3D material holds.
        let debug = world.resource::<Assets<MudMaterial>>();
        let m = debug.get(state(&app, e).material()).unwrap();
        let handle = &world
            .get::<MeshMaterial2d<MudMaterial2d>>(layers[0])
            .unwrap()
            .0;
        let two_d = world
            .resource::<Assets<MudMaterial2d>>()
            .get(handle)
            .unwrap();
        assert_eq!(two_d.triangles, m.triangles);
        assert_eq!(two_d.ends, m.ends);
        assert_ne!(m.triangles, m.ends);
        // No longer 2D: new layer entities, drawn in 3D.
        app.world_mut().entity_mut(e).remove::<MudDraw2d>();
        for _ in 0..3 {
            app.update();
        }
        let again = state(&app, e).layer_entities();
        assert_ne!(again, layers);
        let world = app.world();
        assert!(world.get::<Mesh3d>(again[0]).is_some());
        assert!(
            world
                .get::<MeshMaterial3d<MudPlatesMaterial>>(again[0])
                .is_some()
        );
        assert!(
            world
                .get::<MeshMaterial2d<MudMaterial2d>>(again[0])
                .is_none()
        );
        assert!(world.get_entity(layers[0]).is_err());
    }

    #[test]
    fn a_base_material_reaches_the_mud_and_its_removal_restores_the_style() {
        let mut app = render_app();
        let e = spawn(&mut app, grid(6, 5), MudLayers::default());
        let base_color = |app: &App| {
            let plates = app.world().resource::<Assets<MudPlatesMaterial>>();
            let handle = state(app, e).plates_material().clone();
            plates.get(&handle).unwrap().base.base_color
        };
        assert_eq!(base_color(&app), MudStyle::default().mud_color);
        let red = Color::srgb(0.8, 0.1, 0.1);
        app.world_mut()
            .entity_mut(e)
            .insert(MudBaseMaterial(StandardMaterial::from_color(red)));
        app.update();
        assert_eq!(base_color(&app), red);
        app.world_mut().entity_mut(e).remove::<MudBaseMaterial>();
        app.update();
        assert_eq!(base_color(&app), MudStyle::default().mud_color);
    }

    #[test]
    fn layers_that_are_off_allocate_no_mesh_and_no_buffer() {
        let mut app = render_app();
        let e = spawn(&mut app, grid(12, 10), NO_LAYERS);
        let s = state(&app, e);
        assert_eq!(s.drawn(), NO_LAYERS);
        let (meshes, buffers) = asset_bytes(&app);
        assert!(meshes.is_empty(), "{meshes:?}");
        // Only the 16-byte buffer bound in the place of the others.
        assert_eq!(buffers, vec![EMPTY_BUFFER_BYTES]);
        assert_eq!(
            s.gpu_bytes(),
            (BUFFERS.len() as u64 + 1) * EMPTY_BUFFER_BYTES
        );
        for layer in s.layer_entities() {
            assert!(app.world().get::<Mesh3d>(layer).is_none());
            assert_eq!(
                app.world().get::<Visibility>(layer),
                Some(&Visibility::Hidden)
            );
        }
    }

    /// The sizes of the buffers a surface of `lattice` with only the mud layer holds, sorted:
    /// the empty one, spring flags (a byte each), positions and initial positions, the triangle
    /// table and the rim marks (a byte a point).
    fn mud_layer_buffer_bytes(lattice: &Lattice) -> Vec<u64> {
        let (points, springs, tris) = (
            lattice.point_count() as u64,
            lattice.spring_count() as u64,
            lattice.triangles().len() as u64,
        );
        let mut bytes = vec![
            EMPTY_BUFFER_BYTES,
            springs.next_multiple_of(4),
            8 * points,
            8 * points,
            24 * tris,
            points.next_multiple_of(4),
        ];
        bytes.sort_unstable();
        bytes
    }

    #[test]
    fn the_default_mud_layer_has_only_its_mesh_and_buffers() {
        let mut app = render_app();
        let lattice = grid(12, 10);
        let mud_bytes = mesh::mud_vertex_count(&lattice) as u64 * mesh::VERTEX_BYTES;
        let want = mud_layer_buffer_bytes(&lattice);
        let e = spawn(&mut app, lattice, MudLayers::default());
        let s = state(&app, e);
        assert_eq!(s.drawn(), MudLayers::default());
        let (meshes, buffers) = asset_bytes(&app);
        assert_eq!(meshes, vec![mud_bytes]);
        assert_eq!(buffers, want);
        // The springs layer's rest lengths, breaking strains and ends are the empty one, counted
        // once for each.
        assert_eq!(
            s.gpu_bytes(),
            mud_bytes + want.iter().sum::<u64>() + 3 * EMPTY_BUFFER_BYTES
        );
        let [mud, springs, _] = s.layer_entities();
        assert!(app.world().get::<Mesh3d>(mud).is_some());
        assert!(app.world().get::<Mesh3d>(springs).is_none());
        let material = app.world().resource::<Assets<MudMaterial>>();
        let m = material.get(s.material()).unwrap();
        let b = &s.buffers;
        assert_eq!(m.ends, b.empty);
        assert_eq!(m.positions, *b.get(BufferKind::Positions));
        let plates = app.world().resource::<Assets<MudPlatesMaterial>>();
        let p = plates.get(s.plates_material()).unwrap();
        assert_ne!(p.extension.triangles, b.empty);
        assert_eq!(p.extension.triangles, *b.get(BufferKind::Triangles));
        assert_eq!(p.extension.alive, *b.get(BufferKind::Alive));
        assert_eq!(p.extension.positions, m.positions);
        // The mud layer draws with the PBR material, the others with the debugging one.
        assert!(
            app.world()
                .get::<MeshMaterial3d<MudPlatesMaterial>>(mud)
                .is_some()
        );
        assert!(
            app.world()
                .get::<MeshMaterial3d<MudMaterial>>(springs)
                .is_some()
        );
    }

    #[test]
    fn a_layer_turned_on_builds_its_mesh_and_turned_off_frees_it() {
        let mut app = render_app();
        let lattice = grid(9, 8);
        let springs = lattice.spring_count() as u64;
        let e = spawn(&mut app, lattice, MudLayers::default());
        let before = asset_bytes(&app);
        set_layers(
            &mut app,
            e,
            MudLayers {
                springs: true,
                ..Default::default()
            },
        );
        let (meshes, buffers) = asset_bytes(&app);
        assert_eq!(meshes.len(), 2);
        assert!(meshes.contains(&(6 * springs * mesh::VERTEX_BYTES)));
        // Rest lengths and breaking strains (4 bytes a spring), ends (8).
        assert_eq!(buffers.iter().filter(|&&b| b == 4 * springs).count(), 2);
        assert!(buffers.contains(&(8 * springs)));
        assert!(state(&app, e).drawn().springs);
        set_layers(&mut app, e, MudLayers::default());
        assert_eq!(asset_bytes(&app), before);
        let s = state(&app, e);
        assert!(app.world().get::<Mesh3d>(s.layer_entities()[1]).is_none());
        set_layers(&mut app, e, NO_LAYERS);
        assert_eq!(asset_bytes(&app), (vec![], vec![EMPTY_BUFFER_BYTES]));
    }

    #[test]
    fn a_new_lattice_on_the_entity_rebuilds_the_render_state() {
        let mut app = render_app();
        let e = spawn(&mut app, grid(6, 5), MudLayers::default());
        // Only the layer entities: a clone of the state would keep its assets alive.
        let old_layers = state(&app, e).layer_entities();
        let lattice = grid(11, 9);
        let mud_bytes = mesh::mud_vertex_count(&lattice) as u64 * mesh::VERTEX_BYTES;
        let want = mud_layer_buffer_bytes(&lattice);
        let surface = MudSurface::new(lattice, SimParams::default()).unwrap();
        app.world_mut().entity_mut(e).insert(surface);
        // The old materials go a frame after their entities, their buffers a frame after them.
        for _ in 0..3 {
            app.update();
        }
        let new = state(&app, e);
        let surface = app.world().get::<MudSurface>(e).unwrap();
        assert!(new.is_built_for(surface.lattice()));
        for layer in old_layers {
            assert!(
                app.world().get_entity(layer).is_err(),
                "old layer {layer} left"
            );
        }
        for layer in new.layer_entities() {
            assert_eq!(
                app.world().get::<ChildOf>(layer).map(|c| c.parent()),
                Some(e)
            );
        }
        // Only the new lattice's mesh and buffers are left.
        assert_eq!(asset_bytes(&app), (vec![mud_bytes], want));
        // New parameters on the same lattice rebuild nothing.
        let mut surface = app.world_mut().get_mut::<MudSurface>(e).unwrap();
        let params = SimParams {
            alpha: 0.7,
            ..surface.params().clone()
        };
        surface.set_params(params).unwrap();
        app.update();
        assert_eq!(state(&app, e).layer_entities(), new.layer_entities());
    }

    #[test]
    fn a_layer_over_the_gpu_limits_is_not_drawn() {
        let mut app = render_app();
        let lattice = grid(10, 10);
        let (springs, tris) = (
            lattice.spring_count() as u64,
            lattice.triangles().len() as u64,
        );
        // The mud's triangle table is one byte over the storage binding limit; the springs and
        // points layers fit.
        app.insert_resource(BufferLimits {
            storage_binding: 24 * tris - 1,
            buffer: u64::MAX,
        });
        let all = MudLayers {
            mud: true,
            springs: true,
            points: true,
        };
        let e = spawn(&mut app, lattice, all);
        let s = state(&app, e);
        assert_eq!(s.drawn(), MudLayers { mud: false, ..all });
        assert_eq!(s.too_large, [true, false, false]);
        let (meshes, buffers) = asset_bytes(&app);
        assert_eq!(meshes.len(), 2);
        assert!(!buffers.contains(&(24 * tris)));
        assert!(app.world().get::<Mesh3d>(s.layer_entities()[0]).is_none());
        let why = s.sizes.over_limit(
            0,
            BufferLimits::get(
                None,
                Some(&BufferLimits {
                    storage_binding: 24 * tris - 1,
                    buffer: u64::MAX,
                }),
            ),
        );
        assert_eq!(
            why.as_deref(),
            Some(&*format!(
                "its triangle table storage buffer would take {} bytes, over this GPU's \
                 max_storage_buffer_binding_size of {} bytes",
                24 * tris,
                24 * tris - 1
            ))
        );

        // The spring mesh over max_buffer_size: the springs layer is not drawn, the others are.
        let mut app2 = render_app();
        app2.insert_resource(BufferLimits {
            storage_binding: u64::MAX,
            buffer: 6 * springs * mesh::VERTEX_BYTES - 1,
        });
        let e = spawn(&mut app2, grid(10, 10), all);
        assert_eq!(
            state(&app2, e).drawn(),
            MudLayers {
                springs: false,
                ..all
            }
        );

        // Positions over the limit: no layer at all.
        let mut app3 = render_app();
        app3.insert_resource(BufferLimits {
            storage_binding: 8,
            buffer: u64::MAX,
        });
        let e = spawn(&mut app3, grid(4, 4), all);
        assert_eq!(state(&app3, e).drawn(), NO_LAYERS);
        assert_eq!(asset_bytes(&app3), (vec![], vec![EMPTY_BUFFER_BYTES]));
    }

    #[test]
    fn a_layer_naming_more_elements_than_its_vertices_hold_is_not_drawn() {
        let mut sizes = LayerSizes::of(&grid(4, 4));
        assert_eq!(sizes.over_limit(2, BufferLimits::NONE), None);
        sizes.elements[2] = (1 << 28) + 1;
        let why = sizes.over_limit(2, BufferLimits::NONE).unwrap();
        assert!(why.contains("more than its vertices can hold"), "{why}");
    }

    #[test]
    fn a_million_points_take_47_bytes_per_spring_with_the_mud_and_44_with_the_springs() {
        let lattice = grid(1000, 1000);
        let springs = lattice.spring_count() as u64;
        assert_eq!(springs, 2_996_001);
        let sizes = LayerSizes::of(&lattice);
        // Mud: its mesh (17 970 012 vertices of 4 bytes: three a triangle, six for its side
        // wall, 5 994 for the floor), positions and initial positions, a byte per spring, the
        // triangle table (24 bytes for each of 1 996 002 triangles), a byte per point of rim
        // marks, and the empty buffer four times (for the springs layer's three and as itself).
        let mud_only = sizes.gpu_bytes([true, false, false]);
        let mud_mesh = 4 * (9 * 1_996_002 + 5_994);
        assert_eq!(
            mud_only,
            mud_mesh + 2 * 8_000_000 + 2_996_004 + 47_904_048 + 1_000_000 + 4 * 16
        );
        assert_eq!(mud_only, 139_780_164);
        // 46.7 bytes per spring (docs/rendering.md gives the earlier layouts' figures).
        assert_eq!(mud_only / springs, 46);
        // The springs layer alone: its mesh (6 vertices a spring), positions, flags, rest
        // lengths, breaking strains, ends.
        let springs_only = sizes.gpu_bytes([false, true, false]);
        assert_eq!(
            springs_only,
            24 * springs + 8_000_000 + 2_996_004 + 16 * springs + 4 * 16
        );
        assert_eq!(springs_only / springs, 43);
        // Uploaded in a frame: positions and flags (3.7 bytes per spring), and with the springs
        // layer rest lengths and breaking strains too.
        let mud_uploads = sizes.upload_bytes([true, false, false]);
        assert_eq!(mud_uploads, 8_000_000 + 2_996_004);
        assert_eq!(
            sizes.upload_bytes([true, true, false]),
            mud_uploads + 8 * springs
        );
        // Every layer.
        let every = sizes.gpu_bytes([true; 3]);
        assert_eq!(every - 16, 283_620_140);
        assert_eq!((every - 16) / springs, 94);
    }

    #[test]
    fn a_style_with_a_nan_is_drawn_with_that_field_s_default() {
        let style = MudStyle {
            curl: f32::NAN,
            thickness: f32::INFINITY,
            ..MudStyle::default()
        };
        assert_eq!(style.non_finite_fields(), ["thickness", "curl"]);
        assert_eq!(style.finite(), MudStyle::default());
        assert!(MudStyle::default().non_finite_fields().is_empty());
        let look = uniform(&style, 1.0, style.mud_color);
        assert_eq!(look, uniform(&MudStyle::default(), 1.0, style.mud_color));
        assert!(look.extra.is_finite() && look.sizes.is_finite());
    }

    #[test]
    fn arrays_shorter_than_the_lattice_are_not_uploaded() {
        let mut app = render_app();
        let e = spawn(&mut app, grid(5, 5), MudLayers::default());
        let world = app.world();
        let (surface, s) = (
            world.get::<MudSurface>(e).unwrap(),
            world.get::<MudRenderState>(e).unwrap(),
        );
        let points = world.get::<SurfacePoints>(e).unwrap().clone();
        let springs = world.get::<SurfaceSprings>(e).unwrap().clone();
        assert!(fits_render_state(surface, s, &points, &springs));
        let short_points = SurfacePoints::default();
        assert!(!fits_render_state(surface, s, &short_points, &springs));
        let short_springs = SurfaceSprings::default();
        assert!(!fits_render_state(surface, s, &points, &short_springs));
    }
}
