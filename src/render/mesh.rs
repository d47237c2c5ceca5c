//! The layers' meshes and their static tables, built once per surface.
//!
//! Each vertex carries one `u32` naming what it draws (see [`MudVertex`]); everything else
//! (positions, which springs live, the triangles' corners and springs, which points border a
//! crack) comes from storage buffers, so a vertex costs 4 bytes.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh, MeshVertexAttribute, PrimitiveTopology};
use bevy::render::render_resource::VertexFormat;

use crate::model::Lattice;

/// The slot code of a crack-floor vertex in the mud mesh.
const FLOOR_CORNER: u32 = 15;
/// Vertices of the mud mesh per triangle: three pieces of three (see `crack_edges::pieces`).
pub(crate) const PIECE_SLOTS: u32 = 9;
/// `u32`s per triangle in [`triangle_table`].
pub(crate) const TABLE_WORDS: u64 = 6;

/// Bytes of one vertex of every layer's mesh: one `u32`.
pub(crate) const VERTEX_BYTES: u64 = 4;

/// Mud vertex: `triangle << 4 | slot` (slot 0 to 8: vertex `slot % 3` of the triangle's piece
/// `slot / 3`), or `point << 4 | 15` for the crack floor. See `lattice.wgsl`.
pub(crate) const ATTRIBUTE_MUD_VERTEX: MeshVertexAttribute =
    MeshVertexAttribute::new("MudcrackMudVertex", 2_718_281_828, VertexFormat::Uint32);
/// Spring-quad vertex: `spring << 3 | corner` (corner 0 to 5). See `mud.wgsl`.
pub(crate) const ATTRIBUTE_SPRING_VERTEX: MeshVertexAttribute =
    MeshVertexAttribute::new("MudcrackSpringVertex", 3_141_592_653, VertexFormat::Uint32);
/// Point-quad vertex: `point << 4 | fixed << 3 | corner` (corner 0 to 5). See `mud.wgsl`.
pub(crate) const ATTRIBUTE_POINT_VERTEX: MeshVertexAttribute =
    MeshVertexAttribute::new("MudcrackPointVertex", 1_414_213_562, VertexFormat::Uint32);

/// What one vertex of a layer draws, packed into its `u32`.
pub(crate) enum MudVertex {
    /// Slot `slot` (0 to 8) of mud triangle `triangle`: vertex `slot % 3` of the piece
    /// `slot / 3` of it that its broken springs leave (see `crack_edges::pieces`); an unbroken
    /// triangle is its first piece.
    Mud { triangle: u32, slot: u32 },
    /// A crack-floor vertex at point `point`'s initial position.
    Floor { point: u32 },
    /// Corner `corner` (0 to 5) of spring `spring`'s quad.
    Spring { spring: u32, corner: u32 },
    /// Corner `corner` (0 to 5) of point `point`'s quad.
    Point {
        point: u32,
        fixed: bool,
        corner: u32,
    },
}

impl MudVertex {
    /// The packed `u32`.
    pub(crate) fn pack(self) -> u32 {
        match self {
            Self::Mud { triangle, slot } => (triangle << 4) | slot,
            Self::Floor { point } => (point << 4) | FLOOR_CORNER,
            Self::Spring { spring, corner } => (spring << 3) | corner,
            Self::Point {
                point,
                fixed,
                corner,
            } => (point << 4) | ((fixed as u32) << 3) | corner,
        }
    }
}

/// The largest element counts the packed vertices can name: triangles and points of the mud
/// (28 bits), springs (29 bits), points of the points layer (28 bits).
pub(crate) const MAX_ELEMENTS: [u64; 3] = [1 << 28, 1 << 29, 1 << 28];

/// The lattice spacing: the mean initial length of (up to) the first 64 springs.
pub(crate) fn spacing(lattice: &Lattice) -> f32 {
    let p = lattice.positions();
    let n = lattice.springs().len().min(64);
    if n == 0 {
        return 1.0;
    }
    let sum: f32 = lattice.springs()[..n]
        .iter()
        .map(|&[a, b]| p[a as usize].distance(p[b as usize]))
        .sum();
    let s = sum / n as f32;
    if s.is_finite() && s > 0.0 { s } else { 1.0 }
}

