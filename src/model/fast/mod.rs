//! The fast original step for grid lattices and shapes cut from them: the same model, streamed row
//! by row.
//!
//! On a grid every spring of one row and orientation joins two contiguous runs of points (see
//! [`GridLayout`]), so the step can be written as loops over contiguous slices that LLVM turns
//! into SIMD code, with no gather and no scatter. A shape cut from a grid keeps the grid's
//! order with the removed points and springs left out, so each row is a few such runs
//! ([`GridRows`]); the step walks them, and the tensions of the springs that are not there
//! are zeros between the runs. The rows are split into bands, and each band
//! (`band.rs`) walks its rows upwards doing, per row:
//!
//! 1. **Springs** (`springs.rs`): for each spring of the row (its horizontals, and the ones up to
//!    the next row), the strain test and breaking exactly as the model says, then the spring's
//!    tension per unit length `t = k(ℓ − L)/ℓ` (zero for a dead spring), and the shrink of its
//!    rest length (`L ← L + Δt·s·(αL0 − L)`: it does not depend on the forces, so fusing it
//!    leaves the result unchanged).
//! 2. **Points** (`points.rs`): each point of the row sums `t·(x_n − x)` over its up to six
//!    neighbours in a fixed order (left, right, up, up-diagonal, down, down-diagonal) and
//!    integrates `v ← μ(v + Δt·F/m)`, `x ← x + Δt·v` into a second position buffer, which then
//!    becomes the current one.
//!
//! Tensions and the x/y lanes of positions only ever exist for the few rows around the one
//! being worked on, so they stay in cache: per step the kernel streams the points' positions,
//! velocities and masses and the springs' stiffness, breaking strain, alive flags and rest
//! lengths once each.
//!
//! Every value depends only on the state at the start of the step, and each spring's and
//! point's arithmetic is fixed, so the result is bit-identical however the rows are split into
//! bands and whatever the number of threads that runs them. The summation order differs from
//! the plain passes in [`step`](super::step) (which add spring forces in spring order), so the
//! two round differently; crack patterns amplify rounding, so they agree in distribution, not
//! spring by spring.
//!
//! **Denormals.** A velocity component whose magnitude falls below [`VELOCITY_FLUSH`] after
//! integration is set to zero. A settling surface decays its velocities geometrically; without
//! the flush they would sink into the subnormal range, where x86 arithmetic is up to a hundred
//! times slower, long before they stop mattering (1e-30 in model units is far below f32 rounding
//! of any position).

mod aligned;
mod band;
mod band_pool;
mod points;
mod springs;

use std::sync::Arc;

use bevy::math::Vec2;

use aligned::LineAligned;
pub use band::BandStep;
use band::{BandScratch, PADDING, RestMode, SpringSlices, split_row, up_springs};
pub use band_pool::{BandPool, MAX_BAND_THREADS};
use points::Lanes;

use super::grid_rows::{GridLayout, GridRows};
use super::params::SimParams;
use super::state::{PointArrays, SpringArrays};
use super::step::shrink_fraction;

/// Velocity components below this magnitude are flushed to zero by the fast step.
pub const VELOCITY_FLUSH: f32 = 1e-30;

/// Every this many steps (the 1st, the 17th, …) the fast step also measures the kinetic energy
/// of the free points, in the bands, row by row, while the new velocities are still in cache
/// ([`FastGrid::kinetic_energy`]). A health check that reads it costs nearly nothing, where a
/// separate pass over every point would read them all back in on one thread.
pub const ENERGY_EVERY: u64 = 16;

