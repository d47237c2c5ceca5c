//! Measures the performance ratios of the README side by side in one run and prints them as a
//! Markdown table (and one JSON object per row on stderr).
//!
//! ```text
//! cargo build --release --no-default-features --examples
//! target/release/examples/perf_table [--quick] [--game | --executors | --shapes | --mud]
//! ```
//!
//! `--mud` times the mud preset with the global and the local equilibrium solver (one core).
//! `--game` ends with the mud preset live in a game app, tick by tick (median and worst).
//!
//! The throughput rows run the headless example (`headless`, next to this program) with the
//! foundation flags and read its `wall_seconds`, one process per run: Bevy's compute pool is
//! made once per process, so a thread count can only be chosen in a fresh one. The baseline
//! runs in this process, on the same steps. Every case is timed several times, the cases
//! interleaved (A B C A B C …), and the fastest repeat of each is kept, so a noisy shared
//! machine slows all of them alike.
//!
//! The rows marked "one core busy" run 200×200 and 1000×1000 (250 steps) on 1 thread, 2 dedicated
//! threads and 2 threads of the compute pool while another process (this program with `--burn`)
//! spins on one core, as a game's render or audio thread would.
//!
//! Two rows under the small-surfaces ratio split it, with the model alone (no plugin): rows
//! 32 points wide against rows 320 wide (one 32×3200 surface against one 320×320), then 100
//! separate 32×32 surfaces against that one 32×3200 surface.

#[path = "../benches/aos_baseline.rs"]
#[allow(dead_code, missing_docs)]
mod aos_baseline;

use std::time::{Duration, Instant};

use aos_baseline::AosSurface;
use bevy::prelude::*;
use bevy_mudcrack::headless::{headless_app_with_threads, run_fixed_steps};
use bevy_mudcrack::model::Kernel;
use bevy_mudcrack::plugin::Sleeping;
use bevy_mudcrack::plugin::TaskPoolExecutor;
use bevy_mudcrack::prelude::*;
use bevy_mudcrack::{Surface, ValueRange};

/// The foundation issue's flags: `--dt 0.05 --alpha 0.7 --damping 0.99 --shrink-rate 0.1
/// --k-min 0.5 --k-max 1.5 --strain-min 0.05 --strain-max 0.1 --mass 1`.
fn foundation(kernel: Kernel) -> SimParams {
    SimParams {
        dt: 0.05,
        alpha: 0.7,
        damping: 0.99,
        shrink_rate: 0.1,
        stiffness: ValueRange::new(0.5, 1.5),
        breaking_strain: ValueRange::new(0.05, 0.1),
        mass: 1.0,
        seed: 1,
        kernel,
        ..SimParams::default()
    }
}

fn grid(n: usize) -> Lattice {
    Lattice::grid(n, n).build().unwrap()
}

/// Best of `repeats` timings of each case, the cases interleaved.
fn best_of(repeats: usize, cases: &mut [&mut dyn FnMut() -> Duration]) -> Vec<f64> {
    let mut best = vec![f64::INFINITY; cases.len()];
    for _ in 0..repeats {
        for (b, case) in best.iter_mut().zip(cases.iter_mut()) {
            *b = b.min(case().as_secs_f64());
        }
    }
    best
}

/// [`foundation`]'s parameters as the headless example's flags (on its default grid: spacing
/// 1, the rim fixed).
fn foundation_flags() -> Vec<String> {
    let p = foundation(Kernel::Fast);
    let flags = [
        ("--seed", p.seed.to_string()),
        ("--dt", p.dt.to_string()),
        ("--alpha", p.alpha.to_string()),
        ("--damping", p.damping.to_string()),
        ("--shrink-rate", p.shrink_rate.to_string()),
        ("--k-min", p.stiffness.min.to_string()),
        ("--k-max", p.stiffness.max.to_string()),
        ("--strain-min", p.breaking_strain.min.to_string()),
        ("--strain-max", p.breaking_strain.max.to_string()),
        ("--mass", p.mass.to_string()),
        ("--spacing", "1".to_string()),
        ("--fixed", "rim".to_string()),
    ];
    flags
        .into_iter()
        .flat_map(|(flag, value)| [flag.to_string(), value])
        .collect()
}

