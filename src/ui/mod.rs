//! An egui control panel for every surface (feature `egui`).
//!
//! [`MudUiPlugin`] shows one window listing each [`MudSurface`]: its model parameters, the
//! time-stepping scheme, substeps and kernel, and the seed (applied through
//! [`MudSurface::set_params`]; k, ε_T and the seed take effect at the next reset), buttons that
//! set every parameter to a preset (the seed model or [`SimParams::MUD`]) and reset, play/pause,
//! single step and reset buttons, the [`MudLayers`] toggles, and live figures from the
//! [`MudDiagnosticsPlugin`] diagnostics.

use bevy::app::{App, Plugin};
use bevy::ecs::prelude::*;
use bevy::ecs::query::QueryData;
use bevy::ecs::reflect::ReflectComponent;
use bevy::reflect::Reflect;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};

use crate::model::{Kernel, Scheme, SimParams, Substeps, ValueRange};
use bevy::diagnostic::{
    DiagnosticPath, DiagnosticsPlugin, DiagnosticsStore, FrameTimeDiagnosticsPlugin,
};

use crate::plugin::{
    MudDiagnosticsPlugin, MudSurface, SurfaceClock, SurfaceControl, SurfaceHealth, SurfaceSprings,
};
use crate::render::MudLayers;

/// Adds the panel. It reads what other plugins provide, and the game adds them (before or after
/// this one): [`EguiPlugin`], Bevy's `DiagnosticsPlugin` (in `DefaultPlugins`) and
/// `FrameTimeDiagnosticsPlugin`, and [`MudDiagnosticsPlugin`]. It never adds them itself (a game
/// adding one after it would then panic on a duplicate plugin): when one is missing once every
/// plugin is added ([`Plugin::finish`]), it logs an error naming the missing ones and adds no
/// panel.
#[derive(Debug, Clone, Copy, Default)]
pub struct MudUiPlugin;

/// The old name of [`MudUiPlugin`] (one prefix, `Mud`, for the crate's types).
#[deprecated(since = "0.5.0", note = "renamed `MudUiPlugin`; removed in 0.6")]
pub type MudcrackUiPlugin = MudUiPlugin;

/// The old name of [`MudUiPlugin`], as a value (`app.add_plugins(MudcrackUiPlugin)`).
#[deprecated(since = "0.5.0", note = "renamed `MudUiPlugin`; removed in 0.6")]
#[allow(non_upper_case_globals)]
pub const MudcrackUiPlugin: MudUiPlugin = MudUiPlugin;

impl MudUiPlugin {
    /// The plugins the panel needs that `app` lacks, by name (empty: none is missing).
    pub fn missing_plugins(app: &App) -> Vec<&'static str> {
        let mut missing = Vec::new();
        if !app.is_plugin_added::<EguiPlugin>() {
            missing.push("bevy_egui::EguiPlugin");
        }
        if !app.is_plugin_added::<DiagnosticsPlugin>() {
            missing.push("bevy::diagnostic::DiagnosticsPlugin");
        }
        if !app.is_plugin_added::<FrameTimeDiagnosticsPlugin>() {
            missing.push("bevy::diagnostic::FrameTimeDiagnosticsPlugin");
        }
        if !app.is_plugin_added::<MudDiagnosticsPlugin>() {
            missing.push("bevy_mudcrack::MudDiagnosticsPlugin");
        }
        missing
    }
}

impl Plugin for MudUiPlugin {
    fn build(&self, app: &mut App) {
        app.register_type::<MudSurfaceLabel>();
    }

    // In `finish`, once every plugin is added, so that the order they were added in does not
    // matter.
    fn finish(&self, app: &mut App) {
        let missing = Self::missing_plugins(app);
        if !missing.is_empty() {
            bevy::log::error!(
                "MudUiPlugin needs {}: add them to the app; the mud panel is off",
                missing.join(", ")
            );
            return;
        }
        app.add_systems(EguiPrimaryContextPass, panel);
    }
}

