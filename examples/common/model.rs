//! The model an example's surface runs: the mud preset (the default) or the seed model, and the
//! simulation plugin as a scripted run needs it.

use bevy_mudcrack::prelude::*;

/// Which model a surface runs (`--large-patch` in `drying_mud`, `--model` in `drying_mud_2d`).
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Model {
    /// `SimParams::MUD` on a lattice jittered by 0.1 spacings, paced by `DryingPace`.
    Mud,
    /// The seed model (`SimParams::default()`).
    Seed,
}

impl Model {
    /// The model's parameters with `seed`.
    pub fn params(self, seed: u64) -> SimParams {
        let preset = match self {
            Self::Mud => SimParams::MUD,
            Self::Seed => SimParams::default(),
        };
        SimParams { seed, ..preset }
    }

    /// How far the lattice's points are jittered, in spacings: the mud preset's cracks follow a
    /// regular grid's three directions, and a jitter of 0.1 breaks them up.
    pub fn jitter(self) -> f32 {
        match self {
            Self::Mud => 0.1,
            Self::Seed => 0.0,
        }
    }
}

/// The simulation plugin. In a scripted run (`--frames`) an avalanche is not cut by time (it
/// still carries over ticks by `SimParams::relaxation_budget`), so that the picture does not
/// depend on the machine's speed; interactively the plugin's 1 ms a tick applies.
pub fn mud_plugin(scripted: bool) -> MudPlugin {
    if scripted {
        MudPlugin::default().with_avalanche_time_per_tick(None)
    } else {
        MudPlugin::default()
    }
}
