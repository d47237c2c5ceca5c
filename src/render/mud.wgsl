// bevy_mudcrack: the debugging layers of a surface (springs and points), unlit.
//
// Each vertex is one packed u32 (see look.wgsl) placed from the storage buffers (lattice.wgsl);
// the strain ratio ε/ε_T that colors a spring is computed there. The surface lies in the
// entity's local XY plane, +Z up. (The mud layer is drawn by `cells.wgsl`, through Bevy's PBR.)

#import bevy_pbr::{
    mesh_functions,
    view_transformations::position_world_to_clip,
}
#import bevy_mudcrack::look::{Vertex, culled, strain_color, point_color}
#import bevy_mudcrack::lattice::{MARKER_KIND, place_marker}

struct VertexOutput {
    @builtin(position) clip_position: vec4<f32>,
    @location(0) @interpolate(flat) kind: u32,
    // Strain ratio (springs) or fixed flag (points).
    @location(1) value: f32,
}

@vertex
fn vertex(v: Vertex) -> VertexOutput {
    var out: VertexOutput;
    let marker = place_marker(v.id);
    out.kind = MARKER_KIND;
    let world_from_local = mesh_functions::get_world_from_local(v.instance_index);
    let world_position = mesh_functions::mesh_position_local_to_world(world_from_local, vec4<f32>(marker.local, 1.0));
    out.clip_position = position_world_to_clip(world_position.xyz);
    if !marker.alive {
        out.clip_position = culled();
    }
    out.value = marker.value;
    return out;
}

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    if in.kind == 1u {
        return vec4<f32>(strain_color(in.value), 1.0);
    }
    return point_color(in.value);
}