/// Implements [`BandJob`] for a job type with a `run_portable(self)` method: an AVX-512 or AVX2
/// build of it where the CPU has them (the same operations, no FMA, so the same bits, with
/// wider lanes), the portable build elsewhere.
macro_rules! dispatch_by_cpu {
    ($job:ident) => {
        impl $crate::model::fast::BandJob for $job<'_> {
            fn run(self) {
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has AVX-512F, checked just above.
                    unsafe { self.run_avx512() };
                    return;
                }
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the CPU has AVX2, checked just above.
                    unsafe { self.run_avx2() };
                    return;
                }
                self.run_portable();
            }
        }

        impl $job<'_> {
            /// [`BandJob::run`](crate::model::fast::BandJob::run) compiled for AVX2.
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            fn run_avx2(self) {
                self.run_portable();
            }

            /// [`BandJob::run`](crate::model::fast::BandJob::run) compiled for AVX-512F.
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx512f")]
            fn run_avx512(self) {
                self.run_portable();
            }
        }
    };
}
use dispatch_by_cpu;

/// Runs a set of independent jobs, in any order and on any threads.
///
/// [`Sequential`] runs them one after the other; the plugin runs them on Bevy's
/// `ComputeTaskPool`.
pub trait BandExecutor {
    /// Runs every job to completion before returning.
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>);
}

/// One job of a fast step: a band of rows.
pub trait BandJob: Send {
    /// Does the job's work.
    fn run(self);
}

/// Runs jobs one after the other on the calling thread.
#[derive(Clone, Copy, Debug, Default)]
pub struct Sequential;

impl BandExecutor for Sequential {
    fn run_all<J: BandJob>(&self, jobs: impl Iterator<Item = J>) {
        jobs.for_each(BandJob::run);
    }
}

/// Workspace of the fast step for one grid surface.
#[derive(Clone, Debug)]
pub struct FastGrid {
    /// The grid's rows, or those of the shape cut from it.
    grid: Arc<GridRows>,
    /// Positions being written by the step; after it, the positions it started from.
    next_positions: Vec<Vec2>,
    /// Rows per band, and the number of bands asked for.
    band_rows: usize,
    requested_bands: usize,
    /// Per band: its scratch rows and the springs that broke in it.
    bands: Vec<BandScratch>,
    /// Per boundary between two bands: the tensions of the springs across it, and those of
    /// them that broke.
    boundary_tension: Vec<LineAligned>,
    boundary_breaks: Vec<Vec<u32>>,
    /// x and y lanes of the two rows of a boundary, and flags of its breaking springs.
    boundary_lanes: [LineAligned; 4],
    boundary_flags: Vec<u8>,
    /// `(L, αL0)` while every spring has the same rest length and target (always on a grid
    /// whose parameters were not changed spring by spring): the springs then read one value
    /// instead of two arrays. Checked against the arrays' first entries every step and
    /// rescanned when they differ.
    uniform_rest: Option<(f32, f32)>,
    /// Steps taken with this workspace.
    steps: u64,
    /// Kinetic energy of each row's free points, written by the bands on measuring steps.
    row_energy: Vec<f64>,
    /// Whether the last step measured `row_energy`.
    measured: bool,
    /// How the last step's rest lengths can be put back: the shared length before it, or (on a
    /// step with per-spring rest lengths) a copy of them in `saved_rest`.
    rest_before: Option<f32>,
    saved_rest: Vec<f32>,
}

impl FastGrid {
    /// A workspace for a whole grid of `layout`'s size, its rows split into `bands` bands (at
    /// least 1; more bands than rows are merged).
    pub fn new(layout: GridLayout, bands: usize) -> Self {
        Self::for_rows(Arc::new(GridRows::full(layout)), bands)
    }

