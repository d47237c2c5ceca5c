//! The quasistatic scheme: relax to static equilibrium, then break springs one at a time.
//!
//! Each substep of length h applies the exact shrink over h, relaxes the network to
//! equilibrium, and then runs the avalanche rule of lattice fracture models (de Arcangelis,
//! Redner and Herrmann 1985): find the live spring with the largest ε/ε_T; if it is over its
//! limit (ε ≥ ε_T) break only that one and relax again; repeat until no spring is over its
//! limit. Ties go to the lowest spring index, so the order is deterministic.
//!
//! # The solver
//! Relaxation minimises the elastic energy E = Σ ½k(ℓ − L)² over the free points, in f64, by
//! Newton's method: the linear system uses the tangent stiffness with the compressive part of
//! the geometric term clamped at zero, `k[eeᵀ + max(0, 1 − L/ℓ)(I − eeᵀ)]` (positive
//! semi-definite, so every direction is a descent direction), plus a tiny diagonal shift
//! (1e-9·k̄) that keeps fragments with no fixed point (three zero-energy modes) solvable. It is
//! solved by Jacobi-preconditioned conjugate gradients to a relative accuracy tied to how far
//! the residual is from the tolerance (inexact Newton), followed by a backtracking line search
//! on the energy. A solve over 1,000 points or more that Jacobi has not finished in 16
//! iterations goes on with an aggregation multigrid preconditioner (see `multigrid.rs`). The
//! solve is warm-started from the last step's f64 positions (points moved from outside are
//! reloaded).
//!
//! # The local solver
//! With [`EquilibriumSolver::Local`] the relaxation after a break covers only a window: the
//! points within `radius` lattice hops of the broken spring, with the ring of points just
//! outside held still (see `window.rs`), copied into arrays of its own so that its loops run over
//! contiguous memory. When the force left on that ring is above 100 times the tolerance
//! the window doubles its radius and relaxes again. The spring to break next is looked for among
//! the window's springs and those over their limit at the last look, which gives the same choice
//! as a look at every spring, since no other spring's ends moved. Once nothing is over its limit
//! a sweep relaxes the points within four times the largest window radius of every spring the
//! avalanche broke, with the ring just outside held still: the rest of the surface was balanced
//! and has not moved since, so when the force left on that ring is at most half the norm the
//! whole surface's relaxation stops at, the whole surface is balanced. A sweep of over half the
//! surface, or one whose ring is out of balance, gives way to a relaxation of the whole surface.
//! The avalanche goes on if either finds more to break. A window covering the whole surface
//! breaks what the global solver breaks. (The sweep's seeds live in the solver, not in a
//! snapshot: a surface loaded between an avalanche's last window and its sweep relaxes the
//! whole surface instead.)
//!
//! After each shrink the local solver predicts the new equilibrium before relaxing: with the
//! breaks fixed and small strains, the displacement of every tethered point from its anchor grows
//! in proportion to the shrink, so it scales them by the shrink's growth; the relaxation then only
//! corrects the geometric (rotation) terms.
//!
//! # The substrate
//! With a [`Substrate`], each tethered free point adds
//! ½k_s|x − anchor|² to the energy (k_s on the tangent's diagonal), its anchor held still during
//! a relaxation. Slips and detachments are events between relaxations, like breaks: after each
//! relaxation every tether stretched to the detach distance breaks and every anchor held past the
//! friction threshold (by more than [`SLIP_SLACK`]) slides to the slip length behind its point;
//! if any did, the network relaxes again before the next spring may break.
//!
//! The stopping test is the relative force residual
//! `‖F on free points‖ / (k̄ · L̄0 · ε̄ · √N_free) ≤ tolerance` with k̄ the mean stiffness of the
//! live springs, L̄0 the mean initial length, and ε̄ the strain scale
//! `max(min(mean ε_T, (1 − α)/α), 1e-3)` (the smaller of the typical breaking strain and the
//! strain of a fully shrunk spring held at its initial length).

use bevy::math::{DVec2, Vec2};
use bevy::platform::time::Instant;

use super::super::params::{EquilibriumSolver, SimParams, Substrate};
use super::super::periodic::min_image_f64;
use super::super::state::{PointArrays, SpringArrays};
use super::super::substrate::ensure_tethers;
use super::StepInfo;
use super::exact::shrink_exact;
use super::multigrid::{Fine, Multigrid};
use super::window::{Adjacency, CompactWindow, Window};

/// Most Newton iterations of one relaxation.
pub const MAX_NEWTON: u32 = 200;
/// A local solver's window grows while the force left on its held rim is above this many times
/// the tolerance (per rim point, relative to the window's force scale).
const GROW_AT: f64 = 100.0;

/// The local solver's predictor scales displacements by at most this much in one substep (the
/// first shrink of a surface at rest has no displacement to scale).
const MAX_PREDICTION: f64 = 4.0;

/// A linear solve over the whole of a point set of at least this many points that Jacobi has not
/// finished in [`JACOBI_FIRST`] iterations goes on with the multigrid preconditioner (see
/// `multigrid.rs`).
const MULTIGRID_POINTS: usize = 1000;
/// Conjugate-gradient iterations with Jacobi before a solve turns to multigrid: an easy solve
/// (a residual just above the tolerance) is over before multigrid's setup would pay.
const JACOBI_FIRST: u32 = 16;

/// A sweep covers the points within this many times the avalanche's largest window radius of
/// its broken springs: past their windows' held rims, where the force the windows left decays.
const SWEEP_REACH: u32 = 4;
/// A sweep stands for a relaxation of the whole surface when the force left on its held rim is
/// at most this share of the force norm the whole surface's relaxation stops at (the rest of
/// the surface was balanced and has not moved since); otherwise the whole surface relaxes.
const SWEEP_RIM_SHARE: f64 = 0.5;

/// Most halvings of one line search.
const MAX_HALVINGS: u32 = 30;

/// How far past the slip length (relative) a tether may be held before its anchor slides: without
/// this slack each slide would let the next relaxation pull the point a rounding error further and
/// call for another.
pub const SLIP_SLACK: f64 = 1e-5;

/// The tethers a relaxation sees: stiffness, anchors (held still) and which points are tied.
#[derive(Clone, Copy)]
struct Tethers<'a> {
    stiffness: f64,
    anchors: &'a [Vec2],
    tethered: &'a [bool],
    period: Option<DVec2>,
}

impl Tethers<'_> {
    /// Point i's displacement from its anchor at `x` (minimum image when periodic), if tied.
    #[inline]
    fn stretch(&self, i: usize, x: DVec2) -> Option<DVec2> {
        if !self.tethered[i] {
            return None;
        }
        Some(min_image_in(x - self.anchors[i].as_dvec2(), self.period))
    }
}