/// A label for the panel; give a surface one to name it there.
#[derive(Component, Reflect, Debug, Clone, PartialEq, Eq)]
#[reflect(Component, Debug, PartialEq)]
pub struct MudSurfaceLabel(pub String);

#[derive(QueryData)]
#[query_data(mutable)]
struct PanelSurface {
    entity: Entity,
    surface: &'static mut MudSurface,
    control: &'static mut SurfaceControl,
    clock: &'static SurfaceClock,
    springs: &'static SurfaceSprings,
    layers: Option<&'static mut MudLayers>,
    health: &'static SurfaceHealth,
    label: Option<&'static MudSurfaceLabel>,
}

fn range_ui(ui: &mut egui::Ui, name: &str, r: &mut ValueRange) -> bool {
    let mut changed = false;
    ui.horizontal(|ui| {
        ui.label(name);
        changed |= ui
            .add(egui::DragValue::new(&mut r.min).speed(0.005))
            .changed();
        ui.label("to");
        changed |= ui
            .add(egui::DragValue::new(&mut r.max).speed(0.005))
            .changed();
    });
    changed
}

fn params_ui(ui: &mut egui::Ui, p: &mut SimParams) -> bool {
    let mut changed = false;
    // Logarithmic sliders over wide ranges, never clamping: a value set in code outside a
    // slider's range is shown as it is, not silently changed.
    let mut slider = |ui: &mut egui::Ui, v: &mut f32, r: std::ops::RangeInclusive<f32>, t: &str| {
        let s = egui::Slider::new(v, r)
            .text(t)
            .logarithmic(true)
            .clamping(egui::SliderClamping::Never);
        changed |= ui.add(s).changed();
    };
    slider(ui, &mut p.alpha, 0.05..=1.0, "α  minimum length factor");
    slider(ui, &mut p.damping, 0.05..=1.0, "μ  damping per step");
    slider(ui, &mut p.shrink_rate, 1e-4..=1.0, "s  shrink rate");
    slider(ui, &mut p.dt, 1e-3..=2.0, "Δt  time step");
    slider(ui, &mut p.mass, 0.01..=100.0, "m  mass");
    changed |= range_ui(ui, "k  stiffness", &mut p.stiffness);
    changed |= range_ui(ui, "ε_T breaking strain", &mut p.breaking_strain);
    ui.horizontal(|ui| {
        ui.label("seed");
        changed |= ui.add(egui::DragValue::new(&mut p.seed)).changed();
    });
    changed |= scheme_ui(ui, p);
    changed
}

fn scheme_ui(ui: &mut egui::Ui, p: &mut SimParams) -> bool {
    let mut changed = false;
    let name = match p.scheme {
        Scheme::Original => "original (as specified)",
        Scheme::Exact { .. } => "exact shrink, damping per second",
        Scheme::Quasistatic { .. } => "quasistatic",
    };
    ui.horizontal(|ui| {
        ui.label("scheme");
        egui::ComboBox::from_id_salt("scheme")
            .selected_text(name)
            .show_ui(ui, |ui| {
                let options = [
                    (Scheme::Original, "original (as specified)"),
                    (
                        Scheme::Exact {
                            damping_per_second: 0.25,
                        },
                        "exact shrink, damping per second",
                    ),
                    (Scheme::Quasistatic { tolerance: 1e-4 }, "quasistatic"),
                ];
                for (scheme, label) in options {
                    let same = std::mem::discriminant(&scheme) == std::mem::discriminant(&p.scheme);
                    if ui.selectable_label(same, label).clicked() && !same {
                        p.scheme = scheme;
                        changed = true;
                    }
                }
            });
    });
    match &mut p.scheme {
        Scheme::Original => {}
        Scheme::Exact { damping_per_second } => {
            changed |= ui
                .add(
                    egui::Slider::new(damping_per_second, 0.0..=10.0)
                        .text("γ  damping per second")
                        .clamping(egui::SliderClamping::Never),
                )
                .changed();
        }
        Scheme::Quasistatic { tolerance } => {
            changed |= ui
                .add(
                    egui::Slider::new(tolerance, 1e-8..=1e-1)
                        .logarithmic(true)
                        .text("relaxation tolerance")
                        .clamping(egui::SliderClamping::Never),
                )
                .changed();
        }
    }
    ui.horizontal(|ui| {
        ui.label("substeps");
        let mut auto = p.substeps == Substeps::Auto;
        if ui.checkbox(&mut auto, "auto").changed() {
            p.substeps = if auto {
                Substeps::Auto
            } else {
                Substeps::Fixed(1)
            };
            changed = true;
        }
        if let Substeps::Fixed(n) = &mut p.substeps {
            changed |= ui.add(egui::DragValue::new(n).range(1..=64)).changed();
        }
    });
    ui.horizontal(|ui| {
        ui.label("kernel");
        changed |= ui
            .radio_value(&mut p.kernel, Kernel::Fast, "fast (grids)")
            .changed();
        changed |= ui
            .radio_value(&mut p.kernel, Kernel::Plain, "plain")
            .changed();
    });
    changed
}

