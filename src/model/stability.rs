//! How large a step a surface can take, and whether its state is still healthy.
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
//! never below the true one. The explicit shrink of the seed scheme adds its own limit: it is
//! monotone only for `s·Δt ≤ 1` and unstable past 2.
//!
//! [`check_state`] is the cheap health check: non-finite positions, velocities or rest lengths,
//! a rest length that is no longer positive, and kinetic energy past a bound that the undamped
//! exact dynamics can never reach (see [`energy_bound`]).

use std::fmt;

use bevy::math::{DVec2, Vec2};

use super::params::{Scheme, SimParams, Substeps};
use super::state::{PointArrays, SpringArrays};

/// Steps are split so each substep is at most this fraction of the stable step.
pub const SAFETY: f32 = 0.9;
/// Power-iteration estimates are raised by this factor (the Rayleigh quotient approaches λ_max
/// from below) and never exceed the Gershgorin bound.
pub const POWER_MARGIN: f32 = 1.05;
/// Power iterations of a cold start (from a fixed pseudo-random vector).
pub const POWER_ITERATIONS: usize = 60;
/// The kinetic energy bound is this many times the most energy the exact dynamics can hold.
pub const ENERGY_FACTOR: f64 = 100.0;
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
    /// The estimate used: the power-iteration value times [`POWER_MARGIN`], capped at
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
    /// Largest Δt for which the seed scheme's explicit shrink is monotone, `1/s` (infinite when
    /// s = 0 or for the schemes with the exact shrink).
    pub dt_shrink: f32,
    /// Substeps `Substeps::Auto` uses: the fewest n with `Δt/n ≤ SAFETY·Δt_crit(μ^(1/n))`
    /// (and, for the seed scheme, `s·Δt/n ≤ 1`); 1 for the quasistatic scheme.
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
fn crit_for(lambda: f32, mu: f32) -> f32 {
    if lambda > 0.0 {
        ((2.0 * (1.0 + mu) / mu) / lambda).sqrt()
    } else {
        f32::INFINITY
    }
}

/// μ over one full step of Δt for a scheme.
pub fn step_damping(params: &SimParams) -> f32 {
    match params.scheme {
        Scheme::Seed => params.damping,
        Scheme::Exact { damping_per_second } => (-damping_per_second * params.dt).exp(),
        Scheme::Quasistatic { .. } => 1.0,
    }
}

