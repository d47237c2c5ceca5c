//! The fast kernel on shapes cut from a grid (discs, rings, jittered shapes): the same state as
//! the plain passes before any spring breaks (to rounding), bit-identical however its rows are
//! split, and only the shape's own points and springs.

use std::sync::atomic::{AtomicUsize, Ordering};

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::model::fast::FastGrid;
use bevy_mudcrack::model::{Kernel, Polygon};
use bevy_mudcrack::{FixedPoints, Lattice, LatticeBuilder, SimParams, Surface};
use common::{ScopedThreads, position_bits, quick};

/// A disc of radius `radius` spacings in the middle of `builder`'s grid.
fn disc(builder: LatticeBuilder, radius: f32) -> Lattice {
    let centre = builder.grid_rect().center();
    builder
        .build_masked(|p| p.distance(centre) <= radius)
        .unwrap()
}

/// A square ring in the middle of `builder`'s grid: half-widths `outer` and `inner`.
fn ring(builder: LatticeBuilder, outer: f32, inner: f32) -> Lattice {
    let c = builder.grid_rect().center();
    let square = |r: f32| {
        [(-r, -r), (r, -r), (r, r), (-r, r)]
            .map(|(x, y)| c + Vec2::new(x, y))
            .to_vec()
    };
    let polygon = Polygon::new(square(outer))
        .unwrap()
        .with_hole(square(inner))
        .unwrap();
    builder.build_in_polygon(&polygon).unwrap()
}

/// The shapes the tests run: a rim-fixed disc, a free one, a ring (two runs on the rows
/// through its hole), a jittered disc (rest lengths spring by spring) and a disc 11 points
/// across (runs shorter than 16 springs, which the kernel pads).
fn shapes() -> Vec<(&'static str, Lattice)> {
    vec![
        ("disc", disc(Lattice::grid(30, 30), 12.0)),
        (
            "free disc",
            disc(Lattice::grid(30, 30).fixed(FixedPoints::None), 12.0),
        ),
        ("ring", ring(Lattice::grid(30, 30), 12.0, 4.0)),
        (
            "jittered disc",
            disc(Lattice::grid(30, 30).jitter(0.1, 5), 12.0),
        ),
        ("small disc", disc(Lattice::grid(14, 14), 5.5)),
    ]
}

#[test]
fn shapes_cut_from_a_grid_keep_its_rows() {
    for (name, lattice) in shapes() {
        let rows = lattice
            .grid_rows()
            .unwrap_or_else(|| panic!("{name}: no rows"));
        assert!(!rows.is_full(), "{name}");
        let layout = rows.layout();
        // Every point is in exactly one run, in order, at its own row and column.
        let grid_points: Vec<u32> = rows.grid_points().collect();
        assert_eq!(grid_points.len(), lattice.point_count(), "{name}");
        let full = Lattice::grid(layout.width, layout.height).build().unwrap();
        for (p, &g) in lattice.positions().iter().zip(&grid_points) {
            let q = full.positions()[g as usize];
            assert!(
                p.distance(q) <= 0.3 + 1e-5,
                "{name}: {p} is not grid point {g}"
            );
        }
        let runs: usize = (0..layout.height)
            .map(|r| rows.points(r).len())
            .max()
            .unwrap();
        assert_eq!(runs, if name == "ring" { 2 } else { 1 }, "{name}");
    }
}

#[test]
fn the_fast_kernel_agrees_with_the_plain_one_on_shapes_before_anything_breaks() {
    for (name, lattice) in shapes() {
        let params = |kernel| SimParams {
            kernel,
            seed: 4,
            ..SimParams::default()
        };
        let mut plain = Surface::new(lattice.clone(), params(Kernel::Plain)).unwrap();
        let mut fast = Surface::new(lattice.clone(), params(Kernel::Fast)).unwrap();
        for _ in 0..120 {
            plain.step();
            fast.step();
        }
        assert_eq!(
            plain.springs.broken, 0,
            "{name}: still before the first break"
        );
        assert_eq!(fast.springs.broken, 0, "{name}");
        let mut moved = 0.0f32;
        let pairs = plain.points.positions.iter().zip(&fast.points.positions);
        for ((p, q), p0) in pairs.zip(lattice.positions()) {
            assert!(p.distance(*q) < 1e-5, "{name}: {p} vs {q}");
            moved = moved.max(p.distance(*p0));
        }
        assert!(moved > 1e-3, "{name}: the points did move ({moved})");
        assert_eq!(
            plain.springs.rest_lengths, fast.springs.rest_lengths,
            "{name}: the fused shrink is the same update"
        );
        let velocities = plain.points.velocities.iter().zip(&fast.points.velocities);
        for (a, b) in velocities {
            assert!(a.distance(*b) < 1e-5, "{name}: velocity {a} vs {b}");
        }
        let points = fast.points.positions.iter().zip(lattice.positions());
        let mut held = lattice.fixed().iter().zip(points).filter(|(f, _)| **f);
        assert!(
            held.all(|(_, (p, p0))| p == p0),
            "{name}: fixed points stay"
        );
    }
}

#[test]
fn bands_and_threads_do_not_change_a_bit_on_shapes() {
    for (name, lattice) in shapes() {
        let p = SimParams {
            seed: 9,
            ..quick(Kernel::Fast)
        };
        // The surface steps its shape with the fast kernel on one band...
        let mut reference = Surface::new(lattice.clone(), p.clone()).unwrap();
        reference.run(300);
        assert!(reference.springs.broken > 20, "{name} cracked");
        let height = lattice.grid_rows().unwrap().layout().height;
        for bands in [2usize, 3, 7, height] {
            // ...and the same workspace on several bands, each on its own thread, gives the
            // same bits.
            let mut s = Surface::new(lattice.clone(), p.clone()).unwrap();
            let mut fast = FastGrid::for_rows(lattice.grid_rows().unwrap().clone(), bands);
            let threads = ScopedThreads(AtomicUsize::new(0));
            let (mut breaks, mut all_breaks) = (Vec::new(), Vec::new());
            for _ in 0..300 {
                breaks.clear();
                fast.step(&mut s.points, &mut s.springs, &p, &mut breaks, &threads);
                all_breaks.extend_from_slice(&breaks);
            }
            assert!(fast.bands() > 1 && threads.0.load(Ordering::Relaxed) == 300 * fast.bands());
            assert_eq!(
                position_bits(&s),
                position_bits(&reference),
                "{name}, {bands} bands"
            );
            assert_eq!(s.springs.alive, reference.springs.alive, "{name}");
            assert_eq!(all_breaks.len(), s.springs.broken, "{name}");
            assert!(all_breaks.iter().all(|&i| !s.springs.alive[i as usize]));
        }
    }
}

#[test]
fn a_cracked_shape_breaks_about_as_much_on_either_kernel() {
    // The kernels round differently, and cracks amplify rounding: compare the broken fraction
    // over seeds, not spring by spring.
    let lattice = disc(Lattice::grid(50, 50), 22.0);
    let broken = |kernel| {
        (0..6)
            .map(|seed| {
                let p = SimParams {
                    seed,
                    ..quick(kernel)
                };
                let mut s = Surface::new(lattice.clone(), p).unwrap();
                s.run(400);
                s.springs.broken as f64 / s.springs.len() as f64
            })
            .sum::<f64>()
            / 6.0
    };
    let (plain, fast) = (broken(Kernel::Plain), broken(Kernel::Fast));
    assert!(plain > 0.05, "the disc cracked ({plain})");
    assert!(
        (fast - plain).abs() < 0.1 * plain,
        "broken fraction: fast {fast}, plain {plain}"
    );
}
