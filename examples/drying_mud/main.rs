//! Patches of mud drying and cracking on the ground of a 3D scene.
//!
//! ```text
//! cargo run --release --example drying_mud --features egui
//! ```
//!
//! Drag with the left mouse button to orbit, with the right one to pan, scroll to zoom. Space
//! pauses every patch, R resets them. With the `egui` feature a panel edits every parameter, and
//! its Preset buttons switch a patch between the seed model and the mud preset.
//!
//! The large patch runs the realistic mud preset (`SimParams::MUD` on a lattice jittered by 0.1
//! spacings), dried in `--dried-in` seconds of game time (20 by default) by a `DryingPace`;
//! `--large-patch seed` gives it the seed model, as the other two patches have.
//!
//! Beside the small patch lies a baked copy of it (same lattice and seed, simulated to the end
//! at startup and baked to images): one quad drawn by Bevy's PBR through the crate's growth
//! material, its cracks opening at the live patches' pace with no simulation. G replays it.
//!
//! Flags: `--frames N` exits after N frames; `--screenshot PATH` saves the last frame as a PNG
//! just before exiting (and the patches' screen-space corners to `PATH.json`, for the picture
//! test in CI). With `--frames`, the game clock advances exactly `1/--sim-fps` seconds per frame
//! (default 1/30 s), so the picture does not depend on the machine's speed. At exit the example
//! prints its mean frame time. `--passes prepass` adds depth, normal and motion-vector
//! prepasses to the camera, `--passes deferred` renders through Bevy's deferred renderer.
//! `--surfaces one` replaces the patches by one `--one-size`² surface (1000² by default) and
//! `--surfaces none` leaves them out, to measure what a surface costs; the exit report gives each
//! surface's GPU memory and the bytes it uploads in a frame. `--curl C` sets how far the
//! cells' rims curl up (`MudStyle::curl`, in lattice spacings; 0 gives flat cells). A second
//! view in the lower right corner shows the large patch at a grazing angle, where the cells'
//! side walls and curled rims catch the low sun; `--inset none` leaves it out. `--view close-up`
//! starts the main camera close above a crack of the large patch.

use std::path::PathBuf;
use std::time::Duration;

use bevy::app::AppExit;
use bevy::core_pipeline::prepass::{
    DeferredPrepass, DepthPrepass, MotionVectorPrepass, NormalPrepass,
};
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::light::CascadeShadowConfigBuilder;
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, ScreenshotCaptured, save_to_disk};
use bevy::time::TimeUpdateStrategy;
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::render::{MudLayers, MudRenderPlugin, MudRenderState};
use clap::Parser;

mod baked_patch;
#[path = "../common/model.rs"]
mod model;
#[path = "../common/picture.rs"]
mod picture;

use model::{Model, mud_plugin};

