//! Fixtures shared by several test files (each one `mod common;`s this).

use bevy_mudcrack::Lattice;
use glam::Vec2;

/// The smallest lattice with a spring: a fixed point at the origin, a free point at (1, 0),
/// and one spring between them (rest length 1).
pub fn one_spring() -> Lattice {
    Lattice::from_parts(
        vec![Vec2::ZERO, Vec2::new(1.0, 0.0)],
        vec![true, false],
        vec![[0, 1]],
        vec![],
    )
    .unwrap()
}
