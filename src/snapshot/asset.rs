//! Parameters as RON: [`SimParams::to_ron`] and [`SimParams::from_ron`], and the
//! [`MudParams`] asset (`*.mudparams.ron`) that a [`MudParamsHandle`] applies to a surface
//! whenever it loads or changes, so a designer tunes a preset while the game runs.

use std::fmt;

use bevy::app::{App, Plugin, PreUpdate};
use bevy::asset::io::Reader;
use bevy::asset::{
    Asset, AssetApp, AssetEvent, AssetId, AssetLoader, AssetServer, Assets, Handle, LoadContext,
};
use bevy::ecs::change_detection::{DetectChanges, Ref};
use bevy::ecs::component::Component;
use bevy::ecs::entity::Entity;
use bevy::ecs::message::MessageReader;
use bevy::ecs::system::{Query, Res};
use bevy::log::warn;
use bevy::reflect::TypePath;
use bevy::tasks::futures_lite::AsyncReadExt;

use crate::model::{ParamError, SimParams};
use crate::plugin::MudSurface;

/// Why parameters could not be read from RON.
#[non_exhaustive]
#[derive(Debug)]
pub enum ParamsFileError {
    /// The file could not be read.
    Io(std::io::Error),
    /// The text is not RON for [`SimParams`] (bad syntax, a field `SimParams` does not have, a
    /// value of the wrong type): where and why.
    Syntax {
        /// Line of the problem, from 1.
        line: usize,
        /// Column of the problem, from 1.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// The parameters read, but one is out of range.
    Invalid(ParamError),
    /// The text is longer than [`MAX_PARAMS_BYTES`]: not a parameter file (every field of
    /// [`SimParams`] written out takes well under a kilobyte).
    TooLarge {
        /// Bytes read (up to one past the limit: reading stops there).
        bytes: u64,
        /// The limit, [`MAX_PARAMS_BYTES`].
        limit: u64,
    },
    /// The file is not UTF-8 text.
    NotUtf8 {
        /// Offset of the first byte that is not part of a UTF-8 character.
        at: usize,
    },
}

/// Longest parameter text [`SimParams::from_ron`] and the [`MudParams`] loader read, in bytes
/// (1 MiB); a longer one is refused before it is parsed (the loader stops reading there).
pub const MAX_PARAMS_BYTES: usize = 1 << 20;

impl fmt::Display for ParamsFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Io(e) => write!(f, "could not read the parameters: {e}"),
            Self::Syntax {
                line,
                column,
                message,
            } => write!(f, "parameters, line {line}, column {column}: {message}"),
            Self::Invalid(e) => e.fmt(f),
            Self::TooLarge { bytes, limit } => write!(
                f,
                "parameters of {bytes} bytes or more: longer than the limit of {limit} bytes for a \
                 parameter file"
            ),
            Self::NotUtf8 { at } => write!(
                f,
                "parameters: the file is not UTF-8 text (byte {at} is not part of a character)"
            ),
        }
    }
}

impl std::error::Error for ParamsFileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Io(e) => Some(e),
            Self::Invalid(e) => Some(e),
            Self::Syntax { .. } | Self::TooLarge { .. } | Self::NotUtf8 { .. } => None,
        }
    }
}

impl SimParams {
    /// The parameters as RON, every field written (for example
    /// `(alpha: 0.9, damping: 0.9, …, scheme: Original, substeps: Fixed(1), …)`); read back by
    /// [`SimParams::from_ron`] to the same values.
    pub fn to_ron(&self) -> String {
        let pretty = ron::ser::PrettyConfig::new().struct_names(false);
        // Every field is a number, a range or a plain enum: RON writes them all.
        ron::ser::to_string_pretty(self, pretty).expect("RON writes every SimParams")
    }

    /// Parameters read from RON and validated ([`SimParams::validate`]). A field the text
    /// leaves out takes its default ([`SimParams::default`]); a field `SimParams` does not
    /// have is an error that names it. A text longer than [`MAX_PARAMS_BYTES`] is refused
    /// unread.
    ///
    /// ```
    /// # use bevy_mudcrack::prelude::*;
    /// let params = SimParams::from_ron("(alpha: 0.8, stiffness: (min: 1.0, max: 2.0))").unwrap();
    /// assert_eq!(params.alpha, 0.8);
    /// assert_eq!(params.dt, SimParams::default().dt);
    /// assert!(SimParams::from_ron("(alpha: 2.0)").unwrap_err().to_string().contains("alpha"));
    /// ```
    pub fn from_ron(text: &str) -> Result<Self, ParamsFileError> {
        if text.len() > MAX_PARAMS_BYTES {
            return Err(too_large(text.len()));
        }
        let params = parse_ron(text)?;
        params.validate().map_err(ParamsFileError::Invalid)?;
        Ok(params)
    }
}

fn too_large(bytes: usize) -> ParamsFileError {
    ParamsFileError::TooLarge {
        bytes: bytes as u64,
        limit: MAX_PARAMS_BYTES as u64,
    }
}

/// The parameters `text` gives, not validated.
fn parse_ron(text: &str) -> Result<SimParams, ParamsFileError> {
    ron::from_str(text).map_err(|e: ron::error::SpannedError| ParamsFileError::Syntax {
        line: e.span.start.line,
        column: e.span.start.col,
        message: e.code.to_string(),
    })
}

