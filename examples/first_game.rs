use std::f32::consts::FRAC_PI_2;

use bevy::prelude::*;
use bevy_mudcrack::prelude::*;

fn main() {
    App::new()
        // The simulation, and `MudRenderPlugin` (feature `render`) to draw the surfaces.
        .add_plugins((DefaultPlugins, MudPlugin::default(), MudRenderPlugin))
        .add_systems(Startup, (spawn_camera_and_sun, spawn_mud))
        .add_systems(Update, crack_sounds)
        .run();
}

/// A camera above the origin looking down at it, and a sun casting shadows.
fn spawn_camera_and_sun(mut commands: Commands) {
    commands.spawn((
        Camera3d::default(),
        Transform::from_xyz(0.0, 5.0, 5.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
    commands.spawn((
        DirectionalLight {
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_xyz(4.0, 8.0, 2.0).looking_at(Vec3::ZERO, Vec3::Y),
    ));
}

/// One 96×96 patch, 0.05 m between points, its rim held in place, lying on the ground with its
/// centre at the origin.
fn spawn_mud(mut commands: Commands) -> Result {
    let lattice = Lattice::grid(96, 96)
        .spacing(0.05)
        .fixed(FixedPoints::Rim)
        .build()?;
    let params = SimParams {
        seed: 42,
        ..default()
    };
    let mud = MudSurface::new(lattice, params)?;
    // The surface lies in its local XY plane, its first point at the local origin and its upper
    // side facing +Z: turn it flat onto the ground (local +Z to world +Y) and move the centre of
    // its rectangle (`MudSurface::bounds`) to the origin.
    let rotation = Quat::from_rotation_x(-FRAC_PI_2);
    let centre = mud.bounds().center().extend(0.0);
    commands.spawn((
        mud,
        Transform::from_translation(-(rotation * centre)).with_rotation(rotation),
    ));
    Ok(())
}

/// React to cracks: play a sound, spawn dust.
fn crack_sounds(mut cracks: MessageReader<SpringBroken>) {
    for crack in cracks.read() {
        info!(
            "spring {} broke at {} (t = {:.1} s)",
            crack.spring, crack.position, crack.time
        );
    }
}
