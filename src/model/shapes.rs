//! Shaped lattices: a grid cut to a mask (a closure, a polygon with holes, or an image's alpha),
//! so that a puddle need not be a rectangle.
//!
//! The points outside the mask are removed, with their springs and triangles: nothing of them is
//! stepped or drawn. The result is a lattice of its own points ([`Lattice::grid_layout`] is
//! `None`) that keeps the grid's rows as runs of columns ([`Lattice::grid_rows`]), so the fast
//! kernel steps it.

use bevy::math::{Rect, Vec2};

use super::lattice::{FixedPoints, Lattice, LatticeBuilder, LatticeError};
#[cfg(feature = "image")]
use super::lattice::{default_max_lattice_bytes, reserve_exact};

/// A polygon with holes, in the lattice's local XY plane: a point is inside when it is inside
/// the outer ring and in none of the holes (even–odd rule over all rings).
#[derive(Clone, Debug, PartialEq)]
pub struct Polygon {
    rings: Vec<Vec<Vec2>>,
}

impl Polygon {
    /// A polygon with `outer` as its boundary (at least 3 finite vertices, in either order).
    pub fn new(outer: Vec<Vec2>) -> Result<Self, LatticeError> {
        check_ring(&outer, 0)?;
        Ok(Self { rings: vec![outer] })
    }

    /// The polygon with a hole bounded by `ring` (at least 3 finite vertices).
    pub fn with_hole(mut self, ring: Vec<Vec2>) -> Result<Self, LatticeError> {
        check_ring(&ring, self.rings.len())?;
        self.rings.push(ring);
        Ok(self)
    }

    /// Whether `p` is inside the polygon and outside its holes.
    pub fn contains(&self, p: Vec2) -> bool {
        let mut inside = false;
        for ring in &self.rings {
            let mut j = ring.len() - 1;
            for i in 0..ring.len() {
                let (a, b) = (ring[i], ring[j]);
                if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x
                {
                    inside = !inside;
                }
                j = i;
            }
        }
        inside
    }
}

fn check_ring(ring: &[Vec2], index: usize) -> Result<(), LatticeError> {
    if ring.len() < 3 {
        return Err(LatticeError::BadShape {
            reason: format!(
                "ring {index} has {} vertices, at least 3 needed",
                ring.len()
            ),
        });
    }
    if let Some(v) = ring.iter().position(|v| !v.is_finite()) {
        return Err(LatticeError::BadShape {
            reason: format!("vertex {v} of ring {index} is not finite"),
        });
    }
    Ok(())
}

/// The bytes of a `width`×`height` alpha mask, refused when over `max_bytes`.
#[cfg(feature = "image")]
fn mask_bytes(width: usize, height: usize, max_bytes: u64) -> Result<usize, LatticeError> {
    match width.checked_mul(height) {
        Some(n) if n as u64 <= max_bytes => Ok(n),
        n => Err(LatticeError::BadShape {
            reason: format!(
                "an alpha mask of {width}×{height} would need {} bytes, over the memory limit \
                 of {max_bytes} bytes",
                n.map_or(u64::MAX, |n| n as u64)
            ),
        }),
    }
}

/// An image's alpha channel laid over the grid's rectangle: a point is inside where the pixel
/// under it has an alpha of at least `threshold`. Row 0 is the top of the image (the largest y).
#[derive(Clone, Debug, PartialEq)]
pub struct AlphaMask {
    width: usize,
    height: usize,
    alpha: Vec<u8>,
    threshold: u8,
}

impl AlphaMask {
    /// A mask of `width`×`height` alpha values in row-major order, top row first.
    pub fn new(
        width: usize,
        height: usize,
        alpha: Vec<u8>,
        threshold: u8,
    ) -> Result<Self, LatticeError> {
        if width == 0 || height == 0 || width.checked_mul(height) != Some(alpha.len()) {
            return Err(LatticeError::BadShape {
                reason: format!(
                    "an alpha mask of {width}×{height} needs {} values, got {}",
                    width.saturating_mul(height),
                    alpha.len()
                ),
            });
        }
        Ok(Self {
            width,
            height,
            alpha,
            threshold,
        })
    }

    /// The alpha channel of `image` (any color type; no alpha reads as opaque), top row
    /// first, as the `image` crate stores it. The mask's size (a byte per pixel) is checked
    /// against [`default_max_lattice_bytes`] and allocated fallibly, so a huge picture gives an
    /// error, not an abort.
    #[cfg(feature = "image")]
    pub fn from_image(image: &image::DynamicImage, threshold: u8) -> Result<Self, LatticeError> {
        Self::from_image_with_limit(image, threshold, default_max_lattice_bytes())
    }

    /// [`AlphaMask::from_image`] with the caller's limit on the mask's bytes.
    #[cfg(feature = "image")]
    pub fn from_image_with_limit(
        image: &image::DynamicImage,
        threshold: u8,
        max_bytes: u64,
    ) -> Result<Self, LatticeError> {
        use image::GenericImageView;
        let (width, height) = (image.width() as usize, image.height() as usize);
        let n = mask_bytes(width, height, max_bytes)?;
        let mut alpha = Vec::new();
        reserve_exact(&mut alpha, n, "alpha mask")?;
        alpha.extend(image.pixels().map(|(_, _, p)| p.0[3]));
        Self::new(width, height, alpha, threshold)
    }

