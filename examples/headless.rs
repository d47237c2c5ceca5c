//! Runs one surface through the plugin's real fixed-step schedule with no window and prints one
//! JSON object with the results.
//!
//! ```text
//! cargo run --release --no-default-features --example headless -- --width 200 --height 200 \
//!     --steps 1000 --seed 1 --dt 0.05 --alpha 0.7 --damping 0.99 --shrink-rate 0.1 \
//!     --k-min 0.5 --k-max 1.5 --strain-min 0.05 --strain-max 0.1 --mass 1 --spacing 1 --fixed rim
//! ```
//!
//! The flags and the JSON field names are a contract other tools rely on: extend them, never
//! rename them. A bad flag or value prints one line on stderr and exits with code 2.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use bevy_mudcrack::bake::{BakeSettings, surface_material};
use bevy_mudcrack::crack_edges::{EdgeDrawing, edge_turns};
use bevy_mudcrack::headless::{headless_app_with_threads, run_fixed_steps};
use bevy_mudcrack::model::Kernel;
use bevy_mudcrack::model::analysis::{CrackStats, JunctionKind};
use bevy_mudcrack::model::{
    DEFAULT_RELAXATION_BUDGET, EquilibriumSolver, Scheme, Substeps, Substrate, stable_step,
};
use bevy_mudcrack::plugin::{BandThreads, SurfaceHealth};
use bevy_mudcrack::prelude::*;
use clap::{Parser, ValueEnum};

/// The library's default parameters, which every model flag defaults to.
const DEFAULTS: SimParams = SimParams::DEFAULT;

/// Which points of the grid are held in place.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum Fixed {
    /// The outer rim.
    Rim,
    /// None: the surface floats.
    None,
}

