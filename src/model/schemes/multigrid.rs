//! An aggregation multigrid preconditioner for the quasistatic solver's tangent stiffness.
//!
//! Jacobi-preconditioned conjugate gradients move information one spring per iteration, and on
//! a weak substrate (k/k_s = 1000) a relaxation after a shrink needs hundreds of them. This
//! preconditioner is one symmetric V-cycle over a hierarchy of ever coarser spring networks:
//! each level's nodes are grouped into aggregates (a node and its neighbours through live
//! springs, by the greedy rule of Vaněk, Mandel and Brezina 1996), and an aggregate moving as
//! one is a node of the next level. Its stiffness is the Galerkin product PᵀAP with P piecewise
//! constant, which is again a spring network: a spring between two aggregates carries the sum
//! of the 2×2 blocks of the fine springs between them, the springs inside an aggregate drop
//! out, and a node's own block sums its members' own terms (shift, tether) and the springs to
//! held points. Cracks are respected because aggregates only follow live springs.
//!
//! Each level smooths with one damped block-Jacobi sweep before and one after its coarse
//! correction (ω = 2/3, within the bound λ_max(D⁻¹A) ≤ 2 of a spring network, so the cycle is
//! symmetric positive definite, as conjugate gradients need); the coarsest level is solved by a
//! dense Cholesky factor. Everything runs in a fixed order on one thread: the result does not
//! depend on the thread count.

use bevy::math::DVec2;

/// "No aggregate": a held point (fixed, or a window's halo), or a node not yet aggregated.
const NONE: u32 = u32::MAX;
/// A fine spring inside one aggregate or to a held point: no coarse spring.
const NO_SPRING: u32 = u32::MAX;
/// The coarsest level has at most this many nodes (solved by a dense factor).
const COARSEST: usize = 48;
/// Coarsening stops when a level keeps more than this share of its nodes.
const MIN_RATIO: f64 = 0.75;
/// Most levels below the finest.
const MAX_LEVELS: usize = 12;
/// Damping of the block-Jacobi smoother.
const OMEGA: f64 = 2.0 / 3.0;
/// The coarse correction is scaled by this (over-correction): piecewise-constant aggregates
/// make the coarse operator too stiff. Of 1, 1.4, 1.8 and 2.2, the iteration test below took
/// 83, 69, 65 and 66 iterations at 128² and 78, 64, 65 and 69 at 256². The cycle stays positive
/// definite for any value in (0, 2).
const OVERCORRECTION: f64 = 1.8;

/// A symmetric 2×2 block as (xx, xy, yy).
type Block = [f64; 3];

#[inline(always)]
fn apply_block(b: Block, v: DVec2) -> DVec2 {
    DVec2::new(b[0] * v.x + b[1] * v.y, b[1] * v.x + b[2] * v.y)
}

#[inline(always)]
fn add_block(a: &mut Block, b: Block) {
    a[0] += b[0];
    a[1] += b[1];
    a[2] += b[2];
}

/// The inverse of a symmetric 2×2 block, zero if it is not positive definite.
#[inline]
fn invert(b: Block) -> Block {
    let det = b[0] * b[2] - b[1] * b[1];
    if b[0] > 0.0 && det > 0.0 && det.is_finite() {
        [b[2] / det, -b[1] / det, b[0] / det]
    } else {
        [0.0; 3]
    }
}

/// The finest level's operator, borrowed from the solver: springs with their tangent blocks
/// (zero for dead springs), each point's own scalar term and which points are held.
#[derive(Clone, Copy)]
pub(crate) struct Fine<'a> {
    /// Each spring's ends.
    pub ends: &'a [[u32; 2]],
    /// Each spring's tangent block (zero when dead).
    pub blocks: &'a [Block],
    /// Each point's own term (diagonal shift and tether), times the identity.
    pub own: &'a [f64],
    /// Whether each point is held (fixed or a halo point): no unknown there.
    pub held: &'a dyn Fn(usize) -> bool,
}

