//! The quasistatic scheme's local solver (`EquilibriumSolver::Local`): a window as large as the
//! surface breaks what the global solver breaks; smaller windows give the patterns of a tight
//! global reference within the spread between seeds; its predictor reaches the global solver's equilibrium with a
//! fraction of the work; results do not depend on how the relaxations are split over calls (by
//! a count or a deadline);
//! a bad radius is refused by name.

use bevy::math::Vec2;
use bevy::platform::time::Instant;
use bevy_mudcrack::model::analysis::CrackStats;
use bevy_mudcrack::model::{EquilibriumSolver, Scheme, Substrate};
use bevy_mudcrack::{Lattice, SimParams, Surface, ValueRange};

mod common;

/// The mud preset with stronger adhesion (k/k_s = 100), so that a small torus holds several
/// cells.
fn mud(seed: u64, solver: EquilibriumSolver) -> SimParams {
    SimParams {
        seed,
        solver,
        substrate: Substrate {
            stiffness: 0.01,
            ..Substrate::NONE
        },
        ..SimParams::MUD
    }
}

fn torus(size: usize, seed: u64) -> Lattice {
    Lattice::grid(size, size)
        .periodic()
        .jitter(0.1, seed)
        .build()
        .unwrap()
}

fn dried(size: usize, params: SimParams, steps: u64) -> Surface {
    let mut surface = Surface::new(torus(size, params.seed), params).unwrap();
    surface.run(steps);
    assert!(surface.divergence().is_none(), "{:?}", surface.divergence());
    surface
}

/// `n` complete steps (a step whose avalanche ran out of relaxations goes on at the next call).
fn run_complete(surface: &mut Surface, n: u64) {
    let mut done = 0;
    while done < n {
        done += u64::from(surface.try_step().unwrap().complete);
    }
}

fn broken_springs(surface: &Surface) -> Vec<usize> {
    let alive = &surface.springs().alive;
    (0..alive.len()).filter(|&i| !alive[i]).collect()
}

#[test]
fn a_window_covering_the_surface_breaks_what_the_global_solver_breaks() {
    for seed in [1, 2] {
        let tight = |solver| SimParams {
            scheme: Scheme::Quasistatic { tolerance: 1e-7 },
            ..mud(seed, solver)
        };
        let global = dried(24, tight(EquilibriumSolver::Global), 150);
        let local = dried(24, tight(EquilibriumSolver::Local { radius: 100 }), 150);
        let broken = broken_springs(&global);
        assert!(broken.len() > 20, "seed {seed}: {} broken", broken.len());
        assert_eq!(broken_springs(&local), broken, "seed {seed}");
    }
}

#[test]
fn the_result_does_not_depend_on_the_relaxation_budget() {
    let params = |budget| SimParams {
        relaxation_budget: budget,
        ..mud(3, EquilibriumSolver::Local { radius: 6 })
    };
    let run = |budget| {
        let params = params(budget);
        let mut surface = Surface::new(torus(24, params.seed), params).unwrap();
        run_complete(&mut surface, 120);
        surface
    };
    let (all_at_once, one_by_one) = (run(10_000), run(1));
    assert!(all_at_once.springs().broken > 20);
    assert_eq!(all_at_once.springs().alive, one_by_one.springs().alive);
    assert_eq!(
        common::position_bits(all_at_once.points()),
        common::position_bits(one_by_one.points())
    );
}

/// A deadline already passed stops every call after one conjugate-gradient iteration, inside
/// relaxations: the step goes on over calls and ends in the state of one run whole, bit for
/// bit. With the local solver in compact windows (radius 6), in windows relaxed in place (one
/// larger than half the surface) and with the global solver on a surface large enough for
/// multigrid (1,156 points).
#[test]
fn a_deadline_splits_relaxations_without_changing_the_result() {
    for (solver, size) in [
        (EquilibriumSolver::Local { radius: 6 }, 24),
        (EquilibriumSolver::Local { radius: 40 }, 24),
        (EquilibriumSolver::Global, 34),
    ] {
        let params = SimParams {
            relaxation_budget: u32::MAX,
            ..mud(3, solver)
        };
        let run = |deadline: Option<Instant>| {
            let mut surface = Surface::new(torus(size, params.seed), params.clone()).unwrap();
            surface.set_deadline(deadline);
            let (mut calls, mut relaxations) = (0u32, 0u32);
            while surface.steps < 100 {
                relaxations += surface.try_step().unwrap().relaxations;
                calls += 1;
            }
            (surface, calls, relaxations)
        };
        let (whole, whole_calls, relaxations) = run(None);
        let (split, calls, split_relaxations) = run(Some(Instant::now()));
        assert!(whole.springs().broken > 20, "{solver:?}");
        assert_eq!(whole_calls, 100);
        assert_eq!(split_relaxations, relaxations, "{solver:?}");
        assert!(
            calls > 2 * relaxations,
            "{solver:?}: {calls} calls for {relaxations} relaxations: relaxations were cut"
        );
        assert_eq!(whole.springs().alive, split.springs().alive, "{solver:?}");
        assert_eq!(
            common::position_bits(whole.points()),
            common::position_bits(split.points()),
            "{solver:?}"
        );
    }
}