/// `true` for an element (triangle or spring, by its points) of a periodic lattice that joins
/// points across the wrap: drawn as it is it would stretch across the whole surface, so the
/// layers leave it out (a periodic surface is drawn as its open grid).
fn crosses_wrap(lattice: &Lattice, points: &[u32]) -> bool {
    let Some(period) = lattice.period() else {
        return false;
    };
    let p = lattice.positions();
    let first = p[points[0] as usize];
    points.iter().any(|&i| {
        let d = (p[i as usize] - first).abs();
        d.x > 0.5 * period.x || d.y > 0.5 * period.y
    })
}

fn build(attribute: MeshVertexAttribute, vertices: Vec<u32>) -> Mesh {
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::RENDER_WORLD,
    )
    .with_inserted_attribute(attribute, vertices)
}

/// Per triangle, six `u32`s: its corners and the spring opposite each corner. The mud's vertex
/// stage reads it (a triangle is drawn while its three springs live), and so does the pass that
/// marks the points on a crack's rim (see `rims.wgsl`).
pub(crate) fn triangle_table(lattice: &Lattice) -> Vec<u32> {
    let mut table = Vec::with_capacity(TABLE_WORDS as usize * lattice.triangles().len());
    for (t, corners) in lattice.triangles().iter().enumerate() {
        // The spring opposite corner i is the one not touching it.
        let opposite = crate::crack_edges::pieces::opposite_springs(lattice, t);
        table.extend(corners.iter().chain(&opposite));
    }
    table
}

/// Every triangle's first piece (the whole triangle while its springs live), then the two
/// other pieces of every triangle (drawn once springs of the triangle broke, collapsed until
/// then), then the crack floor (static, at the initial positions). The mud comes first so that
/// the depth test rejects the floor under it before it is shaded (a software rasteriser pays per
/// shaded pixel).
///
/// On a grid lattice the floor is two triangles per band between neighbouring rows (the band is
/// exactly the union of its triangles), elsewhere a copy of every triangle: a software
/// rasteriser pays per triangle, so the floor should not double the count.
pub(crate) fn mud_mesh(lattice: &Lattice) -> Mesh {
    let tris = lattice.triangles();
    let mut vertices = Vec::with_capacity(mud_vertex_count(lattice));
    let drawn =
        || (tris.iter().enumerate()).filter(|(_, corners)| !crosses_wrap(lattice, &corners[..]));
    // Every drawn triangle's first piece, then every drawn triangle's other two.
    for slots in [0..3, 3..PIECE_SLOTS] {
        for (t, _) in drawn() {
            let triangle = t as u32;
            vertices.extend(
                slots
                    .clone()
                    .map(|slot| MudVertex::Mud { triangle, slot }.pack()),
            );
        }
    }
    let floor = |point: u32| MudVertex::Floor { point }.pack();
    match grid_bands(lattice) {
        Some(bands) => {
            for quad in bands {
                vertices.extend([0, 1, 2, 0, 2, 3].map(|i| floor(quad[i])));
            }
        }
        None => {
            for (_, corners) in drawn() {
                vertices.extend(corners.map(floor));
            }
        }
    }
    build(ATTRIBUTE_MUD_VERTEX, vertices)
}

/// Vertices of [`mud_mesh`]: nine per triangle (three pieces), and the floor's (six per band
/// between rows on a grid, else three per triangle).
pub(crate) fn mud_vertex_count(lattice: &Lattice) -> usize {
    let tris = (lattice.triangles().iter())
        .filter(|t| !crosses_wrap(lattice, &t[..]))
        .count();
    let floor = banded_grid(lattice).map_or(3 * tris, |(_, h)| 6 * (h - 1));
    PIECE_SLOTS as usize * tris + floor
}

