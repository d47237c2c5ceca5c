//! Shaped and jittered lattices: masks that remove points, polygons with holes, alpha masks,
//! and seeded jitter.

mod common;

use bevy::math::{Rect, Vec2};
use bevy_mudcrack::model::{AlphaMask, Kernel, MAX_JITTER, Polygon};
use bevy_mudcrack::{FixedPoints, Lattice, LatticeError, Surface};
use common::quick;

/// Each kept point of `shaped` is a point of `full` at the same position, inside `inside`.
fn kept_points_are_the_grids(shaped: &Lattice, full: &Lattice, inside: impl Fn(Vec2) -> bool) {
    for p in shaped.positions() {
        assert!(inside(*p), "{p} is outside the shape");
        assert!(full.positions().contains(p), "{p} is not a grid point");
    }
}

#[test]
fn a_disc_keeps_the_points_inside_it_and_fixes_its_own_rim() {
    let full = Lattice::grid(30, 30).build().unwrap();
    let centre = full.bounds().center();
    let inside = |p: Vec2| p.distance(centre) <= 11.0;
    let disc = Lattice::grid(30, 30).build_masked(inside).unwrap();
    kept_points_are_the_grids(&disc, &full, inside);
    let expected = full.positions().iter().filter(|&&p| inside(p)).count();
    assert_eq!(
        disc.point_count(),
        expected,
        "every grid point inside is kept"
    );
    assert!(
        disc.grid_layout().is_none(),
        "a shaped lattice is not a grid"
    );
    // Every spring and triangle joins kept points, at the grid's spacing.
    for (&[a, b], &l) in disc.springs().iter().zip(disc.initial_lengths()) {
        let (pa, pb) = (disc.positions()[a as usize], disc.positions()[b as usize]);
        assert!((pa.distance(pb) - 1.0).abs() < 1e-5 && (l - 1.0).abs() < 1e-5);
    }
    assert!(!disc.triangles().is_empty());
    // The rim is the disc's boundary: fixed points are those with fewer than six springs, and
    // they all lie near the circle.
    let mut degree = vec![0; disc.point_count()];
    for &[a, b] in disc.springs() {
        degree[a as usize] += 1;
        degree[b as usize] += 1;
    }
    for (i, (&fixed, &d)) in disc.fixed().iter().zip(&degree).enumerate() {
        assert_eq!(fixed, d < 6, "point {i}");
        if fixed {
            assert!(disc.positions()[i].distance(centre) > 9.5);
        }
    }
    // A free boundary: nothing fixed.
    let free = Lattice::grid(30, 30)
        .fixed(FixedPoints::None)
        .build_masked(inside)
        .unwrap();
    assert!(free.fixed().iter().all(|f| !f));
}

#[test]
fn only_the_shapes_points_are_stepped() {
    let full = Lattice::grid(24, 24).build().unwrap();
    let centre = full.bounds().center();
    let disc = Lattice::grid(24, 24)
        .build_masked(|p| p.distance(centre) <= 9.0)
        .unwrap();
    let mut surface = Surface::new(disc.clone(), quick(Kernel::Fast)).unwrap();
    assert_eq!(surface.points().positions.len(), disc.point_count());
    assert_eq!(surface.springs().len(), disc.spring_count());
    surface.run(400);
    assert!(surface.springs().broken > 0, "the disc cracks");
    assert!(surface.points().positions.iter().all(|p| p.is_finite()));
    // The fixed rim stayed where it was.
    for (i, &fixed) in disc.fixed().iter().enumerate() {
        if fixed {
            assert_eq!(surface.points().positions[i], disc.positions()[i]);
        }
    }
}

#[test]
fn a_polygon_with_a_hole_keeps_the_ring_between_them() {
    let square = |c: Vec2, r: f32| {
        vec![
            c + Vec2::new(-r, -r),
            c + Vec2::new(r, -r),
            c + Vec2::new(r, r),
            c + Vec2::new(-r, r),
        ]
    };
    let centre = Vec2::new(10.0, 8.0);
    let polygon = Polygon::new(square(centre, 7.0))
        .unwrap()
        .with_hole(square(centre, 3.0))
        .unwrap();
    assert!(polygon.contains(centre + Vec2::new(5.0, 0.0)));
    assert!(!polygon.contains(centre), "the hole");
    assert!(!polygon.contains(centre + Vec2::new(8.0, 0.0)), "outside");
    let full = Lattice::grid(22, 20).build().unwrap();
    let ring = Lattice::grid(22, 20).build_in_polygon(&polygon).unwrap();
    kept_points_are_the_grids(&ring, &full, |p| polygon.contains(p));
    assert!(
        ring.positions()
            .iter()
            .all(|p| (*p - centre).abs().max_element() >= 3.0 - 1e-4),
        "no point inside the hole (its edge may keep some)"
    );
}

