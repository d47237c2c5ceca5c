//! The neighbourhood of a break that the quasistatic scheme's local solver relaxes: the points
//! within a number of lattice hops of the broken spring, the live springs they touch, and the
//! halo of points just outside, held still.
//!
//! A broken spring's force falls off with distance (faster on a substrate, whose tethers screen
//! it), so most of the displacement it causes is near it; relaxing only there costs the size of
//! the window, not of the surface. The avalanche then ends with a relaxation of the whole surface,
//! which corrects what the windows left out.

use bevy::math::Vec2;

use super::super::state::{PointArrays, SpringArrays};

/// "Not visited" in [`Window`]'s hop counts.
const UNSEEN: u32 = u32::MAX;

/// Which springs meet at each point (compressed rows), built once per lattice.
#[derive(Clone, Debug, Default)]
pub(crate) struct Adjacency {
    /// Row `i` of `incident` is `offsets[i]..offsets[i + 1]`.
    offsets: Vec<u32>,
    /// Spring indices, by point, in increasing order.
    incident: Vec<u32>,
    /// The ends these rows were built from (the point count and each spring's ends).
    points: usize,
    ends: Vec<[u32; 2]>,
}

impl Adjacency {
    /// Rebuilds the rows unless they were built from these ends.
    pub(crate) fn update(&mut self, points: usize, springs: &SpringArrays) {
        if self.points == points && self.ends == springs.ends {
            return;
        }
        self.points = points;
        self.ends.clone_from(&springs.ends);
        self.offsets.clear();
        self.offsets.resize(points + 1, 0);
        for &[a, b] in &springs.ends {
            self.offsets[a as usize + 1] += 1;
            self.offsets[b as usize + 1] += 1;
        }
        for i in 0..points {
            self.offsets[i + 1] += self.offsets[i];
        }
        self.incident.clear();
        self.incident.resize(2 * springs.len(), 0);
        let mut next: Vec<u32> = self.offsets[..points].to_vec();
        for (s, &[a, b]) in springs.ends.iter().enumerate() {
            for end in [a, b] {
                let slot = &mut next[end as usize];
                self.incident[*slot as usize] = s as u32;
                *slot += 1;
            }
        }
    }

