//! Why a lattice could not be built, and the allocation failures behind some of the reasons.

use std::fmt;

use super::MAX_JITTER;
use crate::model::periodic::MIN_PERIODIC_SIDE;

/// Why a lattice could not be built.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum LatticeError {
    /// The grid has a zero dimension.
    EmptyGrid {
        /// Requested number of columns.
        width: usize,
        /// Requested number of rows.
        height: usize,
    },
    /// The spacing is not a finite positive number.
    BadSpacing(f32),
    /// The lattice would not fit in memory or in 32-bit point indices.
    TooLarge {
        /// Requested number of columns.
        width: usize,
        /// Requested number of rows.
        height: usize,
        /// Bytes the simulation state would need (saturated at `u64::MAX`).
        bytes: u64,
        /// Why it was refused.
        reason: &'static str,
    },
    /// The simulation state of the lattice would need more memory than the limit allows
    /// ([`default_max_lattice_bytes`](crate::model::default_max_lattice_bytes) unless set with [`LatticeBuilder::max_bytes`](crate::model::LatticeBuilder::max_bytes) or
    /// [`Lattice::from_parts_with_limit`](crate::model::Lattice::from_parts_with_limit)). Refused before anything is allocated.
    OverMemoryLimit {
        /// Number of points.
        points: usize,
        /// Number of springs.
        springs: usize,
        /// Bytes a surface on the lattice would allocate ([`state_bytes`](crate::model::state_bytes), saturated at
        /// `u64::MAX`).
        bytes: u64,
        /// The limit it exceeds, in bytes.
        limit: u64,
    },
    /// The allocator could not provide memory for one of the lattice's arrays.
    OutOfMemory {
        /// Which array.
        what: &'static str,
        /// Bytes asked for.
        bytes: u64,
    },
    /// A [`FixedPoints::Mask`](crate::model::FixedPoints::Mask) or a custom `fixed` list does not have one flag per point.
    MaskLength {
        /// Number of flags given.
        got: usize,
        /// Number of points in the lattice.
        expected: usize,
    },
    /// A point position is NaN or infinite.
    NonFinitePoint {
        /// Index of the point.
        point: usize,
    },
    /// Two points share the same position.
    CoincidentPoints {
        /// First point.
        a: usize,
        /// Second point.
        b: usize,
    },
    /// A spring refers to a point that does not exist.
    IndexOutOfRange {
        /// Index of the spring.
        spring: usize,
        /// The bad point index.
        point: u32,
        /// Number of points.
        points: usize,
    },
    /// A spring connects a point to itself.
    SelfSpring {
        /// Index of the spring.
        spring: usize,
        /// The point it connects to itself.
        point: u32,
    },
    /// Two springs connect the same pair of points.
    DuplicateSpring {
        /// Index of the first spring.
        first: usize,
        /// Index of the repeated spring.
        second: usize,
    },
    /// A spring's two ends are at the same position, so it has no rest length.
    ZeroLengthSpring {
        /// Index of the spring.
        spring: usize,
    },
    /// A triangle refers to a point out of range or to a pair of points with no spring.
    BadTriangle {
        /// Index of the triangle.
        triangle: usize,
    },
    /// The jitter amplitude is not in 0 to [`MAX_JITTER`] spacings.
    BadJitter(f32),
    /// A shape ([`Polygon`](crate::model::Polygon), [`AlphaMask`](crate::model::AlphaMask),
    /// or a mask that keeps nothing) cannot make a lattice.
    BadShape {
        /// What is wrong with it.
        reason: String,
    },
    /// A periodic grid needs at least
    /// [`MIN_PERIODIC_SIDE`] points per side and an even
    /// number of rows (so the odd rows' half-spacing shift continues across the wrap).
    BadPeriodicGrid {
        /// Points per row asked for.
        width: usize,
        /// Rows asked for.
        height: usize,
    },
    /// A periodic grid has no rim to fix: [`FixedPoints::Rim`](crate::model::FixedPoints::Rim) was asked for one.
    PeriodicRim,
}

impl fmt::Display for LatticeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::EmptyGrid { width, height } => write!(
                f,
                "lattice of {width}×{height} points is empty: width and height must be at least 1"
            ),
            Self::BadSpacing(s) => {
                write!(f, "spacing = {s} is invalid: it must be finite and > 0")
            }
            Self::TooLarge {
                width,
                height,
                bytes,
                reason,
            } => write!(
                f,
                "lattice of {width}×{height} points is too large: it would need {bytes} bytes ({:.1} GiB); {reason}",
                gib(*bytes)
            ),
            Self::OverMemoryLimit {
                points,
                springs,
                bytes,
                limit,
            } => write!(
                f,
                "lattice of {points} points and {springs} springs is too large: its simulation state \
                 would need {bytes} bytes ({:.2} GiB), over the limit of {limit} bytes ({:.2} GiB); \
                 build a smaller lattice or raise the limit (LatticeBuilder::max_bytes, \
                 Lattice::from_parts_with_limit)",
                gib(*bytes),
                gib(*limit)
            ),
            Self::OutOfMemory { what, bytes } => write!(
                f,
                "out of memory: could not allocate {bytes} bytes ({:.2} GiB) for the lattice's {what}",
                gib(*bytes)
            ),
            Self::MaskLength { got, expected } => write!(
                f,
                "fixed-point mask has {got} flags but the lattice has {expected} points"
            ),
            Self::NonFinitePoint { point } => {
                write!(f, "point {point} has a non-finite position")
            }
            Self::CoincidentPoints { a, b } => {
                write!(f, "points {a} and {b} are at the same position")
            }
            Self::IndexOutOfRange {
                spring,
                point,
                points,
            } => write!(
                f,
                "spring {spring} refers to point {point}, but there are only {points} points"
            ),
            Self::SelfSpring { spring, point } => {
                write!(f, "spring {spring} connects point {point} to itself")
            }
            Self::DuplicateSpring { first, second } => write!(
                f,
                "springs {first} and {second} connect the same pair of points"
            ),
            Self::ZeroLengthSpring { spring } => write!(
                f,
                "spring {spring} has zero length: its two points are at the same position"
            ),
            Self::BadTriangle { triangle } => write!(
                f,
                "triangle {triangle} refers to a point out of range or to two points with no spring between them"
            ),
            Self::BadJitter(j) => write!(
                f,
                "jitter = {j} is invalid: it must be between 0 and {MAX_JITTER} spacings"
            ),
            Self::BadShape { reason } => write!(f, "the lattice's shape is invalid: {reason}"),
            Self::BadPeriodicGrid { width, height } => write!(
                f,
                "a periodic grid of {width}×{height} points cannot wrap: it needs at least \
                 {MIN_PERIODIC_SIDE} points per side and an even number of rows"
            ),
            Self::PeriodicRim => write!(
                f,
                "a periodic grid has no rim: fix no points (FixedPoints::None) or choose them \
                 with FixedPoints::Mask"
            ),
        }
    }
}

impl std::error::Error for LatticeError {}

/// `bytes` in GiB, for messages.
pub(crate) fn gib(bytes: u64) -> f64 {
    bytes as f64 / (1u64 << 30) as f64
}

/// An allocation that failed: which array, and how many bytes it asked for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct AllocFailure {
    pub what: &'static str,
    pub bytes: u64,
}

impl From<AllocFailure> for LatticeError {
    fn from(e: AllocFailure) -> Self {
        Self::OutOfMemory {
            what: e.what,
            bytes: e.bytes,
        }
    }
}