/// Issue 28's item 2 at a size that fits CI: on 6 seeds, the local solver at the preset's
/// tolerance against the global solver at a tight one (the reference). Each of five statistics
/// (speck share, crack area fraction, mean cell area, junctions, T share) has its local mean
/// within one seed-to-seed standard deviation of the reference's (`crack_report
/// --solver-check` runs the same comparison at 128²). 32² has more points than the multigrid
/// preconditioner's threshold (1,000), so the relaxations of the whole surface use it.
#[test]
fn the_local_solver_matches_a_tight_global_reference() {
    const SEEDS: [u64; 6] = [1, 2, 3, 4, 5, 6];
    let measure = |solver, tolerance| {
        SEEDS.map(|seed| {
            let params = SimParams {
                scheme: Scheme::Quasistatic { tolerance },
                ..mud(seed, solver)
            };
            let surface = dried(32, params, 150);
            CrackStats::measure(surface.lattice(), &surface.springs().alive).unwrap()
        })
    };
    let reference = measure(EquilibriumSolver::Global, 1e-6);
    let local = measure(EquilibriumSolver::Local { radius: 16 }, 1e-3);
    type Stat = fn(&CrackStats) -> Option<f32>;
    let stats: [(&str, Stat); 5] = [
        ("speck share", |s| s.speck_share),
        ("crack area fraction", |s| Some(s.crack_area_fraction)),
        ("mean cell area", |s| s.mean_cell_area),
        ("junctions", |s| Some(s.junctions.len() as f32)),
        ("T share", |s| s.t_share),
    ];
    let mean_sd = |runs: &[CrackStats; 6], stat: Stat| {
        let v: Vec<f64> = runs.iter().filter_map(stat).map(f64::from).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        (mean, var.sqrt(), v.len())
    };
    for (name, stat) in stats {
        let (r, sd, n) = mean_sd(&reference, stat);
        let (l, _, m) = mean_sd(&local, stat);
        assert!(
            n >= 4 && m >= 4,
            "{name}: measured on {n} and {m} seeds only"
        );
        assert!(
            (l - r).abs() <= sd,
            "{name}: local {l} against the reference {r} ± {sd}"
        );
    }
    assert!(reference.iter().all(|s| s.cells >= 2), "{reference:?}");
}

/// A torus cut into four cells by hand (the springs between quadrants killed) that cannot break
/// further: each step is one shrink and one relaxation. The local solver starts that
/// relaxation from its predictor (displacements scaled with the shrink), the global one from
/// the last equilibrium; both must reach the same equilibrium, the local one with far fewer
/// conjugate-gradient iterations.
#[test]
fn the_predictor_reaches_the_same_equilibrium_with_less_work() {
    let run = |solver| {
        let params = SimParams {
            scheme: Scheme::Quasistatic { tolerance: 1e-6 },
            breaking_strain: ValueRange::constant(10.0),
            ..mud(5, solver)
        };
        let lattice = torus(32, params.seed);
        let mut surface = Surface::new(lattice, params).unwrap();
        let positions = surface.points().positions.clone();
        let (lo, hi) = positions
            .iter()
            .fold((positions[0], positions[0]), |(lo, hi), p| {
                (lo.min(*p), hi.max(*p))
            });
        let middle = (lo + hi) / 2.0;
        let quadrant = |i: u32| {
            let p = positions[i as usize];
            (p.x < middle.x, p.y < middle.y)
        };
        let ends = surface.springs().ends.clone();
        for (s, [a, b]) in ends.into_iter().enumerate() {
            if quadrant(a) != quadrant(b) {
                surface.kill(s).unwrap();
            }
        }
        let mut cg = 0;
        for _ in 0..60 {
            let info = surface.try_step().unwrap();
            assert!(
                info.complete && info.converged && info.breaks == 0,
                "{info:?}"
            );
            cg += info.linear_iterations;
        }
        (surface, cg)
    };
    let (global, global_cg) = run(EquilibriumSolver::Global);
    let (local, local_cg) = run(EquilibriumSolver::Local { radius: 4 });
    let largest = |a: &[Vec2], b: &[Vec2]| {
        (a.iter().zip(b))
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f32, f32::max)
    };
    // The cells have shrunk away from each other (the rim points by more than half a spacing),
    // to the same place with either solver.
    let moved = largest(&global.points().positions, torus(32, 5).positions());
    assert!(moved > 0.3, "the cells moved {moved} spacings at most");
    let gap = largest(&global.points().positions, &local.points().positions);
    assert!(gap < 1e-4, "the equilibria differ by {gap} spacings");
    assert!(
        2 * local_cg < global_cg,
        "predicted: {local_cg} iterations, from the last equilibrium: {global_cg}"
    );
}

