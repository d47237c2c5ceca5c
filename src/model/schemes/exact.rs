//! The exact scheme: damping per second and the exact shrink.
//!
//! Per substep of length h: the original scheme's force pass (with its breaking rule), then
//! `L ← αL0 + (L − αL0)·e^(−s·h)` (stable and monotone for any s·h), then the original scheme's
//! integration with μ = e^(−γh). The damping rate γ and the shrink no longer depend on the
//! step, so results converge as Δt shrinks.

use super::super::params::SimParams;
use super::super::state::{PointArrays, SpringArrays};
use super::super::step;
use super::super::substrate::tether_forces;

/// The exact shrink of every rest length over a time h: `L ← αL0 + (L − αL0)·factor` with
/// `factor = e^(−s·h)`.
pub fn shrink_exact(springs: &mut SpringArrays, factor: f32) {
    for (l, &target) in springs.rest_lengths.iter_mut().zip(&springs.target_lengths) {
        *l = target + (*l - target) * factor;
    }
}

/// `e^(−s·h)` for one of `n` substeps (0 counts as 1) of length h = Δt/n: the `factor` of
/// [`shrink_exact`] in [`steps`].
pub fn shrink_factor(params: &SimParams, n: u32) -> f32 {
    let h = params.dt / n.max(1) as f32;
    (-params.shrink_rate * h).exp()
}

/// `n` substeps of Δt/n of the exact scheme with damping rate `gamma` per second.
pub fn steps(
    points: &mut PointArrays,
    springs: &mut SpringArrays,
    params: &SimParams,
    gamma: f32,
    n: u32,
    broken: &mut Vec<u32>,
) {
    let h = params.dt / n.max(1) as f32;
    let sub = SimParams {
        dt: h,
        damping: (-gamma * h).exp(),
        ..params.clone()
    };
    let factor = shrink_factor(params, n);
    for _ in 0..n.max(1) {
        step::accumulate_forces(points, springs, broken);
        tether_forces(points, &params.substrate, springs.period);
        shrink_exact(springs, factor);
        step::integrate(points, &sub);
    }
}
