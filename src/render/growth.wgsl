// bevy_mudcrack: a baked crack patch through Bevy's PBR, its cracks revealed over time.
//
// The StandardMaterial part carries the bake's albedo (cells and crack floor) and normal map.
// The extension adds the opening map (per texel: break time, widening share) and the time of
// the growth: a texel shows its baked crack once time >= break + share * widening; before
// that it is drawn as cell (the cell color, the surface's own normal, no occlusion).

#import bevy_pbr::{
    pbr_fragment::pbr_input_from_standard_material,
    pbr_functions::alpha_discard,
}

#ifdef PREPASS_PIPELINE
#import bevy_pbr::{
    prepass_io::{VertexOutput, FragmentOutput},
    pbr_deferred_functions::deferred_output,
}
#else
#import bevy_pbr::{
    forward_io::{VertexOutput, FragmentOutput},
    pbr_functions::{apply_pbr_lighting, main_pass_post_lighting_processing},
}
#endif

struct CrackGrowth {
    mud_color: vec4<f32>,
    time: f32,
    widening: f32,
}

@group(#{MATERIAL_BIND_GROUP}) @binding(100) var<uniform> growth: CrackGrowth;
@group(#{MATERIAL_BIND_GROUP}) @binding(101) var opening: texture_2d<f32>;

// 1 where the texel under `uv` has opened by now, 0 before.
fn opened(uv: vec2<f32>) -> f32 {
    let size = vec2<i32>(textureDimensions(opening));
    let texel = clamp(vec2<i32>(floor(uv * vec2<f32>(size))), vec2<i32>(0), size - vec2<i32>(1));
    let at = textureLoad(opening, texel, 0).rg;
    return select(0.0, 1.0, growth.time >= at.x + at.y * growth.widening);
}

@fragment
fn fragment(
    in: VertexOutput,
    @builtin(front_facing) is_front: bool,
) -> FragmentOutput {
    var pbr_input = pbr_input_from_standard_material(in, is_front);
#ifdef VERTEX_UVS_A
    let open = opened(in.uv);
#else
    let open = 1.0;
#endif
    let base = pbr_input.material.base_color;
    pbr_input.material.base_color = vec4<f32>(mix(growth.mud_color.rgb, base.rgb, open), base.a);
    pbr_input.N = normalize(mix(pbr_input.world_normal, pbr_input.N, open));
    pbr_input.diffuse_occlusion = mix(vec3<f32>(1.0), pbr_input.diffuse_occlusion, open);
    pbr_input.specular_occlusion = mix(1.0, pbr_input.specular_occlusion, open);
    pbr_input.material.base_color = alpha_discard(pbr_input.material, pbr_input.material.base_color);

#ifdef PREPASS_PIPELINE
    let out = deferred_output(in, pbr_input);
#else
    var out: FragmentOutput;
    out.color = apply_pbr_lighting(pbr_input);
    out.color = main_pass_post_lighting_processing(pbr_input, out.color);
#endif
    return out;
}
