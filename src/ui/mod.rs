//! An egui control panel for every surface (feature `egui`).
//!
//! [`MudcrackUiPlugin`] shows one window listing each [`MudSurface`]: its model parameters and
//! seed (applied through [`MudSurface::set_params`]; k, ε_T and the seed take effect at the next
//! reset), play/pause, single step and reset buttons, the [`MudLayers`] toggles, and live
//! statistics from [`MudStatsPlugin`].

use bevy::app::{App, Plugin};
use bevy::ecs::prelude::*;
use bevy::ecs::query::QueryData;
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};

use crate::model::{SimParams, ValueRange};
use crate::plugin::{MudSurface, SurfaceClock, SurfaceControl, SurfaceSprings};
use crate::render::{MudFrameStats, MudLayers, MudStatsPlugin, SurfaceStats};

/// Adds the panel (and [`EguiPlugin`] and [`MudStatsPlugin`] if the app lacks them).
#[derive(Debug, Clone, Copy, Default)]
pub struct MudcrackUiPlugin;

impl Plugin for MudcrackUiPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<EguiPlugin>() {
            app.add_plugins(EguiPlugin::default());
        }
        if !app.is_plugin_added::<MudStatsPlugin>() {
            app.add_plugins(MudStatsPlugin::default());
        }
        app.add_systems(EguiPrimaryContextPass, panel);
    }
}

/// A label for the panel; give a surface one to name it there.
#[derive(Component, Debug, Clone, PartialEq, Eq)]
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
    stats: Option<&'static SurfaceStats>,
    label: Option<&'static MudSurfaceLabel>,
}

fn range_sliders(ui: &mut egui::Ui, name: &str, r: &mut ValueRange, max: f32) -> bool {
    let mut changed = false;
    ui.horizontal(|ui| {
        ui.label(name);
        changed |= ui
            .add(
                egui::DragValue::new(&mut r.min)
                    .speed(0.005)
                    .range(0.0..=max),
            )
            .changed();
        ui.label("to");
        changed |= ui
            .add(
                egui::DragValue::new(&mut r.max)
                    .speed(0.005)
                    .range(0.0..=max),
            )
            .changed();
    });
    changed
}

fn params_ui(ui: &mut egui::Ui, p: &mut SimParams) -> bool {
    let mut changed = false;
    let mut slider = |ui: &mut egui::Ui, v: &mut f32, r: std::ops::RangeInclusive<f32>, t: &str| {
        changed |= ui.add(egui::Slider::new(v, r).text(t)).changed();
    };
    slider(ui, &mut p.alpha, 0.05..=1.0, "α  minimum length factor");
    slider(ui, &mut p.damping, 0.5..=1.0, "μ  damping");
    slider(ui, &mut p.shrink_rate, 0.0..=2.0, "s  shrink rate");
    slider(ui, &mut p.dt, 0.001..=0.2, "Δt  time step");
    slider(ui, &mut p.mass, 0.05..=10.0, "m  mass");
    changed |= range_sliders(ui, "k  stiffness", &mut p.stiffness, 20.0);
    changed |= range_sliders(ui, "ε_T breaking strain", &mut p.breaking_strain, 2.0);
    ui.horizontal(|ui| {
        ui.label("seed");
        changed |= ui.add(egui::DragValue::new(&mut p.seed)).changed();
    });
    changed
}

fn panel(
    mut contexts: EguiContexts,
    mut surfaces: Query<PanelSurface>,
    frame: Option<Res<MudFrameStats>>,
    mut errors: Local<Vec<(Entity, String)>>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    egui::Window::new("Drying mud")
        .default_pos([10.0, 10.0])
        .default_width(330.0)
        .vscroll(true)
        .show(ctx, |ui| {
            if let Some(f) = &frame {
                ui.label(format!(
                    "{:.0} fps   frame {:.1} ms   simulation {:.2} ms/frame",
                    f.fps, f.frame_ms, f.sim_ms_per_frame
                ));
            }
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
            ui.label("Keys in the example: space pauses, R resets.");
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
    if let Some(st) = s.stats {
        ui.label(format!(
            "{:.0} steps/s, {:.2} M spring updates/s",
            st.steps_per_second,
            st.spring_updates_per_second / 1e6
        ));
    }
    ui.separator();
    let mut params = s.surface.params().clone();
    if params_ui(ui, &mut params) {
        errors.retain(|(e, _)| *e != entity);
        if let Err(e) = s.surface.set_params(params) {
            errors.push((entity, e.to_string()));
        }
    }
    ui.small("k, ε_T and the seed apply at the next reset.");
    for (_, e) in errors.iter().filter(|(e, _)| *e == entity) {
        ui.colored_label(egui::Color32::LIGHT_RED, e);
    }
}
