//! Periodic (torus) lattices: their structure, the wrap-around springs' physics, and what is
//! built on them (masks, schemes, crack statistics, tileable bakes, snapshots).

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::bake::{BakeInput, BakeSettings, CrackMaps, SeamMetric, bake};
use bevy_mudcrack::model::lattice::ROW_HEIGHT_FACTOR;
use bevy_mudcrack::model::periodic::min_image;
use bevy_mudcrack::model::{CrackStats, Kernel, Scheme, ValueRange};
use bevy_mudcrack::{FixedPoints, Lattice, LatticeError, SimParams, Surface};
use common::quick;

/// Springs that join points across the wrap: their ends are more than half a period apart
/// before the minimum image is taken.
fn across_the_wrap(lattice: &Lattice) -> Vec<bool> {
    let (p, period) = (lattice.positions(), lattice.period().unwrap());
    lattice
        .springs()
        .iter()
        .map(|&[a, b]| {
            let d = (p[b as usize] - p[a as usize]).abs();
            d.x > 0.5 * period.x || d.y > 0.5 * period.y
        })
        .collect()
}

/// A periodic `w`×`h` grid jittered by `jitter` spacings with `seed`.
fn jittered_torus(w: usize, h: usize, jitter: f32, seed: u64) -> Lattice {
    Lattice::grid(w, h)
        .periodic()
        .jitter(jitter, seed)
        .build()
        .unwrap()
}

#[test]
fn a_periodic_grid_wraps_every_row_and_column() {
    let (w, h, a) = (8, 6, 0.5);
    let lattice = Lattice::grid(w, h).spacing(a).periodic().build().unwrap();
    assert_eq!(lattice.point_count(), w * h);
    assert_eq!(lattice.spring_count(), 3 * w * h);
    assert_eq!(lattice.triangles().len(), 2 * w * h);
    assert_eq!(lattice.periodic_size(), Some((w, h)));
    assert!(
        lattice.grid_layout().is_none(),
        "the fast kernel's layout is open grids only"
    );
    let period = lattice.period().unwrap();
    assert_eq!(
        period,
        Vec2::new(w as f32 * a, h as f32 * a * ROW_HEIGHT_FACTOR)
    );
    assert!(
        lattice.fixed().iter().all(|f| !f),
        "a torus has no rim to fix"
    );

    // Six springs at every point, each exactly one spacing long at its minimum image.
    let mut degree = vec![0; w * h];
    for (&[pa, pb], &l0) in lattice.springs().iter().zip(lattice.initial_lengths()) {
        degree[pa as usize] += 1;
        degree[pb as usize] += 1;
        let d = lattice.separation(
            lattice.positions()[pa as usize],
            lattice.positions()[pb as usize],
        );
        assert!((d.length() - a).abs() < 1e-5, "spring {pa}-{pb}: {d}");
        assert_eq!(l0, a);
    }
    assert!(degree.iter().all(|&d| d == 6), "{degree:?}");
    // Two triangles on every spring, each equilateral at the minimum images of its corners.
    let mut sides = vec![0; lattice.spring_count()];
    for (t, springs) in lattice.triangles().iter().zip(lattice.triangle_springs()) {
        for &s in springs {
            sides[s as usize] += 1;
        }
        let p = t.map(|i| lattice.positions()[i as usize]);
        let (ab, ac) = (
            lattice.separation(p[0], p[1]),
            lattice.separation(p[0], p[2]),
        );
        let area = 0.5 * ab.perp_dot(ac);
        assert!(
            (area - 3f32.sqrt() / 4.0 * a * a).abs() < 1e-5,
            "{t:?}: area {area}"
        );
    }
    assert!(sides.iter().all(|&n| n == 2));
    let wraps = across_the_wrap(&lattice).iter().filter(|&&x| x).count();
    // Per row one horizontal spring, per column pair across the top edge two springs.
    // Across the left-right edge: one horizontal spring and one diagonal per row; across the
    // top: every vertical and diagonal of the last row; the last row's last diagonal crosses
    // both.
    assert_eq!(wraps, 2 * h + 2 * w - 1);
}

