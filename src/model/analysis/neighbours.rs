//! Neighbouring cells: two cells are neighbours when a dead spring has one end in each, that
//! is, when a crack runs between them.

use super::cells::Cells;
use super::graph::CrackGraph;
use super::topology::Topology;

/// For each cell, the number of distinct cells across a crack from it.
///
/// Every dead spring is looked at except those of junction triangles: at a crossing of two
/// cracks (two junctions side by side) such a spring joins the two diagonally opposite cells,
/// which meet at a point only. A cell's neighbours along a crack are still found through the
/// crack's other springs.
pub(crate) fn count(
    topo: &Topology,
    alive: &[bool],
    graph: &CrackGraph,
    cells: &Cells,
) -> Vec<u32> {
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    for (s, &[p, q]) in topo.lattice.springs().iter().enumerate() {
        if alive[s] {
            continue;
        }
        let at_junction = topo.spring_triangles[s]
            .iter()
            .any(|&t| t != super::topology::NONE && graph.degree[t as usize] == 3);
        if at_junction {
            continue;
        }
        cells.for_each_at(topo, p, |a| {
            cells.for_each_at(topo, q, |b| {
                if a != b {
                    pairs.push((a.min(b), a.max(b)));
                }
            });
        });
    }
    pairs.sort_unstable();
    pairs.dedup();
    let mut count = vec![0u32; cells.count()];
    for (a, b) in pairs {
        count[a as usize] += 1;
        count[b as usize] += 1;
    }
    count
}
