//! [`BakeSettings`]: the maps' size, the region they cover, the height profile and the
//! anti-aliasing, validated before anything is allocated.

use bevy::math::Rect;

use super::error::BakeError;

/// Largest width or height of a baked map, in pixels.
pub const MAX_BAKE_SIZE: u32 = 8192;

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
    /// Height of a plate's flat top above the crack floor (which is at 0), ≥ 0.
    pub plate_height: f32,
    /// Extra height of a plate's rim where it meets a crack, ≥ 0 (0: flat plates). The rim
    /// rises by `curl · exp(−d / curl_width)` at distance `d` from the nearest crack pixel.
    pub curl: f32,
    /// Distance over which the rim's curl falls off by a factor e, > 0.
    pub curl_width: f32,
    /// Samples per pixel side for the coverage (1..=4: up to 4×4 samples per pixel).
    pub supersampling: u32,
}

impl BakeSettings {
    /// Square maps of `size`×`size` pixels with the default profile: plates 1 high, a rim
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
        for (name, value) in [("plate_height", self.plate_height), ("curl", self.curl)] {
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
        if let Some(region) = self.region {
            check_region(region)?;
        }
        Ok(())
    }
}

/// Refuses a region that is not finite or has no area.
pub(crate) fn check_region(region: Rect) -> Result<(), BakeError> {
    let size = region.max - region.min;
    if region.min.is_finite() && region.max.is_finite() && size.x > 0.0 && size.y > 0.0 {
        Ok(())
    } else {
        Err(BakeError::BadRegion(region))
    }
}

impl Default for BakeSettings {
    /// 1024×1024 pixels, plates 1 high, rim curl 0.25 over 1 lattice unit, 4×4 samples.
    fn default() -> Self {
        Self {
            width: 1024,
            height: 1024,
            region: None,
            plate_height: 1.0,
            curl: 0.25,
            curl_width: 1.0,
            supersampling: 4,
        }
    }
}
