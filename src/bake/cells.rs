//! Cell ids: the intact triangles joined into cells through the springs they share, by
//! union-find, numbered deterministically.

use super::error::{BakeError, filled};
use crate::model::Lattice;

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
    for (t, springs) in triangles.iter().enumerate() {
        for &s in springs {
            let slot = &mut sides[s as usize];
            if slot[0] == NONE {
                slot[0] = t as u32;
            } else if slot[1] == NONE {
                slot[1] = t as u32;
            }
        }
    }
    let mut parent = filled(triangles.len(), 0u32, "cell forest")?;
    for (t, p) in parent.iter_mut().enumerate() {
        *p = t as u32;
    }
    for &[a, b] in &sides {
        if a != NONE && b != NONE && intact[a as usize] && intact[b as usize] {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            // The lower index becomes the root; any choice gives the same numbering below.
            parent[ra.max(rb) as usize] = ra.min(rb);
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
        let root = find(&mut parent, t as u32) as usize;
        if label[root] == 0 {
            count += 1;
            label[root] = count;
        }
        ids[t] = label[root];
    }
    Ok((ids, count))
}

/// The root of `x`'s tree, halving the path on the way.
fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let grand = parent[parent[x as usize] as usize];
        parent[x as usize] = grand;
        x = grand;
    }
    x
}
