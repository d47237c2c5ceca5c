//! The byte format of a snapshot (`docs/snapshot-format.md`): a fixed header, then a postcard
//! payload whose layout is [`Payload`]'s.
//!
//! The payload stores each array the most compact way that gives back the same bits: one value
//! for an array whose entries are all the same (the rest lengths of a grid, the masses, the
//! velocities of a surface at rest), nothing for one that is the lattice's or follows from the
//! parameters, bitsets for flags, and the seeded draws of k and ε_T as the checksum of the
//! values they give.

use std::sync::Arc;

use bevy::math::{DVec2, Vec2};
use serde::{Deserialize, Serialize};

use super::{Corruption, EcsState, InvalidSnapshot, SnapshotError, SurfaceSnapshot};
use crate::model::lattice::reserve_exact;
use crate::model::schemes::CarriedState;
use crate::model::schemes::quasistatic::Pending;
use crate::model::spring_draws;
use crate::model::stability::StableStep;
use crate::model::{
    FixedPoints, GridLayout, Kernel, Lattice, PointArrays, Scheme, SimParams, SpringArrays,
    StateError, Substeps, Substrate, ValueRange,
};

/// The first 8 bytes of every snapshot.
pub const MAGIC: [u8; 8] = *b"MUDCRACK";
/// The format version [`SurfaceSnapshot::to_bytes`] writes, and the newest one
/// [`SurfaceSnapshot::from_bytes`] reads.
pub const FORMAT_VERSION: u16 = 2;
/// Bytes of the header: magic (8), version (2), reserved (2), payload length (8), CRC-32 (4).
pub const HEADER_LEN: usize = 24;

/// The payload of format version 1, in postcard's encoding (fields in this order; see
/// `docs/snapshot-format.md`); version 2 follows it with an [`Extension`]. Any change to it, or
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
        }
    }
}

/// The lattice: a grid by its size (rebuilt by [`Lattice::grid`]), a custom mesh by its parts
/// (rebuilt and validated by [`Lattice::from_parts_with_limit`]).
#[derive(Serialize, Deserialize)]
enum LatticeWire {
    Grid {
        width: u64,
        height: u64,
        spacing: f32,
        fixed: Bits,
    },
    Mesh {
        positions: Vec<[f32; 2]>,
        fixed: Bits,
        springs: Vec<[u32; 2]>,
        triangles: Vec<[u32; 3]>,
    },
    /// A grid with jittered points (added after `Mesh`, so older files read as before):
    /// rebuilt from its seed.
    JitteredGrid {
        width: u64,
        height: u64,
        spacing: f32,
        jitter: f32,
        seed: u64,
        fixed: Bits,
    },
    /// A periodic grid (added after `JitteredGrid`): rebuilt from its size, spacing and jitter.
    PeriodicGrid {
        width: u64,
        height: u64,
        spacing: f32,
        jitter: f32,
        seed: u64,
        fixed: Bits,
    },
    /// A masked periodic grid: its parts, with the full grid's size and period.
    PeriodicMesh {
        positions: Vec<[f32; 2]>,
        fixed: Bits,
        springs: Vec<[u32; 2]>,
        triangles: Vec<[u32; 3]>,
        size: [u64; 2],
        period: [f32; 2],
    },
    /// A shape cut from an open grid (added after `PeriodicMesh`): its parts, with the grid's
    /// size, each point's index in the grid and the springs' initial lengths (the grid's), so
    /// that it keeps its rows (and its kernel).
    CutGrid {
        positions: Vec<[f32; 2]>,
        fixed: Bits,
        springs: Vec<[u32; 2]>,
        triangles: Vec<[u32; 3]>,
        size: [u64; 2],
        grid_points: Vec<u32>,
        initial_lengths: Column<f32>,
    },
}

/// One value per entry, or one value for all of them.
#[derive(Serialize, Deserialize)]
enum Column<T> {
    Same(T),
    Each(Vec<T>),
}

/// Flags, eight to a byte: flag i is bit i % 8 of byte i / 8; the bits past the last flag are 0.
#[derive(Serialize, Deserialize)]
struct Bits(Vec<u8>);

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

