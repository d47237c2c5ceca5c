//! Building the points and springs of a surface: the triangular grid and custom meshes.

use std::collections::HashSet;
use std::fmt;

use glam::Vec2;

/// Height of one lattice row relative to the spacing: √3/2, so every triangle is equilateral.
pub const ROW_HEIGHT_FACTOR: f32 = 0.866_025_4;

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
                *bytes as f64 / (1u64 << 30) as f64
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
        }
    }
}

impl std::error::Error for LatticeError {}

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
}

/// Bytes of simulation state per point and per spring, used to refuse lattices too large for
/// memory before anything is allocated.
const BYTES_PER_POINT: u64 = 4 * 8 + 4 + 1 + 8;
const BYTES_PER_SPRING: u64 = 2 * 4 + 6 * 4 + 1 + 2 * 4 + 4;
/// The most memory a lattice may ask for (64 GiB): a larger request is refused with an error.
pub const MAX_LATTICE_BYTES: u64 = 64 << 30;

impl Lattice {
    /// Starts a builder for a `width`×`height` triangular grid (columns × rows).
    pub fn grid(width: usize, height: usize) -> LatticeBuilder {
        LatticeBuilder {
            width,
            height,
            spacing: 1.0,
            fixed: FixedPoints::Rim,
        }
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
    pub fn from_parts(
        positions: Vec<Vec2>,
        fixed: Vec<bool>,
        springs: Vec<[u32; 2]>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Self, LatticeError> {
        let n = positions.len();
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
        let mut seen = HashSet::with_capacity(springs.len());
        let mut first_of = Vec::with_capacity(springs.len());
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
        let index: std::collections::HashMap<(u32, u32), u32> = first_of
            .iter()
            .enumerate()
            .map(|(i, &k)| (k, i as u32))
            .collect();
        let mut triangle_springs = Vec::with_capacity(triangles.len());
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
        let initial_lengths = springs
            .iter()
            .map(|&[a, b]| positions[a as usize].distance(positions[b as usize]))
            .collect();
        Ok(Self {
            positions,
            fixed,
            springs,
            initial_lengths,
            triangles,
            triangle_springs,
            grid: None,
        })
    }

    /// Initial point positions, in the surface's local XY plane.
    pub fn positions(&self) -> &[Vec2] {
        &self.positions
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
}

/// Rejects two points at the same position (sorting, so this is O(n log n)).
fn check_coincident(positions: &[Vec2]) -> Result<(), LatticeError> {
    let mut order: Vec<usize> = (0..positions.len()).collect();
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

/// Where each spring of a grid lattice sits in the spring arrays.
///
/// Springs are stored row by row. Row `r` holds, in order, `w − 1` horizontal springs
/// (`(c, r)`–`(c+1, r)`), then, unless it is the last row, `w` springs up to the next row
/// (`(c, r)`–`(c, r+1)`) and `w − 1` diagonals (`(c+1, r)`–`(c, r+1)` on even rows,
/// `(c, r)`–`(c+1, r+1)` on odd rows). Each run is contiguous, which lets the fast step stream
/// through them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridLayout {
    /// Points per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

impl GridLayout {
    /// Springs per full row: `3w − 2`.
    pub fn springs_per_row(&self) -> usize {
        3 * self.width - 2
    }

    /// Index of the first spring of row `r`.
    pub fn row_start(&self, r: usize) -> usize {
        r * self.springs_per_row()
    }

    /// Index of horizontal spring `(c, r)`–`(c+1, r)`.
    pub fn horizontal(&self, r: usize, c: usize) -> usize {
        self.row_start(r) + c
    }

    /// Index of the spring `(c, r)`–`(c, r+1)`.
    pub fn vertical(&self, r: usize, c: usize) -> usize {
        self.row_start(r) + self.width - 1 + c
    }

    /// Index of diagonal number `c` from row `r` to row `r + 1`.
    pub fn diagonal(&self, r: usize, c: usize) -> usize {
        self.row_start(r) + 2 * self.width - 1 + c
    }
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
}

impl LatticeBuilder {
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

    /// Bytes of simulation state a `width`×`height` lattice needs, or `None` on overflow.
    pub fn estimated_bytes(&self) -> Option<u64> {
        let points = (self.width as u64).checked_mul(self.height as u64)?;
        let springs = Lattice::grid_spring_count(self.width, self.height)? as u64;
        let triangles = 2
            * (self.width.saturating_sub(1) as u64)
                .checked_mul(self.height.saturating_sub(1) as u64)?;
        points
            .checked_mul(BYTES_PER_POINT)?
            .checked_add(springs.checked_mul(BYTES_PER_SPRING)?)?
            .checked_add(triangles.checked_mul(24)?)
    }

    /// Builds the lattice, or says why it cannot.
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
        if bytes > MAX_LATTICE_BYTES {
            return Err(too_large(bytes, "the limit is 64 GiB"));
        }
        let spring_count = Lattice::grid_spring_count(w, h).expect("checked by estimated_bytes");
        let fixed = match self.fixed {
            FixedPoints::Rim => (0..points)
                .map(|i| {
                    let (c, r) = (i % w, i / w);
                    c == 0 || r == 0 || c == w - 1 || r == h - 1
                })
                .collect(),
            FixedPoints::None => vec![false; points],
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
        let triangle_count = 2 * (w - 1) * (h - 1);
        positions
            .try_reserve_exact(points)
            .and_then(|_| springs.try_reserve_exact(spring_count))
            .and_then(|_| triangles.try_reserve_exact(triangle_count))
            .and_then(|_| triangle_springs.try_reserve_exact(triangle_count))
            .map_err(|_| too_large(bytes, "the allocation failed"))?;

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
        debug_assert_eq!(springs.len(), spring_count);
        let layout = GridLayout {
            width: w,
            height: h,
        };
        let horizontal = |c: usize, r: usize| layout.horizontal(r, c) as u32;
        let vertical = |c: usize, r: usize| layout.vertical(r, c) as u32;
        let diagonal = |c: usize, r: usize| layout.diagonal(r, c) as u32;
        for r in 0..h - 1 {
            for c in 0..w - 1 {
                let (a, b, cc, d) = (id(c, r), id(c + 1, r), id(c, r + 1), id(c + 1, r + 1));
                if r % 2 == 0 {
                    // Diagonal b–cc.
                    triangles.push([a, b, cc]);
                    triangle_springs.push([horizontal(c, r), diagonal(c, r), vertical(c, r)]);
                    triangles.push([b, d, cc]);
                    triangle_springs.push([
                        vertical(c + 1, r),
                        horizontal(c, r + 1),
                        diagonal(c, r),
                    ]);
                } else {
                    // Diagonal a–d.
                    triangles.push([a, b, d]);
                    triangle_springs.push([horizontal(c, r), vertical(c + 1, r), diagonal(c, r)]);
                    triangles.push([a, d, cc]);
                    triangle_springs.push([diagonal(c, r), horizontal(c, r + 1), vertical(c, r)]);
                }
            }
        }
        let mut initial_lengths = Vec::new();
        initial_lengths
            .try_reserve_exact(spring_count)
            .map_err(|_| too_large(bytes, "the allocation failed"))?;
        // Every rest length is exactly the spacing (the distances computed from the positions
        // can differ from it in the last bit).
        initial_lengths.resize(spring_count, self.spacing);
        Ok(Lattice {
            positions,
            fixed,
            springs,
            initial_lengths,
            triangles,
            triangle_springs,
            grid: Some((w, h)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