/// Scratch vectors for the power iteration, kept between calls so a warm start costs no
/// allocation.
#[derive(Clone, Debug, Default)]
pub struct PowerScratch {
    /// The current estimate of the top eigenvector (empty before the first call).
    pub(crate) v: Vec<DVec2>,
    w: Vec<DVec2>,
    u: Vec<DVec2>,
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
pub fn stable_step_with(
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
        power_iteration(points, springs, scratch, iterations)
    } else {
        0.0
    };
    let lambda_max = ((lambda_power * POWER_MARGIN as f64).min(lambda_bound)) as f32;
    let damping = step_damping(params);
    let dt_crit = crit_for(lambda_max, damping);
    let shrink_limited = matches!(params.scheme, Scheme::Seed) && params.shrink_rate > 0.0;
    let dt_shrink = if shrink_limited {
        1.0 / params.shrink_rate
    } else {
        f32::INFINITY
    };
    let auto_substeps = match params.scheme {
        Scheme::Quasistatic { .. } => 1,
        Scheme::Seed => auto_count(params.dt, lambda_max, dt_shrink, |n| {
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

/// Tangent stiffness times `v` (free points only): for each live spring
/// `k[(e·Δv)e + max(0, 1 − L/ℓ)(Δv − (e·Δv)e)]`.
fn stiffness_times(points: &PointArrays, springs: &SpringArrays, v: &[DVec2], out: &mut [DVec2]) {
    out.fill(DVec2::ZERO);
    let (pos, fixed) = (&points.positions, &points.fixed);
    for i in 0..springs.len() {
        if !springs.alive[i] {
            continue;
        }
        let [a, b] = springs.ends[i];
        let (a, b) = (a as usize, b as usize);
        let d = (pos[b] - pos[a]).as_dvec2();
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
        }
    }
}

/// Power iteration on M^(−1/2) K M^(−1/2) (the same eigenvalues as K/m); returns the last
/// Rayleigh quotient.
fn power_iteration(
    points: &PointArrays,
    springs: &SpringArrays,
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
        stiffness_times(points, springs, u, w);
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

/// Why a surface's state is no longer healthy, or is about to turn unhealthy.
#[derive(Clone, Debug, PartialEq)]
pub enum DivergenceCause {
    /// The (sub)step fails the stability condition `(h·ω_max)² < 2(1 + μ)/μ`: refused before
    /// it was taken.
    UnstableStep {
        /// Substep over stable step, `h/Δt_crit`.
        ratio: f32,
    },
    /// The seed scheme's explicit shrink with `s·h ≥ 2`, which diverges: refused before it was
    /// taken.
    UnstableShrink {
        /// `s·h`.
        s_dt: f32,
    },
    /// A position, velocity or rest length is NaN or infinite.
    NonFinite {
        /// `"position"`, `"velocity"` or `"rest length"`.
        what: &'static str,
        /// Index of the point or spring.
        index: usize,
    },
    /// A live spring's rest length is no longer positive (the explicit shrink overshot).
    RestLength {
        /// Index of the spring.
        spring: usize,
        /// Its rest length.
        value: f32,
    },
    /// The kinetic energy passed [`energy_bound`].
    EnergyGrowth {
        /// Kinetic energy of the free points.
        energy: f64,
        /// The bound.
        bound: f64,
    },
}

impl fmt::Display for DivergenceCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnstableStep { .. } => write!(f, "the step is unstable"),
            Self::UnstableShrink { s_dt } => write!(
                f,
                "the explicit shrink with s·Δt = {} ≥ 2 diverges",
                num(*s_dt as f64)
            ),
            Self::NonFinite { what, index } => {
                let kind = if *what == "rest length" {
                    "spring"
                } else {
                    "point"
                };
                write!(f, "the {what} of {kind} {index} turned non-finite")
            }
            Self::RestLength { spring, value } => write!(
                f,
                "the rest length of spring {spring} fell to {}",
                num(*value as f64)
            ),
            Self::EnergyGrowth { energy, bound } => write!(
                f,
                "the kinetic energy grew to {}, past the bound {}",
                num(*energy),
                num(*bound)
            ),
        }
    }
}

/// A surface whose state blew up (or was about to), with what to change.
///
/// The message names the cause and, from the stable step of the last good state, the fix:
///
/// ```text
/// the kinetic energy grew to 3.1e9, past the bound 4.2e5: Δt 0.05 is 8.3× the stable step
/// 0.006 for k_max = 1e4, m = 1: use substeps auto or Δt ≤ 0.006
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// What went wrong.
    pub cause: DivergenceCause,
    /// The scheme that was running.
    pub scheme: Scheme,
    /// Δt of one step.
    pub dt: f32,
    /// Substeps the step was split into.
    pub substeps: u32,
    /// Shrink rate s.
    pub shrink_rate: f32,
    /// The stable step of the last good state.
    pub stable: StableStep,
}

impl Divergence {
    /// A divergence of `cause`, diagnosed against the stable step of the current state (which
    /// must be finite: call it on the last good state).
    pub fn diagnose(
        cause: DivergenceCause,
        points: &PointArrays,
        springs: &SpringArrays,
        params: &SimParams,
        substeps: u32,
    ) -> Self {
        Self {
            cause,
            scheme: params.scheme,
            dt: params.dt,
            substeps,
            shrink_rate: params.shrink_rate,
            stable: stable_step(points, springs, params),
        }
    }

