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
    let mut d2 = filled(width * height, f64::INFINITY, "distance map")?;
    for (i, d) in d2.iter_mut().enumerate() {
        if feature(i) {
            *d = 0.0;
        }
    }
    let longest = width.max(height) * if wrap { 3 } else { 1 };
    let mut line = Line {
        f: filled(longest, 0.0, "distance scratch")?,
        out: filled(longest, 0.0, "distance scratch")?,
        v: filled(longest, 0usize, "distance scratch")?,
        z: filled(longest + 1, 0.0, "distance scratch")?,
    };
    for x in 0..width {
        line.transform(&mut d2, x, width, height, pixel[1], wrap);
    }
    for y in 0..height {
        line.transform(&mut d2, y * width, 1, width, pixel[0], wrap);
    }
    let mut out = filled(width * height, 0.0f32, "distance map")?;
    for (o, &d) in out.iter_mut().zip(&d2) {
        *o = d.sqrt() as f32;
    }
    Ok(out)
}

/// Scratch for the one-dimensional transform, sized once for the longest (wrapped) line.
struct Line {
    f: Vec<f64>,
    out: Vec<f64>,
    v: Vec<usize>,
    z: Vec<f64>,
}

impl Line {
    /// Transforms the `n` values of `d2` at `start, start + stride, …` in place: each becomes
    /// min over q of `d2[q] + (h·(p − q))²` (q over three copies of the line when wrapping).
    fn transform(
        &mut self,
        d2: &mut [f64],
        start: usize,
        stride: usize,
        n: usize,
        h: f64,
        wrap: bool,
    ) {
        let copies = if wrap { 3 } else { 1 };
        let len = n * copies;
        for i in 0..len {
            self.f[i] = d2[start + (i % n) * stride];
        }
        lower_envelope(
            &self.f[..len],
            &mut self.out[..len],
            &mut self.v,
            &mut self.z,
            h,
        );
        let offset = if wrap { n } else { 0 };
        for i in 0..n {
            d2[start + i * stride] = self.out[offset + i];
        }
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
