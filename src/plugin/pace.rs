//! A surface's drying pace in game time: a designer's "dried in about 20 s", whatever Δt and the
//! tick rate are.

use bevy::ecs::component::Component;
use bevy::ecs::reflect::ReflectComponent;
use bevy::reflect::Reflect;

use crate::model::{ParamError, SimParams};

/// How much of the drying "dried" means: the rest lengths have gone this share of the way from
/// L0 to α·L0, which takes ln(1 / (1 − share)) / s of model time (s the shrink rate).
pub const DRIED_SHARE: f64 = 0.95;

/// Paces a surface to game time: with it, the surface dries (its rest lengths go
/// [`DRIED_SHARE`] of the way to α·L0) in about [`DryingPace::seconds`] of the game's time,
/// whatever its Δt and the tick rate. Without it a surface takes one step per tick.
///
/// The surface steps on the ticks where its model clock is behind the pace, so its results are
/// those of the same steps taken one per tick. It takes at most one step per tick: a pace that
/// asks for more (a short time, a small Δt) runs a step every tick. A surface whose steps take
/// more ticks than the pace allows (an avalanche bounded by
/// [`StepBudget`](super::StepBudget)) falls behind, and catches up by at most two steps.
/// Paused, asleep or out of sight, the pace stops with the surface's clock; single steps
/// ([`SurfaceControl::step_once`](super::SurfaceControl::step_once)) ignore it.
///
/// With [`SimParams::MUD`] the cracks run over roughly the first half of the drying time (see
/// `docs/model.md`).
#[derive(Component, Reflect, Debug, Clone, PartialEq)]
#[reflect(Component, Debug, PartialEq)]
pub struct DryingPace {
    seconds: f32,
    /// Model time the pace has allowed so far, kept within two steps of the clock.
    #[reflect(ignore)]
    allowed: f64,
}

impl DryingPace {
    /// A surface that dries in `seconds` of game time; `Err` unless it is finite and positive.
    pub fn dried_in(seconds: f32) -> Result<Self, ParamError> {
        if seconds.is_finite() && seconds > 0.0 {
            Ok(Self {
                seconds,
                allowed: 0.0,
            })
        } else {
            Err(ParamError {
                field: "drying_pace.seconds",
                value: seconds,
                allowed: "finite and > 0",
            })
        }
    }

    /// Game seconds the surface takes to dry.
    pub fn seconds(&self) -> f32 {
        self.seconds
    }

    /// Model seconds per game second for a surface with `params`: `None` when the surface
    /// does not dry (s = 0) or the pace was made invalid through reflection, and then it steps
    /// every tick.
    pub fn model_time_scale(&self, params: &SimParams) -> Option<f64> {
        let s = params.shrink_rate as f64;
        let seconds = self.seconds as f64;
        if !(s > 0.0 && seconds.is_finite() && seconds > 0.0) {
            return None;
        }
        let drying = (1.0 / (1.0 - DRIED_SHARE)).ln() / s;
        Some(drying / seconds)
    }

    /// Moves the pace on by `game_seconds` and says whether a step of a surface whose clock
    /// reads `clock` (model seconds) is due.
    pub(crate) fn advance(&mut self, params: &SimParams, clock: f64, game_seconds: f64) -> bool {
        let Some(scale) = self.model_time_scale(params) else {
            return true;
        };
        let dt = params.dt as f64;
        // At most two steps ahead of the clock: one due now and the fraction of the next, so that
        // a pace between whole ticks keeps its average, and a surface that fell behind catches
        // up by two steps, not in a burst.
        let cap = clock + 2.0 * dt;
        self.allowed = (self.allowed + game_seconds * scale).min(cap);
        if self.allowed < clock {
            // The clock was reset (or set from outside): start the pace from it.
            self.allowed = clock + game_seconds * scale;
        }
        self.allowed >= clock + dt * (1.0 - 1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_times_are_refused_by_name() {
        for seconds in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            let error = DryingPace::dried_in(seconds).unwrap_err();
            assert_eq!(error.field, "drying_pace.seconds");
        }
    }

    /// The mud preset (s = 0.005, Δt = 4) dried in 20 s at 64 Hz: ln 20 / 0.005 = 599.1 model
    /// seconds, 149.8 steps over 1280 ticks, a step every 8.55 ticks on average.
    #[test]
    fn the_mud_preset_steps_on_the_ticks_the_pace_asks_for() {
        let params = SimParams::MUD;
        let mut pace = DryingPace::dried_in(20.0).unwrap();
        let (mut clock, mut steps) = (0.0f64, 0u32);
        for _ in 0..1280 {
            if pace.advance(&params, clock, 1.0 / 64.0) {
                clock += params.dt as f64;
                steps += 1;
            }
        }
        let expected = 20.0f64.ln() / 0.005 / 4.0;
        assert!((steps as f64 - expected).abs() <= 1.0, "{steps} steps");
    }

    #[test]
    fn a_pace_faster_than_the_ticks_steps_every_tick_and_does_not_binge() {
        let params = SimParams::MUD;
        let mut pace = DryingPace::dried_in(0.1).unwrap();
        let mut clock = 0.0f64;
        for _ in 0..100 {
            assert!(pace.advance(&params, clock, 1.0 / 64.0));
            clock += params.dt as f64;
        }
        // Held back for 50 ticks (a long avalanche), then ticks that add no game time: the
        // surface catches up by two steps, not fifty.
        for _ in 0..50 {
            pace.advance(&params, clock, 1.0 / 64.0);
        }
        let mut caught_up = 0;
        while pace.advance(&params, clock, 0.0) {
            clock += params.dt as f64;
            caught_up += 1;
            assert!(caught_up <= 2);
        }
        assert_eq!(caught_up, 2);
    }

    #[test]
    fn a_surface_that_does_not_dry_steps_every_tick() {
        let params = SimParams {
            shrink_rate: 0.0,
            ..SimParams::MUD
        };
        let mut pace = DryingPace::dried_in(20.0).unwrap();
        assert_eq!(pace.model_time_scale(&params), None);
        assert!(pace.advance(&params, 0.0, 1.0 / 64.0));
    }
}
