//! Time-stepping schemes: the original step, the Δt-invariant exact scheme and the quasistatic one,
//! each with substeps and a health check that keeps NaN out of the positions.
//!
//! [`advance`] takes one full step of Δt for whichever [`Scheme`] and
//! [`Substeps`](crate::model::Substeps) the
//! parameters name:
//!
//! - [`Scheme::Original`]: the model's own step (`step`'s three passes). With
//!   `n` substeps each pass runs with Δt/n and damping μ^(1/n) per substep, so the damping over
//!   a full step stays μ. With one substep it is bit for bit the same as `Surface::step`.
//! - [`Scheme::Exact`]: the same force and integration passes with μ = e^(−γh) per substep of
//!   length h and the exact shrink `L ← αL0 + (L − αL0)·e^(−s·h)`, so results converge as Δt
//!   shrinks (to first order in Δt).
//! - [`Scheme::Quasistatic`]: per substep, the exact shrink, then Newton relaxation to static
//!   equilibrium (see [`quasistatic`]), then springs over their limit break one at a time, the
//!   most overstrained first, relaxing after each. Velocities are zero.
//!
//! A step of a dynamic scheme that is certainly unstable (it fails the stability condition
//! even for the power-iteration estimate of λ_max, see
//! [`StableStep::unstable`](crate::model::stability::StableStep::unstable)), or an original step whose
//! explicit shrink has `s·h ≥ 2`, is refused before it is taken. Otherwise the state is saved
//! into the [`SchemeWorkspace`] and, after the step, `check_state_with_bound` looks at the new
//! state. A failed check restores the saved state
//! (positions, velocities, rest lengths, and springs that broke during the step) and returns a
//! [`Divergence`], so the caller never sees a non-finite position.

#[cfg(feature = "serialize")]
mod carried;
pub mod exact;
mod multigrid;
pub mod quasistatic;
mod window;

#[cfg(feature = "serialize")]
pub(crate) use carried::CarriedState;

use bevy::math::Vec2;
use bevy::platform::time::Instant;

use super::divergence::{self, Divergence, DivergenceCause};
use super::health::{self, check_state_with_bound};
use super::params::{Scheme, SimParams};
use super::stability::{
    self, POWER_ITERATIONS, PowerScratch, StableStep, substep_damping, substeps_of,
};
use super::state::{PointArrays, SpringArrays};
use super::step;
use super::substrate::tether_forces;

/// Steps between two refreshes of the cached stable step and energy bound.
pub(crate) const REFRESH_STEPS: u32 = 64;
/// Power iterations of a warm refresh of the stable step.
pub(crate) const WARM_POWER_ITERATIONS: usize = 20;

/// What one [`advance`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepInfo {
    /// Substeps the step was split into.
    pub substeps: u32,
    /// Springs that broke.
    pub breaks: u32,
    /// The stable step Δt_crit of one unsplit step (dynamic schemes; `None` for the
    /// quasistatic scheme, which has no stability limit).
    pub dt_crit: Option<f32>,
    /// Quasistatic scheme: relaxations run (one per substep plus one per break).
    pub relaxations: u32,
    /// Quasistatic scheme: Newton iterations over all relaxations.
    pub iterations: u32,
    /// Quasistatic scheme: conjugate-gradient iterations over all Newton iterations.
    pub linear_iterations: u32,
    /// Quasistatic scheme: the largest final relative force residual of the step's
    /// relaxations (see [`quasistatic::residual_scale`]).
    pub residual: Option<f32>,
    /// Quasistatic scheme: `false` when a relaxation stopped (iteration cap or a line search
    /// that found no decrease) above the tolerance. [`advance`] then undoes the call (for a step
    /// carried over several calls, back to where this call began) and returns
    /// [`DivergenceCause::NoEquilibrium`], so a step it returns has it `true`.
    pub converged: bool,
    /// `false` when the step is not finished: a quasistatic avalanche used up
    /// [`SimParams::relaxation_budget`] or reached the workspace's deadline
    /// ([`SchemeWorkspace::set_deadline`]) and goes on at the next call of [`advance`]. The
    /// surface's clock should only advance once the step is complete.
    pub complete: bool,
}

