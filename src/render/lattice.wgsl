// bevy_mudcrack: the storage buffers every layer material binds (the same numbers in the 3D,
// PBR and 2D materials), and how a packed vertex id (see look.wgsl) becomes a place in the
// surface's local space.
#define_import_path bevy_mudcrack::lattice

#import bevy_mudcrack::look::{MudUniform, KIND_MUD, KIND_FLOOR, NONE, MARK_RIM, byte_of}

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
// One byte per point: MARK_RIM, written by rims.wgsl when the flags change.
@group(#{MATERIAL_BIND_GROUP}) @binding(108) var<storage, read> marks: array<u32>;
// One byte per spring: where its crack crosses it, in 1/255ths of the way from its
// lower-numbered point (src/crack_edges/crossings.rs).
@group(#{MATERIAL_BIND_GROUP}) @binding(109) var<storage, read> crossings: array<u32>;
// x: the mud's length per unit of initial length (src/crack_edges/mod.rs, `material_length`).
@group(#{MATERIAL_BIND_GROUP}) @binding(110) var<storage, read> drying: array<vec4<f32>>;

fn spring_alive(s: u32) -> bool {
    return byte_of(alive[s >> 2u], s) != 0u;
}

// Point `p`'s byte of marks (MARK_RIM).
fn marks_of(p: u32) -> u32 {
    return byte_of(marks[p >> 2u], p);
}

// A mud point's place given its marks: its current position, one thickness above the floor,
// raised by the curl on a rim.
fn mud_point(p: u32, mark: u32) -> vec3<f32> {
    let rim = select(0.0, 1.0, (mark & MARK_RIM) != 0u);
    return vec3<f32>(positions[p], look.sizes.x + look.extra.w * rim);
}

// What a mud-mesh vertex names: its point (the floor's; a piece's corner once placed), its
// triangle (NONE on the floor), its slot (0 to 8: piece slot / 3, vertex slot % 3) and kind.
struct Corner {
    point: u32,
    triangle: u32,
    corner: u32,
    kind: u32,
}

fn corner_of(id: u32) -> Corner {
    var c: Corner;
    let code = id & 15u;
    if code == 15u {
        c.kind = KIND_FLOOR;
        c.corner = 0u;
        c.point = id >> 4u;
        c.triangle = NONE;
    } else {
        c.kind = KIND_MUD;
        c.corner = code;
        c.triangle = id >> 4u;
        c.point = NONE;
    }
    return c;
}

// Where a mud-mesh vertex is, in the surface's local space, and whether its piece is drawn.
struct Placed {
    corner: Corner,
    // Where the vertex's mud lay at first (the floor's place, the UVs, the look's noise).
    initial: vec2<f32>,
    local: vec3<f32>,
    alive: bool,
    // 1 at a piece's edge on a crack, 0 at the lattice's points (the rim's shading).
    edge: f32,
    // The piece's normal in local space (+Z for the floor and flat pieces).
    normal: vec3<f32>,
}

// A piece vertex (src/crack_edges/pieces.rs, `PieceVertex`): corner i is i; the edge point of
// corner `here` on its broken spring to corner `there` is 3 + 3·here + there.
fn edge_code(here: u32, there: u32) -> u32 {
    return 3u + 3u * here + there;
}

// The vertices of piece `p` (0 to 2) of a triangle whose springs opposite its corners are
// `dead`, or NONE when it has fewer pieces (`piece_slots` in src/crack_edges/pieces.rs).
fn piece_codes(dead: vec3<bool>, p: u32) -> vec3<u32> {
    let n = u32(dead.x) + u32(dead.y) + u32(dead.z);
    let none = vec3<u32>(NONE);
    if n == 0u {
        return select(none, vec3<u32>(0u, 1u, 2u), p == 0u);
    }
    if n == 3u {
        let i = p;
        return vec3<u32>(i, edge_code(i, (i + 1u) % 3u), edge_code(i, (i + 2u) % 3u));
    }
    if n == 1u {
        // The spring opposite k broke; its ends are i and j.
        let k = select(select(2u, 1u, dead.y), 0u, dead.x);
        let i = (k + 1u) % 3u;
        let j = (k + 2u) % 3u;
        if p == 0u {
            return vec3<u32>(k, i, edge_code(i, j));
        }
        return select(none, vec3<u32>(k, edge_code(j, i), j), p == 1u);
    }
    // Two broke: the spring opposite k lives, i and j stay joined, k is cut off.
    let k = select(select(2u, 1u, !dead.y), 0u, !dead.x);
    let i = (k + 1u) % 3u;
    let j = (k + 2u) % 3u;
    if p == 0u {
        return vec3<u32>(i, j, edge_code(j, k));
    }
    if p == 1u {
        return vec3<u32>(i, edge_code(j, k), edge_code(i, k));
    }
    return vec3<u32>(k, edge_code(k, i), edge_code(k, j));
}

// A triangle's corners, as the pieces' vertices are placed from them.
struct Tri {
    ids: vec3<u32>,
    // The springs opposite each corner.
    springs: vec3<u32>,
    // Current places (curl included) and initial positions.
    top: array<vec3<f32>, 3>,
    initial: array<vec2<f32>, 3>,
}

// A piece vertex's place in local space, its initial position, and 1 on an edge (0 at a corner).
struct Spot {
    local: vec3<f32>,
    initial: vec2<f32>,
    edge: f32,
}

// Where piece vertex `code` lies (`TriangleCracks::place` in src/crack_edges/pieces.rs): a
// corner, or on the broken spring from corner `here` to `there`, at `here`'s share of the mud
// the spring still holds, laid as the spring lay at first and scaled by the mud's length (a
// shrunk plate keeps the straight edge of its crossings). Pieces are flat: a sloping edge would
// show the lattice's zigzag between its corners and the smooth cut.
fn place_code(tri: Tri, code: u32) -> Spot {
    var out: Spot;
    if code < 3u {
        out.local = tri.top[code];
        out.initial = tri.initial[code];
        out.edge = 0.0;
        return out;
    }
    let here = (code - 3u) / 3u;
    let there = (code - 3u) % 3u;
    let s = tri.springs[3u - here - there];
    let p = tri.top[here];
    let len = length(tri.top[there].xy - p.xy);
    let initial = tri.initial[there] - tri.initial[here];
    let material = min(drying[0].x, len / max(length(initial), 1e-12));
    let byte = f32(byte_of(crossings[s >> 2u], s)) / 255.0;
    let t = select(1.0 - byte, byte, tri.ids[here] < tri.ids[there]);
    out.local = vec3<f32>(p.xy + initial * (t * material), p.z);
    out.initial = mix(tri.initial[here], tri.initial[there], t);
    out.edge = 1.0;
    return out;
}

// A mud vertex: a vertex of one of its triangle's pieces (one thickness above the floor, raised
// by the curl on a rim), or a floor vertex at its initial position.
fn place_mud(id: u32) -> Placed {
    var out: Placed;
    out.corner = corner_of(id);
    out.edge = 0.0;
    out.alive = true;
    out.normal = vec3<f32>(0.0, 0.0, 1.0);
    out.local = vec3<f32>(0.0);
    if out.corner.kind == KIND_FLOOR {
        out.initial = initial_positions[out.corner.point];
        out.local = vec3<f32>(out.initial, 0.0);
        return out;
    }
    let t = out.corner.triangle;
    var tri: Tri;
    tri.ids = vec3<u32>(triangles[6u * t], triangles[6u * t + 1u], triangles[6u * t + 2u]);
    tri.springs = vec3<u32>(triangles[6u * t + 3u], triangles[6u * t + 4u], triangles[6u * t + 5u]);
    let dead = vec3<bool>(!spring_alive(tri.springs.x), !spring_alive(tri.springs.y), !spring_alive(tri.springs.z));
    let codes = piece_codes(dead, out.corner.corner / 3u);
    // Most triangles are whole: their six other slots are collapsed after these reads.
    if codes.x == NONE {
        out.alive = false;
        out.initial = vec2<f32>(0.0);
        return out;
    }
    for (var i = 0u; i < 3u; i++) {
        tri.top[i] = mud_point(tri.ids[i], marks_of(tri.ids[i]));
        tri.initial[i] = initial_positions[tri.ids[i]];
    }
    let a = place_code(tri, codes.x);
    let b = place_code(tri, codes.y);
    let c = place_code(tri, codes.z);
    let v = out.corner.corner % 3u;
    var me = c;
    if v == 0u {
        me = a;
    } else if v == 1u {
        me = b;
    }
    let code = codes[v];
    out.corner.point = tri.ids[select((code - 3u) / 3u, code, code < 3u)];
    out.local = me.local;
    out.initial = me.initial;
    out.edge = me.edge;
    // Curled rims tilt the piece: its normal from its three placed corners, facing up
    // (straight up for a piece with no area).
    let n = cross(b.local - a.local, c.local - a.local);
    out.normal = select(normalize(select(n, -n, n.z < 0.0)), vec3<f32>(0.0, 0.0, 1.0), dot(n, n) < 1e-30);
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
