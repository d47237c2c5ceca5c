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
//! on the energy. The solve is warm-started from the last step's f64 positions (points moved
//! from outside are reloaded).
//!
//! # The local solver
//! With [`EquilibriumSolver::Local`] the relaxation after a break covers only a window: the
//! points within `radius` lattice hops of the broken spring, with the ring of points just
//! outside held still (see `window.rs`). When the force left on that ring is above ten times the
//! tolerance the window doubles its radius and relaxes again. The spring to break next is looked
//! for among the window's springs and those over their limit at the last look, which gives the
//! same choice as a look at every spring, since no other spring's ends moved. Once nothing is
//! over its limit the whole surface is relaxed, and the avalanche goes on if that finds more.
//! A window covering the whole surface breaks what the global solver breaks.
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

use super::super::params::{EquilibriumSolver, SimParams, Substrate};
use super::super::periodic::min_image_f64;
use super::super::state::{PointArrays, SpringArrays};
use super::super::substrate::ensure_tethers;
use super::StepInfo;
use super::exact::shrink_exact;
use super::window::{Adjacency, Window};

/// Most Newton iterations of one relaxation.
pub const MAX_NEWTON: u32 = 200;
/// A local solver's window grows while the force left on its held rim is above this many times
/// the tolerance (per rim point, relative to the window's force scale).
const GROW_AT: f64 = 100.0;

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
    diag: Vec<DVec2>,
    dir: Vec<DVec2>,
    k_along: Vec<f64>,
    k_perp: Vec<f64>,
    /// The local solver's spring rows and current window.
    adjacency: Adjacency,
    window: Window,
    /// The springs over their limit at the last look (see `most_overstrained`), and whether
    /// that list still holds (no point moved since but by this solver).
    over: Vec<u32>,
    over_valid: bool,
}

/// What one relaxation did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RelaxInfo {
    /// Newton iterations.
    pub iterations: u32,
    /// Conjugate-gradient iterations.
    pub linear_iterations: u32,
    /// Final relative residual.
    pub residual: f64,
    /// Whether the residual reached the tolerance.
    pub converged: bool,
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

/// [`residual_scale`] and the diagonal shift of a window: the stiffness, length and strain
/// scales from the window's own springs (so that a window costs its size), over the `free`
/// points of the whole surface, so that a window stops at the residual norm the whole
/// surface's relaxation stops at.
fn window_scale(
    window: &Window,
    springs: &SpringArrays,
    params: &SimParams,
    free: usize,
) -> (f64, f64) {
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
    (k * l0 * e * (free.max(1) as f64).sqrt(), 1e-9 * k)
}

/// `d` reduced to its minimum image when the plane repeats every `period`.
#[inline]
fn min_image_in(d: DVec2, period: Option<DVec2>) -> DVec2 {
    match period {
        Some(p) => min_image_f64(d, p),
        None => d,
    }
}

