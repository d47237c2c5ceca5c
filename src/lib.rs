#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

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
    FixedPoints, Lattice, LatticeBuilder, LatticeError, ParamError, SimParams, StateError,
    StopReason, Surface, SurfaceError, ValueRange,
};
pub use plugin::{
    BandThreads, MudSurface, MudSurfaceBundle, MudcrackPlugin, MudcrackSystems, SpringBroken,
    StepBudget, SurfaceBreaks, SurfaceClock, SurfaceControl, SurfaceHealth, SurfacePoints,
    SurfaceSprings,
};
#[cfg(feature = "serialize")]
pub use snapshot::{MudParams, MudParamsHandle, MudParamsPlugin, SnapshotError, SurfaceSnapshot};

/// Everything a game usually needs: `use bevy_mudcrack::prelude::*;`.
pub mod prelude {
    pub use crate::model::{FixedPoints, Lattice, SimParams, SurfaceError, ValueRange};
    pub use crate::plugin::{
        MudSurface, MudcrackPlugin, MudcrackSystems, SpringBroken, StepBudget, SurfaceClock,
        SurfaceControl, SurfaceHealth, SurfacePoints, SurfaceSprings,
    };
    #[cfg(feature = "render")]
    pub use crate::render::{MudLayers, MudRenderPlugin, MudStatsPlugin, MudStyle};
    #[cfg(feature = "serialize")]
    pub use crate::snapshot::{
        MudParams, MudParamsHandle, MudParamsPlugin, SnapshotError, SnapshotQuery, SurfaceSnapshot,
    };
    #[cfg(feature = "egui")]
    pub use crate::ui::{MudSurfaceLabel, MudcrackUiPlugin};
}
