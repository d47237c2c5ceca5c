//! The fast seed step for grid lattices: the same model, streamed row by row.
//!
//! On a grid every spring of one row and orientation joins two contiguous runs of points (see
//! [`GridLayout`]), so the step can be written as loops over contiguous slices that LLVM turns
//! into SIMD code, with no gather and no scatter:
//!
//! 1. **Spring pass** ([`FastGrid::spring_jobs`]): for each spring, the strain test and breaking
//!    exactly as the model says, then the spring's tension per unit length
//!    `t = k(ℓ − L)/ℓ` (zero for a dead spring) is stored, and its rest length shrinks
//!    (`L ← L + Δt·s·(αL0 − L)`, fused into the same loop: the shrink does not depend on the
//!    forces, so the result is unchanged).
//! 2. **Point pass** ([`FastGrid::point_jobs`]): each point sums `t·(x_n − x)` over its up to
//!    six neighbours in a fixed order (left, right, up, up-diagonal, down, down-diagonal) and
//!    integrates `v ← μ(v + Δt·F/m)`, `x ← x + Δt·v` into a second position buffer, which then
//!    becomes the current one.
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

use std::ops::Range;

use glam::{BVec4A, Vec2, Vec4};

use super::lattice::GridLayout;
use super::params::SimParams;
use super::surface::{PointArrays, SpringArrays};

/// Velocity components below this magnitude are flushed to zero by the fast step.
pub const VELOCITY_FLUSH: f32 = 1e-30;

/// Implements [`BandJob`] for a job type with a `run_portable(self)` method: an AVX2 build of
/// it where the CPU has AVX2 (the same operations, no FMA, so the same bits, with wider
/// lanes), the portable build elsewhere.
macro_rules! dispatch_by_cpu {
    ($job:ident) => {
        impl BandJob for $job<'_> {
            fn run(self) {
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
            /// [`BandJob::run`] compiled for AVX2.
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = "avx2")]
            fn run_avx2(self) {
                self.run_portable();
            }
        }
    };
}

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
    layout: GridLayout,
    /// Tension per unit length of each spring, from the last spring pass.
    tension: Vec<f32>,
    /// Positions being written by the point pass.
    next_positions: Vec<Vec2>,
    /// The current positions split into x and y, written by the spring pass for the point
    /// pass (contiguous lanes vectorize better than interleaved pairs).
    xs: Vec<f32>,
    ys: Vec<f32>,
    /// The same for the velocities.
    vxs: Vec<f32>,
    vys: Vec<f32>,
    /// Per band: one row of new positions and velocities as lanes, before they are
    /// interleaved into the public arrays.
    band_rows_out: Vec<[Vec<f32>; 4]>,
    /// `(L, αL0)` while every spring has the same rest length and target (always on a grid
    /// whose parameters were not changed spring by spring): the spring pass then reads one
    /// value instead of two arrays. Checked against the arrays' first entries every step and
    /// rescanned when they differ.
    uniform_rest: Option<(f32, f32)>,
    /// Rows per band, and the number of bands asked for.
    band_rows: usize,
    requested_bands: usize,
    /// Per band: springs that broke in the last spring pass, and a per-spring scratch flag.
    band_breaks: Vec<Vec<u32>>,
    band_flags: Vec<Vec<u8>>,
}

impl FastGrid {
    /// A workspace for a grid of `layout`'s size, its rows split into `bands` bands (at least
    /// 1; more bands than rows are merged).
    pub fn new(layout: GridLayout, bands: usize) -> Self {
        let springs = layout.height.checked_sub(1).map_or(0, |_| {
            layout.row_start(layout.height - 1) + layout.width - 1
        });
        let band_rows = layout.height.div_ceil(bands.max(1)).max(1);
        let band_count = layout.height.div_ceil(band_rows);
        Self {
            layout,
            tension: vec![0.0; springs],
            next_positions: vec![Vec2::ZERO; layout.width * layout.height],
            xs: vec![0.0; layout.width * layout.height],
            ys: vec![0.0; layout.width * layout.height],
            vxs: vec![0.0; layout.width * layout.height],
            vys: vec![0.0; layout.width * layout.height],
            band_rows_out: (0..band_count)
                .map(|_| std::array::from_fn(|_| vec![0.0; layout.width]))
                .collect(),
            uniform_rest: None,
            band_rows,
            requested_bands: bands,
            band_breaks: vec![Vec::new(); band_count],
            band_flags: vec![vec![0; layout.width]; band_count],
        }
    }

