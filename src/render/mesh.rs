//! The layers' meshes and their static tables, built once per surface.
//!
//! Each vertex carries one `u32` naming what it draws (see [`MudVertex`]); everything else
//! (positions, which springs live, the triangles' corners and neighbours) comes from storage
//! buffers, so a vertex costs 4 bytes.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh, MeshVertexAttribute, PrimitiveTopology};
use bevy::render::render_resource::VertexFormat;

use crate::model::Lattice;

/// No element (a boundary edge's missing neighbour).
pub(crate) const NONE: u32 = u32::MAX;
/// The corner code of a crack-floor vertex in the mud mesh.
const FLOOR_CORNER: u32 = 3;
/// `u32`s per triangle in [`triangle_table`].
pub(crate) const TABLE_WORDS: u64 = 9;

/// Bytes of one vertex of every layer's mesh: one `u32`.
pub(crate) const VERTEX_BYTES: u64 = 4;

/// Mud vertex: `triangle << 2 | corner` (corner 0 to 2), or `point << 2 | 3` for the crack
/// floor. See `plates.wgsl`.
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
    /// Corner `corner` (0 to 2) of mud triangle `triangle`.
    Mud { triangle: u32, corner: u32 },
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
            Self::Mud { triangle, corner } => (triangle << 2) | corner,
            Self::Floor { point } => (point << 2) | FLOOR_CORNER,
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
/// (30 bits), springs (29 bits), points of the points layer (28 bits).
pub(crate) const MAX_ELEMENTS: [u64; 3] = [1 << 30, 1 << 29, 1 << 28];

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

/// Per triangle, nine `u32`s: its corners, the spring opposite each corner, and the triangle
/// across the edge opposite each corner ([`NONE`] on the boundary). The mud's vertex stage
/// reads it: a triangle is drawn while its three springs live, and an edge whose neighbour
/// broke is a plate rim.
pub(crate) fn triangle_table(lattice: &Lattice) -> Vec<u32> {
    let tri_springs = lattice.triangle_springs();
    let ends = lattice.springs();
    // The (up to) two triangles on each spring.
    let mut sides = vec![[NONE; 2]; ends.len()];
    for (t, springs) in tri_springs.iter().enumerate() {
        for &s in springs {
            let slot = &mut sides[s as usize];
            if slot[0] == NONE {
                slot[0] = t as u32;
            } else {
                slot[1] = t as u32;
            }
        }
    }
    let mut table = Vec::with_capacity(TABLE_WORDS as usize * tri_springs.len());
    for (t, (corners, springs)) in lattice.triangles().iter().zip(tri_springs).enumerate() {
        // The spring opposite corner i is the one not touching it.
        let opposite = corners.map(|corner| {
            springs
                .iter()
                .copied()
                .find(|&s| !ends[s as usize].contains(&corner))
                .unwrap_or(NONE)
        });
        let across = opposite.map(|s| {
            if s == NONE {
                return NONE;
            }
            let [x, y] = sides[s as usize];
            if x == t as u32 { y } else { x }
        });
        table.extend(corners.iter().chain(&opposite).chain(&across));
    }
    table
}

/// The springs at each point, as one array: `points + 1` offsets into it (point `p`'s springs
/// are the words `offsets[p]..offsets[p + 1]`), then the spring indices. The mud's vertex stage
/// reads it to tell whether a point is on a plate rim (one of its springs broke).
pub(crate) fn point_springs(lattice: &Lattice) -> Vec<u32> {
    let n = lattice.point_count();
    let mut counts = vec![0u32; n + 1];
    for &[a, b] in lattice.springs() {
        counts[a as usize] += 1;
        counts[b as usize] += 1;
    }
    let mut table = Vec::with_capacity(n + 1 + 2 * lattice.spring_count());
    let mut at = (n + 1) as u32;
    for &c in &counts {
        table.push(at);
        at += c;
    }
    table.resize(at as usize, 0);
    let mut next: Vec<u32> = table[..n].to_vec();
    for (s, &[a, b]) in lattice.springs().iter().enumerate() {
        for end in [a, b] {
            table[next[end as usize] as usize] = s as u32;
            next[end as usize] += 1;
        }
    }
    table
}

