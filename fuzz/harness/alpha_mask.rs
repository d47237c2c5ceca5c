//! Fuzz target `alpha_mask`: [`AlphaMask`] from raw alpha values with a size given by the
//! input (any `u32` width and height), or from the bytes of a PNG ([`AlphaMask::from_png`]),
//! then a small grid cut to it. Nothing may panic or allocate for a size the input only
//! claims.

#![allow(dead_code)]

#[path = "input.rs"]
mod input;

use bevy::math::{Rect, Vec2};
use bevy_mudcrack::model::AlphaMask;
use bevy_mudcrack::{FixedPoints, Lattice};
use input::Input;

/// The memory limit the PNG decodes within: far below the fuzzer's RSS limit (2 GiB).
pub const LIMIT: u64 = 64 << 20;

/// The target's body: byte 0 picks raw alpha (even) or PNG (odd), byte 1 is the threshold,
/// bytes 2..5 the grid cut to the mask; then the width and height (4 bytes each,
/// little-endian) and the alpha values, or the PNG's bytes.
pub fn run(data: &[u8]) {
    let mut input = Input(data);
    let png = input.flag();
    let threshold = input.u8();
    let grid = input.bytes::<3>();
    let mask = if png {
        AlphaMask::from_png_with_limit(input.0, threshold, LIMIT)
    } else {
        let (width, height) = (input.u32() as usize, input.u32() as usize);
        AlphaMask::new(width, height, input.0.to_vec(), threshold)
    };
    match mask {
        Ok(mask) => cut(&mask, &mut Input(&grid)),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}

/// A grid of up to 24×24 points cut to `mask`, and a few points tested against it.
fn cut(mask: &AlphaMask, input: &mut Input) {
    let (w, h) = (1 + input.u8() as usize % 24, 1 + input.u8() as usize % 24);
    let flags = input.u8();
    let mut builder = Lattice::grid(w, h).max_bytes(LIMIT);
    if flags & 1 == 1 {
        builder = builder.periodic();
    }
    if flags & 2 == 2 {
        builder = builder.fixed(FixedPoints::None);
    }
    if flags & 4 == 4 {
        builder = builder.jitter(0.2, u64::from(flags));
    }
    let area = Rect::from_corners(Vec2::ZERO, Vec2::new(w as f32, h as f32));
    for p in [
        Vec2::ZERO,
        Vec2::splat(0.5),
        Vec2::NAN,
        Vec2::INFINITY,
        area.max,
    ] {
        let _ = mask.covers(area, p);
    }
    match builder.build_in_alpha(mask) {
        Ok(lattice) => assert!(lattice.point_count() <= w * h),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}
