// bevy_mudcrack: one shader for every layer of a surface (mud, crack floor, springs, points).
//
// The meshes carry only indices; positions, spring strain ratios and triangle flags come from
// storage buffers written each frame from the simulation's arrays. The surface lies in the
// entity's local XY plane, +Z up.
//
// Vertex attribute `a` = (point, element, corner, kind) and `b` = kind-specific indices:
//   kind 0, mud triangle:  element = triangle, b.xyz = triangles across the edge opposite each corner
//   kind 1, spring quad:   element = spring, a.x / b.x = its two end points
//   kind 2, point quad:    element = point
//   kind 3, crack floor:   static, at the initial positions, always drawn, below the mud

#import bevy_pbr::{
    mesh_functions,
    mesh_view_bindings::{lights, view},
    view_transformations::position_world_to_clip,
}

struct MudUniform {
    mud_color: vec4<f32>,
    floor_color: vec4<f32>,
    // x: mud thickness, y: spring line half width, z: point half size, w: colour variation
    sizes: vec4<f32>,
    // x: lattice spacing, y: crack-rim darkening, z: roughness, w: unused
    extra: vec4<f32>,
}

@group(#{MATERIAL_BIND_GROUP}) @binding(0) var<uniform> look: MudUniform;
@group(#{MATERIAL_BIND_GROUP}) @binding(1) var<storage, read> positions: array<vec2<f32>>;
@group(#{MATERIAL_BIND_GROUP}) @binding(2) var<storage, read> springs: array<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(3) var<storage, read> triangles: array<u32>;

struct Vertex {
    @builtin(instance_index) instance_index: u32,
    @location(0) position: vec3<f32>,
    @location(1) a: vec4<u32>,
    @location(2) b: vec4<u32>,
}

struct VertexOutput {
    @builtin(position) clip_position: vec4<f32>,
    @location(0) world_position: vec4<f32>,
    @location(1) world_normal: vec3<f32>,
    @location(2) bary: vec3<f32>,
    // 1 for each edge (opposite corner i) that borders an open crack.
    @location(3) open: vec3<f32>,
    @location(4) @interpolate(flat) info: vec4<u32>,
    // Strain ratio (springs), fixed flag (points) or brightness (mud, floor).
    @location(5) value: f32,
}

const NONE: u32 = 0xffffffffu;
const FRAC_1_PI: f32 = 0.31830988618;

// A position outside the clip volume: primitives made only of such vertices are culled.
fn culled() -> vec4<f32> {
    return vec4<f32>(0.0, 0.0, -2.0, 1.0);
}

fn hash21(p: vec2<f32>) -> f32 {
    var q = fract(p * vec2<f32>(123.34, 456.21));
    q += dot(q, q + 45.32);
    return fract(q.x * q.y);
}

fn hash11(n: u32) -> f32 {
    var x = n * 747796405u + 2891336453u;
    x = ((x >> ((x >> 28u) + 4u)) ^ x) * 277803737u;
    x = (x >> 22u) ^ x;
    return f32(x) / 4294967295.0;
}

fn value_noise(p: vec2<f32>) -> f32 {
    let i = floor(p);
    let f = fract(p);
    let u = f * f * (3.0 - 2.0 * f);
    let a = hash21(i);
    let b = hash21(i + vec2<f32>(1.0, 0.0));
    let c = hash21(i + vec2<f32>(0.0, 1.0));
    let d = hash21(i + vec2<f32>(1.0, 1.0));
    return mix(mix(a, b, u.x), mix(c, d, u.x), u.y);
}

fn fbm(p: vec2<f32>) -> f32 {
    return 0.55 * value_noise(p) + 0.3 * value_noise(p * 2.7 + 17.0) + 0.15 * value_noise(p * 7.3 - 5.0);
}

@vertex
fn vertex(v: Vertex) -> VertexOutput {
    var out: VertexOutput;
    let world_from_local = mesh_functions::get_world_from_local(v.instance_index);
    let kind = v.a.w;
    let element = v.a.y;
    let corner = v.a.z;
    var local = vec3<f32>(0.0);
    var bary = vec3<f32>(0.0);
    var value = 0.0;
    var alive = true;

    if kind == 0u || kind == 3u {
        if corner == 0u { bary = vec3<f32>(1.0, 0.0, 0.0); }
        else if corner == 1u { bary = vec3<f32>(0.0, 1.0, 0.0); }
        else { bary = vec3<f32>(0.0, 0.0, 1.0); }
    }
    if kind == 0u || kind == 3u {
        // Brightness: large blotches of damper and drier mud over the initial position, and a
        // little per triangle (the same at the three corners).
        let spacing = look.extra.x;
        let big = fbm(v.position.xy / (spacing * 14.0));
        let fine = value_noise(v.position.xy / (spacing * 2.5));
        if kind == 3u {
            value = 0.75 + 0.5 * big * look.sizes.w + 0.2 * (fine - 0.5);
        } else {
            let tri = hash11(element);
            value = 1.0 + look.sizes.w * (0.9 * (big - 0.5) + 0.3 * (fine - 0.5) + 0.3 * (tri - 0.5));
        }
    }
    var open = vec3<f32>(0.0);
    if kind == 0u {
        alive = triangles[element] != 0u;
        local = vec3<f32>(positions[v.a.x], look.sizes.x);
        for (var i = 0u; i < 3u; i++) {
            let n = v.b[i];
            if n != NONE && triangles[n] == 0u {
                open[i] = 1.0;
            }
        }
    } else if kind == 3u {
        local = vec3<f32>(v.position.xy, 0.0);
    } else if kind == 1u {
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

    out.world_position = mesh_functions::mesh_position_local_to_world(world_from_local, vec4<f32>(local, 1.0));
    out.clip_position = position_world_to_clip(out.world_position.xyz);
    if !alive {
        out.clip_position = culled();
    }
    out.world_normal = mesh_functions::mesh_normal_local_to_world(vec3<f32>(0.0, 0.0, 1.0), v.instance_index);
    out.bary = bary;
    out.open = open;
    out.info = v.a;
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

// Diffuse light from the scene's ambient and directional lights, in the units Bevy's PBR uses
// (so the mud sits in the scene like a rough StandardMaterial), plus a little sheen. Cheap on
// purpose: software renderers spend most of a frame in per-pixel lighting.
fn lit(in: VertexOutput, base: vec4<f32>, roughness: f32) -> vec4<f32> {
    let n = normalize(in.world_normal);
    let v = normalize(view.world_position.xyz - in.world_position.xyz);
    var light = lights.ambient_color.rgb;
    var sheen = vec3<f32>(0.0);
    for (var i = 0u; i < lights.n_directional_lights; i++) {
        let l = lights.directional_lights[i].direction_to_light;
        let c = lights.directional_lights[i].color.rgb * FRAC_1_PI;
        let n_dot_l = max(dot(n, l), 0.0);
        light += c * n_dot_l;
        let h = normalize(l + v);
        sheen += c * ((1.0 - roughness) * pow(max(dot(n, h), 0.0), 16.0) * n_dot_l);
    }
    let color = base.rgb * light + sheen * 0.25;
    return vec4<f32>(color * view.exposure, 1.0);
}

@fragment
fn fragment(in: VertexOutput) -> @location(0) vec4<f32> {
    let kind = in.info.w;
    if kind == 1u {
        return vec4<f32>(strain_color(in.value), 1.0);
    }
    if kind == 2u {
        return select(vec4<f32>(0.95, 0.95, 0.95, 1.0), vec4<f32>(0.1, 0.1, 0.1, 1.0), in.value > 0.5);
    }
    if kind == 3u {
        return lit(in, vec4<f32>(look.floor_color.rgb * in.value, 1.0), 1.0);
    }
    // Darken the rims of plates next to an open crack (the edge curls and shades itself).
    let rim_dist = 1.0 - smoothstep(vec3<f32>(0.0), vec3<f32>(0.45), in.bary);
    let rim = max(max(rim_dist.x * in.open.x, rim_dist.y * in.open.y), rim_dist.z * in.open.z);
    let shade = in.value * (1.0 - look.extra.y * rim);
    return lit(in, vec4<f32>(look.mud_color.rgb * shade, 1.0), look.extra.z);
}