/// The quasistatic solver's vectors (f64), kept between steps.
#[derive(Clone, Debug, Default)]
pub struct Relaxer {
    x: Vec<DVec2>,
    written: Vec<Vec2>,
    valid: bool,
    g: Vec<DVec2>,
    s: Vec<DVec2>,
    r: Vec<DVec2>,
    z: Vec<DVec2>,
    p: Vec<DVec2>,
    q: Vec<DVec2>,
    trial: Vec<DVec2>,
    g_trial: Vec<DVec2>,
    /// The Jacobi preconditioner, 1/diagonal, zero where a point is held (fixed or halo).
    inv_diag: Vec<DVec2>,
    /// Each point's own term of the tangent: the diagonal shift plus its tether's stiffness.
    own: Vec<f64>,
    /// Per spring, its 2×2 block of the tangent, `k·eeᵀ + k⊥·(I − eeᵀ)`, as (xx, xy, yy); zero
    /// for dead springs.
    blocks: Vec<[f64; 3]>,
    /// The local solver's spring rows and current window.
    adjacency: Adjacency,
    window: Window,
    /// The window copied into arrays of its own, and the relaxer that runs over them.
    compact: CompactWindow,
    window_relax: Option<Box<Relaxer>>,
    /// The springs over their limit at the last look (see `most_overstrained`), and whether
    /// that list still holds (no point moved since but by this solver).
    over: Vec<u32>,
    over_valid: bool,
    /// The local solver's avalanche since the surface was last balanced as a whole: the springs
    /// it broke (the seeds of its windows) and the largest radius one of its windows grew to.
    /// When its windows find nothing more to break, a sweep relaxes the points around all of
    /// them (see [`SWEEP_REACH`]) instead of the whole surface.
    avalanche: Vec<u32>,
    avalanche_reach: u32,
    /// Sweeps that stood for a relaxation of the whole surface, since the solver was made.
    sweeps: u64,
    /// The multigrid preconditioner; whether its aggregates were made in this relaxation (no
    /// spring broke since) and whether its operators are those of the current tangent.
    multigrid: Multigrid,
    multigrid_aggregates: bool,
    multigrid_current: bool,
    /// No CG iteration or Newton step but a call's first starts once the clock has passed this
    /// (see [`RelaxationBudget::deadline`]); what an interrupted relaxation needs to go on is
    /// kept in `resume`, and the window radius it had grown to in `resume_grown`.
    deadline: Option<Instant>,
    resume: Option<Resume>,
    resume_grown: Option<u32>,
}

/// Where an interrupted relaxation stands: its work so far, the energy and force norm at its
/// current iterate, and, when it stopped inside a linear solve, where that solve stands. The
/// vectors (the iterate, the gradient, the CG vectors, the tangent) stay in the [`Relaxer`].
#[derive(Clone, Copy, Debug)]
struct Resume {
    info: RelaxInfo,
    energy: f64,
    g_norm: f64,
    solve: Option<SolveState>,
}

/// An interrupted conjugate-gradient solve: its iterations so far, rᵀz, the norm of the
/// right-hand side, the forcing term, the next direction's β and whether it turned to multigrid.
#[derive(Clone, Copy, Debug)]
struct SolveState {
    it: u32,
    rz: f64,
    g_norm: f64,
    eta: f64,
    beta: Option<f64>,
    multigrid: bool,
}

/// When a relaxation stops, and its regularisation: the residual's scale (see
/// [`residual_scale`]), the relative tolerance, and the diagonal shift that keeps fragments
/// without a fixed point solvable.
#[derive(Clone, Copy, Debug)]
struct Stop {
    scale: f64,
    tolerance: f64,
    shift: f64,
}

/// What one relaxation did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RelaxInfo {
    /// Newton iterations.
    pub iterations: u32,
    /// Conjugate-gradient iterations.
    pub linear_iterations: u32,
    /// Final relative residual.
    pub residual: f64,
    /// Whether the residual reached the tolerance.
    pub converged: bool,
    /// Whether the deadline stopped it before the end (it goes on at the next call): not a
    /// result yet.
    pub interrupted: bool,
}

impl Default for RelaxInfo {
    /// No relaxation yet: nothing run, nothing left unconverged.
    fn default() -> Self {
        Self {
            iterations: 0,
            linear_iterations: 0,
            residual: 0.0,
            converged: true,
            interrupted: false,
        }
    }
}

impl RelaxInfo {
    /// Adds the work of a relaxation run after this one; its result is the later one's.
    fn then(&mut self, later: RelaxInfo) {
        self.iterations += later.iterations;
        self.linear_iterations += later.linear_iterations;
        self.residual = later.residual;
        self.converged = later.converged;
        self.interrupted = later.interrupted;
    }
}

/// The denominator of the relative residual, `k̄ · L̄0 · ε̄ · √N_free` (see the module docs).
pub fn residual_scale(points: &PointArrays, springs: &SpringArrays, params: &SimParams) -> f64 {
    let (mut l0, mut e) = (0.0f64, 0.0f64);
    for i in 0..springs.len() {
        l0 += springs.initial_lengths[i] as f64;
        e += springs.breaking_strain[i] as f64;
    }
    let count = springs.len().max(1) as f64;
    let k = mean_live_stiffness(springs);
    let l0 = if springs.is_empty() { 1.0 } else { l0 / count };
    let alpha = params.alpha as f64;
    let e = (e / count).min((1.0 - alpha) / alpha).max(1e-3);
    let free = points.fixed.iter().filter(|&&f| !f).count().max(1) as f64;
    k * l0 * e * free.sqrt()
}

/// The [`Stop`] of a window at `tolerance`: [`residual_scale`] and the diagonal shift from the
/// stiffness, length and strain scales of the window's own springs (so that a window costs its
/// size), over the `free` points of the whole surface, so that a window stops at the residual
/// norm the whole surface's relaxation stops at.
fn window_stop(
    window: &Window,
    springs: &SpringArrays,
    params: &SimParams,
    free: usize,
    tolerance: f64,
) -> Stop {
    let (mut k, mut l0, mut e) = (0.0f64, 0.0f64, 0.0f64);
    for &i in &window.springs {
        let i = i as usize;
        k += springs.stiffness[i] as f64;
        l0 += springs.initial_lengths[i] as f64;
        e += springs.breaking_strain[i] as f64;
    }
    let (k, l0, e) = match window.springs.len() {
        0 => (1.0, 1.0, 0.0),
        n => (k / n as f64, l0 / n as f64, e / n as f64),
    };
    let alpha = params.alpha as f64;
    let e = e.min((1.0 - alpha) / alpha).max(1e-3);
    Stop {
        scale: k * l0 * e * (free.max(1) as f64).sqrt(),
        tolerance,
        shift: 1e-9 * k,
    }
}

/// `d` reduced to its minimum image when the plane repeats every `period`.
#[inline]
fn min_image_in(d: DVec2, period: Option<DVec2>) -> DVec2 {
    match period {
        Some(p) => min_image_f64(d, p),
        None => d,
    }
}

