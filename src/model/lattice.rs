//! Building the points and springs of a surface: the triangular grid and custom meshes.

use std::collections::HashSet;
use std::fmt;
use std::sync::Arc;

use bevy::math::{Rect, Vec2};

pub use super::grid_rows::GridLayout;
use super::grid_rows::GridRows;
use super::periodic::{self, CellSprings, MIN_PERIODIC_SIDE};

/// Height of one lattice row relative to the spacing: √3/2, so every triangle is equilateral.
pub const ROW_HEIGHT_FACTOR: f32 = 0.866_025_4;

/// The largest jitter [`LatticeBuilder::jitter`] accepts, in spacings: below half a spacing, no
/// two points can meet.
pub const MAX_JITTER: f32 = 0.45;

/// Which points of a grid lattice are held in place.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum FixedPoints {
    /// Every point on the outer rim of the grid (first and last row and column) is fixed.
    #[default]
    Rim,
    /// No point is fixed: the surface floats freely and contracts as it dries.
    None,
    /// The caller's own choice: one flag per point, in row-major order (`index = row * width + column`).
    Mask(Vec<bool>),
}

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
    /// ([`default_max_lattice_bytes`] unless set with [`LatticeBuilder::max_bytes`] or
    /// [`Lattice::from_parts_with_limit`]). Refused before anything is allocated.
    OverMemoryLimit {
        /// Number of points.
        points: usize,
        /// Number of springs.
        springs: usize,
        /// Bytes a surface on the lattice would allocate ([`state_bytes`], saturated at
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
    /// A [`FixedPoints::Mask`] or a custom `fixed` list does not have one flag per point.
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
    /// A shape ([`Polygon`](super::shapes::Polygon), [`AlphaMask`](super::shapes::AlphaMask),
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
    /// A periodic grid has no rim to fix: [`FixedPoints::Rim`] was asked for one.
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

/// Makes room for `n` elements in `v` (which must be empty or have room already), reporting an
/// allocator failure (or a size past `isize::MAX`) as an error instead of aborting.
pub(crate) fn reserve_exact<T>(
    v: &mut Vec<T>,
    n: usize,
    what: &'static str,
) -> Result<(), AllocFailure> {
    v.try_reserve_exact(n.saturating_sub(v.len()))
        .map_err(|_| AllocFailure {
            what,
            bytes: (n as u64).saturating_mul(size_of::<T>() as u64),
        })
}

/// Bytes `v` holds on the heap: its capacity, not its length (what was allocated).
pub(crate) fn heap_bytes<T>(v: &Vec<T>) -> u64 {
    (v.capacity() as u64).saturating_mul(size_of::<T>() as u64)
}

/// The geometry of a surface before simulation: point positions, which points are fixed, the
/// springs (pairs of point indices) and the triangles they form.
///
/// Rest lengths are the initial distances between a spring's two points. Coordinates are in the
/// surface's local XY plane.
#[derive(Clone, Debug, PartialEq)]
pub struct Lattice {
    positions: Vec<Vec2>,
    fixed: Vec<bool>,
    springs: Vec<[u32; 2]>,
    initial_lengths: Vec<f32>,
    triangles: Vec<[u32; 3]>,
    triangle_springs: Vec<[u32; 3]>,
    grid: Option<(usize, usize)>,
    /// The rows of a grid, or of a shape cut from one, as the fast kernel streams them; `None`
    /// for other lattices and for periodic ones.
    rows: Option<Arc<GridRows>>,
    /// A grid's spacing and jitter (amplitude in spacings, seed); `None` for other lattices.
    grid_spec: Option<(f32, f32, u64)>,
    /// A periodic grid's size and period; `None` for other lattices.
    torus: Option<((usize, usize), Vec2)>,
}

/// Bytes a surface allocates per point: the lattice's position and fixed flag (9), the
/// [`PointArrays`](crate::model::PointArrays) (position, velocity, force, mass, fixed flag: 29)
/// and the step's second position buffer (the fast kernel's next positions, or the plain
/// kernel's last good positions: 8).
const BYTES_PER_POINT: u64 = 9 + 29 + 8;
/// Bytes a surface allocates per spring: the lattice's ends and initial length (12) and the
/// [`SpringArrays`](crate::model::SpringArrays) (ends, five lengths and limits, alive flag: 29).
const BYTES_PER_SPRING: u64 = 12 + 29;
/// Bytes the lattice keeps per triangle: its corners and its springs.
const BYTES_PER_TRIANGLE: u64 = 24;
/// The fast kernel's workspace on a grid, per row (the per-row kinetic energies).
const GRID_BYTES_PER_ROW: u64 = 8;
/// The fast kernel's workspace on a grid, per column: its bands' scratch rows (about 49 bytes
/// per column per band) and boundaries, rounded up for up to 8 bands.
const GRID_BYTES_PER_COLUMN: u64 = 512;
/// The fast kernel's workspace on a grid, whatever its size: each band's scratch rows start
/// and end in whole cache lines with room past their ends (about 1.8 KiB a band), for up to 8
/// bands.
const GRID_BYTES_FIXED: u64 = 8 << 11;
/// The fast kernel's workspace on a grid, per spring: its copy of the rest lengths, to take a
/// step back where they differ from spring to spring (a jittered grid, a healed crack).
const GRID_BYTES_PER_SPRING: u64 = 4;
/// Fallback for [`default_max_lattice_bytes`] where the machine's memory cannot be read (4 GiB).
pub const FALLBACK_MAX_LATTICE_BYTES: u64 = 4 << 30;

/// Bytes of memory a surface on a lattice of `points` points, `springs` springs and `triangles`
/// triangles allocates for its simulation state: the lattice's arrays, the
/// [`PointArrays`](crate::model::PointArrays), the
/// [`SpringArrays`](crate::model::SpringArrays) and the step's workspace (for a grid of
/// `(width, height)`, the fast kernel's too). `None` on overflow.
///
/// Not counted: the other schemes' workspaces (allocated at their first step: about 90 bytes
/// per point for the exact scheme and automatic substeps, 300 for the quasistatic scheme), the
/// lists of springs broken in a step (4 bytes a break), and drawing (see the `render` module).
pub fn state_bytes(
    points: usize,
    springs: usize,
    triangles: usize,
    grid: Option<(usize, usize)>,
) -> Option<u64> {
    let grid_bytes = match grid {
        Some((w, h)) => (w as u64)
            .checked_mul(GRID_BYTES_PER_COLUMN)?
            .checked_add((h as u64).checked_mul(GRID_BYTES_PER_ROW)?)?
            .checked_add((springs as u64).checked_mul(GRID_BYTES_PER_SPRING)?)?
            .checked_add(GRID_BYTES_FIXED)?,
        None => 0,
    };
    (points as u64)
        .checked_mul(BYTES_PER_POINT)?
        .checked_add((springs as u64).checked_mul(BYTES_PER_SPRING)?)?
        .checked_add((triangles as u64).checked_mul(BYTES_PER_TRIANGLE)?)?
        .checked_add(grid_bytes)
}

/// The default limit on a lattice's simulation state ([`state_bytes`]): a quarter of the
/// machine's memory, or [`FALLBACK_MAX_LATTICE_BYTES`] (4 GiB) where that cannot be read.
///
/// On Linux the memory is `MemTotal` in `/proc/meminfo`, or the cgroup v2 limit in
/// `/sys/fs/cgroup/memory.max` where that is lower; elsewhere the fallback applies. Read once
/// and cached.
pub fn default_max_lattice_bytes() -> u64 {
    static LIMIT: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *LIMIT.get_or_init(|| {
        machine_memory_bytes()
            .map(|m| m / 4)
            .filter(|&m| m > 0)
            .unwrap_or(FALLBACK_MAX_LATTICE_BYTES)
    })
}

/// The machine's memory in bytes (see [`default_max_lattice_bytes`]), `None` where unknown.
fn machine_memory_bytes() -> Option<u64> {
    if !cfg!(target_os = "linux") {
        return None;
    }
    let total = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|text| parse_mem_total(&text));
    let cgroup = std::fs::read_to_string("/sys/fs/cgroup/memory.max")
        .ok()
        .and_then(|text| text.trim().parse::<u64>().ok());
    match (total, cgroup) {
        (Some(t), Some(c)) => Some(t.min(c)),
        (t, c) => t.or(c),
    }
}