#[test]
fn an_alpha_mask_keeps_the_opaque_half() {
    // 4×2 pixels: the left half opaque, the right half clear.
    let alpha = vec![255, 255, 0, 0, 255, 255, 0, 0];
    let mask = AlphaMask::new(4, 2, alpha, 128).unwrap();
    let builder = Lattice::grid(20, 12);
    let area = builder.grid_rect();
    let half = area.min.x + area.width() / 2.0;
    let lattice = builder.build_in_alpha(&mask).unwrap();
    assert!(lattice.positions().iter().all(|p| p.x <= half + 1e-4));
    let full = Lattice::grid(20, 12).build().unwrap();
    let left = full.positions().iter().filter(|p| p.x < half).count();
    assert_eq!(lattice.point_count(), left);
    assert!(!mask.covers(Rect::new(0.0, 0.0, 1.0, 1.0), Vec2::new(2.0, 0.5)));
}

#[test]
fn bad_shapes_and_jitter_are_refused_with_a_reason() {
    let err = Polygon::new(vec![Vec2::ZERO, Vec2::X]).unwrap_err();
    assert!(err.to_string().contains("at least 3"), "{err}");
    let err = Polygon::new(vec![Vec2::ZERO, Vec2::X, Vec2::NAN]).unwrap_err();
    assert!(err.to_string().contains("not finite"), "{err}");
    let err = AlphaMask::new(3, 3, vec![0; 8], 1).unwrap_err();
    assert!(err.to_string().contains("needs 9 values, got 8"), "{err}");
    let err = Lattice::grid(10, 10).build_masked(|_| false).unwrap_err();
    assert!(matches!(err, LatticeError::BadShape { .. }), "{err}");
    for bad in [0.5, -0.1, f32::NAN, f32::INFINITY] {
        let err = Lattice::grid(5, 5).jitter(bad, 1).build().unwrap_err();
        assert!(matches!(err, LatticeError::BadJitter(_)), "{bad}: {err}");
        assert!(err.to_string().contains("jitter"), "{err}");
    }
    assert!(Lattice::grid(5, 5).jitter(MAX_JITTER, 1).build().is_ok());
}

#[test]
fn jitter_is_seeded_bounded_and_keeps_the_grid() {
    let plain = Lattice::grid(40, 30).spacing(0.5).build().unwrap();
    let a = Lattice::grid(40, 30).spacing(0.5).jitter(0.3, 7);
    let (a, again) = (a.clone().build().unwrap(), a.build().unwrap());
    assert_eq!(a, again, "the same seed gives the same lattice");
    let other = Lattice::grid(40, 30)
        .spacing(0.5)
        .jitter(0.3, 8)
        .build()
        .unwrap();
    assert_ne!(a.positions(), other.positions());
    assert_eq!(
        a.grid_layout(),
        plain.grid_layout(),
        "the grid's topology stays"
    );
    assert_eq!(a.springs(), plain.springs());
    assert_eq!(a.grid_spec(), Some((0.5, 0.3, 7)));
    let offsets: Vec<f32> = (a.positions().iter().zip(plain.positions()))
        .map(|(p, q)| p.distance(*q))
        .collect();
    assert!(offsets.iter().all(|&d| d <= 0.3 * 0.5 + 1e-6));
    // Uniform in a disc of radius R: mean distance 2R/3.
    let mean = offsets.iter().sum::<f32>() / offsets.len() as f32;
    assert!((mean - 0.1).abs() < 0.01, "mean offset {mean}");
    for (&[p, q], &l) in a.springs().iter().zip(a.initial_lengths()) {
        assert_eq!(
            l,
            a.positions()[p as usize].distance(a.positions()[q as usize])
        );
    }
}

