//! Crack statistics of the model against real drying mud: a report over several seeds.
//!
//! ```text
//! cargo run --release --no-default-features --example crack_report -- --out docs/report
//! ```
//!
//! writes `DIR/crack_report.md` (the table, against the real-mud figures of
//! `docs/analysis.md`) and four pictures: `junction_angles.png` (the largest angle at each
//! junction), `cell_areas.png` (cell-area distribution), `orientation.png` (crack length per
//! 10° of direction) and `patterns.png` (the crack mask of seed 1 of each preset), and
//! `cell_size.png` (mean cell area against k/k_s, log–log, with the fitted power law).
//!
//! Presets, seeds 1..=`seeds` each:
//! - **seed**: the model as specified (`SimParams::default()`, a regular rim-fixed `size`²
//!   grid, `steps` steps);
//! - **adhesion**: the points jittered by 0.3 spacings and tied to the ground (k_s = 0.01),
//!   the other parameters the defaults (rim-fixed `size`² grid, `steps` steps);
//! - **mud**: the realistic preset, `SimParams::MUD`: the quasistatic scheme (one break at a
//!   time) on a periodic `mud-size`² grid jittered by 0.1, every spring of stiffness 1 with ε_T
//!   in [0.05, 0.055], tied to the ground with k_s = 0.001, Δt ten times the default for a tenth
//!   of the steps (the same total shrink).
//!
//! The cell-size relation: the adhesion preset on a `sweep-size`² grid and the mud preset on a
//! `mud-cycle-size`² one for k_s from 0.001 to 0.05 (k/k_s from 1000 to 20 with the mean k of
//! 1), two seeds each.
//!
//! Wet/dry cycles: each preset on a `sweep-size`² grid (the mud preset on a `mud-cycle-size`²
//! one), `cycle-seeds` seeds (2 by default), dried, then 10 cycles of a third of the drying's
//! steps wet and as many dry (cracks healing to half their strength): the T share and the
//! junctions after the first drying and after the cycles, and the change of the Y share with
//! its standard error (binomial, the junctions of all seeds pooled).
//!
//! Runs go on `--jobs` threads (default: the machine's cores), each run on one. The whole report
//! takes about 3 minutes on two cores (168 s), most of it the mud preset's 200² runs (about 18 s
//! each).
//!
//! `--solver-check SIZE` runs instead the mud preset's local solver against the global one at a
//! tight tolerance (see `solver_check.rs`): 8 seeds at 128² take about 15 minutes on two cores.
//!
//! `--quick` runs a small version (for CI: 48², 2 seeds, 800 steps; mud 32²).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use bevy_mudcrack::bake::{BakeInput, BakeSettings, bake};
use bevy_mudcrack::model::analysis::{CrackStats, JunctionKind};
use bevy_mudcrack::model::{FixedPoints, Kernel, Substrate};
use bevy_mudcrack::{Lattice, SimParams, Surface};
use clap::Parser;
use plotters::prelude::*;

mod solver_check;

static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Command-line flags.
#[derive(Parser, Debug)]
#[command(
    about = "Crack statistics of the original model, the adhesion and the mud presets over seeds"
)]
struct Cli {
    /// Directory to write the report into.
    #[arg(long, default_value = "docs/report")]
    out: PathBuf,
    /// Points per side of each surface.
    #[arg(long, default_value_t = 200)]
    size: usize,
    /// Seeds 1..=seeds per preset.
    #[arg(long, default_value_t = 8)]
    seeds: u64,
    /// Steps per run.
    #[arg(long, default_value_t = 3000)]
    steps: u64,
    /// Points per side of the mud preset's surfaces (about 18 s of one core a seed at the
    /// default 200).
    #[arg(long, default_value_t = 200)]
    mud_size: usize,
    /// Points per side of the mud preset's wet/dry cycle surfaces.
    #[arg(long, default_value_t = 64)]
    mud_cycle_size: usize,
    /// Seeds 1..=cycle_seeds of the wet/dry cycle runs, per preset.
    #[arg(long, default_value_t = 2, value_parser = clap::value_parser!(u64).range(1..))]
    cycle_seeds: u64,
    /// Threads running the runs (0: the machine's cores).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Points per side of the cell-size sweep's surfaces.
    #[arg(long, default_value_t = 128)]
    sweep_size: usize,
    /// A small, fast report (48², 2 seeds, 800 steps, sweep 48²).
    #[arg(long)]
    quick: bool,
    /// Instead of the report: the local solver against the global one at a tight tolerance, on
    /// the mud preset at this size (`--seeds` seeds), written to `DIR/solver_check.md`.
    #[arg(long)]
    solver_check: Option<usize>,
    /// The tolerance of the solver check's reference (the global solver).
    #[arg(long, default_value_t = 1e-6)]
    reference_tolerance: f32,
    /// The local solver's window radius in the solver check.
    #[arg(long, default_value_t = 16)]
    check_radius: u32,
}

