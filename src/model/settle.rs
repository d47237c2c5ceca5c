//! When a surface has settled: dried out and at rest. The plugin puts settled surfaces to sleep
//! ([`SleepSettings`](crate::plugin::SleepSettings)) and the bake waits for it
//! ([`simulate_to_end`](crate::bake::simulate_to_end)).

use super::schemes::Shrink;
use super::state::{PointArrays, SpringArrays};

/// How closely a surface must have dried and come to rest to count as settled, and how often
/// that is checked.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SettleCheck {
    /// Largest `|L − αL0| / L0` over the springs for a surface to count as dried out. A rest
    /// length further off that one more step no longer changes (f32 rounding stalls the
    /// explicit shrink about `ulp(L)/(2·Δt·s)` short of αL0) counts as dried too.
    pub rest_tolerance: f32,
    /// Largest kinetic energy per point (in model units, ½·m·|v|²) for a surface to count as
    /// at rest.
    pub kinetic_energy_per_point: f64,
    /// Steps between two checks of a surface (the check reads every spring and point once).
    pub check_every: u64,
}

impl Default for SettleCheck {
    fn default() -> Self {
        Self {
            rest_tolerance: 1e-5,
            kinetic_energy_per_point: 1e-12,
            check_every: 32,
        }
    }
}

impl SettleCheck {
    /// `true` when every rest length has dried (within [`SettleCheck::rest_tolerance`] of its
    /// target, or at the f32 fixed point of `shrink`, which no further step moves) and the
    /// points are at rest. `shrink` is the surface's own ([`Surface::shrink`]).
    ///
    /// [`Surface::shrink`]: crate::model::Surface::shrink
    pub fn is_settled(&self, points: &PointArrays, springs: &SpringArrays, shrink: Shrink) -> bool {
        self.rest_lengths_dried(springs, |l, t| shrink.is_fixed_point(l, t)) && self.at_rest(points)
    }

    /// Whether every spring's rest length `L` is within tolerance of its target, or `stalled`
    /// says it stays where it is (`stalled(L, αL0)`).
    pub(crate) fn rest_lengths_dried(
        &self,
        springs: &SpringArrays,
        stalled: impl Fn(f32, f32) -> bool,
    ) -> bool {
        // While drying, the first spring already fails.
        springs
            .rest_lengths
            .iter()
            .zip(&springs.target_lengths)
            .zip(&springs.initial_lengths)
            .all(|((&l, &t), &l0)| (l - t).abs() <= self.rest_tolerance * l0 || stalled(l, t))
    }

    /// Whether the kinetic energy per point is at most
    /// [`SettleCheck::kinetic_energy_per_point`].
    pub(crate) fn at_rest(&self, points: &PointArrays) -> bool {
        let n = points.len().max(1) as f64;
        points.kinetic_energy() <= self.kinetic_energy_per_point * n
    }
}
