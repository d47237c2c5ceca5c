//! Junctions of the crack graph: each arm's direction fitted over its first
//! [`ARM_FIT_LENGTH`] spacings, the three angles between the arms, the T or Y class, and the
//! corners the junction gives the cells around it.

use bevy::math::Vec2;

use super::cells::Cells;
use super::graph::CrackGraph;
use super::topology::{NONE, Topology};

/// Each arm's direction is fitted to the centroids of its nodes up to this many spacings from
/// the junction (straight-line distance), not to its first edge alone.
pub const ARM_FIT_LENGTH: f32 = 3.0;

/// A junction whose largest angle is at least this many degrees is a T; a cell whose angle at
/// a junction is at least this is on the straight side of a T there, which is not a corner.
pub const STRAIGHT_ANGLE_DEG: f32 = 160.0;

/// An arm that reaches another junction before [`ARM_FIT_LENGTH`] goes on through it along the
/// straightest of its other arms, through at most this many junctions: a crossing of two
/// cracks is two junctions side by side on a triangle lattice, and each should see the far
/// side of the crossing, not the stub between them.
const MAX_PASS_THROUGH: usize = 4;

/// Whether a junction is a T (one crack ends on another) or a Y.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JunctionKind {
    /// The largest angle is at least [`STRAIGHT_ANGLE_DEG`] (160°).
    T,
    /// Every angle is below [`STRAIGHT_ANGLE_DEG`].
    Y,
}

/// One three-way junction of the crack network.
#[derive(Clone, Debug, PartialEq)]
pub struct Junction {
    /// The junction triangle's centroid, in the lattice's initial coordinates.
    pub position: Vec2,
    /// The three arms' fitted directions in degrees, in [0, 360), counter-clockwise from +x,
    /// in ascending order.
    pub arm_directions: [f32; 3],
    /// The angles in degrees between consecutive arms, counter-clockwise: `angles[i]` is from
    /// `arm_directions[i]` to the next arm. They sum to 360.
    pub angles: [f32; 3],
    /// T or Y, from the largest angle.
    pub kind: JunctionKind,
}

/// One arm of a junction: a polyline, walked backwards when `reversed`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Arm {
    line: u32,
    reversed: bool,
}

const NO_ARM: Arm = Arm {
    line: u32::MAX,
    reversed: false,
};

/// The junctions of a graph, and for each its arms (by the junction triangle's spring slot).
pub(crate) struct Junctions {
    /// The junctions, in triangle order.
    pub list: Vec<Junction>,
    /// The corners each cell gets: one per junction sector that opens into the cell at an
    /// angle below [`STRAIGHT_ANGLE_DEG`].
    pub corners: Vec<u32>,
}

impl Junctions {
    /// Finds and measures every junction of `graph`.
    pub fn measure(topo: &Topology, graph: &CrackGraph, cells: &Cells) -> Self {
        let walker = Walker::new(topo, graph);
        let mut list = Vec::new();
        let mut corners = vec![0u32; cells.count()];
        let mut points = Vec::new();
        for (j, &t) in walker.junction_triangles.iter().enumerate() {
            let origin = topo.centroids[t as usize];
            let mut dirs = [0f32; 3];
            for (k, dir) in dirs.iter_mut().enumerate() {
                walker.walk(j, k, &mut points);
                *dir = fit_direction(origin, &points);
            }
            let mut order = [0usize, 1, 2];
            order.sort_by(|&a, &b| dirs[a].total_cmp(&dirs[b]));
            let mut angles = [0f32; 3];
            for i in 0..3 {
                let (from, to) = (dirs[order[i]], dirs[order[(i + 1) % 3]]);
                angles[i] = if i == 2 { to + 360.0 - from } else { to - from };
            }
            let largest = angles.iter().copied().fold(0.0, f32::max);
            // The sector at corner i of the triangle lies between the arms through its
            // springs i and i + 2 (spring e joins corners e and e + 1): the angle between
            // them that does not hold the third arm, through spring i + 1.
            for corner in 0..3 {
                let opposite = (corner + 1) % 3;
                // The gap from the arm after `opposite` to the one after that.
                let at = order.iter().position(|&k| k == opposite).unwrap_or(0);
                let gap = (at + 1) % 3;
                if angles[gap] < STRAIGHT_ANGLE_DEG {
                    let p = topo.lattice.triangles()[t as usize][corner];
                    cells.for_each_at(topo, p, |cell| corners[cell as usize] += 1);
                }
            }
            list.push(Junction {
                position: origin,
                arm_directions: order.map(|k| dirs[k]),
                angles,
                kind: if largest >= STRAIGHT_ANGLE_DEG {
                    JunctionKind::T
                } else {
                    JunctionKind::Y
                },
            });
        }
        Self { list, corners }
    }
}

/// Walks arms of junctions.
struct Walker<'a> {
    topo: &'a Topology<'a>,
    graph: &'a CrackGraph,
    /// The junction triangles, ascending.
    junction_triangles: Vec<u32>,
    /// Junction index of each triangle ([`NONE`] where it is not one).
    junction_of: Vec<u32>,
    /// Each junction's arm through each of its triangle's three springs.
    arms: Vec<[Arm; 3]>,
}

