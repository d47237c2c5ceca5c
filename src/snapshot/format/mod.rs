//! The byte format of a snapshot (`docs/snapshot-format.md`): a fixed header, then a postcard
//! payload whose layout is [`Payload`]'s.
//!
//! The payload stores each array the most compact way that gives back the same bits: one value
//! for an array whose entries are all the same (the rest lengths of a grid, the masses, the
//! velocities of a surface at rest), nothing for one that is the lattice's or follows from the
//! parameters, bitsets for flags, and the seeded draws of k and ε_T as the checksum of the
//! values they give.

use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::{Corruption, EcsState, InvalidSnapshot, SnapshotError, SurfaceSnapshot};
use crate::model::schemes::CarriedState;
use crate::model::schemes::quasistatic::Pending;
use crate::model::spring_draws;
use crate::model::stability::StableStep;
mod columns;
mod lattice;

use crate::model::{
    EquilibriumSolver, Kernel, PointArrays, Scheme, SimParams, SpringArrays, Substeps, Substrate,
    ValueRange,
};
use columns::{
    Bits, Column, Exact as _, collected, draws_checksum, dvec2s, inconsistent, invalid, same_bits,
    vec2, wire_dvec2s, wrong_length,
};
use lattice::LatticeWire;

/// The first 8 bytes of every snapshot.
pub const MAGIC: [u8; 8] = *b"MUDCRACK";
/// The format version [`SurfaceSnapshot::to_bytes`] writes, and the newest one
/// [`SurfaceSnapshot::from_bytes`] reads.
pub const FORMAT_VERSION: u16 = 3;
/// Bytes of the header: magic (8), version (2), reserved (2), payload length (8), CRC-32 (4).
pub const HEADER_LEN: usize = 24;

/// The payload of format version 1, in postcard's encoding (fields in this order; see
/// `docs/snapshot-format.md`); version 2 follows it with an [`Extension`], version 3 with an
/// [`Extension`] and an [`Extension3`]. Any change to it, or
/// to the serde layout of [`ParamsV1`] and [`StableStep`], is a new format version.
#[derive(Serialize, Deserialize)]
pub(super) struct Payload {
    lattice: LatticeWire,
    params: ParamsV1,
    time: f64,
    steps: u64,
    positions: Vec<[f32; 2]>,
    velocities: Column<[f32; 2]>,
    forces: Column<[f32; 2]>,
    masses: Column<f32>,
    /// `None`: the lattice's.
    fixed: Option<Bits>,
    /// `None`: the lattice's.
    initial_lengths: Option<Column<f32>>,
    rest_lengths: Column<f32>,
    /// `None`: α·L0 of each spring.
    target_lengths: Option<Column<f32>>,
    draws: Draws,
    alive: Bits,
    broken: u64,
    scheme: SchemeWire,
    fast_steps: Option<u64>,
    ecs: EcsState,
    stopped: Option<String>,
}

/// What format version 2 adds after the version-1 payload: the substrate and its tethers.
#[derive(Serialize, Deserialize, Default)]
pub(super) struct Extension {
    /// `None`: no substrate ([`Substrate::NONE`]).
    substrate: Option<SubstrateWire>,
    /// `None`: no tethers made yet.
    anchors: Option<Vec<[f32; 2]>>,
    tethered: Option<Bits>,
    /// Read and written after the version-2 fields (format version 3).
    #[serde(skip)]
    pub(super) v3: Extension3,
}

/// What format version 3 adds after version 2's extension: the quasistatic scheme's solver and
/// the window a local solver's avalanche under way relaxes next.
#[derive(Serialize, Deserialize, Default)]
pub(super) struct Extension3 {
    solver: EquilibriumSolver,
    window_around: Option<u32>,
}

/// [`Substrate`] with its infinite limits as `None`, so that formats without infinities (JSON)
/// carry it too.
#[derive(Serialize, Deserialize)]
struct SubstrateWire {
    stiffness: f32,
    slip_force: Option<f32>,
    detach_distance: Option<f32>,
}

impl SubstrateWire {
    fn of(s: &Substrate) -> Option<Self> {
        let finite = |v: f32| v.is_finite().then_some(v);
        (*s != Substrate::NONE).then(|| Self {
            stiffness: s.stiffness,
            slip_force: finite(s.slip_force),
            detach_distance: finite(s.detach_distance),
        })
    }

    fn substrate(wire: Option<Self>) -> Substrate {
        wire.map_or(Substrate::NONE, |w| Substrate {
            stiffness: w.stiffness,
            slip_force: w.slip_force.unwrap_or(f32::INFINITY),
            detach_distance: w.detach_distance.unwrap_or(f32::INFINITY),
        })
    }
}