/// `MemTotal` of a `/proc/meminfo` text, in bytes.
fn parse_mem_total(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemTotal:"))?;
    let mut words = line["MemTotal:".len()..].split_whitespace();
    let value: u64 = words.next()?.parse().ok()?;
    let unit = match words.next() {
        Some("kB") => 1024,
        None => 1,
        Some(_) => return None,
    };
    value.checked_mul(unit)
}

impl Lattice {
    /// Starts a builder for a `width`×`height` triangular grid (columns × rows).
    pub fn grid(width: usize, height: usize) -> LatticeBuilder {
        LatticeBuilder {
            width,
            height,
            spacing: 1.0,
            fixed: FixedPoints::Rim,
            max_bytes: None,
            jitter: 0.0,
            jitter_seed: 0,
            periodic: false,
        }
    }

    /// The size of a full grid that outside data names (the grid a cut grid was cut from, a
    /// periodic mesh's torus), checked against `max_bytes` as a grid of that size would be
    /// ([`LatticeBuilder::estimated_bytes`]) before anything of that size is allocated: a cut
    /// grid's rows table and the fast kernel's scratch rows scale with the full grid, not with
    /// the points kept. Point indices must fit in 32 bits.
    pub(crate) fn check_full_grid(
        size: [u64; 2],
        periodic: bool,
        max_bytes: u64,
    ) -> Result<(usize, usize), LatticeError> {
        let [w, h] = size.map(|v| usize::try_from(v).unwrap_or(usize::MAX));
        let builder = Lattice::grid(w, h);
        let builder = if periodic {
            builder.periodic()
        } else {
            builder
        };
        let bytes = builder.estimated_bytes().unwrap_or(u64::MAX);
        let too_large = |reason| LatticeError::TooLarge {
            width: w,
            height: h,
            bytes,
            reason,
        };
        let Some(points) = w.checked_mul(h) else {
            return Err(too_large("the point count overflows"));
        };
        if points > u32::MAX as usize {
            return Err(too_large("point indices must fit in 32 bits"));
        }
        if bytes > max_bytes {
            let springs = match periodic {
                true => points.saturating_mul(3),
                false => Lattice::grid_spring_count(w, h).unwrap_or(usize::MAX),
            };
            return Err(LatticeError::OverMemoryLimit {
                points,
                springs,
                bytes,
                limit: max_bytes,
            });
        }
        Ok((w, h))
    }

