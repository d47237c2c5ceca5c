//! One band of rows of the fast step, fused: for each row, its springs' tensions, then its
//! points' forces and integration, before moving on to the next row.
//!
//! A row's points need the tensions of the springs to the rows below and above, and those
//! springs need the old positions of both rows. Walking the rows upwards, the springs between
//! row `r` and `r + 1` are computed just before row `r`'s points and kept for row `r + 1`'s, so
//! tensions and the x/y lanes of positions live in a few rows of scratch that stay in cache
//! instead of arrays the size of the surface. New positions go to a second buffer, so every
//! band reads the old positions of its neighbours' rows whatever has run before.
//!
//! The springs joining the last row of one band to the first row of the next are computed
//! before the bands run (`FastGrid::boundaries`) and read by both bands.

use std::ops::Range;

use bevy::math::Vec2;

use super::aligned::LineAligned;
use super::points::{Lanes, Neighbours, RowOut, point_row};
use super::springs::{CHUNK, Ends, Rest, RunState, run_springs};
use crate::model::grid_rows::{GridRows, Run};
use crate::model::lattice::heap_bytes;

/// The per-spring state of a range of springs, each slice starting at spring `first`.
pub(super) struct SpringSlices<'a> {
    pub first: usize,
    pub rest_lengths: &'a mut [f32],
    pub alive: &'a mut [bool],
    pub target: &'a [f32],
    pub stiffness: &'a [f32],
    pub limit: &'a [f32],
    /// Scratch for [`RunState::flags`], at least one row long.
    pub flags: &'a mut [u8],
}

impl SpringSlices<'_> {
    /// The state of the `n` springs from `start` (a global index) and their tensions. A run of
    /// fewer than [`CHUNK`] springs with uniform rest lengths is padded to `CHUNK` with the
    /// springs after it, where the slices have them, so that it runs as one vector (see
    /// [`run_springs`]); any other run is exactly `n` long.
    #[inline(always)]
    fn run<'t>(
        &'t mut self,
        start: usize,
        n: usize,
        rest: RestMode,
        tension: &'t mut [f32],
    ) -> (RunState<'t>, Rest<'t>) {
        let local = start - self.first;
        let len = match rest {
            RestMode::Uniform(..) if n < CHUNK && local + CHUNK <= self.stiffness.len() => CHUNK,
            _ => n,
        };
        let local = local..local + len;
        (
            RunState {
                rest_lengths: &mut self.rest_lengths[local.clone()],
                alive: &mut self.alive[local.clone()],
                stiffness: &self.stiffness[local.clone()],
                limit: &self.limit[local.clone()],
                flags: &mut self.flags[..len],
                tension: &mut tension[..len],
            },
            rest.with(&self.target[local]),
        )
    }
}

/// How rest lengths are read and shrunk this step.
#[derive(Clone, Copy)]
pub(super) enum RestMode {
    /// `(L, L after the shrink)` shared by every spring.
    Uniform(f32, f32),
    /// Per spring, with shrink factor Δt·s.
    PerSpring(f32),
}

impl RestMode {
    fn with<'a>(self, target: &'a [f32]) -> Rest<'a> {
        match self {
            Self::Uniform(r, _) => Rest::Uniform(r),
            Self::PerSpring(rate) => Rest::PerSpring(target, rate),
        }
    }
}

/// Room past the end of each scratch row for the springs a padded run computes beyond its own
/// (see [`run_springs`]).
pub(super) const PADDING: usize = CHUNK;

/// Scratch of one band, reused from step to step.
#[derive(Clone, Debug)]
pub(super) struct BandScratch {
    /// x and y lanes of three rows, row `r` in slot `r % 3`: `[x0, y0, x1, y1, x2, y2]`, each
    /// with a ghost column on both sides (see [`points`](super::points)).
    lanes: [LineAligned; 6],
    /// Tensions of the springs of two rows, row `r` in slot `r % 2`: its horizontals (`w + 1`,
    /// spring `c` at `c + 1`, zeros at the ends), then the springs up to the next row (see
    /// [`up_springs`]). Lanes, tensions and flags have [`PADDING`] values of room past their
    /// ends.
    tension: [LineAligned; 2],
    /// Flags of springs breaking in one run.
    pub flags: Vec<u8>,
    /// Springs that broke in this band in the last step, in spring order.
    pub breaks: Vec<u32>,
    /// Whether every new position of the band in the last step was finite.
    pub finite: bool,
}

