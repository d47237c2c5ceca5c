//! What a bake reads: [`BakeInput`] (a lattice with its current positions, live springs and
//! optional break times and period) and [`BreakTimes`], which records when springs broke.

use bevy::math::Vec2;

use super::error::BakeError;
use crate::crack_edges::material_length;
use crate::model::{Lattice, SimParams, SpringArrays, Surface};

/// The mud's length per unit of initial length of a surface with springs `springs` and
/// parameters `params` ([`material_length`] from its first spring: every rest length shrinks
/// alike).
pub fn surface_material(springs: &SpringArrays, params: &SimParams) -> f32 {
    let range = params.breaking_strain;
    match (
        springs.rest_lengths.first(),
        springs.initial_lengths.first(),
    ) {
        (Some(&rest), Some(&initial)) => {
            material_length(rest, initial, 0.5 * (range.min + range.max))
        }
        _ => 1.0,
    }
}

/// A surface's state as the bake sees it: which springs are alive, where the points are now,
/// and optionally when each spring broke and the period of a tileable lattice.
#[derive(Clone, Copy, Debug)]
pub struct BakeInput<'a> {
    /// The lattice: its triangles and their springs.
    pub lattice: &'a Lattice,
    /// Current position of every point.
    pub positions: &'a [Vec2],
    /// One flag per spring, `false` once broken.
    pub alive: &'a [bool],
    /// Simulated time each spring broke at (`f32::INFINITY` while alive), for the break-time
    /// map; `None`: no break-time map.
    pub break_times: Option<&'a [f32]>,
    /// The period of a periodic lattice: a triangle is drawn with its corners at their minimum
    /// images and repeated every period, so the maps tile seamlessly. `None`: not periodic.
    pub period: Option<Vec2>,
    /// The mud's length per unit of initial length ([`material_length`]): how much of each
    /// broken spring the plates on its two sides keep, so a crack is as wide as it opened. 1 for
    /// a surface that has not shrunk; 0 draws every triangle with a broken spring as crack, as
    /// bakes did before 0.6.
    pub material: f32,
}

impl<'a> BakeInput<'a> {
    /// The current state of `surface`, with no break times, periodic with the lattice's period
    /// when it has one ([`Lattice::period`]).
    pub fn from_surface(surface: &'a Surface) -> Self {
        Self {
            lattice: surface.lattice(),
            positions: &surface.points.positions,
            alive: &surface.springs.alive,
            break_times: None,
            period: surface.lattice().period(),
            material: surface_material(&surface.springs, surface.params()),
        }
    }

    /// The same input with the mud's length `material` per unit of initial length.
    pub fn with_material(self, material: f32) -> Self {
        Self { material, ..self }
    }

    /// The same input with the break times of `times` (see [`BreakTimes`]).
    pub fn with_break_times(self, times: &'a [f32]) -> Self {
        Self {
            break_times: Some(times),
            ..self
        }
    }

    /// The same input, periodic with `period` (a tileable bake).
    pub fn with_period(self, period: Vec2) -> Self {
        Self {
            period: Some(period),
            ..self
        }
    }

    /// Checks the array lengths against the lattice, that every position is finite, every
    /// break time ≥ 0 (or infinite), the period finite and positive and the mud's length finite
    /// and ≥ 0.
    pub fn validate(&self) -> Result<(), BakeError> {
        let (points, springs) = (self.lattice.point_count(), self.lattice.spring_count());
        let lengths = [
            ("positions", self.positions.len(), points),
            ("alive flags", self.alive.len(), springs),
            (
                "break times",
                self.break_times.map_or(springs, <[f32]>::len),
                springs,
            ),
        ];
        for (what, got, expected) in lengths {
            if got != expected {
                return Err(BakeError::Length {
                    what,
                    got,
                    expected,
                });
            }
        }
        if let Some(point) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(BakeError::NonFinitePosition { point });
        }
        if let Some(times) = self.break_times
            && let Some(spring) = times.iter().position(|t| t.is_nan() || *t < 0.0)
        {
            return Err(BakeError::BadBreakTime {
                spring,
                time: times[spring],
            });
        }
        if let Some(p) = self.period
            && !(p.is_finite() && p.x > 0.0 && p.y > 0.0)
        {
            return Err(BakeError::BadPeriod(p));
        }
        if !(self.material.is_finite() && self.material >= 0.0) {
            return Err(BakeError::BadMaterial(self.material));
        }
        Ok(())
    }
}

/// When each spring of a surface broke, in simulated seconds: `f32::INFINITY` until it breaks.
/// Call [`BreakTimes::record`] after every step; the kernels need not know about it.
#[derive(Clone, Debug, PartialEq)]
pub struct BreakTimes {
    times: Vec<f32>,
}

impl BreakTimes {
    /// No spring broken yet, for a lattice of `springs` springs.
    pub fn new(springs: usize) -> Self {
        Self {
            times: vec![f32::INFINITY; springs],
        }
    }

    /// Records the springs that broke in the surface's last step ([`Surface::last_breaks`]) at
    /// the surface's clock after that step ([`Surface::time`]). A spring already recorded keeps
    /// its first time; indices out of range are skipped.
    pub fn record(&mut self, surface: &Surface) {
        let now = surface.time as f32;
        for &spring in &surface.last_breaks {
            self.record_spring(spring, now);
        }
    }

    /// Records that `spring` broke at `time`, unless it already has a time; `false` when it
    /// had one or is out of range.
    pub fn record_spring(&mut self, spring: u32, time: f32) -> bool {
        match self.times.get_mut(spring as usize) {
            Some(t) if t.is_infinite() => {
                *t = time;
                true
            }
            _ => false,
        }
    }

    /// Number of springs the record is for.
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// `true` for a record of no springs.
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// One time per spring, in spring order.
    pub fn as_slice(&self) -> &[f32] {
        &self.times
    }

    /// The latest break recorded, or `None` when no spring has broken.
    pub fn last(&self) -> Option<f32> {
        self.times
            .iter()
            .copied()
            .filter(|t| t.is_finite())
            .reduce(f32::max)
    }
}