/// How one substep moves every rest length towards its target αL0, with the scheme's own
/// arithmetic: the sleep check asks it whether one more step would still change a rest length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shrink {
    /// The original scheme's explicit update `L ← L + rate·(αL0 − L)`.
    Explicit {
        /// `s·h` for a substep of length h: the fraction of `αL0 − L` a substep takes.
        rate: f32,
    },
    /// The exact update of the exact and quasistatic schemes, `L ← αL0 + (L − αL0)·factor`.
    Exact {
        /// `e^(−s·h)` for a substep of length h: the fraction of `L − αL0` a substep leaves.
        factor: f32,
    },
}

impl Shrink {
    /// The shrink of one of `substeps` substeps (0 counts as 1) of a step under
    /// `params.scheme`, computed as that scheme's step computes it.
    pub fn of(params: &SimParams, substeps: u32) -> Self {
        let n = substeps.max(1);
        match params.scheme {
            Scheme::Original => Self::Explicit {
                rate: step::shrink_fraction(params.dt / n as f32, params.shrink_rate),
            },
            Scheme::Exact { .. } => Self::Exact {
                factor: exact::shrink_factor(params, n),
            },
            Scheme::Quasistatic { .. } => Self::Exact {
                factor: quasistatic::shrink_factor(params, n),
            },
        }
    }

    /// The rest length `rest` (target `target`) after one substep, bit for bit as
    /// `step::shrink_rest_lengths` or [`exact::shrink_exact`] leaves it.
    pub fn apply(self, rest: f32, target: f32) -> f32 {
        match self {
            Self::Explicit { rate } => rest + rate * (target - rest),
            Self::Exact { factor } => target + (rest - target) * factor,
        }
    }

    /// `true` when one more substep leaves `rest` unchanged in f32: it has dried as far as the
    /// scheme can take it in f32, which may stop short of its target by about `ulp(L)/(2·s·h)`.
    pub fn is_fixed_point(self, rest: f32, target: f32) -> bool {
        self.apply(rest, target) == rest
    }
}

/// Scratch state reused between steps: the saved last good state, cached stability figures and
/// the quasistatic solver's vectors. After their first step with a given lattice no step
/// allocates.
///
/// One workspace belongs to one surface. Call [`SchemeWorkspace::clear`] after resetting the
/// surface or replacing its arrays from outside.
#[derive(Clone, Debug, Default)]
pub struct SchemeWorkspace {
    saved_positions: Vec<Vec2>,
    saved_velocities: Vec<Vec2>,
    saved_rest: Vec<f32>,
    saved_anchors: Vec<Vec2>,
    saved_tethered: Vec<bool>,
    power: PowerScratch,
    stable: Option<(StableKey, StableStep)>,
    stable_age: u32,
    bound: Option<(usize, f64)>,
    bound_age: u32,
    pub(crate) relax: quasistatic::Relaxer,
    /// A quasistatic step still under way (see [`StepInfo::complete`]).
    pending: Option<quasistatic::Pending>,
    /// See [`SchemeWorkspace::set_deadline`].
    deadline: Option<Instant>,
}

/// What the cached stable step depends on besides the state.
#[derive(Clone, Copy, Debug, PartialEq)]
struct StableKey {
    dt: f32,
    damping: f32,
    shrink_rate: f32,
    mass: f32,
    scheme: Scheme,
    substrate: f32,
    points: usize,
    springs: usize,
}

impl StableKey {
    fn of(points: &PointArrays, springs: &SpringArrays, params: &SimParams) -> Self {
        Self {
            dt: params.dt,
            damping: params.damping,
            shrink_rate: params.shrink_rate,
            mass: params.mass,
            scheme: params.scheme,
            substrate: params.substrate.stiffness,
            points: points.len(),
            springs: springs.len(),
        }
    }
}

