//! The struct-of-arrays state of one surface: point and spring arrays, and why they could not
//! be built. Everything else in the model works on these types.

use std::fmt;

use bevy::math::Vec2;
use bevy::reflect::Reflect;
use bevy::reflect::std_traits::ReflectDefault;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::lattice::{AllocFailure, Lattice, LatticeError, gib, reserve_exact};
use super::params::{ParamError, SimParams};
use super::periodic::separation;

/// Point state, one entry per point in each array (struct of arrays).
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
#[reflect(Debug, Default, PartialEq)]
pub struct PointArrays {
    /// Positions x, in the surface's local XY plane.
    pub positions: Vec<Vec2>,
    /// Velocities v.
    pub velocities: Vec<Vec2>,
    /// Force accumulators F, zero between steps.
    pub forces: Vec<Vec2>,
    /// Masses m.
    pub masses: Vec<f32>,
    /// `true` where the point is held in place.
    pub fixed: Vec<bool>,
    /// Where each point's tether holds it to the ground ([`Substrate`](super::Substrate)):
    /// filled with the positions at the first step with a substrate; empty without one.
    pub anchors: Vec<Vec2>,
    /// `true` while a point's tether holds (false for fixed points and detached tethers);
    /// empty without a substrate.
    pub tethered: Vec<bool>,
}

impl PointArrays {
    /// Points at the lattice's initial positions, at rest, each of mass `mass`.
    ///
    /// # Panics
    ///
    /// If the allocator cannot provide the arrays; [`PointArrays::try_from_lattice`] returns
    /// an error instead.
    pub fn from_lattice(lattice: &Lattice, mass: f32) -> Self {
        Self::try_from_lattice(lattice, mass).unwrap_or_else(|e| panic!("{e}"))
    }

    /// [`PointArrays::from_lattice`], with an allocator failure returned as
    /// [`SurfaceError::OutOfMemory`] instead of aborting the process.
    pub fn try_from_lattice(lattice: &Lattice, mass: f32) -> Result<Self, SurfaceError> {
        let mut points = Self::default();
        points.try_refill(lattice, mass)?;
        Ok(points)
    }

    /// Puts the points back at the lattice's initial state, as [`PointArrays::try_from_lattice`]
    /// makes it, reusing the arrays' allocations (it allocates only where an array has less
    /// room than the lattice has points). On error every array is left empty.
    pub fn try_refill(&mut self, lattice: &Lattice, mass: f32) -> Result<(), SurfaceError> {
        let result = self.refill(lattice, mass);
        if result.is_err() {
            *self = Self::default();
        }
        result.map_err(SurfaceError::from)
    }

    fn refill(&mut self, lattice: &Lattice, mass: f32) -> Result<(), AllocFailure> {
        let n = lattice.point_count();
        self.positions.clear();
        reserve_exact(&mut self.positions, n, "point positions")?;
        self.positions.extend_from_slice(lattice.positions());
        for (v, what) in [
            (&mut self.velocities, "point velocities"),
            (&mut self.forces, "point forces"),
        ] {
            v.clear();
            reserve_exact(v, n, what)?;
            v.resize(n, Vec2::ZERO);
        }
        self.masses.clear();
        reserve_exact(&mut self.masses, n, "point masses")?;
        self.masses.resize(n, mass);
        self.fixed.clear();
        reserve_exact(&mut self.fixed, n, "fixed flags")?;
        self.fixed.extend_from_slice(lattice.fixed());
        self.untether();
        Ok(())
    }

    /// Forgets the substrate's tethers: they are made again, where the points are then, at the
    /// next step with a substrate (after a reset, and when a rewetted layer sticks anew).
    pub fn untether(&mut self) {
        self.anchors.clear();
        self.tethered.clear();
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// `true` when there are no points.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// Total kinetic energy Σ ½·m·|v|² of the free points.
    pub fn kinetic_energy(&self) -> f64 {
        // A fixed point's velocity is never used (a game may even have set it to NaN).
        self.velocities
            .iter()
            .zip(&self.masses)
            .zip(&self.fixed)
            .filter(|(_, fixed)| !**fixed)
            .map(|((v, &m), _)| 0.5 * m as f64 * v.as_dvec2().length_squared())
            .sum()
    }

    /// Total momentum Σ m·v.
    pub fn momentum(&self) -> bevy::math::DVec2 {
        self.velocities
            .iter()
            .zip(&self.masses)
            .map(|(v, &m)| v.as_dvec2() * m as f64)
            .sum()
    }
}

/// Spring state, one entry per spring in each array (struct of arrays).
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
#[reflect(Debug, Default, PartialEq)]
pub struct SpringArrays {
    /// The two point indices `[a, b]` of each spring.
    pub ends: Vec<[u32; 2]>,
    /// Current rest length L.
    pub rest_lengths: Vec<f32>,
    /// Initial rest length L0.
    pub initial_lengths: Vec<f32>,
    /// The length each rest length shrinks towards, α·L0.
    pub target_lengths: Vec<f32>,
    /// Stiffness k.
    pub stiffness: Vec<f32>,
    /// Breaking strain ε_T.
    pub breaking_strain: Vec<f32>,
    /// `false` once the spring has broken; a dead spring is never simulated again.
    pub alive: Vec<bool>,
    /// Number of dead springs.
    pub broken: usize,
    /// The lattice's period ([`Lattice::period`]): on a periodic lattice a spring's vector is
    /// the minimum image of `x_b − x_a`. `None` on the open plane.
    pub period: Option<Vec2>,
}

impl SpringArrays {
    /// The lattice's springs at their initial lengths, with k and ε_T drawn per spring, in
    /// spring order (k then ε_T), from a `Pcg64Mcg` seeded with `params.seed`.
    ///
    /// # Panics
    ///
    /// If the allocator cannot provide the arrays; [`SpringArrays::try_from_lattice`] returns
    /// an error instead.
    pub fn from_lattice(lattice: &Lattice, params: &SimParams) -> Self {
        Self::try_from_lattice(lattice, params).unwrap_or_else(|e| panic!("{e}"))
    }

