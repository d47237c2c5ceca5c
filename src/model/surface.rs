//! [`Surface`]: one surface's state with the driver that steps it, for programs without an ECS.

use std::sync::Arc;

use bevy::math::Vec2;

use super::fast::{BandExecutor, FastGrid, Sequential};
use super::lattice::Lattice;
use super::params::{Kernel, Scheme, SimParams, Substeps};
pub use super::state::{IndexOutOfRange, PointArrays, SpringArrays, SurfaceError};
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

/// `true` when the parameters ask for the fast kernel and it can run them: the original scheme with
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
///
/// The state is read through [`Surface::points`] and [`Surface::springs`], and changed through
/// accessors that hand out slices of values (positions, velocities, masses, fixed flags, rest
/// lengths, stiffness, breaking strains) or break a spring ([`Surface::kill`]), as the plugin's
/// [`SurfacePoints`](crate::plugin::SurfacePoints) and
/// [`SurfaceSprings`](crate::plugin::SurfaceSprings) do: no length, spring end or broken count
/// can be changed from outside, so the arrays always fit the lattice and every kernel can rely
/// on them. A spring's ends, for instance, cannot be rewired:
///
/// ```compile_fail
/// # use bevy_mudcrack::{Lattice, SimParams, Surface};
/// let mut surface = Surface::new(Lattice::grid(4, 4).build()?, SimParams::default())?;
/// surface.springs.ends[0] = [0, 9999];
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// while its values can be changed:
///
/// ```
/// # use bevy_mudcrack::{Lattice, SimParams, Surface};
/// let mut surface = Surface::new(Lattice::grid(4, 4).build()?, SimParams::default())?;
/// surface.rest_lengths_mut()[0] *= 0.99;
/// surface.kill(1)?;
/// surface.step();
/// assert!(!surface.springs().alive[1]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct Surface {
    pub(crate) lattice: Arc<Lattice>,
    pub(crate) params: SimParams,
    /// Point state.
    pub(crate) points: PointArrays,
    /// Spring state.
    pub(crate) springs: SpringArrays,
    /// Simulated time, in seconds (steps × Δt).
    pub time: f64,
    /// Steps taken since construction or the last reset.
    pub steps: u64,
    /// Springs that broke during the last step, in the order they broke.
    pub(crate) last_breaks: Vec<u32>,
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

    /// The point state (positions, velocities, forces, masses, fixed flags, tethers).
    pub fn points(&self) -> &PointArrays {
        &self.points
    }

    /// The spring state (ends, rest lengths, stiffness, breaking strains, alive flags).
    pub fn springs(&self) -> &SpringArrays {
        &self.springs
    }

    /// The springs that broke during the last step, in the order they broke.
    pub fn last_breaks(&self) -> &[u32] {
        &self.last_breaks
    }

    /// Positions x, to move points by hand. A position set to NaN or infinity stops the
    /// surface at its next checked step, like any divergence.
    pub fn positions_mut(&mut self) -> &mut [Vec2] {
        &mut self.points.positions
    }

    /// Velocities v.
    pub fn velocities_mut(&mut self) -> &mut [Vec2] {
        &mut self.points.velocities
    }

    /// Masses m. The cached stable step is recomputed at the next step that uses one.
    pub fn masses_mut(&mut self) -> &mut [f32] {
        self.workspace.forget_figures();
        &mut self.points.masses
    }

    /// Fixed flags: `true` holds a point in place.
    pub fn fixed_mut(&mut self) -> &mut [bool] {
        self.workspace.forget_figures();
        &mut self.points.fixed
    }

    /// Rest lengths L, spring by spring. The fast kernel then checks every rest length again
    /// at its next step, instead of reading the one value they shared.
    pub fn rest_lengths_mut(&mut self) -> &mut [f32] {
        if let Some(fast) = self.fast.as_mut() {
            fast.forget_uniform_rest();
        }
        self.workspace.forget_figures();
        &mut self.springs.rest_lengths
    }

    /// Stiffness k, spring by spring. The cached stable step and energy bound are recomputed
    /// at the next step that uses them.
    pub fn stiffness_mut(&mut self) -> &mut [f32] {
        self.workspace.forget_figures();
        &mut self.springs.stiffness
    }

    /// Breaking strains ε_T, spring by spring. The cached energy bound is recomputed at the
    /// next checked step.
    pub fn breaking_strain_mut(&mut self) -> &mut [f32] {
        self.workspace.forget_figures();
        &mut self.springs.breaking_strain
    }

    /// Breaks spring `spring`: it is never simulated again, as if it had broken (it is not
    /// added to [`Surface::last_breaks`]). `Ok(true)` if it was alive, `Ok(false)` if it was
    /// dead already.
    pub fn kill(&mut self, spring: usize) -> Result<bool, IndexOutOfRange> {
        self.springs.kill(spring)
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

    /// Advances one step of the original scheme: forces (and breaking), shrink, integrate, with
    /// the [`Kernel`] the parameters choose, on the calling thread.
    pub fn step(&mut self) {
        self.step_with(&Sequential);
    }

    /// Like [`Surface::step`], running the fast kernel's bands on `executor`.
    pub(crate) fn step_with(&mut self, executor: &impl BandExecutor) {
        self.step_with_bands(executor, 1);
    }

    unstable_pub! {
        /// Like [`Surface::step_with`], the fast kernel's rows split into `bands` bands (the result
        /// does not depend on it).
        fn step_with_bands(&mut self, executor: &impl BandExecutor, bands: usize) {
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
            self.steps = self.steps.saturating_add(1);
            self.time += self.params.dt as f64;
        }
    }

    /// Bounds the time a quasistatic step spends relaxing in one [`Surface::try_step`]: none
    /// but the call's first relaxation starts after `deadline` (`None`, the default: only
    /// [`SimParams::relaxation_budget`](super::SimParams::relaxation_budget) bounds them). A
    /// step cut short goes on at the next call and ends as it would have uncut, bit for bit.
    pub fn set_deadline(&mut self, deadline: Option<bevy::platform::time::Instant>) {
        self.workspace.set_deadline(deadline);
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
    /// With the original scheme and one substep the new state is bit for bit that of the plain
    /// passes ([`super::params::Kernel::Plain`]).
    pub fn try_step(&mut self) -> Result<super::schemes::StepInfo, super::divergence::Divergence> {
        if let Some(d) = &self.divergence {
            return Err(d.clone());
        }
        self.last_breaks.clear();
        if self.state_error().is_some() {
            // Arrays that do not fit the lattice (a failed reset): no step (see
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
                self.steps = self.steps.saturating_add(1);
                self.time += self.params.dt as f64;
            }
            Err(d) => self.divergence = Some(d.clone()),
        }
        result
    }

    /// Why the surface takes no step, if its arrays do not fit its lattice
    /// ([`check_shapes`](super::health::check_shapes)): the accessors cannot change a length,
    /// so this stays `None` unless a reset ran out of memory ([`Surface::try_reset`]);
    /// [`Surface::reset`] rebuilds them. While this is `Some`, [`Surface::step`] does nothing and
    /// [`Surface::try_step`] returns a [`StepInfo`](super::schemes::StepInfo) with
    /// `complete: false` and no substeps.
    pub fn state_error(&self) -> Option<super::health::StateError> {
        super::health::check_shapes(&self.lattice, &self.points, &self.springs).err()
    }

    unstable_pub! {
        /// The fast kernel's workspace, once a step made it (for the crate's tests).
        fn fast_workspace(&self) -> Option<&FastGrid> {
            self.fast.as_ref()
        }
    }

    unstable_pub! {
        /// The other schemes' workspace (for the crate's tests).
        fn scheme_workspace(&self) -> &super::schemes::SchemeWorkspace {
            &self.workspace
        }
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
