//! Fuzz target `mud_params_asset`: what the `MudParams` asset loader
//! (`bevy_mudcrack::snapshot::MudParamsLoader`) does with a file's bytes,
//! [`MudParams::from_bytes`], on any bytes: a preset that loads is valid, anything else an
//! error that says why.

#![allow(dead_code)]

use bevy_mudcrack::MudParams;

/// The target's body.
pub fn run(data: &[u8]) {
    match MudParams::from_bytes(data) {
        Ok(preset) => preset.params.validate().expect("a loaded preset is valid"),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}
