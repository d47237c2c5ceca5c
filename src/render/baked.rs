//! Baked crack maps as Bevy images, and a [`StandardMaterial`] that draws them: a patch that
//! costs one textured quad at run time, lit by Bevy's PBR like any other mesh.
//!
//! [`BakedImages::from_maps`] turns [`CrackMaps`] into an albedo (plates and crack floor in
//! their colours), a tangent-space normal map, a parallax depth map and the opening map of the
//! growth material ([`CrackGrowthMaterial`](super::CrackGrowthMaterial)); [`baked_material`]
//! puts them on a `StandardMaterial`. [`BakeWhenAsleep`] does it for a live surface: once the
//! surface falls asleep its state is baked (with the break times [`SpringBreakTimes`] recorded)
//! and [`BakedCrackMaps`] is inserted with the image handles.
//! A mesh that shows the material needs UVs over the baked region (`v` down the image) and
//! tangents (`Mesh::with_generated_tangents`) for the normal map.

use bevy::asset::{Assets, Handle, RenderAssetUsages};
use bevy::color::{Color, ColorToComponents, ColorToPacked, LinearRgba};
use bevy::ecs::message::MessageReader;
use bevy::ecs::prelude::*;
use bevy::image::Image;
use bevy::log::warn;
use bevy::pbr::decal::{ForwardDecalMaterial, ForwardDecalMaterialExt};
use bevy::pbr::{ExtendedMaterial, StandardMaterial};
use bevy::render::render_resource::{Extent3d, TextureDimension, TextureFormat};

use crate::bake::{BakeError, BakeInput, BakeSettings, BreakTimes, CrackMaps, CrackOpening, bake};
use crate::plugin::{
    MudSurface, Sleeping, SpringBroken, SurfaceClock, SurfacePoints, SurfaceSprings,
};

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

/// The ambient light that reaches the floor of a crack, as a share of what reaches a plate.
pub const CRACK_FLOOR_OCCLUSION: f32 = 0.2;

/// The images of one bake: albedo (sRGB), normals (linear, +Y up the image as Bevy expects),
/// parallax depth (0 at the plates' top, 1 at the crack floor) and crack opening times, each
/// `width × height`.
#[derive(Clone, Debug)]
pub struct BakedImages {
    /// Plates and cracks in their colours, outside the mud transparent.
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

impl BakedImages {
    /// The images of `maps`, coloured with `colours`. Fails only when the memory for the
    /// opening map cannot be had.
    pub fn from_maps(maps: &CrackMaps, colours: BakedColours) -> Result<Self, BakeError> {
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
        let occlusion = (maps.heights.iter())
            .map(|&h| {
                let lit = CRACK_FLOOR_OCCLUSION
                    + (1.0 - CRACK_FLOOR_OCCLUSION) * (h / scale).clamp(0.0, 1.0);
                (lit * 255.0).round() as u8
            })
            .collect();
        let opening = CrackOpening::from_maps(maps)?;
        let opening_bytes = opening
            .pixels
            .iter()
            .flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes()))
            .collect();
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
    /// Ambient occlusion map.
    pub occlusion: Handle<Image>,
    /// Crack opening times, for [`CrackGrowth`](super::CrackGrowth).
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

/// Bakes a surface once it falls asleep (its pattern is done) and inserts [`BakedCrackMaps`];
/// the component is then removed. A bake that fails is logged and not retried. It brings
/// [`SpringBreakTimes`], so the bake knows when each crack formed.
#[derive(Component, Clone, Debug, Default)]
#[require(SpringBreakTimes)]
pub struct BakeWhenAsleep {
    /// What to bake.
    pub settings: BakeSettings,
    /// The albedo's colours.
    pub colours: BakedColours,
}

/// When each spring of a surface broke, in its simulated seconds (`f32::INFINITY`: not
/// broken), recorded from [`SpringBroken`] messages in `PostUpdate`. Put it on a surface to
/// bake with break times (for the growth material); [`BakeWhenAsleep`] brings it.
///
/// A message older than the latest recorded break means the surface was reset: the record
/// starts over. It also starts over when the lattice's spring count changes.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct SpringBreakTimes {
    times: BreakTimes,
    latest: f32,
}

impl Default for SpringBreakTimes {
    fn default() -> Self {
        Self {
            times: BreakTimes::new(0),
            latest: 0.0,
        }
    }
}

impl SpringBreakTimes {
    /// One time per spring, in spring order (empty before the first break).
    pub fn as_slice(&self) -> &[f32] {
        self.times.as_slice()
    }

    /// Records that `spring` of a surface of `springs` springs broke at `time`.
    fn record(&mut self, spring: u32, springs: usize, time: f32) {
        if self.times.len() != springs || time < self.latest {
            self.times = BreakTimes::new(springs);
            self.latest = 0.0;
        }
        if self.times.record_spring(spring, time) {
            self.latest = self.latest.max(time);
        }
    }

    /// The times for a bake of `springs` springs at simulated time `now`: `None` when nothing
    /// was recorded for this lattice; records later than `now` (from before a reset) dropped.
    fn for_bake(&self, springs: usize, now: f32) -> Option<Vec<f32>> {
        (self.times.len() == springs).then(|| {
            (self.as_slice().iter())
                .map(|&t| if t <= now { t } else { f32::INFINITY })
                .collect()
        })
    }
}

