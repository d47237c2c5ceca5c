//! Baked crack maps as Bevy images, and a [`StandardMaterial`] that draws them: a patch that
//! costs one textured quad at run time, lit by Bevy's PBR like any other mesh.
//!
//! [`BakedImages::from_maps`] turns [`CrackMaps`] into an albedo (cells and crack floor in
//! their colors), a tangent-space normal map, a parallax depth map and the opening map of the
//! growth material ([`CrackGrowthMaterial`](crate::render::CrackGrowthMaterial)); [`baked_material`]
//! puts them on a `StandardMaterial`. [`BakeWhenAsleep`](crate::bake::BakeWhenAsleep) does it
//! for a live surface (the bake's ECS side, in `bake::plugin`): once the surface falls asleep
//! its state is baked on Bevy's `AsyncComputeTaskPool` (with the break times
//! [`SpringBreakTimes`](crate::bake::SpringBreakTimes) recorded) and [`BakedCrackMaps`] is
//! inserted with the image handles.
//! A mesh that shows the material needs UVs over the baked region (`v` down the image) and
//! tangents (`Mesh::with_generated_tangents`) for the normal map.

use bevy::asset::{Assets, Handle, RenderAssetUsages};
use bevy::color::{Color, ColorToComponents, ColorToPacked, LinearRgba};
use bevy::ecs::prelude::*;
use bevy::image::Image;
use bevy::pbr::decal::{ForwardDecalMaterial, ForwardDecalMaterialExt};
use bevy::pbr::{ExtendedMaterial, StandardMaterial};
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};

use super::{BakeError, CrackMaps, CrackOpening};

/// The old name of [`BakedColors`].
#[deprecated(
    since = "0.5.0",
    note = "renamed `BakedColors` (Bevy's spelling); removed in 0.6"
)]
pub type BakedColours = BakedColors;

/// Colors of a baked patch's albedo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BakedColors {
    /// The intact mud's color (the cells').
    pub mud: Color,
    /// The crack floor's color.
    pub crack: Color,
}

impl Default for BakedColors {
    fn default() -> Self {
        Self {
            mud: Color::srgb(0.55, 0.41, 0.28),
            crack: Color::srgb(0.16, 0.11, 0.07),
        }
    }
}

/// The ambient light that reaches the floor of a crack, as a share of what reaches a cell.
pub const CRACK_FLOOR_OCCLUSION: f32 = 0.2;

/// The images of one bake: albedo (sRGB), normals (linear, +Y up the image as Bevy expects),
/// parallax depth (0 at the cells' top, 1 at the crack floor) and crack opening times, each
/// `width × height`.
#[derive(Clone, Debug)]
pub struct BakedImages {
    /// Cells and cracks in their colors, outside the mud transparent.
    pub albedo: Image,
    /// Tangent-space normals of the height map.
    pub normal: Image,
    /// Depth below the highest point, for `StandardMaterial::depth_map`.
    pub depth: Image,
    /// Ambient occlusion (red channel): 1 at the highest point (the curled rims),
    /// [`CRACK_FLOOR_OCCLUSION`] on the crack floor, linear in the height between, so the narrow
    /// cracks stay dark in ambient light, for `StandardMaterial::occlusion_texture`.
    pub occlusion: Image,
    /// When each pixel opens ([`CrackOpening`]), two `f32` per texel (`Rg32Float`, read
    /// without filtering): break time and widening share.
    pub opening: Image,
    /// The latest break time of the bake ([`CrackOpening::last_break`]).
    pub last_break: f32,
}

/// Bytes [`BakedImages::from_maps`] allocates per pixel: the albedo and normal images (4 + 4),
/// depth and occlusion (1 + 1), the opening map and its image (8 + 8), and the distance to the
/// cells it is computed from (its mask, scratch and output: 1 + 8 + 8 + 4).
pub(crate) const IMAGE_BYTES_PER_PIXEL: u64 = 8 + 2 + 16 + 21;

