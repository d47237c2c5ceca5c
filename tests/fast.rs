//! The fast kernel runs the same model as the plain passes: the same state before any spring
//! breaks (to rounding), the same crack statistics after, and bit-identical results however its
//! rows are split and whatever the number of threads.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

mod common;

use common::{ScopedThreads, position_bits};

use bevy_mudcrack::model::fast::{BandExecutor, BandJob, BandPool, FastGrid};
use bevy_mudcrack::model::{Kernel, PointArrays, SpringArrays};
use bevy_mudcrack::{FixedPoints, Lattice, SimParams, Surface};

fn params(kernel: Kernel, seed: u64) -> SimParams {
    SimParams {
        kernel,
        seed,
        ..SimParams::default()
    }
}

fn surface(w: usize, h: usize, fixed: FixedPoints, p: SimParams) -> Surface {
    Surface::new(Lattice::grid(w, h).fixed(fixed).build().unwrap(), p).unwrap()
}

#[test]
fn fast_and_plain_agree_before_anything_breaks() {
    // Rows of 12 points have runs of fewer than 16 springs, which the fast kernel pads.
    let cases = [FixedPoints::Rim, FixedPoints::None]
        .into_iter()
        .flat_map(|fixed| [(23, 17, fixed.clone()), (12, 15, fixed)]);
    for (w, h, fixed) in cases {
        // A free mesh moves a lot; a rim-fixed one with random k deforms unevenly.
        let mut plain = surface(w, h, fixed.clone(), params(Kernel::Plain, 4));
        let mut fast = surface(w, h, fixed.clone(), params(Kernel::Fast, 4));
        for _ in 0..120 {
            plain.step();
            fast.step();
        }
        assert_eq!(plain.springs().broken, 0, "still before the first break");
        let mut moved = 0.0f32;
        for ((p, q), p0) in plain
            .points()
            .positions
            .iter()
            .zip(&fast.points().positions)
            .zip(plain.lattice().positions())
        {
            assert!(p.distance(*q) < 1e-5, "{p} vs {q}");
            moved = moved.max(p.distance(*p0));
        }
        assert!(moved > 1e-3, "the points did move ({moved})");
        for (a, b) in plain
            .springs()
            .rest_lengths
            .iter()
            .zip(&fast.springs().rest_lengths)
        {
            assert_eq!(a, b, "the fused shrink is the same update");
        }
        for (a, b) in plain
            .points()
            .velocities
            .iter()
            .zip(&fast.points().velocities)
        {
            assert!(a.distance(*b) < 1e-5, "velocity {a} vs {b}");
        }
    }
}

/// A `w`×`h` grid, fast drying parameters, and the surface after 300 single-threaded steps.
fn cracked_reference(w: usize, h: usize) -> (Lattice, SimParams, Surface) {
    let lattice = Lattice::grid(w, h).build().unwrap();
    let p = SimParams {
        dt: 0.05,
        alpha: 0.7,
        damping: 0.99,
        shrink_rate: 0.1,
        ..params(Kernel::Fast, 9)
    };
    let mut reference = Surface::new(lattice.clone(), p.clone()).unwrap();
    reference.run(300);
    (lattice, p, reference)
}

#[test]
fn bands_and_threads_do_not_change_a_bit() {
    // Rows of 41 points, and rows of 12, whose runs of springs the kernel pads except where a
    // band's springs end: splitting the rows differently changes which runs are padded.
    for (w, h) in [(41, 37), (12, 37)] {
        bands_do_not_change_a_bit(w, h);
    }
}

