// bevy_mudcrack: the storage buffers every layer material binds (the same numbers in the 3D,
// PBR and 2D materials), and how a packed vertex id (see look.wgsl) becomes a place in the
// surface's local space.
#define_import_path bevy_mudcrack::lattice

#import bevy_mudcrack::look::{MudUniform, KIND_MUD, KIND_FLOOR, KIND_WALL, NONE, MARK_RIM, MARK_CRACK, byte_of}

@group(#{MATERIAL_BIND_GROUP}) @binding(100) var<uniform> look: MudUniform;
@group(#{MATERIAL_BIND_GROUP}) @binding(101) var<storage, read> positions: array<vec2<f32>>;
// One byte per spring, 1 while it lives (the simulation's flags as they are).
@group(#{MATERIAL_BIND_GROUP}) @binding(102) var<storage, read> alive: array<u32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(103) var<storage, read> initial_positions: array<vec2<f32>>;
// Six words per triangle: its corners, then the spring opposite each corner.
@group(#{MATERIAL_BIND_GROUP}) @binding(104) var<storage, read> triangles: array<u32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(105) var<storage, read> ends: array<vec2<u32>>;
@group(#{MATERIAL_BIND_GROUP}) @binding(106) var<storage, read> rest_lengths: array<f32>;
@group(#{MATERIAL_BIND_GROUP}) @binding(107) var<storage, read> breaking_strains: array<f32>;
// One byte per point: MARK_RIM and MARK_CRACK, written by rims.wgsl when the flags change.
@group(#{MATERIAL_BIND_GROUP}) @binding(108) var<storage, read> marks: array<u32>;

fn spring_alive(s: u32) -> bool {
    return byte_of(alive[s >> 2u], s) != 0u;
}

// A triangle is drawn while its three springs live.
fn triangle_alive(t: u32) -> bool {
    let at = 6u * t + 3u;
    return spring_alive(triangles[at]) && spring_alive(triangles[at + 1u]) && spring_alive(triangles[at + 2u]);
}

// Point `p`'s byte of marks (MARK_RIM, MARK_CRACK).
fn marks_of(p: u32) -> u32 {
    return byte_of(marks[p >> 2u], p);
}

// A mud point's place given its marks: its current position, one thickness above the floor,
// raised by the curl on a rim.
fn mud_point(p: u32, mark: u32) -> vec3<f32> {
    let rim = select(0.0, 1.0, (mark & MARK_RIM) != 0u);
    return vec3<f32>(positions[p], look.sizes.x + look.extra.w * rim);
}

// What a mud-mesh vertex names: its point (the floor's and the cells'), its triangle (NONE on
// the floor), its corner (0 to 2 of a triangle, 0 to 5 of a wall) and kind.
struct Corner {
    point: u32,
    triangle: u32,
    corner: u32,
    kind: u32,
}

fn corner_of(id: u32) -> Corner {
    var c: Corner;
    let code = id & 15u;
    if code == 3u {
        c.kind = KIND_FLOOR;
        c.corner = 0u;
        c.point = id >> 4u;
        c.triangle = NONE;
    } else if code >= 4u {
        c.kind = KIND_WALL;
        c.corner = code - 4u;
        c.triangle = id >> 4u;
        // Set by `place_mud` once it knows the wall's edge.
        c.point = NONE;
    } else {
        c.kind = KIND_MUD;
        c.corner = code;
        c.triangle = id >> 4u;
        c.point = triangles[6u * c.triangle + c.corner];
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
    // 1 for each edge (opposite corner i) that borders a crack (see `open_edges`): a cell rim.
    open: vec3<f32>,
    // The triangle's normal in local space (+Z for the floor and flat cells).
    normal: vec3<f32>,
}

// The open edges of a triangle whose corners have marks `m` (1 opposite corner i where the
// edge borders a crack: both its ends are corners of a broken triangle).
fn open_edges(m: vec3<u32>) -> vec3<f32> {
    let crack = (m & vec3<u32>(MARK_CRACK)) != vec3<u32>(0u);
    return select(vec3<f32>(0.0), vec3<f32>(1.0), crack.yzx & crack.zxy);
}

// Corner `k` (0 to 5: two triangles) of the quad under the cell edge from `a` to `b`, whose
// ends are on top and drop to the floor: (a top, b top, b floor), (a top, b floor, a floor).
fn wall_corner(a: vec3<f32>, b: vec3<f32>, k: u32) -> vec3<f32> {
    let at_b = k == 1u || k == 2u || k == 4u;
    let down = k == 2u || k == 4u || k == 5u;
    let p = select(a, b, at_b);
    return select(p, vec3<f32>(p.xy, 0.0), down);
}

// A mud triangle's corner one thickness above the floor at the point's current position (raised
// by the curl on a rim), a corner of the side wall under the triangle's first open edge, or a
// floor vertex at its initial position.
fn place_mud(id: u32) -> Placed {
    var out: Placed;
    out.corner = corner_of(id);
    out.open = vec3<f32>(0.0);
    out.alive = true;
    out.normal = vec3<f32>(0.0, 0.0, 1.0);
    out.local = vec3<f32>(0.0);
    if out.corner.kind == KIND_FLOOR {
        out.initial = initial_positions[out.corner.point];
        out.local = vec3<f32>(out.initial, 0.0);
        return out;
    }
    let t = out.corner.triangle;
    let ids = vec3<u32>(triangles[6u * t], triangles[6u * t + 1u], triangles[6u * t + 2u]);
    let m = vec3<u32>(marks_of(ids.x), marks_of(ids.y), marks_of(ids.z));
    out.open = open_edges(m);
    // Most triangles have no open edge: their walls are collapsed after these reads.
    out.alive = triangle_alive(t) && (out.corner.kind != KIND_WALL || any(out.open != vec3<f32>(0.0)));
    if !out.alive {
        // Collapsed by the caller: nothing else is needed.
        out.initial = vec2<f32>(0.0);
        return out;
    }
    let a = mud_point(ids.x, m.x);
    let b = mud_point(ids.y, m.y);
    let c = mud_point(ids.z, m.z);
    if out.corner.kind == KIND_WALL {
        // The first open edge (opposite corner i), from its corner p to q, facing away from i.
        let i = select(select(2u, 1u, out.open.y != 0.0), 0u, out.open.x != 0.0);
        let corners = array<vec3<f32>, 3>(a, b, c);
        let k = out.corner.corner;
        let at_q = k == 1u || k == 2u || k == 4u;
        let p = corners[(i + 1u) % 3u];
        let q = corners[(i + 2u) % 3u];
        let edge = q.xy - p.xy;
        var n = vec3<f32>(edge.y, -edge.x, 0.0) / max(length(edge), 1e-12);
        if dot(n.xy, corners[i].xy - p.xy) > 0.0 {
            n = -n;
        }
        out.local = wall_corner(p, q, k);
        out.normal = n;
        out.corner.point = ids[select(i + 1u, i + 2u, at_q) % 3u];
        out.initial = initial_positions[out.corner.point];
        return out;
    }
    // Curled rims tilt the triangle: its normal from its three placed corners, facing up.
    out.initial = initial_positions[out.corner.point];
    let k = out.corner.corner;
    out.local = select(select(c, b, k == 1u), a, k == 0u);
    let n = cross(b - a, c - a);
    out.normal = normalize(select(n, -n, n.z < 0.0));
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
