//! The drying-crack model in plain Rust, with Bevy's math types and no ECS.
//!
//! Everything the simulation needs lives here so it can be tested and benchmarked without an
//! [`App`](bevy::app::App): a [`Lattice`] describes where the points and springs are, a
//! [`SimParams`] holds the model parameters, and a [`Surface`] owns the struct-of-arrays state
//! ([`PointArrays`], [`SpringArrays`]) that the passes in `step` advance.
//!
//! Layers, each using only those above it in this list: `periodic` (the minimum image);
//! `grid_rows` (a grid's rows as runs of columns, for the fast kernel); `lattice` and `params`; `shapes`
//! (masked lattices); `state` (the
//! arrays); `step` (the passes as written) and `stability` (stable steps); `divergence` (why a
//! surface stops) and `health` (state checks); `fast` and `schemes` (the kernels); `surface`
//! (the driver). `analysis` (crack statistics of a pattern) uses only `lattice`.

pub mod analysis;
pub mod divergence;
pub mod grid_rows;
unstable_pub! {
    /// The fast kernel's internals (its workspace, band executors and threads): public only with
    /// the `unstable` feature, for the crate's tests and benchmarks.
    mod fast;
}
pub mod health;
pub mod lattice;
pub mod params;
pub mod periodic;
pub mod schemes;
mod settle;
pub mod shapes;
pub mod stability;
mod state;
unstable_pub! {
    /// The three passes of the original step as the model specifies them: public only with the
    /// `unstable` feature (a game steps a [`Surface`] or the plugin).
    mod step;
}
pub mod substrate;
pub mod surface;
pub(crate) mod union_find;

pub use analysis::{AnalysisError, CrackStats, Junction, JunctionKind};
pub use divergence::{Divergence, DivergenceCause};
pub use grid_rows::{GridRows, Run};
pub use health::{StateError, StopReason, check_shapes, check_state};
pub use lattice::{
    FixedPoints, GridLayout, Lattice, LatticeBuilder, LatticeError, MAX_JITTER,
    default_max_lattice_bytes, state_bytes,
};
pub use params::{
    DEFAULT_RELAXATION_BUDGET, EquilibriumSolver, Kernel, MAX_SUBSTEPS, MAX_WINDOW_RADIUS,
    ParamError, Scheme, SimParams, Substeps, Substrate, ValueRange,
};
pub use schemes::SchemeWorkspace;
unstable_pub! {
    use schemes::original_step_checked;
}
pub use schemes::{Shrink, StepInfo, advance};
pub use settle::SettleCheck;
pub use shapes::{AlphaMask, Polygon};
pub use stability::{StableStep, stable_step};
#[cfg(feature = "serialize")]
pub(crate) use state::spring_draws;
pub use state::{IndexOutOfRange, PointArrays, SpringArrays, SurfaceError};
pub use surface::Surface;
