//! [`Surface`]: one surface's state with the driver that steps it, for programs without an ECS.

use std::sync::Arc;

use super::fast::{BandExecutor, FastGrid, Sequential};
use super::lattice::Lattice;
use super::params::{Kernel, Scheme, SimParams, Substeps};
pub use super::state::{PointArrays, SpringArrays, SurfaceError};
use super::step;
use super::substrate;

/// The fast kernel's workspace for this surface, made on first use, when the parameters ask
/// for the fast kernel and it applies (a grid lattice or a shape cut from one, the seed
/// scheme, one substep); else
/// `None`, and the plain passes run.
pub(crate) fn fast_grid<'a>(
    slot: &'a mut Option<FastGrid>,
    lattice: &Lattice,
    params: &SimParams,
    bands: usize,
) -> Option<&'a mut FastGrid> {
    let grid = lattice.grid_rows().filter(|_| fast_applies(params))?;
    let same_grid = |f: &FastGrid| Arc::ptr_eq(f.grid_rows(), grid) || **f.grid_rows() == **grid;
    if slot
        .as_ref()
        .is_none_or(|f| !same_grid(f) || f.requested_bands() != bands)
    {
        // Another band split of the same grid keeps counting its steps, so the kinetic energy
        // is measured on the same steps whatever the threads.
        let steps = (slot.as_ref())
            .filter(|f| same_grid(f))
            .map_or(0, FastGrid::steps);
        *slot = Some(FastGrid::for_rows(grid.clone(), bands).with_steps(steps));
    }
    slot.as_mut()
}

/// `true` when the parameters ask for the fast kernel and it can run them: the seed scheme with
/// one substep and no substrate (on a grid lattice).
pub(crate) fn fast_applies(params: &SimParams) -> bool {
    params.kernel == Kernel::Fast
        && !params.substrate.is_active()
        && params.scheme == Scheme::Original
        && params.substeps == Substeps::Fixed(1)
}

/// One simulated surface outside of Bevy: its lattice, parameters and state.
///
/// The plugin keeps the same state in components of one entity; this type serves tests,
/// benchmarks and programs that do not use an ECS.
#[derive(Clone, Debug)]
pub struct Surface {
    pub(crate) lattice: Arc<Lattice>,
    pub(crate) params: SimParams,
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
    pub(crate) workspace: super::schemes::SchemeWorkspace,
    /// Why the surface stopped, once a checked step diverged (cleared by [`Surface::reset`]).
    pub(crate) divergence: Option<super::divergence::Divergence>,
    /// Workspace of the fast kernel, made at its first step.
    pub(crate) fast: Option<FastGrid>,
}

impl Surface {
    /// Rewets the surface (a wet/dry cycle): rest lengths swell back towards L0, dead springs
    /// heal to `heal` times their breaking strain (0: cracks stay open; see
    /// [`SpringArrays::rewet`]), and the substrate's tethers are made again where the points
    /// are now (the wet layer sticks to the ground anew). Call [`Surface::dry`] to dry it again.
    /// Returns the number of springs healed.
    pub fn rewet(&mut self, heal: f32) -> usize {
        let healed = self.springs.rewet(&self.points.positions, heal);
        self.points.untether();
        self.changed_from_outside();
        healed
    }

    /// Starts the next drying after [`Surface::rewet`]: rest lengths shrink towards α·L0 again.
    pub fn dry(&mut self) {
        self.springs.dry(self.params.alpha);
        self.changed_from_outside();
    }

    /// Forgets what the kernels cached about the rest lengths and targets.
    fn changed_from_outside(&mut self) {
        self.workspace.clear();
        if let Some(fast) = self.fast.as_mut() {
            fast.forget_uniform_rest();
        }
    }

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

    /// How one substep of the surface's next step shrinks its rest lengths (for
    /// [`SleepSettings::is_settled_with`](crate::plugin::SleepSettings::is_settled_with)):
    /// its scheme's update, with as many substeps as the next step takes as far as is known
    /// now (automatic substeps: those of the cached stable step, else 1).
    pub fn shrink(&self) -> super::schemes::Shrink {
        self.workspace
            .shrink(&self.points, &self.springs, &self.params)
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
    #[doc(hidden)]
    pub fn step_with(&mut self, executor: &impl BandExecutor) {
        self.step_with_bands(executor, 1);
    }

    /// Like [`Surface::step_with`], the fast kernel's rows split into `bands` bands (the result
    /// does not depend on it).
    #[doc(hidden)]
    pub fn step_with_bands(&mut self, executor: &impl BandExecutor, bands: usize) {
        if self.divergence.is_some() || self.state_error().is_some() {
            // Stopped by a checked step that diverged, or arrays that no longer fit the
            // lattice: stays put until reset.
            return;
        }
        if !matches!(self.params.scheme, super::params::Scheme::Original)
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
            substrate::tether_forces(
                &mut self.points,
                &self.params.substrate,
                self.springs.period,
            );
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
    pub fn try_step(&mut self) -> Result<super::schemes::StepInfo, super::divergence::Divergence> {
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
    pub fn divergence(&self) -> Option<&super::divergence::Divergence> {
        self.divergence.as_ref()
    }

    /// The stable step of the current state ([`super::stability::stable_step`]).
    pub fn stable_step(&self) -> super::stability::StableStep {
        super::stability::stable_step(&self.points, &self.springs, &self.params)
    }
}
