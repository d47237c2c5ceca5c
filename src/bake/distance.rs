//! The exact Euclidean distance transform (Felzenszwalb and Huttenlocher, 2012) of a pixel
//! mask, with pixels of any aspect ratio and optionally wrapping at the image's edges.

use super::error::{BakeError, filled};

/// Distance from each pixel centre to the nearest pixel centre where `feature` holds, in the
/// units of `pixel` (a pixel's width and height); `f32::INFINITY` everywhere when no pixel is
/// a feature. With `wrap`, the image is a torus: distances are measured to the nearest periodic
/// copy of each feature.
pub(crate) fn distance_transform(
    feature: impl Fn(usize) -> bool,
    width: usize,
    height: usize,
    pixel: [f64; 2],
    wrap: bool,
) -> Result<Vec<f32>, BakeError> {
    // Squared distances, first along each column, then along each row.
    let mut d2 = column_pass(feature, width, height, pixel[1], wrap)?;
    let longest = width * if wrap { 3 } else { 1 };
    let mut line = Line {
        f: filled(longest, 0.0, "distance scratch")?,
        out: filled(longest, 0.0, "distance scratch")?,
        v: filled(longest, 0usize, "distance scratch")?,
        z: filled(longest + 1, 0.0, "distance scratch")?,
    };
    for y in 0..height {
        line.transform(&mut d2[y * width..(y + 1) * width], pixel[0], wrap);
    }
    let mut out = filled(width * height, 0.0f32, "distance map")?;
    for (o, &d) in out.iter_mut().zip(&d2) {
        *o = d.sqrt() as f32;
    }
    Ok(out)
}

/// The first pass for a binary mask: the squared distance along its column from each pixel to
/// the nearest feature, `(y·h − q·h)²`, as the lower envelope gives it for features at 0.
/// Computed by a sweep down and a sweep up the rows, each row at once, so that memory is read
/// in order (a column at a time strides across the whole image). With `wrap`, rows are indexed
/// over three copies of the column, as [`Line::transform`] does for a row, and the sweeps run over two.
fn column_pass(
    feature: impl Fn(usize) -> bool,
    width: usize,
    height: usize,
    h: f64,
    wrap: bool,
) -> Result<Vec<f64>, BakeError> {
    let is_feature = {
        let mut mask = filled(width * height, false, "distance mask")?;
        for (i, m) in mask.iter_mut().enumerate() {
            *m = feature(i);
        }
        mask
    };
    // The nearest feature row at or above each pixel (in the tripled index when wrapping).
    const NONE: i64 = i64::MIN;
    let offset = if wrap { height } else { 0 };
    let mut above = filled(width * height, NONE, "distance scratch")?;
    let mut last = filled(width, NONE, "distance scratch")?;
    for t in 0..offset + height {
        let y = t % height;
        let row = &is_feature[y * width..(y + 1) * width];
        for (l, &f) in last.iter_mut().zip(row) {
            if f {
                *l = t as i64;
            }
        }
        if t >= offset {
            above[y * width..(y + 1) * width].copy_from_slice(&last);
        }
    }
    let mut d2 = filled(width * height, f64::INFINITY, "distance map")?;
    let x = |i: i64| i as f64 * h;
    last.fill(NONE);
    for t in (offset..height + 2 * offset).rev() {
        let y = t % height;
        let row = &is_feature[y * width..(y + 1) * width];
        for (l, &f) in last.iter_mut().zip(row) {
            if f {
                *l = t as i64;
            }
        }
        if t < offset + height {
            let p = x(t as i64);
            let out = &mut d2[y * width..(y + 1) * width];
            for ((o, &a), &b) in out.iter_mut().zip(&above[y * width..]).zip(&last) {
                let mut best = f64::INFINITY;
                if a != NONE {
                    let dx = p - x(a);
                    best = dx * dx;
                }
                if b != NONE {
                    let dx = p - x(b);
                    best = best.min(dx * dx);
                }
                *o = best;
            }
        }
    }
    Ok(d2)
}

