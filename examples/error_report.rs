//! Error against run time of the time-stepping schemes: a work-precision report.
//!
//! ```text
//! cargo run --release --no-default-features --example error_report -- --out docs
//! ```
//!
//! writes `DIR/error_vs_runtime.csv`, `DIR/error_vs_runtime.md` (a table) and
//! `DIR/error_vs_runtime.png` (log–log error against run time).
//!
//! # Cases
//! One rim-fixed 24×24 patch (spacing 1, m = 1, k ∈ [0.5, 1.5], α = 0.85, s = 0.01 per second),
//! stepped with `Surface::try_step` (the checked step, plain passes, one thread):
//!
//! - (a) **before fracture**: ε_T = 1000 (out of reach), seed 1. Error: max over springs and
//!   over t ∈ {20, 40, 100} s of |ε − ε*|/ε̄_T, with ε̄_T = 0.075 the mean breaking strain of
//!   the fracture case.
//! - (b), (c) **with fracture**: ε_T ∈ [0.05, 0.1], seeds 1..=8, run to t = 250 s. (b) the first
//!   break's time t₁ (the start of the step whose force pass breaks a spring for the dynamic
//!   schemes, the end of the step for the quasistatic scheme): mean over seeds of
//!   |t₁ − t₁*|/t₁*. (c) broken fraction and fragment count (connected groups of at least three
//!   points joined by live springs) at t = 250 s, mean and standard deviation over the seeds;
//!   the error is |mean − mean*|/mean* of the broken fraction.
//!
//! The reference (*) is the quasistatic scheme at tolerance 1e-9 and Δt = 0.25 s. Run time is
//! wall seconds per simulated second, the median over the eight fracture runs.
//!
//! Rows: the original scheme at Δt ∈ {0.4, 0.2, 0.1, 0.05} for μ = 0.9 and μ = 0.99; the exact
//! scheme (γ = 0.5/s, about critical damping of the patch's slowest mode) at Δt ∈ {0.4, 0.2,
//! 0.1, 0.05} and at Δt = 2 with auto substeps and with 4 substeps; the quasistatic scheme at
//! Δt = 1 for tolerances 1e-2 … 1e-5, and at Δt = 0.25 for tolerance 1e-4.
//!
//! The realistic preset (`SimParams::MUD`: its stiffness, strengths ε_T ∈ [0.05, 0.055],
//! α = 0.9, s = 0.005/s and substrate k_s = 0.001, on the same patch) has a block of its own
//! against its own reference (the same physics, quasistatic at tolerance 1e-9 and Δt = 0.25,
//! the global solver): the preset as it is (quasistatic, Δt = 4, tolerance 1e-3, the local
//! solver), the same with the global solver, and the original scheme (μ = 0.9) at Δt ∈ {0.4,
//! 0.1, 0.04} on the same physics, whose run times bracket the preset's. Its (a) strain error is
//! over ε̄_T = 0.0525.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use bevy_mudcrack::model::{EquilibriumSolver, Scheme, Substeps};
use bevy_mudcrack::{Lattice, SimParams, Surface, ValueRange};
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use plotters::prelude::*;

/// The font every label is drawn with (DejaVu Sans, see examples/assets/DejaVu-LICENSE.txt),
/// embedded so the plot needs no system fonts.
static FONT: &[u8] = include_bytes!("assets/DejaVuSans.ttf");

/// Run the error-against-run-time cases and write the report.
#[derive(Parser, Debug)]
#[command(about)]
struct Cli {
    /// Directory the CSV, Markdown table and PNG plot are written to.
    #[arg(long, default_value = "docs")]
    out: PathBuf,
    /// Seeds of the fracture case (at least 8 for the report).
    #[arg(long, default_value_t = 8)]
    seeds: u64,
}

const SIZE: usize = 24;
const ALPHA: f32 = 0.85;
const MEAN_EPS_T: f32 = 0.075;
const TIMES: [f64; 3] = [20.0, 40.0, 100.0];
const HORIZON: f64 = 250.0;

/// What a case simulates: the patch of the main block or the realistic preset's physics.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Physics {
    Patch,
    Mud,
}

/// One row of the report: a scheme with its settings.
#[derive(Clone, Debug)]
struct Case {
    physics: Physics,
    family: &'static str,
    label: String,
    dt: f32,
    damping: f32,
    scheme: Scheme,
    substeps: Substeps,
    /// The quasistatic scheme's solver.
    solver: EquilibriumSolver,
}