    /// The grid's layout.
    pub fn layout(&self) -> GridLayout {
        self.layout
    }

    /// Number of bands the rows are split into (at most the number asked for).
    pub fn bands(&self) -> usize {
        self.band_breaks.len()
    }

    /// The positions before the last point pass (its second buffer), to undo a step.
    pub fn previous_positions(&self) -> &[Vec2] {
        &self.next_positions
    }

    /// Number of bands asked for at construction.
    pub fn requested_bands(&self) -> usize {
        self.requested_bands
    }

    /// One whole fast step: the spring pass, then the point pass. Indices of springs that
    /// broke are pushed onto `broken` in spring order.
    pub fn step(
        &mut self,
        points: &mut PointArrays,
        springs: &mut SpringArrays,
        params: &SimParams,
        broken: &mut Vec<u32>,
        executor: &impl BandExecutor,
    ) {
        self.spring_pass(points, springs, params, broken, executor);
        self.point_pass(points, params, executor);
    }

    /// The spring pass (forces' tensions, breaking, fused shrink) on every band.
    pub fn spring_pass(
        &mut self,
        points: &PointArrays,
        springs: &mut SpringArrays,
        params: &SimParams,
        broken: &mut Vec<u32>,
        executor: &impl BandExecutor,
    ) {
        self.uniform_rest = uniform_rest(self.uniform_rest, springs);
        executor.run_all(self.spring_jobs(&points.positions, &points.velocities, springs, params));
        if let Some((rest, target)) = &mut self.uniform_rest {
            *rest += params.dt * params.shrink_rate * (*target - *rest);
        }
        for band in &mut self.band_breaks {
            springs.broken += band.len();
            broken.extend_from_slice(band);
        }
    }

    /// The point pass (force sums and integration) on every band; then the new positions
    /// become current.
    pub fn point_pass(
        &mut self,
        points: &mut PointArrays,
        params: &SimParams,
        executor: &impl BandExecutor,
    ) {
        executor.run_all(self.point_jobs(points, params));
        std::mem::swap(&mut points.positions, &mut self.next_positions);
    }