#[test]
fn grids_that_cannot_wrap_are_refused() {
    for (w, h) in [(3, 4), (4, 5), (4, 2), (8, 7)] {
        let e = Lattice::grid(w, h).periodic().build().unwrap_err();
        assert_eq!(
            e,
            LatticeError::BadPeriodicGrid {
                width: w,
                height: h
            }
        );
        assert!(e.to_string().contains("even number of rows"), "{e}");
    }
    let e = Lattice::grid(8, 8)
        .periodic()
        .fixed(FixedPoints::Rim)
        .build()
        .unwrap_err();
    assert_eq!(e, LatticeError::PeriodicRim);
    assert!(e.to_string().contains("no rim"), "{e}");
}

/// Rest lengths after `n` steps of L ← L + Δt·s·(αL0 − L) from L0 = 1.
fn shrunk_rest_length(params: &SimParams, n: i32) -> f64 {
    let (alpha, rate) = (params.alpha as f64, (params.dt * params.shrink_rate) as f64);
    alpha + (1.0 - alpha) * (1.0 - rate).powi(n)
}

#[test]
fn a_uniform_torus_holds_its_period_in_uniform_tension() {
    // The patch test on a torus: every spring alike, no point fixed. By symmetry every point is
    // in equilibrium at its lattice site, so nothing moves, and every spring's strain is
    // (a − L)/L with L the shrink's closed form.
    let params = SimParams {
        stiffness: ValueRange::new(1.0, 1.0),
        breaking_strain: ValueRange::new(10.0, 10.0),
        ..quick(Kernel::Plain)
    };
    let lattice = Lattice::grid(10, 8).periodic().build().unwrap();
    let mut surface = Surface::new(lattice.clone(), params.clone()).unwrap();
    let steps = 200;
    for _ in 0..steps {
        surface.step();
    }
    assert_eq!(surface.springs().broken, 0);
    for (now, start) in surface.points().positions.iter().zip(lattice.positions()) {
        assert!(now.distance(*start) < 1e-4, "{start} moved to {now}");
    }
    let rest = shrunk_rest_length(&params, steps);
    let expected = (1.0 - rest) / rest;
    for i in 0..surface.springs().len() {
        let strain = surface.springs().strain(i, &surface.points().positions) as f64;
        assert!(
            (strain - expected).abs() < 1e-4,
            "spring {i}: {strain} against {expected}"
        );
    }
}

#[test]
fn moving_the_pattern_across_the_wrap_changes_nothing() {
    // The same jittered torus twice, the second with every point moved by a fraction of the
    // period and put back into the period's rectangle, so that other springs cross the wrap:
    // both move alike (up to rounding) when no spring breaks.
    let params = SimParams {
        breaking_strain: ValueRange::new(10.0, 10.0),
        ..quick(Kernel::Plain)
    };
    let lattice = jittered_torus(16, 12, 0.3, 5);
    let period = lattice.period().unwrap();
    let shift = period * Vec2::new(0.37, 0.61);
    let mut plain = Surface::new(lattice.clone(), params.clone()).unwrap();
    let mut moved = Surface::new(lattice, params).unwrap();
    for p in moved.positions_mut() {
        *p = (*p + shift).rem_euclid(period);
    }
    for _ in 0..300 {
        plain.step();
        moved.step();
    }
    assert!(
        plain.points().kinetic_energy() > 0.0,
        "the jittered torus moves"
    );
    for (a, b) in plain
        .points()
        .positions
        .iter()
        .zip(&moved.points().positions)
    {
        let off = min_image(*b - *a - shift, period);
        assert!(off.length() < 1e-3, "{a} and {b}: {off}");
    }
}

