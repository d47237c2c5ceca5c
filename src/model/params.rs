//! Model parameters, their defaults and their validation.

use std::fmt;

use bevy::reflect::std_traits::ReflectDefault;
use bevy::reflect::{Reflect, ReflectDeserialize, ReflectSerialize};

/// A closed range `[min, max]` from which a per-spring value is drawn uniformly.
#[derive(Clone, Copy, Debug, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
#[reflect(Debug, PartialEq)]
pub struct ValueRange {
    /// Smallest value.
    pub min: f32,
    /// Largest value.
    pub max: f32,
}

impl ValueRange {
    /// The range `[min, max]`.
    pub const fn new(min: f32, max: f32) -> Self {
        Self { min, max }
    }

    /// The range holding only `value`.
    pub const fn constant(value: f32) -> Self {
        Self {
            min: value,
            max: value,
        }
    }

    /// Maps `u` in `[0, 1)` onto the range.
    #[inline]
    pub fn lerp(&self, u: f32) -> f32 {
        self.min + (self.max - self.min) * u
    }
}

/// The substrate a layer lies on: every free point tied to the ground under it by a spring of
/// stiffness k_s that slips past a friction threshold and breaks at a detach distance (see
/// [`model::substrate`](super::substrate)). The default, [`Substrate::NONE`], has no
/// tethers: the model as specified.
///
/// In JSON (the remote protocol, scene files) an infinite limit reads as `null`, which is what
/// JSON can carry, and `null` writes one back.
#[derive(Clone, Copy, Debug, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
#[reflect(Default, Debug, PartialEq, Serialize, Deserialize)]
pub struct Substrate {
    /// Tether stiffness k_s ≥ 0; 0 turns the substrate off.
    pub stiffness: f32,
    /// Friction threshold: the largest force a tether holds before its anchor slides (> 0;
    /// `f32::INFINITY`: it never slips).
    #[serde(deserialize_with = "limit::deserialize")]
    pub slip_force: f32,
    /// A tether breaks when its point is this far from its anchor (> 0; `f32::INFINITY`: never).
    #[serde(deserialize_with = "limit::deserialize")]
    pub detach_distance: f32,
}

/// A limit that may be infinite: a number, or `null` (how JSON writes an infinite one) for
/// infinity. Formats that carry infinity themselves (RON's `inf`) read as before.
mod limit {
    use std::fmt;

    use serde::de::{Deserializer, Error, Visitor};

    struct Limit;

    impl Visitor<'_> for Limit {
        type Value = f32;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a number, or null for no limit")
        }

        fn visit_f64<E: Error>(self, v: f64) -> Result<f32, E> {
            Ok(v as f32)
        }

        fn visit_f32<E: Error>(self, v: f32) -> Result<f32, E> {
            Ok(v)
        }

        fn visit_i64<E: Error>(self, v: i64) -> Result<f32, E> {
            Ok(v as f32)
        }

        fn visit_u64<E: Error>(self, v: u64) -> Result<f32, E> {
            Ok(v as f32)
        }

        fn visit_unit<E: Error>(self) -> Result<f32, E> {
            Ok(f32::INFINITY)
        }

        fn visit_none<E: Error>(self) -> Result<f32, E> {
            Ok(f32::INFINITY)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f32, D::Error> {
        deserializer.deserialize_any(Limit)
    }
}

impl Substrate {
    /// No substrate: no tethers.
    pub const NONE: Self = Self {
        stiffness: 0.0,
        slip_force: f32::INFINITY,
        detach_distance: f32::INFINITY,
    };

    /// `true` when the layer is tied to the ground (k_s > 0).
    pub fn is_active(&self) -> bool {
        self.stiffness > 0.0
    }

    /// Checks k_s ≥ 0 (finite), slip force > 0 and detach distance > 0 (either may be infinite,
    /// neither NaN).
    pub fn validate(&self) -> Result<(), ParamError> {
        let error = |field, value, allowed| {
            Err(ParamError {
                field,
                value,
                allowed,
            })
        };
        if !(self.stiffness.is_finite() && self.stiffness >= 0.0) {
            return error("substrate.stiffness", self.stiffness, ">= 0 and finite");
        }
        if self.slip_force.is_nan() || self.slip_force <= 0.0 {
            return error(
                "substrate.slip_force",
                self.slip_force,
                "> 0 (inf: never slips)",
            );
        }
        if self.detach_distance.is_nan() || self.detach_distance <= 0.0 {
            return error(
                "substrate.detach_distance",
                self.detach_distance,
                "> 0 (inf: never detaches)",
            );
        }
        Ok(())
    }
}

