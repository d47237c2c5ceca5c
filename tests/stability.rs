//! Stiff and extreme cases: each asserts a finite state and the documented outcome.

use bevy::math::Vec2;
use bevy_mudcrack::model::{DivergenceCause, check_state};
use bevy_mudcrack::model::{PointArrays, Scheme, SpringArrays, Substeps};
use bevy_mudcrack::{FixedPoints, Lattice, LatticeError, SimParams, Surface, ValueRange};

fn finite(surface: &Surface) {
    assert!(surface.points().positions.iter().all(|p| p.is_finite()));
    assert!(surface.points().velocities.iter().all(|v| v.is_finite()));
    assert!(surface.springs().rest_lengths.iter().all(|l| l.is_finite()));
}

fn base() -> SimParams {
    SimParams {
        alpha: 0.9,
        damping: 0.9,
        shrink_rate: 0.05,
        dt: 0.1,
        stiffness: ValueRange::new(0.5, 1.5),
        breaking_strain: ValueRange::new(0.05, 0.1),
        mass: 1.0,
        seed: 11,
        ..SimParams::default()
    }
}

const EXACT: Scheme = Scheme::Exact {
    damping_per_second: 1.0,
};
const QUASI: Scheme = Scheme::Quasistatic { tolerance: 1e-6 };

/// Every scheme, with auto substeps for the dynamic ones.
fn all_schemes(params: &SimParams) -> Vec<SimParams> {
    [Scheme::Original, EXACT, QUASI]
        .into_iter()
        .map(|scheme| SimParams {
            scheme,
            substeps: Substeps::Auto,
            ..params.clone()
        })
        .collect()
}

/// Max |ε − ε*|/ε_T between two surfaces on the same lattice.
fn strain_error(a: &Surface, b: &Surface, eps_t: f32) -> f32 {
    (0..a.springs().len())
        .map(|i| {
            (a.springs().strain(i, &a.points().positions)
                - b.springs().strain(i, &b.points().positions))
            .abs()
                / eps_t
        })
        .fold(0.0, f32::max)
}

#[test]
fn stiffness_ratio_of_a_million() {
    // k in [1e-3, 1e3]: the original step at Δt = 0.1 is far past the stiff springs' stable step
    // and is refused; auto substeps and the quasistatic scheme stay finite and agree.
    let lattice = Lattice::grid(8, 8).build().unwrap();
    let params = SimParams {
        stiffness: ValueRange::new(1e-3, 1e3),
        breaking_strain: ValueRange::constant(10.0),
        ..base()
    };
    let mut seed = Surface::new(lattice.clone(), params.clone()).unwrap();
    let err = seed.try_step().unwrap_err();
    assert!(
        matches!(err.cause, DivergenceCause::UnstableStep { .. }),
        "{err}"
    );
    finite(&seed);
    let mut runs: Vec<Surface> = all_schemes(&params)
        .into_iter()
        .map(|p| Surface::new(lattice.clone(), p).unwrap())
        .collect();
    for s in &mut runs {
        for _ in 0..20 {
            s.try_step().unwrap();
        }
        finite(s);
    }
    // All three reach the same near-equilibrium strains (drying is slow against the stiff
    // springs; the softest lag the most).
    assert!(strain_error(&runs[0], &runs[2], 1.0) < 2e-3);
    assert!(strain_error(&runs[1], &runs[2], 1.0) < 2e-3);
}

#[test]
fn ten_times_the_stable_step_is_refused_but_auto_substeps_are_stable_and_right() {
    let lattice = Lattice::grid(8, 8).build().unwrap();
    let stiff = SimParams {
        stiffness: ValueRange::constant(1e4),
        breaking_strain: ValueRange::constant(10.0),
        ..base()
    };
    let probe = Surface::new(lattice.clone(), stiff.clone()).unwrap();
    let crit = probe.stable_step().dt_crit;
    let params = SimParams {
        dt: 10.0 * crit,
        ..stiff
    };
    // Original scheme, one substep: stopped and reported, state untouched.
    let mut seed = Surface::new(lattice.clone(), params.clone()).unwrap();
    let start = seed.points().clone();
    let err = seed.try_step().unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("10.0× the stable step") && text.contains("substeps auto"),
        "{text}"
    );
    assert!(
        text.contains("k_max = 1e4") && text.contains("m = 1"),
        "{text}"
    );
    assert_eq!(seed.points(), &start);
    assert_eq!(seed.divergence(), Some(&err));
    seed.run(5);
    assert_eq!(seed.steps, 0, "a stopped surface stays stopped");
    seed.reset(None);
    assert!(seed.divergence().is_none());

    // Auto substeps: stable, and right: the strains match the quasistatic answer.
    let mut auto = Surface::new(
        lattice.clone(),
        SimParams {
            substeps: Substeps::Auto,
            ..params.clone()
        },
    )
    .unwrap();
    let mut quasi = Surface::new(
        lattice,
        SimParams {
            scheme: Scheme::Quasistatic { tolerance: 1e-7 },
            ..params.clone()
        },
    )
    .unwrap();
    for _ in 0..200 {
        let info = auto.try_step().unwrap();
        assert!(info.substeps >= 10 && info.substeps <= 14, "{info:?}");
        quasi.try_step().unwrap();
    }
    finite(&auto);
    assert!(auto.springs().max_strain(&auto.points().positions).unwrap() > 0.01);
    let e = strain_error(&auto, &quasi, 0.05);
    assert!(e < 0.01, "strain error {e} of ε_T = 0.05");
}