/// The headless example's `wall_seconds` for `steps` steps of an `n`×`n` surface.
fn headless_run(n: usize, steps: u64, kernel: &str, threads: usize, bands: &str) -> Duration {
    let exe = std::env::current_exe().expect("own path");
    let headless = exe.with_file_name(format!("headless{}", std::env::consts::EXE_SUFFIX));
    let (n, steps, threads) = (n.to_string(), steps.to_string(), threads.to_string());
    let output = std::process::Command::new(&headless)
        .args(foundation_flags())
        .args(["--width", &n, "--height", &n, "--steps", &steps])
        .args([
            "--kernel",
            kernel,
            "--threads",
            &threads,
            "--band-threads",
            bands,
        ])
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "cannot run {} ({e}): build it first with \
                 `cargo build --release --no-default-features --examples`",
                headless.display()
            )
        });
    assert!(output.status.success(), "headless failed: {output:?}");
    let json: serde_json::Value = serde_json::from_slice(&output.stdout).expect("headless JSON");
    assert_eq!(
        json["threads"],
        threads.parse::<u64>().unwrap(),
        "thread count taken"
    );
    Duration::from_secs_f64(json["wall_seconds"].as_f64().expect("wall_seconds"))
}

fn aos_run(n: usize, steps: u64) -> Duration {
    let surface = Surface::new(grid(n), foundation(Kernel::Plain)).unwrap();
    let mut aos = AosSurface::from_surface(&surface);
    let start = Instant::now();
    for _ in 0..steps {
        aos.step();
    }
    start.elapsed()
}

/// Per-update time of an app, over `updates` updates after a warm-up.
fn per_update(app: &mut App, updates: u64) -> Duration {
    run_fixed_steps(app, 3);
    let start = Instant::now();
    run_fixed_steps(app, updates);
    start.elapsed() / updates as u32
}

/// A process that keeps one core busy (this program, run with `--burn`), as a game's render or
/// audio thread would; killed when dropped.
struct BusyCore(std::process::Child);

impl BusyCore {
    fn start() -> Self {
        let exe = std::env::current_exe().expect("own path");
        let child = std::process::Command::new(exe)
            .arg("--burn")
            .spawn()
            .expect("start the busy process");
        // Let it get going.
        std::thread::sleep(Duration::from_millis(100));
        Self(child)
    }
}

impl Drop for BusyCore {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn main() {
    if std::env::args().any(|a| a == "--burn") {
        // The busy process of `BusyCore`: spins until killed.
        let mut x = 0u64;
        loop {
            x = std::hint::black_box(x.wrapping_add(1));
        }
    }
    let quick = std::env::args().any(|a| a == "--quick");
    let only_game = std::env::args().any(|a| a == "--game");
    let only_executors = std::env::args().any(|a| a == "--executors");
    let only_shapes = std::env::args().any(|a| a == "--shapes");
    let only_mud = std::env::args().any(|a| a == "--mud");
    let (repeats, steps_small, steps_large) = if quick { (2, 200, 20) } else { (3, 1000, 1000) };
    let mut rows = Vec::new();
    let mut row = |name: String, value: f64, target: &str| {
        eprintln!(
            "{}",
            serde_json::json!({"case": name, "value": value, "target": target})
        );
        rows.push((name, value, target.to_string()));
    };

    if only_executors {
        executor_rows(repeats, steps_small, &mut row);
        print_table(rows);
        return;
    }
    if only_shapes {
        shape_rows(repeats, steps_small, &mut row);
        print_table(rows);
        return;
    }
    if only_mud {
        mud_rows(quick, &mut row);
        print_table(rows);
        return;
    }
    game_rows(repeats, if quick { 200 } else { 2000 }, &mut row);
    mud_game_rows(quick, &mut row);
    if only_game {
        print_table(rows);
        return;
    }

