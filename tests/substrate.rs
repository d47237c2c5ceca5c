//! Adhesion to the substrate: each free point tied to the ground by a tether that can slip or
//! detach. Exact answers on a single point, the stability bound, validation, and what the
//! tethers do to a drying layer.

mod common;

use bevy::math::Vec2;
use bevy_mudcrack::model::{
    CrackStats, FixedPoints, Kernel, Scheme, Substrate, ValueRange, stable_step,
};
use bevy_mudcrack::{Lattice, SimParams, Surface};
use common::{one_spring, quick};

/// One free point at x = 1 tied to a fixed point at the origin by a spring of stiffness `k`
/// whose rest length is held at `rest`, and to the ground under x = 1 by `substrate`; run
/// until it is still, overdamped (μ = 0.5 per step of 0.1 s), so that it never overshoots and
/// a slipping anchor slides one way only; or with the quasistatic scheme, whose every step
/// relaxes to equilibrium. Returns the surface.
fn settle_one_point(k: f32, rest: f32, substrate: Substrate, scheme: Scheme) -> Surface {
    let params = SimParams {
        scheme,
        stiffness: ValueRange::constant(k),
        breaking_strain: ValueRange::constant(10.0),
        shrink_rate: 0.0,
        dt: 0.1,
        damping: 0.5,
        substrate,
        kernel: Kernel::Plain,
        // The target α·L0 is the rest length too (L0 = 1).
        alpha: rest,
        ..SimParams::default()
    };
    let mut surface = Surface::new(one_spring(), params).unwrap();
    surface.rest_lengths_mut()[0] = rest;
    assert_eq!(surface.springs().target_lengths[0], rest);
    for _ in 0..5000 {
        surface.step();
    }
    assert!(surface.points().velocities[1].length() < 1e-6);
    surface
}

/// The schemes the exact single-point answers are checked on: the model's explicit steps run
/// until still, and the quasistatic scheme's relaxations.
const SCHEMES: [Scheme; 2] = [Scheme::Original, Scheme::Quasistatic { tolerance: 1e-7 }];

fn tether(stiffness: f32) -> Substrate {
    Substrate {
        stiffness,
        ..Substrate::NONE
    }
}

#[test]
fn an_elastic_tether_balances_the_spring_exactly() {
    // k(x − L) + k_s(x − 1) = 0: x* = (kL + k_s)/(k + k_s).
    let (k, ks, rest) = (1.0f32, 0.25f32, 0.6f32);
    for scheme in SCHEMES {
        let surface = settle_one_point(k, rest, tether(ks), scheme);
        let x = surface.points().positions[1];
        let expected = (k * rest + ks) / (k + ks);
        assert!(
            (x.x - expected).abs() < 1e-5,
            "{scheme:?}: x = {x}, expected {expected}"
        );
        assert!(x.y.abs() < 1e-7);
        // The anchor stays where the point started; the tether holds.
        assert_eq!(surface.points().anchors[1], Vec2::new(1.0, 0.0));
        assert_eq!(surface.points().tethered, vec![false, true]);
    }
}

#[test]
fn a_tether_past_its_friction_threshold_slides_and_holds_the_threshold() {
    // Elastic, the tether would hold k_s·(1 − x*) = 0.08; with a threshold of 0.05 it slides
    // until the spring's pull equals it: k(x − L) = f_s, x = L + f_s/k, and the anchor sits the
    // slip length f_s/k_s behind the point.
    let (k, ks, rest, slip) = (1.0f32, 0.25f32, 0.6f32, 0.05f32);
    for scheme in SCHEMES {
        let surface = settle_one_point(
            k,
            rest,
            Substrate {
                stiffness: ks,
                slip_force: slip,
                detach_distance: f32::INFINITY,
            },
            scheme,
        );
        let x = surface.points().positions[1].x;
        let expected = rest + slip / k;
        assert!(
            (x - expected).abs() < 1e-5,
            "{scheme:?}: x = {x}, expected {expected}"
        );
        let anchor = surface.points().anchors[1].x;
        assert!(
            (anchor - (x + slip / ks)).abs() < 1e-5,
            "{scheme:?}: anchor {anchor}"
        );
    }
}

