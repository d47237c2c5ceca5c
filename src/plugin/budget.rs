//! The simulation's time budget per frame: which surfaces step this tick, in a fair order.

use std::time::Duration;

use bevy::ecs::reflect::ReflectResource;
use bevy::ecs::resource::Resource;
use bevy::platform::time::Instant;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;

/// Most time the simulation may take per frame, over every surface and every run of the
/// plugin's schedule in that frame (a resource, initialised from
/// [`MudPlugin::max_time_per_frame`](super::MudPlugin::max_time_per_frame); change it
/// at any time).
///
/// Each surface's step is whole and its result does not depend on when it is taken: a surface
/// that does not fit in what is left of the budget keeps its step for a later tick, and the
/// next tick starts with the first surface that waited, so every surface gets its turn. Each
/// frame's first run steps at least one surface, so the simulation always moves on.
///
/// A quasistatic surface's step (an avalanche of breaks, each followed by a relaxation) is
/// bounded by time too: once [`StepBudget::avalanche_time_per_tick`] has passed since its step
/// began in the tick, it stops before its next relaxation, Newton step or conjugate-gradient
/// iteration, and goes on from there at the next tick. Its clock waits for the step to end,
/// which is the same, bit for bit, however many ticks it took.
#[derive(Resource, Reflect, Debug, Clone, PartialEq)]
#[reflect(Resource, Default, Debug, PartialEq)]
pub struct StepBudget {
    /// `None` (the default): no bound; every surface steps every tick.
    pub max_time_per_frame: Option<Duration>,
    /// Most time a quasistatic surface's step spends relaxing per tick before it waits for the
    /// next (default [`DEFAULT_AVALANCHE_TIME`]; `None`: only
    /// [`SimParams::relaxation_budget`](crate::model::SimParams::relaxation_budget) bounds
    /// it). At least one conjugate-gradient iteration runs per tick, and the parts of a
    /// relaxation between iterations (the tangent, the multigrid setup, a line search, a window
    /// gathered) are not cut, so a tick can overrun it by those.
    pub avalanche_time_per_tick: Option<Duration>,
}

/// Default [`StepBudget::avalanche_time_per_tick`]: one millisecond per surface and tick.
pub const DEFAULT_AVALANCHE_TIME: Duration = Duration::from_millis(1);

impl Default for StepBudget {
    fn default() -> Self {
        Self {
            max_time_per_frame: None,
            avalanche_time_per_tick: Some(DEFAULT_AVALANCHE_TIME),
        }
    }
}

/// What the budget has spent this frame, where the round robin stands, and per-surface cost
/// estimates of this tick (reused, so steady stepping allocates nothing).
#[derive(Resource, Debug, Default)]
pub(crate) struct BudgetTracker {
    used: Duration,
    /// The real clock's update time of the frame `used` belongs to.
    frame: Option<Instant>,
    started: Option<Instant>,
    cursor: usize,
    /// This tick's surfaces in query order: `Some(cost)` for those that wait.
    costs: Vec<Option<Duration>>,
}

impl BudgetTracker {
    /// Keeps the stepping surfaces (`Some(estimated cost)` in query order) that fit in what is
    /// left of the frame's budget, in round-robin order from the first that waited last time;
    /// afterwards [`BudgetTracker::waiting`] says which wait.
    pub(crate) fn admit(&mut self, limit: Duration, costs: impl Iterator<Item = Option<Duration>>) {
        let left = limit.saturating_sub(self.used);
        let first_of_frame = self.used.is_zero();
        self.costs.clear();
        self.costs.extend(costs);
        let count = self.costs.len();
        let start = if count == 0 { 0 } else { self.cursor % count };
        let (mut spent, mut admitted, mut first_waiting) = (Duration::ZERO, 0usize, None);
        for k in 0..count {
            let i = (start + k) % count;
            let Some(cost) = self.costs[i] else { continue };
            let fits = spent + cost <= left || (admitted == 0 && first_of_frame);
            if fits && first_waiting.is_none() {
                spent += cost;
                admitted += 1;
                // Admitted: it does not wait.
                self.costs[i] = None;
            } else {
                first_waiting.get_or_insert(i);
            }
        }
        self.cursor = first_waiting.unwrap_or(start);
    }

    /// After [`BudgetTracker::admit`]: `true` for each surface (in query order) that waits.
    pub(crate) fn waiting(&self) -> impl Iterator<Item = bool> + '_ {
        self.costs.iter().map(Option::is_some)
    }

    /// Starts a new frame's budget when `frame` (the real clock's last update, once per frame)
    /// is not the frame the budget was spent in.
    pub(crate) fn begin_frame_if_new(&mut self, frame: Option<Instant>) {
        if frame != self.frame {
            self.frame = frame;
            self.used = Duration::ZERO;
        }
    }

    /// The simulation's work of this tick starts now.
    pub(crate) fn start(&mut self) {
        self.started = Some(Instant::now());
    }

    /// Adds the time since [`BudgetTracker::start`] to the frame's budget and returns it.
    pub(crate) fn spend(&mut self) -> Duration {
        let spent = self.started.take().map_or(Duration::ZERO, |t| t.elapsed());
        self.used += spent;
        spent
    }
}
