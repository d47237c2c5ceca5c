//! The plugin in a headless App: fixed-step counting, independence of surfaces, determinism,
//! break messages, pause, single step and reset.

mod common;

use bevy::app::{TaskPoolOptions, TaskPoolThreadAssignmentPolicy};
use bevy::prelude::*;
use bevy::tasks::ComputeTaskPool;
use bevy::transform::TransformPlugin;
use bevy_mudcrack::BandThreads;
use bevy_mudcrack::headless::{headless_app, headless_app_with_threads, run_fixed_steps};
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::{MudSystems, Surface};

fn lattice(w: usize, h: usize) -> Lattice {
    Lattice::grid(w, h).build().unwrap()
}

/// Parameters that crack within a few hundred steps (fast drying: s·Δt = 0.005 per step).
fn quick(seed: u64) -> SimParams {
    SimParams {
        seed,
        dt: 0.05,
        alpha: 0.7,
        damping: 0.99,
        shrink_rate: 0.1,
        ..SimParams::default()
    }
}

fn spawn(app: &mut App, w: usize, h: usize, seed: u64) -> Entity {
    app.world_mut()
        .spawn(MudSurface::new(lattice(w, h), quick(seed)).unwrap())
        .id()
}

fn positions(app: &App, e: Entity) -> Vec<Vec2> {
    app.world()
        .get::<SurfacePoints>(e)
        .unwrap()
        .positions
        .clone()
}

fn alive(app: &App, e: Entity) -> Vec<bool> {
    app.world().get::<SurfaceSprings>(e).unwrap().alive.clone()
}

fn bits(p: &[Vec2]) -> Vec<(u32, u32)> {
    p.iter().map(|v| (v.x.to_bits(), v.y.to_bits())).collect()
}

#[test]
fn n_updates_run_exactly_n_steps_of_the_model() {
    let mut app = headless_app(MudPlugin::default());
    let e = spawn(&mut app, 24, 20, 5);
    for n in [1u64, 2, 10, 100] {
        let before = app.world().get::<SurfaceClock>(e).unwrap().steps;
        run_fixed_steps(&mut app, n);
        let clock = *app.world().get::<SurfaceClock>(e).unwrap();
        assert_eq!(clock.steps, before + n);
    }
    let clock = *app.world().get::<SurfaceClock>(e).unwrap();
    assert!(
        (clock.time - 113.0 * f64::from(0.05f32)).abs() < 1e-9,
        "time {}",
        clock.time
    );

    // The same 113 steps outside Bevy give bit-identical state: the plugin runs the model.
    let mut model = Surface::new(lattice(24, 20), quick(5)).unwrap();
    model.run(113);
    assert_eq!(bits(&positions(&app, e)), bits(&model.points().positions));
    assert_eq!(alive(&app, e), model.springs().alive);
    assert!(
        model.springs().broken > 0,
        "the run is long enough to break springs"
    );
}

#[test]
fn two_surfaces_do_not_affect_each_other() {
    let mut alone = headless_app(MudPlugin::default());
    let a = spawn(&mut alone, 30, 30, 1);
    run_fixed_steps(&mut alone, 300);

    let mut pair = headless_app(MudPlugin::default());
    let b = spawn(&mut pair, 17, 40, 99);
    let a2 = spawn(&mut pair, 30, 30, 1);
    pair.world_mut()
        .entity_mut(a2)
        .insert(Transform::from_xyz(50.0, 0.0, 0.0));
    run_fixed_steps(&mut pair, 300);

    // And the other one of the pair alone, too: neither surface changes the other.
    let mut other = headless_app(MudPlugin::default());
    let b_alone = spawn(&mut other, 17, 40, 99);
    run_fixed_steps(&mut other, 300);

    assert_eq!(bits(&positions(&alone, a)), bits(&positions(&pair, a2)));
    assert_eq!(alive(&alone, a), alive(&pair, a2));
    assert!(
        bits(&positions(&other, b_alone)) == bits(&positions(&pair, b)),
        "the 17×40 surface moved differently beside the 30×30 one"
    );
    assert!(
        alive(&other, b_alone) == alive(&pair, b),
        "the 17×40 surface cracked differently beside the 30×30 one"
    );
    // Both cracked, so the comparison covers breaking.
    for (app, e) in [(&pair, a2), (&pair, b)] {
        assert!(alive(app, e).iter().any(|&x| !x), "surface {e} cracked");
    }
}