    /// Number of springs of a `width`×`height` grid: (W−1)·H + W·(H−1) + (W−1)·(H−1).
    ///
    /// Returns `None` on overflow.
    pub fn grid_spring_count(width: usize, height: usize) -> Option<usize> {
        let (w, h) = (width.checked_sub(1)?, height.checked_sub(1)?);
        w.checked_mul(height)?
            .checked_add(width.checked_mul(h)?)?
            .checked_add(w.checked_mul(h)?)
    }

    /// Builds a surface from the caller's own points and springs, validated: finite positions
    /// with no two at the same place, one `fixed` flag per point, spring indices in range, no
    /// spring from a point to itself, no duplicate springs, and no zero-length spring.
    ///
    /// `triangles` (point triples, used for drawing) may be empty; each given triangle's three
    /// edges must be springs.
    ///
    /// A lattice whose simulation state ([`state_bytes`]) would exceed
    /// [`default_max_lattice_bytes`] is refused with [`LatticeError::OverMemoryLimit`]; see
    /// [`Lattice::from_parts_with_limit`] to choose the limit.
    pub fn from_parts(
        positions: Vec<Vec2>,
        fixed: Vec<bool>,
        springs: Vec<[u32; 2]>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Self, LatticeError> {
        Self::from_parts_with_limit(
            positions,
            fixed,
            springs,
            triangles,
            default_max_lattice_bytes(),
        )
    }

    /// [`Lattice::from_parts`] with the caller's limit on the simulation state, in bytes
    /// ([`state_bytes`]): a lattice that would need more is refused with
    /// [`LatticeError::OverMemoryLimit`] before anything is allocated for it.
    pub fn from_parts_with_limit(
        positions: Vec<Vec2>,
        fixed: Vec<bool>,
        springs: Vec<[u32; 2]>,
        triangles: Vec<[u32; 3]>,
        max_bytes: u64,
    ) -> Result<Self, LatticeError> {
        let n = positions.len();
        let bytes = state_bytes(n, springs.len(), triangles.len(), None).unwrap_or(u64::MAX);
        if bytes > max_bytes {
            return Err(LatticeError::OverMemoryLimit {
                points: n,
                springs: springs.len(),
                bytes,
                limit: max_bytes,
            });
        }
        if springs.len() > u32::MAX as usize {
            return Err(LatticeError::TooLarge {
                width: n,
                height: 1,
                bytes,
                reason: "spring indices must fit in 32 bits",
            });
        }
        if fixed.len() != n {
            return Err(LatticeError::MaskLength {
                got: fixed.len(),
                expected: n,
            });
        }
        if let Some(point) = positions.iter().position(|p| !p.is_finite()) {
            return Err(LatticeError::NonFinitePoint { point });
        }
        check_coincident(&positions)?;
        let mut seen = HashSet::new();
        seen.try_reserve(springs.len()).map_err(|_| AllocFailure {
            what: "spring set",
            bytes: (springs.len() as u64).saturating_mul(16),
        })?;
        let mut first_of = Vec::new();
        reserve_exact(&mut first_of, springs.len(), "spring keys")?;
        for (spring, &[a, b]) in springs.iter().enumerate() {
            for point in [a, b] {
                if point as usize >= n {
                    return Err(LatticeError::IndexOutOfRange {
                        spring,
                        point,
                        points: n,
                    });
                }
            }
            if a == b {
                return Err(LatticeError::SelfSpring { spring, point: a });
            }
            let key = (a.min(b), a.max(b));
            if !seen.insert(key) {
                let first = first_of
                    .iter()
                    .position(|&k| k == key)
                    .expect("a seen key was recorded");
                return Err(LatticeError::DuplicateSpring {
                    first,
                    second: spring,
                });
            }
            first_of.push(key);
            if positions[a as usize] == positions[b as usize] {
                return Err(LatticeError::ZeroLengthSpring { spring });
            }
        }
        drop(seen);
        let mut index = std::collections::HashMap::<(u32, u32), u32>::new();
        index
            .try_reserve(first_of.len())
            .map_err(|_| AllocFailure {
                what: "spring index",
                bytes: (first_of.len() as u64).saturating_mul(16),
            })?;
        index.extend(first_of.iter().enumerate().map(|(i, &k)| (k, i as u32)));
        drop(first_of);
        let mut triangle_springs = Vec::new();
        reserve_exact(&mut triangle_springs, triangles.len(), "triangle springs")?;
        for (triangle, t) in triangles.iter().enumerate() {
            let mut edges = [0u32; 3];
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                edges[e] = *index
                    .get(&(a.min(b), a.max(b)))
                    .ok_or(LatticeError::BadTriangle { triangle })?;
            }
            triangle_springs.push(edges);
        }
        drop(index);
        let mut initial_lengths = Vec::new();
        reserve_exact(&mut initial_lengths, springs.len(), "initial lengths")?;
        initial_lengths.extend(
            springs
                .iter()
                .map(|&[a, b]| positions[a as usize].distance(positions[b as usize])),
        );
        Ok(Self {
            positions,
            fixed,
            springs,
            initial_lengths,
            triangles,
            triangle_springs,
            grid: None,
            rows: None,
            grid_spec: None,
            torus: None,
        })
    }

