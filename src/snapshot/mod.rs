//! Save and load (feature `serialize`): a [`SurfaceSnapshot`] holds everything a surface needs
//! to go on, written and read in a documented, versioned byte format
//! ([`SurfaceSnapshot::to_bytes`], [`SurfaceSnapshot::from_bytes`]; see
//! `docs/snapshot-format.md`); the parameters alone read and write RON
//! ([`SimParams::to_ron`], [`SimParams::from_ron`]) and load as a hot-reloadable asset,
//! [`MudParams`].
//!
//! A surface loaded from a snapshot taken at step N and run for M steps is bit for bit the
//! surface run for N + M steps, with any scheme and kernel: the snapshot carries the state
//! arrays and what of the kernels' workspaces later steps depend on (a quasistatic step still
//! under way, the cached stable step, the solver's warm start, the fast kernel's step count).
//!
//! How a game saves a surface and loads it again:
//!
//! ```
//! # use bevy::prelude::*;
//! # use bevy_mudcrack::prelude::*;
//! # fn main() -> Result<(), BevyError> {
//! # let mut world = World::new();
//! # let lattice = Lattice::grid(8, 8).build()?;
//! # let mud = world.spawn(MudSurface::new(lattice, SimParams::default())?).id();
//! # let path = std::env::temp_dir().join(format!("mud-{}.snap", std::process::id()));
//! let bytes = SurfaceSnapshot::capture(&world, mud)?.to_bytes(); // save
//! std::fs::write(&path, bytes)?;
//! let bytes = std::fs::read(&path)?; // load
//! let snapshot = SurfaceSnapshot::from_bytes(&bytes)?;
//! world.spawn(MudSurface::from_snapshot(snapshot)?);
//! # std::fs::remove_file(&path)?;
//! # Ok(()) }
//! ```
//!
//! In a system, [`SnapshotQuery`] reads a surface (`query.get(entity)?.snapshot()`), and
//! `commands.spawn(MudSurface::from_snapshot(snapshot)?)` spawns one.

mod asset;
mod ecs;
mod format;

use std::fmt;
use std::sync::Arc;

use bevy::ecs::entity::Entity;

use crate::model::fast::FastGrid;
use crate::model::schemes::{CarriedState, SchemeWorkspace};
use crate::model::{Lattice, default_max_lattice_bytes};
use crate::model::{
    LatticeError, ParamError, PointArrays, SimParams, SpringArrays, StateError, Surface,
    check_shapes,
};

pub use asset::{
    MAX_PARAMS_BYTES, MudParams, MudParamsHandle, MudParamsLoader, MudParamsPlugin, ParamsFileError,
};
pub use ecs::{SnapshotQuery, SnapshotQueryItem};
pub use format::{FORMAT_VERSION, HEADER_LEN, MAGIC};

/// Largest step count a snapshot may hold (2^62): far past any run, and far enough from
/// `u64::MAX` that counting on never overflows.
const MAX_STEPS: u64 = 1 << 62;

/// Everything a surface needs to go on from where it was: its lattice, parameters, clock,
/// point and spring arrays (positions, velocities, masses, fixed flags, rest lengths,
/// stiffness, breaking strains, alive flags, broken count), and what of the kernels'
/// workspaces later steps depend on. Surfaces of the plugin also keep their pause and
/// single-step requests, whether they sleep, and whether new parameters were still to be
/// applied.
///
/// Take one with [`Surface::snapshot`], [`SurfaceSnapshot::capture`] or
/// [`SnapshotQuery`]; write it with [`SurfaceSnapshot::to_bytes`] (the versioned format of
/// `docs/snapshot-format.md`) and read it back with [`SurfaceSnapshot::from_bytes`], which
/// says what is wrong with bytes that are not a snapshot of this build's format and never
/// panics; go on with [`Surface::from_snapshot`] or [`MudSurface::from_snapshot`]
/// (`crate::MudSurface`). Running a surface loaded from a snapshot of step N for M steps gives
/// the state of N + M steps, bit for bit.
///
/// `SurfaceSnapshot` is also `Serialize` and `Deserialize`, to sit inside a game's own save
/// format; that writes the payload alone (no magic, version or checksum), in the current
/// layout.
///
/// What is not kept: the springs that broke in the last step (`Surface::last_breaks`,
/// `SurfaceBreaks`), and why a stopped surface stopped, which is kept as text only
/// ([`SurfaceSnapshot::stopped`]): a surface saved stopped loads running, as after new
/// parameters, and stops again if its next step still diverges. Springs' ends are always the
/// lattice's.
///
/// [`MudSurface::from_snapshot`]: crate::MudSurface::from_snapshot
#[derive(Clone, PartialEq)]
pub struct SurfaceSnapshot {
    pub(crate) lattice: Arc<Lattice>,
    pub(crate) params: SimParams,
    pub(crate) time: f64,
    pub(crate) steps: u64,
    pub(crate) points: PointArrays,
    pub(crate) springs: SpringArrays,
    pub(crate) carried: CarriedState,
    /// Steps the fast kernel's workspace had taken, when it had one.
    pub(crate) fast_steps: Option<u64>,
    pub(crate) ecs: EcsState,
    pub(crate) stopped: Option<String>,
}

