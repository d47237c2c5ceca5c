//! The pieces of mud a triangle with broken springs keeps at its corners.
//!
//! A triangle's springs are named by the corner opposite them. With none broken it is drawn
//! whole. Every broken spring is cut at its crossing ([`super::CrackCrossings`]) less the gap
//! its ends opened, and each corner keeps the part of the triangle on its side:
//!
//! - **one broken** (the crack's tip, or a lone broken spring inside a plate): two pieces from
//!   the opposite corner to either side of the gap, a wedge that closes to nothing where the
//!   gap does (a hairline);
//! - **two broken**: the crack runs through; the two corners still joined keep a quad (two
//!   pieces), the cut-off corner a triangle;
//! - **three broken** (where cracks meet, or debris): a triangle at each corner.
//!
//! At most three pieces of three vertices: the nine vertices the mud mesh has per triangle. The
//! mud layer's vertex stage (`lattice.wgsl`, `place_mud`) uses the same slots.

use bevy::math::Vec2;

use super::CrackCrossings;
use crate::model::Lattice;

/// A vertex of a piece: corner `i` of the triangle, or the edge point on the spring from corner
/// `from` to corner `to` at `from`'s side of the gap.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PieceVertex {
    /// Corner `0..3` of the triangle.
    Corner(u8),
    /// The end of corner `from`'s side on the broken spring joining it to corner `to`.
    Edge {
        /// The corner whose side it is.
        from: u8,
        /// The corner at the spring's other end.
        to: u8,
    },
}

/// The pieces a triangle is drawn as, given which springs are broken (`broken[i]`: the spring
/// opposite corner `i`): up to three triangles of [`PieceVertex`]es, and how many there are.
pub fn piece_slots(broken: [bool; 3]) -> ([[PieceVertex; 3]; 3], usize) {
    use PieceVertex::{Corner, Edge};
    let c = |i: usize| Corner(i as u8);
    let e = |from: usize, to: usize| Edge {
        from: from as u8,
        to: to as u8,
    };
    let none = [c(0); 3];
    let count = broken.iter().filter(|&&b| b).count();
    match count {
        0 => ([[c(0), c(1), c(2)], none, none], 1),
        1 => {
            // The spring opposite k broke; its ends are i and j.
            let k = broken.iter().position(|&b| b).unwrap_or(0);
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            ([[c(k), c(i), e(i, j)], [c(k), e(j, i), c(j)], none], 2)
        }
        2 => {
            // The spring opposite k lives: i and j stay joined, k is cut off.
            let k = broken.iter().position(|&b| !b).unwrap_or(0);
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            (
                [
                    [c(i), c(j), e(j, k)],
                    [c(i), e(j, k), e(i, k)],
                    [c(k), e(k, i), e(k, j)],
                ],
                3,
            )
        }
        _ => (
            [
                [c(0), e(0, 1), e(0, 2)],
                [c(1), e(1, 2), e(1, 0)],
                [c(2), e(2, 0), e(2, 1)],
            ],
            3,
        ),
    }
}

/// The cut edges of a triangle's pieces (where they face a crack), given which springs are
/// broken as for [`piece_slots`]: up to three segments, and how many there are.
pub fn cut_edges(broken: [bool; 3]) -> ([(PieceVertex, PieceVertex); 3], usize) {
    let e = |from: usize, to: usize| PieceVertex::Edge {
        from: from as u8,
        to: to as u8,
    };
    let c = |i: usize| PieceVertex::Corner(i as u8);
    let none = (c(0), c(0));
    match broken.iter().filter(|&&b| b).count() {
        0 => ([none; 3], 0),
        1 => {
            let k = broken.iter().position(|&b| b).unwrap_or(0);
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            ([(e(i, j), c(k)), (c(k), e(j, i)), none], 2)
        }
        2 => {
            let k = broken.iter().position(|&b| !b).unwrap_or(0);
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            ([(e(j, k), e(i, k)), (e(k, i), e(k, j)), none], 2)
        }
        _ => (
            [(e(0, 1), e(0, 2)), (e(1, 2), e(1, 0)), (e(2, 0), e(2, 1))],
            3,
        ),
    }
}

/// One triangle's corners and what its broken springs need to place the edge points.
#[derive(Debug, Clone, Copy)]
pub struct TriangleCracks {
    /// Current corner positions (on a periodic lattice, one copy of the triangle).
    pub corners: [Vec2; 3],
    /// Initial corner positions (the same copy).
    pub initial: [Vec2; 3],
    /// The crossing of the spring from corner `i` to corner `j`, as a fraction of the way from
    /// `i`: `crossing[i][j]` (and `1 − crossing[i][j]` from `j`).
    pub crossing: [[f32; 3]; 3],
    /// The mud's length per unit of initial length ([`super::material_length`]).
    pub material: f32,
}