impl BandScratch {
    /// Bytes allocated for the band's scratch.
    pub fn heap_bytes(&self) -> u64 {
        let rows: u64 = (self.lanes.iter().chain(&self.tension))
            .map(LineAligned::heap_bytes)
            .sum();
        rows + heap_bytes(&self.flags) + heap_bytes(&self.breaks)
    }

    pub fn new(width: usize) -> Self {
        Self {
            lanes: std::array::from_fn(|_| LineAligned::zeros(width + 2 + PADDING)),
            tension: std::array::from_fn(|_| LineAligned::zeros(3 * width + 2 + PADDING)),
            flags: vec![0; width + PADDING],
            breaks: Vec::new(),
            finite: true,
        }
    }
}

/// Splits interleaved pairs into x and y lanes.
#[inline(always)]
pub(super) fn split_lanes(pairs: &[Vec2], xs: &mut [f32], ys: &mut [f32]) {
    for ((x, y), p) in xs.iter_mut().zip(ys.iter_mut()).zip(pairs) {
        (*x, *y) = (p.x, p.y);
    }
}

/// Values from which [`fill_streaming`] bypasses the caches (1 MiB): a smaller band's rest
/// lengths stay in cache, where ordinary stores are faster.
const STREAMING_FILL: usize = 1 << 18;

/// Sets every value of `values` to `value`; from [`STREAMING_FILL`] values on x86-64 with
/// non-temporal stores, which write memory without first reading each cache line in (the
/// kernel never reads these values back).
fn fill_streaming(values: &mut [f32], value: f32) {
    #[cfg(target_arch = "x86_64")]
    if values.len() >= STREAMING_FILL {
        use std::arch::x86_64::{__m128, _mm_set1_ps, _mm_sfence, _mm_stream_ps};
        // SAFETY: `__m128` is four `f32`s, valid for any bits; `align_to_mut` only hands out
        // the aligned middle as `__m128`s.
        let (head, body, tail) = unsafe { values.align_to_mut::<__m128>() };
        head.fill(value);
        tail.fill(value);
        // SAFETY: SSE is part of x86-64; each `chunk` is an aligned, writable `__m128`. The
        // fence orders the streaming stores before whatever the thread writes next.
        unsafe {
            let v = _mm_set1_ps(value);
            for chunk in body {
                _mm_stream_ps(std::ptr::from_mut(chunk).cast(), v);
            }
            _mm_sfence();
        }
        return;
    }
    values.fill(value);
}

/// Splits the points of row `r` into x and y lanes (column `c` at lane index `c + 1`, the ghost
/// columns and the columns between runs left as they are).
#[inline(always)]
pub(super) fn split_row(
    grid: &GridRows,
    r: usize,
    positions: &[Vec2],
    xs: &mut [f32],
    ys: &mut [f32],
) {
    for run in grid.points(r) {
        let (points, at) = (&positions[run.first..run.first + run.len], run.column + 1);
        split_lanes(points, &mut xs[at..], &mut ys[at..]);
    }
}

/// The columns either of two rows' points span (empty ranges ignored).
fn union(a: Range<usize>, b: Range<usize>) -> Range<usize> {
    match (a.is_empty(), b.is_empty()) {
        (true, _) => b,
        (_, true) => a,
        _ => a.start.min(b.start)..a.end.max(b.end),
    }
}

