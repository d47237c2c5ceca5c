//! How large a step a surface can take, and how many substeps it needs.
//!
//! The explicit step `v ← μ(v + h·F/m)`, `x ← x + h·v` is stable for a mode of angular frequency
//! ω only while `(hω)² < 2(1 + μ)/μ`, so the largest eigenvalue λ_max of K/m (K the stiffness
//! matrix of the free points) sets the step:
//!
//! ```text
//! Δt_crit = √(2(1 + μ)/μ) / √λ_max
//! ```
//!
//! [`stable_step`] bounds λ_max with Gershgorin's theorem (per free point, the stiffness of its
//! springs counted on the diagonal and again for each free neighbour: at most 12·k_max/m on the
//! triangular lattice) and sharpens the estimate by power iteration on K/m, with the compressive
//! part of the geometric stiffness clamped at zero so the matrix is positive semi-definite and
//! never below the true one. The explicit shrink of the original scheme adds its own limit: it is
//! monotone only for `s·Δt ≤ 1` and unstable past 2.
//!
//! Whether a step must be refused is decided in [`divergence`](super::divergence), whether a
//! state is still healthy in [`health`](super::health).

use bevy::math::DVec2;

use super::params::{Scheme, SimParams, Substeps};
use super::state::{PointArrays, SpringArrays};

/// Steps are split so each substep is at most this fraction of the stable step.
pub const SAFETY: f32 = 0.9;
/// Power-iteration estimates are raised by this factor (the Rayleigh quotient approaches λ_max
/// from below) and never exceed the Gershgorin bound.
pub(crate) const POWER_MARGIN: f32 = 1.05;
/// Power iterations of a cold start (from a fixed pseudo-random vector).
pub(crate) const POWER_ITERATIONS: usize = 60;
/// The kinetic energy bound is this many times the most energy the exact dynamics can hold.
pub(crate) const ENERGY_FACTOR: f64 = 100.0;
/// Most substeps `Substeps::Auto` will use for one step ([`MAX_SUBSTEPS`](super::params::MAX_SUBSTEPS)):
/// a step that would need more is refused as unstable.
pub const MAX_AUTO_SUBSTEPS: u32 = super::params::MAX_SUBSTEPS;

/// What [`stable_step`] found.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serialize", derive(serde::Serialize, serde::Deserialize))]
pub struct StableStep {
    /// Gershgorin bound on λ_max(K/m): the largest over free points of
    /// (Σ k of its live springs + Σ k of those whose other end is free) / m.
    pub lambda_bound: f32,
    /// The estimate used: the power-iteration value times `POWER_MARGIN`, capped at
    /// `lambda_bound`. Zero when no live spring touches a free point.
    pub lambda_max: f32,
    /// The power-iteration Rayleigh quotient itself: a lower estimate of λ_max (0 when no
    /// live spring touches a free point). A step is certainly unstable when it fails the
    /// stability condition even for this value; see [`StableStep::unstable`].
    pub lambda_power: f32,
    /// Largest stiffness among live springs that touch a free point (0 if none).
    pub k_max: f32,
    /// Smallest mass among free points (0 if none).
    pub mass: f32,
    /// Damping per step of the full Δt, μ (seed: `params.damping`; exact: e^(−γΔt); 1 for the
    /// quasistatic scheme).
    pub damping: f32,
    /// The largest stable Δt for one unsplit step: `√(2(1+μ)/μ)/√λ_max` (infinite when
    /// `lambda_max` is 0).
    pub dt_crit: f32,
    /// Largest Δt for which the original scheme's explicit shrink is monotone, `1/s` (infinite when
    /// s = 0 or for the schemes with the exact shrink).
    pub dt_shrink: f32,
    /// Substeps `Substeps::Auto` uses: the fewest n with `Δt/n ≤ SAFETY·Δt_crit(μ^(1/n))`
    /// (and, for the original scheme, `s·Δt/n ≤ 1`); 1 for the quasistatic scheme.
    pub auto_substeps: u32,
}

impl StableStep {
    /// `Δt/Δt_crit` for steps of `dt` split into `substeps` substeps (with the damping per
    /// substep that the split uses).
    pub fn ratio(&self, dt: f32, substeps: u32) -> f32 {
        let n = substeps.max(1);
        let h = dt / n as f32;
        h / crit_for(self.lambda_max, substep_damping(self.damping, n))
    }

    /// `Some(ratio)` when substeps of `dt/substeps` fail the stability condition even for the
    /// power-iteration estimate [`StableStep::lambda_power`] (a lower bound on λ_max), so that
    /// the step is certainly unstable; `ratio` is [`StableStep::ratio`].
    pub fn unstable(&self, dt: f32, substeps: u32) -> Option<f32> {
        let n = substeps.max(1);
        let h = dt / n as f32;
        (h > crit_for(self.lambda_power, substep_damping(self.damping, n)))
            .then(|| self.ratio(dt, substeps))
    }
}

/// μ per substep when the damping per full step is `mu`: `μ^(1/n)`.
pub fn substep_damping(mu: f32, n: u32) -> f32 {
    if n <= 1 { mu } else { mu.powf(1.0 / n as f32) }
}

