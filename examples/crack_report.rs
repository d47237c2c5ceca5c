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
//! Presets, each on a rim-fixed `size`² grid run `steps` steps, seeds 1..=`seeds`:
//! - **seed**: the model as specified (`SimParams::default()`, a regular grid);
//! - **adhesion**: the points jittered by 0.3 spacings and tied to the ground (k_s = 0.01),
//!   the other parameters the defaults.
//!
//! The cell-size relation: the adhesion preset on a `sweep-size`² grid for k_s from 0.001 to
//! 0.05 (k/k_s from 1000 to 20 with the mean k of 1), two seeds each.
//!
//! Wet/dry cycles: each preset on a `sweep-size`² grid, two seeds, dried `steps` steps, then
//! 10 cycles of `steps/3` wet and `steps/3` dry steps (cracks healing to half their strength):
//! the T share and the junctions after the first drying and after the cycles.
//!
//! `--quick` runs a small version (for CI: 48², 2 seeds, 800 steps).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use bevy_mudcrack::bake::{BakeInput, BakeSettings, bake};
use bevy_mudcrack::model::analysis::{CrackStats, JunctionKind};
use bevy_mudcrack::model::{Kernel, Substrate};
use bevy_mudcrack::{Lattice, SimParams, Surface};
use clap::Parser;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("assets/DejaVuSans.ttf");

/// Command-line flags.
#[derive(Parser, Debug)]
#[command(about = "Crack statistics of the seed model and the adhesion preset over seeds")]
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
    /// Points per side of the cell-size sweep's surfaces.
    #[arg(long, default_value_t = 128)]
    sweep_size: usize,
    /// A small, fast report (48², 2 seeds, 800 steps, sweep 48²).
    #[arg(long)]
    quick: bool,
}

/// One preset of the comparison.
#[derive(Clone, Copy)]
struct Preset {
    name: &'static str,
    jitter: f32,
    substrate_stiffness: f32,
}

const PRESETS: [Preset; 2] = [
    Preset {
        name: "seed",
        jitter: 0.0,
        substrate_stiffness: 0.0,
    },
    Preset {
        name: "adhesion",
        jitter: 0.3,
        substrate_stiffness: 0.01,
    },
];

/// k_s values of the cell-size sweep.
const SWEEP: [f32; 6] = [0.001, 0.002, 0.005, 0.01, 0.02, 0.05];

/// One run's result.
struct Run {
    stats: CrackStats,
    surface: Surface,
    seconds: f64,
}

fn run(preset: Preset, size: usize, seed: u64, steps: u64) -> Run {
    let lattice = Lattice::grid(size, size)
        .jitter(preset.jitter, seed)
        .build()
        .expect("a valid grid");
    let params = SimParams {
        seed,
        kernel: Kernel::Fast,
        substrate: Substrate {
            stiffness: preset.substrate_stiffness,
            ..Substrate::NONE
        },
        ..SimParams::default()
    };
    let mut surface = Surface::new(lattice, params).expect("valid parameters");
    let start = Instant::now();
    surface.run(steps);
    let seconds = start.elapsed().as_secs_f64();
    let stats = CrackStats::measure(surface.lattice(), &surface.springs.alive)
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

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut cli = Cli::parse();
    if cli.quick {
        (cli.size, cli.seeds, cli.steps, cli.sweep_size) = (48, 2, 800, 48);
    }
    std::fs::create_dir_all(&cli.out)?;
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| "the embedded font could not be read")?;

    let mut results: Vec<Vec<Run>> = Vec::new();
    for preset in PRESETS {
        let runs: Vec<Run> = (1..=cli.seeds)
            .map(|seed| {
                let r = run(preset, cli.size, seed, cli.steps);
                eprintln!("{} seed {seed}: {:.1} s", preset.name, r.seconds);
                r
            })
            .collect();
        results.push(runs);
    }
    let mut sweep = Vec::new();
    for &ks in &SWEEP {
        let preset = Preset {
            substrate_stiffness: ks,
            ..PRESETS[1]
        };
        let areas: Vec<f32> = (1..=2)
            .filter_map(|seed| {
                run(preset, cli.sweep_size, seed, cli.steps)
                    .stats
                    .mean_cell_area
            })
            .collect();
        if !areas.is_empty() {
            let mean = areas.iter().sum::<f32>() / areas.len() as f32;
            eprintln!("k_s {ks}: mean cell area {mean:.2}");
            sweep.push((1.0 / ks as f64, mean as f64));
        }
    }
    let cycles: Vec<[CycleResult; 2]> = PRESETS
        .iter()
        .map(|&preset| {
            let r = cycle_run(preset, cli.sweep_size, cli.steps);
            eprintln!(
                "{} cycles: T share {:?} → {:?}",
                preset.name, r[0].t_share, r[1].t_share
            );
            r
        })
        .collect();
    let logs: Vec<(f64, f64)> = sweep.iter().map(|&(x, y)| (x.ln(), y.ln())).collect();
    let (exponent, intercept) = if logs.len() >= 2 {
        fit(&logs)
    } else {
        (f64::NAN, f64::NAN)
    };

    write_table(&cli, &results, &sweep, exponent, &cycles)?;
    plot_junctions(&cli.out, &results)?;
    plot_cells(&cli.out, &results)?;
    plot_orientation(&cli.out, &results)?;
    plot_patterns(&cli.out, &results)?;
    plot_cell_size(&cli.out, &sweep, exponent, intercept)?;
    println!("wrote {}", cli.out.join("crack_report.md").display());
    Ok(())
}