/// The finest level's springs and their blocks, as the cycle reads them.
#[derive(Clone, Copy)]
struct Operator<'a> {
    ends: &'a [[u32; 2]],
    blocks: &'a [Block],
}

/// A spring network: one level of the hierarchy, below the finest.
#[derive(Clone, Debug, Default)]
struct Network {
    ends: Vec<[u32; 2]>,
    blocks: Vec<Block>,
    own: Vec<Block>,
}

/// How one level maps onto the next: each node's aggregate and each spring's coarse spring.
#[derive(Clone, Debug, Default)]
struct Coarsening {
    aggregate: Vec<u32>,
    spring: Vec<u32>,
    /// Coarse nodes.
    nodes: usize,
}

/// One level's vectors and smoother.
#[derive(Clone, Debug, Default)]
struct Work {
    /// The inverse of each node's diagonal block (zero where held).
    inv: Vec<Block>,
    r: Vec<DVec2>,
    e: Vec<DVec2>,
    t: Vec<DVec2>,
}

/// Compressed rows of a level's graph, rebuilt for each level in turn.
#[derive(Clone, Debug, Default)]
struct Rows {
    offsets: Vec<u32>,
    springs: Vec<u32>,
    next: Vec<u32>,
    /// Each aggregate's members, in compressed rows.
    member_offsets: Vec<u32>,
    members: Vec<u32>,
    /// Scratch of the coarse spring numbering: the last aggregate that met each aggregate, and
    /// the coarse spring made then.
    seen: Vec<u32>,
    found: Vec<u32>,
}

/// The multigrid hierarchy, rebuilt for each tangent; its vectors are kept between builds so
/// that later builds do not allocate.
#[derive(Clone, Debug, Default)]
pub(crate) struct Multigrid {
    /// Level 0's own blocks (the scalar own term as a block).
    fine_own: Vec<Block>,
    /// `maps[l]`: level l onto level l + 1.
    maps: Vec<Coarsening>,
    /// `coarse[l]`: level l + 1.
    coarse: Vec<Network>,
    /// `work[l]`: level l's vectors.
    work: Vec<Work>,
    /// How many levels below the finest are in use.
    levels: usize,
    /// The coarsest level's dense Cholesky factor (lower, row-major), its size in unknowns, and
    /// whether it could be made.
    factor: Vec<f64>,
    dense: usize,
    factored: bool,
    rows: Rows,
}

impl Multigrid {
    /// Bytes held on the heap.
    pub(crate) fn heap_bytes(&self) -> u64 {
        use crate::model::lattice::heap_bytes;
        let mut total = heap_bytes(&self.fine_own) + heap_bytes(&self.factor);
        for m in &self.maps {
            total += heap_bytes(&m.aggregate) + heap_bytes(&m.spring);
        }
        for c in &self.coarse {
            total += heap_bytes(&c.ends) + heap_bytes(&c.blocks) + heap_bytes(&c.own);
        }
        for w in &self.work {
            total += heap_bytes(&w.inv) + heap_bytes(&w.r) + heap_bytes(&w.e) + heap_bytes(&w.t);
        }
        let r = &self.rows;
        let rows = [
            &r.offsets,
            &r.springs,
            &r.next,
            &r.member_offsets,
            &r.members,
            &r.seen,
            &r.found,
        ];
        total + rows.into_iter().map(heap_bytes).sum::<u64>()
    }

    /// Levels below the finest in the last build.
    #[cfg(test)]
    pub(crate) fn levels(&self) -> usize {
        self.levels
    }

