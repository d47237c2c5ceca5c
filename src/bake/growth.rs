//! When each crack pixel of a bake opens, so that a material can reveal the cracks over time
//! without simulating: in the order and at the pace they formed, then widening.

use super::CrackMaps;
use super::error::{BakeError, filled};

/// When each pixel of a bake shows as crack: it opens at `time + share · widening`, where
/// `widening` is chosen when the growth is played (the growth material's `widening`).
#[derive(Clone, Debug, PartialEq)]
pub struct CrackOpening {
    /// Per pixel, `[time, share]`: `time` is when the crack there broke, in simulated seconds
    /// (0 for a crack with no recorded time and for pixels without crack); `share` (0..=1) is
    /// how late in the widening the pixel opens: 0 at the middle of the widest crack, 1 at a
    /// crack's edge, so cracks open along their middle first and widen afterwards.
    pub pixels: Vec<[f32; 2]>,
    /// The latest break time of the bake (0 when none is recorded): with `widening` added, the
    /// time at which the growth is complete.
    pub last_break: f32,
}

impl CrackOpening {
    /// The opening times of `maps`.
    ///
    /// A pixel with crack coverage opens at the break time at its centre
    /// ([`CrackMaps::break_time`]) or, for an anti-aliased edge pixel whose centre lies on a
    /// cell, at the earliest break time among its eight neighbours. Its share is one minus its
    /// distance to the nearest cell ([`CrackMaps::distance_to_cells`]) over the largest such
    /// distance of the bake.
    pub fn from_maps(maps: &CrackMaps) -> Result<Self, BakeError> {
        maps.check()?;
        let (w, h) = (maps.width as usize, maps.height as usize);
        let depth = maps.distance_to_cells()?;
        let deepest = (0..w * h)
            .filter(|&i| maps.crack[i] > 0.0 && depth[i].is_finite())
            .map(|i| depth[i])
            .fold(0.0f32, f32::max);
        let wrap = maps.period.is_some();
        let time_at = |x: usize, y: usize| -> f32 {
            let Some(times) = &maps.break_time else {
                return 0.0;
            };
            let centre = times[y * w + x];
            if centre.is_finite() {
                return centre;
            }
            let mut earliest = f32::INFINITY;
            for dy in [-1isize, 0, 1] {
                for dx in [-1isize, 0, 1] {
                    let (nx, ny) = (x as isize + dx, y as isize + dy);
                    let (nx, ny) = if wrap {
                        (nx.rem_euclid(w as isize), ny.rem_euclid(h as isize))
                    } else if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    } else {
                        (nx, ny)
                    };
                    earliest = earliest.min(times[ny as usize * w + nx as usize]);
                }
            }
            if earliest.is_finite() { earliest } else { 0.0 }
        };
        let mut pixels = filled(w * h, [0.0f32; 2], "crack opening map")?;
        for y in 0..h {
            for x in 0..w {
                let i = y * w + x;
                if maps.crack[i] <= 0.0 {
                    continue;
                }
                let share = if deepest > 0.0 && depth[i].is_finite() {
                    1.0 - (depth[i] / deepest).clamp(0.0, 1.0)
                } else {
                    1.0
                };
                pixels[i] = [time_at(x, y), share];
            }
        }
        Ok(Self {
            pixels,
            last_break: maps.last_break_time.unwrap_or(0.0),
        })
    }

    /// Whether pixel `i` shows as crack at `time` with cracks widening over `widening` seconds.
    pub fn is_open(&self, i: usize, time: f32, widening: f32) -> bool {
        let [at, share] = self.pixels[i];
        time >= at + share * widening
    }
}
