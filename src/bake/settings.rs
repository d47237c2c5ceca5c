//! [`BakeSettings`]: the maps' size, the region they cover, the height profile and the
//! anti-aliasing, validated before anything is allocated.

use bevy::math::Rect;

use super::error::BakeError;
use super::input::BakeInput;

/// Largest width or height of a baked map, in pixels.
pub const MAX_BAKE_SIZE: u32 = 8192;

/// The default of [`BakeSettings::max_copies`]: each triangle drawn at most 1024 times, a region
/// of up to 30×30 periods.
pub const DEFAULT_MAX_COPIES: u32 = 1024;

/// Bytes [`bake`](super::bake) allocates per pixel, every buffer counted as if all were alive
/// at once: the coverage (two sample masks, cell id, centre flag, break time: 13), crack and
/// cell coverage (8), the distance transform's mask, scratch and output (1 + 8 + 8 + 4), the
/// distance, height and normal maps (4 + 4 + 3).
const BYTES_PER_PIXEL: u64 = 13 + 8 + 21 + 11;
/// Bytes per triangle: its intact flag, break time, and the cell labelling's forest, labels
/// and ids.
const BYTES_PER_TRIANGLE: u64 = 1 + 4 + 4 + 4 + 4;
/// Bytes per spring: the two triangles on its sides (8), and the crack crossings' (8 for the
/// triangles again, its crossing byte, and at most 52 of scratch were it broken), with the points'
/// cell ids (4 bytes a point, fewer points than springs).
const BYTES_PER_SPRING: u64 = 8 + 8 + 1 + 52 + 4;
/// Bytes per pixel column: the distance transform's line scratch (three copies of a row of
/// four 8-byte values when wrapping) and its column sweep.
const BYTES_PER_COLUMN: u64 = 3 * 4 * 8 + 8;

/// How to bake: map size, region, height profile and anti-aliasing. Lengths are in lattice
/// units (the coordinates of the lattice's points).
#[derive(Clone, Debug, PartialEq)]
pub struct BakeSettings {
    /// Width of every map in pixels, 1..=[`MAX_BAKE_SIZE`].
    pub width: u32,
    /// Height of every map in pixels, 1..=[`MAX_BAKE_SIZE`].
    pub height: u32,
    /// The rectangle of the surface's plane the maps cover; `None`: the lattice's bounds
    /// ([`Lattice::bounds`](crate::model::Lattice::bounds)), or `[0, period)` for a tileable
    /// bake. Pixel row 0 is the rectangle's top (largest y), column 0 its left (smallest x).
    pub region: Option<Rect>,
    /// Height of a cell's flat top above the crack floor (which is at 0), ≥ 0.
    pub cell_height: f32,
    /// Extra height of a cell's rim where it meets a crack, ≥ 0 (0: flat cells). The rim
    /// rises by `curl · exp(−d / curl_width)` at distance `d` from the nearest crack pixel.
    pub curl: f32,
    /// Distance over which the rim's curl falls off by a factor e, > 0.
    pub curl_width: f32,
    /// How far plate edges wiggle, as a fraction of a spring, 0 to
    /// [`MAX_ROUGHNESS`](crate::crack_edges::crossings::MAX_ROUGHNESS) (default 0.15, as
    /// `MudStyle::edge_roughness`): the same value draws the same edges as the live mud layer.
    pub edge_roughness: f32,
    /// Samples per pixel side for the coverage (1..=4: up to 4×4 samples per pixel).
    pub supersampling: u32,
    /// Most copies of one triangle a tileable bake draws, ≥ 1 (default
    /// [`DEFAULT_MAX_COPIES`]): a region that spans more periods than this allows is refused
    /// ([`BakeError::TooManyCopies`]) rather than drawing every triangle that many times.
    pub max_copies: u32,
    /// Most bytes the bake may allocate ([`BakeSettings::bytes_needed`]); `None`: the crate's
    /// limit, [`default_max_lattice_bytes`](crate::model::default_max_lattice_bytes) (a quarter
    /// of the machine's memory). A bake over it is refused before anything is allocated.
    pub max_bytes: Option<u64>,
}

impl BakeSettings {
    /// Square maps of `size`×`size` pixels with the default profile: cells 1 high, a rim
    /// curl of 0.25 that falls off over 1 lattice unit, 4×4 samples per pixel.
    pub fn square(size: u32) -> Self {
        Self {
            width: size,
            height: size,
            ..Self::default()
        }
    }

