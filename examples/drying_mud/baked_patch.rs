//! The baked patch: a live patch's lattice and seed simulated to the end at startup (no Bevy
//! involved), baked to images and drawn as one quad by the crate's growth material, its cracks
//! opening at the pace of the live patches' clock. G replays the growth from the start.

use std::time::Instant;

use std::f32::consts::FRAC_PI_2;

use bevy::mesh::Mesh;
use bevy::pbr::decal::{ForwardDecal, ForwardDecalMaterial};
use bevy::prelude::*;
use bevy_mudcrack::Surface;
use bevy_mudcrack::bake::{
    BakeInput, BakeSettings, BreakTimes, SimulationEnd, bake, simulate_to_end,
};
use bevy_mudcrack::plugin::SleepSettings;
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::render::{
    BakedColors, BakedCrackMaps, BakedImages, CrackGrowthMaterial, baked_decal, growth_material,
};

use super::{Args, PATCHES, PatchCorners, Surfaces};

/// Startup: bakes the small patch's lattice and seed and spawns the baked patch beside it, or
/// with `--quad` the single quad of the frame-time comparison.
pub fn spawn(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut baked: ResMut<Assets<CrackGrowthMaterial>>,
    mut standard: ResMut<Assets<StandardMaterial>>,
    mut decals: ResMut<Assets<ForwardDecalMaterial<StandardMaterial>>>,
    mut images: ResMut<Assets<Image>>,
    args: Res<Args>,
) -> Result {
    if args.quad.is_none() && args.surfaces != Surfaces::Patches {
        return Ok(());
    }
    let p = &PATCHES[2];
    let lattice = Lattice::grid(p.size.0, p.size.1)
        .spacing(p.spacing)
        .fixed(FixedPoints::Rim)
        .build()?;
    let params = SimParams {
        seed: p.seed,
        ..default()
    };
    let pixels = if args.quad.is_some() {
        args.quad_pixels
    } else {
        512
    };
    let (maps, patch, size) = bake_patch(lattice, p.spacing, params, pixels, &mut images)?;
    let colors = BakedColors::default();
    let mut growth = growth_material(&maps, colors);
    let Some(kind) = args.quad else {
        // The baked copy of the small patch, beside it, growing from the start.
        growth.extension.time = 0.0;
        let rotation = Quat::from_rotation_y(BAKED_TURN) * Quat::from_rotation_x(-FRAC_PI_2);
        let translation =
            Vec3::new(BAKED_CENTRE.x, 0.01, BAKED_CENTRE.y) - rotation * (size * 0.5).extend(0.0);
        commands.spawn((
            Mesh3d(meshes.add(quad(size))),
            MeshMaterial3d(baked.add(growth)),
            Transform::from_translation(translation).with_rotation(rotation),
            patch,
            PatchCorners(size),
        ));
        return Ok(());
    };
    // The frame-time comparison: one patch QUAD_SIDE across at the view's centre, fully grown.
    let extent = Vec2::new(QUAD_SIDE, QUAD_SIDE * size.y / size.x);
    let centre = Vec3::new(-0.4, 0.01, 0.9);
    let flat = Quat::from_rotation_x(-FRAC_PI_2);
    let on_ground = Transform::from_translation(centre - flat * (extent * 0.5).extend(0.0))
        .with_rotation(flat)
        .with_scale(Vec3::splat(QUAD_SIDE / size.x));
    match kind {
        QuadKind::Growth => {
            commands.spawn((
                Mesh3d(meshes.add(quad(size))),
                MeshMaterial3d(baked.add(growth)),
                on_ground,
            ));
        }
        QuadKind::Textured => {
            let plain = StandardMaterial {
                base_color_texture: Some(maps.albedo.clone()),
                perceptual_roughness: 0.95,
                ..default()
            };
            commands.spawn((
                Mesh3d(meshes.add(quad(size))),
                MeshMaterial3d(standard.add(plain)),
                on_ground,
            ));
        }
        QuadKind::Decal => {
            // A unit square in the decal's local XZ plane, projected down onto the ground.
            commands.spawn((
                ForwardDecal,
                MeshMaterial3d(decals.add(baked_decal(&maps, 0.5))),
                Transform::from_translation(centre).with_scale(Vec3::new(extent.x, 1.0, extent.y)),
            ));
        }
    }
    Ok(())
}

