//! How well a map tiles: the step in value across its wrap edges against the steps across the
//! lines of pixels inside it.

/// Mean absolute differences between neighbouring lines of pixels of one map (see
/// [`CrackMaps::seam`](super::CrackMaps::seam)). A map tiles without a seam when the step
/// across each wrap edge is no larger than the steps inside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeamMetric {
    /// Mean |v(last column) − v(first column)|: the step across the left and right edges.
    pub wrap_columns: f64,
    /// Mean |v(last row) − v(first row)|: the step across the top and bottom edges.
    pub wrap_rows: f64,
    /// The mean over interior neighbouring column pairs of their mean absolute difference.
    pub interior_columns_mean: f64,
    /// The largest of those interior column steps.
    pub interior_columns_max: f64,
    /// The mean over interior neighbouring row pairs of their mean absolute difference.
    pub interior_rows_mean: f64,
    /// The largest of those interior row steps.
    pub interior_rows_max: f64,
}

impl SeamMetric {
    /// Measures `values` (`width × height`, row-major); `None` below 2×2 pixels.
    pub fn measure(values: &[f32], width: usize, height: usize) -> Option<Self> {
        if width < 2 || height < 2 || values.len() != width * height {
            return None;
        }
        let at = |x: usize, y: usize| values[y * width + x] as f64;
        let column_step = |x0: usize, x1: usize| {
            (0..height)
                .map(|y| (at(x1, y) - at(x0, y)).abs())
                .sum::<f64>()
                / height as f64
        };
        let row_step = |y0: usize, y1: usize| {
            (0..width)
                .map(|x| (at(x, y1) - at(x, y0)).abs())
                .sum::<f64>()
                / width as f64
        };
        let (mut col_sum, mut col_max) = (0.0, 0.0f64);
        for x in 0..width - 1 {
            let step = column_step(x, x + 1);
            col_sum += step;
            col_max = col_max.max(step);
        }
        let (mut row_sum, mut row_max) = (0.0, 0.0f64);
        for y in 0..height - 1 {
            let step = row_step(y, y + 1);
            row_sum += step;
            row_max = row_max.max(step);
        }
        Some(Self {
            wrap_columns: column_step(width - 1, 0),
            wrap_rows: row_step(height - 1, 0),
            interior_columns_mean: col_sum / (width - 1) as f64,
            interior_columns_max: col_max,
            interior_rows_mean: row_sum / (height - 1) as f64,
            interior_rows_max: row_max,
        })
    }

    /// `true` when neither wrap edge steps more than the largest interior step across it: no
    /// line of the tiled map stands out as the seam.
    pub fn is_seamless(&self) -> bool {
        self.wrap_columns <= self.interior_columns_max && self.wrap_rows <= self.interior_rows_max
    }
}
