//! `Surface`'s state behind checked accessors: what a caller edits is honoured by every kernel,
//! and what would break the state cannot be edited.

use bevy_mudcrack::model::{Kernel, Shrink, SpringArrays};
use bevy_mudcrack::{Lattice, SimParams, Surface};

fn fast_surface() -> Surface {
    let lattice = Lattice::grid(20, 20).build().unwrap();
    let params = SimParams {
        kernel: Kernel::Fast,
        seed: 5,
        ..SimParams::default()
    };
    Surface::new(lattice, params).unwrap()
}

#[test]
fn one_edited_rest_length_is_honoured_by_the_fast_kernel() {
    let mut surface = fast_surface();
    // A few steps first: the fast kernel has found that every rest length is the same and
    // reads one value for all of them.
    surface.run(5);
    let i = surface.springs().len() / 2;
    let uniform = surface.springs().rest_lengths[0];
    let edited = surface.springs().rest_lengths[i] * 0.8;
    surface.rest_lengths_mut()[i] = edited;
    let target = surface.springs().target_lengths[i];
    surface.step();
    let shrink = Shrink::of(surface.params(), 1);
    let rest = &surface.springs().rest_lengths;
    assert_eq!(
        rest[i].to_bits(),
        shrink.apply(edited, target).to_bits(),
        "spring {i}: the edited length {edited} shrank to {}, not the shared one",
        rest[i]
    );
    let others = shrink.apply(uniform, surface.springs().target_lengths[0]);
    assert_eq!(rest[0].to_bits(), others.to_bits());
    // And on: the edited spring goes on shrinking from its own length.
    let (before, target) = (rest[i], surface.springs().target_lengths[i]);
    surface.step();
    assert_eq!(
        surface.springs().rest_lengths[i].to_bits(),
        shrink.apply(before, target).to_bits()
    );
}

#[test]
fn the_checked_mutators_change_values_but_no_length() {
    let mut surface = fast_surface();
    let (n, m) = (surface.points().len(), surface.springs().len());
    assert_eq!(surface.positions_mut().len(), n);
    assert_eq!(surface.velocities_mut().len(), n);
    assert_eq!(surface.masses_mut().len(), n);
    assert_eq!(surface.fixed_mut().len(), n);
    assert_eq!(surface.rest_lengths_mut().len(), m);
    assert_eq!(surface.stiffness_mut().len(), m);
    assert_eq!(surface.breaking_strain_mut().len(), m);
    // Killing keeps the broken count right, and says whether the spring was alive.
    assert_eq!(surface.kill(3), Ok(true));
    assert_eq!(surface.kill(3), Ok(false));
    assert_eq!(surface.springs().broken, 1);
    assert!(!surface.springs().alive[3]);
    let past = surface.kill(m).unwrap_err();
    assert_eq!((past.index, past.len), (m, m));
    assert!(past.to_string().contains(&m.to_string()), "{past}");
    surface.step();
    assert!(surface.state_error().is_none());
    assert!(!surface.springs().alive[3], "a killed spring stays dead");
}

#[test]
fn rewet_keeps_the_broken_count_of_the_alive_flags() {
    let lattice = Lattice::grid(6, 6).build().unwrap();
    let mut springs = SpringArrays::from_lattice(&lattice, &SimParams::default());
    // A count that disagrees with the flags (the fields are public): two dead springs, a
    // count of none.
    springs.alive[3] = false;
    springs.alive[7] = false;
    assert_eq!(springs.broken, 0);
    assert_eq!(springs.rewet(lattice.positions(), 0.5), 2);
    assert_eq!(springs.broken, 0);
    assert!(springs.alive.iter().all(|&a| a));
    // A count above the dead springs: rewetting recounts it.
    springs.alive[1] = false;
    springs.broken = 40;
    assert_eq!(
        springs.rewet(lattice.positions(), 0.0),
        0,
        "heal 0 heals nothing"
    );
    assert_eq!(springs.broken, 1);
    assert_eq!(springs.rewet(lattice.positions(), 1.0), 1);
    assert_eq!((springs.broken, springs.live()), (0, springs.len()));
}