#[test]
fn alpha_of_one_percent() {
    // Rest lengths shrink to 1% of their start: no scheme makes a NaN. Under the dynamic
    // schemes every spring of a rim-fixed patch breaks; under the quasistatic scheme the
    // fragments cut loose from the rim relax to zero strain, so the survivors are within their
    // limits. With unbreakable springs the stable step tracks the stiffening
    // (λ_max grows towards 9k/m as the springs become isotropic).
    let lattice = Lattice::grid(6, 6).build().unwrap();
    let params = SimParams {
        alpha: 0.01,
        shrink_rate: 1.0,
        ..base()
    };
    for p in all_schemes(&params) {
        let mut s = Surface::new(lattice.clone(), p.clone()).unwrap();
        for _ in 0..100 {
            s.try_step().unwrap();
        }
        finite(&s);
        if p.scheme == QUASI {
            assert!(2 * s.springs().broken > s.springs().len());
            survivors_within_limits(&s);
        } else {
            assert_eq!(s.springs().broken, s.springs().len(), "{:?}", p.scheme);
        }
    }
    let mut s = Surface::new(
        lattice,
        SimParams {
            breaking_strain: ValueRange::constant(1e6),
            substeps: Substeps::Auto,
            ..params
        },
    )
    .unwrap();
    let before = s.stable_step().lambda_power;
    for _ in 0..200 {
        s.try_step().unwrap();
    }
    finite(&s);
    let after = s.stable_step();
    assert!(after.lambda_power > 1.2 * before, "{before} → {after:?}");
    assert!(after.lambda_max <= after.lambda_bound);
}

#[test]
fn shrink_steps_of_one_and_more() {
    let lattice = Lattice::grid(5, 5).build().unwrap();
    // s·Δt = 1: the original step lands exactly on αL0 and stays there.
    let params = SimParams {
        shrink_rate: 10.0,
        ..base()
    };
    let mut s = Surface::new(lattice.clone(), params.clone()).unwrap();
    s.try_step().unwrap();
    for (l, t) in s
        .springs()
        .rest_lengths
        .iter()
        .zip(&s.springs().target_lengths)
    {
        assert!((l - t).abs() < 1e-6);
    }
    // s·Δt = 3: the explicit shrink diverges, so the original scheme refuses it and says what to
    // do; with auto substeps (s·h ≤ 1) and with the exact scheme it is fine.
    let params = SimParams {
        shrink_rate: 30.0,
        breaking_strain: ValueRange::constant(1e3),
        ..base()
    };
    let mut s = Surface::new(lattice.clone(), params.clone()).unwrap();
    let err = s.try_step().unwrap_err();
    assert!(matches!(err.cause, DivergenceCause::UnstableShrink { .. }));
    assert!(err.to_string().contains("exact scheme"), "{err}");
    for p in all_schemes(&params) {
        let mut s = Surface::new(lattice.clone(), p.clone()).unwrap();
        for _ in 0..50 {
            let info = s.try_step().unwrap();
            if p.scheme == Scheme::Original {
                assert!(info.substeps >= 3, "{info:?}");
            }
        }
        finite(&s);
        for (l, t) in s
            .springs()
            .rest_lengths
            .iter()
            .zip(&s.springs().target_lengths)
        {
            assert!(
                (l - t).abs() < 1e-5 && *l >= *t - 1e-6,
                "{:?}: {l} vs {t}",
                p.scheme
            );
        }
    }
}