#[test]
fn every_scheme_dries_a_torus_without_a_rim() {
    let lattice = jittered_torus(12, 12, 0.2, 1);
    let period = lattice.period().unwrap();
    for scheme in [
        Scheme::Original,
        Scheme::Exact {
            damping_per_second: 0.5,
        },
        Scheme::Quasistatic { tolerance: 1e-4 },
    ] {
        let params = SimParams {
            scheme,
            ..quick(Kernel::Plain)
        };
        let mut surface = Surface::new(lattice.clone(), params).unwrap();
        for _ in 0..400 {
            surface.step();
        }
        assert!(
            surface.divergence().is_none(),
            "{scheme:?}: {:?}",
            surface.divergence()
        );
        // Held only by its period, the layer still cracks; it does not drift as a whole.
        assert!(surface.springs().broken > 0, "{scheme:?} broke nothing");
        let momentum = surface.points().momentum().length();
        assert!(momentum < 1e-3, "{scheme:?}: momentum {momentum}");
        for (now, start) in surface.points().positions.iter().zip(lattice.positions()) {
            let d = min_image(*now - *start, period);
            // Cells shrink by 1 − α towards their own middles; none gets near half a period.
            let bound = 0.5 * period.min_element();
            assert!(
                d.is_finite() && d.length() < bound,
                "{scheme:?}: {start} → {now}"
            );
        }
    }
}

#[test]
fn a_masked_torus_keeps_its_period() {
    let full = Lattice::grid(16, 16).periodic().build().unwrap();
    let period = full.period().unwrap();
    let centre = period * 0.5;
    // A hole in the middle of the torus: the wrap-around springs stay.
    let holed = Lattice::grid(16, 16)
        .periodic()
        .build_masked(|p| p.distance(centre) > 3.0)
        .unwrap();
    assert_eq!(holed.period(), Some(period));
    assert!(holed.point_count() < full.point_count());
    assert!(across_the_wrap(&holed).iter().any(|&x| x));
    for &l0 in holed.initial_lengths() {
        assert!((l0 - 1.0).abs() < 1e-5, "rest length {l0}");
    }
    let mut surface = Surface::new(holed, quick(Kernel::Plain)).unwrap();
    surface.run(200);
    assert!(surface.divergence().is_none());
}

/// Alive flags with every spring across the left-right wrap dead: a crack along the seam.
fn cut_along_the_seam(lattice: &Lattice) -> Vec<bool> {
    let (p, period) = (lattice.positions(), lattice.period().unwrap());
    lattice
        .springs()
        .iter()
        .map(|&[a, b]| (p[b as usize].x - p[a as usize].x).abs() < 0.5 * period.x)
        .collect()
}

#[test]
fn crack_statistics_follow_a_crack_around_the_wrap() {
    // Cut the torus along its left-right seam: every spring across the wrap in x dies. The
    // crack is one straight vertical line, so at least 95% of its length is within 30° of vertical
    // but for the zigzag where the loop closes (a path through the centroids that did not
    // unwrap would jump across the whole surface horizontally), and the torus becomes one cell (a cylinder), with no rim.
    let lattice = Lattice::grid(16, 16).periodic().build().unwrap();
    let alive = cut_along_the_seam(&lattice);
    let period = lattice.period().unwrap();
    let stats = CrackStats::measure(&lattice, &alive).unwrap();
    assert_eq!(stats.cells, 1);
    assert_eq!(stats.rim_cells, 0);
    assert!(stats.crack_length > 0.0);
    // The histogram is of the crack length's share per 10° bin.
    let near_vertical: f32 = stats.orientation_histogram[6..12].iter().sum();
    assert!(
        near_vertical >= 0.95,
        "{:?} of {}",
        stats.orientation_histogram,
        stats.crack_length
    );
    assert!(
        stats.crack_length < 2.0 * period.y,
        "length {} for a seam {} long",
        stats.crack_length,
        period.y
    );
}