impl BakedImages {
    /// The images of `maps`, colored with `colors`. Fails when the maps' lengths do not fit
    /// their size ([`CrackMaps::check`]) or the memory for the images cannot be had.
    pub fn from_maps(maps: &CrackMaps, colors: BakedColors) -> Result<Self, BakeError> {
        maps.check()?;
        let size = Extent3d {
            width: maps.width,
            height: maps.height,
            depth_or_array_layers: 1,
        };
        let usage = RenderAssetUsages::default();
        let (mud, crack) = (
            colors.mud.to_linear().to_f32_array(),
            colors.crack.to_linear().to_f32_array(),
        );
        let pixels = maps.crack.len();
        let mut albedo = bytes(pixels, 4, "albedo")?;
        for (&c, &p) in maps.crack.iter().zip(&maps.cell_coverage) {
            let covered = (c + p).min(1.0);
            let mix = |i: usize| {
                if covered > 0.0 {
                    (mud[i] * p + crack[i] * c) / covered
                } else {
                    0.0
                }
            };
            let linear = LinearRgba::new(mix(0), mix(1), mix(2), covered);
            albedo.extend_from_slice(&Color::from(linear).to_srgba().to_u8_array());
        }
        let mut normal = bytes(pixels, 4, "normal image")?;
        for n in &maps.normals {
            normal.extend_from_slice(&[n[0], n[1], n[2], 255]);
        }
        let scale = maps.height_scale.max(f32::MIN_POSITIVE);
        let mut depth = bytes(pixels, 1, "depth image")?;
        depth.extend(
            (maps.heights.iter())
                .map(|&h| ((1.0 - (h / scale).clamp(0.0, 1.0)) * 255.0).round() as u8),
        );
        let mut occlusion = bytes(pixels, 1, "occlusion image")?;
        occlusion.extend((maps.heights.iter()).map(|&h| {
            let lit =
                CRACK_FLOOR_OCCLUSION + (1.0 - CRACK_FLOOR_OCCLUSION) * (h / scale).clamp(0.0, 1.0);
            (lit * 255.0).round() as u8
        }));
        let opening = CrackOpening::from_maps(maps)?;
        let mut opening_bytes = bytes(pixels, 8, "opening image")?;
        opening_bytes
            .extend((opening.pixels.iter()).flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes())));
        let image =
            |data: Vec<u8>, format| Image::new(size, TextureDimension::D2, data, format, usage);
        Ok(Self {
            albedo: image(albedo, TextureFormat::Rgba8UnormSrgb),
            normal: image(normal, TextureFormat::Rgba8Unorm),
            depth: image(depth, TextureFormat::R8Unorm),
            occlusion: image(occlusion, TextureFormat::R8Unorm),
            opening: image(opening_bytes, TextureFormat::Rg32Float),
            last_break: opening.last_break,
        })
    }

    /// Adds the images to `images`.
    pub fn add_to(self, images: &mut Assets<Image>) -> BakedCrackMaps {
        BakedCrackMaps {
            albedo: images.add(self.albedo),
            normal: images.add(self.normal),
            depth: images.add(self.depth),
            occlusion: images.add(self.occlusion),
            opening: images.add(self.opening),
            last_break: self.last_break,
        }
    }
}

/// An empty buffer with room for `pixels` texels of `per_pixel` bytes, allocated fallibly.
fn bytes(pixels: usize, per_pixel: usize, what: &'static str) -> Result<Vec<u8>, BakeError> {
    super::with_room(pixels.saturating_mul(per_pixel), what)
}

/// The image handles of a bake (see [`BakedImages`]); inserted on a surface by
/// [`BakeWhenAsleep`](crate::bake::BakeWhenAsleep).
#[derive(Component, Clone, Debug)]
pub struct BakedCrackMaps {
    /// Albedo, sRGB.
    pub albedo: Handle<Image>,
    /// Tangent-space normal map, linear.
    pub normal: Handle<Image>,
    /// Parallax depth map.
    pub depth: Handle<Image>,
    /// Ambient occlusion map.
    pub occlusion: Handle<Image>,
    /// Crack opening times, for [`CrackGrowth`](crate::render::CrackGrowth).
    pub opening: Handle<Image>,
    /// The latest break time of the bake, in the surface's simulated seconds (0: none known).
    pub last_break: f32,
}