impl Case {
    fn params(&self, seed: u64, fracture: bool) -> SimParams {
        if self.physics == Physics::Mud {
            return SimParams {
                damping: self.damping,
                dt: self.dt,
                breaking_strain: if fracture {
                    SimParams::MUD.breaking_strain
                } else {
                    ValueRange::constant(1000.0)
                },
                seed,
                scheme: self.scheme,
                substeps: self.substeps,
                solver: self.solver,
                relaxation_budget: u32::MAX,
                ..SimParams::MUD
            };
        }
        SimParams {
            alpha: ALPHA,
            damping: self.damping,
            shrink_rate: 0.01,
            dt: self.dt,
            stiffness: ValueRange::new(0.5, 1.5),
            breaking_strain: if fracture {
                ValueRange::new(0.05, 0.1)
            } else {
                ValueRange::constant(1000.0)
            },
            mass: 1.0,
            seed,
            scheme: self.scheme,
            substeps: self.substeps,
            ..SimParams::default()
        }
    }

    /// The mean breaking strain of the fracture runs, the scale of the strain error.
    fn mean_eps_t(&self) -> f64 {
        match self.physics {
            Physics::Patch => MEAN_EPS_T as f64,
            Physics::Mud => SimParams::MUD.breaking_strain.lerp(0.5) as f64,
        }
    }

    fn steps_to(&self, t: f64) -> u64 {
        (t / self.dt as f64).round() as u64
    }
}

/// The blocks of the report: each reference with the rows measured against it.
fn cases() -> Vec<(Case, Vec<Case>)> {
    let mut rows = Vec::new();
    for mu in [0.9f32, 0.99] {
        for dt in [0.4f32, 0.2, 0.1, 0.05] {
            rows.push(Case {
                physics: Physics::Patch,
                family: if mu == 0.9 {
                    "seed μ=0.9"
                } else {
                    "seed μ=0.99"
                },
                label: format!("seed μ={mu} Δt={dt}"),
                dt,
                damping: mu,
                scheme: Scheme::Original,
                substeps: Substeps::Fixed(1),
                solver: EquilibriumSolver::Global,
            });
        }
    }
    let exact = Scheme::Exact {
        damping_per_second: 0.5,
    };
    for dt in [0.4f32, 0.2, 0.1, 0.05] {
        rows.push(Case {
            physics: Physics::Patch,
            family: "exact γ=0.5",
            label: format!("exact Δt={dt}"),
            dt,
            damping: 0.9,
            scheme: exact,
            substeps: Substeps::Fixed(1),
            solver: EquilibriumSolver::Global,
        });
    }
    for (substeps, name) in [(Substeps::Auto, "auto"), (Substeps::Fixed(4), "4")] {
        rows.push(Case {
            physics: Physics::Patch,
            family: "exact, substeps",
            label: format!("exact Δt=2 substeps {name}"),
            dt: 2.0,
            damping: 0.9,
            scheme: exact,
            substeps,
            solver: EquilibriumSolver::Global,
        });
    }
    for tolerance in [1e-2f32, 1e-3, 1e-4, 1e-5] {
        rows.push(Case {
            physics: Physics::Patch,
            family: "quasistatic Δt=1",
            label: format!("quasistatic Δt=1 tol={tolerance:e}"),
            dt: 1.0,
            damping: 0.9,
            scheme: Scheme::Quasistatic { tolerance },
            substeps: Substeps::Fixed(1),
            solver: EquilibriumSolver::Global,
        });
    }
    rows.push(Case {
        physics: Physics::Patch,
        family: "quasistatic Δt=0.25",
        label: "quasistatic Δt=0.25 tol=1e-4".into(),
        dt: 0.25,
        damping: 0.9,
        scheme: Scheme::Quasistatic { tolerance: 1e-4 },
        substeps: Substeps::Fixed(1),
        solver: EquilibriumSolver::Global,
    });
    let reference = Case {
        physics: Physics::Patch,
        family: "reference",
        label: "reference: quasistatic Δt=0.25 tol=1e-9".into(),
        dt: 0.25,
        damping: 0.9,
        scheme: Scheme::Quasistatic { tolerance: 1e-9 },
        substeps: Substeps::Fixed(1),
        solver: EquilibriumSolver::Global,
    };
    let mud_reference = Case {
        physics: Physics::Mud,
        label: "mud reference: quasistatic Δt=0.25 tol=1e-9".into(),
        ..reference.clone()
    };
    let preset = Case {
        physics: Physics::Mud,
        family: "mud preset",
        label: "mud preset: quasistatic Δt=4 tol=1e-3, local solver".into(),
        dt: SimParams::MUD.dt,
        damping: 0.9,
        scheme: SimParams::MUD.scheme,
        substeps: Substeps::Fixed(1),
        solver: SimParams::MUD.solver,
    };
    let mut mud_rows = vec![
        preset.clone(),
        Case {
            family: "mud preset, global solver",
            label: "mud preset: quasistatic Δt=4 tol=1e-3, global solver".into(),
            solver: EquilibriumSolver::Global,
            ..preset
        },
    ];
    // The original scheme at several run times, for a comparison at equal run time.
    for dt in [0.4f32, 0.1, 0.04] {
        mud_rows.push(Case {
            physics: Physics::Mud,
            family: "mud physics, original scheme",
            label: format!("mud physics: seed μ=0.9 Δt={dt}"),
            dt,
            damping: 0.9,
            scheme: Scheme::Original,
            substeps: Substeps::Fixed(1),
            solver: EquilibriumSolver::Global,
        });
    }
    vec![(reference, rows), (mud_reference, mud_rows)]
}