    /// What to change, in words.
    pub fn advice(&self) -> String {
        let n = self.substeps.max(1);
        let h = self.dt / n as f32;
        let ratio = self.stable.ratio(self.dt, n);
        let split = if n > 1 {
            format!(" ({n} substeps of {})", num(h as f64))
        } else {
            String::new()
        };
        if ratio > 1.0 {
            let crit = self.stable.dt_crit;
            let largest = if n > 1 { crit * n as f32 } else { crit };
            format!(
                "Δt {}{split} is {:.1}× the stable step {} for k_max = {}, m = {}: use substeps auto or Δt ≤ {}",
                num(self.dt as f64),
                ratio,
                num(crit_for(
                    self.stable.lambda_max,
                    substep_damping(self.stable.damping, n)
                ) as f64),
                num(self.stable.k_max as f64),
                num(self.stable.mass as f64),
                num((largest * SAFETY) as f64),
            )
        } else if matches!(self.scheme, Scheme::Seed) && self.shrink_rate * h >= 1.0 {
            format!(
                "s·Δt = {} ≥ 1 makes the explicit shrink overshoot (it diverges past 2): use the exact scheme, substeps auto or Δt ≤ {}",
                num((self.shrink_rate * h) as f64),
                num(1.0 / self.shrink_rate as f64 * n as f64)
            )
        } else {
            format!(
                "Δt {}{split} is within the stable step {} (ratio {:.2}): the state was driven past its bounds; check positions or velocities set from outside, or lower Δt",
                num(self.dt as f64),
                num(self.stable.dt_crit as f64),
                ratio
            )
        }
    }
}

impl fmt::Display for Divergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.cause, self.advice())
    }
}

impl std::error::Error for Divergence {}

