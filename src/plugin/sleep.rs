//! When settled surfaces fall asleep, and how that is decided.

use bevy::ecs::reflect::ReflectResource;
use bevy::ecs::resource::Resource;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;

use crate::model::{PointArrays, SpringArrays};

/// When settled surfaces fall asleep (see [`Sleeping`](super::Sleeping)). A resource; change it
/// at any time.
#[derive(Resource, Reflect, Debug, Clone, PartialEq)]
#[reflect(Resource, Default, Debug, PartialEq)]
pub struct SleepSettings {
    /// `false`: surfaces never sleep.
    pub enabled: bool,
    /// Largest `|L − αL0| / L0` over the springs for a surface to count as dried out.
    pub rest_tolerance: f32,
    /// Largest kinetic energy per point (in model units, ½·m·|v|²) for a surface to count as
    /// at rest.
    pub kinetic_energy_per_point: f64,
    /// Steps between two checks of a surface (the check reads every spring and point once).
    pub check_every: u64,
}

impl Default for SleepSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            rest_tolerance: 1e-5,
            kinetic_energy_per_point: 1e-12,
            check_every: 32,
        }
    }
}

impl SleepSettings {
    /// `true` when every rest length is within tolerance of its target and the points are at
    /// rest.
    pub fn is_settled(&self, points: &PointArrays, springs: &SpringArrays) -> bool {
        // The rest lengths first: while drying, the first spring already fails.
        let n = points.len().max(1) as f64;
        springs
            .rest_lengths
            .iter()
            .zip(&springs.target_lengths)
            .zip(&springs.initial_lengths)
            .all(|((&l, &t), &l0)| (l - t).abs() <= self.rest_tolerance * l0)
            && points.kinetic_energy() <= self.kinetic_energy_per_point * n
    }
}
