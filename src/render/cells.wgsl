// bevy_mudcrack: the mud layer through Bevy's PBR (an extension of StandardMaterial).
//
// The vertex stage places the mud's triangles from the point positions in a storage buffer
// (a triangle with broken springs as the pieces its corners keep, their cut edges at the
// cracks' crossings, sinking as the cracks open) and the crack floor at the initial positions,
// for every pass: the main pass, the prepass (depth, normals, motion vectors, deferred) and the
// shadow maps. The main pass's fragment stage takes the StandardMaterial's inputs (base color and
// texture, roughness, normal map, ...) and varies them the way mud varies before Bevy lights
// it. UVs are the initial local coordinates (x, -y) in the surface's units (scale them with
// `StandardMaterial::uv_transform`); the tangent is local +X.

#import bevy_pbr::{
    mesh_functions,
    view_transformations::position_world_to_clip,
    pbr_fragment::pbr_input_from_standard_material,
    pbr_functions::alpha_discard,
}
#import bevy_mudcrack::look::{Vertex, KIND_FLOOR, culled, brightness, edge_shade}
#import bevy_mudcrack::lattice::{look, place_mud}

#ifdef PREPASS_PIPELINE
#import bevy_pbr::prepass_io::VertexOutput
#else
#import bevy_pbr::{
    forward_io::{VertexOutput, FragmentOutput},
    pbr_functions::{apply_pbr_lighting, main_pass_post_lighting_processing},
}
#endif

// The main pass's vertex output: Bevy's forward one, and what the look needs.
struct CellOutput {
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
    // 1 at a piece's cut edge, 0 at the lattice's points.
    @location(10) edge: f32,
    @location(12) @interpolate(flat) kind: u32,
    @location(13) value: f32,
}

// The deferred and prepass fragment stages are the StandardMaterial's: they see the look
// through the vertex color (base color times brightness; the floor's color over the base's).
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
    let placed = place_mud(v.id);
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
    out.world_normal = mesh_functions::mesh_normal_local_to_world(placed.normal, v.instance_index);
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
fn vertex(v: Vertex) -> CellOutput {
    var out: CellOutput;
    let placed = place_mud(v.id);
    let world_from_local = mesh_functions::get_world_from_local(v.instance_index);
    out.world_position = mesh_functions::mesh_position_local_to_world(world_from_local, vec4<f32>(placed.local, 1.0));
    out.position = position_world_to_clip(out.world_position.xyz);
    if !placed.alive {
        out.position = culled();
    }
    out.world_normal = mesh_functions::mesh_normal_local_to_world(placed.normal, v.instance_index);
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
    out.edge = placed.edge;
    out.kind = placed.corner.kind;
    out.value = brightness(look, placed.corner.kind, placed.initial, placed.corner.triangle);
    return out;
}

@fragment
fn fragment(in: CellOutput, @builtin(front_facing) is_front: bool) -> FragmentOutput {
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
        // The crack floor: its own color, fully rough, no normal map.
        pbr_input.material.base_color = vec4<f32>(look.floor_color.rgb * in.value, base.a);
        pbr_input.material.perceptual_roughness = 1.0;
        pbr_input.N = normalize(pbr_input.world_normal);
    } else {
        // Darken the pieces towards their cut edges (a crack's rim, or a hairline where a
        // spring broke and did not open); a sloping edge is shaded by its own normal too.
        let shade = in.value * edge_shade(in.edge, look.extra.y);
        pbr_input.material.base_color = vec4<f32>(base.rgb * shade, base.a);
    }
    pbr_input.material.base_color = alpha_discard(pbr_input.material, pbr_input.material.base_color);

    var out: FragmentOutput;
    out.color = apply_pbr_lighting(pbr_input);
    out.color = main_pass_post_lighting_processing(pbr_input, out.color);
    return out;
}
#endif
