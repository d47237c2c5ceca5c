//! Orientation of the crack network: each polyline of the crack graph is simplified into
//! straight pieces (Douglas–Peucker, tolerance [`SIMPLIFY_TOLERANCE`] spacings), and each
//! piece's direction, modulo 180°, is added to an 18-bin histogram weighted by its length.
//!
//! The pieces, not the dual edges of single dead springs: those only take the three
//! directions perpendicular to the lattice's springs (30°, 90°, 150°), whatever way the crack
//! runs, while a crack along a row zigzags within ±0.29 spacings of its axis, so the
//! simplified pieces follow the crack itself.

use bevy::math::Vec2;

use super::graph::CrackGraph;
use super::topology::Topology;

/// Number of bins of the orientation histogram: 10° each over [0°, 180°).
pub const ORIENTATION_BINS: usize = 18;

/// Douglas–Peucker tolerance, in spacings: a polyline's points may lie this far from the
/// straight pieces that replace it.
pub const SIMPLIFY_TOLERANCE: f32 = 0.5;

/// Length-weighted histogram of the directions of the simplified crack pieces.
pub(crate) struct Orientation {
    /// Total length in each 10° bin (bin `i` holds directions in [10·i°, 10·(i + 1)°)).
    pub bins: [f64; ORIENTATION_BINS],
    /// Total length of the pieces.
    pub length: f64,
}

impl Orientation {
    /// Measures every polyline of `graph`.
    pub fn measure(topo: &Topology, graph: &CrackGraph) -> Self {
        let mut out = Self {
            bins: [0.0; ORIENTATION_BINS],
            length: 0.0,
        };
        let tolerance = SIMPLIFY_TOLERANCE * topo.spacing;
        let mut points: Vec<Vec2> = Vec::new();
        let mut keep: Vec<bool> = Vec::new();
        let mut stack: Vec<(usize, usize)> = Vec::new();
        for line in &graph.lines {
            points.clear();
            points.extend(graph.points(topo, line));
            keep.clear();
            keep.resize(points.len(), false);
            let last = points.len() - 1;
            keep[0] = true;
            keep[last] = true;
            if line.closed {
                // A loop: split it at the point farthest from its start.
                let far = (1..last)
                    .max_by(|&a, &b| {
                        points[a]
                            .distance_squared(points[0])
                            .total_cmp(&points[b].distance_squared(points[0]))
                    })
                    .unwrap_or(0);
                keep[far] = true;
                stack.push((0, far));
                stack.push((far, last));
            } else {
                stack.push((0, last));
            }
            simplify(&points, tolerance, &mut keep, &mut stack);
            let mut from = 0;
            for to in 1..points.len() {
                if keep[to] {
                    out.add(points[to] - points[from]);
                    from = to;
                }
            }
        }
        out
    }

    /// Adds one straight piece.
    fn add(&mut self, d: Vec2) {
        let len = d.length() as f64;
        if len == 0.0 {
            return;
        }
        let deg = (d.y as f64)
            .atan2(d.x as f64)
            .to_degrees()
            .rem_euclid(180.0);
        let bin = ((deg / 10.0) as usize).min(ORIENTATION_BINS - 1);
        self.bins[bin] += len;
        self.length += len;
    }
}

/// Douglas–Peucker on the ranges on `stack`: marks in `keep` the points the pieces bend at.
fn simplify(points: &[Vec2], tolerance: f32, keep: &mut [bool], stack: &mut Vec<(usize, usize)>) {
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (pa, pb) = (points[a], points[b]);
        let chord = pb - pa;
        let len = chord.length();
        let mut worst = (0f32, a);
        for (i, &p) in points.iter().enumerate().take(b).skip(a + 1) {
            let dist = if len > 0.0 {
                chord.perp_dot(p - pa).abs() / len
            } else {
                p.distance(pa)
            };
            if dist > worst.0 {
                worst = (dist, i);
            }
        }
        if worst.0 > tolerance {
            keep[worst.1] = true;
            stack.push((a, worst.1));
            stack.push((worst.1, b));
        }
    }
}
