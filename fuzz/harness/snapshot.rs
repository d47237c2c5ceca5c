//! Fuzz target `snapshot`: [`SurfaceSnapshot::from_bytes`] on hostile bytes.
//!
//! The first byte picks how the rest is read: as the file's raw bytes (mutations must get
//! past the magic, header and checksum themselves), or as a payload behind a header with the
//! right length and CRC-32 written in front of it (format version 2 or 1), so that mutations of
//! a seed's payload reach the decoder and the checks behind it. A snapshot that loads must
//! write bytes that load again to the same bytes, restore into a model surface and into an
//! ECS entity, and (where a step is cheap whatever the values) take a few steps; none of it
//! may panic, abort or allocate past the fuzzer's memory limit.

#![allow(dead_code)]

#[path = "input.rs"]
mod input;

use bevy::ecs::world::World;
use bevy_mudcrack::model::{Scheme, Substeps};
use bevy_mudcrack::snapshot::{FORMAT_VERSION, HEADER_LEN, MAGIC};
use bevy_mudcrack::{MudSurface, Surface, SurfaceSnapshot};

/// The memory limit the target loads with: far below the fuzzer's RSS limit (2 GiB), so that
/// anything allocating many times its estimate is caught.
pub const LIMIT: u64 = 64 << 20;

/// Largest surface the target steps.
const MAX_STEPPED_POINTS: usize = 2_000;

/// `payload` behind a header of format `version` with its length and checksum right.
pub fn with_header(payload: &[u8], version: u16) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(HEADER_LEN + payload.len());
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&version.to_le_bytes());
    bytes.extend_from_slice(&0u16.to_le_bytes());
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(&input::crc32(payload).to_le_bytes());
    bytes.extend_from_slice(payload);
    bytes
}

/// The fuzz input of a snapshot's bytes: mode byte 1 and its payload (so that the seed
/// corpus holds payloads the structure-aware mode mutates).
pub fn input_of(snapshot: &[u8]) -> Vec<u8> {
    let mut input = vec![1u8];
    input.extend_from_slice(&snapshot[HEADER_LEN..]);
    input
}

/// The target's body.
pub fn run(data: &[u8]) {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    match mode % 4 {
        0 => load(rest),
        1 => load(&with_header(rest, 2)),
        2 => load(&with_header(rest, FORMAT_VERSION)),
        _ => load(&with_header(rest, 1)),
    }
}

fn load(bytes: &[u8]) {
    let snapshot = match SurfaceSnapshot::from_bytes_with_limit(bytes, LIMIT) {
        Ok(snapshot) => snapshot,
        Err(e) => {
            assert!(!e.to_string().is_empty());
            return;
        }
    };
    let again = snapshot.to_bytes();
    let reread = SurfaceSnapshot::from_bytes_with_limit(&again, LIMIT)
        .expect("a loaded snapshot's own bytes load");
    assert!(
        reread.to_bytes() == again,
        "a snapshot's bytes change when written again"
    );
    let _ = format!("{snapshot:?}");
    let mut world = World::new();
    let surface = MudSurface::from_snapshot(snapshot.clone()).expect("a checked snapshot spawns");
    world.spawn(surface);
    let points = snapshot.points().len();
    let params = snapshot.params().clone();
    let mut surface = Surface::from_snapshot(snapshot).expect("a checked snapshot restores");
    // Automatic substeps may be up to 1024 a step: only on small surfaces.
    let substeps_ok = match params.substeps {
        Substeps::Fixed(n) => n <= 4,
        Substeps::Auto => points <= MAX_STEPPED_POINTS / 10,
    };
    // The relaxation budget bounds the quasistatic scheme's work a step.
    let quasistatic = matches!(params.scheme, Scheme::Quasistatic { .. });
    let budget_ok = !quasistatic || params.relaxation_budget <= 4;
    let cheap = substeps_ok && budget_ok && points <= MAX_STEPPED_POINTS;
    if cheap {
        for _ in 0..3 {
            let _ = surface.try_step();
            surface.step();
        }
        // Wetting heals broken springs: it reads the broken count and the alive flags together.
        surface.rewet(0.5);
        let _ = surface.try_step();
    }
}
