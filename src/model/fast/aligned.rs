//! [`LineAligned`]: scratch rows of `f32` that start at a fixed place in a cache line.
//!
//! The bands read rows of scratch (lanes of positions, tensions) with full-width vector loads.
//! Where such a row starts in its cache line decides which of those loads straddle two lines
//! (and cost two). An ordinary `Vec<f32>` starts wherever the allocator put it, which differs
//! from band to band and run to run, so bands doing the same work would run at different
//! speeds, and a step waits for its slowest band.
//! Every [`LineAligned`] row starts at the same place in a line.

use std::ops::{Deref, DerefMut};

/// Values per 64-byte cache line.
const LINE: usize = 16;

/// Where a row's first value sits in its cache line: one value before the next line, so that
/// value 1 (column 0 of a lane row, after its ghost column) starts a line.
const LEAD: usize = LINE - 1;

/// One 64-byte cache line of values.
#[derive(Clone, Copy, Debug, Default)]
#[repr(C, align(64))]
struct Line([f32; LINE]);

/// `len` values of `f32`, the first at [`LEAD`] values into a cache line. (No `Default`: an
/// empty `lines` would leave `deref`'s offset past the end of its allocation.)
#[derive(Clone, Debug)]
pub(super) struct LineAligned {
    lines: Vec<Line>,
    len: usize,
}

impl LineAligned {
    /// `len` zeros.
    pub fn zeros(len: usize) -> Self {
        Self {
            lines: vec![Line::default(); (LEAD + len).div_ceil(LINE)],
            len,
        }
    }

    /// Bytes allocated for the row.
    pub fn heap_bytes(&self) -> u64 {
        crate::model::lattice::heap_bytes(&self.lines)
    }
}

impl Deref for LineAligned {
    type Target = [f32];

    fn deref(&self) -> &[f32] {
        // SAFETY: `lines` holds `LEAD + len` or more initialised `f32`s, laid out contiguously
        // (`Line` is `repr(C)`, a multiple of 4 bytes, with no padding).
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast::<f32>().add(LEAD), self.len) }
    }
}

impl DerefMut for LineAligned {
    fn deref_mut(&mut self) -> &mut [f32] {
        // SAFETY: as in `deref`, and `&mut self` makes the borrow unique.
        unsafe {
            std::slice::from_raw_parts_mut(
                self.lines.as_mut_ptr().cast::<f32>().add(LEAD),
                self.len,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_one_starts_a_cache_line_and_every_value_is_there() {
        for len in [0, 1, 2, 17, 202, 602] {
            let mut row = LineAligned::zeros(len);
            assert_eq!(row.len(), len);
            assert!(row.iter().all(|&v| v == 0.0));
            if len > 1 {
                assert_eq!(std::ptr::from_ref(&row[1]).addr() % 64, 0, "len {len}");
            }
            row.iter_mut().enumerate().for_each(|(i, v)| *v = i as f32);
            let copy = row.clone();
            assert!(copy.iter().enumerate().all(|(i, &v)| v == i as f32));
        }
    }
}