    /// Builds the hierarchy for the finest operator `fine` over `points` points: the aggregates
    /// of every level, then their operators (see [`Multigrid::update`]).
    pub(crate) fn build(&mut self, fine: Fine, points: usize) {
        self.fine_level(fine, points);
        self.levels = 0;
        let mut n = points;
        while n > COARSEST && self.levels < MAX_LEVELS {
            let l = self.levels;
            self.ensure_level(l + 1);
            let mut next = std::mem::take(&mut self.coarse[l]);
            let (ends, blocks): (&[[u32; 2]], &[Block]) = if l == 0 {
                (fine.ends, fine.blocks)
            } else {
                let c = &self.coarse[l - 1];
                (&c.ends, &c.blocks)
            };
            let inv = &self.work[l].inv;
            let map = &mut self.maps[l];
            aggregate(&mut self.rows, map, ends, blocks, inv, n);
            let nodes = map.nodes;
            if nodes == 0 || nodes as f64 > MIN_RATIO * n as f64 {
                self.coarse[l] = next;
                break;
            }
            number_coarse_springs(&mut self.rows, map, ends, n, &mut next);
            self.coarse[l] = next;
            self.coarse_level(fine, l);
            self.levels = l + 1;
            n = nodes;
        }
        self.factor_coarsest(n);
    }

    /// Recomputes every level's operator for new values of `fine` (the same springs and held
    /// points as at the last [`Multigrid::build`], other blocks): the aggregates stay.
    pub(crate) fn update(&mut self, fine: Fine) {
        let points = self.fine_own.len();
        self.fine_level(fine, points);
        for l in 0..self.levels {
            self.coarse_level(fine, l);
        }
        let n = self.work[self.levels].inv.len();
        self.factor_coarsest(n);
    }

    /// Level 0's own blocks and smoother.
    fn fine_level(&mut self, fine: Fine, points: usize) {
        self.fine_own.clear();
        self.fine_own
            .extend(fine.own[..points].iter().map(|&o| [o, 0.0, o]));
        self.ensure_level(0);
        let w = &mut self.work[0];
        diagonal(&mut w.inv, &self.fine_own, fine.ends, fine.blocks);
        for i in 0..points {
            w.inv[i] = if (fine.held)(i) {
                [0.0; 3]
            } else {
                invert(w.inv[i])
            };
        }
        resize_vectors(w, points);
    }

    /// Level `l + 1`'s operator from level `l`'s and the aggregates between them, and its
    /// smoother.
    fn coarse_level(&mut self, fine: Fine, l: usize) {
        let mut next = std::mem::take(&mut self.coarse[l]);
        let (ends, blocks, own): (&[[u32; 2]], &[Block], &[Block]) = if l == 0 {
            (fine.ends, fine.blocks, &self.fine_own)
        } else {
            let c = &self.coarse[l - 1];
            (&c.ends, &c.blocks, &c.own)
        };
        sum_coarse(&self.maps[l], ends, blocks, own, &mut next);
        let w = &mut self.work[l + 1];
        diagonal(&mut w.inv, &next.own, &next.ends, &next.blocks);
        for b in &mut w.inv {
            *b = invert(*b);
        }
        let nodes = next.own.len();
        resize_vectors(w, nodes);
        self.coarse[l] = next;
    }

    /// Makes sure the vectors of `level` exist.
    fn ensure_level(&mut self, level: usize) {
        while self.work.len() <= level {
            self.work.push(Work::default());
        }
        while self.maps.len() < level {
            self.maps.push(Coarsening::default());
        }
        while self.coarse.len() < level {
            self.coarse.push(Network::default());
        }
    }

    /// The dense Cholesky factor of the coarsest level (only when it has coarse levels above it
    /// and few enough nodes); otherwise that level is smoothed like the others.
    fn factor_coarsest(&mut self, n: usize) {
        self.factored = false;
        if self.levels == 0 || n > COARSEST {
            return;
        }
        let c = &self.coarse[self.levels - 1];
        let m = 2 * n;
        self.dense = m;
        self.factor.clear();
        self.factor.resize(m * m, 0.0);
        let a = &mut self.factor;
        let mut put = |i: usize, j: usize, b: Block, sign: f64| {
            a[2 * i * m + 2 * j] += sign * b[0];
            a[2 * i * m + 2 * j + 1] += sign * b[1];
            a[(2 * i + 1) * m + 2 * j] += sign * b[1];
            a[(2 * i + 1) * m + 2 * j + 1] += sign * b[2];
        };
        for (i, &b) in c.own.iter().enumerate() {
            put(i, i, b, 1.0);
        }
        for (s, &[p, q]) in c.ends.iter().enumerate() {
            let (p, q, b) = (p as usize, q as usize, c.blocks[s]);
            put(p, p, b, 1.0);
            put(q, q, b, 1.0);
            put(p, q, b, -1.0);
            put(q, p, b, -1.0);
        }
        // In-place Cholesky, lower triangle.
        for j in 0..m {
            let mut d = a[j * m + j];
            for k in 0..j {
                d -= a[j * m + k] * a[j * m + k];
            }
            if d <= 0.0 || !d.is_finite() {
                return;
            }
            let d = d.sqrt();
            a[j * m + j] = d;
            for i in j + 1..m {
                let mut v = a[i * m + j];
                for k in 0..j {
                    v -= a[i * m + k] * a[j * m + k];
                }
                a[i * m + j] = v / d;
            }
        }
        self.factored = true;
    }

