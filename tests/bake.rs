//! The bake (`bevy_mudcrack::bake`) on hand-made states with known answers: one broken spring,
//! a straight crack, a periodic crack across the wrap edge; the settings' and inputs' errors;
//! the seam of a tileable bake; the mask against the broken triangles of a simulated surface;
//! and (feature `bake`) the PNG files.

mod common;

use bevy::math::{Rect, Vec2};
use bevy_mudcrack::Lattice;
use bevy_mudcrack::bake::{
    BakeError, BakeInput, BakeSettings, BreakTimes, CrackMaps, CrackOpening, bake,
};
use bevy_mudcrack::model::{Kernel, Surface};

/// A square lattice of `n`×`m` points at integer coordinates, each unit square split by its
/// diagonal from lower left to upper right into a lower and an upper triangle, numbered square
/// by square, row by row (lower first). With `periodic`, the springs and triangles wrap around
/// (point `(n, j)` is `(0, j)`, and so on), so the lattice tiles with period `(n, m)`.
struct Squares {
    n: usize,
    m: usize,
    lattice: Lattice,
}

impl Squares {
    fn new(n: usize, m: usize, periodic: bool) -> Self {
        let id = |i: usize, j: usize| ((j % m) * n + (i % n)) as u32;
        let positions = (0..n * m)
            .map(|k| Vec2::new((k % n) as f32, (k / n) as f32))
            .collect();
        let (squares_x, squares_y) = if periodic { (n, m) } else { (n - 1, m - 1) };
        let mut springs = Vec::new();
        for j in 0..m {
            for i in 0..n {
                if i < squares_x {
                    springs.push([id(i, j), id(i + 1, j)]);
                }
                if j < squares_y {
                    springs.push([id(i, j), id(i, j + 1)]);
                }
                if i < squares_x && j < squares_y {
                    springs.push([id(i, j), id(i + 1, j + 1)]);
                }
            }
        }
        let mut triangles = Vec::new();
        for j in 0..squares_y {
            for i in 0..squares_x {
                triangles.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
                triangles.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
            }
        }
        let lattice = Lattice::from_parts(positions, vec![false; n * m], springs, triangles)
            .expect("a valid square lattice");
        Self { n, m, lattice }
    }

    /// Index of the spring between points `(a.0, a.1)` and `(b.0, b.1)` (coordinates mod the
    /// size).
    fn spring(&self, a: (usize, usize), b: (usize, usize)) -> usize {
        let id = |(i, j): (usize, usize)| ((j % self.m) * self.n + (i % self.n)) as u32;
        let (a, b) = (id(a), id(b));
        self.lattice
            .springs()
            .iter()
            .position(|&[p, q]| (p, q) == (a, b) || (p, q) == (b, a))
            .expect("a spring between the two points")
    }

    /// Kills the springs that cross the column of squares `i..i+1`: its horizontal springs and
    /// diagonals, so every triangle of that column is broken and the vertical springs on both
    /// sides stay alive.
    fn cut_column(&self, alive: &mut [bool], i: usize) {
        let rows = if self.periodic() { self.m } else { self.m - 1 };
        for j in 0..self.m {
            alive[self.spring((i, j), (i + 1, j))] = false;
        }
        for j in 0..rows {
            alive[self.spring((i, j), (i + 1, j + 1))] = false;
        }
    }

    fn periodic(&self) -> bool {
        self.lattice.spring_count() == 3 * self.n * self.m
    }
}

/// Settings for `w`×`h` pixels over `region`, with the default profile.
fn settings(w: u32, h: u32, region: Option<Rect>) -> BakeSettings {
    BakeSettings {
        width: w,
        height: h,
        region,
        ..BakeSettings::default()
    }
}

/// Column `x` of a map of width `w`.
fn column<T: Copy>(map: &[T], w: u32, x: u32) -> Vec<T> {
    map.iter()
        .skip(x as usize)
        .step_by(w as usize)
        .copied()
        .collect()
}