/// Four small surfaces stepped side by side, one large enough to have its rows split across
/// the compute pool, and a disc cut from a grid as large, after 300 steps: each one's positions
/// (as bits) and live flags.
fn side_by_side_surfaces(threads: Option<usize>, band_threads: BandThreads) -> Vec<SurfaceState> {
    let plugin = MudPlugin::default().with_band_threads(band_threads);
    let mut app = headless_app_with_threads(plugin, threads);
    let mut es: Vec<Entity> = (0..4).map(|i| spawn(&mut app, 32, 32, 7 + i)).collect();
    es.push(spawn(&mut app, 110, 110, 3));
    let builder = Lattice::grid(150, 150);
    let centre = builder.grid_rect().center();
    let disc = builder
        .build_masked(|p| p.distance(centre) <= 64.0)
        .unwrap();
    es.push(
        app.world_mut()
            .spawn(MudSurface::new(disc, quick(5)).unwrap())
            .id(),
    );
    for &e in &es[4..] {
        assert!(
            app.world().get::<SurfaceSprings>(e).unwrap().len()
                >= bevy_mudcrack::plugin::PARALLEL_SPRINGS
        );
    }
    run_fixed_steps(&mut app, 300);
    for &e in &es {
        assert!(
            app.world().get::<SurfaceSprings>(e).unwrap().broken > 0,
            "every surface cracks in 300 steps"
        );
    }
    es.iter()
        .map(|&e| (bits(&positions(&app, e)), alive(&app, e)))
        .collect()
}

type SurfaceState = (Vec<(u32, u32)>, Vec<bool>);

/// A hash of [`side_by_side_surfaces`]'s result. `DefaultHasher::new` has fixed keys, so it is the
/// same in every process of this test binary.
fn state_hash(state: &[SurfaceState]) -> u64 {
    use std::hash::{DefaultHasher, Hash, Hasher};
    let mut hasher = DefaultHasher::new();
    state.hash(&mut hasher);
    hasher.finish()
}

#[test]
fn same_seed_is_bit_identical_on_any_number_of_dedicated_threads() {
    // The dedicated threads are the plugin's own, made per app, so their count is real here.
    // (This process's compute pool is whichever one the first test in it made; see the next
    // test for the pool's thread count.)
    let run = |band_threads| side_by_side_surfaces(Some(1), band_threads);
    let one = run(BandThreads::ComputePool);
    assert_eq!(
        one,
        run(BandThreads::ComputePool),
        "two runs of the same seed"
    );
    for threads in [2, 3] {
        let dedicated = common::within(120, "a run on dedicated threads", move || {
            run(BandThreads::dedicated(threads))
        });
        assert_eq!(
            one, dedicated,
            "the compute pool against {threads} dedicated threads"
        );
    }
}

/// Set in a child process of [`same_seed_is_bit_identical_on_1_2_3_compute_threads`]: the
/// number of threads its compute pool must have.
const COMPUTE_THREADS_VAR: &str = "BEVY_MUDCRACK_TEST_COMPUTE_THREADS";
/// What the child prints before the hash of its state.
const HASH_PREFIX: &str = "side-by-side surfaces state hash: ";