impl From<&SurfaceSnapshot> for Extension {
    fn from(s: &SurfaceSnapshot) -> Self {
        let points = &s.points;
        let made = !points.anchors.is_empty();
        Self {
            substrate: SubstrateWire::of(&s.params.substrate),
            anchors: made.then(|| points.anchors.iter().map(|p| p.to_array()).collect()),
            tethered: made.then(|| Bits::of(&points.tethered)),
            v3: Extension3 {
                solver: s.params.solver,
                window_around: s.carried.pending.and_then(|p| p.window_around),
            },
        }
    }
}

/// [`SimParams`] as format version 1 lays it out: every field up to `relaxation_budget`; the
/// fields added since are in the [`Extension`].
#[derive(Serialize, Deserialize)]
struct ParamsV1 {
    alpha: f32,
    damping: f32,
    shrink_rate: f32,
    dt: f32,
    stiffness: ValueRange,
    breaking_strain: ValueRange,
    mass: f32,
    seed: u64,
    scheme: Scheme,
    substeps: Substeps,
    kernel: Kernel,
    relaxation_budget: u32,
}

impl ParamsV1 {
    fn of(p: &SimParams) -> Self {
        Self {
            alpha: p.alpha,
            damping: p.damping,
            shrink_rate: p.shrink_rate,
            dt: p.dt,
            stiffness: p.stiffness,
            breaking_strain: p.breaking_strain,
            mass: p.mass,
            seed: p.seed,
            scheme: p.scheme,
            substeps: p.substeps,
            kernel: p.kernel,
            relaxation_budget: p.relaxation_budget,
        }
    }

    fn with(self, substrate: Substrate) -> SimParams {
        SimParams {
            alpha: self.alpha,
            damping: self.damping,
            shrink_rate: self.shrink_rate,
            dt: self.dt,
            stiffness: self.stiffness,
            breaking_strain: self.breaking_strain,
            mass: self.mass,
            seed: self.seed,
            scheme: self.scheme,
            substeps: self.substeps,
            kernel: self.kernel,
            relaxation_budget: self.relaxation_budget,
            substrate,
            solver: EquilibriumSolver::Global,
        }
    }
}

/// The springs' k and ε_T: as drawn from the parameters' seed and ranges (with the CRC-32 of
/// the values, to check the draws give them again), or as they are.
#[derive(Serialize, Deserialize)]
enum Draws {
    Seeded {
        checksum: u32,
    },
    Each {
        stiffness: Vec<f32>,
        breaking_strain: Vec<f32>,
    },
}

/// The kernels' state later steps depend on ([`CarriedState`]).
#[derive(Serialize, Deserialize)]
struct SchemeWire {
    /// A quasistatic step under way: substeps left, and whether the current one is in its
    /// avalanche.
    pending: Option<(u32, bool)>,
    stable: Option<(StableStep, u32)>,
    power: Vec<[f64; 2]>,
    bound: Option<(f64, u32)>,
    warm_start: Option<Vec<[f64; 2]>>,
}

impl From<&SurfaceSnapshot> for Payload {
    fn from(s: &SurfaceSnapshot) -> Self {
        let (lattice, points, springs) = (&s.lattice, &s.points, &s.springs);
        let alpha = s.params.alpha;
        let derived_targets = springs.initial_lengths.iter().map(|&l0| alpha * l0);
        let drawn = springs.stiffness.len() == springs.breaking_strain.len()
            && spring_draws(&s.params)
                .zip(springs.stiffness.iter().zip(&springs.breaking_strain))
                .all(|((k, e), (&sk, &se))| k.bits() == sk.bits() && e.bits() == se.bits());
        let draws = if drawn {
            Draws::Seeded {
                checksum: draws_checksum(&springs.stiffness, &springs.breaking_strain),
            }
        } else {
            Draws::Each {
                stiffness: springs.stiffness.clone(),
                breaking_strain: springs.breaking_strain.clone(),
            }
        };
        let carried = &s.carried;
        Self {
            lattice: LatticeWire::of(lattice),
            params: ParamsV1::of(&s.params),
            time: s.time,
            steps: s.steps,
            positions: points.positions.iter().map(|p| p.to_array()).collect(),
            velocities: Column::of(&points.velocities, |v| v.to_array()),
            forces: Column::of(&points.forces, |f| f.to_array()),
            masses: Column::of(&points.masses, |m| m),
            fixed: (points.fixed != lattice.fixed()).then(|| Bits::of(&points.fixed)),
            initial_lengths: (!same_bits(
                &springs.initial_lengths,
                lattice.initial_lengths().iter().copied(),
            ))
            .then(|| Column::of(&springs.initial_lengths, |l| l)),
            rest_lengths: Column::of(&springs.rest_lengths, |l| l),
            target_lengths: (!same_bits(&springs.target_lengths, derived_targets))
                .then(|| Column::of(&springs.target_lengths, |l| l)),
            draws,
            alive: Bits::of(&springs.alive),
            broken: springs.broken as u64,
            scheme: SchemeWire {
                pending: carried.pending.map(|p| (p.substeps_left, p.in_avalanche)),
                stable: carried.stable,
                power: wire_dvec2s(&carried.power),
                bound: carried.bound,
                warm_start: carried.warm_start.as_deref().map(wire_dvec2s),
            },
            fast_steps: s.fast_steps,
            ecs: s.ecs.clone(),
            stopped: s.stopped.clone(),
        }
    }
}