impl SchemeWorkspace {
    /// Sets the wall-clock time after which a quasistatic step stops in [`advance`] (`None`,
    /// the default: only [`SimParams::relaxation_budget`] bounds it): before its next
    /// relaxation, or inside one, before its next Newton step or conjugate-gradient iteration
    /// (at least one of those runs per call). The step goes on at the next call, as one stopped
    /// by the count does, and ends bit for bit the same whatever the deadline. A game sets it
    /// each frame to bound the time an avalanche takes from that frame. (A snapshot taken while
    /// a relaxation is interrupted restarts that relaxation from its current positions when
    /// loaded: the same equilibrium within the tolerance, not the same bits.)
    pub fn set_deadline(&mut self, deadline: Option<Instant>) {
        self.deadline = deadline;
    }

    /// The deadline [`SchemeWorkspace::set_deadline`] set.
    pub fn deadline(&self) -> Option<Instant> {
        self.deadline
    }

    /// Forgets cached figures, the solver's warm start and any step still under way (keeps the
    /// allocations).
    pub fn clear(&mut self) {
        self.pending = None;
        self.stable = None;
        self.bound = None;
        self.power.v.clear();
        self.relax.invalidate();
    }

    unstable_pub! {
        /// Local quasistatic solver: the sweeps around an avalanche's windows that stood for a
        /// relaxation of the whole surface since the workspace was made (for the crate's tests).
        fn quasistatic_sweeps(&self) -> u64 {
            self.relax.sweeps()
        }
    }

    /// Bytes the workspace holds on the heap now (saved state, power iteration, solver).
    pub fn heap_bytes(&self) -> u64 {
        use crate::model::lattice::heap_bytes;
        heap_bytes(&self.saved_positions)
            + heap_bytes(&self.saved_velocities)
            + heap_bytes(&self.saved_rest)
            + heap_bytes(&self.saved_anchors)
            + heap_bytes(&self.saved_tethered)
            + self.power.heap_bytes()
            + self.relax.heap_bytes()
    }

    /// Forgets the cached stable step and energy bound (after masses, stiffness, breaking
    /// strains, rest lengths or fixed flags were changed from outside), keeping the solver's
    /// warm start and any step under way.
    pub(crate) fn forget_figures(&mut self) {
        self.stable = None;
        self.bound = None;
    }

    /// The stable step of the current state, cached for `REFRESH_STEPS` steps (or until Δt,
    /// μ, s, the mass, the scheme or the array sizes change); refreshes warm-start the power
    /// iteration.
    pub fn stable_step(
        &mut self,
        points: &PointArrays,
        springs: &SpringArrays,
        params: &SimParams,
    ) -> StableStep {
        let key = StableKey::of(points, springs, params);
        match self.stable {
            Some((k, s)) if k == key && self.stable_age < REFRESH_STEPS => s,
            _ => {
                let warm = self.power.v.len() == points.len();
                let iterations = if warm {
                    WARM_POWER_ITERATIONS
                } else {
                    POWER_ITERATIONS
                };
                let s = stability::stable_step_with(
                    points,
                    springs,
                    params,
                    &mut self.power,
                    iterations,
                );
                self.stable = Some((key, s));
                self.stable_age = 0;
                s
            }
        }
    }

    /// Substeps the next step of `params` takes: as fixed, or (automatic) as the cached stable
    /// step of this state asks for, 1 while none is cached.
    pub(crate) fn substeps(
        &self,
        points: &PointArrays,
        springs: &SpringArrays,
        params: &SimParams,
    ) -> u32 {
        let key = StableKey::of(points, springs, params);
        let stable = (self.stable.as_ref()).filter(|(k, _)| *k == key);
        substeps_of(params, stable.map(|(_, s)| s))
    }

    /// The [`Shrink`] of one substep of the next step of `params` (see
    /// [`SchemeWorkspace::substeps`]).
    pub(crate) fn shrink(
        &self,
        points: &PointArrays,
        springs: &SpringArrays,
        params: &SimParams,
    ) -> Shrink {
        Shrink::of(params, self.substeps(points, springs, params))
    }

    fn energy_bound(&mut self, springs: &SpringArrays) -> f64 {
        match self.bound {
            Some((len, b)) if len == springs.len() && self.bound_age < REFRESH_STEPS => b,
            _ => {
                let b = health::energy_bound(springs);
                self.bound = Some((springs.len(), b));
                self.bound_age = 0;
                b
            }
        }
    }