    /// `z = M⁻¹ r`: one V-cycle from zero, `ends` and `blocks` the finest operator's springs as
    /// at the last build or update.
    pub(crate) fn apply(
        &mut self,
        ends: &[[u32; 2]],
        blocks: &[Block],
        r: &[DVec2],
        z: &mut [DVec2],
    ) {
        let points = self.work[0].inv.len();
        self.work[0].r[..points].copy_from_slice(&r[..points]);
        self.cycle(Operator { ends, blocks }, 0);
        z[..points].copy_from_slice(&self.work[0].e[..points]);
    }

    /// The V-cycle on `level`: `e = M⁻¹ r` in that level's work vectors.
    fn cycle(&mut self, fine: Operator, level: usize) {
        if level == self.levels && level > 0 && self.factored {
            self.solve_dense(level);
            return;
        }
        // Pre-smoothing from zero: e = ω D⁻¹ r.
        {
            let w = &mut self.work[level];
            for i in 0..w.inv.len() {
                w.e[i] = apply_block(w.inv[i], w.r[i]) * OMEGA;
            }
        }
        if level == self.levels {
            self.smooth(fine, level);
            return;
        }
        // Restrict the residual r − A e to the next level.
        self.residual(fine, level);
        {
            let (upper, lower) = self.work.split_at_mut(level + 1);
            let (w, next) = (&upper[level], &mut lower[0]);
            next.r.fill(DVec2::ZERO);
            let agg = &self.maps[level].aggregate;
            for (&c, &t) in agg.iter().zip(&w.t) {
                if c != NONE {
                    next.r[c as usize] += t;
                }
            }
        }
        self.cycle(fine, level + 1);
        // Prolong the coarse correction, then post-smooth.
        {
            let (upper, lower) = self.work.split_at_mut(level + 1);
            let (w, next) = (&mut upper[level], &lower[0]);
            let agg = &self.maps[level].aggregate;
            for (&c, e) in agg.iter().zip(&mut w.e) {
                if c != NONE {
                    *e += next.e[c as usize] * OVERCORRECTION;
                }
            }
        }
        self.smooth(fine, level);
    }

    /// One damped block-Jacobi sweep on `level`: e += ω D⁻¹ (r − A e).
    fn smooth(&mut self, fine: Operator, level: usize) {
        self.residual(fine, level);
        let w = &mut self.work[level];
        for i in 0..w.inv.len() {
            w.e[i] += apply_block(w.inv[i], w.t[i]) * OMEGA;
        }
    }

    /// t = r − A e on `level` (not used where held: the smoother's inverse is zero there and
    /// held points belong to no aggregate).
    fn residual(&mut self, fine: Operator, level: usize) {
        let (ends, blocks, own): (&[[u32; 2]], &[Block], &[Block]) = if level == 0 {
            (fine.ends, fine.blocks, &self.fine_own)
        } else {
            let c = &self.coarse[level - 1];
            (&c.ends, &c.blocks, &c.own)
        };
        let w = &mut self.work[level];
        let (t, e, r) = (&mut w.t, &w.e, &w.r);
        for i in 0..w.inv.len() {
            t[i] = r[i] - apply_block(own[i], e[i]);
        }
        for (s, &[a, b]) in ends.iter().enumerate() {
            let (a, b) = (a as usize, b as usize);
            let f = apply_block(blocks[s], e[b] - e[a]);
            t[b] -= f;
            t[a] += f;
        }
    }