#[derive(Parser, Debug, Resource, Clone)]
#[command(about = "Patches of drying mud cracking in a 3D scene")]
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
    /// Layers to draw on every patch, comma-separated: mud, springs, points.
    #[arg(long, default_value = "mud", value_delimiter = ',')]
    layers: Vec<String>,
    /// Multisampling: 1 (off), 2 or 4 samples per pixel.
    #[arg(long, default_value_t = 4)]
    msaa: u32,
    /// Print the frame time every this many frames (0: never).
    #[arg(long, default_value_t = 0)]
    progress: u64,
    /// Instead of the patches, one large baked patch (the small patch's bake at
    /// --quad-pixels²): `growth` (a quad with the crate's growth material), `textured` (a quad
    /// with a plain StandardMaterial and the same color texture), to compare their frame
    /// times, or `decal` (the bake as a Bevy forward decal on the ground).
    #[arg(long, value_enum)]
    quad: Option<baked_patch::QuadKind>,
    /// The baked maps' width and height with --quad.
    #[arg(long, default_value_t = 2048)]
    quad_pixels: u32,
    /// How the camera renders: `forward` (Bevy's default), `prepass` (forward with depth,
    /// normal and motion-vector prepasses, as SSAO or TAA need) or `deferred` (every
    /// StandardMaterial, the mud's included, through Bevy's deferred renderer; no MSAA).
    #[arg(long, value_enum, default_value_t = Passes::Forward)]
    passes: Passes,
    /// The scene's surfaces: `patches` (three live patches and a baked one), `none` (the scene
    /// alone, to measure what surfaces cost) or `one` (a single --one-size² surface, mud layer,
    /// where the large patch lies).
    #[arg(long, value_enum, default_value_t = Surfaces::Patches)]
    surfaces: Surfaces,
    /// Points per side of the surface with --surfaces one.
    #[arg(long, default_value_t = 1000)]
    one_size: usize,
    /// How far the cells' rims curl up, in lattice spacings (`MudStyle::curl`; 0: flat).
    #[arg(long, default_value_t = MudStyle::default().curl)]
    curl: f32,
    /// A second view in the window's lower right corner: `grazing` (the large patch seen from
    /// just above the ground, where the cells' relief shows) or `none`.
    #[arg(long, value_enum, default_value_t = Inset::Grazing)]
    inset: Inset,
    /// The large patch's model: `mud` (`SimParams::MUD` on a lattice jittered by 0.1 spacings,
    /// dried in `--dried-in` seconds of game time) or `seed` (the seed model's defaults). The
    /// other patches run the seed model.
    #[arg(long, value_enum, default_value_t = Model::Mud)]
    large_patch: Model,
    /// Game seconds the mud patch takes to dry (`DryingPace::dried_in`).
    #[arg(long, default_value_t = 20.0)]
    dried_in: f32,
    /// Where the main camera starts: `scene` (every patch from above the rock) or `close-up`
    /// (a crack of the large patch from about half a metre, where the plates' edges show).
    #[arg(long, value_enum, default_value_t = View::Scene)]
    view: View,
}

/// The main camera's first place (`--view`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum View {
    /// The whole scene.
    Scene,
    /// A close-up of the large patch.
    CloseUp,
}

/// The second view (`--inset`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Inset {
    /// The large patch at a grazing angle.
    Grazing,
    /// No second view.
    None,
}

/// The grazing view's place in the window (pixels, from the top left): its corner and size.
const INSET_AT: UVec2 = UVec2::new(890, 560);
const INSET_SIZE: UVec2 = UVec2::new(380, 150);

/// The scene's surfaces (`--surfaces`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Surfaces {
    /// Three live patches and a baked one.
    Patches,
    /// No surface.
    None,
    /// One large surface.
    One,
}

/// The camera's render passes (`--passes`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Passes {
    /// Forward rendering, no prepass.
    Forward,
    /// Forward rendering after depth, normal and motion-vector prepasses.
    Prepass,
    /// Deferred rendering.
    Deferred,
}

/// One patch of the scene: a grid, its spacing, its seed and where its centre lies.
struct Patch {
    name: &'static str,
    /// Whether `--large-patch` chooses its model (the seed model otherwise).
    large: bool,
    size: (usize, usize),
    spacing: f32,
    seed: u64,
    centre: Vec2,
    turn: f32,
}

const PATCHES: [Patch; 3] = [
    Patch {
        name: "Large patch, 112 × 112",
        large: true,
        size: (112, 112),
        spacing: 0.05,
        seed: 7,
        centre: Vec2::new(-1.3, 0.0),
        turn: 0.0,
    },
    Patch {
        name: "Medium patch, 72 × 64",
        large: false,
        size: (72, 64),
        spacing: 0.05,
        seed: 21,
        centre: Vec2::new(3.7, -0.9),
        turn: 0.35,
    },
    Patch {
        name: "Small patch, 40 × 40",
        large: false,
        size: (40, 40),
        spacing: 0.05,
        seed: 3,
        centre: Vec2::new(3.2, 2.1),
        turn: -0.2,
    },
];

