//! The lattice's triangle adjacency, built once per measurement: which triangles share each
//! spring, which triangles meet at each point, and each triangle's area and centroid.

use bevy::math::Vec2;

use super::AnalysisError;
use crate::model::Lattice;

/// Marks "no triangle" in [`Topology::spring_triangles`].
pub(crate) const NONE: u32 = u32::MAX;

/// Triangle adjacency and geometry of a lattice, from its initial positions.
pub(crate) struct Topology<'a> {
    /// The lattice measured.
    pub lattice: &'a Lattice,
    /// For each spring, the (up to two) triangles that have it as an edge; [`NONE`] where
    /// there is no triangle.
    pub spring_triangles: Vec<[u32; 2]>,
    /// Point → triangles incidence in compressed rows: the triangles at point `p` are
    /// `point_triangles[point_start[p]..point_start[p + 1]]`, in ascending order.
    pub point_start: Vec<u32>,
    /// See [`Topology::point_start`].
    pub point_triangles: Vec<u32>,
    /// `true` for points on the lattice's boundary: an end of a spring with one triangle.
    pub boundary_point: Vec<bool>,
    /// Area of each triangle.
    pub areas: Vec<f32>,
    /// Centroid of each triangle.
    pub centroids: Vec<Vec2>,
    /// Mean initial spring length: the length unit of every threshold.
    pub spacing: f32,
}

impl<'a> Topology<'a> {
    /// Builds the adjacency; refuses a lattice with no triangles or a spring shared by more
    /// than two triangles.
    pub fn new(lattice: &'a Lattice) -> Result<Self, AnalysisError> {
        let triangles = lattice.triangles();
        if triangles.is_empty() {
            return Err(AnalysisError::NoTriangles);
        }
        let mut spring_triangles = vec![[NONE; 2]; lattice.spring_count()];
        if let Some(s) = lattice.fill_spring_triangles(&mut spring_triangles) {
            return Err(AnalysisError::NonManifold { spring: s as usize });
        }
        let points = lattice.point_count();
        let mut point_start = vec![0u32; points + 1];
        for tri in triangles {
            for &p in tri {
                point_start[p as usize + 1] += 1;
            }
        }
        for p in 0..points {
            point_start[p + 1] += point_start[p];
        }
        let mut fill = point_start.clone();
        let mut point_triangles = vec![0u32; triangles.len() * 3];
        for (t, tri) in triangles.iter().enumerate() {
            for &p in tri {
                let slot = &mut fill[p as usize];
                point_triangles[*slot as usize] = t as u32;
                *slot += 1;
            }
        }
        let mut boundary_point = vec![false; points];
        for (s, tris) in spring_triangles.iter().enumerate() {
            if tris[0] != NONE && tris[1] == NONE {
                for p in lattice.springs()[s] {
                    boundary_point[p as usize] = true;
                }
            }
        }
        let positions = lattice.positions();
        let (areas, centroids) = triangles
            .iter()
            .map(|t| {
                // Corners at their minimum images from the first, on a periodic lattice.
                let a = positions[t[0] as usize];
                let [ab, ac] = [t[1], t[2]].map(|i| lattice.separation(a, positions[i as usize]));
                (0.5 * ab.perp_dot(ac).abs(), a + (ab + ac) / 3.0)
            })
            .unzip();
        let lengths = lattice.initial_lengths();
        let spacing = if lengths.is_empty() {
            1.0
        } else {
            (lengths.iter().map(|&l| l as f64).sum::<f64>() / lengths.len() as f64) as f32
        };
        Ok(Self {
            lattice,
            spring_triangles,
            point_start,
            point_triangles,
            boundary_point,
            areas,
            centroids,
            spacing,
        })
    }

    /// The copy of triangle `t`'s centroid nearest to `reference`: the centroid itself on an
    /// open lattice, its nearest periodic image on a periodic one, so that paths through
    /// centroids stay unbroken across the wrap.
    pub fn centroid_near(&self, reference: Vec2, t: u32) -> Vec2 {
        reference
            + self
                .lattice
                .separation(reference, self.centroids[t as usize])
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.areas.len()
    }

    /// The triangle across spring `s` from triangle `t`, if any.
    pub fn across(&self, s: u32, t: u32) -> Option<u32> {
        let [a, b] = self.spring_triangles[s as usize];
        let other = if a == t { b } else { a };
        (other != NONE && other != t).then_some(other)
    }

    /// The triangles at point `p`.
    pub fn triangles_at(&self, p: u32) -> &[u32] {
        let p = p as usize;
        &self.point_triangles[self.point_start[p] as usize..self.point_start[p + 1] as usize]
    }

    /// `true` when triangle `t` has a corner on the lattice's boundary.
    pub fn touches_rim(&self, t: u32) -> bool {
        self.lattice.triangles()[t as usize]
            .iter()
            .any(|&p| self.boundary_point[p as usize])
    }
}

/// `true` for each triangle with at least one dead spring.
pub(crate) fn broken_triangles(lattice: &Lattice, alive: &[bool]) -> Vec<bool> {
    lattice
        .triangle_springs()
        .iter()
        .map(|s| s.iter().any(|&s| !alive[s as usize]))
        .collect()
}