    /// [`SpringArrays::from_lattice`] (the same contents, bit for bit, from the same draws),
    /// with an allocator failure returned as [`SurfaceError::OutOfMemory`] instead of aborting
    /// the process.
    pub fn try_from_lattice(lattice: &Lattice, params: &SimParams) -> Result<Self, SurfaceError> {
        let mut springs = Self::default();
        springs.try_refill(lattice, params)?;
        Ok(springs)
    }

    /// Puts the springs back at the lattice's initial state, redrawn from `params.seed`, as
    /// [`SpringArrays::try_from_lattice`] makes them, reusing the arrays' allocations (it
    /// allocates only where an array has less room than the lattice has springs). On error
    /// every array is left empty.
    pub fn try_refill(
        &mut self,
        lattice: &Lattice,
        params: &SimParams,
    ) -> Result<(), SurfaceError> {
        let result = self.refill(lattice, params);
        if result.is_err() {
            *self = Self::default();
        }
        result.map_err(SurfaceError::from)
    }

    fn refill(&mut self, lattice: &Lattice, params: &SimParams) -> Result<(), AllocFailure> {
        let n = lattice.spring_count();
        let l0 = lattice.initial_lengths();
        self.ends.clear();
        reserve_exact(&mut self.ends, n, "spring ends")?;
        self.ends.extend_from_slice(lattice.springs());
        for (v, what) in [
            (&mut self.rest_lengths, "rest lengths"),
            (&mut self.initial_lengths, "initial lengths"),
            (&mut self.target_lengths, "target lengths"),
            (&mut self.stiffness, "stiffnesses"),
            (&mut self.breaking_strain, "breaking strains"),
        ] {
            v.clear();
            reserve_exact(v, n, what)?;
        }
        self.alive.clear();
        reserve_exact(&mut self.alive, n, "alive flags")?;
        for (k, e) in spring_draws(params).take(n) {
            self.stiffness.push(k);
            self.breaking_strain.push(e);
        }
        self.rest_lengths.extend_from_slice(l0);
        self.initial_lengths.extend_from_slice(l0);
        self.target_lengths
            .extend(l0.iter().map(|&l0| params.alpha * l0));
        self.alive.resize(n, true);
        self.broken = 0;
        self.period = lattice.period();
        Ok(())
    }

    /// Rewetting: every rest length swells back towards its initial length L0 from now on (the
    /// shrink pass moves it towards its target, which becomes L0), and with `heal` > 0 every
    /// dead spring heals: it comes back to life unstressed (its rest length the current
    /// distance between its points, which then swells back towards L0 too, pulling the crack
    /// closed) with its breaking strain times `heal`, so a healed crack is weaker than the mud
    /// around it. `heal` = 0 leaves the cracks open. Returns the number of springs healed.
    /// [`SpringArrays::dry`] starts the next drying.
    ///
    /// The broken count is recounted from the alive flags, so it is right afterwards even where
    /// it disagreed with them before.
    pub fn rewet(&mut self, positions: &[Vec2], heal: f32) -> usize {
        self.target_lengths.clone_from(&self.initial_lengths);
        if !(heal > 0.0 && heal.is_finite()) {
            self.recount_broken();
            return 0;
        }
        let mut healed = 0;
        for i in 0..self.len() {
            if self.alive[i] {
                continue;
            }
            let l = self.vector(i, positions).length();
            if l > 0.0 && l.is_finite() {
                self.alive[i] = true;
                self.rest_lengths[i] = l;
                self.breaking_strain[i] *= heal;
                healed += 1;
            }
        }
        self.recount_broken();
        healed
    }

    /// Sets the broken count to the number of dead springs, whatever it was (the fields are
    /// public, so the two may have been made to disagree).
    fn recount_broken(&mut self) {
        self.broken = self.alive.iter().filter(|&&alive| !alive).count();
    }

