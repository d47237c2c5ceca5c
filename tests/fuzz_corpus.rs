//! The fuzz targets' corpora (fuzz/corpus/<target>/, minimised with `cargo fuzz cmin`) and
//! their regression inputs (fuzz/regressions/<target>/, inputs that once failed), replayed on
//! stable through the same harness the targets run (fuzz/harness/*.rs): every input must run
//! without a panic. The ignored test `write_seed_corpora` writes the seeds the corpora started
//! from (a valid snapshot of every lattice variant, the parameter presets, pictures and bake
//! inputs), reproducibly.

#![cfg(all(feature = "serialize", feature = "image"))]

use std::path::{Path, PathBuf};

#[path = "../fuzz/harness/alpha_mask.rs"]
mod alpha_mask;
#[path = "../fuzz/harness/bake.rs"]
mod bake;
#[path = "../fuzz/harness/mud_params_asset.rs"]
mod mud_params_asset;
#[path = "../fuzz/harness/params_ron.rs"]
mod params_ron;
#[path = "../fuzz/harness/pictures.rs"]
mod pictures;
#[path = "../fuzz/harness/seeds.rs"]
mod seeds;
#[path = "../fuzz/harness/snapshot.rs"]
mod snapshot;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz")
}

/// The files of `dir`, sorted (none when it does not exist).
fn files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .map(|e| e.expect("a readable directory entry").path())
                .filter(|p| p.is_file())
                .collect()
        })
        .unwrap_or_default();
    files.sort();
    files
}

/// Runs `run` on every input of the target's corpus and regressions; the corpus must not be
/// empty. A panic names the input.
fn replay(target: &str, run: fn(&[u8])) {
    let corpus = files(&fuzz_dir().join("corpus").join(target));
    assert!(!corpus.is_empty(), "no corpus for the fuzz target {target}");
    let regressions = files(&fuzz_dir().join("regressions").join(target));
    for path in corpus.iter().chain(&regressions) {
        let bytes = std::fs::read(path).expect("a readable corpus file");
        if std::panic::catch_unwind(|| run(&bytes)).is_err() {
            panic!("fuzz target {target} fails on {}", path.display());
        }
    }
    eprintln!(
        "{target}: {} corpus inputs and {} regressions replayed",
        corpus.len(),
        regressions.len()
    );
}

#[test]
fn the_snapshot_corpus_replays() {
    replay("snapshot", snapshot::run);
}

#[test]
fn the_params_ron_corpus_replays() {
    replay("params_ron", params_ron::run);
}

#[test]
fn the_mud_params_asset_corpus_replays() {
    replay("mud_params_asset", mud_params_asset::run);
}

#[test]
fn the_alpha_mask_corpus_replays() {
    replay("alpha_mask", alpha_mask::run);
}

#[test]
fn the_bake_corpus_replays() {
    replay("bake", bake::run);
}

/// The seeds of every target, by target and name.
fn seed_inputs() -> Vec<(&'static str, String, Vec<u8>)> {
    let mut out = Vec::new();
    for (name, bytes) in seeds::snapshots() {
        out.push(("snapshot", format!("{name}-payload"), snapshot::input_of(&bytes)));
        out.push(("snapshot", format!("{name}-raw"), [&[0u8][..], &bytes].concat()));
    }
    let mut texts = vec![
        ("default".to_string(), bevy_mudcrack::SimParams::default().to_ron()),
        ("partial".to_string(), "(alpha: 0.8, stiffness: (min: 1.0, max: 2.0))".to_string()),
        ("empty".to_string(), "()".to_string()),
    ];
    for (name, params) in seeds::params() {
        texts.push((name.to_string(), params.to_ron()));
    }
    let presets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/presets");
    for path in files(&presets) {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        texts.push((name, std::fs::read_to_string(&path).unwrap()));
    }
    for (name, text) in texts {
        out.push(("params_ron", name.clone(), text.clone().into_bytes()));
        out.push(("mud_params_asset", name, text.into_bytes()));
    }
    // Raw alpha: mode 0, threshold, the grid's three bytes, width and height, the values.
    let mut raw = vec![0u8, 128, 11, 9, 0];
    raw.extend_from_slice(&4u32.to_le_bytes());
    raw.extend_from_slice(&3u32.to_le_bytes());
    raw.extend((0..12).map(|i| (i * 23) as u8));
    out.push(("alpha_mask", "raw-4x3".into(), raw));
    let png = pictures::png(6, 4);
    for (name, picture) in [
        ("png-6x4", png.clone()),
        ("png-claims-60x40", pictures::with_claimed_size(&png, 60, 40)),
    ] {
        out.push(("alpha_mask", name.into(), [&[1u8, 100, 9, 7, 5][..], &picture].concat()));
    }
    // Bake: each lattice, small maps, then with moved points, broken springs and break times.
    for lattice in 0..seeds::lattices().len() as u8 {
        for flags in [0u8, 4 | 16 | 32] {
            let mut input = vec![lattice, flags];
            input.extend_from_slice(&31u32.to_le_bytes());
            input.extend_from_slice(&17u32.to_le_bytes());
            input.push(2);
            input.extend((0..200u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8));
            out.push(("bake", format!("lattice-{lattice}-flags-{flags}"), input));
        }
    }
    out
}

/// Writes the seed corpora into fuzz/corpus/<target>/seed-<name> (run with `--ignored`
/// before a fresh fuzzing campaign; the committed corpora are these seeds grown by the
/// fuzzer and minimised).
#[test]
#[ignore = "writes files: run by hand to regenerate the seeds"]
fn write_seed_corpora() {
    for (target, name, bytes) in seed_inputs() {
        let dir = fuzz_dir().join("corpus").join(target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(format!("seed-{name}")), bytes).unwrap();
    }
}

#[test]
fn every_seed_runs() {
    let inputs = seed_inputs();
    for target in ["snapshot", "params_ron", "mud_params_asset", "alpha_mask", "bake"] {
        assert!(inputs.iter().any(|(t, _, _)| *t == target), "no seed for {target}");
    }
    for (target, name, bytes) in inputs {
        let run: fn(&[u8]) = match target {
            "snapshot" => snapshot::run,
            "params_ron" => params_ron::run,
            "mud_params_asset" => mud_params_asset::run,
            "alpha_mask" => alpha_mask::run,
            _ => bake::run,
        };
        if std::panic::catch_unwind(|| run(&bytes)).is_err() {
            panic!("the {target} seed {name} fails");
        }
    }
}
