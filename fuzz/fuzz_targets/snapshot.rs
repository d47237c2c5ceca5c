#![no_main]

#[path = "../harness/corpus.rs"]
mod corpus;
#[path = "../harness/snapshot.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(
    init: {
        // `MUDCRACK_WRITE_SEEDS=. cargo +nightly fuzz run snapshot -- -runs=0` (in fuzz/) writes
        // every target's seeds and regression inputs (as the ignored test `write_seed_corpora`
        // does).
        if let Some(dir) = std::env::var_os("MUDCRACK_WRITE_SEEDS") {
            let written = corpus::write_seeds(std::path::Path::new(&dir)).expect("seeds written");
            eprintln!("{written} seeds written");
        }
    },
    |data: &[u8]| harness::run(data)
);