/// Spring `i`'s ends and vector `x_b − x_a` (its minimum image when the plane repeats every
/// `period`), if it is alive.
#[inline(always)]
fn live_spring(
    springs: &SpringArrays,
    x: &[DVec2],
    i: usize,
    period: Option<DVec2>,
) -> Option<(usize, usize, DVec2)> {
    if !springs.alive[i] {
        return None;
    }
    let [a, b] = springs.ends[i];
    let (a, b) = (a as usize, b as usize);
    Some((a, b, min_image_in(x[b] - x[a], period)))
}

/// The lattice's period in f64, if it is periodic.
#[inline]
fn period_of(springs: &SpringArrays) -> Option<DVec2> {
    springs.period.map(|p| p.as_dvec2())
}

/// A spring's vector `d = x_b − x_a`, reduced to its minimum image on a periodic lattice.
#[inline]
fn wrapped(d: DVec2, springs: &SpringArrays) -> DVec2 {
    min_image_in(d, period_of(springs))
}

/// Runs `$body` with `$points` and `$springs` bound to iterators over the indices of `$region`'s
/// points and springs, one copy of the body for each kind of region. The solver's hot loops are
/// written this way rather than as closures passed to a method like [`Region::each_point`]: a
/// closure called from both of its arms is compiled as a function called once per index, with
/// its sums kept in memory, which made the conjugate-gradient loops several times slower.
macro_rules! over_region {
    ($region:expr, |$points:ident, $springs:ident| $body:block) => {
        match $region {
            Region::All { points, springs } => {
                let ($points, $springs) = (0..points, 0..springs);
                $body
            }
            Region::Window(w) => {
                let $points = w.points.iter().map(|&i| i as usize);
                let $springs = w.springs.iter().map(|&i| i as usize);
                $body
            }
        }
    };
}

/// The per-point work vectors of a [`Relaxer`] (all but the positions `x`), borrowed as
/// written (`work_vectors!(&mut self)`, `work_vectors!(&self)`): the one list that sizing,
/// reserving and counting them go through.
macro_rules! work_vectors {
    (@each [$($borrow:tt)*] $r:ident) => {
        [
            $($borrow)* $r.g,
            $($borrow)* $r.s,
            $($borrow)* $r.r,
            $($borrow)* $r.z,
            $($borrow)* $r.p,
            $($borrow)* $r.q,
            $($borrow)* $r.trial,
            $($borrow)* $r.g_trial,
            $($borrow)* $r.inv_diag,
        ]
    };
    (&mut $r:ident) => {
        work_vectors!(@each [&mut] $r)
    };
    (&$r:ident) => {
        work_vectors!(@each [&] $r)
    };
}

/// Where a relaxation works: the whole surface, or a [`Window`] with its halo held still.
///
/// Over the whole surface the loops run in index order, as they always have; over a window they
/// run over its lists, so a window costs its own size.
#[derive(Clone, Copy)]
enum Region<'a> {
    All { points: usize, springs: usize },
    Window(&'a Window),
}

impl Region<'_> {
    /// Every point the relaxation reads: the free and fixed points it covers and the halo.
    #[inline]
    fn each_point(self, mut f: impl FnMut(usize)) {
        match self {
            Region::All { points, .. } => (0..points).for_each(f),
            Region::Window(w) => w.points.iter().for_each(|&i| f(i as usize)),
        }
    }

    /// The points the relaxation may move (those of them that are not fixed).
    #[inline]
    fn each_inner(self, mut f: impl FnMut(usize)) {
        match self {
            Region::All { points, .. } => (0..points).for_each(f),
            Region::Window(w) => w.points[..w.inner].iter().for_each(|&i| f(i as usize)),
        }
    }

    /// The points held still around a window (none for the whole surface).
    #[inline]
    fn each_halo(self, mut f: impl FnMut(usize)) {
        if let Region::Window(w) = self {
            w.points[w.inner..].iter().for_each(|&i| f(i as usize));
        }
    }

    /// Σ a·b over the region's points.
    #[inline]
    fn dot(self, a: &[DVec2], b: &[DVec2]) -> f64 {
        let mut sum = -0.0;
        over_region!(self, |point_ids, _spring_ids| {
            for i in point_ids {
                sum += a[i].dot(b[i]);
            }
        });
        sum
    }

    /// The free points the relaxation moves.
    fn free(self, fixed: &[bool]) -> u32 {
        let mut n = 0;
        self.each_inner(|i| n += u32::from(!fixed[i]));
        n
    }
}

/// Energy of the region's springs and tethers and gradient (−force) at `x`, the gradient zero on
/// fixed points and on the halo.
fn energy_gradient(
    x: &[DVec2],
    springs: &SpringArrays,
    fixed: &[bool],
    tethers: Option<Tethers>,
    g: &mut [DVec2],
    region: Region,
) -> f64 {
    let period = period_of(springs);
    let mut energy = 0.0;
    over_region!(region, |point_ids, spring_ids| {
        for i in point_ids {
            g[i] = DVec2::ZERO;
        }
        for i in spring_ids {
            let Some((a, b, d)) = live_spring(springs, x, i, period) else {
                continue;
            };
            let l = d.length();
            let stretch = l - springs.rest_lengths[i] as f64;
            let k = springs.stiffness[i] as f64;
            energy += 0.5 * k * stretch * stretch;
            if l > 0.0 {
                let f = d * (k * stretch / l);
                g[b] += f;
                g[a] -= f;
            }
        }
    });
    if let Some(t) = tethers {
        region.each_inner(|i| {
            if let Some(d) = t.stretch(i, x[i]) {
                energy += 0.5 * t.stiffness * d.length_squared();
                g[i] += d * t.stiffness;
            }
        });
    }
    region.each_inner(|i| {
        if fixed[i] {
            g[i] = DVec2::ZERO;
        }
    });
    region.each_halo(|i| g[i] = DVec2::ZERO);
    energy
}

impl Relaxer {
    /// Bytes the solver's vectors hold on the heap.
    pub(crate) fn heap_bytes(&self) -> u64 {
        use crate::model::lattice::heap_bytes;
        let work: u64 = work_vectors!(&self).into_iter().map(heap_bytes).sum();
        work + heap_bytes(&self.x)
            + heap_bytes(&self.written)
            + heap_bytes(&self.own)
            + heap_bytes(&self.blocks)
            + self.adjacency.heap_bytes()
            + self.window.heap_bytes()
            + self.compact.heap_bytes()
            + self.window_relax.as_ref().map_or(0, |r| r.heap_bytes())
            + heap_bytes(&self.over)
            + heap_bytes(&self.avalanche)
            + self.multigrid.heap_bytes()
    }

    /// Forgets the warm start.
    pub fn invalidate(&mut self) {
        self.valid = false;
        self.over_valid = false;
        self.forget_resume();
    }

    /// Drops an interrupted relaxation's state (the next relaxation starts afresh).
    fn forget_resume(&mut self) {
        self.resume = None;
        self.resume_grown = None;
        self.forget_avalanche();
        if let Some(local) = &mut self.window_relax {
            local.resume = None;
        }
    }

