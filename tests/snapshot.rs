//! Save and load (feature `serialize`): every array survives the byte format bit for bit, a
//! surface loaded at step N and run M steps is the surface run N + M steps (model and plugin,
//! every scheme and kernel, a quasistatic avalanche carried over), custom meshes and masks
//! round-trip, every kind of bad file gives its own error and none panics, and parameter
//! presets load from RON and reload.

#![cfg(feature = "serialize")]

use std::time::Duration;

use bevy::asset::{AssetPlugin, AssetServer, Assets, LoadState};
use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::model::{Kernel, PointArrays, Scheme, SpringArrays, Substeps};
use bevy_mudcrack::plugin::{Sleeping, SurfaceBreaks};
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::snapshot::{
    Corruption, FORMAT_VERSION, HEADER_LEN, InvalidSnapshot, MAGIC, ParamsFileError,
};
use bevy_mudcrack::{LatticeError, Surface, ValueRange};
use proptest::prelude::*;

mod common;
use common::quick;

fn grid(w: usize, h: usize) -> Lattice {
    Lattice::grid(w, h).build().unwrap()
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn bits2(v: &[Vec2]) -> Vec<[u32; 2]> {
    v.iter().map(|p| [p.x.to_bits(), p.y.to_bits()]).collect()
}

/// Asserts that two states hold the same bits in every array.
fn assert_same_state(a: (&PointArrays, &SpringArrays), b: (&PointArrays, &SpringArrays)) {
    let ((pa, sa), (pb, sb)) = (a, b);
    let points = [
        ("positions", &pa.positions, &pb.positions),
        ("velocities", &pa.velocities, &pb.velocities),
        ("forces", &pa.forces, &pb.forces),
    ];
    for (what, x, y) in points {
        assert_eq!(bits2(x), bits2(y), "{what}");
    }
    let values = [
        ("masses", &pa.masses, &pb.masses),
        ("rest lengths", &sa.rest_lengths, &sb.rest_lengths),
        ("L0", &sa.initial_lengths, &sb.initial_lengths),
        ("αL0", &sa.target_lengths, &sb.target_lengths),
        ("stiffness", &sa.stiffness, &sb.stiffness),
        ("ε_T", &sa.breaking_strain, &sb.breaking_strain),
    ];
    for (what, x, y) in values {
        assert_eq!(bits(x), bits(y), "{what}");
    }
    assert_eq!(pa.fixed, pb.fixed, "fixed flags");
    assert_eq!(sa.ends, sb.ends, "spring ends");
    assert_eq!(sa.alive, sb.alive, "alive flags");
    assert_eq!(sa.broken, sb.broken, "broken count");
}

fn assert_same_surface(a: &Surface, b: &Surface) {
    assert_same_state((a.points(), a.springs()), (b.points(), b.springs()));
    assert_eq!(a.steps, b.steps, "steps");
    assert_eq!(a.time.to_bits(), b.time.to_bits(), "time");
}

/// Saves `surface` to bytes and loads it back.
fn reload(surface: &Surface) -> Surface {
    let bytes = surface.snapshot().to_bytes();
    Surface::from_snapshot(SurfaceSnapshot::from_bytes(&bytes).unwrap()).unwrap()
}

/// Runs `surface` `n` steps with `step`, saves and loads it, runs both `m` more steps and
/// checks that they agree bit for bit; returns the number of springs broken by the end.
fn continues_bit_for_bit(
    mut surface: Surface,
    n: u64,
    m: u64,
    step: impl Fn(&mut Surface),
) -> usize {
    for _ in 0..n {
        step(&mut surface);
    }
    let mut loaded = reload(&surface);
    assert_same_surface(&surface, &loaded);
    for _ in 0..m {
        step(&mut surface);
        step(&mut loaded);
    }
    assert_same_surface(&surface, &loaded);
    assert_eq!(surface.lattice(), loaded.lattice());
    surface.springs().broken
}

#[test]
fn every_array_survives_the_byte_format_bit_for_bit() {
    let mut surface = Surface::new(grid(24, 20), quick(Kernel::Plain)).unwrap();
    surface.run(250);
    assert!(
        surface.springs().broken > 0,
        "the test wants broken springs"
    );
    // Values a game can set, so that no array is the one the lattice or the seed gives.
    surface.stiffness_mut()[3] = 7.0;
    surface.rest_lengths_mut()[5] = 0.5;
    // Targets L0 instead of α·L0 (the initial lengths and forces cannot be set).
    surface.rewet(0.0);
    surface.masses_mut()[8] = 2.0;
    surface.fixed_mut()[30] = true;
    surface.velocities_mut()[10] = Vec2::new(-0.0, 3.0);
    let snapshot = surface.snapshot();
    let bytes = snapshot.to_bytes();
    let read = SurfaceSnapshot::from_bytes(&bytes).unwrap();
    assert_eq!(read, snapshot);
    assert_same_state(
        (read.points(), read.springs()),
        (surface.points(), surface.springs()),
    );
    assert_eq!(read.params(), surface.params());
    assert_eq!(**read.lattice(), **surface.lattice());
    assert_eq!(read.steps(), 250);
    assert_eq!(read.time().to_bits(), surface.time.to_bits());
    // And the bytes of what was read are the same bytes.
    assert_eq!(read.to_bytes(), bytes);
}

#[test]
fn the_seed_scheme_continues_bit_for_bit_on_the_plain_kernel() {
    let surface = Surface::new(grid(30, 24), quick(Kernel::Plain)).unwrap();
    let broken = continues_bit_for_bit(surface, 200, 250, Surface::step);
    assert!(broken > 0);
}

#[test]
fn the_seed_scheme_continues_bit_for_bit_on_the_fast_kernel() {
    let surface = Surface::new(grid(40, 36), quick(Kernel::Fast)).unwrap();
    let broken = continues_bit_for_bit(surface, 200, 250, Surface::step);
    assert!(broken > 0);
}

/// The exact scheme with automatic substeps: 3 substeps at first, 2 from step 15 on (as the
/// first springs break), which the cached stable step only sees at its refresh at step 64.
fn exact_auto() -> SimParams {
    SimParams {
        scheme: Scheme::Exact {
            damping_per_second: 0.5,
        },
        substeps: Substeps::Auto,
        dt: 1.5,
        alpha: 0.7,
        shrink_rate: 0.02,
        ..SimParams::default()
    }
}

#[test]
fn the_exact_scheme_with_automatic_substeps_continues_bit_for_bit() {
    // Auto substeps read the cached stable step (refreshed every 64 steps, warm-started):
    // the snapshot must carry the cache, its age and the power iteration's vector.
    let mut surface = Surface::new(grid(20, 18), exact_auto()).unwrap();
    for _ in 0..39 {
        surface.try_step().unwrap();
    }
    // The cache, made at the first step, still says 3 substeps; the state now needs 2, so a
    // surface that lost the cache would split its steps differently.
    assert_eq!(surface.try_step().unwrap().substeps, 3);
    assert_eq!(surface.stable_step().auto_substeps, 2);
    let try_step = |s: &mut Surface| {
        s.try_step().unwrap();
    };
    let broken = continues_bit_for_bit(surface, 0, 150, try_step);
    assert!(broken > 0);
}

fn quasistatic(budget: u32) -> SimParams {
    SimParams {
        scheme: Scheme::Quasistatic { tolerance: 1e-5 },
        dt: 1.0,
        alpha: 0.8,
        shrink_rate: 0.01,
        relaxation_budget: budget,
        ..SimParams::default()
    }
}

#[test]
fn a_quasistatic_avalanche_under_way_goes_on_after_loading() {
    // One relaxation per call: once springs break, a step takes many calls, and the one in
    // progress (and the solver's warm start) must survive the snapshot.
    let mut surface = Surface::new(grid(16, 14), quasistatic(1)).unwrap();
    let mut calls = 0;
    while surface.try_step().unwrap().complete {
        calls += 1;
        assert!(calls < 2000, "no avalanche");
    }
    assert!(surface.springs().broken > 0);
    let steps = surface.steps;
    let mut loaded = reload(&surface);
    assert_same_surface(&surface, &loaded);
    for _ in 0..300 {
        let a = surface.try_step().unwrap();
        let b = loaded.try_step().unwrap();
        assert_eq!(a.complete, b.complete);
    }
    assert_same_surface(&surface, &loaded);
    assert!(surface.steps > steps);
}

#[test]
fn custom_meshes_and_masked_grids_round_trip_and_continue() {
    // A hexagon around a centre, the rim fixed, with its six triangles.
    let mut positions = vec![Vec2::ZERO];
    positions.extend((0..6).map(|i| Vec2::from_angle(i as f32 * std::f32::consts::FRAC_PI_3)));
    let mut fixed = vec![true; 7];
    fixed[0] = false;
    let mut springs = Vec::new();
    let mut triangles = Vec::new();
    for i in 1..=6u32 {
        let next = i % 6 + 1;
        springs.push([0, i]);
        springs.push([i, next]);
        triangles.push([0, i, next]);
    }
    let mesh = Lattice::from_parts(positions, fixed, springs, triangles).unwrap();
    let mut params = quick(Kernel::Fast);
    params.stiffness = ValueRange::new(0.5, 3.0);
    let mut surface = Surface::new(mesh.clone(), params).unwrap();
    // Nudge the centre so something moves.
    surface.positions_mut()[0] = Vec2::new(0.1, -0.05);
    continues_bit_for_bit(surface, 30, 60, Surface::step);
    let loaded = reload(&Surface::new(mesh.clone(), quick(Kernel::Fast)).unwrap());
    assert_eq!(**loaded.lattice(), mesh);
    assert!(loaded.lattice().grid_size().is_none());
    assert_eq!(loaded.lattice().triangles(), mesh.triangles());

    // A grid with a mask of its own, and another spacing.
    let mask: Vec<bool> = (0..15 * 11).map(|i| i % 7 == 0 || i < 15).collect();
    let masked = Lattice::grid(15, 11)
        .spacing(0.25)
        .fixed(FixedPoints::Mask(mask.clone()))
        .build()
        .unwrap();
    let surface = Surface::new(masked.clone(), quick(Kernel::Fast)).unwrap();
    let loaded = reload(&surface);
    assert_eq!(**loaded.lattice(), masked);
    assert_eq!(loaded.lattice().fixed(), &mask[..]);
    assert_eq!(loaded.lattice().grid_size(), Some((15, 11)));
    continues_bit_for_bit(surface, 100, 100, Surface::step);
    // A disc cut from a grid: it keeps its rows, so it goes on on the fast kernel.
    // Unjittered, its rest lengths are all the spacing, as the grid's are.
    for jitter in [0.0, 0.1] {
        let disc = Lattice::grid(20, 20)
            .jitter(jitter, 3)
            .build_masked(|p| p.distance(Vec2::new(9.5, 8.0)) <= 7.0)
            .unwrap();
        assert!(disc.grid_rows().is_some());
        let surface = Surface::new(disc.clone(), quick(Kernel::Fast)).unwrap();
        let loaded = reload(&surface);
        assert_eq!(**loaded.lattice(), disc);
        assert_eq!(loaded.lattice().grid_rows(), disc.grid_rows());
        continues_bit_for_bit(surface, 100, 200, Surface::step);
    }
    // One point, no springs.
    let dot = Lattice::grid(1, 1).spacing(3.0).build().unwrap();
    assert_eq!(
        **reload(&Surface::new(dot.clone(), SimParams::default()).unwrap()).lattice(),
        dot
    );
}

#[test]
fn spring_values_edited_by_hand_are_kept_and_seeded_ones_are_not_stored() {
    let surface = Surface::new(grid(40, 40), SimParams::default()).unwrap();
    let seeded = surface.snapshot().to_bytes().len();
    let mut edited = surface.clone();
    edited.breaking_strain_mut()[100] = 0.2;
    let stored = edited.snapshot().to_bytes().len();
    // 8 bytes per spring for k and ε_T when they are not the seed's (give or take the few
    // bytes of the checksum and the lengths).
    let springs = edited.springs().len();
    assert!(
        stored.abs_diff(seeded + 8 * springs) < 8,
        "{seeded} {stored}"
    );
    assert_same_surface(&reload(&edited), &edited);
}

#[test]
fn a_100_by_100_snapshot_is_small() {
    let mut surface = Surface::new(grid(100, 100), quick(Kernel::Fast)).unwrap();
    let at_rest = surface.snapshot().to_bytes().len();
    eprintln!("100×100 at rest: {at_rest} bytes");
    // Positions; every velocity zero, every mass and rest length the same.
    assert!(at_rest < 86_000, "{at_rest} bytes");
    surface.run(300);
    assert!(surface.springs().broken > 0);
    let bytes = surface.snapshot().to_bytes();
    // Positions and velocities (8 bytes a point each), alive flags and the lattice's fixed
    // flags (a bit each); rest lengths shared, k and ε_T from the seed.
    eprintln!(
        "100×100 after 300 steps, {} springs broken: {} bytes",
        surface.springs().broken,
        bytes.len()
    );
    assert!(bytes.len() < 170_000, "{} bytes", bytes.len());
}

// --- errors: each kind of bad input, crafted ---

fn small_snapshot() -> Vec<u8> {
    let mut surface = Surface::new(grid(8, 8), quick(Kernel::Plain)).unwrap();
    surface.run(20);
    surface.snapshot().to_bytes()
}

/// Replaces the first occurrence of `from` in `bytes` with `to`.
fn replace_first(bytes: &mut [u8], from: &[u8], to: &[u8]) {
    let at = bytes
        .windows(from.len())
        .position(|w| w == from)
        .expect("pattern in the payload");
    bytes[at..at + to.len()].copy_from_slice(to);
}

#[test]
fn the_header_is_documented_as_written() {
    let bytes = small_snapshot();
    assert_eq!(&bytes[..8], b"MUDCRACK");
    assert_eq!(MAGIC, *b"MUDCRACK");
    assert_eq!(u16::from_le_bytes([bytes[8], bytes[9]]), FORMAT_VERSION);
    assert_eq!(FORMAT_VERSION, 3);
    assert_eq!(&bytes[10..12], &[0, 0]);
    let len = u64::from_le_bytes(bytes[12..20].try_into().unwrap());
    assert_eq!(len as usize, bytes.len() - HEADER_LEN);
    let crc = u32::from_le_bytes(bytes[20..24].try_into().unwrap());
    assert_eq!(crc, crc32fast::hash(&bytes[HEADER_LEN..]));
}

#[test]
fn bytes_that_are_not_a_snapshot_say_so() {
    for bytes in [
        &b"PNG\r\n\x1a\n and more bytes than a header"[..],
        b"{}",
        b"x",
    ] {
        assert_eq!(
            SurfaceSnapshot::from_bytes(bytes),
            Err(SnapshotError::NotASnapshot)
        );
    }
    let text = SnapshotError::NotASnapshot.to_string();
    assert!(text.contains("not a mud surface snapshot"), "{text}");
}

#[test]
fn a_truncated_file_says_how_long_it_should_be() {
    let bytes = small_snapshot();
    let total = bytes.len() as u64;
    for cut in 0..bytes.len() {
        let expected = if cut < HEADER_LEN {
            HEADER_LEN as u64
        } else {
            total
        };
        assert_eq!(
            SurfaceSnapshot::from_bytes(&bytes[..cut]),
            Err(SnapshotError::Truncated {
                expected,
                got: cut as u64
            }),
            "cut at {cut}"
        );
    }
    let e = SurfaceSnapshot::from_bytes(&bytes[..100]).unwrap_err();
    assert!(e.to_string().starts_with("truncated snapshot"), "{e}");
}

#[test]
fn a_damaged_file_is_corrupt_and_says_where() {
    let bytes = small_snapshot();
    // A flipped payload bit: the checksum.
    let mut flipped = bytes.clone();
    flipped[HEADER_LEN + 40] ^= 0x10;
    let e = SurfaceSnapshot::from_bytes(&flipped).unwrap_err();
    assert!(
        matches!(e, SnapshotError::Corrupt(Corruption::Checksum { .. })),
        "{e:?}"
    );
    assert!(e.to_string().contains("checksum"), "{e}");
    // A payload that does not decode, with a checksum that fits it.
    let garbage = with_payload(&bytes, |p| p.iter_mut().for_each(|b| *b = 0xff));
    let e = SurfaceSnapshot::from_bytes(&garbage).unwrap_err();
    assert!(
        matches!(e, SnapshotError::Corrupt(Corruption::Payload(_))),
        "{e:?}"
    );
    // Bytes after the end, in the file or in the payload.
    let mut longer = bytes.clone();
    longer.push(0);
    assert_eq!(
        SurfaceSnapshot::from_bytes(&longer),
        Err(SnapshotError::Corrupt(Corruption::TrailingBytes(1)))
    );
    let padded = with_payload(&bytes, |p| p.extend_from_slice(&[0, 0]));
    assert_eq!(
        SurfaceSnapshot::from_bytes(&padded),
        Err(SnapshotError::Corrupt(Corruption::TrailingBytes(2)))
    );
    // Header fields no writer uses.
    let mut reserved = bytes.clone();
    reserved[11] = 1;
    assert!(matches!(
        SurfaceSnapshot::from_bytes(&reserved),
        Err(SnapshotError::Corrupt(Corruption::Header(_)))
    ));
    let mut version0 = bytes.clone();
    version0[8] = 0;
    assert!(matches!(
        SurfaceSnapshot::from_bytes(&version0),
        Err(SnapshotError::Corrupt(Corruption::Header(_)))
    ));
}

#[test]
fn a_newer_format_says_which_version_it_is() {
    let mut bytes = small_snapshot();
    bytes[8..10].copy_from_slice(&7u16.to_le_bytes());
    let e = SurfaceSnapshot::from_bytes(&bytes).unwrap_err();
    assert_eq!(
        e,
        SnapshotError::FutureVersion {
            found: 7,
            supported: FORMAT_VERSION
        }
    );
    assert!(e.to_string().contains("version 7"), "{e}");
    // Whatever follows the version: a later format may change the rest of the header.
    assert_eq!(
        SurfaceSnapshot::from_bytes(&bytes[..10]),
        Err(SnapshotError::FutureVersion {
            found: 7,
            supported: FORMAT_VERSION
        })
    );
}

#[test]
fn a_snapshot_that_decodes_but_cannot_run_is_invalid_and_says_why() {
    let bytes = small_snapshot();
    // Out-of-range parameters (α = 0.7 made 2.0).
    let alpha = with_payload(&bytes, |p| {
        replace_first(p, &0.7f32.to_le_bytes(), &2.0f32.to_le_bytes())
    });
    let e = SurfaceSnapshot::from_bytes(&alpha).unwrap_err();
    match &e {
        SnapshotError::Invalid(InvalidSnapshot::Params(p)) => assert_eq!(p.field, "alpha"),
        other => panic!("{other:?}"),
    }
    assert!(e.to_string().contains("alpha"), "{e}");
    // A grid of another size than its arrays (8 columns made 9).
    let wider = with_payload(&bytes, |p| {
        assert_eq!(&p[..2], &[0, 8], "grid variant, width 8");
        p[1] = 9;
    });
    match SurfaceSnapshot::from_bytes(&wider) {
        Err(SnapshotError::Invalid(InvalidSnapshot::State(s))) => {
            assert_eq!((s.array, s.len, s.expected), ("points.positions", 64, 72))
        }
        other => panic!("{other:?}"),
    }
    // A clock that is not a time.
    let mut surface = Surface::new(grid(8, 8), quick(Kernel::Plain)).unwrap();
    surface.run(20);
    let time = surface.time.to_le_bytes();
    let nan = with_payload(&bytes, |p| replace_first(p, &time, &f64::NAN.to_le_bytes()));
    match SurfaceSnapshot::from_bytes(&nan) {
        Err(SnapshotError::Invalid(InvalidSnapshot::Inconsistent(what))) => {
            assert!(what.starts_with("clock.time"), "{what}")
        }
        other => panic!("{other:?}"),
    }
    // (Arrays that no longer fit the lattice, saved and loaded: a unit test of
    // `model::surface`, the only place left where a `Surface`'s arrays can be shortened.)
    // Over the caller's memory limit.
    match SurfaceSnapshot::from_bytes_with_limit(&bytes, 1000) {
        Err(SnapshotError::Invalid(InvalidSnapshot::Lattice(LatticeError::OverMemoryLimit {
            limit: 1000,
            ..
        }))) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_custom_mesh_that_does_not_validate_is_invalid() {
    let mesh = Lattice::from_parts(
        vec![Vec2::ZERO, Vec2::X, Vec2::Y],
        vec![true, false, false],
        vec![[0, 1], [1, 2], [2, 0]],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let bytes = Surface::new(mesh, SimParams::default())
        .unwrap()
        .snapshot()
        .to_bytes();
    // Mesh variant, 3 points: point 1 moved onto point 0.
    let coincident = with_payload(&bytes, |p| {
        assert_eq!(&p[..2], &[1, 3]);
        p.copy_within(2..10, 10);
    });
    assert_eq!(
        SurfaceSnapshot::from_bytes(&coincident),
        Err(SnapshotError::Invalid(InvalidSnapshot::Lattice(
            LatticeError::CoincidentPoints { a: 0, b: 1 }
        )))
    );
}

#[test]
fn capturing_an_entity_that_is_not_a_surface_says_so() {
    let mut world = World::new();
    let other = world.spawn(Name::new("rock")).id();
    assert_eq!(
        SurfaceSnapshot::capture(&world, other),
        Err(SnapshotError::NotASurface(other))
    );
    let mud = world
        .spawn(MudSurface::new(grid(4, 4), SimParams::default()).unwrap())
        .id();
    assert!(SurfaceSnapshot::capture(&world, mud).is_ok());
    world.despawn(mud);
    assert_eq!(
        SurfaceSnapshot::capture(&world, mud),
        Err(SnapshotError::NotASurface(mud))
    );
}

#[test]
fn every_single_bit_flip_is_caught_by_what_it_hit() {
    let bytes = small_snapshot();
    for byte in 0..bytes.len() {
        for bit in 0..8 {
            let mut b = bytes.clone();
            b[byte] ^= 1 << bit;
            let e = SurfaceSnapshot::from_bytes(&b).expect_err("a flipped bit is caught");
            let ok = match byte {
                0..8 => e == SnapshotError::NotASnapshot,
                // An older version read from a newer file leaves the newer extension over.
                8..10 => matches!(
                    e,
                    SnapshotError::FutureVersion { .. }
                        | SnapshotError::Corrupt(Corruption::Header(_))
                        | SnapshotError::Corrupt(Corruption::TrailingBytes(_))
                ),
                10..12 => e == SnapshotError::Corrupt(Corruption::Header("reserved field not 0")),
                12..20 => matches!(
                    e,
                    SnapshotError::Truncated { .. }
                        | SnapshotError::Corrupt(Corruption::TrailingBytes(_))
                ),
                _ => matches!(e, SnapshotError::Corrupt(Corruption::Checksum { .. })),
            };
            assert!(ok, "byte {byte} bit {bit}: {e:?}");
        }
    }
}

fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(256)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    /// Any bytes at all: an error, never a panic.
    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        prop_assert!(SurfaceSnapshot::from_bytes(&bytes).is_err());
        let mut headed = MAGIC.to_vec();
        headed.extend_from_slice(&bytes);
        prop_assert!(SurfaceSnapshot::from_bytes(&headed).is_err());
    }

    /// A snapshot cut anywhere and with bytes changed anywhere: an error, never a panic.
    #[test]
    fn damaged_snapshots_never_panic(
        cut in any::<prop::sample::Index>(),
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
    ) {
        let bytes = small_snapshot();
        let mut damaged = bytes.clone();
        for (at, value) in &edits {
            let i = at.index(damaged.len());
            damaged[i] = *value;
        }
        if damaged != bytes {
            prop_assert!(SurfaceSnapshot::from_bytes(&damaged).is_err());
        }
        let cut = cut.index(bytes.len());
        let is_truncated = matches!(
            SurfaceSnapshot::from_bytes(&bytes[..cut]),
            Err(SnapshotError::Truncated { .. })
        );
        prop_assert!(is_truncated);
    }

    /// A payload of any lattice variant (grid, mesh, jittered, periodic grid and mesh, cut
    /// grid) with bytes changed and its checksum made right again, as a buggy or hostile
    /// writer would leave it: decoding gives an error or a snapshot that loads and steps, and
    /// never panics or aborts.
    #[test]
    fn payloads_with_a_valid_checksum_never_panic(
        edits in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
        scheme in 0..3usize,
        lattice in any::<prop::sample::Index>(),
    ) {
        let params = match scheme {
            0 => quick(Kernel::Fast),
            1 => SimParams { scheme: Scheme::Exact { damping_per_second: 0.5 }, substeps: Substeps::Auto, ..quick(Kernel::Plain) },
            _ => quasistatic(2),
        };
        let lattices = seeds::lattices();
        let lattice = lattices[lattice.index(lattices.len())].1.clone();
        let mut surface = Surface::new(lattice, params).unwrap();
        for _ in 0..40 {
            let _ = surface.try_step();
        }
        let bytes = surface.snapshot().to_bytes();
        let damaged = with_payload(&bytes, |p| {
            for (at, value) in &edits {
                let i = at.index(p.len());
                p[i] = *value;
            }
        });
        if let Ok(snapshot) = SurfaceSnapshot::from_bytes(&damaged) {
            // Stepped only where a step is cheap whatever the fuzzed values.
            let cheap = snapshot.params().substeps == Substeps::Fixed(1)
                && snapshot.params().relaxation_budget <= 4;
            let mut loaded = Surface::from_snapshot(snapshot).unwrap();
            if cheap {
                for _ in 0..3 {
                    let _ = loaded.try_step();
                    loaded.step();
                }
            }
        }
    }
}

// --- serde: a snapshot inside a game's own save format ---

#[test]
fn a_snapshot_sits_inside_another_serde_format() {
    let mut surface = Surface::new(grid(10, 9), quick(Kernel::Fast)).unwrap();
    surface.run(150);
    let snapshot = surface.snapshot();
    let json = serde_json::to_string(&snapshot).unwrap();
    let back: SurfaceSnapshot = serde_json::from_str(&json).unwrap();
    assert_eq!(back, snapshot);
    // Validated on the way in, like the byte format.
    let bad = json.replacen("\"alpha\":0.7", "\"alpha\":2.0", 1);
    assert_ne!(bad, json);
    let e = serde_json::from_str::<SurfaceSnapshot>(&bad).unwrap_err();
    assert!(e.to_string().contains("alpha"), "{e}");
}

/// The format of version 3, pinned: a snapshot written by this build is byte for byte the one
/// in tests/data, and that file still loads. A change to the payload's layout (or to what the
/// seed draws) fails here: give it a new format version, and keep reading the older ones.
#[test]
fn the_version_3_format_is_pinned() {
    let surface = pinned_surface();
    let bytes = surface.snapshot().to_bytes();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/snapshot-v3.bin");
    if std::env::var_os("MUDCRACK_BLESS").is_some() {
        std::fs::write(path, &bytes).unwrap();
    }
    let pinned = std::fs::read(path).unwrap();
    assert_eq!(bytes, pinned, "the snapshot format changed");
    let loaded = Surface::from_snapshot(SurfaceSnapshot::from_bytes(&pinned).unwrap()).unwrap();
    assert_same_surface(&loaded, &surface);
}

/// Version 2 files (written by 0.4 and 0.5, before the local solver) still load, to the same
/// surface with the global solver.
#[test]
fn version_2_files_still_load() {
    assert_old_version_loads(2, "/tests/data/snapshot-v2.bin");
}

/// Version 1 files (written by 0.3 and earlier, before the substrate) still load, to the same
/// surface with no substrate.
#[test]
fn version_1_files_still_load() {
    assert_old_version_loads(1, "/tests/data/snapshot-v1.bin");
}

/// The pinned file of an older `version` loads to the pinned surface and its parameters.
fn assert_old_version_loads(version: u16, file: &str) {
    let surface = pinned_surface();
    let old = std::fs::read(format!("{}{file}", env!("CARGO_MANIFEST_DIR"))).unwrap();
    assert_eq!(u16::from_le_bytes([old[8], old[9]]), version);
    let loaded = Surface::from_snapshot(SurfaceSnapshot::from_bytes(&old).unwrap()).unwrap();
    assert_same_surface(&loaded, &surface);
    assert_eq!(loaded.params(), surface.params());
}

/// The surface the pinned files hold.
fn pinned_surface() -> Surface {
    let mut surface = Surface::new(grid(6, 5), quick(Kernel::Plain)).unwrap();
    surface.run(160);
    surface.rest_lengths_mut()[2] = 1.5;
    surface
}

// --- the plugin ---

fn app() -> App {
    headless_app(MudPlugin::default())
}

fn spawn(app: &mut App, lattice: Lattice, params: SimParams) -> Entity {
    let surface = MudSurface::new(lattice, params).unwrap();
    app.world_mut().spawn(surface).id()
}

fn capture(app: &App, e: Entity) -> Vec<u8> {
    SurfaceSnapshot::capture(app.world(), e).unwrap().to_bytes()
}

fn spawn_from(app: &mut App, bytes: &[u8]) -> Entity {
    let snapshot = SurfaceSnapshot::from_bytes(bytes).unwrap();
    app.world_mut()
        .spawn(MudSurface::from_snapshot(snapshot).unwrap())
        .id()
}

fn state(app: &App, e: Entity) -> (&PointArrays, &SpringArrays) {
    let points = app.world().get::<SurfacePoints>(e).unwrap();
    let springs = app.world().get::<SurfaceSprings>(e).unwrap();
    (points, springs)
}

fn clock(app: &App, e: Entity) -> SurfaceClock {
    *app.world().get::<SurfaceClock>(e).unwrap()
}

/// Runs a surface of `params` on `lattice` for `n` ticks, saves it, loads it into a new app,
/// runs both `m` more ticks and checks they agree bit for bit; returns the broken springs.
fn plugin_continues(lattice: Lattice, params: SimParams, n: u64, m: u64) -> usize {
    let mut first = app();
    let a = spawn(&mut first, lattice, params);
    run_fixed_steps(&mut first, n);
    let (second, b) = load_and_run_both(&mut first, a, m);
    assert!(!app_health(&second, b).is_stopped());
    state(&first, a).1.broken
}

/// Saves surface `a` of `first`, loads it into a new app, runs both `ticks` ticks and checks
/// that they agree bit for bit (state and clock); returns the new app and its surface.
fn load_and_run_both(first: &mut App, a: Entity, ticks: u64) -> (App, Entity) {
    let bytes = capture(first, a);
    let mut second = app();
    let b = spawn_from(&mut second, &bytes);
    assert_same_state(state(first, a), state(&second, b));
    run_fixed_steps(first, ticks);
    run_fixed_steps(&mut second, ticks);
    assert_same_state(state(first, a), state(&second, b));
    assert_eq!(clock(first, a), clock(&second, b));
    (second, b)
}

fn app_health(app: &App, e: Entity) -> SurfaceHealth {
    app.world().get::<SurfaceHealth>(e).unwrap().clone()
}

#[test]
fn the_plugin_continues_bit_for_bit_on_each_kernel_and_scheme() {
    for kernel in [Kernel::Plain, Kernel::Fast] {
        assert!(plugin_continues(grid(28, 24), quick(kernel), 200, 220) > 0);
    }
    // Loaded while the cached stable step is older than the state (see the model's test).
    assert!(plugin_continues(grid(20, 18), exact_auto(), 40, 150) > 0);
}

#[test]
fn the_plugin_carries_a_quasistatic_avalanche_over() {
    // Avalanches cut by the relaxation count alone, between relaxations: a snapshot taken while
    // the time bound has cut a relaxation restarts that relaxation (the same equilibrium, not
    // the same bits; see `SchemeWorkspace::set_deadline`).
    let app = || headless_app(MudPlugin::default().with_avalanche_time_per_tick(None));
    let mut first = app();
    let a = spawn(&mut first, grid(16, 14), quasistatic(1));
    // Tick until a tick breaks a spring without finishing its step (the clock waits).
    let mut ticks = 0;
    loop {
        let before = clock(&first, a).steps;
        run_fixed_steps(&mut first, 1);
        ticks += 1;
        let breaks = !first
            .world()
            .get::<SurfaceBreaks>(a)
            .unwrap()
            .springs
            .is_empty();
        if breaks && clock(&first, a).steps == before {
            break;
        }
        assert!(ticks < 3000, "no avalanche");
    }
    let bytes = capture(&first, a);
    let mut second = app();
    let b = spawn_from(&mut second, &bytes);
    for _ in 0..200 {
        run_fixed_steps(&mut first, 1);
        run_fixed_steps(&mut second, 1);
        assert_eq!(clock(&first, a), clock(&second, b));
    }
    assert_same_state(state(&first, a), state(&second, b));
}

#[test]
fn a_model_surface_goes_on_in_the_plugin() {
    let mut surface = Surface::new(grid(30, 26), quick(Kernel::Fast)).unwrap();
    surface.run(180);
    let mut app = app();
    let e = spawn_from(&mut app, &surface.snapshot().to_bytes());
    surface.run(200);
    run_fixed_steps(&mut app, 200);
    assert_same_state(state(&app, e), (surface.points(), surface.springs()));
    assert_eq!(clock(&app, e).steps, surface.steps);
    assert!(surface.springs().broken > 0);
}

#[test]
fn pause_single_steps_and_sleep_are_kept() {
    let mut first = app();
    let a = spawn(&mut first, grid(12, 12), quick(Kernel::Fast));
    run_fixed_steps(&mut first, 50);
    {
        let mut control = first.world_mut().get_mut::<SurfaceControl>(a).unwrap();
        control.pause();
        control.step_once();
        control.step_once();
    }
    assert!(
        SurfaceSnapshot::capture(first.world(), a)
            .unwrap()
            .is_paused()
    );
    let (second, b) = load_and_run_both(&mut first, a, 10);
    // Two single steps, then paused.
    assert_eq!(clock(&second, b).steps, 52);
    assert!(second.world().get::<SurfaceControl>(b).unwrap().is_paused());

    // A surface that dried out and fell asleep loads asleep and stays so.
    let mut dry = app();
    let params = SimParams {
        alpha: 0.99,
        shrink_rate: 0.5,
        dt: 0.2,
        damping: 0.9,
        ..quick(Kernel::Fast)
    };
    let c = spawn(&mut dry, grid(10, 10), params);
    let mut ticks = 0;
    while dry.world().get::<Sleeping>(c).is_none() {
        run_fixed_steps(&mut dry, 1);
        ticks += 1;
        assert!(ticks < 20_000, "never fell asleep");
    }
    assert!(
        SurfaceSnapshot::capture(dry.world(), c)
            .unwrap()
            .is_sleeping()
    );
    let steps = clock(&dry, c).steps;
    let (woken, d) = load_and_run_both(&mut dry, c, 40);
    assert!(woken.world().get::<Sleeping>(d).is_some(), "loaded awake");
    assert_eq!(clock(&woken, d).steps, steps, "asleep, the clock stops");
}

#[test]
fn parameters_set_but_not_yet_applied_are_applied_after_loading() {
    let mut first = app();
    let a = spawn(&mut first, grid(14, 12), quick(Kernel::Plain));
    run_fixed_steps(&mut first, 60);
    // The seed applies at the next reset: k and ε_T are no longer the seed's, and are saved.
    let new = SimParams {
        alpha: 0.6,
        mass: 2.0,
        seed: 5,
        ..quick(Kernel::Plain)
    };
    (first.world_mut().get_mut::<MudSurface>(a).unwrap())
        .set_params(new)
        .unwrap();
    let (second, b) = load_and_run_both(&mut first, a, 100);
    assert_eq!(state(&second, b).0.masses[0], 2.0);
}

#[test]
fn a_loaded_surface_inserted_again_rebuilds_a_fresh_state() {
    let mut first = app();
    let a = spawn(&mut first, grid(12, 10), quick(Kernel::Fast));
    run_fixed_steps(&mut first, 150);
    let mut second = app();
    let b = spawn_from(&mut second, &capture(&first, a));
    assert_eq!(clock(&second, b).steps, 150);
    let again = second.world().get::<MudSurface>(b).unwrap().clone();
    second.world_mut().entity_mut(b).insert(again);
    assert_eq!(clock(&second, b).steps, 0);
    assert_eq!(state(&second, b).1.broken, 0);
}

// --- parameters as RON, and the MudParams asset ---

#[test]
fn parameters_round_trip_through_ron() {
    for params in [
        SimParams::default(),
        SimParams {
            scheme: Scheme::Exact {
                damping_per_second: 0.3,
            },
            substeps: Substeps::Auto,
            kernel: Kernel::Plain,
            seed: u64::MAX,
            alpha: 0.1 + 0.2,
            ..SimParams::default()
        },
        quasistatic(7),
    ] {
        let text = params.to_ron();
        assert_eq!(SimParams::from_ron(&text).unwrap(), params, "{text}");
    }
    // Presets written before the scheme's rename still read.
    let old = SimParams::from_ron("(scheme: Seed)").unwrap();
    assert_eq!(old.scheme, bevy_mudcrack::Scheme::Original);
    let preset = include_str!("../assets/presets/clay.mudparams.ron");
    let clay = SimParams::from_ron(preset).unwrap();
    assert_eq!(clay.alpha, 0.85);
    assert_eq!(clay.stiffness, ValueRange::new(1.0, 2.0));
    assert_eq!(clay.seed, SimParams::default().seed);
    // The mud preset's file is SimParams::MUD.
    let preset = include_str!("../assets/presets/mud.mudparams.ron");
    assert_eq!(SimParams::from_ron(preset).unwrap(), SimParams::MUD);
}

#[test]
fn bad_ron_names_the_problem() {
    match SimParams::from_ron("(alpah: 0.8)") {
        Err(ParamsFileError::Syntax { line, message, .. }) => {
            assert_eq!(line, 1);
            assert!(message.contains("alpah"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    match SimParams::from_ron("(\n  dt: -1.0,\n)") {
        Err(ParamsFileError::Invalid(e)) => assert_eq!(e.field, "dt"),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        SimParams::from_ron("(dt: \"fast\")"),
        Err(ParamsFileError::Syntax { .. })
    ));
}

fn asset_app(root: &str) -> App {
    let mut app = headless_app(MudPlugin::default());
    app.add_plugins((
        AssetPlugin {
            file_path: root.to_string(),
            ..default()
        },
        MudParamsPlugin,
    ));
    run_fixed_steps(&mut app, 0);
    app
}

/// Updates `app` until `done` or about 10 s have passed.
fn update_until(app: &mut App, mut done: impl FnMut(&mut App) -> bool) -> bool {
    for _ in 0..2000 {
        app.update();
        if done(app) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    false
}

/// Changes the preset's α in `Assets<MudParams>`, as a hot reload changes the asset.
fn set_preset_alpha(app: &mut App, handle: &Handle<MudParams>, alpha: f32) {
    let mut presets = app.world_mut().resource_mut::<Assets<MudParams>>();
    presets.get_mut(handle).unwrap().params.alpha = alpha;
}

#[test]
fn a_preset_applies_to_its_surfaces_and_again_when_it_changes() {
    let mut app = asset_app("assets");
    let handle: Handle<MudParams> = app
        .world()
        .resource::<AssetServer>()
        .load("presets/clay.mudparams.ron");
    let params = SimParams {
        seed: 99,
        ..SimParams::default()
    };
    let e = app
        .world_mut()
        .spawn((
            MudSurface::new(grid(10, 10), params).unwrap(),
            MudParamsHandle(handle.clone()),
        ))
        .id();
    let alpha = |app: &App| app.world().get::<MudSurface>(e).unwrap().params().alpha;
    assert!(
        update_until(&mut app, |app| alpha(app) == 0.85),
        "never loaded"
    );
    let applied = app.world().get::<MudSurface>(e).unwrap().params().clone();
    assert_eq!(applied.dt, 0.3);
    assert_eq!(applied.stiffness, ValueRange::new(1.0, 2.0));
    assert_eq!(applied.seed, 99, "the surface keeps its seed");

    // Changed (as a hot reload changes it): applied again.
    set_preset_alpha(&mut app, &handle, 0.75);
    assert!(update_until(&mut app, |app| alpha(app) == 0.75));
    run_fixed_steps(&mut app, 5);
    let targets = &state(&app, e).1.target_lengths;
    assert_eq!(targets[0], 0.75 * 1.0, "α applies to the state");

    // Out of range: refused, nothing changes.
    set_preset_alpha(&mut app, &handle, 2.0);
    let steps = clock(&app, e).steps;
    run_fixed_steps(&mut app, 20);
    assert_eq!(alpha(&app), 0.75);
    assert_eq!(clock(&app, e).steps, steps + 20, "still running");
    // And a valid one after it is taken again.
    set_preset_alpha(&mut app, &handle, 0.8);
    assert!(update_until(&mut app, |app| alpha(app) == 0.8));
}

#[test]
fn a_preset_file_with_a_bad_value_fails_to_load_and_names_the_field() {
    let dir = std::env::temp_dir().join(format!("mudcrack-presets-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("bad.mudparams.ron"), "(alpha: 1.5)").unwrap();
    let mut app = asset_app(dir.to_str().unwrap());
    let handle: Handle<MudParams> = app
        .world()
        .resource::<AssetServer>()
        .load("bad.mudparams.ron");
    let mut error = None;
    let failed = update_until(&mut app, |app| {
        match app.world().resource::<AssetServer>().load_state(&handle) {
            LoadState::Failed(e) => {
                error = Some(e.to_string());
                true
            }
            _ => false,
        }
    });
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(failed, "loaded a preset with α = 1.5");
    let error = error.unwrap();
    assert!(error.contains("alpha"), "{error}");
}

#[test]
fn the_presets_plugin_without_an_asset_server_only_warns() {
    let mut app = headless_app(MudPlugin::default());
    app.add_plugins(MudParamsPlugin);
    run_fixed_steps(&mut app, 3);
    assert!(!app.world().contains_resource::<Assets<MudParams>>());
}

// --- sizes and counts from the file: checked before anything is allocated ---

#[path = "../fuzz/harness/hostile.rs"]
mod hostile;
#[path = "../fuzz/harness/seeds.rs"]
mod seeds;
use hostile::with_payload;

fn is_over_the_limit(e: &SnapshotError) -> bool {
    matches!(
        e,
        SnapshotError::Invalid(InvalidSnapshot::Lattice(
            LatticeError::OverMemoryLimit { .. } | LatticeError::TooLarge { .. }
        ))
    )
}

#[test]
fn a_cut_grid_whose_grid_size_is_changed_is_refused_before_it_allocates() {
    for strip in [false, true] {
        assert!(SurfaceSnapshot::from_bytes(&hostile::cut_from_301_by_257(strip)).is_ok());
    }
    // [2, 2^31 − 1]: its rows' table alone would be 137 GB (an abort); [2^31 − 1, 2] loads as
    // a strip of row 0, and its first fast step would allocate scratch rows 2^31 columns wide.
    for (name, bytes) in hostile::oversized_cut_grids() {
        let e = SurfaceSnapshot::from_bytes(&bytes).unwrap_err();
        assert!(is_over_the_limit(&e), "{name}: {e:?}");
        assert!(e.to_string().contains("too large"), "{e}");
    }
    // A size that fits the limit is checked against the points as before.
    assert!(matches!(
        SurfaceSnapshot::from_bytes(&hostile::cut_grid_sized(false, 300, 257)),
        Err(SnapshotError::Invalid(InvalidSnapshot::Inconsistent(_)))
    ));
}

#[test]
fn a_periodic_mesh_whose_grid_size_does_not_fit_is_refused() {
    assert!(SurfaceSnapshot::from_bytes(&hostile::periodic_mesh_sized(301, 258)).is_ok());
    for (name, bytes) in hostile::bad_periodic_meshes() {
        let e = SurfaceSnapshot::from_bytes(&bytes).unwrap_err();
        let inconsistent = matches!(e, SnapshotError::Invalid(InvalidSnapshot::Inconsistent(_)));
        assert!(is_over_the_limit(&e) || inconsistent, "{name}: {e:?}");
    }
    // Exactly the mesh's point count: the full grid, which a masked grid is not.
    let points = SurfaceSnapshot::from_bytes(&hostile::periodic_mesh_sized(301, 258))
        .unwrap()
        .points()
        .len() as u64;
    let e = SurfaceSnapshot::from_bytes(&hostile::periodic_mesh_sized(points, 1)).unwrap_err();
    assert!(e.to_string().contains("fewer points"), "{e}");
}

/// The JSON of a snapshot's payload (`SurfaceSnapshot` is `Serialize`), edited by `edit` and
/// read back: the same checks as [`SurfaceSnapshot::from_bytes`] after the header.
fn edited_json(
    surface: &Surface,
    edit: impl FnOnce(&mut serde_json::Value),
) -> Result<SurfaceSnapshot, String> {
    let mut json = serde_json::to_value(surface.snapshot()).unwrap();
    edit(&mut json);
    serde_json::from_value(json).map_err(|e| e.to_string())
}

#[test]
fn a_broken_count_that_disagrees_with_the_alive_flags_is_refused() {
    let mut surface = Surface::new(grid(12, 12), quick(Kernel::Fast)).unwrap();
    surface.run(300);
    let broken = surface.snapshot().springs().broken as u64;
    assert!(broken > 0);
    assert!(edited_json(&surface, |_| {}).is_ok());
    for wrong in [0, broken - 1, broken + 1] {
        let e = edited_json(&surface, |json| json[0]["broken"] = wrong.into()).unwrap_err();
        assert!(e.contains("springs.broken"), "{wrong}: {e}");
    }
}

#[test]
fn a_snapshot_of_every_lattice_variant_round_trips() {
    for (name, bytes) in seeds::snapshots() {
        let snapshot =
            SurfaceSnapshot::from_bytes(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(snapshot.to_bytes(), bytes, "{name}");
        Surface::from_snapshot(snapshot).unwrap();
    }
}

#[test]
fn parameter_text_past_the_size_limit_is_refused_unparsed() {
    use bevy_mudcrack::snapshot::MAX_PARAMS_BYTES;
    let padded = format!("(alpha: 0.8){}", " ".repeat(MAX_PARAMS_BYTES));
    assert!(matches!(
        SimParams::from_ron(&padded),
        Err(ParamsFileError::TooLarge { .. })
    ));
    assert!(SimParams::from_ron(&padded[..MAX_PARAMS_BYTES]).is_ok());
    assert!(matches!(
        MudParams::from_bytes(padded.as_bytes()),
        Err(ParamsFileError::TooLarge { .. })
    ));
    assert!(matches!(
        MudParams::from_bytes(b"(alpha: 0.8) // \xff"),
        Err(ParamsFileError::NotUtf8 { at: 16 })
    ));
    // The loader stops reading one byte past the limit and says why.
    let dir = std::env::temp_dir().join(format!("mudcrack-large-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("large.mudparams.ron"), &padded).unwrap();
    let mut app = asset_app(dir.to_str().unwrap());
    let handle: Handle<MudParams> = app
        .world()
        .resource::<AssetServer>()
        .load("large.mudparams.ron");
    let mut error = None;
    let done = update_until(&mut app, |app| {
        match app.world().resource::<AssetServer>().load_state(&handle) {
            LoadState::Failed(e) => error = Some(e.to_string()),
            LoadState::Loaded => error = Some("loaded".into()),
            _ => return false,
        }
        true
    });
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(done);
    let error = error.unwrap();
    assert!(error.contains("longer than the limit"), "{error}");
}
