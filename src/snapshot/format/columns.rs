//! How the payload stores arrays: one value for all entries or one per entry, flags as bits, and
//! the checks that the stored values give back the same bits.

use bevy::math::{DVec2, Vec2};
use serde::{Deserialize, Serialize};

use super::super::{InvalidSnapshot, SnapshotError};
use crate::model::StateError;
use crate::model::lattice::reserve_exact;

/// One value per entry, or one value for all of them.
#[derive(Serialize, Deserialize)]
pub(super) enum Column<T> {
    Same(T),
    Each(Vec<T>),
}

/// Flags, eight to a byte: flag i is bit i % 8 of byte i / 8; the bits past the last flag are 0.
#[derive(Serialize, Deserialize)]
pub(super) struct Bits(Vec<u8>);

pub(super) fn invalid(e: InvalidSnapshot) -> SnapshotError {
    SnapshotError::Invalid(e)
}

pub(super) fn inconsistent(what: &'static str) -> SnapshotError {
    invalid(InvalidSnapshot::Inconsistent(what))
}

/// A wrong array length, as the state check names it.
pub(super) fn wrong_length(array: &'static str, len: usize, expected: usize) -> SnapshotError {
    invalid(InvalidSnapshot::State(StateError {
        array,
        len,
        expected,
    }))
}

/// `n` copies of `value`, allocated fallibly.
pub(super) fn filled<T: Clone>(
    value: T,
    n: usize,
    what: &'static str,
) -> Result<Vec<T>, SnapshotError> {
    collected(std::iter::repeat_n(value, n), n, what)
}

/// The first `n` items of `items` (all of them when there are fewer), in a vector allocated
/// fallibly: for arrays whose length comes from the file.
pub(super) fn collected<T>(
    items: impl Iterator<Item = T>,
    n: usize,
    what: &'static str,
) -> Result<Vec<T>, SnapshotError> {
    let mut v = Vec::new();
    reserve_exact(&mut v, n, what).map_err(|e| SnapshotError::OutOfMemory {
        what: e.what,
        bytes: e.bytes,
    })?;
    v.extend(items.take(n));
    Ok(v)
}

/// The bits of a value, to tell values apart exactly (−0 from +0, NaN payloads).
pub(super) trait Exact: Copy {
    fn bits(self) -> u64;
}

impl Exact for f32 {
    fn bits(self) -> u64 {
        self.to_bits().into()
    }
}

impl Exact for Vec2 {
    fn bits(self) -> u64 {
        (u64::from(self.x.to_bits()) << 32) | u64::from(self.y.to_bits())
    }
}

/// `true` when both slices hold the same bits.
pub(super) fn same_bits<T: Exact>(a: &[T], b: impl ExactSizeIterator<Item = T>) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.bits() == y.bits())
}

impl<T> Column<T> {
    /// `values` as a column, each turned into its wire form by `wire`.
    pub(super) fn of<S: Exact>(values: &[S], wire: impl Fn(S) -> T) -> Self {
        match values.split_first() {
            Some((&first, rest)) if rest.iter().all(|v| v.bits() == first.bits()) => {
                Self::Same(wire(first))
            }
            _ => Self::Each(values.iter().map(|&v| wire(v)).collect()),
        }
    }

    /// The `n` values of the column, each turned back by `value`; `array` names it in errors.
    pub(super) fn expand<S: Clone>(
        self,
        n: usize,
        array: &'static str,
        value: impl Fn(T) -> S,
    ) -> Result<Vec<S>, SnapshotError> {
        match self {
            Self::Same(v) => filled(value(v), n, array),
            Self::Each(v) if v.len() == n => Ok(v.into_iter().map(value).collect()),
            Self::Each(v) => Err(wrong_length(array, v.len(), n)),
        }
    }
}

impl Bits {
    pub(super) fn of(flags: &[bool]) -> Self {
        let mut bytes = vec![0u8; flags.len().div_ceil(8)];
        for (i, _) in flags.iter().enumerate().filter(|(_, f)| **f) {
            bytes[i / 8] |= 1 << (i % 8);
        }
        Self(bytes)
    }

    /// The `n` flags; `what` says what is wrong when the bitset does not hold exactly `n`.
    pub(super) fn flags(&self, n: usize, what: &'static str) -> Result<Vec<bool>, SnapshotError> {
        let past_end = match (self.0.last(), n % 8) {
            (Some(&last), used) if used != 0 => last >> used != 0,
            _ => false,
        };
        if self.0.len() != n.div_ceil(8) || past_end {
            return Err(inconsistent(what));
        }
        collected((0..n).map(|i| self.0[i / 8] >> (i % 8) & 1 == 1), n, what)
    }
}

/// CRC-32 of k then ε_T, each value's little-endian bytes.
pub(super) fn draws_checksum(stiffness: &[f32], breaking_strain: &[f32]) -> u32 {
    let mut crc = crc32fast::Hasher::new();
    for v in stiffness.iter().chain(breaking_strain) {
        crc.update(&v.to_le_bytes());
    }
    crc.finalize()
}

pub(super) fn vec2(v: [f32; 2]) -> Vec2 {
    Vec2::from_array(v)
}

pub(super) fn dvec2s(v: Vec<[f64; 2]>) -> Vec<DVec2> {
    v.into_iter().map(DVec2::from_array).collect()
}

pub(super) fn wire_dvec2s(v: &[DVec2]) -> Vec<[f64; 2]> {
    v.iter().map(|d| d.to_array()).collect()
}
