//! How smooth the plate edges are: the turning angles along them.
//!
//! A plate's edge is a chain of segments: whole-triangle edges when cracked triangles are left
//! out ([`EdgeDrawing::Triangles`], the drawing before 0.6), or the pieces' cut edges
//! ([`EdgeDrawing::Pieces`]). At each node where two segments meet, the edge turns by the angle
//! between them: 0 on a straight run, 60° or 120° at each step of a staircase along the
//! lattice's three directions. [`edge_turns`] sums them up.

use bevy::math::Vec2;

use super::CrackCrossings;
use super::pieces::{PieceVertex, cut_edges, opposite_springs, triangle_cracks};
use crate::model::Lattice;

/// Which drawing of the plate edges to measure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EdgeDrawing {
    /// Every triangle with a broken spring left out, as the mud layer drew cracks before 0.6.
    Triangles,
    /// Triangles cut into the pieces their corners keep ([`super::pieces`]), at crossings moved
    /// by `roughness` ([`CrackCrossings::set_roughness`]; 0 for the smooth crossings).
    Pieces {
        /// The edge roughness, as a fraction of a spring.
        roughness: f32,
    },
}

/// The turning angles along a surface's plate edges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EdgeTurns {
    /// Nodes where exactly two edge segments meet (the turns measured).
    pub nodes: usize,
    /// Mean turning angle at those nodes, in degrees.
    pub mean_degrees: f64,
    /// Share of those nodes turning by more than 45° (a staircase's steps turn by 60° or more).
    pub sharp_share: f64,
    /// The edges' total length, in lattice spacings.
    pub length: f64,
    /// Total turning per lattice spacing of edge, in degrees: what a longer, smoother edge
    /// spreads thinner.
    pub degrees_per_spacing: f64,
    /// How many nodes turn by 0–10°, 10–20°, ... 170–180°.
    pub histogram: [usize; 18],
}

/// How wide a piece's gap must be, in lattice spacings, for its cut edge to be seen (a narrower
/// one is a hairline, not a plate's edge).
pub const OPEN_GAP: f32 = 0.05;