impl<'a> Walker<'a> {
    fn new(topo: &'a Topology<'a>, graph: &'a CrackGraph) -> Self {
        let mut junction_of = vec![NONE; topo.triangle_count()];
        let mut junction_triangles = Vec::new();
        for (t, &d) in graph.degree.iter().enumerate() {
            if d == 3 && graph.in_graph[t] {
                junction_of[t] = junction_triangles.len() as u32;
                junction_triangles.push(t as u32);
            }
        }
        let mut arms = vec![[NO_ARM; 3]; junction_triangles.len()];
        let springs = topo.lattice.triangle_springs();
        for (l, line) in graph.lines.iter().enumerate() {
            let nodes = &graph.nodes[line.nodes.clone()];
            let ends = [
                (nodes[0], nodes[1], false),
                (nodes[nodes.len() - 1], nodes[nodes.len() - 2], true),
            ];
            for (end, next, reversed) in ends {
                let j = junction_of[end as usize];
                if j == NONE {
                    continue;
                }
                let shared = shared_spring(topo, end, next);
                if let Some(k) = springs[end as usize]
                    .iter()
                    .position(|&s| Some(s) == shared)
                {
                    arms[j as usize][k] = Arm {
                        line: l as u32,
                        reversed,
                    };
                }
            }
        }
        Self {
            topo,
            graph,
            junction_triangles,
            junction_of,
            arms,
        }
    }

    /// The nodes of `arm` after its first (the junction it leaves).
    fn nodes(&self, arm: Arm) -> impl Iterator<Item = u32> + '_ {
        let line = &self.graph.lines[arm.line as usize];
        let nodes = &self.graph.nodes[line.nodes.clone()];
        let (fwd, back) = if arm.reversed {
            (None, Some(nodes[..nodes.len() - 1].iter().rev()))
        } else {
            (Some(nodes[1..].iter()), None)
        };
        fwd.into_iter()
            .flatten()
            .chain(back.into_iter().flatten())
            .copied()
    }

    /// Collects in `points` the centroids along arm `k` of junction `j` up to the first one
    /// [`ARM_FIT_LENGTH`] spacings away, passing through junctions on the way.
    fn walk(&self, j: usize, k: usize, points: &mut Vec<Vec2>) {
        points.clear();
        let start = self.junction_triangles[j];
        let origin = self.topo.centroids[start as usize];
        let reach = ARM_FIT_LENGTH * self.topo.spacing;
        let mut arm = self.arms[j][k];
        for _ in 0..=MAX_PASS_THROUGH {
            if arm == NO_ARM {
                return;
            }
            let mut end = start;
            let mut last = points.last().copied().unwrap_or(origin);
            for t in self.nodes(arm) {
                let p = self.topo.centroid_near(last, t);
                last = p;
                points.push(p);
                if p.distance(origin) >= reach {
                    return;
                }
                end = t;
            }
            let next = self.junction_of[end as usize];
            if next == NONE || end == start {
                return;
            }
            // Go on along the other arm of `end` that keeps the walk straightest, judged by
            // where it is one spacing on.
            let here = last;
            let heading = (here - origin).normalize_or_zero();
            let back = Arm {
                line: arm.line,
                reversed: !arm.reversed,
            };
            let mut best = (f32::NEG_INFINITY, NO_ARM);
            for &other in &self.arms[next as usize] {
                if other == back || other == NO_ARM {
                    continue;
                }
                let mut ahead = here;
                for t in self.nodes(other) {
                    ahead = self.topo.centroid_near(ahead, t);
                    if ahead.distance(here) >= self.topo.spacing {
                        break;
                    }
                }
                let score = (ahead - origin).normalize_or_zero().dot(heading);
                if score > best.0 {
                    best = (score, other);
                }
            }
            arm = best.1;
        }
    }
}

/// The spring two triangles share.
fn shared_spring(topo: &Topology, a: u32, b: u32) -> Option<u32> {
    let springs = topo.lattice.triangle_springs();
    springs[a as usize]
        .iter()
        .copied()
        .find(|s| springs[b as usize].contains(s))
}

/// The direction, in degrees in [0, 360), of an arm through `points` leaving `origin`: the
/// principal axis of the midpoints of consecutive points (from `origin` on), pointing away
/// from `origin`. Midpoints, because a crack along a lattice row zigzags between two heights
/// and the midpoints of its steps lie on its axis. With fewer than three points, the direction
/// from `origin` to the last.
pub(crate) fn fit_direction(origin: Vec2, points: &[Vec2]) -> f32 {
    let Some(&last) = points.last() else {
        return 0.0;
    };
    let mut dir = last - origin;
    if points.len() >= 3 {
        let mids = || {
            std::iter::once(origin)
                .chain(points.iter().copied())
                .zip(points.iter().copied())
                .map(|(a, b)| 0.5 * (a + b))
        };
        let n = points.len() as f32;
        let mean = mids().sum::<Vec2>() / n;
        let (mut xx, mut xy, mut yy) = (0f32, 0f32, 0f32);
        for p in mids() {
            let d = p - mean;
            xx += d.x * d.x;
            xy += d.x * d.y;
            yy += d.y * d.y;
        }
        // The principal axis of the 2×2 covariance is at half the angle atan2(2xy, xx − yy).
        let axis = Vec2::from_angle(0.5 * (2.0 * xy).atan2(xx - yy));
        let away = mean - origin;
        dir = if axis.dot(away) < 0.0 { -axis } else { axis };
    }
    let deg = dir.y.atan2(dir.x).to_degrees().rem_euclid(360.0);
    // rem_euclid can round a tiny negative angle up to 360 itself.
    if deg >= 360.0 { 0.0 } else { deg }
}
