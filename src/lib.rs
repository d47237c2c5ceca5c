#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

/// Declares an internal item `pub` with the `unstable` feature (for this crate's own tests,
/// benches and tools) and `pub(crate)` without it.
macro_rules! unstable_pub {
    ($(#[$meta:meta])* $kind:ident $($item:tt)*) => {
        $(#[$meta])*
        #[cfg(feature = "unstable")]
        pub $kind $($item)*

        $(#[$meta])*
        #[cfg(not(feature = "unstable"))]
        #[allow(dead_code, unused_imports)]
        pub(crate) $kind $($item)*
    };
}

pub mod bake;
pub mod crack_edges;
pub mod headless;
pub mod model;
pub mod plugin;
#[cfg(feature = "render")]
pub mod render;
#[cfg(feature = "serialize")]
pub mod snapshot;
#[cfg(feature = "egui")]
pub mod ui;

pub use model::{
    AlphaMask, EquilibriumSolver, FixedPoints, Kernel, Lattice, LatticeBuilder, LatticeError,
    ParamError, Polygon, Scheme, SimParams, StateError, StopReason, Substeps, Surface,
    SurfaceError, ValueRange,
};
pub use plugin::{
    BandThreads, CracksFormed, DryingPace, MudDiagnosticsPlugin, MudPlugin, MudSurface, MudSystems,
    ParamsRefused, SimulationTotals, SleepSettings, Sleeping, SpringBroken, StepBudget,
    SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceDiverged, SurfaceHealth, SurfacePoints,
    SurfaceSettled, SurfaceSprings, SurfaceStopped, SurfaceWoke,
};
#[allow(deprecated)]
pub use plugin::{MudcrackPlugin, MudcrackSystems};
#[cfg(feature = "serialize")]
pub use snapshot::{MudParams, MudParamsHandle, MudParamsPlugin, SnapshotError, SurfaceSnapshot};

/// Everything a game usually needs: `use bevy_mudcrack::prelude::*;`.
///
/// [`Polygon`] is not in it: `bevy::prelude` has a `Polygon` of its own (a primitive shape),
/// and the two globs together would make the name ambiguous. Name it `bevy_mudcrack::Polygon`.
pub mod prelude {
    pub use crate::model::{
        AlphaMask, FixedPoints, Kernel, Lattice, LatticeError, ParamError, Scheme, SimParams,
        StopReason, Substeps, Surface, SurfaceError, ValueRange,
    };
    pub use crate::plugin::{
        BandThreads, CracksFormed, DryingPace, MudDiagnosticsPlugin, MudPlugin, MudSurface,
        MudSystems, ParamsRefused, SimulationTotals, SleepSettings, Sleeping, SpringBroken,
        StepBudget, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceDiverged, SurfaceHealth,
        SurfacePoints, SurfaceSettled, SurfaceSprings, SurfaceStopped, SurfaceWoke,
    };
    #[allow(deprecated)]
    pub use crate::plugin::{MudcrackPlugin, MudcrackSystems};
    #[cfg(feature = "render")]
    pub use crate::render::{MudBaseMaterial, MudDraw2d, MudLayers, MudRenderPlugin, MudStyle};
    #[cfg(feature = "serialize")]
    pub use crate::snapshot::{
        MudParams, MudParamsHandle, MudParamsPlugin, SnapshotError, SnapshotQuery, SurfaceSnapshot,
    };
    #[cfg(feature = "egui")]
    #[allow(deprecated)]
    pub use crate::ui::MudcrackUiPlugin;
    #[cfg(feature = "egui")]
    pub use crate::ui::{MudSurfaceLabel, MudUiPlugin};
}