impl Default for Substrate {
    fn default() -> Self {
        Self::NONE
    }
}

/// How a surface advances in time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[reflect(Default, Debug, PartialEq)]
pub enum Scheme {
    /// The model's original step, exactly as specified: damping μ per step and the explicit
    /// shrink `L ← L + Δt·s·(αL0 − L)`. Results depend on Δt. RON also reads it by its old
    /// name, `Seed`, so older parameter files load.
    #[default]
    #[serde(alias = "Seed")]
    Original,
    /// Damping given per second (μ = e^(−γΔt)) and the exact shrink
    /// `L ← αL0 + (L − αL0)·e^(−sΔt)`, so that results converge as Δt shrinks.
    Exact {
        /// Damping rate γ, per second of simulated time.
        damping_per_second: f32,
    },
    /// At every step the network is relaxed to static equilibrium (force residual below
    /// `tolerance`), then springs over their limit break one at a time, most overstrained first.
    Quasistatic {
        /// Relative force residual at which a relaxation stops.
        tolerance: f32,
    },
}

/// Which implementation runs the original scheme's step.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Reflect, serde::Serialize, serde::Deserialize,
)]
#[reflect(Default, Debug, PartialEq)]
pub enum Kernel {
    /// The three passes of `step` exactly as written: forces scattered spring by
    /// spring in spring order, then shrink, then integrate. Works on every lattice.
    Plain,
    /// The same model streamed row by row over a grid lattice (`fast`), the
    /// shrink fused into the force pass, rows split across threads; bit-identical at any thread
    /// count, but with its own summation order. Custom meshes and the other schemes fall back to
    /// [`Kernel::Plain`].
    #[default]
    Fast,
}

/// How the quasistatic scheme relaxes the surface after each break.
#[derive(Clone, Copy, Debug, Default, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[reflect(Default, Debug, PartialEq)]
pub enum EquilibriumSolver {
    /// Every relaxation covers the whole surface: each break costs the size of the surface.
    #[default]
    Global,
    /// After a break only the points within `radius` lattice hops of it move (the rest held
    /// still); once no spring is over its limit the points around all of the avalanche's
    /// windows are relaxed (the whole surface when they are over half of it, or when that
    /// leaves their rim out of balance), and breaking goes on if that finds more. A break costs
    /// the size of its window: about 3·radius² points.
    Local {
        /// Hops from the broken spring's ends, in `1..=`[`MAX_WINDOW_RADIUS`].
        radius: u32,
    },
}

/// Largest [`EquilibriumSolver::Local`] radius.
pub const MAX_WINDOW_RADIUS: u32 = 1024;

/// How many substeps each step is split into.
#[derive(Clone, Copy, Debug, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[reflect(Default, Debug, PartialEq)]
pub enum Substeps {
    /// Exactly this many substeps of Δt/n each (1: no splitting).
    Fixed(u32),
    /// As many as the surface's stable step requires.
    Auto,
}

impl Default for Substeps {
    fn default() -> Self {
        Self::Fixed(1)
    }
}