    /// The spring pass split into one job per band.
    fn spring_jobs<'a>(
        &'a mut self,
        positions: &'a [Vec2],
        velocities: &'a [Vec2],
        springs: &'a mut SpringArrays,
        params: &SimParams,
    ) -> impl Iterator<Item = SpringJob<'a>> + 'a {
        let layout = self.layout;
        let rate = params.dt * params.shrink_rate;
        let uniform = self.uniform_rest;
        let band_rows = self.band_rows;
        let total = self.tension.len();
        let mut rest = &mut springs.rest_lengths[..total];
        let mut alive = &mut springs.alive[..total];
        let mut tension = &mut self.tension[..];
        let mut target = &springs.target_lengths[..total];
        let mut stiffness = &springs.stiffness[..total];
        let mut limit = &springs.breaking_strain[..total];
        let mut lanes = [
            &mut self.xs[..],
            &mut self.ys[..],
            &mut self.vxs[..],
            &mut self.vys[..],
        ];
        self.band_breaks
            .iter_mut()
            .zip(self.band_flags.iter_mut())
            .enumerate()
            .map(move |(i, (breaks, flags))| {
                let rows = i * band_rows..((i + 1) * band_rows).min(layout.height);
                let first = layout.row_start(rows.start).min(total);
                let end = layout.row_start(rows.end).min(total);
                let n = end - first;
                let take_mut = |s: &mut &'a mut [f32]| {
                    let (head, tail) = std::mem::take(s).split_at_mut(n);
                    *s = tail;
                    head
                };
                let take = |s: &mut &'a [f32]| {
                    let (head, tail) = s.split_at(n);
                    *s = tail;
                    head
                };
                let (alive_head, alive_tail) = std::mem::take(&mut alive).split_at_mut(n);
                alive = alive_tail;
                let points = rows.len() * layout.width;
                let band_lanes = lanes.each_mut().map(|lane| {
                    let (head, tail) = std::mem::take(lane).split_at_mut(points);
                    *lane = tail;
                    head
                });
                breaks.clear();
                SpringJob {
                    layout,
                    rows,
                    first,
                    positions,
                    rest: take_mut(&mut rest),
                    tension: take_mut(&mut tension),
                    alive: alive_head,
                    target: take(&mut target),
                    stiffness: take(&mut stiffness),
                    limit: take(&mut limit),
                    rate,
                    uniform,
                    breaks,
                    flags,
                    velocities,
                    lanes: band_lanes,
                }
            })
    }

    /// The point pass split into one job per band.
    fn point_jobs<'a>(
        &'a mut self,
        points: &'a mut PointArrays,
        params: &SimParams,
    ) -> impl Iterator<Item = PointJob<'a>> + 'a {
        let layout = self.layout;
        let (dt, mu) = (params.dt, params.damping);
        let width = layout.width;
        let (band_rows, height) = (self.band_rows, layout.height);
        let (xs, ys) = (&self.xs[..], &self.ys[..]);
        let (vxs, vys) = (&self.vxs[..], &self.vys[..]);
        let tension = &self.tension[..];
        let mut scratch = self.band_rows_out.iter_mut();
        let masses = &points.masses[..];
        let fixed = &points.fixed[..];
        let mut next = &mut self.next_positions[..];
        let mut velocities = &mut points.velocities[..];
        (0..self.band_breaks.len()).map(move |i| {
            let rows = i * band_rows..((i + 1) * band_rows).min(height);
            let n = rows.len() * width;
            let (next_head, next_tail) = std::mem::take(&mut next).split_at_mut(n);
            next = next_tail;
            let (vel_head, vel_tail) = std::mem::take(&mut velocities).split_at_mut(n);
            velocities = vel_tail;
            PointJob {
                layout,
                rows,
                xs,
                ys,
                vxs,
                vys,
                scratch: scratch.next().expect("one scratch row per band"),
                tension,
                masses,
                fixed,
                next: next_head,
                velocities: vel_head,
                dt,
                mu,
            }
        })
    }
}

/// The spring pass over one band of rows.
pub struct SpringJob<'a> {
    layout: GridLayout,
    rows: Range<usize>,
    /// Index of the band's first spring.
    first: usize,
    positions: &'a [Vec2],
    rest: &'a mut [f32],
    tension: &'a mut [f32],
    alive: &'a mut [bool],
    target: &'a [f32],
    stiffness: &'a [f32],
    limit: &'a [f32],
    rate: f32,
    uniform: Option<(f32, f32)>,
    breaks: &'a mut Vec<u32>,
    flags: &'a mut Vec<u8>,
    velocities: &'a [Vec2],
    /// The band's rows of the x, y, vx and vy lanes.
    lanes: [&'a mut [f32]; 4],
}

dispatch_by_cpu!(SpringJob);