    for (n, steps) in [(200usize, steps_small), (1000, steps_large)] {
        let springs = Lattice::grid_spring_count(n, n).unwrap() as f64;
        let repeats = if n == 1000 { repeats.min(2) } else { repeats };
        let t = best_of(
            repeats,
            &mut [
                &mut || aos_run(n, steps),
                &mut || headless_run(n, steps, "plain", 1, "dedicated"),
                &mut || headless_run(n, steps, "fast", 1, "dedicated"),
                &mut || headless_run(n, steps, "fast", 2, "dedicated"),
                &mut || headless_run(n, steps, "fast", 2, "pool"),
            ],
        );
        let rate = |t: f64| springs * steps as f64 / t / 1e6;
        row(
            format!("{n}²: AoS baseline, M spring updates/s"),
            rate(t[0]),
            "",
        );
        row(
            format!("{n}²: plain kernel, 1 thread, ×AoS"),
            t[0] / t[1],
            "",
        );
        row(
            format!("{n}²: fast kernel, 1 thread, ×AoS"),
            t[0] / t[2],
            "",
        );
        row(
            format!("{n}²: fast kernel, 2 dedicated threads, ×AoS"),
            t[0] / t[3],
            "≥ 8",
        );
        row(
            format!("{n}²: fast kernel, 2 threads ÷ 1 thread"),
            t[2] / t[3],
            if n == 1000 { "≥ 1.8" } else { "" },
        );
        row(
            format!("{n}²: fast kernel, 2 threads of Bevy's compute pool, ×AoS"),
            t[0] / t[4],
            "",
        );
    }

    // The same runs while another process keeps one core busy: two band threads should be at
    // least as fast as one.
    for (n, steps) in [(200usize, steps_small), (1000, (steps_large / 4).max(20))] {
        let springs = Lattice::grid_spring_count(n, n).unwrap() as f64;
        let repeats = if n == 1000 { repeats.min(2) } else { repeats };
        let busy = BusyCore::start();
        let t = best_of(
            repeats,
            &mut [
                &mut || headless_run(n, steps, "fast", 1, "dedicated"),
                &mut || headless_run(n, steps, "fast", 2, "dedicated"),
                &mut || headless_run(n, steps, "fast", 2, "pool"),
            ],
        );
        drop(busy);
        let rate = |t: f64| springs * steps as f64 / t / 1e6;
        row(
            format!("{n}², one core busy: fast kernel, 1 thread, M spring updates/s"),
            rate(t[0]),
            "",
        );
        row(
            format!("{n}², one core busy: 2 dedicated threads ÷ 1 thread"),
            t[0] / t[1],
            "≥ 1",
        );
        row(
            format!("{n}², one core busy: 2 threads of Bevy's compute pool ÷ 1 thread"),
            t[0] / t[2],
            "",
        );
    }

    // 100 surfaces of 32×32 against one of 320×320: the same number of points.
    let updates = if quick { 50 } else { 200 };
    let mut small = headless_app_with_threads(MudPlugin::default(), None);
    for seed in 0..100 {
        small.world_mut().spawn(
            MudSurface::new(
                grid(32),
                SimParams {
                    seed,
                    ..foundation(Kernel::Fast)
                },
            )
            .unwrap(),
        );
    }
    let mut large = headless_app_with_threads(MudPlugin::default(), None);
    large
        .world_mut()
        .spawn(MudSurface::new(grid(320), foundation(Kernel::Fast)).unwrap());
    let t = best_of(
        repeats,
        &mut [&mut || per_update(&mut small, updates), &mut || {
            per_update(&mut large, updates)
        }],
    );
    row(
        "100 × 32² ÷ 1 × 320², per step".into(),
        t[0] / t[1],
        "≤ 1.5",
    );
    // Where that ratio comes from, with the model alone (no plugin): rows 32 points wide
    // against rows 320 wide (the same points), then 100 surfaces against one of their rows.
    let model_step = |surfaces: &mut Vec<Surface>| {
        let start = Instant::now();
        for _ in 0..updates {
            surfaces.iter_mut().for_each(Surface::step);
        }
        start.elapsed()
    };
    let surfaces = |count: u64, w: usize, h: usize| -> Vec<Surface> {
        (0..count)
            .map(|seed| {
                let lattice = Lattice::grid(w, h).build().unwrap();
                let p = SimParams {
                    seed,
                    ..foundation(Kernel::Fast)
                };
                Surface::new(lattice, p).unwrap()
            })
            .collect()
    };
    let (mut many, mut narrow, mut wide) = (
        surfaces(100, 32, 32),
        surfaces(1, 32, 3200),
        surfaces(1, 320, 320),
    );
    let t = best_of(
        repeats,
        &mut [
            &mut || model_step(&mut many),
            &mut || model_step(&mut narrow),
            &mut || model_step(&mut wide),
        ],
    );
    row(
        "  of which, model alone: 1 × 32×3200 ÷ 1 × 320² (rows 32 wide)".into(),
        t[1] / t[2],
        "",
    );
    row(
        "  of which, model alone: 100 × 32² ÷ 1 × 32×3200 (separate surfaces)".into(),
        t[0] / t[1],
        "",
    );

