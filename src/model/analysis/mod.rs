//! Crack statistics of a pattern, measured as experiments on real mud measure them (see
//! `docs/analysis.md`): cells with their areas, corners and neighbours; the crack network as a
//! graph with its junctions, each T or Y; isolated specks; the crack area fraction; and the
//! orientation of the cracks. Plain Rust on a [`Lattice`] and its springs' alive flags, usable
//! without Bevy.
//!
//! Geometry comes from the lattice's initial positions, topology from the alive flags. One
//! file per job: `topology` (adjacency, union-find), `cells`, `specks`, `graph` (the crack
//! graph and its polylines), `junctions`, `neighbours` and `orientation`.
//!
//! ```
//! use bevy_mudcrack::model::analysis::CrackStats;
//! use bevy_mudcrack::model::Surface;
//! use bevy_mudcrack::prelude::*;
//!
//! let lattice = Lattice::grid(24, 24).build()?;
//! let mut surface = Surface::new(lattice, SimParams { dt: 0.05, alpha: 0.7, damping: 0.99,
//!                                                    shrink_rate: 0.1, ..SimParams::default() })?;
//! surface.run(300);
//! let stats = CrackStats::measure(surface.lattice(), &surface.springs().alive)?;
//! println!("{} cells, {} junctions, T share {:?}", stats.cells, stats.junctions.len(), stats.t_share);
//! assert!(stats.crack_area_fraction > 0.0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod cells;
mod graph;
mod junctions;
mod neighbours;
mod orientation;
mod specks;
mod topology;

use std::fmt;

pub use graph::PRUNE_LENGTH;
pub use junctions::{ARM_FIT_LENGTH, Junction, JunctionKind, STRAIGHT_ANGLE_DEG};
pub use orientation::{ORIENTATION_BINS, SIMPLIFY_TOLERANCE};
pub use specks::SPECK_MAX_TRIANGLES;

use crate::model::Lattice;

/// Why a pattern could not be measured.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum AnalysisError {
    /// The alive flags are not one per spring of the lattice.
    AliveLength {
        /// Number of flags given.
        got: usize,
        /// Number of springs in the lattice.
        expected: usize,
    },
    /// The lattice has no triangles (a custom mesh built without them), so it has no cells.
    NoTriangles,
    /// A spring is an edge of more than two triangles, so the mesh is not a surface.
    NonManifold {
        /// The spring.
        spring: usize,
    },
}

impl fmt::Display for AnalysisError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::AliveLength { got, expected } => write!(
                f,
                "{got} alive flags given, but the lattice has {expected} springs: pass one per spring"
            ),
            Self::NoTriangles => write!(
                f,
                "the lattice has no triangles, so it has no cells to measure: build it with triangles"
            ),
            Self::NonManifold { spring } => write!(
                f,
                "spring {spring} is an edge of more than two triangles: the mesh is not a surface"
            ),
        }
    }
}

impl std::error::Error for AnalysisError {}

/// Crack statistics of one pattern; see [`CrackStats::measure`] and `docs/analysis.md`.
///
/// "Cells" are the fragments of intact triangles that do not touch the lattice's rim; those
/// that do are counted in `rim_cells` and left out of every per-cell statistic. A statistic
/// with nothing to average over is `None`, never NaN.
#[derive(Clone, Debug, PartialEq)]
pub struct CrackStats {
    /// Total area of the lattice's triangles.
    pub total_area: f32,
    /// Area of the broken triangles (those with at least one dead spring), specks included.
    pub crack_area: f32,
    /// `crack_area / total_area`.
    pub crack_area_fraction: f32,
    /// Number of cells that do not touch the rim.
    pub cells: usize,
    /// Number of cells that touch the rim (a triangle with a corner on the lattice's boundary).
    pub rim_cells: usize,
    /// Total area of the rim cells.
    pub rim_cell_area: f32,
    /// Area of each cell, in order of the cell's first triangle.
    pub cell_areas: Vec<f32>,
    /// Corners of each cell (as `cell_areas`): the junctions on its boundary where its angle
    /// is below [`STRAIGHT_ANGLE_DEG`].
    pub cell_corners: Vec<u32>,
    /// Neighbours of each cell (as `cell_areas`): the distinct cells, rim cells included,
    /// across a crack from it.
    pub cell_neighbours: Vec<u32>,
    /// Mean of `cell_areas`.
    pub mean_cell_area: Option<f32>,
    /// Mean of `cell_corners`.
    pub mean_corners: Option<f32>,
    /// Mean of `cell_neighbours`.
    pub mean_neighbours: Option<f32>,
    /// The junctions of the crack graph, in triangle order.
    pub junctions: Vec<Junction>,
    /// Share of the junctions that are T-junctions.
    pub t_share: Option<f32>,
    /// Number of specks: components of at most [`SPECK_MAX_TRIANGLES`] broken triangles.
    pub specks: usize,
    /// The specks' share of the broken area.
    pub speck_share: Option<f32>,
    /// Total length of the crack network's straight pieces (see `orientation_histogram`).
    pub crack_length: f32,
    /// Share of `crack_length` in each 10° bin of direction over [0°, 180°): bin `i` holds
    /// [10·i°, 10·(i + 1)°). All zero when there are no cracks.
    pub orientation_histogram: [f32; ORIENTATION_BINS],
    /// The fullest bin of `orientation_histogram` over the emptiest: 1 for cracks that run
    /// every way alike, large on a lattice that steers them; `None` if a bin is empty.
    pub orientation_max_over_min: Option<f32>,
}