impl TriangleCracks {
    /// Where `v` lies now, and the width of the gap at it (0 at corners).
    ///
    /// An edge point is its corner's share of the mud the spring still holds, laid along the
    /// spring as it lay at first, scaled by the mud's length: a plate that shrank keeps the
    /// straight edge its crossings had, whichever way the gap opened. The mud never holds more
    /// than the spring's length, so the two sides never overlap.
    pub fn place(&self, v: PieceVertex) -> (Vec2, f32) {
        match v {
            PieceVertex::Corner(i) => (self.corners[i as usize], 0.0),
            PieceVertex::Edge { from, to } => {
                let (i, j) = (from as usize, to as usize);
                let length = (self.corners[j] - self.corners[i]).length();
                let initial = self.initial[j] - self.initial[i];
                let material = self
                    .material
                    .min(length / initial.length().max(f32::MIN_POSITIVE));
                let at = self.corners[i] + initial * (self.crossing[i][j] * material);
                (at, length - material * initial.length())
            }
        }
    }

    /// Where `v` lay at first (the UVs and the look's noise follow the mud).
    pub fn place_initial(&self, v: PieceVertex) -> Vec2 {
        match v {
            PieceVertex::Corner(i) => self.initial[i as usize],
            PieceVertex::Edge { from, to } => {
                let (i, j) = (from as usize, to as usize);
                self.initial[i].lerp(self.initial[j], self.crossing[i][j])
            }
        }
    }
}

/// The springs opposite each corner of triangle `t` (the one not touching it).
pub(crate) fn opposite_springs(lattice: &Lattice, t: usize) -> [u32; 3] {
    let ends = lattice.springs();
    let springs = lattice.triangle_springs()[t];
    lattice.triangles()[t].map(|corner| {
        (springs.iter().copied())
            .find(|&s| !ends[s as usize].contains(&corner))
            .unwrap_or(springs[0])
    })
}

/// Triangle `t`'s corners (one periodic copy, around its first corner), crossings and mud
/// length, for [`TriangleCracks::place`]; `opposite` is its [`opposite_springs`].
pub(crate) fn triangle_cracks(
    lattice: &Lattice,
    crossings: &CrackCrossings,
    positions: &[Vec2],
    x0: &[Vec2],
    t: usize,
    opposite: [u32; 3],
    material: f32,
) -> TriangleCracks {
    let ids = lattice.triangles()[t];
    let copy = |p: &[Vec2]| {
        let first = p[ids[0] as usize];
        ids.map(|i| first + lattice.separation(first, p[i as usize]))
    };
    let mut crossing = [[0.5f32; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            if i != j {
                let s = opposite[3 - i - j] as usize;
                crossing[i][j] = crossings.fraction_from(lattice, s, ids[i]);
            }
        }
    }
    TriangleCracks {
        corners: copy(positions),
        initial: copy(x0),
        crossing,
        material,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn triangle(corners: [Vec2; 3], material: f32) -> TriangleCracks {
        TriangleCracks {
            corners,
            initial: [Vec2::ZERO, Vec2::X, Vec2::new(0.5, 0.866_025_4)],
            crossing: [[0.5; 3]; 3],
            material,
        }
    }

    #[test]
    fn an_unbroken_triangle_is_one_piece_and_broken_ones_at_most_three() {
        assert_eq!(piece_slots([false; 3]).1, 1);
        for broken in [[true, false, false], [false, true, true], [true; 3]] {
            let (slots, n) = piece_slots(broken);
            assert!((2..=3).contains(&n));
            // Every corner is in some piece, and edge points only on broken springs.
            for i in 0..3u8 {
                assert!(
                    slots[..n]
                        .iter()
                        .flatten()
                        .any(|&v| v == PieceVertex::Corner(i))
                );
            }
            for v in slots[..n].iter().flatten() {
                if let PieceVertex::Edge { from, to } = *v {
                    let opposite = 3 - from as usize - to as usize;
                    assert!(broken[opposite], "{broken:?} {v:?}");
                }
            }
        }
    }

    #[test]
    fn the_pieces_cover_the_triangle_less_the_gap() {
        let area = |[a, b, c]: [Vec2; 3]| 0.5 * (b - a).perp_dot(c - a).abs();
        // Corner 2 pulled away from the others: its two springs broken, each stretched by
        // 0.2 past the mud's length 1.
        let x0 = [Vec2::ZERO, Vec2::X, Vec2::new(0.5, 0.866_025_4)];
        let mut corners = x0;
        let up = Vec2::new(0.0, 0.2 / 0.866_025_4 * 1.0);
        corners[2] += up;
        let t = triangle(corners, 1.0);
        let (slots, n) = piece_slots([true, true, false]);
        let pieces: Vec<[Vec2; 3]> = slots[..n].iter().map(|p| p.map(|v| t.place(v).0)).collect();
        let covered: f32 = pieces.iter().map(|&p| area(p)).sum();
        // A triangle only grown, its mud as long as its springs: the pieces tile it.
        let whole = triangle(x0.map(|p| 1.2 * p), 10.0);
        let tiled: f32 = slots[..n]
            .iter()
            .map(|p| area(p.map(|v| whole.place(v).0)))
            .sum();
        assert!((tiled - area(whole.corners)).abs() < 1e-5, "{tiled}");
        assert!(
            covered < area(corners) - 0.01,
            "the gap is left open: {covered} of {}",
            area(corners)
        );
        // The gap on each broken spring is its length less the mud's.
        let (_, gap) = t.place(PieceVertex::Edge { from: 2, to: 0 });
        let length = (corners[2] - corners[0]).length();
        assert!((gap - (length - 1.0)).abs() < 1e-5);
        assert_eq!(whole.place(PieceVertex::Edge { from: 2, to: 0 }).1, 0.0);
    }
}
