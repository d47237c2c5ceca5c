//! Baking crack maps from a surface's state: crack mask, height, normals, cell ids, distance
//! to the nearest crack and break time, rasterized at any size up to 8192² pixels, tileable
//! when the lattice is periodic.
//!
//! A triangle is *intact* while its three springs are alive: the intact triangles, drawn at the
//! points' current positions, are the cells. A *broken* triangle (any dead spring) is crack:
//! its area, less what intact triangles cover, is the gap between cells. What no triangle
//! covers is *outside* the mud (the half-triangle notches along a grid's left and right edges,
//! or where a free rim pulled away): neither cell nor crack. See docs/bake.md.
//!
//! ```
//! use bevy_mudcrack::bake::{BakeInput, BakeSettings, BreakTimes, bake};
//! use bevy_mudcrack::prelude::*;
//! use bevy_mudcrack::Surface;
//!
//! let lattice = Lattice::grid(24, 24).build().unwrap();
//! let params = SimParams { dt: 0.05, alpha: 0.7, damping: 0.99, shrink_rate: 0.1, ..SimParams::default() };
//! let mut surface = Surface::new(lattice, params).unwrap();
//! let mut times = BreakTimes::new(surface.springs().len());
//! for _ in 0..400 {
//!     surface.step();
//!     times.record(&surface);
//! }
//! let input = BakeInput::from_surface(&surface).with_break_times(times.as_slice());
//! let maps = bake(&input, &BakeSettings::square(64)).unwrap();
//! assert_eq!(maps.crack.len(), 64 * 64);
//! assert!(maps.cell_count >= 1);
//! ```
//!
//! The baking itself needs no feature; writing the maps as PNG files (`bake::write`) needs the
//! `bake` feature (the `image` crate).
//!
//! [`Surface`]: crate::model::Surface

mod cells;
mod coverage;
mod distance;
mod error;
mod growth;
#[cfg(feature = "render")]
pub(crate) mod images;
mod input;
mod maps;
#[cfg(feature = "render")]
pub(crate) mod plugin;
mod raster;
mod seam;
mod settings;
mod simulate;
#[cfg(feature = "bake")]
pub mod write;

use bevy::math::{Rect, Vec2};

pub use error::BakeError;
pub use growth::CrackOpening;
pub use input::{BakeInput, BreakTimes, surface_material};
#[cfg(feature = "render")]
pub use plugin::{BakeFailed, BakeWhenAsleep, SpringBreakTimes};
pub use seam::SeamMetric;
pub use settings::{BakeSettings, DEFAULT_MAX_COPIES, MAX_BAKE_SIZE};
pub use simulate::{SimulationEnd, simulate_to_end};

use crate::crack_edges::CrackCrossings;
use error::filled;
#[cfg(feature = "render")]
pub(crate) use error::with_room;

/// The baked maps of one surface, each `width × height` values in row-major order, row 0 at
/// the top of the region (largest y). Lengths are in lattice units.
#[derive(Clone, Debug, PartialEq)]
pub struct CrackMaps {
    /// Width of every map in pixels.
    pub width: u32,
    /// Height of every map in pixels.
    pub height: u32,
    /// The rectangle of the surface's plane the maps cover.
    pub region: Rect,
    /// The period the maps tile with, for a tileable bake.
    pub period: Option<Vec2>,
    /// Crack coverage of each pixel, 0..=1: the fraction of its samples that a broken triangle
    /// covers and no intact one does (the anti-aliased crack mask).
    pub crack: Vec<f32>,
    /// Cell coverage of each pixel, 0..=1: the fraction of its samples an intact triangle
    /// covers. `1 − crack − cell_coverage` is outside the mud.
    pub cell_coverage: Vec<f32>,
    /// Height of each pixel: the crack floor at 0, cells at `cell_height`, their rims curled
    /// up by up to `curl` (see [`BakeSettings`]), weighted by the cell coverage.
    pub heights: Vec<f32>,
    /// Tangent-space normal of the height field (+X right, +Y up the image, +Z out of the
    /// surface), encoded as RGB8 `round((n + 1) / 2 · 255)`: flat is `[128, 128, 255]`.
    pub normals: Vec<[u8; 3]>,
    /// Cell id of each pixel: the cell (1..=`cell_count`) of the intact triangle at the pixel's
    /// centre, 0 for crack and outside. Cells are numbered by their lowest triangle index.
    pub cells: Vec<u32>,
    /// Number of cells: groups of intact triangles joined through shared springs.
    pub cell_count: u32,
    /// Distance from each pixel centre to the nearest crack pixel centre (0 on crack pixels);
    /// `f32::INFINITY` everywhere when there is no crack. A crack pixel is one whose centre a
    /// broken triangle covers and no intact one does.
    pub distance: Vec<f32>,
    /// When the crack at each crack pixel opened: the earliest break time of the dead springs
    /// of the broken triangles at its centre. `f32::INFINITY` on cells, outside, and where those
    /// springs have no recorded time. `None` when the input has no break times.
    pub break_time: Option<Vec<f32>>,
    /// The latest finite break time of the input's springs (`None`: none broke, or no times).
    pub last_break_time: Option<f32>,
    /// The largest possible height, `cell_height + curl`.
    pub height_scale: f32,
    /// Total area of the broken triangles at the points' current positions (once each, not
    /// clipped to the region).
    pub broken_area: f64,
}

