//! Drawing surfaces with a `Camera2d`: [`MudDraw2d`] on a surface draws its layers as `Mesh2d`s
//! through Bevy's 2D pipeline (feature `render2d`, see [`MudMaterial2d`](super::MudMaterial2d)),
//! unlit as Bevy's 2D is.

use bevy::ecs::prelude::*;
use bevy::ecs::reflect::ReflectComponent;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;

/// Draws a surface's layers with Bevy's 2D pipeline (`Mesh2d`), for a `Camera2d`, instead of
/// the 3D one. Insert it with the [`MudSurface`](crate::plugin::MudSurface); inserting or
/// removing it later rebuilds the layers. The surface lies in its entity's local XY plane as in
/// 3D, so in a 2D scene it faces the camera, the crack floor one `MudStyle::thickness` behind
/// the mud. Needs the `render2d` feature (without it the surface is drawn in 3D and a warning
/// says so).
#[derive(Component, Reflect, Debug, Clone, Copy, Default, PartialEq, Eq)]
#[reflect(Component, Default, Debug, PartialEq)]
pub struct MudDraw2d;

/// Without the `render2d` feature: a [`MudDraw2d`] surface is drawn in 3D, and a warning says so.
#[cfg(not(feature = "render2d"))]
pub(crate) fn warn_without_2d(new: Query<(), Added<MudDraw2d>>) {
    if !new.is_empty() {
        bevy::log::warn_once!(
            "bevy_mudcrack: MudDraw2d needs the `render2d` feature; the surface is drawn in 3D"
        );
    }
}
