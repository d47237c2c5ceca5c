//! Writing [`CrackMaps`] as PNG files (feature `bake`): 8-bit gray for the mask, 16-bit gray
//! for height, distance, break time and cell ids, RGB8 for normals and cell colors.

use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};

use super::CrackMaps;

/// One file [`write_maps`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WrittenMap {
    /// Which map it holds: its file name without `.png` (`mask`, `height`, …).
    pub name: &'static str,
    /// Where it was written.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
}

/// Why the maps could not be written.
#[derive(Debug)]
pub struct WriteError {
    /// The file (or folder) being written.
    pub path: PathBuf,
    /// What went wrong.
    pub source: image::ImageError,
}

impl fmt::Display for WriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "could not write {}: {}",
            self.path.display(),
            self.source
        )
    }
}

impl std::error::Error for WriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// 16-bit value that marks "never" or "no crack" in `distance.png` and `break_time.png`.
pub const NEVER: u16 = u16::MAX;

/// Writes every map of `maps` into `dir` (made if missing), in this order: `mask.png`
/// (crack coverage, 8-bit gray, 255 = all crack), `height.png` (16-bit gray, height /
/// `height_scale`), `normal.png` (RGB8), `cells.png` (RGB8, a color per cell from
/// [`cell_color`], black for crack), `cell_ids.png` (16-bit gray ids, only when
/// `cell_count ≤ 65535`), `distance.png` (16-bit gray, distance / [`CrackMaps::max_distance`],
/// 65535 where infinite) and, with break times, `break_time.png` (16-bit gray,
/// round(t / `last_break_time` · 65534), 65535 where never).
///
/// Maps whose lengths do not fit their size ([`CrackMaps::check`]) are refused before anything
/// is written, with a dimension-mismatch error.
pub fn write_maps(maps: &CrackMaps, dir: &Path) -> Result<Vec<WrittenMap>, WriteError> {
    if maps.check().is_err() {
        return Err(WriteError {
            path: dir.to_path_buf(),
            source: image::ImageError::Parameter(image::error::ParameterError::from_kind(
                image::error::ParameterErrorKind::DimensionMismatch,
            )),
        });
    }
    std::fs::create_dir_all(dir).map_err(|e| WriteError {
        path: dir.to_path_buf(),
        source: image::ImageError::IoError(e),
    })?;
    let mut written = Vec::new();
    let (w, h) = (maps.width, maps.height);
    let mut put = |name: &'static str, bytes: &[u8], color: ExtendedColorType| {
        let path = dir.join(format!("{name}.png"));
        let result = write_png(&path, bytes, w, h, color);
        match result {
            Ok(bytes) => {
                written.push(WrittenMap { name, path, bytes });
                Ok(())
            }
            Err(source) => Err(WriteError { path, source }),
        }
    };
    let mask: Vec<u8> = maps.crack.iter().map(|&c| unit_to_u8(c)).collect();
    put("mask", &mask, ExtendedColorType::L8)?;
    drop(mask);
    let scale = maps.height_scale;
    let height = to_u16_bytes(maps.heights.iter().map(|&v| {
        if scale > 0.0 {
            unit_to_u16(v / scale)
        } else {
            0
        }
    }));
    put("height", &height, ExtendedColorType::L16)?;
    drop(height);
    put(
        "normal",
        maps.normals.as_flattened(),
        ExtendedColorType::Rgb8,
    )?;
    let colors: Vec<u8> = maps.cells.iter().flat_map(|&id| cell_color(id)).collect();
    put("cells", &colors, ExtendedColorType::Rgb8)?;
    drop(colors);
    if maps.cell_count <= u16::MAX as u32 {
        let ids = to_u16_bytes(maps.cells.iter().map(|&id| id as u16));
        put("cell_ids", &ids, ExtendedColorType::L16)?;
    }
    let max = maps.max_distance();
    let distance = to_u16_bytes(maps.distance.iter().map(|&d| {
        if !d.is_finite() {
            NEVER
        } else if max > 0.0 {
            unit_to_u16(d / max)
        } else {
            0
        }
    }));
    put("distance", &distance, ExtendedColorType::L16)?;
    drop(distance);
    if let Some(times) = &maps.break_time {
        let last = maps.last_break_time.unwrap_or(0.0);
        let encoded = to_u16_bytes(times.iter().map(|&t| {
            if !t.is_finite() {
                NEVER
            } else if last > 0.0 {
                ((t / last).clamp(0.0, 1.0) * (NEVER - 1) as f32).round() as u16
            } else {
                0
            }
        }));
        put("break_time", &encoded, ExtendedColorType::L16)?;
    }
    Ok(written)
}

/// The old name of [`cell_color`].
#[deprecated(
    since = "0.5.0",
    note = "renamed `cell_color` (Bevy's spelling); removed in 0.6"
)]
pub fn cell_colour(id: u32) -> [u8; 3] {
    cell_color(id)
}

/// The color of cell `id` in `cells.png`: black for 0 (crack), else each channel in 48..=255
/// from a hash of the id, the same in every bake.
pub fn cell_color(id: u32) -> [u8; 3] {
    if id == 0 {
        return [0; 3];
    }
    // SplitMix64's finaliser.
    let mut z = (id as u64).wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    [0, 8, 16].map(|shift| 48 + (((z >> shift) & 0xff) as u32 * 207 / 255) as u8)
}

/// `v` in 0..=1 as 0..=255 (clamped).
fn unit_to_u8(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// `v` in 0..=1 as 0..=65535 (clamped).
fn unit_to_u16(v: f32) -> u16 {
    (v.clamp(0.0, 1.0) * 65535.0).round() as u16
}

/// 16-bit samples as the native-endian bytes the PNG encoder takes.
fn to_u16_bytes(values: impl Iterator<Item = u16>) -> Vec<u8> {
    values.flat_map(u16::to_ne_bytes).collect()
}

/// Encodes one PNG (fast compression, adaptive filters) and returns its size in bytes.
fn write_png(
    path: &Path,
    bytes: &[u8],
    width: u32,
    height: u32,
    color: ExtendedColorType,
) -> Result<u64, image::ImageError> {
    let file = File::create(path)?;
    let mut out = BufWriter::new(file);
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(bytes, width, height, color)?;
    let file = out.into_inner().map_err(|e| e.into_error())?;
    Ok(file.metadata()?.len())
}
