//! The grid lattice's layout and the validation of custom meshes.

use bevy::math::Vec2;
use bevy_mudcrack::model::default_max_lattice_bytes;
use bevy_mudcrack::{FixedPoints, Lattice, LatticeError};

fn expected_springs(w: usize, h: usize) -> usize {
    (w - 1) * h + w * (h - 1) + (w - 1) * (h - 1)
}

#[test]
fn spring_count_matches_the_formula() {
    for (w, h) in [(1, 1), (1, 5), (5, 1), (2, 2), (3, 7), (10, 10), (17, 4)] {
        let lattice = Lattice::grid(w, h).build().unwrap();
        assert_eq!(lattice.point_count(), w * h);
        assert_eq!(lattice.spring_count(), expected_springs(w, h), "{w}×{h}");
        assert_eq!(
            Lattice::grid_spring_count(w, h),
            Some(expected_springs(w, h))
        );
        assert_eq!(lattice.triangles().len(), 2 * (w - 1) * (h - 1));
    }
}

#[test]
fn every_spring_is_as_long_as_the_spacing() {
    for spacing in [1.0f32, 0.25, 3.5] {
        let lattice = Lattice::grid(12, 9).spacing(spacing).build().unwrap();
        let p = lattice.positions();
        for &[a, b] in lattice.springs() {
            let l = p[a as usize].distance(p[b as usize]);
            assert!(
                (l - spacing).abs() <= 1e-6 * spacing * 12.0,
                "{l} vs {spacing}"
            );
        }
    }
}

#[test]
fn odd_rows_are_shifted_by_half_the_spacing() {
    let lattice = Lattice::grid(4, 3).spacing(2.0).build().unwrap();
    let p = lattice.positions();
    assert_eq!(p[0], Vec2::new(0.0, 0.0));
    assert_eq!(p[1], Vec2::new(2.0, 0.0));
    assert_eq!(p[4].x, 1.0, "row 1 starts half a spacing to the right");
    assert_eq!(p[8].x, 0.0, "row 2 is not shifted");
    assert!(
        (p[4].y - 3f32.sqrt()).abs() < 1e-6,
        "rows are √3/2 spacings apart"
    );
}

#[test]
fn the_diagonal_flips_direction_every_row() {
    let lattice = Lattice::grid(3, 3).build().unwrap();
    let has = |a: u32, b: u32| {
        lattice
            .springs()
            .iter()
            .any(|&s| s == [a, b] || s == [b, a])
    };
    // Row 0 → 1: (1,0)–(0,1), i.e. points 1 and 3; not (0,0)–(1,1).
    assert!(has(1, 3) && !has(0, 4));
    // Row 1 → 2: (0,1)–(1,2), i.e. points 3 and 7; not (1,1)–(0,2).
    assert!(has(3, 7) && !has(4, 6));
}

#[test]
fn interior_points_have_six_neighbours() {
    let (w, h) = (9, 8);
    let lattice = Lattice::grid(w, h).build().unwrap();
    let mut degree = vec![0; w * h];
    for &[a, b] in lattice.springs() {
        degree[a as usize] += 1;
        degree[b as usize] += 1;
    }
    for r in 0..h {
        for c in 0..w {
            let d = degree[r * w + c];
            if c > 0 && r > 0 && c < w - 1 && r < h - 1 {
                assert_eq!(d, 6, "interior point ({c}, {r})");
            } else {
                assert!((2..6).contains(&d), "rim point ({c}, {r}) has {d}");
            }
        }
    }
}

#[test]
fn fixed_point_choices() {
    let rim = Lattice::grid(5, 4).build().unwrap();
    let fixed = rim.fixed().iter().filter(|&&f| f).count();
    assert_eq!(fixed, 2 * 5 + 2 * 4 - 4);
    assert!(!rim.fixed()[5 + 1] && rim.fixed()[0] && rim.fixed()[19]);

    let none = Lattice::grid(5, 4)
        .fixed(FixedPoints::None)
        .build()
        .unwrap();
    assert!(none.fixed().iter().all(|&f| !f));

    let mut mask = vec![false; 20];
    mask[7] = true;
    let own = Lattice::grid(5, 4)
        .fixed(FixedPoints::Mask(mask.clone()))
        .build()
        .unwrap();
    assert_eq!(own.fixed(), &mask[..]);

    let err = Lattice::grid(5, 4)
        .fixed(FixedPoints::Mask(vec![true; 3]))
        .build()
        .unwrap_err();
    assert_eq!(
        err,
        LatticeError::MaskLength {
            got: 3,
            expected: 20
        }
    );
}

#[test]
fn bad_grids_are_rejected() {
    assert!(matches!(
        Lattice::grid(0, 5).build(),
        Err(LatticeError::EmptyGrid { .. })
    ));
    for s in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        let err = Lattice::grid(3, 3).spacing(s).build().unwrap_err();
        assert!(err.to_string().contains("spacing"), "{err}");
    }
}

