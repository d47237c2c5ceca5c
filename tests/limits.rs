//! The memory limit on a lattice's simulation state and the fallible allocation of that state.

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::model::fast::Sequential;
use bevy_mudcrack::model::{
    Kernel, PointArrays, Scheme, SpringArrays, Substeps, Surface, SurfaceError,
    default_max_lattice_bytes, state_bytes,
};
use bevy_mudcrack::{Lattice, LatticeError, SimParams, ValueRange};
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// The error of a lattice over its limit, with the bytes it needs and the limit.
fn over_limit(err: &LatticeError) -> (u64, u64) {
    match err {
        LatticeError::OverMemoryLimit { bytes, limit, .. } => (*bytes, *limit),
        other => panic!("expected OverMemoryLimit, got {other:?}"),
    }
}

#[test]
fn a_grid_just_under_its_limit_builds_and_one_byte_less_refuses() {
    let builder = Lattice::grid(50, 40).spacing(0.1);
    let need = builder.estimated_bytes().unwrap();
    let lattice = builder.clone().max_bytes(need).build().unwrap();
    assert_eq!(lattice.state_bytes(), need);
    assert_eq!(lattice.point_count(), 2000);

    let err = builder.max_bytes(need - 1).build().unwrap_err();
    assert_eq!(over_limit(&err), (need, need - 1));
    let text = err.to_string();
    assert!(
        text.contains(&format!("{need} bytes")) && text.contains(&format!("{} bytes", need - 1)),
        "the message gives the bytes needed and the limit: {text}"
    );
    assert!(
        text.contains("max_bytes"),
        "it says how to raise it: {text}"
    );
}

#[test]
fn a_limit_of_zero_refuses_even_one_point() {
    let err = Lattice::grid(1, 1).max_bytes(0).build().unwrap_err();
    let (bytes, limit) = over_limit(&err);
    assert_eq!(limit, 0);
    assert_eq!(bytes, state_bytes(1, 0, 0, Some((1, 1))).unwrap());
    assert!(err.to_string().contains(&format!("{bytes} bytes")), "{err}");
}

#[test]
fn the_default_limit_refuses_a_grid_far_larger_than_memory_before_allocating() {
    // 30 000² points: 32-bit indices would do, but the state would need about 195 GB.
    let builder = Lattice::grid(30_000, 30_000);
    let need = builder.estimated_bytes().unwrap();
    assert!(need > 190_000_000_000, "{need}");
    let err = builder.build().unwrap_err();
    assert_eq!(over_limit(&err), (need, default_max_lattice_bytes()));
}

#[test]
fn the_default_limit_is_a_quarter_of_the_machine_memory_or_4_gib() {
    let limit = default_max_lattice_bytes();
    let total_kib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        let line = m.lines().find(|l| l.starts_with("MemTotal:"))?.to_owned();
        line.split_whitespace().nth(1)?.parse::<u64>().ok()
    });
    match total_kib {
        // A cgroup limit may lower it.
        Some(kib) if cfg!(target_os = "linux") => {
            assert!(limit > 0 && limit <= kib * 1024 / 4, "{limit} vs {kib} KiB")
        }
        _ => assert_eq!(limit, 4 << 30),
    }
}

/// Positions, fixed flags, springs and triangles for [`Lattice::from_parts`].
type Parts = (Vec<Vec2>, Vec<bool>, Vec<[u32; 2]>, Vec<[u32; 3]>);

/// One triangle of three points and three springs.
fn triangle_parts() -> Parts {
    (
        vec![Vec2::ZERO, Vec2::X, Vec2::Y],
        vec![true, false, false],
        vec![[0, 1], [1, 2], [2, 0]],
        vec![[0, 1, 2]],
    )
}

#[test]
fn from_parts_applies_the_limit_too() {
    let need = state_bytes(3, 3, 1, None).unwrap();
    let (p, f, s, t) = triangle_parts();
    let lattice = Lattice::from_parts_with_limit(p, f, s, t, need).unwrap();
    assert_eq!(lattice.state_bytes(), need);

    let (p, f, s, t) = triangle_parts();
    let err = Lattice::from_parts_with_limit(p, f, s, t, need - 1).unwrap_err();
    assert_eq!(over_limit(&err), (need, need - 1));
    assert!(err.to_string().contains(&format!("{need} bytes")), "{err}");

    // The plain constructor uses the default limit, far above three points.
    let (p, f, s, t) = triangle_parts();
    assert_eq!(Lattice::from_parts(p, f, s, t).unwrap().state_bytes(), need);
}