/// Strains of every spring at each of `TIMES` (before fracture).
fn strain_run(case: &Case, lattice: &Lattice) -> Vec<Vec<f32>> {
    let mut surface = Surface::new(lattice.clone(), case.params(1, false)).expect("valid");
    let mut out = Vec::new();
    for t in TIMES {
        let target = case.steps_to(t);
        while surface.steps < target {
            surface.try_step().expect("no divergence");
        }
        out.push(
            (0..surface.springs().len())
                .map(|i| surface.springs().strain(i, &surface.points().positions))
                .collect(),
        );
    }
    out
}

/// What one fracture run gives.
struct Fracture {
    first_break: f64,
    broken_fraction: f64,
    fragments: f64,
    wall_per_sim: f64,
}

fn fracture_run(case: &Case, lattice: &Lattice, seed: u64) -> Fracture {
    let mut surface = Surface::new(lattice.clone(), case.params(seed, true)).expect("valid");
    let quasistatic = matches!(case.scheme, Scheme::Quasistatic { .. });
    let steps = case.steps_to(HORIZON);
    let mut first_break = f64::NAN;
    let start = Instant::now();
    for _ in 0..steps {
        let before = surface.steps as f64 * case.dt as f64;
        surface.try_step().expect("no divergence");
        if first_break.is_nan() && !surface.last_breaks().is_empty() {
            first_break = if quasistatic {
                surface.steps as f64 * case.dt as f64
            } else {
                before
            };
        }
    }
    let wall = start.elapsed().as_secs_f64();
    Fracture {
        first_break,
        broken_fraction: surface.springs().broken as f64 / surface.springs().len() as f64,
        fragments: fragments(&surface) as f64,
        wall_per_sim: wall / HORIZON,
    }
}

/// Connected groups of at least three points joined by live springs.
fn fragments(surface: &Surface) -> usize {
    let n = surface.points().len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn find(p: &mut [usize], mut i: usize) -> usize {
        while p[i] != i {
            p[i] = p[p[i]];
            i = p[i];
        }
        i
    }
    for i in 0..surface.springs().len() {
        if surface.springs().alive[i] {
            let [a, b] = surface.springs().ends[i];
            let (ra, rb) = (find(&mut parent, a as usize), find(&mut parent, b as usize));
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let mut size = vec![0usize; n];
    for i in 0..n {
        let r = find(&mut parent, i);
        size[r] += 1;
    }
    size.iter().filter(|&&s| s >= 3).count()
}

fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// Results of one row.
struct Row {
    case: Case,
    wall_per_sim: f64,
    strain_error: f64,
    first_break_error: f64,
    broken: (f64, f64),
    fragments: (f64, f64),
    broken_error: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let cli = Cli::parse();
    std::fs::create_dir_all(&cli.out)?;
    let lattice = Lattice::grid(SIZE, SIZE).build()?;
    let blocks = cases();
    let seeds: Vec<u64> = (1..=cli.seeds).collect();
    let cases_count: usize = blocks.iter().map(|(_, rows)| rows.len() + 1).sum();
    let runs = cases_count as u64 * (1 + seeds.len() as u64);
    let bar = ProgressBar::new(runs);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} runs, {elapsed} elapsed, {msg}")
            .expect("valid template"),
    );
    let measure = |case: &Case| {
        bar.set_message(case.label.clone());
        let strains = strain_run(case, &lattice);
        bar.inc(1);
        let fracture: Vec<Fracture> = seeds
            .iter()
            .map(|&s| {
                let f = fracture_run(case, &lattice, s);
                bar.inc(1);
                f
            })
            .collect();
        (strains, fracture)
    };

    let mut results = Vec::new();
    for (reference, rows) in &blocks {
        let (ref_strains, ref_fracture) = measure(reference);
        let evaluate = |case: &Case, strains: &[Vec<f32>], fracture: &[Fracture]| -> Row {
            let strain_error = strains
                .iter()
                .zip(&ref_strains)
                .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs() as f64))
                .fold(0.0, f64::max)
                / case.mean_eps_t();
            let first_break_error = fracture
                .iter()
                .zip(&ref_fracture)
                .map(|(f, r)| (f.first_break - r.first_break).abs() / r.first_break)
                .sum::<f64>()
                / fracture.len() as f64;
            let broken_fractions =
                |f: &[Fracture]| -> Vec<f64> { f.iter().map(|f| f.broken_fraction).collect() };
            let broken = mean_sd(&broken_fractions(fracture));
            let frags = mean_sd(&fracture.iter().map(|f| f.fragments).collect::<Vec<_>>());
            let ref_broken = mean_sd(&broken_fractions(&ref_fracture));
            Row {
                case: case.clone(),
                wall_per_sim: median(fracture.iter().map(|f| f.wall_per_sim).collect()),
                strain_error,
                first_break_error,
                broken,
                fragments: frags,
                broken_error: (broken.0 - ref_broken.0).abs() / ref_broken.0,
            }
        };
        results.push(evaluate(reference, &ref_strains, &ref_fracture));
        for case in rows {
            let (strains, fracture) = measure(case);
            results.push(evaluate(case, &strains, &fracture));
        }
    }
    bar.finish_with_message("done");

    write_csv(&cli.out, &results)?;
    write_markdown(&cli.out, &results, seeds.len())?;
    plot(&cli.out, &results)?;
    println!(
        "wrote {}/error_vs_runtime.{{csv,md,png}}",
        cli.out.display()
    );
    Ok(())
}