fn bands_do_not_change_a_bit(w: usize, h: usize) {
    let (lattice, p, reference) = cracked_reference(w, h);
    assert!(reference.springs().broken > 3 * w, "{w}×{h} cracked");
    for bands in [2usize, 3, 7, 37, 100] {
        // The state of a new surface, stepped by a workspace of its own.
        let mut points = PointArrays::from_lattice(&lattice, p.mass);
        let mut springs = SpringArrays::from_lattice(&lattice, &p);
        let mut fast = FastGrid::new(lattice.grid_layout().unwrap(), bands);
        let threads = ScopedThreads(AtomicUsize::new(0));
        let mut breaks = Vec::new();
        let mut all_breaks = Vec::new();
        for _ in 0..300 {
            breaks.clear();
            fast.step(&mut points, &mut springs, &p, &mut breaks, &threads);
            all_breaks.extend_from_slice(&breaks);
        }
        assert!(threads.0.load(Ordering::Relaxed) >= 300 * bands.min(37));
        assert_eq!(
            position_bits(&points),
            position_bits(reference.points()),
            "{w}×{h}, {bands} bands"
        );
        assert_eq!(springs.alive, reference.springs().alive);
        assert_eq!(springs.broken, reference.springs().broken);
        assert_eq!(all_breaks.len(), springs.broken);
        assert!(all_breaks.iter().all(|&i| !springs.alive[i as usize]));
    }
}

#[test]
fn crack_statistics_match_the_plain_kernel() {
    // Broken fraction after the pattern has formed, mean over 8 seeds, 80×80.
    let mean = |kernel| {
        (0..8)
            .map(|seed| {
                let mut s = surface(80, 80, FixedPoints::Rim, params(kernel, seed));
                s.run(1200);
                s.springs().broken as f64 / s.springs().len() as f64
            })
            .sum::<f64>()
            / 8.0
    };
    let (plain, fast) = (mean(Kernel::Plain), mean(Kernel::Fast));
    eprintln!("broken fraction: plain {plain:.5}, fast {fast:.5}");
    assert!(
        (plain - fast).abs() <= 0.01 * plain,
        "plain {plain}, fast {fast}: more than 1% apart"
    );
}

#[test]
fn tiny_grids_step_and_agree_with_the_plain_kernel() {
    // Grids of one or two rows or columns, whose every point a fixed rim holds (there nothing
    // may move), and the smallest grids with free points inside a fixed rim.
    for (w, h) in [
        (1, 1),
        (1, 6),
        (6, 1),
        (2, 2),
        (3, 2),
        (3, 3),
        (4, 3),
        (3, 4),
    ] {
        for fixed in [FixedPoints::None, FixedPoints::Rim] {
            let mut plain = surface(w, h, fixed.clone(), params(Kernel::Plain, 1));
            let mut fast = surface(w, h, fixed.clone(), params(Kernel::Fast, 1));
            // Disturb the points so there are forces.
            for s in [&mut plain, &mut fast] {
                for (i, p) in s.positions_mut().iter_mut().enumerate() {
                    p.x += 0.01 * (i % 3) as f32;
                }
            }
            let start = plain.points().positions.clone();
            let mut moved = 0.0f32;
            for _ in 0..50 {
                plain.step();
                fast.step();
                for (p, q) in plain.points().positions.iter().zip(&start) {
                    moved = moved.max(p.distance(*q));
                }
            }
            for (p, q) in plain
                .points()
                .positions
                .iter()
                .zip(&fast.points().positions)
            {
                assert!(p.distance(*q) < 1e-4, "{w}×{h} {fixed:?}: {p} vs {q}");
            }
            let lattice = plain.lattice().clone();
            for s in [&plain, &fast] {
                for (i, p) in s.points().positions.iter().enumerate() {
                    if lattice.fixed()[i] {
                        assert_eq!(*p, start[i], "{w}×{h} {fixed:?}: fixed point {i} moved");
                    }
                }
            }
            // Where a free point has a spring, the points do move.
            let free_on_a_spring = lattice
                .springs()
                .iter()
                .flatten()
                .any(|&i| !lattice.fixed()[i as usize]);
            if free_on_a_spring {
                assert!(moved > 1e-4, "{w}×{h} {fixed:?}: nothing moved ({moved})");
            } else {
                assert_eq!(moved, 0.0, "{w}×{h} {fixed:?}: nothing can move");
            }
        }
    }
}