/// Scratch for the one-dimensional transform, sized once for the longest (wrapped) line.
struct Line {
    f: Vec<f64>,
    out: Vec<f64>,
    v: Vec<usize>,
    z: Vec<f64>,
}

impl Line {
    /// Transforms the values of `row` in place: each becomes min over q of
    /// `row[q] + (h·(p − q))²` (q over three copies of the row when wrapping).
    fn transform(&mut self, row: &mut [f64], h: f64, wrap: bool) {
        let n = row.len();
        let copies = if wrap { 3 } else { 1 };
        let len = n * copies;
        for (i, f) in self.f[..len].iter_mut().enumerate() {
            *f = row[i % n];
        }
        lower_envelope(
            &self.f[..len],
            &mut self.out[..len],
            &mut self.v,
            &mut self.z,
            h,
        );
        let offset = if wrap { n } else { 0 };
        row.copy_from_slice(&self.out[offset..offset + n]);
    }
}

/// The 1-D squared distance transform: `out[p] = min_q f[q] + (h·(p − q))²` over the finite
/// `f[q]` (infinite everywhere when none is finite), by the lower envelope of parabolas.
fn lower_envelope(f: &[f64], out: &mut [f64], v: &mut [usize], z: &mut [f64], h: f64) {
    let x = |i: usize| i as f64 * h;
    let mut k: usize = 0;
    let mut sites = 0;
    for q in 0..f.len() {
        if !f[q].is_finite() {
            continue;
        }
        if sites == 0 {
            v[0] = q;
            z[0] = f64::NEG_INFINITY;
            z[1] = f64::INFINITY;
            sites = 1;
            k = 0;
            continue;
        }
        loop {
            let r = v[k];
            let s = ((f[q] + x(q) * x(q)) - (f[r] + x(r) * x(r))) / (2.0 * (x(q) - x(r)));
            // z[0] is −∞, so this stops at the first parabola at the latest.
            if s <= z[k] {
                k -= 1;
                continue;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    if sites == 0 {
        out.fill(f64::INFINITY);
        return;
    }
    let mut k = 0;
    for (p, o) in out.iter_mut().enumerate() {
        while z[k + 1] < x(p) {
            k += 1;
        }
        let dx = x(p) - x(v[k]);
        *o = dx * dx + f[v[k]];
    }
}

#[cfg(test)]
mod tests {
    use super::distance_transform;

    /// The transform against the brute-force minimum over every feature (and, wrapping, its
    /// periodic copies), on pseudo-random masks of several densities and shapes.
    #[test]
    fn matches_brute_force() {
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as u32
        };
        for &(w, h, density, wrap) in &[
            (17, 9, 5, false),
            (9, 17, 40, false),
            (16, 12, 2, true),
            (12, 16, 30, true),
            (1, 7, 30, false),
            (7, 1, 30, true),
        ] {
            let mask: Vec<bool> = (0..w * h).map(|_| next() % 100 < density).collect();
            let pixel = [0.7, 1.3];
            let d = distance_transform(|i| mask[i], w, h, pixel, wrap).unwrap();
            for (p, &got) in d.iter().enumerate() {
                let (px, py) = ((p % w) as f64, (p / w) as f64);
                let mut best = f64::INFINITY;
                for q in (0..w * h).filter(|&q| mask[q]) {
                    let (mut dx, mut dy) =
                        (((q % w) as f64 - px).abs(), ((q / w) as f64 - py).abs());
                    if wrap {
                        dx = dx.min(w as f64 - dx);
                        dy = dy.min(h as f64 - dy);
                    }
                    best = best.min((dx * pixel[0]).powi(2) + (dy * pixel[1]).powi(2));
                }
                let expected = best.sqrt() as f32;
                assert!(
                    (got - expected).abs() <= 1e-5 * expected.max(1.0) || got == expected,
                    "{w}×{h} wrap {wrap}, pixel {p}: {got} against {expected}"
                );
            }
        }
    }
}