fn invalid(e: InvalidSnapshot) -> SnapshotError {
    SnapshotError::Invalid(e)
}

fn inconsistent(what: &'static str) -> SnapshotError {
    invalid(InvalidSnapshot::Inconsistent(what))
}

/// A wrong array length, as the state check names it.
fn wrong_length(array: &'static str, len: usize, expected: usize) -> SnapshotError {
    invalid(InvalidSnapshot::State(StateError {
        array,
        len,
        expected,
    }))
}

/// `n` copies of `value`, allocated fallibly.
fn filled<T: Clone>(value: T, n: usize, what: &'static str) -> Result<Vec<T>, SnapshotError> {
    collected(std::iter::repeat_n(value, n), n, what)
}

/// The first `n` items of `items` (all of them when there are fewer), in a vector allocated
/// fallibly: for arrays whose length comes from the file.
fn collected<T>(
    items: impl Iterator<Item = T>,
    n: usize,
    what: &'static str,
) -> Result<Vec<T>, SnapshotError> {
    let mut v = Vec::new();
    reserve_exact(&mut v, n, what).map_err(|e| SnapshotError::OutOfMemory {
        what: e.what,
        bytes: e.bytes,
    })?;
    v.extend(items.take(n));
    Ok(v)
}

/// The bits of a value, to tell values apart exactly (−0 from +0, NaN payloads).
trait Exact: Copy {
    fn bits(self) -> u64;
}

impl Exact for f32 {
    fn bits(self) -> u64 {
        self.to_bits().into()
    }
}

impl Exact for Vec2 {
    fn bits(self) -> u64 {
        (u64::from(self.x.to_bits()) << 32) | u64::from(self.y.to_bits())
    }
}

/// `true` when both slices hold the same bits.
fn same_bits<T: Exact>(a: &[T], b: impl ExactSizeIterator<Item = T>) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.bits() == y.bits())
}

impl<T> Column<T> {
    /// `values` as a column, each turned into its wire form by `wire`.
    fn of<S: Exact>(values: &[S], wire: impl Fn(S) -> T) -> Self {
        match values.split_first() {
            Some((&first, rest)) if rest.iter().all(|v| v.bits() == first.bits()) => {
                Self::Same(wire(first))
            }
            _ => Self::Each(values.iter().map(|&v| wire(v)).collect()),
        }
    }

    /// The `n` values of the column, each turned back by `value`; `array` names it in errors.
    fn expand<S: Clone>(
        self,
        n: usize,
        array: &'static str,
        value: impl Fn(T) -> S,
    ) -> Result<Vec<S>, SnapshotError> {
        match self {
            Self::Same(v) => filled(value(v), n, array),
            Self::Each(v) if v.len() == n => Ok(v.into_iter().map(value).collect()),
            Self::Each(v) => Err(wrong_length(array, v.len(), n)),
        }
    }
}

impl Bits {
    fn of(flags: &[bool]) -> Self {
        let mut bytes = vec![0u8; flags.len().div_ceil(8)];
        for (i, _) in flags.iter().enumerate().filter(|(_, f)| **f) {
            bytes[i / 8] |= 1 << (i % 8);
        }
        Self(bytes)
    }

    /// The `n` flags; `what` says what is wrong when the bitset does not hold exactly `n`.
    fn flags(&self, n: usize, what: &'static str) -> Result<Vec<bool>, SnapshotError> {
        let past_end = match (self.0.last(), n % 8) {
            (Some(&last), used) if used != 0 => last >> used != 0,
            _ => false,
        };
        if self.0.len() != n.div_ceil(8) || past_end {
            return Err(inconsistent(what));
        }
        collected((0..n).map(|i| self.0[i / 8] >> (i % 8) & 1 == 1), n, what)
    }
}

/// CRC-32 of k then ε_T, each value's little-endian bytes.
fn draws_checksum(stiffness: &[f32], breaking_strain: &[f32]) -> u32 {
    let mut crc = crc32fast::Hasher::new();
    for v in stiffness.iter().chain(breaking_strain) {
        crc.update(&v.to_le_bytes());
    }
    crc.finalize()
}

