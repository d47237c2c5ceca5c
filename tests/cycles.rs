//! Wet/dry cycles: rewetting swells rest lengths back towards L0 and heals cracks to a fraction
//! of their strength; drying again shrinks them towards α·L0. In the model and through
//! `SurfaceControl`.

mod common;

use bevy_mudcrack::headless::{headless_app, run_fixed_steps};
use bevy_mudcrack::model::{Kernel, Substrate};
use bevy_mudcrack::plugin::SurfacePoints;
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::{Surface, SurfaceSprings};
use common::quick;

fn cracked(kernel: Kernel) -> Surface {
    let mut surface = Surface::new(Lattice::grid(24, 24).build().unwrap(), quick(kernel)).unwrap();
    surface.run(400);
    assert!(surface.springs().broken > 0);
    surface
}

#[test]
fn rewetting_without_healing_swells_every_rest_length_back_to_l0() {
    // With the cracks left open, L ← L + Δt·s·(L0 − L): after n steps every rest length is
    // L0 + (L − L0)(1 − Δt·s)^n, exactly as the shrink's closed form with target L0.
    let mut surface = cracked(Kernel::Plain);
    let broken = surface.springs().broken;
    assert_eq!(surface.rewet(0.0), 0);
    assert_eq!(surface.springs().broken, broken, "no crack heals");
    assert_eq!(
        surface.springs().target_lengths,
        surface.springs().initial_lengths
    );
    let start = surface.springs().rest_lengths.clone();
    let n = 50;
    surface.run(n);
    let params = surface.params().clone();
    let factor = (1.0 - (params.dt * params.shrink_rate) as f64).powi(n as i32);
    for (i, (&now, &before)) in surface
        .springs()
        .rest_lengths
        .iter()
        .zip(&start)
        .enumerate()
    {
        let l0 = surface.springs().initial_lengths[i] as f64;
        let expected = l0 + (before as f64 - l0) * factor;
        assert!(
            (now as f64 - expected).abs() < 1e-5,
            "spring {i}: {now} against {expected}"
        );
    }
    // Drying again: the targets are α·L0 once more.
    surface.dry();
    for (&t, &l0) in surface
        .springs()
        .target_lengths
        .iter()
        .zip(&surface.springs().initial_lengths)
    {
        assert_eq!(t, params.alpha * l0);
    }
}

#[test]
fn healing_brings_cracks_back_unstressed_and_weaker() {
    let mut surface = cracked(Kernel::Fast);
    let before = surface.springs().clone();
    let healed = surface.rewet(0.5);
    assert_eq!(healed, before.broken);
    assert_eq!(surface.springs().broken, 0);
    assert!(surface.springs().alive.iter().all(|&a| a));
    for i in 0..before.len() {
        if before.alive[i] {
            assert_eq!(surface.springs().rest_lengths[i], before.rest_lengths[i]);
            assert_eq!(
                surface.springs().breaking_strain[i],
                before.breaking_strain[i]
            );
        } else {
            // Unstressed at its current length, half as strong.
            let strain = surface.springs().strain(i, &surface.points().positions);
            assert!(strain.abs() < 1e-6, "spring {i}: strain {strain}");
            assert_eq!(
                surface.springs().breaking_strain[i],
                0.5 * before.breaking_strain[i]
            );
        }
    }
    // Wet, the healed layer swells and the cracks close: fewer springs break than were broken.
    surface.run(300);
    assert!(surface.divergence().is_none());
    assert!(
        surface.springs().broken < before.broken,
        "{} of {}",
        surface.springs().broken,
        before.broken
    );
    // Dry again: the weak healed cracks open first, and the layer cracks again.
    surface.dry();
    surface.run(600);
    assert!(surface.springs().broken > 0);
}

#[test]
fn rewetting_makes_the_tethers_again_where_the_points_are() {
    let params = SimParams {
        substrate: Substrate {
            stiffness: 0.02,
            slip_force: 0.01,
            ..Substrate::NONE
        },
        ..quick(Kernel::Plain)
    };
    let mut surface = Surface::new(Lattice::grid(16, 16).build().unwrap(), params).unwrap();
    surface.run(300);
    assert!(!surface.points().anchors.is_empty());
    surface.rewet(0.5);
    assert!(
        surface.points().anchors.is_empty(),
        "made again at the next step"
    );
    surface.step();
    assert_eq!(
        surface.points().tethered.iter().filter(|&&t| t).count(),
        14 * 14
    );
}

#[test]
fn the_plugin_cycles_as_the_model_does() {
    let params = quick(Kernel::Fast);
    let mut app = headless_app(MudPlugin::default());
    let lattice = Lattice::grid(24, 24).build().unwrap();
    let e = app
        .world_mut()
        .spawn(MudSurface::new(lattice.clone(), params.clone()).unwrap())
        .id();
    let mut model = Surface::new(lattice, params).unwrap();
    let (dry, wet) = (300, 200);
    run_fixed_steps(&mut app, dry);
    model.run(dry);
    for _ in 0..2 {
        app.world_mut()
            .get_mut::<SurfaceControl>(e)
            .unwrap()
            .rewet(0.5);
        run_fixed_steps(&mut app, wet);
        model.rewet(0.5);
        model.run(wet);
        app.world_mut().get_mut::<SurfaceControl>(e).unwrap().dry();
        run_fixed_steps(&mut app, dry);
        model.dry();
        model.run(dry);
    }
    let points = app.world().get::<SurfacePoints>(e).unwrap();
    let springs = app.world().get::<SurfaceSprings>(e).unwrap();
    assert_eq!(points.positions, model.points().positions);
    assert_eq!(springs.alive, model.springs().alive);
    assert!(model.springs().broken > 0);
}
