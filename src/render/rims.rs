//! The pass that marks, on the GPU, the points on the rim of a crack (`rims.wgsl`): one byte per
//! point, written in a frame in which a surface's spring flags were uploaded, before any camera
//! draws. The mud's vertex stage reads a corner's byte to curl a rim, to find a cell's open
//! edges (their side walls and darkened rims) and so costs one read per corner instead of a
//! search of the springs at each point; the CPU does no work per spring.

use bevy::asset::{AssetServer, Handle};
use bevy::core_pipeline::schedule::camera_driver;
use bevy::ecs::prelude::*;
use bevy::render::render_resource::binding_types::{
    storage_buffer_read_only_sized, storage_buffer_sized,
};
use bevy::render::render_resource::{
    BindGroupEntries, BindGroupLayoutDescriptor, BindGroupLayoutEntries, Buffer,
    CachedComputePipelineId, ComputePassDescriptor, ComputePipelineDescriptor, PipelineCache,
    ShaderStages,
};
use bevy::render::renderer::{RenderContext, RenderGraph, RenderGraphSystems};
use bevy::render::{RenderApp, RenderStartup};
use bevy::shader::Shader;

/// The shader, embedded in the crate by [`MudRenderPlugin`](super::MudRenderPlugin).
const SHADER: &str = "embedded://bevy_mudcrack/render/rims.wgsl";
/// Invocations per workgroup (`@workgroup_size` in the shader), one per triangle.
const WORKGROUP: u32 = 64;
/// The most workgroups one dimension of a dispatch holds (WebGPU's guaranteed limit).
const MAX_GROUPS_PER_DIMENSION: u32 = 65_535;

/// A surface whose marks are out of date: its triangle table and spring flags (read) and its
/// marks (cleared, then written).
#[derive(Debug, Clone)]
pub(super) struct RimJob {
    pub(super) triangles: Buffer,
    pub(super) alive: Buffer,
    pub(super) marks: Buffer,
    pub(super) triangle_count: u32,
}

/// Render world: the surfaces whose marks the next frame rewrites. A job stays until the
/// pipeline is ready, so flags uploaded while the shader compiles are marked when it is.
#[derive(Resource, Debug, Default)]
pub(super) struct RimJobs(Vec<RimJob>);

impl RimJobs {
    /// Queues `job`, replacing one already queued for the same marks.
    pub(super) fn push(&mut self, job: RimJob) {
        self.0.retain(|queued| queued.marks.id() != job.marks.id());
        self.0.push(job);
    }
}

/// The compute pipeline and its bind group layout.
#[derive(Resource)]
struct RimPipeline {
    layout: BindGroupLayoutDescriptor,
    pipeline: CachedComputePipelineId,
}

/// Adds the pass to the render app (nothing without a renderer).
pub(super) fn add_to(app: &mut bevy::app::App) {
    let Some(render_app) = app.get_sub_app_mut(RenderApp) else {
        return;
    };
    render_app
        .init_resource::<RimJobs>()
        .add_systems(RenderStartup, queue_pipeline)
        .add_systems(
            RenderGraph,
            mark_rims
                .in_set(RenderGraphSystems::Render)
                .before(camera_driver),
        );
}

fn queue_pipeline(
    mut commands: Commands,
    assets: Res<AssetServer>,
    pipeline_cache: Res<PipelineCache>,
) {
    let layout = BindGroupLayoutDescriptor::new(
        "mudcrack rim marks",
        &BindGroupLayoutEntries::sequential(
            ShaderStages::COMPUTE,
            (
                storage_buffer_read_only_sized(false, None),
                storage_buffer_read_only_sized(false, None),
                storage_buffer_sized(false, None),
            ),
        ),
    );
    let shader: Handle<Shader> = assets.load(SHADER);
    let pipeline = pipeline_cache.queue_compute_pipeline(ComputePipelineDescriptor {
        label: Some("mudcrack rim marks".into()),
        layout: vec![layout.clone()],
        shader,
        entry_point: Some("mark_rims".into()),
        ..Default::default()
    });
    commands.insert_resource(RimPipeline { layout, pipeline });
}

/// Workgroups for `triangles` invocations, as (x, y) with x at most the dimension's limit.
fn dispatch_size(triangles: u32) -> (u32, u32) {
    let groups = triangles.div_ceil(WORKGROUP);
    if groups <= MAX_GROUPS_PER_DIMENSION {
        (groups, 1)
    } else {
        (
            MAX_GROUPS_PER_DIMENSION,
            groups.div_ceil(MAX_GROUPS_PER_DIMENSION),
        )
    }
}

/// Clears and rewrites the marks of every queued surface, before the cameras draw.
fn mark_rims(
    mut render_context: RenderContext,
    pipeline_cache: Res<PipelineCache>,
    pipeline: Option<Res<RimPipeline>>,
    mut jobs: ResMut<RimJobs>,
) {
    if jobs.0.is_empty() {
        return;
    }
    let Some(pipeline) = pipeline else {
        return;
    };
    let Some(compute) = pipeline_cache.get_compute_pipeline(pipeline.pipeline) else {
        return;
    };
    let layout = pipeline_cache.get_bind_group_layout(&pipeline.layout);
    let device = render_context.render_device().clone();
    for job in jobs.0.drain(..) {
        let bind_group = device.create_bind_group(
            "mudcrack rim marks",
            &layout,
            &BindGroupEntries::sequential((
                job.triangles.as_entire_buffer_binding(),
                job.alive.as_entire_buffer_binding(),
                job.marks.as_entire_buffer_binding(),
            )),
        );
        let encoder = render_context.command_encoder();
        encoder.clear_buffer(&job.marks, 0, None);
        if job.triangle_count == 0 {
            continue;
        }
        let (x, y) = dispatch_size(job.triangle_count);
        let mut pass = encoder.begin_compute_pass(&ComputePassDescriptor {
            label: Some("mudcrack rim marks"),
            ..Default::default()
        });
        pass.set_pipeline(compute);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dispatch_covers_every_triangle_within_the_dimension_limit() {
        for triangles in [
            1,
            64,
            65,
            1_996_002,
            64 * 65_535,
            64 * 65_535 + 1,
            200_000_000,
        ] {
            let (x, y) = dispatch_size(triangles);
            assert!(x <= MAX_GROUPS_PER_DIMENSION && y <= MAX_GROUPS_PER_DIMENSION);
            let covered = u64::from(x) * u64::from(y) * u64::from(WORKGROUP);
            assert!(covered >= u64::from(triangles), "{triangles}");
            // At most one row of workgroups more than needed.
            assert!(covered - u64::from(triangles) < u64::from(x) * u64::from(WORKGROUP));
        }
    }
}
