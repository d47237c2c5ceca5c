//! The default parameters crack a patch into cells, not dust: a regression guard on the look.

use bevy_mudcrack::{Lattice, SimParams, Surface};

/// Sizes of the cells, largest first: groups of intact triangles (all three springs alive)
/// joined through shared springs. This is what a picture of the surface shows as mud.
fn cell_sizes(surface: &Surface) -> Vec<usize> {
    let lattice = surface.lattice();
    let alive = &surface.springs().alive;
    let intact: Vec<bool> = lattice
        .triangle_springs()
        .iter()
        .map(|t| t.iter().all(|&s| alive[s as usize]))
        .collect();
    let n = intact.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    // The intact triangle last seen on each spring.
    let mut owner = vec![usize::MAX; surface.springs().len()];
    for (t, springs) in lattice.triangle_springs().iter().enumerate() {
        if !intact[t] {
            continue;
        }
        for &s in springs {
            let other = owner[s as usize];
            if other != usize::MAX {
                let (ra, rb) = (root(&mut parent, t), root(&mut parent, other));
                parent[ra] = rb;
            }
            owner[s as usize] = t;
        }
    }
    let mut sizes = vec![0; n];
    for t in (0..n).filter(|&t| intact[t]) {
        sizes[root(&mut parent, t)] += 1;
    }
    let mut sizes: Vec<usize> = sizes.into_iter().filter(|&s| s > 0).collect();
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    sizes
}

#[test]
fn defaults_crack_a_patch_into_cells() {
    let lattice = Lattice::grid(64, 64).build().unwrap();
    let mut surface = Surface::new(lattice, SimParams::default()).unwrap();
    let mut first_break = None;
    for step in 1..=1500u32 {
        surface.step();
        if first_break.is_none() && surface.springs().broken > 0 {
            first_break = Some(step);
        }
    }
    // Nothing breaks in the first second of game time at 64 Hz; cracking is under way well
    // within 10 s.
    let first_break = first_break.expect("the defaults crack the patch");
    assert!(
        (64..640).contains(&first_break),
        "first break at step {first_break}"
    );

    let broken = surface.springs().broken as f64 / surface.springs().len() as f64;
    assert!((0.05..0.35).contains(&broken), "broken fraction {broken}");
    // Cells: several large groups of intact triangles, none holding most of the mud.
    let sizes = cell_sizes(&surface);
    let intact: usize = sizes.iter().sum();
    let cells = sizes.iter().filter(|&&s| s >= 40).count();
    eprintln!(
        "first break at step {first_break}, broken {broken:.3}, {cells} cells, largest {} of {intact}",
        sizes[0]
    );
    assert!(
        cells >= 6,
        "only {cells} cells of 40 triangles or more: {sizes:?}"
    );
    assert!(
        sizes[0] < intact / 3,
        "one cell holds {} of {intact} triangles",
        sizes[0]
    );
    assert!(surface.points().positions.iter().all(|p| p.is_finite()));
}