#[test]
fn dedicated_threads_do_not_change_a_bit() {
    let (lattice, p, reference) = cracked_reference(41, 37);
    for threads in [2usize, 3, 5] {
        let (lattice, p) = (lattice.clone(), p.clone());
        // A helper that never wakes would hang the step: bounded, it fails the test instead.
        let s = common::within(120, "300 steps on dedicated threads", move || {
            let pool = BandPool::new(threads).unwrap();
            assert_eq!(pool.threads(), threads);
            let mut s = Surface::new(lattice, p).unwrap();
            for step in 0..300 {
                s.step_with_bands(&pool, threads);
                if step == 150 {
                    // Let the pool's threads fall asleep: they must wake for the next step.
                    std::thread::sleep(Duration::from_millis(5));
                }
            }
            s
        });
        assert_eq!(
            position_bits(s.points()),
            position_bits(reference.points()),
            "{threads} dedicated threads"
        );
        assert_eq!(s.springs().alive, reference.springs().alive);
    }
}

/// A job that panics on demand.
struct Boom(bool, Arc<AtomicUsize>);

impl BandJob for Boom {
    fn run(self) {
        self.1.fetch_add(1, Ordering::SeqCst);
        assert!(!self.0, "boom");
    }
}

#[test]
fn a_panicking_band_panics_the_caller_after_every_band_is_done() {
    // Bounded: a helper that never wakes fails the test instead of hanging it.
    common::within(120, "the bands on dedicated threads", || {
        let pool = BandPool::new(3).unwrap();
        for panicking in 0..3 {
            let ran = Arc::new(AtomicUsize::new(0));
            let jobs = (0..3).map(|i| Boom(i == panicking, Arc::clone(&ran)));
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                pool.run_all(jobs);
            }));
            assert!(
                result.is_err(),
                "band {panicking}'s panic reaches the caller"
            );
            assert_eq!(ran.load(Ordering::SeqCst), 3, "every band ran");
        }
        // Still usable afterwards.
        let ran = Arc::new(AtomicUsize::new(0));
        pool.run_all((0..5).map(|_| Boom(false, Arc::clone(&ran))));
        assert_eq!(
            ran.load(Ordering::SeqCst),
            5,
            "jobs beyond the threads run too"
        );
    });
}

#[test]
fn the_measured_kinetic_energy_is_the_points_own_on_every_measuring_step() {
    use bevy_mudcrack::model::fast::{ENERGY_EVERY, Sequential};
    let (lattice, p, _) = cracked_reference(41, 37);
    let mut grids: Vec<_> = [1usize, 4]
        .iter()
        .map(|&bands| {
            let points = PointArrays::from_lattice(&lattice, p.mass);
            let springs = SpringArrays::from_lattice(&lattice, &p);
            (
                points,
                springs,
                FastGrid::new(lattice.grid_layout().unwrap(), bands),
            )
        })
        .collect();
    let mut breaks = Vec::new();
    let mut measured = 0;
    for step in 0..200u64 {
        let mut energies = Vec::new();
        for (points, springs, fast) in &mut grids {
            fast.step(points, springs, &p, &mut breaks, &Sequential);
            let energy = fast.kinetic_energy();
            assert_eq!(energy.is_some(), step % ENERGY_EVERY == 0, "step {step}");
            if let Some(energy) = energy {
                let exact = points.kinetic_energy();
                assert!(
                    (energy - exact).abs() <= 1e-5 * exact.max(1e-30),
                    "step {step}: measured {energy}, points hold {exact}"
                );
                assert!(energy > 0.0 || step == 0);
            }
            energies.push(energy.map(f64::to_bits));
        }
        // The same figure, bit for bit, however the rows are split.
        assert_eq!(energies[0], energies[1], "step {step}");
        measured += energies[0].is_some() as u32;
    }
    assert_eq!(measured as u64, 200u64.div_ceil(ENERGY_EVERY));
}