#[test]
fn a_tether_stretched_to_its_detach_distance_lets_go() {
    // Elastic equilibrium would be 0.32 from the anchor; the tether breaks at 0.2 and the
    // spring alone sets the point at its rest length.
    let (k, ks, rest) = (1.0f32, 0.25f32, 0.6f32);
    for scheme in SCHEMES {
        let surface = settle_one_point(
            k,
            rest,
            Substrate {
                stiffness: ks,
                slip_force: f32::INFINITY,
                detach_distance: 0.2,
            },
            scheme,
        );
        assert_eq!(surface.points().tethered, vec![false, false], "{scheme:?}");
        let x = surface.points().positions[1].x;
        assert!((x - rest).abs() < 1e-5, "{scheme:?}: x = {x}");
    }
}

#[test]
fn the_stable_step_counts_the_tether_stiffness() {
    // One free point: the eigenvalue is (k + k_s)/m.
    let params = SimParams {
        stiffness: ValueRange::constant(1.0),
        substrate: tether(3.0),
        mass: 2.0,
        ..SimParams::default()
    };
    let surface = Surface::new(one_spring(), params).unwrap();
    let stable = stable_step(surface.points(), surface.springs(), surface.params());
    assert!((stable.lambda_bound - 2.0).abs() < 1e-6, "{stable:?}");
    assert!((stable.lambda_max - 2.0).abs() < 1e-3, "{stable:?}");
    let bare = Surface::new(
        one_spring(),
        SimParams {
            substrate: Substrate::NONE,
            ..surface.params().clone()
        },
    )
    .unwrap();
    let without = stable_step(bare.points(), bare.springs(), bare.params());
    assert!(without.dt_crit > stable.dt_crit);
}

#[test]
fn bad_substrates_are_refused_by_name() {
    let cases = [
        (tether(-1.0), "substrate.stiffness"),
        (tether(f32::NAN), "substrate.stiffness"),
        (
            Substrate {
                slip_force: 0.0,
                ..tether(1.0)
            },
            "substrate.slip_force",
        ),
        (
            Substrate {
                detach_distance: f32::NAN,
                ..tether(1.0)
            },
            "substrate.detach_distance",
        ),
    ];
    for (substrate, field) in cases {
        let params = SimParams {
            substrate,
            ..SimParams::default()
        };
        let e = params.validate().unwrap_err();
        assert_eq!(e.field, field, "{substrate:?}");
        assert!(Surface::new(one_spring(), params).is_err());
    }
    // Every scheme models the substrate.
    for scheme in SCHEMES {
        let params = SimParams {
            substrate: tether(0.1),
            scheme,
            ..SimParams::default()
        };
        assert_eq!(params.validate(), Ok(()), "{scheme:?}");
    }
}

#[test]
fn without_a_substrate_nothing_changes() {
    // Substrate::NONE is the model as specified: bit for bit the same state as before the
    // substrate existed (the tethers are never made), on both kernels.
    for kernel in [Kernel::Plain, Kernel::Fast] {
        let lattice = Lattice::grid(24, 24).build().unwrap();
        let mut a = Surface::new(lattice.clone(), quick(kernel)).unwrap();
        let mut b = Surface::new(
            lattice,
            SimParams {
                substrate: Substrate {
                    stiffness: 0.0,
                    slip_force: 1.0,
                    detach_distance: 1.0,
                },
                ..quick(kernel)
            },
        )
        .unwrap();
        a.run(300);
        b.run(300);
        assert_eq!(a.points(), b.points());
        assert!(a.points().anchors.is_empty());
        assert_eq!(a.springs().alive, b.springs().alive);
    }
}

/// Mean cell area (lattice units²) and cell count of a jittered 64² rim-fixed grid dried for
/// 2000 steps with the default parameters and tethers of stiffness `ks`.
fn mean_cell_area(ks: f32) -> (f32, usize) {
    let lattice = Lattice::grid(64, 64).jitter(0.2, 4).build().unwrap();
    let params = SimParams {
        substrate: tether(ks),
        kernel: Kernel::Plain,
        ..SimParams::default()
    };
    let mut surface = Surface::new(lattice.clone(), params).unwrap();
    surface.run(2000);
    assert!(surface.divergence().is_none());
    let stats = CrackStats::measure(&lattice, &surface.springs().alive).unwrap();
    (stats.mean_cell_area.unwrap_or(f32::INFINITY), stats.cells)
}