    /// A workspace for a grid or a shape cut from one ([`Lattice::grid_rows`]), its rows split
    /// into `bands` bands (at least 1; more bands than rows are merged).
    ///
    /// [`Lattice::grid_rows`]: crate::model::Lattice::grid_rows
    pub fn for_rows(grid: Arc<GridRows>, bands: usize) -> Self {
        let layout = grid.layout();
        let (w, h) = (layout.width, layout.height);
        let points = grid.point_range(0..h).end;
        let band_rows = h.div_ceil(bands.max(1)).max(1);
        let band_count = h.div_ceil(band_rows).max(1);
        let boundaries = band_count - 1;
        Self {
            grid,
            next_positions: vec![Vec2::ZERO; points],
            band_rows,
            requested_bands: bands,
            bands: (0..band_count).map(|_| BandScratch::new(w)).collect(),
            boundary_tension: vec![LineAligned::zeros(2 * w + 1 + PADDING); boundaries],
            boundary_breaks: vec![Vec::new(); boundaries],
            boundary_lanes: std::array::from_fn(|_| LineAligned::zeros(w + 2 + PADDING)),
            boundary_flags: vec![0; w + PADDING],
            uniform_rest: None,
            steps: 0,
            row_energy: vec![0.0; h],
            measured: false,
            rest_before: None,
            saved_rest: Vec::new(),
        }
    }

    /// Steps taken with this workspace (one in every [`ENERGY_EVERY`] of them, from the first,
    /// measures the kinetic energy).
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The workspace, as if it had taken `steps` steps already: a surface that goes on from a
    /// saved state measures its kinetic energy on the same steps as before.
    pub fn with_steps(self, steps: u64) -> Self {
        Self { steps, ..self }
    }

    /// The grid's size (for a shape, of the grid it was cut from).
    pub fn layout(&self) -> GridLayout {
        self.grid.layout()
    }

    /// The rows the workspace steps.
    pub fn grid_rows(&self) -> &Arc<GridRows> {
        &self.grid
    }

    /// Number of bands the rows are split into (at most the number asked for).
    pub fn bands(&self) -> usize {
        self.bands.len()
    }

    /// Number of bands asked for at construction.
    pub fn requested_bands(&self) -> usize {
        self.requested_bands
    }

    /// The positions before the last step (its second buffer), to undo a step.
    pub fn previous_positions(&self) -> &[Vec2] {
        &self.next_positions
    }

    /// Whether every position the last step wrote is finite. A non-finite velocity makes its
    /// point's new position non-finite in the same step (`x ← x + Δt·v`), so this covers both.
    pub fn last_step_finite(&self) -> bool {
        self.bands.iter().all(|band| band.finite)
    }

    /// The kinetic energy `Σ ½m|v|²` of the free points after the last step, when that step
    /// measured it (one in every [`ENERGY_EVERY`], starting with the first); else `None`.
    /// Rows are summed in order, so the figure is the same however the rows were split.
    pub fn kinetic_energy(&self) -> Option<f64> {
        self.measured.then(|| self.row_energy.iter().sum())
    }

    /// The rest length every spring shares, when the step reads one value for all of them: while
    /// every spring has the same rest length and target, which the step checks against the
    /// arrays' first entries every step and rescans when they differ.
    pub fn uniform_rest_length(&self) -> Option<f32> {
        self.uniform_rest.map(|(r, _)| r)
    }

    /// Forgets that every rest length was the same, so the next step checks them all (after
    /// rest lengths were changed from outside).
    pub fn forget_uniform_rest(&mut self) {
        self.uniform_rest = None;
    }

    /// Bytes the workspace holds on the heap now (the grid's rows, shared with the lattice, not
    /// counted), to check [`state_bytes`](crate::model::state_bytes) against.
    pub fn heap_bytes(&self) -> u64 {
        use crate::model::lattice::heap_bytes;
        let bands: u64 = self.bands.iter().map(BandScratch::heap_bytes).sum();
        let boundaries: u64 = (self.boundary_tension.iter())
            .chain(&self.boundary_lanes)
            .map(LineAligned::heap_bytes)
            .sum();
        let boundary_breaks: u64 = self.boundary_breaks.iter().map(heap_bytes).sum();
        heap_bytes(&self.next_positions)
            + heap_bytes(&self.bands)
            + bands
            + heap_bytes(&self.boundary_tension)
            + boundaries
            + heap_bytes(&self.boundary_breaks)
            + boundary_breaks
            + heap_bytes(&self.boundary_flags)
            + heap_bytes(&self.row_energy)
            + heap_bytes(&self.saved_rest)
    }

