//! The cracks' crossings of each surface whose mud is drawn (main world), placed again in the
//! frames springs broke, for the mud layer's vertex stage.

use std::sync::{Arc, Weak};

use bevy::ecs::prelude::*;

use super::state::MudRenderState;
use super::style::MudStyle;
use crate::bake::surface_material;
use crate::crack_edges::CrackCrossings;
use crate::model::Lattice;
use crate::plugin::{MudSurface, SurfaceSprings};

/// Where each broken spring of a drawn surface is crossed by its crack (uploaded as it is).
#[derive(Component, Debug)]
pub(crate) struct CrackEdges {
    pub(super) crossings: CrackCrossings,
    lattice: Weak<Lattice>,
}

impl CrackEdges {
    fn is_for(&self, lattice: &Arc<Lattice>) -> bool {
        std::ptr::eq(self.lattice.as_ptr(), Arc::as_ptr(lattice))
    }
}

/// A surface whose crossings [`update_crack_edges`] keeps.
type EdgesQuery<'a> = (
    Entity,
    &'a MudSurface,
    &'a MudRenderState,
    Ref<'a, SurfaceSprings>,
    Option<&'a MudStyle>,
    Option<&'a mut CrackEdges>,
);

/// Keeps [`CrackEdges`] on every surface whose mud layer is drawn: made for its lattice, and
/// placed again when its count of broken springs or its style's edge roughness changed (no work
/// in other frames; a surface whose mud is not drawn has none).
pub(super) fn update_crack_edges(mut commands: Commands, mut surfaces: Query<EdgesQuery>) {
    for (entity, surface, state, springs, style, edges) in &mut surfaces {
        let roughness = style.copied().unwrap_or_default().finite().edge_roughness;
        let lattice = surface.lattice();
        if !state.drawn_flags()[0] || springs.alive.len() != lattice.spring_count() {
            if edges.is_some() {
                commands.entity(entity).try_remove::<CrackEdges>();
            }
            continue;
        }
        match edges {
            Some(mut edges) if edges.is_for(lattice) => {
                let crossings = &mut edges.bypass_change_detection().crossings;
                let rougher = crossings.roughness() != roughness;
                crossings.set_roughness(roughness);
                if (springs.is_changed() || rougher)
                    && crossings.update_with_count(lattice, &springs.alive, springs.broken)
                {
                    edges.set_changed();
                }
            }
            _ => {
                let mut crossings = CrackCrossings::new(lattice);
                crossings.set_roughness(roughness);
                crossings.update_with_count(lattice, &springs.alive, springs.broken);
                commands.entity(entity).try_insert(CrackEdges {
                    crossings,
                    lattice: Arc::downgrade(lattice),
                });
            }
        }
    }
}

/// The [`BufferKind::Drying`](super::buffers::BufferKind::Drying) buffer of a surface: the mud's
/// length per unit of initial length.
pub(super) fn drying(surface: &MudSurface, springs: &SurfaceSprings) -> [f32; 4] {
    [surface_material(springs, surface.params()), 0.0, 0.0, 0.0]
}