    /// Checks every field: the size, the supersampling, finite non-negative heights, a positive
    /// curl width and (when given) a finite region with area.
    pub fn validate(&self) -> Result<(), BakeError> {
        let size_ok = |n: u32| (1..=MAX_BAKE_SIZE).contains(&n);
        if !size_ok(self.width) || !size_ok(self.height) {
            return Err(BakeError::Size {
                width: self.width,
                height: self.height,
            });
        }
        if !(1..=4).contains(&self.supersampling) {
            return Err(BakeError::Supersampling(self.supersampling));
        }
        for (name, value) in [("cell_height", self.cell_height), ("curl", self.curl)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(BakeError::BadSetting {
                    name,
                    value,
                    allowed: "finite and ≥ 0",
                });
            }
        }
        if !(self.curl_width.is_finite() && self.curl_width > 0.0) {
            return Err(BakeError::BadSetting {
                name: "curl_width",
                value: self.curl_width,
                allowed: "finite and > 0",
            });
        }
        let rough = crate::crack_edges::crossings::MAX_ROUGHNESS;
        if !(self.edge_roughness.is_finite() && (0.0..=rough).contains(&self.edge_roughness)) {
            return Err(BakeError::BadSetting {
                name: "edge_roughness",
                value: self.edge_roughness,
                allowed: "in 0 to 0.4",
            });
        }
        if let Some(region) = self.region {
            check_region(region)?;
        }
        if self.max_copies == 0 {
            return Err(BakeError::BadSetting {
                name: "max_copies",
                value: 0.0,
                allowed: "≥ 1",
            });
        }
        Ok(())
    }

    /// The most bytes [`bake`](super::bake) allocates for `input` with these settings
    /// (saturated at `u64::MAX`): the maps and their scratch, per pixel, per triangle and per
    /// spring of the lattice. The supersampling costs nothing here (a pixel's samples are bits
    /// of one mask).
    pub fn bytes_needed(&self, input: &BakeInput) -> u64 {
        let lattice = input.lattice;
        let pixels = self.width as u64 * self.height as u64;
        pixels
            .saturating_mul(BYTES_PER_PIXEL)
            .saturating_add((lattice.triangles().len() as u64).saturating_mul(BYTES_PER_TRIANGLE))
            .saturating_add((lattice.spring_count() as u64).saturating_mul(BYTES_PER_SPRING))
            .saturating_add((self.width as u64).saturating_mul(BYTES_PER_COLUMN))
    }

    /// The memory limit of these settings: [`BakeSettings::max_bytes`], or the crate's default.
    pub fn memory_limit(&self) -> u64 {
        self.max_bytes
            .unwrap_or_else(crate::model::default_max_lattice_bytes)
    }

    /// Checks what depends on both the settings and `input` (after [`BakeSettings::validate`]
    /// and [`BakeInput::validate`]): the memory the bake needs against
    /// [`BakeSettings::memory_limit`], the region (finite, with pixels and samples whose size
    /// `f32` holds: [`BakeError::BadRegion`]) and, for a tileable bake, the copies of a triangle
    /// the region needs against [`BakeSettings::max_copies`]. Nothing is allocated.
    pub fn check_against(&self, input: &BakeInput) -> Result<(), BakeError> {
        self.check_bytes(input, self.bytes_needed(input))?;
        let region = self.region_for(input);
        check_region(region)?;
        // The coverage samples' and the pixels' sizes, and their inverses, must be positive and
        // finite in `f32` (a region a few ulps wide has pixels of width 0).
        let samples = self.supersampling.max(1) as f32;
        let pixels = bevy::math::Vec2::new(self.width as f32, self.height as f32);
        let size = region.size();
        for cells in [pixels, pixels * samples] {
            let (cell, scale) = (size / cells, cells / size);
            if !(cell.is_finite() && scale.is_finite() && cell.x > 0.0 && cell.y > 0.0) {
                return Err(BakeError::BadRegion(region));
            }
        }
        if let Some(period) = input.period {
            let copies = super::raster::copies_needed(region, period);
            if copies > self.max_copies as u64 {
                return Err(BakeError::TooManyCopies {
                    copies,
                    max_copies: self.max_copies,
                });
            }
        }
        Ok(())
    }

    /// Refuses `bytes` of work on `input` past [`BakeSettings::memory_limit`], naming the limit
    /// ([`BakeError::OverMemoryLimit`]).
    pub(crate) fn check_bytes(&self, input: &BakeInput, bytes: u64) -> Result<(), BakeError> {
        let limit = self.memory_limit();
        if bytes > limit {
            return Err(BakeError::OverMemoryLimit {
                width: self.width,
                height: self.height,
                triangles: input.lattice.triangles().len(),
                bytes,
                limit,
            });
        }
        Ok(())
    }

    /// The region a bake of `input` covers: [`BakeSettings::region`], else one period of a
    /// periodic input, else the lattice's bounds.
    pub fn region_for(&self, input: &BakeInput) -> Rect {
        match (self.region, input.period) {
            (Some(region), _) => region,
            (None, Some(p)) => Rect::from_corners(bevy::math::Vec2::ZERO, p),
            (None, None) => input.lattice.bounds(),
        }
    }
}

/// Refuses a region that is not finite or has no area, or whose size overflows `f32`.
fn check_region(region: Rect) -> Result<(), BakeError> {
    let size = region.max - region.min;
    if region.min.is_finite()
        && region.max.is_finite()
        && size.is_finite()
        && size.x > 0.0
        && size.y > 0.0
    {
        Ok(())
    } else {
        Err(BakeError::BadRegion(region))
    }
}

impl Default for BakeSettings {
    /// 1024×1024 pixels, cells 1 high, rim curl 0.25 over 1 lattice unit, 4×4 samples, at
    /// most [`DEFAULT_MAX_COPIES`] copies of a triangle, the crate's memory limit.
    fn default() -> Self {
        Self {
            width: 1024,
            height: 1024,
            region: None,
            cell_height: 1.0,
            curl: 0.25,
            curl_width: 1.0,
            edge_roughness: 0.15,
            supersampling: 4,
            max_copies: DEFAULT_MAX_COPIES,
            max_bytes: None,
        }
    }
}