fn write_table(
    cli: &Cli,
    results: &[Vec<Run>],
    sweep: &[(f64, f64)],
    exponent: f64,
    cycles: &[[CycleResult; 2]],
) -> std::io::Result<()> {
    let mut s = String::new();
    let (size, seeds, steps) = (cli.size, cli.seeds, cli.steps);
    writeln!(
        s,
        "# Crack report\n\n{size}×{size} rim-fixed grids, {steps} steps, seeds 1 to {seeds}: mean ± \
         standard deviation over the seeds (a statistic a run cannot measure, such as the \
         corners of a pattern with no junction, is left out of its mean).\n"
    )
    .unwrap();
    writeln!(
        s,
        "| statistic | real mud (first drying) | target | {} | {} |",
        PRESETS[0].name, PRESETS[1].name
    )
    .unwrap();
    writeln!(s, "|---|---|---|---|---|").unwrap();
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
        writeln!(
            s,
            "| {name} | {real} | {target} | {} | {} |",
            values[0], values[1]
        )
        .unwrap();
    }
    let junctions: Vec<usize> = results
        .iter()
        .map(|runs| runs.iter().map(|r| r.stats.junctions.len()).sum())
        .collect();
    let seconds: Vec<f64> = results
        .iter()
        .map(|runs| runs.iter().map(|r| r.seconds).sum::<f64>() / runs.len() as f64)
        .collect();
    writeln!(
        s,
        "| junctions, all seeds | | | {} | {} |",
        junctions[0], junctions[1]
    )
    .unwrap();
    writeln!(
        s,
        "| seconds per run (one thread) | | | {:.1} | {:.1} |",
        seconds[0], seconds[1]
    )
    .unwrap();
    writeln!(
        s,
        "\n## Wet/dry cycles\n\n{0}×{0} grids, seeds 1 and 2 together: dried {1} steps, then \
         {CYCLES} cycles of {2} wet and {2} dry steps, cracks healing to half their strength \
         (target: the Y share at least 0.2 higher after the cycles than after the first \
         drying).\n\n| preset | T share, first drying | T share, after {CYCLES} cycles | \
         Y share change | junctions (first, after) |\n|---|---|---|---|---|",
        cli.sweep_size,
        cli.steps,
        cli.steps / 3
    )
    .unwrap();
    for (preset, [first, after]) in PRESETS.iter().zip(cycles) {
        let f = |v: Option<f32>| v.map_or("–".into(), |v| format!("{v:.3}"));
        let change = first.t_share.zip(after.t_share).map(|(a, b)| a - b);
        writeln!(
            s,
            "| {} | {} | {} | {} | {}, {} |",
            preset.name,
            f(first.t_share),
            f(after.t_share),
            f(change),
            first.junctions,
            after.junctions
        )
        .unwrap();
    }
    writeln!(
        s,
        "\n## Cell size against adhesion\n\nThe adhesion preset on \
         {0}×{0} grids, two seeds each, mean cell area against k/k_s (mean k = 1):\n",
        cli.sweep_size
    )
    .unwrap();
    writeln!(s, "| k/k_s | mean cell area |\n|---|---|").unwrap();
    for (x, y) in sweep {
        writeln!(s, "| {x:.0} | {y:.2} |").unwrap();
    }
    writeln!(
        s,
        "\nFitted power law: mean cell area ∝ (k/k_s)^{exponent:.3} (least squares on the logs).\n"
    )
    .unwrap();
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

