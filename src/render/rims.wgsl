// bevy_mudcrack: marks the points on a crack's rim, once a frame in which a surface's spring
// flags changed, so that the mud's vertex stage reads one byte per corner instead of searching
// the springs at each point.
//
// One invocation per triangle of the table (corners, then the spring opposite each corner; see
// src/render/mesh.rs, `triangle_table`). A triangle with a broken spring marks both ends of that
// spring RIM (the plate's rim curls up there). The marks are one byte per point, cleared before
// the pass.

#import bevy_mudcrack::look::{byte_of, MARK_RIM}

@group(0) @binding(0) var<storage, read> triangles: array<u32>;
@group(0) @binding(1) var<storage, read> alive: array<u32>;
@group(0) @binding(2) var<storage, read_write> marks: array<atomic<u32>>;

fn mark(p: u32, bits: u32) {
    atomicOr(&marks[p >> 2u], bits << ((p & 3u) * 8u));
}

@compute @workgroup_size(64)
fn mark_rims(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
) {
    // Large surfaces dispatch rows of workgroups (one dimension holds at most 65535).
    let t = (group.y * groups.x + group.x) * 64u + lane;
    if t >= arrayLength(&triangles) / 6u {
        return;
    }
    for (var i = 0u; i < 3u; i++) {
        let s = triangles[6u * t + 3u + i];
        if byte_of(alive[s >> 2u], s) == 0u {
            // The spring opposite corner i joins the other two corners.
            mark(triangles[6u * t + (i + 1u) % 3u], MARK_RIM);
            mark(triangles[6u * t + (i + 2u) % 3u], MARK_RIM);
        }
    }
}
