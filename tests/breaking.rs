//! Breaking: a spring past its limit dies in that step and applies no force then or later.

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::{SimParams, Surface, ValueRange};

/// One fixed point at the origin and one free point, one spring of rest length 1 with
/// ε_T = 0.1 and k = 1, no shrinking.
fn pair(free_at: Vec2) -> Surface {
    let lattice = common::one_spring();
    let params = SimParams {
        shrink_rate: 0.0,
        stiffness: ValueRange::constant(1.0),
        breaking_strain: ValueRange::constant(0.1),
        damping: 1.0,
        dt: 0.1,
        ..SimParams::default()
    };
    let mut surface = Surface::new(lattice, params).unwrap();
    surface.positions_mut()[1] = free_at;
    surface
}

#[test]
fn spring_past_its_limit_dies_in_that_step_and_never_pulls() {
    let at = Vec2::new(1.25, 0.0);
    let mut surface = pair(at);
    surface.step();
    assert!(!surface.springs().alive[0]);
    assert_eq!(surface.springs().broken, 1);
    assert_eq!(surface.last_breaks(), vec![0]);
    // No force in the step it broke: the free point did not move or gain speed.
    assert_eq!(surface.points().positions[1], at);
    assert_eq!(surface.points().velocities[1], Vec2::ZERO);
    // Nor later, even when it comes back within the limit.
    surface.positions_mut()[1] = Vec2::new(1.05, 0.0);
    surface.run(50);
    assert_eq!(surface.points().positions[1], Vec2::new(1.05, 0.0));
    assert_eq!(surface.points().velocities[1], Vec2::ZERO);
    assert!(
        surface.last_breaks().is_empty(),
        "a dead spring breaks only once"
    );
    assert_eq!(surface.springs().broken, 1);
}

#[test]
fn strain_exactly_at_the_limit_breaks() {
    // ε = (1.5 − 1)/1 = 0.5 ≥ ε_T = 0.5: exact in binary floating point.
    let mut surface = pair(Vec2::new(1.5, 0.0));
    surface.breaking_strain_mut()[0] = 0.5;
    surface.step();
    assert!(!surface.springs().alive[0]);
}

#[test]
fn strain_below_the_limit_pulls_back() {
    let mut surface = pair(Vec2::new(1.05, 0.0));
    surface.step();
    assert!(surface.springs().alive[0]);
    // F = −k(ℓ − L) = −0.05 on the free point: v = μ·Δt·F/m, x += Δt·v.
    let v = surface.points().velocities[1];
    assert!((v.x - (-0.005)).abs() < 1e-7 && v.y == 0.0, "{v}");
    assert!((surface.points().positions[1].x - (1.05 - 0.0005)).abs() < 1e-6);
}

#[test]
fn compressed_springs_push_and_never_break() {
    let mut surface = pair(Vec2::new(0.5, 0.0));
    surface.run(3);
    assert!(surface.springs().alive[0]);
    assert!(
        surface.points().velocities[1].x > 0.0,
        "a compressed spring pushes out"
    );
}

#[test]
fn points_that_meet_give_no_nan() {
    let mut surface = pair(Vec2::ZERO);
    surface.run(10);
    assert!(surface.points().positions[1].is_finite());
    assert!(surface.points().velocities[1].is_finite());
}