/// Bytes `v` allocated (its capacity, not its length).
fn heap<T>(v: &Vec<T>) -> u64 {
    (v.capacity() * std::mem::size_of::<T>()) as u64
}

/// Bytes of the lattice's arrays.
fn lattice_bytes(lattice: &Lattice) -> u64 {
    fn bytes<T>(v: &[T]) -> u64 {
        std::mem::size_of_val(v) as u64
    }
    bytes(lattice.positions())
        + bytes(lattice.fixed())
        + bytes(lattice.springs())
        + bytes(lattice.initial_lengths())
        + bytes(lattice.triangles())
        + bytes(lattice.triangle_springs())
}

/// Bytes the surface's point and spring arrays allocated.
fn state_arrays_bytes(surface: &Surface) -> u64 {
    let (p, s) = (surface.points(), surface.springs());
    heap(&p.positions)
        + heap(&p.velocities)
        + heap(&p.forces)
        + heap(&p.masses)
        + heap(&p.fixed)
        + heap(&p.anchors)
        + heap(&p.tethered)
        + heap(&s.ends)
        + heap(&s.rest_lengths)
        + heap(&s.initial_lengths)
        + heap(&s.target_lengths)
        + heap(&s.stiffness)
        + heap(&s.breaking_strain)
        + heap(&s.alive)
}

/// Fast drying ([`common::quick`]) with `scheme`: the first springs break within a few hundred
/// steps.
fn cracking(kernel: Kernel, scheme: Scheme) -> SimParams {
    SimParams {
        scheme,
        ..common::quick(kernel)
    }
}

#[test]
fn the_estimate_covers_what_a_surface_allocates() {
    // Tall enough that what grows with the springs outweighs what the estimate rounds up per
    // column.
    let (w, h) = (30, 120);
    let disc = {
        let builder = Lattice::grid(w, h);
        let centre = builder.grid_rect().center();
        builder
            .build_masked(|p| p.distance(centre) <= 14.0)
            .unwrap()
    };
    let cases = [
        ("grid", Lattice::grid(w, h).build().unwrap(), 1),
        ("grid on 8 bands", Lattice::grid(w, h).build().unwrap(), 8),
        // Rest lengths spring by spring: the fast kernel keeps a copy of them to undo a step.
        (
            "jittered grid",
            Lattice::grid(w, h).jitter(0.2, 3).build().unwrap(),
            1,
        ),
        ("disc", disc, 2),
    ];
    for (name, lattice, bands) in cases {
        let params = cracking(Kernel::Fast, Scheme::Original);
        let mut surface = Surface::new(lattice.clone(), params).unwrap();
        // Past the first breaks, so the lists of broken springs have grown too.
        for _ in 0..400 {
            surface.step_with_bands(&Sequential, bands);
        }
        assert!(surface.springs().broken > 0, "{name}: springs broke");
        let fast = surface.fast_workspace().expect("the fast kernel ran");
        assert_eq!(fast.bands(), bands, "{name}");
        let allocated = lattice_bytes(&lattice) + state_arrays_bytes(&surface) + fast.heap_bytes();
        let estimate = lattice.state_bytes();
        assert!(estimate >= allocated, "{name}: {estimate} < {allocated}");
        // No more than the room the estimate gives the fast kernel's scratch: per column and
        // row for up to 8 bands, and a copy of the rest lengths.
        let room = 512 * w as u64 + 8 * h as u64 + (8 << 11) + 4 * lattice.spring_count() as u64;
        assert!(
            estimate - allocated <= room,
            "{name}: {estimate} vs {allocated}"
        );
    }
}

#[test]
fn the_other_schemes_workspace_stays_within_the_bytes_per_point_documented() {
    // `state_bytes` leaves the other schemes' workspace out and gives its size per point.
    let lattice = Lattice::grid(30, 20).build().unwrap();
    let exact = Scheme::Exact {
        damping_per_second: 2.0,
    };
    let quasistatic = Scheme::Quasistatic { tolerance: 1e-4 };
    for (scheme, substeps, documented) in [
        (Scheme::Original, Substeps::Auto, 90),
        (exact, Substeps::Fixed(1), 90),
        (quasistatic, Substeps::Fixed(1), 300),
    ] {
        let params = SimParams {
            substeps,
            ..cracking(Kernel::Plain, scheme)
        };
        let mut surface = Surface::new(lattice.clone(), params).unwrap();
        surface.run(400);
        assert!(surface.springs().broken > 0, "{scheme:?}: springs broke");
        let bytes = surface.scheme_workspace().heap_bytes();
        let bound = documented * lattice.point_count() as u64;
        assert!(bytes > 0, "{scheme:?} allocated its workspace");
        assert!(bytes <= bound, "{scheme:?}: {bytes} > {bound}");
    }
}