/// Simulate one drying surface headless and print the results as JSON.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    /// Points per row.
    #[arg(long, default_value_t = 200)]
    width: usize,
    /// Rows of points.
    #[arg(long, default_value_t = 200)]
    height: usize,
    /// Fixed steps to run.
    #[arg(long, default_value_t = 1000)]
    steps: u64,
    /// Seed of the per-spring stiffness and breaking strain.
    #[arg(long, default_value_t = DEFAULTS.seed)]
    seed: u64,
    /// Time step Δt of one model step.
    #[arg(long, default_value_t = DEFAULTS.dt)]
    dt: f32,
    /// Minimum length factor α, in (0, 1].
    #[arg(long, default_value_t = DEFAULTS.alpha)]
    alpha: f32,
    /// Velocity damping μ per step, in (0, 1].
    #[arg(long, default_value_t = DEFAULTS.damping)]
    damping: f32,
    /// Shrink rate s, ≥ 0.
    #[arg(long, default_value_t = DEFAULTS.shrink_rate)]
    shrink_rate: f32,
    /// Smallest spring stiffness.
    #[arg(long, default_value_t = DEFAULTS.stiffness.min)]
    k_min: f32,
    /// Largest spring stiffness.
    #[arg(long, default_value_t = DEFAULTS.stiffness.max)]
    k_max: f32,
    /// Smallest breaking strain.
    #[arg(long, default_value_t = DEFAULTS.breaking_strain.min)]
    strain_min: f32,
    /// Largest breaking strain.
    #[arg(long, default_value_t = DEFAULTS.breaking_strain.max)]
    strain_max: f32,
    /// Mass of every point.
    #[arg(long, default_value_t = DEFAULTS.mass)]
    mass: f32,
    /// Distance between neighbouring points.
    #[arg(long, default_value_t = 1.0)]
    spacing: f32,
    /// Which points are fixed.
    #[arg(long, value_enum, default_value_t = Fixed::Rim)]
    fixed: Fixed,
    /// Time-stepping scheme: `seed` (the model's own step), `exact` (damping per second, exact
    /// shrink) or `quasistatic` (relaxed to equilibrium every step).
    #[arg(long, value_enum, default_value_t = SchemeArg::Seed)]
    scheme: SchemeArg,
    /// Substeps per step: a count ≥ 1, or `auto` (as many as the stable step needs).
    #[arg(long, default_value = "1", value_parser = parse_substeps)]
    substeps: Substeps,
    /// Quasistatic scheme: relative force residual at which a relaxation stops.
    #[arg(long, default_value_t = 1e-6)]
    tolerance: f32,
    /// Quasistatic scheme: relax only this many lattice hops around each break
    /// (`EquilibriumSolver::Local`), the whole surface once an avalanche has run; 0 relaxes the
    /// whole surface after every break (`EquilibriumSolver::Global`).
    #[arg(long, default_value_t = 0)]
    window_radius: u32,
    /// Quasistatic scheme: most relaxations one tick runs (`SimParams::relaxation_budget`); an
    /// avalanche that needs more goes on at the next tick, and its step completes (the JSON's
    /// `steps` counts it) when it ends. 0: no limit, so every tick completes a step.
    #[arg(long, default_value_t = DEFAULT_RELAXATION_BUDGET)]
    relaxation_budget: u32,
    /// Quasistatic scheme: the plugin's time bound per tick on an avalanche, in milliseconds
    /// (`StepBudget::avalanche_time_per_tick`): past it a step stops between two iterations of
    /// its solver and goes on at the next tick. 0 (the default): none, so that ticks and steps
    /// depend on the relaxation budget alone, not on the machine's speed.
    #[arg(long, default_value_t = 0.0, value_parser = non_negative_ms)]
    avalanche_ms: f64,
    /// Exact scheme: damping rate γ per second (default −ln(μ)/Δt, the original scheme's damping
    /// at this Δt).
    #[arg(long)]
    damping_per_second: Option<f32>,
    /// Threads that run the simulation (default: as many as Bevy's compute pool has, 1 on 2
    /// cores): the compute pool's, and the dedicated band threads' (at most 64). Results are
    /// bit-identical at any count.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    threads: Option<u32>,
    /// Which threads split a large surface's rows: `pool` (Bevy's compute pool, whose idle
    /// threads sleep) or `dedicated` (a rayon pool of the plugin's own, whose threads look for
    /// work a while before they sleep; `spinning` is the old name of the same). The pool is the
    /// default: it degrades better while other processes hold the cores (see the README's
    /// Performance section).
    #[arg(long, value_enum, default_value_t = BandThreadsArg::Pool)]
    band_threads: BandThreadsArg,
    /// Implementation of the original step: `fast` (row-streamed, multi-threaded) or `plain` (the
    /// three passes exactly as written).
    #[arg(long, value_enum, default_value_t = KernelArg::Fast)]
    kernel: KernelArg,
    /// Substrate tether stiffness k_s (`SimParams::substrate`; 0: no substrate).
    #[arg(long, default_value_t = 0.0)]
    substrate_stiffness: f32,
    /// Friction threshold of a tether: the force past which its anchor slides (default: never).
    #[arg(long, default_value_t = f32::INFINITY)]
    slip_force: f32,
    /// Distance from its anchor at which a tether breaks (default: never).
    #[arg(long, default_value_t = f32::INFINITY)]
    detach_distance: f32,
    /// Wet/dry cycles after the first drying: each rewets the surface (`SurfaceControl::rewet`),
    /// runs `--cycle-steps` steps, dries it (`SurfaceControl::dry`) and runs `--cycle-steps`
    /// steps more.
    #[arg(long, default_value_t = 0)]
    cycles: u32,
    /// Steps of each half of a wet/dry cycle.
    #[arg(long, default_value_t = 1000)]
    cycle_steps: u32,
    /// Fraction of its breaking strain a crack heals to on rewetting (0: cracks stay open).
    #[arg(long, default_value_t = 0.5)]
    heal: f32,
    /// Wrap the grid's rows and columns around (a torus, `LatticeBuilder::periodic`): no point
    /// is fixed (`--fixed` is ignored), the height must be even and both sides at least 4, and
    /// the plain kernel runs.
    #[arg(long)]
    periodic: bool,
    /// Jitter every point by up to this many spacings (0 to 0.45, `LatticeBuilder::jitter`),
    /// seeded with `--seed`.
    #[arg(long, default_value_t = 0.0)]
    jitter: f32,
    /// Cut the grid to the largest disc centred in it (`LatticeBuilder::build_masked`): a
    /// puddle instead of a rectangle. `--fixed rim` fixes the disc's own rim; the fast kernel
    /// still runs.
    #[arg(long)]
    disc: bool,
    /// Add the crack statistics of the final pattern (`model::analysis::CrackStats`) as a
    /// `stats` object (see docs/analysis.md).
    #[arg(long)]
    stats: bool,
    /// Add the turning angles along the final pattern's plate edges as an `edge_turns` object:
    /// drawn as whole triangles (`triangles`, before 0.6), as the pieces the mud layer draws at
    /// smooth crossings (`pieces`) and with the default edge roughness (`pieces_rough`), see
    /// `crack_edges::edge_turns`.
    #[arg(long)]
    edge_turns: bool,
}