fn main() -> AppExit {
    let args = Args::parse();
    if args.screenshot.is_some() && args.frames.is_none() {
        eprintln!("--screenshot needs --frames");
        return AppExit::error();
    }
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(WindowPlugin {
        primary_window: Some(Window {
            title: "bevy_mudcrack: drying mud".into(),
            resolution: (1280, 720).into(),
            ..default()
        }),
        ..default()
    }))
    .add_plugins((mud_plugin(args.frames.is_some()), MudRenderPlugin))
    .insert_resource(ClearColor(Color::srgb(0.55, 0.68, 0.82)))
    .insert_resource(args.clone())
    .init_resource::<ExitState>()
    .init_resource::<FrameTimes>()
    .add_systems(Startup, (setup, baked_patch::spawn))
    .add_systems(
        Update,
        (
            keys,
            orbit_camera,
            frame_limit,
            baked_patch::grow_baked_patches,
        ),
    )
    .add_systems(Last, FrameTimes::measure);
    #[cfg(feature = "egui")]
    // The panel reads egui and the frame-time and simulation diagnostics: the app adds them
    // (`DefaultPlugins` has Bevy's `DiagnosticsPlugin`).
    app.add_plugins((
        bevy_egui::EguiPlugin::default(),
        bevy::diagnostic::FrameTimeDiagnosticsPlugin::default(),
        MudDiagnosticsPlugin,
        bevy_mudcrack::ui::MudUiPlugin,
    ))
    // The panel goes on the main camera (see `setup`), not on the grazing view.
    .insert_resource(bevy_egui::EguiGlobalSettings {
        auto_create_primary_context: false,
        ..default()
    });
    if args.passes == Passes::Deferred {
        app.insert_resource(bevy::pbr::DefaultOpaqueRendererMethod::deferred());
    }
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

#[derive(Component)]
struct Orbit {
    target: Vec3,
    yaw: f32,
    pitch: f32,
    distance: f32,
}

impl Orbit {
    fn transform(&self) -> Transform {
        let rot = Quat::from_euler(EulerRot::YXZ, self.yaw, -self.pitch, 0.0);
        let eye = self.target + rot * Vec3::new(0.0, 0.0, self.distance);
        Transform::from_translation(eye).looking_at(self.target, Vec3::Y)
    }
}

/// Local corners of a grid patch (the lattice spans `[0, w·a] × [0, h·a·√3/2]`).
fn patch_extent(p: &Patch) -> Vec2 {
    Vec2::new(
        (p.size.0 as f32 - 0.5) * p.spacing,
        (p.size.1 as f32 - 1.0) * p.spacing * 0.866_025_4,
    )
}

