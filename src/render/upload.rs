//! Extraction: the simulation's arrays copied as they are into the layers' GPU buffers.

use bevy::camera::visibility::ViewVisibility;
use bevy::ecs::entity::EntityHashSet;
use bevy::ecs::prelude::*;
use bevy::render::Extract;
use bevy::render::render_asset::RenderAssets;
use bevy::render::renderer::RenderQueue;
use bevy::render::storage::GpuShaderBuffer;

use super::buffers::{BUFFERS, BufferKind, buffer_needed};
use super::edges::{CrackEdges, drying};
use super::state::MudRenderState;
use super::{rims, sight};
use crate::model::health::check_shapes;
use crate::plugin::{MudSurface, SurfacePoints, SurfaceSprings};

pub(super) type UploadQuery<'a> = (
    Entity,
    &'a MudSurface,
    Ref<'a, MudRenderState>,
    Ref<'a, SurfacePoints>,
    Ref<'a, SurfaceSprings>,
    Option<Ref<'a, CrackEdges>>,
);

/// Whether a surface's arrays fit its lattice and its render state was built for that
/// lattice, so that the upload indexes nothing out of bounds.
pub(super) fn fits_render_state(
    surface: &MudSurface,
    state: &MudRenderState,
    points: &SurfacePoints,
    springs: &SurfaceSprings,
) -> bool {
    // `is_built_for` compares the lattice's counts too.
    let lattice = surface.lattice();
    state.is_built_for(lattice) && check_shapes(lattice, points, springs).is_ok()
}

/// Render world, during extraction: copies each drawn surface's positions and spring flags (and,
/// for the springs layer, rest lengths and breaking strains) into its GPU buffers as they are,
/// with no work per spring on the CPU (the shaders derive triangle flags and strain ratios, the
/// rim pass the points on a crack's rim),
/// when they changed since the last frame (a sleeping or paused surface costs nothing) or were
/// never written, and some camera or light sees one of its layers (a surface off screen costs no
/// upload). Only the buffers of drawn layers are written; a surface whose arrays do not have the
/// lengths its render state was built for (a new lattice not rebuilt yet) is skipped that frame.
pub(super) fn upload_surfaces(
    surfaces: Extract<Query<UploadQuery>>,
    views: Extract<Query<&ViewVisibility>>,
    gpu: Res<RenderAssets<GpuShaderBuffer>>,
    queue: Res<RenderQueue>,
    mut rim_jobs: ResMut<rims::RimJobs>,
    mut scratch: Local<UploadScratch>,
) {
    let UploadScratch {
        uploaded,
        still_uploaded,
    } = &mut *scratch;
    still_uploaded.clear();
    for (entity, surface, state, points, springs, edges) in &surfaces {
        let drawn = state.drawn_flags();
        // Arrays that no longer fit the lattice (a component replaced from outside; the
        // simulation stops such a surface) or a lattice not rebuilt yet: draw nothing new
        // rather than read out of bounds.
        if !drawn.contains(&true) || !fits_render_state(surface, &state, &points, &springs) {
            continue;
        }
        // Nothing draws a surface no camera or light sees: it is written when it is seen again.
        if !sight::any_layer_seen(&state, &views) {
            continue;
        }
        let changed = points.is_changed()
            || springs.is_changed()
            || state.is_changed()
            || edges.as_ref().is_some_and(Ref::is_changed);
        if uploaded.contains(&entity) && !changed {
            still_uploaded.insert(entity);
            continue;
        }
        // Until every buffer in use exists on the GPU, a surface is written again every frame.
        let mut written = true;
        let drying = drying(surface, &springs);
        for (i, &(kind, _, _)) in BUFFERS.iter().enumerate() {
            if !kind.is_per_frame() || !buffer_needed(i, drawn) {
                continue;
            }
            let bytes: &[u8] = match kind {
                BufferKind::Positions => bytemuck::cast_slice(&points.positions),
                BufferKind::Alive => bytemuck::cast_slice(&springs.alive),
                BufferKind::RestLengths => bytemuck::cast_slice(&springs.rest_lengths),
                BufferKind::BreakingStrains => bytemuck::cast_slice(&springs.breaking_strain),
                BufferKind::Drying => bytemuck::cast_slice(&drying),
                BufferKind::Crossings
                | BufferKind::InitialPositions
                | BufferKind::Triangles
                | BufferKind::Ends
                | BufferKind::RimMarks => continue,
            };
            written &= match gpu.get(state.buffers.get(kind)) {
                Some(buffer) => write_padded(&queue, &buffer.buffer, bytes),
                None => bytes.is_empty(),
            };
        }
        // The crossings change only in frames springs broke (placed in the main world's next
        // frame on a new surface).
        if let Some(edges) = &edges
            && drawn[0]
            && (edges.is_changed() || !uploaded.contains(&entity) || state.is_changed())
        {
            written &= match gpu.get(state.buffers.get(BufferKind::Crossings)) {
                Some(buffer) => write_padded(&queue, &buffer.buffer, edges.crossings.bytes()),
                None => edges.crossings.bytes().is_empty(),
            };
        }
        if written {
            still_uploaded.insert(entity);
        }
        // New spring flags under the mud: its rim marks are rewritten before it is drawn.
        if drawn[0] {
            let get = |kind| gpu.get(state.buffers.get(kind)).map(|b| b.buffer.clone());
            let buffers = [
                BufferKind::Triangles,
                BufferKind::Alive,
                BufferKind::RimMarks,
            ];
            if let [Some(triangles), Some(alive), Some(marks)] = buffers.map(get) {
                rim_jobs.push(rims::RimJob {
                    triangles,
                    alive,
                    marks,
                    triangle_count: state.counts.triangles as u32,
                });
            }
        }
    }
    std::mem::swap(uploaded, still_uploaded);
}

/// Writes `bytes` at the start of `buffer`, the last partial word (a byte array's tail) padded
/// with zeros: the GPU copies whole 4-byte words. `false` if the buffer is too small.
pub(super) fn write_padded(
    queue: &RenderQueue,
    buffer: &bevy::render::render_resource::Buffer,
    bytes: &[u8],
) -> bool {
    let whole = bytes.len() & !3;
    if buffer.size() < bytes.len().next_multiple_of(4) as u64 {
        return false;
    }
    if whole > 0 {
        queue.write_buffer(buffer, 0, &bytes[..whole]);
    }
    if whole < bytes.len() {
        let mut tail = [0u8; 4];
        tail[..bytes.len() - whole].copy_from_slice(&bytes[whole..]);
        queue.write_buffer(buffer, whole as u64, &tail);
    }
    true
}

/// What [`upload_surfaces`] keeps from frame to frame: the surfaces whose buffers are up to date.
#[derive(Default)]
pub(super) struct UploadScratch {
    pub(super) uploaded: EntityHashSet,
    pub(super) still_uploaded: EntityHashSet,
}