impl SpringJob<'_> {
    /// The job's work, inlined into each instruction-set version.
    #[inline(always)]
    fn run_portable(self) {
        let SpringJob {
            layout,
            rows,
            first,
            positions,
            rest,
            tension,
            alive,
            target,
            stiffness,
            limit,
            rate,
            uniform,
            breaks,
            flags,
            velocities,
            lanes: [xs, ys, vxs, vys],
        } = self;
        let w = layout.width;
        let band_start = rows.start * w;
        for r in rows {
            let row = &positions[r * w..(r + 1) * w];
            let local = r * w - band_start;
            split_lanes(row, &mut xs[local..local + w], &mut ys[local..local + w]);
            split_lanes(
                &velocities[r * w..(r + 1) * w],
                &mut vxs[local..local + w],
                &mut vys[local..local + w],
            );
            let mut runs: [(usize, &[Vec2], &[Vec2]); 3] = [(0, &[], &[]); 3];
            runs[0] = (layout.horizontal(r, 0), &row[..w - 1], &row[1..]);
            let mut count = 1;
            if r + 1 < layout.height {
                let up = &positions[(r + 1) * w..(r + 2) * w];
                runs[1] = (layout.vertical(r, 0), row, up);
                runs[2] = if r % 2 == 0 {
                    (layout.diagonal(r, 0), &row[1..], &up[..w - 1])
                } else {
                    (layout.diagonal(r, 0), &row[..w - 1], &up[1..])
                };
                count = 3;
            }
            for &(start, a, b) in &runs[..count] {
                let local = start - first;
                let range = local..local + a.len();
                let flags = &mut flags[..a.len()];
                let springs = Run {
                    tension: &mut tension[range.clone()],
                    alive: &mut alive[range.clone()],
                    stiffness: &stiffness[range.clone()],
                    limit: &limit[range.clone()],
                    flags,
                };
                let any = match uniform {
                    Some((r, t)) => {
                        let r = Rest::Uniform(r, r + rate * (t - r));
                        springs.run(a, b, r, &mut rest[range.clone()])
                    }
                    None => springs.run(
                        a,
                        b,
                        Rest::PerSpring(&target[range.clone()], rate),
                        &mut rest[range.clone()],
                    ),
                };
                if any {
                    breaks.extend(
                        flags
                            .iter()
                            .enumerate()
                            .filter(|&(_, &f)| f != 0)
                            .map(|(i, _)| (start + i) as u32),
                    );
                }
            }
        }
    }
}

/// Splits interleaved pairs into x and y lanes.
#[inline(always)]
fn split_lanes(pairs: &[Vec2], xs: &mut [f32], ys: &mut [f32]) {
    for ((x, y), p) in xs.iter_mut().zip(ys.iter_mut()).zip(pairs) {
        (*x, *y) = (p.x, p.y);
    }
}

/// Joins x and y lanes into interleaved pairs.
#[inline(always)]
fn join_lanes(xs: &[f32], ys: &[f32], pairs: &mut [Vec2]) {
    for ((x, y), p) in xs.iter().zip(ys).zip(pairs.iter_mut()) {
        *p = Vec2::new(*x, *y);
    }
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

/// How a run of springs gets its rest lengths.
enum Rest<'a> {
    /// All springs at rest length `.0`, shrinking to `.1` this step.
    Uniform(f32, f32),
    /// Each spring its own: the targets αL0 and the shrink factor Δt·s.
    PerSpring(&'a [f32], f32),
}

/// One contiguous run of springs, from points `a[i]` to `b[i]`.
struct Run<'a> {
    tension: &'a mut [f32],
    alive: &'a mut [bool],
    stiffness: &'a [f32],
    limit: &'a [f32],
    flags: &'a mut [u8],
}

