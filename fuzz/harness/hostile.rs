//! Snapshots a hostile or buggy writer would make: a valid file edited where a size or a count
//! is stored, its header's length and checksum made right again, so only the reader's checks
//! stand between it and the allocator. The regression inputs of the `snapshot` target, and the
//! files of the tests in tests/snapshot.rs.

#![allow(dead_code)]

#[path = "input.rs"]
mod input;

use bevy::math::Vec2;
use bevy_mudcrack::model::Kernel;
use bevy_mudcrack::snapshot::HEADER_LEN;
use bevy_mudcrack::{FixedPoints, Lattice, SimParams, Surface};

/// Postcard's varint of `v`.
pub fn varint(mut v: u64) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let byte = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(byte);
            return out;
        }
        out.push(byte | 0x80);
    }
}

/// `bytes` with its payload changed by `edit`, and the header's length and checksum made to
/// fit it again: what a writer would have written.
pub fn with_payload(bytes: &[u8], edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut payload = bytes[HEADER_LEN..].to_vec();
    edit(&mut payload);
    let mut out = bytes[..HEADER_LEN].to_vec();
    out[12..20].copy_from_slice(&(payload.len() as u64).to_le_bytes());
    out[20..24].copy_from_slice(&input::crc32(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    out
}

/// `bytes` with the only occurrence of `from` in its payload replaced by `to` (any length),
/// the header made right.
pub fn with_replaced(bytes: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    with_payload(bytes, |p| {
        let at: Vec<usize> = (0..p.len().saturating_sub(from.len()))
            .filter(|&i| p[i..].starts_with(from))
            .collect();
        assert_eq!(at.len(), 1, "the pattern {from:?} is in the payload once");
        p.splice(at[0]..at[0] + from.len(), to.iter().copied());
    })
}

/// The varints of a size, as a payload stores `[u64; 2]`.
fn size(width: u64, height: u64) -> Vec<u8> {
    [varint(width), varint(height)].concat()
}

/// A shape cut from a 301×257 grid (sizes whose varints are a pattern found once in the
/// payload): a strip of row 0 when `strip`, else a small disc.
pub fn cut_from_301_by_257(strip: bool) -> Vec<u8> {
    let lattice = Lattice::grid(301, 257)
        .fixed(FixedPoints::None)
        .build_masked(|p| {
            if strip {
                p.y < 0.1 && p.x < 10.0
            } else {
                p.distance(Vec2::new(4.0, 4.0)) < 3.0
            }
        })
        .expect("a shape of the grid");
    let params = SimParams {
        kernel: Kernel::Fast,
        ..SimParams::default()
    };
    let surface = Surface::new(lattice, params).expect("a valid surface");
    surface.snapshot().to_bytes()
}

/// That snapshot with its grid's stored size changed to `width`×`height`.
pub fn cut_grid_sized(strip: bool, width: u64, height: u64) -> Vec<u8> {
    with_replaced(
        &cut_from_301_by_257(strip),
        &size(301, 257),
        &size(width, height),
    )
}

/// A disc of a periodic 301×258 grid (a masked periodic grid: its full grid's size is
/// stored), with that size changed to `width`×`height`.
pub fn periodic_mesh_sized(width: u64, height: u64) -> Vec<u8> {
    let lattice = Lattice::grid(301, 258)
        .periodic()
        .fixed(FixedPoints::None)
        .build_masked(|p| p.distance(Vec2::new(6.0, 5.0)) < 3.0)
        .expect("a disc on a torus");
    let surface = Surface::new(lattice, SimParams::default()).expect("a valid surface");
    with_replaced(
        &surface.snapshot().to_bytes(),
        &size(301, 258),
        &size(width, height),
    )
}

/// Masked periodic grids whose stored grid size does not fit: past the memory limit, or with
/// no more points than the mesh.
pub fn bad_periodic_meshes() -> Vec<(String, Vec<u8>)> {
    [
        (1 << 40, 1 << 40),
        (u64::MAX, 2),
        (1 << 31, 1 << 20),
        (4, 4),
    ]
    .into_iter()
    .map(|(w, h)| (format!("periodic-mesh-{w}x{h}"), periodic_mesh_sized(w, h)))
    .collect()
}

/// The files and their kin, by name, each one the reader must refuse: a cut grid
/// whose rows table would be 137 GB ([2, 2^31 − 1]), one that loads as a strip and whose fast
/// step would allocate scratch rows 2^31 columns wide ([2^31 − 1, 2]), a size past `u64` and
/// a square one of 2^40 points.
pub fn oversized_cut_grids() -> Vec<(String, Vec<u8>)> {
    [
        (false, 2, (1 << 31) - 1),
        (true, (1 << 31) - 1, 2),
        (true, u64::MAX, 1),
        (false, 1 << 20, 1 << 20),
    ]
    .into_iter()
    .map(|(strip, w, h)| (format!("cut-grid-{w}x{h}"), cut_grid_sized(strip, w, h)))
    .collect()
}
