//! The memory limit on a lattice's simulation state and the fallible allocation of that state.

use bevy::math::Vec2;
use bevy_mudcrack::model::{
    PointArrays, SpringArrays, Surface, SurfaceError, default_max_lattice_bytes, state_bytes,
};
use bevy_mudcrack::{Lattice, LatticeError, SimParams};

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

#[test]
fn the_estimate_covers_what_a_surface_allocates() {
    let lattice = Lattice::grid(30, 20).build().unwrap();
    let surface = Surface::new(lattice.clone(), SimParams::default()).unwrap();
    fn bytes<T>(v: &[T]) -> u64 {
        std::mem::size_of_val(v) as u64
    }
    let (p, s) = (&surface.points, &surface.springs);
    let lattice_arrays = bytes(lattice.positions())
        + bytes(lattice.fixed())
        + bytes(lattice.springs())
        + bytes(lattice.initial_lengths())
        + bytes(lattice.triangles())
        + bytes(lattice.triangle_springs());
    let point_arrays = bytes(&p.positions)
        + bytes(&p.velocities)
        + bytes(&p.forces)
        + bytes(&p.masses)
        + bytes(&p.fixed);
    let spring_arrays = bytes(&s.ends)
        + bytes(&s.rest_lengths)
        + bytes(&s.initial_lengths)
        + bytes(&s.target_lengths)
        + bytes(&s.stiffness)
        + bytes(&s.breaking_strain)
        + bytes(&s.alive);
    // The step's second position buffer (the fast kernel's next positions).
    let workspace = 8 * lattice.point_count() as u64;
    let counted = lattice_arrays + point_arrays + spring_arrays + workspace;
    let estimate = lattice.state_bytes();
    assert!(estimate >= counted, "{estimate} < {counted}");
    // The rest is the fast kernel's per-row and per-column scratch.
    assert!(
        estimate - counted <= 512 * 30 + 8 * 20,
        "{estimate} vs {counted}"
    );
}

#[test]
fn the_fallible_constructors_give_the_same_state_bit_for_bit() {
    let lattice = Lattice::grid(17, 9).spacing(0.3).build().unwrap();
    let params = SimParams {
        seed: 1234,
        ..Default::default()
    };
    let points = PointArrays::try_from_lattice(&lattice, 0.7).unwrap();
    assert_eq!(points, PointArrays::from_lattice(&lattice, 0.7));
    let springs = SpringArrays::try_from_lattice(&lattice, &params).unwrap();
    let plain = SpringArrays::from_lattice(&lattice, &params);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&springs.stiffness), bits(&plain.stiffness));
    assert_eq!(bits(&springs.breaking_strain), bits(&plain.breaking_strain));
    assert_eq!(springs, plain);
    // The draws are those of the seed: another seed gives other springs.
    let other = SpringArrays::try_from_lattice(
        &lattice,
        &SimParams {
            seed: 1235,
            ..params
        },
    )
    .unwrap();
    assert_ne!(bits(&other.stiffness), bits(&plain.stiffness));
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
    assert_eq!(surface.points, fresh.points);
    assert_eq!(surface.springs, fresh.springs);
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
