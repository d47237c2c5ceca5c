//! Fuzz target `bake`: [`bake`] on hostile settings and inputs: a lattice of each variant
//! with its points moved by the input (NaNs and infinities included), its springs broken by
//! the input, break times, a period and a region from the input, and every setting from it.
//! The bake must refuse what it cannot do with an error, and finish what it accepts within its
//! settings' bounds; the maps' helpers run on what it gives.

#![allow(dead_code)]

#[path = "input.rs"]
mod input;
#[path = "seeds.rs"]
mod seeds;

use std::sync::OnceLock;

use bevy::math::{Rect, Vec2};
use bevy_mudcrack::Lattice;
use bevy_mudcrack::bake::{BakeInput, BakeSettings, CrackOpening, bake};
use input::Input;

/// Largest map the target bakes, in pixels (larger settings are only validated), so that an
/// execution stays short.
const MAX_BAKED_PIXELS: u64 = 128 * 128;

fn lattices() -> &'static [(&'static str, Lattice)] {
    static LATTICES: OnceLock<Vec<(&'static str, Lattice)>> = OnceLock::new();
    LATTICES.get_or_init(seeds::lattices)
}

/// A length in pixels: mostly small, sometimes any `u32`.
fn size(input: &mut Input) -> u32 {
    let raw = input.u32();
    if raw & 0x8000_0000 != 0 {
        raw & 0x7FFF_FFFF
    } else {
        1 + raw % 96
    }
}

/// The target's body.
pub fn run(data: &[u8]) {
    let mut input = Input(data);
    let lattices = lattices();
    let lattice = &lattices[input.u8() as usize % lattices.len()].1;
    let flags = input.u8();
    let mut settings = BakeSettings {
        width: size(&mut input),
        height: size(&mut input),
        supersampling: u32::from(input.u8() % 6),
        ..BakeSettings::default()
    };
    if flags & 1 == 1 {
        settings.cell_height = input.f32();
        settings.curl = input.f32();
        settings.curl_width = input.f32();
    }
    if flags & 2 == 2 {
        let (a, b) = (
            Vec2::new(input.f32(), input.f32()),
            Vec2::new(input.f32(), input.f32()),
        );
        settings.region = Some(Rect { min: a, max: b });
    }
    let period = match flags >> 2 & 3 {
        0 => None,
        1 => lattice.period(),
        _ => Some(Vec2::new(input.f32(), input.f32())),
    };
    let moves = flags & 16 == 16;
    let positions: Vec<Vec2> = (lattice.positions().iter())
        .map(|&p| {
            if moves && input.flag() {
                p + Vec2::new(input.f32(), input.f32())
            } else {
                p
            }
        })
        .collect();
    let alive: Vec<bool> = (0..lattice.spring_count())
        .map(|_| input.is_empty() || !input.flag())
        .collect();
    let times: Vec<f32> = (0..lattice.spring_count()).map(|_| input.f32()).collect();
    let mut bake_input = BakeInput {
        lattice,
        positions: &positions,
        alive: &alive,
        break_times: None,
        period,
        material: input.f32(),
    };
    if flags & 32 == 32 {
        bake_input = bake_input.with_break_times(&times);
    }
    let pixels = u64::from(settings.width) * u64::from(settings.height);
    if pixels > MAX_BAKED_PIXELS {
        // Too large to bake in an execution: refused or not, validating must not panic.
        let _ = settings.validate();
        let _ = bake_input.validate();
        return;
    }
    match bake(&bake_input, &settings) {
        Ok(maps) => {
            assert_eq!(maps.crack.len() as u64, pixels);
            let _ = (
                maps.crack_coverage(),
                maps.crack_area(),
                maps.max_distance(),
            );
            let _ = maps.seam();
            if let Err(e) = CrackOpening::from_maps(&maps) {
                assert!(!e.to_string().is_empty());
            }
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
}