/// One kind of a row's springs, run by run: in `ends`, `[(a, a_shift), (b, b_shift)]`, the
/// springs of a run from column `c` join lanes from `c + a_shift` of `a` to lanes from
/// `c + b_shift` of `b`, and their tensions go to `tension` from `offset + c`. Every other value of `span` is zeroed, each gap after the run
/// before it, so whatever a padded run wrote past its end is zeroed or written over by the next
/// run.
#[inline(always)]
fn spring_runs(
    runs: &[Run],
    [(a, a_shift), (b, b_shift)]: [(Lanes<'_>, usize); 2],
    (offset, span): (usize, Range<usize>),
    springs: &mut SpringSlices<'_>,
    rest: RestMode,
    tension: &mut [f32],
    breaks: &mut Vec<u32>,
) {
    let mut gap = span.start;
    for &run in runs {
        let at = offset + run.column;
        tension[gap.min(at)..at].fill(0.0);
        let (state, rest_of) = springs.run(run.first, run.len, rest, &mut tension[at..]);
        let len = state.tension.len();
        let (ca, cb) = (run.column + a_shift, run.column + b_shift);
        let ends = Ends::of(a.range(ca..ca + len), b.range(cb..cb + len));
        run_springs(ends, state, rest_of, run.first, run.len, breaks);
        gap = at + run.len;
    }
    if gap < span.end {
        tension[gap..span.end].fill(0.0);
    }
}

/// The horizontal springs of row `r`, from the row's lanes, into `tension` (spring `c` at
/// `c + 1`, zeros around every run over the row's columns).
#[inline(always)]
fn horizontal_springs(
    grid: &GridRows,
    r: usize,
    row: Lanes<'_>,
    springs: &mut SpringSlices<'_>,
    rest: RestMode,
    tension: &mut [f32],
    breaks: &mut Vec<u32>,
) {
    let columns = grid.columns(r);
    let span = (1, columns.start..columns.end + 1);
    let ends = [(row, 1), (row, 2)];
    spring_runs(
        grid.horizontal(r),
        ends,
        span,
        springs,
        rest,
        tension,
        breaks,
    );
}

/// The springs from row `r` up to row `r + 1`, with both rows as lanes (ghost columns
/// included), into `tension` (`2w + 1` values: the `w` verticals, vertical `c` at `c`, then the
/// diagonals, diagonal `j` at `w + 1 + j`; zeros around every run over both rows' columns).
/// Even rows' diagonals lean left.
///
/// Runs shorter than [`CHUNK`] are padded (see [`run_springs`]), so the lanes and `tension`
/// need `CHUNK` values of room past their ends ([`PADDING`]).
#[inline(always)]
pub(super) fn up_springs(
    grid: &GridRows,
    r: usize,
    (row, up): (Lanes<'_>, Lanes<'_>),
    springs: &mut SpringSlices<'_>,
    rest: RestMode,
    tension: &mut [f32],
    breaks: &mut Vec<u32>,
) {
    let w = grid.layout().width;
    let columns = union(grid.columns(r), grid.columns(r + 1));
    let vertical = [(row, 1), (up, 1)];
    let span = (0, columns.clone());
    spring_runs(
        grid.vertical(r),
        vertical,
        span,
        springs,
        rest,
        tension,
        breaks,
    );
    // Diagonal j joins columns (j + 1, j) on even rows, (j, j + 1) on odd ones.
    let diagonal = if r.is_multiple_of(2) {
        [(row, 2), (up, 1)]
    } else {
        [(row, 1), (up, 2)]
    };
    let span = (w + 1, w + columns.start..w + columns.end + 1);
    spring_runs(
        grid.diagonal(r),
        diagonal,
        span,
        springs,
        rest,
        tension,
        breaks,
    );
}

/// The fused step of one band of rows.
pub struct BandStep<'a> {
    pub(super) grid: &'a GridRows,
    pub(super) rows: Range<usize>,
    /// Old positions of every point.
    pub(super) positions: &'a [Vec2],
    /// The band's rows of velocities (updated in place) and of new positions.
    pub(super) velocities: &'a mut [Vec2],
    pub(super) next: &'a mut [Vec2],
    pub(super) masses: &'a [f32],
    pub(super) fixed: &'a [bool],
    /// The band's springs: from its first row's horizontals to its last row's horizontals.
    pub(super) springs: SpringSlices<'a>,
    /// Tensions of the springs from the row below the band to its first row, and from its last
    /// row to the row above it (computed before the bands run), where those rows exist.
    pub(super) below: Option<&'a [f32]>,
    pub(super) above: Option<&'a [f32]>,
    pub(super) rest: RestMode,
    pub(super) scratch: &'a mut BandScratch,
    pub(super) dt: f32,
    pub(super) mu: f32,
    /// Where to write the kinetic energy of each of the band's rows, on a measuring step.
    pub(super) energy: Option<&'a mut [f64]>,
}

super::dispatch_by_cpu!(BandStep);

impl BandStep<'_> {
    /// The job's work, inlined into each instruction-set version.
    #[inline(always)]
    fn run_portable(self) {
        let BandStep {
            grid,
            rows,
            positions,
            velocities,
            next,
            masses,
            fixed,
            mut springs,
            below,
            above,
            rest,
            scratch,
            dt,
            mu,
            mut energy,
        } = self;
        let (w, h) = (grid.layout().width, grid.layout().height);
        let BandScratch {
            lanes,
            tension,
            flags,
            breaks,
            finite,
        } = scratch;
        *finite = true;
        springs.flags = &mut flags[..];
        breaks.clear();
        let band_start = grid.point_range(rows.clone()).start;
        let split = |lanes: &mut [LineAligned; 6], r: usize| {
            let [x, y] = lanes_of(lanes, r % 3);
            split_row(grid, r, positions, x, y);
        };
        if rows.start > 0 {
            split(lanes, rows.start - 1);
        }
        split(lanes, rows.start);
        for r in rows.clone() {
            let has_up = r + 1 < h;
            if has_up {
                split(lanes, r + 1);
            }
            let lane = |r: usize| {
                let s = 2 * (r % 3);
                Lanes {
                    x: &lanes[s][..],
                    y: &lanes[s + 1][..],
                }
            };
            // This row's springs: horizontals, and the ones up to the next row.
            let [t0, t1] = &mut *tension;
            let (mine, previous) = if r.is_multiple_of(2) {
                (t0, &*t1)
            } else {
                (t1, &*t0)
            };
            let row = lane(r);
            horizontal_springs(grid, r, row, &mut springs, rest, mine, breaks);
            let (horizontal, up_buffer) = mine.split_at_mut(w + 1);
            let up_tension: &[f32] = match above {
                _ if !has_up => &[],
                Some(above) if r + 1 == rows.end => above,
                _ => {
                    let rows = (row, lane(r + 1));
                    up_springs(grid, r, rows, &mut springs, rest, up_buffer, breaks);
                    up_buffer
                }
            };
            let down_tension: &[f32] = match below {
                _ if r == 0 => &[],
                Some(below) if r == rows.start => below,
                _ => &previous[w + 1..],
            };
            // This row's points, run by run.
            let mut row_energy = 0.0;
            for run in grid.points(r) {
                let (c, n) = (run.column, run.len);
                let up = has_up.then(|| neighbours(lane(r + 1), up_tension, w, c));
                let down = (r > 0).then(|| neighbours(lane(r - 1), down_tension, w, c));
                let local = run.first - band_start;
                let points = run.first..run.first + n;
                let row_out = RowOut {
                    next: &mut next[local..local + n],
                    velocities: &mut velocities[local..local + n],
                    masses: &masses[points.clone()],
                    fixed: &fixed[points.clone()],
                    dt,
                    mu,
                };
                let (row, horizontal) = (row.range(c..row.x.len()), &horizontal[c..]);
                *finite &= point_row(row, horizontal, up, down, r.is_multiple_of(2), row_out);
                if energy.is_some() {
                    let v = &velocities[local..local + n];
                    row_energy += kinetic_energy(v, &masses[points.clone()], &fixed[points]);
                }
            }
            if let Some(energy) = energy.as_deref_mut() {
                energy[r - rows.start] = row_energy;
            }
        }
        if let RestMode::Uniform(_, next) = rest {
            // The shrink of every spring of the band, as one long fill.
            fill_streaming(springs.rest_lengths, next);
        }
    }
}