fn setup(
    mut commands: Commands,
    mut meshes: ResMut<Assets<Mesh>>,
    mut materials: ResMut<Assets<StandardMaterial>>,
    args: Res<Args>,
) -> Result {
    // Ground: damp, darker soil around the drying patches, lit like the mud.
    commands.spawn((
        Mesh3d(meshes.add(Plane3d::default().mesh().size(40.0, 40.0))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::srgb(0.30, 0.25, 0.19),
            perceptual_roughness: 0.95,
            reflectance: 0.2,
            ..default()
        })),
    ));
    // A low sun from the east, casting shadows.
    commands.spawn((
        DirectionalLight {
            illuminance: 9_000.0,
            shadow_maps_enabled: true,
            ..default()
        },
        Transform::from_translation(SUN_TOWARDS).looking_at(Vec3::ZERO, Vec3::Y),
        CascadeShadowConfigBuilder {
            num_cascades: 2,
            first_cascade_far_bound: 9.0,
            maximum_distance: 25.0,
            ..default()
        }
        .build(),
    ));
    commands.insert_resource(GlobalAmbientLight {
        brightness: 400.0,
        ..default()
    });
    spawn_rock_and_lantern(&mut commands, &mut meshes, &mut materials);
    let orbit = match args.view {
        View::Scene => Orbit {
            target: Vec3::new(-0.4, 0.0, 0.9),
            yaw: 0.0,
            pitch: 1.0,
            distance: 10.0,
        },
        // Half a metre above the large patch, a little west of its centre, looking down
        // steeply: about twelve lattice spacings across the view's height.
        View::CloseUp => Orbit {
            target: Vec3::new(PATCHES[0].centre.x - 0.6, 0.0, PATCHES[0].centre.y + 0.4),
            yaw: 0.0,
            pitch: 1.1,
            distance: 0.9,
        },
    };
    let msaa = match args.msaa {
        _ if args.passes == Passes::Deferred => Msaa::Off,
        1 => Msaa::Off,
        2 => Msaa::Sample2,
        _ => Msaa::Sample4,
    };
    let mut camera = commands.spawn((Camera3d::default(), msaa, orbit.transform(), orbit));
    #[cfg(feature = "egui")]
    camera.insert(bevy_egui::PrimaryEguiContext);
    insert_passes(&mut camera, &args);
    if args.inset == Inset::Grazing {
        let mut inset = spawn_grazing_view(&mut commands, msaa);
        insert_passes(&mut inset, &args);
    }

    if args.quad.is_some() {
        // Only the baked quad (see baked_patch::spawn).
        return Ok(());
    }
    let one = Patch {
        name: "One large surface",
        large: false,
        size: (args.one_size, args.one_size),
        // About 4 m across, wherever its size.
        spacing: 4.0 / args.one_size.max(2) as f32,
        seed: 7,
        centre: PATCHES[0].centre,
        turn: 0.0,
    };
    let patches = match args.surfaces {
        Surfaces::Patches => &PATCHES[..],
        Surfaces::None => &[],
        Surfaces::One => std::slice::from_ref(&one),
    };

    for p in patches {
        let model = if p.large {
            args.large_patch
        } else {
            Model::Seed
        };
        let lattice = Lattice::grid(p.size.0, p.size.1)
            .spacing(p.spacing)
            .fixed(FixedPoints::Rim)
            .jitter(model.jitter(), p.seed)
            .build()?;
        let params = model.params(p.seed);
        let ext = patch_extent(p);
        // Local XY onto the ground (local +Z up), then turn about the vertical and move the
        // patch's centre to `p.centre`.
        let rotation = Quat::from_rotation_y(p.turn) * Quat::from_rotation_x(-FRAC_PI_2);
        let centre_local = Vec3::new(ext.x * 0.5, ext.y * 0.5, 0.0);
        let translation = Vec3::new(p.centre.x, 0.01, p.centre.y) - rotation * centre_local;
        let mut e = commands.spawn((
            MudSurface::new(lattice, params)?,
            Transform::from_translation(translation).with_rotation(rotation),
            MudLayers {
                mud: args.layers.iter().any(|l| l == "mud"),
                springs: args.layers.iter().any(|l| l == "springs"),
                points: args.layers.iter().any(|l| l == "points"),
            },
            MudStyle {
                curl: args.curl,
                ..default()
            },
            PatchCorners(ext),
        ));
        if model == Model::Mud {
            e.insert(DryingPace::dried_in(args.dried_in)?);
        }
        #[cfg(feature = "egui")]
        e.insert(bevy_mudcrack::ui::MudSurfaceLabel(p.name.to_string()));
        #[cfg(not(feature = "egui"))]
        let _ = (&mut e, p.name);
    }

    Ok(())
}

use std::f32::consts::FRAC_PI_2;

/// Towards the sun from the scene's centre: low (about 26° up), from the east and a little
/// from the camera's side, so the rock's shadow falls west across the large patch.
const SUN_TOWARDS: Vec3 = Vec3::new(0.9, 0.45, 0.25);
/// The rock: standing on the large patch near its east side.
const ROCK: Vec3 = Vec3::new(0.9, 0.25, -1.5);
/// The lantern: hanging low over the medium patch.
const LANTERN: Vec3 = Vec3::new(4.3, 0.5, -1.6);