    /// The coarsest level's solve with its dense factor.
    fn solve_dense(&mut self, level: usize) {
        let m = self.dense;
        let a = &self.factor;
        let w = &mut self.work[level];
        let y = |k: usize| w.r[k / 2][k % 2];
        // Forward (L y = r) then backward (Lᵀ e = y), in the e vector.
        let mut v = [0.0f64; 2 * COARSEST];
        for i in 0..m {
            let mut s = y(i);
            for k in 0..i {
                s -= a[i * m + k] * v[k];
            }
            v[i] = s / a[i * m + i];
        }
        for i in (0..m).rev() {
            let mut s = v[i];
            for k in i + 1..m {
                s -= a[k * m + i] * v[k];
            }
            v[i] = s / a[i * m + i];
        }
        for i in 0..m / 2 {
            w.e[i] = DVec2::new(v[2 * i], v[2 * i + 1]);
        }
    }
}

/// A level's diagonal blocks into `diag`: each node's own block plus the blocks of its springs.
fn diagonal(diag: &mut Vec<Block>, own: &[Block], ends: &[[u32; 2]], blocks: &[Block]) {
    diag.clear();
    diag.extend_from_slice(own);
    for (&[a, b], &block) in ends.iter().zip(blocks) {
        add_block(&mut diag[a as usize], block);
        add_block(&mut diag[b as usize], block);
    }
}

/// Sizes a level's vectors for `n` nodes.
fn resize_vectors(w: &mut Work, n: usize) {
    for v in [&mut w.r, &mut w.e, &mut w.t] {
        v.clear();
        v.resize(n, DVec2::ZERO);
    }
}

/// Whether spring `s` of a level joins two of its unknowns: both ends free and a block that
/// is not zero.
#[inline]
fn joins(ends: &[[u32; 2]], blocks: &[Block], inv: &[Block], s: usize) -> bool {
    let [a, b] = ends[s];
    blocks[s][0] + blocks[s][2] > 0.0 && inv[a as usize] != [0.0; 3] && inv[b as usize] != [0.0; 3]
}

/// Greedy aggregation of a level's free nodes through its joining springs (see the module
/// docs): `map.aggregate` and `map.nodes`.
fn aggregate(
    rows: &mut Rows,
    map: &mut Coarsening,
    ends: &[[u32; 2]],
    blocks: &[Block],
    inv: &[Block],
    n: usize,
) {
    // Compressed rows of the joining springs.
    rows.offsets.clear();
    rows.offsets.resize(n + 1, 0);
    for (s, &[a, b]) in ends.iter().enumerate() {
        if joins(ends, blocks, inv, s) {
            rows.offsets[a as usize + 1] += 1;
            rows.offsets[b as usize + 1] += 1;
        }
    }
    for i in 0..n {
        rows.offsets[i + 1] += rows.offsets[i];
    }
    rows.springs.clear();
    rows.springs.resize(rows.offsets[n] as usize, 0);
    rows.next.clear();
    rows.next.extend_from_slice(&rows.offsets[..n]);
    for (s, &[a, b]) in ends.iter().enumerate() {
        if joins(ends, blocks, inv, s) {
            for end in [a, b] {
                let slot = &mut rows.next[end as usize];
                rows.springs[*slot as usize] = s as u32;
                *slot += 1;
            }
        }
    }
    let other = |s: u32, i: usize| {
        let [a, b] = ends[s as usize];
        if a as usize == i { b } else { a }
    };
    let neighbours = |i: usize| {
        rows.springs[rows.offsets[i] as usize..rows.offsets[i + 1] as usize]
            .iter()
            .map(move |&s| other(s, i) as usize)
    };
    let agg = &mut map.aggregate;
    agg.clear();
    agg.resize(n, NONE);
    let mut count = 0u32;
    // 1. A free node whose neighbours are all free starts an aggregate with them.
    for i in 0..n {
        if inv[i] == [0.0; 3] || agg[i] != NONE {
            continue;
        }
        if neighbours(i).all(|j| agg[j] == NONE) {
            agg[i] = count;
            for j in neighbours(i) {
                agg[j] = count;
            }
            count += 1;
        }
    }
    // 2. The rest join a neighbouring aggregate of step 1 (the first in their row), 3. or
    // start their own with their unaggregated neighbours.
    let first = count;
    for i in 0..n {
        if inv[i] == [0.0; 3] || agg[i] != NONE {
            continue;
        }
        if let Some(j) = neighbours(i).find(|&j| agg[j] != NONE && agg[j] < first) {
            agg[i] = agg[j];
        }
    }
    for i in 0..n {
        if inv[i] == [0.0; 3] || agg[i] != NONE {
            continue;
        }
        agg[i] = count;
        for j in neighbours(i) {
            if agg[j] == NONE {
                agg[j] = count;
            }
        }
        count += 1;
    }
    map.nodes = count as usize;
}