/// What the plugin keeps of a surface beside the model's state.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct EcsState {
    /// [`SurfaceControl::is_paused`](crate::SurfaceControl::is_paused).
    pub paused: bool,
    /// Single steps asked for and not taken yet.
    pub single_steps: u32,
    /// A reset asked for and not done yet.
    pub reset: Option<ResetRequest>,
    /// Whether the surface slept ([`Sleeping`](crate::plugin::Sleeping)).
    pub sleeping: bool,
    /// Whether the parameters had been applied to the state.
    pub params: ParamsApplied,
    /// The plugin's cached kinetic energy bound of the surface.
    pub energy_bound: Option<f64>,
}

/// A reset asked for ([`SurfaceControl::reset`](crate::SurfaceControl::reset)) and not done
/// yet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) enum ResetRequest {
    /// With the same seed.
    SameSeed,
    /// With this seed.
    Seed(u64),
}

impl ResetRequest {
    /// The request as [`SurfaceControl`](crate::SurfaceControl) keeps it.
    pub fn of(reset: Option<Option<u64>>) -> Option<Self> {
        reset.map(|seed| seed.map_or(Self::SameSeed, Self::Seed))
    }

    /// The request as [`SurfaceControl`](crate::SurfaceControl) keeps it.
    pub fn seed(self) -> Option<u64> {
        match self {
            Self::SameSeed => None,
            Self::Seed(seed) => Some(seed),
        }
    }
}

/// Whether a surface's parameters had been applied to its state when it was saved.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub(crate) enum ParamsApplied {
    /// Not yet: the surface had not had a tick since it was spawned.
    Never,
    /// Yes (always, for a model [`Surface`]).
    #[default]
    Current,
    /// New ones were accepted and are applied at the next tick.
    Changed,
}

/// A snapshot's state, taken apart to build a surface from it.
pub(crate) struct Restored {
    pub lattice: Arc<Lattice>,
    pub params: SimParams,
    pub time: f64,
    pub steps: u64,
    pub points: PointArrays,
    pub springs: SpringArrays,
    pub scheme: SchemeWorkspace,
    pub fast: Option<FastGrid>,
    pub ecs: EcsState,
}

impl SurfaceSnapshot {
    /// The snapshot of a surface's model state, with the plugin's part at its defaults.
    pub(crate) fn of_state(
        lattice: &Arc<Lattice>,
        params: &SimParams,
        (time, steps): (f64, u64),
        points: &PointArrays,
        springs: &SpringArrays,
        scheme: &SchemeWorkspace,
        fast: Option<&FastGrid>,
    ) -> Self {
        Self {
            lattice: Arc::clone(lattice),
            params: params.clone(),
            time,
            steps,
            points: points.clone(),
            springs: springs.clone(),
            carried: scheme.carried(points, springs, params),
            fast_steps: fast.map(FastGrid::steps),
            ecs: EcsState::default(),
            stopped: None,
        }
    }