    /// Forgets the avalanche's windows: the next relaxation with no window covers the whole
    /// surface.
    fn forget_avalanche(&mut self) {
        self.avalanche.clear();
        self.avalanche_reach = 0;
    }

    /// Sweeps that stood for a relaxation of the whole surface since the solver was made.
    pub(crate) fn sweeps(&self) -> u64 {
        self.sweeps
    }

    /// `true` once the deadline has passed.
    #[inline]
    fn past_deadline(&self) -> bool {
        passed(self.deadline)
    }

    /// The f64 positions the next relaxation starts from, if it has a warm start: those it
    /// last wrote, except where `positions` was changed since (see `load`), which it reloads.
    #[cfg(feature = "serialize")]
    pub(crate) fn warm_start(&self, positions: &[Vec2]) -> Option<Vec<DVec2>> {
        let n = positions.len();
        if !self.valid || self.x.len() != n || self.written.len() != n {
            return None;
        }
        let reload =
            |(&x, (&p, &w)): (&DVec2, (&Vec2, &Vec2))| if p != w { p.as_dvec2() } else { x };
        Some(
            self.x
                .iter()
                .zip(positions.iter().zip(&self.written))
                .map(reload)
                .collect(),
        )
    }

    /// Starts the next relaxation from `x` (one per point of `positions`, the points' current
    /// positions), as if this solver had just written `positions` from it.
    #[cfg(feature = "serialize")]
    pub(crate) fn set_warm_start(&mut self, x: Vec<DVec2>, positions: &[Vec2]) {
        self.x = x;
        self.written.clear();
        self.written.extend_from_slice(positions);
        self.valid = true;
        self.forget_avalanche();
    }

    /// Loads f64 positions: keeps the warm start for points whose f32 position is the one this
    /// solver last wrote.
    fn load(&mut self, points: &PointArrays) {
        let n = points.len();
        if !self.valid || self.x.len() != n {
            self.x.clear();
            self.x.extend(points.positions.iter().map(|p| p.as_dvec2()));
            self.over_valid = false;
            self.forget_resume();
        } else {
            let mut moved = false;
            for i in 0..n {
                if points.positions[i] != self.written[i] {
                    self.x[i] = points.positions[i].as_dvec2();
                    moved = true;
                }
            }
            if moved {
                // Points moved from outside: an interrupted relaxation starts again from there.
                self.over_valid = false;
                self.forget_resume();
            }
        }
        self.resize_work(n);
    }

    /// Sizes the work vectors for `n` points.
    fn resize_work(&mut self, n: usize) {
        for v in work_vectors!(&mut self) {
            v.resize(n, DVec2::ZERO);
        }
        self.own.resize(n, 0.0);
    }

    /// Makes room for windows of up to `points` points and `springs` springs of a lattice of
    /// `lattice_points` (the compact arrays and the window's relaxer), so that later steps do
    /// not allocate.
    fn reserve_windows(&mut self, lattice_points: usize, points: usize, springs: usize) {
        self.compact.reserve(lattice_points, points, springs);
        let local = self.window_relax.get_or_insert_default();
        local.x.reserve(points.saturating_sub(local.x.len()));
        for v in work_vectors!(&mut local) {
            v.reserve(points.saturating_sub(v.len()));
        }
        local.own.reserve(points.saturating_sub(local.own.len()));
        local
            .blocks
            .reserve(springs.saturating_sub(local.blocks.len()));
    }

    /// Relaxes the points of `window`, its halo held still, in the window's own arrays (see
    /// [`CompactWindow`]), and copies them back.
    fn relax_window(
        &mut self,
        window: &Window,
        points: &PointArrays,
        springs: &SpringArrays,
        tethers: Option<Tethers>,
        stop: Stop,
    ) -> RelaxInfo {
        let mut local = self.window_relax.take().unwrap_or_default();
        local.deadline = self.deadline;
        let n = window.points.len();
        // An interrupted relaxation goes on in the arrays it left (nothing changed since).
        if local.resume.is_none() {
            self.compact.copy(window, points, springs);
            local.x.clear();
            local
                .x
                .extend(window.points.iter().map(|&i| self.x[i as usize]));
            local.resize_work(n);
        }
        let c = &self.compact;
        let tethers = tethers.map(|t| Tethers {
            stiffness: t.stiffness,
            anchors: &c.anchors,
            tethered: &c.tethered,
            period: t.period,
        });
        let region = Region::All {
            points: n,
            springs: c.springs.len(),
        };
        let info = local.relax(&c.springs, &c.fixed, tethers, stop, region);
        for (k, &i) in window.points[..window.inner].iter().enumerate() {
            self.x[i as usize] = local.x[k];
        }
        self.window_relax = Some(local);
        info
    }

    /// Writes the f64 positions back (free points), zeroes velocities and forces.
    fn store(&mut self, points: &mut PointArrays) {
        for i in 0..points.len() {
            if !points.fixed[i] {
                points.positions[i] = self.x[i].as_vec2();
                points.velocities[i] = Vec2::ZERO;
            }
            points.forces[i] = Vec2::ZERO;
        }
        self.written.clone_from(&points.positions);
        self.valid = true;
    }

    /// Tangent stiffness (clamped) at `x`, with its Jacobi preconditioner; `shift` on the
    /// diagonal.
    fn tangent(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        shift: f64,
        region: Region,
    ) {
        self.blocks.resize(springs.len(), [0.0; 3]);
        // The diagonal is summed in `inv_diag` and inverted at the end.
        let (own, diag) = (&mut self.own, &mut self.inv_diag);
        region.each_point(|i| {
            own[i] = shift;
            if let Some(t) = tethers
                && t.tethered[i]
            {
                own[i] += t.stiffness;
            }
            diag[i] = DVec2::splat(own[i]);
        });
        let (x, blocks) = (&self.x, &mut self.blocks);
        let period = period_of(springs);
        over_region!(region, |_point_ids, spring_ids| {
            for i in spring_ids {
                blocks[i] = [0.0; 3];
                let Some((a, b, d)) = live_spring(springs, x, i, period) else {
                    continue;
                };
                let l = d.length();
                if l <= 0.0 {
                    continue;
                }
                let e = d / l;
                let k = springs.stiffness[i] as f64;
                let kp = k * (1.0 - springs.rest_lengths[i] as f64 / l).max(0.0);
                let block = [
                    kp + (k - kp) * e.x * e.x,
                    (k - kp) * e.x * e.y,
                    kp + (k - kp) * e.y * e.y,
                ];
                blocks[i] = block;
                let dd = DVec2::new(block[0], block[2]);
                diag[a] += dd;
                diag[b] += dd;
            }
        });
        region.each_inner(|i| {
            diag[i] = if fixed[i] {
                DVec2::ZERO
            } else {
                DVec2::ONE / diag[i]
            };
        });
        region.each_halo(|i| diag[i] = DVec2::ZERO);
        self.multigrid_current = false;
    }