    // 1000 settled 32×32 surfaces beside one active 200×200 surface (drying so slowly that it
    // never settles): their share of its cost. Both timings are of the same app and the same
    // active surface, with the sleepers spawned (and left to fall asleep) and then despawned
    // again: two apps would hold the active surface's arrays at different places in memory,
    // and where they sit in their cache lines changes its step by several percent, more than
    // the sleepers cost.
    let active = SimParams {
        shrink_rate: 1e-4,
        ..SimParams::default()
    };
    let settled = SimParams {
        alpha: 1.0,
        ..SimParams::default()
    };
    let mut app = headless_app_with_threads(MudPlugin::default(), None);
    app.world_mut()
        .spawn(MudSurface::new(grid(200), active).unwrap());
    let (mut with_sleepers, mut alone) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..2 * repeats {
        let sleepers: Vec<Entity> = (0..1000)
            .map(|seed| {
                let p = SimParams {
                    seed,
                    ..settled.clone()
                };
                app.world_mut()
                    .spawn(MudSurface::new(grid(32), p).unwrap())
                    .id()
            })
            .collect();
        run_fixed_steps(&mut app, 64);
        let sleeping = app
            .world_mut()
            .query::<&Sleeping>()
            .iter(app.world())
            .count();
        assert_eq!(sleeping, 1000, "every settled surface is asleep");
        // The difference of two close timings: more updates than the other rows, so the
        // machine's noise does not swamp it.
        with_sleepers = with_sleepers.min(per_update(&mut app, 4 * updates).as_secs_f64());
        for sleeper in sleepers {
            app.world_mut().despawn(sleeper);
        }
        alone = alone.min(per_update(&mut app, 4 * updates).as_secs_f64());
    }
    row(
        "1000 sleeping 32² beside one active 200²: extra cost, % of the active one".into(),
        100.0 * (with_sleepers - alone).max(0.0) / alone,
        "< 5",
    );