/// The next level's springs from a level and its aggregates: one for each pair of aggregates
/// joined by a spring, numbered in order of the lower aggregate (`map.spring`, `next.ends`).
fn number_coarse_springs(
    rows: &mut Rows,
    map: &mut Coarsening,
    ends: &[[u32; 2]],
    n: usize,
    next: &mut Network,
) {
    let nodes = map.nodes;
    let agg = &map.aggregate;
    // Members of each aggregate, in compressed rows.
    let (offsets, members) = (&mut rows.member_offsets, &mut rows.members);
    offsets.clear();
    offsets.resize(nodes + 1, 0);
    for i in 0..n {
        if agg[i] != NONE {
            offsets[agg[i] as usize + 1] += 1;
        }
    }
    for c in 0..nodes {
        offsets[c + 1] += offsets[c];
    }
    members.clear();
    members.resize(offsets[nodes] as usize, 0);
    rows.next.clear();
    rows.next.extend_from_slice(&offsets[..nodes]);
    for (i, &c) in agg.iter().enumerate().take(n) {
        if c != NONE {
            let slot = &mut rows.next[c as usize];
            members[*slot as usize] = i as u32;
            *slot += 1;
        }
    }
    // `seen[d]` is the last aggregate that met aggregate d, `found[d]` the coarse spring made
    // then.
    map.spring.clear();
    map.spring.resize(ends.len(), NO_SPRING);
    next.ends.clear();
    let (seen, found) = (&mut rows.seen, &mut rows.found);
    seen.clear();
    seen.resize(nodes, NONE);
    found.clear();
    found.resize(nodes, NO_SPRING);
    for c in 0..nodes {
        for &i in &members[offsets[c] as usize..offsets[c + 1] as usize] {
            let i = i as usize;
            for &s in &rows.springs[rows.offsets[i] as usize..rows.offsets[i + 1] as usize] {
                let [a, b] = ends[s as usize];
                let j = if a as usize == i { b } else { a } as usize;
                let d = agg[j] as usize;
                if d <= c {
                    continue;
                }
                if seen[d] != c as u32 {
                    seen[d] = c as u32;
                    found[d] = next.ends.len() as u32;
                    next.ends.push([c as u32, d as u32]);
                }
                map.spring[s as usize] = found[d];
            }
        }
    }
    next.own.clear();
    next.own.resize(nodes, [0.0; 3]);
}

