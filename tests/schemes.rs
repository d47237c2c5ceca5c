//! The time-stepping schemes: the seed scheme through `advance` is the plain step bit for bit,
//! the exact scheme converges as Δt shrinks, and the quasistatic scheme finds equilibrium and
//! breaks springs one at a time.

mod common;

use bevy_mudcrack::model::schemes::{SchemeWorkspace, advance, seed_step_checked};
use bevy_mudcrack::model::{PointArrays, SpringArrays, step};
use bevy_mudcrack::model::{Scheme, Substeps};
use bevy_mudcrack::{FixedPoints, Lattice, SimParams, Surface, ValueRange};
use glam::Vec2;

fn calm() -> SimParams {
    SimParams {
        alpha: 0.8,
        damping: 0.9,
        shrink_rate: 0.05,
        dt: 0.1,
        stiffness: ValueRange::new(0.5, 1.5),
        breaking_strain: ValueRange::constant(1e3),
        mass: 1.0,
        seed: 7,
        ..SimParams::default()
    }
}

fn arrays(lattice: &Lattice, params: &SimParams) -> (PointArrays, SpringArrays) {
    (
        PointArrays::from_lattice(lattice, params.mass),
        SpringArrays::from_lattice(lattice, params),
    )
}

fn strains(points: &PointArrays, springs: &SpringArrays) -> Vec<f32> {
    (0..springs.len())
        .map(|i| springs.strain(i, &points.positions))
        .collect()
}

#[test]
fn seed_scheme_through_advance_is_the_plain_step_bit_for_bit() {
    let lattice = Lattice::grid(12, 10).build().unwrap();
    let params = SimParams {
        seed: 5,
        ..SimParams::default()
    };
    let (mut p1, mut s1) = arrays(&lattice, &params);
    let (mut p2, mut s2) = (p1.clone(), s1.clone());
    let mut ws = SchemeWorkspace::default();
    let (mut b1, mut b2) = (Vec::new(), Vec::new());
    let mut p3 = p1.clone();
    let mut s3 = s1.clone();
    let mut b3 = Vec::new();
    let mut ws3 = SchemeWorkspace::default();
    for _ in 0..400 {
        step::accumulate_forces(&mut p1, &mut s1, &mut b1);
        step::shrink_rest_lengths(&mut s1, &params);
        step::integrate(&mut p1, &params);
        let info = advance(&mut p2, &mut s2, &params, &mut ws, &mut b2).unwrap();
        assert_eq!(info.substeps, 1);
        seed_step_checked(&mut p3, &mut s3, &params, &mut ws3, &mut b3).unwrap();
    }
    assert!(s1.broken > 0, "the run does crack");
    assert_eq!(p1, p2);
    assert_eq!(s1, s2);
    assert_eq!(b1, b2);
    assert_eq!((p1, s1, b1), (p3, s3, b3));
}

#[test]
fn seed_substeps_keep_the_damping_per_step() {
    // With n substeps of Δt/n and μ^(1/n) each, one free point on a spring relaxes like the
    // unsplit step to first order: after many steps both sit at the rest length.
    let lattice = common::one_spring();
    for n in [1, 2, 7] {
        let params = SimParams {
            substeps: Substeps::Fixed(n),
            ..calm()
        };
        let mut surface = Surface::new(lattice.clone(), params).unwrap();
        surface.points.positions[1] = Vec2::new(1.3, 0.2);
        for _ in 0..3000 {
            let info = surface.try_step().unwrap();
            assert_eq!(info.substeps, n);
        }
        let l = surface.points.positions[1].length();
        assert!(
            (l - surface.springs.rest_lengths[0]).abs() < 1e-4,
            "n = {n}: {l}"
        );
    }
}

#[test]
fn exact_shrink_follows_the_closed_form_at_any_step() {
    let lattice = Lattice::grid(4, 4).build().unwrap();
    for (dt, steps) in [(0.5f32, 8u32), (0.1, 40), (4.0, 1)] {
        let params = SimParams {
            scheme: Scheme::Exact {
                damping_per_second: 1.0,
            },
            shrink_rate: 0.5,
            dt,
            ..calm()
        };
        let mut surface = Surface::new(lattice.clone(), params).unwrap();
        for _ in 0..steps {
            surface.try_step().unwrap();
        }
        let t = dt as f64 * steps as f64;
        for i in 0..surface.springs.len() {
            let (l0, target) = (
                surface.springs.initial_lengths[i] as f64,
                surface.springs.target_lengths[i] as f64,
            );
            let expected = target + (l0 - target) * (-0.5 * t).exp();
            let l = surface.springs.rest_lengths[i] as f64;
            assert!((l - expected).abs() < 1e-5, "Δt {dt}: {l} vs {expected}");
        }
    }
}