    /// Makes the multigrid preconditioner that of the current tangent: new aggregates once per
    /// relaxation, new operators once per tangent.
    fn prepare_multigrid(&mut self, springs: &SpringArrays) {
        if self.multigrid_current {
            return;
        }
        let inv = &self.inv_diag;
        let held = |i: usize| inv[i] == DVec2::ZERO;
        let fine = Fine {
            ends: &springs.ends,
            blocks: &self.blocks,
            own: &self.own,
            held: &held,
        };
        if self.multigrid_aggregates {
            self.multigrid.update(fine);
        } else {
            self.multigrid.build(fine, self.inv_diag.len());
            self.multigrid_aggregates = true;
        }
        self.multigrid_current = true;
    }

    /// z = M⁻¹ r with the multigrid preconditioner (made by `prepare_multigrid`), and rᵀz.
    fn precondition_multigrid(&mut self, springs: &SpringArrays, region: Region) -> f64 {
        self.multigrid
            .apply(&springs.ends, &self.blocks, &self.r, &mut self.z);
        region.dot(&self.r, &self.z)
    }

    /// q = H p over the region, and pᵀHp. `p` is zero where a point is held (fixed or halo),
    /// where q is not used; with `beta`, p is first updated to z + βp (the conjugate-gradient
    /// direction), in the same pass.
    fn hessian_times(&mut self, springs: &SpringArrays, region: Region, beta: Option<f64>) -> f64 {
        let (p, q, z, own) = (&mut self.p, &mut self.q, &self.z, &self.own);
        let (blocks, ends) = (&self.blocks, &springs.ends);
        let mut pq = -0.0;
        over_region!(region, |point_ids, spring_ids| {
            for i in point_ids {
                if let Some(beta) = beta {
                    p[i] = z[i] + p[i] * beta;
                }
                q[i] = p[i] * own[i];
                pq += q[i].dot(p[i]);
            }
            for i in spring_ids {
                let [a, b] = ends[i];
                let (a, b) = (a as usize, b as usize);
                let [xx, xy, yy] = blocks[i];
                let dv = p[b] - p[a];
                let f = DVec2::new(xx * dv.x + xy * dv.y, xy * dv.x + yy * dv.y);
                q[b] += f;
                q[a] -= f;
                pq += f.dot(dv);
            }
        });
        pq
    }

    /// Solves H s = −g to ‖r‖ ≤ eta·‖g‖ by preconditioned CG; returns iterations.
    ///
    /// Each iteration makes three passes: the direction and H p (with pᵀHp) in
    /// `hessian_times`, then the step, the residual, the preconditioned residual and their
    /// products in one pass over the points. A large solve that Jacobi has not finished in
    /// [`JACOBI_FIRST`] iterations restarts from where it is with multigrid, whose V-cycle then
    /// gives the preconditioned residual.
    ///
    /// Once the deadline has passed it stops before its next iteration (after at least one in
    /// this call) and returns `Err` with where it stands; given that back as `resume`, with the
    /// vectors untouched, it goes on exactly as if it had not stopped.
    fn solve(
        &mut self,
        springs: &SpringArrays,
        eta: f64,
        max: u32,
        region: Region,
        resume: Option<SolveState>,
    ) -> Result<u32, SolveState> {
        let mut rz = -0.0;
        let mut g_norm = -0.0;
        if resume.is_none() {
            let (s, r, z, p, g, inv) = (
                &mut self.s,
                &mut self.r,
                &mut self.z,
                &mut self.p,
                &self.g,
                &self.inv_diag,
            );
            over_region!(region, |point_ids, _spring_ids| {
                for i in point_ids {
                    s[i] = DVec2::ZERO;
                    r[i] = -g[i];
                    z[i] = r[i] * inv[i];
                    p[i] = z[i];
                    rz += r[i].dot(z[i]);
                    g_norm += g[i].dot(g[i]);
                }
            });
        }
        let may_switch = match region {
            Region::All { points, .. } => points >= MULTIGRID_POINTS,
            Region::Window(_) => false,
        };
        let (mut multigrid, mut beta, mut it, g_norm) = match resume {
            Some(state) => {
                rz = state.rz;
                (state.multigrid, state.beta, state.it, state.g_norm)
            }
            None => (false, None, 0, g_norm.sqrt()),
        };
        let first = it;
        while it < max {
            if it > first && self.past_deadline() {
                return Err(SolveState {
                    it,
                    rz,
                    g_norm,
                    eta,
                    beta,
                    multigrid,
                });
            }
            it += 1;
            let pq = self.hessian_times(springs, region, beta);
            if pq <= 0.0 || !pq.is_finite() {
                break;
            }
            let a = rz / pq;
            let (s, r, z, p, q, inv) = (
                &mut self.s,
                &mut self.r,
                &mut self.z,
                &self.p,
                &self.q,
                &self.inv_diag,
            );
            let (mut rr, mut rz_new) = (-0.0, -0.0);
            over_region!(region, |point_ids, _spring_ids| {
                for i in point_ids {
                    s[i] += p[i] * a;
                    // Held points keep a zero residual: H p is not used there.
                    if inv[i] != DVec2::ZERO {
                        r[i] -= q[i] * a;
                    }
                    z[i] = r[i] * inv[i];
                    rr += r[i].dot(r[i]);
                    rz_new += r[i].dot(z[i]);
                }
            });
            if rr.sqrt() <= eta * g_norm {
                break;
            }
            if multigrid {
                rz_new = self.precondition_multigrid(springs, region);
            } else if may_switch && it == JACOBI_FIRST {
                // Restart from here with multigrid: the next direction is its z.
                self.prepare_multigrid(springs);
                multigrid = true;
                rz = self.precondition_multigrid(springs, region);
                beta = Some(0.0);
                continue;
            }
            beta = Some(rz_new / rz);
            rz = rz_new;
        }
        if region.dot(&self.s, &self.g) >= 0.0 {
            // No descent (should not happen with a PSD matrix): steepest descent instead.
            let (s, g, inv) = (&mut self.s, &self.g, &self.inv_diag);
            region.each_point(|i| s[i] = -g[i] * inv[i]);
        }
        Ok(it)
    }