    /// Takes the last step back: positions and rest lengths as they were before it, and the
    /// springs it broke (`broken`, as the step pushed them) alive again. Velocities were updated
    /// in place and are not kept: they are set to zero. Call it at most once after a step.
    pub fn undo_step(
        &mut self,
        points: &mut PointArrays,
        springs: &mut SpringArrays,
        broken: &[u32],
    ) {
        if self.next_positions.len() == points.positions.len() {
            points.positions.copy_from_slice(&self.next_positions);
        }
        points.velocities.fill(Vec2::ZERO);
        match self.rest_before {
            Some(r) => springs.rest_lengths.fill(r),
            None if self.saved_rest.len() == springs.rest_lengths.len() => {
                springs.rest_lengths.copy_from_slice(&self.saved_rest);
            }
            None => {}
        }
        springs.revive(broken);
        self.uniform_rest = None;
    }

    /// One whole step. Indices of springs that broke are pushed onto `broken` in spring order.
    pub fn step(
        &mut self,
        points: &mut PointArrays,
        springs: &mut SpringArrays,
        params: &SimParams,
        broken: &mut Vec<u32>,
        executor: &impl BandExecutor,
    ) {
        self.uniform_rest = uniform_rest(self.uniform_rest, springs);
        let rate = shrink_fraction(params.dt, params.shrink_rate);
        let rest = match self.uniform_rest {
            Some((r, target)) => RestMode::Uniform(r, r + rate * (target - r)),
            None => RestMode::PerSpring(rate),
        };
        self.rest_before = self.uniform_rest.map(|(r, _)| r);
        if self.rest_before.is_none() {
            // Rest lengths set spring by spring (rare): keep a copy to take the step back.
            self.saved_rest.clone_from(&springs.rest_lengths);
        }
        self.measured = self.steps.is_multiple_of(ENERGY_EVERY);
        self.steps += 1;
        self.boundaries(&points.positions, springs, rest);
        self.run_bands(points, springs, params, rest, executor);
        if let RestMode::Uniform(_, next) = rest
            && let Some((r, _)) = &mut self.uniform_rest
        {
            *r = next;
        }
        for (i, band) in self.bands.iter().enumerate() {
            springs.broken += band.breaks.len();
            broken.extend_from_slice(&band.breaks);
            if let Some(across) = self.boundary_breaks.get(i) {
                springs.broken += across.len();
                broken.extend_from_slice(across);
            }
        }
        std::mem::swap(&mut points.positions, &mut self.next_positions);
    }

    /// The springs across each boundary between two bands, one after the other.
    fn boundaries(&mut self, positions: &[Vec2], springs: &mut SpringArrays, rest: RestMode) {
        let grid = &*self.grid;
        for b in 0..self.boundary_tension.len() {
            let r = band_range(self.band_rows, grid.layout().height, b).end - 1;
            let [x0, y0, x1, y1] = &mut self.boundary_lanes;
            split_row(grid, r, positions, x0, y0);
            split_row(grid, r + 1, positions, x1, y1);
            let mut slices = SpringSlices {
                first: 0,
                rest_lengths: &mut springs.rest_lengths,
                alive: &mut springs.alive,
                target: &springs.target_lengths,
                stiffness: &springs.stiffness,
                limit: &springs.breaking_strain,
                flags: &mut self.boundary_flags,
            };
            let breaks = &mut self.boundary_breaks[b];
            breaks.clear();
            let rows = (Lanes { x: x0, y: y0 }, Lanes { x: x1, y: y1 });
            let tension = &mut self.boundary_tension[b];
            up_springs(grid, r, rows, &mut slices, rest, tension, breaks);
            if let RestMode::Uniform(_, next) = rest {
                springs.rest_lengths[grid.up_range(r)].fill(next);
            }
        }
    }