    /// Checks that the snapshot describes a surface that can run: valid parameters, arrays
    /// that fit the lattice, springs that are the lattice's, a finite clock, and kernel state
    /// that fits the arrays and parameters.
    pub(crate) fn check(&self) -> Result<(), SnapshotError> {
        let invalid = |e| Err(SnapshotError::Invalid(e));
        if let Err(e) = self.params.validate() {
            return invalid(InvalidSnapshot::Params(e));
        }
        if let Err(e) = check_shapes(&self.lattice, &self.points, &self.springs) {
            return invalid(InvalidSnapshot::State(e));
        }
        let inconsistent = |what| invalid(InvalidSnapshot::Inconsistent(what));
        if self.springs.ends != self.lattice.springs() {
            return inconsistent("springs.ends: not the lattice's springs");
        }
        if !(self.time.is_finite() && self.time >= 0.0) {
            return inconsistent("clock.time: not a finite time ≥ 0");
        }
        if self.steps > MAX_STEPS || self.fast_steps.is_some_and(|s| s > MAX_STEPS) {
            return inconsistent("clock.steps: past 2^62 steps");
        }
        match (self.carried).check(self.points.len(), self.springs.len(), &self.params) {
            Ok(()) => Ok(()),
            Err(what) => inconsistent(what),
        }
    }

    /// Takes the snapshot apart into the state of a surface, after [`SurfaceSnapshot::check`].
    pub(crate) fn restore(self) -> Result<Restored, SnapshotError> {
        self.check()?;
        let mut scheme = SchemeWorkspace::default();
        scheme.restore_carried(self.carried, &self.points, &self.springs, &self.params);
        let grid = self.lattice.grid_rows().cloned();
        let fast = self
            .fast_steps
            .zip(grid)
            .map(|(steps, grid)| FastGrid::for_rows(grid, 1).with_steps(steps));
        Ok(Restored {
            lattice: self.lattice,
            params: self.params,
            time: self.time,
            steps: self.steps,
            points: self.points,
            springs: self.springs,
            scheme,
            fast,
            ecs: self.ecs,
        })
    }

    /// The bytes of the snapshot in the current format ([`FORMAT_VERSION`]): a 24-byte header
    /// (magic, version, payload length, CRC-32 of the payload) and the postcard payload; see
    /// `docs/snapshot-format.md`.
    pub fn to_bytes(&self) -> Vec<u8> {
        format::encode(&format::Payload::from(self), &format::Extension::from(self))
    }

    /// Reads a snapshot written by [`SurfaceSnapshot::to_bytes`], refusing a lattice whose
    /// state would need more memory than [`default_max_lattice_bytes`].
    ///
    /// Never panics: bytes that are not a snapshot give [`SnapshotError::NotASnapshot`], too
    /// few bytes [`SnapshotError::Truncated`], damaged ones [`SnapshotError::Corrupt`], a newer
    /// format [`SnapshotError::FutureVersion`], and a snapshot that decodes but cannot run
    /// [`SnapshotError::Invalid`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, SnapshotError> {
        Self::from_bytes_with_limit(bytes, default_max_lattice_bytes())
    }

    /// [`SurfaceSnapshot::from_bytes`] with the caller's limit on the lattice's simulation
    /// state, in bytes ([`state_bytes`](crate::model::state_bytes)).
    pub fn from_bytes_with_limit(bytes: &[u8], max_bytes: u64) -> Result<Self, SnapshotError> {
        let (payload, extension) = format::decode(bytes)?;
        payload.into_snapshot(extension, max_bytes)
    }

    /// The lattice.
    pub fn lattice(&self) -> &Arc<Lattice> {
        &self.lattice
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Simulated time, in seconds.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Steps taken since the surface was made or last reset.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// The point arrays.
    pub fn points(&self) -> &PointArrays {
        &self.points
    }

    /// The spring arrays.
    pub fn springs(&self) -> &SpringArrays {
        &self.springs
    }

    /// Whether the surface was paused ([`SurfaceControl::pause`](crate::SurfaceControl::pause);
    /// always `false` for a model [`Surface`]).
    pub fn is_paused(&self) -> bool {
        self.ecs.paused
    }

    /// Whether the surface slept ([`Sleeping`](crate::plugin::Sleeping); always `false` for a
    /// model [`Surface`]). It loads asleep.
    pub fn is_sleeping(&self) -> bool {
        self.ecs.sleeping
    }

    /// Why the surface had stopped, if it had (its divergence or stop reason, as text).
    pub fn stopped(&self) -> Option<&str> {
        self.stopped.as_deref()
    }
}

impl fmt::Debug for SurfaceSnapshot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SurfaceSnapshot")
            .field("points", &self.points.len())
            .field("springs", &self.springs.len())
            .field("broken", &self.springs.broken)
            .field("steps", &self.steps)
            .field("time", &self.time)
            .field("params", &self.params)
            .field("stopped", &self.stopped)
            .finish_non_exhaustive()
    }
}