/// A parameter preset: the [`SimParams`] of a RON file (`*.mudparams.ron`, see
/// `assets/presets/clay.mudparams.ron`), loaded by the asset server once [`MudParamsPlugin`]
/// is added. Put a [`MudParamsHandle`] on a surface to give it the preset's parameters, again
/// whenever the file changes (with Bevy's `file_watcher` feature) or the asset is changed in
/// [`Assets<MudParams>`].
///
/// A file that does not read or whose values are out of range fails to load, with an error
/// that names the field; the surfaces keep the parameters they had.
#[derive(Asset, TypePath, Clone, Debug, PartialEq)]
pub struct MudParams {
    /// The parameters. A preset changed from code may hold invalid ones: [`MudParamsHandle`]
    /// validates them before applying them.
    pub params: SimParams,
}

impl MudParams {
    /// The preset of a file's bytes, as [`MudParamsLoader`] reads them: UTF-8 text of at most
    /// [`MAX_PARAMS_BYTES`] bytes, then [`SimParams::from_ron`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, ParamsFileError> {
        if bytes.len() > MAX_PARAMS_BYTES {
            return Err(too_large(bytes.len()));
        }
        let text = std::str::from_utf8(bytes).map_err(|e| ParamsFileError::NotUtf8 {
            at: e.valid_up_to(),
        })?;
        Ok(Self {
            params: SimParams::from_ron(text)?,
        })
    }
}

/// Loads [`MudParams`] from RON ([`MudParams::from_bytes`]); files ending `.mudparams.ron`.
/// It reads at most one byte past [`MAX_PARAMS_BYTES`], so a huge file is refused without
/// being read into memory.
#[derive(Default, TypePath)]
pub struct MudParamsLoader;

impl AssetLoader for MudParamsLoader {
    type Asset = MudParams;
    type Settings = ();
    type Error = ParamsFileError;

    async fn load(
        &self,
        reader: &mut dyn Reader,
        _settings: &(),
        _load_context: &mut LoadContext<'_>,
    ) -> Result<MudParams, ParamsFileError> {
        let mut bytes = Vec::new();
        AsyncReadExt::take(reader, MAX_PARAMS_BYTES as u64 + 1)
            .read_to_end(&mut bytes)
            .await
            .map_err(ParamsFileError::Io)?;
        MudParams::from_bytes(&bytes)
    }

    fn extensions(&self) -> &[&str] {
        &["mudparams.ron"]
    }
}

/// Gives the surface on its entity the parameters of a [`MudParams`] preset when the preset
/// loads and every time it changes, through [`MudSurface::set_params`] (so α, μ, s, Δt and the
/// mass apply from the next step, and the k and ε_T ranges at the next reset). The surface
/// keeps its own seed: a preset sets the look, the seed which pattern. Parameters the
/// surface already has change nothing (it is neither woken nor restarted); invalid ones are
/// refused with a warning that names the field.
///
/// ```no_run
/// # use bevy::prelude::*;
/// # use bevy_mudcrack::prelude::*;
/// fn spawn_mud(mut commands: Commands, assets: Res<AssetServer>) -> Result {
///     let lattice = Lattice::grid(64, 64).build()?;
///     commands.spawn((
///         MudSurface::new(lattice, SimParams::default())?,
///         MudParamsHandle(assets.load("presets/clay.mudparams.ron")),
///     ));
///     Ok(())
/// }
/// ```
#[derive(Component, Clone, Debug, PartialEq, Eq)]
pub struct MudParamsHandle(pub Handle<MudParams>);

/// Registers the [`MudParams`] asset and its loader, and applies presets to the surfaces with
/// a [`MudParamsHandle`] (in `PreUpdate`, before the frame's fixed steps). Needs Bevy's
/// `AssetPlugin` (in `DefaultPlugins`), added before or after it; without one it only warns.
#[derive(Debug, Clone, Copy, Default)]
pub struct MudParamsPlugin;

impl Plugin for MudParamsPlugin {
    fn build(&self, _app: &mut App) {}

    // In `finish`, so that it works whether it was added before the asset plugin or after.
    fn finish(&self, app: &mut App) {
        if !app.world().contains_resource::<AssetServer>() {
            warn!("MudParamsPlugin needs Bevy's AssetPlugin: mud parameter presets are off");
            return;
        }
        app.init_asset::<MudParams>()
            .init_asset_loader::<MudParamsLoader>()
            .add_systems(PreUpdate, apply_presets);
    }
}

/// Applies each surface's preset when its handle was added or changed, or its asset loaded
/// or changed.
fn apply_presets(
    mut events: MessageReader<AssetEvent<MudParams>>,
    presets: Res<Assets<MudParams>>,
    mut surfaces: Query<(Entity, Ref<MudParamsHandle>, &mut MudSurface)>,
) {
    let changed: Vec<AssetId<MudParams>> = events
        .read()
        .filter_map(|event| match *event {
            AssetEvent::Added { id }
            | AssetEvent::Modified { id }
            | AssetEvent::LoadedWithDependencies { id } => Some(id),
            AssetEvent::Removed { .. } | AssetEvent::Unused { .. } => None,
        })
        .collect();
    for (entity, handle, mut surface) in &mut surfaces {
        let id = handle.0.id();
        if !(handle.is_changed() || changed.contains(&id)) {
            continue;
        }
        let Some(preset) = presets.get(id) else {
            continue;
        };
        let params = SimParams {
            seed: surface.params().seed,
            ..preset.params.clone()
        };
        if params == *surface.params() {
            continue;
        }
        if let Err(e) = params.validate() {
            let path = handle
                .0
                .path()
                .map_or_else(|| format!("{id}"), ToString::to_string);
            warn!("mud surface {entity}: preset {path} not applied: {e}");
            continue;
        }
        // Validated just above (so a refused preset does not mark the surface changed).
        let _ = surface.set_params(params);
    }
}