    /// Relaxes `self.x` over `region` until the residual relative to `stop.scale` is at most
    /// `stop.tolerance`.
    fn relax(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        stop: Stop,
        region: Region,
    ) -> RelaxInfo {
        let Stop {
            scale,
            tolerance,
            shift,
        } = stop;
        let free = region.free(fixed);
        let max_cg = 200 + 4 * free;
        let (mut info, mut energy, mut g_norm, mut in_solve) = match self.resume.take() {
            // Interrupted by the deadline: on from where it stopped, its vectors as it left them.
            Some(resume) => (resume.info, resume.energy, resume.g_norm, resume.solve),
            None => {
                // Springs broke since the last relaxation: the multigrid aggregates are made anew.
                self.multigrid_aggregates = false;
                let info = RelaxInfo {
                    converged: false,
                    ..RelaxInfo::default()
                };
                let energy = energy_gradient(&self.x, springs, fixed, tethers, &mut self.g, region);
                (info, energy, region.dot(&self.g, &self.g).sqrt(), None)
            }
        };
        let mut stepped = false;
        loop {
            if in_solve.is_none() {
                info.residual = g_norm / scale;
                if info.residual <= tolerance || !info.residual.is_finite() {
                    info.converged = info.residual <= tolerance;
                    return info;
                }
                if info.iterations >= MAX_NEWTON {
                    return info;
                }
                if stepped && self.past_deadline() {
                    self.resume = Some(Resume {
                        info,
                        energy,
                        g_norm,
                        solve: None,
                    });
                    return RelaxInfo {
                        interrupted: true,
                        ..info
                    };
                }
                info.iterations += 1;
                self.tangent(springs, fixed, tethers, shift, region);
            }
            let eta = match in_solve {
                Some(state) => state.eta,
                None => (0.3 * tolerance / info.residual).clamp(1e-6, 0.1),
            };
            match self.solve(springs, eta, max_cg, region, in_solve.take()) {
                Ok(iterations) => info.linear_iterations += iterations,
                Err(state) => {
                    self.resume = Some(Resume {
                        info,
                        energy,
                        g_norm,
                        solve: Some(state),
                    });
                    return RelaxInfo {
                        interrupted: true,
                        ..info
                    };
                }
            }
            stepped = true;
            let slope = region.dot(&self.s, &self.g);
            let mut step = 1.0;
            let mut accepted = false;
            for _ in 0..MAX_HALVINGS {
                let (trial, x, s) = (&mut self.trial, &self.x, &self.s);
                region.each_point(|i| trial[i] = x[i] + s[i] * step);
                let e_trial = energy_gradient(
                    &self.trial,
                    springs,
                    fixed,
                    tethers,
                    &mut self.g_trial,
                    region,
                );
                let g_trial = region.dot(&self.g_trial, &self.g_trial).sqrt();
                let armijo = e_trial <= energy + 1e-4 * step * slope;
                // Near the minimum the energy change drowns in rounding: then accept any step
                // that lowers the force residual.
                let flat = (e_trial - energy).abs() <= 1e-12 * energy.abs() && g_trial < g_norm;
                if e_trial.is_finite() && (armijo || flat) {
                    match region {
                        Region::All { .. } => {
                            std::mem::swap(&mut self.x, &mut self.trial);
                            std::mem::swap(&mut self.g, &mut self.g_trial);
                        }
                        // Outside a window `trial` and `g_trial` are stale: copy the window.
                        Region::Window(_) => {
                            let (x, trial) = (&mut self.x, &self.trial);
                            let (g, g_trial) = (&mut self.g, &self.g_trial);
                            region.each_point(|i| {
                                x[i] = trial[i];
                                g[i] = g_trial[i];
                            });
                        }
                    }
                    energy = e_trial;
                    g_norm = g_trial;
                    accepted = true;
                    break;
                }
                step *= 0.5;
            }
            if !accepted {
                return info;
            }
        }
    }

    /// The substrate's events at `self.x`: breaks every tether stretched to the detach distance
    /// and slides every anchor held more than [`SLIP_SLACK`] past the slip length to that length
    /// behind its point. Returns whether any tether changed.
    fn settle_tethers(
        &self,
        points: &mut PointArrays,
        substrate: &Substrate,
        period: Option<DVec2>,
        region: Region,
    ) -> bool {
        let ks = substrate.stiffness as f64;
        let slip_length = substrate.slip_force as f64 / ks;
        let detach = substrate.detach_distance as f64;
        let mut changed = false;
        region.each_inner(|i| {
            if !points.tethered[i] || points.fixed[i] {
                return;
            }
            let d = min_image_in(self.x[i] - points.anchors[i].as_dvec2(), period);
            let l = d.length();
            if l >= detach {
                points.tethered[i] = false;
                changed = true;
            } else if l > slip_length * (1.0 + SLIP_SLACK) {
                points.anchors[i] = (self.x[i] - d * (slip_length / l)).as_vec2();
                changed = true;
            }
        });
        changed
    }

    /// ‖force‖ over a window's halo (its free points), from every spring and tether there: what
    /// holding the halo still left unbalanced; and how many free points the halo has.
    fn halo_residual(
        &self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        window: &Window,
    ) -> (f64, usize) {
        let period = period_of(springs);
        let (mut sum, mut count) = (0.0, 0);
        for &h in &window.points[window.inner..] {
            let h = h as usize;
            if fixed[h] {
                continue;
            }
            let mut f = DVec2::ZERO;
            for &s in self.adjacency.of(h) {
                let s = s as usize;
                let Some((a, _, d)) = live_spring(springs, &self.x, s, period) else {
                    continue;
                };
                let l = d.length();
                if l > 0.0 {
                    let k = springs.stiffness[s] as f64;
                    let pull = d * (k * (l - springs.rest_lengths[s] as f64) / l);
                    f += if a == h { pull } else { -pull };
                }
            }
            if let Some(t) = tethers
                && let Some(d) = t.stretch(h, self.x[h])
            {
                f -= d * t.stiffness;
            }
            sum += f.length_squared();
            count += 1;
        }
        (sum.sqrt(), count)
    }

    /// The local solver's predictor after a shrink: scales each tethered free point's
    /// displacement from its anchor by `ratio`, the growth of the shrink that loads the
    /// network. In small-strain elasticity with the breaks fixed, the equilibrium displacement
    /// is proportional to the shrink, so this is the next equilibrium up to the geometric
    /// (large-rotation) terms, and the relaxation after it has little left to do.
    fn predict(&mut self, points: &PointArrays, period: Option<DVec2>, ratio: f64) {
        for i in 0..self.x.len() {
            if points.fixed[i] || !points.tethered[i] {
                continue;
            }
            let anchor = points.anchors[i].as_dvec2();
            let d = min_image_in(self.x[i] - anchor, period);
            self.x[i] = anchor + d * ratio;
        }
        self.over_valid = false;
    }

    /// How far spring `i` is over its limit at `self.x` (ε/ε_T, infinite for ε_T = 0), if it is
    /// (ε ≥ ε_T).
    #[inline]
    fn overstrain(&self, springs: &SpringArrays, i: usize) -> Option<f64> {
        let [a, b] = springs.ends[i];
        let l = wrapped(self.x[b as usize] - self.x[a as usize], springs).length();
        let rest = springs.rest_lengths[i] as f64;
        let strain = (l - rest) / rest;
        let limit = springs.breaking_strain[i] as f64;
        if strain < limit {
            return None;
        }
        Some(if limit > 0.0 {
            strain / limit
        } else {
            f64::INFINITY
        })
    }

