//! Disjoint sets (union-find) over triangle indices: the cells of a pattern, for the crack
//! statistics and for the bake's cell ids.

/// Disjoint sets over `0..n` with path halving and union by index (the smaller root wins, so
/// the result does not depend on the order of the unions).
pub(crate) struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    /// `n` singletons.
    pub fn new(n: usize) -> Self {
        Self::over(Vec::with_capacity(n), n)
    }

    /// `n` singletons in the caller's vector (cleared and filled, so a caller that must not
    /// abort on allocation failure can reserve it first).
    pub fn over(mut parent: Vec<u32>, n: usize) -> Self {
        parent.clear();
        parent.extend(0..n as u32);
        Self { parent }
    }

    /// The root of `x`'s set.
    pub fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let grand = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = grand;
            x = grand;
        }
        x
    }

    /// Joins the sets of `a` and `b`.
    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            self.parent[hi as usize] = lo;
        }
    }

    /// Numbers the sets of the members `keep` selects 0, 1, … in order of their smallest
    /// member; returns the label of each element (`u32::MAX` where not kept) and the set count.
    pub fn labels(&mut self, keep: impl Fn(usize) -> bool) -> (Vec<u32>, usize) {
        let n = self.parent.len();
        let mut label = vec![u32::MAX; n];
        let mut count = 0u32;
        for x in 0..n {
            if !keep(x) {
                continue;
            }
            let root = self.find(x as u32) as usize;
            if label[root] == u32::MAX {
                label[root] = count;
                count += 1;
            }
            label[x] = label[root];
        }
        (label, count as usize)
    }
}
