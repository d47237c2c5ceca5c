//! The time-stepping schemes: the original scheme through `advance` is the spec's step bit for bit,
//! the exact scheme converges as Δt shrinks, and the quasistatic scheme finds equilibrium and
//! breaks springs one at a time.

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::model::schemes::{SchemeWorkspace, advance, original_step_checked};
use bevy_mudcrack::model::{EquilibriumSolver, Kernel, Scheme, Substeps};
use bevy_mudcrack::model::{PointArrays, SpringArrays};
use bevy_mudcrack::{FixedPoints, Lattice, SimParams, Surface, ValueRange};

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

/// Positions and velocities (`[x, y]`) and rest lengths as bits, and the live flags.
type StateBits = (Vec<[u32; 2]>, Vec<[u32; 2]>, Vec<u32>, Vec<bool>);

/// The original step written out from the model's spec, independently of the crate's passes: plain
/// `f32` arithmetic on `[x, y]` pairs, in the order the spec states each operation, over the
/// lattice's `springs()` in spring order.
struct SpecStep {
    x: Vec<[f32; 2]>,
    v: Vec<[f32; 2]>,
    f: Vec<[f32; 2]>,
    fixed: Vec<bool>,
    ends: Vec<[u32; 2]>,
    /// L.
    rest: Vec<f32>,
    /// L0.
    initial: Vec<f32>,
    k: Vec<f32>,
    eps_t: Vec<f32>,
    alive: Vec<bool>,
    /// Springs that died, in the order they died.
    broken: Vec<u32>,
}

impl SpecStep {
    /// The lattice at rest. Every rest length starts at the grid's spacing; k and ε_T are the
    /// values the surface drew from the seed (inputs of the step, not part of it).
    fn new(lattice: &Lattice, spacing: f32, drawn: &SpringArrays) -> Self {
        let n = lattice.point_count();
        let m = lattice.spring_count();
        Self {
            x: lattice.positions().iter().map(|p| [p.x, p.y]).collect(),
            v: vec![[0.0; 2]; n],
            f: vec![[0.0; 2]; n],
            fixed: lattice.fixed().to_vec(),
            ends: lattice.springs().to_vec(),
            rest: vec![spacing; m],
            initial: vec![spacing; m],
            k: drawn.stiffness.clone(),
            eps_t: drawn.breaking_strain.clone(),
            alive: vec![true; m],
            broken: Vec::new(),
        }
    }

    fn step(&mut self, p: &SimParams) {
        // Forces and breaking, spring by spring.
        for i in 0..self.ends.len() {
            if !self.alive[i] {
                continue;
            }
            let [a, b] = self.ends[i].map(|e| e as usize);
            let dx = self.x[b][0] - self.x[a][0];
            let dy = self.x[b][1] - self.x[a][1];
            let l = (dx * dx + dy * dy).sqrt();
            let rest = self.rest[i];
            let eps = (l - rest) / rest;
            if eps >= self.eps_t[i] {
                self.alive[i] = false;
                self.broken.push(i as u32);
                continue;
            }
            assert!(l > 0.0, "spring {i} has no direction");
            let magnitude = self.k[i] * (l - rest);
            let fx = dx / l * magnitude;
            let fy = dy / l * magnitude;
            self.f[a][0] += fx;
            self.f[a][1] += fy;
            self.f[b][0] -= fx;
            self.f[b][1] -= fy;
        }
        // Shrink: L ← L + Δt·s·(αL0 − L).
        for i in 0..self.rest.len() {
            self.rest[i] += p.dt * p.shrink_rate * (p.alpha * self.initial[i] - self.rest[i]);
        }
        // Integrate the free points: v ← μ(v + Δt·F/m), x ← x + Δt·v; then F ← 0.
        for j in 0..self.x.len() {
            if !self.fixed[j] {
                for c in 0..2 {
                    let v = p.damping * (self.v[j][c] + p.dt * self.f[j][c] / p.mass);
                    self.v[j][c] = v;
                    self.x[j][c] += p.dt * v;
                }
            }
            self.f[j] = [0.0; 2];
        }
    }

