//! Crack statistics (`model::analysis`) on hand-made patterns with known answers, and on a
//! simulated surface.

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::model::analysis::{AnalysisError, CrackStats, JunctionKind};
use bevy_mudcrack::model::lattice::ROW_HEIGHT_FACTOR;
use bevy_mudcrack::model::{Kernel, Surface};
use bevy_mudcrack::{FixedPoints, Lattice};

/// Height of a lattice row at spacing 1.
const H: f32 = ROW_HEIGHT_FACTOR;
/// Area of one triangle at spacing 1: √3/4.
const TRIANGLE: f32 = 0.433_012_7;

/// Kills every spring that the segment `a`–`b` crosses (the patterns keep the segments off the
/// lattice's points).
fn cut(lattice: &Lattice, alive: &mut [bool], a: Vec2, b: Vec2) {
    let side = |p: Vec2, q: Vec2, r: Vec2| (q - p).perp_dot(r - p);
    for (s, &[i, j]) in lattice.springs().iter().enumerate() {
        let (p, q) = (
            lattice.positions()[i as usize],
            lattice.positions()[j as usize],
        );
        let crosses = side(a, b, p) * side(a, b, q) < 0.0 && side(p, q, a) * side(p, q, b) < 0.0;
        if crosses {
            alive[s] = false;
        }
    }
}

/// A `w`×`h` grid at spacing 1 and all its springs alive.
fn grid(w: usize, h: usize) -> (Lattice, Vec<bool>) {
    let lattice = Lattice::grid(w, h).build().unwrap();
    let alive = vec![true; lattice.spring_count()];
    (lattice, alive)
}

/// A horizontal crack across the whole grid through the strip of triangles between rows `r`
/// and `r + 1`.
fn row_crack(lattice: &Lattice, alive: &mut [bool], r: usize, width: usize) {
    let y = (r as f32 + 0.5) * H;
    cut(
        lattice,
        alive,
        Vec2::new(-1.0, y),
        Vec2::new(width as f32 + 1.0, y),
    );
}

/// A vertical crack at `x = c + 0.25` from height `y0` to `y1`.
fn column_crack(lattice: &Lattice, alive: &mut [bool], c: usize, y0: f32, y1: f32) {
    let x = c as f32 + 0.25;
    cut(lattice, alive, Vec2::new(x, y0), Vec2::new(x, y1));
}

fn broken_triangles(lattice: &Lattice, alive: &[bool]) -> usize {
    lattice
        .triangle_springs()
        .iter()
        .filter(|s| s.iter().any(|&s| !alive[s as usize]))
        .count()
}

fn close(a: f32, b: f32, tol: f32) -> bool {
    (a - b).abs() <= tol
}

fn sorted(mut a: [f32; 3]) -> [f32; 3] {
    a.sort_by(f32::total_cmp);
    a
}

#[test]
fn a_straight_crack_splits_the_grid_into_two_cells_with_no_junction() {
    let (lattice, mut alive) = grid(20, 12);
    row_crack(&lattice, &mut alive, 4, 20);
    // The strip between rows 4 and 5: 2·19 triangles, each with two dead springs.
    assert_eq!(broken_triangles(&lattice, &alive), 38);
    let stats = CrackStats::measure(&lattice, &alive).unwrap();
    assert_eq!(stats.rim_cells, 2);
    assert_eq!(stats.cells, 0);
    assert!(stats.cell_areas.is_empty());
    assert_eq!(stats.mean_cell_area, None);
    assert_eq!(stats.mean_corners, None);
    assert!(stats.junctions.is_empty());
    assert_eq!(stats.t_share, None);
    assert_eq!(stats.specks, 0);
    assert_eq!(stats.speck_share, Some(0.0));
    // 38 of the 2·19·11 triangles.
    assert!(close(stats.total_area, 418.0 * TRIANGLE, 1e-3));
    assert!(close(stats.crack_area, 38.0 * TRIANGLE, 1e-4));
    assert!(close(stats.crack_area_fraction, 1.0 / 11.0, 1e-6));
    assert!(close(
        stats.rim_cell_area + stats.crack_area,
        stats.total_area,
        1e-3
    ));
    // One straight piece, from the first triangle's centroid to the last's. Row 4 is even, so
    // the strip's first triangle points up (centroid h/3 above row 4) and its last down (2h/3
    // above): the piece rises h/3 over 18.5 spacings, 0.9°, in the first bin.
    assert!(close(
        stats.crack_length,
        (18.5f32.powi(2) + (H / 3.0).powi(2)).sqrt(),
        1e-4
    ));
    let mut expected = [0.0; 18];
    expected[0] = 1.0;
    assert_eq!(stats.orientation_histogram, expected);
    assert_eq!(stats.orientation_max_over_min, None);
}

