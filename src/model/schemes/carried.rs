//! What of a [`SchemeWorkspace`] a saved surface carries (feature `serialize`): see
//! [`CarriedState`].

use bevy::math::DVec2;

use super::super::params::{EquilibriumSolver, MAX_SUBSTEPS, Scheme, SimParams};
use super::super::stability::{self, StableStep};
use super::super::state::{PointArrays, SpringArrays};
use super::{SchemeWorkspace, StableKey, quasistatic};

/// What a [`SchemeWorkspace`] holds that later steps depend on, beyond the surface's arrays: a
/// quasistatic step still under way, the cached stable step and energy bound with their ages,
/// the power iteration's vector and the quasistatic solver's warm start. A surface saved with it
/// (`crate::snapshot`) takes the same steps after it is loaded, bit for bit.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct CarriedState {
    /// A quasistatic step still under way.
    pub pending: Option<quasistatic::Pending>,
    /// The cached stable step of the current parameters and array sizes, and its age in steps.
    pub stable: Option<(StableStep, u32)>,
    /// The power iteration's vector (empty, or one per point).
    pub power: Vec<DVec2>,
    /// The cached kinetic energy bound of the current springs, and its age in steps.
    pub bound: Option<(f64, u32)>,
    /// Where the next quasistatic relaxation starts, one per point.
    pub warm_start: Option<Vec<DVec2>>,
}

impl CarriedState {
    /// Why the state cannot belong to a surface of `points` points with `params`: a vector of
    /// another length, or a count that a step could not have left (which could make a later
    /// step run for ever).
    pub fn check(
        &self,
        points: usize,
        springs: usize,
        params: &SimParams,
    ) -> Result<(), &'static str> {
        if let Some(pending) = self.pending {
            let quasistatic = matches!(params.scheme, Scheme::Quasistatic { .. });
            let substeps = stability::substeps_of(params, None);
            if !quasistatic || !(1..=substeps).contains(&pending.substeps_left) {
                return Err("scheme.pending: not a step of these parameters");
            }
            if let Some(spring) = pending.window_around {
                let local = matches!(params.solver, EquilibriumSolver::Local { .. });
                if !local || !pending.in_avalanche || spring as usize >= springs {
                    return Err("scheme.pending: a window around no spring of a local solver");
                }
            }
        }
        if let Some((stable, _)) = self.stable
            && !(1..=MAX_SUBSTEPS).contains(&stable.auto_substeps)
        {
            return Err("scheme.stable: substeps out of 1..=1024");
        }
        if !self.power.is_empty() && self.power.len() != points {
            return Err("scheme.power: not one entry per point");
        }
        if self.warm_start.as_ref().is_some_and(|x| x.len() != points) {
            return Err("scheme.warm_start: not one entry per point");
        }
        Ok(())
    }
}

impl SchemeWorkspace {
    /// `true` while a quasistatic step is still under way (see
    /// [`StepInfo::complete`](super::StepInfo::complete)).
    pub(crate) fn has_pending(&self) -> bool {
        self.pending.is_some()
    }

    /// What later steps of this surface depend on (see [`CarriedState`]).
    pub(crate) fn carried(
        &self,
        points: &PointArrays,
        springs: &SpringArrays,
        params: &SimParams,
    ) -> CarriedState {
        let key = StableKey::of(points, springs, params);
        let power = &self.power.v;
        CarriedState {
            pending: self.pending,
            stable: (self.stable)
                .filter(|(k, _)| *k == key)
                .map(|(_, s)| (s, self.stable_age)),
            power: if power.len() == points.len() {
                power.clone()
            } else {
                Vec::new()
            },
            bound: (self.bound)
                .filter(|(len, _)| *len == springs.len())
                .map(|(_, b)| (b, self.bound_age)),
            warm_start: self.relax.warm_start(&points.positions),
        }
    }

    /// Puts back what [`SchemeWorkspace::carried`] took from a surface whose state is now
    /// `points`, `springs` and `params` ([`CarriedState::check`] must have passed).
    pub(crate) fn restore_carried(
        &mut self,
        carried: CarriedState,
        points: &PointArrays,
        springs: &SpringArrays,
        params: &SimParams,
    ) {
        self.clear();
        self.pending = carried.pending;
        if let Some((stable, age)) = carried.stable {
            self.stable = Some((StableKey::of(points, springs, params), stable));
            self.stable_age = age;
        }
        self.power.v = carried.power;
        if let Some((bound, age)) = carried.bound {
            self.bound = Some((springs.len(), bound));
            self.bound_age = age;
        }
        if let Some(x) = carried.warm_start {
            self.relax.set_warm_start(x, &points.positions);
        }
    }
}