/// Parameters of the drying-crack model for one surface.
///
/// Build one with struct-update syntax over [`SimParams::default`] and check it with
/// [`SimParams::validate`] (surfaces validate at construction, so an invalid set never reaches a
/// running simulation).
///
/// The defaults crack a rim-fixed patch into polygonal cells within seconds of game time at one
/// model step per tick of Bevy's default 64 Hz fixed clock (`docs/model.md` gives the steps).
/// Slow drying against fast elastic relaxation (s·Δt = 0.002 per step, Δt at about half the
/// stable step) is what makes cracks run and join into cells rather than damage the whole
/// surface at once.
///
/// With the `serialize` feature it reads and writes RON (`SimParams::from_ron`,
/// `SimParams::to_ron`): a field left out takes its default, and a field the struct does not
/// have is an error that names it.
#[derive(Clone, Debug, PartialEq, Reflect, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
#[reflect(Default, Debug, PartialEq)]
pub struct SimParams {
    /// Minimum length factor α in (0, 1]: rest lengths shrink towards `α·L0`.
    pub alpha: f32,
    /// Velocity damping μ in (0, 1], applied once per step: `v ← μ(v + Δt·F/m)`.
    pub damping: f32,
    /// Shrink rate s ≥ 0 (per unit of simulated time): `L ← L + Δt·s·(αL0 − L)`.
    pub shrink_rate: f32,
    /// Time step Δt > 0 of one model step, in simulated seconds.
    pub dt: f32,
    /// Range the spring stiffness k is drawn from, `0 < k_min ≤ k_max`.
    pub stiffness: ValueRange,
    /// Range the breaking strain ε_T is drawn from, `0 ≤ ε_min ≤ ε_max`.
    pub breaking_strain: ValueRange,
    /// Mass m > 0 of every point.
    pub mass: f32,
    /// Seed of the generator that draws each spring's k and ε_T: the same seed gives the same
    /// pattern.
    pub seed: u64,
    /// Time-stepping scheme (default [`Scheme::Original`], the model as specified).
    pub scheme: Scheme,
    /// Substeps per step (default 1).
    pub substeps: Substeps,
    /// Implementation of the original scheme's step (default [`Kernel::Fast`] where it applies).
    pub kernel: Kernel,
    /// Quasistatic scheme: most relaxations one call of the step runs (default
    /// [`DEFAULT_RELAXATION_BUDGET`], at least 1). An avalanche that needs more goes on at the
    /// next call, and the step completes (the clock advances) when it ends, so one tick never
    /// runs an unbounded avalanche; the result does not depend on the budget.
    pub relaxation_budget: u32,
    /// The ground the layer lies on (default [`Substrate::NONE`]: no tethers, the model as
    /// specified). With a substrate the plain passes run (not the fast kernel); the quasistatic
    /// scheme adds the tethers to the energy it minimises.
    pub substrate: Substrate,
    /// Quasistatic scheme: how each break is relaxed (default [`EquilibriumSolver::Global`]).
    pub solver: EquilibriumSolver,
}

/// Most substeps a step may be split into, fixed or automatic: a step that needs more is refused
/// as unstable, so one tick never runs more than this many substeps.
pub const MAX_SUBSTEPS: u32 = 1024;

/// Default [`SimParams::relaxation_budget`].
pub const DEFAULT_RELAXATION_BUDGET: u32 = 64;

impl SimParams {
    /// The default parameters as a constant (see [`SimParams::default`]).
    pub const DEFAULT: Self = Self {
        alpha: 0.9,
        damping: 0.9,
        shrink_rate: 0.005,
        dt: 0.4,
        stiffness: ValueRange::new(0.5, 1.5),
        breaking_strain: ValueRange::new(0.05, 0.1),
        mass: 1.0,
        seed: 1,
        scheme: Scheme::Original,
        substeps: Substeps::Fixed(1),
        kernel: Kernel::Fast,
        relaxation_budget: DEFAULT_RELAXATION_BUDGET,
        substrate: Substrate::NONE,
        solver: EquilibriumSolver::Global,
    };

    /// The realistic preset: cracks like drying mud (clean lines, cells tens of spacings
    /// across, few specks; measured in `docs/report/crack_report.md`, the "mud" column).
    ///
    /// The quasistatic scheme (one break at a time, then equilibrium) with Δt = 4 (ten times
    /// the default: the scheme has no stability limit), weak adhesion to the ground (k_s = 0.001,
    /// k/k_s = 1000, which sets the cell size), no stiffness disorder (it turns into strain
    /// disorder and isolated breaks) and a narrow strength range ε_T in [0.05, 0.055], so that a
    /// crack, once started, runs. Meant for a lattice jittered by about 0.1 spacings
    /// ([`LatticeBuilder::jitter`](super::LatticeBuilder::jitter)), periodic or with a free
    /// rim. The local solver (radius 16) relaxes around each break: the same patterns as
    /// relaxing the whole surface each time, within the spread between seeds, at a fraction of
    /// the cost. A surface still takes far longer to dry than with the defaults
    /// (`docs/model.md` gives the cost): bake with it, or let the relaxation budget spread it
    /// over frames.
    pub const MUD: Self = Self {
        dt: 4.0,
        stiffness: ValueRange::constant(1.0),
        breaking_strain: ValueRange::new(0.05, 0.055),
        scheme: Scheme::Quasistatic { tolerance: 1e-3 },
        substrate: Substrate {
            stiffness: 0.001,
            ..Substrate::NONE
        },
        solver: EquilibriumSolver::Local { radius: 16 },
        ..Self::DEFAULT
    };
}

