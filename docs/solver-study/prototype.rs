//! Prototype for issue 28: equilibrium-solver designs for the quasistatic mud preset.
//!
//! Linear (small-strain) model: K = Σ k·e eᵀ (initial directions) + k_s·I, load λ(t)·f1,
//! u = λ·u1, strain ε_b = λ·c_b/(1−λ) with c_b = 1 + e·(u1_b − u1_a)/ℓ0.
//! Breaking spring b adds the dipole t_b·B_bᵀ (t_b = k ℓ0 c_b) to the residual.
//!
//! Usage: proto28 <mode> <W> <seed> [params...]   (see main()).

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::time::Instant;

const KS: f64 = 0.001;
const K: f64 = 1.0;
const ALPHA: f64 = 0.9;
const S_RATE: f64 = 0.005;
const DT: f64 = 4.0;
const STEPS: usize = 300;
const HROW: f64 = 0.866_025_403_784_438_6;
const EBAR: f64 = 0.0525; // min(mean ε_T, (1−α)/α)
/// Width of the ring at a window's edge whose springs are not trusted until a global correction.
static mut DIRTY_RING: f64 = 0.0;
/// Local solves use the true residual in the window (not only the new dipole).
static mut TRUE_RESID: bool = false;
/// Force a global correction after this many local breaks (0: never).
static mut EVERY: usize = 0;
static NL_STEPS: std::sync::Mutex<Vec<u32>> = std::sync::Mutex::new(Vec::new());

pub struct Lat {
    pub w: usize,
    pub h: usize,
    pub n: usize,
    pub ns: usize,
    pub x0: Vec<f64>,
    pub y0: Vec<f64>,
    pub gx: Vec<f64>,
    pub gy: Vec<f64>,
    pub px: f64,
    pub py: f64,
    pub sa: Vec<u32>,
    pub sb: Vec<u32>,
    pub ex: Vec<f64>,
    pub ey: Vec<f64>,
    pub l0: Vec<f64>,
    pub et: Vec<f64>,
    pub adj_s: Vec<u32>,
    pub adj_o: Vec<u32>,
    pub l0mean: f64,
}

#[inline]
fn mi(d: f64, p: f64) -> f64 {
    d - p * (d / p).round()
}