impl Run<'_> {
    /// Tensions, breaking and shrink of the run; returns whether any spring broke (and flags
    /// those that did).
    #[inline(always)]
    fn run(self, a: &[Vec2], b: &[Vec2], rest: Rest<'_>, rest_lengths: &mut [f32]) -> bool {
        let n = a.len();
        let (b, rest_lengths) = (&b[..n], &mut rest_lengths[..n]);
        let (tension, alive) = (&mut self.tension[..n], &mut self.alive[..n]);
        let (stiffness, limit) = (&self.stiffness[..n], &self.limit[..n]);
        let flags = &mut self.flags[..n];
        // One spring: its strain test against the rest length `r`, its tension.
        let spring =
            |i: usize, r: f32, tension: &mut [f32], alive: &mut [bool], flags: &mut [u8]| {
                let d = b[i] - a[i];
                let l = (d.x * d.x + d.y * d.y).sqrt();
                let strain = (l - r) / r;
                let was = alive[i];
                let breaks = was & (strain >= limit[i]);
                let live = was & !breaks;
                tension[i] = if live & (l > 0.0) {
                    stiffness[i] * (l - r) / l
                } else {
                    0.0
                };
                alive[i] = live;
                flags[i] = breaks as u8;
                breaks
            };
        let mut any = false;
        match rest {
            Rest::Uniform(r, next) => {
                for i in 0..n {
                    any |= spring(i, r, tension, alive, flags);
                }
                rest_lengths.fill(next);
            }
            Rest::PerSpring(target, rate) => {
                let target = &target[..n];
                for i in 0..n {
                    let r = rest_lengths[i];
                    any |= spring(i, r, tension, alive, flags);
                    rest_lengths[i] = r + rate * (target[i] - r);
                }
            }
        }
        any
    }
}

/// The point pass over one band of rows.
pub struct PointJob<'a> {
    layout: GridLayout,
    rows: Range<usize>,
    xs: &'a [f32],
    ys: &'a [f32],
    vxs: &'a [f32],
    vys: &'a [f32],
    /// One row of new x, y, vx, vy lanes.
    scratch: &'a mut [Vec<f32>; 4],
    tension: &'a [f32],
    masses: &'a [f32],
    fixed: &'a [bool],
    /// The band's slice of the new positions.
    next: &'a mut [Vec2],
    /// The band's slice of the velocities.
    velocities: &'a mut [Vec2],
    dt: f32,
    mu: f32,
}

/// One row of points as x and y lanes.
#[derive(Clone, Copy)]
struct Lanes<'a> {
    x: &'a [f32],
    y: &'a [f32],
}

impl<'a> Lanes<'a> {
    fn range(self, r: Range<usize>) -> Self {
        Self {
            x: &self.x[r.clone()],
            y: &self.y[r],
        }
    }
}

/// A neighbour row (above or below) as seen from a row: its points, the tensions of the
/// vertical springs to it and of the diagonals to it.
#[derive(Clone, Copy)]
struct Neighbours<'a> {
    row: Lanes<'a>,
    vertical: &'a [f32],
    diagonal: &'a [f32],
}

dispatch_by_cpu!(PointJob);

impl PointJob<'_> {
    /// The job's work, inlined into each instruction-set version.
    #[inline(always)]
    fn run_portable(self) {
        let layout = self.layout;
        let (w, h) = (layout.width, layout.height);
        let all = Lanes {
            x: self.xs,
            y: self.ys,
        };
        let t = self.tension;
        let band_start = self.rows.start * w;
        for r in self.rows.clone() {
            let row = all.range(r * w..(r + 1) * w);
            let th = &t[layout.horizontal(r, 0)..layout.horizontal(r, 0) + w - 1];
            let up = (r + 1 < h).then(|| Neighbours {
                row: all.range((r + 1) * w..(r + 2) * w),
                vertical: &t[layout.vertical(r, 0)..layout.vertical(r, 0) + w],
                diagonal: &t[layout.diagonal(r, 0)..layout.diagonal(r, 0) + w - 1],
            });
            let down = (r > 0).then(|| Neighbours {
                row: all.range((r - 1) * w..r * w),
                vertical: &t[layout.vertical(r - 1, 0)..layout.vertical(r - 1, 0) + w],
                diagonal: &t[layout.diagonal(r - 1, 0)..layout.diagonal(r - 1, 0) + w - 1],
            });
            let local = r * w - band_start;
            let [nx, ny, nvx, nvy] = &mut *self.scratch;
            let out = RowOut {
                x: &mut nx[..w],
                y: &mut ny[..w],
                vx: &mut nvx[..w],
                vy: &mut nvy[..w],
                old_vx: &self.vxs[r * w..(r + 1) * w],
                old_vy: &self.vys[r * w..(r + 1) * w],
                masses: &self.masses[r * w..(r + 1) * w],
                fixed: &self.fixed[r * w..(r + 1) * w],
                dt: self.dt,
                mu: self.mu,
            };
            // Even rows' diagonals lean left (neighbour column c − 1), odd rows' lean right.
            point_row(row, th, up, down, r % 2 == 0, out);
            join_lanes(&nx[..w], &ny[..w], &mut self.next[local..local + w]);
            join_lanes(&nvx[..w], &nvy[..w], &mut self.velocities[local..local + w]);
        }
    }
}