    fn save(&mut self, points: &PointArrays, springs: &SpringArrays) {
        self.saved_positions.clone_from(&points.positions);
        self.saved_velocities.clone_from(&points.velocities);
        self.saved_rest.clone_from(&springs.rest_lengths);
        self.saved_anchors.clone_from(&points.anchors);
        self.saved_tethered.clone_from(&points.tethered);
    }

    fn restore(
        &mut self,
        points: &mut PointArrays,
        springs: &mut SpringArrays,
        broken: &mut Vec<u32>,
        first_new: usize,
    ) {
        points.positions.clone_from(&self.saved_positions);
        points.velocities.clone_from(&self.saved_velocities);
        points.forces.fill(Vec2::ZERO);
        springs.rest_lengths.clone_from(&self.saved_rest);
        points.anchors.clone_from(&self.saved_anchors);
        points.tethered.clone_from(&self.saved_tethered);
        for &i in &broken[first_new..] {
            springs.alive[i as usize] = true;
        }
        springs.broken -= broken.len() - first_new;
        broken.truncate(first_new);
        self.relax.invalidate();
    }
}

/// One full step of Δt under `params.scheme` and `params.substeps`, with the health check.
///
/// Indices of springs that broke are pushed onto `broken`, in the order they broke. On
/// `Err(Divergence)` the state is the one before the step (nothing pushed onto `broken`); the
/// caller should stop the surface and show the message. `params` must be valid
/// ([`SimParams::validate`]).
pub fn advance(
    points: &mut PointArrays,
    springs: &mut SpringArrays,
    params: &SimParams,
    workspace: &mut SchemeWorkspace,
    broken: &mut Vec<u32>,
) -> Result<StepInfo, Divergence> {
    let first_new = broken.len();
    workspace.save(points, springs);
    let quasistatic = matches!(params.scheme, Scheme::Quasistatic { .. });
    let stable = (!quasistatic).then(|| workspace.stable_step(points, springs, params));
    let n = match &stable {
        // Refuse a step that is certainly unstable before it is taken.
        Some(stable) => divergence::check_step(params, stable)?,
        None => substeps_of(params, None),
    };
    let mut info = StepInfo {
        substeps: n,
        dt_crit: stable.map(|s| s.dt_crit),
        converged: true,
        complete: true,
        ..StepInfo::default()
    };
    match params.scheme {
        Scheme::Original => {
            if n == 1 {
                step::accumulate_forces(points, springs, broken);
                tether_forces(points, &params.substrate, springs.period);
                step::shrink_rest_lengths(springs, params);
                step::integrate(points, params);
            } else {
                let sub = SimParams {
                    dt: params.dt / n as f32,
                    damping: substep_damping(params.damping, n),
                    ..params.clone()
                };
                for _ in 0..n {
                    step::accumulate_forces(points, springs, broken);
                    tether_forces(points, &sub.substrate, springs.period);
                    step::shrink_rest_lengths(springs, &sub);
                    step::integrate(points, &sub);
                }
            }
        }
        Scheme::Exact { damping_per_second } => {
            exact::steps(points, springs, params, damping_per_second, n, broken);
        }
        Scheme::Quasistatic { tolerance } => {
            info.complete = quasistatic::steps(
                points,
                springs,
                params,
                tolerance,
                n,
                &mut workspace.relax,
                broken,
                &mut info,
                quasistatic::RelaxationBudget {
                    relaxations: params.relaxation_budget,
                    deadline: workspace.deadline,
                },
                &mut workspace.pending,
            );
        }
    }
    workspace.stable_age = workspace.stable_age.saturating_add(1);
    workspace.bound_age = workspace.bound_age.saturating_add(1);
    let bound = workspace.energy_bound(springs);
    let unbalanced = match params.scheme {
        Scheme::Quasistatic { tolerance } if !info.converged => {
            Some(DivergenceCause::NoEquilibrium {
                residual: info.residual.unwrap_or(f32::NAN),
                tolerance,
            })
        }
        _ => None,
    };
    if let Some(cause) = check_state_with_bound(points, springs, bound)
        .err()
        .or(unbalanced)
    {
        workspace.restore(points, springs, broken, first_new);
        workspace.pending = None;
        return Err(Divergence::diagnose(cause, points, springs, params, n));
    }
    info.breaks = (broken.len() - first_new) as u32;
    Ok(info)
}