    /// Every band's fused rows, on `executor`.
    fn run_bands(
        &mut self,
        points: &mut PointArrays,
        springs: &mut SpringArrays,
        params: &SimParams,
        rest: RestMode,
        executor: &impl BandExecutor,
    ) {
        let grid = &*self.grid;
        let h = grid.layout().height;
        let (band_rows, band_count) = (self.band_rows, self.bands.len());
        let total = springs.len();
        let mut rest_lengths = &mut springs.rest_lengths[..total];
        let mut alive = &mut springs.alive[..total];
        let (mut target, mut stiffness) = (&springs.target_lengths[..], &springs.stiffness[..]);
        let mut limit = &springs.breaking_strain[..];
        let mut velocities = &mut points.velocities[..];
        let mut next = &mut self.next_positions[..];
        let positions = &points.positions[..];
        let (masses, fixed) = (&points.masses[..], &points.fixed[..]);
        let boundary = &self.boundary_tension;
        let mut scratch = self.bands.iter_mut();
        let mut energy = self.measured.then_some(&mut self.row_energy[..]);
        let jobs = (0..band_count).map(|i| {
            let rows = band_range(band_rows, h, i);
            let all = grid.spring_range(rows.clone());
            let first = all.start;
            // The band's springs, then (skipped) those across the boundary above it.
            let (n, m) = (grid.up_range(rows.end - 1).start - first, all.len());
            let springs = SpringSlices {
                first,
                rest_lengths: &mut take_mut(&mut rest_lengths, m)[..n],
                alive: &mut take_mut(&mut alive, m)[..n],
                target: &take(&mut target, m)[..n],
                stiffness: &take(&mut stiffness, m)[..n],
                limit: &take(&mut limit, m)[..n],
                // Set to the band's scratch when it runs.
                flags: &mut [],
            };
            let points = grid.point_range(rows.clone()).len();
            let energy = energy.as_mut().map(|e| take_mut(e, rows.len()));
            BandStep {
                grid,
                rows,
                positions,
                velocities: take_mut(&mut velocities, points),
                next: take_mut(&mut next, points),
                masses,
                fixed,
                springs,
                below: i.checked_sub(1).map(|b| &boundary[b][..]),
                above: boundary.get(i).map(|b| &b[..]),
                rest,
                scratch: scratch.next().expect("one scratch per band"),
                dt: params.dt,
                mu: params.damping,
                energy,
            }
        });
        executor.run_all(jobs);
    }
}

/// Rows of band `i` of a grid of `height` rows split `band_rows` to a band.
fn band_range(band_rows: usize, height: usize, i: usize) -> std::ops::Range<usize> {
    i * band_rows..((i + 1) * band_rows).min(height)
}

/// The first `n` items of `s`, leaving `s` the rest.
fn take_mut<'a, T>(s: &mut &'a mut [T], n: usize) -> &'a mut [T] {
    let (head, tail) = std::mem::take(s).split_at_mut(n);
    *s = tail;
    head
}

/// The first `n` items of `s`, leaving `s` the rest.
fn take<'a, T>(s: &mut &'a [T], n: usize) -> &'a [T] {
    let (head, tail) = s.split_at(n);
    *s = tail;
    head
}

/// Whether every spring shares one rest length and one target, as `(L, αL0)`: trusted while
/// the arrays' first entries still match `known`, else checked over every spring.
fn uniform_rest(known: Option<(f32, f32)>, springs: &SpringArrays) -> Option<(f32, f32)> {
    let first = (
        *springs.rest_lengths.first()?,
        *springs.target_lengths.first()?,
    );
    if known == Some(first) {
        return known;
    }
    let same = springs.rest_lengths.iter().all(|&r| r == first.0)
        && springs.target_lengths.iter().all(|&t| t == first.1);
    same.then_some(first)
}