#[test]
fn a_crack_ending_on_another_is_one_t_junction_of_90_90_180() {
    let (lattice, mut alive) = grid(21, 14);
    row_crack(&lattice, &mut alive, 6, 21);
    // The stem starts inside the strip (whose springs are all dead already) and runs to the
    // top.
    column_crack(&lattice, &mut alive, 10, 6.75 * H, 20.0 * H);
    let stats = CrackStats::measure(&lattice, &alive).unwrap();
    assert_eq!(stats.junctions.len(), 1, "{:?}", stats.junctions);
    let j = &stats.junctions[0];
    println!("T: {j:?}");
    assert_eq!(j.kind, JunctionKind::T);
    let [a, b, c] = sorted(j.angles);
    assert!(
        close(a, 90.0, 6.0) && close(b, 90.0, 6.0) && close(c, 180.0, 6.0),
        "{j:?}"
    );
    assert!(close(j.angles.iter().sum(), 360.0, 1e-3));
    // At the stem's foot, on the crack's upper edge.
    assert!(
        close(j.position.x, 10.0, 1.0) && close(j.position.y, 6.5 * H, H),
        "{j:?}"
    );
    assert_eq!(stats.t_share, Some(1.0));
    assert_eq!((stats.rim_cells, stats.cells), (3, 0));
    // The pieces run along x (bins 0 and 17) and along y (bins 8 and 9) only.
    let h = &stats.orientation_histogram;
    let along = h[0] + h[17] + h[8] + h[9];
    assert!(close(along, 1.0, 1e-5), "{h:?}");
    assert!(h[8] + h[9] > 0.2 && h[0] + h[17] > 0.5, "{h:?}");
}

#[test]
fn three_cracks_at_120_degrees_are_one_y_junction() {
    let (lattice, mut alive) = grid(24, 24);
    // The centroid of the upward triangle of column 11 in the strip above row 10 (an even
    // row: corners (11, 10), (12, 10) and (11.5, 11)); the three lattice directions through
    // it cross its three edges and then run between lines of points.
    let g = Vec2::new(11.5, (10.0 + 1.0 / 3.0) * H);
    for deg in [0.0f32, 120.0, 240.0] {
        let d = Vec2::from_angle(deg.to_radians());
        cut(&lattice, &mut alive, g, g + 40.0 * d);
    }
    let stats = CrackStats::measure(&lattice, &alive).unwrap();
    assert_eq!(stats.junctions.len(), 1, "{:?}", stats.junctions);
    let j = &stats.junctions[0];
    println!("Y: {j:?}");
    assert_eq!(j.kind, JunctionKind::Y);
    for a in j.angles {
        assert!(close(a, 120.0, 5.0), "{j:?}");
    }
    assert!(j.position.distance(g) < 1e-4, "{j:?}");
    // Arms at 0°, 120° and 240°.
    let [d0, d1, d2] = j.arm_directions;
    assert!(
        (close(d0, 0.0, 5.0) || close(d0, 360.0, 5.0))
            && close(d1, 120.0, 5.0)
            && close(d2, 240.0, 5.0)
            || close(d0, 120.0, 5.0) && close(d1, 240.0, 5.0) && close(d2, 355.0, 5.0),
        "{j:?}"
    );
    assert_eq!(stats.t_share, Some(0.0));
    assert_eq!((stats.rim_cells, stats.cells), (3, 0));
    // The pieces run along the three lattice directions, 0°, 60° and 120° modulo 180°.
    let h = &stats.orientation_histogram;
    let groups = [h[17] + h[0], h[5] + h[6], h[11] + h[12]];
    assert!(close(groups.iter().sum(), 1.0, 1e-5), "{h:?}");
    assert!(groups.iter().all(|&g| g > 0.2), "{h:?}");
}

