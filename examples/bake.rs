//! Simulates one surface until it has dried and settled, bakes its crack maps and writes them
//! as PNG files, then prints one JSON line with what it wrote.
//!
//! ```text
//! cargo run --release --no-default-features --features bake --example bake -- \
//!     --out maps --size 1024 --seed 7 --points 256 --preset default
//! ```
//!
//! The flags and the JSON field names are a contract (see docs/bake.md): extend them, never
//! rename them. A bad flag or value prints one line on stderr and exits with code 2; a surface
//! that diverges prints its JSON with `"status": "diverged"` and exits with code 3; a file that
//! cannot be written prints one line on stderr and exits with code 1.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use bevy_mudcrack::Surface;
use bevy_mudcrack::bake::write::write_maps;
use bevy_mudcrack::bake::{
    BakeInput, BakeSettings, BreakTimes, MAX_BAKE_SIZE, SimulationEnd, bake, simulate_to_end,
};
use bevy_mudcrack::model::Substeps;
use bevy_mudcrack::model::lattice::ROW_HEIGHT_FACTOR;
use bevy_mudcrack::model::periodic::MIN_PERIODIC_SIDE;
use bevy_mudcrack::plugin::SleepSettings;
use bevy_mudcrack::prelude::*;
use clap::{Parser, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Parameter presets.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum Preset {
    /// The library's defaults (`SimParams::default()`).
    Default,
    /// Fast drying that cracks within a few hundred steps (α 0.7, μ 0.99, s 0.1, Δt 0.05).
    Quick,
    /// `assets/presets/clay.mudparams.ron`: stiffer, tougher clay with fewer, larger cells.
    Clay,
    /// `SimParams::MUD`, the realistic preset: clean crack lines around cells tens of spacings
    /// across, on a lattice jittered by 0.1 spacings (with the seed). Slower to dry: about a
    /// minute of one core for 256² points.
    Mud,
}

impl Preset {
    /// The preset's parameters.
    fn params(self) -> SimParams {
        match self {
            Self::Default => SimParams::default(),
            Self::Quick => SimParams {
                dt: 0.05,
                alpha: 0.7,
                damping: 0.99,
                shrink_rate: 0.1,
                ..SimParams::default()
            },
            // The values of assets/presets/clay.mudparams.ron.
            Self::Clay => SimParams {
                alpha: 0.85,
                damping: 0.9,
                shrink_rate: 0.005,
                dt: 0.3,
                stiffness: ValueRange::new(1.0, 2.0),
                breaking_strain: ValueRange::new(0.07, 0.12),
                mass: 1.0,
                ..SimParams::default()
            },
            Self::Mud => SimParams::MUD,
        }
    }

    /// How far the preset's lattice points are jittered, in spacings.
    fn jitter(self) -> f32 {
        match self {
            Self::Mud => 0.1,
            _ => 0.0,
        }
    }

    /// The preset's name in the JSON.
    fn name(self) -> &'static str {
        match self {
            Self::Default => "default",
            Self::Quick => "quick",
            Self::Clay => "clay",
            Self::Mud => "mud",
        }
    }
}

/// Simulate one drying surface to the end and bake its crack maps into PNG files.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {
    /// Folder to write the maps into (made if missing).
    #[arg(long)]
    out: PathBuf,
    /// Width and height of every map, in pixels.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u32).range(1..=MAX_BAKE_SIZE as i64))]
    size: u32,
    /// Seed of the per-spring stiffness and breaking strain.
    #[arg(long, default_value_t = SimParams::DEFAULT.seed)]
    seed: u64,
    /// Lattice points per side (a square grid of points×points, its rim fixed).
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(2..=65536))]
    points: u32,
    /// Parameter preset.
    #[arg(long, value_enum, default_value_t = Preset::Default)]
    preset: Preset,
    /// Tileable maps: the lattice wraps around (a periodic grid of `points` columns and the
    /// even number of rows nearest a square period), no point is fixed, and the maps cover one
    /// period, so they tile seamlessly.
    #[arg(long)]
    tileable: bool,
    /// Most steps to simulate before baking, settled or not.
    #[arg(long, default_value_t = 20_000)]
    max_steps: u64,
    /// Coverage samples per pixel side (1..=4).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=4))]
    supersampling: u32,
}

/// Prints a one-line error and returns exit code 2.
fn usage_error(message: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {message}");
    ExitCode::from(2)
}