unstable_pub! {
    /// The original step (whatever `params.scheme` says, with `params.substeps`) with the health check
    /// of [`advance`]: on `Err` the state is restored to the one before the step, so no NaN is ever
    /// written into positions. With one substep the state it leaves is bit for bit that of
    /// `step::accumulate_forces`, `step::shrink_rest_lengths`, `step::integrate`.
    fn original_step_checked(
        points: &mut PointArrays,
        springs: &mut SpringArrays,
        params: &SimParams,
        workspace: &mut SchemeWorkspace,
        broken: &mut Vec<u32>,
    ) -> Result<StepInfo, Divergence> {
        if matches!(params.scheme, Scheme::Original) {
            advance(points, springs, params, workspace, broken)
        } else {
            let seed = SimParams {
                scheme: Scheme::Original,
                ..params.clone()
            };
            advance(points, springs, &seed, workspace, broken)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::params::{Kernel, Substeps, ValueRange};
    use crate::model::{Lattice, Surface};

    /// Every scheme's step (the fast kernel's too) moves each rest length exactly as `n`
    /// substeps of its [`Shrink`] do, bit for bit, and the surface reports that shrink.
    #[test]
    fn a_shrink_is_the_schemes_own_bit_for_bit() {
        let exact = Scheme::Exact {
            damping_per_second: 0.5,
        };
        let quasistatic = Scheme::Quasistatic { tolerance: 1e-6 };
        for (scheme, n, kernel) in [
            (Scheme::Original, 1, Kernel::Fast),
            (Scheme::Original, 1, Kernel::Plain),
            (Scheme::Original, 3, Kernel::Fast),
            (exact, 1, Kernel::Fast),
            (exact, 4, Kernel::Fast),
            (quasistatic, 1, Kernel::Fast),
            (quasistatic, 2, Kernel::Fast),
        ] {
            let params = SimParams {
                scheme,
                substeps: Substeps::Fixed(n),
                kernel,
                shrink_rate: 0.05,
                ..SimParams::default()
            };
            let lattice = Lattice::grid(8, 8).build().unwrap();
            let mut s = Surface::new(lattice, params.clone()).unwrap();
            let shrink = Shrink::of(&params, n);
            for step in 1..=5 {
                assert_eq!(s.shrink(), shrink, "{scheme:?} ×{n}");
                let before = s.springs.rest_lengths.clone();
                s.step();
                assert_eq!(s.steps, step, "{scheme:?} ×{n}: the step completed");
                let springs = &s.springs;
                for ((&l, &t), &after) in before
                    .iter()
                    .zip(&springs.target_lengths)
                    .zip(&springs.rest_lengths)
                {
                    let expected = (0..n).fold(l, |l, _| shrink.apply(l, t));
                    assert_eq!(
                        expected.to_bits(),
                        after.to_bits(),
                        "{scheme:?} ×{n} {kernel:?}"
                    );
                }
            }
        }
        assert_eq!(
            Shrink::of(&SimParams::default(), 0),
            Shrink::of(&SimParams::default(), 1)
        );
    }

    /// With automatic substeps a surface reports the shrink of as many substeps as its cached
    /// stable step asks for.
    #[test]
    fn an_automatic_surface_reports_the_shrink_of_its_substeps() {
        let params = SimParams {
            stiffness: ValueRange::constant(400.0),
            dt: 0.5,
            substeps: Substeps::Auto,
            ..SimParams::default()
        };
        let lattice = Lattice::grid(8, 8).build().unwrap();
        let mut s = Surface::new(lattice, params.clone()).unwrap();
        let info = s.try_step().unwrap();
        assert!(info.substeps > 1, "{info:?}");
        assert_eq!(s.shrink(), Shrink::of(&params, info.substeps));
        assert_ne!(s.shrink(), Shrink::of(&params, 1));
    }
}