/// A region of the ground whose screen-space square the screenshot's sidecar file gives, for
/// the picture test's light measurements: its name, centre (on the ground) and half side.
#[derive(Clone, Copy)]
struct Probe {
    name: &'static str,
    centre: Vec3,
    half: f32,
}

/// In the large patch, in the rock's shadow and in the sun; in the medium patch, under the
/// lantern and far from it.
const PROBES: [Probe; 4] = [
    Probe {
        name: "rock_shadow",
        centre: Vec3::new(-0.1, 0.0, -1.75),
        half: 0.18,
    },
    Probe {
        name: "sunlit",
        centre: Vec3::new(-2.0, 0.0, 1.0),
        half: 0.3,
    },
    Probe {
        name: "lantern_near",
        centre: Vec3::new(LANTERN.x, 0.0, LANTERN.z),
        half: 0.22,
    },
    Probe {
        name: "lantern_far",
        centre: Vec3::new(2.85, 0.0, 0.35),
        half: 0.22,
    },
];

/// A rock that casts the sun's shadow across the large patch, and a lantern (a point light
/// and a glowing bulb) over the medium patch.
fn spawn_rock_and_lantern(
    commands: &mut Commands,
    meshes: &mut Assets<Mesh>,
    materials: &mut Assets<StandardMaterial>,
) {
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.45).mesh().uv(24, 16))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::srgb(0.42, 0.41, 0.39),
            perceptual_roughness: 0.85,
            ..default()
        })),
        Transform::from_translation(ROCK)
            .with_scale(Vec3::new(1.3, 1.0, 1.1))
            .with_rotation(Quat::from_rotation_y(0.6)),
    ));
    commands.spawn((
        PointLight {
            intensity: 20_000.0,
            range: 4.0,
            color: Color::srgb(1.0, 0.78, 0.5),
            ..default()
        },
        Transform::from_translation(LANTERN),
    ));
    commands.spawn((
        Mesh3d(meshes.add(Sphere::new(0.05).mesh().uv(12, 8))),
        MeshMaterial3d(materials.add(StandardMaterial {
            base_color: Color::BLACK,
            emissive: LinearRgba::rgb(12.0, 8.0, 3.0),
            ..default()
        })),
        Transform::from_translation(LANTERN + Vec3::Y * 0.07),
    ));
}

/// The prepasses a camera needs for `--passes` (and for `--quad decal`).
fn insert_passes(camera: &mut EntityCommands, args: &Args) {
    match args.passes {
        Passes::Forward => {}
        Passes::Prepass => {
            camera.insert((DepthPrepass, NormalPrepass, MotionVectorPrepass));
        }
        Passes::Deferred => {
            camera.insert((DepthPrepass, DeferredPrepass));
        }
    }
    if args.quad == Some(baked_patch::QuadKind::Decal) {
        // Forward decals read the scene's depth from the prepass.
        camera.insert(DepthPrepass);
    }
}

/// A camera just above the ground at the large patch's near edge, looking across it (about 8°
/// down), drawn over the lower right corner of the window: the cells' side walls, curled rims
/// and shadows.
fn spawn_grazing_view<'a>(commands: &'a mut Commands, msaa: Msaa) -> EntityCommands<'a> {
    commands.spawn((
        Camera3d::default(),
        Camera {
            // After the main view, over it.
            order: 1,
            viewport: Some(bevy::camera::Viewport {
                physical_position: INSET_AT,
                physical_size: INSET_SIZE,
                ..default()
            }),
            ..default()
        },
        Projection::Perspective(PerspectiveProjection {
            fov: 0.5,
            ..default()
        }),
        msaa,
        Transform::from_xyz(-1.6, 0.32, 3.5).looking_at(Vec3::new(-1.2, 0.0, 1.2), Vec3::Y),
    ))
}

