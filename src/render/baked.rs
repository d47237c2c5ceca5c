//! Baked crack maps as Bevy images, and a [`StandardMaterial`] that draws them: a patch that
//! costs one textured quad at run time, lit by Bevy's PBR like any other mesh.
//!
//! [`BakedImages::from_maps`] turns [`CrackMaps`] into an albedo (plates and crack floor in
//! their colours), a tangent-space normal map and a parallax depth map; [`baked_material`] puts
//! them on a `StandardMaterial`. [`BakeWhenAsleep`] does it for a live surface: once the surface
//! falls asleep its state is baked and [`BakedCrackMaps`] is inserted with the image handles.
//! A mesh that shows the material needs UVs over the baked region (`v` down the image) and
//! tangents (`Mesh::with_generated_tangents`) for the normal map.

use bevy::asset::{Assets, Handle, RenderAssetUsages};
use bevy::color::{Color, ColorToComponents, ColorToPacked, LinearRgba};
use bevy::ecs::prelude::*;
use bevy::image::Image;
use bevy::log::warn;
use bevy::pbr::StandardMaterial;
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};

use crate::bake::{BakeError, BakeInput, BakeSettings, CrackMaps, bake};
use crate::plugin::{MudSurface, Sleeping, SurfacePoints, SurfaceSprings};

/// Colours of a baked patch's albedo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BakedColours {
    /// The plates' colour.
    pub plate: Color,
    /// The crack floor's colour.
    pub crack: Color,
}

impl Default for BakedColours {
    fn default() -> Self {
        Self {
            plate: Color::srgb(0.55, 0.41, 0.28),
            crack: Color::srgb(0.16, 0.11, 0.07),
        }
    }
}

/// The images of one bake: albedo (sRGB), normals (linear, +Y up the image as Bevy expects) and
/// parallax depth (0 at the plates' top, 1 at the crack floor), each `width × height`.
#[derive(Clone, Debug)]
pub struct BakedImages {
    /// Plates and cracks in their colours, outside the mud transparent.
    pub albedo: Image,
    /// Tangent-space normals of the height map.
    pub normal: Image,
    /// Depth below the highest point, for `StandardMaterial::depth_map`.
    pub depth: Image,
}

impl BakedImages {
    /// The images of `maps`, coloured with `colours`.
    pub fn from_maps(maps: &CrackMaps, colours: BakedColours) -> Self {
        let size = Extent3d {
            width: maps.width,
            height: maps.height,
            depth_or_array_layers: 1,
        };
        let usage = RenderAssetUsages::default();
        let (plate, crack) = (
            colours.plate.to_linear().to_f32_array(),
            colours.crack.to_linear().to_f32_array(),
        );
        let mut albedo = Vec::with_capacity(maps.crack.len() * 4);
        for (&c, &p) in maps.crack.iter().zip(&maps.plate) {
            let covered = (c + p).min(1.0);
            let mix = |i: usize| {
                if covered > 0.0 {
                    (plate[i] * p + crack[i] * c) / covered
                } else {
                    0.0
                }
            };
            let linear = LinearRgba::new(mix(0), mix(1), mix(2), covered);
            albedo.extend_from_slice(&Color::from(linear).to_srgba().to_u8_array());
        }
        let mut normal = Vec::with_capacity(maps.normals.len() * 4);
        for n in &maps.normals {
            normal.extend_from_slice(&[n[0], n[1], n[2], 255]);
        }
        let scale = maps.height_scale.max(f32::MIN_POSITIVE);
        let depth = (maps.heights.iter())
            .map(|&h| ((1.0 - (h / scale).clamp(0.0, 1.0)) * 255.0).round() as u8)
            .collect();
        Self {
            albedo: Image::new(
                size,
                TextureDimension::D2,
                albedo,
                TextureFormat::Rgba8UnormSrgb,
                usage,
            ),
            normal: Image::new(
                size,
                TextureDimension::D2,
                normal,
                TextureFormat::Rgba8Unorm,
                usage,
            ),
            depth: Image::new(
                size,
                TextureDimension::D2,
                depth,
                TextureFormat::R8Unorm,
                usage,
            ),
        }
    }

    /// Adds the images to `images`.
    pub fn add_to(self, images: &mut Assets<Image>) -> BakedCrackMaps {
        BakedCrackMaps {
            albedo: images.add(self.albedo),
            normal: images.add(self.normal),
            depth: images.add(self.depth),
        }
    }
}

/// The image handles of a bake (see [`BakedImages`]); inserted on a surface by
/// [`BakeWhenAsleep`].
#[derive(Component, Clone, Debug)]
pub struct BakedCrackMaps {
    /// Albedo, sRGB.
    pub albedo: Handle<Image>,
    /// Tangent-space normal map, linear.
    pub normal: Handle<Image>,
    /// Parallax depth map.
    pub depth: Handle<Image>,
}

