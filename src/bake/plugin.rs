//! The bake's ECS side (feature `render`, for the images it makes), which draws nothing:
//! [`SpringBreakTimes`] records when each spring of a surface broke, and [`BakeWhenAsleep`]
//! bakes a surface once it falls asleep, on Bevy's `AsyncComputeTaskPool`, never in a frame on
//! the main thread.
//!
//! A bake started here copies what it reads (the lattice is shared, the positions, alive flags
//! and break times are copied), runs as a task, and is polled once a frame. Its result is put
//! on the surface only if the surface is still asleep in the state that was baked: a surface
//! that woke, was reset, or whose points, springs, lattice or request changed meanwhile drops
//! the result (the task is cancelled when it has not started) and is baked again once it
//! sleeps. A despawned surface takes its task with it. The render plugin
//! ([`MudRenderPlugin`](crate::render::MudRenderPlugin)) runs these systems.

use std::sync::Arc;

use bevy::asset::Assets;
use bevy::ecs::change_detection::Tick;
use bevy::ecs::message::MessageReader;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleConfigs;
use bevy::ecs::system::ScheduleSystem;
use bevy::image::Image;
use bevy::log::{debug, warn};
use bevy::math::Vec2;
use bevy::tasks::futures_lite::future::{block_on, poll_once};
use bevy::tasks::{AsyncComputeTaskPool, Task, TaskPool};