impl Default for SimParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// A parameter outside its allowed range.
///
/// Reflected as one opaque value (for the plugin's `ParamsRefused` message).
#[derive(Clone, Debug, PartialEq, Reflect)]
#[reflect(opaque, Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct ParamError {
    /// Name of the field, as in [`SimParams`] (for example `"alpha"` or `"stiffness.min"`).
    pub field: &'static str,
    /// The rejected value.
    pub value: f32,
    /// The allowed range, in words (for example `"in (0, 1]"`).
    pub allowed: &'static str,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "parameter {} = {} is out of range: it must be {}",
            self.field, self.value, self.allowed
        )
    }
}

impl std::error::Error for ParamError {}

impl SimParams {
    /// Checks every field: α in (0, 1], μ in (0, 1], s ≥ 0, Δt > 0, 0 < k_min ≤ k_max,
    /// 0 ≤ ε_min ≤ ε_max, m > 0, the exact scheme's damping rate ≥ 0, the quasistatic scheme's
    /// tolerance > 0, 1 to [`MAX_SUBSTEPS`] substeps, a relaxation budget of at least 1, and
    /// every value finite.
    pub fn validate(&self) -> Result<(), ParamError> {
        let check = |field, value: f32, ok: bool, allowed| {
            if value.is_finite() && ok {
                Ok(())
            } else {
                Err(ParamError {
                    field,
                    value,
                    allowed,
                })
            }
        };
        let finite = "finite";
        let (k, e) = (self.stiffness, self.breaking_strain);
        check(
            "alpha",
            self.alpha,
            self.alpha > 0.0 && self.alpha <= 1.0,
            "in (0, 1]",
        )?;
        check(
            "damping",
            self.damping,
            self.damping > 0.0 && self.damping <= 1.0,
            "in (0, 1]",
        )?;
        check(
            "shrink_rate",
            self.shrink_rate,
            self.shrink_rate >= 0.0,
            ">= 0",
        )?;
        check("dt", self.dt, self.dt > 0.0, "> 0")?;
        check("stiffness.min", k.min, k.min > 0.0, "> 0")?;
        check("stiffness.max", k.max, true, finite)?;
        check("stiffness.max", k.max, k.max >= k.min, ">= stiffness.min")?;
        check("breaking_strain.min", e.min, e.min >= 0.0, ">= 0")?;
        check("breaking_strain.max", e.max, true, finite)?;
        check(
            "breaking_strain.max",
            e.max,
            e.max >= e.min,
            ">= breaking_strain.min",
        )?;
        check("mass", self.mass, self.mass > 0.0, "> 0")?;
        match self.scheme {
            Scheme::Original => {}
            Scheme::Exact { damping_per_second } => check(
                "scheme.damping_per_second",
                damping_per_second,
                damping_per_second >= 0.0,
                ">= 0",
            )?,
            Scheme::Quasistatic { tolerance } => {
                check("scheme.tolerance", tolerance, tolerance > 0.0, "> 0")?
            }
        }
        if let EquilibriumSolver::Local { radius } = self.solver {
            check(
                "solver.radius",
                radius as f32,
                (1..=MAX_WINDOW_RADIUS).contains(&radius),
                "in 1..=1024 (MAX_WINDOW_RADIUS)",
            )?;
        }
        if let Substeps::Fixed(n) = self.substeps {
            check(
                "substeps",
                n as f32,
                (1..=MAX_SUBSTEPS).contains(&n),
                "in 1..=1024 (MAX_SUBSTEPS), or auto",
            )?;
        }
        check(
            "relaxation_budget",
            self.relaxation_budget as f32,
            self.relaxation_budget >= 1,
            ">= 1",
        )?;
        self.substrate.validate()?;
        Ok(())
    }
}
