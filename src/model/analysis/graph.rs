//! The crack network as a graph: its nodes are the broken triangles (specks left out), and
//! every dead spring between two of them is an edge between their centroids. A node of degree
//! 1 is a tip, 2 a path, 3 a junction; chains of path nodes are contracted into polylines, and
//! dangling ends shorter than [`PRUNE_LENGTH`] spacings are pruned away.

use std::ops::Range;

use bevy::math::Vec2;

use super::topology::Topology;

/// Dangling ends (a polyline from a junction to a tip that is not on the rim) shorter than
/// this many spacings, measured along the polyline through the triangles' centroids, are
/// pruned: they are the stubs a crack leaves where a few springs beside it broke.
pub const PRUNE_LENGTH: f32 = 2.0;

/// At most this many rounds of pruning (each round can turn a junction into a path and so
/// expose a new dangling end).
const PRUNE_ROUNDS: usize = 16;

/// A contracted chain of the crack graph.
#[derive(Clone, Debug)]
pub(crate) struct Polyline {
    /// Its nodes (triangles), first and last included, in [`CrackGraph::nodes`].
    pub nodes: Range<usize>,
    /// `true` for a closed loop of path nodes (its first node is repeated at the end).
    pub closed: bool,
}

/// The crack graph after pruning.
pub(crate) struct CrackGraph {
    /// `true` for each triangle that is a node.
    pub in_graph: Vec<bool>,
    /// Degree of each node (0 for triangles that are not nodes).
    pub degree: Vec<u8>,
    /// The polylines' nodes, one after the other.
    pub nodes: Vec<u32>,
    /// The polylines, in order of their first node, then first edge.
    pub lines: Vec<Polyline>,
}

impl CrackGraph {
    /// Builds the graph of the triangles `nodes` selects, then prunes it.
    pub fn build(topo: &Topology, alive: &[bool], mut in_graph: Vec<bool>) -> Self {
        let n = topo.triangle_count();
        let mut degree = vec![0u8; n];
        let mut visited = vec![false; alive.len()];
        let mut graph = Self {
            in_graph: Vec::new(),
            degree: Vec::new(),
            nodes: Vec::new(),
            lines: Vec::new(),
        };
        for _ in 0..PRUNE_ROUNDS {
            degrees(topo, alive, &in_graph, &mut degree);
            graph.trace(topo, alive, &in_graph, &degree, &mut visited);
            let mut pruned = false;
            for line in &graph.lines {
                let nodes = &graph.nodes[line.nodes.clone()];
                let (first, last) = (nodes[0], nodes[nodes.len() - 1]);
                let dangling = |junction: u32, tip: u32| {
                    degree[junction as usize] == 3
                        && degree[tip as usize] == 1
                        && !topo.touches_rim(tip)
                };
                let cut = if dangling(first, last) {
                    1..nodes.len()
                } else if dangling(last, first) {
                    0..nodes.len() - 1
                } else {
                    continue;
                };
                if length(topo, nodes) < PRUNE_LENGTH * topo.spacing {
                    for &t in &nodes[cut] {
                        in_graph[t as usize] = false;
                    }
                    pruned = true;
                }
            }
            if !pruned {
                break;
            }
        }
        graph.in_graph = in_graph;
        graph.degree = degree;
        graph
    }

    /// Contracts the graph into polylines (replacing `self.nodes` and `self.lines`).
    fn trace(
        &mut self,
        topo: &Topology,
        alive: &[bool],
        in_graph: &[bool],
        degree: &[u8],
        visited: &mut [bool],
    ) {
        self.nodes.clear();
        self.lines.clear();
        visited.fill(false);
        let springs = topo.lattice.triangle_springs();
        // Open polylines start at every node that is not a path node; then what is left of
        // the path nodes are closed loops.
        for pass in 0..2 {
            for t in 0..topo.triangle_count() as u32 {
                let d = degree[t as usize];
                let start_here = if pass == 0 { d != 2 } else { d == 2 };
                if !start_here || !in_graph[t as usize] {
                    continue;
                }
                for &s in &springs[t as usize] {
                    let Some(next) = edge(topo, alive, in_graph, s, t) else {
                        continue;
                    };
                    if visited[s as usize] {
                        continue;
                    }
                    let begin = self.nodes.len();
                    self.nodes.push(t);
                    let (mut at, mut via) = (next, s);
                    loop {
                        visited[via as usize] = true;
                        self.nodes.push(at);
                        if degree[at as usize] != 2 || (pass == 1 && at == t) {
                            break;
                        }
                        let Some((s2, n2)) = springs[at as usize].iter().find_map(|&s2| {
                            (s2 != via)
                                .then(|| edge(topo, alive, in_graph, s2, at).map(|n| (s2, n)))
                                .flatten()
                        }) else {
                            break;
                        };
                        at = n2;
                        via = s2;
                    }
                    self.lines.push(Polyline {
                        nodes: begin..self.nodes.len(),
                        closed: pass == 1,
                    });
                }
            }
        }
    }

    /// The centroids of a polyline's nodes, each at its periodic copy nearest the one before on
    /// a periodic lattice.
    pub fn points<'a>(
        &'a self,
        topo: &'a Topology,
        line: &Polyline,
    ) -> impl Iterator<Item = Vec2> + 'a {
        let nodes = &self.nodes[line.nodes.clone()];
        let first = nodes
            .first()
            .map_or(Vec2::ZERO, |&t| topo.centroids[t as usize]);
        nodes.iter().scan(first, |last, &t| {
            *last = topo.centroid_near(*last, t);
            Some(*last)
        })
    }
}

/// The node across dead spring `s` from node `t`, when that is a node too.
pub(crate) fn edge(
    topo: &Topology,
    alive: &[bool],
    in_graph: &[bool],
    s: u32,
    t: u32,
) -> Option<u32> {
    if alive[s as usize] {
        return None;
    }
    topo.across(s, t).filter(|&u| in_graph[u as usize])
}

/// Fills in every triangle's degree in the graph of `in_graph`.
fn degrees(topo: &Topology, alive: &[bool], in_graph: &[bool], degree: &mut [u8]) {
    for (t, springs) in topo.lattice.triangle_springs().iter().enumerate() {
        degree[t] = if in_graph[t] {
            springs
                .iter()
                .filter(|&&s| edge(topo, alive, in_graph, s, t as u32).is_some())
                .count() as u8
        } else {
            0
        };
    }
}

/// Length of the path through the centroids of `nodes`.
pub(crate) fn length(topo: &Topology, nodes: &[u32]) -> f32 {
    nodes
        .windows(2)
        .map(|w| {
            let a = topo.centroids[w[0] as usize];
            topo.lattice
                .separation(a, topo.centroids[w[1] as usize])
                .length()
        })
        .sum()
}