    /// The alpha channel of a PNG file's bytes ([`AlphaMask::from_image`]), decoded within
    /// [`default_max_lattice_bytes`]: a picture whose header claims more is refused before its
    /// pixels are allocated.
    #[cfg(feature = "image")]
    pub fn from_png(bytes: &[u8], threshold: u8) -> Result<Self, LatticeError> {
        Self::from_png_with_limit(bytes, threshold, default_max_lattice_bytes())
    }

    /// [`AlphaMask::from_png`] with the caller's limit, in bytes, on the decoded picture and
    /// on the mask.
    #[cfg(feature = "image")]
    pub fn from_png_with_limit(
        bytes: &[u8],
        threshold: u8,
        max_bytes: u64,
    ) -> Result<Self, LatticeError> {
        let mut reader =
            image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(max_bytes);
        reader.limits(limits);
        let image = reader.decode().map_err(|e| LatticeError::BadShape {
            reason: match e {
                image::ImageError::Limits(e) => {
                    format!("the picture does not fit the memory limit of {max_bytes} bytes: {e}")
                }
                e => format!("the picture does not decode as a PNG: {e}"),
            },
        })?;
        Self::from_image_with_limit(&image, threshold, max_bytes)
    }

    /// Whether `p` falls on a pixel at or over the threshold, with the image stretched over
    /// `area` (outside `area`: not covered).
    pub fn covers(&self, area: Rect, p: Vec2) -> bool {
        let size = area.size();
        let u = (p.x - area.min.x) / size.x.max(f32::MIN_POSITIVE);
        let v = (area.max.y - p.y) / size.y.max(f32::MIN_POSITIVE);
        if !(0.0..=1.0).contains(&u) || !(0.0..=1.0).contains(&v) {
            return false;
        }
        let x = ((u * self.width as f32) as usize).min(self.width - 1);
        let y = ((v * self.height as f32) as usize).min(self.height - 1);
        self.alpha[y * self.width + x] >= self.threshold
    }
}

impl LatticeBuilder {
    /// Builds the grid and keeps only the points for which `inside(position)` is true (at their
    /// jittered positions, if [`LatticeBuilder::jitter`] is set), with the springs and
    /// triangles between them; points left with no spring are removed too.
    ///
    /// [`FixedPoints::Rim`] fixes the shape's own boundary (every kept point with fewer than six
    /// springs), [`FixedPoints::None`] leaves it free, and a [`FixedPoints::Mask`] gives one
    /// flag per point of the full grid. An empty shape is an error.
    pub fn build_masked(self, inside: impl Fn(Vec2) -> bool) -> Result<Lattice, LatticeError> {
        let limit = self.limit();
        let rim = matches!(self.fixed_points(), FixedPoints::Rim);
        let full = if rim {
            self.fixed(FixedPoints::None).build()?
        } else {
            self.build()?
        };
        let n = full.point_count();
        let keep: Vec<bool> = full.positions().iter().map(|&p| inside(p)).collect();
        let mut degree = vec![0u8; n];
        let (springs, lengths): (Vec<[u32; 2]>, Vec<f32>) = (full.springs().iter())
            .zip(full.initial_lengths())
            .filter(|&(&[a, b], _)| keep[a as usize] && keep[b as usize])
            .map(|(&s, &l)| (s, l))
            .unzip();
        for &[a, b] in &springs {
            degree[a as usize] += 1;
            degree[b as usize] += 1;
        }
        let mut index = vec![u32::MAX; n];
        let mut positions = Vec::new();
        let mut fixed = Vec::new();
        let mut grid_points = Vec::new();
        for i in (0..n).filter(|&i| degree[i] > 0) {
            index[i] = positions.len() as u32;
            grid_points.push(i as u32);
            positions.push(full.positions()[i]);
            fixed.push(if rim { degree[i] < 6 } else { full.fixed()[i] });
        }
        if springs.is_empty() {
            return Err(LatticeError::BadShape {
                reason: "the shape keeps no spring of the grid".into(),
            });
        }
        let springs = springs
            .iter()
            .map(|&[a, b]| [index[a as usize], index[b as usize]])
            .collect();
        let triangles = full
            .triangles()
            .iter()
            .filter(|t| t.iter().all(|&p| keep[p as usize]))
            .map(|t| t.map(|p| index[p as usize]))
            .collect();
        // The grid's rest lengths (the spacing itself, where the distances computed from the
        // positions can differ from it in the last bit), so that an unjittered shape keeps one
        // rest length for every spring, as its grid does.
        let lattice = Lattice::from_parts_with_limit(positions, fixed, springs, triangles, limit)?
            .with_initial_lengths(lengths);
        Ok(match (full.torus(), full.grid_layout()) {
            (Some(torus), _) => lattice.on_torus(torus)?,
            (None, Some(layout)) => lattice.cut_from(layout, &grid_points),
            (None, None) => lattice,
        })
    }

    /// [`LatticeBuilder::build_masked`] with the points inside `polygon`.
    pub fn build_in_polygon(self, polygon: &Polygon) -> Result<Lattice, LatticeError> {
        self.build_masked(|p| polygon.contains(p))
    }

    /// [`LatticeBuilder::build_masked`] with the points `mask` covers, the image stretched over
    /// the full grid's rectangle ([`LatticeBuilder::grid_rect`]).
    pub fn build_in_alpha(self, mask: &AlphaMask) -> Result<Lattice, LatticeError> {
        let area = self.grid_rect();
        self.build_masked(|p| mask.covers(area, p))
    }
}