/// T share and junction count over both seeds.
#[derive(Clone, Copy, Debug)]
struct CycleResult {
    t_share: Option<f32>,
    junctions: usize,
}

/// The preset on a `size`² grid, seeds 1 and 2: after the first drying (`steps`) and after
/// [`CYCLES`] wet/dry cycles of `steps / 3` steps each way, healing to half strength.
fn cycle_run(preset: Preset, size: usize, steps: u64) -> [CycleResult; 2] {
    let mut counts = [(0usize, 0usize); 2];
    for seed in 1..=2 {
        let mut r = run(preset, size, seed, steps);
        let mut tally = |i: usize, stats: &CrackStats| {
            counts[i].0 += stats.junctions.len();
            counts[i].1 += (stats.junctions.iter())
                .filter(|j| j.kind == JunctionKind::T)
                .count();
        };
        tally(0, &r.stats);
        for _ in 0..CYCLES {
            r.surface.rewet(0.5);
            r.surface.run(steps / 3);
            r.surface.dry();
            r.surface.run(steps / 3);
        }
        let stats = CrackStats::measure(r.surface.lattice(), &r.surface.springs.alive)
            .expect("a grid has triangles");
        tally(1, &stats);
    }
    counts.map(|(junctions, t)| CycleResult {
        t_share: (junctions > 0).then(|| t as f32 / junctions as f32),
        junctions,
    })
}

const COLOURS: [RGBColor; 2] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40)];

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
    for (p, (h, colour)) in shares.iter().zip(COLOURS).enumerate() {
        let offset = width * 0.45 * p as f64;
        chart
            .draw_series(h.iter().enumerate().map(|(b, &y)| {
                let x0 = lo + b as f64 * width + 0.05 * width + offset;
                Rectangle::new([(x0, 0.0), (x0 + 0.45 * width, y)], colour.filled())
            }))?
            .label(PRESETS[p].name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 15, y + 5)], colour.filled()));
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
    histogram(
        &dir.join("junction_angles.png"),
        &format!(
            "Largest angle at each junction (T: ≥ 160°; {} T of {}, {} T of {})",
            t[0],
            values[0].len(),
            t[1],
            values[1].len()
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
    let root = BitMapBackend::new(&path, (2 * side + 30, side + 40)).into_drawing_area();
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
                let plate = maps.plate[i];
                // Plates in clay brown, cracks dark, outside white.
                let mix = |a: f32, b: f32, c: f32| {
                    (a * plate + b * crack + c * (1.0 - plate - crack).max(0.0)) as u8
                };
                let colour = RGBColor(
                    mix(176.0, 40.0, 255.0),
                    mix(132.0, 28.0, 255.0),
                    mix(92.0, 20.0, 255.0),
                );
                root.draw_pixel((x0 + x as i32, 35 + y as i32), &colour)?;
            }
        }
    }
    root.present()?;
    Ok(())
}

fn plot_cell_size(
    dir: &Path,
    sweep: &[(f64, f64)],
    exponent: f64,
    intercept: f64,
) -> Result<(), Box<dyn std::error::Error>> {
    let path = dir.join("cell_size.png");
    let root = BitMapBackend::new(&path, (700, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let (x_lo, x_hi) = sweep.iter().fold((f64::MAX, 0.0f64), |(lo, hi), &(x, _)| {
        (lo.min(x), hi.max(x))
    });
    let (y_lo, y_hi) = sweep.iter().fold((f64::MAX, 0.0f64), |(lo, hi), &(_, y)| {
        (lo.min(y), hi.max(y))
    });
    if sweep.is_empty() {
        return Ok(());
    }
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!("Mean cell area against k/k_s: exponent {exponent:.2}"),
            ("sans-serif", 22),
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
    chart.draw_series(
        sweep
            .iter()
            .map(|&p| Circle::new(p, 5, COLOURS[1].filled())),
    )?;
    if exponent.is_finite() {
        let line = [x_lo, x_hi].map(|x| (x, (intercept + exponent * x.ln()).exp()));
        chart.draw_series(LineSeries::new(line, COLOURS[0].stroke_width(2)))?;
    }
    root.present()?;
    Ok(())
}