fn panel(
    mut contexts: EguiContexts,
    mut surfaces: Query<PanelSurface>,
    diagnostics: Res<DiagnosticsStore>,
    mut errors: Local<Vec<(Entity, String)>>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    egui::Window::new("Drying mud")
        .default_pos([10.0, 10.0])
        .default_width(330.0)
        .default_height(640.0)
        .vscroll(true)
        .show(ctx, |ui| {
            let smoothed = |path: &DiagnosticPath| {
                diagnostics.get(path).and_then(|d| d.smoothed()).unwrap_or(0.0)
            };
            ui.label(format!(
                "{:.0} fps   simulation {:.2} ms per frame\n{:.0} steps/s   {:.2} M spring updates/s",
                smoothed(&FrameTimeDiagnosticsPlugin::FPS),
                smoothed(&MudDiagnosticsPlugin::SIMULATION_MS_PER_FRAME),
                smoothed(&MudDiagnosticsPlugin::STEPS_PER_SECOND),
                smoothed(&MudDiagnosticsPlugin::SPRING_UPDATES_PER_SECOND) / 1e6,
            ));
            ui.horizontal(|ui| {
                if ui.button("Pause all").clicked() {
                    surfaces.iter_mut().for_each(|mut s| s.control.pause());
                }
                if ui.button("Play all").clicked() {
                    surfaces.iter_mut().for_each(|mut s| s.control.resume());
                }
                if ui.button("Reset all").clicked() {
                    surfaces.iter_mut().for_each(|mut s| s.control.reset());
                }
            });
            for (n, mut s) in surfaces.iter_mut().enumerate() {
                let title = match s.label {
                    Some(l) => l.0.clone(),
                    None => format!("Surface {}", n + 1),
                };
                egui::CollapsingHeader::new(title)
                    .id_salt(s.entity)
                    .default_open(n == 0)
                    .show(ui, |ui| surface_ui(ui, &mut s, &mut errors));
            }
        });
    Ok(())
}

