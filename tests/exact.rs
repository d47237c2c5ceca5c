//! The original scheme against answers known exactly: a single spring, a series chain, a uniform
//! patch with a fixed rim, and a free mesh that contracts with zero total momentum.

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::model::Kernel;
use bevy_mudcrack::{FixedPoints, Lattice, SimParams, Surface, ValueRange};

/// Parameters that relax quickly and never break a spring.
fn calm(k: ValueRange) -> SimParams {
    SimParams {
        alpha: 0.7,
        damping: 0.9,
        shrink_rate: 1.0,
        dt: 0.05,
        stiffness: k,
        breaking_strain: ValueRange::constant(1e6),
        mass: 1.0,
        seed: 3,
        ..SimParams::default()
    }
}

#[test]
fn single_spring_settles_at_its_rest_length() {
    let lattice = common::one_spring();
    // No shrink: pulled out to 1.5 and let go, the free point comes back to L0 = 1.
    let mut surface = Surface::new(
        lattice.clone(),
        SimParams {
            shrink_rate: 0.0,
            ..calm(ValueRange::constant(2.0))
        },
    )
    .unwrap();
    surface.positions_mut()[1] = Vec2::new(1.2, 0.9);
    surface.run(4000);
    let p = surface.points().positions[1];
    assert!((p.length() - 1.0).abs() < 1e-5, "settled at {p}");
    assert!(surface.points().velocities[1].length() < 1e-5);
    assert_eq!(
        surface.points().positions[0],
        Vec2::ZERO,
        "the fixed end never moves"
    );

    // With shrinking, it settles at the final rest length αL0.
    let mut surface = Surface::new(lattice, calm(ValueRange::constant(2.0))).unwrap();
    surface.run(4000);
    let l = surface.points().positions[1].length();
    assert!((l - 0.7).abs() < 1e-5, "settled at {l}");
    assert!((surface.springs().rest_lengths[0] - 0.7).abs() < 1e-6);
}

#[test]
fn series_chain_carries_the_exact_tension() {
    // n springs in a row between two fixed ends D apart, with uneven initial spacing (so uneven
    // rest lengths) and stiffness drawn from [1, 10]. At equilibrium every spring carries the
    // same tension T = (D − ΣL_i)/Σ(1/k_i), so spring i sits at strain T/(k_i·L_i).
    let n = 12;
    let spacing: Vec<f32> = (0..n).map(|i| 0.5 + 0.1 * (i % 5) as f32).collect();
    let mut x = 0.0;
    let mut positions = vec![Vec2::ZERO];
    for s in &spacing {
        x += s;
        positions.push(Vec2::new(x, 0.0));
    }
    let d = x;
    let mut fixed = vec![false; n + 1];
    fixed[0] = true;
    fixed[n] = true;
    let springs = (0..n as u32).map(|i| [i, i + 1]).collect();
    let lattice = Lattice::from_parts(positions, fixed, springs, vec![]).unwrap();
    let mut surface = Surface::new(lattice, calm(ValueRange::new(1.0, 10.0))).unwrap();
    surface.run(20_000);

    let springs = surface.springs();
    let rest_sum: f64 = springs.rest_lengths.iter().map(|&l| l as f64).sum();
    let compliance: f64 = springs.stiffness.iter().map(|&k| 1.0 / k as f64).sum();
    let tension = (d as f64 - rest_sum) / compliance;
    assert!((rest_sum - 0.7 * d as f64).abs() < 1e-5, "ΣL = {rest_sum}");
    for i in 0..n {
        let expected = tension / (springs.stiffness[i] as f64 * springs.rest_lengths[i] as f64);
        let strain = springs.strain(i, &surface.points().positions) as f64;
        assert!(
            (strain - expected).abs() < 1e-4 * expected,
            "spring {i}: strain {strain}, expected {expected}"
        );
    }
    // Stiffness really varies, so the strains differ from spring to spring.
    let k = &springs.stiffness;
    assert!(
        k.iter().cloned().fold(0.0, f32::max) > 2.0 * k.iter().cloned().fold(f32::MAX, f32::min)
    );
}