#[test]
fn the_fallible_constructors_build_the_documented_state_bit_for_bit() {
    let lattice = Lattice::grid(17, 9).spacing(0.3).build().unwrap();
    let params = SimParams {
        seed: 1234,
        ..Default::default()
    };
    // The state as the docs describe it, made here without the crate's constructors: the
    // lattice's points at rest, and per spring k then ε_T drawn from a `Pcg64Mcg` seeded with
    // the seed, each `min + (max − min)·u`.
    let n = lattice.point_count();
    let expected_points = PointArrays {
        positions: lattice.positions().to_vec(),
        velocities: vec![Vec2::ZERO; n],
        forces: vec![Vec2::ZERO; n],
        masses: vec![0.7; n],
        fixed: lattice.fixed().to_vec(),
        anchors: Vec::new(),
        tethered: Vec::new(),
    };
    let mut rng = Pcg64Mcg::seed_from_u64(1234);
    let mut draw = |r: ValueRange| r.min + (r.max - r.min) * rng.random::<f32>();
    let (mut stiffness, mut breaking_strain) = (Vec::new(), Vec::new());
    for _ in 0..lattice.spring_count() {
        stiffness.push(draw(params.stiffness));
        breaking_strain.push(draw(params.breaking_strain));
    }
    let l0 = lattice.initial_lengths();
    let expected_springs = SpringArrays {
        ends: lattice.springs().to_vec(),
        rest_lengths: l0.to_vec(),
        initial_lengths: l0.to_vec(),
        target_lengths: l0.iter().map(|l| params.alpha * l).collect(),
        stiffness,
        breaking_strain,
        alive: vec![true; lattice.spring_count()],
        broken: 0,
        period: None,
    };
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let same_springs = |s: &SpringArrays, how: &str| {
        assert_eq!(s, &expected_springs, "{how}");
        for (a, b) in [
            (&s.stiffness, &expected_springs.stiffness),
            (&s.breaking_strain, &expected_springs.breaking_strain),
            (&s.target_lengths, &expected_springs.target_lengths),
        ] {
            assert_eq!(bits(a), bits(b), "{how}");
        }
    };
    let points = PointArrays::try_from_lattice(&lattice, 0.7).unwrap();
    assert_eq!(points, expected_points);
    assert_eq!(PointArrays::from_lattice(&lattice, 0.7), expected_points);
    same_springs(
        &SpringArrays::try_from_lattice(&lattice, &params).unwrap(),
        "try_from_lattice",
    );
    same_springs(
        &SpringArrays::from_lattice(&lattice, &params),
        "from_lattice",
    );
    let surface = Surface::new(
        lattice.clone(),
        SimParams {
            mass: 0.7,
            ..params.clone()
        },
    )
    .unwrap();
    assert_eq!(surface.points(), &expected_points);
    same_springs(surface.springs(), "Surface::new");
    // The draws are those of the seed: another seed gives other springs.
    let other = SpringArrays::try_from_lattice(
        &lattice,
        &SimParams {
            seed: 1235,
            ..params
        },
    )
    .unwrap();
    assert_ne!(bits(&other.stiffness), bits(&expected_springs.stiffness));
}

#[test]
fn a_reset_in_place_gives_the_state_of_a_new_surface() {
    let lattice = Lattice::grid(12, 12).spacing(0.05).build().unwrap();
    let params = SimParams {
        seed: 9,
        ..Default::default()
    };
    let mut surface = Surface::new(lattice.clone(), params.clone()).unwrap();
    surface.run(50);
    surface.try_reset(Some(10)).unwrap();
    let fresh = Surface::new(lattice, SimParams { seed: 10, ..params }).unwrap();
    assert_eq!(surface.points(), fresh.points());
    assert_eq!(surface.springs(), fresh.springs());
    assert_eq!(surface.steps, 0);
}

#[test]
fn out_of_memory_names_the_array_and_the_bytes() {
    let err = SurfaceError::OutOfMemory {
        what: "spring ends",
        bytes: 3 << 40,
    };
    let text = err.to_string();
    assert!(
        text.contains("spring ends") && text.contains(&format!("{} bytes", 3u64 << 40)),
        "{text}"
    );
}
