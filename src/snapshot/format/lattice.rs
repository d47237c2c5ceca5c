//! The lattice in a snapshot: a grid by its size, a custom mesh, a periodic mesh or a cut grid by
//! its parts, each checked against the memory limit before it is rebuilt.

use serde::{Deserialize, Serialize};

use super::super::{InvalidSnapshot, SnapshotError};
use super::columns::{Bits, Column, inconsistent, invalid, vec2, wrong_length};
use crate::model::{FixedPoints, GridLayout, Lattice};

/// The lattice: a grid by its size (rebuilt by [`Lattice::grid`]), a custom mesh by its parts
/// (rebuilt and validated by [`Lattice::from_parts_with_limit`]).
#[derive(Serialize, Deserialize)]
pub(super) enum LatticeWire {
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

impl LatticeWire {
    pub(super) fn of(lattice: &Lattice) -> Self {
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
    pub(super) fn build(self, points: usize, max_bytes: u64) -> Result<Lattice, SnapshotError> {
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
