//! The bounding box of a surface's layers, so that Bevy's frustum culling skips a surface off
//! screen: the vertex shader places the vertices from the storage buffers, so the meshes'
//! own positions (the initial ones) do not bound what is drawn once the points move.

use bevy::camera::primitives::Aabb;
use bevy::math::{Rect, Vec2};

use super::material::MudUniform;

/// How much larger than needed a box is made when it has to grow, as a share of its size, so
/// that a surface whose points keep creeping outwards does not get a new box every frame.
pub(crate) const GROWTH_SLACK: f32 = 0.05;

/// The rectangle of the surface's plane that holds every vertex the layers draw: the initial
/// positions (the crack floor) and the current ones, widened by the spring lines' half width
/// and the point squares' half size.
pub(crate) fn drawn_rect(initial: Rect, positions: &[Vec2], look: &MudUniform) -> Rect {
    let (lo, hi) = positions
        .iter()
        .fold((initial.min, initial.max), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    let margin = Vec2::splat(look.sizes.y.max(look.sizes.z));
    Rect::from_corners(lo - margin, hi + margin)
}

/// `current` if it holds `needed`, else `needed` grown by [`GROWTH_SLACK`] on every side.
pub(crate) fn grown(current: Option<Rect>, needed: Rect) -> Option<Rect> {
    match current {
        Some(rect) if rect.contains(needed.min) && rect.contains(needed.max) => None,
        _ => {
            let slack = needed.size() * GROWTH_SLACK;
            Some(Rect::from_corners(needed.min - slack, needed.max + slack))
        }
    }
}

/// The box of `rect` from the crack floor (z = 0) to the highest layer (the points, drawn
/// above the mud; see `mud.wgsl`).
pub(crate) fn aabb(rect: Rect, look: &MudUniform) -> Aabb {
    let top = (look.sizes.x + look.extra.w).max(look.sizes.x * 1.5 + look.extra.x * 0.05);
    Aabb::from_min_max(rect.min.extend(0.0), rect.max.extend(top.max(0.0)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::Vec4;

    fn look() -> MudUniform {
        MudUniform {
            mud_color: Vec4::ONE,
            floor_color: Vec4::ONE,
            sizes: Vec4::new(0.25, 0.06, 0.11, 0.0),
            extra: Vec4::new(1.0, 0.0, 0.0, 0.0),
        }
    }

    #[test]
    fn render_the_box_holds_initial_and_moved_points_with_margins() {
        let initial = Rect::new(0.0, 0.0, 4.0, 3.0);
        let rect = drawn_rect(
            initial,
            &[Vec2::new(5.0, -1.0), Vec2::new(1.0, 1.0)],
            &look(),
        );
        assert_eq!(rect, Rect::new(-0.11, -1.11, 5.11, 3.11));
        let aabb = aabb(rect, &look());
        assert_eq!(aabb.min().z, 0.0);
        assert!((aabb.max().z - (0.375 + 0.05)).abs() < 1e-6);
        // A box that holds what is needed stays; one that does not grows with slack.
        assert_eq!(grown(Some(rect), initial), None);
        let bigger = grown(Some(initial), rect).unwrap();
        assert!(bigger.contains(rect.min) && bigger.contains(rect.max));
        assert!(bigger.width() > rect.width());
        assert!(grown(None, initial).is_some());
    }
}
