// bevy_mudcrack: the mud layer through Bevy's PBR (an extension of StandardMaterial).
//
// The vertex stage places the mud's triangles from the point positions in a storage buffer
// (culling those of broken triangles) and the crack floor at the initial positions, for every
// pass: the main pass, the prepass (depth, normals, motion vectors, deferred) and the shadow
// maps. The main pass's fragment stage takes the StandardMaterial's inputs (base colour and
// texture, roughness, normal map, ...) and varies them the way mud varies before Bevy lights
// it. UVs are the initial local coordinates (x, -y) in the surface's units (scale them with
// `StandardMaterial::uv_transform`); the tangent is local +X.

#import bevy_pbr::{
    mesh_functions,
    view_transformations::position_world_to_clip,
    pbr_fragment::pbr_input_from_standard_material,
    pbr_functions::alpha_discard,
}
#import bevy_mudcrack::look::{
    MudUniform, Vertex, KIND_MUD, KIND_FLOOR, NONE, byte_of, culled, brightness, corner_bary,
}

#ifdef PREPASS_PIPELINE
#import bevy_pbr::prepass_io::VertexOutput
#else
#import bevy_pbr::{
    forward_io::{VertexOutput, FragmentOutput},
    pbr_functions::{apply_pbr_lighting, main_pass_post_lighting_processing},
}
#endif