    /// Positions, velocities and rest lengths as bits, and the live flags.
    fn bits(&self) -> StateBits {
        let pairs = |a: &[[f32; 2]]| a.iter().map(|p| p.map(f32::to_bits)).collect();
        (
            pairs(&self.x),
            pairs(&self.v),
            self.rest.iter().map(|l| l.to_bits()).collect(),
            self.alive.clone(),
        )
    }
}

/// The same as [`SpecStep::bits`], of the crate's arrays.
fn state_bits(points: &PointArrays, springs: &SpringArrays) -> StateBits {
    let pairs = |a: &[Vec2]| a.iter().map(|p| p.to_array().map(f32::to_bits)).collect();
    (
        pairs(&points.positions),
        pairs(&points.velocities),
        springs.rest_lengths.iter().map(|l| l.to_bits()).collect(),
        springs.alive.clone(),
    )
}

#[test]
fn seed_scheme_through_advance_is_the_spec_step_bit_for_bit() {
    // The original scheme with one substep, through `advance`, `original_step_checked` and
    // `Surface::step` with the plain kernel, against the spec's step written out above, bit for
    // bit after every step of a run that cracks. A mass other than 1 and a spacing other than
    // 1 make the order of Δt·F/m and the initial lengths matter.
    let spacing = 0.75;
    let lattice = Lattice::grid(12, 10).spacing(spacing).build().unwrap();
    let params = SimParams {
        seed: 5,
        mass: 1.25,
        kernel: Kernel::Plain,
        ..SimParams::default()
    };
    let (mut p1, mut s1) = arrays(&lattice, &params);
    let mut spec = SpecStep::new(&lattice, spacing, &s1);
    let (mut p2, mut s2) = (p1.clone(), s1.clone());
    let (mut ws1, mut ws2) = (SchemeWorkspace::default(), SchemeWorkspace::default());
    let (mut b1, mut b2) = (Vec::new(), Vec::new());
    let mut surface = Surface::new(lattice.clone(), params.clone()).unwrap();
    let mut b3 = Vec::new();
    for n in 1..=400 {
        spec.step(&params);
        let info = advance(&mut p1, &mut s1, &params, &mut ws1, &mut b1).unwrap();
        assert_eq!(info.substeps, 1);
        original_step_checked(&mut p2, &mut s2, &params, &mut ws2, &mut b2).unwrap();
        surface.step();
        b3.extend_from_slice(surface.last_breaks());
        let expected = spec.bits();
        assert!(
            state_bits(&p1, &s1) == expected,
            "advance differs from the spec's step at step {n}"
        );
        assert!(
            state_bits(&p2, &s2) == expected,
            "original_step_checked differs from the spec's step at step {n}"
        );
        assert!(
            state_bits(surface.points(), surface.springs()) == expected,
            "Surface::step (plain kernel) differs from the spec's step at step {n}"
        );
        assert!(p1.forces.iter().all(|f| *f == Vec2::ZERO));
    }
    assert!(
        spec.broken.len() > 10,
        "the run cracks ({} broken)",
        spec.broken.len()
    );
    for (name, broken, count) in [
        ("advance", &b1, s1.broken),
        ("original_step_checked", &b2, s2.broken),
        ("Surface::step", &b3, surface.springs().broken),
    ] {
        assert_eq!(broken, &spec.broken, "{name}: springs broken, in order");
        assert_eq!(count, spec.broken.len(), "{name}: count of broken springs");
    }
}