impl<'a> Ends<'a> {
    /// Springs from the points of `a` to those of `b`.
    fn of(a: Lanes<'a>, b: Lanes<'a>) -> Self {
        Self {
            ax: a.x,
            ay: a.y,
            bx: b.x,
            by: b.y,
        }
    }
}

/// A neighbour row and the tensions of the verticals and diagonals to it (see
/// [`up_springs`]), as seen from a run of points from column `c`.
fn neighbours<'a>(row: Lanes<'a>, t: &'a [f32], w: usize, c: usize) -> Neighbours<'a> {
    Neighbours {
        row: row.range(c..row.x.len()),
        vertical: &t[c..w],
        diagonal: &t[w + c..2 * w + 1],
    }
}

/// `Σ ½m|v|²` over the free points of one row: in f32 over chunks of 16 points (so the loop
/// vectorizes), in f64 over the chunks.
fn kinetic_energy(velocities: &[Vec2], masses: &[f32], fixed: &[bool]) -> f64 {
    velocities
        .chunks(16)
        .zip(masses.chunks(16).zip(fixed.chunks(16)))
        .map(|(v, (m, held))| {
            let chunk: f32 = v
                .iter()
                .zip(m.iter().zip(held))
                .map(|(v, (&m, &held))| {
                    if held {
                        0.0
                    } else {
                        0.5 * m * v.length_squared()
                    }
                })
                .sum();
            chunk as f64
        })
        .sum()
}

/// Slot `slot` of the lane rows as `[x, y]`.
fn lanes_of(lanes: &mut [LineAligned; 6], slot: usize) -> [&mut [f32]; 2] {
    let (x, y) = lanes[2 * slot..2 * slot + 2].split_at_mut(1);
    [&mut x[0][..], &mut y[0][..]]
}