#[test]
fn uniform_patch_with_fixed_rim_shrinks_in_place_with_equal_strains() {
    for kernel in [Kernel::Plain, Kernel::Fast] {
        uniform_patch(kernel);
    }
}

fn uniform_patch(kernel: Kernel) {
    let lattice = Lattice::grid(10, 10).spacing(1.0).build().unwrap();
    let start = lattice.positions().to_vec();
    let params = SimParams {
        kernel,
        ..calm(ValueRange::constant(1.0))
    };
    let mut surface = Surface::new(lattice, params).unwrap();
    for _ in 0..20 {
        surface.run(100);
        for (p, q) in surface.points().positions.iter().zip(&start) {
            assert!(p.distance(*q) < 1e-4, "a point moved from {q} to {p}");
        }
        let strains: Vec<f32> = (0..surface.springs().len())
            .map(|i| surface.springs().strain(i, &surface.points().positions))
            .collect();
        let (lo, hi) = strains
            .iter()
            .fold((f32::MAX, f32::MIN), |(lo, hi), &s| (lo.min(s), hi.max(s)));
        assert!(
            hi - lo < 1e-4 * hi.max(1e-3),
            "strains range over [{lo}, {hi}]"
        );
    }
    // The common strain is the one of a fully shrunk spring held at its initial length.
    let expected = (1.0 - 0.7) / 0.7;
    let s = surface.springs().strain(0, &surface.points().positions);
    assert!(
        (s - expected).abs() < 1e-4,
        "strain {s}, expected {expected}"
    );
    assert_eq!(surface.springs().broken, 0);
}

#[test]
fn free_mesh_contracts_without_breaking_and_keeps_zero_momentum() {
    for kernel in [Kernel::Plain, Kernel::Fast] {
        free_mesh(kernel);
    }
}

fn free_mesh(kernel: Kernel) {
    let lattice = Lattice::grid(12, 10)
        .fixed(FixedPoints::None)
        .build()
        .unwrap();
    let start = lattice.positions().to_vec();
    // The per-step damping acts like drag on the ground, so a contracting free mesh is pulled
    // taut by its own drag (strain grows with μ's rate γ, s and the size squared). With light
    // damping and slow drying the mesh follows closely: peak strain about 0.015, far below the
    // limit of 0.3.
    let params = SimParams {
        breaking_strain: ValueRange::constant(0.3),
        shrink_rate: 0.02,
        damping: 0.99,
        kernel,
        ..calm(ValueRange::new(0.5, 1.5))
    };
    let mut surface = Surface::new(lattice, params).unwrap();
    let mut peak_speed_sum = 0.0f64;
    let mut peak_strain = 0.0f32;
    for _ in 0..60 {
        surface.run(200);
        peak_strain = peak_strain.max(
            surface
                .springs()
                .max_strain(&surface.points().positions)
                .unwrap(),
        );
        let speed_sum: f64 = surface
            .points()
            .velocities
            .iter()
            .map(|v| v.length() as f64)
            .sum();
        peak_speed_sum = peak_speed_sum.max(speed_sum);
        let momentum = surface.points().momentum().length();
        assert!(
            momentum <= 1e-5 * peak_speed_sum.max(1e-3),
            "momentum {momentum} with speeds summing to {speed_sum}"
        );
    }
    assert_eq!(surface.springs().broken, 0, "no spring may break");
    assert!(peak_strain < 0.05, "peak strain {peak_strain}");
    assert!(peak_speed_sum > 1e-3, "the mesh did move");
    // The centre stays put (to f32 rounding of the force sums, 1e-5 of the mesh size over 6000
    // steps) and the mesh shrinks to α of its size.
    let centre =
        |p: &[Vec2]| p.iter().map(|v| v.as_dvec2()).sum::<bevy::math::DVec2>() / p.len() as f64;
    let (c0, c1) = (centre(&start), centre(&surface.points().positions));
    assert!(
        c0.distance(c1) < 1e-4 * 12.0,
        "centre moved from {c0} to {c1}"
    );
    let n = start.len() - 1;
    let ratio = surface.points().positions[0].distance(surface.points().positions[n])
        / start[0].distance(start[n]);
    assert!((ratio - 0.7).abs() < 0.01, "diagonal shrank by {ratio}");
}
