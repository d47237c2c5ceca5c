//! The index-only meshes of the three layers, built once per surface.

use bevy::asset::RenderAssetUsages;
use bevy::mesh::{Mesh, PrimitiveTopology};

use super::material::{ATTRIBUTE_MUD_A, ATTRIBUTE_MUD_B};
use crate::model::Lattice;

const NONE: u32 = u32::MAX;
const KIND_MUD: u32 = 0;
const KIND_SPRING: u32 = 1;
const KIND_POINT: u32 = 2;
const KIND_FLOOR: u32 = 3;

/// Bytes of one vertex of every layer's mesh: a position (3 × f32) and two `Uint32x4`
/// attributes.
pub(crate) const VERTEX_BYTES: u64 = 12 + 16 + 16;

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

fn build(positions: Vec<[f32; 3]>, a: Vec<[u32; 4]>, b: Vec<[u32; 4]>) -> Mesh {
    Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::RENDER_WORLD,
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, positions)
    .with_inserted_attribute(ATTRIBUTE_MUD_A, a)
    .with_inserted_attribute(ATTRIBUTE_MUD_B, b)
}

/// Every triangle of the mud (moves, vanishes when a spring of the triangle breaks), then the
/// crack floor (static, at the initial positions). Corner `i`'s `b[i]` is the triangle across
/// the edge opposite corner `i`. The mud comes first so that the depth test rejects the floor
/// under it before it is shaded (a software rasteriser pays per shaded pixel).
///
/// On a grid lattice the floor is two triangles per band between neighbouring rows (the band is
/// exactly the union of its triangles), elsewhere a copy of every triangle: a software
/// rasteriser pays per triangle, so the floor should not double the count.
pub(crate) fn mud_mesh(lattice: &Lattice) -> Mesh {
    let tris = lattice.triangles();
    let tri_springs = lattice.triangle_springs();
    let ends = lattice.springs();
    let p = lattice.positions();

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
    let n = mud_vertex_count(lattice);
    let (mut pos, mut a, mut b) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for (t, (corners, springs)) in tris.iter().zip(tri_springs).enumerate() {
        if crosses_wrap(lattice, corners) {
            continue;
        }
        let mut across = [NONE; 3];
        for (i, &corner) in corners.iter().enumerate() {
            // The spring opposite corner i is the one not touching it.
            if let Some(&s) = springs
                .iter()
                .find(|&&s| !ends[s as usize].contains(&corner))
            {
                let [x, y] = sides[s as usize];
                across[i] = if x == t as u32 { y } else { x };
            }
        }
        for (i, &corner) in corners.iter().enumerate() {
            let q = p[corner as usize];
            pos.push([q.x, q.y, 0.0]);
            a.push([corner, t as u32, i as u32, KIND_MUD]);
            b.push([across[0], across[1], across[2], 0]);
        }
    }
    match grid_bands(lattice) {
        Some(bands) => {
            for quad in bands {
                for (corner, i) in [0, 1, 2, 0, 2, 3].into_iter().enumerate() {
                    let q = p[quad[i] as usize];
                    pos.push([q.x, q.y, 0.0]);
                    a.push([quad[i], NONE, corner as u32 % 3, KIND_FLOOR]);
                    b.push([NONE; 4]);
                }
            }
        }
        None => {
            for (t, corners) in tris.iter().enumerate() {
                if crosses_wrap(lattice, corners) {
                    continue;
                }
                for (i, &corner) in corners.iter().enumerate() {
                    let q = p[corner as usize];
                    pos.push([q.x, q.y, 0.0]);
                    a.push([corner, t as u32, i as u32, KIND_FLOOR]);
                    b.push([NONE; 4]);
                }
            }
        }
    }
    build(pos, a, b)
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

/// A quad (six vertices) per spring.
pub(crate) fn spring_mesh(lattice: &Lattice) -> Mesh {
    let p = lattice.positions();
    let n = lattice.springs().len() * 6;
    let (mut pos, mut a, mut b) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for (s, &[e0, e1]) in lattice.springs().iter().enumerate() {
        if crosses_wrap(lattice, &[e0, e1]) {
            continue;
        }
        for corner in 0..6u32 {
            let end = if matches!(corner, 1 | 2 | 4) { e1 } else { e0 };
            let q = p[end as usize];
            pos.push([q.x, q.y, 0.0]);
            a.push([e0, s as u32, corner, KIND_SPRING]);
            b.push([e1, 0, 0, 0]);
        }
    }
    build(pos, a, b)
}

/// A quad (six vertices) per point; `b.x` is 1 for fixed points.
pub(crate) fn point_mesh(lattice: &Lattice) -> Mesh {
    let p = lattice.positions();
    let n = p.len() * 6;
    let (mut pos, mut a, mut b) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for (i, (q, &fixed)) in p.iter().zip(lattice.fixed()).enumerate() {
        for corner in 0..6u32 {
            pos.push([q.x, q.y, 0.0]);
            a.push([i as u32, i as u32, corner, KIND_POINT]);
            b.push([fixed as u32, 0, 0, 0]);
        }
    }
    build(pos, a, b)
}

#[cfg(test)]
mod tests {
    use bevy::mesh::VertexAttributeValues;

    use super::*;

    fn attr(mesh: &Mesh, id: bevy::mesh::MeshVertexAttribute) -> Vec<[u32; 4]> {
        match mesh.attribute(id) {
            Some(VertexAttributeValues::Uint32x4(v)) => v.clone(),
            _ => panic!("missing attribute"),
        }
    }

    #[test]
    fn mud_mesh_links_each_edge_to_the_triangle_across_it() {
        let lattice = Lattice::grid(6, 5).spacing(0.5).build().unwrap();
        let mesh = mud_mesh(&lattice);
        let tris = lattice.triangles();
        // The floor: two triangles per band between rows.
        let floor = 6 * 4;
        assert_eq!(mesh.count_vertices(), floor + tris.len() * 3);
        let (a, b) = (attr(&mesh, ATTRIBUTE_MUD_A), attr(&mesh, ATTRIBUTE_MUD_B));
        let mut interior_edges = 0;
        for v in (0..a.len() - floor).step_by(3) {
            let t = a[v][1] as usize;
            assert_eq!(a[v][3], KIND_MUD);
            for i in 0..3 {
                let n = b[v][i];
                if n == NONE {
                    continue;
                }
                interior_edges += 1;
                // The neighbour shares exactly the two corners other than corner i.
                let shared: Vec<u32> = tris[t]
                    .iter()
                    .copied()
                    .filter(|c| tris[n as usize].contains(c))
                    .collect();
                assert_eq!(shared.len(), 2);
                assert!(!shared.contains(&tris[t][i]));
            }
        }
        // Every interior spring is seen from both of its triangles.
        let boundary = lattice
            .springs()
            .iter()
            .enumerate()
            .filter(|(s, _)| {
                lattice
                    .triangle_springs()
                    .iter()
                    .filter(|ts| ts.contains(&(*s as u32)))
                    .count()
                    == 1
            })
            .count();
        assert_eq!(interior_edges, 3 * tris.len() - boundary);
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
        let lattice = Lattice::grid(4, 4).build().unwrap();
        assert_eq!(
            spring_mesh(&lattice).count_vertices(),
            lattice.spring_count() * 6
        );
        assert_eq!(
            point_mesh(&lattice).count_vertices(),
            lattice.point_count() * 6
        );
        assert!((spacing(&lattice) - 1.0).abs() < 1e-5);
    }

    #[test]
    fn a_periodic_surface_is_drawn_without_its_wrap_around_elements() {
        let (w, h) = (6, 4);
        let lattice = Lattice::grid(w, h).periodic().build().unwrap();
        let period = lattice.period().unwrap();
        // The open grid's triangles and springs are drawn, those across the wrap are not.
        let open_triangles = 2 * (w - 1) * (h - 1);
        assert_eq!(mud_vertex_count(&lattice), 2 * 3 * open_triangles);
        let mud = mud_mesh(&lattice);
        assert_eq!(mud.count_vertices(), mud_vertex_count(&lattice));
        let Some(VertexAttributeValues::Float32x3(pos)) = mud.attribute(Mesh::ATTRIBUTE_POSITION)
        else {
            panic!("positions")
        };
        for t in pos.chunks(3) {
            for c in t {
                assert!((c[0] - t[0][0]).abs() < 0.5 * period.x, "{t:?}");
                assert!((c[1] - t[0][1]).abs() < 0.5 * period.y, "{t:?}");
            }
        }
        let open_springs = Lattice::grid_spring_count(w, h).unwrap();
        assert_eq!(spring_mesh(&lattice).count_vertices(), 6 * open_springs);
    }
}