/// Per-point outputs (new position and velocity lanes) and inputs of the integration of
/// one row.
struct RowOut<'a> {
    x: &'a mut [f32],
    y: &'a mut [f32],
    vx: &'a mut [f32],
    vy: &'a mut [f32],
    old_vx: &'a [f32],
    old_vy: &'a [f32],
    masses: &'a [f32],
    fixed: &'a [bool],
    dt: f32,
    mu: f32,
}

impl RowOut<'_> {
    /// Integrates point `c` at `p` under force `f` into the output lanes.
    #[inline(always)]
    fn integrate(&mut self, c: usize, p: Vec2, f: Vec2) {
        let v = Vec2::new(self.old_vx[c], self.old_vy[c]);
        let (next, v) = integrate_point(p, v, f, self.masses[c], self.fixed[c], self.dt, self.mu);
        (self.x[c], self.y[c], self.vx[c], self.vy[c]) = (next.x, next.y, v.x, v.y);
    }

    /// The same row from column `start` on, `n` columns.
    fn columns(&mut self, start: usize, n: usize) -> RowOut<'_> {
        let r = start..start + n;
        RowOut {
            x: &mut self.x[r.clone()],
            y: &mut self.y[r.clone()],
            vx: &mut self.vx[r.clone()],
            vy: &mut self.vy[r.clone()],
            old_vx: &self.old_vx[r.clone()],
            old_vy: &self.old_vy[r.clone()],
            masses: &self.masses[r.clone()],
            fixed: &self.fixed[r],
            dt: self.dt,
            mu: self.mu,
        }
    }
}

/// The new position and velocity of a point at `p` with velocity `v` under force `f`:
/// `v ← μ(v + Δt·F/m)` (flushed, see [`VELOCITY_FLUSH`]), `x ← x + Δt·v`; a fixed point keeps
/// both.
#[inline(always)]
fn integrate_point(
    p: Vec2,
    v: Vec2,
    f: Vec2,
    m: f32,
    fixed: bool,
    dt: f32,
    mu: f32,
) -> (Vec2, Vec2) {
    let moved = mu * (v + dt * f / m);
    let moved = Vec2::new(flush(moved.x), flush(moved.y));
    if fixed {
        (p, v)
    } else {
        (p + dt * moved, moved)
    }
}

#[inline(always)]
fn flush(x: f32) -> f32 {
    if x.abs() < VELOCITY_FLUSH { 0.0 } else { x }
}

/// The term `t·(x_n − x)` of one spring on a point at `(px, py)`.
#[inline(always)]
fn pull(t: f32, nx: f32, ny: f32, px: f32, py: f32) -> Vec2 {
    Vec2::new(t * (nx - px), t * (ny - py))
}

