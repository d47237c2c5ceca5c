//! [`BakeError`]: why a bake was refused, naming the setting or input at fault.

use std::fmt;

use bevy::math::{Rect, Vec2};

/// Why [`bake`](super::bake) refused its input or settings. Nothing is allocated for the maps
/// before the input and settings have been checked. New reasons may be added.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum BakeError {
    /// The maps' width or height is 0 or over [`MAX_BAKE_SIZE`](super::MAX_BAKE_SIZE).
    Size {
        /// Requested width in pixels.
        width: u32,
        /// Requested height in pixels.
        height: u32,
    },
    /// Supersampling outside 1..=4 samples per pixel side.
    Supersampling(u32),
    /// A numeric setting is not finite or outside its range.
    BadSetting {
        /// The setting's field name in [`BakeSettings`](super::BakeSettings).
        name: &'static str,
        /// The value given.
        value: f32,
        /// The range it must be in, in words.
        allowed: &'static str,
    },
    /// [`BakeInput::material`](super::BakeInput::material) is not finite or is negative.
    BadMaterial(f32),
    /// The region to bake is not finite or has no area, or its size, its pixels' or its
    /// coverage samples' size (or their inverses) is not a positive finite `f32`.
    BadRegion(Rect),
    /// The period of a tileable bake is not finite and positive on both axes.
    BadPeriod(Vec2),
    /// An input array does not have one entry per point or spring of the lattice.
    Length {
        /// Which array.
        what: &'static str,
        /// Entries given.
        got: usize,
        /// Entries expected.
        expected: usize,
    },
    /// A point position is NaN or infinite.
    NonFinitePosition {
        /// Index of the point.
        point: usize,
    },
    /// A break time is NaN or negative (alive springs hold `f32::INFINITY`).
    BadBreakTime {
        /// Index of the spring.
        spring: usize,
        /// The value given.
        time: f32,
    },
    /// A tileable bake's region spans more periods than
    /// [`BakeSettings::max_copies`](super::BakeSettings::max_copies) allows: each triangle
    /// would be drawn `copies` times.
    TooManyCopies {
        /// Copies of one triangle the region needs (saturated at `u64::MAX`).
        copies: u64,
        /// The setting's value.
        max_copies: u32,
    },
    /// The bake would allocate more than its memory limit
    /// ([`BakeSettings::max_bytes`](super::BakeSettings::max_bytes), by default the crate's
    /// limit, [`default_max_lattice_bytes`](crate::model::default_max_lattice_bytes)).
    /// Refused before anything is allocated.
    OverMemoryLimit {
        /// The maps' width in pixels.
        width: u32,
        /// The maps' height in pixels.
        height: u32,
        /// Triangles of the lattice.
        triangles: usize,
        /// Bytes the bake would allocate at most ([`BakeSettings::bytes_needed`](super::BakeSettings::bytes_needed)).
        bytes: u64,
        /// The limit, in bytes.
        limit: u64,
    },
    /// A [`CrackMaps`](super::CrackMaps) whose maps do not have `width × height` entries each
    /// (its fields are public, so it can be edited after the bake).
    MapLength {
        /// Which map.
        what: &'static str,
        /// Entries it has.
        got: usize,
        /// Entries `width × height` asks for.
        expected: u64,
    },
    /// The allocator could not provide memory for one of the maps.
    OutOfMemory {
        /// Which buffer.
        what: &'static str,
        /// Bytes asked for.
        bytes: u64,
    },
}

impl fmt::Display for BakeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Size { width, height } => write!(
                f,
                "map size {width}×{height} is invalid: width and height must be in 1..={}",
                super::MAX_BAKE_SIZE
            ),
            Self::Supersampling(n) => write!(
                f,
                "supersampling = {n} is invalid: it must be 1, 2, 3 or 4 samples per pixel side"
            ),
            Self::BadSetting {
                name,
                value,
                allowed,
            } => write!(f, "{name} = {value} is invalid: it must be {allowed}"),
            Self::BadMaterial(m) => write!(
                f,
                "the mud's length per unit of initial length is {m}: it must be finite and at \
                 least 0"
            ),
            Self::BadRegion(r) => write!(
                f,
                "bake region from {} to {} is invalid: it must be finite with a positive width and height, and pixels whose size f32 can hold",
                r.min, r.max
            ),
            Self::BadPeriod(p) => write!(
                f,
                "period {p} is invalid: both components must be finite and > 0"
            ),
            Self::Length {
                what,
                got,
                expected,
            } => write!(
                f,
                "{what} has {got} entries but the lattice needs {expected}"
            ),
            Self::NonFinitePosition { point } => {
                write!(f, "point {point} has a non-finite position")
            }
            Self::BadBreakTime { spring, time } => write!(
                f,
                "break time {time} of spring {spring} is invalid: it must be ≥ 0 (or infinite for a spring that never broke)"
            ),
            Self::TooManyCopies { copies, max_copies } => write!(
                f,
                "the bake region spans too many periods: each triangle would be drawn {copies} \
                 times, over max_copies = {max_copies}; bake a smaller region or raise max_copies"
            ),
            Self::OverMemoryLimit {
                width,
                height,
                triangles,
                bytes,
                limit,
            } => write!(
                f,
                "a bake of {width}×{height} pixels from {triangles} triangles needs up to {bytes} \
                 bytes, over the memory limit of {limit} bytes; lower width or height, or raise \
                 max_bytes"
            ),
            Self::MapLength {
                what,
                got,
                expected,
            } => write!(
                f,
                "the crack maps' {what} has {got} entries but width × height is {expected}"
            ),
            Self::OutOfMemory { what, bytes } => write!(
                f,
                "out of memory: could not allocate {bytes} bytes for the bake's {what}"
            ),
        }
    }
}

impl std::error::Error for BakeError {}

/// An empty buffer with room for `n` values, or [`BakeError::OutOfMemory`] naming `what`.
pub(crate) fn with_room<T>(n: usize, what: &'static str) -> Result<Vec<T>, BakeError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| BakeError::OutOfMemory {
        what,
        bytes: (n as u64).saturating_mul(size_of::<T>() as u64),
    })?;
    Ok(v)
}

/// A buffer of `n` copies of `value`, or [`BakeError::OutOfMemory`] naming `what`.
pub(crate) fn filled<T: Clone>(
    n: usize,
    value: T,
    what: &'static str,
) -> Result<Vec<T>, BakeError> {
    let mut v = with_room(n, what)?;
    v.resize(n, value);
    Ok(v)
}