@group(#{MATERIAL_BIND_GROUP}) @binding(100) var<uniform> look: MudUniform;
@group(#{MATERIAL_BIND_GROUP}) @binding(101) var<storage, read> positions: array<vec2<f32>>;
// One byte per spring, 1 while it lives (the simulation's flags as they are).
@group(#{MATERIAL_BIND_GROUP}) @binding(102) var<storage, read> alive: array<u32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(103) var<storage, read> initial_positions: array<vec2<f32>>;
// Nine words per triangle: its corners, the spring opposite each corner, the triangle across
// the edge opposite each corner (NONE on the boundary).
@group(#{MATERIAL_BIND_GROUP}) @binding(104) var<storage, read> triangles: array<u32>;

fn spring_alive(s: u32) -> bool {
    return byte_of(alive[s >> 2u], s) != 0u;
}

// A triangle is drawn while its three springs live.
fn triangle_alive(t: u32) -> bool {
    let at = 9u * t + 3u;
    return spring_alive(triangles[at]) && spring_alive(triangles[at + 1u]) && spring_alive(triangles[at + 2u]);
}

// What a mud-mesh vertex names: its point, its triangle (NONE on the floor), its corner and kind.
struct Corner {
    point: u32,
    triangle: u32,
    corner: u32,
    kind: u32,
}

fn corner_of(id: u32) -> Corner {
    var c: Corner;
    c.corner = id & 3u;
    if c.corner == 3u {
        c.kind = KIND_FLOOR;
        c.point = id >> 2u;
        c.triangle = NONE;
    } else {
        c.kind = KIND_MUD;
        c.triangle = id >> 2u;
        c.point = triangles[9u * c.triangle + c.corner];
    }
    return c;
}

// The main pass's vertex output: Bevy's forward one, and what the look needs.
struct PlateOutput {
    @builtin(position) position: vec4<f32>,
    @location(0) world_position: vec4<f32>,
    @location(1) world_normal: vec3<f32>,
#ifdef VERTEX_UVS_A
    @location(2) uv: vec2<f32>,
#endif
#ifdef VERTEX_TANGENTS
    @location(4) world_tangent: vec4<f32>,
#endif
#ifdef VERTEX_COLORS
    @location(5) color: vec4<f32>,
#endif
#ifdef VERTEX_OUTPUT_INSTANCE_INDEX
    @location(6) @interpolate(flat) instance_index: u32,
#endif
#ifdef VISIBILITY_RANGE_DITHER
    @location(7) @interpolate(flat) visibility_range_dither: i32,
#endif
    @location(10) bary: vec3<f32>,
    // 1 for each edge (opposite corner i) that borders an open crack.
    @location(11) open: vec3<f32>,
    @location(12) @interpolate(flat) kind: u32,
    @location(13) value: f32,
}

// Where a vertex is, in the surface's local space, and whether its triangle is drawn.
struct Placed {
    corner: Corner,
    // The point's initial position (the floor's place, the UVs, the look's noise).
    initial: vec2<f32>,
    local: vec3<f32>,
    alive: bool,
    open: vec3<f32>,
}

fn place(v: Vertex) -> Placed {
    var out: Placed;
    out.corner = corner_of(v.id);
    out.initial = initial_positions[out.corner.point];
    out.open = vec3<f32>(0.0);
    out.alive = true;
    if out.corner.kind == KIND_MUD {
        let t = out.corner.triangle;
        out.alive = triangle_alive(t);
        out.local = vec3<f32>(positions[out.corner.point], look.sizes.x);
        for (var i = 0u; i < 3u; i++) {
            let n = triangles[9u * t + 6u + i];
            if n != NONE && !triangle_alive(n) {
                out.open[i] = 1.0;
            }
        }
    } else {
        out.local = vec3<f32>(out.initial, 0.0);
    }
    return out;
}

// The deferred and prepass fragment stages are the StandardMaterial's: they see the look
// through the vertex colour (base colour times brightness; the floor's colour over the base's).
fn vertex_tint(kind: u32, value: f32) -> vec4<f32> {
    if kind == KIND_FLOOR {
        return vec4<f32>(look.floor_color.rgb / max(look.mud_color.rgb, vec3<f32>(1e-3)) * value, 1.0);
    }
    return vec4<f32>(vec3<f32>(value), 1.0);
}

#ifdef PREPASS_PIPELINE
@vertex
fn vertex(v: Vertex) -> VertexOutput {
    var out: VertexOutput;
    let placed = place(v);
    let world_from_local = mesh_functions::get_world_from_local(v.instance_index);
    out.world_position = mesh_functions::mesh_position_local_to_world(world_from_local, vec4<f32>(placed.local, 1.0));
    out.position = position_world_to_clip(out.world_position.xyz);
#ifdef UNCLIPPED_DEPTH_ORTHO_EMULATION
    out.unclipped_depth = out.position.z;
    out.position.z = min(out.position.z, 1.0);
#endif
    if !placed.alive {
        out.position = culled();
    }
#ifdef VERTEX_UVS_A
    out.uv = vec2<f32>(placed.initial.x, -placed.initial.y);
#endif
#ifdef NORMAL_PREPASS_OR_DEFERRED_PREPASS
    out.world_normal = mesh_functions::mesh_normal_local_to_world(vec3<f32>(0.0, 0.0, 1.0), v.instance_index);
#ifdef VERTEX_TANGENTS
    out.world_tangent = mesh_functions::mesh_tangent_local_to_world(world_from_local, vec4<f32>(1.0, 0.0, 0.0, 1.0), v.instance_index);
#endif
#endif
#ifdef VERTEX_COLORS
    out.color = vertex_tint(placed.corner.kind, brightness(look, placed.corner.kind, placed.initial, placed.corner.triangle));
#endif
#ifdef MOTION_VECTOR_PREPASS
    let previous = mesh_functions::get_previous_world_from_local(v.instance_index);
    out.previous_world_position = mesh_functions::mesh_position_local_to_world(previous, vec4<f32>(placed.local, 1.0));
#endif
#ifdef VERTEX_OUTPUT_INSTANCE_INDEX
    out.instance_index = v.instance_index;
#endif
#ifdef VISIBILITY_RANGE_DITHER
    out.visibility_range_dither = mesh_functions::get_visibility_range_dither_level(v.instance_index, world_from_local[3]);
#endif
    return out;
}
#else
@vertex
fn vertex(v: Vertex) -> PlateOutput {
    var out: PlateOutput;
    let placed = place(v);
    let world_from_local = mesh_functions::get_world_from_local(v.instance_index);
    out.world_position = mesh_functions::mesh_position_local_to_world(world_from_local, vec4<f32>(placed.local, 1.0));
    out.position = position_world_to_clip(out.world_position.xyz);
    if !placed.alive {
        out.position = culled();
    }
    out.world_normal = mesh_functions::mesh_normal_local_to_world(vec3<f32>(0.0, 0.0, 1.0), v.instance_index);
#ifdef VERTEX_UVS_A
    out.uv = vec2<f32>(placed.initial.x, -placed.initial.y);
#endif
#ifdef VERTEX_TANGENTS
    out.world_tangent = mesh_functions::mesh_tangent_local_to_world(world_from_local, vec4<f32>(1.0, 0.0, 0.0, 1.0), v.instance_index);
#endif
#ifdef VERTEX_COLORS
    out.color = vec4<f32>(1.0);
#endif
#ifdef VERTEX_OUTPUT_INSTANCE_INDEX
    out.instance_index = v.instance_index;
#endif
#ifdef VISIBILITY_RANGE_DITHER
    out.visibility_range_dither = mesh_functions::get_visibility_range_dither_level(v.instance_index, world_from_local[3]);
#endif
    out.bary = corner_bary(placed.corner.corner);
    out.open = placed.open;
    out.kind = placed.corner.kind;
    out.value = brightness(look, placed.corner.kind, placed.initial, placed.corner.triangle);
    return out;
}

@fragment
fn fragment(in: PlateOutput, @builtin(front_facing) is_front: bool) -> FragmentOutput {
    var bevy_in: VertexOutput;
    bevy_in.position = in.position;
    bevy_in.world_position = in.world_position;
    bevy_in.world_normal = in.world_normal;
#ifdef VERTEX_UVS_A
    bevy_in.uv = in.uv;
#endif
#ifdef VERTEX_TANGENTS
    bevy_in.world_tangent = in.world_tangent;
#endif
#ifdef VERTEX_COLORS
    bevy_in.color = in.color;
#endif
#ifdef VERTEX_OUTPUT_INSTANCE_INDEX
    bevy_in.instance_index = in.instance_index;
#endif
#ifdef VISIBILITY_RANGE_DITHER
    bevy_in.visibility_range_dither = in.visibility_range_dither;
#endif
    var pbr_input = pbr_input_from_standard_material(bevy_in, is_front);
    let base = pbr_input.material.base_color;
    if in.kind == KIND_FLOOR {
        // The crack floor: its own colour, fully rough, no normal map.
        pbr_input.material.base_color = vec4<f32>(look.floor_color.rgb * in.value, base.a);
        pbr_input.material.perceptual_roughness = 1.0;
        pbr_input.N = normalize(pbr_input.world_normal);
    } else {
        // Darken the rims of plates next to an open crack (the edge curls and shades itself).
        let rim_dist = 1.0 - smoothstep(vec3<f32>(0.0), vec3<f32>(0.45), in.bary);
        let rim = max(max(rim_dist.x * in.open.x, rim_dist.y * in.open.y), rim_dist.z * in.open.z);
        let shade = in.value * (1.0 - look.extra.y * rim);
        pbr_input.material.base_color = vec4<f32>(base.rgb * shade, base.a);
    }
    pbr_input.material.base_color = alpha_discard(pbr_input.material, pbr_input.material.base_color);

    var out: FragmentOutput;
    out.color = apply_pbr_lighting(pbr_input);
    out.color = main_pass_post_lighting_processing(pbr_input, out.color);
    return out;
}
#endif