impl Lat {
    pub fn new(w: usize, h: usize, jitter: f64, seed: u64) -> Lat {
        let n = w * h;
        let id = |c: usize, r: usize| ((r % h) * w + c % w) as u32;
        let (mut sa, mut sb) = (Vec::new(), Vec::new());
        for r in 0..h {
            for c in 0..w {
                sa.push(id(c, r));
                sb.push(id(c + 1, r));
            }
            for c in 0..w {
                sa.push(id(c, r));
                sb.push(id(c, r + 1));
            }
            for c in 0..w {
                if r % 2 == 0 {
                    sa.push(id(c + 1, r));
                    sb.push(id(c, r + 1));
                } else {
                    sa.push(id(c, r));
                    sb.push(id(c + 1, r + 1));
                }
            }
        }
        let ns = sa.len();
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let (mut x0, mut y0, mut gx, mut gy) = (vec![0.0; n], vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        for r in 0..h {
            let shift = if r % 2 == 1 { 0.5 } else { 0.0 };
            for c in 0..w {
                let p = r * w + c;
                gx[p] = c as f64 + shift;
                gy[p] = r as f64 * HROW;
                let rad = jitter * rng.random::<f64>().sqrt();
                let ang = std::f64::consts::TAU * rng.random::<f64>();
                x0[p] = gx[p] + rad * ang.cos();
                y0[p] = gy[p] + rad * ang.sin();
            }
        }
        let px = w as f64;
        let py = h as f64 * HROW;
        let mut rng2 = Pcg64Mcg::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
        let (mut ex, mut ey, mut l0, mut et) = (vec![0.0; ns], vec![0.0; ns], vec![0.0; ns], vec![0.0; ns]);
        for s in 0..ns {
            let (a, b) = (sa[s] as usize, sb[s] as usize);
            let dx = mi(x0[b] - x0[a], px);
            let dy = mi(y0[b] - y0[a], py);
            let l = (dx * dx + dy * dy).sqrt();
            ex[s] = dx / l;
            ey[s] = dy / l;
            l0[s] = l;
            et[s] = 0.05 + 0.005 * rng2.random::<f64>();
        }
        let mut cnt = vec![0usize; n];
        let mut adj_s = vec![0u32; 6 * n];
        let mut adj_o = vec![0u32; 6 * n];
        for s in 0..ns {
            let (a, b) = (sa[s] as usize, sb[s] as usize);
            adj_s[6 * a + cnt[a]] = s as u32;
            adj_o[6 * a + cnt[a]] = b as u32;
            cnt[a] += 1;
            adj_s[6 * b + cnt[b]] = s as u32;
            adj_o[6 * b + cnt[b]] = a as u32;
            cnt[b] += 1;
        }
        assert!(cnt.iter().all(|&c| c == 6));
        let l0mean = l0.iter().sum::<f64>() / ns as f64;
        Lat { w, h, n, ns, x0, y0, gx, gy, px, py, sa, sb, ex, ey, l0, et, adj_s, adj_o, l0mean }
    }

    fn lambda(step: usize) -> f64 {
        let r = ALPHA + (1.0 - ALPHA) * (-S_RATE * DT * step as f64).exp();
        1.0 - r
    }

    /// crate residual scale per λ: ‖r1‖·λ / scale = ρ
    fn scale(&self) -> f64 {
        K * self.l0mean * EBAR * (self.n as f64).sqrt()
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// q = K p over live springs (interleaved 2n vectors).
fn kmul(l: &Lat, alive: &[bool], p: &[f64], q: &mut [f64]) {
    for i in 0..2 * l.n {
        q[i] = KS * p[i];
    }
    for s in 0..l.ns {
        if !alive[s] {
            continue;
        }
        let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
        let (ex, ey) = (l.ex[s], l.ey[s]);
        let d = ex * (p[2 * b] - p[2 * a]) + ey * (p[2 * b + 1] - p[2 * a + 1]);
        let f = K * d;
        q[2 * b] += f * ex;
        q[2 * b + 1] += f * ey;
        q[2 * a] -= f * ex;
        q[2 * a + 1] -= f * ey;
    }
}

/// r = f1 − K u (live springs).
fn residual(l: &Lat, alive: &[bool], u: &[f64], r: &mut [f64]) {
    kmul(l, alive, u, r);
    for v in r.iter_mut() {
        *v = -*v;
    }
    for s in 0..l.ns {
        if !alive[s] {
            continue;
        }
        let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
        let t = K * l.l0[s];
        r[2 * b] -= t * l.ex[s];
        r[2 * b + 1] -= t * l.ey[s];
        r[2 * a] += t * l.ex[s];
        r[2 * a + 1] += t * l.ey[s];
    }
}

pub struct State {
    pub alive: Vec<bool>,
    pub u: Vec<f64>,
    pub c: Vec<f64>,
    pub dg: Vec<[f64; 3]>, // block diagonal xx, xy, yy
    pub broken: Vec<u32>,
    pub break_step: Vec<u32>,
    // work
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    d: Vec<f64>,
    pub cg_iters: u64,
    pub solves: u64,
}

impl State {
    fn new_empty() -> State {
        State { alive: vec![], u: vec![], c: vec![], dg: vec![], broken: vec![], break_step: vec![], r: vec![], z: vec![], p: vec![], q: vec![], d: vec![], cg_iters: 0, solves: 0 }
    }
    fn new(l: &Lat) -> State {
        let mut dg = vec![[KS, 0.0, KS]; l.n];
        for s in 0..l.ns {
            let (ex, ey) = (l.ex[s], l.ey[s]);
            for &p in &[l.sa[s] as usize, l.sb[s] as usize] {
                dg[p][0] += K * ex * ex;
                dg[p][1] += K * ex * ey;
                dg[p][2] += K * ey * ey;
            }
        }
        let z = vec![0.0; 2 * l.n];
        State {
            alive: vec![true; l.ns],
            u: z.clone(),
            c: vec![1.0; l.ns],
            dg,
            broken: vec![],
            break_step: vec![],
            r: z.clone(),
            z: z.clone(),
            p: z.clone(),
            q: z.clone(),
            d: z,
            cg_iters: 0,
            solves: 0,
        }
    }

    fn kill(&mut self, l: &Lat, s: usize, step: usize) {
        self.alive[s] = false;
        self.broken.push(s as u32);
        self.break_step.push(step as u32);
        let (ex, ey) = (l.ex[s], l.ey[s]);
        for &p in &[l.sa[s] as usize, l.sb[s] as usize] {
            self.dg[p][0] -= K * ex * ex;
            self.dg[p][1] -= K * ex * ey;
            self.dg[p][2] -= K * ey * ey;
        }
    }

    fn c_of(&self, l: &Lat, s: usize) -> f64 {
        let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
        1.0 + (l.ex[s] * (self.u[2 * b] - self.u[2 * a]) + l.ey[s] * (self.u[2 * b + 1] - self.u[2 * a + 1])) / l.l0[s]
    }

    fn all_c(&mut self, l: &Lat) {
        for s in 0..l.ns {
            self.c[s] = self.c_of(l, s);
        }
    }

    #[inline]
    fn prec(&self, r: &[f64], z: &mut [f64]) {
        for i in 0..self.dg.len() {
            let [a, b, c] = self.dg[i];
            let det = a * c - b * b;
            let (rx, ry) = (r[2 * i], r[2 * i + 1]);
            z[2 * i] = (c * rx - b * ry) / det;
            z[2 * i + 1] = (a * ry - b * rx) / det;
        }
    }

    /// Global block-Jacobi PCG: solve K d = r (self.r holds the residual on entry), until
    /// ‖r‖ ≤ abs_tol; u += d. Returns iterations.
    fn global_pcg(&mut self, l: &Lat, abs_tol: f64, max_it: usize) -> usize {
        let mut r = std::mem::take(&mut self.r);
        let mut z = std::mem::take(&mut self.z);
        let mut p = std::mem::take(&mut self.p);
        let mut q = std::mem::take(&mut self.q);
        let mut d = std::mem::take(&mut self.d);
        d.fill(0.0);
        let mut it = 0;
        if dot(&r, &r).sqrt() > abs_tol {
            self.prec(&r, &mut z);
            p.copy_from_slice(&z);
            let mut rz = dot(&r, &z);
            while it < max_it {
                it += 1;
                kmul(l, &self.alive, &p, &mut q);
                let a = rz / dot(&p, &q);
                for i in 0..d.len() {
                    d[i] += a * p[i];
                    r[i] -= a * q[i];
                }
                if dot(&r, &r).sqrt() <= abs_tol {
                    break;
                }
                self.prec(&r, &mut z);
                let rz2 = dot(&r, &z);
                let beta = rz2 / rz;
                rz = rz2;
                for i in 0..p.len() {
                    p[i] = z[i] + beta * p[i];
                }
            }
        }
        for i in 0..d.len() {
            self.u[i] += d[i];
        }
        self.r = r;
        self.z = z;
        self.p = p;
        self.q = q;
        self.d = d;
        self.cg_iters += it as u64;
        self.solves += 1;
        it
    }

    fn resid_norm(&mut self, l: &Lat) -> f64 {
        let mut r = std::mem::take(&mut self.r);
        residual(l, &self.alive, &self.u, &mut r);
        let n = dot(&r, &r).sqrt();
        self.r = r;
        n
    }
}

/// Max-tree over springs of key = c/ε_T (−∞ for dead).
struct Tree {
    m: usize,
    v: Vec<f64>,
    ix: Vec<u32>,
}

impl Tree {
    fn new(ns: usize) -> Tree {
        let m = ns.next_power_of_two();
        Tree { m, v: vec![f64::NEG_INFINITY; 2 * m], ix: vec![0; 2 * m] }
    }
    fn rebuild(&mut self, keys: impl Fn(usize) -> f64, ns: usize) {
        for s in 0..self.m {
            self.v[self.m + s] = if s < ns { keys(s) } else { f64::NEG_INFINITY };
            self.ix[self.m + s] = s as u32;
        }
        for p in (1..self.m).rev() {
            self.pull(p);
        }
    }
    #[inline]
    fn pull(&mut self, p: usize) {
        let (a, b) = (2 * p, 2 * p + 1);
        if self.v[a] >= self.v[b] {
            self.v[p] = self.v[a];
            self.ix[p] = self.ix[a];
        } else {
            self.v[p] = self.v[b];
            self.ix[p] = self.ix[b];
        }
    }
    #[inline]
    fn set(&mut self, s: usize, key: f64) {
        let mut p = s + self.m;
        self.v[p] = key;
        p /= 2;
        while p >= 1 {
            self.pull(p);
            p /= 2;
        }
    }
    fn top(&self) -> (f64, usize) {
        (self.v[1], self.ix[1] as usize)
    }
}

/// Window workspace for local solves.
struct Win {
    stamp: Vec<u32>,
    loc: Vec<u32>,
    cur: u32,
    pts: Vec<u32>,
    // per window point, up to 6 live slots: neighbour local idx (u32::MAX = outside), ex, ey
    nb: Vec<u32>,
    nex: Vec<f64>,
    ney: Vec<f64>,
    ncnt: Vec<u8>,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    d: Vec<f64>,
    dinv: Vec<[f64; 3]>,
    pub iters: u64,
    pub pts_total: u64,
    pub dirty: Vec<bool>,
    pub dirty_list: Vec<u32>,
}

impl Win {
    fn new(l: &Lat) -> Win {
        Win {
            stamp: vec![0; l.n],
            loc: vec![0; l.n],
            cur: 0,
            pts: Vec::with_capacity(l.n),
            nb: Vec::with_capacity(6 * l.n),
            nex: Vec::with_capacity(6 * l.n),
            ney: Vec::with_capacity(6 * l.n),
            ncnt: Vec::with_capacity(l.n),
            r: Vec::with_capacity(2 * l.n),
            z: Vec::with_capacity(2 * l.n),
            p: Vec::with_capacity(2 * l.n),
            q: Vec::with_capacity(2 * l.n),
            d: Vec::with_capacity(2 * l.n),
            dinv: Vec::with_capacity(l.n),
            iters: 0,
            pts_total: 0,
            dirty: vec![false; l.n],
            dirty_list: Vec::with_capacity(l.n),
        }
    }

    #[inline(never)]
    /// Collect points within radius rad (grid coordinates, min image) of spring s's midpoint.
    fn collect(&mut self, l: &Lat, s: usize, rad: f64) {
        self.cur += 1;
        self.pts.clear();
        let ring = unsafe { DIRTY_RING };
        let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
        let mx = l.gx[a] + 0.5 * mi(l.gx[b] - l.gx[a], l.px);
        let my = l.gy[a] + 0.5 * mi(l.gy[b] - l.gy[a], l.py);
        let r0 = (my / HROW).round() as i64;
        let c0 = mx.round() as i64;
        let rr = (rad / HROW).ceil() as i64 + 1;
        let cr = rad.ceil() as i64 + 1;
        let (w, h) = (l.w as i64, l.h as i64);
        let rr = rr.min(h / 2);
        let cr = cr.min(w / 2);
        for dr in -rr..=rr {
            let r = (r0 + dr).rem_euclid(h) as usize;
            for dc in -cr..=cr {
                let c = (c0 + dc).rem_euclid(w) as usize;
                let p = r * l.w + c;
                if self.stamp[p] == self.cur {
                    continue;
                }
                let dx = mi(l.gx[p] - mx, l.px);
                let dy = mi(l.gy[p] - my, l.py);
                let r2 = dx * dx + dy * dy;
                if r2 <= rad * rad {
                    if ring > 0.0 && r2 > (rad - ring) * (rad - ring) && !self.dirty[p] {
                        self.dirty[p] = true;
                        self.dirty_list.push(p as u32);
                    }
                    self.stamp[p] = self.cur;
                    self.loc[p] = self.pts.len() as u32;
                    self.pts.push(p as u32);
                }
            }
        }
        // ensure both ends are in (tiny radius)
        for &p in &[a, b] {
            if self.stamp[p] != self.cur {
                self.stamp[p] = self.cur;
                self.loc[p] = self.pts.len() as u32;
                self.pts.push(p as u32);
            }
        }
    }

    #[inline(never)]
    /// Solve K_ww δ = t·B_sᵀ with outside held; u += δ. Then update c and tree for springs touching the window.
    fn solve(&mut self, l: &Lat, st: &mut State, tree: &mut Tree, s: usize, t: f64, rel_tol: f64, max_it: usize) {
        let m = self.pts.len();
        self.pts_total += m as u64;
        self.nb.clear();
        self.nex.clear();
        self.ney.clear();
        self.ncnt.clear();
        self.dinv.clear();
        for &p in &self.pts {
            let p = p as usize;
            let mut cnt = 0u8;
            for k in 0..6 {
                let sp = l.adj_s[6 * p + k] as usize;
                if !st.alive[sp] {
                    continue;
                }
                let o = l.adj_o[6 * p + k] as usize;
                self.nb.push(if self.stamp[o] == self.cur { self.loc[o] } else { u32::MAX });
                self.nex.push(l.ex[sp]);
                self.ney.push(l.ey[sp]);
                cnt += 1;
            }
            // pad to 6 for fixed stride
            for _ in cnt..6 {
                self.nb.push(u32::MAX);
                self.nex.push(0.0);
                self.ney.push(0.0);
            }
            self.ncnt.push(cnt);
            let [a, b, c] = st.dg[p];
            let det = a * c - b * b;
            self.dinv.push([c / det, -b / det, a / det]);
        }
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q, &mut self.d] {
            v.clear();
            v.resize(2 * m, 0.0);
        }
        if unsafe { TRUE_RESID } {
            // r_i = Σ_live t_s e_ij − k_s u_i (t_s = k ℓ0 c_s): the true residual in the window
            for (i, &p) in self.pts.iter().enumerate() {
                let p = p as usize;
                let mut rx = -KS * st.u[2 * p];
                let mut ry = -KS * st.u[2 * p + 1];
                for k in 0..6 {
                    let sp = l.adj_s[6 * p + k] as usize;
                    if !st.alive[sp] {
                        continue;
                    }
                    let sg = if l.sa[sp] as usize == p { 1.0 } else { -1.0 };
                    let ts = K * l.l0[sp] * st.c[sp] * sg;
                    rx += ts * l.ex[sp];
                    ry += ts * l.ey[sp];
                }
                self.r[2 * i] = rx;
                self.r[2 * i + 1] = ry;
            }
        } else {
            let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
            let (la, lb) = (self.loc[a] as usize, self.loc[b] as usize);
            self.r[2 * lb] += t * l.ex[s];
            self.r[2 * lb + 1] += t * l.ey[s];
            self.r[2 * la] -= t * l.ex[s];
            self.r[2 * la + 1] -= t * l.ey[s];
        }
        let tol = rel_tol * dot(&self.r, &self.r).sqrt();
        let prec = |r: &[f64], z: &mut [f64], dinv: &[[f64; 3]]| {
            for i in 0..dinv.len() {
                let [a, b, c] = dinv[i];
                z[2 * i] = a * r[2 * i] + b * r[2 * i + 1];
                z[2 * i + 1] = b * r[2 * i] + c * r[2 * i + 1];
            }
        };
        prec(&self.r, &mut self.z, &self.dinv);
        self.p.copy_from_slice(&self.z);
        let mut rz = dot(&self.r, &self.z);
        let mut it = 0;
        while it < max_it {
            it += 1;
            // q = K_ww p
            for i in 0..m {
                let (pix, piy) = (self.p[2 * i], self.p[2 * i + 1]);
                let mut qx = KS * pix;
                let mut qy = KS * piy;
                for k in 0..6 {
                    let j = self.nb[6 * i + k];
                    let (ex, ey) = (self.nex[6 * i + k], self.ney[6 * i + k]);
                    let (pjx, pjy) = if j == u32::MAX { (0.0, 0.0) } else { (self.p[2 * j as usize], self.p[2 * j as usize + 1]) };
                    let dd = K * (ex * (pix - pjx) + ey * (piy - pjy));
                    qx += dd * ex;
                    qy += dd * ey;
                }
                self.q[2 * i] = qx;
                self.q[2 * i + 1] = qy;
            }
            let alpha = rz / dot(&self.p, &self.q);
            for i in 0..2 * m {
                self.d[i] += alpha * self.p[i];
                self.r[i] -= alpha * self.q[i];
            }
            if dot(&self.r, &self.r).sqrt() <= tol {
                break;
            }
            prec(&self.r, &mut self.z, &self.dinv);
            let rz2 = dot(&self.r, &self.z);
            let beta = rz2 / rz;
            rz = rz2;
            for i in 0..2 * m {
                self.p[i] = self.z[i] + beta * self.p[i];
            }
        }
        self.iters += it as u64;
        for (i, &p) in self.pts.iter().enumerate() {
            let p = p as usize;
            st.u[2 * p] += self.d[2 * i];
            st.u[2 * p + 1] += self.d[2 * i + 1];
        }
        for &p in &self.pts {
            let p = p as usize;
            for k in 0..6 {
                let sp = l.adj_s[6 * p + k] as usize;
                let o = l.adj_o[6 * p + k] as usize;
                // each spring once: from its a-end, or from this end when the other is outside
                if st.alive[sp] && (l.sa[sp] as usize == p || self.stamp[o] != self.cur) {
                    st.c[sp] = st.c_of(l, sp);
                    tree.set(sp, st.c[sp] / l.et[sp]);
                }
            }
        }
    }
}

#[derive(Clone, Copy, Debug)]
enum Method {
    /// global PCG per break to crate residual rho_tol
    Global { rho_tol: f64 },
    /// local window radius R, local rel tol, global correction when rho > rho_g
    Local { rad: f64, ltol: f64, rho_g: f64 },
}

pub struct RunOut {
    pub st: State,
    pub secs: f64,
    pub max_aval: usize,
    pub steps_with_breaks: usize,
    pub corrections: usize,
    pub corr_iters: u64,
    pub final_rho: f64,
    pub corr_secs: f64,
    pub win_iters: u64,
    pub win_pts: u64,
}

fn run(l: &Lat, m: Method) -> RunOut {
    let t0 = Instant::now();
    let mut st = State::new(l);
    let scale = l.scale();
    // initial solve of K u1 = f1 (tight)
    st.resid_norm(l);
    st.global_pcg(l, 1e-9 * scale, 100000);
    st.all_c(l);
    let mut tree = Tree::new(l.ns);
    tree.rebuild(|s| st.c[s] / l.et[s], l.ns);
    let mut win = Win::new(l);
    let mut max_aval = 0;
    let mut swb = 0;
    let mut corrections = 0;
    let mut corr_iters = 0u64;
    let mut corr_secs = 0.0;
    let mut dirty_corr = 0usize;
    let mut since_corr = 0usize;
    let stop: usize = std::env::var("STOP_STEP").ok().and_then(|v| v.parse().ok()).unwrap_or(STEPS);
    for step in 1..=stop {
        let lam = Lat::lambda(step);
        let theta = (1.0 - lam) / lam;
        let mut nb = 0usize;
        loop {
            let mut since = 0;
            loop {
                let (key, s) = match m {
                    Method::Global { .. } => {
                        let mut best = (f64::NEG_INFINITY, 0);
                        for s in 0..l.ns {
                            if st.alive[s] {
                                let k = st.c[s] / l.et[s];
                                if k > best.0 {
                                    best = (k, s);
                                }
                            }
                        }
                        best
                    }
                    Method::Local { .. } => tree.top(),
                };
                if key < theta {
                    break;
                }
                if let Method::Local { rho_g, .. } = m {
                    let every = unsafe { EVERY };
                    if win.dirty[l.sa[s] as usize] || win.dirty[l.sb[s] as usize] || (every > 0 && since_corr >= every) {
                        since_corr = 0;
                        dirty_corr += 1;
                        let tc = Instant::now();
                        st.resid_norm(l);
                        corr_iters += st.global_pcg(l, 0.1 * rho_g * scale / lam, 100000) as u64;
                        st.all_c(l);
                        tree.rebuild(|s| if st.alive[s] { st.c[s] / l.et[s] } else { f64::NEG_INFINITY }, l.ns);
                        for &p in &win.dirty_list {
                            win.dirty[p as usize] = false;
                        }
                        win.dirty_list.clear();
                        corr_secs += tc.elapsed().as_secs_f64();
                        continue;
                    }
                }
                let t = K * l.l0[s] * st.c[s];
                st.kill(l, s, step);
                nb += 1;
                since += 1;
                since_corr += 1;
                match m {
                    Method::Global { rho_tol } => {
                        st.resid_norm(l);
                        st.global_pcg(l, rho_tol * scale / lam, 100000);
                        st.all_c(l);
                    }
                    Method::Local { rad, ltol, .. } => {
                        tree.set(s, f64::NEG_INFINITY);
                        win.collect(l, s, rad);
                        win.solve(l, &mut st, &mut tree, s, t, ltol, 100000);
                    }
                }
            }
            if let Method::Local { rho_g, .. } = m {
                if since > 0 {
                    let rn = st.resid_norm(l);
                    if lam * rn / scale > rho_g {
                        corrections += 1;
                        let tc = Instant::now();
                        corr_iters += st.global_pcg(l, 0.1 * rho_g * scale / lam, 100000) as u64;
                        st.all_c(l);
                        tree.rebuild(|s| if st.alive[s] { st.c[s] / l.et[s] } else { f64::NEG_INFINITY }, l.ns);
                        for &p in &win.dirty_list {
                            win.dirty[p as usize] = false;
                        }
                        win.dirty_list.clear();
                        corr_secs += tc.elapsed().as_secs_f64();
                        continue;
                    }
                }
            }
            break;
        }
        if nb > 0 {
            swb += 1;
        }
        max_aval = max_aval.max(nb);
    }
    let secs = t0.elapsed().as_secs_f64();
    let lam = Lat::lambda(stop);
    let final_rho = lam * st.resid_norm(l) / scale;
    RunOut { st, secs, max_aval, steps_with_breaks: swb, corrections: corrections + 1000000 * dirty_corr, corr_iters, final_rho, corr_secs, win_iters: win.iters, win_pts: win.pts_total }
}

/// Number of connected components of points via live springs, and those with ≥ 10 points.
fn fragments(l: &Lat, alive: &[bool]) -> (usize, usize) {
    let mut par: Vec<u32> = (0..l.n as u32).collect();
    fn find(par: &mut [u32], mut x: u32) -> u32 {
        while par[x as usize] != x {
            par[x as usize] = par[par[x as usize] as usize];
            x = par[x as usize];
        }
        x
    }
    for s in 0..l.ns {
        if alive[s] {
            let (a, b) = (find(&mut par, l.sa[s]), find(&mut par, l.sb[s]));
            if a != b {
                par[a as usize] = b;
            }
        }
    }
    let mut size = vec![0usize; l.n];
    for p in 0..l.n {
        let r = find(&mut par, p as u32);
        size[r as usize] += 1;
    }
    let all = size.iter().filter(|&&s| s > 0).count();
    let big = size.iter().filter(|&&s| s >= 10).count();
    (all, big)
}

/// Share of A's broken springs also broken in B; and share with a B-broken spring within 2 hops.
fn similarity(l: &Lat, a: &[bool], b: &[bool]) -> (f64, f64, f64) {
    let na = a.iter().filter(|&&x| !x).count();
    let nb = b.iter().filter(|&&x| !x).count();
    let both = (0..l.ns).filter(|&s| !a[s] && !b[s]).count();
    // points at distance ≤ 2 hops from ends of B-broken springs
    let mut near = vec![0u8; l.n];
    for s in 0..l.ns {
        if !b[s] {
            near[l.sa[s] as usize] = 1;
            near[l.sb[s] as usize] = 1;
        }
    }
    for pass in 1..=2u8 {
        let prev = near.clone();
        for p in 0..l.n {
            if prev[p] == pass {
                for k in 0..6 {
                    let o = l.adj_o[6 * p + k] as usize;
                    if near[o] == 0 {
                        near[o] = pass + 1;
                    }
                }
            }
        }
    }
    let close = (0..l.ns).filter(|&s| !a[s] && (near[l.sa[s] as usize] > 0 || near[l.sb[s] as usize] > 0)).count();
    let union = na + nb - both;
    (both as f64 / na.max(1) as f64, both as f64 / union.max(1) as f64, close as f64 / na.max(1) as f64)
}

// ---------------------------------------------------------------- nonlinear

/// Nonlinear (geometric) energy/gradient at positions x (interleaved), rest L = ℓ0·(1−λ).
fn nl_grad(l: &Lat, alive: &[bool], lam: f64, x: &[f64], g: &mut [f64]) -> f64 {
    let mut e = 0.0;
    for p in 0..l.n {
        let dx = x[2 * p] - l.x0[p];
        let dy = x[2 * p + 1] - l.y0[p];
        g[2 * p] = KS * dx;
        g[2 * p + 1] = KS * dy;
        e += 0.5 * KS * (dx * dx + dy * dy);
    }
    for s in 0..l.ns {
        if !alive[s] {
            continue;
        }
        let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
        let dx = mi(x[2 * b] - x[2 * a], l.px);
        let dy = mi(x[2 * b + 1] - x[2 * a + 1], l.py);
        let len = (dx * dx + dy * dy).sqrt();
        let st = len - l.l0[s] * (1.0 - lam);
        e += 0.5 * K * st * st;
        let f = K * st / len;
        g[2 * b] += f * dx;
        g[2 * b + 1] += f * dy;
        g[2 * a] -= f * dx;
        g[2 * a + 1] -= f * dy;
    }
    e
}

fn nl_strain(l: &Lat, lam: f64, x: &[f64], s: usize) -> f64 {
    let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
    let dx = mi(x[2 * b] - x[2 * a], l.px);
    let dy = mi(x[2 * b + 1] - x[2 * a + 1], l.py);
    let rest = l.l0[s] * (1.0 - lam);
    ((dx * dx + dy * dy).sqrt() - rest) / rest
}

struct Nl {
    g: Vec<f64>,
    gt: Vec<f64>,
    xt: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    sdir: Vec<f64>,
    ka: Vec<f64>,
    kp: Vec<f64>,
    dx: Vec<f64>,
    dy: Vec<f64>,
    dg: Vec<[f64; 3]>,
    newton: u64,
    cg: u64,
}

impl Nl {
    fn new(l: &Lat) -> Nl {
        let z = vec![0.0; 2 * l.n];
        Nl {
            g: z.clone(),
            gt: z.clone(),
            xt: z.clone(),
            r: z.clone(),
            z: z.clone(),
            p: z.clone(),
            q: z.clone(),
            sdir: z,
            ka: vec![0.0; l.ns],
            kp: vec![0.0; l.ns],
            dx: vec![0.0; l.ns],
            dy: vec![0.0; l.ns],
            dg: vec![[0.0; 3]; l.n],
            newton: 0,
            cg: 0,
        }
    }

    /// Newton–PCG relaxation to ‖g‖ ≤ rho_tol·scale (crate residual).
    fn relax(&mut self, l: &Lat, alive: &[bool], lam: f64, x: &mut [f64], rho_tol: f64) -> f64 {
        let scale = l.scale();
        let mut e = nl_grad(l, alive, lam, x, &mut self.g);
        let mut gn = dot(&self.g, &self.g).sqrt();
        for _ in 0..100 {
            if gn / scale <= rho_tol {
                break;
            }
            self.newton += 1;
            // tangent
            for p in 0..l.n {
                self.dg[p] = [KS, 0.0, KS];
            }
            for s in 0..l.ns {
                self.ka[s] = 0.0;
                if !alive[s] {
                    continue;
                }
                let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
                let dx = mi(x[2 * b] - x[2 * a], l.px);
                let dy = mi(x[2 * b + 1] - x[2 * a + 1], l.py);
                let len = (dx * dx + dy * dy).sqrt();
                let (ex, ey) = (dx / len, dy / len);
                let kp = K * (1.0 - l.l0[s] * (1.0 - lam) / len).max(0.0);
                self.ka[s] = K;
                self.kp[s] = kp;
                self.dx[s] = ex;
                self.dy[s] = ey;
                let d = [K * ex * ex + kp * (1.0 - ex * ex), (K - kp) * ex * ey, K * ey * ey + kp * (1.0 - ey * ey)];
                for &pt in &[a, b] {
                    for j in 0..3 {
                        self.dg[pt][j] += d[j];
                    }
                }
            }
            // PCG H s = −g
            let eta = (0.3 * rho_tol * scale / gn).clamp(1e-6, 0.1);
            let tol = eta * gn;
            for i in 0..2 * l.n {
                self.sdir[i] = 0.0;
                self.r[i] = -self.g[i];
            }
            let prec = |r: &[f64], z: &mut [f64], dg: &[[f64; 3]]| {
                for i in 0..dg.len() {
                    let [a, b, c] = dg[i];
                    let det = a * c - b * b;
                    z[2 * i] = (c * r[2 * i] - b * r[2 * i + 1]) / det;
                    z[2 * i + 1] = (a * r[2 * i + 1] - b * r[2 * i]) / det;
                }
            };
            prec(&self.r, &mut self.z, &self.dg);
            self.p.copy_from_slice(&self.z);
            let mut rz = dot(&self.r, &self.z);
            for _ in 0..100000 {
                self.cg += 1;
                for i in 0..2 * l.n {
                    self.q[i] = KS * self.p[i];
                }
                for s in 0..l.ns {
                    if self.ka[s] == 0.0 {
                        continue;
                    }
                    let (a, b) = (l.sa[s] as usize, l.sb[s] as usize);
                    let (ex, ey) = (self.dx[s], self.dy[s]);
                    let vx = self.p[2 * b] - self.p[2 * a];
                    let vy = self.p[2 * b + 1] - self.p[2 * a + 1];
                    let al = ex * vx + ey * vy;
                    let fx = self.ka[s] * al * ex + self.kp[s] * (vx - al * ex);
                    let fy = self.ka[s] * al * ey + self.kp[s] * (vy - al * ey);
                    self.q[2 * b] += fx;
                    self.q[2 * b + 1] += fy;
                    self.q[2 * a] -= fx;
                    self.q[2 * a + 1] -= fy;
                }
                let a = rz / dot(&self.p, &self.q);
                for i in 0..2 * l.n {
                    self.sdir[i] += a * self.p[i];
                    self.r[i] -= a * self.q[i];
                }
                if dot(&self.r, &self.r).sqrt() <= tol {
                    break;
                }
                prec(&self.r, &mut self.z, &self.dg);
                let rz2 = dot(&self.r, &self.z);
                let beta = rz2 / rz;
                rz = rz2;
                for i in 0..2 * l.n {
                    self.p[i] = self.z[i] + beta * self.p[i];
                }
            }
            let mut step = 1.0;
            let mut ok = false;
            for _ in 0..30 {
                for i in 0..2 * l.n {
                    self.xt[i] = x[i] + step * self.sdir[i];
                }
                let et = nl_grad(l, alive, lam, &self.xt, &mut self.gt);
                let gt = dot(&self.gt, &self.gt).sqrt();
                if et <= e + 1e-12 * e.abs() || gt < gn {
                    x.copy_from_slice(&self.xt);
                    std::mem::swap(&mut self.g, &mut self.gt);
                    e = et;
                    gn = gt;
                    ok = true;
                    break;
                }
                step *= 0.5;
            }
            if !ok {
                break;
            }
        }
        gn / scale
    }
}


/// Nonlinear local method: per break a Newton relaxation of a window (outside held), per step a
/// scaled predictor and a global Newton correction when the crate residual exceeds rho_g.
struct NlWin {
    g: Vec<f64>,
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    d: Vec<f64>,
    dinv: Vec<[f64; 3]>,
    nb: Vec<u32>,
    sx: Vec<f64>,
    sy: Vec<f64>,
    ka: Vec<f64>,
    kp: Vec<f64>,
    newton: u64,
    cg: u64,
}

fn nl_point_grad(l: &Lat, alive: &[bool], lam: f64, x: &[f64], p: usize) -> (f64, f64) {
    let mut gx = KS * (x[2 * p] - l.x0[p]);
    let mut gy = KS * (x[2 * p + 1] - l.y0[p]);
    for k in 0..6 {
        let sp = l.adj_s[6 * p + k] as usize;
        if !alive[sp] {
            continue;
        }
        let o = l.adj_o[6 * p + k] as usize;
        let dx = mi(x[2 * p] - x[2 * o], l.px);
        let dy = mi(x[2 * p + 1] - x[2 * o + 1], l.py);
        let len = (dx * dx + dy * dy).sqrt();
        let f = K * (len - l.l0[sp] * (1.0 - lam)) / len;
        gx += f * dx;
        gy += f * dy;
    }
    (gx, gy)
}

impl NlWin {
    fn new() -> NlWin {
        NlWin { g: vec![], r: vec![], z: vec![], p: vec![], q: vec![], d: vec![], dinv: vec![], nb: vec![], sx: vec![], sy: vec![], ka: vec![], kp: vec![], newton: 0, cg: 0 }
    }

    /// Newton on the window's points; returns final window gradient norm.
    #[inline(never)]
    fn relax(&mut self, l: &Lat, win: &Win, alive: &[bool], lam: f64, x: &mut [f64], tol_abs: f64) -> f64 {
        let m = win.pts.len();
        for v in [&mut self.g, &mut self.r, &mut self.z, &mut self.p, &mut self.q, &mut self.d] {
            v.clear();
            v.resize(2 * m, 0.0);
        }
        let grad = |g: &mut [f64], x: &[f64]| {
            for (i, &p) in win.pts.iter().enumerate() {
                let (gx, gy) = nl_point_grad(l, alive, lam, x, p as usize);
                g[2 * i] = gx;
                g[2 * i + 1] = gy;
            }
        };
        grad(&mut self.g, x);
        let mut gn = dot(&self.g, &self.g).sqrt();
        for _ in 0..10 {
            if gn <= tol_abs {
                break;
            }
            self.newton += 1;
            // tangent slots
            self.nb.clear();
            self.sx.clear();
            self.sy.clear();
            self.ka.clear();
            self.kp.clear();
            self.dinv.clear();
            for &p in &win.pts {
                let p = p as usize;
                let mut dg = [KS, 0.0, KS];
                for k in 0..6 {
                    let sp = l.adj_s[6 * p + k] as usize;
                    let o = l.adj_o[6 * p + k] as usize;
                    if !alive[sp] {
                        self.nb.push(u32::MAX);
                        self.sx.push(0.0);
                        self.sy.push(0.0);
                        self.ka.push(0.0);
                        self.kp.push(0.0);
                        continue;
                    }
                    let dx = mi(x[2 * p] - x[2 * o], l.px);
                    let dy = mi(x[2 * p + 1] - x[2 * o + 1], l.py);
                    let len = (dx * dx + dy * dy).sqrt();
                    let (ex, ey) = (dx / len, dy / len);
                    let kp = K * (1.0 - l.l0[sp] * (1.0 - lam) / len).max(0.0);
                    self.nb.push(if win.stamp[o] == win.cur { win.loc[o] } else { u32::MAX });
                    self.sx.push(ex);
                    self.sy.push(ey);
                    self.ka.push(K);
                    self.kp.push(kp);
                    dg[0] += K * ex * ex + kp * (1.0 - ex * ex);
                    dg[1] += (K - kp) * ex * ey;
                    dg[2] += K * ey * ey + kp * (1.0 - ey * ey);
                }
                let det = dg[0] * dg[2] - dg[1] * dg[1];
                self.dinv.push([dg[2] / det, -dg[1] / det, dg[0] / det]);
            }
            // CG: H d = −g
            for i in 0..2 * m {
                self.d[i] = 0.0;
                self.r[i] = -self.g[i];
            }
            let prec = |r: &[f64], z: &mut [f64], dinv: &[[f64; 3]]| {
                for i in 0..dinv.len() {
                    let [a, b, c] = dinv[i];
                    z[2 * i] = a * r[2 * i] + b * r[2 * i + 1];
                    z[2 * i + 1] = b * r[2 * i] + c * r[2 * i + 1];
                }
            };
            prec(&self.r, &mut self.z, &self.dinv);
            self.p.copy_from_slice(&self.z);
            let mut rz = dot(&self.r, &self.z);
            let tol = (0.3 * tol_abs).max(1e-2 * gn);
            for _ in 0..10000 {
                self.cg += 1;
                for i in 0..m {
                    let (pix, piy) = (self.p[2 * i], self.p[2 * i + 1]);
                    let mut qx = KS * pix;
                    let mut qy = KS * piy;
                    for k in 0..6 {
                        let sl = 6 * i + k;
                        let ka = self.ka[sl];
                        if ka == 0.0 {
                            continue;
                        }
                        let j = self.nb[sl];
                        let (pjx, pjy) = if j == u32::MAX { (0.0, 0.0) } else { (self.p[2 * j as usize], self.p[2 * j as usize + 1]) };
                        let (vx, vy) = (pix - pjx, piy - pjy);
                        let (ex, ey) = (self.sx[sl], self.sy[sl]);
                        let al = ex * vx + ey * vy;
                        let kp = self.kp[sl];
                        qx += ka * al * ex + kp * (vx - al * ex);
                        qy += ka * al * ey + kp * (vy - al * ey);
                    }
                    self.q[2 * i] = qx;
                    self.q[2 * i + 1] = qy;
                }
                let a = rz / dot(&self.p, &self.q);
                for i in 0..2 * m {
                    self.d[i] += a * self.p[i];
                    self.r[i] -= a * self.q[i];
                }
                if dot(&self.r, &self.r).sqrt() <= tol {
                    break;
                }
                prec(&self.r, &mut self.z, &self.dinv);
                let rz2 = dot(&self.r, &self.z);
                let beta = rz2 / rz;
                rz = rz2;
                for i in 0..2 * m {
                    self.p[i] = self.z[i] + beta * self.p[i];
                }
            }
            // step with backtracking on the window gradient norm
            let mut step = 1.0;
            let mut ok = false;
            for _ in 0..12 {
                for (i, &p) in win.pts.iter().enumerate() {
                    let p = p as usize;
                    x[2 * p] += step * self.d[2 * i];
                    x[2 * p + 1] += step * self.d[2 * i + 1];
                }
                grad(&mut self.r, x);
                let gt = dot(&self.r, &self.r).sqrt();
                if gt < gn {
                    std::mem::swap(&mut self.g, &mut self.r);
                    gn = gt;
                    ok = true;
                    break;
                }
                for (i, &p) in win.pts.iter().enumerate() {
                    let p = p as usize;
                    x[2 * p] -= step * self.d[2 * i];
                    x[2 * p + 1] -= step * self.d[2 * i + 1];
                }
                step *= 0.5;
            }
            if !ok {
                break;
            }
        }
        gn
    }
}

/// Nonlinear local candidate. Returns (alive, broken, secs, global newton, global cg, win newton, win cg, corrections).
fn run_nl_local(l: &Lat, rad: f64, ltol: f64, rho_g: f64, predict_mode: u32, every: usize) -> (Vec<bool>, Vec<u32>, f64, Nl, NlWin, usize, f64) {
    let t0 = Instant::now();
    let predict = predict_mode > 0;
    let mut alive = vec![true; l.ns];
    let mut broken = vec![];
    let mut x = vec![0.0; 2 * l.n];
    for p in 0..l.n {
        x[2 * p] = l.x0[p];
        x[2 * p + 1] = l.y0[p];
    }
    let mut nl = Nl::new(l);
    let mut nw = NlWin::new();
    let mut win = Win::new(l);
    let mut tree = Tree::new(l.ns);
    let scale = l.scale();
    let mut corrections = 0;
    let mut corr_secs = 0.0;
    let mut lam_prev = 0.0;
    let mut lam_pp = 0.0;
    let mut x_prev = x.clone();
    let mut secant_ok = false;
    let mut nbreak_step = 0usize;
    let mut pred_rho_sum = 0.0;
    for step in 1..=STEPS {
        let lam = Lat::lambda(step);
        let secant = predict_mode == 2 && secant_ok && nbreak_step == 0;
        if secant {
            // x_n + (λ_{n+1} − λ_n)/(λ_n − λ_{n−1})·(x_n − x_{n−1})
            let f = (lam - lam_prev) / (lam_prev - lam_pp);
            for i in 0..2 * l.n {
                let xi = x[i];
                x[i] = xi + f * (xi - x_prev[i]);
                x_prev[i] = xi;
            }
        } else {
            x_prev.copy_from_slice(&x);
            if predict && lam_prev > 0.0 {
                let f = lam / lam_prev;
                for p in 0..l.n {
                    x[2 * p] = l.x0[p] + f * (x[2 * p] - l.x0[p]);
                    x[2 * p + 1] = l.y0[p] + f * (x[2 * p + 1] - l.y0[p]);
                }
            }
        }
        secant_ok = lam_prev > 0.0;
        lam_pp = lam_prev;
        lam_prev = lam;
        let nb0 = broken.len();
        {
            let mut g = std::mem::take(&mut nl.g);
            nl_grad(l, &alive, lam, &x, &mut g);
            pred_rho_sum += dot(&g, &g).sqrt() / scale;
            nl.g = g;
        }
        loop {
            let tc = Instant::now();
            let before = nl.newton;
            nl.relax(l, &alive, lam, &mut x, rho_g);
            if nl.newton > before {
                corrections += 1;
            }
            tree.rebuild(|s| if alive[s] { nl_strain(l, lam, &x, s) / l.et[s] } else { f64::NEG_INFINITY }, l.ns);
            corr_secs += tc.elapsed().as_secs_f64();
            let mut any = false;
            let mut cnt = 0usize;
            loop {
                let (key, s) = tree.top();
                if key < 1.0 || (every > 0 && cnt >= every) {
                    break;
                }
                cnt += 1;
                any = true;
                alive[s] = false;
                broken.push(s as u32);
                tree.set(s, f64::NEG_INFINITY);
                win.collect(l, s, rad);
                nw.relax(l, &win, &alive, lam, &mut x, ltol * K * l.l0mean * EBAR * (win.pts.len() as f64).sqrt());
                for &p in &win.pts {
                    let p = p as usize;
                    for k in 0..6 {
                        let sp = l.adj_s[6 * p + k] as usize;
                        let o = l.adj_o[6 * p + k] as usize;
                        if alive[sp] && (l.sa[sp] as usize == p || win.stamp[o] != win.cur) {
                            tree.set(sp, nl_strain(l, lam, &x, sp) / l.et[sp]);
                        }
                    }
                }
            }
            if !any {
                break;
            }
            // after an avalanche: global check (loop relaxes, rebuilds, continues if needed)
            let mut g = std::mem::take(&mut nl.g);
            nl_grad(l, &alive, lam, &x, &mut g);
            let rho = dot(&g, &g).sqrt() / scale;
            nl.g = g;
            if rho <= rho_g && !(every > 0 && cnt >= every) {
                break;
            }
        }
        nbreak_step = broken.len() - nb0;
    }
    println!("   mean predictor rho = {:.2e}", pred_rho_sum / STEPS as f64);
    let _ = scale;
    (alive, broken, t0.elapsed().as_secs_f64(), nl, nw, corrections, corr_secs)
}

/// Nonlinear reference: relax, break the most overstrained, relax again (global Newton–PCG).
fn run_nonlinear(l: &Lat, rho_tol: f64) -> (Vec<bool>, Vec<u32>, f64, Nl, Vec<f64>) {
    let t0 = Instant::now();
    let mut alive = vec![true; l.ns];
    let mut broken = vec![];
    let mut x = vec![0.0; 2 * l.n];
    for p in 0..l.n {
        x[2 * p] = l.x0[p];
        x[2 * p + 1] = l.y0[p];
    }
    let mut nl = Nl::new(l);
    for step in 1..=STEPS {
        let lam = Lat::lambda(step);
        loop {
            nl.relax(l, &alive, lam, &mut x, rho_tol);
            let mut best = (1.0, usize::MAX);
            for s in 0..l.ns {
                if alive[s] {
                    let k = nl_strain(l, lam, &x, s) / l.et[s];
                    if k >= best.0 {
                        if best.1 == usize::MAX || k > best.0 {
                            best = (k, s);
                        }
                    }
                }
            }
            if best.1 == usize::MAX {
                break;
            }
            alive[best.1] = false;
            broken.push(best.1 as u32);
            NL_STEPS.lock().unwrap().push(step as u32);
        }
    }
    (alive, broken, t0.elapsed().as_secs_f64(), nl, x)
}

/// Clusters of broken springs joined through shared points (crack count), and those with ≥ 10 springs.
fn cracks(l: &Lat, alive: &[bool]) -> (usize, usize) {
    let mut par: Vec<u32> = (0..l.n as u32).collect();
    fn find(par: &mut [u32], mut x: u32) -> u32 {
        while par[x as usize] != x {
            par[x as usize] = par[par[x as usize] as usize];
            x = par[x as usize];
        }
        x
    }
    for s in 0..l.ns {
        if !alive[s] {
            let (a, b) = (find(&mut par, l.sa[s]), find(&mut par, l.sb[s]));
            if a != b {
                par[a as usize] = b;
            }
        }
    }
    let mut size = vec![0usize; l.n];
    for s in 0..l.ns {
        if !alive[s] {
            let r = find(&mut par, l.sa[s]);
            size[r as usize] += 1;
        }
    }
    (size.iter().filter(|&&s| s > 0).count(), size.iter().filter(|&&s| s >= 10).count())
}

fn describe(tag: &str, l: &Lat, o: &RunOut) {
    let nb = o.st.broken.len();
    let (fr, big) = fragments(l, &o.st.alive);
    let (cr, cr10) = cracks(l, &o.st.alive);
    print!("cracks={cr} cracks10={cr10} ");
    println!(
        "{tag} W={} seed? breaks={} frac={:.4} frags={} frags10={} max_aval={} steps_w_breaks={} time={:.3}s per_break={:.3}ms solves={} cg_iters={} corr={} corr_iters={} corr_time={:.3}s win_iters/break={:.1} win_pts/break={:.0} final_rho={:.2e}",
        l.w,
        nb,
        nb as f64 / l.ns as f64,
        fr,
        big,
        o.max_aval,
        o.steps_with_breaks,
        o.secs,
        1e3 * o.secs / nb.max(1) as f64,
        o.st.solves,
        o.st.cg_iters,
        o.corrections,
        o.corr_iters,
        o.corr_secs,
        o.win_iters as f64 / nb.max(1) as f64,
        o.win_pts as f64 / nb.max(1) as f64,
        o.final_rho
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mode = args.get(1).map(|s| s.as_str()).unwrap_or("help");
    let w: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(64);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let f = |i: usize, d: f64| args.get(i).and_then(|s| s.parse().ok()).unwrap_or(d);
    let l = Lat::new(w, w, 0.1, seed);
    println!("# mode={mode} W={w} seed={seed} n={} springs={}", l.n, l.ns);
    match mode {
        // ref <W> <seed> <rho_tol>
        "ref" => {
            let o = run(&l, Method::Global { rho_tol: f(4, 1e-6) });
            describe("ref", &l, &o);
            aval_hist(&o.st);
        }
        // lcfg <W> <seed> cfg...: linear local configs without a reference
        "lcfg" => {
            for cfg in &args[4..] {
                let v: Vec<f64> = cfg.split(':').map(|x| x.parse().unwrap()).collect();
                unsafe { DIRTY_RING = if v.len() > 3 { v[3] } else { 0.0 } };
                unsafe { TRUE_RESID = v.len() > 4 && v[4] > 0.0 };
                unsafe { EVERY = if v.len() > 5 { v[5] as usize } else { 0 } };
                let o = run(&l, Method::Local { rad: v[0], ltol: v[1], rho_g: v[2] });
                describe(cfg, &l, &o);
            }
        }
        // local <W> <seed> <R> <ltol> <rho_g>
        "local" => {
            let o = run(&l, Method::Local { rad: f(4, 16.0), ltol: f(5, 1e-3), rho_g: f(6, 1e-3) });
            describe("local", &l, &o);
        }
        // cmp <W> <seed> <ref_rho> then a list of local configs R:ltol:rho_g ...
        "cmp" => {
            let r = run(&l, Method::Global { rho_tol: f(4, 1e-6) });
            describe(&format!("ref(rho={:.0e})", f(4, 1e-6)), &l, &r);
            aval_hist(&r.st);
            for cfg in &args[5..] {
                let m = if let Some(rest) = cfg.strip_prefix("g:") {
                    Method::Global { rho_tol: rest.parse().unwrap() }
                } else {
                    let v: Vec<f64> = cfg.split(':').map(|x| x.parse().unwrap()).collect();
                    unsafe { DIRTY_RING = if v.len() > 3 { v[3] } else { 0.0 } };
                    unsafe { TRUE_RESID = v.len() > 4 && v[4] > 0.0 };
                    unsafe { EVERY = if v.len() > 5 { v[5] as usize } else { 0 } };
                    Method::Local { rad: v[0], ltol: v[1], rho_g: v[2] }
                };
                let o = run(&l, m);
                describe(&format!("{cfg}"), &l, &o);
                let (common, jac, near) = similarity(&l, &o.st.alive, &r.st.alive);
                let ratio = r.secs / o.secs;
                println!(
                    "   vs ref: common={:.3} jaccard={:.3} near2={:.3} breaks_ratio={:.3} speedup={:.1}x",
                    common,
                    jac,
                    near,
                    o.st.broken.len() as f64 / r.st.broken.len() as f64,
                    ratio
                );
            }
        }
        // nlcheck <W> <seed> <R> <ltol> <rho_g>: linear local run, then nonlinear equilibrium of its final state
        "nlcheck" => {
            let o = run(&l, Method::Local { rad: f(4, 16.0), ltol: f(5, 1e-3), rho_g: f(6, 1e-3) });
            describe("local", &l, &o);
            // intact state at the first-break step, then the final cracked state
            let mut st0 = State::new(&l);
            st0.resid_norm(&l);
            st0.global_pcg(&l, 1e-10 * l.scale(), 100000);
            let stop: usize = std::env::var("STOP_STEP").ok().and_then(|v| v.parse().ok()).unwrap_or(STEPS);
            for &(step, intact) in &[(19usize, true), (stop, false)] {
                let lam = Lat::lambda(step);
                let o = if intact { RunOut { st: std::mem::replace(&mut st0, State::new(&l)), ..o_dummy(&l) } } else { o_clone(&o) };
                let mut x = vec![0.0; 2 * l.n];
                for p in 0..l.n {
                    x[2 * p] = l.x0[p] + lam * o.st.u[2 * p];
                    x[2 * p + 1] = l.y0[p] + lam * o.st.u[2 * p + 1];
                }
                let mut nl = Nl::new(&l);
                let t = Instant::now();
                let rho = nl.relax(&l, &o.st.alive, lam, &mut x, 1e-8);
                let (mut mx, mut sum, mut cnt, mut over_l, mut over_n) = (0.0f64, 0.0, 0usize, 0, 0);
                let mut st2 = State::new(&l);
                st2.u.copy_from_slice(&o.st.u);
                for s in 0..l.ns {
                    if !o.st.alive[s] {
                        continue;
                    }
                    let el = lam * st2.c_of(&l, s) / (1.0 - lam);
                    let en = nl_strain(&l, lam, &x, s);
                    let d = (el - en).abs() / l.et[s];
                    mx = mx.max(d);
                    sum += d;
                    cnt += 1;
                    if el >= l.et[s] * 0.98 {
                        over_l += 1;
                    }
                    if en >= l.et[s] * 0.98 {
                        over_n += 1;
                    }
                }
                let mut umax_l = 0.0f64;
                let mut umax_n = 0.0f64;
                let mut rms_l = 0.0;
                let mut rms_n = 0.0;
                for p in 0..l.n {
                    let ul = lam * (o.st.u[2 * p].powi(2) + o.st.u[2 * p + 1].powi(2)).sqrt();
                    let un = (mi(x[2 * p] - l.x0[p], l.px).powi(2) + mi(x[2 * p + 1] - l.y0[p], l.py).powi(2)).sqrt();
                    umax_l = umax_l.max(ul);
                    umax_n = umax_n.max(un);
                    rms_l += ul * ul;
                    rms_n += un * un;
                }
                let (mut ml, mut mn) = (0.0f64, 0.0f64);
                for s in 0..l.ns {
                    if o.st.alive[s] {
                        ml += lam * st2.c_of(&l, s) / (1.0 - lam);
                        mn += nl_strain(&l, lam, &x, s);
                    }
                }
                println!("   |u| max/rms linear {umax_l:.3}/{:.3} nonlinear {umax_n:.3}/{:.3}; mean strain linear {:.4} nonlinear {:.4}", (rms_l / l.n as f64).sqrt(), (rms_n / l.n as f64).sqrt(), ml / cnt as f64, mn / cnt as f64);
                println!(
                    "nl equilibrium at step {step} intact={intact} lam={lam:.4}: rho={rho:.1e} newton={} cg={} time={:.2}s max|de|/eT={mx:.4} mean|de|/eT={:.2e} springs>=0.98eT lin={over_l} nl={over_n}",
                    nl.newton,
                    nl.cg,
                    t.elapsed().as_secs_f64(),
                    sum / cnt as f64
                );
            }
        }
        // nlref <W> <seed> <rho_tol> [R ltol rho_g]: nonlinear reference vs linear reference and a local config
        "nlref" => {
            let (alive, broken, secs, nl, _) = run_nonlinear(&l, f(4, 1e-3));
            let (fr, big) = fragments(&l, &alive);
            println!(
                "nlref W={} breaks={} frac={:.4} frags={fr} frags10={big} time={secs:.2}s newton={} cg={}",
                l.w,
                broken.len(),
                broken.len() as f64 / l.ns as f64,
                nl.newton,
                nl.cg
            );
            let r = run(&l, Method::Global { rho_tol: 1e-6 });
            describe("linref", &l, &r);
            let (common, jac, near) = similarity(&l, &r.st.alive, &alive);
            println!("   linref vs nlref: common={common:.3} jaccard={jac:.3} near2={near:.3}");
            let o = run(&l, Method::Local { rad: f(5, 16.0), ltol: f(6, 1e-3), rho_g: f(7, 1e-3) });
            describe("local", &l, &o);
            let (common, jac, near) = similarity(&l, &o.st.alive, &alive);
            println!("   local vs nlref: common={common:.3} jaccard={jac:.3} near2={near:.3}");
        }
        // nltest <W> <seed> <lam>: a straight crack across the torus, linear vs nonlinear
        "nltest" => {
            let lam = f(4, 0.033);
            let mut st = State::new(&l);
            let r0 = l.h / 2;
            for s in (r0 * 3 * l.w + l.w)..(r0 * 3 * l.w + 3 * l.w) {
                st.kill(&l, s, 0);
            }
            st.resid_norm(&l);
            st.global_pcg(&l, 1e-10 * l.scale(), 1000000);
            let mut x = vec![0.0; 2 * l.n];
            for p in 0..l.n {
                x[2 * p] = l.x0[p] + lam * st.u[2 * p];
                x[2 * p + 1] = l.y0[p] + lam * st.u[2 * p + 1];
            }
            let mut g = vec![0.0; 2 * l.n];
            let e_lin = nl_grad(&l, &st.alive, lam, &x, &mut g);
            let mut nl = Nl::new(&l);
            let rho = nl.relax(&l, &st.alive, lam, &mut x, 1e-9);
            let e_nl = nl_grad(&l, &st.alive, lam, &x, &mut g);
            let (mut ml, mut mn, mut mx, mut cnt) = (0.0, 0.0, 0.0f64, 0);
            for s in 0..l.ns {
                if st.alive[s] {
                    let el = lam * st.c_of(&l, s) / (1.0 - lam);
                    let en = nl_strain(&l, lam, &x, s);
                    ml += el;
                    mn += en;
                    mx = mx.max((el - en).abs() / l.et[s]);
                    cnt += 1;
                }
            }
            let mut umax = 0.0f64;
            for p in 0..l.n { umax = umax.max(lam * (st.u[2*p].powi(2) + st.u[2*p+1].powi(2)).sqrt()); }
            println!("nltest lam={lam}: nl energy at linear state {e_lin:.6e}, after Newton {e_nl:.6e} (rho {rho:.1e}, newton {}); mean strain lin {:.5} nl {:.5}; max|de|/eT {mx:.4}; max|u| lin {umax:.3}", nl.newton, ml / cnt as f64, mn / cnt as f64);
        }
        // nlcmp <W> <seed> <ref_rho> configs R:ltol:rho_g:predict ... ('-' as ref_rho skips the reference)
        "nlcmp" => {
            let refr = if args[4] != "-" {
                let (alive, broken, secs, nl, _) = run_nonlinear(&l, f(4, 1e-3));
                let (fr, big) = fragments(&l, &alive);
                let (cr, cr10) = cracks(&l, &alive);
                println!("nlref(rho={}) W={} breaks={} frac={:.4} frags={fr} frags10={big} cracks={cr} cracks10={cr10} time={secs:.2}s per_break={:.3}ms newton={} cg={}", args[4], l.w, broken.len(), broken.len() as f64 / l.ns as f64, 1e3 * secs / broken.len().max(1) as f64, nl.newton, nl.cg);
                let mut st = State::new_empty();
                st.break_step = NL_STEPS.lock().unwrap().clone();
                aval_hist(&st);
                Some((alive, secs, broken.len()))
            } else {
                None
            };
            for cfg in &args[5..] {
                let v: Vec<f64> = cfg.split(':').map(|x| x.parse().unwrap()).collect();
                let (alive, broken, secs, nl, nw, corr, corr_secs) = run_nl_local(&l, v[0], v[1], v[2], if v.len() > 3 { v[3] as u32 } else { 0 }, if v.len() > 4 { v[4] as usize } else { 0 });
                let (fr, big) = fragments(&l, &alive);
                let (cr, cr10) = cracks(&l, &alive);
                println!("nllocal {cfg} W={} breaks={} frac={:.4} frags={fr} frags10={big} cracks={cr} cracks10={cr10} time={secs:.2}s per_break={:.3}ms global_relax={corr} global_time={corr_secs:.2}s global_newton={} global_cg={} win_newton/break={:.2} win_cg/break={:.1}", l.w, broken.len(), broken.len() as f64 / l.ns as f64, 1e3 * secs / broken.len().max(1) as f64, nl.newton, nl.cg, nw.newton as f64 / broken.len().max(1) as f64, nw.cg as f64 / broken.len().max(1) as f64);
                if let Some((ra, rs, rn)) = &refr {
                    let (common, jac, near) = similarity(&l, &alive, ra);
                    println!("   vs nlref: common={common:.3} jaccard={jac:.3} near2={near:.3} breaks_ratio={:.3} speedup={:.1}x", broken.len() as f64 / *rn as f64, rs / secs);
                }
            }
        }
        _ => println!("modes: ref local cmp nlcheck nlref nltest nlcmp"),
    }
}

fn o_dummy(l: &Lat) -> RunOut {
    RunOut { st: State::new(l), secs: 0.0, max_aval: 0, steps_with_breaks: 0, corrections: 0, corr_iters: 0, final_rho: 0.0, corr_secs: 0.0, win_iters: 0, win_pts: 0 }
}
fn o_clone(o: &RunOut) -> RunOut {
    let mut st = State::new_empty();
    st.alive = o.st.alive.clone();
    st.u = o.st.u.clone();
    RunOut { st, ..o_dummy_small() }
}
fn o_dummy_small() -> RunOut {
    RunOut { st: State::new_empty(), secs: 0.0, max_aval: 0, steps_with_breaks: 0, corrections: 0, corr_iters: 0, final_rho: 0.0, corr_secs: 0.0, win_iters: 0, win_pts: 0 }
}

fn aval_hist(st: &State) {
    // avalanche sizes = breaks per step
    let mut per = vec![0usize; STEPS + 1];
    for &s in &st.break_step {
        per[s as usize] += 1;
    }
    let mut sizes: Vec<usize> = per.iter().copied().filter(|&x| x > 0).collect();
    sizes.sort_unstable();
    let first = st.break_step.first().copied().unwrap_or(0);
    let n = sizes.len();
    if n == 0 {
        println!("   no breaks");
        return;
    }
    println!(
        "   first_break_step={first} steps_with_breaks={n} aval sizes: median={} p90={} max={} top5={:?}",
        sizes[n / 2],
        sizes[(n * 9) / 10],
        sizes[n - 1],
        &sizes[n.saturating_sub(5)..]
    );
}