impl serde::Serialize for SurfaceSnapshot {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let extension = format::Extension::from(self);
        let payload = (format::Payload::from(self), &extension, &extension.v3);
        serde::Serialize::serialize(&payload, serializer)
    }
}

impl<'de> serde::Deserialize<'de> for SurfaceSnapshot {
    /// Reads the triple [`Serialize`](serde::Serialize) writes; in self-describing formats also
    /// the pair of 0.5 and earlier (payload and version-2 extension), as the global solver.
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Parts;
        impl<'de> serde::de::Visitor<'de> for Parts {
            type Value = (format::Payload, format::Extension);
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a snapshot's payload and extensions")
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Self::Value, A::Error> {
                use serde::de::Error;
                let payload = seq
                    .next_element()?
                    .ok_or_else(|| A::Error::invalid_length(0, &self))?;
                let mut extension: format::Extension = seq
                    .next_element()?
                    .ok_or_else(|| A::Error::invalid_length(1, &self))?;
                if let Some(v3) = seq.next_element()? {
                    extension.v3 = v3;
                }
                Ok((payload, extension))
            }
        }
        let (payload, extension) = deserializer.deserialize_tuple(3, Parts)?;
        payload
            .into_snapshot(extension, default_max_lattice_bytes())
            .map_err(serde::de::Error::custom)
    }
}

impl Surface {
    /// Everything the surface needs to go on ([`SurfaceSnapshot`]): loading it with
    /// [`Surface::from_snapshot`] and running M steps gives this surface's state after M more
    /// steps, bit for bit.
    pub fn snapshot(&self) -> SurfaceSnapshot {
        let clock = (self.time, self.steps);
        let (points, springs) = (&self.points, &self.springs);
        let fast = self.fast.as_ref();
        let snapshot = SurfaceSnapshot::of_state(
            &self.lattice,
            &self.params,
            clock,
            points,
            springs,
            &self.workspace,
            fast,
        );
        SurfaceSnapshot {
            stopped: self.divergence.as_ref().map(ToString::to_string),
            ..snapshot
        }
    }

    /// The surface a snapshot was taken of, where it was; `Err` when the snapshot cannot run
    /// (see [`SnapshotError::Invalid`]). The plugin's part of a snapshot (pause, sleep) does not
    /// apply to a model surface.
    pub fn from_snapshot(snapshot: SurfaceSnapshot) -> Result<Self, SnapshotError> {
        let r = snapshot.restore()?;
        Ok(Self {
            lattice: r.lattice,
            params: r.params,
            points: r.points,
            springs: r.springs,
            time: r.time,
            steps: r.steps,
            last_breaks: Vec::new(),
            workspace: r.scheme,
            divergence: None,
            fast: r.fast,
        })
    }
}

impl From<&Surface> for SurfaceSnapshot {
    fn from(surface: &Surface) -> Self {
        surface.snapshot()
    }
}

impl TryFrom<SurfaceSnapshot> for Surface {
    type Error = SnapshotError;

    fn try_from(snapshot: SurfaceSnapshot) -> Result<Self, SnapshotError> {
        Self::from_snapshot(snapshot)
    }
}

/// Why a snapshot could not be read, loaded or taken. Each variant says which: not a snapshot,
/// cut short, damaged, from a newer format, or decoded but unable to run.
#[non_exhaustive]
#[derive(Clone, Debug, PartialEq)]
pub enum SnapshotError {
    /// The bytes do not start with the snapshot magic ([`MAGIC`]): not a snapshot at all.
    NotASnapshot,
    /// The bytes end before the snapshot does (a file cut short).
    Truncated {
        /// Bytes the snapshot needs (its header, or header and payload as the header says).
        expected: u64,
        /// Bytes there are.
        got: u64,
    },
    /// The bytes were damaged: the checksum, the header or the payload is wrong.
    Corrupt(Corruption),
    /// The snapshot was written in a newer format than this build reads.
    FutureVersion {
        /// The format version of the snapshot.
        found: u16,
        /// The newest version this build reads ([`FORMAT_VERSION`]).
        supported: u16,
    },
    /// The snapshot decodes but does not describe a surface that can run.
    Invalid(InvalidSnapshot),
    /// The allocator could not provide memory for one of the state's arrays.
    OutOfMemory {
        /// Which array.
        what: &'static str,
        /// Bytes asked for.
        bytes: u64,
    },
    /// [`SurfaceSnapshot::capture`]: the entity is not a mud surface (it has no
    /// [`MudSurface`](crate::MudSurface), lacks a state component, or does not exist).
    NotASurface(Entity),
}