    /// A grid lattice's spacing, jitter amplitude (in spacings) and jitter seed, as built by
    /// [`Lattice::grid`]; `None` for other lattices.
    pub fn grid_spec(&self) -> Option<(f32, f32, u64)> {
        self.grid_spec
    }

    /// The period of a periodic grid ([`LatticeBuilder::periodic`]): the plane repeats every
    /// `period.x` along x and `period.y` along y, and springs join points across the wrap.
    /// `None` for other lattices.
    pub fn period(&self) -> Option<Vec2> {
        self.torus.map(|(_, p)| p)
    }

    /// A periodic grid's size and period, for the lattices made from it.
    pub(crate) fn torus(&self) -> Option<((usize, usize), Vec2)> {
        self.torus
    }

    /// The lattice with the periodic grid's `torus` (size and period): its rest lengths become
    /// the springs' minimum-image lengths. For a masked periodic grid, whose springs are those
    /// of the grid.
    /// A spring whose two ends are copies of one point across the period is refused.
    pub(crate) fn on_torus(mut self, torus: ((usize, usize), Vec2)) -> Result<Self, LatticeError> {
        self.torus = Some(torus);
        let period = Some(torus.1);
        for (spring, (l, &[a, b])) in self
            .initial_lengths
            .iter_mut()
            .zip(&self.springs)
            .enumerate()
        {
            let (pa, pb) = (self.positions[a as usize], self.positions[b as usize]);
            *l = periodic::separation(pa, pb, period).length();
            if *l <= 0.0 || l.is_nan() {
                return Err(LatticeError::ZeroLengthSpring { spring });
            }
        }
        Ok(self)
    }

    /// A periodic grid's points per row and rows; `None` for other lattices.
    pub fn periodic_size(&self) -> Option<(usize, usize)> {
        self.torus.map(|(size, _)| size)
    }

    /// The vector from point `a` to point `b` at positions `positions` (initial or current):
    /// `b − a`, or its minimum image on a periodic lattice.
    pub fn separation(&self, a: Vec2, b: Vec2) -> Vec2 {
        periodic::separation(a, b, self.period())
    }

    /// Initial point positions, in the surface's local XY plane.
    pub fn positions(&self) -> &[Vec2] {
        &self.positions
    }

