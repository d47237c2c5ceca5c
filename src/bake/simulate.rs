//! Simulating a surface to the end of its drying before a bake, recording when springs broke.

use super::input::BreakTimes;
use crate::model::{SettleCheck, Surface};

/// How [`simulate_to_end`] stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimulationEnd {
    /// The surface dried and came to rest ([`SettleCheck::is_settled`]).
    Settled,
    /// The step limit came first.
    StepLimit,
    /// The simulation diverged ([`Surface::divergence`] says how).
    Diverged,
}

/// Steps `surface` until it settles (checked every [`SettleCheck::check_every`] steps, as the
/// plugin puts surfaces to sleep), diverges, or has taken `max_steps` steps in all, recording
/// each spring's break time in `times`. `settle` is a [`SettleCheck`] or the plugin's
/// `&SleepSettings`. `on_check` sees the surface at every settle check (for a progress report).
pub fn simulate_to_end(
    surface: &mut Surface,
    times: &mut BreakTimes,
    settle: impl Into<SettleCheck>,
    max_steps: u64,
    mut on_check: impl FnMut(&Surface),
) -> SimulationEnd {
    let settle = settle.into();
    let every = settle.check_every.max(1);
    while surface.steps < max_steps {
        surface.step();
        times.record(surface);
        if surface.divergence().is_some() {
            return SimulationEnd::Diverged;
        }
        if surface.steps.is_multiple_of(every) {
            on_check(surface);
            if settle.is_settled(&surface.points, &surface.springs, surface.shrink()) {
                return SimulationEnd::Settled;
            }
        }
    }
    SimulationEnd::StepLimit
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{FixedPoints, Lattice, SimParams};

    /// A grid with every point fixed: its springs break as their rest lengths shrink under
    /// them, and it settles as soon as the rest lengths reach their targets. (The shrink rate
    /// is ten times the default, so it settles in a tenth of the steps.)
    fn surface() -> Surface {
        let lattice = Lattice::grid(12, 12)
            .fixed(FixedPoints::Mask(vec![true; 144]))
            .build()
            .unwrap();
        let params = SimParams {
            shrink_rate: 0.05,
            ..SimParams::default()
        };
        Surface::new(lattice, params).unwrap()
    }

    #[test]
    fn a_surface_is_simulated_until_it_settles_with_its_break_times() {
        let mut s = surface();
        let mut times = BreakTimes::new(s.springs.len());
        let sleep = SettleCheck::default();
        let mut checks = 0;
        let end = simulate_to_end(&mut s, &mut times, sleep, 1_000_000, |_| checks += 1);
        assert_eq!(end, SimulationEnd::Settled);
        assert!(sleep.is_settled(&s.points, &s.springs, s.shrink()));
        assert_eq!(checks as u64, s.steps / sleep.check_every);
        assert!(s.springs.alive.iter().any(|a| !a), "some springs broke");
        // Every broken spring has a time, every live one none.
        let recorded = times.as_slice();
        for (alive, t) in s.springs.alive.iter().zip(recorded) {
            assert_eq!(*alive, t.is_infinite());
        }
    }

    #[test]
    fn the_step_limit_stops_a_surface_that_has_not_settled() {
        let mut s = surface();
        let mut times = BreakTimes::new(s.springs.len());
        let end = simulate_to_end(&mut s, &mut times, SettleCheck::default(), 10, |_| {});
        assert_eq!(end, SimulationEnd::StepLimit);
        assert_eq!(s.steps, 10);
    }
}