/// Where the baked patch's centre lies on the ground, and its turn about the vertical.
const BAKED_CENTRE: Vec2 = Vec2::new(0.9, 3.45);
const BAKED_TURN: f32 = -0.2;
/// The width of the quad of `--quad`, in world units.
const QUAD_SIDE: f32 = 7.0;

/// What the large quad of `--quad` is drawn with.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum QuadKind {
    /// The crate's growth material: PBR with the bake's albedo, normal, occlusion and opening
    /// maps.
    Growth,
    /// A plain `StandardMaterial` with the bake's albedo only.
    Textured,
    /// The bake as a Bevy forward decal on the ground (`baked_decal`; the camera gets a depth
    /// prepass).
    Decal,
}

/// Most steps simulated before baking, settled or not.
const MAX_STEPS: u64 = 12_000;

/// A quad drawn by a [`CrackGrowthMaterial`] whose growth clock runs at the live patches' pace.
#[derive(Component)]
pub struct BakedPatch {
    /// The baked surface's Δt: simulated seconds per tick of the fixed clock.
    dt: f32,
}

/// Simulates `lattice` (points `spacing` apart) with `params` until it has dried and
/// settled, bakes it to `pixels`² maps and adds their images; returns their handles, the
/// patch's growth clock and the baked region's size (the region's lower-left corner is the
/// surface's local origin).
pub fn bake_patch(
    lattice: Lattice,
    spacing: f32,
    params: SimParams,
    pixels: u32,
    images: &mut Assets<Image>,
) -> Result<(BakedCrackMaps, BakedPatch, Vec2)> {
    let dt = params.dt;
    let start = Instant::now();
    let mut surface = Surface::new(lattice, params)?;
    let mut times = BreakTimes::new(surface.springs().len());
    let sleep = SleepSettings::default();
    let end = simulate_to_end(&mut surface, &mut times, &sleep, MAX_STEPS, |_| {});
    if end == SimulationEnd::Diverged {
        return Err("the baked patch's simulation diverged".into());
    }
    let simulated = start.elapsed();
    let input = BakeInput::from_surface(&surface).with_break_times(times.as_slice());
    let settings = BakeSettings {
        // Cells a third of a spacing thick, rims curled up by a tenth of one.
        cell_height: 0.3 * spacing,
        curl: 0.1 * spacing,
        curl_width: 1.5 * spacing,
        ..BakeSettings::square(pixels)
    };
    let maps = bake(&input, &settings)?;
    let baked = BakedImages::from_maps(&maps, BakedColors::default())?.add_to(images);
    info!(
        "drying_mud: baked patch simulated in {} steps ({:.2} s), baked to {pixels}² in {:.2} s",
        surface.steps,
        simulated.as_secs_f64(),
        (start.elapsed() - simulated).as_secs_f64()
    );
    Ok((baked, BakedPatch { dt }, maps.region.size()))
}

/// A `size` rectangle from the origin, +Z up, UVs with `v` down the image (row 0 at the top, as
/// the bake writes it), tangents along +X for the normal map.
fn quad(size: Vec2) -> Mesh {
    Mesh::from(Rectangle::from_size(size))
        .translated_by((size * 0.5).extend(0.0))
        .with_inserted_attribute(Mesh::ATTRIBUTE_TANGENT, vec![[1.0f32, 0.0, 0.0, 1.0]; 4])
}

/// Advances each baked patch's growth by the simulated time the live patches advanced this
/// frame (their Δt per fixed tick), and restarts it with G.
pub fn grow_baked_patches(
    time: Res<Time>,
    fixed: Res<Time<Fixed>>,
    input: Res<ButtonInput<KeyCode>>,
    patches: Query<(&BakedPatch, &MeshMaterial3d<CrackGrowthMaterial>)>,
    mut materials: ResMut<Assets<CrackGrowthMaterial>>,
) {
    let replay = input.just_pressed(KeyCode::KeyG);
    let ticks = time.delta_secs() / fixed.timestep().as_secs_f32().max(f32::MIN_POSITIVE);
    for (patch, handle) in &patches {
        let Some(growth) = materials.get(&handle.0).map(|m| &m.extension) else {
            continue;
        };
        let next = if replay {
            0.0
        } else {
            (growth.time + ticks * patch.dt).min(growth.end())
        };
        // Only a change re-uploads the material.
        if next != growth.time
            && let Some(mut material) = materials.get_mut(&handle.0)
        {
            material.extension.time = next;
        }
    }
}