/// `√(2(1+μ)/μ)/√λ`, infinite for λ = 0.
pub(crate) fn crit_for(lambda: f32, mu: f32) -> f32 {
    if lambda > 0.0 {
        ((2.0 * (1.0 + mu) / mu) / lambda).sqrt()
    } else {
        f32::INFINITY
    }
}

/// μ over one full step of Δt for a scheme.
pub fn step_damping(params: &SimParams) -> f32 {
    match params.scheme {
        Scheme::Original => params.damping,
        Scheme::Exact { damping_per_second } => (-damping_per_second * params.dt).exp(),
        Scheme::Quasistatic { .. } => 1.0,
    }
}

/// Scratch vectors for the power iteration, kept between calls so a warm start costs no
/// allocation.
#[derive(Clone, Debug, Default)]
pub(crate) struct PowerScratch {
    /// The current estimate of the top eigenvector (empty before the first call).
    pub(crate) v: Vec<DVec2>,
    w: Vec<DVec2>,
    u: Vec<DVec2>,
}

impl PowerScratch {
    /// Bytes the scratch holds on the heap.
    pub(crate) fn heap_bytes(&self) -> u64 {
        use crate::model::lattice::heap_bytes;
        heap_bytes(&self.v) + heap_bytes(&self.w) + heap_bytes(&self.u)
    }
}

/// Largest stable step of the surface as it is now; see the module docs.
///
/// Allocates two vectors of the point count for the power iteration.
pub fn stable_step(points: &PointArrays, springs: &SpringArrays, params: &SimParams) -> StableStep {
    stable_step_with(
        points,
        springs,
        params,
        &mut PowerScratch::default(),
        POWER_ITERATIONS,
    )
}

/// [`stable_step`] with reusable scratch vectors and a chosen number of power iterations;
/// starts from the vector left in `scratch` when its length matches the point count.
pub(crate) fn stable_step_with(
    points: &PointArrays,
    springs: &SpringArrays,
    params: &SimParams,
    scratch: &mut PowerScratch,
    iterations: usize,
) -> StableStep {
    let n = points.len();
    let fixed = &points.fixed;
    // Gershgorin bound and k_max.
    let mut row = std::mem::take(&mut scratch.w);
    row.clear();
    row.resize(n, DVec2::ZERO);
    let mut k_max = 0.0f32;
    for i in 0..springs.len() {
        if !springs.alive[i] {
            continue;
        }
        let [a, b] = springs.ends[i];
        let (a, b) = (a as usize, b as usize);
        let (fa, fb) = (!fixed[a], !fixed[b]);
        if !(fa || fb) {
            continue;
        }
        let k = springs.stiffness[i] as f64;
        k_max = k_max.max(springs.stiffness[i]);
        let both = if fa && fb { 2.0 } else { 1.0 };
        if fa {
            row[a].x += both * k;
        }
        if fb {
            row[b].x += both * k;
        }
    }
    // A tether adds k_s to its point's diagonal (a spring to a fixed anchor).
    let tether = tether_stiffness(params);
    if tether > 0.0 {
        for (i, r) in row.iter_mut().enumerate() {
            if !fixed[i] && tethered(points, i) {
                r.x += tether;
            }
        }
    }
    let mut lambda_bound = 0.0f64;
    let mut mass = f32::INFINITY;
    for i in 0..n {
        if !fixed[i] {
            mass = mass.min(points.masses[i]);
            lambda_bound = lambda_bound.max(row[i].x / points.masses[i] as f64);
        }
    }
    if !mass.is_finite() {
        mass = 0.0;
    }
    scratch.w = row;

    let lambda_power = if lambda_bound > 0.0 && iterations > 0 {
        power_iteration(points, springs, tether, scratch, iterations)
    } else {
        0.0
    };
    let lambda_max = ((lambda_power * POWER_MARGIN as f64).min(lambda_bound)) as f32;
    let damping = step_damping(params);
    let dt_crit = crit_for(lambda_max, damping);
    let shrink_limited = matches!(params.scheme, Scheme::Original) && params.shrink_rate > 0.0;
    let dt_shrink = if shrink_limited {
        1.0 / params.shrink_rate
    } else {
        f32::INFINITY
    };
    let auto_substeps = match params.scheme {
        Scheme::Quasistatic { .. } => 1,
        Scheme::Original => auto_count(params.dt, lambda_max, dt_shrink, |n| {
            substep_damping(params.damping, n)
        }),
        Scheme::Exact { damping_per_second } => auto_count(params.dt, lambda_max, dt_shrink, |n| {
            (-damping_per_second * params.dt / n as f32).exp()
        }),
    };
    StableStep {
        lambda_bound: lambda_bound as f32,
        lambda_max,
        lambda_power: lambda_power as f32,
        k_max,
        mass,
        damping,
        dt_crit,
        dt_shrink,
        auto_substeps,
    }
}

