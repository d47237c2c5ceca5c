//! Building the points and springs of a surface: the triangular grid and custom meshes.

use std::collections::HashSet;
use std::sync::Arc;

use bevy::math::{Rect, Vec2};

mod builder;
mod error;
mod memory;

pub use builder::{FixedPoints, LatticeBuilder};
pub use error::LatticeError;
pub(crate) use error::{AllocFailure, gib};
pub use memory::{FALLBACK_MAX_LATTICE_BYTES, default_max_lattice_bytes, state_bytes};
pub(crate) use memory::{heap_bytes, reserve_exact};

pub use super::grid_rows::GridLayout;
use super::grid_rows::GridRows;
use super::periodic::{self};

/// Height of one lattice row relative to the spacing: √3/2, so every triangle is equilateral.
pub const ROW_HEIGHT_FACTOR: f32 = 0.866_025_4;

/// The largest jitter [`LatticeBuilder::jitter`] accepts, in spacings: below half a spacing, no
/// two points can meet.
pub const MAX_JITTER: f32 = 0.45;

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

    /// Fills `sides` (one entry per spring, every entry `[u32::MAX; 2]` on entry) with the
    /// (up to) two triangles on each side of each spring, in triangle order; `u32::MAX` where a
    /// spring has no triangle on that side (the lattice's border). A spring of a custom mesh
    /// shared by more than two triangles keeps the first two: the first such spring comes back.
    /// The caller allocates `sides`, fallibly where it must.
    pub(crate) fn fill_spring_triangles(&self, sides: &mut [[u32; 2]]) -> Option<u32> {
        let mut shared_by_more = None;
        for (t, springs) in self.triangle_springs.iter().enumerate() {
            for &s in springs {
                let slot = &mut sides[s as usize];
                if slot[0] == u32::MAX {
                    slot[0] = t as u32;
                } else if slot[1] == u32::MAX {
                    slot[1] = t as u32;
                } else if shared_by_more.is_none() {
                    shared_by_more = Some(s);
                }
            }
        }
        shared_by_more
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

#[cfg(test)]
mod tests {
    use super::memory::parse_mem_total;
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