#[test]
fn stiffer_adhesion_makes_smaller_cells() {
    // Tethers load the layer everywhere, not only from its rim: the stiffer they are, the
    // shorter the screening length a·√(k/k_s) and the smaller the cells.
    let (weak, weak_cells) = mean_cell_area(0.002);
    let (strong, strong_cells) = mean_cell_area(0.05);
    assert!(
        strong < weak && strong_cells > weak_cells,
        "k_s 0.002: {weak} ({weak_cells} cells); k_s 0.05: {strong} ({strong_cells} cells)"
    );
}

#[test]
fn a_tethered_torus_measures_its_anchors_across_the_wrap() {
    // On a periodic lattice a point near the wrap edge is measured from its anchor by the
    // minimum image: moving every point (and so its anchor) by a fraction of the period and
    // back into the period's rectangle changes nothing.
    let lattice = Lattice::grid(16, 12)
        .periodic()
        .jitter(0.3, 2)
        .build()
        .unwrap();
    let period = lattice.period().unwrap();
    let params = SimParams {
        substrate: tether(0.05),
        breaking_strain: ValueRange::constant(10.0),
        ..quick(Kernel::Plain)
    };
    let mut a = Surface::new(lattice.clone(), params.clone()).unwrap();
    let mut b = Surface::new(lattice, params).unwrap();
    let shift = period * Vec2::new(0.5, 0.25);
    for p in b.positions_mut() {
        *p = (*p + shift).rem_euclid(period);
    }
    a.run(200);
    b.run(200);
    assert!(a.points().kinetic_energy() > 0.0);
    for (pa, pb) in a.points().positions.iter().zip(&b.points().positions) {
        let d = bevy_mudcrack::model::periodic::min_image(*pb - *pa - shift, period);
        assert!(d.length() < 1e-3, "{pa} {pb}");
    }
}

#[cfg(feature = "serialize")]
#[test]
fn a_snapshot_keeps_the_tethers() {
    let params = SimParams {
        substrate: Substrate {
            stiffness: 0.05,
            slip_force: 0.01,
            detach_distance: 0.4,
        },
        ..quick(Kernel::Plain)
    };
    let mut surface = Surface::new(Lattice::grid(20, 20).build().unwrap(), params).unwrap();
    surface.run(300);
    assert!(
        surface
            .points()
            .anchors
            .iter()
            .zip(surface.lattice().positions())
            .any(|(a, p)| a != p),
        "some anchor slid"
    );
    let bytes = surface.snapshot().to_bytes();
    let snapshot = bevy_mudcrack::snapshot::SurfaceSnapshot::from_bytes(&bytes).unwrap();
    let mut restored = Surface::from_snapshot(snapshot).unwrap();
    assert_eq!(restored.params(), surface.params());
    assert_eq!(restored.points(), surface.points());
    surface.run(100);
    restored.run(100);
    assert_eq!(restored.points(), surface.points());
    assert_eq!(restored.springs().alive, surface.springs().alive);
}

#[test]
fn the_mud_preset_draws_clean_cracks() {
    // The original model's pattern on the same jittered torus is a third crack, a tenth of it in
    // specks; the mud preset's is thin lines around a few large cells, with no specks.
    let grid = || {
        Lattice::grid(32, 32)
            .jitter(0.1, 1)
            .periodic()
            .fixed(FixedPoints::None)
            .build()
            .unwrap()
    };
    assert_eq!(SimParams::MUD.validate(), Ok(()));
    let stats = |params: SimParams, steps: u64| {
        let mut surface = Surface::new(grid(), params).unwrap();
        surface.run(steps);
        CrackStats::measure(surface.lattice(), &surface.springs().alive).unwrap()
    };
    let mud = stats(
        SimParams {
            relaxation_budget: u32::MAX,
            ..SimParams::MUD
        },
        80,
    );
    let seed = stats(SimParams::default(), 800);
    assert!(mud.crack_area > 0.0, "the mud preset cracks");
    assert_eq!(mud.speck_share, Some(0.0), "{mud:?}");
    assert!(seed.speck_share.unwrap() > 0.05, "{seed:?}");
    assert!(
        mud.crack_area_fraction < 0.5 * seed.crack_area_fraction,
        "mud {} seed {}",
        mud.crack_area_fraction,
        seed.crack_area_fraction
    );
    assert!(mud.mean_cell_area.unwrap() > 10.0 * seed.mean_cell_area.unwrap());
}