fn vec2(v: [f32; 2]) -> Vec2 {
    Vec2::from_array(v)
}

fn dvec2s(v: Vec<[f64; 2]>) -> Vec<DVec2> {
    v.into_iter().map(DVec2::from_array).collect()
}

fn wire_dvec2s(v: &[DVec2]) -> Vec<[f64; 2]> {
    v.iter().map(|d| d.to_array()).collect()
}

impl LatticeWire {
    fn of(lattice: &Lattice) -> Self {
        let fixed = Bits::of(lattice.fixed());
        if let Some(((width, height), period)) = lattice.periodic_size().zip(lattice.period())
            && lattice.point_count() != width * height
        {
            return Self::PeriodicMesh {
                positions: lattice.positions().iter().map(|p| p.to_array()).collect(),
                fixed,
                springs: lattice.springs().to_vec(),
                triangles: lattice.triangles().to_vec(),
                size: [width as u64, height as u64],
                period: period.to_array(),
            };
        }
        if let Some(((width, height), (spacing, jitter, seed))) =
            lattice.periodic_size().zip(lattice.grid_spec())
        {
            return Self::PeriodicGrid {
                width: width as u64,
                height: height as u64,
                spacing,
                jitter,
                seed,
                fixed,
            };
        }
        if let Some(rows) = lattice.grid_rows().filter(|rows| !rows.is_full()) {
            let layout = rows.layout();
            return Self::CutGrid {
                positions: lattice.positions().iter().map(|p| p.to_array()).collect(),
                fixed,
                springs: lattice.springs().to_vec(),
                triangles: lattice.triangles().to_vec(),
                size: [layout.width as u64, layout.height as u64],
                grid_points: rows.grid_points().collect(),
                initial_lengths: Column::of(lattice.initial_lengths(), |l| l),
            };
        }
        match lattice.grid_size().zip(lattice.grid_spec()) {
            Some(((width, height), (spacing, jitter, seed))) if jitter > 0.0 => {
                Self::JitteredGrid {
                    width: width as u64,
                    height: height as u64,
                    spacing,
                    jitter,
                    seed,
                    fixed,
                }
            }
            Some(((width, height), (spacing, _, _))) => Self::Grid {
                width: width as u64,
                height: height as u64,
                spacing,
                fixed,
            },
            None => Self::Mesh {
                positions: lattice.positions().iter().map(|p| p.to_array()).collect(),
                fixed,
                springs: lattice.springs().to_vec(),
                triangles: lattice.triangles().to_vec(),
            },
        }
    }