/// One preset of the comparison.
#[derive(Clone, Copy)]
struct Preset {
    name: &'static str,
    jitter: f32,
    substrate_stiffness: f32,
    /// The mud preset: [`mud_params`] on a periodic grid, a tenth of the steps.
    mud: bool,
}

const PRESETS: [Preset; 3] = [
    Preset {
        name: "seed",
        jitter: 0.0,
        substrate_stiffness: 0.0,
        mud: false,
    },
    Preset {
        name: "adhesion",
        jitter: 0.3,
        substrate_stiffness: 0.01,
        mud: false,
    },
    Preset {
        name: "mud",
        jitter: 0.1,
        substrate_stiffness: 0.001,
        mud: true,
    },
];

/// How many times the default Δt the mud preset steps with (and how many fewer steps it runs).
const MUD_DT_FACTOR: u64 = (SimParams::MUD.dt / SimParams::DEFAULT.dt + 0.5) as u64;

/// The mud preset's parameters: [`SimParams::MUD`] with `seed`, and no relaxation budget (a run
/// of n steps completes n steps; the budget does not change the result).
fn mud_params(seed: u64) -> SimParams {
    SimParams {
        seed,
        relaxation_budget: u32::MAX,
        ..SimParams::MUD
    }
}

impl Preset {
    /// Steps this preset runs for `steps` of the default Δt.
    fn steps(&self, steps: u64) -> u64 {
        if self.mud {
            steps / MUD_DT_FACTOR
        } else {
            steps
        }
    }

    /// Points per side of this preset's main runs.
    fn size(&self, cli: &Cli) -> usize {
        if self.mud { cli.mud_size } else { cli.size }
    }

    /// Points per side of this preset's cycle runs.
    fn cycle_size(&self, cli: &Cli) -> usize {
        if self.mud {
            cli.mud_cycle_size
        } else {
            cli.sweep_size
        }
    }

    /// The kind of grid this preset runs on.
    fn grid_kind(&self) -> &'static str {
        if self.mud { "periodic" } else { "rim-fixed" }
    }

    /// The grid, as the table's header names it.
    fn grid(&self, cli: &Cli) -> String {
        let n = self.size(cli);
        format!("{n}² {}, {} steps", self.grid_kind(), self.steps(cli.steps))
    }
}

/// One preset's mean cell area against k/k_s, with the fitted power law.
struct Sweep {
    preset: Preset,
    size: usize,
    /// (k/k_s, mean cell area) for each k_s of [`SWEEP`] with cells.
    points: Vec<(f64, f64)>,
    exponent: f64,
    intercept: f64,
}

/// k_s values of the cell-size sweep.
const SWEEP: [f32; 6] = [0.001, 0.002, 0.005, 0.01, 0.02, 0.05];

/// One run's result.
struct Run {
    stats: CrackStats,
    surface: Surface,
    seconds: f64,
}

/// Runs `preset` on a `size`² grid for `steps` of the default Δt (see [`Preset::steps`]).
fn run(preset: Preset, size: usize, seed: u64, steps: u64) -> Run {
    run_with(preset, size, steps, preset_params(preset, seed))
}

/// The lattice `preset` runs on: a `size`² grid, jittered with `seed`; periodic with nothing
/// fixed for the mud preset.
fn preset_lattice(preset: Preset, size: usize, seed: u64) -> Lattice {
    let mut grid = Lattice::grid(size, size).jitter(preset.jitter, seed);
    if preset.mud {
        grid = grid.periodic().fixed(FixedPoints::None);
    }
    grid.build().expect("a valid grid")
}

/// The parameters `preset` runs with on `seed`.
fn preset_params(preset: Preset, seed: u64) -> SimParams {
    let base = if preset.mud {
        mud_params(seed)
    } else {
        SimParams {
            seed,
            kernel: Kernel::Fast,
            ..SimParams::default()
        }
    };
    SimParams {
        substrate: Substrate {
            stiffness: preset.substrate_stiffness,
            ..Substrate::NONE
        },
        ..base
    }
}

