//! Probe: cost of a sparse Cholesky factor and solve of the intact linear K (k = 1, k_s = 0.001)
//! of a periodic triangular W×W lattice (unjittered directions), with faer.
use faer::prelude::*;
use faer::sparse::{SparseColMat, Triplet};
use faer::Side;
use std::time::Instant;

fn main() {
    let w: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(200);
    let h = w;
    let n = w * h;
    let id = |c: usize, r: usize| (r % h) * w + c % w;
    let mut springs = vec![];
    for r in 0..h {
        for c in 0..w {
            springs.push((id(c, r), id(c + 1, r)));
        }
        for c in 0..w {
            springs.push((id(c, r), id(c, r + 1)));
        }
        for c in 0..w {
            springs.push(if r % 2 == 0 { (id(c + 1, r), id(c, r + 1)) } else { (id(c, r), id(c + 1, r + 1)) });
        }
    }
    let pos = |p: usize| {
        let (c, r) = (p % w, p / w);
        ((c as f64) + if r % 2 == 1 { 0.5 } else { 0.0 }, r as f64 * 0.8660254037844386)
    };
    let (px, py) = (w as f64, h as f64 * 0.8660254037844386);
    let mi = |d: f64, p: f64| d - p * (d / p).round();
    let mut trip: Vec<Triplet<usize, usize, f64>> = vec![];
    let mut push = |i: usize, j: usize, v: f64| {
        if i >= j {
            trip.push(Triplet { row: i, col: j, val: v });
        }
    };
    for i in 0..2 * n {
        push(i, i, 0.001);
    }
    for &(a, b) in &springs {
        let (xa, ya) = pos(a);
        let (xb, yb) = pos(b);
        let (dx, dy) = (mi(xb - xa, px), mi(yb - ya, py));
        let l = (dx * dx + dy * dy).sqrt();
        let e = [dx / l, dy / l];
        for u in 0..2 {
            for v in 0..2 {
                let k = e[u] * e[v];
                push(2 * a + u, 2 * a + v, k);
                push(2 * b + u, 2 * b + v, k);
                push(2 * a + u, 2 * b + v, -k);
                push(2 * b + u, 2 * a + v, -k);
            }
        }
    }
    let t = Instant::now();
    let k = SparseColMat::<usize, f64>::try_new_from_triplets(2 * n, 2 * n, &trip).unwrap();
    let t_build = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let llt = k.sp_cholesky(Side::Lower).unwrap();
    let t_fact = t.elapsed().as_secs_f64();
    let mut rhs = Mat::<f64>::zeros(2 * n, 1);
    let (a, b) = springs[springs.len() / 2];
    rhs[(2 * b, 0)] = 1.0;
    rhs[(2 * a, 0)] = -1.0;
    let t = Instant::now();
    let reps = 20;
    let mut x = rhs.clone();
    for _ in 0..reps {
        x = llt.solve(&rhs);
    }
    let t_solve = t.elapsed().as_secs_f64() / reps as f64;
    let r = &k * &x - &rhs; // only lower part stored: residual check is indicative only
    let _ = r;
    println!("faer W={w} dofs={} nnz(lower K)={} build={t_build:.3}s factor={t_fact:.3}s solve={:.3}ms x[2b]={:.4}", 2 * n, k.compute_nnz(), 1e3 * t_solve, x[(2 * b, 0)]);
}
