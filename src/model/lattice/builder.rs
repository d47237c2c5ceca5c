//! [`LatticeBuilder`]: the triangular grid (open or periodic, jittered, with fixed points).

use std::sync::Arc;

use bevy::math::{Rect, Vec2};

use crate::model::grid_rows::{GridLayout, GridRows};
use crate::model::periodic::{self, CellSprings};

use super::error::LatticeError;
use super::memory::{default_max_lattice_bytes, reserve_exact, state_bytes};
use super::{Lattice, MAX_JITTER, ROW_HEIGHT_FACTOR};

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

/// Builder for a triangular grid lattice; see [`Lattice::grid`].
///
/// Point `(column, row)` has index `row * width + column` and sits at
/// `((column + 0.5·(row mod 2))·spacing, row·spacing·√3/2)`: every other row is shifted right by
/// half the spacing. Each row's diagonal flips direction, so every triangle is equilateral and
/// every spring's rest length equals the spacing.
#[derive(Clone, Debug, PartialEq)]
pub struct LatticeBuilder {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) spacing: f32,
    pub(super) fixed: FixedPoints,
    pub(super) max_bytes: Option<u64>,
    pub(super) jitter: f32,
    pub(super) jitter_seed: u64,
    pub(super) periodic: bool,
}

impl LatticeBuilder {
    /// Wraps the grid's rows and columns around (a torus): the last column is joined to the
    /// first and the last row to the first, so every point has six neighbours and a pattern
    /// tiles seamlessly with period `(W·a, H·a·√3/2)` ([`Lattice::period`]). Needs at least
    /// [`MIN_PERIODIC_SIDE`](crate::model::periodic::MIN_PERIODIC_SIDE) points per side and an even number of rows. A torus has no rim,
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