#[test]
fn exact_scheme_converges_as_dt_shrinks() {
    // Strains at t = 8 against a run at Δt/64: the error falls at least like Δt.
    let lattice = Lattice::grid(6, 6).build().unwrap();
    let run = |dt: f32| {
        let params = SimParams {
            scheme: Scheme::Exact {
                damping_per_second: 0.5,
            },
            shrink_rate: 0.2,
            dt,
            ..calm()
        };
        let mut surface = Surface::new(lattice.clone(), params).unwrap();
        let steps = (8.0 / dt).round() as u64;
        for _ in 0..steps {
            surface.try_step().unwrap();
        }
        strains(&surface.points, &surface.springs)
    };
    let reference = run(0.4 / 64.0);
    let error = |dt| {
        run(dt)
            .iter()
            .zip(&reference)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max)
    };
    let (e1, e2, e3) = (error(0.4), error(0.2), error(0.1));
    assert!(e1 > 0.0);
    assert!(e2 < 0.7 * e1 && e3 < 0.7 * e2, "errors {e1} {e2} {e3}");
}

#[test]
fn quasistatic_chain_carries_the_exact_tension() {
    // A series chain between fixed ends: at equilibrium every spring carries the tension
    // T = (D − ΣL_i)/Σ(1/k_i).
    let n = 10;
    let mut positions = vec![Vec2::ZERO];
    let mut x = 0.0;
    for i in 0..n {
        x += 0.6 + 0.1 * (i % 4) as f32;
        positions.push(Vec2::new(x, 0.0));
    }
    let mut fixed = vec![false; n + 1];
    fixed[0] = true;
    fixed[n] = true;
    let springs = (0..n as u32).map(|i| [i, i + 1]).collect();
    let lattice = Lattice::from_parts(positions, fixed, springs, vec![]).unwrap();
    let params = SimParams {
        scheme: Scheme::Quasistatic { tolerance: 1e-8 },
        stiffness: ValueRange::new(1.0, 10.0),
        shrink_rate: 0.3,
        dt: 1.0,
        ..calm()
    };
    let mut surface = Surface::new(lattice, params).unwrap();
    let info = surface.try_step().unwrap();
    assert!(info.converged && info.residual.unwrap() <= 1e-8, "{info:?}");
    let s = &surface.springs;
    let rest: f64 = s.rest_lengths.iter().map(|&l| l as f64).sum();
    let compliance: f64 = s.stiffness.iter().map(|&k| 1.0 / k as f64).sum();
    let tension = (x as f64 - rest) / compliance;
    for i in 0..n {
        let expected = tension / (s.stiffness[i] as f64 * s.rest_lengths[i] as f64);
        let strain = s.strain(i, &surface.points.positions) as f64;
        assert!(
            (strain - expected).abs() < 1e-5 * expected.max(1e-2),
            "spring {i}: {strain} vs {expected}"
        );
    }
    assert!(surface.points.velocities.iter().all(|v| *v == Vec2::ZERO));
}

#[test]
fn quasistatic_breaks_the_most_overstrained_spring_and_relaxes_the_rest() {
    // Three springs in series, all far past their limits after one step. The seed scheme
    // breaks all three in its force pass; the quasistatic scheme breaks only the one with the
    // largest ε/ε_T, after which the chain is slack and the others survive.
    let positions = (0..4).map(|i| Vec2::new(i as f32, 0.0)).collect();
    let lattice = Lattice::from_parts(
        positions,
        vec![true, false, false, true],
        vec![[0, 1], [1, 2], [2, 3]],
        vec![],
    )
    .unwrap();
    let params = SimParams {
        scheme: Scheme::Quasistatic { tolerance: 1e-8 },
        alpha: 0.5,
        shrink_rate: 10.0,
        dt: 1.0,
        stiffness: ValueRange::constant(1.0),
        ..calm()
    };
    let mut surface = Surface::new(lattice, params).unwrap();
    surface.springs.breaking_strain = vec![0.3, 0.2, 0.25];
    surface.try_step().unwrap();
    assert_eq!(surface.last_breaks, vec![1]);
    assert_eq!(surface.springs.alive, vec![true, false, true]);
    for i in [0, 2] {
        let e = surface.springs.strain(i, &surface.points.positions);
        assert!(e.abs() < 1e-5, "spring {i} relaxed to strain {e}");
    }
}

