// bevy_mudcrack: the storage buffers every layer material binds (the same numbers in the 3D,
// PBR and 2D materials), and how a packed vertex id (see look.wgsl) becomes a place in the
// surface's local space.
#define_import_path bevy_mudcrack::lattice

#import bevy_mudcrack::look::{MudUniform, KIND_MUD, KIND_FLOOR, NONE, byte_of}

@group(#{MATERIAL_BIND_GROUP}) @binding(100) var<uniform> look: MudUniform;
@group(#{MATERIAL_BIND_GROUP}) @binding(101) var<storage, read> positions: array<vec2<f32>>;
// One byte per spring, 1 while it lives (the simulation's flags as they are).
@group(#{MATERIAL_BIND_GROUP}) @binding(102) var<storage, read> alive: array<u32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(103) var<storage, read> initial_positions: array<vec2<f32>>;
// Nine words per triangle: its corners, the spring opposite each corner, the triangle across
// the edge opposite each corner (NONE on the boundary).
@group(#{MATERIAL_BIND_GROUP}) @binding(104) var<storage, read> triangles: array<u32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(105) var<storage, read> ends: array<vec2<u32>>;
@group(#{MATERIAL_BIND_GROUP}) @binding(106) var<storage, read> rest_lengths: array<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(107) var<storage, read> breaking_strains: array<f32>;
// Points + 1 offsets, then the springs at each point (see `mesh::point_springs`).
@group(#{MATERIAL_BIND_GROUP}) @binding(108) var<storage, read> point_springs: array<u32>;

fn spring_alive(s: u32) -> bool {
    return byte_of(alive[s >> 2u], s) != 0u;
}

// A triangle is drawn while its three springs live.
fn triangle_alive(t: u32) -> bool {
    let at = 9u * t + 3u;
    return spring_alive(triangles[at]) && spring_alive(triangles[at + 1u]) && spring_alive(triangles[at + 2u]);
}

// 1 if a spring at point `p` broke (the point is on a plate's rim), else 0.
fn on_rim(p: u32) -> f32 {
    let end = point_springs[p + 1u];
    for (var i = point_springs[p]; i < end; i++) {
        if !spring_alive(point_springs[i]) {
            return 1.0;
        }
    }
    return 0.0;
}

// A mud point's place: its current position, one thickness above the floor, raised by the
// curl on a rim.
fn mud_point(p: u32) -> vec3<f32> {
    return vec3<f32>(positions[p], look.sizes.x + look.extra.w * on_rim(p));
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

// Where a mud-mesh vertex is, in the surface's local space, and whether its triangle is drawn.
struct Placed {
    corner: Corner,
    // The point's initial position (the floor's place, the UVs, the look's noise).
    initial: vec2<f32>,
    local: vec3<f32>,
    alive: bool,
    // 1 for each edge (opposite corner i) whose neighbour broke: a plate rim.
    open: vec3<f32>,
    // The triangle's normal in local space (+Z for the floor and flat plates).
    normal: vec3<f32>,
}

// A mud triangle's corner one thickness above the floor at the point's current position, or a
// floor vertex at its initial position.
fn place_mud(id: u32) -> Placed {
    var out: Placed;
    out.corner = corner_of(id);
    out.initial = initial_positions[out.corner.point];
    out.open = vec3<f32>(0.0);
    out.alive = true;
    out.normal = vec3<f32>(0.0, 0.0, 1.0);
    if out.corner.kind == KIND_MUD {
        let t = out.corner.triangle;
        out.alive = triangle_alive(t);
        out.local = vec3<f32>(positions[out.corner.point], look.sizes.x);
        if !out.alive {
            // Collapsed by the caller: nothing else is needed.
            return out;
        }
        if look.extra.w != 0.0 {
            // Curled rims tilt the triangle: its three corners (this vertex's among them) and
            // its normal from them, facing up.
            let a = mud_point(triangles[9u * t]);
            let b = mud_point(triangles[9u * t + 1u]);
            let c = mud_point(triangles[9u * t + 2u]);
            let k = out.corner.corner;
            out.local = select(select(c, b, k == 1u), a, k == 0u);
            let n = cross(b - a, c - a);
            out.normal = normalize(select(n, -n, n.z < 0.0));
        }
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

// A spring-quad or point-quad vertex: its place, whether it is drawn, and its value (the
// spring's strain ratio ε/ε_T, or 1 for a fixed point).
struct Marker {
    local: vec3<f32>,
    alive: bool,
    value: f32,
}

// Corner `corner` (0 to 5) of a quad as (along, across) in {0, 1} x {-1, 1}:
// (0,-) (1,-) (1,+) (0,-) (1,+) (0,+).
fn quad_corner(corner: u32) -> vec2<f32> {
    var c = vec2<f32>(0.0, -1.0);
    if corner == 1u || corner == 2u || corner == 4u { c.x = 1.0; }
    if corner == 2u || corner == 4u || corner == 5u { c.y = 1.0; }
    return c;
}

fn place_spring(id: u32) -> Marker {
    var out: Marker;
    let s = id >> 3u;
    out.alive = spring_alive(s);
    let e = ends[s];
    let p = positions[e.x];
    let q = positions[e.y];
    let d = q - p;
    let len = max(length(d), 1e-6);
    // The strain ratio, as the simulation breaks springs by it.
    let rest = rest_lengths[s];
    out.value = max((len - rest) / rest / breaking_strains[s], 0.0);
    let n = vec2<f32>(-d.y, d.x) / len * look.sizes.y;
    let c = quad_corner(id & 7u);
    out.local = vec3<f32>(mix(p, q, c.x) + n * c.y, look.sizes.x * 1.5 + look.extra.x * 0.02);
    return out;
}

fn place_point(id: u32) -> Marker {
    var out: Marker;
    let c = quad_corner(id & 7u);
    let off = vec2<f32>(2.0 * c.x - 1.0, c.y);
    out.local = vec3<f32>(positions[id >> 4u] + off * look.sizes.z, look.sizes.x * 1.5 + look.extra.x * 0.04);
    out.alive = true;
    out.value = f32((id >> 3u) & 1u);
    return out;
}

// The vertex of the springs or the points layer (`POINTS_LAYER` tells which) and the layer's
// kind (1 springs, 2 points), for the unlit shaders that draw both.
#ifdef POINTS_LAYER
const MARKER_KIND: u32 = 2u;
fn place_marker(id: u32) -> Marker {
    return place_point(id);
}
#else
const MARKER_KIND: u32 = 1u;
fn place_marker(id: u32) -> Marker {
    return place_spring(id);
}
#endif