    /// Breaks spring `spring`: it is never simulated again, as if it had broken, and the broken
    /// count goes up by one. `Ok(true)` if it was alive, `Ok(false)` if it was dead already.
    pub fn kill(&mut self, spring: usize) -> Result<bool, IndexOutOfRange> {
        let len = self.alive.len();
        let alive = (self.alive.get_mut(spring)).ok_or(IndexOutOfRange { index: spring, len })?;
        let was = std::mem::replace(alive, false);
        if was {
            self.broken += 1;
        }
        Ok(was)
    }

    /// Every rest length shrinks towards α·L0 from now on: drying again after
    /// [`SpringArrays::rewet`], or a new α.
    pub fn dry(&mut self, alpha: f32) {
        for (target, &l0) in self.target_lengths.iter_mut().zip(&self.initial_lengths) {
            *target = alpha * l0;
        }
    }

    /// Number of springs, live or dead.
    pub fn len(&self) -> usize {
        self.ends.len()
    }

    /// `true` when there are no springs.
    pub fn is_empty(&self) -> bool {
        self.ends.is_empty()
    }

    /// Brings back to life the springs of `broken` that are dead (a step taken back), keeping
    /// the broken count right; indices out of range are skipped.
    pub fn revive(&mut self, broken: &[u32]) {
        for &i in broken {
            if let Some(alive) = self.alive.get_mut(i as usize)
                && !*alive
            {
                *alive = true;
                self.broken = self.broken.saturating_sub(1);
            }
        }
    }

    /// Number of live springs (none where the broken count was set above the number of
    /// springs).
    pub fn live(&self) -> usize {
        self.len().saturating_sub(self.broken)
    }

    /// Strain ε = (ℓ − L)/L of spring `i` at the given point positions.
    #[inline]
    pub fn strain(&self, i: usize, positions: &[Vec2]) -> f32 {
        let l = self.vector(i, positions).length();
        (l - self.rest_lengths[i]) / self.rest_lengths[i]
    }

    /// The vector of spring `i` from its end `a` to its end `b` at the given point positions:
    /// `x_b − x_a`, or its minimum image on a periodic lattice.
    #[inline]
    pub fn vector(&self, i: usize, positions: &[Vec2]) -> Vec2 {
        let [a, b] = self.ends[i];
        separation(positions[a as usize], positions[b as usize], self.period)
    }

    /// Largest strain over live springs (`None` if every spring is dead).
    pub fn max_strain(&self, positions: &[Vec2]) -> Option<f32> {
        (0..self.len())
            .filter(|&i| self.alive[i])
            .map(|i| self.strain(i, positions))
            .reduce(f32::max)
    }
}

/// The per-spring draws `(k, ε_T)` of `params`, spring after spring: a `Pcg64Mcg` seeded with
/// `params.seed` gives k then ε_T for each spring in turn ([`SpringArrays::try_from_lattice`]).
pub(crate) fn spring_draws(params: &SimParams) -> impl Iterator<Item = (f32, f32)> + use<> {
    let mut rng = Pcg64Mcg::seed_from_u64(params.seed);
    let (stiffness, breaking_strain) = (params.stiffness, params.breaking_strain);
    std::iter::repeat_with(move || {
        let k = stiffness.lerp(rng.random::<f32>());
        (k, breaking_strain.lerp(rng.random::<f32>()))
    })
}

/// An index past the end of a state array.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IndexOutOfRange {
    /// The index asked for.
    pub index: usize,
    /// The array's length.
    pub len: usize,
}

impl fmt::Display for IndexOutOfRange {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "index {} is out of range for {} entries",
            self.index, self.len
        )
    }
}

impl std::error::Error for IndexOutOfRange {}

/// Why a surface could not be built.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum SurfaceError {
    /// The lattice is invalid.
    Lattice(LatticeError),
    /// A parameter is out of range.
    Params(ParamError),
    /// The allocator could not provide memory for one of the surface's state arrays.
    OutOfMemory {
        /// Which array.
        what: &'static str,
        /// Bytes asked for.
        bytes: u64,
    },
}

impl From<AllocFailure> for SurfaceError {
    fn from(e: AllocFailure) -> Self {
        Self::OutOfMemory {
            what: e.what,
            bytes: e.bytes,
        }
    }
}

impl fmt::Display for SurfaceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Lattice(e) => e.fmt(f),
            Self::Params(e) => e.fmt(f),
            Self::OutOfMemory { what, bytes } => write!(
                f,
                "out of memory: could not allocate {bytes} bytes ({:.2} GiB) for the surface's {what}",
                gib(*bytes)
            ),
        }
    }
}

impl std::error::Error for SurfaceError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Lattice(e) => Some(e),
            Self::Params(e) => Some(e),
            Self::OutOfMemory { .. } => None,
        }
    }
}

impl From<LatticeError> for SurfaceError {
    fn from(e: LatticeError) -> Self {
        Self::Lattice(e)
    }
}

impl From<ParamError> for SurfaceError {
    fn from(e: ParamError) -> Self {
        Self::Params(e)
    }
}