#[test]
fn same_seed_is_bit_identical_on_1_2_3_compute_threads() {
    // Bevy's compute pool is made once per process (the first to make it wins), so each thread
    // count runs in a process of its own: this test binary again, running only this test.
    if let Ok(threads) = std::env::var(COMPUTE_THREADS_VAR) {
        let threads: usize = threads.parse().expect(COMPUTE_THREADS_VAR);
        // Before anything else in the process: the pools, with exactly `threads` compute
        // threads.
        TaskPoolOptions {
            compute: TaskPoolThreadAssignmentPolicy {
                min_threads: threads,
                max_threads: threads,
                ..TaskPoolOptions::default().compute
            },
            ..TaskPoolOptions::default()
        }
        .create_default_pools();
        assert_eq!(
            ComputeTaskPool::get().thread_num(),
            threads,
            "threads of this process's compute pool"
        );
        let state = side_by_side_surfaces(Some(threads), BandThreads::ComputePool);
        assert_eq!(
            bevy_mudcrack::headless::compute_threads(),
            threads,
            "the simulation ran on the pool made above"
        );
        println!("{HASH_PREFIX}{:016x}", state_hash(&state));
        return;
    }
    let exe = std::env::current_exe().unwrap();
    let name = "same_seed_is_bit_identical_on_1_2_3_compute_threads";
    let hashes: Vec<(usize, String)> = [1usize, 2, 3]
        .into_iter()
        .map(|threads| {
            let out = std::process::Command::new(&exe)
                .args([name, "--exact", "--nocapture", "--test-threads=1"])
                .env(COMPUTE_THREADS_VAR, threads.to_string())
                .output()
                .unwrap();
            let (stdout, stderr) = (
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr),
            );
            assert!(
                out.status.success(),
                "the child on {threads} compute threads failed ({}):\n{stdout}\n{stderr}",
                out.status
            );
            let found: Vec<&str> = stdout
                .lines()
                .filter_map(|l| l.split_once(HASH_PREFIX).map(|(_, hash)| hash.trim()))
                .collect();
            assert_eq!(
                found.len(),
                1,
                "one hash from the child on {threads} compute threads:\n{stdout}\n{stderr}"
            );
            (threads, found[0].to_owned())
        })
        .collect();
    for (threads, hash) in &hashes[1..] {
        assert_eq!(
            hash, &hashes[0].1,
            "{threads} compute threads against 1 (hashes of the five surfaces' states)"
        );
    }
}

#[test]
fn another_seed_gives_another_pattern() {
    let mut app = headless_app(MudPlugin::default());
    let a = spawn(&mut app, 40, 40, 1);
    let b = spawn(&mut app, 40, 40, 2);
    run_fixed_steps(&mut app, 500);
    let (pa, pb) = (alive(&app, a), alive(&app, b));
    let broken = |v: &[bool]| v.iter().filter(|&&x| !x).count();
    assert!(broken(&pa) > 0 && broken(&pb) > 0);
    let differ = pa.iter().zip(&pb).filter(|(x, y)| x != y).count();
    assert!(
        differ > broken(&pa) / 4,
        "only {differ} springs differ between the two seeds"
    );
}

/// Every break message seen, in order.
#[derive(Resource, Default)]
struct Heard(Vec<SpringBroken>);

fn listen(mut reader: MessageReader<SpringBroken>, mut heard: ResMut<Heard>) {
    heard.0.extend(reader.read().copied());
}

#[test]
fn one_break_message_per_broken_spring() {
    let mut app = headless_app(MudPlugin::default());
    app.add_plugins(TransformPlugin)
        .init_resource::<Heard>()
        .add_systems(FixedUpdate, listen.after(MudSystems::Writeback));
    let a = spawn(&mut app, 30, 30, 3);
    let b = spawn(&mut app, 20, 20, 4);
    let offset = Vec3::new(100.0, -20.0, 5.0);
    app.world_mut()
        .entity_mut(b)
        .insert(Transform::from_translation(offset));
    run_fixed_steps(&mut app, 600);

    let heard = &app.world().resource::<Heard>().0;
    for e in [a, b] {
        let springs = app.world().get::<SurfaceSprings>(e).unwrap();
        let mut seen = vec![0u32; springs.len()];
        for m in heard.iter().filter(|m| m.surface == e) {
            seen[m.spring as usize] += 1;
            assert!(!springs.alive[m.spring as usize]);
            assert!(m.time >= 0.0 && m.time < 600.0 * 0.05);
        }
        assert!(springs.broken > 0);
        for (i, &n) in seen.iter().enumerate() {
            assert_eq!(
                n,
                u32::from(!springs.alive[i]),
                "spring {i} heard {n} times"
            );
        }
    }
    // World positions follow the surface's transform.
    let m = heard.iter().find(|m| m.surface == b).unwrap();
    let world = m.local_position.extend(0.0) + offset;
    assert!(
        m.position.distance(world) < 1e-4,
        "{} vs {world}",
        m.position
    );
}

