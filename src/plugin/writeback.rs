//! The last stage of a tick: clocks advance, the game hears what happened, settled surfaces fall
//! asleep.

use bevy::ecs::change_detection::DetectChangesMut;
use bevy::ecs::entity::Entity;
use bevy::ecs::message::MessageWriter;
use bevy::ecs::name::Name;
use bevy::ecs::query::Without;
use bevy::ecs::system::{Commands, Query, Res, ResMut, SystemParam};
use bevy::log::warn;
use bevy::math::Vec3;
use bevy::transform::components::GlobalTransform;

use super::budget::BudgetTracker;
use super::components::{
    MudSurface, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceHealth,
    SurfacePoints, SurfaceSprings, SurfaceWorkspace,
};
use super::messages::{
    CracksFormed, SpringBroken, SurfaceDiverged, SurfaceSettled, SurfaceStopped,
};
use super::sleep::SleepSettings;
use super::totals::SimulationTotals;

/// What the writeback reads and writes of each awake surface.
type WritebackData = (
    Entity,
    Option<&'static Name>,
    &'static MudSurface,
    &'static SurfaceControl,
    &'static SurfaceBreaks,
    &'static mut SurfaceWorkspace,
    &'static SurfaceHealth,
    &'static mut SurfaceClock,
    &'static SurfacePoints,
    &'static SurfaceSprings,
    Option<&'static GlobalTransform>,
);

/// The messages the writeback sends.
#[derive(SystemParam)]
pub(crate) struct Outbox<'w> {
    broken: MessageWriter<'w, SpringBroken>,
    diverged: MessageWriter<'w, SurfaceDiverged>,
    stopped: MessageWriter<'w, SurfaceStopped>,
    settled: MessageWriter<'w, SurfaceSettled>,
}

/// What the stage reads and writes.
#[derive(SystemParam)]
pub(crate) struct Writeback<'w, 's> {
    surfaces: Query<'w, 's, WritebackData, Without<Sleeping>>,
    settings: Res<'w, SleepSettings>,
    outbox: Outbox<'w>,
    tracker: ResMut<'w, BudgetTracker>,
    totals: ResMut<'w, SimulationTotals>,
    commands: Commands<'w, 's>,
}

impl Writeback<'_, '_> {
    /// The whole stage: per surface that stepped, a [`SpringBroken`] message per broken spring
    /// and one [`CracksFormed`] event, its clock advanced (unless its step goes on next tick);
    /// per surface stopped this tick, a warning, a [`SurfaceStopped`] message and, for a
    /// divergence, a [`SurfaceDiverged`] message; settled
    /// surfaces put to sleep (checked every [`SleepSettings::check_every`] steps) with a
    /// [`SurfaceSettled`] message. Then the tick's time is added to the frame's budget and to
    /// the [`SimulationTotals`].
    pub(crate) fn run(&mut self) {
        let every = self.settings.check_every.max(1);
        let Self {
            surfaces,
            settings,
            outbox,
            tracker,
            totals,
            commands,
        } = self;
        for item in surfaces.iter_mut() {
            let (
                entity,
                name,
                surface,
                control,
                breaks,
                mut workspace,
                health,
                mut clock,
                points,
                springs,
                transform,
            ) = item;
            // The plugin's own health changes only here and in the stages before, within this
            // system: one that differs from the last recorded was set this tick.
            if workspace.own_health.as_ref() != Some(health) {
                if let Some(reason) = health.reason() {
                    let label =
                        name.map_or_else(|| format!("{entity}"), |n| format!("{n} ({entity})"));
                    warn!("mud surface {label} stopped: {reason}");
                    if reason.divergence().is_some() {
                        outbox.diverged.write(SurfaceDiverged {
                            surface: entity,
                            reason: reason.to_string(),
                        });
                    }
                    outbox.stopped.write(SurfaceStopped {
                        surface: entity,
                        reason: reason.clone(),
                    });
                }
                workspace.bypass_change_detection().own_health = Some(health.clone());
            }
            if !control.stepping || health.is_stopped() {
                continue;
            }
            let time = clock.time;
            if !breaks.springs.is_empty() {
                let to_world = transform.copied().unwrap_or_default();
                let world =
                    |p: bevy::math::Vec2| to_world.transform_point(Vec3::new(p.x, p.y, 0.0));
                outbox
                    .broken
                    .write_batch(breaks.springs.iter().zip(&breaks.midpoints).map(
                        |(&spring, &local_position)| SpringBroken {
                            surface: entity,
                            spring,
                            local_position,
                            position: world(local_position),
                            time,
                        },
                    ));
                commands.trigger(CracksFormed {
                    surface: entity,
                    springs: breaks.springs.clone(),
                    local_positions: breaks.midpoints.clone(),
                    time,
                });
            }
            if !workspace.step_unfinished {
                // Saturating: the clock and the totals are public, and may be set to anything.
                clock.steps = clock.steps.saturating_add(1);
                clock.time += surface.params.dt as f64;
                totals.steps = totals.steps.saturating_add(1);
                totals.spring_updates = totals.spring_updates.saturating_add(springs.live() as u64);
            }
            if settings.enabled
                && !workspace.step_unfinished
                && clock.steps % every == 0
                && settings.is_settled_with(
                    points,
                    springs,
                    workspace.scheme.shrink(points, springs, &surface.params),
                )
            {
                // The entity may be despawned by a command queued before this one.
                commands.entity(entity).try_insert(Sleeping);
                outbox.settled.write(SurfaceSettled { surface: entity });
            }
        }
        totals.busy = totals.busy.saturating_add(tracker.spend());
    }
}
