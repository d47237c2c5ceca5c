//! The spring half of the fast step: tensions, breaking and shrink of one contiguous run of
//! springs whose ends lie in x/y lanes.

/// The rest lengths of a run of springs.
#[derive(Clone, Copy)]
pub(super) enum Rest<'a> {
    /// Every spring at this rest length (a grid whose rest lengths were never changed spring
    /// by spring); the caller writes their shrink.
    Uniform(f32),
    /// Each spring its own: the targets αL0 and the shrink factor Δt·s.
    PerSpring(&'a [f32], f32),
}

/// One contiguous run of springs: spring `i` joins point `(ax[i], ay[i])` to `(bx[i], by[i])`.
pub(super) struct Ends<'a> {
    pub ax: &'a [f32],
    pub ay: &'a [f32],
    pub bx: &'a [f32],
    pub by: &'a [f32],
}

/// The state of a run of springs, its slices all of the run's length.
pub(super) struct RunState<'a> {
    pub rest_lengths: &'a mut [f32],
    pub alive: &'a mut [bool],
    pub stiffness: &'a [f32],
    pub limit: &'a [f32],
    /// Written: each spring's tension per unit length `k(ℓ − L)/ℓ`, 0 for a dead spring.
    pub tension: &'a mut [f32],
    /// Scratch: 1 where the spring broke in this step.
    pub flags: &'a mut [u8],
}

/// One spring from `a` to `a + (dx, dy)` at rest length `r`: its tension per unit length
/// `k(ℓ − L)/ℓ` (0 when it is dead, breaks now, or has zero length), and whether it breaks now
/// (alive, and its strain `(ℓ − L)/L` at least `limit`), exactly as the model computes them.
#[inline(always)]
pub(super) fn tension_of(dx: f32, dy: f32, r: f32, k: f32, limit: f32, alive: bool) -> (f32, bool) {
    let l = (dx * dx + dy * dy).sqrt();
    let strain = (l - r) / r;
    let breaks = alive & (strain >= limit);
    let live = alive & !breaks;
    let t = if live & (l > 0.0) {
        k * (l - r) / l
    } else {
        0.0
    };
    (t, breaks)
}

/// Runs one run of springs: the strain test (a spring at or past its breaking strain dies this
/// step and gives no force), each live spring's tension, then, for per-spring rest lengths,
/// their shrink (uniform ones are written by the caller, a whole band at once). Pushes the
/// indices of springs that broke, `first + i`, onto `breaks` in order.
///
/// One branch-free loop that LLVM vectorizes; it flags the springs that break in `flags`, which
/// are only walked when one did.
#[inline(always)]
pub(super) fn run_springs(
    ends: Ends<'_>,
    mut state: RunState<'_>,
    rest: Rest<'_>,
    first: usize,
    breaks: &mut Vec<u32>,
) {
    let any = match rest {
        Rest::Uniform(r) => spring_loop::<false>(&ends, &mut state, r, &[], 0.0),
        Rest::PerSpring(target, rate) => spring_loop::<true>(&ends, &mut state, 0.0, target, rate),
    };
    if any {
        let broke = state.flags.iter().enumerate().filter(|&(_, &f)| f != 0);
        breaks.extend(broke.map(|(i, _)| (first + i) as u32));
    }
}

/// The loop of [`run_springs`], built once for a uniform rest length `uniform` and once
/// (`PER_SPRING`) for per-spring rest lengths that shrink towards `target` by `rate`; each
/// build is one branch-free loop. Returns whether any spring broke.
#[inline(always)]
fn spring_loop<const PER_SPRING: bool>(
    ends: &Ends<'_>,
    state: &mut RunState<'_>,
    uniform: f32,
    target: &[f32],
    rate: f32,
) -> bool {
    let n = state.tension.len();
    let (ax, ay, bx, by) = (&ends.ax[..n], &ends.ay[..n], &ends.bx[..n], &ends.by[..n]);
    let (stiffness, limit) = (&state.stiffness[..n], &state.limit[..n]);
    let (alive, tension) = (&mut state.alive[..n], &mut state.tension[..n]);
    let flags = &mut state.flags[..n];
    let rest_lengths = &mut state.rest_lengths[..n];
    let target = &target[..if PER_SPRING { n } else { 0 }];
    let mut any = false;
    for i in 0..n {
        let r = if PER_SPRING { rest_lengths[i] } else { uniform };
        let (dx, dy) = (bx[i] - ax[i], by[i] - ay[i]);
        let (t, b) = tension_of(dx, dy, r, stiffness[i], limit[i], alive[i]);
        tension[i] = t;
        alive[i] &= !b;
        flags[i] = b as u8;
        any |= b;
        if PER_SPRING {
            rest_lengths[i] = r + rate * (target[i] - r);
        }
    }
    any
}