impl Payload {
    /// The snapshot the payload describes, its lattice within `max_bytes`, checked
    /// ([`SurfaceSnapshot::check`]).
    pub(super) fn into_snapshot(
        self,
        extension: Extension,
        max_bytes: u64,
    ) -> Result<SurfaceSnapshot, SnapshotError> {
        let lattice = self.lattice.build(self.positions.len(), max_bytes)?;
        let params = SimParams {
            solver: extension.v3.solver,
            ..(self.params).with(SubstrateWire::substrate(extension.substrate))
        };
        params
            .validate()
            .map_err(|e| invalid(InvalidSnapshot::Params(e)))?;
        let (n, s) = (lattice.point_count(), lattice.spring_count());
        let (anchors, tethered) = match (extension.anchors, extension.tethered) {
            (Some(a), Some(t)) if a.len() == n => {
                if a.iter().flatten().any(|v| !v.is_finite()) {
                    return Err(inconsistent("points.anchors: not every anchor is finite"));
                }
                (
                    a.into_iter().map(vec2).collect(),
                    t.flags(n, "points.tethered: not one bit per point")?,
                )
            }
            (Some(a), Some(_)) => return Err(wrong_length("points.anchors", a.len(), n)),
            (None, None) => (Vec::new(), Vec::new()),
            _ => {
                return Err(inconsistent(
                    "points.anchors and points.tethered: one is saved without the other",
                ));
            }
        };
        let points = PointArrays {
            positions: self.positions.into_iter().map(vec2).collect(),
            velocities: self.velocities.expand(n, "points.velocities", vec2)?,
            forces: self.forces.expand(n, "points.forces", vec2)?,
            masses: self.masses.expand(n, "points.masses", |m| m)?,
            fixed: match self.fixed {
                Some(bits) => bits.flags(n, "points.fixed: not one bit per point")?,
                None => collected(lattice.fixed().iter().copied(), n, "points.fixed")?,
            },
            anchors,
            tethered,
        };
        let initial_lengths = match self.initial_lengths {
            Some(column) => column.expand(s, "springs.initial_lengths", |l| l)?,
            None => collected(
                lattice.initial_lengths().iter().copied(),
                s,
                "springs.initial_lengths",
            )?,
        };
        let target_lengths = match self.target_lengths {
            Some(column) => column.expand(s, "springs.target_lengths", |l| l)?,
            None => collected(
                initial_lengths.iter().map(|&l0| params.alpha * l0),
                s,
                "springs.target_lengths",
            )?,
        };
        let (stiffness, breaking_strain) = match self.draws {
            Draws::Seeded { checksum } => {
                let mut k = collected(std::iter::empty(), s, "springs.stiffness")?;
                let mut e = collected(std::iter::empty(), s, "springs.breaking_strain")?;
                for (stiffness, breaking_strain) in spring_draws(&params).take(s) {
                    k.push(stiffness);
                    e.push(breaking_strain);
                }
                if draws_checksum(&k, &e) != checksum {
                    return Err(inconsistent(
                        "springs.stiffness: the seeded draws do not give the saved values (the \
                         snapshot was written by a build that draws differently)",
                    ));
                }
                (k, e)
            }
            Draws::Each {
                stiffness,
                breaking_strain,
            } => (stiffness, breaking_strain),
        };
        let alive = self
            .alive
            .flags(s, "springs.alive: not one bit per spring")?;
        if usize::try_from(self.broken).ok() != Some(alive.iter().filter(|a| !**a).count()) {
            return Err(inconsistent(
                "springs.broken: not the number of springs the alive flags mark broken",
            ));
        }
        let springs = SpringArrays {
            ends: collected(lattice.springs().iter().copied(), s, "springs.ends")?,
            rest_lengths: self.rest_lengths.expand(s, "springs.rest_lengths", |l| l)?,
            initial_lengths,
            target_lengths,
            stiffness,
            breaking_strain,
            alive,
            broken: usize::try_from(self.broken).unwrap_or(usize::MAX),
            period: lattice.period(),
        };
        let scheme = self.scheme;
        let carried = CarriedState {
            pending: scheme.pending.map(|(substeps_left, in_avalanche)| Pending {
                substeps_left,
                in_avalanche,
                window_around: extension.v3.window_around,
            }),
            stable: scheme.stable,
            power: dvec2s(scheme.power),
            bound: scheme.bound,
            warm_start: scheme.warm_start.map(dvec2s),
        };
        let snapshot = SurfaceSnapshot {
            lattice: Arc::new(lattice),
            params,
            time: self.time,
            steps: self.steps,
            points,
            springs,
            carried,
            fast_steps: self.fast_steps,
            ecs: self.ecs,
            stopped: self.stopped,
        };
        snapshot.check()?;
        Ok(snapshot)
    }
}

