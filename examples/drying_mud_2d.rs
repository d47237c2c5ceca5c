//! Mud drying and cracking in a 2D game: a `Camera2d` and two surfaces drawn as `Mesh2d`s
//! (`MudDraw2d`), the same lattice and seed side by side: on the left the mud with its cracks,
//! on the right the springs colored by strain over breaking strain (blue slack, green, yellow,
//! red about to break), as the write-up's own SFML program drew them. Both run the realistic mud
//! preset (`SimParams::MUD` on a lattice jittered by 0.1 spacings), dried in `--dried-in`
//! seconds of game time (20 by default); `--model seed` gives them the seed model.
//!
//! ```text
//! cargo run --release --example drying_mud_2d --features render2d
//! ```
//!
//! Space pauses both surfaces, R resets them. Flags: `--frames N` exits after N frames;
//! `--screenshot PATH` saves the last frame as a PNG just before exiting, and the mud surface's
//! window-pixel corners to `PATH.json` for the picture test in CI (.ci/check_screenshot.py).
//! With `--frames` the game clock advances exactly `1/--sim-fps` seconds per frame.

use std::path::PathBuf;
use std::time::Duration;

use bevy::app::AppExit;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use bevy::time::TimeUpdateStrategy;
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::render::MudDraw2d;
use clap::Parser;

#[path = "common/model.rs"]
mod model;
#[path = "common/picture.rs"]
mod picture;

use model::{Model, mud_plugin};

#[derive(Parser, Debug, Resource, Clone)]
#[command(about = "Drying mud in a 2D scene: the mud and its springs side by side")]
struct Args {
    /// Exit after this many frames.
    #[arg(long)]
    frames: Option<u64>,
    /// Save the last frame to this PNG file before exiting (needs --frames).
    #[arg(long)]
    screenshot: Option<PathBuf>,
    /// With --frames: game seconds per frame are 1/sim_fps.
    #[arg(long, default_value_t = 30.0)]
    sim_fps: f64,
    /// Points per side of each surface.
    #[arg(long, default_value_t = 100)]
    size: usize,
    /// The surfaces' model: `mud` (`SimParams::MUD` on a lattice jittered by 0.1 spacings,
    /// dried in `--dried-in` seconds of game time) or `seed` (the seed model's defaults).
    #[arg(long, value_enum, default_value_t = Model::Mud)]
    model: Model,
    /// Game seconds the mud takes to dry (`DryingPace::dried_in`).
    #[arg(long, default_value_t = 20.0)]
    dried_in: f32,
}

/// The surfaces' seed (impurities and jitter).
const SEED: u64 = 11;

/// Window pixels per lattice spacing, whatever --size.
const SURFACE_PIXELS: f32 = 560.0;

/// The local extent of a surface (the lattice spans `[0, w·a] × [0, h·a·√3/2]`), for the
/// screenshot's sidecar file.
#[derive(Component)]
struct Extent(Vec2);

fn main() -> AppExit {
    let args = Args::parse();
    if args.screenshot.is_some() && args.frames.is_none() {
        eprintln!("--screenshot needs --frames");
        return AppExit::error();
    }
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(WindowPlugin {
        primary_window: Some(Window {
            title: "bevy_mudcrack: drying mud in 2D".into(),
            resolution: (1280, 720).into(),
            ..default()
        }),
        ..default()
    }))
    .add_plugins((mud_plugin(args.frames.is_some()), MudRenderPlugin))
    .insert_resource(ClearColor(Color::srgb(0.16, 0.17, 0.19)))
    .insert_resource(args.clone())
    .init_resource::<ExitState>()
    .add_systems(Startup, setup)
    .add_systems(Update, (keys, frame_limit));
    if args.frames.is_some() {
        let frame = Duration::from_secs_f64(1.0 / args.sim_fps.max(1.0));
        app.insert_resource(TimeUpdateStrategy::ManualDuration(frame));
        // Bevy clamps a frame's game time to `max_delta` (250 ms); a scripted run keeps the
        // frames it asks for, so a picture test can simulate seconds in few rendered frames.
        let mut time = app.world_mut().resource_mut::<Time<Virtual>>();
        let max_delta = time.max_delta().max(frame);
        time.set_max_delta(max_delta);
    }
    app.run()
}

