//! Cells: the fragments of intact triangles, found by union-find over triangles that share a
//! spring (a triangle is intact when all three of its springs are alive, so a spring between
//! two intact triangles is alive).

use super::topology::{NONE, Topology};
use crate::model::union_find::UnionFind;

/// The cells of a pattern.
pub(crate) struct Cells {
    /// Cell of each triangle; [`NONE`] for a broken triangle.
    pub of_triangle: Vec<u32>,
    /// Area of each cell.
    pub areas: Vec<f32>,
    /// `true` for a cell with a triangle that has a corner on the lattice's boundary.
    pub rim: Vec<bool>,
}

impl Cells {
    /// Finds the cells of the intact triangles (`broken[t]` is `false`).
    pub fn find(topo: &Topology, broken: &[bool]) -> Self {
        let n = topo.triangle_count();
        let mut sets = UnionFind::new(n);
        for tris in &topo.spring_triangles {
            let [a, b] = *tris;
            if b != NONE && !broken[a as usize] && !broken[b as usize] {
                sets.union(a, b);
            }
        }
        let (of_triangle, count) = sets.labels(|t| !broken[t]);
        let mut areas = vec![0f64; count];
        let mut rim = vec![false; count];
        for (t, &cell) in of_triangle.iter().enumerate() {
            if cell != NONE {
                areas[cell as usize] += topo.areas[t] as f64;
                rim[cell as usize] |= topo.touches_rim(t as u32);
            }
        }
        Self {
            of_triangle,
            areas: areas.into_iter().map(|a| a as f32).collect(),
            rim,
        }
    }

    /// Number of cells, rim cells included.
    pub fn count(&self) -> usize {
        self.areas.len()
    }

    /// Calls `f` once for each distinct cell with an intact triangle at point `p`, in the
    /// order of the point's triangles (no allocation: a point has few triangles).
    pub fn for_each_at(&self, topo: &Topology, p: u32, mut f: impl FnMut(u32)) {
        let tris = topo.triangles_at(p);
        for (i, &t) in tris.iter().enumerate() {
            let cell = self.of_triangle[t as usize];
            if cell == NONE {
                continue;
            }
            // Report each cell at its first triangle here only.
            if tris[..i]
                .iter()
                .any(|&u| self.of_triangle[u as usize] == cell)
            {
                continue;
            }
            f(cell);
        }
    }
}
