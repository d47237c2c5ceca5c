//! The fuzz targets' corpora (fuzz/corpus/<target>/, minimised with `cargo fuzz cmin`) and
//! their regression inputs (fuzz/regressions/<target>/, inputs that once failed), replayed on
//! stable through the same harness the targets run (fuzz/harness/*.rs): every input must run
//! without a panic. The ignored test `write_seed_corpora` writes the seeds the corpora started
//! from (a valid snapshot of every lattice variant, the parameter presets, pictures and bake
//! inputs), reproducibly.

#![cfg(all(feature = "serialize", feature = "image"))]
// The harness modules include their shared helpers (input.rs, seeds.rs, snapshot.rs) each on
// their own, as the fuzz targets build them one at a time.
#![allow(clippy::duplicate_mod)]

use std::path::{Path, PathBuf};

#[path = "../fuzz/harness/alpha_mask.rs"]
mod alpha_mask;
#[path = "../fuzz/harness/bake.rs"]
mod bake;
#[path = "../fuzz/harness/corpus.rs"]
mod corpus;
#[path = "../fuzz/harness/mud_params_asset.rs"]
mod mud_params_asset;
#[path = "../fuzz/harness/params_ron.rs"]
mod params_ron;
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

/// Writes the seed corpora into fuzz/corpus/<target>/seed-<name> (run with `--ignored`
/// before a fresh fuzzing campaign; the committed corpora are these seeds grown by the
/// fuzzer and minimised). The `snapshot` fuzz target writes the same seeds when
/// `MUDCRACK_WRITE_SEEDS` names a directory.
#[test]
#[ignore = "writes files: run by hand to regenerate the seeds"]
fn write_seed_corpora() {
    let written = corpus::write_seeds(&fuzz_dir()).unwrap();
    eprintln!("{written} seeds written");
}

#[test]
fn every_seed_runs() {
    let inputs = corpus::seed_inputs();
    for target in [
        "snapshot",
        "params_ron",
        "mud_params_asset",
        "alpha_mask",
        "bake",
    ] {
        assert!(
            inputs.iter().any(|(t, _, _)| *t == target),
            "no seed for {target}"
        );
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