fn settings(case: &Case) -> (String, String, String) {
    let damping = match case.scheme {
        Scheme::Original => format!("μ = {}", case.damping),
        Scheme::Exact { damping_per_second } => format!("γ = {damping_per_second}/s"),
        Scheme::Quasistatic { tolerance } => format!("tol = {tolerance:e}"),
    };
    let substeps = match case.substeps {
        Substeps::Fixed(n) => n.to_string(),
        Substeps::Auto => "auto".into(),
    };
    let scheme = match (case.scheme, case.solver) {
        (Scheme::Original, _) => "seed".into(),
        (Scheme::Exact { .. }, _) => "exact".into(),
        (Scheme::Quasistatic { .. }, EquilibriumSolver::Global) => "quasistatic".into(),
        (Scheme::Quasistatic { .. }, EquilibriumSolver::Local { radius }) => {
            format!("quasistatic, local r={radius}")
        }
    };
    (scheme, damping, substeps)
}

fn write_csv(dir: &std::path::Path, rows: &[Row]) -> std::io::Result<()> {
    let mut s = String::from(
        "case,scheme,dt,setting,substeps,wall_s_per_sim_s,strain_error,first_break_error,broken_fraction_mean,broken_fraction_sd,fragments_mean,fragments_sd,broken_fraction_error\n",
    );
    for r in rows {
        let (scheme, setting, substeps) = settings(&r.case);
        writeln!(
            s,
            "\"{}\",{},{},\"{}\",{},{:.4e},{:.4e},{:.4e},{:.4},{:.4},{:.2},{:.2},{:.4e}",
            r.case.label,
            scheme,
            r.case.dt,
            setting,
            substeps,
            r.wall_per_sim,
            r.strain_error,
            r.first_break_error,
            r.broken.0,
            r.broken.1,
            r.fragments.0,
            r.fragments.1,
            r.broken_error
        )
        .expect("write to string");
    }
    std::fs::write(dir.join("error_vs_runtime.csv"), s)
}