use super::images::{BakedColors, BakedImages, IMAGE_BYTES_PER_PIXEL};
use super::input::{BreakTimes, surface_material};
use super::{BakeError, BakeInput, BakeSettings, bake};
use crate::model::Lattice;
use crate::plugin::{
    MudSurface, Sleeping, SpringBroken, SurfaceClock, SurfacePoints, SurfaceSprings,
};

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
            // The spring count is that of the surface's live arrays, already allocated.
            self.times = BreakTimes::new(springs);
            self.latest = 0.0;
        }
        if self.times.record_spring(spring, time) {
            self.latest = self.latest.max(time);
        }
    }

    /// The times for a bake of `springs` springs at simulated time `now`: `None` when nothing
    /// was recorded for this lattice; records later than `now` (from before a reset) dropped.
    fn for_bake(&self, springs: usize, now: f32) -> Result<Option<Vec<f32>>, BakeError> {
        if self.times.len() != springs {
            return Ok(None);
        }
        let mut out = copy_of(self.as_slice(), "break times")?;
        for t in &mut out {
            if *t > now {
                *t = f32::INFINITY;
            }
        }
        Ok(Some(out))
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

/// The bake's systems in the order they run (the render plugin adds them to `PostUpdate`):
/// record this frame's breaks, take finished bakes, start new ones.
pub(crate) fn bake_systems() -> ScheduleConfigs<ScheduleSystem> {
    (record_break_times, finish_bakes, start_bakes).chain()
}

/// A copy of `values`, allocated fallibly.
fn copy_of<T: Clone>(values: &[T], what: &'static str) -> Result<Vec<T>, BakeError> {
    let mut out = super::with_room(values.len(), what)?;
    out.extend_from_slice(values);
    Ok(out)
}

/// Bakes a surface once it falls asleep (its pattern is done) and inserts
/// [`BakedCrackMaps`](crate::render::BakedCrackMaps); the component is then removed. The
/// bake runs as a task on Bevy's `AsyncComputeTaskPool` (see the module's docs for what
/// happens when the surface changes meanwhile). A bake that fails is logged, put on the
/// surface as [`BakeFailed`], and not retried. It brings [`SpringBreakTimes`], so the bake
/// knows when each crack formed.
#[derive(Component, Clone, Debug, Default)]
#[require(SpringBreakTimes)]
pub struct BakeWhenAsleep {
    /// What to bake.
    pub settings: BakeSettings,
    /// The albedo's colors.
    pub colors: BakedColors,
}

/// Why the bake that [`BakeWhenAsleep`] asked for failed (a setting refused, out of
/// memory); inserted on the surface in its place. Insert a new [`BakeWhenAsleep`] to try
/// again.
#[derive(Component, Clone, Debug, PartialEq)]
pub struct BakeFailed(pub BakeError);

/// What a bake's task owns: copies of the surface's state at the start.
struct BakeJob {
    lattice: Arc<Lattice>,
    positions: Vec<Vec2>,
    alive: Vec<bool>,
    times: Option<Vec<f32>>,
    material: f32,
    settings: BakeSettings,
    colors: BakedColors,
}

impl BakeJob {
    /// The job for `request` on a surface's lattice and state, with the break times recorded
    /// up to a simulated time, after checking the settings and the memory the task will need
    /// (nothing is allocated before).
    fn new(
        request: &BakeWhenAsleep,
        surface: &MudSurface,
        points: &SurfacePoints,
        springs: &SurfaceSprings,
        times: Option<(&SpringBreakTimes, f32)>,
    ) -> Result<Self, BakeError> {
        let settings = &request.settings;
        settings.validate()?;
        let lattice = surface.lattice();
        let live = BakeInput {
            lattice,
            positions: &points.positions,
            alive: &springs.alive,
            break_times: None,
            period: lattice.period(),
            material: surface_material(springs, surface.params()),
        };
        check_memory(settings, &live)?;
        settings.check_against(&live)?;
        Ok(Self {
            lattice: lattice.clone(),
            positions: copy_of(&points.positions, "positions")?,
            alive: copy_of(&springs.alive, "alive flags")?,
            times: match times {
                Some((t, now)) => t.for_bake(springs.alive.len(), now)?,
                None => None,
            },
            material: live.material,
            settings: settings.clone(),
            colors: request.colors,
        })
    }

    /// Bakes and turns the maps into images (both on the task's thread).
    fn run(self) -> BakeOutput {
        let input = BakeInput {
            lattice: &self.lattice,
            positions: &self.positions,
            alive: &self.alive,
            break_times: self.times.as_deref(),
            period: self.lattice.period(),
            material: self.material,
        };
        let images = bake(&input, &self.settings)
            .and_then(|maps| BakedImages::from_maps(&maps, self.colors));
        BakeOutput {
            images,
            #[cfg(test)]
            thread: std::thread::current().name().map(String::from),
        }
    }
}

/// What a bake's task gives back.
struct BakeOutput {
    images: Result<BakedImages, BakeError>,
    /// The name of the thread the bake ran on, for the tests.
    #[cfg(test)]
    thread: Option<String>,
}

/// When the state a bake read last changed: the result applies only if none has changed
/// since.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
struct Stamps([Tick; 5]);

/// A bake in flight on the `AsyncComputeTaskPool` (dropping it cancels the task).
#[derive(Component)]
pub(crate) struct RunningBake {
    task: Task<BakeOutput>,
    stamps: Stamps,
}

/// What starting a bake reads of a surface.
type ToStart = (
    Entity,
    Ref<'static, BakeWhenAsleep>,
    Ref<'static, MudSurface>,
    Ref<'static, SurfacePoints>,
    Ref<'static, SurfaceSprings>,
    &'static SurfaceClock,
    Option<&'static SpringBreakTimes>,
    Ref<'static, Sleeping>,
);

/// What finishing a bake reads of a surface.
type ToFinish = (
    Entity,
    &'static mut RunningBake,
    Option<Ref<'static, BakeWhenAsleep>>,
    Option<Ref<'static, Sleeping>>,
    Option<Ref<'static, MudSurface>>,
    Option<Ref<'static, SurfacePoints>>,
    Option<Ref<'static, SurfaceSprings>>,
);

/// The last-changed ticks of what a bake reads, and when the surface fell asleep (a surface
/// that woke and fell asleep again has a new `Sleeping`).
fn read_stamps(
    request: &Ref<BakeWhenAsleep>,
    asleep: &Ref<Sleeping>,
    surface: &Ref<MudSurface>,
    points: &Ref<SurfacePoints>,
    springs: &Ref<SurfaceSprings>,
) -> Stamps {
    Stamps([
        request.last_changed(),
        asleep.added(),
        surface.last_changed(),
        points.last_changed(),
        springs.last_changed(),
    ])
}

/// Starts a bake task for each sleeping surface that asks for one and has none running.
pub(crate) fn start_bakes(
    mut commands: Commands,
    surfaces: Query<ToStart, Without<RunningBake>>,
    images: Option<Res<Assets<Image>>>,
) {
    // Without Bevy's image assets (no renderer) there is nowhere to put the images.
    if images.is_none() {
        return;
    }
    for (entity, request, surface, points, springs, clock, times, asleep) in &surfaces {
        let stamps = read_stamps(&request, &asleep, &surface, &points, &springs);
        let job = BakeJob::new(
            &request,
            &surface,
            &points,
            &springs,
            times.map(|t| (t, clock.time as f32)),
        );
        match job {
            Ok(job) => {
                let pool = AsyncComputeTaskPool::get_or_init(TaskPool::default);
                let task = pool.spawn(async move { job.run() });
                commands
                    .entity(entity)
                    .try_insert(RunningBake { task, stamps });
            }
            Err(e) => fail(&mut commands, entity, e),
        }
    }
}

/// Refuses a bake whose task would allocate more than the settings' memory limit: the bake
/// itself ([`BakeSettings::bytes_needed`]), the images made from its maps, and the copies of
/// the surface's state the task owns. Nothing is allocated.
fn check_memory(settings: &BakeSettings, live: &BakeInput) -> Result<(), BakeError> {
    let pixels = settings.width as u64 * settings.height as u64;
    let points = live.positions.len() as u64;
    let springs = live.alive.len() as u64;
    let bytes = settings
        .bytes_needed(live)
        .saturating_add(pixels.saturating_mul(IMAGE_BYTES_PER_PIXEL))
        .saturating_add(points.saturating_mul(size_of::<Vec2>() as u64))
        .saturating_add(springs.saturating_mul((size_of::<bool>() + size_of::<f32>()) as u64));
    settings.check_bytes(live, bytes)
}

/// Reports a failed bake: a warning and [`BakeFailed`] in place of the request.
fn fail(commands: &mut Commands, entity: Entity, error: BakeError) {
    warn!("bevy_mudcrack: baking a sleeping surface failed: {error}");
    commands
        .entity(entity)
        .try_remove::<BakeWhenAsleep>()
        .try_insert(BakeFailed(error));
}

/// Polls the running bakes: a finished one is applied if the surface is still asleep in
/// the state it baked, and dropped otherwise (to be baked again once it sleeps); a bake
/// whose surface woke or changed is dropped without waiting for it.
pub(crate) fn finish_bakes(
    mut commands: Commands,
    mut running: Query<ToFinish>,
    images: Option<ResMut<Assets<Image>>>,
) {
    let Some(mut images) = images else { return };
    for (entity, mut running_bake, request, asleep, surface, points, springs) in &mut running {
        let current = match (request, asleep, surface, points, springs) {
            (Some(request), Some(asleep), Some(surface), Some(points), Some(springs)) => {
                Some(read_stamps(&request, &asleep, &surface, &points, &springs))
            }
            _ => None,
        };
        if current != Some(running_bake.stamps) {
            debug!("bevy_mudcrack: a surface changed while it was baked; baking it again");
            commands.entity(entity).try_remove::<RunningBake>();
            continue;
        }
        let Some(output) = block_on(poll_once(&mut running_bake.task)) else {
            continue;
        };
        #[cfg(test)]
        tests::ran_on(output.thread);
        commands.entity(entity).try_remove::<RunningBake>();
        match output.images {
            Ok(baked) => {
                commands
                    .entity(entity)
                    .try_remove::<BakeWhenAsleep>()
                    .try_insert(baked.add_to(&mut images));
            }
            Err(e) => fail(&mut commands, entity, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Mutex;
    use std::time::{Duration, Instant};

    use bevy::app::App;

    use super::*;
    use crate::render::{BakedCrackMaps, baked_decal, baked_material, growth_material};

    /// The names of the threads the finished bakes ran on, in order (over every test).
    static THREADS: Mutex<Vec<Option<String>>> = Mutex::new(Vec::new());

    /// Notes the thread a finished bake ran on.
    pub(super) fn ran_on(thread: Option<String>) {
        THREADS
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(thread);
    }

    /// Updates `app` until `done` holds, for at most 20 s.
    fn update_until(app: &mut App, mut done: impl FnMut(&App) -> bool) {
        let start = Instant::now();
        while !done(app) {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "not done within 20 s"
            );
            app.update();
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn spawn_surface(app: &mut App, settings: BakeSettings) -> Entity {
        let surface = MudSurface::new(
            Lattice::grid(10, 10).build().unwrap(),
            crate::SimParams::default(),
        )
        .unwrap();
        let request = BakeWhenAsleep {
            settings,
            ..BakeWhenAsleep::default()
        };
        app.world_mut().spawn((surface, request)).id()
    }

    fn baked(app: &App, e: Entity) -> bool {
        app.world().get::<BakedCrackMaps>(e).is_some()
    }

    #[test]
    fn render_a_sleeping_surface_is_baked_once_on_the_async_compute_pool() {
        let mut app = crate::render::main_world_app();
        let e = spawn_surface(&mut app, BakeSettings::square(16));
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
        assert!(!baked(&app, e), "awake: not baked");
        let before = THREADS.lock().unwrap_or_else(|p| p.into_inner()).len();
        app.world_mut().entity_mut(e).insert(Sleeping);
        update_until(&mut app, |app| baked(app, e));
        let threads = THREADS.lock().unwrap_or_else(|p| p.into_inner()).clone();
        assert!(threads.len() > before, "the bake's thread was noted");
        for name in &threads {
            let name = name.as_deref().unwrap_or("(unnamed)");
            assert!(
                name.starts_with("Async Compute Task Pool"),
                "a bake ran on {name}, not on the async compute pool"
            );
        }
        let baked = app.world().get::<BakedCrackMaps>(e).unwrap().clone();
        assert!(app.world().get::<BakeWhenAsleep>(e).is_none());
        assert!(app.world().get::<RunningBake>(e).is_none());
        let images = app.world().resource::<Assets<Image>>();
        for handle in [&baked.albedo, &baked.normal, &baked.depth, &baked.occlusion] {
            assert_eq!(images.get(handle).unwrap().width(), 16);
        }
        assert_eq!(images.get(&baked.opening).unwrap().width(), 16);
        assert_eq!(baked.last_break, 2.5, "the break at 4.0 is after the clock");
        // Baked once: more frames change nothing.
        let count = images.len();
        for _ in 0..5 {
            app.update();
        }
        assert_eq!(app.world().resource::<Assets<Image>>().len(), count);
        let material = baked_material(&baked, 0.05);
        assert_eq!(material.normal_map_texture, Some(baked.normal.clone()));
        assert_eq!(material.depth_map, Some(baked.depth.clone()));
        let decal = baked_decal(&baked, 0.5);
        assert_eq!(decal.base.base_color_texture, Some(baked.albedo.clone()));
        assert_eq!(decal.base.alpha_mode, bevy::material::AlphaMode::Blend);
        assert_eq!(decal.extension.depth_fade_factor, 0.5);
        let growth = growth_material(&baked, BakedColors::default());
        assert_eq!(growth.base.depth_map, None, "no parallax under the growth");
        assert_eq!(growth.extension.opening, baked.opening);
        assert_eq!(growth.extension.end(), 2.5 * 1.25);
        assert_eq!(growth.extension.time, growth.extension.end());
        assert_eq!(growth.extension.progress(), 1.0);
    }

    /// A refused setting is reported on the surface, without a panic, and not retried.
    #[test]
    fn render_a_failed_bake_is_reported_on_the_surface() {
        let mut app = crate::render::main_world_app();
        let e = spawn_surface(&mut app, BakeSettings::square(0));
        app.world_mut().entity_mut(e).insert(Sleeping);
        update_until(&mut app, |app| app.world().get::<BakeFailed>(e).is_some());
        let failed = app.world().get::<BakeFailed>(e).unwrap();
        assert!(
            matches!(failed.0, BakeError::Size { width: 0, .. }),
            "{failed:?}"
        );
        assert!(app.world().get::<BakeWhenAsleep>(e).is_none());
        for _ in 0..3 {
            app.update();
        }
        assert!(!baked(&app, e));
        assert!(app.world().get::<RunningBake>(e).is_none());
    }

    /// A surface despawned while its bake runs takes the task with it; a surface whose
    /// points move while it is baked is baked again, with the new points.
    #[test]
    fn render_a_surface_that_changes_while_baking_is_baked_again() {
        let mut app = crate::render::main_world_app();
        // A bake large enough to be running still when the next frame starts, mostly.
        let gone = spawn_surface(&mut app, BakeSettings::square(512));
        let e = spawn_surface(&mut app, BakeSettings::square(32));
        app.world_mut().entity_mut(gone).insert(Sleeping);
        app.world_mut().entity_mut(e).insert(Sleeping);
        app.update();
        assert!(
            app.world().get::<RunningBake>(gone).is_some(),
            "the bake started"
        );
        app.world_mut().despawn(gone);
        // Move one point by hand while the surface sleeps (and its bake may be running).
        let moved = {
            let mut points = app.world_mut().get_mut::<SurfacePoints>(e).unwrap();
            points.positions_mut()[55] += Vec2::new(0.3, 0.2);
            points.positions.clone()
        };
        update_until(&mut app, |app| baked(app, e));
        // The images are those of the moved points.
        let surface = app.world().get::<MudSurface>(e).unwrap();
        let alive = app.world().get::<SurfaceSprings>(e).unwrap().alive.clone();
        let input = BakeInput {
            lattice: &surface.lattice,
            positions: &moved,
            alive: &alive,
            break_times: None,
            period: None,
            material: surface_material(
                app.world().get::<SurfaceSprings>(e).unwrap(),
                surface.params(),
            ),
        };
        let maps = bake(&input, &BakeSettings::square(32)).unwrap();
        let expected = BakedImages::from_maps(&maps, BakedColors::default()).unwrap();
        let handles = app.world().get::<BakedCrackMaps>(e).unwrap();
        let images = app.world().resource::<Assets<Image>>();
        let albedo = images.get(&handles.albedo).unwrap();
        assert_eq!(
            albedo.data, expected.albedo.data,
            "baked with the moved point"
        );
    }
}
