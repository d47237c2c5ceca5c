// bevy_mudcrack: the debugging layers of a surface (springs and points), unlit.
//
// The meshes carry only indices; positions and spring strain ratios come from storage buffers
// written each frame from the simulation's arrays. The surface lies in the entity's local XY
// plane, +Z up. (The mud layer is drawn by `plates.wgsl`, through Bevy's PBR.)

#import bevy_pbr::{
    mesh_functions,
    view_transformations::position_world_to_clip,
}
#import bevy_mudcrack::look::{MudUniform, Vertex, culled}

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> look: MudUniform;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var<storage, read> positions: array<vec2<f32>>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var<storage, read> springs: array<f32>;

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
    let kind = v.a.w;
    let element = v.a.y;
    let corner = v.a.z;
    var local = vec3<f32>(0.0);
    var value = 0.0;
    var alive = true;
    if kind == 1u {
        let ratio = springs[element];
        alive = ratio >= 0.0;
        value = ratio;
        let p = positions[v.a.x];
        let q = positions[v.b.x];
        let d = q - p;
        let len = max(length(d), 1e-6);
        let n = vec2<f32>(-d.y, d.x) / len * look.sizes.y;
        // corners: (end, side) = (0,-) (1,-) (1,+) (0,-) (1,+) (0,+)
        var end = 0.0;
        var side = -1.0;
        if corner == 1u || corner == 2u || corner == 4u { end = 1.0; }
        if corner == 2u || corner == 4u || corner == 5u { side = 1.0; }
        local = vec3<f32>(mix(p, q, end) + n * side, look.sizes.x * 1.5 + look.extra.x * 0.02);
    } else {
        let p = positions[v.a.x];
        var off = vec2<f32>(-1.0, -1.0);
        if corner == 1u { off = vec2<f32>(1.0, -1.0); }
        else if corner == 2u || corner == 4u { off = vec2<f32>(1.0, 1.0); }
        else if corner == 5u { off = vec2<f32>(-1.0, 1.0); }
        local = vec3<f32>(p + off * look.sizes.z, look.sizes.x * 1.5 + look.extra.x * 0.04);
        value = select(0.0, 1.0, v.b.x != 0u);
    }

    let world_position = mesh_functions::mesh_position_local_to_world(world_from_local, vec4<f32>(local, 1.0));
    out.clip_position = position_world_to_clip(world_position.xyz);
    if !alive {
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
