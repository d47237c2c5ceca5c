//! Cracks up close: the pieces the mud layer and the bake draw follow a simulated crack more
//! smoothly than whole triangles did (`crack_edges::edge_turns`).

mod common;

use bevy_mudcrack::bake::surface_material;
use bevy_mudcrack::crack_edges::{EdgeDrawing, edge_turns};
use bevy_mudcrack::prelude::*;

#[test]
fn a_dried_mud_surface_has_smoother_plate_edges_as_pieces_than_as_triangles() {
    // Measured: a mean turn of 26.1° against 36.8°, 17.6 % of turns over 45° against 50.8 %.
    let lattice = Lattice::grid(48, 48)
        .periodic()
        .jitter(0.1, 3)
        .build()
        .unwrap();
    let params = common::small_mud(3);
    let mut surface = Surface::new(lattice, params.clone()).unwrap();
    for _ in 0..300 {
        surface.step();
    }
    let springs = surface.springs();
    assert!(springs.broken > 100, "{} broken", springs.broken);
    let material = surface_material(springs, &params);
    // The mud shrank, and a spring breaks at about its length: a little under 1.
    assert!(material > 0.8 && material < 1.0, "{material}");
    let turns = |drawing| {
        edge_turns(
            surface.lattice(),
            &surface.points().positions,
            &springs.alive,
            drawing,
            material,
            1.0,
        )
    };
    let (triangles, pieces) = (
        turns(EdgeDrawing::Triangles),
        turns(EdgeDrawing::Pieces { roughness: 0.0 }),
    );
    assert!(
        triangles.nodes > 100 && pieces.nodes > 100,
        "{triangles:?} {pieces:?}"
    );
    assert!(
        pieces.mean_degrees < 0.8 * triangles.mean_degrees,
        "{pieces:?} against {triangles:?}"
    );
    assert!(
        pieces.sharp_share < 0.5 * triangles.sharp_share,
        "{pieces:?} against {triangles:?}"
    );
}