/// A spring's vector `d = x_b − x_a`, reduced to its minimum image on a periodic lattice.
#[inline]
fn wrapped(d: DVec2, springs: &SpringArrays) -> DVec2 {
    min_image_in(d, springs.period.map(|p| p.as_dvec2()))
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

    /// The springs the relaxation sees (a window lists only live ones).
    #[inline]
    fn each_spring(self, mut f: impl FnMut(usize)) {
        match self {
            Region::All { springs, .. } => (0..springs).for_each(f),
            Region::Window(w) => w.springs.iter().for_each(|&i| f(i as usize)),
        }
    }

    /// Σ a·b over the region's points.
    #[inline]
    fn dot(self, a: &[DVec2], b: &[DVec2]) -> f64 {
        let mut sum = -0.0;
        self.each_point(|i| sum += a[i].dot(b[i]));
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
    region.each_point(|i| g[i] = DVec2::ZERO);
    let mut energy = 0.0;
    region.each_spring(|i| {
        if !springs.alive[i] {
            return;
        }
        let [a, b] = springs.ends[i];
        let (a, b) = (a as usize, b as usize);
        let d = wrapped(x[b] - x[a], springs);
        let l = d.length();
        let stretch = l - springs.rest_lengths[i] as f64;
        let k = springs.stiffness[i] as f64;
        energy += 0.5 * k * stretch * stretch;
        if l > 0.0 {
            let f = d * (k * stretch / l);
            g[b] += f;
            g[a] -= f;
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
        let points: u64 = [
            &self.x,
            &self.g,
            &self.s,
            &self.r,
            &self.z,
            &self.p,
            &self.q,
            &self.trial,
            &self.g_trial,
            &self.diag,
            &self.dir,
        ]
        .into_iter()
        .map(heap_bytes)
        .sum();
        points
            + heap_bytes(&self.written)
            + heap_bytes(&self.k_along)
            + heap_bytes(&self.k_perp)
            + self.adjacency.heap_bytes()
            + self.window.heap_bytes()
            + heap_bytes(&self.over)
    }

    /// Forgets the warm start.
    pub fn invalidate(&mut self) {
        self.valid = false;
        self.over_valid = false;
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
    }

    /// Loads f64 positions: keeps the warm start for points whose f32 position is the one this
    /// solver last wrote.
    fn load(&mut self, points: &PointArrays) {
        let n = points.len();
        if !self.valid || self.x.len() != n {
            self.x.clear();
            self.x.extend(points.positions.iter().map(|p| p.as_dvec2()));
            self.over_valid = false;
        } else {
            for i in 0..n {
                if points.positions[i] != self.written[i] {
                    self.x[i] = points.positions[i].as_dvec2();
                    self.over_valid = false;
                }
            }
        }
        for v in [
            &mut self.g,
            &mut self.s,
            &mut self.r,
            &mut self.z,
            &mut self.p,
            &mut self.q,
            &mut self.trial,
            &mut self.g_trial,
            &mut self.diag,
        ] {
            v.resize(n, DVec2::ZERO);
        }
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

    /// Tangent stiffness (clamped) at `x`, with Jacobi diagonal; `shift` on the diagonal.
    fn tangent(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        shift: f64,
        region: Region,
    ) {
        let s = springs.len();
        self.dir.resize(s, DVec2::ZERO);
        self.k_along.resize(s, 0.0);
        self.k_perp.resize(s, 0.0);
        let diag = &mut self.diag;
        region.each_point(|i| diag[i] = DVec2::splat(shift));
        if let Some(t) = tethers {
            region.each_inner(|i| {
                if t.tethered[i] {
                    diag[i] += DVec2::splat(t.stiffness);
                }
            });
        }
        let (x, dir, k_along, k_perp) =
            (&self.x, &mut self.dir, &mut self.k_along, &mut self.k_perp);
        region.each_spring(|i| {
            k_along[i] = 0.0;
            k_perp[i] = 0.0;
            if !springs.alive[i] {
                return;
            }
            let [a, b] = springs.ends[i];
            let (a, b) = (a as usize, b as usize);
            let d = wrapped(x[b] - x[a], springs);
            let l = d.length();
            if l <= 0.0 {
                return;
            }
            let e = d / l;
            let k = springs.stiffness[i] as f64;
            let kp = k * (1.0 - springs.rest_lengths[i] as f64 / l).max(0.0);
            dir[i] = e;
            k_along[i] = k;
            k_perp[i] = kp;
            let dd = DVec2::new(
                k * e.x * e.x + kp * (1.0 - e.x * e.x),
                k * e.y * e.y + kp * (1.0 - e.y * e.y),
            );
            diag[a] += dd;
            diag[b] += dd;
        });
        region.each_inner(|i| {
            if fixed[i] {
                diag[i] = DVec2::ONE;
            }
        });
        region.each_halo(|i| diag[i] = DVec2::ONE);
    }

    /// q = H p (free points only; p is zero on fixed points and on the halo).
    fn hessian_times(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        shift: f64,
        region: Region,
    ) {
        let (p, q) = (&self.p, &mut self.q);
        region.each_point(|i| q[i] = p[i] * shift);
        if let Some(t) = tethers {
            region.each_inner(|i| {
                if t.tethered[i] {
                    q[i] += p[i] * t.stiffness;
                }
            });
        }
        let (dir, k_along, k_perp) = (&self.dir, &self.k_along, &self.k_perp);
        region.each_spring(|i| {
            let k = k_along[i];
            if k == 0.0 {
                return;
            }
            let [a, b] = springs.ends[i];
            let (a, b) = (a as usize, b as usize);
            let e = dir[i];
            let dv = p[b] - p[a];
            let along = e * e.dot(dv);
            let f = along * k + (dv - along) * k_perp[i];
            q[b] += f;
            q[a] -= f;
        });
        region.each_inner(|i| {
            if fixed[i] {
                q[i] = DVec2::ZERO;
            }
        });
        region.each_halo(|i| q[i] = DVec2::ZERO);
    }

    /// Solves H s = −g to ‖r‖ ≤ eta·‖g‖ by preconditioned CG; returns iterations.
    #[allow(clippy::too_many_arguments)]
    fn solve(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        shift: f64,
        eta: f64,
        max: u32,
        region: Region,
    ) -> u32 {
        let g_norm = region.dot(&self.g, &self.g).sqrt();
        {
            let (s, r, z, p, g, diag) = (
                &mut self.s,
                &mut self.r,
                &mut self.z,
                &mut self.p,
                &self.g,
                &self.diag,
            );
            region.each_point(|i| {
                s[i] = DVec2::ZERO;
                r[i] = -g[i];
                z[i] = r[i] / diag[i];
                p[i] = z[i];
            });
        }
        let mut rz = region.dot(&self.r, &self.z);
        let mut it = 0;
        while it < max {
            it += 1;
            self.hessian_times(springs, fixed, tethers, shift, region);
            let pq = region.dot(&self.p, &self.q);
            if pq <= 0.0 || !pq.is_finite() {
                break;
            }
            let a = rz / pq;
            let (s, r, p, q) = (&mut self.s, &mut self.r, &self.p, &self.q);
            region.each_point(|i| {
                s[i] += p[i] * a;
                r[i] -= q[i] * a;
            });
            if region.dot(&self.r, &self.r).sqrt() <= eta * g_norm {
                break;
            }
            let (z, r, diag) = (&mut self.z, &self.r, &self.diag);
            region.each_point(|i| z[i] = r[i] / diag[i]);
            let rz_new = region.dot(&self.r, &self.z);
            let beta = rz_new / rz;
            rz = rz_new;
            let (p, z) = (&mut self.p, &self.z);
            region.each_point(|i| p[i] = z[i] + p[i] * beta);
        }
        if region.dot(&self.s, &self.g) >= 0.0 {
            // No descent (should not happen with a PSD matrix): steepest descent instead.
            let (s, g, diag) = (&mut self.s, &self.g, &self.diag);
            region.each_point(|i| s[i] = -g[i] / diag[i]);
        }
        it
    }

    /// Relaxes `self.x` over `region` to a residual ≤ `tolerance` (relative, over `scale`).
    #[allow(clippy::too_many_arguments)]
    fn relax(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        scale: f64,
        shift: f64,
        tolerance: f64,
        region: Region,
    ) -> RelaxInfo {
        let free = region.free(fixed);
        let max_cg = 200 + 4 * free;
        let mut info = RelaxInfo::default();
        let mut energy = energy_gradient(&self.x, springs, fixed, tethers, &mut self.g, region);
        let mut g_norm = region.dot(&self.g, &self.g).sqrt();
        loop {
            info.residual = g_norm / scale;
            if info.residual <= tolerance || !info.residual.is_finite() {
                info.converged = info.residual <= tolerance;
                return info;
            }
            if info.iterations >= MAX_NEWTON {
                return info;
            }
            info.iterations += 1;
            self.tangent(springs, fixed, tethers, shift, region);
            let eta = (0.3 * tolerance / info.residual).clamp(1e-6, 0.1);
            info.linear_iterations +=
                self.solve(springs, fixed, tethers, shift, eta, max_cg, region);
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
        let (mut sum, mut count) = (0.0, 0);
        for &h in &window.points[window.inner..] {
            let h = h as usize;
            if fixed[h] {
                continue;
            }
            let mut f = DVec2::ZERO;
            for &s in self.adjacency.of(h) {
                let s = s as usize;
                if !springs.alive[s] {
                    continue;
                }
                let [a, b] = springs.ends[s];
                let d = wrapped(self.x[b as usize] - self.x[a as usize], springs);
                let l = d.length();
                if l > 0.0 {
                    let k = springs.stiffness[s] as f64;
                    let pull = d * (k * (l - springs.rest_lengths[s] as f64) / l);
                    f += if a as usize == h { pull } else { -pull };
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

/// `n` substeps of Δt/n of the quasistatic scheme at the given relative `tolerance`, running at
/// most `budget` relaxations (at least one).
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
    budget: u32,
    pending: &mut Option<Pending>,
) -> bool {
    let n = n.max(1);
    let factor = shrink_factor(params, n);
    let substrate = params.substrate.is_active().then_some(&params.substrate);
    if substrate.is_some() {
        ensure_tethers(points);
    }
    let period = springs.period.map(|p| p.as_dvec2());
    relax.load(points);
    let tolerance = tolerance as f64;
    let mut worst = 0.0f64;
    let radius = match params.solver {
        EquilibriumSolver::Global => None,
        EquilibriumSolver::Local { radius } => Some(radius),
    };
    if radius.is_some() {
        relax.adjacency.update(points.len(), springs);
        // Room for the largest window and every spring over its limit, so that later steps do
        // not allocate.
        relax.window.reserve(points.len(), springs.len());
        relax
            .over
            .reserve(springs.len().saturating_sub(relax.over.len()));
    }
    // The local solver's windows stop at the whole surface's residual norm (see `window_scale`).
    let free = radius.map_or(0, |_| points.fixed.iter().filter(|&&f| !f).count());
    let mut at = pending.take().unwrap_or(Pending {
        substeps_left: n,
        in_avalanche: false,
        window_around: None,
    });
    let mut left = budget.max(1);
    let all = Region::All {
        points: points.len(),
        springs: springs.len(),
    };
    let complete = 'substeps: loop {
        if at.substeps_left == 0 {
            break true;
        }
        if !at.in_avalanche {
            shrink_exact(springs, factor);
            at.in_avalanche = true;
            at.window_around = None;
        }
        loop {
            if left == 0 {
                break 'substeps false;
            }
            left -= 1;
            let tethers = substrate.map(|sub| Tethers {
                stiffness: sub.stiffness as f64,
                anchors: &points.anchors,
                tethered: &points.tethered,
                period,
            });
            // A window relaxes around the last break; the whole surface otherwise.
            let seed = at.window_around.filter(|&s| (s as usize) < springs.len());
            let window = match (radius, seed) {
                (Some(radius), Some(seed)) => {
                    let mut window = std::mem::take(&mut relax.window);
                    window.gather(&relax.adjacency, springs, seed as usize, radius);
                    Some(window)
                }
                _ => None,
            };
            let (mut scale, shift) = match window.as_ref() {
                None => (
                    residual_scale(points, springs, params),
                    1e-9 * mean_live_stiffness(springs),
                ),
                Some(window) => window_scale(window, springs, params, free),
            };
            let region = window.as_ref().map_or(all, Region::Window);
            let mut r = relax.relax(
                springs,
                &points.fixed,
                tethers,
                scale,
                shift,
                tolerance,
                region,
            );
            // A window whose held rim is left out of balance grows, until the rim balances or
            // the window covers the surface.
            let mut window = window;
            if let (Some(w), Some(seed), Some(mut grown)) = (window.as_mut(), seed, radius) {
                loop {
                    let (rim, count) = relax.halo_residual(springs, &points.fixed, tethers, w);
                    let unit = scale / (free as f64).sqrt();
                    if count == 0 || rim <= GROW_AT * tolerance * unit * (count as f64).sqrt() {
                        break;
                    }
                    grown = grown.saturating_mul(2);
                    w.gather(&relax.adjacency, springs, seed as usize, grown);
                    let shift;
                    (scale, shift) = window_scale(w, springs, params, free);
                    let again = relax.relax(
                        springs,
                        &points.fixed,
                        tethers,
                        scale,
                        shift,
                        tolerance,
                        Region::Window(w),
                    );
                    r.iterations += again.iterations;
                    r.linear_iterations += again.linear_iterations;
                    r.residual = again.residual;
                    r.converged = again.converged;
                }
            }
            let region = window.as_ref().map_or(all, Region::Window);
            info.relaxations += 1;
            info.iterations += r.iterations;
            info.linear_iterations += r.linear_iterations;
            info.converged &= r.converged;
            worst = worst.max(r.residual);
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
                }
                // After windows, the whole surface once more: it may find more to break.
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