/// The local extent of a patch, for the screenshot's sidecar file.
#[derive(Component)]
struct PatchCorners(Vec2);

#[cfg(feature = "egui")]
fn egui_wants(world_wants: Option<Res<bevy_egui::input::EguiWantsInput>>, pointer: bool) -> bool {
    world_wants.is_some_and(|w| {
        if pointer {
            w.wants_any_pointer_input()
        } else {
            w.wants_any_keyboard_input()
        }
    })
}

#[cfg(feature = "egui")]
type EguiInput<'w> = Option<Res<'w, bevy_egui::input::EguiWantsInput>>;
#[cfg(not(feature = "egui"))]
type EguiInput<'w> = Option<Res<'w, ExitState>>;

#[cfg(not(feature = "egui"))]
fn egui_wants(_: EguiInput, _: bool) -> bool {
    false
}

fn keys(
    input: Res<ButtonInput<KeyCode>>,
    mut controls: Query<&mut SurfaceControl>,
    egui: EguiInput,
) {
    if egui_wants(egui, false) {
        return;
    }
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

fn orbit_camera(
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    mut camera: Query<(&mut Orbit, &mut Transform)>,
    egui: EguiInput,
) {
    if egui_wants(egui, true) {
        return;
    }
    for (mut orbit, mut transform) in &mut camera {
        let d = motion.delta;
        if buttons.pressed(MouseButton::Left) {
            orbit.yaw -= d.x * 0.005;
            orbit.pitch = (orbit.pitch + d.y * 0.005).clamp(0.1, 1.55);
        }
        if buttons.pressed(MouseButton::Right) {
            let rot = Quat::from_rotation_y(orbit.yaw);
            let k = orbit.distance * 0.0015;
            orbit.target += rot * Vec3::new(-d.x * k, 0.0, -d.y * k);
        }
        if scroll.delta.y != 0.0 {
            orbit.distance = (orbit.distance * (1.0 - 0.1 * scroll.delta.y)).clamp(1.0, 40.0);
        }
        *transform = orbit.transform();
    }
}

/// Wall-clock frame times and the simulation's share of them, from the plugin's
/// `SimulationTotals`, for the report printed at exit.
#[derive(Resource, Default)]
struct FrameTimes {
    frames: u64,
    last: Option<std::time::Instant>,
    last_busy: Duration,
    frame_ms: f64,
    sim_ms: f64,
    /// Sums over every frame but the first ten (startup).
    total_frame_s: f64,
    total_sim_s: f64,
}

impl FrameTimes {
    fn measure(mut times: ResMut<FrameTimes>, totals: Res<SimulationTotals>) {
        let now = std::time::Instant::now();
        let sim = totals.busy.saturating_sub(times.last_busy).as_secs_f64();
        times.last_busy = totals.busy;
        let Some(last) = times.last.replace(now) else {
            return;
        };
        let dt = (now - last).as_secs_f64();
        times.frames += 1;
        (times.frame_ms, times.sim_ms) = (dt * 1e3, sim * 1e3);
        if times.frames > 10 {
            times.total_frame_s += dt;
            times.total_sim_s += sim;
        }
    }

    /// Mean of `total` over every frame but the first ten, in milliseconds.
    fn mean_ms(&self, total: f64) -> f64 {
        1e3 * total / self.frames.saturating_sub(10).max(1) as f64
    }
}

#[derive(Resource, Default)]
struct ExitState {
    frame: u64,
    requested_at: Option<u64>,
    saved: bool,
}

#[allow(clippy::too_many_arguments)]
fn frame_limit(
    mut commands: Commands,
    args: Res<Args>,
    mut state: ResMut<ExitState>,
    stats: Res<FrameTimes>,
    surfaces: Query<(
        &SurfaceClock,
        &SurfaceSprings,
        Option<&MudRenderState>,
        &PatchCorners,
    )>,
    corners: Query<(&GlobalTransform, &PatchCorners)>,
    camera: Query<(&Camera, &GlobalTransform), With<Orbit>>,
    mut exit: MessageWriter<AppExit>,
) {
    state.frame += 1;
    if args.progress > 0 && state.frame.is_multiple_of(args.progress) {
        eprintln!(
            "drying_mud: frame {}, {:.1} ms, simulation {:.2} ms",
            state.frame, stats.frame_ms, stats.sim_ms
        );
    }
    let Some(frames) = args.frames else {
        return;
    };
    let report = |stats: &FrameTimes| {
        let frame_ms = stats.mean_ms(stats.total_frame_s);
        println!(
            "drying_mud: {} frames, mean frame time {:.1} ms ({:.1} fps), simulation {:.2} ms per frame (means over frames 11 to {})",
            stats.frames,
            frame_ms,
            1e3 / frame_ms,
            stats.mean_ms(stats.total_sim_s),
            stats.frames
        );
        for (i, (clock, springs, render, _)) in surfaces.iter().enumerate() {
            println!(
                "  surface {}: simulated {:.2} s in {} steps, {} live and {} broken springs",
                i + 1,
                clock.time,
                clock.steps,
                springs.live(),
                springs.broken
            );
            if let Some(render) = render {
                let per_spring = |bytes: u64| bytes as f64 / springs.len().max(1) as f64;
                println!(
                    "    GPU memory {} bytes ({:.1} per spring), {} bytes uploaded in a frame it changed ({:.1} per spring)",
                    render.gpu_bytes(),
                    per_spring(render.gpu_bytes()),
                    render.upload_bytes(),
                    per_spring(render.upload_bytes())
                );
            }
        }
    };
    if state.frame < frames {
        return;
    }
    let Some(path) = &args.screenshot else {
        report(&stats);
        exit.write(AppExit::Success);
        return;
    };
    match state.requested_at {
        None => {
            state.requested_at = Some(state.frame);
            write_corners(path, &corners, &camera, args.inset);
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
                report(&stats);
                println!("drying_mud: screenshot saved to {}", path.display());
                exit.write(AppExit::Success);
            } else if state.frame > at + 600 {
                eprintln!("drying_mud: the screenshot was not saved");
                exit.write(AppExit::error());
            }
        }
    }
}