#[test]
fn a_radius_out_of_range_is_refused_by_name() {
    for radius in [0, 1025] {
        let params = SimParams {
            solver: EquilibriumSolver::Local { radius },
            ..SimParams::MUD
        };
        let e = params.validate().unwrap_err();
        assert!(e.to_string().contains("solver.radius"), "{e}");
        assert!(Surface::new(torus(8, 1), params).is_err());
    }
    let fine = SimParams {
        solver: EquilibriumSolver::Local { radius: 1024 },
        stiffness: ValueRange::constant(1.0),
        ..SimParams::MUD
    };
    assert!(fine.validate().is_ok());
}

/// The whole surface's force norm on its free points (springs and tethers, in f64 from the
/// stored positions) over the bound the global solver stops at, `tolerance · residual_scale`.
fn whole_residual_over_bound(surface: &Surface) -> f64 {
    use bevy_mudcrack::model::periodic::separation;
    use bevy_mudcrack::model::schemes::quasistatic::residual_scale;
    let (points, springs, params) = (surface.points(), surface.springs(), surface.params());
    let mut force = vec![bevy::math::DVec2::ZERO; points.len()];
    for i in 0..springs.len() {
        if !springs.alive[i] {
            continue;
        }
        let [a, b] = springs.ends[i].map(|e| e as usize);
        let d = separation(points.positions[a], points.positions[b], springs.period).as_dvec2();
        let l = d.length();
        let pull = d * (springs.stiffness[i] as f64 * (l - springs.rest_lengths[i] as f64) / l);
        force[a] += pull;
        force[b] -= pull;
    }
    let k_s = params.substrate.stiffness as f64;
    let mut norm = 0.0;
    for (i, &f) in force.iter().enumerate() {
        if points.fixed[i] {
            continue;
        }
        let mut f = f;
        if points.tethered[i] {
            f -=
                separation(points.anchors[i], points.positions[i], springs.period).as_dvec2() * k_s;
        }
        norm += f.length_squared();
    }
    let Scheme::Quasistatic { tolerance } = params.scheme else {
        unreachable!("a quasistatic surface")
    };
    norm.sqrt() / (tolerance as f64 * residual_scale(points, springs, params))
}

/// Once an avalanche's windows find nothing more to break, the local solver relaxes the points
/// around all of them (a sweep, when that is under half the surface) instead of the whole
/// surface, the rest of it having stayed balanced. With windows of radius 8 on a 96² torus
/// sweeps happen; after every step the whole surface is balanced as a global relaxation leaves
/// it (force norm within 1.5 times the global stop, which a sweep meets by its own stop and a
/// rim held to half of it); and a deadline that cuts every relaxation, sweeps included, leaves
/// the result bit for bit.
#[test]
fn sweeps_stand_for_relaxations_of_the_whole_surface() {
    let params = SimParams {
        relaxation_budget: u32::MAX,
        ..mud(3, EquilibriumSolver::Local { radius: 8 })
    };
    let run = |deadline: Option<Instant>| {
        let mut surface = Surface::new(torus(96, params.seed), params.clone()).unwrap();
        surface.set_deadline(deadline);
        let mut worst = 0.0f64;
        while surface.steps < 40 {
            if surface.try_step().unwrap().complete {
                worst = worst.max(whole_residual_over_bound(&surface));
            }
        }
        (surface, worst)
    };
    let (whole, worst) = run(None);
    let (split, _) = run(Some(Instant::now()));
    let sweeps = whole.scheme_workspace().quasistatic_sweeps();
    assert!(whole.springs().broken > 20);
    assert!(sweeps > 5, "{sweeps} sweeps");
    assert!(
        worst <= 1.5,
        "force norm {worst} times the global stop after a step"
    );
    assert_eq!(split.scheme_workspace().quasistatic_sweeps(), sweeps);
    assert_eq!(whole.springs().alive, split.springs().alive);
    assert_eq!(
        common::position_bits(whole.points()),
        common::position_bits(split.points())
    );
}
