//! Surfaces that cost nothing while nothing sees them: no upload, and (opt-in) no simulation.

use bevy::camera::visibility::ViewVisibility;
use bevy::ecs::prelude::*;
use bevy::ecs::reflect::ReflectComponent;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;

use super::MudRenderState;
use crate::plugin::SurfaceControl;

/// On a surface: simulate it only while some camera (or a light's shadow view) sees one of its
/// drawn layers. Out of sight it does not step and its clock stops, as if paused; it goes on
/// from where it stopped when it is seen again (one frame later: visibility is known at the end
/// of a frame). A surface with every layer off is never seen, so it never steps.
/// [`SurfaceControl::is_out_of_sight`] tells whether it is held. Removing the component lets the
/// surface run again.
#[derive(Component, Reflect, Debug, Clone, Copy, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct SimulateWhileSeen;

/// Whether any camera or light saw one of the surface's layers in the last visibility check.
pub(crate) fn any_layer_seen(state: &MudRenderState, views: &Query<&ViewVisibility>) -> bool {
    state
        .layer_entities()
        .iter()
        .any(|&layer| views.get(layer).is_ok_and(|v| v.get()))
}

/// Holds each [`SimulateWhileSeen`] surface that nothing saw this frame, and lets go of those
/// seen. Without change detection: a change to `SurfaceControl` would wake a sleeping surface.
pub(crate) fn hold_unseen_surfaces(
    mut surfaces: Query<(&MudRenderState, &mut SurfaceControl), With<SimulateWhileSeen>>,
    views: Query<&ViewVisibility>,
) {
    for (state, mut control) in &mut surfaces {
        let unseen = !any_layer_seen(state, &views);
        if control.out_of_sight != unseen {
            control.bypass_change_detection().out_of_sight = unseen;
        }
    }
}

/// A surface that loses [`SimulateWhileSeen`] runs again.
pub(crate) fn release_on_remove(
    removed: On<Remove, SimulateWhileSeen>,
    mut controls: Query<&mut SurfaceControl>,
) {
    if let Ok(mut control) = controls.get_mut(removed.entity) {
        control.bypass_change_detection().out_of_sight = false;
    }
}