#[test]
fn a_jittered_grid_runs_the_fast_kernel_as_the_plain_one_does_before_the_first_break() {
    let lattice = Lattice::grid(20, 16).jitter(0.4, 3).build().unwrap();
    let mut fast = Surface::new(lattice.clone(), quick(Kernel::Fast)).unwrap();
    let mut plain = Surface::new(lattice, quick(Kernel::Plain)).unwrap();
    let mut compared = 0;
    for _ in 0..400 {
        fast.step();
        plain.step();
        if fast.springs().broken > 0 || plain.springs().broken > 0 {
            break;
        }
        compared += 1;
        for (f, p) in fast
            .points()
            .positions
            .iter()
            .zip(&plain.points().positions)
        {
            assert!(f.distance(*p) < 1e-4, "{f} against {p}");
        }
    }
    assert!(compared > 10, "{compared} steps before the first break");
    // It keeps going without NaN after the breaks.
    fast.run(200);
    assert!(fast.springs().broken > 0);
    assert!(fast.points().positions.iter().all(|p| p.is_finite()));
}

#[cfg(feature = "serialize")]
#[test]
fn a_jittered_grid_survives_a_snapshot() {
    use bevy_mudcrack::SurfaceSnapshot;
    let lattice = Lattice::grid(12, 9).jitter(0.25, 11).build().unwrap();
    let mut surface = Surface::new(lattice.clone(), quick(Kernel::Fast)).unwrap();
    surface.run(50);
    let bytes = surface.snapshot().to_bytes();
    let mut loaded = Surface::from_snapshot(SurfaceSnapshot::from_bytes(&bytes).unwrap()).unwrap();
    assert_eq!(**loaded.lattice(), lattice);
    surface.run(50);
    loaded.run(50);
    assert_eq!(surface.points().positions, loaded.points().positions);
}

#[cfg(feature = "image")]
#[test]
fn an_alpha_mask_reads_an_images_alpha() {
    // 2×1 pixels: opaque left, clear right; a grey image without alpha is opaque everywhere.
    let mut rgba = image::RgbaImage::new(2, 1);
    rgba.put_pixel(0, 0, image::Rgba([10, 20, 30, 255]));
    rgba.put_pixel(1, 0, image::Rgba([10, 20, 30, 0]));
    let mask = AlphaMask::from_image(&image::DynamicImage::ImageRgba8(rgba), 128).unwrap();
    assert_eq!(mask, AlphaMask::new(2, 1, vec![255, 0], 128).unwrap());
    let grey = image::DynamicImage::ImageLuma8(image::GrayImage::new(3, 2));
    let opaque = AlphaMask::from_image(&grey, 128).unwrap();
    assert_eq!(opaque, AlphaMask::new(3, 2, vec![255; 6], 128).unwrap());
}

#[cfg(feature = "image")]
#[path = "../fuzz/harness/pictures.rs"]
mod pictures;

#[cfg(feature = "image")]
#[test]
fn a_picture_is_checked_against_the_memory_limit_before_it_is_allocated() {
    let png = pictures::png(6, 4);
    let mask = AlphaMask::from_png(&png, 100).unwrap();
    let decoded = image::load_from_memory(&png).unwrap();
    assert_eq!(mask, AlphaMask::from_image(&decoded, 100).unwrap());
    // A header claiming 60000×60000 pixels (14 GB of RGBA) over 96 bytes of data: refused
    // by the limit before the decoder allocates for it.
    let lying = pictures::with_claimed_size(&png, 60_000, 60_000);
    let e = AlphaMask::from_png_with_limit(&lying, 100, 1 << 20).unwrap_err();
    assert!(e.to_string().contains("memory limit"), "{e}");
    // Within the limit but cut short: the decoder's error.
    let short = pictures::with_claimed_size(&png, 60, 40);
    let e = AlphaMask::from_png(&short, 100).unwrap_err();
    assert!(e.to_string().contains("PNG"), "{e}");
    // A decoded picture larger than the mask limit.
    let e = AlphaMask::from_image_with_limit(&decoded, 100, 23).unwrap_err();
    assert!(e.to_string().contains("memory limit"), "{e}");
    assert!(AlphaMask::from_image_with_limit(&decoded, 100, 24).is_ok());
    assert!(AlphaMask::from_png(b"not a picture", 100).is_err());
}
