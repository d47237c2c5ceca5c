//! Why a surface stopped, and the cheap check that its state arrays still fit its lattice.
//!
//! Every pass indexes the state arrays by the lattice's point and spring numbers, so a state
//! whose arrays were replaced from outside by ones of another size would read out of bounds.
//! [`check_shapes`] compares the lengths (a dozen comparisons, no pass over the data) before a
//! surface is stepped or drawn; a mismatch stops the surface with a [`StopReason::BrokenState`]
//! naming the array, instead of a panic.

use std::fmt;

use super::lattice::Lattice;
use super::stability::Divergence;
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

/// Why a surface stopped stepping.
#[derive(Clone, Debug, PartialEq)]
pub enum StopReason {
    /// Its state diverged, or its next step was certainly unstable and was refused.
    Diverged(Divergence),
    /// Its state arrays no longer fit its lattice ([`check_shapes`]).
    BrokenState(StateError),
    /// Its state could not be allocated: the message (starting "out of memory") names what and
    /// how many bytes.
    OutOfMemory(String),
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
        }
    }
}

impl From<Divergence> for StopReason {
    fn from(d: Divergence) -> Self {
        Self::Diverged(d)
    }
}

impl From<StateError> for StopReason {
    fn from(e: StateError) -> Self {
        Self::BrokenState(e)
    }
}