    /// The rectangle the initial points span, in the surface's local XY plane (one pass over
    /// the points). A surface entity's points lie at these local coordinates under its
    /// `Transform`: a grid of `W`×`H` points at spacing `a` spans `x ∈ [0, (W − ½)·a]`,
    /// `y ∈ [0, (H − 1)·a·√3/2]`, its first point at the origin. Use it to place a surface or
    /// to size a collider under it. An empty lattice has an empty rectangle at the origin.
    pub fn bounds(&self) -> Rect {
        let mut points = self.positions.iter();
        let Some(&first) = points.next() else {
            return Rect::default();
        };
        let (min, max) = points.fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        Rect::from_corners(min, max)
    }

    /// One flag per point: `true` where the point is held in place.
    pub fn fixed(&self) -> &[bool] {
        &self.fixed
    }

    /// The springs, each a pair of point indices.
    pub fn springs(&self) -> &[[u32; 2]] {
        &self.springs
    }

    /// The triangles, each three point indices in counter-clockwise order.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// Initial rest length L0 of each spring: the spacing for a grid, the distance between the
    /// two points for a custom mesh.
    pub fn initial_lengths(&self) -> &[f32] {
        &self.initial_lengths
    }

    /// The grid's spring layout, when the lattice was built as a grid.
    pub fn grid_layout(&self) -> Option<GridLayout> {
        self.grid
            .map(|(width, height)| GridLayout { width, height })
    }

    /// The rows of a grid, or of a shape cut from one, as runs of consecutive columns (what the
    /// fast kernel streams); `None` for other lattices and for periodic grids.
    pub fn grid_rows(&self) -> Option<&Arc<GridRows>> {
        self.rows.as_ref()
    }

    /// The lattice with the initial lengths of the grid it was cut from (one per spring, the
    /// same springs), in place of the distances between its points.
    pub(crate) fn with_initial_lengths(mut self, lengths: Vec<f32>) -> Self {
        debug_assert_eq!(lengths.len(), self.springs.len());
        self.initial_lengths = lengths;
        self
    }

    /// The lattice, cut from the `layout` grid: `grid_points[i]` is the grid index of point
    /// `i`. Leaves the lattice as it is when its springs are not the grid's in its order.
    pub(crate) fn cut_from(mut self, layout: GridLayout, grid_points: &[u32]) -> Self {
        self.rows = GridRows::cut(layout, grid_points, &self.springs).map(Arc::new);
        self
    }

    /// For each triangle, the indices of its three springs.
    pub fn triangle_springs(&self) -> &[[u32; 3]] {
        &self.triangle_springs
    }

    /// `(width, height)` when the lattice was built as a grid.
    pub fn grid_size(&self) -> Option<(usize, usize)> {
        self.grid
    }

    /// Number of points.
    pub fn point_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of springs.
    pub fn spring_count(&self) -> usize {
        self.springs.len()
    }

    /// Bytes a surface on this lattice allocates for its simulation state ([`state_bytes`]).
    pub fn state_bytes(&self) -> u64 {
        state_bytes(
            self.point_count(),
            self.spring_count(),
            self.triangles.len(),
            self.rows
                .as_ref()
                .map(|rows| (rows.layout().width, rows.layout().height)),
        )
        .unwrap_or(u64::MAX)
    }
}

/// Rejects two points at the same position (sorting, so this is O(n log n)).
fn check_coincident(positions: &[Vec2]) -> Result<(), LatticeError> {
    let mut order = Vec::new();
    reserve_exact(&mut order, positions.len(), "point order")?;
    order.extend(0..positions.len());
    let key = |i: usize| {
        // +0.0 and -0.0 must compare equal, so normalise before taking the bits.
        let p = positions[i] + Vec2::ZERO;
        (p.x.to_bits(), p.y.to_bits())
    };
    order.sort_unstable_by_key(|&i| key(i));
    for w in order.windows(2) {
        if positions[w[0]] == positions[w[1]] {
            return Err(LatticeError::CoincidentPoints {
                a: w[0].min(w[1]),
                b: w[0].max(w[1]),
            });
        }
    }
    Ok(())
}

/// Builder for a triangular grid lattice; see [`Lattice::grid`].
///
/// Point `(column, row)` has index `row * width + column` and sits at
/// `((column + 0.5·(row mod 2))·spacing, row·spacing·√3/2)`: every other row is shifted right by
/// half the spacing. Each row's diagonal flips direction, so every triangle is equilateral and
/// every spring's rest length equals the spacing.
#[derive(Clone, Debug, PartialEq)]
pub struct LatticeBuilder {
    width: usize,
    height: usize,
    spacing: f32,
    fixed: FixedPoints,
    max_bytes: Option<u64>,
    jitter: f32,
    jitter_seed: u64,
    periodic: bool,
}