/// Records [`SpringBroken`] messages into the surfaces' [`SpringBreakTimes`].
pub(crate) fn record_break_times(
    mut broken: MessageReader<SpringBroken>,
    mut surfaces: Query<(&mut SpringBreakTimes, &SurfaceSprings)>,
) {
    for message in broken.read() {
        if let Ok((mut times, springs)) = surfaces.get_mut(message.surface) {
            times.record(message.spring, springs.alive.len(), message.time as f32);
        }
    }
}

/// What the bake of a sleeping surface reads.
type SleepingToBake = (
    Entity,
    &'static BakeWhenAsleep,
    &'static MudSurface,
    &'static SurfacePoints,
    &'static SurfaceSprings,
    &'static SurfaceClock,
    Option<&'static SpringBreakTimes>,
);

/// Bakes the sleeping surfaces that ask for it.
pub(crate) fn bake_sleeping_surfaces(
    mut commands: Commands,
    surfaces: Query<SleepingToBake, With<Sleeping>>,
    images: Option<ResMut<Assets<Image>>>,
) {
    // Without Bevy's image assets (no renderer) there is nowhere to put the images.
    let Some(mut images) = images else { return };
    for (entity, request, surface, points, springs, clock, times) in &surfaces {
        let lattice = surface.lattice();
        let times = times.and_then(|t| t.for_bake(springs.alive.len(), clock.time as f32));
        let input = BakeInput {
            lattice,
            positions: &points.positions,
            alive: &springs.alive,
            break_times: times.as_deref(),
            period: lattice.period(),
        };
        let result: Result<BakedImages, BakeError> = bake(&input, &request.settings)
            .and_then(|maps: CrackMaps| BakedImages::from_maps(&maps, request.colours));
        let mut entity = commands.entity(entity);
        entity.remove::<BakeWhenAsleep>();
        match result {
            Ok(baked) => {
                entity.insert(baked.add_to(&mut images));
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
        let images = BakedImages::from_maps(&maps, BakedColours::default()).unwrap();
        for image in [&images.albedo, &images.normal] {
            assert_eq!(image.width(), 32);
            assert_eq!(image.data.as_ref().unwrap().len(), 32 * 32 * 4);
        }
        let depth = images.depth.data.as_ref().unwrap();
        assert_eq!(depth.len(), 32 * 32);
        let occlusion = images.occlusion.data.as_ref().unwrap();
        assert_eq!(occlusion.len(), 32 * 32);
        // Full plates stand at least 1 of 1.25 (plates plus curl): 0.2 + 0.8 · 0.8 of the
        // light or more; crack pixels are checked below.
        for (i, &o) in occlusion.iter().enumerate() {
            if maps.plate[i] == 1.0 {
                assert!(o >= 214, "plate pixel {i}: {o}");
            }
        }
        // The opening map: two little-endian f32 per texel, as CrackOpening computes them.
        let opening = crate::bake::CrackOpening::from_maps(&maps).unwrap();
        let bytes = images.opening.data.as_ref().unwrap();
        assert_eq!(bytes.len(), 32 * 32 * 8);
        for (i, p) in opening.pixels.iter().enumerate() {
            let at = |k: usize| f32::from_le_bytes(bytes[8 * i + 4 * k..][..4].try_into().unwrap());
            assert_eq!([at(0), at(1)], *p, "texel {i}");
        }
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
                let floor = (CRACK_FLOOR_OCCLUSION * 255.0).round() as u8;
                assert_eq!(occlusion[i], floor, "crack pixel {i}");
            }
        }
        assert!(maps.crack.contains(&1.0));
    }

    #[test]
    fn render_a_sleeping_surface_is_baked_once() {
        let mut app = super::super::main_world_app();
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
        // Two breaks, as the simulation reports them; the first is recorded once.
        for (spring, time) in [(40, 2.5), (40, 3.0), (41, 4.0)] {
            app.world_mut().write_message(SpringBroken {
                surface: e,
                spring,
                local_position: bevy::math::Vec2::ZERO,
                position: bevy::math::Vec3::ZERO,
                time,
            });
        }
        // Breaks after the surface's clock (from before a reset) are left out of the bake.
        app.world_mut().get_mut::<SurfaceClock>(e).unwrap().time = 3.5;
        app.update();
        let times = app.world().get::<SpringBreakTimes>(e).unwrap().as_slice();
        assert_eq!((times[40], times[41], times[0]), (2.5, 4.0, f32::INFINITY));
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
        for handle in [&baked.albedo, &baked.normal, &baked.depth, &baked.occlusion] {
            assert_eq!(images.get(handle).unwrap().width(), 16);
        }
        assert_eq!(images.get(&baked.opening).unwrap().width(), 16);
        assert_eq!(baked.last_break, 2.5, "the break at 4.0 is after the clock");
        let material = baked_material(&baked, 0.05);
        assert_eq!(material.normal_map_texture, Some(baked.normal.clone()));
        assert_eq!(material.depth_map, Some(baked.depth.clone()));
        let decal = baked_decal(&baked, 0.5);
        assert_eq!(decal.base.base_color_texture, Some(baked.albedo.clone()));
        assert_eq!(decal.base.alpha_mode, bevy::material::AlphaMode::Blend);
        assert_eq!(decal.extension.depth_fade_factor, 0.5);
        let growth = super::super::growth_material(&baked, BakedColours::default());
        assert_eq!(growth.base.depth_map, None, "no parallax under the growth");
        assert_eq!(growth.extension.opening, baked.opening);
        assert_eq!(growth.extension.end(), 2.5 * 1.25);
        assert_eq!(growth.extension.time, growth.extension.end());
        assert_eq!(growth.extension.progress(), 1.0);
    }
}