    /// The springs meeting at point `i`.
    #[inline]
    pub(crate) fn of(&self, i: usize) -> &[u32] {
        &self.incident[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Bytes held on the heap.
    pub(crate) fn heap_bytes(&self) -> u64 {
        use crate::model::lattice::heap_bytes;
        heap_bytes(&self.offsets) + heap_bytes(&self.incident) + heap_bytes(&self.ends)
    }
}

/// The points and springs of one window, each in increasing index order.
#[derive(Clone, Debug, Default)]
pub(crate) struct Window {
    /// The window's points (`..inner`), then its halo (`inner..`).
    pub(crate) points: Vec<u32>,
    /// How many of `points` are the window's own; the rest are the halo.
    pub(crate) inner: usize,
    /// The live springs with at least one end in the window.
    pub(crate) springs: Vec<u32>,
    /// Hops from the seed, per point of the lattice ([`UNSEEN`] outside the last window).
    hops: Vec<u32>,
    /// Per spring: taken into `springs` already.
    taken: Vec<bool>,
    /// Breadth-first queue (the window's points in the order they were reached).
    queue: Vec<u32>,
}

impl Window {
    /// Gathers the points within `radius` hops (along any spring, live or not) of the ends of
    /// spring `seed`, the live springs that touch them, and the halo: the other ends of those
    /// springs.
    pub(crate) fn gather(
        &mut self,
        adjacency: &Adjacency,
        springs: &SpringArrays,
        seed: usize,
        radius: u32,
    ) {
        self.gather_around(adjacency, springs, &[seed as u32], radius);
    }

    /// As [`Window::gather`], around the ends of every spring of `seeds`: the points within
    /// `radius` hops of any of them.
    pub(crate) fn gather_around(
        &mut self,
        adjacency: &Adjacency,
        springs: &SpringArrays,
        seeds: &[u32],
        radius: u32,
    ) {
        self.reserve(adjacency.points, springs.len());
        self.queue.clear();
        for &seed in seeds {
            for end in springs.ends[seed as usize] {
                if self.hops[end as usize] == UNSEEN {
                    self.hops[end as usize] = 0;
                    self.queue.push(end);
                }
            }
        }
        let mut head = 0;
        while head < self.queue.len() {
            let i = self.queue[head] as usize;
            head += 1;
            let h = self.hops[i];
            if h == radius {
                continue;
            }
            for &s in adjacency.of(i) {
                let [a, b] = springs.ends[s as usize];
                let other = if a as usize == i { b } else { a };
                if self.hops[other as usize] == UNSEEN {
                    self.hops[other as usize] = h + 1;
                    self.queue.push(other);
                }
            }
        }
        self.springs.clear();
        self.points.clear();
        for &i in &self.queue {
            for &s in adjacency.of(i as usize) {
                if springs.alive[s as usize] && !self.taken[s as usize] {
                    self.taken[s as usize] = true;
                    self.springs.push(s);
                }
            }
        }
        self.springs.sort_unstable();
        self.points.extend_from_slice(&self.queue);
        self.points.sort_unstable();
        self.inner = self.points.len();
        // The halo: ends of the window's springs outside it, marked one hop past the radius.
        for k in 0..self.springs.len() {
            let s = self.springs[k] as usize;
            self.taken[s] = false;
            for end in springs.ends[s] {
                if self.hops[end as usize] == UNSEEN {
                    self.hops[end as usize] = radius + 1;
                    self.points.push(end);
                }
            }
        }
        self.points[self.inner..].sort_unstable();
        for &i in &self.points {
            self.hops[i as usize] = UNSEEN;
        }
    }

    /// Makes room for a window of every point and spring, and the marks of a lattice of
    /// `points` and `springs`, so that gathering never allocates.
    pub(crate) fn reserve(&mut self, points: usize, springs: usize) {
        for v in [&mut self.points, &mut self.queue] {
            v.reserve(points.saturating_sub(v.len()));
        }
        self.springs
            .reserve(springs.saturating_sub(self.springs.len()));
        if self.hops.len() != points {
            self.hops.clear();
            self.hops.resize(points, UNSEEN);
        }
        if self.taken.len() != springs {
            self.taken.clear();
            self.taken.resize(springs, false);
        }
    }

    /// Bytes held on the heap.
    pub(crate) fn heap_bytes(&self) -> u64 {
        use crate::model::lattice::heap_bytes;
        heap_bytes(&self.points)
            + heap_bytes(&self.springs)
            + heap_bytes(&self.hops)
            + heap_bytes(&self.taken)
            + heap_bytes(&self.queue)
    }
}

/// A window copied into arrays of its own, numbered `0..` in the order of [`Window::points`]
/// (its points, then its halo): a relaxation then runs over contiguous arrays, as over a whole
/// surface, instead of following index lists across the lattice's arrays.
#[derive(Clone, Debug, Default)]
pub(crate) struct CompactWindow {
    /// The window's live springs with their ends renumbered; only what a relaxation reads is
    /// filled (ends, rest lengths, stiffness, alive, period).
    pub(crate) springs: SpringArrays,
    /// Held points: the window's fixed points and the whole halo.
    pub(crate) fixed: Vec<bool>,
    /// Tether anchors and which points are tied, per local point.
    pub(crate) anchors: Vec<Vec2>,
    pub(crate) tethered: Vec<bool>,
    /// Per point of the lattice: its local number ([`UNSEEN`] outside the window).
    local_of: Vec<u32>,
}

impl CompactWindow {
    /// Copies `window` out of the lattice's arrays.
    pub(crate) fn copy(&mut self, window: &Window, points: &PointArrays, springs: &SpringArrays) {
        let n = points.len();
        if self.local_of.len() != n {
            self.local_of.clear();
            self.local_of.resize(n, UNSEEN);
        }
        self.fixed.clear();
        self.anchors.clear();
        self.tethered.clear();
        let tethers = points.anchors.len() == n && points.tethered.len() == n;
        for (k, &i) in window.points.iter().enumerate() {
            let i = i as usize;
            self.local_of[i] = k as u32;
            self.fixed.push(k >= window.inner || points.fixed[i]);
            if tethers {
                self.anchors.push(points.anchors[i]);
                self.tethered.push(points.tethered[i]);
            }
        }
        let local = &mut self.springs;
        local.ends.clear();
        local.rest_lengths.clear();
        local.stiffness.clear();
        local.alive.clear();
        local.period = springs.period;
        for &s in &window.springs {
            let s = s as usize;
            let [a, b] = springs.ends[s];
            local
                .ends
                .push([self.local_of[a as usize], self.local_of[b as usize]]);
            local.rest_lengths.push(springs.rest_lengths[s]);
            local.stiffness.push(springs.stiffness[s]);
            local.alive.push(springs.alive[s]);
        }
        for &i in &window.points {
            self.local_of[i as usize] = UNSEEN;
        }
    }

    /// Makes room for windows of up to `points` points and `springs` springs of a lattice of
    /// `lattice_points`, so that copying them never allocates.
    pub(crate) fn reserve(&mut self, lattice_points: usize, points: usize, springs: usize) {
        for v in [&mut self.fixed, &mut self.tethered] {
            v.reserve(points.saturating_sub(v.len()));
        }
        self.anchors
            .reserve(points.saturating_sub(self.anchors.len()));
        let local = &mut self.springs;
        local.ends.reserve(springs.saturating_sub(local.ends.len()));
        for v in [&mut local.rest_lengths, &mut local.stiffness] {
            v.reserve(springs.saturating_sub(v.len()));
        }
        local
            .alive
            .reserve(springs.saturating_sub(local.alive.len()));
        if self.local_of.len() != lattice_points {
            self.local_of.clear();
            self.local_of.resize(lattice_points, UNSEEN);
        }
    }

    /// Bytes held on the heap.
    pub(crate) fn heap_bytes(&self) -> u64 {
        use crate::model::lattice::heap_bytes;
        let s = &self.springs;
        heap_bytes(&s.ends)
            + heap_bytes(&s.rest_lengths)
            + heap_bytes(&s.stiffness)
            + heap_bytes(&s.alive)
            + heap_bytes(&self.fixed)
            + heap_bytes(&self.anchors)
            + heap_bytes(&self.tethered)
            + heap_bytes(&self.local_of)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Lattice, SimParams};

    fn arrays(width: usize, height: usize) -> (usize, SpringArrays) {
        let lattice = Lattice::grid(width, height).build().unwrap();
        let springs = SpringArrays::from_lattice(&lattice, &SimParams::default());
        (lattice.point_count(), springs)
    }

    #[test]
    fn a_window_is_a_hexagon_of_hops_with_its_halo() {
        let (points, springs) = arrays(40, 40);
        let mut adjacency = Adjacency::default();
        adjacency.update(points, &springs);
        // A spring in the middle of the grid: its ends' hexagons of radius r overlap.
        let middle = (0..springs.len())
            .find(|&s| springs.ends[s] == [20 * 40 + 20, 20 * 40 + 21])
            .unwrap();
        let mut window = Window::default();
        for radius in [0, 1, 3] {
            window.gather(&adjacency, &springs, middle, radius);
            // Every spring of the list touches the window, and its other end is in the window
            // or its halo.
            let inner = &window.points[..window.inner];
            let halo = &window.points[window.inner..];
            assert!(inner.windows(2).all(|w| w[0] < w[1]));
            assert!(halo.windows(2).all(|w| w[0] < w[1]));
            assert!(inner.contains(&(20 * 40 + 20)) && inner.contains(&(20 * 40 + 21)));
            for &s in &window.springs {
                let [a, b] = springs.ends[s as usize];
                assert!(inner.contains(&a) || inner.contains(&b));
                assert!(window.points.contains(&a) && window.points.contains(&b));
            }
            // Every live spring with an end inside is in the list.
            let expected = (0..springs.len())
                .filter(|&s| springs.ends[s].iter().any(|e| inner.contains(e)))
                .count();
            assert_eq!(window.springs.len(), expected);
        }
        // Radius 1 around a spring: its two ends and their neighbours (6 each, 2 shared and the
        // ends themselves): 2 + 4 + 4 + 2 = 10 points.
        window.gather(&adjacency, &springs, middle, 1);
        assert_eq!(window.inner, 10);
    }

    #[test]
    fn a_window_around_several_seeds_is_the_union_of_their_windows() {
        let (points, springs) = arrays(40, 40);
        let mut adjacency = Adjacency::default();
        adjacency.update(points, &springs);
        let seeds = [100u32, 1500, 2500];
        let mut window = Window::default();
        let mut inner = std::collections::BTreeSet::new();
        let mut listed = std::collections::BTreeSet::new();
        for &seed in &seeds {
            window.gather(&adjacency, &springs, seed as usize, 3);
            inner.extend(window.points[..window.inner].iter().copied());
            listed.extend(window.springs.iter().copied());
        }
        window.gather_around(&adjacency, &springs, &seeds, 3);
        let got: Vec<u32> = window.points[..window.inner].to_vec();
        assert_eq!(got, inner.into_iter().collect::<Vec<_>>());
        assert_eq!(window.springs, listed.into_iter().collect::<Vec<_>>());
        // The halo is outside the window, and each of its points ends a listed spring.
        for &h in &window.points[window.inner..] {
            assert!(got.binary_search(&h).is_err());
            assert!(
                window
                    .springs
                    .iter()
                    .any(|&s| springs.ends[s as usize].contains(&h))
            );
        }
    }

    #[test]
    fn dead_springs_are_left_out_but_still_carry_hops() {
        let (points, mut springs) = arrays(12, 12);
        let mut adjacency = Adjacency::default();
        adjacency.update(points, &springs);
        let mut window = Window::default();
        window.gather(&adjacency, &springs, 0, 2);
        let (inner, all) = (window.inner, window.springs.len());
        springs.alive[window.springs[1] as usize] = false;
        window.gather(&adjacency, &springs, 0, 2);
        assert_eq!(window.inner, inner);
        assert_eq!(window.springs.len(), all - 1);
    }

    #[test]
    fn the_rows_follow_changed_ends() {
        let (points, mut springs) = arrays(6, 6);
        let mut adjacency = Adjacency::default();
        adjacency.update(points, &springs);
        let before = adjacency.of(0).to_vec();
        springs.ends[before[0] as usize] = [7, 8];
        adjacency.update(points, &springs);
        assert!(!adjacency.of(0).contains(&before[0]));
        assert!(adjacency.of(7).contains(&before[0]));
    }
}
