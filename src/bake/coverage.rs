//! What covers each pixel: the coverage samples of the mud and of broken triangles (one bit per
//! sample), and at each pixel centre the cell of the mud and the break time of the broken
//! triangle found there. The mud is every intact triangle and the pieces broken triangles keep
//! at their corners ([`crate::crack_edges`]), as the live mud layer draws them.

use bevy::math::{Rect, Vec2};

use super::error::{BakeError, filled};
use super::input::BakeInput;
use super::raster::{Grid, area, for_each_copy, for_each_span};
use crate::crack_edges::pieces::{opposite_springs, triangle_cracks};
use crate::crack_edges::{CrackCrossings, PieceVertex, piece_slots};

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
    /// Cell id of each point: the lowest of its intact triangles', 0 for a point with none
    /// (its pieces are debris, drawn as crack).
    pub point_cell: &'a [u32],
    /// Where the cracks cross the broken springs.
    pub crossings: &'a CrackCrossings,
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
    // Draws one triangle of mud (cell id `cell`) or of crack (`cell` 0, broken at `time`), at
    // every periodic copy, and counts a crack triangle's area once.
    let mut draw = |corners: [Vec2; 3], cell: u32, time: f32, count_area: bool| {
        let mut first = true;
        for_each_copy(
            corners,
            input.period,
            region,
            max_copies.into(),
            |c: [Vec2; 3]| {
                if count_area && first {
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
        )
        .map_err(|copies| BakeError::TooManyCopies { copies, max_copies })
    };
    let lattice = input.lattice;
    for (t, ids) in lattice.triangles().iter().enumerate() {
        let cell = triangles.cell[t];
        let time = triangles.time.map_or(f32::INFINITY, |times| times[t]);
        if cell != 0 {
            draw(ids.map(|i| input.positions[i as usize]), cell, time, false)?;
            continue;
        }
        // A broken triangle: crack under it, and the pieces its corners keep on top.
        let opposite = opposite_springs(lattice, t);
        let cracks = triangle_cracks(
            lattice,
            triangles.crossings,
            input.positions,
            lattice.positions(),
            t,
            opposite,
            input.material,
        );
        draw(cracks.corners, 0, time, true)?;
        let (slots, n) = piece_slots(opposite.map(|s| !input.alive[s as usize]));
        for piece in &slots[..n] {
            let corner = piece.iter().find_map(|v| match *v {
                PieceVertex::Corner(i) => Some(ids[i as usize]),
                PieceVertex::Edge { .. } => None,
            });
            let piece_cell = corner.map_or(0, |p| triangles.point_cell[p as usize]);
            if piece_cell != 0 {
                draw(piece.map(|v| cracks.place(v).0), piece_cell, time, false)?;
            }
        }
    }
    Ok(out)
}
