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

use super::super::params::{SimParams, Substrate};
use super::super::periodic::min_image_f64;
use super::super::state::{PointArrays, SpringArrays};
use super::super::substrate::ensure_tethers;
use super::StepInfo;
use super::exact::shrink_exact;

/// Most Newton iterations of one relaxation.
pub const MAX_NEWTON: u32 = 200;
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

/// Energy and gradient (−force) at `x`, the gradient zero on fixed points.
fn energy_gradient(
    x: &[DVec2],
    springs: &SpringArrays,
    fixed: &[bool],
    tethers: Option<Tethers>,
    g: &mut [DVec2],
) -> f64 {
    g.fill(DVec2::ZERO);
    let mut energy = 0.0;
    for i in 0..springs.len() {
        if !springs.alive[i] {
            continue;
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
    }
    if let Some(t) = tethers {
        for (i, gi) in g.iter_mut().enumerate() {
            if let Some(d) = t.stretch(i, x[i]) {
                energy += 0.5 * t.stiffness * d.length_squared();
                *gi += d * t.stiffness;
            }
        }
    }
    for (gi, &f) in g.iter_mut().zip(fixed) {
        if f {
            *gi = DVec2::ZERO;
        }
    }
    energy
}

fn dot(a: &[DVec2], b: &[DVec2]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x.dot(*y)).sum()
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
        points + heap_bytes(&self.written) + heap_bytes(&self.k_along) + heap_bytes(&self.k_perp)
    }

    /// Forgets the warm start.
    pub fn invalidate(&mut self) {
        self.valid = false;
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
        } else {
            for i in 0..n {
                if points.positions[i] != self.written[i] {
                    self.x[i] = points.positions[i].as_dvec2();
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
    ) {
        let s = springs.len();
        self.dir.resize(s, DVec2::ZERO);
        self.k_along.resize(s, 0.0);
        self.k_perp.resize(s, 0.0);
        self.diag.fill(DVec2::splat(shift));
        if let Some(t) = tethers {
            for (d, &tied) in self.diag.iter_mut().zip(t.tethered) {
                if tied {
                    *d += DVec2::splat(t.stiffness);
                }
            }
        }
        for i in 0..s {
            self.k_along[i] = 0.0;
            self.k_perp[i] = 0.0;
            if !springs.alive[i] {
                continue;
            }
            let [a, b] = springs.ends[i];
            let (a, b) = (a as usize, b as usize);
            let d = wrapped(self.x[b] - self.x[a], springs);
            let l = d.length();
            if l <= 0.0 {
                continue;
            }
            let e = d / l;
            let k = springs.stiffness[i] as f64;
            let kp = k * (1.0 - springs.rest_lengths[i] as f64 / l).max(0.0);
            self.dir[i] = e;
            self.k_along[i] = k;
            self.k_perp[i] = kp;
            let dd = DVec2::new(
                k * e.x * e.x + kp * (1.0 - e.x * e.x),
                k * e.y * e.y + kp * (1.0 - e.y * e.y),
            );
            self.diag[a] += dd;
            self.diag[b] += dd;
        }
        for (d, &f) in self.diag.iter_mut().zip(fixed) {
            if f {
                *d = DVec2::ONE;
            }
        }
    }

    /// q = H p (free points only).
    fn hessian_times(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        shift: f64,
    ) {
        let (p, q) = (&self.p, &mut self.q);
        for i in 0..q.len() {
            q[i] = p[i] * shift;
        }
        if let Some(t) = tethers {
            for i in 0..q.len() {
                if t.tethered[i] {
                    q[i] += p[i] * t.stiffness;
                }
            }
        }
        for i in 0..springs.len() {
            let k = self.k_along[i];
            if k == 0.0 {
                continue;
            }
            let [a, b] = springs.ends[i];
            let (a, b) = (a as usize, b as usize);
            let e = self.dir[i];
            let dv = p[b] - p[a];
            let along = e * e.dot(dv);
            let f = along * k + (dv - along) * self.k_perp[i];
            q[b] += f;
            q[a] -= f;
        }
        for (qi, &f) in q.iter_mut().zip(fixed) {
            if f {
                *qi = DVec2::ZERO;
            }
        }
    }

    /// Solves H s = −g to ‖r‖ ≤ eta·‖g‖ by preconditioned CG; returns iterations.
    fn solve(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        shift: f64,
        eta: f64,
        max: u32,
    ) -> u32 {
        let n = self.g.len();
        let g_norm = dot(&self.g, &self.g).sqrt();
        for i in 0..n {
            self.s[i] = DVec2::ZERO;
            self.r[i] = -self.g[i];
            self.z[i] = self.r[i] / self.diag[i];
            self.p[i] = self.z[i];
        }
        let mut rz = dot(&self.r, &self.z);
        let mut it = 0;
        while it < max {
            it += 1;
            self.hessian_times(springs, fixed, tethers, shift);
            let pq = dot(&self.p, &self.q);
            if pq <= 0.0 || !pq.is_finite() {
                break;
            }
            let a = rz / pq;
            for i in 0..n {
                self.s[i] += self.p[i] * a;
                self.r[i] -= self.q[i] * a;
            }
            if dot(&self.r, &self.r).sqrt() <= eta * g_norm {
                break;
            }
            for i in 0..n {
                self.z[i] = self.r[i] / self.diag[i];
            }
            let rz_new = dot(&self.r, &self.z);
            let beta = rz_new / rz;
            rz = rz_new;
            for i in 0..n {
                self.p[i] = self.z[i] + self.p[i] * beta;
            }
        }
        if dot(&self.s, &self.g) >= 0.0 {
            // No descent (should not happen with a PSD matrix): steepest descent instead.
            for i in 0..n {
                self.s[i] = -self.g[i] / self.diag[i];
            }
        }
        it
    }

    /// Relaxes `self.x` to a residual ≤ `tolerance` (relative, over `scale`).
    fn relax(
        &mut self,
        springs: &SpringArrays,
        fixed: &[bool],
        tethers: Option<Tethers>,
        scale: f64,
        shift: f64,
        tolerance: f64,
    ) -> RelaxInfo {
        let n = self.x.len();
        let free = fixed.iter().filter(|&&f| !f).count() as u32;
        let max_cg = 200 + 4 * free;
        let mut info = RelaxInfo::default();
        let mut energy = energy_gradient(&self.x, springs, fixed, tethers, &mut self.g);
        let mut g_norm = dot(&self.g, &self.g).sqrt();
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
            self.tangent(springs, fixed, tethers, shift);
            let eta = (0.3 * tolerance / info.residual).clamp(1e-6, 0.1);
            info.linear_iterations += self.solve(springs, fixed, tethers, shift, eta, max_cg);
            let slope = dot(&self.s, &self.g);
            let mut step = 1.0;
            let mut accepted = false;
            for _ in 0..MAX_HALVINGS {
                for i in 0..n {
                    self.trial[i] = self.x[i] + self.s[i] * step;
                }
                let e_trial =
                    energy_gradient(&self.trial, springs, fixed, tethers, &mut self.g_trial);
                let g_trial = dot(&self.g_trial, &self.g_trial).sqrt();
                let armijo = e_trial <= energy + 1e-4 * step * slope;
                // Near the minimum the energy change drowns in rounding: then accept any step
                // that lowers the force residual.
                let flat = (e_trial - energy).abs() <= 1e-12 * energy.abs() && g_trial < g_norm;
                if e_trial.is_finite() && (armijo || flat) {
                    std::mem::swap(&mut self.x, &mut self.trial);
                    std::mem::swap(&mut self.g, &mut self.g_trial);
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
    ) -> bool {
        let ks = substrate.stiffness as f64;
        let slip_length = substrate.slip_force as f64 / ks;
        let detach = substrate.detach_distance as f64;
        let mut changed = false;
        for i in 0..points.len() {
            if !points.tethered[i] || points.fixed[i] {
                continue;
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
        }
        changed
    }

    /// The live spring most over its limit at `self.x` (largest ε/ε_T among those with
    /// ε ≥ ε_T), if any.
    fn most_overstrained(&self, springs: &SpringArrays) -> Option<usize> {
        let mut best: Option<(usize, f64)> = None;
        for i in 0..springs.len() {
            if !springs.alive[i] {
                continue;
            }
            let [a, b] = springs.ends[i];
            let l = wrapped(self.x[b as usize] - self.x[a as usize], springs).length();
            let rest = springs.rest_lengths[i] as f64;
            let strain = (l - rest) / rest;
            let limit = springs.breaking_strain[i] as f64;
            if strain < limit {
                continue;
            }
            let key = if limit > 0.0 {
                strain / limit
            } else {
                f64::INFINITY
            };
            if best.is_none_or(|(_, k)| key > k) {
                best = Some((i, key));
            }
        }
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
    let mut at = pending.take().unwrap_or(Pending {
        substeps_left: n,
        in_avalanche: false,
    });
    let mut left = budget.max(1);
    let complete = 'substeps: loop {
        if at.substeps_left == 0 {
            break true;
        }
        if !at.in_avalanche {
            shrink_exact(springs, factor);
            at.in_avalanche = true;
        }
        loop {
            if left == 0 {
                break 'substeps false;
            }
            left -= 1;
            let scale = residual_scale(points, springs, params);
            let shift = 1e-9 * mean_live_stiffness(springs);
            let tethers = substrate.map(|sub| Tethers {
                stiffness: sub.stiffness as f64,
                anchors: &points.anchors,
                tethered: &points.tethered,
                period,
            });
            let r = relax.relax(springs, &points.fixed, tethers, scale, shift, tolerance);
            info.relaxations += 1;
            info.iterations += r.iterations;
            info.linear_iterations += r.linear_iterations;
            info.converged &= r.converged;
            worst = worst.max(r.residual);
            if let Some(sub) = substrate
                && relax.settle_tethers(points, sub, period)
            {
                continue;
            }
            match relax.most_overstrained(springs) {
                Some(i) => {
                    springs.alive[i] = false;
                    springs.broken += 1;
                    broken.push(i as u32);
                }
                None => break,
            }
        }
        at = Pending {
            substeps_left: at.substeps_left - 1,
            in_avalanche: false,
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
