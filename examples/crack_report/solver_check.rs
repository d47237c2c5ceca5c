//! `--solver-check SIZE`: the quasistatic scheme's local solver against its global one.
//!
//! The mud preset on `--seeds` periodic jittered grids of SIZE², run twice per seed: with the
//! global solver at `--reference-tolerance` (the reference: every break relaxes the whole surface,
//! to a tight residual) and with the local solver (`EquilibriumSolver::Local`, radius
//! `--check-radius`) at the preset's own tolerance. For each statistic the table gives both means
//! with the reference's seed-to-seed standard deviation, and whether the local solver's mean is
//! within one of them of the reference's.

use std::fmt::Write as _;

use bevy_mudcrack::SimParams;
use bevy_mudcrack::model::analysis::CrackStats;
use bevy_mudcrack::model::{EquilibriumSolver, Scheme};

use super::{Cli, PRESETS, Run, mean_sd, par_map, preset_params, run_with};

/// The statistics compared, by name.
type Stat = fn(&CrackStats) -> Option<f32>;
const STATS: [(&str, Stat); 5] = [
    ("speck share of the broken area", |s| s.speck_share),
    ("crack area fraction", |s| Some(s.crack_area_fraction)),
    ("mean cell area (triangles' area)", |s| s.mean_cell_area),
    ("junctions", |s| Some(s.junctions.len() as f32)),
    ("T share of the junctions", |s| s.t_share),
];

/// The two solvers' runs of one seed.
struct Pair {
    reference: Run,
    local: Run,
}

/// Runs the check and writes `DIR/solver_check.md`.
pub fn run(cli: &Cli, size: usize) -> Result<(), Box<dyn std::error::Error>> {
    let mud = PRESETS.into_iter().find(|p| p.mud).expect("the mud preset");
    let reference = |seed| SimParams {
        scheme: Scheme::Quasistatic {
            tolerance: cli.reference_tolerance,
        },
        solver: EquilibriumSolver::Global,
        ..preset_params(mud, seed)
    };
    let local = |seed| SimParams {
        solver: EquilibriumSolver::Local {
            radius: cli.check_radius,
        },
        ..preset_params(mud, seed)
    };
    // One job per run, the slow reference runs first so that the cores stay busy to the end.
    let jobs: Vec<(bool, u64)> = [true, false]
        .into_iter()
        .flat_map(|is_reference| (1..=cli.seeds).map(move |seed| (is_reference, seed)))
        .collect();
    let mut runs = par_map(cli.jobs, &jobs, |&(is_reference, seed)| {
        let params = if is_reference {
            reference(seed)
        } else {
            local(seed)
        };
        let r = run_with(mud, size, cli.steps, params);
        let name = if is_reference { "reference" } else { "local" };
        eprintln!(
            "{name} seed {seed}: {:.1} s, {} broken",
            r.seconds,
            r.surface.springs().broken
        );
        r
    })
    .into_iter();
    let references: Vec<Run> = runs.by_ref().take(cli.seeds as usize).collect();
    let pairs: Vec<Pair> = references
        .into_iter()
        .zip(runs)
        .map(|(reference, local)| Pair { reference, local })
        .collect();
    let report = table(cli, size, &pairs);
    print!("{report}");
    std::fs::create_dir_all(&cli.out)?;
    let path = cli.out.join("solver_check.md");
    std::fs::write(&path, report)?;
    println!("wrote {}", path.display());
    Ok(())
}

/// The Markdown table of the check.
fn table(cli: &Cli, size: usize, pairs: &[Pair]) -> String {
    let mut s = String::new();
    let steps = PRESETS
        .iter()
        .find(|p| p.mud)
        .map_or(0, |p| p.steps(cli.steps));
    writeln!(
        s,
        "# The local solver against the global one\n\n\
         The mud preset on {size}² periodic grids jittered by 0.1, {steps} steps, seeds 1 to {}. \
         Reference: the global solver at tolerance {:e}. Local: `EquilibriumSolver::Local {{ \
         radius: {} }}` at the preset's tolerance. Mean ± standard deviation over the seeds; \
         the last column is |local − reference| in units of the reference's standard deviation \
         (within: at most 1).\n",
        cli.seeds, cli.reference_tolerance, cli.check_radius
    )
    .unwrap();
    writeln!(s, "| statistic | reference | local | difference / sd |").unwrap();
    writeln!(s, "|---|---|---|---|").unwrap();
    let cell = |v: Option<(f64, f64)>| v.map_or("–".into(), |(m, d)| format!("{m:.4} ± {d:.4}"));
    for (name, stat) in STATS {
        let of = |pick: fn(&Pair) -> &Run| mean_sd(pairs.iter().map(|p| stat(&pick(p).stats)));
        let (reference, local) = (of(|p| &p.reference), of(|p| &p.local));
        let verdict = match (reference, local) {
            (Some((r, sd)), Some((l, _))) if sd > 0.0 => {
                let z = (l - r).abs() / sd;
                format!("{z:.2} ({})", if z <= 1.0 { "within" } else { "outside" })
            }
            (Some((r, _)), Some((l, _))) if r == l => "0 (within)".into(),
            (Some(_), Some(_)) => "∞ (outside: the reference does not vary)".into(),
            _ => "–".into(),
        };
        writeln!(
            s,
            "| {name} | {} | {} | {verdict} |",
            cell(reference),
            cell(local)
        )
        .unwrap();
    }
    let seconds = |pick: fn(&Pair) -> &Run| pairs.iter().map(|p| pick(p).seconds).sum::<f64>();
    let broken = |pick: fn(&Pair) -> &Run| {
        mean_sd(
            pairs
                .iter()
                .map(|p| Some(pick(p).surface.springs().broken as f32)),
        )
    };
    writeln!(
        s,
        "| broken springs | {} | {} | |\n| run time, all seeds (one core each) | {:.1} s | {:.1} s | |",
        cell(broken(|p| &p.reference)),
        cell(broken(|p| &p.local)),
        seconds(|p| &p.reference),
        seconds(|p| &p.local),
    )
    .unwrap();
    writeln!(
        s,
        "\nGenerated by `cargo run --release --example crack_report -- --solver-check {size} \
         --seeds {} --reference-tolerance {:e} --check-radius {} --out {}`.",
        cli.seeds,
        cli.reference_tolerance,
        cli.check_radius,
        cli.out.display()
    )
    .unwrap();
    s
}