fn write_markdown(dir: &std::path::Path, rows: &[Row], seeds: usize) -> std::io::Result<()> {
    let mut s = String::new();
    writeln!(
        s,
        "| scheme | Δt | setting | substeps | run time (wall s / sim s) | (a) strain error | (b) first-break error | (c) broken fraction (mean ± sd) | (c) fragments (mean ± sd) | (c) broken-fraction error |"
    )
    .expect("write");
    writeln!(s, "|---|---|---|---|---|---|---|---|---|---|").expect("write");
    for r in rows {
        let (scheme, setting, substeps) = settings(&r.case);
        let scheme = match (r.case.family, r.case.physics) {
            ("reference", Physics::Patch) => format!("**reference** ({scheme})"),
            ("reference", Physics::Mud) => format!("**mud reference** ({scheme})"),
            (_, Physics::Mud) => format!("{} ({scheme})", r.case.family),
            _ => scheme,
        };
        writeln!(
            s,
            "| {} | {} | {} | {} | {:.2e} | {:.2e} | {:.2e} | {:.3} ± {:.3} | {:.1} ± {:.1} | {:.2e} |",
            scheme,
            r.case.dt,
            setting,
            substeps,
            r.wall_per_sim,
            r.strain_error,
            r.first_break_error,
            r.broken.0,
            r.broken.1,
            r.fragments.0,
            r.fragments.1,
            r.broken_error
        )
        .expect("write");
    }
    writeln!(
        s,
        "\n{SIZE}×{SIZE} rim-fixed patch, α = {ALPHA}, s = 0.01/s, k ∈ [0.5, 1.5], m = 1. (a): ε_T out of reach, max |ε − ε*|/ε̄_T at t = 20, 40, 100 s (ε̄_T = {MEAN_EPS_T}). (b), (c): ε_T ∈ [0.05, 0.1], {seeds} seeds, t = {HORIZON} s. Reference (*): quasistatic, tolerance 1e-9, Δt = 0.25. The last six rows: the realistic preset's physics (`SimParams::MUD`: k = 1, ε_T ∈ [0.05, 0.055], α = 0.9, s = 0.005/s, substrate k_s = 0.001) on the same patch, against the mud reference (the same physics, quasistatic with the global solver, tolerance 1e-9, Δt = 0.25; (a) over ε̄_T = 0.0525): the preset with its local solver and with the global one, and the original scheme at three Δt. Run time: median over the {seeds} fracture runs, one thread. Generated by `cargo run --release --no-default-features --example error_report -- --out docs`."
    )
    .expect("write");
    std::fs::write(dir.join("error_vs_runtime.md"), s)
}

fn plot(dir: &std::path::Path, rows: &[Row]) -> Result<(), Box<dyn std::error::Error>> {
    plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
        .map_err(|_| "the embedded font could not be read")?;
    let path = dir.join("error_vs_runtime.png");
    let root = BitMapBackend::new(&path, (1500, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (title, body) = root.split_vertically(40);
    title.draw(&Text::new(
        "Error against run time (log–log; lower left is better; an error of 0 is drawn at 1e-6)",
        (300, 8),
        ("sans-serif", 24),
    ))?;
    let panels = body.split_evenly((1, 3));
    let plotted: Vec<&Row> = rows
        .iter()
        .filter(|r| r.case.family != "reference")
        .collect();
    let families: Vec<&str> = {
        let mut f: Vec<&str> = plotted.iter().map(|r| r.case.family).collect();
        f.dedup();
        f
    };
    let colors = [
        RGBColor(214, 39, 40),
        RGBColor(255, 127, 14),
        RGBColor(31, 119, 180),
        RGBColor(23, 190, 207),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
    ];
    type Metric = fn(&Row) -> f64;
    let metrics: [(&str, Metric); 3] = [
        ("(a) strain error, max |ε − ε*| / mean ε_T", |r| {
            r.strain_error
        }),
        ("(b) first-break time, relative error", |r| {
            r.first_break_error
        }),
        ("(c) broken fraction, relative error", |r| r.broken_error),
    ];
    let floor = 1e-6;
    let (x_lo, x_hi) = plotted
        .iter()
        .map(|r| r.wall_per_sim)
        .fold((f64::MAX, 0.0f64), |(lo, hi), x| (lo.min(x), hi.max(x)));
    for (panel, (name, metric)) in panels.iter().zip(metrics) {
        let values: Vec<f64> = plotted.iter().map(|r| metric(r).max(floor)).collect();
        let (y_lo, y_hi) = values
            .iter()
            .fold((f64::MAX, 0.0f64), |(lo, hi), &y| (lo.min(y), hi.max(y)));
        let mut chart = ChartBuilder::on(panel)
            .caption(name, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(
                (x_lo / 2.0..x_hi * 2.0).log_scale(),
                (y_lo / 3.0..y_hi * 3.0).log_scale(),
            )?;
        chart
            .configure_mesh()
            .x_desc("wall seconds per simulated second")
            .y_desc("error")
            .label_style(("sans-serif", 13))
            .x_label_formatter(&|v| format!("{v:.0e}"))
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()?;
        for (family, color) in families.iter().zip(colors) {
            let points: Vec<(f64, f64)> = plotted
                .iter()
                .zip(&values)
                .filter(|(r, _)| r.case.family == *family)
                .map(|(r, &v)| (r.wall_per_sim, v))
                .collect();
            chart
                .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))?
                .label(*family)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
                });
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(("sans-serif", 12))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
    }
    root.present()?;
    Ok(())
}