/// Every live spring is below its limit (to the solver's rounding).
fn survivors_within_limits(s: &Surface) {
    for i in 0..s.springs().len() {
        if s.springs().alive[i] {
            let e = s.springs().strain(i, &s.points().positions);
            assert!(e < s.springs().breaking_strain[i] + 1e-5, "spring {i}: {e}");
        }
    }
}

#[test]
fn zero_breaking_strain_breaks_everything_at_once() {
    // ε_T = 0: a spring breaks as soon as ε ≥ 0. At rest ε is 0 up to rounding of the initial
    // lengths, so some springs break in the first force pass; after the first shrink every
    // spring of a rim-fixed patch is in tension, so the dynamic schemes have broken them all
    // by the end of the second step. The quasistatic scheme breaks while any spring is in
    // tension; the fragments left relax to zero strain.
    let lattice = Lattice::grid(6, 6).build().unwrap();
    let params = SimParams {
        breaking_strain: ValueRange::constant(0.0),
        ..base()
    };
    for p in all_schemes(&params) {
        let mut s = Surface::new(lattice.clone(), p.clone()).unwrap();
        s.try_step().unwrap();
        let info = s.try_step().unwrap();
        if p.scheme == QUASI {
            assert!(info.converged && s.springs().broken > 0);
            survivors_within_limits(&s);
        } else {
            assert_eq!(s.springs().broken, s.springs().len(), "{:?}", p.scheme);
        }
        s.run(5);
        finite(&s);
    }
}

#[test]
fn coincident_points_are_rejected_and_meeting_points_make_no_nan() {
    let err = Lattice::from_parts(
        vec![Vec2::ZERO, Vec2::new(1.0, 0.0), Vec2::new(1.0, 0.0)],
        vec![true, false, false],
        vec![[0, 1], [1, 2]],
        vec![],
    )
    .unwrap_err();
    assert_eq!(err, LatticeError::CoincidentPoints { a: 1, b: 2 });

    let lattice = Lattice::from_parts(
        vec![Vec2::ZERO, Vec2::new(1.0, 0.0), Vec2::new(2.0, 0.0)],
        vec![true, false, false],
        vec![[0, 1], [1, 2]],
        vec![],
    )
    .unwrap();
    let params = SimParams {
        breaking_strain: ValueRange::constant(1e3),
        ..base()
    };
    for p in all_schemes(&params) {
        let mut s = Surface::new(lattice.clone(), p.clone()).unwrap();
        // Points 1 and 2 meet: the spring between them has no direction.
        s.positions_mut()[2] = s.points().positions[1];
        for _ in 0..20 {
            s.try_step().unwrap();
        }
        finite(&s);
    }
}

#[test]
fn tiny_lattices_run_under_every_scheme() {
    // Grids of one or two rows or columns (a fixed rim holds every point of those, so nothing
    // may move) and the smallest grids with free points inside a fixed rim.
    for (w, h) in [(1, 1), (1, 7), (7, 1), (2, 2), (3, 3), (4, 3)] {
        for fixed in [FixedPoints::Rim, FixedPoints::None] {
            let lattice = Lattice::grid(w, h).fixed(fixed.clone()).build().unwrap();
            // Where a free point has a spring, the shrinking springs (of random stiffness)
            // move it.
            let free_on_a_spring = lattice
                .springs()
                .iter()
                .flatten()
                .any(|&i| !lattice.fixed()[i as usize]);
            for p in all_schemes(&base()) {
                let mut s = Surface::new(lattice.clone(), p.clone()).unwrap();
                for _ in 0..50 {
                    s.try_step().unwrap();
                }
                finite(&s);
                assert_eq!(s.steps, 50);
                let case = format!("{w}×{h} {fixed:?} {:?}", p.scheme);
                let mut moved = 0.0f32;
                for (i, (x, x0)) in s
                    .points()
                    .positions
                    .iter()
                    .zip(lattice.positions())
                    .enumerate()
                {
                    if lattice.fixed()[i] {
                        assert_eq!(x, x0, "{case}: fixed point {i} moved");
                    }
                    moved = moved.max(x.distance(*x0));
                }
                if free_on_a_spring {
                    assert!(moved > 1e-4, "{case}: nothing moved ({moved})");
                } else {
                    assert_eq!(moved, 0.0, "{case}: nothing can move");
                }
            }
        }
    }
}