/// Runs `params` on `preset`'s lattice (see [`run`]).
fn run_with(preset: Preset, size: usize, steps: u64, params: SimParams) -> Run {
    let lattice = preset_lattice(preset, size, params.seed);
    let mut surface = Surface::new(lattice, params).expect("valid parameters");
    let start = Instant::now();
    surface.run(preset.steps(steps));
    let seconds = start.elapsed().as_secs_f64();
    let stats = CrackStats::measure(surface.lattice(), &surface.springs().alive)
        .expect("a grid has triangles");
    Run {
        stats,
        surface,
        seconds,
    }
}

/// Mean and standard deviation of the values that exist.
fn mean_sd(values: impl Iterator<Item = Option<f32>>) -> Option<(f64, f64)> {
    let v: Vec<f64> = values.flatten().map(|x| x as f64).collect();
    if v.is_empty() {
        return None;
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
    Some((mean, var.sqrt()))
}

fn cell(v: Option<(f64, f64)>) -> String {
    v.map_or("–".into(), |(m, s)| format!("{m:.3} ± {s:.3}"))
}

/// Least-squares slope and intercept of `y` against `x`.
fn fit(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (sx, sy) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), (x, y)| (a + x, b + y));
    let (mx, my) = (sx / n, sy / n);
    let sxx: f64 = points.iter().map(|(x, _)| (x - mx).powi(2)).sum();
    let sxy: f64 = points.iter().map(|(x, y)| (x - mx) * (y - my)).sum();
    let slope = sxy / sxx;
    (slope, my - slope * mx)
}

/// `f` over `items` on `jobs` threads, results in the items' order.
fn par_map<T: Sync, R: Send>(jobs: usize, items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<(usize, R)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..jobs.clamp(1, items.len().max(1)))
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(item) = items.get(i) else { break done };
                        done.push((i, f(item)));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("a run panicked"))
            .collect()
    });
    out.sort_by_key(|&(i, _)| i);
    out.into_iter().map(|(_, r)| r).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cli = Cli::parse();
    if cli.jobs == 0 {
        cli.jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    }
    if let Some(size) = cli.solver_check {
        return solver_check::run(&cli, size);
    }
    if cli.quick {
        (cli.size, cli.seeds, cli.steps, cli.sweep_size) = (48, 2, 800, 48);
        (cli.mud_size, cli.mud_cycle_size) = (32, 32);
    }
    std::fs::create_dir_all(&cli.out)?;
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| "the embedded font could not be read")?;

    let jobs: Vec<(usize, u64)> = (0..PRESETS.len())
        .flat_map(|p| (1..=cli.seeds).map(move |seed| (p, seed)))
        .collect();
    let mut all = par_map(cli.jobs, &jobs, |&(p, seed)| {
        let preset = PRESETS[p];
        let r = run(preset, preset.size(&cli), seed, cli.steps);
        eprintln!("{} seed {seed}: {:.1} s", preset.name, r.seconds);
        r
    })
    .into_iter();
    let results: Vec<Vec<Run>> = PRESETS
        .iter()
        .map(|_| all.by_ref().take(cli.seeds as usize).collect())
        .collect();
    // The sweep: the adhesion preset on sweep-size² grids, the mud preset on its cycle grids.
    let swept = [1usize, 2];
    let sweep_jobs: Vec<(usize, f32, u64)> = swept
        .iter()
        .flat_map(|&p| {
            SWEEP
                .iter()
                .flat_map(move |&ks| (1..=2).map(move |seed| (p, ks, seed)))
        })
        .collect();
    let sweep_areas = par_map(cli.jobs, &sweep_jobs, |&(p, ks, seed)| {
        let preset = Preset {
            substrate_stiffness: ks,
            ..PRESETS[p]
        };
        run(preset, preset.cycle_size(&cli), seed, cli.steps)
            .stats
            .mean_cell_area
    });
    let sweeps: Vec<Sweep> = swept
        .iter()
        .zip(sweep_areas.chunks(2 * SWEEP.len()))
        .map(|(&p, areas)| {
            let mut points = Vec::new();
            for (&ks, areas) in SWEEP.iter().zip(areas.chunks(2)) {
                let areas: Vec<f32> = areas.iter().flatten().copied().collect();
                if !areas.is_empty() {
                    let mean = areas.iter().sum::<f32>() / areas.len() as f32;
                    eprintln!("{} k_s {ks}: mean cell area {mean:.2}", PRESETS[p].name);
                    points.push((1.0 / ks as f64, mean as f64));
                }
            }
            let logs: Vec<(f64, f64)> = points.iter().map(|&(x, y)| (x.ln(), y.ln())).collect();
            let (exponent, intercept) = if logs.len() >= 2 {
                fit(&logs)
            } else {
                (f64::NAN, f64::NAN)
            };
            Sweep {
                preset: PRESETS[p],
                size: PRESETS[p].cycle_size(&cli),
                points,
                exponent,
                intercept,
            }
        })
        .collect();
    let cycle_seeds = cli.cycle_seeds;
    let cycle_jobs: Vec<(usize, u64)> = (0..PRESETS.len())
        .flat_map(|p| (1..=cycle_seeds).map(move |seed| (p, seed)))
        .collect();
    let cycle_counts = par_map(cli.jobs, &cycle_jobs, |&(p, seed)| {
        let preset = PRESETS[p];
        cycle_run(preset, preset.cycle_size(&cli), seed, cli.steps)
    });
    let cycles: Vec<[CycleResult; 2]> = PRESETS
        .iter()
        .zip(cycle_counts.chunks(cycle_seeds as usize))
        .map(|(preset, seeds)| {
            let r = [0, 1].map(|i| {
                let (junctions, t) = seeds
                    .iter()
                    .fold((0, 0), |(j, t), c| (j + c[i].0, t + c[i].1));
                CycleResult {
                    t_share: (junctions > 0).then(|| t as f32 / junctions as f32),
                    junctions,
                }
            });
            eprintln!(
                "{} cycles: T share {:?} → {:?}",
                preset.name, r[0].t_share, r[1].t_share
            );
            r
        })
        .collect();
    write_table(&cli, &results, &sweeps, &cycles)?;
    plot_junctions(&cli.out, &results)?;
    plot_cells(&cli.out, &results)?;
    plot_orientation(&cli.out, &results)?;
    plot_patterns(&cli.out, &results)?;
    plot_cell_size(&cli.out, &sweeps)?;
    println!("wrote {}", cli.out.join("crack_report.md").display());
    Ok(())
}