impl LatticeBuilder {
    /// Wraps the grid's rows and columns around (a torus): the last column is joined to the
    /// first and the last row to the first, so every point has six neighbours and a pattern
    /// tiles seamlessly with period `(W·a, H·a·√3/2)` ([`Lattice::period`]). Needs at least
    /// [`MIN_PERIODIC_SIDE`] points per side and an even number of rows. A torus has no rim,
    /// so this also fixes no point (choose some with [`FixedPoints::Mask`]); the layer is held
    /// by its own period, which does not shrink. The fast kernel does not run periodic grids:
    /// they take the plain passes.
    pub fn periodic(mut self) -> Self {
        self.periodic = true;
        self.fixed = FixedPoints::None;
        self
    }

    /// Moves every point by a seeded random offset, uniform in a disc of `amplitude` spacings
    /// (0 to [`MAX_JITTER`]), so that cracks are not held to the lattice's three directions.
    /// Rest lengths are the jittered distances; the grid's springs and rows stay as they are, so
    /// the fast kernel still runs it. The same seed gives the same points.
    pub fn jitter(mut self, amplitude: f32, seed: u64) -> Self {
        self.jitter = amplitude;
        self.jitter_seed = seed;
        self
    }

    /// The fixed points asked for.
    pub(crate) fn fixed_points(&self) -> &FixedPoints {
        &self.fixed
    }

    /// The rectangle the grid's unjittered points span: `[0, (W − ½)·a] × [0, (H − 1)·a·√3/2]`
    /// (a one-row or one-column grid has no half-row shift in its width).
    pub fn grid_rect(&self) -> Rect {
        let shift = if self.height > 1 { 0.5 } else { 0.0 };
        Rect::new(
            0.0,
            0.0,
            (self.width.saturating_sub(1) as f32 + shift) * self.spacing,
            self.height.saturating_sub(1) as f32 * self.spacing * ROW_HEIGHT_FACTOR,
        )
    }

    /// Sets the distance between neighbouring points (default 1).
    pub fn spacing(mut self, spacing: f32) -> Self {
        self.spacing = spacing;
        self
    }

    /// Chooses which points are fixed (default [`FixedPoints::Rim`]).
    pub fn fixed(mut self, fixed: FixedPoints) -> Self {
        self.fixed = fixed;
        self
    }

    /// Sets the most memory, in bytes, a surface on the lattice may allocate for its simulation
    /// state ([`state_bytes`]); a larger lattice is refused by [`LatticeBuilder::build`] with
    /// [`LatticeError::OverMemoryLimit`] before anything is allocated. Default:
    /// [`default_max_lattice_bytes`].
    pub fn max_bytes(mut self, max_bytes: u64) -> Self {
        self.max_bytes = Some(max_bytes);
        self
    }

    /// The limit [`LatticeBuilder::build`] applies: the one set with
    /// [`LatticeBuilder::max_bytes`], else [`default_max_lattice_bytes`].
    pub fn limit(&self) -> u64 {
        self.max_bytes.unwrap_or_else(default_max_lattice_bytes)
    }

    /// Bytes of simulation state a surface on the `width`×`height` lattice allocates
    /// ([`state_bytes`]), or `None` on overflow.
    pub fn estimated_bytes(&self) -> Option<u64> {
        let (points, springs, triangles) = self.counts()?;
        let grid = (!self.periodic).then_some((self.width, self.height));
        state_bytes(points, springs, triangles, grid)
    }

    /// Points, springs and triangles of the grid asked for, or `None` on overflow.
    fn counts(&self) -> Option<(usize, usize, usize)> {
        let (w, h) = (self.width, self.height);
        let points = w.checked_mul(h)?;
        if self.periodic {
            return Some((points, points.checked_mul(3)?, points.checked_mul(2)?));
        }
        let springs = Lattice::grid_spring_count(w, h)?;
        let triangles = w
            .saturating_sub(1)
            .checked_mul(h.saturating_sub(1))?
            .checked_mul(2)?;
        Some((points, springs, triangles))
    }