/// A number in at most three significant digits: `0.006`, `8.3`, `1e4`, `3.1e9`.
pub fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if (1e-3..1e4).contains(&a) {
        let digits = (2 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{x:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{x:.1e}");
        s.replace(".0e", "e")
    }
}

/// The most kinetic energy a healthy surface may have:
/// `ENERGY_FACTOR · Σ k·L0²·max(1, min(ε_T, 1/α))²` over every spring (α = αL0/L0 of each
/// spring).
///
/// From rest, the exact dynamics hold far less: a live spring's strain stays above −1 in
/// compression and below ε_T in tension, and in a surface driven only by its own drying below
/// about the strain of a fully shrunk spring held at its initial length, 1/α − 1, so it stores
/// at most about ½k·L0²·max(1, min(ε_T, 1/α))²; shrinking does at most k·L0²·max(1, ε_T)·(1 − α)
/// of work on it. Programs that displace points or set velocities from outside (far beyond
/// these strains, on many springs at once) can pass the bound.
pub fn energy_bound(springs: &SpringArrays) -> f64 {
    let sum: f64 = (0..springs.len())
        .map(|i| {
            let (k, l0) = (
                springs.stiffness[i] as f64,
                springs.initial_lengths[i] as f64,
            );
            let target = springs.target_lengths[i] as f64;
            let geometric = if target > 0.0 { l0 / target } else { 1.0 };
            let s = (springs.breaking_strain[i] as f64).min(geometric).max(1.0);
            k * (l0 * s).powi(2)
        })
        .sum();
    ENERGY_FACTOR * sum.max(f64::MIN_POSITIVE)
}

/// Checks the state against a known `bound` on the kinetic energy; see [`check_state`].
pub fn check_state_with_bound(
    points: &PointArrays,
    springs: &SpringArrays,
    bound: f64,
) -> Result<(), DivergenceCause> {
    // One branch-free pass over each array; the exact cause is looked for only when it fails.
    // Energies are summed in f32 over 16-point chunks (so the loop vectorizes) and in f64 over
    // the chunks: far closer than the bound's factor of 100 needs.
    let mut bad = false;
    let mut energy = 0.0f64;
    let n = points.len();
    let (p, v) = (&points.positions[..n], &points.velocities[..n]);
    let (masses, fixed) = (&points.masses[..n], &points.fixed[..n]);
    for start in (0..n).step_by(16) {
        let end = (start + 16).min(n);
        let mut chunk = 0.0f32;
        for i in start..end {
            // Every position counts (a fixed one set to NaN from outside would poison its
            // springs); a fixed point's velocity is never read.
            let free = !fixed[i];
            bad |= !p[i].is_finite() | (free & !v[i].is_finite());
            let e = 0.5 * masses[i] * v[i].length_squared();
            chunk += if free { e } else { 0.0 };
        }
        energy += chunk as f64;
    }
    if !bad && live_rest_lengths_fine(springs) && energy <= bound {
        return Ok(());
    }
    check_state_slowly(points, springs, bound)
}

/// Whether a rest length is finite and positive.
fn rest_length_fine(l: f32) -> bool {
    l.is_finite() & (l > 0.0)
}

/// Whether every live spring's rest length is finite and positive: one branch-free pass.
fn live_rest_lengths_fine(springs: &SpringArrays) -> bool {
    springs
        .rest_lengths
        .iter()
        .zip(&springs.alive)
        .fold(true, |ok, (&l, &alive)| ok & (!alive | rest_length_fine(l)))
}

/// [`check_state_with_bound`] for a state whose positions are known to be finite and whose
/// kinetic energy is already measured (the fast step does both as it goes; see
/// [`FastGrid::kinetic_energy`](super::fast::FastGrid::kinetic_energy)): only the rest lengths
/// are left to check, and when every spring shares `uniform_rest`, only that one value. Looks
/// at every point and spring, to name what failed, only when something did.
pub fn check_measured_state(
    points: &PointArrays,
    springs: &SpringArrays,
    bound: f64,
    energy: f64,
    uniform_rest: Option<f32>,
) -> Result<(), DivergenceCause> {
    let rest_fine = match uniform_rest {
        Some(l) => rest_length_fine(l),
        None => live_rest_lengths_fine(springs),
    };
    if rest_fine && energy <= bound {
        return Ok(());
    }
    check_state_slowly(points, springs, bound)
}

/// [`check_state_with_bound`] point by point and spring by spring, to name what failed.
fn check_state_slowly(
    points: &PointArrays,
    springs: &SpringArrays,
    bound: f64,
) -> Result<(), DivergenceCause> {
    let mut energy = 0.0f64;
    for i in 0..points.len() {
        let (p, v) = (points.positions[i], points.velocities[i]);
        if !p.is_finite() {
            return Err(DivergenceCause::NonFinite {
                what: "position",
                index: i,
            });
        }
        if points.fixed[i] {
            continue;
        }
        if !v.is_finite() {
            return Err(DivergenceCause::NonFinite {
                what: "velocity",
                index: i,
            });
        }
        energy += 0.5 * points.masses[i] as f64 * v.as_dvec2().length_squared();
    }
    for (i, &l) in springs.rest_lengths.iter().enumerate() {
        if !springs.alive[i] {
            continue;
        }
        if !l.is_finite() {
            return Err(DivergenceCause::NonFinite {
                what: "rest length",
                index: i,
            });
        }
        if l <= 0.0 {
            return Err(DivergenceCause::RestLength {
                spring: i,
                value: l,
            });
        }
    }
    if energy > bound {
        return Err(DivergenceCause::EnergyGrowth { energy, bound });
    }
    Ok(())
}

/// The cheap health check, for use after a step of any scheme: every point's position and every
/// free point's velocity finite, every live spring's rest length finite and positive, and the kinetic energy
/// within [`energy_bound`]. Costs one pass over points and two over springs, with no square
/// root and no allocation.
///
/// It only looks: after a plain seed step (`Surface::step` with the seed scheme, or the
/// plugin's three passes) that failed this check, positions **may already be non-finite**.
/// [`seed_step_checked`](crate::model::schemes::seed_step_checked) and
/// [`advance`](crate::model::schemes::advance) check the new state before handing it over and
/// restore the last good one, so no NaN ever reaches positions through them.
///
/// The returned [`Divergence`] is diagnosed against the current state; when positions are not
/// finite its stable-step figures come from the springs only (the Gershgorin bound).
pub fn check_state(
    points: &PointArrays,
    springs: &SpringArrays,
    params: &SimParams,
) -> Result<(), Divergence> {
    check_state_with_bound(points, springs, energy_bound(springs)).map_err(|cause| {
        let finite = points.positions.iter().all(|p| p.is_finite());
        let mut d = Divergence::diagnose(
            cause,
            &if finite {
                points.clone()
            } else {
                PointArrays {
                    positions: vec![Vec2::ZERO; points.len()],
                    ..points.clone()
                }
            },
            springs,
            params,
            substeps_of(params, None),
        );
        if !finite {
            // Positions unknown: only the bound is meaningful.
            d.stable.lambda_max = d.stable.lambda_bound;
            d.stable.dt_crit = crit_for(d.stable.lambda_max, d.stable.damping);
        }
        d
    })
}

/// The substeps a step of a dynamic scheme uses, or why it must be refused before it is taken:
/// [`DivergenceCause::UnstableStep`] when the (sub)step fails the stability condition even for
/// the power-iteration estimate of λ_max ([`StableStep::unstable`]), and, for the seed scheme,
/// [`DivergenceCause::UnstableShrink`] when `s·h ≥ 2`. The quasistatic scheme is never refused.
///
/// `stable` is the stable step of the current state ([`stable_step`]). Cheap: no pass over the
/// arrays.
pub fn check_step(params: &SimParams, stable: &StableStep) -> Result<u32, Divergence> {
    let n = substeps_of(params, Some(stable));
    if matches!(params.scheme, Scheme::Quasistatic { .. }) {
        return Ok(n);
    }
    let h = params.dt / n as f32;
    let cause = if let Some(ratio) = stable.unstable(params.dt, n) {
        DivergenceCause::UnstableStep { ratio }
    } else if matches!(params.scheme, Scheme::Seed) && params.shrink_rate * h >= 2.0 {
        DivergenceCause::UnstableShrink {
            s_dt: params.shrink_rate * h,
        }
    } else {
        return Ok(n);
    };
    Err(Divergence {
        cause,
        scheme: params.scheme,
        dt: params.dt,
        substeps: n,
        shrink_rate: params.shrink_rate,
        stable: *stable,
    })
}

/// [`check_step`] of the surface as it is now, as an error only: `Some` when its step is
/// certainly unstable. Skips the power iteration (tens of passes over the springs) when the
/// Gershgorin bound alone shows the step stable, as it does for every usual setting, so it is
/// cheap enough to run whenever a surface is spawned or its parameters change.
pub fn refuse_unstable_step(
    points: &PointArrays,
    springs: &SpringArrays,
    params: &SimParams,
) -> Option<Divergence> {
    let n = substeps_of(params, None);
    let bound_only = stable_step_with(points, springs, params, &mut PowerScratch::default(), 0);
    let h = params.dt / n as f32;
    let damping = substep_damping(bound_only.damping, n);
    let shrink_ok = !matches!(params.scheme, Scheme::Seed) || params.shrink_rate * h < 2.0;
    let certainly_stable = params.substeps != Substeps::Auto
        && h <= crit_for(bound_only.lambda_bound, damping)
        && shrink_ok;
    if certainly_stable {
        return None;
    }
    check_step(params, &stable_step(points, springs, params)).err()
}

/// Substeps a step uses under `params.substeps` (`Auto` needs the stable step; `None` counts 1).
pub fn substeps_of(params: &SimParams, stable: Option<&StableStep>) -> u32 {
    match params.substeps {
        Substeps::Fixed(n) => n.max(1),
        Substeps::Auto => stable.map_or(1, |s| s.auto_substeps),
    }
}