impl CrackMaps {
    /// Checks that the size is one a bake can have (1..=[`MAX_BAKE_SIZE`] a side) and that every
    /// map has `width × height` entries (the fields are public, so maps
    /// edited after the bake may not): what reads the maps pixel by pixel
    /// ([`CrackOpening::from_maps`], [`CrackMaps::distance_to_cells`], the PNG writer and the
    /// render feature's images) checks this first and refuses maps that fail it.
    pub fn check(&self) -> Result<(), BakeError> {
        let size_ok = |n: u32| (1..=MAX_BAKE_SIZE).contains(&n);
        if !size_ok(self.width) || !size_ok(self.height) {
            return Err(BakeError::Size {
                width: self.width,
                height: self.height,
            });
        }
        let expected = self.width as u64 * self.height as u64;
        let lengths = [
            ("crack", self.crack.len()),
            ("cell_coverage", self.cell_coverage.len()),
            ("heights", self.heights.len()),
            ("normals", self.normals.len()),
            ("cells", self.cells.len()),
            ("distance", self.distance.len()),
            (
                "break_time",
                self.break_time.as_ref().map_or(expected as usize, Vec::len),
            ),
        ];
        for (what, got) in lengths {
            if got as u64 != expected {
                return Err(BakeError::MapLength {
                    what,
                    got,
                    expected,
                });
            }
        }
        Ok(())
    }

    /// Mean crack coverage over the region (0..=1).
    pub fn crack_coverage(&self) -> f64 {
        self.crack.iter().map(|&c| c as f64).sum::<f64>() / self.crack.len().max(1) as f64
    }

    /// Area of the crack mask, in lattice units²: the crack coverage times the region's area.
    pub fn crack_area(&self) -> f64 {
        self.crack_coverage() * self.region.width() as f64 * self.region.height() as f64
    }

    /// The largest finite distance to a crack (0 when there is no crack).
    pub fn max_distance(&self) -> f32 {
        self.distance
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .fold(0.0, f32::max)
    }

    /// How well the height map tiles ([`SeamMetric`]); `None` below 2×2 pixels.
    pub fn seam(&self) -> Option<SeamMetric> {
        SeamMetric::measure(&self.heights, self.width as usize, self.height as usize)
    }

    /// The old name of [`distance_to_cells`](Self::distance_to_cells).
    #[deprecated(since = "0.5.0", note = "renamed `distance_to_cells`; removed in 0.6")]
    pub fn distance_to_plates(&self) -> Result<Vec<f32>, BakeError> {
        self.distance_to_cells()
    }

    /// Distance from each pixel centre to the nearest cell pixel centre (a pixel whose centre
    /// an intact triangle covers): the depth of a crack pixel into its crack, 0 on cells,
    /// `f32::INFINITY` everywhere when there is no cell. Computed on demand (one distance
    /// transform); the growth material orders the widening of cracks by it.
    pub fn distance_to_cells(&self) -> Result<Vec<f32>, BakeError> {
        self.check()?;
        let pixel = self.pixel_size();
        distance::distance_transform(
            |i| self.cells[i] != 0,
            self.width as usize,
            self.height as usize,
            [pixel.x as f64, pixel.y as f64],
            self.period.is_some(),
        )
    }

