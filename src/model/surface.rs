//! The struct-of-arrays state of one surface.

use std::fmt;
use std::sync::Arc;

use glam::Vec2;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use super::fast::{BandExecutor, FastGrid, Sequential};
use super::lattice::{AllocFailure, Lattice, LatticeError, gib, reserve_exact};
use super::params::{Kernel, ParamError, Scheme, SimParams, Substeps};
use super::step;

/// Point state, one entry per point in each array (struct of arrays).
#[derive(Clone, Debug, Default, PartialEq)]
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
        Ok(())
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
    pub fn momentum(&self) -> glam::DVec2 {
        self.velocities
            .iter()
            .zip(&self.masses)
            .map(|(v, &m)| v.as_dvec2() * m as f64)
            .sum()
    }
}

/// Spring state, one entry per spring in each array (struct of arrays).
#[derive(Clone, Debug, Default, PartialEq)]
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
        let mut rng = Pcg64Mcg::seed_from_u64(params.seed);
        for _ in 0..n {
            self.stiffness
                .push(params.stiffness.lerp(rng.random::<f32>()));
            self.breaking_strain
                .push(params.breaking_strain.lerp(rng.random::<f32>()));
        }
        self.rest_lengths.extend_from_slice(l0);
        self.initial_lengths.extend_from_slice(l0);
        self.target_lengths
            .extend(l0.iter().map(|&l0| params.alpha * l0));
        self.alive.resize(n, true);
        self.broken = 0;
        Ok(())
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

    /// Number of live springs.
    pub fn live(&self) -> usize {
        self.len() - self.broken
    }

    /// Strain ε = (ℓ − L)/L of spring `i` at the given point positions.
    #[inline]
    pub fn strain(&self, i: usize, positions: &[Vec2]) -> f32 {
        let [a, b] = self.ends[i];
        let l = positions[a as usize].distance(positions[b as usize]);
        (l - self.rest_lengths[i]) / self.rest_lengths[i]
    }

    /// Largest strain over live springs (`None` if every spring is dead).
    pub fn max_strain(&self, positions: &[Vec2]) -> Option<f32> {
        (0..self.len())
            .filter(|&i| self.alive[i])
            .map(|i| self.strain(i, positions))
            .reduce(f32::max)
    }
}

/// The fast kernel's workspace for this surface, made on first use, when the parameters ask
/// for the fast kernel and it applies (a grid lattice, the seed scheme, one substep); else
/// `None`, and the plain passes run.
pub fn fast_grid<'a>(
    slot: &'a mut Option<FastGrid>,
    lattice: &Lattice,
    params: &SimParams,
    bands: usize,
) -> Option<&'a mut FastGrid> {
    let layout = lattice.grid_layout().filter(|_| fast_applies(params))?;
    if slot
        .as_ref()
        .is_none_or(|f| f.layout() != layout || f.requested_bands() != bands)
    {
        *slot = Some(FastGrid::new(layout, bands));
    }
    slot.as_mut()
}

/// `true` when the parameters ask for the fast kernel and it can run them: the seed scheme with
/// one substep (on a grid lattice).
pub fn fast_applies(params: &SimParams) -> bool {
    params.kernel == Kernel::Fast
        && params.scheme == Scheme::Seed
        && params.substeps == Substeps::Fixed(1)
}

/// Why a surface could not be built.
#[derive(Clone, Debug, PartialEq)]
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

/// One simulated surface outside of Bevy: its lattice, parameters and state.
///
/// The plugin keeps the same state in components of one entity; this type serves tests,
/// benchmarks and programs that do not use an ECS.
#[derive(Clone, Debug)]
pub struct Surface {
    lattice: Arc<Lattice>,
    params: SimParams,
    /// Point state.
    pub points: PointArrays,
    /// Spring state.
    pub springs: SpringArrays,
    /// Simulated time, in seconds (steps × Δt).
    pub time: f64,
    /// Steps taken since construction or the last reset.
    pub steps: u64,
    /// Springs that broke during the last step, in the order they broke.
    pub last_breaks: Vec<u32>,
    /// Scratch of the checked step ([`super::schemes::advance`]) used by the exact and
    /// quasistatic schemes, substeps and [`Surface::try_step`].
    workspace: super::schemes::SchemeWorkspace,
    /// Why the surface stopped, once a checked step diverged (cleared by [`Surface::reset`]).
    divergence: Option<super::stability::Divergence>,
    /// Workspace of the fast kernel, made at its first step.
    fast: Option<FastGrid>,
}

impl Surface {
    /// A surface at rest on `lattice`, after validating `params`; an allocator failure is
    /// returned as [`SurfaceError::OutOfMemory`].
    pub fn new(lattice: impl Into<Arc<Lattice>>, params: SimParams) -> Result<Self, SurfaceError> {
        params.validate()?;
        let lattice = lattice.into();
        Ok(Self {
            points: PointArrays::try_from_lattice(&lattice, params.mass)?,
            springs: SpringArrays::try_from_lattice(&lattice, &params)?,
            lattice,
            params,
            time: 0.0,
            steps: 0,
            last_breaks: Vec::new(),
            workspace: Default::default(),
            divergence: None,
            fast: None,
        })
    }