/// The next level's blocks: each aggregate's own block sums its members' and those of the
/// springs from them to held points; each coarse spring sums the blocks of the springs it
/// stands for.
fn sum_coarse(
    map: &Coarsening,
    ends: &[[u32; 2]],
    blocks: &[Block],
    own: &[Block],
    next: &mut Network,
) {
    let agg = &map.aggregate;
    next.own.fill([0.0; 3]);
    for (i, &c) in agg.iter().enumerate() {
        if c != NONE {
            add_block(&mut next.own[c as usize], own[i]);
        }
    }
    next.blocks.clear();
    next.blocks.resize(next.ends.len(), [0.0; 3]);
    for (s, &[a, b]) in ends.iter().enumerate() {
        let (a, b) = (a as usize, b as usize);
        // A node with no aggregate is held.
        match (agg[a] != NONE, agg[b] != NONE) {
            (true, true) if map.spring[s] != NO_SPRING => {
                add_block(&mut next.blocks[map.spring[s] as usize], blocks[s]);
            }
            (true, false) => add_block(&mut next.own[agg[a] as usize], blocks[s]),
            (false, true) => add_block(&mut next.own[agg[b] as usize], blocks[s]),
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Lattice;

    /// A `size`² grid's springs, their axial blocks (k = 1) with every third spring of row 5
    /// dead (a crack), tether stiffness `ks` on every point, the rim row held.
    struct Case {
        ends: Vec<[u32; 2]>,
        blocks: Vec<Block>,
        own: Vec<f64>,
        held: Vec<bool>,
    }

    fn case(size: usize, ks: f64) -> Case {
        let lattice = Lattice::grid(size, size).build().unwrap();
        let x = lattice.positions();
        let ends = lattice.springs().to_vec();
        let blocks = (ends.iter().enumerate())
            .map(|(s, &[a, b])| {
                let e = (x[b as usize] - x[a as usize]).normalize().as_dvec2();
                let crack =
                    x[a as usize].y.round() as i32 == 5 && x[b as usize].y > x[a as usize].y;
                if crack && s % 3 != 0 {
                    [0.0; 3]
                } else {
                    [e.x * e.x, e.x * e.y, e.y * e.y]
                }
            })
            .collect();
        let n = lattice.point_count();
        let held = (0..n).map(|i| x[i].y < 0.5).collect();
        Case {
            ends,
            blocks,
            own: vec![ks + 1e-9; n],
            held,
        }
    }

    fn cycle(mg: &mut Multigrid, c: &Case, r: &[DVec2]) -> Vec<DVec2> {
        let mut z = vec![DVec2::ZERO; r.len()];
        mg.apply(&c.ends, &c.blocks, r, &mut z);
        z
    }

    fn build(c: &Case) -> Multigrid {
        let held = |i: usize| c.held[i];
        let fine = Fine {
            ends: &c.ends,
            blocks: &c.blocks,
            own: &c.own,
            held: &held,
        };
        let mut mg = Multigrid::default();
        mg.build(fine, c.own.len());
        mg
    }

    /// A deterministic vector, zero where held.
    fn vector(c: &Case, seed: u32) -> Vec<DVec2> {
        (0..c.own.len())
            .map(|i| {
                if c.held[i] {
                    return DVec2::ZERO;
                }
                let h = (i as u32)
                    .wrapping_mul(2_654_435_761)
                    .wrapping_add(seed * 97_531);
                DVec2::new(
                    (h % 1000) as f64 / 500.0 - 1.0,
                    (h / 1000 % 1000) as f64 / 500.0 - 1.0,
                )
            })
            .collect()
    }

    /// A p for the case (zero where held).
    fn product(c: &Case, p: &[DVec2]) -> Vec<DVec2> {
        let mut q: Vec<DVec2> = p.iter().zip(&c.own).map(|(&p, &o)| p * o).collect();
        for (s, &[a, b]) in c.ends.iter().enumerate() {
            let f = apply_block(c.blocks[s], p[b as usize] - p[a as usize]);
            q[b as usize] += f;
            q[a as usize] -= f;
        }
        for (q, &held) in q.iter_mut().zip(&c.held) {
            if held {
                *q = DVec2::ZERO;
            }
        }
        q
    }

    fn dot(a: &[DVec2], b: &[DVec2]) -> f64 {
        a.iter().zip(b).map(|(a, b)| a.dot(*b)).sum()
    }

    #[test]
    fn the_cycle_is_symmetric_and_positive_definite() {
        for ks in [0.001, 0.1] {
            let c = case(40, ks);
            let mut mg = build(&c);
            assert!(mg.levels() >= 2, "{} levels", mg.levels());
            let (u, v) = (vector(&c, 1), vector(&c, 2));
            let (mu, mv) = (cycle(&mut mg, &c, &u), cycle(&mut mg, &c, &v));
            let (uv, vu) = (dot(&u, &mv), dot(&v, &mu));
            assert!(
                (uv - vu).abs() <= 1e-10 * uv.abs().max(1.0),
                "{uv} against {vu}"
            );
            assert!(dot(&u, &mu) > 0.0 && dot(&v, &mv) > 0.0);
            for (i, z) in mu.iter().enumerate() {
                assert!(!c.held[i] || *z == DVec2::ZERO, "held point {i} moved");
            }
        }
    }

    /// Preconditioned conjugate gradients on the case to a relative residual of 1e-8: the
    /// iterations with multigrid and with Jacobi.
    fn iterations(c: &Case, multigrid: bool) -> u32 {
        let n = c.own.len();
        let mut mg = build(c);
        let apply = |p: &[DVec2]| product(c, p);
        let jacobi = mg.work[0].inv.clone();
        let mut precondition = |r: &[DVec2]| {
            if multigrid {
                cycle(&mut mg, c, r)
            } else {
                (0..n).map(|i| apply_block(jacobi[i], r[i])).collect()
            }
        };
        let b = vector(c, 3);
        let mut x = vec![DVec2::ZERO; n];
        let mut r = b.clone();
        let mut z = precondition(&r);
        let mut p = z.clone();
        let mut rz = dot(&r, &z);
        let b_norm = dot(&b, &b).sqrt();
        for it in 1..=5000 {
            let q = apply(&p);
            let a = rz / dot(&p, &q);
            for i in 0..n {
                x[i] += p[i] * a;
                r[i] -= q[i] * a;
            }
            if dot(&r, &r).sqrt() <= 1e-8 * b_norm {
                return it;
            }
            z = precondition(&r);
            let rz_new = dot(&r, &z);
            for i in 0..n {
                p[i] = z[i] + p[i] * (rz_new / rz);
            }
            rz = rz_new;
        }
        panic!("no convergence");
    }

    /// M⁻¹ is positive definite: every eigenvalue of M⁻¹A is positive, so those of
    /// F = I − ½M⁻¹A are below 1. The largest, found by power iteration in the energy norm,
    /// is below 1 (over-correction makes some eigenvalues of M⁻¹A larger than 2, so I − M⁻¹A
    /// itself need not contract).
    #[test]
    fn the_cycle_is_positive_definite_in_every_direction() {
        let c = case(48, 0.001);
        let mut mg = build(&c);
        let n = c.own.len();
        let apply = |p: &[DVec2]| product(&c, p);
        let mut e = vector(&c, 4);
        let mut rate = 0.0;
        for _ in 0..300 {
            let before = dot(&e, &apply(&e)).sqrt();
            let correction = cycle(&mut mg, &c, &apply(&e));
            for i in 0..n {
                e[i] -= correction[i] * 0.5;
            }
            let after = dot(&e, &apply(&e)).sqrt();
            rate = after / before;
            for v in &mut e {
                *v /= after;
            }
        }
        assert!(rate < 0.999, "largest eigenvalue of F about {rate}");
        eprintln!("largest eigenvalue of I − ½M⁻¹A: {rate:.4}");
    }

    #[test]
    fn multigrid_needs_far_fewer_iterations_than_jacobi_at_any_size() {
        let mut counts = Vec::new();
        for size in [32, 64, 128, 256] {
            let c = case(size, 0.001);
            let (mg, jacobi) = (iterations(&c, true), iterations(&c, false));
            counts.push((size, mg, jacobi));
            eprintln!("{size}²: {mg} iterations with multigrid, {jacobi} with Jacobi");
            assert!(4 * mg < jacobi, "{size}²: {mg} against {jacobi}");
        }
        // The multigrid count does not grow like Jacobi's with the size.
        let (first, last) = (counts[0], counts[3]);
        assert!(last.1 <= 2 * first.1, "{counts:?}");
    }
}
