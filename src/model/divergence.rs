//! Why a surface stopped or a step was refused ([`Divergence`]), with what to change, and the
//! refusal of steps that are certainly unstable before they are taken.

use std::fmt;

use super::params::{Scheme, SimParams, Substeps};
use super::stability::{
    PowerScratch, SAFETY, StableStep, crit_for, stable_step, stable_step_with, substep_damping,
    substeps_of,
};
use super::state::{PointArrays, SpringArrays};

/// Why a surface's state is no longer healthy, or is about to turn unhealthy.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum DivergenceCause {
    /// The (sub)step fails the stability condition `(h·ω_max)² < 2(1 + μ)/μ`: refused before
    /// it was taken.
    UnstableStep {
        /// Substep over stable step, `h/Δt_crit`.
        ratio: f32,
    },
    /// The original scheme's explicit shrink with `s·h ≥ 2`, which diverges: refused before it was
    /// taken.
    UnstableShrink {
        /// `s·h`.
        s_dt: f32,
    },
    /// A position, velocity or rest length is NaN or infinite.
    NonFinite {
        /// `"position"`, `"velocity"` or `"rest length"`.
        what: &'static str,
        /// Index of the point or spring.
        index: usize,
    },
    /// A live spring's rest length is no longer positive (the explicit shrink overshot).
    RestLength {
        /// Index of the spring.
        spring: usize,
        /// Its rest length.
        value: f32,
    },
    /// The kinetic energy passed [`energy_bound`](super::health::energy_bound).
    EnergyGrowth {
        /// Kinetic energy of the free points.
        energy: f64,
        /// The bound.
        bound: f64,
    },
    /// A quasistatic relaxation stopped (Newton's iteration cap, or a line search that found no
    /// lower energy) with its force residual above the tolerance: there is no equilibrium it
    /// can reach, so the step is undone rather than its unbalanced state shown.
    NoEquilibrium {
        /// The relaxation's final relative force residual (NaN or infinite if it blew up).
        residual: f32,
        /// The scheme's tolerance.
        tolerance: f32,
    },
}

impl fmt::Display for DivergenceCause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::UnstableStep { .. } => write!(f, "the step is unstable"),
            Self::UnstableShrink { s_dt } => write!(
                f,
                "the explicit shrink with s·Δt = {} ≥ 2 diverges",
                num(*s_dt as f64)
            ),
            Self::NonFinite { what, index } => {
                let kind = if *what == "rest length" {
                    "spring"
                } else {
                    "point"
                };
                write!(f, "the {what} of {kind} {index} turned non-finite")
            }
            Self::RestLength { spring, value } => write!(
                f,
                "the rest length of spring {spring} fell to {}",
                num(*value as f64)
            ),
            Self::EnergyGrowth { energy, bound } => write!(
                f,
                "the kinetic energy grew to {}, past the bound {}",
                num(*energy),
                num(*bound)
            ),
            Self::NoEquilibrium {
                residual,
                tolerance,
            } => write!(
                f,
                "the relaxation found no equilibrium: its force residual stopped at {}, above the tolerance {}",
                num(*residual as f64),
                num(*tolerance as f64)
            ),
        }
    }
}

/// A surface whose state blew up (or was about to), with what to change.
///
/// The message names the cause and, from the stable step of the last good state, the fix:
///
/// ```text
/// the kinetic energy grew to 3.1e9, past the bound 4.2e5: Δt 0.05 is 8.3× the stable step
/// 0.006 for k_max = 1e4, m = 1: use substeps auto or Δt ≤ 0.006
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Divergence {
    /// What went wrong.
    pub cause: DivergenceCause,
    /// The scheme that was running.
    pub scheme: Scheme,
    /// Δt of one step.
    pub dt: f32,
    /// Substeps the step was split into.
    pub substeps: u32,
    /// Shrink rate s.
    pub shrink_rate: f32,
    /// The stable step of the last good state.
    pub stable: StableStep,
}

impl Divergence {
    /// A divergence of `cause`, diagnosed against the stable step of the current state (which
    /// must be finite: call it on the last good state).
    pub fn diagnose(
        cause: DivergenceCause,
        points: &PointArrays,
        springs: &SpringArrays,
        params: &SimParams,
        substeps: u32,
    ) -> Self {
        Self {
            cause,
            scheme: params.scheme,
            dt: params.dt,
            substeps,
            shrink_rate: params.shrink_rate,
            stable: stable_step(points, springs, params),
        }
    }

