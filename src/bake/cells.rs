//! Cell ids: the intact triangles joined into cells through the springs they share, by
//! union-find, numbered deterministically.

use super::error::{BakeError, filled};
use crate::model::Lattice;
use crate::model::union_find::UnionFind;

/// No triangle on this side of a spring.
const NONE: u32 = u32::MAX;

/// Cell id of each triangle (0 for a broken triangle) and the number of cells.
///
/// Two intact triangles are in one cell when a chain of intact triangles joins them, each
/// sharing a spring with the next. Cells are numbered 1, 2, … in the order of their lowest
/// triangle index, so the ids depend only on the lattice and the broken springs. A spring of a
/// custom mesh shared by more than two triangles joins only the first two.
pub(crate) fn triangle_cells(
    lattice: &Lattice,
    intact: &[bool],
) -> Result<(Vec<u32>, u32), BakeError> {
    let triangles = lattice.triangle_springs();
    let mut sides = filled(lattice.spring_count(), [NONE; 2], "spring sides")?;
    lattice.fill_spring_triangles(&mut sides);
    let forest = filled(triangles.len(), 0u32, "cell forest")?;
    let mut sets = UnionFind::over(forest, triangles.len());
    for &[a, b] in &sides {
        if a != NONE && b != NONE && intact[a as usize] && intact[b as usize] {
            sets.union(a, b);
        }
    }
    drop(sides);
    let mut label = filled(triangles.len(), 0u32, "cell labels")?;
    let mut ids = filled(triangles.len(), 0u32, "cell ids")?;
    let mut count = 0;
    for t in 0..triangles.len() {
        if !intact[t] {
            continue;
        }
        let root = sets.find(t as u32) as usize;
        if label[root] == 0 {
            count += 1;
            label[root] = count;
        }
        ids[t] = label[root];
    }
    Ok((ids, count))
}