#[test]
fn a_crack_across_the_wrap_edge_is_baked_on_both_sides() {
    // The same seam cut, baked over one period: crack pixels run down the first and the last
    // column of the maps and nowhere far from them, and the mask's area is the broken
    // triangles'.
    let lattice = Lattice::grid(16, 16).periodic().build().unwrap();
    let alive = cut_along_the_seam(&lattice);
    let input = BakeInput {
        lattice: &lattice,
        positions: lattice.positions(),
        alive: &alive,
        break_times: None,
        period: lattice.period(),
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    let maps = bake(&input, &BakeSettings::square(128)).unwrap();
    let (w, h) = (maps.width as usize, maps.height as usize);
    let column = |x: usize| (0..h).map(|y| maps.crack[y * w + x]).sum::<f32>() / h as f32;
    assert!(
        column(0) > 0.3 && column(w - 1) > 0.3,
        "{} {}",
        column(0),
        column(w - 1)
    );
    for x in w / 8..w - w / 8 {
        assert_eq!(column(x), 0.0, "column {x}");
    }
    assert_mask_matches_broken_area(&maps);
    // Each row of pixels meets the crack once, at the wrap: on a torus its cell pixels lie
    // between the two edges of one strip, the farthest half the cell's width from both.
    let y = h / 2;
    let cell_pixels = (0..w).filter(|&x| maps.cells[y * w + x] != 0).count();
    let row = &maps.distance[y * w..(y + 1) * w];
    let farthest = row.iter().copied().fold(0.0, f32::max) / maps.pixel_size().x;
    let half = cell_pixels as f32 / 2.0;
    // (The strip's width changes from row to row by up to half a triangle.)
    assert!(
        (farthest - half).abs() <= 3.0,
        "{farthest} px against {half}"
    );
}

/// The crack mask's area is within 10 % of the broken triangles' area.
fn assert_mask_matches_broken_area(maps: &CrackMaps) {
    let relative = (maps.crack_area() - maps.broken_area).abs() / maps.broken_area;
    assert!(
        relative < 0.1,
        "mask {} against {}",
        maps.crack_area(),
        maps.broken_area
    );
}

#[test]
fn a_dried_torus_bakes_to_maps_without_a_seam() {
    let lattice = jittered_torus(32, 36, 0.2, 3);
    let mut surface = Surface::new(lattice, quick(Kernel::Plain)).unwrap();
    surface.run(600);
    assert!(surface.springs().broken > 0);
    let input = BakeInput::from_surface(&surface);
    assert_eq!(input.period, surface.lattice().period());
    let maps = bake(&input, &BakeSettings::square(128)).unwrap();
    let seam = maps.seam().unwrap();
    assert!(seam.is_seamless(), "{seam:?}");
    assert!(
        seam.wrap_columns > 0.0 || seam.wrap_rows > 0.0,
        "cracks cross the edges"
    );
    // The pieces leave only the gaps: less than the broken triangles, which the whole-triangle
    // drawing matches.
    assert!(maps.crack_area() < 0.95 * maps.broken_area);
    let whole = bake(&input.with_material(0.0), &BakeSettings::square(128)).unwrap();
    assert!(whole.seam().unwrap().is_seamless());
    assert_mask_matches_broken_area(&whole);
}

#[test]
fn the_seam_metric_finds_a_seam() {
    // A ramp across the image steps by one pixel's worth inside and by the whole ramp across
    // the wrap: a seam.
    let (w, h) = (16, 8);
    let ramp: Vec<f32> = (0..w * h).map(|i| (i % w) as f32).collect();
    let seam = SeamMetric::measure(&ramp, w, h).unwrap();
    assert_eq!(seam.interior_columns_max, 1.0);
    assert_eq!(seam.wrap_columns, (w - 1) as f64);
    assert_eq!(seam.wrap_rows, 0.0);
    assert!(!seam.is_seamless());
    assert!(SeamMetric::measure(&ramp, 1, w * h).is_none());
}

#[cfg(feature = "serialize")]
#[test]
fn snapshots_keep_the_period() {
    use bevy_mudcrack::snapshot::SurfaceSnapshot;
    let grid = Lattice::grid(8, 8)
        .periodic()
        .jitter(0.1, 2)
        .build()
        .unwrap();
    let centre = grid.period().unwrap() * 0.5;
    let holed = Lattice::grid(8, 8)
        .periodic()
        .build_masked(|p| p.distance(centre) > 1.5)
        .unwrap();
    for lattice in [grid, holed] {
        let mut surface = Surface::new(lattice.clone(), quick(Kernel::Plain)).unwrap();
        surface.run(50);
        let bytes = surface.snapshot().to_bytes();
        let loaded = SurfaceSnapshot::from_bytes(&bytes).unwrap();
        assert_eq!(**loaded.lattice(), lattice);
        assert_eq!(loaded.lattice().period(), lattice.period());
        let mut restored = Surface::from_snapshot(loaded).unwrap();
        surface.run(50);
        restored.run(50);
        assert_eq!(restored.points().positions, surface.points().positions);
    }
}
