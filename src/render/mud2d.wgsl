// bevy_mudcrack: a surface's layers through Bevy's 2D pipeline (Mesh2d, for a Camera2d),
// unlit as Bevy's 2D is. The same packed vertices and storage buffers as the 3D layers
// (lattice.wgsl); the layer is told by a shader definition from the mesh's attribute.

#import bevy_sprite::mesh2d_functions
#import bevy_mudcrack::look::{Vertex, KIND_FLOOR, culled, brightness, edge_shade, strain_color, point_color}
#import bevy_mudcrack::lattice::{look, place_mud, place_marker, MARKER_KIND}

struct VertexOutput {
    @builtin(position) clip_position: vec4<f32>,
    @location(0) @interpolate(flat) kind: u32,
    // Brightness (mud), strain ratio (springs) or fixed flag (points).
    @location(1) value: f32,
    // 1 at a piece's cut edge, 0 at the lattice's points.
    @location(2) edge: f32,
}

@vertex
fn vertex(v: Vertex) -> VertexOutput {
    var out: VertexOutput;
    var local: vec3<f32>;
    var alive: bool;
    out.edge = 0.0;
#ifdef MUD_LAYER
    let placed = place_mud(v.id);
    local = placed.local;
    alive = placed.alive;
    out.kind = placed.corner.kind;
    out.value = brightness(look, placed.corner.kind, placed.initial, placed.corner.triangle);
    out.edge = placed.edge;
#else
    let marker = place_marker(v.id);
    out.kind = MARKER_KIND;
    local = marker.local;
    alive = marker.alive;
    out.value = marker.value;
#endif
    let world_from_local = mesh2d_functions::get_world_from_local(v.instance_index);
    out.clip_position = mesh2d_functions::mesh2d_position_local_to_clip(world_from_local, vec4<f32>(local, 1.0));
    if !alive {
        out.clip_position = culled();
    }
    return out;
}

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    if in.kind == 1u {
        return vec4<f32>(strain_color(in.value), 1.0);
    }
    if in.kind == 2u {
        return point_color(in.value);
    }
    if in.kind == KIND_FLOOR {
        return vec4<f32>(look.floor_color.rgb * in.value, 1.0);
    }
    let shade = in.value * edge_shade(in.edge, look.extra.y);
    return vec4<f32>(look.mud_color.rgb * shade, look.mud_color.a);
}