fn surface_ui(
    ui: &mut egui::Ui,
    s: &mut PanelSurfaceItem<'_, '_>,
    errors: &mut Vec<(Entity, String)>,
) {
    let entity = s.entity;
    ui.horizontal(|ui| {
        let label = if s.control.is_paused() {
            "Play"
        } else {
            "Pause"
        };
        if ui.button(label).clicked() {
            s.control.toggle_pause();
        }
        if ui.button("Step").clicked() {
            s.control.step_once();
        }
        if ui.button("Reset").clicked() {
            s.control.reset();
        }
    });
    if let Some(layers) = s.layers.as_mut() {
        ui.horizontal(|ui| {
            let mut l = **layers;
            ui.checkbox(&mut l.mud, "mud");
            ui.checkbox(&mut l.springs, "springs");
            ui.checkbox(&mut l.points, "points");
            layers.set_if_neq(l);
        });
    }
    let springs = s.springs;
    ui.label(format!(
        "simulated time {:.2} s ({} steps)\nlive springs {} / {}, broken {}",
        s.clock.time,
        s.clock.steps,
        springs.live(),
        springs.len(),
        springs.broken
    ));
    if let Some(reason) = s.health.reason() {
        ui.colored_label(
            egui::Color32::LIGHT_RED,
            format!("stopped: {reason}\nReset it or change a parameter to run it again."),
        );
    }
    ui.separator();
    if let Some(preset) = preset_ui(ui, s.surface.params()) {
        errors.retain(|(e, _)| *e != entity);
        match s.surface.set_params(preset) {
            // The preset's k and ε_T ranges apply at a reset.
            Ok(()) => s.control.reset(),
            Err(e) => errors.push((entity, e.to_string())),
        }
    }
    let mut params = s.surface.params().clone();
    if params_ui(ui, &mut params) {
        errors.retain(|(e, _)| *e != entity);
        if let Err(e) = s.surface.set_params(params) {
            errors.push((entity, e.to_string()));
        }
    }
    ui.small("k, ε_T and the seed apply at the next reset; an invalid value is reported in red and not applied.");
    for (_, e) in errors.iter().filter(|(e, _)| *e == entity) {
        ui.colored_label(egui::Color32::LIGHT_RED, e);
    }
}

/// The presets a click away: the seed model and [`SimParams::MUD`].
const PRESETS: [(&str, SimParams); 2] =
    [("Seed model", SimParams::DEFAULT), ("Mud", SimParams::MUD)];

/// A button per preset; the one clicked, with the surface's seed, to apply and reset with.
fn preset_ui(ui: &mut egui::Ui, current: &SimParams) -> Option<SimParams> {
    let mut chosen = None;
    ui.horizontal(|ui| {
        ui.label("Preset:");
        for (name, preset) in PRESETS {
            let params = SimParams {
                seed: current.seed,
                ..preset
            };
            let button = ui
                .add_enabled(params != *current, egui::Button::new(name))
                .on_hover_text("Sets every parameter to the preset's and resets the surface");
            if button.clicked() {
                chosen = Some(params);
            }
        }
    });
    chosen
}

#[cfg(test)]
mod tests {
    use bevy::app::App;
    use bevy::diagnostic::{DiagnosticsPlugin, FrameTimeDiagnosticsPlugin};

    use super::MudUiPlugin;
    use crate::plugin::MudDiagnosticsPlugin;

    /// The panel's presets are valid parameters, and the mud preset is one of them.
    #[test]
    fn the_presets_are_the_seed_model_and_the_mud_preset() {
        use crate::model::SimParams;
        for (name, preset) in super::PRESETS {
            assert_eq!(preset.validate(), Ok(()), "{name}");
        }
        assert_eq!(super::PRESETS[0].1, SimParams::default());
        assert_eq!(super::PRESETS[1].1, SimParams::MUD);
    }

    /// The game adds what the panel reads after the panel: no duplicate-plugin panic, and the
    /// one it left out is named.
    #[test]
    fn the_panel_adds_no_plugin_of_its_own_and_names_the_missing_ones() {
        let mut app = App::new();
        app.add_plugins(bevy::MinimalPlugins)
            .add_plugins(MudUiPlugin)
            .add_plugins((
                DiagnosticsPlugin,
                FrameTimeDiagnosticsPlugin::default(),
                MudDiagnosticsPlugin,
            ));
        app.finish();
        assert_eq!(
            MudUiPlugin::missing_plugins(&app),
            ["bevy_egui::EguiPlugin"]
        );
        let bare = App::new();
        assert_eq!(MudUiPlugin::missing_plugins(&bare).len(), 4);
    }
}
