//! Where plates end: the crack geometry every drawing of a surface shares.
//!
//! A broken spring is crossed by its crack somewhere between its two points. Each side keeps as
//! much of the spring as the mud there still holds (its rest length, scaled by the surface's
//! shrink, see [`material_length`]); what is left is the crack's gap, so a crack is as wide as
//! its plates opened: zero where a spring just broke, wider as the plates shrink apart.
//!
//! - [`CrackCrossings`] places each broken spring's crossing along the crack it belongs to, so
//!   that plate edges run smooth instead of stepping along the lattice's three directions.
//! - [`pieces`] cuts a triangle with broken springs into the pieces its corners keep (the mud
//!   layer's vertex stage does the same on the GPU, slot by slot, in `lattice.wgsl`).
//! - [`outline`] measures how smooth the plate edges are (the turning angles along them).

pub mod crossings;
pub mod outline;
pub mod pieces;

pub use crossings::CrackCrossings;
pub use outline::{EdgeDrawing, EdgeTurns, edge_turns};
pub use pieces::{PieceVertex, TriangleCracks, cut_edges, piece_slots};

/// The length of mud a broken spring's two sides keep between them, per unit of its initial
/// length: the current rest length over the initial one (the shrink, the same for every spring
/// of a surface) times one plus the middle of the breaking-strain range. A spring breaks when
/// stretched to about that length, so a crack starts with no gap.
pub fn material_length(rest_length: f32, initial_length: f32, breaking_strain_mid: f32) -> f32 {
    let ratio = rest_length / initial_length;
    let length = ratio * (1.0 + breaking_strain_mid);
    if length.is_finite() && length > 0.0 {
        length
    } else {
        1.0
    }
}
