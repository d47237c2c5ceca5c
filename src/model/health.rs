//! Whether a surface's state is still healthy, and why a surface stopped.
//!
//! [`check_state`] is the health check of a step: non-finite positions, velocities or rest
//! lengths, a rest length that is no longer positive, and kinetic energy past a bound that the
//! undamped exact dynamics can never reach (see [`energy_bound`]).
//!
//! Every pass indexes the state arrays by the lattice's point and spring numbers, so a state
//! whose arrays were replaced from outside by ones of another size would read out of bounds.
//! [`check_shapes`] compares the lengths (a dozen comparisons, no pass over the data) before a
//! surface is stepped or drawn; a mismatch stops the surface with a [`StopReason::BrokenState`]
//! naming the array, instead of a panic.

use std::fmt;

use bevy::math::Vec2;
use bevy::reflect::Reflect;

use super::divergence::{Divergence, DivergenceCause};
use super::lattice::Lattice;
use super::params::{ParamError, SimParams};
use super::stability::{ENERGY_FACTOR, crit_for, substeps_of};
use super::state::{PointArrays, SpringArrays};

/// A state array whose length does not match the surface's lattice.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct StateError {
    /// The array, as a field path: `"points.positions"`, `"springs.alive"`, ….
    pub array: &'static str,
    /// Its length.
    pub len: usize,
    /// The length the lattice needs.
    pub expected: usize,
}

impl fmt::Display for StateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.len == self.expected {
            return write!(
                f,
                "the state array {} does not match the lattice (it was written from outside): \
                 reset the surface to rebuild its state",
                self.array
            );
        }
        write!(
            f,
            "the state array {} has {} entries where the lattice needs {} (it was replaced from \
             outside): reset the surface to rebuild its state",
            self.array, self.len, self.expected
        )
    }
}

impl std::error::Error for StateError {}

/// Checks that every point and spring array has the lattice's length and that the broken count
/// is possible. O(1): lengths only.
pub fn check_shapes(
    lattice: &Lattice,
    points: &PointArrays,
    springs: &SpringArrays,
) -> Result<(), StateError> {
    let (n, s) = (lattice.point_count(), lattice.spring_count());
    let lengths = [
        ("points.positions", points.positions.len(), n),
        ("points.velocities", points.velocities.len(), n),
        ("points.forces", points.forces.len(), n),
        ("points.masses", points.masses.len(), n),
        ("points.fixed", points.fixed.len(), n),
        ("springs.ends", springs.ends.len(), s),
        ("springs.rest_lengths", springs.rest_lengths.len(), s),
        ("springs.initial_lengths", springs.initial_lengths.len(), s),
        ("springs.target_lengths", springs.target_lengths.len(), s),
        ("springs.stiffness", springs.stiffness.len(), s),
        ("springs.breaking_strain", springs.breaking_strain.len(), s),
        ("springs.alive", springs.alive.len(), s),
    ];
    for (array, len, expected) in lengths {
        if len != expected {
            return Err(StateError {
                array,
                len,
                expected,
            });
        }
    }
    if springs.broken > s {
        return Err(StateError {
            array: "springs.broken",
            len: springs.broken,
            expected: s,
        });
    }
    Ok(())
}

/// Checks that the springs' ends are the lattice's own (O(springs)): for arrays written from
/// outside, whose lengths [`check_shapes`] has checked, since every pass indexes points by them.
pub fn check_ends(lattice: &Lattice, springs: &SpringArrays) -> Result<(), StateError> {
    if springs.ends != lattice.springs() {
        return Err(StateError {
            array: "springs.ends",
            len: springs.ends.len(),
            expected: lattice.spring_count(),
        });
    }
    Ok(())
}

/// Why a surface stopped stepping.
///
/// Reflected as one opaque value (its `Debug` text), for inspectors. More reasons may be added
/// in later versions: match with a wildcard arm.
#[derive(Clone, Debug, PartialEq, Reflect)]
#[reflect(opaque, Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum StopReason {
    /// Its state diverged, or its next step was certainly unstable and was refused.
    Diverged(Divergence),
    /// Its state arrays no longer fit its lattice ([`check_shapes`]).
    BrokenState(StateError),
    /// Its state could not be allocated: the message (starting "out of memory") names what and
    /// how many bytes.
    OutOfMemory(String),
    /// It was given invalid parameters with no valid ones to keep (a surface inserted through
    /// reflection: the remote protocol, a scene); valid parameters start it.
    InvalidParams(ParamError),
}

impl StopReason {
    /// The divergence, when that is why the surface stopped.
    pub fn divergence(&self) -> Option<&Divergence> {
        match self {
            Self::Diverged(d) => Some(d),
            _ => None,
        }
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Diverged(d) => d.fmt(f),
            Self::BrokenState(e) => e.fmt(f),
            Self::OutOfMemory(what) => what.fmt(f),
            Self::InvalidParams(e) => write!(f, "{e}; give it valid parameters"),
        }
    }
}

impl From<Divergence> for StopReason {
    fn from(d: Divergence) -> Self {
        Self::Diverged(d)
    }
}

impl From<ParamError> for StopReason {
    fn from(e: ParamError) -> Self {
        Self::InvalidParams(e)
    }
}

impl From<StateError> for StopReason {
    fn from(e: StateError) -> Self {
        Self::BrokenState(e)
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
pub(crate) fn check_state_with_bound(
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
pub(crate) fn check_measured_state(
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
/// It only looks: after a plain original step (`Surface::step` with the original scheme, or the
/// plugin's three passes) that failed this check, positions **may already be non-finite**.
/// `original_step_checked` and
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
