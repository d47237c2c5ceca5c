//! Frame and simulation timings for panels and logs: deprecated since 0.2 in favour of
//! [`MudDiagnosticsPlugin`](crate::MudDiagnosticsPlugin), kept for one release.
#![allow(deprecated)]

use std::time::{Duration, Instant};

use bevy::app::{App, First, FixedUpdate, Plugin};
use bevy::ecs::intern::Interned;
use bevy::ecs::prelude::*;
use bevy::ecs::schedule::ScheduleLabel;

use crate::plugin::{MudSurface, MudcrackSystems, SurfaceClock, SurfaceSprings};

/// Measures the simulation's wall-clock cost per frame, the frame rate, and per surface the
/// steps and spring updates per second; results in [`MudFrameStats`] and [`SurfaceStats`].
///
/// `schedule` must be the schedule [`MudcrackPlugin`](crate::MudcrackPlugin) runs in
/// (default `FixedUpdate`).
#[deprecated(
    since = "0.2.0",
    note = "use `MudDiagnosticsPlugin` and Bevy's `DiagnosticsStore`"
)]
#[derive(Debug, Clone)]
pub struct MudStatsPlugin {
    /// The simulation's schedule.
    pub schedule: Interned<dyn ScheduleLabel>,
}

impl Default for MudStatsPlugin {
    fn default() -> Self {
        Self {
            schedule: FixedUpdate.intern(),
        }
    }
}

impl Plugin for MudStatsPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<MudFrameStats>()
            .init_resource::<SimTimer>()
            .add_systems(
                self.schedule,
                (
                    start_timer.before(MudcrackSystems::Prepare),
                    stop_timer.after(MudcrackSystems::Writeback),
                ),
            )
            .add_systems(First, end_frame);
    }
}

/// Timings of the last frames, smoothed over about half a second.
#[deprecated(
    since = "0.2.0",
    note = "use `MudDiagnosticsPlugin` and Bevy's `DiagnosticsStore`"
)]
#[derive(Resource, Debug, Clone, Default)]
pub struct MudFrameStats {
    /// Frames since the app started.
    pub frames: u64,
    /// Wall-clock time of the last frame, in milliseconds.
    pub frame_ms: f64,
    /// Smoothed frames per second.
    pub fps: f64,
    /// Smoothed wall-clock milliseconds the simulation (every surface) took per frame.
    pub sim_ms_per_frame: f64,
    /// Simulation steps run in the last frame (all surfaces step together).
    pub steps_last_frame: u32,
    /// Sum of frame times over all frames but the first ten (startup), in seconds.
    pub total_frame_s: f64,
    /// Sum of simulation times over all frames but the first ten, in seconds.
    pub total_sim_s: f64,
    last: Option<Instant>,
}

impl MudFrameStats {
    /// Mean frame time in milliseconds, leaving out the first ten frames.
    pub fn mean_frame_ms(&self) -> f64 {
        1e3 * self.total_frame_s / (self.frames.saturating_sub(10).max(1)) as f64
    }

    /// Mean simulation milliseconds per frame, leaving out the first ten frames.
    pub fn mean_sim_ms(&self) -> f64 {
        1e3 * self.total_sim_s / (self.frames.saturating_sub(10).max(1)) as f64
    }
}

/// Per-surface rates, smoothed like [`MudFrameStats`]; added to every surface by
/// [`MudStatsPlugin`].
#[deprecated(
    since = "0.2.0",
    note = "use `MudDiagnosticsPlugin` and Bevy's `DiagnosticsStore`"
)]
#[derive(Component, Debug, Clone, Copy, Default)]
pub struct SurfaceStats {
    /// Simulation steps per wall-clock second.
    pub steps_per_second: f64,
    /// Spring updates (live springs × steps) per wall-clock second.
    pub spring_updates_per_second: f64,
    last_steps: u64,
}

#[derive(Resource, Default)]
struct SimTimer {
    started: Option<Instant>,
    this_frame: Duration,
    steps: u32,
}

fn start_timer(mut timer: ResMut<SimTimer>) {
    timer.started = Some(Instant::now());
}

fn stop_timer(mut timer: ResMut<SimTimer>) {
    if let Some(t) = timer.started.take() {
        timer.this_frame += t.elapsed();
        timer.steps += 1;
    }
}

fn smooth(old: f64, new: f64, dt: f64) -> f64 {
    if old == 0.0 {
        return new;
    }
    let k = (dt / 0.5).clamp(0.0, 1.0);
    old + k * (new - old)
}

fn end_frame(
    mut commands: Commands,
    mut stats: ResMut<MudFrameStats>,
    mut timer: ResMut<SimTimer>,
    mut surfaces: Query<
        (
            Entity,
            &SurfaceClock,
            &SurfaceSprings,
            Option<&mut SurfaceStats>,
        ),
        With<MudSurface>,
    >,
) {
    let now = Instant::now();
    let sim = std::mem::take(&mut timer.this_frame).as_secs_f64();
    stats.steps_last_frame = std::mem::take(&mut timer.steps);
    let Some(last) = stats.last.replace(now) else {
        return;
    };
    let dt = (now - last).as_secs_f64().max(1e-9);
    stats.frames += 1;
    stats.frame_ms = dt * 1e3;
    stats.fps = smooth(stats.fps, 1.0 / dt, dt);
    stats.sim_ms_per_frame = smooth(stats.sim_ms_per_frame, sim * 1e3, dt);
    if stats.frames > 10 {
        stats.total_frame_s += dt;
        stats.total_sim_s += sim;
    }
    for (entity, clock, springs, surface_stats) in &mut surfaces {
        match surface_stats {
            Some(mut s) => {
                let steps = clock.steps.saturating_sub(s.last_steps) as f64;
                s.last_steps = clock.steps;
                s.steps_per_second = smooth(s.steps_per_second, steps / dt, dt);
                s.spring_updates_per_second = smooth(
                    s.spring_updates_per_second,
                    steps * springs.live() as f64 / dt,
                    dt,
                );
            }
            None => {
                commands.entity(entity).try_insert(SurfaceStats {
                    last_steps: clock.steps,
                    ..Default::default()
                });
            }
        }
    }
}