/// How the bytes of a snapshot were damaged.
#[non_exhaustive]
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Corruption {
    /// The payload's CRC-32 is not the one in the header.
    Checksum {
        /// The checksum in the header.
        stored: u32,
        /// The checksum of the payload as read.
        computed: u32,
    },
    /// A header field has a value no writer uses.
    Header(&'static str),
    /// The payload (its checksum right) does not decode: the message says where.
    Payload(String),
    /// Bytes past the end of the snapshot.
    TrailingBytes(u64),
}

/// What is wrong with a snapshot that decodes but cannot run.
#[non_exhaustive]
#[derive(Clone, Debug, PartialEq)]
pub enum InvalidSnapshot {
    /// The lattice is invalid, or too large for the memory limit.
    Lattice(LatticeError),
    /// A parameter is out of range.
    Params(ParamError),
    /// A state array does not fit the lattice.
    State(StateError),
    /// Values that do not fit together; the text names the field and the problem.
    Inconsistent(&'static str),
}

impl fmt::Display for SnapshotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotASnapshot => write!(
                f,
                "not a mud surface snapshot: the bytes do not start with the snapshot magic"
            ),
            Self::Truncated { expected, got } => write!(
                f,
                "truncated snapshot: it needs {expected} bytes but there are only {got}"
            ),
            Self::Corrupt(c) => write!(f, "corrupt snapshot: {c}"),
            Self::FutureVersion { found, supported } => write!(
                f,
                "snapshot of format version {found}, newer than this build reads (up to \
                 version {supported}): load it with a newer bevy_mudcrack"
            ),
            Self::Invalid(e) => write!(f, "invalid snapshot: {e}"),
            Self::OutOfMemory { what, bytes } => write!(
                f,
                "out of memory: could not allocate {bytes} bytes for the snapshot's {what}"
            ),
            Self::NotASurface(entity) => write!(
                f,
                "entity {entity} is not a mud surface (no MudSurface or a state component \
                 missing)"
            ),
        }
    }
}

impl fmt::Display for Corruption {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Checksum { stored, computed } => write!(
                f,
                "the payload's checksum is {computed:#010x}, not {stored:#010x} as the header \
                 says"
            ),
            Self::Header(what) => write!(f, "bad header: {what}"),
            Self::Payload(what) => write!(f, "the payload does not decode: {what}"),
            Self::TrailingBytes(n) => write!(f, "{n} bytes past the end of the snapshot"),
        }
    }
}

impl fmt::Display for InvalidSnapshot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Lattice(e) => e.fmt(f),
            Self::Params(e) => e.fmt(f),
            Self::State(e) => e.fmt(f),
            Self::Inconsistent(what) => what.fmt(f),
        }
    }
}

impl std::error::Error for SnapshotError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Invalid(e) => Some(e),
            _ => None,
        }
    }
}

impl std::error::Error for InvalidSnapshot {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Lattice(e) => Some(e),
            Self::Params(e) => Some(e),
            Self::State(e) => Some(e),
            Self::Inconsistent(_) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_saved_state_whose_arrays_do_not_fit_the_lattice_is_refused() {
        use super::{InvalidSnapshot, SnapshotError, SurfaceSnapshot};
        use crate::model::{Lattice, SimParams, Surface};
        // Arrays shortened before saving (from outside the crate, the accessors cannot).
        let lattice = Lattice::grid(8, 8).build().unwrap();
        let mut short = Surface::new(lattice, SimParams::default()).unwrap();
        short.points.positions.pop();
        let e = SurfaceSnapshot::from_bytes(&short.snapshot().to_bytes()).unwrap_err();
        match &e {
            SnapshotError::Invalid(InvalidSnapshot::State(s)) => {
                assert_eq!((s.array, s.len, s.expected), ("points.positions", 63, 64))
            }
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            Surface::from_snapshot(short.snapshot()),
            Err(SnapshotError::Invalid(InvalidSnapshot::State(_)))
        ));
    }
}