fn write_table(
    cli: &Cli,
    results: &[Vec<Run>],
    sweeps: &[Sweep],
    cycles: &[[CycleResult; 2]],
) -> std::io::Result<()> {
    let mut s = String::new();
    let seeds = cli.seeds;
    let grids: Vec<String> = PRESETS
        .iter()
        .map(|p| format!("{}: {}", p.name, p.grid(cli)))
        .collect();
    writeln!(
        s,
        "# Crack report\n\nSeeds 1 to {seeds} per preset ({}): mean ± standard deviation over \
         the seeds (a statistic a run cannot measure, such as the corners of a pattern with no \
         junction, is left out of its mean).\n",
        grids.join("; ")
    )
    .unwrap();
    let names: Vec<&str> = PRESETS.iter().map(|p| p.name).collect();
    writeln!(
        s,
        "| statistic | real mud (first drying) | target | {} |",
        names.join(" | ")
    )
    .unwrap();
    writeln!(s, "|---|---|---|{}", "---|".repeat(PRESETS.len())).unwrap();
    type Stat = fn(&CrackStats) -> Option<f32>;
    let rows: [(&str, &str, &str, Stat); 8] = [
        (
            "speck share of the broken area",
            "0 (clean lines)",
            "≤ 0.02",
            |c| c.speck_share,
        ),
        (
            "T-junction share",
            "most (≈ 90° junctions)",
            "≥ 0.6",
            |c| c.t_share,
        ),
        ("corners per cell", "≈ 4", "4 ± 0.5", |c| c.mean_corners),
        ("neighbours per cell", "≈ 6", "", |c| c.mean_neighbours),
        (
            "orientation max/min (10° bins)",
            "≈ 1 (no direction)",
            "≤ 1.5",
            |c| c.orientation_max_over_min,
        ),
        ("crack area fraction", "", "", |c| {
            Some(c.crack_area_fraction)
        }),
        (
            "mean cell area (lattice units²)",
            "grows with thickness",
            "",
            |c| c.mean_cell_area,
        ),
        ("cells away from the rim", "", "", |c| Some(c.cells as f32)),
    ];
    for (name, real, target, stat) in rows {
        let values: Vec<String> = results
            .iter()
            .map(|runs| cell(mean_sd(runs.iter().map(|r| stat(&r.stats)))))
            .collect();
        writeln!(s, "| {name} | {real} | {target} | {} |", values.join(" | ")).unwrap();
    }
    let junctions: Vec<String> = results
        .iter()
        .map(|runs| {
            let n: usize = runs.iter().map(|r| r.stats.junctions.len()).sum();
            n.to_string()
        })
        .collect();
    let seconds: Vec<String> = results
        .iter()
        .map(|runs| {
            let mean = runs.iter().map(|r| r.seconds).sum::<f64>() / runs.len() as f64;
            format!("{mean:.1}")
        })
        .collect();
    writeln!(
        s,
        "| junctions, all seeds | | | {} |",
        junctions.join(" | ")
    )
    .unwrap();
    writeln!(
        s,
        "| seconds per run (one thread, {} at once) | | | {} |",
        cli.jobs,
        seconds.join(" | ")
    )
    .unwrap();
    writeln!(
        s,
        "\n## Wet/dry cycles\n\n{0}×{0} grids ({3}×{3} periodic for the mud preset, Δt ten times \
         longer for a tenth of the steps), seeds 1 to {4} together: dried {1} steps, then \
         {CYCLES} cycles of {2} wet and {2} dry steps, cracks healing to half their strength \
         (target: the Y share at least 0.2 higher after the cycles than after the first \
         drying). The change's standard error is binomial, the junctions of all seeds pooled: \
         √(p₁(1 − p₁)/n₁ + p₂(1 − p₂)/n₂).\n\n| preset | T share, first drying | T share, \
         after {CYCLES} cycles | Y share change ± standard error | junctions (first, after) \
         |\n|---|---|---|---|---|",
        cli.sweep_size,
        cli.steps,
        cli.steps / 3,
        cli.mud_cycle_size,
        cli.cycle_seeds
    )
    .unwrap();
    for (preset, [first, after]) in PRESETS.iter().zip(cycles) {
        let f = |v: Option<f32>| v.map_or("–".into(), |v| format!("{v:.3}"));
        let change = first.t_share.zip(after.t_share).map(|(a, b)| {
            let var = |p: f32, n: usize| p * (1.0 - p) / n as f32;
            let se = (var(a, first.junctions) + var(b, after.junctions)).sqrt();
            format!("{:.3} ± {se:.3}", a - b)
        });
        writeln!(
            s,
            "| {} | {} | {} | {} | {}, {} |",
            preset.name,
            f(first.t_share),
            f(after.t_share),
            change.unwrap_or_else(|| "–".into()),
            first.junctions,
            after.junctions
        )
        .unwrap();
    }
    writeln!(
        s,
        "\n## Cell size against adhesion\n\nMean cell area (lattice units²) against k/k_s \
         (mean k = 1), two seeds each, each preset with its other parameters unchanged:\n"
    )
    .unwrap();
    for sweep in sweeps {
        let kind = sweep.preset.grid_kind();
        writeln!(
            s,
            "**{}** ({1}×{1} {kind} grids):\n\n| k/k_s | mean cell area |\n|---|---|",
            sweep.preset.name, sweep.size
        )
        .unwrap();
        for (x, y) in &sweep.points {
            writeln!(s, "| {x:.0} | {y:.2} |").unwrap();
        }
        writeln!(
            s,
            "\nFitted power law: mean cell area ∝ (k/k_s)^{:.3} (least squares on the logs).\n",
            sweep.exponent
        )
        .unwrap();
    }
    writeln!(
        s,
        "Pictures: `junction_angles.png`, `cell_areas.png`, `orientation.png`, `patterns.png`, \
         `cell_size.png`. Generated by `cargo run --release --no-default-features --example \
         crack_report -- --out {}`.",
        cli.out.display()
    )
    .unwrap();
    std::fs::write(cli.out.join("crack_report.md"), s)
}

