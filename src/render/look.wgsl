// bevy_mudcrack: what the layers' shaders share: the look uniform, the vertex attribute of the
// layer meshes, the noise that varies the mud's brightness and the layers' colors.
#define_import_path bevy_mudcrack::look

struct MudUniform {
    mud_color: vec4<f32>,
    floor_color: vec4<f32>,
    // x: mud thickness, y: spring line half width, z: point half size, w: color variation
    sizes: vec4<f32>,
    // x: lattice spacing, y: crack-rim darkening, z: roughness, w: rim curl height
    extra: vec4<f32>,
}

// Each vertex of a layer's mesh is one packed u32 (see src/render/mesh.rs, `MudVertex`):
//   mud:     triangle << 4 | slot (0 to 8: vertex slot % 3 of the triangle's piece slot / 3),
//            or point << 4 | 15 for the crack floor
//   springs: spring << 3 | corner (0 to 5)
//   points:  point << 4 | fixed << 3 | corner (0 to 5)
// Everything else comes from the storage buffers.
// (Each layer's id is at a location of its own, see `layer_vertex_layout`.)
struct Vertex {
    @builtin(instance_index) instance_index: u32,
#ifdef POINTS_LAYER
    @location(2) id: u32,
#else
#ifdef SPRINGS_LAYER
    @location(1) id: u32,
#else
    @location(0) id: u32,
#endif
#endif
}

const KIND_MUD: u32 = 0u;
const KIND_FLOOR: u32 = 3u;

// A point's mark (one byte per point, see rims.wgsl): one of its springs broke.
const MARK_RIM: u32 = 1u;
const NONE: u32 = 0xffffffffu;

// Byte `i` of a storage array of u32 words holding one byte per element (the spring flags).
fn byte_of(word: u32, i: u32) -> u32 {
    return (word >> ((i & 3u) * 8u)) & 0xffu;
}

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

// Brightness of a mud or floor vertex at initial position `p`: large blotches of damper and
// drier mud, a finer grain, and (mud only) a little per triangle, the same at its three corners.
fn brightness(look: MudUniform, kind: u32, p: vec2<f32>, triangle: u32) -> f32 {
    let spacing = look.extra.x;
    let big = fbm(p / (spacing * 14.0));
    let fine = value_noise(p / (spacing * 2.5));
    if kind == KIND_FLOOR {
        return 0.75 + 0.5 * big * look.sizes.w + 0.2 * (fine - 0.5);
    }
    let tri = hash11(triangle);
    return 1.0 + look.sizes.w * (0.9 * (big - 0.5) + 0.3 * (fine - 0.5) + 0.08 * (tri - 0.5));
}

// How much a piece's color is kept near a crack (1 inside, down to 1 - darkening at its cut
// edge): `edge` is 1 at the piece's edge points and 0 at the lattice's points, interpolated.
// A broken spring that has not opened shows as a dark hairline this way.
fn edge_shade(edge: f32, darkening: f32) -> f32 {
    return 1.0 - darkening * smoothstep(0.4, 1.0, edge);
}

// A spring's color by its strain ratio: blue (slack) -> green -> yellow -> red (about to break).
fn strain_color(r: f32) -> vec3<f32> {
    let t = clamp(r, 0.0, 1.0);
    if t < 0.5 {
        return mix(vec3<f32>(0.05, 0.2, 1.0), vec3<f32>(0.1, 0.9, 0.2), t * 2.0);
    }
    return mix(vec3<f32>(1.0, 0.9, 0.1), vec3<f32>(1.0, 0.05, 0.02), (t - 0.5) * 2.0);
}

// A point's color: white free, black fixed (`fixed` 1).
fn point_color(fixed: f32) -> vec4<f32> {
    return select(vec4<f32>(0.95, 0.95, 0.95, 1.0), vec4<f32>(0.1, 0.1, 0.1, 1.0), fixed > 0.5);
}