/// A rough, matte `StandardMaterial` with the bake's albedo, normal map, ambient occlusion and
/// parallax depth:
/// `relief` is the depth of the cracks relative to the texture's size (Bevy's
/// `parallax_depth_scale`; 0 turns parallax off).
pub fn baked_material(maps: &BakedCrackMaps, relief: f32) -> StandardMaterial {
    StandardMaterial {
        base_color_texture: Some(maps.albedo.clone()),
        normal_map_texture: Some(maps.normal.clone()),
        depth_map: (relief > 0.0).then(|| maps.depth.clone()),
        parallax_depth_scale: relief,
        occlusion_texture: Some(maps.occlusion.clone()),
        perceptual_roughness: 0.95,
        // Dry earth reflects little at normal incidence (F0 about 0.015 against 0.04 for 0.5).
        reflectance: 0.3,
        alpha_mode: bevy::material::AlphaMode::Mask(0.5),
        ..StandardMaterial::default()
    }
}

/// The bake as one of Bevy's forward decals: [`baked_material`] (alpha-blended, no parallax)
/// projected onto whatever lies inside the decal's box (terrain, a floor), fading out where that
/// surface is more than `depth_fade` (world units) from the decal's plane. Spawn it with
/// `ForwardDecal` and a `Transform` whose scale is the patch's size (the decal is a unit square
/// in its local XZ plane); the camera needs `DepthPrepass`.
pub fn baked_decal(
    maps: &BakedCrackMaps,
    depth_fade: f32,
) -> ForwardDecalMaterial<StandardMaterial> {
    ExtendedMaterial {
        base: StandardMaterial {
            alpha_mode: bevy::material::AlphaMode::Blend,
            ..baked_material(maps, 0.0)
        },
        extension: ForwardDecalMaterialExt {
            depth_fade_factor: depth_fade,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bake::{BakeInput, BakeSettings, bake};
    use crate::model::Lattice;

    #[test]
    fn render_baked_images_match_the_maps() {
        let lattice = Lattice::grid(8, 8).build().unwrap();
        let mut alive = vec![true; lattice.spring_count()];
        alive[40] = false;
        let input = BakeInput {
            lattice: &lattice,
            positions: lattice.positions(),
            alive: &alive,
            break_times: None,
            period: None,
            // Whole triangles: the plates keep none of a broken spring.
            material: 0.0,
        };
        let maps = bake(&input, &BakeSettings::square(32)).unwrap();
        let images = BakedImages::from_maps(&maps, BakedColors::default()).unwrap();
        for image in [&images.albedo, &images.normal] {
            assert_eq!(image.width(), 32);
            assert_eq!(image.data.as_ref().unwrap().len(), 32 * 32 * 4);
        }
        let depth = images.depth.data.as_ref().unwrap();
        assert_eq!(depth.len(), 32 * 32);
        let occlusion = images.occlusion.data.as_ref().unwrap();
        assert_eq!(occlusion.len(), 32 * 32);
        // Full cells stand at least 1 of 1.25 (cells plus curl): 0.2 + 0.8 · 0.8 of the
        // light or more; crack pixels are checked below.
        for (i, &o) in occlusion.iter().enumerate() {
            if maps.cell_coverage[i] == 1.0 {
                assert!(o >= 214, "cell pixel {i}: {o}");
            }
        }
        // The opening map: two little-endian f32 per texel, as CrackOpening computes them.
        let opening = super::super::CrackOpening::from_maps(&maps).unwrap();
        let bytes = images.opening.data.as_ref().unwrap();
        assert_eq!(bytes.len(), 32 * 32 * 8);
        for (i, p) in opening.pixels.iter().enumerate() {
            let at = |k: usize| f32::from_le_bytes(bytes[8 * i + 4 * k..][..4].try_into().unwrap());
            assert_eq!([at(0), at(1)], *p, "texel {i}");
        }
        // Crack pixels are deep, cell pixels near the top; alpha follows the coverage.
        let albedo = images.albedo.data.as_ref().unwrap();
        for i in 0..32 * 32 {
            let covered = (maps.crack[i] + maps.cell_coverage[i]).min(1.0);
            assert_eq!(
                albedo[4 * i + 3],
                (covered * 255.0).round() as u8,
                "pixel {i}"
            );
            if maps.crack[i] == 1.0 {
                assert_eq!(depth[i], 255, "crack pixel {i}");
                let floor = (CRACK_FLOOR_OCCLUSION * 255.0).round() as u8;
                assert_eq!(occlusion[i], floor, "crack pixel {i}");
            }
        }
        assert!(maps.crack.contains(&1.0));
    }
}
