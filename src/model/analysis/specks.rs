//! Specks: small isolated patches of broken triangles (one dead spring inside a cell breaks
//! its two triangles), which real mud does not show and which the crack graph leaves out.

use super::topology::{NONE, Topology};
use crate::model::union_find::UnionFind;

/// The largest component of broken triangles, in triangles, that counts as a speck.
pub const SPECK_MAX_TRIANGLES: usize = 4;

/// The broken area, split into components.
pub(crate) struct Specks {
    /// `true` for each triangle in a speck.
    pub in_speck: Vec<bool>,
    /// Total area of the specks.
    pub area: f64,
    /// Number of specks.
    pub count: usize,
}

impl Specks {
    /// Groups the broken triangles into components (two broken triangles that share a spring,
    /// dead or alive, are in one) and marks the components of at most
    /// [`SPECK_MAX_TRIANGLES`] triangles.
    pub fn find(topo: &Topology, broken: &[bool]) -> Self {
        let n = topo.triangle_count();
        let mut sets = UnionFind::new(n);
        for &[a, b] in &topo.spring_triangles {
            if b != NONE && broken[a as usize] && broken[b as usize] {
                sets.union(a, b);
            }
        }
        let (label, count) = sets.labels(|t| broken[t]);
        let mut sizes = vec![0usize; count];
        for &l in &label {
            if l != NONE {
                sizes[l as usize] += 1;
            }
        }
        let mut area = 0f64;
        let in_speck: Vec<bool> = label
            .iter()
            .enumerate()
            .map(|(t, &l)| {
                let speck = l != NONE && sizes[l as usize] <= SPECK_MAX_TRIANGLES;
                if speck {
                    area += topo.areas[t] as f64;
                }
                speck
            })
            .collect();
        let count = sizes.iter().filter(|&&s| s <= SPECK_MAX_TRIANGLES).count();
        Self {
            in_speck,
            area,
            count,
        }
    }
}