#[test]
fn a_lattice_too_large_for_memory_is_refused_before_allocating() {
    let err = Lattice::grid(1 << 20, 1 << 20).build().unwrap_err();
    let LatticeError::TooLarge { bytes, .. } = err else {
        panic!("expected TooLarge, got {err:?}");
    };
    assert!(bytes > default_max_lattice_bytes());
    let text = err.to_string();
    assert!(
        text.contains(&bytes.to_string()) && text.contains("bytes"),
        "{text}"
    );
    // Overflowing counts too.
    assert!(matches!(
        Lattice::grid(usize::MAX, 3).build(),
        Err(LatticeError::TooLarge { .. })
    ));
}

fn square() -> (Vec<Vec2>, Vec<bool>) {
    let p = vec![
        Vec2::new(0.0, 0.0),
        Vec2::new(1.0, 0.0),
        Vec2::new(1.0, 1.0),
        Vec2::new(0.0, 1.0),
    ];
    (p, vec![true, false, false, false])
}

#[test]
fn custom_mesh_is_accepted_and_keeps_its_parts() {
    let (p, f) = square();
    let springs = vec![[0, 1], [1, 2], [2, 3], [3, 0], [0, 2]];
    let lattice = Lattice::from_parts(p.clone(), f, springs.clone(), vec![[0, 1, 2]]).unwrap();
    assert_eq!(lattice.positions(), &p[..]);
    assert_eq!(lattice.springs(), &springs[..]);
    assert_eq!(lattice.triangle_springs(), &[[0, 1, 4]]);
}

#[test]
fn custom_mesh_errors_name_the_problem() {
    let (p, f) = square();
    let check = |springs: Vec<[u32; 2]>, expected: LatticeError, words: &str| {
        let err = Lattice::from_parts(p.clone(), f.clone(), springs, vec![]).unwrap_err();
        assert_eq!(err, expected);
        assert!(err.to_string().contains(words), "{err}");
    };
    check(
        vec![[0, 1], [1, 9]],
        LatticeError::IndexOutOfRange {
            spring: 1,
            point: 9,
            points: 4,
        },
        "point 9",
    );
    check(
        vec![[2, 2]],
        LatticeError::SelfSpring {
            spring: 0,
            point: 2,
        },
        "itself",
    );
    check(
        vec![[0, 1], [1, 2], [1, 0]],
        LatticeError::DuplicateSpring {
            first: 0,
            second: 2,
        },
        "same pair",
    );

    let mut coincident = p.clone();
    coincident[3] = coincident[1];
    let err = Lattice::from_parts(coincident, f.clone(), vec![[0, 1]], vec![]).unwrap_err();
    assert_eq!(err, LatticeError::CoincidentPoints { a: 1, b: 3 });

    let mut nan = p.clone();
    nan[2].x = f32::NAN;
    let err = Lattice::from_parts(nan, f.clone(), vec![[0, 1]], vec![]).unwrap_err();
    assert_eq!(err, LatticeError::NonFinitePoint { point: 2 });

    let err = Lattice::from_parts(p.clone(), vec![true], vec![], vec![]).unwrap_err();
    assert!(matches!(err, LatticeError::MaskLength { .. }));

    let err = Lattice::from_parts(p.clone(), f.clone(), vec![[0, 1]], vec![[0, 1, 2]]).unwrap_err();
    assert_eq!(err, LatticeError::BadTriangle { triangle: 0 });
}

#[test]
fn zero_length_spring_is_rejected() {
    // Two points at the same place with a spring: refused as coincident points first; with the
    // coincidence check passed (distinct points) a zero-length spring cannot exist, so the
    // spring check is reached only through a point at -0.0 vs 0.0.
    let p = vec![Vec2::new(0.0, 0.0), Vec2::new(-0.0, 0.0)];
    let err = Lattice::from_parts(p, vec![false, false], vec![[0, 1]], vec![]).unwrap_err();
    assert!(
        matches!(
            err,
            LatticeError::CoincidentPoints { .. } | LatticeError::ZeroLengthSpring { .. }
        ),
        "{err:?}"
    );
}

#[test]
fn a_grid_spans_w_minus_a_half_by_h_minus_one_rows() {
    let (w, h, a) = (10usize, 6usize, 0.5f32);
    let lattice = Lattice::grid(w, h).spacing(a).build().unwrap();
    let bounds = lattice.bounds();
    assert_eq!(bounds.min, Vec2::ZERO);
    let expected = Vec2::new((w as f32 - 0.5) * a, (h - 1) as f32 * a * 3f32.sqrt() / 2.0);
    assert!(
        (bounds.max - expected).abs().max_element() < 1e-5,
        "{:?} against {expected:?}",
        bounds.max
    );
}
