//! The rows of a grid lattice, or of a shape cut from one, as runs of consecutive columns: what
//! the fast kernel needs to stream a lattice row by row.
//!
//! A full grid has one run per row of each kind (its points, its horizontal springs, its
//! springs up to the next row, its diagonals). A shape cut from a grid
//! ([`LatticeBuilder::build_masked`](super::LatticeBuilder::build_masked)) keeps its points and
//! springs in the grid's order with the removed ones left out, so each row's points and each
//! kind of its springs still lie in a few runs of consecutive columns, stored one after the
//! other: a disc has one run per row, a ring two on the rows through its hole.

use std::ops::Range;

/// `len` consecutive columns from `column`, stored from index `first` (a point's or a
/// spring's).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Run {
    /// Column of the run's first point, or of its first spring (a horizontal spring or a
    /// vertical one is numbered by its left or lower point's column, a diagonal by its number
    /// in [`GridLayout::diagonal`]).
    pub column: usize,
    /// Number of points or springs.
    pub len: usize,
    /// Index of the first of them in the lattice's points or springs.
    pub first: usize,
}

/// One row's runs, as ranges into [`GridRows`]' list of runs.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
struct RowRuns {
    points: Range<usize>,
    horizontal: Range<usize>,
    vertical: Range<usize>,
    diagonal: Range<usize>,
}

impl RowRuns {
    fn of(&self, kind: Kind) -> Range<usize> {
        match kind {
            Kind::Points => self.points.clone(),
            Kind::Horizontal => self.horizontal.clone(),
            Kind::Vertical => self.vertical.clone(),
            Kind::Diagonal => self.diagonal.clone(),
        }
    }

    fn of_mut(&mut self, kind: Kind) -> &mut Range<usize> {
        match kind {
            Kind::Points => &mut self.points,
            Kind::Horizontal => &mut self.horizontal,
            Kind::Vertical => &mut self.vertical,
            Kind::Diagonal => &mut self.diagonal,
        }
    }
}

/// `n` copies of `value`, or `None` when the allocator cannot give them.
fn table<T: Clone>(value: T, n: usize) -> Option<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).ok()?;
    v.resize(n, value);
    Some(v)
}

/// What a row's runs list: its points, or one of the three kinds of its springs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Points,
    Horizontal,
    Vertical,
    Diagonal,
}

/// The rows of a grid lattice, or of a shape cut from one, as runs of consecutive columns.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GridRows {
    /// The grid's size (the whole grid a shape was cut from).
    layout: GridLayout,
    rows: Vec<RowRuns>,
    runs: Vec<Run>,
    /// Index of the first spring of each row, and one past the last spring (`height + 1`).
    spring_starts: Vec<usize>,
    /// Index of the first point of each row, and the point count (`height + 1`).
    point_starts: Vec<usize>,
    /// Whether this is the whole grid, every row one run of each kind.
    full: bool,
}

impl GridRows {
    /// The rows of a whole `layout.width`×`layout.height` grid, in the order [`GridLayout`]
    /// describes.
    pub fn full(layout: GridLayout) -> Self {
        // The builder checked the grid's size against its memory limit: a failure here is the
        // allocator's, which `vec!` would report the same way.
        Self::try_full(layout).unwrap_or_else(|| {
            let table = std::alloc::Layout::array::<RowRuns>(layout.height);
            std::alloc::handle_alloc_error(table.unwrap_or(std::alloc::Layout::new::<RowRuns>()))
        })
    }

    fn try_full(layout: GridLayout) -> Option<Self> {
        let (w, h) = (layout.width, layout.height);
        let mut rows = Self::empty(layout)?;
        for r in 0..h {
            rows.push_run(r, Kind::Points, 0, w, r * w);
            rows.push_run(r, Kind::Horizontal, 0, w - 1, layout.horizontal(r, 0));
            if r + 1 < h {
                rows.push_run(r, Kind::Vertical, 0, w, layout.vertical(r, 0));
                rows.push_run(r, Kind::Diagonal, 0, w - 1, layout.diagonal(r, 0));
            }
        }
        rows.full = true;
        let springs = layout.row_start(h - 1) + w - 1;
        rows.finish(w * h, springs)
    }