/// Three cracks along rows and three along columns, across a 31×27 grid: 16 cells, of which
/// the 4 in the middle do not touch the rim.
fn cell_grid() -> (Lattice, Vec<bool>) {
    let (lattice, mut alive) = grid(31, 27);
    for r in [6, 13, 20] {
        row_crack(&lattice, &mut alive, r, 31);
    }
    for c in [7, 15, 23] {
        column_crack(&lattice, &mut alive, c, -1.0, 27.0);
    }
    (lattice, alive)
}

#[test]
fn a_grid_of_cracks_has_four_sided_cells_with_four_neighbours() {
    let (lattice, alive) = cell_grid();
    let stats = CrackStats::measure(&lattice, &alive).unwrap();
    assert_eq!(stats.cells, 4);
    assert_eq!(stats.rim_cells, 12);
    // Each middle cell: 6 strips of rows between two row cracks, and in each strip
    // 2·8 − 2 = 14 triangles between two column cracks.
    for &area in &stats.cell_areas {
        assert!(close(area, 84.0 * TRIANGLE, 1e-3), "{:?}", stats.cell_areas);
    }
    assert_eq!(stats.cell_corners, vec![4, 4, 4, 4]);
    assert_eq!(stats.cell_neighbours, vec![4, 4, 4, 4]);
    assert_eq!(stats.mean_corners, Some(4.0));
    assert_eq!(stats.mean_neighbours, Some(4.0));
    // Each of the 9 crossings is two T-junctions side by side.
    assert_eq!(stats.junctions.len(), 18);
    assert_eq!(stats.t_share, Some(1.0));
    let sum: f32 = stats.cell_areas.iter().sum::<f32>() + stats.rim_cell_area + stats.crack_area;
    assert!(close(sum, stats.total_area, 1e-2));
}

#[test]
fn one_dead_spring_inside_a_cell_is_a_speck_of_two_triangles() {
    let (lattice, mut alive) = cell_grid();
    let layout = lattice.grid_layout().unwrap();
    // A horizontal spring in the middle of the lower-left middle cell (rows 7..13, columns
    // 8..15).
    alive[layout.horizontal(10, 11)] = false;
    let broken = broken_triangles(&lattice, &alive);
    let stats = CrackStats::measure(&lattice, &alive).unwrap();
    assert_eq!(stats.specks, 1);
    let share = stats.speck_share.unwrap();
    assert!(
        close(share, 2.0 / broken as f32, 1e-6),
        "{share} vs 2/{broken}"
    );
    // The cell is still one cell, two triangles smaller, with the same corners.
    assert_eq!(stats.cells, 4);
    let mut areas = stats.cell_areas.clone();
    areas.sort_by(f32::total_cmp);
    assert!(close(areas[0], 82.0 * TRIANGLE, 1e-3), "{areas:?}");
    assert!(close(areas[1], 84.0 * TRIANGLE, 1e-3), "{areas:?}");
    assert_eq!(stats.cell_corners, vec![4, 4, 4, 4]);
    assert_eq!(stats.junctions.len(), 18);

    // Alone on a grid, the speck is all the broken area, and no crack.
    let (lattice, mut alive) = grid(12, 12);
    alive[lattice.grid_layout().unwrap().horizontal(5, 5)] = false;
    let stats = CrackStats::measure(&lattice, &alive).unwrap();
    assert_eq!((stats.specks, stats.speck_share), (1, Some(1.0)));
    assert!(close(stats.crack_area, 2.0 * TRIANGLE, 1e-5));
    assert_eq!(stats.crack_length, 0.0);
    assert_eq!(stats.orientation_histogram, [0.0; 18]);
    assert_eq!((stats.rim_cells, stats.cells), (1, 0));
}