    /// What to change, in words.
    pub fn advice(&self) -> String {
        if let DivergenceCause::NoEquilibrium { .. } = self.cause {
            return "check positions, rest lengths or stiffnesses set from outside, and keep the tolerance above about 1e-12 (below it f64 rounding hides the residual)".to_string();
        }
        let n = self.substeps.max(1);
        let h = self.dt / n as f32;
        let ratio = self.stable.ratio(self.dt, n);
        let split = if n > 1 {
            format!(" ({n} substeps of {})", num(h as f64))
        } else {
            String::new()
        };
        if ratio > 1.0 {
            let crit = self.stable.dt_crit;
            let largest = if n > 1 { crit * n as f32 } else { crit };
            format!(
                "Δt {}{split} is {:.1}× the stable step {} for k_max = {}, m = {}: use substeps auto or Δt ≤ {}",
                num(self.dt as f64),
                ratio,
                num(crit_for(
                    self.stable.lambda_max,
                    substep_damping(self.stable.damping, n)
                ) as f64),
                num(self.stable.k_max as f64),
                num(self.stable.mass as f64),
                num((largest * SAFETY) as f64),
            )
        } else if matches!(self.scheme, Scheme::Original) && self.shrink_rate * h >= 1.0 {
            format!(
                "s·Δt = {} ≥ 1 makes the explicit shrink overshoot (it diverges past 2): use the exact scheme, substeps auto or Δt ≤ {}",
                num((self.shrink_rate * h) as f64),
                num(1.0 / self.shrink_rate as f64 * n as f64)
            )
        } else {
            format!(
                "Δt {}{split} is within the stable step {} (ratio {:.2}): the state was driven past its bounds; check positions or velocities set from outside, or lower Δt",
                num(self.dt as f64),
                num(self.stable.dt_crit as f64),
                ratio
            )
        }
    }
}

impl fmt::Display for Divergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.cause, self.advice())
    }
}

impl std::error::Error for Divergence {}

/// A number in at most three significant digits: `0.006`, `8.3`, `1e4`, `3.1e9`.
pub fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if (1e-3..1e4).contains(&a) {
        let digits = (2 - a.log10().floor() as i32).max(0) as usize;
        let s = format!("{x:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        let s = format!("{x:.1e}");
        s.replace(".0e", "e")
    }
}

/// The substeps a step of a dynamic scheme uses, or why it must be refused before it is taken:
/// [`DivergenceCause::UnstableStep`] when the (sub)step fails the stability condition even for
/// the power-iteration estimate of λ_max ([`StableStep::unstable`]), and, for the original scheme,
/// [`DivergenceCause::UnstableShrink`] when `s·h ≥ 2`. The quasistatic scheme is never refused.
///
/// `stable` is the stable step of the current state ([`stable_step`]). Cheap: no pass over the
/// arrays.
pub fn check_step(params: &SimParams, stable: &StableStep) -> Result<u32, Divergence> {
    let n = substeps_of(params, Some(stable));
    if matches!(params.scheme, Scheme::Quasistatic { .. }) {
        return Ok(n);
    }
    let h = params.dt / n as f32;
    let cause = if let Some(ratio) = stable.unstable(params.dt, n) {
        DivergenceCause::UnstableStep { ratio }
    } else if matches!(params.scheme, Scheme::Original) && params.shrink_rate * h >= 2.0 {
        DivergenceCause::UnstableShrink {
            s_dt: params.shrink_rate * h,
        }
    } else {
        return Ok(n);
    };
    Err(Divergence {
        cause,
        scheme: params.scheme,
        dt: params.dt,
        substeps: n,
        shrink_rate: params.shrink_rate,
        stable: *stable,
    })
}

/// [`check_step`] of the surface as it is now, as an error only: `Some` when its step is
/// certainly unstable. Skips the power iteration (tens of passes over the springs) when the
/// Gershgorin bound alone shows the step stable, as it does for every usual setting, so it is
/// cheap enough to run whenever a surface is spawned or its parameters change.
pub fn refuse_unstable_step(
    points: &PointArrays,
    springs: &SpringArrays,
    params: &SimParams,
) -> Option<Divergence> {
    let n = substeps_of(params, None);
    let bound_only = stable_step_with(points, springs, params, &mut PowerScratch::default(), 0);
    let h = params.dt / n as f32;
    let damping = substep_damping(bound_only.damping, n);
    let shrink_ok = !matches!(params.scheme, Scheme::Original) || params.shrink_rate * h < 2.0;
    let certainly_stable = params.substeps != Substeps::Auto
        && h <= crit_for(bound_only.lambda_bound, damping)
        && shrink_ok;
    if certainly_stable {
        return None;
    }
    check_step(params, &stable_step(points, springs, params)).err()
}
