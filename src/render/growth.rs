//! A baked patch whose cracks spread over time without any simulation: Bevy's PBR
//! [`StandardMaterial`] with the bake's albedo and normal map, extended by an opening map and
//! one `time` value ([`CrackGrowth`]). Per pixel it costs one more texture fetch.

use bevy::asset::{Asset, Handle};
use bevy::color::{Color, LinearRgba};
use bevy::image::Image;
use bevy::pbr::{ExtendedMaterial, MaterialExtension, StandardMaterial};
use bevy::reflect::Reflect;
use bevy::render::render_resource::AsBindGroup;
use bevy::shader::ShaderRef;

use crate::bake::images::{BakedColors, BakedCrackMaps, baked_material};

/// The shader, embedded in the crate by [`MudRenderPlugin`](super::MudRenderPlugin).
const SHADER: &str = "embedded://bevy_mudcrack/render/growth.wgsl";

/// A baked patch drawn by Bevy's PBR with its cracks revealed up to [`CrackGrowth::time`];
/// [`MudRenderPlugin`](super::MudRenderPlugin) registers its `MaterialPlugin`. Make one with
/// [`growth_material`].
pub type CrackGrowthMaterial = ExtendedMaterial<StandardMaterial, CrackGrowth>;

/// The growth part of a [`CrackGrowthMaterial`]: a pixel shows its baked crack once `time`
/// reaches its break time plus its share of `widening` (see
/// [`CrackOpening`](crate::bake::CrackOpening)); until then it is drawn as cell. Animate
/// `time` from 0 to [`CrackGrowth::end`] to replay how the pattern formed.
#[derive(Asset, AsBindGroup, Reflect, Debug, Clone)]
pub struct CrackGrowth {
    /// The color a crack pixel has before it opens (the cells' color), linear.
    #[uniform(100)]
    pub mud_color: LinearRgba,
    /// The growth's clock, in the simulated seconds of the baked surface.
    #[uniform(100)]
    pub time: f32,
    /// How long a crack takes from breaking to its full baked width, in the same seconds.
    #[uniform(100)]
    pub widening: f32,
    /// The opening map ([`BakedCrackMaps::opening`]): per texel, break time and widening share.
    #[texture(101, sample_type = "float", filterable = false)]
    pub opening: Handle<Image>,
    /// The latest break time of the bake (see [`BakedCrackMaps::last_break`]).
    #[reflect(ignore)]
    last_break: f32,
}

impl CrackGrowth {
    /// The growth of `maps`, complete (`time` = [`CrackGrowth::end`]), widening over a quarter
    /// of the time the cracks took to form (one second if they all formed at once).
    pub fn new(maps: &BakedCrackMaps, mud_color: Color) -> Self {
        let widening = if maps.last_break > 0.0 {
            0.25 * maps.last_break
        } else {
            1.0
        };
        let mut growth = Self {
            mud_color: mud_color.to_linear(),
            time: 0.0,
            widening,
            opening: maps.opening.clone(),
            last_break: maps.last_break,
        };
        growth.time = growth.end();
        growth
    }

    /// The time at which every crack has opened to its full width.
    pub fn end(&self) -> f32 {
        self.last_break + self.widening
    }

    /// Share of the growth done at the current `time`, 0..=1.
    pub fn progress(&self) -> f32 {
        (self.time / self.end().max(f32::MIN_POSITIVE)).clamp(0.0, 1.0)
    }
}

impl MaterialExtension for CrackGrowth {
    fn fragment_shader() -> ShaderRef {
        SHADER.into()
    }

    fn deferred_fragment_shader() -> ShaderRef {
        SHADER.into()
    }
}

/// The baked patch as a [`CrackGrowthMaterial`], fully grown: the matte
/// [`baked_material`] (without parallax) and its [`CrackGrowth`].
pub fn growth_material(maps: &BakedCrackMaps, colors: BakedColors) -> CrackGrowthMaterial {
    ExtendedMaterial {
        base: baked_material(maps, 0.0),
        extension: CrackGrowth::new(maps, colors.mud),
    }
}