#[test]
fn quasistatic_is_deterministic_and_cracks_a_patch() {
    let lattice = Lattice::grid(10, 10).build().unwrap();
    let params = SimParams {
        scheme: Scheme::Quasistatic { tolerance: 1e-6 },
        alpha: 0.85,
        shrink_rate: 0.05,
        dt: 2.0,
        breaking_strain: ValueRange::new(0.05, 0.1),
        ..calm()
    };
    let run = || {
        let mut s = Surface::new(lattice.clone(), params.clone()).unwrap();
        let mut breaks = Vec::new();
        for _ in 0..30 {
            let info = s.try_step().unwrap();
            assert!(info.converged, "{info:?}");
            breaks.extend_from_slice(&s.last_breaks);
        }
        (s.points, s.springs, breaks)
    };
    let (a, b) = (run(), run());
    assert!(
        a.1.broken > 0 && a.1.broken < a.1.len(),
        "{} broken",
        a.1.broken
    );
    assert_eq!(a, b);
}

#[test]
fn substeps_auto_reports_the_stable_step() {
    let lattice = Lattice::grid(8, 8).build().unwrap();
    let params = SimParams {
        stiffness: ValueRange::constant(400.0),
        dt: 0.5,
        substeps: Substeps::Auto,
        ..calm()
    };
    let mut surface = Surface::new(lattice, params).unwrap();
    let stable = surface.stable_step();
    let info = surface.try_step().unwrap();
    let crit = info.dt_crit.unwrap();
    assert_eq!(crit, stable.dt_crit);
    assert_eq!(info.substeps, stable.auto_substeps);
    assert!(0.5 / info.substeps as f32 <= crit, "{info:?}");
    assert!(info.substeps > 1);
    // Gershgorin bound 12·k/m, power iteration just under the 6k/m of the infinite lattice.
    assert!(stable.lambda_bound <= 12.0 * 400.0 + 1e-3);
    assert!(stable.lambda_power > 4.5 * 400.0 && stable.lambda_power <= 6.0 * 400.0);
}

#[test]
fn a_free_mesh_relaxes_under_the_quasistatic_scheme_too() {
    let lattice = Lattice::grid(8, 7)
        .fixed(FixedPoints::None)
        .build()
        .unwrap();
    let params = SimParams {
        scheme: Scheme::Quasistatic { tolerance: 1e-7 },
        ..calm()
    };
    let mut surface = Surface::new(lattice, params).unwrap();
    let info = surface.try_step().unwrap();
    assert!(info.converged, "{info:?}");
}

/// Counts allocations made on the current thread while `COUNTING` is set.
mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        pub static COUNTING: Cell<bool> = const { Cell::new(false) };
        pub static COUNT: Cell<usize> = const { Cell::new(0) };
    }

    pub struct Counter;

    unsafe impl GlobalAlloc for Counter {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
                let _ = COUNT.try_with(|n| n.set(n.get() + 1));
            }
            unsafe { System.alloc(layout) }
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) }
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
            if COUNTING.try_with(|c| c.get()).unwrap_or(false) {
                let _ = COUNT.try_with(|n| n.set(n.get() + 1));
            }
            unsafe { System.realloc(ptr, layout, new) }
        }
    }
}

#[global_allocator]
static ALLOCATOR: counting::Counter = counting::Counter;

#[test]
fn advance_does_not_allocate_in_steady_state() {
    let lattice = Lattice::grid(10, 10).build().unwrap();
    for (scheme, substeps) in [
        (Scheme::Seed, Substeps::Fixed(1)),
        (Scheme::Seed, Substeps::Auto),
        (
            Scheme::Exact {
                damping_per_second: 0.5,
            },
            Substeps::Fixed(3),
        ),
        (Scheme::Quasistatic { tolerance: 1e-6 }, Substeps::Fixed(1)),
    ] {
        let params = SimParams {
            scheme,
            substeps,
            alpha: 0.85,
            breaking_strain: ValueRange::new(0.05, 0.1),
            dt: 0.4,
            ..calm()
        };
        let (mut points, mut springs) = arrays(&lattice, &params);
        let mut ws = SchemeWorkspace::default();
        let mut broken = Vec::with_capacity(springs.len());
        for _ in 0..5 {
            advance(&mut points, &mut springs, &params, &mut ws, &mut broken).unwrap();
        }
        counting::COUNT.with(|n| n.set(0));
        counting::COUNTING.with(|c| c.set(true));
        for _ in 0..200 {
            advance(&mut points, &mut springs, &params, &mut ws, &mut broken).unwrap();
        }
        counting::COUNTING.with(|c| c.set(false));
        let count = counting::COUNT.with(|n| n.get());
        assert_eq!(count, 0, "{scheme:?} {substeps:?} allocated {count} times");
    }
}
