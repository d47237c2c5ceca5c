//! The fast kernel on shapes cut from a grid (discs, rings, jittered shapes): the same state as
//! the plain passes before any spring breaks (to rounding), bit-identical however its rows are
//! split, and only the shape's own points and springs.

use std::collections::HashMap;
use std::sync::atomic::{AtomicUsize, Ordering};

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::model::fast::FastGrid;
use bevy_mudcrack::model::{Kernel, PointArrays, Polygon, SpringArrays};
use bevy_mudcrack::{FixedPoints, Lattice, LatticeBuilder, SimParams, Surface};
use common::{ScopedThreads, position_bits, quick};

/// A disc of radius `radius` spacings in the middle of `builder`'s grid.
fn disc(builder: LatticeBuilder, radius: f32) -> Lattice {
    let centre = builder.grid_rect().center();
    builder
        .build_masked(|p| p.distance(centre) <= radius)
        .unwrap()
}

/// The builders of [`shapes`]' grids, in the same order.
fn shape_grids() -> Vec<LatticeBuilder> {
    vec![
        Lattice::grid(30, 30),
        Lattice::grid(30, 30).fixed(FixedPoints::None),
        Lattice::grid(30, 30),
        Lattice::grid(30, 30).jitter(0.1, 5),
        Lattice::grid(14, 14),
    ]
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
    let [a, b, c, d, e] = <[LatticeBuilder; 5]>::try_from(shape_grids()).unwrap();
    vec![
        ("disc", disc(a, 12.0)),
        ("free disc", disc(b, 12.0)),
        ("ring", ring(c, 12.0, 4.0)),
        ("jittered disc", disc(d, 12.0)),
        ("small disc", disc(e, 5.5)),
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
            plain.springs().broken,
            0,
            "{name}: still before the first break"
        );
        assert_eq!(fast.springs().broken, 0, "{name}");
        let mut moved = 0.0f32;
        let pairs = plain
            .points()
            .positions
            .iter()
            .zip(&fast.points().positions);
        for ((p, q), p0) in pairs.zip(lattice.positions()) {
            assert!(p.distance(*q) < 1e-5, "{name}: {p} vs {q}");
            moved = moved.max(p.distance(*p0));
        }
        assert!(moved > 1e-3, "{name}: the points did move ({moved})");
        assert_eq!(
            plain.springs().rest_lengths,
            fast.springs().rest_lengths,
            "{name}: the fused shrink is the same update"
        );
        // Near rest a velocity is the small sum of nearly balanced forces, so the rounding of
        // positions some 15 spacings from the origin (an ulp is about 1e-6) shows in it at
        // about 1e-5.
        let velocities = plain
            .points()
            .velocities
            .iter()
            .zip(&fast.points().velocities);
        for (a, b) in velocities {
            assert!(a.distance(*b) < 3e-5, "{name}: velocity {a} vs {b}");
        }
        let points = fast.points().positions.iter().zip(lattice.positions());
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
        assert!(reference.springs().broken > 20, "{name} cracked");
        let height = lattice.grid_rows().unwrap().layout().height;
        for bands in [2usize, 3, 7, height] {
            // ...and the same workspace on several bands, each on its own thread, gives the
            // same bits.
            let mut points = PointArrays::from_lattice(&lattice, p.mass);
            let mut springs = SpringArrays::from_lattice(&lattice, &p);
            let mut fast = FastGrid::for_rows(lattice.grid_rows().unwrap().clone(), bands);
            let threads = ScopedThreads(AtomicUsize::new(0));
            let (mut breaks, mut all_breaks) = (Vec::new(), Vec::new());
            for _ in 0..300 {
                breaks.clear();
                fast.step(&mut points, &mut springs, &p, &mut breaks, &threads);
                all_breaks.extend_from_slice(&breaks);
            }
            assert!(fast.bands() > 1 && threads.0.load(Ordering::Relaxed) == 300 * fast.bands());
            assert_eq!(
                position_bits(&points),
                position_bits(reference.points()),
                "{name}, {bands} bands"
            );
            assert_eq!(springs.alive, reference.springs().alive, "{name}");
            assert_eq!(all_breaks.len(), springs.broken, "{name}");
            assert!(all_breaks.iter().all(|&i| !springs.alive[i as usize]));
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
                s.springs().broken as f64 / s.springs().len() as f64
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

#[test]
fn a_shape_steps_bit_for_bit_as_its_grid_with_the_outside_held_and_cut_off() {
    // The whole grid on the fast kernel, with the points outside the shape held and their
    // springs dead, and each kept spring's k and ε_T the shape's: the kept points move exactly
    // as the shape's do, through the cracks, so the runs skip nothing and add nothing.
    let p = SimParams {
        seed: 9,
        ..quick(Kernel::Fast)
    };
    for ((name, lattice), builder) in shapes().into_iter().zip(shape_grids()) {
        let full = builder.fixed(FixedPoints::None).build().unwrap();
        let grid_points: Vec<u32> = lattice.grid_rows().unwrap().grid_points().collect();
        let spring_of: HashMap<[u32; 2], usize> = (full.springs().iter())
            .enumerate()
            .map(|(i, &s)| (s, i))
            .collect();
        let mut shape = Surface::new(lattice.clone(), p.clone()).unwrap();
        let mut grid = Surface::new(full.clone(), p.clone()).unwrap();
        grid.fixed_mut().fill(true);
        for (i, &g) in grid_points.iter().enumerate() {
            grid.fixed_mut()[g as usize] = lattice.fixed()[i];
        }
        let kept: Vec<usize> = (lattice.springs().iter())
            .map(|&[a, b]| spring_of[&[grid_points[a as usize], grid_points[b as usize]]])
            .collect();
        // The springs outside the shape are dead from the start.
        let mut inside = vec![false; full.spring_count()];
        for &f in &kept {
            inside[f] = true;
        }
        for f in (0..full.spring_count()).filter(|&f| !inside[f]) {
            grid.kill(f).unwrap();
        }
        let outside = full.spring_count() - kept.len();
        for (s, &f) in kept.iter().enumerate() {
            grid.stiffness_mut()[f] = shape.springs().stiffness[s];
            grid.breaking_strain_mut()[f] = shape.springs().breaking_strain[s];
            assert_eq!(
                grid.springs().rest_lengths[f],
                shape.springs().rest_lengths[s]
            );
        }
        for _ in 0..300 {
            shape.step();
            grid.step();
        }
        assert!(shape.springs().broken > 20, "{name} cracked");
        assert_eq!(
            shape.springs().broken,
            grid.springs().broken - outside,
            "{name}"
        );
        for (i, &g) in grid_points.iter().enumerate() {
            let (a, b) = (
                shape.points().positions[i],
                grid.points().positions[g as usize],
            );
            assert_eq!(
                a.to_array().map(f32::to_bits),
                b.to_array().map(f32::to_bits),
                "{name}: point {i}"
            );
        }
        for (s, &f) in kept.iter().enumerate() {
            assert_eq!(
                shape.springs().alive[s],
                grid.springs().alive[f],
                "{name}: spring {s}"
            );
        }
    }
}
