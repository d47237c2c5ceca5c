//! The benchmark's array-of-structs baseline runs the same model as the crate: the same state
//! bit for bit after many steps with breaking.

#[path = "../benches/aos_baseline.rs"]
#[allow(dead_code, missing_docs)]
mod aos_baseline;

use aos_baseline::AosSurface;
use bevy_mudcrack::model::Kernel;
use bevy_mudcrack::{Lattice, SimParams, Surface};

#[test]
fn baseline_matches_the_crate_bit_for_bit() {
    let params = SimParams {
        dt: 0.05,
        alpha: 0.7,
        damping: 0.99,
        shrink_rate: 0.1,
        kernel: Kernel::Plain,
        ..SimParams::default()
    };
    let mut surface = Surface::new(Lattice::grid(40, 30).build().unwrap(), params).unwrap();
    let mut baseline = AosSurface::from_surface(&surface);
    for _ in 0..400 {
        surface.step();
        baseline.step();
    }
    assert!(surface.springs().broken > 100);
    assert_eq!(baseline.broken(), surface.springs().broken);
    for (p, q) in baseline.points.iter().zip(&surface.points().positions) {
        assert_eq!(
            p.position.to_array().map(f32::to_bits),
            q.to_array().map(f32::to_bits)
        );
    }
}