    /// The lattice the surface was built on.
    pub fn lattice(&self) -> &Arc<Lattice> {
        &self.lattice
    }

    /// The parameters.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Returns to the initial state, redrawing the springs from `seed` (or the current seed).
    ///
    /// # Panics
    ///
    /// If the state arrays lost their room and the allocator cannot provide it again;
    /// [`Surface::try_reset`] returns an error instead.
    pub fn reset(&mut self, seed: Option<u64>) {
        if let Err(e) = self.try_reset(seed) {
            panic!("resetting the surface: {e}");
        }
    }

    /// [`Surface::reset`], in place: the state arrays keep their allocations, so this only
    /// allocates (fallibly) where an array was shrunk from outside. On error the arrays are
    /// left empty and the surface must be reset again before it is stepped.
    pub fn try_reset(&mut self, seed: Option<u64>) -> Result<(), SurfaceError> {
        if let Some(seed) = seed {
            self.params.seed = seed;
        }
        self.points.try_refill(&self.lattice, self.params.mass)?;
        self.springs.try_refill(&self.lattice, &self.params)?;
        self.time = 0.0;
        self.steps = 0;
        self.last_breaks.clear();
        self.workspace.clear();
        self.divergence = None;
        Ok(())
    }

    /// Advances one step of the seed scheme: forces (and breaking), shrink, integrate, with
    /// the [`Kernel`] the parameters choose, on the calling thread.
    pub fn step(&mut self) {
        self.step_with(&Sequential);
    }

    /// Like [`Surface::step`], running the fast kernel's bands on `executor`.
    pub fn step_with(&mut self, executor: &impl BandExecutor) {
        self.step_with_bands(executor, 1);
    }

    /// Like [`Surface::step_with`], the fast kernel's rows split into `bands` bands (the result
    /// does not depend on it).
    pub fn step_with_bands(&mut self, executor: &impl BandExecutor, bands: usize) {
        if self.divergence.is_some() || self.state_error().is_some() {
            // Stopped by a checked step that diverged, or arrays that no longer fit the
            // lattice: stays put until reset.
            return;
        }
        if !matches!(self.params.scheme, super::params::Scheme::Seed)
            || self.params.substeps != super::params::Substeps::Fixed(1)
        {
            // Other schemes and substep settings take the checked step; a surface that
            // diverged stays where it was (see `Surface::divergence`).
            let _ = self.try_step();
            return;
        }
        self.last_breaks.clear();
        if let Some(fast) = fast_grid(&mut self.fast, &self.lattice, &self.params, bands) {
            fast.step(
                &mut self.points,
                &mut self.springs,
                &self.params,
                &mut self.last_breaks,
                executor,
            );
        } else {
            step::accumulate_forces(&mut self.points, &mut self.springs, &mut self.last_breaks);
            step::shrink_rest_lengths(&mut self.springs, &self.params);
            step::integrate(&mut self.points, &self.params);
        }
        self.steps += 1;
        self.time += self.params.dt as f64;
    }

    /// Advances `n` steps.
    pub fn run(&mut self, n: u64) {
        for _ in 0..n {
            self.step();
        }
    }

    /// One checked step of any scheme through [`super::schemes::advance`]: on success the
    /// clock advances; on divergence the state stays the last good one, the surface stops
    /// (every later step does nothing until [`Surface::reset`]) and the error is returned.
    ///
    /// With the seed scheme and one substep the new state is bit for bit that of the plain
    /// passes ([`super::params::Kernel::Plain`]).
    pub fn try_step(&mut self) -> Result<super::schemes::StepInfo, super::stability::Divergence> {
        if let Some(d) = &self.divergence {
            return Err(d.clone());
        }
        self.last_breaks.clear();
        if self.state_error().is_some() {
            // Arrays replaced from outside by ones that do not fit the lattice: no step (see
            // `Surface::state_error`).
            return Ok(super::schemes::StepInfo::default());
        }
        let result = super::schemes::advance(
            &mut self.points,
            &mut self.springs,
            &self.params,
            &mut self.workspace,
            &mut self.last_breaks,
        );
        match &result {
            // A quasistatic step still under way completes (and advances the clock) later.
            Ok(info) if !info.complete => {}
            Ok(_) => {
                self.steps += 1;
                self.time += self.params.dt as f64;
            }
            Err(d) => self.divergence = Some(d.clone()),
        }
        result
    }

    /// Why the surface takes no step, if its public arrays were changed to lengths that do not
    /// fit its lattice ([`check_shapes`](super::health::check_shapes)); [`Surface::reset`]
    /// rebuilds them. While this is `Some`, [`Surface::step`] does nothing and
    /// [`Surface::try_step`] returns a [`StepInfo`](super::schemes::StepInfo) with
    /// `complete: false` and no substeps.
    pub fn state_error(&self) -> Option<super::health::StateError> {
        super::health::check_shapes(&self.lattice, &self.points, &self.springs).err()
    }

    /// Why the surface stopped, if a checked step diverged.
    pub fn divergence(&self) -> Option<&super::stability::Divergence> {
        self.divergence.as_ref()
    }

    /// The stable step of the current state ([`super::stability::stable_step`]).
    pub fn stable_step(&self) -> super::stability::StableStep {
        super::stability::stable_step(&self.points, &self.springs, &self.params)
    }
}