    /// Builds the lattice, or says why it cannot (among others, a lattice over the memory
    /// limit, see [`LatticeBuilder::max_bytes`]).
    pub fn build(self) -> Result<Lattice, LatticeError> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 {
            return Err(LatticeError::EmptyGrid {
                width: w,
                height: h,
            });
        }
        if !(self.spacing.is_finite() && self.spacing > 0.0) {
            return Err(LatticeError::BadSpacing(self.spacing));
        }
        if !(0.0..=MAX_JITTER).contains(&self.jitter) {
            return Err(LatticeError::BadJitter(self.jitter));
        }
        if self.periodic && !periodic::periodic_size_ok(w, h) {
            return Err(LatticeError::BadPeriodicGrid {
                width: w,
                height: h,
            });
        }
        if self.periodic && self.fixed == FixedPoints::Rim {
            return Err(LatticeError::PeriodicRim);
        }
        let too_large = |bytes: u64, reason| LatticeError::TooLarge {
            width: w,
            height: h,
            bytes,
            reason,
        };
        let bytes = self.estimated_bytes().unwrap_or(u64::MAX);
        let points = w
            .checked_mul(h)
            .ok_or(too_large(bytes, "the point count overflows"))?;
        if points > u32::MAX as usize {
            return Err(too_large(bytes, "point indices must fit in 32 bits"));
        }
        let (_, spring_count, triangle_count) = self
            .counts()
            .ok_or(too_large(bytes, "the spring count overflows"))?;
        let limit = self.limit();
        if bytes > limit {
            return Err(LatticeError::OverMemoryLimit {
                points,
                springs: spring_count,
                bytes,
                limit,
            });
        }
        if spring_count > u32::MAX as usize {
            return Err(too_large(bytes, "spring indices must fit in 32 bits"));
        }
        let fixed = match self.fixed {
            FixedPoints::Rim => {
                let mut fixed = Vec::new();
                reserve_exact(&mut fixed, points, "fixed flags")?;
                fixed.extend((0..points).map(|i| {
                    let (c, r) = (i % w, i / w);
                    c == 0 || r == 0 || c == w - 1 || r == h - 1
                }));
                fixed
            }
            FixedPoints::None => {
                let mut fixed = Vec::new();
                reserve_exact(&mut fixed, points, "fixed flags")?;
                fixed.resize(points, false);
                fixed
            }
            FixedPoints::Mask(mask) => {
                if mask.len() != points {
                    return Err(LatticeError::MaskLength {
                        got: mask.len(),
                        expected: points,
                    });
                }
                mask
            }
        };
        let mut positions = Vec::new();
        let mut springs = Vec::new();
        let mut triangles = Vec::new();
        let mut triangle_springs = Vec::new();
        reserve_exact(&mut positions, points, "positions")?;
        reserve_exact(&mut springs, spring_count, "springs")?;
        reserve_exact(&mut triangles, triangle_count, "triangles")?;
        reserve_exact(&mut triangle_springs, triangle_count, "triangle springs")?;

        let row_height = self.spacing * ROW_HEIGHT_FACTOR;
        for r in 0..h {
            let shift = if r % 2 == 1 { 0.5 } else { 0.0 };
            for c in 0..w {
                positions.push(Vec2::new(
                    (c as f32 + shift) * self.spacing,
                    r as f32 * row_height,
                ));
            }
        }
        if self.periodic {
            periodic::periodic_grid(w, h, &mut springs, &mut triangles, &mut triangle_springs);
        } else {
            open_grid(w, h, &mut springs, &mut triangles, &mut triangle_springs);
        }
        debug_assert_eq!(springs.len(), spring_count);
        let period = self
            .periodic
            .then(|| Vec2::new(w as f32 * self.spacing, h as f32 * row_height));
        let mut initial_lengths = Vec::new();
        reserve_exact(&mut initial_lengths, spring_count, "initial lengths")?;
        if self.jitter > 0.0 {
            jitter_points(&mut positions, self.jitter * self.spacing, self.jitter_seed);
            initial_lengths.extend(springs.iter().map(|&[a, b]| {
                periodic::separation(positions[a as usize], positions[b as usize], period).length()
            }));
        } else {
            // Every rest length is exactly the spacing (the distances computed from the
            // positions can differ from it in the last bit).
            initial_lengths.resize(spring_count, self.spacing);
        }
        Ok(Lattice {
            positions,
            fixed,
            springs,
            initial_lengths,
            triangles,
            triangle_springs,
            grid: (!self.periodic).then_some((w, h)),
            rows: (!self.periodic).then(|| {
                Arc::new(GridRows::full(GridLayout {
                    width: w,
                    height: h,
                }))
            }),
            grid_spec: Some((self.spacing, self.jitter, self.jitter_seed)),
            torus: period.map(|p| ((w, h), p)),
        })
    }
}

