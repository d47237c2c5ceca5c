//! Adhesion to the ground under the layer ([`Substrate`]): every free point is tied to an anchor (where it
//! started) by a spring of stiffness k_s that can slip or detach.
//!
//! With only a fixed rim, stress reaches the inside of a layer through the lattice alone, and a
//! piece that has cracked free relaxes and never divides again. Held by the ground, the layer is
//! loaded everywhere as it shrinks, and the cells' size follows from the ratio k/k_s (the
//! screening length ≈ a·√(k/k_s)): the mechanism that sets cell size in real mud.
//!
//! The tether's force on point i is `−k_s·(x_i − anchor_i)`. When its magnitude would pass the
//! friction threshold `slip_force`, the anchor slides after the point (Coulomb friction: the
//! force stays at the threshold, along the same direction); when the point is
//! `detach_distance` or farther from its anchor, the tether breaks for good.

use bevy::math::Vec2;

use super::params::Substrate;
use super::periodic::separation;
use super::state::PointArrays;

/// Ties every free point to the ground under it if it is not yet tied: fills
/// [`PointArrays::anchors`] with the current positions and [`PointArrays::tethered`] with the
/// free flags, once (when their lengths do not match the point count).
pub fn ensure_tethers(points: &mut PointArrays) {
    let n = points.positions.len();
    if points.anchors.len() != n || points.tethered.len() != n {
        points.anchors.clone_from(&points.positions);
        points.tethered.clear();
        points.tethered.extend(points.fixed.iter().map(|&f| !f));
    }
}

/// The substrate's pass, after the spring forces: adds each tethered free point's tether force
/// to its force, sliding anchors held past the friction threshold and breaking tethers
/// stretched to the detach distance. On a periodic lattice (`period`) a point is measured from
/// its anchor by the minimum image. Does nothing when the substrate is off.
pub fn tether_forces(points: &mut PointArrays, substrate: &Substrate, period: Option<Vec2>) {
    if !substrate.is_active() {
        return;
    }
    ensure_tethers(points);
    let ks = substrate.stiffness;
    let slip_length = substrate.slip_force / ks;
    let PointArrays {
        positions,
        forces,
        fixed,
        anchors,
        tethered,
        ..
    } = points;
    for i in 0..positions.len() {
        if !tethered[i] || fixed[i] {
            continue;
        }
        let d = separation(anchors[i], positions[i], period);
        let l = d.length();
        if l >= substrate.detach_distance {
            tethered[i] = false;
            continue;
        }
        let d = if l > slip_length {
            // Slide the anchor to the slip length behind the point.
            let held = d * (slip_length / l);
            anchors[i] = positions[i] - held;
            held
        } else {
            d
        };
        forces[i] -= ks * d;
    }
}