#[test]
fn pause_single_step_resume_and_reset() {
    let mut app = headless_app(MudPlugin::default());
    let e = spawn(&mut app, 20, 20, 8);
    let steps = |app: &App| app.world().get::<SurfaceClock>(e).unwrap().steps;
    fn control(app: &mut App, e: Entity) -> Mut<'_, SurfaceControl> {
        app.world_mut().get_mut::<SurfaceControl>(e).unwrap()
    }
    let start = positions(&app, e);

    run_fixed_steps(&mut app, 5);
    control(&mut app, e).pause();
    run_fixed_steps(&mut app, 10);
    assert_eq!(steps(&app), 5, "a paused surface does not step");
    let frozen = positions(&app, e);

    control(&mut app, e).step_once();
    control(&mut app, e).step_once();
    run_fixed_steps(&mut app, 5);
    assert_eq!(steps(&app), 7, "two single steps, one per tick");
    assert_ne!(positions(&app, e), frozen);

    control(&mut app, e).resume();
    run_fixed_steps(&mut app, 3);
    assert_eq!(steps(&app), 10);

    run_fixed_steps(&mut app, 400);
    let broken_before = app.world().get::<SurfaceSprings>(e).unwrap().broken;
    assert!(broken_before > 0);
    let k_before = app
        .world()
        .get::<SurfaceSprings>(e)
        .unwrap()
        .stiffness
        .clone();

    // Reset with the same seed: back to the start, the same springs.
    control(&mut app, e).pause();
    control(&mut app, e).reset();
    run_fixed_steps(&mut app, 1);
    assert_eq!(steps(&app), 0);
    assert_eq!(positions(&app, e), start);
    let springs = app.world().get::<SurfaceSprings>(e).unwrap();
    assert_eq!(springs.broken, 0);
    assert_eq!(springs.stiffness, k_before);

    // Reset with a new seed: new springs, and the seed is kept in the parameters.
    control(&mut app, e).reset_with_seed(1234);
    run_fixed_steps(&mut app, 1);
    assert_ne!(
        app.world().get::<SurfaceSprings>(e).unwrap().stiffness,
        k_before
    );
    assert_eq!(
        app.world().get::<MudSurface>(e).unwrap().params().seed,
        1234
    );
}

#[test]
fn parameter_changes_apply_and_invalid_ones_are_refused() {
    let mut app = headless_app(MudPlugin::default());
    let e = spawn(&mut app, 10, 10, 1);
    run_fixed_steps(&mut app, 1);
    let mut surface = app.world_mut().get_mut::<MudSurface>(e).unwrap();
    let bad = SimParams {
        alpha: 0.0,
        ..surface.params().clone()
    };
    let err = surface.set_params(bad).unwrap_err();
    assert_eq!(err.field, "alpha");
    let good = SimParams {
        alpha: 0.5,
        mass: 2.0,
        ..surface.params().clone()
    };
    surface.set_params(good).unwrap();
    run_fixed_steps(&mut app, 1);
    let springs = app.world().get::<SurfaceSprings>(e).unwrap();
    assert!(
        springs
            .target_lengths
            .iter()
            .zip(&springs.initial_lengths)
            .all(|(t, l0)| *t == 0.5 * l0)
    );
    assert!(
        app.world()
            .get::<SurfacePoints>(e)
            .unwrap()
            .masses
            .iter()
            .all(|&m| m == 2.0)
    );
}