    /// Width and height of one pixel, in lattice units.
    pub fn pixel_size(&self) -> Vec2 {
        self.region.size() / Vec2::new(self.width as f32, self.height as f32)
    }
}

/// Bakes every map of `input` as `settings` asks, after validating both and checking the
/// memory the bake needs and the periodic copies it draws against their limits
/// ([`BakeSettings::check_against`]): the work is bounded by the settings and the lattice's size.
pub fn bake(input: &BakeInput, settings: &BakeSettings) -> Result<CrackMaps, BakeError> {
    settings.validate()?;
    input.validate()?;
    settings.check_against(input)?;
    let region = settings.region_for(input);
    let lattice = input.lattice;
    let triangle_springs = lattice.triangle_springs();
    let mut intact = filled(triangle_springs.len(), false, "triangle states")?;
    for (flag, springs) in intact.iter_mut().zip(triangle_springs) {
        *flag = springs.iter().all(|&s| input.alive[s as usize]);
    }
    let (cell, cell_count) = cells::triangle_cells(lattice, &intact)?;
    let time = match input.break_times {
        Some(times) => {
            let mut out = filled(triangle_springs.len(), f32::INFINITY, "triangle times")?;
            for (t, springs) in out.iter_mut().zip(triangle_springs) {
                for &s in springs {
                    if !input.alive[s as usize] {
                        *t = t.min(times[s as usize]);
                    }
                }
            }
            Some(out)
        }
        None => None,
    };
    let (width, height) = (settings.width, settings.height);
    let samples = settings.supersampling;
    // Each point's cell: the lowest id of its intact triangles (0: none, debris).
    let mut point_cell = filled(lattice.point_count(), 0u32, "point cells")?;
    for (ids, &c) in lattice.triangles().iter().zip(&cell) {
        if c != 0 {
            for &p in ids {
                let at = &mut point_cell[p as usize];
                if *at == 0 || c < *at {
                    *at = c;
                }
            }
        }
    }
    let mut crossings = CrackCrossings::new(lattice);
    crossings.set_roughness(settings.edge_roughness);
    crossings.update(lattice, input.alive);
    let triangles = coverage::Triangles {
        cell: &cell,
        point_cell: &point_cell,
        crossings: &crossings,
        time: time.as_deref(),
    };
    let cover = coverage::rasterize(
        input,
        &triangles,
        region,
        [width, height],
        samples,
        settings.max_copies,
    )?;
    drop((cell, time, intact, point_cell, crossings));

    let per_pixel = (samples * samples) as f32;
    let pixels = width as usize * height as usize;
    let mut crack = filled(pixels, 0.0f32, "crack mask")?;
    let mut coverage = filled(pixels, 0.0f32, "cell coverage")?;
    for i in 0..pixels {
        let (on, off) = (cover.intact[i], cover.broken[i]);
        crack[i] = (off & !on).count_ones() as f32 / per_pixel;
        coverage[i] = on.count_ones() as f32 / per_pixel;
    }
    let is_crack = |i: usize| cover.centre_broken[i] && cover.cells[i] == 0;
    let pixel = region.size() / Vec2::new(width as f32, height as f32);
    let wrap = input.period.is_some();
    let distance = distance::distance_transform(
        is_crack,
        width as usize,
        height as usize,
        [pixel.x as f64, pixel.y as f64],
        wrap,
    )?;
    let profile = maps::Profile {
        cell_height: settings.cell_height,
        curl: settings.curl,
        curl_width: settings.curl_width,
    };
    let heights = maps::heights(&coverage, &distance, profile)?;
    let normals = maps::normals(
        &heights,
        width as usize,
        height as usize,
        pixel.to_array(),
        wrap,
    )?;
    let break_time = cover.break_time.map(|mut map| {
        for (i, t) in map.iter_mut().enumerate() {
            if cover.cells[i] != 0 {
                *t = f32::INFINITY;
            }
        }
        map
    });
    let last_break_time = input.break_times.and_then(|times| {
        times
            .iter()
            .copied()
            .filter(|t| t.is_finite())
            .reduce(f32::max)
    });
    Ok(CrackMaps {
        width,
        height,
        region,
        period: input.period,
        crack,
        cell_coverage: coverage,
        heights,
        normals,
        cells: cover.cells,
        cell_count,
        distance,
        break_time,
        last_break_time,
        height_scale: settings.cell_height + settings.curl,
        broken_area: cover.broken_area,
    })
}