/// Wet/dry cycles of the cycle experiment.
const CYCLES: u32 = 10;

/// T share and junction count over the cycle seeds.
#[derive(Clone, Copy, Debug)]
struct CycleResult {
    t_share: Option<f32>,
    junctions: usize,
}

/// The preset on a `size`² grid with `seed`: (junctions, T-junctions) after the first drying
/// (`steps`) and after [`CYCLES`] wet/dry cycles of a third of its steps each way, healing to
/// half strength.
fn cycle_run(preset: Preset, size: usize, seed: u64, steps: u64) -> [(usize, usize); 2] {
    let count = |stats: &CrackStats| {
        let t = (stats.junctions.iter())
            .filter(|j| j.kind == JunctionKind::T)
            .count();
        (stats.junctions.len(), t)
    };
    let mut r = run(preset, size, seed, steps);
    let first = count(&r.stats);
    let half = preset.steps(steps) / 3;
    for _ in 0..CYCLES {
        r.surface.rewet(0.5);
        r.surface.run(half);
        r.surface.dry();
        r.surface.run(half);
    }
    let stats = CrackStats::measure(r.surface.lattice(), &r.surface.springs().alive)
        .expect("a grid has triangles");
    [first, count(&stats)]
}

const COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];

/// Draws one histogram per preset (bars side by side) of `values` in `bins` bins over
/// `[lo, hi)`, as shares of each preset's count.
fn histogram(
    path: &Path,
    title: &str,
    x_desc: &str,
    (lo, hi, bins): (f64, f64, usize),
    values: &[Vec<f64>],
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let width = (hi - lo) / bins as f64;
    let shares: Vec<Vec<f64>> = values
        .iter()
        .map(|v| {
            let mut h = vec![0.0; bins];
            for &x in v {
                let b = (((x - lo) / width) as usize).min(bins - 1);
                h[b] += 1.0 / v.len().max(1) as f64;
            }
            h
        })
        .collect();
    let top = shares.iter().flatten().copied().fold(0.01, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(lo..hi, 0.0..top)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc("share")
        .label_style(("sans-serif", 14))
        .draw()?;
    let bar = 0.9 / shares.len().max(1) as f64;
    for (p, (h, color)) in shares.iter().zip(COLORS).enumerate() {
        let offset = width * bar * p as f64;
        chart
            .draw_series(h.iter().enumerate().map(|(b, &y)| {
                let x0 = lo + b as f64 * width + 0.05 * width + offset;
                Rectangle::new([(x0, 0.0), (x0 + bar * width, y)], color.filled())
            }))?
            .label(PRESETS[p].name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], color.filled()));
    }
    chart
        .configure_series_labels()
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