/// The springs and triangles of an open `w`×`h` grid, in the order [`GridLayout`] describes,
/// pushed onto the given vectors.
fn open_grid(
    w: usize,
    h: usize,
    springs: &mut Vec<[u32; 2]>,
    triangles: &mut Vec<[u32; 3]>,
    triangle_springs: &mut Vec<[u32; 3]>,
) {
    let id = |c: usize, r: usize| (r * w + c) as u32;
    // Springs row by row, each row in three contiguous runs (see [`GridLayout`]): the row's
    // w−1 horizontal springs, its w springs up to the next row, and its w−1 diagonals.
    for r in 0..h {
        for c in 0..w - 1 {
            springs.push([id(c, r), id(c + 1, r)]);
        }
        if r + 1 == h {
            break;
        }
        for c in 0..w {
            springs.push([id(c, r), id(c, r + 1)]);
        }
        for c in 0..w - 1 {
            // Even rows are not shifted and the row above is: the diagonal runs from
            // (c+1, r) up-left to (c, r+1). Odd rows mirror that: (c, r) to (c+1, r+1).
            springs.push(if r % 2 == 0 {
                [id(c + 1, r), id(c, r + 1)]
            } else {
                [id(c, r), id(c + 1, r + 1)]
            });
        }
    }
    let layout = GridLayout {
        width: w,
        height: h,
    };
    for r in 0..h - 1 {
        for c in 0..w - 1 {
            let corners = [id(c, r), id(c + 1, r), id(c, r + 1), id(c + 1, r + 1)];
            let cell = CellSprings {
                bottom: layout.horizontal(r, c) as u32,
                top: layout.horizontal(r + 1, c) as u32,
                left: layout.vertical(r, c) as u32,
                right: layout.vertical(r, c + 1) as u32,
                diagonal: layout.diagonal(r, c) as u32,
            };
            periodic::push_cell_triangles(r, corners, cell, triangles, triangle_springs);
        }
    }
}

/// Moves each point by an offset uniform in a disc of `radius`, from a `Pcg64Mcg` seeded with
/// `seed` (two draws per point, in point order).
fn jitter_points(positions: &mut [Vec2], radius: f32, seed: u64) {
    use rand::{RngExt, SeedableRng};
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    for p in positions {
        let r = radius * rng.random::<f32>().sqrt();
        let angle = std::f32::consts::TAU * rng.random::<f32>();
        *p += r * Vec2::from_angle(angle);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_allocation_the_allocator_refuses_is_an_error_not_an_abort() {
        // 4 PiB: past any machine's address space, so the allocator itself says no.
        let mut v: Vec<f32> = Vec::new();
        let err = reserve_exact(&mut v, 1 << 50, "stiffnesses").unwrap_err();
        assert_eq!(
            err,
            AllocFailure {
                what: "stiffnesses",
                bytes: 4 << 50
            }
        );
        assert!(v.capacity() == 0);
        // Past isize::MAX bytes: refused before the allocator is asked.
        let mut v: Vec<Vec2> = Vec::new();
        let err = reserve_exact(&mut v, usize::MAX, "positions").unwrap_err();
        assert_eq!(err.bytes, u64::MAX);
        let text = LatticeError::from(err).to_string();
        assert!(
            text.contains("positions") && text.contains("bytes"),
            "{text}"
        );
        // Room already there: nothing to do.
        let mut v = vec![1u8; 8];
        reserve_exact(&mut v, 4, "flags").unwrap();
        assert_eq!(v.len(), 8);
    }

    #[test]
    fn mem_total_is_read_in_kib() {
        let meminfo = "MemTotal:       24683540 kB\nMemFree:        22014924 kB\n";
        assert_eq!(parse_mem_total(meminfo), Some(24_683_540 * 1024));
        assert_eq!(parse_mem_total("MemFree: 3 kB\n"), None);
        assert_eq!(parse_mem_total("MemTotal: lots kB\n"), None);
    }

    #[test]
    fn triangle_springs_join_the_triangle_points() {
        for (w, h) in [(2, 2), (3, 4), (5, 5)] {
            let lat = Lattice::grid(w, h).build().unwrap();
            assert_eq!(lat.triangles().len(), 2 * (w - 1) * (h - 1));
            for (t, s) in lat.triangles().iter().zip(lat.triangle_springs()) {
                for e in 0..3 {
                    let [a, b] = lat.springs()[s[e] as usize];
                    let (p, q) = (t[e], t[(e + 1) % 3]);
                    assert!((a, b) == (p, q) || (a, b) == (q, p), "{t:?} {s:?}");
                }
                // Counter-clockwise.
                let [p, q, r] = t.map(|i| lat.positions()[i as usize]);
                assert!((q - p).perp_dot(r - p) > 0.0);
            }
        }
    }
}