/// About how many steps until the rest lengths are within the sleep tolerance of their targets
/// (the shrink closes the gap (1 − α)·L0 by a factor 1 − s·Δt per step); the progress bar's
/// length.
fn steps_to_dry(params: &SimParams, tolerance: f32, max_steps: u64) -> u64 {
    let rate = (params.shrink_rate * params.dt) as f64;
    let gap = (1.0 - params.alpha as f64).max(tolerance as f64);
    if rate <= 0.0 {
        return max_steps;
    }
    let steps = (gap / tolerance as f64).ln() / rate.min(1.0);
    (steps.ceil() as u64).clamp(1, max_steps.max(1))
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
        seed: cli.seed,
        substeps: Substeps::Auto,
        ..cli.preset.params()
    };
    let n = cli.points as usize;
    let builder = if cli.tileable {
        // Rows a·√3/2 apart: the even row count whose period is nearest the width's.
        let rows = (n as f32 / ROW_HEIGHT_FACTOR / 2.0).round() as usize * 2;
        Lattice::grid(n, rows.max(MIN_PERIODIC_SIDE)).periodic()
    } else {
        Lattice::grid(n, n)
    }
    .jitter(cli.preset.jitter(), cli.seed);
    let mut surface = match builder
        .build()
        .map_err(SurfaceError::from)
        .and_then(|lattice| Surface::new(lattice, params.clone()))
    {
        Ok(surface) => surface,
        Err(e) => return usage_error(e),
    };

    let sleep = SleepSettings::default();
    let expected = steps_to_dry(&params, sleep.rest_tolerance, cli.max_steps);
    let bar = if std::io::stderr().is_terminal() {
        ProgressBar::with_draw_target(Some(expected), ProgressDrawTarget::stderr())
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg:10} {wide_bar} {pos}/{len} steps ({elapsed})")
            .expect("a valid template"),
    );
    bar.set_message("drying");

    let start = Instant::now();
    let mut times = BreakTimes::new(surface.springs().len());
    let end = simulate_to_end(&mut surface, &mut times, &sleep, cli.max_steps, |s| {
        if s.steps > bar.length().unwrap_or(0) {
            bar.set_length(s.steps + sleep.check_every);
        }
        bar.set_position(s.steps);
    });
    let settled = end == SimulationEnd::Settled;
    let simulate_seconds = start.elapsed().as_secs_f64();
    bar.finish_and_clear();

    let mut json = serde_json::json!({
        "status": "ok",
        "size": cli.size,
        "points": cli.points,
        "seed": cli.seed,
        "preset": cli.preset.name(),
        "tileable": cli.tileable,
        "steps": surface.steps,
        "sim_time": surface.time,
        "settled": settled,
        "springs": surface.springs().len(),
        "broken": surface.springs().broken,
        "kinetic_energy": surface.points().kinetic_energy(),
        "simulate_seconds": simulate_seconds,
    });
    if let Some(d) = surface.divergence() {
        json["status"] = serde_json::json!("diverged");
        json["reason"] = serde_json::json!(d.to_string());
        println!("{json}");
        return ExitCode::from(3);
    }

    let spinner = if std::io::stderr().is_terminal() {
        ProgressBar::new_spinner().with_message("baking")
    } else {
        ProgressBar::hidden()
    };
    let settings = BakeSettings {
        supersampling: cli.supersampling,
        ..BakeSettings::square(cli.size)
    };
    let input = BakeInput::from_surface(&surface).with_break_times(times.as_slice());
    let start = Instant::now();
    let maps = match bake(&input, &settings) {
        Ok(maps) => maps,
        Err(e) => return usage_error(e),
    };
    let bake_seconds = start.elapsed().as_secs_f64();
    spinner.set_message("writing");
    let start = Instant::now();
    let written = match write_maps(&maps, &cli.out) {
        Ok(written) => written,
        Err(e) => {
            spinner.finish_and_clear();
            eprintln!("error: {e}");
            return ExitCode::from(1);
        }
    };
    let write_seconds = start.elapsed().as_secs_f64();
    spinner.finish_and_clear();

    json["files"] = written
        .iter()
        .map(|w| {
            serde_json::json!({
                "map": w.name,
                "path": w.path.display().to_string(),
                "bytes": w.bytes,
            })
        })
        .collect();
    json["width"] = serde_json::json!(maps.width);
    json["height"] = serde_json::json!(maps.height);
    json["crack_coverage"] = serde_json::json!(maps.crack_coverage());
    json["crack_area"] = serde_json::json!(maps.crack_area());
    json["broken_triangle_area"] = serde_json::json!(maps.broken_area);
    json["cells"] = serde_json::json!(maps.cell_count);
    json["last_break_time"] = serde_json::json!(maps.last_break_time);
    json["max_distance"] = serde_json::json!(maps.max_distance());
    json["height_scale"] = serde_json::json!(maps.height_scale);
    if let Some(seam) = maps.seam().filter(|_| cli.tileable) {
        json["seam"] = serde_json::json!({
            "wrap_columns": seam.wrap_columns,
            "wrap_rows": seam.wrap_rows,
            "interior_columns_mean": seam.interior_columns_mean,
            "interior_columns_max": seam.interior_columns_max,
            "interior_rows_mean": seam.interior_rows_mean,
            "interior_rows_max": seam.interior_rows_max,
            "seamless": seam.is_seamless(),
        });
    }
    json["bake_seconds"] = serde_json::json!(bake_seconds);
    json["write_seconds"] = serde_json::json!(write_seconds);
    println!("{json}");
    ExitCode::SUCCESS
}
