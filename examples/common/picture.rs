//! The picture test's sidecar, shared by the windowed examples: with `--screenshot PATH` they
//! write `PATH.json`, the window-pixel corners of what `.ci/check_screenshot.py` measures.

use std::path::{Path, PathBuf};

use bevy::prelude::*;

/// The corners of a `size` rectangle from the origin of `tf`'s local XY plane (a surface's
/// extent), in world space, in order around it.
pub fn rect_corners(tf: &GlobalTransform, size: Vec2) -> [Vec3; 4] {
    [
        Vec2::ZERO,
        Vec2::new(size.x, 0.0),
        size,
        Vec2::new(0.0, size.y),
    ]
    .map(|c| tf.transform_point(c.extend(0.0)))
}

/// `points` in window pixels as a JSON array `[[x, y], ...]`; points the camera cannot project
/// are left out.
pub fn viewport_json(
    camera: &Camera,
    camera_tf: &GlobalTransform,
    points: impl IntoIterator<Item = Vec3>,
) -> String {
    let pixels: Vec<String> = points
        .into_iter()
        .filter_map(|at| camera.world_to_viewport(camera_tf, at).ok())
        .map(|p| format!("[{:.1}, {:.1}]", p.x, p.y))
        .collect();
    format!("[{}]", pixels.join(", "))
}

/// Writes `json` to `PATH.json` beside the screenshot at `path`, or says on stderr (as
/// `example`) why it could not.
pub fn write_sidecar(example: &str, path: &Path, json: &str) {
    let mut side = path.as_os_str().to_owned();
    side.push(".json");
    if let Err(e) = std::fs::write(&side, json) {
        eprintln!(
            "{example}: cannot write {}: {e}",
            PathBuf::from(side).display()
        );
    }
}