#[test]
fn an_intact_grid_is_one_rim_cell() {
    let (lattice, alive) = grid(8, 6);
    let stats = CrackStats::measure(&lattice, &alive).unwrap();
    assert_eq!((stats.rim_cells, stats.cells, stats.specks), (1, 0, 0));
    assert_eq!(stats.crack_area, 0.0);
    assert_eq!(stats.crack_area_fraction, 0.0);
    assert_eq!(stats.speck_share, None);
    assert!(close(stats.rim_cell_area, 70.0 * TRIANGLE, 1e-4));
    assert!(stats.junctions.is_empty());
}

#[test]
fn bad_input_is_an_error() {
    let (lattice, alive) = grid(5, 5);
    let err = CrackStats::measure(&lattice, &alive[1..]).unwrap_err();
    assert_eq!(
        err,
        AnalysisError::AliveLength {
            got: alive.len() - 1,
            expected: alive.len()
        }
    );
    assert!(err.to_string().contains("alive flags"), "{err}");
    let lattice = common::one_spring();
    let err = CrackStats::measure(&lattice, &[true]).unwrap_err();
    assert_eq!(err, AnalysisError::NoTriangles);
    assert!(err.to_string().contains("no triangles"), "{err}");
}

#[test]
fn a_simulated_pattern_gives_finite_consistent_numbers() {
    let lattice = Lattice::grid(40, 40)
        .fixed(FixedPoints::Rim)
        .build()
        .unwrap();
    let mut surface = Surface::new(lattice.clone(), common::quick(Kernel::Plain)).unwrap();
    surface.run(400);
    assert!(surface.springs().broken > 0);
    let stats = CrackStats::measure(&lattice, &surface.springs().alive).unwrap();
    let again = CrackStats::measure(&lattice, &surface.springs().alive).unwrap();
    assert_eq!(stats, again);
    assert!(stats.crack_area > 0.0 && stats.crack_area_fraction < 1.0);
    let sum: f64 = stats.cell_areas.iter().map(|&a| a as f64).sum::<f64>()
        + stats.rim_cell_area as f64
        + stats.crack_area as f64;
    assert!(
        (sum - stats.total_area as f64).abs() < 1e-3 * stats.total_area as f64,
        "{sum} vs {}",
        stats.total_area
    );
    assert!(close(stats.total_area, 2.0 * 39.0 * 39.0 * TRIANGLE, 0.1));
    assert_eq!(stats.cell_areas.len(), stats.cells);
    assert_eq!(stats.cell_corners.len(), stats.cells);
    for j in &stats.junctions {
        assert!(j.angles.iter().all(|a| a.is_finite() && *a >= 0.0), "{j:?}");
        assert!(close(j.angles.iter().sum(), 360.0, 1e-2), "{j:?}");
    }
    if stats.crack_length > 0.0 {
        let total: f32 = stats.orientation_histogram.iter().sum();
        assert!(close(total, 1.0, 1e-4));
    }
    for share in [stats.t_share, stats.speck_share].into_iter().flatten() {
        assert!((0.0..=1.0).contains(&share));
    }
    for mean in [
        stats.mean_cell_area,
        stats.mean_corners,
        stats.mean_neighbours,
    ]
    .into_iter()
    .flatten()
    {
        assert!(mean.is_finite());
    }
    println!(
        "40×40 quick, 400 steps: {} broken springs, {} cells, {} rim cells, {} junctions, t_share {:?}, speck_share {:?}",
        surface.springs().broken,
        stats.cells,
        stats.rim_cells,
        stats.junctions.len(),
        stats.t_share,
        stats.speck_share
    );
}