impl CrackStats {
    /// Measures the pattern of `alive` (one flag per spring of `lattice`, as
    /// [`SpringArrays::alive`](crate::model::SpringArrays::alive)) on `lattice`.
    pub fn measure(lattice: &Lattice, alive: &[bool]) -> Result<Self, AnalysisError> {
        if alive.len() != lattice.spring_count() {
            return Err(AnalysisError::AliveLength {
                got: alive.len(),
                expected: lattice.spring_count(),
            });
        }
        let topo = topology::Topology::new(lattice)?;
        let broken = topology::broken_triangles(lattice, alive);
        let cells = cells::Cells::find(&topo, &broken);
        let specks = specks::Specks::find(&topo, &broken);
        let in_graph = broken
            .iter()
            .zip(&specks.in_speck)
            .map(|(&b, &s)| b && !s)
            .collect();
        let graph = graph::CrackGraph::build(&topo, alive, in_graph);
        let junctions = junctions::Junctions::measure(&topo, &graph, &cells);
        let neighbours = neighbours::count(&topo, alive, &graph, &cells);
        let orientation = orientation::Orientation::measure(&topo, &graph);

        let total_area: f64 = topo.areas.iter().map(|&a| a as f64).sum();
        let crack_area: f64 = topo
            .areas
            .iter()
            .zip(&broken)
            .filter(|&(_, &b)| b)
            .map(|(&a, _)| a as f64)
            .sum();
        let mut cell_areas = Vec::new();
        let mut cell_corners = Vec::new();
        let mut cell_neighbours = Vec::new();
        let mut rim_cell_area = 0f64;
        let per_cell = cells.rim.iter().zip(&cells.areas);
        for (((&rim, &area), &corners), &neighbours) in
            per_cell.zip(&junctions.corners).zip(&neighbours)
        {
            if rim {
                rim_cell_area += area as f64;
            } else {
                cell_areas.push(area);
                cell_corners.push(corners);
                cell_neighbours.push(neighbours);
            }
        }
        let n_cells = cell_areas.len();
        let mean = |sum: f64, n: usize| (n > 0).then(|| (sum / n as f64) as f32);
        let t_count = junctions
            .list
            .iter()
            .filter(|j| j.kind == JunctionKind::T)
            .count();
        let mut orientation_histogram = [0f32; ORIENTATION_BINS];
        if orientation.length > 0.0 {
            for (out, &b) in orientation_histogram.iter_mut().zip(&orientation.bins) {
                *out = (b / orientation.length) as f32;
            }
        }
        let (max, min) = orientation
            .bins
            .iter()
            .fold((0f64, f64::INFINITY), |(hi, lo), &b| (hi.max(b), lo.min(b)));
        Ok(Self {
            total_area: total_area as f32,
            crack_area: crack_area as f32,
            crack_area_fraction: (crack_area / total_area) as f32,
            cells: n_cells,
            rim_cells: cells.count() - n_cells,
            rim_cell_area: rim_cell_area as f32,
            mean_cell_area: mean(cell_areas.iter().map(|&a| a as f64).sum(), n_cells),
            mean_corners: mean(cell_corners.iter().map(|&c| c as f64).sum(), n_cells),
            mean_neighbours: mean(cell_neighbours.iter().map(|&c| c as f64).sum(), n_cells),
            cell_areas,
            cell_corners,
            cell_neighbours,
            t_share: mean(t_count as f64, junctions.list.len()),
            junctions: junctions.list,
            specks: specks.count,
            speck_share: (crack_area > 0.0).then(|| (specks.area / crack_area) as f32),
            crack_length: orientation.length as f32,
            orientation_histogram,
            orientation_max_over_min: (min > 0.0).then(|| (max / min) as f32),
        })
    }
}
