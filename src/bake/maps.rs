//! The height map (cells, their curled rims, the crack floor) and the tangent-space normal
//! map derived from it.

use super::error::{BakeError, filled};

/// The height profile of a bake.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Profile {
    pub cell_height: f32,
    pub curl: f32,
    pub curl_width: f32,
}

/// Height of each pixel: its cell coverage times the cell's height there,
/// `cell_height + curl · exp(−d / curl_width)` at distance `d` from the nearest crack pixel;
/// the crack floor (and anything no triangle covers) is at 0.
pub(crate) fn heights(
    cell: &[f32],
    distance: &[f32],
    profile: Profile,
) -> Result<Vec<f32>, BakeError> {
    let mut out = filled(cell.len(), 0.0f32, "height map")?;
    for ((h, &f), &d) in out.iter_mut().zip(cell).zip(distance) {
        if f > 0.0 {
            let rim = if profile.curl > 0.0 {
                profile.curl * (-d / profile.curl_width).exp()
            } else {
                0.0
            };
            *h = f * (profile.cell_height + rim);
        }
    }
    Ok(out)
}

/// A component of a unit vector, −1..=1, as a byte: `round((c + 1) / 2 · 255)` (half away from
/// zero), written without `f32::round`, which is a library call on targets without SSE4.1.
#[inline]
fn encode_unit(c: f32) -> u8 {
    let v = ((c + 1.0) * 0.5 * 255.0).clamp(0.0, 255.0);
    let t = v as u32;
    (if v - t as f32 >= 0.5 { t + 1 } else { t }) as u8
}

/// Tangent-space normals of the height field (+X right, +Y up the image, +Z out of the
/// surface), from central differences over pixels of size `pixel` (one-sided at the image's
/// edges, or across them with `wrap`), encoded as RGB8: `round((n + 1) / 2 · 255)`.
pub(crate) fn normals(
    heights: &[f32],
    width: usize,
    height: usize,
    pixel: [f32; 2],
    wrap: bool,
) -> Result<Vec<[u8; 3]>, BakeError> {
    let mut out = filled(heights.len(), [0u8; 3], "normal map")?;
    let at = |x: usize, y: usize| heights[y * width + x];
    // The neighbours of `i` on a line of `n` and the distance between them, in pixels.
    let neighbours = |i: usize, n: usize| -> (usize, usize, f32) {
        if wrap {
            ((i + n - 1) % n, (i + 1) % n, 2.0)
        } else {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (a, b, (b - a) as f32)
        }
    };
    for y in 0..height {
        let (up, down, dy) = neighbours(y, height);
        for x in 0..width {
            let (left, right, dx) = neighbours(x, width);
            let gx = if dx > 0.0 {
                (at(right, y) - at(left, y)) / (dx * pixel[0])
            } else {
                0.0
            };
            // Rows run down the image, so +Y (up) is towards the previous row.
            let gy = if dy > 0.0 {
                (at(x, up) - at(x, down)) / (dy * pixel[1])
            } else {
                0.0
            };
            let len = (gx * gx + gy * gy + 1.0).sqrt();
            let n = [-gx / len, -gy / len, 1.0 / len];
            out[y * width + x] = n.map(encode_unit);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::encode_unit;

    #[test]
    fn encode_unit_rounds_half_away_from_zero() {
        for i in 0..=20_000 {
            let c = -1.0 + i as f32 / 10_000.0;
            let expected = ((c + 1.0) * 0.5 * 255.0).round() as u8;
            assert_eq!(encode_unit(c), expected, "c = {c}");
        }
        assert_eq!(encode_unit(0.0), 128);
        assert_eq!((encode_unit(-1.0), encode_unit(1.0)), (0, 255));
    }
}