/// `(width, height)` of a grid lattice laid out row by row (point `r·w + c`, every row at one
/// height) with two triangles per cell; `None` for other lattices.
fn banded_grid(lattice: &Lattice) -> Option<(usize, usize)> {
    let (w, h) = lattice.grid_size()?;
    let p = lattice.positions();
    if w < 2 || h < 2 || p.len() != w * h {
        return None;
    }
    let row_ok = |r: usize| (0..w).all(|c| p[r * w + c].y == p[r * w].y);
    if !(0..h).all(row_ok) || lattice.triangles().len() != 2 * (w - 1) * (h - 1) {
        return None;
    }
    Some((w, h))
}

/// For a grid lattice laid out in bands ([`banded_grid`]), the four corners of each band
/// between rows `r` and `r + 1`; `None` for other lattices.
fn grid_bands(lattice: &Lattice) -> Option<Vec<[u32; 4]>> {
    let (w, h) = banded_grid(lattice)?;
    let id = |c: usize, r: usize| (r * w + c) as u32;
    Some(
        (0..h - 1)
            .map(|r| [id(0, r), id(w - 1, r), id(w - 1, r + 1), id(0, r + 1)])
            .collect(),
    )
}

/// A quad (six vertices) per spring; the ends come from the lattice's spring table.
pub(crate) fn spring_mesh(lattice: &Lattice) -> Mesh {
    let mut vertices = Vec::with_capacity(lattice.springs().len() * 6);
    for (s, ends) in lattice.springs().iter().enumerate() {
        if !crosses_wrap(lattice, ends) {
            vertices.extend((0..6).map(|corner| {
                MudVertex::Spring {
                    spring: s as u32,
                    corner,
                }
                .pack()
            }));
        }
    }
    build(ATTRIBUTE_SPRING_VERTEX, vertices)
}

/// A quad (six vertices) per point.
pub(crate) fn point_mesh(lattice: &Lattice) -> Mesh {
    let mut vertices = Vec::with_capacity(lattice.point_count() * 6);
    for (i, &fixed) in lattice.fixed().iter().enumerate() {
        vertices.extend((0..6).map(|corner| {
            MudVertex::Point {
                point: i as u32,
                fixed,
                corner,
            }
            .pack()
        }));
    }
    build(ATTRIBUTE_POINT_VERTEX, vertices)
}

#[cfg(test)]
mod tests {
    use bevy::mesh::VertexAttributeValues;

    use super::*;

    fn ids(mesh: &Mesh, id: MeshVertexAttribute) -> Vec<u32> {
        match mesh.attribute(id) {
            Some(VertexAttributeValues::Uint32(v)) => v.clone(),
            _ => panic!("missing attribute"),
        }
    }

    #[test]
    fn the_triangle_table_names_each_corner_and_the_spring_opposite_it() {
        let lattice = Lattice::grid(6, 5).spacing(0.5).build().unwrap();
        let table = triangle_table(&lattice);
        let tris = lattice.triangles();
        let ends = lattice.springs();
        assert_eq!(table.len(), 6 * tris.len());
        for (t, row) in table.chunks(6).enumerate() {
            assert_eq!(row[..3], tris[t]);
            for i in 0..3 {
                // The spring opposite corner i joins the other two corners.
                let [a, b] = ends[row[3 + i] as usize];
                let others: Vec<u32> = (0..3).filter(|&j| j != i).map(|j| row[j]).collect();
                assert!(others.contains(&a) && others.contains(&b) && a != b);
            }
        }
    }

    #[test]
    fn mud_vertices_name_each_triangle_first_piece_then_the_other_pieces_then_the_floor() {
        let lattice = Lattice::grid(6, 5).spacing(0.5).build().unwrap();
        let mesh = mud_mesh(&lattice);
        let v = ids(&mesh, ATTRIBUTE_MUD_VERTEX);
        let tris = lattice.triangles().len();
        // The floor: two triangles per band between rows, at the band's corners.
        assert_eq!(v.len(), 9 * tris + 6 * 4);
        for (i, &id) in v[..3 * tris].iter().enumerate() {
            assert_eq!(id >> 4, (i / 3) as u32);
            assert_eq!(id & 15, (i % 3) as u32);
        }
        for (i, &id) in v[3 * tris..9 * tris].iter().enumerate() {
            assert_eq!(id >> 4, (i / 6) as u32);
            assert_eq!(id & 15, 3 + (i % 6) as u32);
        }
        let floor: Vec<u32> = v[9 * tris..].iter().map(|id| id >> 4).collect();
        assert!(v[9 * tris..].iter().all(|id| id & 15 == FLOOR_CORNER));
        assert_eq!(floor[..6], [0, 5, 11, 0, 11, 6]);
    }