#[test]
fn seed_substeps_keep_the_damping_per_step() {
    // With n substeps of Δt/n and μ^(1/n) each, one free point on a spring relaxes like the
    // unsplit step to first order: after many steps both sit at the rest length. And the
    // damping of one full step is μ.
    let lattice = common::one_spring();
    let params_n = |n| SimParams {
        substeps: Substeps::Fixed(n),
        ..calm()
    };
    for n in [1, 2, 7] {
        let mut surface = Surface::new(lattice.clone(), params_n(n)).unwrap();
        surface.positions_mut()[1] = Vec2::new(1.3, 0.2);
        for _ in 0..3000 {
            let info = surface.try_step().unwrap();
            assert_eq!(info.substeps, n);
        }
        let l = surface.points().positions[1].length();
        assert!(
            (l - surface.springs().rest_lengths[0]).abs() < 1e-4,
            "n = {n}: {l}"
        );

        // The damping over one full step is μ, whatever n: a moving point with no live spring
        // (so no force) keeps μ of its speed after one step.
        let mut coasting = Surface::new(lattice.clone(), params_n(n)).unwrap();
        coasting.kill(0).unwrap();
        let v0 = Vec2::new(0.1, -0.05);
        coasting.velocities_mut()[1] = v0;
        coasting.try_step().unwrap();
        let v = coasting.points().velocities[1];
        let expected = calm().damping * v0;
        assert!(
            v.distance(expected) <= 1e-6 * v0.length(),
            "n = {n}: {v} after one step, expected μ·v0 = {expected}"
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
        for i in 0..surface.springs().len() {
            let (l0, target) = (
                surface.springs().initial_lengths[i] as f64,
                surface.springs().target_lengths[i] as f64,
            );
            let expected = target + (l0 - target) * (-0.5 * t).exp();
            let l = surface.springs().rest_lengths[i] as f64;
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
        strains(surface.points(), surface.springs())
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
    let s = surface.springs();
    let rest: f64 = s.rest_lengths.iter().map(|&l| l as f64).sum();
    let compliance: f64 = s.stiffness.iter().map(|&k| 1.0 / k as f64).sum();
    let tension = (x as f64 - rest) / compliance;
    for i in 0..n {
        let expected = tension / (s.stiffness[i] as f64 * s.rest_lengths[i] as f64);
        let strain = s.strain(i, &surface.points().positions) as f64;
        assert!(
            (strain - expected).abs() < 1e-5 * expected.max(1e-2),
            "spring {i}: {strain} vs {expected}"
        );
    }
    assert!(surface.points().velocities.iter().all(|v| *v == Vec2::ZERO));
}

#[test]
fn quasistatic_breaks_the_most_overstrained_spring_and_relaxes_the_rest() {
    // Three springs in series, all far past their limits after one step. The original scheme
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
    surface
        .breaking_strain_mut()
        .copy_from_slice(&[0.3, 0.2, 0.25]);
    surface.try_step().unwrap();
    assert_eq!(surface.last_breaks(), vec![1]);
    assert_eq!(surface.springs().alive, vec![true, false, true]);
    for i in [0, 2] {
        let e = surface.springs().strain(i, &surface.points().positions);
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
            breaks.extend_from_slice(s.last_breaks());
        }
        (s.points().clone(), s.springs().clone(), breaks)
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
    let quasistatic = Scheme::Quasistatic { tolerance: 1e-6 };
    let local = EquilibriumSolver::Local { radius: 2 };
    for (scheme, substeps, solver) in [
        (
            Scheme::Original,
            Substeps::Fixed(1),
            EquilibriumSolver::Global,
        ),
        (Scheme::Original, Substeps::Auto, EquilibriumSolver::Global),
        (
            Scheme::Exact {
                damping_per_second: 0.5,
            },
            Substeps::Fixed(3),
            EquilibriumSolver::Global,
        ),
        (quasistatic, Substeps::Fixed(1), EquilibriumSolver::Global),
        (quasistatic, Substeps::Fixed(1), local),
    ] {
        let params = SimParams {
            scheme,
            substeps,
            solver,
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
        assert_eq!(
            count, 0,
            "{scheme:?} {substeps:?} {solver:?} allocated {count} times"
        );
    }
}