fn setup(mut commands: Commands, args: Res<Args>) -> Result {
    commands.spawn(Camera2d);
    let n = args.size.max(3);
    let spacing = SURFACE_PIXELS / n as f32;
    let extent = Vec2::new(
        (n as f32 - 0.5) * spacing,
        (n - 1) as f32 * spacing * 0.866_025_4,
    );
    let views = [
        (-320.0, MudLayers::default()),
        (
            320.0,
            MudLayers {
                mud: false,
                springs: true,
                points: false,
            },
        ),
    ];
    for (x, layers) in views {
        let lattice = Lattice::grid(n, n)
            .spacing(spacing)
            .jitter(args.model.jitter(), SEED)
            .build()?;
        let surface = MudSurface::new(lattice, args.model.params(SEED))?;
        let mut e = commands.spawn((
            surface,
            MudDraw2d,
            layers,
            Transform::from_translation((Vec2::new(x, 0.0) - 0.5 * extent).extend(0.0)),
        ));
        if args.model == Model::Mud {
            e.insert(DryingPace::dried_in(args.dried_in)?);
        }
        if layers.mud {
            // Only the mud is checked by the picture test.
            e.insert(Extent(extent));
        }
    }
    Ok(())
}

fn keys(input: Res<ButtonInput<KeyCode>>, mut controls: Query<&mut SurfaceControl>) {
    if input.just_pressed(KeyCode::Space) {
        let all_paused = controls.iter().all(|c| c.is_paused());
        for mut c in &mut controls {
            if all_paused {
                c.resume();
            } else {
                c.pause();
            }
        }
    }
    if input.just_pressed(KeyCode::KeyR) {
        controls.iter_mut().for_each(|mut c| c.reset());
    }
}

#[derive(Resource, Default)]
struct ExitState {
    frame: u64,
    requested_at: Option<u64>,
    /// The screenshot was captured (a file already at the path may be an older one).
    saved: bool,
}

fn frame_limit(
    mut commands: Commands,
    args: Res<Args>,
    mut state: ResMut<ExitState>,
    surfaces: Query<(&SurfaceClock, &SurfaceSprings)>,
    extents: Query<(&GlobalTransform, &Extent)>,
    camera: Query<(&Camera, &GlobalTransform)>,
    mut exit: MessageWriter<AppExit>,
) {
    state.frame += 1;
    let Some(frames) = args.frames else {
        return;
    };
    if state.frame < frames {
        return;
    }
    let report = || {
        for (i, (clock, springs)) in surfaces.iter().enumerate() {
            println!(
                "drying_mud_2d: surface {}: simulated {:.2} s in {} steps, {} live and {} broken springs",
                i + 1,
                clock.time,
                clock.steps,
                springs.live(),
                springs.broken
            );
        }
    };
    let Some(path) = &args.screenshot else {
        report();
        exit.write(AppExit::Success);
        return;
    };
    match state.requested_at {
        None => {
            state.requested_at = Some(state.frame);
            write_corners(path, &extents, &camera);
            commands
                .spawn(Screenshot::primary_window())
                .observe(save_to_disk(path.clone()))
                .observe(|_: On<ScreenshotCaptured>, mut state: ResMut<ExitState>| {
                    state.saved = true;
                });
        }
        Some(at) => {
            // The file is written by the observer once the frame has been read back.
            let on_disk = std::fs::metadata(path).is_ok_and(|m| m.len() > 0);
            if state.saved && on_disk {
                report();
                println!("drying_mud_2d: screenshot saved to {}", path.display());
                exit.write(AppExit::Success);
            } else if state.frame > at + 600 {
                eprintln!("drying_mud_2d: the screenshot was not saved");
                exit.write(AppExit::error());
            }
        }
    }
}

/// Writes the mud surface's four corners in window pixels to `PATH.json` (the picture test's
/// sidecar format: `{"patches": [[[x, y], ...]]}`).
fn write_corners(
    path: &std::path::Path,
    extents: &Query<(&GlobalTransform, &Extent)>,
    camera: &Query<(&Camera, &GlobalTransform)>,
) {
    let Ok((camera, cam_tf)) = camera.single() else {
        return;
    };
    let patches: Vec<String> = extents
        .iter()
        .map(|(tf, extent)| {
            picture::viewport_json(camera, cam_tf, picture::rect_corners(tf, extent.0))
        })
        .collect();
    let json = format!("{{\"patches\": [{}]}}\n", patches.join(", "));
    picture::write_sidecar("drying_mud_2d", path, &json);
}