    /// The lattice, for a state of `points` points, within `max_bytes`. The point count is
    /// checked before a grid is built, so a small file cannot ask for a large grid.
    fn build(self, points: usize, max_bytes: u64) -> Result<Lattice, SnapshotError> {
        let lattice = match self {
            Self::Grid {
                width,
                height,
                spacing,
                fixed,
            } => grid(
                (width, height, false),
                spacing,
                (0.0, 0),
                fixed,
                points,
                max_bytes,
            )?,
            Self::JitteredGrid {
                width,
                height,
                spacing,
                jitter,
                seed,
                fixed,
            } => grid(
                (width, height, false),
                spacing,
                (jitter, seed),
                fixed,
                points,
                max_bytes,
            )?,
            Self::PeriodicGrid {
                width,
                height,
                spacing,
                jitter,
                seed,
                fixed,
            } => grid(
                (width, height, true),
                spacing,
                (jitter, seed),
                fixed,
                points,
                max_bytes,
            )?,
            Self::Mesh {
                positions,
                fixed,
                springs,
                triangles,
            } => {
                let n = positions.len();
                let fixed = fixed.flags(n, "lattice.fixed: not one bit per point")?;
                let positions = positions.into_iter().map(vec2).collect();
                Lattice::from_parts_with_limit(positions, fixed, springs, triangles, max_bytes)
            }
            Self::PeriodicMesh {
                positions,
                fixed,
                springs,
                triangles,
                size,
                period,
            } => {
                let period = vec2(period);
                let (width, height) = Lattice::check_full_grid(size, true, max_bytes)
                    .map_err(|e| invalid(InvalidSnapshot::Lattice(e)))?;
                if !(period.is_finite() && period.x > 0.0 && period.y > 0.0) {
                    return Err(inconsistent(
                        "lattice: the period is not finite and positive",
                    ));
                }
                let n = positions.len();
                if n >= width * height {
                    return Err(inconsistent(
                        "lattice: a periodic mesh must have fewer points than its grid's size",
                    ));
                }
                let fixed = fixed.flags(n, "lattice.fixed: not one bit per point")?;
                let positions = positions.into_iter().map(vec2).collect();
                Lattice::from_parts_with_limit(positions, fixed, springs, triangles, max_bytes)
                    .and_then(|l| l.on_torus(((width, height), period)))
            }
            Self::CutGrid {
                positions,
                fixed,
                springs,
                triangles,
                size,
                grid_points,
                initial_lengths,
            } => {
                let (width, height) = Lattice::check_full_grid(size, false, max_bytes)
                    .map_err(|e| invalid(InvalidSnapshot::Lattice(e)))?;
                let layout = GridLayout { width, height };
                let n = positions.len();
                if grid_points.len() != n {
                    return Err(wrong_length("lattice.grid_points", grid_points.len(), n));
                }
                let fixed = fixed.flags(n, "lattice.fixed: not one bit per point")?;
                let lengths =
                    initial_lengths.expand(springs.len(), "lattice.initial_lengths", |l| l)?;
                if !lengths.iter().all(|l| l.is_finite() && *l > 0.0) {
                    return Err(inconsistent(
                        "lattice.initial_lengths: not every length is finite and positive",
                    ));
                }
                let positions = positions.into_iter().map(vec2).collect();
                let lattice =
                    Lattice::from_parts_with_limit(positions, fixed, springs, triangles, max_bytes)
                        .map(|l| {
                            l.with_initial_lengths(lengths)
                                .cut_from(layout, &grid_points)
                        });
                if lattice.as_ref().is_ok_and(|l| l.grid_rows().is_none()) {
                    return Err(inconsistent(
                        "lattice: the points and springs are not the grid's, in its order",
                    ));
                }
                lattice
            }
        };
        lattice.map_err(|e| invalid(InvalidSnapshot::Lattice(e)))
    }
}

/// A grid lattice of a state of `points` points, within `max_bytes`; the point count is checked
/// before the grid is built, so a small file cannot ask for a large grid.
fn grid(
    (width, height, periodic): (u64, u64, bool),
    spacing: f32,
    (jitter, seed): (f32, u64),
    fixed: Bits,
    points: usize,
    max_bytes: u64,
) -> Result<Result<Lattice, crate::model::LatticeError>, SnapshotError> {
    let size = usize::try_from(width)
        .ok()
        .zip(usize::try_from(height).ok());
    let n = size.and_then(|(w, h)| w.checked_mul(h));
    let (Some((w, h)), Some(n)) = (size, n) else {
        return Err(inconsistent(
            "lattice: grid size past this machine's memory",
        ));
    };
    if n != points {
        return Err(wrong_length("points.positions", points, n));
    }
    let fixed = fixed.flags(n, "lattice.fixed: not one bit per point")?;
    let builder = Lattice::grid(w, h);
    let builder = if periodic {
        builder.periodic()
    } else {
        builder
    };
    Ok(builder
        .spacing(spacing)
        .jitter(jitter, seed)
        .fixed(FixedPoints::Mask(fixed))
        .max_bytes(max_bytes)
        .build())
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
        let params = (self.params).with(SubstrateWire::substrate(extension.substrate));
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
    let mut bytes = postcard::to_extend(extension, bytes).expect("postcard writes every payload");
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
    // Version 1 ends with the payload; version 2 adds the extension.
    let (extension, rest) = if version >= 2 {
        match postcard::take_from_bytes::<Extension>(rest) {
            Ok(read) => read,
            Err(e) => return corrupt(Corruption::Payload(e.to_string())),
        }
    } else {
        (Extension::default(), rest)
    };
    match rest {
        [] => Ok((payload, extension)),
        rest => corrupt(Corruption::TrailingBytes(rest.len() as u64)),
    }
}