/// A rough, matte `StandardMaterial` with the bake's albedo, normal map and parallax depth:
/// `relief` is the depth of the cracks relative to the texture's size (Bevy's
/// `parallax_depth_scale`; 0 turns parallax off).
pub fn baked_material(maps: &BakedCrackMaps, relief: f32) -> StandardMaterial {
    StandardMaterial {
        base_color_texture: Some(maps.albedo.clone()),
        normal_map_texture: Some(maps.normal.clone()),
        depth_map: (relief > 0.0).then(|| maps.depth.clone()),
        parallax_depth_scale: relief,
        perceptual_roughness: 0.95,
        alpha_mode: bevy::material::AlphaMode::Mask(0.5),
        ..StandardMaterial::default()
    }
}

/// Bakes a surface once it falls asleep (its pattern is done) and inserts [`BakedCrackMaps`];
/// the component is then removed. A bake that fails is logged and not retried.
#[derive(Component, Clone, Debug, Default)]
pub struct BakeWhenAsleep {
    /// What to bake.
    pub settings: BakeSettings,
    /// The albedo's colours.
    pub colours: BakedColours,
}

/// Bakes the sleeping surfaces that ask for it.
pub(crate) fn bake_sleeping_surfaces(
    mut commands: Commands,
    surfaces: Query<
        (
            Entity,
            &BakeWhenAsleep,
            &MudSurface,
            &SurfacePoints,
            &SurfaceSprings,
        ),
        With<Sleeping>,
    >,
    images: Option<ResMut<Assets<Image>>>,
) {
    // Without Bevy's image assets (no renderer) there is nowhere to put the images.
    let Some(mut images) = images else { return };
    for (entity, request, surface, points, springs) in &surfaces {
        let lattice = surface.lattice();
        let input = BakeInput {
            lattice,
            positions: &points.positions,
            alive: &springs.alive,
            break_times: None,
            period: lattice.period(),
        };
        let result: Result<CrackMaps, BakeError> = bake(&input, &request.settings);
        let mut entity = commands.entity(entity);
        entity.remove::<BakeWhenAsleep>();
        match result {
            Ok(maps) => {
                entity.insert(BakedImages::from_maps(&maps, request.colours).add_to(&mut images));
            }
            Err(e) => warn!("bevy_mudcrack: baking a sleeping surface failed: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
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
        };
        let maps = bake(&input, &BakeSettings::square(32)).unwrap();
        let images = BakedImages::from_maps(&maps, BakedColours::default());
        for image in [&images.albedo, &images.normal] {
            assert_eq!(image.width(), 32);
            assert_eq!(image.data.as_ref().unwrap().len(), 32 * 32 * 4);
        }
        let depth = images.depth.data.as_ref().unwrap();
        assert_eq!(depth.len(), 32 * 32);
        // Crack pixels are deep, plate pixels near the top; alpha follows the coverage.
        let albedo = images.albedo.data.as_ref().unwrap();
        for i in 0..32 * 32 {
            let covered = (maps.crack[i] + maps.plate[i]).min(1.0);
            assert_eq!(
                albedo[4 * i + 3],
                (covered * 255.0).round() as u8,
                "pixel {i}"
            );
            if maps.crack[i] == 1.0 {
                assert_eq!(depth[i], 255, "crack pixel {i}");
            }
        }
        assert!(maps.crack.contains(&1.0));
    }

    #[test]
    fn render_a_sleeping_surface_is_baked_once() {
        use bevy::MinimalPlugins;
        use bevy::app::App;
        use bevy::asset::{AssetApp, AssetPlugin};

        let mut app = App::new();
        app.add_plugins((MinimalPlugins, AssetPlugin::default()))
            .init_asset::<bevy::mesh::Mesh>()
            .init_asset::<bevy::render::storage::ShaderBuffer>()
            .init_asset::<super::super::MudMaterial>()
            .init_asset::<Image>();
        super::super::add_main_world_systems(&mut app);
        let surface = MudSurface::new(
            Lattice::grid(10, 10).build().unwrap(),
            crate::SimParams::default(),
        )
        .unwrap();
        let request = BakeWhenAsleep {
            settings: BakeSettings::square(16),
            ..BakeWhenAsleep::default()
        };
        let e = app.world_mut().spawn((surface, request)).id();
        app.update();
        assert!(
            app.world().get::<BakedCrackMaps>(e).is_none(),
            "awake: not baked"
        );
        app.world_mut().entity_mut(e).insert(Sleeping);
        app.update();
        let baked = app
            .world()
            .get::<BakedCrackMaps>(e)
            .expect("baked once asleep")
            .clone();
        assert!(app.world().get::<BakeWhenAsleep>(e).is_none());
        let images = app.world().resource::<Assets<Image>>();
        for handle in [&baked.albedo, &baked.normal, &baked.depth] {
            assert_eq!(images.get(handle).unwrap().width(), 16);
        }
        let material = baked_material(&baked, 0.05);
        assert_eq!(material.normal_map_texture, Some(baked.normal.clone()));
        assert_eq!(material.depth_map, Some(baked.depth));
    }
}