/// Sums the forces on every point of one row and integrates them.
fn point_row(
    p: Lanes<'_>,
    th: &[f32],
    up: Option<Neighbours<'_>>,
    down: Option<Neighbours<'_>>,
    even: bool,
    out: RowOut<'_>,
) {
    let w = p.x.len();
    // The force on point c with every bound checked, in the same order as the interior loop:
    // left, right, up, up-diagonal, down, down-diagonal. Used for the first and last column.
    let force_at = |c: usize| {
        let (px, py) = (p.x[c], p.y[c]);
        let mut f = Vec2::ZERO;
        if c > 0 {
            f += pull(th[c - 1], p.x[c - 1], p.y[c - 1], px, py);
        }
        if c + 1 < w {
            f += pull(th[c], p.x[c + 1], p.y[c + 1], px, py);
        }
        for n in [up, down].into_iter().flatten() {
            f += pull(n.vertical[c], n.row.x[c], n.row.y[c], px, py);
            if even && c > 0 {
                f += pull(n.diagonal[c - 1], n.row.x[c - 1], n.row.y[c - 1], px, py);
            } else if !even && c + 1 < w {
                f += pull(n.diagonal[c], n.row.x[c + 1], n.row.y[c + 1], px, py);
            }
        }
        f
    };
    let mut out = out;
    let edges: &[usize] = if w == 1 { &[0] } else { &[0, w - 1] };
    for &c in edges {
        out.integrate(c, Vec2::new(p.x[c], p.y[c]), force_at(c));
    }
    if w <= 2 {
        return;
    }
    // Interior columns 1..w−1, shifted so that index i is column i + 1 and every neighbour is
    // at the same index of a shifted slice, every slice cut to the same length: no bound
    // checks, so LLVM can vectorize.
    let n = w - 2;
    let inner = 1..w - 1;
    let centre = p.range(inner.clone());
    let left = (p.range(0..n), &th[..n]);
    let right = (p.range(2..w), &th[1..]);
    let up = up.map(|nb| shift(nb, even));
    let down = down.map(|nb| shift(nb, even));
    let _ = inner;
    let out = out.columns(1, n);
    let terms = Interior {
        centre,
        left,
        right,
    };
    match (up, down) {
        (Some(u), Some(d)) => terms.run::<true, true>(u, d, out),
        (Some(u), None) => terms.run::<true, false>(u, u, out),
        (None, Some(d)) => terms.run::<false, true>(d, d, out),
        (None, None) => {
            let none = ((left.0, left.1), (left.0, left.1));
            terms.run::<false, false>(none, none, out)
        }
    }
}

/// A neighbour row's `(vertical, diagonal)` terms for the interior columns: each the points
/// and the tensions, shifted so that index `i` belongs to column `i + 1`.
type Shifted<'a> = ((Lanes<'a>, &'a [f32]), (Lanes<'a>, &'a [f32]));

/// The [`Shifted`] terms of neighbour row `nb` (diagonals lean left on even rows).
fn shift(nb: Neighbours<'_>, even: bool) -> Shifted<'_> {
    let w = nb.row.x.len();
    let n = w - 2;
    let diagonal = if even {
        (nb.row.range(0..n), &nb.diagonal[..n])
    } else {
        (nb.row.range(2..w), &nb.diagonal[1..])
    };
    ((nb.row.range(1..w - 1), &nb.vertical[1..w - 1]), diagonal)
}

/// The first `n` points and tensions of a term.
#[inline(always)]
fn cut<'a>((lanes, t): (Lanes<'a>, &'a [f32]), n: usize) -> (&'a [f32], &'a [f32], &'a [f32]) {
    (&lanes.x[..n], &lanes.y[..n], &t[..n])
}

/// The interior columns of one row: the point itself and its left and right terms.
struct Interior<'a> {
    centre: Lanes<'a>,
    left: (Lanes<'a>, &'a [f32]),
    right: (Lanes<'a>, &'a [f32]),
}