fn plot_junctions(dir: &Path, results: &[Vec<Run>]) -> Result<(), Box<dyn std::error::Error>> {
    let values: Vec<Vec<f64>> = results
        .iter()
        .map(|runs| {
            runs.iter()
                .flat_map(|r| r.stats.junctions.iter())
                .map(|j| j.angles.iter().copied().fold(0.0, f32::max) as f64)
                .collect()
        })
        .collect();
    let t: Vec<usize> = results
        .iter()
        .map(|runs| {
            runs.iter()
                .flat_map(|r| r.stats.junctions.iter())
                .filter(|j| j.kind == JunctionKind::T)
                .count()
        })
        .collect();
    let counts: Vec<String> = t
        .iter()
        .zip(&values)
        .map(|(t, v)| format!("{t} T of {}", v.len()))
        .collect();
    histogram(
        &dir.join("junction_angles.png"),
        &format!(
            "Largest angle at each junction (T: ≥ 160°; {})",
            counts.join(", ")
        ),
        "largest angle (degrees)",
        (120.0, 300.0, 18),
        &values,
    )
}

fn plot_cells(dir: &Path, results: &[Vec<Run>]) -> Result<(), Box<dyn std::error::Error>> {
    let values: Vec<Vec<f64>> = results
        .iter()
        .map(|runs| {
            runs.iter()
                .flat_map(|r| r.stats.cell_areas.iter())
                .map(|&a| (a.max(1e-3) as f64).log10())
                .collect()
        })
        .collect();
    histogram(
        &dir.join("cell_areas.png"),
        "Cell areas",
        "log10(cell area / lattice units²)",
        (-0.5, 3.5, 16),
        &values,
    )
}

