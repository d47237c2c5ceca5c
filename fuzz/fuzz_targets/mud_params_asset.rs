#![no_main]

#[path = "../harness/mud_params_asset.rs"]
mod harness;

libfuzzer_sys::fuzz_target!(|data: &[u8]| harness::run(data));
