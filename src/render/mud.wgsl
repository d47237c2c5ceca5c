// bevy_mudcrack: the debugging layers of a surface (springs and points), unlit.
//
// Each vertex is one packed u32 (see look.wgsl); positions and the springs' flags and rest
// lengths come from storage buffers written each frame from the simulation's arrays, and the
// strain ratio ε/ε_T that colours a spring is computed here. The surface lies in the entity's local XY
// plane, +Z up. (The mud layer is drawn by `plates.wgsl`, through Bevy's PBR.)

#import bevy_pbr::{
    mesh_functions,
    view_transformations::position_world_to_clip,
}
#import bevy_mudcrack::look::{MudUniform, Vertex, byte_of, culled}

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> look: MudUniform;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var<storage, read> positions: array<vec2<f32>>;
// One byte per spring, 1 while it lives.
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var<storage, read> alive: array<u32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(3) var<storage, read> ends: array<vec2<u32>>;
@group(#{MATERIAL_BIND_GROUP}) @binding(4) var<storage, read> rest_lengths: array<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(5) var<storage, read> breaking_strains: array<f32>;

struct VertexOutput {
    @builtin(position) clip_position: vec4<f32>,
    @location(0) @interpolate(flat) kind: u32,
    // Strain ratio (springs) or fixed flag (points).
    @location(1) value: f32,
}

@vertex
fn vertex(v: Vertex) -> VertexOutput {
    var out: VertexOutput;
    let world_from_local = mesh_functions::get_world_from_local(v.instance_index);
    var local = vec3<f32>(0.0);
    var value = 0.0;
    var alive_here = true;
#ifdef POINTS_LAYER
    let kind = 2u;
    let corner = v.id & 7u;
    let p = positions[v.id >> 4u];
    var off = vec2<f32>(-1.0, -1.0);
    if corner == 1u { off = vec2<f32>(1.0, -1.0); }
    else if corner == 2u || corner == 4u { off = vec2<f32>(1.0, 1.0); }
    else if corner == 5u { off = vec2<f32>(-1.0, 1.0); }
    local = vec3<f32>(p + off * look.sizes.z, look.sizes.x * 1.5 + look.extra.x * 0.04);
    value = f32((v.id >> 3u) & 1u);
#else
    let kind = 1u;
    let s = v.id >> 3u;
    let corner = v.id & 7u;
    alive_here = byte_of(alive[s >> 2u], s) != 0u;
    let e = ends[s];
    let p = positions[e.x];
    let q = positions[e.y];
    let d = q - p;
    let len = max(length(d), 1e-6);
    // The strain ratio ε/ε_T, as the simulation breaks springs by it.
    let rest = rest_lengths[s];
    value = max((len - rest) / rest / breaking_strains[s], 0.0);
    let n = vec2<f32>(-d.y, d.x) / len * look.sizes.y;
    // corners: (end, side) = (0,-) (1,-) (1,+) (0,-) (1,+) (0,+)
    var end = 0.0;
    var side = -1.0;
    if corner == 1u || corner == 2u || corner == 4u { end = 1.0; }
    if corner == 2u || corner == 4u || corner == 5u { side = 1.0; }
    local = vec3<f32>(mix(p, q, end) + n * side, look.sizes.x * 1.5 + look.extra.x * 0.02);
#endif

    let world_position = mesh_functions::mesh_position_local_to_world(world_from_local, vec4<f32>(local, 1.0));
    out.clip_position = position_world_to_clip(world_position.xyz);
    if !alive_here {
        out.clip_position = culled();
    }
    out.kind = kind;
    out.value = value;
    return out;
}

// Blue (slack) -> green -> yellow -> red (about to break).
fn strain_color(r: f32) -> vec3<f32> {
    let t = clamp(r, 0.0, 1.0);
    if t < 0.5 {
        return mix(vec3<f32>(0.05, 0.2, 1.0), vec3<f32>(0.1, 0.9, 0.2), t * 2.0);
    }
    return mix(vec3<f32>(1.0, 0.9, 0.1), vec3<f32>(1.0, 0.05, 0.02), (t - 0.5) * 2.0);
}

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    if in.kind == 1u {
        return vec4<f32>(strain_color(in.value), 1.0);
    }
    return select(vec4<f32>(0.95, 0.95, 0.95, 1.0), vec4<f32>(0.1, 0.1, 0.1, 1.0), in.value > 0.5);
}
