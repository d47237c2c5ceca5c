//! When settled surfaces fall asleep, and how that is decided.

use bevy::ecs::reflect::ReflectResource;
use bevy::ecs::resource::Resource;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;

use crate::model::{PointArrays, SettleCheck, Shrink, SpringArrays};

/// When settled surfaces fall asleep (see [`Sleeping`](super::Sleeping)). A resource; change it
/// at any time.
#[derive(Resource, Reflect, Debug, Clone, PartialEq)]
#[reflect(Resource, Default, Debug, PartialEq)]
pub struct SleepSettings {
    /// `false`: surfaces never sleep.
    pub enabled: bool,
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

impl Default for SleepSettings {
    fn default() -> Self {
        let check = SettleCheck::default();
        Self {
            enabled: true,
            rest_tolerance: check.rest_tolerance,
            kinetic_energy_per_point: check.kinetic_energy_per_point,
            check_every: check.check_every,
        }
    }
}

impl From<&SleepSettings> for SettleCheck {
    fn from(settings: &SleepSettings) -> Self {
        settings.check()
    }
}

impl SleepSettings {
    /// The settle check these settings make ([`SettleCheck`], the model's).
    pub fn check(&self) -> SettleCheck {
        SettleCheck {
            rest_tolerance: self.rest_tolerance,
            kinetic_energy_per_point: self.kinetic_energy_per_point,
            check_every: self.check_every,
        }
    }

    /// `true` when every rest length has dried (within [`SleepSettings::rest_tolerance`] of its
    /// target, or at the f32 fixed point of `shrink`, which no further step moves) and the
    /// points are at rest: [`SettleCheck::is_settled`]. `shrink` is the surface's own
    /// ([`Surface::shrink`] outside Bevy).
    ///
    /// [`Surface::shrink`]: crate::model::Surface::shrink
    pub fn is_settled_with(
        &self,
        points: &PointArrays,
        springs: &SpringArrays,
        shrink: Shrink,
    ) -> bool {
        self.check().is_settled(points, springs, shrink)
    }

    /// `true` when every rest length is within tolerance of its target and the points are at
    /// rest. A surface whose rest lengths stall short of the tolerance (the default parameters'
    /// do, by f32 rounding) never counts as settled here.
    #[deprecated(
        since = "0.4.0",
        note = "never true for a surface whose rest lengths stall at their f32 fixed point short \
                of the tolerance (default parameters): use `SleepSettings::is_settled_with` \
                with the surface's `Shrink` (`Surface::shrink`); removed in 0.6"
    )]
    pub fn is_settled(&self, points: &PointArrays, springs: &SpringArrays) -> bool {
        let check = self.check();
        check.rest_lengths_dried(springs, |_, _| false) && check.at_rest(points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Lattice, SimParams, Surface};

    /// With the default parameters (Δt·s = 0.002) the f32 shrink stalls about 1.5e-5·L0 short
    /// of αL0, outside the default tolerance: the tolerance alone never calls such a surface
    /// settled, the check with its shrink does.
    #[test]
    #[allow(deprecated)]
    fn a_default_surface_at_its_f32_fixed_point_is_settled() {
        let lattice = Lattice::grid(16, 16).build().unwrap();
        let mut s = Surface::new(lattice, SimParams::default()).unwrap();
        let sleep = SleepSettings::default();
        // Step until one step leaves every rest length as it was.
        let mut before = s.springs.rest_lengths.clone();
        loop {
            s.step();
            if s.springs.rest_lengths == before {
                break;
            }
            before.clone_from(&s.springs.rest_lengths);
            assert!(s.steps < 20_000, "the rest lengths still change");
        }
        let stalled_at = s.steps;
        // The stall is real: further steps change no rest length.
        s.run(100);
        assert_eq!(s.springs.rest_lengths, before);
        let springs = &s.springs;
        let gap = (springs.rest_lengths.iter())
            .zip(&springs.target_lengths)
            .zip(&springs.initial_lengths)
            .map(|((&l, &t), &l0)| (l - t).abs() / l0)
            .fold(0.0f32, f32::max);
        assert!(
            gap > sleep.rest_tolerance && gap < 3e-5,
            "largest |L − αL0|/L0 {gap} at step {stalled_at}"
        );
        assert!(s.points.kinetic_energy() <= sleep.kinetic_energy_per_point * 256.0);
        assert_eq!(s.shrink(), Shrink::of(s.params(), 1));
        assert!(!sleep.is_settled(&s.points, &s.springs), "tolerance alone");
        assert!(sleep.is_settled_with(&s.points, &s.springs, s.shrink()));
        // Still a real test of drying: before the stall the new check says no.
        let mut early = Surface::new(s.lattice().clone(), SimParams::default()).unwrap();
        early.run(stalled_at / 2);
        assert!(!sleep.is_settled_with(&early.points, &early.springs, early.shrink()));
    }
}