impl Interior<'_> {
    /// Sums the forces and integrates; `UP` and `DOWN` say which neighbour rows exist.
    #[inline(always)]
    fn run<const UP: bool, const DOWN: bool>(
        &self,
        up: Shifted<'_>,
        down: Shifted<'_>,
        out: RowOut<'_>,
    ) {
        let n = self.centre.x.len();
        let (cx, cy) = (&self.centre.x[..n], &self.centre.y[..n]);
        let (lx, ly, lt) = cut(self.left, n);
        let (rx, ry, rt) = cut(self.right, n);
        let (uvx, uvy, uvt) = cut(up.0, n);
        let (udx, udy, udt) = cut(up.1, n);
        let (dvx, dvy, dvt) = cut(down.0, n);
        let (ddx, ddy, ddt) = cut(down.1, n);
        let (nx, ny, nvx, nvy) = (
            &mut out.x[..n],
            &mut out.y[..n],
            &mut out.vx[..n],
            &mut out.vy[..n],
        );
        let (ovx, ovy) = (&out.old_vx[..n], &out.old_vy[..n]);
        let (masses, fixed) = (&out.masses[..n], &out.fixed[..n]);
        let (dt, mu) = (out.dt, out.mu);
        // Four points at a time in 128-bit lanes (glam's Vec4), each lane doing exactly the
        // scalar operations below, so both give the same bits; the scalar loop takes the rest.
        let chunks = n / 4 * 4;
        let (dt4, mu4, flush4) = (
            Vec4::splat(dt),
            Vec4::splat(mu),
            Vec4::splat(VELOCITY_FLUSH),
        );
        for i in (0..chunks).step_by(4) {
            let ld = |s: &[f32]| Vec4::from_slice(&s[i..i + 4]);
            let (px, py) = (ld(cx), ld(cy));
            let mut fx = ld(lt) * (ld(lx) - px);
            let mut fy = ld(lt) * (ld(ly) - py);
            fx += ld(rt) * (ld(rx) - px);
            fy += ld(rt) * (ld(ry) - py);
            if UP {
                fx += ld(uvt) * (ld(uvx) - px);
                fy += ld(uvt) * (ld(uvy) - py);
                fx += ld(udt) * (ld(udx) - px);
                fy += ld(udt) * (ld(udy) - py);
            }
            if DOWN {
                fx += ld(dvt) * (ld(dvx) - px);
                fy += ld(dvt) * (ld(dvy) - py);
                fx += ld(ddt) * (ld(ddx) - px);
                fy += ld(ddt) * (ld(ddy) - py);
            }
            let m = ld(masses);
            let (ovx4, ovy4) = (ld(ovx), ld(ovy));
            let vx = mu4 * (ovx4 + dt4 * fx / m);
            let vy = mu4 * (ovy4 + dt4 * fy / m);
            let vx = Vec4::select(vx.abs().cmplt(flush4), Vec4::ZERO, vx);
            let vy = Vec4::select(vy.abs().cmplt(flush4), Vec4::ZERO, vy);
            let f = &fixed[i..i + 4];
            let held = BVec4A::new(f[0], f[1], f[2], f[3]);
            Vec4::select(held, px, px + dt4 * vx).write_to_slice(&mut nx[i..i + 4]);
            Vec4::select(held, py, py + dt4 * vy).write_to_slice(&mut ny[i..i + 4]);
            Vec4::select(held, ovx4, vx).write_to_slice(&mut nvx[i..i + 4]);
            Vec4::select(held, ovy4, vy).write_to_slice(&mut nvy[i..i + 4]);
        }
        for i in chunks..n {
            let (px, py) = (cx[i], cy[i]);
            let mut f = pull(lt[i], lx[i], ly[i], px, py);
            f += pull(rt[i], rx[i], ry[i], px, py);
            if UP {
                f += pull(uvt[i], uvx[i], uvy[i], px, py);
                f += pull(udt[i], udx[i], udy[i], px, py);
            }
            if DOWN {
                f += pull(dvt[i], dvx[i], dvy[i], px, py);
                f += pull(ddt[i], ddx[i], ddy[i], px, py);
            }
            let v = Vec2::new(ovx[i], ovy[i]);
            let (p, v) = integrate_point(Vec2::new(px, py), v, f, masses[i], fixed[i], dt, mu);
            (nx[i], ny[i], nvx[i], nvy[i]) = (p.x, p.y, v.x, v.y);
        }
    }
}