    #[test]
    fn vertex_counts_and_sizes_are_those_the_limits_are_checked_with() {
        let grid = Lattice::grid(7, 5).build().unwrap();
        let custom = Lattice::from_parts(
            vec![
                bevy::math::Vec2::ZERO,
                bevy::math::Vec2::X,
                bevy::math::Vec2::Y,
            ],
            vec![false; 3],
            vec![[0, 1], [1, 2], [2, 0]],
            vec![[0, 1, 2]],
        )
        .unwrap();
        for lattice in [&grid, &custom] {
            let mud = mud_mesh(lattice);
            assert_eq!(mud.count_vertices(), mud_vertex_count(lattice));
            for mesh in [mud, spring_mesh(lattice), point_mesh(lattice)] {
                assert_eq!(mesh.get_vertex_size(), VERTEX_BYTES);
                assert_eq!(
                    mesh.get_vertex_buffer_size() as u64,
                    mesh.count_vertices() as u64 * VERTEX_BYTES
                );
            }
        }
        // Custom: three pieces of the triangle, and the floor copies the triangle.
        assert_eq!(mud_vertex_count(&custom), 12);
        // Grid: the floor is six vertices per band between rows.
        assert_eq!(mud_vertex_count(&grid), 9 * 2 * 6 * 4 + 6 * 4);
    }

    #[test]
    fn spring_and_point_meshes_have_six_vertices_per_element() {
        // The rim is fixed.
        let lattice = Lattice::grid(4, 4).build().unwrap();
        let springs = ids(&spring_mesh(&lattice), ATTRIBUTE_SPRING_VERTEX);
        assert_eq!(springs.len(), lattice.spring_count() * 6);
        assert!(
            (springs.iter().enumerate()).all(|(i, &id)| id == (((i / 6) << 3) | (i % 6)) as u32)
        );
        let points = ids(&point_mesh(&lattice), ATTRIBUTE_POINT_VERTEX);
        assert_eq!(points.len(), lattice.point_count() * 6);
        for (i, &id) in points.iter().enumerate() {
            let p = i / 6;
            assert_eq!((id >> 4) as usize, p);
            assert_eq!(id & 7, (i % 6) as u32);
            assert_eq!((id >> 3) & 1 == 1, lattice.fixed()[p]);
        }
        assert!((spacing(&lattice) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn a_periodic_surface_is_drawn_without_its_wrap_around_elements() {
        let (w, h) = (6, 4);
        let lattice = Lattice::grid(w, h).periodic().build().unwrap();
        let period = lattice.period().unwrap();
        let p = lattice.positions();
        // The open grid's triangles and springs are drawn, those across the wrap are not.
        let open_triangles = 2 * (w - 1) * (h - 1);
        assert_eq!(mud_vertex_count(&lattice), 12 * open_triangles);
        let mud = ids(&mud_mesh(&lattice), ATTRIBUTE_MUD_VERTEX);
        assert_eq!(mud.len(), mud_vertex_count(&lattice));
        let tris = lattice.triangles();
        for id in mud.iter().filter(|id| *id & 15 != FLOOR_CORNER) {
            let t = tris[(id >> 4) as usize].map(|c| p[c as usize]);
            for c in t {
                assert!((c.x - t[0].x).abs() < 0.5 * period.x, "{t:?}");
                assert!((c.y - t[0].y).abs() < 0.5 * period.y, "{t:?}");
            }
        }
        let open_springs = Lattice::grid_spring_count(w, h).unwrap();
        assert_eq!(spring_mesh(&lattice).count_vertices(), 6 * open_springs);
    }
}