    /// The live spring most over its limit at `self.x` (largest ε/ε_T among those with
    /// ε ≥ ε_T, the lowest index among equals), if any. Over the whole surface it looks at every
    /// spring and remembers all that are over; after a window it looks only at the window's
    /// springs and those remembered, since no other spring's ends moved.
    fn most_overstrained(
        &mut self,
        springs: &SpringArrays,
        region: Region,
        remember: bool,
    ) -> Option<usize> {
        let mut over = std::mem::take(&mut self.over);
        let mut best: Option<(usize, f64)> = None;
        let region = match region {
            Region::Window(_) if !self.over_valid => Region::All {
                points: self.x.len(),
                springs: springs.len(),
            },
            region => region,
        };
        let consider = |i: usize, best: &mut Option<(usize, f64)>| {
            let key = self.overstrain(springs, i)?;
            if best.is_none_or(|(b, k)| key > k || (key == k && i < b)) {
                *best = Some((i, key));
            }
            Some(())
        };
        match region {
            Region::All { .. } => {
                over.clear();
                for i in 0..springs.len() {
                    if springs.alive[i] && consider(i, &mut best).is_some() && remember {
                        over.push(i as u32);
                    }
                }
            }
            Region::Window(w) => {
                // Remembered springs outside the window (those inside are looked at below).
                over.retain(|&i| {
                    springs.alive[i as usize]
                        && w.springs.binary_search(&i).is_err()
                        && consider(i as usize, &mut best).is_some()
                });
                for &i in &w.springs {
                    if springs.alive[i as usize] && consider(i as usize, &mut best).is_some() {
                        over.push(i);
                    }
                }
            }
        }
        self.over = over;
        self.over_valid |= remember && matches!(region, Region::All { .. });
        best.map(|(i, _)| i)
    }
}

/// Where a quasistatic step that ran out of relaxations stopped, to go on from there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pending {
    /// Substeps still to finish, the current one included.
    pub substeps_left: u32,
    /// `true` when the current substep has shrunk and is in its avalanche (relax, break one,
    /// relax again): it goes on with a relaxation, not a shrink.
    pub in_avalanche: bool,
    /// [`EquilibriumSolver::Local`]: the spring whose break the next relaxation relaxes around;
    /// `None` when it relaxes the whole surface.
    pub window_around: Option<u32>,
}

/// `e^(−s·Δt/n)` for one of `n` substeps (0 counts as 1): the `factor` of
/// [`shrink_exact`] in [`steps`].
pub fn shrink_factor(params: &SimParams, n: u32) -> f32 {
    (-params.shrink_rate * params.dt / n.max(1) as f32).exp()
}

/// How much work one call of [`steps`] may do: at most `relaxations` relaxations, and nothing
/// after `deadline` but one conjugate-gradient iteration, so that every call moves the step on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RelaxationBudget {
    /// Most relaxations of the call (0 counts as 1).
    pub relaxations: u32,
    /// Once the clock has passed this, the call stops before its next relaxation, Newton step
    /// or conjugate-gradient iteration (having run at least one of the last), keeping what the
    /// interrupted relaxation needs to go on at the next call exactly as if it had not stopped.
    pub deadline: Option<Instant>,
}

impl RelaxationBudget {
    /// `true` when a call that has run `ran` relaxations of `self.relaxations` may not run
    /// another.
    fn spent(&self, ran: u32) -> bool {
        ran >= self.relaxations.max(1) || (ran > 0 && passed(self.deadline))
    }
}

/// `true` when there is a deadline and the clock has passed it.
#[inline]
fn passed(deadline: Option<Instant>) -> bool {
    deadline.is_some_and(|d| Instant::now() >= d)
}