/// Writes each patch's four corners (live and baked) and each probe's square in window pixels
/// to `PATH.json`.
fn write_corners(
    path: &std::path::Path,
    patches_corners: &Query<(&GlobalTransform, &PatchCorners)>,
    camera: &Query<(&Camera, &GlobalTransform), With<Orbit>>,
    inset: Inset,
) {
    let Ok((camera, cam_tf)) = camera.single() else {
        return;
    };
    let patches: Vec<String> = patches_corners
        .iter()
        .map(|(tf, corners)| {
            picture::viewport_json(camera, cam_tf, picture::rect_corners(tf, corners.0))
        })
        .collect();
    let probes: Vec<String> = PROBES
        .iter()
        .map(|p| {
            let square = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .map(|(x, z)| p.centre + Vec3::new(x * p.half, 0.01, z * p.half));
            format!(
                "\"{}\": {}",
                p.name,
                picture::viewport_json(camera, cam_tf, square)
            )
        })
        .collect();
    // The grazing view covers part of the main one: the check leaves it out.
    let exclude = match inset {
        Inset::Grazing => {
            let (a, b) = (INSET_AT, INSET_AT + INSET_SIZE);
            format!("[[{}, {}, {}, {}]]", a.x, a.y, b.x, b.y)
        }
        Inset::None => "[]".to_string(),
    };
    let json = format!(
        "{{\"patches\": [{}], \"probes\": {{{}}}, \"exclude\": {}}}\n",
        patches.join(", "),
        probes.join(", "),
        exclude
    );
    picture::write_sidecar("drying_mud", path, &json);
}