fn plot_orientation(dir: &Path, results: &[Vec<Run>]) -> Result<(), Box<dyn std::error::Error>> {
    // The crack length's share per 10° bin, averaged over the seeds, drawn as bins of the
    // direction: each bin's centre repeated by its share in thousandths.
    let values: Vec<Vec<f64>> = results
        .iter()
        .map(|runs| {
            let mut out = Vec::new();
            for r in runs {
                for (b, &share) in r.stats.orientation_histogram.iter().enumerate() {
                    let n = (share * 1000.0).round() as usize;
                    out.extend(std::iter::repeat_n(10.0 * b as f64 + 5.0, n));
                }
            }
            out
        })
        .collect();
    histogram(
        &dir.join("orientation.png"),
        "Crack length per direction (a regular lattice's 0°, 60°, 120° stand out)",
        "direction (degrees)",
        (0.0, 180.0, 18),
        &values,
    )
}

fn plot_patterns(dir: &Path, results: &[Vec<Run>]) -> Result<(), Box<dyn std::error::Error>> {
    let side = 400u32;
    let path = dir.join("patterns.png");
    let panels = results.len() as u32;
    let root =
        BitMapBackend::new(&path, (panels * (side + 10) + 10, side + 40)).into_drawing_area();
    root.fill(&WHITE)?;
    for (p, runs) in results.iter().enumerate() {
        let Some(first) = runs.first() else { continue };
        let maps = bake(
            &BakeInput::from_surface(&first.surface),
            &BakeSettings::square(side),
        )?;
        let x0 = 10 + p as i32 * (side as i32 + 10);
        root.draw(&Text::new(
            format!("{} (seed 1)", PRESETS[p].name),
            (x0, 8),
            ("sans-serif", 20),
        ))?;
        for y in 0..side {
            for x in 0..side {
                let i = (y * side + x) as usize;
                let crack = maps.crack[i];
                let cell = maps.cell_coverage[i];
                // Cells in clay brown, cracks dark, outside white.
                let mix = |a: f32, b: f32, c: f32| {
                    (a * cell + b * crack + c * (1.0 - cell - crack).max(0.0)) as u8
                };
                let color = RGBColor(
                    mix(176.0, 40.0, 255.0),
                    mix(132.0, 28.0, 255.0),
                    mix(92.0, 20.0, 255.0),
                );
                root.draw_pixel((x0 + x as i32, 35 + y as i32), &color)?;
            }
        }
    }
    root.present()?;
    Ok(())
}

fn plot_cell_size(dir: &Path, sweeps: &[Sweep]) -> Result<(), Box<dyn std::error::Error>> {
    let path = dir.join("cell_size.png");
    let root = BitMapBackend::new(&path, (700, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let all = || sweeps.iter().flat_map(|s| s.points.iter().copied());
    if all().next().is_none() {
        return Ok(());
    }
    let (x_lo, x_hi) = all().fold((f64::MAX, 0.0f64), |(lo, hi), (x, _)| {
        (lo.min(x), hi.max(x))
    });
    let (y_lo, y_hi) = all().fold((f64::MAX, 0.0f64), |(lo, hi), (_, y)| {
        (lo.min(y), hi.max(y))
    });
    let exponents: Vec<String> = sweeps
        .iter()
        .map(|s| format!("{} {:.2}", s.preset.name, s.exponent))
        .collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Mean cell area against k/k_s: exponent {}",
                exponents.join(", ")
            ),
            ("sans-serif", 20),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (x_lo / 1.5..x_hi * 1.5).log_scale(),
            (y_lo / 1.5..y_hi * 1.5).log_scale(),
        )?;
    chart
        .configure_mesh()
        .x_desc("k / k_s")
        .y_desc("mean cell area (lattice units²)")
        .label_style(("sans-serif", 14))
        .draw()?;
    for sweep in sweeps {
        let color = COLORS[PRESETS
            .iter()
            .position(|p| p.name == sweep.preset.name)
            .unwrap_or(0)];
        chart
            .draw_series(
                sweep
                    .points
                    .iter()
                    .map(|&p| Circle::new(p, 5, color.filled())),
            )?
            .label(format!("{} ({}²)", sweep.preset.name, sweep.size))
            .legend(move |(x, y)| Circle::new((x + 7, y), 5, color.filled()));
        if sweep.exponent.is_finite() {
            let (lo, hi) = sweep
                .points
                .iter()
                .fold((f64::MAX, 0.0f64), |(lo, hi), &(x, _)| {
                    (lo.min(x), hi.max(x))
                });
            let line = [lo, hi].map(|x| (x, (sweep.intercept + sweep.exponent * x.ln()).exp()));
            chart.draw_series(LineSeries::new(line, color.stroke_width(2)))?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