/// The `--band-threads` choices.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum BandThreadsArg {
    /// `BandThreads::Dedicated`.
    Dedicated,
    /// The old name of `dedicated` (the plugin's spinning threads, which a rayon pool replaced).
    Spinning,
    /// `BandThreads::ComputePool`.
    Pool,
}

/// The `--kernel` choices.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum KernelArg {
    /// The fast kernel.
    Fast,
    /// The plain kernel.
    Plain,
}

/// The `--scheme` choices.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum SchemeArg {
    /// The original scheme (`Scheme::Original`), the model's own step; `original` reads as the
    /// same, and the JSON keeps `"seed"`.
    #[value(alias = "original")]
    Seed,
    /// Damping per second and the exact shrink.
    Exact,
    /// Relaxed to equilibrium every step, one break at a time.
    Quasistatic,
}

/// Parses `--substeps`: `auto` or a count ≥ 1.
fn parse_substeps(text: &str) -> Result<Substeps, String> {
    if text.eq_ignore_ascii_case("auto") {
        return Ok(Substeps::Auto);
    }
    match text.parse::<u32>() {
        Ok(n) if n >= 1 => Ok(Substeps::Fixed(n)),
        _ => Err(format!("`{text}` is not a count >= 1 or `auto`")),
    }
}

/// A time in milliseconds: finite and at least 0, and at most an hour.
fn non_negative_ms(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(ms) if (0.0..=3.6e6).contains(&ms) => Ok(ms),
        _ => Err(format!(
            "`{text}` is not a time in milliseconds from 0 to 3600000"
        )),
    }
}

impl Cli {
    /// The scheme the flags ask for.
    fn scheme(&self) -> Scheme {
        match self.scheme {
            SchemeArg::Seed => Scheme::Original,
            SchemeArg::Exact => Scheme::Exact {
                damping_per_second: self
                    .damping_per_second
                    .unwrap_or(-self.damping.ln() / self.dt),
            },
            SchemeArg::Quasistatic => Scheme::Quasistatic {
                tolerance: self.tolerance,
            },
        }
    }
}

/// Prints a one-line error and returns exit code 2.
fn usage_error(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(2)
}

