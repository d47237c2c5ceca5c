//! Fixtures shared by several test files (each one `mod common;`s this).

use bevy::math::Vec2;
use bevy_mudcrack::Lattice;
use bevy_mudcrack::SimParams;
use bevy_mudcrack::model::Kernel;

/// α = 1: nothing shrinks or moves, so a surface is settled from the start (and falls asleep at
/// its first sleep check).
#[allow(dead_code)]
pub fn settled() -> SimParams {
    SimParams {
        alpha: 1.0,
        ..SimParams::default()
    }
}

/// The foundation issue's flags: fast drying that cracks within a few hundred steps.
#[allow(dead_code)]
pub fn quick(kernel: Kernel) -> SimParams {
    SimParams {
        dt: 0.05,
        alpha: 0.7,
        damping: 0.99,
        shrink_rate: 0.1,
        kernel,
        ..SimParams::default()
    }
}

/// `SimParams::MUD` for small tori: stronger adhesion (k_s = 0.01, k/k_s = 100) so that a few
/// dozen spacings hold several cells, windows of radius 6, and no bound on relaxations per call.
#[allow(dead_code)]
pub fn small_mud(seed: u64) -> SimParams {
    SimParams {
        seed,
        solver: bevy_mudcrack::model::EquilibriumSolver::Local { radius: 6 },
        substrate: bevy_mudcrack::model::Substrate {
            stiffness: 0.01,
            ..bevy_mudcrack::model::Substrate::NONE
        },
        relaxation_budget: u32::MAX,
        ..SimParams::MUD
    }
}

/// The smallest lattice with a spring: a fixed point at the origin, a free point at (1, 0),
/// and one spring between them (rest length 1).
#[allow(dead_code)]
pub fn one_spring() -> Lattice {
    Lattice::from_parts(
        vec![Vec2::ZERO, Vec2::new(1.0, 0.0)],
        vec![true, false],
        vec![[0, 1]],
        vec![],
    )
    .unwrap()
}

/// Runs `f` on a thread of its own and returns its result, or fails the test with `what` in the
/// message when it has not finished within `seconds`: a test that waits on threads waking up
/// fails, instead of hanging, when one never does. (The bound is far above the run's time; the
/// stuck thread is left behind when the test fails.)
#[allow(dead_code)]
pub fn within<T: Send + 'static>(
    seconds: u64,
    what: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> T {
    use std::sync::mpsc;
    use std::time::Duration;
    let (send, receive) = mpsc::channel();
    let worker = std::thread::spawn(move || {
        let _ = send.send(f());
    });
    match receive.recv_timeout(Duration::from_secs(seconds)) {
        Ok(value) => value,
        // The thread ended without sending: it panicked, so pass its panic on.
        Err(mpsc::RecvTimeoutError::Disconnected) => match worker.join() {
            Err(panic) => std::panic::resume_unwind(panic),
            Ok(()) => unreachable!("the worker sends before it ends"),
        },
        Err(mpsc::RecvTimeoutError::Timeout) => {
            panic!("{what} did not finish within {seconds} s: a thread never woke up?")
        }
    }
}

/// The bits of every position of `points` (a surface's `points()`), to compare two runs
/// exactly.
#[allow(dead_code)]
pub fn position_bits(points: &bevy_mudcrack::model::PointArrays) -> Vec<[u32; 2]> {
    (points.positions.iter())
        .map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

/// A band executor that runs each job on its own scoped thread, counting the jobs.
#[allow(dead_code)]
pub struct ScopedThreads(pub std::sync::atomic::AtomicUsize);

#[cfg(feature = "unstable")]
impl bevy_mudcrack::model::fast::BandExecutor for ScopedThreads {
    fn run_all<J: bevy_mudcrack::model::fast::BandJob>(&self, jobs: impl Iterator<Item = J>) {
        std::thread::scope(|s| {
            for job in jobs {
                self.0.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                s.spawn(move || job.run());
            }
        });
    }
}