    print_table(rows);
}

/// The model alone, stepping one surface in 2 bands on each executor: one thread, the plugin's
/// dedicated threads (a rayon pool) and a Bevy task pool, idle and with one core busy.
/// The mud preset (`SimParams::MUD`, 300 steps on a periodic grid jittered by 0.1, seed 1) on
/// one core with the global and the local equilibrium solver: seconds at each size, the
/// speed-up, and the exponent of time against the point count between the smallest and the
/// largest size each solver ran, and for the local solver between each size and the next. The
/// global solver runs the two smaller sizes only (200² takes it about ten minutes); the local
/// one runs up to 1000² (minutes). Each run once.
fn mud_rows(quick: bool, row: &mut impl FnMut(String, f64, &str)) {
    use bevy_mudcrack::model::EquilibriumSolver;
    let sizes: &[usize] = if quick {
        &[32, 48, 64]
    } else {
        &[64, 128, 200, 400, 1000]
    };
    let global_sizes = &sizes[..2];
    let solvers = [
        ("global", EquilibriumSolver::Global),
        ("local (radius 16)", EquilibriumSolver::Local { radius: 16 }),
    ];
    let mut times = vec![Vec::new(); solvers.len()];
    for &n in sizes {
        let lattice = Lattice::grid(n, n)
            .periodic()
            .jitter(0.1, 1)
            .build()
            .expect("a periodic grid");
        for (k, (name, solver)) in solvers.iter().enumerate() {
            if k == 0 && !global_sizes.contains(&n) {
                continue;
            }
            // No relaxation budget: each call of `run` completes its step, so every size runs
            // 300 whole steps (with the default budget a large surface's avalanches would carry
            // over calls and fewer steps would complete).
            let params = SimParams {
                solver: *solver,
                relaxation_budget: u32::MAX,
                ..SimParams::MUD
            };
            let mut surface = Surface::new(lattice.clone(), params).expect("the mud preset");
            let start = Instant::now();
            surface.run(300);
            let t = start.elapsed().as_secs_f64();
            times[k].push((n, t));
            row(format!("mud preset {n}², {name} solver, s"), t, "");
            row(
                format!("mud preset {n}², {name} solver, broken springs"),
                surface.springs().broken as f64,
                "",
            );
        }
        if let (Some(&(g, global)), Some(&(l, local))) = (times[0].last(), times[1].last())
            && g == n
            && l == n
        {
            row(
                format!("mud preset {n}², local ÷ global speed-up"),
                global / local,
                "",
            );
        }
    }
    // The exponent p of t ∝ N^p between two sizes (N = n²).
    let exponent = |(a, ta): (usize, f64), (b, tb): (usize, f64)| {
        (tb / ta).ln() / ((b * b) as f64 / (a * a) as f64).ln()
    };
    for (k, (name, _)) in solvers.iter().enumerate() {
        let (first, last) = (times[k][0], times[k][times[k].len() - 1]);
        row(
            format!(
                "mud preset, {name} solver, exponent of time against points ({}² to {}²)",
                first.0, last.0
            ),
            exponent(first, last),
            "≤ 1.2",
        );
    }
    let local = &times[1];
    for pair in local.windows(2).skip(1) {
        row(
            format!(
                "mud preset, local solver, exponent from {}² to {}²",
                pair[0].0, pair[1].0
            ),
            exponent(pair[0], pair[1]),
            "",
        );
    }
}

fn executor_rows(repeats: usize, steps: u64, row: &mut impl FnMut(String, f64, &str)) {
    let dedicated = bevy_mudcrack::model::fast::BandPool::new(2).expect("dedicated threads");
    let pool = bevy::tasks::TaskPoolBuilder::new().num_threads(2).build();
    let pool = TaskPoolExecutor(&pool);
    for (n, steps) in [(200usize, steps), (1000, (steps / 10).max(20))] {
        for busy in [false, true] {
            let _busy = busy.then(BusyCore::start);
            let surfaces: Vec<Surface> = (0..3)
                .map(|_| Surface::new(grid(n), foundation(Kernel::Fast)).unwrap())
                .collect();
            let mut s = surfaces.into_iter();
            let (mut one, mut own, mut bevy_pool) =
                (s.next().unwrap(), s.next().unwrap(), s.next().unwrap());
            let time = |run: &mut dyn FnMut()| {
                let start = Instant::now();
                for _ in 0..steps {
                    run();
                }
                start.elapsed()
            };
            let t = best_of(
                repeats,
                &mut [
                    &mut || time(&mut || one.step()),
                    &mut || time(&mut || own.step_with_bands(&dedicated, 2)),
                    &mut || time(&mut || bevy_pool.step_with_bands(&pool, 2)),
                ],
            );
            let what = if busy { ", one core busy" } else { "" };
            row(
                format!("{n}²{what}: model, 2 dedicated threads (rayon) ÷ 1 thread"),
                t[0] / t[1],
                "",
            );
            row(
                format!("{n}²{what}: model, 2 threads of a Bevy task pool ÷ 1 thread"),
                t[0] / t[2],
                "",
            );
        }
    }
}

/// Shaped and jittered lattices against the plain 200² grid, the model alone on one thread, per
/// live spring: a jittered grid (fast kernel, rest lengths spring by spring) and a disc cut from
/// the grid (its rows as runs of columns), on the fast kernel and on the plain one.
fn shape_rows(repeats: usize, steps: u64, row: &mut impl FnMut(String, f64, &str)) {
    // Each case takes a fraction of a second: three times the repeats, so that the best of them
    // is a quiet moment of the shared machine for every case.
    let repeats = 3 * repeats;
    let n = 200;
    let params = || SimParams {
        shrink_rate: 1e-4,
        ..foundation(Kernel::Fast)
    };
    let full = grid(n);
    let centre = full.bounds().center();
    let radius = 0.5 * full.bounds().width().min(full.bounds().height());
    let disc = Lattice::grid(n, n)
        .build_masked(|p| p.distance(centre) <= radius)
        .unwrap();
    let jittered = Lattice::grid(n, n).jitter(0.3, 1).build().unwrap();
    let per_spring = |lattice: &Lattice| lattice.spring_count() as f64;
    let (springs_full, springs_disc, springs_jittered) =
        (per_spring(&full), per_spring(&disc), per_spring(&jittered));
    let mut uniform = Surface::new(full, params()).unwrap();
    let mut plain = Surface::new(
        grid(n),
        SimParams {
            kernel: Kernel::Plain,
            ..params()
        },
    )
    .unwrap();
    let mut jittered = Surface::new(jittered, params()).unwrap();
    let mut disc_plain = Surface::new(
        disc.clone(),
        SimParams {
            kernel: Kernel::Plain,
            ..params()
        },
    )
    .unwrap();
    let mut disc = Surface::new(disc, params()).unwrap();
    let time = |surface: &mut Surface| {
        let start = Instant::now();
        surface.run(steps);
        start.elapsed()
    };
    let t = best_of(
        repeats,
        &mut [
            &mut || time(&mut uniform),
            &mut || time(&mut jittered),
            &mut || time(&mut plain),
            &mut || time(&mut disc),
            &mut || time(&mut disc_plain),
        ],
    );
    row(
        format!("{n}²: jittered grid ÷ uniform grid, fast kernel, time per spring"),
        (t[1] / springs_jittered) / (t[0] / springs_full),
        "≤ 1.3",
    );
    row(
        format!("{n}²: disc cut from the grid ÷ full grid, fast kernel, time per live spring"),
        (t[3] / springs_disc) / (t[0] / springs_full),
        "≤ 1.3",
    );
    row(
        format!("{n}²: disc ÷ full grid on the plain kernel, time per live spring"),
        (t[4] / springs_disc) / (t[2] / springs_full),
        "",
    );
}

fn print_table(rows: Vec<(String, f64, String)>) {
    println!("| case | measured | target |");
    println!("|---|---|---|");
    for (name, value, target) in rows {
        println!("| {name} | {value:.2} | {target} |");
    }
}

/// An app as a game has it: `MinimalPlugins` with Bevy's task pools and every schedule on the
/// multi-threaded executor (Bevy's default), one fixed tick per update; with the plugin and one
/// `n`×`n` surface, or (`None`) with neither.
fn game_app(n: Option<usize>) -> App {
    let mut app = App::new();
    app.add_plugins(MinimalPlugins)
        .insert_resource(bevy::time::TimeUpdateStrategy::FixedTimesteps(1));
    if let Some(n) = n {
        app.add_plugins(MudPlugin::default());
        app.world_mut()
            .spawn(MudSurface::new(grid(n), slow_drying()).unwrap());
    }
    app.finish();
    app.cleanup();
    app
}

/// The foundation parameters, drying so slowly that a surface neither breaks much nor falls
/// asleep while it is timed.
fn slow_drying() -> SimParams {
    SimParams {
        shrink_rate: 1e-4,
        ..foundation(Kernel::Fast)
    }
}

/// Per-update time of an app driven by plain `App::update` (a game's loop).
fn per_game_update(app: &mut App, updates: u64) -> Duration {
    for _ in 0..3 {
        app.update();
    }
    let start = Instant::now();
    for _ in 0..updates {
        app.update();
    }
    start.elapsed() / updates as u32
}

/// What a live mud surface costs a game per tick: `SimParams::MUD` on a periodic grid jittered
/// by 0.1 (128², 64² with `--quick`) in the game app, the plugin's default time bound on
/// avalanches, timed update by update until 300 steps are complete: unpaced (a step per tick
/// while the solver keeps up) and paced to dry in 20 s ([`DryingPace`]). Each time includes the
/// empty app's update (tens of µs).
fn mud_game_rows(quick: bool, row: &mut impl FnMut(String, f64, &str)) {
    use bevy_mudcrack::plugin::{DryingPace, SurfaceClock};
    let n = if quick { 64 } else { 128 };
    let lattice = Lattice::grid(n, n)
        .periodic()
        .jitter(0.1, 1)
        .build()
        .expect("a periodic grid");
    for (name, pace) in [
        ("a step per tick", None),
        (
            "dried in 20 s",
            Some(DryingPace::dried_in(20.0).expect("a valid pace")),
        ),
    ] {
        let mut app = App::new();
        app.add_plugins((MinimalPlugins, MudPlugin::default()))
            .insert_resource(bevy::time::TimeUpdateStrategy::FixedTimesteps(1));
        let mut surface = app
            .world_mut()
            .spawn(MudSurface::new(lattice.clone(), SimParams::MUD).expect("the mud preset"));
        if let Some(pace) = pace {
            surface.insert(pace);
        }
        let e = surface.id();
        app.finish();
        app.cleanup();
        let mut ticks = Vec::new();
        while app.world().get::<SurfaceClock>(e).map_or(300, |c| c.steps) < 300 {
            let start = Instant::now();
            app.update();
            ticks.push(start.elapsed().as_secs_f64() * 1e3);
        }
        let total: f64 = ticks.iter().sum();
        ticks.sort_by(f64::total_cmp);
        let at = |q: f64| ticks[((ticks.len() - 1) as f64 * q).round() as usize];
        let label = |what: &str| format!("mud preset {n}² live, {name}: {what}");
        row(label("ticks to 300 steps"), ticks.len() as f64, "");
        row(
            label("median tick, ms"),
            at(0.5),
            if n == 128 { "≤ 0.5" } else { "" },
        );
        row(label("99th percentile tick, ms"), at(0.99), "");
        row(
            label("worst tick, ms"),
            at(1.0),
            if n == 128 { "≤ 2" } else { "" },
        );
        row(label("all ticks, s"), total / 1e3, "");
    }
}

/// What one fixed step of the plugin costs a game (multi-threaded executor) against the same
/// step in the headless app (single-threaded executor) and the model alone.
fn game_rows(repeats: usize, updates: u64, row: &mut impl FnMut(String, f64, &str)) {
    for n in [16usize, 112] {
        let mut empty = game_app(None);
        let mut game = game_app(Some(n));
        let mut headless = headless_app_with_threads(MudPlugin::default(), None);
        headless
            .world_mut()
            .spawn(MudSurface::new(grid(n), slow_drying()).unwrap());
        let mut model = Surface::new(grid(n), slow_drying()).unwrap();
        let t = best_of(
            repeats,
            &mut [
                &mut || per_game_update(&mut empty, updates),
                &mut || per_game_update(&mut game, updates),
                &mut || per_update(&mut headless, updates),
                &mut || {
                    let start = Instant::now();
                    for _ in 0..updates {
                        model.step();
                    }
                    start.elapsed() / updates as u32
                },
            ],
        );
        let us = |t: f64| t * 1e6;
        row(
            format!("{n}², game app (multi-threaded executor): one fixed step, µs"),
            us(t[1]),
            "",
        );
        row(
            format!("{n}², game app: plugin overhead (step − empty app − model step), µs"),
            us(t[1] - t[0] - t[3]),
            if n == 16 { "≤ 30" } else { "" },
        );
        row(
            format!("{n}², headless app (single-threaded executor): one fixed step, µs"),
            us(t[2]),
            "",
        );
        row(
            format!("{n}², game app step ÷ headless step"),
            t[1] / t[2],
            if n == 112 { "≤ 1.5" } else { "" },
        );
        row(
            format!("{n}², game app: (step − empty app step) ÷ headless step"),
            (t[1] - t[0]) / t[2],
            "",
        );
    }
}