#[test]
fn one_broken_spring_opens_its_two_triangles() {
    let lattice = Lattice::grid(12, 12).build().unwrap();
    let layout = lattice.grid_layout().unwrap();
    let mut alive = vec![true; lattice.spring_count()];
    // An interior diagonal: both its triangles are in the lattice.
    let spring = layout.diagonal(5, 5);
    alive[spring] = false;
    let input = BakeInput {
        lattice: &lattice,
        positions: lattice.positions(),
        alive: &alive,
        break_times: None,
        period: None,
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    let maps = bake(&input, &settings(512, 512, None)).unwrap();
    let triangle = 3f64.sqrt() / 4.0;
    assert!(
        (maps.broken_area - 2.0 * triangle).abs() < 1e-5,
        "{}",
        maps.broken_area
    );
    let area = maps.crack_area();
    assert!(
        (area - 2.0 * triangle).abs() < 0.01 * 2.0 * triangle,
        "crack area {area}, expected {}",
        2.0 * triangle
    );
    // The rest of the cell is one cell, joined around the hole.
    assert_eq!(maps.cell_count, 1);
    assert!(maps.cells.iter().all(|&c| c <= 1));
    // The crack is the only place at distance 0 and its pixels have no cell.
    let crack_pixels = maps.distance.iter().filter(|&&d| d == 0.0).count();
    let pixel = maps.pixel_size();
    let expected = 2.0 * triangle / (pixel.x * pixel.y) as f64;
    assert!(
        (crack_pixels as f64 - expected).abs() < 0.03 * expected,
        "{crack_pixels} crack pixels, about {expected} expected"
    );
}

/// The straight crack: a 5×5 square lattice cut along the column of squares 2..3, the right
/// side moved 1 to the right, so the crack is the band x ∈ [2, 4] and the cells are
/// x ∈ [0, 2] and [4, 5]; 10×8 pixels of 0.5 over [0, 5]×[0, 4].
fn straight_crack() -> (Squares, Vec<bool>, Vec<Vec2>, Vec<f32>) {
    let sq = Squares::new(5, 5, false);
    let mut alive = vec![true; sq.lattice.spring_count()];
    sq.cut_column(&mut alive, 2);
    let positions: Vec<Vec2> = sq
        .lattice
        .positions()
        .iter()
        .map(|&p| if p.x >= 3.0 { p + Vec2::X } else { p })
        .collect();
    // Every cut spring broke at t = 3, but the bottom horizontal one at t = 1.
    let mut times: Vec<f32> = alive
        .iter()
        .map(|&a| if a { f32::INFINITY } else { 3.0 })
        .collect();
    times[sq.spring((2, 0), (3, 0))] = 1.0;
    (sq, alive, positions, times)
}

/// The straight crack's maps, 10×8 pixels over [0, 5]×[0, 4].
fn bake_straight_crack(
    sq: &Squares,
    alive: &[bool],
    positions: &[Vec2],
    times: Option<&[f32]>,
) -> CrackMaps {
    let input = BakeInput {
        lattice: &sq.lattice,
        positions,
        alive,
        break_times: times,
        period: None,
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    bake(
        &input,
        &settings(10, 8, Some(Rect::new(0.0, 0.0, 5.0, 4.0))),
    )
    .unwrap()
}

#[test]
fn a_straight_crack_is_exactly_its_band() {
    let (sq, alive, positions, times) = straight_crack();
    let region = Rect::new(0.0, 0.0, 5.0, 4.0);
    let maps = bake_straight_crack(&sq, &alive, &positions, Some(&times));
    assert_eq!(maps.region, region);
    let w = maps.width;
    // Mask: exactly the band's four columns, with no anti-aliasing blur (its edges lie on
    // pixel edges).
    for y in 0..8 {
        let row: Vec<f32> = (0..w).map(|x| maps.crack[(y * w + x) as usize]).collect();
        assert_eq!(row, [0., 0., 0., 0., 1., 1., 1., 1., 0., 0.], "row {y}");
        let cell: Vec<f32> = (0..w)
            .map(|x| maps.cell_coverage[(y * w + x) as usize])
            .collect();
        assert_eq!(cell, [1., 1., 1., 1., 0., 0., 0., 0., 1., 1.], "row {y}");
    }
    // Two cells, the left one first (it holds triangle 0).
    assert_eq!(maps.cell_count, 2);
    for y in 0..8 {
        let row: Vec<u32> = (0..w).map(|x| maps.cells[(y * w + x) as usize]).collect();
        assert_eq!(row, [1, 1, 1, 1, 0, 0, 0, 0, 2, 2], "row {y}");
    }
    // Distance from pixel centres 0.25, 0.75, … to the nearest crack centre (2.25 or 3.75).
    for y in 0..8 {
        let row: Vec<f32> = (0..w)
            .map(|x| maps.distance[(y * w + x) as usize])
            .collect();
        assert_eq!(
            row,
            [2.0, 1.5, 1.0, 0.5, 0., 0., 0., 0., 0.5, 1.0],
            "row {y}"
        );
    }
    assert_eq!(maps.max_distance(), 2.0);
    // Height: the floor at 0, cells at 1 + 0.25·exp(−d).
    let cell_at = |d: f32| 1.0 + 0.25 * (-d).exp();
    let row: Vec<f32> = (0..w).map(|x| maps.heights[x as usize]).collect();
    let expected = [2.0, 1.5, 1.0, 0.5, 0., 0., 0., 0., 0.5, 1.0]
        .map(|d: f32| if d == 0.0 { 0.0 } else { cell_at(d) });
    assert_eq!(row, expected);
    assert_eq!(maps.height_scale, 1.25);
    // Normals: flat (128, 128, 255) on the floor; elsewhere they lean away from the higher
    // side (the rim curls up towards the crack), and no pixel tilts in y.
    assert_eq!(maps.normals[5], [128, 128, 255]);
    assert!(maps.normals.iter().all(|n| n[1] == 128));
    assert!(maps.normals[0][0] < 128, "{:?}", maps.normals[0]);
    let [r, g, _] = maps.normals[3];
    assert!(r > 128 && g == 128, "{:?}", maps.normals[3]);
    let [r, g, _] = maps.normals[8];
    assert!(r < 128 && g == 128, "{:?}", maps.normals[8]);
    // Break times: the bottom row of squares (image rows 6 and 7) holds the spring that broke
    // at t = 1, in its lower triangle only; cells are never.
    let times = maps.break_time.as_ref().unwrap();
    assert_eq!(maps.last_break_time, Some(3.0));
    assert_eq!(column(times, w, 0), vec![f32::INFINITY; 8]);
    for x in 4..8 {
        let col = column(times, w, x);
        assert_eq!(&col[..6], &[3.0; 6], "column {x}");
        assert!(col[6..].iter().all(|&t| t == 1.0 || t == 3.0), "{col:?}");
    }
    // The lower triangle of square (2, 0) after the move: (2,0), (4,0), (4,1). Pixel (7, 7)
    // (centre (3.75, 0.25)) is inside it, pixel (4, 6) (centre (2.25, 0.75)) is not.
    assert_eq!(times[(7 * w + 7) as usize], 1.0);
    assert_eq!(times[(6 * w + 4) as usize], 3.0);
}

#[test]
fn a_straight_crack_opens_along_its_middle_first_then_widens() {
    let (sq, alive, positions, times) = straight_crack();
    let maps = bake_straight_crack(&sq, &alive, &positions, Some(&times));
    // Crack columns 4..=7 (centres 2.25 … 3.75) lie 0.5, 1, 1, 0.5 from the nearest cell
    // centre (1.75 or 4.25): the middle two open at the break, the edges after the widening.
    let depth = maps.distance_to_cells().unwrap();
    assert_eq!(&depth[..10], &[0., 0., 0., 0., 0.5, 1.0, 1.0, 0.5, 0., 0.]);
    let opening = CrackOpening::from_maps(&maps).unwrap();
    assert_eq!(opening.last_break, 3.0);
    let w = maps.width as usize;
    for y in 0..6 {
        let row: Vec<[f32; 2]> = opening.pixels[y * w..(y + 1) * w].to_vec();
        let z = [0.0, 0.0];
        assert_eq!(
            row,
            [
                z,
                z,
                z,
                z,
                [3.0, 0.5],
                [3.0, 0.0],
                [3.0, 0.0],
                [3.0, 0.5],
                z,
                z
            ],
            "row {y}"
        );
        let open_at =
            |t: f32| -> Vec<bool> { (4..8).map(|x| opening.is_open(y * w + x, t, 2.0)).collect() };
        assert_eq!(open_at(2.9), [false; 4]);
        assert_eq!(open_at(3.5), [false, true, true, false]);
        assert_eq!(open_at(4.0), [true; 4]);
    }
    // The spring that broke at t = 1 opens its part of the bottom rows first.
    assert_eq!(opening.pixels[7 * w + 7][0], 1.0);
    // Without break times every crack pixel opens at 0, widening alone orders them.
    let maps = bake_straight_crack(&sq, &alive, &positions, None);
    let opening = CrackOpening::from_maps(&maps).unwrap();
    assert_eq!(opening.last_break, 0.0);
    assert_eq!(opening.pixels[5], [0.0, 0.0]);
    assert_eq!(opening.pixels[4], [0.0, 0.5]);
}

#[test]
fn cell_ids_follow_the_lowest_triangle_index() {
    // Cut two columns of squares: three cells, numbered left to right (triangle order).
    let sq = Squares::new(7, 3, false);
    let mut alive = vec![true; sq.lattice.spring_count()];
    sq.cut_column(&mut alive, 1);
    sq.cut_column(&mut alive, 4);
    let input = BakeInput {
        lattice: &sq.lattice,
        positions: sq.lattice.positions(),
        alive: &alive,
        break_times: None,
        period: None,
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    let maps = bake(&input, &settings(12, 4, None)).unwrap();
    assert_eq!(maps.cell_count, 3);
    let row: Vec<u32> = (0..12).map(|x| maps.cells[x]).collect();
    assert_eq!(row, [1, 1, 0, 0, 2, 2, 2, 2, 0, 0, 3, 3]);
}

/// A 4×4 periodic square lattice shifted right by ½, cut along the column of squares that
/// crosses the wrap edge: the crack is x ∈ [3.5, 4) ∪ [0, 0.5) of the period [0, 4)².
fn periodic_crack() -> (Squares, Vec<bool>, Vec<Vec2>) {
    let sq = Squares::new(4, 4, true);
    let mut alive = vec![true; sq.lattice.spring_count()];
    sq.cut_column(&mut alive, 3);
    let positions = sq
        .lattice
        .positions()
        .iter()
        .map(|&p| p + Vec2::new(0.5, 0.0))
        .collect();
    (sq, alive, positions)
}

/// [`periodic_crack`] baked with `settings`, repeating every `period` (`None`: an open lattice).
fn bake_periodic_crack(
    period: Option<Vec2>,
    settings: &BakeSettings,
) -> Result<CrackMaps, BakeError> {
    let (squares, alive, positions) = periodic_crack();
    let input = BakeInput {
        lattice: &squares.lattice,
        positions: &positions,
        alive: &alive,
        break_times: None,
        period,
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    bake(&input, settings)
}

#[test]
fn a_periodic_crack_crosses_the_wrap_edge() {
    let (sq, alive, positions) = periodic_crack();
    let input = BakeInput {
        lattice: &sq.lattice,
        positions: &positions,
        alive: &alive,
        break_times: None,
        period: Some(Vec2::splat(4.0)),
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    let maps = bake(&input, &settings(8, 8, None)).unwrap();
    assert_eq!(maps.region, Rect::new(0.0, 0.0, 4.0, 4.0));
    let w = maps.width;
    for y in 0..8 {
        let row: Vec<f32> = (0..w).map(|x| maps.crack[(y * w + x) as usize]).collect();
        assert_eq!(row, [1., 0., 0., 0., 0., 0., 0., 1.], "row {y}");
        let cells: Vec<u32> = (0..w).map(|x| maps.cells[(y * w + x) as usize]).collect();
        assert_eq!(cells, [0, 1, 1, 1, 1, 1, 1, 0], "row {y}");
        // Distances wrap: column 1 is 0.5 from column 0, column 4 is 1.5 from column 7.
        let d: Vec<f32> = (0..w)
            .map(|x| maps.distance[(y * w + x) as usize])
            .collect();
        assert_eq!(d, [0., 0.5, 1.0, 1.5, 1.5, 1.0, 0.5, 0.], "row {y}");
    }
    // One cell, joined to itself across the top and bottom edges.
    assert_eq!(maps.cell_count, 1);
    // Every broken triangle once: the column of 8 unit half-squares.
    assert!(
        (maps.broken_area - 4.0).abs() < 1e-6,
        "{}",
        maps.broken_area
    );
    assert!((maps.crack_area() - 4.0).abs() < 1e-6);
    // The same state without its period is drawn as the raw positions: the wrapping
    // triangles then stretch across the whole lattice instead.
    let flat = BakeInput {
        period: None,
        ..input
    };
    let flat_maps = bake(&flat, &settings(8, 8, Some(maps.region))).unwrap();
    assert_ne!(flat_maps.crack, maps.crack);
}

/// Mean absolute difference of `map` between columns `a` and `b`.
fn column_step(maps: &CrackMaps, map: &[f32], a: u32, b: u32) -> f64 {
    let (ca, cb) = (column(map, maps.width, a), column(map, maps.width, b));
    ca.iter()
        .zip(&cb)
        .map(|(p, q)| (p - q).abs() as f64)
        .sum::<f64>()
        / ca.len() as f64
}

/// Mean absolute difference of `map` between rows `a` and `b`.
fn row_step(maps: &CrackMaps, map: &[f32], a: u32, b: u32) -> f64 {
    let w = maps.width as usize;
    let (ra, rb) = (&map[a as usize * w..][..w], &map[b as usize * w..][..w]);
    ra.iter()
        .zip(rb)
        .map(|(p, q)| (p - q).abs() as f64)
        .sum::<f64>()
        / w as f64
}

#[test]
fn a_tileable_bake_has_no_seam() {
    // A 16×16 periodic lattice, moved by a smooth periodic field and cut across both wrap
    // edges, along a column and a row of squares.
    let sq = Squares::new(16, 16, true);
    let mut alive = vec![true; sq.lattice.spring_count()];
    sq.cut_column(&mut alive, 15);
    for i in 0..16 {
        alive[sq.spring((i, 15), (i, 16))] = false;
        alive[sq.spring((i, 15), (i + 1, 16))] = false;
    }
    let tau = std::f32::consts::TAU;
    let positions: Vec<Vec2> = sq
        .lattice
        .positions()
        .iter()
        .map(|&p| {
            p + Vec2::splat(0.5)
                + 0.3 * Vec2::new((tau * p.y / 16.0).sin(), (tau * p.x / 16.0).cos())
        })
        .collect();
    let input = BakeInput {
        lattice: &sq.lattice,
        positions: &positions,
        alive: &alive,
        break_times: None,
        period: Some(Vec2::splat(16.0)),
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    let maps = bake(&input, &settings(128, 128, None)).unwrap();
    assert_eq!(maps.cell_count, 1);
    let (w, h) = (maps.width, maps.height);
    for map in [&maps.heights, &maps.crack, &maps.distance] {
        let wrap = column_step(&maps, map, w - 1, 0);
        let interior = (0..w - 1)
            .map(|x| column_step(&maps, map, x, x + 1))
            .fold(0.0, f64::max);
        assert!(
            wrap <= interior,
            "columns: wrap {wrap} > interior {interior}"
        );
        let wrap = row_step(&maps, map, h - 1, 0);
        let interior = (0..h - 1)
            .map(|y| row_step(&maps, map, y, y + 1))
            .fold(0.0, f64::max);
        assert!(wrap <= interior, "rows: wrap {wrap} > interior {interior}");
    }
    // The crack crosses both edges: both edge columns and rows hold crack.
    assert!(column(&maps.crack, w, 0).iter().any(|&c| c > 0.0));
    assert!(maps.crack[..w as usize].iter().any(|&c| c > 0.0));
    // Baked over the period shifted by half of it, the maps are the same maps rotated by half
    // their size (up to the last bit of a coordinate at a few samples).
    let shifted = Rect::new(8.0, 8.0, 24.0, 24.0);
    let moved = bake(&input, &settings(128, 128, Some(shifted))).unwrap();
    let mut differ = 0;
    for y in 0..h {
        for x in 0..w {
            // Shifting the region up by 8 moves the image rows down by 64.
            let a = maps.crack[(((y + 64) % h) * w + (x + 64) % w) as usize];
            let b = moved.crack[(y * w + x) as usize];
            if (a - b).abs() > 1.0 / 16.0 + 1e-6 {
                differ += 1;
            }
        }
    }
    assert_eq!(differ, 0, "pixels that differ by more than one sample");
}

#[test]
fn bad_settings_and_inputs_are_refused_by_name() {
    let (sq, alive, positions, times) = straight_crack();
    let input = BakeInput {
        lattice: &sq.lattice,
        positions: &positions,
        alive: &alive,
        break_times: Some(&times),
        period: None,
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    let ok = settings(16, 16, None);
    let err = |s: BakeSettings| bake(&input, &s).unwrap_err();
    assert_eq!(
        err(settings(0, 16, None)),
        BakeError::Size {
            width: 0,
            height: 16
        }
    );
    assert_eq!(
        err(settings(16, 8193, None)),
        BakeError::Size {
            width: 16,
            height: 8193
        }
    );
    assert_eq!(
        err(BakeSettings {
            supersampling: 5,
            ..ok.clone()
        }),
        BakeError::Supersampling(5)
    );
    assert_eq!(
        err(BakeSettings {
            supersampling: 0,
            ..ok.clone()
        }),
        BakeError::Supersampling(0)
    );
    let e = err(BakeSettings {
        curl: f32::NAN,
        ..ok.clone()
    });
    assert!(
        matches!(e, BakeError::BadSetting { name: "curl", .. }),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("curl = NaN is invalid"), "{e}");
    for roughness in [f32::NAN, -0.1, 0.5] {
        let e = err(BakeSettings {
            edge_roughness: roughness,
            ..ok.clone()
        });
        assert!(
            matches!(
                e,
                BakeError::BadSetting {
                    name: "edge_roughness",
                    ..
                }
            ),
            "{e:?}"
        );
    }
    let e = err(BakeSettings {
        cell_height: -1.0,
        ..ok.clone()
    });
    assert!(
        matches!(
            e,
            BakeError::BadSetting {
                name: "cell_height",
                ..
            }
        ),
        "{e:?}"
    );
    let e = err(BakeSettings {
        curl_width: 0.0,
        ..ok.clone()
    });
    assert!(
        matches!(
            e,
            BakeError::BadSetting {
                name: "curl_width",
                ..
            }
        ),
        "{e:?}"
    );
    let flat = Rect::new(0.0, 0.0, 5.0, 0.0);
    assert_eq!(
        err(BakeSettings {
            region: Some(flat),
            ..ok.clone()
        }),
        BakeError::BadRegion(flat)
    );
    // Inputs.
    let short = &alive[1..];
    let e = bake(
        &BakeInput {
            alive: short,
            ..input
        },
        &ok,
    )
    .unwrap_err();
    assert_eq!(
        e,
        BakeError::Length {
            what: "alive flags",
            got: alive.len() - 1,
            expected: alive.len()
        }
    );
    let mut nan = positions.clone();
    nan[7].y = f32::NAN;
    let e = bake(
        &BakeInput {
            positions: &nan,
            ..input
        },
        &ok,
    )
    .unwrap_err();
    assert_eq!(e, BakeError::NonFinitePosition { point: 7 });
    for material in [f32::NAN, -0.5, f32::INFINITY] {
        let e = bake(&input.with_material(material), &ok).unwrap_err();
        assert!(matches!(e, BakeError::BadMaterial(_)), "{e:?}");
        assert!(e.to_string().contains("mud's length"), "{e}");
    }
    let mut bad_times = times.clone();
    bad_times[2] = -1.0;
    let e = bake(
        &BakeInput {
            break_times: Some(&bad_times),
            ..input
        },
        &ok,
    )
    .unwrap_err();
    assert_eq!(
        e,
        BakeError::BadBreakTime {
            spring: 2,
            time: -1.0
        }
    );
    let e = bake(&input.with_period(Vec2::new(4.0, f32::INFINITY)), &ok).unwrap_err();
    assert_eq!(e, BakeError::BadPeriod(Vec2::new(4.0, f32::INFINITY)));
    // Errors are std errors with a message.
    let boxed: Box<dyn std::error::Error> = Box::new(BakeError::Supersampling(9));
    assert!(boxed.to_string().contains("supersampling = 9"));
}

#[test]
fn break_times_record_each_spring_once_at_the_clock_of_its_step() {
    let lattice = Lattice::grid(20, 20).build().unwrap();
    let mut surface = Surface::new(lattice, common::quick(Kernel::Fast)).unwrap();
    let mut times = BreakTimes::new(surface.springs().len());
    assert_eq!(times.last(), None);
    let mut first_break = None;
    for _ in 0..400 {
        surface.step();
        times.record(&surface);
        if first_break.is_none() && !surface.last_breaks().is_empty() {
            first_break = Some((surface.time as f32, surface.last_breaks().to_vec()));
        }
    }
    let (t0, springs) = first_break.expect("the quick parameters crack a 20×20 patch");
    for s in springs {
        assert_eq!(times.as_slice()[s as usize], t0);
    }
    for (t, &alive) in times.as_slice().iter().zip(&surface.springs().alive) {
        assert_eq!(t.is_finite(), !alive);
        if t.is_finite() {
            assert!(*t >= t0 && *t <= surface.time as f32);
        }
    }
    assert!(times.last().unwrap() <= surface.time as f32);
}

#[test]
fn the_mask_covers_the_broken_triangles_of_a_simulated_surface() {
    let lattice = Lattice::grid(40, 40).build().unwrap();
    let mut surface = Surface::new(lattice, common::quick(Kernel::Fast)).unwrap();
    let mut times = BreakTimes::new(surface.springs().len());
    for _ in 0..600 {
        surface.step();
        times.record(&surface);
    }
    assert!(surface.springs().broken > 0);
    let input = BakeInput::from_surface(&surface).with_break_times(times.as_slice());
    // Drawn as whole triangles (the plates keep none of a broken spring), the mask is the broken
    // triangles.
    let whole = bake(&input.with_material(0.0), &BakeSettings::square(512)).unwrap();
    let (mask, triangles) = (whole.crack_area(), whole.broken_area);
    assert!(
        (mask - triangles).abs() <= 0.1 * triangles,
        "mask {mask}, broken triangles {triangles}"
    );
    // As the live layer draws them, the plates keep their share of each broken spring: only
    // the gaps the cracks opened are left, less than the broken triangles and most of them here
    // (the seed model's cracks open wide).
    assert!(
        input.material > 0.5 && input.material < 1.0,
        "{}",
        input.material
    );
    let maps = bake(&input, &BakeSettings::square(512)).unwrap();
    let gaps = maps.crack_area();
    assert!(
        gaps < 0.95 * mask && gaps > 0.3 * mask,
        "gaps {gaps}, whole triangles {mask}"
    );
    assert!(maps.cell_count >= 2, "{} cells", maps.cell_count);
    // Every crack pixel has a break time no later than the last break, every cell pixel none.
    let last = maps.last_break_time.unwrap();
    let map = maps.break_time.as_ref().unwrap();
    for (i, &t) in map.iter().enumerate() {
        if maps.cells[i] != 0 {
            assert_eq!(t, f32::INFINITY);
        } else if t.is_finite() {
            assert!(t <= last && maps.distance[i] == 0.0);
        }
    }
    // Deterministic: the same state bakes to the same maps.
    assert_eq!(bake(&input, &BakeSettings::square(512)).unwrap(), maps);
}

#[cfg(feature = "bake")]
mod files {
    use super::*;
    use bevy_mudcrack::bake::write::{NEVER, cell_color, write_maps};

    #[test]
    fn the_straight_crack_is_written_as_pngs_that_read_back() {
        let (sq, alive, positions, times) = straight_crack();
        let input = BakeInput {
            lattice: &sq.lattice,
            positions: &positions,
            alive: &alive,
            break_times: Some(&times),
            period: None,
            // Whole triangles: the plates keep none of a broken spring.
            material: 0.0,
        };
        let region = Rect::new(0.0, 0.0, 5.0, 4.0);
        let maps = bake(&input, &settings(10, 8, Some(region))).unwrap();
        let dir = std::env::temp_dir().join(format!("mudcrack-bake-{}", std::process::id()));
        let written = write_maps(&maps, &dir).unwrap();
        let names: Vec<&str> = written.iter().map(|w| w.name).collect();
        assert_eq!(
            names,
            [
                "mask",
                "height",
                "normal",
                "cells",
                "cell_ids",
                "distance",
                "break_time"
            ]
        );
        for w in &written {
            assert_eq!(w.bytes, std::fs::metadata(&w.path).unwrap().len());
        }
        let open = |name: &str| image::open(dir.join(format!("{name}.png"))).unwrap();
        let mask = open("mask").into_luma8();
        assert_eq!(mask.dimensions(), (10, 8));
        let row: Vec<u8> = (0..10).map(|x| mask.get_pixel(x, 3).0[0]).collect();
        assert_eq!(row, [0, 0, 0, 0, 255, 255, 255, 255, 0, 0]);
        let ids = open("cell_ids").into_luma16();
        let row: Vec<u16> = (0..10).map(|x| ids.get_pixel(x, 0).0[0]).collect();
        assert_eq!(row, [1, 1, 1, 1, 0, 0, 0, 0, 2, 2]);
        let height = open("height").into_luma16();
        // The cell at distance 2: (1 + 0.25·e^−2) / 1.25 of full scale.
        let expected = ((1.0 + 0.25 * (-2.0f32).exp()) / 1.25 * 65535.0).round() as u16;
        assert_eq!(height.get_pixel(0, 0).0[0], expected);
        assert_eq!(height.get_pixel(5, 0).0[0], 0);
        let distance = open("distance").into_luma16();
        let row: Vec<u16> = (0..10).map(|x| distance.get_pixel(x, 0).0[0]).collect();
        assert_eq!(row, [65535, 49151, 32768, 16384, 0, 0, 0, 0, 16384, 32768]);
        let time = open("break_time").into_luma16();
        assert_eq!(time.get_pixel(0, 0).0[0], NEVER);
        assert_eq!(time.get_pixel(5, 0).0[0], NEVER - 1);
        assert_eq!(
            time.get_pixel(7, 7).0[0],
            ((NEVER - 1) as f32 / 3.0).round() as u16
        );
        let normal = open("normal").into_rgb8();
        assert_eq!(normal.get_pixel(5, 0).0, [128, 128, 255]);
        assert_eq!(normal.get_pixel(0, 0).0, maps.normals[0]);
        let cells = open("cells").into_rgb8();
        assert_eq!(cells.get_pixel(0, 0).0, cell_color(1));
        assert_eq!(cells.get_pixel(5, 0).0, [0, 0, 0]);
        assert_ne!(cell_color(1), cell_color(2));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

/// A periodic lattice baked over a region far from the origin, 2²⁵ periods away, where an
/// `f32` counter of periods stops counting (`k + 1 == k` past 2²⁴): the bake finishes. (What it
/// draws there is not checked: `f32` coordinates that far out are 16 units apart, so the
/// region is 4 periods wide, the narrowest with a width there.)
#[test]
fn a_tileable_bake_far_from_the_origin_finishes() {
    let maps = common::within(60, "the bake", || {
        // 2²⁷ is 2²⁵ periods of 4.
        let x = (1u32 << 27) as f32;
        let far = Rect::new(x, 0.0, x + 16.0, 4.0);
        bake_periodic_crack(Some(Vec2::splat(4.0)), &settings(16, 16, Some(far)))
    });
    let maps = maps.expect("a region 4×1 periods is baked");
    assert_eq!((maps.width, maps.height), (16, 16));
}

/// A region that spans more periods than `BakeSettings::max_copies` allows is refused before
/// anything is drawn, naming the setting, rather than drawing every triangle 2⁵⁰ times.
#[test]
fn a_tileable_bake_over_too_many_periods_is_refused_by_name() {
    let result = common::within(60, "the bake", || {
        let huge = Rect::new(
            0.0,
            0.0,
            8.0 * (1u32 << 25) as f32,
            8.0 * (1u32 << 25) as f32,
        );
        bake_periodic_crack(Some(Vec2::splat(4.0)), &settings(16, 16, Some(huge))).map(|_| ())
    });
    let e = result.expect_err("too many copies");
    assert!(e.to_string().contains("max_copies"), "{e}");
}

/// Maps edited after the bake (their fields are public) whose lengths no longer fit their size
/// are refused by what reads them pixel by pixel, instead of indexing out of range.
#[test]
fn edited_maps_are_refused_not_read_out_of_range() {
    let maps = bake_periodic_crack(Some(Vec2::splat(4.0)), &settings(16, 16, None)).unwrap();
    assert!(CrackOpening::from_maps(&maps).is_ok());
    let mut short = maps.clone();
    short.crack.truncate(100);
    assert!(
        CrackOpening::from_maps(&short).is_err(),
        "a short crack mask"
    );
    let mut short = maps.clone();
    short.cells.truncate(100);
    assert!(short.distance_to_cells().is_err(), "a short cell map");
    let mut wide = maps.clone();
    wide.width = 17;
    assert!(
        CrackOpening::from_maps(&wide).is_err(),
        "a width the maps do not have"
    );
    #[cfg(feature = "bake")]
    {
        let dir = std::env::temp_dir().join(format!("mudcrack-edited-{}", std::process::id()));
        let written = bevy_mudcrack::bake::write::write_maps(&wide, &dir);
        assert!(written.is_err(), "maps of the wrong size are not written");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// A bake that would allocate more than its memory limit is refused before allocating, naming
/// the limit, and so is a `max_copies` of 0; the estimate grows with the pixels, not with the
/// supersampling.
#[test]
fn a_bake_over_its_memory_limit_is_refused_by_name() {
    let (squares, alive, positions) = periodic_crack();
    let input = BakeInput {
        lattice: &squares.lattice,
        positions: &positions,
        alive: &alive,
        break_times: None,
        period: None,
        // Whole triangles: the plates keep none of a broken spring.
        material: 0.0,
    };
    let small = settings(64, 64, None);
    let needed = small.bytes_needed(&input);
    assert!(needed >= 64 * 64 * 40, "{needed} bytes for 64² pixels");
    let big = settings(128, 128, None);
    assert!(big.bytes_needed(&input) > 3 * needed);
    let coarse = BakeSettings {
        supersampling: 1,
        ..small.clone()
    };
    assert_eq!(coarse.bytes_needed(&input), needed);
    let limited = BakeSettings {
        max_bytes: Some(needed - 1),
        ..small.clone()
    };
    let e = bake(&input, &limited).unwrap_err();
    assert_eq!(
        e,
        BakeError::OverMemoryLimit {
            width: 64,
            height: 64,
            triangles: squares.lattice.triangles().len(),
            bytes: needed,
            limit: needed - 1,
        }
    );
    assert!(e.to_string().contains("max_bytes"), "{e}");
    let enough = BakeSettings {
        max_bytes: Some(needed),
        ..small.clone()
    };
    assert!(bake(&input, &enough).is_ok());
    // The largest maps with the default limit: refused or baked, never an abort; here only the
    // estimate is compared, as baking 8192² takes a while.
    let largest = settings(8192, 8192, None);
    assert!(largest.bytes_needed(&input) > 8192 * 8192 * 40);
    let none = BakeSettings {
        max_copies: 0,
        ..small
    };
    let e = bake(&input, &none).unwrap_err();
    assert!(
        matches!(
            e,
            BakeError::BadSetting {
                name: "max_copies",
                ..
            }
        ),
        "{e}"
    );
}

/// Regions whose size or pixel size `f32` cannot hold are refused by name: one whose width
/// overflows to infinity (its pixels would be infinitely wide and the distances NaN), and one
/// so small that a pixel's width rounds to 0 (the distance transform would divide by it).
#[test]
fn regions_whose_pixels_f32_cannot_hold_are_refused() {
    for period in [None, Some(Vec2::new(4.0, 4.0))] {
        let huge = Rect::new(-3e38, -3e38, 3e38, 3e38);
        let tiny = Rect::new(0.0, 0.0, 1e-44, 1e-44);
        for region in [huge, tiny] {
            let result = common::within(60, "the bake", move || {
                bake_periodic_crack(period, &settings(64, 64, Some(region))).map(|m| m.distance)
            });
            match result {
                Err(BakeError::BadRegion(r)) => assert_eq!(r, region),
                Err(e) => panic!("{region:?}, period {period:?}: {e}"),
                Ok(distance) => panic!(
                    "{region:?}, period {period:?} was baked (NaN distances: {})",
                    distance.iter().any(|d| d.is_nan())
                ),
            }
        }
    }
}