    /// The rows of a shape cut from a `layout` grid: `grid_points[i]` is the index in the grid
    /// (`row · width + column`) of the shape's point `i`, and `springs` are the shape's springs.
    /// `None` unless the points and springs are the grid's, in its order, with some left out,
    /// or when the allocator cannot give the table of the grid's rows (its size comes from
    /// `layout`, which may be a file's: check it against the memory limit first).
    pub fn cut(layout: GridLayout, grid_points: &[u32], springs: &[[u32; 2]]) -> Option<Self> {
        let (w, h) = (layout.width, layout.height);
        if w < 2 || h < 1 || w.checked_mul(h)? > u32::MAX as usize {
            return None;
        }
        let mut rows = Self::empty(layout)?;
        let mut previous = None;
        for (i, &g) in grid_points.iter().enumerate() {
            let g = g as usize;
            if g >= w * h || previous.is_some_and(|p| p >= g) {
                return None;
            }
            previous = Some(g);
            rows.push(g / w, Kind::Points, g % w, i);
        }
        let mut previous = None;
        for (s, &[a, b]) in springs.iter().enumerate() {
            let at = |p: u32| {
                let g = *grid_points.get(p as usize)? as usize;
                Some((g % w, g / w))
            };
            let (kind, r, column, index) = grid_spring(layout, at(a)?, at(b)?)?;
            if previous.is_some_and(|p| p >= index) {
                return None;
            }
            previous = Some(index);
            rows.push(r, kind, column, s);
        }
        rows.finish(grid_points.len(), springs.len())
    }

    /// No runs yet; `None` when the rows' table cannot be allocated.
    fn empty(layout: GridLayout) -> Option<Self> {
        Some(Self {
            layout,
            rows: table(RowRuns::default(), layout.height)?,
            runs: Vec::new(),
            spring_starts: Vec::new(),
            point_starts: Vec::new(),
            full: false,
        })
    }

    /// Adds item `first` at `column` of row `r` to the row's runs of `kind`, extending the
    /// last run where it is the next column. Items come in the grid's order.
    fn push(&mut self, r: usize, kind: Kind, column: usize, first: usize) {
        let range = self.rows[r].of(kind);
        if let Some(last) = self.runs[range].last_mut()
            && last.column + last.len == column
            && last.first + last.len == first
        {
            last.len += 1;
            return;
        }
        self.push_run(r, kind, column, 1, first);
    }

    /// Adds a run of `len` items to row `r`'s runs of `kind` (nothing for `len` 0).
    fn push_run(&mut self, r: usize, kind: Kind, column: usize, len: usize, first: usize) {
        if len == 0 {
            return;
        }
        let end = self.runs.len();
        let range = self.rows[r].of_mut(kind);
        if range.start == range.end {
            *range = end..end;
        }
        range.end = end + 1;
        self.runs.push(Run { column, len, first });
    }

    /// Fills in where each row's points and springs start, once every run is pushed.
    /// `None` when the tables of row starts cannot be allocated.
    fn finish(mut self, points: usize, springs: usize) -> Option<Self> {
        let h = self.layout.height;
        let (mut point_starts, mut spring_starts) =
            (table(points, h.checked_add(1)?)?, table(springs, h + 1)?);
        for r in (0..h).rev() {
            let first = |kinds: &[Kind], next: usize| {
                kinds
                    .iter()
                    .find_map(|&k| self.runs[self.rows[r].of(k)].first())
                    .map_or(next, |run| run.first)
            };
            point_starts[r] = first(&[Kind::Points], point_starts[r + 1]);
            spring_starts[r] = first(
                &[Kind::Horizontal, Kind::Vertical, Kind::Diagonal],
                spring_starts[r + 1],
            );
        }
        self.point_starts = point_starts;
        self.spring_starts = spring_starts;
        Some(self)
    }

    /// The size of the grid (for a cut shape, of the grid it was cut from).
    pub fn layout(&self) -> GridLayout {
        self.layout
    }

    /// Whether this is a whole grid, every row one run of each kind.
    pub fn is_full(&self) -> bool {
        self.full
    }

    /// The runs of row `r`'s points.
    pub fn points(&self, r: usize) -> &[Run] {
        &self.runs[self.rows[r].of(Kind::Points)]
    }

    /// The runs of row `r`'s horizontal springs.
    pub fn horizontal(&self, r: usize) -> &[Run] {
        &self.runs[self.rows[r].of(Kind::Horizontal)]
    }