/// Every triangle of the mud (moves, vanishes when a spring of the triangle breaks), then the
/// crack floor (static, at the initial positions). The mud comes first so that the depth test
/// rejects the floor under it before it is shaded (a software rasteriser pays per shaded pixel).
///
/// On a grid lattice the floor is two triangles per band between neighbouring rows (the band is
/// exactly the union of its triangles), elsewhere a copy of every triangle: a software
/// rasteriser pays per triangle, so the floor should not double the count.
pub(crate) fn mud_mesh(lattice: &Lattice) -> Mesh {
    let tris = lattice.triangles();
    let mut vertices = Vec::with_capacity(mud_vertex_count(lattice));
    let drawn =
        || (tris.iter().enumerate()).filter(|(_, corners)| !crosses_wrap(lattice, &corners[..]));
    for (t, _) in drawn() {
        vertices.extend((0..3).map(|corner| {
            MudVertex::Mud {
                triangle: t as u32,
                corner,
            }
            .pack()
        }));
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

/// Vertices of [`mud_mesh`]: three per triangle, and the floor's (six per band between rows on
/// a grid, else three per triangle).
pub(crate) fn mud_vertex_count(lattice: &Lattice) -> usize {
    let tris = (lattice.triangles().iter())
        .filter(|t| !crosses_wrap(lattice, &t[..]))
        .count();
    let floor = banded_grid(lattice).map_or(3 * tris, |(_, h)| 6 * (h - 1));
    3 * tris + floor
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
    fn the_triangle_table_links_each_edge_to_its_spring_and_the_triangle_across_it() {
        let lattice = Lattice::grid(6, 5).spacing(0.5).build().unwrap();
        let table = triangle_table(&lattice);
        let tris = lattice.triangles();
        let ends = lattice.springs();
        assert_eq!(table.len(), 9 * tris.len());
        let mut interior_edges = 0;
        for (t, row) in table.chunks(9).enumerate() {
            assert_eq!(row[..3], tris[t]);
            for i in 0..3 {
                // The spring opposite corner i joins the other two corners.
                let [a, b] = ends[row[3 + i] as usize];
                let others: Vec<u32> = (0..3).filter(|&j| j != i).map(|j| row[j]).collect();
                assert!(others.contains(&a) && others.contains(&b) && a != b);
                let n = row[6 + i];
                if n == NONE {
                    continue;
                }
                interior_edges += 1;
                // The neighbour shares exactly the two corners other than corner i, and the
                // spring between them.
                let shared: Vec<u32> = tris[t]
                    .iter()
                    .copied()
                    .filter(|c| tris[n as usize].contains(c))
                    .collect();
                assert_eq!(shared.len(), 2);
                assert!(!shared.contains(&tris[t][i]));
                assert!(table[9 * n as usize + 3..][..3].contains(&row[3 + i]));
            }
        }
        // Every interior spring is seen from both of its triangles.
        let boundary = (0..ends.len())
            .filter(|&s| {
                let on = |ts: &&[u32; 3]| ts.contains(&(s as u32));
                lattice.triangle_springs().iter().filter(on).count() == 1
            })
            .count();
        assert_eq!(interior_edges, 3 * tris.len() - boundary);
    }

    #[test]
    fn the_point_springs_table_lists_exactly_the_springs_at_each_point() {
        let lattice = Lattice::grid(7, 6).spacing(0.5).build().unwrap();
        let table = point_springs(&lattice);
        let (n, ends) = (lattice.point_count(), lattice.springs());
        assert_eq!(table.len(), n + 1 + 2 * ends.len());
        assert_eq!(table[0] as usize, n + 1);
        assert_eq!(table[n] as usize, table.len());
        for p in 0..n {
            let listed = &table[table[p] as usize..table[p + 1] as usize];
            let want: Vec<u32> = (0..ends.len() as u32)
                .filter(|&s| ends[s as usize].contains(&(p as u32)))
                .collect();
            assert_eq!(listed, want, "point {p}");
            // A grid point has two to six springs.
            assert!((2..=6).contains(&listed.len()), "point {p}");
        }
    }

    #[test]
    fn mud_vertices_name_each_triangle_corner_then_the_floor() {
        let lattice = Lattice::grid(6, 5).spacing(0.5).build().unwrap();
        let mesh = mud_mesh(&lattice);
        let v = ids(&mesh, ATTRIBUTE_MUD_VERTEX);
        let tris = lattice.triangles().len();
        // The floor: two triangles per band between rows, at the band's corners.
        assert_eq!(v.len(), 3 * tris + 6 * 4);
        for (i, &id) in v[..3 * tris].iter().enumerate() {
            assert_eq!(id >> 2, (i / 3) as u32);
            assert_eq!(id & 3, (i % 3) as u32);
        }
        let floor: Vec<u32> = v[3 * tris..].iter().map(|id| id >> 2).collect();
        assert!(v[3 * tris..].iter().all(|id| id & 3 == FLOOR_CORNER));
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
        // Custom: the floor copies the triangle.
        assert_eq!(mud_vertex_count(&custom), 6);
        // Grid: the floor is six vertices per band between rows.
        assert_eq!(mud_vertex_count(&grid), 3 * 2 * 6 * 4 + 6 * 4);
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
        assert_eq!(mud_vertex_count(&lattice), 2 * 3 * open_triangles);
        let mud = ids(&mud_mesh(&lattice), ATTRIBUTE_MUD_VERTEX);
        assert_eq!(mud.len(), mud_vertex_count(&lattice));
        let tris = lattice.triangles();
        for id in mud.iter().filter(|id| *id & 3 != FLOOR_CORNER) {
            let t = tris[(id >> 2) as usize].map(|c| p[c as usize]);
            for c in t {
                assert!((c.x - t[0].x).abs() < 0.5 * period.x, "{t:?}");
                assert!((c.y - t[0].y).abs() < 0.5 * period.y, "{t:?}");
            }
        }
        let open_springs = Lattice::grid_spring_count(w, h).unwrap();
        assert_eq!(spring_mesh(&lattice).count_vertices(), 6 * open_springs);
    }
}
