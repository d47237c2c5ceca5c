//! The simulation's figures as Bevy [`Diagnostic`]s, for `DiagnosticsStore` readers (the egui
//! panel, `LogDiagnosticsPlugin`, a game's own overlay).

use bevy::app::{App, Last, Plugin};
use bevy::diagnostic::{Diagnostic, DiagnosticPath, Diagnostics, RegisterDiagnostic};
use bevy::ecs::query::With;
use bevy::ecs::system::{Local, Query, Res};
use bevy::time::{Real, Time};

use super::components::{MudSurface, SurfaceSprings};
use super::totals::SimulationTotals;

/// Records, once per frame (in `Last`), the simulation's rates and spring counts as Bevy
/// diagnostics, from the [`SimulationTotals`] that [`MudPlugin`](super::MudPlugin)
/// keeps in whatever schedule it runs in. Add it beside `MudPlugin` (without it, a warning
/// says so and the figures stay at zero).
///
/// Read them from `DiagnosticsStore` by the paths below, e.g.
/// `store.get(&MudDiagnosticsPlugin::STEPS_PER_SECOND).and_then(|d| d.smoothed())`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MudDiagnosticsPlugin;

impl MudDiagnosticsPlugin {
    /// Surface steps per wall-clock second, over every surface.
    pub const STEPS_PER_SECOND: DiagnosticPath =
        DiagnosticPath::const_new("mudcrack/steps_per_second");
    /// Spring updates (live springs × steps) per wall-clock second, over every surface.
    pub const SPRING_UPDATES_PER_SECOND: DiagnosticPath =
        DiagnosticPath::const_new("mudcrack/spring_updates_per_second");
    /// Wall-clock milliseconds the simulation took in the frame, over every run of its schedule.
    pub const SIMULATION_MS_PER_FRAME: DiagnosticPath =
        DiagnosticPath::const_new("mudcrack/simulation_ms_per_frame");
    /// The old name of [`SIMULATION_MS_PER_FRAME`](Self::SIMULATION_MS_PER_FRAME) (the same
    /// path).
    #[deprecated(
        since = "0.5.0",
        note = "use `MudDiagnosticsPlugin::SIMULATION_MS_PER_FRAME`, the same path; removed in 0.6"
    )]
    pub const SIMULATION_TIME_PER_FRAME: DiagnosticPath = Self::SIMULATION_MS_PER_FRAME;
    /// Live springs, over every surface.
    pub const LIVE_SPRINGS: DiagnosticPath = DiagnosticPath::const_new("mudcrack/live_springs");
    /// Broken springs, over every surface.
    pub const BROKEN_SPRINGS: DiagnosticPath = DiagnosticPath::const_new("mudcrack/broken_springs");
}

impl Plugin for MudDiagnosticsPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<SimulationTotals>()
            .register_diagnostic(Diagnostic::new(Self::STEPS_PER_SECOND).with_suffix(" steps/s"))
            .register_diagnostic(
                Diagnostic::new(Self::SPRING_UPDATES_PER_SECOND).with_suffix(" updates/s"),
            )
            .register_diagnostic(Diagnostic::new(Self::SIMULATION_MS_PER_FRAME).with_suffix(" ms"))
            .register_diagnostic(
                Diagnostic::new(Self::LIVE_SPRINGS)
                    .with_smoothing_factor(0.0)
                    .with_max_history_length(1),
            )
            .register_diagnostic(
                Diagnostic::new(Self::BROKEN_SPRINGS)
                    .with_smoothing_factor(0.0)
                    .with_max_history_length(1),
            )
            .add_systems(Last, measure);
    }

    // Once every plugin is added, so that the order they were added in does not matter.
    fn finish(&self, app: &mut App) {
        if !app.is_plugin_added::<super::MudPlugin>() {
            bevy::log::warn!(
                "MudDiagnosticsPlugin measures what MudPlugin simulates, and the app has no \
                 MudPlugin: add it (bevy_mudcrack::MudPlugin), or the figures stay at zero"
            );
        }
    }
}

/// Turns the totals' growth since the last frame into this frame's measurements.
fn measure(
    mut diagnostics: Diagnostics,
    time: Res<Time<Real>>,
    totals: Res<SimulationTotals>,
    mut last: Local<SimulationTotals>,
    surfaces: Query<&SurfaceSprings, With<MudSurface>>,
) {
    // The totals are a public resource: a game may reset them (or set them to anything). Totals
    // below the last frame's started again from zero, and count from there.
    let since = |now: u64, then: u64| now.checked_sub(then).unwrap_or(now);
    let (steps, updates, busy) = (
        since(totals.steps, last.steps),
        since(totals.spring_updates, last.spring_updates),
        totals.busy.checked_sub(last.busy).unwrap_or(totals.busy),
    );
    *last = totals.clone();
    let dt = time.delta_secs_f64();
    if dt > 0.0 {
        diagnostics.add_measurement(&MudDiagnosticsPlugin::STEPS_PER_SECOND, || {
            steps as f64 / dt
        });
        diagnostics.add_measurement(&MudDiagnosticsPlugin::SPRING_UPDATES_PER_SECOND, || {
            updates as f64 / dt
        });
    }
    diagnostics.add_measurement(&MudDiagnosticsPlugin::SIMULATION_MS_PER_FRAME, || {
        busy.as_secs_f64() * 1e3
    });
    let (live, broken) = surfaces
        .iter()
        .fold((0usize, 0usize), |(l, b), s| (l + s.live(), b + s.broken));
    diagnostics.add_measurement(&MudDiagnosticsPlugin::LIVE_SPRINGS, || live as f64);
    diagnostics.add_measurement(&MudDiagnosticsPlugin::BROKEN_SPRINGS, || broken as f64);
}