/// The turning angles along the plate edges of a surface of `lattice` with current point
/// positions `positions` and spring flags `alive`, drawn as `drawing`, with the mud's length
/// `material` per unit of initial length ([`super::material_length`]; 1 for a surface that has
/// not shrunk). `spacing` is the lattice spacing the lengths are given in.
pub fn edge_turns(
    lattice: &Lattice,
    positions: &[Vec2],
    alive: &[bool],
    drawing: EdgeDrawing,
    material: f32,
    spacing: f32,
) -> EdgeTurns {
    let springs = lattice.springs();
    let points = lattice.point_count();
    // Node keys: an edge point is (spring, side), 2·s or 2·s + 1; a lattice point 2·springs + p.
    let mut ends: Vec<([Vec2; 2], u8)> = vec![([Vec2::ZERO; 2], 0); 2 * springs.len() + points];
    let mut length = 0.0f64;
    let mut add = |a: usize, b: usize, from_a: Vec2| {
        length += f64::from(from_a.length());
        for (node, dir) in [(a, from_a), (b, -from_a)] {
            let (dirs, n) = &mut ends[node];
            if (*n as usize) < 2 {
                dirs[*n as usize] = dir;
            }
            *n = n.saturating_add(1);
        }
    };
    let point_node = |p: u32| 2 * springs.len() + p as usize;
    let tri_springs = lattice.triangle_springs();
    let triangle_alive = |t: usize| tri_springs[t].iter().all(|&s| alive[s as usize]);
    match drawing {
        EdgeDrawing::Triangles => {
            let mut sides = vec![[u32::MAX; 2]; springs.len()];
            lattice.fill_spring_triangles(&mut sides);
            for (s, &[a, b]) in springs.iter().enumerate() {
                let [t, u] = sides[s];
                if t == u32::MAX || u == u32::MAX {
                    continue;
                }
                if triangle_alive(t as usize) != triangle_alive(u as usize) {
                    let d = lattice.separation(positions[a as usize], positions[b as usize]);
                    add(point_node(a), point_node(b), d);
                }
            }
        }
        EdgeDrawing::Pieces { roughness } => {
            let mut crossings = CrackCrossings::new(lattice);
            crossings.set_roughness(roughness);
            crossings.update(lattice, alive);
            let x0 = lattice.positions();
            for (t, corners) in lattice.triangles().iter().enumerate() {
                if triangle_alive(t) {
                    continue;
                }
                let opposite = opposite_springs(lattice, t);
                let cracks =
                    triangle_cracks(lattice, &crossings, positions, x0, t, opposite, material);
                let broken = opposite.map(|s| !alive[s as usize]);
                let node = |v: PieceVertex| match v {
                    PieceVertex::Corner(i) => point_node(corners[i as usize]),
                    PieceVertex::Edge { from, to } => {
                        let s = opposite[3 - from as usize - to as usize] as usize;
                        let [a, b] = springs[s];
                        2 * s + usize::from(corners[from as usize] != a.min(b))
                    }
                };
                let (edges, n) = cut_edges(broken);
                for &(v, w) in &edges[..n] {
                    let ((p, gap_p), (q, gap_q)) = (cracks.place(v), cracks.place(w));
                    // Seen from above where the crack is open at both ends (a corner, the
                    // tip of a wedge, has no gap of its own).
                    let open = |v: PieceVertex, gap: f32| {
                        matches!(v, PieceVertex::Corner(_)) || gap >= OPEN_GAP * spacing
                    };
                    if open(v, gap_p) && open(w, gap_q) {
                        add(node(v), node(w), q - p);
                    }
                }
            }
        }
    }
    let (mut nodes, mut sum, mut sharp) = (0usize, 0.0f64, 0usize);
    let mut histogram = [0usize; 18];
    for &(dirs, n) in &ends {
        if n != 2 {
            continue;
        }
        let (u, v) = (dirs[0], dirs[1]);
        if u.length_squared() == 0.0 || v.length_squared() == 0.0 {
            continue;
        }
        // The angle between the two segments leaving the node; a straight run has π.
        let between = f64::from(u.angle_to(v).abs());
        let turn = (std::f64::consts::PI - between).to_degrees();
        nodes += 1;
        sum += turn;
        sharp += usize::from(turn > 45.0);
        histogram[((turn / 10.0) as usize).min(17)] += 1;
    }
    let length = length / f64::from(spacing);
    EdgeTurns {
        nodes,
        mean_degrees: if nodes > 0 { sum / nodes as f64 } else { 0.0 },
        sharp_share: if nodes > 0 {
            sharp as f64 / nodes as f64
        } else {
            0.0
        },
        length,
        degrees_per_spacing: if length > 0.0 { sum / length } else { 0.0 },
        histogram,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::crack_edges::crossings::tests::crack_along;

    /// The lattice's points moved `by` away from the vertical line at `x = line` on each side:
    /// two plates pulled apart.
    fn opened(lattice: &Lattice, line: f32, by: f32) -> Vec<Vec2> {
        (lattice.positions().iter())
            .map(|&p| p + Vec2::X * if p.x < line { -by } else { by })
            .collect()
    }

    #[test]
    fn a_crack_between_the_lattice_directions_turns_less_as_pieces() {
        let lattice = Lattice::grid(40, 40).build().unwrap();
        let alive = crack_along(&lattice, Vec2::new(17.3, 0.0), Vec2::Y);
        let x = opened(&lattice, 17.3, 0.15);
        let old = edge_turns(&lattice, &x, &alive, EdgeDrawing::Triangles, 1.0, 1.0);
        let new = edge_turns(
            &lattice,
            &x,
            &alive,
            EdgeDrawing::Pieces { roughness: 0.0 },
            1.0,
            1.0,
        );
        // Whole triangles: a staircase, every node a 60° step or more.
        assert!(old.sharp_share > 0.9, "{old:?}");
        assert!(new.sharp_share < 0.1, "{new:?}");
        assert!(
            new.degrees_per_spacing < 0.2 * old.degrees_per_spacing,
            "{new:?} {old:?}"
        );
        // Two edges, one each side, about the crack's length each.
        assert!(new.length > 60.0 && new.length < 90.0, "{new:?}");
    }

    #[test]
    fn a_crack_that_has_not_opened_has_no_edges_to_see() {
        let lattice = Lattice::grid(30, 30).build().unwrap();
        let alive = crack_along(&lattice, Vec2::new(11.3, 0.0), Vec2::Y);
        let x = lattice.positions();
        let hairline = edge_turns(
            &lattice,
            x,
            &alive,
            EdgeDrawing::Pieces { roughness: 0.0 },
            1.0,
            1.0,
        );
        assert_eq!((hairline.nodes, hairline.length), (0, 0.0));
        // Drawn as whole triangles it is a hole all the same.
        let hole = edge_turns(&lattice, x, &alive, EdgeDrawing::Triangles, 1.0, 1.0);
        assert!(hole.nodes > 40, "{hole:?}");
    }

    #[test]
    fn a_crack_along_the_rows_is_straight_either_way() {
        let lattice = Lattice::grid(30, 30).build().unwrap();
        let alive = crack_along(&lattice, Vec2::new(0.0, 12.1), Vec2::X);
        // Rows above the crack moved up, those below down.
        let x: Vec<Vec2> = (lattice.positions().iter())
            .map(|&p| p + Vec2::Y * if p.y < 12.1 { -0.15 } else { 0.15 })
            .collect();
        for drawing in [
            EdgeDrawing::Triangles,
            EdgeDrawing::Pieces { roughness: 0.0 },
        ] {
            let turns = edge_turns(&lattice, &x, &alive, drawing, 1.0, 1.0);
            assert!(turns.nodes > 20, "{turns:?}");
            assert!(turns.mean_degrees < 1.0, "{drawing:?}: {turns:?}");
        }
    }
}
