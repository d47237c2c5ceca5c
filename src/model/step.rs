//! The three passes of one step of the original scheme, exactly as the model specifies them.
//!
//! 1. [`accumulate_forces`]: each live spring of length ℓ and rest length L has strain
//!    ε = (ℓ − L)/L. If ε ≥ ε_T the spring dies (and is never simulated again); otherwise the
//!    force k(ℓ − L) along the spring is added to both ends with opposite signs.
//! 2. [`shrink_rest_lengths`]: L ← L + Δt·s·(αL0 − L).
//!
//!    On a periodic lattice the spring's vector is the minimum image of `x_b − x_a`.
//! 3. [`integrate`]: each free point gets v ← μ(v + Δt·F/m), x ← x + Δt·v; then F ← 0 for every
//!    point.

use bevy::math::Vec2;

use super::params::SimParams;
use super::periodic::min_image;
use super::state::{PointArrays, SpringArrays};

/// Pass 1: spring forces and breaking.
///
/// Indices of springs that break are pushed onto `broken` in spring order. A spring whose two
/// ends coincide (ℓ = 0) has no direction and applies no force, so meeting points never make a
/// NaN.
pub fn accumulate_forces(
    points: &mut PointArrays,
    springs: &mut SpringArrays,
    broken: &mut Vec<u32>,
) {
    // One loop per plane, so the open plane's loop is the model's exactly, with no test of
    // the period per spring.
    match springs.period {
        None => forces_on(points, springs, broken, |d| d),
        Some(period) => forces_on(points, springs, broken, move |d| min_image(d, period)),
    }
}

/// [`accumulate_forces`] with each spring's vector `x_b − x_a` passed through `vector`.
#[inline(always)]
fn forces_on(
    points: &mut PointArrays,
    springs: &mut SpringArrays,
    broken: &mut Vec<u32>,
    vector: impl Fn(Vec2) -> Vec2,
) {
    let positions = &points.positions;
    let forces = &mut points.forces;
    for i in 0..springs.ends.len() {
        if !springs.alive[i] {
            continue;
        }
        let [a, b] = springs.ends[i];
        let (a, b) = (a as usize, b as usize);
        let d = vector(positions[b] - positions[a]);
        let l = d.length();
        let rest = springs.rest_lengths[i];
        let strain = (l - rest) / rest;
        if strain >= springs.breaking_strain[i] {
            springs.alive[i] = false;
            springs.broken += 1;
            broken.push(i as u32);
            continue;
        }
        let direction = if l > 0.0 { d / l } else { Vec2::ZERO };
        let f = direction * (springs.stiffness[i] * (l - rest));
        forces[a] += f;
        forces[b] -= f;
    }
}

/// `dt·s`: the fraction of `αL0 − L` that one explicit shrink over `dt` takes (the rate of
/// [`shrink_rest_lengths`], and of the fast kernel's shrink).
pub fn shrink_fraction(dt: f32, shrink_rate: f32) -> f32 {
    dt * shrink_rate
}

/// Pass 2: every rest length moves towards α·L0 by the explicit update L ← L + Δt·s·(αL0 − L).
pub fn shrink_rest_lengths(springs: &mut SpringArrays, params: &SimParams) {
    let rate = shrink_fraction(params.dt, params.shrink_rate);
    for (l, &target) in springs.rest_lengths.iter_mut().zip(&springs.target_lengths) {
        *l += rate * (target - *l);
    }
}

/// Pass 3: semi-implicit Euler with velocity damping for free points; every force is cleared.
pub fn integrate(points: &mut PointArrays, params: &SimParams) {
    let (dt, mu) = (params.dt, params.damping);
    let PointArrays {
        positions,
        velocities,
        forces,
        masses,
        fixed,
        ..
    } = points;
    for i in 0..positions.len() {
        if !fixed[i] {
            let v = mu * (velocities[i] + dt * forces[i] / masses[i]);
            velocities[i] = v;
            positions[i] += dt * v;
        }
        forces[i] = Vec2::ZERO;
    }
}