/// The bytes of a snapshot: the header, then the postcard payload.
pub(super) fn encode(payload: &Payload, extension: &Extension) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(HEADER_LEN);
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&0u16.to_le_bytes());
    bytes.resize(HEADER_LEN, 0);
    // Postcard writes any payload into a growing vector: every sequence has a known length.
    let bytes = postcard::to_extend(payload, bytes).expect("postcard writes every payload");
    let bytes = postcard::to_extend(extension, bytes).expect("postcard writes every payload");
    let mut bytes =
        postcard::to_extend(&extension.v3, bytes).expect("postcard writes every payload");
    let len = (bytes.len() - HEADER_LEN) as u64;
    let crc = crc32fast::hash(&bytes[HEADER_LEN..]);
    bytes[12..20].copy_from_slice(&len.to_le_bytes());
    bytes[20..24].copy_from_slice(&crc.to_le_bytes());
    bytes
}

/// The payload of a snapshot's bytes, after checking its header and checksum, in this order:
/// magic, version, header length, reserved field, payload length, checksum, payload.
pub(super) fn decode(bytes: &[u8]) -> Result<(Payload, Extension), SnapshotError> {
    let got = bytes.len() as u64;
    let truncated = |expected: u64| SnapshotError::Truncated { expected, got };
    let corrupt = |c| Err(SnapshotError::Corrupt(c));
    let magic_len = bytes.len().min(MAGIC.len());
    if bytes[..magic_len] != MAGIC[..magic_len] {
        return Err(SnapshotError::NotASnapshot);
    }
    let Some(&[v0, v1]) = bytes.get(8..10) else {
        return Err(truncated(HEADER_LEN as u64));
    };
    let version = u16::from_le_bytes([v0, v1]);
    match version {
        0 => return corrupt(Corruption::Header("format version 0")),
        found if found > FORMAT_VERSION => {
            return Err(SnapshotError::FutureVersion {
                found,
                supported: FORMAT_VERSION,
            });
        }
        _ => {}
    }
    let Some(header) = bytes.get(..HEADER_LEN) else {
        return Err(truncated(HEADER_LEN as u64));
    };
    let field = |range: std::ops::Range<usize>| {
        let mut b = [0u8; 8];
        b[..range.len()].copy_from_slice(&header[range]);
        u64::from_le_bytes(b)
    };
    if field(10..12) != 0 {
        return corrupt(Corruption::Header("reserved field not 0"));
    }
    let (len, stored) = (field(12..20), field(20..24) as u32);
    let expected = len.saturating_add(HEADER_LEN as u64);
    if expected > got {
        return Err(truncated(expected));
    }
    if expected < got {
        return corrupt(Corruption::TrailingBytes(got - expected));
    }
    let payload = &bytes[HEADER_LEN..];
    let computed = crc32fast::hash(payload);
    if computed != stored {
        return corrupt(Corruption::Checksum { stored, computed });
    }
    let (payload, rest) = match postcard::take_from_bytes::<Payload>(payload) {
        Ok(read) => read,
        Err(e) => return corrupt(Corruption::Payload(e.to_string())),
    };
    // Version 1 ends with the payload; version 2 adds the extension, version 3 its own.
    let (mut extension, rest) = if version >= 2 {
        match postcard::take_from_bytes::<Extension>(rest) {
            Ok(read) => read,
            Err(e) => return corrupt(Corruption::Payload(e.to_string())),
        }
    } else {
        (Extension::default(), rest)
    };
    let rest = if version >= 3 {
        match postcard::take_from_bytes::<Extension3>(rest) {
            Ok((v3, rest)) => {
                extension.v3 = v3;
                rest
            }
            Err(e) => return corrupt(Corruption::Payload(e.to_string())),
        }
    } else {
        rest
    };
    match rest {
        [] => Ok((payload, extension)),
        rest => corrupt(Corruption::TrailingBytes(rest.len() as u64)),
    }
}
