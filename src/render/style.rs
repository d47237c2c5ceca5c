//! The components a game puts on a surface to choose what is drawn and how it looks: [`MudLayers`],
//! [`MudStyle`] and [`MudBaseMaterial`].

use bevy::color::Color;
use bevy::ecs::prelude::*;
use bevy::ecs::reflect::ReflectComponent;
use bevy::log::warn;
use bevy::pbr::StandardMaterial;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;

/// Which layers of a surface are drawn. A layer that is off has no mesh and no buffers of its
/// own (they are built when it is turned on and freed when it is turned off), so it costs
/// neither memory nor uploads.
#[derive(Component, Reflect, Debug, Clone, Copy, PartialEq, Eq)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct MudLayers {
    /// The mud: live triangles over the crack floor.
    pub mud: bool,
    /// Every live spring as a thin line colored by its strain over its breaking strain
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
    /// Base color of the dried mud.
    pub mud_color: Color,
    /// Color of the crack floor, seen through open cracks.
    pub floor_color: Color,
    /// How much brightness varies across the mud (blotches, grain, per triangle); 0 = flat.
    pub variation: f32,
    /// How much the mud darkens towards a crack's edge, 0 to 1 (it also draws a broken spring
    /// that has not opened as a hairline).
    pub rim_darkening: f32,
    /// Height of the mud above the crack floor, in lattice spacings.
    pub thickness: f32,
    /// Width of the spring lines, in lattice spacings.
    pub line_width: f32,
    /// Size of the point squares, in lattice spacings.
    pub point_size: f32,
    /// Perceptual roughness of the mud, 0 to 1.
    pub roughness: f32,
    /// How far cell rims curl up as they dry, in lattice spacings above the cell (0, the
    /// default: flat cells). A point of the mud rises by it once one of its springs broke; the
    /// mud's normals follow the tilted triangles, so a low sun draws the rims (and, up close,
    /// the lattice's triangles between the raised points and the smooth cut edge).
    pub curl: f32,
    /// How far plate edges wiggle, as a fraction of a spring (0 to
    /// [`MAX_ROUGHNESS`](crate::crack_edges::crossings::MAX_ROUGHNESS), 0.15 by default; 0: as
    /// smooth as the crack's crossings): each crossing moves along its spring by a fixed smooth
    /// noise a little over a spacing across, so plates do not read as polygons. The bake draws
    /// the same edges with the same value in `BakeSettings::edge_roughness`.
    pub edge_roughness: f32,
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
            curl: 0.0,
            edge_roughness: 0.15,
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

    /// Every number of the style with its field name (the colors are not among them).
    pub(super) fn numbers_mut(&mut self) -> [(&'static str, &mut f32); 8] {
        [
            ("variation", &mut self.variation),
            ("rim_darkening", &mut self.rim_darkening),
            ("thickness", &mut self.thickness),
            ("line_width", &mut self.line_width),
            ("point_size", &mut self.point_size),
            ("roughness", &mut self.roughness),
            ("curl", &mut self.curl),
            ("edge_roughness", &mut self.edge_roughness),
        ]
    }
}

/// Warns about a style whose numbers are not all finite when it is added or changed (it is
/// drawn with their defaults: see [`MudStyle::finite`]), so a NaN in a game's style reads as
/// one line in its log instead of mud that vanishes.
pub(super) fn warn_about_non_finite_styles(styles: Query<(Entity, &MudStyle), Changed<MudStyle>>) {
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

/// The `StandardMaterial` a surface's mud layer is drawn with: its base color and color
/// texture, roughness, normal map, reflectance, ... as on any mesh (UVs are the points' initial
/// local coordinates (x, −y) in the surface's units: scale them with `uv_transform`). Optional:
/// without it the mud is a matte material of [`MudStyle::mud_color`] and
/// [`MudStyle::roughness`]. The style's variation and rim darkening apply on top, and the crack
/// floor keeps [`MudStyle::floor_color`]. Changes apply on the next frame.
#[derive(Component, Debug, Clone, Default)]
pub struct MudBaseMaterial(pub StandardMaterial);

/// The mud layer's `StandardMaterial` for a surface: its own [`MudBaseMaterial`], else a matte
/// one from its style.
pub(super) fn base_material(style: &MudStyle, base: Option<&MudBaseMaterial>) -> StandardMaterial {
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