/// The `stats` object: the scalar statistics, the orientation histogram and the junctions'
/// largest angles in 10° bins (the junctions themselves would make the line long).
fn stats_json(stats: &CrackStats) -> serde_json::Value {
    let mut largest_angle_histogram = [0u32; 18];
    for j in &stats.junctions {
        let largest = j.angles.iter().copied().fold(0.0, f32::max);
        largest_angle_histogram[((largest / 10.0) as usize).min(17)] += 1;
    }
    let t_junctions = stats
        .junctions
        .iter()
        .filter(|j| j.kind == JunctionKind::T)
        .count();
    serde_json::json!({
        "crack_area_fraction": stats.crack_area_fraction,
        "total_area": stats.total_area,
        "crack_area": stats.crack_area,
        "cells": stats.cells,
        "rim_cells": stats.rim_cells,
        "rim_cell_area": stats.rim_cell_area,
        "mean_cell_area": stats.mean_cell_area,
        "cell_areas": stats.cell_areas,
        "mean_corners": stats.mean_corners,
        "mean_neighbours": stats.mean_neighbours,
        "junctions": stats.junctions.len(),
        "t_junctions": t_junctions,
        "y_junctions": stats.junctions.len() - t_junctions,
        "t_share": stats.t_share,
        "largest_angle_histogram": largest_angle_histogram,
        "specks": stats.specks,
        "speck_share": stats.speck_share,
        "crack_length": stats.crack_length,
        "orientation_histogram": stats.orientation_histogram,
        "orientation_max_over_min": stats.orientation_max_over_min,
    })
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help and --version.
            print!("{e}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            let text = e.to_string();
            let line = text.lines().next().unwrap_or("invalid arguments");
            return usage_error(line.trim_start_matches("error: "));
        }
    };
    let params = SimParams {
        alpha: cli.alpha,
        damping: cli.damping,
        shrink_rate: cli.shrink_rate,
        dt: cli.dt,
        stiffness: ValueRange::new(cli.k_min, cli.k_max),
        breaking_strain: ValueRange::new(cli.strain_min, cli.strain_max),
        mass: cli.mass,
        seed: cli.seed,
        kernel: match cli.kernel {
            KernelArg::Fast => Kernel::Fast,
            KernelArg::Plain => Kernel::Plain,
        },
        ..SimParams::default()
    };
    let params = SimParams {
        scheme: cli.scheme(),
        substeps: cli.substeps,
        solver: match cli.window_radius {
            0 => EquilibriumSolver::Global,
            radius => EquilibriumSolver::Local { radius },
        },
        relaxation_budget: match cli.relaxation_budget {
            0 => u32::MAX,
            budget => budget,
        },
        substrate: Substrate {
            stiffness: cli.substrate_stiffness,
            slip_force: cli.slip_force,
            detach_distance: cli.detach_distance,
        },
        ..params
    };
    let fixed = match cli.fixed {
        Fixed::Rim => FixedPoints::Rim,
        Fixed::None => FixedPoints::None,
    };
    let builder = Lattice::grid(cli.width, cli.height)
        .spacing(cli.spacing)
        .fixed(fixed)
        .jitter(cli.jitter, cli.seed);
    let builder = if cli.periodic {
        builder.periodic()
    } else {
        builder
    };
    let lattice = if cli.disc {
        let area = builder.grid_rect();
        let (centre, radius) = (area.center(), 0.5 * area.width().min(area.height()));
        builder.build_masked(|p| p.distance(centre) <= radius)
    } else {
        builder.build()
    };
    let bundle = match lattice
        .map_err(SurfaceError::from)
        .and_then(|lattice| MudSurface::new(lattice, params.clone()))
    {
        Ok(bundle) => bundle,
        Err(e) => return usage_error(e),
    };

    if !(0.0..=1.0).contains(&cli.heal) {
        return usage_error(format!(
            "--heal = {} is out of range: it must be in [0, 1]",
            cli.heal
        ));
    }
    let threads = cli.threads.map(|n| n as usize);
    let band_threads = match cli.band_threads {
        // 0: as many as the compute pool has.
        BandThreadsArg::Dedicated | BandThreadsArg::Spinning => {
            BandThreads::dedicated(threads.unwrap_or(0))
        }
        BandThreadsArg::Pool => BandThreads::ComputePool,
    };
    let avalanche =
        (cli.avalanche_ms > 0.0).then(|| Duration::from_secs_f64(cli.avalanche_ms / 1e3));
    let plugin = MudPlugin::default()
        .with_band_threads(band_threads)
        .with_avalanche_time_per_tick(avalanche);
    let mut app = headless_app_with_threads(plugin, threads);
    let surface = app.world_mut().spawn(bundle).id();
    // The stable step of the surface as spawned, and whether its steps are certainly unstable.
    let stable = {
        let world = app.world();
        let points = world.get::<SurfacePoints>(surface).expect("surface exists");
        let springs = world
            .get::<SurfaceSprings>(surface)
            .expect("surface exists");
        stable_step(points, springs, &params)
    };
    let dt_crit = stable.dt_crit;

    let start = Instant::now();
    run_fixed_steps(&mut app, cli.steps);
    for _ in 0..cli.cycles {
        let mut control = app
            .world_mut()
            .get_mut::<SurfaceControl>(surface)
            .expect("surface exists");
        control.rewet(cli.heal);
        run_fixed_steps(&mut app, cli.cycle_steps as u64);
        let mut control = app
            .world_mut()
            .get_mut::<SurfaceControl>(surface)
            .expect("surface exists");
        control.dry();
        run_fixed_steps(&mut app, cli.cycle_steps as u64);
    }
    let wall_seconds = start.elapsed().as_secs_f64();

    let world = app.world();
    let points = world.get::<SurfacePoints>(surface).expect("surface exists");
    let springs = world
        .get::<SurfaceSprings>(surface)
        .expect("surface exists");
    let clock = world.get::<SurfaceClock>(surface).expect("surface exists");
    let spring_count = springs.len();
    let updates = spring_count as f64 * clock.steps as f64;
    let mut json = serde_json::json!({
        "points": points.len(),
        "springs": spring_count,
        "broken": springs.broken,
        "live_springs": springs.live(),
        "broken_fraction": if spring_count > 0 { springs.broken as f64 / spring_count as f64 } else { 0.0 },
        "steps": clock.steps,
        "sim_time": clock.time,
        "wall_seconds": wall_seconds,
        "spring_updates_per_second": if wall_seconds > 0.0 { updates / wall_seconds } else { 0.0 },
        "max_strain": springs.max_strain(&points.positions),
        "kinetic_energy": points.kinetic_energy(),
        "seed": cli.seed,
        "width": cli.width,
        "height": cli.height,
        "periodic": cli.periodic,
        "cycles": cli.cycles,
        "substrate_stiffness": cli.substrate_stiffness,
        "tethered": points.tethered.iter().filter(|&&t| t).count(),
        "jitter": cli.jitter,
        "shape": if cli.disc { "disc" } else { "rectangle" },
        "threads": app.world().resource::<BandThreads>().threads(),
        "band_threads": match cli.band_threads {
            BandThreadsArg::Dedicated => "dedicated",
            BandThreadsArg::Spinning => "spinning",
            BandThreadsArg::Pool => "pool",
        },
        "kernel": match cli.kernel {
            KernelArg::Fast => "fast",
            KernelArg::Plain => "plain",
        },
        "status": "ok",
    });
    json["scheme"] = serde_json::json!(match cli.scheme {
        SchemeArg::Seed => "seed",
        SchemeArg::Exact => "exact",
        SchemeArg::Quasistatic => "quasistatic",
    });
    json["solver"] = serde_json::json!(if cli.window_radius == 0 {
        "global"
    } else {
        "local"
    });
    json["window_radius"] = serde_json::json!(cli.window_radius);
    json["relaxation_budget"] = serde_json::json!(cli.relaxation_budget);
    json["avalanche_ms"] = serde_json::json!(cli.avalanche_ms);
    json["substeps"] = match cli.substeps {
        Substeps::Fixed(n) => serde_json::json!(n),
        Substeps::Auto => serde_json::json!("auto"),
    };
    json["dt_crit"] = serde_json::json!(dt_crit.is_finite().then_some(dt_crit));
    if cli.stats {
        let lattice = world
            .get::<MudSurface>(surface)
            .expect("surface exists")
            .lattice();
        json["stats"] = match CrackStats::measure(lattice, &springs.alive) {
            Ok(stats) => stats_json(&stats),
            Err(e) => serde_json::json!({ "error": e.to_string() }),
        };
    }
    if cli.edge_turns {
        let surface = world.get::<MudSurface>(surface).expect("surface exists");
        let lattice = surface.lattice();
        let material = surface_material(springs, surface.params());
        let turns = |drawing| {
            let t = edge_turns(
                lattice,
                &points.positions,
                &springs.alive,
                drawing,
                material,
                cli.spacing,
            );
            serde_json::json!({
                "nodes": t.nodes,
                "mean_degrees": t.mean_degrees,
                "sharp_share": t.sharp_share,
                "length": t.length,
                "degrees_per_spacing": t.degrees_per_spacing,
                "histogram": t.histogram,
            })
        };
        json["edge_turns"] = serde_json::json!({
            "triangles": turns(EdgeDrawing::Triangles),
            "pieces": turns(EdgeDrawing::Pieces { roughness: 0.0 }),
            "pieces_rough": turns(EdgeDrawing::Pieces {
                roughness: BakeSettings::default().edge_roughness,
            }),
        });
    }
    // Divergence status: the plugin stops a surface whose state diverged (or whose step was
    // certainly unstable) and records why in its `SurfaceHealth`.
    let diverged = world
        .get::<SurfaceHealth>(surface)
        .and_then(|health| health.divergence().cloned());
    if let Some(reason) = diverged {
        json["status"] = serde_json::json!("diverged");
        json["reason"] = serde_json::json!(reason.to_string());
        println!("{json}");
        return ExitCode::from(3);
    }
    println!("{json}");
    ExitCode::SUCCESS
}
