//! What covers each pixel: the coverage samples of intact and of broken triangles (one bit per
//! sample), and at each pixel centre the cell of the intact triangle and the break time of the
//! broken triangle found there.

use bevy::math::{Rect, Vec2};

use super::error::{BakeError, filled};
use super::input::BakeInput;
use super::raster::{Grid, area, for_each_copy, for_each_span};

/// The rasterized triangles of one bake, one entry per pixel (row-major, row 0 at the top).
pub(crate) struct Coverage {
    /// Samples covered by an intact triangle, one bit each (bit `row·s + column` of the
    /// pixel's s×s samples).
    pub intact: Vec<u16>,
    /// Samples covered by a broken triangle.
    pub broken: Vec<u16>,
    /// Lowest cell id of the intact triangles covering the pixel centre; 0 where none does.
    pub cells: Vec<u32>,
    /// `true` where a broken triangle covers the pixel centre.
    pub centre_broken: Vec<bool>,
    /// Earliest break time of the broken triangles covering the pixel centre (`INFINITY`
    /// where none does), when the input has break times.
    pub break_time: Option<Vec<f32>>,
    /// Total area of the broken triangles at their current (minimum-image) corners.
    pub broken_area: f64,
}

/// Per-triangle facts the rasterizer needs.
pub(crate) struct Triangles<'a> {
    /// Cell id of each triangle, 0 for a broken one.
    pub cell: &'a [u32],
    /// Earliest break time of each broken triangle's dead springs, when known.
    pub time: Option<&'a [f32]>,
}

/// Rasterizes every triangle of `input` over `region` into `width`×`height` pixels of
/// `samples`×`samples` coverage samples, drawing each triangle at most `max_copies` times
/// (its periodic copies): a triangle that would need more is [`BakeError::TooManyCopies`].
pub(crate) fn rasterize(
    input: &BakeInput,
    triangles: &Triangles,
    region: Rect,
    [width, height]: [u32; 2],
    samples: u32,
    max_copies: u32,
) -> Result<Coverage, BakeError> {
    let pixels = width as usize * height as usize;
    let mut out = Coverage {
        intact: filled(pixels, 0u16, "intact coverage")?,
        broken: filled(pixels, 0u16, "broken coverage")?,
        cells: filled(pixels, 0u32, "cell map")?,
        centre_broken: filled(pixels, false, "crack centres")?,
        break_time: match triangles.time {
            Some(_) => Some(filled(pixels, f32::INFINITY, "break-time map")?),
            None => None,
        },
        broken_area: 0.0,
    };
    let sample_grid = Grid::new(region, width * samples, height * samples);
    let pixel_grid = Grid::new(region, width, height);
    let s = samples as usize;
    let w = width as usize;
    for (t, corners) in input.lattice.triangles().iter().enumerate() {
        let corners = corners.map(|i| input.positions[i as usize]);
        let cell = triangles.cell[t];
        let time = triangles.time.map_or(f32::INFINITY, |times| times[t]);
        let mut first = true;
        let copies = for_each_copy(
            corners,
            input.period,
            region,
            max_copies.into(),
            |c: [Vec2; 3]| {
                if cell == 0 && first {
                    out.broken_area += area(c) as f64;
                }
                first = false;
                let bits = if cell != 0 {
                    &mut out.intact
                } else {
                    &mut out.broken
                };
                for_each_span(
                    &sample_grid,
                    c.map(|p| sample_grid.place(p)),
                    |row, start, end| {
                        let (py, sub) = (row as usize / s, row as usize % s);
                        let (start, end) = (start as usize, end as usize);
                        let line = &mut bits[py * w..(py + 1) * w];
                        let first = start / s;
                        for (px, pixel) in (first..).zip(&mut line[first..=(end - 1) / s]) {
                            let lo = start.max(px * s);
                            let hi = end.min((px + 1) * s);
                            let run = ((1u32 << (hi - lo)) - 1) << (sub * s + lo - px * s);
                            *pixel |= run as u16;
                        }
                    },
                );
                for_each_span(
                    &pixel_grid,
                    c.map(|p| pixel_grid.place(p)),
                    |row, start, end| {
                        let line = row as usize * w;
                        let range = line + start as usize..line + end as usize;
                        if cell != 0 {
                            for id in &mut out.cells[range] {
                                if *id == 0 || cell < *id {
                                    *id = cell;
                                }
                            }
                        } else {
                            out.centre_broken[range.clone()].fill(true);
                            if let Some(map) = &mut out.break_time {
                                for v in &mut map[range] {
                                    *v = v.min(time);
                                }
                            }
                        }
                    },
                );
            },
        );
        copies.map_err(|copies| BakeError::TooManyCopies { copies, max_copies })?;
    }
    Ok(out)
}
