//! Valid snapshots of every lattice variant the format stores (grid, custom mesh, jittered
//! grid, periodic grid, masked periodic grid, shape cut from a grid), with breaks, each scheme's
//! carried state and a substrate's tethers: the fuzz targets' seeds and the property tests'
//! starting points. Deterministic, so the seed corpus is reproducible.

#![allow(dead_code)]

use bevy::math::Vec2;
use bevy_mudcrack::model::{Kernel, Scheme, Substeps, Substrate};
use bevy_mudcrack::{FixedPoints, Lattice, SimParams, Surface};

/// Parameters that crack a small lattice within a few dozen steps.
fn quick(kernel: Kernel) -> SimParams {
    SimParams {
        dt: 0.05,
        alpha: 0.7,
        damping: 0.99,
        shrink_rate: 0.1,
        kernel,
        ..SimParams::default()
    }
}

/// A hexagon around a centre, the rim fixed, with its six triangles.
fn hexagon() -> Lattice {
    let mut positions = vec![Vec2::new(0.05, -0.02)];
    positions.extend((0..6).map(|i| Vec2::from_angle(i as f32 * std::f32::consts::FRAC_PI_3)));
    let mut fixed = vec![true; 7];
    fixed[0] = false;
    let (mut springs, mut triangles) = (Vec::new(), Vec::new());
    for i in 1..=6u32 {
        let next = i % 6 + 1;
        springs.push([0, i]);
        springs.push([i, next]);
        triangles.push([0, i, next]);
    }
    Lattice::from_parts(positions, fixed, springs, triangles).expect("a valid hexagon")
}

/// One lattice of each variant the format stores, by name.
pub fn lattices() -> Vec<(&'static str, Lattice)> {
    let disc = |p: Vec2| p.distance(Vec2::new(4.5, 3.5)) <= 3.2;
    let build = |b: bevy_mudcrack::model::LatticeBuilder| b.build().expect("a valid grid");
    vec![
        ("grid", build(Lattice::grid(7, 6))),
        (
            "grid-mask",
            build(Lattice::grid(5, 4).spacing(0.5).fixed(FixedPoints::None)),
        ),
        ("mesh", hexagon()),
        ("jittered-grid", build(Lattice::grid(6, 5).jitter(0.2, 7))),
        (
            "periodic-grid",
            build(Lattice::grid(6, 6).periodic().fixed(FixedPoints::None)),
        ),
        (
            "periodic-mesh",
            Lattice::grid(8, 8)
                .periodic()
                .build_masked(disc)
                .expect("a disc on a torus"),
        ),
        (
            "cut-grid",
            Lattice::grid(9, 8)
                .build_masked(disc)
                .expect("a disc cut from a grid"),
        ),
        (
            "cut-grid-jittered",
            Lattice::grid(9, 8)
                .jitter(0.1, 3)
                .fixed(FixedPoints::None)
                .build_masked(disc)
                .expect("a jittered free disc"),
        ),
    ]
}

/// The parameters each seed runs with, by name: both kernels, the exact and quasistatic
/// schemes (their carried state), and a substrate (format version 2's tethers).
pub fn params() -> Vec<(&'static str, SimParams)> {
    vec![
        ("fast", quick(Kernel::Fast)),
        ("plain", quick(Kernel::Plain)),
        (
            "exact",
            SimParams {
                scheme: Scheme::Exact {
                    damping_per_second: 0.5,
                },
                substeps: Substeps::Auto,
                ..quick(Kernel::Plain)
            },
        ),
        (
            "quasistatic",
            SimParams {
                scheme: Scheme::Quasistatic { tolerance: 1e-5 },
                dt: 1.0,
                alpha: 0.8,
                shrink_rate: 0.01,
                relaxation_budget: 2,
                ..SimParams::default()
            },
        ),
        (
            "substrate",
            SimParams {
                substrate: Substrate {
                    stiffness: 0.2,
                    slip_force: 0.05,
                    detach_distance: 0.5,
                },
                ..quick(Kernel::Fast)
            },
        ),
    ]
}

/// The bytes of a valid snapshot of every lattice variant, each after some steps (so some
/// springs are broken and the schemes carry state), and a few with other parameters: the
/// name is `lattice-params-steps`.
pub fn snapshots() -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let params = params();
    for (i, (lattice_name, lattice)) in lattices().into_iter().enumerate() {
        // Every lattice at rest and stepped with the fast parameters; the others round-robin.
        let others = &params[1 + i % (params.len() - 1)];
        for (params_name, p) in [&params[0], others] {
            for steps in [0u64, 40] {
                if steps == 0 && params_name != &"fast" {
                    continue;
                }
                let mut surface = Surface::new(lattice.clone(), p.clone()).expect("valid seeds");
                for _ in 0..steps {
                    let _ = surface.try_step();
                }
                let name = format!("{lattice_name}-{params_name}-{steps}");
                out.push((name, surface.snapshot().to_bytes()));
            }
        }
    }
    out
}
