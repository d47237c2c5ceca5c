//! Snapshots of the plugin's surface entities: taking one from an entity's components, and
//! spawning a surface from one as a single [`MudSurface`] whose insert hook puts the saved
//! state in place of a fresh one.

use std::sync::Arc;

use bevy::ecs::change_detection::DetectChangesMut;
use bevy::ecs::entity::Entity;
use bevy::ecs::query::{Has, QueryData};
use bevy::ecs::world::{DeferredWorld, World};
use bevy::log::warn;

use super::{EcsState, ParamsApplied, ResetRequest, Restored, SnapshotError, SurfaceSnapshot};
use crate::plugin::PendingRestore;
use crate::plugin::{
    MudSurface, Sleeping, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceHealth,
    SurfaceLattice, SurfacePoints, SurfaceSprings, SurfaceWorkspace,
};

/// What a snapshot reads of a surface entity: `Query<SnapshotQuery>` in a system, then
/// [`SnapshotQueryItem::snapshot`].
///
/// ```
/// # use bevy::prelude::*;
/// # use bevy_mudcrack::prelude::*;
/// fn save(surfaces: Query<(Entity, SnapshotQuery)>) -> Result {
///     for (entity, surface) in &surfaces {
///         std::fs::write(format!("mud-{entity}.snap"), surface.snapshot().to_bytes())?;
///     }
///     Ok(())
/// }
/// # App::new().add_systems(Update, save);
/// ```
#[derive(QueryData)]
pub struct SnapshotQuery {
    surface: &'static MudSurface,
    points: &'static SurfacePoints,
    springs: &'static SurfaceSprings,
    clock: &'static SurfaceClock,
    control: &'static SurfaceControl,
    workspace: &'static SurfaceWorkspace,
    health: &'static SurfaceHealth,
    sleeping: Has<Sleeping>,
}

impl SnapshotQueryItem<'_, '_> {
    /// Everything the surface needs to go on ([`SurfaceSnapshot`]).
    pub fn snapshot(&self) -> SurfaceSnapshot {
        let (surface, workspace) = (self.surface, self.workspace);
        let snapshot = SurfaceSnapshot::of_state(
            surface.lattice(),
            &surface.params,
            (self.clock.time, self.clock.steps),
            self.points,
            self.springs,
            &workspace.scheme,
            workspace.fast.as_ref(),
        );
        let params = match workspace.applied_generation {
            None => ParamsApplied::Never,
            Some(g) if g == surface.generation => ParamsApplied::Current,
            Some(_) => ParamsApplied::Changed,
        };
        let control = self.control;
        SurfaceSnapshot {
            ecs: EcsState {
                paused: control.is_paused(),
                single_steps: control.pending_steps,
                reset: ResetRequest::of(control.reset),
                sleeping: self.sleeping,
                params,
                energy_bound: workspace.energy_bound,
            },
            stopped: self.health.reason().map(ToString::to_string),
            ..snapshot
        }
    }
}

impl SurfaceSnapshot {
    /// The snapshot of the surface entity `entity` of `world`; [`SnapshotError::NotASurface`]
    /// if it is not one.
    pub fn capture(world: &World, entity: Entity) -> Result<Self, SnapshotError> {
        let not_a_surface = SnapshotError::NotASurface(entity);
        let mut query = world
            .try_query::<SnapshotQuery>()
            .ok_or(not_a_surface.clone())?;
        let item = query.get(world, entity).map_err(|_| not_a_surface)?;
        Ok(item.snapshot())
    }
}

impl MudSurface {
    /// A surface that goes on from `snapshot`: spawn it (one component, as
    /// [`MudSurface::new`]'s) and its insert hook puts the saved state, clock, controls and
    /// sleep in place of a fresh state. `Err` when the snapshot cannot run (see
    /// [`SnapshotError::Invalid`]).
    ///
    /// The saved state is applied once, by the insert that the returned value is part of; a
    /// later insert of a clone of the inserted component rebuilds a fresh state.
    pub fn from_snapshot(snapshot: SurfaceSnapshot) -> Result<Self, SnapshotError> {
        snapshot.check()?;
        Ok(Self {
            lattice: SurfaceLattice(Arc::clone(&snapshot.lattice)),
            params: snapshot.params.clone(),
            generation: 0,
            restore: Some(Box::new(snapshot)),
        })
    }
}

/// The insert hook's part for a [`MudSurface::from_snapshot`]: puts the saved state into the
/// entity's components. `false` when the snapshot cannot be restored (the hook then builds a
/// fresh state).
impl PendingRestore for SurfaceSnapshot {
    fn restore_into(
        self: Box<Self>,
        world: &mut DeferredWorld,
        entity: Entity,
        generation: u64,
    ) -> bool {
        restore_into(*self, world, entity, generation)
    }

    fn clone_box(&self) -> Box<dyn PendingRestore> {
        Box::new(self.clone())
    }
}

fn restore_into(
    snapshot: SurfaceSnapshot,
    world: &mut DeferredWorld,
    entity: Entity,
    generation: u64,
) -> bool {
    let Restored {
        time,
        steps,
        points,
        springs,
        scheme,
        fast,
        ecs,
        ..
    } = match snapshot.restore() {
        Ok(restored) => restored,
        Err(e) => {
            warn!("mud surface {entity}: snapshot not loaded ({e}); starting it afresh");
            return false;
        }
    };
    if let Some(mut p) = world.get_mut::<SurfacePoints>(entity) {
        *p.arrays_mut() = points;
    }
    if let Some(mut s) = world.get_mut::<SurfaceSprings>(entity) {
        *s = SurfaceSprings::new(springs);
    }
    if let Some(mut clock) = world.get_mut::<SurfaceClock>(entity) {
        *clock = SurfaceClock { time, steps };
    }
    if let Some(mut breaks) = world.get_mut::<SurfaceBreaks>(entity) {
        breaks.springs.clear();
        breaks.midpoints.clear();
    }
    if let Some(mut workspace) = world.get_mut::<SurfaceWorkspace>(entity) {
        *workspace = SurfaceWorkspace {
            fast,
            step_unfinished: scheme.has_pending(),
            scheme,
            energy_bound: ecs.energy_bound,
            applied_generation: match ecs.params {
                ParamsApplied::Never => None,
                ParamsApplied::Current => Some(generation),
                ParamsApplied::Changed => Some(generation.wrapping_sub(1)),
            },
            ..SurfaceWorkspace::default()
        };
    }
    if let Some(mut health) = world.get_mut::<SurfaceHealth>(entity) {
        *health = SurfaceHealth::default();
    }
    if let Some(mut control) = world.get_mut::<SurfaceControl>(entity) {
        // Unchanged as far as change detection goes: a change would wake a sleeping surface.
        let control = control.bypass_change_detection();
        if ecs.paused {
            control.pause();
        } else {
            control.resume();
        }
        control.pending_steps = ecs.single_steps;
        control.reset = ecs.reset.map(ResetRequest::seed);
        control.stepping = false;
    }
    let mut commands = world.commands();
    let mut entity = commands.entity(entity);
    if ecs.sleeping {
        entity.try_insert(Sleeping);
    } else {
        entity.try_remove::<Sleeping>();
    }
    true
}