    /// The runs of the springs from row `r` straight up to row `r + 1`.
    pub fn vertical(&self, r: usize) -> &[Run] {
        &self.runs[self.rows[r].of(Kind::Vertical)]
    }

    /// The runs of the diagonal springs from row `r` up to row `r + 1`.
    pub fn diagonal(&self, r: usize) -> &[Run] {
        &self.runs[self.rows[r].of(Kind::Diagonal)]
    }

    /// Indices of the points of rows `rows`.
    pub fn point_range(&self, rows: Range<usize>) -> Range<usize> {
        self.point_starts[rows.start]..self.point_starts[rows.end]
    }

    /// Indices of the springs of rows `rows`: each row's horizontals, then its springs up to
    /// the next row.
    pub fn spring_range(&self, rows: Range<usize>) -> Range<usize> {
        self.spring_starts[rows.start]..self.spring_starts[rows.end]
    }

    /// Indices of the springs from row `r` up to row `r + 1` (verticals, then diagonals).
    pub fn up_range(&self, r: usize) -> Range<usize> {
        let end = self.spring_starts[r + 1];
        let start = [self.vertical(r), self.diagonal(r)]
            .iter()
            .find_map(|runs| runs.first())
            .map_or(end, |run| run.first);
        start..end
    }

    /// The columns row `r`'s points span, from the first run's first to the last run's end
    /// (empty for a row with no point).
    pub fn columns(&self, r: usize) -> Range<usize> {
        match (self.points(r).first(), self.points(r).last()) {
            (Some(a), Some(b)) => a.column..b.column + b.len,
            _ => 0..0,
        }
    }

    /// Each point's index in the grid (`row · width + column`), in point order.
    pub fn grid_points(&self) -> impl Iterator<Item = u32> + '_ {
        let w = self.layout.width;
        (0..self.layout.height).flat_map(move |r| {
            self.points(r)
                .iter()
                .flat_map(move |run| (0..run.len).map(move |i| (r * w + run.column + i) as u32))
        })
    }
}

/// The spring of a `layout` grid between the points at `(column, row)` `a` and `b`, as its
/// kind, lower row, column (see [`Run::column`]) and index in the grid's spring order; `None`
/// when the two points are not joined by a spring of the grid.
fn grid_spring(
    layout: GridLayout,
    a: (usize, usize),
    b: (usize, usize),
) -> Option<(Kind, usize, usize, usize)> {
    let ((ca, ra), (cb, rb)) = if (a.1, a.0) <= (b.1, b.0) {
        (a, b)
    } else {
        (b, a)
    };
    if ra == rb {
        return (cb == ca + 1).then(|| (Kind::Horizontal, ra, ca, layout.horizontal(ra, ca)));
    }
    if rb != ra + 1 {
        return None;
    }
    if ca == cb {
        return Some((Kind::Vertical, ra, ca, layout.vertical(ra, ca)));
    }
    // Even rows' diagonals run from (j + 1, r) to (j, r + 1), odd rows' from (j, r) to
    // (j + 1, r + 1).
    let j = if ra.is_multiple_of(2) {
        (ca == cb + 1).then_some(cb)?
    } else {
        (cb == ca + 1).then_some(ca)?
    };
    Some((Kind::Diagonal, ra, j, layout.diagonal(ra, j)))
}

/// Where each spring of a grid lattice sits in the spring arrays.
///
/// Springs are stored row by row. Row `r` holds, in order, `w − 1` horizontal springs
/// (`(c, r)`–`(c+1, r)`), then, unless it is the last row, `w` springs up to the next row
/// (`(c, r)`–`(c, r+1)`) and `w − 1` diagonals (`(c+1, r)`–`(c, r+1)` on even rows,
/// `(c, r)`–`(c+1, r+1)` on odd rows). Each run is contiguous, which lets the fast step stream
/// through them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct GridLayout {
    /// Points per row.
    pub width: usize,
    /// Rows.
    pub height: usize,
}

impl GridLayout {
    /// Springs per full row: `3w − 2`.
    pub fn springs_per_row(&self) -> usize {
        3 * self.width - 2
    }

    /// Index of the first spring of row `r`.
    pub fn row_start(&self, r: usize) -> usize {
        r * self.springs_per_row()
    }