/// `n` substeps of Δt/n of the quasistatic scheme at the given relative `tolerance`, running the
/// relaxations `budget` allows (at least one).
///
/// Returns `true` when the step is complete. Otherwise `pending` says where it stopped (the
/// state is the one after the last relaxation, written to `points`), and the next call goes on
/// from there, whatever `n` it is given: the result after the step completes is the same,
/// bit for bit, however the relaxations were split between calls, provided nothing changes the
/// state in between.
#[allow(clippy::too_many_arguments)]
pub fn steps(
    points: &mut PointArrays,
    springs: &mut SpringArrays,
    params: &SimParams,
    tolerance: f32,
    n: u32,
    relax: &mut Relaxer,
    broken: &mut Vec<u32>,
    info: &mut StepInfo,
    budget: RelaxationBudget,
    pending: &mut Option<Pending>,
) -> bool {
    let n = n.max(1);
    let factor = shrink_factor(params, n);
    let substrate = params.substrate.is_active().then_some(&params.substrate);
    if substrate.is_some() {
        ensure_tethers(points);
    }
    let period = period_of(springs);
    relax.load(points);
    if pending.is_none() {
        // A new step: nothing interrupted to go on with.
        relax.forget_resume();
    }
    relax.deadline = budget.deadline;
    let tolerance = tolerance as f64;
    let mut worst = 0.0f64;
    let radius = match params.solver {
        EquilibriumSolver::Global => None,
        EquilibriumSolver::Local { radius } => Some(radius),
    };
    let compact_points = points.len() / 2;
    if radius.is_some() {
        relax.adjacency.update(points.len(), springs);
        // Room for the largest window and every spring over its limit, so that later steps do
        // not allocate.
        relax.window.reserve(points.len(), springs.len());
        relax.reserve_windows(points.len(), compact_points, springs.len());
        for list in [&mut relax.over, &mut relax.avalanche] {
            list.reserve(springs.len().saturating_sub(list.len()));
        }
    }
    // The local solver's windows stop at the whole surface's residual norm (see `window_stop`).
    // Windows of up to half the surface relax in arrays of their own.
    let free = radius.map_or(0, |_| points.fixed.iter().filter(|&&f| !f).count());
    let mut at = pending.take().unwrap_or(Pending {
        substeps_left: n,
        in_avalanche: false,
        window_around: None,
    });
    let mut ran = 0u32;
    let all = Region::All {
        points: points.len(),
        springs: springs.len(),
    };
    let complete = 'substeps: loop {
        if at.substeps_left == 0 {
            break true;
        }
        if !at.in_avalanche {
            // Only the local solver predicts, and only on a substrate (its anchors are the
            // reference the displacements are scaled from).
            let predicts = radius.is_some() && substrate.is_some();
            let before = if predicts {
                shrink_amount(springs)
            } else {
                0.0
            };
            shrink_exact(springs, factor);
            if predicts && before > 0.0 {
                let ratio = shrink_amount(springs) / before;
                if ratio.is_finite() && ratio > 0.0 {
                    relax.predict(points, period, ratio.min(MAX_PREDICTION));
                }
            }
            at.in_avalanche = true;
            at.window_around = None;
            // The shrink moved every point's balance: the next relaxation covers the surface.
            relax.forget_avalanche();
        }
        loop {
            if budget.spent(ran) {
                break 'substeps false;
            }
            ran += 1;
            let tethers = substrate.map(|sub| Tethers {
                stiffness: sub.stiffness as f64,
                anchors: &points.anchors,
                tethered: &points.tethered,
                period,
            });
            // A window relaxes around the last break; once the windows find nothing to break, a
            // sweep around all of the avalanche's breaks; the whole surface otherwise.
            let seed = at.window_around.filter(|&s| (s as usize) < springs.len());
            let sweep_radius = (radius.is_some() && seed.is_none() && !relax.avalanche.is_empty())
                .then(|| SWEEP_REACH.saturating_mul(relax.avalanche_reach));
            // A relaxation the deadline interrupted goes on in the window it had grown to.
            let resumed_radius = relax.resume_grown.take();
            let mut window = match (radius, seed, sweep_radius) {
                (Some(radius), Some(seed), _) => {
                    let mut window = std::mem::take(&mut relax.window);
                    // An interrupted relaxation's window is the one kept from the last call.
                    if resumed_radius.is_none() {
                        window.gather(&relax.adjacency, springs, seed as usize, radius);
                    }
                    Some(window)
                }
                (Some(_), None, Some(sweep)) => {
                    let mut window = std::mem::take(&mut relax.window);
                    if resumed_radius.is_none() {
                        window.gather_around(&relax.adjacency, springs, &relax.avalanche, sweep);
                    }
                    if window.points.len() <= compact_points {
                        Some(window)
                    } else {
                        // Over half the surface: the whole surface relaxes instead, for about
                        // the same cost and no rim to balance.
                        relax.window = window;
                        relax.forget_avalanche();
                        None
                    }
                }
                _ => None,
            };
            // The work of the relaxations that ended (an interrupted one reports it all when
            // it ends).
            let mut r = RelaxInfo::default();
            let mut interrupted = false;
            // A sweep that left its rim out of balance: the whole surface relaxes next.
            let mut sweep_unbalanced = false;
            match (window.as_mut(), seed, radius) {
                (Some(w), Some(seed), Some(radius)) => {
                    let mut grown = resumed_radius.unwrap_or(radius);
                    loop {
                        let stop = window_stop(w, springs, params, free, tolerance);
                        // Up to half the surface in arrays of its own; larger in place.
                        let relaxed = if w.points.len() <= compact_points {
                            relax.relax_window(w, points, springs, tethers, stop)
                        } else {
                            relax.relax(springs, &points.fixed, tethers, stop, Region::Window(w))
                        };
                        if relaxed.interrupted {
                            relax.resume_grown = Some(grown);
                            interrupted = true;
                            break;
                        }
                        r.then(relaxed);
                        // A window whose held rim is left out of balance grows, until the rim
                        // balances or the window covers the surface.
                        let (rim, count) = relax.halo_residual(springs, &points.fixed, tethers, w);
                        let unit = stop.scale / (free as f64).sqrt();
                        if count == 0 || rim <= GROW_AT * tolerance * unit * (count as f64).sqrt() {
                            break;
                        }
                        grown = grown.saturating_mul(2);
                        w.gather(&relax.adjacency, springs, seed as usize, grown);
                    }
                    relax.avalanche_reach = relax.avalanche_reach.max(grown);
                }
                (Some(w), None, Some(_)) => {
                    let stop = window_stop(w, springs, params, free, tolerance);
                    let relaxed = relax.relax_window(w, points, springs, tethers, stop);
                    if relaxed.interrupted {
                        relax.resume_grown = sweep_radius;
                        interrupted = true;
                    } else {
                        r = relaxed;
                        // The rest of the surface was balanced and has not moved: with the
                        // sweep's rim balanced too, so is the whole surface. If not, the whole
                        // surface relaxes next.
                        let (rim, _) = relax.halo_residual(springs, &points.fixed, tethers, w);
                        let balanced = rim <= SWEEP_RIM_SHARE * tolerance * stop.scale;
                        relax.forget_avalanche();
                        relax.sweeps += u64::from(balanced);
                        sweep_unbalanced = !balanced;
                    }
                }
                _ => {
                    let stop = Stop {
                        scale: residual_scale(points, springs, params),
                        tolerance,
                        shift: 1e-9 * mean_live_stiffness(springs),
                    };
                    let relaxed = relax.relax(springs, &points.fixed, tethers, stop, all);
                    interrupted = relaxed.interrupted;
                    if !interrupted {
                        r = relaxed;
                    }
                }
            }
            if interrupted {
                // The deadline passed inside a relaxation: it goes on at the next call.
                info.iterations += r.iterations;
                info.linear_iterations += r.linear_iterations;
                if let Some(window) = window {
                    relax.window = window;
                }
                break 'substeps false;
            }
            let region = window.as_ref().map_or(all, Region::Window);
            info.relaxations += 1;
            info.iterations += r.iterations;
            info.linear_iterations += r.linear_iterations;
            info.converged &= r.converged;
            worst = worst.max(r.residual);
            if sweep_unbalanced {
                if let Some(window) = window {
                    relax.window = window;
                }
                continue;
            }
            let settled =
                substrate.is_some_and(|sub| relax.settle_tethers(points, sub, period, region));
            let most =
                (!settled).then(|| relax.most_overstrained(springs, region, radius.is_some()));
            if let Some(window) = window {
                relax.window = window;
            }
            let Some(most) = most else { continue };
            match most {
                Some(i) => {
                    springs.alive[i] = false;
                    springs.broken += 1;
                    broken.push(i as u32);
                    at.window_around = radius.map(|_| i as u32);
                    if radius.is_some() {
                        relax.avalanche.push(i as u32);
                    }
                }
                // After windows, a sweep around them (or the whole surface) once more: it may
                // find more to break.
                None if at.window_around.is_some() => at.window_around = None,
                None => break,
            }
        }
        at = Pending {
            substeps_left: at.substeps_left - 1,
            in_avalanche: false,
            window_around: None,
        };
    };
    if !complete {
        *pending = Some(at);
    }
    relax.store(points);
    info.residual = Some(worst as f32);
    complete
}

/// How much the live springs have shrunk, Σ (L0 − L): what loads the network.
fn shrink_amount(springs: &SpringArrays) -> f64 {
    let mut sum = 0.0f64;
    for i in 0..springs.len() {
        if springs.alive[i] {
            sum += springs.initial_lengths[i] as f64 - springs.rest_lengths[i] as f64;
        }
    }
    sum
}

/// Mean stiffness of the live springs (1 when none is alive).
fn mean_live_stiffness(springs: &SpringArrays) -> f64 {
    let (mut k, mut live) = (0.0f64, 0usize);
    for i in 0..springs.len() {
        if springs.alive[i] {
            k += springs.stiffness[i] as f64;
            live += 1;
        }
    }
    if live > 0 { k / live as f64 } else { 1.0 }
}