#[test]
fn a_lattice_too_large_for_memory_is_refused_before_allocating() {
    let err = Lattice::grid(1 << 20, 1 << 20).build().unwrap_err();
    match &err {
        LatticeError::TooLarge { bytes, .. } => assert!(*bytes > 64 << 30),
        other => panic!("{other:?}"),
    }
    let text = err.to_string();
    assert!(text.contains("bytes") && text.contains("GiB"), "{text}");
}

#[test]
fn nothing_fixed_under_the_quasistatic_scheme() {
    // A free patch: K is singular (three zero-energy modes). The solver converges, the patch
    // contracts to α of its size, and after it cracks the fragments relax too.
    let lattice = Lattice::grid(10, 9)
        .fixed(FixedPoints::None)
        .build()
        .unwrap();
    let params = SimParams {
        scheme: Scheme::Quasistatic { tolerance: 1e-7 },
        alpha: 0.8,
        shrink_rate: 0.5,
        dt: 1.0,
        breaking_strain: ValueRange::constant(1e3),
        ..base()
    };
    let mut s = Surface::new(lattice.clone(), params.clone()).unwrap();
    let start = s.points().positions.clone();
    for _ in 0..30 {
        let info = s.try_step().unwrap();
        assert!(info.converged, "{info:?}");
    }
    finite(&s);
    let n = start.len() - 1;
    let ratio =
        s.points().positions[0].distance(s.points().positions[n]) / start[0].distance(start[n]);
    assert!((ratio - 0.8).abs() < 1e-3, "{ratio}");
    // A free patch shrinks without stress, so it never cracks.
    assert_eq!(s.springs().broken, 0);
    // A rim-fixed patch whose interior is cut loose from the rim (every spring to a rim point
    // dead): the interior is a fragment with no fixed point inside a surface that has some.
    // The solver converges on it even with springs as weak as ε_T = 0, and no live spring is
    // left over its limit.
    let lattice = Lattice::grid(10, 10).build().unwrap();
    let mut s = Surface::new(
        lattice,
        SimParams {
            breaking_strain: ValueRange::new(0.0, 0.02),
            ..params
        },
    )
    .unwrap();
    for i in 0..s.springs().len() {
        let [a, b] = s.springs().ends[i];
        if s.points().fixed[a as usize] || s.points().fixed[b as usize] {
            s.kill(i).unwrap();
        }
    }
    assert_eq!(free_fragments(&s), 1);
    for _ in 0..10 {
        let info = s.try_step().unwrap();
        assert!(info.converged, "{info:?}");
    }
    finite(&s);
    survivors_within_limits(&s);
}

/// Connected groups of two or more points (through live springs) with no fixed point.
fn free_fragments(s: &Surface) -> usize {
    let n = s.points().len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..s.springs().len() {
        if s.springs().alive[i] {
            let [a, b] = s.springs().ends[i];
            let (ra, rb) = (find(&mut parent, a as usize), find(&mut parent, b as usize));
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut size = vec![0usize; n];
    let mut anchored = vec![false; n];
    for i in 0..n {
        let r = find(&mut parent, i);
        size[r] += 1;
        anchored[r] |= s.points().fixed[i];
    }
    (0..n).filter(|&r| size[r] >= 2 && !anchored[r]).count()
}

#[test]
fn check_state_catches_a_blown_up_seed_step() {
    // The plain original step has no guard: at 10× the stable step its state blows up, and
    // `check_state` reports it (positions may be non-finite by then).
    let lattice = Lattice::grid(6, 6).build().unwrap();
    let params = SimParams {
        stiffness: ValueRange::constant(1e4),
        breaking_strain: ValueRange::constant(1e30),
        dt: 0.1,
        ..base()
    };
    let mut points = PointArrays::from_lattice(&lattice, 1.0);
    let mut springs = SpringArrays::from_lattice(&lattice, &params);
    points.positions[8] += Vec2::new(1e-3, 0.0);
    check_state(&points, &springs, &params).unwrap();
    let mut broken = Vec::new();
    let mut failed = None;
    for i in 0..200 {
        bevy_mudcrack::model::step::accumulate_forces(&mut points, &mut springs, &mut broken);
        bevy_mudcrack::model::step::shrink_rest_lengths(&mut springs, &params);
        bevy_mudcrack::model::step::integrate(&mut points, &params);
        if let Err(e) = check_state(&points, &springs, &params) {
            failed = Some((i, e));
            break;
        }
    }
    let (i, e) = failed.expect("the blow-up is caught");
    assert!(i < 20, "caught at step {i}");
    assert!(e.to_string().contains("substeps auto"), "{e}");
}