    /// Index of horizontal spring `(c, r)`–`(c+1, r)`.
    pub fn horizontal(&self, r: usize, c: usize) -> usize {
        self.row_start(r) + c
    }

    /// Index of the spring `(c, r)`–`(c, r+1)`.
    pub fn vertical(&self, r: usize, c: usize) -> usize {
        self.row_start(r) + self.width - 1 + c
    }

    /// Index of diagonal number `c` from row `r` to row `r + 1`.
    pub fn diagonal(&self, r: usize, c: usize) -> usize {
        self.row_start(r) + 2 * self.width - 1 + c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Lattice;

    #[test]
    fn a_grid_cut_to_itself_has_the_whole_grids_rows() {
        for (w, h) in [(2, 1), (5, 4), (17, 9)] {
            let lattice = Lattice::grid(w, h).build().unwrap();
            let layout = lattice.grid_layout().unwrap();
            let all: Vec<u32> = (0..(w * h) as u32).collect();
            let cut = GridRows::cut(layout, &all, lattice.springs()).unwrap();
            let full = GridRows::full(layout);
            assert!(full.is_full() && !cut.is_full());
            for r in 0..h {
                assert_eq!(cut.points(r), full.points(r));
                assert_eq!(cut.horizontal(r), full.horizontal(r));
                assert_eq!(cut.vertical(r), full.vertical(r));
                assert_eq!(cut.diagonal(r), full.diagonal(r));
            }
            assert_eq!(cut.spring_starts, full.spring_starts);
            assert_eq!(cut.point_starts, full.point_starts);
            assert_eq!(cut.grid_points().collect::<Vec<_>>(), all);
            assert_eq!(cut.spring_range(0..h), 0..lattice.spring_count());
        }
    }

    #[test]
    fn a_cut_keeps_runs_of_the_kept_columns() {
        // A 6×3 grid with the middle of row 1 removed: row 1 is two runs of points.
        let lattice = Lattice::grid(6, 3).build().unwrap();
        let layout = lattice.grid_layout().unwrap();
        let kept = |g: u32| !(8..=9).contains(&g);
        let index: Vec<u32> = (0..18u32).filter(|&g| kept(g)).collect();
        let local = |g: u32| index.iter().position(|&i| i == g).unwrap() as u32;
        let springs: Vec<[u32; 2]> = (lattice.springs().iter())
            .filter(|s| s.iter().all(|&p| kept(p)))
            .map(|s| s.map(local))
            .collect();
        let rows = GridRows::cut(layout, &index, &springs).unwrap();
        let runs = |r: &[Run]| r.iter().map(|r| (r.column, r.len)).collect::<Vec<_>>();
        assert_eq!(runs(rows.points(1)), [(0, 2), (4, 2)]);
        assert_eq!(runs(rows.horizontal(1)), [(0, 1), (4, 1)]);
        assert_eq!(runs(rows.vertical(0)), [(0, 2), (4, 2)]);
        assert_eq!(rows.columns(1), 0..6);
        assert_eq!(rows.point_range(1..2), 6..10);
        let up = rows.up_range(1);
        assert_eq!(rows.spring_range(1..2).end, up.end);
        for s in up {
            let [a, b] = springs[s];
            assert!(index[a as usize] / 6 == 1 && index[b as usize] / 6 == 2);
        }
        assert_eq!(rows.grid_points().collect::<Vec<_>>(), index);
    }

    #[test]
    fn points_or_springs_out_of_the_grids_order_are_no_cut() {
        let lattice = Lattice::grid(4, 4).build().unwrap();
        let layout = lattice.grid_layout().unwrap();
        let all: Vec<u32> = (0..16).collect();
        let mut springs = lattice.springs().to_vec();
        springs.swap(0, 5);
        assert!(GridRows::cut(layout, &all, &springs).is_none(), "order");
        let mut points = all.clone();
        points.swap(2, 3);
        assert!(GridRows::cut(layout, &points, lattice.springs()).is_none());
        // A spring that is not one of the grid's: (0, 0) to (2, 0).
        assert!(GridRows::cut(layout, &all, &[[0, 2]]).is_none());
        assert!(GridRows::cut(layout, &[0, 16], &[]).is_none(), "outside");
    }
}