/// The fewest substeps n with `Δt/n ≤ SAFETY·crit(μ(n))` and `Δt/n ≤ dt_shrink`.
fn auto_count(dt: f32, lambda: f32, dt_shrink: f32, mu: impl Fn(u32) -> f32) -> u32 {
    let ok = |n: u32| {
        let h = dt / n as f32;
        h <= SAFETY * crit_for(lambda, mu(n)) && h <= dt_shrink
    };
    // With μ = 1 (the least favourable damping) the count is explicit; start just below it.
    let guess = (dt / (SAFETY * crit_for(lambda, 1.0)).min(dt_shrink)).ceil();
    let mut n = if guess.is_finite() {
        (guess as u32).clamp(1, MAX_AUTO_SUBSTEPS)
    } else {
        1
    };
    while n > 1 && ok(n - 1) {
        n -= 1;
    }
    while !ok(n) && n < MAX_AUTO_SUBSTEPS {
        n += 1;
    }
    n
}

/// The substrate's tether stiffness k_s (0 without a substrate).
fn tether_stiffness(params: &SimParams) -> f64 {
    if params.substrate.is_active() {
        params.substrate.stiffness as f64
    } else {
        0.0
    }
}

/// `true` when free point `i` is tethered; before the first step with a substrate has made
/// the tethers, every free point will be.
fn tethered(points: &PointArrays, i: usize) -> bool {
    points.tethered.get(i).copied().unwrap_or(true)
}

/// Tangent stiffness times `v` (and k_s·v at tethered points) (free points only): for each live spring
/// `k[(e·Δv)e + max(0, 1 − L/ℓ)(Δv − (e·Δv)e)]`.
fn stiffness_times(
    points: &PointArrays,
    springs: &SpringArrays,
    tether: f64,
    v: &[DVec2],
    out: &mut [DVec2],
) {
    out.fill(DVec2::ZERO);
    let (pos, fixed) = (&points.positions, &points.fixed);
    for i in 0..springs.len() {
        if !springs.alive[i] {
            continue;
        }
        let [a, b] = springs.ends[i];
        let (a, b) = (a as usize, b as usize);
        let d = springs.vector(i, pos).as_dvec2();
        let l = d.length();
        if l <= 0.0 {
            continue;
        }
        let e = d / l;
        let t = (1.0 - springs.rest_lengths[i] as f64 / l).max(0.0);
        let k = springs.stiffness[i] as f64;
        let dv = v[b] - v[a];
        let along = e * e.dot(dv);
        let f = k * (along + t * (dv - along));
        out[a] -= f;
        out[b] += f;
    }
    for i in 0..out.len() {
        if fixed[i] {
            out[i] = DVec2::ZERO;
        } else if tether > 0.0 && tethered(points, i) {
            out[i] += tether * v[i];
        }
    }
}

/// Power iteration on M^(−1/2) K M^(−1/2) (the same eigenvalues as K/m); returns the last
/// Rayleigh quotient.
fn power_iteration(
    points: &PointArrays,
    springs: &SpringArrays,
    tether: f64,
    scratch: &mut PowerScratch,
    iterations: usize,
) -> f64 {
    let n = points.len();
    if scratch.v.len() != n || scratch.v.iter().all(|v| *v == DVec2::ZERO) {
        scratch.v.clear();
        // A fixed pseudo-random start (splitmix64), so results are reproducible.
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^= z >> 31;
            (z >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for _ in 0..n {
            scratch.v.push(DVec2::new(next(), next()));
        }
    }
    scratch.w.clear();
    scratch.w.resize(n, DVec2::ZERO);
    scratch.u.clear();
    scratch.u.resize(n, DVec2::ZERO);
    let (v, w, u) = (&mut scratch.v, &mut scratch.w, &mut scratch.u);
    let fixed = &points.fixed;
    let scale = |i: usize| 1.0 / (points.masses[i] as f64).sqrt();
    let normalise = |v: &mut [DVec2]| {
        let norm = v.iter().map(|x| x.length_squared()).sum::<f64>().sqrt();
        if norm > 0.0 {
            v.iter_mut().for_each(|x| *x /= norm);
        }
        norm
    };
    for i in 0..n {
        if fixed[i] {
            v[i] = DVec2::ZERO;
        }
    }
    if normalise(v) == 0.0 {
        return 0.0;
    }
    let mut lambda = 0.0;
    for _ in 0..iterations {
        // w = M^(-1/2) K M^(-1/2) v.
        for i in 0..n {
            u[i] = v[i] * scale(i);
        }
        stiffness_times(points, springs, tether, u, w);
        for (i, wi) in w.iter_mut().enumerate() {
            *wi *= scale(i);
        }
        lambda = v.iter().zip(w.iter()).map(|(a, b)| a.dot(*b)).sum::<f64>();
        std::mem::swap(v, w);
        if normalise(v) == 0.0 {
            return 0.0;
        }
    }
    lambda.max(0.0)
}

/// Substeps a step uses under `params.substeps` (`Auto` needs the stable step; `None` counts 1).
pub fn substeps_of(params: &SimParams, stable: Option<&StableStep>) -> u32 {
    match params.substeps {
        Substeps::Fixed(n) => n.max(1),
        Substeps::Auto => stable.map_or(1, |s| s.auto_substeps),
    }
}
